"""Style encoder: any length, masked batching equal to encoding alone, attention equal to torch's MHA,
its convolutions equal to Conv1d, the positional encoding formula, and temperature as a scale on sigma."""
from __future__ import annotations

import math

import torch

import pytest
import torch.nn.functional as F

from pipeline.model import onednn
from pipeline.model.style_encoder import StyleEncoder, conv_time, positional_encoding, sample_embedding


def _encoder(seed: int = 0) -> StyleEncoder:
    torch.manual_seed(seed)
    return StyleEncoder(12, 16, 4, heads=2, conv_dropout=0.2, attn_dropout=0.1).eval()


def test_padded_batch_equals_each_example_alone():
    enc = _encoder()
    g = torch.Generator().manual_seed(1)
    lengths = [37, 64, 5]
    examples = [torch.randn(n, 12, generator=g) for n in lengths]
    batch = torch.zeros(3, 64, 12)
    for i, ex in enumerate(examples):
        batch[i, : len(ex)] = ex
    batch[0, 37:] = 100.0  # garbage in the padding must not leak into the result
    with torch.no_grad():
        mu, logvar = enc(batch, torch.tensor(lengths))
        for i, ex in enumerate(examples):
            mu_i, logvar_i = enc(ex[None])
            assert torch.allclose(mu[i], mu_i[0], atol=1e-5)
            assert torch.allclose(logvar[i], logvar_i[0], atol=1e-5)


def test_attention_matches_torch_multihead_attention():
    enc = _encoder(2)
    x = torch.randn(3, 20, 8)
    pad = torch.zeros(3, 20, dtype=torch.bool)
    pad[1, 13:] = True
    with torch.no_grad():
        for mask in (None, pad):
            ours = enc._self_attention(x, mask)
            ref, _ = enc.attn(x, x, x, key_padding_mask=mask, need_weights=False)
            valid = ~pad if mask is not None else torch.ones_like(pad)
            assert torch.allclose(ours[valid], ref[valid], atol=1e-5)


def test_examples_longer_than_any_fixed_table():
    enc = _encoder(3)
    with torch.no_grad():
        mu, logvar = enc(torch.randn(1, 20_500, 12))  # the authors' table stops at 20,000 frames
    assert mu.shape == (1, 4) and torch.isfinite(mu).all() and torch.isfinite(logvar).all()


def test_positional_encoding_formula():
    pe = positional_encoding(30_001, 8)
    t, i = 30_000, 2
    w = 1.0 / 10000 ** (2 * i / 8)
    assert math.isclose(pe[t, 2 * i].item(), math.sin(t * w), abs_tol=2e-3)
    assert math.isclose(pe[t, 2 * i + 1].item(), math.cos(t * w), abs_tol=2e-3)
    assert torch.allclose(pe[:, 0], torch.sin(torch.arange(30_001.0)))


def test_temperature_scales_sigma():
    mu = torch.full((20_000, 3), 2.0)
    logvar = torch.log(torch.tensor([0.25, 1.0, 4.0]))[None].expand(20_000, 3)
    assert torch.equal(sample_embedding(mu, logvar, 0.0), mu)
    for temp in (0.5, 1.0, 2.0):
        e = sample_embedding(mu, logvar, temp, torch.Generator().manual_seed(4))
        std = (e - mu).std(0)
        expected = temp * torch.tensor([0.5, 1.0, 2.0])
        assert torch.allclose(std, expected, rtol=0.03)
    a = sample_embedding(mu, logvar, 1.0, torch.Generator().manual_seed(5))
    b = sample_embedding(mu, logvar, 1.0, torch.Generator().manual_seed(5))
    assert torch.equal(a, b)


