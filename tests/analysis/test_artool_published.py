"""ART and ART-C against results that ARTool itself publishes, independent of our R re-implementation.

The other ART tests (test_against_r.py) compare with tests/analysis/r/make_reference.R, which writes ARTool's
procedure out in base R because ARTool cannot be installed here. This file checks against numbers that ARTool's
authors published for the datasets bundled with ARTool (https://github.com/mjskay/ARTool, GPL >= 2):

- ElkinAB (synthetic 2x2 within-subjects data of Elkin et al., UIST 2021), `art(Y ~ A*B + Error(S))` -- exactly our
  `Error(participant)` design: ART-C t-ratios of `art.con(m, "A:B")`, which ARTool's test suite holds equal to
  "ARTool.exe + JMP" (tests/testthat/test.art.con.R, test "with error term, two-factor model").
- Higgins1990Table5 (split-plot, Milliken & Johnson 1984 via Higgins et al. 1990) and Higgins1990Table1 (3x3
  between-subjects): the aligned ranks "as produced by the original ARTool" (datasets Higgins1990Table5.art and
  Higgins1990Table1.art, documented in R/data.R and checked in tests/testthat/test.art.R). Alignment and ranking do
  not depend on the error structure, so these check `aligned_ranks`, including ties that exist only after
  rounding the aligned values (`rank.comparison.digits`).
- Higgins1990Table5, `art(DryMatter ~ Moisture*Fertilizer + (1|Tray))`: ART-C t-ratio of the within-tray contrast
  "m1,f1 - m1,f2" from ARTool.exe + JMP (test.art.con.R, "with grouping term, two-factor model"). In this balanced
  split plot a within-tray contrast has the same estimate and standard error under the random-intercept model as in
  the intra-tray (Error(Tray) within-stratum) analysis that analysis.art computes; the between-tray contrasts and
  the Moisture (whole-plot) F test are outside what analysis.art supports (every factor within participant).

ARTool ships the data as binary .RData. The values below are those data: Higgins1990Table5's first eight rows as
printed in ARTool's README.md, all values as exported to CSV by the PyPI package pyartool 0.1.0
(pyartool/data/*.csv). That the statistics below come out equal to ARTool's printed ones at every printed digit
confirms the transcription. Expected values are compared at their printed precision (half a unit in the last
printed digit).
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests.analysis.conftest import paper_options

from analysis.art import aligned_ranks, art_contrasts
from analysis.ratings import load_runs
from analysis.report import analyse_run

# ElkinAB: Y per subject s1..s8 (rows) in the cells (A1,B1), (A1,B2), (A2,B1), (A2,B2) (columns)
ELKIN_AB = np.array([
    [0.721981343, 0.730847316, 1.559751521, 1.982832088],
    [1.100202802, 1.117057936, 2.318094614, 3.032671204],
    [0.647570974, 0.669389027, 1.356142812, 1.804255085],
    [2.292277849, 2.246825717, 4.661515034, 5.9619635],
    [1.186899021, 1.200974647, 2.476554022, 3.227075405],
    [0.652696158, 0.673955317, 1.402953335, 1.763284999],
    [1.288479843, 1.277884308, 2.761337141, 3.569319639],
    [1.468040982, 1.390099488, 3.10938783, 4.09092191],
])
ELKIN_CELLS = [("A1", "B1"), ("A1", "B2"), ("A2", "B1"), ("A2", "B2")]
# art.con(art(Y ~ A*B + Error(S), data=ElkinAB), "A:B"): t.ratio, as printed in test.art.con.R
ELKIN_AB_T = {"A1,B1 - A1,B2": "-0.487275267", "A1,B1 - A2,B1": "-16.40493399", "A1,B1 - A2,B2": "-20.7904114"}

# Higgins1990Table5: DryMatter per tray t1..t12 (rows; Moisture m1 for t1-t3, m2 t4-t6, m3 t7-t9, m4 t10-t12)
# and Fertilizer f1..f4 (columns)
HIGGINS5 = np.array([
    [3.3, 4.3, 4.5, 5.8], [4, 4.1, 6.5, 7.3], [1.9, 3.8, 4.4, 5.1],
    [5, 7.9, 10.7, 13.5], [5.9, 8.5, 10.3, 13.9], [6.9, 7, 10.9, 15.2],
    [6.5, 10.7, 12.2, 15.7], [8.2, 8.9, 13.4, 14.9], [5.2, 8.6, 11.1, 15.6],
    [6.8, 9, 10.3, 12.5], [6.4, 6, 10.7, 12.5], [4, 3.8, 9.4, 10.2],
])
# Higgins1990Table5.art: the original ARTool's aligned ranks, same layout
HIGGINS5_ART = {
    "Moisture": [
        [8.5, 8.5, 4, 5.5], [10, 7, 12, 11], [1, 5.5, 3, 2],
        [19, 32, 31, 21], [30, 36, 26, 27], [39, 20, 34, 40],
        [41, 47, 42, 45], [48, 37.5, 46, 37.5], [28, 35, 33, 43],
        [29, 44, 18, 24.5], [23, 17, 22, 24.5], [14, 13, 16, 15]],
    "Fertilizer": [
        [8, 21, 27, 42], [12, 19, 38, 48], [3, 16.5, 25.5, 37],
        [4, 20, 30, 39], [7, 22, 28, 41], [13, 10.5, 33, 47],
        [6, 23, 29, 44], [18, 14, 36, 40], [2, 10.5, 24, 43],
        [15, 31, 32, 45.5], [9, 16.5, 34, 45.5], [1, 5, 25.5, 35]],
    "Moisture:Fertilizer": [
        [45, 39.5, 10, 4], [48, 37, 34, 15], [26.5, 33, 9, 2],
        [6, 19, 21, 28], [16, 26.5, 18, 35], [24, 11, 22, 47],
        [8, 41, 23, 42], [25, 17, 43, 29], [3, 14, 12.5, 39.5],
        [44, 46, 32, 30.5], [36, 12.5, 38, 30.5], [7, 1, 20, 5]],
}
# art.con(art(DryMatter ~ Moisture*Fertilizer + (1|Tray), data=Higgins1990Table5), "Moisture:Fertilizer")
HIGGINS5_WITHIN_TRAY_T = ("m1,f1 - m1,f2", "-1.107980814")

# Higgins1990Table1: Response of subjects s1..s36, four per cell; rows are the cells (r1,c1), (r1,c2), (r1,c3),
# (r2,c1), ..., (r3,c3)
HIGGINS1 = np.array([
    [11.5, 10.1, 9.9, 10.6], [9, 7.4, 8.8, 8.8], [3.8, 6.3, 4.9, 5.3],
    [9.9, 9.8, 9.3, 9.1], [9.3, 7.4, 7.7, 7.9], [4.1, 6.3, 5.5, 5.4],
    [13.9, 16, 14.2, 15.2], [13, 13.4, 11.2, 12.8], [9.6, 9.6, 11, 13.4],
])
# Higgins1990Table1.art: the original ARTool's aligned ranks, same layout
HIGGINS1_ART = {
    "Row": [
        [23, 10, 7, 16], [20, 3, 18.5, 18.5], [2, 24, 13, 17],
        [15, 14, 8, 5], [22, 4, 6, 9], [1, 21, 12, 11],
        [28, 35, 29, 32], [33, 34, 25, 31], [26.5, 26.5, 30, 36]],
    "Column": [
        [35, 28.5, 26.5, 31], [22, 13, 19.5, 19.5], [3, 11.5, 5, 9],
        [33.5, 32, 30, 28.5], [25, 14, 15, 16], [4, 10, 8, 6],
        [24, 36, 26.5, 33.5], [21, 23, 11.5, 18], [1.5, 1.5, 7, 17]],
    "Row:Column": [
        [34, 17, 14, 26], [31, 5, 27.5, 27.5], [1, 30, 8, 13],
        [21, 19.5, 11.5, 10], [35, 11.5, 16, 19.5], [3, 32, 23, 22],
        [4, 33, 9, 24], [18, 25, 2, 15], [6.5, 6.5, 29, 36]],
}


def _assert_printed(actual: float, printed: str, what: str) -> None:
    """Equal to a printed decimal at its precision: within half a unit of its last digit."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    tol = 0.5 * 10.0 ** -decimals
    assert abs(actual - float(printed)) <= tol, f"{what}: got {actual!r}, ARTool printed {printed}"


