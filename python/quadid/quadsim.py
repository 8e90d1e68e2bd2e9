"""6-DOF quadrotor simulator of the thesis aircraft, its flight software and its test benches.

The physics, sensors and flight software run in the Rust core (``quadcore::sim::quad``); this
module validates inputs and wraps the results. Conventions (see the core's documentation):

- frames: world z up (x magnetic north), body x forward, y left, z along the thrust; rotors
  numbered as in the X mixer of THESIS eq 4.9 (1 rear right, 2 front left, 3 front right,
  4 rear left; 1 and 2 spin clockwise seen from above);
- model: Newton-Euler rigid body (eq 4.4-4.10) with thrust ``kT w^2``, drag torque
  ``ktau w^2``, the gyroscopic rotor term, first-order motors (time constant ``motor_tau``) fed by
  an affine ESC map of the PWM pulse saturated to ``[0, w_max]``, gravity, linear drag and
  optional wind / disturbance; fixed-step RK4, ``dt = 1 ms`` by default;
- sensors (gyro rad/s, accelerometer in g, magnetometer uT) with the error models of THESIS
  eq 3.1, 3.2 and 3.6, noise, quantisation, saturation, a first-order chip low-pass and the
  rotor-imbalance vibration at the rotor frequency and its harmonics;
- flight software at 250 Hz: complementary filter (eq 5.2, beta 0.973, 5/45 Hz pre-filters),
  angle-P / rate-PID cascade per axis (eq 4.25; deg, deg/s, PWM microseconds), mixer, PWM
  limits 1000-2000 us, optional altitude hold;
- mounts: ``"free"``, ``"single_axis"`` (rig about one axis, viscous bearing), ``"ball_joint"``
  (3-D, no translation), ``"fixed"`` (bench).

Every recipe returns an :class:`Experiment` with ``data``, ``truth`` and the ``seed``.

Size limits (:data:`LIMITS`, checked before anything is allocated; a request beyond them raises
:class:`~quadid.errors.ResourceLimitError`): at most ``max_ticks`` = 5 000 000 control ticks
(20 000 s at 250 Hz) per run, ``max_steps`` = 20 000 000 physics steps, ``max_rows`` =
2 000 000 recorded samples per run or recipe (durations times sample rates), ``max_orientations``
= 10 000 poses and ``max_levels`` = 100 000 thrust-stand levels. Integer arguments (seeds,
register lengths, counts) must fit in 64 bits.
"""

from __future__ import annotations

import csv
import io as _stringio
import math
import os
from typing import Any, Dict, KeysView, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from ._arrays import as_float_array, nonneg_int, positive
from .errors import InvalidParameterError, ResourceLimitError, ShapeError
from .io import write_text_atomic

__all__ = [
    "QuadParams",
    "Experiment",
    "SimRun",
    "thesis_params",
    "THESIS_ID_GAINS",
    "THESIS_FLOWN_GAINS",
    "simulate",
    "rate_model",
    "prbs_experiment",
    "accel_session",
    "mag_session",
    "balancing_runs",
    "hover_hold",
    "thrust_stand",
    "motor_step",
    "bifilar_run",
    "pendulum_run",
    "VIBRATION_BEFORE",
    "VIBRATION_AFTER",
    "LIMITS",
    "write_ulog",
    "rate_setpoint_excitation",
    "TORQUE_SCALE_US",
]


def __dir__() -> List[str]:
    return sorted(__all__)


#: The simulator's size limits (see the module documentation).
LIMITS: Dict[str, int] = dict(_core.quadsim_limits())
_U64 = 2**64 - 1


def _uint(value: Any, name: str, hi: int = _U64) -> int:
    """A non-negative integer no larger than ``hi`` (``InvalidParameterError`` otherwise)."""
    v = nonneg_int(value, name)
    if v > hi:
        raise InvalidParameterError(f"{name} = {value!r}: must be <= {hi}")
    return v


def _count(value: Any, name: str, limit: int) -> int:
    """A non-negative integer count; above ``limit`` it is refused with ``ResourceLimitError``."""
    v = nonneg_int(value, name)
    if v > limit:
        err = ResourceLimitError(f"{name} = {v}: above the limit of {limit}")
        err.what, err.requested, err.limit = name, v, limit
        raise err
    return v


def _num(value: Any, name: str) -> float:
    """A finite float (the core checks the domain and names it)."""
    if isinstance(value, (bool, np.bool_)):
        raise InvalidParameterError(f"{name} = {value!r}: must be a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} = {value!r}: must be a number") from None
    if not math.isfinite(v):
        raise InvalidParameterError(f"{name} = {value!r}: must be finite")
    return v


SCHEMA = "quadid/1"
AXES = {"roll": 0, "pitch": 1, "yaw": 2, "x": 0, "y": 1, "z": 2}

