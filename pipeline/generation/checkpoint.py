"""The checkpoint file (docs/ARCHITECTURE.md, "Checkpoints"): written atomically by training, read back whole to
resume it, and loaded as a checked model for generation."""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from pipeline.errors import UserError, reason
from pipeline.io import atomic_path
from pipeline.limits import check_file
from pipeline.model.zeggs import ZeroEGGS, build_model
from pipeline.motion.skeleton import Skeleton

log = logging.getLogger(__name__)

REQUIRED_KEYS = ("model", "skeleton")
# The feature settings a model was trained with (conf/audio, conf/features): generation computes its inputs
# with these, never with today's conf/, so a checkpoint always hears and poses as in training.
SETTINGS = ("audio", "features")


@dataclass
class Loaded:
    """A model ready for inference, with the skeleton it was trained on and where it came from."""

    model: ZeroEGGS
    skeleton: Skeleton
    model_cfg: dict[str, Any]
    path: Path
    audio: dict[str, Any]         # the `audio` settings of its training (speech features)
    features: dict[str, Any]      # the `features` settings of its training (pose features, gaze distance)


def model_config(ckpt: dict[str, Any]) -> dict[str, Any]:
    """The model config with n_joints, audio_dim and dt, from either checkpoint layout.

    docs/ARCHITECTURE.md puts them all in `model_cfg`; the train stage (pipeline.model.training) writes the model
    node as `model_config` with n_joints, audio_dim and dt beside it at the top level.
    """
    if "model_cfg" in ckpt:
        return dict(ckpt["model_cfg"])
    cfg = dict(ckpt["model_config"])
    for key in ("n_joints", "audio_dim", "dt"):
        if key in ckpt:
            cfg[key] = ckpt[key]
    return cfg


def _skeleton(sk: Any, path: Path) -> Skeleton:
    """The checkpoint's skeleton, checked: unique names, parents before children, finite (J, 3) offsets."""
    try:
        names = [str(n) for n in sk["names"]]
        parents = np.asarray(sk["parents"])
        offsets = np.asarray(sk["offsets"], dtype=np.float64)
    except (KeyError, TypeError, ValueError, IndexError) as err:
        raise UserError(f"checkpoint skeleton is malformed ({reason(err)})", path) from None
    J = len(names)
    if J == 0 or len(set(names)) != J:
        raise UserError("checkpoint skeleton needs unique joint names", path)
    if parents.shape != (J,) or not np.issubdtype(parents.dtype, np.integer) or parents[0] != -1 or bool(
            ((parents[1:] < 0) | (parents[1:] >= np.arange(1, J))).any()):
        raise UserError(f"checkpoint skeleton parents must be {J} integers, -1 first, each before its child", path)
    if offsets.shape != (J, 3) or not np.isfinite(offsets).all():
        raise UserError(f"checkpoint skeleton offsets must be finite, shape ({J}, 3), got {offsets.shape}", path)
    return Skeleton(names, parents.astype(np.int64), offsets)


