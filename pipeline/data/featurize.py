"""The `features` stage: mirror and speed-augment every take, extract pose and speech features, and
compute normalisation statistics on the training split (docs/features.md).

Outputs (compact .npy arrays and CSV/JSON, no pickles) in `<paths.processed>/features/`:
anim.npy (N, 1134) float32, audio.npy (N, 81) float32, root_pos.npy (N, 3), root_rot.npy (N, 4),
clips.csv (one row per clip with its frame range), skeleton.json and stats.npz.
"""
from __future__ import annotations

import json
import logging
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
from tqdm import tqdm

from pipeline import audio as audio_mod
from pipeline.errors import UserError
from pipeline.io import atomic_dir
from pipeline.motion import bvh as bvh_mod
from pipeline.motion.resample import resample
from pipeline.motion.features import BLOCKS, block_slices, extract, output_dim
from pipeline.motion.mirror import mirror
from pipeline.workers import results_in_order, worker_count

log = logging.getLogger(__name__)

CLIP_COLUMNS = ["clip", "take", "style", "mirror", "speed", "start", "stop", "split"]


@dataclass
class Clip:
    """Features of one (take, mirror, speed) variant."""

    meta: dict[str, Any]
    anim: np.ndarray
    audio: np.ndarray
    root_pos: np.ndarray
    root_rot: np.ndarray
    stats: tuple["Moments", "Moments"] | None = None  # moments of a training clip's pose and speech frames


def _base_name(take: str) -> str:
    """Strip the `_x_1_0` length-ratio suffix of a ZEGGS take name."""
    return re.sub(r"_x_\d+_\d+$", "", take)


def clip_name(take: str, mirrored: bool, speed: float) -> str:
    """Clip name in the authors' convention: `NNN_Style_K[_mirror]_x_1_0`."""
    ratio = f"{speed:.1f}".replace(".", "_")
    return f"{_base_name(take)}{'_mirror' if mirrored else ''}_x_{ratio}"


def _release_mirror(row: Mapping[str, Any]) -> str | None:
    """The release's mirrored BVH of a manifest row (ingest's `mirror` = `release`), or None to self-mirror."""
    if row.get("mirror") == "release" and isinstance(row.get("mirror_bvh"), str) and row["mirror_bvh"]:
        return row["mirror_bvh"]
    return None


def take_clips(row: Mapping[str, Any], cfg: Mapping[str, Any]) -> list[Clip]:
    """All feature clips of one take: speed ratios x (original, mirrored).

    The mirrored copy is the release's own mirror take where ingest found one, else this take mirrored
    here; either way each BVH's own bone offsets go into its features.
    """
    fps = float(cfg["data"]["fps"])
    acfg = cfg["audio"]
    fcfg = cfg["features"]
    sr = int(acfg["sample_rate"])
    wave = audio_mod.load_audio(row["wav"], sr)
    ratios = [1.0] + [float(r) for r in fcfg["speed_ratios"] if float(r) != 1.0]
    release_mirror = _release_mirror(row)
    sources = [(bvh_mod.read_bvh(row["bvh"]), False)]
    if fcfg["mirror"] and release_mirror is not None:
        sources.append((bvh_mod.read_bvh(release_mirror), True))
    out: list[Clip] = []
    for ratio in ratios:
        if ratio == 1.0:
            w = wave
        else:
            import librosa

            w = librosa.resample(wave, orig_sr=sr, target_sr=int(round(sr * ratio)), res_type="soxr_hq")
        for bvh, is_mirror_take in sources:
            if ratio == 1.0:
                b = bvh
            else:
                # A copy `ratio` times as long: motion resampled to fps * ratio and played back at fps,
                # audio resampled the same way (pitch shifts with it, as in the authors' augmentation).
                b = resample(bvh, fps * ratio)
                b.frame_time = 1.0 / fps
            quats, positions = bvh_mod.bvh_to_local(b)
            speech = audio_mod.speech_features(w, sr, acfg, n_frames=quats.shape[0], fps=fps)
            if is_mirror_take:
                variants = [(True, quats, positions)]
            else:
                variants = [(False, quats, positions)]
                if fcfg["mirror"] and release_mirror is None:
                    variants.append((True, *mirror(quats, positions, b.names)))
            for mirrored, q, p in variants:
                f = extract(q, p, b.parents, b.names, 1.0 / fps, spine_joint=fcfg["spine_joint"],
                            head_joint=fcfg["head_joint"], gaze_distance=float(fcfg["gaze_distance"]))
                meta = {"clip": clip_name(row["take"], mirrored, ratio), "take": row["take"], "style": row["style"],
                        "mirror": mirrored, "speed": ratio, "split": row["split"]}
                out.append(Clip(meta, f.anim.astype(np.float32), speech, f.root_pos.astype(np.float32),
                                f.root_rot.astype(np.float32)))
    return out


