"""Analysis options: the defaults here are conf/stats/paper.yaml's `analysis` group (a test keeps them equal)."""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from analysis.errors import UserError

CORRECTIONS = ("when_violated", "always", "never")
ADJUSTS = ("tukey", "holm", "bonferroni", "none")
INCOMPLETE = ("exclude", "error")


@dataclass(frozen=True)
class Options:
    """How the ratings are analysed (see conf/stats/paper.yaml for the meaning of each field)."""

    normality_alpha: float = 0.05
    sphericity_alpha: float = 0.05
    sphericity_correction: str = "when_violated"
    p_adjust: str = "tukey"
    incomplete: str = "exclude"
    rank_digits: int = 8
    system_order: tuple[str, ...] = ("GT", "MM", "ZEGGS", "MG")
    style_order: tuple[str, ...] = ("Happy", "Sad", "Relaxed", "Old", "Angry", "Speech")
    studies_short: Mapping[str, str] = field(default_factory=lambda: {
        "naturalness": "Nat.", "appropriateness": "Appr.", "style": "Style"})

    def __post_init__(self) -> None:
        for name, allowed in (("sphericity_correction", CORRECTIONS), ("p_adjust", ADJUSTS),
                              ("incomplete", INCOMPLETE)):
            if getattr(self, name) not in allowed:
                raise UserError(f"{name} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        for name in ("normality_alpha", "sphericity_alpha"):
            if not 0.0 < float(getattr(self, name)) < 1.0:
                raise UserError(f"{name} must lie in (0, 1), got {getattr(self, name)!r}")


def options_from_mapping(cfg: Mapping[str, Any] | None, **overrides: Any) -> Options:
    """Build Options from a mapping such as params.yaml's `stats.analysis`, then apply non-None overrides."""
    known = {f.name for f in fields(Options)}
    values: dict[str, Any] = {}
    for key, value in dict(cfg or {}).items():
        if key not in known:
            raise UserError(f"unknown analysis option {key!r}")
        values[key] = value
    values.update({k: v for k, v in overrides.items() if v is not None})
    for key in ("system_order", "style_order"):
        if key in values:
            values[key] = tuple(str(v) for v in values[key])
    if "studies_short" in values:
        values["studies_short"] = {str(k): str(v) for k, v in dict(values["studies_short"]).items()}
    return Options(**values)


def load_params_section(path: str | Path, key: str) -> dict[str, Any]:
    """Read a dotted section (e.g. `stats.analysis`) of a params.yaml as plain Python containers."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise UserError(f"cannot read parameters: {err}".splitlines()[0], path) from None
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise UserError(f"no `{key}` section", path)
        node = node[part]
    if not isinstance(node, dict):
        raise UserError(f"`{key}` is not a mapping", path)
    return node
