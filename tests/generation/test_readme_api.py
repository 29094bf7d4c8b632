"""The README's Python example, run as it stands (from its own text) on the tiny checkpoint."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

from pipeline.config import ROOT
from pipeline.motion.bvh import read_bvh


def readme_python_blocks() -> list[str]:
    """Every ```python block of README.md."""
    return re.findall(r"^```python\n(.*?)^```$", (ROOT / "README.md").read_text(), flags=re.S | re.M)


def test_readme_python_example_runs_and_writes_what_it_says(ws, tmp_path, monkeypatch, capsys) -> None:
    [block] = [b for b in readme_python_blocks() if "Generator(" in b]
    (tmp_path / "models" / "all").mkdir(parents=True)
    shutil.copyfile(ws.checkpoint, tmp_path / "models" / "all" / "checkpoint.pt")
    shutil.copyfile(ws.talk, tmp_path / "talk.wav")
    shutil.copyfile(ws.happy, tmp_path / "happy.bvh")
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "README.md", "exec"), {"__name__": "readme"})
    out = Path("talk_happy.bvh")
    bvh = read_bvh(out)
    assert bvh.n_frames == 180  # 3 s of speech at 60 fps
    assert capsys.readouterr().out.strip() == f"({bvh.n_frames}, {len(bvh.names)}, 3)"
    assert Path("talk_happy.wav").read_bytes() == (tmp_path / "talk.wav").read_bytes()
    assert Path("talk_happy.npy").is_file()
