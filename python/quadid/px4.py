"""PX4-specific definitions: the onboard IMU vibration metrics and ULog sensor extraction.

PX4 publishes ``vehicle_imu_status.accel_vibration_metric`` and ``gyro_vibration_metric`` from
its ``sensors/vehicle_imu`` module. Both are a first-order low-pass (an exponential moving
average with weight ``alpha = 0.01`` on the newest value) of the length of the difference
between two consecutive integrated IMU outputs, updated once per ``vehicle_imu`` publication
(``IMU_INTEG_RATE``, the rate at which ``sensor_combined`` is also published):

    m[n] = (1 - alpha) m[n-1] + alpha |v[n] - v[n-1]|          (alpha = 0.01)

What ``v`` is changed with PX4 pull request 17965 ("vibration metrics use acceleration and
angular velocity", merged 2021-07-22, first released in v1.13):

- PX4 <= 1.12 (``definition="delta"``): ``v`` is the integrated increment over one
  integration interval, delta velocity [m/s] for the accelerometer metric and delta angle
  [rad] for the gyro metric, so the metric's unit is m/s (rad) and it scales with the
  integration interval dt.
- PX4 >= 1.13 (``definition="rate"``): ``v`` is the mean acceleration [m/s^2] (angular rate
  [rad/s]) over the interval, i.e. delta / dt after calibration; the metric is in m/s^2
  (rad/s) and no longer depends on dt.

``sensor_combined.accelerometer_m_s2`` / ``gyro_rad`` are exactly those interval means (with
``accelerometer_integral_dt`` / ``gyro_integral_dt`` the intervals), so the metric of the
selected IMU can be recomputed from a log that has ``sensor_combined`` at its full rate
(:func:`vibration_metric`). The EMA has a time constant of 1 / alpha = 100 updates (0.5 s at
200 Hz); its value before the first logged sample is unknown, so the first few hundred
samples of a recomputation differ from the logged value.

How it relates to quadid's vibration strength (:func:`quadid.vibration.strength`, THESIS eq
3.33): both are means of a vector length over the three axes, but the thesis figure is the
length of the accelerometer's deviation from its window mean, ``sqrt(sum_i (a_i - mean a_i)^2)``,
which weighs all frequencies equally, whereas PX4 takes the length of the *first difference*
``|a[n] - a[n-1]|``, a high-pass whose power gain is ``4 sin^2(pi f / fs)``: 0 at DC, 2 at
fs/4 and 4 at Nyquist. Slow manoeuvres hardly show in the PX4 metric, vibration near the
Nyquist frequency counts double in amplitude. PX4's rate metric is quadid's
``strength(np.diff(acc), fs, remove_mean=False)`` smoothed by an EMA instead of a 5 s boxcar,
and for white noise of equal variance on the three axes it is about sqrt(2) times the thesis
figure (:func:`diff_power_from_psd` gives the mean square of the difference from a spectrum).

Frames (``CONVENTIONS.md``): PX4 logs body vectors in FRD (x forward, y right, z down; a
level vehicle reads about (0, 0, -9.81) m/s^2) and attitudes as FRD body to NED world.
quadid's convention is FLU body (x forward, y left, z up; +9.81 m/s^2 on z at rest) and world
x north, z up. The extractions convert: :func:`read_sensor_combined` returns ``(x, -y, -z)`` of
the logged accelerometer and gyro with ``frame="FLU"`` and ``source_frame="FRD"``, and
:func:`read_attitude` / :func:`attitude_to_flu` turn PX4's quaternion ``(w, x, y, z)`` into
``(w, x, -y, -z)`` (the same rotation by 180 deg about x applied to body and world), so roll is
unchanged and pitch and yaw change sign. :func:`read_topic` gives any topic exactly as logged
(no conversion). The vibration metrics are lengths of differences and do not depend on the frame.

pyulog is imported only inside the ``read_*`` functions.
"""

from __future__ import annotations

import os
from typing import Any, Dict, List, Optional, Union

import numpy as np

from ._arrays import as_float_array, nonneg_int, positive
from .errors import DataError, InvalidParameterError, LogFormatError, ShapeError, TimestampError, TooShortError

__all__ = [
    "VIBE_ALPHA",
    "FRD_TO_FLU",
    "metric_definition",
    "vibration_metric",
    "diff_power_from_psd",
    "value_at",
    "attitude_to_flu",
    "read_sensor_combined",
    "read_attitude",
    "read_topic",
    "read_imu_status",
]


def __dir__() -> List[str]:
    return sorted(__all__)


#: per-axis signs that turn an FRD body vector into FLU: (x, y, z) -> (x, -y, -z)
FRD_TO_FLU = (1.0, -1.0, -1.0)
_FRD_TO_FLU = np.array(FRD_TO_FLU)

