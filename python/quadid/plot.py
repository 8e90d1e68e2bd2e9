"""Figures of quadid's results (matplotlib, the optional extra ``quadid[plot]``).

One function per kind of result; each result object's ``plot`` method delegates here. Every
function draws into ``ax`` (a matplotlib ``Axes``, or a sequence of them for figures with
several panels) or, when ``ax`` is None, into a new figure, and returns the axes it drew on
(one ``Axes``, or a list for several panels). Nothing here needs a display: new figures are
plain ``matplotlib.figure.Figure`` objects, never registered with pyplot, so they render with
the Agg, SVG or PDF backends on a headless machine (``ax.figure.savefig(...)``); to draw into a
pyplot or notebook figure, pass its axes: ``fig, ax = plt.subplots(); result.plot(ax=ax)``.

Style (the same in every figure): time in seconds, frequency in Hz, angles in degrees and rates
in deg/s unless the data carry other units; every axis is labelled with its unit in square
brackets; a definition that helps reading the figure (the fit %, the confidence bound, the
vibration strength) is the figure's caption, returned by :func:`caption`.

Importing quadid never imports matplotlib: this module is loaded on first use.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from ._arrays import as_float_array, positive
from .errors import InvalidParameterError, ShapeError

__all__ = [
    "caption",
    "draw",
    "figures",
    "register",
    "kinds",
    "has_figures",
    "compare_result",
    "peaks",
    "iddata",
    "compare",
    "resid",
    "sweep",
    "poles",
    "calibration",
    "ellipsoid",
    "spectrum",
    "spectrogram",
    "strength",
    "balance",
    "binned_spectrogram",
    "response",
    "convergence",
    "coefficient_fit",
    "test_bed",
    "experiment",
    "rig_run",
    "attitude",
    "cutoff",
    "timeline",
    "bode",
    "bode_overlay",
    "model_comparison",
    "pem_sweep",
    "mf_values",
    "anfis_mfs",
    "anfis_history",
    "selection",
    "step_response",
    "fleet",
]

#: points drawn per line at most (longer series are decimated for drawing, never for numbers)
MAX_POINTS = 5000

_CAPTION_ATTR = "_quadid_caption"


def __dir__() -> List[str]:
    return sorted(__all__)


def _mpl() -> Any:
    try:
        import matplotlib
    except ImportError:  # pragma: no cover - the test extra installs it
        raise ImportError("quadid.plot needs matplotlib: pip install 'quadid[plot]'") from None
    return matplotlib


def _new_axes(n: int = 1, projection: Optional[str] = None, height: float = 3.2) -> List[Any]:
    # A plain Figure, never pyplot: nothing is kept in pyplot's global list of open figures
    # (reports draw hundreds), and no GUI backend is touched. To draw into a pyplot figure,
    # pass its axes as ``ax``.
    _mpl()
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, height * n))
    axes = [fig.add_subplot(n, 1, k + 1, projection=projection) for k in range(n)]
    fig.set_layout_engine("constrained")
    return axes


def _axes(ax: Any, n: int = 1, projection: Optional[str] = None, height: float = 3.2) -> List[Any]:
    """``n`` axes to draw on: new ones for ``ax=None``, else ``ax`` checked."""
    if ax is None:
        return _new_axes(n, projection, height)
    from matplotlib.axes import Axes

    axs = [ax] if isinstance(ax, Axes) else ax
    if isinstance(axs, np.ndarray):
        axs = list(axs.ravel())
    if not isinstance(axs, (list, tuple)) or len(axs) != n or not all(isinstance(a, Axes) for a in axs):
        what = "a matplotlib Axes" if n == 1 else f"a sequence of {n} matplotlib Axes"
        raise InvalidParameterError(f"ax = {ax!r}: expected None or {what}")
    if projection == "3d" and getattr(axs[0], "name", "") != "3d":
        raise InvalidParameterError("ax: this figure needs 3-D axes (projection='3d')")
    return list(axs)


def _ret(axs: List[Any], text: str) -> Any:
    setattr(axs[0].figure, _CAPTION_ATTR, text)
    return axs[0] if len(axs) == 1 else axs


def caption(obj: Any) -> str:
    """The caption (definitions, units) quadid attached to a figure, or to the figure of an
    ``Axes`` or list of axes returned by a plot function; ``""`` when there is none."""
    if isinstance(obj, (list, tuple)) and obj:
        obj = obj[0]
    fig = getattr(obj, "figure", obj)
    fig = getattr(fig, "get_figure", lambda: fig)() or fig
    text = getattr(fig, _CAPTION_ATTR, "")
    return text if isinstance(text, str) else ""


def _need(obj: Any, attrs: Sequence[str], what: str, name: str = "result") -> None:
    missing = [a for a in attrs if not hasattr(obj, a)]
    if missing:
        raise InvalidParameterError(f"{name}: expected {what}, got {type(obj).__name__} (no {', '.join(missing)})")


def _thin(*cols: np.ndarray) -> List[np.ndarray]:
    n = len(cols[0])
    if n <= MAX_POINTS:
        return list(cols)
    step = int(math.ceil(n / MAX_POINTS))
    return [c[::step] for c in cols]


def _unit(units: Mapping[str, str], name: str, default: str = "-") -> str:
    u = units.get(name) if isinstance(units, Mapping) else None
    return u if isinstance(u, str) and u else default


# -- identification -------------------------------------------------------------------------


def iddata(data: Any, ax: Any = None) -> Any:
    """Output (top) and inputs (bottom) of an :class:`~quadid.IdData` over time; experiment
    boundaries dashed, time between experiments (gaps) shaded. Two panels."""
    from .data import IdData

    if not isinstance(data, IdData):
        raise InvalidParameterError(f"data: expected an IdData, got {type(data).__name__}")
    a_y, a_u = _axes(ax, 2)
    units = data.units or {}
    yname = data.output_names[0]
    prev_end = None
    for k, (y, u, t0) in enumerate(zip(data._y, data._u, data._t_start)):
        t = t0 + data.ts * np.arange(len(y))
        tt, yy = _thin(t, y)
        a_y.plot(tt, yy, color="C0", lw=0.8, label=yname if k == 0 else None)
        for j, name in enumerate(data.input_names):
            tt, uu = _thin(t, u[:, j])
            a_u.plot(tt, uu, color=f"C{j + 1}", lw=0.8, label=name if k == 0 else None)
        if k > 0:
            for a in (a_y, a_u):
                a.axvline(t0, color="k", ls="--", lw=0.8)
                if prev_end is not None and t0 > prev_end + 1.5 * data.ts:
                    a.axvspan(prev_end, t0, color="0.85", zorder=0)
        prev_end = float(t[-1])
    a_y.set_ylabel(f"{yname} [{_unit(units, yname)}]")
    a_y.set_xlabel("time [s]")
    in_units = sorted({_unit(units, n) for n in data.input_names})
    a_u.set_ylabel(f"input [{', '.join(in_units)}]")
    a_u.set_xlabel("time [s]")
    a_y.set_title(f"{data.n_experiments} experiment(s), {data.n_samples} samples, ts = {data.ts:g} s")
    for a in (a_y, a_u):
        a.legend(loc="upper right", fontsize=8)
        a.grid(alpha=0.3)
    return _ret([a_y, a_u], "Measured output and inputs; dashed lines separate experiments, shaded spans are time without data.")


def compare(model: Any, data: Any, horizon: Optional[int] = None, ax: Any = None) -> Any:
    """Measured output against the model's simulation (``horizon=None``) or ``horizon``-step
    prediction, with the fit % of :func:`quadid.compare` in the legend
    (:func:`compare_result` of ``quadid.compare(model, data, horizon)``)."""
    from .data import IdData
    from .ident import PolyModel
    from .ident import compare as _compare

    if not isinstance(model, PolyModel):
        raise InvalidParameterError(f"model: expected a PolyModel, got {type(model).__name__}")
    if not isinstance(data, IdData):
        raise InvalidParameterError(f"data: expected an IdData, got {type(data).__name__}")
    return compare_result(_compare(model, data, horizon=horizon), ax=ax)


def resid(res: Any, ax: Any = None) -> Any:
    """Residual auto-correlation (top) and input-residual cross-correlation (bottom) with the
    confidence band ``+-z / sqrt(N)`` of a :class:`~quadid.ResidResult`. Two panels."""
    _need(res, ("lags", "autocorr", "cross_lags", "crosscorr", "bound", "confidence"), "a ResidResult", "res")
    a1, a2 = _axes(ax, 2)
    lags, ac = np.asarray(res.lags), np.asarray(res.autocorr, dtype=float)
    b = float(res.bound)
    a1.vlines(lags, 0.0, ac, color="C0")
    a1.plot(lags, ac, "o", color="C0", ms=3)
    cl = np.asarray(res.cross_lags)
    cc = np.atleast_2d(np.asarray(res.crosscorr, dtype=float))
    for j, row in enumerate(cc):
        a2.vlines(cl + 0.1 * j, 0.0, row, color=f"C{j + 1}")
        a2.plot(cl + 0.1 * j, row, "o", color=f"C{j + 1}", ms=3, label=f"input {j}")
    pct = f"{100 * float(res.confidence):g} %"
    for a in (a1, a2):
        a.axhspan(-b, b, color="C2", alpha=0.15, label=f"{pct} band +-{b:.3g}")
        a.axhline(0.0, color="k", lw=0.6)
        a.set_ylabel("correlation [-]")
        a.set_xlabel("lag [samples]")
        a.legend(loc="upper right", fontsize=8)
        a.grid(alpha=0.3)
    a1.set_title(f"residual auto-correlation: {'white' if res.white else 'NOT white'} (Ljung-Box p = {res.p_white:.3g})")
    a2.set_title(
        "input-residual cross-correlation: "
        + ("independent" if res.independent else "NOT independent")
        + f" (p = {', '.join(f'{p:.3g}' for p in res.p_indep)})"
    )
    return _ret(
        [a1, a2],
        "Normalised correlations of the one-step prediction errors; a good model keeps every lag "
        f"except 0 of the auto-correlation, and every lag of the cross-correlation, inside the {pct} band "
        f"+-z/sqrt(N) (N = {res.n}).",
    )


def sweep(sw: Any, ax: Any = None) -> Any:
    """The sweep's criterion of every ranked structure against its number of parameters, the
    chosen structure marked (:class:`~quadid.SweepResult`)."""
    _need(sw, ("table", "best_index", "criterion"), "a SweepResult", "sw")
    from .ident import _CRITERION_COLUMN

    col = _CRITERION_COLUMN.get(sw.criterion)
    if col is None:
        raise InvalidParameterError(f"sw.criterion = {sw.criterion!r}: unknown")
    (a,) = _axes(ax)
    rows = [r for r in sw.table if r.get("status") == "ok" and r.get(col) is not None and math.isfinite(float(r[col]))]
    best = sw.table[sw.best_index]
    return _criterion_scatter(
        a,
        rows,
        col,
        sw.criterion,
        best,
        f"chosen na={best['na']} nb={best['nb']} nk={best['nk']}",
        f"{len(sw.table)} structures scored on {sw.n_obs} common rows, chosen by {sw.criterion}",
        "V = RSS / N, on the sweep's common rows",
        ms=4,
    )


def _criterion_scatter(
    a: Any,
    rows: List[Any],
    col: str,
    criterion: str,
    best: Any,
    best_label: str,
    title: str,
    v_means: str,
    ms: int,
    fontsize: Any = None,
) -> Any:
    """The shared body of the structure-sweep figures: each ranked structure's criterion
    against its parameter count d, the chosen one starred, and the criterion's definition."""
    x = np.array([r["n_params"] for r in rows], dtype=float)
    y = np.array([float(r[col]) for r in rows])
    a.plot(x, y, ".", color="C0", ms=ms, label=f"{len(rows)} ranked structures")
    a.plot([best["n_params"]], [best[col]], "*", color="C3", ms=14, label=best_label)
    unit = "%" if criterion == "val_fit" else "-"
    a.set_xlabel("number of parameters d [-]")
    a.set_ylabel(f"{col} [{unit}]")
    a.set_title(title, fontsize=fontsize)
    a.legend(loc="best", fontsize=8)
    a.grid(alpha=0.3)
    text = {
        "aic": f"AIC = N ln V + 2 d + N (ln 2 pi + 1), {v_means}; lower is better.",
        "fpe": "FPE = V (1 + d/N) / (1 - d/N); lower is better.",
        "val_fit": "Simulation fit % on the validation data; higher is better.",
    }[criterion]
    return _ret([a], text)


