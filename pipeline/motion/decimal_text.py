"""Plain-decimal text <-> float64 arrays, vectorised: the two number codecs behind BVH MOTION blocks.

`parse_decimal_rows` reads rows of plain decimals exactly as float() would (None when the text is not plain,
for the caller's slower general path); `format_values` writes rows as '%.{precision}f' text.
"""
from __future__ import annotations

import functools
import re

import numpy as np

# Above this magnitude (after scaling by 10**precision) the integer digit formatter could lose exactness.
_FAST_FORMAT_LIMIT = 2.0**52
_NEG_ZERO_RE = re.compile(r"(?<![0-9.])-(0(?:\.0*)?)(?=[ \n])")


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
