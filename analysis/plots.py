"""Figures of the user study: box plots of participant mean ratings per system, style-study interaction."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis.ratings import Run


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def boxplot(runs: list[Run], path: Path) -> None:
    """One panel per study x dataset (rows: datasets, columns: studies): participant means by system."""
    plt = _pyplot()
    datasets = list(dict.fromkeys(r.dataset for r in runs))
    studies = list(dict.fromkeys(r.study for r in runs))
    fig, axes = plt.subplots(len(datasets), len(studies), figsize=(3.2 * len(studies), 2.8 * len(datasets)),
                             squeeze=False, sharey=True)
    for ax in axes.ravel():
        ax.set_visible(False)
    for run in runs:
        ax = axes[datasets.index(run.dataset), studies.index(run.study)]
        ax.set_visible(True)
        per_participant = run.cells.mean(axis=2)
        ax.boxplot([per_participant[:, k] for k in range(len(run.systems))], showmeans=True)
        ax.set_xticks(np.arange(1, len(run.systems) + 1), run.systems)
        ax.set_title(f"{run.study} ({run.dataset})", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("mean rating per participant")
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)


def interaction(runs: list[Run], path: Path) -> bool:
    """Mean rating per style and system (95% CI over participants) for each two-factor run; False if none."""
    from scipy import stats

    two = [r for r in runs if r.two_factor]
    if not two:
        return False
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(two), figsize=(5.0 * len(two), 3.4), squeeze=False, sharey=True)
    for ax, run in zip(axes[0], two):
        n = run.cells.shape[0]
        x = np.arange(len(run.styles))
        half = stats.t.ppf(0.975, n - 1) * run.cells.std(axis=0, ddof=1) / np.sqrt(n)
        for k, sys in enumerate(run.systems):
            ax.errorbar(x + 0.06 * (k - len(run.systems) / 2), run.cells[:, k, :].mean(axis=0), yerr=half[k],
                        marker="o", capsize=2, label=sys)
        ax.set_xticks(x, run.styles)
        ax.set_title(f"{run.study} ({run.dataset})", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].set_ylabel("mean rating")
    axes[0, -1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)
    return True