#: weight of the newest sample in PX4's vibration-metric low-pass (VehicleIMU.cpp: 0.99 / 0.01)
VIBE_ALPHA = 0.01


def metric_definition(ver_sw_release: Any) -> str:
    """``"delta"`` for PX4 <= 1.12, ``"rate"`` for PX4 >= 1.13 (from ULog ``ver_sw_release``).

    ``ver_sw_release`` is the ULog info field ``0xAABBCCTT`` (major AA, minor BB). ``None`` or 0
    (a development build without a release tag) is refused: pass the definition explicitly.
    """
    if ver_sw_release is None or isinstance(ver_sw_release, bool):
        raise InvalidParameterError("ver_sw_release: unknown PX4 version; choose the definition explicitly")
    try:
        v = int(ver_sw_release)
    except (TypeError, ValueError, OverflowError):
        raise InvalidParameterError(f"ver_sw_release = {ver_sw_release!r}: expected the integer ULog field") from None
    major, minor = (v >> 24) & 0xFF, (v >> 16) & 0xFF
    if v <= 0 or major == 0:
        raise InvalidParameterError(f"ver_sw_release = {ver_sw_release!r}: no PX4 version in it")
    return "rate" if (major, minor) >= (1, 13) else "delta"


def vibration_metric(x: Any, dt: Any = None, alpha: float = VIBE_ALPHA, init: Optional[float] = None) -> np.ndarray:
    """PX4's vibration metric recomputed from interval means ``x`` (N, 3).

    ``m[n] = (1 - alpha) m[n-1] + alpha |v[n] - v[n-1]|`` for n = 1..N-1, with ``v = x`` (the
    PX4 >= 1.13 "rate" definition, x in m/s^2 or rad/s) or, when ``dt`` (seconds, scalar or
    (N,)) is given, ``v = x * dt`` (the PX4 <= 1.12 "delta" definition: delta velocity [m/s] or
    delta angle [rad]). Returns the (N-1,) metric after each sample 1..N-1. The state before the
    first difference is ``init`` (default: the first difference itself, so a stationary record
    starts in steady state).
    """
    a = as_float_array(x, "x", ndim=2)
    if a.shape[0] < 2:
        raise TooShortError(f"x: needs at least 2 samples, got {a.shape[0]}")
    alpha = positive(alpha, "alpha")
    if alpha > 1.0:
        raise InvalidParameterError(f"alpha = {alpha!r}: must be in (0, 1]")
    if dt is not None:
        d = as_float_array(dt, "dt")
        if d.ndim == 0:
            d = np.full(a.shape[0], float(d))
        if d.ndim != 1 or d.shape[0] != a.shape[0]:
            raise ShapeError(f"dt: expected a scalar or {a.shape[0]} values, got shape {d.shape}")
        if np.any(d <= 0):
            raise InvalidParameterError("dt: integration intervals must be > 0")
        with np.errstate(over="ignore"):
            a = a * d[:, None]  # delta velocity [m/s] = a [m/s^2] dt [s] (delta angle likewise)
        if not np.all(np.isfinite(a)):
            raise DataError("x * dt overflows float64: check the units of x and dt")
    # |v[n] - v[n-1]|: Euclidean length over the axes, scaled by the largest component so that
    # magnitudes near 1e300 do not overflow the squares
    with np.errstate(over="ignore", invalid="ignore"):
        diff = np.diff(a, axis=0)
    if not np.all(np.isfinite(diff)):
        raise DataError("x: consecutive differences overflow float64 (values near 1e308)")
    mx = np.max(np.abs(diff), axis=1)
    sc = np.where(mx > 0, mx, 1.0)
    step = mx * np.sqrt(np.sum((diff / sc[:, None]) ** 2, axis=1))
    if not np.all(np.isfinite(step)):
        raise DataError("x: difference lengths overflow float64 (values near 1e308)")
    if init is None:
        m0 = float(step[0])
    else:
        try:
            m0 = float(init)
        except (TypeError, ValueError):
            raise InvalidParameterError(f"init = {init!r}: must be a finite number >= 0") from None
        if not (np.isfinite(m0) and m0 >= 0):
            raise InvalidParameterError(f"init = {init!r}: must be a finite number >= 0")
    from scipy.signal import lfilter

    # EMA m[n] = (1 - alpha) m[n-1] + alpha s[n] as the IIR filter alpha / (1 - (1 - alpha) z^-1)
    out, _ = lfilter([alpha], [1.0, -(1.0 - alpha)], step, zi=[(1.0 - alpha) * m0])
    return out


