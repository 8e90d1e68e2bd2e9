"""quadid.tune: closed-loop simulation, metrics, GA tuning, LQR and Bryson's rule, export.

References are independent of the code under test: python-control / scipy simulations of the
same loop built here from the polynomials, closed-form integrals of analytic signals, and the
thesis' published numbers (Table 5.18-5.20).
"""

import json
import math
import os
import signal

import control
import numpy as np
import pytest
import scipy.signal as ss

import quadid as qi
from quadid import tune
from quadid.sim import thesis_arx10105

TS = 0.004


@pytest.fixture(scope="module")
def arx():
    a, b = thesis_arx10105()
    return (a, b, TS)


def _tf_q(b, a, ts):
    n = max(len(a), len(b))
    return control.tf(np.pad(b, (0, n - len(b))), np.pad(a, (0, n - len(a))), ts)


def _reference_loop(a, b, ts, g, sign):
    """Closed loop r -> angle built here from the block diagram with python-control."""
    z = control.tf([1, 0], [1], ts)
    one = control.tf([1], [1], ts)
    P = sign * _tf_q(b, a, ts)
    C2 = g["c2_kp"] * one + g["c2_ki"] * ts * z / (z - 1) + (g["c2_kd"] / ts) * (z - 1) / z
    T2 = control.feedback(C2 * P, 1)  # rate_ref -> rate
    G1 = ts * z / (z - 1)  # rate -> angle (angle(k) = angle(k-1) + ts rate(k))
    return control.feedback(g["c1_kp"] * G1 * T2, 1)  # r -> angle


# -- simulation against python-control -------------------------------------------------------


def test_cascade_matches_python_control_forced_response(arx):
    a, b, ts = arx
    g = dict(c1_kp=2.5, c2_kp=0.8, c2_ki=0.3, c2_kd=0.02)
    n = 1500
    r = np.zeros(n)
    r[10:] = 1.0  # the step comes after the first sample (eq 4.25 has no derivative kick at k = 0)
    res = tune.simulate_cascade(arx, g, reference=r)
    T = _reference_loop(a, b, ts, g, sign=-1.0)
    t = np.arange(n) * ts
    y = control.forced_response(T, t, r).outputs
    np.testing.assert_allclose(res.angle, y, rtol=0, atol=1e-8 * np.abs(y).max())  # state-space round-off of a 17th-order loop
    # The rate is the angle's backward difference over ts (G1).
    np.testing.assert_allclose(res.rate[1:], np.diff(res.angle) / ts, rtol=0, atol=1e-9)
    # Largest closed-loop pole modulus equals python-control's.
    rho_ref = np.abs(control.poles(control.minreal(T, verbose=False))).max()
    assert res.max_pole_radius == pytest.approx(rho_ref, abs=1e-6)


def test_disturbance_rejection_matches_scipy_lfilter(arx):
    # Input disturbance with state feedback: A (1 - q^-1) angle = ts sign B ... built as a
    # transfer function d -> rate = B / (A (1 - q^-1) + sign B (k1 ts + k2 (1 - q^-1))) (1 - q^-1).
    a, b, ts = arx
    k1, k2 = 6.72, 1.44
    n = 2000
    rng = np.random.default_rng(3)
    d = rng.standard_normal(n)
    res = tune.simulate_cascade(arx, {"k1": k1, "k2": k2}, reference=np.zeros(n), disturbance=d)
    den = np.polyadd(np.convolve(a, [1, -1])[::-1], -np.convolve(b, [k1 * ts + k2, -k2])[::-1])[::-1]
    num = np.convolve(b, [1, -1])
    rate = ss.lfilter(num, den, d)
    np.testing.assert_allclose(res.rate, rate, rtol=0, atol=1e-9 * np.abs(rate).max())


def test_identification_gains_give_a_stable_loop_on_arx10105(arx):
    res = tune.simulate_cascade(arx, tune.THESIS_ID_GAINS, 10.0, reference="step", amplitude=10.0)
    assert res.stable and res.max_pole_radius < 1.0
    assert res.sign == -1.0  # ARX10105's DC gain is about -8.54 (THESIS §7)
    assert abs(res.metrics["steady_state_error"]) < 0.05
    a, b, ts = arx
    T = _reference_loop(a, b, ts, tune.THESIS_ID_GAINS, sign=-1.0)
    assert np.abs(control.poles(T)).max() < 1.0
    m = tune.margins(arx, tune.THESIS_ID_GAINS)
    assert m["inner"]["gain_margin"] > 1.0 and m["inner"]["phase_margin_deg"] > 0
    assert m["outer"]["gain_margin"] > 1.0 and m["outer"]["phase_margin_deg"] > 0


