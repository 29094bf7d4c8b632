"""Preview renderer: real MP4/GIF files with the expected streams, sizes and frame counts; one-line errors."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import pytest
import soundfile

from pipeline import render as R
from pipeline.commands.render import main as render_main

FPS_BVH = 60


def _joint(name: str, offset, children: str, indent: int, root: bool = False) -> str:
    pad = "  " * indent
    chans = ("CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation" if root
             else "CHANNELS 3 Zrotation Yrotation Xrotation")
    kind = "ROOT" if root else "JOINT"
    return (f"{pad}{kind} {name}\n{pad}{{\n{pad}  OFFSET {offset[0]} {offset[1]} {offset[2]}\n"
            f"{pad}  {chans}\n{children}{pad}}}\n")


def _end(offset, indent: int) -> str:
    pad = "  " * indent
    return f"{pad}End Site\n{pad}{{\n{pad}  OFFSET {offset[0]} {offset[1]} {offset[2]}\n{pad}}}\n"


def _arm(side: str, s: float, ind: int) -> str:
    fingers = "".join([
        _joint(f"{side}HandThumb1", (s * 3, 0, 4), _end((s * 3, 0, 2), ind + 5), ind + 4),
        _joint(f"{side}HandIndex1", (s * 9, 0, 2), _joint(f"{side}HandIndex2", (s * 4, 0, 0),
                                                           _end((s * 3, 0, 0), ind + 6), ind + 5), ind + 4),
        _joint(f"{side}HandPinky1", (s * 8, 0, -2), _end((s * 5, 0, 0), ind + 5), ind + 4),
    ])
    hand = _joint(f"{side}Hand", (s * 25, 0, 0), fingers, ind + 3)
    return _joint(f"{side}Shoulder", (s * 4, 20, 0),
                  _joint(f"{side}Arm", (s * 14, 0, 0),
                         _joint(f"{side}ForeArm", (s * 28, 0, 0), hand, ind + 2), ind + 1),
                  ind)


def _leg(side: str, s: float, ind: int) -> str:
    toe = _joint(f"{side}ToeBase", (0, -6, 12), _end((0, 0, 5), ind + 4), ind + 3)
    return _joint(f"{side}UpLeg", (s * 9, -5, 0),
                  _joint(f"{side}Leg", (0, -42, 0), _joint(f"{side}Foot", (0, -40, 0), toe, ind + 2), ind + 1), ind)


def write_humanoid_bvh(path: Path, seconds: float = 2.0) -> int:
    """A 29-joint humanoid with fingers, waving its arms and swaying; returns the number of frames."""
    head = _joint("Head", (0, 10, 0), _end((0, 18, 0), 5), 4)
    spine1 = _joint("Spine1", (0, 15, 0),
                    _joint("Neck", (0, 25, 0), head, 3) + _arm("Left", 1.0, 3) + _arm("Right", -1.0, 3), 2)
    body = _joint("Spine", (0, 10, 0), spine1, 1) + _leg("Left", 1.0, 1) + _leg("Right", -1.0, 1)
    hierarchy = "HIERARCHY\n" + _joint("Hips", (0, 0, 0), body, 0, root=True)
    names = re.findall(r"(?:ROOT|JOINT) (\w+)", hierarchy)
    n = int(seconds * FPS_BVH)
    t = np.arange(n) / FPS_BVH
    motion = np.zeros((n, 6 + 3 * (len(names) - 1)))
    motion[:, 0] = 4.0 * np.sin(2 * np.pi * 0.5 * t)      # sway
    motion[:, 1] = 95.0
    col = {name: 6 + 3 * (i - 1) for i, name in enumerate(names) if i > 0}
    motion[:, col["LeftArm"]] = -60 + 30 * np.sin(2 * np.pi * 1.5 * t)        # Z rotation: lift/lower
    motion[:, col["RightArm"]] = 60 - 30 * np.sin(2 * np.pi * 1.5 * t + 1.0)
    motion[:, col["LeftForeArm"] + 1] = 40 + 20 * np.sin(2 * np.pi * 2 * t)  # Y rotation: bend forward
    motion[:, col["RightForeArm"] + 1] = -40 - 20 * np.sin(2 * np.pi * 2 * t)
    motion[:, col["LeftHandIndex1"]] = -30 * (1 + np.sin(2 * np.pi * 3 * t))
    lines = "\n".join(" ".join(f"{v:.4f}" for v in row) for row in motion)
    path.write_text(hierarchy + f"MOTION\nFrames: {n}\nFrame Time: {1 / FPS_BVH:.6f}\n{lines}\n")
    return n


def write_tone(path: Path, seconds: float, freq: float = 440.0, sr: int = 16000) -> None:
    """A sine tone as 16-bit WAV."""
    t = np.arange(int(seconds * sr)) / sr
    soundfile.write(str(path), (0.5 * np.sin(2 * np.pi * freq * t)).astype(np.float32), sr, subtype="PCM_16")


def probe(path: Path) -> str:
    """ffmpeg's stream listing of a media file (what ffprobe would print)."""
    proc = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                          capture_output=True, text=True)
    return proc.stderr


