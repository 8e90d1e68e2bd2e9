"""Frames and per-sample time stamps against the simulator's truth (quadid.quadsim).

The 6-DOF simulator shares the filters' convention (FLU body, world z up) and records the true
attitude of every sensor sample, an independent reference. A record with gaps is made by
dropping blocks of samples from a gap-free run; the filters then see the surviving samples with
their true time stamps (``t=``) or with the nominal interval (``ts``), and both are compared
with the truth at the surviving samples.
"""

import warnings

import numpy as np
import pytest

import quadid as qi
import quadid.filters as qf
from quadid.errors import FrameError, InvalidParameterError, ShapeError, TimeGapWarning, TimestampError

TS = 0.004


def wrap(x):
    return (x + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def flight():
    dur = 24.0
    n = int(round(dur / TS))
    tt = np.arange(n) * TS
    ref = np.column_stack(
        [15 * np.sin(2 * np.pi * 0.4 * tt), 10 * np.sin(2 * np.pi * 0.25 * tt + 1.0), 40 * np.sin(2 * np.pi * 0.1 * tt)]
    )
    # Ball joint at the centre of gravity (rotation only): the accelerometer reads gravity alone,
    # so the estimators' model holds and the remaining error is the integration of time.
    r = qi.quadsim.simulate(dur, mount="ball_joint", reference=ref, throttle=1400.0, sensors={"ideal": True}, seed=3)
    d = r.data
    t, gyro, acc, euler = (np.asarray(d[k], dtype=float) for k in ("t", "gyro", "acc", "euler"))
    # Gaps: 12 samples (48 ms) dropped every 200 samples after the first second.
    drop = np.zeros(len(t), bool)
    for s in range(250, len(t) - 20, 200):
        drop[s : s + 12] = True
    keep = ~drop
    return {"t": t, "gyro": gyro, "acc": acc, "euler": euler, "keep": keep}


def test_simulator_reads_plus_g_on_z_at_rest(flight):
    # The convention the filters assume: level at rest -> +1 g on body z.
    a0 = flight["acc"][:25].mean(axis=0)
    assert a0[2] > 0.95 * np.linalg.norm(a0)
    qf.ekf(flight["gyro"][:100], flight["acc"][:100], TS)  # no FrameError
    with pytest.raises(FrameError):
        qf.ekf(flight["gyro"][:100] * [1, -1, -1], flight["acc"][:100] * [1, -1, -1], TS)


def _rms(x):
    return np.degrees(np.sqrt(np.mean(wrap(x) ** 2, axis=0)))


@pytest.mark.parametrize("name", ["ekf", "mahony", "madgwick"])
def test_time_stamps_recover_the_gap_free_truth(flight, name):
    k = flight["keep"]
    t, g, a, e = flight["t"][k], flight["gyro"][k], flight["acc"][k], flight["euler"][k]
    gaps = np.diff(t)
    n_gaps = len(range(250, len(flight["t"]) - 20, 200))
    assert np.sum(gaps > 3 * TS) == n_gaps
    fn = getattr(qf, name)
    # The same filter on the gap-free record: the accuracy of the estimator itself.
    r_full = _rms(qf.quaternion_to_euler(fn(flight["gyro"], flight["acc"], TS))[k] - e)
    with pytest.warns(TimeGapWarning, match=f"{n_gaps} gap"):
        stamped = qf.quaternion_to_euler(fn(g, a, t=t))
    fixed = qf.quaternion_to_euler(fn(g, a, TS))
    r_st, r_fx = _rms(stamped - e), _rms(fixed - e)
    print(f"{name} RMS roll/pitch/yaw deg: gap-free {r_full}, time-stamped {r_st}, fixed ts {r_fx}")
    # Measured (ideal sensors, 48 ms gaps every 0.8 s): time-stamped within 0.05 deg of the
    # gap-free filter in roll/pitch and 0.1 deg in yaw; fixed ts 3-15 times worse.
    assert np.all(r_st[:2] < r_full[:2] + 0.1), (r_st, r_full)
    assert r_st[2] < r_full[2] + 0.25
    assert np.all(r_st < 0.5 * r_fx), (r_st, r_fx)
    if name == "mahony":
        # Yaw has no accelerometer correction: the fixed-ts filter misses, at each gap, the part
        # (1 - ts / dt) of the true yaw change across it. That error series, predicted from
        # the truth alone, is what the fixed-ts filter shows; the time-stamped one does not.
        yaw = np.unwrap(e[:, 2])
        missed = np.concatenate([[0.0], np.cumsum(np.diff(yaw) * (1.0 - TS / gaps))])
        err_fx = np.unwrap(fixed[:, 2]) - yaw
        err_st = np.unwrap(stamped[:, 2]) - yaw
        size = np.sqrt(np.mean(missed**2))
        assert size > np.radians(1.0)
        assert np.sqrt(np.mean((err_fx + missed) ** 2)) < 0.3 * size
        assert np.sqrt(np.mean(err_st**2)) < 0.1 * size


def test_complementary_time_stamps(flight):
    k = flight["keep"]
    t, g, a, e = flight["t"][k], flight["gyro"][k], flight["acc"][k], flight["euler"][k]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimeGapWarning)
        st = qf.complementary(g, a, t=t, tau=0.15)
        st_beta = qf.complementary(g, a, t=t)
    fx = qf.complementary(g, a, TS, tau=0.15)
    # Measured: 0.27 / 0.34 deg RMS time-stamped (gap-free 0.26 / 0.34), 0.42 / 0.39 fixed ts.
    r_st, r_fx = _rms(st - e[:, :2]), _rms(fx - e[:, :2])
    assert np.all(r_st < r_fx), (r_st, r_fx)
    assert r_st[0] < 0.8 * r_fx[0]
    assert np.all(np.isfinite(st_beta))
    # Streaming with dt equals the array form with t.
    f = qf.Complementary(TS, tau=0.15)
    dts = np.r_[TS, np.diff(t)]
    s = np.array([f.step(g[i], a[i], dt=dts[i]) for i in range(600)])
    np.testing.assert_allclose(s, st[:600], rtol=0, atol=1e-14)
    ekf = qf.EKF(TS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimeGapWarning)
        arr = qf.ekf(g[:600], a[:600], t=t[:600])
    s = np.array([ekf.step(g[i], a[i], dt=dts[i]) for i in range(600)])
    np.testing.assert_allclose(s, arr, rtol=0, atol=1e-14)


