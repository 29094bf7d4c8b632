"""The evaluation suite that the `evaluate` stage runs (`pipeline/stages/evaluate.py`): objective metrics of
the generated output sets, style following, the unseen style,
the paper's figures and rendered previews.

`run(cfg)` writes, under `paths.reports`:
- `metrics.json` (for `dvc metrics show`), per output set (`heldout`, `unseen`):
  fd_raw, fd_kinetic, hellinger_speed, hellinger_accel, each with `_gt`: the same distance from the other
  real takes of the same styles (what real motion not made for this audio scores);
  beat_align with `_gt` (the ground truth with its own audio) and `beat_align_mismatched_gt` (ground-truth
  motion against another take's audio); jerk, accel, foot_sliding with `_gt`; diversity (across seeds) with
  `_gt` (across takes of a style);
  for `heldout` the style-following correlations style_corr_<statistic> and style_corr_params (generator
  parameters), with `_gt`: example against another real take of its style;
  for `unseen` oration_recognized, oration_hand_height, oration_gt_hand_height,
  highest_training_style_hand_height and oration_hand_height_distance_to_gt;
  for `heldout` also beat_align_shifted, margin_shifted and wins_shifted: the baseline of the clip's own onsets
  shifted in time (pipeline/evaluation/real_speech.py).
- `real_speech`: beat_align, beat_align_shifted, margin, wins (and n_clips) of motion generated for recorded
  human speech (evaluate.real_speech.clips_dir), and `voice.fd_to_human`: the Fréchet distance between the
  corpus's speech features and the human clips'.
- `figures/*.png`, `plots/*.csv` (data for `dvc plots`), `previews/*.mp4|gif`.

Units: cm, cm/s, cm/s^2, cm/s^3; beat alignment in [0, 1]; Fréchet distances in the squared units of their
(normalised) features.
"""
from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from pipeline.evaluation import metrics as M
from pipeline.errors import UserError
from pipeline.evaluation import figures as F
from pipeline.evaluation import real_speech as RS
from pipeline.evaluation import scores as S
from pipeline.evaluation import style_following as SF
from pipeline.evaluation.context import Context
from pipeline.evaluation.data import (Motion, check_first_pose, generated_motion, read_output_manifest, style_example)
from pipeline.evaluation.model_figures import model_figures as default_model_figures
from pipeline.evaluation.options import check_evaluate_numbers
from pipeline.generation.generator import Generator
from pipeline.io import atomic_dir, atomic_path
from pipeline.render import render as render_clips

log = logging.getLogger(__name__)


# ----------------------------------------------------------------------------------------------------------
# JSON
# ----------------------------------------------------------------------------------------------------------

