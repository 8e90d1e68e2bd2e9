"""``quadid reproduce``: the thesis' chapter-5 results that quadid computes, beside the thesis.

Each numbered result of chapter 5 that quadid can compute today is regenerated from the
simulated thesis aircraft (:mod:`quadid.sim`) and the thesis' published models, and printed
with the thesis' value beside ours, the accepted range and a one-line explanation of the
difference. A row *agrees* when ours lies in its accepted range: the thesis' value within a
stated tolerance where the simulation is built to reproduce it, or a range derived from a
stated reason where it cannot (for example a fit % measured on real flight data, which
contains dynamics and noise the simulated rig does not have).

The results form a registry (:func:`register`): an entry is a function of a shared
:class:`Context` (seed, cached simulations) returning rows and, for the HTML report, result
objects to draw. A result that needs a method quadid does not have yet is added with one
``register`` call when that method lands.

Output: a terminal table, JSON (``--json`` or ``reproduce.json`` in ``--out``) and an HTML report
(``reproduce.html`` in ``--out``, through :mod:`quadid.report`).
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .errors import InvalidParameterError, PathError, QuadidWarning

__all__ = ["Row", "Context", "Entry", "register", "entries", "pending", "PENDING", "run", "format_table", "cli_main", "TS"]

TS = 0.004  # 250 Hz, the thesis' loop rate


def __dir__() -> List[str]:
    return sorted(__all__)


@dataclass
class Row:
    """One reproduced number: ``thesis`` (the published value), ``ours``, the accepted range
    ``[lo, hi]`` and ``why`` (one line: where the difference comes from, or why the range is
    what it is). ``agrees`` is ``lo <= ours <= hi``."""

    quantity: str
    unit: str
    thesis: float
    ours: float
    lo: float
    hi: float
    why: str

    @property
    def agrees(self) -> bool:
        return bool(math.isfinite(self.ours) and self.lo <= self.ours <= self.hi)

    def to_dict(self) -> Dict[str, Any]:
        d = asdict(self)
        d["agrees"] = self.agrees
        return d


def _real(v: Any, name: str, open_end: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(f"{name} = {v!r}: expected a real number")
    x = float(v)
    if math.isnan(x) or (math.isinf(x) and not open_end) or abs(x) > 1e300 and not math.isinf(x):
        raise InvalidParameterError(f"{name} = {v!r}: expected a finite number" + (" or +-inf" if open_end else ""))
    return x


def _text(v: Any, name: str) -> str:
    if not isinstance(v, str):
        raise InvalidParameterError(f"{name} = {v!r}: expected a string")
    return v


def close(quantity: str, unit: str, thesis: float, ours: float, tol: float, why: str, rel: bool = False) -> Row:
    """A row accepted within ``tol`` (>= 0) of the thesis (relative to it when ``rel``)."""
    th, t = _real(thesis, "thesis"), _real(tol, "tol")
    if t < 0:
        raise InvalidParameterError(f"tol = {tol!r}: must be >= 0")
    if not isinstance(rel, bool):
        raise InvalidParameterError(f"rel = {rel!r}: expected True or False")
    half = abs(th) * t if rel else t
    return bounded(quantity, unit, th, ours, th - half, th + half, why)


def bounded(quantity: str, unit: str, thesis: float, ours: float, lo: float, hi: float, why: str) -> Row:
    """A row accepted in ``[lo, hi]`` for the reason ``why`` (``lo = -inf`` or ``hi = inf``: an
    open end)."""
    lo_f, hi_f = _real(lo, "lo", open_end=True), _real(hi, "hi", open_end=True)
    if not lo_f <= hi_f:
        raise InvalidParameterError(f"lo = {lo!r}, hi = {hi!r}: expected lo <= hi")
    q, u, w = _text(quantity, "quantity"), _text(unit, "unit"), _text(why, "why")
    return Row(q, u, _real(thesis, "thesis"), _real(ours, "ours"), lo_f, hi_f, w)


class Context:
    """What the entries share: the ``seed`` and simulations computed once (``cache``)."""

    def __init__(self, seed: int = 2024) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**32:
            raise InvalidParameterError(f"seed = {seed!r}: expected an integer in 0..2**32-1")
        self.seed = int(seed)
        self.cache: Dict[str, Any] = {}

    def once(self, key: str, fn: Callable[[], Any]) -> Any:
        if key not in self.cache:
            self.cache[key] = fn()
        return self.cache[key]


@dataclass
class Entry:
    """A result of chapter 5: ``key`` (``"5.9"``), ``title`` and ``compute(ctx) -> (rows,
    objects)`` (objects: results or :class:`quadid.report.Section` for the HTML report)."""

    key: str
    title: str
    compute: Callable[[Context], Tuple[List[Row], List[Any]]]
    note: str = ""


_ENTRIES: Dict[str, Entry] = {}


def register(key: str, title: str, compute: Callable[[Context], Tuple[List[Row], List[Any]]], note: str = "") -> None:
    """Adds (or replaces) the chapter-5 result ``key`` computed by ``compute(ctx)``."""
    if not isinstance(key, str) or not key or not isinstance(title, str) or not title:
        raise InvalidParameterError(f"key = {key!r}, title = {title!r}: expected non-empty strings")
    if not callable(compute):
        raise InvalidParameterError(f"compute = {compute!r}: must be callable")
    _ENTRIES[key] = Entry(key, title, compute, note)


def entries() -> List[Entry]:
    """The registered results in registration order."""
    return list(_ENTRIES.values())


#: chapter-5 results quadid cannot compute yet: key -> (title, the thesis' numbers, what it needs).
#: Each is listed in the table, the JSON and the report, and leaves this list when its method lands
#: and its entry is registered.
PENDING: Dict[str, Tuple[str, str, str]] = {}


def pending() -> List[Dict[str, str]]:
    """The chapter-5 results not computed yet (:data:`PENDING` less any registered since)."""
    return [{"key": k, "title": t, "thesis": th, "needs": need} for k, (t, th, need) in PENDING.items() if k not in _ENTRIES]


# -- the thesis' numbers (THESIS.md; chapter 5 of the thesis) ----------------------------------

ACC_RMSE = (0.015470, 0.000426)  # g, before / after (§5.5)
VIB_MOTORS = ((1.09, 0.52, 0.48, 0.41, 0.62), (0.56, 0.42, 0.38, 0.39, 0.43))  # Table 5.9, g
VIB_PROPS = ((1.99, 1.89, 1.78, 1.92, 1.89), (1.09, 0.89, 1.28, 1.12, 1.09))  # Table 5.10, g
KT, KTAU = 1.075e-5, 9.7e-6  # Table 5.11
INERTIA = (0.0124, 0.0128, 0.0281)  # Tables 5.12-5.13, kg m^2
G_RIG = (9.7, 9.8, 9.6, 9.9)  # eq 5.5 self-check, m/s^2
FIT_515 = {"ARX10105": (75.84, 98.3), "ARX221": (51.59, 96.92), "IV554": (77.34, 98.12)}  # (val PRBS, training) %
# Table 5.15, prediction-error rows: (val PRBS, val square, training) %; structures (na, nb, nc, nk)
# for ARMAX and (nb, nc, nd, nf, nk) for BJ, as the thesis names them.
FIT_515_PEM = {"ARMAX4342": (57.38, 79.18, 98.27), "ARMAX3331": (62.09, 75.2, 98.23), "BJ23221": (58.33, 65.25, 98.09)}
# §5.7.3: SFS selected [y(k-1), y(k-2), u(k-1)], 2 MFs each, 8 rules; RMSE training / checking.
ANFIS_573_RULES, ANFIS_573_RMSE = 8, (1.4977, 1.5074)
GA_518 = {"c1_kp": 2.82, "c2_kp": 0.523, "c2_ki": 0.0289, "c2_kd": 0.0254}
LQR_520 = {"K1": (6.2724, 3.3090), "K2": (4.9891, 2.7554), "K3": (35.2289, 6.6981), "K4": (15.7379, 3.5831)}
BRYSON = (8.16, 0.41, 0.0025)
A_TF = np.array([[-19.91, -9.376], [8.0, 0.0]])  # the realisation printed with Table 5.20
B_TF = np.array([[4.0], [0.0]])


# -- entries ------------------------------------------------------------------------------------


def _calibration(ctx: Context) -> Tuple[List[Row], List[Any]]:
    from . import calib
    from . import sim as qsim
    from .report import Section

    ex = qsim.accel_session(24, seed=ctx.seed)
    cal = calib.accelerometer(ex.means, g=1.0, model="9")
    why_b = "the simulated sensor carries error parameters of the thesis' magnitude; the RMSE before depends on their draw"
    why_a = "after calibration only the simulated sensor noise of the pose means remains; at most the thesis' residual"
    rows = [
        bounded(
            "accelerometer RMSE of |a| - g before", "g", ACC_RMSE[0], cal.rmse_before_g, 0.2 * ACC_RMSE[0], 5 * ACC_RMSE[0], why_b
        ),
        bounded("accelerometer RMSE of |a| - g after", "g", ACC_RMSE[1], cal.rmse_after_g, 0.0, ACC_RMSE[1], why_a),
    ]
    return rows, [Section(cal, title="Accelerometer calibration (24 poses, eq 3.1)", data=np.asarray(ex.means))]


def _vibration(table: Tuple[Tuple[float, ...], Tuple[float, ...]], key: str) -> Callable[[Context], Tuple[List[Row], List[Any]]]:
    def compute(ctx: Context) -> Tuple[List[Row], List[Any]]:
        from . import sim as qsim
        from . import vibration

        seed = ctx.seed + (2 if key == "5.10" else 3)
        bal = qsim.balancing_runs(before=table[0][:4], after=table[1][:4], seed=seed)
        fs = float(bal.data.get("fs", 1000.0))
        runs = {m: {c: bal.data[f"{c}/{m}"] for c in ("before", "after")} for m in ("m1", "m2", "m3", "m4")}
        rep = vibration.balance_report(runs, fs)
        rows = []
        why = (
            "the bench imposes the thesis' amplitude on the rotor's fundamental and adds its harmonics (0.3, 0.1) and "
            "sensor noise: eq 3.33 reads 0-12 % above it"
        )
        for cond, values in zip(("before", "after"), table):
            for m, v in zip(("m1", "m2", "m3", "m4"), values[:4]):
                rows.append(bounded(f"{m.upper()} {cond} balancing", "g", v, rep.value(m, cond), v, 1.12 * v, why))
            why_t = (
                "the thesis' total is the mean of its four motors (to 0.01 g); ours is the same mean, 0-12 % above as each motor"
            )
            mean = float(np.mean([rep.value(m, cond) for m in ("m1", "m2", "m3", "m4")]))
            lo = float(np.mean(values[:4])) - 0.01
            rows.append(
                bounded(f"total {cond} balancing", "g", values[4], mean, min(lo, values[4]), 1.12 * values[4] + 0.01, why_t)
            )
        return rows, [rep]

    return compute


def _greybox(ctx: Context) -> Tuple[List[Row], List[Any]]:
    from . import greybox
    from . import sim as qsim

    stand = qsim.thrust_stand(seed=ctx.seed + 3)
    bed = greybox.test_bed(stand.speed, stand.thrust, stand.torque, groups=stand.level)
    why_k = "the simulated test bed uses the thesis' coefficient; the fit recovers it within its 3-sigma band"
    rows = [
        close("thrust coefficient kT", "N/(rad/s)^2", KT, bed.kt, max(3 * bed.kt_std, 1e-3 * KT), why_k),
        close("drag coefficient ktau", "N m/(rad/s)^2", KTAU, bed.ktau, max(3 * bed.ktau_std, 1e-3 * KTAU), why_k),
    ]
    for k, (axis, ref) in enumerate(zip(("roll", "pitch", "yaw"), INERTIA)):
        bf = qsim.bifilar_run(axis, seed=ctx.seed + 4 + k)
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
        why_i = "bifilar pendulum (eq 5.2-5.4) on the simulated body of the thesis' inertia; tolerance 1 % (the period's spread)"
        rows.append(close(f"I{'xyz'[k]} ({axis})", "kg m^2", ref, ir.inertia, 0.01, why_i, rel=True))
    pen = qsim.pendulum_run(seed=ctx.seed + 7)
    gc = greybox.pendulum_check(float(pen.truth["length"]) if "length" in pen.truth else 0.6, signal=pen.angle, fs=100.0)
    why_g = "the thesis measured 9.6-9.9 on its rig (eq 5.5); the simulated rig swings in g = 9.81"
    rows.append(bounded("rig self-check g (eq 5.5)", "m/s^2", float(np.mean(G_RIG)), gc.g, 9.6, 9.9, why_g))
    return rows, [bed]


def _rig_data(ctx: Context) -> Dict[str, Any]:
    """Estimation (PRBS), validation (PRBS, other register state) and square-wave runs of the
    identification cascade around the thesis' ARX10105 (THESIS Figure 5.47 gains)."""
    from . import sim as qsim
    from .data import IdData
    from .ident import prbs, prbs_design

    def make() -> Dict[str, Any]:
        a, b = qsim.thesis_arx10105()
        design = prbs_design(tau_min=0.016, tau_max=10.0, ts=TS, ratio=4.0)
        n = design.length * design.clock
        out: Dict[str, Any] = {"a": a, "b": b, "design": dict(design)}
        for name, state, s in (("estimation", 1, ctx.seed), ("validation", 0x2AB, ctx.seed + 1)):
            exc = prbs(design.nbits, n_samples=n, clock=design.clock, amplitude=20.0, state=state)
            r = qsim.rig(a, b, TS, np.zeros(n), exc, gains=qsim.THESIS_ID_GAINS, process_noise=0.02, sensor_noise=0.5, seed=s)
            out[name] = IdData(r.rate_measured, r.u, TS, output_names=["p"], input_names=["u"], units={"p": "deg/s", "u": "us"})
        tt = np.arange(n) * TS
        sq = np.where((tt % 5.0) < 2.5, 20.0, -20.0)
        r = qsim.rig(
            a, b, TS, sq, np.zeros(n), gains=qsim.THESIS_ID_GAINS, process_noise=0.02, sensor_noise=0.5, seed=ctx.seed + 2
        )
        out["square"] = IdData(r.rate_measured, r.u, TS, output_names=["p"], input_names=["u"], units={"p": "deg/s", "u": "us"})
        return out

    return ctx.once("rig", make)


