"""Forward kinematics against an independent matrix-based implementation, and mirroring properties."""
from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from pipeline.motion import rotations as R
from pipeline.motion.kinematics import fk, fk_joints
from pipeline.motion.mirror import mirror
from pipeline.motion.skeleton import Skeleton, mirror_indices

NAMES = ["Hips", "Spine", "Head", "LeftArm", "LeftHand", "RightArm", "RightHand", "LeftLeg", "RightLeg"]
PARENTS = [-1, 0, 1, 1, 3, 1, 5, 0, 0]


def random_pose(rng: np.random.Generator, frames: int) -> tuple[np.ndarray, np.ndarray]:
    quats = R.quat_normalize(rng.normal(size=(frames, len(NAMES), 4)))
    pos = rng.normal(scale=10.0, size=(frames, len(NAMES), 3))
    return quats, pos


def fk_matrices(quats: np.ndarray, pos: np.ndarray, parents: list[int]) -> np.ndarray:
    """Reference FK with 4x4 homogeneous matrices."""
    frames, joints = quats.shape[:2]
    local = np.tile(np.eye(4), (frames, joints, 1, 1))
    local[..., :3, :3] = R.quat_to_matrix(quats)
    local[..., :3, 3] = pos
    world = np.empty_like(local)
    for j, p in enumerate(parents):
        world[:, j] = local[:, j] if p < 0 else world[:, p] @ local[:, j]
    return world[..., :3, 3]


@given(st.integers(0, 2**32 - 1))
def test_fk_matches_matrix_reference(seed: int) -> None:
    quats, pos = random_pose(np.random.default_rng(seed), 3)
    _, gp = fk(quats, pos, PARENTS)
    np.testing.assert_allclose(gp, fk_matrices(quats, pos, PARENTS), atol=1e-9)


def test_mirror_indices_conventions() -> None:
    names = ["Hips", "LeftArm", "RightArm", "LHipJoint", "RHipJoint", "LowerBack", "Hand_L", "Hand_R", "Spine"]
    assert mirror_indices(names).tolist() == [0, 2, 1, 4, 3, 5, 7, 6, 8]


@given(st.integers(0, 2**32 - 1))
def test_mirror_twice_is_identity(seed: int) -> None:
    quats, pos = random_pose(np.random.default_rng(seed), 5)
    q2, p2 = mirror(*mirror(quats, pos, NAMES), NAMES)
    np.testing.assert_array_equal(q2, quats)
    np.testing.assert_array_equal(p2, pos)


@given(st.integers(0, 2**32 - 1))
def test_mirrored_fk_is_reflected_fk_of_swapped_joints(seed: int) -> None:
    quats, pos = random_pose(np.random.default_rng(seed), 5)
    _, gp = fk(quats, pos, PARENTS)
    mq, mp = mirror(quats, pos, NAMES)
    _, gm = fk(mq, mp, PARENTS)
    swap = Skeleton(NAMES, PARENTS, pos[0]).mirror_indices()
    np.testing.assert_allclose(gm, gp[:, swap] * np.array([-1.0, 1.0, 1.0]), atol=1e-9)


def test_fk_joints_are_the_columns_of_fk_to_the_bit() -> None:
    """The chain-only FK that feature extraction uses equals full FK's columns exactly (75-joint skeleton)."""
    from pipeline.data.zeggs_skeleton import zeggs_skeleton

    skel = zeggs_skeleton()
    rng = np.random.default_rng(3)
    quats = R.quat_normalize(rng.normal(size=(40, len(skel.parents), 4)))
    pos = rng.normal(scale=10.0, size=(40, len(skel.parents), 3))
    joints = [skel.names.index(n) for n in ("Head", "Hips", "RightHandIndex3", "Spine2")]
    gq, gp = fk(quats, pos, skel.parents)
    sq, sp = fk_joints(quats, pos, skel.parents, joints)
    assert np.array_equal(sq, gq[:, joints]) and np.array_equal(sp, gp[:, joints])


def _fk_joint_loop(quats: np.ndarray, pos: np.ndarray, parents: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """FK one joint at a time through `quat_mul` and `quat_rotate` (what `fk` computes a level at a time)."""
    gq, gp = np.empty_like(quats), np.empty_like(pos)
    for j, p in enumerate(parents):
        if p < 0:
            gq[..., j, :], gp[..., j, :] = quats[..., j, :], pos[..., j, :]
        else:
            gq[..., j, :] = R.quat_mul(gq[..., p, :], quats[..., j, :])
            gp[..., j, :] = gp[..., p, :] + R.quat_rotate(gq[..., p, :], pos[..., j, :])
    return gq, gp


def test_level_fk_equals_the_joint_loop_to_the_bit() -> None:
    """75 joints, float64 and float32, leading axes of any rank (none, frames, batch x frames), two roots."""
    from pipeline.data.zeggs_skeleton import zeggs_skeleton

    skel = zeggs_skeleton()
    rng = np.random.default_rng(5)
    for parents in (list(skel.parents), PARENTS + [-1, 9, 10]):
        for lead in ((), (7,), (2, 5)):
            quats = R.quat_normalize(rng.normal(size=lead + (len(parents), 4)))
            pos = rng.normal(scale=10.0, size=lead + (len(parents), 3))
            for dtype in (np.float64, np.float32):
                q, p = quats.astype(dtype), pos.astype(dtype)
                gq, gp = fk(q, p, parents)
                rq, rp = _fk_joint_loop(q, p, parents)
                assert gq.dtype == dtype and gq.flags.c_contiguous and gp.flags.c_contiguous
                assert np.array_equal(gq, rq) and np.array_equal(gp, rp), (lead, dtype)


def test_cross_is_numpys_to_the_bit() -> None:
    rng = np.random.default_rng(6)
    a, b = rng.normal(size=(50, 4, 3)), rng.normal(size=(50, 4, 3))
    assert np.array_equal(R.cross(a, b), np.cross(a, b))
    assert np.array_equal(R.cross(a[0, 0], b[:, 1]), np.cross(a[0, 0], b[:, 1]))
