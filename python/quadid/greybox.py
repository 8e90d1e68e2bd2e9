"""Grey-box estimation of the physical parameters (THESIS §6, ch. 5.7.1).

- :func:`test_bed`: thrust ``F = kT w^2`` and drag torque ``Q = ktau w^2`` fitted through the
  origin from a test-bed sweep, with standard deviations and residual-plot data;
- :func:`pwm_speed_map`: the ESC's affine PWM-to-speed map and its start pulse;
- :func:`motor_time_constant`: first-order time constant (and dead time) from a step;
- :func:`estimate_period`: robust period of a recorded oscillation;
- :func:`bifilar_inertia` (eq 5.2-5.4) from periods or a recording, :func:`pendulum_check`
  (``g = 4 pi^2 L / T^2``, eq 5.5), both with first-order uncertainty propagation;
- :func:`hover_model`: the hover linearisation of eq 4.12 as a state space, ready for
  :func:`quadid.tune.lqr`.

The numbers come from the Rust core (``quadcore::greybox``).
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np

from . import _core
from ._arrays import as_float_array, positive
from .errors import InvalidParameterError, ShapeError

__all__ = [
    "CoefficientFit",
    "TestBedResult",
    "test_bed",
    "fit_through_origin",
    "PwmMap",
    "pwm_speed_map",
    "StepResult",
    "motor_time_constant",
    "PeriodResult",
    "estimate_period",
    "InertiaResult",
    "bifilar_inertia",
    "GravityCheck",
    "pendulum_check",
    "HoverModel",
    "hover_model",
]


def __dir__() -> List[str]:
    return sorted(__all__)


SCHEMA = "quadid/1"


def _checked(raw: Mapping[str, Any], what: str) -> Mapping[str, Any]:
    """Finite inputs near the float range (1e300) can overflow inside a fit (squares, sums of
    squares, variances): that is refused naming the inputs, never returned as inf or NaN."""
    for k, v in raw.items():
        arr = np.asarray(v)
        if arr.dtype.kind in "fc" and arr.size and not np.all(np.isfinite(arr)):
            raise InvalidParameterError(
                f"{what}: the fit overflows the float range ({k} is not finite); rescale the data to a realistic size"
            )
    return raw


def _real(v: Any, name: str) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} = {v!r}: must be a number") from None
    if isinstance(v, bool) or not math.isfinite(x):
        raise InvalidParameterError(f"{name} = {v!r}: must be a finite number")
    return x


def _nonneg(v: Any, name: str) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} = {v!r}: must be a number") from None
    if not (math.isfinite(x) and x >= 0.0):
        raise InvalidParameterError(f"{name} = {v!r}: must be finite and >= 0")
    return x


def _pair(x: Any, y: Any, nx: str, ny: str, min_len: int = 2) -> Tuple[np.ndarray, np.ndarray]:
    a = as_float_array(x, nx, ndim=1, min_len=min_len)
    b = as_float_array(y, ny, ndim=1, min_len=min_len)
    if a.shape != b.shape:
        raise ShapeError(f"{nx} and {ny} must have the same length, got {a.shape[0]} and {b.shape[0]}")
    return a, b


class CoefficientFit:
    """``y = coef x`` through the origin: ``coef``, ``std`` (``sqrt(s^2 / sum x^2)``,
    ``s^2 = RSS/(n-1)``), ``rel_std`` (``std / |coef|``; inf when ``coef`` is 0), ``residuals``, ``rss``, ``r2`` (uncentred), ``n`` and the
    data ``x``, ``y`` for a residual plot."""

    def __init__(self, raw: Mapping[str, Any], x: np.ndarray, y: np.ndarray, name: str = "coef") -> None:
        self.name = name
        self.coef = float(raw["coef"])
        self.std = float(raw["std"])
        self.rel_std = self.std / abs(self.coef) if self.coef != 0 else math.inf
        self.residuals = np.asarray(raw["residuals"])
        self.rss = float(raw["rss"])
        self.r2 = float(raw["r2"])
        self.n = int(raw["n"])
        self.x, self.y = x, y

    def plot(self, ax: Any = None) -> Any:
        """Data and the fitted line (see :func:`quadid.plot.coefficient_fit`); returns the axes."""
        from . import plot

        return plot.coefficient_fit(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "coefficient_fit",
            "name": self.name,
            "coef": self.coef,
            "std": self.std,
            "rss": self.rss,
            "r2": self.r2,
            "n": self.n,
        }

    def summary(self) -> str:
        return f"{self.name} = {self.coef:.6g} +- {self.std:.3g} ({100 * self.rel_std:.3f} %), n = {self.n}, R^2 = {self.r2:.6f}"

    def __repr__(self) -> str:
        return self.summary()


def fit_through_origin(x: Any, y: Any, name: str = "coef") -> CoefficientFit:
    """Least squares ``y = k x`` (no intercept)."""
    a, b = _pair(x, y, "x", "y")
    return CoefficientFit(_checked(_core.greybox_origin_fit(a, b), "x and y"), a, b, str(name))


class TestBedResult:
    """``kt`` and ``ktau`` fits (:class:`CoefficientFit`, ``x = w^2``) of a test-bed sweep;
    ``ktau`` and ``ktau_std`` are NaN when no torque was given."""

    __test__ = False  # not a pytest class

    def __init__(self, kt: CoefficientFit, ktau: Optional[CoefficientFit]) -> None:
        self.kt_fit, self.ktau_fit = kt, ktau
        self.kt, self.kt_std = kt.coef, kt.std
        self.ktau = ktau.coef if ktau else math.nan
        self.ktau_std = ktau.std if ktau else math.nan

    def plot(self, ax: Any = None) -> Any:
        """Thrust and torque against w^2 with the fits (see :func:`quadid.plot.test_bed`); returns the axes."""
        from . import plot

        return plot.test_bed(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "test_bed",
            "kt": self.kt,
            "kt_std": self.kt_std,
            "ktau": self.ktau,
            "ktau_std": self.ktau_std,
            "kt_fit": self.kt_fit.to_dict(),
            "ktau_fit": self.ktau_fit.to_dict() if self.ktau_fit else None,
        }

    def summary(self) -> str:
        s = f"kT = {self.kt:.5g} +- {self.kt_std:.2g} N/(rad/s)^2"
        if self.ktau_fit:
            s += f", ktau = {self.ktau:.5g} +- {self.ktau_std:.2g} N m/(rad/s)^2"
        return s

    def __repr__(self) -> str:
        return self.summary()


def _group_means(g: np.ndarray, *cols: np.ndarray) -> list:
    keys = np.unique(g)
    return [np.array([c[g == k].mean() for k in keys]) for c in cols]


def test_bed(speed: Any, thrust: Any, torque: Any = None, groups: Any = None) -> TestBedResult:
    """Thrust and drag coefficients from a test-bed sweep: ``F = kT w^2`` and
    ``Q = ktau w^2`` fitted through the origin (THESIS §5.7.1). ``speed`` [rad/s], ``thrust``
    [N], ``torque`` [N m], one value per sample. With ``groups`` (one label per sample, e.g. the
    PWM level) the fit uses the per-group means of speed, thrust and torque: squaring a noisy
    speed biases ``w^2`` upwards by the tachometer's variance, averaging first removes that."""
    w, f = _pair(speed, thrust, "speed", "thrust")
    q = None
    if torque is not None:
        _, q = _pair(speed, torque, "speed", "torque")
    if groups is not None:
        g = as_float_array(groups, "groups", ndim=1)
        if g.shape != w.shape:
            raise ShapeError(f"groups: one label per sample ({w.shape[0]}), got {g.shape[0]}")
        w, f = _group_means(g, w, f)
        if q is not None:
            (q,) = _group_means(g, q)
    with np.errstate(over="ignore"):
        w2 = w * w
    if not np.all(np.isfinite(w2)):
        raise InvalidParameterError("speed: w^2 overflows the float range; give speeds in rad/s of a realistic size")
    kt = CoefficientFit(_checked(_core.greybox_origin_fit(w2, f), "speed and thrust"), w2, f, "kT")
    kq = None
    if q is not None:
        kq = CoefficientFit(_checked(_core.greybox_origin_fit(w2, q), "speed and torque"), w2, q, "ktau")
    return TestBedResult(kt, kq)


