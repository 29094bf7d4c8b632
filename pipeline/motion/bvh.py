"""BVH files: the text format (a vectorised reader and writer) and its channels <-> local quaternions.

The number codecs are in `pipeline.motion.decimal_text`, frame-rate conversion in `pipeline.motion.resample`,
the command in `pipeline.commands.bvh` and a random take for tests and benchmarks in `pipeline.motion.bvh_bench`.

Conventions (docs/ARCHITECTURE.md): a joint whose channels read `Zrotation Yrotation Xrotation` has
R = Rz(z) Ry(y) Rx(x), i.e. scipy `Rotation.from_euler("ZYX", [z, y, x], degrees=True)` (intrinsic,
order as written). Quaternions are w-first. A joint's local position is its OFFSET, with any axis that
has a position channel replaced by that channel's value (as Blender and the ZEGGS tools read it).
"""
from __future__ import annotations

import io
import logging
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from pipeline.errors import UserError
from pipeline.limits import check_file
from pipeline.io import atomic_path
from pipeline.motion import rotations as rot
from pipeline.motion.decimal_text import format_values, parse_decimal_rows

log = logging.getLogger(__name__)

_CHANNEL_RE = re.compile(r"^([XYZ])(position|rotation)$", re.IGNORECASE)
_MOTION_RE = re.compile(rb"^[ \t]*MOTION[ \t]*\r?(?:\n|$)", re.MULTILINE)
_FRAMES_RE = re.compile(r"^\s*Frames\s*:\s*(\S+)\s*$")
_FRAME_TIME_RE = re.compile(r"^\s*Frame\s+Time\s*:\s*(\S+)\s*$")
# Plausible frame times (1 to 10,000 fps; one-pose files often say 1 s). Outside them a header is corrupt,
# and resampling would divide by an infinite rate (5e-324 s) or make billions of frames (1e300 s).
_MIN_FRAME_TIME, _MAX_FRAME_TIME = 1e-4, 1.0
# No channel value or OFFSET is this large (1e9 cm is 10,000 km, 1e9 degrees 2.8 million turns); beyond it
# a value is corrupt, and its sums and angle unwrapping overflow to inf in the features.
_MAX_ABS_VALUE = 1e9
# Real skeletons nest a few dozen joints deep (spine, arm, finger chains); the recursive HIERARCHY parser
# would hit Python's recursion limit near 1000.
_MAX_DEPTH = 256


@dataclass
class BVH:
    """A BVH file in memory: skeleton, channel layout and the raw channel values of every frame."""

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[list[str]]
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)
    frame_time: float = 1.0 / 60.0
    motion: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.motion.shape[0])

    @property
    def fps(self) -> float:
        """Frame rate (1 / frame_time), unrounded."""
        return 1.0 / self.frame_time

    def channel_slices(self) -> list[slice]:
        """Per joint, the slice of its channels in `motion`."""
        starts = np.concatenate(([0], np.cumsum([len(c) for c in self.channels])))
        return [slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:])]


# ----------------------------------------------------------------------------------------------- reading


class _Tokens:
    """Whitespace tokens of the HIERARCHY block, each with its 1-based line number, for error messages."""

    def __init__(self, header: str, path: Path) -> None:
        self.items: list[tuple[str, int]] = [
            (tok, lineno) for lineno, line in enumerate(header.splitlines(), 1) for tok in line.split()
        ]
        self.pos = 0
        self.path = path
        self.last_line = header.count("\n") + 1

    def error(self, message: str, line: int | None = None) -> UserError:
        return UserError(f"line {line if line is not None else self.last_line}: {message}", self.path)

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise self.error(f"unexpected end of HIERARCHY, expected {what}")
        item = self.items[self.pos]
        self.pos += 1
        return item

    def peek(self) -> tuple[str, int] | None:
        return self.items[self.pos] if self.pos < len(self.items) else None

    def expect(self, word: str) -> int:
        tok, line = self.next(f"'{word}'")
        if tok != word:
            raise self.error(f"expected '{word}', found '{tok}'", line)
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.error(f"bad number '{tok}' in {what}", line) from None
        if not np.isfinite(value):
            raise self.error(f"non-finite value '{tok}' in {what}", line)
        if abs(value) > _MAX_ABS_VALUE:
            raise self.error(f"value '{tok}' in {what} is beyond +-{_MAX_ABS_VALUE:g}", line)
        return value


