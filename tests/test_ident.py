"""Identification spine: every figure is checked against an independent numpy/scipy reference."""

import json

import numpy as np
import pytest
import scipy.stats

import quadid as qi
from conftest import regressor, simulate_arx


def test_noise_free_siso_recovered(arx_system):
    y = simulate_arx(arx_system["a"], [arx_system["b"]], arx_system["u"], np.zeros(3000))
    m = qi.arx(qi.IdData(y, arx_system["u"], 0.01), 2, 2, 2)
    np.testing.assert_allclose(m.a, arx_system["a"], atol=1e-9)
    np.testing.assert_allclose(m.b, arx_system["b"], atol=1e-9)
    assert m.param_names == ["a1", "a2", "b2", "b3"]
    assert m.solver == "cholesky"


def test_noise_free_miso_recovered():
    rng = np.random.default_rng(1)
    n = 2500
    u = rng.standard_normal((n, 2))
    a = np.array([1.0, -0.6, 0.2, 0.1])
    b0 = np.array([0.0, 0.9, -0.4, 0.2])
    b1 = np.array([0.0, 0.0, 0.0, 1.5, 0.7])
    y = simulate_arx(a, [b0, b1], u, np.zeros(n))
    m = qi.arx(qi.IdData(y, u, 0.01, input_names=["roll", "pitch"]), 3, [3, 2], [1, 3])
    np.testing.assert_allclose(m.a, a, atol=1e-9)
    np.testing.assert_allclose(m.b[0, :4], b0, atol=1e-9)
    np.testing.assert_allclose(m.b[1], b1, atol=1e-9)
    assert m.nb == (3, 2) and m.nk == (1, 3)
    assert m.param_names[-1] == "b4[pitch]"


@pytest.mark.parametrize("solver", ["auto", "qr"])
def test_matches_numpy_lstsq_on_noisy_data(arx_system, solver):
    d = qi.IdData(arx_system["y"], arx_system["u"], 0.01)
    m = qi.arx(d, 4, 3, 1, solver=solver)
    X, Y = regressor(arx_system["y"], arx_system["u"], 4, [3], [1])
    theta, rss, *_ = np.linalg.lstsq(X, Y, rcond=None)
    np.testing.assert_allclose(m.params, theta, rtol=1e-10, atol=1e-12)
    n, p = X.shape
    assert m.n_obs == n
    V = rss[0] / n
    assert m.noise_variance == pytest.approx(V, rel=1e-9)
    assert m.aic == pytest.approx(n * np.log(V) + 2 * p + n * (np.log(2 * np.pi) + 1), rel=1e-12)
    assert m.fpe == pytest.approx(V * (1 + p / n) / (1 - p / n), rel=1e-9)
    cov = rss[0] / (n - p) * np.linalg.inv(X.T @ X)
    np.testing.assert_allclose(m.cov, cov, rtol=1e-7)


def test_merge_never_builds_regressors_across_experiments(arx_system):
    y, u = arx_system["y"], arx_system["u"]
    d1, d2 = qi.IdData(y[:1200], u[:1200], 0.01), qi.IdData(y[1200:], u[1200:], 0.01)
    m = qi.arx(qi.IdData.merge(d1, d2), 2, 2, 2)
    X1, Y1 = regressor(y[:1200], u[:1200], 2, [2], [2])
    X2, Y2 = regressor(y[1200:], u[1200:], 2, [2], [2])
    theta, *_ = np.linalg.lstsq(np.vstack([X1, X2]), np.concatenate([Y1, Y2]), rcond=None)
    np.testing.assert_allclose(m.params, theta, rtol=1e-10)
    assert m.n_obs == len(Y1) + len(Y2)


def test_parameter_std_matches_monte_carlo():
    rng = np.random.default_rng(5)
    n, runs = 800, 300
    u = np.sign(rng.standard_normal(n))
    a, b = np.array([1.0, -0.8]), np.array([0.0, 1.0])
    est = []
    stds = []
    for _ in range(runs):
        y = simulate_arx(a, [b], u, 0.5 * rng.standard_normal(n))
        m = qi.arx(qi.IdData(y, u, 1.0), 1, 1, 1)
        est.append(m.params)
        stds.append(m.std)
    spread = np.std(est, axis=0, ddof=1)
    reported = np.mean(stds, axis=0)
    # Standard error of a std estimate from 300 runs is about 4 %; allow 15 %.
    np.testing.assert_allclose(reported, spread, rtol=0.15)
    # Unbiased to within the Monte-Carlo standard error (plus the O(1/N) small-sample AR bias).
    bias = np.abs(np.mean(est, axis=0) - [-0.8, 1.0])
    assert np.all(bias < 4 * spread / np.sqrt(runs) + 2.0 / n), bias