test_bed.__test__ = False  # type: ignore[attr-defined]


class PwmMap:
    """``speed = slope (pwm - pwm_zero)`` on the unsaturated range: ``slope`` [rad/s per us],
    ``intercept``, ``pwm_zero`` (start pulse) with standard deviations, ``residuals``, ``used``
    (mask of the points fitted). Calling the map gives speeds (clipped at 0)."""

    def __init__(self, raw: Mapping[str, Any], used: np.ndarray) -> None:
        self.slope, self.slope_std = float(raw["slope"]), float(raw["slope_std"])
        self.intercept, self.intercept_std = float(raw["intercept"]), float(raw["intercept_std"])
        self.pwm_zero, self.pwm_zero_std = float(raw["x_zero"]), float(raw["x_zero_std"])
        self.cov = np.asarray(raw["cov"])
        self.residuals = np.asarray(raw["residuals"])
        self.used = used

    def __call__(self, pwm: Any) -> np.ndarray:
        p = as_float_array(pwm, "pwm")
        return np.maximum(self.intercept + self.slope * p, 0.0)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "pwm_map",
            "slope": self.slope,
            "slope_std": self.slope_std,
            "intercept": self.intercept,
            "intercept_std": self.intercept_std,
            "pwm_zero": self.pwm_zero,
            "pwm_zero_std": self.pwm_zero_std,
        }

    def summary(self) -> str:
        return f"speed = {self.slope:.5g} (+- {self.slope_std:.2g}) rad/s/us x (pwm - {self.pwm_zero:.1f} +- {self.pwm_zero_std:.2g} us)"

    def __repr__(self) -> str:
        return self.summary()


