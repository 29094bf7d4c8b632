"""Worker-process settings: a whole number >= 1, capped at one process per job; anything else one line, exit 2."""
from __future__ import annotations

import pytest

from pipeline.errors import UserError
from pipeline.stages.synthesize import main as synthesize
from pipeline.workers import worker_count


def test_worker_count_caps_at_the_jobs() -> None:
    assert worker_count(2, "x.workers", 57) == 2
    assert worker_count(8, "x.workers", 3) == 3
    assert worker_count(1, "x.workers", 0) == 1


@pytest.mark.parametrize("value", [0, -1, 1.5, "2", True, None])
def test_worker_count_refuses_what_is_not_a_whole_number_of_processes(value) -> None:
    with pytest.raises(UserError, match=r"^x.workers must be a whole number of processes, at least 1"):
        worker_count(value, "x.workers", 4)


def test_a_stage_given_no_workers_says_so_in_one_line_and_writes_nothing(tmp_path, capsys) -> None:
    out = tmp_path / "synthetic"
    with pytest.raises(SystemExit) as exc:
        synthesize([f"paths.synthetic={out}", "synth.workers=0", "synth.takes_per_style=2"])
    assert exc.value.code == 2
    errors = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error:")]
    assert errors == ["error: synth.workers must be a whole number of processes, at least 1, not 0"]
    assert not out.exists() and not list(tmp_path.iterdir())
