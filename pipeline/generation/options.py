"""The generation options' numbers (conf/generate/default.yaml), checked where the options are composed
(`generate_options`) and where a Generator takes them (the Python API, the stages)."""
from __future__ import annotations

from typing import Any, Mapping

from omegaconf import DictConfig

from pipeline.config_numbers import SEED_MAX, Spec, check_numbers

# dotted key -> (kind, lowest, highest, null allowed): pipeline.config_numbers
NUMBERS: dict[str, Spec] = {
    "temperature": (float, 0, None, False),
    "latent_temperature": (float, 0, None, False),
    "seed": (int, 0, SEED_MAX, False),
    "samples": (int, 1, None, False),
    "blend_seconds": (float, 0, None, False),
    "blend_in_seconds": (float, 0, None, False),
    "min_style_frames": (int, 1, None, False),
    "chunk_frames": (int, 1, None, False),
    "precision_digits": (int, 0, 15, False),
    "label_window": (int, 1, None, False),
    "threads": (int, 1, None, True),
    "loop_threads": (int, 1, None, True),
    "streams": (int, 1, None, True),
    "pca.component": (int, 0, None, True),
    "pca.amount": (float, None, None, False),
    "foot_lock.contact_height": (float, 0, None, False),
    "foot_lock.contact_speed": (float, 0, None, False),
    "foot_lock.max_drift": (float, 0, None, False),
    "foot_lock.blend_s": (float, 0, None, False),
    "foot_lock.step_lift": (float, 0, None, False),
    "foot_lock.root_drift_s": (float, 0, None, False),
    "stage.workers": (int, 1, None, False),
    "stage.seeds": (int, 1, None, False),
    "stage.temperature": (float, 0, None, False),
    "stage.style_max_frames": (int, 1, None, False),
}


def check_options(options: DictConfig | Mapping[str, Any]) -> None:
    """Raise a one-line UserError for the first numeric generation option of the wrong kind or out of range."""
    check_numbers(options, NUMBERS, "generate")
