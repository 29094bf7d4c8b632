"""The DVC `ingest` stage: validate every BVH/WAV take listed in info.csv and write the take manifest.

`python -m pipeline.data.ingest [key=value ...]` reads `data.*` and `paths.processed` from params.yaml.
The raw folder is the synthetic corpus by default, or the real ZEGGS `clean/` folder (`data=zeggs`: the
`extract@zeggs` stage's copy of the split archive's; `data=zeggs_clean`: the user's own), only ever read.

Names: info.csv lists `NNN_Style_K.wav` / `.bvh`, the `clean/` folder holds `NNN_Style_K_x_1_0.wav` / `.bvh`
(length ratio 1.0); either spelling is accepted. Mirrored takes (`..._mirror.bvh` rows, the authors' own
mirroring) are used where their file is present (manifest `mirror` = `release`); elsewhere the features
stage mirrors the take itself (`self`).

Splits: `data.heldout_takes` (the authors' v1 held-out takes for `data=zeggs`), or info.csv's validation
flags when it is null. Skeletons: every take must have the same joints, parents and channels; bone offsets
may differ between takes (separately calibrated capture sessions) by up to `data.max_offset_diff_cm`, and
each take keeps its own. The per-bone spread is written beside the manifest (`offset_spread.csv`).

Any bad input raises UserError (one line, naming the file); outputs are written atomically, so a
failed run leaves no manifest behind.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
from tqdm import tqdm

from pipeline.audio import read_audio
from pipeline.errors import UserError
from pipeline.limits import check_file
from pipeline.io import atomic_path
from pipeline.motion.bvh import read_bvh
from pipeline.motion.mirror import mirror

log = logging.getLogger(__name__)

MANIFEST_COLUMNS = ["take", "style", "bvh", "wav", "frames", "seconds", "split", "mirror", "mirror_bvh"]
SPREAD_COLUMNS = ["joint", "spread_cm"]
MIRROR_SUFFIX = "_mirror"
INFO_COLUMNS = ["audio_filename", "anim_bvh", "style", "validation"]
LENGTH_RATIO_SUFFIX = "_x_1_0"
# `Frame Time: 0.016667` is 1/60 rounded to 6 decimals: compare frame rates to this relative precision.
_FPS_REL_TOL = 1e-3
# Used only while params.yaml lacks `data.max_audio_shortfall_s` / `data.max_offset_diff_cm`.
_TRUE = {"true", "1", "yes"}
_FALSE = {"false", "0", "no"}


# ---------------------------------------------------------------------------------------------
# info.csv
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class InfoRow:
    """One un-mirrored take of info.csv."""

    take: str           # NNN_Style_K
    style: str
    audio_name: str     # as listed, e.g. NNN_Style_K.wav
    bvh_name: str       # as listed, e.g. NNN_Style_K.bvh
    heldout: bool


def _flag(value: Any, info_csv: Path, take: str) -> bool:
    """Parse info.csv's validation flag (TRUE/FALSE, any case; 1/0; yes/no)."""
    text = str(value).strip().lower()
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    raise UserError(f"take {take}: validation flag must be TRUE or FALSE, found {value!r}", info_csv)


def read_info(info_csv: str | Path, styles: Sequence[str]) -> list[InfoRow]:
    """The un-mirrored takes of an info.csv with the real dataset's columns, style labels checked."""
    info_csv = Path(info_csv)
    if not info_csv.is_file():
        raise UserError("info.csv not found", info_csv)
    check_file(info_csv, "csv")
    try:
        table = pd.read_csv(info_csv, dtype=str, keep_default_na=False, skipinitialspace=True, encoding="utf-8-sig")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise UserError(f"cannot parse CSV ({str(err).splitlines()[0]})", info_csv) from None
    table.columns = [str(c).strip() for c in table.columns]
    missing = [c for c in INFO_COLUMNS if c not in table.columns]
    if missing:
        raise UserError(f"missing column(s) {', '.join(missing)}", info_csv)
    known = set(styles)
    rows: list[InfoRow] = []
    seen: set[str] = set()
    skipped = 0
    for i, rec in enumerate(table[INFO_COLUMNS].itertuples(index=False), start=2):
        audio_name, bvh_name, style, validation = (str(v).strip() for v in rec)
        if not audio_name and not bvh_name:
            continue  # blank line
        if not audio_name or not bvh_name:
            raise UserError(f"line {i}: empty audio_filename or anim_bvh", info_csv)
        if Path(bvh_name).stem.endswith(MIRROR_SUFFIX):
            skipped += 1  # found by name beside its take (find_mirror_file)
            continue
        take = Path(bvh_name).stem
        if style not in known:
            raise UserError(f"take {take}: unknown style label {style!r} (known: {', '.join(styles)})", info_csv)
        if take in seen:
            raise UserError(f"take {take} is listed twice", info_csv)
        seen.add(take)
        rows.append(InfoRow(take, style, audio_name, bvh_name, _flag(validation, info_csv, take)))
    if not rows:
        raise UserError("lists no takes", info_csv)
    if skipped:
        log.info("%s lists %d mirrored takes: used where their files are present", info_csv, skipped)
    return rows