def decode_audio(path: Path, sr: int = 16000) -> np.ndarray:
    """The audio stream of a media file as mono float samples."""
    proc = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-i", str(path), "-vn", "-f", "s16le",
                           "-ac", "1", "-ar", str(sr), "-"], capture_output=True, check=True)
    return np.frombuffer(proc.stdout, dtype=np.int16).astype(np.float64) / 32768.0


@pytest.fixture
def clip(tmp_path: Path) -> Path:
    bvh = tmp_path / "take.bvh"
    write_humanoid_bvh(bvh, 2.0)
    write_tone(tmp_path / "take.wav", 2.0)
    return bvh


def test_render_mp4_with_sound_and_gif(clip: Path, tmp_path: Path) -> None:
    out, gif = tmp_path / "out" / "take.mp4", tmp_path / "out" / "take.gif"
    render_main([f"clips={clip}", f"out={out}", f"gif={gif}", "fps=30", "height=240", "gif_width=200"])
    meta = next(imageio_ffmpeg.read_frames(str(out)))
    n_frames, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert meta["fps"] == pytest.approx(30.0)
    assert n_frames == 60                      # 2 s at 30 fps
    w, h = meta["size"]
    assert h == 240 and w % 2 == 0 and 200 < w < 400  # one panel: front and side views
    streams = probe(out)
    assert re.search(r"Stream #0:\d.*Video: h264", streams)
    assert re.search(r"Stream #0:\d.*Audio: aac", streams)  # the sibling take.wav was found and muxed
    audio = decode_audio(out)
    assert len(audio) == pytest.approx(2.0 * 16000, rel=0.05)
    spectrum = np.abs(np.fft.rfft(audio))
    assert np.fft.rfftfreq(len(audio), 1 / 16000)[spectrum.argmax()] == pytest.approx(440.0, abs=2.0)

    frames = np.stack([f for f in iio.imiter(out)])
    assert frames.shape == (60, 240, w, 3)
    ink = frames.mean(axis=-1) < 200
    assert ink.mean() > 0.02                                  # a figure is drawn...
    assert np.abs(frames[0].astype(int) - frames[20]).mean() > 0.5  # ... and it moves

    g = iio.imread(gif, index=None)
    assert g.ndim == 4 and g.shape[0] == 20 and g.shape[2] == 200  # 2 s at 10 fps, 200 px wide
    assert sorted(p.name for p in out.parent.iterdir()) == ["take.gif", "take.mp4"]  # no temp files


