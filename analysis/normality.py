"""Shapiro-Wilk tests of the repeated-measures residuals (pooled) and of each cell, as R's shapiro.test."""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

COLUMNS = ["scope", "system", "style", "W", "p", "computable"]
# R's shapiro.test refuses samples outside 3..5000 and samples whose range is below 1e-10
_N_MIN, _N_MAX, _MIN_RANGE = 3, 5000, 1e-10


def shapiro(x: np.ndarray) -> tuple[float, float, bool]:
    """W, p and whether the test is computable (a constant or too small sample is not, never 'normal')."""
    x = np.asarray(x, float)
    if not _N_MIN <= x.size <= _N_MAX or np.ptp(x) < _MIN_RANGE:
        return float("nan"), float("nan"), False
    res = stats.shapiro(x)
    return float(res.statistic), float(res.pvalue), True


def residuals(cells: np.ndarray) -> np.ndarray:
    """Each participant's cell mean minus that cell's mean over participants."""
    return cells - cells.mean(axis=0, keepdims=True)


def normality(cells: np.ndarray, systems: list[str], styles: list[str]) -> pd.DataFrame:
    """One pooled-residual row, then one row per cell (system-major order)."""
    rows = [("residuals", "", "", *shapiro(residuals(cells).ravel()))]
    for a, sys in enumerate(systems):
        for b, sty in enumerate(styles):
            rows.append(("cell", sys, sty, *shapiro(cells[:, a, b])))
    return pd.DataFrame(rows, columns=COLUMNS)
