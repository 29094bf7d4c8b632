"""The one exception type for a user's mistake (bad file, bad option): reported as one line, no traceback."""
from __future__ import annotations

from pathlib import Path


class UserError(Exception):
    """A problem with the user's input; the message names the file and what is wrong."""

    def __init__(self, message: str, path: str | Path | None = None) -> None:
        self.path = None if path is None else str(path)
        super().__init__(f"{self.path}: {message}" if self.path else message)


def reason(err: BaseException, limit: int = 120) -> str:
    """The first line of an exception's message for a one-line UserError (its type when the message is empty)."""
    lines = str(err).strip().splitlines()
    return (lines[0] if lines else type(err).__name__)[:limit]
