"""Feature extraction: layout sizes, root definition, and decoding back to the same motion."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.motion import rotations as R
from pipeline.motion.features import block_slices, decode, extract, input_dim, integrate_root, output_dim
from pipeline.motion.kinematics import fk

NAMES = ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "LeftArm", "LeftHand", "RightArm", "RightHand"]
PARENTS = [-1, 0, 1, 2, 3, 4, 3, 6, 3, 8]
OFFSETS = np.array(
    [[0, 100, 0], [0, 10, 0], [0, 10, 0], [0, 10, 0], [0, 15, 0], [0, 10, 2],
     [15, 5, 0], [25, 0, 0], [-15, 5, 0], [-25, 0, 0]], dtype=float)


def smooth_take(frames: int = 120, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A walking-and-turning take with smooth random joint rotations."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 60.0
    freq = rng.uniform(0.2, 1.5, size=(len(NAMES), 3))
    phase = rng.uniform(0, 2 * np.pi, size=(len(NAMES), 3))
    euler = 25.0 * np.sin(2 * np.pi * freq[None] * t[:, None, None] + phase[None])
    euler[:, 0, 1] += np.degrees(0.8 * t)  # the hips turn about y over time
    quats = R.quat_from_euler(euler, "ZYX")
    pos = np.broadcast_to(OFFSETS, (frames, len(NAMES), 3)).copy()
    pos[:, 0] += np.stack([30 * np.sin(t), 3 * np.sin(5 * t), 40 * t], axis=-1)
    return quats, pos


def test_layout_sizes_match_the_authors() -> None:
    assert input_dim(75) == 1134
    assert output_dim(75) == 1131
    sl = block_slices(75)
    assert (sl["lpos"].start, sl["ltxy"].start, sl["lvel"].start, sl["lvrt"].start, sl["gaze"].start) == (
        6, 231, 681, 906, 1131)


def test_root_is_spine2_on_ground_facing_hips_z() -> None:
    quats, pos = smooth_take()
    f = extract(quats, pos, PARENTS, NAMES, 1 / 60)
    gq, gp = fk(quats, pos, PARENTS)
    np.testing.assert_allclose(f.root_pos[:, [0, 2]], gp[:, 3, [0, 2]])
    np.testing.assert_allclose(f.root_pos[:, 1], 0.0)
    hip_z = R.quat_rotate(gq[:, 0], np.array([0, 0, 1.0]))
    hip_z[:, 1] = 0
    hip_z /= np.linalg.norm(hip_z, axis=-1, keepdims=True)
    np.testing.assert_allclose(R.quat_rotate(f.root_rot, np.array([0, 0, 1.0])), hip_z, atol=1e-9)


def test_velocities_are_finite_differences() -> None:
    quats, pos = smooth_take()
    f = extract(quats, pos, PARENTS, NAMES, 1 / 60)
    sl = block_slices(len(NAMES))
    lpos = f.anim[:, sl["lpos"]]
    np.testing.assert_allclose(f.anim[1:, sl["lvel"]], (lpos[1:] - lpos[:-1]) * 60, atol=1e-9)
    # The root displacement, taken back to world space, is the root track's own displacement.
    world = R.quat_rotate(f.root_rot[:-1], f.anim[1:, sl["root_vel"]] / 60)
    np.testing.assert_allclose(world, np.diff(f.root_pos, axis=0), atol=1e-9)


def test_decode_reproduces_fk_positions() -> None:
    quats, pos = smooth_take()
    f = extract(quats, pos, PARENTS, NAMES, 1 / 60)
    q2, p2 = decode(f.anim, len(NAMES), f.root_pos, f.root_rot)
    _, gp = fk(quats, pos, PARENTS)
    _, gp2 = fk(q2, p2, PARENTS)
    assert np.abs(gp2 - gp).max() < 0.01  # cm


def test_integrated_root_from_velocities_matches_track() -> None:
    quats, pos = smooth_take()
    f = extract(quats, pos, PARENTS, NAMES, 1 / 60)
    sl = block_slices(len(NAMES))
    rp, rr = integrate_root(f.anim[:, sl["root_vel"]], f.anim[:, sl["root_vrt"]], 1 / 60, f.root_pos[0], f.root_rot[0])
    np.testing.assert_allclose(rp, f.root_pos, atol=1e-6)
    assert np.all(1 - np.abs(np.sum(rr * f.root_rot, axis=-1)) < 1e-9)


def test_gaze_target_is_ahead_of_root() -> None:
    quats, pos = smooth_take()
    quats[:, :, :] = [1, 0, 0, 0]  # a still, forward-facing character
    f = extract(quats, pos, PARENTS, NAMES, 1 / 60)
    assert f.gaze_target[1] == 0.0
    sl = block_slices(len(NAMES))
    # Facing +z, the target straight ahead: at the start it lies ahead along local +z.
    assert f.anim[0, sl["gaze"]][2] > 0


def test_too_short_take_is_rejected() -> None:
    quats, pos = smooth_take(3)
    with pytest.raises(ValueError):
        extract(quats, pos, PARENTS, NAMES, 1 / 60)