def brute_force_sweep(y, u, nas, nbs, nks):
    t0 = max(max(nas), max(nks) + max(nbs) - 1)
    rows = []
    for na in nas:
        for nb in nbs:
            for nk in nks:
                X, Y = regressor(y, u, na, [nb], [nk], t0=t0)
                theta, rss, *_ = np.linalg.lstsq(X, Y, rcond=None)
                n, p = X.shape
                V = rss[0] / n
                rows.append((na, nb, nk, n * np.log(V) + 2 * p + n * (np.log(2 * np.pi) + 1)))
    return rows


def test_sweep_matches_brute_force_numpy_loop(arx_system):
    y, u = arx_system["y"], arx_system["u"]
    grid = dict(na=range(1, 5), nb=range(1, 5), nk=range(0, 4))
    sw = qi.arx_sweep(qi.IdData(y, u, 0.01), **grid)
    ref = brute_force_sweep(y, u, list(grid["na"]), list(grid["nb"]), list(grid["nk"]))
    assert len(sw.table) == len(ref)
    for row, (na, nb, nk, aic) in zip(sw.table, ref):
        assert (row["na"], row["nb"], row["nk"]) == (na, nb, nk)
        assert row["aic_sweep"] == pytest.approx(aic, abs=1e-6 * abs(aic))
    best_ref = min(ref, key=lambda r: r[3])
    assert (sw.best.na, sw.best.nb, sw.best.nk) == best_ref[:3]
    # The chosen structure contains the true one (na = 2, input lags 2..3).
    assert sw.best.na == 2 and sw.best.nk <= 2 and sw.best.nk + sw.best.nb - 1 >= 3
    json.dumps(sw.table)  # JSON-friendly rows


def test_sweep_validation_fit_equals_compare(arx_system):
    y, u = arx_system["y"], arx_system["u"]
    est, val = qi.IdData(y, u, 0.01).split(0.6)
    sw = qi.arx_sweep(est, val, na=[1, 2, 3], nb=[2, 3], nk=[1, 2], criterion="val_fit")
    for i, row in enumerate(sw.table):
        m = sw.model(i)
        # Parameters equal a numpy fit on the common rows.
        X, Y = regressor(est.y, est.u, row["na"], [row["nb"]], [row["nk"]], t0=4)
        theta, *_ = np.linalg.lstsq(X, Y, rcond=None)
        np.testing.assert_allclose(m.params, theta, rtol=1e-8, atol=1e-11)
        assert row["val_fit"] == pytest.approx(qi.compare(m, val), rel=1e-9)
    assert sw.best_row["val_fit"] == max(r["val_fit"] for r in sw.table)


def test_miso_sweep_matches_numpy():
    rng = np.random.default_rng(8)
    n = 1500
    u = np.sign(rng.standard_normal((n, 2)))
    y = simulate_arx([1.0, -0.5], [[0.0, 1.0, 0.3], [0.0, -0.7, 0.2]], u, 0.05 * rng.standard_normal(n))
    d = qi.IdData(y, u, 0.01)
    sw = qi.arx_sweep(d, na=[1, 2], nb=[1, 2, 3], nk=[0, 1])
    t0 = max(2, 1 + 3 - 1)
    for i, row in enumerate(sw.table):
        X, Y = regressor(y, u, row["na"], [row["nb"]] * 2, [row["nk"]] * 2, t0=t0)
        theta, rss, *_ = np.linalg.lstsq(X, Y, rcond=None)
        np.testing.assert_allclose(sw.model(i).params, theta, rtol=1e-8, atol=1e-11)
        assert row["loss_sweep"] == pytest.approx(rss[0] / len(Y), rel=1e-8)
    assert (sw.best.na, sw.best.nb, sw.best.nk) == (1, (2, 2), (1, 1))


def numpy_simulate(a, b, u, y):
    t0 = max(len(a) - 1, len(b) - 1)
    out = y.copy()
    for t in range(t0, len(y)):
        v = sum(b[l] * u[t - l] for l in range(len(b)))
        v -= sum(a[i] * out[t - i] for i in range(1, len(a)))
        out[t] = v
    return out, t0


