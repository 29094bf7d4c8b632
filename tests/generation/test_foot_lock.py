"""Foot locking after generation (pipeline/generation/foot_lock.py) on the ZEGGS skeleton."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.evaluation import metrics as M
from pipeline.motion.skeleton import foot_joints
from pipeline.data.zeggs_skeleton import zeggs_skeleton
from pipeline.errors import UserError
from pipeline.generation.foot_lock import ease, find_legs, foot_lock, pin_targets, remove_root_drift, twist_about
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


def test_root_drift_is_taken_out_and_the_sway_kept():
    q, pos, names, parents = _standing(1200, 8.0)  # 20 s: 160 cm forward, 3 cm sideways sway every 2 s
    out = remove_root_drift(pos, 0, DT, 6.0)
    np.testing.assert_array_equal(out[0], pos[0])
    np.testing.assert_array_equal(out[:, 1:], pos[:, 1:])   # only the root moves
    np.testing.assert_array_equal(out[:, 0, 1], pos[:, 0, 1])  # and not vertically
    forward = out[:, 0, 2] - pos[0, 0, 2]
    assert np.abs(forward).max() < 0.05 * 8.0 * 20.0       # the walk is gone (edge padding leaves a little)
    side = out[:, 0, 0] - pos[0, 0, 0]
    mid = slice(360, 840)                                   # away from the padded ends
    assert np.std(side[mid]) == pytest.approx(np.std(pos[mid, 0, 0] - pos[0, 0, 0]), rel=0.05)
    np.testing.assert_array_equal(remove_root_drift(pos, 0, DT, 0.0), pos)


def test_without_the_drift_the_lock_needs_no_steps():
    q, pos, names, parents = _standing(600, 8.0)  # with the drift the lock takes steps (test above)
    steady = remove_root_drift(pos, 0, DT, 6.0)
    locked = foot_lock(q, steady, names, parents, DT, CFG)
    _, after = fk(locked, steady, parents)
    ankle = after[:, names.index("RightFoot")]
    assert np.ptp(ankle[:, 1]) < 1.0                          # never lifted: no step
    assert M.foot_sliding(after, foot_joints(names, parents), DT) < 0.2


def test_twist_about_an_axis_is_the_rotation_about_it():
    axis = np.array([[0.0, 1.0, 0.0]])
    twist = rot.quat_from_angle_axis(np.array([[0.0, 0.4, 0.0]]))
    swing = rot.quat_from_angle_axis(np.array([[0.3, 0.0, -0.2]]))  # perpendicular to the axis
    np.testing.assert_allclose(np.abs(np.sum(twist_about(rot.quat_mul(swing, twist), axis) * twist, -1)), 1.0,
                               atol=1e-12)
    np.testing.assert_allclose(twist_about(swing, axis), [[1.0, 0.0, 0.0, 0.0]], atol=1e-12)


def _yawing(frames: int) -> tuple[np.ndarray, np.ndarray, list[str], np.ndarray]:
    """The standing take with the pelvis also yawing 15 degrees every 2.5 s: the feet turn with it."""
    q, pos, names, parents = _standing(frames, 0.0)
    yaw = np.radians(15.0) * np.sin(2 * np.pi * np.arange(frames) * DT / 2.5)
    q[:, 0] = rot.quat_from_yaw(yaw)
    return q, pos, names, parents


def test_hold_keeps_each_foots_world_orientation_and_the_hip_takes_the_yaw():
    q, pos, names, parents = _yawing(300)
    gq0, before = fk(q, pos, parents)
    locked = foot_lock(q, pos, names, parents, DT, {**CFG, "pin_at": "mean", "ankle": "hold"})
    gq, after = fk(locked, pos, parents)
    feet = foot_joints(names, parents)
    assert M.foot_sliding(before, feet, DT) > 3.0
    assert M.foot_sliding(after, feet, DT) < 0.2           # toes too: the whole foot stands still
    for side in ("Right", "Left"):
        ankle = names.index(f"{side}Foot")
        turned = 2 * np.degrees(np.arccos(np.clip(np.abs(np.sum(gq[:, ankle] * gq[:1, ankle], -1)), 0, 1)))
        assert turned.max() < 0.5                          # the foot keeps one world orientation
        # the yaw went into the hip: the ankle's own rotation turns far less than the pelvis (30 degrees)
        own = locked[:, ankle]
        bend = 2 * np.degrees(np.arccos(np.clip(np.abs(np.sum(own * own.mean(0) / np.linalg.norm(own.mean(0)),
                                                                  -1)), 0, 1)))
        assert bend.max() < 10.0
    upper = [j for j, n in enumerate(names) if not any(w in n for w in ("Leg", "Foot", "Toe"))]
    np.testing.assert_array_equal(after[:, upper], before[:, upper])


def test_free_ankle_keeps_the_generated_ankle_rotation():
    q, pos, names, parents = _standing(240, 2.0)
    locked = foot_lock(q, pos, names, parents, DT, {**CFG, "ankle": "free"})
    ankles = [names.index("RightFoot"), names.index("LeftFoot")]
    np.testing.assert_array_equal(locked[:, ankles], q[:, ankles])
    _, after = fk(locked, pos, parents)
    assert np.ptp(after[:, ankles], axis=0).max() < 0.2     # the ankles are still pinned


@pytest.mark.parametrize("key,value", [("ankle", "toe"), ("pin_at", "end")])
def test_unknown_modes_are_user_errors_naming_the_key(key, value):
    q, pos, names, parents = _standing(30, 0.0)
    with pytest.raises(UserError, match=f"generate.foot_lock.{key}"):
        foot_lock(q, pos, names, parents, DT, {**CFG, key: value})
