"""Shared test fixtures: where the read-only reference material lives, skipping cleanly when it is absent."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from pipeline.audio import warm_librosa

# Loaded by pytest's main process before xdist starts its workers: librosa's numba cache is written once,
# not by two workers at the same time (which can leave a cache that segfaults when loaded).
warm_librosa()

# Property tests: a CI-sized run by default; HYPOTHESIS_PROFILE=long for a deeper local run. The deadline
# catches a reader gone quadratic, with room for this loaded 2-core machine; the example database lives in
# .hypothesis/ (git-ignored), never in the repository.
settings.register_profile("ci", max_examples=100, deadline=5000,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("long", max_examples=2000, deadline=20000,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

ROOT = Path(__file__).resolve().parent.parent

# The whole-pipeline files go out first (pyproject.toml sets `--no-loadscope-reorder`: pytest-xdist >= 3.5
# would otherwise hand `--dist loadfile` work out most tests first, and these files have one to four tests).
# The default pipeline's `dvc repro` (about 500 s in CI) then runs on one worker while the other takes the
# rest; started last, it ran alone at the end and set the run's length (727 s of tests, README "Tests").
# Matched by file name, wherever it lives.
LONGEST_FIRST = ("test_pipeline_e2e.py", "test_realdata_e2e.py", "test_fault_kill.py")


def pytest_collection_modifyitems(config, items) -> None:
    """Put the longest test files first (stable: every other test keeps its order)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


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