def find_take_file(raw_dir: Path, listed: str) -> Path:
    """The file of a listed name in the raw folder: `NNN_Style_K_x_1_0.ext` or, failing that, as listed."""
    name = Path(listed)
    candidates = [raw_dir / f"{name.stem}{LENGTH_RATIO_SUFFIX}{name.suffix}", raw_dir / name.name]
    for path in candidates:
        if path.is_file():
            return path
    raise UserError(f"missing file (listed in info.csv as {listed})", candidates[0])


def find_mirror_file(raw_dir: Path, bvh_listed: str) -> Path | None:
    """The release's mirrored take of a listed BVH (`NNN_Style_K_mirror_x_1_0.bvh`), or None if absent."""
    name = Path(bvh_listed)
    for candidate in (f"{name.stem}{MIRROR_SUFFIX}{LENGTH_RATIO_SUFFIX}{name.suffix}",
                      f"{name.stem}{MIRROR_SUFFIX}{name.suffix}"):
        if (raw_dir / candidate).is_file():
            return raw_dir / candidate
    return None


# ---------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------
@dataclass
class _Skeleton:
    path: Path
    names: list[str]
    parents: np.ndarray
    channels: list[list[str]]
    offsets: np.ndarray


def _check_bvh(path: Path, fps: float, ref: _Skeleton | None, offset_tol: float,
               mirrored: bool = False) -> tuple[int, _Skeleton]:
    """Read one BVH and check it: channel layout, frame rate, finite values, same skeleton as `ref`.

    A release mirror take may carry its take's offsets or their mirror image (left and right swapped).
    """
    bvh = read_bvh(path)
    motion = np.asarray(bvh.motion)
    n_channels = sum(len(c) for c in bvh.channels)
    if motion.ndim != 2 or motion.shape[1] != n_channels:
        raise UserError(f"motion has {motion.shape[-1] if motion.ndim else 0} values per frame, "
                        f"the hierarchy declares {n_channels} channels", path)
    if motion.shape[0] == 0:
        raise UserError("motion has no frames", path)
    file_fps = 1.0 / bvh.frame_time
    if abs(file_fps - fps) > _FPS_REL_TOL * fps:
        raise UserError(f"frame rate {file_fps:.3f} fps (Frame Time {bvh.frame_time:g}), expected {fps:g} fps "
                        f"(resample with `python -m pipeline.commands.bvh input=IN output=OUT fps={fps:g}`)", path)
    if not np.all(np.isfinite(motion)):
        frame = int(np.flatnonzero(~np.all(np.isfinite(motion), axis=1))[0])
        raise UserError(f"NaN or infinite channel value in frame {frame}", path)
    offsets = np.asarray(bvh.offsets, dtype=np.float64)
    if not np.all(np.isfinite(offsets)):
        raise UserError("NaN or infinite joint OFFSET", path)
    skel = _Skeleton(path, list(bvh.names), np.asarray(bvh.parents), [list(c) for c in bvh.channels], offsets)
    if ref is not None:
        _same_layout(skel, ref)
        if mirrored and _offset_diff(skel, ref, mirrored=True).max() < _offset_diff(skel, ref).max():
            skel.offsets = _mirror_offsets(skel.offsets, skel.names)  # compare like with like
        _within_tolerance(skel, ref, offset_tol)
    return motion.shape[0], skel