def pwm_speed_map(pwm: Any, speed: Any, min_speed: Optional[float] = None, saturation: Optional[float] = None) -> PwmMap:
    """Affine ESC map from a sweep. Points with ``speed <= min_speed`` (default 2 % of the largest
    speed: the motor has not started) or ``speed >= saturation`` (default 99.5 % of the largest,
    when that plateau holds more than one level) are left out."""
    p, w = _pair(pwm, speed, "pwm", "speed", min_len=3)
    wmax = float(np.max(w))
    lo = 0.02 * wmax if min_speed is None else _nonneg(min_speed, "min_speed")
    hi = None if saturation is None else _real(saturation, "saturation")
    if hi is None:
        top = w >= 0.995 * wmax
        hi = 0.995 * wmax if len(np.unique(np.round(p[top], 6))) > 1 else math.inf
    used = (w > lo) & (w < float(hi))
    if used.sum() < 3:
        raise InvalidParameterError("pwm_speed_map: fewer than three points between the start and the saturation")
    return PwmMap(_checked(_core.greybox_affine(p[used], w[used]), "pwm and speed"), used)


class StepResult:
    """First-order step fit: ``tau`` [s] +- ``tau_std``, ``delay`` [s], ``y0``, ``y1``, ``t_step``,
    ``residual_rms``, ``n_used``."""

    tau: float
    tau_std: float
    delay: float
    y0: float
    y1: float
    t_step: float
    residual_rms: float

    def __init__(self, raw: Mapping[str, Any]) -> None:
        for k in ("tau", "tau_std", "delay", "y0", "y1", "t_step", "residual_rms"):
            setattr(self, k, float(raw[k]))
        self.n_used = int(raw["n_used"])

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "step_fit",
            **{k: getattr(self, k) for k in ("tau", "tau_std", "delay", "y0", "y1", "t_step", "residual_rms", "n_used")},
        }

    def summary(self) -> str:
        return f"tau = {self.tau * 1e3:.2f} +- {self.tau_std * 1e3:.2f} ms, delay {self.delay * 1e3:.2f} ms, {self.y0:.1f} -> {self.y1:.1f}"

    def __repr__(self) -> str:
        return self.summary()