def _parse_hierarchy(
    header: str, path: Path
) -> tuple[list[str], np.ndarray, np.ndarray, list[list[str]], dict[int, np.ndarray]]:
    """Parse the HIERARCHY block into names, parents, offsets, channels and End Sites."""
    toks = _Tokens(header, path)
    first = toks.peek()
    if first is None or first[0].upper() != "HIERARCHY":
        raise UserError("missing HIERARCHY (not a BVH file?)", path)
    toks.pos += 1
    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple[float, float, float] | None] = []
    channels: list[list[str]] = []
    end_sites: dict[int, np.ndarray] = {}
    seen: dict[str, int] = {}

    def parse_offset(what: str) -> tuple[float, float, float]:
        return (toks.number(what), toks.number(what), toks.number(what))

    def parse_channels(joint: int, line: int) -> list[str]:
        tok, cline = toks.next("channel count")
        try:
            n = int(tok)
        except ValueError:
            raise toks.error(f"bad channel count '{tok}' for joint '{names[joint]}'", cline) from None
        if n < 0:
            raise toks.error(f"negative channel count for joint '{names[joint]}'", cline)
        out: list[str] = []
        for _ in range(n):
            name, nline = toks.next(f"{n} channel names for joint '{names[joint]}'")
            m = _CHANNEL_RE.match(name)
            if m is None:
                raise toks.error(
                    f"joint '{names[joint]}' declares {n} channels but '{name}' is not a channel name"
                    if name in ("JOINT", "End", "}", "OFFSET", "CHANNELS")
                    else f"unknown channel '{name}' for joint '{names[joint]}'",
                    nline,
                )
            canon = m.group(1).upper() + m.group(2).lower()
            if canon in out:
                raise toks.error(f"duplicate channel '{canon}' for joint '{names[joint]}'", nline)
            out.append(canon)
        return out

    def parse_end_site(parent: int, line: int) -> None:
        site, sline = toks.next("'Site'")
        if site.lower() != "site":
            raise toks.error(f"expected 'End Site', found 'End {site}'", sline)
        if parent in end_sites:
            raise toks.error(f"joint '{names[parent]}' has more than one End Site", line)
        toks.expect("{")
        offset = None
        while True:
            tok, tline = toks.next("'}' closing the End Site")
            if tok == "}":
                break
            if tok == "OFFSET":
                offset = parse_offset(f"End Site OFFSET of '{names[parent]}'")
            else:
                raise toks.error(f"unexpected '{tok}' in End Site of '{names[parent]}'", tline)
        if offset is None:
            raise toks.error(f"End Site of '{names[parent]}' has no OFFSET", line)
        end_sites[parent] = np.array(offset, dtype=np.float64)

    def parse_joint(parent: int, line: int, depth: int = 0) -> None:
        if depth > _MAX_DEPTH:
            raise toks.error(f"joints nested deeper than {_MAX_DEPTH} (a corrupt HIERARCHY?)", line)
        name, nline = toks.next("a joint name")
        if name in ("{", "}"):
            raise toks.error("joint without a name", nline)
        if name in seen:
            raise toks.error(f"duplicate joint name '{name}'", nline)
        j = len(names)
        seen[name] = j
        names.append(name)
        parents.append(parent)
        offsets.append(None)
        channels.append([])
        tok, bline = toks.next(f"'{{' after joint '{name}'")
        if tok != "{":
            raise toks.error(f"expected '{{' after joint '{name}', found '{tok}' "
                             "(joint names may not contain spaces)", bline)
        has_channels = False
        while True:
            tok, tline = toks.next(f"'}}' closing joint '{name}'")
            if tok == "}":
                break
            if tok == "OFFSET":
                offsets[j] = parse_offset(f"OFFSET of '{name}'")
            elif tok == "CHANNELS":
                if has_channels:
                    raise toks.error(f"joint '{name}' has two CHANNELS lines", tline)
                channels[j] = parse_channels(j, tline)
                has_channels = True
            elif tok == "JOINT":
                parse_joint(j, tline, depth + 1)
            elif tok == "End":
                parse_end_site(j, tline)
            elif tok == "ROOT":
                raise toks.error(f"ROOT inside joint '{name}'", tline)
            else:
                raise toks.error(f"unexpected '{tok}' in joint '{name}'", tline)
        if offsets[j] is None:
            raise toks.error(f"joint '{name}' has no OFFSET", line)

    item = toks.peek()
    if item is None or item[0] != "ROOT":
        raise toks.error("expected ROOT after HIERARCHY", item[1] if item else None)
    toks.pos += 1
    parse_joint(-1, item[1])
    rest = toks.peek()
    if rest is not None:
        what = ("a second ROOT (several skeletons in one file are not supported)" if rest[0] == "ROOT"
                else f"'{rest[0]}'")
        raise toks.error(f"unexpected {what} after the ROOT joint", rest[1])
    return (
        names,
        np.array(parents, dtype=np.int64),
        np.array(offsets, dtype=np.float64).reshape(-1, 3),
        channels,
        end_sites,
    )


