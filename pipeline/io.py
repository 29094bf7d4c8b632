"""Atomic file output: write to a temporary name beside the target, then rename.

A full disk, a quota, a file-size limit or a folder that cannot be written is the user's environment, not a
bug: it becomes a one-line UserError naming the output, and the previous output stays as it was (the
temporary is removed; the target is only ever replaced by a complete file).
"""
from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from pipeline.errors import UserError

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


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it to `path` only if the block succeeds."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    except OSError as err:
        raise (write_error(err, path) or err) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if tmp_path.exists():
            # mkstemp creates 0600 files; outputs get the usual permissions under the user's umask.
            os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    except BaseException as err:
        tmp_path.unlink(missing_ok=True)
        user = write_error(err, path)
        if user is not None:
            raise user from None
        raise


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a fresh temporary folder beside `path`; it replaces `path` only if the block succeeds."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    except OSError as err:
        raise (write_error(err, path) or err) from None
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
    except BaseException as err:
        shutil.rmtree(tmp, ignore_errors=True)
        user = write_error(err, path)
        if user is not None:
            raise user from None
        raise