#: Cascade gains per axis ``[c1_kp, c2_kp, c2_ki, c2_kd]`` of the identification phase
#: (THESIS §7; yaw chosen, the thesis gives none).
THESIS_ID_GAINS = [[5.0, 1.3, 0.01, 0.025], [5.0, 1.3, 0.01, 0.025], [2.0, 0.5, 0.05, 0.0]]
#: Gains flown after tuning (THESIS Table 5.18, trimmed).
THESIS_FLOWN_GAINS = [[3.0, 0.55, 0.045, 0.01], [3.0, 0.55, 0.045, 0.01], [2.0, 0.5, 0.05, 0.0]]
#: Motor + propeller imbalance before / after balancing (THESIS §4 table), g at hover speed.
VIBRATION_BEFORE = (1.99, 1.89, 1.78, 1.92)
VIBRATION_AFTER = (1.09, 0.89, 1.28, 1.12)

_PARAM_VEC = {"inertia": 3, "drag": 3, "rot_damping": 3}
_PARAM_KEYS = (
    "mass",
    "arm",
    "kt",
    "ktau",
    "inertia",
    "rotor_inertia",
    "motor_tau",
    "w_max",
    "pwm_zero",
    "pwm_full",
    "g",
    "drag",
    "rot_damping",
)


def _axis(axis: Any) -> int:
    if isinstance(axis, str):
        if axis.lower() not in AXES:
            raise InvalidParameterError(f"axis = {axis!r}: expected 'roll', 'pitch', 'yaw' or 0, 1, 2")
        return AXES[axis.lower()]
    a = nonneg_int(axis, "axis")
    if a > 2:
        raise InvalidParameterError(f"axis = {axis!r}: expected 0, 1 or 2")
    return a


def _floats(v: Any, name: str) -> list:
    """A scalar, sequence or None as a list of floats (None and empty mean 'off')."""
    if v is None:
        return []
    if isinstance(v, (bool, np.bool_)):
        return [1.0 if v else 0.0]
    try:
        a = np.asarray(v)
    except Exception:
        raise ShapeError(f"{name}: cannot be read as numbers") from None
    if a.dtype.kind not in "iuf":
        raise InvalidParameterError(f"{name}: expected numbers, got {a.dtype}")
    return [float(x) for x in a.reshape(-1)]


def _opts(d: Union[None, Mapping[str, Any], QuadParams], name: str) -> Optional[Dict[str, list]]:
    if d is None:
        return None
    if isinstance(d, QuadParams):
        d = d.to_dict(plain=True)
    if not isinstance(d, Mapping):
        raise InvalidParameterError(f"{name} must be a dict, got {type(d).__name__}")
    return {str(k): _floats(v, f"{name}[{k!r}]") for k, v in d.items() if k not in ("schema", "kind", "derived")}


def _gains(g: Any) -> Optional[list]:
    if g is None:
        return None
    a = as_float_array(g, "gains")
    if a.shape == (4,):
        a = np.vstack([a, a, a])
    if a.shape != (3, 4):
        raise ShapeError(f"gains: expected (3, 4) rows [c1_kp, c2_kp, c2_ki, c2_kd] per axis (or one row of 4), got {a.shape}")
    return a.tolist()


class QuadParams:
    """Physical parameters (defaults: the thesis aircraft, THESIS §5). Attributes: ``mass`` [kg],
    ``arm`` [m], ``kt`` [N/(rad/s)^2], ``ktau`` [N m/(rad/s)^2], ``inertia`` (Ix, Iy, Iz) [kg m^2],
    ``rotor_inertia`` [kg m^2], ``motor_tau`` [s], ``w_max`` [rad/s], ``pwm_zero``/``pwm_full``
    [us], ``g`` [m/s^2], ``drag`` [N/(m/s)], ``rot_damping`` [N m/(rad/s)]; derived
    ``hover_speed``, ``hover_pwm``, ``k_pwm``, ``torque_per_us`` (per axis) and ``rig_damping``.
    Invalid values (negative mass, zero inertia, NaN, ...) raise ``InvalidParameterError``."""

    mass: float
    arm: float
    kt: float
    ktau: float
    inertia: Tuple[float, float, float]
    rotor_inertia: float
    motor_tau: float
    w_max: float
    pwm_zero: float
    pwm_full: float
    g: float
    drag: float
    rot_damping: float

    def __init__(self, **overrides: Any) -> None:
        for k in overrides:
            if k not in _PARAM_KEYS:
                raise InvalidParameterError(f"unknown parameter {k!r}; expected one of {_PARAM_KEYS}")
        d = _core.quadsim_params(_opts(overrides, "params"))
        self._d = d
        for k in _PARAM_KEYS:
            v = d[k]
            setattr(self, k, tuple(v) if isinstance(v, list) else float(v))
        der = d["derived"]
        self.hover_speed = float(der["hover_speed"])
        self.hover_pwm = float(der["hover_pwm"])
        self.k_pwm = float(der["k_pwm"])
        self.h = float(der["h"])
        self.torque_per_us = tuple(der["torque_per_us"])
        self.rig_damping = tuple(der["rig_damping"])

    def replace(self, **changes: Any) -> "QuadParams":
        d = self.to_dict(plain=True)
        d.update(changes)
        return QuadParams(**d)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self, plain: bool = False) -> Dict[str, Any]:
        d = {k: (list(getattr(self, k)) if k in _PARAM_VEC else getattr(self, k)) for k in _PARAM_KEYS}
        if plain:
            return d
        d.update({"schema": SCHEMA, "kind": "quad_params"})
        d["derived"] = {
            "hover_speed": self.hover_speed,
            "hover_pwm": self.hover_pwm,
            "k_pwm": self.k_pwm,
            "torque_per_us": list(self.torque_per_us),
        }
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "QuadParams":
        if not isinstance(d, Mapping):
            raise InvalidParameterError(f"QuadParams.from_dict: expected a dict, got {type(d).__name__}")
        return cls(**{k: d[k] for k in _PARAM_KEYS if k in d})

    def summary(self) -> str:
        return (
            f"QuadParams: m = {self.mass} kg, l = {self.arm} m, kT = {self.kt:.4g}, ktau = {self.ktau:.4g}, "
            f"I = {self.inertia} kg m^2, Jr = {self.rotor_inertia:.3g} kg m^2, tau_m = {self.motor_tau} s; "
            f"hover {self.hover_speed:.1f} rad/s at {self.hover_pwm:.1f} us"
        )

    def __repr__(self) -> str:
        return self.summary()


