"""Streaming generation speed: `python benchmarks/stream.py [--model tiny|zeggs] [--precision fp32|bf16|int8]`.

A random-weight model of conf/model/<model>.yaml on the 75-joint ZEGGS skeleton streams 30 s of synthetic
speech (16 kHz) in 20 ms chunks, fed as fast as it is generated, on 1 and then 2 threads. Per chunk the latency
is the time from the chunk's arrival (the push) to its poses (features, speech encoder, decoder, decoded local
transforms, blend-in): what comes on top of `lookahead_ms`, the stated latency floor of the features and the
speech encoder. `realtime_factor` is seconds of audio per second of generation (`realtime_factor_cpu` per
second of the process's CPU time, which another process on a shared core does not inflate). Prints key=value lines
(medians over repeats; `_1thread` for one thread); the machine's load average is printed beside them.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pipeline.config import compose  # noqa: E402
from pipeline.data.zeggs_skeleton import zeggs_skeleton  # noqa: E402
from pipeline.generation.generator import Generator, generate_options  # noqa: E402
from pipeline.generation.streaming import StreamingGenerator, stream_styles  # noqa: E402
from pipeline.model.zeggs import build_model  # noqa: E402
from pipeline.motion.features import extract  # noqa: E402


def speech_like(seconds: float, sr: int, seed: int) -> np.ndarray:
    """Syllable-rate bursts of a voiced tone plus noise (the features' cost does not depend on the content)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * sr)) / sr
    env = np.clip(np.sin(2 * np.pi * 4.0 * t), 0, None) ** 2
    return (0.3 * env * (np.sin(2 * np.pi * 180 * t) + 0.3 * rng.standard_normal(t.size))).astype(np.float32)


def checkpoint(model_name: str, folder: Path) -> Path:
    """A random-weight checkpoint of conf/model/<model_name>.yaml on the ZEGGS skeleton."""
    cfg = OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "model" / f"{model_name}.yaml"))
    sk = zeggs_skeleton(100.0)
    torch.manual_seed(0)
    model = build_model(cfg, n_joints=sk.num_joints, audio_dim=81).eval()
    # statistics around the rest pose (every rotation the identity), so that the mean pose is a valid one
    frames = 8
    quats = np.zeros((frames, sk.num_joints, 4))
    quats[..., 0] = 1.0
    rest = extract(quats, np.broadcast_to(sk.offsets, (frames, sk.num_joints, 3)).copy(), sk.parents,
                   list(sk.names), 1.0 / 60.0).anim[0]
    y = model.layout.output_dim
    model.set_stats({"anim_input_mean": rest, "anim_input_std": np.ones_like(rest), "anim_output_mean": rest[:y],
                     "anim_output_std": np.ones(y), "audio_input_mean": np.zeros(81), "audio_input_std": np.ones(81)})
    with torch.no_grad():  # a zero-initialised output layer would make every pose the mean one
        model.generator.decoder.out.weight.normal_(0.0, 0.002)
    path = folder / "checkpoint.pt"
    torch.save({"model": model.state_dict(), "model_cfg": {**cfg, "n_joints": sk.num_joints, "audio_dim": 81,
                                                           "dt": 1.0 / 60.0},
                "skeleton": {"names": list(sk.names), "parents": sk.parents.tolist(),
                             "offsets": sk.offsets.tolist()},
                # the feature settings training stores with a model: those of conf/
                "audio": OmegaConf.to_container(compose().audio),
                "features": OmegaConf.to_container(compose().features)},
               path)
    return path


def run_once(gen: Generator, x: np.ndarray, sr: int, chunk: int) -> tuple[list[float], float, float]:
    """Stream `x`; per-chunk latencies (s), the total wall time and the process CPU time (s)."""
    post = [gen.posterior(np.zeros(gen.model.style_dim, np.float32))]
    sched, rng = stream_styles(gen, post, 1.0, 0, None, None, 1.0, None, None, 0.0)
    sg = StreamingGenerator(gen, sched, gen.first_pose("mean", post), sr, 1.0, None,
                            float(gen.cfg.generate.blend_in_seconds), rng, 1.0)
    lat = []
    c0, t0 = time.process_time(), time.perf_counter()
    for i in range(0, len(x), chunk):
        t = time.perf_counter()
        sg.push(x[i: i + chunk])
        lat.append(time.perf_counter() - t)
    sg.finish()
    return lat, time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    """Run the benchmark and print key=value lines."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="tiny", help="conf/model/<name>.yaml (tiny: the default pipeline's)")
    ap.add_argument("--precision", default="fp32", choices=("fp32", "bf16", "int8"))
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--chunk-ms", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_flush_denormal(True)  # as the generation CLI does
    sr = 16000
    x = speech_like(args.seconds, sr, 0)
    chunk = int(round(args.chunk_ms * sr / 1e3))
    print(f"model={args.model}")
    print(f"precision={args.precision}")
    print(f"chunk_ms={args.chunk_ms:g}")
    print(f"loadavg_1min_start={os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        gen = Generator(None, generate_options([f"checkpoint={checkpoint(args.model, Path(tmp))}",
                                                f"precision={args.precision}"]))
        for threads, suffix in ((1, "_1thread"), (2, "")):
            torch.set_num_threads(threads)
            run_once(gen, x[: sr * 2], sr, chunk)  # warm-up (allocator, oneDNN kernels)
            p50, p99, rtf, rtf_cpu = [], [], [], []
            for _ in range(args.repeats):
                lat, total, cpu = run_once(gen, x, sr, chunk)
                p50.append(np.percentile(lat, 50))
                p99.append(np.percentile(lat, 99))
                rtf.append(args.seconds / total)
                rtf_cpu.append(args.seconds / cpu)
            if suffix == "_1thread":
                post = [gen.posterior(np.zeros(gen.model.style_dim, np.float32))]
                sched, _ = stream_styles(gen, post, 1.0, 0, None, None, 1.0, None, None, 0.0)
                sg = StreamingGenerator(gen, sched, gen.first_pose("mean", post), sr, 1.0, None, 0.3, None,
                                        1.0)
                print(f"lookahead_ms={sg.lookahead_ms:.1f}")
            print(f"latency_ms_p50{suffix}={1e3 * statistics.median(p50):.3f}")
            print(f"latency_ms_p99{suffix}={1e3 * statistics.median(p99):.3f}")
            print(f"realtime_factor{suffix}={statistics.median(rtf):.1f}")
            # per second of the process's CPU time: what a busy machine leaves of the wall-clock figure
            print(f"realtime_factor_cpu{suffix}={statistics.median(rtf_cpu):.1f}")
    print(f"loadavg_1min_end={os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
