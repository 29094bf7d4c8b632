"""Frame-rate conversion of BVH takes: rotations slerped, positions and partial-axis joints interpolated."""
from __future__ import annotations

import numpy as np

from pipeline.errors import UserError
from pipeline.motion import rotations as rot
from pipeline.motion.bvh import BVH, channel_quats, continuous_euler, rotation_layout

# Frame times are usually printed to 5-7 significant digits (".0083333" for 120 fps); a rate within
# this relative distance of an integer is taken to be that integer, so 120 -> 60 fps hits every
# second source frame exactly instead of drifting by 4e-6 frames per frame.
_RATE_SNAP_REL = 1e-4


def source_rate(frame_time: float) -> float:
    """Frame rate of a file, snapped to the integer it was printed from (.0083333 -> 120)."""
    fps = 1.0 / frame_time
    nearest = round(fps)
    return float(nearest) if nearest > 0 and abs(fps - nearest) <= _RATE_SNAP_REL * nearest else fps


def resample_times(n_frames: int, src_fps: float, fps: float) -> np.ndarray:
    """Source-frame coordinates of the output frames: k * src_fps / fps for k = 0 .. floor((F-1) * fps / src_fps)."""
    if n_frames == 0:
        return np.zeros(0)
    ratio = src_fps / fps
    n_out = int(np.floor((n_frames - 1) / ratio + 1e-9)) + 1
    return np.minimum(np.arange(n_out) * ratio, n_frames - 1)


def resample(bvh: BVH, fps: float) -> BVH:
    """Resample to `fps`: output frame k is at time k/fps, for every such time within the take.

    The take's duration (F-1) * frame_time is kept (the output has floor(duration * fps) + 1 frames, the
    last one at or before the source's last frame). Rotations are slerped on sign-continuous quaternions
    and re-expressed in each joint's own Euler order; positions and joints with fewer than three rotation
    channels are interpolated linearly. The source rate is snapped to an integer when the frame time was
    printed short (see `source_rate`).
    """
    if not (np.isfinite(fps) and fps > 0):
        raise UserError(f"frame rate must be positive, got {fps}")
    src_fps = source_rate(bvh.frame_time)
    s = resample_times(bvh.n_frames, src_fps, fps)
    F = bvh.n_frames
    if F < 2:
        motion = bvh.motion[: len(s)].copy()
    else:
        i0 = np.minimum(np.floor(s).astype(np.int64), F - 2)
        t = (s - i0)[:, None]
        layout = rotation_layout(bvh.channels)
        full = [j for j, (order, _) in enumerate(layout) if len(order) == 3]
        partial = [c for order, cols in layout if 0 < len(order) < 3 for c in cols]
        m = bvh.motion.copy()
        # one- or two-axis joints are interpolated per angle: unwrap so 179 -> -179 goes the short way
        m[:, partial] = np.unwrap(m[:, partial], period=360.0, axis=0)
        motion = m[i0] * (1.0 - t) + m[i0 + 1] * t
        if full:
            quats = rot.quat_unroll(channel_quats(bvh)[:, full], axis=0)
            q = rot.quat_slerp(quats[i0], quats[i0 + 1], t[:, :, None])
            for order in {layout[j][0] for j in full}:
                sel = [k for k, j in enumerate(full) if layout[j][0] == order]
                cols = np.array([layout[full[k]][1] for k in sel])
                motion[:, cols] = continuous_euler(rot.quat_to_euler(q[:, sel], order))
    return BVH(
        names=list(bvh.names),
        parents=bvh.parents.copy(),
        offsets=bvh.offsets.copy(),
        channels=[list(c) for c in bvh.channels],
        end_sites={k: v.copy() for k, v in bvh.end_sites.items()},
        frame_time=1.0 / fps,
        motion=motion,
    )
