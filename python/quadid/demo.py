"""The main job: identify the roll-rate dynamics of the thesis rig from closed-loop PRBS data.

``quadid demo`` simulates the single-axis identification rig of THESIS §7 with the published
ARX10105 rate model as the plant, the identification-phase cascade gains, a PRBS designed by
eq 4.14 added at the plant input, process and gyro noise; records an estimation and a
validation experiment; sweeps na 1..10, nb 1..10, nk 1..9 by AIC; validates the chosen model
(fit %, residual tests) and compares it with the truth. Every artefact goes into the output
folder.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path
from typing import Any, Dict, List

import numpy as np

from .data import IdData
from .ident import arx, arx_sweep, compare, prbs, prbs_design, resid, PolyModel
from .io import save, write_json_atomic
from .sim import THESIS_ID_GAINS, rig, thesis_arx10105

TS = 0.004  # 250 Hz, the flight software's loop rate


class _Progress:
    def __init__(self, enabled: bool, total: int) -> None:
        self.enabled, self.total, self.k, self.t0 = enabled, total, 0, time.perf_counter()

    def step(self, what: str) -> None:
        self.k += 1
        if self.enabled:
            print(f"[{self.k}/{self.total}] {what} ({time.perf_counter() - self.t0:.1f} s)", file=sys.stderr, flush=True)


def _write_csv(path: Path, header: List[str], cols: List[np.ndarray]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in zip(*cols):
            w.writerow([f"{v:.10g}" for v in row])
    tmp.replace(path)


def run(out_dir: str = "quadid-demo", seed: int = 2024, progress: bool = True) -> Dict[str, Any]:
    """Runs the demonstration and returns its summary (also written to ``summary.json``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prog = _Progress(progress, 6)
    a_true, b_true = thesis_arx10105()

    # PRBS by eq 4.14: tau_min 0.016 s gives the thesis' clock period of about 0.03 s,
    # tau_max 10 s (0.1 rad/s) the period; amplitude 20 as in the thesis.
    design = prbs_design(tau_min=0.016, tau_max=10.0, ts=TS, ratio=4.0)
    n = design.length * design.clock
    runs = {}
    for name, state, s in (("estimation", 1, seed), ("validation", 0x2AB, seed + 1)):
        exc = prbs(design.nbits, n_samples=n, clock=design.clock, amplitude=20.0, state=state)
        runs[name] = rig(a_true, b_true, TS, np.zeros(n), exc, gains=THESIS_ID_GAINS, process_noise=0.02, sensor_noise=0.5, seed=s)
    prog.step(f"simulated two closed-loop PRBS experiments of {n} samples ({n * TS:.1f} s each)")

    est = IdData(runs["estimation"].rate_measured, runs["estimation"].u, TS, output_names=["p"], input_names=["u_roll"], units={"p": "deg/s"})
    val = IdData(runs["validation"].rate_measured, runs["validation"].u, TS, output_names=["p"], input_names=["u_roll"], units={"p": "deg/s"})

    t = time.perf_counter()
    sweep = arx_sweep(est, val, na=range(1, 11), nb=range(1, 11), nk=range(1, 10), criterion="aic")
    t_sweep = time.perf_counter() - t
    prog.step(f"AIC sweep of {len(sweep.table)} ARX structures in {t_sweep * 1e3:.1f} ms")

    best = sweep.best
    fit_val = compare(best, val)
    fit_est = compare(best, est)
    fit_val_1 = compare(best, val, horizon=1)
    rr = resid(best, val, max_lag=25, confidence=0.99)
    prog.step(f"validated {best.method.upper()}({best.na},{best.nb},{best.nk}): fit {fit_val:.2f} % on validation")

    truth = PolyModel(a_true, b_true, TS, na=10, nb=[10], nk=[5])
    fit_truth = compare(truth, val)
    m10105 = arx(est, 10, 10, 5)
    err = np.abs(m10105.params - truth.params)
    within = int(np.sum(err <= 3.0 * m10105.std))
    prog.step("refitted the thesis structure ARX(10,10,5) for comparison with the truth")

    save(best, out / "model.json")
    save(m10105, out / "model_arx10105.json")
    write_json_atomic(out / "sweep.json", sweep.to_dict())
    for name, r in runs.items():
        _write_csv(out / f"{name}.csv", ["t", "reference", "angle", "rate", "rate_measured", "u"],
                   [np.arange(n) * TS, r.reference, r.angle, r.rate, r.rate_measured, r.u])
    prog.step(f"wrote artefacts to {out}")

    summary = {
        "schema": "quadid/1",
        "kind": "demo_summary",
        "seed": seed,
        "ts": TS,
        "prbs": dict(design),
        "samples_per_experiment": n,
        "loop_gains": THESIS_ID_GAINS,
        "loop_sign": runs["estimation"].sign,
        "sweep": {"structures": len(sweep.table), "seconds": t_sweep, "top": sweep.top(5)},
        "best": {"na": best.na, "nb": best.nb, "nk": best.nk, "aic": best.aic, "fit_validation": fit_val,
                 "fit_estimation": fit_est, "fit_validation_1step": fit_val_1, "stable": best.is_stable,
                 "dc_gain": best.dc_gain},
        "residuals": {"white": rr.white, "independent": rr.independent, "p_white": rr.p_white,
                      "p_independent": rr.p_indep[0], "verdict": rr.verdict},
        "truth": {"model": "ARX10105 (THESIS Table 5.16)", "fit_validation": fit_truth, "dc_gain": truth.dc_gain,
                  "arx10105_refit_params_within_3_std": f"{within}/{err.size}",
                  "arx10105_refit_max_abs_error": float(err.max()), "arx10105_refit_dc_gain": m10105.dc_gain},
        "artefacts": sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) + ["summary.json", "summary.txt"],
    }
    text = format_summary(summary, sweep)
    write_json_atomic(out / "summary.json", summary)
    tmp = out / ".summary.txt.tmp"
    tmp.write_text(text + "\n")
    tmp.replace(out / "summary.txt")
    prog.step("done")
    summary["text"] = text
    return summary