def test_side_by_side_panels_and_explicit_wav(clip: Path, tmp_path: Path) -> None:
    other = tmp_path / "gen.bvh"
    write_humanoid_bvh(other, 1.0)           # shorter: holds its last pose
    wav = tmp_path / "voice.wav"
    write_tone(wav, 3.0, freq=300.0)
    out = tmp_path / "sbs.mp4"
    R.render([clip, other, clip], out, wav=wav, labels=["ground truth", "generated", "mismatched"], fps=20,
             seconds=1.5, height=200, gif=None, gif_fps=10.0, gif_width=480, gif_seconds=6.0)
    frame = iio.imread(out, index=10)
    assert frame.shape[0] == 200
    # Three panels of two views each: every sixth of the width holds a figure.
    sixths = np.array_split(frame.mean(axis=-1) < 200, 6, axis=1)
    assert all(strip[40:].mean() > 0.01 for strip in sixths), [strip[40:].mean() for strip in sixths]
    assert imageio_ffmpeg.count_frames_and_secs(str(out))[0] == 30  # capped at 1.5 s
    audio = decode_audio(out)
    assert len(audio) == pytest.approx(1.5 * 16000, rel=0.05)       # trimmed to the video
    spectrum = np.abs(np.fft.rfft(audio))
    assert np.fft.rfftfreq(len(audio), 1 / 16000)[spectrum.argmax()] == pytest.approx(300.0, abs=2.0)


def test_mute_gives_video_only(clip: Path, tmp_path: Path) -> None:
    out = tmp_path / "mute.mp4"
    render_main([f"clips=[{clip}]", f"out={out}", "mute=true", "seconds=0.5", "fps=10", "height=120"])
    streams = probe(out)
    assert "Video:" in streams and "Audio:" not in streams


def test_end_sites_and_fingers_are_drawn(clip: Path) -> None:
    c = R.load_clip(clip)
    assert c.points.shape == (120, 29 + 9 + 1, 3)        # 29 joints + 9 end sites + the head ball's centre
    assert c.parts.count("fingers") == 8 + 6             # 4 finger joints + 3 fingertips per hand
    head_top = c.points[0, 29]                           # first end site in joint order: the head's
    assert head_top[1] == pytest.approx(95 + 10 + 15 + 25 + 10 + 18)
    assert c.head == 38 and c.points[0, c.head, 1] == pytest.approx(95 + 10 + 15 + 25 + 10 + 9)
    assert c.sides.count("left") == c.sides.count("right") == 8 + 3 + 4 + 1  # arm, fingertips, leg, toe tip


@pytest.mark.parametrize("problem", ["malformed", "missing", "bad_wav", "missing_wav", "not_mp4"])
def test_bad_input_is_one_line_and_leaves_no_output(problem: str, clip: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "res" / "x.mp4"
    args = [f"clips={clip}", f"out={out}", f"gif={tmp_path / 'res' / 'x.gif'}"]
    if problem == "malformed":
        bad = tmp_path / "bad.bvh"
        bad.write_text(clip.read_text().replace("Frame Time", "Frame Tim", 1))
        args[0] = f"clips={bad}"
        culprit = bad
    elif problem == "missing":
        culprit = tmp_path / "nope.bvh"
        args[0] = f"clips={culprit}"
    elif problem == "bad_wav":
        culprit = tmp_path / "noise.wav"
        culprit.write_bytes(b"RIFF not really a wave file")
        args += [f"wav={culprit}"]
    elif problem == "missing_wav":
        culprit = tmp_path / "gone.wav"
        args += [f"wav={culprit}"]
    else:
        out = tmp_path / "res" / "x.avi"
        culprit = out
        args[1] = f"out={out}"
    with pytest.raises(SystemExit) as exc:
        render_main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and str(culprit) in err[0]
    assert not (tmp_path / "res").exists() or not any((tmp_path / "res").iterdir())


def test_blitted_frames_equal_full_redraws(clip: Path) -> None:
    """Each frame restores the static background and paints only the figures and the clock: the pixels of
    redrawing the whole figure, byte for byte (two panels, so the layers of both overlap the labels)."""
    clips = [R.load_clip(clip, "a"), R.load_clip(clip, "b")]
    t = np.arange(20) / 30.0
    index = [np.minimum(np.round(t * c.fps).astype(int), c.points.shape[0] - 1) for c in clips]
    scene = R._Scene(clips, index, 240, 30.0)
    blitted = [scene.draw(k, t[k]) for k in range(len(t))]
    for a in scene.artists:
        a["lines"].set_animated(False)
    scene.clock.set_animated(False)
    for k in range(len(t)):
        scene.draw(k, t[k])
        scene.canvas.draw()
        assert bytes(scene.canvas.buffer_rgba()) == blitted[k], k
    assert len(set(blitted)) > 10  # the figure moves
