"""Hostile and corrupt inputs through the user's entry points: one line `error: FILE: ...`, exit 2, no output,
and a checkpoint is data, never code."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
import torch

from pipeline.errors import UserError
from pipeline.fuzz.targets import _checkpoint_seeds, _style_seeds
from pipeline.generation.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[2]
ZERO_HZ_WAV = ROOT / "tests" / "fuzz_regressions" / "audio_wav" / "2f94a144a6fbffe8.wav"


def _generate(cwd: Path, audio: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "pipeline.commands.generate", f"speech={audio}", "style=style.bvh",
                           "out=out.bvh", "checkpoint=ckpt.pt", "min_style_frames=4"],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_generate_refuses_a_zero_hz_wav_in_one_line(tmp_path):
    """The crash of issue 16: a WAV whose header says 0 Hz ended in a ZeroDivisionError traceback."""
    (tmp_path / "ckpt.pt").write_bytes(_checkpoint_seeds()[0])
    (tmp_path / "style.bvh").write_bytes(_style_seeds()[0])
    (tmp_path / "zero.wav").write_bytes(ZERO_HZ_WAV.read_bytes())
    proc = _generate(tmp_path, "zero.wav")
    errors = [ln for ln in proc.stderr.splitlines() if " INFO " not in ln]
    assert proc.returncode == 2, proc.stderr
    assert errors == ["error: zero.wav: sample rate 0 Hz is outside 1000..768000 Hz (corrupt header?)"]
    assert not list(tmp_path.glob("out*"))
    # the same call with a sound file succeeds, so the refusal is the header's doing
    sf.write(tmp_path / "ok.wav", 0.1 * np.random.default_rng(0).standard_normal(16000), 16000)
    proc = _generate(tmp_path, "ok.wav")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out.bvh").is_file()


class _Payload:
    """Unpickling this runs `os.mkdir(marker)`: what a hostile checkpoint would do with a shell command."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


@pytest.mark.parametrize("where", ["model", "skeleton", "top"])
def test_checkpoint_with_reduce_payload_is_refused_unrun(tmp_path, where):
    marker = tmp_path / "payload_ran"
    ckpt = torch.load(__import__("io").BytesIO(_checkpoint_seeds()[0]), weights_only=True)
    if where == "top":
        ckpt = _Payload(marker)
    else:
        ckpt[where] = _Payload(marker)
    path = tmp_path / "evil.pt"
    torch.save(ckpt, path)
    with pytest.raises(UserError, match="cannot read checkpoint") as err:
        load_checkpoint(path)
    assert str(path) in str(err.value)
    assert not marker.exists()
    # the payload is real: an unsafe load would have run it
    torch.load(path, weights_only=False)
    assert marker.is_dir()
