"""The authors' v1 train/held-out split of the ZEGGS takes, and the table of what each model used.

The release's info.csv marks every `Speech` (Oration) take `validation=TRUE`, but the authors' v1 model was
trained on two of them: its statistics file lists the frame ranges it trained on (`ranges_train`) and held
out (`ranges_valid`), each with a style label. `derive_v1_split` reads which take each range is, once; its
result is kept as data in conf/data/zeggs.yaml (`heldout_takes`) and a test checks the two agree.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from pipeline.errors import UserError

TAKES_COLUMNS = ["take", "style", "split"]
# Each info.csv row gives this many ranges, one per speed ratio of the authors' data pipeline (0.9 and 1.0).
_SPEEDS = 2
# A 1.0-speed range is the acted part of the take: its length in frames matches info.csv's acting times.
_LENGTH_TOL_FRAMES = 2


def timecode_frames(code: str, fps: int) -> int:
    """Frames of an `HH:MM:SS:FF` timecode (FF counts frames at `fps`)."""
    hh, mm, ss, ff = (int(x) for x in str(code).split(":"))
    return ((hh * 60 + mm) * 60 + ss) * fps + ff


def derive_v1_split(stats_npz: str | Path, definition_json: str | Path, info_csv: str | Path,
                    fps: int) -> dict[str, str]:
    """take (`NNN_Style_K`) -> `train` | `validation` in the authors' v1 statistics.

    The ranges of both sets, sorted by start frame, are two per info.csv row (mirrored rows included) in the
    file's order; each pair's style label and 1.0-speed length are checked against the row.
    """
    stats = np.load(stats_npz)
    labels = json.loads(Path(definition_json).read_text())["label_names"]
    info = pd.read_csv(info_csv, dtype=str, keep_default_na=False)
    ranges = np.concatenate([stats["ranges_train"], stats["ranges_valid"]])
    styles = np.concatenate([stats["ranges_train_labels"], stats["ranges_valid_labels"]])
    split = np.array(["train"] * len(stats["ranges_train"]) + ["validation"] * len(stats["ranges_valid"]))
    order = np.argsort(ranges[:, 0], kind="stable")
    ranges, styles, split = ranges[order], styles[order], split[order]
    if len(ranges) != _SPEEDS * len(info):
        raise UserError(f"{len(ranges)} ranges for {len(info)} rows of {info_csv}", stats_npz)
    out: dict[str, str] = {}
    for i, row in enumerate(info.itertuples(index=False)):
        pair = slice(_SPEEDS * i, _SPEEDS * (i + 1))
        take = Path(row.anim_bvh).stem
        acted = timecode_frames(row.acting_end_time, fps) - timecode_frames(row.acting_start_time, fps)
        length = int(ranges[pair][-1, 1] - ranges[pair][-1, 0])
        if {labels[s] for s in styles[pair]} != {row.style} or abs(length - acted) > _LENGTH_TOL_FRAMES:
            raise UserError(f"ranges {_SPEEDS * i}-{_SPEEDS * i + 1} (style {labels[styles[pair][0]]}, {length} "
                            f"frames) do not match {take} ({row.style}, {acted} frames acted)", stats_npz)
        if len(set(split[pair])) != 1:
            raise UserError(f"{take}: its speed copies are in different sets", stats_npz)
        base = take.removesuffix("_mirror")
        if base in out and out[base] != split[pair][0]:
            raise UserError(f"{base}: its mirrored copy is in the other set", stats_npz)
        out[base] = str(split[pair][0])
    return out


def takes_table(clips: pd.DataFrame, excluded_styles: Sequence[str]) -> pd.DataFrame:
    """`take,style,split` (train | validation): the takes one model trained on or held out, from a table
    with `take`, `style` and `split` (train | heldout) columns (the manifest or the features' clips.csv)."""
    used = clips[~clips["style"].isin(list(excluded_styles))].drop_duplicates("take")
    split = np.where(used["split"].to_numpy() == "train", "train", "validation")
    return pd.DataFrame({"take": used["take"].to_numpy(), "style": used["style"].to_numpy(), "split": split},
                        columns=TAKES_COLUMNS)


def heldout_list(split: Mapping[str, str]) -> list[str]:
    """The held-out takes of a take -> split mapping, in take order."""
    return sorted(t for t, s in split.items() if s == "validation")
