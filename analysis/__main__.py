"""CLI: `python -m analysis RATINGS.csv --out DIR [--params params.yaml] [options]`: every output of the
user-study analysis (descriptives, normality, rm-ANOVA and ART, post-hoc contrasts, Table 2, figures)."""
from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Sequence

from analysis.errors import UserError, entry_point, staged_files
from analysis.options import ADJUSTS, CORRECTIONS, INCOMPLETE, load_params_section, options_from_mapping
from analysis.plots import boxplot, interaction
from analysis.ratings import load_runs
from analysis.report import Results, analyse

log = logging.getLogger("analysis")
FLOAT = "%.17g"


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """Command-line options; each analysis option overrides the params file's `stats.analysis` value."""
    ap = argparse.ArgumentParser(prog="python -m analysis", description=__doc__)
    ap.add_argument("ratings", help="long-format CSV: study, dataset, participant, page, system, style, rating")
    ap.add_argument("--out", required=True, help="output folder (created)")
    ap.add_argument("--params", help="params.yaml whose stats.analysis section sets the options")
    ap.add_argument("--correction", choices=CORRECTIONS, help="Greenhouse-Geisser correction")
    ap.add_argument("--adjust", choices=ADJUSTS, help="p adjustment of pairwise contrasts")
    ap.add_argument("--incomplete", choices=INCOMPLETE, help="participants with an empty cell")
    ap.add_argument("--normality-alpha", type=float)
    ap.add_argument("--sphericity-alpha", type=float)
    return ap.parse_args(argv)


def write_results(results: Results, runs: list, out: Path) -> list[str]:
    """Write every table and figure into a scratch folder, then move the files into `out`."""
    tables = {"descriptives.csv": results.descriptives, "normality.csv": results.normality,
              "anova.csv": results.anova, "posthoc.csv": results.posthoc, "selection.csv": results.selection,
              "excluded.csv": results.excluded, "table.csv": results.table}
    with staged_files(out, ".analysis.") as tmp:
        for name, df in tables.items():
            df.to_csv(tmp / name, index=False, float_format=FLOAT, lineterminator="\n")
        (tmp / "table.md").write_text(results.table_md)
        boxplot(runs, tmp / "boxplot.png")
        names = list(tables) + ["table.md", "boxplot.png"]
        if interaction(runs, tmp / "interaction.png"):
            names.append("interaction.png")
    return names


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Analyse a ratings file; nothing is written unless the whole analysis succeeds."""
    args = parse_args(argv)
    cfg = load_params_section(args.params, "stats.analysis") if args.params else None
    options = options_from_mapping(cfg, sphericity_correction=args.correction, p_adjust=args.adjust,
                                   incomplete=args.incomplete, normality_alpha=args.normality_alpha,
                                   sphericity_alpha=args.sphericity_alpha)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError("--out exists and is not a folder", out)
    runs = load_runs(args.ratings, options)
    results = analyse(runs, options)
    names = write_results(results, runs, out)
    log.info("wrote %s to %s", ", ".join(names), out)


if __name__ == "__main__":
    main()
