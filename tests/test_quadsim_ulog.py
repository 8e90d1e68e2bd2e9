"""Simulated flights written as PX4 ULog: topics and frames as PX4 logs them, the round trip
log -> rate_loop -> the simulation's own signals, and the step response estimated from an
ordinary simulated flight against the simulator's true closed-loop step response."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadid as qi
from quadid import logs, quadsim
from test_steps import ref_metrics

# Rate mode: the angle loop off (c1_kp = 0), the flown rate PID; the rate setpoint is flown
# through quadsim.rate_setpoint_excitation (the flight software has no rate-setpoint input).
GAINS = [[0.0, 0.55, 0.045, 0.01]] * 3
D2R = math.pi / 180


def stick(ticks: int, seed: int, amp: float = 60.0) -> np.ndarray:
    """Roll-rate setpoint [deg/s]: held levels, each followed by its opposite so the attitude returns."""
    rng = np.random.default_rng(seed)
    sp = np.zeros((ticks, 3))
    k = 0
    while k < ticks:
        m = int(rng.integers(10, 60))
        level = rng.uniform(-amp, amp) if rng.random() > 0.2 else 0.0
        sp[k : k + m, 0] = level
        sp[k + m : k + 2 * m, 0] = -level
        k += 2 * m
    return sp


def fly(sp: np.ndarray, seed: int = 0, sensors=None) -> qi.quadsim.SimRun:
    ticks = sp.shape[0]
    exc = quadsim.rate_setpoint_excitation(sp, GAINS)
    return quadsim.simulate(
        ticks * 0.004, mount="ball_joint", gains=GAINS, excitation=exc, reference=np.zeros((ticks, 3)), sensors=sensors, seed=seed
    )


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    sp = stick(15000, 3)  # 60 s at 250 Hz
    run = fly(sp, seed=11)
    path = tmp_path_factory.mktemp("simulog") / "flight.ulg"
    assert run.to_ulog(path, rate_setpoint=sp) == str(path)
    return run, sp, path


def test_topics_frames_parameters(flight):
    run, sp, path = flight
    log = logs.open(path)
    assert log.complete and log.format == "ulog"
    for name in (
        "vehicle_angular_velocity",
        "vehicle_torque_setpoint",
        "vehicle_rates_setpoint",
        "vehicle_attitude",
        "sensor_combined",
        "actuator_motors",
        "actuator_armed",
    ):
        assert name in log, name
    av = log["vehicle_angular_velocity"]
    rate = np.asarray(run.data["rate"])
    # FRD: x as FLU, y and z negated; rad/s; float32 as PX4 logs it.
    assert av["xyz[0]"].dtype == np.float32
    np.testing.assert_array_equal(av["xyz[0]"], (rate[:, 0] * D2R).astype(np.float32))
    np.testing.assert_array_equal(av["xyz[1]"], (-rate[:, 1] * D2R).astype(np.float32))
    np.testing.assert_array_equal(av["xyz[2]"], (-rate[:, 2] * D2R).astype(np.float32))
    np.testing.assert_array_equal(av["timestamp"], np.round(np.asarray(run.data["t"]) * 1e6).astype(np.uint64))
    sc = log["sensor_combined"]
    acc = np.asarray(run.data["acc"])
    np.testing.assert_allclose(sc["accelerometer_m_s2[2]"], -acc[:, 2] * 9.80665, rtol=1e-6)
    # Level on the ball joint: specific force points up, FRD z reads about -g.
    assert np.median(sc["accelerometer_m_s2[2]"]) == pytest.approx(-9.81, abs=0.3)
    q = np.column_stack([log["vehicle_attitude"][f"q[{i}]"] for i in range(4)])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    # Roll from the FRD/NED quaternion equals the estimated roll.
    roll = np.arctan2(2 * (q[:, 0] * q[:, 1] + q[:, 2] * q[:, 3]), 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2))
    np.testing.assert_allclose(roll, np.asarray(run.data["angle_est"])[:, 0] * D2R, atol=1e-5)
    assert log["actuator_armed"]["armed"][0] == 1
    assert log.parameters["MC_ROLLRATE_P"] == pytest.approx(0.55 * 180 / math.pi / 400, rel=1e-6)
    assert log.parameters["MC_ROLL_P"] == 0.0
    assert log.info["sys_name"] == "quadid quadsim"


def test_round_trip_rate_loop_equals_the_simulation(flight):
    run, sp, path = flight
    d = logs.rate_loop(logs.open(path), "roll", setpoint=True)
    assert d.n_experiments == 1 and d.ts == pytest.approx(0.004, rel=1e-9)
    n = d.y.size
    assert n == sp.shape[0]
    f32 = lambda x: np.asarray(x, dtype=np.float32).astype(np.float64)  # noqa: E731
    np.testing.assert_array_equal(d.y, f32(np.asarray(run.data["rate"])[:n, 0] * D2R))
    np.testing.assert_array_equal(d.u[:, 0], f32(np.asarray(run.data["u"])[:n, 0] / 400.0))
    np.testing.assert_array_equal(d.u[:, 1], f32(sp[:n, 0] * D2R))
    # Pitch goes back to FLU: the simulation's own sign.
    dp = logs.rate_loop(logs.open(path), "pitch")
    np.testing.assert_array_equal(dp.y, f32(np.asarray(run.data["rate"])[:n, 1] * D2R))


def test_rate_setpoint_route_is_the_rate_loop():
    """With c1_kp = 0 and the excitation of rate_setpoint_excitation, the PID sees -rate and the
    plant input equals C2(sp - rate): checked against the PID's own difference equation."""
    sp = stick(500, 1)
    run = fly(sp, sensors={"ideal": True})
    rate = np.asarray(run.data["rate"])[:, 0]
    e = sp[:, 0] - rate
    de = np.concatenate([[0.0], np.diff(e)])
    c2 = 0.55 * e + 0.045 * 0.004 * np.cumsum(e) + 0.01 / 0.004 * de
    np.testing.assert_allclose(np.asarray(run.data["u"])[:, 0], c2, atol=1e-9)
    assert np.max(np.abs(np.asarray(run.data["u"])[:, 0])) < 400  # PID never saturated


