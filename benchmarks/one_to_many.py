"""How much of the data's motion a deterministic decoder can reproduce (a probe, not a speed benchmark).

The synthetic corpus draws each take's gestures (stroke directions, amplitudes, sway phase, idle noise) from
a random stream of its own, apart from the take's speech and style parameters. This probe draws every
held-out take of the configured corpus again, `--draws` times, with the same speech and parameters and other
gesture streams (draw 0 is the corpus's own take), and reads every draw back through the evaluate stage's
loader. It prints what the evaluate stage's `diversity` and `accel` mean against that spread:

- `diversity_between_takes`: the evaluate stage's `diversity_gt` on the draw-0 takes (its reference for the
  seed diversity: takes of the same style, or, with one held-out take per style, all takes pairwise);
- `diversity_same_speech`: mean pairwise distance between the draws of one take (same speech, same style
  parameters: what seeds of a model that had learnt the corpus's randomness would differ by), and its ratio;
- `diversity_same_speech_rejittered`: the same with each draw's style parameters jittered anew around the
  style's (`synth.jitter`, as between two takes of one style): same speech and style label;
- `accel_one_draw`: the pooled joint acceleration of the draw-0 takes (the evaluate stage's `accel_gt`);
- `accel_mean_of_<K>`: the same of the per-frame mean over the first K draws (global positions), i.e. of the
  best prediction under an L2 loss that the speech and the style parameters determine, and its ratio to
  `accel_one_draw` (`accel_ratio_mean_of_<K>`); K = 2, 4, ... up to --draws. As K grows the draws' own
  randomness averages out and what is left is the motion that the speech and the style fix. (A per-frame
  median, the L1 optimum, switches between draws from frame to frame: its acceleration says nothing.)

    python benchmarks/one_to_many.py [--draws 16] [override ...]
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf
from tqdm import tqdm

from pipeline.cli import entry_point
from pipeline.config import full_config
from pipeline.data import synthetic as S
from pipeline.data.zeggs_skeleton import standing_hips_height, zeggs_skeleton
from pipeline.evaluation import metrics as M
from pipeline.evaluation.data import Motion, load_motion
from pipeline.evaluation.scores import gt_diversity
from pipeline.motion.bvh import local_to_bvh, write_bvh

# Streams of the gesture draws past the corpus's own (stream 2): far from the streams a take uses (0-3).
DRAW_STREAM = 1000


def heldout_numbers(synth: dict, styles: list[str]) -> list[tuple[int, str]]:
    """(take number, style) of every held-out take, numbered as `generate_corpus` numbers them."""
    n_takes, n_held = int(synth["takes_per_style"]), int(synth["heldout_per_style"])
    plan = [(style, k) for style in styles for k in range(n_takes)]
    return [(number, style) for number, (style, k) in enumerate(plan, start=1) if k >= n_takes - n_held]


@entry_point
def main() -> None:
    """Draw, read back, print key=value lines."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=16, help="gesture draws per take, the corpus's own included")
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_intermixed_args()
    if args.draws < 2:
        ap.error(f"--draws must be at least 2, got {args.draws}")
    cfg = OmegaConf.to_container(full_config(args.overrides), resolve=True)
    synth, styles, seed, fps = cfg["synth"], list(cfg["data"]["styles"]), int(cfg["seed"]), float(cfg["data"]["fps"])
    S.check_settings(synth)
    table = S.style_table(synth, styles)
    skel = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), float(synth["motion"]["knee_reach"])))
    timing = S.motion_timing(synth)
    takes = heldout_numbers(synth, styles)
    draws: list[list] = []
    rejittered: list[list] = []
    with tempfile.TemporaryDirectory() as tmp:
        def read_back(take: S.Take, style: str) -> Motion:
            path = Path(tmp) / "draw.bvh"
            write_bvh(path, local_to_bvh(skel.names, skel.parents, skel.offsets, take.quats, take.positions, 1 / fps))
            return load_motion(path, fps, cfg["features"], style=style)

        for number, style in tqdm(takes, desc="takes", unit="take"):
            params, _, events, own = S.synthesize_take(skel, table[style], synth, seed, number, fps)
            n = own.quats.shape[0]
            motions = [read_back(own, style)]
            others = [motions[0]]
            for d in range(1, args.draws):
                rng = S.take_rng(seed, number, DRAW_STREAM + d)
                motions.append(read_back(S.generate_motion(skel, params, events, n, fps, timing, rng), style))
                jittered = S.take_params(table[style], synth["jitter"], S.take_rng(seed, number, 2 * DRAW_STREAM + d))
                rng = S.take_rng(seed, number, DRAW_STREAM + d)  # draw d's gesture stream again, from its start
                others.append(read_back(S.generate_motion(skel, jittered, events, n, fps, timing, rng), style))
            draws.append(motions)
            rejittered.append(others)

    first = [m[0] for m in draws]
    between = gt_diversity(first)
    same = float(np.mean([M.diversity(np.stack([m.local for m in ms])) for ms in draws]))
    accel_one = float(np.concatenate([M.joint_accel(m.positions, m.dt).ravel() for m in first]).mean())
    print(f"heldout_takes={len(takes)}")
    print(f"draws={args.draws}")
    print(f"diversity_between_takes={between:.3f}")
    print(f"diversity_same_speech={same:.3f}")
    print(f"diversity_same_speech_ratio={same / between:.3f}")
    same_label = float(np.mean([M.diversity(np.stack([m.local for m in ms])) for ms in rejittered]))
    print(f"diversity_same_speech_rejittered={same_label:.3f}")
    print(f"diversity_same_speech_rejittered_ratio={same_label / between:.3f}")
    print(f"accel_one_draw={accel_one:.1f}")
    k = 2
    while k <= args.draws:
        acc = np.concatenate([M.joint_accel(np.mean([m.positions for m in ms[:k]], axis=0), ms[0].dt).ravel()
                              for ms in draws]).mean()
        print(f"accel_mean_of_{k}={acc:.1f}")
        print(f"accel_ratio_mean_of_{k}={acc / accel_one:.3f}")
        k *= 2


if __name__ == "__main__":
    main()