def _fit(model: Any, data: Any, horizon: Optional[int] = None) -> float:
    from .ident import compare

    r = compare(model, data, horizon=horizon)
    return float(r[0] if isinstance(r, list) else r)


def _identification(ctx: Context) -> Tuple[List[Row], List[Any]]:
    from .ident import arx
    from .report import Section

    d = _rig_data(ctx)
    est, val = d["estimation"], d["validation"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QuadidWarning)  # ARX221 is unstable on this plant: reported in its row
        models = {"ARX10105": arx(est, 10, 10, 5), "ARX221": arx(est, 2, 2, 1)}
    ctx.cache["models"] = models
    rows = []
    for name, m in models.items():
        t_val, t_est = FIT_515[name]
        f_val = _fit(m, val)
        if name == "ARX221":
            why = (
                f"a 2nd-order model of a 10th-order plant, unstable here (pole radius {m.max_pole_radius:.4f}): "
                "it loses to ARX10105 as in the thesis"
            )
            lo = -math.inf
            hi = _fit(models["ARX10105"], val)
        else:
            why = (
                "the simulated plant is ARX10105 itself, without the unmodelled dynamics of flight data: at least the thesis' fit"
            )
            lo, hi = t_val, 100.0
        rows.append(bounded(f"{name} fit, validation PRBS", "%", t_val, f_val, lo, hi, why))
        why_e = (
            "one-step fit on the estimation data; the rig's 0.5 deg/s gyro noise keeps ours within 10 points below the thesis'"
        )
        f1 = _fit(m, est, 1)
        rows.append(bounded(f"{name} fit, training (1-step)", "%", t_est, f1, t_est - 10.0, 100.0, why_e))
    return rows, [Section(models["ARX10105"], title="ARX10105 on the validation PRBS", data=val)]


