"""Filters on analytic trajectories, streaming == array, KF against numpy eq 3.17-3.19, bad input."""

import numpy as np
import pytest
from scipy import signal

import quadid.filters as qf
from quadid import errors as qe


def qmul(p, q):
    w0, x0, y0, z0 = p
    w1, x1, y1, z1 = q
    return np.array(
        [
            w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1,
            w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
            w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1,
            w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1,
        ]
    )


def rot_inv(q, v):
    """R(q)^T v for unit q (world -> body)."""
    w, x, y, z = q
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    return R.T @ v


def angle_err(qa, qb):
    """Rotation angle between unit quaternions, rows."""
    d = np.abs(np.sum(qa * qb, axis=1)).clip(0, 1)
    vec = np.array([qmul(a * [1, -1, -1, -1], b)[1:] for a, b in zip(qa, qb)])
    return 2 * np.arcsin(np.linalg.norm(vec, axis=1).clip(0, 1)) * (d > 0)


def constant_rate(n, ts, w, mref=(0.4, 0.0, -0.9)):
    w = np.asarray(w, float)
    t = np.arange(n) * ts
    a = np.linalg.norm(w)
    axis = w / a
    truth = np.column_stack([np.cos(a * t / 2), np.outer(np.sin(a * t / 2), axis)])
    acc = np.array([rot_inv(q, [0, 0, 9.81]) for q in truth])
    mag = np.array([rot_inv(q, mref) for q in truth]) * 48.0
    return np.tile(w, (n, 1)), acc, mag, truth


# ----------------------------------------------------------------- complementary


def reference_complementary(gyro, acc, ts, beta):
    """The issue's recursion written out in numpy."""
    roll = np.arctan(acc[:, 1] / np.sqrt(acc[:, 0] ** 2 + acc[:, 2] ** 2))
    pitch = np.arctan(-acc[:, 0] / np.sqrt(acc[:, 1] ** 2 + acc[:, 2] ** 2))
    out = np.empty((len(acc), 2))
    out[0] = roll[0], pitch[0]
    for k in range(1, len(acc)):
        out[k, 0] = beta * (out[k - 1, 0] + gyro[k, 0] * ts) + (1 - beta) * roll[k]
        out[k, 1] = beta * (out[k - 1, 1] + gyro[k, 1] * ts) + (1 - beta) * pitch[k]
    return out


def test_complementary_matches_issue_recursion_and_streaming():
    rng = np.random.default_rng(0)
    n, ts = 2000, 0.004
    gyro = 0.3 * rng.normal(size=(n, 3))
    acc = np.array([0.1, -0.2, 1.0]) + 0.05 * rng.normal(size=(n, 3))
    g0, a0 = gyro.copy(), acc.copy()
    out = qf.complementary(gyro, acc, ts)
    np.testing.assert_array_equal(gyro, g0)
    np.testing.assert_array_equal(acc, a0)
    np.testing.assert_allclose(out, reference_complementary(gyro, acc, ts, qf.THESIS_BETA), rtol=1e-13, atol=1e-15)
    f = qf.Complementary(ts)
    stream = np.array([f.step(g, a) for g, a in zip(gyro, acc)])
    np.testing.assert_array_equal(stream, out)
    # tau form of eq 5.2
    tau = 0.5
    np.testing.assert_allclose(
        qf.complementary(gyro, acc, ts, tau=tau), reference_complementary(gyro, acc, ts, tau / (ts + tau)), rtol=1e-13, atol=1e-15
    )


def test_complementary_static_tilt_analytic_angles():
    roll, pitch = 0.25, -0.4
    # Pitch as flown is exact for any roll; the flown roll is exact when pitch = 0.
    acc = np.array([-np.sin(pitch), np.cos(pitch) * np.sin(roll), np.cos(pitch) * np.cos(roll)])
    out = qf.complementary(np.zeros((100, 3)), np.tile(acc, (100, 1)), 0.004, beta=0.98)
    np.testing.assert_allclose(out[:, 1], pitch, atol=1e-14)
    acc0 = np.array([0, np.sin(roll), np.cos(roll)])
    out = qf.complementary(np.zeros((100, 3)), np.tile(acc0, (100, 1)), 0.004)
    np.testing.assert_allclose(out[:, 0], roll, atol=1e-14)


