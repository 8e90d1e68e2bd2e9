"""Frames and time on the shared PX4 logs (``/work/shared/data/px4-ulog-*``).

PX4 logs FRD body vectors (x forward, y right, z down: a level vehicle reads about -9.8 m/s^2
on z) and an FRD-to-NED attitude; quadid's convention is FLU (+9.8 m/s^2 on z at rest).
``px4.read_sensor_combined`` and ``px4.read_attitude`` convert, ``px4.read_topic`` does not.
The references are PX4's own estimator output (``vehicle_attitude``), an independent
computation; every figure quoted below was measured on these files (see each test).
"""

import warnings

import numpy as np
import pytest

import quadid.filters as qf
from conftest import DATA  # noqa: E402
from quadid import px4
from quadid.errors import FrameError, TimeGapWarning

pytestmark = pytest.mark.data

LOGS = {
    "sample": "px4-ulog-pyulog-samples/sample.ulg",
    "appended": "px4-ulog-pyulog-samples/sample_appended_multiple.ulg",
    "small": "px4-ulog-pyulog-samples/sample_log_small.ulg",
    "events": "px4-ulog-pyulog-samples/sample_px4_events.ulg",
    "test": "px4-ulog-robologs-fmuv5/test.ulg",
}


def _path(key):
    pytest.importorskip("pyulog")
    p = DATA / LOGS[key]
    if not p.is_file():
        pytest.skip(f"{p} not present")
    return p


def wrap(x):
    return (x + np.pi) % (2 * np.pi) - np.pi


def rms_deg(x):
    return np.degrees(np.sqrt(np.mean(x**2, axis=0)))


_cache = {}


def _load(key):
    if key not in _cache:
        p = _path(key)
        _cache[key] = (px4.read_sensor_combined(p), px4.read_attitude(p), px4.read_topic(p, "sensor_combined"), p)
    return _cache[key]


def _reference(sc, att):
    t = sc["t"]
    inside = (t >= att["t"][0]) & (t <= att["t"][-1])
    e = att["euler"]
    ref = np.column_stack([np.interp(t[inside], att["t"], e[:, 0]), np.interp(t[inside], att["t"], e[:, 1])])
    return inside, ref


def _raw(raw, prefix):
    return np.column_stack([raw[f"{prefix}[{i}]"] for i in range(3)]).astype(np.float64)


@pytest.mark.parametrize("key", list(LOGS))
def test_extraction_is_flu_and_raw_topic_is_as_logged(key):
    sc, att, raw, _ = _load(key)
    assert (sc["frame"], sc["source_frame"]) == ("FLU", "FRD")
    acc_raw, gyro_raw = _raw(raw, "accelerometer_m_s2"), _raw(raw, "gyro_rad")
    assert raw["accelerometer_m_s2[0]"].dtype == np.float32  # exactly as logged
    np.testing.assert_array_equal(sc["acc"], acc_raw * [1, -1, -1])
    np.testing.assert_array_equal(sc["gyro"], gyro_raw * [1, -1, -1])
    # Every log starts at rest (or nearly level in the hand): gravity on -z as logged, +z in FLU.
    g0 = acc_raw[:50].mean(axis=0)
    assert -10.5 < g0[2] < -9.0 and 9.0 < sc["acc"][:50, 2].mean() < 10.5
    # Attitude: (w, x, -y, -z); roll kept, pitch and yaw negated against the logged quaternion.
    q_raw = np.column_stack([raw_q for raw_q in _attitude_raw(key)])
    e_raw = qf.quaternion_to_euler(q_raw)
    np.testing.assert_allclose(att["q"], q_raw * [1, 1, -1, -1], rtol=0, atol=0)
    d = wrap(att["euler"] - e_raw * [1, -1, -1])
    assert np.max(np.abs(d)) < 1e-9


def _attitude_raw(key):
    raw = px4.read_topic(_path(key), "vehicle_attitude")
    return [raw[f"q[{i}]"].astype(np.float64) for i in range(4)]


