"""Loss terms: zero for a perfect prediction, world-space FK equal to numpy FK of the decoded pose,
chain velocities equal to finite differences of FK positions, KL and its annealing schedule."""
from __future__ import annotations

import math

import numpy as np
import torch

from pipeline.model.losses import (TERMS, CharacterState, ancestor_matrix, energy_match, kl_divergence, kl_weight,
                                   reconstruction_terms, std_match, total_loss)
from pipeline.model.zeggs import PoseLayout
from pipeline.motion import features
from pipeline.motion import rotations as R
from pipeline.motion.kinematics import fk

from tests.model.model_takes import PARENTS, walking_take


def _tensors(take):
    return {"pose": torch.as_tensor(take.anim[None, :, :-3]), "root_pos": torch.as_tensor(take.root_pos[None]),
            "root_rot": torch.as_tensor(take.root_rot[None])}


def test_character_space_matches_numpy_fk_and_finite_differences():
    take = walking_take(frames=120)
    t = _tensors(take)
    state = CharacterState(t["pose"], t["root_pos"], t["root_rot"], PoseLayout(6), PARENTS,
                           ancestor_matrix(PARENTS).double())
    quats, positions = features.decode(take.anim, 6, take.root_pos, take.root_rot)
    gq, gp = fk(quats, positions, PARENTS)
    joint = torch.argsort(state.order)  # the state keeps joints in hierarchy-level order
    assert np.abs(state.cpos[0][:, joint].numpy() - gp).max() < 1e-6
    assert np.abs(state.cmat[0][:, joint].numpy() - R.quat_to_matrix(gq)).max() < 1e-6
    dt = 1 / 60
    fd_vel = (gp[2:] - gp[:-2]) / (2 * dt)  # central difference, compared with the chain velocity mid-step
    chain = 0.5 * (state.cvel[0, 1:-1][:, joint].numpy() + state.cvel[0, 2:][:, joint].numpy())
    scale = np.abs(fd_vel).max()
    assert np.abs(chain - fd_vel).max() < 0.02 * scale
    # angular velocity through the chain against the world rotations' frame-to-frame change
    fd_rot = R.quat_to_angle_axis(R.quat_mul(gq[2:], R.quat_inv(gq[:-2]))) / (2 * dt)
    spin = 0.5 * (state.cvrt[0, 1:-1][:, joint].numpy() + state.cvrt[0, 2:][:, joint].numpy())
    assert np.abs(spin - fd_rot).max() < 0.05 * np.abs(fd_rot).max()


def test_perfect_prediction_has_zero_loss_and_perturbation_is_penalised():
    take = walking_take(frames=40)
    t = _tensors(take)
    target = torch.as_tensor(take.gaze_target[None])
    layout = PoseLayout(6)
    terms = reconstruction_terms(t, t, target, layout, PARENTS, 1 / 60)
    assert set(terms) == set(TERMS) and all(v.item() == 0 for v in terms.values())
    pose = t["pose"].clone().requires_grad_(True)
    pred = dict(t, pose=pose + 0.01 * torch.randn_like(pose))
    terms = reconstruction_terms(pred, t, target, layout, PARENTS, 1 / 60)
    weights = {k: 1.0 for k in TERMS}
    loss = total_loss(terms, weights, 18.0)
    assert all(terms[k].item() > 0 for k in ("lpos", "lrot", "cpos", "crot", "cvel", "ldvl"))
    loss.backward()
    assert torch.isfinite(pose.grad).all() and pose.grad.abs().sum() > 0


