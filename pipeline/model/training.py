"""The `train` stage: `python -m pipeline.stages.train variant=all [key=value ...]` (or under torchrun for DDP);
`variant=all,no_oration` trains several variants side by side, up to `train.jobs` processes at once.

Trains ZeroEGGS on the features stage's output for one variant (`all`, or `no_oration` without the
unseen style) and writes `models/<variant>/`: checkpoint.pt (state dicts of model, optimiser, scheduler,
RNG and sampler state, loss history; written atomically every `train.checkpoint_every` iterations and on
SIGINT/SIGTERM), stats.npz, metrics.json and plots/ (CSV for `dvc plots`). `train.resume=true` continues
from the checkpoint; on a CPU with fixed seeds the result equals an uninterrupted run bit for bit.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import queue
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch
import torch.distributed as dist
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from pipeline.config_numbers import SEED_MAX, Spec, check_numbers
from pipeline.data.splits import takes_table
from pipeline.data.windows import Batch, FeatureStore, WindowSampler, load_features, select_clips
from pipeline.errors import UserError
from pipeline.generation.checkpoint import read_checkpoint, save_checkpoint
from pipeline.io import atomic_path
from pipeline.model.losses import (OUTPUT_BLOCKS, STD_MATCH_REDUCE, TERMS, ancestor_matrix, kl_divergence,
                                   kl_weight, reconstruction_terms, std_match, total_loss)
from pipeline.model.character import root_trajectory
from pipeline.model.zeggs import ZeroEGGS, build_model
from pipeline.motion.skeleton import foot_joints

log = logging.getLogger(__name__)

# Config keys that may change between a run and its resumption without changing the result's meaning.
_RESUMABLE_KEYS = ("iters", "resume", "checkpoint_every", "log_every", "progress", "threads", "jobs", "prefetch")
# Set by train_variants for each child process: the row of its progress bar.
BAR_ENV = "PIPELINE_TRAIN_BAR"


# ----------------------------------------------------------------------------- set-up

class Dist:
    """Process-group facts (a single process when not launched by torchrun)."""

    def __init__(self) -> None:
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))

    @property
    def main(self) -> bool:
        """Whether this process writes outputs."""
        return self.rank == 0


def _device(name: str, ddp: Dist) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        return torch.device("cuda", ddp.local_rank)
    return torch.device(name)


def _fingerprint(cfg: Mapping[str, Any], variant: str) -> str:
    """Hash of everything that defines a run except what resuming may change."""
    train = {k: v for k, v in cfg["train"].items() if k not in _RESUMABLE_KEYS}
    blob = json.dumps({"variant": variant, "seed": cfg["seed"], "model": cfg["model"], "train": train},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def to_tensors(batch: Batch, device: torch.device, pin: bool = False) -> dict[str, torch.Tensor]:
    """A numpy Batch as float32 tensors on `device` (`pin`: through page-locked memory, copied asynchronously)."""
    out = {k: torch.as_tensor(np.ascontiguousarray(getattr(batch, k)))
           for k in ("audio", "pose", "root_pos", "root_rot", "gaze_target", "style", "first_pose")}
    out["style_lengths"] = torch.as_tensor(batch.style_lengths)
    if pin:
        out = {k: v.pin_memory() for k, v in out.items()}
    return {k: v.to(device, non_blocking=pin) for k, v in out.items()}


class Prefetcher:
    """Draws training batches on a background thread, up to `depth` ahead, in the order the loop would.

    The draws come from one generator in one thread, so the batches are the same as drawing them in the
    loop; each batch carries the generator state after its draw, which is what a checkpoint must save
    (the thread is already ahead). On CUDA the batches go through pinned memory. `depth` 0: no thread.
    """

    def __init__(self, sampler: WindowSampler, batch_size: int, rng: np.random.Generator, depth: int,
                 device: torch.device) -> None:
        self.sampler, self.batch_size, self.rng, self.depth = sampler, batch_size, rng, depth
        self.pin = device.type == "cuda"
        self.state = rng.bit_generator.state  # after the last batch handed out
        if depth > 0:
            self.queue: queue.Queue = queue.Queue(maxsize=depth)
            self.stopped = threading.Event()
            self.thread = threading.Thread(target=self._run, name="prefetch", daemon=True)
            self.thread.start()

    def _draw(self) -> tuple[dict[str, torch.Tensor], dict]:
        batch = to_tensors(self.sampler.sample(self.batch_size, self.rng), torch.device("cpu"), pin=self.pin)
        return batch, self.rng.bit_generator.state

    def _run(self) -> None:
        try:
            while not self.stopped.is_set():
                item = self._draw()
                while not self.stopped.is_set():
                    try:
                        self.queue.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
        except BaseException as err:  # handed to the training thread, raised there
            self.queue.put(err)

    def next(self, device: torch.device) -> dict[str, torch.Tensor]:
        """The next batch on `device`."""
        item = self._draw() if self.depth <= 0 else self.queue.get()
        if isinstance(item, BaseException):
            raise item
        batch, self.state = item
        return {k: v.to(device, non_blocking=self.pin) for k, v in batch.items()}

    def close(self) -> None:
        """Stop the thread (queued batches are dropped; `state` is the last one handed out)."""
        if self.depth > 0:
            self.stopped.set()
            self.thread.join()


# ----------------------------------------------------------------------------- one step

class LossFn:
    """The configured training loss on a model output and a batch."""

    def __init__(self, tcfg: Mapping[str, Any], model: ZeroEGGS, parents: Sequence[int],
                 names: Sequence[str] | None = None) -> None:
        self.weights = dict(tcfg["loss"]["weights"])
        # foot contact (not in the paper): absent from configs written before it existed, 0 there
        self.contact_w = float(tcfg["loss"].get("foot_contact", 0.0))
        self.feet = None
        if self.contact_w:
            if names is None:
                raise UserError("train.loss.foot_contact needs the skeleton's joint names")
            self.feet = [int(j) for j in foot_joints(names, parents)]
            if not self.feet:
                raise UserError("train.loss.foot_contact: the skeleton has no foot joints")
            self.contact = (float(tcfg["loss"]["contact_height"]), float(tcfg["loss"]["contact_vspeed"]))
        self.divisor = float(tcfg["loss"]["divisor"])
        self.std_w = float(tcfg["loss"]["std_match"])
        self.energy_w = float(tcfg["loss"]["energy_match"])
        # gesture latent's KL weight (absent from configs written before it existed; unused without a latent)
        self.latent_kl_w = float(tcfg["loss"].get("latent_kl", 0.2))
        self.energy_floor = float(tcfg["loss"]["energy_floor"]) if self.energy_w else None
        reduce = tcfg["loss"]["std_match_reduce"]
        if reduce not in STD_MATCH_REDUCE:
            raise UserError(f"train.loss.std_match_reduce must be one of {', '.join(STD_MATCH_REDUCE)}, got {reduce!r}")
        self.kl_cfg = tcfg["kl"]
        self.layout, self.parents, self.dt = model.layout, list(parents), model.dt
        self.std_blocks = [getattr(self.layout, k) for k in OUTPUT_BLOCKS] if reduce == "blocks" else None
        self.ancestors = ancestor_matrix(self.parents)
        self.model = model

    def __call__(self, out: Mapping[str, torch.Tensor], b: Mapping[str, torch.Tensor],
                 iteration: int) -> tuple[torch.Tensor, dict[str, float]]:
        """Total loss and its logged parts (weighted, divided like the total)."""
        target = {"pose": b["pose"], "root_pos": b["root_pos"], "root_rot": b["root_rot"]}
        pred = {k: out[k].float() for k in ("pose", "root_pos", "root_rot")}
        terms = reconstruction_terms(pred, target, b["gaze_target"], self.layout, self.parents, self.dt,
                                     self.ancestors.to(b["pose"].device), self.energy_floor,
                                     self.feet, self.contact if self.feet else (5.0, 15.0))
        kl = kl_divergence(out["mu"].float(), out["logvar"].float())
        kl_w = kl_weight(iteration, float(self.kl_cfg["max_weight"]), float(self.kl_cfg["center"]),
                         float(self.kl_cfg["growth"]))
        sm = std_match(pred["pose"], target["pose"], self.model.anim_output_mean,
                       self.model.anim_output_std, self.std_blocks) if self.std_w else None
        loss = total_loss(terms, self.weights, self.divisor, kl, kl_w, sm, self.std_w, self.energy_w, self.contact_w)
        latent_kl = None
        if "latent_mu" in out:  # constant weight from the start: no annealing, so the decoder never learns to
            # lean on a latent that the prior later cannot supply
            latent_kl = kl_divergence(out["latent_mu"].float(), out["latent_logvar"].float())
            loss = loss + self.latent_kl_w * latent_kl / self.divisor
        parts = {k: float(self.weights[k]) * terms[k].item() / self.divisor for k in TERMS}
        parts.update(kl=kl.item(), kl_weight=kl_w, std_match=0.0 if sm is None else sm.item(),
                     energy_match=terms["energy"].item() if "energy" in terms else 0.0,
                     foot_contact=terms["foot_contact"].item() if "foot_contact" in terms else 0.0, loss=loss.item())
        if latent_kl is not None:
            parts["latent_kl"] = latent_kl.item()
        return loss, parts

    def reconstruction(self, pred: Mapping[str, torch.Tensor], b: Mapping[str, torch.Tensor]) -> float:
        """Weighted reconstruction loss only (the held-out metric)."""
        target = {"pose": b["pose"], "root_pos": b["root_pos"], "root_rot": b["root_rot"]}
        terms = reconstruction_terms({k: pred[k].float() for k in target}, target, b["gaze_target"], self.layout,
                                     self.parents, self.dt, self.ancestors.to(b["pose"].device))
        return total_loss(terms, self.weights, self.divisor).item()


def autocast(device: torch.device, precision: str):
    """bf16 autocast for the model's forward pass ('bf16'; 'auto': bf16 on CUDA, fp32 on CPU), or nothing ('fp32')."""
    if precision == "auto":
        precision = "bf16" if device.type == "cuda" else "fp32"
    if precision == "fp32":
        return contextlib.nullcontext()
    if precision == "bf16":
        return torch.autocast(device_type=device.type, dtype=torch.bfloat16)
    raise UserError(f"train.precision must be fp32, bf16 or auto, got {precision!r}")


