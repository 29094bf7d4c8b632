"""The ingest stage: a valid corpus gives the manifest; every kind of bad input gives one line and no manifest."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile as sf
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.data import ingest
from pipeline.errors import UserError
from pipeline.motion.bvh import BVH, read_bvh, write_bvh

ROOT = Path(__file__).resolve().parents[2]
FPS = 60
SR = 16000
STYLES = ["Angry", "Happy", "Neutral", "Speech"]
# The real info.csv's header (column names only); the stage reads file names, style and validation.
INFO_HEADER = ["audio_filename", "audio_start_time", "audio_end_time", "audio_duration", "audio_clap_time",
               "anim_fbx_file", "anim_start_time", "anim_end_time", "anim_duration", "anim_clap_time", "style",
               "capture_session", "acting_start_time", "acting_end_time", "anim_bvh", "validation"]
TAKES = [("001_Neutral_0", "Neutral", "FALSE", 90), ("002_Neutral_1", "Neutral", "TRUE", 75),
         ("003_Angry_0", "Angry", "FALSE", 120), ("004_Speech_0", "Speech", "TRUE", 60)]


def _skeleton_bvh(frames: int, seed: int, frame_time: float = 1 / FPS) -> BVH:
    """A 4-joint skeleton in the ZEGGS channel layout with smooth random motion."""
    rng = np.random.default_rng(seed)
    names = ["Hips", "Spine", "Head", "RightArm"]
    channels = [["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"]] + \
               [["Zrotation", "Yrotation", "Xrotation"]] * 3
    t = np.arange(frames)[:, None] / FPS
    motion = np.concatenate([np.array([0.0, 95.0, 0.0]) + np.sin(t * 1.3) * [2, 1, 3],
                             10 * np.sin(t * rng.uniform(0.5, 2, 12) + rng.uniform(0, 6, 12))], axis=1)
    return BVH(names=names, parents=np.array([-1, 0, 1, 1]),
               offsets=np.array([[0, 95, 0], [0, 10.5, 0], [0, 30.25, 1], [-10.29, 25, 0]], dtype=float),
               channels=[list(c) for c in channels], end_sites={2: np.array([0, 12.0, 0]), 3: np.array([-25.0, 0, 0])},
               frame_time=frame_time, motion=motion)


def _write_wav(path: Path, seconds: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    sf.write(str(path), (0.1 * rng.standard_normal(int(round(seconds * SR)))).astype(np.float32), SR)


def make_corpus(root: Path, takes=TAKES, mirror_rows: bool = True) -> tuple[Path, Path]:
    """A tiny corpus in the real layout: clean/NNN_Style_K_x_1_0.bvh/.wav and an info.csv listing NNN_Style_K."""
    clean = root / "clean"
    clean.mkdir(parents=True)
    rows = []
    for i, (take, style, flag, frames) in enumerate(takes):
        write_bvh(clean / f"{take}_x_1_0.bvh", _skeleton_bvh(frames, i))
        _write_wav(clean / f"{take}_x_1_0.wav", frames / FPS, i)
        rows.append({"audio_filename": f"{take}.wav", "style": style, "anim_bvh": f"{take}.bvh", "validation": flag})
    if mirror_rows:  # the real info.csv also lists every mirrored take against the same WAV
        rows += [dict(r, anim_bvh=r["anim_bvh"].replace(".bvh", "_mirror.bvh")) for r in rows]
    info = root / "info.csv"
    pd.DataFrame(rows).reindex(columns=INFO_HEADER).to_csv(info, index=False, lineterminator="\r\n")
    return clean, info


def _build(clean: Path, info: Path, **kw) -> pd.DataFrame:
    args = dict(styles=STYLES, fps=FPS, max_audio_shortfall_s=0.5, max_offset_diff_cm=1e-3) | kw
    return ingest.build_manifest(clean, info, **args)


def _cfg(clean: Path, info: Path, processed: Path, **data) -> dict:
    return {"data": {"raw_dir": str(clean), "info_csv": str(info), "fps": FPS, "styles": STYLES,
                     "max_audio_shortfall_s": 0.5, "max_offset_diff_cm": 1e-3, "heldout_takes": None} | data,
            "paths": {"processed": str(processed)}}


def test_valid_corpus_gives_the_manifest(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    processed = tmp_path / "processed"
    table = ingest.run(_cfg(clean, info, processed))
    manifest = pd.read_csv(processed / "manifest.csv", keep_default_na=False)
    assert list(manifest.columns) == ingest.MANIFEST_COLUMNS
    pd.testing.assert_frame_equal(manifest, table, check_dtype=False)
    assert list(manifest["take"]) == [t[0] for t in TAKES]  # mirrored rows skipped, order kept
    assert list(manifest["style"]) == [t[1] for t in TAKES]
    assert list(manifest["split"]) == ["train", "heldout", "train", "heldout"]
    assert list(manifest["frames"]) == [t[3] for t in TAKES]
    np.testing.assert_allclose(manifest["seconds"], [t[3] / FPS for t in TAKES])
    for row in manifest.itertuples():
        assert Path(row.bvh) == clean / f"{row.take}_x_1_0.bvh" and Path(row.wav).with_suffix(".bvh") == Path(row.bvh)
        assert read_bvh(row.bvh).n_frames == row.frames
    assert not list(processed.glob(".*tmp*"))  # no temporary left behind


def test_names_as_listed_are_accepted_too(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    for path in clean.iterdir():  # the synthetic corpus or a user's own folder may use the listed names
        path.rename(path.with_name(path.name.replace("_x_1_0", "")))
    table = _build(clean, info)
    assert Path(table["bvh"][0]).name == "001_Neutral_0.bvh"


def test_real_info_csv_is_understood(official_dir: Path) -> None:
    from omegaconf import OmegaConf

    styles = list(OmegaConf.load(ROOT / "conf" / "data" / "zeggs.yaml").styles)
    rows = ingest.read_info(official_dir / "info.csv", styles)
    raw = pd.read_csv(official_dir / "info.csv", dtype=str)
    plain = raw[~raw["anim_bvh"].str.contains("_mirror")]
    assert len(rows) == len(plain) == 67  # docs/authors.md, "Data": 67 takes
    assert {r.style for r in rows} == set(styles)  # all 19 styles
    assert sum(r.heldout for r in rows) == int((plain["validation"].str.upper() == "TRUE").sum())
    assert all(r.heldout for r in rows if r.style == "Speech")
    assert rows[0].take == "001_Neutral_0" and rows[0].bvh_name == "001_Neutral_0.bvh"


def _expect_error(clean: Path, info: Path, culprit: Path, words: str, tmp_path: Path, **kw) -> None:
    processed = tmp_path / "processed"
    with pytest.raises(UserError, match=words) as err:
        ingest.run(_cfg(clean, info, processed, **kw))
    message = str(err.value)
    assert str(culprit) in message and "\n" not in message, message
    assert not (processed / "manifest.csv").exists()
    assert not processed.exists() or not any(processed.iterdir())


def _bvh_text(clean: Path, take: str) -> tuple[Path, str]:
    path = clean / f"{take}_x_1_0.bvh"
    return path, path.read_text()


def test_truncated_bvh(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    path, text = _bvh_text(clean, "003_Angry_0")
    path.write_text(text[: int(len(text) * 0.8)])  # cut inside a line
    _expect_error(clean, info, path, r"frame \d+ has \d+ values", tmp_path)
    path.write_text("\n".join(text.splitlines()[:-10]) + "\n")  # whole frames missing
    _expect_error(clean, info, path, "truncated", tmp_path)


def test_malformed_bvh(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    path, text = _bvh_text(clean, "002_Neutral_1")
    path.write_text(text.replace("OFFSET", "OFSET", 1))
    _expect_error(clean, info, path, ".", tmp_path)
    path.write_text("not a bvh at all\n")
    _expect_error(clean, info, path, "HIERARCHY", tmp_path)


def test_channel_count_mismatch(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    path, text = _bvh_text(clean, "002_Neutral_1")
    lines = text.splitlines()
    lines[-5] += " 1.0"  # one frame with a value too many
    path.write_text("\n".join(lines) + "\n")
    _expect_error(clean, info, path, "channels", tmp_path)


def test_nan_in_motion(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    path, text = _bvh_text(clean, "003_Angry_0")
    lines = text.splitlines()
    values = lines[-3].split()
    values[4] = "nan"
    lines[-3] = " ".join(values)
    path.write_text("\n".join(lines) + "\n")
    _expect_error(clean, info, path, "(?i)nan|non-finite", tmp_path)


def test_skeleton_that_differs_from_the_others(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    path = clean / "003_Angry_0_x_1_0.bvh"
    other = _skeleton_bvh(120, 2)
    other.names[3] = "LeftArm"
    write_bvh(path, other)
    _expect_error(clean, info, path, "skeleton differs", tmp_path)
    other = _skeleton_bvh(120, 2)
    other.offsets[3, 0] += 0.5  # a longer arm: another actor's skeleton
    write_bvh(path, other)
    _expect_error(clean, info, path, "OFFSET differs", tmp_path)
    other = _skeleton_bvh(120, 2)
    other.parents = np.array([-1, 0, 1, 2])
    write_bvh(path, other)
    _expect_error(clean, info, path, "skeleton differs", tmp_path)


def test_wrong_frame_rate(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    path = clean / "001_Neutral_0_x_1_0.bvh"
    write_bvh(path, _skeleton_bvh(90, 0, frame_time=1 / 120))
    _expect_error(clean, info, path, "frame rate 120", tmp_path)


def test_missing_unreadable_and_short_audio(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    wav = clean / "002_Neutral_1_x_1_0.wav"
    wav.unlink()
    _expect_error(clean, info, wav, "missing file", tmp_path)
    wav.write_bytes(b"RIFF\x00\x00\x00\x00WAVEjunk")
    _expect_error(clean, info, wav, "cannot read", tmp_path)
    _write_wav(wav, 75 / FPS - 0.8, 1)  # 0.8 s shorter than its 1.25 s of motion
    _expect_error(clean, info, wav, "shorter than the motion", tmp_path)
    _write_wav(wav, 75 / FPS - 0.3, 1)  # within the tolerance
    assert len(ingest.run(_cfg(clean, info, tmp_path / "processed"))) == len(TAKES)


def test_missing_bvh(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    (clean / "004_Speech_0_x_1_0.bvh").unlink()
    _expect_error(clean, info, clean / "004_Speech_0_x_1_0.bvh", "missing file", tmp_path)


def test_bad_info_csv(tmp_path: Path) -> None:
    takes = TAKES[:2] + [("003_Bored_0", "Bored", "FALSE", 60)]
    clean, info = make_corpus(tmp_path, takes)
    _expect_error(clean, info, info, "003_Bored_0: unknown style label 'Bored'", tmp_path)
    table = pd.read_csv(info, dtype=str)
    table.loc[2, "style"] = "Angry"
    table.loc[0, "validation"] = "maybe"
    table.to_csv(info, index=False)
    _expect_error(clean, info, info, "validation flag", tmp_path)
    table.drop(columns=["validation"]).to_csv(info, index=False)
    _expect_error(clean, info, info, "missing column", tmp_path)
    _expect_error(clean, tmp_path / "nowhere.csv", tmp_path / "nowhere.csv", "not found", tmp_path)


def _run_cli(tmp_path: Path, *overrides: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "pipeline.stages.ingest", *overrides], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)


def test_cli_reports_one_line_and_exit_status_2(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path / "corpus")
    processed = tmp_path / "processed"
    args = [f"data.raw_dir={clean}", f"data.info_csv={info}", f"paths.processed={processed}",
            f"data.styles=[{','.join(STYLES)}]"]
    ok = _run_cli(tmp_path, *args)
    assert ok.returncode == 0, ok.stderr
    assert len(pd.read_csv(processed / "manifest.csv")) == len(TAKES)
    (processed / "manifest.csv").unlink()
    bad = clean / "003_Angry_0_x_1_0.bvh"
    bad.write_text(bad.read_text()[:-400])
    result = _run_cli(tmp_path, *args)
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and str(bad) in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert not (processed / "manifest.csv").exists()


# ------------------------------------------------------------------------------------------ damaged info.csv
def damage(blob: bytes, data: st.DataObject) -> bytes:
    """`blob` cut short or with a few bits flipped, as hypothesis draws."""
    out = bytearray(blob)
    if data.draw(st.booleans(), label="truncate"):
        return bytes(out[: data.draw(st.integers(0, len(out) - 1), label="keep")])
    for _ in range(data.draw(st.integers(1, 8), label="flips")):
        at = data.draw(st.integers(0, len(out) - 1), label="at")
        out[at] ^= 1 << data.draw(st.integers(0, 7), label="bit")
    return bytes(out)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_truncated_or_bit_flipped_info_csv_is_a_user_error(tmp_path_factory, data) -> None:
    root = tmp_path_factory.mktemp("info")
    clean, info = make_corpus(root)
    info.write_bytes(damage(info.read_bytes(), data))
    try:
        _build(clean, info)
    except UserError as err:
        assert "\n" not in str(err) and (str(info) in str(err) or str(clean) in str(err)), str(err)


def test_per_take_offsets_within_tolerance_are_kept_and_reported(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    path = clean / "003_Angry_0_x_1_0.bvh"
    bvh = read_bvh(path)
    bvh.offsets = np.asarray(bvh.offsets) + np.array([[0, 0, 0], [0, 0.3, 0], [0, 0, 0], [-0.2, 0, 0]])
    write_bvh(path, bvh)
    table, spread = ingest.validate_takes(clean, info, STYLES, FPS, 0.5, 0.5)
    assert len(table) == len(TAKES)
    assert dict(zip(spread["joint"], spread["spread_cm"])) == pytest.approx(
        {"Hips": 0.0, "Spine": 0.3, "Head": 0.0, "RightArm": 0.2})
    np.testing.assert_allclose(read_bvh(table["bvh"][2]).offsets[1], [0, 10.8, 0])  # its own offsets, untouched
    with pytest.raises(UserError, match=r"joint Spine OFFSET differs by 0.3 cm .*max_offset_diff_cm = 0.1"):
        ingest.validate_takes(clean, info, STYLES, FPS, 0.5, 0.1)


@pytest.mark.parametrize("change", ["names", "parents", "channels"])
def test_a_different_skeleton_is_refused_at_any_tolerance(tmp_path: Path, change: str) -> None:
    clean, info = make_corpus(tmp_path)
    path = clean / "003_Angry_0_x_1_0.bvh"
    bvh = read_bvh(path)
    if change == "names":
        bvh.names = ["Hips", "Spine", "Head", "LeftArm"]
    elif change == "parents":
        bvh.parents = np.array([-1, 0, 1, 2])
    else:
        bvh.channels = [bvh.channels[0]] + [["Xrotation", "Yrotation", "Zrotation"]] * 3
    write_bvh(path, bvh)
    with pytest.raises(UserError, match="skeleton differs") as err:
        ingest.validate_takes(clean, info, STYLES, FPS, 0.5, 100.0)
    assert str(path) in str(err.value)


def test_release_mirror_takes_are_used_where_present(tmp_path: Path) -> None:
    from pipeline.motion.mirror import mirror
    from pipeline.motion.bvh import bvh_to_local, local_to_bvh

    clean, info = make_corpus(tmp_path)
    src = read_bvh(clean / "001_Neutral_0_x_1_0.bvh")
    q, p = bvh_to_local(src)
    mq, mp = mirror(q, p, src.names)
    write_bvh(clean / "001_Neutral_0_mirror_x_1_0.bvh", local_to_bvh(src.names, src.parents, src.offsets, mq, mp,
                                                                      src.frame_time))
    table = _build(clean, info)
    assert table["mirror"].tolist() == ["release", "self", "self", "self"]
    assert Path(table["mirror_bvh"][0]).name == "001_Neutral_0_mirror_x_1_0.bvh" and table["mirror_bvh"][1] == ""


def test_heldout_takes_override_the_validation_flags(tmp_path: Path) -> None:
    clean, info = make_corpus(tmp_path)
    table = _build(clean, info, heldout_takes=["003_Angry_0"])
    assert table["split"].tolist() == ["train", "train", "heldout", "train"]
    with pytest.raises(UserError, match="heldout_takes names 999_Old_0"):
        _build(clean, info, heldout_takes=["999_Old_0"])
