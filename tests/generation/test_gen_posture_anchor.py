"""`model.generator.posture_anchor`: the decoder runs on poses less the example's mean posture, in training
(ZeroEGGS.forward, plain and folded unroll) and in generation (Generator, FusedDecoder), and only that."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.generation.generator import Generator
from pipeline.model.zeggs import build_model

from tests.generation.conftest import TINY, anchored_generator

JOINTS = 10


def _model(anchor: bool = True):
    torch.manual_seed(3)
    cfg = {**TINY, "generator": {**TINY["generator"], "posture_anchor": anchor}}
    m = build_model(cfg, n_joints=JOINTS, audio_dim=81).eval()
    with torch.no_grad():
        for p in m.parameters():  # zero-initialised layers would hide what the anchor changes
            p.add_(0.1 * torch.randn_like(p))
        m.anim_input_mean.normal_()
        m.anim_input_std.uniform_(0.5, 2.0)
        m.anim_output_mean.copy_(m.anim_input_mean[: m.layout.output_dim])
        m.anim_output_std.uniform_(0.1, 1.0)
    return m


def _inputs(m, batch: int = 2, frames: int = 40, example: int = 50):
    g = torch.Generator().manual_seed(7)
    rot = torch.nn.functional.normalize(torch.tensor([[1.0, 0.0, 0.3, 0.0]]).repeat(batch, 1), dim=-1)
    return dict(audio=torch.randn(batch, frames, 81, generator=g),
                style_anim=3.0 * torch.randn(batch, example, m.layout.input_dim, generator=g) + 2.0,
                first_pose=torch.randn(batch, m.layout.output_dim, generator=g),
                root_pos=torch.zeros(batch, 3), root_rot=rot, gaze_target=torch.tensor([[0.0, 0.0, 100.0]] * batch))


def test_offset_is_the_examples_mean_posture_less_the_training_mean() -> None:
    m = _model()
    x = _inputs(m)["style_anim"]
    lengths = torch.tensor([50, 20])
    off = m.posture_offset(x, lengths)
    lay, mean = m.layout, m.anim_output_mean
    for b, n in enumerate(lengths.tolist()):
        want = x[b, :n, : lay.output_dim].double().mean(0) - mean.double()
        for block in (lay.lpos, lay.ltxy):
            np.testing.assert_allclose(off[b, block].numpy(), want[block].numpy(), rtol=1e-5, atol=1e-5)
    posture = torch.zeros(lay.output_dim, dtype=torch.bool)
    posture[lay.lpos] = posture[lay.ltxy] = True
    assert torch.all(off[:, ~posture] == 0)  # root and velocities are not anchored
    assert torch.all(off[:, posture] != 0)
    # padding frames beyond a length do not count
    padded = x.clone()
    padded[1, 20:] = 1e6
    torch.testing.assert_close(m.posture_offset(padded, lengths), off)


@pytest.mark.parametrize("folded", [False, True])
def test_anchored_model_is_the_plain_model_shifted_by_the_offset(folded) -> None:
    anchored, plain = _model(True), _model(False)
    plain.load_state_dict(anchored.state_dict())
    anchored.folded = plain.folded = folded
    x = _inputs(anchored)
    with torch.no_grad():
        out = anchored(**x, temperature=0.0)
        off = anchored.posture_offset(x["style_anim"])
        ref = plain(**{**x, "first_pose": x["first_pose"] - off}, temperature=0.0)
    assert anchored.fold_pays(2, 40) or not folded
    torch.testing.assert_close(out["pose"], ref["pose"] + off[:, None], rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(out["pose"][:, 0], x["first_pose"], rtol=1e-6, atol=1e-5)
    torch.testing.assert_close(out["root_pos"], ref["root_pos"])
    # the offset changes what the decoder sees: the anchored take differs from the unanchored one
    with torch.no_grad():
        assert not torch.allclose(plain(**x, temperature=0.0)["pose"], out["pose"], atol=1e-3)


def _generator(tmp_path, ws, anchor: bool) -> Generator:
    return anchored_generator(tmp_path / "m", ws, anchor, first_pose="mean")


def test_generation_adds_the_examples_offset_as_training_does(tmp_path, ws) -> None:
    gen = _generator(tmp_path, ws, True)
    assert gen.model.posture_anchor
    [res] = gen.generate(ws.talk, str(ws.happy), seed=5, temperature=0.0)
    ex = gen.example(ws.happy)
    style = torch.as_tensor(ex.anim, dtype=torch.float32)[None]
    speech = torch.as_tensor(gen.speech(ws.talk))[None]
    pose0 = gen.model.anim_output_mean[None].clone()
    gaze = torch.tensor([[0.0, 0.0, float(gen.cfg.features.gaze_distance)]])
    with torch.no_grad():
        ref = gen.model(speech, style, pose0, torch.zeros(1, 3), torch.tensor([[1.0, 0, 0, 0]]), gaze, temperature=0.0)
    np.testing.assert_allclose(res.pose, ref["pose"][0].numpy(), rtol=1e-4, atol=2e-3)
    np.testing.assert_allclose(res.pose[0], pose0[0].numpy(), rtol=1e-6, atol=1e-5)


def test_blended_styles_blend_their_offsets(tmp_path, ws) -> None:
    gen = _generator(tmp_path, ws, True)
    happy, sad = gen.posterior(str(ws.happy)), gen.posterior(str(ws.sad))
    np.testing.assert_allclose(gen.offset_track([happy, sad], 180, [3, 1]),
                               0.75 * happy.offset + 0.25 * sad.offset, rtol=1e-5, atol=1e-5)
    track = gen.offset_track([happy, sad], 180, transitions=[0, 1.5], blend_seconds=0.5)
    assert track.shape == (180, gen.model.layout.output_dim)
    np.testing.assert_allclose(track[0], happy.offset, atol=1e-6)
    np.testing.assert_allclose(track[-1], sad.offset, atol=1e-6)
    # a style given by label or embedding has no example: offset 0
    emb = gen.posterior(np.zeros(gen.model.style_dim))
    np.testing.assert_allclose(gen.offset_track([emb], 180), 0.0)


def test_models_without_the_anchor_have_no_offset(tmp_path, ws) -> None:
    gen = _generator(tmp_path, ws, False)
    assert gen.posterior(str(ws.happy)).offset is None
    assert gen.offset_track([gen.posterior(str(ws.happy))], 180) is None


def test_label_table_carries_each_labels_mean_offset(tmp_path, ws) -> None:
    from pipeline.generation.style import build_label_table, clip_windows, load_labels

    gen = _generator(tmp_path, ws, True)
    table = build_label_table(gen.model, ws.anim, ws.clips, window=150)
    windows, labels = clip_windows(ws.anim, ws.clips, 150)
    happy = [w for w, name in zip(windows, labels) if name == "Happy"]
    with torch.no_grad():
        want = gen.model.posture_offset(torch.as_tensor(np.stack(happy))).numpy().mean(0)
    k = table.labels.index("Happy")
    np.testing.assert_allclose(table.offset[k], want, rtol=1e-5, atol=1e-5)
    table.save(tmp_path / "labels.npz")
    back = load_labels(tmp_path / "labels.npz")
    np.testing.assert_array_equal(back.offset, table.offset)
    np.testing.assert_array_equal(back.posterior("Happy").offset, table.offset[k])
    # a table of a model without the anchor (as every table written before it) has none
    old = load_labels(ws.labels)
    assert old.offset is None and old.posterior("Happy").offset is None
