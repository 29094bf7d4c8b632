"""Run the whole analysis of every study x dataset run and lay the results out as the output tables."""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.anova import COLUMNS as RM_COLUMNS
from analysis.anova import rm_anova
from analysis.art import art_anova, art_contrasts
from analysis.normality import normality
from analysis.options import Options
from analysis.posthoc import emmeans_pairwise
from analysis.ratings import Run

log = logging.getLogger(__name__)

KEY = ["study", "dataset"]
DESCRIPTIVE_COLUMNS = KEY + ["system", "style", "n", "mean", "sd", "median"]
NORMALITY_COLUMNS = KEY + ["scope", "system", "style", "W", "p", "computable"]
ANOVA_COLUMNS = KEY + ["method"] + RM_COLUMNS + ["selected"]
POSTHOC_COLUMNS = KEY + ["method", "term", "contrast", "estimate", "SE", "df", "t", "p", "adjust"]
SELECTION_COLUMNS = KEY + ["selected", "reason", "residual_W", "residual_p", "participants", "excluded"]
EXCLUDED_COLUMNS = KEY + ["participant", "missing_cells", "ratings_in_descriptives", "left", "reason"]
# the outputs computed on participant x cell means, i.e. over complete cases only
CELL_TESTS = "normality; rm_anova; art; emmeans; art_c"


@dataclass
class Results:
    """Every output table of one analysis, ready to write."""

    descriptives: pd.DataFrame
    normality: pd.DataFrame
    anova: pd.DataFrame
    posthoc: pd.DataFrame
    selection: pd.DataFrame
    excluded: pd.DataFrame
    table: pd.DataFrame
    table_md: str


def _with_key(df: pd.DataFrame, run: Run) -> pd.DataFrame:
    df = df.copy()
    df.insert(0, "dataset", run.dataset)
    df.insert(0, "study", run.study)
    return df


def descriptives(run: Run) -> pd.DataFrame:
    """n, mean, SD and median over every single rating (participants missing a cell included): per system,
    and per system x style in a two-factor study."""
    r = run.ratings
    rows = []
    for sys in run.systems:
        x = r.loc[r["system"] == sys, "rating"].to_numpy()
        rows.append((sys, "", x.size, x.mean(), x.std(ddof=1) if x.size > 1 else np.nan, np.median(x)))
    if run.two_factor:
        for sys in run.systems:
            for sty in run.styles:
                x = r.loc[(r["system"] == sys) & (r["style"] == sty), "rating"].to_numpy()
                rows.append((sys, sty, x.size, x.mean(), x.std(ddof=1) if x.size > 1 else np.nan, np.median(x)))
    out = pd.DataFrame(rows, columns=["system", "style", "n", "mean", "sd", "median"])
    return _with_key(out, run)


def excluded_table(run: Run) -> pd.DataFrame:
    """Who left which test and why: each participant missing a cell, with the ratings still described."""
    n = run.ratings["participant"].value_counts()
    rows = [(pid, missing, int(n.get(pid, 0)), CELL_TESTS,
             f"no rating for cell(s) {missing}: the repeated-measures tests need every cell (listwise, as afex); "
             "the ratings stay in descriptives and table") for pid, missing in run.excluded]
    return pd.DataFrame(rows, columns=EXCLUDED_COLUMNS[len(KEY):])


def _long(run: Run) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Cell means as observation vectors: response, participant code, factor codes."""
    n, na, nb = run.cells.shape
    s, a, b = np.meshgrid(np.arange(n), np.arange(na), np.arange(nb), indexing="ij")
    codes = [a.ravel(), b.ravel()] if run.two_factor else [a.ravel()]
    return run.cells.ravel(), s.ravel(), codes


def select(norm: pd.DataFrame, options: Options) -> tuple[str, str, float, float]:
    """The paper's rule: rm-ANOVA when Shapiro-Wilk on the residuals keeps normality, ART otherwise."""
    res = norm[norm["scope"] == "residuals"].iloc[0]
    w, p = float(res["W"]), float(res["p"])
    a = options.normality_alpha
    if not bool(res["computable"]):
        return "art", "Shapiro-Wilk on the residuals not computable (constant or n outside 3..5000): ART", w, p
    if p < a:
        return "art", f"Shapiro-Wilk on the residuals W = {w:.4f}, p = {p:.3g} < {a}: normality violated, ART", w, p
    return "rm_anova", f"Shapiro-Wilk on the residuals W = {w:.4f}, p = {p:.3g} >= {a}: normality kept, rm-ANOVA", w, p


