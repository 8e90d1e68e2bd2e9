"""Calibration on generated fixtures with known error models, and bad input."""

import json

import numpy as np
import pytest

import quadid.calib as qc
from quadid import errors as qe
from quadid.errors import IllConditionedWarning


def unit_dirs(n, seed):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1)[:, None]


def acc_fixture(n, b, s, t, g=1.0, sigma=0.0, seed=0):
    """Raw means a with T S (a - b) = g * unit directions (+ noise on a)."""
    T = np.array([[1, 0, 0], [t[0], 1, 0], [t[1], t[2], 1.0]])
    af = g * unit_dirs(n, seed)
    a = np.linalg.solve(T @ np.diag(s), af.T).T + b
    return a + sigma * np.random.default_rng(seed + 1).normal(size=a.shape)


THESIS = dict(b=[0.0009, -0.0052, 0.0136], s=[1.0064, 0.9969, 0.9937], t=[-0.0156, 0.0531, 0.0034])


def test_accelerometer_recovers_thesis_model_24_orientations():
    means = acc_fixture(24, **THESIS)
    r = qc.accelerometer(means)
    np.testing.assert_allclose(r.offset, THESIS["b"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.scale, THESIS["s"], rtol=0, atol=1e-9)
    np.testing.assert_allclose([r.misalignment[1, 0], r.misalignment[2, 0], r.misalignment[2, 1]], THESIS["t"], rtol=0, atol=1e-9)
    assert r.rmse_after < 1e-10
    # Same magnitude as the thesis' 0.015470 g before calibration.
    assert 0.003 < r.rmse_before < 0.06
    # rmse_before is eq 3.5 on the raw norms.
    np.testing.assert_allclose(r.rmse_before, np.sqrt(np.mean((np.linalg.norm(means, axis=1) - 1) ** 2)), rtol=1e-12, atol=0)
    np.testing.assert_allclose(np.linalg.norm(r.apply(means), axis=1), 1.0, rtol=0, atol=1e-9)


def test_accelerometer_noise_std_covers_truth_and_apply_matches_model():
    # Raw counts of an MPU-6050 at +-2 g (16384 LSB/g nominal); the calibrated output is in g.
    b, s, t = np.array([-711.5, 358.5, 1840.1]), np.array([6.02e-4, 5.97e-4, 5.86e-4]) / 9.81, np.array([0.004, -0.01, 0.002])
    means = acc_fixture(30, b, s, t, g=1.0, sigma=2.0, seed=3)
    r = qc.accelerometer(means, unit="counts", lsb_per_g=16384.0)
    assert r.unit == "g" and r.input_unit == "counts"
    # Before and after in the same unit (g): before is the raw norms at 16384 LSB/g.
    before = np.sqrt(np.mean((np.linalg.norm(means, axis=1) / 16384.0 - 1.0) ** 2))
    np.testing.assert_allclose(r.rmse_before, before, rtol=1e-12)
    np.testing.assert_allclose(r.rmse_after, np.sqrt(np.mean((np.linalg.norm(r.apply(means), axis=1) - 1.0) ** 2)), rtol=1e-9)
    assert " g -> " in r.summary()
    truth = np.r_[b, s, t]
    std = np.array([r.std[n] for n in r.param_names])
    assert np.all(np.abs(r.params - truth) < 5 * std)
    # After: the 2-count noise seen through the scale (one axis of noise on each norm).
    assert r.rmse_after < 3 * 2.0 * s.max() and r.rmse_after < r.rmse_before / 300
    raw = means[:5]
    T = r.misalignment
    np.testing.assert_allclose(r.apply(raw), (raw - r.offset) @ (T @ np.diag(r.scale)).T, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(r.apply(raw[0]), r.apply(raw)[0], rtol=0, atol=0)


def test_accelerometer_six_parameter_model():
    means = acc_fixture(14, [0.1, -0.2, 0.05], [1.02, 0.97, 1.01], [0, 0, 0], g=9.80665)
    r = qc.accelerometer(means, unit="m/s^2", model="6")
    assert r.unit == "m/s^2" and r.g == 9.80665
    np.testing.assert_allclose(r.rmse_before_g, r.rmse_before / 9.80665, rtol=1e-15)
    np.testing.assert_allclose(r.offset, [0.1, -0.2, 0.05], atol=1e-9)
    np.testing.assert_allclose(r.scale, [1.02, 0.97, 1.01], atol=1e-9)
    np.testing.assert_array_equal(r.misalignment, np.eye(3))
    assert len(r.params) == 6


def test_accelerometer_json_round_trip(tmp_path):
    r = qc.accelerometer(acc_fixture(24, **THESIS, sigma=1e-4))
    d = r.to_dict()
    assert d["schema"] == "quadid/1" and d["kind"] == "accelerometer_calibration"
    json.dumps(d)
    p = tmp_path / "acc.json"
    r.save(p)
    r2 = qc.load(p)
    np.testing.assert_array_equal(r2.params, r.params)
    assert r2.std == r.std
    raw = np.array([[0.1, 0.2, 0.9]])
    np.testing.assert_array_equal(r2.apply(raw), r.apply(raw))


def test_static_intervals_recover_blocks_and_feed_the_fit():
    fs = 100.0
    rng = np.random.default_rng(4)
    dirs = unit_dirs(12, 9)
    b, s = np.array([0.02, -0.01, 0.03]), np.array([1.01, 0.99, 1.02])
    raw_dirs = dirs / s + b
    blocks, truth = [], []
    k = 0
    for d in raw_dirs:
        blocks.append(np.tile(d, (300, 1)) + 1e-3 * rng.normal(size=(300, 3)))
        truth.append((k, k + 300))
        k += 300
        move = np.linspace(0, 1, 100)[:, None] * 0.5 * np.sin(np.arange(100)[:, None] * 0.5 + np.arange(3))
        blocks.append(d + move)
        k += 100
    acc = np.vstack(blocks)
    acc_copy = acc.copy()
    si = qc.static_intervals(acc, fs, window=0.5, min_duration=1.0)
    np.testing.assert_array_equal(acc, acc_copy)
    assert len(si) == 12
    for (s0, s1), a0, a1 in zip(truth, si.start, si.stop):
        assert s0 <= a0 <= s0 + 30 and s1 - 30 <= a1 <= s1 + 30
    np.testing.assert_allclose(si.mean, raw_dirs, atol=3e-4)
    # 12 poses: below the 14 the 6-parameter model asks for a well-conditioned fit.
    with pytest.warns(IllConditionedWarning, match="at least 14"):
        r = qc.accelerometer(si, model="6")
    np.testing.assert_allclose(r.offset, b, atol=2e-3)
    np.testing.assert_allclose(r.scale, s, atol=2e-3)


def rot_fixture(K, bias, ts=0.01, n=300, seed=0):
    Kinv = np.linalg.inv(K)
    axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.6, 0, 0.8], [0, -0.8, 0.6]]
    rots, angles = [], []
    rng = np.random.default_rng(seed)
    for a in axes:
        ang = np.pi / 2
        # A rate profile of known integral: the true rate integrates to `ang` about `a`.
        prof = np.sin(np.linspace(0, np.pi, n)) ** 2
        prof *= ang / (prof.sum() * ts)
        w = np.outer(prof, a)
        rots.append(w @ Kinv.T + bias + 1e-6 * rng.normal(size=(n, 3)))
        angles.append(ang * np.array(a))
    return rots, np.array(angles)


