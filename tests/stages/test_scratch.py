"""Scratch folders (pipeline.scratch): under the memory-backed base while it has room, else in the fallback;
always removed, and a killed writer's folder swept by the next one."""
from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from pipeline.scratch import scratch_dir


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_under_the_base_removed_after_and_a_killed_writers_folder_swept(tmp_path) -> None:
    base, fallback = tmp_path / "shm", tmp_path / "out"
    base.mkdir()
    fallback.mkdir()
    stale = base / f".rows.tmp-{socket.gethostname()}-{_dead_pid()}-abc"
    stale.mkdir()
    (stale / "001.anim").write_bytes(b"x" * 10)
    with scratch_dir(base, "rows", fallback, min_free_mb=0) as folder:
        assert folder.parent == base and folder.name.startswith(".rows.tmp-")
        (folder / "a.raw").write_bytes(b"y")
        assert not stale.exists()
    assert list(base.iterdir()) == [] and list(fallback.iterdir()) == []


@pytest.mark.parametrize("case", ["missing", "full", "none"])
def test_the_fallback_when_the_base_cannot_take_it(tmp_path, case) -> None:
    base, fallback = tmp_path / "shm", tmp_path / "out"
    fallback.mkdir()
    if case != "missing":
        base.mkdir()
    free = 1e12 if case == "full" else 0  # more free space than any disk has
    with pytest.raises(RuntimeError, match="inside"):
        with scratch_dir(None if case == "none" else base, "rows", fallback, min_free_mb=free) as folder:
            assert folder.parent == fallback
            (folder / "a.raw").write_bytes(b"y")
            raise RuntimeError("inside")  # removed on an error too
    assert list(fallback.iterdir()) == []
    assert not base.exists() or list(base.iterdir()) == []