def test_time_stamp_validation():
    n = 20
    g = np.zeros((n, 3))
    a = np.tile([0, 0, 9.81], (n, 1))
    t = np.arange(n) * TS
    for fn in (qf.ekf, qf.mahony, qf.madgwick, qf.complementary):
        bad = t.copy()
        bad[7] = bad[6]
        with pytest.raises(TimestampError, match=r"t\[7\]"):
            fn(g, a, t=bad)
        bad[7] = np.nan
        with pytest.raises(qi.errors.NonFiniteError):
            fn(g, a, t=bad)
        with pytest.raises(ShapeError, match=r"\(20,\)"):
            fn(g, a, t=t[:-1])
        with pytest.raises(InvalidParameterError, match="not both"):
            fn(g, a, TS, t=t)
        with pytest.raises(InvalidParameterError, match="ts"):
            fn(g, a)
        with pytest.raises(InvalidParameterError, match="frame"):
            fn(g, a, TS, frame="NED")
    with pytest.raises(InvalidParameterError, match="dt"):
        qf.EKF(TS).step([0, 0, 0], [0, 0, 1], dt=-1.0)
    # A regular record does not warn; one gap of 4 nominal periods does, with its size.
    with warnings.catch_warnings():
        warnings.simplefilter("error", TimeGapWarning)
        qf.ekf(g, a, t=t)
    tg = t.copy()
    tg[10:] += 3 * TS
    with pytest.warns(TimeGapWarning, match="1 gap") as rec:
        qf.ekf(g, a, t=tg)
    assert rec[0].message.largest == pytest.approx(4 * TS)


