"""Round trips and reference checks for the numpy and torch rotation helpers."""
from __future__ import annotations

import numpy as np
import roma
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from pipeline.motion import rotations as R
from pipeline.motion import torch_rotations as T

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quat_arrays = arrays(np.float64, (7, 4), elements=finite).filter(lambda a: np.all(np.linalg.norm(a, axis=-1) > 0.1))
ORDERS = ["ZYX", "XYZ", "YXZ", "ZXY", "XZY", "YZX"]


def same_rotation(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    return bool(np.all(1.0 - np.abs(np.sum(a * b, axis=-1)) < tol))


@given(quat_arrays)
def test_mul_inverse_is_identity(q: np.ndarray) -> None:
    q = R.quat_normalize(q)
    ident = R.quat_mul(q, R.quat_inv(q))
    np.testing.assert_allclose(ident, np.tile([1.0, 0, 0, 0], (len(q), 1)), atol=1e-12)


@given(quat_arrays, arrays(np.float64, (7, 3), elements=st.floats(-100, 100)))
def test_rotate_matches_scipy(q: np.ndarray, v: np.ndarray) -> None:
    q = R.quat_normalize(q)
    ref = Rotation.from_quat(q, scalar_first=True).apply(v)
    np.testing.assert_allclose(R.quat_rotate(q, v), ref, atol=1e-9)
    np.testing.assert_allclose(R.quat_to_matrix(q), Rotation.from_quat(q, scalar_first=True).as_matrix(), atol=1e-12)


@given(quat_arrays, st.sampled_from(ORDERS))
def test_euler_round_trip(q: np.ndarray, order: str) -> None:
    q = R.quat_normalize(q)
    assert same_rotation(R.quat_from_euler(R.quat_to_euler(q, order), order), q)


def test_euler_convention_is_intrinsic_in_channel_order() -> None:
    z, y, x = 30.0, -20.0, 45.0
    expected = (
        Rotation.from_euler("z", z, degrees=True)
        * Rotation.from_euler("y", y, degrees=True)
        * Rotation.from_euler("x", x, degrees=True)
    ).as_quat(scalar_first=True)
    assert same_rotation(R.quat_from_euler(np.array([z, y, x]), "ZYX"), expected)


@given(quat_arrays)
def test_xy_and_matrix_round_trips(q: np.ndarray) -> None:
    q = R.quat_normalize(q)
    assert same_rotation(R.xy_to_quat(R.quat_to_xy(q)), q)
    assert same_rotation(R.matrix_to_quat(R.quat_to_matrix(q)), q)


@given(arrays(np.float64, (7, 3), elements=st.floats(-1.8, 1.8)))
def test_angle_axis_round_trip(v: np.ndarray) -> None:
    # Inside the ball of radius pi the scaled angle-axis vector is unique.
    np.testing.assert_allclose(R.quat_to_angle_axis(R.quat_from_angle_axis(v)), v, atol=1e-9)


def test_angle_axis_near_zero_is_smooth() -> None:
    v = np.array([[1e-12, 0.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(R.quat_to_angle_axis(R.quat_from_angle_axis(v)), v, atol=1e-15)


@given(quat_arrays)
def test_unroll_gives_continuous_signs(q: np.ndarray) -> None:
    q = R.quat_normalize(q)
    u = R.quat_unroll(q, axis=0)
    assert np.all(np.sum(u[1:] * u[:-1], axis=-1) >= 0)
    assert same_rotation(u, q)


def test_slerp_constant_angular_velocity() -> None:
    a = R.quat_from_yaw(np.array(0.0))
    b = R.quat_from_yaw(np.array(2.0))
    t = np.linspace(0, 1, 11)
    out = R.quat_slerp(np.broadcast_to(a, (11, 4)), np.broadcast_to(b, (11, 4)), t)
    assert same_rotation(out, R.quat_from_yaw(2.0 * t))


@given(arrays(np.float64, (5, 3), elements=st.floats(-1, 1)), arrays(np.float64, (5, 3), elements=st.floats(-1, 1)))
def test_between_takes_u_to_v(u: np.ndarray, v: np.ndarray) -> None:
    keep = (np.linalg.norm(u, axis=-1) > 0.1) & (np.linalg.norm(v, axis=-1) > 0.1)
    u, v = u[keep], v[keep]
    q = R.quat_between(u, v)
    un = u / np.linalg.norm(u, axis=-1, keepdims=True)
    vn = v / np.linalg.norm(v, axis=-1, keepdims=True)
    np.testing.assert_allclose(R.quat_rotate(q, un), vn, atol=1e-7)


def test_between_nearly_and_exactly_opposite_directions() -> None:
    """1.4e-5 rad from opposite (found by hypothesis: the opposite fallback took it as exactly opposite, 1e-5
    off) and exactly opposite (any perpendicular axis)."""
    u = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.3, -0.4, 0.5]])
    v = np.array([[-1.0, 1e-5, 1e-5], [0.0, -1.0, 0.0], [-0.3, 0.4, -0.5]])
    vn = v / np.linalg.norm(v, axis=-1, keepdims=True)
    un = u / np.linalg.norm(u, axis=-1, keepdims=True)
    np.testing.assert_allclose(R.quat_rotate(R.quat_between(u, v), un), vn, atol=1e-9)


@settings(deadline=None)
@given(quat_arrays, arrays(np.float64, (7, 3), elements=st.floats(-1.8, 1.8)))
def test_torch_matches_numpy_and_roma(q: np.ndarray, v: np.ndarray) -> None:
    q = R.quat_normalize(q)
    tq, tv = torch.tensor(q), torch.tensor(v)
    np.testing.assert_allclose(T.quat_mul(tq, tq.flip(0)).numpy(), R.quat_mul(q, q[::-1]), atol=1e-12)
    np.testing.assert_allclose(T.quat_rotate(tq, tv).numpy(), R.quat_rotate(q, v), atol=1e-9)
    xyzw = tq[:, [1, 2, 3, 0]]
    np.testing.assert_allclose(T.quat_to_matrix(tq).numpy(), roma.unitquat_to_rotmat(xyzw).numpy(), atol=1e-12)
    np.testing.assert_allclose(
        T.quat_from_angle_axis(tv)[:, [1, 2, 3, 0]].numpy(), roma.rotvec_to_unitquat(tv).numpy(), atol=1e-12
    )
    np.testing.assert_allclose(T.quat_to_angle_axis(T.quat_from_angle_axis(tv)).numpy(), v, atol=1e-9)
    np.testing.assert_allclose(T.quat_to_xy(tq).numpy(), R.quat_to_xy(q), atol=1e-12)
    assert same_rotation(T.xy_to_quat(T.quat_to_xy(tq)).numpy(), q)
    assert same_rotation(T.matrix_to_quat(T.quat_to_matrix(tq)).numpy(), q)


def test_torch_functions_are_differentiable() -> None:
    v = torch.randn(4, 3, dtype=torch.float64, requires_grad=True)
    xy = torch.randn(4, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a: T.quat_rotate(T.quat_from_angle_axis(a), a * 2), (v,))
    assert torch.autograd.gradcheck(lambda a: T.xy_to_matrix(a), (xy,))


@settings(max_examples=50, deadline=None)
@given(order=st.lists(st.sampled_from("XYZ"), unique=True, min_size=1, max_size=3).map("".join),
       seed=st.integers(0, 2**32 - 1))
def test_quat_from_euler_matches_scipy(order, seed):
    angles = np.random.default_rng(seed).uniform(-720, 720, (7, 5, len(order)))
    want = Rotation.from_euler(order, angles.reshape(-1, len(order)), degrees=True).as_quat(scalar_first=True)
    got = R.quat_from_euler(angles, order)
    assert got.shape == (7, 5, 4)
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1.0, atol=1e-14)
    assert same_rotation(got.reshape(-1, 4), want, tol=1e-15)
