"""The shared numeric building blocks: smoothstep and PCA (one implementation for generation and metrics)."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import UserError
from pipeline.numerics import fit_pca, smoothstep


def test_smoothstep_has_flat_ends() -> None:
    x = np.array([-1.0, 0.0, 1e-4, 0.5, 1 - 1e-4, 1.0, 2.0])
    y = smoothstep(x)
    np.testing.assert_allclose(y[[0, 1, 3, 5, 6]], [0, 0, 0.5, 1, 1])
    assert y[2] < 1e-7 and 1 - y[4] < 1e-7


def test_pca_finds_the_main_axis_and_moves_along_it() -> None:
    rng = np.random.default_rng(0)
    axis = np.array([3.0, 4.0, 0.0, 0.0]) / 5.0
    x = rng.standard_normal((500, 1)) * 5.0 * axis + rng.standard_normal((500, 4)) * 0.1 + 7.0
    pca = fit_pca(x)
    assert abs(abs(pca.components[0] @ axis) - 1.0) < 1e-3
    assert pca.std[0] == pytest.approx(np.std(x @ pca.components[0], ddof=1))
    e = x[3]
    moved = pca.move(e, 0, 2.0)
    delta = pca.project(moved) - pca.project(e)
    np.testing.assert_allclose(delta, [2.0, 0, 0, 0], atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(moved - e), 2.0 * pca.std[0], rtol=1e-5)
    # signs are deterministic: refitting a shuffled copy gives the same axes
    np.testing.assert_allclose(fit_pca(x[::-1]).components, pca.components, atol=1e-8)
    with pytest.raises(UserError):
        pca.move(e, 4, 1.0)


def test_pca_residual_column_sees_off_subspace_drift() -> None:
    rng = np.random.default_rng(3)
    ref = np.zeros((200, 4))
    ref[:, :2] = rng.normal(size=(200, 2))
    pca = fit_pca(ref, 2)
    off = ref.copy()
    off[:, 3] = 5.0
    z_ref, z_off = pca.coordinates(ref), pca.coordinates(off)
    np.testing.assert_allclose(z_ref[:, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(z_off[:, 2], 5.0, atol=1e-9)
    np.testing.assert_allclose(z_off[:, :2], z_ref[:, :2], atol=1e-9)


def test_pca_fit_pooled_blocks_equal_one_block() -> None:
    rng = np.random.default_rng(10)
    x = rng.normal(size=(300, 5)) @ rng.normal(size=(5, 5))
    a, b = fit_pca(x, 3), fit_pca([x[:100], x[100:]], 3)
    np.testing.assert_allclose(a.mean, b.mean, atol=1e-12)
    np.testing.assert_allclose(a.components, b.components, atol=1e-8)  # same axes, same signs
    var = np.var((x - a.mean) @ a.components.T, axis=0)
    assert np.all(np.diff(var) <= 0)  # largest first


def test_pca_of_fewer_rows_than_dimensions_has_zero_spread_off_their_span() -> None:
    rng = np.random.default_rng(12)
    x = rng.normal(size=(3, 6))
    pca = fit_pca(x)
    assert pca.components.shape == (6, 6) and np.all(pca.std[2:] == 0.0) and np.all(pca.std[:2] > 0)
    np.testing.assert_allclose(pca.components @ pca.components.T, np.eye(6), atol=1e-12)
    _, s, _ = np.linalg.svd(x - x.mean(0))
    np.testing.assert_allclose(pca.std[:2], s[:2] / np.sqrt(2), rtol=1e-10)
    with pytest.raises(UserError, match="at least 2 rows"):
        fit_pca(x[:1])
