"""Pairwise contrasts of estimated marginal means as emmeans computes them for an afex model (multivariate)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.tukey import ptukey_sf

COLUMNS = ["term", "contrast", "estimate", "SE", "df", "t", "p", "adjust"]


def terms_of(factors: list[str]) -> list[str]:
    """Effect terms of a full factorial within design: main effects, then the interaction."""
    return factors + ([":".join(factors)] if len(factors) == 2 else [])


def term_means(cells: np.ndarray, term: str, systems: list[str], styles: list[str]) -> tuple[np.ndarray, list[str]]:
    """Per-participant marginal means of a term's levels (participants, levels) and the level labels.

    Interaction cells are ordered with `system` varying fastest (emmeans' grid order), labelled "GT,Happy".
    """
    if term == "system":
        return cells.mean(axis=2), list(systems)
    if term == "style":
        return cells.mean(axis=1), list(styles)
    n, na, nb = cells.shape
    labels = [f"{a},{b}" for b in styles for a in systems]
    return cells.transpose(0, 2, 1).reshape(n, nb * na), labels


def pairs(levels: list[str]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Index pairs (i < j, in level order) and their "A - B" labels."""
    i, j = np.triu_indices(len(levels), k=1)
    return i, j, [f"{levels[a]} - {levels[b]}" for a, b in zip(i, j)]


def adjust_p(t: np.ndarray, df: np.ndarray, p: np.ndarray, method: str, n_means: int) -> np.ndarray:
    """Adjust a family of two-sided contrast p-values as emmeans does (Tukey via the studentized range)."""
    p = np.asarray(p, float)
    if method == "none":
        return p.copy()
    ok = np.isfinite(p)
    m = int(ok.sum())
    out = np.full(p.shape, np.nan)
    if method == "tukey":
        for d in np.unique(df[ok]):
            sel = ok & (df == d)
            out[sel] = ptukey_sf(np.sqrt(2.0) * np.abs(t[sel]), n_means, float(d))
        return out
    if method == "bonferroni":
        out[ok] = np.minimum(1.0, m * p[ok])
        return out
    if method == "holm":
        order = np.argsort(p[ok], kind="stable")
        ranked = p[ok][order] * (m - np.arange(m))
        adj = np.minimum(1.0, np.maximum.accumulate(ranked))
        res = np.empty(m)
        res[order] = adj
        out[ok] = res
        return out
    raise ValueError(f"unknown p adjustment {method!r}")


def emmeans_pairwise(cells: np.ndarray, factors: list[str], systems: list[str], styles: list[str],
                     adjust: str) -> pd.DataFrame:
    """All pairwise contrasts per term: paired differences of participant marginal means, df = n - 1."""
    from scipy import stats

    rows = []
    n = cells.shape[0]
    for term in terms_of(factors):
        x, levels = term_means(cells, term, systems, styles)
        i, j, labels = pairs(levels)
        d = x[:, i] - x[:, j]
        est = d.mean(axis=0)
        se = d.std(axis=0, ddof=1) / np.sqrt(n)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = est / se
        df = np.full(len(labels), n - 1.0)
        p = 2.0 * stats.t.sf(np.abs(t), df)
        rows.append(pd.DataFrame({"term": term, "contrast": labels, "estimate": est, "SE": se, "df": df,
                                  "t": t, "p": adjust_p(t, df, p, adjust, len(levels)), "adjust": adjust}))
    return pd.concat(rows, ignore_index=True)[COLUMNS]
