"""Bounded reads (conf/limits/default.yaml): a file or string beyond its bound, a FIFO or a device is refused
in one line naming it, before it is read; params.yaml's `limits` node is what a stage uses."""
from __future__ import annotations

import io
import os
import struct
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from omegaconf import OmegaConf

from pipeline import limits
from pipeline.audio import load_audio
from pipeline.config import compose, stage_config
from pipeline.data import split_zip
from pipeline.errors import UserError
from pipeline.fuzz.targets import _bvh_seeds, _ratings_seeds
from pipeline.motion.bvh import read_bvh


@pytest.fixture(autouse=True)
def _default_limits():
    limits.install(None)
    yield
    limits.install(None)


def _small(**mb: float) -> None:
    limits.install({"max_file_mb": {**limits.limits()["max_file_mb"], **mb}})


def test_the_defaults_come_from_conf():
    conf = OmegaConf.load(Path(__file__).resolve().parents[2] / "conf" / "limits" / "default.yaml")
    assert limits.limits() == OmegaConf.to_container(conf)
    assert limits.max_bytes("bvh") == int(conf.max_file_mb.bvh * 1e6)


def test_a_bvh_beyond_its_bound_is_refused_before_reading(tmp_path):
    path = tmp_path / "take.bvh"
    path.write_bytes(_bvh_seeds()[0])
    assert read_bvh(path).n_frames == 5  # within the default bound
    _small(bvh=len(path.read_bytes()) / 2e6)
    with pytest.raises(UserError, match=r"MB accepted for a bvh file \(limits.max_file_mb.bvh") as err:
        read_bvh(path)
    assert str(err.value).startswith(f"{path}: ") and "\n" not in str(err.value)


def test_a_fifo_is_refused_without_blocking(tmp_path):
    """A named pipe given as a BVH or a WAV would block the read forever (nobody writes into it)."""
    fifo = tmp_path / "take.bvh"
    os.mkfifo(fifo)
    result: list[BaseException] = []

    def read(fn) -> None:
        try:
            fn()
        except BaseException as err:  # noqa: BLE001 -- handed to the main thread
            result.append(err)

    for fn in (lambda: read_bvh(fifo), lambda: load_audio(fifo, 16000)):
        worker = threading.Thread(target=read, args=(fn,), daemon=True)
        worker.start()
        worker.join(20)
        assert not worker.is_alive(), "the reader blocked on a FIFO"
        assert isinstance(result[-1], UserError) and "not a regular file" in str(result[-1]), result
    with pytest.raises(UserError, match="not a regular file"):
        read_bvh("/dev/zero")


def test_a_wav_whose_header_claims_days_is_refused_before_decoding(tmp_path):
    path = tmp_path / "long.wav"
    x = 0.1 * np.random.default_rng(0).standard_normal(8000).astype(np.float32)
    sf.write(path, x, 8000, subtype="PCM_16")
    assert load_audio(path, 8000).size == 8000
    limits.install({"max_audio_minutes": 0.01})  # 0.6 s: the 1 s file is now too long
    with pytest.raises(UserError, match=r"header claims .* minutes of audio.*limits.max_audio_minutes") as err:
        load_audio(path, 8000)
    assert str(path) in str(err.value)


def test_ratings_csv_beyond_its_bound(tmp_path):
    from analysis.ratings import load_runs
    from tests.analysis.conftest import paper_options

    path = tmp_path / "ratings.csv"
    path.write_bytes(_ratings_seeds()[0])
    assert load_runs(path, paper_options())
    _small(csv=1e-4)  # 100 bytes
    with pytest.raises(UserError, match="limits.max_file_mb.csv"):
        load_runs(path, paper_options())


def test_an_absurd_override_string_is_refused():
    huge = "train.iters=" + "9" * 100_000
    for load in (lambda: stage_config([huge], ["seed"]), lambda: compose([huge])):
        with pytest.raises(UserError, match=r"override of 100012 characters .*\(limits.max_override_chars"):
            load()


def test_a_stage_uses_the_limits_of_its_params(tmp_path):
    params = OmegaConf.load(Path(__file__).resolve().parents[2] / "params.yaml")
    params.limits.max_file_mb.bvh = 0.5
    path = tmp_path / "params.yaml"
    OmegaConf.save(params, path)
    stage_config([], ["seed"], path)
    assert limits.max_bytes("bvh") == 500_000
    stage_config(["limits.max_override_chars=20"], ["seed"], path)
    with pytest.raises(UserError, match="beyond the 20 accepted"):
        compose(["x" * 30])


def _zip_one(data: bytes) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("Zeggs_data/clean/001_Neutral_0_x_1_0.wav", data)
    return buf.getvalue()


def _set_declared_size(raw: bytes, usize: int) -> bytes:
    """The central directory's uncompressed size of the one entry, rewritten."""
    out = bytearray(raw)
    at = out.rfind(struct.pack("<I", 0x02014B50))
    out[at + 24: at + 28] = struct.pack("<I", usize)
    return bytes(out)


def test_a_zip_bomb_stops_at_its_declared_size(tmp_path):
    """A member that inflates beyond the size its header declares is cut off there, not written to the end."""
    raw = _zip_one(b"\0" * 5_000_000)  # 5 MB of zeros deflate to about 5 kB
    (tmp_path / "Zeggs_data.zip").write_bytes(_set_declared_size(raw, 1000))
    with pytest.raises(UserError, match="inflates beyond its declared 1000 bytes"):
        split_zip.extract_clean(tmp_path / "Zeggs_data.zip", tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_member_declaring_more_than_a_take_may_hold_is_refused(tmp_path):
    (tmp_path / "Zeggs_data.zip").write_bytes(_zip_one(b"\0" * 100_000))
    _small(bvh=0.01, audio=0.01)  # 10 kB
    with pytest.raises(UserError, match="declares 0.1 MB, beyond the 0.01 MB") as err:
        split_zip.extract_clean(tmp_path / "Zeggs_data.zip", tmp_path / "out")
    assert "Zeggs_data.zip" in str(err.value)
    assert not (tmp_path / "out").exists()
