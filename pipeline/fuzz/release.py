"""Fuzz target of the authors' release folder (`python -m pipeline.model.importer release=DIR out=DIR`).

A release is several files, so one fuzz input is a zip of a whole, tiny release (options.json, the statistics,
the data definition and three whole pickled modules under the authors' `modules.*` class names); each mutation
damages one member the way that member's own format breaks. The zip is only the harness's container: the
reader under test is `import_release` on the unpacked folder, then generation's checkpoint loader on its result.
"""
from __future__ import annotations

import contextlib
import copy
import functools
import io
import json
import shutil
import sys
import types
import zipfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from pipeline.fuzz import mutate as mut

N_JOINTS = 3
AUDIO_DIM = 5
HEADS = 2
# The sizes of the tiny release: our conf/model/zeggs.yaml layout at a few units per layer.
SIZES = {"speech": {"hidden_dim": 8, "output_dim": 8, "kernel_size": 3},
         "style": {"hidden_dim": 8, "embedding_dim": 4, "kernel_size": 3, "heads": HEADS, "gaze_zero": "raw"},
         "generator": {"hidden_dim": 8, "layers": 1, "init_hidden_dim": 8, "style_skip": False}}
OPTIONS = {"net_opt": {"decoder": {"rnn_cond": "normal", "nhidden": 8, "num_rnn_layers": 1},
                       "speech_encoder": {"nhidden": 8, "speech_encoding_size": 8},
                       "style_encoder": {"type": "attn", "use_vae": True, "nhidden": 8, "style_encoding_size": 4}},
           "paths": {"path_processed_data": "..\\data\\processed_v1"}}
DEFINITION = {"bone_names": ["Hips", "Spine", "Head"], "parents": [-1, 0, 1], "dt": 0.016667}
# Plain attributes the importer reads from the pickled modules (by their authors' prefix).
ATTRS = {"speech_encoder.pt": {"layer1": {"padding_mode": "replicate"}},
         "style_encoder.pt": {"encoder.blocks.0.attention.multi_head_attention": {"num_heads": HEADS}},
         "decoder.pt": {}}



@functools.cache
def _paper_settings() -> dict[str, Any]:
    """The composed `experiment=paper` config as plain values (what the importer command stores), once."""
    from pipeline.config import compose, plain

    return plain(compose(["experiment=paper"]))


def _block_class() -> type:
    """An nn.Module subclass that pickles as `modules.Block`, as the authors' classes do."""
    from torch import nn

    return type("Block", (nn.Module,), {"__module__": "modules", "__qualname__": "Block"})


@functools.cache
def block() -> type:
    """The one `modules.Block` class of this process (pickling checks the class by identity)."""
    return _block_class()


@contextlib.contextmanager
def _authors_module() -> Iterator[None]:
    """`modules` importable while saving, as when the authors' code pickled its modules."""
    fake = types.ModuleType("modules")
    fake.Block = block()  # type: ignore[attr-defined]
    before = sys.modules.get("modules")
    sys.modules["modules"] = fake
    try:
        yield
    finally:
        if before is None:
            sys.modules.pop("modules", None)
        else:
            sys.modules["modules"] = before


def _tree(state: dict[str, Any], attrs: dict[str, dict[str, Any]]) -> Any:
    """A tree of `modules.Block` holding `state` under its dotted keys (the layout a whole pickled module has)."""
    from torch import nn

    root = block()()
    for key, tensor in state.items():
        *path, leaf = key.split(".")
        node = root
        for part in path:
            if part not in node._modules:
                node.add_module(part, block()())
            node = node._modules[part]
        node.register_parameter(leaf, nn.Parameter(tensor.detach().clone(), requires_grad=False))
    for prefix, values in attrs.items():
        node = root.get_submodule(prefix)
        for name, value in values.items():
            setattr(node, name, value)
    return root


def _save_module(tree: Any) -> bytes:
    import torch

    buf = io.BytesIO()
    with _authors_module():
        torch.save(tree, buf)
    return buf.getvalue()


