"""Repeated-measures ANOVA of participant cell means (pingouin, which matches afex/car), with sphericity."""
from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pingouin as pg
from scipy import stats

from analysis.options import Options

COLUMNS = ["effect", "df1", "df2", "F", "p", "pes", "mauchly_W", "mauchly_p", "eps_GG", "df1_GG",
           "df2_GG", "p_GG", "corrected"]


def long_frame(cells: np.ndarray) -> pd.DataFrame:
    """(participants, A, B) cell means as a long frame with integer-coded factors s, a, b and response y."""
    n, na, nb = cells.shape
    s, a, b = np.meshgrid(np.arange(n), np.arange(na), np.arange(nb), indexing="ij")
    # integer-coded labels: pingouin's pivot must not see a level named like the response column
    return pd.DataFrame({"s": s.ravel(), "a": a.ravel(), "b": b.ravel(), "y": cells.ravel()})


def rm_anova(cells: np.ndarray, factors: list[str], options: Options) -> pd.DataFrame:
    """F, df, p, partial eta^2, Mauchly's W and p, and Greenhouse-Geisser epsilon for every within effect."""
    d = long_frame(cells)
    within = ["a", "b"] if len(factors) == 2 else "a"
    if len(factors) == 1:
        d = d.groupby(["s", "a"], as_index=False)["y"].mean()
    with warnings.catch_warnings():
        # pingouin 0.7 trips pandas' deprecation warnings internally; nothing the user can act on
        warnings.filterwarnings("ignore", module="pingouin")
        t = pg.rm_anova(data=d, dv="y", within=within, subject="s", correction=True, detailed=True,
                        effsize="np2")
    t = t[t["Source"] != "Error"].reset_index(drop=True)
    names = factors + ([":".join(factors)] if len(factors) == 2 else [])
    df1 = t["ddof1"].to_numpy(float) if "ddof1" in t else t["DF"].to_numpy(float)[: len(names)]
    if "ddof2" in t:
        df2 = t["ddof2"].to_numpy(float)
    else:
        df2 = np.array([(cells.shape[0] - 1) * df1[0]])
    out = pd.DataFrame({"effect": names, "df1": df1, "df2": df2, "F": t["F"].to_numpy(float),
                        "p": t["p_unc"].to_numpy(float), "pes": t["np2"].to_numpy(float)})
    eps = t["eps"].to_numpy(float) if "eps" in t else np.ones(len(names))
    w = t["W_spher"].to_numpy(float) if "W_spher" in t else np.full(len(names), np.nan)
    pw = t["p_spher"].to_numpy(float) if "p_spher" in t else np.full(len(names), np.nan)
    one_df = df1 <= 1
    # a one-df effect is spherical by construction: R reports no Mauchly test and epsilon 1 for it
    eps = np.where(one_df, 1.0, eps)
    out["mauchly_W"] = np.where(one_df, np.nan, w)
    out["mauchly_p"] = np.where(one_df, np.nan, pw)
    out["eps_GG"] = eps
    out["df1_GG"] = eps * df1
    out["df2_GG"] = eps * df2
    out["p_GG"] = stats.f.sf(out["F"].to_numpy(), out["df1_GG"].to_numpy(), out["df2_GG"].to_numpy())
    mode = options.sphericity_correction
    if mode == "always":
        corrected = ~one_df
    elif mode == "never":
        corrected = np.zeros(len(names), bool)
    else:
        corrected = ~one_df & (out["mauchly_p"].to_numpy() < options.sphericity_alpha)
    out["corrected"] = corrected
    return out[COLUMNS]
