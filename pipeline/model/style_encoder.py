"""Style encoder (a VAE posterior): a style example (B, M, 1134) -> mu, log sigma^2 of the style embedding.

Two Conv1d k3 -> ReLU -> LayerNorm -> dropout stages, a sinusoidal positional encoding computed for the
example's own length (no fixed-size table, so any length works), one feed-forward transformer block, and a
mean over the valid frames. Examples of different lengths are batched with a key-padding mask: padded
frames are zeroed before every convolution and left out of attention and pooling, so a padded example
encodes exactly as it would alone.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from pipeline.model import onednn


def positional_encoding(length: int, dim: int, device: torch.device | None = None,
                        dtype: torch.dtype = torch.float32, timescale: float = 10000.0) -> torch.Tensor:
    """Sinusoidal encoding (length, dim): sin on even channels, cos on odd ones (interleaved)."""
    pos = torch.arange(length, device=device, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, dim, 2, device=device, dtype=torch.float32) * (-math.log(timescale) / dim))
    pe = torch.zeros(length, dim, device=device, dtype=torch.float32)
    pe[:, 0::2] = torch.sin(pos * freq)
    pe[:, 1::2] = torch.cos(pos * freq[: dim // 2])
    return pe.to(dtype)


def conv_time(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None,
              keep: torch.Tensor | None = None, dtype: torch.dtype | None = None) -> torch.Tensor:
    """nn.Conv1d (odd kernel, "same" zero padding) over the time axis of (B, M, C), as one matrix product.

    Every frame goes through all K taps at once, x (B M, C) @ (C, K O), and each output frame sums its
    neighbours' taps. Same maths as conv1d on the transposed input, without the two layout copies (the
    first conv's input is 1134 channels wide) and with the weight gradient as one product. `keep` (B, M, 1):
    frames where it is 0 contribute nothing, as if zeroed before the convolution. `dtype`: that of the tap
    sums (default: the taps' own, or that of their product with `keep`), so that a bf16 product under autocast
    sums in fp32 with or without a `keep`.
    """
    out_ch, in_ch, k = weight.shape
    pad = k // 2
    batch, frames, _ = x.shape
    # (K O, C): tap j's O output channels, then tap j + 1's (through oneDNN where that applies, else F.linear)
    w_taps = weight.permute(2, 0, 1).reshape(k * out_ch, in_ch).to(x.dtype)
    taps = onednn.linear(x.reshape(batch * frames, in_ch), w_taps)
    taps = taps.reshape(batch, frames, k * out_ch)
    if keep is not None:
        taps = taps * keep
    taps = taps.reshape(batch, frames, k, out_ch)
    dtype = dtype or taps.dtype
    # the other taps are added into `out` in its dtype (an exact widening), not copied to it first
    out = taps[:, :, pad].to(dtype, copy=True) if bias is None else taps[:, :, pad].to(dtype) + bias.to(dtype)
    for j in range(k):  # output frame t adds tap j of input frame t + j - pad (none beyond the ends)
        s = j - pad
        if 0 < s < frames:
            out[:, : frames - s] += taps[:, s:, j]
        elif 0 < -s < frames:
            out[:, -s:] += taps[:, : frames + s, j]
    return out


def lengths_to_padding_mask(lengths: torch.Tensor, max_len: int) -> torch.Tensor:
    """(B, max_len) bool mask, True on padded frames (the key_padding_mask convention)."""
    return torch.arange(max_len, device=lengths.device)[None, :] >= lengths[:, None]


def sample_embedding(mu: torch.Tensor, logvar: torch.Tensor, temperature: float = 1.0,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """Reparameterised draw e = mu + temperature * sigma * eps; temperature 0 gives the mean.

    Temperature scales sigma (larger is more random), unlike the authors' code, which divides by it.
    """
    if temperature == 0:
        return mu
    eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
    return mu + temperature * torch.exp(0.5 * logvar) * eps


class StyleEncoder(nn.Module):
    """Conv stages, positional encoding, one FFT block, masked mean pooling into (mu, logvar) (plus, with
    `linear_skip`, a linear map of the mean input frame added to mu)."""

    def __init__(self, input_dim: int, hidden_dim: int, embedding_dim: int, heads: int,
                 conv_dropout: float, attn_dropout: float, kernel_size: int = 3, linear_skip: bool = False) -> None:
        super().__init__()
        model_dim = 2 * embedding_dim  # mu and log sigma^2 side by side
        pad = kernel_size // 2
        self.embedding_dim = embedding_dim
        self.conv1 = nn.Conv1d(input_dim, hidden_dim, kernel_size, padding=pad)
        self.norm1 = nn.LayerNorm(hidden_dim)
        self.conv2 = nn.Conv1d(hidden_dim, model_dim, kernel_size, padding=pad)
        self.norm2 = nn.LayerNorm(model_dim)
        self.conv_dropout = nn.Dropout(conv_dropout)
        self.attn = nn.MultiheadAttention(model_dim, heads, dropout=attn_dropout, batch_first=True)
        self.attn_dropout = nn.Dropout(attn_dropout)
        self.attn_norm = nn.LayerNorm(model_dim)
        self.ff_conv1 = nn.Conv1d(model_dim, model_dim, kernel_size, padding=pad)
        self.ff_conv2 = nn.Conv1d(model_dim, model_dim, kernel_size, padding=pad)
        self.ff_dropout = nn.Dropout(attn_dropout)
        self.ff_norm = nn.LayerNorm(model_dim)
        # linear_skip (not in the paper): mu gains a linear map of the example's mean input frame. The conv,
        # LayerNorm and attention path saturates outside the training styles; a linear path keeps an unseen
        # posture (hands higher than any training style) proportionally further out. Zero at the start.
        self.linear_skip = nn.Linear(input_dim, embedding_dim, bias=False) if linear_skip else None
        if self.linear_skip is not None:
            nn.init.zeros_(self.linear_skip.weight)

    @staticmethod
    def _conv(conv: nn.Conv1d, x: torch.Tensor, keep: torch.Tensor | None, dtype: torch.dtype) -> torch.Tensor:
        """Conv1d over time on (B, M, C) with padded frames zeroed first (they then act as the zero padding)."""
        return conv_time(x, conv.weight, conv.bias, keep, dtype)

    def _self_attention(self, x: torch.Tensor, pad_mask: torch.Tensor | None) -> torch.Tensor:
        """Multi-head self-attention with nn.MultiheadAttention's parameters, through the fused SDPA kernel.

        The fused kernel keeps memory linear in the length (a 20,000-frame example needs no M x M matrix).
        """
        batch, frames, dim = x.shape
        heads = self.attn.num_heads
        q, k, v = F.linear(x, self.attn.in_proj_weight, self.attn.in_proj_bias).chunk(3, dim=-1)
        q, k, v = (t.reshape(batch, frames, heads, dim // heads).transpose(1, 2) for t in (q, k, v))
        mask = None if pad_mask is None else (~pad_mask)[:, None, None, :]
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask,
                                             dropout_p=self.attn.dropout if self.training else 0.0)
        return self.attn.out_proj(out.transpose(1, 2).reshape(batch, frames, dim))

    def forward(self, anim: torch.Tensor, lengths: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Encode normalised style frames (B, M, C) with valid lengths (B,) into mu, logvar (B, D_e)."""
        batch, frames, _ = anim.shape
        if lengths is None:
            lengths = torch.full((batch,), frames, dtype=torch.long, device=anim.device)
        pad_mask = lengths_to_padding_mask(lengths, frames)
        # torch.export (ONNX, pipeline.commands.export_onnx) cannot branch on data: it always keeps the mask.
        # Without padding (training draws one example length per batch; generation of equal-length examples)
        # every keep factor would be 1: skipping those products gives the same bits, without a pass over
        # (B, M, 3 x 512) taps per convolution (a fifth of encoding 64 examples of 600 frames).
        masked = torch.compiler.is_exporting() or bool(pad_mask.any())
        keep = (~pad_mask)[..., None].to(anim.dtype) if masked else None
        dtype = anim.dtype  # keep's: the products with it set the dtypes downstream

        def kept(t: torch.Tensor) -> torch.Tensor:  # t * keep, or t in the dtype that product would have
            return t.to(torch.promote_types(t.dtype, dtype)) if keep is None else t * keep

        x = self.conv_dropout(self.norm1(F.relu(self._conv(self.conv1, anim, keep, dtype))))
        x = self.conv_dropout(self.norm2(F.relu(self._conv(self.conv2, x, keep, dtype))))
        x = kept(x + positional_encoding(frames, x.shape[-1], x.device, x.dtype))

        attn = self._self_attention(x, pad_mask if masked else None)
        x = kept(self.attn_norm(self.attn_dropout(attn) + x))
        ff = self._conv(self.ff_conv2, F.relu(self._conv(self.ff_conv1, x, keep, dtype)), keep, dtype)
        x = kept(self.ff_norm(self.ff_dropout(ff) + x))

        pooled = x.sum(dim=1) / lengths[:, None].to(x.dtype)
        mu = pooled[:, : self.embedding_dim]
        if self.linear_skip is not None:
            mu = mu + self.linear_skip(kept(anim).sum(dim=1) / lengths[:, None].to(anim.dtype))
        return mu, pooled[:, self.embedding_dim:]
