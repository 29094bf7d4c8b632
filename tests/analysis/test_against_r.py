"""The statistics against numbers computed by R (tests/analysis/r/make_reference.R): afex/car for rm-ANOVA and
sphericity, emmeans for contrasts, shapiro.test, and ARTool's procedure (base R aov) for ART and ART-C."""
from __future__ import annotations

import numpy as np
import pytest
from tests.analysis.conftest import (LEVELS, PARAMETRIC, R_DIR, assert_abs, assert_rel, cell_mean_frame, paper_options,
                                      read_reference)

from analysis.anova import rm_anova
from analysis.art import aligned_ranks, art_anova, art_contrasts
from analysis.normality import normality
from analysis.posthoc import emmeans_pairwise
from analysis.ratings import load_runs

STAT_RTOL = 1e-9
P_ATOL = 1e-10
TUKEY_ATOL = 5e-7  # R's ptukey itself is off by up to 2e-7 for 24 means
SW_ATOL = 1e-6


def _run(design: str):
    return load_runs(R_DIR / design / "ratings.csv", paper_options())[0]


@pytest.mark.parametrize("design", PARAMETRIC)
def test_rm_anova_matches_afex(design):
    run = _run(design)
    out = rm_anova(run.cells, run.factors, paper_options()).set_index("effect")
    ref = read_reference(design, "anova.csv").set_index("effect")
    assert list(out.index) == list(ref.index)
    for col in ("df1", "df2", "F", "pes"):
        assert_rel(out[col], ref[col], STAT_RTOL, f"{design} {col}")
    assert_abs(out["p"], ref["p"], P_ATOL, f"{design} p")


@pytest.mark.parametrize("design", PARAMETRIC)
def test_sphericity_matches_car(design):
    run = _run(design)
    out = rm_anova(run.cells, run.factors, paper_options()).set_index("effect")
    ref = read_reference(design, "sphericity.csv").set_index("effect")
    sub = out.loc[ref.index]
    assert_rel(sub["mauchly_W"], ref["W"], STAT_RTOL, f"{design} Mauchly W")
    assert_abs(sub["mauchly_p"], ref["p"], P_ATOL, f"{design} Mauchly p")
    assert_rel(sub["eps_GG"], ref["eps_GG"], STAT_RTOL, f"{design} GG epsilon")
    assert_abs(sub["p_GG"], ref["p_GG"], P_ATOL, f"{design} GG p")
    # effects with one df (a two-level factor) have no Mauchly test in car: epsilon 1, p unchanged
    one = out[~out.index.isin(ref.index)]
    assert (one["df1"] == 1).all() and one["mauchly_W"].isna().all() and (one["eps_GG"] == 1).all()


def test_incomplete_participant_is_excluded_like_afex():
    run = _run("two_factor_incomplete")
    assert run.excluded == [("P07", "ZEGGS,Old")]
    assert run.cells.shape == (19, 4, 6) and "P07" not in run.participants


@pytest.mark.parametrize("adjust", ["tukey", "holm", "bonferroni", "none"])
@pytest.mark.parametrize("design", PARAMETRIC)
def test_emmeans_contrasts(design, adjust):
    run = _run(design)
    out = emmeans_pairwise(run.cells, run.factors, run.systems, run.styles, adjust)
    ref = read_reference(design, "emmeans.csv")
    ref = ref[ref["adjust"] == adjust].reset_index(drop=True)
    assert out["term"].tolist() == ref["term"].tolist()
    assert out["contrast"].tolist() == ref["contrast"].tolist()
    assert_rel(out["estimate"], ref["estimate"], STAT_RTOL, "estimate")
    for col in ("SE", "df", "t"):
        assert_rel(out[col], ref[col], STAT_RTOL, col)
    assert_abs(out["p"], ref["p"], TUKEY_ATOL if adjust == "tukey" else P_ATOL, f"p ({adjust})")


@pytest.mark.parametrize("design", PARAMETRIC)
def test_shapiro_wilk(design):
    run = _run(design)
    out = normality(run.cells, run.systems, run.styles)
    key = ["scope", "system", "style"]
    ref = read_reference(design, "shapiro.csv").set_index(key).loc[out.set_index(key).index].reset_index()
    assert len(ref) == len(out)
    assert_abs(out["W"], ref["W"], SW_ATOL, "W")
    assert_abs(out["p"], ref["p"], SW_ATOL, "p")
    # R refuses a constant cell; it is reported not computable, never normal
    assert (out["computable"] == ref["W"].notna()).all()


def test_floor_cell_is_not_computable():
    out = normality(_run("two_factor").cells, *LEVELS["two_factor"]).set_index(["system", "style"])
    assert not out.loc[("MG", "Sad"), "computable"]


@pytest.mark.parametrize("design", list(LEVELS))
def test_art_aligned_ranks_and_anova(design):
    g, y, subject, codes, factors = cell_mean_frame(design)
    ranks = aligned_ranks(y, codes, factors, 8)
    ref_ranks = read_reference(design, "art_ranks.csv")
    keyed = g[["participant"] + factors].astype(str).agg("|".join, axis=1)
    ref_keyed = ref_ranks[["participant"] + factors].astype(str).agg("|".join, axis=1)
    order = ref_keyed.map({k: i for i, k in enumerate(keyed)}).to_numpy()
    for term, r in ranks.items():
        np.testing.assert_array_equal(r[order], ref_ranks[f"rank_{term}"].to_numpy(), err_msg=term)
    out = art_anova(y, subject, codes, factors).set_index("effect")
    ref = read_reference(design, "art.csv").set_index("effect")
    assert list(out.index) == list(ref.index)
    for col in ("df1", "df2", "F"):
        assert_rel(out[col], ref[col], STAT_RTOL, f"{design} ART {col}")
    assert_abs(out["p"], ref["p"], P_ATOL, f"{design} ART p")


@pytest.mark.parametrize("adjust", ["tukey", "holm", "none"])
@pytest.mark.parametrize("design", PARAMETRIC)
def test_art_c_contrasts(design, adjust):
    g, y, subject, codes, factors = cell_mean_frame(design)
    out = art_contrasts(y, subject, codes, factors, LEVELS[design], adjust)
    ref = read_reference(design, "artc.csv")
    ref = ref[ref["adjust"] == adjust].reset_index(drop=True)
    assert out["contrast"].tolist() == ref["contrast"].tolist()
    for col in ("estimate", "SE", "df", "t"):
        assert_rel(out[col], ref[col], STAT_RTOL, col)
    assert_abs(out["p"], ref["p"], TUKEY_ATOL if adjust == "tukey" else P_ATOL, f"p ({adjust})")
