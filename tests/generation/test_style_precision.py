"""The style encoder's precision at generation: bf16 for bf16/int8 generation where the CPU has bf16 dot products,
fp32 otherwise and always at fp32 generation."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.generation import style as style_mod
from pipeline.generation.style import encode_examples, native_bf16


def _examples(gen, ws):
    return [gen.example(ws.happy).anim, gen.example(ws.sad).anim]


def test_fp32_generation_and_cpus_without_bf16_encode_in_fp32(gen, ws, monkeypatch):
    anims = _examples(gen, ws)
    ref_mu, ref_lv = encode_examples(gen.model, anims)
    mu, lv = encode_examples(gen.model, anims, precision="fp32")
    np.testing.assert_array_equal(mu, ref_mu)
    monkeypatch.setattr(style_mod, "native_bf16", lambda: False)
    for precision in ("bf16", "int8"):
        mu, lv = encode_examples(gen.model, anims, precision=precision)
        np.testing.assert_array_equal(mu, ref_mu)
        np.testing.assert_array_equal(lv, ref_lv)


@pytest.mark.skipif(not native_bf16(), reason="this CPU has no bf16 dot products (AVX512-BF16 or AMX)")
def test_reduced_precision_generation_encodes_in_bf16_where_the_cpu_has_it(ws):
    from pipeline.generation.generator import Generator, generate_options

    fp32 = Generator(None, generate_options([f"checkpoint={ws.checkpoint}"]))
    anims = _examples(fp32, ws)
    ref, _ = encode_examples(fp32.model, anims)
    for precision in ("bf16", "int8"):
        mu, _ = encode_examples(fp32.model, anims, precision=precision)
        assert not np.array_equal(mu, ref)  # bf16 rounding: another result
        np.testing.assert_allclose(mu, ref, rtol=0, atol=0.02 * np.abs(ref).max())  # measured 0.005 x
        gen = Generator(None, generate_options([f"checkpoint={ws.checkpoint}", f"precision={precision}"]))
        np.testing.assert_array_equal(gen.posterior(str(ws.happy)).mu, mu[0])