def _worker(args: tuple[dict[str, Any], dict[str, Any]]) -> list[Clip]:
    """A take's clips, with the moments of each training clip (less `stats_trim` frames at each end).

    The moments are taken here, in parallel, and only combined at the end: the statistics need no second
    pass over the whole corpus in the main process.
    """
    row, cfg = args
    trim = int(cfg["features"]["stats_trim"])
    clips = take_clips(row, cfg)
    for c in clips:
        if c.meta["split"] == "train":
            keep = slice(trim, max(trim, len(c.anim) - trim))
            c.stats = (moments(c.anim[keep]), moments(c.audio[keep]))
    return clips


def frame_mask(clips: pd.DataFrame, total: int, trim: int, keep: np.ndarray) -> np.ndarray:
    """Boolean mask of frames in the kept clips, skipping `trim` frames at each end of every clip."""
    mask = np.zeros(total, dtype=bool)
    for start, stop in clips.loc[keep, ["start", "stop"]].itertuples(index=False):
        mask[start + trim: stop - trim] = True
    return mask


AUDIO_STD_MODES = ("pooled", "per_dim")


@dataclass(frozen=True)
class Moments:
    """Count, per-dimension mean and sum of squared deviations of a set of frames (float64)."""

    n: int
    mean: np.ndarray
    m2: np.ndarray


def moments(x: np.ndarray, chunk: int = 65536) -> Moments:
    """Moments of the rows of `x`, two passes in float64 chunks of at most `chunk` rows.

    Chunking keeps memory at one chunk instead of a float64 copy of the corpus (9 GB for the full one).
    """
    n = len(x)
    mean = np.zeros(x.shape[1])
    for i in range(0, n, chunk):
        mean += x[i:i + chunk].sum(axis=0, dtype=np.float64)
    mean /= max(n, 1)
    m2 = np.zeros(x.shape[1])
    for i in range(0, n, chunk):
        m2 += np.square(x[i:i + chunk] - mean).sum(axis=0)
    return Moments(n, mean, m2)


