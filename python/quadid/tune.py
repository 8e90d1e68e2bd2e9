"""Control design on identified models (THESIS §9).

Closed-loop simulation of a polynomial plant inside the thesis' attitude cascade, GA tuning of
the cascade PID and of angle/rate state feedback (fitness in Rust, in parallel), LQR with
Bryson's rule, the state-space forms the thesis used, and stability margins.

The cascade (one axis, sample time ``ts``)::

    r --(+)-- C1 --(+)-- C2 --[sign]--(+ d)-- G2 (plant) --+-- rate
         |-        |-                                      |
         +- angle <+---------- G1 = ts / (1 - q^-1) <------+

Gains are the continuous parallel-form ``Kp, Ki, Kd`` of THESIS eq 4.24, run as the discrete
PID of eq 4.25 with ``Kid = Ki ts`` and ``Kdd = Kd / ts`` (the form of the thesis' tables):
``gains = {"c1_kp", "c2_kp", "c2_ki", "c2_kd"}`` (optionally ``c1_ki``, ``c1_kd`` for a PI/PID
outer loop), or ``{"k1", "k2"}`` for state feedback ``c = k1 (r - angle) - k2 rate``. The loop
closes negative feedback on the plant's sign (the sign of its steady-state gain unless given),
so the thesis' positive gains stabilise the published ARX10105 whose gain is negative.

Units (CONVENTIONS.md): angle in rad, rate in rad/s, t in s; C1 Kp in 1/s, C2 Ki in 1/s and Kd
in s relative to C2 Kp (plant input per rad/s); margins in dB and deg at crossovers in rad/s.
A tuning result flags every gain within :data:`BOUND_TOLERANCE` of the search box's width of
a bound (``TuneResult.at_bounds``, with a wider box to search) and warns
(:class:`LowMarginWarning`) when a loop's phase margin is below :data:`PHASE_MARGIN_MIN_DEG`
(30 deg) or its gain margin below :data:`GAIN_MARGIN_MIN_DB` (6 dB).

>>> import quadid as qi
>>> res = qi.tune.pid_cascade(model, seed=1)            # doctest: +SKIP
>>> res.gains, res.cost, res.margins["inner"]           # doctest: +SKIP
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from . import _core
from ._arrays import as_float_array, nonneg_int, positive
from .errors import (
    ConvergenceError,
    InvalidParameterError,
    NonFiniteError,
    QuadidError,
    QuadidWarning,
    ResourceLimitError,
    ShapeError,
    UnstableSimulationError,
)

__all__ = [
    "BOUND_TOLERANCE",
    "CASCADE_GENES",
    "CascadeResponse",
    "DEFAULT_CASCADE_BOUNDS",
    "DEFAULT_STATE_FEEDBACK_BOUNDS",
    "GAIN_MARGIN_MIN_DB",
    "LowMarginWarning",
    "LqrResult",
    "MAX_GENERATIONS",
    "MAX_LOOP_SAMPLES",
    "MAX_POPULATION",
    "MAX_SIGNAL",
    "MAX_WORK",
    "PHASE_MARGIN_MIN_DEG",
    "STATE_FEEDBACK_GENES",
    "THESIS_FLOWN_GAINS",
    "THESIS_GA_GAINS",
    "THESIS_ID_GAINS",
    "THESIS_STATE_FEEDBACK",
    "TuneResult",
    "bryson",
    "check_d_cutoff",
    "check_margins",
    "cli_main",
    "closed_loop_poles",
    "controllable_canonical",
    "discrete_gains",
    "ga_minimize",
    "hover_axis",
    "hover_state_space",
    "loop_metrics",
    "loop_transfer_functions",
    "lqr",
    "make_reference",
    "margins",
    "pid_cascade",
    "plant_polynomials",
    "simulate_cascade",
    "state_feedback",
    "step_metrics",
]


def __dir__() -> List[str]:
    return sorted(__all__)


SCHEMA = "quadid/1"

#: Size guards, checked before anything is allocated (:class:`ResourceLimitError`): samples of one
#: closed-loop run, GA population and generations, and the work of one tuning run counted in
#: loop samples (population x (generations + 1) x samples per run).
MAX_LOOP_SAMPLES = 10_000_000
MAX_POPULATION = 10_000
MAX_GENERATIONS = 100_000
MAX_WORK = 20_000_000_000

#: Common robustness limits of a loop (CONVENTIONS.md): a phase margin below 30 deg or a gain
#: margin below 6 dB raises :class:`LowMarginWarning`.
PHASE_MARGIN_MIN_DEG = 30.0
GAIN_MARGIN_MIN_DB = 6.0

#: A tuned gain within ``BOUND_TOLERANCE x (high - low)`` of a bound of its search box is reported
#: as sitting on that bound (``TuneResult.at_bounds``).
BOUND_TOLERANCE = 1e-3


class LowMarginWarning(QuadidWarning):
    """A tuned loop whose phase margin is below :data:`PHASE_MARGIN_MIN_DEG` or whose gain margin
    is below :data:`GAIN_MARGIN_MIN_DB`."""


def _limit(what: str, requested: int, limit: int) -> None:
    if requested > limit:
        err = ResourceLimitError(f"{what} = {requested} exceeds the limit of {limit}")
        err.what, err.requested, err.limit = what, requested, limit
        raise err


def _opt_positive(value: Any, name: str) -> Optional[float]:
    return None if value is None else positive(value, name)


def _check_sign(sign: Any) -> Optional[float]:
    """The loop sign: None (the sign of the plant's steady-state gain) or +1 / -1."""
    if sign is None:
        return None
    if isinstance(sign, bool):
        raise InvalidParameterError(f"sign = {sign!r}: must be +1, -1 or None (the sign of the plant's steady-state gain)")
    try:
        s = float(sign)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"sign = {sign!r}: must be +1, -1 or None (the sign of the plant's steady-state gain)"
        ) from None
    if s not in (1.0, -1.0):
        raise InvalidParameterError(f"sign = {sign!r}: must be +1, -1 or None (the sign of the plant's steady-state gain)")
    return s


def check_d_cutoff(d_cutoff_hz: Any, ts: float) -> Optional[float]:
    """The derivative low-pass cut-off of C2: None (unfiltered difference) or a frequency [Hz],
    finite, > 0 and below the Nyquist frequency ``1 / (2 ts)``. Every function that takes
    ``d_cutoff_hz`` (simulation, poles, margins, tuning, firmware export) validates it here."""
    if d_cutoff_hz is None:
        return None
    fc = positive(d_cutoff_hz, "d_cutoff_hz")
    nyq = 0.5 / ts
    if fc >= nyq:
        raise InvalidParameterError(
            f"d_cutoff_hz = {d_cutoff_hz!r}: must be below the Nyquist frequency 1 / (2 ts) = {nyq:.6g} Hz"
        )
    return fc


def _check_u_limit(u_limit: Any) -> Optional[float]:
    """The symmetric controller output limit: None (no limit) or a finite value > 0."""
    return _opt_positive(u_limit, "u_limit")


#: The thesis' identification-phase gains (THESIS §7): C1 Kp 5; C2 1.3, 0.01, 0.025.
THESIS_ID_GAINS = {"c1_kp": 5.0, "c2_kp": 1.3, "c2_ki": 0.01, "c2_kd": 0.025}
#: The thesis' GA result (Table 5.18) and the gains flown after trimming.
THESIS_GA_GAINS = {"c1_kp": 2.82, "c2_kp": 0.523, "c2_ki": 0.0289, "c2_kd": 0.0254}
THESIS_FLOWN_GAINS = {"c1_kp": 3.0, "c2_kp": 0.55, "c2_ki": 0.045, "c2_kd": 0.01}
#: The thesis' GA state-feedback gains (Table 5.19).
THESIS_STATE_FEEDBACK = {"k1": 6.72, "k2": 1.44}

CASCADE_GENES = ("c1_kp", "c2_kp", "c2_ki", "c2_kd")
STATE_FEEDBACK_GENES = ("k1", "k2")
#: Default GA search boxes (they contain every gain set the thesis reports).
DEFAULT_CASCADE_BOUNDS = {"c1_kp": (0.1, 10.0), "c2_kp": (0.01, 3.0), "c2_ki": (0.0, 1.0), "c2_kd": (0.0, 0.1)}
DEFAULT_STATE_FEEDBACK_BOUNDS = {"k1": (0.0, 20.0), "k2": (0.0, 5.0)}

_COSTS = ("itae", "iae", "ise", "itse")


# -- plants ---------------------------------------------------------------------------------


def _is_lti(obj: Any) -> bool:
    try:
        import control
    except ImportError:  # pragma: no cover
        return False
    return isinstance(obj, (control.TransferFunction, control.StateSpace))