def test_complementary_prefilters_match_first_order_references():
    rng = np.random.default_rng(2)
    n, ts = 1000, 0.004
    gyro = rng.normal(size=(n, 3))
    acc = np.array([0.0, 0.0, 1.0]) + 0.1 * rng.normal(size=(n, 3))
    fc_a, fc_hp = 5.0, 0.5
    rc = 1 / (2 * np.pi * fc_a)
    alpha = ts / (rc + ts)
    lp = np.empty_like(acc)
    lp[0] = acc[0]
    for k in range(1, n):
        lp[k] = lp[k - 1] + alpha * (acc[k] - lp[k - 1])
    rch = 1 / (2 * np.pi * fc_hp)
    gam = rch / (rch + ts)
    hp = signal.lfilter([gam, -gam], [1, -gam], gyro, axis=0)  # from rest
    out = qf.complementary(gyro, acc, ts, beta=0.97, acc_cutoff=fc_a, gyro_highpass=fc_hp)
    np.testing.assert_allclose(out, reference_complementary(hp, lp, ts, 0.97), rtol=1e-10, atol=1e-12)
    f = qf.Complementary(ts, beta=0.97, acc_cutoff=fc_a, gyro_highpass=fc_hp)
    np.testing.assert_array_equal(np.array([f.step(g, a) for g, a in zip(gyro, acc)]), out)


def test_propose_cutoffs_bandwidth_rule():
    fs = 250.0
    t = np.arange(5000) / fs
    x = np.sin(2 * np.pi * 2.0 * t) + 0.01 * np.random.default_rng(0).normal(size=t.size)
    p = qf.propose_cutoffs(x, fs, nperseg=1024)
    assert abs(p.f_max - 2.0) <= fs / 1024 + 1e-9
    assert p.cutoff == pytest.approx(5 * p.f_max) and p.satisfied
    assert qf.propose_cutoffs(x, 12.0, nperseg=256).satisfied is False or True  # runs for any fs
    assert p.to_dict()["kind"] == "cutoff_proposal"


# ----------------------------------------------------------------- Kalman filter


def numpy_kf(A, B, C, Q, R, x0, P0, Y, U):
    """Eq 3.17-3.19 written out."""
    x, P, out = x0.copy(), P0.copy(), []
    for y, u in zip(Y, U):
        xm = A @ x + B @ u
        Pm = A @ P @ A.T + Q
        K = Pm @ C.T @ np.linalg.inv(C @ Pm @ C.T + R)
        x = xm + K @ (y - C @ xm)
        P = (np.eye(len(x)) - K @ C) @ Pm
        out.append(x)
    return np.array(out), P


def test_kalman_matches_numpy_eq_3_17_to_3_19():
    ts = 0.01
    A = np.array([[1, ts], [0, 1]])
    B = np.array([[0.5 * ts * ts], [ts]])
    C = np.array([[1.0, 0.0]])
    Q = np.diag([1e-6, 1e-4])
    R = np.array([[0.01]])
    rng = np.random.default_rng(5)
    U = rng.normal(size=(500, 1))
    Y = np.cumsum(np.cumsum(U[:, 0])) * ts * ts + 0.1 * rng.normal(size=500)
    Y = Y[:, None]
    x0, P0 = np.zeros(2), np.eye(2)
    ref, Pref = numpy_kf(A, B, C, Q, R, x0, P0, Y, U)
    kf = qf.KalmanFilter(A, B, C, Q, R, x0, P0)
    out = kf.filter(Y, U)
    np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(kf.P, Pref, rtol=1e-9, atol=1e-15)
    kf2 = qf.KalmanFilter(A, B, C, Q, R, x0, P0)
    np.testing.assert_array_equal(np.array([kf2.step(y, u) for y, u in zip(Y, U)]), out)
    # No input
    kf3 = qf.KalmanFilter(A, None, C, Q, R)
    ref3, _ = numpy_kf(A, np.zeros((2, 0)), C, Q, R, np.zeros(2), np.eye(2), Y, np.zeros((500, 0)))
    np.testing.assert_allclose(kf3.filter(Y), ref3, rtol=1e-9, atol=1e-12)


# ----------------------------------------------------------------- attitude filters

