"""The plain-decimal number codecs of BVH MOTION blocks: writing like printf, reading exactly like float()."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.motion.decimal_text import format_values, parse_decimal_rows


def test_format_values_matches_printf():
    rng = np.random.default_rng(3)
    x = rng.normal(0, 100, (50, 17)) * rng.choice([1e-4, 1, 1e3, 1e7], (50, 17))
    x[0, :6] = [0.0, 1.0, -1.0, 999.9999996, -0.0000004, 123456789.25]
    x[1, :3] = [1e16, -3e17, 5e-7]  # beyond the integer fast path: printf fallback
    for precision in range(0, 10):
        ours = format_values(x, precision).decode().split("\n")
        for row, line in zip(x, ours):
            ref = [f"%.{precision}f" % v for v in row]
            ref = [r[1:] if r.startswith("-") and float(r) == 0 else r for r in ref]  # we print -0 as 0
            assert line.split(" ") == ref
    assert format_values(np.zeros((2, 0))) == b"\n\n"


def test_format_values_fast_path_equals_printf_exactly():
    # values on a 1e-3 grid have no half-way ties, so rounding cannot differ from printf's
    x = np.random.default_rng(4).integers(-10**7, 10**7, (200, 30)) / 1000.0
    assert format_values(x, 6).decode() == "".join(" ".join("%.6f" % v for v in r) + "\n" for r in x)


# <= 15 digits
PLAIN_DECIMAL = st.from_regex(r"\A[+-]?[0-9]{1,8}(\.[0-9]{0,7})?\Z") | st.from_regex(r"\A[+-]?\.[0-9]{1,9}\Z")


@settings(max_examples=150, deadline=None)
@given(
    rows=st.integers(1, 4).flatmap(
        lambda c: st.lists(st.lists(PLAIN_DECIMAL, min_size=c, max_size=c), min_size=1, max_size=5)),
    sep=st.sampled_from([" ", "  ", "\t", " \t "]),
    eol=st.sampled_from(["\n", "\r\n", " \n", "\n\n"]),
    final=st.booleans(),
)
def test_fast_number_parser_agrees_with_float(rows, sep, eol, final):
    text = eol.join(sep.join(r) for r in rows) + (eol if final else "")
    got = parse_decimal_rows(text.encode(), len(rows[0]))
    want = np.array([[float(v) for v in r] for r in rows])
    assert got is not None
    np.testing.assert_array_equal(got, want)
    assert np.array_equal(np.signbit(got), np.signbit(want))  # -0 stays -0, as float() reads it


@pytest.mark.parametrize(
    "text",
    ["1e5 1 2", "nan 1 2", "- 1 2", ". 1 2", "-. 1 2", "1.2.3 1 2", "--1 1 2", "1- 1 2", "0x10 1 2", "1 2",
     "1 2 3 4", "1234567890123456 1 2", "0.00000000000000000000001 1 2", "1 2 3\n4 5"],
)
def test_fast_number_parser_declines_what_it_cannot_read_exactly(text):
    assert parse_decimal_rows(text.encode(), 3) is None
