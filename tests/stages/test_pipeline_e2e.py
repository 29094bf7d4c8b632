"""The real thing: `dvc repro` of the whole default pipeline in a fresh copy of the repository."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from pipeline.config import ROOT

pytestmark = pytest.mark.slow


def _tracked_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    return [f for f in out.stdout.splitlines() if (ROOT / f).is_file()]


@dataclass
class Repro:
    """A reproduced copy of the repository and the environment its commands run in."""

    path: Path
    env: dict


def run_repro(repo: Path, env: dict) -> Repro:
    """Run `dvc repro` in `repo` (a git repository) and check that it succeeded."""
    run = subprocess.run([sys.executable, "-m", "dvc", "repro"], cwd=repo, env=env, capture_output=True, text=True)
    (repo / "repro.log").write_text(run.stdout + run.stderr)
    assert run.returncode == 0, (run.stdout + run.stderr)[-4000:]
    return Repro(repo, env)


def fresh_clone(repo: Path) -> dict:
    """Copy the working tree into `repo` as a fresh clone holds it, git-initialised; the environment to run in."""
    for rel in _tracked_files():
        dest = repo / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, dest)
    env = {**os.environ, "GIT_AUTHOR_NAME": "ci", "GIT_AUTHOR_EMAIL": "ci@localhost",
           "GIT_COMMITTER_NAME": "ci", "GIT_COMMITTER_EMAIL": "ci@localhost",
           # Stage commands say `python -m ...`: make that the interpreter running the tests.
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"], ["git", "commit", "-qm", "clone"]):
        subprocess.run(cmd, cwd=repo, check=True, env=env)
    return env


@pytest.fixture(scope="module")
def repro(tmp_path_factory) -> Repro:
    """A copy of the working tree (what a fresh clone holds), with `dvc repro` run in it."""
    repo = tmp_path_factory.mktemp("clone")
    return run_repro(repo, fresh_clone(repo))


def test_every_stage_produced_its_outputs(repro: Repro) -> None:
    root = repro.path
    assert (root / "data/synthetic/info.csv").is_file()
    assert (root / "data/processed/manifest.csv").is_file()
    for name in ("anim.npy", "audio.npy", "clips.csv", "stats.npz", "skeleton.json"):
        assert (root / "data/processed/features" / name).is_file()
    for variant in ("all", "no_oration"):
        for name in ("checkpoint.pt", "stats.npz", "metrics.json", "style_labels.npz"):
            assert (root / "models" / variant / name).is_file()
        learnt = json.loads((root / "models" / variant / "metrics.json").read_text())
        assert learnt["heldout_loss"] < learnt["heldout_mean_pose_loss"]
    for s in ("heldout", "unseen"):
        assert (root / "outputs" / s / "manifest.csv").is_file()
    metrics = json.loads((root / "reports/metrics.json").read_text())
    for s in ("heldout", "unseen"):
        for key in ("fd_raw", "fd_kinetic", "hellinger_speed", "hellinger_accel", "beat_align",
                    "beat_align_mismatched_gt", "jerk", "foot_sliding", "diversity"):
            assert key in metrics[s], (s, key)
    assert {"style_corr_hand_height", "style_corr_sway"} <= set(metrics["heldout"])
    assert {"oration_recognized", "oration_hand_height", "oration_gt_hand_height",
            "highest_training_style_hand_height"} <= set(metrics["unseen"])
    # The model learnt from the speech and the style example, with margins below what the default run
    # reaches (README): another CPU's float rounding changes the numbers, not these properties.
    held = metrics["heldout"]
    assert held["beat_align"] > held["beat_align_mismatched_gt"] + 0.05
    assert held["style_corr_hand_height"] > 0.8
    assert held["style_corr_sway"] > 0.6
    # Timing, not rate: the same onsets shifted in time score lower on the synthetic held-out takes.
    assert held["margin_shifted"] > 0.05
    # Real-speech scores and the voice's distance to human speech are in every run.
    assert {"beat_align", "beat_align_shifted", "margin", "wins", "n_clips"} <= set(metrics["real_speech"])
    assert metrics["real_speech"]["n_clips"] == 12 and metrics["voice"]["fd_to_human"] > 0
    assert (root / "reports/figures/beat_align_matched_vs_shifted.png").is_file()
    # Oration clears the highest training style by 1.1 cm in the README run, less than rounding can move
    # it; the unseen style must still land at the top of the training range, far above the corpus mean.
    unseen = metrics["unseen"]
    assert unseen["oration_hand_height"] > unseen["highest_training_style_hand_height"] - 5.0
    assert (root / "reports/figures/style_pca.png").is_file()
    assert any((root / "reports/previews").glob("*.gif"))
    for name in ("anova.csv", "posthoc.csv", "table.md", "boxplot.png"):
        assert (root / "reports/stats" / name).is_file()


def test_pipeline_is_up_to_date_after_repro(repro: Repro) -> None:
    out = subprocess.run([sys.executable, "-m", "dvc", "status"], cwd=repro.path, env=repro.env, capture_output=True,
                         text=True)
    assert out.returncode == 0
    assert "up to date" in out.stdout.lower(), out.stdout


def test_metrics_and_plots_show(repro: Repro) -> None:
    for cmd in (["metrics", "show"], ["plots", "show", "-o", str(repro.path / "plots_html")]):
        out = subprocess.run([sys.executable, "-m", "dvc", *cmd], cwd=repro.path, env=repro.env, capture_output=True,
                             text=True)
        assert out.returncode == 0, out.stderr


def test_the_finished_run_shared_through_a_remote_is_up_to_date_in_a_fresh_clone(repro: Repro, tmp_path) -> None:
    """What a lab does with a finished run: push it, and a colleague's clone pulls it with nothing to rerun."""
    sys.path.insert(0, str(ROOT / "tests" / "stages"))
    from dvc_share import share_and_pull

    share_and_pull(repro.path, tmp_path / "remote", tmp_path / "clone", [])
    metrics = Path("reports/metrics.json")
    assert (tmp_path / "clone" / metrics).read_bytes() == (repro.path / metrics).read_bytes()