def test_metrics_equal_hand_integration_of_the_returned_errors(arx):
    res = tune.simulate_cascade(arx, tune.THESIS_FLOWN_GAINS, 6.0, reference="square", amplitude=20.0, period=4.0)
    t = res.t
    itae = np.trapezoid(t * np.abs(res.e1), t) + np.trapezoid(t * np.abs(res.e2), t)
    ise = np.trapezoid(res.e1**2, t) + np.trapezoid(res.e2**2, t)
    assert res.metrics["itae"] == pytest.approx(itae, rel=1e-12)
    assert res.metrics["ise"] == pytest.approx(ise, rel=1e-12)
    assert res.metrics["loops"]["c1"]["iae"] == pytest.approx(np.trapezoid(np.abs(res.e1), t), rel=1e-12)
    assert res.metrics["control_effort"] == pytest.approx(np.trapezoid(res.controller**2, t), rel=1e-12)
    # Error signals are what the controllers saw.
    np.testing.assert_allclose(res.e1, res.reference - res.angle, atol=1e-12)
    np.testing.assert_allclose(res.e2, res.rate_ref - res.rate, atol=1e-12)


def test_itae_of_analytic_signals():
    ts = 1e-3
    t = np.arange(8001) * ts
    T = t[-1]
    m = tune.loop_metrics(np.exp(-2 * t), ts)
    # int_0^T t e^{-2t} dt = 1/4 - (2T + 1) e^{-2T} / 4 ; int e^{-4t} = (1 - e^{-4T}) / 4
    assert m["itae"] == pytest.approx(0.25 - (2 * T + 1) * math.exp(-2 * T) / 4, abs=1e-6)
    assert m["ise"] == pytest.approx((1 - math.exp(-4 * T)) / 4, abs=1e-6)
    assert m["iae"] == pytest.approx((1 - math.exp(-2 * T)) / 2, abs=1e-6)


def test_step_metrics_against_python_control_step_info():
    # Second-order loop zeta = 0.4, wn = 6: overshoot and peak time in closed form, rise and
    # settling time from control.step_info on the same samples.
    zeta, wn, ts = 0.4, 6.0, 1e-3
    sys_ = control.tf([wn**2], [1, 2 * zeta * wn, wn**2])
    t = np.arange(0, 6, ts)
    y = control.step_response(sys_, t).outputs
    s = tune.step_metrics(np.ones_like(t), y, ts)
    info = control.step_info(y, t, SettlingTimeThreshold=0.02, RiseTimeLimits=(0.1, 0.9))
    assert s["overshoot"] == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=1e-3)
    assert s["peak_time"] == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta**2)), abs=2 * ts)
    assert s["rise_time"] == pytest.approx(info["RiseTime"], abs=2 * ts)
    assert s["settling_time"] == pytest.approx(info["SettlingTime"], abs=2 * ts)


def test_transfer_function_plant_is_discretised_by_zoh():
    G = control.tf([7.685, -189.6], [1, 19.91, 75])
    a, b, ts = tune.plant_polynomials(G, ts=TS)
    Gd = control.sample_system(G, TS, method="zoh")
    den = np.asarray(Gd.den[0][0], float)
    num = np.asarray(Gd.num[0][0], float)
    np.testing.assert_allclose(a, den / den[0], rtol=1e-12)
    np.testing.assert_allclose(b[1:], num / den[0], rtol=1e-12)
    assert b[0] == 0.0 and ts == TS


# -- GA ----------------------------------------------------------------------------------------


def test_ga_on_known_optima():
    r = tune.ga_minimize(lambda x: float(np.sum((x - 0.3) ** 2)), [(-2, 2)] * 3, population=40, generations=60, seed=4)
    np.testing.assert_allclose(r["best"], 0.3, atol=0.05)
    rast = lambda x: float(10 * x.size + np.sum(x**2 - 10 * np.cos(2 * np.pi * x)))  # noqa: E731
    r = tune.ga_minimize(
        rast,
        [(-5.12, 5.12)] * 2,
        population=80,
        generations=150,
        seed=3,
        mutation="gaussian",
        mutation_param=0.05,
        mutation_rate=0.3,
    )
    assert r["cost"] < 0.05
    # Bounded optimum on the bound: min (x - 3)^2 on [-1, 2] is x = 2.
    r = tune.ga_minimize(lambda x: float((x[0] - 3) ** 2), [(-1, 2)], population=20, generations=40, seed=1)
    assert r["best"][0] == pytest.approx(2.0, abs=1e-3)