def plant_polynomials(model: Any, ts: Optional[float] = None, input: int = 0) -> Tuple[np.ndarray, np.ndarray, float]:
    """``(a, b, ts)`` in ``q^-1`` of a plant: ``a = [1, a1..a_na]``, ``b`` with its delay zeros.

    ``model`` is a ``PolyModel`` (or anything with ``.a``, ``.b``, ``.ts``; for several inputs
    ``input`` picks the row of ``b``), a tuple ``(a, b, ts)``, or a python-control
    ``TransferFunction``/``StateSpace`` (SISO). A continuous LTI model is discretised by
    zero-order hold at ``ts``; a discrete one uses its own sample time.
    """
    if _is_lti(model):
        import control

        sys_ = model
        if isinstance(sys_, control.StateSpace):
            sys_ = control.ss2tf(sys_)
        if sys_.ninputs != 1 or sys_.noutputs != 1:
            raise ShapeError(f"only SISO systems can be the loop's plant, got {sys_.noutputs}x{sys_.ninputs}")
        dt = sys_.dt
        if dt is None or dt == 0:
            if ts is None:
                raise InvalidParameterError("a continuous model needs ts to be discretised (zero-order hold)")
            ts = _sample_time(ts, "ts")
            try:
                with warnings.catch_warnings(), np.errstate(all="ignore"):
                    warnings.simplefilter("ignore", RuntimeWarning)
                    sys_ = control.sample_system(sys_, ts, method="zoh")
            except (np.linalg.LinAlgError, ValueError, OverflowError) as exc:
                raise InvalidParameterError(
                    f"ts = {ts!r}: the zero-order-hold discretisation of the model fails ({exc}); give a realistic sample time"
                ) from None
        elif dt is True:
            if ts is None:
                raise InvalidParameterError("a discrete model without a sample time needs ts")
            ts = positive(ts, "ts")
        else:
            if ts is not None and not math.isclose(float(ts), float(dt), rel_tol=1e-9):
                raise InvalidParameterError(f"ts = {ts} differs from the model's sample time {dt}")
            ts = float(dt)
        if not all(np.all(np.isfinite(np.asarray(c, dtype=float))) for c in (sys_.num[0][0], sys_.den[0][0])):
            raise InvalidParameterError(f"ts = {ts!r}: the discretised model is not finite; give a realistic sample time")
        num = np.trim_zeros(np.atleast_1d(np.asarray(sys_.num[0][0], dtype=float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(sys_.den[0][0], dtype=float)), "f")
        if den.size == 0 or num.size == 0:
            raise InvalidParameterError("the transfer function has a zero numerator or denominator")
        if num.size > den.size:
            raise InvalidParameterError("the transfer function is improper")
        # z-polynomials of degrees m <= n -> q^-1: a = den / den0, b = [0]*(n-m) + num / den0.
        a = den / den[0]
        b = np.concatenate([np.zeros(den.size - num.size), num / den[0]])
        ts_f = float(ts)
    elif isinstance(model, (tuple, list)):
        if len(model) != 3:
            raise ShapeError("a plant tuple must be (a, b, ts)")
        a, b, ts_f = model[0], model[1], _sample_time(model[2], "ts (the third item of the plant tuple)")
        if ts is not None and not math.isclose(_sample_time(ts, "ts"), ts_f, rel_tol=1e-9):
            raise InvalidParameterError(f"ts = {ts!r} differs from the plant tuple's sample time {ts_f}")
    elif hasattr(model, "a") and hasattr(model, "b") and hasattr(model, "ts"):
        a, b = model.a, model.b
        ts_f = _sample_time(model.ts if ts is None else ts, "ts")
    else:
        raise InvalidParameterError(
            f"cannot use {type(model).__name__} as a plant: give a PolyModel, (a, b, ts) or a control.TransferFunction"
        )
    a = as_float_array(a, "a", ndim=1, min_len=1)
    b = as_float_array(b, "b")
    if b.ndim == 2:
        k = nonneg_int(input, "input")
        if k >= b.shape[0]:
            raise ShapeError(f"input {k}: the model has {b.shape[0]} input(s)")
        b = b[k]
    elif b.ndim != 1:
        raise ShapeError(f"b: expected a 1-D or 2-D array, got shape {b.shape}")
    if b.size == 0:
        raise ShapeError("b is empty")
    if a[0] == 0.0:
        raise InvalidParameterError("a[0] must be non-zero (a = [1, a1, ..., a_na])")
    if a[0] != 1.0:
        b = b / a[0]
        a = a / a[0]
    if b[0] != 0.0:
        raise InvalidParameterError("b[0] must be 0: a plant inside a loop needs at least one sample of delay (nk >= 1)")
    return a, b, ts_f


#: Largest magnitude accepted for a signal level (reference amplitude, disturbance, loop
#: signals): squares and time-weighted integrals of such signals stay finite.
MAX_SIGNAL = 1e100


def _real(value: Any, name: str, max_abs: float = MAX_SIGNAL) -> float:
    """A finite real number with ``|value| <= max_abs``."""
    if isinstance(value, (bool, np.bool_)):
        raise InvalidParameterError(f"{name} = {value!r}: must be a number, not a bool")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} = {value!r}: must be a finite number") from None
    if not (math.isfinite(v) and abs(v) <= max_abs):
        raise InvalidParameterError(f"{name} = {value!r}: must be finite with |{name}| <= {max_abs:g}")
    return v


