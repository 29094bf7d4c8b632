"""What joint names say: side and mirror twin (one rule for both), body parts, wrists, feet, side pairs."""
from __future__ import annotations

import pytest

from pipeline.data.zeggs_skeleton import zeggs_skeleton
from pipeline.errors import UserError
from pipeline.motion import skeleton as S
from tests.evaluation.test_metrics import ZEGGS_LIKE

CONVENTIONS = [("LeftArm", "RightArm"), ("leftArm", "rightArm"), ("LEFT_ARM", "RIGHT_ARM"), ("Arm_L", "Arm_R"),
               ("arm.l", "arm.r"), ("Arm-L", "Arm-R"), ("LThumb", "RThumb"), ("L_Hand", "R_Hand"),
               ("l_hand", "r_hand"), ("mixamorig:LeftHand", "mixamorig:RightHand"), ("rig|LArm", "rig|RArm")]


@pytest.mark.parametrize("left, right", CONVENTIONS)
def test_side_and_twin_come_from_one_rule(left: str, right: str) -> None:
    assert (S.side_of(left), S.side_of(right)) == ("left", "right")
    assert (S._twin_name(left), S._twin_name(right)) == (right, left)
    assert S.mirror_indices(["Hips", left, right]).tolist() == [0, 2, 1]


@pytest.mark.parametrize("name", ["Hips", "LowerBack", "Spine1", "Head", "mixamorig:Neck", "Lower_back", "Tail"])
def test_centre_joints_have_no_side_and_no_twin(name: str) -> None:
    assert S.side_of(name) is None and S._twin_name(name) is None


def test_side_pairs_by_stem() -> None:
    names = list(zeggs_skeleton().names)
    assert S.side_pair(names, "Arm") == (names.index("LeftArm"), names.index("RightArm"))
    assert S.side_pair(names, "ForeArm") == (names.index("LeftForeArm"), names.index("RightForeArm"))
    assert S.side_pair(["Hips", "Foot_R", "Foot_L"], "foot") == (2, 1)
    assert S.side_pair(["Hips", "LeftFoot"], "Foot") is None


def test_zeggs_mirror_map_pairs_every_sided_joint() -> None:
    names = zeggs_skeleton().names
    twin = S.mirror_indices(names)
    for j, name in enumerate(names):
        side = S.side_of(name)
        assert (side is None) == (twin[j] == j)
        if side is not None:
            assert S.side_of(names[twin[j]]) == {"left": "right", "right": "left"}[side]


def test_body_parts_from_zeggs_names() -> None:
    part = dict(zip(ZEGGS_LIKE, S.body_part_of(ZEGGS_LIKE)))
    assert part["Hips"] == part["Head"] == part["HeadEnd"] == part["Spine2"] == "spine_head"
    assert part["RightShoulder"] == part["LeftForeArm"] == part["RightForeArmEnd"] == "arms"
    assert part["RightHand"] == part["LeftHand"] == "hands"
    assert part["RightHandThumb1"] == part["LeftHandPinky1"] == part["RightHandRing1"] == "fingers"
    assert part["LeftUpLeg"] == part["RightToeBase"] == "legs"
    assert S.hand_joints(ZEGGS_LIKE) == (ZEGGS_LIKE.index("LeftHand"), ZEGGS_LIKE.index("RightHand"))
    feet = [ZEGGS_LIKE[j] for j in S.foot_joints(ZEGGS_LIKE)]
    assert sorted(feet) == ["LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase"]
    upper = {ZEGGS_LIKE[j] for j in S.upper_body_joints(ZEGGS_LIKE)}
    assert "RightHand" in upper and "Head" in upper and "LeftLeg" not in upper and "RightHandIndex1" not in upper


def test_body_parts_from_cmu_and_mixamo_names_and_parent_inheritance() -> None:
    cmu = ["Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LowerBack", "Spine",
           "Neck", "Head", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftFingerBase", "LFingers",
           "LThumb", "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RThumb"]
    part = dict(zip(cmu, S.body_part_of(cmu)))
    assert part["LHipJoint"] == "legs" and part["Hips"] == part["LowerBack"] == "spine_head"
    assert part["LFingers"] == part["LThumb"] == part["LeftFingerBase"] == "fingers"
    assert S.hand_joints(cmu) == (cmu.index("LeftHand"), cmu.index("RightHand"))
    assert S.side_of("LThumb") == "left" and S.side_of("RThumb") == "right" and S.side_of("LowerBack") is None
    mixamo = ["mixamorig:Hips", "mixamorig:Spine", "mixamorig:LeftHand", "mixamorig:LeftHandIndex1",
              "mixamorig:RightHand", "Prop"]
    parents = [-1, 0, 1, 2, 1, 4]
    parts = S.body_part_of(mixamo, parents)
    assert parts == ["spine_head", "spine_head", "hands", "fingers", "hands", "hands"]  # "Prop" inherits
    assert set(S.body_parts(mixamo, parents)) == {"spine_head", "hands", "fingers"}
    with pytest.raises(UserError):
        S.hand_joints(["Hips", "Spine", "Head"])
