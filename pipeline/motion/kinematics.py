"""Forward kinematics over a joint hierarchy, in numpy and (differentiably) in torch."""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from pipeline.motion import rotations as rot
from pipeline.motion import torch_rotations as trot


def fk(local_quats: np.ndarray, local_pos: np.ndarray, parents: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations (..., J, 4) and positions (..., J, 3) from local ones; parents precede children."""
    gq = np.empty_like(local_quats)
    gp = np.empty_like(local_pos)
    for j, p in enumerate(parents):
        if p < 0:
            gq[..., j, :] = local_quats[..., j, :]
            gp[..., j, :] = local_pos[..., j, :]
        else:
            gq[..., j, :] = rot.quat_mul(gq[..., p, :], local_quats[..., j, :])
            gp[..., j, :] = gp[..., p, :] + rot.quat_rotate(gq[..., p, :], local_pos[..., j, :])
    return gq, gp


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


def fk_torch(
    local_quats: torch.Tensor, local_pos: torch.Tensor, parents: Sequence[int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Differentiable forward kinematics; same contract as `fk`.

    Joints of one depth are composed together (13 steps for the 75-joint ZEGGS skeleton instead of 75):
    fewer, larger kernels, and one gradient scatter per level rather than a full-size one per joint.
    """
    levels = depth_levels(parents)
    device = local_quats.device
    slot = {j: i for group in levels for i, j in enumerate(group)}
    gq: torch.Tensor | None = None
    gp: torch.Tensor | None = None
    out_q, out_p = [], []
    for group in levels:
        idx = torch.tensor(group, device=device)
        q, p = local_quats.index_select(-2, idx), local_pos.index_select(-2, idx)
        if gq is not None and gp is not None:
            par = torch.tensor([slot[parents[j]] for j in group], device=device)
            pq, pp = gq.index_select(-2, par), gp.index_select(-2, par)
            q, p = trot.quat_mul(pq, q), pp + trot.quat_rotate(pq, p)
        gq, gp = q, p
        out_q.append(q)
        out_p.append(p)
    inverse = torch.argsort(torch.tensor([j for group in levels for j in group], device=device))
    return torch.cat(out_q, -2).index_select(-2, inverse), torch.cat(out_p, -2).index_select(-2, inverse)
