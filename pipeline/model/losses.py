"""Training loss of docs/authors.md, "Training": 17 weighted L1 terms over the root, local, character-space
(differentiable FK), finite-difference and facing quantities, the VAE's KL with logistic annealing, and
an optional per-window standard-deviation matching term (docs/findings.md).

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
from pipeline.motion.kinematics import depth_levels
from pipeline.motion.quat_parts import cross_parts
from pipeline.motion.torch_rotations import quat_to_matrix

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


def _mv(m: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Matrices (..., 3, 3) times vectors (..., 3)."""
    return (m @ v[..., None])[..., 0]


def _unit(v: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
    """A vector given as its 3 component tensors, scaled to unit length."""
    n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().clamp_min(1e-8)
    return v[0] / n, v[1] / n, v[2] / n


def _apply(cols: Sequence[torch.Tensor], v: Sequence[torch.Tensor]) -> torch.Tensor:
    """A matrix given as its 3 columns (n, 3, B, T) (or (1, 3, B, T)) times a vector given as its 3 components
    (n, B, T): (n, 3, B, T)."""
    return cols[0] * v[0][:, None] + cols[1] * v[1][:, None] + cols[2] * v[2][:, None]


def _stack_cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """a x b of (n, 3, B, T) vectors (component axis 1)."""
    return torch.stack(cross_parts(a.unbind(1), b.unbind(1)), dim=1)


class CharacterState:
    """World-space quantities of a pose-state sequence, derived the same way for prediction and target.

    Forward kinematics runs on rotation matrices, one hierarchy level at a time (the loss needs matrices
    anyway, `crot`, so no quaternion is formed). Every per-joint tensor is joint-leading, (J, 3, B, T) with the
    joints in level order (`order`: roots first, then depth 1, ...), and a matrix is the list of its 3 column
    tensors: a level's parents are then a row gather, levels join by a copy of whole rows, and a product is
    three multiply-adds over rows of B x T numbers. On the (B, T, J, 3, 3) layout the same arithmetic went
    through cat, split and small-matrix bmm kernels that handle short trailing axes slowly: 66 against 50 ms
    for forward and backward of a (16, 63)-frame batch on one core. Each term is a mean over joints, so
    prediction and target only need the same order; `cpos`, `cmat`, `cvel` and `cvrt` give the
    (B, T, J, 3[, 3]) view.
    """

    def __init__(self, pose: torch.Tensor, root_pos: torch.Tensor, root_rot: torch.Tensor,
                 layout, parents: Sequence[int], ancestors: torch.Tensor,
                 prev_root_rot: torch.Tensor | None = None) -> None:
        """`prev_root_rot`: each frame's previous root rotation (default: the sequence shifted, frame 0 its own)."""
        b, t, _ = pose.shape
        j = layout.n_joints
        levels = depth_levels(parents)
        order = [k for level in levels for k in level]
        slot = {k: i for i, k in enumerate(order)}
        sizes = [len(level) for level in levels]
        device = pose.device
        self.order = torch.tensor(order, device=device)
        self.root_pos, self.root_rot = root_pos, root_rot
        self.root_mat = quat_to_matrix(root_rot)
        prev = torch.cat([self.root_mat[:, :1], self.root_mat[:, :-1]], dim=1) if prev_root_rot is None \
            else quat_to_matrix(prev_root_rot)
        self.root_vel = _mv(prev, pose[..., layout.root_vel])
        self.root_vrt = _mv(prev, pose[..., layout.root_vrt])

        # Per joint in level order: local position (3), 2-axis rotation (6), velocity (3), angular velocity (3),
        # gathered in one row gather of the (D, B, T) view (and one gradient scatter).
        cols = torch.arange(pose.shape[-1], device=device)
        rows = torch.cat([cols[sl].reshape(j, -1).index_select(0, self.order)
                          for sl in (layout.lpos, layout.ltxy, layout.lvel, layout.lvrt)], dim=1).reshape(-1)
        local = pose.permute(2, 0, 1).index_select(0, rows).reshape(j, 15, b, t)
        self.ltxy = local[:, 3:9]                                                     # (J, 6, B, T)
        c = local.unbind(1)
        lpos, lvel, lvrt = c[0:3], c[9:12], c[12:15]
        x = _unit(c[3:6])
        z = _unit(cross_parts(x, c[6:9]))
        lrot = [torch.stack(a, dim=1) for a in (x, cross_parts(z, x), z)]         # columns x, y, z axes

        def per_level(tensors):
            return list(zip(*(torch.split(a, sizes, dim=0) for a in tensors)))
        lrot_l, vec_l = per_level(lrot), per_level(lpos + lvel + lvrt)
        # Roots: the Hips' local transform goes through the character root into world space.
        n0 = sizes[0]
        root_cols = [m.permute(2, 0, 1)[None] for m in self.root_mat.unbind(-1)]  # 3 x (1, 3, B, T)
        rvel, rvrt = self.root_vel.permute(2, 0, 1)[None], self.root_vrt.permute(2, 0, 1)[None]
        hips_pos = _apply(root_cols, vec_l[0][0:3])
        lpos0 = hips_pos + root_pos.permute(2, 0, 1)[None]
        lvel0 = rvel + _apply(root_cols, vec_l[0][3:6]) + _stack_cross(rvrt.expand_as(hips_pos), hips_pos)
        lvrt0 = rvrt + _apply(root_cols, vec_l[0][6:9])
        gmat = [[_apply(root_cols, col.unbind(1)) for col in lrot_l[0]]]
        gpos, rot_p, rot_v, rot_w = [lpos0], [], [], []
        for k in range(1, len(levels)):
            par = torch.tensor([slot[parents[i]] - sum(sizes[:k - 1]) for i in levels[k]], device=device)
            pm = [col.index_select(0, par) for col in gmat[-1]]
            vec = vec_l[k]
            gmat.append([_apply(pm, col.unbind(1)) for col in lrot_l[k]])
            rot_p.append(_apply(pm, vec[0:3]))                      # R_parent (p, v, w)_local
            rot_v.append(_apply(pm, vec[3:6]))
            rot_w.append(_apply(pm, vec[6:9]))
            gpos.append(gpos[-1].index_select(0, par) + rot_p[-1])
        self.jmat = [torch.cat([level[col] for level in gmat], dim=0) for col in range(3)]   # 3 x (J, 3, B, T)
        self.jpos = torch.cat(gpos, dim=0)
        rest = lambda comps: torch.stack([a[n0:] for a in comps], dim=1)  # noqa: E731
        self.jlpos = torch.cat([lpos0, rest(lpos)], dim=0)
        self.jlvel = torch.cat([lvel0, rest(lvel)], dim=0)
        self.jlvrt = torch.cat([lvrt0, rest(lvrt)], dim=0)

        # Velocities through the chain: w_j = w_p + R_p w_local_j, v_j = v_p + R_p v_local_j + w_p x (R_p p_j).
        anc = ancestors.to(pose.dtype)[self.order][:, self.order]
        chain = lambda v: (anc @ v.reshape(j, -1)).reshape(v.shape)  # noqa: E731 (sums along the chain)
        if rot_p:
            self.jvrt = chain(torch.cat([lvrt0] + rot_w, dim=0))
            parent_all = torch.tensor([slot[parents[i]] for i in order[n0:]], device=device)
            step = torch.cat(rot_v, dim=0) + _stack_cross(self.jvrt.index_select(0, parent_all), torch.cat(rot_p, 0))
            self.jvel = chain(torch.cat([lvel0, step], dim=0))
        else:
            self.jvrt, self.jvel = lvrt0, lvel0

    @property
    def cpos(self) -> torch.Tensor:
        """Character-space joint positions (B, T, J, 3), a view."""
        return self.jpos.permute(2, 3, 0, 1)

    @property
    def cmat(self) -> torch.Tensor:
        """Character-space joint rotation matrices (B, T, J, 3, 3)."""
        return torch.stack(self.jmat, dim=2).permute(3, 4, 0, 1, 2)

    @property
    def cvel(self) -> torch.Tensor:
        """Character-space joint velocities (B, T, J, 3), a view."""
        return self.jvel.permute(2, 3, 0, 1)

    @property
    def cvrt(self) -> torch.Tensor:
        """Character-space joint angular velocities (B, T, J, 3), a view."""
        return self.jvrt.permute(2, 3, 0, 1)

    def facing(self, target: torch.Tensor) -> torch.Tensor:
        """Unit direction to the world target point, in root space (B, T, 3)."""
        d = target[:, None] - self.root_pos
        d = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-8)
        return _mv(self.root_mat.transpose(-1, -2), d)


