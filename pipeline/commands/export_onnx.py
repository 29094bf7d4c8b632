"""ONNX export for game engines and other runtimes (docs/streaming.md, "Engine export").

    python -m pipeline.commands.export_onnx checkpoint=models/all/checkpoint.pt out=export/ [opset=18]

Writes four graphs, each taking and giving raw (unnormalised) features, the normalisation being inside:

- speech_encoder.onnx: audio_features (B, T, 81) -> speech (B, T, D_s)
- style_encoder.onnx:  style_anim (B, M, 15J+9) -> mu, logvar (B, D_e), posture_offset (B, Y)
- decoder_init.onnx:   first_pose (B, Y), root_pos (B, 3), yaw (B,), gaze_target (B, 3), style (B, D_e) -> state
- decoder_step.onnx:   pose, root_pos, yaw, gaze_target, speech (B, D_s), style, state (L, B, H)
                       -> next pose, root_pos, yaw, state (one frame of `ZeroEGGS.unroll`)

and zeroeggs.json beside them: the audio feature recipe, the pose layout, the skeleton, the normalisation
statistics, the graphs' inputs and outputs, and the speech encoder's context (its lookahead).
"""
from __future__ import annotations

import contextlib
import io
import json
import logging
import sys
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from omegaconf import OmegaConf
from torch import nn

from pipeline.cli import entry_point
from pipeline.config import apply_overrides
from pipeline.locations import CONF_DIR
from pipeline.errors import UserError
from pipeline.generation.checkpoint import Loaded, load_checkpoint
from pipeline.generation.decoder import speech_context
from pipeline.io import atomic_dir
from pipeline.model.character import advance_root, rotate_yaw
from pipeline.model.zeggs import STAT_KEYS, ZeroEGGS
from pipeline.motion.features import block_slices

log = logging.getLogger(__name__)

SIDECAR = "zeroeggs.json"
EXPORT_CONF = CONF_DIR / "stream" / "default.yaml"


class SpeechEncoderGraph(nn.Module):
    """Raw audio features -> speech embeddings."""

    def __init__(self, model: ZeroEGGS) -> None:
        super().__init__()
        self.model = model

    def forward(self, audio_features: torch.Tensor) -> torch.Tensor:
        return self.model.encode_speech(audio_features)


