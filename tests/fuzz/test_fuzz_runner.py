"""The long fuzzer (`python -m pipeline.fuzz`): it shares the time between its targets, writes each crashing input
with its finding to the regression folder (where tests/fuzz/test_fuzz.py replays it) and exits 1 when it found any."""
from __future__ import annotations

import dataclasses

import pytest

from pipeline.fuzz import __main__ as runner
from pipeline.fuzz.targets import TARGETS, Finding, run_case
from pipeline.motion.bvh import read_bvh


def _fragile(path) -> None:
    """The BVH reader with a planted bug: a crash on any input that is not a readable BVH."""
    try:
        read_bvh(path)
    except Exception as err:  # noqa: BLE001
        raise RuntimeError("planted bug") from err


def test_crashing_inputs_are_saved_and_replay_as_findings(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(TARGETS, "fragile", dataclasses.replace(TARGETS["bvh"], name="fragile", read=_fragile))
    with pytest.raises(SystemExit) as exit_:
        runner.main(["--minutes", "0.1", "--targets", "fragile,batch_csv", "--seed", "3", "--out", str(tmp_path)])
    assert exit_.value.code == 1
    out = capsys.readouterr().out
    saved = sorted(p for p in (tmp_path / "fragile").iterdir() if p.suffix == ".bvh")
    assert saved and not (tmp_path / "batch_csv").exists()
    assert "RuntimeError: planted bug" in (saved[0].parent / (saved[0].name + ".txt")).read_text()
    total = int(out.rsplit("findings=", 1)[1].split()[0])
    assert total >= len(saved)  # a repeated input overwrites its own file (named by its hash)
    # equal time, not equal counts: both targets ran
    counts = {ln.split(":")[0]: int(ln.split("cases=")[1].split()[0]) for ln in out.splitlines() if ": cases=" in ln}
    assert counts["fragile"] > 0 and counts["batch_csv"] > 0
    # a saved input is the crash itself: replayed through the fixed reader it passes, through the bug it fails
    with pytest.raises(Finding, match="planted bug"):
        run_case(TARGETS["fragile"], saved[0], 20.0)
    run_case(TARGETS["bvh"], saved[0], 20.0)


def test_bad_arguments_are_one_line_errors(capsys):
    for argv in (["--minutes", "1", "--targets", "nope"], ["--minutes", "0"]):
        with pytest.raises(SystemExit) as exit_:
            runner.main(argv)
        assert exit_.value.code == 2
        assert capsys.readouterr().err.startswith("error: ")
