"""How a lab shares its results: a finished run's outputs pushed to a DVC remote (here a local folder) and
pulled into a fresh clone, where `dvc status` finds nothing to reproduce and the outputs are byte-identical.

The fast test shares a run of the `simulate_ratings` stage; the end-to-end test (tests/test_pipeline_e2e.py)
shares the whole default pipeline the same way with `share_and_pull`.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from dvc_share import dvc, fresh_copy, share_and_pull  # noqa: E402


def test_a_finished_run_pulled_into_a_fresh_clone_is_up_to_date(tmp_path) -> None:
    repo = fresh_copy(tmp_path / "lab")
    dvc("repro", "simulate_ratings", cwd=repo)
    share_and_pull(repo, tmp_path / "remote", tmp_path / "clone", ["simulate_ratings"])
    out = Path("data/ratings/simulated.csv")
    assert (tmp_path / "clone" / out).read_bytes() == (repo / out).read_bytes()
    # an edit is seen: a changed parameter makes the stage stale again
    params = tmp_path / "clone" / "params.yaml"
    params.write_text(params.read_text().replace("seed: 20230502", "seed: 20230503"))
    assert "changed" in dvc("status", "simulate_ratings", cwd=tmp_path / "clone").stdout
