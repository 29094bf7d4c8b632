"""Atomic outputs: nothing is left behind on failure, and files get normal permissions."""
from __future__ import annotations

import os
import stat

import pytest

from pipeline.io import atomic_dir, atomic_path, staged_files


def test_atomic_path_renames_on_success_with_normal_mode(tmp_path) -> None:
    target = tmp_path / "out.txt"
    with atomic_path(target) as tmp:
        tmp.write_text("hello")
        assert not target.exists()
    assert target.read_text() == "hello"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~mask
    assert list(tmp_path.iterdir()) == [target]


def test_atomic_path_leaves_nothing_on_failure(tmp_path) -> None:
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_atomic_dir_replaces_only_on_success(tmp_path) -> None:
    target = tmp_path / "folder"
    target.mkdir()
    (target / "old.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_dir(target) as tmp:
            (tmp / "new.txt").write_text("new")
            raise RuntimeError("boom")
    assert [p.name for p in target.iterdir()] == ["old.txt"]
    with atomic_dir(target) as tmp:
        (tmp / "new.txt").write_text("new")
    assert [p.name for p in target.iterdir()] == ["new.txt"]
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o777 & ~mask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]


def test_staged_files_move_in_only_on_success_and_keep_the_folders_other_files(tmp_path) -> None:
    target = tmp_path / "folder"
    target.mkdir()
    (target / "other.txt").write_text("other")
    (target / "take.bvh").write_text("old")
    with pytest.raises(RuntimeError):
        with staged_files(target) as tmp:
            (tmp / "take.bvh").write_text("new")
            raise RuntimeError("boom")
    assert sorted(p.name for p in target.iterdir()) == ["other.txt", "take.bvh"]
    assert (target / "take.bvh").read_text() == "old"
    with staged_files(target) as tmp:
        (tmp / "take.bvh").write_text("new")
        (tmp / "take.npy").write_text("npy")
    assert sorted(p.name for p in target.iterdir()) == ["other.txt", "take.bvh", "take.npy"]
    assert (target / "take.bvh").read_text() == "new" and (target / "other.txt").read_text() == "other"


def test_writes_inside_a_protected_folder_are_refused(tmp_path) -> None:
    from pipeline.errors import UserError
    from pipeline.io import protect

    raw = tmp_path / "data" / "raw"
    (raw / "zeggs").mkdir(parents=True)
    (raw / "zeggs" / "info.csv").write_text("user's\n")
    protect([raw])
    try:
        for target in (raw / "zeggs" / "info.csv", raw / "zeggs" / "clean", raw):
            with pytest.raises(UserError, match="refusing to write inside the raw-data folder") as err:
                with atomic_path(target) as tmp:
                    tmp.write_text("overwritten")
            assert str(target) in str(err.value) and "\n" not in str(err.value)
            with pytest.raises(UserError, match="raw-data folder"):
                with atomic_dir(target):
                    pass
        with atomic_path(tmp_path / "data" / "processed" / "x.csv") as tmp:  # beside it is fine
            tmp.write_text("ok")
    finally:
        protect([])
    assert sorted(p.name for p in raw.rglob("*")) == ["info.csv", "zeggs"]
    assert (raw / "zeggs" / "info.csv").read_text() == "user's\n"


def test_stage_config_protects_the_raw_data_folders(tmp_path) -> None:
    from pipeline.config import stage_config
    from pipeline.io import protected

    try:
        stage_config([], ["paths"])  # the default synthetic corpus: only paths.raw
        assert [p.name for p in protected()] == ["raw"]
        stage_config(["data.source=zeggs", f"data.info_csv={tmp_path}/u/info.csv", f"data.raw_dir={tmp_path}/u/clean",
                      "data.extract=[]"], ["paths"])
        assert {p.name for p in protected()} == {"raw", "u", "clean"}
        stage_config(["data.source=zeggs", "data.extract=[zeggs]", f"data.archive_dir={tmp_path}/z",
                      f"data.archive={tmp_path}/z/Zeggs_data.zip", f"data.raw_dir={tmp_path}/x/clean",
                      f"data.info_csv={tmp_path}/z/info.csv"], ["paths"])
        assert {p.name for p in protected()} == {"raw", "z"}  # the extracted copy is the extract stage's output
    finally:
        from pipeline.io import protect

        protect([])

