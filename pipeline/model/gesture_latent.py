"""Gesture latent (not in the paper; docs/departures.md): one small latent vector per chunk of frames.

The paper's decoder is deterministic given the speech and the per-clip style embedding, so a seed can only
change the clip's embedding; which way each stroke goes, and which stressed syllable gets one, is a choice per
stroke that the data makes at random and an L1-trained decoder can only average away (calm motion, seeds that
barely differ). This module gives that choice a place: in training a posterior reads the target window and
proposes z_k ~ q(z_k | target chunk k) for every `chunk` frames; the decoder is told z through its style input,
z interpolated linearly between chunk centres and projected into the embedding space (zero at the start, so an
untrained projection is the paper's model), and a KL term pulls q towards N(0, I). At generation z_k is drawn
from N(0, I): a seed then draws new gestures for the same speech and style.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from pipeline.errors import UserError


def n_chunks(frames: int, chunk: int) -> int:
    """Chunks covering `frames` frames (the last one may be partial)."""
    return max(1, math.ceil(frames / chunk))


def interpolation_matrix(frames: int, chunks: int, chunk: int, device: torch.device | None = None) -> torch.Tensor:
    """(frames, chunks) weights: frame t linearly between the two chunk centres around it, held past the ends."""
    pos = (torch.arange(frames, device=device, dtype=torch.float32) - 0.5 * (chunk - 1)) / chunk
    pos = pos.clamp(0.0, float(chunks - 1))
    lo = pos.floor().long()
    hi = (lo + 1).clamp(max=chunks - 1)
    frac = pos - lo.float()
    m = torch.zeros(frames, chunks, device=device)
    m.scatter_add_(1, lo[:, None], (1.0 - frac)[:, None])
    m.scatter_add_(1, hi[:, None], frac[:, None])
    return m


class GestureLatent(nn.Module):
    """Chunk posterior over normalised target poses, and the per-frame projection into the style embedding."""

    def __init__(self, pose_dim: int, style_dim: int, dim: int, chunk: int, hidden: int) -> None:
        super().__init__()
        if dim < 1 or chunk < 1 or hidden < 1:
            raise UserError(f"model.gesture_latent needs dim, chunk and hidden >= 1 (dim 0: no latent), got {dim}, "
                            f"{chunk}, {hidden}")
        self.dim, self.chunk = dim, chunk
        self.frame = nn.Linear(pose_dim, hidden)
        self.head = nn.Linear(hidden, 2 * dim)
        self.proj = nn.Linear(dim, style_dim, bias=False)
        nn.init.zeros_(self.proj.weight)  # an untrained latent leaves the style embedding as it is

    def posterior(self, pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised target pose states (B, T, Y) -> mu, logvar (B, K, dim), one per chunk of frames."""
        batch, frames, _ = pose.shape
        k = n_chunks(frames, self.chunk)
        h = F.elu(self.frame(pose))
        pad = k * self.chunk - frames
        if pad:  # the last, partial chunk pools over its own frames only
            h = torch.cat([h, h.new_zeros(batch, pad, h.shape[-1])], dim=1)
        count = torch.full((k,), float(self.chunk), device=pose.device, dtype=h.dtype)
        count[-1] = self.chunk - pad
        pooled = h.reshape(batch, k, self.chunk, -1).sum(2) / count[:, None]
        mu, logvar = self.head(pooled).chunk(2, dim=-1)
        return mu, logvar

    def frames(self, z: torch.Tensor, frames: int) -> torch.Tensor:
        """Chunk latents (B, K, dim) -> the per-frame addition to the style embedding (B, frames, D_e)."""
        m = interpolation_matrix(frames, z.shape[1], self.chunk, z.device).to(z.dtype)
        return self.proj(torch.einsum("tk,bkd->btd", m, z))
