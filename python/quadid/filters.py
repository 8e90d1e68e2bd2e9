"""Attitude estimation and filtering (THESIS ch. 3.3, 5.6).

Conventions (``CONVENTIONS.md``)
--------------------------------
- Body frame FLU: x forward, y left, z up; world frame x magnetic north, y west, z up. A level
  vehicle at rest reads ``a = (0, 0, +g)`` (specific force, +9.81 m/s^2 on z), in general
  ``a = R(q)^T (0, 0, g) = g (-sin pitch, cos pitch sin roll, cos pitch cos roll)`` at rest:
  positive roll is right wing down, positive pitch is nose down, positive yaw turns the nose
  from north to west.
- Quaternions ``(w, x, y, z)``, unit norm, Hamilton product, rotating body-frame vectors into
  the world frame: ``v_world = R(q) v_body``; kinematics ``q' = q (x) (0, omega) / 2``. Euler
  angles ZYX (yaw about z, then pitch about y, then roll about x), rad.
- Gyro in rad/s (body frame, positive counter-clockwise about each axis); angles in rad;
  accelerometer and magnetometer in any consistent unit (they are normalised).
- ``frame="FRD"`` takes forward-right-down data (PX4, ArduPilot, aerospace NED convention:
  ``a = (0, 0, -g)`` when level) and converts it on entry, ``(x, y, z) -> (x, -y, -z)`` for the
  gyro, accelerometer and magnetometer (a rotation by 180 deg about x). Results are always in
  the FLU convention; ``q0`` too. FRD roll equals FLU roll, FRD pitch and yaw are the negated FLU
  pitch and yaw.
- Frame check: the accelerometer-based functions look at the first 256 samples, keep the
  quasi-static ones (gyro norm below 0.5 rad/s, accelerometer norm within 15% of the median
  norm of that window) and raise :class:`~quadid.errors.FrameError` when the mean of their unit
  specific-force vectors points along body -z (z component below -0.9), i.e. gravity reads
  about -g on z: data in the other (FRD) convention. The message names the fix
  (``frame="FRD"``); ``check_frame=False`` skips the check (a vehicle that starts upside down).
  Streaming objects check their first sample the same way.
- Time: either a nominal interval ``ts`` [s] or per-sample time stamps ``t`` [s] (finite,
  strictly increasing, one per sample); with ``t`` each step integrates over its own interval
  ``t[k] - t[k-1]`` (in Rust), and a :class:`~quadid.errors.TimeGapWarning` reports intervals
  above 3 times the median interval (count, largest and where). With ``q0`` the first sample
  is one interval (``ts``, or the median interval of ``t``) after ``q0``. Streaming ``step``
  takes an optional ``dt`` [s] (the interval since the previous sample; default ``ts``).
- Without ``q0`` the attitude filters start from the first accelerometer (and magnetometer)
  sample (yaw 0 without a magnetometer; with one, the horizontal field defines world +x).

Every filter has a streaming object (``step``) and an array function whose loop runs in Rust;
both run the same core code and give identical numbers.
"""

from __future__ import annotations

import warnings
from typing import Any, List, Optional, Tuple, Union

import numpy as np

from . import _core
from ._arrays import as_float_array, nonneg_int, positive
from .errors import (
    CalibrationError,
    FrameError,
    InvalidParameterError,
    ShapeError,
    TimeGapWarning,
    TimestampError,
    TooShortError,
    UnstableSimulationError,
)

__all__ = [
    "THESIS_BETA",
    "FRAMES",
    "GAP_FACTOR",
    "acc_angles",
    "complementary",
    "Complementary",
    "propose_cutoffs",
    "CutoffProposal",
    "KalmanFilter",
    "ekf",
    "EKF",
    "mahony",
    "Mahony",
    "madgwick",
    "Madgwick",
    "quaternion_to_euler",
    "to_flu",
]


def __dir__() -> List[str]:
    return sorted(__all__)


#: The complementary-filter weight flown in the thesis (eq 5.2).
THESIS_BETA = 0.973

#: Body-frame conventions the filters accept: quadid's forward-left-up (default) and
#: forward-right-down (converted on entry).
FRAMES = ("FLU", "FRD")

#: Sample intervals above ``GAP_FACTOR`` times the median interval are reported as gaps.
GAP_FACTOR = 3.0

_FRD_TO_FLU = np.array([1.0, -1.0, -1.0])
_STILL_WINDOW = 256  # samples examined by the frame check
_STILL_GYRO = 0.5  # rad/s: a quasi-static sample turns slower than this
_STILL_NORM = 0.15  # relative deviation of |a| from the window median on a quasi-static sample
_DOWN = 0.9  # mean unit specific force z below -_DOWN: gravity reads along body -z


def _rows3(x: Any, name: str, finite: bool = True) -> np.ndarray:
    a = as_float_array(x, name, ndim=2, min_len=1, finite=finite)
    if a.shape[1] != 3:
        raise ShapeError(f"{name}: expected shape (N, 3), got {a.shape}")
    return a