def _chosen(ctx: Context) -> Tuple[List[Row], List[Any]]:
    from . import sim as qsim
    from .data import IdData
    from .ident import arx, arx_sweep, prbs

    d = _rig_data(ctx)
    a_true, b_true = qsim.thesis_arx10105()
    # Equation-error noise only (the ARX noise model 1/A), no gyro noise: ARX is consistent here.
    design = d["design"]
    n = design["length"] * design["clock"]
    exc = prbs(design["nbits"], n_samples=n, clock=design["clock"], amplitude=20.0, state=1)
    r = qsim.rig(a_true, b_true, TS, np.zeros(n), exc, gains=qsim.THESIS_ID_GAINS, process_noise=0.02, seed=ctx.seed + 5)
    m = arx(IdData(r.rate_measured, r.u, TS), 10, 10, 5)
    sd = np.asarray(m.std, dtype=float)
    rows = []
    why_a = "ARX is consistent on rig data with equation-error noise: each coefficient within 4 of its standard deviations"
    for i in range(10):
        rows.append(close(f"a{i + 1}", "-", a_true[i + 1], m.a[i + 1], 4 * sd[i], why_a))
    bb = np.asarray(m.b, dtype=float).ravel()
    for i in range(5, 15):
        rows.append(close(f"b{i}", "(deg/s)/us", b_true[i], bb[i], 4 * sd[10 + i - 5], why_a))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QuadidWarning)  # the grid edge: the thesis' own grid ends at 10
        sw = arx_sweep(d["estimation"], d["validation"], na=range(1, 11), nb=range(1, 11), nk=range(1, 10), criterion="aic")
    best = sw.best
    why_s = "AIC over the thesis' grid (na, nb 1..10, nk 1..9) on the noisy rig data: within 2 of (10, 10, 5)"
    rows.append(bounded("chosen na (AIC)", "-", 10, best.na, 8, 10, why_s))
    rows.append(bounded("chosen nk (AIC)", "-", 5, int(np.atleast_1d(best.nk)[0]), 3, 7, why_s))
    return rows, [sw]