# ------------------------------------------------------------------- full disks and read-only places

import errno  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from pipeline.errors import UserError  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _enospc(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES])
def test_atomic_path_write_failure_is_a_user_error_and_keeps_the_old_file(tmp_path, code) -> None:
    target = tmp_path / "out.txt"
    target.write_text("previous")
    with pytest.raises(UserError) as err:
        with atomic_path(target) as tmp:
            tmp.write_text("half")       # what got written before the disk filled up
            raise OSError(code, os.strerror(code))
    assert str(err.value) == f"{target}: cannot write output ({os.strerror(code)})"
    assert target.read_text() == "previous" and list(tmp_path.iterdir()) == [target]


def test_atomic_dir_write_failure_is_a_user_error_and_keeps_the_old_folder(tmp_path) -> None:
    target = tmp_path / "folder"
    target.mkdir()
    (target / "old.txt").write_text("old")
    with pytest.raises(UserError, match="No space left on device"):
        with atomic_dir(target) as tmp:
            (tmp / "a.npy").write_bytes(b"partial")
            _enospc()
    assert [p.name for p in target.iterdir()] == ["old.txt"] and (target / "old.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]


def test_staged_files_write_failure_is_a_user_error_and_keeps_the_old_file(tmp_path) -> None:
    target = tmp_path / "folder"
    target.mkdir()
    (target / "take.bvh").write_text("old")
    with pytest.raises(UserError, match="No space left on device"):
        with staged_files(target) as tmp:
            (tmp / "take.bvh").write_text("partial")
            _enospc()
    assert [p.name for p in target.iterdir()] == ["take.bvh"] and (target / "take.bvh").read_text() == "old"


def test_torch_write_failure_is_a_user_error(tmp_path) -> None:
    """torch.save reports a failed write as RuntimeError('... file write failed'), without an errno."""
    target = tmp_path / "checkpoint.pt"
    target.write_bytes(b"previous")
    with pytest.raises(UserError, match="cannot write output"):
        with atomic_path(target):
            raise RuntimeError("[enforce fail at inline_container.cc:778] . PytorchStreamWriter failed writing "
                               "file data/0: file write failed")
    assert target.read_bytes() == b"previous"


def test_other_errors_are_not_disguised_as_write_errors(tmp_path) -> None:
    with pytest.raises(ValueError):
        with atomic_path(tmp_path / "x.txt"):
            raise ValueError("a bug")
    with pytest.raises(FileNotFoundError):
        with atomic_path(tmp_path / "y.txt"):
            raise FileNotFoundError(errno.ENOENT, "input missing", "in.txt")


@pytest.fixture
def small_fs(tmp_path):
    """A 256 KiB tmpfs at tmp_path/fs (root with mount rights only; skipped elsewhere), unmounted after."""
    mnt = tmp_path / "fs"
    mnt.mkdir()
    run = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)], capture_output=True)
    if run.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {run.stderr.decode().strip()[:80]}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _fill(folder: Path) -> None:
    """Fill the file system of `folder` up to the last byte."""
    fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        for size in (65536, 4096, 1):
            try:
                while True:
                    os.write(fd, b"\0" * size)
            except OSError as err:
                assert err.errno == errno.ENOSPC
    finally:
        os.close(fd)


def _bvh_tool(src: Path, dst: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "pipeline.commands.bvh", f"input={src}", f"output={dst}"], env=env,
                          capture_output=True, text=True, timeout=120)


def _sample_bvh(path: Path) -> None:
    from pipeline.motion.bvh import write_bvh
    from pipeline.motion.bvh_bench import synthetic_bvh

    write_bvh(path, synthetic_bvh(8, 400, seed=3))


def _errors(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if " INFO " not in ln]


def test_cli_on_a_full_disk_says_so_in_one_line_and_keeps_the_old_output(tmp_path, small_fs) -> None:
    src = tmp_path / "in.bvh"
    _sample_bvh(src)
    out = small_fs / "out.bvh"
    out.write_text("previous output\n")
    _fill(small_fs)
    proc = _bvh_tool(src, out)
    assert proc.returncode == 2, proc.stderr
    assert _errors(proc.stderr) == [f"error: {out}: cannot write output (No space left on device)"]
    assert out.read_text() == "previous output\n"
    assert sorted(p.name for p in small_fs.iterdir()) == ["filler", "out.bvh"]


