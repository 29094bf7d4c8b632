"""Zero-shot style experiment (issue 17): train one variant with overrides, generate the `unseen` and `heldout`
sets from it and print the figures that decide the default recipe as key=value lines.

    python benchmarks/zero_shot.py OUT [--variant no_oration] [--no-train] [override ...]

`--real-speech` adds the human-speech figures of the evaluate stage (`real_speech.margin`, `wins`), from the same
model. `--sets unseen` scores the unseen style's take alone (a few minutes instead of half an hour on a loaded machine).
Overrides are the dotted keys of params.yaml (`train.iters=600`, `model.style.linear_skip=true`,
`generate.foot_lock.enabled=false`); the run writes only under OUT (models/, outputs/). Both sets come from the
one model (the default pipeline scores `heldout` with the `all` model), so one training run measures the
unseen style, the motion's energy and the beat together: the held-out style correlations then include the
unseen style's take, which this model never saw.
"""
from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from pipeline.config import full_config
from pipeline.evaluation.context import Context
from pipeline.evaluation.suite import evaluate_set, real_speech
from pipeline.generation.sets import run as generate_set
from pipeline.model.training import train

KEYS_UNSEEN = ("oration_hand_height", "oration_gt_hand_height", "highest_training_style_hand_height",
               "oration_hand_height_distance_to_gt", "oration_recognized")
KEYS_SET = ("accel", "accel_gt", "diversity", "diversity_gt", "foot_sliding", "foot_sliding_gt", "fd_kinetic",
            "fd_kinetic_gt", "beat_align", "beat_align_mismatched_gt", "beat_align_above_mismatched", "jerk", "jerk_gt")


def main() -> None:
    """Train, generate, evaluate; print key=value lines (and write OUT/metrics.json)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--variant", default="no_oration")
    ap.add_argument("--no-train", action="store_true", help="reuse OUT/models/VARIANT/checkpoint.pt")
    ap.add_argument("--sets", default="unseen,heldout", help="output sets to generate and score (unseen first)")
    ap.add_argument("--real-speech", action="store_true",
                    help="also generate for the shipped human recordings and print real_speech.* (issue 12)")
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_intermixed_args()
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    out: Path = args.out
    models, outputs = out / "models", out / "outputs"
    sets = "generate.stage.sets"
    overrides = [*args.overrides, f"paths.models={models}", f"paths.outputs={outputs}",
                 f"{sets}.heldout.model={args.variant}", f"{sets}.unseen.model={args.variant}", "generate.threads=1"]
    cfg = full_config(overrides)
    res: dict[str, float] = {}
    if not args.no_train:
        t0 = time.perf_counter()
        tm = train(cfg, args.variant, out_dir=models / args.variant)
        res["train_s"] = time.perf_counter() - t0
        res["s_per_iter"] = float(tm.get("s_per_iter_this_run", float("nan")))
    sets = [s for s in args.sets.split(",") if s]
    t0 = time.perf_counter()
    for name in sets:
        generate_set(name, cfg)
    res["generate_s"] = time.perf_counter() - t0
    ctx = Context(OmegaConf.to_container(cfg, resolve=True))
    for name in sets:
        m, _ = evaluate_set(ctx, name)
        keys = KEYS_UNSEEN + KEYS_SET if name == "unseen" else KEYS_SET
        res.update({f"{name}.{k}": m[k] for k in keys})
        res.update({f"{name}.{k}": m[k] for k in m if k.startswith("style_corr_") and not isinstance(m[k], dict)})
        for k in ("accel", "diversity", "fd_kinetic"):
            res[f"{name}.{k}_ratio"] = m[k] / m[f"{k}_gt"]
    if args.real_speech:
        rs, voice, _ = real_speech(ctx)
        res.update({f"real_speech.{k}": float(v) for k, v in rs.items()})
        res["voice.fd_to_human"] = float(voice["fd_to_human"])
    (out / "metrics.json").write_text(json.dumps({k: (bool(v) if isinstance(v, bool) else float(v))
                                                  for k, v in res.items()}, indent=1) + "\n")
    for k, v in res.items():
        print(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}")


if __name__ == "__main__":
    main()