def test_compare_simulation_and_prediction_against_numpy(arx_system):
    y, u = arx_system["y"], arx_system["u"]
    d = qi.IdData(y, u, 0.01)
    m = qi.arx(d, 2, 2, 2)
    yhat, t0 = numpy_simulate(m.a, m.b, u, y)
    ys = y[t0:]
    fit = 100 * (1 - np.linalg.norm(ys - yhat[t0:]) / np.linalg.norm(ys - ys.mean()))
    assert qi.compare(m, d) == pytest.approx(fit, rel=1e-10)
    # One-step prediction: the ARX predictor with measured past outputs.
    X, Y = regressor(y, u, 2, [2], [2])
    p1 = X @ m.params
    fit1 = 100 * (1 - np.linalg.norm(Y - p1) / np.linalg.norm(Y - Y.mean()))
    assert qi.compare(m, d, horizon=1) == pytest.approx(fit1, rel=1e-10)
    # 3-step prediction, computed the long way for a few instants.
    p3 = m.predict(d, horizon=3)
    for t in (10, 500, 2999):
        z = y.copy()
        for s in range(t - 2, t + 1):
            z[s] = sum(m.b[l] * u[s - l] for l in range(len(m.b))) - m.a[1] * z[s - 1] - m.a[2] * z[s - 2]
        assert p3[t] == pytest.approx(z[t], rel=1e-10)


def test_resid_against_hand_computation(arx_system):
    y, u = arx_system["y"], arx_system["u"]
    d = qi.IdData(y, u, 0.01)
    m = qi.arx(d, 2, 2, 2)
    r = qi.resid(m, d, max_lag=20, confidence=0.99)
    X, Y = regressor(y, u, 2, [2], [2])
    e = Y - X @ m.params
    uu = u[m.t0 :]
    ec, uc = e - e.mean(), uu - uu.mean()
    n = len(e)
    acf = np.array([np.dot(ec[k:], ec[: n - k]) for k in range(21)]) / np.dot(ec, ec)
    np.testing.assert_allclose(r.autocorr, acf, atol=1e-12)
    norm = np.sqrt(np.dot(ec, ec) * np.dot(uc, uc))
    ccf = [np.dot(ec[k:], uc[: n - k]) if k >= 0 else np.dot(ec[: n + k], uc[-k:]) for k in range(-20, 21)]
    np.testing.assert_allclose(r.crosscorr, np.array(ccf) / norm, atol=1e-12)
    assert r.bound == pytest.approx(scipy.stats.norm.ppf(0.995) / np.sqrt(n), rel=1e-9)
    q = n * (n + 2) * np.sum(acf[1:] ** 2 / (n - np.arange(1, 21)))
    assert r.q_white == pytest.approx(q, rel=1e-10)
    assert r.p_white == pytest.approx(scipy.stats.chi2.sf(q, 20), rel=1e-8)
    s = n * np.sum((np.array(ccf) / norm) ** 2)
    assert r.p_indep[0] == pytest.approx(scipy.stats.chi2.sf(s, 41), rel=1e-8)
    # The true structure with white equation noise passes both tests.
    assert r.white and r.independent
    assert list(r.lags) == list(range(21)) and list(r.cross_lags) == list(range(-20, 21))


def test_resid_detects_an_undermodelled_system(arx_system):
    d = qi.IdData(arx_system["y"], arx_system["u"], 0.01)
    r = qi.resid(qi.arx(d, 1, 1, 2), d)
    assert not r.white
    assert not r.independent


def test_iv_matches_numpy_iv_and_is_consistent_for_output_error():
    rng = np.random.default_rng(9)
    n = 20000
    u = rng.standard_normal(n)
    a, b = np.array([1.0, -1.5, 0.7]), np.array([0.0, 1.0, 0.5])
    x = simulate_arx(a, [b], u, np.zeros(n))
    y = x + 0.5 * rng.standard_normal(n)
    d = qi.IdData(y, u, 0.1)
    m = qi.iv(d, 2, 2, 1)
    # numpy IV: instruments from the simulated first-stage ARX model.
    X, Y = regressor(y, u, 2, [2], [1])
    th_arx, *_ = np.linalg.lstsq(X, Y, rcond=None)
    a1 = np.concatenate([[1.0], th_arx[:2]])
    b1 = np.concatenate([[0.0], th_arx[2:]])
    xs = simulate_arx(a1, [b1], u, np.zeros(n))
    Z, _ = regressor(xs, u, 2, [2], [1])
    th_iv = np.linalg.solve(Z.T @ X, Z.T @ Y)
    np.testing.assert_allclose(m.params, th_iv, rtol=1e-9)
    assert np.max(np.abs(m.params - [-1.5, 0.7, 1.0, 0.5])) < 0.05
    assert np.max(np.abs(th_arx - [-1.5, 0.7, 1.0, 0.5])) > 0.1  # ARX is biased here
    assert m.method == "iv" and m.solver == "lu"


