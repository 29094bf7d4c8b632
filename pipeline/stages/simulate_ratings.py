"""The `simulate_ratings` stage: the simulated MUSHRA study, `paths.ratings`/simulated.csv.

    python -m pipeline.stages.simulate_ratings [override ...]
"""
from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from analysis.simulate import simulate, target_gaps
from pipeline.cli import entry_point
from pipeline.config import plain, stage_config
from pipeline.io import atomic_path

log = logging.getLogger(__name__)

PARAMS = ["stats.simulate", "paths.ratings"]


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Simulate the study of `stats.simulate` (`analysis.simulate`) and write its ratings."""
    cfg = plain(stage_config(sys.argv[1:] if argv is None else argv, PARAMS))
    scfg = cfg["stats"]["simulate"]
    ratings = simulate(scfg)
    gaps = target_gaps(ratings, scfg)
    worst = float(np.max(np.abs(np.r_[gaps["mean"] - gaps["target_mean"], gaps["std"] - gaps["target_sd"]])))
    log.info("%d ratings from %d participants; largest gap to the targets %.2f points", len(ratings),
             ratings.groupby(["study", "dataset"])["participant"].nunique().sum(), worst)
    with atomic_path(Path(cfg["paths"]["ratings"]) / "simulated.csv") as tmp:
        ratings.to_csv(tmp, index=False, lineterminator="\n")


if __name__ == "__main__":
    main()
