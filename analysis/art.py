"""Aligned Rank Transform (Wobbrock et al. 2011) and ART-C contrasts (Elkin et al. 2021), as ARTool computes
`art(y ~ A*B + Error(participant))`, `anova()` and `art.con()`.

Alignment uses observation-weighted means of the fixed-factor cells (valid on unbalanced data); aligned
values are rounded to `digits` before average ranking, as ARTool's `rank.comparison.digits`. The ANOVA
of each aligned-rank response is ordinary least squares with the participant entered first and sequential
sums of squares, which is aov's `Error(participant)` within stratum.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from analysis.posthoc import COLUMNS as CONTRAST_COLUMNS
from analysis.posthoc import adjust_p, pairs

ANOVA_COLUMNS = ["effect", "df1", "df2", "F", "p", "pes"]


def _group_mean(y: np.ndarray, codes: np.ndarray) -> np.ndarray:
    """Mean of y within each code, broadcast back to the observations."""
    _, inv = np.unique(codes, return_inverse=True)
    return (np.bincount(inv, weights=y) / np.bincount(inv))[inv]


def _cell_codes(codes: list[np.ndarray]) -> np.ndarray:
    out = np.zeros(len(codes[0]), dtype=np.int64)
    for c in codes:
        out = out * (int(c.max()) + 1) + c
    return out


def aligned_ranks(y: np.ndarray, codes: list[np.ndarray], names: list[str], digits: int) -> dict[str, np.ndarray]:
    """Aligned-and-ranked response for every effect of the full factorial model of one or two factors."""
    y = np.asarray(y, float)
    grand = y.mean()
    full = _group_mean(y, _cell_codes(codes))
    resid = y - full
    if len(codes) == 1:
        effects = {names[0]: full - grand}
    else:
        ma, mb = _group_mean(y, codes[0]), _group_mean(y, codes[1])
        effects = {names[0]: ma - grand, names[1]: mb - grand, ":".join(names): full - ma - mb + grand}
    return {k: stats.rankdata(np.round(resid + e, digits), method="average") for k, e in effects.items()}


def _onehot(codes: np.ndarray) -> np.ndarray:
    _, inv = np.unique(codes, return_inverse=True)
    return np.eye(inv.max() + 1)[inv]


def _fit(x: np.ndarray, y: np.ndarray) -> tuple[float, int]:
    """Residual sum of squares and rank of the least-squares fit of y on the columns of x."""
    beta, _, rank, _ = np.linalg.lstsq(x, y, rcond=None)
    r = y - x @ beta
    return float(r @ r), int(rank)


def _blocks(subject: np.ndarray, codes: list[np.ndarray]) -> list[np.ndarray]:
    """Nested design matrices: participant, + A, + B, + A:B (model order of `A*B + Error(participant)`)."""
    x = _onehot(subject)
    out = [x]
    terms = [codes[0]] if len(codes) == 1 else [codes[0], codes[1], _cell_codes(codes)]
    for c in terms:
        x = np.hstack([x, _onehot(c)])
        out.append(x)
    return out


def art_anova(y: np.ndarray, subject: np.ndarray, codes: list[np.ndarray], names: list[str],
              digits: int = 8) -> pd.DataFrame:
    """ART F tests: each effect tested on the response aligned and ranked for it (sequential SS, within)."""
    ranks = aligned_ranks(y, codes, names, digits)
    blocks = _blocks(subject, codes)
    rows = []
    for k, (term, r) in enumerate(ranks.items()):
        fits = [_fit(x, r) for x in blocks]
        rss_res, rank_res = fits[-1]
        df2 = len(r) - rank_res
        ss = fits[k][0] - fits[k + 1][0]
        df1 = fits[k + 1][1] - fits[k][1]
        f = (ss / df1) / (rss_res / df2)
        rows.append({"effect": term, "df1": float(df1), "df2": float(df2), "F": f,
                     "p": float(stats.f.sf(f, df1, df2)), "pes": ss / (ss + rss_res)})
    return pd.DataFrame(rows, columns=ANOVA_COLUMNS)


def art_contrasts(y: np.ndarray, subject: np.ndarray, codes: list[np.ndarray], names: list[str],
                  levels: list[list[str]], adjust: str, digits: int = 8) -> pd.DataFrame:
    """ART-C pairwise contrasts for every term (interaction cells concatenated, first factor fastest).

    Each term's aligned ranks are fitted by OLS on participant + all fixed cells; contrasts of the term's
    marginal means use that fit's residual variance (equal to emmeans on ARTool's aov for complete data).
    """
    nlev = [len(lv) for lv in levels]
    cell = codes[0] if len(codes) == 1 else codes[0] + nlev[0] * codes[1]
    ncell = int(np.prod(nlev))
    x = np.hstack([_onehot(subject), np.eye(ncell)[cell]])
    xtx_inv = np.linalg.pinv(x.T @ x)
    n_subj = x.shape[1] - ncell
    main = aligned_ranks(y, codes, names, digits)
    out = []
    terms = list(names) + ([":".join(names)] if len(names) == 2 else [])
    for term in terms:
        if term == ":".join(names) and len(names) == 2:
            # ART-C: the concatenated factor is aligned as the only fixed effect (y minus the grand mean)
            r = aligned_ranks(y, [cell], [term], digits)[term]
            lab = [f"{a},{b}" for b in levels[1] for a in levels[0]]
            w = np.eye(ncell)
        else:
            r = main[term]
            f = names.index(term)
            lab = list(levels[f])
            # marginal mean of a level: equal-weight average of the cells that contain it
            grid = np.array([(c % nlev[0], c // nlev[0]) for c in range(ncell)])
            w = (grid[:, f][None, :] == np.arange(nlev[f])[:, None]).astype(float)
            w /= w.sum(axis=1, keepdims=True)
        beta = xtx_inv @ (x.T @ r)
        resid = r - x @ beta
        rank = np.linalg.matrix_rank(x)
        df = float(len(r) - rank)
        sigma2 = float(resid @ resid) / df
        i, j, labels = pairs(lab)
        lmat = np.zeros((len(labels), x.shape[1]))
        lmat[:, n_subj:] = w[i] - w[j]
        est = lmat @ beta
        se = np.sqrt(sigma2 * np.einsum("ij,jk,ik->i", lmat, xtx_inv, lmat))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = est / se
        dfs = np.full(len(labels), df)
        p = 2.0 * stats.t.sf(np.abs(t), dfs)
        out.append(pd.DataFrame({"term": term, "contrast": labels, "estimate": est, "SE": se, "df": dfs, "t": t,
                                 "p": adjust_p(t, dfs, p, adjust, len(lab)), "adjust": adjust}))
    return pd.concat(out, ignore_index=True)[CONTRAST_COLUMNS]
