"""Inputs of the `evaluate` stage: generated and ground-truth clips as global joint positions and pose features,
the generate stage's output manifests, and the synthetic corpus's generator parameters."""
from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import pandas as pd

from pipeline.errors import UserError
from pipeline.limits import check_file
from pipeline.motion import bvh as bvh_mod
from pipeline.motion.resample import resample
from pipeline.motion import rotations as rot
from pipeline.motion.features import extract, output_dim
from pipeline.motion.kinematics import fk

log = logging.getLogger(__name__)

# Column names the generate stage's manifest may use for each field (first match wins).
MANIFEST_ALIASES: dict[str, tuple[str, ...]] = {
    "file": ("file", "output", "out", "bvh"),
    "audio": ("audio", "wav", "audio_file"),
    "style": ("style", "style_source", "style_file", "example"),
    "model": ("model", "checkpoint", "variant"),
    "seed": ("seed",),
    "temperature": ("temperature",),
    "first_pose": ("first_pose",),
    "style_start": ("style_start", "style_from"),
    "style_stop": ("style_stop", "style_to"),
    "frames": ("frames", "style_frames"),
}
REQUIRED = ("file", "audio", "style", "seed")
GT_COLUMNS = ("take", "style", "bvh", "wav", "split")


@dataclass
class Motion:
    """One clip: global joint positions (F, J, 3) in cm, the same in the character root's space (x lateral,
    y up, z forward: independent of where the take faces), its pose state y (F, D) and where it came from."""

    name: str
    path: Path
    positions: np.ndarray
    local: np.ndarray
    pose: np.ndarray
    names: list[str]
    parents: np.ndarray
    dt: float
    wav: Path | None = None
    style: str | None = None
    take: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        """Number of frames."""
        return int(self.positions.shape[0])

    def crop(self, start: int | None, stop: int | None) -> "Motion":
        """The frames [start, stop) of the clip (same metadata)."""
        sl = slice(start, stop)
        return Motion(self.name, self.path, self.positions[sl], self.local[sl], self.pose[sl], self.names,
                      self.parents, self.dt, self.wav, self.style, self.take, dict(self.meta))


def load_motion(path: str | Path, fps: float, feature_cfg: Mapping[str, Any], **info: Any) -> Motion:
    """Read a BVH (resampled to `fps` if needed) into global positions and the pose state y of docs/features.md."""
    path = Path(path)
    if not path.exists():
        raise UserError("BVH file not found", path)
    b = bvh_mod.read_bvh(path)
    if abs(b.fps - fps) > 1e-3 * fps:
        b = resample(b, fps)
    if b.n_frames < 4:
        raise UserError(f"clip has {b.n_frames} frames, at least 4 are needed", path)
    quats, local_pos = bvh_mod.bvh_to_local(b)
    _, gpos = fk(quats, local_pos, b.parents)
    try:
        feats = extract(quats, local_pos, b.parents, b.names, 1.0 / fps, spine_joint=feature_cfg["spine_joint"],
                        head_joint=feature_cfg["head_joint"], gaze_distance=float(feature_cfg["gaze_distance"]))
    except ValueError as err:
        raise UserError(f"cannot extract pose features ({err})", path) from None
    pose = feats.anim[:, : output_dim(len(b.names))]
    local = rot.quat_rotate(rot.quat_inv(feats.root_rot)[:, None], gpos - feats.root_pos[:, None])
    return Motion(name=info.pop("name", path.stem), path=path, positions=gpos, local=local, pose=pose,
                  names=list(b.names), parents=np.asarray(b.parents), dt=1.0 / fps, **info)


class MotionCache:
    """Loads each BVH once (the same ground-truth take is an example, a reference and a mismatched pair)."""

    def __init__(self, fps: float, feature_cfg: Mapping[str, Any]) -> None:
        self.fps = fps
        self.feature_cfg = dict(feature_cfg)
        self._cache: dict[Path, Motion] = {}

    def get(self, path: str | Path, **info: Any) -> Motion:
        """The clip at `path` (metadata from the first load; pass `name`, `style`, `take`, `wav`)."""
        key = Path(path).resolve()
        if key not in self._cache:
            self._cache[key] = load_motion(path, self.fps, self.feature_cfg, **info)
        return self._cache[key]


# ------------------------------------------------------------------------------------------ ground truth

def _inside(path: str | Path, folders: Iterable[Path]) -> bool:
    """Whether `path` (symbolic links and `..` resolved) lies in one of `folders` (resolved)."""
    p = Path(path).resolve()
    return any(p == f or f in p.parents for f in folders)


def _check_inside(table: pd.DataFrame, columns: Iterable[str], folders: Iterable[Path], what: str,
                  source: Path) -> None:
    """UserError naming the first row whose path in `columns` lies outside `folders` (paths from a CSV are data:
    a manifest cannot send a stage to read, or score, a file elsewhere)."""
    folders = [Path(f).resolve() for f in folders]
    for column in columns:
        for i, value in enumerate(table[column]):
            if not _inside(value, folders):
                raise UserError(f"line {i + 2}: {column} {str(value)!r} lies outside {what} "
                                f"({', '.join(map(str, folders))})", source)


