"""Sensor calibration (THESIS ch. 3.2): static intervals, accelerometer and gyro error models,
magnetometer hard/soft-iron ellipsoid fit and barometric altitude.

Samples are arrays of shape ``(N, 3)`` (columns x, y, z) in the sensor frame, in any one unit
(raw counts are fine); results map raw samples to corrected ones with ``apply(raw)`` and are
saved as versioned JSON (``"schema": "quadid/1"``).

Models
------
- accelerometer (eq 3.1): ``a_f = T S (a - b)``, ``S = diag(scale)``,
  ``T = [[1,0,0],[Txy,1,0],[Txz,Tyz,1]]`` (lower triangular, unit diagonal: the calibrated x
  axis is the sensor's x axis, the calibrated y axis lies in the sensor's x-y plane), fitted by
  Levenberg-Marquardt to ``|a_f| = g`` over the static orientations (eq 3.3-3.5). The means are
  in ``unit`` = ``"g"``, ``"m/s^2"`` or ``"counts"`` (with ``lsb_per_g``); the calibrated output
  and both RMSE figures are in g (``"g"``, ``"counts"``) or m/s^2 (``"m/s^2"``), and
  ``rmse_before_g`` / ``rmse_after_g`` give them in g. Fewer than 21 poses for the 9-parameter
  model (THESIS §2; 14 for the 6-parameter one), or pose directions that do not span the
  sphere, raise :class:`~quadid.errors.IllConditionedWarning`.
  :meth:`AccelCalibration.to_upper_triangular` converts to the upper-triangular form
  ``a = T_u K (raw + b_u)`` of Tedaldi et al. (ICRA 2014), the form of the MPU-6050 calibration
  tools: the same vectors up to the rotation ``Q`` it returns (``a_upper = Q^T a_f``);
- gyro (eq 3.2): ``omega = K (raw - bias)``, ``K = T diag(scale)`` with unit-diagonal ``T``;
- magnetometer (eq 3.6-3.14): ``h = M (raw - b)`` with symmetric ``M`` so that
  ``|h| = field_norm``.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np

from . import _core
from ._arrays import as_float_array, in_kernel_layout, positive
from .errors import CalibrationError, IllConditionedWarning, InvalidParameterError, LogFormatError, ShapeError, TooShortError
from .io import write_json_atomic

__all__ = [
    "StaticIntervals",
    "static_intervals",
    "AccelCalibration",
    "accelerometer",
    "GyroCalibration",
    "gyro",
    "MagCalibration",
    "magnetometer",
    "barometric_altitude",
    "THESIS_SCALE_HEIGHT",
    "from_dict",
    "load",
    "STANDARD_GRAVITY",
    "MIN_POSES",
]


def __dir__() -> List[str]:
    return sorted(__all__)


#: Standard gravity (m/s^2): the g of ``unit="m/s^2"`` and of the ``*_g`` figures.
STANDARD_GRAVITY = 9.80665
#: Poses below which a fit is flagged as poorly conditioned: at least 21 orientations for the
#: 9-parameter model (THESIS §2; the thesis used 24), 14 for the 6-parameter one (the same
#: ratio of poses to parameters).
MIN_POSES = {"9": 21, "6": 14}
_UNITS = ("g", "m/s^2", "counts")

SCHEMA = "quadid/1"
#: Scale height of the thesis' short barometric form, eq 3.16 (m).
THESIS_SCALE_HEIGHT = 8453.669


def _rows3(x: Any, name: str, min_len: int = 0) -> np.ndarray:
    a = as_float_array(x, name, ndim=2, min_len=min_len)
    if a.shape[1] != 3:
        raise ShapeError(f"{name}: expected shape (N, 3), got {a.shape}")
    return a


def _vec3(x: Any, name: str) -> np.ndarray:
    a = as_float_array(x, name, ndim=1)
    if a.shape != (3,):
        raise ShapeError(f"{name}: expected shape (3,), got {a.shape}")
    return a


def _save(obj: dict, path: "os.PathLike[str] | str") -> None:
    """JSON through the package's atomic writer (:func:`quadid.io.write_json_atomic`)."""
    write_json_atomic(path, obj)


def _f(x: Any) -> float:
    # Saved files store NaN as null (JSON has no NaN).
    return float("nan") if x is None else float(x)


