"""Stages that survive being killed: every DVC stage of a reduced copy of the default pipeline is SIGKILLed
(with `dvc` itself, as when a cluster node is lost) at a seeded random moment, then `dvc repro` is run again.
The run completes, no partial output is ever visible under an output path, no temporaries are left, and
every output equals that of an uninterrupted run byte for byte (the md5 that dvc.lock records).
Also: a training run killed in the middle of writing its checkpoint resumes bit-identically."""
from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from pipeline.config import ROOT

pytestmark = pytest.mark.slow

# A few minutes on a 2-core CPU: short takes of four styles, a dozen training iterations, one preview.
REDUCED = ["data.styles=[Happy,Neutral,Sad,Speech]", "synth.take_seconds=[6.0,7.0]", "generate.label_window=256",
           "train.iters=12", "train.checkpoint_every=4", "train.eval.batches=1", "train.log_every=4",
           "evaluate.previews.heldout=1", "evaluate.previews.unseen=0", "evaluate.previews.seconds=1.0",
           "generate.stage.seeds=1", "features.workers=1", "evaluate.figures.pc_demo_seconds=2.0",
           # the real-speech examples must be styles of the reduced corpus
           "evaluate.real_speech.styles=[Neutral,Happy]", "evaluate.real_speech.seeds=1"]
SEED = 16  # draws the moment each stage is killed
POLL_S = 0.05


