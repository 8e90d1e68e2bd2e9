"""The hostile-input matrix over every public callable of quadid.tune, quadid.sim (rig,
thesis_arx10105), quadid.greybox and quadid.firmware, with the specific reports as extra cases."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

import quadid as qi
from hostile import Entry, Path_, assert_clean
from quadid import firmware, greybox, tune
from quadid.sim import rig, thesis_arx10105

TS = 0.004
A, B = thesis_arx10105()
PLANT = (A, B, TS)
GAINS = {"c1_kp": 2.82, "c2_kp": 0.523, "c2_ki": 0.0289, "c2_kd": 0.0254}
SF_GAINS = {"k1": 6.72, "k2": 1.44}
# The tuning runs of the matrix are small (a few hundred loop runs of 125 samples each).
GA_SMALL = dict(population=4, generations=1, t_end=0.5)

# One bad ts per way a plant tuple can carry it.
BAD_TUPLE_TS = [(A, B, math.nan), (A, B, -1.0), (A, B, 0.0), (A, B, "x"), (A, B, None), (A, B, math.inf)]
BAD_D_CUTOFF = [-1.0, 0.0, math.nan, 1e300, 200.0]  # 200 Hz is above Nyquist at 250 Hz sampling


def _plant_extra(key: str = "arg0"):
    return [(key, p) for p in BAD_TUPLE_TS]


def _polymodel():
    rng = np.random.default_rng(5)
    u = rng.standard_normal(600)
    y = np.zeros(600)
    for k in range(2, 600):
        y[k] = 0.7 * y[k - 1] + 0.5 * u[k - 1] + 0.01 * rng.standard_normal()
    return qi.arx(qi.IdData(y, u, TS), 1, 1, 1)


def _tune_entries():
    n = 200
    r = np.where(np.arange(n) * TS % 0.4 < 0.2, 1.0, -1.0)
    sim = tune.simulate_cascade(PLANT, GAINS, 0.5)
    res = tune.pid_cascade(PLANT, **GA_SMALL, seed=1)
    lq = tune.lqr(*tune.hover_axis(0.01)[:2], np.diag([8.16, 0.416]), np.array([[0.0025]]), ts=TS)
    step = np.zeros(n)
    step[10:] = 1.0
    y = 1.0 - np.exp(-np.arange(n) * TS / 0.05)
    y[:10] = 0.0
    return [
        Entry("plant_polynomials", tune.plant_polynomials, (PLANT,), {"ts": TS}, extra=_plant_extra()),
        Entry(
            "plant_polynomials(control.tf)",
            tune.plant_polynomials,
            (control.tf([7.685, -189.6], [1.0, 19.91, 75.0]),),
            {"ts": TS},
        ),
        Entry("plant_polynomials(PolyModel)", tune.plant_polynomials, (_polymodel(),), {"input": 0}),
        Entry("discrete_gains", tune.discrete_gains, (GAINS, TS)),
        Entry("make_reference", tune.make_reference, ("square", 0.5, TS), {"amplitude": 1.0, "period": 0.2, "t_step": 0.1}),
        Entry(
            "simulate_cascade",
            tune.simulate_cascade,
            (PLANT, GAINS, 0.5),
            {"amplitude": 1.0, "period": 0.2, "sign": -1.0, "d_cutoff_hz": 30.0, "u_limit": 100.0},
            extra=_plant_extra() + [("d_cutoff_hz", v) for v in BAD_D_CUTOFF] + [("arg2", 1e12), ("u_limit", -1.0)],
        ),
        Entry(
            "simulate_cascade(state feedback)",
            tune.simulate_cascade,
            (PLANT, SF_GAINS, 0.5),
            {"reference": r, "disturbance": np.zeros(n)},
        ),
        Entry(
            "closed_loop_poles",
            tune.closed_loop_poles,
            (PLANT, GAINS),
            {"sign": -1.0, "d_cutoff_hz": 30.0},
            extra=_plant_extra() + [("d_cutoff_hz", v) for v in BAD_D_CUTOFF],
        ),
        Entry("loop_metrics", tune.loop_metrics, (r, TS), extra=[("arg0", np.full(n, 1e200)), ("arg1", 1e300)]),
        Entry(
            "step_metrics", tune.step_metrics, (step, y, TS), {"band": 0.02}, extra=[("arg1", np.full(n, 1e300)), ("arg2", 1e300)]
        ),
        Entry(
            "loop_transfer_functions",
            tune.loop_transfer_functions,
            (PLANT, GAINS),
            {"sign": -1.0, "d_cutoff_hz": 30.0},
            extra=_plant_extra() + [("d_cutoff_hz", v) for v in BAD_D_CUTOFF] + [("sign", math.nan)],
        ),
        Entry(
            "margins",
            tune.margins,
            (PLANT, GAINS),
            {"sign": -1.0, "d_cutoff_hz": 30.0},
            # A phase margin may be missing (None) but never NaN; gain crossover likewise.
            extra=_plant_extra() + [("d_cutoff_hz", v) for v in BAD_D_CUTOFF] + [("sign", math.nan), ("sign", 0.5)],
        ),
        Entry(
            "pid_cascade",
            tune.pid_cascade,
            (PLANT,),
            {**GA_SMALL, "seed": 1, "amplitude": 1.0, "period": 0.2, "sign": -1.0, "d_cutoff_hz": 30.0, "u_limit": 100.0},
            extra=_plant_extra()
            + [("d_cutoff_hz", v) for v in BAD_D_CUTOFF]
            + [("bounds", [(10.0, 0.1), (0.01, 3.0), (0.0, 1.0), (0.0, 0.1)])]
            + [("bounds", [(-1e300, 1e300)] * 4), ("bounds", [(math.nan, 1.0)] * 4)]
            + [("population", 10**7), ("generations", 10**7), ("t_end", 1e7)],
        ),
        Entry(
            "state_feedback",
            tune.state_feedback,
            (PLANT,),
            {**GA_SMALL, "seed": 1, "sign": -1.0, "u_limit": 100.0},
            extra=[("bounds", [(20.0, 0.0), (0.0, 5.0)]), ("population", 10**7)],
        ),
        Entry(
            "ga_minimize",
            tune.ga_minimize,
            (lambda x: float(np.sum((x - 0.3) ** 2)), [(0.0, 1.0), (0.0, 1.0)]),
            {"population": 6, "generations": 2, "seed": 3},
            skip={"arg0": "a callback"},
            extra=[("arg1", [(1.0, 0.0)]), ("arg1", [(-1e300, 1e300)]), ("population", 10**9), ("generations", 10**9)],
        ),
        Entry("lqr", tune.lqr, (*tune.hover_axis(0.01)[:2], np.diag([8.16, 0.416]), np.array([[0.0025]])), {"ts": TS}),
        Entry(
            "bryson", tune.bryson, ([0.35, 1.55], [20.0]), {"rho": 1.0}, extra=[("arg0", [1e-300, 1e-300]), ("arg1", [1e-300])]
        ),
        Entry("controllable_canonical", tune.controllable_canonical, ([7.685, -189.6], [1.0, 19.91, 75.0])),
        Entry("hover_axis", tune.hover_axis, (0.01,)),
        Entry("hover_state_space", tune.hover_state_space, (0.01, 0.01, 0.02)),
        Entry("TuneResult.from_dict", tune.TuneResult.from_dict, (res.to_dict(),)),
        Entry("TuneResult.summary", lambda: res.summary()),
        Entry("LqrResult.from_dict", tune.LqrResult.from_dict, (lq.to_dict(),)),
        Entry("CascadeResponse.from_dict", tune.CascadeResponse.from_dict, (sim.to_dict(),)),
        Entry("CascadeResponse.summary", lambda: sim.summary()),
    ]


def _sim_entries():
    n = 300
    ref = np.where(np.arange(n) * TS % 0.4 < 0.2, 10.0, -10.0)
    exc = qi.prbs(6, n_samples=n, clock=4, amplitude=5.0)
    return [
        Entry("thesis_arx10105", thesis_arx10105),
        Entry(
            "rig",
            rig,
            (A, B, TS, ref, exc),
            {"sign": -1.0, "u_limit": 100.0, "process_noise": 0.01, "sensor_noise": 0.01, "seed": 2},
            extra=[
                ("u_limit", -1.0),
                ("gains", {"c1_kp": math.nan, "c2_kp": 1.0, "c2_ki": 0.0, "c2_kd": 0.0}),
                ("gains", {"c1_kp": 1.0}),
            ],
        ),
        Entry("rig(gains)", rig, (A, B, TS, ref, exc), {"gains": dict(qi.sim.THESIS_ID_GAINS)}),
    ]


def _greybox_entries():
    rng = np.random.default_rng(0)
    w = np.linspace(200.0, 900.0, 30)
    thrust = 1.2e-5 * w**2 + rng.normal(0, 1e-3, w.size)
    torque = 2.0e-7 * w**2 + rng.normal(0, 1e-5, w.size)
    pwm = np.linspace(1000.0, 2000.0, 21)
    speed = np.clip(0.9 * (pwm - 1100.0), 0.0, 800.0)
    t = np.arange(400) * 0.002
    step = np.where(t >= 0.1, 1000.0 * (1.0 - np.exp(-(t - 0.1) / 0.05)), 0.0) + 200.0
    fs = 100.0
    tt = np.arange(2000) / fs
    osc = np.exp(-0.02 * tt) * np.sin(2 * np.pi * tt / 1.3)
    pmap = greybox.pwm_speed_map(pwm, speed)
    hm = greybox.hover_model(1.2, [0.01, 0.012, 0.02])
    big = [("arg0", np.full(30, 1e300)), ("arg1", np.full(30, 1e300))]
    return [
        # rel_std is inf for a zero coefficient (documented: the relative error of 0 is unbounded).
        Entry("fit_through_origin", greybox.fit_through_origin, (w**2, thrust), nan_ok=("rel_std",), extra=big),
        Entry(
            "test_bed",
            greybox.test_bed,
            (w, thrust, torque),
            {"groups": np.repeat(np.arange(10.0), 3)},
            # ktau, ktau_std are NaN without a torque channel; rel_std as above (documented).
            nan_ok=("ktau", "ktau_std", "kt_fit.rel_std", "ktau_fit.rel_std"),
            extra=big,
        ),
        Entry("pwm_speed_map", greybox.pwm_speed_map, (pwm, speed), {"min_speed": 1.0, "saturation": 790.0}),
        Entry("PwmMap.__call__", pmap, (pwm,)),
        Entry("motor_time_constant", greybox.motor_time_constant, (t, step), {"t_step": 0.1, "tail": 0.2}),
        Entry("estimate_period", greybox.estimate_period, (osc, fs)),
        Entry(
            "bifilar_inertia(periods)",
            greybox.bifilar_inertia,
            (1.2, 0.2, 1.0, [1.3, 1.31, 1.29]),
            {"g": 9.81, "sigma_mass": 0.001, "sigma_b": 0.001, "sigma_length": 0.001, "sigma_period": 0.01, "sigma_g": 0.01},
            extra=[("arg0", 1e300), ("arg1", 1e300), ("arg3", [1e300, 1e300])],
        ),
        Entry("bifilar_inertia(signal)", greybox.bifilar_inertia, (1.2, 0.2, 1.0), {"signal": osc, "fs": fs}),
        Entry(
            "pendulum_check",
            greybox.pendulum_check,
            (0.42, [1.3, 1.31, 1.29]),
            {"sigma_length": 0.001, "sigma_period": 0.01, "g_ref": 9.81},
            # deviation is inf when every uncertainty is zero (documented: no spread to compare with).
            nan_ok=("deviation",),
            extra=[("arg0", 1e300), ("arg1", [1e-300, 1e-300])],
        ),
        Entry(
            "hover_model",
            greybox.hover_model,
            (1.2, [0.01, 0.012, 0.02]),
            {"g": 9.81, "mass_std": 0.01, "inertia_std": [0.001, 0.001, 0.001]},
            extra=[("arg0", 1e-300), ("arg1", [1e-300, 1e-300, 1e-300])],
        ),
        Entry("HoverModel.axis", hm.axis, ("roll",)),
    ]


def _firmware_entries(tmp):
    kw = {
        "ts": TS,
        "gains": dict(GAINS),
        "axis": "ROLL",
        "complementary_beta": 0.98,
        "d_cutoff_hz": 30.0,
        "u_limit": 100.0,
        "aircraft": {"kt": 1.2e-5, "ktau": 2e-7, "arm": 0.2},
    }
    return [
        Entry("header_text", firmware.header_text, (), dict(kw), extra=[("d_cutoff_hz", v) for v in BAD_D_CUTOFF]),
        Entry("export_header", firmware.export_header, (Path_(f"{tmp}/quadid_params.h"),), dict(kw)),
    ]


def test_fuzz_tune(tmp_path):
    n = assert_clean(_tune_entries(), str(tmp_path), min_cases=900)
    print(f"tune: {n} hostile cases")


def test_fuzz_sim_rig(tmp_path):
    n = assert_clean(_sim_entries(), str(tmp_path), min_cases=60)
    print(f"sim: {n} hostile cases")


def test_fuzz_greybox(tmp_path):
    n = assert_clean(_greybox_entries(), str(tmp_path), min_cases=300)
    print(f"greybox: {n} hostile cases")


def test_fuzz_firmware(tmp_path):
    import os
    import stat

    n = assert_clean(_firmware_entries(tmp_path), str(tmp_path), min_cases=60)
    print(f"firmware: {n} hostile cases")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.parametrize("d_cutoff", BAD_D_CUTOFF)
def test_d_cutoff_is_refused_alike_everywhere(d_cutoff):
    """One validator for d_cutoff_hz: every function that takes it refuses the same values with
    the same class and names the argument."""
    calls = [
        lambda: tune.simulate_cascade(PLANT, GAINS, 0.2, d_cutoff_hz=d_cutoff),
        lambda: tune.closed_loop_poles(PLANT, GAINS, d_cutoff_hz=d_cutoff),
        lambda: tune.loop_transfer_functions(PLANT, GAINS, d_cutoff_hz=d_cutoff),
        lambda: tune.margins(PLANT, GAINS, d_cutoff_hz=d_cutoff),
        lambda: tune.pid_cascade(PLANT, d_cutoff_hz=d_cutoff, **GA_SMALL),
        lambda: firmware.header_text(ts=TS, gains=GAINS, d_cutoff_hz=d_cutoff),
    ]
    for call in calls:
        with pytest.raises(qi.InvalidParameterError, match="d_cutoff_hz"):
            call()