class _Affine:
    """Shared behaviour of the calibration results: ``apply``, JSON round trip."""

    kind = ""
    _offset_attr = "offset"

    def _matrix(self) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    def apply(self, raw: Any) -> np.ndarray:
        """Corrected samples for raw samples of shape (N, 3) (or one sample of shape (3,))."""
        a = as_float_array(raw, "raw")
        single = a.ndim == 1
        if single:
            a = a.reshape(1, -1)
        a = _rows3(a, "raw")
        out = _core.calib_apply_affine(
            a,
            np.ascontiguousarray(getattr(self, self._offset_attr), dtype=float),
            np.ascontiguousarray(self._matrix(), dtype=float),
        )
        return out[0] if single else out

    def save(self, path: "os.PathLike[str] | str") -> None:
        """Writes ``to_dict()`` as JSON (atomically)."""
        _save(self.to_dict(), path)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> dict:  # pragma: no cover - overridden
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<{type(self).__name__}: {self.summary().splitlines()[0]}>"

    def summary(self) -> str:  # pragma: no cover - overridden
        raise NotImplementedError


class StaticIntervals:
    """Static intervals ``[start, stop)`` (sample indices) with per-axis ``mean`` and ``std``
    of the accelerometer (and ``gyro_mean``/``gyro_std`` when a gyro was given)."""

    def __init__(self, d: dict, fs: float):
        self.start = np.asarray(d["start"], dtype=np.int64)
        self.stop = np.asarray(d["stop"], dtype=np.int64)
        self.mean = np.asarray(d["mean"]).reshape(-1, 3)
        self.std = np.asarray(d["std"]).reshape(-1, 3)
        self.gyro_mean = None if "gyro_mean" not in d else np.asarray(d["gyro_mean"]).reshape(-1, 3)
        self.gyro_std = None if "gyro_std" not in d else np.asarray(d["gyro_std"]).reshape(-1, 3)
        self.threshold = float(d["threshold"])
        self.gyro_threshold = None if d.get("gyro_threshold") is None else float(d["gyro_threshold"])
        self.fs = fs
        #: The detector's arguments (for the messages that say which one to change).
        self.settings: Dict[str, Any] = dict(d.get("settings") or {})

    def __len__(self) -> int:
        return int(self.start.size)

    def __iter__(self) -> Any:
        return iter(zip(self.start.tolist(), self.stop.tolist()))

    @property
    def duration(self) -> np.ndarray:
        """Length of each interval in seconds."""
        return (self.stop - self.start) / self.fs

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> dict:
        d = {
            "schema": SCHEMA,
            "kind": "static_intervals",
            "fs": self.fs,
            "start": self.start.tolist(),
            "stop": self.stop.tolist(),
            "mean": self.mean.tolist(),
            "std": self.std.tolist(),
            "threshold": self.threshold,
            "gyro_threshold": self.gyro_threshold,
        }
        if self.gyro_mean is not None and self.gyro_std is not None:
            d["gyro_mean"] = self.gyro_mean.tolist()
            d["gyro_std"] = self.gyro_std.tolist()
        return d

    def summary(self) -> str:
        lines = [f"{len(self)} static intervals (threshold {self.threshold:.4g})"]
        for k in range(len(self)):
            m = self.mean[k]
            lines.append(
                f"  [{self.start[k]:7d}, {self.stop[k]:7d})  {self.duration[k]:6.2f} s  mean ({m[0]:.5g}, {m[1]:.5g}, {m[2]:.5g})"
            )
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"<StaticIntervals: {len(self)} intervals>"


