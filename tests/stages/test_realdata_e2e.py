"""The real-data path end to end, on the replica of the release: `dvc exp run -S data=zeggs -S experiment=paper_smoke`
in a fresh copy of the repository, the user's folder byte-identical afterwards and the authors' v1 splits used."""
from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from pipeline.config import ROOT
from tests.stages.test_pipeline_e2e import fresh_clone

pytestmark = pytest.mark.slow


def checksums(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under `folder` (relative names), and the names of its sub-folders."""
    out = {}
    for path in sorted(folder.rglob("*")):
        rel = str(path.relative_to(folder))
        out[rel] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "<dir>"
    return out


def _run(cmd: list[str], repo: Path, env: dict, log: str) -> None:
    run = subprocess.run(cmd, cwd=repo, env=env, capture_output=True, text=True)
    (repo / log).write_text(run.stdout + run.stderr)
    assert run.returncode == 0, (run.stdout + run.stderr)[-4000:]


@pytest.mark.skipif(shutil.which("zip") is None, reason="Info-ZIP `zip` not installed (apt-get install zip)")
def test_paper_smoke_on_the_zipped_replica(tmp_path: Path) -> None:
    repo = tmp_path / "clone"
    env = fresh_clone(repo)
    raw = repo / "data" / "raw" / "zeggs"
    _run([sys.executable, "-m", "pipeline.data.replica", str(raw.relative_to(repo))], repo, env, "replica.log")
    assert sorted(p.name for p in raw.iterdir()) == ["Zeggs_data.z01", "Zeggs_data.z02", "Zeggs_data.zip", "info.csv"]
    before = checksums(raw)
    _run([sys.executable, "-m", "dvc", "exp", "run", "-S", "data=zeggs", "-S", "experiment=paper_smoke"], repo, env,
         "exp.log")
    assert checksums(raw) == before  # the user's data: byte-identical, nothing added
    assert not (repo / "data" / "synthetic").exists()  # nothing synthesised
    metrics = json.loads((repo / "reports" / "metrics.json").read_text())
    assert {"heldout", "unseen"} <= set(metrics)
    manifest = pd.read_csv(repo / "data" / "processed" / "manifest.csv")
    assert len(manifest) == 67 and set(manifest["mirror"]) == {"release"}
    v1 = set(yaml.safe_load((ROOT / "conf" / "data" / "zeggs.yaml").read_text())["heldout_takes"])
    for variant in ("all", "no_oration"):
        takes = pd.read_csv(repo / "models" / variant / "takes.csv")
        assert list(takes.columns) == ["take", "style", "split"]
        assert set(takes.loc[takes["split"] == "validation", "take"]) == v1 - (
            {"067_Speech_2"} if variant == "no_oration" else set())
        speech = takes[takes["style"] == "Speech"]
        assert sorted(speech.loc[speech["split"] == "train", "take"]) == (
            ["065_Speech_0", "066_Speech_1"] if variant == "all" else [])
        assert len(takes) == (67 if variant == "all" else 64)
