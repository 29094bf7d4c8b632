"""The full model: root integration agrees with the feature definitions, the update-character-state block
feeds back [previous pose, gaze in the current root space], frame 0 is the given pose, gradients reach
every parameter, and the configs build."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.config import compose
from pipeline.model.character import integrate_root
from pipeline.model.zeggs import ZeroEGGS, build_model
from pipeline.motion import features
from pipeline.motion.torch_rotations import quat_inv, quat_rotate

from tests.model.model_takes import SMALL, walking_take

def test_root_integration_inverts_feature_velocities():
    take = walking_take()
    anim = torch.as_tensor(take.anim)
    pos = torch.as_tensor(take.root_pos[0])
    quat = torch.as_tensor(take.root_rot[0])
    got_pos, got_rot = [pos], [quat]
    for i in range(1, len(anim)):
        pos, quat = integrate_root(pos, quat, anim[i, 0:3], anim[i, 3:6], 1 / 60)
        got_pos.append(pos)
        got_rot.append(quat)
    got_pos, got_rot = torch.stack(got_pos).numpy(), torch.stack(got_rot).numpy()
    assert np.abs(got_pos - take.root_pos).max() < 1e-6
    assert np.abs(np.abs((got_rot * take.root_rot).sum(-1)) - 1).max() < 1e-9


def _constant_pose_model(pose: torch.Tensor) -> ZeroEGGS:
    """A model whose decoder always outputs `pose` (zero output layer, output mean = pose, std 1)."""
    torch.manual_seed(0)
    model = build_model(SMALL).eval()
    with torch.no_grad():
        model.generator.decoder.out.weight.zero_()
        model.generator.decoder.out.bias.zero_()
        model.anim_output_mean.copy_(pose)
        model.anim_input_mean.normal_()
        model.anim_input_std.uniform_(0.5, 2.0)
    return model


def test_update_character_state_integrates_root_and_feeds_back_gaze():
    out_dim = features.output_dim(6)
    pose = torch.randn(out_dim)
    v, w = 120.0, 1.5  # cm/s forward (root +z), rad/s about +y
    pose[0:3] = torch.tensor([0.0, 0.0, v])
    pose[3:6] = torch.tensor([0.0, w, 0.0])
    model = _constant_pose_model(pose)
    inputs = []
    dec = model.generator.decoder
    step = dec.step_prepared
    dec.step_prepared = lambda pose, *rest: (inputs.append(pose.detach()), step(pose, *rest))[1]

    batch, frames = 2, 40
    first = torch.randn(batch, out_dim)
    root_pos0 = torch.tensor([[10.0, 0.0, -5.0], [0.0, 0.0, 0.0]])
    yaw0 = torch.tensor([0.3, -2.0])
    root_rot0 = torch.stack([torch.cos(yaw0 / 2), 0 * yaw0, torch.sin(yaw0 / 2), 0 * yaw0], -1)
    target = torch.tensor([[0.0, 0.0, 100.0], [50.0, 0.0, 300.0]])
    with torch.no_grad():
        out = model.unroll(torch.randn(batch, frames, 8), torch.randn(batch, 4), first, root_pos0, root_rot0, target)

    assert out["pose"].shape == (batch, frames, out_dim)
    assert torch.equal(out["pose"][:, 0], first)
    assert torch.equal(out["root_pos"][:, 0], root_pos0) and torch.equal(out["root_rot"][:, 0], root_rot0)
    assert torch.allclose(out["pose"][:, 1:], pose.expand(batch, frames - 1, out_dim), atol=1e-5)
    # Constant forward speed and turn rate: a circular arc of radius v / w, closed form.
    dt = 1 / 60
    k = torch.arange(frames, dtype=torch.float64)
    yaw = yaw0[:, None].double() + w * dt * k
    got_yaw = 2 * torch.atan2(out["root_rot"][..., 2], out["root_rot"][..., 0]).double()
    assert torch.allclose(torch.remainder(got_yaw - yaw + np.pi, 2 * np.pi) - np.pi, torch.zeros_like(yaw), atol=1e-4)
    # displacement of step k uses the heading of frame k-1: a sum of chords
    step_yaw = yaw[:, :-1]
    disp = torch.stack([torch.sin(step_yaw), torch.zeros_like(step_yaw), torch.cos(step_yaw)], -1) * v * dt
    expected = torch.cat([root_pos0[:, None].double(), root_pos0[:, None].double() + disp.cumsum(1)], 1)
    assert torch.allclose(out["root_pos"].double(), expected, atol=1e-3)

    # The decoder saw [previous pose, target in the previous root space], normalised.
    assert len(inputs) == frames - 1
    std = model.anim_input_std
    for i, x in enumerate(inputs, start=1):
        raw = x[:, :out_dim + 3] * std + model.anim_input_mean
        assert torch.allclose(raw[:, :out_dim], out["pose"][:, i - 1], atol=1e-4)
        gaze = quat_rotate(quat_inv(out["root_rot"][:, i - 1]), target - out["root_pos"][:, i - 1])
        assert torch.allclose(raw[:, out_dim:], gaze, atol=1e-3)


def test_forward_backward_reaches_every_parameter():
    torch.manual_seed(1)
    model = build_model(SMALL).train()
    in_dim = features.input_dim(6)
    b, t = 3, 12
    out = model(torch.randn(b, t, 5), torch.randn(b, 20, in_dim), torch.randn(b, in_dim - 3),
                torch.zeros(b, 3), torch.tensor([[1.0, 0, 0, 0]]).expand(b, 4), torch.randn(b, 3),
                style_lengths=torch.tensor([20, 17, 9]))
    assert out["mu"].shape == (b, 4) and out["embedding"].shape == (b, 4)
    (out["pose"].square().mean() + out["root_pos"].abs().mean() + out["mu"].sum()).backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert not missing


def test_per_frame_style_and_temperature_zero_is_deterministic():
    torch.manual_seed(2)
    model = build_model(SMALL).eval()
    in_dim = features.input_dim(6)
    args = (torch.randn(2, 10, 5), torch.randn(2, 30, in_dim), torch.randn(2, in_dim - 3), torch.zeros(2, 3),
            torch.tensor([[1.0, 0, 0, 0]]).expand(2, 4), torch.randn(2, 3))
    with torch.no_grad():
        a = model(*args, temperature=0.0)
        b = model(*args, temperature=0.0)
        assert torch.equal(a["pose"], b["pose"]) and torch.equal(a["embedding"], a["mu"])
        speech = model.encode_speech(args[0])
        per_frame = model.unroll(speech, a["mu"][:, None].expand(2, 10, 4), *args[2:])
    assert torch.allclose(per_frame["pose"], a["pose"], atol=1e-6)


@pytest.mark.parametrize("name", ["zeggs", "tiny"])
def test_configs_build_and_stats_shapes_are_checked(name):
    cfg = compose([f"model={name}"])
    model = build_model(cfg.model, n_joints=6, audio_dim=81)
    stats = {"anim_input_mean": np.zeros(99), "anim_input_std": np.ones(99), "anim_output_mean": np.zeros(96),
             "anim_output_std": np.ones(96), "audio_input_mean": np.zeros(81), "audio_input_std": np.ones(81)}
    model.set_stats(stats)
    stats["anim_output_std"] = np.ones(95)
    with pytest.raises(ValueError, match="anim_output_std"):
        model.set_stats(stats)


def test_vectorised_root_trajectory_equals_stepwise_integration():
    from pipeline.model.character import root_trajectory

    g = torch.Generator().manual_seed(0)
    vel, vrt = torch.randn(2, 30, 3, generator=g) * 50, torch.randn(2, 30, 3, generator=g)
    pos, yaw = torch.randn(2, 3, generator=g), torch.tensor([0.3, -1.0])
    quat = torch.stack([torch.cos(yaw / 2), 0 * yaw, torch.sin(yaw / 2), 0 * yaw], -1)
    all_pos, all_rot = root_trajectory(pos, quat, vel, vrt, 1 / 60)
    for t in range(1, 30):
        pos, quat = integrate_root(pos, quat, vel[:, t], vrt[:, t], 1 / 60)
        assert torch.allclose(all_pos[:, t], pos, atol=1e-4)
        assert torch.allclose((all_rot[:, t] * quat).sum(-1).abs(), torch.ones(2), atol=1e-6)


def test_deferred_weight_gradients_equal_plain_autograd(monkeypatch):
    import pipeline.model.generator as gen

    torch.manual_seed(0)
    model = build_model(SMALL).double().eval()
    in_dim = features.input_dim(6)
    args = (torch.randn(3, 12, 5).double(), torch.randn(3, 20, in_dim).double(), torch.randn(3, in_dim - 3).double(),
            torch.zeros(3, 3).double(), torch.tensor([[1.0, 0, 0, 0]]).double().expand(3, 4),
            torch.randn(3, 3).double())

    def grads():
        model.zero_grad()
        out = model(*args, temperature=0.0)
        (out["pose"].sin().sum() + out["root_pos"].sum()).backward()
        return {n: p.grad.clone() for n, p in model.named_parameters()}

    deferred = grads()

    def plain(self, weight):
        self.weight, self.deferred, self.onednn = weight, False, False

    monkeypatch.setattr(gen.StepWeight, "__init__", plain)
    reference = grads()
    for name, g in reference.items():
        assert torch.allclose(deferred[name], g, atol=1e-10), name
