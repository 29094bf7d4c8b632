"""The full ZeroEGGS model: speech encoder + style encoder (VAE) + gesture generator, unrolled with the
update-character-state block.

Inputs and outputs are raw (unnormalised) features; the normalisation statistics the model was trained
with are buffers, so a checkpoint is self-contained. Pose layout (docs/features.md): the pose state y
(15J+6 dims) is root_vel | root_vrt | lpos | ltxy | lvel | lvrt; the decoder input adds the 3-d gaze
(target facing point in the current root space).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
import torch
from omegaconf import DictConfig
from torch import nn

from pipeline.errors import UserError
from pipeline.model.character import advance_root, rotate_yaw, safe_std, yaw_of
from pipeline.model.folded import folded_unroll
from pipeline.model.generator import GestureGenerator
from pipeline.model.gesture_latent import GestureLatent, n_chunks
from pipeline.model.speech_encoder import SpeechEncoder
from pipeline.model.style_encoder import StyleEncoder, sample_embedding
from pipeline.motion import features
from pipeline.motion.torch_rotations import quat_from_yaw

GAZE_ZERO_MODES = ("normalised", "raw")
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


class ZeroEGGS(nn.Module):
    """Speech + style example + first pose -> pose-state sequence, root trajectory, style posterior."""

    # forward() unrolls through the folded weights (pipeline.model.folded, same maths, about five times
    # fewer per-frame FLOPs for the tiny model) where that costs fewer FLOPs (`fold_pays`); False runs the
    # plain frame loop `unroll` always, the reference the tests compare with.
    folded: bool = True

    def __init__(self, n_joints: int, audio_dim: int, speech: Mapping, style: Mapping, generator: Mapping,
                 dt: float = 1.0 / 60.0, gesture_latent: Mapping | None = None) -> None:
        super().__init__()
        self.layout = PoseLayout(n_joints)
        self.dt = dt
        self.speech_encoder = SpeechEncoder(audio_dim, speech["hidden_dim"], speech["output_dim"],
                                            speech["kernel_size"], speech["dropout"])
        # Where the style encoder's gaze block is zeroed (docs/features.md; docs/departures.md): "normalised"
        # sets the normalised block to 0, "raw" (the authors' order) sets the raw gaze to 0 before normalising,
        # so the encoder sees -mean/std there. Checkpoints written before the key existed zeroed after.
        self.gaze_zero = str(style.get("gaze_zero", "normalised"))
        if self.gaze_zero not in GAZE_ZERO_MODES:
            raise UserError(f"model.style.gaze_zero must be one of {', '.join(GAZE_ZERO_MODES)}, "
                            f"got {self.gaze_zero!r}")
        self.style_encoder = StyleEncoder(self.layout.input_dim, style["hidden_dim"], style["embedding_dim"],
                                          style["heads"], style["conv_dropout"], style["attn_dropout"],
                                          style.get("kernel_size", 3), bool(style.get("linear_skip", False)))
        self.generator = GestureGenerator(self.layout.input_dim, self.layout.output_dim, speech["output_dim"],
                                          style["embedding_dim"], generator["hidden_dim"], generator["layers"],
                                          generator["init_hidden_dim"], bool(generator.get("zero_init_output", False)),
                                          bool(generator.get("style_skip", False)))
        # posture_anchor (not in the paper; docs/departures.md): the decoder works relative to the style example's
        # mean posture instead of the training mean, so an unseen style's posture comes from its example.
        self.posture_anchor = bool(generator.get("posture_anchor", False))
        # gesture_latent (not in the paper; pipeline.model.gesture_latent): a per-chunk latent added to the style
        # input per frame. dim 0 (or a config without the key): none, and the state dict is the paper model's.
        lat = dict(gesture_latent or {})
        self.gesture_latent = GestureLatent(self.layout.output_dim, style["embedding_dim"], int(lat["dim"]),
                                            int(lat["chunk"]), int(lat["hidden"])) if int(lat.get("dim", 0)) else None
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
        return (anim - self.anim_input_mean) / safe_std(self.anim_input_std)

    def encode_speech(self, audio: torch.Tensor) -> torch.Tensor:
        """Raw audio features (B, T, 81) -> speech embeddings (B, T, D_s)."""
        return self.speech_encoder((audio - self.audio_input_mean) / safe_std(self.audio_input_std))

    def encode_style(self, anim: torch.Tensor,
                     lengths: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw style example frames (B, M, 15J+9) -> mu, logvar; the gaze block is zeroed (not a style cue),
        after or before normalisation as `model.style.gaze_zero` says."""
        # One pass over the (wide) example: x = anim * scale + shift, normalising and zeroing the gaze block.
        scale = 1.0 / safe_std(self.anim_input_std)
        shift = -self.anim_input_mean * scale  # "raw": the gaze block is (0 - mean) / std
        scale = torch.cat([scale[: self.layout.output_dim], torch.zeros_like(scale[self.layout.gaze])])
        if self.gaze_zero != "raw":
            shift = torch.cat([shift[: self.layout.output_dim], torch.zeros_like(shift[self.layout.gaze])])
        return self.style_encoder(torch.addcmul(shift.to(anim.dtype), anim, scale.to(anim.dtype)), lengths)

    def posture_offset(self, style_anim: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Raw style example frames (B, M, 15J+9) -> (B, 15J+6): the example's mean posture (the lpos and ltxy
        blocks) less the training mean; zero in the other blocks (root and velocities)."""
        y = style_anim[..., : self.layout.output_dim].float()
        if lengths is None:
            mean = y.mean(1)
        else:
            keep = torch.arange(y.shape[1], device=y.device)[None, :] < lengths.to(y.device)[:, None]
            mean = (y * keep[..., None]).sum(1) / lengths.to(y)[:, None]
        offset = torch.zeros_like(mean)
        for block in (self.layout.lpos, self.layout.ltxy):
            offset[:, block] = mean[:, block] - self.anim_output_mean[block]
        return offset

    def unroll(self, speech: torch.Tensor, style: torch.Tensor, first_pose: torch.Tensor,
               root_pos: torch.Tensor, root_rot: torch.Tensor, gaze_target: torch.Tensor) -> dict[str, torch.Tensor]:
        """Generate T frames autoregressively; frame 0 is the given first pose (raw y, root position, rotation).

        speech (B, T, D_s); style (B, D_e) or per frame (B, T, D_e); gaze_target (B, 3) world point.
        Returns raw `pose` (B, T, 15J+6), `root_pos` (B, T, 3), `root_rot` (B, T, 4).
        """
        batch, frames, _ = speech.shape
        if style.dim() == 2:
            style = style[:, None, :].expand(batch, frames, style.shape[-1])
        lay, dt = self.layout, self.dt
        dec = self.generator.decoder
        prep = dec.prepare(torch.cat([speech, style], dim=-1))
        in_mean, in_scale = self.anim_input_mean, 1.0 / safe_std(self.anim_input_std)
        out_mean, out_std = self.anim_output_mean, self.anim_output_std
        vel_mean, vel_std = out_mean[lay.root_vel], out_std[lay.root_vel]
        yaw_mean, yaw_std = out_mean[lay.root_vrt][1], out_std[lay.root_vrt][1]

        def pose_input(pose: torch.Tensor, rpos: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
            gaze = rotate_yaw(cos, -sin, gaze_target - rpos)
            return (torch.cat([pose, gaze], dim=-1) - in_mean) * in_scale

        yaw = yaw_of(root_rot)
        cos, sin = torch.cos(yaw), torch.sin(yaw)
        state = list(self.generator.initializer(pose_input(first_pose, root_pos, cos, sin), style[:, 0]).unbind(0))
        outs, rpos_seq, yaw_seq = [], [root_pos], [yaw]
        pose, rpos = first_pose, root_pos
        # The loop over frames is the model itself: each frame is fed the previous output.
        for i in range(1, frames):
            out, state = dec.step_prepared(pose_input(pose, rpos, cos, sin), prep, i, state)
            out = out.float()  # the character state stays fp32 under bf16 autocast
            outs.append(out)
            pose = out * out_std + out_mean
            rpos, yaw = advance_root(rpos, yaw, cos, sin, out[:, lay.root_vel] * vel_std + vel_mean,
                                     out[:, lay.root_vrt][:, 1] * yaw_std + yaw_mean, dt)
            cos, sin = torch.cos(yaw), torch.sin(yaw)
            rpos_seq.append(rpos)
            yaw_seq.append(yaw)
        poses = torch.cat([first_pose[:, None], torch.stack(outs, 1) * out_std + out_mean], dim=1) if outs \
            else first_pose[:, None]
        return {"pose": poses, "root_pos": torch.stack(rpos_seq, 1), "root_rot": quat_from_yaw(torch.stack(yaw_seq, 1))}

    def fold_pays(self, batch: int, frames: int) -> bool:
        """Whether the folded unroll costs fewer FLOPs than the plain loop for this batch and window.

        Folding costs one (4H x Y) @ (Y x H) product per batch (and its gradient) and saves, per frame and
        sequence, the pose columns' (4H x Y) product less the folded (4H x H) one: it pays from
        B (T - 1) (Y - H) > H Y. The tiny model's 16 x 64 windows are 4x past that; the paper model's
        B 2 x 32-frame smoke run is 170x short of it (1.8 s of CPU per iteration folded, 1.1 s plain).
        """
        hidden, out = self.generator.decoder.hidden_dim, self.layout.output_dim
        return batch * max(frames - 1, 0) * (out - hidden) > hidden * out

    def unroll_folded(self, speech: torch.Tensor, style: torch.Tensor, first_pose: torch.Tensor,
                      root_pos: torch.Tensor, root_rot: torch.Tensor,
                      gaze_target: torch.Tensor) -> dict[str, torch.Tensor]:
        """`unroll` through the folded decoder weights (same arguments, outputs and maths; differentiable)."""
        return folded_unroll(self, speech, style, first_pose, root_pos, root_rot, gaze_target)

    def forward(self, audio: torch.Tensor, style_anim: torch.Tensor, first_pose: torch.Tensor,
                root_pos: torch.Tensor, root_rot: torch.Tensor, gaze_target: torch.Tensor,
                style_lengths: torch.Tensor | None = None, temperature: float = 1.0,
                generator: torch.Generator | None = None, target_pose: torch.Tensor | None = None,
                latent: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Encode speech and style, draw e, unroll; adds `mu`, `logvar`, `embedding` to unroll's outputs.

        With `posture_anchor` the unroll runs on poses less the example's `posture_offset` (from the first
        pose on) and the offset is added back to every output pose. With a gesture latent, z per chunk is
        `latent` (B, K, dim) if given, else drawn from the posterior of `target_pose` (raw (B, T, Y), training;
        adds `latent_mu`, `latent_logvar`), else the prior's mean 0."""
        mu, logvar = self.encode_style(style_anim, style_lengths)
        embedding = sample_embedding(mu, logvar, temperature, generator)
        unroll = self.unroll_folded if self.folded and self.fold_pays(audio.shape[0], audio.shape[1]) else self.unroll
        offset = self.posture_offset(style_anim, style_lengths) if self.posture_anchor else None
        start = first_pose if offset is None else first_pose - offset
        style, extra = embedding, {}
        if self.gesture_latent is not None:
            style, extra = self._with_latent(embedding, audio.shape[1], target_pose, offset, latent, generator)
        out = unroll(self.encode_speech(audio), style, start, root_pos, root_rot, gaze_target)
        if offset is not None:
            out["pose"] = out["pose"] + offset[:, None]
        out.update(mu=mu, logvar=logvar, embedding=embedding, **extra)
        return out

    def _with_latent(self, embedding: torch.Tensor, frames: int, target_pose: torch.Tensor | None,
                     offset: torch.Tensor | None, latent: torch.Tensor | None,
                     generator: torch.Generator | None) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The per-frame style input e + P interp(z) and the latent posterior's outputs (if one was read)."""
        lat, extra = self.gesture_latent, {}
        if latent is None and target_pose is not None:
            # the posterior reads the motion around the example's posture (the anchor gives the posture itself)
            pose = target_pose if offset is None else target_pose - offset[:, None]
            z_mu, z_logvar = lat.posterior((pose - self.anim_output_mean) / safe_std(self.anim_output_std))
            latent = sample_embedding(z_mu, z_logvar, 1.0, generator)
            extra = {"latent_mu": z_mu, "latent_logvar": z_logvar}
        elif latent is None:
            latent = embedding.new_zeros(embedding.shape[0], n_chunks(frames, lat.chunk), lat.dim)
        return embedding[:, None] + lat.frames(latent, frames), extra


def build_model(cfg: DictConfig | Mapping, n_joints: int | None = None, audio_dim: int | None = None,
                dt: float | None = None) -> ZeroEGGS:
    """Build ZeroEGGS from a `conf/model/*.yaml` node (or a checkpoint's `model_cfg`, which adds dt);
    n_joints/audio_dim/dt arguments override the config (training takes them from the data)."""
    return ZeroEGGS(int(n_joints if n_joints is not None else cfg["n_joints"]),
                    int(audio_dim if audio_dim is not None else cfg["audio_dim"]),
                    cfg["speech"], cfg["style"], cfg["generator"],
                    dt=float(dt if dt is not None else cfg.get("dt", 1.0 / 60.0)),
                    gesture_latent=cfg.get("gesture_latent"))