def _l1(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a - b).abs().mean()


def _l1_fd(d: torch.Tensor, dt: float) -> torch.Tensor:
    """L1 between finite differences over time (the last axis), from the difference d = a - b:
    |fd(a) - fd(b)| = |fd(d)|."""
    return (d[..., 1:] - d[..., :-1]).abs().mean() / dt


def _mean_of(parts: Sequence[torch.Tensor]) -> torch.Tensor:
    """Mean over the elements of same-size tensors (a matrix's column tensors) as if stacked."""
    return torch.stack(list(parts)).mean()


def foot_contact(pred_cpos: torch.Tensor, target_cpos: torch.Tensor, feet: torch.Tensor, dt: float,
                 contact_height: float, contact_vspeed: float, up: int = 1) -> torch.Tensor:
    """Mean predicted horizontal speed (cm/s) of the `feet` joints (B, T, J, 3 world positions) over the frames
    where the target's feet are in ground contact, the contact rule of `evaluation.metrics.foot_sliding`:
    within `contact_height` of their lowest point in the window, vertical speed below `contact_vspeed`."""
    p, w = pred_cpos.index_select(2, feet), target_cpos.index_select(2, feet)
    wv = (w[:, 1:] - w[:, :-1]) / dt
    height = w[..., up] - w[..., up].amin(dim=1, keepdim=True)
    contact = (0.5 * (height[:, 1:] + height[:, :-1]) < contact_height) & (wv[..., up].abs() < contact_vspeed)
    pv = (p[:, 1:] - p[:, :-1]) / dt
    horiz = [k for k in range(3) if k != up]
    speed = pv[..., horiz].square().sum(-1).clamp_min(1e-8).sqrt()  # clamped: the gradient of |v| at 0
    return (speed * contact).sum() / contact.sum().clamp_min(1)