def poles(obj: Any, ax: Any = None) -> Any:
    """Poles (x) and zeros (o) of a :class:`~quadid.PolyModel` in the z-plane with the unit
    circle, or the closed-loop poles of an LQR design (:class:`~quadid.tune.LqrResult`: z-plane
    for a discrete design, s-plane for a continuous one)."""
    from .ident import PolyModel

    (a,) = _axes(ax)
    discrete = True
    if isinstance(obj, PolyModel):
        p = obj.poles()
        zs = [obj.zeros(i) for i in range(obj.n_inputs)]
        title = f"{obj.method.upper()} na={obj.na} nb={obj.nb} nk={obj.nk}, ts = {obj.ts:g} s"
    elif hasattr(obj, "K") and hasattr(obj, "poles") and hasattr(obj, "ts"):
        p = np.asarray(obj.poles, dtype=complex).ravel()
        zs = []
        discrete = obj.ts is not None
        title = f"closed-loop poles of the LQR design, K = {np.round(np.asarray(obj.K, dtype=float).ravel(), 4).tolist()}"
    else:
        raise InvalidParameterError(f"obj: expected a PolyModel or an LqrResult, got {type(obj).__name__}")
    if discrete:
        th = np.linspace(0.0, 2.0 * np.pi, 361)
        a.plot(np.cos(th), np.sin(th), color="0.5", lw=0.8, label="unit circle")
        a.set_aspect("equal", adjustable="datalim")
    else:
        a.axvline(0.0, color="0.5", lw=0.8)
    p = np.asarray(p, dtype=complex)
    a.plot(p.real, p.imag, "x", color="C3", ms=8, mew=1.5, label=f"{p.size} poles")
    for i, z in enumerate(zs):
        z = np.asarray(z, dtype=complex)
        if z.size:
            a.plot(z.real, z.imag, "o", mfc="none", color=f"C{i}", ms=7, label=f"{z.size} zeros (input {i})")
    plane = "z" if discrete else "s"
    unit = "-" if discrete else "rad/s"
    a.set_xlabel(f"Re {plane} [{unit}]")
    a.set_ylabel(f"Im {plane} [{unit}]")
    a.set_title(title, fontsize=9)
    a.legend(loc="best", fontsize=8)
    a.grid(alpha=0.3)
    text = (
        "Discrete-time: stable when every pole lies inside the unit circle."
        if discrete
        else "Continuous-time: stable when every pole has a negative real part."
    )
    return _ret([a], text)


# -- calibration ----------------------------------------------------------------------------


def _cal_kind(cal: Any) -> str:
    from .calib import AccelCalibration, MagCalibration

    if isinstance(cal, AccelCalibration):
        return "acc"
    if isinstance(cal, MagCalibration):
        return "mag"
    raise InvalidParameterError(f"cal: expected an AccelCalibration or a MagCalibration, got {type(cal).__name__}")


#: largest raw sample magnitude a calibration figure accepts (its norms are squared)
MAX_RAW = 1e150


def _raw3(raw: Any) -> np.ndarray:
    r = as_float_array(raw, "raw", max_abs=MAX_RAW)
    if r.ndim != 2 or r.shape[1] != 3 or r.shape[0] < 1:
        raise ShapeError(f"raw: expected samples of shape (N, 3) with N >= 1, got {r.shape}")
    return r


def calibration(cal: Any, raw: Any, ax: Any = None) -> Any:
    """Norm of each raw and calibrated sample against the reference norm (``g`` for an
    accelerometer calibration, ``field_norm`` for a magnetometer one)."""
    kind = _cal_kind(cal)
    r = _raw3(raw)
    c = cal.apply(r)
    if not np.all(np.isfinite(c)) or float(np.max(np.abs(c))) > MAX_RAW:
        raise InvalidParameterError(
            "raw: the calibrated samples are beyond the drawable range; pass samples of the sensor's own scale"
        )
    (a,) = _axes(ax)
    n_raw, n_cal = np.linalg.norm(r, axis=1), np.linalg.norm(c, axis=1)
    k = np.arange(r.shape[0])
    ref = float(cal.g) if kind == "acc" else float(cal.field_norm)
    unit = cal.unit if kind == "acc" else "field unit"
    marker = "o" if r.shape[0] <= 200 else "."
    kk, nr, nc = _thin(k, n_raw, n_cal)
    rms_raw = float(np.sqrt(np.mean((n_raw - ref) ** 2)))
    rms_cal = float(np.sqrt(np.mean((n_cal - ref) ** 2)))
    a.plot(kk, nr, marker, color="C1", ms=4, label=f"raw (RMS of |x| - ref {rms_raw:.3g})")
    a.plot(kk, nc, marker, color="C0", ms=4, label=f"calibrated (RMS {rms_cal:.3g})")
    a.axhline(ref, color="k", lw=0.8, ls="--", label=f"reference {ref:g} {unit}")
    a.set_xlabel("orientation [-]" if kind == "acc" else "sample [-]")
    a.set_ylabel(f"norm [{unit}]")
    a.set_title(
        "accelerometer calibration (eq 3.1)" if kind == "acc" else f"magnetometer calibration, coverage {cal.coverage:.2f}"
    )
    a.legend(loc="best", fontsize=8)
    a.grid(alpha=0.3)
    text = (
        "RMSE = sqrt(mean((|a_f| - g)^2)) over the static orientations (eq 3.5); a_f = T S (a - b)."
        if kind == "acc"
        else "corrected = M (raw - b); a clean calibration puts every corrected sample on the field norm."
    )
    return _ret([a], text)


def ellipsoid(cal: Any, raw: Any, ax: Any = None) -> Any:
    """Raw samples and the fitted ellipsoid ``|M (x - b)| = H`` in 3-D (``H`` the field norm of
    a magnetometer calibration, ``g`` of an accelerometer one), the coverage in the title."""
    kind = _cal_kind(cal)
    r = _raw3(raw)
    (a,) = _axes(ax, 1, projection="3d", height=5.0)
    m = np.asarray(cal.matrix, dtype=float)
    ref = float(cal.field_norm) if kind == "mag" else float(cal.g)
    try:
        minv = np.linalg.inv(m)
    except np.linalg.LinAlgError:
        raise InvalidParameterError("cal: the calibration matrix is singular; no ellipsoid to draw") from None
    uu, vv = np.meshgrid(np.linspace(0, 2 * np.pi, 37), np.linspace(0, np.pi, 19))
    s = np.stack([np.cos(uu) * np.sin(vv), np.sin(uu) * np.sin(vv), np.cos(vv)], axis=-1) * ref
    e = s @ minv.T + np.asarray(cal.offset, dtype=float)
    a.plot_wireframe(e[..., 0], e[..., 1], e[..., 2], color="C0", lw=0.4, alpha=0.6)
    (rr,) = _thin(r)
    a.scatter(rr[:, 0], rr[:, 1], rr[:, 2], s=3, color="C1")
    unit = "field unit" if kind == "mag" else cal.input_unit
    for setter, n in ((a.set_xlabel, "x"), (a.set_ylabel, "y"), (a.set_zlabel, "z")):
        setter(f"{n} [{unit}]")
    cov = f", coverage {cal.coverage:.2f}" if kind == "mag" else ""
    a.set_title(f"raw samples and the fitted ellipsoid{cov}", fontsize=9)
    return _ret(
        [a],
        "(x - b)^T Q (x - b) = H^2 with Q = M^T M (eq 3.12-3.14); coverage = fraction of 100 equal-area cells "
        "of the sphere visited by the corrected directions.",
    )


