"""`python -m pipeline.commands.bvh`: a byte-identical round trip, resampling, one-line errors and no output."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from pipeline.motion.bvh import read_bvh, write_bvh
from pipeline.motion.bvh_bench import synthetic_bvh
from tests.motion.test_bvh import _mutate

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline.commands.bvh", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)


def test_cli_round_trip_and_resample(tmp_path):
    src = synthetic_bvh(8, 25, seed=1, fps=120.0)
    inp = tmp_path / "in.bvh"
    write_bvh(inp, src)
    out = tmp_path / "out.bvh"
    res = _cli(f"input={inp}", f"output={out}")
    assert res.returncode == 0, res.stderr
    assert out.read_bytes() == inp.read_bytes()
    out60 = tmp_path / "out60.bvh"
    res = _cli(f"input={inp}", f"output={out60}", "fps=60")
    assert res.returncode == 0, res.stderr
    b = read_bvh(out60)
    assert b.n_frames == 13 and abs(b.frame_time - 1 / 60) < 1e-10


def test_cli_bad_input_one_line_exit_2_no_output(tmp_path):
    inp = tmp_path / "bad.bvh"
    inp.write_text(_mutate("nan"))
    out = tmp_path / "out" / "out.bvh"
    res = _cli(f"input={inp}", f"output={out}")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "bad.bvh" in lines[0] and "non-finite" in lines[0]
    assert "Traceback" not in res.stderr
    assert not out.exists()
    assert not out.parent.exists() or list(out.parent.iterdir()) == []
