"""ONNX export (pipeline.commands.export_onnx): a whole clip run through onnxruntime (speech encoder, style encoder, the
decoder's initial state and one step per frame) matches the torch model to 1e-4 in fp32; the sidecar describes
the features, the layout, the skeleton and the normalisation."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from pipeline import audio as audio_mod
from pipeline.generation.style import load_example
from pipeline.model.character import yaw_of

ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

TOL = 1e-4
# exporting four graphs through torch.export + onnxscript takes 10-40 s on this machine kind
slow = pytest.mark.slow


@pytest.fixture(scope="module")
def anchored(ws, tmp_path_factory):
    """The tiny model with `posture_anchor` (the default pipeline's setting), so one export covers the offset."""
    from tests.generation.conftest import anchored_generator

    return anchored_generator(tmp_path_factory.mktemp("anchored_onnx"), ws)


@pytest.fixture(scope="module")
def exported(anchored, tmp_path_factory):
    from pipeline.commands.export_onnx import main

    out = tmp_path_factory.mktemp("onnx") / "export"
    main([f"checkpoint={anchored.checkpoint}", f"out={out}", "opset=18"])
    return out


def _session(folder, name):
    return ort.InferenceSession(str(folder / f"{name}.onnx"), providers=["CPUExecutionProvider"])


@slow
def test_sidecar_and_graphs(exported, ws):
    import onnx

    meta = json.loads((exported / "zeroeggs.json").read_text())
    assert sorted(p.name for p in exported.iterdir()) == ["decoder_init.onnx", "decoder_step.onnx",
                                                          "speech_encoder.onnx", "style_encoder.onnx", "zeroeggs.json"]
    for name, g in meta["graphs"].items():
        model = onnx.load(str(exported / g["file"]))
        assert max(op.version for op in model.opset_import if op.domain in ("", "ai.onnx")) >= 17
        assert [i.name for i in model.graph.input] == g["inputs"], name
        assert [o.name for o in model.graph.output] == g["outputs"], name
    assert meta["skeleton"]["names"][0] == "Hips" and len(meta["skeleton"]["parents"]) == 10
    assert meta["audio_features"]["sample_rate"] == 16000 and meta["audio_features"]["n_mels"] == 80
    assert meta["speech_encoder"]["context_frames"] == 15
    np.testing.assert_allclose(meta["normalisation"]["anim_input_mean"], ws.model.anim_input_mean.numpy(), atol=1e-6)
    blocks = meta["pose_layout"]["blocks"]
    assert blocks["root_vel"] == [0, 3] and max(b[1] for b in blocks.values()) == meta["pose_layout"]["input_dim"]


@slow
def test_whole_clip_through_onnxruntime_matches_torch(exported, anchored, ws, gen):
    """The runtime's loop as the sidecar describes it: the decoder works relative to the style encoder's
    `posture_offset` (first pose less it in, the offset added back to every pose), as the torch model does."""
    model = anchored.model
    meta = json.loads((exported / "zeroeggs.json").read_text())
    assert meta["model"]["posture_anchor"] is True
    feats = audio_mod.file_features(ws.talk, gen.cfg.audio, fps=60.0)[None]          # (1, 180, 81)
    ex = load_example(ws.happy, gen.skeleton, gen.cfg.features, 60.0, 128)
    style_anim = ex.anim[None].astype(np.float32)
    with torch.no_grad():
        speech_t = model.encode_speech(torch.from_numpy(feats))
        mu_t, logvar_t = model.encode_style(torch.from_numpy(style_anim))
        offset_t = model.posture_offset(torch.from_numpy(style_anim))
        first = torch.from_numpy(ex.anim[:1, : model.layout.output_dim].copy())
        rpos0, rrot0 = torch.zeros(1, 3), torch.tensor([[1.0, 0.0, 0.0, 0.0]])
        gaze = torch.tensor([[0.0, 0.0, 100.0]])
        ref = model.unroll(speech_t, mu_t, first - offset_t, rpos0, rrot0, gaze)
    ref_pose = ref["pose"].numpy() + offset_t.numpy()[:, None]

    speech = _session(exported, "speech_encoder").run(None, {"audio_features": feats})[0]
    assert np.abs(speech - speech_t.numpy()).max() <= TOL
    mu, logvar, offset = _session(exported, "style_encoder").run(None, {"style_anim": style_anim})
    assert np.abs(mu - mu_t.numpy()).max() <= TOL and np.abs(logvar - logvar_t.numpy()).max() <= TOL
    assert np.abs(offset_t.numpy()).max() > 1.0 and np.abs(offset - offset_t.numpy()).max() <= TOL

    yaw = yaw_of(rrot0).numpy().astype(np.float32)
    pose, rpos, gz = first.numpy() - offset, rpos0.numpy(), gaze.numpy()
    state = _session(exported, "decoder_init").run(None, {"first_pose": pose, "root_pos": rpos, "yaw": yaw,
                                                          "gaze_target": gz, "style": mu})[0]
    step = _session(exported, "decoder_step")
    poses, rposes, yaws = [pose], [rpos], [yaw]
    for t in range(1, feats.shape[1]):
        pose, rpos, yaw, state = step.run(None, {"pose": pose, "root_pos": rpos, "yaw": yaw, "gaze_target": gz,
                                                 "speech": speech[:, t], "style": mu, "state": state})
        poses.append(pose)
        rposes.append(rpos)
        yaws.append(yaw)
    poses = np.stack(poses, 1) + offset[:, None]
    assert poses.shape == ref_pose.shape
    err = {"pose": np.abs(poses - ref_pose).max(),
           "root_pos": np.abs(np.stack(rposes, 1) - ref["root_pos"].numpy()).max(),
           "yaw": np.abs(np.stack(yaws, 1) - yaw_of(ref["root_rot"]).numpy()).max()}
    assert max(err.values()) <= TOL, err
    assert np.abs(np.diff(poses, axis=1)).max() > 1e-2  # the clip moves: the comparison is not vacuous


def test_models_without_the_anchor_export_a_zero_offset(ws):
    """The style encoder graph's module (what the export traces) gives a zero offset for a model without the
    anchor (whose raw example mean is not zero), and the model's own posterior beside it."""
    from pipeline.commands.export_onnx import StyleEncoderGraph

    style_anim = torch.randn(2, 64, ws.model.layout.input_dim)
    with torch.no_grad():
        mu, logvar, offset = StyleEncoderGraph(ws.model)(style_anim)
        want_mu, want_logvar = ws.model.encode_style(style_anim)
        raw = ws.model.posture_offset(style_anim)
    assert not ws.model.posture_anchor and raw.abs().max() > 0.1 and offset.shape == raw.shape
    assert torch.all(offset == 0) and torch.equal(mu, want_mu) and torch.equal(logvar, want_logvar)


@pytest.mark.parametrize("args,match", [([], "no output folder"), (["opset=16"], "opset must be 17"),
                                        (["bogus=1"], "bogus")])
def test_export_errors_are_one_line_and_leave_nothing(ws, tmp_path, capsys, args, match):
    from pipeline.commands.export_onnx import main

    out = tmp_path / "export"
    extra = [] if args == [] else [f"out={out}"]
    with pytest.raises(SystemExit) as exc:
        main([f"checkpoint={ws.checkpoint}", *extra, *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and match in err[0]
    assert not list(tmp_path.iterdir())
