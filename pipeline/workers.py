"""How many worker processes a stage starts (`features.workers`, `synth.workers`, `generate.stage.workers`)."""
from __future__ import annotations

from typing import Any

from pipeline.errors import UserError


def worker_count(value: Any, key: str, jobs: int) -> int:
    """The setting `key` (a whole number >= 1) capped at one process per job; a one-line UserError otherwise."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise UserError(f"{key} must be a whole number of processes, at least 1, not {value!r}")
    return max(1, min(value, jobs))
