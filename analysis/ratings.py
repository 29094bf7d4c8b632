"""Load and validate a long-format ratings CSV; split it into study x dataset runs of participant cell means."""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from analysis.errors import UserError, reason
from pipeline.limits import check_file
from analysis.options import Options

log = logging.getLogger(__name__)

COLUMNS = ("study", "dataset", "participant", "page", "system", "style", "rating")
CELL_KEY = ("participant", "page", "system", "style")
# Beyond this a "rating" is a typo or a corrupt cell: its sums of squares (1e308 squared) overflow to inf.
MAX_ABS_RATING = 1e9


@dataclass
class Run:
    """One study on one dataset: its validated ratings and the participant x cell means the ANOVAs use."""

    study: str
    dataset: str
    ratings: pd.DataFrame            # every rating of the run (descriptives): participant, page, system, style, rating
    systems: list[str]               # level order
    styles: list[str]                # level order; [""] for a one-factor study
    participants: list[str]          # complete participants (the repeated-measures tests), order of appearance
    cells: np.ndarray                # (participants, systems, styles) mean over pages, complete cases only
    excluded: list[tuple[str, str]] = field(default_factory=list)  # (participant, missing cells)

    @property
    def two_factor(self) -> bool:
        """True when the study has the second within factor `style`."""
        return self.styles != [""]

    @property
    def factors(self) -> list[str]:
        """Names of the within factors, in model order."""
        return ["system", "style"] if self.two_factor else ["system"]


def level_order(values: Sequence[str], canonical: Sequence[str]) -> list[str]:
    """Levels in canonical order when every label is a canonical one, else in order of first appearance."""
    seen = list(dict.fromkeys(values))
    if set(seen) <= set(canonical):
        return [c for c in canonical if c in set(seen)]
    return seen


def read_ratings(path: str | Path) -> pd.DataFrame:
    """Read and validate the CSV; returns the required columns, `rating` as float, plus a `line` column."""
    path = Path(path)
    if path.exists():
        check_file(path, "csv")
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False, na_filter=False, skipinitialspace=True)
    except FileNotFoundError:
        raise UserError("no such file", path) from None
    except pd.errors.EmptyDataError:
        raise UserError("the file is empty", path) from None
    except (pd.errors.ParserError, UnicodeDecodeError, OSError) as err:
        raise UserError(f"not a readable CSV ({reason(err)})", path) from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise UserError(f"missing column(s): {', '.join(missing)}", path)
    if len(df) == 0:
        raise UserError("no ratings (header only)", path)
    df = df[list(COLUMNS)].apply(lambda col: col.str.strip())
    df["line"] = np.arange(len(df)) + 2
    rating = pd.to_numeric(df["rating"], errors="coerce")
    bad = rating.isna() | ~np.isfinite(rating.to_numpy(dtype=float))
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise UserError(f"line {df['line'].iat[i]}: rating {df['rating'].iat[i]!r} is not a finite number", path)
    huge = np.abs(rating.to_numpy(dtype=float)) > MAX_ABS_RATING
    if huge.any():
        i = int(np.flatnonzero(huge)[0])
        raise UserError(f"line {df['line'].iat[i]}: rating {df['rating'].iat[i]!r} is beyond +-{MAX_ABS_RATING:g} "
                        "(no rating scale reaches it)", path)
    df["rating"] = rating.astype(float)
    for col in ("study", "dataset", "participant", "page", "system"):
        empty = df[col] == ""
        if empty.any():
            raise UserError(f"line {df.loc[empty, 'line'].iat[0]}: empty {col}", path)
    return df


def _validate_run(df: pd.DataFrame, study: str, dataset: str, path: Path) -> None:
    filled = df["style"] != ""
    if filled.any() and not filled.all():
        line = df.loc[~filled if filled.sum() > len(df) / 2 else filled, "line"].iat[0]
        raise UserError(f"line {line}: study {study!r} on {dataset!r} has `style` filled on some rows and "
                        "empty on others (a study is two-factor exactly when style is filled)", path)
    dup = df.duplicated(list(CELL_KEY), keep="first")
    if dup.any():
        row = df[dup].iloc[0]
        raise UserError(f"line {row['line']}: duplicate rating for participant {row['participant']!r}, page "
                        f"{row['page']!r}, system {row['system']!r}, style {row['style']!r} "
                        f"in study {study!r} on {dataset!r}", path)


def build_run(df: pd.DataFrame, study: str, dataset: str, options: Options, path: Path) -> Run:
    """Validate one run, average pages per participant x cell and handle participants missing a cell
    (kept in `ratings`, left out of `cells`: the repeated-measures tests need complete cases)."""
    _validate_run(df, study, dataset, path)
    systems = level_order(df["system"].tolist(), options.system_order)
    styles = level_order(df["style"].tolist(), options.style_order)
    where = f"study {study!r} on {dataset!r}"
    if len(systems) < 2:
        raise UserError(f"{where} has a single system ({systems[0]!r}); nothing to compare", path)
    if styles != [""] and len(styles) < 2:
        raise UserError(f"{where} has a single style ({styles[0]!r}); leave style empty for one factor", path)
    people = list(dict.fromkeys(df["participant"]))
    pi = pd.Index(people).get_indexer(df["participant"])
    si = pd.Index(systems).get_indexer(df["system"])
    ti = pd.Index(styles).get_indexer(df["style"])
    shape = (len(people), len(systems), len(styles))
    sums = np.zeros(shape)
    counts = np.zeros(shape)
    np.add.at(sums, (pi, si, ti), df["rating"].to_numpy())
    np.add.at(counts, (pi, si, ti), 1.0)
    complete = (counts > 0).all(axis=(1, 2))
    excluded = []
    for p in np.flatnonzero(~complete):
        miss = [",".join(x for x in (systems[s], styles[t]) if x) for s, t in zip(*np.nonzero(counts[p] == 0))]
        if options.incomplete == "error":
            raise UserError(f"participant {people[p]!r} in {where} has no rating for cell(s) {'; '.join(miss)}",
                            path)
        excluded.append((people[p], "; ".join(miss)))
    if excluded:
        log.warning("%s: excluded %d participant(s) with an empty cell (listwise): %s", where, len(excluded),
                    ", ".join(p for p, _ in excluded))
    kept = [people[p] for p in np.flatnonzero(complete)]
    # two participants leave one residual df: with a factor of three or more levels the contrasts' covariance
    # is singular and Mauchly's test and the Greenhouse-Geisser epsilon do not exist (pingouin divides by 0)
    need = 3 if max(len(systems), len(styles)) > 2 else 2
    if len(kept) < need:
        raise UserError(f"{where} has {len(kept)} participant(s) with every cell rated; at least {need} are needed"
                        + (" with a factor of more than two levels" if need == 3 else ""), path)
    cells = sums[complete] / counts[complete]
    # descriptives are over single ratings: a participant who missed a cell still counts everywhere else
    ratings = df[["participant", "page", "system", "style", "rating"]]
    return Run(study, dataset, ratings.reset_index(drop=True), systems, styles, kept, cells, excluded)


def load_runs(path: str | Path, options: Options) -> list[Run]:
    """All study x dataset runs of a ratings file, in order of first appearance."""
    path = Path(path)
    df = read_ratings(path)
    runs = []
    for (study, dataset), part in df.groupby(["study", "dataset"], sort=False):
        runs.append(build_run(part, str(study), str(dataset), options, path))
    return runs