def combine_moments(parts: list[Moments], dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and mean squared deviation of the union of `parts` (Chan et al.'s pairwise update)."""
    parts = [m for m in parts if m.n > 0]
    if not parts:
        return np.zeros(dim), np.zeros(dim)
    counts = np.array([m.n for m in parts], dtype=np.float64)
    means = np.stack([m.mean for m in parts])
    total = counts.sum()
    mean = counts @ means / total
    m2 = np.sum([m.m2 for m in parts], axis=0) + counts @ np.square(means - mean)
    return mean, m2 / total


def mask_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The [start, stop) runs of True in a boolean frame mask."""
    edges = np.flatnonzero(np.diff(mask.astype(np.int8), prepend=0, append=0))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def _pooled_std(mean: np.ndarray, msd: np.ndarray) -> float:
    """Std over all values of a group of dimensions, about the group's overall mean (law of total variance)."""
    return float(np.sqrt(np.mean(msd) + np.var(mean)))


def _check_audio_std(mode: str) -> None:
    """UserError unless `mode` is an audio normalisation compute_stats knows."""
    if mode not in AUDIO_STD_MODES:
        raise UserError(f"features.audio_std must be {' or '.join(AUDIO_STD_MODES)}, got {mode!r}")


def compute_stats(
    anim: np.ndarray, audio: np.ndarray, mask: np.ndarray, num_joints: int, eps: float = 1e-5,
    chunk: int = 65536, audio_std: str = "pooled",
) -> dict[str, np.ndarray]:
    """Normalisation statistics over the masked frames (docs/features.md); see `stats_from_moments`."""
    _check_audio_std(audio_std)
    runs = mask_runs(mask)
    return stats_from_moments([moments(anim[a:b], chunk) for a, b in runs],
                              [moments(audio[a:b], chunk) for a, b in runs], num_joints, eps, audio_std)


def stats_from_moments(
    anim_parts: list[Moments], audio_parts: list[Moments], num_joints: int, eps: float = 1e-5,
    audio_std: str = "pooled",
) -> dict[str, np.ndarray]:
    """Normalisation statistics from the moments of the training frames' pieces (docs/features.md).

    Input: per-dimension mean, one std per block over all of the block's values, centred on the block's
    overall mean: that is how the authors' released statistics are made (their lpos std equals the
    spread of the bone offsets themselves). Output (pose state y): per-dimension mean and std; constant
    dimensions (std below `eps`) get std 1 so that normalising them is a no-op. Audio: per-dimension
    mean; with audio_std "pooled", one std over all values of all bins, as in the authors' statistics
    (what their speech encoder was trained with), with "per_dim" each bin's own std.
    """
    _check_audio_std(audio_std)
    if not any(m.n for m in anim_parts):
        raise UserError("no training frames to compute normalisation statistics from")
    in_mean, in_msd = combine_moments(anim_parts, len(anim_parts[0].mean))
    in_std = np.empty(len(in_mean))
    for sl in block_slices(num_joints).values():
        in_std[sl] = _pooled_std(in_mean[sl], in_msd[sl])
    out_dim = output_dim(num_joints)
    out_std = np.sqrt(in_msd[:out_dim])
    a_mean, a_msd = combine_moments(audio_parts, len(audio_parts[0].mean))
    if audio_std == "pooled":
        a_std = np.full(len(a_mean), _pooled_std(a_mean, a_msd))
    else:
        a_std = np.sqrt(a_msd)
    return {
        "anim_input_mean": in_mean.astype(np.float32),
        "anim_input_std": np.where(in_std < eps, 1.0, in_std).astype(np.float32),
        "anim_output_mean": in_mean[:out_dim].astype(np.float32),
        "anim_output_std": np.where(out_std < eps, 1.0, out_std).astype(np.float32),
        "audio_input_mean": a_mean.astype(np.float32),
        "audio_input_std": np.where(a_std < eps, 1.0, a_std).astype(np.float32),
    }


def save_rows(path: Path, parts: list[np.ndarray]) -> None:
    """Write the row-wise concatenation of `parts` as one .npy file (the bytes np.save writes), filled in place.

    The concatenated copy of the 4.4-GB full-corpus pose table is never made: one copy instead of two.
    """
    out = np.lib.format.open_memmap(path, mode="w+", dtype=parts[0].dtype,
                                    shape=(sum(len(p) for p in parts), *parts[0].shape[1:]))
    at = 0
    for p in parts:
        out[at:at + len(p)] = p
        at += len(p)
    out.flush()
    del out


def build(cfg: Mapping[str, Any], manifest_path: Path, out_dir: Path) -> pd.DataFrame:
    """Run the whole stage; returns the clip table."""
    if not manifest_path.exists():
        raise UserError("manifest not found (run the ingest stage first)", manifest_path)
    audio_std = str(cfg["features"]["audio_std"])
    _check_audio_std(audio_std)  # before minutes of extraction, not after
    manifest = pd.read_csv(manifest_path)
    rows = manifest.to_dict("records")
    workers = worker_count(cfg["features"]["workers"], "features.workers", len(rows))
    jobs = [(r, cfg) for r in rows]
    clips: list[Clip] = []
    bar = tqdm(total=len(rows), desc="features", unit="take", file=sys.stderr)
    if workers > 1:
        audio_mod.warm_librosa()  # one process fills numba's cache; the workers only read it
    with results_in_order(_worker, jobs, workers, "features.workers") as results:
        for result in results:
            clips.extend(result)
            bar.update()
    bar.close()

    first = bvh_mod.read_bvh(rows[0]["bvh"])
    num_joints = len(first.names)
    starts = np.cumsum([0] + [len(c.anim) for c in clips])
    table = pd.DataFrame([c.meta for c in clips])
    table["start"], table["stop"] = starts[:-1], starts[1:]
    table = table[CLIP_COLUMNS]
    parts = [c.stats for c in clips if c.stats is not None]
    stats = stats_from_moments([a for a, _ in parts], [b for _, b in parts], num_joints, audio_std=audio_std)

    with atomic_dir(out_dir) as tmp:
        save_rows(tmp / "anim.npy", [c.anim for c in clips])
        save_rows(tmp / "audio.npy", [c.audio for c in clips])
        np.save(tmp / "root_pos.npy", np.concatenate([c.root_pos for c in clips]))
        np.save(tmp / "root_rot.npy", np.concatenate([c.root_rot for c in clips]))
        table.to_csv(tmp / "clips.csv", index=False)
        (tmp / "skeleton.json").write_text(json.dumps({
            "names": list(first.names), "parents": [int(p) for p in first.parents],
            "offsets": np.asarray(first.offsets).tolist(), "fps": float(cfg["data"]["fps"]),
            "blocks": {k: [v.start, v.stop] for k, v in block_slices(num_joints).items()},
        }, indent=1))
        np.savez(tmp / "stats.npz", **stats)
    log.info("wrote %d clips, %d frames (%s) to %s", len(table), int(starts[-1]), ", ".join(BLOCKS), out_dir)
    return table