def to_json_value(x: Any) -> Any:
    """Plain JSON types: numpy scalars to Python, NaN/inf to null (undefined, never a fake number)."""
    if isinstance(x, Mapping):
        return {str(k): to_json_value(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_json_value(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x


def _undefined(d: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Dotted keys whose value is undefined (NaN), for a warning."""
    out = []
    for k, v in d.items():
        if isinstance(v, Mapping):
            out += _undefined(v, f"{prefix}{k}.")
        elif isinstance(v, float) and not math.isfinite(v):
            out.append(prefix + k)
    return out


def _group_key(m: Motion) -> tuple:
    """Outputs that differ only in their seed."""
    meta = m.meta
    return (str(meta.get("audio")), str(meta.get("style_path")), meta.get("style_start"), meta.get("style_stop"),
            meta.get("temperature"), meta.get("model"))


# ----------------------------------------------------------------------------------------------------------
# Style following and the unseen style
# ----------------------------------------------------------------------------------------------------------

def _other_take(ctx: Context, take: str) -> str | None:
    """The next take after `take` (cyclically) of the same style in the corpus; None if it is the only one."""
    if not take or take not in ctx.style_of:
        return None
    same = sorted(t for t, s in ctx.style_of.items() if s == ctx.style_of[take] and t != take)
    later = [t for t in same if t > take]
    return (later or same or [None])[0]


def style_following(ctx: Context, rows: Sequence[Mapping[str, Any]], gen: Sequence[Motion]
                    ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Correlation over held-out clips between example and output of every style statistic (and generator
    parameter); returns the metrics and one row per clip and statistic for plots."""
    examples = [style_example(ctx.cache, r, ctx.style_of) for r in rows]
    ex_desc = [SF.descriptors(e) for e in examples]
    out_desc = [SF.descriptors(g) for g in gen]
    metrics: dict[str, Any] = {"n_style_clips": len(gen)}
    for k, r in SF.correlations(ex_desc, out_desc, SF.STYLE_STATS).items():
        metrics[f"style_corr_{k}"] = r
    # Reference: the example against real motion of the same style from another take: the audio's take where
    # that is not the example, else the next other take of the example's style in the corpus.
    other = {}
    for i, r in enumerate(rows):
        take = r["audio_take"] if r["audio_take"] and r["audio_take"] != r["style_take"] else \
            _other_take(ctx, r["style_take"])
        if take:
            other[i] = take
    gt_desc = {i: SF.descriptors(ctx.gt_clip(t)) for i, t in other.items()}
    idx = sorted(other)
    for k in SF.STYLE_STATS:
        metrics[f"style_corr_{k}_gt"] = (SF.correlations([ex_desc[i] for i in idx], [gt_desc[i] for i in idx],
                                                         [k])[k] if len(idx) >= 2 else float("nan"))

    plot_rows = [{"clip": g.name, "style": e.style or "", "statistic": k, "example": ed[k], "generated": od[k]}
                 for g, e, ed, od in zip(gen, examples, ex_desc, out_desc) for k in SF.STYLE_STATS]

    if ctx.params:
        pcfg = ctx.ecfg["style_probe"]
        train = [t for t in ctx.gt_clips("train") if t.take in ctx.params]
        test = [t for t in ctx.gt_clips("heldout") if t.take in ctx.params]
        if len(train) >= 3 and len(test) >= 3:
            probes = SF.fit_parameter_probes([SF.descriptors(t) for t in train], [ctx.params[t.take] for t in train],
                                             [SF.descriptors(t) for t in test], [ctx.params[t.take] for t in test],
                                             float(pcfg["ridge_alpha"]), float(pcfg["min_gt_corr"]))
            corr, corr_gt = {}, {}
            for name in probes.measurable:
                probe = probes.probes[name]
                ex_p, out_p = probe.predict(ex_desc), probe.predict(out_desc)
                corr[name] = M.pearson(ex_p, out_p)
                if len(idx) >= 2:
                    corr_gt[name] = M.pearson(probe.predict([ex_desc[i] for i in idx]),
                                              probe.predict([gt_desc[i] for i in idx]))
                plot_rows += [{"clip": g.name, "style": e.style or "", "statistic": f"param:{name}",
                               "example": float(a), "generated": float(b)}
                              for g, e, a, b in zip(gen, examples, ex_p, out_p)]
            metrics["style_corr_params"] = corr
            metrics["style_corr_params_gt"] = corr_gt
            metrics["style_param_probe_r"] = probes.gt_corr
            log.info("generator parameters measurable from motion: %d of %d (%s)", len(probes.measurable),
                     len(probes.gt_corr), ", ".join(probes.measurable))
        else:
            log.warning("too few takes with generator parameters (%d train, %d held-out) to probe them",
                        len(train), len(test))
    return metrics, plot_rows


def oration(ctx: Context, gen: Sequence[Motion]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Hand height of the unseen style's outputs against its ground truth and every training style's."""
    by_style: dict[str, list[float]] = {}
    for t in ctx.gt_clips():
        by_style.setdefault(t.style, []).append(SF.clip_style_stats(t)["hand_height"])
    gen_h = [SF.clip_style_stats(g)["hand_height"] for g in gen]
    try:
        res = SF.oration_scores(gen_h, by_style, ctx.unseen_style)
    except ValueError as err:
        raise UserError(f"cannot score the unseen style: {err}", ctx.processed / "manifest.csv") from None
    rows = [{"style": s, "source": "ground_truth", "hand_height": float(np.mean(v))}
            for s, v in sorted(by_style.items())]
    rows.append({"style": ctx.unseen_style, "source": "generated", "hand_height": res["oration_hand_height"]})
    log.info("unseen style %s: generated hand height %.1f cm, ground truth %.1f, highest training style %s %.1f",
             ctx.unseen_style, res["oration_hand_height"], res["oration_gt_hand_height"],
             res["highest_training_style"], res["highest_training_style_hand_height"])
    res = {k: v for k, v in res.items() if not isinstance(v, str)}  # metrics files hold numbers and booleans
    return res, rows


def per_style_rows(plot_rows: Sequence[Mapping[str, Any]], gen: Sequence[Motion], ctx: Context
                   ) -> list[dict[str, Any]]:
    """Per example style: mean generated statistic beside the mean of the examples' ground truth."""
    table = pd.DataFrame([r for r in plot_rows if not str(r["statistic"]).startswith("param:")])
    out = []
    if not table.empty:
        for (style, stat), g in table.groupby(["style", "statistic"], sort=True):
            out.append({"style": style, "statistic": stat, "generated": float(g["generated"].mean()),
                        "ground_truth": float(g["example"].mean())})
    beats = pd.DataFrame([{"style": g.style or "", "generated": g.meta.get("beat_align", float("nan")),
                           "ground_truth": S.beat_align(ctx.gt_clip(g.take), ctx.onsets(ctx.gt_clip(g.take).wav),
                                                        ctx.ecfg["beat"]) if g.take else float("nan")}
                          for g in gen])
    for style, g in beats.groupby("style", sort=True):
        out.append({"style": style, "statistic": "beat_align", "generated": float(np.nanmean(g["generated"])),
                    "ground_truth": float(np.nanmean(g["ground_truth"]))})
    return out


# ----------------------------------------------------------------------------------------------------------
# One set
# ----------------------------------------------------------------------------------------------------------

def evaluate_set(ctx: Context, name: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """Metrics of one output set; also what the figures and previews need (rows, clips, references)."""
    set_dir = ctx.outputs / name
    manifest = read_output_manifest(set_dir, ctx.gt)
    check_first_pose(manifest, set_dir / "manifest.csv", bool(ctx.ecfg["require_mean_first_pose"]))
    rows = manifest.to_dict("records")
    gen = [generated_motion(ctx.cache, r, ctx.style_of) for r in rows]
    ref_takes = sorted({r["audio_take"] for r in rows if r["audio_take"]})
    if not ref_takes:
        raise UserError("no output's audio is a take of the corpus: nothing to compare with",
                        set_dir / "manifest.csv")
    ref = [ctx.gt_clip(t) for t in ref_takes]
    styles = {r.style for r in ref}
    others = [c for c in ctx.gt_clips() if c.style in styles and c.take not in ref_takes]
    log.info("set %s: %d generated clips against %d ground-truth takes (%d other takes as the reference)",
             name, len(gen), len(ref), len(others))
    metrics = S.set_metrics(gen, ref, ctx.onsets, ctx.mean, ctx.std, ctx.ecfg, _group_key, ctx.gt_clips(), others)
    extra: dict[str, Any] = {"rows": rows, "gen": gen, "ref": ref, "plot_rows": [], "oration_rows": []}
    if name == ctx.ecfg["heldout_set"]:
        shifted, extra["beat_rows"] = heldout_shifted(ctx, gen)
        metrics.update(shifted)
        m, plot_rows = style_following(ctx, rows, gen)
        metrics.update(m)
        extra["plot_rows"] = plot_rows
        extra["style_rows"] = per_style_rows(plot_rows, gen, ctx)
    if name == ctx.ecfg["unseen_set"]:
        m, orows = oration(ctx, gen)
        metrics.update(m)
        extra["oration_rows"] = orows
    return metrics, extra


def heldout_shifted(ctx: Context, gen: Sequence[Motion]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The shifted-onset baseline of the held-out outputs (per audio take), read beside the real-speech one."""
    bcfg, min_shift = ctx.ecfg["beat"], float(ctx.ecfg["real_speech"]["min_shift_s"])
    rows = []
    for g in gen:
        matched, shifted = RS.clip_pair(g.positions, g.names, g.parents, g.dt, ctx.onsets(g.wav), bcfg, min_shift)
        rows.append({"clip": g.take or g.name, "matched": matched, "shifted": shifted})
    s, per_clip = RS.summary(rows)
    return ({"beat_align_shifted": s["beat_align_shifted"], "margin_shifted": s["margin"],
             "wins_shifted": s["wins"]}, per_clip)


def real_speech(ctx: Context) -> tuple[dict[str, Any], dict[str, Any], list[dict[str, Any]]]:
    """Generate for the shipped human recordings and score them; also the voice's distance to them."""
    rcfg = ctx.ecfg["real_speech"]
    folder = Path(str(rcfg["clips_dir"]))
    clips = RS.list_clips(folder)
    examples = RS.style_examples(ctx.gt, list(rcfg["styles"]), str(rcfg["split"]), ctx.processed / "manifest.csv")
    variant = str(ctx.cfg["generate"]["stage"]["sets"][ctx.ecfg["heldout_set"]]["model"])
    gen = Generator(ctx.models / variant / "checkpoint.pt", ctx.cfg["generate"])
    rows, feats = RS.generate_scores(gen, clips, examples, ctx.onsets, rcfg, ctx.ecfg["beat"],
                                     int(ctx.cfg["generate"]["stage"]["style_max_frames"]))
    metrics, per_clip = RS.summary(rows)
    with np.load(ctx.processed / "features" / "stats.npz") as st:
        a_mean, a_std = st["audio_input_mean"].astype(np.float64), st["audio_input_std"].astype(np.float64)
    voice = {"fd_to_human": RS.fd_to_human(RS.corpus_speech_features(ctx.processed / "features"), feats, a_mean,
                                           a_std)}
    log.info("real speech (%d clips x %d styles x %d seeds): matched %.3f, shifted %.3f, margin %+.3f, wins %.0f %%;"
             " voice FD to human %.1f", len(clips), len(examples), int(rcfg["seeds"]), metrics["beat_align"],
             metrics["beat_align_shifted"], metrics["margin"], 100 * metrics["wins"], voice["fd_to_human"])
    return metrics, voice, per_clip


# ----------------------------------------------------------------------------------------------------------
# Figures and previews
# ----------------------------------------------------------------------------------------------------------

def set_figures(name: str, extra: Mapping[str, Any], fig_dir: Path, plot_dir: Path, dpi: int) -> None:
    """Style-following scatter data, per-style bars and the unseen style's hand heights."""
    by_stat: dict[str, list[dict[str, Any]]] = {}
    for r in extra["plot_rows"]:
        by_stat.setdefault(str(r["statistic"]).replace("param:", "param_").replace(".", "_"), []).append(r)
    for stat, rows in by_stat.items():
        F.write_csv(plot_dir / f"{name}_style_following_{stat}.csv",
                    [{"style": r["style"], "example": r["example"], "generated": r["generated"]} for r in rows])
    style_rows = extra.get("style_rows", [])
    if style_rows:
        F.write_csv(plot_dir / f"{name}_per_style.csv", style_rows)
        units = {"hand_height": "cm", "hand_radius": "cm", "hand_spread": "cm", "sway": "cm/s"}
        for stat in sorted({r["statistic"] for r in style_rows}):
            F.style_bars(style_rows, stat, fig_dir / f"{name}_per_style_{stat}.png", units.get(stat, ""), dpi)
    if extra["oration_rows"]:
        rows = extra["oration_rows"]
        F.write_csv(plot_dir / f"{name}_hand_height_by_style.csv", rows)
        gt = {r["style"]: r["hand_height"] for r in rows if r["source"] == "ground_truth"}
        gen = next(r["hand_height"] for r in rows if r["source"] == "generated")
        unseen = next(r["style"] for r in rows if r["source"] == "generated")
        F.hand_height_by_style(gt, unseen, gen, fig_dir / f"{name}_hand_height_by_style.png", dpi)


def training_figures(ctx: Context, fig_dir: Path, dpi: int) -> int:
    """One figure of loss curves per trained variant under paths.models."""
    n = 0
    if not ctx.models.is_dir():
        return 0
    for d in sorted(p for p in ctx.models.iterdir() if p.is_dir()):
        curves = F.model_curves(d)
        if curves:
            F.training_curves(d.name, curves, fig_dir / f"training_{d.name}.png", dpi)
            n += 1
    if n == 0:
        log.warning("no training curves found under %s/*/plots", ctx.models)
    return n


def previews(ctx: Context, name: str, extra: Mapping[str, Any], out_dir: Path, count: int, seconds: float,
             video: Mapping[str, Any], render: Callable[..., Path] | None = None) -> list[Path]:
    """Render `count` clips of a set side by side: ground truth | generated | mismatched ground truth; `video`:
    fps, height, gif_fps, gif_width, gif_seconds (`evaluate.previews.video`)."""
    render = render_clips if render is None else render
    # audio take -> the motion of another take of its style (played with this audio)
    pairs = {d.take: m for m, d in S.mismatched_pairs(ctx.gt_clips(), ctx.gt_clips())}
    done, seen = [], set()
    # Prefer clips styled by another take's example (the zero-shot case) over the audio's own motion.
    order = sorted(extra["gen"], key=lambda m: (m.meta.get("style_take") == m.take, m.take or "",
                                                m.meta.get("seed", 0), m.name))
    for g in order:
        if len(done) >= count:
            break
        if not g.take or g.take in seen:
            continue
        seen.add(g.take)
        gt = ctx.gt_clip(g.take)
        panels, labels = [gt.path, g.path], ["ground truth", "generated"]
        if g.take in pairs:
            panels.append(pairs[g.take].path)
            labels.append("mismatched")
        stem = f"{name}_{g.name}"
        done.append(render(panels, out_dir / f"{stem}.mp4", wav=g.wav, gif=out_dir / f"{stem}.gif", labels=labels,
                           seconds=seconds, fps=float(video["fps"]), height=int(video["height"]),
                           gif_fps=float(video["gif_fps"]), gif_width=int(video["gif_width"]),
                           gif_seconds=None if video["gif_seconds"] is None else float(video["gif_seconds"])))
    return done


# ----------------------------------------------------------------------------------------------------------
# The stage
# ----------------------------------------------------------------------------------------------------------

def run(cfg: Mapping[str, Any], render: Callable[..., Path] | None = None,
        model_figures: Callable[[Context, Path, Path], None] | None = None) -> dict[str, Any]:
    """Compute everything and write it under paths.reports; returns the metrics."""
    check_evaluate_numbers(cfg["evaluate"])  # before anything is read
    ctx = Context(cfg)
    reports = Path(cfg["paths"]["reports"])
    dpi = int(ctx.ecfg["figures"]["dpi"])
    results: dict[str, Any] = {}
    extras: dict[str, Any] = {}
    for name in ctx.ecfg["sets"]:  # every input checked before any long computation
        read_output_manifest(ctx.outputs / name, ctx.gt)
    for name in ctx.ecfg["sets"]:
        results[name], extras[name] = evaluate_set(ctx, name)
    beat_rows = {"synthetic held-out": extras.get(ctx.ecfg["heldout_set"], {}).get("beat_rows", [])}
    if ctx.ecfg["real_speech"]["clips_dir"] is not None:
        results["real_speech"], results["voice"], beat_rows["recorded human speech"] = real_speech(ctx)
    bad = _undefined(results)
    if bad:
        log.warning("undefined metrics (written as null): %s", ", ".join(bad))
    with atomic_dir(reports / "figures") as fig_dir, atomic_dir(reports / "plots") as plot_dir, \
            atomic_dir(reports / "previews") as prev_dir:
        for name in ctx.ecfg["sets"]:
            set_figures(name, extras[name], fig_dir, plot_dir, dpi)
        training_figures(ctx, fig_dir, dpi)
        if any(beat_rows.values()):
            F.matched_vs_shifted(beat_rows, fig_dir / "beat_align_matched_vs_shifted.png", dpi)
            F.write_csv(plot_dir / "beat_align_matched_vs_shifted.csv",
                        [{"set": k, **r} for k, rows in beat_rows.items() for r in rows])
        (model_figures or default_model_figures)(ctx, fig_dir, plot_dir)
        pcfg = ctx.ecfg["previews"]
        for name in ctx.ecfg["sets"]:
            previews(ctx, name, extras[name], prev_dir, int(pcfg.get(name, 0)), float(pcfg["seconds"]), pcfg["video"],
                     render)
        text = json.dumps(to_json_value(results), indent=2, allow_nan=False) + "\n"
        with atomic_path(reports / "metrics.json") as tmp:
            tmp.write_text(text)
    log.info("wrote %s", reports / "metrics.json")
    return results