# -- vibration ------------------------------------------------------------------------------


def spectrum(
    freqs: Any, psd: Any, peaks: Any = None, ax: Any = None, unit: str = "g", label: Union[str, Sequence[str]] = "PSD"
) -> Any:
    """A (Welch) power spectral density on a log scale with the peaks of a
    :class:`~quadid.vibration.PeaksResult` marked. Several spectra: ``psd`` of shape
    ``(n_spectra, n_freqs)`` and ``label`` a list of names."""
    f = as_float_array(freqs, "freqs", ndim=1, min_len=2)
    p = as_float_array(psd, "psd")
    p2 = np.atleast_2d(p)
    if p.ndim > 2 or p2.shape[1] != f.size:
        raise ShapeError(f"psd: expected ({f.size},) or (n, {f.size}) values, got {p.shape}")
    if np.any(p2 < 0):
        raise InvalidParameterError("psd: a power spectral density is >= 0; got negative values")
    if not isinstance(unit, str):
        raise InvalidParameterError(f"unit = {unit!r}: expected a string")
    labels = [label] if isinstance(label, str) else list(label) if isinstance(label, (list, tuple)) else None
    if labels is None or len(labels) != p2.shape[0] or not all(isinstance(x, str) for x in labels):
        raise InvalidParameterError(f"label = {label!r}: expected a string per spectrum ({p2.shape[0]})")
    (a,) = _axes(ax)
    floor = np.finfo(float).tiny
    for k, (row, name) in enumerate(zip(p2, labels)):
        a.semilogy(f, np.maximum(row, floor), color=f"C{k}", lw=0.9, label=name)
    if peaks is not None:
        _need(peaks, ("peaks",), "a PeaksResult", "peaks")
        pf = [float(q["freq"]) for q in peaks.peaks]
        pv = np.interp(pf, f, np.maximum(p2[0], floor)) if pf else []
        a.plot(pf, pv, "v", color="C3", ms=7, label=f"{len(pf)} peaks")
        for x, y in zip(pf, pv):
            a.annotate(f"{x:.1f} Hz", (x, y), textcoords="offset points", xytext=(3, 6), fontsize=7)
        if getattr(peaks, "rotor_hz", None):
            a.axvline(peaks.rotor_hz, color="C2", ls="--", lw=0.8, label=f"rotor {peaks.rotor_hz:.1f} Hz")
    a.set_xlabel("frequency [Hz]")
    a.set_ylabel(f"PSD [{unit}^2/Hz]")
    a.legend(loc="upper right", fontsize=8)
    a.grid(alpha=0.3, which="both")
    return _ret([a], "Welch estimate of the one-sided power spectral density; triangles mark the dominant peaks.")


def spectrogram(freqs: Any, times: Any, sxx: Any, ax: Any = None, unit: str = "g") -> Any:
    """Power over time and frequency (``sxx`` of shape ``(n_freqs, n_times)``, as
    :func:`quadid.vibration.spectrogram` returns it) in dB."""
    f = as_float_array(freqs, "freqs", ndim=1, min_len=1)
    t = as_float_array(times, "times", ndim=1, min_len=1)
    s = as_float_array(sxx, "sxx", ndim=2)
    if s.shape != (f.size, t.size):
        raise ShapeError(f"sxx: expected shape ({f.size}, {t.size}) (frequencies x times), got {s.shape}")
    if not isinstance(unit, str):
        raise InvalidParameterError(f"unit = {unit!r}: expected a string")
    (a,) = _axes(ax)
    db = 10.0 * np.log10(np.maximum(s, np.finfo(float).tiny))
    mesh = a.pcolormesh(t, f, db, shading="nearest", cmap="viridis")
    a.figure.colorbar(mesh, ax=a, label=f"power [dB re 1 {unit}^2/Hz]")
    a.set_xlabel("time [s]")
    a.set_ylabel("frequency [Hz]")
    return _ret([a], "Spectrogram: power spectral density of consecutive segments, 10 log10 of the PSD.")


def strength(res: Any, ax: Any = None) -> Any:
    """Vibration strength per window (THESIS eq 3.33) of a
    :class:`~quadid.vibration.StrengthResult`, with its overall mean."""
    _need(res, ("t_start", "mean", "strength", "window"), "a StrengthResult", "res")
    (a,) = _axes(ax)
    t = np.asarray(res.t_start, dtype=float)
    a.step(t, np.asarray(res.mean, dtype=float), where="post", color="C0", label="mean ACC_xyz per window")
    a.plot(t, np.asarray(res.peak, dtype=float), ".", color="C1", ms=4, label="peak per window")
    a.axhline(res.strength, color="C3", ls="--", lw=0.9, label=f"strength {res.strength:.3f} g")
    a.set_xlabel("window start [s]")
    a.set_ylabel("ACC_xyz [g]")
    a.legend(loc="best", fontsize=8)
    a.grid(alpha=0.3)
    return _ret([a], f"ACC_xyz = sqrt(ax^2 + ay^2 + az^2) (eq 3.33), averaged over {res.window:g} s windows.")


def balance(report: Any, ax: Any = None) -> Any:
    """Vibration strength per motor and condition (THESIS tables 5.9-5.10) of a
    :class:`~quadid.vibration.BalanceReport` as grouped bars."""
    _need(report, ("motors", "conditions", "table"), "a BalanceReport", "report")
    (a,) = _axes(ax)
    names = list(report.motors) + ["total"]
    x = np.arange(len(names))
    w = 0.8 / max(1, len(report.table))
    for k, row in enumerate(report.table):
        vals = [float(row[m]) for m in names]
        bars = a.bar(x + (k - (len(report.table) - 1) / 2) * w, vals, w, label=str(row["condition"]), color=f"C{k}")
        a.bar_label(bars, fmt="%.2f", fontsize=7)
    a.set_xticks(x, names)
    a.set_xlabel("motor [-]")
    a.set_ylabel("vibration strength [g]")
    a.legend(loc="upper right", fontsize=8)
    a.grid(alpha=0.3, axis="y")
    return _ret([a], "Vibration strength = mean of ACC_xyz = sqrt(ax^2 + ay^2 + az^2) over 5 s windows (eq 3.33).")


def binned_spectrogram(res: Any, ax: Any = None, unit: str = "g") -> Any:
    """Segment spectra averaged per bin of a second signal (throttle, RPM) of a
    :class:`~quadid.vibration.BinnedSpectrogram`, in dB; empty bins blank."""
    _need(res, ("freqs", "centers", "pxx", "by_name"), "a BinnedSpectrogram", "res")
    pxx = np.asarray(res.pxx, dtype=float)
    if pxx.ndim != 2:
        pxx = pxx.reshape(-1, *pxx.shape[-2:])[0]
    (a,) = _axes(ax)
    with np.errstate(invalid="ignore", divide="ignore"):
        db = 10.0 * np.log10(np.where(pxx > 0, pxx, np.nan))
    mesh = a.pcolormesh(np.asarray(res.centers), np.asarray(res.freqs), db.T, shading="nearest", cmap="viridis")
    a.figure.colorbar(mesh, ax=a, label=f"power [dB re 1 {unit}^2/Hz]")
    a.set_xlabel(f"{res.by_name} [bin centre]")
    a.set_ylabel("frequency [Hz]")
    return _ret([a], f"Mean PSD of the segments falling in each bin of {res.by_name}; blank bins hold no segment.")


# -- tuning ---------------------------------------------------------------------------------


def response(resp: Any, ax: Any = None) -> Any:
    """Closed-loop run of a :class:`~quadid.tune.CascadeResponse`: angle and reference (top),
    rate and rate set-point (bottom). Two panels."""
    _need(resp, ("t", "reference", "angle", "rate", "rate_ref", "metrics"), "a CascadeResponse", "resp")
    a1, a2 = _axes(ax, 2)
    t = np.asarray(resp.t, dtype=float)
    for a, pairs in (
        (a1, (("reference", resp.reference, "0.4"), ("angle", resp.angle, "C0"))),
        (a2, (("rate set-point (C1 output)", resp.rate_ref, "0.4"), ("rate", resp.rate, "C1"))),
    ):
        for name, v, color in pairs:
            tt, vv = _thin(t, np.asarray(v, dtype=float))
            a.plot(tt, vv, color=color, lw=0.9, label=name)
        a.legend(loc="upper right", fontsize=8)
        a.grid(alpha=0.3)
        a.set_xlabel("time [s]")
    a1.set_ylabel("angle [deg]")
    a2.set_ylabel("rate [deg/s]")
    m = resp.metrics
    parts = [f"ITAE {m['itae']:.3g}"] if "itae" in m else []
    for k, fmt in (("overshoot", "overshoot {:.1f} %"), ("rise_time", "rise {:.3f} s"), ("settling_time", "settling {:.3f} s")):
        v = m.get(k)
        if isinstance(v, (int, float)) and math.isfinite(v):
            parts.append(fmt.format(v))
    a1.set_title(", ".join(parts), fontsize=9)
    return _ret([a1, a2], "ITAE = integral of t |e(t)| dt (trapezoid rule); C1 + C2 for the cascade.")