def _authors_state() -> dict[str, dict[str, Any]]:
    """A random tiny model of ours, its weights renamed back to the authors' keys, per release file."""
    import torch

    from pipeline.model import importer
    from pipeline.model.zeggs import build_model

    cfg = copy.deepcopy(_paper_settings()["model"])
    for part, sizes in SIZES.items():
        cfg[part].update(sizes)
    cfg.update(n_joints=N_JOINTS, audio_dim=AUDIO_DIM, dt=1.0 / 60.0)
    torch.manual_seed(0)
    ours = build_model(cfg).state_dict()
    out: dict[str, dict[str, Any]] = {}
    for name, prefix, table in (("speech_encoder.pt", "speech_encoder.", importer.SPEECH_KEYS),
                                ("style_encoder.pt", "style_encoder.", importer.STYLE_KEYS),
                                ("decoder.pt", "generator.", importer.DECODER_KEYS)):
        back = {v: k for k, v in table.items()}
        out[name] = {}
        for key, value in ours.items():
            if key.startswith(prefix):
                rest = key[len(prefix):]
                theirs = next(p for p in back if rest.startswith(p))
                out[name][back[theirs] + rest[len(theirs):]] = value
    return out


def _stats() -> bytes:
    from pipeline.motion.features import block_slices

    rng = np.random.default_rng(3)
    out_dim = block_slices(N_JOINTS)["gaze"].start
    arrays = {"anim_input_mean": rng.normal(0, 1, out_dim + 3), "anim_input_std": rng.uniform(0.5, 2, out_dim + 3),
              "anim_output_mean": rng.normal(0, 1, out_dim), "anim_output_std": rng.uniform(0.5, 2, out_dim),
              "audio_input_mean": rng.normal(0, 1, AUDIO_DIM), "audio_input_std": np.array(1.5)}
    buf = io.BytesIO()
    np.savez(buf, **{k: v.astype(np.float32) for k, v in arrays.items()})
    return buf.getvalue()


def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, raw in members.items():
            info = zipfile.ZipInfo(name, date_time=(2022, 1, 1, 0, 0, 0))
            z.writestr(info, raw)
    return buf.getvalue()


def _members(raw: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(raw)) as z:
        return {n: z.read(n) for n in z.namelist()}


@functools.cache
def seeds() -> tuple[bytes, ...]:
    """One valid release as a zip (members in the release's layout)."""
    members = {"options.json": json.dumps(OPTIONS, indent=1).encode(),
               "processed_v1/data_definition.json": json.dumps(DEFINITION, indent=1).encode(),
               "processed_v1/stats.npz": _stats()}
    for name, state in _authors_state().items():
        members[f"saved_models/{name}"] = _save_module(_tree(state, ATTRS[name]))
    return (_zip(members),)


# ------------------------------------------------------------------------------------------ structural mutations

_BAD = (None, 0, -1, 10**12, 99999999999999999999999, float("nan"), float("inf"), 1e-30, "x", [], {}, True, 2.5)


def _slots(node: Any, out: list) -> list:
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        out.append((node, key))
        _slots(value, out)
    return out


def _json_structure(raw: bytes, c: mut.Chooser) -> bytes:
    """One value of the JSON tree replaced by a wrong type or number, or its entry deleted."""
    try:
        tree = json.loads(raw)
    except ValueError:
        return raw
    slots = _slots(tree, [])
    if not slots:
        return raw
    node, key = slots[c.int(0, len(slots) - 1)]
    choice = c.int(0, len(_BAD))
    if choice == len(_BAD) and isinstance(node, dict):
        del node[key]
    else:
        node[key] = _BAD[min(choice, len(_BAD) - 1)]
    return json.dumps(tree).encode()  # NaN and Infinity as Python's json writes them


def _npz_structure(raw: bytes, c: mut.Chooser) -> bytes:
    """One statistics array cut short, made non-finite, zero, of another dtype, or dropped."""
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception:  # noqa: BLE001 -- an earlier byte mutation broke it: nothing structured to mutate
        return raw
    if not arrays:
        return raw
    key = sorted(arrays)[c.int(0, len(arrays) - 1)]
    a = np.atleast_1d(arrays[key])
    kind = c.int(0, 5)
    if kind == 0:
        arrays[key] = a[: c.int(0, a.size)]
    elif kind == 1:
        arrays[key] = np.full_like(a, (np.nan, np.inf, -np.inf, 0.0, 1e38)[c.int(0, 4)])
    elif kind == 2:
        arrays[key] = a.astype((np.int64, np.float16, "U3", np.complex64)[c.int(0, 3)])
    elif kind == 3:
        arrays[key] = np.stack([a, a])
    elif kind == 4:
        arrays[key] = np.zeros(0)
    else:
        del arrays[key]
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _module_structure(raw: bytes, c: mut.Chooser) -> bytes:
    """One tensor of a pickled module reshaped, made NaN or removed, or one plain attribute given a bad value."""
    import torch

    try:
        with torch.serialization.safe_globals([(block(), "modules.Block")]):
            tree = torch.load(io.BytesIO(raw), weights_only=True)
        return _restructure(tree, c)
    except Exception:  # noqa: BLE001 -- an earlier byte mutation broke the module tree: nothing to restructure
        return raw


