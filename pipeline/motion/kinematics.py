"""Forward kinematics over a joint hierarchy in numpy (training's differentiable FK, on rotation matrices, is
`pipeline.model.losses.CharacterState`).

No torch import here: the features and synthesize stages (and their worker processes) need only numpy.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np

from pipeline.motion import rotations as rot
from pipeline.motion.quat_parts import mul_parts, rotate_parts


def fk(local_quats: np.ndarray, local_pos: np.ndarray, parents: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations (..., J, 4) and positions (..., J, 3) from local ones; parents precede children.

    One step per depth level of the hierarchy, every joint of the level composed with its parent at once, on
    a (component, joint, frame...) copy so that each step reads whole rows. The arithmetic is that of
    `rotations.quat_mul` and `quat_rotate` (both `quat_parts`), so the bits of a loop over joints, 4x faster.
    """
    lq = np.ascontiguousarray(np.moveaxis(local_quats, (-1, -2), (0, 1)))  # (4, J, ...)
    lp = np.ascontiguousarray(np.moveaxis(local_pos, (-1, -2), (0, 1)))    # (3, J, ...)
    gq, gp = np.empty_like(lq), np.empty_like(lp)
    for joints, par in _level_steps(tuple(int(p) for p in parents)):
        if par is None:
            gq[:, joints], gp[:, joints] = lq[:, joints], lp[:, joints]
            continue
        parent = tuple(gq[:, par])
        gq[:, joints] = np.stack(mul_parts(parent, tuple(lq[:, joints])))
        offset = rotate_parts(parent, tuple(lp[:, joints]))
        gp[:, joints] = np.stack([p + o for p, o in zip(gp[:, par], offset)])
    return (np.ascontiguousarray(np.moveaxis(gq, (0, 1), (-1, -2))),
            np.ascontiguousarray(np.moveaxis(gp, (0, 1), (-1, -2))))


@lru_cache(maxsize=32)
def _level_steps(parents: tuple[int, ...]) -> tuple[tuple[np.ndarray, np.ndarray | None], ...]:
    """Per depth level, its joints and their parents (None for the roots), as index arrays."""
    steps = []
    for level in depth_levels(parents):
        joints = np.array(level)
        par = np.array([parents[j] for j in level])
        steps.append((joints, None if par[0] < 0 else par))
    return tuple(steps)


def fk_joints(
    local_quats: np.ndarray, local_pos: np.ndarray, parents: Sequence[int], joints: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations (..., K, 4) and positions (..., K, 3) of `joints` alone, composing only their ancestors.

    The same per-joint arithmetic as `fk`, so equal to its columns to the bit; feature extraction needs three
    joints of 75.
    """
    needed: set[int] = set()
    for j in joints:
        while j >= 0 and j not in needed:
            needed.add(j)
            j = parents[j]
    gq: dict[int, np.ndarray] = {}
    gp: dict[int, np.ndarray] = {}
    for j in sorted(needed):
        p = parents[j]
        if p < 0:
            gq[j], gp[j] = local_quats[..., j, :], local_pos[..., j, :]
        else:
            gq[j] = rot.quat_mul(gq[p], local_quats[..., j, :])
            gp[j] = gp[p] + rot.quat_rotate(gq[p], local_pos[..., j, :])
    return np.stack([gq[j] for j in joints], axis=-2), np.stack([gp[j] for j in joints], axis=-2)


def depth_levels(parents: Sequence[int]) -> list[list[int]]:
    """Joints grouped by depth in the hierarchy (roots first); every parent sits in the previous group."""
    depth: list[int] = []
    for j, p in enumerate(parents):
        if p >= j:
            raise ValueError(f"joint {j} has parent {p}: parents must precede their children")
        depth.append(0 if p < 0 else depth[p] + 1)
    return [[j for j, d in enumerate(depth) if d == level] for level in range(max(depth, default=-1) + 1)]
