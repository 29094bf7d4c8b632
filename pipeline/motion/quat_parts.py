"""Quaternion algebra on component tuples: one place for the arithmetic of the Hamilton product and rotation.

Each function takes and returns tuples of same-shape arrays (w, x, y, z) or (x, y, z), so it serves any array
type with `*`, `+` and `-` (numpy, torch) and any layout: `rotations.quat_mul` and `quat_rotate` stack its
results on the last axis, `kinematics.fk` writes them into (component, joint, frame) rows, and the torch
mirror stacks them too. Keeping one order of operations keeps those paths equal to the bit.
"""
from __future__ import annotations

from typing import Any, TypeVar

A = TypeVar("A", bound=Any)


def mul_parts(a: tuple[A, A, A, A], b: tuple[A, A, A, A]) -> tuple[A, A, A, A]:
    """Hamilton product a * b (apply b, then a) of w-first component tuples."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def cross_parts(a: tuple[A, A, A], b: tuple[A, A, A]) -> tuple[A, A, A]:
    """a x b of component tuples."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


def rotate_parts(q: tuple[A, A, A, A], v: tuple[A, A, A]) -> tuple[A, A, A]:
    """v rotated by the unit quaternion q: v + w t + u x t with t = 2 u x v (u the vector part)."""
    w, u = q[0], q[1:]
    t0, t1, t2 = cross_parts(u, v)
    t = (2.0 * t0, 2.0 * t1, 2.0 * t2)
    c0, c1, c2 = cross_parts(u, t)
    return v[0] + w * t[0] + c0, v[1] + w * t[1] + c1, v[2] + w * t[2] + c2
