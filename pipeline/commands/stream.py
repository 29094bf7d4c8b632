"""Stream an audio file through the streaming generator as if it were live (docs/streaming.md).

    python -m pipeline.commands.stream speech=talk.wav style=happy.bvh out=talk_happy.bvh [chunk_ms=20 realtime=true
        send=udp://127.0.0.1:9000 loudness=file|prefix|off calibrate_seconds=3 ...every generate option]

Writes the BVH (with the WAV and the style embedding beside it, as `pipeline.commands.generate` does), prints the
lookahead, the latency percentiles (a chunk's arrival to its poses, beyond the lookahead) and the real-time
factor as key=value lines, and optionally sends each pose to a loopback UDP port as it is made
(`pipeline.generation.pose_packets`; receive with `python -m pipeline.commands.stream_client`).
"""
from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np
from omegaconf import DictConfig, OmegaConf

from pipeline import audio as audio_mod
from pipeline.cli import entry_point
from pipeline.config import CONF_DIR, compose, plain, split_overrides, take_args
from pipeline.errors import UserError
from pipeline.generation.generator import Generator, Result, _as_list, generate_options, set_threads, style_frame_ranges
from pipeline.generation import pose_packets as pk
from pipeline.generation.streaming import Frames, StreamingGenerator, StyleSchedule, file_gain, stream_styles

log = logging.getLogger(__name__)

STREAM_CONF = CONF_DIR / "stream" / "default.yaml"
LOUDNESS = ("file", "prefix", "off")


def stream_config(argv: Sequence[str]) -> DictConfig:
    """`generate` (the generation options, conf/generate/) and `stream` (conf/stream/default.yaml): the keys of
    either are given bare, in Hydra's grammar; `generate=NAME` picks the generation options' file."""
    stream_keys = list(OmegaConf.load(STREAM_CONF))
    mine, rest = split_overrides(argv, stream_keys)
    own, rest = take_args(rest, ["generate"])
    g = generate_options(rest, str(own.get("generate", "default")))
    s = compose(mine, config_name="default", config_dir=CONF_DIR / "stream")
    return OmegaConf.create({"generate": OmegaConf.to_container(g), "stream": OmegaConf.to_container(s)})


def percentile_ms(values: Sequence[float], q: float) -> float:
    """The q-th percentile of durations in seconds, in ms."""
    return float(1e3 * np.percentile(np.asarray(values, dtype=np.float64), q)) if len(values) else float("nan")


class _Collect:
    """Generated frames, concatenated at the end (the stream itself holds none of them)."""

    def __init__(self) -> None:
        self.parts: list[Frames] = []

    def add(self, frames: Frames) -> None:
        if frames.n:
            self.parts.append(frames)

    def field(self, name: str) -> np.ndarray:
        return np.concatenate([getattr(p, name) for p in self.parts])


def _send_frames(sender: pk.Sender | None, frames: Frames, fps: float, hips: int) -> None:
    if sender is None:
        return
    for k in range(frames.n):
        f = frames.start + k
        sender.send(pk.frame_packet(f, f / fps, time.time(), frames.root_pos[k], frames.root_rot[k],
                                    frames.positions[k, hips], frames.quats[k]))


