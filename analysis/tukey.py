"""Vectorised upper tail of the studentized range distribution (Tukey's HSD p-values).

`scipy.stats.studentized_range.sf` is accurate but integrates adaptively per value (~5 ms each); the
style study's 276 interaction contrasts per run made that the bottleneck. This evaluates the same double
integral with fixed Gauss-Legendre rules for all values at once; tests pin it to scipy to 1e-10. The tail is
1 - cdf, so p-values below ~1e-14 come out as ~1e-14 (absolute accuracy, as R's ptukey).
"""
from __future__ import annotations

import numpy as np
from scipy import special, stats

# Quadrature sizes: against scipy the error is below 1e-12 for k <= 24 means (the paper's largest family)
# and below 1e-7 up to k = 276, for df >= 2.
_N_Z = 128
_N_S = 48
_N_S_FEW_DF = 160  # below 10 df the scale density has a long tail and needs more nodes
_Z_LO, _Z_HI = -9.0, 9.0


def _range_sf(w: np.ndarray, k: int) -> np.ndarray:
    """P(range of k iid standard normals > w) for an array of w >= 0."""
    x, wt = np.polynomial.legendre.leggauss(_N_Z)
    half = (_Z_HI - _Z_LO) / 2.0
    z = _Z_LO + half * (x + 1.0)
    wt = wt * half
    w = np.asarray(w, dtype=float)
    inner = special.ndtr(z) - special.ndtr(z - w[..., None])
    cdf = np.clip(inner, 0.0, 1.0) ** (k - 1) @ (k * wt * stats.norm.pdf(z))
    return np.clip(1.0 - cdf, 0.0, 1.0)


def ptukey_sf(q: np.ndarray | float, k: int, df: float) -> np.ndarray:
    """P(Q > q) for the studentized range of `k` means with `df` error degrees of freedom."""
    q = np.atleast_1d(np.asarray(q, dtype=float))
    out = np.full(q.shape, np.nan)
    ok = np.isfinite(q)
    if k < 2 or not np.isfinite(df) or df <= 0:
        return out
    # s = sqrt(chi2_df / df): integrate over its central mass (tails below 1e-16 contribute nothing)
    lo = np.sqrt(stats.chi2.ppf(1e-16, df) / df)
    hi = np.sqrt(stats.chi2.isf(1e-16, df) / df)
    x, wt = np.polynomial.legendre.leggauss(_N_S if df >= 10 else _N_S_FEW_DF)
    half = (hi - lo) / 2.0
    s = lo + half * (x + 1.0)
    log_g = (np.log(2.0) + (df / 2.0) * np.log(df / 2.0) - special.gammaln(df / 2.0)
             + (df - 1.0) * np.log(s) - df * s * s / 2.0)
    weights = wt * half * np.exp(log_g)
    qq = np.abs(q[ok])
    out[ok] = np.clip(_range_sf(qq[:, None] * s[None, :], k) @ weights, 0.0, 1.0)
    return out