def _diagnose_motion(lines: list[str], first_line: int, n_channels: int, n_frames: int, path: Path) -> UserError:
    """Slow path, only on failure: find the first bad line of the MOTION block and say what is wrong."""
    frame = 0
    for i, line in enumerate(lines):
        toks = line.split()
        if not toks:
            continue
        lineno = first_line + i
        for col, tok in enumerate(toks, 1):
            try:
                value = float(tok)
            except ValueError:
                return UserError(f"line {lineno}: bad number '{tok}' (frame {frame}, value {col})", path)
            if not np.isfinite(value):
                return UserError(f"line {lineno}: non-finite value '{tok}' (frame {frame}, value {col})", path)
            if abs(value) > _MAX_ABS_VALUE:
                return UserError(f"line {lineno}: value '{tok}' (frame {frame}, value {col}) is beyond "
                                 f"+-{_MAX_ABS_VALUE:g}", path)
        if len(toks) != n_channels:
            return UserError(
                f"line {lineno}: frame {frame} has {len(toks)} values but the HIERARCHY declares {n_channels} channels",
                path,
            )
        frame += 1
    if frame < n_frames:
        return UserError(f"truncated motion: 'Frames: {n_frames}' but only {frame} frames found", path)
    return UserError(f"frame count mismatch: 'Frames: {n_frames}' but {frame} frames found", path)


def _read_bytes(path: Path) -> bytes:
    if path.exists() and not path.is_dir():
        check_file(path, "bvh")  # size-bounded, and never a FIFO or device
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise UserError("file not found", path) from None
    except IsADirectoryError:
        raise UserError("is a directory, expected a BVH file", path) from None
    except OSError as err:
        raise UserError(f"cannot read file ({err.strerror})", path) from None


def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        # joint names from old exporters are sometimes Latin-1; the numbers are ASCII either way
        return raw.decode("latin-1")


