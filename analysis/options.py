"""Analysis options: conf/stats/paper.yaml's `analysis` (its one source: no defaults here)."""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Mapping

from analysis.errors import UserError

CORRECTIONS = ("when_violated", "always", "never")
ADJUSTS = ("tukey", "holm", "bonferroni", "none")
INCOMPLETE = ("exclude", "error")


@dataclass(frozen=True)
class Options:
    """How the ratings are analysed (see conf/stats/paper.yaml for the meaning of each field)."""

    normality_alpha: float
    sphericity_alpha: float
    sphericity_correction: str
    p_adjust: str
    incomplete: str
    rank_digits: int
    system_order: tuple[str, ...]
    style_order: tuple[str, ...]
    studies_short: Mapping[str, str]

    def __post_init__(self) -> None:
        for name, allowed in (("sphericity_correction", CORRECTIONS), ("p_adjust", ADJUSTS),
                              ("incomplete", INCOMPLETE)):
            if getattr(self, name) not in allowed:
                raise UserError(f"{name} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        for name in ("normality_alpha", "sphericity_alpha"):
            if not 0.0 < float(getattr(self, name)) < 1.0:
                raise UserError(f"{name} must lie in (0, 1), got {getattr(self, name)!r}")


def options_from_mapping(cfg: Mapping[str, Any] | None, **overrides: Any) -> Options:
    """Build Options from a mapping such as params.yaml's `stats.analysis` (every field), then apply non-None
    overrides."""
    known = {f.name for f in fields(Options)}
    values: dict[str, Any] = {}
    for key, value in dict(cfg or {}).items():
        if key not in known:
            raise UserError(f"unknown analysis option {key!r}")
        values[key] = value
    values.update({k: v for k, v in overrides.items() if v is not None})
    missing = sorted(known - set(values))
    if missing:
        raise UserError(f"analysis options lack {', '.join(missing)} (conf/stats/paper.yaml has them all)")
    for key in ("system_order", "style_order"):
        if key in values:
            values[key] = tuple(str(v) for v in values[key])
    if "studies_short" in values:
        values["studies_short"] = {str(k): str(v) for k, v in dict(values["studies_short"]).items()}
    return Options(**values)
