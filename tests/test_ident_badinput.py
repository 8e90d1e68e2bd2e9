"""The bad-input matrix (CONVENTIONS.md, Errors) for every identification entry point: the exception class
is asserted and the caller's arrays are left unchanged."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import quadid as qi
from conftest import simulate_arx


@pytest.fixture
def good():
    rng = np.random.default_rng(3)
    u = np.sign(rng.standard_normal(600))
    y = simulate_arx([1.0, -0.7], [[0.0, 1.0]], u, 0.05 * rng.standard_normal(600))
    return y, u


def frozen(*arrays):
    return [a.copy() for a in arrays]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_output_or_input(good, bad):
    y, u = good
    y2 = y.copy()
    y2[17] = bad
    with pytest.raises(qi.NonFiniteError) as ei:
        qi.IdData(y2, u, 0.01)
    assert ei.value.index == 17 and isinstance(ei.value, ValueError)
    u2 = u.copy()
    u2[5] = bad
    before = frozen(u2)
    with pytest.raises(qi.NonFiniteError):
        qi.IdData(y, u2, 0.01)
    np.testing.assert_array_equal(u2, before[0])


def test_unequal_lengths_and_bad_shapes(good):
    y, u = good
    with pytest.raises(qi.ShapeError):
        qi.IdData(y, u[:-1], 0.01)
    with pytest.raises(qi.ShapeError):
        qi.IdData(np.column_stack([y, y]), u, 0.01)
    with pytest.raises(qi.ShapeError):
        qi.IdData(y, np.zeros((len(y), 2, 2)), 0.01)
    with pytest.raises(qi.ShapeError):
        qi.IdData(y, np.vstack([u, u]), 0.01)  # (2, N): inputs must be columns


@pytest.mark.parametrize("arr", [np.array([True, False] * 50), np.arange(100) * 1j, np.array(["a"] * 100, dtype=object)])
def test_wrong_dtypes_are_type_errors(good, arr):
    with pytest.raises(qi.DTypeError) as ei:
        qi.IdData(arr, np.ones(100), 0.01)
    assert isinstance(ei.value, TypeError)


def test_integer_and_float32_and_strided_inputs_are_accepted(good):
    y, u = good
    ref = qi.arx(qi.IdData(y, u, 0.01), 1, 1, 1)
    big_u = np.column_stack([u, u])[:, 0]  # non-contiguous view
    m = qi.arx(qi.IdData(y, big_u, 0.01), 1, 1, 1)
    np.testing.assert_array_equal(m.params, ref.params)
    m32 = qi.arx(qi.IdData(y.astype(np.float32), u.astype(np.int64), 0.01), 1, 1, 1)
    np.testing.assert_allclose(m32.params, ref.params, rtol=1e-5)
    ub = u.astype(">f8")  # big-endian
    np.testing.assert_array_equal(qi.arx(qi.IdData(y, ub, 0.01), 1, 1, 1).params, ref.params)


@pytest.mark.parametrize("ts", [0.0, -0.004, np.nan, np.inf, "fast"])
def test_bad_sample_time(good, ts):
    y, u = good
    with pytest.raises(qi.InvalidParameterError):
        qi.IdData(y, u, ts)


def test_too_short_for_the_order(good):
    y, u = good
    d = qi.IdData(y[:12], u[:12], 0.01)
    with pytest.raises(qi.TooShortError) as ei:
        qi.arx(d, 6, 6, 1)
    assert ei.value.needed > ei.value.got or "parameters" in str(ei.value)
    with pytest.raises(qi.TooShortError):
        qi.iv(d, 6, 6, 1)


def test_constant_input_is_not_exciting(good):
    y, _ = good
    u = np.full(len(y), 3.0)
    before = frozen(y, u)
    with pytest.raises(qi.ExcitationError) as ei:
        qi.arx(qi.IdData(y, u, 0.01), 2, 2, 1)
    assert (ei.value.needed, ei.value.achieved) == (2, 1)
    np.testing.assert_array_equal(y, before[0])
    np.testing.assert_array_equal(u, before[1])
    sw = qi.arx_sweep(qi.IdData(y, u, 0.01), na=[1, 2], nb=[1, 2], nk=[1])
    assert {r["status"] for r in sw.table if r["nb"] == 2} == {"not_excited"}


def test_negative_or_non_integer_orders(good):
    y, u = good
    d = qi.IdData(y, u, 0.01)
    for kw in (dict(na=-1, nb=1, nk=1), dict(na=1, nb=1, nk=-1), dict(na=1.5, nb=1, nk=1), dict(na=1, nb=[1, 2], nk=1)):
        with pytest.raises((qi.InvalidParameterError, qi.ShapeError)):
            qi.arx(d, **kw)
    with pytest.raises(qi.InvalidParameterError):
        qi.arx(d, 0, 0, 0)
    with pytest.raises(qi.InvalidParameterError):
        qi.arx_sweep(d, na=[], nb=[1], nk=[1])
    with pytest.raises(qi.InvalidParameterError):
        qi.arx_sweep(d, criterion="bic")
    with pytest.raises(qi.InvalidParameterError):
        qi.arx_sweep(d, criterion="val_fit")


def test_rank_deficient_duplicate_inputs(good):
    y, u = good
    with pytest.raises(qi.RankDeficientError) as ei:
        qi.arx(qi.IdData(y, np.column_stack([u, u]), 0.01), 1, [1, 1], [1, 1])
    assert ei.value.rank == 2 and ei.value.cols == 3


def test_huge_orders_hit_the_resource_guard(good):
    y, u = good
    with pytest.raises(qi.ResourceLimitError):
        qi.arx(qi.IdData(y, u, 0.01), 5000, 1, 1)


def test_unstable_model_simulation_raises():
    m = qi.PolyModel([1.0, -1.2], [[0.0, 1.0]], 0.01, na=1, nb=[1], nk=[1])
    assert not m.is_stable
    with pytest.raises(qi.UnstableSimulationError) as ei:
        m.simulate(np.ones(10000))
    assert ei.value.max_pole_radius == pytest.approx(1.2)


def test_compare_resid_predict_bad_arguments(good):
    y, u = good
    d = qi.IdData(y, u, 0.01)
    m = qi.arx(d, 1, 1, 1)
    with pytest.raises(qi.InvalidParameterError):
        qi.compare("model", d)
    with pytest.raises(qi.InvalidParameterError):
        qi.compare(m, (y, u))
    with pytest.raises(qi.InvalidParameterError):
        m.predict(d, horizon=0)
    with pytest.raises(qi.ShapeError):
        qi.compare(m, qi.IdData(y, np.column_stack([u, u]), 0.01))
    with pytest.raises(qi.InvalidParameterError):
        qi.resid(m, d, confidence=1.5)
    with pytest.raises(qi.InvalidParameterError):
        qi.resid(m, d, max_lag=0)
    with pytest.raises(qi.TooShortError):
        qi.resid(m, d, max_lag=5000)


def test_prbs_bad_arguments():
    with pytest.raises(qi.InvalidParameterError):
        qi.prbs(1)
    with pytest.raises(qi.InvalidParameterError):
        qi.prbs(21)
    with pytest.raises(qi.InvalidParameterError):
        qi.prbs(7, state=0)
    with pytest.raises(qi.InvalidParameterError):
        qi.prbs(7, clock=0)
    with pytest.raises(qi.InvalidParameterError):
        qi.prbs(7, amplitude=-1.0)
    with pytest.raises(qi.InvalidParameterError):
        qi.prbs_design(0.0, 10.0, 0.004)
    with pytest.raises(qi.InvalidParameterError):
        qi.prbs_design(0.05, 10.0, 0.004, ratio=7)
    with pytest.raises(qi.InvalidParameterError):
        qi.prbs_design(5.0, 1.0, 0.004)
    with pytest.raises(qi.NonFiniteError):
        qi.excitation_order([1.0, np.nan, 2.0])


def test_load_rejects_foreign_files(tmp_path):
    p = tmp_path / "x.json"
    p.write_text('{"schema": "other"}')
    with pytest.raises(qi.LogFormatError):
        qi.load(p)
    p.write_text("not json")
    with pytest.raises(qi.LogFormatError):
        qi.load(p)
    with pytest.raises(FileNotFoundError):
        qi.load(tmp_path / "missing.json")
    with pytest.raises(qi.InvalidParameterError):
        qi.save(object(), tmp_path / "y.json")
    assert not (tmp_path / "y.json").exists()


def test_panic_guard_maps_to_internal_error():
    with pytest.raises(qi.InternalError) as ei:
        qi._core._trigger_panic()
    assert isinstance(ei.value, Exception) and "bug" in str(ei.value)


# -- property tests -----------------------------------------------------------------------


@given(scale_u=st.floats(0.01, 100.0), scale_y=st.floats(0.01, 100.0), seed=st.integers(0, 10_000))
def test_scaling_u_and_y_scales_b_and_leaves_a(scale_u, scale_y, seed):
    rng = np.random.default_rng(seed)
    u = np.sign(rng.standard_normal(400))
    y = simulate_arx([1.0, -0.5, 0.1], [[0.0, 0.8, 0.3]], u, 0.1 * rng.standard_normal(400))
    m = qi.arx(qi.IdData(y, u, 0.01), 2, 2, 1)
    ms = qi.arx(qi.IdData(scale_y * y, scale_u * u, 0.01), 2, 2, 1)
    np.testing.assert_allclose(ms.a, m.a, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(ms.b, m.b * scale_y / scale_u, rtol=1e-8, atol=1e-12)


@given(shift=st.integers(0, 50), seed=st.integers(0, 10_000))
def test_time_shift_changes_nothing(shift, seed):
    rng = np.random.default_rng(seed)
    u = np.sign(rng.standard_normal(500))
    y = simulate_arx([1.0, -0.5], [[0.0, 1.0]], u, 0.1 * rng.standard_normal(500))
    m = qi.arx(qi.IdData(y, u, 0.01), 1, 1, 1)
    # Same samples, later start time: identical estimate.
    m2 = qi.arx(qi.IdData(y, u, 0.01, t_start=shift * 0.01), 1, 1, 1)
    np.testing.assert_array_equal(m.params, m2.params)
    # Dropping the first samples changes only which rows enter; estimates stay close.
    m3 = qi.arx(qi.IdData(y[shift:], u[shift:], 0.01), 1, 1, 1)
    assert np.max(np.abs(m3.params - m.params)) < 0.1


def test_model_simulate_and_constructor_bad_input():
    m = qi.PolyModel([1.0, -0.5], [[0.0, 1.0]], 0.01, na=1, nb=[1], nk=[1])
    with pytest.raises(qi.ShapeError):
        m.simulate(np.ones((10, 2)))
    with pytest.raises(qi.NonFiniteError):
        m.simulate([1.0, np.nan])
    with pytest.raises(qi.DTypeError):
        m.simulate(np.array([True, False]))
    with pytest.raises(qi.InvalidParameterError):
        qi.PolyModel([2.0, -0.5], [[0.0, 1.0]], 0.01, na=1, nb=[1], nk=[1])
    with pytest.raises(qi.ShapeError):
        qi.PolyModel([1.0, -0.5], [[0.0, 1.0]], 0.01, na=2, nb=[1], nk=[1])
    with pytest.raises(qi.InvalidParameterError):
        qi.PolyModel([1.0, -0.5], [[0.0, 1.0]], 0.0, na=1, nb=[1], nk=[1])


def test_merge_and_slicing_bad_input(good):
    y, u = good
    d1 = qi.IdData(y, u, 0.01)
    with pytest.raises(qi.ShapeError):
        qi.IdData.merge(d1, qi.IdData(y, u, 0.02))
    with pytest.raises(qi.ShapeError):
        qi.IdData.merge(d1, qi.IdData(y, np.column_stack([u, u]), 0.01))
    with pytest.raises(qi.InvalidParameterError):
        qi.IdData.merge(d1, "data")
    with pytest.raises(qi.InvalidParameterError):
        d1[::2]
    with pytest.raises(qi.TooShortError):
        d1[5:6]
    with pytest.raises(qi.InvalidParameterError):
        d1.split(1.0)
    with pytest.raises(qi.ShapeError):
        _ = qi.IdData.merge(d1, d1).y


def test_rig_bad_input():
    a, b = qi.sim.thesis_arx10105()
    n = 100
    with pytest.raises(qi.ShapeError):
        qi.sim.rig(a, b, 0.004, np.zeros(n), np.zeros(n - 1))
    with pytest.raises(qi.InvalidParameterError):
        qi.sim.rig(a, np.r_[1.0, b[1:]], 0.004, np.zeros(n), np.zeros(n))  # direct feedthrough in a loop
    with pytest.raises(qi.InvalidParameterError):
        qi.sim.rig(a, b, -0.004, np.zeros(n), np.zeros(n))
    with pytest.raises(qi.InvalidParameterError):
        qi.sim.rig(a, b, 0.004, np.zeros(n), np.zeros(n), sensor_noise=-1.0)
    with pytest.raises(qi.NonFiniteError):
        qi.sim.rig(a, b, 0.004, np.full(n, np.nan), np.zeros(n))
    with pytest.raises(qi.UnstableSimulationError):
        qi.sim.rig(a, b, 0.004, np.ones(20000), np.zeros(20000), sign=1.0)


def test_rig_is_reproducible_and_echoes_its_seed():
    a, b = qi.sim.thesis_arx10105()
    exc = qi.prbs(7, clock=4, amplitude=20.0)
    r1 = qi.sim.rig(a, b, 0.004, np.zeros(exc.size), exc, sensor_noise=0.3, seed=11)
    r2 = qi.sim.rig(a, b, 0.004, np.zeros(exc.size), exc, sensor_noise=0.3, seed=11)
    r3 = qi.sim.rig(a, b, 0.004, np.zeros(exc.size), exc, sensor_noise=0.3, seed=12)
    np.testing.assert_array_equal(r1.rate_measured, r2.rate_measured)
    assert not np.array_equal(r1.rate_measured, r3.rate_measured)
    assert r1.seed == 11 and r1.sign == -1.0
    # The recorded plant input is the signed controller output plus the PRBS (Figure 5.47).
    np.testing.assert_allclose(r1.u, r1.sign * r1.controller + exc, atol=1e-12)


def test_core_accepts_any_memory_order_of_the_input_channels(good):
    # The binding borrows C-ordered buffers and copies others; both give the same fit.
    y, u = good
    u2 = np.vstack([u, np.roll(u, 7)])  # (nu, N), C order
    f_c = qi._core.arx_fit([y], [u2], 1, [1, 1], [1, 2])
    f_f = qi._core.arx_fit([y], [np.asfortranarray(u2)], 1, [1, 1], [1, 2])
    strided = np.repeat(u2, 2, axis=0)[::2]  # rows 0 and 2 of a (4, N) array: a view
    f_s = qi._core.arx_fit([y[::-1][::-1]], [strided], 1, [1, 1], [1, 2])
    np.testing.assert_array_equal(f_c["params"], f_f["params"])
    np.testing.assert_array_equal(f_c["params"], f_s["params"])
