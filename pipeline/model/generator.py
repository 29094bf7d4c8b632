"""Gesture generator: the hidden-state initialiser and the recurrent decoder (one autoregressive step).

Per frame the decoder sees x = [normalised previous pose state with gaze, speech embedding, style
embedding] -> Linear -> ELU -> 2-layer GRU over [that, x] -> Linear to the normalised next pose state.
The update-character-state block that closes the loop lives in `pipeline.model.zeggs`.

The GRU keeps nn.GRU's parameters (and state-dict layout) but is stepped by hand: the speech/style part
of every frame's input is projected for the whole sequence in one matrix product before the loop, so each
step multiplies only the pose and hidden parts (same maths as nn.GRU, fewer and larger kernels); the
weights used at every frame get their gradient in one product over all frames (`_Tap`).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from pipeline.model import onednn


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


class _Tap(torch.autograd.Function):
    """Gradient sink of one weight used at every frame: sums the frames' outer products in one matrix product.

    Per-frame weight gradients (B-row products written into a full-size gradient at every frame) are
    memory-bound; collecting (input, output-gradient) pairs and multiplying once is compute-bound.
    """

    @staticmethod
    def forward(ctx, weight: torch.Tensor, store: list) -> torch.Tensor:  # type: ignore[override]
        ctx.store = store
        ctx.dtype = weight.dtype
        return weight.new_zeros(())

    @staticmethod
    def backward(ctx, _: torch.Tensor):  # type: ignore[override]
        xs, gs = zip(*ctx.store)
        ctx.store.clear()
        if onednn.usable(xs[0], gs[0]) and ctx.dtype == torch.float32:
            # (N, sum M) @ (sum M, K) as oneDNN's A B^T: both operands gathered transposed in their cats
            return onednn.product(torch.cat([g.t() for g in gs], 1), torch.cat([x.t() for x in xs], 1)), None
        grad = torch.cat(gs).t().to(ctx.dtype) @ torch.cat(xs).to(ctx.dtype)
        return grad, None


class _DeferredLinear(torch.autograd.Function):
    """x W^T whose weight gradient is left to the weight's _Tap (only the input gradient is computed here)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, weight: torch.Tensor, token: torch.Tensor, store: list,  # type: ignore[override]
                weight_t: torch.Tensor | None) -> torch.Tensor:
        ctx.save_for_backward(x, weight)
        ctx.store, ctx.weight_t = store, weight_t
        if weight_t is not None:
            return onednn.product(x, weight)
        return x.to(weight.dtype) @ weight.t()

    @staticmethod
    def backward(ctx, g: torch.Tensor):  # type: ignore[override]
        x, weight = ctx.saved_tensors
        g = g.to(weight.dtype)
        ctx.store.append((x, g))
        dx = (g @ weight).to(x.dtype) if ctx.weight_t is None else onednn.product(g, ctx.weight_t)
        return dx, None, torch.zeros((), dtype=weight.dtype, device=weight.device), None, None


class StepWeight:
    """A weight multiplied at every frame: plain F.linear without autograd, deferred weight gradient with it."""

    def __init__(self, weight: torch.Tensor) -> None:
        self.weight = weight
        self.deferred = torch.is_grad_enabled() and weight.requires_grad
        # fp32 on the CPU: the products through oneDNN, the input gradient's with W^T laid out once per sequence
        self.onednn = onednn.usable(weight)
        # and W itself laid out once: a sliced weight (the first GRU layer's hidden-input columns) would otherwise
        # be copied by every frame's product (its gradient still comes from `weight`, through the _Tap)
        self.weight_c = weight.detach().contiguous() if self.onednn else weight
        self.weight_t = weight.detach().t().contiguous() if self.deferred and self.onednn else None
        if self.deferred:
            self.store: list = []
            self.token = _Tap.apply(weight, self.store)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """x W^T."""
        if self.deferred:
            return _DeferredLinear.apply(x, self.weight_c, self.token, self.store,
                                         self.weight_t if x.dtype == torch.float32 else None)
        if self.onednn and x.dtype == torch.float32:
            return onednn.product(x, self.weight_c)
        return F.linear(x.to(self.weight.dtype), self.weight)


@dataclass
class Prepared:
    """Per-sequence precomputation: conditioning projections per frame (B, .) and the pose/hidden weight blocks."""

    inp_cond: tuple[torch.Tensor, ...]  # per frame (unbound once: indexing [:, t] in the loop would
    gru_cond: tuple[torch.Tensor, ...]  # make autograd zero-fill a full (B, T, .) gradient every step)
    w_inp_pose: StepWeight
    w_ih0_hp: StepWeight
    w_hh: list[StepWeight]
    w_ih: list[StepWeight]  # layers 1.. (layer 0's input weight is split above)
    w_out: StepWeight
    skip: tuple[torch.Tensor, ...] | None = None  # per-frame style skip into the output (style_skip)


def _gru_cell(gi: torch.Tensor, h: torch.Tensor, w_hh: StepWeight, b_hh: torch.Tensor) -> torch.Tensor:
    """nn.GRU's update: r, z from input+hidden, n = tanh(i_n + r * h_n), h' = (1 - z) n + z h."""
    # Gates in fp32 even under bf16 autocast: the state is carried over hundreds of frames.
    gi, gh = gi.float(), w_hh(h).float() + b_hh
    i_r, i_z, i_n = gi.chunk(3, dim=-1)
    h_r, h_z, h_n = gh.chunk(3, dim=-1)
    r = torch.sigmoid(i_r + h_r)
    z = torch.sigmoid(i_z + h_z)
    n = torch.tanh(i_n + r * h_n)
    return n + z * (h - n)


