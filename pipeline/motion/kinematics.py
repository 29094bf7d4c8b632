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


def fk_torch(
    local_quats: torch.Tensor, local_pos: torch.Tensor, parents: Sequence[int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Differentiable forward kinematics; same contract as `fk`."""
    gq: list[torch.Tensor] = []
    gp: list[torch.Tensor] = []
    for j, p in enumerate(parents):
        if p < 0:
            gq.append(local_quats[..., j, :])
            gp.append(local_pos[..., j, :])
        else:
            gq.append(trot.quat_mul(gq[p], local_quats[..., j, :]))
            gp.append(gp[p] + trot.quat_rotate(gq[p], local_pos[..., j, :]))
    return torch.stack(gq, dim=-2), torch.stack(gp, dim=-2)
