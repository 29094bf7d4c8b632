"""The command line: key=value overrides, outputs, and one-line errors with exit status 2 and no output."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.commands.generate import main
from pipeline.motion import bvh as bvh_mod

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "pipeline.commands.generate", "threads=1", *args], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=180)


def test_cli_writes_bvh_wav_and_embedding(ws, tmp_path) -> None:
    out = tmp_path / "talk_happy.bvh"
    proc = _cli(f"checkpoint={ws.checkpoint}", f"speech={ws.talk}", f"style={ws.happy}", f"out={out}",
                "temperature=0.5", "seed=4", "frames=10 190", "first_pose=mean")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["talk_happy.bvh", "talk_happy.npy", "talk_happy.wav"]
    bvh = bvh_mod.read_bvh(out)
    assert bvh.n_frames == 180


def test_cli_missing_checkpoint_is_one_line_exit_2(ws, tmp_path) -> None:
    proc = _cli(f"checkpoint={tmp_path / 'nope' / 'checkpoint.pt'}", f"speech={ws.talk}", f"style={ws.happy}",
                f"out={tmp_path / 'o.bvh'}")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "checkpoint not found" in lines[0] and "nope" in lines[0]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "o.bvh").exists()


@pytest.mark.parametrize("what,args,match", [
    ("speech", {"speech": "garbage_wav"}, "garbage.wav"),
    ("bvh", {"style": "garbage_bvh"}, "garbage.bvh"),
    ("short", {"style": "short"}, "too short"),
    ("skeleton", {"style": "alien"}, "different skeleton"),
    ("label", {"style": None}, "unknown style label"),
    ("option", {"bogus": None}, "bogus"),
])
def test_cli_errors_are_one_line_exit_2_without_outputs(ws, tmp_path, capsys, what, args, match) -> None:
    out_dir = tmp_path / "out"
    kv = {"checkpoint": str(ws.checkpoint), "speech": str(ws.talk), "style": str(ws.happy),
          "out": str(out_dir / "x.bvh")}
    for key, attr in args.items():
        kv[key] = "Nobody" if attr is None and key == "style" else ("1" if attr is None else str(getattr(ws, attr)))
    with pytest.raises(SystemExit) as exc:
        main([f"{k}={v}" for k, v in kv.items()])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and match in err[0], err
    assert not out_dir.exists() or not any(out_dir.iterdir())


def test_cli_blend_transitions_and_pca(ws, tmp_path) -> None:
    base = [f"checkpoint={ws.checkpoint}", f"speech={ws.talk}", "seed=2"]
    main(base + [f"style=[{ws.happy},{ws.sad}]", "weights=[0.7,0.3]", f"out={tmp_path / 'blend.bvh'}"])
    main(base + [f"style=[{ws.happy},Sad]", "transitions=[0,1.0]", "blend_seconds=0.5",
                 f"out={tmp_path / 'trans.bvh'}"])
    main(base + [f"style={ws.happy}", "pca.component=1", "pca.amount=-1.5", f"out={tmp_path / 'pca.bvh'}"])
    assert np.load(tmp_path / "blend.npy").shape == (ws.model.style_dim,)
    assert np.load(tmp_path / "trans.npy").shape == (180, ws.model.style_dim)
    for name in ("blend", "trans", "pca"):
        assert bvh_mod.read_bvh(tmp_path / f"{name}.bvh").n_frames == 180


def test_options_follow_hydra_grammar() -> None:
    """Generation options in Hydra's grammar: typed values, `+key=`, `~key`, and `generate=NAME` picks the file."""
    from pipeline.commands.generate import options
    from pipeline.errors import UserError

    g = options(["speech=a.wav", "seed=9", "pca.amount=2", "frames=250 850", "style=[a.bvh,b.bvh]"])
    assert g.speech == "a.wav" and g.seed == 9 and g.pca.amount == 2 and g.frames == "250 850"
    assert list(g.style) == ["a.bvh", "b.bvh"] and g.blend_in_seconds == 0.3
    assert options(["generate=paper"]).blend_in_seconds == 0.0
    assert "precision_digits" not in options(["~precision_digits"]) and options(["+note=x"]).note == "x"
    for bad in (["audio=a.wav"], ["features.gaze_distance=50"], ["seed=1,2"], ["generate=nope"]):
        with pytest.raises(UserError):  # no audio/features here: the checkpoint holds its feature settings
            options(bad)


@pytest.mark.slow
def test_minutes_of_audio_in_bounded_memory(ws, tmp_path) -> None:
    """Five minutes of speech (18,000 frames) through the CLI in a child process, peak RSS well under 2 GB."""
    from tests.generation.conftest import write_speech

    wav = write_speech(tmp_path / "long.wav", 300.0, 1)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    code = ("import resource, sys; from pipeline.commands.generate import main\n"
            "try:\n    main(sys.argv[1:])\nfinally:\n"
            "    print('maxrss_kb', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)")
    proc = subprocess.run([sys.executable, "-c", code, "threads=1", f"checkpoint={ws.checkpoint}", f"speech={wav}",
                           f"style={ws.happy}", f"out={tmp_path / 'long.bvh'}"], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rss_kb = int(proc.stderr.rsplit("maxrss_kb", 1)[1].split()[0])
    assert bvh_mod.read_bvh(tmp_path / "long.bvh").n_frames == 18000
    assert rss_kb < 2_000_000, rss_kb