def _tuning(ctx: Context) -> Tuple[List[Row], List[Any]]:
    from . import sim as qsim
    from . import tune

    a, b = qsim.thesis_arx10105()
    plant = (a, b, TS)
    kw: Dict[str, Any] = dict(t_end=10.0, amplitude=20.0, period=5.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QuadidWarning)
        res = tune.pid_cascade(plant, population=25, generations=20, seed=ctx.seed, **kw)
        thesis_run = tune.simulate_cascade(plant, GA_518, **kw)
    ratio = float(res.cost) / float(thesis_run.metrics["itae"])
    rows = [
        bounded(
            "ITAE of our GA gains / ITAE of the thesis' GA gains",
            "-",
            1.0,
            ratio,
            0.0,
            1.0,
            "same cascade, plant and ITAE (THESIS §9): our GA's optimum costs no more than the published gains",
        )
    ]
    why = {
        "c1_kp": "ITAE on the published model keeps falling with a stiffer angle loop: ours above the thesis'",
        "c2_kp": "and with more rate-loop gain: ours above the thesis', at most the search box's 3.0",
        "c2_ki": "integral action raises ITAE on this model: the GA drives Ki towards 0, at most the thesis' value",
        "c2_kd": "derivative action lowers ITAE here: ours at least the thesis', at most the box's 0.1",
    }
    box = tune.DEFAULT_CASCADE_BOUNDS
    ranges = {
        "c1_kp": (GA_518["c1_kp"], box["c1_kp"][1]),
        "c2_kp": (GA_518["c2_kp"], box["c2_kp"][1]),
        "c2_ki": (box["c2_ki"][0], GA_518["c2_ki"]),
        "c2_kd": (GA_518["c2_kd"], box["c2_kd"][1]),
    }
    for k, v in GA_518.items():
        rows.append(bounded(f"GA {k}", "-", v, res.gains[k], ranges[k][0], ranges[k][1], why[k]))
    return rows, [res]