def motor_time_constant(t: Any, speed: Any, t_step: Optional[float] = None, tail: float = 0.2) -> StepResult:
    """Motor time constant from a recorded step ``speed(t)`` (see ``quadcore::greybox::
    step_time_constant``: weighted log-linear fit between 10 % and 90 % of the step)."""
    tt, w = _pair(t, speed, "t", "speed", min_len=10)
    ts_ = None if t_step is None else _real(t_step, "t_step")
    return StepResult(_checked(_core.greybox_step(tt, w, ts_, _real(tail, "tail")), "t and speed"))


class PeriodResult:
    """Robust period estimate: ``period`` (damped) +- ``period_std``, ``period_undamped``,
    ``damping_ratio``, ``n_crossings``, ``n_rejected``, ``peaks``, ``crossings``, ``hysteresis``."""

    period: float
    period_std: float
    period_undamped: float
    damping_ratio: float
    hysteresis: float

    def __init__(self, raw: Mapping[str, Any]) -> None:
        for k in ("period", "period_std", "period_undamped", "damping_ratio", "hysteresis"):
            setattr(self, k, float(raw[k]))
        self.n_crossings, self.n_rejected = int(raw["n_crossings"]), int(raw["n_rejected"])
        self.peaks, self.crossings = np.asarray(raw["peaks"]), np.asarray(raw["crossings"])

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "period",
            "period": self.period,
            "period_std": self.period_std,
            "period_undamped": self.period_undamped,
            "damping_ratio": self.damping_ratio,
            "n_crossings": self.n_crossings,
            "n_rejected": self.n_rejected,
        }

    def summary(self) -> str:
        return f"T = {self.period:.6f} +- {self.period_std:.2g} s (undamped {self.period_undamped:.6f} s, zeta {self.damping_ratio:.4f}, {self.n_crossings} crossings)"

    def __repr__(self) -> str:
        return self.summary()


def estimate_period(signal: Any, fs: float) -> PeriodResult:
    """Period of a recorded oscillation sampled at ``fs`` Hz: hysteresis zero crossings with
    linear interpolation, outlier rejection, least-squares slope; log decrement for damping."""
    x = as_float_array(signal, "signal", ndim=1, min_len=16)
    return PeriodResult(_checked(_core.greybox_period(x, positive(fs, "fs")), "signal and fs"))


def _periods(
    periods: Any, signal: Any, fs: Any, sigma_period: float, undamped: bool
) -> Tuple[list, float, Optional[PeriodResult]]:
    if (periods is None) == (signal is None):
        raise InvalidParameterError("give either periods or signal (with fs)")
    if periods is not None:
        t = as_float_array(periods, "periods", ndim=1, min_len=1)
        if not np.all(t > 0):
            raise InvalidParameterError("periods must be > 0")
        return t.tolist(), sigma_period, None
    if fs is None:
        raise InvalidParameterError("signal needs fs")
    est = estimate_period(signal, fs)
    tp = est.period_undamped if undamped else est.period
    return [tp], max(sigma_period, est.period_std), est


class InertiaResult:
    """Bifilar-pendulum inertia: ``inertia`` [kg m^2] +- ``std``, ``period_mean``, ``period_std``,
    ``n_periods``, ``contributions`` (relative variance shares of m, b, L, T, g) and the
    :class:`PeriodResult` when estimated from a recording (``period_estimate``)."""

    def __init__(self, raw: Mapping[str, Any], est: Optional[PeriodResult], inputs: Dict[str, float]) -> None:
        self.inertia, self.std = float(raw["inertia"]), float(raw["std"])
        self.rel_std = self.std / self.inertia
        self.period_mean, self.period_std = float(raw["period_mean"]), float(raw["period_std"])
        self.n_periods = int(raw["n_periods"])
        self.contributions = dict(zip(("mass", "b", "length", "period", "g"), raw["contributions"]))
        self.period_estimate = est
        self.inputs = inputs

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "bifilar_inertia",
            "inertia": self.inertia,
            "std": self.std,
            "period_mean": self.period_mean,
            "period_std": self.period_std,
            "n_periods": self.n_periods,
            "contributions": self.contributions,
            "inputs": self.inputs,
        }

    def summary(self) -> str:
        return f"I = {self.inertia:.6g} +- {self.std:.2g} kg m^2 ({100 * self.rel_std:.2f} %), T = {self.period_mean:.5f} s"

    def __repr__(self) -> str:
        return self.summary()


