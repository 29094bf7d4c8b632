"""The train stage on a small features folder: outputs, learning, bit-identical resume (in process, and
after SIGTERM / SIGKILL of a real process), DDP with gloo, and one-line user errors."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from pipeline.config import ROOT, compose
from pipeline.errors import UserError
from pipeline.generation.checkpoint import read_checkpoint
from pipeline.model.training import train
from tests.model.model_takes import make_features_dir


FAST = ["train.window=32", "train.style_min=48", "train.style_max=64", "train.batch_size=4", "train.threads=1",
        "train.progress=false", "train.eval.batches=1", "train.eval.batch_size=4", "train.log_every=2"]


@pytest.fixture(scope="module")
def features(tmp_path_factory) -> Path:
    return make_features_dir(tmp_path_factory.mktemp("feat") / "features", frames=200)


def _cfg(features: Path, *extra: str):
    return compose([f"train.features_dir={features}", *FAST, *extra])


def _same_state(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_train_writes_outputs_and_learns(features, tmp_path):
    out = tmp_path / "all"
    metrics = train(_cfg(features, "train.iters=40", "train.checkpoint_every=10"), "all", out)
    for name in ("checkpoint.pt", "stats.npz", "metrics.json", "plots/loss.csv"):
        assert (out / name).exists(), name
    saved = json.loads((out / "metrics.json").read_text())
    assert saved == json.loads(json.dumps(metrics))
    assert saved["heldout_loss"] > 0 and saved["heldout_mean_pose_loss"] > 0
    # Learns: the held-out loss (fixed batches, style mean) beats the mean pose's. On this fixture it is 0.83-0.94
    # of it after 40 iterations over 4 seeds, with and without train.speech_aug; an untrained model scores 1.0.
    # (The training loss of 2-iteration log windows is too noisy here: its last/first ratio was 0.70-0.96.)
    assert saved["heldout_loss"] < 0.95 * saved["heldout_mean_pose_loss"]
    rows = (out / "plots" / "loss.csv").read_text().splitlines()
    assert rows[0].startswith("iter,loss,lr,kl") and len(rows) == 1 + 20
    ck = read_checkpoint(out / "checkpoint.pt")
    assert ck["iteration"] == 40 and ck["model_cfg"]["n_joints"] == 6 and ck["skeleton"]["parents"][0] == -1
    assert {"optimizer", "scheduler", "rng", "sampler"} <= set(ck)


def test_no_oration_drops_the_unseen_style(features, tmp_path):
    metrics = train(_cfg(features, "train.iters=2"), "no_oration", tmp_path / "no")
    assert metrics["excluded_styles"] == ["Speech"]
    with pytest.raises(UserError, match="unknown variant"):
        train(_cfg(features, "train.iters=2"), "nonsense", tmp_path / "x")


def test_std_match_by_blocks_trains_and_a_bad_reduction_is_refused(features, tmp_path):
    metrics = train(_cfg(features, "train.iters=4", "train.loss.std_match_reduce=blocks"), "all", tmp_path / "b")
    assert metrics["final_loss"] > 0
    with pytest.raises(UserError, match="std_match_reduce must be one of dims, blocks"):
        train(_cfg(features, "train.iters=1", "train.loss.std_match_reduce=joints"), "all", tmp_path / "bad")
    assert not (tmp_path / "bad").exists()


def test_foot_contact_needs_feet_and_is_refused_in_one_line_without(features, tmp_path):
    with pytest.raises(UserError, match="foot_contact: the skeleton has no foot joints"):
        train(_cfg(features, "train.iters=1", "train.loss.foot_contact=0.1"), "all", tmp_path / "nofeet")
    assert not (tmp_path / "nofeet").exists()


def test_resume_equals_an_uninterrupted_run(features, tmp_path):
    straight = tmp_path / "straight"
    train(_cfg(features, "train.iters=6", "train.checkpoint_every=2"), "all", straight)
    parts = tmp_path / "parts"
    train(_cfg(features, "train.iters=4", "train.checkpoint_every=2"), "all", parts)
    train(_cfg(features, "train.iters=6", "train.checkpoint_every=2", "train.resume=true"), "all", parts)
    a, b = read_checkpoint(straight / "checkpoint.pt"), read_checkpoint(parts / "checkpoint.pt")
    assert _same_state(a["model"], b["model"])
    assert a["history"] == b["history"]
    assert a["sampler"] == b["sampler"]
    with pytest.raises(UserError, match="another configuration"):
        train(_cfg(features, "train.iters=8", "train.resume=true", "train.window=40"), "all", parts)


def test_prefetch_thread_gives_the_same_run_and_resumes_exactly(features, tmp_path):
    plain = train(_cfg(features, "train.iters=6", "train.checkpoint_every=2", "train.prefetch=0"), "all",
                  tmp_path / "a")
    ahead = tmp_path / "b"
    train(_cfg(features, "train.iters=4", "train.checkpoint_every=2", "train.prefetch=3"), "all", ahead)
    resumed = train(_cfg(features, "train.iters=6", "train.checkpoint_every=2", "train.prefetch=3",
                         "train.resume=true"), "all", ahead)
    a, b = read_checkpoint(tmp_path / "a" / "checkpoint.pt"), read_checkpoint(ahead / "checkpoint.pt")
    assert _same_state(a["model"], b["model"]) and a["sampler"] == b["sampler"]  # the thread's lead is not saved
    assert plain["final_loss"] == resumed["final_loss"]


def _params_file(features: Path, folder: Path, *extra: str) -> None:
    cfg = _cfg(features, f"train.out_dir={folder / 'models'}", *extra)
    (folder / "params.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))


def _run(folder: Path, *args: str, wait: bool = True) -> subprocess.Popen | subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "pipeline.stages.train", *args]
    if wait:
        return subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True, timeout=300)
    return subprocess.Popen(cmd, cwd=folder, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_for_checkpoint(path: Path, proc: subprocess.Popen, minimum: int, timeout: float = 120) -> None:
    end = time.time() + timeout
    while time.time() < end:
        if path.exists():
            try:
                if read_checkpoint(path)["iteration"] >= minimum:
                    return
            except UserError:
                pass
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.2)
    raise AssertionError("no checkpoint written in time")


KILL_RUN = ("train.iters=24", "train.checkpoint_every=2")


@pytest.fixture(scope="module")
def uninterrupted(features, tmp_path_factory) -> dict:
    """The checkpoint of the kill tests' run left alone (one run for both signals)."""
    folder = tmp_path_factory.mktemp("uninterrupted")
    _params_file(features, folder, *KILL_RUN)
    done = _run(folder, "variant=all")
    assert done.returncode == 0, done.stderr
    return read_checkpoint(folder / "models" / "all" / "checkpoint.pt")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killed_process_resumes_to_the_same_weights(features, uninterrupted, tmp_path, sig):
    _params_file(features, tmp_path, *KILL_RUN)
    reference = uninterrupted
    proc = _run(tmp_path, "variant=all", wait=False)
    ckpt = tmp_path / "models" / "all" / "checkpoint.pt"
    _wait_for_checkpoint(ckpt, proc, 4)
    proc.send_signal(sig)
    code = proc.wait(timeout=60)
    assert code == (-signal.SIGKILL if sig == signal.SIGKILL else 128 + signal.SIGTERM)
    stopped = read_checkpoint(ckpt)  # readable: never half-written
    assert 4 <= stopped["iteration"] < 24
    resumed = _run(tmp_path, "variant=all", "train.resume=true")
    assert resumed.returncode == 0, resumed.stderr
    final = read_checkpoint(ckpt)
    assert final["iteration"] == 24
    assert _same_state(final["model"], reference["model"])