def analyse_run(run: Run, options: Options) -> dict[str, pd.DataFrame]:
    """Descriptives, normality, both ANOVAs, both post-hoc families and the selection for one run."""
    norm = normality(run.cells, run.systems, run.styles)
    method, reason, w, p = select(norm, options)
    rm = rm_anova(run.cells, run.factors, options)
    rm.insert(0, "method", "rm_anova")
    y, subj, codes = _long(run)
    levels = [run.systems, run.styles] if run.two_factor else [run.systems]
    art = art_anova(y, subj, codes, run.factors, options.rank_digits)
    art.insert(0, "method", "art")
    for col in RM_COLUMNS:
        if col not in art:
            art[col] = False if col == "corrected" else np.nan
    anova = pd.concat([rm, art[["method"] + RM_COLUMNS]], ignore_index=True)
    anova["selected"] = anova["method"] == method
    em = emmeans_pairwise(run.cells, run.factors, run.systems, run.styles, options.p_adjust)
    em.insert(0, "method", "emmeans")
    artc = art_contrasts(y, subj, codes, run.factors, levels, options.p_adjust, options.rank_digits)
    artc.insert(0, "method", "art_c")
    log.info("%s on %s: %d participants, %s (%s)", run.study, run.dataset, len(run.participants), method, reason)
    selection = pd.DataFrame([{"selected": method, "reason": reason, "residual_W": w, "residual_p": p,
                               "participants": len(run.participants),
                               "excluded": ";".join(pid for pid, _ in run.excluded)}])
    excluded = excluded_table(run)
    return {"descriptives": descriptives(run), "normality": _with_key(norm, run),
            "anova": _with_key(anova, run), "posthoc": _with_key(pd.concat([em, artc], ignore_index=True), run),
            "selection": _with_key(selection, run), "excluded": _with_key(excluded, run)}


def table2(desc: pd.DataFrame, options: Options) -> tuple[pd.DataFrame, str]:
    """The paper's Table 2 layout: one row per system, mean and SD per dataset x study."""
    marg = desc[desc["style"] == ""]
    systems = list(dict.fromkeys(marg["system"]))
    datasets = list(dict.fromkeys(marg["dataset"]))
    studies = list(dict.fromkeys(marg["study"]))
    short = {s: options.studies_short.get(s, s) for s in studies}
    cols = [(d, s) for d in datasets for s in studies if ((marg["dataset"] == d) & (marg["study"] == s)).any()]
    wide = pd.DataFrame({"system": systems})
    header = ["System"] + [f"{d} {short[s]}" for d, s in cols]
    md_rows = []
    for d, s in cols:
        part = marg[(marg["dataset"] == d) & (marg["study"] == s)].set_index("system")
        wide[f"{d}:{short[s]}:mean"] = [part["mean"].get(x, np.nan) for x in systems]
        wide[f"{d}:{short[s]}:sd"] = [part["sd"].get(x, np.nan) for x in systems]
    for i, sys in enumerate(systems):
        cells = []
        for d, s in cols:
            m, sd = wide.at[i, f"{d}:{short[s]}:mean"], wide.at[i, f"{d}:{short[s]}:sd"]
            cells.append("–" if np.isnan(m) else f"{m:.1f} ± {sd:.1f}")
        md_rows.append([sys] + cells)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in md_rows]
    md = "Ratings, mean ± SD over single ratings (layout of the paper's Table 2)\n\n" + "\n".join(lines) + "\n"
    return wide, md


def analyse(runs: list[Run], options: Options) -> Results:
    """Analyse every run and assemble the output tables."""
    parts: dict[str, list[pd.DataFrame]] = {}
    for run in runs:
        for key, df in analyse_run(run, options).items():
            parts.setdefault(key, []).append(df)
    cat = {k: pd.concat(v, ignore_index=True) for k, v in parts.items()}
    wide, md = table2(cat["descriptives"], options)
    return Results(cat["descriptives"][DESCRIPTIVE_COLUMNS], cat["normality"][NORMALITY_COLUMNS],
                   cat["anova"][ANOVA_COLUMNS], cat["posthoc"][POSTHOC_COLUMNS],
                   cat["selection"][SELECTION_COLUMNS], cat["excluded"][EXCLUDED_COLUMNS], wide, md)