def _env() -> dict:
    return {**os.environ, "GIT_AUTHOR_NAME": "ci", "GIT_AUTHOR_EMAIL": "ci@localhost",
            "GIT_COMMITTER_NAME": "ci", "GIT_COMMITTER_EMAIL": "ci@localhost", "PYTHONPATH": "",
            "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}


def _clone(dest: Path) -> Path:
    """A copy of the working tree as a fresh git repository, with params.yaml recomposed for REDUCED."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.splitlines()
    for rel in files:
        if (ROOT / rel).is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, dest / rel)
    env = _env()
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"], ["git", "commit", "-qm", "clone"]):
        subprocess.run(cmd, cwd=dest, check=True, env=env, capture_output=True)
    subprocess.run([sys.executable, "-m", "pipeline.commands.params", *REDUCED], cwd=dest, env=env, check=True)
    return dest


def _select(params: dict, key: str):
    node = params
    for part in key.split("."):
        node = node[part]
    return node


def _stage_outputs(repo: Path) -> dict[str, list[str]]:
    """Every stage's declared output paths (outs, metrics, plots), foreach stages expanded as DVC names them."""
    out = subprocess.run([sys.executable, "-m", "dvc", "stage", "list", "--name-only"], cwd=repo, env=_env(),
                         capture_output=True, text=True, check=True).stdout.split()
    lock_paths = {}
    dvc = yaml.safe_load((repo / "dvc.yaml").read_text())["stages"]
    params = yaml.safe_load((repo / "params.yaml").read_text())
    for name in out:
        base, _, item = name.partition("@")
        stage = dvc[base]
        body = stage.get("do", stage)
        items = stage.get("foreach")
        value = items[item] if isinstance(items, dict) else item
        paths = []
        for kind in ("outs", "metrics", "plots"):
            for entry in body.get(kind, []):
                p = next(iter(entry)) if isinstance(entry, dict) else entry
                p = p.replace("${item}", item).replace("${key}", item)
                if isinstance(value, dict):
                    for k, v in value.items():
                        p = p.replace(f"${{item.{k}}}", str(v))
                p = re.sub(r"\$\{([a-z_.]+)\}", lambda m: str(_select(params, m.group(1))), p)
                paths.append(p)
        lock_paths[name] = paths
    return lock_paths


# The one output that may differ between two uninterrupted runs: training's wall-clock speed (a metric).
TIMED = {"models/all/metrics.json": "s_per_iter_this_run", "models/no_oration/metrics.json": "s_per_iter_this_run"}


def _lock_outs(repo: Path) -> dict[str, dict[str, str]]:
    """Per stage, the md5 of each output as dvc.lock records it (a timed metrics file: its other values)."""
    lock = yaml.safe_load((repo / "dvc.lock").read_text())["stages"]
    outs = {name: {o["path"]: o["md5"] for o in st.get("outs", [])} for name, st in lock.items()}
    for name in outs:
        for path, key in TIMED.items():
            if path in outs[name]:
                values = json.loads((repo / path).read_text())
                assert values.pop(key) > 0
                outs[name][path] = json.dumps(values, sort_keys=True)
    return outs


def _running(log: Path) -> list[str]:
    text = log.read_text(errors="replace") if log.exists() else ""
    return [line.split("'")[1] for line in text.splitlines() if line.startswith("Running stage '")]


def _repro(repo: Path, log: Path) -> subprocess.Popen:
    handle = open(log, "w")
    return subprocess.Popen([sys.executable, "-m", "dvc", "repro"], cwd=repo, env=_env(), stdout=handle,
                            stderr=subprocess.STDOUT, start_new_session=True)


def _timed_repro(repo: Path) -> dict[str, float]:
    """An uninterrupted `dvc repro`; returns how long each stage ran."""
    log = repo / "repro.log"
    proc = _repro(repo, log)
    starts: dict[str, float] = {}
    while proc.poll() is None:
        for name in _running(log):
            starts.setdefault(name, time.monotonic())
        time.sleep(POLL_S)
    assert proc.returncode == 0, log.read_text()[-4000:]
    end = time.monotonic()
    names = list(starts)
    return {n: (starts[names[i + 1]] if i + 1 < len(names) else end) - starts[n] for i, n in enumerate(names)}


def _temporaries(repo: Path) -> list[str]:
    return sorted(str(p.relative_to(repo)) for p in repo.rglob("*")
                  if ".tmp-" in p.name and ".dvc" not in p.relative_to(repo).parts)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    repo = _clone(tmp_path_factory.mktemp("uninterrupted"))
    durations = _timed_repro(repo)
    return repo, durations


def _check_killed_outputs(repo: Path, ref: Path, paths: list[str]) -> None:
    """After a kill: each output path is absent or whole (equal to the uninterrupted run's; a persisted
    checkpoint may be an earlier, complete one)."""
    import filecmp

    import torch

    for rel in paths:
        p, r = repo / rel, ref / rel
        if not p.exists():
            continue
        if p.name == "checkpoint.pt":  # persist: true, written every train.checkpoint_every iterations
            ckpt = torch.load(p, map_location="cpu", weights_only=True)
            assert {"model", "optimizer", "iteration"} <= set(ckpt), rel
            continue
        if rel in TIMED:
            got, want = json.loads(p.read_text()), json.loads(r.read_text())
            if got.get("finished") is False:
                # a killed run's progress file (training.write_progress, written atomically at every logged row
                # for `dvc metrics show`): whole, with the rows done so far, and replaced when the run finishes
                assert got.keys() == {"variant", "iterations", "done", "loss", "finished"}, rel
                assert got["variant"] == want["variant"] and 0 < got["done"] < got["iterations"], rel
            else:
                assert got.keys() == want.keys(), rel
            continue
        if p.is_dir():
            cmp = filecmp.dircmp(p, r)
            assert not (cmp.left_only or cmp.right_only or cmp.diff_files), f"partial folder {rel}: {cmp.report()}"
        else:
            assert filecmp.cmp(p, r, shallow=False), f"partial or different file {rel}"


# heavy: two runs of an 11-stage pipeline (4.5 min alone, 7 in CI beside the rest), so outside CI's
# `-m "not heavy"` (README, "Run the tests")
@pytest.mark.heavy
def test_every_stage_killed_at_a_random_moment_recovers_to_identical_outputs(reference, tmp_path):
    ref, durations = reference
    repo = _clone(tmp_path / "killed")
    outputs = _stage_outputs(repo)
    rng = random.Random(SEED)
    killed: dict[str, float] = {}
    for attempt in range(len(durations) + 2):
        log = tmp_path / f"repro{attempt}.log"
        proc = _repro(repo, log)
        target = None
        while proc.poll() is None:
            running = [n for n in _running(log) if n not in killed]
            if running and target is None:
                target = running[0]
                deadline = time.monotonic() + rng.uniform(0.05, 0.8) * durations[target]
            if target is not None and time.monotonic() >= deadline:
                current = _running(log)
                if current and current[-1] == target:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
                    killed[target] = deadline
                    _check_killed_outputs(repo, ref, outputs[target])
                    break
                target = None  # it finished first: kill the next stage that starts
            time.sleep(POLL_S)
        if proc.returncode == 0:
            break
        assert proc.returncode == -signal.SIGKILL, log.read_text()[-4000:]
    assert proc.returncode == 0
    # A stage that finished before its moment came (a short one, or faster than in the reference run) is run
    # again on its own and killed earlier, so that every stage is killed once.
    for name in [n for n in durations if n not in killed]:
        for attempt in range(3):
            log = tmp_path / f"again-{name}-{attempt}.log"
            handle = open(log, "w")
            proc = subprocess.Popen([sys.executable, "-m", "dvc", "repro", "--force", "--single-item", name],
                                    cwd=repo, env=_env(), stdout=handle, stderr=subprocess.STDOUT,
                                    start_new_session=True)
            while proc.poll() is None and name not in _running(log):
                time.sleep(POLL_S / 5)
            time.sleep(rng.uniform(0.0, 0.3) * durations[name])
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                killed[name] = -1.0
                _check_killed_outputs(repo, ref, outputs[name])
                break
        proc = _repro(repo, tmp_path / f"after-{name}.log")
        assert proc.wait() == 0, (tmp_path / f"after-{name}.log").read_text()[-4000:]
    assert sorted(killed) == sorted(durations), f"killed only {sorted(killed)} of {sorted(durations)}"
    assert _lock_outs(repo) == _lock_outs(ref)
    assert _temporaries(repo) == []


# A train process whose Nth torch.save writes half the checkpoint's bytes into its temporary file and then
# SIGKILLs itself: the kill lands in the middle of writing the checkpoint.
_TORN_SAVE = """
import io, os, runpy, signal, sys
import torch
_save, _calls = torch.save, [0]
def save(obj, f, *args, **kwargs):
    _calls[0] += 1
    if _calls[0] == int(os.environ["KILL_AT_SAVE"]):
        buf = io.BytesIO()
        _save(obj, buf, *args, **kwargs)
        with open(f, "wb") as out:
            out.write(buf.getvalue()[: len(buf.getvalue()) // 2])
        os.kill(os.getpid(), signal.SIGKILL)
    return _save(obj, f, *args, **kwargs)
torch.save = save
sys.argv = ["pipeline.stages.train", *sys.argv[1:]]
runpy.run_module("pipeline.stages.train", run_name="__main__")
"""


def test_kill_while_writing_the_checkpoint_resumes_bit_identically(tmp_path):
    from pipeline.generation.checkpoint import read_checkpoint
    from tests.model.model_takes import make_features_dir
    from tests.model.test_train import _params_file, _run, _same_state

    features = make_features_dir(tmp_path / "features", frames=200)
    _params_file(features, tmp_path, "train.iters=12", "train.checkpoint_every=2")
    done = _run(tmp_path, "variant=all")
    assert done.returncode == 0, done.stderr
    ckpt = tmp_path / "models" / "all" / "checkpoint.pt"
    reference = read_checkpoint(ckpt)
    ckpt.unlink()
    env = dict(os.environ, PYTHONPATH=str(ROOT), KILL_AT_SAVE="4")  # the 4th checkpoint: iteration 8
    torn = subprocess.run([sys.executable, "-c", _TORN_SAVE, "variant=all"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert torn.returncode == -signal.SIGKILL, torn.stderr[-2000:]
    # the half-written bytes never reached the checkpoint's name: it is the previous, whole one
    assert read_checkpoint(ckpt)["iteration"] == 6
    assert len([p for p in ckpt.parent.iterdir() if ".tmp-" in p.name]) == 1
    resumed = _run(tmp_path, "variant=all", "train.resume=true")
    assert resumed.returncode == 0, resumed.stderr
    final = read_checkpoint(ckpt)
    assert final["iteration"] == 12 and _same_state(final["model"], reference["model"])
    assert final["history"] == reference["history"]
    assert [p.name for p in ckpt.parent.iterdir() if ".tmp-" in p.name] == []  # swept by the next write