def diff_power_from_psd(f: Any, pxx: Any, fs: float) -> float:
    """Mean square of the first difference ``x[n] - x[n-1]`` predicted from a density PSD.

    ``E[(x[n] - x[n-1])^2] = int P(f) |1 - exp(-j 2 pi f / fs)|^2 df = sum_k P_k 4 sin^2(pi f_k / fs) df``
    (one-sided PSD in units^2/Hz, as from :func:`quadid.vibration.welch`); ``pxx`` may have
    leading channel axes, which are summed (the squared length over the axes).
    """
    fa = as_float_array(f, "f", ndim=1, min_len=2)
    pa = as_float_array(pxx, "pxx")
    fs = positive(fs, "fs")
    if pa.ndim == 0 or pa.shape[-1] != fa.shape[0]:
        raise ShapeError(f"pxx: last axis must have {fa.shape[0]} values (the length of f), got {pa.shape}")
    with np.errstate(over="ignore", invalid="ignore"):
        df = float(fa[1] - fa[0])
    if not (np.isfinite(df) and df > 0):
        raise InvalidParameterError(f"f: expected evenly spaced increasing frequencies [Hz], got f[1] - f[0] = {df!r}")
    if np.any(pa < 0):
        raise InvalidParameterError("pxx: a power spectral density is >= 0")
    gain = 4.0 * np.sin(np.pi * fa / fs) ** 2
    with np.errstate(over="ignore", invalid="ignore"):
        out = float(np.sum(pa * gain) * df)
    if not np.isfinite(out):
        raise DataError("pxx: the integrated power overflows float64; scale the spectrum")
    return out


def value_at(t_samples: Any, values: Any, t_query: Any) -> np.ndarray:
    """``values`` at the last sample time ``<= t_query`` (NaN before the first sample);
    ``t_samples`` must be non-decreasing."""
    ts = as_float_array(t_samples, "t_samples", ndim=1)
    if ts.size > 1 and np.any(np.diff(ts) < 0):
        k = int(np.flatnonzero(np.diff(ts) < 0)[0]) + 1
        raise TimestampError(f"t_samples: must be non-decreasing; t_samples[{k}] < t_samples[{k - 1}]")
    vs = as_float_array(values, "values", ndim=1)
    tq = as_float_array(t_query, "t_query", ndim=1)
    if ts.shape != vs.shape:
        raise ShapeError(f"values: expected {ts.shape[0]} values (the length of t_samples), got {vs.shape[0]}")
    idx = np.searchsorted(ts, tq, side="right") - 1
    out = np.full(tq.shape, np.nan)
    ok = idx >= 0
    out[ok] = vs[idx[ok]]
    return out


def _ulog(path: Any, topics: List[str]):
    try:
        from pyulog import ULog
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("reading ULog files needs pyulog (pip install pyulog)") from exc
    try:
        return ULog(str(path), topics)
    except Exception as exc:
        raise LogFormatError(f"{path}: not a readable ULog file ({exc})") from None


def attitude_to_flu(q: Any) -> np.ndarray:
    """PX4 attitude quaternions (N, 4) or (4,) ``(w, x, y, z)``, FRD body to NED world, as
    quadid's FLU body to world-z-up quaternions: ``(w, x, -y, -z)`` (a new array). ZYX Euler
    angles of the result: the same roll, the negated pitch and yaw."""
    a = as_float_array(q, "q")
    if not ((a.ndim == 1 and a.shape == (4,)) or (a.ndim == 2 and a.shape[1] == 4)):
        raise ShapeError(f"q: expected shape (N, 4) or (4,) quaternions (w, x, y, z), got {a.shape}")
    return a * np.array([1.0, 1.0, -1.0, -1.0])