def forward(model: torch.nn.Module, b: Mapping[str, torch.Tensor], temperature: float,
            posterior: bool = False) -> dict[str, torch.Tensor]:
    """Run the (possibly DDP-wrapped) model on a batch from its first frame (no teacher forcing); `posterior`:
    a gesture latent is drawn from the target's posterior (training), else it is the prior's mean."""
    return model(b["audio"], b["style"], b["first_pose"], b["root_pos"][:, 0], b["root_rot"][:, 0],
                 b["gaze_target"], style_lengths=b["style_lengths"], temperature=temperature,
                 target_pose=b["pose"] if posterior else None)


def mean_pose_prediction(model: ZeroEGGS, b: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Baseline: every frame after the first is the training mean pose state, root integrated from it."""
    batch, frames, _ = b["pose"].shape
    mean = model.anim_output_mean.expand(batch, frames - 1, -1)
    pose = torch.cat([b["pose"][:, :1], mean], dim=1)
    root_pos, root_rot = root_trajectory(b["root_pos"][:, 0], b["root_rot"][:, 0], pose[..., model.layout.root_vel],
                                         pose[..., model.layout.root_vrt], model.dt)
    return {"pose": pose, "root_pos": root_pos, "root_rot": root_rot}


@torch.no_grad()
def evaluate(model: ZeroEGGS, loss_fn: LossFn, sampler: WindowSampler, tcfg: Mapping[str, Any],
             device: torch.device) -> dict[str, float]:
    """Held-out reconstruction loss of the model (style mean, temperature 0) and of the mean-pose baseline."""
    was_training = model.training
    model.eval()
    rng = np.random.default_rng(int(tcfg["eval"]["seed"]))
    ours, base = [], []
    for _ in range(int(tcfg["eval"]["batches"])):
        b = to_tensors(sampler.sample(int(tcfg["eval"]["batch_size"]), rng), device)
        ours.append(loss_fn.reconstruction(forward(model, b, 0.0), b))
        base.append(loss_fn.reconstruction(mean_pose_prediction(model, b), b))
    model.train(was_training)
    return {"heldout_loss": float(np.mean(ours)), "heldout_mean_pose_loss": float(np.mean(base))}


# ----------------------------------------------------------------------------- checkpoints

class StopFlag:
    """SIGINT/SIGTERM set a flag; the loop checkpoints at the next iteration boundary and exits."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old = {}

    def __enter__(self) -> "StopFlag":
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum is not None:  # second signal: stop at once
            raise KeyboardInterrupt
        self.signum = signum

    def __exit__(self, *exc: Any) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


# ----------------------------------------------------------------------------- the run

def _plain(cfg: DictConfig | Mapping) -> dict[str, Any]:
    return OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)