def _sample3(x: Any, name: str) -> list:
    a = as_float_array(x, name, ndim=1)
    if a.shape != (3,):
        raise ShapeError(f"{name}: expected shape (3,), got {a.shape}")
    return a.tolist()


def _same_len(n: int, **arrays: Optional[np.ndarray]) -> None:
    for name, a in arrays.items():
        if a is not None and a.shape[0] != n:
            raise ShapeError(f"{name} has {a.shape[0]} samples, expected {n}")


def _cutoff(v: Any, name: str) -> Optional[float]:
    return None if v is None else positive(v, name)


def _frame(frame: Any) -> str:
    if not isinstance(frame, str) or frame.upper() not in FRAMES:
        raise InvalidParameterError(
            f"frame = {frame!r}: must be 'FLU' (forward-left-up, quadid's convention) or 'FRD' (forward-right-down, PX4)"
        )
    return frame.upper()


def to_flu(x: Any, frame: str = "FRD", name: str = "x") -> np.ndarray:
    """Body-frame vectors (N, 3) or (3,) in ``frame`` as FLU vectors (a new array): FRD data
    becomes ``(x, -y, -z)`` (gyro, accelerometer, magnetometer alike), FLU data is copied."""
    f = _frame(frame)
    a = as_float_array(x, name)
    if a.ndim not in (1, 2) or a.shape[-1] != 3:
        raise ShapeError(f"{name}: expected shape (N, 3) or (3,), got {a.shape}")
    return a * _FRD_TO_FLU if f == "FRD" else a


