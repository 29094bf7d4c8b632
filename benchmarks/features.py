"""Benchmark of the `features` stage on the 135-minute synthetic corpus (mirroring on), and BVH I/O.

Prints key=value lines: features_s, features_frames_per_s, bvh_read_s, bvh_write_s (medians).
Usage: python benchmarks/features.py [--repeats N] [--keep DIR]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from omegaconf import OmegaConf

from pipeline.config import compose
from pipeline.data import featurize
from pipeline.motion.bvh_bench import benchmark_io


def main() -> None:
    """Synthesize the full corpus once (not timed), then time the features stage and BVH read/write."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--synth", default="full", help="synth config group to benchmark on")
    parser.add_argument("--keep", type=Path, default=None, help="work folder to keep (reused if present)")
    args = parser.parse_args()

    work = args.keep or Path(tempfile.mkdtemp(prefix="bench_features_"))
    work.mkdir(parents=True, exist_ok=True)
    cfg = compose([f"synth={args.synth}"])
    (work / "params.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    plain = OmegaConf.to_container(cfg, resolve=True)
    manifest = work / plain["paths"]["processed"] / "manifest.csv"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    if not manifest.exists():
        for module in ("pipeline.stages.synthesize", "pipeline.stages.ingest"):
            subprocess.run([sys.executable, "-m", module], cwd=work, check=True, env=env)

    times, frames = [], 0
    cwd = os.getcwd()
    os.chdir(work)
    try:
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            table = featurize.build(plain, manifest, work / plain["paths"]["processed"] / "features")
            times.append(time.perf_counter() - t0)
            frames = int(table["stop"].iloc[-1])
    finally:
        os.chdir(cwd)
    io = benchmark_io()
    median = statistics.median(times)
    print(f"features_s={median:.2f}")
    print(f"features_frames_per_s={frames / median:.0f}")
    print(f"bvh_read_s={io['bvh_read_s']:.3f}")
    print(f"bvh_write_s={io['bvh_write_s']:.3f}")


if __name__ == "__main__":
    main()
