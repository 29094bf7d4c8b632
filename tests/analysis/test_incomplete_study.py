"""An incomplete study (participants who missed pages, single ratings, a cell, a style or a system) through the
CLI, against R (tests/analysis/r/make_reference.R, design `incomplete_study`): descriptives over every rating
(base R aggregate), rm-ANOVA / emmeans / Shapiro-Wilk over complete cases (afex drops incomplete participants
itself), ART over complete cases (ARTool's procedure in base R), and excluded.csv naming who left and why."""
from __future__ import annotations

import pandas as pd
import pytest
from tests.analysis.conftest import R_DIR, assert_abs, assert_rel, read_reference

from pipeline.commands.analysis import main

DESIGN = "incomplete_study"


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    folder = tmp_path_factory.mktemp("incomplete")
    main([f"ratings={R_DIR / DESIGN / 'ratings.csv'}", f"out={folder}"])
    return folder


def _csv(folder, name):
    return pd.read_csv(folder / name, keep_default_na=False, na_values=[""], dtype={"style": str, "system": str})


def test_descriptives_over_every_rating_equal_r(out):
    d = _csv(out, "descriptives.csv").fillna({"style": ""}).set_index(["system", "style"])
    ref = read_reference(DESIGN, "descriptives.csv").set_index(["system", "style"])
    assert sorted(d.index) == sorted(ref.index)
    d = d.loc[ref.index]
    assert (d["n"] == ref["n"]).all()
    for col in ("mean", "sd", "median"):
        assert_rel(d[col], ref[col], 1e-12, col)
    # no rating vanished: the system margins add up to the file's rows
    ratings = pd.read_csv(R_DIR / DESIGN / "ratings.csv")
    assert d.loc[[(s, "") for s in ("GT", "ZEGGS", "MG")], "n"].sum() == len(ratings)


def test_excluded_lists_who_left_which_test_and_why(out):
    ex = _csv(out, "excluded.csv")
    ref = read_reference(DESIGN, "excluded.csv")
    assert sorted(ex["participant"]) == ref["participant"].tolist() == ["P05", "P09", "P14"]
    ratings = pd.read_csv(R_DIR / DESIGN / "ratings.csv")
    for _, row in ex.iterrows():
        assert row["ratings_in_descriptives"] == (ratings["participant"] == row["participant"]).sum()
        assert row["left"] == "normality; rm_anova; art; emmeans; art_c"
        assert row["missing_cells"] in row["reason"] and "listwise" in row["reason"]
    assert ex.set_index("participant").loc["P05", "missing_cells"] == "ZEGGS,Sad"
    assert _csv(out, "selection.csv")["participants"].tolist() == [16 - len(ref)]


def test_rm_anova_over_complete_cases_equals_afex(out):
    a = _csv(out, "anova.csv")
    rm = a[a["method"] == "rm_anova"].set_index("effect")
    ref = read_reference(DESIGN, "anova.csv").set_index("effect")
    assert list(rm.index) == list(ref.index)
    for col in ("df1", "df2", "F", "pes"):
        assert_rel(rm[col], ref[col], 1e-9, col)
    assert_abs(rm["p"], ref["p"], 1e-10, "p")
    sph = read_reference(DESIGN, "sphericity.csv").set_index("effect")
    assert_rel(rm.loc[sph.index, "mauchly_W"], sph["W"], 1e-9, "Mauchly W")
    assert_rel(rm.loc[sph.index, "eps_GG"], sph["eps_GG"], 1e-9, "GG epsilon")


def test_art_over_complete_cases_equals_r(out):
    a = _csv(out, "anova.csv")
    art = a[a["method"] == "art"].set_index("effect")
    ref = read_reference(DESIGN, "art.csv").set_index("effect")
    for col in ("df1", "df2", "F"):
        assert_rel(art.loc[ref.index, col], ref[col], 1e-9, f"ART {col}")
    assert_abs(art.loc[ref.index, "p"], ref["p"], 1e-10, "ART p")


def test_emmeans_and_shapiro_over_complete_cases_equal_r(out):
    p = _csv(out, "posthoc.csv")
    em = p[p["method"] == "emmeans"].reset_index(drop=True)
    ref = read_reference(DESIGN, "emmeans.csv")
    ref = ref[ref["adjust"] == "tukey"].reset_index(drop=True)
    assert em["contrast"].tolist() == ref["contrast"].tolist()
    assert_rel(em["estimate"], ref["estimate"], 1e-9, "estimate")
    assert_rel(em["SE"], ref["SE"], 1e-9, "SE")
    assert_abs(em["p"], ref["p"], 5e-7, "tukey p")
    n = _csv(out, "normality.csv")
    res = n[n["scope"] == "residuals"].iloc[0]
    sw = read_reference(DESIGN, "shapiro.csv")
    sw = sw[sw["scope"] == "residuals"].iloc[0]
    assert abs(res["W"] - sw["W"]) < 1e-6 and abs(res["p"] - sw["p"]) < 1e-6
