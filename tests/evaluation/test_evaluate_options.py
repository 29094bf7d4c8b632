"""The evaluate stage's numeric checks (pipeline.evaluation.options): every shipped preset passes, every table
key exists, and a wrong number is one line naming the key from the real stage, before anything is read."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from pipeline.config import compose
from pipeline.config_numbers import MISSING, lookup
from pipeline.errors import UserError
from pipeline.evaluation.options import NUMBERS, check_evaluate_numbers

ROOT = Path(__file__).resolve().parents[2]


def _ecfg(*overrides: str) -> dict:
    return OmegaConf.to_container(compose(list(overrides)), resolve=True)["evaluate"]


@pytest.mark.parametrize("overrides", [[], ["experiment=paper"], ["experiment=paper_smoke"], ["experiment=cpu_full"]])
def test_every_shipped_preset_passes_and_has_every_key(overrides) -> None:
    ecfg = _ecfg(*overrides)
    check_evaluate_numbers(ecfg)
    for key in NUMBERS:
        assert lookup(ecfg, key) is not MISSING, key


@pytest.mark.parametrize("override,line", [
    ("evaluate.fd.window=abc", "evaluate.fd.window must be an integer >= 1, got 'abc'"),
    ("evaluate.hist_upper_percentile=150", "evaluate.hist_upper_percentile must be a finite number in 0.001..100, "
                                           "got 150"),
    ("evaluate.previews.heldout=-1", "evaluate.previews.heldout must be an integer >= 0, got -1"),
    ("evaluate.real_speech.seeds=0", "evaluate.real_speech.seeds must be an integer >= 1, got 0"),
])
def test_a_bad_number_is_one_line_naming_the_key(override, line) -> None:
    with pytest.raises(UserError) as err:
        check_evaluate_numbers(_ecfg(override))
    assert str(err.value) == line


def test_the_real_stage_refuses_before_reading_or_writing_anything(tmp_path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "pipeline.stages.evaluate", "evaluate.beat.sigma=x",
                           f"paths.reports={tmp_path / 'reports'}", f"paths.outputs={tmp_path / 'none'}"],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == ["error: evaluate.beat.sigma must be a finite number >= 1e-06, got 'x'"]
    assert not any(tmp_path.iterdir())
