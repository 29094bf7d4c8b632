"""The evaluation's output sets (the generate@<set> DVC stages, `pipeline/stages/generate.py`).

- heldout: the `all` model; for every held-out take, its audio with (a) its own motion as the style
  example ("own") and (b) another held-out take of the same style ("other"), `stage.seeds` seeds each.
  Where a style has a single held-out take (ZEGGS has one for most styles) the other example comes from
  `other_fallback` (the training takes): its motion was seen in training, its pairing with this audio not;
  the manifest's `style_split` says which.
- unseen: the `no_oration` model; every held-out take of the unseen style (Speech, the paper's
  Oration) with (a) its own motion and (b) another take of that style: none was seen in training.

Every take starts from the training mean pose (docs/findings.md: starting from the example's own
first frame would hide a decoder that ignores the style). Outputs go to `<paths.outputs>/<set>/`
(BVH + WAV + embedding .npy per take) with `manifest.csv`, written atomically.
"""
from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any, Mapping

import pandas as pd
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from pipeline.errors import UserError
from pipeline.generation.generator import Generator, set_threads
from pipeline.io import atomic_dir
from pipeline.workers import results_in_order, worker_count

log = logging.getLogger(__name__)

# `style` is the style example's BVH (cropped to [style_start, style_stop)); `label` is the audio take's style.
MANIFEST_COLUMNS = ["file", "take", "label", "audio", "condition", "style", "style_take", "style_split", "style_start",
                    "style_stop", "model", "checkpoint", "seed", "temperature", "first_pose"]


def central_window(n_frames: int, max_frames: int) -> tuple[int, int]:
    """The central `max_frames` frames of a take (all of it if shorter)."""
    if n_frames <= max_frames:
        return 0, n_frames
    start = (n_frames - max_frames) // 2
    return start, start + max_frames


