"""Prediction-error models: ARMAX, OE, BJ, PEM refinement, IV4, k-step prediction, sweeps.

References are independent of the estimator: the true polynomials of simulated systems
(seeded noise), a scipy ``least_squares`` minimisation of the same prediction errors written
here with ``scipy.signal.lfilter``, and the analytic k-step prediction-error variance."""

import json
import warnings

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.signal import lfilter

import quadid as qi


def simulate_general(a, b, c, d, f, u, e):
    """``A y = B/F u + C/D e`` from rest (SISO), by lfilter."""
    w = lfilter(b, f, u)
    v = lfilter(c, d, e)
    return lfilter([1.0], a, w + v)


def pred_errors(theta, y, u, na, nb, nc, nd, nf, nk):
    """One-step errors ``e = D/C (A y - B/F u)`` from rest, the criterion of the estimator."""
    o = 0
    a = np.r_[1.0, theta[o : o + na]]
    o += na
    b = np.r_[np.zeros(nk), theta[o : o + nb]]
    o += nb
    c = np.r_[1.0, theta[o : o + nc]]
    o += nc
    d = np.r_[1.0, theta[o : o + nd]]
    o += nd
    f = np.r_[1.0, theta[o : o + nf]]
    v = lfilter(a, [1.0], y) - lfilter(b, f, u)
    return lfilter(d, c, v)


def prbs_u(n, seed):
    rng = np.random.default_rng(seed)
    return np.sign(rng.standard_normal(n))


# -- truth recovery --------------------------------------------------------------------------

ARMAX_TRUE = dict(a=[1.0, -1.5, 0.7], b=[0.0, 1.0, 0.5], c=[1.0, -1.0, 0.2], d=[1.0], f=[1.0])
OE_TRUE = dict(a=[1.0], b=[0.0, 1.0, 0.5], c=[1.0], d=[1.0], f=[1.0, -1.2, 0.5])
BJ_TRUE = dict(a=[1.0], b=[0.0, 1.0, 0.5], c=[1.0, 0.5], d=[1.0, -0.8], f=[1.0, -1.2, 0.5])


def _truth_params(t):
    return np.r_[t["a"][1:], t["b"][1:], t["c"][1:], t["d"][1:], t["f"][1:]]


def _fit(kind, data):
    if kind == "armax":
        return qi.armax(data, 2, 2, 2, 1)
    if kind == "oe":
        return qi.oe(data, 2, 2, 1)
    return qi.bj(data, 2, 1, 1, 2, 1)


@pytest.mark.parametrize("kind,truth", [("armax", ARMAX_TRUE), ("oe", OE_TRUE), ("bj", BJ_TRUE)])
def test_monte_carlo_covers_the_truth_and_the_reported_sd_matches_the_spread(kind, truth):
    # 50 seeded realisations of N = 1000: every estimate lies within 3 reported sd of the truth
    # (allowing the 0.3 % that a normal law puts outside, i.e. at most 2 of the 50 x d cases),
    # and the mean reported sd agrees with the Monte-Carlo standard deviation within 30 %.
    tp = _truth_params(truth)
    runs, n = 50, 1000
    est, sds = [], []
    for k in range(runs):
        rng = np.random.default_rng(1000 + k)
        u = np.sign(rng.standard_normal(n))
        e = 0.3 * rng.standard_normal(n)
        y = simulate_general(truth["a"], truth["b"], truth["c"], truth["d"], truth["f"], u, e)
        m = _fit(kind, qi.IdData(y, u, 0.01))
        assert m.method == kind and m.info["termination"] != "iteration_limit"
        est.append(m.params)
        sds.append(m.std)
    est, sds = np.array(est), np.array(sds)
    outside = np.abs(est - tp) > 3 * sds
    assert outside.sum() <= 2, f"{outside.sum()} of {outside.size} outside 3 sd"
    spread = est.std(axis=0, ddof=1)
    ratio = sds.mean(axis=0) / spread
    assert np.all(np.abs(ratio - 1.0) < 0.3), ratio