def test_linear_skip_moves_mu_in_proportion_to_the_mean_frame_and_keeps_padding_out():
    torch.manual_seed(3)
    enc = StyleEncoder(12, 16, 4, heads=2, conv_dropout=0.0, attn_dropout=0.0, linear_skip=True).eval()
    x = torch.randn(1, 30, 12)
    with torch.no_grad():
        base, logvar0 = enc(x)  # zero-initialised: the skip adds nothing yet
        torch.manual_seed(4)
        plain = StyleEncoder(12, 16, 4, heads=2, conv_dropout=0.0, attn_dropout=0.0).eval()
        enc.linear_skip.weight.normal_()
        mu, logvar = enc(x)
        assert torch.allclose(mu - base, x.mean(dim=1) @ enc.linear_skip.weight.t(), atol=1e-5)
        assert torch.equal(logvar, logvar0)
        padded = torch.cat([x, torch.full((1, 10, 12), 50.0)], dim=1)
        assert torch.allclose(enc(padded, torch.tensor([30]))[0], mu, atol=1e-5)
    assert not hasattr(plain, "linear_skip") or plain.linear_skip is None
@pytest.mark.parametrize("kernel", [1, 3, 5])
@pytest.mark.parametrize("frames", [1, 2, 17])
def test_conv_time_is_conv1d_on_the_masked_input_with_its_gradients(kernel, frames):
    g = torch.Generator().manual_seed(kernel * 100 + frames)
    x = torch.randn(3, frames, 11, generator=g, dtype=torch.float64, requires_grad=True)
    w = torch.randn(7, 11, kernel, generator=g, dtype=torch.float64, requires_grad=True)
    b = torch.randn(7, generator=g, dtype=torch.float64, requires_grad=True)
    keep = (torch.rand(3, frames, 1, generator=g) > 0.3).double()
    ref = F.conv1d((x * keep).transpose(1, 2), w, b, padding=kernel // 2).transpose(1, 2)
    got = conv_time(x, w, b, keep)
    weight = torch.randn(ref.shape, generator=g, dtype=torch.float64)
    grads_ref = torch.autograd.grad((ref * weight).sum(), (x, w, b))
    grads_got = torch.autograd.grad((got * weight).sum(), (x, w, b))
    assert torch.allclose(got, ref, atol=1e-12)
    for a, c in zip(grads_got, grads_ref):
        assert torch.allclose(a, c, atol=1e-12)
    assert torch.allclose(conv_time(x, w, None), F.conv1d(x.transpose(1, 2), w, padding=kernel // 2).transpose(1, 2),
                          atol=1e-12)


@pytest.mark.parametrize("autocast", [False, True])
def test_unpadded_batch_skips_the_mask_with_the_same_bits(monkeypatch, autocast):
    # Without padding the encoder leaves out its keep products (all ones); under bf16 autocast the convolutions'
    # taps must still be summed in fp32, as the products with the fp32 mask did. Forward and gradients, in
    # training mode (dropout drawn from the same seed), against the masked path forced on.
    torch.manual_seed(2)
    enc = StyleEncoder(12, 16, 4, heads=2, conv_dropout=0.2, attn_dropout=0.1, linear_skip=True).train()
    torch.nn.init.normal_(enc.linear_skip.weight)
    x = torch.randn(3, 20, 12)

    def run() -> list[torch.Tensor]:
        xx = x.clone().requires_grad_(True)
        torch.manual_seed(7)
        with torch.autocast("cpu", torch.bfloat16, enabled=autocast):
            mu, logvar = enc(xx)
        (mu.sum() + logvar.square().sum()).backward()
        out = [mu.detach(), logvar.detach(), xx.grad] + [p.grad.clone() for p in enc.parameters()]
        enc.zero_grad()
        return out

    # the export path always keeps the mask; its products stay on the kernels of the run before (an export
    # itself takes torch's own, pipeline.model.onednn)
    monkeypatch.setattr(onednn, "_tracing", lambda: False)
    fast = run()
    monkeypatch.setattr(torch.compiler, "is_exporting", lambda: True)
    masked = run()
    assert fast[0].dtype == masked[0].dtype == torch.float32
    assert all(torch.equal(a, b) for a, b in zip(fast, masked))