def read_bvh(path: str | Path) -> BVH:
    """Read a BVH file (any hierarchy, channel layout and line endings); UserError on malformed input."""
    path = Path(path)
    raw = _read_bytes(path)
    if raw.startswith(b"\xef\xbb\xbf"):  # UTF-8 byte-order mark, as some Windows tools write
        raw = raw[3:]
    m = _MOTION_RE.search(raw)
    if m is None:
        if not raw.lstrip()[:9].upper().startswith(b"HIERARCHY"):
            raise UserError("missing HIERARCHY (not a BVH file?)", path)
        raise UserError("missing MOTION section", path)
    header = _decode(raw[: m.start()])
    names, parents, offsets, channels, end_sites = _parse_hierarchy(header, path)

    # Frames: and Frame Time: lines, tolerating blank lines between them
    lineno = header.count("\n") + 1  # line of MOTION
    pos = m.end()
    values: dict[str, str] = {}
    for key, regex in (("Frames", _FRAMES_RE), ("Frame Time", _FRAME_TIME_RE)):
        while True:
            if pos >= len(raw):
                raise UserError(f"line {lineno}: missing '{key}:' line after MOTION", path)
            end = raw.find(b"\n", pos)
            end = len(raw) if end < 0 else end
            line = _decode(raw[pos:end])
            pos = end + 1
            lineno += 1
            if line.strip():
                break
        mm = regex.match(line)
        if mm is None:
            raise UserError(f"line {lineno}: expected '{key}: ...', found '{line.strip()[:60]}'", path)
        values[key] = mm.group(1)
    try:
        n_frames = int(values["Frames"])
        if n_frames < 0:
            raise ValueError
    except ValueError:
        raise UserError(f"line {lineno - 1}: bad frame count '{values['Frames']}'", path) from None
    try:
        frame_time = float(values["Frame Time"])
    except ValueError:
        raise UserError(f"line {lineno}: bad frame time '{values['Frame Time']}'", path) from None
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise UserError(f"line {lineno}: frame time must be positive, found '{values['Frame Time']}'", path)
    if not _MIN_FRAME_TIME <= frame_time <= _MAX_FRAME_TIME:
        raise UserError(f"line {lineno}: frame time {values['Frame Time']} s is outside {_MIN_FRAME_TIME:g}.."
                        f"{_MAX_FRAME_TIME:g} s ({1 / _MAX_FRAME_TIME:g} to {1 / _MIN_FRAME_TIME:g} fps)", path)

    n_channels = sum(len(c) for c in channels)
    body = raw[pos:]
    motion = None
    if not body or body.isspace():
        # a channel-less file's frames are empty lines: it must hold them, else 'Frames: 10**12' of nothing
        # would become a (10**12, J, 4) array downstream
        if n_frames == 0 or (n_channels == 0 and n_frames <= body.count(b"\n") + 1):
            motion = np.zeros((n_frames, n_channels))
    elif n_frames > 0 and n_channels > 0:
        motion = parse_decimal_rows(body, n_channels)
        if motion is None:
            # exponents, nan/inf, >15 digits or a malformed block: numpy's C parser (slower), then diagnosis
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    motion = np.loadtxt(io.BytesIO(body), dtype=np.float64, comments=None, ndmin=2)
            except ValueError:
                motion = None
        if motion is not None and (motion.shape != (n_frames, n_channels) or not np.isfinite(motion).all()
                                   or (motion.size and np.abs(motion).max() > _MAX_ABS_VALUE)):
            motion = None
    if motion is None:
        raise _diagnose_motion(_decode(body).splitlines(), lineno + 1, n_channels, n_frames, path)
    return BVH(names, parents, offsets, channels, end_sites, frame_time, motion)


# ----------------------------------------------------------------------------------------------- writing


