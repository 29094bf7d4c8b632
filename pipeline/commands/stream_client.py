"""Receive the pose stream of `python -m pipeline.commands.stream send=udp://...`, check it, write it as BVH.

    python -m pipeline.commands.stream_client listen=udp://127.0.0.1:9000 out=received.bvh [timeout_s=5]

Start it before the stream. It stops at the stream's end datagram, or when nothing arrives for timeout_s.
Checks: every datagram is a ZEGS one, the skeleton comes first, frame counters run 0..n-1 without gaps,
duplicates or reordering, every frame has the skeleton's joint count, finite values and unit quaternions.
Prints frames, missing, reordered and the transport latency (sender clock to receipt) as key=value lines.
"""
from __future__ import annotations

import socket
import sys
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from omegaconf import OmegaConf

from pipeline.cli import entry_point
from pipeline.config import apply_overrides
from pipeline.errors import UserError
from pipeline.generation import pose_packets as pk
from pipeline.io import atomic_path
from pipeline.motion import bvh as bvh_mod
from pipeline.commands.stream import STREAM_CONF, percentile_ms

UNIT_TOL = 1e-3  # float32 quaternions of a unit norm


@dataclass
class Received:
    """What arrived: the skeleton, the frames by counter, and what was wrong with the order."""

    skeleton: dict
    frames: dict[int, pk.Packet] = field(default_factory=dict)
    expected: int | None = None    # frame count from the end datagram (None: it never came)
    reordered: int = 0
    duplicates: int = 0
    latency: list[float] = field(default_factory=list)

    @property
    def missing(self) -> list[int]:
        """Frame counters below the last one (or the announced count) that never arrived."""
        n = self.expected if self.expected is not None else (max(self.frames) + 1 if self.frames else 0)
        return [f for f in range(n) if f not in self.frames]


def open_socket(url: str) -> socket.socket:
    """A UDP socket bound to the loopback address of `url` (port 0: any free port)."""
    host, port = _listen_target(url)
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # a burst of frames when the stream starts
    try:
        sock.bind((host, port))
    except OSError as err:
        sock.close()
        raise UserError(f"cannot listen on {url} ({err.strerror})") from None
    return sock


def _listen_target(url: str) -> tuple[str, int]:
    """Like `pose_packets.loopback_target`, but port 0 (any free port) is allowed."""
    if str(url).endswith(":0"):
        host, _ = pk.loopback_target(str(url)[:-2] + ":1")
        return host, 0
    return pk.loopback_target(url)


def receive(sock: socket.socket, timeout_s: float) -> Received:
    """Read datagrams until the end datagram or `timeout_s` of silence; UserError on a bad datagram."""
    sock.settimeout(float(timeout_s))
    got: Received | None = None
    last = -1
    while True:
        try:
            data = sock.recv(1 << 16)
        except socket.timeout:
            if got is None:
                raise UserError(f"no stream arrived within {timeout_s} s") from None
            return got
        t = time.time()
        try:
            p = pk.parse(data)
        except ValueError as err:
            raise UserError(f"bad datagram: {err}") from None
        if p.kind == pk.SKELETON:
            got = Received(p.meta)
            last = -1
            continue
        if got is None:
            raise UserError(f"datagram of type {p.kind} (frame {p.frame}) before the skeleton datagram")
        if p.kind == pk.END:
            got.expected = int(p.meta["frames"])
            return got
        _check_frame(p, len(got.skeleton["names"]))
        if p.frame in got.frames:
            got.duplicates += 1
            continue
        if p.frame < last:
            got.reordered += 1
        last = max(last, p.frame)
        got.frames[p.frame] = p
        got.latency.append(t - p.t_sent)


def _check_frame(p: pk.Packet, n_joints: int) -> None:
    if len(p.quats) != n_joints:
        raise UserError(f"frame {p.frame} has {len(p.quats)} joints, the skeleton {n_joints}")
    vals = np.concatenate([p.root_pos, p.root_rot, p.hips_pos, p.quats.ravel()])
    if not np.all(np.isfinite(vals)):
        raise UserError(f"frame {p.frame} holds NaN or infinite values")
    norms = np.linalg.norm(p.quats, axis=1)
    if np.abs(norms - 1).max() > UNIT_TOL or abs(np.linalg.norm(p.root_rot) - 1) > UNIT_TOL:
        raise UserError(f"frame {p.frame} has rotations that are not unit quaternions")


def to_bvh(got: Received) -> bvh_mod.BVH:
    """The received frames as a BVH; UserError if any frame is missing."""
    if got.missing:
        raise UserError(f"{len(got.missing)} frames missing (first: {got.missing[0]}): not writing a BVH with holes")
    sk = got.skeleton
    hips = int(sk["hips"])
    offsets = np.asarray(sk["offsets"], float)
    n = len(got.frames)
    quats = np.stack([got.frames[f].quats for f in range(n)]).astype(np.float64)
    positions = np.broadcast_to(offsets, (n,) + offsets.shape).copy()
    positions[:, hips] = np.stack([got.frames[f].hips_pos for f in range(n)])
    return bvh_mod.local_to_bvh(list(sk["names"]), np.asarray(sk["parents"]), offsets, quats, positions,
                                1.0 / float(sk["fps"]), position_joints=(hips,))


def client_config(argv: Sequence[str]):
    """conf/stream/default.yaml's `client` node with the overrides of `argv` (Hydra's grammar)."""
    return apply_overrides(OmegaConf.load(STREAM_CONF).client, argv)


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """`python -m pipeline.commands.stream_client key=value ...` (see the module docstring)."""
    cfg = client_config(sys.argv[1:] if argv is None else argv)
    if cfg.out is not None and not str(cfg.out).lower().endswith(".bvh"):
        raise UserError("output must be a .bvh path", cfg.out)
    with open_socket(str(cfg.listen)) as sock:
        got = receive(sock, float(cfg.timeout_s))
    print(f"frames={len(got.frames)}")
    print(f"missing={len(got.missing)}")
    print(f"reordered={got.reordered}")
    print(f"duplicates={got.duplicates}")
    print(f"end_received={got.expected is not None}")
    print(f"transport_ms_p50={percentile_ms(got.latency, 50):.3f}")
    print(f"transport_ms_p99={percentile_ms(got.latency, 99):.3f}")
    if cfg.out is not None:
        bvh = to_bvh(got)
        with atomic_path(cfg.out) as tmp:
            bvh_mod.write_bvh(tmp, bvh)


if __name__ == "__main__":
    main()
