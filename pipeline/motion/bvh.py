"""BVH files: a vectorised reader and writer, Euler <-> local quaternions, and frame-rate conversion.

Conventions (docs/ARCHITECTURE.md): a joint whose channels read `Zrotation Yrotation Xrotation` has
R = Rz(z) Ry(y) Rx(x), i.e. scipy `Rotation.from_euler("ZYX", [z, y, x], degrees=True)` (intrinsic,
order as written). Quaternions are w-first. A joint's local position is its OFFSET, with any axis that
has a position channel replaced by that channel's value (as Blender and the ZEGGS tools read it).
"""
from __future__ import annotations

import functools
import io
import logging
import re
import statistics
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from pipeline.errors import UserError
from pipeline.io import atomic_path
from pipeline.motion import rotations as rot

log = logging.getLogger(__name__)

_CHANNEL_RE = re.compile(r"^([XYZ])(position|rotation)$", re.IGNORECASE)
_MOTION_RE = re.compile(rb"^[ \t]*MOTION[ \t]*\r?(?:\n|$)", re.MULTILINE)
_FRAMES_RE = re.compile(r"^\s*Frames\s*:\s*(\S+)\s*$")
_FRAME_TIME_RE = re.compile(r"^\s*Frame\s+Time\s*:\s*(\S+)\s*$")
# Frame times are usually printed to 5-7 significant digits (".0083333" for 120 fps); a rate within
# this relative distance of an integer is taken to be that integer, so 120 -> 60 fps hits every
# second source frame exactly instead of drifting by 4e-6 frames per frame.
_RATE_SNAP_REL = 1e-4
# Above this magnitude (after scaling by 10**precision) the integer digit formatter could lose exactness.
_FAST_FORMAT_LIMIT = 2.0**52
# Plausible frame times (1 to 10,000 fps; one-pose files often say 1 s). Outside them a header is corrupt,
# and resampling would divide by an infinite rate (5e-324 s) or make billions of frames (1e300 s).
_MIN_FRAME_TIME, _MAX_FRAME_TIME = 1e-4, 1.0
# No channel value or OFFSET is this large (1e9 cm is 10,000 km, 1e9 degrees 2.8 million turns); beyond it
# a value is corrupt, and its sums and angle unwrapping overflow to inf in the features.
_MAX_ABS_VALUE = 1e9
# Real skeletons nest a few dozen joints deep (spine, arm, finger chains); the recursive HIERARCHY parser
# would hit Python's recursion limit near 1000.
_MAX_DEPTH = 256
_NEG_ZERO_RE = re.compile(r"(?<![0-9.])-(0(?:\.0*)?)(?=[ \n])")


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