def test_gyro_recovers_scale_misalignment_bias():
    K = np.array([[1.02, 0.01, -0.005], [0.004, 0.98, 0.012], [-0.008, 0.006, 1.01]])
    bias = np.array([0.02, -0.01, 0.005])
    rots, angles = rot_fixture(K, bias)
    static = bias + 1e-4 * np.random.default_rng(1).normal(size=(5000, 3))
    g = qc.gyro(rots, angles, 100.0, static=static)
    np.testing.assert_allclose(g.bias, static.mean(axis=0), rtol=0, atol=1e-15)
    np.testing.assert_allclose(g.matrix, K, atol=1e-4)
    np.testing.assert_allclose(g.scale, np.diag(K), atol=1e-4)
    np.testing.assert_allclose(np.diag(g.misalignment), 1.0, atol=0)
    np.testing.assert_allclose(g.misalignment @ np.diag(g.scale), g.matrix, rtol=1e-14, atol=1e-15)
    w = np.array([[0.1, -0.2, 0.3]])
    np.testing.assert_allclose(g.apply(w @ np.linalg.inv(K).T + bias), w, atol=1e-4)
    d = g.to_dict()
    assert d["kind"] == "gyro_calibration"
    np.testing.assert_array_equal(qc.from_dict(json.loads(json.dumps(d))).matrix, g.matrix)