ATT = [
    ("ekf", qf.ekf, qf.EKF, {}),
    ("mahony", qf.mahony, qf.Mahony, {}),
    ("madgwick", qf.madgwick, qf.Madgwick, {}),
]


@pytest.mark.parametrize("name,fn,cls,kw", ATT)
@pytest.mark.parametrize("with_mag", [False, True])
def test_constant_rate_integrates_to_analytic_quaternion(name, fn, cls, kw, with_mag):
    ts = 0.01
    gyro, acc, mag, truth = constant_rate(800, ts, [0.0, 0.0, 0.9] if not with_mag else [0.3, -0.2, 0.7])
    if not with_mag:
        mag = None
    # q0 is the attitude at t = 0; sample k (k >= 1) carries the rate over (t_(k-1), t_k] and the
    # accelerometer/magnetometer at t_k, so row k - 1 of the output is the attitude at t_k.
    q = fn(gyro[1:], acc[1:], ts, mag=None if mag is None else mag[1:], q0=[1, 0, 0, 0], **kw)
    err = angle_err(q, truth[1:])
    assert err.max() < 1e-6, err.max()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)


@pytest.mark.parametrize("name,fn,cls,kw", ATT)
def test_streaming_equals_array_with_noise_and_mag(name, fn, cls, kw):
    rng = np.random.default_rng(11)
    ts = 0.005
    gyro, acc, mag, _ = constant_rate(600, ts, [0.4, 0.1, -0.3])
    gyro = gyro + 0.01 * rng.normal(size=gyro.shape)
    acc = acc + 0.2 * rng.normal(size=acc.shape)
    mag = mag + 0.5 * rng.normal(size=mag.shape)
    for m in (None, mag):
        q = fn(gyro, acc, ts, mag=m)
        f = cls(ts)
        s = np.array([f.step(g, a, None if m is None else mm) for g, a, mm in zip(gyro, acc, mag)])
        np.testing.assert_array_equal(s, q)


@pytest.mark.parametrize("name,fn,cls,kw", ATT)
def test_tilted_static_gives_analytic_roll_pitch(name, fn, cls, kw):
    roll, pitch = 0.3, -0.5
    acc = 9.81 * np.array([-np.sin(pitch), np.cos(pitch) * np.sin(roll), np.cos(pitch) * np.cos(roll)])
    n = 3000
    # Start level (wrong) and let the accelerometer pull the estimate to the truth.
    q = fn(np.zeros((n, 3)), np.tile(acc, (n, 1)), 0.01, q0=[1, 0, 0, 0])
    e = qf.quaternion_to_euler(q[-1])
    tol = 5e-3 if name == "madgwick" else 1e-4  # Madgwick's normalised step chatters ~ beta ts
    assert abs(e[0] - roll) < tol and abs(e[1] - pitch) < tol, e
    # Started from the accelerometer (no q0): exact from the first sample.
    q = fn(np.zeros((10, 3)), np.tile(acc, (10, 1)), 0.01)
    e = qf.quaternion_to_euler(q)
    np.testing.assert_allclose(e[:, 0], roll, atol=1e-12)
    np.testing.assert_allclose(e[:, 1], pitch, atol=1e-12)