@functools.cache
def _number_automaton() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Transition tables of a plain-decimal reader ([+-]digits[.digits]) that consumes two bytes per step.

    Per (state, byte pair): the next state, the factor and addend for the running integer mantissa, and
    how many decimals the pair adds. States: start, sign, integer digits, lone dot, decimals, done, error.
    """
    start, sign, integer, dot0, frac, done, error = range(7)
    n = 7
    nxt = np.full((n, 256), error, dtype=np.int64)
    mul = np.ones((n, 256))
    add = np.zeros((n, 256))
    dec = np.zeros((n, 256), dtype=np.int64)
    digits = np.arange(48, 58)
    for s in (start, sign, integer, dot0, frac):
        nxt[s, digits] = integer if s in (start, sign, integer) else frac
        mul[s, digits] = 10.0
        add[s, digits] = digits - 48
        dec[s, digits] = 1 if s in (dot0, frac) else 0
    nxt[start, [43, 45]] = sign
    nxt[start, 46] = nxt[sign, 46] = dot0
    nxt[integer, 46] = frac
    nxt[integer, :33] = nxt[frac, :33] = done  # bytes <= 32 end a number, as in the tokenizer below
    nxt[done, :] = done
    nxt[error, :] = error
    # compose two steps; a pair is read as a little-endian uint16 (first byte low)
    s = np.arange(n)[:, None, None]
    b1 = np.arange(256)[None, :, None]
    b0 = np.arange(256)[None, None, :]
    s1 = nxt[s, b0]
    pair_mul = mul[s, b0] * mul[s1, b1]
    pair_add = add[s, b0] * mul[s1, b1] + add[s1, b1]
    pair_dec = (dec[s, b0] + dec[s1, b1]).astype(np.uint8)
    pair_nxt = nxt[s1, b1].astype(np.uint32) << 16
    return pair_nxt.ravel(), pair_mul.ravel(), pair_add.ravel(), pair_dec.ravel(), done << 16


_POW10 = 10.0 ** np.arange(256)


def parse_decimal_rows(body: bytes, n_cols: int) -> np.ndarray | None:
    """Parse rows of plain decimals (n_cols per non-blank line) exactly as float() would; None if not that.

    Vectorised over all numbers at once: a table-driven automaton advances every number two bytes per
    step. Mantissas stay below 1e15, so the integer mantissa and the power of ten are exact doubles and
    one division gives the correctly rounded value. Anything else (exponents, nan, long numbers, a
    wrong count per line) returns None for the caller's slower general path.
    """
    a = np.frombuffer(body, dtype=np.uint8)
    if a.size == 0 or n_cols <= 0:
        return None
    blank = a <= 32
    edges = np.diff(blank.view(np.int8), prepend=np.int8(1), append=np.int8(1)) != 0
    bounds = np.flatnonzero(edges)
    starts, ends = bounds[0::2], bounds[1::2]
    if starts.size == 0 or starts.size % n_cols:
        return None
    per_line = np.diff(np.searchsorted(starts, np.flatnonzero(a == 10)), prepend=0, append=starts.size)
    if (per_line[per_line > 0] != n_cols).any():
        return None
    longest = int((ends - starts).max())
    if longest > 40:  # keeps the decimals counter far from uint8 wrap-around; such numbers are not plain
        return None
    padded = np.concatenate([a, np.full(longest + 3, 32, dtype=np.uint8)])
    pairs = np.ndarray((padded.size - 1,), dtype="<u2", buffer=padded, strides=(1,))
    nxt, mul, add, dec, done = _number_automaton()
    mant = np.zeros(starts.size)
    decimals = np.zeros(starts.size, dtype=np.uint8)
    state = np.zeros(starts.size, dtype=np.uint32)
    pos = starts.copy()
    for _ in range(longest // 2 + 1):
        i = state | pairs[pos]
        pos += 2
        mant *= mul[i]
        mant += add[i]
        decimals += dec[i]
        state = nxt[i]
    # 10**k is an exact double only up to k = 22
    if (state != done).any() or mant.max() >= 1e15 or decimals.max() > 22:
        return None
    values = mant / _POW10[decimals]
    np.negative(values, out=values, where=padded[starts] == 45)
    return values.reshape(-1, n_cols)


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


def _lut(pad: bool, tail: int, keep: int = 3) -> np.ndarray:
    """(1000,) uint32: each 0..999 as 3 digit bytes (leading zeros as 0 bytes unless `pad`) plus a `tail` byte.

    0 bytes are dropped after assembly, so a value's text can sit in fixed 4-byte slots. `keep` < 3 keeps only
    the first `keep` digits (the last group of a precision that is not a multiple of 3), then the tail byte.
    """
    n = np.arange(1000)
    digits = np.stack([n // 100, n // 10 % 10, n % 10], axis=1)
    chars = (48 + digits).astype(np.uint8)
    if not pad:
        chars[:, 0] = np.where(n >= 100, chars[:, 0], 0)
        chars[:, 1] = np.where(n >= 10, chars[:, 1], 0)
    out = np.zeros((1000, 4), dtype=np.uint8)
    out[:, :keep] = chars[:, :keep]
    out[:, keep] = tail
    return out.view(np.uint32).ravel()


_SPACE, _DOT, _NEWLINE, _MINUS = 32, 46, 10, 45
_LUT_PAD = _lut(True, 0)
_LUT_NOPAD = _lut(False, 0)
_LUT_UNITS = {(pad, tail): _lut(pad, tail) for pad in (False, True) for tail in (_DOT, _SPACE)}
_LUT_FRAC_LAST = {keep: _lut(True, _SPACE, keep) for keep in (1, 2, 3)}
_SIGN = np.array([0, _MINUS << 24], dtype="<u4").astype(np.uint32)  # '-' in the slot's last byte


def format_values(values: np.ndarray, precision: int = 6) -> bytes:
    """Rows of numbers as '%.{precision}f' text (but -0 printed as 0), space separated, one row per line.

    Vectorised: every value is laid out in fixed 4-byte slots (sign, groups of three integer digits, groups
    of three decimals) filled from lookup tables, then the unused 0 bytes are squeezed out in one pass.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2:
        raise ValueError(f"expected a 2-D array, got shape {values.shape}")
    n_rows, n_cols = values.shape
    if values.size == 0:
        return b"\n" * n_rows
    if not np.isfinite(values).all():
        raise ValueError("cannot write non-finite values to a BVH file")
    scaled = np.rint(values.ravel() * 10.0**precision)
    if precision > 15 or np.abs(scaled).max() >= _FAST_FORMAT_LIMIT:
        row = " ".join([f"%.{precision}f"] * n_cols) + "\n"
        text = (row * n_rows) % tuple(values.ravel().tolist())
        return _NEG_ZERO_RE.sub(r"\1", text).encode("ascii")
    ints = scaled.astype(np.int64)
    mag = np.abs(ints)
    ipart, fpart = np.divmod(mag, 10**precision)
    n_int = -(-len(str(int(ipart.max()))) // 3)
    n_frac = -(-precision // 3)
    n_slots = 1 + n_int + n_frac
    # the slot order matches memory order, so the uint32 view reads as text left to right
    slots = np.empty((mag.size, n_slots), dtype=np.uint32)
    slots[:, 0] = _SIGN[(ints < 0).view(np.uint8)]
    units_tail = _DOT if precision else _SPACE
    rest = ipart
    for g in range(n_int):  # g = 0 is the units group
        rest, group = np.divmod(rest, 1000) if g < n_int - 1 else (None, rest)
        col = n_int - g
        if g == 0:
            pad, nopad = _LUT_UNITS[(True, units_tail)], _LUT_UNITS[(False, units_tail)]
        else:
            pad, nopad = _LUT_PAD, _LUT_NOPAD
        if n_int == 1:
            slots[:, col] = nopad[group]
        else:
            higher = ipart >= 1000 ** (g + 1)
            shown = ipart >= 1000**g if g else np.ones_like(higher)
            slots[:, col] = np.where(higher, pad[group], np.where(shown, nopad[group], 0))
    if precision:
        rest = fpart * 10 ** (3 * n_frac - precision)
        for i in range(n_frac):  # i = 0 is the last (least significant) group
            rest, group = np.divmod(rest, 1000) if i < n_frac - 1 else (None, rest)
            col = n_slots - 1 - i
            slots[:, col] = _LUT_FRAC_LAST[precision - 3 * (n_frac - 1)][group] if i == 0 else _LUT_PAD[group]
    out = slots.view(np.uint8).reshape(n_rows, n_cols, 4 * n_slots)
    # the value separator sits in the last slot, right after the last digit; end each row there instead
    sep_at = 4 * (n_slots - 1) + (precision - 3 * (n_frac - 1) if precision else 3)
    out[:, -1, sep_at] = _NEWLINE
    flat = out.ravel()
    return flat[flat != 0].tobytes()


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


def _rotation_layout(channels: list[list[str]]) -> list[tuple[str, list[int]]]:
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


def euler_to_quat(angles: np.ndarray, order: str) -> np.ndarray:
    """(..., k) degrees about the axes of `order` (1-3 of X/Y/Z, intrinsic, as written) -> (..., 4) w-first.

    Same result as scipy `Rotation.from_euler(order, angles, degrees=True)`, built as a product of
    elementary quaternions: about 10x faster than scipy 1.17's from_euler, which dominated reading takes.
    """
    angles = np.asarray(angles, dtype=np.float64)
    order = order.upper()
    half = np.radians(angles) * 0.5
    c, s = np.cos(half), np.sin(half)
    out = np.zeros(angles.shape[:-1] + (4,))
    out[..., 0] = c[..., 0]
    out[..., 1 + "XYZ".index(order[0])] = s[..., 0]
    w, x, y, z = (out[..., i] for i in range(4))
    for k in range(1, len(order)):
        ck, sk = c[..., k], s[..., k]
        # q * (cos + sin * axis), expanded for the one non-zero imaginary part
        if order[k] == "X":
            w, x, y, z = w * ck - x * sk, x * ck + w * sk, y * ck + z * sk, z * ck - y * sk
        elif order[k] == "Y":
            w, x, y, z = w * ck - y * sk, x * ck - z * sk, y * ck + w * sk, z * ck + x * sk
        else:
            w, x, y, z = w * ck - z * sk, x * ck + y * sk, y * ck - x * sk, z * ck + w * sk
    out[..., 0], out[..., 1], out[..., 2], out[..., 3] = w, x, y, z
    return out


def _euler_to_quats(bvh: BVH) -> np.ndarray:
    """(F, J, 4) w-first local rotations from the rotation channels, one scipy call per Euler order."""
    F, J = bvh.n_frames, len(bvh.names)
    quats = np.zeros((F, J, 4))
    quats[..., 0] = 1.0
    layout = _rotation_layout(bvh.channels)
    groups: dict[str, list[int]] = {}
    for j, (order, _) in enumerate(layout):
        if order:
            groups.setdefault(order, []).append(j)
    for order, joints in groups.items():
        cols = np.array([layout[j][1] for j in joints])  # (Jg, k)
        angles = bvh.motion[:, cols]  # (F, Jg, k)
        quats[:, joints] = euler_to_quat(angles, order)
    return quats


def bvh_to_local(bvh: BVH) -> tuple[np.ndarray, np.ndarray]:
    """Local joint rotations (F, J, 4) w-first and local positions (F, J, 3) (OFFSET unless channelled)."""
    F = bvh.n_frames
    quats = _euler_to_quats(bvh)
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


def _continuous_euler(euler: np.ndarray) -> np.ndarray:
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
    euler = _continuous_euler(rot.quat_to_euler(quats, order))  # (F, J, 3)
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


# --------------------------------------------------------------------------------------- resampling


def source_rate(frame_time: float) -> float:
    """Frame rate of a file, snapped to the integer it was printed from (.0083333 -> 120)."""
    fps = 1.0 / frame_time
    nearest = round(fps)
    return float(nearest) if nearest > 0 and abs(fps - nearest) <= _RATE_SNAP_REL * nearest else fps


def resample_times(n_frames: int, src_fps: float, fps: float) -> np.ndarray:
    """Source-frame coordinates of the output frames: k * src_fps / fps for k = 0 .. floor((F-1) * fps / src_fps)."""
    if n_frames == 0:
        return np.zeros(0)
    ratio = src_fps / fps
    n_out = int(np.floor((n_frames - 1) / ratio + 1e-9)) + 1
    return np.minimum(np.arange(n_out) * ratio, n_frames - 1)


def resample(bvh: BVH, fps: float) -> BVH:
    """Resample to `fps`: output frame k is at time k/fps, for every such time within the take.

    The take's duration (F-1) * frame_time is kept (the output has floor(duration * fps) + 1 frames, the
    last one at or before the source's last frame). Rotations are slerped on sign-continuous quaternions
    and re-expressed in each joint's own Euler order; positions and joints with fewer than three rotation
    channels are interpolated linearly. The source rate is snapped to an integer when the frame time was
    printed short (see `source_rate`).
    """
    if not (np.isfinite(fps) and fps > 0):
        raise UserError(f"frame rate must be positive, got {fps}")
    src_fps = source_rate(bvh.frame_time)
    s = resample_times(bvh.n_frames, src_fps, fps)
    F = bvh.n_frames
    if F < 2:
        motion = bvh.motion[: len(s)].copy()
    else:
        i0 = np.minimum(np.floor(s).astype(np.int64), F - 2)
        t = (s - i0)[:, None]
        layout = _rotation_layout(bvh.channels)
        full = [j for j, (order, _) in enumerate(layout) if len(order) == 3]
        partial = [c for order, cols in layout if 0 < len(order) < 3 for c in cols]
        m = bvh.motion.copy()
        # one- or two-axis joints are interpolated per angle: unwrap so 179 -> -179 goes the short way
        m[:, partial] = np.unwrap(m[:, partial], period=360.0, axis=0)
        motion = m[i0] * (1.0 - t) + m[i0 + 1] * t
        if full:
            quats = rot.quat_unroll(_euler_to_quats(bvh)[:, full], axis=0)
            q = rot.quat_slerp(quats[i0], quats[i0 + 1], t[:, :, None])
            for order in {layout[j][0] for j in full}:
                sel = [k for k, j in enumerate(full) if layout[j][0] == order]
                cols = np.array([layout[full[k]][1] for k in sel])
                motion[:, cols] = _continuous_euler(rot.quat_to_euler(q[:, sel], order))
    return BVH(
        names=list(bvh.names),
        parents=bvh.parents.copy(),
        offsets=bvh.offsets.copy(),
        channels=[list(c) for c in bvh.channels],
        end_sites={k: v.copy() for k, v in bvh.end_sites.items()},
        frame_time=1.0 / fps,
        motion=motion,
    )


# ---------------------------------------------------------------------------------------- benchmark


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
