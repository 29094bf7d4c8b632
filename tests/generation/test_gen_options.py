"""The generation options' numbers: a wrong kind or a value out of range is one line naming the key, exit 2, no
output, whether the option is used by this model or not; every shipped preset passes."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from pipeline.commands.generate import main
from pipeline.config import CONF_DIR
from pipeline.errors import UserError
from pipeline.generation.generator import Generator, generate_options
from pipeline.generation.options import NUMBERS, check_options

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("preset", sorted(p.stem for p in (CONF_DIR / "generate").glob("*.yaml")))
def test_every_shipped_preset_passes(preset) -> None:
    check_options(generate_options([], preset))


def test_every_checked_key_is_a_key_of_the_default_options() -> None:
    default = OmegaConf.to_container(generate_options(), resolve=False)
    for key in NUMBERS:
        node = default
        for part in key.split("."):
            assert isinstance(node, dict) and part in node, key
            node = node[part]


@pytest.mark.parametrize("override,match", [
    ("temperature=abc", "generate.temperature must be a finite number >= 0, got 'abc'"),
    ("temperature=-1", "generate.temperature must be a finite number >= 0, got -1"),
    ("temperature=inf", "generate.temperature must be a finite number >= 0, got inf"),
    ("temperature=nan", "generate.temperature must be a finite number"),
    ("temperature=true", "generate.temperature must be a finite number >= 0, got True"),
    ("latent_temperature=abc", "generate.latent_temperature"),  # checked though this model has no latent
    ("seed=x", "generate.seed must be an integer in 0..4294967295, got 'x'"),
    ("seed=1.5", "generate.seed must be an integer in 0..4294967295, got 1.5"),
    ("seed=4294967296", "generate.seed must be an integer in 0..4294967295"),
    ("samples=0", "generate.samples must be an integer >= 1, got 0"),
    ("blend_in_seconds=q", "generate.blend_in_seconds must be a finite number >= 0, got 'q'"),
    ("threads=0", "generate.threads must be an integer >= 1 or null, got 0"),
    ("streams=two", "generate.streams must be an integer >= 1 or null"),
    ("precision_digits=16", "generate.precision_digits must be an integer in 0..15, got 16"),
    ("pca.component=-1", "generate.pca.component must be an integer >= 0 or null"),
    ("pca.amount=lots", "generate.pca.amount must be a finite number, got 'lots'"),
    ("foot_lock.max_drift=-3", "generate.foot_lock.max_drift must be a finite number >= 0, got -3"),
    ("stage.seeds=0", "generate.stage.seeds must be an integer >= 1, got 0"),
])
def test_bad_numbers_are_one_line_naming_the_key(ws, tmp_path, capsys, override, match) -> None:
    out_dir = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main([f"checkpoint={ws.checkpoint}", f"speech={ws.talk}", f"style={ws.happy}", f"out={out_dir / 'x.bvh'}",
              override])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and match in err[0], err
    assert not out_dir.exists()


def test_a_bad_number_through_the_real_command_has_no_traceback(ws, tmp_path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "o.bvh"
    proc = subprocess.run([sys.executable, "-m", "pipeline.commands.generate", f"checkpoint={ws.checkpoint}",
                           f"speech={ws.talk}", f"style={ws.happy}", f"out={out}", "temperature=abc"],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=180)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["error: generate.temperature must be a finite number >= 0, got 'abc'"]
    assert not out.exists()


def test_the_api_checks_options_given_as_a_mapping(ws) -> None:
    options = OmegaConf.to_container(generate_options([f"checkpoint={ws.checkpoint}"]), resolve=False)
    options["samples"] = "3"  # a string from a hand-written dict is not taken for a number
    with pytest.raises(UserError, match="generate.samples must be an integer >= 1, got '3'"):
        Generator(None, options)


def test_integers_are_numbers_and_null_is_allowed_only_where_it_means_something() -> None:
    good = OmegaConf.to_container(generate_options(["temperature=1", "threads=null", "pca.component=2"]))
    check_options(good)
    with pytest.raises(UserError, match="generate.temperature must be a finite number >= 0, got None"):
        check_options({**good, "temperature": None})
