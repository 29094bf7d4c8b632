"""Benchmark of one training iteration of the paper-size model (batch 32 x 256 frames, full loss, backward,
RAdam step) on random features for the 75-joint ZEGGS skeleton.

Prints key=value lines: s_per_iter, fwd_s, loss_s, bwd_s, step_s (medians over --repeats after one warm-up
iteration), cpu_s_per_iter (the process's CPU time: steadier than wall time on a shared machine),
projected_hours_120k (the paper's 120k iterations at s_per_iter), model, precision, device, threads, batch,
window; s_per_iter_reference and speedup_vs_reference: the same iteration in fp32 with the decoder
written as a plain frame loop of nn modules (`reference_unroll`: concatenate, normalise, Linear, ELU, one
nn.GRU step, Linear, character update, per frame), as the paper's model is first written, and
max_abs_err_vs_reference (the fp32 pose output of the project's loop against it, same weights and batch).
With --curve N, also the loss of an N-iteration run from the same seed in fp32 and in bf16 (curve_fp32 /
curve_bf16, every iteration, on the same batches; --curve-batch / --curve-window make it cheaper) and
curve_max_rel_diff (largest |bf16 - fp32| / fp32 over the iterations) and curve_final_rel_diff (of the
means over the last tenth).
Usage: python benchmarks/train_step.py [--precision fp32|bf16] [--device cpu|cuda] [--threads 2] [--repeats 3]
       [--curve 0] [--skip-reference]; the default pipeline's iteration:
       python benchmarks/train_step.py --model tiny --train ci --batch 16 --window 64 --threads 1
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import pandas as pd
import torch
from omegaconf import OmegaConf

from pipeline.config import compose
from pipeline.data.windows import FeatureStore, WindowSampler, select_clips
from pipeline.data.zeggs_skeleton import zeggs_skeleton
from pipeline.model.character import gaze_in_root_space, integrate_root, safe_std
from pipeline.model.zeggs import build_model
from pipeline.motion.features import input_dim
from pipeline.model.training import LossFn, autocast, forward, to_tensors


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


MODEL = {"model": "zeggs", "train": "paper"}  # --model tiny --train ci: the default pipeline's setting


def setup(precision: str, batch: int, window: int, seed: int = 0):
    """Model, optimiser, loss and sampler of the configuration in MODEL (the paper's by default)."""
    cfg = OmegaConf.to_container(compose([f"model={MODEL['model']}", f"train={MODEL['train']}",
                                          f"train.precision={precision}"]), resolve=True)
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


def reference_unroll(model, speech, style, first_pose, root_pos, root_rot, gaze_target):
    """`ZeroEGGS.unroll` as a plain frame loop of the model's own nn modules (the speed reference)."""
    dec, lay = model.generator.decoder, model.layout
    batch, frames, _ = speech.shape
    if style.dim() == 2:
        style = style[:, None, :].expand(batch, frames, style.shape[-1])
    in_std = safe_std(model.anim_input_std)

    def pose_input(pose, rpos, rrot):
        return (torch.cat([pose, gaze_in_root_space(gaze_target, rpos, rrot)], -1) - model.anim_input_mean) / in_std

    state = model.generator.initializer(pose_input(first_pose, root_pos, root_rot), style[:, 0])
    poses, rposes, rrots = [first_pose], [root_pos], [root_rot]
    pose, rpos, rrot = first_pose, root_pos, root_rot
    for i in range(1, frames):
        x = torch.cat([pose_input(pose, rpos, rrot), speech[:, i], style[:, i]], -1)
        h, state = dec.gru(torch.cat([torch.nn.functional.elu(dec.inp(x)), x], -1)[:, None], state)
        out = dec.out(h[:, 0])
        if dec.style_skip is not None:
            out = out + dec.style_skip(style[:, i])
        pose = out * model.anim_output_std + model.anim_output_mean
        rpos, rrot = integrate_root(rpos, rrot, pose[:, lay.root_vel], pose[:, lay.root_vrt], model.dt)
        poses.append(pose), rposes.append(rpos), rrots.append(rrot)
    return {"pose": torch.stack(poses, 1), "root_pos": torch.stack(rposes, 1), "root_rot": torch.stack(rrots, 1)}


def _sync(device: torch.device) -> float:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter()


def iteration(model, opt, loss_fn, batch_t, precision: str, it: int,
              device: torch.device = torch.device("cpu")) -> tuple[dict[str, float], float]:
    """One timed training iteration; returns the phase times and the loss."""
    t0 = _sync(device)
    with autocast(device, precision):
        out = forward(model, batch_t, 1.0, posterior=True)
    t1 = _sync(device)
    loss, _ = loss_fn(out, batch_t, it)
    t2 = _sync(device)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    t3 = _sync(device)
    opt.step()
    t4 = _sync(device)
    return {"fwd_s": t1 - t0, "loss_s": t2 - t1, "bwd_s": t3 - t2, "step_s": t4 - t3}, loss.item()


def time_iterations(model, opt, loss_fn, sampler, precision: str, batch: int, repeats: int,
                    device: torch.device) -> dict[str, float]:
    """Median phase times (and s_per_iter) over `repeats` iterations after one warm-up."""
    rng = np.random.default_rng(0)
    phases: dict[str, list[float]] = {}
    cpu = []
    for k in range(repeats + 1):
        b = to_tensors(sampler.sample(batch, rng), device)
        c0 = time.process_time()
        times, _ = iteration(model, opt, loss_fn, b, precision, k, device)
        if k:  # the first iteration warms up allocator and kernels
            cpu.append(time.process_time() - c0)
            for key, v in times.items():
                phases.setdefault(key, []).append(v)
    med = {k: statistics.median(v) for k, v in phases.items()}
    med["s_per_iter"] = statistics.median([sum(x) for x in zip(*phases.values())])
    med["cpu_s_per_iter"] = statistics.median(cpu)
    return med


def main() -> None:
    """Time the training iteration, its plain-loop reference, and optionally fp32 / bf16 loss curves."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    parser.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--window", type=int, default=256)
    parser.add_argument("--skip-reference", action="store_true", help="skip the slow plain-loop reference")
    parser.add_argument("--model", default="zeggs", help="conf/model group (tiny: the default pipeline's model)")
    parser.add_argument("--train", default="paper", help="conf/train group (its loss settings are used)")
    parser.add_argument("--curve", type=int, default=0, help="iterations of the fp32-vs-bf16 loss comparison")
    parser.add_argument("--curve-batch", type=int, default=None, help="batch of the curve runs (default --batch)")
    parser.add_argument("--curve-window", type=int, default=None, help="window of the curve runs (default --window)")
    args = parser.parse_args()
    MODEL.update(model=args.model, train=args.train)
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    print(f"loadavg_1min_start={os.getloadavg()[0]:.2f}")

    model, opt, loss_fn, sampler = setup(args.precision, args.batch, args.window)
    model.to(device)
    med = time_iterations(model, opt, loss_fn, sampler, args.precision, args.batch, args.repeats, device)
    print(f"s_per_iter={med['s_per_iter']:.3f}")
    print(f"cpu_s_per_iter={med['cpu_s_per_iter']:.3f}")
    for key in ("fwd_s", "loss_s", "bwd_s", "step_s"):
        print(f"{key}={med[key]:.3f}")
    print(f"projected_hours_120k={med['s_per_iter'] * 120000 / 3600:.1f}")
    for key, value in (("model", args.model), ("precision", args.precision), ("device", args.device),
                       ("threads", args.threads), ("batch", args.batch), ("window", args.window)):
        print(f"{key}={value}")

    if not args.skip_reference:
        model, opt, loss_fn, sampler = setup("fp32", args.batch, args.window)
        model.to(device)
        b = to_tensors(sampler.sample(args.batch, np.random.default_rng(0)), device)
        with torch.no_grad():
            fast = forward(model.eval(), b, 0.0)["pose"]
            # forward() now runs the plain loop, whichever unroll it would pick (`ZeroEGGS.fold_pays`)
            model.unroll_folded = model.unroll = lambda *a: reference_unroll(model, *a)
            plain = forward(model, b, 0.0)["pose"]
        model.train()
        ref = time_iterations(model, opt, loss_fn, sampler, "fp32", args.batch, args.repeats, device)
        print(f"s_per_iter_reference={ref['s_per_iter']:.3f}")
        print(f"cpu_s_per_iter_reference={ref['cpu_s_per_iter']:.3f}")
        print(f"speedup_vs_reference={ref['s_per_iter'] / med['s_per_iter']:.2f}")
        print(f"max_abs_err_vs_reference={(fast - plain).abs().max().item():.3g}")

    if args.curve:
        batch, window = args.curve_batch or args.batch, args.curve_window or args.window
        curves = {}
        for precision in ("fp32", "bf16"):
            model, opt, loss_fn, sampler = setup(precision, batch, window)
            model.to(device)
            rng = np.random.default_rng(1)
            losses = []
            for k in range(args.curve):
                b = to_tensors(sampler.sample(batch, rng), device)
                losses.append(iteration(model, opt, loss_fn, b, precision, k, device)[1])
            curves[precision] = np.array(losses)
            print(f"curve_{precision}=" + ",".join(f"{x:.4f}" for x in losses))
        rel = np.abs(curves["bf16"] - curves["fp32"]) / np.abs(curves["fp32"])
        tail = max(1, args.curve // 10)
        print(f"curve_batch={batch}")
        print(f"curve_window={window}")
        print(f"curve_max_rel_diff={rel.max():.4f}")
        print(f"curve_final_rel_diff={abs(curves['bf16'][-tail:].mean() / curves['fp32'][-tail:].mean() - 1):.4f}")
    print(f"loadavg_1min_end={os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
