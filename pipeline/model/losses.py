"""Training loss of DESIGN.md section 4: 17 weighted L1 terms over the root, local, character-space
(differentiable FK), finite-difference and facing quantities, the VAE's KL with logistic annealing, and
an optional per-window standard-deviation matching term (DESIGN.md section 9).

As in the authors' implementation, the Hips' local transform is moved into world space through the root
before the "local" position/velocity terms and FK, so the character-space quantities are world-space;
root velocities are taken to world space first (velocity t lives in root frame t-1). Terms are means over
frames 1..T-1: frame 0 is given, not predicted (and may be another take's pose, see the window sampler).
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import torch

from pipeline.motion.features import BLOCKS
from pipeline.motion.kinematics import fk_torch
from pipeline.motion.torch_rotations import (cross, matrix_to_quat, quat_inv, quat_mul, quat_rotate,
                                             quat_to_matrix, xy_to_matrix)

TERMS = ("root_pos", "root_rot", "root_vel", "root_vrt", "lpos", "lrot", "lvel", "lvrt", "cpos", "crot",
         "cvel", "cvrt", "ldvl", "ldvt", "cdvl", "cdvt", "gaze")


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(q || N(0, I)) = -0.5 mean(1 + log sigma^2 - mu^2 - sigma^2), averaged over dims and batch."""
    return -0.5 * torch.mean(1 + logvar - mu.square() - logvar.exp())


def kl_weight(iteration: int, max_weight: float, center: float, growth: float) -> float:
    """Logistic KL annealing, min(max_weight, 1 / (1 + exp(-growth (iteration - center))))."""
    z = -growth * (iteration - center)
    logistic = 0.0 if z > 700 else 1.0 / (1.0 + math.exp(z))
    return min(max_weight, logistic)


def ancestor_matrix(parents: Sequence[int]) -> torch.Tensor:
    """(J, J) with A[j, k] = 1 where k is j or one of its ancestors (sums along the chain as a matmul)."""
    n = len(parents)
    a = torch.zeros(n, n)
    for j, p in enumerate(parents):
        a[j, j] = 1.0
        if p >= 0:
            a[j] += a[p]
    return a


class CharacterState:
    """World-space quantities of a pose-state sequence, derived the same way for prediction and target."""

    def __init__(self, pose: torch.Tensor, root_pos: torch.Tensor, root_rot: torch.Tensor,
                 layout, parents: Sequence[int], ancestors: torch.Tensor) -> None:
        b, t, _ = pose.shape
        j = layout.n_joints
        prev = torch.cat([root_rot[:, :1], root_rot[:, :-1]], dim=1)
        self.root_pos, self.root_rot = root_pos, root_rot
        self.root_mat = quat_to_matrix(root_rot)
        self.root_vel = quat_rotate(prev, pose[..., layout.root_vel])
        self.root_vrt = quat_rotate(prev, pose[..., layout.root_vrt])
        self.ltxy = pose[..., layout.ltxy]

        lpos = pose[..., layout.lpos].reshape(b, t, j, 3)
        lvel = pose[..., layout.lvel].reshape(b, t, j, 3)
        lvrt = pose[..., layout.lvrt].reshape(b, t, j, 3)
        lquat = matrix_to_quat(xy_to_matrix(self.ltxy.reshape(b, t, j, 6)))
        hips = [i for i, p in enumerate(parents) if p < 0]
        others = [i for i, p in enumerate(parents) if p >= 0]
        rq = root_rot[:, :, None]
        hips_pos = quat_rotate(rq, lpos[:, :, hips])
        world = {
            "lpos": hips_pos + root_pos[:, :, None],
            "lquat": quat_mul(rq.expand(-1, -1, len(hips), -1), lquat[:, :, hips]),
            "lvel": self.root_vel[:, :, None] + quat_rotate(rq, lvel[:, :, hips])
            + cross(self.root_vrt[:, :, None], hips_pos),
            "lvrt": self.root_vrt[:, :, None] + quat_rotate(rq, lvrt[:, :, hips]),
        }
        order = torch.tensor(hips + others)
        inv_order = torch.argsort(order)

        def merge(hip_part: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
            return torch.cat([hip_part, local[:, :, others]], dim=2)[:, :, inv_order]

        self.lpos = merge(world["lpos"], lpos)
        self.lvel = merge(world["lvel"], lvel)
        self.lvrt = merge(world["lvrt"], lvrt)
        gquat, self.cpos = fk_torch(merge(world["lquat"], lquat), self.lpos, parents)
        self.cmat = quat_to_matrix(gquat)

        # Velocities through the chain: w_j = w_p + R_p w_local_j, v_j = v_p + R_p v_local_j + w_p x (R_p p_j).
        parent_idx = torch.tensor([max(p, 0) for p in parents])
        is_root = torch.tensor([p < 0 for p in parents])[:, None]
        gq_parent = gquat[:, :, parent_idx]
        rot_lvrt = torch.where(is_root, self.lvrt, quat_rotate(gq_parent, self.lvrt))
        self.cvrt = torch.einsum("jk,btkc->btjc", ancestors, rot_lvrt)
        cvrt_parent = self.cvrt[:, :, parent_idx]
        rot_lpos = quat_rotate(gq_parent, self.lpos)
        step = quat_rotate(gq_parent, self.lvel) + cross(cvrt_parent, rot_lpos)
        self.cvel = torch.einsum("jk,btkc->btjc", ancestors, torch.where(is_root, self.lvel, step))

    def facing(self, target: torch.Tensor) -> torch.Tensor:
        """Unit direction to the world target point, in root space (B, T, 3)."""
        d = target[:, None] - self.root_pos
        d = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-8)
        return quat_rotate(quat_inv(self.root_rot), d)


