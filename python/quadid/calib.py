"""Sensor calibration (THESIS ch. 3.2): static intervals, accelerometer and gyro error models,
magnetometer hard/soft-iron ellipsoid fit and barometric altitude.

Samples are arrays of shape ``(N, 3)`` (columns x, y, z) in the sensor frame, in any one unit
(raw counts are fine); results map raw samples to corrected ones with ``apply(raw)`` and are
saved as versioned JSON (``"schema": "quadid/1"``).

Models
------
- accelerometer (eq 3.1): ``a_f = T S (a - b)``, ``S = diag(scale)``,
  ``T = [[1,0,0],[Txy,1,0],[Txz,Tyz,1]]``, fitted by Levenberg-Marquardt to ``|a_f| = g`` over
  the static orientations (eq 3.3-3.5);
- gyro (eq 3.2): ``omega = K (raw - bias)``, ``K = T diag(scale)`` with unit-diagonal ``T``;
- magnetometer (eq 3.6-3.14): ``h = M (raw - b)`` with symmetric ``M`` so that
  ``|h| = field_norm``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from typing import Any, Optional, Sequence, Union

import numpy as np

from . import _core
from ._arrays import as_float_array, in_kernel_layout, positive
from .errors import InvalidParameterError, ShapeError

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
]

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
    """Atomic JSON write (temporary file in the same folder, then rename)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".quadid-", suffix=".json", dir=folder)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=2)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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

    def __len__(self) -> int:
        return int(self.start.size)

    @property
    def duration(self) -> np.ndarray:
        """Length of each interval in seconds."""
        return (self.stop - self.start) / self.fs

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
    init = None
    if init_time is not None:
        init = int(round(positive(init_time, "init_time") * fs))
    thr = None if threshold is None else positive(threshold, "threshold")
    gthr = None if gyro_threshold is None else positive(gyro_threshold, "gyro_threshold")
    w = max(2, int(round(window * fs)))
    ml = max(1, int(round(min_duration * fs)))
    d = _core.calib_static_intervals(a, g, w, thr, gthr, positive(factor, "factor"), init, ml)
    return StaticIntervals(d, fs)


class AccelCalibration(_Affine):
    """Accelerometer error model ``a_f = T S (a - b)`` (THESIS eq 3.1).

    Attributes: ``offset`` (b, raw units), ``scale`` (diagonal of S), ``misalignment`` (T, 3x3
    lower triangular, unit diagonal), ``params`` and ``param_names`` (bx..bz, sx..sz,
    txy, txz, tyz), ``std`` (dict name -> standard deviation from ``sigma^2 (J^T J)^-1``, or
    None without spare orientations), ``rmse_before``/``rmse_after`` (RMSE of ``|a| - g``,
    eq 3.5), ``residuals`` (per orientation), ``g``, ``model``, ``termination``.
    """

    kind = "accelerometer_calibration"

    def __init__(self, d: dict):
        self.model = str(d["model"])
        self.g = float(d["g"])
        self.offset = np.asarray(d["offset"], dtype=float)
        self.scale = np.asarray(d["scale"], dtype=float)
        self.misalignment = np.asarray(d["misalignment"], dtype=float).reshape(3, 3)
        self.params = np.asarray(d["params"], dtype=float)
        self.param_names = list(d["param_names"])
        std = d.get("std")
        self.std = None if std is None else {n: float(s) for n, s in zip(self.param_names, std)}
        self.rmse_before = float(d["rmse_before"])
        self.rmse_after = float(d["rmse_after"])
        self.residuals = np.asarray(d["residuals"], dtype=float)
        self.iterations = int(d.get("iterations", 0))
        self.termination = str(d.get("termination", ""))
        self.converged = bool(d.get("converged", True))

    @property
    def matrix(self) -> np.ndarray:
        """``T S`` (corrected = matrix @ (raw - offset))."""
        return self.misalignment @ np.diag(self.scale)

    def _matrix(self) -> np.ndarray:
        return self.matrix

    def to_dict(self) -> dict:
        return {
            "schema": SCHEMA,
            "kind": self.kind,
            "model": self.model,
            "g": self.g,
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
        lines = [
            f"accelerometer model {self.model}: RMSE |a|-g {self.rmse_before:.6g} -> {self.rmse_after:.6g} ({self.residuals.size} orientations, {self.termination})"
        ]
        for n, v in zip(self.param_names, self.params):
            s = "" if self.std is None else f" +- {self.std[n]:.3g}"
            lines.append(f"  {n:4s} = {v: .6g}{s}")
        return "\n".join(lines)


def accelerometer(
    means: Any, g: float = 1.0, model: str = "9", saturation: Optional[float] = None, max_iter: int = 200
) -> AccelCalibration:
    """Fits the accelerometer error model to static orientation means.

    ``means`` is an (M, 3) array of per-orientation mean accelerometer readings (raw units) or a
    :class:`StaticIntervals`; ``g`` is the reference norm in the output unit (1 for g, 9.80665 for
    m/s^2); ``model`` is ``"9"`` (offsets, scales, non-orthogonality) or ``"6"`` (offsets and
    scales). At least 9 (or 6) orientations are needed, 21+ are recommended (the thesis used 24).
    ``saturation`` (raw units) refuses orientations with a component at or beyond it.
    """
    if isinstance(means, StaticIntervals):
        means = means.mean
    m = _rows3(means, "means")
    if model not in ("9", "6"):
        raise InvalidParameterError(f"model = {model!r}: must be '9' or '6'")
    g = positive(g, "g")
    sat = None if saturation is None else positive(saturation, "saturation")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise InvalidParameterError(f"max_iter = {max_iter!r}: must be an integer >= 1")
    d = _core.calib_accelerometer(m, g, model, sat, int(max_iter))
    d["model"], d["g"] = model, g
    d["std"] = None if d["std"] is None else list(d["std"])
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
        self.spread = float(d.get("spread", float("nan")))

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
    return GyroCalibration(_core.calib_gyro(rots, ang, 1.0 / fs, b))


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
        int(max_iter),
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


def from_dict(d: dict):
    """Rebuilds a calibration result from ``to_dict()`` output."""
    if not isinstance(d, dict) or d.get("schema") != SCHEMA or d.get("kind") not in _KINDS:
        raise InvalidParameterError(f"not a quadid calibration document (schema {SCHEMA!r} with kind in {sorted(_KINDS)})")
    return _KINDS[d["kind"]](d)


def load(path: "os.PathLike[str] | str"):
    """Loads a calibration saved with ``save(path)``."""
    with open(os.fspath(path)) as f:
        return from_dict(json.load(f))
