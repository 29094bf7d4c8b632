"""The folded training unroll computes what the plain frame loop (`ZeroEGGS.unroll`) computes, with the same
gradients; under bf16 autocast it stays close to fp32."""
from __future__ import annotations

import copy

import pytest
import torch

from pipeline.model.zeggs import build_model
from pipeline.motion import features

from tests.model.model_takes import SMALL


def _model(layers: int, skip: bool, dtype: torch.dtype) -> torch.nn.Module:
    cfg = copy.deepcopy(SMALL)
    cfg["generator"].update(layers=layers, style_skip=skip)
    torch.manual_seed(layers + 2 * skip)
    model = build_model(cfg).to(dtype)
    with torch.no_grad():  # statistics far from 0 / 1 and a non-zero skip, so that every fold term matters
        for name in ("anim_input_mean", "anim_output_mean"):
            getattr(model, name).normal_()
        for name in ("anim_input_std", "anim_output_std"):
            getattr(model, name).uniform_(0.5, 2.0)
        if skip:
            model.generator.decoder.style_skip.weight.normal_(0.0, 0.3)
    return model


def _args(frames: int, dtype: torch.dtype, batch: int = 3):
    g = torch.Generator().manual_seed(frames)
    yaw = torch.randn(batch, generator=g, dtype=dtype)
    rot = torch.stack([torch.cos(yaw / 2), 0 * yaw, torch.sin(yaw / 2), 0 * yaw], -1)
    return (torch.randn(batch, frames, 8, generator=g, dtype=dtype),
            torch.randn(batch, frames, 4, generator=g, dtype=dtype),
            torch.randn(batch, features.output_dim(6), generator=g, dtype=dtype),
            torch.randn(batch, 3, generator=g, dtype=dtype) * 10, rot,
            torch.randn(batch, 3, generator=g, dtype=dtype) * 100)


def _run(fn, model, args):
    model.zero_grad()
    out = fn(*args)
    # a loss that weighs every output element differently, so that any misplaced gradient shows
    loss = sum((v * torch.linspace(-1, 1, v.numel(), dtype=v.dtype).reshape(v.shape)).sum() for v in out.values())
    if loss.requires_grad:  # one frame is the given pose alone
        loss.backward()
    return {k: v.detach() for k, v in out.items()}, {n: p.grad.clone() for n, p in model.named_parameters()
                                                      if p.grad is not None}


@pytest.mark.parametrize("layers,skip", [(1, True), (2, False), (3, True)])
@pytest.mark.parametrize("frames", [1, 2, 3, 25])
def test_folded_unroll_matches_frame_loop_and_its_gradients(layers, skip, frames):
    model = _model(layers, skip, torch.float64)
    args = _args(frames, torch.float64)
    ref, ref_grad = _run(model.unroll, model, args)
    got, got_grad = _run(model.unroll_folded, model, args)
    assert set(got) == set(ref)
    for k in ref:  # the plain loop rounds its gates to fp32: agreement to fp32 precision
        assert torch.allclose(got[k], ref[k], rtol=1e-5, atol=1e-5), k
    assert set(got_grad) == set(ref_grad)
    for name, g in ref_grad.items():
        assert torch.allclose(got_grad[name], g, rtol=1e-5, atol=1e-5 * float(g.abs().max()) + 1e-12), name


def test_forward_uses_the_folded_path_and_the_flag_restores_the_loop():
    model = _model(2, True, torch.float32).eval()
    in_dim = features.input_dim(6)
    g = torch.Generator().manual_seed(1)
    args = (torch.randn(2, 30, 5, generator=g), torch.randn(2, 40, in_dim, generator=g),
            torch.randn(2, in_dim - 3, generator=g), torch.zeros(2, 3), torch.tensor([[1.0, 0, 0, 0]]).expand(2, 4),
            torch.randn(2, 3, generator=g) * 100)
    with torch.no_grad():
        folded = model(*args, temperature=0.0)
        model.folded = False
        plain = model(*args, temperature=0.0)
    assert not torch.equal(folded["pose"], plain["pose"])  # two computations...
    assert torch.allclose(folded["pose"], plain["pose"], rtol=1e-4, atol=1e-4)  # ...of the same thing


def test_folded_unroll_under_bf16_autocast_stays_close_to_fp32():
    model = _model(2, True, torch.float32)
    args = _args(40, torch.float32)
    ref, _ = _run(model.unroll_folded, model, args)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        got = {k: v.detach() for k, v in model.unroll_folded(*args).items()}
    assert all(v.dtype == torch.float32 for v in got.values())
    scale = ref["pose"].std()
    assert float((got["pose"] - ref["pose"]).abs().mean() / scale) < 0.02
    assert float((got["root_pos"] - ref["root_pos"]).abs().max()) < 0.05 * float(ref["root_pos"].abs().max())


def test_forward_takes_the_plain_loop_where_folding_costs_more_flops():
    model = _model(2, True, torch.float32).eval()  # H = 16, Y = 96: folding pays from B (T - 1) > 19.2
    assert model.fold_pays(2, 30) and model.fold_pays(1, 21) and not model.fold_pays(1, 20)
    assert not model.fold_pays(4, 1)
    in_dim = features.input_dim(6)
    g = torch.Generator().manual_seed(2)
    args = (torch.randn(1, 12, 5, generator=g), torch.randn(1, 20, in_dim, generator=g),
            torch.randn(1, in_dim - 3, generator=g), torch.zeros(1, 3), torch.tensor([[1.0, 0, 0, 0]]),
            torch.randn(1, 3, generator=g) * 100)
    with torch.no_grad():
        short = model(*args, temperature=0.0)
        model.folded = False
        plain = model(*args, temperature=0.0)
    assert torch.equal(short["pose"], plain["pose"])  # the very same computation