def mag_fixture(n, A, b, hm=1.0, noise=0.0, seed=0, dirs=None):
    u = unit_dirs(n, seed) if dirs is None else dirs
    return (hm * u) @ A.T + b + noise * np.random.default_rng(seed + 7).normal(size=(n, 3))


def test_magnetometer_recovers_rotated_scaled_sphere():
    # Soft iron A = R diag(axes) R^T (symmetric), so the correction is exactly A^-1.
    th = 0.4
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    A = R @ np.diag([1090.0, 720.0, 1600.0]) @ R.T
    b = np.array([6200.0, 240.0, 3500.0])
    pts = mag_fixture(3000, A, b, hm=1.0, noise=2.0, seed=2)
    r = qc.magnetometer(pts)
    np.testing.assert_allclose(r.offset, b, atol=0.5)
    np.testing.assert_allclose(r.matrix, np.linalg.inv(A), rtol=0, atol=2e-3 * np.abs(np.linalg.inv(A)).max())
    np.testing.assert_allclose(r.matrix, r.matrix.T, atol=0)
    assert r.coverage > 0.95
    # Noise 2 counts on ~1000-count axes: relative norm residual ~ 2/1000.
    assert r.residual_rms < 4e-3
    assert r.norm_spread_after < r.norm_spread_before / 10
    np.testing.assert_allclose(np.linalg.norm(r.apply(pts), axis=1).mean(), 1.0, atol=1e-3)


def test_magnetometer_field_norm_scales_matrix():
    A = np.diag([2.0, 1.0, 1.5])
    pts = mag_fixture(500, A, np.array([1.0, 2.0, 3.0]), hm=1.0)
    r1 = qc.magnetometer(pts)
    r50 = qc.magnetometer(pts, field_norm=50.0)
    np.testing.assert_allclose(r50.matrix, 50 * r1.matrix, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(r50.offset, r1.offset, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(r50.apply(pts), axis=1), 50.0, rtol=1e-8)


def test_magnetometer_refuses_planar_and_cluster():
    t = np.linspace(0, 20, 800)
    planar = np.column_stack([100 + 30 * np.cos(t), -20 + 30 * np.sin(t), np.full_like(t, 5.0)])
    planar += 0.01 * np.random.default_rng(0).normal(size=planar.shape)
    with pytest.raises(qe.DegenerateGeometryError) as ei:
        qc.magnetometer(planar)
    assert "coverage" in str(ei.value) and 0 <= ei.value.coverage < 0.5
    # A one-sided cap of 15 degrees: one cluster.
    rng = np.random.default_rng(1)
    v = np.column_stack([np.ones(600), 0.13 * rng.normal(size=600), 0.13 * rng.normal(size=600)])
    cap = v / np.linalg.norm(v, axis=1)[:, None]
    with pytest.raises(qe.CalibrationError) as ei:
        qc.magnetometer(mag_fixture(600, np.eye(3), np.zeros(3), dirs=cap))
    assert "coverage" in str(ei.value)
    # Pure noise around one point.
    with pytest.raises(qe.CalibrationError):
        qc.magnetometer(rng.normal(size=(500, 3)) + 100)


def test_barometric_altitude_thesis_short_form_and_eq_3_15():
    p0 = 101325.0
    h = np.array([0.0, 100.0, 1000.0])
    p = p0 * np.exp(-h / qc.THESIS_SCALE_HEIGHT)
    np.testing.assert_allclose(qc.barometric_altitude(p, p0), h, atol=1e-9)
    T = 288.15
    H = 8.314462618 * T / (9.80665 * 0.0289644)
    np.testing.assert_allclose(qc.barometric_altitude(p0 * np.exp(-(h - 50) / H), p0, temperature=T, h0=50.0), h, atol=1e-9)
    assert qc.barometric_altitude(p0, p0) == 0.0


# ----------------------------------------------------------------- bad input


def _raises(cls, fn, *args, **kw):
    copies = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
    with pytest.raises(cls):
        fn(*args, **kw)
    for a, c in zip(args, copies):
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, c)


