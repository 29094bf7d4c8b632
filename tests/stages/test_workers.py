"""Worker processes: the setting is a whole number >= 1, capped at one process per job (anything else one line,
exit 2); results come in job order, and a worker that dies is one line, not a hang."""
from __future__ import annotations

import os
import signal
import time

import pytest

from pipeline.errors import UserError
from pipeline.stages.synthesize import main as synthesize
from pipeline.workers import results_in_order, worker_count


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


def _square_or_fail(x: int) -> int:
    if x == 3:
        raise UserError("job 3 refused")
    return x * x


def _die_on_two(x: int) -> int:
    if x == 2:
        os.kill(os.getpid(), signal.SIGKILL)  # what the kernel's out-of-memory killer does
    time.sleep(0.05)
    return x


def test_results_come_in_job_order_and_a_job_error_is_itself() -> None:
    with results_in_order(_square_or_fail, [5, 1, 4, 2], 2, "x.workers") as results:
        assert list(results) == [25, 1, 16, 4]
    with pytest.raises(UserError, match="^job 3 refused$"):
        with results_in_order(_square_or_fail, [1, 3, 2], 2, "x.workers") as results:
            list(results)


def test_one_worker_runs_the_jobs_here_after_the_initializer() -> None:
    seen: list[int] = []
    with results_in_order(_square_or_fail, [2, 4], 1, "x.workers", seen.append, (os.getpid(),)) as results:
        assert list(results) == [4, 16]
    assert seen == [os.getpid()]
    with pytest.raises(UserError, match="^job 3 refused$"):
        with results_in_order(_square_or_fail, [1, 3], 1, "x.workers") as results:
            list(results)


def _hung(signum, frame) -> None:
    raise TimeoutError("still waiting for the killed worker's job (multiprocessing.Pool waited for ever here)")


def test_a_killed_worker_is_one_line_naming_the_setting_not_a_hang() -> None:
    previous = signal.signal(signal.SIGALRM, _hung)
    signal.alarm(300)  # a guard against a hang, not a speed figure
    try:
        with pytest.raises(UserError, match=r"^a worker process \(x.workers\) died before its job finished"):
            with results_in_order(_die_on_two, range(6), 2, "x.workers") as results:
                list(results)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
