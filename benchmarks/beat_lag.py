"""Where a trained model's motion beats fall against the speech onsets (a probe, not a speed benchmark).

The evaluate stage scores beat alignment (upper-body speed minima against audio onsets, sigma 3 frames) at
lag 0. This probe scores the same motion against the onsets moved by every lag from -MAX to +MAX frames, for
the shipped human recordings (the evaluate stage's `real_speech` clips, styles and seeds) and for the held-out
synthetic takes (their ground truth, and the model generated from each take's own audio with the first
`real_speech` style example). A curve that peaks away from 0 says that the motion is tied to the speech but
late or early against the onsets the metric sees; the same peak on both voices says that the lag is learnt
from the corpus, not a difference between voices.

    python benchmarks/beat_lag.py [--models models] [--variant all] [--max-lag 12] [override ...]

Prints key=value lines: `human_lag_<L>`, `synthetic_gt_lag_<L>`, `synthetic_model_lag_<L>` for each lag L in
frames (positive: onsets moved later), and `<curve>_best_lag_ms`, `<curve>_at_best`, `<curve>_at_0`.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

import numpy as np
from omegaconf import OmegaConf

from pipeline.cli import entry_point
from pipeline.config import full_config
from pipeline.evaluation import metrics as M
from pipeline.evaluation import real_speech as RS
from pipeline.evaluation.context import Context
from pipeline.generation.generator import Generator


def lag_curve(positions: np.ndarray, names: Sequence[str], parents: np.ndarray, dt: float, onsets: np.ndarray,
              lags: np.ndarray, sigma: float, smooth: float) -> np.ndarray:
    """Beat alignment of one clip's motion with its onsets moved by each lag (frames), onsets past the clip dropped."""
    beats = RS.motion_beats(positions, names, parents, dt, smooth)
    n = positions.shape[0]
    out = []
    for lag in lags:
        moved = onsets + lag
        out.append(M.beat_align_score(beats, moved[(moved >= 0) & (moved < n)], sigma))
    return np.asarray(out, dtype=np.float64)


@entry_point
def main() -> None:
    """Generate, score at every lag, print key=value lines."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="models", help="folder with <variant>/checkpoint.pt")
    ap.add_argument("--variant", default="all")
    ap.add_argument("--max-lag", type=int, default=12, help="frames each side")
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_intermixed_args()
    if args.max_lag < 0:
        ap.error(f"--max-lag must be >= 0 frames, got {args.max_lag}")
    cfg = OmegaConf.to_container(full_config([*args.overrides, f"paths.models={args.models}"]), resolve=True)
    ctx = Context(cfg)
    rcfg, bcfg = ctx.ecfg["real_speech"], ctx.ecfg["beat"]
    sigma, smooth = float(bcfg["sigma"]), float(bcfg["smooth"])
    gen = Generator(Path(args.models) / args.variant / "checkpoint.pt", cfg["generate"])
    names, parents, dt = list(gen.skeleton.names), np.asarray(gen.skeleton.parents), 1.0 / gen.fps
    examples = RS.style_examples(ctx.gt, list(rcfg["styles"]), str(rcfg["split"]), ctx.processed / "manifest.csv")
    style_max = int(cfg["generate"]["stage"]["style_max_frames"])
    lags = np.arange(-args.max_lag, args.max_lag + 1)

    def generated(speech: np.ndarray, ex: dict, seed: int, samples: int) -> list[np.ndarray]:
        return [pos for _, pos in RS.generate_positions(gen, speech, ex, seed, samples, style_max)]

    curves: dict[str, list[np.ndarray]] = {"human": [], "synthetic_gt": [], "synthetic_model": []}
    for clip in RS.list_clips(Path(str(rcfg["clips_dir"]))):
        speech, onsets = gen.speech(clip), np.asarray(ctx.onsets(clip), np.float64)
        for ex in examples:
            for pos in generated(speech, ex, int(rcfg["seed"]), int(rcfg["seeds"])):
                curves["human"].append(lag_curve(pos, names, parents, dt, onsets, lags, sigma, smooth))
    for m in ctx.gt_clips("heldout"):
        onsets = np.asarray(ctx.onsets(m.wav), np.float64)
        curves["synthetic_gt"].append(lag_curve(m.positions, m.names, m.parents, m.dt, onsets, lags, sigma, smooth))
        pos = generated(gen.speech(m.wav), examples[0], int(rcfg["seed"]), 1)[0]
        curves["synthetic_model"].append(lag_curve(pos, names, parents, dt, onsets, lags, sigma, smooth))
    for key, rows in curves.items():
        mean = np.nanmean(np.stack(rows), axis=0)
        for lag, v in zip(lags, mean):
            print(f"{key}_lag_{lag:+d}={v:.4f}")
        best = int(np.nanargmax(mean))
        print(f"{key}_best_lag_ms={1000.0 * lags[best] / gen.fps:.0f}")
        print(f"{key}_at_best={mean[best]:.4f}")
        print(f"{key}_at_0={mean[args.max_lag]:.4f}")


if __name__ == "__main__":
    main()