def read_gt_table(manifest_path: str | Path, data_folders: Iterable[str | Path] | None = None) -> pd.DataFrame:
    """The ingest stage's manifest (take, style, bvh, wav, frames, seconds, split), paths as given; with
    `data_folders`, every take's files must lie inside one of them."""
    manifest_path = Path(manifest_path)
    if not manifest_path.exists():
        raise UserError("data manifest not found (run the ingest stage first)", manifest_path)
    check_file(manifest_path, "csv")
    table = pd.read_csv(manifest_path)
    missing = [c for c in GT_COLUMNS if c not in table.columns]
    if missing:
        raise UserError(f"data manifest lacks columns {missing}", manifest_path)
    table = table.astype({"take": str, "style": str, "split": str, "bvh": str, "wav": str})
    if data_folders is not None:
        _check_inside(table, ("bvh", "wav"), [Path(f) for f in data_folders], "the data folders", manifest_path)
    return table


def gt_motion(cache: MotionCache, row: Mapping[str, Any]) -> Motion:
    """Ground-truth clip of one data-manifest row."""
    return cache.get(row["bvh"], name=row["take"], style=row["style"], take=row["take"], wav=Path(row["wav"]),
                     meta={"split": row["split"]})


# ------------------------------------------------------------------------------------------ output sets

def _resolve(value: str, base: Path) -> Path:
    """A manifest path: as written when it exists (absolute or relative to the working folder), else beside the
    manifest."""
    p = Path(value)
    if p.is_absolute() or p.exists():
        return p
    return base / p


def read_output_manifest(set_dir: str | Path, gt: pd.DataFrame) -> pd.DataFrame:
    """The generate stage's manifest of one output set, with canonical column names and resolved paths.

    Adds `audio_take` and `style_take`: the ground-truth take whose audio / whose motion (the style example) the
    row used, matched by file name against the data manifest (empty when the file is not a corpus take).
    """
    set_dir = Path(set_dir)
    path = set_dir / "manifest.csv"
    if not path.exists():
        raise UserError("output manifest not found (run the generate stage first)", path)
    check_file(path, "csv")
    raw = pd.read_csv(path, dtype=str, keep_default_na=False)
    out = pd.DataFrame(index=raw.index)
    for key, names in MANIFEST_ALIASES.items():
        col = next((n for n in names if n in raw.columns), None)
        if col is not None:
            out[key] = raw[col]
        elif key in REQUIRED:
            raise UserError(f"output manifest lacks a {key!r} column (accepted: {', '.join(names)})", path)
    if out.empty:
        raise UserError("output manifest has no rows", path)
    for key in ("file", "audio"):
        out[key] = [_resolve(v, set_dir) for v in out[key]]
    # the clips scored are the set's own; the audio and style examples the corpus's (or copies in the set)
    _check_inside(out, ("file",), [set_dir], "the output set's folder", path)
    corpus = {set_dir.resolve(), *(Path(p).resolve().parent for p in (*gt["bvh"], *gt["wav"]))}
    takes = set(gt["take"])
    by_wav = {Path(w).stem: t for w, t in zip(gt["wav"], gt["take"])}
    by_bvh = {Path(b).stem: t for b, t in zip(gt["bvh"], gt["take"])}
    out["audio_take"] = [by_wav.get(p.stem, p.stem if p.stem in takes else "") for p in out["audio"]]
    style_paths, style_takes = [], []
    bvh_of = dict(zip(gt["take"], gt["bvh"]))
    for value in out["style"]:
        value = value.split(";")[0].strip()  # a blend is scored against its first style
        p = _resolve(value, set_dir)
        take = by_bvh.get(p.stem, p.stem if p.stem in takes else (value if value in takes else ""))
        if not p.exists() and take:
            p = Path(bvh_of[take])
        style_paths.append(p)
        style_takes.append(take)
    out["style_path"] = style_paths
    out["style_take"] = style_takes
    _check_inside(out, ("audio", "style_path"), sorted(corpus), "the corpus and output folders", path)
    out["seed"] = pd.to_numeric(out["seed"], errors="raise").astype(int)
    for key in ("style_start", "style_stop"):
        if key in out:
            out[key] = [int(float(v)) if str(v).strip() not in ("", "nan", "None") else None for v in out[key]]
    if "frames" in out and "style_start" not in out:
        ranges = [_frame_range(v, path) for v in out["frames"]]
        out["style_start"] = [r[0] if r else None for r in ranges]
        out["style_stop"] = [r[1] if r else None for r in ranges]
    for key in ("style_start", "style_stop"):
        if key not in out:
            out[key] = [None] * len(out)
    return out