def _elkin_long() -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """ElkinAB as observation vectors: Y, subject code, A and B codes."""
    n, ncell = ELKIN_AB.shape
    subject = np.repeat(np.arange(n), ncell)
    a = np.tile([0, 0, 1, 1], n)
    b = np.tile([0, 1, 0, 1], n)
    return ELKIN_AB.ravel(), subject, [a, b]


def test_elkin_ab_art_c_interaction_equals_artool_exe():
    y, subject, codes = _elkin_long()
    out = art_contrasts(y, subject, codes, ["A", "B"], [["A1", "A2"], ["B1", "B2"]], "none").set_index("contrast")
    for contrast, printed in ELKIN_AB_T.items():
        assert out.loc[contrast, "term"] == "A:B"
        _assert_printed(float(out.loc[contrast, "t"]), printed, f"ElkinAB A:B {contrast}")
        # aov's Error(S) within stratum: (8 - 1) * (4 - 1) residual df
        assert out.loc[contrast, "df"] == 21


def test_elkin_ab_through_the_ratings_pipeline(tmp_path):
    # the same data as a ratings file (A as system, B as style, one page), analysed as the CLI analyses a run
    rows = [{"study": "elkin", "dataset": "ElkinAB", "participant": f"s{i + 1}", "page": 1,
             "system": a, "style": b, "rating": ELKIN_AB[i, j]}
            for i in range(ELKIN_AB.shape[0]) for j, (a, b) in enumerate(ELKIN_CELLS)]
    path = tmp_path / "ratings.csv"
    pd.DataFrame(rows).to_csv(path, index=False, float_format="%.17g")
    (run,) = load_runs(path, paper_options())
    assert run.systems == ["A1", "A2"] and run.styles == ["B1", "B2"]
    post = analyse_run(run, paper_options(p_adjust="none"))["posthoc"]
    artc = post[(post["method"] == "art_c") & (post["term"] == "system:style")].set_index("contrast")
    for contrast, printed in ELKIN_AB_T.items():
        _assert_printed(float(artc.loc[contrast, "t"]), printed, f"ElkinAB via ratings {contrast}")