def static_intervals(
    acc: Any,
    fs: float,
    gyro: Any = None,
    window: float = 1.0,
    threshold: Optional[float] = None,
    gyro_threshold: Optional[float] = None,
    factor: float = 3.0,
    init_time: Optional[float] = None,
    min_duration: float = 1.0,
) -> StaticIntervals:
    """Detects static intervals in a raw accelerometer (and gyro) stream.

    The statistic is ``s_k = sqrt(sum of the per-axis variances over a centred window of
    `window` seconds)`` (units of the samples). A sample is static when ``s_k <= threshold`` (and
    the gyro statistic ``<= gyro_threshold``); runs of at least ``min_duration`` seconds become
    intervals. Automatic thresholds are ``factor`` times the median statistic of the first
    ``init_time`` seconds (a recording that starts at rest, Tedaldi's protocol) or, without
    ``init_time``, ``factor`` times its 20 % quantile.

    Returns a :class:`StaticIntervals` whose ``mean`` rows feed :func:`accelerometer`.
    """
    fs = positive(fs, "fs")
    window = positive(window, "window")
    min_duration = positive(min_duration, "min_duration")
    a = _rows3(acc, "acc")
    g = None if gyro is None else _rows3(gyro, "gyro")
    if g is not None and g.shape[0] != a.shape[0]:
        raise ShapeError(f"gyro has {g.shape[0]} samples, acc has {a.shape[0]}")
    for name, arr in (("acc", a), ("gyro", g)):
        # Window variances square the samples: beyond 1e150 they overflow to inf.
        if arr is not None and arr.size and float(np.abs(arr).max()) > 1e150:
            raise InvalidParameterError(
                f"{name}: values up to {float(np.abs(arr).max()):.3g}; the window variance needs |x| <= 1e150"
            )
    n = a.shape[0]

    def samples(seconds: float, name: str) -> int:
        k = seconds * fs
        if not k <= n:
            # A window or interval longer than the record means too few samples; an initial
            # rest longer than the record is an option outside its domain.
            cls = InvalidParameterError if name == "init_time" else TooShortError
            raise cls(
                f"{name} = {seconds} s at fs = {fs} Hz is {k:.6g} samples, longer than the {n} samples of acc; "
                f"shorten {name} or record longer"
            )
        return int(round(k))

    init = None
    if init_time is not None:
        init = samples(positive(init_time, "init_time"), "init_time")
    thr = None if threshold is None else positive(threshold, "threshold")
    gthr = None if gyro_threshold is None else positive(gyro_threshold, "gyro_threshold")
    w = max(2, samples(window, "window"))
    ml = max(1, samples(min_duration, "min_duration"))
    factor = positive(factor, "factor")
    d = _core.calib_static_intervals(a, g, w, thr, gthr, factor, init, ml)
    d["settings"] = {
        "window": window,
        "threshold": threshold,
        "gyro_threshold": gyro_threshold,
        "factor": factor,
        "init_time": init_time,
        "min_duration": min_duration,
        "threshold_used": float(d["threshold"]),
    }
    return StaticIntervals(d, fs)