def _frame_range(value: str, path: Path) -> tuple[int, int] | None:
    """A style frame range 'START STOP' (also with ',' or ':') as the generate stage writes it; None if empty."""
    text = str(value).strip()
    if text in ("", "nan", "None"):
        return None
    parts = text.replace(",", " ").replace(":", " ").split()
    try:
        start, stop = (int(float(p)) for p in parts)
    except ValueError:
        raise UserError(f"bad style frame range {value!r}: expected 'START STOP'", path) from None
    return start, stop


def check_first_pose(manifest: pd.DataFrame, path: Path, require_mean: bool) -> None:
    """Refuse clips generated from the example's own first frame: they hide the posture shortcut (docs/findings.md)."""
    if "first_pose" not in manifest:
        log.warning("%s: no first_pose column; assuming every clip started from the mean pose", path)
        return
    bad = manifest.loc[manifest["first_pose"].str.lower() != "mean", "file"]
    if require_mean and len(bad):
        raise UserError(f"{len(bad)} clips were not generated with first_pose=mean (e.g. {bad.iloc[0]}); "
                        "evaluation must start every clip from the common mean pose", path)


def generated_motion(cache: MotionCache, row: Mapping[str, Any], gt_styles: Mapping[str, str]) -> Motion:
    """The generated clip of one output-manifest row, with its WAV (copied beside it, else the source audio)."""
    f = Path(row["file"])
    wav = f.with_suffix(".wav")
    style = gt_styles.get(row.get("style_take") or "", None)
    return cache.get(f, name=f.stem, wav=wav if wav.exists() else Path(row["audio"]), style=style,
                     take=row.get("audio_take") or None, meta=dict(row))


def style_example(cache: MotionCache, row: Mapping[str, Any], gt_styles: Mapping[str, str]) -> Motion:
    """The style example of one output-manifest row, cropped to its frame range when the manifest gives one."""
    take = row.get("style_take") or None
    m = cache.get(row["style_path"], name=take or Path(row["style_path"]).stem, take=take,
                  style=gt_styles.get(take or "", None))
    start, stop = row.get("style_start"), row.get("style_stop")
    return m.crop(start, stop) if (start is not None or stop is not None) else m


# ------------------------------------------------------------------------------------------ generator parameters

def _flatten(prefix: str, value: Any, out: dict[str, float]) -> None:
    """Numeric leaves of a JSON value as dotted names (lists indexed)."""
    if isinstance(value, bool):
        return
    if isinstance(value, (int, float)):
        if math.isfinite(float(value)):
            out[prefix] = float(value)
    elif isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _flatten(f"{prefix}.{i}" if prefix else str(i), v, out)


def take_parameters(doc: Any, takes: Iterable[str], styles: Mapping[str, str]) -> dict[str, dict[str, float]]:
    """Numeric generator parameters per take from a style_params.json of any nesting.

    A mapping keyed by style names gives every take of that style its parameters; one keyed by take names (or a
    list of records with a `take` field) gives that take's own, overriding the style's. Where such an entry has
    a `params` field (the layout of pipeline.data.synthetic, beside stroke times and bookkeeping), only that
    field counts. Container keys such as `styles` or `takes` are followed down; scalars outside a style or take
    (a seed, a version) are ignored.
    """
    takes = list(takes)
    take_set, style_set = set(takes), set(styles.values())
    by_style: dict[str, dict[str, float]] = {}
    by_take: dict[str, dict[str, float]] = {}

    def payload(value: Any) -> Any:
        return value["params"] if isinstance(value, Mapping) and "params" in value else value

    def walk(node: Any) -> None:
        if isinstance(node, list):
            for item in node:
                if isinstance(item, Mapping) and str(item.get("take", "")) in take_set:
                    rest = payload({k: v for k, v in item.items() if k not in ("take", "style")})
                    _flatten("", rest, by_take.setdefault(str(item["take"]), {}))
                else:
                    walk(item)
            return
        if not isinstance(node, Mapping):
            return
        for key, value in node.items():
            key = str(key)
            if key in take_set:
                _flatten("", payload(value), by_take.setdefault(key, {}))
            elif key in style_set and isinstance(value, Mapping):
                own = {}
                for k, v in payload(value).items():
                    if str(k) in take_set:
                        _flatten("", v, by_take.setdefault(str(k), {}))
                    elif isinstance(v, (Mapping, list)) and str(k) in ("takes", "per_take"):
                        walk(v)
                    else:
                        own[k] = v
                _flatten("", own, by_style.setdefault(key, {}))
            elif isinstance(value, (Mapping, list)):
                walk(value)

    walk(doc)
    out: dict[str, dict[str, float]] = {}
    for take in takes:
        params = dict(by_style.get(styles.get(take, ""), {}))
        params.update(by_take.get(take, {}))
        out[take] = params
    return out


def load_take_parameters(path: str | Path, gt: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Generator parameters per corpus take from `style_params.json`; empty when the corpus has none (real data)."""
    path = Path(path)
    if not path.exists():
        return {}
    check_file(path, "json")
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise UserError(f"not valid JSON ({err.msg} at line {err.lineno})", path) from None
    return take_parameters(doc, gt["take"], dict(zip(gt["take"], gt["style"])))
