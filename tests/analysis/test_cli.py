"""The CLI's outputs: every file and column of the issue, full precision, values equal to the R reference."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from tests.analysis.conftest import R_DIR, assert_abs, assert_rel, read_reference

from pipeline.commands.analysis import main

EXPECTED = {
    "descriptives.csv": ["study", "dataset", "system", "style", "n", "mean", "sd", "median"],
    "normality.csv": ["study", "dataset", "scope", "system", "style", "W", "p", "computable"],
    "anova.csv": ["study", "dataset", "method", "effect", "df1", "df2", "F", "p", "pes", "mauchly_W", "mauchly_p",
                  "eps_GG", "df1_GG", "df2_GG", "p_GG", "corrected", "selected"],
    "posthoc.csv": ["study", "dataset", "method", "term", "contrast", "estimate", "SE", "df", "t", "p", "adjust"],
}


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    out = tmp_path_factory.mktemp("stats") / "new" / "dir"
    main([f"ratings={R_DIR / 'two_factor_incomplete' / 'ratings.csv'}", f"out={out}"])
    return out


def _csv(out, name):
    return pd.read_csv(out / name, keep_default_na=False, na_values=[""], dtype={"style": str, "system": str})


def test_all_outputs_with_their_columns(outputs):
    for name, cols in EXPECTED.items():
        assert list(_csv(outputs, name).columns) == cols, name
    for name in ("table.md", "table.csv", "selection.csv", "excluded.csv", "boxplot.png", "interaction.png"):
        assert (outputs / name).stat().st_size > 0, name


def test_anova_rows_equal_afex_and_art_and_one_method_is_selected(outputs):
    a = _csv(outputs, "anova.csv")
    assert (a["study"] == "style").all() and (a["dataset"] == "TSG").all()
    rm = a[a["method"] == "rm_anova"].set_index("effect")
    ref = read_reference("two_factor_incomplete", "anova.csv").set_index("effect")
    assert_rel(rm.loc[ref.index, "F"], ref["F"], 1e-9, "F")   # parsed back from text: %.17g round-trips
    assert_abs(rm.loc[ref.index, "p"], ref["p"], 1e-10, "p")
    assert set(a.loc[a["selected"], "method"]) in ({"rm_anova"}, {"art"})
    sel = _csv(outputs, "selection.csv")
    assert sel["excluded"].tolist() == ["P07"]
    assert _csv(outputs, "excluded.csv")[["participant", "missing_cells"]].values.tolist() == [["P07", "ZEGGS,Old"]]


def test_posthoc_has_both_families_tukey_by_default(outputs):
    p = _csv(outputs, "posthoc.csv")
    assert set(p["method"]) == {"emmeans", "art_c"} and set(p["adjust"]) == {"tukey"}
    inter = p[(p["method"] == "emmeans") & (p["term"] == "system:style")]
    assert len(inter) == 24 * 23 // 2 and inter["contrast"].iat[0] == "GT,Happy - MM,Happy"


def test_descriptives_over_single_ratings(outputs):
    d = _csv(outputs, "descriptives.csv")
    raw = pd.read_csv(R_DIR / "two_factor_incomplete" / "ratings.csv")
    # every rating, P07's included: a participant missing one cell stays in the descriptives
    gt = raw[raw["system"] == "GT"]["rating"]
    row = d[(d["system"] == "GT") & d["style"].isna()].iloc[0]
    assert row["n"] == len(gt) and row["mean"] == gt.mean() and row["sd"] == pytest.approx(gt.std(), rel=1e-15)
    assert len(d) == 4 + 24


def test_table_markdown_layout(outputs):
    md = (outputs / "table.md").read_text().splitlines()
    assert "| System | TSG Style |" in md
    assert any(line.startswith("| GT | ") and " ± " in line for line in md)


def test_options_switch_adjust_and_correction(tmp_path):
    out = tmp_path / "o"
    main([f"ratings={R_DIR / 'labels_two_level' / 'ratings.csv'}", f"out={out}", "analysis.p_adjust=holm",
          "analysis.sphericity_correction=always"])
    p = _csv(out, "posthoc.csv")
    ref = read_reference("labels_two_level", "emmeans.csv")
    ref = ref[ref["adjust"] == "holm"]
    em = p[p["method"] == "emmeans"]
    assert_abs(em["p"], ref["p"], 1e-10, "holm p")
    a = _csv(out, "anova.csv")
    rm = a[a["method"] == "rm_anova"]
    assert (rm["corrected"] == (rm["df1"] > 1)).all()
    assert np.isnan(rm.loc[rm["df1"] == 1, "mauchly_W"]).all()