def _format_frame_time(frame_time: float) -> str:
    # enough digits that 1/120 and 1/60 survive a round trip to ~1e-10, leading zero for strict importers
    s = f"{frame_time:.10f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def _check_layout(bvh: BVH) -> None:
    """Programming errors (not user input): the arrays must describe one writable file."""
    J = len(bvh.names)
    if J == 0:
        raise ValueError("a BVH needs at least one joint")
    parents = np.asarray(bvh.parents)
    if parents.shape != (J,) or np.asarray(bvh.offsets).shape != (J, 3) or len(bvh.channels) != J:
        raise ValueError("names, parents, offsets and channels disagree on the number of joints")
    if parents[0] != -1 or (parents[1:] < 0).any() or (parents[1:] >= np.arange(1, J)).any():
        raise ValueError("parents must have the single root first and every parent before its child")
    # file order must be a depth-first pre-order: a joint's parent is on the current root path
    stack: list[int] = [0]
    for j in range(1, J):
        while stack and stack[-1] != parents[j]:
            stack.pop()
        if not stack:
            raise ValueError(f"joint order is not depth-first (joint {bvh.names[j]!r}); BVH cannot express it")
        stack.append(j)
    for name in bvh.names:
        if not name or any(c.isspace() for c in name) or name in ("{", "}"):
            raise ValueError(f"joint name {name!r} cannot be written to a BVH file")
    if len(set(bvh.names)) != J:
        raise ValueError("joint names must be unique")
    for j, chans in enumerate(bvh.channels):
        for c in chans:
            if _CHANNEL_RE.match(c) is None:
                raise ValueError(f"unknown channel {c!r} on joint {bvh.names[j]!r}")
    n_channels = sum(len(c) for c in bvh.channels)
    if bvh.motion.ndim != 2 or bvh.motion.shape[1] != n_channels:
        raise ValueError(f"motion has shape {bvh.motion.shape}, expected (frames, {n_channels})")
    if not (np.isfinite(bvh.frame_time) and bvh.frame_time > 0):
        raise ValueError(f"frame time must be positive, got {bvh.frame_time}")
    if not np.isfinite(bvh.offsets).all():
        raise ValueError("offsets must be finite")


def hierarchy_text(bvh: BVH, precision: int = 6) -> str:
    """The HIERARCHY block (tab indented, as Blender and MotionBuilder write it)."""
    _check_layout(bvh)
    parents = np.asarray(bvh.parents)
    J = len(bvh.names)
    children = [[] for _ in range(J)]
    for j in range(1, J):
        children[parents[j]].append(j)
    lines = ["HIERARCHY"]

    def off(v: np.ndarray) -> str:
        return " ".join(_fmt_float(float(x), precision) for x in v)

    def emit(j: int, depth: int) -> None:
        tab = "\t" * depth
        lines.append(f"{tab}{'ROOT' if j == 0 else 'JOINT'} {bvh.names[j]}")
        lines.append(f"{tab}{{")
        lines.append(f"{tab}\tOFFSET {off(bvh.offsets[j])}")
        chans = bvh.channels[j]
        lines.append(f"{tab}\tCHANNELS {len(chans)}" + "".join(" " + c for c in chans))
        for c in children[j]:
            emit(c, depth + 1)
        if j in bvh.end_sites:
            lines.append(f"{tab}\tEnd Site")
            lines.append(f"{tab}\t{{")
            lines.append(f"{tab}\t\tOFFSET {off(np.asarray(bvh.end_sites[j], dtype=np.float64))}")
            lines.append(f"{tab}\t}}")
        lines.append(f"{tab}}}")

    emit(0, 0)
    return "\n".join(lines) + "\n"


def _fmt_float(x: float, precision: int) -> str:
    s = f"{x:.{precision}f}"
    # "-0.000000" is legal but noisy; print zero as zero
    return s[1:] if s.startswith("-") and float(s) == 0.0 else s


def write_bvh(path: str | Path, bvh: BVH, precision: int = 6) -> None:
    """Write `bvh` atomically: tab-indented HIERARCHY, then MOTION with `precision` decimals."""
    if not 0 <= precision <= 15:
        raise ValueError(f"precision must be 0..15, got {precision}")
    header = hierarchy_text(bvh, precision)
    motion_head = f"MOTION\nFrames: {bvh.n_frames}\nFrame Time: {_format_frame_time(bvh.frame_time)}\n"
    body = format_values(bvh.motion, precision)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(header.encode("utf-8"))
            f.write(motion_head.encode("ascii"))
            f.write(body)


# ----------------------------------------------------------------------------------- local quaternions


def rotation_layout(channels: list[list[str]]) -> list[tuple[str, list[int]]]:
    """Per joint: its Euler order (rotation axes as written, '' if none) and their motion columns."""
    out = []
    start = 0
    for chans in channels:
        order = ""
        cols = []
        for k, c in enumerate(chans):
            if c[1:] == "rotation":
                order += c[0]
                cols.append(start + k)
        out.append((order, cols))
        start += len(chans)
    return out


