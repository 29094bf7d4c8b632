"""Mutations of a valid input file, driven by any source of choices (hypothesis or a seeded RNG).

A `Chooser` picks integers; the same mutation code serves the property tests (hypothesis draws, so
failures shrink) and the long fuzzer (a `random.Random`, so it runs unattended for hours).
"""
from __future__ import annotations

import random
import re
import struct
from typing import Callable, Protocol


class Chooser(Protocol):
    """A source of choices: an integer in [lo, hi] (both included)."""

    def int(self, lo: int, hi: int) -> int:
        """One integer in [lo, hi]."""


class RandomChooser:
    """Choices from a seeded `random.Random` (the long fuzzer)."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng

    def int(self, lo: int, hi: int) -> int:
        """One integer in [lo, hi]."""
        return self.rng.randint(lo, hi)


# Numbers a careless writer or a corrupt file puts where a sane value belongs.
SPECIAL_NUMBERS = (b"0", b"-0", b"-1", b"1e308", b"-1e308", b"1e309", b"nan", b"NaN", b"inf", b"-inf",
                   b"1e-320", b"5e-324", b"99999999999999999999999", b"-2147483649", b"0.0000001", b"1.5",
                   b"", b"0x10", b"1,5", b"--1", b"1e", b".", b"+")
# Integers for binary header fields (sample rates, channel counts, chunk sizes): zero, one, absurd, wrapped.
SPECIAL_INTS = (0, 1, 2, 3, 7, 255, 256, 65535, 65536, 2**31 - 1, 2**31, 2**32 - 1)
_NUMBER_RE = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_ENCODINGS = ("utf-16", "utf-16-be", "utf-32", "cp1252", "utf-8-sig", "cp037")


def _pick(c: Chooser, seq):
    return seq[c.int(0, len(seq) - 1)]


def truncate(raw: bytes, c: Chooser) -> bytes:
    """Cut the file at any byte."""
    return raw[: c.int(0, len(raw))]


def bit_flip(raw: bytes, c: Chooser) -> bytes:
    """Flip one bit anywhere."""
    if not raw:
        return raw
    i = c.int(0, len(raw) - 1)
    return raw[:i] + bytes([raw[i] ^ (1 << c.int(0, 7))]) + raw[i + 1:]


def _lines(raw: bytes) -> list[bytes]:
    return raw.splitlines(keepends=True) or [raw]


def duplicate_line(raw: bytes, c: Chooser) -> bytes:
    """Repeat one line (1 to 3 extra copies)."""
    lines = _lines(raw)
    i = c.int(0, len(lines) - 1)
    return b"".join(lines[: i + 1] + [lines[i]] * c.int(1, 3) + lines[i + 1:])


def delete_line(raw: bytes, c: Chooser) -> bytes:
    """Drop one line."""
    lines = _lines(raw)
    i = c.int(0, len(lines) - 1)
    return b"".join(lines[:i] + lines[i + 1:])


def swap_lines(raw: bytes, c: Chooser) -> bytes:
    """Exchange two lines."""
    lines = _lines(raw)
    i, j = c.int(0, len(lines) - 1), c.int(0, len(lines) - 1)
    lines[i], lines[j] = lines[j], lines[i]
    return b"".join(lines)


def replace_number(raw: bytes, c: Chooser) -> bytes:
    """Replace one number of a text file with a huge, negative, non-finite or malformed one."""
    spans = [m.span() for m in _NUMBER_RE.finditer(raw)]
    if not spans:
        return raw
    a, b = _pick(c, spans)
    return raw[:a] + _pick(c, SPECIAL_NUMBERS) + raw[b:]


def reencode(raw: bytes, c: Chooser) -> bytes:
    """The same text in another encoding (UTF-16/32, a code page, EBCDIC), or with a non-ASCII byte inserted."""
    mode = c.int(0, len(_ENCODINGS))
    if mode == len(_ENCODINGS):
        i = c.int(0, len(raw))
        return raw[:i] + _pick(c, (b"\xff", b"\xe9", b"\xc3\xa9", b"\x00", b"\xef\xbb\xbf", b"\r")) + raw[i:]
    return raw.decode("latin-1").encode(_ENCODINGS[mode], errors="replace")


def overwrite_int(raw: bytes, c: Chooser) -> bytes:
    """Overwrite a little- or big-endian 16/32-bit field in the first 128 bytes (container headers)."""
    if len(raw) < 4:
        return raw
    fmt = _pick(c, ("<H", "<I", ">H", ">I"))
    size = struct.calcsize(fmt)
    i = c.int(0, min(128, len(raw)) - size)
    value = _pick(c, SPECIAL_INTS) & (0xFFFF if size == 2 else 0xFFFFFFFF)
    return raw[:i] + struct.pack(fmt, value) + raw[i + size:]


def insert_bytes(raw: bytes, c: Chooser) -> bytes:
    """Insert a short run of arbitrary bytes."""
    i = c.int(0, len(raw))
    return raw[:i] + bytes(c.int(0, 255) for _ in range(c.int(1, 8))) + raw[i:]


TEXT = (truncate, bit_flip, duplicate_line, delete_line, swap_lines, replace_number, replace_number,
        reencode, insert_bytes)
BINARY = (truncate, bit_flip, bit_flip, overwrite_int, overwrite_int, insert_bytes, duplicate_line)
Mutation = Callable[[bytes, Chooser], bytes]


def mutate(raw: bytes, c: Chooser, mutations: tuple[Mutation, ...], max_steps: int) -> bytes:
    """Apply 1..max_steps mutations drawn from `mutations` to `raw`."""
    for _ in range(c.int(1, max_steps)):
        raw = _pick(c, mutations)(raw, c)
    return raw
