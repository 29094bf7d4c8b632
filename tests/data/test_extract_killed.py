"""The `extract` stage (real data only, so not in the default pipeline that tests/stages/test_fault_kill.py kills)
SIGKILLed while it writes: its output folder is absent or whole, and the next run gives the same files and sweeps
the killed run's temporaries."""
from __future__ import annotations

import filecmp
import os
import random
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

from pipeline.data.split_zip import extract_clean

ROOT = Path(__file__).resolve().parents[2]
SEED = 16  # draws the moments of the kills


def _same_tree(a: Path, b: Path) -> bool:
    cmp = filecmp.dircmp(a, b)
    return not (cmp.left_only or cmp.right_only or cmp.diff_files or cmp.funny_files)


def _files_in_temporaries(out: Path) -> int:
    """Files so far under the extraction's temporary folders beside `out`."""
    try:
        return sum(1 for d in out.parent.glob(".*.tmp-*") for f in d.rglob("*") if f.is_file())
    except FileNotFoundError:  # a temporary renamed away between glob and walk
        return 0


def test_extract_killed_while_writing_leaves_no_partial_folder(tmp_path):
    archive = tmp_path / "download" / "Zeggs_data.zip"
    archive.parent.mkdir()
    rng = random.Random(SEED)
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
        for i in range(24):  # incompressible: a few seconds of inflating, CRC and writing in all
            z.writestr(f"Zeggs_data/clean/{i:03d}_Neutral_{i}_x_1_0.bvh", rng.randbytes(1 << 20))
    reference = tmp_path / "reference" / "clean"
    extract_clean(archive, reference)
    out = tmp_path / "extracted" / "clean"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for _ in range(2):
        proc = subprocess.Popen([sys.executable, "-m", "pipeline.data.split_zip", f"data.archive={archive}",
                                 f"data.extract_dir={out}"], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        # kill once the temporary folder holds a drawn number of files: a moment inside the writing on any CPU,
        # where a drawn delay could outlast the whole extraction on a fast one
        written = rng.randint(1, 16)
        while proc.poll() is None and _files_in_temporaries(out) < written:
            time.sleep(0.0005)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert proc.returncode == -signal.SIGKILL, "it finished before the kill: make the archive bigger"
        # absent (the first time, or killed between atomic_dir's two renames) or whole: never a partial folder
        assert not out.exists() or _same_tree(out, reference)
        assert extract_clean(archive, out) == 24
        assert _same_tree(out, reference)
        assert [p.name for p in out.parent.iterdir() if ".tmp-" in p.name or p.name.endswith(".old")] == []
