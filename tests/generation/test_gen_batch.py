"""CSV batch mode: the authors' example-based CSV parses; a CSV in its columns generates every row."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import UserError
from pipeline.commands.generate import main
from pipeline.generation.batch import check_inputs, parse_jobs
from pipeline.motion import bvh as bvh_mod

COLUMNS = "base_path,audio,style,file_name,temperature,seed,use_gpu,frames,first_pose,generate"


def test_official_example_csv_is_accepted(official_dir) -> None:
    csv = official_dir / "test__evaluation_example_based.csv"
    raw = pd.read_csv(csv, dtype=str, keep_default_na=False)
    jobs = parse_jobs(csv)
    wanted = raw[raw["generate"].str.upper() == "TRUE"]
    assert len(jobs) == len(wanted) > 0
    for job, (_, row) in zip(jobs, wanted.iterrows()):
        # Windows base paths (`..\data\clean`) resolve relative to the CSV's folder
        base = (csv.parent / row["base_path"].replace("\\", "/"))
        assert job.audio == base / row["audio"]
        assert job.styles == [str(base / row["style"])]
        assert job.out_name == f"{row['file_name']}.bvh"
        assert job.temperature == float(row["temperature"]) and job.seed == int(row["seed"])
        assert job.frames == (row["frames"] or None)
        assert job.first_pose == str(base / row["first_pose"])
    ranged = [j for j in jobs if j.frames]
    assert ranged and all(len(j.frames.split()) == 2 for j in ranged)
    # the takes themselves are not in the project: the check names the first missing file
    with pytest.raises(UserError, match=r"row 1: audio file not found"):
        check_inputs(jobs, csv)


def _write_csv(path: Path, rows: list[str]) -> Path:
    path.write_text("\n".join([COLUMNS] + rows) + "\n")
    return path


def test_batch_generates_every_row(ws, tmp_path) -> None:
    data = tmp_path / "data"
    data.mkdir()
    for src in (ws.talk, ws.happy, ws.sad):
        (data / src.name).write_bytes(src.read_bytes())
    csv = _write_csv(tmp_path / "jobs.csv", [
        r"data,talk.wav,happy.bvh,Happy,1,1234,TRUE,,happy.bvh,TRUE",
        r"data,talk.wav,sad.bvh,SadMean,0.5,7,FALSE,10 170,mean,TRUE",
        r"data,talk.wav,sad.bvh,Skipped,1,1,TRUE,,,FALSE",
        r"data,talk.wav,Happy,ByLabel,1,3,TRUE,,,TRUE",
    ])
    out = tmp_path / "out"
    main([f"checkpoint={ws.checkpoint}", f"batch={csv}", f"out_dir={out}"])
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([f"{n}.{e}" for n in ("Happy", "SadMean", "ByLabel") for e in ("bvh", "wav", "npy")]
                           + ["manifest.csv"])
    manifest = pd.read_csv(out / "manifest.csv")
    assert list(manifest["file"]) == ["Happy.bvh", "SadMean.bvh", "ByLabel.bvh"]
    assert list(manifest["seed"]) == [1234, 7, 3]
    assert list(manifest["temperature"]) == [1.0, 0.5, 1.0]
    assert manifest.loc[1, "first_pose"] == "mean"
    for name in ("Happy", "SadMean", "ByLabel"):
        assert bvh_mod.read_bvh(out / f"{name}.bvh").n_frames == 180
    # the same row through the single-take API gives the same bytes
    single = tmp_path / "single"
    main([f"checkpoint={ws.checkpoint}", f"speech={data / 'talk.wav'}", f"style={data / 'sad.bvh'}",
          "temperature=0.5", "seed=7", "frames=10 170", "first_pose=mean", f"out={single / 'SadMean.bvh'}"])
    assert (single / "SadMean.bvh").read_bytes() == (out / "SadMean.bvh").read_bytes()
    np.testing.assert_array_equal(np.load(single / "SadMean.npy"), np.load(out / "SadMean.npy"))


def test_batch_with_a_bad_row_writes_nothing(ws, tmp_path, capsys) -> None:
    data = tmp_path / "data"
    data.mkdir()
    for src in (ws.talk, ws.happy, ws.short):
        (data / src.name).write_bytes(src.read_bytes())
    csv = _write_csv(tmp_path / "jobs.csv", [
        r"data,talk.wav,happy.bvh,Good,1,1,TRUE,,,TRUE",
        r"data,talk.wav,short.bvh,Bad,1,1,TRUE,,,TRUE",
    ])
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main([f"checkpoint={ws.checkpoint}", f"batch={csv}", f"out_dir={out}"])
    assert exc.value.code == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and "%|" not in ln]  # tqdm's bar aside
    assert len(err) == 1 and err[0].startswith("error: ") and "row 2" in err[0] and "too short" in err[0]
    assert "Traceback" not in err[0]
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("rows,match", [
    (["data,talk.wav,happy.bvh,A,1,1,TRUE,,,TRUE", "data,talk.wav,happy.bvh,A,1,2,TRUE,,,TRUE"], "same output"),
    (["data,talk.wav,happy.bvh,A,hot,1,TRUE,,,TRUE"], "row 1: bad number"),
    (["data,,happy.bvh,A,1,1,TRUE,,,TRUE"], "row 1: empty audio"),
    # the rule of the generate options (pipeline/generation/options.py), quoting the cell as written
    (["data,talk.wav,happy.bvh,A,-0.5,1,TRUE,,,TRUE"], r"row 1: temperature must be a finite number >= 0, got '-0.5'"),
    (["data,talk.wav,happy.bvh,A,1,4294967296,TRUE,,,TRUE"],
     r"row 1: seed must be an integer in 0\.\.4294967295, got '4294967296'"),
    (["data,talk.wav,happy.bvh,A,1,1,TRUE,,,MAYBE"], "generate must be TRUE or FALSE"),
])
def test_bad_csv_rows(tmp_path, rows, match) -> None:
    with pytest.raises(UserError, match=match):
        parse_jobs(_write_csv(tmp_path / "jobs.csv", rows))


def test_a_samples_column_below_one_names_the_row(tmp_path) -> None:
    path = tmp_path / "jobs.csv"
    path.write_text(f"{COLUMNS},samples\ndata,talk.wav,happy.bvh,A,1,1,TRUE,,,TRUE,0\n")
    with pytest.raises(UserError, match=r"row 1: samples must be an integer >= 1, got '0'"):
        parse_jobs(path)


def test_csv_without_required_columns(tmp_path) -> None:
    path = tmp_path / "x.csv"
    path.write_text("audio,file_name\na.wav,b\n")
    with pytest.raises(UserError, match="lacks the column"):
        parse_jobs(path)
