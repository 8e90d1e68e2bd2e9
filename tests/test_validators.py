"""The shared validators every entry point uses (quadid._arrays), on their edge values."""

import math

import numpy as np
import pytest

import quadid as qi
from quadid._arrays import MAX_ABS_VALUE, as_float_array, positive


def test_magnitudes_up_to_the_limit_pass_and_beyond_are_refused_by_name():
    ok = as_float_array([MAX_ABS_VALUE, -MAX_ABS_VALUE], "x")
    assert np.all(np.isfinite(ok))
    # The norm of a 3-vector and the difference of two samples at the limit stay finite.
    assert math.isfinite(math.sqrt(3.0) * MAX_ABS_VALUE)
    assert math.isfinite(MAX_ABS_VALUE - (-MAX_ABS_VALUE))
    with pytest.raises(qi.DataError, match=r"acc: values up to 1e\+308") as ei:
        as_float_array([1.0, -1e308], "acc")
    assert ei.value.limit == MAX_ABS_VALUE and ei.value.what == "acc"


def test_magnitude_is_checked_when_the_kernel_scans_finiteness():
    with pytest.raises(qi.DataError):
        as_float_array([np.nan, 1e308], "gyro", finite=False)
    out = as_float_array([np.nan, 1.0], "gyro", finite=False)
    assert np.isnan(out[0])


@pytest.mark.parametrize("v", [5e-324, 1e-310, 0.0, -1.0, math.nan, math.inf, 10**400])
def test_positive_refuses_subnormal_zero_negative_nonfinite(v):
    with pytest.raises(qi.InvalidParameterError, match="ts"):
        positive(v, "ts")


def test_positive_accepts_the_smallest_normal_float():
    tiny = float(np.finfo(float).tiny)
    assert positive(tiny, "ts") == tiny and 1.0 / tiny < math.inf


def test_barometric_altitude_of_extreme_pressures_is_finite_and_exact():
    # h = h0 + 8453.669 ln(p0 / p) (THESIS eq 3.16) evaluated as ln p0 - ln p.
    p = np.array([1e-300, 101325.0, 1e300])
    h = qi.calib.barometric_altitude(p, 101325.0)
    expect = 8453.669 * (math.log(101325.0) - np.log(p))
    np.testing.assert_allclose(h, expect, rtol=1e-12)
