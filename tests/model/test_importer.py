"""Importer of the authors' checkpoints: the real v1 speech encoder, and synthetic decoder / style-encoder
checkpoints written in the authors' key layout (both as state dicts and as whole pickled modules)."""
from __future__ import annotations

import sys
import types
import zipfile

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from pipeline.errors import UserError
from pipeline.model.generator import GestureGenerator
from pipeline.model.importer import (import_decoder, import_speech_encoder, import_style_encoder,
                                     read_checkpoint)
from pipeline.model.speech_encoder import SpeechEncoder
from pipeline.model.style_encoder import StyleEncoder

SPEECH_FILE = "outputs__v1__saved_models__speech_encoder.pt"


def _raw_storages(path) -> list[np.ndarray]:
    """Every tensor storage in a torch zip file, read as raw little-endian float32 (no unpickling at all)."""
    with zipfile.ZipFile(path) as zf:
        names = [n for n in zf.namelist() if "/data/" in n and not n.endswith("/")]
        return [np.frombuffer(zf.read(n), dtype="<f4") for n in names]


def test_real_speech_encoder_matches_functional_reference(official_dir):
    path = official_dir / SPEECH_FILE
    ckpt = read_checkpoint(path)
    sd = ckpt.state_dict
    assert ckpt.class_path == "modules.SpeechEncoder"
    assert {k: tuple(v.shape) for k, v in sd.items()} == {
        "layer0.weight": (64, 81, 1), "layer0.bias": (64,), "layer1.weight": (64, 64, 31),
        "layer1.bias": (64,), "layer2.weight": (64, 64), "layer2.bias": (64,)}
    # The tensors are the file's bytes: each equals one raw storage of the archive.
    raw = _raw_storages(path)
    for key, value in sd.items():
        assert value.device.type == "cpu"
        flat = value.contiguous().numpy().ravel()
        assert sum(r.size == flat.size and np.array_equal(r, flat) for r in raw) >= 1, key

    enc = SpeechEncoder(81, 64, 64, 31, 0.2)
    import_speech_encoder(path, enc)
    enc.eval()
    x = torch.randn(2, 150, 81, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        ours = enc(x)
        # Reference straight from the file's tensors: conv k1, ELU, replicate-padded conv k31, ELU, linear, ELU.
        h = F.elu(F.conv1d(x.transpose(1, 2), sd["layer0.weight"], sd["layer0.bias"]))
        h = F.elu(F.conv1d(F.pad(h, (15, 15), mode="replicate"), sd["layer1.weight"], sd["layer1.bias"]))
        ref = F.elu(F.linear(h.transpose(1, 2), sd["layer2.weight"], sd["layer2.bias"]))
    assert ours.shape == (2, 150, 64)
    assert torch.allclose(ours, ref, atol=1e-6, rtol=0)
    # Replicate padding matters: zero padding would change the first frames.
    with torch.no_grad():
        hz = F.elu(F.conv1d(x.transpose(1, 2), sd["layer0.weight"], sd["layer0.bias"]))
        hz = F.elu(F.conv1d(hz, sd["layer1.weight"], sd["layer1.bias"], padding=15))
        zero_ref = F.elu(F.linear(hz.transpose(1, 2), sd["layer2.weight"], sd["layer2.bias"]))
    assert (ours[:, :15] - zero_ref[:, :15]).abs().max() > 1e-3


# --- synthetic checkpoints in the authors' layout, built from plain torch.nn modules -------------------------

class _CellStateEncoder(nn.Module):
    def __init__(self, inp, hidden, layers):
        super().__init__()
        self.layer0, self.layer1, self.layer2 = nn.Linear(inp, hidden), nn.Linear(hidden, hidden), nn.Linear(hidden, hidden * layers)


class _RecurrentDecoder(nn.Module):
    def __init__(self, pose, speech, style, out, hidden, layers):
        super().__init__()
        x = pose + speech + style
        self.layer0 = nn.Linear(x, hidden)
        self.layer1 = nn.GRU(x + hidden, hidden, layers, batch_first=True)
        self.layer2 = nn.Linear(hidden, out)


class _Decoder(nn.Module):
    def __init__(self, pose=21, out=18, speech=4, style=3, hidden=8, layers=2):
        super().__init__()
        self.recurrent_decoder = _RecurrentDecoder(pose, speech, style, out, hidden, layers)
        self.cell_state_encoder = _CellStateEncoder(pose + style, hidden, layers)


class _ConvNorm(nn.Module):
    def __init__(self, i, o):
        super().__init__()
        self.conv = nn.Conv1d(i, o, 3, padding=1)


class _MHA(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.multi_head_attention = nn.MultiheadAttention(d, 2, 0.1)
        self.dropout = nn.Dropout(0.1)
        self.layer_norm = nn.LayerNorm(d)


class _FF(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.convs = nn.Sequential(_ConvNorm(d, d), nn.ReLU(), _ConvNorm(d, d), nn.Dropout(0.1))
        self.layer_norm = nn.LayerNorm(d)


class _FFT(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.attention, self.feed_forward = _MHA(d), _FF(d)


class _StyleAttn(nn.Module):
    def __init__(self, inp, hidden, d):
        super().__init__()
        self.convs = nn.Sequential(_ConvNorm(inp, hidden), nn.ReLU(), nn.LayerNorm(hidden), nn.Dropout(0.2),
                                   _ConvNorm(hidden, d), nn.ReLU(), nn.LayerNorm(d), nn.Dropout(0.2))
        self.blocks = nn.ModuleList([_FFT(d)])


class _Style(nn.Module):
    def __init__(self, inp=21, hidden=16, emb=4):
        super().__init__()
        self.encoder = _StyleAttn(inp, hidden, 2 * emb)


def _randomize(module: nn.Module, seed: int) -> None:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=g))


_AUTHORS_NAMES = {_Decoder: "Decoder", _RecurrentDecoder: "RecurrentDecoderNormal", _CellStateEncoder: "CellStateEncoder",
                  _Style: "StyleEncoder", _StyleAttn: "StyleEncoderAttn", _FFT: "FFTBlock", _MHA: "MultiHeadAttention",
                  _FF: "PositionWiseConvFF", _ConvNorm: "ConvNorm1D"}


@pytest.fixture
def authors_modules_on_path(monkeypatch):
    """Pretend the authors' `modules.py` is importable while saving whole modules (as their code did)."""
    fake = types.ModuleType("modules")
    saved = {cls: (cls.__module__, cls.__qualname__) for cls in _AUTHORS_NAMES}
    for cls, name in _AUTHORS_NAMES.items():
        cls.__module__, cls.__qualname__ = "modules", name
        setattr(fake, name, cls)
    monkeypatch.setitem(sys.modules, "modules", fake)
    yield fake
    for cls, (module, qualname) in saved.items():
        cls.__module__, cls.__qualname__ = module, qualname


@pytest.mark.parametrize("whole_module", [False, True])
def test_decoder_import_maps_authors_keys(tmp_path, whole_module, authors_modules_on_path, monkeypatch):
    theirs = _Decoder()
    _randomize(theirs, 1)
    path = tmp_path / "decoder.pt"
    torch.save(theirs if whole_module else theirs.state_dict(), path)
    monkeypatch.delitem(sys.modules, "modules")  # loading must not need the authors' code

    ours = GestureGenerator(21, 18, 4, 3, hidden_dim=8, layers=2, init_hidden_dim=8)
    ckpt = import_decoder(path, ours)
    assert ckpt.class_path == ("modules.Decoder" if whole_module else None)
    sd = theirs.state_dict()
    # Behaviour, computed functionally from the authors' tensors: initialiser and one decoder step.
    g = torch.Generator().manual_seed(2)
    pose, speech, style = torch.randn(5, 21, generator=g), torch.randn(5, 4, generator=g), torch.randn(5, 3, generator=g)
    c = "cell_state_encoder."
    h = F.elu(F.linear(torch.cat([pose, style], -1), sd[c + "layer0.weight"], sd[c + "layer0.bias"]))
    h = F.elu(F.linear(h, sd[c + "layer1.weight"], sd[c + "layer1.bias"]))
    init_ref = F.linear(h, sd[c + "layer2.weight"], sd[c + "layer2.bias"]).reshape(5, 2, 8).transpose(0, 1)
    with torch.no_grad():
        state = ours.initializer(pose, style)
        assert torch.allclose(state, init_ref, atol=1e-5)
        out, _ = ours.decoder.step(pose, torch.cat([speech, style], -1), state)
        x = torch.cat([pose, speech, style], -1)
        hid = F.elu(theirs.recurrent_decoder.layer0(x))
        y, _ = theirs.recurrent_decoder.layer1(torch.cat([hid, x], -1)[:, None], init_ref.contiguous())
        ref = theirs.recurrent_decoder.layer2(y[:, 0])
    assert torch.allclose(out, ref, atol=1e-5)


@pytest.mark.parametrize("whole_module", [False, True])
def test_style_encoder_import_maps_authors_keys(tmp_path, whole_module, authors_modules_on_path, monkeypatch):
    theirs = _Style()
    _randomize(theirs, 3)
    path = tmp_path / "style_encoder.pt"
    torch.save(theirs if whole_module else theirs.state_dict(), path)
    monkeypatch.delitem(sys.modules, "modules")

    ours = StyleEncoder(21, 16, 4, heads=2, conv_dropout=0.2, attn_dropout=0.1)
    import_style_encoder(path, ours)
    ours_sd = ours.state_dict()
    renames = {"encoder.convs.0.conv.weight": "conv1.weight", "encoder.convs.2.bias": "norm1.bias",
               "encoder.convs.4.conv.bias": "conv2.bias", "encoder.convs.6.weight": "norm2.weight",
               "encoder.blocks.0.attention.multi_head_attention.in_proj_weight": "attn.in_proj_weight",
               "encoder.blocks.0.attention.multi_head_attention.out_proj.weight": "attn.out_proj.weight",
               "encoder.blocks.0.attention.layer_norm.bias": "attn_norm.bias",
               "encoder.blocks.0.feed_forward.convs.0.conv.weight": "ff_conv1.weight",
               "encoder.blocks.0.feed_forward.convs.2.conv.bias": "ff_conv2.bias",
               "encoder.blocks.0.feed_forward.layer_norm.weight": "ff_norm.weight"}
    sd = theirs.state_dict()
    for theirs_key, ours_key in renames.items():
        assert torch.equal(sd[theirs_key], ours_sd[ours_key]), theirs_key
    assert len(sd) == len(ours_sd)


def test_wrong_sizes_and_unsafe_globals_are_user_errors(tmp_path, official_dir):
    with pytest.raises(UserError, match="shape"):
        import_speech_encoder(official_dir / SPEECH_FILE, SpeechEncoder(81, 32, 32, 31, 0.2))
    evil = tmp_path / "evil.pt"
    torch.save({"w": torch.zeros(2), "f": print}, evil)  # a callable global, never to be resolved
    with pytest.raises(UserError, match="refusing"):
        read_checkpoint(evil)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="junk.pt"):
        read_checkpoint(junk)
    with pytest.raises(UserError, match="not found"):
        read_checkpoint(tmp_path / "missing.pt")