def _state_dict(state: Any, path: Path) -> dict[str, torch.Tensor]:
    """The weights, checked: a dict of finite tensors (NaN weights would generate NaN motion silently)."""
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise UserError("checkpoint `model` is not a state dict of tensors", path)
    bad = [k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise UserError(f"checkpoint weights hold NaN or infinite values ({bad[0]})", path)
    return state


def check_sizes(cfg: Any, state: dict[str, torch.Tensor]) -> None:
    """ValueError for a model config no set of these weights can fill: a size beyond the weights' total count,
    or more layers than tensors. Building even on the meta device loops once per layer, so a corrupt
    `layers: 10**12` would hang there; every other size is then refused by its shapes, allocating nothing."""
    numel = sum(int(t.numel()) for t in state.values())

    def walk(node: Any, key: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{key}.{k}" if key else str(k))
        elif isinstance(node, int) and not isinstance(node, bool):
            bound = len(state) if key.rsplit(".", 1)[-1] == "layers" else numel
            if node > bound:
                raise ValueError(f"{key} = {node} is more than {bound} weights can hold")

    walk(cfg, "")


def _build(cfg: dict[str, Any], state: dict[str, torch.Tensor], path: Path) -> ZeroEGGS:
    """The model of `cfg` with `state` loaded; built on the meta device first, so that a corrupt config
    (a hidden size of 10**12) is refused by its shapes before any memory is allocated."""
    try:
        dt = float(cfg.get("dt", 1.0 / 60.0))
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive, got {dt}")
        check_sizes(cfg, state)
        with torch.device("meta"):
            probe = build_model(cfg, dt=dt)
        expected = {k: tuple(v.shape) for k, v in probe.state_dict().items()}
        got = {k: tuple(v.shape) for k, v in state.items()}
        if expected != got:
            diff = sorted(set(expected.items()) ^ set(got.items()))[0][0]
            raise ValueError(f"weights disagree with model_cfg at {diff!r}")
        model = build_model(cfg, dt=dt)
        model.load_state_dict(state)
    except (KeyError, RuntimeError, ValueError, TypeError, AttributeError, OverflowError, ZeroDivisionError,
            MemoryError, AssertionError) as err:  # the model code asserts on impossible sizes
        raise UserError(f"checkpoint does not match the model code ({reason(err)})",
                        path) from None
    return model


def save_checkpoint(path: Path, state: Mapping[str, Any]) -> None:
    """Write a checkpoint atomically: a kill mid-write leaves the previous file intact."""
    with atomic_path(path) as tmp:
        torch.save(dict(state), tmp)


def read_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> dict[str, Any]:
    """Everything a checkpoint file holds (state dicts and plain values only: weights_only); UserError if unreadable."""
    check_file(path, "checkpoint")
    try:
        # weights_only: a checkpoint is data, never code (a pickle's __reduce__ payload is refused unrun)
        return torch.load(path, map_location=device, weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt or foreign file
        raise UserError(f"cannot read checkpoint ({reason(err)})", path) from None


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> Loaded:
    """Load `model`, `model_cfg` and `skeleton` from a checkpoint (weights_only); UserError if unusable."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.is_file():
        raise UserError("checkpoint not found (train it first: `dvc repro`, or pass checkpoint=PATH)", path)
    ckpt = read_checkpoint(path, device)
    if not isinstance(ckpt, dict) or any(k not in ckpt for k in REQUIRED_KEYS) or not (
            "model_cfg" in ckpt or "model_config" in ckpt):
        have = sorted(map(str, ckpt)) if isinstance(ckpt, dict) else type(ckpt).__name__
        raise UserError(f"not a ZeroEGGS checkpoint: needs model, model_cfg, skeleton; has {have}", path)
    try:
        cfg = model_config(ckpt)
    except (TypeError, ValueError, KeyError) as err:
        raise UserError(f"checkpoint model config is malformed ({reason(err)})", path) from None
    settings = {k: ckpt.get(k) for k in SETTINGS}
    missing = [k for k, v in settings.items() if not isinstance(v, dict)]
    if missing:
        raise UserError(f"checkpoint has no `{missing[0]}` settings (those of its training); retrain it, or "
                        "re-import the release with `python -m pipeline.commands.importer`", path)
    skeleton = _skeleton(ckpt["skeleton"], path)
    model = _build(cfg, _state_dict(ckpt["model"], path), path)
    if model.layout.n_joints != skeleton.num_joints:
        raise UserError(f"checkpoint model has {model.layout.n_joints} joints, its skeleton {skeleton.num_joints}",
                        path)
    model.to(device).eval()
    log.info("loaded %s (%d joints, style dim %d)", path, skeleton.num_joints, model.style_dim)
    return Loaded(model, skeleton, cfg, path, dict(settings["audio"]), dict(settings["features"]))
