"""Generation from a gesture-latent model: z per seed from its own stream, the style draw unchanged, and
latent_temperature 0 giving the same weights' take without the latent."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.model.zeggs import build_model
from tests.generation.conftest import NAMES, TINY

LATENT = {"dim": 4, "chunk": 16, "hidden": 16}


@pytest.fixture(scope="module")
def latent_checkpoint(ws, tmp_path_factory):
    torch.manual_seed(0)
    model = build_model({**TINY, "gesture_latent": LATENT}, n_joints=len(NAMES), audio_dim=81).eval()
    model.load_state_dict(ws.model.state_dict(), strict=False)
    with torch.no_grad():
        model.gesture_latent.proj.weight.normal_(0.0, 2.0)
    path = tmp_path_factory.mktemp("latent") / "checkpoint.pt"
    blob = torch.load(ws.checkpoint, weights_only=True)
    blob["model"] = model.state_dict()
    blob["model_cfg"] = {**blob["model_cfg"], "gesture_latent": LATENT}
    torch.save(blob, path)
    return path


def _gen(path, *overrides):
    from pipeline.generation.generator import Generator, generate_options

    return Generator(None, generate_options([f"checkpoint={path}", *overrides]))


def test_seeds_draw_new_gestures_for_one_style_draw(ws, latent_checkpoint):
    gen = _gen(latent_checkpoint)
    assert gen.model.gesture_latent is not None
    a, b = gen.generate(ws.talk, str(ws.happy), seed=3, samples=2, temperature=0.0)
    again = gen.generate(ws.talk, str(ws.happy), seed=3, samples=1, temperature=0.0)[0]
    np.testing.assert_allclose(again.pose, a.pose, rtol=0, atol=1e-4)  # batch 1 against 2: last digits move
    np.testing.assert_array_equal(a.embedding, b.embedding)  # temperature 0: one embedding, the mean
    assert np.abs(a.pose - b.pose).max() > 1e-2  # other z, other motion
    # without the latent the same weights give one take for both seeds
    plain = _gen(ws.checkpoint).generate(ws.talk, str(ws.happy), seed=3, samples=2, temperature=0.0)
    np.testing.assert_allclose(plain[1].pose, plain[0].pose, rtol=0, atol=1e-4)


def test_the_style_draw_is_the_plain_models_and_latent_temperature_zero_is_its_take(ws, latent_checkpoint):
    plain = _gen(ws.checkpoint).generate(ws.talk, str(ws.happy), seed=5, samples=2)
    cold = _gen(latent_checkpoint, "latent_temperature=0.0").generate(ws.talk, str(ws.happy), seed=5, samples=2)
    warm = _gen(latent_checkpoint).generate(ws.talk, str(ws.happy), seed=5, samples=2)
    for p, c, w in zip(plain, cold, warm):
        np.testing.assert_array_equal(p.embedding, w.embedding)  # the latent has its own numpy stream
        np.testing.assert_allclose(c.pose, p.pose, rtol=0, atol=1e-5)
        assert np.abs(w.pose - p.pose).max() > 1e-2


def test_streaming_and_onnx_export_refuse_a_latent_model_in_one_line(ws, latent_checkpoint, tmp_path):
    from pipeline.commands.export_onnx import export_graphs
    from pipeline.errors import UserError
    from pipeline.generation.streaming import StreamingGenerator, StyleSchedule

    gen = _gen(latent_checkpoint)
    with pytest.raises(UserError, match="streaming does not draw a gesture latent"):
        StreamingGenerator(gen, StyleSchedule(np.zeros(gen.model.style_dim, np.float32), 0),
                           gen.model.anim_output_mean.numpy(), 16000, 1.0, None, 0.0, None, 1.0)
    with pytest.raises(UserError, match="ONNX export does not include a gesture latent"):
        export_graphs(gen.model, tmp_path, 17)
    assert not list(tmp_path.iterdir())
