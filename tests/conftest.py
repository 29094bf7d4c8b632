"""Shared test fixtures: where the read-only reference material lives, skipping cleanly when it is absent."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from pipeline.audio import warm_librosa

# Loaded by pytest's main process before xdist starts its workers: librosa's numba cache is written once,
# not by two workers at the same time (which can leave a cache that segfaults when loaded).
warm_librosa()

ROOT = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("ZEGGS_SHARED", ROOT.parent / "shared"))


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"reference material not available: {path}")
    return path


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """../shared (the paper, the authors' metadata, real test files)."""
    return _need(SHARED)


@pytest.fixture(scope="session")
def official_dir() -> Path:
    """../shared/zeggs-official: the authors' released metadata (read only, never copied)."""
    return _need(SHARED / "zeggs-official")


@pytest.fixture(scope="session")
def realdata_dir() -> Path:
    """../shared/realdata: real third-party BVH and speech files."""
    return _need(SHARED / "realdata")


@pytest.fixture(autouse=True)
def _restore_denormals():
    """Generation entry points flush denormals process-wide; later tests in the worker need IEEE floats."""
    yield
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_flush_denormal(False)
