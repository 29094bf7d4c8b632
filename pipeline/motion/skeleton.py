"""Skeletons: names, parents and offsets, and the left/right joint map derived from joint names."""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Sequence

import numpy as np

# Left/right naming conventions met in mocap skeletons, tried in order; each maps a name to its twin.
_SIDE_PATTERNS: tuple[tuple[re.Pattern[str], str, str], ...] = (
    (re.compile(r"Left"), "Left", "Right"),
    (re.compile(r"Right"), "Right", "Left"),
    (re.compile(r"left"), "left", "right"),
    (re.compile(r"right"), "right", "left"),
    (re.compile(r"([_.\-])L$"), "L", "R"),
    (re.compile(r"([_.\-])R$"), "R", "L"),
    (re.compile(r"([_.\-])l$"), "l", "r"),
    (re.compile(r"([_.\-])r$"), "r", "l"),
    (re.compile(r"^L(?=[A-Z_])"), "L", "R"),
    (re.compile(r"^R(?=[A-Z_])"), "R", "L"),
)


@dataclass(frozen=True)
class Skeleton:
    """A joint hierarchy: names, parent indices (-1 for the root, parents first) and rest offsets (J, 3)."""

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "parents", np.asarray(self.parents, dtype=np.int64))
        object.__setattr__(self, "offsets", np.asarray(self.offsets, dtype=np.float64))

    @property
    def num_joints(self) -> int:
        """Number of joints."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the joint called `name`."""
        return self.names.index(name)

    def mirror_indices(self) -> np.ndarray:
        """For each joint, the index of its left/right twin (itself for centre joints)."""
        return mirror_indices(self.names)


def _twin_name(name: str) -> str | None:
    for pattern, side, other in _SIDE_PATTERNS:
        m = pattern.search(name)
        if m:
            start = m.end() - len(side)
            return name[:start] + other + name[m.end():]
    return None


def mirror_indices(names: Sequence[str]) -> np.ndarray:
    """Map each joint to its left/right twin by name (Left*/Right*, *_L/*_R, L*/R*); centre joints map to themselves."""
    lookup = {n: i for i, n in enumerate(names)}
    out = np.arange(len(names))
    for i, name in enumerate(names):
        twin = _twin_name(name)
        if twin is not None and twin in lookup:
            out[i] = lookup[twin]
    if not np.array_equal(out[out], np.arange(len(names))):
        raise ValueError("left/right map derived from the joint names is not symmetric")
    return out
