"""Hostile-input matrix (tests/hostile.py) over every public callable of quadid.filters and
quadid.px4, with the cases of the frames-and-time work as extras: (4, N) quaternions, FRD data
given as FLU, zero accelerometer samples, bad time stamps and frame names."""

import numpy as np
import pytest

import quadid.filters as qf
import quadid.px4 as px4
from conftest import DATA  # noqa: E402
from hostile import Entry, Path_, assert_clean

SMALL_ULOG = DATA / "px4-ulog-pyulog-samples" / "sample_log_small.ulg"

N = 64
TS = 0.004
_k = np.arange(N)
GYRO = np.column_stack([0.2 * np.sin(0.1 * _k), 0.1 * np.cos(0.07 * _k), 0.05 * np.ones(N)])
ACC = np.column_stack([0.3 * np.sin(0.05 * _k), 0.2 * np.cos(0.03 * _k), 9.81 * np.ones(N)])
MAG = np.tile([0.2, 0.0, -0.4], (N, 1)) + 0.01 * np.column_stack([np.sin(_k), np.cos(_k), np.zeros(N)])
T = np.cumsum(np.full(N, TS)) + 0.5
T[20:] += 0.02  # one 24 ms gap: the gap warning is part of the valid call
Q = np.tile([0.9, 0.1, -0.2, 0.3742], (N, 1)) / np.linalg.norm([0.9, 0.1, -0.2, 0.3742])
ZERO_ACC = ACC.copy()
ZERO_ACC[5] = 0.0
FRD_ACC = ACC * [1.0, -1.0, -1.0]

A = np.array([[1.0, TS], [0.0, 1.0]])
B = np.array([[0.5 * TS * TS], [TS]])
C = np.array([[1.0, 0.0]])
QN = np.diag([1e-6, 1e-4])
R = np.array([[0.01]])
Y = np.sin(0.05 * _k)[:, None]
U = np.cos(0.05 * _k)[:, None]


def _stream(cls, **kw):
    def run(gyro, acc, mag=None, dt=None):
        f = cls(TS, **kw)
        f.step(gyro, acc, mag) if mag is not None else f.step(gyro, acc)
        return f.step(gyro, acc, mag, dt=dt)

    return run


def _cstream(gyro, acc, dt=None):
    f = qf.Complementary(TS, tau=0.2)
    f.step(gyro, acc)
    return f.step(gyro, acc, dt=dt)


def _kf_step(y, u):
    return qf.KalmanFilter(A, B, C, QN, R).step(y, u)


def _kf_filter(Y, U):
    return qf.KalmanFilter(A, B, C, QN, R).filter(Y, U)


def _cutoff_methods(x, fs):
    r = qf.propose_cutoffs(x, fs)
    return r.to_dict(), r.summary(), repr(r)


FRAME_EXTRAS = [("frame", "frd"), ("frame", "NED"), ("frame", None), ("check_frame", False)]
TIME_EXTRAS = [
    ("t", T[::-1].copy()),
    ("t", np.concatenate([T[:10], T[9:-1]])),
    ("t", np.r_[T[:-1], np.nan]),
    ("t", T[:-1]),
    ("t", T.reshape(-1, 1)),
]


