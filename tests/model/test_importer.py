"""Importer of the authors' checkpoints: the real v1 speech encoder, and synthetic decoder / style-encoder
checkpoints written in the authors' key layout (both as state dicts and as whole pickled modules)."""
from __future__ import annotations

import os
import shutil
import sys
import types
import zipfile
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
import torch
import torch.nn.functional as F
from torch import nn

from pipeline.errors import UserError
from pipeline.model.generator import GestureGenerator
from pipeline.commands.generate import main as generate_main
from pipeline.generation.checkpoint import load_checkpoint
from pipeline.model.importer import (DECODER_KEYS, SPEECH_KEYS, STYLE_KEYS, import_decoder, import_speech_encoder,
                                     import_style_encoder, map_keys, read_checkpoint)
from pipeline.commands.importer import main as importer_main
from pipeline.motion import bvh as bvh_mod
from pipeline.model.speech_encoder import SpeechEncoder
from pipeline.model.style_encoder import StyleEncoder

from tests.model.authors_release import (SPEECH_FILE, Decoder, Style, authors_names, official_json, save_whole,
                                         v1_stand_ins, write_release, write_zeggs_take)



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


# --- synthetic checkpoints in the authors' layout, built from plain torch.nn modules (authors_release.py) -----

def _randomize(module: nn.Module, seed: int) -> None:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=g))


@pytest.fixture
def authors_modules_on_path():
    """Pretend the authors' `modules.py` is importable while saving whole modules (as their code did)."""
    with authors_names() as fake:
        yield fake


@pytest.mark.parametrize("whole_module", [False, True])
def test_decoder_import_maps_authors_keys(tmp_path, whole_module, authors_modules_on_path, monkeypatch):
    theirs = Decoder()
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
    pose, speech, style = (torch.randn(5, 21, generator=g), torch.randn(5, 4, generator=g),
                           torch.randn(5, 3, generator=g))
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
    theirs = Style()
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


# --- a whole release folder: python -m pipeline.model.importer release=DIR out=DIR ---------------------------

@pytest.fixture(scope="module")
def release(official_dir, tmp_path_factory):
    """A release folder: the authors' real speech encoder, options and statistics, and v1-size stand-in decoder
    and style encoder with random weights in their format. Returns (folder, decoder, style encoder)."""
    decoder, style = v1_stand_ins(seed=5)
    folder = write_release(tmp_path_factory.mktemp("release"), official_dir, decoder, style)
    return folder, decoder, style


@pytest.fixture(scope="module")
def imported(release, tmp_path_factory):
    """The release imported by the CLI into a folder of its own."""
    out = tmp_path_factory.mktemp("imported")
    importer_main([f"release={release[0]}", f"out={out}"])
    return out / "checkpoint.pt"


def test_release_import_round_trip(release, imported, official_dir):
    folder, decoder, style = release
    loaded = load_checkpoint(imported)
    model, cfg = loaded.model, loaded.model_cfg
    definition = official_json(official_dir, "processed_v1/data_definition.json")
    assert list(loaded.skeleton.names) == definition["bone_names"]
    assert loaded.skeleton.parents.tolist() == definition["parents"]
    assert model.dt == pytest.approx(1 / 60)  # the release's dt 0.016667, snapped
    # the v1 sizes, from options.json and the tensors; the authors' gaze order and no style skip
    assert (cfg["speech"]["hidden_dim"], cfg["speech"]["output_dim"], cfg["speech"]["kernel_size"]) == (64, 64, 31)
    assert (cfg["style"]["hidden_dim"], cfg["style"]["embedding_dim"], cfg["style"]["heads"]) == (512, 64, 4)
    assert (cfg["generator"]["hidden_dim"], cfg["generator"]["layers"],
            cfg["generator"]["init_hidden_dim"]) == (1024, 2, 1024)
    assert cfg["style"]["gaze_zero"] == "raw" and cfg["generator"]["style_skip"] is False
    assert sum(p.numel() for p in model.parameters()) == 25_543_147  # the paper's "25M" (docs/authors.md, "Network")
    # every tensor is the release's: the real speech encoder and the stand-ins, under our names
    speech = read_checkpoint(folder / "saved_models" / "speech_encoder.pt").state_dict
    ours = model.state_dict()
    for theirs_sd, table, prefix in ((speech, SPEECH_KEYS, "speech_encoder."),
                                     (decoder.state_dict(), DECODER_KEYS, "generator."),
                                     (style.state_dict(), STYLE_KEYS, "style_encoder.")):
        for key, value in map_keys(theirs_sd, table).items():
            assert torch.equal(ours[prefix + key], value), key
    stats = np.load(official_dir / "processed_v1__stats.npz")
    np.testing.assert_allclose(model.anim_input_std.numpy(), stats["anim_input_std"], rtol=1e-6)
    np.testing.assert_array_equal(model.anim_output_mean.numpy(), stats["anim_output_mean"])
    # the pooled audio std: one number for all 81 bins
    np.testing.assert_allclose(model.audio_input_std.numpy(), np.full(81, float(stats["audio_input_std"])), rtol=1e-6)
    # no bone offsets in a release: the checkpoint's fallback is the statistics' mean local positions
    np.testing.assert_allclose(loaded.skeleton.offsets[10], stats["anim_output_mean"][6 + 30: 6 + 33], atol=1e-5)


