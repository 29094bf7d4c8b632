"""Preview renderer: any BVH (+ its WAV) to an MP4 with sound and a GIF thumbnail, as a thick stick figure.

Each clip is one labelled panel with a front and a side view; several clips play side by side (e.g. ground
truth | generated | mismatched). Frames come from one reused matplotlib (Agg) figure whose artists are
updated in place, piped as raw RGBA to the ffmpeg binary that imageio-ffmpeg ships.

The command is `python -m pipeline.commands.render clips=[A.bvh,B.bvh] out=OUT.mp4 ...` (conf/render/).
"""
from __future__ import annotations

import logging
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from pipeline.errors import UserError
from pipeline.motion import rotations as rot
from pipeline.motion.bvh import bvh_to_local, read_bvh
from pipeline.motion.kinematics import fk
from pipeline.io import atomic_path
from pipeline.motion.skeleton import body_part_of, side_of

log = logging.getLogger(__name__)

# Limb thickness as a fraction of the body's height, so any skeleton scale (cm, inches, m) looks the same.
THICKNESS = {"spine_head": 0.075, "legs": 0.06, "arms": 0.045, "hands": 0.035, "fingers": 0.012}
HEAD_DIAMETER = 0.13
JOINT_SCALE = 1.1           # joint dots are a little wider than their limb
FAR_FADE = 0.45             # a limb FADE_DEPTH behind the nearest is blended this much towards white (depth cue)
FADE_DEPTH = 0.3            # as a fraction of the body's height
SIDE_COLOURS = {"left": (0.80, 0.29, 0.33), "right": (0.18, 0.49, 0.67), None: (0.30, 0.34, 0.40)}
VIEWS = (("front", 0, 2), ("side", 2, 0))   # (title, screen-x axis, depth axis); y is up in both
MIN_ASPECT, MAX_ASPECT = 0.55, 1.3   # width / height of one view, fitted to the widest pose in between


@dataclass
class Clip:
    """A clip ready to draw: global positions of joints and end sites, and how they connect."""

    label: str
    points: np.ndarray       # (F, P, 3) joints then end sites
    parents: np.ndarray      # (P,) parent point, -1 for the root
    parts: list[str]         # body part of each point
    sides: list[str | None]  # left/right/None of each point
    head: int | None         # index of the head joint, drawn as a ball
    fps: float


def load_clip(path: str | Path, label: str | None = None) -> Clip:
    """Read a BVH and run forward kinematics to global joint and end-site positions."""
    path = Path(path)
    if not path.is_file():
        raise UserError("no such BVH file", path)
    bvh = read_bvh(path)
    if bvh.motion.shape[0] == 0:
        raise UserError("BVH has no frames", path)
    quats, local_pos = bvh_to_local(bvh)
    gq, gp = fk(quats, local_pos, bvh.parents)
    names, parents = list(bvh.names), [int(p) for p in bvh.parents]
    parts = body_part_of(names, parents)
    sides = [side_of(n) for n in names]
    extra = []
    for j, off in sorted(bvh.end_sites.items()):
        extra.append(gp[:, j] + rot.quat_rotate(gq[:, j], np.broadcast_to(np.asarray(off, float), gp[:, j].shape)))
        parents.append(j)
        parts.append(parts[j])
        sides.append(sides[j])
    head = next((j for j, n in enumerate(names) if n.split(":")[-1].lower() == "head"), None)
    if head is not None:
        # The head ball sits between the head joint (skull base) and its child or end site (crown).
        child = next((k for k, p in enumerate(parents) if p == head), None)
        crown = (gp[:, child] if child < len(names) else extra[child - len(names)]) if child is not None else None
        if crown is not None:
            extra.append(0.5 * (gp[:, head] + crown))
            parents.append(head)
            parts.append("spine_head")
            sides.append(None)
            head = len(parents) - 1
    points = np.concatenate([gp] + [e[:, None] for e in extra], axis=1) if extra else gp
    return Clip(label or path.stem, points, np.array(parents), parts, sides, head, 1.0 / bvh.frame_time)


