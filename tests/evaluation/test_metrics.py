"""Every metric on inputs with a known answer."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import linalg

from pipeline.evaluation import metrics as M
from pipeline.errors import UserError
from pipeline.motion.skeleton import BODY_PARTS, body_parts

DT = 1.0 / 60.0

ZEGGS_LIKE = [
    "Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "HeadEnd",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightHandThumb1", "RightHandIndex1",
    "RightHandIndex2", "RightHandRing1", "RightForeArmEnd",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftHandThumb1", "LeftHandIndex1",
    "LeftHandPinky1",
    "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
]


# ---------------------------------------------------------------- Fréchet distance

def test_fd_identical_sets_is_zero() -> None:
    x = np.random.default_rng(0).normal(size=(500, 6))
    assert M.frechet_distance(x, x) == pytest.approx(0.0, abs=1e-8)


def test_fd_shifted_set_is_squared_shift() -> None:
    rng = np.random.default_rng(1)
    cov = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.3], [0.0, 0.3, 0.5]])
    shift = np.array([1.0, -2.0, 0.5])
    x = rng.multivariate_normal(np.zeros(3), cov, size=20000)
    # Same samples shifted: covariances are identical, so the distance is exactly |shift|^2.
    assert M.frechet_distance(x, x + shift) == pytest.approx(shift @ shift, rel=1e-9)
    # Independent samples: |shift|^2 within sampling tolerance. The error is dominated by 2 shift . (mean
    # error), whose std is 2 sqrt(2 shift' C shift / n) = 0.038 here: allow 4 of them.
    y = rng.multivariate_normal(shift, cov, size=20000)
    tol = 4 * 2 * np.sqrt(2 * shift @ cov @ shift / 20000)
    assert M.frechet_distance(x, y) == pytest.approx(shift @ shift, abs=tol)


def test_fd_closed_form_for_diagonal_gaussians() -> None:
    a, b = np.array([1.0, 2.0, 3.0]), np.array([2.0, 2.0, 0.5])
    mu1, mu2 = np.zeros(3), np.array([0.0, 1.0, 0.0])
    expected = 1.0 + np.sum((a - b) ** 2)  # |mu|^2 + sum (sigma1 - sigma2)^2
    assert M.frechet_from_stats(mu1, np.diag(a**2), mu2, np.diag(b**2)) == pytest.approx(expected, rel=1e-10)


def test_fd_matches_scipy_sqrtm_and_survives_singular_covariances() -> None:
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(40, 5)), rng.normal(size=(60, 5)) * 1.5 + 0.2
    mu1, c1 = M.feature_stats(a)
    mu2, c2 = M.feature_stats(b)
    ref = np.sum((mu1 - mu2) ** 2) + np.trace(c1 + c2 - 2 * linalg.sqrtm(c1 @ c2).real)
    assert M.frechet_from_stats(mu1, c1, mu2, c2) == pytest.approx(ref, rel=1e-8)
    # Fewer samples than dimensions: rank-deficient covariances, still finite and >= 0.
    few_a, few_b = rng.normal(size=(5, 50)), rng.normal(size=(6, 50))
    d = M.frechet_distance(few_a, few_b)
    assert np.isfinite(d) and d >= 0.0
    assert M.frechet_distance(few_a, few_a) == pytest.approx(0.0, abs=1e-8)


# ---------------------------------------------------------------- FD_raw windows

def test_sliding_windows_shape_and_content() -> None:
    x = np.arange(20 * 2).reshape(20, 2)
    w = M.sliding_windows(x, 5, 3)
    assert w.shape == (6, 5, 2)  # starts 0, 3, ..., 15
    np.testing.assert_array_equal(w[2], x[6:11])
    assert M.sliding_windows(x[:3], 5, 1).shape == (0, 5, 2)


def test_fd_raw_zero_for_same_clips_and_grows_with_a_pose_offset() -> None:
    rng = np.random.default_rng(4)
    t = np.arange(600)[:, None]
    clips = [np.sin(t / (7 + k) + rng.normal(size=(1, 12))) * 3 + rng.normal(size=(600, 12)) * 0.1 for k in range(3)]
    mean, std = np.concatenate(clips).mean(0), np.concatenate(clips).std(0)
    std[0] = 0.0  # a constant dimension must not blow up the normalisation
    kw = dict(length=20, stride=10, frame_components=4)
    assert M.fd_raw(clips, clips, mean, std, **kw) == pytest.approx(0.0, abs=1e-6)
    near = M.fd_raw([c + 0.1 for c in clips], clips, mean, std, **kw)
    far = M.fd_raw([c + 1.0 for c in clips], clips, mean, std, **kw)
    assert 0.0 < near < far
    with pytest.raises(UserError):
        M.fd_raw([clips[0][:10]], clips, mean, std, **kw)


# ---------------------------------------------------------------- derivatives, kinetic features

def test_accel_and_jerk_exact_on_polynomials() -> None:
    t = np.arange(100) * DT
    pos = np.zeros((100, 2, 3))
    pos[:, 0, 0] = 0.5 * 30.0 * t**2        # constant acceleration 30 cm/s^2
    pos[:, 1, 2] = 40.0 * t**3 / 6.0        # constant jerk 40 cm/s^3
    acc = M.joint_accel(pos, DT)
    np.testing.assert_allclose(acc[:, 0], 30.0, rtol=1e-6)
    np.testing.assert_allclose(M.joint_jerk(pos, DT)[:, 1], 40.0, rtol=1e-4)
    np.testing.assert_allclose(M.joint_jerk(pos, DT)[:, 0], 0.0, atol=1e-3)
    s = M.accel_stats(pos[:, :1], DT)
    assert s["mean"] == pytest.approx(30.0, rel=1e-6) and s["std"] == pytest.approx(0.0, abs=1e-4)
    assert M.jerk_stats(pos[:, 1:], DT)["p95"] == pytest.approx(40.0, rel=1e-4)


def test_kinetic_features_of_uniform_motion_and_circle() -> None:
    t = np.arange(241) * DT
    pos = np.zeros((241, 2, 3))
    pos[:, 0, 0] = 50.0 * t                                     # 50 cm/s straight line: no acceleration
    w, r = 2 * np.pi, 10.0                                      # circle: speed r w, acceleration r w^2
    pos[:, 1, 0], pos[:, 1, 2] = r * np.cos(w * t), r * np.sin(w * t)
    k = M.kinetic_features(pos, DT)
    assert k.shape == (4,)
    assert k[0] == pytest.approx(2500.0, rel=1e-9)
    # Finite differences of a circle shrink the speed by sinc(w dt / 2): a 0.1 % (speed^2) / 0.2 % error.
    assert k[1] == pytest.approx((r * w) ** 2, rel=3e-3)
    assert k[2] == pytest.approx(0.0, abs=1e-6)
    assert k[3] == pytest.approx((r * w * w) ** 2, rel=5e-3)


def test_fd_kinetic_identical_zero_and_shift_known_after_standardisation() -> None:
    rng = np.random.default_rng(5)
    ref = rng.normal(size=(300, 4)) * [1.0, 10.0, 100.0, 1000.0] + 5000.0
    assert M.fd_kinetic(ref, ref) == pytest.approx(0.0, abs=1e-8)
    # Shift every dimension by one reference std: after standardisation that is |1|^2 per dimension.
    gen = ref + ref.std(axis=0)
    assert M.fd_kinetic(gen, ref) == pytest.approx(4.0, rel=1e-9)


# ---------------------------------------------------------------- Hellinger

def test_hellinger_known_values() -> None:
    assert M.hellinger([1, 2, 3], [2, 4, 6]) == pytest.approx(0.0, abs=1e-12)
    assert M.hellinger([1, 0], [0, 1]) == pytest.approx(1.0)
    assert M.hellinger([1, 0], [1, 1]) == pytest.approx(math.sqrt(1 - math.sqrt(0.5)))


def test_hellinger_samples_shared_bins() -> None:
    rng = np.random.default_rng(6)
    a = rng.uniform(0, 1, 5000)
    assert M.hellinger_samples(a, a, n_bins=50, upper_percentile=100.0) == pytest.approx(0.0, abs=1e-12)
    assert M.hellinger_samples(a, a + 2.0, n_bins=30, upper_percentile=100.0) == pytest.approx(1.0)  # disjoint supports
    same = np.full(10, 3.0)
    assert M.hellinger_samples(same, same, n_bins=50, upper_percentile=100.0) == pytest.approx(0.0, abs=1e-12)


def test_hellinger_bins_ending_at_a_percentile_survive_one_outlier() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(5.0, 1.0, 20000), rng.normal(7.0, 1.0, 20000)
    clean = M.hellinger_samples(a, b, n_bins=50, upper_percentile=99.5)
    assert 0.6 < clean < 0.8
    popped = np.append(a, 1.0e4)  # one frame of a pop
    # bins up to the maximum: nearly all in bin 0
    assert M.hellinger_samples(popped, b, n_bins=50, upper_percentile=100.0) < 0.2
    assert M.hellinger_samples(popped, b, n_bins=50, upper_percentile=99.5) == pytest.approx(clean, abs=0.01)
    # values above the last edge count in the last bin: 0.4% of b moved far out still shows
    far = b.copy()
    far[:80] = 1.0e4
    assert M.hellinger_samples(far, b, n_bins=50, upper_percentile=99.5) > 0.02  # dropped, they gave 0.001


def test_hellinger_by_part() -> None:
    rng = np.random.default_rng(7)
    ref = rng.uniform(0, 1, (1000, 4))
    gen = ref.copy()
    gen[:, 2:] += 5.0  # only the "legs" joints differ
    parts = {"arms": np.array([0, 1]), "legs": np.array([2, 3])}
    d = M.hellinger_by_part(gen, ref, parts, n_bins=20, upper_percentile=100.0)
    assert d["arms"] == pytest.approx(0.0, abs=1e-12) and d["legs"] == pytest.approx(1.0)


# ---------------------------------------------------------------- beat alignment

def test_beat_align_score_perfect_and_shifted() -> None:
    beats = np.arange(10, 600, 40, dtype=float)
    assert M.beat_align_score(beats, beats, sigma=3.0) == pytest.approx(1.0)
    assert M.beat_align_score(beats + 2.0, beats, sigma=3.0) == pytest.approx(math.exp(-4 / 18))
    # Nearest onset wins: onsets at 0 and 10, a beat at 9 is 1 frame away.
    assert M.beat_align_score([9.0], [0.0, 10.0], sigma=2.0) == pytest.approx(math.exp(-1 / 8))
    assert math.isnan(M.beat_align_score([], beats))


def test_motion_beats_are_speed_minima_of_a_sinusoid() -> None:
    period = 40
    f = np.arange(400)
    pos = np.zeros((400, 3, 3))
    pos[:, :, 0] = 20.0 * np.sin(2 * np.pi * f / period)[:, None]  # speed zero at f = 10, 30, 50, ...
    beats = M.motion_beat_frames(pos, np.arange(3), DT, smooth=2.0)
    np.testing.assert_allclose(beats, np.arange(10, 391, 20), atol=1e-9)


def test_audio_onsets_of_a_click_train_land_on_motion_frames() -> None:
    sr, fps = 16000, 60.0
    click_frames = np.arange(30, 300, 30)           # every 0.5 s, as motion frames
    wave = np.zeros(int(sr * 5.5), dtype=np.float32)
    rng = np.random.default_rng(8)
    for cf in click_frames:
        s = int(cf / fps * sr)
        wave[s:s + 400] += rng.normal(size=400).astype(np.float32) * np.exp(-np.arange(400) / 80.0)
    onsets = M.audio_onset_frames(wave, sr, fps, hop_s=0.01)
    assert len(onsets) == len(click_frames)
    np.testing.assert_allclose(onsets, click_frames, atol=1.5)
    # End to end: motion beats placed on the clicks align (near 1), beats half a period off do not.
    assert M.beat_align_score(click_frames, onsets, sigma=3.0) > 0.9
    assert M.beat_align_score(click_frames + 15, onsets, sigma=3.0) < 1e-3


# ---------------------------------------------------------------- foot sliding, diversity

def test_foot_sliding_counts_only_grounded_frames() -> None:
    t = np.arange(120) * DT
    pos = np.zeros((120, 3, 3))
    pos[:, 0, 0] = 10.0 * t                      # grounded foot sliding at 10 cm/s
    pos[:, 1, 1] = 0.0                           # grounded foot standing still
    pos[1:, 2, 1] = 50.0                         # a foot that leaves its lowest point at once and stays up...
    pos[:, 2, 0] = 100.0 * t                     # ... moving fast horizontally: never counted
    assert M.foot_sliding(pos, np.array([0, 1, 2]), DT) == pytest.approx(5.0, rel=1e-9)
    assert M.foot_sliding(pos, np.array([0]), DT) == pytest.approx(10.0, rel=1e-9)
    assert math.isnan(M.foot_sliding(pos, np.array([2]), DT))
    # Low but moving up fast (faster than contact_vspeed) is not contact either.
    lift = np.zeros((60, 1, 3))
    lift[:, 0, 1] = 0.1 * np.arange(60)          # 6 cm/s up: contact while within 5 cm of the bottom
    lift[:, 0, 0] = 2.0 * np.arange(60)          # 120 cm/s sideways
    assert M.foot_sliding(lift, np.array([0]), DT) == pytest.approx(120.0)
    assert math.isnan(M.foot_sliding(lift, np.array([0]), DT, contact_vspeed=5.0))


def test_diversity_pair_by_pair_is_the_all_pairs_formula() -> None:
    x = np.random.default_rng(4).normal(size=(7, 40, 5, 3))
    i, j = np.triu_indices(7, k=1)
    assert M.diversity(x) == float(np.linalg.norm(x[i] - x[j], axis=-1).mean())


def test_diversity_known_geometry() -> None:
    base = np.zeros((50, 4, 3))
    two = np.stack([base, base + [3.0, 4.0, 0.0]])
    assert M.diversity(two) == pytest.approx(5.0)
    tri = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, math.sqrt(3.0)]])   # equilateral, side 2
    assert M.diversity(tri[:, None, :]) == pytest.approx(2.0)
    assert M.diversity(np.stack([base, base, base])) == pytest.approx(0.0)
    with pytest.raises(ValueError):
        M.diversity(base[None])


# ---------------------------------------------------------------- style statistics, correlation

def test_style_stats_known_pose() -> None:
    names = ["Hips", "Spine", "LeftArm", "LeftHand", "RightArm", "RightHand"]
    f = 121
    t = np.arange(f) * DT
    pos = np.zeros((f, 6, 3))
    pos[:, 0] = [0.0, 100.0, 0.0]
    pos[:, 0, 0] += 12.0 * t                    # root drifting sideways at 12 cm/s
    pos[:, 3] = pos[:, 0] + [30.0, 40.0, 0.0]   # left wrist 30 cm out, at 140 cm
    pos[:, 5] = pos[:, 0] + [-30.0, 20.0, 0.0]  # right wrist 30 cm out, at 120 cm
    s = M.style_stats(pos, names, DT)
    assert s["hand_height"] == pytest.approx(130.0)
    assert s["hand_radius"] == pytest.approx(30.0)
    assert s["hand_spread"] == pytest.approx(math.hypot(60.0, 20.0))
    assert s["sway"] == pytest.approx(12.0)
    json.dumps(s)  # plain floats, ready for metrics.json


def test_pearson() -> None:
    x = np.arange(10.0)
    assert M.pearson(x, 3 * x + 1) == pytest.approx(1.0)
    assert M.pearson(x, -x) == pytest.approx(-1.0)
    rng = np.random.default_rng(9)
    a, b = rng.normal(size=50), rng.normal(size=50)
    assert M.pearson(a, b) == pytest.approx(np.corrcoef(a, b)[0, 1])
    assert math.isnan(M.pearson(x, np.ones(10)))


def test_hellinger_motion_per_part() -> None:
    rng = np.random.default_rng(11)
    clips = [rng.normal(size=(200, len(ZEGGS_LIKE), 3)).cumsum(axis=0) for _ in range(2)]
    same = M.hellinger_motion(clips, clips, ZEGGS_LIKE, DT, None, n_bins=20, upper_percentile=100.0)
    assert set(same) == {"speed", "accel"} and set(same["speed"]) == set(BODY_PARTS)
    assert all(v == pytest.approx(0.0, abs=1e-12) for d in same.values() for v in d.values())
    legs = body_parts(ZEGGS_LIKE)["legs"]
    fast = [c.copy() for c in clips]
    for c in fast:
        c[:, legs] *= 50.0  # legs move 50 times faster: their histograms no longer overlap
    d = M.hellinger_motion(fast, clips, ZEGGS_LIKE, DT, None, n_bins=20, upper_percentile=100.0)
    assert d["speed"]["legs"] > 0.9 and d["accel"]["legs"] > 0.9
    assert d["speed"]["arms"] == pytest.approx(0.0, abs=1e-12)


def test_beat_align_clip_end_to_end_against_mismatched_audio() -> None:
    sr, fps, n = 16000, 60.0, 480
    f = np.arange(n)
    pos = np.zeros((n, len(ZEGGS_LIKE), 3))
    pos[..., 0] = 10.0 * np.sin(2 * np.pi * f / 60.0)[:, None]  # speed minima at 15, 45, 75, ...

    def clicks(frames: np.ndarray) -> np.ndarray:
        wave = np.zeros(int(sr * n / fps), dtype=np.float32)
        rng = np.random.default_rng(12)
        for cf in frames:
            s = int(cf / fps * sr)
            wave[s:s + 400] += rng.normal(size=400).astype(np.float32) * np.exp(-np.arange(400) / 80.0)
        return wave

    on = M.beat_align_clip(pos, ZEGGS_LIKE, clicks(np.arange(15, n - 10, 30)), sr, fps, sigma=3.0, smooth=2.0)
    off = M.beat_align_clip(pos, ZEGGS_LIKE, clicks(np.arange(30, n - 10, 30)), sr, fps, sigma=3.0, smooth=2.0)
    assert on > 0.85 and off < 0.05
