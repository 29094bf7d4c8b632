"""Atomic outputs: nothing is left behind on failure, and files get normal permissions."""
from __future__ import annotations

import os
import stat

import pytest

from pipeline.io import atomic_dir, atomic_path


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


def test_load_params_protects_the_raw_data_folders(tmp_path) -> None:
    from pipeline.config import load_params
    from pipeline.io import protected

    try:
        load_params([])  # the default synthetic corpus: only paths.raw
        assert [p.name for p in protected()] == ["raw"]
        load_params(["data.source=zeggs", f"data.info_csv={tmp_path}/u/info.csv", f"data.raw_dir={tmp_path}/u/clean",
                     "data.extract=[]"])
        assert {p.name for p in protected()} == {"raw", "u", "clean"}
        load_params(["data.source=zeggs", "data.extract=[zeggs]", f"data.archive_dir={tmp_path}/z",
                     f"data.archive={tmp_path}/z/Zeggs_data.zip", f"data.raw_dir={tmp_path}/x/clean",
                     f"data.info_csv={tmp_path}/z/info.csv"])
        assert {p.name for p in protected()} == {"raw", "z"}  # the extracted copy is the extract stage's output
    finally:
        from pipeline.io import protect

        protect([])
