"""Numeric config values checked against a table of kinds and ranges, so that `train.iters=abc` or
`generate.seed=1.5` is one line naming the key instead of a traceback, or a silent truncation, later."""
from __future__ import annotations

import math
from typing import Any, Iterable, Mapping

from omegaconf import DictConfig, OmegaConf

from pipeline.errors import UserError

# (kind, lowest, highest, null allowed): kind int or float, bounds inclusive (None: open). A table's bounds are
# where a value stops meaning anything (a negative sample count), not taste.
Spec = tuple[type, "float | None", "float | None", bool]
SEED_MAX = 2**32 - 1  # numpy's and torch's seed range
MISSING = object()  # what `lookup` returns for an absent key


def lookup(tree: Mapping[str, Any], key: str) -> Any:
    """The value at the dotted `key` of a nested mapping, or MISSING."""
    node: Any = tree
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return MISSING
        node = node[part]
    return node


def number_problem(key: str, value: Any, spec: Spec, written: str | None = None) -> str | None:
    """What is wrong with `value` for the option `key` of kind and range `spec`, or None when it is fine.

    `written`: the text the value was read from, quoted in the message instead of the value."""
    kind, lowest, highest, nullable = spec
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


def raise_first(problems: Iterable[str | None]) -> None:
    """Raise the first of `problems` (None where a value is fine) as a one-line UserError."""
    for problem in problems:
        if problem:
            raise UserError(problem)


def check_numbers(options: DictConfig | Mapping[str, Any], table: Mapping[str, Spec], prefix: str) -> None:
    """Raise a one-line UserError (`prefix.key must be ...`) for the first value of `table` that breaks its spec;
    keys absent from `options` (configs written before the key existed) are left alone."""
    tree = OmegaConf.to_container(options, resolve=False) if isinstance(options, DictConfig) else options
    for key, spec in table.items():
        value = lookup(tree, key)
        problem = None if value is MISSING else number_problem(key, value, spec)
        if problem:
            raise UserError(f"{prefix}.{problem}")
