"""Test helpers: stand-ins for the authors' modules (plain torch.nn, laid out with their attribute names, saved
as whole pickled modules the way their code saves them), a release folder around them, and a ZEGGS-skeleton
take. Built from docs/authors.md, "Network", not from the authors' code."""
from __future__ import annotations

import contextlib
import json
import sys
import types
from pathlib import Path
from typing import Iterator

import numpy as np
import torch
from torch import nn

from pipeline.data.zeggs_skeleton import zeggs_skeleton
from pipeline.motion import bvh as bvh_mod
from pipeline.motion import rotations as R

SPEECH_FILE = "outputs__v1__saved_models__speech_encoder.pt"
OFFICIAL = {"options.json": "outputs__v1__options.json",
            "processed_v1/stats.npz": "processed_v1__stats.npz",
            "processed_v1/data_definition.json": "processed_v1__data_definition.json",
            "saved_models/speech_encoder.pt": SPEECH_FILE}


class CellStateEncoder(nn.Module):
    def __init__(self, inp, hidden, layers):
        super().__init__()
        self.layer0, self.layer1, self.layer2 = (nn.Linear(inp, hidden), nn.Linear(hidden, hidden),
                                                 nn.Linear(hidden, hidden * layers))


class RecurrentDecoder(nn.Module):
    def __init__(self, pose, speech, style, out, hidden, layers):
        super().__init__()
        x = pose + speech + style
        self.layer0 = nn.Linear(x, hidden)
        self.layer1 = nn.GRU(x + hidden, hidden, layers, batch_first=True)
        self.layer2 = nn.Linear(hidden, out)


class Decoder(nn.Module):
    def __init__(self, pose=21, out=18, speech=4, style=3, hidden=8, layers=2):
        super().__init__()
        self.recurrent_decoder = RecurrentDecoder(pose, speech, style, out, hidden, layers)
        self.cell_state_encoder = CellStateEncoder(pose + style, hidden, layers)


class ConvNorm(nn.Module):
    def __init__(self, i, o):
        super().__init__()
        self.conv = nn.Conv1d(i, o, 3, padding=1)


class MHA(nn.Module):
    def __init__(self, d, heads):
        super().__init__()
        self.multi_head_attention = nn.MultiheadAttention(d, heads, 0.1)
        self.dropout = nn.Dropout(0.1)
        self.layer_norm = nn.LayerNorm(d)


class FF(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.convs = nn.Sequential(ConvNorm(d, d), nn.ReLU(), ConvNorm(d, d), nn.Dropout(0.1))
        self.layer_norm = nn.LayerNorm(d)


class FFT(nn.Module):
    def __init__(self, d, heads):
        super().__init__()
        self.attention, self.feed_forward = MHA(d, heads), FF(d)


class StyleAttn(nn.Module):
    def __init__(self, inp, hidden, d, heads):
        super().__init__()
        self.convs = nn.Sequential(ConvNorm(inp, hidden), nn.ReLU(), nn.LayerNorm(hidden), nn.Dropout(0.2),
                                   ConvNorm(hidden, d), nn.ReLU(), nn.LayerNorm(d), nn.Dropout(0.2))
        self.blocks = nn.ModuleList([FFT(d, heads)])


class Style(nn.Module):
    def __init__(self, inp=21, hidden=16, emb=4, heads=2):
        super().__init__()
        self.encoder = StyleAttn(inp, hidden, 2 * emb, heads)


AUTHORS_NAMES = {Decoder: "Decoder", RecurrentDecoder: "RecurrentDecoderNormal", CellStateEncoder: "CellStateEncoder",
                 Style: "StyleEncoder", StyleAttn: "StyleEncoderAttn", FFT: "FFTBlock", MHA: "MultiHeadAttention",
                 FF: "PositionWiseConvFF", ConvNorm: "ConvNorm1D"}


@contextlib.contextmanager
def authors_names() -> Iterator[types.ModuleType]:
    """Pretend the authors' `modules.py` is importable (as when their code saved whole modules)."""
    fake = types.ModuleType("modules")
    saved = {cls: (cls.__module__, cls.__qualname__) for cls in AUTHORS_NAMES}
    before = sys.modules.get("modules")
    for cls, name in AUTHORS_NAMES.items():
        cls.__module__, cls.__qualname__ = "modules", name
        setattr(fake, name, cls)
    sys.modules["modules"] = fake
    try:
        yield fake
    finally:
        for cls, (module, qualname) in saved.items():
            cls.__module__, cls.__qualname__ = module, qualname
        if before is None:
            sys.modules.pop("modules", None)
        else:
            sys.modules["modules"] = before


def save_whole(module: nn.Module, path: Path) -> Path:
    """torch.save of the module object itself (the authors' format), under their class names."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with authors_names():
        torch.save(module, path)
    return path


def v1_stand_ins(seed: int, gain: float = 1.0) -> tuple[Decoder, Style]:
    """Decoder and style encoder at the v1 sizes (docs/authors.md, "Network"): PyTorch's default random init, every
    weight and bias but the LayerNorms' times `gain` (at 1 the untrained network barely reacts to its inputs)."""
    torch.manual_seed(seed)
    decoder, style = Decoder(1134, 1131, 64, 64, 1024, 2).eval(), Style(1134, 512, 64, heads=4).eval()
    with torch.no_grad():
        for part in (*decoder.modules(), *style.modules()):
            if not isinstance(part, nn.LayerNorm):
                for param in part.parameters(recurse=False):
                    param.mul_(gain)
    return decoder, style


def write_release(folder: Path, official_dir: Path, decoder: nn.Module, style: nn.Module) -> Path:
    """A release folder: the authors' real files (linked, not copied) plus the given decoder and style encoder."""
    for name, source in OFFICIAL.items():
        target = folder / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.symlink_to(official_dir / source)
    save_whole(decoder, folder / "saved_models" / "decoder.pt")
    save_whole(style, folder / "saved_models" / "style_encoder.pt")
    return folder


def write_zeggs_take(path: Path, frames: int, seed: int, amp: float = 12.0, yaw: float = 35.0) -> Path:
    """A smooth random take on the 75-joint ZEGGS skeleton, its root turned `yaw` degrees and wandering."""
    sk = zeggs_skeleton(95.0)
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 60.0
    n = len(sk.names)
    f = rng.uniform(0.3, 1.2, size=(n, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(n, 3))
    euler = amp * np.sin(2 * np.pi * f[None] * t[:, None, None] + phase[None])
    euler[:, 0, 1] += yaw + 10.0 * np.sin(0.7 * t)
    head = list(sk.names).index("Head")
    euler[:, head, 1] += 25.0  # the head turned away from the hips: a gaze off the straight-ahead line
    quats = R.quat_from_euler(euler, "ZYX")
    pos = np.broadcast_to(sk.offsets, (frames, n, 3)).copy()
    pos[:, 0] += np.stack([15 * np.sin(0.4 * t) + 30, 2 * np.sin(2 * t), 8 * t - 20], axis=-1)
    bvh_mod.write_bvh(path, bvh_mod.local_to_bvh(list(sk.names), sk.parents, sk.offsets, quats, pos, 1.0 / 60.0))
    return path


def official_json(official_dir: Path, name: str) -> dict:
    """One of the authors' JSON files, read."""
    return json.loads((official_dir / OFFICIAL[name]).read_text())