class AccelCalibration(_Affine):
    """Accelerometer error model ``a_f = T S (a - b)`` (THESIS eq 3.1).

    Attributes: ``offset`` (b, in the unit of the raw samples: ``input_unit``), ``scale``
    (diagonal of S: output unit per input unit), ``misalignment`` (T, 3x3 lower triangular, unit
    diagonal, ``[[1,0,0],[txy,1,0],[txz,tyz,1]]``), ``params`` and ``param_names`` (bx..bz,
    sx..sz, txy, txz, tyz), ``std`` (dict name -> standard deviation from
    ``sigma^2 (J^T J)^-1``, or None without spare orientations), ``rmse_before`` /
    ``rmse_after`` (RMSE of ``|a| - g`` over the poses, eq 3.5, both in ``unit``: "before" takes
    the raw means at their nominal scale, counts divided by ``lsb_per_g``), ``rmse_before_g`` /
    ``rmse_after_g`` (the same in g), ``residuals`` (per orientation, in ``unit``), ``g`` (the
    reference norm in ``unit``), ``unit`` (output unit, "g" or "m/s^2"), ``input_unit``,
    ``lsb_per_g``, ``model``, ``termination``.
    """

    kind = "accelerometer_calibration"

    def __init__(self, d: dict):
        self.model = str(d["model"])
        self.g = float(d["g"])
        self.unit = str(d.get("unit", "g"))
        self.input_unit = str(d.get("input_unit", self.unit))
        self.lsb_per_g = None if d.get("lsb_per_g") is None else float(d["lsb_per_g"])
        self.offset = np.asarray(d["offset"], dtype=float)
        self.scale = np.asarray(d["scale"], dtype=float)
        self.misalignment = np.asarray(d["misalignment"], dtype=float).reshape(3, 3)
        self.params = np.asarray(d["params"], dtype=float)
        self.param_names = list(d["param_names"])
        std = d.get("std")
        self.std = None if std is None else {n: _f(s) for n, s in zip(self.param_names, std)}
        self.rmse_before = float(d["rmse_before"])
        self.rmse_after = float(d["rmse_after"])
        self.residuals = np.asarray(d["residuals"], dtype=float)
        self.iterations = int(d.get("iterations", 0))
        self.termination = str(d.get("termination", ""))
        self.converged = bool(d.get("converged", True))

    @property
    def _to_g(self) -> float:
        return 1.0 / STANDARD_GRAVITY if self.unit == "m/s^2" else 1.0

    @property
    def rmse_before_g(self) -> float:
        """``rmse_before`` in g (m/s^2 divided by standard gravity)."""
        return self.rmse_before * self._to_g

    @property
    def rmse_after_g(self) -> float:
        """``rmse_after`` in g."""
        return self.rmse_after * self._to_g

    @property
    def matrix(self) -> np.ndarray:
        """``T S`` (corrected = matrix @ (raw - offset))."""
        return self.misalignment @ np.diag(self.scale)

    def _matrix(self) -> np.ndarray:
        return self.matrix

    def to_upper_triangular(self) -> Dict[str, Any]:
        """The same calibration in the upper-triangular convention of Tedaldi et al. (ICRA
        2014), the form of the MPU-6050 multi-position tools: ``a_u = T_u K (raw + b_u)`` with
        ``T_u = [[1, -a_yz, a_zy], [0, 1, -a_zx], [0, 0, 1]]``, ``K = diag(scale)`` and the bias
        added (``b_u = -offset``).

        A lower-triangular ``T S`` is not an upper-triangular matrix, so the calibrated frames
        differ by a rotation: ``T S = Q T_u K`` (a QR factorisation with a positive diagonal,
        ``det Q = +1``), hence ``a_u = Q^T a_f`` for every raw sample; both give the same norms.
        Returns ``T`` (T_u), ``scale`` (diagonal of K), ``bias`` (b_u), ``misalignment``
        (``[a_yz, a_zy, a_zx]``, the order of those tools' parameter files), ``rotation`` (Q,
        3x3), ``matrix`` (``T_u K``) and ``unit``."""
        m = self.matrix
        if not np.all(np.isfinite(m)):
            raise CalibrationError("the calibration matrix is not finite; nothing to convert")
        q, r = np.linalg.qr(m)
        # Positive diagonal of R (scale factors are positive): flip the matching columns of Q.
        sgn = np.where(np.diag(r) < 0.0, -1.0, 1.0)
        q, r = q * sgn, (r.T * sgn).T
        if np.linalg.det(q) < 0.0:  # pragma: no cover - det(T S) > 0 makes Q a rotation
            raise CalibrationError("the calibration matrix has a negative determinant (a mirrored axis)")
        k = np.diag(r).copy()
        tu = r / k  # column j divided by k_j: unit diagonal
        return {
            "T": tu,
            "scale": k,
            "bias": -self.offset.copy(),
            "misalignment": np.array([-tu[0, 1], tu[0, 2], -tu[1, 2]]),
            "rotation": q,
            "matrix": r,
            "unit": self.unit,
        }

    def plot(self, raw: Any, ax: Any = None) -> Any:
        """Norms of the raw and calibrated pose means ``raw`` (N, 3) against ``g`` (see :func:`quadid.plot.calibration`); returns the axes."""
        from . import plot

        return plot.calibration(self, raw, ax=ax)

    def to_dict(self) -> dict:
        return {
            "schema": SCHEMA,
            "kind": self.kind,
            "model": self.model,
            "g": self.g,
            "unit": self.unit,
            "input_unit": self.input_unit,
            "lsb_per_g": self.lsb_per_g,
            "offset": self.offset.tolist(),
            "scale": self.scale.tolist(),
            "misalignment": self.misalignment.tolist(),
            "params": self.params.tolist(),
            "param_names": self.param_names,
            "std": None if self.std is None else [self.std[n] for n in self.param_names],
            "rmse_before": self.rmse_before,
            "rmse_after": self.rmse_after,
            "residuals": self.residuals.tolist(),
            "iterations": self.iterations,
            "termination": self.termination,
            "converged": self.converged,
        }

    def summary(self) -> str:
        u = self.unit
        g_part = "" if u == "g" else f" ({self.rmse_before_g:.6g} g -> {self.rmse_after_g:.6g} g)"
        lines = [
            f"accelerometer model {self.model}: RMSE |a|-g {self.rmse_before:.6g} {u} -> {self.rmse_after:.6g} {u}{g_part} "
            f"({self.residuals.size} orientations, {self.termination})"
        ]
        for n, v in zip(self.param_names, self.params):
            sd = "" if self.std is None else f" +- {self.std[n]:.3g}"
            lines.append(f"  {n:4s} = {v: .6g}{sd}")
        return "\n".join(lines)


def _pose_geometry_warnings(m: np.ndarray, model: str, offset_guess: np.ndarray) -> None:
    """Warns when the poses cannot give a well-conditioned fit: too few for the model, or
    directions that do not span the sphere (crowded near a plane or in one hemisphere)."""
    need = MIN_POSES[model]
    if m.shape[0] < need:
        warnings.warn(
            f"accelerometer: {m.shape[0]} poses for the {model}-parameter model; at least {need} well-spread "
            f"orientations are needed for a well-conditioned fit (THESIS §2; the thesis used 24)",
            IllConditionedWarning,
            stacklevel=3,
        )
    d = m - offset_guess
    nrm = np.linalg.norm(d, axis=1, keepdims=True)
    d = d / np.where(nrm > 0, nrm, 1.0)
    # Uniform directions over the sphere: scatter eigenvalues 1/3 each and a mean of 0. A
    # great circle has a zero eigenvalue, one hemisphere a mean of length 1/2.
    lam = np.linalg.eigvalsh(d.T @ d / d.shape[0])
    mean = float(np.linalg.norm(d.mean(axis=0)))
    if lam[0] < 0.05 or mean > 0.5:
        warnings.warn(
            f"accelerometer: the pose directions do not span the sphere (smallest scatter eigenvalue {lam[0]:.3f}, "
            f"uniform 1/3, warning below 0.05; mean direction length {mean:.2f}, warning above 0.5); "
            f"offsets and scales along the missing directions are poorly determined",
            IllConditionedWarning,
            stacklevel=3,
        )