def test_ga_identical_seed_identical_result(arx):
    kw = dict(population=12, generations=5, seed=9, margins=False)
    r1 = tune.pid_cascade(arx, **kw)
    r2 = tune.pid_cascade(arx, **kw)
    assert r1.gains == r2.gains and r1.history == r2.history and r1.cost == r2.cost
    r3 = tune.pid_cascade(arx, **{**kw, "seed": 10})
    assert r3.gains != r1.gains
    assert r1.seed == 9
    assert len(r1.history) == 6 and r1.evaluations == 12 + 5 * 10
    assert r1.termination == "max_generations"
    best = [h["best"] for h in r1.history]
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:]))  # elitism


def test_tuned_cascade_beats_identification_gains_on_itae(arx):
    res = tune.pid_cascade(arx, seed=1)  # the thesis' run: population 25, 20 generations, ITAE
    base = tune.simulate_cascade(arx, tune.THESIS_ID_GAINS, 10.0).metrics["itae"]
    assert res.cost <= base
    assert res.response.stable and res.max_pole_radius < 1
    assert res.metrics["itae"] == pytest.approx(res.cost, rel=1e-12)
    for loop in ("inner", "outer"):
        assert res.margins[loop]["gain_margin"] > 1 and res.margins[loop]["phase_margin_deg"] > 0
    for k, (lo, hi) in tune.DEFAULT_CASCADE_BOUNDS.items():
        assert lo <= res.gains[k] <= hi
    assert res.discrete_gains["c2_kid"] == pytest.approx(res.gains["c2_ki"] * TS)
    assert res.discrete_gains["c2_kdd"] == pytest.approx(res.gains["c2_kd"] / TS)


def test_state_feedback_ga_no_worse_than_thesis_gains(arx):
    res = tune.state_feedback(arx, seed=1)
    thesis = tune.simulate_cascade(arx, tune.THESIS_STATE_FEEDBACK, 10.0).metrics["itae"]
    assert res.cost <= thesis
    assert set(res.gains) == {"k1", "k2"} and res.max_pole_radius < 1
    # Independent check of the closed-loop poles: A (1 - q^-1) + sign B (k1 ts + k2 (1 - q^-1)).
    a, b, ts = arx
    k1, k2 = res.gains["k1"], res.gains["k2"]
    p = np.polyadd(np.convolve(a, [1, -1])[::-1], -np.convolve(b, [k1 * ts + k2, -k2])[::-1])[::-1]
    assert np.abs(np.roots(p)).max() == pytest.approx(res.max_pole_radius, abs=1e-9)


def test_python_objective_path_equals_builtin(arx):
    kw = dict(population=8, generations=3, seed=2, margins=False, t_end=4.0)
    builtin = tune.pid_cascade(arx, **kw)
    py = tune.pid_cascade(arx, objective=lambda g: tune.simulate_cascade(arx, g, 4.0).metrics["itae"], **kw)
    assert py.gains == builtin.gains
    assert py.cost == builtin.cost


def test_python_objective_exceptions_and_ctrl_c_propagate(arx):
    def bad(g):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        tune.pid_cascade(arx, objective=bad, population=4, generations=1, margins=False)

    calls = []

    def interrupted(x):
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGINT)
        return float(np.sum(x**2))

    with pytest.raises(KeyboardInterrupt):
        tune.ga_minimize(interrupted, [(-1, 1)] * 2, population=10, generations=50)
    assert len(calls) < 10  # stopped at the next evaluation, not at the end of the run


# -- LQR and Bryson ---------------------------------------------------------------------------

A_THESIS = np.array([[-19.91, -9.376], [8.0, 0.0]])
B_THESIS = np.array([[4.0], [0.0]])