def _restructure(tree: Any, c: mut.Chooser) -> bytes:
    import torch

    nodes = [m for _, m in tree.named_modules()]
    node = nodes[c.int(0, len(nodes) - 1)]
    params = sorted(node._parameters)
    kind = c.int(0, 4)
    if kind <= 2 and params:
        name = params[c.int(0, len(params) - 1)]
        value = node._parameters[name].detach()
        if kind == 0:
            value = value.flatten()[: c.int(0, value.numel())]
        elif kind == 1:
            value = torch.full_like(value, (float("nan"), float("inf"), 1e38)[c.int(0, 2)])
        else:
            del node._parameters[name]
            return _save_module(tree)
        node._parameters[name] = torch.nn.Parameter(value, requires_grad=False)
    elif kind == 3:
        setattr(node, ("num_heads", "padding_mode", "training")[c.int(0, 2)], _BAD[c.int(0, len(_BAD) - 1)])
    else:
        node.add_module(f"extra{c.int(0, 3)}", block()())
        node._modules[next(reversed(node._modules))].register_parameter(
            "weight", torch.nn.Parameter(torch.zeros(c.int(0, 3)), requires_grad=False))
    return _save_module(tree)


def mutate_member(raw: bytes, c: mut.Chooser) -> bytes:
    """Damage one member of the release (or drop it): text mutations for JSON, byte and structural ones else."""
    try:
        members = _members(raw)
    except zipfile.BadZipFile:
        return raw
    names = sorted(members)
    if not names:
        return raw
    name = names[c.int(0, len(names) - 1)]
    if c.int(0, 24) == 0:
        del members[name]
        return _zip(members)
    if name.endswith(".json"):
        steps = mut.TEXT + (_json_structure,) * 4
    elif name.endswith(".npz"):
        steps = mut.BINARY + (_npz_structure,) * 5
    else:
        steps = mut.BINARY + (_module_structure,) * 5
    members[name] = mut.mutate(members[name], c, steps, 2)
    return _zip(members)


# ------------------------------------------------------------------------------------------------- reader

def read_release_case(path: Path) -> None:
    """The importer on the unpacked release, then generation's loader on the checkpoint it wrote; an error must
    name a file of the release (or the release folder)."""
    import torch

    from pipeline.errors import UserError
    from pipeline.fuzz.targets import Finding, _require
    from pipeline.generation.checkpoint import load_checkpoint
    from pipeline.model.release import import_release
    from pipeline.model.zeggs import STAT_KEYS

    folder, out = path.with_suffix(""), path.with_name(path.stem + "_imported")
    for old in (folder, out):
        shutil.rmtree(old, ignore_errors=True)
    with zipfile.ZipFile(path) as z:
        z.extractall(folder)
    try:
        settings = _paper_settings()
        ckpt = import_release(folder, out, settings["model"], settings)
    except UserError as err:
        if str(folder) not in str(err):
            raise Finding(f"release: error does not name a file of the release: {err}") from None
        if out.exists() and any(out.iterdir()):
            raise Finding(f"release: refused ({err}) but left {sorted(p.name for p in out.iterdir())}") from None
        raise
    try:
        loaded = load_checkpoint(ckpt)
    except UserError as err:
        raise Finding(f"release: imported, but the checkpoint is unusable: {err}") from None
    _require(loaded.skeleton.num_joints >= 1, "no joints")
    _require(bool(np.isfinite(loaded.skeleton.offsets).all()), "non-finite skeleton offsets")
    _require(all(bool(torch.isfinite(t).all()) for t in loaded.model.state_dict().values()
                 if t.is_floating_point()), "non-finite weights or statistics")
    _require(all(bool((getattr(loaded.model, k) >= 0).all()) for k in STAT_KEYS if k.endswith("_std")),
             "a negative statistics std")