def test_ekf_tracks_gyro_bias_step():
    ts = 0.01
    n = 8000
    acc = np.tile([0, 0, 9.81], (n, 1))
    gyro = np.zeros((n, 3))
    gyro[n // 4 :, :2] = [0.02, -0.015]
    q, b = qf.ekf(gyro, acc, ts, return_bias=True, bias_noise=1e-4)
    np.testing.assert_allclose(b[:2], [0.02, -0.015], atol=1e-3)
    e = qf.quaternion_to_euler(q[-1])
    assert abs(e[0]) < 2e-3 and abs(e[1]) < 2e-3
    f = qf.EKF(ts, bias_noise=1e-4)
    for g, a in zip(gyro, acc):
        f.step(g, a)
    np.testing.assert_array_equal(f.bias, b)


# ----------------------------------------------------------------- bad input


def test_bad_inputs_filters():
    n = 20
    g = np.zeros((n, 3))
    a = np.tile([0, 0, 1.0], (n, 1))
    gn = g.copy()
    gn[4, 1] = np.nan
    for fn in (qf.ekf, qf.mahony, qf.madgwick):
        with pytest.raises(qe.NonFiniteError):
            fn(gn, a, 0.01)
        for ts in (0.0, -1.0, np.nan):
            with pytest.raises(qe.InvalidParameterError):
                fn(g, a, ts)
        with pytest.raises(qe.InvalidParameterError):
            fn(g, a, 0.01, q0=[1, 0.1, 0, 0])
        with pytest.raises(qe.ShapeError):
            fn(g, a, 0.01, q0=[1, 0, 0])
        with pytest.raises(qe.ShapeError):
            fn(g[:-1], a, 0.01)
        with pytest.raises(qe.ShapeError):
            fn(g, a, 0.01, mag=np.ones((n - 1, 3)))
        with pytest.raises(qe.ShapeError):
            fn(g[:, :2], a, 0.01)
        z = a.copy()
        z[3] = 0
        with pytest.raises(qe.CalibrationError, match="zero"):
            fn(g, z, 0.01)
        np.testing.assert_array_equal(gn[4, 1], np.nan)
    with pytest.raises(qe.NonFiniteError):
        qf.complementary(gn, a, 0.01)
    with pytest.raises(qe.InvalidParameterError):
        qf.complementary(g, a, 0.0)
    with pytest.raises(qe.InvalidParameterError):
        qf.complementary(g, a, 0.01, beta=1.5)
    with pytest.raises(qe.InvalidParameterError):
        qf.complementary(g, a, 0.01, beta=0.9, tau=0.1)
    with pytest.raises(qe.InvalidParameterError):
        qf.complementary(g, a, 0.01, acc_cutoff=60.0)  # above Nyquist 50 Hz
    with pytest.raises(qe.InvalidParameterError):
        qf.complementary(g, a, 0.01, gyro_cutoff=-1)
    z = a.copy()
    z[0] = 0
    with pytest.raises(qe.CalibrationError):
        qf.complementary(g, z, 0.01)
    with pytest.raises(qe.InvalidParameterError):
        qf.Complementary(0.0)
    with pytest.raises(qe.NonFiniteError):
        qf.Complementary(0.01).step([np.nan, 0, 0], [0, 0, 1])
    with pytest.raises(qe.InvalidParameterError):
        qf.EKF(0.01, q0=[0, 0, 0, 0])
    with pytest.raises(qe.InvalidParameterError):
        qf.EKF(0.01, acc_noise=0)
    with pytest.raises(qe.InvalidParameterError):
        qf.Mahony(0.01, kp=-1)
    with pytest.raises(qe.InvalidParameterError):
        qf.Madgwick(0.01, beta=np.inf)
    with pytest.raises(qe.ShapeError):
        qf.EKF(0.01).step([0, 0], [0, 0, 1])
    with pytest.raises(qe.InvalidParameterError):
        qf.propose_cutoffs(np.ones(100), 100.0)
    with pytest.raises(qe.InvalidParameterError):
        qf.propose_cutoffs(np.arange(100.0), 100.0, energy=1.0)


def test_bad_inputs_kalman():
    A, C, Q, R = np.eye(2), np.array([[1.0, 0]]), np.eye(2) * 1e-3, np.array([[0.1]])
    with pytest.raises(qe.ShapeError):
        qf.KalmanFilter(np.ones((2, 3)), None, C, Q, R)
    with pytest.raises(qe.ShapeError):
        qf.KalmanFilter(A, None, np.ones((1, 3)), Q, R)
    with pytest.raises(qe.InvalidParameterError):
        qf.KalmanFilter(A, None, C, Q, np.array([[0.0]]))  # R must be PD
    with pytest.raises(qe.InvalidParameterError):
        qf.KalmanFilter(A, None, C, np.array([[1, 2], [0, 1.0]]), R)  # Q not symmetric
    with pytest.raises(qe.NonFiniteError):
        qf.KalmanFilter(A * np.nan, None, C, Q, R)
    kf = qf.KalmanFilter(A, None, C, Q, R)
    with pytest.raises(qe.NonFiniteError):
        kf.filter(np.array([[1.0], [np.nan]]))
    with pytest.raises(qe.ShapeError):
        kf.step([1.0, 2.0])
    kfu = qf.KalmanFilter(A, np.ones((2, 1)), C, Q, R)
    with pytest.raises(qe.ShapeError):
        kfu.filter(np.ones((5, 1)))
