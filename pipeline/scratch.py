"""Scratch folders: a stage's short-lived files, kept off the disk where a memory-backed folder has room."""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from pipeline.io import _private_folder


def _free_mb(folder: Path) -> float:
    try:
        return shutil.disk_usage(folder).free / 2**20
    except OSError:
        return 0.0


@contextlib.contextmanager
def scratch_dir(base: str | Path | None, name: str, fallback: Path, min_free_mb: float) -> Iterator[Path]:
    """A private folder for short-lived files, removed when the block ends.

    It lies under `base` (a memory-backed /dev/shm spares the disk) while `base` is a writable folder with
    `min_free_mb` free, else in the folder `fallback` (an output's own temporary folder). Under `base` it is
    named as pipeline.io names its temporaries, with host and pid, so that the next writer sweeps the folder
    of one that was killed: a tmpfs is not cleared until the machine restarts.
    """
    folder = None
    if base is not None:
        root = Path(base)
        if root.is_dir() and os.access(root, os.W_OK | os.X_OK) and _free_mb(root) >= min_free_mb:
            folder = _private_folder(root / name)
    if folder is None:
        folder = Path(tempfile.mkdtemp(prefix="scratch-", dir=fallback))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)
