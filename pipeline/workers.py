"""Worker processes of the stages (`features.workers`, `synth.workers`, `generate.stage.workers`): how many, and
their results in job order."""
from __future__ import annotations

import contextlib
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Iterable, Iterator, Sequence

from pipeline.errors import UserError


def worker_count(value: Any, key: str, jobs: int) -> int:
    """The setting `key` (a whole number >= 1) capped at one process per job; a one-line UserError otherwise."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise UserError(f"{key} must be a whole number of processes, at least 1, not {value!r}")
    return max(1, min(value, jobs))


@contextlib.contextmanager
def results_in_order(fn: Callable[[Any], Any], jobs: Iterable[Any], workers: int, key: str,
                     initializer: Callable[..., None] | None = None,
                     initargs: Sequence[Any] = ()) -> Iterator[Iterator[Any]]:
    """fn(job) for every job in `workers` spawned processes, as an iterator in job order.

    A job's exception reaches the caller as itself. A worker that dies (killed from outside, or by the kernel
    when memory runs out) is a one-line UserError naming `key`: `multiprocessing.Pool` would replace the worker
    and wait for ever for the job it held. Jobs not yet started are cancelled when the caller stops early.
    With one worker the jobs run in the caller's process (after `initializer`), with no process to start.
    """
    if workers == 1:
        if initializer is not None:
            initializer(*initargs)
        yield map(fn, jobs)
        return
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=initializer,
                               initargs=tuple(initargs))
    try:
        yield pool.map(fn, jobs)
    except BrokenProcessPool as exc:
        raise UserError(f"a worker process ({key}) died before its job finished: killed, or out of memory? "
                        f"({key}=1 runs the jobs in the stage's own process)") from exc
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
