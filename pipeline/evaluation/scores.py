"""Distribution, timing and quality metrics of one output set against its ground truth.

Every distance also gets a ground-truth reference `<name>_gt`: the same distance between other real takes of
the same styles (the training takes) and the reference clips, i.e. what real motion of the right styles but
not of this audio scores; where no other take exists, between the first and second halves of the reference
clips. Per-clip scores (beat alignment, jerk, foot sliding) get the ground truth's own value as `<name>_gt`;
beat alignment also the mismatched ground truth (a take's motion against another take's audio).
"""
from __future__ import annotations

import logging
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from pipeline import audio as audio_mod
from pipeline.evaluation import metrics as M
from pipeline.motion.skeleton import body_parts, foot_joints, upper_body_joints
from pipeline.evaluation.data import Motion

log = logging.getLogger(__name__)


def halves(clips: Sequence[Motion]) -> tuple[list[Motion], list[Motion]]:
    """First and second halves of every clip (same styles and audio on both sides)."""
    return [c.crop(0, c.frames // 2) for c in clips], [c.crop(c.frames // 2, None) for c in clips]


def segments(m: Motion, length: int) -> list[Motion]:
    """Non-overlapping segments of about `length` frames, at least two per clip (FID_k needs several samples)."""
    n = max(2, m.frames // length)
    size = m.frames // n
    return [m.crop(k * size, (k + 1) * size) for k in range(n)]


# ----------------------------------------------------------------------------------------------------------
# Distribution distances
# ----------------------------------------------------------------------------------------------------------

def varying_dims(clips: Sequence[np.ndarray], tol: float = 1e-9) -> np.ndarray:
    """Columns that are not one constant over every frame of every clip (e.g. bone-length lpos)."""
    # Per-clip extremes, not the ptp of one concatenation: the same numbers without a copy of every pose
    # (7 GB for the full corpus's held-out set, which ran a 24-GB machine out of memory).
    hi = np.max([c.max(axis=0) for c in clips], axis=0)
    lo = np.min([c.min(axis=0) for c in clips], axis=0)
    return np.flatnonzero(hi - lo > tol)


def fd_raw(gen: Sequence[Motion], ref: Sequence[Motion], mean: np.ndarray, std: np.ndarray,
           cfg: Mapping[str, Any]) -> float:
    """FD of windows of the normalised pose state y.

    Columns constant at one value over both sets are dropped first: they add nothing to any term of the
    distance (nor to the reference's principal axes), but they triple the cost of the eigen-decompositions.
    """
    keep = varying_dims([g.pose for g in gen] + [r.pose for r in ref])
    # The generated clips' columns are taken one clip at a time, as fd_raw reads them (no copy of the whole set).
    return M.fd_raw((g.pose[:, keep] for g in gen), [r.pose[:, keep] for r in ref], mean[keep], std[keep],
                    length=int(cfg["window"]), stride=int(cfg["stride"]),
                    frame_components=int(cfg["frame_components"]))


def fd_kinetic(gen: Sequence[Motion], ref: Sequence[Motion], segment: int) -> float:
    """FID_k-style distance of per-segment kinetic descriptors (root-space joint positions)."""
    a = np.stack([M.kinetic_features(s.local, s.dt) for g in gen for s in segments(g, segment)])
    b = np.stack([M.kinetic_features(s.local, s.dt) for r in ref for s in segments(r, segment)])
    return M.fd_kinetic(a, b)


def hellinger(gen: Sequence[Motion], ref: Sequence[Motion], fn: Callable[[np.ndarray, float], np.ndarray],
              bins: int, upper_percentile: float) -> dict[str, float]:
    """Hellinger distance per body part between per-joint speed or acceleration histograms."""
    first = ref[0]
    parts = body_parts(first.names, first.parents)
    a = np.concatenate([fn(g.local, g.dt) for g in gen])
    b = np.concatenate([fn(r.local, r.dt) for r in ref])
    return M.hellinger_by_part(a, b, parts, bins, upper_percentile)


# ----------------------------------------------------------------------------------------------------------
# Per-clip scores
# ----------------------------------------------------------------------------------------------------------

class Onsets:
    """Audio onsets (motion frames) per WAV file, computed once."""

    def __init__(self, sample_rate: int, fps: float, hop_s: float) -> None:
        self.sample_rate, self.fps, self.hop_s = sample_rate, fps, hop_s
        self._cache: dict[Path, np.ndarray] = {}

    def __call__(self, wav: Path) -> np.ndarray:
        """Onset frames of one WAV."""
        key = Path(wav).resolve()
        if key not in self._cache:
            x = audio_mod.load_audio(wav, self.sample_rate)
            self._cache[key] = M.audio_onset_frames(x, self.sample_rate, self.fps, self.hop_s)
        return self._cache[key]


def beat_align(m: Motion, onsets: np.ndarray, cfg: Mapping[str, Any], frames: int | None = None) -> float:
    """Beat alignment of a clip's upper-body beats with onsets, over its first `frames` frames."""
    pos = m.positions if frames is None else m.positions[:frames]
    onsets = onsets if frames is None else onsets[onsets < frames]
    beats = M.motion_beat_frames(pos, upper_body_joints(m.names, m.parents), m.dt, float(cfg["smooth"]))
    return M.beat_align_score(beats, onsets, float(cfg["sigma"]))


def mismatched_pairs(clips: Sequence[Motion], pool: Sequence[Motion] | None = None) -> list[tuple[Motion, Motion]]:
    """(motion, audio donor) pairs: each clip's motion with the audio of the next other take of its style in
    `pool` (default: the clips themselves), else of the next other take at all."""
    pool = sorted(pool if pool is not None else clips, key=lambda m: m.name)
    pairs = []
    for c in clips:
        others = [p for p in pool if p.name != c.name and p.wav != c.wav]
        same = [p for p in others if p.style == c.style]
        cands = same or others
        if not cands:
            continue
        after = [p for p in cands if p.name > c.name]
        pairs.append((c, (after or cands)[0]))
    return pairs


def _nanmean(values: Sequence[float]) -> float:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def pooled(clips: Sequence[Motion], fn: Callable[[np.ndarray, float], np.ndarray]) -> float:
    """Mean of a per-frame, per-joint magnitude over every frame and joint of all clips."""
    v = np.concatenate([fn(c.positions, c.dt).ravel() for c in clips])
    return float(v.mean())


def feet_sliding(clips: Sequence[Motion], cfg: Mapping[str, Any]) -> float:
    """Mean over clips of the horizontal foot speed in ground contact (cm/s)."""
    first = clips[0]
    feet = foot_joints(first.names, first.parents)
    if feet.size == 0:
        return float("nan")
    return _nanmean([M.foot_sliding(c.positions, feet, c.dt, float(cfg["contact_height"]),
                                    float(cfg["contact_vspeed"])) for c in clips])


def _diversity_of(group: Sequence[Motion]) -> float:
    n = min(c.frames for c in group)
    return M.diversity(np.stack([c.local[:n] for c in group]))


def seed_diversity(gen: Sequence[Motion], key: Callable[[Motion], Any]) -> float:
    """Mean pairwise distance (cm per joint and frame, root space) between seeds of the same audio and style."""
    groups: dict[Any, list[Motion]] = defaultdict(list)
    for g in gen:
        groups[key(g)].append(g)
    return _nanmean([_diversity_of(g) for g in groups.values() if len(g) > 1])


def gt_diversity(ref: Sequence[Motion]) -> float:
    """The ground truth's counterpart: mean pairwise distance between takes of the same style (all takes when no
    style has two)."""
    groups: dict[str | None, list[Motion]] = defaultdict(list)
    for r in ref:
        groups[r.style].append(r)
    multi = [g for g in groups.values() if len(g) > 1]
    if multi:
        return _nanmean([_diversity_of(g) for g in multi])
    if len(ref) > 1:
        return _diversity_of(ref)
    return _diversity_of(list(halves(ref)[0]) + list(halves(ref)[1]))  # one take: its two halves


# ----------------------------------------------------------------------------------------------------------
# One set
# ----------------------------------------------------------------------------------------------------------

def set_metrics(gen: Sequence[Motion], ref: Sequence[Motion], onsets: Onsets, mean: np.ndarray, std: np.ndarray,
                cfg: Mapping[str, Any], group_key: Callable[[Motion], Any],
                donors: Sequence[Motion] | None = None, others: Sequence[Motion] | None = None) -> dict[str, Any]:
    """Every distribution and per-clip metric of generated clips `gen` against ground-truth clips `ref`;
    mismatched audio comes from `donors` (default: `ref`), the distances' references from `others` (other real
    takes of the same styles; default: the halves of `ref`)."""
    fps = 1.0 / ref[0].dt
    seg = max(4, int(round(float(cfg["kinetic_segment_s"]) * fps)))
    bins, top = int(cfg["hist_bins"]), float(cfg["hist_upper_percentile"])
    ref_a, ref_b = (list(others), list(ref)) if others else halves(ref)
    out: dict[str, Any] = {"n_clips": len(gen), "n_gt_clips": len(ref), "n_gt_reference_clips": len(others or [])}
    out["fd_raw"] = fd_raw(gen, ref, mean, std, cfg["fd"])
    out["fd_raw_gt"] = fd_raw(ref_a, ref_b, mean, std, cfg["fd"])
    out["fd_kinetic"] = fd_kinetic(gen, ref, seg)
    out["fd_kinetic_gt"] = fd_kinetic(ref_a, ref_b, seg)
    for name, fn in (("speed", M.joint_speed), ("accel", M.joint_accel)):
        parts = hellinger(gen, ref, fn, bins, top)
        parts_gt = hellinger(ref_a, ref_b, fn, bins, top)
        out[f"hellinger_{name}"] = float(np.mean(list(parts.values())))
        out[f"hellinger_{name}_gt"] = float(np.mean(list(parts_gt.values())))
        out[f"hellinger_{name}_by_part"] = parts
        out[f"hellinger_{name}_by_part_gt"] = parts_gt

    bcfg = cfg["beat"]
    gen_beats = [beat_align(g, onsets(g.wav), bcfg) for g in gen]
    out["beat_align"] = _nanmean(gen_beats)
    out["beat_align_gt"] = _nanmean([beat_align(r, onsets(r.wav), bcfg) for r in ref])
    mism = [beat_align(m, onsets(d.wav), bcfg, frames=min(m.frames, d.frames))
            for m, d in mismatched_pairs(ref, donors)]
    out["beat_align_mismatched_gt"] = _nanmean(mism)
    out["beat_align_above_mismatched"] = out["beat_align"] - out["beat_align_mismatched_gt"]

    out["jerk"] = pooled(gen, M.joint_jerk)
    out["jerk_gt"] = pooled(ref, M.joint_jerk)
    out["accel"] = pooled(gen, M.joint_accel)
    out["accel_gt"] = pooled(ref, M.joint_accel)
    out["foot_sliding"] = feet_sliding(gen, cfg["foot"])
    out["foot_sliding_gt"] = feet_sliding(ref, cfg["foot"])
    out["diversity"] = seed_diversity(gen, group_key)
    out["diversity_gt"] = gt_diversity(ref)
    for g, b in zip(gen, gen_beats):
        g.meta["beat_align"] = b
    return out