def reconstruction_terms(pred: Mapping[str, torch.Tensor], target: Mapping[str, torch.Tensor],
                         gaze_target: torch.Tensor, layout, parents: Sequence[int], dt: float,
                         ancestors: torch.Tensor | None = None, energy_floor: float | None = None,
                         feet: Sequence[int] | None = None, contact: tuple[float, float] = (5.0, 15.0)
                         ) -> dict[str, torch.Tensor]:
    """The 17 unweighted L1 terms (TERMS order) between predicted and target sequences, frames 1..T-1;
    with `energy_floor`, also `energy` (`energy_match` of the character-space joint positions); with `feet`
    (joint indices), also `foot_contact` (`foot_contact`, `contact` = (height cm, vertical speed cm/s))."""
    if ancestors is None:
        ancestors = ancestor_matrix(parents)
    ancestors = ancestors.to(pred["pose"].dtype)
    # Frames 1..T-1 only (frame 0 is given), each frame with its previous root rotation: one slice of
    # each input instead of one per term, whose gradients would each be zero-filled at full size.
    s = slice(1, None)
    args = lambda x: (x["pose"][:, s], x["root_pos"][:, s], x["root_rot"][:, s])  # noqa: E731
    o = CharacterState(*args(pred), layout, parents, ancestors, pred["root_rot"][:, :-1])
    with torch.no_grad():  # the target needs no graph: its backward would be as costly as the prediction's
        tgt = {k: target[k].to(pred[k].dtype) for k in ("pose", "root_pos", "root_rot")}
        w = CharacterState(*args(tgt), layout, parents, ancestors, tgt["root_rot"][:, :-1])
    d_lpos, d_ltxy, d_cpos = o.jlpos - w.jlpos, o.ltxy - w.ltxy, o.jpos - w.jpos
    d_cmat = [a - b for a, b in zip(o.jmat, w.jmat)]
    extra = {} if energy_floor is None else {"energy": energy_match(o.cpos, w.cpos, dt, energy_floor)}
    if feet is not None and len(feet):
        slot = {int(j): i for i, j in enumerate(o.order.tolist())}  # cpos is in level order
        slots = torch.tensor([slot[int(j)] for j in feet], device=o.cpos.device)
        extra["foot_contact"] = foot_contact(o.cpos, w.cpos, slots, dt, float(contact[0]), float(contact[1]))
    # Joint-leading tensors (J, C, B, T): time is the last axis of the finite differences.
    return extra | {
        "root_pos": _l1(o.root_pos, w.root_pos),
        "root_rot": _l1(o.root_mat, w.root_mat),
        "root_vel": _l1(o.root_vel, w.root_vel),
        "root_vrt": _l1(o.root_vrt, w.root_vrt),
        "lpos": d_lpos.abs().mean(),
        "lrot": d_ltxy.abs().mean(),
        "lvel": _l1(o.jlvel, w.jlvel),
        "lvrt": _l1(o.jlvrt, w.jlvrt),
        "cpos": d_cpos.abs().mean(),
        "crot": _mean_of([d.abs().mean() for d in d_cmat]),
        "cvel": _l1(o.jvel, w.jvel),
        "cvrt": _l1(o.jvrt, w.jvrt),
        "ldvl": _l1_fd(d_lpos, dt),
        "ldvt": _l1_fd(d_ltxy, dt),
        "cdvl": _l1_fd(d_cpos, dt),
        "cdvt": _mean_of([_l1_fd(d, dt) for d in d_cmat]),
        "gaze": _l1(o.facing(gaze_target), w.facing(gaze_target)),
    }


