"""The 75-joint ZEGGS skeleton (names and hierarchy of the real dataset) with our own human proportions.

Rest pose: a T-pose in cm, y up, the character facing +z (so its left side is +x), every local rotation the
identity. Bone lengths are those of a person about 1.72 m tall, chosen here (not taken from the dataset); the
left arm and leg are made slightly longer than the right, as real captured skeletons are not symmetric.
The joint order is the dataset's: spine and head, the right arm and hand, the left arm and hand, the right
leg, the left leg; every parent comes before its children.
"""
from __future__ import annotations

import numpy as np

from pipeline.motion.skeleton import Skeleton

# Finger chain of one hand in the right hand's frame (fingers along -x, palm facing -y, thumb toward +z):
# (finger, offset of joint 1 from the wrist, lengths of the three following segments).
_FINGERS: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float]], ...] = (
    ("Thumb", (-2.6, -1.4, 2.9), (3.6, 3.1, 2.6)),
    ("Index", (-9.4, 0.0, 2.4), (4.1, 2.6, 2.2)),
    ("Middle", (-9.6, 0.0, 0.3), (4.5, 2.9, 2.3)),
    ("Ring", (-9.1, -0.1, -1.7), (4.2, 2.7, 2.2)),
    ("Pinky", (-8.3, -0.3, -3.6), (3.3, 2.1, 1.9)),
)

# Central chain: (name, parent, offset).
_CENTRE: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("Hips", None, (0.0, 0.0, 0.0)),  # the root's rest height is set by `hips_height` below
    ("Spine", "Hips", (0.0, 7.5, -1.2)),
    ("Spine1", "Spine", (0.0, 9.0, 0.0)),
    ("Spine2", "Spine1", (0.0, 10.0, 0.4)),
    ("Spine3", "Spine2", (0.0, 10.5, 0.6)),
    ("Neck", "Spine3", (0.0, 13.0, 0.8)),
    ("Neck1", "Neck", (0.0, 4.5, 0.6)),
    ("Head", "Neck1", (0.0, 4.8, 0.6)),
    ("HeadEnd", "Head", (0.0, 15.5, 1.0)),
)

# Per side: scale of the arm and leg bones (left slightly longer) and the x sign (left is +x).
_SIDES: dict[str, tuple[float, float]] = {"Right": (-1.0, 1.0), "Left": (1.0, 1.02)}


def _arm(side: str) -> list[tuple[str, str, tuple[float, float, float]]]:
    """Shoulder, arm, hand and finger joints of one side, in the dataset's order."""
    sx, scale = _SIDES[side]
    s = side
    out = [
        (f"{s}Shoulder", "Spine3", (sx * 3.0, 8.6, 0.9)),
        (f"{s}Arm", f"{s}Shoulder", (sx * 13.8 * scale, 0.2, -1.0)),
        (f"{s}ForeArm", f"{s}Arm", (sx * 28.5 * scale, 0.0, 0.0)),
        (f"{s}Hand", f"{s}ForeArm", (sx * 25.0 * scale, 0.0, 0.0)),
    ]
    for finger, base, lengths in _FINGERS:
        out.append((f"{s}Hand{finger}1", f"{s}Hand", (-sx * base[0] * scale, base[1], base[2])))
        # The thumb points forward as well as outward; the other fingers run along the hand.
        direction = np.array([0.75, 0.0, 0.66]) if finger == "Thumb" else np.array([1.0, 0.0, 0.0])
        for k, length in enumerate(lengths, start=2):
            x, y, z = direction * length * scale
            out.append((f"{s}Hand{finger}{k}", f"{s}Hand{finger}{k - 1}", (sx * x, y, z)))
    # Zero-length helper joints of the dataset (twist bones), kept at their parents' positions.
    out.append((f"{s}ForeArmEnd", f"{s}Hand", (0.0, 0.0, 0.0)))
    out.append((f"{s}ArmEnd", f"{s}ForeArm", (0.0, 0.0, 0.0)))
    return out


def _leg(side: str) -> list[tuple[str, str, tuple[float, float, float]]]:
    """Hip, knee, ankle and toe joints of one side, in the dataset's order."""
    sx, scale = _SIDES[side]
    s = side
    return [
        (f"{s}UpLeg", "Hips", (sx * 9.2, -6.0, 0.2)),
        (f"{s}Leg", f"{s}UpLeg", (0.0, -44.0 * scale, 0.0)),
        (f"{s}Foot", f"{s}Leg", (0.0, -42.0 * scale, -0.5)),
        (f"{s}ToeBase", f"{s}Foot", (0.0, -6.2, 13.5 * scale)),
        (f"{s}ToeBaseEnd", f"{s}ToeBase", (0.0, 0.0, 7.0 * scale)),
        (f"{s}LegEnd", f"{s}Foot", (0.0, 0.0, 0.0)),
        (f"{s}UpLegEnd", f"{s}Leg", (0.0, 0.0, 0.0)),
    ]


def joint_table() -> list[tuple[str, str | None, tuple[float, float, float]]]:
    """(name, parent name, rest offset) of the 75 joints in the dataset's order."""
    return [*_CENTRE, *_arm("Right"), *_arm("Left"), *_leg("Right"), *_leg("Left")]


def zeggs_skeleton(hips_height: float = 0.0) -> Skeleton:
    """The ZEGGS skeleton in a T-pose; `hips_height` is the root's rest offset above the ground (cm)."""
    table = joint_table()
    names = [name for name, _, _ in table]
    index = {name: i for i, name in enumerate(names)}
    parents = np.array([-1 if parent is None else index[parent] for _, parent, _ in table], dtype=np.int64)
    offsets = np.array([offset for _, _, offset in table], dtype=np.float64)
    offsets[0] = (0.0, hips_height, 0.0)
    return Skeleton(names=tuple(names), parents=parents, offsets=offsets)


def standing_hips_height(skeleton: Skeleton, knee_reach: float) -> float:
    """Hips height (cm) at which each ankle sits `knee_reach` x leg length below its hip joint, plus ankle height."""
    names = list(skeleton.names)
    off = skeleton.offsets
    up = names.index("RightUpLeg")
    thigh = np.linalg.norm(off[names.index("RightLeg")])
    shin = np.linalg.norm(off[names.index("RightFoot")])
    ankle_height = -off[names.index("RightToeBase"), 1] + toe_radius()
    return float(-off[up, 1] + knee_reach * (thigh + shin) + ankle_height)


def toe_radius() -> float:
    """Height (cm) of the toe joint above the ground when the foot stands flat."""
    return 2.0