def test_bad_input_accelerometer():
    good = acc_fixture(24, **THESIS)
    nan = good.copy()
    nan[3, 1] = np.nan
    _raises(qe.NonFiniteError, qc.accelerometer, nan)
    inf = good.copy()
    inf[0, 0] = np.inf
    _raises(qe.NonFiniteError, qc.accelerometer, inf)
    _raises(qe.TooShortError, qc.accelerometer, good[:8])
    _raises(qe.TooShortError, qc.accelerometer, good[:5], model="6")
    _raises(qe.ShapeError, qc.accelerometer, good[:, :2])
    _raises(qe.DTypeError, qc.accelerometer, good > 0)
    zero = good.copy()
    zero[2] = 0
    _raises(qe.CalibrationError, qc.accelerometer, zero)
    sat = good.copy()
    sat[4] = [0, 0, 3.0]
    _raises(qe.CalibrationError, qc.accelerometer, sat)
    _raises(qe.CalibrationError, qc.accelerometer, good, saturation=0.5)
    ang = np.linspace(0, 6, 20)
    one_axis = np.column_stack([np.zeros(20), np.cos(ang), np.sin(ang)])
    _raises(qe.DegenerateGeometryError, qc.accelerometer, one_axis)
    _raises(qe.InvalidParameterError, qc.accelerometer, good, model="12")
    _raises(qe.InvalidParameterError, qc.accelerometer, good, g=0)
    _raises(qe.InvalidParameterError, qc.accelerometer, good, g=np.nan)
    _raises(qe.InvalidParameterError, qc.accelerometer, good, max_iter=0)


def test_bad_input_static_intervals():
    acc = np.tile([0, 0, 1.0], (500, 1))
    nan = acc.copy()
    nan[10, 2] = np.nan
    _raises(qe.NonFiniteError, qc.static_intervals, nan, 100.0)
    _raises(qe.InvalidParameterError, qc.static_intervals, acc, 0.0)
    _raises(qe.InvalidParameterError, qc.static_intervals, acc, -1.0)
    _raises(qe.InvalidParameterError, qc.static_intervals, acc, 100.0, window=0)
    _raises(qe.InvalidParameterError, qc.static_intervals, acc, 100.0, threshold=-1)
    _raises(qe.ShapeError, qc.static_intervals, acc, 100.0, gyro=np.zeros((499, 3)))
    _raises(qe.ShapeError, qc.static_intervals, acc[:, :2], 100.0)
    _raises(qe.TooShortError, qc.static_intervals, acc[:50], 100.0)
    _raises(qe.InvalidParameterError, qc.static_intervals, acc, 100.0, init_time=100.0)


def test_bad_input_gyro():
    K = np.eye(3)
    rots, angles = rot_fixture(K, np.zeros(3))
    _raises(qe.TooShortError, qc.gyro, rots[:2], angles[:2], 100.0)
    _raises(qe.ShapeError, qc.gyro, rots, angles[:3], 100.0)
    _raises(qe.InvalidParameterError, qc.gyro, rots, angles, 0.0)
    bad = [r.copy() for r in rots]
    bad[1][5, 0] = np.nan
    with pytest.raises(qe.NonFiniteError):
        qc.gyro(bad, angles, 100.0)
    one_axis = [rots[0]] * 3
    _raises(qe.DegenerateGeometryError, qc.gyro, one_axis, angles[[0, 0, 0]], 100.0)
    _raises(qe.ShapeError, qc.gyro, rots, angles, 100.0, bias=[0, 0])
    _raises(qe.InvalidParameterError, qc.gyro, rots, angles, 100.0, bias=[0, 0, 0], static=np.zeros((3, 3)))


