"""The release's split zip: extraction of its clean/ folder, zip slip refused, damage always a one-line UserError."""
from __future__ import annotations

import os
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.data import split_zip
from pipeline.errors import UserError
from tests.data.test_ingest import TAKES, damage, make_corpus

ROOT = Path(__file__).resolve().parents[2]
needs_zip = pytest.mark.skipif(shutil.which("zip") is None, reason="Info-ZIP `zip` not installed (apt-get install zip)")


def _split_zip(src_root: Path, out_dir: Path, *flags: str) -> Path:
    """Archive `src_root/Zeggs_data/` as Zeggs_data.zip split into 64 kB parts (.z01, .z02, ...)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    archive = out_dir / "Zeggs_data.zip"
    subprocess.run(["zip", "-q", "-r", "-s", "64k", *flags, str(archive), "Zeggs_data"], cwd=src_root, check=True)
    return archive


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@needs_zip
@pytest.mark.parametrize("flags", [(), ("-0",)], ids=["deflate", "stored"])
def test_split_zip_clean_folder_is_extracted_byte_for_byte(tmp_path: Path, flags: tuple[str, ...]) -> None:
    src = tmp_path / "src"
    clean, _ = make_corpus(src / "Zeggs_data")
    (src / "Zeggs_data" / "README.txt").write_text("outside clean/: not extracted\n")
    archive = _split_zip(src, tmp_path / "download", *flags)
    assert len(list(archive.parent.iterdir())) >= 3 and archive.with_suffix(".z02").exists()  # really spanned
    raw = tmp_path / "extracted" / "clean"
    assert split_zip.extract_clean(archive, raw) == 2 * len(TAKES)
    assert _tree(raw) == _tree(clean)


@needs_zip
def test_damaged_or_missing_parts(tmp_path: Path) -> None:
    src = tmp_path / "src"
    make_corpus(src / "Zeggs_data")
    archive = _split_zip(src, tmp_path / "download")
    z02 = archive.with_suffix(".z02")
    data = bytearray(z02.read_bytes())
    data[len(data) // 2: len(data) // 2 + 64] = bytes(64)  # zeroed block inside a compressed entry
    z02.write_bytes(bytes(data))
    raw = tmp_path / "extracted" / "clean"
    with pytest.raises(UserError, match="CRC|corrupt|local header") as err:
        split_zip.extract_clean(archive, raw)
    assert str(archive) in str(err.value)
    assert not raw.exists() and not list(raw.parent.iterdir())  # nothing half-extracted
    z02.unlink()  # now .z01 only: the archive says it has more parts
    with pytest.raises(UserError, match="parts"):
        split_zip.extract_clean(archive, raw)
    assert not raw.exists()


@needs_zip
def test_archive_without_clean_folder(tmp_path: Path) -> None:
    src = tmp_path / "src" / "Zeggs_data"
    src.mkdir(parents=True)
    (src / "notes.txt").write_text("x" * 1000)
    archive = _split_zip(tmp_path / "src", tmp_path / "download")
    with pytest.raises(UserError, match="no clean/ folder"):
        split_zip.extract_clean(archive, tmp_path / "raw")


@pytest.mark.parametrize("name", ["Zeggs_data/clean/../../evil.txt", "/abs/clean/evil.txt",
                                  "Zeggs_data/clean/sub/../../../evil.txt", "C:/Zeggs_data/clean/evil.txt",
                                  "Zeggs_data\\clean\\..\\..\\evil.txt"])
def test_zip_slip_is_refused_and_nothing_is_written(tmp_path: Path, name: str) -> None:
    archive = tmp_path / "download" / "Zeggs_data.zip"
    archive.parent.mkdir()
    with zipfile.ZipFile(archive, "w") as z:  # a one-part archive is a split archive of one part
        z.writestr("Zeggs_data/clean/001_Neutral_0_x_1_0.wav", b"fine")
        info = zipfile.ZipInfo("placeholder")
        info.filename = name  # ZipInfo normalises; set the raw member name as an attacker would
        z.writestr(info, b"escaped")
    dest = tmp_path / "work" / "extracted" / "clean"
    with pytest.raises(UserError, match="unsafe path") as err:
        split_zip.extract_clean(archive, dest)
    assert str(archive) in str(err.value)
    written = [p for p in tmp_path.rglob("*") if p.is_file() and p.parent != archive.parent]
    assert written == []


def test_extract_stage_cli(tmp_path: Path) -> None:
    archive = tmp_path / "raw" / "Zeggs_data.zip"
    archive.parent.mkdir()
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("Zeggs_data/clean/a.bvh", b"a")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = tmp_path / "extracted" / "clean"
    ok = subprocess.run([sys.executable, "-m", "pipeline.stages.extract", f"data.archive={archive}",
                         f"data.extract_dir={out}"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert (out / "a.bvh").read_bytes() == b"a"
    # extracting into the user's raw folder is refused by the write guard (data/raw is paths.raw)
    bad = subprocess.run([sys.executable, "-m", "pipeline.stages.extract", "data.source=zeggs", "data.extract=[zeggs]",
                          f"data.archive={archive}", f"data.archive_dir={archive.parent}",
                          f"data.extract_dir={archive.parent / 'clean'}"],
                         cwd=tmp_path, env=env, capture_output=True, text=True)
    assert bad.returncode == 2 and "refusing to write inside the raw-data folder" in bad.stderr, bad.stderr
    assert [line for line in bad.stderr.splitlines() if line.startswith("error:")][0].count("\n") == 0
    assert "Traceback" not in bad.stderr and sorted(p.name for p in archive.parent.iterdir()) == ["Zeggs_data.zip"]


# ------------------------------------------------------------------------------------------ damage, any kind
@pytest.fixture(scope="module")
def small_split(tmp_path_factory) -> dict[str, bytes]:
    """A small archive split into parts, as bytes per part name (written by Info-ZIP, or zipfile in one part)."""
    root = tmp_path_factory.mktemp("small")
    src = root / "src" / "Zeggs_data" / "clean"
    src.mkdir(parents=True)
    for i in range(4):
        (src / f"00{i}_Neutral_{i}_x_1_0.bvh").write_bytes(os.urandom(600) + b"HIERARCHY" * 500)
    out = root / "out"
    if shutil.which("zip"):
        archive = _split_zip(root / "src", out)
    else:
        out.mkdir()
        archive = out / "Zeggs_data.zip"
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
            for p in sorted(src.iterdir()):
                z.write(p, f"Zeggs_data/clean/{p.name}")
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_truncated_or_bit_flipped_archive_is_a_user_error(small_split, tmp_path_factory, data) -> None:
    work = tmp_path_factory.mktemp("damaged")
    name = data.draw(st.sampled_from(sorted(small_split)), label="part")
    parts = dict(small_split)
    parts[name] = damage(parts[name], data)
    for part, content in parts.items():
        (work / part).write_bytes(content)
    dest = work / "extracted" / "clean"
    try:
        split_zip.extract_clean(work / "Zeggs_data.zip", dest)
    except UserError as err:
        assert "Zeggs_data.zip" in str(err) and "\n" not in str(err)
        assert not dest.exists()
    else:  # a flip that only touched bytes nothing reads (a comment, a time stamp): every file still intact
        assert dest.is_dir()


def test_damage_struct_fields_are_user_errors(small_split, tmp_path: Path) -> None:
    """The end record's entry count and directory size pushed to their maximum: a UserError, not struct.error."""
    last = bytearray(small_split["Zeggs_data.zip"])
    at = last.rfind(struct.pack("<I", 0x06054B50))
    last[at + 10: at + 16] = b"\xff\xff\xff\xff\xff\xff"
    for part, content in small_split.items():
        (tmp_path / part).write_bytes(bytes(last) if part == "Zeggs_data.zip" else content)
    with pytest.raises(UserError, match="Zeggs_data.zip"):
        split_zip.extract_clean(tmp_path / "Zeggs_data.zip", tmp_path / "out")
