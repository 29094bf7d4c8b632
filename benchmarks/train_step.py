"""Benchmark of one training iteration of the paper-size model (batch 32 x 256 frames, full loss, backward,
RAdam step) on random features for the 75-joint ZEGGS skeleton.

Prints key=value lines: s_per_iter, fwd_s, loss_s, bwd_s, step_s (medians over --repeats after one warm-up
iteration), precision, threads, batch, window; with --curve N, also the loss of an N-iteration run from the
same seed in fp32 and in bf16 (curve_fp32 / curve_bf16, comma-separated, every iteration) on the same batches.
Usage: python benchmarks/train_step.py [--precision fp32|bf16] [--threads 2] [--repeats 3] [--curve 0]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pandas as pd
import torch
from omegaconf import OmegaConf

from pipeline.config import compose
from pipeline.data.windows import FeatureStore, WindowSampler, select_clips
from pipeline.data.zeggs_skeleton import zeggs_skeleton
from pipeline.model.zeggs import build_model
from pipeline.motion.features import input_dim
from pipeline.train import LossFn, autocast, forward, to_tensors


def random_store(frames_per_clip: int = 3000, clips: int = 4, seed: int = 0) -> FeatureStore:
    """Smooth random features (random walks) for the ZEGGS skeleton, with statistics computed from them."""
    sk = zeggs_skeleton()
    j = sk.num_joints
    rng = np.random.default_rng(seed)
    n = frames_per_clip * clips
    anim = np.cumsum(rng.standard_normal((n, input_dim(j))).astype(np.float32) * 0.05, axis=0)
    quat = np.tile(np.array([1.0, 0.0, 0.0, 0.0], np.float32), (n, 1))
    starts = np.arange(clips) * frames_per_clip
    table = pd.DataFrame({"clip": [f"c{i}" for i in range(clips)], "take": [f"t{i}" for i in range(clips)],
                          "style": ["A"] * clips, "mirror": False, "speed": 1.0, "start": starts,
                          "stop": starts + frames_per_clip, "split": "train"})
    stats = {"anim_input_mean": anim.mean(0), "anim_input_std": anim.std(0) + 1e-3,
             "anim_output_mean": anim.mean(0)[:-3], "anim_output_std": anim.std(0)[:-3] + 1e-3,
             "audio_input_mean": np.zeros(81, np.float32), "audio_input_std": np.ones(81, np.float32)}
    return FeatureStore(anim=anim, audio=rng.uniform(0, 1, (n, 81)).astype(np.float32),
                        root_pos=np.zeros((n, 3), np.float32), root_rot=quat, clips=table,
                        skeleton={"names": list(sk.names), "parents": [int(p) for p in sk.parents]}, stats=stats)


def setup(precision: str, batch: int, window: int, seed: int = 0):
    """Model, optimiser, loss and sampler of the paper configuration."""
    cfg = OmegaConf.to_container(compose(["model=zeggs", "train=paper", f"train.precision={precision}"]), resolve=True)
    tcfg = cfg["train"]
    store = random_store()
    torch.manual_seed(seed)
    model = build_model(cfg["model"], n_joints=store.n_joints, audio_dim=81)
    model.set_stats(store.stats)
    model.train()
    opt = torch.optim.RAdam(model.parameters(), lr=tcfg["optimizer"]["lr"], eps=tcfg["optimizer"]["eps"])
    loss_fn = LossFn(tcfg, model, store.skeleton["parents"])
    sampler = WindowSampler(store, select_clips(store.clips, "train"), window, 2 * window, 2 * window,
                            tcfg["speed_aug"], 0.0)
    return model, opt, loss_fn, sampler


def iteration(model, opt, loss_fn, batch_t, precision: str, it: int) -> tuple[dict[str, float], float]:
    """One timed training iteration; returns the phase times and the loss."""
    t0 = time.perf_counter()
    with autocast(torch.device("cpu"), precision):
        out = forward(model, batch_t, 1.0)
    t1 = time.perf_counter()
    loss, _ = loss_fn(out, batch_t, it)
    t2 = time.perf_counter()
    opt.zero_grad(set_to_none=True)
    loss.backward()
    t3 = time.perf_counter()
    opt.step()
    t4 = time.perf_counter()
    return {"fwd_s": t1 - t0, "loss_s": t2 - t1, "bwd_s": t3 - t2, "step_s": t4 - t3}, loss.item()


def main() -> None:
    """Time the training iteration and optionally compare short fp32 / bf16 loss curves."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--window", type=int, default=256)
    parser.add_argument("--curve", type=int, default=0, help="iterations of the fp32-vs-bf16 loss comparison")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    model, opt, loss_fn, sampler = setup(args.precision, args.batch, args.window)
    rng = np.random.default_rng(0)
    phases: dict[str, list[float]] = {}
    for k in range(args.repeats + 1):
        b = to_tensors(sampler.sample(args.batch, rng), torch.device("cpu"))
        times, _ = iteration(model, opt, loss_fn, b, args.precision, k)
        if k:  # the first iteration warms up allocator and kernels
            for key, v in times.items():
                phases.setdefault(key, []).append(v)
    med = {k: statistics.median(v) for k, v in phases.items()}
    print(f"s_per_iter={statistics.median([sum(x) for x in zip(*phases.values())]):.3f}")
    for key in ("fwd_s", "loss_s", "bwd_s", "step_s"):
        print(f"{key}={med[key]:.3f}")
    print(f"precision={args.precision}")
    print(f"threads={args.threads}")
    print(f"batch={args.batch}")
    print(f"window={args.window}")

    if args.curve:
        for precision in ("fp32", "bf16"):
            model, opt, loss_fn, sampler = setup(precision, args.batch, args.window)
            rng = np.random.default_rng(1)
            losses = []
            for k in range(args.curve):
                b = to_tensors(sampler.sample(args.batch, rng), torch.device("cpu"))
                losses.append(iteration(model, opt, loss_fn, b, precision, k)[1])
            print(f"curve_{precision}=" + ",".join(f"{x:.4f}" for x in losses))


if __name__ == "__main__":
    main()