def test_bad_input_magnetometer_and_baro():
    pts = mag_fixture(200, np.eye(3), np.zeros(3))
    nan = pts.copy()
    nan[7, 2] = np.nan
    _raises(qe.NonFiniteError, qc.magnetometer, nan)
    _raises(qe.TooShortError, qc.magnetometer, pts[:9])
    _raises(qe.InvalidParameterError, qc.magnetometer, pts, field_norm=0)
    _raises(qe.InvalidParameterError, qc.magnetometer, pts, min_coverage=1.5)
    _raises(qe.DegenerateGeometryError, qc.magnetometer, np.tile([1.0, 2.0, 3.0], (50, 1)))
    _raises(qe.ShapeError, qc.magnetometer, pts[:, :2])
    # Finite but so large that fourth powers overflow: refused by name, not fitted into NaN.
    _raises(qe.InvalidParameterError, qc.magnetometer, pts * 1e80)
    # Read in place: a NaN in the caller's own float64 C-ordered array is found by the kernel
    # with its flat index, and the array is left as it was.
    own = np.ascontiguousarray(nan)
    with pytest.raises(qe.NonFiniteError) as e:
        qc.magnetometer(own)
    assert e.value.index == 7 * 3 + 2 and e.value.count == 1
    _raises(qe.InvalidParameterError, qc.barometric_altitude, np.array([1000.0, 0.0]), 1013.0)
    _raises(qe.InvalidParameterError, qc.barometric_altitude, np.array([1000.0]), -1.0)
    _raises(qe.InvalidParameterError, qc.barometric_altitude, np.array([1000.0]), 1013.0, temperature=0)
    _raises(qe.NonFiniteError, qc.barometric_altitude, np.array([np.nan]), 1013.0)
    r = qc.magnetometer(pts)
    _raises(qe.ShapeError, r.apply, np.zeros((3, 2)))
    _raises(qe.NonFiniteError, r.apply, np.array([[np.nan, 0, 0]]))
    with pytest.raises(qe.InvalidParameterError):
        qc.from_dict({"schema": "other"})


def test_magnetometer_any_layout_gives_the_same_fit():
    # C-ordered float64 is read in place; Fortran order, strided views, float32 and lists are
    # copied first. The fit must not depend on the path.
    a = np.array([[1.2, 0.1, -0.05], [0.1, 0.8, 0.07], [-0.05, 0.07, 1.6]]) * 400.0
    pts = mag_fixture(3000, a, np.array([600.0, -240.0, 350.0]), noise=2.0, seed=4)
    ref = qc.magnetometer(pts)
    before = pts.copy()
    for variant in (np.asfortranarray(pts), np.repeat(pts, 2, axis=0)[::2], pts.tolist()):
        r = qc.magnetometer(variant)
        np.testing.assert_allclose(r.offset, ref.offset, rtol=0, atol=1e-9 * 600)
        np.testing.assert_allclose(r.matrix, ref.matrix, rtol=1e-9)
        assert r.coverage == ref.coverage
    r32 = qc.magnetometer(pts.astype(np.float32))
    np.testing.assert_allclose(r32.offset, ref.offset, atol=1e-3 * 600)
    np.testing.assert_array_equal(pts, before)


def test_accelerometer_pose_rules_warn():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", IllConditionedWarning)
        qc.accelerometer(acc_fixture(24, **THESIS))  # 24 spread poses: no warning
    with pytest.warns(IllConditionedWarning, match="at least 21"):
        qc.accelerometer(acc_fixture(15, **THESIS))
    # 30 poses all in the upper hemisphere (z > 0.3): mean direction length > 0.5.
    d = unit_dirs(400, 2)
    d = d[d[:, 2] > 0.3][:30]
    T = np.array([[1, 0, 0], [THESIS["t"][0], 1, 0], [THESIS["t"][1], THESIS["t"][2], 1]])
    means = np.linalg.solve(T @ np.diag(THESIS["s"]), d.T).T + THESIS["b"]
    with pytest.warns(IllConditionedWarning, match="do not span the sphere"):
        qc.accelerometer(means)


