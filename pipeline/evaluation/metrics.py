"""Objective motion metrics as pure numpy/scipy functions (Fréchet distances, histograms, beats, style statistics).

Units follow the project conventions: positions in cm, y up, times in frames unless a name says seconds.
Every threshold is a parameter; `conf/evaluate/default.yaml` mirrors the defaults.
"""
from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import numpy as np
from scipy import linalg
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema

from pipeline.errors import UserError
from pipeline.motion.skeleton import body_parts, hand_joints, upper_body_joints
from pipeline.numerics import PCA, fit_pca

# ----------------------------------------------------------------------------------------------------------
# Fréchet distance
# ----------------------------------------------------------------------------------------------------------

def feature_stats(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean (D,) and covariance (D, D) of a feature set (N, D), unbiased (N - 1)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 2:
        raise ValueError(f"feature set must be (N >= 2, D), got {x.shape}")
    return x.mean(axis=0), np.atleast_2d(np.cov(x, rowvar=False))


def _psd_sqrt(a: np.ndarray) -> np.ndarray:
    """Symmetric square root of a (numerically) positive semi-definite matrix."""
    w, v = linalg.eigh((a + a.T) / 2)
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def frechet_from_stats(mu1: np.ndarray, cov1: np.ndarray, mu2: np.ndarray, cov2: np.ndarray) -> float:
    """Fréchet distance between Gaussians: |mu1 - mu2|^2 + Tr(C1 + C2 - 2 (C1 C2)^(1/2))."""
    mu1, mu2 = np.atleast_1d(mu1), np.atleast_1d(mu2)
    cov1, cov2 = np.atleast_2d(cov1), np.atleast_2d(cov2)
    # Tr((C1 C2)^(1/2)) = Tr((S C2 S)^(1/2)) with S = C1^(1/2): the second form is symmetric PSD, so an
    # eigen-decomposition is exact where scipy.linalg.sqrtm(C1 @ C2) returns complex noise on singular input.
    s = _psd_sqrt(cov1)
    m = s @ cov2 @ s
    tr_covmean = np.sqrt(np.clip(linalg.eigvalsh((m + m.T) / 2), 0.0, None)).sum()
    d = float(np.sum((mu1 - mu2) ** 2) + np.trace(cov1) + np.trace(cov2) - 2.0 * tr_covmean)
    return max(d, 0.0)


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Fréchet distance between two feature sets (N1, D) and (N2, D), each summarised as a Gaussian."""
    return frechet_from_stats(*feature_stats(a), *feature_stats(b))


# ----------------------------------------------------------------------------------------------------------
# FD_raw: windows of normalised pose/velocity features
# ----------------------------------------------------------------------------------------------------------

def normalise(x: np.ndarray, mean: np.ndarray, std: np.ndarray, eps: float = 1e-8) -> np.ndarray:
    """(x - mean) / std, with constant dimensions (std < eps) divided by 1 instead of 0."""
    std = np.asarray(std, dtype=np.float64)
    return (np.asarray(x, dtype=np.float64) - mean) / np.where(std < eps, 1.0, std)


def sliding_windows(x: np.ndarray, length: int, stride: int) -> np.ndarray:
    """Windows (N, length, D) of a clip (F, D), every `stride` frames; N = 0 when the clip is too short."""
    x = np.asarray(x)
    if x.shape[0] < length:
        return np.empty((0, length) + x.shape[1:], dtype=x.dtype)
    view = np.lib.stride_tricks.sliding_window_view(x, length, axis=0)[::stride]  # (N, D..., length)
    return np.moveaxis(view, -1, 1)


def raw_window_features(clips: Iterable[np.ndarray], mean: np.ndarray, std: np.ndarray, pca: PCA,
                        length: int = 30, stride: int = 10) -> np.ndarray:
    """Flattened windows (N, length * (k + 1)) of normalised, PCA-projected per-frame features of all clips."""
    out = [sliding_windows(pca.coordinates(normalise(c, mean, std)), length, stride) for c in clips]
    out = [w.reshape(w.shape[0], int(np.prod(w.shape[1:]))) for w in out]
    return np.concatenate(out, axis=0) if out else np.empty((0, 0))


def fd_raw(generated: Iterable[np.ndarray], reference: Sequence[np.ndarray], mean: np.ndarray, std: np.ndarray,
           length: int = 30, stride: int = 10, frame_components: int = 16) -> float:
    """FD between windows of raw normalised features (e.g. the pose state y) of generated and reference clips.

    Each frame is projected on the reference's first `frame_components` principal axes (plus the residual
    norm) so that a window of `length` frames stays small enough for a covariance estimate.
    """
    pca = fit_pca([normalise(c, mean, std) for c in reference], frame_components)
    a = raw_window_features(generated, mean, std, pca, length, stride)
    b = raw_window_features(reference, mean, std, pca, length, stride)
    if a.shape[0] < 2 or b.shape[0] < 2:
        raise UserError(f"fd_raw needs at least 2 windows of {length} frames per set, "
                        f"got {a.shape[0]} and {b.shape[0]}")
    return frechet_distance(a, b)


# ----------------------------------------------------------------------------------------------------------
# Derivatives and kinetic features
# ----------------------------------------------------------------------------------------------------------

def derivative(pos: np.ndarray, dt: float, order: int = 1) -> np.ndarray:
    """Finite-difference derivative of positions (F, ...) along frames: (F - order, ...), exact on polynomials."""
    return np.diff(np.asarray(pos, dtype=np.float64), n=order, axis=0) / dt**order


def joint_speed(pos: np.ndarray, dt: float) -> np.ndarray:
    """Per-joint speed (F - 1, J) from global positions (F, J, 3)."""
    return np.linalg.norm(derivative(pos, dt, 1), axis=-1)


def joint_accel(pos: np.ndarray, dt: float) -> np.ndarray:
    """Per-joint acceleration magnitude (F - 2, J) from global positions (F, J, 3)."""
    return np.linalg.norm(derivative(pos, dt, 2), axis=-1)


def joint_jerk(pos: np.ndarray, dt: float) -> np.ndarray:
    """Per-joint jerk magnitude (F - 3, J) from global positions (F, J, 3)."""
    return np.linalg.norm(derivative(pos, dt, 3), axis=-1)


def magnitude_stats(values: np.ndarray) -> dict[str, float]:
    """Mean, standard deviation and 95th percentile of a set of magnitudes."""
    v = np.asarray(values, dtype=np.float64).ravel()
    return {"mean": float(v.mean()), "std": float(v.std()), "p95": float(np.percentile(v, 95))}


def accel_stats(pos: np.ndarray, dt: float) -> dict[str, float]:
    """Statistics of joint acceleration magnitudes (cm/s^2) over frames and joints."""
    return magnitude_stats(joint_accel(pos, dt))


def jerk_stats(pos: np.ndarray, dt: float) -> dict[str, float]:
    """Statistics of joint jerk magnitudes (cm/s^3) over frames and joints."""
    return magnitude_stats(joint_jerk(pos, dt))


def kinetic_features(pos: np.ndarray, dt: float) -> np.ndarray:
    """FID_k-style clip descriptor (2J,): per-joint mean squared velocity, then mean squared acceleration."""
    v2 = np.sum(derivative(pos, dt, 1) ** 2, axis=-1).mean(axis=0)
    a2 = np.sum(derivative(pos, dt, 2) ** 2, axis=-1).mean(axis=0)
    return np.concatenate([v2, a2])


def fd_kinetic(generated: np.ndarray, reference: np.ndarray, standardize: bool = True, eps: float = 1e-8) -> float:
    """FD between kinetic features (N, 2J) of generated and reference clips.

    With `standardize`, both sets are scaled by the reference's per-dimension mean and std first (velocities
    and accelerations differ by orders of magnitude); the reference alone fixes the scale, so a generated
    set cannot move its own yardstick.
    """
    generated, reference = np.asarray(generated, np.float64), np.asarray(reference, np.float64)
    if standardize:
        mean, std = reference.mean(axis=0), reference.std(axis=0)
        generated, reference = normalise(generated, mean, std, eps), normalise(reference, mean, std, eps)
    return frechet_distance(generated, reference)


# ----------------------------------------------------------------------------------------------------------
# Hellinger distance between histograms
# ----------------------------------------------------------------------------------------------------------

def shared_edges(a: np.ndarray, b: np.ndarray, n_bins: int, upper_percentile: float) -> np.ndarray:
    """Bin edges (n_bins + 1,) from both samples' minimum to the larger of their `upper_percentile`-th
    percentiles (100: their maximum)."""
    lo = min(np.min(a), np.min(b))
    hi = max(np.percentile(a, upper_percentile), np.percentile(b, upper_percentile))
    if hi <= lo:
        hi = lo + 1.0
    return np.linspace(lo, hi, n_bins + 1)


def hellinger(p: np.ndarray, q: np.ndarray) -> float:
    """Hellinger distance sqrt(1 - sum sqrt(p q)) between two histograms (normalised here): 0 equal, 1 disjoint."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    p, q = p / p.sum(), q / q.sum()
    # The equivalent form |sqrt p - sqrt q| / sqrt 2 has no cancellation: exactly 0 for equal histograms.
    return float(min(1.0, np.linalg.norm(np.sqrt(p) - np.sqrt(q)) / np.sqrt(2.0)))


