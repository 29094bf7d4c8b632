"""Blend-in from the given first pose: removes the one-frame jump to the model's first generated frame.

The decoder is trained with windows that start from another take's pose (docs/findings.md), and its
L1 terms cost the same whether it reaches the target posture in one frame or in twenty, so it jumps there on
frame 1 (up to 36 cm for a wrist from the mean pose). The jump is a pop on screen and dominates acceleration,
jerk and kinetic-feature statistics. As in inertialization ("dead blending"), the offset between frame 0 and
frame 1 is added to the generated frames and faded out over `frames` frames with a smoothstep; the network
itself runs unchanged.
"""
from __future__ import annotations

import numpy as np

from pipeline.numerics import smoothstep
from pipeline.motion import rotations as rot


def blend_weights(n_frames: int, frames: int) -> np.ndarray:
    """Weight (n_frames,) of the frame-0 offset: 0 at frame 0, 1 at frame 1, smoothly down to 0 `frames` later."""
    t = np.arange(n_frames, dtype=np.float64)
    w = 1.0 - smoothstep((t - 1.0) / max(frames, 1))
    w[0] = 0.0
    return w


def blend_in(quats: np.ndarray, positions: np.ndarray, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations (F, J, 4) and positions (F, J, 3) with frame 1's jump from frame 0 faded out over
    `frames` frames (0: unchanged). Frame 0 and every frame from `frames + 1` on are left as they are."""
    if frames <= 0 or len(quats) < 2:
        return quats, positions
    w = blend_weights(len(quats), frames)[:, None, None]
    offset = rot.quat_to_angle_axis(rot.quat_mul(quats[0], rot.quat_inv(quats[1])))  # (J, 3), shortest arc
    out_q = rot.quat_normalize(rot.quat_mul(rot.quat_from_angle_axis(w * offset[None]), quats))
    out_p = positions + w * (positions[0] - positions[1])[None]
    return out_q, out_p