def test_scipy_least_squares_reaches_the_same_minimum():
    # The same criterion (zero initial conditions, rows t >= t0) minimised by scipy from the
    # estimator's own starting point: the minima agree to 1e-6 relative.
    rng = np.random.default_rng(3)
    n = 800
    for kind, truth, orders in (
        ("armax", ARMAX_TRUE, (2, 2, 2, 0, 0, 1)),
        ("oe", OE_TRUE, (0, 2, 0, 0, 2, 1)),
        ("bj", BJ_TRUE, (0, 2, 1, 1, 2, 1)),
    ):
        u = np.sign(rng.standard_normal(n))
        e = 0.3 * rng.standard_normal(n)
        y = simulate_general(truth["a"], truth["b"], truth["c"], truth["d"], truth["f"], u, e)
        m = _fit(kind, qi.IdData(y, u, 0.01))
        t0 = m.t0
        x0 = np.asarray(m.info["init_params"])
        ref = least_squares(lambda th: pred_errors(th, y, u, *orders)[t0:], x0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
        np.testing.assert_allclose(m.params, ref.x, rtol=1e-6, atol=1e-9, err_msg=kind)
        rss = float(np.sum(pred_errors(m.params, y, u, *orders)[t0:] ** 2))
        assert abs(m.info["rss"] - rss) <= 1e-9 * rss


def test_pem_refines_an_arx_start_to_the_armax_minimum():
    rng = np.random.default_rng(8)
    n = 1500
    u = prbs_u(n, 8)
    t = ARMAX_TRUE
    y = simulate_general(t["a"], t["b"], t["c"], t["d"], t["f"], u, 0.3 * rng.standard_normal(n))
    data = qi.IdData(y, u, 0.01)
    direct = qi.armax(data, 2, 2, 2, 1)
    start = qi.PolyModel(
        np.r_[1.0, direct.params[:2] * 0.9], np.r_[0.0, direct.params[2:4]], 0.01, na=2, nb=[2], nk=[1], c=[1.0, 0.0, 0.0]
    )
    refined = qi.pem(data, start)
    assert refined.method == "pem" and refined.nc == 2
    np.testing.assert_allclose(refined.params, direct.params, rtol=1e-6, atol=1e-8)
    # The reported history decreases monotonically.
    loss = refined.info["history"]["loss"]
    assert all(b <= a for a, b in zip(loss, loss[1:]))


def test_miso_oe_recovers_both_inputs():
    rng = np.random.default_rng(4)
    n = 3000
    u1, u2 = np.sign(rng.standard_normal(n)), np.sign(rng.standard_normal(n))
    y = lfilter([0, 1.0, 0.4], [1, -0.8], u1) + lfilter([0, 0, 0.5], [1, -1.2, 0.5], u2) + 0.1 * rng.standard_normal(n)
    m = qi.oe(qi.IdData(y, np.column_stack([u1, u2]), 0.01), [2, 1], [1, 2], [1, 2])
    truth = np.r_[1.0, 0.4, 0.5, -0.8, -1.2, 0.5]
    assert m.param_names == ["b1[u0]", "b2[u0]", "b2[u1]", "f1[u0]", "f1[u1]", "f2[u1]"]
    assert np.all(np.abs(m.params - truth) < 4 * m.std), (m.params, m.std)
    assert m.f.shape == (2, 3) and m.nf == [1, 2]


def test_iv4_is_consistent_where_arx_is_biased():
    # A y = B u + v with v = 1/(1 - 0.9 q^-1) e: ARX is biased, IV4 is not.
    rng = np.random.default_rng(5)
    n = 20000
    u = rng.standard_normal(n)
    v = lfilter([1.0], [1.0, -0.9], rng.standard_normal(n))
    y = lfilter([0, 1.0, 0.5], [1.0, -1.5, 0.7], u) + lfilter([1.0], [1.0, -1.5, 0.7], 0.5 * v)
    data = qi.IdData(y, u, 0.01)
    truth = np.array([-1.5, 0.7, 1.0, 0.5])
    m4 = qi.iv4(data, 2, 2, 1)
    ma = qi.arx(data, 2, 2, 1)
    assert m4.method == "iv4"
    assert np.all(np.abs(m4.params - truth) < 4 * m4.std), (m4.params, m4.std)
    assert np.max(np.abs(ma.params - truth)) > 10 * np.max(m4.std)


# -- prediction, simulation, compare ---------------------------------------------------------


def test_one_step_prediction_matches_the_filtered_errors_and_k_step_variance_matches_theory():
    rng = np.random.default_rng(6)
    n = 60000
    u = prbs_u(n, 6)
    t = BJ_TRUE
    sig = 0.3
    y = simulate_general(t["a"], t["b"], t["c"], t["d"], t["f"], u, sig * rng.standard_normal(n))
    m = qi.PolyModel([1.0], t["b"], 0.01, na=0, nb=[2], nk=[1], c=t["c"], d=t["d"], f=t["f"], nf=[2])
    data = qi.IdData(y, u, 0.01)
    e1 = y - m.predict(data, horizon=1)
    ref = pred_errors(_truth_params(t), y, u, 0, 2, 1, 1, 2, 1)
    np.testing.assert_allclose(e1[m.t0 :], ref[m.t0 :], atol=1e-10)
    # k-step error variance sigma^2 sum_{j<k} h(j)^2, h the impulse response of C/(A D).
    h = lfilter(t["c"], t["d"], np.r_[1.0, np.zeros(10)])
    for k in (2, 5):
        ek = y - m.predict(data, horizon=k)
        theory = sig**2 * np.sum(h[:k] ** 2)
        assert abs(np.var(ek[100:]) / theory - 1) < 0.03, (k, np.var(ek[100:]), theory)
    # Long horizons are the simulation; simulation is B/F u.
    sim = m.simulate(u)
    np.testing.assert_allclose(sim, lfilter(t["b"], t["f"], u), atol=1e-10)
    np.testing.assert_allclose(m.predict(data, horizon=None)[m.t0 :], sim[m.t0 :], atol=1e-10)


def test_compare_labels_simulation_and_prediction_and_noise_free_prediction_is_exact():
    u = prbs_u(500, 9)
    t = ARMAX_TRUE
    y = simulate_general(t["a"], t["b"], t["c"], t["d"], t["f"], u, np.zeros(500))
    m = qi.PolyModel(t["a"], t["b"], 0.01, na=2, nb=[2], nk=[1], c=t["c"])
    data = qi.IdData(y, u, 0.01)
    for h in (1, 3, 10):
        np.testing.assert_allclose(m.predict(data, horizon=h)[m.t0 :], y[m.t0 :], atol=1e-9)
    cs = qi.compare(m, data)
    cp = qi.compare(m, data, horizon=3)
    assert cs.mode == "simulation" and cp.mode == "prediction" and cp.horizon == 3
    assert float(cp) > 99.999


def test_json_round_trip_and_old_files_still_load(tmp_path):
    u = prbs_u(800, 10)
    rng = np.random.default_rng(10)
    t = BJ_TRUE
    y = simulate_general(t["a"], t["b"], t["c"], t["d"], t["f"], u, 0.2 * rng.standard_normal(800))
    m = qi.bj(qi.IdData(y, u, 0.01), 2, 1, 1, 2, 1)
    d = json.loads(json.dumps(m.to_dict()))
    m2 = qi.PolyModel.from_dict(d)
    np.testing.assert_array_equal(m2.params, m.params)
    np.testing.assert_array_equal(m2.f, m.f)
    assert (m2.nc, m2.nd, m2.nf, m2.method) == (1, 1, [2], "bj")
    qi.save(m, str(tmp_path / "bj.json"))
    m3 = qi.load(str(tmp_path / "bj.json"))
    np.testing.assert_array_equal(m3.c, m.c)
    # A file written before the general form (no c, d, f keys) is an ARX model.
    old = qi.arx(qi.IdData(y, u, 0.01), 2, 2, 1).to_dict()
    for k in ("c", "d", "f", "nf"):
        old.pop(k)
    mo = qi.PolyModel.from_dict(old)
    assert mo.nc == 0 and mo.nd == 0 and mo.nf == [0] and mo.is_arx_form
    np.testing.assert_array_equal(mo.c, [1.0])


def test_aic_and_fpe_use_the_arx_definitions():
    u = prbs_u(900, 12)
    rng = np.random.default_rng(12)
    t = ARMAX_TRUE
    y = simulate_general(t["a"], t["b"], t["c"], t["d"], t["f"], u, 0.3 * rng.standard_normal(900))
    m = qi.armax(qi.IdData(y, u, 0.01), 2, 2, 2, 1)
    n, dd = m.n_obs, m.params.size
    v = m.info["rss"] / n
    assert n == 900 - m.t0
    assert m.aic == pytest.approx(n * np.log(v) + 2 * dd + n * (np.log(2 * np.pi) + 1), rel=1e-12)
    assert m.fpe == pytest.approx(v * (1 + dd / n) / (1 - dd / n), rel=1e-12)
    assert m.noise_variance == pytest.approx(v, rel=1e-12)


def test_pem_sweep_ranks_the_true_structure_and_matches_single_fits():
    rng = np.random.default_rng(13)
    n = 2000
    u = prbs_u(n, 13)
    t = ARMAX_TRUE
    y = simulate_general(t["a"], t["b"], t["c"], t["d"], t["f"], u, 0.3 * rng.standard_normal(n))
    est, val = qi.IdData(y, u, 0.01).split(0.7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sw = qi.pem_sweep(est, val, "armax", na=[1, 2, 3], nb=[1, 2], nc=[0, 1, 2], nk=[1], criterion="aic")
    assert len(sw.table) == 18
    r = sw.best_row
    assert (r["na"], r["nb"], r["nc"]) == (2, 2, 2) or r["n_params"] >= 6, r
    # Full-tolerance rows are the single fit of their structure; screened rows are within
    # their stated loss bound above it (AIC within 1).
    for row in [r for r in sw.table if r["status"] == "ok"]:
        m = qi.armax(est, row["na"], row["nb"], row["nc"], row["nk"])
        if row["termination"] == "screened":
            assert m.noise_variance <= row["loss"] * (1 + 1e-12)
            assert row["loss"] - m.noise_variance <= row["gap"] * (1 + 1e-9) and row["aic"] - m.aic <= 1.0
        else:
            assert row["gap"] == 0.0 and row["aic"] == pytest.approx(m.aic, rel=1e-9)
    assert sw.best.aic == pytest.approx(r["aic"], rel=1e-9)
    assert "ARMAX sweep" in sw.summary() and sw.to_dict()["kind"] == "pem_sweep_result"
    # The true ARMAX(2,2,2) beats ARX(2,2) (nc = 0) on AIC.
    aic = {(row["na"], row["nb"], row["nc"]): row["aic"] for row in sw.table}
    assert aic[(2, 2, 2)] < aic[(2, 2, 0)] - 10


def test_pem_sweep_best_equals_the_best_of_individual_full_fits():
    # A simulated ARMAX(2,2,2) system; the sweep's choice by AIC and by FPE must be the one
    # obtained by fitting every structure fully and ranking those fits.
    rng = np.random.default_rng(21)
    n = 3000
    u = prbs_u(n, 21)
    t = ARMAX_TRUE
    y = simulate_general(t["a"], t["b"], t["c"], t["d"], t["f"], u, 0.3 * rng.standard_normal(n))
    est = qi.IdData(y, u, 0.01)
    grid = dict(na=[1, 2, 3], nb=[1, 2, 3], nc=[1, 2], nk=[1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for crit in ("aic", "fpe"):
            sw = qi.pem_sweep(est, None, "armax", criterion=crit, **grid)
            full = []
            for row in sw.table:
                try:
                    m = qi.armax(est, row["na"], row["nb"], row["nc"], row["nk"])
                except qi.ConvergenceError:
                    continue
                stable = np.max(np.abs(np.roots(m.a))) < 1.0
                if stable:
                    full.append((getattr(m, crit), row["n_params"], (row["na"], row["nb"], row["nc"])))
            full.sort()
            r = sw.best_row
            assert (r["na"], r["nb"], r["nc"]) == full[0][2], (crit, r, full[:3])
            assert getattr(sw.best, crit) == pytest.approx(full[0][0], rel=1e-12)
    assert any(row["termination"] == "screened" for row in sw.table)


# -- bad input ---------------------------------------------------------------------------------


@pytest.fixture
def armax_data():
    rng = np.random.default_rng(14)
    u = prbs_u(600, 14)
    t = ARMAX_TRUE
    y = simulate_general(t["a"], t["b"], t["c"], t["d"], t["f"], u, 0.3 * rng.standard_normal(600))
    return qi.IdData(y, u, 0.01)


def test_unstable_initial_c_or_f_is_refused(armax_data):
    bad_c = qi.PolyModel([1.0, -1.5, 0.7], [0.0, 1.0, 0.5], 0.01, na=2, nb=[1 + 1], nk=[1], c=[1.0, -2.5, 1.0])
    with pytest.raises(qi.InvalidParameterError, match="initial C"):
        qi.pem(armax_data, bad_c)
    bad_f = qi.PolyModel([1.0], [0.0, 1.0, 0.5], 0.01, na=0, nb=[2], nk=[1], f=[1.0, -2.0], nf=[1])
    with pytest.raises(qi.InvalidParameterError, match="initial F"):
        qi.pem(armax_data, bad_f)


def test_orders_too_high_for_the_data_and_constant_input(armax_data):
    short = armax_data[:30]
    with pytest.raises(qi.TooShortError):
        qi.armax(short, 10, 10, 10, 1)
    const = qi.IdData(armax_data.y, np.ones(len(armax_data)), 0.01)
    with pytest.raises(qi.ExcitationError):
        qi.oe(const, 2, 2, 1)
    with pytest.raises(qi.ResourceLimitError):
        qi.armax(armax_data, 5000, 1, 1, 1)


def test_non_converging_fit_raises_with_the_last_iterate(armax_data):
    with pytest.raises(qi.ConvergenceError) as ei:
        qi.bj(armax_data, 2, 2, 2, 2, 1, max_iter=1)
    err = ei.value
    assert isinstance(err.model, qi.PolyModel) and err.model.method == "bj"
    np.testing.assert_array_equal(err.params, err.model.params)
    assert len(err.history["loss"]) == 1 and np.isfinite(err.history["loss"][0])
    with pytest.raises(qi.InvalidParameterError):
        qi.armax(armax_data, 2, 2, 2, 1, tol=-1.0)


# -- model comparison (Table 5.15 as an object) -------------------------------------------------


def _fit_percent(y, yhat, t0):
    d = y[t0:] - yhat[t0:]
    return 100.0 * (1.0 - np.linalg.norm(d) / np.linalg.norm(y[t0:] - y[t0:].mean()))


def test_compare_models_table_matches_numpy_fits_and_round_trips_through_json():
    # Data at rest for the first 20 samples, so that a simulation from rest (lfilter) is the
    # simulation from the measured initial outputs that compare uses.
    t = ARMAX_TRUE
    sets = {}
    for name, seed in (("PRBS", 30), ("estimation", 31)):
        rng = np.random.default_rng(seed)
        u = prbs_u(3000, seed + 100)
        e = 0.3 * rng.standard_normal(3000)
        u[:20], e[:20] = 0.0, 0.0
        sets[name] = (simulate_general(t["a"], t["b"], t["c"], t["d"], t["f"], u, e), u)
    est = qi.IdData(*sets["estimation"], 0.01)
    val = qi.IdData(*sets["PRBS"], 0.01)
    models = [qi.armax(est, 2, 2, 2, 1), qi.arx(est, 2, 2, 1), qi.oe(est, 2, 2, 1), qi.armax(est, 2, 2, 2, 1)]
    cmp = qi.compare_models(models, {"PRBS": val, "estimation": est})
    assert cmp.names == ["ARMAX2221", "ARX221", "OE221", "ARMAX2221#2"]
    assert cmp.datasets == ["PRBS", "estimation"] and cmp.mode == "simulation"
    for m, row in zip(models, cmp.rows):
        for col, (y, u) in sets.items():
            den = np.convolve(m.a, m.f[0])
            ref = _fit_percent(y, lfilter(m.b, den, u), m.t0)
            assert row["fit"][col] == pytest.approx(ref, abs=1e-9), (row["name"], col)
        assert row["aic"] == pytest.approx(m.aic, rel=1e-12) and row["n_params"] == m.params.size
    # C = 1 - q^-1 + 0.2 q^-2 colours the ARX equation error; the ARMAX errors are white.
    assert cmp.rows[0]["white"]["PRBS"] and not cmp.rows[1]["white"]["PRBS"]
    assert cmp.rows[0]["independent"]["PRBS"]
    # OE minimises the simulation error on its estimation data.
    assert cmp.fit("OE221", "estimation") >= max(cmp.fit(n, "estimation") for n in cmp.names) - 1e-9
    # 3-step prediction: the model's own k-step predictor.
    cp = qi.compare_models({"armax": models[0]}, {"PRBS": val}, horizon=3)
    y, u = sets["PRBS"]
    assert cp.mode == "prediction" and cp.horizon == 3
    ref = _fit_percent(y, models[0].predict(val, horizon=3), models[0].t0)
    assert cp.fit("armax", "PRBS") == pytest.approx(ref, abs=1e-9)
    text = str(cmp)
    assert "ARMAX2221#2" in text and f"{cmp.fit('ARX221', 'PRBS'):.2f}" in text and "yes/yes" in text
    blob = json.dumps(cmp.to_dict(), allow_nan=False)
    back = qi.ModelComparison.from_dict(json.loads(blob))
    assert back.to_dict() == cmp.to_dict() and str(back) == text
    with pytest.raises(qi.InvalidParameterError):
        cmp.fit("ARX221", "square")
    with pytest.raises(qi.InvalidParameterError):
        qi.compare_models([], {"PRBS": val})
    with pytest.raises(qi.ShapeError):
        qi.compare_models(models[:1], {"MISO": qi.IdData(y, np.column_stack([u, u]), 0.01)})


def test_compare_models_keeps_a_row_whose_simulation_diverges():
    rng = np.random.default_rng(32)
    u = prbs_u(1000, 32)
    y = lfilter([0, 1.0], [1, -0.5], u) + 0.1 * rng.standard_normal(1000)
    data = qi.IdData(y, u, 0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # A pole at 1.5: the simulation grows like 1.5^t beyond 1e150 within 1000 samples, the
        # one-step predictor (an FIR filter of the data) does not.
        bad = qi.PolyModel([1.0, -1.5], [0.0, 1.0], 0.01, na=1, nb=[1], nk=[1])
    cmp = qi.compare_models({"bad": bad, "good": qi.arx(data, 1, 1, 1)}, {"val": data})
    assert cmp.fit("bad", "val") is None and "no fit" in cmp.rows[0]["note"]["val"]
    assert cmp.best() == "good" and "-" in str(cmp)
