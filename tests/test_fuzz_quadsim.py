"""Hostile-input matrix over every public callable of quadid.quadsim (see tests/hostile.py).
Durations are a few control periods so that the whole matrix runs in well under a minute."""

import os
import stat

import numpy as np
import pytest

import quadid.quadsim as qs
from hostile import Entry, Path_, assert_clean
from quadid.errors import QuadidError, ResourceLimitError
from test_fuzz_calib import writer_refuses_device_nodes

# Where NaN / Inf are the documented output:
# - rate_model / prbs truth: dc_gain = inf without damping (a pure integrator), a_zoh / b_zoh
#   NaN then (the ZOH formula divides by the slow pole);
# - gyro_lowpass_hz = inf in the truth when the chip low-pass is off;
# - accel_session data mag: NaN rows when no magnetometer is fitted.
RATE_NAN = ("dc_gain", "a_zoh", "b_zoh")
PRBS_NAN = ("truth.dc_gain", "truth.gyro_lowpass_hz", "truth.a_zoh", "truth.b_zoh")


def entries(tmp):
    p = qs.QuadParams()
    ex = qs.motor_step(t_step=0.01, duration=0.02)
    path = Path_(os.path.join(tmp, "exp.csv"))
    safe = writer_refuses_device_nodes(tmp)
    wskip = {} if safe else {"arg0": "device-node cases wait for the io.py writer that refuses them (test_quadsim)"}
    big = [("mass", 1e300), ("kt", 1e300), ("inertia", (1e300, 1e300, 1e300)), ("motor_tau", 1e-300), ("w_max", 1e300)]
    return [
        Entry(
            "QuadParams",
            qs.QuadParams,
            (),
            dict(mass=1.05, arm=0.235, kt=1.075e-5, motor_tau=0.065, inertia=(0.0124, 0.0128, 0.0281)),
            extra=big,
        ),
        Entry("QuadParams.replace", p.replace, (), dict(mass=1.2), extra=big),
        Entry("QuadParams.to_dict", p.to_dict),
        Entry("QuadParams.from_dict", qs.QuadParams.from_dict, (p.to_dict(),)),
        Entry("QuadParams.summary", p.summary),
        Entry("thesis_params", qs.thesis_params),
        Entry(
            "simulate",
            qs.simulate,
            (0.04,),
            dict(mount="single_axis", axis=0, dt=0.001, seed=0, throttle=1400.0),
            extra=[("arg0", 1e12), ("arg0", 1e300), ("params", {"mass": 1e300}), ("params", {"kt": 1e300}), ("mount", "free")],
        ),
        Entry("simulate(open loop)", qs.simulate, (0.02,), dict(pwm=np.full((5, 4), 1500.0), mount="fixed")),
        Entry(
            "rate_model",
            qs.rate_model,
            (),
            dict(axis="roll", damping=0.05, ts=0.004),
            nan_ok=RATE_NAN,
            extra=[("params", {"mass": 1e300})],
        ),
        Entry(
            "prbs_experiment",
            qs.prbs_experiment,
            (),
            dict(nbits=3, clock=1, amplitude=40.0, periods=1, settle=0.02, seed=0),
            nan_ok=PRBS_NAN,
            extra=[("settle", 1e300), ("periods", 10**12), ("clock", 10**12), ("params", {"mass": 1e300})],
        ),
        Entry(
            "accel_session",
            qs.accel_session,
            (6, 0.05, 0.05),
            dict(seed=0),
            nan_ok=("data.mag",),
            extra=[("arg1", 1e300), ("arg0", 10**12)],
        ),
        Entry("mag_session", qs.mag_session, (1.0, 20.0), dict(seed=0)),
        Entry(
            "balancing_runs",
            qs.balancing_runs,
            (None, 0.02, 1000.0),
            dict(seed=0),
            extra=[("arg1", 1e12), ("arg1", 1e300), ("arg0", 1500.0)],
        ),
        Entry("hover_hold", qs.hover_hold, (0.04, 1.0), dict(seed=0), extra=[("arg0", 1e12), ("params", {"mass": 1e300})]),
        Entry(
            "thrust_stand",
            qs.thrust_stand,
            (np.array([1200.0, 1500.0]),),
            dict(settle=0.01, hold=0.01, motor=0, seed=0),
            extra=[("hold", 1e12), ("settle", 1e300), ("params", {"mass": 1e300})],
        ),
        Entry(
            "motor_step",
            qs.motor_step,
            (1300.0, 1700.0),
            dict(t_step=0.01, duration=0.02, noise=2.0, seed=0),
            extra=[("duration", 1e12), ("duration", 1e300), ("params", {"motor_tau": 1e-300})],
        ),
        Entry(
            "bifilar_run",
            qs.bifilar_run,
            ("roll",),
            dict(b=0.15, length=0.6, theta0=0.0873, zeta=0.003, duration=0.5, fs=50.0, seed=0),
            extra=[("params", {"mass": 1e300}), ("params", {"inertia": (1e-300, 1e-300, 1e-300)})],
        ),
        Entry("pendulum_run", qs.pendulum_run, (0.6,), dict(theta0=0.0873, zeta=0.003, duration=0.5, fs=50.0, g=9.81, seed=0)),
        Entry("Experiment.to_dict", ex.to_dict),
        Entry("Experiment.from_dict", qs.Experiment.from_dict, (ex.to_dict(),)),
        Entry("Experiment.to_csv", ex.to_csv, (path,), skip=wskip),
        Entry("Experiment.summary", ex.summary),
    ]


