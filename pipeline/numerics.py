"""Small numeric building blocks that several parts of the pipeline share: the smoothstep blend weight and PCA.

Each lives here once, so that the synthetic data, the style controls of generation and the metrics of
evaluation agree on what "smoothstep" and "principal component" mean (docs/conventions.md, "One owner").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import linalg

from pipeline.errors import UserError


def smoothstep(x: np.ndarray) -> np.ndarray:
    """3x^2 - 2x^3 on [0, 1], clamped outside: a blend weight with zero slope at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class PCA:
    """Principal axes of a sample: mean (D,), orthonormal components (k, D) as rows, largest variance first,
    and the standard deviation (k,) of the sample along each."""

    mean: np.ndarray
    components: np.ndarray
    std: np.ndarray

    def coordinates(self, x: np.ndarray, residual: bool = True) -> np.ndarray:
        """Coordinates (N, k) of rows x (N, D) in the basis, plus the norm of what lies outside it as one more
        column (unless `residual` is False)."""
        xc = np.asarray(x, dtype=np.float64) - self.mean
        z = xc @ self.components.T
        if not residual:
            return z
        # Without this column, a generated set that drifts off the reference subspace would look perfect.
        res = np.linalg.norm(xc - z @ self.components, axis=-1, keepdims=True)
        return np.concatenate([z, res], axis=-1)

    def project(self, x: np.ndarray) -> np.ndarray:
        """Coordinates (..., k) of x (..., D) along the principal axes, in standard deviations."""
        std = np.where(self.std > 0, self.std, 1.0)
        return (np.asarray(x, np.float64) - self.mean) @ self.components.T / std

    def move(self, x: np.ndarray, component: int, amount: float) -> np.ndarray:
        """x (..., D) shifted by `amount` standard deviations along principal component `component` (float32)."""
        if not 0 <= component < len(self.std):
            raise UserError(f"PCA component {component} out of range 0..{len(self.std) - 1}")
        return (np.asarray(x, np.float64) + amount * self.std[component] * self.components[component]
                ).astype(np.float32)


def fit_pca(x: np.ndarray | Sequence[np.ndarray], n_components: int | None = None) -> PCA:
    """PCA of (N, D) rows, or of a list of such blocks pooled; the first `n_components` axes (default: all D).

    Blocks are accumulated as sums and scatter matrices, so a large corpus is never held as one float64 copy.
    Each axis gets a deterministic sign (its largest-magnitude coordinate is positive; eigenvector signs are
    arbitrary), and directions without variance get a standard deviation of exactly 0.
    """
    blocks = [x] if isinstance(x, np.ndarray) else list(x)
    n, total, scatter = 0, 0.0, 0.0
    for b in blocks:
        b = np.asarray(b, dtype=np.float64)
        if b.ndim != 2:
            raise UserError(f"PCA needs rows (N, D), got shape {b.shape}")
        n += b.shape[0]
        total = total + b.sum(axis=0)
        scatter = scatter + b.T @ b
    if n < 2:
        raise UserError(f"PCA needs at least 2 rows, got {n}")
    mean = total / n
    cov = scatter - n * np.outer(mean, mean)
    w, v = linalg.eigh((cov + cov.T) / 2)
    k = v.shape[1] if n_components is None else min(n_components, v.shape[1])
    w, components = w[::-1][:k], v[:, ::-1][:, :k].T.copy()
    signs = np.sign(components[np.arange(k), np.abs(components).argmax(axis=1)])
    components *= np.where(signs == 0, 1.0, signs)[:, None]
    # eigh leaves round-off (~1e-16 of the largest) on directions without variance: those are exactly 0
    var = np.where(w > w.max(initial=0.0) * len(cov) * np.finfo(np.float64).eps, w, 0.0) / (n - 1)
    return PCA(mean=mean, components=components, std=np.sqrt(var))