def _rms_derivative(x: torch.Tensor, dt: float, order: int) -> torch.Tensor:
    """Per joint RMS over frames of the `order`-th finite difference of positions (B, T, J, 3) -> (B, J)."""
    for _ in range(order):
        x = (x[:, 1:] - x[:, :-1]) / dt
    return x.square().sum(dim=-1).mean(dim=1).clamp_min(1e-12).sqrt()


def energy_match(pred_cpos: torch.Tensor, target_cpos: torch.Tensor, dt: float, floor: float) -> torch.Tensor:
    """Relative L1 between per-window joint speed and acceleration RMS of prediction and target (B, T, J, 3).

    Like `std_match`, a phase-free match: L1 on positions pulls strokes of uncertain timing toward their average,
    which is calmer than any take; this asks each joint to move with the target window's energy. Errors are
    relative to the batch's mean target value per joint, at least `floor` x the mean over joints (a joint that
    is still in the data, the feet, then weighs like a slow one instead of without bound).
    """
    out = []
    for order in (1, 2):
        p, t = _rms_derivative(pred_cpos, dt, order), _rms_derivative(target_cpos, dt, order)
        scale = t.mean(dim=0)
        scale = torch.maximum(scale, floor * scale.mean()).detach()
        out.append(((p - t).abs() / scale).mean())
    return torch.stack(out).mean()


STD_MATCH_REDUCE = ("dims", "blocks")
OUTPUT_BLOCKS = tuple(b for b in BLOCKS if b != "gaze")  # the pose state's blocks (gaze is an input only)


def _time_std(x: torch.Tensor) -> torch.Tensor:
    """Unbiased std over frames (dim 1) of (B, T, D), as plain reductions (torch.std over a middle dim is slow)."""
    centred = x - x.mean(dim=1, keepdim=True)
    # clamped: a dim constant over the window (the zero-initialised output at first) gets gradient 0, as
    # torch.std gives it, not sqrt's 0 / 0
    return (centred.square().sum(dim=1) / (x.shape[1] - 1)).clamp_min(1e-20).sqrt()


def std_match(pred_pose: torch.Tensor, target_pose: torch.Tensor, out_mean: torch.Tensor,
              out_std: torch.Tensor, blocks: Sequence[slice] | None = None) -> torch.Tensor:
    """L1 between per-window standard deviations over time of the normalised pose dims (frames 1..T-1).

    Counters L1's pull of random-phase oscillations (sway) toward their mean. With `blocks`, the error is
    averaged within each block of dims and then over the blocks, so that a 3-dim block (root velocity)
    weighs as much as a 225-dim one; without, over all dims.
    """
    # std of the normalised dims = std of the raw dims / out_std (normalising is affine per dim)
    err = ((_time_std(pred_pose[:, 1:]) - _time_std(target_pose[:, 1:])) / out_std).abs().mean(dim=0)
    if blocks is None:
        return err.mean()
    return torch.stack([err[sl].mean() for sl in blocks]).mean()


def total_loss(terms: Mapping[str, torch.Tensor], weights: Mapping[str, float], divisor: float,
               kl: torch.Tensor | None = None, kl_w: float = 0.0, std_term: torch.Tensor | None = None,
               std_w: float = 0.0, energy_w: float = 0.0, contact_w: float = 0.0) -> torch.Tensor:
    """(sum of weighted terms + KL weight x KL + std weight x std term + energy weight x terms' `energy`
    + contact weight x terms' `foot_contact`) / divisor."""
    loss = sum(float(weights[k]) * terms[k] for k in TERMS)
    if contact_w:
        loss = loss + contact_w * terms["foot_contact"]
    if kl is not None:
        loss = loss + kl_w * kl
    if std_term is not None and std_w:
        loss = loss + std_w * std_term
    if energy_w:
        loss = loss + energy_w * terms["energy"]
    return loss / divisor