def _sample_time(value: Any, name: str) -> float:
    """A sample time [s]: a real number (not a bool), finite and > 0."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(f"{name} = {value!r}: must be a sample time in seconds (a finite number > 0)")
    return positive(value, name)


def _model_dict(model: Any, a: np.ndarray, b: np.ndarray, ts: float) -> Dict[str, Any]:
    d: Dict[str, Any] = {"a": a.tolist(), "b": b.tolist(), "ts": ts}
    if hasattr(model, "to_dict"):
        try:
            d["model"] = model.to_dict()
        except Exception:  # a model that cannot serialise itself still has its polynomials saved
            pass
    return d


# -- gains and references -------------------------------------------------------------------


#: Largest gain magnitude (and search-box bound) accepted: the closed-loop polynomial of larger
#: gains loses all precision long before it overflows.
MAX_GAIN = 1e12


def _finite(name: str, v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"gain {name} = {v!r} is not a number") from None
    if not math.isfinite(f):
        err = NonFiniteError(f"gain {name} = {f} is not finite")
        err.channel, err.index, err.count = name, 0, 1
        raise err
    if abs(f) > MAX_GAIN:
        raise InvalidParameterError(f"gain {name} = {f:g}: |gain| must be <= {MAX_GAIN:g}")
    return f


def _controller(gains: Any) -> Tuple[str, List[float], Dict[str, float]]:
    """('cascade' | 'state_feedback', core gain vector, normalised dict)."""
    if hasattr(gains, "gains") and isinstance(gains.gains, Mapping):
        gains = gains.gains
    if not isinstance(gains, Mapping):
        raise InvalidParameterError("gains must be a dict: c1_kp, c2_kp, c2_ki, c2_kd (cascade) or k1, k2 (state feedback)")
    keys = set(gains)
    if {"k1", "k2"} <= keys:
        extra = keys - {"k1", "k2"}
        if extra:
            raise InvalidParameterError(f"unknown gain keys {sorted(extra)} for state feedback")
        g = {k: _finite(k, gains[k]) for k in ("k1", "k2")}
        return "state_feedback", [g["k1"], g["k2"]], g
    allowed = {"c1_kp", "c1_ki", "c1_kd", "c2_kp", "c2_ki", "c2_kd"}
    unknown = keys - allowed
    if unknown:
        raise InvalidParameterError(f"unknown gain keys {sorted(unknown)}; expected {sorted(allowed)} or k1, k2")
    missing = {"c1_kp", "c2_kp"} - keys
    if missing:
        raise InvalidParameterError(f"missing gain(s) {sorted(missing)}")
    g = {k: _finite(k, gains.get(k, 0.0)) for k in ("c1_kp", "c1_ki", "c1_kd", "c2_kp", "c2_ki", "c2_kd")}
    vec = [g["c1_kp"], g["c1_ki"], g["c1_kd"], g["c2_kp"], g["c2_ki"], g["c2_kd"]]
    out = {k: v for k, v in g.items() if k in keys or k in CASCADE_GENES}
    return "cascade", vec, out


def discrete_gains(gains: Mapping[str, float], ts: float) -> Dict[str, float]:
    """THESIS eq 4.25 gains ``Kpd = Kp``, ``Kid = Ki ts``, ``Kdd = Kd / ts`` of each PID."""
    ts = _sample_time(ts, "ts")
    if not isinstance(gains, Mapping):
        raise InvalidParameterError(f"gains: expected a dict such as {{'c1_kp': ..., 'c2_kp': ...}}, got {type(gains).__name__}")
    out: Dict[str, float] = {}
    for loop in ("c1", "c2"):
        if f"{loop}_kp" in gains:
            out[f"{loop}_kpd"] = _finite(f"{loop}_kp", gains[f"{loop}_kp"])
            out[f"{loop}_kid"] = _finite(f"{loop}_ki", gains.get(f"{loop}_ki", 0.0)) * ts
            out[f"{loop}_kdd"] = _finite(f"{loop}_kd", gains.get(f"{loop}_kd", 0.0)) / ts
    bad = [k for k, v in out.items() if not math.isfinite(v)]
    if bad:
        raise InvalidParameterError(f"discrete_gains: {bad} overflow the float range for ts = {ts:g} s")
    return out


def make_reference(
    kind: Any,
    t_end: Optional[float],
    ts: float,
    amplitude: float = 1.0,
    period: float = 5.0,
    t_step: float = 0.0,
    prbs_bits: int = 7,
    prbs_clock: int = 25,
    prbs_state: int = 1,
) -> np.ndarray:
    """A reference signal: ``"step"`` (``amplitude`` from ``t_step``), ``"square"`` (+-amplitude,
    ``+`` for the first half of each ``period``), ``"prbs"`` (+-amplitude maximal-length PRBS, each
    state held ``prbs_clock`` samples) or an array (used as given)."""
    ts = positive(ts, "ts")
    if isinstance(kind, str):
        if kind not in ("step", "square", "prbs"):
            raise InvalidParameterError(f"reference = {kind!r}: must be 'step', 'square', 'prbs' or an array")
        if t_end is None:
            raise InvalidParameterError("t_end is needed for a built-in reference")
        t_end = positive(t_end, "t_end")
        n = t_end / ts + 1.0
        _limit("t_end / ts (samples)", int(min(n, 2.0**62)), MAX_LOOP_SAMPLES)
        n = int(round(n - 1.0)) + 1
        amp = _real(amplitude, "amplitude")
        per = positive(period, "period")
        t0 = _real(t_step, "t_step")
        if t0 < 0.0:
            raise InvalidParameterError(f"t_step = {t_step!r}: must be >= 0 s")
        bits = nonneg_int(prbs_bits, "prbs_bits")
        if not 2 <= bits <= 31:
            raise InvalidParameterError(f"prbs_bits = {prbs_bits!r}: must be in 2..31")
        clock = nonneg_int(prbs_clock, "prbs_clock")
        if not 1 <= clock <= MAX_LOOP_SAMPLES:
            raise InvalidParameterError(f"prbs_clock = {prbs_clock!r}: must be in 1..{MAX_LOOP_SAMPLES} samples")
        state = nonneg_int(prbs_state, "prbs_state")
        if not 1 <= state < 2**bits:
            raise InvalidParameterError(f"prbs_state = {prbs_state!r}: must be a non-zero {bits}-bit register state")
        return _core.cascade_reference(kind, n, ts, amplitude=amp, period=per, t_step=t0, nbits=bits, clock=clock, state=state)
    r = as_float_array(kind, "reference", ndim=1, min_len=2)
    _limit("reference samples", r.size, MAX_LOOP_SAMPLES)
    _bounded_signal(r, "reference")
    return r


def _bounded_signal(x: np.ndarray, name: str) -> None:
    if x.size and float(np.max(np.abs(x))) > MAX_SIGNAL:
        raise InvalidParameterError(f"{name}: values up to {float(np.max(np.abs(x))):.3g}; |{name}| must be <= {MAX_SIGNAL:g}")


def _disturbance(d: Any, n: int) -> Optional[np.ndarray]:
    if d is None:
        return None
    arr = as_float_array(d, "disturbance", ndim=1)
    if arr.size != n:
        raise ShapeError(f"disturbance: expected {n} samples (one per reference sample), got {arr.size}")
    _bounded_signal(arr, "disturbance")
    return arr


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidParameterError(f"{name} = {value!r}: must be True or False")
    return bool(value)


# -- simulation -----------------------------------------------------------------------------


def _expect_kind(d: Any, kind: str) -> None:
    if not isinstance(d, Mapping):
        raise InvalidParameterError(f"d: expected the dict of a saved {kind}, got {type(d).__name__}")
    if d.get("kind") != kind:
        raise InvalidParameterError(f"d: not a {kind} (kind {d.get('kind')!r})")


def _flat_metrics(raw: Dict[str, Any]) -> Dict[str, Any]:
    step = raw["step"] or {}
    m: Dict[str, Any] = {k: raw["total"][k] for k in _COSTS}
    m["loops"] = {"c1": dict(raw["loop1"]), "c2": dict(raw["loop2"])}
    for k in ("overshoot", "rise_time", "settling_time", "steady_state_error", "peak", "peak_time"):
        m[k] = step.get(k)
    m["control_effort"] = raw["effort"]["energy"]
    m["effort"] = dict(raw["effort"])
    return m


class CascadeResponse:
    """A simulated closed-loop run.

    Attributes: ``t``, ``reference``, ``angle``, ``rate``, ``rate_ref`` (C1 output), ``e1``
    (angle error), ``e2`` (rate error), ``controller`` (C2 output before the sign), ``u`` (plant
    input), ``sign``, ``stable``, ``max_pole_radius`` (largest closed-loop pole modulus), ``ts``,
    ``gains``, ``controller_kind`` and ``metrics``: ``itae``, ``iae``, ``ise``, ``itse`` (total:
    C1 + C2 for the cascade, the angle loop for state feedback; trapezoid rule over t = k ts),
    ``loops`` (per loop), ``overshoot`` (%), ``rise_time`` (10-90 %, s), ``settling_time`` (2 %
    band, s), ``steady_state_error``, ``peak``, ``peak_time`` (on the reference's first step,
    None if it never steps or the value is not reached), ``control_effort`` (int c^2 dt) and
    ``effort`` (energy, peak, total variation).
    """

    reference: np.ndarray
    angle: np.ndarray
    rate: np.ndarray
    rate_ref: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    controller: np.ndarray
    u: np.ndarray

    def __init__(self, raw: Dict[str, Any], ts: float, gains: Dict[str, float], kind: str) -> None:
        self.ts = ts
        self.gains = dict(gains)
        self.controller_kind = kind
        for k in ("reference", "angle", "rate", "rate_ref", "e1", "e2", "controller", "u"):
            setattr(self, k, np.asarray(raw[k]))
        self.t = np.arange(self.reference.size) * ts
        self.sign = float(raw["sign"])
        self.stable = bool(raw["stable"])
        self.max_pole_radius = float(raw["max_pole_radius"])
        self.metrics = _flat_metrics(raw)

    def plot(self, ax: Any = None) -> Any:
        """Angle and rate against their references (see :func:`quadid.plot.response`); returns the axes."""
        from . import plot

        return plot.response(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        d = {
            "schema": SCHEMA,
            "kind": "cascade_response",
            "ts": self.ts,
            "gains": self.gains,
            "controller": self.controller_kind,
            "sign": self.sign,
            "stable": self.stable,
            "max_pole_radius": self.max_pole_radius,
            "metrics": self.metrics,
        }
        for k in ("reference", "angle", "rate", "rate_ref", "e1", "e2", "controller", "u"):
            d["signal_" + k] = getattr(self, k).tolist()
        return d

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "CascadeResponse":
        _expect_kind(d, "cascade_response")
        try:
            return cls._from_dict(d)
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidParameterError(f"d: not a readable cascade_response ({type(exc).__name__}: {exc})") from None

    @classmethod
    def _from_dict(cls, d: Dict[str, Any]) -> "CascadeResponse":
        raw = {
            k: np.asarray(d["signal_" + k], dtype=float)
            for k in ("reference", "angle", "rate", "rate_ref", "e1", "e2", "controller", "u")
        }
        obj = cls.__new__(cls)
        obj.ts = float(d["ts"])
        obj.gains = dict(d["gains"])
        obj.controller_kind = d["controller"]
        for k, v in raw.items():
            setattr(obj, k, v)
        obj.t = np.arange(obj.reference.size) * obj.ts
        obj.sign = float(d["sign"])
        obj.stable = bool(d["stable"])
        obj.max_pole_radius = float(d["max_pole_radius"])
        obj.metrics = d["metrics"]
        return obj

    def summary(self) -> str:
        m = self.metrics
        fmt = lambda v, u="": "-" if v is None else f"{v:.4g}{u}"  # noqa: E731
        return (
            f"{self.controller_kind} loop, {self.reference.size} samples at ts = {self.ts} s, "
            f"{'stable' if self.stable else 'UNSTABLE'} (max pole radius {self.max_pole_radius:.6f})\n"
            f"ITAE {m['itae']:.5g}  IAE {m['iae']:.5g}  ISE {m['ise']:.5g}  ITSE {m['itse']:.5g}\n"
            f"overshoot {fmt(m['overshoot'], ' %')}  rise {fmt(m['rise_time'], ' s')}  settling {fmt(m['settling_time'], ' s')}  "
            f"steady-state error {fmt(m['steady_state_error'])}  effort {m['control_effort']:.4g}"
        )

    def __repr__(self) -> str:
        return f"CascadeResponse(n={self.reference.size}, stable={self.stable}, itae={self.metrics['itae']:.5g})"


def simulate_cascade(
    model: Any,
    gains: Any,
    t_end: Optional[float] = 10.0,
    reference: Any = "square",
    *,
    amplitude: float = 1.0,
    period: float = 5.0,
    t_step: float = 0.0,
    disturbance: Any = None,
    sign: Optional[float] = None,
    d_cutoff_hz: Optional[float] = None,
    u_limit: Optional[float] = None,
    ts: Optional[float] = None,
    allow_unstable: bool = False,
) -> CascadeResponse:
    """Simulates the cascade (or state feedback) on ``model`` for ``t_end`` seconds (ignored when
    ``reference`` is an array). ``disturbance`` (one value per sample) is added at the plant
    input. A loop whose closed-loop poles are not all inside the unit circle raises
    :class:`UnstableSimulationError` (with ``max_pole_radius``) unless ``allow_unstable``; a run
    that diverges always raises it (no inf/NaN is ever returned)."""
    a, b, ts_f = plant_polynomials(model, ts)
    kind, vec, g = _controller(gains)
    sign = _check_sign(sign)
    d_cutoff_hz = check_d_cutoff(d_cutoff_hz, ts_f)
    u_limit = _check_u_limit(u_limit)
    allow_unstable = _flag(allow_unstable, "allow_unstable")
    r = make_reference(reference, t_end, ts_f, amplitude=amplitude, period=period, t_step=t_step)
    d = _disturbance(disturbance, r.size)
    raw = _core.cascade_simulate(a[1:], b, ts_f, kind, vec, r, disturbance=d, sign=sign, d_cutoff_hz=d_cutoff_hz, u_limit=u_limit)
    if not raw["stable"] and not allow_unstable:
        err = UnstableSimulationError(
            f"the closed loop is unstable: largest pole radius {raw['max_pole_radius']:.6f} >= 1 (pass allow_unstable=True to see the run)"
        )
        err.max_pole_radius = float(raw["max_pole_radius"])
        err.reason = "closed-loop poles outside the unit circle"
        raise err
    return CascadeResponse(raw, ts_f, g, kind)


def closed_loop_poles(
    model: Any, gains: Any, *, sign: Optional[float] = None, d_cutoff_hz: Optional[float] = None, ts: Optional[float] = None
) -> Tuple[np.ndarray, float]:
    """Closed-loop characteristic polynomial ``[1, c1..cn]`` in ``q^-1`` and its largest root modulus."""
    a, b, ts_f = plant_polynomials(model, ts)
    kind, vec, _ = _controller(gains)
    return _core.cascade_poles(a[1:], b, ts_f, kind, vec, sign=_check_sign(sign), d_cutoff_hz=check_d_cutoff(d_cutoff_hz, ts_f))


def _finite_metrics(out: Optional[Dict[str, Any]], what: str) -> Optional[Dict[str, Any]]:
    if out is None:
        return None
    bad = [k for k, v in out.items() if isinstance(v, float) and not math.isfinite(v)]
    if bad:
        raise InvalidParameterError(f"{what}: {', '.join(bad)} overflow the float range; rescale the signal or the sample time")
    return out


def loop_metrics(e: Any, ts: float) -> Dict[str, float]:
    """ITAE, IAE, ISE, ITSE of a sampled error (trapezoid rule, t = k ts [s]). Signals beyond
    ``|e| <= MAX_SIGNAL`` or sums that would overflow are refused (InvalidParameterError)."""
    err = as_float_array(e, "e", ndim=1)
    _limit("e (samples)", err.size, MAX_LOOP_SAMPLES)
    _bounded_signal(err, "e")
    out = _finite_metrics(_core.loop_metrics(err, _sample_time(ts, "ts")), "e and ts")
    assert out is not None
    return out


def step_metrics(r: Any, y: Any, ts: float, band: float = 0.02) -> Optional[Dict[str, Any]]:
    """Overshoot (%), rise time (10-90 %, s), settling time (``band`` around the final value, s)
    and steady-state error of ``y`` on the first step of ``r`` (None if ``r`` never steps)."""
    rr = as_float_array(r, "r", ndim=1)
    yy = as_float_array(y, "y", ndim=1)
    _limit("r (samples)", rr.size, MAX_LOOP_SAMPLES)
    _bounded_signal(rr, "r")
    _bounded_signal(yy, "y")
    bd = _real(band, "band")
    if not 0.0 < bd < 1.0:
        raise InvalidParameterError(f"band = {band!r}: must be a fraction in (0, 1)")
    return _finite_metrics(_core.step_metrics(rr, yy, _sample_time(ts, "ts"), bd), "r, y and ts")


# -- stability margins ----------------------------------------------------------------------


def _margin_dict(resp: Callable[[Any], Any], ts: float) -> Dict[str, Any]:
    """Margins of a discrete SISO loop ``L(z)`` from its frequency response on the unit circle.

    ``L(e^{j w ts})`` is evaluated on a grid of 20 000 frequencies over (0, pi / ts] (half
    geometric from 1e-4 of Nyquist, half linear), every crossing is refined by bisection
    (Brent): gain crossovers where ``|L| = 1``, phase crossovers where ``Im L = 0`` with
    ``Re L < 0`` (and Nyquist itself when ``L(-1) < 0``). The phase margin is the smallest
    ``180 deg + arg L`` over the gain crossovers, the gain margin the smallest ``1 / |L|`` over
    the phase crossovers (in dB ``20 log10``), the stability margin ``min |1 + L|``. None where
    there is no crossover (an infinite margin). Every crossover is found, including a second
    one near Nyquist that a derivative term without a low-pass gives the inner loop."""
    from scipy.optimize import brentq

    nyq = math.pi / ts
    w = np.unique(np.concatenate([np.geomspace(1e-4 * nyq, nyq, 10_000), np.linspace(1e-4 * nyq, nyq, 10_000)]))
    h = resp(w)
    ok = np.isfinite(h)
    mag = np.abs(h)

    def crossings(f: Callable[[float], float], vals: np.ndarray) -> List[float]:
        out = []
        idx = np.flatnonzero(ok[:-1] & ok[1:] & (np.sign(vals[:-1]) * np.sign(vals[1:]) < 0))
        for k in idx:
            try:
                out.append(float(brentq(f, w[k], w[k + 1], xtol=1e-12 * nyq, rtol=1e-13)))
            except (ValueError, RuntimeError):  # pragma: no cover - the bracket holds a sign change
                out.append(float(0.5 * (w[k] + w[k + 1])))
        return out

    with np.errstate(all="ignore"):
        logmag = np.log(mag)
    gain_x = crossings(lambda x: float(np.log(abs(resp(x)))), logmag)
    pms = [(float(np.degrees(np.angle(resp(x)))) + 180.0, x) for x in gain_x]
    pms = [((p + 180.0) % 360.0 - 180.0, x) for p, x in pms]
    im = h.imag
    phase_x = [x for x in crossings(lambda x: float(resp(x).imag), im) if resp(x).real < 0]
    h_nyq = resp(nyq)
    if np.isfinite(h_nyq) and h_nyq.real < 0 and abs(h_nyq.imag) <= 1e-9 * max(1.0, abs(h_nyq)):
        phase_x.append(nyq)
    gms = [(1.0 / abs(resp(x)), x) for x in phase_x if abs(resp(x)) > 0]
    pm, wgc = min(pms) if pms else (None, None)
    gm, wpc = min(gms) if gms else (None, None)
    sm = float(np.min(np.abs(1.0 + h[ok]))) if np.any(ok) else None
    fin = lambda v: float(v) if v is not None and math.isfinite(v) else None  # noqa: E731
    gm = fin(gm)
    return {
        "gain_margin": gm,
        "gain_margin_db": 20.0 * math.log10(gm) if gm else None,
        "phase_margin_deg": fin(pm),
        "stability_margin": fin(sm),
        "phase_crossover_rad_s": fin(wpc) if gm else None,
        "gain_crossover_rad_s": fin(wgc),
    }


def loop_transfer_functions(
    model: Any, gains: Any, *, sign: Optional[float] = None, d_cutoff_hz: Optional[float] = None, ts: Optional[float] = None
) -> Dict[str, Any]:
    """Discrete python-control loop transfer functions: ``inner`` = sign C2 G2 (broken at the plant
    input), ``outer`` = C1 G1 T2 with T2 the closed inner loop (cascade); for state feedback
    ``loop`` = sign G2 (k1 G1 + k2)."""
    import control

    parts = _loop_parts(model, gains, sign=sign, d_cutoff_hz=d_cutoff_hz, ts=ts)
    P, G1, one, s_ = parts["P"], parts["G1"], parts["one"], parts["sign"]
    if parts["kind"] == "state_feedback":
        k1, k2 = parts["k"]
        return {"loop": control.minreal(s_ * P * (k1 * G1 + k2 * one), verbose=False)}
    L2 = control.minreal(s_ * parts["C2"] * P, verbose=False)
    T2 = control.feedback(L2, 1)
    L1 = control.minreal(parts["C1"] * G1 * T2, verbose=False)
    return {"inner": L2, "outer": L1}


def _loop_responses(
    model: Any, gains: Any, *, sign: Optional[float], d_cutoff_hz: Optional[float], ts: Optional[float]
) -> Tuple[float, Dict[str, Callable[[Any], Any]]]:
    """Frequency responses ``w [rad/s] -> L(e^{j w ts})`` of the loops of
    :func:`loop_transfer_functions`, evaluated factor by factor (``outer = C1 G1 L2 / (1 + L2)``
    pointwise), which keeps the accuracy that multiplying out a 40th-order polynomial loses."""
    parts = _loop_parts(model, gains, sign=sign, d_cutoff_hz=d_cutoff_hz, ts=ts)
    ts_f = parts["ts"]

    def ev(tf: Any) -> Callable[[Any], Any]:
        num = np.asarray(tf.num[0][0], dtype=float)
        den = np.asarray(tf.den[0][0], dtype=float)

        def f(w: Any) -> Any:
            z = np.exp(1j * np.asarray(w, dtype=float) * ts_f)
            with np.errstate(all="ignore"):
                return np.polyval(num, z) / np.polyval(den, z)

        return f

    P, G1, s_ = ev(parts["P"]), ev(parts["G1"]), parts["sign"]
    if parts["kind"] == "state_feedback":
        k1, k2 = parts["k"]
        return ts_f, {"loop": lambda w: s_ * P(w) * (k1 * G1(w) + k2)}
    C1, C2 = ev(parts["C1"]), ev(parts["C2"])

    def inner(w: Any) -> Any:
        return s_ * C2(w) * P(w)

    def outer(w: Any) -> Any:
        h2 = inner(w)
        with np.errstate(all="ignore"):
            return C1(w) * G1(w) * h2 / (1.0 + h2)

    return ts_f, {"inner": inner, "outer": outer}


def _loop_parts(
    model: Any, gains: Any, *, sign: Optional[float], d_cutoff_hz: Optional[float], ts: Optional[float]
) -> Dict[str, Any]:
    import control

    a, b, ts_f = plant_polynomials(model, ts)
    kind, vec, _ = _controller(gains)
    sign = _check_sign(sign)
    d_cutoff_hz = check_d_cutoff(d_cutoff_hz, ts_f)
    if sign is None:
        with np.errstate(all="ignore"):
            k = b.sum() / a.sum()
        if not (np.isfinite(k) and k != 0):
            raise InvalidParameterError("the plant's steady-state gain is zero or infinite; give sign")
        sign = float(np.sign(k))
    n = max(a.size, b.size)
    ap = np.concatenate([a, np.zeros(n - a.size)])
    bp = np.concatenate([b, np.zeros(n - b.size)])
    P = control.tf(bp, ap, ts_f)
    z = control.tf([1.0, 0.0], [1.0], ts_f)
    one = control.tf([1.0], [1.0], ts_f)
    G1 = ts_f * z / (z - one)

    def pid(kp: float, ki: float, kd: float, fc: Optional[float]) -> Any:
        c = kp * one
        if ki != 0.0:
            c = c + ki * ts_f * z / (z - one)
        if kd != 0.0:
            d = (kd / ts_f) * (z - one) / z
            if fc is not None:
                alpha = ts_f / (ts_f + 1.0 / (2.0 * math.pi * fc))
                d = d * alpha * z / (z - (1.0 - alpha) * one)
            c = c + d
        return c

    out: Dict[str, Any] = {"kind": kind, "ts": ts_f, "P": P, "G1": G1, "one": one, "sign": sign}
    if kind == "state_feedback":
        out["k"] = (vec[0], vec[1])
    else:
        out["C1"] = pid(vec[0], vec[1], vec[2], None)
        out["C2"] = pid(vec[3], vec[4], vec[5], d_cutoff_hz)
    return out


def margins(
    model: Any, gains: Any, *, sign: Optional[float] = None, d_cutoff_hz: Optional[float] = None, ts: Optional[float] = None
) -> Dict[str, Dict[str, Any]]:
    """Gain margin (ratio and dB), phase margin (deg), stability margin and crossover frequencies
    (rad/s) of each loop, from the frequency response of the discrete loop transfer functions of
    :func:`loop_transfer_functions` on the unit circle (every crossover, the smallest margin;
    see CONVENTIONS.md). Infinite margins are None. Common limits: phase margin >=
    :data:`PHASE_MARGIN_MIN_DEG` deg, gain margin >= :data:`GAIN_MARGIN_MIN_DB` dB
    (:func:`check_margins`)."""
    ts_f, loops = _loop_responses(model, gains, sign=sign, d_cutoff_hz=d_cutoff_hz, ts=ts)
    out = {}
    for k, L in loops.items():
        try:
            out[k] = _margin_dict(L, ts_f)
        except (np.linalg.LinAlgError, ValueError, ZeroDivisionError, FloatingPointError) as exc:
            err = ConvergenceError(
                f"margins of the {k} loop: the frequency response of the loop transfer function cannot be evaluated ({exc}); "
                "check that the gains are of a realistic size"
            )
            err.what, err.reason = f"{k} loop margins", str(exc)
            raise err from None
    return out


# -- GA tuning ------------------------------------------------------------------------------


def _bounds(bounds: Any, names: Sequence[str], default: Mapping[str, Tuple[float, float]]) -> Tuple[List[float], List[float]]:
    if bounds is None:
        bounds = default
    if isinstance(bounds, Mapping):
        unknown = set(bounds) - set(names)
        if unknown:
            raise InvalidParameterError(f"unknown bound keys {sorted(unknown)}; genes are {list(names)}")
        pairs = [bounds.get(n, default[n]) for n in names]
    else:
        try:
            pairs = list(bounds)
        except TypeError:
            raise InvalidParameterError("bounds must be a dict {gene: (low, high)} or a sequence of (low, high) pairs") from None
        if len(pairs) == 0:
            raise InvalidParameterError("bounds are empty")
        if len(pairs) != len(names):
            raise ShapeError(f"bounds: expected {len(names)} (low, high) pairs for {list(names)}, got {len(pairs)}")
    arr = as_float_array(pairs, "bounds", ndim=2)
    if arr.shape[1] != 2:
        raise ShapeError(f"bounds: each entry must be a (low, high) pair, got shape {arr.shape}")
    for n, (lo, hi) in zip(names, arr):
        if lo > hi:
            raise InvalidParameterError(f"bounds[{n}] = ({lo}, {hi}): low must be <= high")
        if max(abs(lo), abs(hi)) > MAX_GAIN:
            raise InvalidParameterError(f"bounds[{n}] = ({lo:g}, {hi:g}): bounds must lie within +-{MAX_GAIN:g}")
    return arr[:, 0].tolist(), arr[:, 1].tolist()


def _population(population: Any, generations: Any) -> Tuple[int, int]:
    p = nonneg_int(population, "population")
    g = nonneg_int(generations, "generations")
    if p < 2:
        raise InvalidParameterError(f"population = {p}: must be >= 2")
    _limit("population", p, MAX_POPULATION)
    _limit("generations", g, MAX_GENERATIONS)
    return p, g


def _ga_options(ga: Mapping[str, Any], population: int) -> Dict[str, Any]:
    """GA options checked and converted here, so that a wrong type is a typed refusal that
    names the option rather than a conversion error of the binding."""
    out: Dict[str, Any] = {}
    for k, v in ga.items():
        if k in ("elitism", "tournament"):
            n = nonneg_int(v, k)
            if n > population:
                raise InvalidParameterError(f"{k} = {v!r}: must be <= population ({population})")
            out[k] = n
        elif k == "stall_generations":
            out[k] = None if v is None else min(nonneg_int(v, k), MAX_GENERATIONS + 1)
        elif k in ("crossover", "mutation"):
            choices = ("sbx", "blend") if k == "crossover" else ("polynomial", "gaussian")
            if not isinstance(v, str) or v not in choices:
                raise InvalidParameterError(f"{k} = {v!r}: must be one of {list(choices)}")
            out[k] = v
        elif k in ("crossover_rate", "mutation_rate"):
            if v is None and k == "mutation_rate":
                out[k] = None
                continue
            f = _real(v, k)
            if not 0.0 <= f <= 1.0:
                raise InvalidParameterError(f"{k} = {v!r}: must be a probability in [0, 1]")
            out[k] = f
        elif k in ("crossover_param", "mutation_param"):
            out[k] = None if v is None else positive(v, k)
        elif k == "target":
            out[k] = None if v is None else _real(v, k, max_abs=1e300)
        else:
            out[k] = v
    return out


def _seed(seed: Any) -> int:
    s = nonneg_int(seed, "seed")
    if s >= 2**64:
        raise InvalidParameterError(f"seed = {seed!r}: must be < 2**64")
    return s


def _at_bounds(
    names: Sequence[str], best: Sequence[float], lower: Sequence[float], upper: Sequence[float], tol: float = BOUND_TOLERANCE
) -> List[Dict[str, Any]]:
    """The genes within ``tol x (high - low)`` of a bound, each with the bound it sits on and a
    wider box to search next: the violated side moved out by the box's width (a lower bound
    that is >= 0 stays >= 0: gains keep the sign convention of the loop, so a gain on a lower
    bound of 0 is switched off by the optimum and no wider box exists on that side)."""
    out: List[Dict[str, Any]] = []
    for n, x, lo, hi in zip(names, best, lower, upper):
        width = hi - lo
        if width <= 0.0:
            continue  # a fixed gene is on both bounds by construction
        side = None
        if x - lo <= tol * width:
            side, limit = "lower", lo
        elif hi - x <= tol * width:
            side, limit = "upper", hi
        if side is None:
            continue
        if side == "upper":
            suggested: Optional[List[float]] = [lo, hi + width]
        else:
            new_lo = lo - width
            if lo >= 0.0:
                new_lo = max(0.0, new_lo)
            suggested = None if new_lo == lo else [new_lo, hi]
        out.append({"gene": n, "value": float(x), "bound": side, "limit": float(limit), "suggested_bounds": suggested})
    return out


def _loop_name(loop: str) -> str:
    return "state-feedback loop" if loop == "loop" else f"{loop} loop"


def check_margins(margins: Mapping[str, Mapping[str, Any]]) -> List[str]:
    """Readable warnings for the loops whose phase margin is below :data:`PHASE_MARGIN_MIN_DEG`
    or whose gain margin is below :data:`GAIN_MARGIN_MIN_DB` (a margin that is None, i.e.
    infinite, passes). ``margins`` is the dict :func:`margins` returns."""
    out: List[str] = []
    for loop, m in margins.items():
        pm = m.get("phase_margin_deg")
        if pm is not None and pm < PHASE_MARGIN_MIN_DEG:
            w = m.get("gain_crossover_rad_s")
            at = f" at {w:.3g} rad/s" if w is not None else ""
            out.append(f"{_loop_name(loop)}: phase margin {pm:.1f} deg{at} is below {PHASE_MARGIN_MIN_DEG:g} deg")
        gm = m.get("gain_margin_db")
        if gm is not None and gm < GAIN_MARGIN_MIN_DB:
            w = m.get("phase_crossover_rad_s")
            at = f" at {w:.3g} rad/s" if w is not None else ""
            out.append(f"{_loop_name(loop)}: gain margin {gm:.1f} dB{at} is below {GAIN_MARGIN_MIN_DB:g} dB")
    return out


class TuneResult:
    """Gains tuned by the GA on a model, with everything needed to judge and reproduce them.

    Attributes: ``gains`` (dict; continuous eq 4.24 gains run as eq 4.25), ``discrete_gains``
    (``Kpd, Kid, Kdd`` of eq 4.25), ``controller`` (``"cascade"`` or ``"state_feedback"``),
    ``cost`` (the minimised criterion), ``cost_name``, ``history`` (one dict per generation:
    ``generation``, ``best``, ``mean``, ``diversity``, ``feasible``), ``termination``,
    ``evaluations``, ``seed``, ``response`` (:class:`CascadeResponse` of the tuned loop; None after
    loading), ``metrics``, ``margins`` (per loop), ``max_pole_radius``, ``plant`` (``a``, ``b``,
    ``ts`` and the model's own dict), ``bounds``, ``options``, ``at_bounds`` (one dict per gene
    within :data:`BOUND_TOLERANCE` of the box's width of a bound: ``gene``, ``value``, ``bound``
    ("lower" | "upper"), ``limit`` and ``suggested_bounds``, the wider ``[low, high]`` to search
    next, None when no wider box exists on that side) and ``margin_warnings`` (readable text
    for each margin below the limits of :func:`check_margins`; also raised as
    :class:`LowMarginWarning`).
    """

    controller: str
    gains: Dict[str, float]
    discrete_gains: Dict[str, float]
    cost: float
    cost_name: str
    history: List[Dict[str, Any]]
    termination: str
    evaluations: int
    seed: int
    response: Optional[CascadeResponse]
    metrics: Dict[str, Any]
    margins: Dict[str, Any]
    max_pole_radius: float
    plant: Dict[str, Any]
    bounds: Dict[str, Any]
    options: Dict[str, Any]
    at_bounds: List[Dict[str, Any]]
    margin_warnings: List[str]

    def __init__(self, **kw: Any) -> None:
        self.at_bounds = []
        self.margin_warnings = []
        self.__dict__.update(kw)

    def suggested_bounds(self) -> Optional[Dict[str, List[float]]]:
        """The search box widened on every side a gain sits on (None if no gain does)."""
        if not self.at_bounds:
            return None
        box = {k: list(v) for k, v in self.bounds.items()}
        for hit in self.at_bounds:
            if hit.get("suggested_bounds"):
                lo, hi = box[hit["gene"]]
                slo, shi = hit["suggested_bounds"]
                box[hit["gene"]] = [min(lo, slo), max(hi, shi)]
        return box

    def plot(self, ax: Any = None) -> Any:
        """Best and mean cost per generation (see :func:`quadid.plot.convergence`); returns the axes."""
        from . import plot

        return plot.convergence(self, ax=ax)

    def plot_response(self, ax: Any = None) -> Any:
        """The tuned loop's closed-loop run (see :func:`quadid.plot.response`); returns the axes."""
        from . import plot
        from .errors import InvalidParameterError

        if self.response is None:
            raise InvalidParameterError(
                "this TuneResult has no response (a loaded result): simulate_cascade(plant, result.gains)"
            )
        return plot.response(self.response, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        keys = (
            "controller",
            "gains",
            "discrete_gains",
            "cost",
            "cost_name",
            "history",
            "termination",
            "evaluations",
            "seed",
            "metrics",
            "margins",
            "max_pole_radius",
            "plant",
            "bounds",
            "options",
            "at_bounds",
            "margin_warnings",
        )
        d = {"schema": SCHEMA, "kind": "tune_result"}
        d.update({k: getattr(self, k) for k in keys})
        return json.loads(json.dumps(d, default=_json_default))

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "TuneResult":
        _expect_kind(d, "tune_result")
        missing = [k for k in ("controller", "gains", "cost", "cost_name", "seed", "bounds") if k not in d]
        if missing:
            raise InvalidParameterError(f"d: a tune_result needs {missing}")
        if not isinstance(d["gains"], Mapping) or not isinstance(d["bounds"], Mapping):
            raise InvalidParameterError("d: gains and bounds of a tune_result must be objects")
        kw = {k: v for k, v in d.items() if k not in ("schema", "kind")}
        kw["response"] = None
        return cls(**kw)

    def summary(self) -> str:
        """Gains, criterion, stability, step figures, margins (rounded, with units), then every
        gain that sits on a bound of its search box with the wider box to try, and every margin
        below the common limits."""
        g = "   ".join(f"{k} = {_fmt(v)}{_GAIN_UNITS.get(k, '')}" for k, v in self.gains.items())
        lines = [
            f"{self.controller.replace('_', ' ')} gains by GA: {self.cost_name.upper()} {_fmt(self.cost)} "
            f"(seed {self.seed}, {self.evaluations} evaluations, {self.termination.replace('_', ' ')})",
            f"  {g}",
            f"  closed loop {'stable' if self.max_pole_radius < 1.0 else 'UNSTABLE'}: max pole radius {self.max_pole_radius:.4f}",
        ]
        m = self.metrics
        if m:
            lines.append(
                f"  step: overshoot {_fmt(m.get('overshoot'), ' %', 3)}, rise {_fmt(m.get('rise_time'), ' s', 3)}, "
                f"settling {_fmt(m.get('settling_time'), ' s', 3)}; ITAE {_fmt(m['itae'])}, IAE {_fmt(m['iae'])}, ISE {_fmt(m['ise'])}"
            )
        for loop, mm in (self.margins or {}).items():
            gm = "infinite" if mm.get("gain_margin_db") is None else f"{mm['gain_margin_db']:.1f} dB"
            if mm.get("gain_margin_db") is not None and mm.get("phase_crossover_rad_s") is not None:
                gm += f" at {_fmt(mm['phase_crossover_rad_s'])} rad/s"
            pm = "infinite" if mm.get("phase_margin_deg") is None else f"{mm['phase_margin_deg']:.1f} deg"
            if mm.get("phase_margin_deg") is not None and mm.get("gain_crossover_rad_s") is not None:
                pm += f" at {_fmt(mm['gain_crossover_rad_s'])} rad/s"
            lines.append(f"  {_loop_name(loop)}: gain margin {gm}, phase margin {pm}")
        for hit in self.at_bounds or []:
            unit = _GAIN_UNITS.get(hit["gene"], "")
            text = f"  ON BOUND: {hit['gene']} = {_fmt(hit['value'])}{unit} sits on its {hit['bound']} bound {_fmt(hit['limit'])}"
            if hit.get("suggested_bounds"):
                lo, hi = hit["suggested_bounds"]
                text += f"; the optimum may lie outside the box: search {_fmt(lo)}:{_fmt(hi)}"
            else:
                text += " (the gain is switched off; gains keep the loop's sign, so the box cannot widen below 0)"
            lines.append(text)
        box = self.suggested_bounds()
        if box is not None and box != self.bounds:
            lines.append("  wider search box: --bounds " + ",".join(f"{_fmt(lo)}:{_fmt(hi)}" for lo, hi in box.values()))
        for w in self.margin_warnings or []:
            lines.append(f"  WARNING: {w}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        g = ", ".join(f"{k}={_fmt(v)}" for k, v in self.gains.items())
        extra = f", at_bounds={[h['gene'] for h in self.at_bounds]}" if self.at_bounds else ""
        return f"TuneResult({self.controller}: {g}; {self.cost_name}={_fmt(self.cost)}{extra})"


#: Units of the gains in the continuous parallel form of THESIS eq 4.24,
#: ``C(s) = Kp + Ki / s + Kd s`` with the angle in rad and the rate in rad/s: C1 maps an angle
#: error to a rate reference (Kp in 1/s); C2 maps a rate error to the plant input (Ki in 1/s
#: and Kd in s relative to Kp's unit, the plant input per rad/s).
_GAIN_UNITS = {"c1_kp": " 1/s", "c1_ki": " 1/s^2", "c2_ki": " 1/s", "c2_kd": " s"}


def _fmt(v: Any, unit: str = "", digits: int = 4) -> str:
    if v is None:
        return "-"
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if f == 0.0:
        return "0" + unit
    return f"{f:.{digits}g}{unit}"


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def _tune(
    kind: str,
    model: Any,
    bounds: Any,
    cost: str,
    population: int,
    generations: int,
    seed: int,
    *,
    t_end: Optional[float],
    reference: Any,
    amplitude: float,
    period: float,
    disturbance: Any,
    sign: Optional[float],
    d_cutoff_hz: Optional[float],
    u_limit: Optional[float],
    ts: Optional[float],
    objective: Optional[Callable[[Dict[str, float]], Any]],
    initial: Any,
    with_margins: bool,
    ga: Dict[str, Any],
) -> TuneResult:
    names = CASCADE_GENES if kind == "cascade" else STATE_FEEDBACK_GENES
    default = DEFAULT_CASCADE_BOUNDS if kind == "cascade" else DEFAULT_STATE_FEEDBACK_BOUNDS
    if not isinstance(cost, str) or cost.lower() not in _COSTS:
        raise InvalidParameterError(f"cost = {cost!r}: must be one of {list(_COSTS)}")
    cost = cost.lower()
    population, generations = _population(population, generations)
    seed = _seed(seed)
    ga = _ga_options(ga, population)
    with_margins = _flag(with_margins, "margins")
    a, b, ts_f = plant_polynomials(model, ts)
    sign = _check_sign(sign)
    d_cutoff_hz = check_d_cutoff(d_cutoff_hz, ts_f)
    u_limit = _check_u_limit(u_limit)
    lower, upper = _bounds(bounds, names, default)
    r = make_reference(reference, t_end, ts_f, amplitude=amplitude, period=period)
    _limit(
        "population x (generations + 1) x samples (loop samples of the run)", population * (generations + 1) * r.size, MAX_WORK
    )
    d = _disturbance(disturbance, r.size)
    init: List[List[float]] = []
    if initial is not None:
        try:
            items = [initial] if isinstance(initial, Mapping) else list(initial)
        except TypeError:
            raise InvalidParameterError("initial must be a gain dict or a list of gain dicts / gene vectors") from None
        if len(items) > population:
            raise InvalidParameterError(f"initial: {len(items)} individuals for a population of {population}")
        for it in items:
            if isinstance(it, Mapping):
                missing = [n for n in names if n not in it]
                if missing:
                    raise InvalidParameterError(f"initial individual: missing gene(s) {missing}")
                init.append([_finite(n, it[n]) for n in names])
            else:
                v = as_float_array(it, "initial", ndim=1)
                if v.size != len(names):
                    raise ShapeError(f"initial individual: expected {len(names)} genes {list(names)}, got {v.size}")
                init.append(v.tolist())
    ga_kw = dict(population=population, generations=generations, seed=seed, initial=init, **ga)
    if objective is None:
        out = _core.cascade_tune(
            a[1:],
            b,
            ts_f,
            kind,
            lower,
            upper,
            r,
            disturbance=d,
            sign=sign,
            d_cutoff_hz=d_cutoff_hz,
            u_limit=u_limit,
            cost=cost,
            **ga_kw,
        )
    else:
        if not callable(objective):
            raise InvalidParameterError("objective must be callable: objective(gains: dict) -> float")

        def f(x: np.ndarray) -> Optional[float]:
            g = dict(zip(names, (float(v) for v in x)))
            _, vec, _ = _controller(g)
            _, rad = _core.cascade_poles(a[1:], b, ts_f, kind, vec, sign=sign, d_cutoff_hz=d_cutoff_hz)
            if not rad < 1.0 - 1e-9:
                return None  # destabilising candidates are rejected, not ranked
            v = objective(g)
            return None if v is None else float(v)

        try:
            out = _core.ga_minimize(f, lower, upper, **ga_kw)
        except ConvergenceError as exc:
            raise UnstableSimulationError(f"no candidate stabilised the closed loop ({exc})") from None
    gains = dict(zip(names, (float(v) for v in out["best"])))
    response = simulate_cascade((a, b, ts_f), gains, t_end, r, disturbance=d, sign=sign, d_cutoff_hz=d_cutoff_hz, u_limit=u_limit)
    marg = margins((a, b, ts_f), gains, sign=sign, d_cutoff_hz=d_cutoff_hz) if with_margins else {}
    at_bounds = _at_bounds(names, [gains[n] for n in names], lower, upper)
    margin_warnings = check_margins(marg)
    for w in margin_warnings:
        warnings.warn(w, LowMarginWarning, stacklevel=3)
    return TuneResult(
        controller=kind,
        gains=gains,
        discrete_gains=discrete_gains(gains, ts_f) if kind == "cascade" else {},
        cost=float(out["cost"]),
        cost_name=cost,
        history=list(out["history"]),
        termination=out["termination"],
        evaluations=int(out["evaluations"]),
        seed=seed,
        response=response,
        metrics=response.metrics,
        margins=marg,
        max_pole_radius=response.max_pole_radius,
        plant=_model_dict(model, a, b, ts_f),
        bounds={n: [lo, hi] for n, lo, hi in zip(names, lower, upper)},
        at_bounds=at_bounds,
        margin_warnings=margin_warnings,
        options={
            "reference": reference if isinstance(reference, str) else "array",
            "t_end": t_end,
            "amplitude": amplitude,
            "period": period,
            "sign": sign,
            "d_cutoff_hz": d_cutoff_hz,
            "u_limit": u_limit,
            "population": population,
            "generations": generations,
            "objective": "python" if objective is not None else "builtin",
            **ga,
        },
    )


def pid_cascade(
    model: Any,
    bounds: Any = None,
    cost: str = "itae",
    population: int = 25,
    generations: int = 20,
    seed: int = 0,
    *,
    t_end: Optional[float] = 10.0,
    reference: Any = "square",
    amplitude: float = 1.0,
    period: float = 5.0,
    disturbance: Any = None,
    sign: Optional[float] = None,
    d_cutoff_hz: Optional[float] = None,
    u_limit: Optional[float] = None,
    ts: Optional[float] = None,
    objective: Optional[Callable[[Dict[str, float]], Any]] = None,
    initial: Any = None,
    margins: bool = True,
    elitism: int = 2,
    tournament: int = 3,
    crossover: str = "sbx",
    crossover_rate: float = 0.9,
    mutation: str = "polynomial",
    mutation_rate: Optional[float] = None,
    target: Optional[float] = None,
    stall_generations: Optional[int] = None,
) -> TuneResult:
    """Tunes C1 (P) and C2 (PID) together by GA, THESIS §9 option 2: chromosome (C1 Kp, C2 Kp,
    Ki, Kd), fitness ``cost(C1) + cost(C2)`` of the loop on ``reference`` for ``t_end`` s
    (thesis: ITAE, population 25, 20 generations). ``bounds`` is a dict ``{gene: (low, high)}``
    or four pairs (default :data:`DEFAULT_CASCADE_BOUNDS`). Candidates that destabilise the loop
    are rejected; if none stabilises it, :class:`UnstableSimulationError`. ``objective`` (a Python
    callable ``objective(gains) -> float``) replaces the built-in criterion (slower path, one call
    per candidate; Ctrl-C stops the run). ``initial`` seeds the population with gain dicts.
    Identical ``seed``, identical result."""
    return _tune(
        "cascade",
        model,
        bounds,
        cost,
        population,
        generations,
        seed,
        t_end=t_end,
        reference=reference,
        amplitude=amplitude,
        period=period,
        disturbance=disturbance,
        sign=sign,
        d_cutoff_hz=d_cutoff_hz,
        u_limit=u_limit,
        ts=ts,
        objective=objective,
        initial=initial,
        with_margins=margins,
        ga=dict(
            elitism=elitism,
            tournament=tournament,
            crossover=crossover,
            crossover_rate=crossover_rate,
            mutation=mutation,
            mutation_rate=mutation_rate,
            target=target,
            stall_generations=stall_generations,
        ),
    )


def state_feedback(
    model: Any,
    bounds: Any = None,
    cost: str = "itae",
    population: int = 30,
    generations: int = 25,
    seed: int = 0,
    *,
    t_end: Optional[float] = 10.0,
    reference: Any = "square",
    amplitude: float = 1.0,
    period: float = 5.0,
    disturbance: Any = None,
    sign: Optional[float] = None,
    u_limit: Optional[float] = None,
    ts: Optional[float] = None,
    objective: Optional[Callable[[Dict[str, float]], Any]] = None,
    initial: Any = None,
    margins: bool = True,
    elitism: int = 2,
    tournament: int = 3,
    crossover: str = "sbx",
    crossover_rate: float = 0.9,
    mutation: str = "polynomial",
    mutation_rate: Optional[float] = None,
    target: Optional[float] = None,
    stall_generations: Optional[int] = None,
) -> TuneResult:
    """Angle/rate state-feedback gains ``c = k1 (r - angle) - k2 rate`` by GA (THESIS §9, Table
    5.19: population 30, 25 generations), fitness the criterion of the angle error. Same options
    as :func:`pid_cascade`; default bounds :data:`DEFAULT_STATE_FEEDBACK_BOUNDS`."""
    return _tune(
        "state_feedback",
        model,
        bounds,
        cost,
        population,
        generations,
        seed,
        t_end=t_end,
        reference=reference,
        amplitude=amplitude,
        period=period,
        disturbance=disturbance,
        sign=sign,
        d_cutoff_hz=None,
        u_limit=u_limit,
        ts=ts,
        objective=objective,
        initial=initial,
        with_margins=margins,
        ga=dict(
            elitism=elitism,
            tournament=tournament,
            crossover=crossover,
            crossover_rate=crossover_rate,
            mutation=mutation,
            mutation_rate=mutation_rate,
            target=target,
            stall_generations=stall_generations,
        ),
    )


def ga_minimize(
    f: Callable[[np.ndarray], Any], bounds: Any, population: int = 25, generations: int = 20, seed: int = 0, **options: Any
) -> Dict[str, Any]:
    """The real-coded GA on any Python function ``f(x) -> float`` (None or non-finite: rejected).
    ``bounds`` is a sequence of (low, high) pairs. Returns a dict with ``best``, ``cost``,
    ``history``, ``termination``, ``evaluations``, ``seed``. Options: ``elitism``, ``tournament``,
    ``crossover`` ("sbx" | "blend"), ``crossover_param``, ``crossover_rate``, ``mutation``
    ("polynomial" | "gaussian"), ``mutation_param``, ``mutation_rate``, ``target``,
    ``stall_generations``, ``initial``."""
    if not callable(f):
        raise InvalidParameterError("f must be callable")
    try:
        pairs = list(bounds)
    except TypeError:
        raise InvalidParameterError("bounds must be a sequence of (low, high) pairs") from None
    if not pairs:
        raise InvalidParameterError("bounds are empty")
    lower, upper = _bounds(pairs, [f"x{i}" for i in range(len(pairs))], {})
    population, generations = _population(population, generations)
    allowed = {
        "elitism",
        "tournament",
        "crossover",
        "crossover_param",
        "crossover_rate",
        "mutation",
        "mutation_param",
        "mutation_rate",
        "target",
        "stall_generations",
        "initial",
    }
    bad = set(options) - allowed
    if bad:
        raise InvalidParameterError(f"unknown option(s) {sorted(bad)}")
    options = _ga_options(options, population)
    _limit("population x (generations + 1) (evaluations)", population * (generations + 1), MAX_WORK // 1000)
    if "initial" in options:
        try:
            items = list(options["initial"])
        except TypeError:
            raise InvalidParameterError("initial must be a list of gene vectors") from None
        if len(items) > population:
            raise InvalidParameterError(f"initial: {len(items)} individuals for a population of {population}")
        init = []
        for x in items:
            v = as_float_array(x, "initial", ndim=1)
            if v.size != len(lower):
                raise ShapeError(f"initial individual: expected {len(lower)} genes, got {v.size}")
            init.append(v.tolist())
        options["initial"] = init
    return _core.ga_minimize(f, lower, upper, population=population, generations=generations, seed=_seed(seed), **options)


# -- LQR, Bryson's rule and state-space forms ------------------------------------------------


class LqrResult:
    """``K`` (u = -K x), ``S`` (the Riccati solution), closed-loop ``poles`` (eigenvalues of
    A - B K, or of Ad - Bd K for a discrete design), ``ts`` (None: continuous), ``method``,
    and the ``A, B, Q, R`` used (for a discrete design ``Ad``, ``Bd`` too)."""

    K: np.ndarray
    S: np.ndarray
    poles: np.ndarray
    ts: Optional[float]
    method: str
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray

    def __init__(self, **kw: Any) -> None:
        self.__dict__.update(kw)

    def plot(self, ax: Any = None) -> Any:
        """Closed-loop poles (see :func:`quadid.plot.poles`); returns the axes."""
        from . import plot

        return plot.poles(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        d: Dict[str, Any] = {"schema": SCHEMA, "kind": "lqr_result", "ts": self.ts, "method": self.method}
        for k in ("K", "S", "A", "B", "Q", "R", "Ad", "Bd", "N"):
            v = getattr(self, k, None)
            d[k] = None if v is None else np.asarray(v).tolist()
        d["poles_re"] = np.real(self.poles).tolist()
        d["poles_im"] = np.imag(self.poles).tolist()
        return d

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "LqrResult":
        _expect_kind(d, "lqr_result")
        try:
            return cls._from_dict(d)
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidParameterError(f"d: not a readable lqr_result ({type(exc).__name__}: {exc})") from None

    @classmethod
    def _from_dict(cls, d: Dict[str, Any]) -> "LqrResult":
        kw = {
            k: (None if d.get(k) is None else np.asarray(d[k], dtype=float))
            for k in ("K", "S", "A", "B", "Q", "R", "Ad", "Bd", "N")
        }
        kw["poles"] = np.asarray(d["poles_re"]) + 1j * np.asarray(d["poles_im"])
        kw["ts"] = d["ts"]
        kw["method"] = d["method"]
        return cls(**kw)

    def summary(self) -> str:
        kind = "continuous" if self.ts is None else f"discrete (ts = {self.ts} s, {self.method})"
        return f"LQR, {kind}: K = {np.array2string(np.asarray(self.K), precision=5)}; max |pole| {np.max(np.abs(self.poles)):.6f}"

    def __repr__(self) -> str:
        return f"LqrResult(K={np.asarray(self.K).tolist()}, ts={self.ts})"


def _mat(x: Any, name: str) -> np.ndarray:
    m = as_float_array(x, name)
    if m.ndim == 0:
        m = m.reshape(1, 1)
    if m.ndim == 1:
        m = m.reshape(-1, 1) if name == "B" else np.diag(m) if name in ("Q", "R") else m.reshape(1, -1)
    if m.ndim != 2:
        raise ShapeError(f"{name}: expected a matrix, got shape {m.shape}")
    return m


def lqr(A: Any, B: Any, Q: Any, R: Any, ts: Optional[float] = None, method: str = "zoh") -> LqrResult:
    """Linear-quadratic regulator ``u = -K x`` minimising ``J = int (x'Qx + u'Ru) dt`` (THESIS
    eq 4.26-4.28). ``ts = None``: continuous, ``K = R^-1 B' S`` with S from the continuous
    algebraic Riccati equation. With ``ts``: the continuous model is discretised by zero-order
    hold (``scipy.signal.cont2discrete``) and the discrete Riccati equation is solved,
    ``K = (R + Bd' S Bd)^-1 Bd' S Ad``; ``method="zoh"`` uses Q and R as the per-sample weights of
    ``sum (x'Qx + u'Ru)``, ``method="lqrd"`` discretises the continuous cost over each hold
    interval as well (Van Loan's exponential; the design MATLAB's ``lqrd`` performs), which gives
    the weights ``Qd, Rd`` and the cross term ``N`` and tends to the continuous design as ts -> 0.
    A 1-D Q or R is read as a diagonal."""

    A = _mat(A, "A")
    B = _mat(B, "B")
    Q = _mat(Q, "Q")
    R = _mat(R, "R")
    n = A.shape[0]
    if A.shape != (n, n) or n == 0:
        raise ShapeError(f"A must be square and non-empty, got {A.shape}")
    if B.shape[0] != n:
        raise ShapeError(f"B must have {n} rows, got {B.shape}")
    m = B.shape[1]
    if Q.shape != (n, n):
        raise ShapeError(f"Q must be {n}x{n}, got {Q.shape}")
    if R.shape != (m, m):
        raise ShapeError(f"R must be {m}x{m}, got {R.shape}")
    if not np.allclose(Q, Q.T, atol=1e-12 * max(1.0, np.abs(Q).max())) or not np.allclose(
        R, R.T, atol=1e-12 * max(1.0, np.abs(R).max())
    ):
        raise InvalidParameterError("Q and R must be symmetric")
    if np.linalg.eigvalsh(Q).min() < -1e-10 * max(1.0, np.abs(Q).max()):
        raise InvalidParameterError("Q must be positive semi-definite")
    if np.linalg.eigvalsh(R).min() <= 0:
        raise InvalidParameterError("R must be positive definite")
    if method not in ("zoh", "lqrd"):
        raise InvalidParameterError(f"method = {method!r}: must be 'zoh' or 'lqrd'")
    if ts is not None:
        ts = _sample_time(ts, "ts")
    for name, M in (("A", A), ("B", B), ("Q", Q), ("R", R)):
        if M.size and float(np.max(np.abs(M))) > 1e150:
            raise InvalidParameterError(f"{name}: entries up to {float(np.max(np.abs(M))):.3g}; |{name}| must be <= 1e150")
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        # Badly scaled problems make scipy's solvers warn; the result is checked below instead.
        warnings.simplefilter("ignore", RuntimeWarning)
        return _lqr_solve(A, B, Q, R, ts, method, n, m)


def _lqr_solve(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, ts: Optional[float], method: str, n: int, m: int
) -> "LqrResult":
    import scipy.linalg as sla
    from scipy.signal import cont2discrete

    Ad = Bd = N = None
    try:
        if ts is None:
            S = sla.solve_continuous_are(A, B, Q, R)
            K = np.linalg.solve(R, B.T @ S)
            poles = np.linalg.eigvals(A - B @ K)
        else:
            Ad, Bd, *_ = cont2discrete((A, B, np.eye(n), np.zeros((n, m))), ts, method="zoh")
            if method == "zoh":
                Qd, Rd, N = Q, R, np.zeros((n, m))
            else:
                # Van Loan: exp([[-F', W], [0, F]] ts) with F = [[A, B], [0, 0]], W = diag(Q, R)
                # gives Phi = exp(F ts) and the sampled weights G = Phi' (upper-right block):
                # [[Qd, N], [N', Rd]] = int_0^ts exp(F't) W exp(F t) dt.
                F = np.zeros((n + m, n + m))
                F[:n, :n], F[:n, n:] = A, B
                W = sla.block_diag(Q, R)
                M = np.block([[-F.T, W], [np.zeros_like(F), F]])
                E = sla.expm(M * ts)
                Phi = E[n + m :, n + m :]
                G = Phi.T @ E[: n + m, n + m :]
                G = 0.5 * (G + G.T)
                Qd, Rd, N = G[:n, :n], G[n:, n:], G[:n, n:]
            S = sla.solve_discrete_are(Ad, Bd, Qd, Rd, s=N)
            K = np.linalg.solve(Rd + Bd.T @ S @ Bd, Bd.T @ S @ Ad + N.T)
            poles = np.linalg.eigvals(Ad - Bd @ K)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ConvergenceError(
            f"the Riccati equation has no stabilising solution ({exc}); check that (A, B) is stabilisable and (A, Q) detectable"
        ) from None
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(S)) and np.all(np.isfinite(poles))):
        raise ConvergenceError("the Riccati solution is not finite; rescale A, B, Q, R (or ts) to a realistic size")
    return LqrResult(
        K=K, S=S, poles=poles, ts=ts, method=method if ts is not None else "continuous", A=A, B=B, Q=Q, R=R, Ad=Ad, Bd=Bd, N=N
    )


def bryson(x_max: Any, u_max: Any, alpha: Any = None, beta: Any = None, rho: float = 1.0) -> Tuple[np.ndarray, np.ndarray]:
    """Bryson's rule, THESIS eq 4.29-4.32: ``Q = diag(alpha_i^2 / x_max_i^2)``,
    ``R = rho diag(beta_j^2 / u_max_j^2)`` (alpha, beta default to ones; eq 4.32's normalisation
    sum alpha^2 = sum beta^2 = 1 is the caller's choice). Thesis: x_max = (0.35 rad, 1.55 rad/s),
    u_max = 20 gives Q2 = diag(8.16, 0.416), R2 = 0.0025 (the thesis writes 1/400 = 1/20^2)."""
    x = as_float_array(x_max, "x_max", ndim=1, min_len=1)
    u = as_float_array(u_max, "u_max", ndim=1, min_len=1)
    if np.any(x <= 0) or np.any(u <= 0):
        raise InvalidParameterError("x_max and u_max must be > 0")
    a = np.ones_like(x) if alpha is None else as_float_array(alpha, "alpha", ndim=1)
    bt = np.ones_like(u) if beta is None else as_float_array(beta, "beta", ndim=1)
    if a.shape != x.shape or bt.shape != u.shape:
        raise ShapeError("alpha must match x_max and beta must match u_max")
    rho = positive(rho, "rho")
    with np.errstate(all="ignore"):
        Q = np.diag(a**2 / x**2)
        R = rho * np.diag(bt**2 / u**2)
    for name, M in (("Q = diag(alpha^2 / x_max^2)", Q), ("R = rho diag(beta^2 / u_max^2)", R)):
        if not np.all(np.isfinite(M)):
            raise InvalidParameterError(
                f"bryson: {name} overflows the float range; x_max, u_max must be >= about 1e-150 and alpha, beta, rho <= about 1e150"
            )
    if np.any((np.diag(R) == 0.0) & (bt != 0.0)) or np.any((np.diag(Q) == 0.0) & (a != 0.0)):
        raise InvalidParameterError("bryson: Q or R underflows to zero; x_max or u_max is too large next to alpha, beta and rho")
    return Q, R


def controllable_canonical(num: Any, den: Any = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Controllable canonical form ``(A, B, C, D)`` of a continuous transfer function
    ``num(s) / den(s)`` (coefficients in descending powers, or a python-control
    ``TransferFunction``): ``A`` has ``-a1..-an`` in its first row and ones on the subdiagonal,
    ``B = e1``, ``C = b - b0 a`` (tail), ``D = b0`` for the monic ``den``. For the thesis model
    (7.685 s - 189.6)/(s^2 + 19.91 s + 75): A = [[-19.91, -75], [1, 0]], C = [7.685, -189.6]."""
    if den is None:
        if not _is_lti(num):
            raise InvalidParameterError("give num and den, or a control.TransferFunction")
        import control

        tf = num if isinstance(num, control.TransferFunction) else control.ss2tf(num)
        if tf.ninputs != 1 or tf.noutputs != 1:
            raise ShapeError("only SISO transfer functions")
        num, den = tf.num[0][0], tf.den[0][0]
    nu = np.trim_zeros(as_float_array(num, "num", ndim=1, min_len=1), "f")
    de = np.trim_zeros(as_float_array(den, "den", ndim=1, min_len=1), "f")
    if de.size < 2:
        raise InvalidParameterError("den must have degree >= 1")
    if nu.size > de.size:
        raise InvalidParameterError("the transfer function is improper (deg num > deg den)")
    if nu.size == 0:
        nu = np.zeros(1)
    n = de.size - 1
    with np.errstate(all="ignore"):
        a = de / de[0]
        bfull = np.concatenate([np.zeros(de.size - nu.size), nu / de[0]])
    A = np.zeros((n, n))
    A[0, :] = -a[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    D = np.array([[bfull[0]]])
    with np.errstate(all="ignore"):
        C = (bfull[1:] - bfull[0] * a[1:]).reshape(1, n)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(C)) and np.all(np.isfinite(D))):
        raise InvalidParameterError("num, den: the coefficients overflow the float range once den is made monic; rescale them")
    return A, B, C, D


def hover_axis(inertia: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One axis of the hover linearisation, THESIS eq 4.12 (phi'' = U2 / Ix): states (angle [rad],
    rate [rad/s]), input torque [N m]: A = [[0, 1], [0, 0]], B = [0, 1/I]', C = I2, D = 0."""
    i = positive(inertia, "inertia")
    return np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0 / i]]), np.eye(2), np.zeros((2, 1))


