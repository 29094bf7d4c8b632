"""The vectorised studentized-range tail against scipy.stats.studentized_range (an accurate, slow oracle)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import studentized_range

from analysis.tukey import ptukey_sf


@pytest.mark.parametrize("k, df", [(2, 3), (3, 2), (4, 11), (4, 63), (6, 100), (24, 19), (24, 460), (24, 2000)])
def test_matches_scipy(k, df):
    q = np.array([0.01, 0.3, 1.0, 2.0, 3.0, 3.7, 4.5, 5.5, 7.0, 9.0, 12.0, 20.0])
    np.testing.assert_allclose(ptukey_sf(q, k, df), studentized_range.sf(q, k, df), rtol=0, atol=1e-10)


def test_two_means_is_the_two_sided_t_test():
    from scipy.stats import t

    tt = np.array([0.5, 1.0, 2.5, 4.0])
    np.testing.assert_allclose(ptukey_sf(np.sqrt(2) * tt, 2, 17), 2 * t.sf(tt, 17), atol=1e-12)


def test_nan_stays_nan():
    out = ptukey_sf(np.array([np.nan, 1.0]), 4, 10)
    assert np.isnan(out[0]) and 0 < out[1] < 1
