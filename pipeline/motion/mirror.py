"""Mirroring across the sagittal (x = 0) plane with left/right joints swapped."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from pipeline.motion.skeleton import mirror_indices

_Q_REFLECT = np.array([1.0, 1.0, -1.0, -1.0])
_P_REFLECT = np.array([-1.0, 1.0, 1.0])


def mirror(quats: np.ndarray, positions: np.ndarray, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Mirror local rotations (..., J, 4) and local positions (..., J, 3): reflect x, swap Left/Right joints.

    Reflecting the world across x = 0 conjugates every rotation by the reflection, which for a
    w-first quaternion is (w, x, -y, -z); offsets and translations are reflected as (-x, y, z).
    """
    idx = mirror_indices(names)
    return quats[..., idx, :] * _Q_REFLECT, positions[..., idx, :] * _P_REFLECT