def entries():
    g1, a1, m1 = GYRO[3].copy(), ACC[3].copy(), MAG[3].copy()
    out = [
        Entry(
            "acc_angles", qf.acc_angles, (ACC,), {"frame": "FLU"}, extra=[("arg0", ZERO_ACC), ("arg0", FRD_ACC)] + FRAME_EXTRAS
        ),
        Entry(
            "complementary",
            qf.complementary,
            (GYRO, ACC),
            {"t": T, "tau": 0.1, "acc_cutoff": 5.0, "frame": "FLU"},
            extra=[("arg1", ZERO_ACC), ("arg1", FRD_ACC), ("ts", 0.004)] + FRAME_EXTRAS + TIME_EXTRAS,
        ),
        Entry("complementary fixed ts", qf.complementary, (GYRO, ACC, TS), {"beta": 0.97, "gyro_highpass": 0.5}),
        Entry("Complementary", qf.Complementary, (TS,), {"beta": 0.97, "gyro_cutoff": 20.0, "frame": "FRD"}),
        Entry(
            "Complementary.step", _cstream, (g1, a1), {"dt": 0.01}, extra=[("arg1", [0.0, 0.0, -9.8]), ("arg1", [0.0, 0.0, 0.0])]
        ),
        Entry("propose_cutoffs", _cutoff_methods, (ACC[:, 0] + np.sin(0.9 * _k), 250.0)),
        Entry("propose_cutoffs kw", qf.propose_cutoffs, (GYRO,), {"fs": 250.0, "energy": 0.9, "factor": 4.0, "nperseg": 32}),
        Entry("KalmanFilter", qf.KalmanFilter, (A, B, C, QN, R), {"x0": np.zeros(2), "P0": np.eye(2)}),
        Entry("KalmanFilter.step", _kf_step, (np.array([0.3]), np.array([0.1]))),
        Entry(
            "KalmanFilter.filter",
            _kf_filter,
            (Y, U),
            extra=[("arg0", np.ones((N, 2))), ("arg0", np.ones((2, N))), ("arg1", np.ones((N - 1, 1)))],
        ),
        Entry(
            "quaternion_to_euler",
            qf.quaternion_to_euler,
            (Q,),
            extra=[("arg0", np.ascontiguousarray(Q[:8].T)), ("arg0", np.zeros((3, 4)))],
        ),
        Entry("to_flu", qf.to_flu, (ACC,), {"frame": "FRD", "name": "acc"}),
    ]
    for name, fn, cls, kw in (
        ("ekf", qf.ekf, qf.EKF, {"gyro_noise": 0.01, "acc_noise": 0.05}),
        ("mahony", qf.mahony, qf.Mahony, {"kp": 1.0, "ki": 0.3}),
        ("madgwick", qf.madgwick, qf.Madgwick, {"beta": 0.1}),
    ):
        q0 = Q[0].copy()
        out.append(
            Entry(
                name,
                fn,
                (GYRO, ACC),
                {"t": T, "mag": MAG, "q0": q0, "frame": "FLU", **kw},
                extra=[
                    ("arg1", ZERO_ACC),
                    ("arg1", FRD_ACC),
                    ("q0", np.ascontiguousarray(Q[:4].T)),
                    ("q0", q0[:, None]),
                    ("ts", 0.004),
                ]
                + FRAME_EXTRAS
                + TIME_EXTRAS,
            )
        )
        out.append(Entry(f"{name} fixed ts", fn, (GYRO, ACC, TS), {}))
        out.append(Entry(cls.__name__, cls, (TS,), {"q0": q0, "frame": "FRD", **kw}))
        out.append(Entry(f"{cls.__name__}.step", _stream(cls), (g1, a1, m1), {"dt": 0.01}, extra=[("arg1", [0.0, 0.0, -9.8])]))
    # quadid.px4
    out += [
        Entry("metric_definition", px4.metric_definition, (0x010D0000,)),
        # vibration_metric's output is the EMA of lengths: finite for finite input.
        Entry("vibration_metric", px4.vibration_metric, (ACC,), {"dt": np.full(N, TS), "alpha": 0.01, "init": 0.1}),
        Entry("diff_power_from_psd", px4.diff_power_from_psd, (np.linspace(0, 125, 33), np.ones((3, 33)), 250.0)),
        # value_at returns NaN for query times before the first sample (documented).
        Entry("value_at", px4.value_at, (T, ACC[:, 0], T[::3] + 0.001), nan_ok=("<result>",)),
        Entry("attitude_to_flu", px4.attitude_to_flu, (Q,), extra=[("arg0", np.ascontiguousarray(Q[:8].T))]),
    ]
    if SMALL_ULOG.is_file():
        pytest.importorskip("pyulog")
        p = Path_(str(SMALL_ULOG))
        out += [
            # read_sensor_combined / read_topic hold whatever the log holds; the small log is finite.
            Entry("read_sensor_combined", px4.read_sensor_combined, (p,), nan_ok=("ver_sw_release", "definition")),
            Entry("read_attitude", px4.read_attitude, (p,)),
            Entry("read_topic", px4.read_topic, (p, "sensor_combined"), {"instance": 0}, extra=[("arg1", "no_such_topic")]),
            Entry("read_imu_status", px4.read_imu_status, (p,)),
        ]
    return out


@pytest.mark.filterwarnings("ignore::quadid.errors.TimeGapWarning")
def test_fuzz_filters_and_px4(tmp_path):
    n = assert_clean(entries(), str(tmp_path), min_cases=1500)
    print(f"{n} hostile cases")


def test_dir_shows_only_the_api():
    for mod in (qf, px4):
        names = dir(mod)
        assert names == sorted(mod.__all__)
        for hidden in ("np", "annotations", "Any", "as_float_array", "_core"):
            assert hidden not in names
        for name in mod.__all__:
            assert hasattr(mod, name), name
