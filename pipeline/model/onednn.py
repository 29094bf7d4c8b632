"""fp32 matrix products through oneDNN on the CPU: `linear(x, w, b)` = x w^T + b, differentiable.

PyTorch multiplies fp32 matrices on the CPU with MKL's sgemm. On AMD EPYC CPUs MKL does not take its
AVX-512 kernels: on the 2-core AVX-512 EPYC of the CI machine kind its sgemm ran the products of training
and generation at 40-70 GFLOP/s a core, where oneDNN's fp32 inner product (`torch.ops.mkldnn._linear_pointwise`,
the kernel torch.compile's CPU backend calls) ran them at 80-160 (`benchmarks/train_step.py`,
`benchmarks/generate.py`; README, "Benchmarks"). Both are IEEE fp32 with fp32 accumulation; only the order
of the sums differs. Everything else (other dtypes, devices, a torch built without oneDNN) goes to F.linear.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

_AVAILABLE = torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_linear_pointwise")


def _tracing() -> bool:
    """Under torch.export / torch.compile / TorchScript tracing, where a graph must keep portable ops (the ONNX
    export of `pipeline.commands.export_onnx` has no translation of oneDNN's op)."""
    return torch.compiler.is_exporting() or torch.compiler.is_compiling() or torch.jit.is_tracing()


def usable(*tensors: torch.Tensor) -> bool:
    """Whether oneDNN's fp32 product applies: fp32 CPU tensors, a torch built with oneDNN, no graph capture."""
    return _AVAILABLE and all(t.dtype == torch.float32 and t.device.type == "cpu" for t in tensors) \
        and not _tracing()


# At one or two rows and a small weight, MKL's product is the faster one: oneDNN's inner product took 56 us against
# MKL's 40 for (2 x 192) @ (192 x 1348), the tiny decoder's per-frame product at batch 2, and 34 against 22 at one
# row; from four rows, or from weights of several million entries (the paper model's 1024 x 7172: 1.4 ms against
# 1.8 at one row), oneDNN is (README, "Benchmarks", twenty-third session).
_FEW_ROWS = 2
_SMALL_WEIGHT = 1 << 20


def _mkl_is_faster(x: torch.Tensor, w: torch.Tensor) -> bool:
    return x.shape[0] <= _FEW_ROWS and w.numel() <= _SMALL_WEIGHT


def product(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor | None = None) -> torch.Tensor:
    """x (M, K) w (N, K)^T + b (N,) in fp32, through oneDNN where `usable` (and faster), without autograd."""
    if usable(x, w) and not _mkl_is_faster(x, w):
        return torch.ops.mkldnn._linear_pointwise(x.contiguous(), w.contiguous(), b, "none", [], "")
    return F.linear(x, w, b)


class _Linear(torch.autograd.Function):
    """x w^T + b on 2-D fp32 tensors with all three products (output, input and weight gradients) in oneDNN."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor | None) -> torch.Tensor:  # type: ignore[override]
        ctx.save_for_backward(x, w)
        ctx.has_bias = b is not None
        return product(x, w, b)

    @staticmethod
    def backward(ctx, g: torch.Tensor):  # type: ignore[override]
        x, w = ctx.saved_tensors
        g = g.contiguous()
        dx = product(g, w.t()) if ctx.needs_input_grad[0] else None
        dw = product(g.t(), x.t()) if ctx.needs_input_grad[1] else None
        db = g.sum(0) if ctx.has_bias and ctx.needs_input_grad[2] else None
        return dx, dw, db


def applies(*tensors: torch.Tensor) -> bool:
    """`usable`, and no CPU autocast is on (under autocast the products are bf16 ones, oneDNN's already)."""
    return usable(*tensors) and not torch.is_autocast_enabled("cpu")


def linear(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor | None = None) -> torch.Tensor:
    """F.linear(x, w, b) for x (..., K), w (N, K): through oneDNN (forward and gradients) where it `applies`,
    else F.linear itself."""
    if not applies(x, w, *(() if b is None else (b,))):
        return F.linear(x, w, b)
    lead = x.shape[:-1]
    return _Linear.apply(x.reshape(-1, x.shape[-1]), w, b).reshape(*lead, w.shape[0])
