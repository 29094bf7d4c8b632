"""Where the style encoder's gaze block is zeroed (model.style.gaze_zero): after normalisation (ours) or
before it (the authors', docs/features.md), checked on hand-set statistics."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.errors import UserError
from pipeline.model.zeggs import build_model

N_JOINTS = 2
SMALL = {"speech": {"hidden_dim": 4, "output_dim": 4, "kernel_size": 3, "dropout": 0.0},
         "style": {"hidden_dim": 8, "embedding_dim": 2, "heads": 1, "conv_dropout": 0.0, "attn_dropout": 0.0},
         "generator": {"hidden_dim": 8, "layers": 1, "init_hidden_dim": 8}}


def _model(gaze_zero: str | None):
    style = dict(SMALL["style"]) if gaze_zero is None else {**SMALL["style"], "gaze_zero": gaze_zero}
    model = build_model({**SMALL, "style": style}, n_joints=N_JOINTS, audio_dim=3).eval()
    d_in = model.layout.input_dim
    mean = np.full(d_in, 1.0, np.float32)
    std = np.full(d_in, 2.0)
    mean[model.layout.gaze] = [10.0, 0.0, 100.0]  # a target ~1 m ahead, as in the released statistics
    std[model.layout.gaze] = 50.0
    model.set_stats({"anim_input_mean": mean, "anim_input_std": std,
                     "anim_output_mean": np.zeros(model.layout.output_dim, np.float32),
                     "anim_output_std": np.ones(model.layout.output_dim, np.float32),
                     "audio_input_mean": np.zeros(3, np.float32), "audio_input_std": np.ones(3)})
    return model


def _encoder_input(model, anim: torch.Tensor) -> torch.Tensor:
    seen = []
    handle = model.style_encoder.register_forward_pre_hook(lambda mod, args: seen.append(args[0].clone()))
    try:
        model.encode_style(anim)
    finally:
        handle.remove()
    return seen[0]


@pytest.mark.parametrize("mode, gaze", [("normalised", [0.0, 0.0, 0.0]), ("raw", [-0.2, 0.0, -2.0]),
                                        (None, [0.0, 0.0, 0.0])])
def test_gaze_block_the_style_encoder_sees(mode, gaze):
    model = _model(mode)
    anim = torch.full((1, 5, model.layout.input_dim), 7.0)
    anim[..., model.layout.gaze] = torch.tensor([30.0, 0.0, 250.0])  # whatever the clip's gaze, it is not seen
    x = _encoder_input(model, anim)
    # pose dims: (7 - 1) / 2 = 3 either way; gaze: 0 (zeroed after), or (0 - mean) / std (zeroed before)
    assert torch.allclose(x[..., : model.layout.output_dim], torch.full_like(x[..., : model.layout.output_dim], 3.0))
    assert torch.allclose(x[0, :, model.layout.gaze], torch.tensor(gaze).expand(5, 3))


def test_gaze_zero_order_changes_the_embedding_and_bad_mode_is_refused():
    torch.manual_seed(0)
    a = _model("normalised")
    b = _model("raw")
    b.load_state_dict(a.state_dict())
    anim = torch.randn(1, 12, a.layout.input_dim)
    mu_a, _ = a.encode_style(anim)
    mu_b, _ = b.encode_style(anim)
    assert (mu_a - mu_b).abs().max() > 1e-3
    with pytest.raises(UserError, match="gaze_zero"):
        _model("before")
