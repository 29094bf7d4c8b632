"""Foot locking after generation (pipeline/generation/foot_lock.py) on the ZEGGS skeleton."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.evaluation import metrics as M
from pipeline.motion.skeleton import foot_joints
from pipeline.data.zeggs_skeleton import zeggs_skeleton
from pipeline.generation.foot_lock import ease, find_legs, foot_lock, pin_targets
from pipeline.motion import rotations as rot
from pipeline.motion.kinematics import fk

DT = 1.0 / 60.0
CFG = {"contact_height": 5.0, "contact_speed": 30.0, "max_drift": 10.0, "blend_s": 0.2, "step_lift": 8.0}


def _standing(frames: int, drift_cm_s: float) -> tuple[np.ndarray, np.ndarray, list[str], np.ndarray]:
    """Bent knees, the hips swaying 3 cm sideways and drifting forward: feet attached to the hips slide."""
    sk = zeggs_skeleton(95.0)
    names = list(sk.names)
    q = np.zeros((frames, len(names), 4))
    q[..., 0] = 1.0
    pos = np.broadcast_to(sk.offsets, q.shape[:2] + (3,)).copy()
    for side in ("Right", "Left"):
        q[:, names.index(f"{side}UpLeg")] = rot.quat_from_angle_axis(np.array([-0.3, 0.0, 0.0]))
        q[:, names.index(f"{side}Leg")] = rot.quat_from_angle_axis(np.array([0.6, 0.0, 0.0]))
        q[:, names.index(f"{side}Foot")] = rot.quat_from_angle_axis(np.array([-0.3, 0.0, 0.0]))
    t = np.arange(frames) * DT
    pos[:, 0, 0] += 3.0 * np.sin(2 * np.pi * t / 2.0)
    pos[:, 0, 2] += drift_cm_s * t
    return q, pos, names, sk.parents


def test_legs_of_the_zeggs_skeleton():
    sk = zeggs_skeleton()
    names = list(sk.names)
    legs = find_legs(names, sk.parents)
    assert [(names[g.hip], names[g.knee], names[g.ankle], names[g.toe]) for g in legs] == [
        ("RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"), ("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase")]


def test_sliding_feet_are_pinned_and_the_upper_body_is_untouched():
    q, pos, names, parents = _standing(240, 2.0)
    _, before = fk(q, pos, parents)
    locked = foot_lock(q, pos, names, parents, DT, CFG)
    _, after = fk(locked, pos, parents)
    feet = foot_joints(names, parents)
    assert M.foot_sliding(before, feet, DT) > 3.0
    assert M.foot_sliding(after, feet, DT) < 0.2
    leg_words = ("Leg", "Foot", "Toe")
    upper = [j for j, n in enumerate(names) if not any(w in n for w in leg_words)]
    np.testing.assert_array_equal(after[:, upper], before[:, upper])
    np.testing.assert_allclose(np.linalg.norm(locked, axis=-1), 1.0, atol=1e-9)


def test_a_foot_that_drifts_too_far_takes_a_step_instead_of_stretching_the_leg():
    q, pos, names, parents = _standing(300, 8.0)  # 40 cm over the take: four pins of at most 10 cm drift
    locked = foot_lock(q, pos, names, parents, DT, CFG)
    _, before = fk(q, pos, parents)
    _, after = fk(locked, pos, parents)
    ankle = names.index("RightFoot")
    # the foot follows the body (no stretched leg left behind) but stands still between the steps
    assert np.abs(after[-1, ankle] - before[-1, ankle]).max() < CFG["max_drift"] + 1.0
    speed = np.linalg.norm(np.diff(after[:, ankle], axis=0), axis=-1) / DT
    assert np.mean(speed < 0.5) > 0.5
    # it is lifted while it moves (a step, not a skate), so the sliding metric's contact frames stay still
    height = after[:, ankle, 1] - after[:, ankle, 1].min()
    assert height.max() > 7.9 and np.median(height) < 0.01
    assert M.foot_sliding(after, foot_joints(names, parents), DT) < 0.5


def test_pins_renew_after_max_drift_and_ease_keeps_a_constant():
    track = np.stack([np.arange(10.0), np.zeros(10), np.zeros(10)], axis=-1)
    pins = pin_targets(track, np.ones(10, bool), 3.5)
    assert pins[:, 0].tolist() == [0, 0, 0, 0, 4, 4, 4, 4, 8, 8]
    assert pin_targets(track, np.zeros(10, bool), 3.5).tolist() == track.tolist()
    const = np.full((20, 3), 2.5)
    np.testing.assert_allclose(ease(const, 7), const)


@pytest.mark.parametrize("frames", [1, 2])
def test_too_short_takes_are_left_alone(frames):
    q, pos, names, parents = _standing(frames, 0.0)
    assert foot_lock(q, pos, names, parents, DT, CFG) is q
