"""The `features` stage: mirror and speed-augment every take, extract pose and speech features, and
compute normalisation statistics on the training split (docs/features.md).

Outputs (compact .npy arrays and CSV/JSON, no pickles) in `<paths.processed>/features/`:
anim.npy (N, 1134) float32, audio.npy (N, 81) float32, root_pos.npy (N, 3), root_rot.npy (N, 4),
clips.csv (one row per clip with its frame range), skeleton.json and stats.npz.
"""
from __future__ import annotations

import json
import logging
import multiprocessing as mp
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
    row, cfg = args
    return take_clips(row, cfg)


def frame_mask(clips: pd.DataFrame, total: int, trim: int, keep: np.ndarray) -> np.ndarray:
    """Boolean mask of frames in the kept clips, skipping `trim` frames at each end of every clip."""
    mask = np.zeros(total, dtype=bool)
    for start, stop in clips.loc[keep, ["start", "stop"]].itertuples(index=False):
        mask[start + trim: stop - trim] = True
    return mask


AUDIO_STD_MODES = ("pooled", "per_dim")


def _chunked_moments(x: np.ndarray, rows: np.ndarray, chunk: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and mean squared deviation over `rows`, two passes in float64 chunks.

    Chunking keeps memory at one chunk instead of a float64 copy of the corpus (9 GB for the full one).
    """
    total = np.zeros(x.shape[1])
    for i in range(0, len(rows), chunk):
        total += x[rows[i:i + chunk]].sum(axis=0, dtype=np.float64)
    mean = total / len(rows)
    sq = np.zeros(x.shape[1])
    for i in range(0, len(rows), chunk):
        sq += np.square(x[rows[i:i + chunk]] - mean).sum(axis=0, dtype=np.float64)
    return mean, sq / len(rows)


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
    """Normalisation statistics over the masked frames (docs/features.md).

    Input: per-dimension mean, one std per block over all of the block's values, centred on the block's
    overall mean: that is how the authors' released statistics are made (their lpos std equals the
    spread of the bone offsets themselves). Output (pose state y): per-dimension mean and std; constant
    dimensions (std below `eps`) get std 1 so that normalising them is a no-op. Audio: per-dimension
    mean; with audio_std "pooled", one std over all values of all bins, as in the authors' statistics
    (what their speech encoder was trained with), with "per_dim" each bin's own std.
    """
    _check_audio_std(audio_std)
    if not mask.any():
        raise UserError("no training frames to compute normalisation statistics from")
    rows = np.flatnonzero(mask)
    in_mean, in_msd = _chunked_moments(anim, rows, chunk)
    in_std = np.empty(anim.shape[1])
    for sl in block_slices(num_joints).values():
        in_std[sl] = _pooled_std(in_mean[sl], in_msd[sl])
    out_dim = output_dim(num_joints)
    out_std = np.sqrt(in_msd[:out_dim])
    a_mean, a_msd = _chunked_moments(audio, rows, chunk)
    if audio_std == "pooled":
        a_std = np.full(audio.shape[1], _pooled_std(a_mean, a_msd))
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


def build(cfg: Mapping[str, Any], manifest_path: Path, out_dir: Path) -> pd.DataFrame:
    """Run the whole stage; returns the clip table."""
    if not manifest_path.exists():
        raise UserError("manifest not found (run the ingest stage first)", manifest_path)
    audio_std = str(cfg["features"]["audio_std"])
    _check_audio_std(audio_std)  # before minutes of extraction, not after
    manifest = pd.read_csv(manifest_path)
    rows = manifest.to_dict("records")
    workers = max(1, min(int(cfg["features"]["workers"]), len(rows)))
    jobs = [(r, cfg) for r in rows]
    clips: list[Clip] = []
    bar = tqdm(total=len(rows), desc="features", unit="take", file=sys.stderr)
    if workers == 1:
        for job in jobs:
            clips.extend(_worker(job))
            bar.update()
    else:
        audio_mod.warm_librosa()  # one process fills numba's cache; the workers only read it
        with mp.get_context("spawn").Pool(workers) as pool:
            for result in pool.imap(_worker, jobs):
                clips.extend(result)
                bar.update()
    bar.close()

    first = bvh_mod.read_bvh(rows[0]["bvh"])
    num_joints = len(first.names)
    starts = np.cumsum([0] + [len(c.anim) for c in clips])
    table = pd.DataFrame([c.meta for c in clips])
    table["start"], table["stop"] = starts[:-1], starts[1:]
    table = table[CLIP_COLUMNS]
    anim = np.concatenate([c.anim for c in clips])
    speech = np.concatenate([c.audio for c in clips])
    trim = int(cfg["features"]["stats_trim"])
    stats = compute_stats(anim, speech, frame_mask(table, len(anim), trim, (table["split"] == "train").to_numpy()),
                          num_joints, audio_std=audio_std)

    with atomic_dir(out_dir) as tmp:
        np.save(tmp / "anim.npy", anim)
        np.save(tmp / "audio.npy", speech)
        np.save(tmp / "root_pos.npy", np.concatenate([c.root_pos for c in clips]))
        np.save(tmp / "root_rot.npy", np.concatenate([c.root_rot for c in clips]))
        table.to_csv(tmp / "clips.csv", index=False)
        (tmp / "skeleton.json").write_text(json.dumps({
            "names": list(first.names), "parents": [int(p) for p in first.parents],
            "offsets": np.asarray(first.offsets).tolist(), "fps": float(cfg["data"]["fps"]),
            "blocks": {k: [v.start, v.stop] for k, v in block_slices(num_joints).items()},
        }, indent=1))
        np.savez(tmp / "stats.npz", **stats)
    log.info("wrote %d clips, %d frames (%s) to %s", len(table), len(anim), ", ".join(BLOCKS), out_dir)
    return table
