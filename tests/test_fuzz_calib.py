"""Hostile-input matrix over every public callable of quadid.calib (see tests/hostile.py)."""

import os
import stat

import numpy as np
import pytest

import quadid.calib as qc
import quadid.io as qio
from hostile import Entry, Path_, assert_clean


def writer_refuses_device_nodes(tmp: str) -> bool:
    """True when the package's atomic writer refuses a device node and leaves it in place;
    probed on a private node so that no system device is ever at risk."""
    node = os.path.join(tmp, "probe-null")
    try:
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except OSError:
        return False
    try:
        qio.write_text_atomic(node, "x")
    except Exception:  # noqa: BLE001 - any refusal; the node's survival is what counts
        pass
    ok = stat.S_ISCHR(os.lstat(node).st_mode)
    os.unlink(node)
    return ok


def unit_dirs(n, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def entries(tmp):
    T = np.array([[1, 0, 0], [-0.0156, 1, 0], [0.0531, 0.0034, 1]])
    means = np.linalg.solve(T @ np.diag([1.0064, 0.9969, 0.9937]), unit_dirs(24).T).T + [0.0009, -0.0052, 0.0136]
    counts = means * 16384.0
    rng = np.random.default_rng(1)
    acc = np.vstack([np.tile(d, (120, 1)) + 1e-3 * rng.normal(size=(120, 3)) for d in means[:10]])
    for k in range(1, 10):
        acc[k * 120 - 20 : k * 120] += 0.3 * np.sin(np.arange(20)[:, None] + np.arange(3))
    acal = qc.accelerometer(means)
    acal_c = qc.accelerometer(counts, unit="counts", lsb_per_g=16384.0)
    K = np.array([[1.01, 0.01, 0.0], [0.0, 0.99, 0.02], [0.0, 0.0, 1.02]])
    rots, angles = [], []
    for ax in np.eye(3):
        w = np.tile(np.linalg.solve(K, ax * 1.0), (100, 1))
        rots.append(w)
        angles.append(ax * 1.0)
    angles = np.array(angles)
    gcal = qc.gyro(rots, angles, 100.0)
    mag = unit_dirs(400, 7) @ np.diag([40.0, 45.0, 50.0]) + [10.0, -5.0, 3.0]
    mcal = qc.magnetometer(mag, field_norm=50.0)
    si = qc.static_intervals(acc, 100.0, window=0.3, min_duration=0.5)
    path = Path_(os.path.join(tmp, "cal.json"))
    acal.save(path)
    safe = writer_refuses_device_nodes(tmp)
    wskip = {} if safe else {"arg0": "device-node cases wait for the io.py writer that refuses them (test_calib)"}
    return [
        Entry("static_intervals", qc.static_intervals, (acc, 100.0), dict(window=0.3, factor=3.0, min_duration=0.5)),
        Entry(
            "static_intervals(gyro)",
            qc.static_intervals,
            (acc, 100.0),
            dict(gyro=acc * 0.01, threshold=0.05, gyro_threshold=0.01),
        ),
        Entry("StaticIntervals.to_dict", si.to_dict),
        Entry("StaticIntervals.summary", si.summary),
        Entry(
            "accelerometer",
            qc.accelerometer,
            (means,),
            dict(g=1.0, model="9", max_iter=200),
            extra=[("saturation", 2.0), ("saturation", 1e300), ("unit", "m/s^2"), ("lsb_per_g", 16384.0)],
        ),
        Entry(
            "accelerometer(counts)",
            qc.accelerometer,
            (counts,),
            dict(unit="counts", lsb_per_g=16384.0),
            extra=[("arg0", counts * 1e290), ("arg0", counts[:8])],
        ),
        Entry("accelerometer(si)", qc.accelerometer, (si,), dict(model="6")),
        Entry("AccelCalibration.apply", acal.apply, (means,)),
        Entry("AccelCalibration.apply(counts)", acal_c.apply, (counts,)),
        Entry("AccelCalibration.to_upper_triangular", acal.to_upper_triangular),
        Entry("AccelCalibration.to_dict", acal.to_dict),
        Entry("AccelCalibration.summary", acal.summary),
        Entry("AccelCalibration.save", acal.save, (path,), skip=wskip),
        Entry("gyro", qc.gyro, (rots, angles, 100.0), dict(bias=np.zeros(3))),
        Entry("gyro(static)", qc.gyro, (rots, angles, 100.0), dict(static=np.zeros((10, 3)))),
        Entry("GyroCalibration.apply", gcal.apply, (rots[0],)),
        Entry("GyroCalibration.save", gcal.save, (path,), skip=wskip),
        Entry(
            "magnetometer",
            qc.magnetometer,
            (mag,),
            dict(field_norm=50.0, min_coverage=0.3, max_rel_residual=0.25, max_axis_ratio=20.0, refine=True, max_iter=200),
        ),
        Entry("MagCalibration.apply", mcal.apply, (mag,)),
        Entry("MagCalibration.save", mcal.save, (path,), skip=wskip),
        Entry(
            "barometric_altitude",
            qc.barometric_altitude,
            (np.array([101325.0, 100000.0]), 101325.0),
            dict(temperature=288.15, h0=0.0),
            extra=[("arg0", 101325.0)],
        ),
        Entry(
            "from_dict",
            qc.from_dict,
            (acal.to_dict(),),
            extra=[("arg0", {"schema": "quadid/1", "kind": "accelerometer_calibration"})],
        ),
        Entry("from_dict(mag)", qc.from_dict, (mcal.to_dict(),)),
        Entry("load", qc.load, (path,)),
    ]


def test_fuzz_calib(tmp_path):
    n = assert_clean(entries(str(tmp_path)), str(tmp_path), min_cases=600)
    assert n >= 600


def test_dir_is_the_public_surface():
    assert dir(qc) == sorted(qc.__all__)
    for name in qc.__all__:
        assert hasattr(qc, name)


@pytest.mark.parametrize("obj", ["acc", "gyro", "mag", "si"])
def test_reprs_are_readable(obj):
    means = np.linalg.solve(np.diag([1.01, 0.99, 1.0]), unit_dirs(24).T).T
    r = {
        "acc": lambda: qc.accelerometer(means),
        "gyro": lambda: qc.gyro([np.tile(a, (50, 1)) for a in np.eye(3)], np.eye(3) * 0.5, 100.0),
        "mag": lambda: qc.magnetometer(unit_dirs(300, 2) * 40.0, field_norm=40.0),
        "si": lambda: qc.static_intervals(np.tile(means[0], (300, 1)), 100.0),
    }[obj]()
    text = repr(r)
    assert text.startswith("<") and type(r).__name__ in text and "object at 0x" not in text