def test_terms_are_the_plain_formulas_on_frame_major_views():
    # The state is joint-leading (J, C, B, T) with matrices as column lists; each term must still be the mean
    # (and the time difference) over frames of the (B, T, J, ...) quantities.
    g = torch.Generator().manual_seed(3)
    layout, dt = PoseLayout(6), 1 / 60

    def take():
        rot = torch.nn.functional.normalize(torch.randn(2, 9, 4, generator=g), dim=-1)
        return {"pose": torch.randn(2, 9, layout.output_dim, generator=g),
                "root_pos": torch.randn(2, 9, 3, generator=g), "root_rot": rot}
    pred, target = take(), take()
    gaze = torch.randn(2, 3, generator=g)
    terms = reconstruction_terms(pred, target, gaze, layout, PARENTS, dt)
    anc = ancestor_matrix(PARENTS)
    o, w = (CharacterState(x["pose"][:, 1:], x["root_pos"][:, 1:], x["root_rot"][:, 1:], layout, PARENTS, anc,
                           x["root_rot"][:, :-1]) for x in (pred, target))
    frame_major = lambda x: x.permute(2, 3, 0, 1)  # noqa: E731  (J, C, B, T) -> (B, T, J, C)
    fd = lambda d: (d[:, 1:] - d[:, :-1]).abs().mean() / dt  # noqa: E731
    pairs = {"lpos": (frame_major(o.jlpos), frame_major(w.jlpos)), "lrot": (frame_major(o.ltxy), frame_major(w.ltxy)),
             "cpos": (o.cpos, w.cpos), "crot": (o.cmat, w.cmat)}
    for name, (a, b) in pairs.items():
        assert math.isclose(terms[name].item(), (a - b).abs().mean().item(), rel_tol=1e-5), name
    for name, key in (("ldvl", "lpos"), ("ldvt", "lrot"), ("cdvl", "cpos"), ("cdvt", "crot")):
        a, b = pairs[key]
        assert math.isclose(terms[name].item(), fd(a - b).item(), rel_tol=1e-5), name
    assert math.isclose(terms["cvel"].item(), (o.cvel - w.cvel).abs().mean().item(), rel_tol=1e-5)
    assert math.isclose(terms["cvrt"].item(), (o.cvrt - w.cvrt).abs().mean().item(), rel_tol=1e-5)
    assert o.cmat.shape == (2, 8, 6, 3, 3) and o.cpos.shape == (2, 8, 6, 3)


def test_kl_and_annealing():
    mu, logvar = torch.zeros(4, 8), torch.zeros(4, 8)
    assert kl_divergence(mu, logvar).item() == 0
    mu = torch.full((4, 8), 2.0)
    assert math.isclose(kl_divergence(mu, logvar).item(), 2.0, rel_tol=1e-6)
    assert kl_weight(0, 0.2, 7500, 0.005) < 1e-16
    assert math.isclose(kl_weight(7000, 0.2, 7500, 0.005), 1 / (1 + math.exp(2.5)), rel_tol=1e-9)
    assert kl_weight(7500, 0.2, 7500, 0.005) == 0.2 and kl_weight(10**6, 0.2, 7500, 0.005) == 0.2


def test_std_match_sees_a_flattened_oscillation():
    t = torch.linspace(0, 6, 100)
    target = torch.sin(3 * t)[None, :, None].expand(2, 100, 4)
    flat = torch.zeros_like(target)
    mean, std = torch.zeros(4), torch.ones(4)
    assert std_match(target, target, mean, std).item() == 0
    assert std_match(flat, target, mean, std).item() > 0.6


def test_std_match_by_blocks_weighs_a_small_block_like_a_large_one():
    # 3 "root" dims and 97 "joint" dims oscillate; the prediction flattens only the root dims.
    t = torch.linspace(0, 6, 100)
    target = torch.sin(3 * t)[None, :, None].expand(2, 100, 100)
    pred = target.clone()
    pred[..., :3] = 0.0
    mean, std = torch.zeros(100), torch.ones(100)
    per_dim = target[:, 1:, 0].std(dim=1).mean().item()
    blocks = [slice(0, 3), slice(3, 100)]
    assert math.isclose(std_match(pred, target, mean, std).item(), 0.03 * per_dim, rel_tol=1e-5)
    assert math.isclose(std_match(pred, target, mean, std, blocks).item(), 0.5 * per_dim, rel_tol=1e-5)


def test_std_match_of_a_constant_prediction_has_a_finite_gradient():
    # a zero-initialised output layer predicts the mean pose at every frame: std 0, where sqrt's slope is infinite
    pred = torch.zeros(2, 10, 4, requires_grad=True)
    target = torch.randn(2, 10, 4)
    term = std_match(pred, target, torch.zeros(4), torch.full((4,), 2.0))
    term.backward()
    assert torch.isfinite(pred.grad).all()
    expected = (target[:, 1:].std(dim=1) / 2.0).mean()
    assert torch.allclose(term, expected, atol=1e-6)


