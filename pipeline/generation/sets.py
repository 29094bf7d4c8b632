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
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from pipeline.errors import UserError
from pipeline.generation.generator import Generator
from pipeline.io import atomic_dir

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


def run(set_name: str, cfg: DictConfig) -> pd.DataFrame:
    """Generate one output set; returns its manifest."""
    g = cfg.generate
    st = g.stage
    set_cfg = OmegaConf.to_container(st.sets[set_name], resolve=True)
    processed = Path(cfg.paths.processed)
    manifest_path = processed / "manifest.csv"
    if not manifest_path.is_file():
        raise UserError("manifest not found (run the ingest stage first)", manifest_path)
    manifest = pd.read_csv(manifest_path)
    checkpoint = Path(cfg.paths.models) / str(set_cfg["model"]) / "checkpoint.pt"
    gen = Generator(checkpoint, g)
    jobs = plan(manifest, set_cfg)
    seeds = int(st.seeds)
    out_dir = Path(cfg.paths.outputs) / set_name
    rows = []
    with atomic_dir(out_dir) as tmp:
        for job in tqdm(jobs, desc=f"generate@{set_name}", unit="job", file=sys.stderr):
            audio, style = job["audio"], job["style"]
            start, stop = central_window(int(style["frames"]), int(st.style_max_frames))
            frames = f"{start} {stop}"
            results = gen.generate(audio["wav"], [style["bvh"]], frames=frames, temperature=float(st.temperature),
                                   seed=int(cfg.seed), samples=seeds, first_pose=str(st.first_pose),
                                   weights=[1.0], transitions=[])
            for res in results:
                name = f"{audio['take']}__{job['condition']}__s{res.seed}.bvh"
                gen.write([res], tmp / name, audio["wav"], into=tmp)
                rows.append({"file": name, "take": audio["take"], "label": audio["style"], "audio": audio["wav"],
                             "condition": job["condition"], "style": style["bvh"], "style_take": style["take"],
                             "style_split": style["split"], "style_start": start, "style_stop": stop,
                             "model": set_cfg["model"],
                             "checkpoint": str(checkpoint), "seed": res.seed, "temperature": float(st.temperature),
                             "first_pose": str(st.first_pose)})
        table = pd.DataFrame(rows, columns=MANIFEST_COLUMNS)
        table.to_csv(tmp / "manifest.csv", index=False)
    log.info("generate@%s: %d takes in %s", set_name, len(table), out_dir)
    return table
