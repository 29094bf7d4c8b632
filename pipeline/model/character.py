"""The character root: its heading (yaw about +y), rotation about the vertical, one step and a whole track
of integration from root velocities, the gaze target in root space; and the guarded standard deviation the
normalisation divides by. Torch, shared by the model's unrolls (pipeline.model.zeggs, .folded), the loss,
the fused decoder and the ONNX export; the numpy track is `pipeline.motion.features.integrate_root`.
"""
from __future__ import annotations

import torch

from pipeline.motion.torch_rotations import quat_from_yaw


def yaw_of(root_rot: torch.Tensor) -> torch.Tensor:
    """Heading angle (radians about +y) of root rotations (..., 4); any tilt is ignored."""
    return 2.0 * torch.atan2(root_rot[..., 2], root_rot[..., 0])


def rotate_yaw_xz(cos: torch.Tensor, sin: torch.Tensor, x: torch.Tensor,
                  z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The x and z components of a vector rotated about +y (y is unchanged), for loops kept in components."""
    return cos * x + sin * z, cos * z - sin * x


def rotate_yaw(cos: torch.Tensor, sin: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors (..., 3) about +y by the angle whose cosine and sine are given (shape (...))."""
    x, y, z = v.unbind(-1)
    rx, rz = rotate_yaw_xz(cos, sin, x, z)
    return torch.stack([rx, y, rz], dim=-1)


def advance_root(pos: torch.Tensor, yaw: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor, vel: torch.Tensor,
                 yaw_rate: torch.Tensor, dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    """One frame of the root: position += the velocity (previous root space) turned by the heading, x dt; yaw +=
    yaw rate x dt. `cos`, `sin` are those of `yaw`, which the unrolls also need for the gaze."""
    return pos + rotate_yaw(cos, sin, vel * dt), yaw + yaw_rate * dt


def integrate_root(root_pos: torch.Tensor, root_rot: torch.Tensor, root_vel: torch.Tensor,
                   root_vrt: torch.Tensor, dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Advance the root one frame; the velocities are expressed in the previous frame's root space.

    The character root turns about the vertical only (it is a ground projection, docs/features.md), so
    its rotation advances by the yaw rate root_vrt[..., 1] (tilt components are ignored, as in
    `pipeline.motion.features.integrate_root`).
    """
    yaw = yaw_of(root_rot)
    new_pos, new_yaw = advance_root(root_pos, yaw, torch.cos(yaw), torch.sin(yaw), root_vel, root_vrt[..., 1], dt)
    return new_pos, quat_from_yaw(new_yaw)


def root_trajectory(root_pos: torch.Tensor, root_rot: torch.Tensor, root_vel: torch.Tensor,
                    root_vrt: torch.Tensor, dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Whole root track (B, T, 3), (B, T, 4) from frame-0 root and known velocities (B, T, 3), vectorised."""
    yaw = yaw_of(root_rot)[:, None] + torch.cat(
        [torch.zeros_like(root_vrt[:, :1, 1]), torch.cumsum(root_vrt[:, 1:, 1] * dt, dim=1)], dim=1)
    disp = rotate_yaw(torch.cos(yaw[:, :-1]), torch.sin(yaw[:, :-1]), root_vel[:, 1:] * dt)
    pos = torch.cat([root_pos[:, None], root_pos[:, None] + torch.cumsum(disp, dim=1)], dim=1)
    return pos, quat_from_yaw(yaw)


def gaze_in_root_space(target: torch.Tensor, root_pos: torch.Tensor, root_rot: torch.Tensor) -> torch.Tensor:
    """The world-space target facing point expressed in the (yaw-only) root frame."""
    yaw = yaw_of(root_rot)
    return rotate_yaw(torch.cos(yaw), -torch.sin(yaw), target - root_pos)


def safe_std(std: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Constant dimensions (std 0) are divided by 1 instead."""
    return torch.where(std.abs() < eps, torch.ones_like(std), std)