def test_accelerometer_units_are_explicit():
    means = acc_fixture(24, **THESIS)
    with pytest.raises(qe.InvalidParameterError, match="lsb_per_g"):
        qc.accelerometer(means * 16384, unit="counts")
    with pytest.raises(qe.InvalidParameterError, match="far from g"):
        qc.accelerometer(means * 16384)  # counts taken for g
    with pytest.raises(qe.InvalidParameterError, match="unit"):
        qc.accelerometer(means, unit="furlongs")
    with pytest.raises(qe.InvalidParameterError, match="within 10 %"):
        qc.accelerometer(means, g=9.81)  # m/s^2 reference with unit g
    # The same poses in counts give the same calibrated vectors (in g).
    rg = qc.accelerometer(means)
    rc = qc.accelerometer(means * 4096.0, unit="counts", lsb_per_g=4096.0)
    np.testing.assert_allclose(rc.apply(means * 4096.0), rg.apply(means), atol=1e-9)
    np.testing.assert_allclose(rc.offset, rg.offset * 4096.0, rtol=1e-8)
    np.testing.assert_allclose([rc.rmse_before, rc.rmse_after], [rg.rmse_before, rg.rmse_after], rtol=1e-6, atol=1e-12)


def test_too_few_static_intervals_name_the_arguments():
    fs = 100.0
    rng = np.random.default_rng(1)
    blocks = []
    for d in unit_dirs(5, 3):
        blocks.append(np.tile(d, (300, 1)) + 1e-3 * rng.normal(size=(300, 3)))
        blocks.append(d + 0.5 * np.sin(np.arange(100)[:, None] * 0.5 + np.arange(3)))
    si = qc.static_intervals(np.vstack(blocks), fs, window=0.5)
    assert len(si) == 5
    with pytest.raises(qe.TooShortError) as e:
        qc.accelerometer(si)
    for word in ("threshold", "factor", "window", "min_duration"):
        assert word in str(e.value)


def _upper_truth():
    # A Tedaldi-form truth: a = T_u K (raw + b_u), T_u = [[1, -ayz, azy], [0, 1, -azx], [0, 0, 1]].
    ayz, azy, azx = 0.012, -0.008, 0.02
    Tu = np.array([[1.0, -ayz, azy], [0.0, 1.0, -azx], [0.0, 0.0, 1.0]])
    K = np.array([1.0 / 16000.0, 1.0 / 16500.0, 1.0 / 16200.0])
    bu = np.array([700.0, -350.0, -1800.0])
    return Tu, K, bu, np.array([ayz, azy, azx])


def test_upper_triangular_conversion_recovers_a_known_tedaldi_model():
    Tu, K, bu, mis = _upper_truth()
    a = unit_dirs(30, 5)
    raw = np.linalg.solve(Tu @ np.diag(K), a.T).T - bu
    r = qc.accelerometer(raw, unit="counts", lsb_per_g=16384.0)
    u = r.to_upper_triangular()
    # The upper-triangular factor with a positive diagonal is unique: the truth comes back.
    np.testing.assert_allclose(u["T"], Tu, atol=1e-8)
    np.testing.assert_allclose(u["scale"], K, rtol=1e-8)
    np.testing.assert_allclose(u["bias"], bu, atol=1e-4)
    np.testing.assert_allclose(u["misalignment"], mis, atol=1e-8)
    # Same vectors up to the stated rotation: a_u = Q^T a_f, Q a proper rotation.
    Q = u["rotation"]
    np.testing.assert_allclose(Q.T @ Q, np.eye(3), atol=1e-12)
    assert np.linalg.det(Q) > 0
    test = raw + np.random.default_rng(0).normal(scale=50.0, size=raw.shape)
    a_u = (test + u["bias"]) @ (u["T"] @ np.diag(u["scale"])).T
    np.testing.assert_allclose(a_u, r.apply(test) @ Q, atol=1e-9)
    np.testing.assert_allclose(a_u, (test + bu) @ (Tu @ np.diag(K)).T, atol=1e-7)


def test_calibration_save_refuses_a_device_node(tmp_path):
    import os
    import stat

    r = qc.accelerometer(acc_fixture(24, **THESIS))
    node = tmp_path / "null"
    try:
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except (PermissionError, OSError):
        pytest.skip("cannot create a character device here")
    with pytest.raises(qe.QuadidError):
        r.save(node)
    assert stat.S_ISCHR(os.stat(node).st_mode)
