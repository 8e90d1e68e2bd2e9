"""Attitude filters on a real PX4 log against PX4's own estimator (an independent reference).

``px4-ulog-pyulog-samples/sample.ulg``: 69 s of a disarmed AUAV-X2.1 moved by hand (roll within
+-22 deg, pitch within -9..+8 deg), ``sensor_combined`` at 250 Hz, and PX4's logged
``vehicle_attitude`` (its own attitude estimator, about 94 Hz).

Frames: PX4 logs a body FRD / world NED frame with the accelerometer reading (0, 0, -g) when
level; quadid uses FLU body / z-up world with (0, 0, +g) at rest. ``px4.read_sensor_combined``
converts the sensor data ((x, -y, -z), a rotation by 180 deg about x) and ``px4.read_attitude``
PX4's quaternion ((w, x, -y, -z): roll kept, pitch and yaw negated), so both sides compare in
quadid's frame with no conversion in the tests. PX4's attitude is interpolated linearly onto the
sensor timestamps inside its time span.

Measured (quadid defaults, ts = median sample interval 4 ms): RMS difference of roll / pitch
0.12 / 0.12 deg for the EKF and 0.22 / 0.23 deg for the complementary filter (beta = 0.973); the
attitude itself varies by 2.5 / 1.7 deg RMS about its mean (43 / 16 deg peak to peak). The
tolerances (0.5 deg for the EKF, 0.75 deg for the complementary filter) leave about four times
the measured difference for build and platform differences and stay well below the variation,
so an estimator that ignored the motion (or had a frame sign wrong) fails.
"""

import numpy as np
import pytest

import quadid.filters as qf
from conftest import DATA  # noqa: E402
from quadid import px4

pytestmark = pytest.mark.data


def wrap(x):
    return (x + np.pi) % (2 * np.pi) - np.pi


def rms_deg(x):
    return np.degrees(np.sqrt(np.mean(x**2, axis=0)))


@pytest.fixture(scope="module")
def log():
    path = DATA / "px4-ulog-pyulog-samples" / "sample.ulg"
    if not path.is_file():
        pytest.skip(f"{path} not present")
    pytest.importorskip("pyulog")
    sc = px4.read_sensor_combined(path)
    assert (sc["frame"], sc["source_frame"]) == ("FLU", "FRD")
    att = px4.read_attitude(path)
    t_att, e = att["t"], att["euler"]
    t = sc["t"]
    inside = (t >= t_att[0]) & (t <= t_att[-1])
    # PX4 roll and pitch (both well inside +-90 deg here: no wrap), already in quadid's frame.
    ref = np.column_stack([np.interp(t[inside], t_att, e[:, 0]), np.interp(t[inside], t_att, e[:, 1])])
    return {
        "gyro": sc["gyro"],
        "acc": sc["acc"],
        "ts": float(np.median(np.diff(t))),
        "inside": inside,
        "ref": ref,
    }


def test_reference_moves(log):
    # The comparison is only meaningful if the attitude moves well beyond the tolerances.
    amp = rms_deg(log["ref"] - log["ref"].mean(axis=0))
    assert np.all(amp > 1.5), amp
    assert np.all(np.degrees(np.ptp(log["ref"], axis=0)) > 12.0)
    assert log["inside"].sum() > 15_000


def test_ekf_matches_px4_attitude(log):
    q = qf.ekf(log["gyro"], log["acc"], log["ts"])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    rp = qf.quaternion_to_euler(q)[log["inside"], :2]
    d = wrap(rp - log["ref"])
    rms = rms_deg(d)
    assert np.all(rms < 0.5), f"EKF vs PX4 RMS roll/pitch difference {rms} deg"
    assert np.all(np.degrees(np.abs(d).max(axis=0)) < 3.0)


def test_complementary_matches_px4_attitude(log):
    rp = qf.complementary(log["gyro"], log["acc"], log["ts"])[log["inside"]]
    d = wrap(rp - log["ref"])
    rms = rms_deg(d)
    assert np.all(rms < 0.75), f"complementary vs PX4 RMS roll/pitch difference {rms} deg"
    assert np.all(np.degrees(np.abs(d).max(axis=0)) < 6.0)