# The numbers of conf/train/*.yaml: dotted key -> (kind, lowest, highest, null allowed), pipeline.config_numbers.
# Checked before the features are read, so `train.iters=abc` is one line, not a traceback minutes in.
NUMBERS: dict[str, Spec] = {
    "iters": (int, 0, None, False), "batch_size": (int, 1, None, False), "window": (int, 2, None, False),
    "style_min": (int, 2, None, False), "style_max": (int, 2, None, False), "speed_aug": (float, 0, 0.99, False),
    "other_start_prob": (float, 0, 1, False), "temperature": (float, 0, None, False),
    "optimizer.lr": (float, 0, None, False), "optimizer.eps": (float, 0, None, False),
    "lr_decay": (float, 0, 1, False), "lr_decay_every": (int, 1, None, False),
    "loss.divisor": (float, 1e-12, None, False), "loss.std_match": (float, 0, None, False),
    "loss.energy_match": (float, 0, None, False), "loss.energy_floor": (float, 0, None, False),
    "loss.foot_contact": (float, 0, None, False), "loss.contact_height": (float, 0, None, False),
    "loss.contact_vspeed": (float, 0, None, False), "loss.latent_kl": (float, 0, None, False),
    "kl.max_weight": (float, 0, None, False), "kl.center": (float, None, None, False),
    "kl.growth": (float, None, None, False), "threads": (int, 0, None, False),
    "eval.batches": (int, 0, None, False), "eval.batch_size": (int, 1, None, False),
    "eval.seed": (int, 0, SEED_MAX, False), "log_every": (int, 1, None, False),
    "checkpoint_every": (int, 1, None, False), "prefetch": (int, 0, None, False), "jobs": (int, 1, None, False),
}


