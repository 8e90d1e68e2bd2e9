"""The identification rig against an independent numpy implementation of the same loop."""

import numpy as np

import quadid as qi


def numpy_rig(a, b, ts, ref, exc, kp1, kp, ki, kd, sign):
    n = len(ref)
    rate = np.zeros(n)
    u = np.zeros(n)
    angle, integ, e_prev = 0.0, 0.0, None
    for t in range(n):
        r = -sum(a[i] * rate[t - i] for i in range(1, len(a)) if t - i >= 0)
        r += sum(b[l] * u[t - l] for l in range(1, len(b)) if t - l >= 0)
        rate[t] = r
        angle += ts * r
        e = kp1 * (ref[t] - angle) - r
        integ += e
        d = 0.0 if e_prev is None else e - e_prev
        e_prev = e
        c = kp * e + ki * ts * integ + kd / ts * d  # THESIS eq 4.25
        u[t] = sign * c + exc[t]
    return rate, u


def test_rig_matches_numpy_loop():
    a, b = qi.sim.thesis_arx10105()
    n = 1500
    ref = np.where(np.arange(n) * 0.004 % 2.0 < 1.0, 10.0, -10.0)
    exc = qi.prbs(8, n_samples=n, clock=8, amplitude=20.0)
    g = qi.sim.THESIS_ID_GAINS
    run = qi.sim.rig(a, b, 0.004, ref, exc)
    rate, u = numpy_rig(a, b, 0.004, ref, exc, g["c1_kp"], g["c2_kp"], g["c2_ki"], g["c2_kd"], -1.0)
    np.testing.assert_allclose(run.rate, rate, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(run.u, u, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(run.angle, np.cumsum(rate) * 0.004, rtol=1e-9, atol=1e-9)


def test_closed_loop_identification_recovers_the_plant_without_noise():
    # Noise-free closed-loop data determine the plant exactly (the PRBS makes u exciting).
    a, b = qi.sim.thesis_arx10105()
    exc = qi.prbs(10, clock=4, amplitude=20.0)
    run = qi.sim.rig(a, b, 0.004, np.zeros(exc.size), exc)
    m = qi.arx(qi.IdData(run.rate, run.u, 0.004), 10, 10, 5)
    np.testing.assert_allclose(m.a, a, atol=1e-7)
    np.testing.assert_allclose(m.b, b, atol=1e-9)
