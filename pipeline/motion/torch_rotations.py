"""Differentiable rotations in torch, mirroring `pipeline.motion.rotations` (w-first unit quaternions).

Written by hand rather than through `roma` because roma is scalar-last: converting every call in the
training loss would add copies, and these few formulas are short; roma serves as the independent
reference in the tests instead.
"""
from __future__ import annotations

import torch

from pipeline.motion.quat_parts import cross_parts, mul_parts

_EPS = 1e-8


def quat_normalize(q: torch.Tensor) -> torch.Tensor:
    """Scale quaternions to unit length."""
    return q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a * b (apply b, then a)."""
    return torch.stack(mul_parts(a.unbind(-1), b.unbind(-1)), dim=-1)


def quat_inv(q: torch.Tensor) -> torch.Tensor:
    """Inverse of a unit quaternion (its conjugate)."""
    return q * q.new_tensor([1.0, -1.0, -1.0, -1.0])


def cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Cross product over the last axis (size 3), broadcasting like `*`."""
    # Elementwise rather than torch.linalg.cross: on CPU that kernel (and its backward) is several times
    # slower for the small trailing axis, and it was the training loss's largest single cost.
    return torch.stack(cross_parts(a.unbind(-1), b.unbind(-1)), dim=-1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) from unit quaternions."""
    w, x, y, z = q.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = torch.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ],
        dim=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m: torch.Tensor) -> torch.Tensor:
    """Unit quaternions (w >= 0) from rotation matrices, branch-wise for numerical safety."""
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    # Four candidate solutions, each well conditioned where its leading component is largest.
    cands = torch.stack(
        [
            torch.stack([1 + m00 + m11 + m22, m21 - m12, m02 - m20, m10 - m01], -1),
            torch.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
            torch.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
            torch.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
        ],
        dim=-2,
    )
    diag = torch.stack([m00 + m11 + m22, m00, m11, m22], -1)
    best = diag.argmax(-1, keepdim=True)
    q = torch.gather(cands, -2, best[..., None].expand(best.shape + (4,))).squeeze(-2)
    q = quat_normalize(q)
    return q * torch.where(q[..., :1] < 0, -1.0, 1.0)


def quat_to_xy(q: torch.Tensor) -> torch.Tensor:
    """2-axis representation (..., 6): the rotation matrix's first two columns, x axis then y axis."""
    m = quat_to_matrix(q)
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def xy_to_matrix(xy: torch.Tensor) -> torch.Tensor:
    """Rotation matrices from the 2-axis representation: normalise x, z = x cross y, y = z cross x."""
    x = xy[..., :3] / xy[..., :3].norm(dim=-1, keepdim=True).clamp_min(_EPS)
    z = cross(x, xy[..., 3:6])
    z = z / z.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    y = cross(z, x)
    return torch.stack([x, y, z], dim=-1)


def xy_to_quat(xy: torch.Tensor) -> torch.Tensor:
    """Unit quaternions from the 2-axis representation."""
    return matrix_to_quat(xy_to_matrix(xy))


def quat_from_angle_axis(v: torch.Tensor) -> torch.Tensor:
    """Quaternions from scaled angle-axis vectors (axis times angle in radians)."""
    angle = v.norm(dim=-1, keepdim=True)
    half = 0.5 * angle
    scale = 0.5 * torch.sinc(half / torch.pi)
    return torch.cat([torch.cos(half), v * scale], dim=-1)


def quat_to_angle_axis(q: torch.Tensor) -> torch.Tensor:
    """Scaled angle-axis vectors (shortest rotation) from unit quaternions."""
    q = q * torch.where(q[..., :1] < 0, -1.0, 1.0)
    s = q[..., 1:].norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(s, q[..., :1])
    small = s < 1e-7
    safe_s = torch.where(small, torch.ones_like(s), s)
    scale = torch.where(small, 2.0 / q[..., :1].clamp_min(_EPS), angle / safe_s)
    return q[..., 1:] * scale


def quat_from_yaw(theta: torch.Tensor) -> torch.Tensor:
    """Rotations by `theta` radians about the vertical (+y) axis."""
    zero = torch.zeros_like(theta)
    return torch.stack([torch.cos(0.5 * theta), zero, torch.sin(0.5 * theta), zero], dim=-1)