def hover_state_space(ix: float, iy: float, iz: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The decoupled hover attitude model of THESIS eq 4.12: states (phi, phi', theta, theta',
    psi, psi'), inputs (U2, U3, U4) [N m], full-state output."""
    A = np.zeros((6, 6))
    B = np.zeros((6, 3))
    for k, inertia in enumerate((ix, iy, iz)):
        a, b, _, _ = hover_axis(inertia)
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = a
        B[2 * k : 2 * k + 2, k : k + 1] = b
    return A, B, np.eye(6), np.zeros((6, 3))


# -- files and the command line --------------------------------------------------------------

try:  # make qi.load rebuild the result kinds of this module
    from .io import register_kind as _register_kind

    _register_kind("tune_result", TuneResult.from_dict)
    _register_kind("lqr_result", LqrResult.from_dict)
    _register_kind("cascade_response", CascadeResponse.from_dict)
except ImportError:  # pragma: no cover
    pass


def _load_model(path: str) -> Any:
    from .errors import LogFormatError

    try:
        from .io import load

        return load(path)
    except (LogFormatError, ImportError):
        pass
    with open(path, encoding="utf-8") as f:
        try:
            d = json.load(f)
        except json.JSONDecodeError as exc:
            raise LogFormatError(f"{path}: not a JSON file ({exc})") from None
    if isinstance(d, dict) and {"a", "b", "ts"} <= set(d):
        return (d["a"], d["b"], d["ts"])
    raise LogFormatError(f"{path}: neither a quadid model nor a JSON object with a, b, ts")


def _parse_bounds(text: str) -> List[Tuple[float, float]]:
    try:
        out = []
        for part in text.split(","):
            lo, hi = part.split(":")
            out.append((float(lo), float(hi)))
        return out
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: bounds are low:high pairs separated by commas, e.g. 0.1:10,0.01:3,0:1,0:0.1"
        ) from None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="quadid tune",
        description=(
            "Tune the attitude cascade (C1 angle P, C2 rate PID) or angle/rate state feedback on an identified "
            "model by GA. Prints the gains (continuous parallel form, THESIS eq 4.24), the step figures, the "
            f"stability margins, every gain that sits on a bound of its search box (within {BOUND_TOLERANCE:g} of "
            f"the box's width) with a wider box to try, and a warning for a phase margin below {PHASE_MARGIN_MIN_DEG:g} deg "
            f"or a gain margin below {GAIN_MARGIN_MIN_DB:g} dB."
        ),
    )
    p.add_argument(
        "model", help="model JSON saved by quadid (qi.save), or a JSON object with keys a, b (q^-1 polynomials) and ts [s]"
    )
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--cascade", action="store_true", help="tune C1 Kp and C2 Kp, Ki, Kd (the default)")
    mode.add_argument("--state-feedback", action="store_true", help="tune state feedback c = k1 (r - angle) - k2 rate instead")
    p.add_argument(
        "--cost", default="itae", choices=list(_COSTS), help="criterion to minimise (default: itae, summed over C1 and C2)"
    )
    p.add_argument(
        "--population",
        type=int,
        default=None,
        help=f"GA population, 2..{MAX_POPULATION} (default 25 for the cascade, 30 for state feedback)",
    )
    p.add_argument(
        "--generations",
        type=int,
        default=None,
        help=f"GA generations after the first, 0..{MAX_GENERATIONS} (default 20 for the cascade, 25 for state feedback)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the GA's random numbers, 0..2^64-1 (default 0); the same seed gives the same gains",
    )
    p.add_argument("--t-end", type=float, default=10.0, help="simulated seconds per evaluation, > 0 (default 10)")
    p.add_argument("--reference", default="square", choices=["square", "step", "prbs"], help="angle reference (default: square)")
    p.add_argument("--amplitude", type=float, default=1.0, help="reference amplitude in the model's angle unit (default 1)")
    p.add_argument("--period", type=float, default=5.0, help="square-wave period [s], > 0 (default 5)")
    p.add_argument(
        "--bounds",
        type=_parse_bounds,
        default=None,
        help=(
            "search box, one LOW:HIGH range per gene in gene order, comma separated, LOW <= HIGH "
            "(cascade: c1_kp,c2_kp,c2_ki,c2_kd, default 0.1:10,0.01:3,0:1,0:0.1; "
            "state feedback: k1,k2, default 0:20,0:5)"
        ),
    )
    p.add_argument("--u-limit", type=float, default=None, help="symmetric limit of the controller output, > 0 (default: none)")
    p.add_argument(
        "--d-cutoff",
        type=float,
        default=None,
        help="low-pass cut-off of C2's derivative [Hz], > 0 and below the Nyquist frequency 1/(2 ts) (default: none)",
    )
    p.add_argument(
        "--sign",
        type=float,
        default=None,
        choices=[1.0, -1.0],
        help="loop sign, 1 or -1 (default: the sign of the plant's steady-state gain)",
    )
    p.add_argument("--out", help="save the gains, the model and the metrics as JSON to this path")
    p.add_argument("--json", action="store_true", help="print the result as JSON instead of the summary")
    return p


