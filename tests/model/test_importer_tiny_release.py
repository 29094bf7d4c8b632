"""`python -m pipeline.commands.importer` on a tiny release in the authors' format (the fuzzer's seed, so it runs
without the authors' files): a valid release imports; absurd or hostile contents are one line naming the file."""
from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pipeline.fuzz import release as tiny
from pipeline.generation.checkpoint import load_checkpoint
from pipeline.commands.importer import main as importer_main


@pytest.fixture
def release(tmp_path: Path) -> Path:
    folder = tmp_path / "release"
    with zipfile.ZipFile(io.BytesIO(tiny.seeds()[0])) as z:
        z.extractall(folder)
    return folder


def _error(capsys, release: Path, out: Path) -> str:
    with pytest.raises(SystemExit) as exit_:
        importer_main([f"release={release}", f"out={out}"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    assert not out.exists() or not any(out.iterdir())
    return err


def test_a_tiny_release_imports(release, tmp_path):
    importer_main([f"release={release}", f"out={tmp_path / 'out'}"])
    loaded = load_checkpoint(tmp_path / "out" / "checkpoint.pt")
    assert list(loaded.skeleton.names) == tiny.DEFINITION["bone_names"]
    assert loaded.model_cfg["style"]["heads"] == tiny.HEADS


@pytest.mark.parametrize("key, value, match", [
    ("speech_encoder.nhidden", 10**12, "options.json: sizes do not make a model .*speech.hidden_dim"),
    ("speech_encoder.nhidden", 16, "speech_encoder.pt: .*shape"),  # refused by its shapes, nothing allocated
    ("decoder.num_rnn_layers", 0, "options.json: net_opt.decoder.num_rnn_layers must be a positive integer"),
    # building loops once per layer, even on the meta device: refused before, not a hang
    ("decoder.num_rnn_layers", 10**12, "options.json: sizes do not make a model .*layers = 1000000000000"),
    ("style_encoder.nhidden", "8", "options.json: net_opt.style_encoder.nhidden must be a positive integer"),
])
def test_absurd_sizes_are_refused(release, tmp_path, capsys, key, value, match):
    options = json.loads((release / "options.json").read_text())
    part, name = key.split(".")
    options["net_opt"][part][name] = value
    (release / "options.json").write_text(json.dumps(options))
    assert re.search(match, _error(capsys, release, tmp_path / "out"))


def test_statistics_outside_the_release_are_not_read(release, tmp_path, capsys):
    options = json.loads((release / "options.json").read_text())
    options["paths"]["path_processed_data"] = ".."
    (release / "options.json").write_text(json.dumps(options))
    assert "names no folder" in _error(capsys, release, tmp_path / "out")


def test_nan_statistics_are_refused(release, tmp_path, capsys):
    path = release / "processed_v1" / "stats.npz"
    with np.load(path) as z:
        stats = {k: z[k] for k in z.files}
    stats["anim_output_std"][3] = np.nan
    np.savez(path, **stats)
    assert "stats.npz: anim_output_std holds NaN or infinite values" in _error(capsys, release, tmp_path / "out")
