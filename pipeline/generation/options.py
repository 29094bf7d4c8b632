"""The generation options' numbers (conf/generate/default.yaml), checked where the options are composed
(`generate_options`) and where a Generator takes them (the Python API, the stages), so that `temperature=abc` or
`seed=1.5` is one line naming the key instead of a traceback, or a silent truncation, later."""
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


def number_problem(key: str, value: Any, written: str | None = None) -> str | None:
    """What is wrong with `value` for the numeric option `key` (a key of NUMBERS), or None when it is fine.

    `written`: the text the value was read from, quoted in the message instead of the value."""
    kind, lowest, highest, nullable = NUMBERS[key]
    if value is None and nullable:
        return None
    # bool is an int to Python; a float with an integer value (2.0) is still not an integer option
    ok = not isinstance(value, bool) and isinstance(value, (int, float) if kind is float else int)
    if ok and kind is float:
        ok = math.isfinite(value)
    if ok and (lowest is None or value >= lowest) and (highest is None or value <= highest):
        return None
    what = "an integer" if kind is int else "a finite number"
    if lowest is not None and highest is not None:
        what += f" in {lowest}..{highest}"
    elif lowest is not None:
        what += f" >= {lowest}"
    return f"{key} must be {what}{' or null' if nullable else ''}, got {value if written is None else written!r}"


def check_options(options: DictConfig | Mapping[str, Any]) -> None:
    """Raise a one-line UserError for the first numeric generation option of the wrong kind or out of range."""
    tree = OmegaConf.to_container(options, resolve=False) if isinstance(options, DictConfig) else options
    for key in NUMBERS:
        value = _lookup(tree, key)
        problem = None if value is _MISSING else number_problem(key, value)
        if problem:
            raise UserError(f"generate.{problem}")
