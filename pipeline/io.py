"""Atomic file output: write to a temporary name beside the target, then rename.

Every output goes through `atomic_path` / `atomic_dir`, so this is also where the user's raw data is
guarded: `protect` names the folders that no stage may write inside (docs/ARCHITECTURE.md, "Data on disk"),
and a write there is refused with a UserError before anything is created.

A full disk, a quota, a file-size limit or a folder that cannot be written is the user's environment, not a
bug: it becomes a one-line UserError naming the output, and the previous output stays as it was (the
temporary is removed; the target is only ever replaced by a complete file).
"""
from __future__ import annotations

import contextlib
import errno
import os
import shutil
import socket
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

# errno values that mean "this place cannot take the output" (as opposed to a bug in the writer)
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM})


def write_error(err: BaseException, path: str | Path | None) -> UserError | None:
    """The one-line UserError for an output that could not be written, or None if `err` is something else.

    torch.save reports a failed write as a RuntimeError from its C++ stream writer, without an errno.
    """
    if isinstance(err, OSError) and err.errno in WRITE_ERRNOS:
        return UserError(f"cannot write output ({err.strerror or os.strerror(err.errno)})", path)
    if isinstance(err, RuntimeError) and "write failed" in str(err).lower():
        return UserError("cannot write output (the write failed: disk full or quota exceeded?)", path)
    return None


def _tmp_prefix(path: Path) -> str:
    """Temporary names say whose they are (host and pid), so that a later writer can sweep a killed one's."""
    return f".{path.name}.tmp-{socket.gethostname()}-{os.getpid()}-"


def _sweep_stale(path: Path) -> None:
    """Remove temporaries of `path` left by processes of this host that no longer run (SIGKILL, power loss).

    Another host's temporaries (a shared file system) and a live process's are left alone.
    """
    head = f".{path.name}.tmp-{socket.gethostname()}-"
    try:
        entries = [e for e in path.parent.iterdir() if e.name.startswith(head)]
    except OSError:
        return
    for entry in entries:
        pid = entry.name[len(head):].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid() or _alive(int(pid)):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
    old = path.with_name(f".{path.name}.old")  # atomic_dir killed between its two renames
    if old.exists() and path.exists():
        shutil.rmtree(old, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _private_folder(path: Path) -> Path:
    """A fresh temporary folder beside `path` (after the raw-data guard and a sweep of killed writers' ones)."""
    check_writable(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _sweep_stale(path)
        return Path(tempfile.mkdtemp(prefix=_tmp_prefix(path), dir=path.parent))
    except OSError as err:
        raise (write_error(err, path) or err) from None


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it to `path` only if the block succeeds.

    The temporary file has the target's own name, inside a private folder beside it: writers that record
    their file name (torch.save names its zip records after it) then give the same bytes as a direct write,
    so that an output is byte-identical from run to run.
    """
    path = Path(path)
    tmp_dir = _private_folder(path)
    tmp_path = tmp_dir / path.name
    try:
        yield tmp_path
        if tmp_path.exists():
            # outputs get the usual permissions under the user's umask, whatever the writer chose
            os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
        tmp_dir.rmdir()
    except BaseException as err:
        shutil.rmtree(tmp_dir, ignore_errors=True)
        user = write_error(err, path)
        if user is not None:
            raise user from None
        raise


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a fresh temporary folder beside `path`; it replaces `path` only if the block succeeds."""
    path = Path(path)
    tmp = _private_folder(path)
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
            # a writer killed between the two renames above left the previous folder here
            shutil.rmtree(path.with_name(f".{path.name}.old"), ignore_errors=True)
    except BaseException as err:
        shutil.rmtree(tmp, ignore_errors=True)
        user = write_error(err, path)
        if user is not None:
            raise user from None
        raise



@contextlib.contextmanager
def staged_files(folder: str | Path, prefix: str = ".staged.") -> Iterator[Path]:
    """A scratch folder inside `folder`; the files written there move into `folder` only if the block succeeds.

    Unlike `atomic_dir`, the folder itself is kept: other files in it (earlier takes, other outputs) stay.
    Each file is replaced by one rename, so a reader sees either the old file or the new one.
    """
    folder = Path(folder)
    try:
        check_writable(folder)
        folder.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=prefix, suffix=".tmp", dir=folder))
    except OSError as err:
        raise (write_error(err, folder) or err) from None
    try:
        yield tmp
        for item in sorted(tmp.iterdir()):
            os.replace(item, folder / item.name)
    except (OSError, RuntimeError) as err:
        user = write_error(err, folder)  # a full disk or a read-only folder: one line naming it
        if user is None:
            raise
        raise user from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
