"""The configuration, ground truth and caches that every part of the evaluation shares."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pipeline.errors import UserError
from pipeline.evaluation import scores as S
from pipeline.evaluation.data import Motion, MotionCache, gt_motion, load_take_parameters, read_gt_table



class Context:
    """Config, ground truth and caches shared by every part of the stage."""

    def __init__(self, cfg: Mapping[str, Any]) -> None:
        self.cfg = cfg
        self.ecfg = cfg["evaluate"]
        paths = cfg["paths"]
        self.processed = Path(paths["processed"])
        self.outputs = Path(paths["outputs"])
        self.models = Path(paths["models"])
        self.fps = float(cfg["data"]["fps"])
        self.unseen_style = str(cfg["data"]["unseen_style"])
        # the take files a data manifest may name: the corpus folder (synthetic or raw) and processed/ (mirrors)
        folders = [cfg["data"]["raw_dir"], paths.get("synthetic"), paths["processed"]]
        self.gt = read_gt_table(self.processed / "manifest.csv", [f for f in folders if f])
        self.style_of = dict(zip(self.gt["take"], self.gt["style"]))
        stats_path = self.processed / "features" / "stats.npz"
        if not stats_path.exists():
            raise UserError("normalisation statistics not found (run the features stage first)", stats_path)
        with np.load(stats_path) as st:
            self.mean, self.std = st["anim_output_mean"].astype(np.float64), st["anim_output_std"].astype(np.float64)
        self.cache = MotionCache(self.fps, cfg["features"])
        self.onsets = S.Onsets(int(cfg["audio"]["sample_rate"]), self.fps, float(self.ecfg["beat"]["onset_hop_s"]))
        self.params = load_take_parameters(Path(cfg["data"]["raw_dir"]) / "style_params.json", self.gt)

    def gt_clip(self, take: str) -> Motion:
        """Ground truth of one corpus take."""
        row = self.gt.loc[self.gt["take"] == take]
        if row.empty:
            raise UserError(f"take {take!r} is not in the data manifest", self.processed / "manifest.csv")
        return gt_motion(self.cache, row.iloc[0].to_dict())

    def gt_clips(self, split: str | None = None) -> list[Motion]:
        """Ground truth of every take (of one split)."""
        rows = self.gt if split is None else self.gt.loc[self.gt["split"] == split]
        return [gt_motion(self.cache, r) for r in rows.to_dict("records")]
