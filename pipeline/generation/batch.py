"""CSV batch mode: one generation job per row, in the columns of the authors'
`test__evaluation_example_based.csv` (base_path, audio, style, file_name, temperature, seed, use_gpu,
frames, first_pose, generate); `weights` (for ';'-separated styles) and `samples` may be added.

Paths are relative to `base_path`, itself relative to the CSV's folder (Windows `\\` separators are
accepted), and must stay inside it (checked on the path as written); `file_name` is a plain name inside
`out_dir`. Every row is checked before anything is generated, and all outputs appear together at the end.
"""
from __future__ import annotations

import logging
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path, PureWindowsPath

import pandas as pd
from omegaconf import DictConfig
from tqdm import tqdm

from pipeline.errors import UserError, reason
from pipeline.generation.generator import Generator
from pipeline.config_numbers import number_problem
from pipeline.generation.options import NUMBERS
from pipeline.io import staged_files
from pipeline.limits import check_file

log = logging.getLogger(__name__)

REQUIRED = ("audio", "style", "file_name")
KNOWN = REQUIRED + ("base_path", "temperature", "seed", "use_gpu", "frames", "first_pose", "generate",
                    "weights", "samples")
_TRUE = {"true", "1", "yes", "y", "t"}
_FALSE = {"false", "0", "no", "n", "f"}


@dataclass
class Job:
    """One row of a batch CSV, with paths resolved."""

    row: int                      # 1-based data row (line row + 1 of the file)
    audio: Path
    styles: list[str]             # clip paths, .npy paths or labels
    out_name: str
    temperature: float | None
    seed: int | None
    frames: str | None
    first_pose: str | None
    weights: list[float] | None
    samples: int | None


def _resolve(base: Path, value: str) -> Path:
    """A path cell relative to the base folder; Windows separators are turned into POSIX ones."""
    p = Path(PureWindowsPath(value).as_posix()) if "\\" in value else Path(value)
    return p if p.is_absolute() else base / p


def _inside(base: Path, value: str, what: str, where) -> Path:
    """A file cell resolved inside `base` (the row's base_path folder): a path escaping it is refused, so that
    a CSV from elsewhere cannot make the batch read (and copy beside its outputs) files outside its folder."""
    path = _resolve(base, value)
    rel = os.path.relpath(os.path.normpath(path), os.path.normpath(base))
    if rel == os.pardir or rel.startswith(os.pardir + os.sep) or os.path.isabs(rel):
        raise where(f"{what} {value!r} lies outside its folder {str(base)!r} (base_path); "
                    "put the file there or change base_path")
    return path


def _is_path(value: str) -> bool:
    return value.lower().endswith((".bvh", ".npy")) or "/" in value or "\\" in value


