"""Configuration: the committed params.yaml is the composition of conf/, and Hydra overrides work."""
from __future__ import annotations

import subprocess
import sys

import pytest
import yaml
from omegaconf import OmegaConf

from pipeline.config import PARAMS, ROOT, compose, load_params
from pipeline.errors import UserError


def test_committed_params_equal_composition_of_defaults() -> None:
    committed = yaml.safe_load(PARAMS.read_text())
    composed = OmegaConf.to_container(compose(), resolve=True)
    assert committed == composed, "params.yaml is stale: run `python -m pipeline.config`"


def test_dvc_hydra_integration_is_configured() -> None:
    text = (ROOT / ".dvc" / "config").read_text()
    assert "[hydra]" in text and "config_dir = conf" in text and "config_name = config" in text


def test_group_override_switches_dataset() -> None:
    cfg = compose(["data=zeggs"])
    assert cfg.data.source == "zeggs"
    assert cfg.data.raw_dir.endswith("clean")


def test_dotted_overrides_on_params() -> None:
    cfg = load_params(["features.mirror=false"])
    assert cfg.features.mirror is False


def test_bad_overrides_are_user_errors() -> None:
    with pytest.raises(UserError):
        load_params(["features.mirror"])
    with pytest.raises(UserError):
        compose(["data=no_such_dataset"])


def test_stage_commands_exist_as_modules() -> None:
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for name, stage in stages.items():
        spec = stage.get("do", stage)
        cmd = spec["cmd"]
        assert cmd.startswith("python -m "), name
        module = cmd.split()[2]
        out = subprocess.run([sys.executable, "-c", f"import importlib.util as u; print(u.find_spec('{module}') is not None)"],
                             capture_output=True, text=True, cwd=ROOT)
        assert out.stdout.strip() == "True", f"stage {name}: module {module} not found"