def test_energy_match_sees_a_calmer_motion_whatever_its_phase():
    t = torch.linspace(0, 4, 120)
    wave = lambda phase: torch.stack([torch.sin(5 * t + phase), torch.zeros_like(t), torch.zeros_like(t)], -1)  # noqa: E731
    target = torch.stack([wave(0.0), wave(1.0), torch.zeros(120, 3)], dim=1)[None]   # (1, T, 3 joints, 3)
    shifted = torch.stack([wave(2.0), wave(-1.0), torch.zeros(120, 3)], dim=1)[None]
    assert energy_match(shifted, target, 1 / 60, 0.1).item() < 0.02  # same energy, other phase: (almost) no error
    calm = (0.4 * target).requires_grad_()
    term = energy_match(calm, target, 1 / 60, 0.1)
    assert term.item() > 0.35  # 60 % too little speed and acceleration on two of three joints
    term.backward()
    assert torch.isfinite(calm.grad).all()
    # the still joint: its scale is floored, so a small motion there costs a bounded amount
    moving = target.clone()
    moving[:, :, 2] = 0.01 * wave(0.0)
    assert 0 < energy_match(moving, target, 1 / 60, 0.1).item() < 1.0


def test_foot_contact_is_the_sliding_speed_over_the_targets_contact_frames():
    from pipeline.evaluation.metrics import foot_sliding
    from pipeline.model.losses import foot_contact

    dt, frames = 1 / 60, 121
    t = torch.arange(frames, dtype=torch.float64) * dt
    # target: joint 0 stands still for the first second then lifts (10 cm up over 0.1 s), joint 1 always stands
    target = torch.zeros(1, frames, 2, 3, dtype=torch.float64)
    target[0, :, 1, 1] = 3.0
    target[0, 60:, 0, 1] = torch.clamp((t[60:] - t[60]) * 100.0, max=10.0)
    # prediction: both feet slide at 6 cm/s in x and 8 in z (10 cm/s horizontally), whatever the target does
    pred = target.clone()
    pred[..., 0] += 6.0 * t[None, :, None]
    pred[..., 2] += 8.0 * t[None, :, None]
    feet = torch.tensor([0, 1])
    term = foot_contact(pred, target, feet, dt, 5.0, 15.0)
    assert abs(term.item() - 10.0) < 1e-6
    # the same contact rule as the evaluation's metric (whose contact frames are the target's here)
    want = foot_sliding(pred[0].numpy(), np.array([0, 1]), dt, 5.0, 15.0)
    assert abs(want - 10.0) < 1e-6
    # a still prediction costs nothing; frames out of contact do not count
    assert foot_contact(target, target, feet, dt, 5.0, 15.0).item() < 1e-3
    lifted = target.clone()
    lifted[0, 70:, 0, 0] += 50.0 * (t[70:] - t[70])  # joint 0 moves only while lifted (out of contact)
    assert foot_contact(lifted, target, feet, dt, 5.0, 15.0).item() < 1e-3
    pred.requires_grad_(True)
    foot_contact(pred, target, feet, dt, 5.0, 15.0).backward()
    assert torch.isfinite(pred.grad).all() and pred.grad.abs().sum() > 0


def test_foot_contact_enters_the_total_loss_with_its_weight():
    take = walking_take(frames=40)
    t = _tensors(take)
    target = torch.as_tensor(take.gaze_target[None])
    layout = PoseLayout(6)
    pred = dict(t, pose=t["pose"] + 0.05 * torch.randn_like(t["pose"]))
    terms = reconstruction_terms(pred, t, target, layout, PARENTS, 1 / 60, feet=[5], contact=(50.0, 1e3))
    assert terms["foot_contact"].item() > 0
    weights = {k: 1.0 for k in TERMS}
    diff = total_loss(terms, weights, 18.0, contact_w=2.0) - total_loss(terms, weights, 18.0)
    assert abs(diff.item() - 2.0 * terms["foot_contact"].item() / 18.0) < 1e-9
    assert "foot_contact" not in reconstruction_terms(pred, t, target, layout, PARENTS, 1 / 60)