def check_train_numbers(tcfg: DictConfig | Mapping) -> None:
    """One-line UserError for the first number of the train config (NUMBERS, the loss weights) that is wrong."""
    check_numbers(tcfg, NUMBERS, "train")
    weights = _plain(tcfg["loss"]["weights"])
    check_numbers(weights, {k: (float, 0, None, False) for k in weights}, "train.loss.weights")


def train(cfg: DictConfig | Mapping, variant: str, out_dir: str | Path | None = None) -> dict[str, Any]:
    """Train one variant; returns the metrics written to metrics.json."""
    cfg = _plain(cfg)
    tcfg = cfg["train"]
    check_train_numbers(tcfg)
    if variant not in tcfg["variants"]:
        raise UserError(f"unknown variant {variant!r}; configured: {', '.join(tcfg['variants'])}")
    out = Path(out_dir) if out_dir is not None else Path(tcfg["out_dir"]) / variant
    ddp = Dist()
    device = _device(str(tcfg["device"]), ddp)
    if ddp.world > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    if int(tcfg["threads"]) > 0:
        torch.set_num_threads(int(tcfg["threads"]))
    if int(tcfg["batch_size"]) % ddp.world:
        raise UserError(f"train.batch_size {tcfg['batch_size']} is not divisible by {ddp.world} processes")
    local_batch = int(tcfg["batch_size"]) // ddp.world
    iters, log_every = int(tcfg["iters"]), int(tcfg["log_every"])

    store: FeatureStore = load_features(tcfg["features_dir"])
    exclude = list(tcfg["variants"][variant] or [])
    train_clips = select_clips(store.clips, "train", exclude)
    if train_clips.empty:
        raise UserError(f"no training clips left for variant {variant!r}", Path(tcfg["features_dir"]) / "clips.csv")
    sampler = WindowSampler(store, train_clips, int(tcfg["window"]), int(tcfg["style_min"]), int(tcfg["style_max"]),
                            float(tcfg["speed_aug"]), float(tcfg["other_start_prob"]),
                            tcfg.get("speech_aug"), float(cfg["audio"]["db_range"]))
    parents = list(store.skeleton["parents"])
    dt = 1.0 / float(store.skeleton.get("fps", 60.0))

    seed = int(cfg["seed"])
    torch.manual_seed(seed)  # same initial weights on every rank
    model = build_model(cfg["model"], n_joints=store.n_joints, audio_dim=store.audio.shape[1], dt=dt)
    model.set_stats(store.stats)
    model.to(device).train()
    net: torch.nn.Module = model
    if ddp.world > 1:
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[ddp.local_rank] if device.type == "cuda" else None)
    opt = torch.optim.RAdam(model.parameters(), lr=float(tcfg["optimizer"]["lr"]), eps=float(tcfg["optimizer"]["eps"]))
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=int(tcfg["lr_decay_every"]), gamma=float(tcfg["lr_decay"]))
    loss_fn = LossFn(tcfg, model, parents, list(store.skeleton["names"]))
    torch.manual_seed(seed + 1 + ddp.rank)  # dropout and reparameterisation noise differ per rank
    rng = np.random.default_rng([seed, ddp.rank])

    ckpt_path = out / "checkpoint.pt"
    fingerprint = _fingerprint(cfg, variant)
    start, history, acc = 0, [], {"n": 0}
    if tcfg["resume"] and ckpt_path.exists():
        ck = read_checkpoint(ckpt_path)
        if ck.get("fingerprint") != fingerprint or ck.get("world_size") != ddp.world:
            raise UserError("checkpoint was trained with another configuration or process count; "
                            "remove it or set train.resume=false", ckpt_path)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        torch.set_rng_state(ck["rng"][ddp.rank])
        rng.bit_generator.state = ck["sampler"][ddp.rank]
        start, history, acc = int(ck["iteration"]), list(ck["history"]), dict(ck["acc"])
        log.info("resumed %s from iteration %d", ckpt_path, start)
    elif tcfg["resume"]:
        log.info("no checkpoint at %s: starting from scratch", ckpt_path)

    model_cfg = dict(cfg["model"], n_joints=store.n_joints, audio_dim=int(store.audio.shape[1]), dt=dt)

    feed = Prefetcher(sampler, local_batch, rng, int(tcfg["prefetch"]), device)

    def checkpoint(iteration: int) -> None:
        states = [(torch.get_rng_state(), feed.state)]
        if ddp.world > 1:
            gathered: list[Any] = [None] * ddp.world
            dist.all_gather_object(gathered, states[0])
            states = gathered
        if ddp.main:
            save_checkpoint(ckpt_path, {
                "iteration": iteration, "fingerprint": fingerprint, "world_size": ddp.world, "variant": variant,
                "model": model.state_dict(), "model_cfg": model_cfg, "skeleton": store.skeleton,
                "audio": cfg["audio"], "features": cfg["features"],
                "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                "rng": [s[0] for s in states], "sampler": [s[1] for s in states],
                "history": history, "acc": acc})

    temperature = float(tcfg["temperature"])
    every = int(tcfg["checkpoint_every"])
    t_start = time.perf_counter()
    bar = tqdm(total=iters, initial=start, desc=f"train {variant}", unit="it", file=sys.stderr,
               disable=not (ddp.main and tcfg["progress"]), dynamic_ncols=True,
               position=int(os.environ.get(BAR_ENV, "0")))
    stopped = None
    with StopFlag() as stop, contextlib.closing(feed):
        for it in range(start, iters):
            b = feed.next(device)
            with autocast(device, str(tcfg["precision"])):
                out_ = forward(net, b, temperature, posterior=True)
            loss, parts = loss_fn(out_, b, it)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            for k, v in parts.items():
                acc[k] = acc.get(k, 0.0) + v
            acc["n"] += 1
            if (it + 1) % log_every == 0 or it + 1 == iters:
                row = {"iter": it + 1, "lr": opt.param_groups[0]["lr"]}
                row.update({k: v / acc["n"] for k, v in acc.items() if k != "n"})
                history.append(row)
                acc = {"n": 0}
                if ddp.main:  # `dvc plots show` / `dvc metrics show` follow a long run as it goes
                    write_progress(out, variant, history, iters)
                bar.set_postfix(loss=f"{row['loss']:.4f}", kl=f"{row['kl']:.3f}")
            bar.update()
            done = it + 1
            signum = stop.signum or 0
            if ddp.world > 1:  # every rank stops at the same iteration, or the checkpoint gather hangs
                flag = torch.tensor([signum])
                dist.all_reduce(flag, op=dist.ReduceOp.MAX)
                signum = int(flag.item())
            if signum:
                stopped = signum
                checkpoint(done)
                break
            if done % every == 0 and done < iters:
                checkpoint(done)
    bar.close()
    if stopped is not None:
        log.warning("stopped by signal %d at iteration %d; checkpoint written, resume with train.resume=true",
                    stopped, done)
        raise SystemExit(128 + stopped)

    if start < iters or not ckpt_path.exists():
        checkpoint(iters)
    metrics: dict[str, Any] = {}
    if ddp.world > 1:
        flat = torch.cat([p.detach().flatten().cpu() for p in model.parameters()])
        sums: list[Any] = [None] * ddp.world
        dist.all_gather_object(sums, float(flat.double().sum()))
        metrics["ranks_in_sync"] = len(set(sums)) == 1
    if ddp.main:
        metrics = _finish(cfg, variant, out, model, loss_fn, store, exclude, history, device,
                          time.perf_counter() - t_start, iters - start, ddp.world, metrics)
    if ddp.world > 1:
        dist.barrier()
    return metrics