def bifilar_inertia(
    mass: float,
    b: float,
    length: float,
    periods: Any = None,
    *,
    signal: Any = None,
    fs: Optional[float] = None,
    g: float = 9.81,
    sigma_mass: float = 0.0,
    sigma_b: float = 0.0,
    sigma_length: float = 0.0,
    sigma_period: float = 0.0,
    sigma_g: float = 0.0,
    undamped: bool = True,
) -> InertiaResult:
    """Moment of inertia from a bifilar pendulum, THESIS eq 5.4: ``I = m g b^2 T^2 / (4 pi^2 L)``
    with ``b`` [m] the distance of each wire from the centre of gravity and ``L`` [m] the wire
    length, from measured ``periods`` [s] or a recorded ``signal`` at ``fs`` Hz (the period is then
    estimated robustly, corrected for damping when ``undamped``). Uncertainty:
    ``(sI/I)^2 = (sm/m)^2 + (2 sb/b)^2 + (sL/L)^2 + (2 sT/T)^2 + (sg/g)^2`` with ``sT`` the
    standard deviation of the mean period."""
    sig = [
        _nonneg(v, n)
        for v, n in (
            (sigma_mass, "sigma_mass"),
            (sigma_b, "sigma_b"),
            (sigma_length, "sigma_length"),
            (sigma_period, "sigma_period"),
            (sigma_g, "sigma_g"),
        )
    ]
    t, st, est = _periods(periods, signal, fs, sig[3], undamped)
    sig[3] = st
    raw = _checked(
        _core.greybox_bifilar(positive(mass, "mass"), positive(b, "b"), positive(length, "length"), t, positive(g, "g"), sig),
        "mass, b, length, periods and g",
    )
    if not float(raw["inertia"]) > 0.0:
        raise InvalidParameterError(
            f"bifilar_inertia: I = m g b^2 T^2 / (4 pi^2 L) = {float(raw['inertia']):g} underflows; "
            "mass, b, length and the periods must be of a realistic size"
        )
    return InertiaResult(raw, est, {"mass": float(mass), "b": float(b), "length": float(length), "g": float(g)})


class GravityCheck:
    """Rig self-check: ``g`` +- ``std`` [m/s^2] from eq 5.5, ``period_mean``, ``period_std``,
    ``deviation`` from ``g_ref`` in standard deviations (inf when ``std`` is 0: no spread to compare with)."""

    def __init__(self, raw: Mapping[str, Any], g_ref: float, est: Optional[PeriodResult]) -> None:
        self.g, self.std = float(raw["g"]), float(raw["std"])
        self.period_mean, self.period_std = float(raw["period_mean"]), float(raw["period_std"])
        self.n_periods = int(raw["n_periods"])
        self.g_ref = g_ref
        self.deviation = (self.g - g_ref) / self.std if self.std > 0 else math.inf
        self.period_estimate = est

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "gravity_check",
            "g": self.g,
            "std": self.std,
            "g_ref": self.g_ref,
            "period_mean": self.period_mean,
            "period_std": self.period_std,
            "n_periods": self.n_periods,
        }

    def summary(self) -> str:
        return f"g = {self.g:.4f} +- {self.std:.2g} m/s^2 (reference {self.g_ref}, {self.deviation:+.2f} sigma)"

    def __repr__(self) -> str:
        return self.summary()