def channel_quats(bvh: BVH) -> np.ndarray:
    """(F, J, 4) w-first local rotations from the rotation channels, one conversion per Euler order."""
    F, J = bvh.n_frames, len(bvh.names)
    quats = np.zeros((F, J, 4))
    quats[..., 0] = 1.0
    layout = rotation_layout(bvh.channels)
    groups: dict[str, list[int]] = {}
    for j, (order, _) in enumerate(layout):
        if order:
            groups.setdefault(order, []).append(j)
    for order, joints in groups.items():
        cols = np.array([layout[j][1] for j in joints])  # (Jg, k)
        angles = bvh.motion[:, cols]  # (F, Jg, k)
        quats[:, joints] = rot.quat_from_euler(angles, order)
    return quats


def bvh_to_local(bvh: BVH) -> tuple[np.ndarray, np.ndarray]:
    """Local joint rotations (F, J, 4) w-first and local positions (F, J, 3) (OFFSET unless channelled)."""
    F = bvh.n_frames
    quats = channel_quats(bvh)
    positions = np.broadcast_to(np.asarray(bvh.offsets, dtype=np.float64), (F, len(bvh.names), 3)).copy()
    start = 0
    for j, chans in enumerate(bvh.channels):
        for k, c in enumerate(chans):
            if c[1:] == "position":
                positions[:, j, "XYZ".index(c[0])] = bvh.motion[:, start + k]
        start += len(chans)
    return quats, positions


def _check_order(order: str) -> str:
    up = order.upper()
    if len(up) != 3 or sorted(up) != ["X", "Y", "Z"]:
        raise ValueError(f"Euler order must be a permutation of XYZ, got {order!r}")
    return up


def continuous_euler(euler: np.ndarray) -> np.ndarray:
    """Unwrap Euler angles along frames (steps of 360 degrees): same rotations, no spins in importers' curves."""
    return np.unwrap(euler, period=360.0, axis=0) if euler.shape[0] > 1 else euler


def local_to_bvh(
    names: Sequence[str],
    parents: np.ndarray,
    offsets: np.ndarray,
    quats: np.ndarray,
    positions: np.ndarray,
    frame_time: float,
    *,
    order: str = "ZYX",
    position_joints: Sequence[int] = (0,),
    end_sites: dict[int, np.ndarray] | None = None,
) -> BVH:
    """Build a BVH from local rotations/positions: XYZ position channels on `position_joints`, Euler `order` on all."""
    order = _check_order(order)
    quats = np.asarray(quats, dtype=np.float64)
    positions = np.asarray(positions, dtype=np.float64)
    J = len(names)
    if quats.ndim != 3 or quats.shape[1:] != (J, 4):
        raise ValueError(f"quats must be (F, {J}, 4), got {quats.shape}")
    F = quats.shape[0]
    if positions.shape != (F, J, 3):
        raise ValueError(f"positions must be ({F}, {J}, 3), got {positions.shape}")
    pos_set = {int(j) for j in position_joints}
    rot_names = [f"{a}rotation" for a in order]
    channels = [(["Xposition", "Yposition", "Zposition"] if j in pos_set else []) + rot_names for j in range(J)]
    euler = continuous_euler(rot.quat_to_euler(quats, order))  # (F, J, 3)
    blocks = []
    for j in range(J):
        if j in pos_set:
            blocks.append(positions[:, j])
        blocks.append(euler[:, j])
    motion = np.concatenate(blocks, axis=1) if blocks else np.zeros((F, 0))
    return BVH(
        names=list(names),
        parents=np.asarray(parents, dtype=np.int64).copy(),
        offsets=np.asarray(offsets, dtype=np.float64).reshape(J, 3).copy(),
        channels=channels,
        end_sites={int(k): np.asarray(v, dtype=np.float64).copy() for k, v in (end_sites or {}).items()},
        frame_time=float(frame_time),
        motion=motion,
    )