def convergence(result: Any, ax: Any = None) -> Any:
    """Best and mean cost per generation of a GA tuning (:class:`~quadid.tune.TuneResult`)."""
    _need(result, ("history", "cost_name"), "a TuneResult", "result")
    hist = result.history
    if not isinstance(hist, list) or not hist or not all(isinstance(h, Mapping) and "best" in h for h in hist):
        raise InvalidParameterError("result.history: expected one dict per generation with 'best'")
    (a,) = _axes(ax)
    g = np.array([h.get("generation", k) for k, h in enumerate(hist)], dtype=float)
    best = np.array([float(h["best"]) for h in hist])
    a.plot(g, best, "o-", color="C0", ms=3, label="best")
    if all("mean" in h and h["mean"] is not None and math.isfinite(float(h["mean"])) for h in hist):
        a.plot(g, [float(h["mean"]) for h in hist], "s--", color="C1", ms=3, label="population mean")
    a.set_xlabel("generation [-]")
    a.set_ylabel(f"{result.cost_name} [cost unit]")
    if np.all(best > 0):
        a.set_yscale("log")
    a.legend(loc="upper right", fontsize=8)
    a.grid(alpha=0.3, which="both")
    return _ret(
        [a], f"Genetic algorithm: the cost ({result.cost_name}) of the best individual and the population mean per generation."
    )


# -- grey box -------------------------------------------------------------------------------

_COEF_AXES = {
    "kT": ("w^2 [(rad/s)^2]", "thrust [N]"),
    "ktau": ("w^2 [(rad/s)^2]", "drag torque [N m]"),
}


def coefficient_fit(fit: Any, ax: Any = None) -> Any:
    """Data and the line ``y = coef x`` of a :class:`~quadid.greybox.CoefficientFit`."""
    _need(fit, ("x", "y", "coef", "std", "name"), "a CoefficientFit", "fit")
    (a,) = _axes(ax)
    x, y = np.asarray(fit.x, dtype=float), np.asarray(fit.y, dtype=float)
    a.plot(x, y, "o", color="C1", ms=3, label="measured")
    xs = np.linspace(0.0, float(np.max(x)) if x.size else 1.0, 50)
    a.plot(xs, fit.coef * xs, color="C0", label=f"{fit.name} = {fit.coef:.5g} +- {fit.std:.2g}")
    xl, yl = _COEF_AXES.get(fit.name, ("x [data unit]", "y [data unit]"))
    a.set_xlabel(xl)
    a.set_ylabel(yl)
    a.legend(loc="upper left", fontsize=8)
    a.grid(alpha=0.3)
    return _ret([a], "Least squares through the origin y = k x; std = sqrt(s^2 / sum x^2), s^2 = RSS / (n - 1).")


def test_bed(res: Any, ax: Any = None) -> Any:
    """Thrust and torque against the squared speed of a
    :class:`~quadid.greybox.TestBedResult` (one panel per fitted coefficient)."""
    _need(res, ("kt_fit", "ktau_fit"), "a TestBedResult", "res")
    fits = [f for f in (res.kt_fit, res.ktau_fit) if f is not None]
    axs = _axes(ax, len(fits))
    for a, f in zip(axs, fits):
        coefficient_fit(f, ax=a)
    return _ret(axs, "Thrust F = kT w^2 and drag torque = ktau w^2 (THESIS §6), fitted through the origin.")


test_bed.__test__ = False  # type: ignore[attr-defined]  # a plot function, not a pytest test


# -- simulation, filters, logs --------------------------------------------------------------


def experiment(exp: Any, keys: Optional[Sequence[str]] = None, ax: Any = None) -> Any:
    """Time series of a simulated experiment (:class:`~quadid.sim.Experiment` or
    :class:`~quadid.sim.SimRun`) against ``data['t']``: the given ``keys`` (default: up to four
    series with one value per time step)."""
    _need(exp, ("data", "kind"), "an Experiment", "exp")
    if "t" not in exp.data:
        raise InvalidParameterError(f"exp: the {exp.kind} experiment has no time axis data['t'] to plot against")
    t = np.asarray(exp.data["t"], dtype=float)
    if keys is None:
        keys = [
            k for k, v in exp.data.items() if k != "t" and isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == t.size
        ][:4]
    if isinstance(keys, str) or not isinstance(keys, (list, tuple)) or not keys or not all(isinstance(k, str) for k in keys):
        raise InvalidParameterError(f"keys = {keys!r}: expected a non-empty list of data names")
    bad = [k for k in keys if k not in exp.data or np.shape(exp.data[k])[:1] != (t.size,)]
    if bad:
        raise InvalidParameterError(f"keys: {bad} are not time series of this experiment ({sorted(exp.data)})")
    axs = _axes(ax, len(keys), height=2.2)
    for a, k in zip(axs, keys):
        v = np.asarray(exp.data[k], dtype=float)
        v2 = v.reshape(t.size, -1)
        for j in range(v2.shape[1]):
            tt, vv = _thin(t, v2[:, j])
            a.plot(tt, vv, lw=0.8, color=f"C{j}", label=f"{k}[{j}]" if v2.shape[1] > 1 else k)
        a.set_ylabel(f"{k} [{_SIM_UNITS.get(k, 'sim unit')}]")
        a.legend(loc="upper right", fontsize=7)
        a.grid(alpha=0.3)
    axs[-1].set_xlabel("time [s]")
    axs[0].set_title(f"{exp.kind} (seed {exp.seed})", fontsize=9)
    return _ret(axs, "Simulated signals (see quadid.sim for the definition and unit of each series).")


_SIM_UNITS = {
    "euler": "rad",
    "omega": "rad/s",
    "w": "rad/s",
    "pwm": "us",
    "u": "us",
    "force": "g",
    "acc": "g",
    "angle_est": "deg",
    "rate": "deg/s",
    "rate_raw": "deg/s",
    "rate_sp": "deg/s",
    "y": "deg/s",
    "rate_true": "deg/s",
    "angle_true": "deg",
    "speed": "rad/s",
    "thrust": "N",
    "torque": "N m",
    "angle": "rad",
    "pos": "m",
    "vel": "m/s",
}


def rig_run(run: Any, ax: Any = None) -> Any:
    """A run of the single-axis identification rig (:func:`quadid.sim.rig`): angle and
    reference (top), measured and true rate (middle), plant input (bottom). Three panels."""
    if not isinstance(run, Mapping) or not all(k in run for k in ("reference", "angle", "rate", "u", "ts")):
        raise InvalidParameterError(f"run: expected a RigRun (quadid.sim.rig), got {type(run).__name__}")
    ts = positive(run["ts"], "run['ts']")
    ref = np.asarray(run["reference"], dtype=float)
    t = ts * np.arange(ref.size)
    axs = _axes(ax, 3, height=2.2)
    series = (
        (("reference", run["reference"]), ("angle", run["angle"])),
        (("rate (gyro)", run.get("rate_measured", run["rate"])), ("rate (true)", run["rate"])),
        (("plant input u", run["u"]),),
    )
    for a, group, yl in zip(axs, series, ("angle [deg]", "rate [deg/s]", "u [us]")):
        for k, (name, v) in enumerate(group):
            tt, vv = _thin(t, np.asarray(v, dtype=float))
            a.plot(tt, vv, lw=0.8, color=f"C{k}", label=name)
        a.set_ylabel(yl)
        a.legend(loc="upper right", fontsize=7)
        a.grid(alpha=0.3)
    axs[-1].set_xlabel("time [s]")
    return _ret(axs, "Closed-loop rig (angle P, rate PID); the excitation is added at the plant input.")


def attitude(angles: Any, ts: float, ax: Any = None, labels: Sequence[str] = ("roll", "pitch", "yaw")) -> Any:
    """Attitude estimates over time: ``angles`` (N, k) in degrees (the Euler angles of
    :func:`quadid.filters.quaternion_to_euler`, or the columns of a complementary filter),
    sampled every ``ts`` seconds."""
    x = as_float_array(angles, "angles")
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] > 8:
        raise ShapeError(f"angles: expected shape (N,) or (N, k) with k <= 8, got {x.shape}")
    step = positive(ts, "ts")
    if isinstance(labels, str) or not isinstance(labels, (list, tuple)) or not all(isinstance(s, str) for s in labels):
        raise InvalidParameterError(f"labels = {labels!r}: expected a list of names")
    (a,) = _axes(ax)
    t = step * np.arange(x.shape[0])
    for j in range(x.shape[1]):
        tt, vv = _thin(t, x[:, j])
        a.plot(tt, vv, lw=0.8, color=f"C{j}", label=labels[j] if j < len(labels) else f"angle {j}")
    a.set_xlabel("time [s]")
    a.set_ylabel("angle [deg]")
    a.legend(loc="upper right", fontsize=8)
    a.grid(alpha=0.3)
    return _ret([a], "Attitude estimate; complementary filter angle = beta (angle + rate ts) + (1 - beta) acc_angle (eq 5.2).")