def format_summary(s: Dict[str, Any], sweep) -> str:
    b = s["best"]
    lines = [
        "quadid demo: roll-rate identification on the thesis rig (closed loop, PRBS at the plant input)",
        f"  PRBS: {s['prbs']['nbits']}-bit register, clock {s['prbs']['clock']} samples ({s['prbs']['dt']:.3f} s), "
        f"period {s['prbs']['period']:.1f} s; {s['samples_per_experiment']} samples per experiment at {1 / s['ts']:.0f} Hz",
        f"  loop: C1 Kp {s['loop_gains']['c1_kp']}, C2 (Kp, Ki, Kd) = ({s['loop_gains']['c2_kp']}, {s['loop_gains']['c2_ki']}, "
        f"{s['loop_gains']['c2_kd']}), sign {s['loop_sign']:+.0f} (plant gain is negative)",
        "",
        sweep.summary(5),
        "",
        f"chosen by AIC: ARX({b['na']},{b['nb']},{b['nk']})  stable={b['stable']}  dc gain {b['dc_gain']:.3f}",
        f"  fit % (simulation): validation {b['fit_validation']:.2f}, estimation {b['fit_estimation']:.2f}; "
        f"1-step prediction on validation {b['fit_validation_1step']:.2f}",
        f"  residuals: {s['residuals']['verdict']} (whiteness p = {s['residuals']['p_white']:.3g}, "
        f"independence p = {s['residuals']['p_independent']:.3g})",
        f"truth ARX10105: validation fit {s['truth']['fit_validation']:.2f} %, dc gain {s['truth']['dc_gain']:.3f}; "
        f"refitted ARX(10,10,5) dc gain {s['truth']['arx10105_refit_dc_gain']:.3f}, "
        f"{s['truth']['arx10105_refit_params_within_3_std']} parameters within 3 std of the truth",
    ]
    return "\n".join(lines)