LOSS_COLUMNS = ["iter", "loss", "lr", "kl", "kl_weight", "std_match", "energy_match", *TERMS]


def write_loss_table(path: Path, history: Sequence[Mapping[str, float]]) -> None:
    """The loss table (plots/loss.csv) of the iterations so far, written atomically."""
    columns = LOSS_COLUMNS + [c for c in ("latent_kl",) if any(c in h for h in history)]
    with atomic_path(path) as tmp:
        lines = [",".join(columns)] + [",".join(f"{h.get(c, float('nan')):.6g}" for c in columns)
                                       for h in history]
        tmp.write_text("\n".join(lines) + "\n")


def write_progress(out: Path, variant: str, history: Sequence[Mapping[str, float]], iters: int) -> None:
    """The loss table and a progress metrics.json, rewritten atomically at every logged row of a run;
    the finished run replaces metrics.json with its final metrics."""
    (out / "plots").mkdir(parents=True, exist_ok=True)
    write_loss_table(out / "plots" / "loss.csv", history)
    last = history[-1]
    progress = {"variant": variant, "iterations": iters, "done": int(last["iter"]), "loss": float(last["loss"]),
                "finished": False}
    with atomic_path(out / "metrics.json") as tmp:
        tmp.write_text(json.dumps(progress, indent=1) + "\n")


