"""Frame-rate conversion of BVH takes: exact on constant angular velocity, real 120 -> 60 fps, short-way angles."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.errors import UserError
from pipeline.motion.bvh import BVH, bvh_to_local, read_bvh, write_bvh
from pipeline.motion.bvh_bench import synthetic_bvh
from pipeline.motion.resample import resample, resample_times
from tests.motion.test_bvh import HALF_ULP_6, rotation_angle_deg


def test_resample_real_120_to_60_keeps_every_second_frame(realdata_dir, tmp_path):
    src = read_bvh(realdata_dir / "bvh" / "cmu_cgspeed" / "01_01.bvh")
    out = resample(src, 60)
    assert out.n_frames == (src.n_frames - 1) // 2 + 1
    assert out.channels == src.channels and out.names == src.names
    path = tmp_path / "60.bvh"
    write_bvh(path, out)
    back = read_bvh(path)
    assert abs(back.frame_time - 1 / 60) < 1e-10
    q_src, p_src = bvh_to_local(src)
    q_out, p_out = bvh_to_local(back)
    # 6 printed decimals of each Euler angle: at most ~3 * 0.5e-6 degrees of rotation
    assert rotation_angle_deg(q_src[::2], q_out).max() < 2e-6
    assert np.abs(p_src[::2] - p_out).max() <= HALF_ULP_6


def _constant_velocity_take(fps: float, n_frames: int, order: str):
    """A joint turning at a constant angular velocity about a tilted axis, from a tilted start pose."""
    axis = np.array([0.3, 0.8, -0.5]) / np.linalg.norm([0.3, 0.8, -0.5])
    omega = 170.0  # deg/s; crosses the +-180 degree Euler wrap several times
    start = Rotation.from_euler("XYZ", [20, -35, 50], degrees=True)

    def at(t):
        return start * Rotation.from_rotvec(np.radians(omega) * np.asarray(t)[:, None] * axis)

    times = np.arange(n_frames) / fps
    euler = at(times).as_euler(order, degrees=True)
    root_pos = np.stack([10 * times, 90 + 0 * times, -3 * times], axis=1)  # linear: exact under lerp
    channels = [["Xposition", "Yposition", "Zposition"] + [f"{a}rotation" for a in order]]
    bvh = BVH(["Hips"], np.array([-1]), np.zeros((1, 3)), channels, {}, 1 / fps, np.concatenate([root_pos, euler], 1))
    return bvh, at


def test_resample_constant_angular_velocity_is_exact_at_non_integer_ratio():
    bvh, at = _constant_velocity_take(30.0, 91, "YXZ")
    out = resample(bvh, 47.0)
    duration = 90 / 30.0
    assert out.n_frames == int(np.floor(duration * 47.0 + 1e-9)) + 1 == 142
    assert abs(out.frame_time - 1 / 47) < 1e-15
    assert out.channels == bvh.channels  # output Euler in the joint's own order
    t = np.arange(out.n_frames) / 47.0
    want = at(t).as_quat(scalar_first=True)
    got, pos = bvh_to_local(out)
    assert rotation_angle_deg(got[:, 0], want).max() < 1e-8
    np.testing.assert_allclose(pos[:, 0], np.stack([10 * t, 90 + 0 * t, -3 * t], 1), atol=1e-9)
    # the test can tell: interpolating the Euler angles linearly misses by whole degrees
    s = t * 30.0
    i0 = np.minimum(np.floor(s).astype(int), bvh.n_frames - 2)
    w = (s - i0)[:, None]
    lin = bvh.motion[i0, 3:] * (1 - w) + bvh.motion[i0 + 1, 3:] * w
    lin_q = Rotation.from_euler("YXZ", lin, degrees=True).as_quat(scalar_first=True)
    assert rotation_angle_deg(lin_q, want).max() > 1.0


def test_resample_same_rate_is_identity_and_times_are_documented():
    bvh = synthetic_bvh(6, 40, seed=2, fps=60.0)
    same = resample(bvh, 60.0)
    q0, p0 = bvh_to_local(bvh)
    q1, p1 = bvh_to_local(same)
    assert rotation_angle_deg(q0, q1).max() < 1e-8
    np.testing.assert_allclose(p0, p1, atol=1e-12)
    np.testing.assert_allclose(resample_times(5, 120.0, 50.0), [0, 2.4])
    assert len(resample_times(1, 30.0, 60.0)) == 1 and len(resample_times(0, 30.0, 60.0)) == 0
    assert resample(bvh, 0.9 * 60).n_frames == int(np.floor(39 * 0.9 + 1e-9)) + 1
    with pytest.raises(UserError):
        resample(bvh, 0.0)


def test_resample_single_axis_joint_takes_the_short_way():
    channels = [["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"], ["Yrotation"]]
    motion = np.array([[0, 0, 0, 0, 0, 0, 170.0], [0, 0, 0, 0, 0, 0, -170.0], [0, 0, 0, 0, 0, 0, -150.0]])
    b = BVH(["Hips", "Head"], np.array([-1, 0]), np.zeros((2, 3)), channels, {}, 1 / 30, motion)
    out = resample(b, 60)
    assert out.n_frames == 5
    np.testing.assert_allclose(np.mod(out.motion[:, 6], 360), [170, 180, 190, 200, 210])
