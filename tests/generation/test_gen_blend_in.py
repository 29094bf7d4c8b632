"""Blend-in from the first pose: frame 0 kept, the frame-1 jump faded out smoothly, later frames untouched."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.generation.blend_in import blend_in, blend_weights
from pipeline.motion import rotations as rot


def _take(frames: int = 60, joints: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A slow rotation and drift, whose frame 0 is displaced by a 40-degree turn and 30 cm (a pop)."""
    t = np.arange(frames)[:, None] * np.full((1, joints), 0.01)
    quats = rot.quat_from_angle_axis(np.stack([t, 0.5 * t, 0 * t], axis=-1))
    positions = np.stack([t * 2.0, t * 0.0, t * -1.0], axis=-1)
    quats[0] = rot.quat_mul(rot.quat_from_angle_axis(np.array([0.0, np.radians(40.0), 0.0])), quats[0])
    positions[0] += np.array([30.0, -10.0, 5.0])
    return quats, positions


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(rot.quat_to_angle_axis(rot.quat_mul(a, rot.quat_inv(b))), axis=-1)


def test_weights_fall_smoothly_from_one_to_zero():
    w = blend_weights(30, 10)
    assert w[0] == 0 and w[1] == 1 and np.all(w[11:] == 0)
    assert np.all(np.diff(w[1:]) <= 0)
    assert np.allclose(np.diff(w[1:4]), np.diff(w[1:4])[0], atol=0.05)  # zero slope at the start: small steps


def test_jump_is_faded_out_and_the_rest_kept():
    quats, positions = _take()
    q, p = blend_in(quats, positions, 18)
    np.testing.assert_allclose(q[0], quats[0])
    np.testing.assert_allclose(p[0], positions[0])
    # frame 1 repeats frame 0; from frame 19 on the generated motion is unchanged
    assert _angle(q[1], q[0]).max() < 1e-9 and np.abs(p[1] - p[0]).max() < 1e-9
    assert _angle(q[19:], quats[19:]).max() < 1e-9 and np.abs(p[19:] - positions[19:]).max() < 1e-9
    # the 30 cm / 40 degree pop of one frame becomes steps of under a tenth of it
    step_p = np.linalg.norm(np.diff(p, axis=0), axis=-1).max()
    step_q = _angle(q[1:], q[:-1]).max()
    assert np.linalg.norm(positions[1] - positions[0], axis=-1).max() > 30 and step_p < 3.2
    assert _angle(quats[1], quats[0]).max() > np.radians(39) and step_q < np.radians(4.0)
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0)


def test_zero_frames_leaves_the_take_alone():
    quats, positions = _take()
    q, p = blend_in(quats, positions, 0)
    assert q is quats and p is positions


def test_generator_blends_in_from_the_mean_pose(gen, ws):
    [res] = gen.generate(ws.talk, str(ws.happy), seed=3, first_pose="mean")
    gen.cfg.generate.blend_in_seconds = 0.0
    try:
        [raw] = gen.generate(ws.talk, str(ws.happy), seed=3, first_pose="mean")
    finally:
        gen.cfg.generate.blend_in_seconds = 0.3
    np.testing.assert_array_equal(res.pose, raw.pose)  # the network's output is the same
    np.testing.assert_allclose(res.quats[0], raw.quats[0])
    np.testing.assert_allclose(res.quats[1], res.quats[0], atol=1e-9)
    np.testing.assert_allclose(res.quats[19:], raw.quats[19:], atol=1e-12)
    jump = lambda r: np.abs(np.diff(r.positions[:3], axis=0)).max()  # noqa: E731
    assert jump(res) <= jump(raw)


def test_negative_blend_is_a_user_error(gen, ws):
    from pipeline.errors import UserError

    gen.cfg.generate.blend_in_seconds = -1.0
    try:
        with pytest.raises(UserError, match="blend_in_seconds must be 0 or more"):
            gen.generate(ws.talk, str(ws.happy), seed=3)
    finally:
        gen.cfg.generate.blend_in_seconds = 0.3