def test_lqr_thesis_table_5_20_k1():
    """Table 5.20 K1 = (6.2724, 3.3090): Q = diag(100, 30), R = 1 on the printed realisation at 250 Hz.

    The plain discrete design (zero-order-hold model, Q and R as per-sample weights) gives
    (6.2516, 3.2978), 0.33 % below the table. Nearly all of the difference is the discretisation
    of the cost, not of the model: designing with the continuous cost integrated over each hold
    interval (MATLAB's lqrd, method="lqrd") gives (6.27235, 3.30883), within 2e-4 of the table.
    The last digit is the rounding of the published realisation: its A12 = -9.376 is the exact
    -75/8 = -9.375 of ss(tf) printed with one digit too many; with -9.375 the design gives
    (6.27237, 3.30899), the table's 4 decimals exactly.
    """
    Q, R = np.diag([100.0, 30.0]), np.array([[1.0]])
    zoh = tune.lqr(A_THESIS, B_THESIS, Q, R, ts=TS)
    np.testing.assert_allclose(zoh.K[0], [6.2724, 3.3090], rtol=5e-3)
    # Independent reference: python-control's dlqr on python-control's ZOH model.
    Gd = control.c2d(control.ss(A_THESIS, B_THESIS, np.eye(2), np.zeros((2, 1))), TS, "zoh")
    Kref, Sref, _ = control.dlqr(Gd.A, Gd.B, Q, R)
    np.testing.assert_allclose(zoh.K, Kref, rtol=1e-9)
    np.testing.assert_allclose(zoh.S, Sref, rtol=1e-9)
    assert np.abs(zoh.poles).max() < 1
    lq = tune.lqr(A_THESIS, B_THESIS, Q, R, ts=TS, method="lqrd")
    np.testing.assert_allclose(lq.K[0], [6.2724, 3.3090], atol=2e-4)
    exact = tune.lqr(np.array([[-19.91, -75 / 8], [8.0, 0.0]]), B_THESIS, Q, R, ts=TS, method="lqrd")
    np.testing.assert_allclose(exact.K[0], [6.2724, 3.3090], atol=5e-5)  # equal to the printed decimals


def test_lqr_thesis_table_5_20_bryson_k3_and_linearised_k2_k4():
    Q2, R2 = tune.bryson([0.35, 1.55], [20])
    # Q2 with the thesis' printed two decimals (8.16, 0.41) reproduces K3 = (35.2289, 6.6981).
    k3 = tune.lqr(A_THESIS, B_THESIS, np.diag([8.16, 0.41]), R2, ts=TS, method="lqrd")
    np.testing.assert_allclose(k3.K[0], [35.2289, 6.6981], atol=1e-3)
    # Linearised hover axis (eq 4.12) with Ix = 0.0124 kg m^2: K2 = (4.9891, 2.7554), K4 =
    # (15.7379, 3.5831) within 1 %; the table's inertia was evidently not exactly 0.0124.
    A, B, _, _ = tune.hover_axis(0.0124)
    k2 = tune.lqr(A, B, np.diag([100.0, 30.0]), 1.0, ts=TS, method="lqrd")
    np.testing.assert_allclose(k2.K[0], [4.9891, 2.7554], rtol=1e-2)
    k4 = tune.lqr(A, B, np.diag([8.16, 0.41]), R2, ts=TS, method="lqrd")
    np.testing.assert_allclose(k4.K[0], [15.7379, 3.5831], rtol=1e-2)


def test_lqr_continuous_and_lqrd_limit():
    Q, R = np.diag([100.0, 30.0]), np.array([[1.0]])
    c = tune.lqr(A_THESIS, B_THESIS, Q, R)
    Kref, Sref, Eref = control.lqr(A_THESIS, B_THESIS, Q, R)
    np.testing.assert_allclose(c.K, Kref, rtol=1e-9)
    np.testing.assert_allclose(c.S, Sref, rtol=1e-9)
    np.testing.assert_allclose(np.sort_complex(c.poles), np.sort_complex(Eref), rtol=1e-9)
    assert c.ts is None and np.all(c.poles.real < 0)
    # The sampled-cost design tends to the continuous one as ts -> 0.
    fine = tune.lqr(A_THESIS, B_THESIS, Q, R, ts=1e-5, method="lqrd")
    np.testing.assert_allclose(fine.K, c.K, rtol=1e-3)


