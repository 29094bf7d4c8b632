"""The generate@heldout / generate@unseen DVC stages on a small fake corpus."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import UserError
from pipeline.generation.sets import central_window, plan
from pipeline.stages.generate import main
from pipeline.motion import bvh as bvh_mod

from tests.generation.conftest import STYLES, write_speech, write_take

TAKES = [("001_Happy_0", "Happy", "train"), ("002_Happy_1", "Happy", "heldout"), ("003_Happy_2", "Happy", "heldout"),
         ("004_Sad_1", "Sad", "heldout"), ("005_Speech_1", "Speech", "heldout"), ("006_Speech_2", "Speech", "train")]


@pytest.fixture(scope="module")
def corpus(ws, tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus")
    rows = []
    (root / "raw").mkdir()
    for k, (take, style, split) in enumerate(TAKES):
        bvh = write_take(root / "raw" / f"{take}.bvh", 200, 100 + k, *STYLES[style])
        wav = write_speech(root / "raw" / f"{take}.wav", 200 / 60, k)
        rows.append({"take": take, "style": style, "bvh": str(bvh), "wav": str(wav), "frames": 200,
                     "seconds": 200 / 60, "split": split})
    (root / "processed").mkdir()
    pd.DataFrame(rows).to_csv(root / "processed" / "manifest.csv", index=False)
    for variant in ("all", "no_oration"):
        (root / "models" / variant).mkdir(parents=True)
        shutil.copy(ws.checkpoint, root / "models" / variant / "checkpoint.pt")
    return root


def _args(corpus, name):
    return [f"set={name}", f"paths.processed={corpus / 'processed'}", f"paths.models={corpus / 'models'}",
            f"paths.outputs={corpus / 'outputs'}", "generate.stage.seeds=2", "generate.stage.style_max_frames=150"]


def test_heldout_set(corpus) -> None:
    main(_args(corpus, "heldout"))
    out = corpus / "outputs" / "heldout"
    m = pd.read_csv(out / "manifest.csv")
    own = m[m["condition"] == "own"]
    other = m[m["condition"] == "other"]
    assert sorted(set(own["take"])) == ["002_Happy_1", "003_Happy_2", "004_Sad_1", "005_Speech_1"]
    # another held-out take of the same style where one exists, else a training take of it (Speech);
    # Sad has no other take at all
    assert dict(zip(other["take"], other["style_take"])) == {"002_Happy_1": "003_Happy_2", "003_Happy_2": "002_Happy_1",
                                                             "005_Speech_1": "006_Speech_2"}
    assert dict(zip(other["take"], other["style_split"])) == {"002_Happy_1": "heldout", "003_Happy_2": "heldout",
                                                              "005_Speech_1": "train"}
    assert (own["take"] == own["style_take"]).all()
    assert len(m) == 2 * (4 + 3) and sorted(set(m["seed"])) == [1234, 1235]
    assert (m["first_pose"] == "mean").all() and (m["model"] == "all").all()
    assert set(m["temperature"]) == {1.0}
    assert ((m["style_stop"] - m["style_start"]) == 150).all() and (m["style_start"] == 25).all()
    for row in m.itertuples():
        assert bvh_mod.read_bvh(out / row.file).n_frames == 200
        assert (out / row.file.replace(".bvh", ".wav")).exists() and (out / row.file.replace(".bvh", ".npy")).exists()
    # seeds differ, the same (take, condition) with the same seed is reproducible
    a = (out / "002_Happy_1__own__s1234.bvh").read_bytes()
    assert a != (out / "002_Happy_1__own__s1235.bvh").read_bytes()


def test_unseen_set_uses_the_no_oration_model_on_speech_takes(corpus) -> None:
    main(_args(corpus, "unseen"))
    m = pd.read_csv(corpus / "outputs" / "unseen" / "manifest.csv")
    assert set(m["take"]) == {"005_Speech_1"} and (m["model"] == "no_oration").all()
    assert dict(zip(m["condition"], m["style_take"])) == {"own": "005_Speech_1", "other": "006_Speech_2"}
    assert len(m) == 4


def test_stage_errors(corpus, tmp_path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["paths.processed=x"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        main(_args(corpus, "nonsense"))
    with pytest.raises(SystemExit):  # no checkpoint: one line, nothing written
        main(_args(corpus, "heldout")[:-3] + [f"paths.models={tmp_path}", f"paths.outputs={tmp_path / 'o'}"])
    assert not (tmp_path / "o").exists()
    with pytest.raises(UserError, match="no heldout takes of style Nope"):
        plan(pd.read_csv(corpus / "processed" / "manifest.csv"), {"takes": "heldout", "only_style": "Nope",
                                                              "other_from": "heldout", "other_fallback": None})
    # without a fallback a style with one held-out take gets only its own example
    jobs = plan(pd.read_csv(corpus / "processed" / "manifest.csv"), {"takes": "heldout", "other_from": "heldout",
                                                                     "other_fallback": None})
    assert [j["audio"]["take"] for j in jobs if j["condition"] == "other"] == ["002_Happy_1", "003_Happy_2"]


def _outputs(corpus, dest, *extra) -> dict[str, Path]:
    args = [a for a in _args(corpus, "heldout") if not a.startswith("paths.outputs=")]
    main(args + [f"paths.outputs={dest}", *extra])
    return {p.name: p for p in sorted((dest / "heldout").iterdir())}


def test_worker_processes_write_the_files_of_one_process(corpus, tmp_path) -> None:
    """The same files in the same order; the motion equal up to the last printed digit, where the batched
    products of a process with fewer threads may round differently."""
    one = _outputs(corpus, tmp_path / "one", "generate.stage.workers=1")
    two = _outputs(corpus, tmp_path / "two", "generate.stage.workers=2")
    assert list(one) == list(two) and len(one) == 1 + 3 * 14  # manifest + BVH, WAV, embedding per file
    assert one["manifest.csv"].read_text() == two["manifest.csv"].read_text().replace("/two/", "/one/")
    for name, path in one.items():
        if name.endswith(".bvh"):
            a, b = bvh_mod.read_bvh(path), bvh_mod.read_bvh(two[name])
            assert a.names == b.names and np.allclose(a.motion, b.motion, rtol=0, atol=1e-4), name
        elif name.endswith(".npy"):
            assert np.array_equal(np.load(path), np.load(two[name])), name
        elif name.endswith(".wav"):
            assert path.read_bytes() == two[name].read_bytes(), name


def test_a_job_failing_in_a_worker_is_one_line_and_leaves_nothing(corpus, tmp_path, capsys) -> None:
    bad = tmp_path / "corpus"
    shutil.copytree(corpus / "processed", bad / "processed")
    manifest = pd.read_csv(bad / "processed" / "manifest.csv")
    broken = tmp_path / "broken.bvh"
    broken.write_text("HIERARCHY\nROOT Hips\n{\n")
    manifest.loc[manifest["take"] == "003_Happy_2", "bvh"] = str(broken)  # a later job's style example
    manifest.to_csv(bad / "processed" / "manifest.csv", index=False)
    args = [a for a in _args(corpus, "heldout") if not a.startswith(("paths.outputs=", "paths.processed="))]
    with pytest.raises(SystemExit) as exc:
        main(args + [f"paths.processed={bad / 'processed'}", f"paths.outputs={tmp_path / 'o'}",
                     "generate.stage.workers=2"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]  # beside the log and tqdm's bar
    assert len(errors) == 1 and str(broken) in errors[0] and "Traceback" not in err
    assert not list((tmp_path / "o").glob("*"))  # no output set, no temporary folder


def test_central_window() -> None:
    assert central_window(100, 150) == (0, 100)
    assert central_window(1000, 400) == (300, 700)
