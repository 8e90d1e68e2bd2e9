"""Bad input to the grey-box estimators raises typed errors and leaves inputs untouched."""

import numpy as np
import pytest

import quadid.greybox as gb
from quadid.errors import DTypeError, ExcitationError, InvalidParameterError, NonFiniteError, ShapeError, TooShortError


def test_periods_must_be_positive():
    for bad in ([0.0], [-1.0, 1.0], [1.0, float("nan")]):
        with pytest.raises((InvalidParameterError, NonFiniteError)):
            gb.bifilar_inertia(1.05, 0.15, 0.6, bad)
        with pytest.raises((InvalidParameterError, NonFiniteError)):
            gb.pendulum_check(0.6, bad)


@pytest.mark.parametrize("kw", [{"mass": -1.0}, {"mass": float("nan")}, {"b": 0.0}, {"length": -0.6}, {"g": 0.0}])
def test_bad_rig_values(kw):
    args = {"mass": 1.05, "b": 0.15, "length": 0.6}
    g = kw.pop("g", 9.81)
    args.update(kw)
    with pytest.raises(InvalidParameterError):
        gb.bifilar_inertia(args["mass"], args["b"], args["length"], [1.1], g=g)


def test_bad_sigmas_and_sources():
    with pytest.raises(InvalidParameterError):
        gb.bifilar_inertia(1.05, 0.15, 0.6, [1.1], sigma_b=-0.001)
    with pytest.raises(InvalidParameterError):
        gb.bifilar_inertia(1.05, 0.15, 0.6)
    with pytest.raises(InvalidParameterError):
        gb.bifilar_inertia(1.05, 0.15, 0.6, [1.1], signal=np.zeros(100), fs=100)


def test_bad_arrays_and_no_mutation():
    w = np.linspace(100, 1000, 20)
    f = 1e-5 * w**2
    keep = (w.copy(), f.copy())
    with pytest.raises(ShapeError):
        gb.test_bed(w, f[:-1])
    with pytest.raises(NonFiniteError):
        gb.test_bed(np.where(w > 500, np.nan, w), f)
    with pytest.raises(DTypeError):
        gb.test_bed(w > 0, f)
    with pytest.raises(ExcitationError):
        gb.fit_through_origin(np.zeros(5), np.ones(5))
    with pytest.raises(TooShortError):
        gb.estimate_period(np.ones(5), 100.0)
    with pytest.raises(ExcitationError):
        gb.estimate_period(np.zeros(100), 100.0)
    with pytest.raises(InvalidParameterError):
        gb.estimate_period(np.sin(np.arange(100)), 0.0)
    with pytest.raises(InvalidParameterError):
        gb.motor_time_constant(np.r_[0.0, np.zeros(19)], np.arange(20.0))
    with pytest.raises(InvalidParameterError):
        gb.hover_model(-1.0, [0.01, 0.01, 0.02])
    with pytest.raises(InvalidParameterError):
        gb.hover_model(1.0, [0.01, 0.0, 0.02])
    with pytest.raises(ShapeError):
        gb.hover_model(1.0, [0.01, 0.02])
    gb.test_bed(w, f)
    np.testing.assert_array_equal(w, keep[0])
    np.testing.assert_array_equal(f, keep[1])