def _mirror_offsets(offsets: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Bone offsets reflected across x = 0 with left and right joints swapped."""
    identity = np.zeros((1, len(names), 4))
    identity[..., 0] = 1.0
    return mirror(identity, offsets[None], names)[1][0]


def _offset_diff(skel: _Skeleton, ref: _Skeleton, mirrored: bool = False) -> np.ndarray:
    """Largest per-axis offset difference (cm) of every joint, with `skel`'s offsets mirrored if asked."""
    offsets = _mirror_offsets(skel.offsets, skel.names) if mirrored else skel.offsets
    return np.abs(offsets - ref.offsets).max(axis=1)


def _same_layout(skel: _Skeleton, ref: _Skeleton) -> None:
    """UserError unless `skel` has the joints, hierarchy and channel layout of `ref`."""
    where = f"from {ref.path.name}"
    if skel.names != ref.names:
        if len(skel.names) != len(ref.names):
            raise UserError(f"skeleton has {len(skel.names)} joints, {len(ref.names)} in {ref.path.name}", skel.path)
        j = next(i for i, (a, b) in enumerate(zip(skel.names, ref.names)) if a != b)
        raise UserError(f"skeleton differs: joint {j} is {skel.names[j]!r}, {ref.names[j]!r} in {ref.path.name}",
                        skel.path)
    if not np.array_equal(skel.parents, ref.parents):
        j = int(np.flatnonzero(skel.parents != ref.parents)[0])
        raise UserError(f"skeleton differs: joint {skel.names[j]} has a parent different {where}", skel.path)
    if skel.channels != ref.channels:
        j = next(i for i, (a, b) in enumerate(zip(skel.channels, ref.channels)) if a != b)
        raise UserError(f"skeleton differs: joint {skel.names[j]} has channels {' '.join(skel.channels[j])}, "
                        f"{' '.join(ref.channels[j])} in {ref.path.name}", skel.path)


def _within_tolerance(skel: _Skeleton, ref: _Skeleton, offset_tol: float) -> None:
    """UserError if a bone offset of `skel` differs from `ref`'s by more than `offset_tol` cm."""
    diff = _offset_diff(skel, ref)
    if np.any(diff > offset_tol):
        j = int(np.argmax(diff))
        raise UserError(f"skeleton differs: joint {skel.names[j]} OFFSET differs by {diff[j]:.4g} cm from "
                        f"{ref.path.name} (tolerance data.max_offset_diff_cm = {offset_tol:g})", skel.path)


def offset_spread(skeletons: Sequence[_Skeleton]) -> pd.DataFrame:
    """Per joint, the largest spread (max - min over takes, cm) of any axis of its OFFSET."""
    offsets = np.stack([s.offsets for s in skeletons])
    spread = (offsets.max(axis=0) - offsets.min(axis=0)).max(axis=1)
    return pd.DataFrame({"joint": skeletons[0].names, "spread_cm": np.round(spread, 6)}, columns=SPREAD_COLUMNS)


def _check_wav(path: Path, motion_seconds: float, max_shortfall_s: float) -> float:
    """Decode one audio file fully (readable, finite) and check it covers the motion; its length in s."""
    samples, sr = read_audio(path)
    seconds = samples.shape[0] / sr
    if seconds < motion_seconds - max_shortfall_s:
        raise UserError(f"audio is {seconds:.2f} s, shorter than the motion's {motion_seconds:.2f} s by more than "
                        f"data.max_audio_shortfall_s = {max_shortfall_s:g} s", path)
    return seconds


def validate_takes(raw_dir: str | Path, info_csv: str | Path, styles: Sequence[str], fps: float,
                   max_audio_shortfall_s: float, max_offset_diff_cm: float,
                   heldout_takes: Sequence[str] | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Validate every take of info.csv in `raw_dir`; the manifest (MANIFEST_COLUMNS) and the per-joint
    spread of bone offsets over the takes (SPREAD_COLUMNS)."""
    raw_dir = Path(raw_dir)
    if not raw_dir.is_dir():
        raise UserError("raw data folder not found", raw_dir)
    rows = read_info(info_csv, styles)
    heldout = _heldout(rows, heldout_takes, info_csv)
    ref: _Skeleton | None = None
    skeletons: list[_Skeleton] = []
    records = []
    for row in tqdm(rows, desc="ingest: validating takes", unit="take", disable=None):
        bvh_path = find_take_file(raw_dir, row.bvh_name)
        wav_path = find_take_file(raw_dir, row.audio_name)
        frames, skel = _check_bvh(bvh_path, fps, ref, max_offset_diff_cm)
        ref = ref or skel
        skeletons.append(skel)
        seconds = frames / fps
        _check_wav(wav_path, seconds, max_audio_shortfall_s)
        mirror_path = find_mirror_file(raw_dir, row.bvh_name)
        if mirror_path is not None:
            mirror_frames, _ = _check_bvh(mirror_path, fps, skel, max_offset_diff_cm, mirrored=True)
            _check_wav(wav_path, mirror_frames / fps, max_audio_shortfall_s)
        records.append({"take": row.take, "style": row.style, "bvh": str(bvh_path), "wav": str(wav_path),
                        "frames": frames, "seconds": round(seconds, 6),
                        "split": "heldout" if row.take in heldout else "train",
                        "mirror": "self" if mirror_path is None else "release",
                        "mirror_bvh": "" if mirror_path is None else str(mirror_path)})
    table = pd.DataFrame.from_records(records, columns=MANIFEST_COLUMNS)
    if not (table["split"] == "train").any():
        raise UserError("every take is held out: nothing is left to train on", info_csv)
    return table, offset_spread(skeletons)


def _heldout(rows: Sequence[InfoRow], heldout_takes: Sequence[str] | None, info_csv: str | Path) -> set[str]:
    """The held-out takes: `heldout_takes` when given (each must be listed), else info.csv's flags."""
    if heldout_takes is None:
        return {r.take for r in rows if r.heldout}
    listed = {r.take for r in rows}
    unknown = [t for t in heldout_takes if t not in listed]
    if unknown:
        raise UserError(f"data.heldout_takes names {unknown[0]}, which info.csv does not list "
                        "(set data.heldout_takes=null to follow its validation flags)", info_csv)
    return set(heldout_takes)


def build_manifest(raw_dir: str | Path, info_csv: str | Path, styles: Sequence[str], fps: float,
                   max_audio_shortfall_s: float, max_offset_diff_cm: float,
                   heldout_takes: Sequence[str] | None = None) -> pd.DataFrame:
    """Validate every take of info.csv in `raw_dir`; the manifest table (MANIFEST_COLUMNS)."""
    return validate_takes(raw_dir, info_csv, styles, fps, max_audio_shortfall_s, max_offset_diff_cm,
                          heldout_takes)[0]


def write_manifest(table: pd.DataFrame, path: str | Path) -> None:
    """Write the manifest CSV atomically."""
    with atomic_path(path) as tmp:
        table.to_csv(tmp, index=False)


# ---------------------------------------------------------------------------------------------
# the stage
# ---------------------------------------------------------------------------------------------
def _tolerance(data: Mapping[str, Any], key: str) -> float:
    """data.<key> (conf/data/*.yaml), checked: a non-negative number."""
    value = float(data[key])
    if not math.isfinite(value) or value < 0:
        raise UserError(f"data.{key} must be a non-negative number, got {value}")
    return value


def run(cfg: Mapping[str, Any]) -> pd.DataFrame:
    """Validate the raw folder, write the manifest and the offset spread; the manifest table."""
    data = cfg["data"]
    heldout = data["heldout_takes"]
    table, spread = validate_takes(data["raw_dir"], data["info_csv"], list(data["styles"]), float(data["fps"]),
                                   _tolerance(data, "max_audio_shortfall_s"),
                                   _tolerance(data, "max_offset_diff_cm"),
                                   None if heldout is None else [str(t) for t in heldout])
    out = Path(cfg["paths"]["processed"]) / "manifest.csv"
    with atomic_path(out.with_name("offset_spread.csv")) as tmp:
        spread.to_csv(tmp, index=False)
    write_manifest(table, out)
    counts = table["split"].value_counts().to_dict()
    widest = spread.sort_values("spread_cm", ascending=False).head(3)
    log.info("wrote %s: %d takes (%d train, %d heldout), %.1f min; %d release mirror takes; bone offsets "
             "spread up to %s", out, len(table), counts.get("train", 0), counts.get("heldout", 0),
             table["seconds"].sum() / 60.0, int((table["mirror"] == "release").sum()),
             ", ".join(f"{r.joint} {r.spread_cm:.3f} cm" for r in widest.itertuples()))
    return table
