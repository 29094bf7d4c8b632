"""The full ZeroEGGS model: speech encoder + style encoder (VAE) + gesture generator, unrolled with the
update-character-state block.

Inputs and outputs are raw (unnormalised) features; the normalisation statistics the model was trained
with are buffers, so a checkpoint is self-contained. Pose layout (DESIGN.md section 2): the pose state y
(15J+6 dims) is root_vel | root_vrt | lpos | ltxy | lvel | lvrt; the decoder input adds the 3-d gaze
(target facing point in the current root space).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
import torch
from omegaconf import DictConfig
from torch import nn

from pipeline.model.generator import GestureGenerator
from pipeline.model.speech_encoder import SpeechEncoder
from pipeline.model.style_encoder import StyleEncoder, sample_embedding
from pipeline.motion import features
from pipeline.motion.torch_rotations import quat_from_angle_axis, quat_inv, quat_mul, quat_normalize, quat_rotate

STAT_KEYS = ("anim_input_mean", "anim_input_std", "anim_output_mean", "anim_output_std",
             "audio_input_mean", "audio_input_std")


class PoseLayout:
    """Slices of the per-frame feature vector (pipeline.motion.features layout) for `n_joints` joints."""

    def __init__(self, n_joints: int) -> None:
        self.n_joints = n_joints
        self.input_dim = features.input_dim(n_joints)
        self.output_dim = features.output_dim(n_joints)
        for name, sl in features.block_slices(n_joints).items():
            setattr(self, name, sl)


def integrate_root(root_pos: torch.Tensor, root_rot: torch.Tensor, root_vel: torch.Tensor,
                   root_vrt: torch.Tensor, dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Advance the root one frame; the velocities are expressed in the previous frame's root space."""
    new_pos = root_pos + quat_rotate(root_rot, root_vel * dt)
    delta = quat_from_angle_axis(quat_rotate(root_rot, root_vrt * dt))
    return new_pos, quat_normalize(quat_mul(delta, root_rot))


def gaze_in_root_space(target: torch.Tensor, root_pos: torch.Tensor, root_rot: torch.Tensor) -> torch.Tensor:
    """The world-space target facing point expressed in the root frame."""
    return quat_rotate(quat_inv(root_rot), target - root_pos)


