"""Models and data that do not belong together, the compare() result object, readable reprs
and constructor validation of the identification objects."""

import math
import pickle

import numpy as np
import pytest

import quadid as qi
from conftest import simulate_arx
from quadid import ident


@pytest.fixture
def fitted():
    rng = np.random.default_rng(5)
    n = 1500
    u = np.sign(rng.standard_normal(n))
    y = simulate_arx([1.0, -1.2, 0.5], [[0.0, 0.0, 0.7, 0.2]], u, 0.05 * rng.standard_normal(n))
    d = qi.IdData(y, u, 0.004, output_names=["rate"], input_names=["u_roll"])
    est, val = d.split(0.6)
    return qi.arx(est, 2, 2, 2), est, val, y, u


CALLS = {
    "compare": lambda m, d: qi.compare(m, d),
    "compare k-step": lambda m, d: qi.compare(m, d, horizon=5),
    "resid": lambda m, d: qi.resid(m, d),
    "predict": lambda m, d: m.predict(d),
    "residuals": lambda m, d: m.residuals(d),
    "simulate": lambda m, d: m.simulate(d),
}


@pytest.mark.parametrize("call", list(CALLS))
def test_a_different_sample_time_is_refused_naming_both(fitted, call):
    m, _, val, *_ = fitted
    other = qi.IdData(val.y, val.u, 0.01, output_names=["rate"], input_names=["u_roll"])
    with pytest.raises(qi.DataError, match=r"ts = 0.004 s, the data ts = 0.01 s") as ei:
        CALLS[call](m, other)
    assert (ei.value.what, ei.value.model, ei.value.data) == ("ts", 0.004, 0.01)


@pytest.mark.parametrize("call", list(CALLS))
def test_sample_time_within_the_stated_tolerance_is_the_same(fitted, call):
    m, _, val, *_ = fitted
    near = qi.IdData(val.y, val.u, 0.004 * (1 + 0.5 * qi.ident.TS_RTOL), output_names=["rate"], input_names=["u_roll"])
    CALLS[call](m, near)
    far = qi.IdData(val.y, val.u, 0.004 * (1 + 3 * qi.ident.TS_RTOL), output_names=["rate"], input_names=["u_roll"])
    with pytest.raises(qi.DataError):
        CALLS[call](m, far)


@pytest.mark.parametrize("call", list(CALLS))
def test_channel_counts_and_names_must_agree(fitted, call):
    m, _, val, *_ = fitted
    two = qi.IdData(val.y, np.column_stack([val.u[:, 0], val.u[:, 0]]), 0.004)
    with pytest.raises(qi.ShapeError, match="1 input"):
        CALLS[call](m, two)
    renamed = qi.IdData(val.y, val.u, 0.004, output_names=["pitch"], input_names=["u_roll"])
    with pytest.raises(qi.DataError, match="'rate'.*'pitch'"):
        CALLS[call](m, renamed)
    other_input = qi.IdData(val.y, val.u, 0.004, output_names=["rate"], input_names=["u_pitch"])
    with pytest.raises(qi.DataError, match="u_roll.*u_pitch"):
        CALLS[call](m, other_input)
    # Unnamed data (default names) carries no names to compare.
    CALLS[call](m, qi.IdData(val.y, val.u, 0.004))


def test_compare_result_prints_and_still_is_a_float(fitted):
    m, _, val, *_ = fitted
    r = qi.compare(m, val)
    assert isinstance(r, float) and isinstance(r, ident.CompareResult)
    assert str(r) == f"{float(r):.2f} %" and repr(r) == str(r) and f"{r}" == str(r)
    assert f"{r:.3f}" == f"{float(r):.3f}"
    assert r.mode == "simulation" and r.horizon is None
    # The RMS error and the fit from an independent numpy simulation of the same model.
    a, b = m.a, m.b
    yv, uv = val.y, val.u[:, 0]
    t0 = m.t0
    yh = yv.copy()
    for t in range(t0, len(yv)):
        yh[t] = -sum(a[i] * yh[t - i] for i in range(1, len(a))) + sum(b[l] * uv[t - l] for l in range(len(b)))
    e = yv[t0:] - yh[t0:]
    assert r.rms == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-9)
    fit = 100 * (1 - np.linalg.norm(e) / np.linalg.norm(yv[t0:] - yv[t0:].mean()))
    assert float(r) == pytest.approx(fit, rel=1e-9) and r.fit == float(r)
    assert r.n == len(yv) - t0
    # Arithmetic, comparisons and JSON stay those of a float.
    assert r + 1 == pytest.approx(float(r) + 1) and type(r * 2) is float and r > 50
    import json

    assert json.loads(json.dumps({"fit": r}))["fit"] == pytest.approx(float(r))
    assert pickle.loads(pickle.dumps(r)).rms == r.rms
    k = qi.compare(m, val, horizon=3)
    assert (k.mode, k.horizon) == ("prediction", 3) and "3-step prediction" in k.describe()


