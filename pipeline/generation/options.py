"""The generation options' numbers (conf/generate/default.yaml), checked once where the options are made, so that
`temperature=abc` or `seed=1.5` is one line naming the key instead of a traceback, or a silent truncation, later."""
from __future__ import annotations

import math
from typing import Any, Mapping

from omegaconf import DictConfig, OmegaConf

from pipeline.errors import UserError

# dotted key -> (kind, lowest, highest, null allowed); bounds inclusive, None open. The bounds are where a value
# stops meaning anything (a negative temperature or sample count), not taste.
SEED_MAX = 2**32 - 1  # numpy's and torch's seed range
NUMBERS: dict[str, tuple[type, float | None, float | None, bool]] = {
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
_MISSING = object()


def _lookup(tree: Mapping[str, Any], key: str) -> Any:
    node: Any = tree
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return _MISSING
        node = node[part]
    return node


def _bad(key: str, kind: type, lowest: float | None, highest: float | None, nullable: bool, value: Any) -> str:
    what = "an integer" if kind is int else "a finite number"
    if lowest is not None and highest is not None:
        what += f" in {lowest}..{highest}"
    elif lowest is not None:
        what += f" >= {lowest}"
    return f"generate.{key} must be {what}{' or null' if nullable else ''}, got {value!r}"


def check_options(options: DictConfig | Mapping[str, Any]) -> None:
    """Raise a one-line UserError for the first numeric generation option of the wrong kind or out of range."""
    tree = OmegaConf.to_container(options, resolve=False) if isinstance(options, DictConfig) else options
    for key, (kind, lowest, highest, nullable) in NUMBERS.items():
        value = _lookup(tree, key)
        if value is _MISSING or (value is None and nullable):
            continue
        # bool is an int to Python; a float with an integer value (2.0) is still not an integer option
        ok = not isinstance(value, bool) and isinstance(value, (int, float) if kind is float else int)
        if ok and kind is float:
            ok = math.isfinite(value)
        if ok:
            ok = (lowest is None or value >= lowest) and (highest is None or value <= highest)
        if not ok:
            raise UserError(_bad(key, kind, lowest, highest, nullable, value))