def test_bryson_thesis_q2_r2():
    Q, R = tune.bryson([0.35, 1.55], [20])
    np.testing.assert_allclose(np.diag(Q), [1 / 0.35**2, 1 / 1.55**2], rtol=1e-14)
    assert Q[0, 0] == pytest.approx(8.16, abs=0.005)
    assert Q[1, 1] == pytest.approx(0.41, abs=0.01)  # 0.4162; the thesis truncates to 0.41
    assert R[0, 0] == pytest.approx(0.0025, rel=1e-14)
    assert Q[0, 1] == 0 and Q[1, 0] == 0
    Q, R = tune.bryson([2.0, 4.0], [1.0], alpha=[0.6, 0.8], beta=[1.0], rho=3.0)
    np.testing.assert_allclose(np.diag(Q), [0.36 / 4, 0.64 / 16])
    assert R[0, 0] == pytest.approx(3.0)


def test_controllable_canonical_form_and_thesis_realisation():
    A, B, C, D = tune.controllable_canonical([7.685, -189.6], [1, 19.91, 75])
    Ar, Br, Cr, Dr = ss.tf2ss([7.685, -189.6], [1, 19.91, 75])
    np.testing.assert_allclose(A, Ar)
    np.testing.assert_allclose(B, Br)
    np.testing.assert_allclose(C, Cr)
    np.testing.assert_allclose(D, Dr)
    # The printed realisation (A, B, C = [1.921, -5.926]) has the same transfer function to the
    # precision of its printed digits.
    num, den = ss.ss2tf(A_THESIS, B_THESIS, np.array([[1.921, -5.926]]), np.zeros((1, 1)))
    np.testing.assert_allclose(den, [1, 19.91, 75.008], rtol=1e-6)
    np.testing.assert_allclose(num[0][1:], [7.684, -189.6], rtol=2e-3)
    # From a TransferFunction object, and the same model through python-control.
    A2, B2, C2, D2 = tune.controllable_canonical(control.tf([7.685, -189.6], [1, 19.91, 75]))
    np.testing.assert_allclose(A2, A)
    np.testing.assert_allclose(C2, C)


def test_hover_state_space_eq_4_12():
    A, B, C, D = tune.hover_state_space(0.0124, 0.0128, 0.0281)
    assert A.shape == (6, 6) and B.shape == (6, 3)
    np.testing.assert_allclose(B[[1, 3, 5], [0, 1, 2]], [1 / 0.0124, 1 / 0.0128, 1 / 0.0281])
    np.testing.assert_allclose(A[[0, 2, 4], [1, 3, 5]], 1.0)
    assert np.count_nonzero(A) == 3 and np.count_nonzero(B) == 3


# -- export ----------------------------------------------------------------------------------


def test_save_load_tune_result_and_lqr(tmp_path, arx):
    res = tune.pid_cascade(arx, population=6, generations=2, seed=3)
    p = qi.save(res, tmp_path / "gains.json")
    d = json.loads(p.read_text())
    assert d["schema"] == "quadid/1" and d["kind"] == "tune_result"
    assert d["plant"]["ts"] == TS and len(d["plant"]["a"]) == 11
    back = qi.load(p)
    assert isinstance(back, tune.TuneResult)
    assert back.gains == res.gains and back.cost == res.cost and back.seed == 3
    lq = tune.lqr(A_THESIS, B_THESIS, np.diag([100.0, 30.0]), 1.0, ts=TS)
    back = qi.load(qi.save(lq, tmp_path / "lqr.json"))
    np.testing.assert_allclose(back.K, lq.K)
    np.testing.assert_allclose(back.poles, lq.poles)


def test_cli_tune_json(tmp_path, capsys, arx):
    a, b, ts = arx
    m = qi.PolyModel(a, [b], ts, na=10, nb=[10], nk=[5])
    mp = qi.save(m, tmp_path / "model.json")
    out = tmp_path / "gains.json"
    rc = tune.cli_main([str(mp), "--cascade", "--json", "--population", "6", "--generations", "2", "--out", str(out)])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d["gains"]) == set(tune.CASCADE_GENES)
    assert {"inner", "outer"} <= set(d["margins"])
    assert d["metrics"]["itae"] == pytest.approx(d["cost"])
    assert qi.load(out).gains == d["gains"]
    rc = tune.cli_main([str(mp), "--state-feedback", "--population", "6", "--generations", "1"])
    assert rc == 0 and "k1" in capsys.readouterr().out
    rc = tune.cli_main([str(tmp_path / "missing.json")])
    assert rc == 2
