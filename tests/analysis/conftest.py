"""Fixtures for the analysis tests: the R reference designs in tests/analysis/r (see make_reference.R)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

R_DIR = Path(__file__).resolve().parent / "r"
LEVELS = {
    "one_factor": [["GT", "MM", "ZEGGS", "MG"]],
    "two_factor": [["GT", "MM", "ZEGGS", "MG"], ["Happy", "Sad", "Relaxed", "Old", "Angry", "Speech"]],
    "two_factor_incomplete": [["GT", "MM", "ZEGGS", "MG"], ["Happy", "Sad", "Relaxed", "Old", "Angry", "Speech"]],
    "labels_two_level": [["beta", "alpha", "gamma"], ["loud", "soft"]],
    "unbalanced_two": [["GT", "MM", "MG"], ["Happy", "Sad", "Old"]],
    "unbalanced_one": [["GT", "MM", "ZEGGS", "MG"]],
}
PARAMETRIC = ["one_factor", "two_factor", "two_factor_incomplete", "labels_two_level"]


def read_reference(design: str, name: str) -> pd.DataFrame:
    """One table written by make_reference.R (strings kept as written, "NA" as NaN in numeric columns)."""
    df = pd.read_csv(R_DIR / design / name, dtype=str, keep_default_na=False)
    for col in df.columns:
        if col in {"effect", "term", "contrast", "adjust", "scope", "system", "style", "participant"}:
            continue
        df[col] = pd.to_numeric(df[col], errors="coerce")  # R writes NA as "NA"
    if "effect" in df:
        df["effect"] = df["effect"].str.replace(" ", "")
    return df


def cell_mean_frame(design: str) -> tuple[pd.DataFrame, np.ndarray, np.ndarray, list[np.ndarray], list[str]]:
    """Participant x cell means of a design's ratings, with participant and factor codes (no exclusion)."""
    from analysis.ratings import read_ratings

    df = read_ratings(R_DIR / design / "ratings.csv")
    factors = ["system", "style"] if (df["style"] != "").any() else ["system"]
    g = df.groupby(["participant"] + factors, sort=False)["rating"].mean().reset_index()
    codes = [pd.Index(LEVELS[design][i]).get_indexer(g[f]) for i, f in enumerate(factors)]
    subject = pd.Index(g["participant"].unique()).get_indexer(g["participant"])
    return g, g["rating"].to_numpy(), subject, codes, factors


@pytest.fixture
def r_dir() -> Path:
    """Folder of the R reference designs."""
    return R_DIR


def assert_rel(actual, expected, rtol: float, what: str) -> None:
    """Relative closeness with NaN in the same places."""
    a, e = np.asarray(actual, float), np.asarray(expected, float)
    assert np.array_equal(np.isnan(a), np.isnan(e)), f"{what}: NaN pattern differs"
    ok = ~np.isnan(e)
    err = np.abs(a[ok] - e[ok]) / np.maximum(np.abs(e[ok]), 1e-300)
    assert err.size == 0 or err.max() <= rtol, f"{what}: max relative error {err.max():.3g}"


def assert_abs(actual, expected, atol: float, what: str) -> None:
    """Absolute closeness with NaN in the same places."""
    a, e = np.asarray(actual, float), np.asarray(expected, float)
    assert np.array_equal(np.isnan(a), np.isnan(e)), f"{what}: NaN pattern differs"
    ok = ~np.isnan(e)
    err = np.abs(a[ok] - e[ok])
    assert err.size == 0 or err.max() <= atol, f"{what}: max absolute error {err.max():.3g}"


def paper_options(**overrides):
    """The analysis options of conf/stats/paper.yaml (their one source), with keyword overrides."""
    from analysis.options import options_from_mapping
    from pipeline.config import compose

    return options_from_mapping(compose().stats.analysis, **overrides)
