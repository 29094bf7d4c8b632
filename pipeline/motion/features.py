"""Per-frame pose features of docs/features.md: the character root, the style-encoder input **a**
and the pose state **y** in the authors' 1134/1131 layout, and decoding back to local joint transforms.

Layout of `anim` (F, 6 + 15 J + 3): root_vel 3 | root_vrt 3 | lpos 3J | ltxy 6J | lvel 3J | lvrt 3J | gaze 3.
The pose state y is the first 6 + 15 J columns; the style encoder sees `anim` with the gaze block zeroed.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from pipeline.motion import rotations as rot
from pipeline.motion.kinematics import fk_joints

BLOCKS = ("root_vel", "root_vrt", "lpos", "ltxy", "lvel", "lvrt", "gaze")
_FORWARD = np.array([0.0, 0.0, 1.0])
_GROUND = np.array([1.0, 0.0, 1.0])


def block_sizes(num_joints: int) -> dict[str, int]:
    """Width of every feature block for a skeleton of `num_joints` joints."""
    j = num_joints
    return {"root_vel": 3, "root_vrt": 3, "lpos": 3 * j, "ltxy": 6 * j, "lvel": 3 * j, "lvrt": 3 * j, "gaze": 3}


def block_slices(num_joints: int) -> dict[str, slice]:
    """Column slice of every feature block in `anim`."""
    out, start = {}, 0
    for name, size in block_sizes(num_joints).items():
        out[name] = slice(start, start + size)
        start += size
    return out


def input_dim(num_joints: int) -> int:
    """Width of `anim` (1134 for 75 joints)."""
    return sum(block_sizes(num_joints).values())


def output_dim(num_joints: int) -> int:
    """Width of the pose state y (1131 for 75 joints)."""
    return input_dim(num_joints) - 3


@dataclass
class Features:
    """Features of one take: `anim` (F, 1134), the world root track and the world target facing point."""

    anim: np.ndarray
    root_pos: np.ndarray
    root_rot: np.ndarray
    gaze_target: np.ndarray


def _velocity(x: np.ndarray, dt: float) -> np.ndarray:
    """Backward finite difference over frames; frame 0 extrapolated from frames 1-3."""
    v = np.empty_like(x)
    v[1:] = (x[1:] - x[:-1]) / dt
    v[0] = v[1] - (v[3] - v[2])
    return v


def _angular_velocity(q: np.ndarray, dt: float) -> np.ndarray:
    """Angle-axis of q_t q_{t-1}^-1 over dt (in the parent's frame); frame 0 extrapolated from frames 1-3."""
    w = np.empty(q.shape[:-1] + (3,))
    w[1:] = rot.quat_to_angle_axis(rot.quat_mul(q[1:], rot.quat_inv(q[:-1]))) / dt
    w[0] = w[1] - (w[3] - w[2])
    return w


def _ground_direction(v: np.ndarray) -> np.ndarray:
    """Project directions onto the ground plane and normalise them."""
    g = v * _GROUND
    return g / np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-8)


def root_track(
    global_quats: np.ndarray, global_pos: np.ndarray, hips: int, spine: int
) -> tuple[np.ndarray, np.ndarray]:
    """Character root: Spine2's position on the ground, rotation about y toward the Hips' ground-projected +z."""
    root_pos = global_pos[:, spine] * _GROUND
    facing = _ground_direction(rot.quat_rotate(global_quats[:, hips], _FORWARD))
    root_rot = rot.quat_from_yaw(np.arctan2(facing[:, 0], facing[:, 2]))
    return root_pos, rot.quat_unroll(root_rot)


def gaze_target(global_quats: np.ndarray, root_pos: np.ndarray, head: int, distance: float = 100.0) -> np.ndarray:
    """World target facing point: median over the take of the point `distance` cm ahead along the Head's ground +z."""
    head_dir = _ground_direction(rot.quat_rotate(global_quats[:, head], _FORWARD))
    return np.median(root_pos + distance * head_dir, axis=0)