def _unit_rows(a: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Unit vectors and norms of finite rows, by scaling with the largest component (no
    overflow for 1e300 or underflow for 1e-300); zero rows give zero vectors and norm 0."""
    m = np.max(np.abs(a), axis=1)
    safe = np.where(m > 0, m, 1.0)
    u = a / safe[:, None]
    n = np.sqrt(np.sum(u * u, axis=1))
    n = np.where(n > 0, n, 1.0)
    return u / n[:, None], np.where(m > 0, m * n, 0.0)


def _check_gravity(acc: np.ndarray, gyro: Optional[np.ndarray], check: bool, name: str = "acc") -> None:
    """Refuses accelerometer data whose quasi-static start reads gravity along body -z."""
    if not check:
        return
    k = min(acc.shape[0], _STILL_WINDOW)
    a = acc[:k]
    if not np.all(np.isfinite(a)):
        return  # the kernels report non-finite input by channel and index
    u, nrm = _unit_rows(a)
    med = float(np.median(nrm))
    if not med > 0:
        return
    still = np.abs(nrm - med) <= _STILL_NORM * med
    if gyro is not None:
        g = gyro[:k]
        if not np.all(np.isfinite(g)):
            return
        gu, gn = _unit_rows(g)
        still &= gn < _STILL_GYRO
    n_still = int(still.sum())
    if n_still < min(4, k):
        return
    mean = u[still].mean(axis=0)
    if mean[2] < -_DOWN:
        err = FrameError(
            f"{name}: gravity reads along body -z on the first {n_still} quasi-static samples (mean unit specific force "
            f"({mean[0]:.3f}, {mean[1]:.3f}, {mean[2]:.3f})): this is forward-right-down (FRD, e.g. PX4) data, while quadid's "
            f'body frame is forward-left-up (FLU, +g on z at rest). Fix: pass frame="FRD" (converts x, -y, -z), or negate '
            "the y and z columns of the gyro, accelerometer and magnetometer; check_frame=False skips this check "
            "(a vehicle that starts upside down)"
        )
        err.expected, err.detected, err.fix = "FLU", "FRD", 'frame="FRD"'
        raise err


def _times(t: Any, ts: Any, n: int) -> Tuple[float, Optional[np.ndarray]]:
    """Nominal interval [s] and per-sample intervals (N,) [s]; ``dt[0]`` (from ``q0`` to sample 0,
    used only with ``q0``) is the median interval."""
    if t is None:
        if ts is None:
            raise InvalidParameterError("ts: give the sample interval ts [s] or per-sample time stamps t [s]")
        return positive(ts, "ts"), None
    if ts is not None:
        raise InvalidParameterError("give ts (a fixed interval) or t (time stamps), not both")
    tt = as_float_array(t, "t", ndim=1)
    if tt.shape[0] != n:
        raise ShapeError(f"t: expected shape ({n},) (one time stamp [s] per sample), got {tt.shape}")
    if n < 2:
        raise TooShortError(f"t: {n} time stamp(s) define no sample interval; give ts for a single sample")
    with np.errstate(over="ignore", invalid="ignore"):
        d = np.diff(tt)
    bad = np.flatnonzero(~(d > 0))
    if bad.size:
        k = int(bad[0]) + 1
        raise TimestampError(
            f"t: time stamps must be strictly increasing; t[{k}] = {tt[k]!r} <= t[{k - 1}] = {tt[k - 1]!r} "
            f"({bad.size} non-increasing step(s))"
        )
    if not np.all(np.isfinite(d)):
        k = int(np.flatnonzero(~np.isfinite(d))[0]) + 1
        raise TimestampError(f"t: the interval t[{k}] - t[{k - 1}] overflows float64")
    nominal = float(np.median(d))
    thr = GAP_FACTOR * nominal
    # 1e-9 relative: an interval of exactly 3 periods stays one whatever the rounding of t.
    gaps = np.flatnonzero(d > thr * (1.0 + 1e-9))
    if gaps.size:
        big = int(gaps[np.argmax(d[gaps])])
        w = TimeGapWarning(
            f"t: {gaps.size} gap(s) longer than {GAP_FACTOR:g} x the median interval {nominal * 1e3:.4g} ms "
            f"(threshold {thr * 1e3:.4g} ms); the largest is {d[big] * 1e3:.4g} ms after t = {tt[big]:.6g} s. "
            "Each step integrates over its true interval."
        )
        w.count, w.largest, w.threshold = int(gaps.size), float(d[big]), float(thr)
        warnings.warn(w, stacklevel=3)
    return nominal, np.concatenate([[nominal], d])


def _beta(ts: float, beta: Any, tau: Any) -> float:
    if beta is not None and tau is not None:
        raise InvalidParameterError("give beta or tau, not both")
    if tau is not None:
        tau = positive(tau, "tau")
        return tau / (ts + tau)  # eq 5.2
    if beta is None:
        return THESIS_BETA
    try:
        b = float(beta)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"beta = {beta!r}: must be a number in [0, 1]") from None
    if not (0.0 <= b <= 1.0):
        raise InvalidParameterError(f"beta = {beta!r}: must be in [0, 1]")
    return b


def _q0(q0: Any) -> Optional[np.ndarray]:
    if q0 is None:
        return None
    q = as_float_array(q0, "q0")
    if q.shape != (4,):
        raise ShapeError(f"q0: expected shape (4,) (w, x, y, z), got {q.shape}")
    n = float(np.sqrt(q @ q)) if np.max(np.abs(q)) < 1e150 else np.inf
    if not abs(n - 1.0) <= 1e-6:
        raise InvalidParameterError(f"q0 = {q.tolist()}: must be a unit quaternion (w, x, y, z), its norm is {n:.9g}")
    return q


def _scaled(a: np.ndarray) -> np.ndarray:
    """Accelerometer rows scaled by their largest component when magnitudes would overflow or
    underflow the squares (the angles do not depend on the scale)."""
    with np.errstate(over="ignore"):
        big = a.size and (float(np.max(a)) > 1e150 or float(np.min(a)) < -1e150)
    tiny = a.size and np.any((a != 0) & (np.abs(a) < 1e-150))
    if big or tiny:
        m = np.max(np.abs(a), axis=1)
        return a / np.where(m > 0, m, 1.0)[:, None]
    return a


def _zero_rows(a: np.ndarray, name: str) -> None:
    z = np.flatnonzero(~np.any(a != 0, axis=1))
    if z.size:
        raise CalibrationError(f"{name}: sample {int(z[0])}: accelerometer sample with zero norm: roll/pitch undefined")


def acc_angles(acc: Any, frame: str = "FLU", check_frame: bool = True) -> np.ndarray:
    """Accelerometer roll and pitch as flown (rad), (N, 2):
    ``roll = atan(ay / sqrt(ax^2 + az^2))``, ``pitch = atan(-ax / sqrt(ay^2 + az^2))`` (FLU; see
    the module notes for ``frame`` and ``check_frame``). A zero sample raises
    :class:`~quadid.errors.CalibrationError` naming its index, as :func:`complementary` does."""
    f = _frame(frame)
    a = _rows3(acc, "acc")
    if f == "FRD":
        a = a * _FRD_TO_FLU
    _zero_rows(a, "acc")
    _check_gravity(a, None, bool(check_frame))
    a = _scaled(a)
    roll = np.arctan2(a[:, 1], np.sqrt(a[:, 0] ** 2 + a[:, 2] ** 2))
    pitch = np.arctan2(-a[:, 0], np.sqrt(a[:, 1] ** 2 + a[:, 2] ** 2))
    return np.column_stack([roll, pitch])


def complementary(
    gyro: Any,
    acc: Any,
    ts: Optional[float] = None,
    beta: Optional[float] = None,
    tau: Optional[float] = None,
    acc_cutoff: Optional[float] = None,
    gyro_cutoff: Optional[float] = None,
    gyro_highpass: Optional[float] = None,
    *,
    t: Any = None,
    frame: str = "FLU",
    check_frame: bool = True,
) -> np.ndarray:
    """Complementary filter as flown (THESIS eq 5.2); returns (N, 2) roll and pitch in rad.

    The state starts at the accelerometer angles of sample 0; for k >= 1
    ``angle_k = beta (angle_(k-1) + gyro_k dt_k) + (1 - beta) acc_angle_k``, roll from gyro x,
    pitch from gyro y (small-angle, as flown), ``dt_k = ts`` or, with time stamps ``t`` [s],
    ``t[k] - t[k-1]``. ``beta = tau / (dt + tau)`` when ``tau`` (s) is given (per step with
    ``t``); default ``beta`` = 0.973 (the thesis' flown value, the same on every step). Optional
    first-order pre-filters by cut-off frequency (Hz): low-pass on the accelerometer
    (``acc_cutoff``, flown 5 Hz) and on the gyro (``gyro_cutoff``, flown 45 Hz), high-pass on
    the gyro (``gyro_highpass``). The low-pass starts at the first sample, the high-pass from
    rest. ``frame`` / ``check_frame``: see the module notes (FLU body frame, FRD converted).
    """
    f = _frame(frame)
    # The finiteness scan is left to the Rust kernel, which folds it into its single pass and
    # raises NonFiniteError with the same channel, flat index and count as as_float_array.
    g = _rows3(gyro, "gyro", finite=False)
    a = _rows3(acc, "acc", finite=False)
    _same_len(a.shape[0], gyro=g)
    ts, dt = _times(t, ts, a.shape[0])
    b = _beta(ts, beta, tau)
    if f == "FRD":
        g, a = g * _FRD_TO_FLU, a * _FRD_TO_FLU
    _check_gravity(a, g, bool(check_frame))
    if np.isfinite(a).all():
        a = _scaled(a)
    return _core.filters_complementary(
        g,
        a,
        ts,
        b,
        _cutoff(acc_cutoff, "acc_cutoff"),
        _cutoff(gyro_cutoff, "gyro_cutoff"),
        _cutoff(gyro_highpass, "gyro_highpass"),
        dt,
        None if (tau is None or dt is None) else positive(tau, "tau"),
    )


class Complementary:
    """Streaming form of :func:`complementary`: ``step(gyro, acc, dt=None)`` -> ``[roll, pitch]``
    (rad); ``dt`` [s] is the interval since the previous sample (default ``ts``; with ``tau``
    the weight is ``tau / (dt + tau)``)."""

    def __init__(
        self,
        ts: float,
        beta: Optional[float] = None,
        tau: Optional[float] = None,
        acc_cutoff: Optional[float] = None,
        gyro_cutoff: Optional[float] = None,
        gyro_highpass: Optional[float] = None,
        *,
        frame: str = "FLU",
        check_frame: bool = True,
    ) -> None:
        self.ts = positive(ts, "ts")
        self.beta = _beta(self.ts, beta, tau)
        self.frame = _frame(frame)
        self._check = bool(check_frame)
        self._f = _core._Complementary(
            self.ts,
            self.beta,
            _cutoff(acc_cutoff, "acc_cutoff"),
            _cutoff(gyro_cutoff, "gyro_cutoff"),
            _cutoff(gyro_highpass, "gyro_highpass"),
            None if tau is None else positive(tau, "tau"),
        )

    def step(self, gyro: Any, acc: Any, dt: Optional[float] = None) -> np.ndarray:
        g, a = _stream_sample(self, gyro, acc)
        return np.array(self._f.step(g, a, None if dt is None else positive(dt, "dt")))


def _stream_sample(obj: Any, gyro: Any, acc: Any) -> Tuple[list, list]:
    """One streaming sample in FLU (scaled against overflow), frame-checked on the first
    usable (finite, non-zero) accelerometer sample."""
    g = np.array(_sample3(gyro, "gyro"))
    a = np.array(_sample3(acc, "acc"))
    if obj.frame == "FRD":
        g, a = g * _FRD_TO_FLU, a * _FRD_TO_FLU
    if np.all(np.isfinite(a)) and np.any(a != 0):
        if obj._check:
            _check_gravity(a[None, :], g[None, :] if np.all(np.isfinite(g)) else None, True)
            obj._check = False
        a = _scaled(a[None, :])[0]
    return g.tolist(), a.tolist()


class CutoffProposal:
    """Result of :func:`propose_cutoffs`: ``f_max`` (Hz, the band holding ``energy`` of the
    power), ``cutoff`` (= ``factor * f_max``), ``fs``, ``satisfied`` (``cutoff < fs / 2``),
    ``freqs`` and ``psd`` (Welch)."""

    def __init__(
        self, f_max: float, cutoff: float, fs: float, factor: float, energy: float, freqs: np.ndarray, psd: np.ndarray
    ) -> None:
        self.f_max, self.cutoff, self.fs, self.factor, self.energy = f_max, cutoff, fs, factor, energy
        self.freqs, self.psd = freqs, psd
        self.satisfied = bool(cutoff < fs / 2.0)

    def plot(self, ax: Any = None) -> Any:
        """The PSD with f_max and the cut-off marked (see :func:`quadid.plot.cutoff`); returns the axes."""
        from . import plot

        return plot.cutoff(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> dict:
        return {
            "schema": "quadid/1",
            "kind": "cutoff_proposal",
            "f_max": self.f_max,
            "cutoff": self.cutoff,
            "fs": self.fs,
            "factor": self.factor,
            "energy": self.energy,
            "satisfied": self.satisfied,
        }

    def summary(self) -> str:
        ok = "satisfied" if self.satisfied else "NOT satisfied: sample faster or accept a lower cut-off"
        return f"f_max {self.f_max:.3g} Hz -> cut-off {self.cutoff:.3g} Hz (factor {self.factor:g}); fs {self.fs:g} Hz: rule f_s > 2 f_cut {ok}"

    def __repr__(self) -> str:
        return f"<CutoffProposal {self.summary()}>"


def propose_cutoffs(
    x: Any, fs: float, energy: float = 0.99, factor: float = 5.0, nperseg: Optional[int] = None
) -> CutoffProposal:
    """Proposes a filter cut-off from the PSD of a signal by the bandwidth rule of THESIS §3:
    ``f_cutoff > 5 f_max`` and the sampling rate above the cut-off (here: above twice it, the
    Nyquist condition). ``f_max`` is the frequency below which ``energy`` of the power of the
    mean-removed signal lies (Welch PSD, scipy defaults with ``nperseg``). ``x`` is (N,) or
    (N, channels); channels take the largest ``f_max``."""
    from scipy import signal

    fs = positive(fs, "fs")
    factor = positive(factor, "factor")
    try:
        energy = float(energy)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"energy = {energy!r}: must be in (0, 1)") from None
    if not (0.0 < energy < 1.0):
        raise InvalidParameterError(f"energy = {energy!r}: must be in (0, 1)")
    a = as_float_array(x, "x", min_len=8)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ShapeError(f"x: expected (N,) or (N, channels), got {a.shape}")
    if np.max(np.abs(a)) > 1e150:
        raise InvalidParameterError("x: magnitudes above 1e150 overflow the power spectrum; rescale the signal")
    n = a.shape[0]
    seg = min(n, 256) if nperseg is None else nonneg_int(nperseg, "nperseg")
    if seg < 8 or seg > n:
        raise InvalidParameterError(f"nperseg = {nperseg!r}: must be in [8, {n}]")
    f, p = signal.welch(a - a.mean(axis=0), fs=fs, nperseg=seg, axis=0)
    fmax = 0.0
    for c in range(p.shape[1]):
        cum = np.cumsum(p[1:, c])
        if cum[-1] <= 0:
            continue
        idx = int(np.searchsorted(cum / cum[-1], energy))
        fmax = max(fmax, float(f[1:][min(idx, cum.size - 1)]))
    if fmax == 0.0:
        raise InvalidParameterError("x has no power above DC: no bandwidth to derive a cut-off from")
    return CutoffProposal(fmax, factor * fmax, fs, factor, energy, f, p)


def _matrix(x: Any, name: str, shape: Tuple[int, int], what: str) -> np.ndarray:
    m = as_float_array(x, name)
    if m.ndim == 0 and shape == (1, 1):
        m = m.reshape(1, 1)
    elif m.ndim == 1 and m.size == shape[0] * shape[1] and 1 in shape:
        m = m.reshape(shape)
    if m.shape != shape:
        raise ShapeError(f"{name}: expected shape {shape} ({what}), got {m.shape}")
    return m


class KalmanFilter:
    """Linear Kalman filter (THESIS eq 3.17-3.19) with user matrices.

    Model ``x_k = A x_(k-1) + B u_k + w``, ``y_k = C x_k + v``, ``cov(w) = Q``, ``cov(v) = R``.
    ``step(y, u=None)`` predicts (``x- = A x + B u``, ``P- = A P A^T + Q``), computes
    ``K = P- C^T (C P- C^T + R)^-1`` and updates (``x = x- + K (y - C x-)``,
    ``P = (I - K C) P-``), returning the updated state. ``filter(Y, U=None)`` runs the same
    recursion over (N, p) outputs in Rust and returns (N, n) states. ``B`` may be None (no input).
    Shapes: ``A`` (n, n), ``B`` (n, m), ``C`` (p, n), ``Q`` (n, n), ``R`` (p, p), ``x0`` (n,),
    ``P0`` (n, n); a wrong one raises :class:`~quadid.errors.ShapeError` naming it. A recursion
    that overflows float64 raises :class:`~quadid.errors.UnstableSimulationError` and leaves the
    state as it was before the call.
    """

    def __init__(self, A: Any, B: Any, C: Any, Q: Any, R: Any, x0: Any = None, P0: Any = None) -> None:
        a = as_float_array(A, "A", ndim=2)
        n = a.shape[0]
        if a.shape != (n, n) or n == 0:
            raise ShapeError(f"A: expected a non-empty square (n, n) state matrix, got {a.shape}")
        if B is None:
            b = np.zeros((n, 0))
        else:
            b0 = as_float_array(B, "B")
            if b0.ndim == 1 and b0.size == n:
                b0 = b0.reshape(n, 1)
            if b0.ndim != 2 or b0.shape[0] != n:
                raise ShapeError(f"B: expected shape ({n}, m) (n = {n} states, m inputs), got {b0.shape}")
            b = b0
        c = as_float_array(C, "C")
        if c.ndim == 1 and c.size == n:
            c = c.reshape(1, n)
        if c.ndim != 2 or c.shape[1] != n or c.shape[0] == 0:
            raise ShapeError(f"C: expected shape (p, {n}) (p outputs, n = {n} states), got {c.shape}")
        p = c.shape[0]
        q = _matrix(Q, "Q", (n, n), "process noise covariance, n x n")
        r = _matrix(R, "R", (p, p), "measurement noise covariance, p x p")
        x0 = np.zeros(n) if x0 is None else as_float_array(x0, "x0")
        if x0.shape != (n,):
            raise ShapeError(f"x0: expected shape ({n},) (the initial state), got {x0.shape}")
        p0 = np.eye(n) if P0 is None else _matrix(P0, "P0", (n, n), "initial state covariance, n x n")
        self._mats = (a, b, c, q, r)
        self._f = _core._KalmanFilter(a, b, c, q, r, x0, p0)
        self.n_states, self.n_inputs, self.n_outputs = n, b.shape[1], p

    def _guard(self, run: Any) -> np.ndarray:
        x, P = self._f.x, self._f.P
        try:
            out = run()
        except UnstableSimulationError:
            self._f = _core._KalmanFilter(*self._mats, x, P)
            raise
        if not np.all(np.isfinite(out)) or not np.all(np.isfinite(self._f.P)):
            self._f = _core._KalmanFilter(*self._mats, x, P)
            err = UnstableSimulationError(
                "the Kalman recursion overflowed float64 (states or covariance beyond 1e308): scale the model and data, "
                "or check that A is not unstable for this record; the state is left as before the call"
            )
            err.reason, err.max_pole_radius = "overflow", float("nan")
            raise err
        return out

    def _u(self, u: Any) -> np.ndarray:
        if u is None:
            if self.n_inputs:
                raise ShapeError(f"u: the model has {self.n_inputs} input(s), expected shape ({self.n_inputs},)")
            return np.zeros(0)
        uu = as_float_array(u, "u")
        if uu.ndim == 0 and self.n_inputs == 1:
            uu = uu.reshape(1)
        if uu.shape != (self.n_inputs,):
            raise ShapeError(f"u: expected shape ({self.n_inputs},) (one value per input), got {uu.shape}")
        return uu

    def step(self, y: Any, u: Any = None) -> np.ndarray:
        """One sample: ``y`` (p,) outputs, ``u`` (m,) inputs; returns the updated state (n,)."""
        yy = as_float_array(y, "y")
        if yy.ndim == 0 and self.n_outputs == 1:
            yy = yy.reshape(1)
        if yy.shape != (self.n_outputs,):
            raise ShapeError(f"y: expected shape ({self.n_outputs},) (one value per output), got {yy.shape}")
        uu = self._u(u)
        return self._guard(lambda: self._f.step(yy, uu))

    def filter(self, Y: Any, U: Any = None) -> np.ndarray:
        """All samples: ``Y`` (N, p), ``U`` (N, m) (1-D when p or m is 1); returns (N, n) states."""
        y = as_float_array(Y, "Y")
        if y.ndim == 1 and self.n_outputs == 1:
            y = y.reshape(-1, 1)
        if y.ndim != 2 or y.shape[1] != self.n_outputs:
            raise ShapeError(f"Y: expected shape (N, {self.n_outputs}) (N samples of {self.n_outputs} output(s)), got {y.shape}")
        u = None
        if U is not None:
            u = as_float_array(U, "U")
            if u.ndim == 1 and self.n_inputs == 1:
                u = u.reshape(-1, 1)
            if u.ndim != 2 or u.shape != (y.shape[0], self.n_inputs):
                raise ShapeError(f"U: expected shape ({y.shape[0]}, {self.n_inputs}) (one row per sample of Y), got {u.shape}")
        elif self.n_inputs:
            raise ShapeError(f"U: the model has {self.n_inputs} input(s), expected shape ({y.shape[0]}, {self.n_inputs})")
        return self._guard(lambda: self._f.filter(y, u))

    @property
    def x(self) -> np.ndarray:
        return self._f.x

    @property
    def P(self) -> np.ndarray:
        return self._f.P


def _prep(gyro: Any, acc: Any, mag: Any, ts: Any, t: Any, frame: Any, check_frame: Any):
    f = _frame(frame)
    g = _rows3(gyro, "gyro")
    a = _rows3(acc, "acc")
    m = None if mag is None else _rows3(mag, "mag")
    _same_len(a.shape[0], gyro=g, mag=m)
    ts, dt = _times(t, ts, a.shape[0])
    if f == "FRD":
        g, a = g * _FRD_TO_FLU, a * _FRD_TO_FLU
        m = None if m is None else m * _FRD_TO_FLU
    _check_gravity(a, g, bool(check_frame))
    return ts, g, _scaled(a), None if m is None else _scaled(m), dt


def _nonneg(v: Any, name: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} = {v!r}: must be a number >= 0") from None
    if not (np.isfinite(f) and f >= 0):
        raise InvalidParameterError(f"{name} = {v!r}: must be finite and >= 0")
    return f


def _ekf_kw(gyro_noise, bias_noise, acc_noise, mag_noise, p0_q, p0_bias, estimate_bias):
    return dict(
        gyro_noise=positive(gyro_noise, "gyro_noise"),
        bias_noise=_nonneg(bias_noise, "bias_noise"),
        acc_noise=positive(acc_noise, "acc_noise"),
        mag_noise=positive(mag_noise, "mag_noise"),
        p0_q=positive(p0_q, "p0_q"),
        p0_bias=_nonneg(p0_bias, "p0_bias"),
        estimate_bias=bool(estimate_bias),
    )


def ekf(
    gyro: Any,
    acc: Any,
    ts: Optional[float] = None,
    mag: Any = None,
    q0: Any = None,
    gyro_noise: float = 0.005,
    bias_noise: float = 1e-5,
    acc_noise: float = 0.05,
    mag_noise: float = 0.1,
    p0_q: float = 0.1,
    p0_bias: float = 0.01,
    estimate_bias: bool = True,
    return_bias: bool = False,
    *,
    t: Any = None,
    frame: str = "FLU",
    check_frame: bool = True,
) -> Union[np.ndarray, Tuple[np.ndarray, np.ndarray]]:
    """Attitude EKF (THESIS eq 3.20-3.23) on the state ``[q (w, x, y, z), gyro bias (3)]``.

    Predict ``q_k = q_(k-1) (x) exp((gyro_k - bias) dt_k / 2)`` (``dt_k = ts``, or
    ``t[k] - t[k-1]`` with time stamps ``t`` [s]), process noise from ``gyro_noise`` (rad/s) and
    ``bias_noise`` (rad/s/sqrt(s)); update with the unit accelerometer vector against
    ``R(q)^T (0, 0, 1)`` (noise ``acc_noise``) and, with ``mag``, the unit magnetometer vector
    against the first magnetometer sample rotated into the world frame (``mag_noise``).
    Returns (N, 4) unit quaternions (and the final bias with ``return_bias=True``), FLU body to
    world z up; ``frame`` / ``check_frame``: see the module notes.
    """
    ts, g, a, m, dt = _prep(gyro, acc, mag, ts, t, frame, check_frame)
    q, b = _core.filters_ekf(
        g,
        a,
        ts,
        m,
        _q0(q0),
        **_ekf_kw(gyro_noise, bias_noise, acc_noise, mag_noise, p0_q, p0_bias, estimate_bias),
        dt=dt,
    )
    return (q, b) if return_bias else q


class _Streaming:
    _f: Any  # the compiled streaming filter (quadid._core._Ekf, _Mahony, _Madgwick)
    frame: str
    _check: bool

    def _init_frame(self, frame: Any, check_frame: Any) -> None:
        self.frame = _frame(frame)
        self._check = bool(check_frame)

    def step(self, gyro: Any, acc: Any, mag: Any = None, dt: Optional[float] = None) -> np.ndarray:
        """One sample ``dt`` [s] after the previous one (default ``ts``); returns the quaternion
        (w, x, y, z)."""
        g, a = _stream_sample(self, gyro, acc)
        m = None
        if mag is not None:
            mm = np.array(_sample3(mag, "mag"))
            if self.frame == "FRD":
                mm = mm * _FRD_TO_FLU
            if np.all(np.isfinite(mm)) and np.any(mm != 0):
                mm = _scaled(mm[None, :])[0]
            m = mm.tolist()
        return np.array(self._f.step(g, a, m, None if dt is None else positive(dt, "dt")))


class EKF(_Streaming):
    """Streaming form of :func:`ekf`; ``bias`` is the current gyro-bias estimate."""

    def __init__(
        self,
        ts: float,
        q0: Any = None,
        gyro_noise: float = 0.005,
        bias_noise: float = 1e-5,
        acc_noise: float = 0.05,
        mag_noise: float = 0.1,
        p0_q: float = 0.1,
        p0_bias: float = 0.01,
        estimate_bias: bool = True,
        *,
        frame: str = "FLU",
        check_frame: bool = True,
    ) -> None:
        self.ts = positive(ts, "ts")
        self._init_frame(frame, check_frame)
        self._f = _core._Ekf(
            self.ts, _q0(q0), **_ekf_kw(gyro_noise, bias_noise, acc_noise, mag_noise, p0_q, p0_bias, estimate_bias)
        )

    @property
    def bias(self) -> np.ndarray:
        return np.array(self._f.bias)


def mahony(
    gyro: Any,
    acc: Any,
    ts: Optional[float] = None,
    mag: Any = None,
    q0: Any = None,
    kp: float = 1.0,
    ki: float = 0.3,
    *,
    t: Any = None,
    frame: str = "FLU",
    check_frame: bool = True,
) -> np.ndarray:
    """Mahony explicit complementary filter; (N, 4) quaternions.

    Each step predicts ``q- = q (x) exp(gyro dt / 2)``, forms the error
    ``e = a x R(q-)^T (0,0,1)`` (+ ``m x R(q-)^T b`` with ``b`` the horizontal/vertical split of
    the measured field), integrates ``b_I += ki e dt`` and applies
    ``q = q- (x) exp((kp e + b_I) dt / 2)``, ``dt = ts`` or the interval of the time stamps
    ``t`` [s]. Defaults ``kp = 1``, ``ki = 0.3``; ``frame`` / ``check_frame``: module notes.
    """
    ts, g, a, m, dt = _prep(gyro, acc, mag, ts, t, frame, check_frame)
    return _core.filters_mahony(g, a, ts, m, _q0(q0), _nonneg(kp, "kp"), _nonneg(ki, "ki"), dt=dt)


class Mahony(_Streaming):
    """Streaming form of :func:`mahony`."""

    def __init__(
        self, ts: float, q0: Any = None, kp: float = 1.0, ki: float = 0.3, *, frame: str = "FLU", check_frame: bool = True
    ) -> None:
        self.ts = positive(ts, "ts")
        self._init_frame(frame, check_frame)
        self._f = _core._Mahony(self.ts, _q0(q0), _nonneg(kp, "kp"), _nonneg(ki, "ki"))


def madgwick(
    gyro: Any,
    acc: Any,
    ts: Optional[float] = None,
    mag: Any = None,
    q0: Any = None,
    beta: float = 0.1,
    *,
    t: Any = None,
    frame: str = "FLU",
    check_frame: bool = True,
) -> np.ndarray:
    """Madgwick gradient-descent filter; (N, 4) quaternions.

    Each step predicts ``q- = q (x) exp(gyro dt / 2)`` and takes one normalised gradient step of
    ``|R(q)^T (0,0,1) - a|^2 (+ |R(q)^T b - m|^2)``: ``q = normalise(q- - beta dt grad/|grad|)``,
    ``beta`` in rad/s (default 0.1), ``dt = ts`` or the interval of the time stamps ``t`` [s];
    ``frame`` / ``check_frame``: module notes.
    """
    ts, g, a, m, dt = _prep(gyro, acc, mag, ts, t, frame, check_frame)
    return _core.filters_madgwick(g, a, ts, m, _q0(q0), _nonneg(beta, "beta"), dt=dt)


class Madgwick(_Streaming):
    """Streaming form of :func:`madgwick`."""

    def __init__(self, ts: float, q0: Any = None, beta: float = 0.1, *, frame: str = "FLU", check_frame: bool = True) -> None:
        self.ts = positive(ts, "ts")
        self._init_frame(frame, check_frame)
        self._f = _core._Madgwick(self.ts, _q0(q0), _nonneg(beta, "beta"))


def quaternion_to_euler(q: Any) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) in rad of (N, 4) or (4,) quaternions (w, x, y, z).

    Only those two shapes are read (a (4, N) array is refused, not transposed); each quaternion
    is normalised first (a zero one is refused). The angles are those of the frame the
    quaternion is expressed in: for PX4's FRD/NED attitude, convert with
    :func:`quadid.px4.attitude_to_flu` first (roll is kept, pitch and yaw change sign).
    """
    a = as_float_array(q, "q")
    single = a.ndim == 1
    if single:
        if a.shape != (4,):
            raise ShapeError(f"q: expected shape (N, 4) or (4,) quaternions (w, x, y, z), got {a.shape}")
        a = a.reshape(1, 4)
    elif a.ndim != 2 or a.shape[1] != 4:
        hint = " (transpose a (4, N) array)" if a.ndim == 2 and a.shape[0] == 4 else ""
        raise ShapeError(f"q: expected shape (N, 4) or (4,) quaternions (w, x, y, z), got {a.shape}{hint}")
    if a.shape[0] and not np.all(np.any(a != 0, axis=1)):
        k = int(np.flatnonzero(~np.any(a != 0, axis=1))[0])
        raise InvalidParameterError(f"q[{k}] = (0, 0, 0, 0): a zero quaternion has no attitude")
    u, _ = _unit_rows(a) if a.shape[0] else (a, None)
    w, x, y, z = u.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    out = np.column_stack([roll, pitch, yaw])
    return out[0] if single else out
