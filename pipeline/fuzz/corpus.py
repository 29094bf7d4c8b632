"""Fuzz targets of the real-data ingest: the release's zip archive (`extract` stage) and `info.csv` (`ingest`).

info.csv is read against a small valid corpus of takes (BVH + WAV) made once per process; the archive is a
single-part zip in the release's layout (`Zeggs_data/clean/...`), read by the same spanned-archive reader.
"""
from __future__ import annotations

import atexit
import dataclasses
import functools
import io
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np

INFO_HEADER = ("audio_filename,audio_start_time,audio_end_time,audio_duration,anim_bvh,style,capture_session,"
               "validation")
TAKES = (("001_Neutral_0", "Neutral", "FALSE", 70), ("002_Neutral_1", "Neutral", "TRUE", 64),
         ("003_Happy_0", "Happy", "FALSE", 80))
STYLES = ("Happy", "Neutral", "Sad")
FPS = 60.0
RATE = 16000
# conf/data/zeggs.yaml's tolerances
SHORTFALL_S = 0.5
OFFSET_DIFF_CM = 1e-3


@functools.cache
def corpus() -> Path:
    """A folder of valid takes in the release's naming (`NNN_Style_K_x_1_0.bvh/.wav`), removed at exit."""
    import soundfile as sf

    from pipeline.motion import bvh as bvh_mod
    from pipeline.motion.bvh_bench import synthetic_bvh

    root = Path(tempfile.mkdtemp(prefix="fuzz-corpus."))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    base = synthetic_bvh(4, max(f for *_, f in TAKES), seed=0, fps=FPS)
    rng = np.random.default_rng(4)
    for take, _, _, frames in TAKES:
        clip = dataclasses.replace(base, motion=base.motion[:frames].copy())
        bvh_mod.write_bvh(root / f"{take}_x_1_0.bvh", clip, precision=4)
        sf.write(root / f"{take}_x_1_0.wav", 0.1 * rng.standard_normal(int(frames / FPS * RATE)), RATE,
                 subtype="PCM_16")
    return root


@functools.cache
def info_seeds() -> tuple[bytes, ...]:
    """The corpus's info.csv as the release writes it (CRLF, mirrored rows) and a minimal LF one."""
    full = [INFO_HEADER]
    for take, style, flag, frames in TAKES:
        for suffix in ("", "_mirror"):
            full.append(f"{take}.wav,0.0,{frames / FPS:.3f},{frames / FPS:.3f},{take}{suffix}.bvh,{style},1,{flag}")
    small = ["audio_filename,anim_bvh,style,validation"] + [f"{t}.wav,{t}.bvh,{s},{v}" for t, s, v, _ in TAKES[:2]]
    return ("\r\n".join(full).encode() + b"\r\n", "\n".join(small).encode() + b"\n")


def read_info_case(path: Path) -> None:
    """The ingest stage's manifest from a (mutated) info.csv: every take listed, its files in the corpus folder."""
    from pipeline.data.ingest import MANIFEST_COLUMNS, build_manifest
    from pipeline.errors import UserError
    from pipeline.fuzz.targets import Finding, _require

    root = corpus()
    try:
        table = build_manifest(root, path, list(STYLES), FPS, SHORTFALL_S, OFFSET_DIFF_CM)
    except UserError as err:
        if str(path) not in str(err) and str(root) not in str(err):
            raise Finding(f"info_csv: error names neither info.csv nor the corpus: {err}") from None
        raise
    _require(list(table.columns[: len(MANIFEST_COLUMNS)]) == MANIFEST_COLUMNS, f"columns {list(table.columns)}")
    _require(len(table) >= 1 and table["take"].is_unique, "takes")
    _require(set(table["style"]) <= set(STYLES), "styles")
    inside = all(Path(p).resolve().parent == root.resolve() for p in (*table["bvh"], *table["wav"]))
    _require(inside, "a take's file outside the corpus folder")
    _require(bool((table["frames"] > 0).all()), "frames")


# ------------------------------------------------------------------------------------------------ archive

@functools.cache
def archive_seeds() -> tuple[bytes, ...]:
    """The release's archive layout (clean/ and another folder), deflated and stored."""
    rng = np.random.default_rng(5)
    members = {f"Zeggs_data/clean/00{i}_Neutral_{i}_x_1_0.bvh": b"HIERARCHY\n" * 40 + rng.bytes(200)
               for i in range(3)}
    members["Zeggs_data/clean/001_Neutral_0_x_1_0.wav"] = rng.bytes(700)
    members["Zeggs_data/info.csv"] = b"audio_filename,anim_bvh,style,validation\n"
    out = []
    for method in (zipfile.ZIP_DEFLATED, zipfile.ZIP_STORED):
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", method) as z:
            z.writestr(zipfile.ZipInfo("Zeggs_data/clean/", date_time=(2022, 1, 1, 0, 0, 0)), b"")
            for name, raw in members.items():
                z.writestr(zipfile.ZipInfo(name, date_time=(2022, 1, 1, 0, 0, 0)), raw, compress_type=method)
        out.append(buf.getvalue())
    return tuple(out)


def read_archive_case(path: Path) -> None:
    """The extract stage: clean/ extracted whole into its folder and nowhere else, or refused with nothing left."""
    from pipeline.data.split_zip import extract_clean
    from pipeline.errors import UserError
    from pipeline.fuzz.targets import _require

    work = path.parent / "extract"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    dest = work / "clean"
    around = sorted(p.name for p in path.parent.iterdir())
    try:
        n = extract_clean(path, dest)
    except UserError:
        _require(not dest.exists(), "a refused archive left its extraction folder")
        raise
    finally:
        _require(sorted(p.name for p in path.parent.iterdir()) == around, "wrote beside the extraction folder")
        _require(sorted(p.name for p in work.iterdir()) in ([], ["clean"]), "wrote beside the clean folder")
    files = [p for p in dest.rglob("*") if p.is_file()]
    _require(len(files) == n and all(dest.resolve() in p.resolve().parents for p in files), "extracted files")
