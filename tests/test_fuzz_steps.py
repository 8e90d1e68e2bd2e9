"""The hostile-input matrix over qi.logs.step_response, its result object, the simulator's ULog
export and the ``quadid steps`` command."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

import quadid as qi
from hostile import Entry, Path_, assert_clean
from quadid import logs, quadsim


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzsteps")
    n = 1500
    rng = np.random.default_rng(5)
    r = np.repeat(rng.uniform(-1, 1, n // 50), 50)
    y = lfilter([0, 0, 0.13], [1, -1.55, 0.68], r)
    t = 1_000_000 + 4000 * np.arange(n, dtype=np.uint64)
    z = np.zeros(n)
    topics = {
        "vehicle_rates_setpoint": {"roll": r, "pitch": z, "yaw": z},
        "vehicle_angular_velocity": {"xyz": np.column_stack([y, z, z])},
        "vehicle_torque_setpoint": {"xyz": np.column_stack([r, z, z])},
    }
    path = d / "f.ulg"
    qi.logs.write_ulog(path, topics, {k: t for k in topics})
    data = qi.IdData(y, np.column_stack([0.5 * r, r]), 0.004)
    return str(path), data, d


def test_fuzz_matrix_over_step_response(flight, tmp_path):
    path, data, d = flight
    log = logs.open(path)
    res = logs.step_response(log, "roll", window=1.0, response=0.3)
    doc = res.to_dict()
    run = quadsim.simulate(0.4, mount="ball_joint", gains=[0.0, 0.55, 0.045, 0.01], sensors={"ideal": True})
    sp = np.zeros((100, 3))
    sp[20:, 0] = 30.0
    out = str(tmp_path / "sim.ulg")
    entries = [
        Entry(
            "step_response log",
            logs.step_response,
            (log, "roll"),
            {
                "window": 1.0,
                "overlap": 0.5,
                "taper": 1.0,
                "response": 0.3,
                "reg": 1e-3,
                "min_activity": 0.05,
                "settle_band": 0.02,
            },
            extra=[("window", 1e-3), ("response", 5.0), ("overlap", 0.999999), ("window", 1e6), ("arg1", "yaw"), ("rate", 1e-3)],
        ),
        Entry(
            "step_response data",
            logs.step_response,
            (data,),
            {"window": 0.8, "response": 0.2, "reg": 1e-2, "min_activity": 0.0},
            extra=[
                ("arg0", qi.IdData(np.zeros(400), np.zeros((400, 2)), 0.004)),
                ("arg0", qi.IdData(data.y[:50], data.u[:50], 0.004)),
            ],
        ),
        Entry("StepResponse.from_dict", logs.StepResponse.from_dict, (doc,), extra=[("arg0", {**doc, "response": [1.0]})]),
        Entry("StepResponse.summary", res.summary),
        Entry("StepResponse.to_dict", res.to_dict),
        Entry("StepResponse.metrics", res.metrics),
        Entry("save", qi.save, (res, Path_(str(tmp_path / "s.json")))),
        Entry("steps_main", logs.steps_main, (["--json", path],)),
        Entry(
            "steps_main file",
            logs.steps_main,
            ([path, "--axis", "roll"],),
            extra=[("arg0", [str(d)]), ("arg0", [path, "--window", "nan"])],
        ),
        Entry(
            "rate_setpoint_excitation",
            quadsim.rate_setpoint_excitation,
            (sp,),
            {"gains": [0.0, 0.55, 0.045, 0.01], "ts": 0.004},
        ),
        Entry(
            "quadsim.write_ulog",
            quadsim.write_ulog,
            (run, Path_(out)),
            {"rate_setpoint": sp, "torque_scale": 400.0, "control_ts": 0.004},
            extra=[("rate_setpoint", np.zeros((99, 3))), ("arg0", quadsim.simulate(0.1, pwm=np.full((25, 4), 1100.0)))],
        ),
        Entry("SimRun.to_ulog", run.to_ulog, (Path_(str(tmp_path / "sim2.ulg")),)),
    ]
    n = assert_clean(entries, str(tmp_path), min_cases=300)
    print(f"step-response fuzz matrix: {n} cases, 0 failures")