def plan(manifest: pd.DataFrame, set_cfg: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The (audio take, style take, condition) jobs of one set, in a stable order."""
    takes = manifest.sort_values("take").reset_index(drop=True)
    audio = takes[takes["split"] == set_cfg["takes"]]
    only = set_cfg.get("only_style")
    if only:
        audio = audio[audio["style"] == only]
    if audio.empty:
        raise UserError(f"no {set_cfg['takes']} takes{f' of style {only}' if only else ''} in the manifest")
    def pool_of(split: str | None) -> pd.DataFrame:
        return takes if split == "any" else takes[takes["split"] == split]

    pool, fallback = pool_of(set_cfg["other_from"]), set_cfg["other_fallback"]
    jobs = []
    for row in audio.to_dict("records"):
        jobs.append({"audio": row, "style": row, "condition": "own"})
        same = pool[(pool["style"] == row["style"]) & (pool["take"] != row["take"])]
        if same.empty and fallback:
            # one held-out take per style (as in ZEGGS): another take of the style from `fallback`
            same = pool_of(fallback)
            same = same[(same["style"] == row["style"]) & (same["take"] != row["take"])]
            log.info("%s: no other %s take of style %s; using a %s take", row["take"], set_cfg["other_from"],
                     row["style"], fallback)
        if same.empty:
            log.warning("%s: no other take of style %s; only its own example is used", row["take"], row["style"])
            continue
        # the next take of the same style after this one (cyclically): deterministic, each used evenly
        later = same[same["take"] > row["take"]]
        other = (later if not later.empty else same).iloc[0].to_dict()
        jobs.append({"audio": row, "style": other, "condition": "other"})
    return jobs


def _job_rows(gen: Generator, job: Mapping[str, Any], st: Mapping[str, Any], seed: int, model: str,
              checkpoint: str, into: Path) -> list[dict[str, Any]]:
    """Generate one job's seeds into `into` (BVH, WAV, embedding per seed); its manifest rows."""
    audio, style = job["audio"], job["style"]
    start, stop = central_window(int(style["frames"]), int(st["style_max_frames"]))
    results = gen.generate(audio["wav"], [style["bvh"]], frames=f"{start} {stop}", temperature=float(st["temperature"]),
                           seed=seed, samples=int(st["seeds"]), first_pose=str(st["first_pose"]), weights=[1.0],
                           transitions=[])
    rows = []
    for res in results:
        name = f"{audio['take']}__{job['condition']}__s{res.seed}.bvh"
        gen.write([res], into / name, audio["wav"], into=into)
        rows.append({"file": name, "take": audio["take"], "label": audio["style"], "audio": audio["wav"],
                     "condition": job["condition"], "style": style["bvh"], "style_take": style["take"],
                     "style_split": style["split"], "style_start": start, "style_stop": stop, "model": model,
                     "checkpoint": checkpoint, "seed": res.seed, "temperature": float(st["temperature"]),
                     "first_pose": str(st["first_pose"])})
    return rows


_WORKER: dict[str, Any] = {}


def _worker_init(checkpoint: str, options: dict[str, Any], threads: int) -> None:
    # Only the arguments are kept: a Generator failing here would break the pool, and every job would report
    # that instead of the error; built in the first job, its error reaches the parent as that job's exception.
    set_threads(threads)
    _WORKER.update(checkpoint=checkpoint, options=options)


def _worker_job(args: tuple[Mapping[str, Any], Mapping[str, Any], int, str, str]) -> list[dict[str, Any]]:
    if "gen" not in _WORKER:
        _WORKER["gen"] = Generator(_WORKER["checkpoint"], _WORKER["options"])
    job, st, seed, model, into = args
    return _job_rows(_WORKER["gen"], job, st, seed, model, _WORKER["checkpoint"], Path(into))


def run(set_name: str, cfg: DictConfig) -> pd.DataFrame:
    """Generate one output set; returns its manifest.

    With `stage.workers` > 1 the jobs run in that many processes, the cores split between them. Each job is
    seeded on its own and each take's per-frame loop runs on one thread either way (a job's seeds side by side
    in `generate.streams` threads where a process has several); only the batched products (speech
    encoding, decoding the poses) split across fewer threads, which moves some values by the last printed
    digit of the BVH (4e-5 at most on the default run). The same settings on the same machine give the same
    files.
    """
    g = cfg.generate
    st = OmegaConf.to_container(g.stage, resolve=True)
    set_cfg = st["sets"][set_name]
    processed = Path(cfg.paths.processed)
    manifest_path = processed / "manifest.csv"
    if not manifest_path.is_file():
        raise UserError("manifest not found (run the ingest stage first)", manifest_path)
    manifest = pd.read_csv(manifest_path)
    checkpoint = Path(cfg.paths.models) / str(set_cfg["model"]) / "checkpoint.pt"
    gen = Generator(checkpoint, g)  # here too: a bad checkpoint or option is reported before any work
    jobs = plan(manifest, set_cfg)
    workers = worker_count(st.get("workers", 1), "generate.stage.workers", len(jobs))
    out_dir = Path(cfg.paths.outputs) / set_name
    rows: list[dict[str, Any]] = []
    with atomic_dir(out_dir) as tmp:
        # closed on an error too, so that the error starts a line of its own
        with tqdm(total=len(jobs), desc=f"generate@{set_name}", unit="job", file=sys.stderr) as bar:
            if workers == 1:
                for job in jobs:
                    rows += _job_rows(gen, job, st, int(cfg.seed), str(set_cfg["model"]), str(checkpoint), tmp)
                    bar.update()
            else:
                options = OmegaConf.to_container(g)
                threads = max(1, torch.get_num_threads() // workers)
                tasks = [(job, st, int(cfg.seed), str(set_cfg["model"]), str(tmp)) for job in jobs]
                with results_in_order(_worker_job, tasks, workers, "generate.stage.workers", _worker_init,
                                      (str(checkpoint), options, threads)) as parts:
                    for part in parts:  # in job order
                        rows += part
                        bar.update()
        table = pd.DataFrame(rows, columns=MANIFEST_COLUMNS)
        table.to_csv(tmp / "manifest.csv", index=False)
    log.info("generate@%s: %d takes in %s", set_name, len(table), out_dir)
    return table