def cutoff(proposal: Any, ax: Any = None, unit: str = "signal unit") -> Any:
    """The PSD a :class:`~quadid.filters.CutoffProposal` was made from, with ``f_max`` and the
    proposed cut-off marked."""
    _need(proposal, ("freqs", "psd", "f_max", "cutoff", "fs", "factor"), "a CutoffProposal", "proposal")
    psd = np.asarray(proposal.psd, dtype=float)
    f = np.asarray(proposal.freqs, dtype=float)
    if psd.ndim == 2 and psd.shape[0] == f.size:  # one column per channel
        psd = psd.T
    names: Union[str, List[str]] = (
        "PSD" if psd.ndim == 1 or psd.shape[0] == 1 else [f"PSD, channel {k}" for k in range(psd.shape[0])]
    )
    a = spectrum(f, psd, ax=ax, unit=unit, label=names)
    a.axvline(proposal.f_max, color="C2", ls="--", lw=0.9, label=f"f_max {proposal.f_max:.3g} Hz")
    a.axvline(proposal.cutoff, color="C3", ls="-.", lw=0.9, label=f"cut-off {proposal.cutoff:.3g} Hz")
    a.legend(loc="upper right", fontsize=8)
    return _ret(
        [a],
        f"Cut-off rule: f_cutoff = {proposal.factor:g} f_max, f_max the band holding {100 * proposal.energy:g} % of the power.",
    )


def timeline(log: Any, topics: Optional[Sequence[str]] = None, ax: Any = None, max_topics: int = 30) -> Any:
    """Record times of each topic of a :class:`~quadid.logs.FlightLog` (one row per topic
    instance), logger dropouts shaded red, damage (undecoded byte ranges) in the title."""
    _need(log, ("topic_info", "dropouts", "damage", "start_timestamp"), "a FlightLog", "log")
    rows = [r for r in log.topic_info() if r["rate"] or r["records"]]
    if topics is not None:
        if isinstance(topics, str) or not isinstance(topics, (list, tuple)) or not all(isinstance(t, str) for t in topics):
            raise InvalidParameterError(f"topics = {topics!r}: expected a list of topic names")
        rows = [r for r in rows if r["name"] in topics]
    if isinstance(max_topics, bool) or not isinstance(max_topics, int) or not 1 <= max_topics <= 500:
        raise InvalidParameterError(f"max_topics = {max_topics!r}: expected an integer in 1..500")
    rows = rows[:max_topics]
    (a,) = _axes(ax, 1, height=max(2.5, 0.28 * len(rows) + 1.2))
    t_ref = log.start_timestamp * 1e-6
    labels = []
    for k, r in enumerate(rows):
        labels.append(f"{r['name']}[{r['instance']}] {r['rate']:.0f} Hz")
        try:
            t = np.asarray(log[r["name"], r["instance"]].t, dtype=float) - t_ref
        except Exception:  # noqa: BLE001 - a topic not decoded (not selected) has no times
            continue
        (tt,) = _thin(t)
        a.plot(tt, np.full(tt.size, k), "|", color=f"C{k % 10}", ms=6)
    for d in log.dropouts:
        t0 = d.timestamp * 1e-6 - t_ref
        a.axvspan(t0, t0 + d.duration, color="C3", alpha=0.3)
    a.set_yticks(range(len(rows)), labels, fontsize=7)
    a.set_xlabel("time since the log's start [s]")
    a.set_ylabel("topic [-]")
    dmg = f"{len(log.damage)} damaged byte range(s)" if log.damage else "no damage"
    a.set_title(f"{len(rows)} topics, {len(log.dropouts)} dropout(s), {dmg}", fontsize=9)
    a.grid(alpha=0.3, axis="x")
    return _ret([a], "Each tick is one record; red spans are time the logger reported as lost (dropouts).")


# -- compare results ------------------------------------------------------------------------


def compare_result(res: Any, ax: Any = None) -> Any:
    """Measured output and the simulated or predicted one of a :class:`~quadid.CompareResult`
    (or of the list :func:`quadid.compare` returns for several experiments), the fit % in the
    legend. The result carries the series it was computed from."""
    from .ident import CompareResult

    items = list(res) if isinstance(res, (list, tuple)) else [res]
    if not items or not all(isinstance(r, CompareResult) for r in items):
        raise InvalidParameterError(f"res: expected a CompareResult or a list of them, got {type(res).__name__}")
    traces: List[Dict[str, Any]] = [r._trace for r in items if r._trace is not None]
    if len(traces) != len(items):
        raise InvalidParameterError(
            "res: this CompareResult carries no series (it was loaded or built by hand); draw plot.compare(model, data)"
        )
    (a,) = _axes(ax)
    first = traces[0]
    how = "simulated" if first["horizon"] is None else f"{int(first['horizon'])}-step predicted"
    for k, (r, tr) in enumerate(zip(items, traces)):
        tt, yy, pp = _thin(tr["t"], tr["y"], tr["yhat"])
        a.plot(tt, yy, color="0.3", lw=0.9, label="measured" if k == 0 else None)
        label = f"{how} (fit {float(r):.2f} %)" if len(items) == 1 else f"{how}, experiment {k + 1} (fit {float(r):.2f} %)"
        a.plot(tt, pp, color=f"C{k % 9 + 1}", lw=0.9, label=label)
    a.set_xlabel("time [s]")
    a.set_ylabel(f"{first['name']} [{first['unit']}]")
    a.set_title(first["title"])
    a.legend(loc="upper right", fontsize=8)
    a.grid(alpha=0.3)
    return _ret([a], "fit = 100 (1 - |y - yhat| / |y - mean(y)|) % over t >= t0 (MATLAB's compare convention).")


def peaks(res: Any, data: Any, ax: Any = None) -> Any:
    """The spectrum ``data = (freqs, psd)`` a :class:`~quadid.vibration.PeaksResult` was found
    in, its peaks marked (:func:`spectrum`)."""
    if not isinstance(data, (list, tuple)) or len(data) != 2:
        raise InvalidParameterError(
            f"data: expected the spectrum (freqs, psd) the peaks were found in, got {type(data).__name__}"
        )
    return spectrum(data[0], data[1], peaks=res, ax=ax)


# -- frequency response, model comparison, prediction-error sweep ----------------------------

#: largest k of a +-k sd band drawn on a Bode plot
MAX_BAND_K = 10.0


def _band_k(k: Any) -> float:
    ok = isinstance(k, (int, float, np.integer, np.floating)) and not isinstance(k, (bool, np.bool_))
    kk = float(k) if ok else math.nan
    if not (math.isfinite(kk) and 0.0 <= kk <= MAX_BAND_K):
        raise InvalidParameterError(f"k = {k!r}: expected a number of standard deviations in [0, {MAX_BAND_K:g}]")
    return kk


def _freq_response(fr: Any, name: str) -> Any:
    from .ident import FrequencyResponse

    if not isinstance(fr, FrequencyResponse):
        raise InvalidParameterError(f"{name}: expected a FrequencyResponse, got {type(fr).__name__}")
    return fr


def _rows(v: Any) -> np.ndarray:
    return np.atleast_2d(np.asarray(v, dtype=float))


def _draw_bode(fr: Any, a_m: Any, a_p: Any, k: float, style: Mapping[str, Any], tag: str) -> None:
    # One line per input on the magnitude (dB) and phase (deg) panels, and where the response
    # has finite standard deviations the linearised band mag_db -+ k sd_mag_db, phase -+ k sd_phase.
    b = fr.bode(k)
    w = b["w"]
    for i, name in enumerate(fr.input_names):
        color = style.get("color") or f"C{i}"
        label = f"{tag} {name} -> {fr.output_name}" if fr.n_inputs > 1 else f"{tag}"
        for a, key in ((a_m, "mag_db"), (a_p, "phase_deg")):
            y = _rows(b[key])[i]
            a.plot(w, y, style.get("fmt", "-"), color=color, lw=style.get("lw", 1.0), ms=3, label=label)
            lo, hi = _rows(b[key + "_lo"])[i], _rows(b[key + "_hi"])[i]
            ok = np.isfinite(lo) & np.isfinite(hi)
            if ok.any() and k > 0:
                a.fill_between(w, lo, hi, where=ok, color=color, alpha=0.2, lw=0, label=f"+-{k:g} sd")


def _bode_axes(a_m: Any, a_p: Any) -> None:
    a_m.set_ylabel("magnitude [dB]")
    a_p.set_ylabel("phase [deg]")
    for a in (a_m, a_p):
        a.set_xscale("log")
        a.set_xlabel("frequency [rad/s]")
        a.grid(alpha=0.3, which="both")
        a.legend(loc="best", fontsize=8)


def bode(fr: Any, ax: Any = None, k: float = 3.0) -> Any:
    """Bode plot of a :class:`~quadid.ident.FrequencyResponse`: magnitude in dB (top) and
    unwrapped phase in degrees (middle) against frequency in rad/s on a log axis, with the
    ``+-k`` standard-deviation band where the response has one (a model with a covariance,
    the non-parametric estimates), and the coherence (bottom) where the estimate carries one.
    Two or three panels."""
    fr = _freq_response(fr, "fr")
    kk = _band_k(k)
    coh = fr.coherence
    axs = _axes(ax, 3 if coh is not None else 2, height=2.6)
    _draw_bode(fr, axs[0], axs[1], kk, {"fmt": "-" if fr.method == "model" else ".-"}, fr.method)
    _bode_axes(axs[0], axs[1])
    if coh is not None:
        a_c = axs[2]
        a_c.plot(fr.w, coh, color="C2", lw=1.0, label="coherence")
        a_c.set_xscale("log")
        a_c.set_ylim(-0.02, 1.02)
        a_c.set_xlabel("frequency [rad/s]")
        a_c.set_ylabel("coherence [-]")
        a_c.grid(alpha=0.3, which="both")
        a_c.legend(loc="best", fontsize=8)
    nyq = math.pi / fr.ts
    axs[0].set_title(f"{fr.method}: {fr.output_name} <- {', '.join(fr.input_names)}, Nyquist {nyq:.4g} rad/s", fontsize=9)
    text = (
        f"|G| in dB = 20 log10 |G(e^(i w ts))|; bands +-{kk:g} sd, linearised: "
        "sd of |G| in dB = (20 / ln 10) sd_mag / |G|, sd of the phase = sd_phase."
    )
    if coh is not None:
        text += " Coherence = |S_yu|^2 / (S_uu S_yy): near 1 where y is explained linearly by u."
    return _ret(axs, text)