def read_sensor_combined(path: Union[str, "os.PathLike[str]"]) -> Dict[str, Any]:
    """``sensor_combined`` of a ULog as float64 arrays, body vectors in quadid's FLU frame.

    Keys: ``t`` [s], ``acc`` (N, 3) [m/s^2] and ``gyro`` (N, 3) [rad/s] converted from PX4's
    FRD to FLU (``(x, -y, -z)`` of the logged values: a level vehicle at rest reads about
    +9.81 m/s^2 on z), ``frame`` (``"FLU"``), ``source_frame`` (``"FRD"``), ``acc_dt``,
    ``gyro_dt`` (integration intervals [s]), ``fs`` (1 / median sample interval [Hz]),
    ``ver_sw_release`` and ``definition`` (see :func:`metric_definition`; ``None`` when the
    version is unknown). The logged values are :func:`read_topic` ``(path, "sensor_combined")``.
    """
    u = _ulog(path, ["sensor_combined"])
    ds = [d for d in u.data_list if d.name == "sensor_combined"]
    if not ds:
        raise LogFormatError(f"{path}: no sensor_combined topic")
    d = ds[0].data
    t = d["timestamp"].astype(np.float64) * 1e-6
    if len(t) < 3:
        raise TooShortError(f"{path}: sensor_combined has {len(t)} samples")
    acc = np.column_stack([d[f"accelerometer_m_s2[{i}]"] for i in range(3)]).astype(np.float64) * _FRD_TO_FLU
    gyro = np.column_stack([d[f"gyro_rad[{i}]"] for i in range(3)]).astype(np.float64) * _FRD_TO_FLU

    def interval(name: str) -> np.ndarray:
        v = d[name].astype(np.float64)
        # old logs store float seconds, newer ones uint32 microseconds
        return v if d[name].dtype.kind == "f" else v * 1e-6

    ver = u.msg_info_dict.get("ver_sw_release")
    try:
        definition: Optional[str] = metric_definition(ver)
    except InvalidParameterError:
        definition = None
    return {
        "t": t,
        "acc": acc,
        "gyro": gyro,
        "frame": "FLU",
        "source_frame": "FRD",
        "acc_dt": interval("accelerometer_integral_dt"),
        "gyro_dt": interval("gyro_integral_dt"),
        "fs": float(1.0 / np.median(np.diff(t))),
        "ver_sw_release": ver,
        "definition": definition,
    }


def read_attitude(path: Union[str, "os.PathLike[str]"]) -> Dict[str, Any]:
    """PX4's own attitude estimate (``vehicle_attitude``) in quadid's convention.

    Keys: ``t`` [s], ``q`` (N, 4) FLU body to world-z-up quaternions (:func:`attitude_to_flu` of
    the logged FRD-to-NED ``q``), ``euler`` (N, 3) ZYX roll, pitch, yaw [rad] of ``q`` (roll as
    PX4's, pitch and yaw negated), ``frame`` (``"FLU"``), ``source_frame`` (``"FRD"``).
    """
    from .filters import quaternion_to_euler

    u = _ulog(path, ["vehicle_attitude"])
    ds = [d for d in u.data_list if d.name == "vehicle_attitude"]
    if not ds:
        raise LogFormatError(f"{path}: no vehicle_attitude topic")
    d = ds[0].data
    t = d["timestamp"].astype(np.float64) * 1e-6
    if len(t) < 1:
        raise TooShortError(f"{path}: vehicle_attitude has no samples")
    q = attitude_to_flu(np.column_stack([d[f"q[{i}]"] for i in range(4)]).astype(np.float64))
    return {"t": t, "q": q, "euler": quaternion_to_euler(q), "frame": "FLU", "source_frame": "FRD"}


def read_topic(path: Union[str, "os.PathLike[str]"], topic: str, instance: int = 0) -> Dict[str, np.ndarray]:
    """Every field of one instance of a ULog topic exactly as logged (the logged dtypes, the
    logged frame and units: PX4 body vectors are FRD; ``timestamp`` in microseconds)."""
    if not isinstance(topic, str) or not topic:
        raise InvalidParameterError(f"topic = {topic!r}: expected a ULog topic name such as 'sensor_combined'")
    inst = nonneg_int(instance, "instance")
    u = _ulog(path, [topic])
    ds = [d for d in u.data_list if d.name == topic and int(d.multi_id) == inst]
    if not ds:
        have = sorted({int(d.multi_id) for d in u.data_list if d.name == topic})
        raise LogFormatError(f"{path}: no instance {inst} of topic {topic!r} (instances: {have})")
    return {k: np.array(v, copy=True) for k, v in ds[0].data.items()}


def read_imu_status(path: Union[str, "os.PathLike[str]"]) -> List[Dict[str, Any]]:
    """Every ``vehicle_imu_status`` instance that carries the vibration metrics.

    One dict per instance: ``instance``, ``t`` [s], ``accel_device_id``, ``accel_vibration_metric``,
    ``gyro_vibration_metric`` (float64 arrays). Empty when the log has none.
    """
    u = _ulog(path, ["vehicle_imu_status"])
    out = []
    for d in u.data_list:
        if d.name != "vehicle_imu_status" or "accel_vibration_metric" not in d.data:
            continue
        out.append(
            {
                "instance": int(d.multi_id),
                "t": d.data["timestamp"].astype(np.float64) * 1e-6,
                "accel_device_id": int(d.data["accel_device_id"][0]),
                "accel_vibration_metric": d.data["accel_vibration_metric"].astype(np.float64),
                "gyro_vibration_metric": d.data["gyro_vibration_metric"].astype(np.float64),
            }
        )
    return sorted(out, key=lambda s: s["instance"])
