"""The main job: the whole thesis workflow on the simulated thesis aircraft, end to end.

``quadid demo`` (and ``qi.demo()``):

1. calibrates the accelerometer (24 static poses, eq 3.1) and the magnetometer (a rotation
   session, eq 3.6-3.14) of the simulated aircraft and compares the recovered error models with
   the ones the simulator applied;
2. balances motors and propellers: vibration strength per motor before and after (THESIS §4);
3. grey box: thrust and drag coefficients from a test-bed sweep, the PWM-to-speed map, the
   moments of inertia from bifilar pendulum runs (eq 5.2-5.4);
4. identifies the roll-rate dynamics from a closed-loop PRBS experiment on the single-axis rig
   (PRBS added at the rate controller's output) with an AIC sweep over na 1..10, nb 1..10,
   nk 1..9, and validates the chosen model on a second experiment (fit %, residual tests);
5. tunes the cascade (angle P, rate PID) on the identified model by a genetic algorithm (ITAE)
   and an LQR on the grey-box hover model with Bryson's rule;
6. flies the identification-phase gains and the tuned gains on the simulated rig and reports
   the improvement;
7. checks the identification spine on the thesis' own published model (ARX10105 inside the
   identification cascade);
8. writes every artefact (calibrations, models, gains, the firmware header, CSV data, a
   summary and ``report.html``, a self-contained HTML report with the figures) into the output
   folder, each file atomically.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path
from typing import Any, Dict, List

import numpy as np

from . import calib, firmware, greybox, tune, vibration
from . import sim as qsim
from .data import IdData
from .errors import QuadidWarning
from .ident import PolyModel, arx_sweep, compare, prbs, prbs_design, resid
from .io import save, write_csv_atomic, write_json_atomic, write_text_atomic

TS = 0.004  # 250 Hz, the flight software's loop rate
STEPS = 8
U_LIMIT = 400.0  # the flight software's rate-PID output limit [us] (the thesis' saturation 400)


class _Progress:
    def __init__(self, enabled: bool) -> None:
        self.enabled, self.k, self.t0 = enabled, 0, time.perf_counter()

    def step(self, what: str) -> None:
        self.k += 1
        if self.enabled:
            print(f"[{self.k}/{STEPS}] {what} ({time.perf_counter() - self.t0:.1f} s)", file=sys.stderr, flush=True)


def _write_csv(path: Path, header: List[str], cols: List[np.ndarray]) -> None:
    write_csv_atomic(path, header, ([f"{float(v):.10g}" for v in row] for row in zip(*cols)))


def _itae(t: np.ndarray, err: np.ndarray) -> float:
    """ITAE = integral of t |e(t)| dt (trapezoid rule) [deg s^2]."""
    # Written out: numpy >= 1.22 is supported, and np.trapezoid only exists from numpy 2.0.
    f = t * np.abs(err)
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))


def _flight_metrics(run: Any, ref: np.ndarray) -> Dict[str, float]:
    """The tuner's cost on a flight: ITAE of the angle loop (C1, deg) plus ITAE of the rate loop
    (C2, deg/s), as the thesis sums them, and step figures of the first 0 -> 20 deg step."""
    t = np.asarray(run.t)
    roll = np.degrees(np.asarray(run.euler)[:, 0])  # euler angles are in rad
    e1 = ref - roll
    e2 = np.asarray(run.rate_sp)[:, 0] - np.asarray(run.rate)[:, 0]
    half = int(round(2.5 / TS))
    step = roll[:half]
    over = float(max(0.0, (step.max() - 20.0) / 20.0 * 100.0))
    lo, hi = np.nonzero(step >= 2.0)[0], np.nonzero(step >= 18.0)[0]
    rise = float(t[hi[0]] - t[lo[0]]) if lo.size and hi.size else float("nan")
    i1, i2 = _itae(t, e1), _itae(t, e2)
    return {"itae": i1 + i2, "itae_c1": i1, "itae_c2": i2, "overshoot_percent": over, "rise_time_s": rise}


def run(out_dir: str = "quadid-demo", seed: int = 2024, progress: bool = True) -> Dict[str, Any]:
    """Runs the demonstration and returns its summary (also written to ``summary.json``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prog = _Progress(progress)
    summary: Dict[str, Any] = {"schema": "quadid/1", "kind": "demo_summary", "seed": seed, "ts": TS}
    params = qsim.thesis_params()
    summary["aircraft"] = params.to_dict(plain=True) if hasattr(params, "to_dict") else {}

    # 1. Calibration -------------------------------------------------------------------------
    acc_ex = qsim.accel_session(24, seed=seed)
    acc_cal = calib.accelerometer(acc_ex.means, g=1.0, model="9")
    truth = np.asarray(acc_ex.truth["acc_params"])  # bx, by, bz, sx, sy, sz, txy, txz, tyz
    T = acc_cal.misalignment
    est = np.r_[acc_cal.offset, acc_cal.scale, T[1, 0], T[2, 0], T[2, 1]]
    mag_ex = qsim.mag_session(seed=seed + 1)
    field_norm = float(mag_ex.truth["field_norm"])
    mag_cal = calib.magnetometer(mag_ex.mag, field_norm=field_norm)
    # The correction is unique up to a rotation; the ellipsoid Q = C'C is not.
    c_true = np.asarray(mag_ex.truth["mag_correction"])
    q_true, q_est = c_true.T @ c_true, mag_cal.matrix.T @ mag_cal.matrix
    summary["calibration"] = {
        "accelerometer": {
            "rmse_before_g": acc_cal.rmse_before,
            "rmse_after_g": acc_cal.rmse_after,
            "estimate": est.tolist(),
            "truth": truth.tolist(),
            "max_abs_error": float(np.max(np.abs(est - truth))),
            "order": ["bx", "by", "bz", "sx", "sy", "sz", "txy", "txz", "tyz"],
        },
        "magnetometer": {
            "offset_uT": mag_cal.offset.tolist(),
            "offset_truth_uT": np.asarray(mag_ex.truth["mag_offset"]).tolist(),
            "offset_error_uT": float(np.linalg.norm(mag_cal.offset - np.asarray(mag_ex.truth["mag_offset"]))),
            "ellipsoid_rel_error": float(np.linalg.norm(q_est - q_true) / np.linalg.norm(q_true)),
            "coverage": mag_cal.coverage,
            "residual_rms": mag_cal.residual_rms,
            "norm_spread_before": mag_cal.norm_spread_before,
            "norm_spread_after": mag_cal.norm_spread_after,
        },
    }
    save(acc_cal, out / "accel_calibration.json")
    save(mag_cal, out / "mag_calibration.json")
    prog.step(
        f"calibrated the accelerometer (RMSE {acc_cal.rmse_before:.4f} g -> {acc_cal.rmse_after:.6f} g) and the magnetometer "
        f"(offset error {summary['calibration']['magnetometer']['offset_error_uT']:.3f} uT)"
    )

    # 2. Balancing ---------------------------------------------------------------------------
    bal = qsim.balancing_runs(seed=seed + 2)
    fs_bal = float(bal.data["fs"]) if "fs" in bal.data else 1000.0
    runs = {m: {c: bal.data[f"{c}/{m}"] for c in ("before", "after")} for m in ("m1", "m2", "m3", "m4")}
    report = vibration.balance_report(runs, fs_bal)
    summary["balancing"] = {
        "table": {m: {c: report.value(m, c) for c in ("before", "after")} for m in ("m1", "m2", "m3", "m4")},
        "total_before": report.value("total", "before"),
        "total_after": report.value("total", "after"),
        "change_percent": report.change_percent(),
    }
    write_json_atomic(out / "balance_report.json", report.to_dict())
    prog.step(
        f"balancing: total vibration strength {summary['balancing']['total_before']:.2f} g -> {summary['balancing']['total_after']:.2f} g"
    )

    # 3. Grey box ----------------------------------------------------------------------------
    stand = qsim.thrust_stand(seed=seed + 3)
    bed = greybox.test_bed(stand.speed, stand.thrust, stand.torque, groups=stand.level)
    pmap = greybox.pwm_speed_map(stand.pwm, stand.speed)
    inertia, inertia_std, inertia_truth = [], [], []
    for k, axis in enumerate(("roll", "pitch", "yaw")):
        bf = qsim.bifilar_run(axis, seed=seed + 4 + k)
        ir = greybox.bifilar_inertia(
            float(bf.truth["mass"]),
            float(bf.truth["b"]),
            float(bf.truth["l_wire"]),
            signal=bf.angle,
            fs=float(bf.data.get("fs", 100.0)),
            sigma_b=0.0005,
            sigma_length=0.001,
            sigma_mass=0.005,
        )
        inertia.append(ir.inertia)
        inertia_std.append(ir.std)
        inertia_truth.append(float(bf.truth["inertia"]))
    mass = float(params.mass) if hasattr(params, "mass") else 1.05
    summary["greybox"] = {
        "kt": bed.kt,
        "kt_std": bed.kt_std,
        "kt_truth": float(stand.truth["kt"]),
        "ktau": bed.ktau,
        "ktau_std": bed.ktau_std,
        "ktau_truth": float(stand.truth["ktau"]),
        "pwm_slope": pmap.slope,
        "pwm_zero": pmap.pwm_zero,
        "inertia": inertia,
        "inertia_std": inertia_std,
        "inertia_truth": inertia_truth,
    }
    write_json_atomic(out / "greybox.json", {"schema": "quadid/1", "kind": "demo_greybox", **summary["greybox"]})
    prog.step(
        f"grey box: kT {bed.kt:.4e} +- {bed.kt_std:.1e} (true {summary['greybox']['kt_truth']:.4e}), "
        f"Ix {inertia[0]:.5f} +- {inertia_std[0]:.5f} kg m^2 (true {inertia_truth[0]:.5f})"
    )

    # 4. Identification ------------------------------------------------------------------------
    e_est = qsim.prbs_experiment("roll", seed=seed + 10)
    e_val = qsim.prbs_experiment("roll", seed=seed + 11)
    est_d = IdData(e_est.y, e_est.u, TS, output_names=["p"], input_names=["u_roll"], units={"p": "deg/s", "u_roll": "us"})
    val_d = IdData(e_val.y, e_val.u, TS, output_names=["p"], input_names=["u_roll"], units={"p": "deg/s", "u_roll": "us"})
    t = time.perf_counter()
    sweep = arx_sweep(est_d, val_d, na=range(1, 11), nb=range(1, 11), nk=range(1, 10), criterion="aic")
    t_sweep = time.perf_counter() - t
    model = sweep.best
    rr = resid(model, val_d, max_lag=25, confidence=0.99)
    poles_true = np.sort(np.abs(np.asarray(e_est.truth["poles_z"])))[::-1]
    poles_est = np.sort(np.abs(model.poles()))[::-1][: poles_true.size]
    summary["identification"] = {
        "experiment_samples": int(est_d.n_samples),
        "sweep_structures": len(sweep.table),
        "sweep_seconds": t_sweep,
        "top": sweep.top(5),
        "best": {"na": model.na, "nb": model.nb, "nk": model.nk, "aic": model.aic},
        "fit_validation": compare(model, val_d),
        "fit_estimation": compare(model, est_d),
        "fit_validation_1step": compare(model, val_d, horizon=1),
        "residuals": {
            "white": rr.white,
            "independent": rr.independent,
            "p_white": rr.p_white,
            "p_independent": rr.p_indep[0],
            "verdict": rr.verdict,
        },
        "dc_gain": model.dc_gain,
        "dc_gain_truth": float(e_est.truth["dc_gain"]),
        "dominant_pole_radii": poles_est.tolist(),
        "dominant_pole_radii_truth": poles_true.tolist(),
    }
    save(model, out / "model.json")
    write_json_atomic(out / "sweep.json", sweep.to_dict())
    for name, ex in (("identification_estimation", e_est), ("identification_validation", e_val)):
        _write_csv(
            out / f"{name}.csv",
            ["t", "u_us", "p_deg_s", "p_true_deg_s", "angle_deg"],
            [np.asarray(ex.t), np.asarray(ex.u), np.asarray(ex.y), np.asarray(ex.rate_true), np.asarray(ex.angle_true)],
        )
    prog.step(
        f"identified ARX({model.na},{model.nb},{model.nk}) by AIC over {len(sweep.table)} structures in {t_sweep * 1e3:.0f} ms: "
        f"validation fit {summary['identification']['fit_validation']:.2f} %"
    )

    # 5. Control design ----------------------------------------------------------------------
    id_gains = dict(zip(("c1_kp", "c2_kp", "c2_ki", "c2_kd"), qsim.THESIS_AXIS_GAINS[0]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QuadidWarning)
        tuned = tune.pid_cascade(
            model, population=25, generations=20, seed=seed, amplitude=20.0, period=5.0, t_end=10.0, u_limit=U_LIMIT
        )
        base = tune.simulate_cascade(model, id_gains, t_end=10.0, amplitude=20.0, period=5.0, u_limit=U_LIMIT)
    save(tuned, out / "tuned_gains.json")
    # LQR on the grey-box hover model of the roll axis, x = (phi [rad], p [rad/s]), u = U2 [N m].
    h = np.sqrt(2.0) / 2.0 * float(params.arm) * bed.kt
    w_hover2 = mass * 9.81 / (4.0 * bed.kt)
    w_max = pmap.slope * (2000.0 - pmap.pwm_zero) if pmap.slope > 0 else float("nan")
    u2_max = 2.0 * h * max(w_max**2 - w_hover2, 0.0)
    Q, R = tune.bryson([0.35, 1.55], [u2_max])
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0 / inertia[0]]])
    lqr_res = tune.lqr(A, B, Q, R, ts=TS)
    save(lqr_res, out / "lqr_roll.json")
    summary["control"] = {
        "ga": {
            "gains": tuned.gains,
            "cost_itae": tuned.cost,
            "seed": seed,
            "termination": str(tuned.termination),
            "baseline_gains": id_gains,
            "baseline_cost_itae": float(base.metrics["itae"]),
        },
        "lqr": {
            "Q": np.diag(Q).tolist(),
            "R": float(R[0, 0]),
            "u2_max_Nm": u2_max,
            "K": np.asarray(lqr_res.K).ravel().tolist(),
            "poles": [complex(p).__abs__() for p in np.asarray(lqr_res.poles).ravel()],
        },
    }
    firmware.export_header(
        out / "quadid_params.h",
        ts=TS,
        gains=tuned.gains,
        complementary_beta=0.973,
        accel=acc_cal,
        mag=mag_cal,
        aircraft={"kt": bed.kt, "ktau": bed.ktau, "arm": float(params.arm)},
    )
    prog.step(
        f"tuned the cascade by GA: ITAE on the model {summary['control']['ga']['baseline_cost_itae']:.1f} -> {tuned.cost:.1f}; "
        f"LQR by Bryson's rule K = {np.round(np.asarray(lqr_res.K).ravel(), 3).tolist()}"
    )

    # 6. Fly the gains on the simulated rig ---------------------------------------------------
    n = int(round(10.0 / TS))
    tt = np.arange(n) * TS
    ref = np.zeros((n, 3))
    ref[:, 0] = np.where((tt % 5.0) < 2.5, 20.0, -20.0)
    others = [list(g) for g in qsim.THESIS_AXIS_GAINS[1:]]
    tg = tuned.gains
    flights = {}
    for name, g in (
        ("identification_gains", [id_gains[k] for k in ("c1_kp", "c2_kp", "c2_ki", "c2_kd")]),
        ("tuned_gains", [tg["c1_kp"], tg["c2_kp"], tg["c2_ki"], tg["c2_kd"]]),
    ):
        flights[name] = qsim.simulate(10.0, mount="single_axis", axis="roll", reference=ref, gains=[g] + others, seed=seed + 20)
    fm = {k: _flight_metrics(v, ref[:, 0]) for k, v in flights.items()}
    improvement = 100.0 * (fm["identification_gains"]["itae"] - fm["tuned_gains"]["itae"]) / fm["identification_gains"]["itae"]
    summary["flight"] = {
        "reference": "square +-20 deg, period 5 s, 10 s on the single-axis rig",
        **fm,
        "itae_improvement_percent": improvement,
    }
    _write_csv(
        out / "flights.csv",
        ["t", "roll_ref_deg", "roll_id_gains_deg", "roll_tuned_gains_deg"],
        [
            tt,
            ref[:, 0],
            np.degrees(np.asarray(flights["identification_gains"].euler)[:, 0]),
            np.degrees(np.asarray(flights["tuned_gains"].euler)[:, 0]),
        ],
    )
    prog.step(
        f"flew both gain sets on the simulated rig: cost {fm['identification_gains']['itae']:.1f} -> {fm['tuned_gains']['itae']:.1f} "
        f"({improvement:+.1f} %)"
    )

    # 7. The thesis' own model ------------------------------------------------------------------
    a_true, b_true = qsim.thesis_arx10105()
    design = prbs_design(tau_min=0.016, tau_max=10.0, ts=TS, ratio=4.0)
    m_samples = design.length * design.clock
    rig_runs = {}
    for name, state, s in (("estimation", 1, seed), ("validation", 0x2AB, seed + 1)):
        exc = prbs(design.nbits, n_samples=m_samples, clock=design.clock, amplitude=20.0, state=state)
        rig_runs[name] = qsim.rig(
            a_true, b_true, TS, np.zeros(m_samples), exc, gains=qsim.THESIS_ID_GAINS, process_noise=0.02, sensor_noise=0.5, seed=s
        )
    r_est = IdData(rig_runs["estimation"].rate_measured, rig_runs["estimation"].u, TS)
    r_val = IdData(rig_runs["validation"].rate_measured, rig_runs["validation"].u, TS)
    rig_sweep = arx_sweep(r_est, r_val, na=range(1, 11), nb=range(1, 11), nk=range(1, 10))
    rb = rig_sweep.best
    truth_model = PolyModel(a_true, b_true, TS, na=10, nb=[10], nk=[5])
    summary["thesis_model_check"] = {
        "model": "ARX10105 (THESIS Table 5.16) in the identification cascade (C1 Kp 5; C2 1.3, 0.01, 0.025)",
        "prbs": dict(design),
        "best": [rb.na, rb.nb, rb.nk],
        "fit_validation": compare(rb, r_val),
        "fit_validation_true_model": compare(truth_model, r_val),
        "dc_gain": rb.dc_gain,
        "dc_gain_truth": truth_model.dc_gain,
    }
    save(rb, out / "thesis_rig_model.json")
    prog.step(f"thesis model check: the AIC sweep on the ARX10105 rig picks ARX({rb.na},{rb.nb},{rb.nk})")

    # 8. Report and summary ---------------------------------------------------------------------
    from .report import Section
    from .report import report as write_report

    write_report(
        Section(acc_cal, title="1. Accelerometer calibration (24 poses, eq 3.1)", data=np.asarray(acc_ex.means)),
        Section(mag_cal, title="1. Magnetometer calibration (eq 3.6-3.14)", data=np.asarray(mag_ex.mag)),
        ("2. Balancing: vibration strength per motor", report),
        ("3. Grey box: test bed", bed),
        ("4. Identification data (estimation)", est_d),
        ("4. ARX sweep", sweep),
        Section(model, title="4. Chosen model on the validation data", data=val_d),
        ("4. Residual analysis on the validation data", rr),
        ("5. GA tuning of the cascade on the identified model", tuned),
        ("5. LQR by Bryson's rule on the grey-box hover model", lqr_res),
        ("7. Thesis model check: the identification rig around ARX10105", rig_runs["validation"]),
        path=out / "report.html",
        title="quadid demo: the thesis workflow on the simulated thesis aircraft",
        settings={"ts [s]": TS, "u_limit [us]": U_LIMIT, "sweep grid": "na 1..10, nb 1..10, nk 1..9, AIC"},
        seeds={"demo seed": seed},
    )
    # 8. Summary -----------------------------------------------------------------------------
    summary["artefacts"] = sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) + ["summary.json", "summary.txt"]
    summary["artefacts"] = sorted(set(summary["artefacts"]))
    text = format_summary(summary, sweep, report)
    summary["seconds"] = time.perf_counter() - prog.t0
    write_json_atomic(out / "summary.json", summary)
    write_text_atomic(out / "summary.txt", text + "\n")
    prog.step(f"wrote {len(summary['artefacts'])} artefacts to {out}")
    summary["text"] = text
    return summary


