"""The component-form quaternion algebra that numpy and torch share: the same arithmetic, so the same bits."""
from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from pipeline.motion import rotations as rot
from pipeline.motion import torch_rotations as trot
from pipeline.motion.quat_parts import mul_parts, rotate_parts


def _unit(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def test_parts_agree_with_scipy_composition_and_rotation() -> None:
    rng = np.random.default_rng(3)
    a, b, v = _unit(rng, (50,)), _unit(rng, (50,)), rng.normal(size=(50, 3))
    ra, rb = Rotation.from_quat(a, scalar_first=True), Rotation.from_quat(b, scalar_first=True)
    ab = np.stack(mul_parts(tuple(a.T), tuple(b.T)), axis=-1)
    ref = (ra * rb).as_quat(scalar_first=True)
    assert np.allclose(ab * np.sign(ab[:, :1] * ref[:, :1]), ref, atol=1e-12)
    assert np.allclose(np.stack(rotate_parts(tuple(a.T), tuple(v.T)), axis=-1), ra.apply(v), atol=1e-12)


def test_numpy_and_torch_products_are_equal_to_the_bit() -> None:
    rng = np.random.default_rng(4)
    a, b, v = _unit(rng, (40, 5)), _unit(rng, (40, 5)), rng.normal(size=(40, 5, 3))
    ta, tb, tv = (torch.from_numpy(x) for x in (a, b, v))
    assert np.array_equal(rot.quat_mul(a, b), trot.quat_mul(ta, tb).numpy())
    assert np.array_equal(rot.quat_rotate(a, v), trot.quat_rotate(ta, tv).numpy())
    assert np.array_equal(rot.cross(v, v[::-1]), trot.cross(tv, tv.flip(0)).numpy())
