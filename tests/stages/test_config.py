"""Configuration: the committed params.yaml is the composition of conf/, and Hydra overrides work."""
from __future__ import annotations

import subprocess
import sys

import pytest
import yaml
from omegaconf import OmegaConf

from pipeline.config import PARAMS, ROOT, compose, full_config, stage_config
from pipeline.errors import UserError


def test_committed_params_equal_composition_of_defaults() -> None:
    committed = yaml.safe_load(PARAMS.read_text())
    composed = OmegaConf.to_container(compose(), resolve=True)
    assert committed == composed, "params.yaml is stale: run `python -m pipeline.commands.params`"


def test_dvc_hydra_integration_is_configured() -> None:
    text = (ROOT / ".dvc" / "config").read_text()
    assert "[hydra]" in text and "config_dir = conf" in text and "config_name = config" in text


def test_group_override_switches_dataset() -> None:
    cfg = compose(["data=zeggs"])
    assert cfg.data.source == "zeggs"
    assert cfg.data.raw_dir.endswith("clean")


def test_stage_overrides_follow_hydra_grammar() -> None:
    """Typed values, `+key=` adds, `~key` deletes, a group override composes conf/ (not a string "zeggs")."""
    cfg = stage_config(["features.mirror=false", "train.iters=7", "+train.note=x", "~train.eval"],
                       ["features", "train"])
    assert cfg.features.mirror is False and cfg.train.iters == 7 and cfg.train.note == "x" and "eval" not in cfg.train
    paper = stage_config(["model=zeggs"], ["model"])
    assert paper.model.generator.hidden_dim == 1024  # the group's file, not the string "zeggs"
    assert stage_config(["train.variants.all=[a,b]"], ["train"]).train.variants.all == ["a", "b"]


@pytest.mark.parametrize("bad", [["features.mirror"], ["features.nope=1"], ["+features.mirror=1"], ["~nope"],
                                 ["train.iters=5,10"], ["data=no_such_dataset"], ["features.mirror=[a"]])
def test_bad_overrides_are_user_errors(bad) -> None:
    with pytest.raises(UserError):
        stage_config(bad, ["features", "train"])


def test_stage_commands_exist_as_modules() -> None:
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for name, stage in stages.items():
        spec = stage.get("do", stage)
        cmd = spec["cmd"]
        assert cmd.startswith("python -m "), name
        module = cmd.split()[2]
        out = subprocess.run([sys.executable, "-c",
                              f"import importlib.util as u; print(u.find_spec('{module}') is not None)"],
                             capture_output=True, text=True, cwd=ROOT)
        assert out.stdout.strip() == "True", f"stage {name}: module {module} not found"


def test_dvc_exp_run_composes_conf_with_overrides(tmp_path) -> None:
    """`dvc exp run -S data=zeggs` composes conf/ through DVC's Hydra integration (dry run, on a copy)."""
    import shutil

    for name in ("conf", ".dvc"):
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("cache", "tmp"))
    shutil.copy(PARAMS, tmp_path / "params.yaml")
    # A probe stage that echoes composed values; the real stages read params.yaml the same way.
    (tmp_path / "dvc.yaml").write_text(
        "stages:\n  probe:\n    cmd: echo source=${data.source} model=${model.generator.hidden_dim}\n"
        "    params: [data.source]\n    outs: [probe.txt]\n"
    )
    env = {"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"}
    import os

    env = {**os.environ, **env}
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"], ["git", "commit", "-qm", "init"]):
        subprocess.run(cmd, cwd=tmp_path, check=True, env=env)
    dvc = [sys.executable, "-m", "dvc"]
    out = subprocess.run(dvc + ["exp", "run", "--dry", "-S", "data=zeggs", "-S", "model=zeggs"], cwd=tmp_path,
                         capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert "source=zeggs model=1024" in out.stdout


def test_a_plain_override_moves_the_keys_conf_derives_from_it(tmp_path, caplog) -> None:
    """params.yaml holds resolved values: `train.out_dir: ${paths.models}` is `models` there, and must follow."""
    cfg = full_config(["paths.models=/tmp/m", "paths.processed=/tmp/p", "data.unseen_style=Happy"])
    assert cfg.train.out_dir == "/tmp/m" and cfg.train.features_dir == "/tmp/p/features"
    assert cfg.train.variants.no_oration == ["Happy"] and cfg.generate.stage.sets.unseen.only_style == "Happy"
    moved = full_config(["paths.synthetic=/tmp/s"])
    assert moved.data.raw_dir == "/tmp/s" and moved.data.info_csv == "/tmp/s/info.csv"
    # what the composition of conf/ with the same overrides gives
    assert OmegaConf.to_container(full_config(["paths.models=/tmp/m"])) == OmegaConf.to_container(
        compose(["paths.models=/tmp/m"]), resolve=True)
    # a key given on the command line itself wins; untouched keys stay as params.yaml has them
    both = full_config(["paths.models=/tmp/m", "train.out_dir=/tmp/own"])
    assert both.train.out_dir == "/tmp/own" and both.train.features_dir == "data/processed/features"
    # a value set by hand in params.yaml (not its interpolation's) is kept, and the log says so
    edited = yaml.safe_load(PARAMS.read_text())
    edited["train"]["out_dir"] = "mine"
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(edited))
    with caplog.at_level("WARNING", logger="pipeline.config"):
        kept = full_config(["paths.models=/tmp/m"], tmp_path / "params.yaml")
    assert kept.train.out_dir == "mine" and "train.out_dir stays 'mine'" in caplog.text
    with pytest.raises(UserError, match="bad override"):
        full_config(["~paths.models"])