def thesis_params() -> QuadParams:
    """The thesis aircraft (THESIS §5)."""
    return QuadParams()


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    return v


class Experiment:
    """Named data with the truth attached: ``kind``, ``data`` (dict of arrays and scalars),
    ``truth`` (dict of the simulator's parameters the data should let one recover), ``seed``.
    ``exp["u"]`` and ``exp.u`` read ``data``."""

    def __init__(self, raw: Mapping[str, Any], options: Optional[Dict[str, Any]] = None) -> None:
        self.kind = str(raw["kind"])
        self.data = dict(raw["data"])
        self.truth = dict(raw["truth"])
        self.seed = int(raw["seed"])
        self.options = dict(options or {})

    def __getitem__(self, k: str) -> Any:
        return self.data[k]

    def __getattr__(self, k: str) -> Any:
        if k.startswith("_") or k in ("data", "truth"):
            raise AttributeError(k)
        try:
            return self.data[k]
        except KeyError:
            raise AttributeError(k) from None

    def keys(self) -> KeysView[str]:
        return self.data.keys()

    def plot(self, keys: Optional[Sequence[str]] = None, ax: Any = None) -> Any:
        """Time series of the experiment (see :func:`quadid.plot.experiment`); returns the axes."""
        from . import plot

        return plot.experiment(self, keys, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "sim_experiment",
            "experiment": self.kind,
            "seed": self.seed,
            "options": _jsonable(self.options),
            "data": _jsonable(self.data),
            "truth": _jsonable(self.truth),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Experiment":
        def conv(m: Any) -> Dict[str, Any]:
            return {k: (np.asarray(v, dtype=float) if isinstance(v, list) else v) for k, v in m.items()}

        if not isinstance(d, Mapping):
            raise InvalidParameterError(f"Experiment.from_dict: expected a dict, got {type(d).__name__}")
        try:
            return cls(
                {"kind": d["experiment"], "data": conv(d["data"]), "truth": conv(d["truth"]), "seed": d["seed"]}, d.get("options")
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InvalidParameterError(f"Experiment.from_dict: malformed document ({type(exc).__name__}: {exc})") from None

    def to_csv(self, path: Union[str, "os.PathLike[str]"], keys: Optional[Sequence[str]] = None) -> str:
        """Writes the time series that have as many rows as ``data['t']`` (or the given keys) to
        one CSV file (2-D arrays become ``name_0, name_1, ...``); atomic replace."""
        n = len(self.data["t"]) if "t" in self.data else None
        if keys is None:
            keys = [
                k for k, v in self.data.items() if isinstance(v, np.ndarray) and v.ndim >= 1 and (n is None or v.shape[0] == n)
            ]
        cols, names = [], []
        for k in keys:
            v = np.asarray(self.data[k], dtype=float)
            if v.ndim == 1:
                cols.append(v)
                names.append(k)
            else:
                for j in range(v.shape[1]):
                    cols.append(v[:, j])
                    names.append(f"{k}_{j}")
        if len({len(c) for c in cols}) > 1:
            raise ShapeError("to_csv: the selected series have different lengths")
        buf = _stringio.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(names)
        for row in zip(*cols):
            w.writerow([repr(float(x)) for x in row])
        # Through the package's atomic writer: a temporary file beside the target, then a
        # rename; device nodes, directories and the like are refused by it, never replaced.
        return str(write_text_atomic(path, buf.getvalue()))

    def summary(self) -> str:
        lines = [f"{self.kind} (seed {self.seed})", "  data:"]
        for k, v in self.data.items():
            lines.append(f"    {k}: {np.shape(v) if isinstance(v, np.ndarray) else v}")
        lines.append("  truth: " + ", ".join(sorted(self.truth)))
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"<Experiment {self.kind} seed={self.seed} keys={sorted(self.data)}>"


class SimRun(Experiment):
    """Record of :func:`simulate` (one row per sensor sample): ``t``, ``pos``, ``vel``, ``quat``,
    ``euler`` [rad], ``omega`` [rad/s], ``w`` [rad/s], ``pwm`` [us], ``force`` (true specific
    force, g), ``gyro``, ``acc``, ``mag``, ``baro`` and in closed loop ``angle_est`` [deg],
    ``rate``/``rate_raw`` [deg/s], ``rate_sp``, ``c2``, ``u`` [us], ``excitation``, ``throttle``,
    ``z_est``. ``truth`` holds the parameters."""

    def to_ulog(self, path: Union[str, "os.PathLike[str]"], **kwargs: Any) -> str:
        """Writes this run as a PX4 ULog: see :func:`write_ulog`."""
        return write_ulog(self, path, **kwargs)


def simulate(
    duration: float,
    *,
    mount: str = "free",
    axis: Any = 0,
    damping: Any = None,
    params: Any = None,
    sensors: Optional[Mapping[str, Any]] = None,
    wind: Optional[Mapping[str, Any]] = None,
    init: Optional[Mapping[str, Any]] = None,
    pwm: Any = None,
    reference: Any = None,
    excitation: Any = None,
    throttle: Any = None,
    altitude: Optional[float] = None,
    gains: Any = None,
    fsw: Optional[Mapping[str, Any]] = None,
    dt: float = 0.001,
    seed: int = 0,
) -> SimRun:
    """Simulates ``duration`` seconds (250 Hz control ticks).

    Open loop when ``pwm`` (ticks, 4) [us] is given; otherwise the flight software runs with
    angle ``reference`` (ticks, 3) [deg], ``excitation`` (ticks, 3) [us] added at the rate
    controllers' outputs, and ``throttle`` [us] (scalar or per tick) or ``altitude`` [m] hold.
    ``params`` is a :class:`QuadParams` or a dict of overrides; ``sensors`` a dict of overrides
    (keys: ideal, fs, acc_b/acc_s/acc_t, gyro_bias/gyro_scale/gyro_nonorth/gyro_misalign, mag_a (3x3),
    mag_b, no_mag, field, noise_scale, gyro_noise, acc_noise, mag_noise, gyro_lowpass_hz,
    acc_lowpass_hz (None: off), vibration (4 amplitudes, g), harmonics, axial, quantise, saturate,
    gyro_bias_walk); ``wind`` (mean, gust_std, gust_tau, force, torque); ``init`` (pos, vel, euler
    [rad], omega, w); ``gains`` (3, 4) per axis ``[c1_kp, c2_kp, c2_ki, c2_kd]`` (default: flown);
    ``fsw`` (beta, acc_lowpass, gyro_lowpass, d_cutoff_hz, rate_limit, u_limit, pwm_min, pwm_max,
    hover_pwm, calibrated, altitude_gains)."""
    duration = positive(duration, "duration")
    ticks = round(duration / 0.004)
    _count(ticks, "control ticks (duration x 250 Hz)", LIMITS["max_ticks"])
    if ticks < 1:
        raise InvalidParameterError(f"duration = {duration}: shorter than one control period (0.004 s)")

    def rows(x: Any, name: str, c: int) -> Optional[np.ndarray]:
        if x is None:
            return None
        a = as_float_array(x, name, ndim=2)
        if a.shape != (ticks, c):
            raise ShapeError(f"{name}: expected shape ({ticks}, {c}) for {duration} s at 250 Hz, got {a.shape}")
        return a

    pw = rows(pwm, "pwm", 4)
    ref = rows(reference, "reference", 3)
    exc = rows(excitation, "excitation", 3)
    if pw is not None and (ref is not None or exc is not None or throttle is not None or altitude is not None):
        raise InvalidParameterError("pwm (open loop) excludes reference, excitation, throttle and altitude")
    thr = None
    if throttle is not None:
        t = as_float_array(throttle, "throttle")
        if t.ndim == 0:
            thr = [float(t)]
        elif t.shape == (ticks,):
            thr = t.tolist()
        else:
            raise ShapeError(f"throttle: expected a scalar or ({ticks},), got {t.shape}")
    if altitude is not None:
        altitude = _num(altitude, "altitude")
    p = params if isinstance(params, QuadParams) else QuadParams(**(params or {}))
    raw = _core.quadsim_simulate(
        ticks,
        mount=str(mount),
        axis=_axis(axis),
        damping=None if damping is None else _floats(damping, "damping"),
        params=_opts(p, "params"),
        sensors=_opts(sensors, "sensors"),
        wind=_opts(wind, "wind"),
        init=_opts(init, "init"),
        pwm=pw,
        reference=ref,
        excitation=exc,
        throttle=thr,
        altitude=altitude,
        gains=_gains(gains),
        fsw=_opts(fsw, "fsw"),
        dt=positive(dt, "dt"),
        seed=_uint(seed, "seed"),
    )
    return SimRun(
        {"kind": "simulation", "data": raw, "truth": p.to_dict(), "seed": seed},
        {"duration": duration, "mount": mount, "dt": dt, "gains": _gains(THESIS_FLOWN_GAINS if gains is None else gains)},
    )


def rate_model(axis: Any = "roll", damping: Optional[float] = None, params: Any = None, ts: float = 0.004) -> Dict[str, Any]:
    """Linearised rate dynamics at hover, PWM differential [us] to rate [deg/s]:
    ``G(s) = K / ((I s + c)(tau_m s + 1))`` (``num``, ``den`` monic, ``poles``, ``dc_gain``) and its
    zero-order-hold equivalent at ``ts`` with one sample of delay (``a_zoh``, ``b_zoh``).
    ``damping`` defaults to the single-axis rig's ``rig_damping``."""
    p = params if isinstance(params, QuadParams) else QuadParams(**(params or {}))
    a = _axis(axis)
    c = p.rig_damping[a] if damping is None else _num(damping, "damping")
    d = _core.quadsim_rate_tf(a, c, _opts(p, "params"), positive(ts, "ts"))
    return {k: (np.asarray(v) if isinstance(v, list) else v) for k, v in d.items()}


def _sens(sensors: Any) -> Optional[Dict[str, list]]:
    return _opts(sensors, "sensors")


def prbs_experiment(
    axis: Any = "roll",
    *,
    mount: str = "single_axis",
    damping: Optional[float] = None,
    gains: Any = None,
    nbits: int = 9,
    clock: int = 8,
    amplitude: float = 40.0,
    periods: int = 2,
    settle: float = 1.0,
    params: Any = None,
    sensors: Optional[Mapping[str, Any]] = None,
    calibrated: bool = True,
    seed: int = 0,
) -> Experiment:
    """Closed-loop PRBS identification of one axis (THESIS §7, Figure 5.47): the cascade holds the
    angle at 0, a PRBS of ``amplitude`` us (register ``nbits``, ``clock`` samples per bit at 250 Hz)
    is added at the rate PID's output for ``periods`` periods. ``data``: ``t``, ``u`` (plant input
    [us]), ``y`` (measured rate [deg/s]), ``y_filtered``, ``rate_true``, ``angle_true``,
    ``angle_est``, ``prbs``, ``controller``, ``gyro_raw``, ``pwm``, ``ts``; ``truth``: the
    linearised model (``num``, ``den``, ``poles``, ``dc_gain``, ``a_zoh``, ``b_zoh``, ``poles_z``),
    the gains and the aircraft parameters. Mounts: ``"single_axis"``, ``"ball_joint"``, ``"free"``."""
    p = params if isinstance(params, QuadParams) else QuadParams(**(params or {}))
    raw = _core.quadsim_prbs(
        axis=_axis(axis),
        mount=str(mount),
        damping=None if damping is None else _num(damping, "damping"),
        gains=_gains(gains),
        nbits=_uint(nbits, "nbits", 2**32 - 1),
        clock=_count(clock, "clock", LIMITS["max_ticks"]),
        amplitude=positive(amplitude, "amplitude"),
        periods=_count(periods, "periods", LIMITS["max_ticks"]),
        settle=_num(settle, "settle"),
        params=_opts(p, "params"),
        sensors=_sens(sensors),
        calibrated=bool(calibrated),
        seed=_uint(seed, "seed"),
    )
    return Experiment(
        raw, {"axis": _axis(axis), "mount": mount, "nbits": nbits, "clock": clock, "amplitude": amplitude, "periods": periods}
    )


def accel_session(
    n_orient: int = 24, hold: float = 2.0, transition: float = 1.0, *, sensors: Optional[Mapping[str, Any]] = None, seed: int = 0
) -> Experiment:
    """Static multi-orientation accelerometer session (THESIS eq 3.3-3.5; the thesis used 24
    poses): ``data['means']`` (n, 3) per-pose means [g] (after 0.3 s of settling), the raw
    ``acc``/``gyro``/``mag`` streams with ``segment`` (pose index, -1 in transitions) and
    ``transition`` (transition index, -1 elsewhere), ``rotation_vectors`` of the transitions
    (body frame, rad: gyro calibration data); ``truth['acc_params']`` are the eq 3.1 parameters
    in the order (bx, by, bz, sx, sy, sz, txy, txz, tyz)."""
    raw = _core.quadsim_accel_session(
        _count(n_orient, "n_orient", LIMITS["max_orientations"]),
        positive(hold, "hold"),
        positive(transition, "transition"),
        _sens(sensors),
        _uint(seed, "seed"),
    )
    return Experiment(raw, {"n_orient": n_orient, "hold": hold, "transition": transition})


def mag_session(
    duration: float = 60.0, fs: float = 50.0, *, sensors: Optional[Mapping[str, Any]] = None, seed: int = 0
) -> Experiment:
    """Magnetometer rotation session (THESIS eq 3.6-3.14): the aircraft is turned through all
    orientations; ``data['mag']`` raw [uT]; ``truth``: ``mag_matrix`` (A), ``mag_offset`` (b),
    ``mag_correction`` (A^-1), ``field``, ``field_norm``."""
    raw = _core.quadsim_mag_session(positive(duration, "duration"), positive(fs, "fs"), _sens(sensors), _uint(seed, "seed"))
    return Experiment(raw, {"duration": duration, "fs": fs})


def balancing_runs(
    pwm: Optional[float] = None,
    duration: float = 10.0,
    fs: float = 1000.0,
    *,
    before: Sequence[float] = VIBRATION_BEFORE,
    after: Sequence[float] = VIBRATION_AFTER,
    seed: int = 0,
) -> Experiment:
    """Motor/propeller balancing runs on the bench (THESIS §4): each motor alone and all four at
    ``pwm`` (default: hover) for ``duration`` s, accelerometer at ``fs`` Hz with the chip low-pass
    off, before and after balancing. ``data['before/m1']`` ... ``data['after/all']`` (N, 3) [g];
    ``truth``: amplitudes, ``rotor_hz``, harmonics."""
    b = as_float_array(before, "before", ndim=1)
    a = as_float_array(after, "after", ndim=1)
    if b.shape != (4,) or a.shape != (4,):
        raise ShapeError("before and after: four amplitudes (g), one per motor")
    raw = _core.quadsim_balancing(
        None if pwm is None else _num(pwm, "pwm"),
        positive(duration, "duration"),
        positive(fs, "fs"),
        b.tolist(),
        a.tolist(),
        _uint(seed, "seed"),
    )
    return Experiment(raw, {"duration": duration, "fs": fs})


def hover_hold(
    duration: float = 30.0,
    z_ref: float = 1.0,
    *,
    wind: Optional[Mapping[str, Any]] = None,
    gains: Any = None,
    params: Any = None,
    sensors: Optional[Mapping[str, Any]] = None,
    calibrated: bool = True,
    reference: Any = None,
    seed: int = 0,
) -> Experiment:
    """Hover hold in free flight with the flight software (flown gains by default) and an
    altitude hold at ``z_ref`` m; optional ``reference`` (ticks, 3) [deg] and ``wind``."""
    p = params if isinstance(params, QuadParams) else QuadParams(**(params or {}))
    ref = None if reference is None else as_float_array(reference, "reference", ndim=2)
    raw = _core.quadsim_hover(
        positive(duration, "duration"),
        _num(z_ref, "z_ref"),
        _opts(wind, "wind"),
        _gains(gains),
        _opts(p, "params"),
        _sens(sensors),
        bool(calibrated),
        ref,
        _uint(seed, "seed"),
    )
    return Experiment(raw, {"duration": duration, "z_ref": z_ref})


def thrust_stand(
    levels: Any = None,
    *,
    settle: float = 1.0,
    hold: float = 2.0,
    motor: int = 0,
    noise: Sequence[float] = (2.0, 0.02, 0.002),
    params: Any = None,
    seed: int = 0,
) -> Experiment:
    """Test-bed sweep of one motor (THESIS §5.7.1): PWM ``levels`` [us] (default 1100-2000 by 50),
    per level ``hold`` s at 1 kHz after ``settle`` s; ``data``: ``pwm``, ``speed`` (tachometer,
    rad/s), ``thrust`` [N], ``torque`` [N m], ``level``; ``noise`` = (speed, thrust, torque) 1-sigma."""
    lv = np.arange(1100.0, 2001.0, 50.0) if levels is None else as_float_array(levels, "levels", ndim=1, min_len=1)
    _count(lv.size, "levels", LIMITS["max_levels"])
    nz = as_float_array(noise, "noise", ndim=1)
    if nz.shape != (3,):
        raise ShapeError("noise: (speed, thrust, torque)")
    p = params if isinstance(params, QuadParams) else QuadParams(**(params or {}))
    raw = _core.quadsim_thrust_stand(
        lv.tolist(),
        _num(settle, "settle"),
        positive(hold, "hold"),
        _uint(motor, "motor", 3),
        nz.tolist(),
        _opts(p, "params"),
        _uint(seed, "seed"),
    )
    return Experiment(raw, {"settle": settle, "hold": hold, "motor": motor})


def motor_step(
    pwm0: float = 1300.0,
    pwm1: float = 1700.0,
    *,
    t_step: float = 0.5,
    duration: float = 2.0,
    noise: float = 2.0,
    params: Any = None,
    seed: int = 0,
) -> Experiment:
    """PWM step of one motor on the bench, tachometer at 1 kHz; ``truth['tau']`` is the motor
    time constant."""
    p = params if isinstance(params, QuadParams) else QuadParams(**(params or {}))
    raw = _core.quadsim_motor_step(
        _num(pwm0, "pwm0"),
        _num(pwm1, "pwm1"),
        _num(t_step, "t_step"),
        _num(duration, "duration"),
        _num(noise, "noise"),
        _opts(p, "params"),
        _uint(seed, "seed"),
    )
    return Experiment(raw, {"pwm0": pwm0, "pwm1": pwm1})


def bifilar_run(
    axis: Any = "roll",
    *,
    b: float = 0.15,
    length: float = 0.6,
    theta0: float = 0.0873,
    zeta: float = 0.003,
    duration: float = 40.0,
    fs: float = 100.0,
    noise: Sequence[float] = (0.001, 0.005),
    params: Any = None,
    seed: int = 0,
) -> Experiment:
    """Bifilar pendulum about ``axis`` (THESIS eq 5.2-5.4; exact geometry integrated): ``data``:
    ``t``, ``angle`` [rad], ``rate`` [rad/s] with white noise ``noise``; ``truth``: ``inertia``,
    ``period`` (small-angle), ``mass``, ``b``, ``l_wire``, ``g``."""
    nz = as_float_array(noise, "noise", ndim=1)
    p = params if isinstance(params, QuadParams) else QuadParams(**(params or {}))
    raw = _core.quadsim_bifilar(
        _axis(axis),
        _num(b, "b"),
        _num(length, "length"),
        _num(theta0, "theta0"),
        _num(zeta, "zeta"),
        _num(duration, "duration"),
        _num(fs, "fs"),
        nz.tolist(),
        _opts(p, "params"),
        _uint(seed, "seed"),
    )
    return Experiment(raw, {"axis": _axis(axis), "b": b, "length": length})


def pendulum_run(
    length: float = 0.6,
    *,
    theta0: float = 0.0873,
    zeta: float = 0.003,
    duration: float = 40.0,
    fs: float = 100.0,
    noise: Sequence[float] = (0.001, 0.005),
    g: float = 9.81,
    seed: int = 0,
) -> Experiment:
    """The rig self-check as a simple pendulum (THESIS eq 5.5)."""
    nz = as_float_array(noise, "noise", ndim=1)
    raw = _core.quadsim_pendulum(
        _num(length, "length"),
        _num(theta0, "theta0"),
        _num(zeta, "zeta"),
        _num(duration, "duration"),
        _num(fs, "fs"),
        nz.tolist(),
        _num(g, "g"),
        _uint(seed, "seed"),
    )
    return Experiment(raw, {"length": length})


try:  # let qi.load rebuild saved experiments
    from .io import register_kind as _register_kind

    _register_kind("sim_experiment", Experiment.from_dict)
    _register_kind("quad_params", QuadParams.from_dict)
except ImportError:  # pragma: no cover
    pass


# -- flights as PX4 ULog -----------------------------------------------------------------

#: Normalisation of the rate controllers' outputs into PX4's torque setpoint [-1, 1]: the rate
#: PID output limit of the flight software (THESIS saturation, microseconds of PWM).
TORQUE_SCALE_US = 400.0
#: Standard gravity used to convert the accelerometer from g to m/s^2 (PX4 logs m/s^2).
G0 = 9.80665
_FRD = np.array([1.0, -1.0, -1.0])  # FLU <-> FRD (and NWU <-> NED): y and z negated


def rate_setpoint_excitation(setpoint: Any, gains: Any = None, ts: float = 0.004) -> np.ndarray:
    """The excitation (ticks, 3) [us] that makes the cascade fly the rate ``setpoint`` (ticks, 3)
    [deg/s] when its angle loop is off (``c1_kp = 0``, so the flight software's own rate
    set-point is 0).

    The simulator's flight software has no rate-setpoint input (it flies angles). Its rate PID
    is linear while unsaturated, ``C2(sp - rate) = C2(sp) - C2(rate)``, so adding
    ``C2(sp)`` at the rate controller's output (where :func:`simulate` adds ``excitation``)
    gives exactly the plant input of a rate-mode flight with set-point ``sp``. ``C2`` is the
    flight software's discrete PID: ``kp e(t) + ki ts sum_{j<=t} e(j) + kd (e(t) - e(t-1)) / ts``
    (no difference at the first tick, no derivative filter). The equality holds while the PID
    output stays inside its limit (400 us) and ``fsw`` leaves ``d_cutoff_hz`` unset. ``gains``:
    (3, 4) ``[c1_kp, c2_kp, c2_ki, c2_kd]`` per axis (only the C2 columns are used; default
    :data:`THESIS_FLOWN_GAINS`).
    """
    sp = as_float_array(setpoint, "setpoint", ndim=2)
    if sp.shape[1] != 3 or sp.shape[0] < 1:
        raise ShapeError(f"setpoint: expected shape (ticks, 3) [deg/s], got {sp.shape}")
    g = np.asarray(_gains(THESIS_FLOWN_GAINS if gains is None else gains))
    ts = positive(ts, "ts")
    de = np.vstack([np.zeros((1, 3)), np.diff(sp, axis=0)])
    return g[:, 1] * sp + g[:, 2] * ts * np.cumsum(sp, axis=0) + g[:, 3] / ts * de


def _euler_quat(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z) of ZYX Euler angles [rad]."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.column_stack(
        [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
    )


def write_ulog(
    run: "SimRun",
    path: Union[str, "os.PathLike[str]"],
    *,
    rate_setpoint: Any = None,
    gains: Any = None,
    torque_scale: float = TORQUE_SCALE_US,
    control_ts: float = 0.004,
) -> str:
    """Writes a closed-loop :func:`simulate` run as a PX4 ULog (atomically) and returns the path.

    Topics (timestamps: the run's time in microseconds since boot, ``round(t 1e6)``; vectors in
    PX4's FRD body frame, FLU y and z negated; attitude from NED to FRD):

    - ``vehicle_angular_velocity.xyz`` [rad/s]: the filtered rate the rate loop used (``rate``),
      one record per control tick; ``timestamp_sample`` equal to ``timestamp``;
    - ``vehicle_rates_setpoint.roll/pitch/yaw`` [rad/s]: ``rate_setpoint`` (ticks, 3) [deg/s]
      when given (the set-point flown through :func:`rate_setpoint_excitation`; at most 1e6 deg/s
      in magnitude), else the
      flight software's ``rate_sp``; ``thrust_body[2]`` = -(throttle - 1000) / 1000;
    - ``vehicle_torque_setpoint.xyz``: the plant input ``u`` (PID output + excitation) divided
      by ``torque_scale`` (the PID's output limit, 400 us), so [-1, 1] as PX4 normalises it;
    - ``vehicle_attitude.q`` (w, x, y, z): the flight software's estimated angles;
    - ``sensor_combined.gyro_rad`` [rad/s] and ``accelerometer_m_s2`` (specific force times
      9.80665) from the raw sensors, one record per sensor sample;
    - ``actuator_motors.control[0..3]`` = (pwm - 1000) / 1000 in the simulator's rotor order;
    - ``actuator_armed.armed`` = 1 from the first record.

    Floats are stored as float32, as PX4 logs them. Parameters: ``MC_ROLL_P`` ... (angle P,
    1/s) and ``MC_ROLLRATE_P/I/D`` ... in PX4's units (torque setpoint per rad/s: the thesis
    gains x 180/pi / ``torque_scale``), ``IMU_GYRO_CUTOFF`` (45 Hz); info ``sys_name``,
    ``ver_hw``, ``sim_seed``, ``sim_mount``. ``gains`` default: the run's (or the flown) gains.
    """
    from .logs import write_ulog as _write

    if not isinstance(run, SimRun):
        raise InvalidParameterError(f"run: expected a SimRun (qi.quadsim.simulate), got {type(run).__name__}")
    if "rate" not in run.data or "u" not in run.data:
        raise InvalidParameterError("run: an open-loop run has no flight software to log; simulate in closed loop")
    scale = positive(torque_scale, "torque_scale")
    cts = positive(control_ts, "control_ts")
    t = np.asarray(run.data["t"], dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise ShapeError("run: expected at least 2 recorded samples")
    ts_us = np.round(t * 1e6).astype(np.uint64)
    k = t / cts
    tick = np.abs(k - np.round(k)) < 1e-6
    n_ticks = int(np.count_nonzero(tick))
    tk = ts_us[tick]

    def frd(name: str, factor: float = 1.0) -> np.ndarray:
        return (np.asarray(run.data[name], dtype=np.float64) * factor * _FRD).astype(np.float32)

    d2r = math.pi / 180.0
    if rate_setpoint is None:
        sp = np.asarray(run.data["rate_sp"], dtype=np.float64)[tick]
    else:
        # Limit: |setpoint| <= 1e6 deg/s, far above any airframe and inside float32 once in rad/s.
        sp = as_float_array(rate_setpoint, "rate_setpoint", ndim=2, max_abs=1e6)
        if sp.shape != (n_ticks, 3):
            raise ShapeError(f"rate_setpoint: expected shape ({n_ticks}, 3) [deg/s] (one row per control tick), got {sp.shape}")
    sp_frd = (sp * d2r * _FRD).astype(np.float32)
    thr = np.asarray(run.data["throttle"], dtype=np.float64).reshape(-1)[tick]
    ang = np.asarray(run.data["angle_est"], dtype=np.float64)[tick] * d2r
    q = _euler_quat(ang[:, 0], -ang[:, 1], -ang[:, 2]).astype(np.float32)
    pwm = np.asarray(run.data["pwm"], dtype=np.float64)[tick]
    g = np.asarray(_gains(run.options.get("gains", THESIS_FLOWN_GAINS) if gains is None else gains))
    topics: Dict[Any, Dict[str, Any]] = {
        "vehicle_angular_velocity": {"timestamp_sample": tk, "xyz": frd("rate", d2r)[tick]},
        "vehicle_rates_setpoint": {
            "roll": sp_frd[:, 0],
            "pitch": sp_frd[:, 1],
            "yaw": sp_frd[:, 2],
            "thrust_body": np.column_stack([np.zeros(n_ticks), np.zeros(n_ticks), -(thr - 1000.0) / 1000.0]).astype(np.float32),
        },
        "vehicle_torque_setpoint": {"timestamp_sample": tk, "xyz": frd("u", 1.0 / scale)[tick]},
        "vehicle_attitude": {"timestamp_sample": tk, "q": q},
        "sensor_combined": {"gyro_rad": frd("gyro"), "accelerometer_m_s2": frd("acc", G0)},
        "actuator_motors": {"timestamp_sample": tk, "control": np.clip((pwm - 1000.0) / 1000.0, 0.0, 1.0).astype(np.float32)},
        "actuator_armed": {"armed": np.ones(1, dtype=bool)},
    }
    stamps: Dict[Any, Any] = {name: tk for name in topics}
    stamps["sensor_combined"] = ts_us
    stamps["actuator_armed"] = ts_us[:1]
    params: Dict[str, Any] = {"IMU_GYRO_CUTOFF": 45.0}
    for i, ax in enumerate(("ROLL", "PITCH", "YAW")):
        params[f"MC_{ax}_P"] = float(g[i, 0])
        for j, term in ((1, "P"), (2, "I"), (3, "D")):
            params[f"MC_{ax}RATE_{term}"] = float(g[i, j] / d2r / scale)
    info = {
        "sys_name": "quadid quadsim",
        "ver_hw": "QUADSIM",
        "sim_seed": str(run.seed),
        "sim_mount": str(run.options.get("mount", "")),
    }
    return str(_write(path, topics, stamps, parameters=params, info=info))
