"""Paths in the evaluate stage's CSVs are data: the data manifest's takes lie in the data folders, an output
manifest's clips in its set's folder and its audio and style examples in the corpus (or the set), else one line
naming the manifest and the row."""
from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from pipeline.errors import UserError
from pipeline.evaluation.data import read_gt_table, read_output_manifest


@pytest.fixture
def layout(tmp_path: Path) -> dict[str, Path]:
    raw, processed, out = tmp_path / "raw", tmp_path / "processed", tmp_path / "outputs" / "heldout"
    for folder in (raw, processed, out):
        folder.mkdir(parents=True)
    for name in ("001_Happy_0.bvh", "001_Happy_0.wav", "002_Sad_0.bvh", "002_Sad_0.wav"):
        (raw / name).write_text("x")
    (tmp_path / "secret.bvh").write_text("x")
    pd.DataFrame({"take": ["001_Happy_0", "002_Sad_0"], "style": ["Happy", "Sad"],
                  "bvh": [str(raw / "001_Happy_0.bvh"), str(raw / "002_Sad_0.bvh")],
                  "wav": [str(raw / "001_Happy_0.wav"), str(raw / "002_Sad_0.wav")],
                  "split": ["heldout", "train"]}).to_csv(processed / "manifest.csv", index=False)
    return {"root": tmp_path, "raw": raw, "processed": processed, "out": out}


def _outputs(layout: dict[str, Path], **row: str) -> None:
    raw = layout["raw"]
    rows = [{"file": "a.bvh", "audio": str(raw / "001_Happy_0.wav"), "style": str(raw / "002_Sad_0.bvh"), "seed": "1"},
            {"file": "b.bvh", "audio": str(raw / "001_Happy_0.wav"), "style": "002_Sad_0", "seed": "2"} | row]
    pd.DataFrame(rows).to_csv(layout["out"] / "manifest.csv", index=False)


def test_paths_inside_their_folders_are_read(layout):
    gt = read_gt_table(layout["processed"] / "manifest.csv", [layout["raw"], layout["processed"]])
    _outputs(layout)
    out = read_output_manifest(layout["out"], gt)
    assert list(out["file"]) == [layout["out"] / "a.bvh", layout["out"] / "b.bvh"]
    assert list(out["style_take"]) == ["002_Sad_0", "002_Sad_0"]


@pytest.mark.parametrize("column, value", [
    ("file", "../../secret.bvh"), ("file", "SECRET"), ("audio", "SECRET"), ("style", "SECRET"),
    ("style", "../../raw/../secret.bvh;002_Sad_0"), ("file", "sub/../../x.bvh")])
def test_an_output_manifest_path_outside_its_folder_is_refused(layout, column, value):
    gt = read_gt_table(layout["processed"] / "manifest.csv", [layout["raw"]])
    _outputs(layout, **{column: value.replace("SECRET", str(layout["root"] / "secret.bvh"))})
    with pytest.raises(UserError, match=r"line 3: \w+ .* lies outside the (output set's folder|corpus and output)"
                       ) as err:
        read_output_manifest(layout["out"], gt)
    assert str(err.value).startswith(f"{layout['out'] / 'manifest.csv'}: ") and "\n" not in str(err.value)


def test_a_symbolic_link_out_of_the_set_is_refused(layout):
    (layout["out"] / "b.bvh").symlink_to(layout["root"] / "secret.bvh")
    gt = read_gt_table(layout["processed"] / "manifest.csv", [layout["raw"]])
    _outputs(layout)
    with pytest.raises(UserError, match="line 3: file .* lies outside the output set's folder"):
        read_output_manifest(layout["out"], gt)


def test_a_data_manifest_take_outside_the_data_folders_is_refused(layout):
    manifest = layout["processed"] / "manifest.csv"
    table = pd.read_csv(manifest)
    table.loc[1, "wav"] = str(layout["raw"] / ".." / "secret.wav")
    table.to_csv(manifest, index=False)
    assert len(read_gt_table(manifest)) == 2  # without folders to check against (a tool's own use)
    with pytest.raises(UserError, match=r"line 3: wav '.*secret.wav' lies outside the data folders") as err:
        read_gt_table(manifest, [layout["raw"], layout["processed"]])
    assert str(manifest) in str(err.value)
