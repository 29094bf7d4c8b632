"""Differentiable forward kinematics in torch (numpy: `pipeline.motion.kinematics`)."""
from __future__ import annotations

from typing import Sequence

import torch

from pipeline.motion import torch_rotations as trot
from pipeline.motion.kinematics import depth_levels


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
