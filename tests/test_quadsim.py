"""The 6-DOF simulator against analytic cases, and identification of its rate dynamics."""

import math

import numpy as np
import pytest

import quadid as qi
import quadid.quadsim as qs

P = qs.QuadParams()
TS = 0.004


def test_thesis_parameters_and_hover_thrust():
    # THESIS §5 values.
    assert (P.mass, P.arm, P.kt, P.ktau) == (1.05, 0.235, 1.075e-5, 9.7e-6)
    assert P.inertia == (0.0124, 0.0128, 0.0281)
    # Hover: 4 kT w0^2 = m g.
    w0 = math.sqrt(P.mass * P.g / (4 * P.kt))
    assert P.hover_speed == pytest.approx(w0, rel=1e-12)
    assert P.hover_pwm == pytest.approx(P.pwm_zero + w0 * (P.pwm_full - P.pwm_zero) / P.w_max, rel=1e-12)
    run = qs.simulate(3.0, init={"w": [w0] * 4}, pwm=np.full((750, 4), P.hover_pwm), sensors={"ideal": True})
    np.testing.assert_allclose(run.pos, 0.0, atol=1e-9)
    np.testing.assert_allclose(run.vel, 0.0, atol=1e-9)
    np.testing.assert_allclose(run.w, w0, rtol=1e-9)
    # A static accelerometer reads exactly 1 g along body z (ideal sensor, specific force).
    np.testing.assert_allclose(run.acc, np.tile([0.0, 0.0, 1.0], (len(run.t), 1)), atol=1e-12)


