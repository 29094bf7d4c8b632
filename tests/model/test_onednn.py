"""oneDNN's fp32 products (`pipeline.model.onednn`) compute F.linear and its gradients, and the model trained
through them gets the gradients of the plain MKL products."""
from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from pipeline.model import onednn
from pipeline.model.zeggs import build_model
from pipeline.motion import features
from tests.model.model_takes import SMALL

needs_onednn = pytest.mark.skipif(not onednn.usable(torch.zeros(1)), reason="torch built without oneDNN")


def _grads(fn, *tensors):
    leaves = [t.detach().clone().requires_grad_() for t in tensors]
    out = fn(*leaves)
    out.backward(torch.linspace(-1.0, 1.0, out.numel()).reshape(out.shape))
    return out.detach(), [t.grad for t in leaves]


@needs_onednn
@pytest.mark.parametrize("bias", [True, False])
def test_linear_and_its_gradients_equal_f_linear(bias):
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(3, 70, 130, generator=gen)
    w = torch.randn(90, 130, generator=gen) / 11
    b = torch.randn(90, generator=gen) if bias else None
    args = (x, w) + ((b,) if bias else ())
    with torch.profiler.profile() as prof:
        got, got_grads = _grads(lambda *t: onednn.linear(*t), *args)
    # the output and both gradients came from oneDNN's kernel
    assert [e.count for e in prof.key_averages() if e.key == "mkldnn::_linear_pointwise"] == [3]
    want, want_grads = _grads(lambda *t: F.linear(*t), *args)
    assert got.shape == (3, 70, 90)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    for g, r in zip(got_grads, want_grads):
        torch.testing.assert_close(g, r, rtol=1e-5, atol=1e-4)


@needs_onednn
def test_one_or_two_rows_of_a_small_weight_take_mkl_and_more_rows_onednn():
    gen = torch.Generator().manual_seed(2)
    small, b = torch.randn(1348, 192, generator=gen), torch.randn(1348, generator=gen)
    large = torch.randn(1200, 1024, generator=gen)  # over a million entries: oneDNN at any row count

    def calls(x, w, bias=None):
        with torch.profiler.profile() as prof:
            got = onednn.product(x, w, bias)
        return got, sum(e.count for e in prof.key_averages() if e.key == "mkldnn::_linear_pointwise")

    for rows in (1, 2):
        x = torch.randn(rows, 192, generator=gen)
        got, n = calls(x, small, b)
        assert n == 0 and torch.equal(got, F.linear(x, small, b))  # MKL's own product, bit for bit
        x = torch.randn(rows, 1024, generator=gen)
        got, n = calls(x, large)
        assert n == 1
        torch.testing.assert_close(got, F.linear(x, large), rtol=1e-5, atol=1e-4)
    x = torch.randn(3, 192, generator=gen)
    got, n = calls(x, small, b)
    assert n == 1
    torch.testing.assert_close(got, F.linear(x, small, b), rtol=1e-5, atol=1e-5)


def test_other_dtypes_and_autocast_are_f_linear_itself():
    x, w = torch.randn(5, 7, dtype=torch.float64), torch.randn(3, 7, dtype=torch.float64)
    assert torch.equal(onednn.linear(x, w), F.linear(x, w))
    assert torch.equal(onednn.product(x, w), F.linear(x, w))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        y = onednn.linear(x.float(), w.float())
        assert not onednn.applies(x.float())
    assert y.dtype == torch.bfloat16


@needs_onednn
def test_model_gradients_through_onednn_equal_the_plain_products(monkeypatch):
    torch.manual_seed(0)
    model = build_model(SMALL).eval()
    in_dim = features.input_dim(6)
    gen = torch.Generator().manual_seed(1)
    args = (torch.randn(3, 12, 5, generator=gen), torch.randn(3, 20, in_dim, generator=gen),
            torch.randn(3, in_dim - 3, generator=gen), torch.zeros(3, 3),
            torch.tensor([[1.0, 0, 0, 0]]).expand(3, 4), torch.randn(3, 3, generator=gen))

    def grads():
        model.zero_grad()
        out = model(*args, temperature=0.0)
        (out["pose"].sin().sum() + out["root_pos"].sum()).backward()
        return out["pose"].detach(), {n: p.grad.clone() for n, p in model.named_parameters()}

    with torch.profiler.profile() as prof:
        pose, fast = grads()
    # style convolutions, conditioning, per-frame steps and their gradients, the fold and the pose readout
    assert sum(e.count for e in prof.key_averages() if e.key == "mkldnn::_linear_pointwise") > 50
    monkeypatch.setattr(onednn, "_AVAILABLE", False)  # every product back on torch's own (MKL) kernels
    pose_ref, plain = grads()
    torch.testing.assert_close(pose, pose_ref, rtol=1e-5, atol=1e-5)
    for name, g in plain.items():
        torch.testing.assert_close(fast[name], g, rtol=1e-4, atol=1e-4, msg=name)
