"""The replica of the ZEGGS release: its take list, the layout of its split zip and info.csv, two calibrations."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.config import compose
from pipeline.data import ingest, replica, split_zip
from pipeline.motion.bvh import read_bvh

needs_zip = pytest.mark.skipif(shutil.which("zip") is None, reason="Info-ZIP `zip` not installed (apt-get install zip)")


def test_take_list_is_the_releases(official_dir: Path) -> None:
    real = pd.read_csv(official_dir / "info.csv", dtype=str, keep_default_na=False)
    plain = real[~real["anim_bvh"].str.contains("_mirror")]
    ours = replica.release_takes()
    assert ours["take"].tolist() == [Path(b).stem for b in plain["anim_bvh"]]
    assert ours["style"].tolist() == plain["style"].tolist()
    assert ours["capture_session"].tolist() == plain["capture_session"].tolist()
    assert ours["validation"].tolist() == plain["validation"].tolist()
    assert list(replica.INFO_COLUMNS) == list(real.columns)


def test_replica_never_replaces_a_folder_with_content(tmp_path: Path) -> None:
    user = tmp_path / "zeggs"
    user.mkdir()
    (user / "info.csv").write_text("the real one\n")
    with pytest.raises(replica.UserError, match="not empty"):
        replica.write_replica(user, {}, zipped=True)
    assert [p.name for p in user.iterdir()] == ["info.csv"] and (user / "info.csv").read_text() == "the real one\n"


def test_session_skeleton_differs_by_the_configured_amount() -> None:
    from pipeline.data.zeggs_skeleton import zeggs_skeleton

    base = zeggs_skeleton(90.0)
    other = replica.session_skeleton(base, 0.5)
    diff = np.linalg.norm(other.offsets - base.offsets, axis=1)
    assert diff[0] == 0 and diff.max() == pytest.approx(0.5) and other.names == base.names


@pytest.fixture(scope="module")
def zipped(tmp_path_factory) -> Path:
    if shutil.which("zip") is None:
        pytest.skip("Info-ZIP `zip` not installed")
    out = tmp_path_factory.mktemp("replica") / "zeggs"
    cfg = compose(["data=zeggs", "data.replica.take_seconds=[1.0,1.2]"])
    from omegaconf import OmegaConf

    return replica.write_replica(out, OmegaConf.to_container(cfg, resolve=True), zipped=True)


@needs_zip
def test_replica_has_the_release_layout(zipped: Path, tmp_path: Path) -> None:
    assert sorted(p.name for p in zipped.iterdir()) == ["Zeggs_data.z01", "Zeggs_data.z02", "Zeggs_data.zip",
                                                         "info.csv"]
    clean = tmp_path / "clean"
    assert split_zip.extract_clean(zipped / "Zeggs_data.zip", clean) == 3 * 67
    takes = replica.release_takes()["take"]
    expected = {f"{t}{s}" for t in takes for s in ("_x_1_0.bvh", "_x_1_0.wav", "_mirror_x_1_0.bvh")}
    assert {p.name for p in clean.iterdir()} == expected
    info = pd.read_csv(zipped / "info.csv", dtype=str, keep_default_na=False)
    assert list(info.columns) == replica.INFO_COLUMNS and len(info) == 134
    # the release's row order: per capture session, its takes then their mirror rows
    assert info["anim_bvh"].iloc[:31].str.contains("_mirror").sum() == 0
    assert info["anim_bvh"].iloc[31:62].str.endswith("_mirror.bvh").all()
    styles = list(compose(["data=zeggs"]).data.styles)
    table, spread = ingest.validate_takes(clean, zipped / "info.csv", styles, 60.0, 0.5, 1.0)
    assert len(table) == 67 and (table["mirror"] == "release").all()
    assert 0.4 < spread["spread_cm"].max() <= 0.5 + 1e-6  # two calibrations, up to about 0.5 cm apart
    s1 = read_bvh(clean / "001_Neutral_0_x_1_0.bvh").offsets
    s2 = read_bvh(clean / "065_Speech_0_x_1_0.bvh").offsets
    assert np.abs(s1 - s2).max() > 0.3
    with pytest.raises(ingest.UserError, match="OFFSET differs"):  # the old exact tolerance refuses it
        ingest.validate_takes(clean, zipped / "info.csv", styles, 60.0, 0.5, 1e-3)


def _checksums(folder: Path) -> dict[str, str]:
    import hashlib

    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "<dir>"
            for p in sorted(folder.rglob("*"))}


def _stage(module: str, cwd: Path) -> None:
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    run = subprocess.run([sys.executable, "-m", module], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]


@needs_zip
@pytest.mark.parametrize("data", ["zeggs", pytest.param("zeggs_clean", marks=pytest.mark.slow)])
def test_data_stages_leave_the_users_folder_byte_identical(zipped: Path, tmp_path: Path, data: str) -> None:
    """extract and ingest (data=zeggs), ingest and features (data=zeggs_clean) on a real-layout folder: it is
    byte-identical afterwards."""
    from pipeline.config import write_params

    raw = tmp_path / "data" / "raw" / "zeggs"
    shutil.copytree(zipped, raw)
    if data == "zeggs_clean":  # a user who extracted the archive themselves
        split_zip.extract_clean(raw / "Zeggs_data.zip", raw / "clean")
        for part in raw.glob("Zeggs_data.*"):
            part.unlink()
    write_params(tmp_path / "params.yaml", [f"data={data}", "features.workers=1"])
    before = _checksums(raw)
    # the fast variant stops after ingest (the features stage, like every later one, only reads the takes; the
    # slow variant and tests/stages/test_realdata_e2e.py run it and the rest of the pipeline)
    stages = ["pipeline.stages.extract", "pipeline.stages.ingest"] if data == "zeggs" else [
        "pipeline.stages.ingest", "pipeline.stages.features"]
    for module in stages:
        _stage(module, tmp_path)
    assert _checksums(raw) == before
    manifest = pd.read_csv(tmp_path / "data" / "processed" / "manifest.csv")
    assert len(manifest) == 67 and set(manifest["mirror"]) == {"release"}
    if "pipeline.stages.features" not in stages:
        return
    clips = pd.read_csv(tmp_path / "data" / "processed" / "features" / "clips.csv")
    speeds = {1.0, *compose([f"data={data}"]).features.speed_ratios}
    assert len(clips) == 67 * 2 * len(speeds)  # every take and its mirror (the release's mirror take), each speed
    assert set(clips.loc[clips["take"] == "067_Speech_2", "split"]) == {"heldout"}
    assert set(clips.loc[clips["take"] == "065_Speech_0", "split"]) == {"train"}