def format_summary(s: Dict[str, Any], sweep: Any, report: Any) -> str:
    c, g, i = s["calibration"], s["greybox"], s["identification"]
    ctl, fl, th = s["control"], s["flight"], s["thesis_model_check"]
    lines = [
        "quadid demo: the thesis workflow on the simulated thesis aircraft",
        "",
        "1. Calibration",
        f"   accelerometer (24 poses, 9 parameters): RMSE of |a| - g {c['accelerometer']['rmse_before_g']:.5f} g -> "
        f"{c['accelerometer']['rmse_after_g']:.6f} g; largest parameter error {c['accelerometer']['max_abs_error']:.2e}",
        f"   magnetometer: offset {np.round(c['magnetometer']['offset_uT'], 2).tolist()} uT (true "
        f"{np.round(c['magnetometer']['offset_truth_uT'], 2).tolist()}), ellipsoid error {100 * c['magnetometer']['ellipsoid_rel_error']:.2f} %, "
        f"coverage {c['magnetometer']['coverage']:.2f}",
        "",
        "2. Balancing (vibration strength, g)",
    ]
    lines += ["   " + line for line in report.summary().splitlines()]
    lines += [
        "",
        "3. Grey box",
        f"   kT   {g['kt']:.4e} +- {g['kt_std']:.1e} N/(rad/s)^2 (true {g['kt_truth']:.4e})",
        f"   ktau {g['ktau']:.4e} +- {g['ktau_std']:.1e} N m/(rad/s)^2 (true {g['ktau_truth']:.4e})",
        "   I    "
        + ", ".join(f"{v:.5f} +- {sd:.5f}" for v, sd in zip(g["inertia"], g["inertia_std"]))
        + " kg m^2 (true "
        + ", ".join(f"{v:.5f}" for v in g["inertia_truth"])
        + ")",
        "",
        "4. Identification (roll rate, closed-loop PRBS on the single-axis rig)",
    ]
    lines += ["   " + line for line in sweep.summary(5).splitlines()]
    lines += [
        f"   chosen by AIC: ARX({i['best']['na']},{i['best']['nb']},{i['best']['nk']}); validation fit {i['fit_validation']:.2f} % "
        f"(1-step {i['fit_validation_1step']:.2f} %), estimation fit {i['fit_estimation']:.2f} %",
        f"   dc gain {i['dc_gain']:.3f} (deg/s)/us vs linearised truth {i['dc_gain_truth']:.3f}; dominant poles "
        f"{np.round(i['dominant_pole_radii'], 4).tolist()} vs {np.round(i['dominant_pole_radii_truth'], 4).tolist()}",
        f"   residuals: {i['residuals']['verdict']}",
        "",
        "5. Control design on the identified model",
        f"   GA (population 25, 20 generations, seed {ctl['ga']['seed']}): C1 Kp {ctl['ga']['gains']['c1_kp']:.3f}, "
        f"C2 (Kp, Ki, Kd) = ({ctl['ga']['gains']['c2_kp']:.3f}, {ctl['ga']['gains']['c2_ki']:.4f}, {ctl['ga']['gains']['c2_kd']:.4f}); "
        f"ITAE {ctl['ga']['baseline_cost_itae']:.1f} (identification gains) -> {ctl['ga']['cost_itae']:.1f}",
        f"   LQR, Bryson's rule (0.35 rad, 1.55 rad/s, U2 max {ctl['lqr']['u2_max_Nm']:.3f} N m): K = "
        f"{np.round(ctl['lqr']['K'], 4).tolist()}, closed-loop pole radii {np.round(ctl['lqr']['poles'], 4).tolist()}",
        "",
        "6. Flight on the simulated rig (square +-20 deg)",
        "   cost = ITAE(C1, angle) + ITAE(C2, rate), the tuner's cost, measured on the 6-DOF flight",
    ]
    for name in ("identification_gains", "tuned_gains"):
        f = fl[name]
        lines.append(
            f"   {name.replace('_', ' '):<21} cost {f['itae']:7.1f} (C1 {f['itae_c1']:.1f} + C2 {f['itae_c2']:.1f}), "
            f"overshoot {f['overshoot_percent']:.1f} %, rise {f['rise_time_s']:.3f} s"
        )
    lines += [
        f"   improvement {fl['itae_improvement_percent']:+.1f} % (the model predicted {ctl['ga']['baseline_cost_itae']:.1f} -> {ctl['ga']['cost_itae']:.1f})",
        "",
        "7. Thesis model check (ARX10105 in the identification cascade)",
        f"   AIC picks ARX({th['best'][0]},{th['best'][1]},{th['best'][2]}); validation fit {th['fit_validation']:.2f} % "
        f"(true model {th['fit_validation_true_model']:.2f} %); dc gain {th['dc_gain']:.3f} vs {th['dc_gain_truth']:.3f}",
    ]
    return "\n".join(lines)