def hellinger_samples(a: np.ndarray, b: np.ndarray, n_bins: int, upper_percentile: float) -> float:
    """Hellinger distance between the histograms of two samples on shared bins.

    Below 100, `upper_percentile` ends the bins at that percentile and counts larger values in the last bin:
    with bins up to the maximum, one outlier frame (a pop of 36 cm in one frame) put nearly every value of
    both samples in the first bin and the distance near 0.
    """
    a, b = np.ravel(a), np.ravel(b)
    edges = shared_edges(a, b, n_bins, upper_percentile)
    a, b = np.minimum(a, edges[-1]), np.minimum(b, edges[-1])
    return hellinger(np.histogram(a, edges)[0], np.histogram(b, edges)[0])


def hellinger_by_part(generated: np.ndarray, reference: np.ndarray, parts: Mapping[str, np.ndarray],
                      n_bins: int, upper_percentile: float) -> dict[str, float]:
    """Hellinger distance per body part between per-joint values (F1, J) and (F2, J), pooled over the part's joints."""
    return {p: hellinger_samples(generated[:, idx], reference[:, idx], n_bins, upper_percentile)
            for p, idx in parts.items()}


def hellinger_motion(generated: Sequence[np.ndarray], reference: Sequence[np.ndarray], names: Sequence[str],
                     dt: float, parents: Sequence[int] | None, n_bins: int,
                     upper_percentile: float) -> dict[str, dict[str, float]]:
    """Hellinger distances of joint speed and acceleration histograms per body part, clips (F, J, 3) pooled."""
    parts = body_parts(names, parents)
    out = {}
    for key, fn in (("speed", joint_speed), ("accel", joint_accel)):
        gen = np.concatenate([fn(p, dt) for p in generated], axis=0)
        ref = np.concatenate([fn(p, dt) for p in reference], axis=0)
        out[key] = hellinger_by_part(gen, ref, parts, n_bins, upper_percentile)
    return out


