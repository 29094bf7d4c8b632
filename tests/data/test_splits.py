"""The authors' v1 split: kept in conf/data/zeggs.yaml, derived from their released statistics; takes.csv."""
from __future__ import annotations

from pathlib import Path

import pandas as pd
import yaml

from pipeline.config import compose
from pipeline.data.splits import TAKES_COLUMNS, derive_v1_split, heldout_list, takes_table, timecode_frames

ROOT = Path(__file__).resolve().parents[2]


def test_conf_heldout_takes_are_the_v1_split_of_the_released_statistics(official_dir: Path) -> None:
    split = derive_v1_split(official_dir / "processed_v1__stats.npz",
                            official_dir / "processed_v1__data_definition.json",
                            official_dir / "info.csv", fps=60)
    assert len(split) == 67
    conf = yaml.safe_load((ROOT / "conf" / "data" / "zeggs.yaml").read_text())
    assert conf["heldout_takes"] == heldout_list(split)
    assert compose(["data=zeggs"]).data.heldout_takes == heldout_list(split)
    # v1 trained on two of the three Speech (Oration) takes, which info.csv all marks validation=TRUE
    speech = {t: s for t, s in split.items() if "_Speech_" in t}
    assert speech == {"065_Speech_0": "train", "066_Speech_1": "train", "067_Speech_2": "validation"}
    info = pd.read_csv(official_dir / "info.csv", dtype=str)
    info = info[~info["anim_bvh"].str.contains("_mirror")]
    flagged = {Path(b).stem for b, v in zip(info["anim_bvh"], info["validation"]) if v == "TRUE"}
    assert set(heldout_list(split)) == flagged - {"065_Speech_0", "066_Speech_1"}  # every other style as flagged
    assert len(heldout_list(split)) == 19  # one held-out take per style


def test_timecode_frames() -> None:
    assert timecode_frames("11:30:11:07", 60) - timecode_frames("11:28:48:04", 60) == 83 * 60 + 3


def test_takes_table_per_variant() -> None:
    clips = pd.DataFrame({"take": ["a", "a", "b", "c", "c", "d"],
                          "style": ["X", "X", "Y", "Speech", "Speech", "Speech"],
                          "split": ["train", "train", "heldout", "train", "train", "heldout"]})
    all_ = takes_table(clips, [])
    assert list(all_.columns) == TAKES_COLUMNS
    assert all_.values.tolist() == [["a", "X", "train"], ["b", "Y", "validation"], ["c", "Speech", "train"],
                                    ["d", "Speech", "validation"]]
    assert takes_table(clips, ["Speech"])["take"].tolist() == ["a", "b"]


def test_each_model_folder_lists_the_takes_it_used(tmp_path: Path) -> None:
    from pipeline.model.training import train
    from tests.model.model_takes import make_features_dir
    from tests.model.test_train import FAST

    features = make_features_dir(tmp_path / "features", frames=200)
    clips = pd.read_csv(features / "clips.csv")
    for variant, excluded in (("all", []), ("no_oration", ["Speech"])):
        train(compose([f"train.features_dir={features}", *FAST, "train.iters=1"]), variant, tmp_path / variant)
        takes = pd.read_csv(tmp_path / variant / "takes.csv")
        pd.testing.assert_frame_equal(takes, takes_table(clips, excluded))
        assert set(takes["split"]) <= {"train", "validation"} and not set(excluded) & set(takes["style"])
    assert "Speech" in set(clips["style"])  # so no_oration really left takes out