def test_free_rotation_conserves_angular_momentum_and_energy():
    p = P.replace(drag=[0.0, 0.0, 0.0])
    w0 = np.array([1.0, -2.0, 0.5])
    run = qs.simulate(
        5.0, params=p, init={"omega": w0, "w": [0, 0, 0, 0]}, pwm=np.full((1250, 4), 1000.0), sensors={"ideal": True}
    )
    I = np.array(p.inertia)

    # World angular momentum R(q) I w (rotors off) and kinetic energy, independently in numpy.
    def rot(q):
        w, x, y, z = q
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )

    h = np.array([rot(q) @ (I * om) for q, om in zip(run.quat, run.omega)])
    e = 0.5 * np.sum(I * run.omega**2, axis=1)
    np.testing.assert_allclose(h, np.tile(I * w0, (len(h), 1)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(e, 0.5 * np.sum(I * w0**2), rtol=1e-9)
    # Asymmetric body: the rates really change (Euler's equations act).
    assert np.ptp(run.omega[:, 0]) > 0.1
    # Free fall without drag: z = -g t^2 / 2.
    t = run.t
    np.testing.assert_allclose(run.pos[:, 2], -0.5 * p.g * t**2, atol=1e-9)


def test_pure_roll_torque_gives_u2_over_ix():
    # Speeds that give U1 = m g and U2 only (inverse of eq 4.9): w2 = w4, w1 = w3.
    h = math.sqrt(2) / 2 * P.arm * P.kt
    u1, u2 = P.mass * P.g, 0.005
    w13 = math.sqrt(u1 / (4 * P.kt) - u2 / (4 * h))
    w24 = math.sqrt(u1 / (4 * P.kt) + u2 / (4 * h))
    w = [w13, w24, w13, w24]
    k_pwm = P.w_max / (P.pwm_full - P.pwm_zero)
    pwm = np.tile([P.pwm_zero + wi / k_pwm for wi in w], (250, 1))
    run = qs.simulate(1.0, params=P.replace(drag=[0, 0, 0]), init={"w": w}, pwm=pwm, sensors={"ideal": True})
    alpha = u2 / P.inertia[0]
    np.testing.assert_allclose(run.omega[:, 0], alpha * run.t, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(run.euler[:, 0], 0.5 * alpha * run.t**2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(run.omega[:, 1:], 0.0, atol=1e-12)
    # The ideal gyro reads the body rate.
    np.testing.assert_allclose(run.gyro[:, 0], run.omega[:, 0], atol=1e-12)


def linearised(axis, c):
    """Rate model from PWM differential [us] to rate [deg/s], derived here from the parameters."""
    w0 = P.hover_speed
    k_pwm = P.w_max / (P.pwm_full - P.pwm_zero)
    coef = P.ktau if axis == 2 else math.sqrt(2) / 2 * P.arm * P.kt
    k = math.degrees(8 * coef * w0 * k_pwm)  # four rotors, d(w^2) = 2 w0 k_pwm dpwm
    i = P.inertia[axis]
    return k / c, np.array([-c / i, -1.0 / P.motor_tau])


def test_rate_model_matches_the_parameters():
    for axis in range(3):
        c = 4.6 * P.inertia[axis]
        dc, poles = linearised(axis, c)
        m = qs.rate_model(axis)
        assert m["dc_gain"] == pytest.approx(dc, rel=1e-12)
        np.testing.assert_allclose(m["poles"], poles, rtol=1e-12)
    # Roll steady-state gain near the thesis' |ARX10105| = 8.5 (deg/s)/us.
    assert 7.0 < qs.rate_model("roll")["dc_gain"] < 8.5


def _dominant(a):
    r = np.roots(a)
    r = r[np.argsort(-np.abs(r))][:2]
    return r


@pytest.mark.parametrize("seed", [1, 7])
def test_prbs_identification_recovers_gain_and_poles(seed):
    """ARX on the closed-loop PRBS data of the single-axis rig recovers the linearised rate model.

    Tolerances (stated before the run): with the gyro's chip low-pass off, ARX(3,3,1) gives the
    two rate poles within 5 % (continuous) and the steady-state gain within 3 %; with the thesis'
    43 Hz chip low-pass on, the low-order ARX is biased by the white gyro noise behind the
    filter (as the thesis found, a high order is needed) and ARX(10,10,1) meets the same bounds."""
    dc, poles = linearised(0, 4.6 * P.inertia[0])
    for sensors, order in (({"gyro_lowpass_hz": None}, 3), (None, 10)):
        ex = qs.prbs_experiment("roll", seed=seed, sensors=sensors)
        assert ex.seed == seed
        assert ex.truth["dc_gain"] == pytest.approx(dc, rel=1e-12)
        data = qi.IdData(ex.y, ex.u, ts=TS)
        m = qi.arx(data, na=order, nb=order, nk=1)
        r = _dominant(m.a)
        assert np.all(np.abs(r.imag) < 1e-9), r
        s = np.sort(np.log(r.real) / TS)
        np.testing.assert_allclose(s, np.sort(poles), rtol=0.05)
        gain = m.b.sum() / m.a.sum()
        assert gain == pytest.approx(dc, rel=0.03)
        # The angle stays inside the thesis' 20 degree limit.
        assert np.max(np.abs(ex.angle_true)) < 20.0


def test_prbs_input_is_the_ident_prbs_at_the_rate_controller_output():
    ex = qs.prbs_experiment("pitch", seed=3, periods=1)
    n = len(ex.u)
    assert n == 511 * 8
    ref = qi.prbs(9, n_samples=n, clock=8, amplitude=40.0, state=int(ex.truth["prbs_state"]))
    np.testing.assert_array_equal(ref, ex.prbs)
    # u = controller output + PRBS.
    np.testing.assert_allclose(ex.u, ex.controller + ex.prbs, atol=1e-9)


def test_seeds_are_echoed_and_reproducible():
    a = qs.prbs_experiment("roll", seed=11, periods=1)
    b = qs.prbs_experiment("roll", seed=11, periods=1)
    c = qs.prbs_experiment("roll", seed=12, periods=1)
    np.testing.assert_array_equal(a.y, b.y)
    assert a.seed == 11 and not np.array_equal(a.y, c.y)
    d = a.to_dict()
    assert d["schema"] == "quadid/1" and d["kind"] == "sim_experiment" and d["seed"] == 11


def test_accel_session_means_follow_eq_3_1():
    ex = qs.accel_session(24, seed=2)
    b, s, t = ex.truth["acc_params"][:3], ex.truth["acc_params"][3:6], ex.truth["acc_params"][6:]
    # The thesis' fitted values are the truth.
    np.testing.assert_allclose(s, [1.0064, 0.9969, 0.9937], rtol=1e-12)
    np.testing.assert_allclose(t, [-0.0156, 0.0531, 0.0034], rtol=1e-12)
    T = np.array([[1, 0, 0], [t[0], 1, 0], [t[1], t[2], 1]])
    corrected = (T @ np.diag(s) @ (ex.means - b).T).T
    # Corrected means are the true gravity directions (noise averaged over 1.7 s, quantisation).
    np.testing.assert_allclose(corrected, ex.gravity_body, atol=2e-3)
    raw_norm_err = np.abs(np.linalg.norm(ex.means, axis=1) - 1).max()
    assert raw_norm_err > 5e-3


def test_mag_session_lies_on_the_ellipsoid():
    ex = qs.mag_session(30.0, seed=4)
    A, b = ex.truth["mag_matrix"], ex.truth["mag_offset"]
    h = (np.linalg.inv(A) @ (ex.mag - b).T).T
    np.testing.assert_allclose(np.linalg.norm(h, axis=1), ex.truth["field_norm"], atol=1.5)
    np.testing.assert_allclose(h, ex.field_body, atol=1.5)


def test_balancing_vibration_at_the_rotor_frequency():
    ex = qs.balancing_runs(duration=4.0, seed=5)
    fs = ex.fs
    f_rot = ex.truth["rotor_hz"]
    for cond in ("before", "after"):
        for i in range(4):
            x = ex[f"{cond}/m{i + 1}"][:, 0]
            x = x - x.mean()
            f = np.fft.rfftfreq(len(x), 1 / fs)
            spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
            assert f[np.argmax(spec)] == pytest.approx(f_rot, abs=0.5)
            # Amplitudes at 1x and 2x by least squares on cos/sin at the known frequency.
            t = np.arange(len(x)) / fs

            def amp_at(fr):
                X = np.column_stack([np.cos(2 * np.pi * fr * t), np.sin(2 * np.pi * fr * t)])
                c = np.linalg.lstsq(X, x, rcond=None)[0]
                return np.hypot(*c)

            # 1x radial amplitude [g] at the bench speed, the second harmonic at 0.3 of it.
            amp = ex.truth[f"{cond}_amplitude_bench"][i]
            assert amp_at(f_rot) == pytest.approx(amp, rel=0.02)
            assert amp_at(2 * f_rot) == pytest.approx(0.3 * amp, rel=0.05)
    strength = lambda a: np.mean(np.linalg.norm(a - a.mean(axis=0), axis=1))
    assert strength(ex["after/all"]) < strength(ex["before/all"])


def test_hover_hold_keeps_altitude():
    ex = qs.hover_hold(8.0, z_ref=2.0, seed=6, wind={"mean": [1.0, 0, 0], "gust_std": [0.3, 0.3, 0.1], "gust_tau": 1.0})
    z = ex.pos[:, 2]
    assert np.abs(z[len(z) // 2 :] - 2.0).max() < 0.15
    assert np.abs(np.degrees(ex.euler[len(z) // 2 :, :2])).max() < 5.0


@pytest.mark.parametrize("mount", ["ball_joint", "free"])
def test_other_mounts_run(mount):
    ex = qs.prbs_experiment("roll", mount=mount, seed=2, periods=1, amplitude=20.0)
    assert np.all(np.isfinite(ex.y)) and np.max(np.abs(ex.angle_true)) < 20.0


def test_matches_an_independent_numpy_rk4_of_eq_4_4_to_4_10():
    """The same equations (X mixer, gyroscopic and rotor-reaction terms, first-order motors,
    linear drag) integrated by a plain numpy RK4 at the same step agree to round-off."""
    H = math.sqrt(2) / 2 * P.arm * P.kt
    MIX = np.array([[-1, 1, -1, 1], [1, -1, -1, 1], [1, 1, -1, -1]], float)
    I = np.array(P.inertia)
    k_pwm = P.w_max / (P.pwm_full - P.pwm_zero)
    n = 125
    tt = np.arange(n) * TS
    pwm = (
        P.hover_pwm
        + 3.0 * np.sin(2 * np.pi * 2 * tt)[:, None] * MIX[0]
        + 2.0 * np.cos(2 * np.pi * 1.5 * tt)[:, None] * MIX[1]
        + 1.0 * MIX[2]
    )

    def f(x, wc):
        q, om, w = x[6:10], x[10:13], x[13:17]
        dw = (wc - w) / P.motor_tau
        w2 = w * w
        ob = w[0] - w[2] + w[1] - w[3]
        tau = np.array(
            [
                H * MIX[0] @ w2 + P.rotor_inertia * ob * om[1],
                H * MIX[1] @ w2 - P.rotor_inertia * ob * om[0],
                P.ktau * MIX[2] @ w2 + P.rotor_inertia * (dw[0] - dw[2] + dw[1] - dw[3]),
            ]
        )
        dom = (tau - np.cross(om, I * om)) / I
        qw, qx, qy, qz = q
        dq = 0.5 * np.array(
            [
                -qx * om[0] - qy * om[1] - qz * om[2],
                qw * om[0] + qy * om[2] - qz * om[1],
                qw * om[1] - qx * om[2] + qz * om[0],
                qw * om[2] + qx * om[1] - qy * om[0],
            ]
        )
        up = np.array([2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)])
        acc = (up * P.kt * w2.sum() - np.array(P.drag) * x[3:6]) / P.mass - [0, 0, P.g]
        return np.concatenate([x[3:6], acc, dq, dom, dw])

    x = np.concatenate([np.zeros(6), [1.0, 0, 0, 0], [0.3, -0.2, 0.1], np.full(4, P.hover_speed)])
    for k in range(n - 1):
        wc = np.clip(k_pwm * (pwm[k] - P.pwm_zero), 0, P.w_max)
        for _ in range(4):
            k1 = f(x, wc)
            k2 = f(x + 0.0005 * k1, wc)
            k3 = f(x + 0.0005 * k2, wc)
            k4 = f(x + 0.001 * k3, wc)
            x = x + 0.001 / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x[6:10] /= np.linalg.norm(x[6:10])
    run = qs.simulate(n * TS, pwm=pwm, init={"w": [P.hover_speed] * 4, "omega": [0.3, -0.2, 0.1]}, sensors={"ideal": True})
    got = np.concatenate([run.pos[-1], run.vel[-1], run.quat[-1], run.omega[-1], run.w[-1]])
    np.testing.assert_allclose(got, x, rtol=1e-10, atol=1e-10)
