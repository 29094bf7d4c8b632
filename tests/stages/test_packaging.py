"""The wheel works without the checkout: a non-editable install carries conf/ and the console scripts."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.config import ROOT


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """`pip install --no-deps .` (not editable) into a fresh target folder."""
    target = tmp_path_factory.mktemp("site")
    run = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                          "--target", str(target), str(ROOT)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    return target


def _run_elsewhere(installed: Path, tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(installed)}
    return subprocess.run([sys.executable, *args], cwd=tmp_path, env=env, capture_output=True, text=True)


def test_installed_package_composes_its_own_conf(installed: Path, tmp_path: Path) -> None:
    probe = _run_elsewhere(installed, tmp_path, "-c", "import pipeline.config as c; print(c.CONF_DIR)")
    assert probe.returncode == 0, probe.stderr
    assert Path(probe.stdout.strip()) == installed / "pipeline" / "conf"
    run = _run_elsewhere(installed, tmp_path, "-m", "pipeline.commands.summary", "model=tiny")
    assert run.returncode == 0, run.stderr[-2000:]
    assert "total_params" in run.stdout


def test_console_scripts_are_declared(installed: Path) -> None:
    (dist,) = installed.glob("zeroeggs_repro-*.dist-info")
    entry_points = (dist / "entry_points.txt").read_text()
    for name, target in [("zeggs-generate", "pipeline.commands.generate:main"),
                         ("zeggs-stats", "pipeline.commands.analysis:main"),
                         ("zeggs-train", "pipeline.stages.train:main")]:
        assert f"{name} = {target}" in entry_points
    assert (installed / "bin" / "zeggs-generate").is_file()


def test_data_files_ship_in_the_wheel(installed: Path) -> None:
    """What the code reads beside its modules: the take list of the release and the shipped speech clips."""
    assert (installed / "pipeline" / "data" / "zeggs_takes.csv").is_file()
    assert len(list((installed / "pipeline" / "assets" / "ljspeech").glob("*.wav"))) >= 10
    assert (installed / "pipeline" / "conf" / "experiment" / "paper_smoke.yaml").is_file()
