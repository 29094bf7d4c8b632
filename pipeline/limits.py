"""Size bounds on user input (conf/limits/default.yaml): every reader checks a file here before reading it.

A file beyond its bound, or a path that is not a regular file (a FIFO would block the read forever, /dev/zero
would never end), is refused with a one-line UserError naming it. `stage_config` installs the `limits` node of
params.yaml; tools that read no params.yaml use conf/limits/default.yaml as it is.
"""
from __future__ import annotations

import functools
import os
import stat
from pathlib import Path
from typing import Any, Mapping

from omegaconf import OmegaConf

from pipeline.errors import UserError
from pipeline.locations import CONF_DIR

_FILE = "limits/default.yaml"
_current: dict[str, Any] | None = None


@functools.cache
def _defaults() -> dict[str, Any]:
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / _FILE), resolve=True)  # type: ignore[return-value]


def install(node: Mapping[str, Any] | None) -> None:
    """Use `node` (params.yaml's `limits`) instead of conf/limits/default.yaml; None restores the defaults."""
    global _current
    _current = None if node is None else {**_defaults(), **dict(node)}


def limits() -> dict[str, Any]:
    """The bounds in force."""
    return _current if _current is not None else _defaults()


def max_bytes(kind: str) -> int:
    """The largest file of `kind` (a key of limits.max_file_mb) a reader accepts, in bytes."""
    table = limits()["max_file_mb"]
    if kind not in table:
        raise KeyError(f"conf/{_FILE} has no max_file_mb.{kind}")
    return int(float(table[kind]) * 1e6)


def check_file(path: str | Path, kind: str) -> int:
    """UserError unless `path` is a regular file within the bound of `kind`; returns its size in bytes."""
    path = Path(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise UserError("file not found", path) from None
    except OSError as err:
        raise UserError(f"cannot read file ({err.strerror})", path) from None
    if stat.S_ISDIR(info.st_mode):
        raise UserError("is a directory, expected a file", path)
    if not stat.S_ISREG(info.st_mode):  # a FIFO, socket or device: reading it may block or never end
        raise UserError("is not a regular file", path)
    limit = max_bytes(kind)
    if info.st_size > limit:
        raise UserError(f"is {info.st_size / 1e6:.1f} MB, beyond the {limit / 1e6:g} MB accepted for a {kind} file "
                        f"(limits.max_file_mb.{kind} in conf/{_FILE})", path)
    return info.st_size


def check_override(text: str) -> None:
    """UserError for a command-line override longer than limits.max_override_chars."""
    limit = int(limits()["max_override_chars"])
    if len(text) > limit:
        raise UserError(f"an override of {len(text)} characters ({text[:40]!r}...) is beyond the {limit} accepted "
                        f"(limits.max_override_chars in conf/{_FILE})")


def check_audio_length(frames: int, sample_rate: int, path: str | Path) -> None:
    """UserError when a header claims more audio than limits.max_audio_minutes (before it is decoded)."""
    limit = float(limits()["max_audio_minutes"])
    if sample_rate > 0 and frames / sample_rate > 60.0 * limit:
        raise UserError(f"header claims {frames / sample_rate / 60:.0f} minutes of audio, beyond the {limit:g} "
                        f"accepted (limits.max_audio_minutes in conf/{_FILE})", path)
