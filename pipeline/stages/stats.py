"""The `stats` stage: the user-study analysis of the simulated ratings (descriptives, normality, rm-ANOVA and
ART, post-hoc contrasts, Table 2, figures), `paths.reports`/stats/.

    python -m pipeline.stages.stats [override ...]
"""
from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Sequence

from analysis.options import options_from_mapping
from analysis.ratings import load_runs
from analysis.report import analyse
from analysis.write import write_results
from pipeline.cli import entry_point
from pipeline.config import plain, stage_config

log = logging.getLogger(__name__)

PARAMS = ["stats.analysis", "paths.ratings", "paths.reports"]


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Analyse `paths.ratings`/simulated.csv with the options of `stats.analysis`."""
    cfg = plain(stage_config(sys.argv[1:] if argv is None else argv, PARAMS))
    options = options_from_mapping(cfg["stats"]["analysis"])
    runs = load_runs(Path(cfg["paths"]["ratings"]) / "simulated.csv", options)
    out = Path(cfg["paths"]["reports"]) / "stats"
    names = write_results(analyse(runs, options), runs, out)
    log.info("wrote %s to %s", ", ".join(names), out)


if __name__ == "__main__":
    main()
