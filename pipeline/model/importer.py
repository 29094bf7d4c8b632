"""Import the authors' released checkpoints (whole pickled modules, or state dicts) without their code.

`torch.load(weights_only=True)` refuses the classes a pickled module names (`modules.SpeechEncoder`,
`torch.nn.modules.conv.Conv1d`, ...). We register an inert stand-in class under each of those names:
the restricted unpickler then only creates stand-ins and hands them their saved attribute dict, so no
code of the authors, nor any other callable, ever runs. From the stand-ins' `_parameters`/`_buffers`/
`_modules` we rebuild the state dict in the authors' key layout, then rename the keys to ours.

`python -m pipeline.commands.importer release=DIR out=DIR` converts a whole release folder (pipeline.model.release).
"""
from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import torch
from torch import nn

from pipeline.errors import UserError
from pipeline.limits import check_file

log = logging.getLogger(__name__)

# Only class paths of nn modules (torch's own or the authors' `modules.py`) get a stand-in.
_STAND_IN_PATTERN = re.compile(r"^(modules|torch\.nn\.modules(\.\w+)*)\.[A-Za-z_]\w*$")


class StandIn:
    """Inert placeholder for a pickled module: keeps its attribute dict, runs nothing."""

    class_path = "?"

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, tuple) and len(state) == 2:
            state = state[0]
        self.state = dict(state or {})


def _stand_in(path: str) -> type:
    """A StandIn subclass that remembers which class it replaces."""
    return type(path.rsplit(".", 1)[-1], (StandIn,), {"class_path": path})


@dataclass
class AuthorsCheckpoint:
    """What an authors' checkpoint holds: its top class (None for a plain state dict), tensors, module info."""

    class_path: str | None
    state_dict: dict[str, torch.Tensor]
    modules: dict[str, tuple[str, dict[str, Any]]] = field(default_factory=dict)  # prefix -> (class, plain attrs)


def _flatten(obj: StandIn, prefix: str, out: dict[str, torch.Tensor],
             modules: dict[str, tuple[str, dict[str, Any]]]) -> None:
    """Collect parameters and persistent buffers of a stand-in tree under dotted keys (as state_dict does)."""
    state = getattr(obj, "state", {})
    plain = {k: v for k, v in state.items() if isinstance(v, (int, float, str, bool, tuple)) and not k.startswith("_")}
    modules[prefix.rstrip(".")] = (obj.class_path, plain)
    skip = set(state.get("_non_persistent_buffers_set", ()) or ())
    for group in ("_parameters", "_buffers"):
        for name, tensor in (state.get(group) or {}).items():
            if tensor is not None and name not in skip:
                out[prefix + name] = tensor.detach()
    for name, child in (state.get("_modules") or {}).items():
        if isinstance(child, StandIn):
            _flatten(child, f"{prefix}{name}.", out, modules)


def read_checkpoint(path: str | Path) -> AuthorsCheckpoint:
    """Safely load an authors' checkpoint (pickled module or state dict), tensors on the CPU."""
    path = Path(path)
    if not path.is_file():
        raise UserError("checkpoint not found", path)
    check_file(path, "checkpoint")
    try:
        names = torch.serialization.get_unsafe_globals_in_checkpoint(path)
    except Exception as err:  # not a zip-format torch file
        raise UserError(f"not a readable torch checkpoint ({type(err).__name__})", path) from None
    refused = [n for n in names if not _STAND_IN_PATTERN.match(n)]
    if refused:
        raise UserError(f"checkpoint references non-module globals, refusing to load: {', '.join(refused)}", path)
    stand_ins = [(_stand_in(n), n) for n in names]
    try:
        with torch.serialization.safe_globals(stand_ins):
            obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise UserError(f"cannot unpickle safely: {str(err).splitlines()[0]}", path) from None
    if isinstance(obj, StandIn):
        state: dict[str, torch.Tensor] = {}
        modules: dict[str, tuple[str, dict[str, Any]]] = {}
        _flatten(obj, "", state, modules)
        return AuthorsCheckpoint(obj.class_path, state, modules)
    if isinstance(obj, Mapping) and all(isinstance(v, torch.Tensor) for v in obj.values()):
        return AuthorsCheckpoint(None, {k: v.detach() for k, v in obj.items()})
    raise UserError(f"expected a pickled module or a state dict, found {type(obj).__name__}", path)


