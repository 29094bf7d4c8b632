"""Writing the analysis's tables and figures: all of them or none (a scratch folder, then renames)."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from analysis.errors import write_error
from analysis.plots import boxplot, interaction
from analysis.report import Results

FLOAT = "%.17g"


def write_results(results: Results, runs: list, out: Path) -> list[str]:
    """Write every table and figure into a scratch folder, then move the files into `out`."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".analysis.", dir=out))
    except OSError as err:
        raise (write_error(err, out) or err) from None
    try:
        tables = {"descriptives.csv": results.descriptives, "normality.csv": results.normality,
                  "anova.csv": results.anova, "posthoc.csv": results.posthoc, "selection.csv": results.selection,
                  "excluded.csv": results.excluded, "table.csv": results.table}
        for name, df in tables.items():
            df.to_csv(tmp / name, index=False, float_format=FLOAT, lineterminator="\n")
        (tmp / "table.md").write_text(results.table_md)
        boxplot(runs, tmp / "boxplot.png")
        names = list(tables) + ["table.md", "boxplot.png"]
        if interaction(runs, tmp / "interaction.png"):
            names.append("interaction.png")
        for name in names:
            os.replace(tmp / name, out / name)
        return names
    except (OSError, RuntimeError) as err:
        user = write_error(err, out)  # a full disk or a read-only folder: one line naming it
        if user is None:
            raise
        raise user from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
