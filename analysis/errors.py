"""Plumbing of the analysis package: one-line user errors, the CLI wrapper and atomic output.

These are the project's own `pipeline.errors`, `pipeline.cli` and `pipeline.io`, which import only the
standard library: `analysis` shares them without pulling in torch or any of the motion/model code.
"""
from __future__ import annotations

from pipeline.cli import entry_point
from pipeline.errors import UserError, reason
from pipeline.io import atomic_dir, atomic_path, staged_files, write_error

__all__ = ["UserError", "atomic_dir", "atomic_path", "entry_point", "reason", "staged_files", "write_error"]