# ----------------------------------------------------------------------------------------------------------
# Beat alignment
# ----------------------------------------------------------------------------------------------------------

def audio_onset_frames(wave: np.ndarray, sr: int, fps: float, hop_s: float = 0.01) -> np.ndarray:
    """Audio onsets (librosa.onset on the waveform) as fractional motion frames."""
    import librosa

    hop = max(1, int(round(sr * hop_s)))
    times = librosa.onset.onset_detect(y=np.asarray(wave, dtype=np.float32), sr=sr, hop_length=hop, units="time")
    return np.asarray(times, dtype=np.float64) * fps


def motion_beat_frames(pos: np.ndarray, joints: np.ndarray, dt: float, smooth: float = 5.0) -> np.ndarray:
    """Motion beats: local minima of the mean speed of `joints` (central differences, Gaussian-smoothed)."""
    vel = np.gradient(np.asarray(pos, dtype=np.float64)[:, joints], dt, axis=0)
    speed = np.linalg.norm(vel, axis=-1).mean(axis=1)
    if smooth > 0:
        speed = gaussian_filter1d(speed, smooth, mode="nearest")
    return argrelextrema(speed, np.less)[0].astype(np.float64)


def beat_align_score(motion_beats: np.ndarray, audio_beats: np.ndarray, sigma: float = 3.0) -> float:
    """Li et al. 2021 beat alignment: mean over motion beats of exp(-d^2 / 2 sigma^2), d = frames to nearest onset.

    NaN when there is no motion beat or no onset (undefined, not zero).
    """
    m = np.asarray(motion_beats, dtype=np.float64)
    a = np.asarray(audio_beats, dtype=np.float64)
    if m.size == 0 or a.size == 0:
        return float("nan")
    d2 = np.min((m[:, None] - a[None, :]) ** 2, axis=1)
    return float(np.mean(np.exp(-d2 / (2.0 * sigma**2))))


