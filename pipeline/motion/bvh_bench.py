"""A random BVH take in the ZEGGS channel layout (for tests, fuzzing and benchmarks) and read/write timings on it."""
from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline.motion.bvh import BVH, read_bvh, write_bvh


def synthetic_bvh(n_joints: int = 75, n_frames: int = 10_000, seed: int = 0, fps: float = 60.0) -> BVH:
    """A random tree skeleton in the ZEGGS channel layout with smooth random motion (for benchmarks and tests)."""
    rng = np.random.default_rng(seed)
    parents = np.full(n_joints, -1, dtype=np.int64)
    for j in range(1, n_joints):
        parents[j] = rng.integers(max(0, j - 4), j)
    # make the order depth-first: reorder by a DFS over the random tree
    children = [[] for _ in range(n_joints)]
    for j in range(1, n_joints):
        children[parents[j]].append(j)
    order, stack = [], [0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children[j]))
    new_index = np.empty(n_joints, dtype=np.int64)
    new_index[order] = np.arange(n_joints)
    parents = np.array([-1] + [new_index[parents[j]] for j in order[1:]], dtype=np.int64)
    offsets = rng.normal(0.0, 10.0, (n_joints, 3))
    t = np.arange(n_frames)[:, None] / fps
    freq = rng.uniform(0.1, 2.0, (1, n_joints * 3))
    phase = rng.uniform(0, 2 * np.pi, (1, n_joints * 3))
    euler = 60.0 * np.sin(2 * np.pi * freq * t + phase)
    root = np.cumsum(rng.normal(0, 0.5, (n_frames, 3)), axis=0) + [0.0, 90.0, 0.0]
    channels = [["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"]] + [
        ["Zrotation", "Yrotation", "Xrotation"] for _ in range(n_joints - 1)
    ]
    motion = np.concatenate([root, euler], axis=1)
    leaves = [j for j in range(n_joints) if not children[order[j]]]
    end_sites = {j: rng.normal(0.0, 5.0, 3) for j in leaves}
    return BVH([f"Joint{j}" for j in range(n_joints)], parents, offsets, channels, end_sites, 1.0 / fps, motion)


def benchmark_io(n_joints: int = 75, n_frames: int = 10_000, repeats: int = 5, seed: int = 0) -> dict[str, float]:
    """Median wall-clock seconds of write_bvh and read_bvh on a synthetic file: {'bvh_write_s', 'bvh_read_s'}."""
    bvh = synthetic_bvh(n_joints, n_frames, seed)
    writes, reads = [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.bvh"
        for _ in range(repeats):
            t0 = time.perf_counter()
            write_bvh(path, bvh)
            t1 = time.perf_counter()
            read_bvh(path)
            t2 = time.perf_counter()
            writes.append(t1 - t0)
            reads.append(t2 - t1)
    return {"bvh_read_s": statistics.median(reads), "bvh_write_s": statistics.median(writes)}