def _finish(cfg: Mapping[str, Any], variant: str, out: Path, model: ZeroEGGS, loss_fn: LossFn, store: FeatureStore,
            exclude: list[str], history: list[dict], device: torch.device, seconds: float, ran: int,
            world: int, extra: Mapping[str, Any]) -> dict[str, Any]:
    """Held-out evaluation and the stage's metrics, stats and plots (rank 0)."""
    tcfg = cfg["train"]
    metrics: dict[str, Any] = {"variant": variant, "iterations": int(tcfg["iters"]), "world_size": world,
                               "params": sum(p.numel() for p in model.parameters()),
                               "excluded_styles": exclude, **extra}
    if history:
        k = max(1, len(history) // 10)
        metrics["first_loss"] = float(np.mean([h["loss"] for h in history[:k]]))
        metrics["final_loss"] = float(np.mean([h["loss"] for h in history[-k:]]))
    if ran:
        metrics["s_per_iter_this_run"] = seconds / ran
    heldout = select_clips(store.clips, "heldout", exclude)
    try:
        hs = WindowSampler(store, heldout, int(tcfg["window"]), int(tcfg["style_min"]), int(tcfg["style_max"]))
    except UserError:
        hs = None
    if hs is not None and not heldout.empty:
        metrics.update(evaluate(model, loss_fn, hs, tcfg, device))
    else:
        log.warning("no held-out clip long enough for a window: no held-out loss")
    (out / "plots").mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "stats.npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **store.stats)
    with atomic_path(out / "takes.csv") as tmp:  # what this model trained on and held out
        takes_table(store.clips, exclude).to_csv(tmp, index=False)
    write_loss_table(out / "plots" / "loss.csv", history)
    with atomic_path(out / "metrics.json") as tmp:
        tmp.write_text(json.dumps(metrics, indent=1) + "\n")
    log.info("%s: %s", variant, ", ".join(f"{k}={v:.4g}" for k, v in metrics.items() if isinstance(v, float)))
    return metrics