def _check_wav(path: Path) -> None:
    import soundfile

    if not path.is_file():
        raise UserError("no such audio file", path)
    try:
        soundfile.info(str(path))
    except Exception as err:  # soundfile raises several types for unreadable files
        raise UserError(f"unreadable audio file ({str(err).splitlines()[0]})", path) from None


def _camera_track(root: np.ndarray, slack: float, fps: float) -> np.ndarray:
    """Horizontal camera centre per output frame: fixed when the root stays within `slack` of its mean (so
    sway stays visible), otherwise following the root smoothed over about a second (a clip that travels)."""
    from scipy.ndimage import gaussian_filter1d

    if np.ptp(root) <= 2 * slack:
        return np.full_like(root, root.mean(), dtype=np.float64)
    return gaussian_filter1d(root.astype(np.float64), sigma=fps, mode="nearest")


class _Scene:
    """One figure with a front and a side view per clip; artists are created once and updated per frame."""

    def __init__(self, clips: Sequence[Clip], frames: Sequence[np.ndarray], height: int, fps: float) -> None:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.clips, self.frames = clips, frames
        n = len(clips)
        dpi = 100
        title_px, foot_px = 0.09 * height, 0.05 * height
        view_h = height - title_px - foot_px
        # One vertical span for every clip, so that the panels share a scale and can be compared.
        span = 1.12 * max(max(np.ptp(c.points[..., 1]) for c in clips), 1e-6)
        tracks = [[_camera_track(c.points[f, 0, sx], 0.3 * span, fps) for _, sx, _ in VIEWS]
                  for c, f in zip(clips, frames)]
        reach = max(np.abs(c.points[f][:, :, sx] - tr[v][:, None]).max()
                    for c, f, tr in zip(clips, frames, tracks) for v, (_, sx, _) in enumerate(VIEWS))
        aspect = float(np.clip(2.2 * reach / span, MIN_ASPECT, MAX_ASPECT))
        view_w = aspect * view_h
        width = int(np.ceil(2 * n * view_w / 2) * 2)
        self.size = (width, int(np.ceil(height / 2) * 2))  # yuv420p wants even sizes
        self.fig = Figure(figsize=(self.size[0] / dpi, self.size[1] / dpi), dpi=dpi, facecolor="white")
        self.canvas = FigureCanvasAgg(self.fig)
        W, H = self.size
        pt_per_unit = view_h / span * 72.0 / dpi
        self.artists = []
        for i, clip in enumerate(clips):
            ground = clip.points[..., 1].min()
            ylim = (ground - 0.05 * span, ground + 0.95 * span)
            body = max(np.ptp(clip.points[0, :, 1]), 1e-6)
            bones = np.flatnonzero(clip.parents >= 0)
            if clip.head is not None:
                # The head is one ball; bones above the skull base would only poke through it.
                skull = clip.parents[clip.head]
                bones = bones[(clip.parents[bones] != skull) & (clip.parents[bones] != clip.head)]
            widths = np.array([THICKNESS[clip.parts[b]] for b in bones]) * body * pt_per_unit
            colours = np.array([SIDE_COLOURS[clip.sides[b]] for b in bones])
            dots = np.arange(clip.points.shape[1])
            if clip.head is not None:
                skull = clip.parents[clip.head]
                dots = dots[(clip.parents != skull) | (dots == clip.head)]  # no crown dot poking out of the ball
            dot_w = np.array([THICKNESS[p] for p in clip.parts]) * JOINT_SCALE * body * pt_per_unit
            dot_c = np.array([SIDE_COLOURS[s] for s in clip.sides]) * 0.8
            if clip.head is not None:
                dot_w[clip.head] = HEAD_DIAMETER * body * pt_per_unit
                dot_c[clip.head] = SIDE_COLOURS[None]
            self.fig.text((2 * i + 1) * view_w / W, 1 - 0.5 * title_px / H, clip.label, ha="center", va="center",
                          fontsize=max(8, 0.045 * height), weight="bold")
            for v, (vname, sx, depth_axis) in enumerate(VIEWS):
                ax = self.fig.add_axes(((2 * i + v) * view_w / W, foot_px / H, view_w / W, view_h / H))
                ax.set_axis_off()
                half = 0.5 * span * aspect
                sign = -1.0 if vname == "side" else 1.0  # camera on +x looking at -x: screen right is -z
                ax.set_xlim(-half, half)
                ax.set_ylim(*ylim)
                ax.axhline(ground, color="0.75", lw=max(1.0, 0.004 * height))
                # below the figure (zorder 1 < the lines' 2): a full draw then paints what the blit below does
                ax.text(0.03, 0.97, vname, transform=ax.transAxes, fontsize=max(6, 0.03 * height), color="0.5",
                        va="top", zorder=1)
                lines = LineCollection([], capstyle="round", joinstyle="round", animated=True)
                ax.add_collection(lines)
                self.artists.append(dict(clip=i, lines=lines, sx=sx, sign=sign, depth=depth_axis, bones=bones,
                                         centre=tracks[i][v],
                                         widths=np.concatenate([widths, dot_w[dots]]), depth_scale=FADE_DEPTH * body,
                                         dot_len=1.0 * span / view_h,
                                         colours=np.concatenate([colours, dot_c[dots]]), dots=dots, ax=ax))
        self.clock = self.fig.text(0.995, 0.5 * foot_px / H, "", fontsize=max(6, 0.03 * height), color="0.4",
                                   va="center", ha="right", animated=True)
        # Titles, ground lines and labels never change: drawn once, then each frame restores them and
        # paints only the figures and the clock (matplotlib's blitting; a full redraw re-lays out every text).
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def draw(self, k: int, t: float) -> bytes:
        """Pose every view at output frame k (time t); return the RGBA pixels."""
        for a in self.artists:
            clip = self.clips[a["clip"]]
            p = clip.points[self.frames[a["clip"]][k]]
            xy = np.stack([a["sign"] * (p[:, a["sx"]] - a["centre"][k]), p[:, 1]], axis=-1)
            depth = p[:, a["depth"]]  # larger is nearer the camera in both views
            b = a["bones"]
            # Joints are near-zero-length segments with round caps: they then share the painter's order
            # with the limbs, so a far elbow hides behind a near torso.
            # (one pixel long: anything shorter is dropped by Agg)
            eps = np.array([a["dot_len"], 0.0])
            segs = np.concatenate([np.stack([xy[clip.parents[b]], xy[b]], axis=1),
                                   np.stack([xy[a["dots"]], xy[a["dots"]] + eps], axis=1)])
            d = np.concatenate([0.5 * (depth[clip.parents[b]] + depth[b]), depth[a["dots"]]])
            order = np.argsort(d, kind="stable")   # far (small depth) first
            far = np.clip((d.max() - d) / a["depth_scale"], 0.0, 1.0)
            col = a["colours"] + (1.0 - a["colours"]) * (FAR_FADE * far)[:, None]
            a["lines"].set_segments(segs[order])
            a["lines"].set_linewidth(a["widths"][order])
            a["lines"].set_color(col[order])
        self.clock.set_text(f"{t:5.2f} s")
        self.canvas.restore_region(self.background)
        for a in self.artists:
            a["ax"].draw_artist(a["lines"])
        self.fig.draw_artist(self.clock)
        return bytes(self.canvas.buffer_rgba())


