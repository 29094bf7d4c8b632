"""Figures of the `evaluate` stage as PNG (matplotlib, Agg), each from plain arrays, plus their plot data as CSV
for `dvc plots`."""
from __future__ import annotations

import csv
import logging
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

log = logging.getLogger(__name__)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colours(labels: Sequence[str]) -> dict[str, Any]:
    """One colour per label, in sorted label order (stable across runs and figures)."""
    plt = _pyplot()
    uniq = sorted(set(labels))
    cmap = plt.get_cmap("tab20", max(len(uniq), 1))
    return {u: cmap(i) for i, u in enumerate(uniq)}


def _save(fig: Any, path: Path, dpi: int) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    _pyplot().close(fig)
    return path


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Rows of dicts as CSV (columns in the first row's order)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else [])
        w.writeheader()
        w.writerows(rows)
    return path


def pca_scatter(coords: np.ndarray, labels: Sequence[str], explained: Sequence[float], path: Path,
                dpi: int = 110, highlight: str | None = None) -> Path:
    """The paper's Fig. PCA: style embeddings on the first two principal components, coloured by style."""
    plt = _pyplot()
    colours = _colours(labels)
    fig, ax = plt.subplots(figsize=(7.5, 6))
    labels = np.asarray(labels)
    for style, c in colours.items():
        sel = labels == style
        ax.scatter(coords[sel, 0], coords[sel, 1], s=14, color=c, label=style, alpha=0.85,
                   edgecolors="k" if style == highlight else "none", linewidths=0.6)
    ax.set_xlabel(f"PC1 ({100 * explained[0]:.0f} % of variance)")
    ax.set_ylabel(f"PC2 ({100 * explained[1]:.0f} % of variance)")
    ax.set_title("Style embeddings of non-overlapping clips")
    ax.legend(fontsize=7, ncol=2, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    return _save(fig, path, dpi)


def distributions(samples: Mapping[str, np.ndarray], xlabel: str, title: str, path: Path, bins: int = 40,
                  dpi: int = 110) -> Path:
    """Overlaid density histograms on shared bins (e.g. root speed of a clip moved along PC1)."""
    plt = _pyplot()
    allv = np.concatenate([np.ravel(v) for v in samples.values()])
    edges = np.linspace(np.min(allv), np.max(allv) + 1e-9, bins + 1)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for label, v in samples.items():
        ax.hist(np.ravel(v), bins=edges, density=True, histtype="step", linewidth=1.8, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("density")
    ax.set_title(title)
    ax.legend(frameon=False)
    return _save(fig, path, dpi)


def hand_trajectories(tracks: Mapping[str, np.ndarray], title: str, path: Path, dpi: int = 110) -> Path:
    """Wrist trajectories relative to the hips in a frontal view: per label an array (F, 2, 3) of both wrists."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(tracks), figsize=(3.6 * len(tracks), 4.2), squeeze=False)
    pts = np.concatenate([t[..., :2].reshape(-1, 2) for t in tracks.values()] + [np.zeros((1, 2))])
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
    half = 0.55 * max(np.ptp(pts, axis=0).max(), 1.0)
    for ax, (label, t) in zip(axes[0], tracks.items()):
        # x as seen from the front: the character's left hand (red) appears on the viewer's right
        for k, colour in ((0, (0.80, 0.29, 0.33)), (1, (0.18, 0.49, 0.67))):
            ax.plot(t[:, k, 0], t[:, k, 1], color=colour, linewidth=0.8, alpha=0.9)
        ax.plot([0], [0], "k+", markersize=10)
        ax.set_title(label, fontsize=9)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_aspect("equal")
        ax.set_xlabel("lateral (cm)")
    axes[0][0].set_ylabel("height above the hips (cm)")
    fig.suptitle(title)
    return _save(fig, path, dpi)


def training_curves(variant: str, curves: Mapping[str, tuple[np.ndarray, np.ndarray]], path: Path,
                    dpi: int = 110) -> Path:
    """Every loss term over iterations, one panel per term (log scale for positive curves spanning a decade)."""
    plt = _pyplot()
    n = len(curves)
    cols = min(4, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.6 * rows), squeeze=False)
    for ax, (term, (x, y)) in zip(axes.ravel(), curves.items()):
        ax.plot(x, y, linewidth=1.0)
        y = np.asarray(y, dtype=np.float64)
        if np.all(y > 0) and y.max() > 10 * y.min():  # log scale only where a curve spans a decade
            ax.set_yscale("log")
        ax.set_title(term, fontsize=9)
        ax.set_xlabel("iteration", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.suptitle(f"Training losses: {variant}")
    fig.tight_layout()
    return _save(fig, path, dpi)


def style_bars(rows: Sequence[Mapping[str, Any]], statistic: str, path: Path, unit: str = "",
               dpi: int = 110) -> Path:
    """Per style, a statistic of the generated clips beside the style examples' ground truth."""
    plt = _pyplot()
    rows = [r for r in rows if r["statistic"] == statistic]
    styles = [r["style"] for r in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(rows) + 2), 3.8))
    ax.bar(x - 0.2, [r["ground_truth"] for r in rows], 0.4, label="ground truth (example)", color="0.6")
    ax.bar(x + 0.2, [r["generated"] for r in rows], 0.4, label="generated", color=(0.18, 0.49, 0.67))
    ax.set_xticks(x, styles, rotation=60, ha="right", fontsize=8)
    ax.set_ylabel(f"{statistic}{f' ({unit})' if unit else ''}")
    ax.set_title(f"{statistic} per style")
    ax.legend(frameon=False, fontsize=8)
    return _save(fig, path, dpi)


def hand_height_by_style(gt: Mapping[str, float], unseen: str, generated: float, path: Path,
                         dpi: int = 110) -> Path:
    """Ground-truth mean hand height of every style, the unseen one marked, beside its generated value."""
    plt = _pyplot()
    items = sorted(gt.items(), key=lambda kv: kv[1])
    labels = [k if k != unseen else f"{k}\n(ground truth)" for k, _ in items] + [f"{unseen}\n(generated)"]
    values = [v for _, v in items] + [generated]
    colours = ["0.6" if k != unseen else (0.55, 0.35, 0.7) for k, _ in items] + [(0.18, 0.49, 0.67)]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(values) + 2), 3.8))
    ax.bar(np.arange(len(values)), values, color=colours)
    top = max(v for k, v in items if k != unseen)
    ax.axhline(top, color="k", linewidth=0.8, linestyle="--", label="highest training style")
    ax.set_xticks(np.arange(len(values)), labels, rotation=60, ha="right", fontsize=8)
    lo = min(values)
    ax.set_ylim(lo - 0.15 * (max(values) - lo + 1e-9), None)
    ax.set_ylabel("mean hand height (cm)")
    ax.set_title(f"Unseen style {unseen}: hand height")
    ax.legend(frameon=False, fontsize=8)
    return _save(fig, path, dpi)