def test_reprs_are_readable(fitted):
    m, est, val, *_ = fitted
    assert repr(m).startswith("PolyModel(ARX na=2 nb=2 nk=2, ts=0.004 s, 'rate' <- ['u_roll']")
    assert repr(est) == "IdData(900 samples, ts=0.004 s, output='rate', inputs=['u_roll'])"
    rr = qi.resid(m, val)
    assert repr(rr).startswith(f"ResidResult(N={rr.n}, max_lag=25, white={rr.white}")
    sw = qi.arx_sweep(est, na=[1, 2, 3], nb=[1, 2, 3], nk=[1, 2, 3])
    assert repr(sw).startswith("SweepResult(27 structures (") and "best na=" in repr(sw)


def test_module_namespaces_list_the_api():
    from quadid import cli, data, io

    for mod in (ident, data, io, cli):
        assert sorted(dir(mod)) == sorted(mod.__all__)
        for name in mod.__all__:
            assert hasattr(mod, name), (mod.__name__, name)
    assert "np" not in dir(ident) and "warnings" not in dir(ident)


def _valid(**over):
    kw = dict(a=[1.0, -0.5], b=[0.0, 1.0], ts=0.01, na=1, nb=[1], nk=[1])
    kw.update(over)
    a, b, ts = kw.pop("a"), kw.pop("b"), kw.pop("ts")
    return qi.PolyModel(a, b, ts, **kw)


@pytest.mark.parametrize(
    "over, cls, match",
    [
        (dict(nb=[10**12]), qi.ResourceLimitError, "nb = 1000000000000: at most 2000"),
        (dict(na=2**64), qi.ResourceLimitError, "na = 18446744073709551616"),
        (dict(nb=[-1]), qi.InvalidParameterError, "nb = -1"),
        (dict(nk=[0.5]), qi.InvalidParameterError, "nk = 0.5"),
        (dict(b=[]), qi.ShapeError, "b"),
        (dict(b=np.zeros((1, 2, 2))), qi.ShapeError, "b"),
        (dict(b=[0.0, np.nan]), qi.NonFiniteError, "b"),
        (dict(a=[1.0, np.inf]), qi.NonFiniteError, "a"),
        (dict(b=[1.0, 1.0]), qi.InvalidParameterError, "outside lags"),
        (dict(n_obs=-3), qi.InvalidParameterError, "n_obs"),
        (dict(ts=0.0), qi.InvalidParameterError, "ts"),
        (dict(ts=math.inf), qi.InvalidParameterError, "ts"),
        (dict(params=[0.5, np.nan]), qi.NonFiniteError, "params"),
        (dict(params=[9.0, 9.0]), qi.InvalidParameterError, "params must equal"),
        (dict(aic=math.inf), qi.InvalidParameterError, "aic"),
        (dict(method="nlarx"), qi.InvalidParameterError, "method"),
        (dict(input_names=["a", "b"]), qi.ShapeError, "input_names"),
    ],
)
def test_constructor_refuses_states_its_methods_cannot_handle(over, cls, match):
    with pytest.raises(cls, match=match):
        _valid(**over)