def accelerometer(
    means: Any,
    g: Optional[float] = None,
    model: str = "9",
    saturation: Optional[float] = None,
    max_iter: int = 200,
    *,
    unit: str = "g",
    lsb_per_g: Optional[float] = None,
) -> AccelCalibration:
    """Fits the accelerometer error model to static orientation means.

    ``means`` is an (M, 3) array of per-orientation mean accelerometer readings or a
    :class:`StaticIntervals`, in ``unit``: ``"g"``, ``"m/s^2"`` or ``"counts"`` (raw ADC
    counts; then ``lsb_per_g``, the nominal counts per g of the range, e.g. 16384 for an
    MPU-6050 at +-2 g, is required). The calibrated output (``apply``), the residuals and both
    RMSE figures are in g for ``"g"`` and ``"counts"`` and in m/s^2 for ``"m/s^2"``; "before"
    is the RMSE of the raw means taken at their nominal scale. ``g`` is the reference norm in
    that output unit (default 1 g or 9.80665 m/s^2; give the local gravity if known).
    ``model`` is ``"9"`` (offsets, scales, non-orthogonality) or ``"6"`` (offsets and scales).
    At least 9 (or 6) orientations are needed; fewer than 21 (or 14) or directions that do not
    span the sphere warn with :class:`~quadid.errors.IllConditionedWarning`. ``saturation``
    (in ``unit``) refuses orientations with a component at or beyond it.
    """
    si = means if isinstance(means, StaticIntervals) else None
    if si is not None:
        means = si.mean
    if not isinstance(unit, str) or unit not in _UNITS:
        raise InvalidParameterError(f"unit = {unit!r}: must be one of {_UNITS}")
    if model not in ("9", "6"):
        raise InvalidParameterError(f"model = {model!r}: must be '9' or '6'")
    m = _rows3(means, "means")
    if unit == "counts":
        if lsb_per_g is None:
            raise InvalidParameterError("lsb_per_g: required with unit='counts' (nominal counts per g, e.g. 16384 for +-2 g)")
        lsb = positive(lsb_per_g, "lsb_per_g")
    elif lsb_per_g is not None:
        raise InvalidParameterError(f"lsb_per_g = {lsb_per_g!r}: only with unit='counts' (unit is {unit!r})")
    else:
        lsb = 1.0
    out_unit = "m/s^2" if unit == "m/s^2" else "g"
    g_nom = STANDARD_GRAVITY if out_unit == "m/s^2" else 1.0
    g = g_nom if g is None else positive(g, "g")
    if not (0.9 * g_nom <= g <= 1.1 * g_nom):
        raise InvalidParameterError(
            f"g = {g!r}: the reference norm in {out_unit} must be within 10 % of {g_nom} (for unit={unit!r}); "
            f"pass unit='m/s^2' for m/s^2 means, unit='counts' with lsb_per_g for raw counts"
        )
    with np.errstate(all="ignore"):
        x = m / lsb  # in the output unit at the nominal scale
    # Static means of an accelerometer are within a few times g at their nominal scale; values
    # beyond 1e6 g (or an overflow of the conversion) are a unit mistake, refused by name below
    # before any norm is formed.
    if x.size and not (np.all(np.isfinite(x)) and float(np.abs(x).max()) <= 1e6 * g):
        raise InvalidParameterError(
            f"means: values up to {float(np.abs(m).max()):.3g} at unit={unit!r} are far from g = {g} {out_unit}; "
            f"give unit='g', 'm/s^2' or 'counts' with the right lsb_per_g"
        )
    need = 9 if model == "9" else 6
    if si is not None and x.shape[0] < need:
        st = si.settings
        raise TooShortError(
            f"accelerometer: {x.shape[0]} static intervals for the {model}-parameter model, needs at least {need} "
            f"(21+ recommended). Detect more with static_intervals(...): raise threshold (used {st.get('threshold_used', si.threshold):.4g}) "
            f"or factor (now {st.get('factor')}), shorten window (now {st.get('window')} s) or min_duration "
            f"(now {st.get('min_duration')} s)"
        )
    med = float(np.median(np.linalg.norm(x, axis=1))) if x.shape[0] else g
    if x.shape[0] and not (0.5 * g <= med <= 2.0 * g):
        hint = {"g": "m/s^2 or counts?", "m/s^2": "g or counts?", "counts": "is lsb_per_g right?"}[unit]
        raise InvalidParameterError(
            f"means: median norm {med:.6g} {out_unit} at unit={unit!r} is far from g = {g} ({hint}); "
            f"give unit='g', 'm/s^2' or 'counts' with lsb_per_g"
        )
    sat = None if saturation is None else positive(saturation, "saturation") / lsb
    if sat is not None and not math.isfinite(sat):
        raise InvalidParameterError(f"saturation = {saturation!r}: too large for lsb_per_g = {lsb}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise InvalidParameterError(f"max_iter = {max_iter!r}: must be an integer >= 1")
    if x.shape[0] >= need:
        _pose_geometry_warnings(x, model, np.zeros(3))
    d = _core.calib_accelerometer(x, g, model, sat, min(int(max_iter), 100_000))
    d["model"], d["g"] = model, g
    d["std"] = None if d["std"] is None else list(d["std"])
    d["unit"], d["input_unit"], d["lsb_per_g"] = out_unit, unit, (lsb if unit == "counts" else None)
    if lsb != 1.0:
        # Fit in g on means / lsb; raw counts c map as T S (c / L - b) = T (S / L) (c - L b).
        d["offset"] = [v * lsb for v in d["offset"]]
        d["scale"] = [v / lsb for v in d["scale"]]
        p = list(d["params"])
        p[0:3] = [v * lsb for v in p[0:3]]
        p[3:6] = [v / lsb for v in p[3:6]]
        d["params"] = p
        if d["std"] is not None:
            sd = list(d["std"])
            sd[0:3] = [v * lsb for v in sd[0:3]]
            sd[3:6] = [v / lsb for v in sd[3:6]]
            d["std"] = sd
    return AccelCalibration(d)


class GyroCalibration(_Affine):
    """Gyro model ``omega = K (raw - bias)``, ``K = misalignment @ diag(scale)`` (THESIS eq 3.2;
    the misalignment rotation, non-orthogonality and scale of the thesis multiply into ``K``).

    Attributes: ``bias``, ``scale`` (diagonal of K), ``misalignment`` (unit diagonal), ``matrix``
    (K), ``residuals`` (angle error per rotation, in the unit of ``angles``), ``spread`` (smallest
    over largest singular value of the integrated rotations).
    """

    kind = "gyro_calibration"
    _offset_attr = "bias"

    def __init__(self, d: dict):
        self.bias = np.asarray(d["bias"], dtype=float)
        self.scale = np.asarray(d["scale"], dtype=float)
        self.misalignment = np.asarray(d["misalignment"], dtype=float).reshape(3, 3)
        self.matrix = np.asarray(d["matrix"], dtype=float).reshape(3, 3)
        self.residuals = np.asarray(d.get("residuals", []), dtype=float)
        self.spread = _f(d.get("spread"))

    def _matrix(self) -> np.ndarray:
        return self.matrix

    def to_dict(self) -> dict:
        return {
            "schema": SCHEMA,
            "kind": self.kind,
            "bias": self.bias.tolist(),
            "scale": self.scale.tolist(),
            "misalignment": self.misalignment.tolist(),
            "matrix": self.matrix.tolist(),
            "residuals": self.residuals.tolist(),
            "spread": self.spread,
        }

    def summary(self) -> str:
        return (
            f"gyro calibration: bias {np.array2string(self.bias, precision=5)}, scale {np.array2string(self.scale, precision=6)}, "
            f"max rotation residual {self.residuals.max() if self.residuals.size else float('nan'):.3g}"
        )


def gyro(rotations: Sequence[Any], angles: Any, fs: float, bias: Any = None, static: Any = None) -> GyroCalibration:
    """Gyro bias, scale factors and misalignment.

    ``rotations``: list of (N_i, 3) raw gyro segments, each a rotation about an axis fixed in the
    sensor; ``angles``: (R, 3) known rotation vectors (axis times angle, sensor frame, in the
    unit the corrected gyro should integrate to, rad for rad/s); ``fs``: sample rate (Hz).
    The bias is ``bias`` if given, else the mean of the ``static`` raw samples (N, 3), else zero.
    At least three rotations spanning three axes are needed. ``K`` solves
    ``K sum_k (raw_k - bias) / fs = angle_i`` in the least-squares sense.
    """
    fs = positive(fs, "fs")
    if isinstance(rotations, np.ndarray) and rotations.ndim == 2:
        raise ShapeError("rotations: expected a list of (N_i, 3) arrays, got one 2-D array")
    try:
        rots = [_rows3(r, f"rotations[{i}]", min_len=2) for i, r in enumerate(rotations)]
    except TypeError:
        raise ShapeError("rotations: expected a list of (N_i, 3) arrays") from None
    ang = _rows3(angles, "angles")
    if ang.shape[0] != len(rots):
        raise ShapeError(f"angles has {ang.shape[0]} rows for {len(rots)} rotations")
    if bias is not None and static is not None:
        raise InvalidParameterError("give bias or static, not both")
    if bias is not None:
        b = _vec3(bias, "bias")
    elif static is not None:
        b = _rows3(static, "static", min_len=1).mean(axis=0)
    else:
        b = np.zeros(3)
    d = _core.calib_gyro(rots, ang, 1.0 / fs, b)
    vals = np.concatenate([np.ravel(d[k]) for k in ("bias", "scale", "matrix", "residuals")]).astype(float)
    if not np.all(np.isfinite(vals)):
        raise CalibrationError("gyro: the fit overflowed (rotations or angles of extreme magnitude); check the units of both")
    return GyroCalibration(d)


class MagCalibration(_Affine):
    """Magnetometer hard/soft-iron calibration: ``corrected = matrix @ (raw - offset)``.

    Attributes: ``offset`` (b, combined hard iron and sensor offset), ``matrix`` (symmetric,
    ``H_m Q^(1/2)`` with ``Q = A^-T A^-1`` of eq 3.12-3.14), ``field_norm`` (H_m), ``coverage``
    (fraction of 100 equal-area cells of the sphere visited by the corrected directions),
    ``residual_rms`` (RMS of ``|corrected| - field_norm``), ``norm_spread_before`` /
    ``norm_spread_after`` (std over mean of the raw / corrected norms), ``algebraic_offset`` /
    ``algebraic_matrix`` (the guaranteed-ellipsoid algebraic fit before refinement).
    """

    kind = "magnetometer_calibration"

    def __init__(self, d: dict):
        self.offset = np.asarray(d["offset"], dtype=float)
        self.matrix = np.asarray(d["matrix"], dtype=float).reshape(3, 3)
        self.field_norm = float(d["field_norm"])
        self.coverage = float(d["coverage"])
        self.residual_rms = float(d["residual_rms"])
        self.norm_spread_before = float(d["norm_spread_before"])
        self.norm_spread_after = float(d["norm_spread_after"])
        self.algebraic_offset = np.asarray(d.get("algebraic_offset", self.offset), dtype=float)
        self.algebraic_matrix = np.asarray(d.get("algebraic_matrix", self.matrix), dtype=float).reshape(3, 3)
        self.iterations = int(d.get("iterations", 0))
        self.termination = d.get("termination")
        self.converged = bool(d.get("converged", True))
        self.n_points = int(d.get("n_points", 0))

    def _matrix(self) -> np.ndarray:
        return self.matrix

    def plot(self, raw: Any, ax: Any = None) -> Any:
        """Norms of the raw and calibrated samples ``raw`` (N, 3) against the field norm (see :func:`quadid.plot.calibration`); returns the axes."""
        from . import plot

        return plot.calibration(self, raw, ax=ax)

    def plot_ellipsoid(self, raw: Any, ax: Any = None) -> Any:
        """The raw samples and the fitted ellipsoid in 3-D (see :func:`quadid.plot.ellipsoid`); returns the axes."""
        from . import plot

        return plot.ellipsoid(self, raw, ax=ax)

    def to_dict(self) -> dict:
        return {
            "schema": SCHEMA,
            "kind": self.kind,
            "offset": self.offset.tolist(),
            "matrix": self.matrix.tolist(),
            "field_norm": self.field_norm,
            "coverage": self.coverage,
            "residual_rms": self.residual_rms,
            "norm_spread_before": self.norm_spread_before,
            "norm_spread_after": self.norm_spread_after,
            "algebraic_offset": self.algebraic_offset.tolist(),
            "algebraic_matrix": self.algebraic_matrix.tolist(),
            "iterations": self.iterations,
            "termination": self.termination,
            "converged": self.converged,
            "n_points": self.n_points,
        }

    def summary(self) -> str:
        return (
            f"magnetometer calibration: offset {np.array2string(self.offset, precision=5)}, coverage {self.coverage:.2f}, "
            f"residual RMS {self.residual_rms:.4g} (field norm {self.field_norm:g}), norm spread {self.norm_spread_before:.3g} -> {self.norm_spread_after:.3g}"
        )


def magnetometer(
    points: Any,
    field_norm: float = 1.0,
    min_coverage: float = 0.3,
    max_rel_residual: float = 0.25,
    max_axis_ratio: float = 20.0,
    refine: bool = True,
    max_iter: int = 200,
) -> MagCalibration:
    """Hard- and soft-iron calibration from raw samples (N, 3) rotated through all orientations.

    Guaranteed-ellipsoid algebraic fit (constraint ``4J - I^2 = 1``) on the whitened cloud, then
    Levenberg-Marquardt on the norm residual ``|M (H - b)| - field_norm``. Planar clouds
    (rotations about one axis), clusters and partial rotations are refused with
    :class:`~quadid.errors.DegenerateGeometryError` (``err.coverage``), clouds that are not
    ellipsoids with :class:`~quadid.errors.CalibrationError`.
    """
    if in_kernel_layout(points, 3):
        # Already in the kernel's layout: read in place (no copy); the kernel checks finiteness
        # in its first pass (NonFiniteError with the flat index) and keeps the GIL meanwhile so
        # the array cannot change under it.
        p, owned = points, True
    else:
        p, owned = _rows3(points, "points"), False
    field_norm = positive(field_norm, "field_norm")
    try:
        min_coverage = float(min_coverage)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"min_coverage = {min_coverage!r}: must be a number in [0, 1]") from None
    if not (0.0 <= min_coverage <= 1.0):
        raise InvalidParameterError(f"min_coverage = {min_coverage!r}: must be in [0, 1]")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise InvalidParameterError(f"max_iter = {max_iter!r}: must be an integer >= 1")
    d = _core.calib_magnetometer(
        p,
        field_norm,
        min_coverage,
        positive(max_rel_residual, "max_rel_residual"),
        positive(max_axis_ratio, "max_axis_ratio"),
        bool(refine),
        min(int(max_iter), 100_000),
        caller_owned=owned,
    )
    return MagCalibration(d)