def test_step_response_of_a_simulated_flight_is_the_true_closed_loop(flight, tmp_path):
    run, sp, path = flight
    res = logs.step_response(logs.open(path), "roll")
    # Truth: the same aircraft and loop, ideal sensors, a 30 deg/s setpoint step at tick 25 (not
    # at tick 0, where the PID takes no difference and the derivative kick of the step is lost).
    n = res.response.size
    k0 = 25
    step = np.zeros((k0 + n + 50, 3))
    step[k0:, 0] = 30.0
    truth_run = fly(step, sensors={"ideal": True})
    truth = np.asarray(truth_run.data["rate"])[k0 : k0 + n, 0] / 30.0
    err = np.max(np.abs(res.response - truth))
    print(f"simulated flight: max |estimate - true step| = {err:.4f}; rise {res.rise_time}, overshoot {res.overshoot}")
    assert err < 0.04
    tm = ref_metrics(truth, 0.004, 0.02)  # numpy metrics of the true response
    print(f"truth: rise {tm['rise_time']}, overshoot {tm['overshoot']}, final {tm['final_value']}")
    assert res.final_value == pytest.approx(tm["final_value"], abs=0.02)
    assert res.rise_time == pytest.approx(tm["rise_time"], abs=0.004)
    assert res.overshoot == pytest.approx(tm["overshoot"], abs=2.0)
    assert res.n_windows == res.n_windows_total == 59  # 60 s in 2 s windows every 1 s


def test_open_loop_run_is_refused(tmp_path):
    run = quadsim.simulate(0.1, pwm=np.full((25, 4), 1100.0))
    with pytest.raises(qi.errors.InvalidParameterError, match="open-loop"):
        run.to_ulog(tmp_path / "x.ulg")
