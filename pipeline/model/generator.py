"""Gesture generator: the hidden-state initialiser and the recurrent decoder (one autoregressive step).

Per frame the decoder sees x = [normalised previous pose state with gaze, speech embedding, style
embedding] -> Linear -> ELU -> GRU over [that, x] -> Linear to the normalised next pose state. The
update-character-state block that closes the loop lives in `pipeline.model.zeggs`.
"""
from __future__ import annotations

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


class RecurrentDecoder(nn.Module):
    """One autoregressive step of the GRU decoder (input Linear + ELU, GRU, output Linear)."""

    def __init__(self, pose_dim: int, speech_dim: int, style_dim: int, output_dim: int,
                 hidden_dim: int, layers: int) -> None:
        super().__init__()
        cond_dim = pose_dim + speech_dim + style_dim
        self.pose_dim = pose_dim
        self.inp = nn.Linear(cond_dim, hidden_dim)
        self.gru = nn.GRU(cond_dim + hidden_dim, hidden_dim, layers, batch_first=True)
        self.out = nn.Linear(hidden_dim, output_dim)

    def step(self, pose: torch.Tensor, cond: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """pose (B, pose_dim) normalised, cond (B, speech+style) -> normalised output (B, out), new state."""
        x = torch.cat([pose, cond], dim=-1)
        h = F.elu(self.inp(x))
        y, state = self.gru(torch.cat([h, x], dim=-1).unsqueeze(1), state)
        return self.out(y.squeeze(1)), state


class GestureGenerator(nn.Module):
    """Hidden-state initialiser plus recurrent decoder (parameter container; the loop is in ZeroEGGS)."""

    def __init__(self, pose_input_dim: int, pose_output_dim: int, speech_dim: int, style_dim: int,
                 hidden_dim: int, layers: int, init_hidden_dim: int) -> None:
        super().__init__()
        self.initializer = HiddenStateInitializer(pose_input_dim, style_dim, init_hidden_dim, hidden_dim, layers)
        self.decoder = RecurrentDecoder(pose_input_dim, speech_dim, style_dim, pose_output_dim, hidden_dim, layers)