def warm_up(gen: Generator, sample_rate: int, chunk: int) -> None:
    """Stream half a second of silence once, untimed: the first push would otherwise pay for librosa's lazy
    imports and the first-call set-up of the torch kernels (seconds), as an engine primes a stream."""
    sched = StyleSchedule(np.zeros(gen.model.style_dim, np.float32), 0)
    sg = StreamingGenerator(gen, sched, gen.model.anim_output_mean.numpy(), sample_rate, 1.0, None, 0.0, None, 1.0)
    silence = np.zeros(max(chunk, sample_rate // 2), np.float32)
    for i in range(0, len(silence), chunk):
        sg.push(silence[i: i + chunk])
    sg.finish()


def run(cfg: DictConfig) -> dict[str, float]:
    """Stream `cfg.generate.speech` chunk by chunk; write the BVH; return the figures printed by `main`."""
    g, s = cfg.generate, cfg.stream
    for key, hint in (("speech", "speech=talk.wav"), ("out", "out=result.bvh"),
                      ("style", "style=clip.bvh, an embedding .npy or a label")):
        if g[key] is None:
            raise UserError(f"no {key} given ({hint})")
    if g.batch is not None or int(g.samples) != 1:
        raise UserError("the stream command makes one take: batch and samples > 1 are for pipeline.commands.generate")
    if str(s.loudness) not in LOUDNESS:
        raise UserError(f"loudness must be one of {', '.join(LOUDNESS)}, got {s.loudness!r}")
    chunk_ms = float(s.chunk_ms)
    if not chunk_ms > 0:
        raise UserError(f"chunk_ms must be positive, got {s.chunk_ms}")
    if Path(str(g.out)).suffix.lower() != ".bvh":
        raise UserError("output must be a .bvh path", g.out)
    sender = pk.Sender(str(s.send)) if s.send is not None else None  # refuses non-loopback before any work
    gen = Generator(None, g)
    items = _as_list(g.style)
    ranges = style_frame_ranges(g.frames, len(items))
    posteriors = [gen.posterior(item, r) for item, r in zip(items, ranges)]
    comp = g.pca.component
    pca = gen.pca(g.pca.bank) if comp is not None else None
    temperature, seed = float(g.temperature), int(g.seed)
    sched, rng = stream_styles(gen, posteriors, temperature, seed, plain(g.weights), plain(g.transitions),
                               float(g.blend_seconds), pca, comp, float(g.pca.amount))
    x, sr = audio_mod.read_audio(g.speech)
    gain = {"file": lambda: file_gain(str(g.speech), gen.cfg.audio), "prefix": lambda: None, "off": lambda: 1.0}[
        str(s.loudness)]()
    sg = StreamingGenerator(gen, sched, gen.first_pose(g.first_pose, posteriors), sr, gain,
                            float(s.calibrate_seconds), float(g.blend_in_seconds), rng, temperature)
    template = next((p.example.bvh for p in posteriors if p.example is not None), None)
    if sender is not None:
        sk = gen.skeleton
        offsets = template.offsets if template is not None else sk.offsets
        sender.send(pk.json_packet(pk.SKELETON, 0, 0.0, time.time(), {
            "names": list(sk.names), "parents": [int(p) for p in sk.parents],
            "offsets": np.asarray(offsets, float).tolist(), "fps": gen.fps, "hips": gen.hips,
            "lookahead_ms": sg.lookahead_ms, "rotation_order": "wxyz"}))
    chunk = max(1, int(round(chunk_ms * sr / 1e3)))
    warm_up(gen, sr, chunk)
    out = _Collect()
    latency, busy = [], 0.0
    t0 = time.perf_counter()
    try:
        for i in range(0, len(x) + 1, chunk):
            end = min(len(x), i + chunk)
            last = end >= len(x)
            arrival = t0 + end / sr if s.realtime else time.perf_counter()
            if s.realtime:
                time.sleep(max(0.0, arrival - time.perf_counter()))
            start = time.perf_counter()
            frames = sg.push(x[i:end])
            if last:  # the end of the file: the right edge of every window is known now
                out.add(frames)
                _send_frames(sender, frames, gen.fps, gen.hips)
                frames = sg.finish()
            out.add(frames)
            _send_frames(sender, frames, gen.fps, gen.hips)
            done = time.perf_counter()
            latency.append(done - max(arrival, t0))
            busy += done - start
            if last:
                break
        n = sg.frames_out
        if sender is not None:
            sender.send(pk.json_packet(pk.END, n, n / gen.fps, time.time(), {"frames": n}))
    finally:
        if sender is not None:
            sender.close()
    style = out.field("style")
    embedding = style[0] if np.all(style == style[:1]) else style
    res = Result(out.field("pose"), out.field("root_pos"), out.field("root_rot"), out.field("quats"),
                 out.field("positions"), embedding, seed, template)
    paths = gen.write([res], g.out, g.speech)
    log.info("wrote %s", paths[0])
    return {"frames": float(n), "chunk_ms": 1e3 * chunk / sr, "lookahead_ms": sg.lookahead_ms,
            "latency_ms_p50": percentile_ms(latency, 50), "latency_ms_p90": percentile_ms(latency, 90),
            "latency_ms_p99": percentile_ms(latency, 99), "latency_ms_max": percentile_ms(latency, 100),
            "realtime_factor": (len(x) / sr) / max(busy, 1e-9)}


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """`python -m pipeline.commands.stream key=value ...` (see the module docstring)."""
    cfg = stream_config(sys.argv[1:] if argv is None else argv)
    set_threads(cfg.generate.threads)
    for key, value in run(cfg).items():
        print(f"{key}={value:.0f}" if key == "frames" else f"{key}={value:.3f}")


if __name__ == "__main__":
    main()
