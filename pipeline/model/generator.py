"""Gesture generator: the hidden-state initialiser and the recurrent decoder (one autoregressive step).

Per frame the decoder sees x = [normalised previous pose state with gaze, speech embedding, style
embedding] -> Linear -> ELU -> 2-layer GRU over [that, x] -> Linear to the normalised next pose state.
The update-character-state block that closes the loop lives in `pipeline.model.zeggs`.

The GRU keeps nn.GRU's parameters (and state-dict layout) but is stepped by hand: the speech/style part
of every frame's input is projected for the whole sequence in one matrix product before the loop, so each
step multiplies only the pose and hidden parts (same maths as nn.GRU, fewer and larger kernels).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


class HiddenStateInitializer(nn.Module):
    """[normalised first pose, style] -> three Linear layers (ELU between) -> one state per GRU layer."""

    def __init__(self, pose_dim: int, style_dim: int, hidden_dim: int, gru_hidden: int, gru_layers: int) -> None:
        super().__init__()
        self.gru_layers = gru_layers
        self.fc1 = nn.Linear(pose_dim + style_dim, hidden_dim)
        self.fc2 = nn.Linear(hidden_dim, hidden_dim)
        self.fc3 = nn.Linear(hidden_dim, gru_hidden * gru_layers)

    def forward(self, pose: torch.Tensor, style: torch.Tensor) -> torch.Tensor:
        """(B, pose_dim), (B, style_dim) -> GRU state (layers, B, gru_hidden); layer 0 first."""
        h = F.elu(self.fc1(torch.cat([pose, style], dim=-1)))
        h = F.elu(self.fc2(h))
        out = self.fc3(h)
        return out.reshape(out.shape[0], self.gru_layers, -1).transpose(0, 1).contiguous()


@dataclass
class Prepared:
    """Per-sequence precomputation: conditioning projections per frame (B, .) and the pose/hidden weight blocks."""

    inp_cond: tuple[torch.Tensor, ...]  # per frame (unbound once: indexing [:, t] in the loop would
    gru_cond: tuple[torch.Tensor, ...]  # make autograd zero-fill a full (B, T, .) gradient every step)
    w_inp_pose: torch.Tensor
    w_ih0_hp: torch.Tensor


def _gru_cell(gi: torch.Tensor, h: torch.Tensor, w_hh: torch.Tensor, b_hh: torch.Tensor) -> torch.Tensor:
    """nn.GRU's update: r, z from input+hidden, n = tanh(i_n + r * h_n), h' = (1 - z) n + z h."""
    gh = F.linear(h, w_hh, b_hh)
    i_r, i_z, i_n = gi.chunk(3, dim=-1)
    h_r, h_z, h_n = gh.chunk(3, dim=-1)
    r = torch.sigmoid(i_r + h_r)
    z = torch.sigmoid(i_z + h_z)
    n = torch.tanh(i_n + r * h_n)
    return n + z * (h - n)


class RecurrentDecoder(nn.Module):
    """One autoregressive step of the GRU decoder (input Linear + ELU, GRU, output Linear)."""

    def __init__(self, pose_dim: int, speech_dim: int, style_dim: int, output_dim: int,
                 hidden_dim: int, layers: int) -> None:
        super().__init__()
        cond_dim = pose_dim + speech_dim + style_dim
        self.pose_dim, self.hidden_dim, self.layers = pose_dim, hidden_dim, layers
        self.inp = nn.Linear(cond_dim, hidden_dim)
        self.gru = nn.GRU(cond_dim + hidden_dim, hidden_dim, layers, batch_first=True)
        self.out = nn.Linear(hidden_dim, output_dim)

    def prepare(self, cond: torch.Tensor) -> Prepared:
        """Project the conditioning (speech, style) of all frames (B, T, C) at once."""
        p, h = self.pose_dim, self.hidden_dim
        w_ih0 = self.gru.weight_ih_l0  # input order [hidden, pose, speech, style]
        return Prepared(inp_cond=F.linear(cond, self.inp.weight[:, p:], self.inp.bias).unbind(1),
                        gru_cond=F.linear(cond, w_ih0[:, h + p:], self.gru.bias_ih_l0).unbind(1),
                        w_inp_pose=self.inp.weight[:, :p], w_ih0_hp=w_ih0[:, : h + p])

    def step_prepared(self, pose: torch.Tensor, prep: Prepared, t: int,
                      state: list[torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """Frame t: normalised pose input (B, pose_dim) and per-layer states -> normalised output, new states."""
        hid = F.elu(F.linear(pose, prep.w_inp_pose) + prep.inp_cond[t])
        gi = F.linear(torch.cat([hid, pose], dim=-1), prep.w_ih0_hp) + prep.gru_cond[t]
        new = [_gru_cell(gi, state[0], self.gru.weight_hh_l0, self.gru.bias_hh_l0)]
        for layer in range(1, self.layers):
            gi = F.linear(new[-1], getattr(self.gru, f"weight_ih_l{layer}"), getattr(self.gru, f"bias_ih_l{layer}"))
            new.append(_gru_cell(gi, state[layer], getattr(self.gru, f"weight_hh_l{layer}"),
                                 getattr(self.gru, f"bias_hh_l{layer}")))
        return self.out(new[-1]), new

    def step(self, pose: torch.Tensor, cond: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One step without precomputation: pose (B, pose_dim), cond (B, C), state (layers, B, H)."""
        out, new = self.step_prepared(pose, self.prepare(cond[:, None]), 0, list(state.unbind(0)))
        return out, torch.stack(new, 0)


class GestureGenerator(nn.Module):
    """Hidden-state initialiser plus recurrent decoder (parameter container; the loop is in ZeroEGGS)."""

    def __init__(self, pose_input_dim: int, pose_output_dim: int, speech_dim: int, style_dim: int,
                 hidden_dim: int, layers: int, init_hidden_dim: int) -> None:
        super().__init__()
        self.initializer = HiddenStateInitializer(pose_input_dim, style_dim, init_hidden_dim, hidden_dim, layers)
        self.decoder = RecurrentDecoder(pose_input_dim, speech_dim, style_dim, pose_output_dim, hidden_dim, layers)