def _safe_std(std: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Constant dimensions (std 0) are divided by 1 instead."""
    return torch.where(std.abs() < eps, torch.ones_like(std), std)


class ZeroEGGS(nn.Module):
    """Speech + style example + first pose -> pose-state sequence, root trajectory, style posterior."""

    def __init__(self, n_joints: int, audio_dim: int, speech: Mapping, style: Mapping, generator: Mapping,
                 dt: float = 1.0 / 60.0) -> None:
        super().__init__()
        self.layout = PoseLayout(n_joints)
        self.dt = dt
        self.speech_encoder = SpeechEncoder(audio_dim, speech["hidden_dim"], speech["output_dim"],
                                            speech["kernel_size"], speech["dropout"])
        self.style_encoder = StyleEncoder(self.layout.input_dim, style["hidden_dim"], style["embedding_dim"],
                                          style["heads"], style["conv_dropout"], style["attn_dropout"],
                                          style.get("kernel_size", 3))
        self.generator = GestureGenerator(self.layout.input_dim, self.layout.output_dim, speech["output_dim"],
                                          style["embedding_dim"], generator["hidden_dim"], generator["layers"],
                                          generator["init_hidden_dim"])
        for key, dim in zip(STAT_KEYS, (self.layout.input_dim,) * 2 + (self.layout.output_dim,) * 2 + (audio_dim,) * 2):
            init = torch.ones(dim) if key.endswith("std") else torch.zeros(dim)
            self.register_buffer(key, init)

    @property
    def style_dim(self) -> int:
        """Size of the style embedding e."""
        return self.style_encoder.embedding_dim

    def set_stats(self, stats: Mapping[str, np.ndarray]) -> None:
        """Copy normalisation statistics (the keys of stats.npz) into the model's buffers."""
        for key in STAT_KEYS:
            value = torch.as_tensor(np.asarray(stats[key]), dtype=torch.float32)
            buf = getattr(self, key)
            if value.shape != buf.shape:
                raise ValueError(f"stats {key} has shape {tuple(value.shape)}, the model expects {tuple(buf.shape)}")
            buf.copy_(value)

    def normalize_input(self, anim: torch.Tensor) -> torch.Tensor:
        """Normalise raw decoder/style input frames (..., 15J+9)."""
        return (anim - self.anim_input_mean) / _safe_std(self.anim_input_std)

    def encode_speech(self, audio: torch.Tensor) -> torch.Tensor:
        """Raw audio features (B, T, 81) -> speech embeddings (B, T, D_s)."""
        return self.speech_encoder((audio - self.audio_input_mean) / _safe_std(self.audio_input_std))

    def encode_style(self, anim: torch.Tensor, lengths: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw style example frames (B, M, 15J+9) -> mu, logvar; the gaze block is zeroed (not a style cue)."""
        x = self.normalize_input(anim)
        x = torch.cat([x[..., : self.layout.output_dim], torch.zeros_like(x[..., self.layout.gaze])], dim=-1)
        return self.style_encoder(x, lengths)

    def unroll(self, speech: torch.Tensor, style: torch.Tensor, first_pose: torch.Tensor,
               root_pos: torch.Tensor, root_rot: torch.Tensor, gaze_target: torch.Tensor) -> dict[str, torch.Tensor]:
        """Generate T frames autoregressively; frame 0 is the given first pose (raw y, root position, rotation).

        speech (B, T, D_s); style (B, D_e) or per frame (B, T, D_e); gaze_target (B, 3) world point.
        Returns raw `pose` (B, T, 15J+6), `root_pos` (B, T, 3), `root_rot` (B, T, 4).
        """
        batch, frames, _ = speech.shape
        if style.dim() == 2:
            style = style[:, None, :].expand(batch, frames, style.shape[-1])
        cond = torch.cat([speech, style], dim=-1)
        out_mean, out_std = self.anim_output_mean, self.anim_output_std
        dec = self.generator.decoder

        def pose_input(pose: torch.Tensor, rpos: torch.Tensor, rrot: torch.Tensor) -> torch.Tensor:
            return self.normalize_input(torch.cat([pose, gaze_in_root_space(gaze_target, rpos, rrot)], dim=-1))

        state = self.generator.initializer(pose_input(first_pose, root_pos, root_rot), style[:, 0])
        poses, rpos_seq, rrot_seq = [first_pose], [root_pos], [root_rot]
        pose, rpos, rrot = first_pose, root_pos, root_rot
        # The loop over frames is the model itself (each frame is fed the previous output).
        for i in range(1, frames):
            out, state = dec.step(pose_input(pose, rpos, rrot), cond[:, i], state)
            pose = out * out_std + out_mean
            rpos, rrot = integrate_root(rpos, rrot, pose[:, self.layout.root_vel], pose[:, self.layout.root_vrt], self.dt)
            poses.append(pose)
            rpos_seq.append(rpos)
            rrot_seq.append(rrot)
        return {"pose": torch.stack(poses, 1), "root_pos": torch.stack(rpos_seq, 1), "root_rot": torch.stack(rrot_seq, 1)}

    def forward(self, audio: torch.Tensor, style_anim: torch.Tensor, first_pose: torch.Tensor,
                root_pos: torch.Tensor, root_rot: torch.Tensor, gaze_target: torch.Tensor,
                style_lengths: torch.Tensor | None = None, temperature: float = 1.0,
                generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """Encode speech and style, draw e, unroll; adds `mu`, `logvar`, `embedding` to unroll's outputs."""
        mu, logvar = self.encode_style(style_anim, style_lengths)
        embedding = sample_embedding(mu, logvar, temperature, generator)
        out = self.unroll(self.encode_speech(audio), embedding, first_pose, root_pos, root_rot, gaze_target)
        out.update(mu=mu, logvar=logvar, embedding=embedding)
        return out


def build_model(cfg: DictConfig | Mapping, n_joints: int | None = None, audio_dim: int | None = None,
                dt: float = 1.0 / 60.0) -> ZeroEGGS:
    """Build ZeroEGGS from a `conf/model/*.yaml` node; n_joints/audio_dim override the config (from the data)."""
    return ZeroEGGS(int(n_joints if n_joints is not None else cfg["n_joints"]),
                    int(audio_dim if audio_dim is not None else cfg["audio_dim"]),
                    cfg["speech"], cfg["style"], cfg["generator"], dt=dt)
