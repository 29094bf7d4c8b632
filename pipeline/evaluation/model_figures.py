"""Figures that need the trained model: the PCA of style embeddings (the paper's Fig. PCA) and a neutral clip
moved along PC1 (root velocity, Fig. root movement) and PC2 (hand trajectories, Fig. hand movement).

Embeddings are the style posterior means of non-overlapping windows of every take (original, not mirrored);
the PCA is fitted on them with `pipeline.numerics.fit_pca` and a clip is moved with `PCA.move` through
the generator's own API, starting from the training mean pose like every evaluated clip.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.errors import UserError
from pipeline.evaluation import figures as F
from pipeline.evaluation.context import Context
from pipeline.generation.generator import Generator
from pipeline.generation.style import clip_windows, encode_examples
from pipeline.motion import rotations as rot
from pipeline.motion.features import decode
from pipeline.motion.kinematics import fk
from pipeline.motion.skeleton import hand_joints
from pipeline.numerics import fit_pca

log = logging.getLogger(__name__)


def window_embeddings(gen: Any, anim: np.ndarray, clips: pd.DataFrame, window: int) -> tuple[np.ndarray, list[str]]:
    """Posterior means (N, D) of non-overlapping `window`-frame clips of every un-mirrored, un-resampled take."""
    keep = clips
    if "mirror" in clips:
        keep = keep[~keep["mirror"].astype(str).str.lower().isin(["true", "1"])]
    if "speed" in clips:
        keep = keep[np.isclose(keep["speed"].astype(float), 1.0)]
    windows, labels = clip_windows(anim, keep, window)
    if len(windows) < 3:
        raise UserError(f"only {len(windows)} style windows of {window} frames: too few for a PCA")
    mu, _ = encode_examples(gen.model, windows)
    return mu, labels


def moved_clip(gen: Any, speech: np.ndarray, embedding: np.ndarray, pca: Any, component: int, amount: float
               ) -> dict[str, np.ndarray]:
    """Generate from `speech` with `embedding` moved `amount` std along `component`, from the mean pose."""
    style = pca.move(embedding, component, amount) if amount else np.asarray(embedding, np.float32)
    pose0 = gen.first_pose("mean", [])
    out = gen.run(speech[None], style[None], pose0[None])[0]
    quats, positions = decode(out["pose"], gen.skeleton.num_joints, out["root_pos"].astype(np.float64),
                              out["root_rot"].astype(np.float64), gen.hips)
    gq, gp = fk(quats, positions, gen.skeleton.parents)
    # Wrists relative to the hips, in the character's facing frame (x lateral, y up): the frontal view.
    inv = rot.quat_inv(out["root_rot"].astype(np.float64))[:, None]
    rel = rot.quat_rotate(inv, gp - gp[:, gen.hips][:, None])
    root_speed = np.linalg.norm(np.diff(out["root_pos"][:, [0, 2]], axis=0), axis=-1) * gen.fps
    return {"positions": gp, "relative": rel, "root_speed": root_speed}


def model_figures(ctx: Context, fig_dir: Path, plot_dir: Path) -> None:
    """Fig. PCA, Fig. root movement and Fig. hand movement for the model of the held-out set."""
    fcfg = ctx.ecfg["figures"]
    dpi = int(fcfg["dpi"])
    variant = str(ctx.cfg["generate"]["stage"]["sets"][ctx.ecfg["heldout_set"]]["model"])
    checkpoint = ctx.models / variant / "checkpoint.pt"
    gen = Generator(checkpoint, ctx.cfg["generate"])
    feats = ctx.processed / "features"
    anim = np.load(feats / "anim.npy", mmap_mode="r")
    clips = pd.read_csv(feats / "clips.csv")
    window = int(round(float(fcfg["pca_window_s"]) * gen.fps))
    mu, labels = window_embeddings(gen, anim, clips, window)
    pca = fit_pca(mu)
    coords = pca.project(mu)[:, :2] * pca.std[:2]
    explained = (pca.std**2 / np.sum(pca.std**2))[:2]
    F.pca_scatter(coords, labels, explained, fig_dir / "style_pca.png", dpi, highlight=ctx.unseen_style)
    F.write_csv(plot_dir / "style_pca.csv", [{"pc1": float(a), "pc2": float(b), "style": s}
                                              for (a, b), s in zip(coords, labels)])
    log.info("style PCA of %d windows: PC1 %.0f %%, PC2 %.0f %% of the variance", len(mu), 100 * explained[0],
             100 * explained[1])

    # A neutral held-out take: its audio and its own embedding (mean of the posterior, no sampling).
    style = str(fcfg["pc_demo_style"])
    rows = ctx.gt[(ctx.gt["style"] == style) & (ctx.gt["split"] == "heldout")]
    if rows.empty:
        rows = ctx.gt[ctx.gt["style"] == style]
    if rows.empty:
        raise UserError(f"no take of evaluate.figures.pc_demo_style {style!r} in the corpus",
                        ctx.processed / "manifest.csv")
    take = rows.sort_values("take").iloc[0]
    speech = gen.speech(take["wav"])[: int(round(float(fcfg["pc_demo_seconds"]) * gen.fps))]
    embedding = gen.posterior(take["bvh"]).mu
    shift = float(fcfg["pc_shift_std"])
    amounts = {f"-{shift:g} std": -shift, "neutral": 0.0, f"+{shift:g} std": shift}

    speeds = {k: moved_clip(gen, speech, embedding, pca, 0, a)["root_speed"] for k, a in amounts.items()}
    F.distributions(speeds, "root speed (cm/s)", f"{take['take']} moved along PC1", fig_dir / "pc1_root_velocity.png",
                    dpi=dpi)
    F.write_csv(plot_dir / "pc1_root_velocity.csv", [{"shift": k, "mean_root_speed": float(np.mean(v))}
                                                     for k, v in speeds.items()])

    left, right = hand_joints(gen.skeleton.names, gen.skeleton.parents)
    tracks = {k: moved_clip(gen, speech, embedding, pca, 1, a)["relative"][:, [left, right]]
              for k, a in amounts.items()}
    F.hand_trajectories(tracks, f"{take['take']} moved along PC2: wrists relative to the hips (front view)",
                        fig_dir / "pc2_hand_trajectories.png", dpi)
    F.write_csv(plot_dir / "pc2_hand_height.csv", [{"shift": k, "mean_hand_height_above_hips": float(t[..., 1].mean())}
                                                   for k, t in tracks.items()])
