"""Writing the analysis's tables and figures: all of them or none (a scratch folder, then renames)."""
from __future__ import annotations

from pathlib import Path

from analysis.errors import staged_files
from analysis.plots import boxplot, interaction
from analysis.report import Results

FLOAT = "%.17g"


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