def bode_overlay(model: Any, nonparam: Any, ax: Any = None, k: float = 3.0) -> Any:
    """The standard check of a parametric model: its frequency response (a
    :class:`~quadid.PolyModel`, evaluated on the estimate's frequencies, or a
    :class:`~quadid.ident.FrequencyResponse` of method ``"model"``) over a non-parametric
    estimate (:func:`quadid.spa`, ``etfe``, ``h1``, ``closed_loop_frf``), both with their
    ``+-k`` sd bands. Two panels: magnitude in dB and phase in degrees against rad/s."""
    from .ident import PolyModel

    nonparam = _freq_response(nonparam, "nonparam")
    if nonparam.method == "model":
        raise InvalidParameterError(
            "nonparam: expected a non-parametric estimate (spa, etfe, h1, indirect), got a model's response"
        )
    kk = _band_k(k)
    if isinstance(model, PolyModel):
        if model.n_inputs != nonparam.n_inputs:
            raise InvalidParameterError(f"model has {model.n_inputs} input(s), the estimate {nonparam.n_inputs}")
        if abs(model.ts - nonparam.ts) > 1e-9 * nonparam.ts:
            raise InvalidParameterError(f"model.ts = {model.ts:g} s but the estimate's ts = {nonparam.ts:g} s")
        par = model.freqresp(nonparam.w)
    else:
        par = _freq_response(model, "model")
        if par.n_inputs != nonparam.n_inputs:
            raise InvalidParameterError(f"model has {par.n_inputs} input(s), the estimate {nonparam.n_inputs}")
    a_m, a_p = _axes(ax, 2)
    _draw_bode(nonparam, a_m, a_p, kk, {"fmt": ".", "color": "0.45", "lw": 0.8}, nonparam.method)
    _draw_bode(par, a_m, a_p, kk, {"fmt": "-", "color": "C3", "lw": 1.4}, "model")
    _bode_axes(a_m, a_p)
    a_m.set_title(f"model over the {nonparam.method} estimate of {nonparam.output_name}", fontsize=9)
    return _ret(
        [a_m, a_p],
        f"A model that explains the data lies inside the non-parametric estimate's +-{kk:g} sd band where the "
        "estimate is reliable (high coherence, enough input power).",
    )


def model_comparison(cmp: Any, ax: Any = None) -> Any:
    """Fit % of each model (a bar) on each data set (a group) of a
    :class:`~quadid.ident.ModelComparison` (the thesis' Table 5.15); a missing bar is a model
    whose simulation diverged on that set."""
    from .ident import ModelComparison

    if not isinstance(cmp, ModelComparison):
        raise InvalidParameterError(f"cmp: expected a ModelComparison, got {type(cmp).__name__}")
    (a,) = _axes(ax)
    x = np.arange(len(cmp.datasets))
    n = max(1, len(cmp.rows))
    w = 0.8 / n
    best = cmp.best_or_none()
    for j, r in enumerate(cmp.rows):
        fits = [r["fit"].get(c) for c in cmp.datasets]
        vals = np.array([np.nan if f is None else float(f) for f in fits])
        label = f"{r['name']} (d = {r['n_params']})" + (" best" if r["name"] == best else "")
        xs = x + (j - (n - 1) / 2) * w
        bars = a.bar(xs, vals, w, label=label, color=f"C{j % 10}")
        a.bar_label(bars, labels=["" if f is None else f"{float(f):.1f}" for f in fits], fontsize=7)
        for xi, f in zip(xs, fits):
            if f is None:  # bar_label leaves a NaN bar unlabelled: say why it is missing
                a.text(xi, 0.0, "diverged", rotation=90, ha="center", va="bottom", fontsize=7)
    a.set_xticks(x, list(cmp.datasets))
    a.set_xlabel("data set [-]")
    a.set_ylabel("fit [%]")
    how = "simulation" if cmp.horizon is None else f"{cmp.horizon}-step prediction"
    a.set_title(f"{len(cmp.rows)} models on {len(cmp.datasets)} data set(s), {how}", fontsize=9)
    a.axhline(0.0, color="k", lw=0.6)
    a.legend(loc="best", fontsize=8)
    a.grid(alpha=0.3, axis="y")
    return _ret([a], "fit = 100 (1 - |y - yhat| / |y - mean(y)|) %; a missing bar is a simulation that diverged.")


def pem_sweep(sw: Any, ax: Any = None) -> Any:
    """Criterion of every rankable structure of a :class:`~quadid.ident.PemSweepResult`
    against its number of parameters, the chosen structure marked."""
    from .ident import _CRITERION_COLUMN_PEM, _FAMILY_ORDERS, PemSweepResult

    if not isinstance(sw, PemSweepResult):
        raise InvalidParameterError(f"sw: expected a PemSweepResult, got {type(sw).__name__}")
    col = _CRITERION_COLUMN_PEM[sw.criterion]
    (a,) = _axes(ax)
    rows = [r for r in sw.table if sw._rankable(r) and math.isfinite(float(r[col]))]
    best = sw.best_row
    orders = " ".join(f"{o}={best[o]}" for o in _FAMILY_ORDERS[sw.family])
    return _criterion_scatter(
        a,
        rows,
        col,
        sw.criterion,
        best,
        f"chosen {orders}",
        f"{sw.family.upper()} sweep: {len(sw.table)} structures, chosen by {sw.criterion}",
        "V = the mean squared prediction error on the structure's rows",
        ms=5,
        fontsize=9,
    )


# -- ANFIS ----------------------------------------------------------------------------------


def _anfis_net(model: Any) -> Any:
    from .anfis import AnfisModel, NarxModel

    if isinstance(model, NarxModel):
        return model.network
    if isinstance(model, AnfisModel):
        return model
    raise InvalidParameterError(f"model: expected an AnfisModel or a NarxModel, got {type(model).__name__}")


#: largest magnitude of a membership function's parameters and points
MAX_MF_ABS = 1e150


def mf_values(kind: str, params: Any, x: Any) -> np.ndarray:
    """Membership degrees of the MF ``kind`` with parameters ``params`` (the order of
    :data:`quadid.anfis.MF_KINDS`) at the points ``x``: gaussian ``exp(-(x - c)^2 / sigma^2)``,
    bell ``1 / (1 + |(x - c) / a|^(2 b))``, triangular and trapezoidal piecewise linear."""
    from .anfis import MF_KINDS

    if not isinstance(kind, str) or kind not in MF_KINDS:
        raise InvalidParameterError(f"kind = {kind!r}: must be one of {tuple(MF_KINDS)}")
    # Bounded so that every difference and ratio below stays a number (inf at worst, never NaN).
    p = as_float_array(params, "params", ndim=1, max_abs=MAX_MF_ABS)
    if p.size != len(MF_KINDS[kind]):
        raise ShapeError(f"params: a {kind} MF has {len(MF_KINDS[kind])} parameters, got {p.size}")
    xs = as_float_array(x, "x", ndim=1, max_abs=MAX_MF_ABS)
    with np.errstate(over="ignore", under="ignore", divide="ignore", invalid="ignore"):
        if kind == "gaussian":
            c, s = p
            if s == 0:
                return (xs == c).astype(float)
            return np.exp(-(((xs - c) / s) ** 2))
        if kind == "bell":
            a_, b_, c = p
            if a_ == 0:
                return (xs == c).astype(float)
            return 1.0 / (1.0 + np.abs((xs - c) / a_) ** (2.0 * b_))
        if kind == "triangular":
            a_, b_, c = p
            up = np.where(b_ > a_, (xs - a_) / (b_ - a_ if b_ > a_ else 1.0), (xs >= b_).astype(float))
            dn = np.where(c > b_, (c - xs) / (c - b_ if c > b_ else 1.0), (xs <= b_).astype(float))
            return np.clip(np.minimum(up, dn), 0.0, 1.0)
        a_, b_, c, d = p
        up = np.where(b_ > a_, (xs - a_) / (b_ - a_ if b_ > a_ else 1.0), (xs >= b_).astype(float))
        dn = np.where(d > c, (d - xs) / (d - c if d > c else 1.0), (xs <= c).astype(float))
        return np.clip(np.minimum(np.minimum(up, 1.0), dn), 0.0, 1.0)


def _mf_span(kind: str, sets: Sequence[np.ndarray]) -> Tuple[float, float]:
    # The plotted range covers every MF's support (+-3 widths around a gaussian or bell centre).
    lo, hi = math.inf, -math.inf
    for m in sets:
        for p in m:
            if kind == "gaussian":
                c, s = p[0], abs(p[1])
                lo, hi = min(lo, c - 3 * s), max(hi, c + 3 * s)
            elif kind == "bell":
                c, s = p[2], abs(p[0])
                lo, hi = min(lo, c - 3 * s), max(hi, c + 3 * s)
            else:
                lo, hi = min(lo, float(np.min(p))), max(hi, float(np.max(p)))
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi - lo > 1e300:
        raise InvalidParameterError("model: the membership functions span beyond the drawable range")
    if hi <= lo:
        lo, hi = lo - 1.0, hi + 1.0
    return lo, hi


#: points on which each membership function is drawn
MF_POINTS = 201