class StyleEncoderGraph(nn.Module):
    """Raw style example frames -> posterior mu, logvar and the posture offset (zero unless posture_anchor)."""

    def __init__(self, model: ZeroEGGS) -> None:
        super().__init__()
        self.model = model

    def forward(self, style_anim: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        mu, logvar = self.model.encode_style(style_anim)
        if self.model.posture_anchor:
            offset = self.model.posture_offset(style_anim)
        else:
            offset = style_anim[:, 0, : self.model.layout.output_dim] * 0.0
        return mu, logvar, offset


def _pose_input(model: ZeroEGGS, pose: torch.Tensor, root_pos: torch.Tensor, yaw: torch.Tensor,
                gaze_target: torch.Tensor) -> torch.Tensor:
    """The decoder's normalised input: raw pose y with the gaze target in the root's space (as in `unroll`)."""
    gaze = rotate_yaw(torch.cos(yaw), -torch.sin(yaw), gaze_target - root_pos)
    return model.normalize_input(torch.cat([pose, gaze], dim=-1))


class DecoderInitGraph(nn.Module):
    """First pose and style -> the GRU state (layers, B, H), as at the start of `ZeroEGGS.unroll`."""

    def __init__(self, model: ZeroEGGS) -> None:
        super().__init__()
        self.model = model

    def forward(self, first_pose, root_pos, yaw, gaze_target, style):
        return self.model.generator.initializer(_pose_input(self.model, first_pose, root_pos, yaw, gaze_target), style)


class DecoderStepGraph(nn.Module):
    """One frame of `ZeroEGGS.unroll`: the previous frame's pose, root and state -> this frame's."""

    def __init__(self, model: ZeroEGGS) -> None:
        super().__init__()
        self.model = model

    def forward(self, pose, root_pos, yaw, gaze_target, speech, style, state):
        m = self.model
        lay = m.layout
        out, new_state = m.generator.decoder.step(_pose_input(m, pose, root_pos, yaw, gaze_target),
                                                  torch.cat([speech, style], dim=-1), state)
        new_pose = out * m.anim_output_std + m.anim_output_mean
        new_pos, new_yaw = advance_root(root_pos, yaw, torch.cos(yaw), torch.sin(yaw), new_pose[:, lay.root_vel],
                                        new_pose[:, lay.root_vrt][:, 1], m.dt)
        return new_pose, new_pos, new_yaw, new_state


def _graphs(model: ZeroEGGS) -> dict[str, tuple[nn.Module, tuple, list[str], list[str], dict]]:
    """name -> (module, example inputs, input names, output names, dynamic dims per input)."""
    lay, b = model.layout, torch.export.Dim("batch", min=1)
    H = model.generator.decoder.hidden_dim
    L = model.generator.decoder.layers
    D, Ds = model.style_dim, model.speech_encoder.proj.out_features
    audio_dim = int(model.audio_input_mean.numel())
    frames, style_frames = torch.export.Dim("frames", min=2), torch.export.Dim("style_frames", min=4)
    x = dict(pose=model.anim_output_mean[None].clone(), root_pos=torch.zeros(1, 3), yaw=torch.zeros(1),
             gaze_target=torch.tensor([[0.0, 0.0, 100.0]]), speech=torch.zeros(1, Ds), style=torch.zeros(1, D),
             state=torch.zeros(L, 1, H))
    step_in = ["pose", "root_pos", "yaw", "gaze_target", "speech", "style", "state"]
    step_dyn = {k: ({0: b} if k != "state" else {1: b}) for k in step_in}
    init_in = ["first_pose", "root_pos", "yaw", "gaze_target", "style"]
    return {
        "speech_encoder": (SpeechEncoderGraph(model), (torch.zeros(1, 64, audio_dim),), ["audio_features"],
                           ["speech"], {"audio_features": {0: b, 1: frames}}),
        "style_encoder": (StyleEncoderGraph(model), (torch.zeros(1, 64, lay.input_dim),), ["style_anim"],
                          ["mu", "logvar", "posture_offset"], {"style_anim": {0: b, 1: style_frames}}),
        "decoder_init": (DecoderInitGraph(model), tuple(x[k] for k in ("pose", "root_pos", "yaw", "gaze_target",
                                                                        "style")),
                         init_in, ["state"], {k: {0: b} for k in init_in}),
        "decoder_step": (DecoderStepGraph(model), tuple(x[k] for k in step_in), step_in,
                         ["next_pose", "next_root_pos", "next_yaw", "next_state"], step_dyn),
    }


def _export_one(module: nn.Module, args: tuple, names_in: list[str], names_out: list[str], dyn: dict,
                path: Path, opset: int) -> None:
    """torch.onnx's exporter (torch.export + onnxscript), quietly; then onnx's checker."""
    import onnx

    params = list(__import__("inspect").signature(module.forward).parameters)
    shapes = {p: dyn[n] for p, n in zip(params, names_in)}
    # the exporter reports every pass on stdout and through onnx_ir's INFO logging
    logging.getLogger("onnx_ir").setLevel(logging.WARNING)
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        prog = torch.onnx.export(module, args, None, dynamo=True, opset_version=int(opset), input_names=names_in,
                                 output_names=names_out, dynamic_shapes=shapes, optimize=True)
        prog.save(str(path))
    onnx.checker.check_model(str(path), full_check=True)


@torch.no_grad()
def export_graphs(model: ZeroEGGS, folder: Path, opset: int) -> dict[str, Path]:
    """Write the four graphs of `model` (eval mode) as folder/NAME.onnx; returns their paths by name."""
    if model.gesture_latent is not None:
        raise UserError("ONNX export does not include a gesture latent (model.gesture_latent)")
    paths = {}
    for name, (module, args, ins, outs, dyn) in _graphs(model.eval()).items():
        log.info("exporting %s", name)
        paths[name] = Path(folder) / f"{name}.onnx"
        _export_one(module, args, ins, outs, dyn, paths[name], opset)
    return paths


def sidecar(loaded: Loaded, audio_cfg: Any, features_cfg: Any, opset: int, fps: float) -> dict[str, Any]:
    """The JSON that tells a runtime how to feed the graphs: features, layout, skeleton, normalisation."""
    model, sk = loaded.model, loaded.skeleton
    lay = model.layout
    hips = int(np.flatnonzero(sk.parents < 0)[0])
    ctx = speech_context(model)
    audio = OmegaConf.to_container(audio_cfg, resolve=True) if not isinstance(audio_cfg, dict) else dict(audio_cfg)
    graphs = {name: {"file": f"{name}.onnx", "inputs": ins, "outputs": outs}
              for name, (_, _, ins, outs, _) in _graphs(model).items()}
    return {
        "format": "zeroeggs-onnx", "version": 1, "opset": int(opset), "checkpoint": str(loaded.path),
        "fps": fps, "dt": model.dt, "graphs": graphs,
        "audio_features": {**audio, "window": "symmetric Hann (scipy.signal.windows.hann(n_fft, sym=True))",
                           "stft": "centred, reflect padding, magnitude / n_fft",
                           "layout": "n_mels log-mel values (range-normalised dB in nepers) then 1 energy",
                           "frame_rate": "linear interpolation of STFT frames (j at j * hop / sample_rate s) "
                                         "to motion frames (i at i / fps s), the last STFT frame held",
                           "code": "pipeline/audio.py speech_features"},
        "speech_encoder": {"context_frames": ctx, "context_ms": 1e3 * ctx / fps,
                           "edge": "replicate padding at the clip's ends"},
        "pose_layout": {"output_dim": lay.output_dim, "input_dim": lay.input_dim,
                        "blocks": {k: [v.start, v.stop] for k, v in block_slices(lay.n_joints).items()},
                        "input": "pose y then gaze (3): the target facing point in the root's yaw frame",
                        "code": "pipeline/motion/features.py"},
        "root": {"yaw": "heading about +y in radians; root rotation quaternion (w, x, y, z) = "
                        "(cos(yaw / 2), 0, sin(yaw / 2), 0)",
                 "start": "the generator starts at the origin facing +z with gaze_target (0, 0, gaze_distance)",
                 "gaze_distance": float(features_cfg["gaze_distance"])},
        "skeleton": {"names": list(sk.names), "parents": [int(p) for p in sk.parents],
                     "offsets": np.asarray(sk.offsets, float).tolist(), "hips": hips},
        "model": {"style_dim": model.style_dim, "speech_dim": model.speech_encoder.proj.out_features,
                  "hidden": model.generator.decoder.hidden_dim, "layers": model.generator.decoder.layers,
                  "config": loaded.model_cfg, "posture_anchor": bool(model.posture_anchor),
                  "posture_anchor_note": "when true, run the decoder graphs on poses less the style encoder's "
                                         "posture_offset (first_pose - offset in, the fed-back pose as it comes out) "
                                         "and add the offset to every pose shown; when false the offset is 0"},
        "normalisation": {k: getattr(model, k).tolist() for k in STAT_KEYS},
        "normalisation_note": "already applied inside the graphs (inputs and outputs are raw); listed for reference",
    }


def export(loaded: Loaded, out: str | Path, audio_cfg: Any, features_cfg: Any, opset: int) -> Path:
    """Write the four graphs and the sidecar into the folder `out` (atomically: all or nothing)."""
    if int(opset) < 17:
        raise UserError(f"opset must be 17 or more, got {opset}")
    model = loaded.model.eval()
    fps = 1.0 / model.dt
    with atomic_dir(out) as tmp:
        export_graphs(model, tmp, opset)
        (tmp / SIDECAR).write_text(json.dumps(sidecar(loaded, audio_cfg, features_cfg, opset, fps), indent=1))
    return Path(out)


def export_config(argv: Sequence[str]):
    """conf/stream/default.yaml's `export` node with the overrides of `argv` (Hydra's grammar)."""
    return apply_overrides(OmegaConf.load(EXPORT_CONF).export, argv)


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """`python -m pipeline.commands.export_onnx key=value ...` (see the module docstring)."""
    cfg = export_config(sys.argv[1:] if argv is None else argv)
    if cfg.out is None:
        raise UserError("no output folder given (out=DIR)")
    try:
        import onnx  # noqa: F401
        import onnxscript  # noqa: F401
    except ImportError as err:
        raise UserError(f"ONNX export needs the onnx extra (pip install -e '.[onnx]'): {err}") from None
    loaded = load_checkpoint(cfg.checkpoint)
    out = export(loaded, cfg.out, loaded.audio, loaded.features, int(cfg.opset))
    log.info("wrote %s", out)


if __name__ == "__main__":
    main()
