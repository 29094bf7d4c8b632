"""Paths from a batch CSV are data: they resolve inside the folder they name, or the row is refused."""
from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.errors import UserError
from pipeline.generation.batch import parse_jobs

COLUMNS = "base_path,audio,style,file_name,temperature,seed,use_gpu,frames,first_pose,generate"


def _csv(tmp_path: Path, row: str) -> Path:
    path = tmp_path / "jobs" / "jobs.csv"
    path.parent.mkdir(exist_ok=True)
    path.write_text(f"{COLUMNS}\n{row}\n")
    return path


@pytest.mark.parametrize("row, what", [
    ("data,../../secret.wav,a.bvh,out,1,1,TRUE,,,TRUE", "audio"),
    (r"data,..\..\secret.wav,a.bvh,out,1,1,TRUE,,,TRUE", "audio"),
    ("data,/etc/passwd.wav,a.bvh,out,1,1,TRUE,,,TRUE", "audio"),
    ("data,a.wav,sub/../../b.bvh,out,1,1,TRUE,,,TRUE", "style"),
    ("data,a.wav,a.bvh;../x.bvh,out,1,1,TRUE,,,TRUE", "style"),
    ("data,a.wav,a.bvh,out,1,1,TRUE,,../pose.bvh,TRUE", "first_pose"),
])
def test_a_path_escaping_its_folder_is_refused(tmp_path, row, what):
    csv = _csv(tmp_path, row)
    with pytest.raises(UserError, match=rf"row 1: {what} .* lies outside its folder") as err:
        parse_jobs(csv)
    assert str(csv) in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("name", ["../escape", "sub/x", r"..\x", ".hidden", ".."])
def test_an_output_name_that_is_a_path_is_refused(tmp_path, name):
    with pytest.raises(UserError, match="file_name .* must be a plain file name"):
        parse_jobs(_csv(tmp_path, f"data,a.wav,a.bvh,{name},1,1,TRUE,,,TRUE"))


def test_paths_inside_their_folder_are_accepted(tmp_path):
    """base_path itself may lead anywhere (the authors' CSV says `..\\data\\clean`); paths below it are fine."""
    base = tmp_path / "data"  # where `..\\data` from the CSV's folder leads
    jobs = parse_jobs(_csv(tmp_path, rf"..\data,sub\a.wav,x/../a.bvh;Happy,out,1,1,TRUE,,{base}/p.bvh,TRUE"))
    (job,) = jobs
    assert job.audio == tmp_path / "jobs" / "../data/sub/a.wav"
    assert job.styles == [str(tmp_path / "jobs" / "../data/x/../a.bvh"), "Happy"]
    assert job.first_pose == str(base / "p.bvh") and job.out_name == "out.bvh"