def pendulum_check(
    length: float,
    periods: Any = None,
    *,
    signal: Any = None,
    fs: Optional[float] = None,
    sigma_length: float = 0.0,
    sigma_period: float = 0.0,
    g_ref: float = 9.81,
    undamped: bool = True,
) -> GravityCheck:
    """The rig as a simple pendulum, THESIS eq 5.5: ``g = 4 pi^2 L / T^2`` (the thesis measured
    9.7, 9.8, 9.6, 9.9); ``(sg/g)^2 = (sL/L)^2 + (2 sT/T)^2``."""
    sl = _nonneg(sigma_length, "sigma_length")
    t, st, est = _periods(periods, signal, fs, _nonneg(sigma_period, "sigma_period"), undamped)
    raw = _checked(_core.greybox_pendulum_g(positive(length, "length"), t, [0.0, 0.0, sl, st, 0.0]), "length and periods")
    if not float(raw["g"]) > 0.0:
        raise InvalidParameterError(
            "pendulum_check: g = 4 pi^2 L / T^2 underflows; length and periods must be of a realistic size"
        )
    return GravityCheck(raw, positive(g_ref, "g_ref"), est)


class HoverModel:
    """Hover linearisation (THESIS eq 4.12): states ``state_names``, inputs ``input_names``,
    continuous ``A``, ``B``, ``C = I``, ``D = 0`` and ``B_std`` (first-order uncertainty of the
    input gains). ``axis("roll")`` gives the 2-state (angle, rate) model of one axis, the form of
    :func:`quadid.tune.hover_axis`; ``attitude()`` the 6-state block of
    :func:`quadid.tune.hover_state_space`."""

    state_names = ("phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot", "x", "x_dot", "y", "y_dot", "z", "z_dot")
    input_names = ("dU1", "U2", "U3", "U4")

    def __init__(self, raw: Mapping[str, Any], inputs: Dict[str, Any]) -> None:
        self.A, self.B, self.B_std = np.asarray(raw["A"]), np.asarray(raw["B"]), np.asarray(raw["B_std"])
        self.C, self.D = np.eye(12), np.zeros((12, 4))
        self.inputs = inputs

    def axis(self, axis: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        from .quadsim import _axis

        k = _axis(axis)
        s = slice(2 * k, 2 * k + 2)
        return self.A[s, s].copy(), self.B[s, k + 1 : k + 2].copy(), np.eye(2), np.zeros((2, 1))

    def attitude(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.A[:6, :6].copy(), self.B[:6, 1:].copy(), np.eye(6), np.zeros((6, 3))

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "hover_model",
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "B_std": self.B_std.tolist(),
            "state_names": list(self.state_names),
            "input_names": list(self.input_names),
            "inputs": self.inputs,
        }

    def summary(self) -> str:
        i = self.inputs
        return f"hover model (eq 4.12): m = {i['mass']}, I = {tuple(i['inertia'])}, 12 states, inputs dU1 [N], U2..U4 [N m]"

    def __repr__(self) -> str:
        return self.summary()


def hover_model(
    mass: float, inertia: Any, g: float = 9.81, mass_std: float = 0.0, inertia_std: Any = (0.0, 0.0, 0.0)
) -> HoverModel:
    """State space of the hover linearisation (eq 4.12) from the estimated parameters:
    ``phi'' = U2/Ix``, ``theta'' = U3/Iy``, ``psi'' = U4/Iz``, ``x'' = g theta``, ``y'' = -g phi``,
    ``z'' = dU1/m`` (frames of :mod:`quadid.quadsim`)."""
    i = as_float_array(inertia, "inertia", ndim=1)
    s = as_float_array(inertia_std, "inertia_std", ndim=1)
    if i.shape != (3,) or s.shape != (3,):
        raise ShapeError("inertia and inertia_std: three values (Ix, Iy, Iz)")
    raw = _checked(
        _core.greybox_hover_ss(positive(mass, "mass"), i.tolist(), positive(g, "g"), _nonneg(mass_std, "mass_std"), s.tolist()),
        "mass, inertia and g",
    )
    return HoverModel(raw, {"mass": float(mass), "inertia": i.tolist(), "g": float(g)})


try:
    from .io import register_kind as _register_kind

    _register_kind("hover_model", lambda d: HoverModel({"A": d["A"], "B": d["B"], "B_std": d["B_std"]}, d.get("inputs", {})))
except ImportError:  # pragma: no cover
    pass