def anfis_mfs(model: Any, ax: Any = None) -> Any:
    """Membership functions of each input of an :class:`~quadid.anfis.AnfisModel` (or the
    network of a :class:`~quadid.anfis.NarxModel`) after training (solid) and, where the model
    keeps them (``info["initial_mfs"]``, set by :func:`quadid.anfis.fit`), before training
    (dashed). One panel per input, drawn on ``MF_POINTS`` points over the MFs' support."""
    net = _anfis_net(model)
    init = net.info.get("initial_mfs")
    before: Optional[List[np.ndarray]] = None
    if isinstance(init, list) and len(init) == net.n_inputs:
        try:
            cand = [np.asarray(m, dtype=float) for m in init]
        except (TypeError, ValueError):
            cand = []
        if len(cand) == net.n_inputs and all(c.shape == m.shape and np.isfinite(c).all() for c, m in zip(cand, net.mfs)):
            before = cand
    axs = _axes(ax, net.n_inputs, height=2.2)
    for i, a in enumerate(axs):
        sets = [net.mfs[i]] + ([before[i]] if before is not None else [])
        lo, hi = _mf_span(net.mf, sets)
        x = np.linspace(lo, hi, MF_POINTS)
        labels = net._labels(i)
        for j, p in enumerate(net.mfs[i]):
            a.plot(x, mf_values(net.mf, p, x), "-", color=f"C{j % 10}", lw=1.2, label=f"{labels[j]} (trained)")
        if before is not None:
            for j, p in enumerate(before[i]):
                a.plot(x, mf_values(net.mf, p, x), "--", color=f"C{j % 10}", lw=0.8, label=f"{labels[j]} (initial)")
        a.set_xlabel(f"{net.input_names[i]} [input unit]")
        a.set_ylabel("membership [-]")
        a.set_ylim(-0.03, 1.05)
        a.legend(loc="upper right", fontsize=7)
        a.grid(alpha=0.3)
    axs[0].set_title(f"{net.mf} MFs of {net.n_inputs} input(s), {net.n_rules} rules", fontsize=9)
    how = net.membership(0)["convention"]
    extra = "; dashed: before training" if before is not None else ""
    return _ret(axs, f"Membership degree mu(x) = {how}; solid: after training{extra}.")


def anfis_history(model: Any, ax: Any = None) -> Any:
    """Training (and checking, where there was a checking set) RMSE per epoch of an
    :class:`~quadid.anfis.AnfisModel` or :class:`~quadid.anfis.NarxModel`, the kept (best)
    epoch marked."""
    net = _anfis_net(model)
    h = net.history
    tr = np.asarray(h["rmse_train"], dtype=float)
    if tr.size == 0:
        raise InvalidParameterError("model: the network has no training history (built by hand or loaded without one)")
    (a,) = _axes(ax)
    ep = np.asarray(h["epoch"], dtype=float)
    a.plot(ep, tr, "o-", color="C0", ms=3, lw=1.0, label="training RMSE")
    chk = np.asarray(h["rmse_check"], dtype=float)
    if chk.size == tr.size:
        a.plot(ep, chk, "s-", color="C1", ms=3, lw=1.0, label="checking RMSE")
    b = net.best_epoch
    if b < tr.size:
        yb = chk[b] if chk.size == tr.size else tr[b]
        a.plot([b], [yb], "*", color="C3", ms=14, label=f"kept epoch {b}")
        a.axvline(b, color="C3", ls=":", lw=0.8)
    a.set_xlabel("epoch [-]")
    a.set_ylabel(f"RMSE [{net.output_name} unit]")
    a.set_title(f"{tr.size} epochs, stopped by {net.termination}", fontsize=9)
    if np.all(tr > 0) and (chk.size == 0 or np.all(chk > 0)):
        a.set_yscale("log")
    a.legend(loc="upper right", fontsize=8)
    a.grid(alpha=0.3, which="both")
    return _ret(
        [a],
        "RMSE = sqrt(mean((y - yhat)^2)) per epoch of the hybrid rule (least squares consequents, gradient premises); "
        "the kept epoch is the one of least checking RMSE (training RMSE without a checking set).",
    )


def selection(sel: Any, ax: Any = None) -> Any:
    """Checking RMSE of every input set tried by :func:`quadid.anfis.select_inputs`, grouped by
    stage (one stage for an exhaustive search), the best set of each stage labelled and the
    selected set starred."""
    from .anfis import Selection

    if not isinstance(sel, Selection):
        raise InvalidParameterError(f"sel: expected a Selection, got {type(sel).__name__}")
    if not sel.table:
        raise InvalidParameterError("sel: the selection tried no input set")
    (a,) = _axes(ax)
    stages = np.array([r["stage"] for r in sel.table], dtype=float)
    chk = np.array([r["rmse_check"] for r in sel.table], dtype=float)
    a.plot(stages, chk, "o", color="C0", ms=4, mfc="none", label=f"{len(sel.table)} sets tried")
    for s in sorted(set(int(v) for v in stages)):
        rows = [r for r in sel.table if r["stage"] == s]
        b = min(rows, key=lambda r: r["rmse_check"])
        a.annotate(", ".join(b["inputs"]), (s, b["rmse_check"]), textcoords="offset points", xytext=(5, -10), fontsize=7)
    chosen = [r for r in sel.table if sorted(r["inputs"]) == sorted(sel.selected)]
    if chosen:
        c = min(chosen, key=lambda r: r["rmse_check"])
        a.plot([c["stage"]], [c["rmse_check"]], "*", color="C3", ms=14, label=f"selected {', '.join(sel.selected)}")
    a.set_xticks(sorted(set(int(v) for v in stages)))
    a.set_xlabel("stage (from 0: one input more per stage) [-]")
    a.set_ylabel("checking RMSE [output unit]")
    a.set_title(f"input selection ({sel.method}) among {len(sel.candidates)} candidates", fontsize=9)
    a.legend(loc="upper right", fontsize=8)
    a.grid(alpha=0.3)
    return _ret([a], "Each set is trained briefly and ranked by its checking RMSE (Jang 1996); lower is better.")


# -- logs: step response ----------------------------------------------------------------------


def step_response(sr: Any, ax: Any = None) -> Any:
    """Mean unit-step response of a :class:`~quadid.logs.StepResponse` with its +-1 spread
    band (the weighted standard deviation over windows), the final value, the 10-90 % rise and
    the peak (overshoot) marked."""
    from .logs import StepResponse

    if not isinstance(sr, StepResponse):
        raise InvalidParameterError(f"sr: expected a StepResponse, got {type(sr).__name__}")
    (a,) = _axes(ax)
    t, r, s = sr.t, sr.response, sr.spread
    a.plot(t, r, color="C0", lw=1.2, label=f"mean of {sr.n_windows} windows")
    a.fill_between(t, r - s, r + s, color="C0", alpha=0.2, lw=0, label="+-1 spread")
    a.axhline(sr.final_value, color="0.4", ls="--", lw=0.8, label=f"final value {sr.final_value:.3f}")
    if sr.rise_time is not None:
        t10 = _first_crossing(t, r, 0.1 * sr.final_value)
        if t10 is not None:
            a.axvspan(t10, t10 + sr.rise_time, color="C2", alpha=0.15, label=f"rise 10-90 % {1e3 * sr.rise_time:.1f} ms")
    if sr.overshoot is not None:
        a.plot([sr.peak_time], [sr.peak], "v", color="C3", ms=8, label=f"peak {sr.peak:.3f}, overshoot {sr.overshoot:.1f} %")
    if sr.settling_time is not None:
        a.axvline(sr.settling_time, color="C4", ls=":", lw=0.9, label=f"settled {1e3 * sr.settling_time:.1f} ms")
    a.set_xlabel("time [s]")
    a.set_ylabel("unit-step response [-]")
    a.set_title(
        f"step response{'' if sr.axis is None else ' (' + sr.axis + ')'}, {sr.n_windows} of {sr.n_windows_total} windows",
        fontsize=9,
    )
    a.legend(loc="lower right", fontsize=8)
    a.grid(alpha=0.3)
    return _ret(
        [a],
        "Setpoint to rate, deconvolved per window (H = Z X* / (|X|^2 + reg mean |X|^2)) and integrated; "
        "rise = time from 10 % to 90 % of the final value, overshoot = 100 (peak - final) / final %.",
    )


def _first_crossing(t: np.ndarray, y: np.ndarray, level: float) -> Optional[float]:
    # The first time y reaches level, interpolated linearly between samples.
    idx = np.nonzero(y >= level)[0] if level >= 0 else np.nonzero(y <= level)[0]
    if idx.size == 0:
        return None
    k = int(idx[0])
    if k == 0 or y[k] == y[k - 1]:
        return float(t[k])
    return float(t[k - 1] + (level - y[k - 1]) * (t[k] - t[k - 1]) / (y[k] - y[k - 1]))


# -- batch: fleet distributions ---------------------------------------------------------------

_FLEET_UNITS = {
    "dc_gain": "rad/s per unit setpoint",
    "bandwidth_hz": "Hz",
    "crossover_hz": "Hz",
    "dominant_hz": "Hz",
    "dominant_zeta": "-",
    "dominant_radius": "-",
    "vib_strength": "g",
    "fit_percent": "%",
    "aic": "-",
    "p_white": "-",
    "p_indep": "-",
}