def test_model_methods_and_control_round_trip(arx_system, tmp_path):
    import control

    d = qi.IdData(arx_system["y"], arx_system["u"], 0.01)
    m = qi.arx(d, 2, 2, 2)
    np.testing.assert_allclose(np.sort(np.abs(m.poles())), np.sort(np.abs(np.roots(m.a))))
    assert m.is_stable
    assert m.dc_gain == pytest.approx(m.b.sum() / m.a.sum())
    tf = m.to_control()
    uu = arx_system["u"][:300]
    resp = control.forced_response(tf, T=np.arange(300) * 0.01, U=uu)
    np.testing.assert_allclose(m.simulate(uu), np.ravel(resp.outputs), atol=1e-10)
    path = qi.save(m, tmp_path / "m.json")
    m2 = qi.load(path)
    assert isinstance(m2, qi.PolyModel)
    np.testing.assert_array_equal(m2.params, m.params)
    np.testing.assert_array_equal(m2.cov, m.cov)
    assert json.loads(path.read_text())["schema"] == "quadid/1"
    text = m.summary()
    assert "a1" in text and "AIC" in text


def test_prbs_properties():
    x = qi.prbs(9, clock=3, amplitude=2.5, state=7)
    assert x.shape == (511 * 3,)
    assert set(np.unique(x)) == {-2.5, 2.5}
    assert np.sum(x > 0) == 256 * 3  # 2^(n-1) ones per period
    # A maximal-length sequence has a two-valued periodic autocorrelation: N at lag 0, -1 elsewhere.
    s = np.sign(qi.prbs(7))
    acf = [np.dot(s, np.roll(s, k)) for k in range(127)]
    assert acf[0] == 127 and set(acf[1:]) == {-1.0}
    # The start state shifts the sequence.
    s2 = np.sign(qi.prbs(7, state=77))
    assert any(np.array_equal(s2, np.roll(s, k)) for k in range(127))


def test_prbs_design_eq_4_14():
    d = qi.prbs_design(0.016, 10.0, 0.004)
    dt = 0.6 * np.pi * 0.016
    assert d.dt_exact == pytest.approx(dt)
    assert d.clock == round(dt / 0.004) == 8
    assert d.length == 2**d.nbits - 1
    assert d.length * d.dt >= 4 * 10.0 > (2 ** (d.nbits - 1) - 1) * d.dt


def test_excitation_order():
    assert qi.excitation_order(np.ones(500)) == 1
    assert qi.excitation_order(np.sin(0.3 * np.arange(3000)), max_order=20) == 2
    assert qi.excitation_order(qi.prbs(4, n_samples=15 * 40), max_order=40) == 15
    rng = np.random.default_rng(0)
    assert qi.excitation_order(rng.standard_normal(3000)) == 50


def test_stats_functions_match_scipy():
    for x, k in [(0.5, 1), (3.0, 2), (25.0, 25), (80.0, 51), (200.0, 41)]:
        assert qi._core.chi2_sf(x, k) == pytest.approx(scipy.stats.chi2.sf(x, k), rel=1e-10)
    for p in (0.9, 0.95, 0.99, 0.999):
        assert qi._core.norm_ppf(0.5 + p / 2) == pytest.approx(scipy.stats.norm.ppf(0.5 + p / 2), rel=1e-12)


def test_iddata_split_detrend_slice():
    y = np.arange(100.0)
    u = np.column_stack([np.ones(100), 2 * np.arange(100.0)])
    d = qi.IdData(y, u, 0.5, input_names=["a", "b"])
    est, val = d.split(0.7)
    assert est.n_samples == 70 and val.n_samples == 30
    np.testing.assert_array_equal(val.y, y[70:])
    assert val.time[0] == pytest.approx(35.0)
    dt = d.detrend("linear")
    np.testing.assert_allclose(dt.y, 0.0, atol=1e-9)
    assert d.detrend().trend[0]["y"] == pytest.approx(49.5)
    s = d.time_slice(10.0, 20.0)
    np.testing.assert_array_equal(s.y, y[20:40])
    m = qi.IdData.merge(est, val)
    assert m.n_experiments == 2 and m.n_samples == 100