def extract(
    quats: np.ndarray,
    positions: np.ndarray,
    parents: Sequence[int],
    names: Sequence[str],
    dt: float,
    *,
    spine_joint: str = "Spine2",
    head_joint: str = "Head",
    gaze_distance: float = 100.0,
    gaze: np.ndarray | None = None,
) -> Features:
    """Features of one take from local joint rotations (F, J, 4) and local positions (F, J, 3), in cm."""
    if quats.shape[0] < 4:
        raise ValueError("feature extraction needs at least 4 frames")
    names = list(names)
    hips = int(np.flatnonzero(np.asarray(parents) < 0)[0])
    # Only the hips, spine and head enter the features: their chains, not the whole hierarchy.
    gq, gp = fk_joints(quats, positions, parents, [hips, names.index(spine_joint), names.index(head_joint)])
    root_pos, root_rot = root_track(gq, gp, 0, 1)
    target = gaze_target(gq, root_pos, 2, gaze_distance) if gaze is None else np.asarray(gaze)

    inv_root = rot.quat_inv(root_rot)
    lrot = np.array(quats, dtype=np.float64, copy=True)
    lpos = np.array(positions, dtype=np.float64, copy=True)
    lrot[:, hips] = rot.quat_mul(inv_root, gq[:, 0])
    lpos[:, hips] = rot.quat_rotate(inv_root, gp[:, 0] - root_pos)
    lrot = rot.quat_unroll(lrot, axis=0)

    frames = quats.shape[0]
    # Root velocities are expressed in the previous frame's root space (frame 0: its own).
    prev_inv = np.concatenate([inv_root[:1], inv_root[:-1]], axis=0)
    root_vel = rot.quat_rotate(prev_inv, _velocity(root_pos, dt))
    root_vrt = rot.quat_rotate(prev_inv, _angular_velocity(root_rot, dt))
    gaze_local = rot.quat_rotate(inv_root, target - root_pos)

    anim = np.concatenate(
        [
            root_vel,
            root_vrt,
            lpos.reshape(frames, -1),
            rot.quat_to_xy(lrot).reshape(frames, -1),
            _velocity(lpos, dt).reshape(frames, -1),
            _angular_velocity(lrot, dt).reshape(frames, -1),
            gaze_local,
        ],
        axis=-1,
    )
    return Features(anim=anim, root_pos=root_pos, root_rot=root_rot, gaze_target=target)


def integrate_root(
    root_vel: np.ndarray, root_vrt: np.ndarray, dt: float, pos0: np.ndarray, rot0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World root track from per-frame root velocities (previous-root space), starting at (pos0, yaw-only rot0)."""
    # The character root turns about the vertical only, so its rotation is a running sum of yaw
    # increments (vectorised); any predicted tilt components are projected away.
    yaw0 = 2.0 * np.arctan2(rot0[2], rot0[0])
    yaw = yaw0 + np.concatenate([[0.0], np.cumsum(root_vrt[1:, 1] * dt)])
    root_rot = rot.quat_unroll(rot.quat_from_yaw(yaw))
    disp = rot.quat_rotate(root_rot[:-1], root_vel[1:] * dt)
    root_pos = np.concatenate([pos0[None], pos0[None] + np.cumsum(disp, axis=0)], axis=0)
    return root_pos, root_rot


def decode(
    anim: np.ndarray,
    num_joints: int,
    root_pos: np.ndarray,
    root_rot: np.ndarray,
    hips: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Local joint rotations and positions from `anim` (or y) and a world root track (F, 3), (F, 4)."""
    sl = block_slices(num_joints)
    frames = anim.shape[0]
    lpos = anim[:, sl["lpos"]].reshape(frames, num_joints, 3).astype(np.float64)
    lrot = rot.xy_to_quat(anim[:, sl["ltxy"]].reshape(frames, num_joints, 6).astype(np.float64))
    quats, positions = lrot.copy(), lpos.copy()
    quats[:, hips] = rot.quat_mul(root_rot, lrot[:, hips])
    positions[:, hips] = root_pos + rot.quat_rotate(root_rot, lpos[:, hips])
    return quats, positions