def fleet(result: Any, figures: Optional[Sequence[str]] = None, ax: Any = None) -> Any:
    """Fleet distributions of the identified figures of a batch (a
    :class:`~quadid.batch.BatchResult` or a :class:`~quadid.batch.Catalog`): one panel per
    figure (default :data:`quadid.batch.DEVIATION_FIGURES`), one column per vehicle and axis with
    every log's value, the interquartile box and median of :func:`quadid.batch.fleet_summary`,
    and the flagged (deviating) logs marked in red."""
    from .batch import DEVIATION_FIGURES, BatchResult, Catalog, fleet_summary

    if not isinstance(result, (BatchResult, Catalog)):
        raise InvalidParameterError(f"result: expected a BatchResult or a Catalog, got {type(result).__name__}")
    figs = list(DEVIATION_FIGURES) if figures is None else figures
    if isinstance(figs, str) or not isinstance(figs, (list, tuple)) or not figs or not all(f in _FLEET_UNITS for f in figs):
        raise InvalidParameterError(f"figures = {figures!r}: expected a non-empty list of {sorted(_FLEET_UNITS)}")
    rows = result.rows()
    if not rows:
        raise InvalidParameterError("result: the batch holds no result to draw (every log failed or none was run)")

    def known(fig: str) -> bool:
        return any(r.get(fig) is not None and math.isfinite(float(r[fig])) for r in rows)

    if figures is None:
        # The default panels leave out figures no log has (vib_strength without accelerometer data).
        figs = [f for f in figs if known(f)] or figs[:1]
    summ = fleet_summary(rows)
    groups = sorted({(str(r.get("vehicle") or "(unknown)"), str(r.get("axis"))) for r in rows})
    flagged = {(str(f["path"]), f["axis"], f["figure"]) for f in summ["flagged"]}
    axs = _axes(ax, len(figs), height=2.6)
    for a, fig in zip(axs, figs):
        for gx, (veh, axis) in enumerate(groups):
            vals: List[float] = []
            bad: List[float] = []
            for r in rows:
                if (str(r.get("vehicle") or "(unknown)"), str(r.get("axis"))) != (veh, axis):
                    continue
                v = r.get(fig)
                if v is None or not math.isfinite(float(v)):
                    continue
                (bad if (str(r.get("path")), axis, fig) in flagged else vals).append(float(v))
            if vals:
                a.plot(np.full(len(vals), float(gx)), vals, "o", color="C0", ms=4, mfc="none", label="log" if gx == 0 else None)
            if bad:
                a.plot(np.full(len(bad), float(gx)), bad, "x", color="C3", ms=8, mew=1.5, label="flagged log")
            st = summ["vehicles"].get(veh, {}).get(axis, {}).get(fig)
            if st is not None:
                a.add_patch(_box(gx, st["q25"], st["q75"]))
                a.plot([gx - 0.25, gx + 0.25], [st["median"]] * 2, color="k", lw=1.4)
        a.set_xticks(range(len(groups)), [f"{v}\n{x}" for v, x in groups], fontsize=7)
        a.set_xlim(-0.6, max(len(groups), 1) - 0.4)
        a.set_xlabel("vehicle / axis [-]")
        a.set_ylabel(f"{fig} [{_FLEET_UNITS[fig]}]")
        a.grid(alpha=0.3, axis="y")
        handles, labels = a.get_legend_handles_labels()
        uniq = dict(zip(labels, handles))
        if uniq:
            a.legend(uniq.values(), uniq.keys(), loc="upper right", fontsize=7)
    axs[0].set_title(f"{len(rows)} results of {len(groups)} vehicle/axis group(s), {len(summ['flagged'])} flagged", fontsize=9)
    return _ret(
        axs,
        "Boxes span the quartiles, bars the median per vehicle and axis; a log is flagged when "
        "|x - median| / max(1.4826 MAD, 0.05 |median|) > 6 against its vehicle's earlier logs.",
    )


def _box(x: float, lo: float, hi: float) -> Any:
    from matplotlib.patches import Rectangle

    return Rectangle((x - 0.25, lo), 0.5, hi - lo, facecolor="C0", alpha=0.15, edgecolor="C0", lw=0.8)


# -- dispatch: the figures of each kind of result ---------------------------------------------
#
# A kind of result is a class, named "module.Class" (base classes count), or the "kind" of a
# saved JSON dict. Each kind has an ordered list of figure functions: fn(result, ax=None) or,
# registered with data=True, fn(result, data, ax=None) for figures that need what the result
# does not hold (the raw samples of a calibration, the validation data of a model). A result's
# ``plot(ax=None)`` method draws the first figure that needs no data (:func:`draw`); a report
# section draws every figure it has the data for (:func:`figures`). Adding a kind of result is
# one figure function and one ``register`` call.


class _Figure:
    __slots__ = ("fn", "data")

    def __init__(self, fn: Callable[..., Any], data: bool) -> None:
        self.fn, self.data = fn, data


_FIGURES: Dict[str, List[_Figure]] = {}


def register(name: str, fn: Callable[..., Any], data: bool = False) -> None:
    """Adds ``fn`` to the figures of results of class ``name`` (``"quadid.ident.PolyModel"``:
    the class's module and qualified name) or of saved JSON ``kind`` ``name``. ``fn(result,
    ax=None)`` draws and returns its axes; with ``data=True`` it is ``fn(result, data,
    ax=None)`` and is drawn only where data are given. Registering the same function again for
    the same name moves it to the end instead of drawing it twice."""
    if not isinstance(name, str) or not name:
        raise InvalidParameterError(f"name = {name!r}: expected a class name such as 'quadid.ident.PolyModel' or a kind")
    if not callable(fn):
        raise InvalidParameterError(f"fn = {fn!r}: must be callable")
    if not isinstance(data, bool):
        raise InvalidParameterError(f"data = {data!r}: expected True or False")
    lst = [f for f in _FIGURES.get(name, []) if f.fn is not fn]
    lst.append(_Figure(fn, data))
    _FIGURES[name] = lst


def kinds() -> List[str]:
    """The names (classes and JSON kinds) that have registered figures, sorted."""
    return sorted(_FIGURES)


def _registered(obj: Any) -> List[_Figure]:
    if isinstance(obj, Mapping) and isinstance(obj.get("kind"), str) and obj["kind"] in _FIGURES:
        return _FIGURES[obj["kind"]]
    for cls in type(obj).__mro__:
        lst = _FIGURES.get(f"{cls.__module__}.{cls.__qualname__}")
        if lst:
            return lst
    return []


def has_figures(obj: Any) -> bool:
    """Whether ``obj``'s kind has registered figures."""
    return bool(_registered(obj))


def draw(obj: Any, ax: Any = None) -> Any:
    """The default figure of ``obj`` (the first registered one that needs no data); returns its
    axes. This is what every result's ``plot(ax=None)`` method calls."""
    for f in _registered(obj):
        if not f.data:
            return f.fn(obj, ax=ax)
    what = "needs data besides the result (see its plot method)" if _registered(obj) else "has no registered figure"
    raise InvalidParameterError(f"obj: a {type(obj).__name__} {what}")


def figures(obj: Any, data: Any = None) -> List[Any]:
    """Every registered figure of ``obj`` (new figures; their axes), those that need data only
    when ``data`` is given, in registration order."""
    out = []
    for f in _registered(obj):
        if f.data:
            if data is not None:
                out.append(f.fn(obj, data, ax=None))
        else:
            out.append(f.fn(obj, ax=None))
    return out


def _sweep_best_poles(sw: Any, ax: Any = None) -> Any:
    return poles(sw.best, ax=ax)


def _model_compare(model: Any, data: Any, ax: Any = None) -> Any:
    return compare(model, data, ax=ax)


for _name, _fn, _data in (
    ("quadid.data.IdData", iddata, False),
    ("quadid.ident.PolyModel", _model_compare, True),
    ("quadid.ident.PolyModel", poles, False),
    ("quadid.ident.SweepResult", sweep, False),
    ("quadid.ident.SweepResult", _sweep_best_poles, False),
    ("quadid.ident.ResidResult", resid, False),
    ("quadid.ident.CompareResult", compare_result, False),
    ("quadid.calib.AccelCalibration", calibration, True),
    ("quadid.calib.MagCalibration", calibration, True),
    ("quadid.calib.MagCalibration", ellipsoid, True),
    ("quadid.vibration.StrengthResult", strength, False),
    ("quadid.vibration.BalanceReport", balance, False),
    ("quadid.vibration.PeaksResult", peaks, True),
    ("quadid.vibration.BinnedSpectrogram", binned_spectrogram, False),
    ("quadid.tune.CascadeResponse", response, False),
    ("quadid.tune.TuneResult", convergence, False),
    ("quadid.tune.LqrResult", poles, False),
    ("quadid.greybox.TestBedResult", test_bed, False),
    ("quadid.greybox.CoefficientFit", coefficient_fit, False),
    ("quadid.quadsim.Experiment", experiment, False),
    ("quadid.sim.RigRun", rig_run, False),
    ("quadid.filters.CutoffProposal", cutoff, False),
    ("quadid.logs.FlightLog", timeline, False),
    ("quadid.ident.FrequencyResponse", bode, False),
    ("quadid.ident.ModelComparison", model_comparison, False),
    ("quadid.ident.PemSweepResult", pem_sweep, False),
    ("quadid.ident.PemSweepResult", _sweep_best_poles, False),
    ("quadid.anfis.AnfisModel", anfis_mfs, False),
    ("quadid.anfis.AnfisModel", anfis_history, False),
    ("quadid.anfis.NarxModel", anfis_mfs, False),
    ("quadid.anfis.NarxModel", anfis_history, False),
    ("quadid.anfis.Selection", selection, False),
    ("quadid.logs.StepResponse", step_response, False),
    ("quadid.batch.BatchResult", fleet, False),
    ("quadid.batch.Catalog", fleet, False),
):
    register(_name, _fn, data=_data)
