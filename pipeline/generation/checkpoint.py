"""Reading a trained ZeroEGGS checkpoint (docs/ARCHITECTURE.md, "Checkpoints") for generation."""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pipeline.errors import UserError
from pipeline.model.zeggs import ZeroEGGS, build_model
from pipeline.motion.skeleton import Skeleton

log = logging.getLogger(__name__)

REQUIRED_KEYS = ("model", "skeleton")


@dataclass
class Loaded:
    """A model ready for inference, with the skeleton it was trained on and where it came from."""

    model: ZeroEGGS
    skeleton: Skeleton
    model_cfg: dict[str, Any]
    path: Path


def model_config(ckpt: dict[str, Any]) -> dict[str, Any]:
    """The model config with n_joints, audio_dim and dt, from either checkpoint layout.

    docs/ARCHITECTURE.md puts them all in `model_cfg`; pipeline.train writes the model node as
    `model_config` with n_joints, audio_dim and dt beside it at the top level.
    """
    if "model_cfg" in ckpt:
        return dict(ckpt["model_cfg"])
    cfg = dict(ckpt["model_config"])
    for key in ("n_joints", "audio_dim", "dt"):
        if key in ckpt:
            cfg[key] = ckpt[key]
    return cfg


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> Loaded:
    """Load `model`, `model_cfg` and `skeleton` from a checkpoint (weights_only); UserError if unusable."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.is_file():
        raise UserError("checkpoint not found (train it first: `dvc repro`, or pass checkpoint=PATH)", path)
    try:
        ckpt = torch.load(path, map_location=device, weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt or foreign file
        raise UserError(f"cannot read checkpoint ({str(err).splitlines()[0][:120]})", path) from None
    if not isinstance(ckpt, dict) or any(k not in ckpt for k in REQUIRED_KEYS) or not (
            "model_cfg" in ckpt or "model_config" in ckpt):
        have = sorted(ckpt) if isinstance(ckpt, dict) else type(ckpt).__name__
        raise UserError(f"not a ZeroEGGS checkpoint: needs model, model_cfg, skeleton; has {have}", path)
    cfg = model_config(ckpt)
    sk = ckpt["skeleton"]
    skeleton = Skeleton(list(sk["names"]), np.asarray(sk["parents"]), np.asarray(sk["offsets"], dtype=np.float64))
    try:
        model = build_model(cfg, dt=float(cfg.get("dt", 1.0 / 60.0)))
        model.load_state_dict(ckpt["model"])
    except (KeyError, RuntimeError, ValueError, TypeError) as err:
        raise UserError(f"checkpoint does not match the model code ({str(err).splitlines()[0][:120]})", path) from None
    if model.layout.n_joints != skeleton.num_joints:
        raise UserError(f"checkpoint model has {model.layout.n_joints} joints, its skeleton {skeleton.num_joints}",
                        path)
    model.to(device).eval()
    log.info("loaded %s (%d joints, style dim %d)", path, skeleton.num_joints, model.style_dim)
    return Loaded(model, skeleton, cfg, path)