def test_from_dict_validates_like_the_constructor():
    d = _valid().to_dict()
    d["nb"] = [10**12]
    with pytest.raises(qi.ResourceLimitError, match="nb"):
        qi.PolyModel.from_dict(d)
    with pytest.raises(qi.InvalidParameterError, match="missing key 'a'"):
        qi.PolyModel.from_dict({"b": [1.0]})
    with pytest.raises(qi.InvalidParameterError):
        qi.PolyModel.from_dict([1, 2])


def test_orders_are_refused_by_name_with_the_maximum(fitted):
    _, est, *_ = fitted
    with pytest.raises(qi.ResourceLimitError, match=r"na = 18446744073709551616: at most 2000") as ei:
        qi.arx(est, 2**64, 2, 1)
    assert ei.value.limit == ident.MAX_ORDER
    for bad, name in ((-1, "na"), (1.5, "na")):
        with pytest.raises(qi.InvalidParameterError, match=name):
            qi.arx(est, bad, 2, 1)
    with pytest.raises(qi.InvalidParameterError, match="nb"):
        qi.iv(est, 1, -2, 1)
    with pytest.raises(qi.ResourceLimitError, match="na: the grid has"):
        qi.arx_sweep(est, na=range(10**12))


def test_sweep_result_and_data_methods_refuse_by_name(fitted):
    m, est, val, *_ = fitted
    sw = qi.arx_sweep(est, na=[1, 2], nb=[1, 2], nk=[1, 2])
    with pytest.raises(qi.InvalidParameterError, match="k = -1"):
        sw.top(k=-1)
    with pytest.raises(qi.InvalidParameterError, match="t_to"):
        est.time_slice(t_to=float("nan"))
    with pytest.raises(qi.InvalidParameterError, match="t_from"):
        est.time_slice(t_from="a")
    with pytest.raises(qi.InvalidParameterError, match="fraction"):
        est.split(float("nan"))


def test_huge_data_is_refused_by_name_or_gives_the_unit_scale_numbers(fitted):
    # Scaling y and u by the same c scales the residuals by c and leaves every normalised
    # correlation unchanged: large data must reproduce the unit-scale numbers; data beyond
    # MAX_ABS (whose sums of squares would overflow) is refused by name.
    _, _, _, y, u = fitted
    m = qi.arx(qi.IdData(y, u, 0.004), 2, 2, 2)
    ref = qi.resid(m, qi.IdData(y, u, 0.004))
    c = 1e140 / max(np.abs(y).max(), np.abs(u).max())
    big = qi.resid(m, qi.IdData(y * c, u * c, 0.004))
    assert np.all(np.isfinite(big.autocorr)) and math.isfinite(big.q_white) and math.isfinite(big.p_white)
    np.testing.assert_allclose(big.autocorr, ref.autocorr, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(big.crosscorr, ref.crosscorr, rtol=1e-9, atol=1e-12)
    assert big.q_white == pytest.approx(ref.q_white, rel=1e-9)
    assert float(qi.compare(m, qi.IdData(y * c, u * c, 0.004))) == pytest.approx(
        float(qi.compare(m, qi.IdData(y, u, 0.004))), rel=1e-9
    )
    huge = qi.IdData(y * 1e300 / np.abs(y).max(), u * 1e300, 0.004)
    for call in (
        lambda: qi.resid(m, huge),
        lambda: qi.compare(m, huge),
        lambda: qi.arx(huge, 1, 1, 1),
        lambda: m.simulate(u * 1e300),
    ):
        with pytest.raises(qi.DataError, match="1e\\+150"):
            call()


def test_sweep_files_of_the_earlier_layout_still_load(fitted):
    _, est, *_ = fitted
    sw = qi.arx_sweep(est, na=[1, 2], nb=[1, 2], nk=[1, 2])
    d = sw.to_dict()
    old = dict(d)
    old["table"] = [
        {{"loss_sweep": "loss", "aic_sweep": "aic", "fpe_sweep": "fpe"}.get(k, k): v for k, v in r.items() if k != "n_sweep"}
        for r in d["table"]
    ]
    back = qi.SweepResult.from_dict(old)
    assert [r["aic_sweep"] for r in back.table] == [r["aic_sweep"] for r in sw.table]
    assert all(r["n_sweep"] == sw.n_sweep for r in back.table)
    assert back.top(3) == sw.top(3)
