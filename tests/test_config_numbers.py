"""The numeric config checks (pipeline.config_numbers) and their tables: every shipped preset passes, every
table key exists, and a wrong kind or an out-of-range value is one line naming the key, from the real commands."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from pipeline.commands.render import NUMBERS as RENDER
from pipeline.config import CONF_DIR, compose
from pipeline.config_numbers import check_numbers, number_problem
from pipeline.errors import UserError
from pipeline.generation.options import check_options
from pipeline.model.training import NUMBERS as TRAIN
from pipeline.model.training import check_train_numbers

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("value,spec,problem", [
    (3, (int, 1, None, False), None),
    (3, (float, 0, None, False), None),         # an integer is a number
    (2.0, (int, 0, None, False), "k must be an integer >= 0, got 2.0"),
    (True, (int, 0, None, False), "k must be an integer >= 0, got True"),
    ("7", (int, 0, 9, False), "k must be an integer in 0..9, got '7'"),
    (10, (int, 0, 9, False), "k must be an integer in 0..9, got 10"),
    (float("nan"), (float, None, None, False), "k must be a finite number, got nan"),
    (None, (float, 0, None, True), None),
    (None, (float, 0, None, False), "k must be a finite number >= 0, got None"),
    (-1, (int, 1, None, True), "k must be an integer >= 1 or null, got -1"),
])
def test_number_problem(value, spec, problem) -> None:
    assert number_problem("k", value, spec) == problem


def test_the_text_as_written_is_quoted_and_absent_keys_are_left_alone() -> None:
    assert number_problem("seed", 7.5, (int, 0, None, False), written="7.5e0") == \
        "seed must be an integer >= 0, got '7.5e0'"
    check_numbers({"a": {}}, {"a.b": (int, 0, None, False), "c": (int, 0, None, False)}, "x")
    with pytest.raises(UserError, match=r"^x\.a\.b must be an integer >= 0, got -2$"):
        check_numbers(OmegaConf.create({"a": {"b": -2}}), {"a.b": (int, 0, None, False)}, "x")


def _keys(tree: dict, prefix: str = "") -> set[str]:
    return {k for key, v in tree.items() for k in (_keys(v, f"{prefix}{key}.") if isinstance(v, dict)
                                                  else {f"{prefix}{key}"})}


TRAIN_PRESETS = sorted(p.stem for p in (CONF_DIR / "train").glob("*.yaml"))


def _train(preset: str) -> dict:
    return OmegaConf.to_container(compose([f"train={preset}"]).train, resolve=True)


@pytest.mark.parametrize("preset", TRAIN_PRESETS)
def test_every_train_preset_passes(preset) -> None:
    check_train_numbers(_train(preset))


@pytest.mark.parametrize("experiment", sorted(p.stem for p in (CONF_DIR / "experiment").glob("*.yaml")))
def test_every_experiment_passes_the_train_and_generate_checks(experiment) -> None:
    cfg = compose([f"experiment={experiment}"])
    check_train_numbers(OmegaConf.to_container(cfg.train, resolve=True))
    check_options(cfg.generate)


def test_every_checked_train_key_is_a_key_of_some_preset() -> None:
    # a key a preset leaves out (paper: loss.latent_kl) is read with its default, and left alone by the check
    known = set().union(*(_keys(_train(p)) for p in TRAIN_PRESETS))
    assert set(TRAIN) <= known, set(TRAIN) - known


def test_every_render_key_is_an_option() -> None:
    options = OmegaConf.to_container(compose([], config_name="default", config_dir=CONF_DIR / "render"))
    check_numbers(options, RENDER, "render")
    assert set(RENDER) <= set(options)


def _run(module: str, *args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=120)


@pytest.mark.parametrize("args,line", [
    (["variant=all", "train.iters=abc"], "error: train.iters must be an integer >= 0, got 'abc'"),
    (["variant=all", "train.batch_size=-3"], "error: train.batch_size must be an integer >= 1, got -3"),
    (["variant=all,no_oration", "train.jobs=x"], "error: train.jobs must be an integer >= 1, got 'x'"),
    (["variant=all", "train.loss.weights.lpos=big"],
     "error: train.loss.weights.lpos must be a finite number >= 0, got 'big'"),
])
def test_the_train_stage_refuses_a_bad_number_in_one_line_before_reading_anything(tmp_path, args, line) -> None:
    # features_dir points nowhere: the number is refused before the features are looked for
    proc = _run("pipeline.stages.train", *args, f"train.features_dir={tmp_path / 'none'}",
                f"train.out_dir={tmp_path / 'models'}")
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [line], proc.stderr
    assert not (tmp_path / "models").exists()


def test_the_render_command_refuses_a_bad_number_in_one_line(tmp_path) -> None:
    proc = _run("pipeline.commands.render", f"clips={tmp_path / 'a.bvh'}", f"out={tmp_path / 'v.mp4'}", "fps=abc")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["error: render.fps must be a finite number >= 1, got 'abc'"]
    assert not any(tmp_path.iterdir())
