"""Grey-box estimators: closed forms, and recovery of the simulator's parameters within the
uncertainty the estimators report."""

import math

import numpy as np
import pytest

import quadid.greybox as gb
import quadid.quadsim as qs

P = qs.QuadParams()


def test_origin_fit_matches_numpy():
    rng = np.random.default_rng(0)
    x = rng.uniform(1, 10, 50)
    y = 3.0 * x + rng.normal(0, 0.1, 50)
    f = gb.fit_through_origin(x, y)
    k = np.linalg.lstsq(x[:, None], y, rcond=None)[0][0]
    assert f.coef == pytest.approx(k, rel=1e-13)
    s2 = np.sum((y - k * x) ** 2) / 49
    assert f.std == pytest.approx(math.sqrt(s2 / np.sum(x * x)), rel=1e-12)
    np.testing.assert_allclose(f.residuals, y - k * x, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_test_bed_recovers_kt_ktau(seed):
    ex = qs.thrust_stand(seed=seed)
    r = gb.test_bed(ex.speed, ex.thrust, ex.torque, groups=ex.level)
    assert abs(r.kt - ex.truth["kt"]) < 3 * r.kt_std
    assert abs(r.ktau - ex.truth["ktau"]) < 3 * r.ktau_std
    assert r.kt_fit.rel_std < 1e-3
    # Per-level residual plot data.
    assert len(r.kt_fit.residuals) == len(ex.levels)


def test_pwm_map_recovers_the_esc():
    ex = qs.thrust_stand(levels=np.arange(1000.0, 2001.0, 50.0), seed=3)
    lv = ex.levels
    means = np.array([ex.speed[ex.level == i].mean() for i in range(len(lv))])
    m = gb.pwm_speed_map(lv, means)
    # Levels at or below the start pulse (speed 0) are left out.
    assert not m.used[0] and m.used[-1]
    assert abs(m.slope - ex.truth["k_pwm"]) < 3 * m.slope_std
    assert abs(m.pwm_zero - ex.truth["pwm_zero"]) < 3 * m.pwm_zero_std + 1e-9


@pytest.mark.parametrize("seed", [0, 4])
def test_motor_time_constant_from_a_step(seed):
    ex = qs.motor_step(1300.0, 1750.0, seed=seed)
    r = gb.motor_time_constant(ex.t, ex.speed, t_step=ex.truth["t_step"])
    assert abs(r.tau - ex.truth["tau"]) < 3 * r.tau_std
    assert r.tau_std / r.tau < 0.02
    assert abs(r.delay) < 3e-3
    # Step instant detected when not given.
    r2 = gb.motor_time_constant(ex.t, ex.speed)
    assert r2.tau == pytest.approx(ex.truth["tau"], rel=0.03)


def test_period_estimate_tight_at_small_amplitude():
    # theta0 = 0.01 rad: the finite-amplitude lengthening (theta0^2 / 16 ~ 6e-6) is far below the
    # reported uncertainty, so the estimate must contain the small-angle period of eq 5.3.
    ex = qs.bifilar_run("pitch", theta0=0.01, noise=(1e-4, 5e-4), seed=5)
    est = gb.estimate_period(ex.rate, ex.fs)
    assert abs(est.period_undamped - ex.truth["period"]) < 3 * est.period_std
    assert est.damping_ratio == pytest.approx(ex.truth["zeta"], abs=5e-4)
    assert est.n_rejected == 0


@pytest.mark.parametrize("axis", ["roll", "pitch", "yaw"])
def test_bifilar_recovers_the_inertia_within_its_uncertainty(axis):
    ex = qs.bifilar_run(axis, seed={"roll": 1, "pitch": 2, "yaw": 3}[axis])
    t = ex.truth
    # Realistic rig measurement uncertainties: m to 1 g, b to 0.5 mm, L to 1 mm.
    r = gb.bifilar_inertia(
        t["mass"], t["b"], t["l_wire"], signal=ex.angle, fs=ex.fs, g=t["g"], sigma_mass=0.001, sigma_b=0.0005, sigma_length=0.001
    )
    assert abs(r.inertia - t["inertia"]) < 2 * r.std
    assert r.inertia == pytest.approx(P.inertia[["roll", "pitch", "yaw"].index(axis)], rel=0.01)
    # Propagation: (sI/I)^2 = (sm/m)^2 + (2 sb/b)^2 + (sL/L)^2 + (2 sT/T)^2.
    expect = math.sqrt(
        (0.001 / t["mass"]) ** 2
        + (2 * 0.0005 / t["b"]) ** 2
        + (0.001 / t["l_wire"]) ** 2
        + (2 * r.period_std / r.period_mean) ** 2
    )
    assert r.rel_std == pytest.approx(expect, rel=1e-9)
    # Formula eq 5.4 on the estimated period.
    assert r.inertia == pytest.approx(
        t["mass"] * t["g"] * t["b"] ** 2 * r.period_mean**2 / (4 * math.pi**2 * t["l_wire"]), rel=1e-12
    )


def test_bifilar_from_periods_and_pendulum_check():
    # Thesis-like figures: periods of a 0.0124 kg m^2 body.
    m, b, L, g = 1.05, 0.15, 0.6, 9.81
    T = 2 * math.pi * math.sqrt(0.0124 * L / (m * g * b * b))
    r = gb.bifilar_inertia(m, b, L, [T * 0.999, T, T * 1.001], g=g)
    assert r.inertia == pytest.approx(0.0124, rel=1e-5)
    sd = np.std([T * 0.999, T, T * 1.001], ddof=1) / math.sqrt(3)
    assert r.std == pytest.approx(0.0124 * 2 * sd / T, rel=1e-3)
    ex = qs.pendulum_run(0.6, seed=8)
    c = gb.pendulum_check(0.6, signal=ex.angle, fs=ex.fs, sigma_length=0.001)
    assert abs(c.g - 9.81) < 3 * c.std
    # The thesis' four g values come out of 2 pi sqrt(L/g) periods exactly.
    for gt in (9.7, 9.8, 9.6, 9.9):
        assert gb.pendulum_check(0.6, [2 * math.pi * math.sqrt(0.6 / gt)]).g == pytest.approx(gt, rel=1e-12)


def test_hover_model_matches_eq_4_12_and_tune():
    from quadid import tune

    r = gb.hover_model(P.mass, P.inertia, inertia_std=[1e-4, 1e-4, 2e-4])
    A6, B6, _, _ = r.attitude()
    At, Bt, _, _ = tune.hover_state_space(*P.inertia)
    np.testing.assert_array_equal(A6, At)
    np.testing.assert_allclose(B6, Bt, rtol=1e-15)
    A2, B2, _, _ = r.axis("roll")
    np.testing.assert_allclose(B2, tune.hover_axis(P.inertia[0])[1], rtol=1e-15)
    assert r.A[7, 2] == P.g and r.A[9, 0] == -P.g
    assert r.B[11, 0] == pytest.approx(1 / P.mass)
    assert r.B_std[1, 1] == pytest.approx(1e-4 / P.inertia[0] ** 2)
    # Ready for LQR.
    lq = tune.lqr(A2, B2, np.diag([100.0, 30.0]), np.array([[1.0]]))
    assert np.all(np.isfinite(np.asarray(lq.K)))