def test_zero_accelerometer_sample_agrees_between_functions():
    a = np.tile([0.1, 0.2, 9.8], (10, 1))
    a[4] = 0.0
    g = np.zeros((10, 3))
    for call in (lambda: qf.acc_angles(a), lambda: qf.complementary(g, a, TS), lambda: qf.ekf(g, a, TS)):
        with pytest.raises(qi.errors.CalibrationError, match="sample 4"):
            call()


def test_quaternion_shapes_are_not_guessed():
    q = np.tile([1.0, 0.0, 0.0, 0.0], (8, 1))
    with pytest.raises(ShapeError, match=r"\(N, 4\)"):
        qf.quaternion_to_euler(q.T)  # (4, 8) is not read as (8, 4)
    with pytest.raises(ShapeError, match=r"\(N, 4\)"):
        qf.quaternion_to_euler(np.ones(8))
    with pytest.raises(ShapeError, match=r"\(4,\)"):
        qf.ekf(np.zeros((5, 3)), np.tile([0, 0, 1.0], (5, 1)), TS, q0=np.ones((4, 1)) / 2)
    np.testing.assert_allclose(qf.quaternion_to_euler(q), np.zeros((8, 3)))


def test_kalman_shapes_are_named():
    kf = qf.KalmanFilter(np.eye(2), None, np.array([[1.0, 0.0]]), np.eye(2) * 1e-3, np.array([[0.1]]))
    with pytest.raises(ShapeError, match=r"Y: expected shape \(N, 1\)"):
        kf.filter(np.ones((5, 2)))
    with pytest.raises(ShapeError, match=r"Y: expected shape \(N, 1\)"):
        kf.filter(np.ones((5, 1, 1)))
    with pytest.raises(ShapeError, match=r"y: expected shape \(1,\)"):
        kf.step(np.ones((1, 1, 1)))
    with pytest.raises(ShapeError, match="Q: expected shape"):
        qf.KalmanFilter(np.eye(2), None, np.array([[1.0, 0.0]]), np.eye(3), np.array([[0.1]]))
    with pytest.raises(ShapeError, match="x0: expected shape"):
        qf.KalmanFilter(np.eye(2), None, np.array([[1.0, 0.0]]), np.eye(2), np.array([[0.1]]), x0=np.zeros(3))
    kfu = qf.KalmanFilter(np.eye(2), np.ones((2, 1)), np.array([[1.0, 0.0]]), np.eye(2) * 1e-3, np.array([[0.1]]))
    with pytest.raises(ShapeError, match=r"U: expected shape \(5, 1\)"):
        kfu.filter(np.ones((5, 1)), np.ones((4, 1)))
    # An overflowing recursion is refused and the state kept.
    big = qf.KalmanFilter(np.eye(1) * 1e200, None, np.eye(1), np.eye(1), np.eye(1))
    x_before = big.x.copy()
    with pytest.raises(qi.errors.UnstableSimulationError):
        big.filter(np.ones((10, 1)))
    np.testing.assert_array_equal(big.x, x_before)


def test_frd_conversion_is_a_rotation_about_x():
    # FRD -> FLU keeps roll and negates pitch (and yaw): same physical tilt, opposite signs.
    roll, pitch = 0.3, -0.2
    a_flu = np.array([[-np.sin(pitch), np.cos(pitch) * np.sin(roll), np.cos(pitch) * np.cos(roll)]])
    a_frd = a_flu * [1, -1, -1]
    np.testing.assert_allclose(
        qf.acc_angles(a_frd, frame="FRD"), [[np.arctan(a_flu[0, 1] / np.hypot(a_flu[0, 0], a_flu[0, 2])), pitch]], atol=1e-12
    )
    np.testing.assert_array_equal(qf.to_flu(a_frd, "FRD"), a_flu)
    q = qi.px4.attitude_to_flu(np.array([np.cos(0.25), 0.0, np.sin(0.25), 0.0]))  # FRD pitch +0.5 rad
    np.testing.assert_allclose(qf.quaternion_to_euler(q), [0.0, -0.5, 0.0], atol=1e-12)
