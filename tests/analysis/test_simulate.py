"""The simulated study: the paper's design, Table 2 reproduced within tolerance, seeded and byte-identical."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.analysis.conftest import paper_options

from analysis.options import Options
from analysis.ratings import load_runs
from analysis.report import descriptives
from analysis.simulate import calibrate, rating_moments, simulate
from pipeline.commands.analysis import main as stats_main
from pipeline.stages.simulate_ratings import main

ROOT = Path(__file__).resolve().parents[2]
CONF = yaml.safe_load((ROOT / "conf" / "stats" / "paper.yaml").read_text())


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sim")
    params = tmp / "params.yaml"
    params.write_text(yaml.safe_dump({"stats": CONF, "paths": {"ratings": str(tmp / "ratings")}}))
    main([f"paths.ratings={tmp / 'ratings'}"])  # the committed params.yaml: its stats are conf/stats/paper.yaml
    return params, tmp / "ratings" / "simulated.csv"


def test_options_hold_no_defaults_of_their_own():
    """conf/stats/paper.yaml is the one source of the analysis options."""
    with pytest.raises(TypeError):
        Options()
    opts = paper_options()
    for key, value in CONF["analysis"].items():
        got = getattr(opts, key)
        assert (list(got) if isinstance(got, tuple) else got) == value, key


def test_calibration_round_trip():
    shifts = np.array([-25.0, 5, 5, 5, 5, 5])
    mu, sigma = calibrate(11.8, 12.2, shifts, 0, 100)
    assert rating_moments(mu, sigma, shifts, 0, 100) == pytest.approx((11.8, 12.2), abs=1e-8)
    assert mu < 11.8  # the floor at 0 pulls the latent mean below the rating mean


def test_design_of_the_paper(simulated):
    runs = load_runs(simulated[1], paper_options(incomplete="error"))
    assert len(runs) == 6
    assert sum(len(r.participants) for r in runs) == 131 and min(len(r.participants) for r in runs) >= 20
    for run in runs:
        pages = run.ratings.groupby("participant")["page"].nunique()
        assert (pages == 12).all()
        assert run.systems == ["GT", "MM", "ZEGGS", "MG"]
        if run.study == "style":
            assert run.styles == ["Happy", "Sad", "Relaxed", "Old", "Angry", "Speech"]
            assert (run.ratings.groupby(["participant", "style", "system"]).size() == 2).all()
        else:
            assert not run.two_factor
        r = run.ratings["rating"]
        assert r.between(0, 100).all() and (r == np.round(r)).all()


def test_table2_reproduced_within_tolerance(simulated):
    sim = CONF["simulate"]
    for run in load_runs(simulated[1], paper_options()):
        d = descriptives(run)
        d = d[d["style"] == ""].set_index("system")
        for system, (mean, sd) in sim["targets"][run.study][run.dataset].items():
            assert abs(d.at[system, "mean"] - mean) <= sim["tolerance"], (run.study, run.dataset, system)
            assert abs(d.at[system, "sd"] - sd) <= sim["tolerance"], (run.study, run.dataset, system)
        assert d["mean"].idxmax() == "GT"


def test_same_params_byte_identical_and_seed_matters(simulated, tmp_path):
    params, out = simulated
    again = tmp_path / "simulated.csv"
    main([f"paths.ratings={tmp_path}"])
    assert again.read_bytes() == out.read_bytes()
    other = dict(CONF["simulate"], seed=CONF["simulate"]["seed"] + 1)
    assert not simulate(other)["rating"].equals(simulate(CONF["simulate"])["rating"])


@pytest.mark.slow
def test_stats_cli_on_the_simulation_is_deterministic(simulated, tmp_path):
    params, ratings = simulated
    outs = []
    for name in ("a", "b"):
        stats_main([f"ratings={ratings}", f"out={tmp_path / name}"])
        outs.append(tmp_path / name)
    for f in ("anova.csv", "posthoc.csv", "descriptives.csv", "table.csv", "table.md", "normality.csv"):
        assert (outs[0] / f).read_bytes() == (outs[1] / f).read_bytes(), f


@pytest.mark.slow
def test_simulation_shows_the_papers_reported_effects(simulated):
    """The yaml's claim: the default seed gives the post-hoc pattern the paper reports."""
    from analysis.report import analyse

    res = analyse(load_runs(simulated[1], paper_options()), paper_options())
    sel = dict(zip(zip(res.selection["study"], res.selection["dataset"]), res.selection["selected"]))
    ph = res.posthoc[res.posthoc["term"] == "system"]
    keep = [(m == "emmeans") == (sel[(s, d)] == "rm_anova")
            for m, s, d in zip(ph["method"], ph["study"], ph["dataset"])]
    p = ph[keep].set_index(["study", "dataset", "contrast"])["p"]
    for (study, dataset, contrast), value in p.items():
        if contrast.startswith("GT - "):
            assert value < 0.001, (study, dataset, contrast)
    assert p[("naturalness", "ours", "MM - ZEGGS")] > 0.05
    assert p[("appropriateness", "ours", "MM - ZEGGS")] < 0.01
    assert p[("appropriateness", "TSG", "MM - ZEGGS")] > 0.05 and p[("appropriateness", "TSG", "MM - MG")] > 0.05
    for dataset in ("ours", "TSG"):
        assert p[("style", dataset, "MM - ZEGGS")] < 0.001 and p[("style", dataset, "MM - MG")] > 0.05
    inter = res.anova[res.anova["selected"] & (res.anova["effect"] == "system:style")]
    assert len(inter) == 2 and (inter["p"] < 0.001).all()