@pytest.mark.slow
def test_ddp_two_processes_gloo(features, tmp_path):
    _params_file(features, tmp_path, "train.iters=4", "train.checkpoint_every=2", "train.device=cpu")
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    res = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-port",
                          "29517", "-m", "pipeline.stages.train", "variant=all"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    metrics = json.loads((tmp_path / "models" / "all" / "metrics.json").read_text())
    assert metrics["world_size"] == 2 and metrics["ranks_in_sync"] is True
    ck = read_checkpoint(tmp_path / "models" / "all" / "checkpoint.pt")
    assert len(ck["rng"]) == 2 and ck["sampler"][0] != ck["sampler"][1]


@pytest.mark.slow
def test_variants_side_by_side_equal_each_trained_alone(features, tmp_path):
    _params_file(features, tmp_path, "train.iters=6", "train.checkpoint_every=3", "train.jobs=2")
    both = _run(tmp_path, "variant=all,no_oration")
    assert both.returncode == 0, both.stderr
    together = {v: read_checkpoint(tmp_path / "models" / v / "checkpoint.pt") for v in ("all", "no_oration")}
    for v in ("all", "no_oration"):
        alone = train(_cfg(features, "train.iters=6", "train.checkpoint_every=3"), v, tmp_path / "alone" / v)
        assert _same_state(together[v]["model"], read_checkpoint(tmp_path / "alone" / v / "checkpoint.pt")["model"])
        assert json.loads((tmp_path / "models" / v / "metrics.json").read_text())["final_loss"] == alone["final_loss"]
    assert not _same_state(together["all"]["model"], together["no_oration"]["model"])
    res = _run(tmp_path, "variant=all,nonsense")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "nonsense" in res.stderr


