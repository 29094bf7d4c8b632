"""Speech encoder: per-frame audio features (B, T, 81) -> speech embedding sequence (B, T, D_s).

Layer order (docs/authors.md, "Network"): Conv1d k1 -> ELU -> dropout; Conv1d k31 with replicate "same" padding
-> ELU -> dropout; Linear -> ELU. The wide kernel sees (k - 1) / 2 frames each side (15 frames, 0.25 s at
60 fps, for k = 31).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class SpeechEncoder(nn.Module):
    """Two temporal convolutions and a frame-wise projection."""

    def __init__(self, input_dim: int, hidden_dim: int, output_dim: int, kernel_size: int, dropout: float) -> None:
        super().__init__()
        if kernel_size % 2 != 1:
            raise ValueError(f"speech encoder kernel_size must be odd for 'same' padding, got {kernel_size}")
        self.frame_conv = nn.Conv1d(input_dim, hidden_dim, kernel_size=1)
        self.context_conv = nn.Conv1d(hidden_dim, output_dim, kernel_size=kernel_size)
        self.proj = nn.Linear(output_dim, output_dim)
        self.dropout = nn.Dropout(dropout)
        self.pad = kernel_size // 2

    def forward(self, audio: torch.Tensor) -> torch.Tensor:
        """Encode normalised audio features (B, T, C) into (B, T, D_s)."""
        x = audio.transpose(1, 2)
        x = self.dropout(F.elu(self.frame_conv(x)))
        # replicate padding: the edges of a clip see the edge frame, not silence
        x = F.pad(x, (self.pad, self.pad), mode="replicate")
        x = self.dropout(F.elu(self.context_conv(x)))
        return F.elu(self.proj(x.transpose(1, 2)))
