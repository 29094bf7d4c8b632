"""The UDP pose stream of `python -m pipeline.commands.stream send=udp://127.0.0.1:PORT` (format: docs/streaming.md).

Every datagram starts with the same 26-byte little-endian header: magic b"ZEGS", type (u8), version (u8),
frame counter (u32), audio time of the frame (f64 s since the stream's start), sender wall clock (f64,
`time.time()`). Type 1 (skeleton) and 3 (end) carry UTF-8 JSON; type 2 (frame) carries n_joints (u16) and
float32 root position (3), root rotation (4, w x y z), hips local position (3), then the local joint rotations
(n_joints x 4, w x y z, BVH joint order).
"""
from __future__ import annotations

import ipaddress
import json
import socket
import struct
from dataclasses import dataclass
from urllib.parse import urlsplit

import numpy as np

from pipeline.errors import UserError

MAGIC = b"ZEGS"
VERSION = 1
SKELETON, FRAME, END = 1, 2, 3
HEADER = struct.Struct("<4sBBIdd")
COUNT = struct.Struct("<H")


def loopback_target(url: str) -> tuple[str, int]:
    """(host, port) of `udp://HOST:PORT`; UserError unless HOST is a loopback address (or localhost)."""
    parts = urlsplit(str(url))
    if parts.scheme != "udp":
        raise UserError(f"send must look like udp://127.0.0.1:PORT, got {url!r}")
    host = parts.hostname or ""
    try:
        port = parts.port
    except ValueError:
        port = None
    if port is None or not 0 < port < 65536:
        raise UserError(f"send needs a port (udp://127.0.0.1:PORT), got {url!r}")
    if host == "localhost":
        return "127.0.0.1", port
    try:
        loop = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loop = False
    if not loop:
        raise UserError(f"send is for loopback addresses only (127.0.0.0/8, ::1, localhost), got {host!r}")
    return host, port


def header(kind: int, frame: int, t_audio: float, t_sent: float) -> bytes:
    """The common header of a datagram."""
    return HEADER.pack(MAGIC, kind, VERSION, frame, t_audio, t_sent)


def json_packet(kind: int, frame: int, t_audio: float, t_sent: float, payload: dict) -> bytes:
    """A skeleton (type 1) or end (type 3) datagram."""
    return header(kind, frame, t_audio, t_sent) + json.dumps(payload).encode("utf-8")


def frame_packet(frame: int, t_audio: float, t_sent: float, root_pos: np.ndarray, root_rot: np.ndarray,
                 hips_pos: np.ndarray, quats: np.ndarray) -> bytes:
    """A frame datagram: the character root, the hips' local position and every joint's local rotation."""
    body = np.concatenate([root_pos, root_rot, hips_pos, np.asarray(quats).reshape(-1)]).astype("<f4")
    return header(FRAME, frame, t_audio, t_sent) + COUNT.pack(len(quats)) + body.tobytes()


@dataclass
class Packet:
    """One decoded datagram."""

    kind: int
    frame: int
    t_audio: float
    t_sent: float
    meta: dict | None = None
    root_pos: np.ndarray | None = None
    root_rot: np.ndarray | None = None
    hips_pos: np.ndarray | None = None
    quats: np.ndarray | None = None


def parse(data: bytes) -> Packet:
    """Decode a datagram; ValueError naming what is wrong if it is not one of ours."""
    if len(data) < HEADER.size:
        raise ValueError(f"datagram of {len(data)} bytes is shorter than the {HEADER.size}-byte header")
    magic, kind, version, frame, t_audio, t_sent = HEADER.unpack_from(data)
    if magic != MAGIC or version != VERSION:
        raise ValueError(f"not a version-{VERSION} ZEGS datagram (magic {magic!r}, version {version})")
    body = data[HEADER.size:]
    if kind in (SKELETON, END):
        return Packet(kind, frame, t_audio, t_sent, meta=json.loads(body.decode("utf-8")))
    if kind != FRAME:
        raise ValueError(f"unknown datagram type {kind}")
    (n,) = COUNT.unpack_from(body)
    vals = np.frombuffer(body, dtype="<f4", offset=COUNT.size)
    if len(vals) != 10 + 4 * n:
        raise ValueError(f"frame {frame}: {len(vals)} floats for {n} joints (expected {10 + 4 * n})")
    return Packet(kind, frame, t_audio, t_sent, root_pos=vals[:3], root_rot=vals[3:7], hips_pos=vals[7:10],
                  quats=vals[10:].reshape(n, 4))


class Sender:
    """Sends the datagrams of one stream to a loopback UDP port."""

    def __init__(self, url: str) -> None:
        self.target = loopback_target(url)
        family = socket.AF_INET6 if ":" in self.target[0] else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_DGRAM)

    def send(self, data: bytes) -> None:
        """One datagram (loopback: no MTU limit below 64 KiB)."""
        self.sock.sendto(data, self.target)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
