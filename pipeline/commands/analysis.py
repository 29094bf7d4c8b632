"""Analyse a user study's ratings: descriptives, normality, rm-ANOVA and ART, post-hoc contrasts, Table 2,
figures (the paper's section "User study").

    python -m pipeline.commands.analysis ratings=RATINGS.csv out=DIR [analysis.p_adjust=holm ...]

`ratings` is a long-format CSV (study, dataset, participant, page, system, style, rating). The options are
conf/stats/paper.yaml's `analysis` (`stats=NAME` picks conf/stats/NAME.yaml); nothing is written unless the
whole analysis succeeds.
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
from pipeline.config import CONF_DIR, compose, plain, take_args
from pipeline.errors import UserError

log = logging.getLogger(__name__)


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Analyse `ratings=` into `out=`."""
    own, rest = take_args(sys.argv[1:] if argv is None else argv, ["ratings", "out", "stats"])
    if not isinstance(own.get("ratings"), str) or not isinstance(own.get("out"), str):
        raise UserError("give the ratings and the output folder: ratings=RATINGS.csv out=DIR")
    cfg = plain(compose(rest, config_name=str(own.get("stats", "paper")), config_dir=CONF_DIR / "stats"))
    options = options_from_mapping(cfg["analysis"])
    out = Path(own["out"])
    if out.exists() and not out.is_dir():
        raise UserError("out exists and is not a folder", out)
    runs = load_runs(own["ratings"], options)
    names = write_results(analyse(runs, options), runs, out)
    log.info("wrote %s to %s", ", ".join(names), out)


if __name__ == "__main__":
    main()