def _ffmpeg() -> str:
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True)
    if proc.returncode != 0:
        tail = proc.stderr.decode(errors="replace").strip().splitlines()[-3:]
        raise RuntimeError(f"ffmpeg failed while {what}: {' | '.join(tail)}")


def render(bvhs: Sequence[str | Path], out: str | Path, wav: str | Path | None = None, gif: str | Path | None = None,
           labels: Sequence[str] | None = None, *, fps: float, seconds: float | None, height: int, gif_fps: float,
           gif_width: int, gif_seconds: float | None, auto_wav: bool = True) -> Path:
    """Render one or more BVH clips side by side to `out` (.mp4, with the audio of `wav`) and optionally a GIF.

    The first clip sets the duration (capped at `seconds`); `wav` defaults to the first BVH's sibling .wav
    when `auto_wav`. Outputs appear only when complete. The video settings have no defaults here: they come
    from conf/render/default.yaml (the command) or `evaluate.previews.video` (the evaluate stage's previews).
    """
    out = Path(out)
    if out.suffix.lower() != ".mp4":
        raise UserError("output must end in .mp4", out)
    if gif is not None and Path(gif).suffix.lower() != ".gif":
        raise UserError("GIF output must end in .gif", gif)
    if labels is not None and len(labels) != len(bvhs):
        raise UserError(f"{len(labels)} labels for {len(bvhs)} clips")
    if fps <= 0 or height < 64 or (seconds is not None and seconds <= 0):
        raise UserError(f"need fps > 0, seconds > 0 and height >= 64, got fps={fps}, seconds={seconds}, "
                        f"height={height}")
    if wav is None and auto_wav and Path(bvhs[0]).with_suffix(".wav").is_file():
        wav = Path(bvhs[0]).with_suffix(".wav")
    if wav is not None:
        wav = Path(wav)
        _check_wav(wav)
    clips = [load_clip(p, None if labels is None else labels[i]) for i, p in enumerate(bvhs)]

    duration = clips[0].points.shape[0] / clips[0].fps
    if seconds is not None:
        duration = min(duration, seconds)
    n_frames = max(1, int(np.floor(duration * fps + 1e-9)))
    t = np.arange(n_frames) / fps
    # Nearest source frame per output frame; a shorter clip holds its last pose.
    index = [np.minimum(np.round(t * c.fps).astype(int), c.points.shape[0] - 1) for c in clips]

    scene = _Scene(clips, index, height, fps)
    w, h = scene.size
    log.info("rendering %d frames at %g fps, %dx%d, %d panel(s) -> %s", n_frames, fps, w, h, len(clips), out)
    with atomic_path(out) as tmp_mp4:
        cmd = [_ffmpeg(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{w}x{h}",
               "-r", f"{fps}", "-i", "-"]
        if wav is not None:
            cmd += ["-i", str(wav), "-map", "0:v", "-map", "1:a", "-c:a", "aac", "-b:a", "128k"]
        cmd += ["-c:v", "libx264", "-preset", "veryfast", "-crf", "23", "-pix_fmt", "yuv420p",
                "-t", f"{n_frames / fps:.6f}", "-movflags", "+faststart", str(tmp_mp4)]
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        from tqdm import tqdm

        try:
            for k in tqdm(range(n_frames), desc=f"render {out.name}", unit="frame", leave=False,
                          disable=n_frames < 120):
                proc.stdin.write(scene.draw(k, t[k]))
            proc.stdin.close()
        except BrokenPipeError:
            pass
        err = proc.stderr.read().decode(errors="replace")
        if proc.wait() != 0:
            raise RuntimeError(f"ffmpeg failed while encoding {out}: {' | '.join(err.strip().splitlines()[-3:])}")
        if gif is not None:
            gif = Path(gif)
            with atomic_path(gif) as tmp_gif:
                filt = (f"fps={gif_fps},scale={gif_width}:-2:flags=lanczos,split[a][b];"
                        "[a]palettegen=max_colors=64[p];[b][p]paletteuse=dither=bayer")
                gcmd = [_ffmpeg(), "-y", "-loglevel", "error", "-i", str(tmp_mp4)]
                if gif_seconds is not None:
                    gcmd += ["-t", f"{gif_seconds}"]
                _run(gcmd + ["-vf", filt, "-loop", "0", str(tmp_gif)], f"writing {gif}")
    return out