def read_curves(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Loss curves from a DVC plots file (CSV/TSV with a step column, or JSON list of records / dvclive TSV)."""
    import json

    import pandas as pd

    suffix = path.suffix.lower()
    if suffix == ".json":
        doc = json.loads(path.read_text())
        if isinstance(doc, Mapping):
            # {"loss": [{"step": .., "value": ..}, ...]} or {"train": [records]}
            frames = []
            for key, recs in doc.items():
                if isinstance(recs, list) and recs and isinstance(recs[0], Mapping):
                    frames.append(pd.DataFrame(recs).add_prefix("" if len(doc) == 1 else f"{key}/"))
            table = pd.concat(frames, axis=1) if frames else pd.DataFrame()
        else:
            table = pd.DataFrame(doc)
    elif suffix in (".csv", ".tsv"):
        table = pd.read_csv(path, sep="\t" if suffix == ".tsv" else ",")
    else:
        return {}
    table = table.apply(pd.to_numeric, errors="coerce").dropna(axis=1, how="all")
    if table.empty:
        return {}
    step_col = next((c for c in table.columns if str(c).split("/")[-1].lower() in
                     ("step", "iteration", "iter", "it", "iterations")), None)
    x = table[step_col].to_numpy() if step_col is not None else np.arange(len(table))
    out = {}
    for col in table.columns:
        base = str(col).split("/")[-1].lower()
        # schedules and bookkeeping, not loss terms
        if col == step_col or base in ("step", "iteration", "timestamp", "time", "lr") or base.endswith("_weight"):
            continue
        y = table[col].to_numpy(dtype=np.float64)
        keep = np.isfinite(y)
        if keep.sum() >= 2:
            name = str(col) if len(col) else path.stem
            out[name if name != "value" else path.stem] = (x[keep], y[keep])
    return out


def model_curves(model_dir: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """All loss curves of one trained variant from the plot files under models/<variant>/plots/."""
    plots = model_dir / "plots"
    if not plots.is_dir():
        return {}
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for f in sorted(plots.rglob("*")):
        if f.is_file():
            for term, curve in read_curves(f).items():
                out[term if term not in out else f"{f.stem}/{term}"] = curve
    return out


def matched_vs_shifted(sets: Mapping[str, Sequence[Mapping[str, Any]]], path: Path, dpi: int = 110) -> Path:
    """Per clip: beat alignment with its own onsets (y) against the same onsets shifted in time (x), per set;
    above the diagonal the motion's timing follows this audio."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 5.2))
    vals = [v for rows in sets.values() for r in rows for v in (r["matched"], r["shifted"])]
    lo, hi = (min(vals), max(vals)) if vals else (0.0, 1.0)
    pad = 0.05 * max(hi - lo, 0.1)
    ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color="0.6", linewidth=1.0, linestyle="--")
    for (label, rows), marker in zip(sets.items(), "os^D"):
        if not rows:
            continue
        x = np.array([r["shifted"] for r in rows])
        y = np.array([r["matched"] for r in rows])
        ax.scatter(x, y, s=24, marker=marker, alpha=0.85,
                   label=f"{label} ({len(rows)} clips, margin {np.mean(y - x):+.3f}, wins {np.mean(y > x):.0%})")
    ax.set_xlim(lo - pad, hi + pad)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("beat alignment, onsets shifted in time")
    ax.set_ylabel("beat alignment, the clip's own onsets")
    ax.set_title("Speech sync per clip")
    ax.legend(fontsize=7, frameon=False, loc="upper left")
    return _save(fig, path, dpi)