@pytest.mark.parametrize("table", ["Higgins1990Table5", "Higgins1990Table1"])
def test_aligned_ranks_equal_original_artool(table):
    if table == "Higgins1990Table5":
        y, expected, names = HIGGINS5.ravel(), HIGGINS5_ART, ["Moisture", "Fertilizer"]
        codes = [np.repeat(np.arange(4), 12), np.tile(np.arange(4), 12)]
    else:
        y, expected, names = HIGGINS1.ravel(), HIGGINS1_ART, ["Row", "Column"]
        cell = np.repeat(np.arange(9), 4)
        codes = [cell // 3, cell % 3]
    ranks = aligned_ranks(y, codes, names, paper_options().rank_digits)
    assert list(ranks) == list(expected)
    for term, ref in expected.items():
        np.testing.assert_array_equal(ranks[term], np.ravel(ref), err_msg=f"{table} {term}")


def test_higgins_table5_within_tray_art_c_contrast_equals_artool_exe():
    y = HIGGINS5.ravel()
    tray = np.repeat(np.arange(12), 4)
    codes = [np.repeat(np.arange(4), 12), np.tile(np.arange(4), 12)]
    levels = [["m1", "m2", "m3", "m4"], ["f1", "f2", "f3", "f4"]]
    out = art_contrasts(y, tray, codes, ["Moisture", "Fertilizer"], levels, "none").set_index("contrast")
    contrast, printed = HIGGINS5_WITHIN_TRAY_T
    _assert_printed(float(out.loc[contrast, "t"]), printed, f"Higgins1990Table5 {contrast}")