def _l1(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a - b).abs().mean()


def _fd(x: torch.Tensor, dt: float) -> torch.Tensor:
    return (x[:, 1:] - x[:, :-1]) / dt


def reconstruction_terms(pred: Mapping[str, torch.Tensor], target: Mapping[str, torch.Tensor],
                         gaze_target: torch.Tensor, layout, parents: Sequence[int], dt: float,
                         ancestors: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """The 17 unweighted L1 terms (TERMS order) between predicted and target sequences, frames 1..T-1."""
    if ancestors is None:
        ancestors = ancestor_matrix(parents)
    ancestors = ancestors.to(pred["pose"].dtype)
    keys = ("pose", "root_pos", "root_rot")
    o = CharacterState(*(pred[k] for k in keys), layout, parents, ancestors)
    with torch.no_grad():  # the target needs no graph: its backward would be as costly as the prediction's
        w = CharacterState(*(target[k].to(pred[k].dtype) for k in keys), layout, parents, ancestors)
    s = slice(1, None)
    return {
        "root_pos": _l1(o.root_pos[:, s], w.root_pos[:, s]),
        "root_rot": _l1(o.root_mat[:, s], w.root_mat[:, s]),
        "root_vel": _l1(o.root_vel[:, s], w.root_vel[:, s]),
        "root_vrt": _l1(o.root_vrt[:, s], w.root_vrt[:, s]),
        "lpos": _l1(o.lpos[:, s], w.lpos[:, s]),
        "lrot": _l1(o.ltxy[:, s], w.ltxy[:, s]),
        "lvel": _l1(o.lvel[:, s], w.lvel[:, s]),
        "lvrt": _l1(o.lvrt[:, s], w.lvrt[:, s]),
        "cpos": _l1(o.cpos[:, s], w.cpos[:, s]),
        "crot": _l1(o.cmat[:, s], w.cmat[:, s]),
        "cvel": _l1(o.cvel[:, s], w.cvel[:, s]),
        "cvrt": _l1(o.cvrt[:, s], w.cvrt[:, s]),
        "ldvl": _l1(_fd(o.lpos[:, s], dt), _fd(w.lpos[:, s], dt)),
        "ldvt": _l1(_fd(o.ltxy[:, s], dt), _fd(w.ltxy[:, s], dt)),
        "cdvl": _l1(_fd(o.cpos[:, s], dt), _fd(w.cpos[:, s], dt)),
        "cdvt": _l1(_fd(o.cmat[:, s], dt), _fd(w.cmat[:, s], dt)),
        "gaze": _l1(o.facing(gaze_target)[:, s], w.facing(gaze_target)[:, s]),
    }


STD_MATCH_REDUCE = ("dims", "blocks")
OUTPUT_BLOCKS = tuple(b for b in BLOCKS if b != "gaze")  # the pose state's blocks (gaze is an input only)


def std_match(pred_pose: torch.Tensor, target_pose: torch.Tensor, out_mean: torch.Tensor,
              out_std: torch.Tensor, blocks: Sequence[slice] | None = None) -> torch.Tensor:
    """L1 between per-window standard deviations over time of the normalised pose dims (frames 1..T-1).

    Counters L1's pull of random-phase oscillations (sway) toward their mean. With `blocks`, the error is
    averaged within each block of dims and then over the blocks, so that a 3-dim block (root velocity)
    weighs as much as a 225-dim one; without, over all dims.
    """
    norm = lambda y: (y[:, 1:] - out_mean) / out_std  # noqa: E731
    err = (norm(pred_pose).std(dim=1) - norm(target_pose).std(dim=1)).abs().mean(dim=0)
    if blocks is None:
        return err.mean()
    return torch.stack([err[sl].mean() for sl in blocks]).mean()


def total_loss(terms: Mapping[str, torch.Tensor], weights: Mapping[str, float], divisor: float,
               kl: torch.Tensor | None = None, kl_w: float = 0.0, std_term: torch.Tensor | None = None,
               std_w: float = 0.0) -> torch.Tensor:
    """(sum of weighted terms + KL weight x KL + std weight x std term) / divisor."""
    loss = sum(float(weights[k]) * terms[k] for k in TERMS)
    if kl is not None:
        loss = loss + kl_w * kl
    if std_term is not None and std_w:
        loss = loss + std_w * std_term
    return loss / divisor