def cli_main(argv: List[str]) -> int:
    """``quadid tune MODEL.json [--cascade | --state-feedback] ... [--json] [--out GAINS.json]``."""
    args = _parser().parse_args(argv)
    try:
        model = _load_model(args.model)
        if args.state_feedback and args.d_cutoff is not None:
            raise InvalidParameterError("--d-cutoff applies to the cascade's C2 only, not to state feedback")
        fn = state_feedback if args.state_feedback else pid_cascade
        kw: Dict[str, Any] = {}
        if args.population is not None:
            kw["population"] = args.population
        if args.generations is not None:
            kw["generations"] = args.generations
        if args.d_cutoff is not None:
            kw["d_cutoff_hz"] = args.d_cutoff
        with warnings.catch_warnings():
            # The summary (or the JSON) carries the margin warnings; they are not printed twice.
            warnings.simplefilter("ignore", LowMarginWarning)
            res = fn(
                model,
                bounds=args.bounds,
                cost=args.cost,
                seed=args.seed,
                t_end=args.t_end,
                reference=args.reference,
                amplitude=args.amplitude,
                period=args.period,
                u_limit=args.u_limit,
                sign=args.sign,
                **kw,
            )
    except QuadidError as exc:
        print(f"quadid tune: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        print(f"quadid tune: {exc}", file=sys.stderr)
        return 2
    if args.out:
        from .io import save

        try:
            save(res, args.out)
        except QuadidError as exc:
            print(f"quadid tune: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 2
        except OSError as exc:
            print(f"quadid tune: cannot write {args.out}: {exc}", file=sys.stderr)
            return 2
    if args.json:
        d = res.to_dict()
        print(
            json.dumps(
                {
                    k: d[k]
                    for k in (
                        "schema",
                        "kind",
                        "controller",
                        "gains",
                        "discrete_gains",
                        "cost",
                        "cost_name",
                        "margins",
                        "metrics",
                        "max_pole_radius",
                        "termination",
                        "evaluations",
                        "seed",
                        "bounds",
                        "at_bounds",
                        "margin_warnings",
                    )
                },
                indent=1,
                allow_nan=False,
            )
        )
    else:
        print(res.summary())
        if args.out:
            print(f"gains saved to {args.out}")
    if args.json:  # the summary carries them otherwise
        for w in res.margin_warnings:
            print(f"quadid tune: warning: {w}", file=sys.stderr)
    return 0