# RMS roll / pitch differences to PX4's vehicle_attitude [deg] measured with the defaults and
# t = the logged time stamps (EKF; complementary):
#   sample    0.12 / 0.11; 0.22 / 0.23   (moved by hand: attitude 2.5 / 1.7 deg RMS, 43 / 16 p-p)
#   appended  0.05 / 0.05; 0.08 / 0.07   (static on the ground)
#   small     0.05 / 0.04; 0.04 / 0.04   (static)
#   events    0.03 / 0.05; 0.09 / 0.10   (static)
#   test      0.80 / 0.52; 0.87 / 0.97   (bench log: 0.7 / 0.9 deg RMS of motion, 5 / 7 p-p)
# Tolerances about 2.5-5 times the measured figures; a sign error of the frame is 180 deg.
TOL = {
    "sample": (0.5, 0.75),
    "appended": (0.25, 0.3),
    "small": (0.25, 0.25),
    "events": (0.25, 0.4),
    "test": (2.0, 2.5),
}


@pytest.mark.parametrize("key", list(LOGS))
def test_filters_on_extracted_data_agree_with_px4(key):
    sc, att, _, _ = _load(key)
    inside, ref = _reference(sc, att)
    assert inside.sum() > 500
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimeGapWarning)
        q = qf.ekf(sc["gyro"], sc["acc"], t=sc["t"])
        cf = qf.complementary(sc["gyro"], sc["acc"], t=sc["t"])
    d_ekf = wrap(qf.quaternion_to_euler(q)[inside, :2] - ref)
    d_cf = wrap(cf[inside] - ref)
    tol_ekf, tol_cf = TOL[key]
    r_ekf, r_cf = rms_deg(d_ekf), rms_deg(d_cf)
    print(f"{key}: EKF {r_ekf} deg, complementary {r_cf} deg RMS")
    assert np.all(r_ekf < tol_ekf), f"EKF vs PX4 RMS roll/pitch {r_ekf} deg"
    assert np.all(r_cf < tol_cf), f"complementary vs PX4 RMS roll/pitch {r_cf} deg"


@pytest.mark.parametrize("key", ["sample", "events"])
def test_raw_frd_data_is_refused_with_the_fix_named(key):
    sc, _, raw, _ = _load(key)
    acc, gyro = _raw(raw, "accelerometer_m_s2"), _raw(raw, "gyro_rad")
    ts = 1.0 / sc["fs"]
    for call in (
        lambda **k: qf.ekf(gyro, acc, ts, **k),
        lambda **k: qf.mahony(gyro, acc, ts, **k),
        lambda **k: qf.madgwick(gyro, acc, ts, **k),
        lambda **k: qf.complementary(gyro, acc, ts, **k),
        lambda **k: qf.acc_angles(acc, **k),
    ):
        with pytest.raises(FrameError, match='frame="FRD"') as ei:
            call()
        assert ei.value.fix == 'frame="FRD"' and ei.value.detected == "FRD"
        call(frame="FRD")  # the one-word fix runs
    # The fix gives exactly the numbers of the converted extraction.
    np.testing.assert_array_equal(qf.ekf(gyro, acc, ts, frame="FRD"), qf.ekf(sc["gyro"], sc["acc"], ts))
    np.testing.assert_array_equal(qf.complementary(gyro, acc, ts, frame="FRD"), qf.complementary(sc["gyro"], sc["acc"], ts))
    # Streaming objects check their first sample.
    with pytest.raises(FrameError, match='frame="FRD"'):
        qf.EKF(ts).step(gyro[0], acc[0])
    f = qf.EKF(ts, frame="FRD")
    np.testing.assert_allclose(f.step(gyro[0], acc[0]), qf.ekf(sc["gyro"][:1], sc["acc"][:1], ts)[0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("key", ["sample", "appended", "small"])
def test_gap_warning_fires_on_the_logs(key):
    sc, _, raw, _ = _load(key)
    # Independent count from the logged microsecond time stamps.
    d = np.diff(raw["timestamp"].astype(np.int64)) * 1e-6
    med = np.median(d)
    expected = int(np.sum(d > 3 * med))
    assert expected >= 1
    with pytest.warns(TimeGapWarning) as rec:
        qf.ekf(sc["gyro"], sc["acc"], t=sc["t"])
    w = [r.message for r in rec if isinstance(r.message, TimeGapWarning)][0]
    assert w.count == expected
    assert w.largest == pytest.approx(d.max(), rel=1e-9)
    assert w.threshold == pytest.approx(3 * med, rel=1e-9)
    assert f"{expected} gap(s)" in str(w)


def test_gap_free_log_does_not_warn():
    sc, _, _, _ = _load("events")  # no interval above 3x the median (largest 4.0 ms)
    with warnings.catch_warnings():
        warnings.simplefilter("error", TimeGapWarning)
        qf.complementary(sc["gyro"], sc["acc"], t=sc["t"])