def beat_align_clip(pos: np.ndarray, names: Sequence[str], wave: np.ndarray, sr: int, fps: float,
                    parents: Sequence[int] | None = None, sigma: float = 3.0, smooth: float = 5.0,
                    hop_s: float = 0.01) -> float:
    """Beat alignment of one clip's motion (F, J, 3) with a waveform (its own, or another for a baseline)."""
    beats = motion_beat_frames(pos, upper_body_joints(names, parents), 1.0 / fps, smooth)
    return beat_align_score(beats, audio_onset_frames(wave, sr, fps, hop_s), sigma)


# ----------------------------------------------------------------------------------------------------------
# Foot sliding, diversity
# ----------------------------------------------------------------------------------------------------------

def foot_sliding(pos: np.ndarray, feet: np.ndarray, dt: float, contact_height: float = 5.0,
                 contact_vspeed: float = 15.0, up: int = 1) -> float:
    """Mean horizontal foot speed (cm/s) over frames where a foot is in ground contact; NaN if it never is.

    Contact: the joint is within `contact_height` cm of its lowest point in the clip (so it works for any
    ground level and for ankles as well as toes) and its vertical speed is below `contact_vspeed` cm/s.
    """
    p = np.asarray(pos, dtype=np.float64)[:, feet]
    vel = derivative(p, dt, 1)                          # (F - 1, K, 3), between frames t and t + 1
    height = p[..., up] - p[..., up].min(axis=0)
    mid_height = 0.5 * (height[1:] + height[:-1])
    contact = (mid_height < contact_height) & (np.abs(vel[..., up]) < contact_vspeed)
    horiz = np.linalg.norm(np.delete(vel, up, axis=-1), axis=-1)
    return float(horiz[contact].mean()) if contact.any() else float("nan")


def diversity(samples: np.ndarray) -> float:
    """Mean pairwise distance between S samples (S, ..., C): Euclidean over the last axis, averaged over the rest."""
    x = np.asarray(samples, dtype=np.float64)
    if x.shape[0] < 2:
        raise ValueError("diversity needs at least two samples")
    i, j = np.triu_indices(x.shape[0], k=1)
    # One pair at a time into the (pairs, ...) array of distances, then one mean over it: the same numbers as
    # norm(x[i] - x[j]) at once, without its copies (19 full-corpus takes: 171 pairs, 7 GB).
    dist = np.empty((len(i),) + x.shape[1:-1])
    for k, (a, b) in enumerate(zip(i, j)):
        dist[k] = np.linalg.norm(x[a] - x[b], axis=-1)
    return float(dist.mean())


# ----------------------------------------------------------------------------------------------------------
# Style statistics and correlation
# ----------------------------------------------------------------------------------------------------------

def style_stats(pos: np.ndarray, names: Sequence[str], dt: float, parents: Sequence[int] | None = None,
                root: int = 0, up: int = 1) -> dict[str, float]:
    """Style statistics of a clip from global joint positions (F, J, 3), in cm and cm/s.

    hand_height: mean height of both wrists; hand_radius: mean horizontal distance of the wrists from the
    vertical axis through the root joint; hand_spread: mean distance between the wrists; sway: mean
    horizontal speed of the root joint.
    """
    p = np.asarray(pos, dtype=np.float64)
    left, right = hand_joints(names, parents)
    hands = p[:, [left, right]]                                        # (F, 2, 3)
    horiz = [a for a in range(3) if a != up]
    radial = hands[..., horiz] - p[:, None, root][..., horiz]
    root_vel = derivative(p[:, root][:, horiz], dt, 1)
    return {
        "hand_height": float(hands[..., up].mean()),
        "hand_radius": float(np.linalg.norm(radial, axis=-1).mean()),
        "hand_spread": float(np.linalg.norm(hands[:, 0] - hands[:, 1], axis=-1).mean()),
        "sway": float(np.linalg.norm(root_vel, axis=-1).mean()),
    }


def pearson(x: np.ndarray, y: np.ndarray) -> float:
    """Pearson correlation of two equally long samples; NaN when either is constant or shorter than 2."""
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if x.size != y.size:
        raise ValueError(f"samples differ in length: {x.size} vs {y.size}")
    if x.size < 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    xc, yc = x - x.mean(), y - y.mean()
    return float(np.clip(xc @ yc / np.sqrt((xc @ xc) * (yc @ yc)), -1.0, 1.0))
