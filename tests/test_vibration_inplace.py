"""The zero-copy path of qi.vibration.strength (caller's float64 C-ordered array read in place)
gives the same numbers as the copying path and the same typed errors, and leaves the array as
it was."""

import numpy as np
import pytest

import quadid as qi


def test_in_place_and_copy_paths_agree():
    rng = np.random.default_rng(3)
    acc = rng.standard_normal((20_000, 3))
    before = acc.copy()
    a = qi.vibration.strength(acc, 1000.0, window=2.0)  # float64, C order: in place
    b = qi.vibration.strength(np.asfortranarray(acc), 1000.0, window=2.0)  # copied
    c = qi.vibration.strength(acc.tolist(), 1000.0, window=2.0)  # a list: converted
    for k in ("mean", "rms", "peak", "kurtosis"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
        np.testing.assert_array_equal(getattr(a, k), getattr(c, k))
    np.testing.assert_array_equal(acc, before)


def test_in_place_path_reports_non_finite_values():
    acc = np.zeros((5000, 3))
    acc[1234, 2] = np.nan
    with pytest.raises(qi.NonFiniteError) as ei:
        qi.vibration.strength(acc, 1000.0, window=1.0)
    assert ei.value.index == 1234 * 3 + 2