def test_fuzz_quadsim(tmp_path):
    n = assert_clean(entries(str(tmp_path)), str(tmp_path), min_cases=600)
    assert n >= 600


@pytest.mark.parametrize(
    "call",
    [
        lambda: qs.balancing_runs(duration=1e12),
        lambda: qs.thrust_stand(hold=1e12),
        lambda: qs.motor_step(duration=1e12),
        lambda: qs.balancing_runs(duration=1e300),
        lambda: qs.motor_step(duration=1e300),
        lambda: qs.prbs_experiment(settle=1e300),
        lambda: qs.accel_session(hold=1e300),
        lambda: qs.simulate(1e12),
        lambda: qs.accel_session(n_orient=10**12),
    ],
)
def test_reported_sizes_are_resource_limits(call):
    with pytest.raises(ResourceLimitError) as e:
        call()
    assert e.value.limit > 0 and e.value.requested > e.value.limit


def test_heavy_airframe_is_finite_or_refused():
    # 1e300 kg: a typed refusal or a finite record, never a silent NaN trajectory.
    try:
        r = qs.simulate(0.04, params={"mass": 1e300}, mount="free", throttle=1400.0)
    except QuadidError:
        return
    for k, v in r.data.items():
        if isinstance(v, np.ndarray) and k != "mag":
            assert np.all(np.isfinite(v)), k


def test_to_csv_refuses_a_device_node(tmp_path):
    ex = qs.motor_step(t_step=0.01, duration=0.02)
    node = tmp_path / "null"
    try:
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except OSError:
        pytest.skip("cannot create a character device here")
    with pytest.raises(QuadidError):
        ex.to_csv(node)
    assert stat.S_ISCHR(os.stat(node).st_mode)


def test_to_csv_round_trip(tmp_path):
    ex = qs.motor_step(t_step=0.01, duration=0.02)
    out = ex.to_csv(tmp_path / "m.csv", keys=["speed", "pwm"])
    back = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(back[:, 0], ex.data["speed"])
    np.testing.assert_array_equal(back[:, 1], ex.data["pwm"])


def test_dir_is_the_public_surface():
    assert dir(qs) == sorted(qs.__all__)
    assert repr(qs.motor_step(t_step=0.01, duration=0.02)).startswith("<Experiment motor_step")