def barometric_altitude(p: Any, p0: float, temperature: Optional[float] = None, h0: float = 0.0) -> Union[np.ndarray, float]:
    """Altitude (m) from pressure (THESIS eq 3.15 solved for h):
    ``h = h0 + (R T / (g M)) ln(p0 / p)``, T in kelvin; without a temperature the thesis'
    short form eq 3.16, ``h = h0 + 8453.669 ln(p0 / p)``. ``p`` and ``p0`` in any one unit."""
    arr = as_float_array(p, "p")
    shape = arr.shape
    p0 = positive(p0, "p0")
    t = None if temperature is None else positive(temperature, "temperature")
    try:
        h0 = float(h0)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"h0 = {h0!r}: must be a number") from None
    if not math.isfinite(h0):
        raise InvalidParameterError(f"h0 = {h0!r}: must be finite")
    out = _core.calib_barometric_altitude(arr.reshape(-1), p0, t, h0)
    return out.reshape(shape) if shape else float(out[0])


_KINDS = {c.kind: c for c in (AccelCalibration, GyroCalibration, MagCalibration)}


def from_dict(d: dict) -> Union[AccelCalibration, GyroCalibration, MagCalibration]:
    """Rebuilds a calibration result from ``to_dict()`` output."""
    if not isinstance(d, dict) or d.get("schema") != SCHEMA or d.get("kind") not in _KINDS:
        raise InvalidParameterError(f"not a quadid calibration document (schema {SCHEMA!r} with kind in {sorted(_KINDS)})")
    try:
        return _KINDS[d["kind"]](d)
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidParameterError(f"malformed {d['kind']} document ({type(exc).__name__}: {exc})") from None


def load(path: "os.PathLike[str] | str") -> Union[AccelCalibration, GyroCalibration, MagCalibration]:
    """Loads a calibration saved with ``save(path)``."""
    try:
        p = os.fspath(path)
    except TypeError:
        raise InvalidParameterError(f"path = {path!r}: must be a path") from None
    try:
        with open(p, encoding="utf-8") as f:
            text = f.read(64 << 20)
    except (OSError, ValueError) as exc:
        raise InvalidParameterError(f"path = {p!r}: cannot be read ({exc})") from None
    try:
        d = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise LogFormatError(f"{p}: not a quadid JSON file ({exc})") from None
    try:
        return from_dict(d)
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, InvalidParameterError):
            raise
        raise LogFormatError(f"{p}: malformed calibration document ({type(exc).__name__}: {exc})") from None