def parse_jobs(csv_path: str | Path) -> list[Job]:
    """Read a batch CSV into jobs (rows with generate=FALSE left out); UserError naming a bad row."""
    csv_path = Path(csv_path)
    if not csv_path.is_file():
        raise UserError("batch CSV not found", csv_path)
    check_file(csv_path, "csv")
    try:
        table = pd.read_csv(csv_path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise UserError(f"cannot read batch CSV ({reason(err)})", csv_path) from None
    table.columns = [c.strip() for c in table.columns]
    missing = [c for c in REQUIRED if c not in table.columns]
    if missing:
        raise UserError(f"batch CSV lacks the column(s) {missing}; it has {list(table.columns)}", csv_path)
    unknown = [c for c in table.columns if c not in KNOWN]
    if unknown:
        log.warning("%s: ignoring unknown column(s) %s", csv_path, unknown)
    jobs: list[Job] = []
    for i, rec in enumerate(table.to_dict("records"), start=1):
        def cell(key: str) -> str:
            return str(rec.get(key, "")).strip()

        def where(msg: str) -> UserError:
            return UserError(f"row {i}: {msg}", csv_path)

        flag = cell("generate").lower()
        if flag and flag not in _TRUE | _FALSE:
            raise where(f"generate must be TRUE or FALSE, got {flag!r}")
        if flag in _FALSE:
            continue
        base = _resolve(csv_path.parent, cell("base_path")) if cell("base_path") else csv_path.parent
        for key in REQUIRED:
            if not cell(key):
                raise where(f"empty {key}")
        try:
            temperature = float(cell("temperature")) if cell("temperature") else None
            seed = int(float(cell("seed"))) if cell("seed") else None
            samples = int(cell("samples")) if cell("samples") else None
            weights = [float(w) for w in cell("weights").replace(";", " ").split()] if cell("weights") else None
        except (ValueError, OverflowError) as err:  # OverflowError: seed "inf"
            raise where(f"bad number ({err})") from None
        for key, value in (("temperature", temperature), ("seed", seed), ("samples", samples)):
            problem = None if value is None else number_problem(key, value, NUMBERS[key], cell(key))
            if problem:
                raise where(problem)
        if weights is not None and not all(math.isfinite(w) for w in weights):
            raise where(f"weights must be finite numbers, got {cell('weights')!r}")
        styles = [s.strip() for s in cell("style").split(";") if s.strip()]
        styles = [str(_inside(base, s, "style", where)) if _is_path(s) else s for s in styles]
        first = cell("first_pose")
        if first and first not in ("mean", "example"):
            first = str(_inside(base, first, "first_pose", where))
        name = cell("file_name")
        if "/" in name or "\\" in name or name in (".", "..") or name.startswith("."):
            raise where(f"file_name {name!r} must be a plain file name (outputs go into out_dir)")
        jobs.append(Job(i, _inside(base, cell("audio"), "audio", where), styles,
                        name if name.endswith(".bvh") else f"{name}.bvh",
                        temperature, seed, cell("frames") or None, first or None, weights, samples))
    names = [j.out_name for j in jobs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError(f"several rows write the same output {dup[0]!r}", csv_path)
    return jobs


def check_inputs(jobs: list[Job], csv_path: str | Path) -> None:
    """UserError for the first row whose audio, style or first-pose file does not exist."""
    for job in jobs:
        files = [("audio", job.audio)] + [("style", Path(s)) for s in job.styles if _is_path(s)]
        if job.first_pose not in (None, "mean", "example"):
            files.append(("first_pose", Path(job.first_pose)))
        for what, path in files:
            if not path.is_file():
                raise UserError(f"row {job.row}: {what} file not found: {path}", csv_path)


def run_batch(g: DictConfig) -> list[Path]:
    """Generate every job of the options' `batch` CSV into their `out_dir` (default: the CSV's folder)."""
    csv_path = Path(g.batch)
    jobs = parse_jobs(csv_path)
    check_inputs(jobs, csv_path)
    out_dir = Path(g.out_dir) if g.out_dir is not None else csv_path.parent
    gen = Generator(None, g)
    written: list[Path] = []
    rows = []
    with staged_files(out_dir, ".generate.") as tmp:
        for job in tqdm(jobs, desc="generate", unit="job", file=sys.stderr):
            try:
                results = gen.generate(job.audio, job.styles, frames=job.frames, weights=job.weights,
                                       temperature=job.temperature, seed=job.seed, samples=job.samples,
                                       first_pose=job.first_pose)
            except UserError as err:
                raise UserError(f"row {job.row}: {err}", csv_path) from None
            paths = gen.write(results, out_dir / job.out_name, job.audio, into=tmp)
            written += paths
            for res, path in zip(results, paths):
                rows.append({"file": path.name, "audio": str(job.audio), "style": ";".join(job.styles),
                             "frames": job.frames or "", "model": str(gen.checkpoint), "seed": res.seed,
                             "temperature": float(g.temperature if job.temperature is None else job.temperature),
                             "first_pose": job.first_pose or str(g.first_pose)})
        pd.DataFrame(rows).to_csv(tmp / "manifest.csv", index=False)
    log.info("wrote %d takes to %s", len(written), out_dir)
    return written
