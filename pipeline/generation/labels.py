"""Build the style-label table of a trained model (the `labels` stage, `pipeline/stages/labels.py`).

ZeroEGGS v1 has no label input; "style by label" here means the mean style posterior of that
label's training clips (encoded in windows of `generate.label_window` frames), saved beside the
checkpoint as `style_labels.npz`. The same file holds every window's embedding, the default bank
for PCA control.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import UserError
from pipeline.generation.checkpoint import load_checkpoint
from pipeline.generation.style import LABELS_FILE, LabelTable, build_label_table

log = logging.getLogger(__name__)


def build(checkpoint: str | Path, features_dir: str | Path, window: int, out: str | Path | None = None) -> LabelTable:
    """Encode the training clips of `features_dir` with the model of `checkpoint`; write the table."""
    loaded = load_checkpoint(checkpoint)
    features_dir = Path(features_dir)
    clips_path = features_dir / "clips.csv"
    if not clips_path.is_file():
        raise UserError("clips.csv not found (run the features stage first)", clips_path)
    clips = pd.read_csv(clips_path)
    anim = np.load(features_dir / "anim.npy", mmap_mode="r")
    table = build_label_table(loaded.model, anim, clips, int(window))
    out = Path(out) if out is not None else loaded.path.parent / LABELS_FILE
    table.save(out)
    log.info("wrote %d labels from %d windows to %s", len(table.labels), len(table.bank_mu), out)
    return table