def _lqr(ctx: Context) -> Tuple[List[Row], List[Any]]:
    from . import tune

    Q1, R1 = np.diag([100.0, 30.0]), np.array([[1.0]])
    Q2, R2 = tune.bryson([0.35, 1.55], [20.0])
    rows = [
        close("Bryson Q11 = 1/0.35^2", "1/rad^2", BRYSON[0], Q2[0, 0], 0.005, "1/0.35^2 = 8.163; the thesis prints two decimals"),
        close("Bryson Q22 = 1/1.55^2", "s^2/rad^2", BRYSON[1], Q2[1, 1], 0.01, "1/1.55^2 = 0.4162; the thesis truncates to 0.41"),
        close(
            "Bryson R = 1/u_max^2",
            "-",
            BRYSON[2],
            R2[0, 0],
            1e-12,
            "R = 0.0025 is 1/20^2: the thesis' R2 corresponds to u_max = 20, not to the saturation 400 it names",
        ),
    ]
    A_lin, B_lin, _, _ = tune.hover_axis(INERTIA[0])
    designs = {
        "K1": (A_TF, B_TF, Q1, R1, 2e-4, "discrete LQR with the sampled cost (lqrd) on the printed realisation"),
        "K3": (
            A_TF,
            B_TF,
            np.diag([BRYSON[0], BRYSON[1]]),
            R2,
            1e-3,
            "Bryson's Q2, R2 (printed decimals) on the printed realisation",
        ),
        "K2": (A_lin, B_lin, Q1, R1, None, "hover axis with Ix = 0.0124: within 1 %; the table's inertia was not exactly 0.0124"),
        "K4": (
            A_lin,
            B_lin,
            np.diag([BRYSON[0], BRYSON[1]]),
            R2,
            None,
            "hover axis with Ix = 0.0124 and Bryson's Q2, R2: within 1 %",
        ),
    }
    out = []
    for name in ("K1", "K2", "K3", "K4"):
        A, B, Q, R, tol, why = designs[name]
        lq = tune.lqr(A, B, Q, R, ts=TS, method="lqrd")
        out.append(lq)
        for j in range(2):
            ref = LQR_520[name][j]
            if tol is None:
                rows.append(close(f"{name}[{j + 1}]", "-", ref, lq.K[0, j], 0.01, why, rel=True))
            else:
                rows.append(close(f"{name}[{j + 1}]", "-", ref, lq.K[0, j], tol, why))
    return rows, out[:1]


