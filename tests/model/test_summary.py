"""`python -m pipeline.commands.summary model=zeggs` reproduces the paper's parameter count, module by module."""
from __future__ import annotations

import subprocess
import sys

from pipeline.config import ROOT


def test_zeggs_parameter_count_matches_the_release():
    out = subprocess.run([sys.executable, "-m", "pipeline.commands.summary", "model=zeggs"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout.splitlines()
    counts = dict(line.split() for line in out if not line.startswith(" "))
    assert out[-1].startswith("total_params ")
    total = int(out[-1].split()[1])
    assert abs(total - 25_543_147) <= 0.01 * 25_543_147
    # the breakdown of docs/authors.md, "Network"
    assert int(counts["speech_encoder"]) == 136_448
    assert int(counts["style_encoder"]) == 2_105_472
    assert int(counts["generator"]) == 23_301_227


def test_bad_override_is_one_line_exit_2():
    res = subprocess.run([sys.executable, "-m", "pipeline.commands.summary", "model=nonexistent"], cwd=ROOT,
                         capture_output=True, text=True)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1