class RecurrentDecoder(nn.Module):
    """One autoregressive step of the GRU decoder (input Linear + ELU, GRU, output Linear)."""

    def __init__(self, pose_dim: int, speech_dim: int, style_dim: int, output_dim: int,
                 hidden_dim: int, layers: int, zero_init_output: bool = False, style_skip: bool = False) -> None:
        super().__init__()
        cond_dim = pose_dim + speech_dim + style_dim
        self.pose_dim, self.hidden_dim, self.layers, self.style_dim = pose_dim, hidden_dim, layers, style_dim
        self.inp = nn.Linear(cond_dim, hidden_dim)
        self.gru = nn.GRU(cond_dim + hidden_dim, hidden_dim, layers, batch_first=True)
        self.out = nn.Linear(hidden_dim, output_dim)
        # style_skip (not in the paper): a linear path from the style embedding to the output. The GRU's
        # bounded state holds the pose within what training showed; a linear path can move past it.
        self.style_skip = nn.Linear(style_dim, output_dim, bias=False) if style_skip else None
        if style_skip:
            nn.init.zeros_(self.style_skip.weight)
        if zero_init_output:
            # start from the mean pose (normalised output 0) instead of random jitter around it
            nn.init.zeros_(self.out.weight)
            nn.init.zeros_(self.out.bias)

    def prepare(self, cond: torch.Tensor) -> Prepared:
        """Project the conditioning (speech, style) of all frames (B, T, C) at once."""
        p, h = self.pose_dim, self.hidden_dim
        w_ih0 = self.gru.weight_ih_l0  # input order [hidden, pose, speech, style]
        w_inp_pose, w_ih0_hp = self.inp.weight[:, :p], w_ih0[:, : h + p]
        per_frame = [w_inp_pose, w_ih0_hp, self.out.weight]
        per_frame += [getattr(self.gru, f"weight_hh_l{k}") for k in range(self.layers)]
        per_frame += [getattr(self.gru, f"weight_ih_l{k}") for k in range(1, self.layers)]
        if torch.is_autocast_enabled(cond.device.type):
            # cast the per-frame weights once per sequence, not at every frame
            dtype = torch.get_autocast_dtype(cond.device.type)
            per_frame = [w.to(dtype) for w in per_frame]
        w = [StepWeight(x) for x in per_frame]
        n = self.layers
        skip = None if self.style_skip is None else \
            self.style_skip(cond[..., cond.shape[-1] - self.style_dim:]).float().unbind(1)
        return Prepared(inp_cond=onednn.linear(cond, self.inp.weight[:, p:], self.inp.bias).float().unbind(1),
                        gru_cond=onednn.linear(cond, w_ih0[:, h + p:], self.gru.bias_ih_l0).float().unbind(1),
                        w_inp_pose=w[0], w_ih0_hp=w[1], w_out=w[2], w_hh=w[3:3 + n], w_ih=[None, *w[3 + n:]],
                        skip=skip)

    def step_prepared(self, pose: torch.Tensor, prep: Prepared, t: int,
                      state: list[torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """Frame t: normalised pose input (B, pose_dim) and per-layer states -> normalised output, new states."""
        hid = F.elu(prep.w_inp_pose(pose).float() + prep.inp_cond[t])
        gi = prep.w_ih0_hp(torch.cat([hid, pose], dim=-1)).float() + prep.gru_cond[t]
        new = [_gru_cell(gi, state[0], prep.w_hh[0], self.gru.bias_hh_l0)]
        for layer in range(1, self.layers):
            gi = prep.w_ih[layer](new[-1]).float() + getattr(self.gru, f"bias_ih_l{layer}")
            new.append(_gru_cell(gi, state[layer], prep.w_hh[layer], getattr(self.gru, f"bias_hh_l{layer}")))
        out = prep.w_out(new[-1]).float() + self.out.bias
        return (out if prep.skip is None else out + prep.skip[t]), new

    def step(self, pose: torch.Tensor, cond: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One step without precomputation: pose (B, pose_dim), cond (B, C), state (layers, B, H)."""
        out, new = self.step_prepared(pose, self.prepare(cond[:, None]), 0, list(state.unbind(0)))
        return out, torch.stack(new, 0)


class GestureGenerator(nn.Module):
    """Hidden-state initialiser plus recurrent decoder (parameter container; the loop is in ZeroEGGS)."""

    def __init__(self, pose_input_dim: int, pose_output_dim: int, speech_dim: int, style_dim: int,
                 hidden_dim: int, layers: int, init_hidden_dim: int, zero_init_output: bool = False,
                 style_skip: bool = False) -> None:
        super().__init__()
        self.initializer = HiddenStateInitializer(pose_input_dim, style_dim, init_hidden_dim, hidden_dim, layers)
        self.decoder = RecurrentDecoder(pose_input_dim, speech_dim, style_dim, pose_output_dim, hidden_dim, layers,
                                        zero_init_output, style_skip)