# Authors' key prefix -> ours, per module (docs/authors.md, "Network" and the authors' module attribute names).
SPEECH_KEYS = {
    "layer0.": "frame_conv.",
    "layer1.": "context_conv.",
    "layer2.": "proj.",
}
STYLE_KEYS = {
    "encoder.convs.0.conv.": "conv1.",
    "encoder.convs.2.": "norm1.",
    "encoder.convs.4.conv.": "conv2.",
    "encoder.convs.6.": "norm2.",
    "encoder.blocks.0.attention.multi_head_attention.": "attn.",
    "encoder.blocks.0.attention.layer_norm.": "attn_norm.",
    "encoder.blocks.0.feed_forward.convs.0.conv.": "ff_conv1.",
    "encoder.blocks.0.feed_forward.convs.2.conv.": "ff_conv2.",
    "encoder.blocks.0.feed_forward.layer_norm.": "ff_norm.",
}
DECODER_KEYS = {
    "recurrent_decoder.layer0.": "decoder.inp.",
    "recurrent_decoder.layer1.": "decoder.gru.",
    "recurrent_decoder.layer2.": "decoder.out.",
    "cell_state_encoder.layer0.": "initializer.fc1.",
    "cell_state_encoder.layer1.": "initializer.fc2.",
    "cell_state_encoder.layer2.": "initializer.fc3.",
}


def map_keys(state: Mapping[str, torch.Tensor], table: Mapping[str, str],
             source: str | Path | None = None) -> dict[str, torch.Tensor]:
    """Rename authors' keys to ours by prefix; an unknown key is an error (not silently dropped)."""
    out = {}
    for key, value in state.items():
        prefix = next((p for p in table if key.startswith(p)), None)
        if prefix is None:
            raise UserError(f"unexpected key {key!r} for this module", source)
        out[table[prefix] + key[len(prefix):]] = value
    return out


def check_shapes(module: nn.Module, state: Mapping[str, torch.Tensor], table: Mapping[str, str],
                 source: str | Path | None = None) -> dict[str, torch.Tensor]:
    """The authors' tensors under our keys, checked: every key of `module`, its shape, finite values."""
    mapped = map_keys(state, table, source)
    own = module.state_dict()
    missing = sorted(set(own) - set(mapped))
    if missing:
        raise UserError(f"checkpoint lacks {len(missing)} tensors, e.g. {missing[0]!r}", source)
    extra = sorted(set(mapped) - set(own))
    if extra:
        raise UserError(f"checkpoint has tensors this model lacks, e.g. {extra[0]!r}", source)
    for key, value in mapped.items():
        if tuple(value.shape) != tuple(own[key].shape):
            raise UserError(f"{key}: shape {tuple(value.shape)} in the checkpoint, "
                            f"{tuple(own[key].shape)} in the model "
                            "(check the model config)", source)
    # NaN weights would generate NaN motion without a word (as generation's own loader refuses them)
    bad = [k for k, v in mapped.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise UserError(f"checkpoint weights hold NaN or infinite values ({bad[0]})", source)
    return mapped


def load_mapped(module: nn.Module, state: Mapping[str, torch.Tensor], table: Mapping[str, str],
                source: str | Path | None = None) -> None:
    """Map authors' keys and load them into `module`, checking that every key and shape matches."""
    mapped = check_shapes(module, state, table, source)
    own = module.state_dict()
    module.load_state_dict({k: v.to(own[k].dtype) for k, v in mapped.items()}, strict=True)


def _load(path: str | Path, module: nn.Module, table: Mapping[str, str]) -> AuthorsCheckpoint:
    ckpt = read_checkpoint(path)
    load_mapped(module, ckpt.state_dict, table, path)
    log.info("imported %d tensors from %s (%s)", len(ckpt.state_dict), path, ckpt.class_path or "state dict")
    return ckpt


def check_speech_padding(ckpt: AuthorsCheckpoint, path: str | Path) -> None:
    """UserError unless the speech encoder's context convolution pads by replication, as ours does."""
    conv = ckpt.modules.get("layer1")
    if conv is not None and conv[1].get("padding_mode", "replicate") != "replicate":
        raise UserError(f"speech encoder uses padding_mode {conv[1]['padding_mode']!r}; ours replicates", path)


def import_speech_encoder(path: str | Path, module: nn.Module) -> AuthorsCheckpoint:
    """Load the authors' speech_encoder.pt into our SpeechEncoder."""
    ckpt = _load(path, module, SPEECH_KEYS)
    check_speech_padding(ckpt, path)
    return ckpt


def import_style_encoder(path: str | Path, module: nn.Module) -> AuthorsCheckpoint:
    """Load the authors' style_encoder.pt (attention variant, VAE) into our StyleEncoder."""
    return _load(path, module, STYLE_KEYS)


def import_decoder(path: str | Path, module: nn.Module) -> AuthorsCheckpoint:
    """Load the authors' decoder.pt ('normal' recurrent decoder) into our GestureGenerator."""
    return _load(path, module, DECODER_KEYS)
