"""Atomic file output: write to a temporary name beside the target, then rename.

Every output goes through `atomic_path` / `atomic_dir`, so this is also where the user's raw data is
guarded: `protect` names the folders that no stage may write inside (docs/ARCHITECTURE.md, "Data on disk"), and a write there is refused with a UserError before anything is created.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

from pipeline.errors import UserError

# Folders of the user's data (resolved): nothing under them is ever written. Set by `protect`.
_READ_ONLY: tuple[Path, ...] = ()


def protect(folders: Iterable[str | Path]) -> None:
    """Make `folders` (and everything under them) read-only for this process's atomic writes."""
    global _READ_ONLY
    _READ_ONLY = tuple(sorted({Path(f).expanduser().resolve() for f in folders if f}))


def protected() -> tuple[Path, ...]:
    """The folders `protect` made read-only."""
    return _READ_ONLY


def raw_data_folders(cfg: Mapping[str, Any]) -> list[str]:
    """The user's data folders of a params.yaml: `paths.raw`, and for real data its info.csv's and archive's
    folders and the take folder itself unless a pipeline stage extracts it (`data.extract`)."""
    data = cfg.get("data") or {}
    folders = [(cfg.get("paths") or {}).get("raw")]
    if data.get("source", "synthetic") != "synthetic":
        if data.get("info_csv"):
            folders.append(str(Path(data["info_csv"]).parent))
        if data.get("extract"):
            folders += [data.get("archive_dir"), str(Path(data["archive"]).parent) if data.get("archive") else None]
        else:
            folders.append(data.get("raw_dir"))
    return [f for f in folders if f]


def check_writable(path: str | Path) -> None:
    """UserError if `path` lies inside a folder that `protect` made read-only (the user's raw data)."""
    target = Path(path).expanduser().resolve()
    for folder in _READ_ONLY:
        if target == folder or folder in target.parents:
            raise UserError(f"refusing to write inside the raw-data folder {folder} (the user's data is "
                            "read-only to the pipeline: write outputs elsewhere)", path)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it to `path` only if the block succeeds."""
    path = Path(path)
    check_writable(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if tmp_path.exists():
            # mkstemp creates 0600 files; outputs get the usual permissions under the user's umask.
            os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a fresh temporary folder beside `path`; it replaces `path` only if the block succeeds."""
    path = Path(path)
    check_writable(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        # mkdtemp creates 0700 folders; outputs get the usual permissions under the user's umask.
        os.chmod(tmp, 0o777 & ~_umask())
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
