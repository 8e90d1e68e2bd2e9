"""quadid.anfis against an independent numpy implementation of the same hybrid algorithm
(benches/peer_anfis.py), known functions, NARX models and input selection on the rig."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import quadid as qi
from quadid import anfis

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benches"))
import peer_anfis as peer  # noqa: E402


def surface(n, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (n, 3))
    y = np.sin(2.0 * x[:, 0]) * np.cos(x[:, 1]) + 0.5 * x[:, 2] ** 2 + 0.01 * rng.standard_normal(n)
    return x, y


def test_first_forward_pass_matches_numpy_lstsq():
    x, y = surface(2000)
    m = anfis.fit(x, y, mfs=2, epochs=1)
    mfs, rules = peer.grid_premises(x, [2, 2, 2])
    ref = peer.lstsq_consequents(x, y, mfs, rules)
    got = np.asarray(m.info["first_consequents"])
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    for i in range(3):
        np.testing.assert_allclose(m.membership(i)["params"], mfs[i], rtol=1e-14)
    assert m.rank == m.n_consequents == 32


def test_training_history_matches_numpy():
    x, y = surface(3000, seed=1)
    xc, yc = surface(800, seed=2)
    epochs = 40
    m = anfis.fit(x, y, mfs=2, epochs=epochs, step=0.05, check=(xc, yc))
    mfs, rules = peer.grid_premises(x, [2, 2, 2])
    ref = peer.hybrid(x, y, mfs, rules, epochs, step=0.05, check=(xc, yc))
    np.testing.assert_allclose(m.history["rmse_train"], ref["rmse_train"], rtol=1e-7)
    np.testing.assert_allclose(m.history["rmse_check"], ref["rmse_check"], rtol=1e-7)
    np.testing.assert_allclose(m.history["step"], ref["step"], rtol=1e-12)
    assert m.best_epoch == ref["best_epoch"]
    # The step grew at least once (the errors fell four times in a row) and training helped.
    assert m.history["step"].max() > 0.05
    assert m.history["rmse_train"][-1] < m.history["rmse_train"][0]
    assert m.rmse_check == pytest.approx(ref["rmse_check"][ref["best_epoch"]], rel=1e-7)
    np.testing.assert_allclose(m.consequents, ref["consequents"], rtol=1e-5, atol=1e-7)


def test_known_sugeno_system_is_recovered():
    rng = np.random.default_rng(3)
    x = rng.uniform(-2.0, 3.0, (500, 2))
    mfs, rules = peer.grid_premises(x, [2, 3])
    truth = rng.uniform(-2.0, 2.0, (6, 3))
    y = peer.predict(x, mfs, rules, truth)
    m = anfis.fit(x, y, mfs=[2, 3], epochs=5)
    np.testing.assert_allclose(m.consequents, truth, rtol=1e-8, atol=1e-8)
    assert m.rmse_train < 1e-9
    assert m.termination in ("epochs", "gradient_vanished")


def test_two_input_sinc_surface_is_learnt():
    # Jang (1993), example 1: z = sinc(x) sinc(y) on [-10, 10]^2, 121 grid samples, 4 MFs each.
    g = np.linspace(-10.0, 10.0, 11)
    xx, yy = np.meshgrid(g, g)
    x = np.column_stack([xx.ravel(), yy.ravel()])
    z = np.sinc(x[:, 0] / np.pi) * np.sinc(x[:, 1] / np.pi)
    # The step is the length of the premise update in the inputs' units: 2.0 is a tenth of the
    # 20-unit input range. With steps this large the step-size rule makes the path sensitive to
    # the last bit of the arithmetic: the final RMSE over steps 1.9..2.1 (or between two
    # rounding-equivalent builds) ranges from 0.005 to 0.04 once the path leaves the first
    # twenty epochs, which every build shares. The bounds below hold for all of them: premise
    # learning at least halves the error of the grid premises (0.105 at epoch 0).
    m = anfis.fit(x, z, mfs=4, mf="bell", epochs=250, step=2.0)
    lin = np.column_stack([x, np.ones(len(z))])
    r_lin = np.sqrt(np.mean((lin @ np.linalg.lstsq(lin, z, rcond=None)[0] - z) ** 2))
    h = np.asarray(m.history["rmse_train"])
    assert h[0] == pytest.approx(0.105, abs=0.002)
    assert m.rmse_train < 0.045 and m.rmse_train < 0.5 * h[0], (m.rmse_train, h[0])
    assert m.rmse_train < r_lin / 3  # the plane through the surface: 0.137
    np.testing.assert_allclose(np.sqrt(np.mean((m.predict(x) - z) ** 2)), m.rmse_train, rtol=1e-9)


def test_zero_order_and_other_mf_shapes():
    x, y = surface(1500, seed=4)
    for mf in ("bell", "triangular", "trapezoidal"):
        m = anfis.fit(x, y, mfs=3, mf=mf, epochs=10)
        assert m.rmse_train < np.std(y)
        assert len(m.rules) == 27
    z = anfis.fit(x, y, mfs=2, order=0, epochs=5)
    assert z.consequents.shape == (8, 1)
    wbar = peer.strengths(x, [m_ for m_ in z.mfs], z.rule_indices)
    np.testing.assert_allclose(z.predict(x), wbar @ z.consequents[:, 0], rtol=1e-10, atol=1e-12)


def test_clustering_initialisations():
    rng = np.random.default_rng(5)
    centres = np.array([[-3.0, 0.0], [0.0, 3.0], [3.0, -1.0]])
    x = np.vstack([c + 0.1 * rng.standard_normal((60, 2)) for c in centres])
    y = x[:, 0] - 0.5 * x[:, 1]
    m = anfis.fit(x, y, init="subtractive", radius=0.3, epochs=3)
    assert m.n_rules == 3
    f = anfis.fit(x, y, init="fcm", clusters=3, seed=11, epochs=3)
    assert f.info["seed"] == 11 and f.n_rules == 3
    found = sorted(map(tuple, np.round(np.column_stack([f.mfs[0][:, 0], f.mfs[1][:, 0]]), 0)))
    assert found == sorted(map(tuple, centres))
    assert f.rmse_train < 1e-6  # a linear target is exact for first-order consequents


def test_rules_membership_summary_and_roundtrip(tmp_path):
    x, y = surface(600, seed=6)
    m = anfis.fit(x, y, mfs=2, epochs=3, input_names=["y1", "y2", "u1"])
    assert m.rules[0].startswith("IF y1 is low AND y2 is low AND u1 is low THEN y = ")
    assert m.rules[-1].startswith("IF y1 is high AND y2 is high AND u1 is high")
    mem = m.membership(2)
    assert mem["names"] == ["c", "sigma"] and mem["params"].shape == (2, 2)
    assert "8 rules" in m.summary()
    p = tmp_path / "m.json"
    qi.save(m, str(p))
    json.loads(p.read_text())
    back = qi.load(str(p))
    assert isinstance(back, anfis.AnfisModel)
    np.testing.assert_array_equal(back.predict(x), m.predict(x))
    np.testing.assert_array_equal(back.history["rmse_train"], m.history["rmse_train"])
    s = m.stream()
    np.testing.assert_allclose([s.step(r) for r in x[:50]], m.predict(x[:50]), rtol=1e-15)


def test_bad_input_is_typed():
    x, y = surface(300)
    with pytest.raises(qi.ShapeError):
        anfis.fit(x, y[:-1])
    xn = x.copy()
    xn[3, 1] = np.nan
    with pytest.raises(qi.NonFiniteError):
        anfis.fit(xn, y)
    xk = x.copy()
    xk[:, 2] = 1.5
    with pytest.raises(qi.InvalidParameterError, match=r"X\[:, 2\]"):
        anfis.fit(xk, y)
    with pytest.raises(qi.TooShortError):
        anfis.fit(x[:20], y[:20], mfs=2)  # 8 rules x 4 consequents = 32 > 20
    with pytest.raises(qi.ResourceLimitError) as e:
        anfis.fit(np.random.default_rng(0).standard_normal((100, 6)), np.zeros(100), mfs=5)
    assert e.value.requested == 15625
    with pytest.raises(qi.ShapeError):
        anfis.fit(x, y, check=(x[:, :2], y))
    with pytest.raises(qi.InvalidParameterError):
        anfis.fit(x, y, init="kmeans")
    with pytest.raises(qi.DataError):
        anfis.fit(x * 1e120, y)


def _nonlinear_plant(n, seed):
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-1.0, 1.0, n // 5 + 1), 5)[:n]
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 0.6 * y[k - 1] - 0.1 * y[k - 2] + np.tanh(2.0 * u[k - 1]) + 0.005 * rng.standard_normal()
    return qi.IdData(y, u, 0.01)


def test_narx_rows_and_simulation_and_compare():
    est, val = _nonlinear_plant(1500, 7), _nonlinear_plant(800, 8)
    m = anfis.narx(est, y_lags=[1, 2], u_lags=[[1]], mfs=2, epochs=30, check=val)
    assert m.t0 == 2 and m.network.input_names == ["y(k-1)", "y(k-2)", "u0(k-1)"]
    # One-step predictions are the network on the ARX-convention regressors.
    X = np.column_stack([val.y[1:-1], val.y[:-2], val.u[1:-1, 0]])
    p1 = m.predict(val)
    np.testing.assert_allclose(p1[2:], m.network.predict(X), rtol=1e-12)
    np.testing.assert_array_equal(p1[:2], val.y[:2])
    # Free-run simulation by a Python loop over the same network.
    sim = m.simulate(val)
    ys = val.y.copy()
    for k in range(2, len(ys)):
        ys[k] = m.network.predict(np.array([[ys[k - 1], ys[k - 2], val.u[k - 1, 0]]]))[0]
    np.testing.assert_allclose(sim, ys, rtol=1e-10, atol=1e-12)
    # A horizon longer than the data's length is the simulation.
    np.testing.assert_allclose(m.predict(val, horizon=900), sim, rtol=1e-10, atol=1e-12)
    c = qi.compare(m, val)
    arx = qi.arx(est, 2, 1, 1)
    ca = qi.compare(arx, val)
    assert c.mode == ca.mode == "simulation"
    assert c > ca  # the tanh input nonlinearity is beyond ARX
    assert c > 95.0, c.describe()
    k = qi.compare(m, val, horizon=5)
    assert k.mode == "prediction" and k.horizon == 5
    back = anfis.from_dict(json.loads(json.dumps(m.to_dict())))
    np.testing.assert_array_equal(back.simulate(val), sim)
    # Experiments are never crossed: two merged experiments give the rows of each.
    both = qi.IdData.merge(est, val)
    mb = anfis.narx(both, y_lags=[1, 2], u_lags=[[1]], epochs=1)
    assert mb.network.info["n_train"] == (len(est) - 2) + (len(val) - 2)


def test_select_inputs_recovers_the_rig_structure():
    # The single-axis rig around a known plant y(k) = 1.2 y(k-1) - 0.5 y(k-2) + 0.3 u(k-1):
    # the true regressors are y(k-1), y(k-2), u(k-1).
    a, b, ts = np.array([1.0, -1.2, 0.5]), np.array([0.0, 0.3]), 0.01
    n = 4000
    rng = np.random.default_rng(9)
    exc = qi.prbs(9, n, clock=3, amplitude=1.0)
    ref = 0.3 * np.sin(2 * np.pi * 0.2 * np.arange(n) * ts)
    run = qi.sim.rig(a, b, ts, ref, exc, sensor_noise=0.002, seed=3)
    data = qi.IdData(run.rate_measured, run.u, ts)
    est, val = data.split(0.6)
    sel = anfis.select_inputs(est, range(1, 5), range(1, 7), max_inputs=3, mfs=2)
    assert set(sel.selected) == {"y(k-1)", "y(k-2)", "u0(k-1)"}, sel.summary()
    assert sel.y_lags == [1, 2] and sel.u_lags == [[1]]
    assert len(sel.table) == 10 + 9 + 8
    first = [r for r in sel.table if r["stage"] == 0]
    assert min(first, key=lambda r: r["rmse_check"])["inputs"] == [sel.selected[0]]
    m = anfis.narx(est, sel.y_lags, sel.u_lags, mfs=2, epochs=20)
    fit_anfis = qi.compare(m, val)
    fit_arx = qi.compare(qi.arx(est, 2, 1, 1), val)
    assert fit_anfis > 90.0 and abs(fit_anfis - fit_arx) < 5.0, (fit_anfis, fit_arx)
    _ = rng
