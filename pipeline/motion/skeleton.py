"""Skeletons and what joint names say: names, parents and offsets; the side (left/right) and mirror twin of a
joint; its body part (spine/head, arms, hands, fingers, legs), the wrists and the feet."""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from pipeline.errors import UserError

# Left/right markers met in mocap joint names, tried in order on the name without its namespace prefix
# (mixamorig:LeftArm -> LeftArm): (pattern of the marker, its side, how the twin joint spells it). This one
# table decides both the side of a joint and its mirror twin.
_SIDE_MARKERS: tuple[tuple[re.Pattern[str], str, str], ...] = (
    (re.compile(r"Left"), "left", "Right"),
    (re.compile(r"Right"), "right", "Left"),
    (re.compile(r"left"), "left", "right"),
    (re.compile(r"right"), "right", "left"),
    (re.compile(r"LEFT"), "left", "RIGHT"),
    (re.compile(r"RIGHT"), "right", "LEFT"),
    (re.compile(r"(?<=[_.\-])L$"), "left", "R"),
    (re.compile(r"(?<=[_.\-])R$"), "right", "L"),
    (re.compile(r"(?<=[_.\-])l$"), "left", "r"),
    (re.compile(r"(?<=[_.\-])r$"), "right", "l"),
    (re.compile(r"^L(?=[A-Z_])"), "left", "R"),
    (re.compile(r"^R(?=[A-Z_])"), "right", "L"),
    (re.compile(r"^l(?=_)"), "left", "r"),
    (re.compile(r"^r(?=_)"), "right", "l"),
)

BODY_PARTS = ("spine_head", "arms", "hands", "fingers", "legs")

# Keyword -> body part, tried in this order so that "RightHandIndex1" is a finger before it is a hand and
# "RightForeArm" an arm; a joint that matches nothing inherits its parent's part.
_PART_KEYWORDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("fingers", ("thumb", "index", "middle", "ring", "pinky", "pinkie", "finger", "metacarpal")),
    ("hands", ("hand", "wrist", "palm")),
    ("arms", ("shoulder", "clavicle", "collar", "arm", "elbow")),
    ("legs", ("upleg", "thigh", "leg", "knee", "shin", "calf", "foot", "ankle", "toe", "heel", "hipjoint")),
    ("spine_head", ("hips", "pelvis", "root", "spine", "chest", "back", "torso", "neck", "head", "jaw")),
)
_FOOT_KEYWORDS = ("foot", "ankle", "toe", "heel")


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


def _split_namespace(name: str) -> tuple[str, str]:
    """(namespace prefix with its separator, bare joint name): mixamorig:LeftArm -> ("mixamorig:", "LeftArm")."""
    cut = max(name.rfind(":"), name.rfind("|")) + 1
    return name[:cut], name[cut:]


def _side_marker(name: str) -> tuple[re.Match[str], str, str] | None:
    """The first left/right marker in the bare joint name: (its match, its side, the twin's spelling)."""
    base = _split_namespace(name)[1]
    for pattern, side, other in _SIDE_MARKERS:
        m = pattern.search(base)
        if m:
            return m, side, other
    return None


def side_of(name: str) -> str | None:
    """'left', 'right' or None (a centre joint) from a joint name (Left*/Right*, *_L/*_R, L*/R* before a capital)."""
    found = _side_marker(name)
    return None if found is None else found[1]


def _twin_name(name: str) -> str | None:
    """The name of the joint's mirror twin (its side marker swapped), or None for a centre joint."""
    found = _side_marker(name)
    if found is None:
        return None
    m, _, other = found
    prefix, base = _split_namespace(name)
    return prefix + base[:m.start()] + other + base[m.end():]


def _unsided(name: str) -> str:
    """The bare joint name without its side marker and the separator beside it, lower case (LeftArm -> arm)."""
    base = _split_namespace(name)[1]
    found = _side_marker(name)
    if found is not None:
        m = found[0]
        base = base[:m.start()].rstrip("_.-") + base[m.end():].lstrip("_.-")
    return base.lower()


def side_pair(names: Sequence[str], stem: str) -> tuple[int, int] | None:
    """The left and the right joint whose name is `stem` plus a side marker (Arm: LeftArm, RightArm), if both exist."""
    found: dict[str, int] = {}
    for j, name in enumerate(names):
        side = side_of(name)
        if side is not None and side not in found and _unsided(name) == stem.lower():
            found[side] = j
    return (found["left"], found["right"]) if len(found) == 2 else None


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


# ------------------------------------------------------------------------ body parts from joint names

def _plain(name: str) -> str:
    """Joint name without a namespace prefix (mixamorig:Hips -> hips), lower case."""
    return _split_namespace(name)[1].lower()


def body_part_of(names: Sequence[str], parents: Sequence[int] | None = None) -> list[str]:
    """Body part of every joint (one of BODY_PARTS), from name keywords; unmatched joints inherit the parent's."""
    out: list[str] = []
    for j, name in enumerate(names):
        plain = _plain(name)
        part = next((p for p, keys in _PART_KEYWORDS if any(k in plain for k in keys)), None)
        if part is None:
            parent = -1 if parents is None else int(parents[j])
            part = out[parent] if 0 <= parent < j else "spine_head"
        out.append(part)
    return out


def body_parts(names: Sequence[str], parents: Sequence[int] | None = None) -> dict[str, np.ndarray]:
    """Joint indices per body part, for parts that have at least one joint."""
    part = np.array(body_part_of(names, parents))
    return {p: np.flatnonzero(part == p) for p in BODY_PARTS if np.any(part == p)}


def upper_body_joints(names: Sequence[str], parents: Sequence[int] | None = None) -> np.ndarray:
    """Spine/head, arm and hand joints (no fingers, whose many joints would outweigh the wrists; no legs)."""
    part = np.array(body_part_of(names, parents))
    return np.flatnonzero(np.isin(part, ["spine_head", "arms", "hands"]))


def hand_joints(names: Sequence[str], parents: Sequence[int] | None = None) -> tuple[int, int]:
    """Indices of the left and right wrist (the first hand joint of each side in file order)."""
    part = body_part_of(names, parents)
    found: dict[str, int] = {}
    for j, name in enumerate(names):
        side = side_of(name)
        if part[j] == "hands" and side is not None and side not in found:
            found[side] = j
    if len(found) < 2:
        raise UserError(f"skeleton has no left and right hand joints (names: {', '.join(names[:8])}, ...)")
    return found["left"], found["right"]


def foot_joints(names: Sequence[str], parents: Sequence[int] | None = None) -> np.ndarray:
    """Indices of foot, ankle, toe and heel joints."""
    part = body_part_of(names, parents)
    return np.array([j for j, n in enumerate(names)
                     if part[j] == "legs" and any(k in _plain(n) for k in _FOOT_KEYWORDS)], dtype=np.int64)