def _identification_pem(ctx: Context) -> Tuple[List[Row], List[Any]]:
    from .ident import armax, bj, compare_models

    d = _rig_data(ctx)
    est, val, sq = d["estimation"], d["validation"], d["square"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QuadidWarning)
        models = {
            "ARMAX4342": armax(est, 4, 3, 4, 2),
            "ARMAX3331": armax(est, 3, 3, 3, 1),
            "BJ23221": bj(est, 2, 3, 2, 2, 1),
        }
        cmp = compare_models(models, {"PRBS": val, "square": sq, "estimation": est})
    rows = []
    why_v = (
        "the simulated plant is ARX10105 itself, without the unmodelled dynamics and disturbances of flight data: "
        "at least the thesis' fit"
    )
    why_e = "one-step fit on the estimation data; the rig's 0.5 deg/s gyro noise keeps ours within 10 points below the thesis'"
    for name, m in models.items():
        t_val, t_sq, t_est = FIT_515_PEM[name]
        for col, thesis in (("PRBS", t_val), ("square", t_sq)):
            f = cmp.fit(name, col)
            rows.append(bounded(f"{name} fit, validation {col}", "%", thesis, math.nan if f is None else f, thesis, 100.0, why_v))
        f1 = _fit(m, est, 1)
        rows.append(bounded(f"{name} fit, training (1-step)", "%", t_est, f1, t_est - 10.0, 100.0, why_e))
    return rows, [cmp]


def _anfis_selection(ctx: Context) -> Tuple[List[Row], List[Any]]:
    from . import anfis

    d = _rig_data(ctx)
    est, val = d["estimation"], d["validation"]
    sel = anfis.select_inputs(est, y_lags=range(1, 5), u_lags=range(1, 7), method="sfs", max_inputs=3, check=val, epochs=2)
    m = anfis.narx(est, y_lags=sel.y_lags, u_lags=sel.u_lags, check=val, epochs=20, mfs=2, seed=ctx.seed)
    first = sel.table[0]
    for r in sel.table:
        if r["stage"] == 0 and r["rmse_check"] < first["rmse_check"]:
            first = r
    first_lag = int(first["inputs"][0].rsplit("-", 1)[1].rstrip(")")) if first["inputs"][0].startswith(est.output_names[0]) else 0
    why_first = "the one-step rate is best explained by the last rate sample, as in the thesis: y(k-1) is chosen first"
    why_rules = "2 Gaussian MFs on each of the 3 selected inputs, every combination: 2^3 rules, as in the thesis"
    why_rmse = (
        "one-step RMSE on the rig, whose only disturbances are 0.5 deg/s gyro noise and 0.02 process noise: "
        "below the thesis' flight-data figure. The later stages differ: the rig's input acts after 5 samples "
        "(ARX10105's nk = 5), so u(k-1) adds nothing to the rate lags here"
    )
    rows = [
        close("first selected input: lag of y", "samples", 1, first_lag, 0, why_first),
        close("rules", "-", ANFIS_573_RULES, float(m.network.n_rules), 0, why_rules),
        bounded("RMSE training", "deg/s", ANFIS_573_RMSE[0], _real(m.rmse_train, "rmse_train"), 0.0, ANFIS_573_RMSE[0], why_rmse),
        bounded("RMSE checking", "deg/s", ANFIS_573_RMSE[1], _real(m.rmse_check, "rmse_check"), 0.0, ANFIS_573_RMSE[1], why_rmse),
    ]
    return rows, [m]