def test_generate_uses_an_imported_checkpoint_with_the_style_bvhs_offsets(imported, tmp_path, capsys):
    style_bvh = write_zeggs_take(tmp_path / "style.bvh", 150, seed=1)
    wav = tmp_path / "talk.wav"
    t = np.arange(32000) / 16000
    sf.write(str(wav),
             (0.3 * np.clip(np.sin(2 * np.pi * 3 * t), 0, None) * np.sin(2 * np.pi * 180 * t)).astype(np.float32),
             16000, subtype="PCM_16")
    out = tmp_path / "out.bvh"
    generate_main([f"checkpoint={imported}", f"speech={wav}", f"style={style_bvh}", f"out={out}", "temperature=0"])
    written = bvh_mod.read_bvh(out)
    example = bvh_mod.read_bvh(style_bvh)
    assert written.n_frames == 120 and written.names == example.names
    np.testing.assert_allclose(written.offsets[1:], example.offsets[1:], atol=1e-5)  # the example's bones
    assert (tmp_path / "out.wav").is_file()


def _one_line_error(capsys, argv) -> str:
    with pytest.raises(SystemExit) as info:
        importer_main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err
    return err


def _broken_copy(release, tmp_path, name):
    """A copy of the release folder (links and stand-in files) in which `name` is then broken by the caller."""
    folder = tmp_path / "broken"
    shutil.copytree(release[0], folder, symlinks=True)
    target = folder / name
    if target.is_symlink() or target.exists():
        target.unlink()
    return folder, target


@pytest.mark.parametrize("name, damage, match", [
    ("saved_models/decoder.pt", None, "missing"),
    ("options.json", b"{not json", "JSON"),
    ("processed_v1/data_definition.json", b'{"dt": 0.016667, "parents": [-1]}', "bone_names"),
    ("processed_v1/stats.npz", "no_audio_std", "audio_input_std"),
    ("saved_models/style_encoder.pt", b"PK\x03\x04 not a torch file", "not a readable torch checkpoint"),
    ("saved_models/decoder.pt", "small", "shape"),
])
def test_bad_release_folders_are_one_line_errors_naming_the_file(release, tmp_path, capsys, name, damage, match):
    folder, target = _broken_copy(release, tmp_path, name)
    if isinstance(damage, bytes):
        target.write_bytes(damage)
    elif damage == "no_audio_std":
        real = np.load(release[0] / name)
        np.savez(target, **{k: real[k] for k in real.files if k != "audio_input_std"})
    elif damage == "small":
        save_whole(Decoder(1134, 1131, 64, 64, 256, 2), target)
    out = tmp_path / "out"
    err = _one_line_error(capsys, [f"release={folder}", f"out={out}"])
    assert match in err and Path(name).name in err, err
    assert not out.exists() or not any(out.iterdir())  # no partial checkpoint


def test_the_release_folder_is_never_written(release, capsys):
    folder = release[0]
    before = sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))
    assert "outside the release" in _one_line_error(capsys, [f"release={folder}", f"out={folder / 'imported'}"])
    assert sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) == before


def test_bad_importer_arguments(tmp_path, capsys):
    assert "usage" in _one_line_error(capsys, [f"release={tmp_path}"])
    assert "bogus" in _one_line_error(capsys, [f"release={tmp_path}", "out=x", "bogus=1"])  # Hydra's grammar
    assert "not found" in _one_line_error(capsys, [f"release={tmp_path / 'nope'}", f"out={tmp_path / 'o'}"])
    (tmp_path / "file").write_text("x")
    assert "must be a folder" in _one_line_error(capsys, [f"release={tmp_path}", f"out={tmp_path / 'file'}"])


# --- pickled code never runs --------------------------------------------------------------------------------

class _Payload:
    """Unpickling this would create a file: os.system runs a shell command."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def test_reduce_payload_is_refused_without_running(tmp_path, capsys):
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.pt"
    torch.save({"w": torch.zeros(2), "x": _Payload(marker)}, evil)
    with pytest.raises(UserError, match="refusing.*system"):
        read_checkpoint(evil)
    assert not marker.exists()
    torch.load(evil, weights_only=False)  # the payload is live: an unrestricted load runs it
    assert marker.exists()
    marker.unlink()
    # hidden inside a pickled module, as a decoder.pt of a release
    module = Decoder()
    module.extra = _Payload(marker)
    path = save_whole(module, tmp_path / "decoder.pt")
    with pytest.raises(UserError, match="refusing"):
        import_decoder(path, GestureGenerator(21, 18, 4, 3, hidden_dim=8, layers=2, init_hidden_dim=8))
    assert not marker.exists()


class _Sneaky:
    """A class saved under the authors' module path whose construction would create a file."""

    marker: Path | None = None

    def __init__(self, *args):
        Path(type(self).marker).touch()

    def __reduce__(self):
        return type(self), (1, 2)


def test_a_payload_under_the_authors_module_path_gets_an_inert_stand_in(tmp_path, monkeypatch):
    marker = tmp_path / "constructed"
    _Sneaky.marker = marker
    fake = types.ModuleType("modules")
    fake.Sneaky = _Sneaky
    monkeypatch.setitem(sys.modules, "modules", fake)
    saved = _Sneaky.__module__, _Sneaky.__qualname__
    _Sneaky.__module__, _Sneaky.__qualname__ = "modules", "Sneaky"
    path = tmp_path / "sneaky.pt"
    try:
        torch.save({"w": _Sneaky.__new__(_Sneaky)}, path)
    finally:
        _Sneaky.__module__, _Sneaky.__qualname__ = saved
    marker.unlink(missing_ok=True)
    # loading resolves `modules.Sneaky` to a stand-in class (never the real one, even while it is importable);
    # calling it with arguments fails harmlessly
    with pytest.raises(UserError, match="cannot unpickle safely"):
        read_checkpoint(path)
    assert not marker.exists()
    torch.load(path, weights_only=False)  # the payload is live: an unrestricted load constructs the real class
    assert marker.exists()
