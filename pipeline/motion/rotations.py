"""Rotations in numpy: w-first unit quaternions, Euler angles, 2-axis (6D) matrices and scaled angle-axis.

Euler angles to quaternions is a product of elementary quaternions (checked against scipy's `from_euler` in
tests/motion/test_rotations.py); quaternions to Euler angles go through `scipy.spatial.transform.Rotation`
(every axis order and its gimbal-lock handling). The small quaternion algebra (`pipeline.motion.quat_parts`) is
written out because it runs on (frames, joints, 4) arrays in hot paths, where building scipy objects per call
would cost more than the arithmetic.
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.motion.quat_parts import cross_parts, mul_parts, rotate_parts

_EPS = 1e-8


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Scale quaternions to unit length."""
    return q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (apply b, then a)."""
    return np.stack(mul_parts(tuple(np.moveaxis(a, -1, 0)), tuple(np.moveaxis(b, -1, 0))), axis=-1)


def quat_inv(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion (its conjugate)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (3): `np.cross`'s arithmetic, without its per-call axis handling."""
    return np.stack(cross_parts(tuple(np.moveaxis(a, -1, 0)), tuple(np.moveaxis(b, -1, 0))), axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    return np.stack(rotate_parts(tuple(np.moveaxis(q, -1, 0)), tuple(np.moveaxis(v, -1, 0))), axis=-1)


def quat_unroll(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip signs along `axis` (time) so that consecutive quaternions have a non-negative dot product."""
    q = np.moveaxis(np.array(q, copy=True), axis, 0)
    if q.shape[0] > 1:
        dots = np.sum(q[1:] * q[:-1], axis=-1)
        signs = np.cumprod(np.where(dots < 0.0, -1.0, 1.0), axis=0)
        q[1:] *= signs[..., None]
    return np.moveaxis(q, 0, axis)


def quat_from_euler(angles: np.ndarray, order: str) -> np.ndarray:
    """(..., k) degrees about the axes of `order` (1-3 of X/Y/Z, intrinsic, as written) -> (..., 4) w-first.

    Same result as scipy `Rotation.from_euler(order, angles, degrees=True)`, built as a product of
    elementary quaternions: about 10x faster than scipy 1.17's from_euler, which dominated reading takes.
    """
    angles = np.asarray(angles, dtype=np.float64)
    order = order.upper()
    half = np.radians(angles) * 0.5
    c, s = np.cos(half), np.sin(half)
    out = np.zeros(angles.shape[:-1] + (4,))
    out[..., 0] = c[..., 0]
    out[..., 1 + "XYZ".index(order[0])] = s[..., 0]
    w, x, y, z = (out[..., i] for i in range(4))
    for k in range(1, len(order)):
        ck, sk = c[..., k], s[..., k]
        # q * (cos + sin * axis), expanded for the one non-zero imaginary part
        if order[k] == "X":
            w, x, y, z = w * ck - x * sk, x * ck + w * sk, y * ck + z * sk, z * ck - y * sk
        elif order[k] == "Y":
            w, x, y, z = w * ck - y * sk, x * ck - z * sk, y * ck + w * sk, z * ck + x * sk
        else:
            w, x, y, z = w * ck - z * sk, x * ck + y * sk, y * ck - x * sk, z * ck + w * sk
    out[..., 0], out[..., 1], out[..., 2], out[..., 3] = w, x, y, z
    return out


def quat_to_euler(q: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles in degrees, listed in `order`, from quaternions."""
    q = np.asarray(q, dtype=np.float64)
    flat = q.reshape(-1, 4)
    with warnings.catch_warnings():
        # At gimbal lock scipy sets the third angle to zero, which still encodes the same rotation.
        warnings.simplefilter("ignore", UserWarning)
        e = Rotation.from_quat(flat, scalar_first=True).as_euler(order.upper(), degrees=True)
    return e.reshape(q.shape[:-1] + (3,))


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from unit quaternions."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ],
        axis=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (w >= 0) from rotation matrices (..., 3, 3)."""
    m = np.asarray(m, dtype=np.float64)
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat(scalar_first=True)
    q = q * np.where(q[:, :1] < 0.0, -1.0, 1.0)
    return q.reshape(m.shape[:-2] + (4,))


def quat_to_xy(q: np.ndarray) -> np.ndarray:
    """2-axis representation (..., 6): the rotation matrix's first two columns, x axis then y axis."""
    # Only the six entries needed, without building the full matrix (a hot path of the features stage).
    w, x, y, z = np.moveaxis(q, -1, 0)
    out = np.empty(q.shape[:-1] + (6,), dtype=np.result_type(q.dtype, np.float32))
    out[..., 0] = 1 - 2 * (y * y + z * z)
    out[..., 1] = 2 * (x * y + w * z)
    out[..., 2] = 2 * (x * z - w * y)
    out[..., 3] = 2 * (x * y - w * z)
    out[..., 4] = 1 - 2 * (x * x + z * z)
    out[..., 5] = 2 * (y * z + w * x)
    return out


def xy_to_matrix(xy: np.ndarray) -> np.ndarray:
    """Rotation matrices from the 2-axis representation: normalise x, z = x cross y, y = z cross x."""
    x = xy[..., :3] / np.maximum(np.linalg.norm(xy[..., :3], axis=-1, keepdims=True), _EPS)
    z = np.cross(x, xy[..., 3:6])
    z = z / np.maximum(np.linalg.norm(z, axis=-1, keepdims=True), _EPS)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def xy_to_quat(xy: np.ndarray) -> np.ndarray:
    """Unit quaternions from the 2-axis representation."""
    return matrix_to_quat(xy_to_matrix(xy))


def quat_from_angle_axis(v: np.ndarray) -> np.ndarray:
    """Quaternions from scaled angle-axis vectors (axis times angle in radians)."""
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(a/2)/a written via sinc so that a -> 0 is exact and smooth.
    scale = 0.5 * np.sinc(half / np.pi)
    return np.concatenate([np.cos(half), v * scale], axis=-1)


def quat_to_angle_axis(q: np.ndarray) -> np.ndarray:
    """Scaled angle-axis vectors (shortest rotation, angle in [0, pi]) from unit quaternions."""
    q = q * np.where(q[..., :1] < 0.0, -1.0, 1.0)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    small = s < 1e-7
    scale = np.where(small, 2.0 / np.maximum(q[..., :1], _EPS), angle / np.where(small, 1.0, s))
    return q[..., 1:] * scale


def quat_slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical linear interpolation from a (t=0) to b (t=1) along the shorter arc."""
    t = np.asarray(t, dtype=np.float64)
    if t.ndim and t.ndim < a.ndim:
        t = t.reshape(t.shape + (1,) * (a.ndim - t.ndim))
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0.0, -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-6
    safe = np.where(near, 1.0, sin_theta)
    wa = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    wb = np.where(near, t, np.sin(t * theta) / safe)
    return quat_normalize(wa * a + wb * b)


def quat_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The shortest rotation taking direction u to direction v."""
    u = u / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), _EPS)
    v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), _EPS)
    w = 1.0 + np.sum(u * v, axis=-1, keepdims=True)
    xyz = cross(u, v)
    # Opposite directions: any axis perpendicular to u works; pick one away from u's dominant axis. Only where
    # u x v vanishes too: nearly opposite directions (w ~ |u x v|^2 / 2, under 1e-8 within 1.4e-4 rad of
    # opposite) still have their own axis, and the formula above is accurate there.
    opposite = (w[..., 0] < 1e-8) & (np.linalg.norm(xyz, axis=-1) < 1e-8)
    if np.any(opposite):
        alt = np.where(np.abs(u[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
        perp = cross(u, alt)
        xyz = np.where(opposite[..., None], perp, xyz)
        w = np.where(opposite[..., None], 0.0, w)
    return quat_normalize(np.concatenate([w, xyz], axis=-1))


def quat_from_yaw(theta: np.ndarray) -> np.ndarray:
    """Rotations by `theta` radians about the vertical (+y) axis."""
    theta = np.asarray(theta, dtype=np.float64)
    zero = np.zeros_like(theta)
    return np.stack([np.cos(0.5 * theta), zero, np.sin(0.5 * theta), zero], axis=-1)