register("5.5", "Accelerometer calibration, RMSE before/after (§5.5, eq 3.1-3.5)", _calibration)
register("5.9", "Vibration strength per motor, motors only (Table 5.9)", _vibration(VIB_MOTORS, "5.9"))
register("5.10", "Vibration strength per motor, motor and propeller (Table 5.10)", _vibration(VIB_PROPS, "5.10"))
register("5.11-5.13", "Grey box: thrust and drag coefficients, moments of inertia (Tables 5.11-5.13, eq 5.5)", _greybox)
register(
    "5.15",
    "Identification comparison, ARX rows (Table 5.15)",
    _identification,
    note="IV554 is left out: quadid.iv refuses this closed-loop rig data (its first-stage ARX(5,5,4) is unstable on "
    "the plant, so the instruments are rank deficient). The square-wave column is in the prediction-error rows.",
)
register(
    "5.15-pem",
    "Identification comparison, prediction-error rows (Table 5.15)",
    _identification_pem,
    note="ARMAX and BJ by prediction-error minimisation on the same rig runs, compared with qi.compare_models.",
)
register("5.16", "The chosen model ARX10105 (Table 5.16)", _chosen)
register("5.7.3", "ANFIS input selection (§5.7.3)", _anfis_selection)
register("5.18", "GA tuning of the cascade (Table 5.18)", _tuning)
register("5.20", "LQR gains and Bryson's Q/R (Table 5.20)", _lqr)


# -- running and output ---------------------------------------------------------------------------


def run(seed: int = 2024, only: Optional[Sequence[str]] = None) -> Dict[str, Any]:
    """Computes every registered result (or the keys in ``only``) and returns the JSON-ready
    summary: ``results`` (one dict per entry: key, title, note, seconds, rows) and
    ``objects`` (key -> the result objects for the HTML report, not JSON)."""
    ctx = Context(seed)
    if only is not None:
        if isinstance(only, str) or not isinstance(only, (list, tuple)) or not all(isinstance(k, str) for k in only):
            raise InvalidParameterError(f"only = {only!r}: expected a list of result keys")
        unknown = [k for k in only if k not in _ENTRIES]
        if unknown:
            raise InvalidParameterError(f"only: unknown result(s) {unknown}; known: {list(_ENTRIES)}")
    chosen = [e for e in entries() if only is None or e.key in only]
    results: List[Dict[str, Any]] = []
    objects: Dict[str, List[Any]] = {}
    t_all = time.perf_counter()
    for e in chosen:
        t0 = time.perf_counter()
        rows, objs = e.compute(ctx)
        results.append(
            {
                "key": e.key,
                "title": e.title,
                "note": e.note,
                "seconds": time.perf_counter() - t0,
                "rows": [r.to_dict() for r in rows],
            }
        )
        objects[e.key] = objs
    n = sum(len(r["rows"]) for r in results)
    agree = sum(1 for r in results for row in r["rows"] if row["agrees"])
    return {
        "schema": "quadid/1",
        "kind": "reproduce",
        "seed": seed,
        "rows": n,
        "agree": agree,
        "seconds": time.perf_counter() - t_all,
        "results": results,
        "pending": pending(),
        "objects": objects,
    }


def _num(v: float) -> str:
    return f"{v:.6g}" if math.isfinite(v) else str(v)


def _check_summary(summary: Any) -> None:
    ok = isinstance(summary, dict) and summary.get("kind") == "reproduce" and isinstance(summary.get("results"), list)
    if ok:
        for r in summary["results"]:
            ok = ok and isinstance(r, dict) and isinstance(r.get("rows"), list)
    if not ok or not all(k in summary for k in ("seed", "rows", "agree", "seconds")):
        raise InvalidParameterError(
            f"summary: expected the dict returned by quadid.reproduce.run(), got {type(summary).__name__}"
        )


def format_table(summary: Dict[str, Any]) -> str:
    """The terminal table of :func:`run`'s summary."""
    _check_summary(summary)
    lines = [f"quadid reproduce: thesis chapter 5 on the simulated thesis aircraft (seed {summary['seed']})", ""]
    for r in summary["results"]:
        lines.append(f"{r['key']}  {r['title']}")
        lines.append(f"  {'quantity':<46}{'thesis':>12}{'quadid':>12}  {'accepted':<22} ok  why")
        for row in r["rows"]:
            rng = f"[{_num(row['lo'])}, {_num(row['hi'])}]"
            ok = "yes" if row["agrees"] else "NO"
            lines.append(
                f"  {row['quantity'][:45]:<46}{_num(row['thesis']):>12}{_num(row['ours']):>12}  {rng:<22} {ok:<3} {row['why']}"
            )
        if r["note"]:
            lines.append(f"  ({r['note']})")
        lines.append("")
    for p in summary.get("pending", []):
        lines.append(f"{p['key']}  {p['title']}: not computed yet, needs {p['needs']}")
        lines.append(f"  thesis: {p['thesis']}")
        lines.append("")
    lines.append(f"{summary['agree']} of {summary['rows']} numbers in their accepted range, {summary['seconds']:.1f} s")
    return "\n".join(lines)