def test_analysis_on_a_full_disk_keeps_every_previous_table(tmp_path, small_fs) -> None:
    ratings = ROOT / "tests" / "analysis" / "r" / "one_factor" / "ratings.csv"
    out = small_fs / "stats"
    out.mkdir()
    (out / "descriptives.csv").write_text("previous\n")
    _fill(small_fs)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "pipeline.commands.analysis", f"ratings={ratings}", f"out={out}"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = _errors(proc.stderr)
    assert lines == [f"error: {out}: cannot write output (No space left on device)"]
    assert [p.name for p in out.iterdir()] == ["descriptives.csv"]
    assert (out / "descriptives.csv").read_text() == "previous\n"


def test_cli_into_a_read_only_folder_says_so_in_one_line(tmp_path, small_fs) -> None:
    src = tmp_path / "in.bvh"
    _sample_bvh(src)
    out = small_fs / "out.bvh"
    out.write_text("previous output\n")
    remount = subprocess.run(["mount", "-o", "remount,ro", str(small_fs)], capture_output=True)
    assert remount.returncode == 0, remount.stderr
    proc = _bvh_tool(src, out)
    assert proc.returncode == 2, proc.stderr
    assert _errors(proc.stderr) == [f"error: {out}: cannot write output (Read-only file system)"]
    assert out.read_text() == "previous output\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a mode-0555 folder anyway")
def test_cli_into_an_unwritable_folder_says_so_in_one_line(tmp_path) -> None:
    src = tmp_path / "in.bvh"
    _sample_bvh(src)
    folder = tmp_path / "locked"
    folder.mkdir()
    out = folder / "out.bvh"
    out.write_text("previous output\n")
    folder.chmod(0o555)
    try:
        proc = _bvh_tool(src, out)
    finally:
        folder.chmod(0o755)
    assert proc.returncode == 2
    assert _errors(proc.stderr) == [f"error: {out}: cannot write output (Permission denied)"]
    assert out.read_text() == "previous output\n"
    assert np.array_equal(sorted(p.name for p in folder.iterdir()), ["out.bvh"])


def test_a_killed_writers_temporaries_are_swept_by_the_next_write(tmp_path) -> None:
    """SIGKILL leaves `.name.tmp-HOST-PID-*` behind; the next write of the same target removes it."""
    import signal
    import textwrap

    target = tmp_path / "out.bin"
    folder = tmp_path / "folder"
    code = textwrap.dedent(f"""
        import os, signal
        from pipeline.io import atomic_dir, atomic_path, staged_files
        with atomic_dir({str(folder)!r}) as d:
            (d / "half").write_text("x")
            with atomic_path({str(target)!r}) as tmp:
                tmp.write_bytes(b"half")
                os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == -signal.SIGKILL
    left = sorted(p.name for p in tmp_path.iterdir())
    assert len(left) == 2 and all(".tmp-" in n for n in left) and not target.exists()
    # a live process's temporaries are never touched
    live = tmp_path / f".out.bin.tmp-{__import__('socket').gethostname()}-{os.getppid()}-abc.bin"
    live.write_bytes(b"someone else is writing")
    with atomic_path(target) as tmp:
        tmp.write_bytes(b"whole")
    with atomic_dir(folder) as d:
        (d / "whole").write_text("y")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, "folder", "out.bin"])
    assert target.read_bytes() == b"whole" and [p.name for p in folder.iterdir()] == ["whole"]


def test_atomic_path_gives_the_bytes_of_a_direct_write(tmp_path) -> None:
    """torch.save names its zip records after the file: a random temporary name made checkpoints differ."""
    import torch

    state = {"w": torch.arange(6.0).reshape(2, 3), "step": 3}
    direct = tmp_path / "direct" / "checkpoint.pt"
    direct.parent.mkdir()
    torch.save(state, direct)
    for k in range(2):
        target = tmp_path / f"run{k}" / "checkpoint.pt"
        with atomic_path(target) as tmp:
            torch.save(state, tmp)
        assert target.read_bytes() == direct.read_bytes()
        assert [p.name for p in target.parent.iterdir()] == ["checkpoint.pt"]