@pytest.mark.slow
def test_sigterm_to_the_side_by_side_run_checkpoints_every_variant(features, tmp_path):
    _params_file(features, tmp_path, "train.iters=400", "train.checkpoint_every=2", "train.jobs=2")
    proc = _run(tmp_path, "variant=all,no_oration", wait=False)
    for v in ("all", "no_oration"):
        _wait_for_checkpoint(tmp_path / "models" / v / "checkpoint.pt", proc, 2)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) == 128 + signal.SIGTERM
    for v in ("all", "no_oration"):
        assert 2 <= read_checkpoint(tmp_path / "models" / v / "checkpoint.pt")["iteration"] < 400


def test_cli_errors_are_one_line(tmp_path):
    res = _run(tmp_path, "variant=all", f"train.features_dir={tmp_path / 'nowhere'}")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "anim.npy" in res.stderr
    res = _run(tmp_path, "train.iters=1")
    assert res.returncode == 2 and "variant" in res.stderr


def test_a_hand_run_with_another_models_folder_writes_there_only(features, tmp_path):
    """`paths.models=` on the command line moves `train.out_dir` (params.yaml holds it resolved, as `models`)."""
    (tmp_path / "params.yaml").write_text(OmegaConf.to_yaml(_cfg(features, "train.iters=1"), resolve=True))
    res = _run(tmp_path, "variant=all", "paths.models=elsewhere")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "elsewhere" / "all" / "checkpoint.pt").is_file() and not (tmp_path / "models").exists()


@pytest.mark.slow
def test_ci_default_learns_on_the_synthetic_corpus(tmp_path):
    """The default (ci) training on the features stage's synthetic output: held-out loss below a mean pose."""
    features = ROOT / "data" / "processed" / "features"
    if not (features / "anim.npy").exists():
        pytest.skip("run `dvc repro features` first")
    metrics = train(compose(["train.progress=false"]), "all", tmp_path / "all")
    assert metrics["final_loss"] < metrics["first_loss"]
    assert metrics["heldout_loss"] < metrics["heldout_mean_pose_loss"]


def test_precision_auto_is_bf16_on_cuda_only():
    import contextlib
    import warnings

    from pipeline.model.training import autocast

    assert isinstance(autocast(torch.device("cpu"), "auto"), contextlib.nullcontext)
    with warnings.catch_warnings():  # without a GPU torch warns that CUDA autocast is disabled
        warnings.simplefilter("ignore")
        on_cuda = autocast(torch.device("cuda"), "auto")
    assert isinstance(on_cuda, torch.autocast) and on_cuda.fast_dtype == torch.bfloat16
    with pytest.raises(UserError, match="fp32, bf16 or auto"):
        autocast(torch.device("cpu"), "fp16")