def _sections(summary: Dict[str, Any]) -> List[Any]:
    from .report import Section

    out: List[Any] = []
    for r in summary["results"]:
        grid = [["quantity", "unit", "thesis", "quadid", "accepted range", "agrees", "why"]]
        for row in r["rows"]:
            grid.append(
                [
                    row["quantity"],
                    row["unit"],
                    _num(row["thesis"]),
                    _num(row["ours"]),
                    f"[{_num(row['lo'])}, {_num(row['hi'])}]",
                    "yes" if row["agrees"] else "NO",
                    row["why"],
                ]
            )
        warn = [
            f"{row['quantity']}: {_num(row['ours'])} outside [{_num(row['lo'])}, {_num(row['hi'])}]"
            for row in r["rows"]
            if not row["agrees"]
        ]
        out.append(Section(title=f"{r['key']} {r['title']}", grid=grid, warnings=warn, text=r["note"]))
        for obj in summary["objects"].get(r["key"], []):
            out.append(obj if isinstance(obj, Section) else Section(obj, title=f"{r['key']}: {type(obj).__name__}"))
    pend = summary.get("pending", [])
    if pend:
        grid = [["result", "thesis", "needs"]] + [[f"{p['key']} {p['title']}", p["thesis"], p["needs"]] for p in pend]
        out.append(Section(title="Not computed yet", grid=grid, text="These results join when the methods they need land."))
    return out


def write(summary: Dict[str, Any], out_dir: Any) -> Dict[str, str]:
    """Writes ``reproduce.json``, ``reproduce.txt`` and ``reproduce.html`` into ``out_dir``
    (each file atomically); returns their paths."""
    from .io import _as_path, write_json_atomic, write_text_atomic
    from .report import report

    _check_summary(summary)
    folder = _as_path(out_dir, "out_dir")
    if folder.exists() and not folder.is_dir():
        raise PathError(f"out_dir = {str(out_dir)!r}: exists and is not a folder")
    payload = {k: v for k, v in summary.items() if k != "objects"}
    paths = {
        "json": str(write_json_atomic(Path(folder) / "reproduce.json", payload)),
        "text": str(write_text_atomic(Path(folder) / "reproduce.txt", format_table(summary) + "\n")),
    }
    paths["html"] = report(
        *_sections(summary),
        path=Path(folder) / "reproduce.html",
        title="quadid reproduce: thesis chapter 5",
        seeds={"seed": summary["seed"]},
    )
    return paths


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> Any:
        raise InvalidParameterError(message)


def cli_main(argv: Sequence[str]) -> int:
    """``quadid reproduce [--seed N] [--only KEY ...] [--out DIR] [--json]``."""
    if isinstance(argv, (str, bytes)) or not isinstance(argv, (list, tuple)) or not all(isinstance(a, str) for a in argv):
        raise InvalidParameterError(f"argv = {argv!r}: expected a list of strings")
    p = _Parser(
        prog="quadid reproduce",
        description="Regenerates the thesis' chapter-5 results quadid computes, each beside the thesis' value with the "
        "accepted range and the reason for the difference. Registered results: " + ", ".join(_ENTRIES),
    )
    p.add_argument("--seed", type=int, default=2024, help="seed of every simulation (default 2024)")
    p.add_argument("--only", nargs="+", metavar="KEY", help="compute only these results (e.g. 5.9 5.20)")
    p.add_argument("--out", metavar="DIR", help="also write reproduce.json, reproduce.txt and reproduce.html into DIR")
    p.add_argument("--json", action="store_true", help="print the results as JSON instead of the table")
    try:
        args = p.parse_args(list(argv))
    except SystemExit as exc:  # --help
        return exc.code if isinstance(exc.code, int) else 0
    summary = run(seed=args.seed, only=args.only)
    if args.out:
        write(summary, args.out)
    if args.json:
        print(json.dumps({k: v for k, v in summary.items() if k != "objects"}, indent=1, default=float))
    else:
        print(format_table(summary))
        if args.out:
            print(f"\nwritten to {args.out}/reproduce.{{json,txt,html}}")
    return 0
