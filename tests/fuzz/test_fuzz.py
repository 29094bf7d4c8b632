"""Fuzzed readers (pipeline/fuzz): every reader of user input, fed mutations of valid files, returns a valid
object or raises UserError naming the file, within a time bound; crashes found by the long fuzzer
(`python -m pipeline.fuzz`) are replayed from tests/fuzz_regressions/."""
from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.fuzz.targets import TARGETS, Finding, make_input, run_case, warm

ROOT = Path(__file__).resolve().parents[2]
REGRESSIONS = ROOT / "tests" / "fuzz_regressions"
# seconds one read may take in the tests (the deadline of the hypothesis profile bounds the whole case)
TIME_BOUND_S = 20.0
# examples per reader: a few seconds each on this machine (the overrides reread params.yaml every time)
EXAMPLES = {"overrides": 12, "hydra_overrides": 8, "ratings_csv": 40, "checkpoint": 60}


class HypothesisChooser:
    """Mutation choices drawn by hypothesis, so that a failing input shrinks to a small one."""

    def __init__(self, data: st.DataObject) -> None:
        self.data = data

    def int(self, lo: int, hi: int) -> int:
        return self.data.draw(st.integers(lo, hi))


def _check(name: str, raw: bytes) -> None:
    target = TARGETS[name]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"input{target.suffix}"
        path.write_bytes(raw)
        run_case(target, path, TIME_BOUND_S)


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_seed_files_are_read(name):
    """The unmutated seeds are valid: a reader that refused everything would pass the fuzz test."""
    warm(TARGETS[name])


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_reader_survives_mutations(name):
    warm(TARGETS[name])  # first imports happen outside the time bound
    @settings(max_examples=EXAMPLES.get(name, 100))
    @given(st.data())
    def run(data):
        _check(name, make_input(TARGETS[name], HypothesisChooser(data)))

    run()


def _regressions() -> list[Path]:
    return sorted(p for p in REGRESSIONS.glob("*/*") if p.suffix != ".txt")


@pytest.mark.parametrize("case", _regressions(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_regression_case(case):
    """Every input the long fuzzer once crashed on now gets a valid result or a one-line UserError."""
    warm(TARGETS[case.parent.name])
    _check(case.parent.name, case.read_bytes())


def test_harness_reports_a_crash(tmp_path):
    """run_case turns a non-UserError exception and a hang into findings (the harness itself can fail)."""
    import dataclasses
    import time

    crash = dataclasses.replace(TARGETS["bvh"], read=lambda p: 1 / 0)
    with pytest.raises(Finding, match="ZeroDivisionError"):
        run_case(crash, tmp_path / "x.bvh", 5.0)
    hang = dataclasses.replace(TARGETS["bvh"], read=lambda p: time.sleep(10))
    with pytest.raises(Finding, match="no answer"):
        run_case(hang, tmp_path / "x.bvh", 0.2)
