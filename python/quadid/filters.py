"""Attitude estimation and filtering (THESIS ch. 3.3, 5.6).

Conventions
-----------
- Quaternions ``(w, x, y, z)``, unit norm, rotating body-frame vectors into a world frame with
  z up: ``v_world = R(q) v_body``; kinematics ``q' = q (x) (0, omega) / 2``.
- Gyro in rad/s (body frame), angles in rad; accelerometer and magnetometer in any consistent
  unit (they are normalised). At rest the accelerometer reads +g along the body image of world
  up (``a = (0, 0, +g)`` when level).
- Without ``q0`` the attitude filters start from the first accelerometer (and magnetometer)
  sample (yaw 0 without a magnetometer; with one, the horizontal field defines world +x).

Every filter has a streaming object (``step``) and an array function whose loop runs in Rust;
both run the same core code and give identical numbers.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from . import _core
from ._arrays import as_float_array, positive
from .errors import InvalidParameterError, ShapeError

__all__ = [
    "THESIS_BETA",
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
]

#: The complementary-filter weight flown in the thesis (eq 5.2).
THESIS_BETA = 0.973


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
    q = as_float_array(q0, "q0", ndim=1)
    if q.shape != (4,):
        raise ShapeError(f"q0: expected shape (4,) (w, x, y, z), got {q.shape}")
    n = float(np.sqrt(q @ q))
    if not abs(n - 1.0) <= 1e-6:
        raise InvalidParameterError(f"q0 = {q.tolist()}: must be a unit quaternion (w, x, y, z), its norm is {n:.9g}")
    return q


def acc_angles(acc: Any) -> np.ndarray:
    """Accelerometer roll and pitch as flown (rad), (N, 2):
    ``roll = atan(ay / sqrt(ax^2 + az^2))``, ``pitch = atan(-ax / sqrt(ay^2 + az^2))``."""
    a = _rows3(acc, "acc")
    roll = np.arctan(a[:, 1] / np.sqrt(a[:, 0] ** 2 + a[:, 2] ** 2))
    pitch = np.arctan(-a[:, 0] / np.sqrt(a[:, 1] ** 2 + a[:, 2] ** 2))
    return np.column_stack([roll, pitch])


def complementary(
    gyro: Any,
    acc: Any,
    ts: float,
    beta: Optional[float] = None,
    tau: Optional[float] = None,
    acc_cutoff: Optional[float] = None,
    gyro_cutoff: Optional[float] = None,
    gyro_highpass: Optional[float] = None,
) -> np.ndarray:
    """Complementary filter as flown (THESIS eq 5.2); returns (N, 2) roll and pitch in rad.

    The state starts at the accelerometer angles of sample 0; for k >= 1
    ``angle_k = beta (angle_(k-1) + gyro_k ts) + (1 - beta) acc_angle_k``, roll from gyro x,
    pitch from gyro y (small-angle, as flown). ``beta = tau / (ts + tau)`` when ``tau`` (s) is
    given; default ``beta`` = 0.973 (the thesis' flown value). Optional first-order pre-filters
    by cut-off frequency (Hz): low-pass on the accelerometer (``acc_cutoff``, flown 5 Hz) and on
    the gyro (``gyro_cutoff``, flown 45 Hz), high-pass on the gyro (``gyro_highpass``). The
    low-pass starts at the first sample, the high-pass from rest.
    """
    ts = positive(ts, "ts")
    b = _beta(ts, beta, tau)
    # The finiteness scan is left to the Rust kernel, which folds it into its single pass and
    # raises NonFiniteError with the same channel, flat index and count as as_float_array.
    g = _rows3(gyro, "gyro", finite=False)
    a = _rows3(acc, "acc", finite=False)
    _same_len(a.shape[0], gyro=g)
    return _core.filters_complementary(
        g,
        a,
        ts,
        b,
        _cutoff(acc_cutoff, "acc_cutoff"),
        _cutoff(gyro_cutoff, "gyro_cutoff"),
        _cutoff(gyro_highpass, "gyro_highpass"),
    )


class Complementary:
    """Streaming form of :func:`complementary`: ``step(gyro, acc)`` -> ``[roll, pitch]`` (rad)."""

    def __init__(
        self,
        ts: float,
        beta: Optional[float] = None,
        tau: Optional[float] = None,
        acc_cutoff: Optional[float] = None,
        gyro_cutoff: Optional[float] = None,
        gyro_highpass: Optional[float] = None,
    ):
        self.ts = positive(ts, "ts")
        self.beta = _beta(self.ts, beta, tau)
        self._f = _core._Complementary(
            self.ts,
            self.beta,
            _cutoff(acc_cutoff, "acc_cutoff"),
            _cutoff(gyro_cutoff, "gyro_cutoff"),
            _cutoff(gyro_highpass, "gyro_highpass"),
        )

    def step(self, gyro: Any, acc: Any) -> np.ndarray:
        return np.array(self._f.step(_sample3(gyro, "gyro"), _sample3(acc, "acc")))


class CutoffProposal:
    """Result of :func:`propose_cutoffs`: ``f_max`` (Hz, the band holding ``energy`` of the
    power), ``cutoff`` (= ``factor * f_max``), ``fs``, ``satisfied`` (``cutoff < fs / 2``),
    ``freqs`` and ``psd`` (Welch)."""

    def __init__(self, f_max: float, cutoff: float, fs: float, factor: float, energy: float, freqs: np.ndarray, psd: np.ndarray):
        self.f_max, self.cutoff, self.fs, self.factor, self.energy = f_max, cutoff, fs, factor, energy
        self.freqs, self.psd = freqs, psd
        self.satisfied = bool(cutoff < fs / 2.0)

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
    n = a.shape[0]
    seg = min(n, 256) if nperseg is None else int(nperseg)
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


class KalmanFilter:
    """Linear Kalman filter (THESIS eq 3.17-3.19) with user matrices.

    Model ``x_k = A x_(k-1) + B u_k + w``, ``y_k = C x_k + v``, ``cov(w) = Q``, ``cov(v) = R``.
    ``step(y, u=None)`` predicts (``x- = A x + B u``, ``P- = A P A^T + Q``), computes
    ``K = P- C^T (C P- C^T + R)^-1`` and updates (``x = x- + K (y - C x-)``,
    ``P = (I - K C) P-``), returning the updated state. ``filter(Y, U=None)`` runs the same
    recursion over (N, p) outputs in Rust and returns (N, n) states. ``B`` may be None (no input).
    """

    def __init__(self, A: Any, B: Any, C: Any, Q: Any, R: Any, x0: Any = None, P0: Any = None):
        a = as_float_array(A, "A", ndim=2)
        n = a.shape[0]
        b = np.zeros((n, 0)) if B is None else as_float_array(B, "B")
        if b.ndim == 1:
            b = b.reshape(n, -1) if b.size == n else b
        c = as_float_array(C, "C")
        if c.ndim == 1:
            c = c.reshape(1, -1)
        q = as_float_array(Q, "Q", ndim=2)
        r = as_float_array(R, "R")
        if r.ndim == 0:
            r = r.reshape(1, 1)
        x0 = np.zeros(n) if x0 is None else as_float_array(x0, "x0", ndim=1)
        p0 = np.eye(n) if P0 is None else as_float_array(P0, "P0", ndim=2)
        for name, m in (("B", b), ("C", c), ("R", r)):
            if m.ndim != 2:
                raise ShapeError(f"{name}: expected a 2-D array, got shape {m.shape}")
        self._f = _core._KalmanFilter(a, b, c, q, r, x0, p0)
        self.n_states, self.n_inputs, self.n_outputs = n, b.shape[1], c.shape[0]

    def _u(self, u: Any) -> np.ndarray:
        if u is None:
            if self.n_inputs:
                raise ShapeError(f"u: the model has {self.n_inputs} input(s)")
            return np.zeros(0)
        return as_float_array(u, "u", ndim=1)

    def step(self, y: Any, u: Any = None) -> np.ndarray:
        yy = as_float_array(y, "y")
        return self._f.step(yy.reshape(-1), self._u(u))

    def filter(self, Y: Any, U: Any = None) -> np.ndarray:
        y = as_float_array(Y, "Y")
        if y.ndim == 1:
            y = y.reshape(-1, 1)
        u = None
        if U is not None:
            u = as_float_array(U, "U")
            if u.ndim == 1:
                u = u.reshape(-1, 1)
        elif self.n_inputs:
            raise ShapeError(f"U: the model has {self.n_inputs} input(s)")
        return self._f.filter(y, u)

    @property
    def x(self) -> np.ndarray:
        return self._f.x

    @property
    def P(self) -> np.ndarray:
        return self._f.P


def _prep(gyro: Any, acc: Any, mag: Any, ts: Any):
    ts = positive(ts, "ts")
    g = _rows3(gyro, "gyro")
    a = _rows3(acc, "acc")
    m = None if mag is None else _rows3(mag, "mag")
    _same_len(a.shape[0], gyro=g, mag=m)
    return ts, g, a, m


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
    ts: float,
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
):
    """Attitude EKF (THESIS eq 3.20-3.23) on the state ``[q (w, x, y, z), gyro bias (3)]``.

    Predict ``q_k = q_(k-1) (x) exp((gyro_k - bias) ts / 2)``, process noise from ``gyro_noise``
    (rad/s) and ``bias_noise`` (rad/s/sqrt(s)); update with the unit accelerometer vector
    against ``R(q)^T (0, 0, 1)`` (noise ``acc_noise``) and, with ``mag``, the unit magnetometer
    vector against the first magnetometer sample rotated into the world frame (``mag_noise``).
    Returns (N, 4) unit quaternions (and the final bias with ``return_bias=True``).
    """
    ts, g, a, m = _prep(gyro, acc, mag, ts)
    q, b = _core.filters_ekf(
        g, a, ts, m, _q0(q0), **_ekf_kw(gyro_noise, bias_noise, acc_noise, mag_noise, p0_q, p0_bias, estimate_bias)
    )
    return (q, b) if return_bias else q


class _Streaming:
    _f: Any  # the compiled streaming filter (quadid._core._Ekf, _Mahony, _Madgwick)

    def step(self, gyro: Any, acc: Any, mag: Any = None) -> np.ndarray:
        """One sample; returns the quaternion (w, x, y, z)."""
        m = None if mag is None else _sample3(mag, "mag")
        return np.array(self._f.step(_sample3(gyro, "gyro"), _sample3(acc, "acc"), m))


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
    ):
        self.ts = positive(ts, "ts")
        self._f = _core._Ekf(
            self.ts, _q0(q0), **_ekf_kw(gyro_noise, bias_noise, acc_noise, mag_noise, p0_q, p0_bias, estimate_bias)
        )

    @property
    def bias(self) -> np.ndarray:
        return np.array(self._f.bias)


def mahony(gyro: Any, acc: Any, ts: float, mag: Any = None, q0: Any = None, kp: float = 1.0, ki: float = 0.3) -> np.ndarray:
    """Mahony explicit complementary filter; (N, 4) quaternions.

    Each step predicts ``q- = q (x) exp(gyro ts / 2)``, forms the error
    ``e = a x R(q-)^T (0,0,1)`` (+ ``m x R(q-)^T b`` with ``b`` the horizontal/vertical split of
    the measured field), integrates ``b_I += ki e ts`` and applies
    ``q = q- (x) exp((kp e + b_I) ts / 2)``. Defaults ``kp = 1``, ``ki = 0.3``.
    """
    ts, g, a, m = _prep(gyro, acc, mag, ts)
    return _core.filters_mahony(g, a, ts, m, _q0(q0), _nonneg(kp, "kp"), _nonneg(ki, "ki"))


class Mahony(_Streaming):
    """Streaming form of :func:`mahony`."""

    def __init__(self, ts: float, q0: Any = None, kp: float = 1.0, ki: float = 0.3):
        self.ts = positive(ts, "ts")
        self._f = _core._Mahony(self.ts, _q0(q0), _nonneg(kp, "kp"), _nonneg(ki, "ki"))


def madgwick(gyro: Any, acc: Any, ts: float, mag: Any = None, q0: Any = None, beta: float = 0.1) -> np.ndarray:
    """Madgwick gradient-descent filter; (N, 4) quaternions.

    Each step predicts ``q- = q (x) exp(gyro ts / 2)`` and takes one normalised gradient step of
    ``|R(q)^T (0,0,1) - a|^2 (+ |R(q)^T b - m|^2)``: ``q = normalise(q- - beta ts grad/|grad|)``,
    ``beta`` in rad/s (default 0.1).
    """
    ts, g, a, m = _prep(gyro, acc, mag, ts)
    return _core.filters_madgwick(g, a, ts, m, _q0(q0), _nonneg(beta, "beta"))


class Madgwick(_Streaming):
    """Streaming form of :func:`madgwick`."""

    def __init__(self, ts: float, q0: Any = None, beta: float = 0.1):
        self.ts = positive(ts, "ts")
        self._f = _core._Madgwick(self.ts, _q0(q0), _nonneg(beta, "beta"))


def quaternion_to_euler(q: Any) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) in rad of (N, 4) or (4,) quaternions (w, x, y, z)."""
    a = as_float_array(q, "q")
    single = a.ndim == 1
    a = a.reshape(-1, 4) if a.size % 4 == 0 and a.ndim <= 2 else a
    if a.ndim != 2 or a.shape[1] != 4:
        raise ShapeError(f"q: expected shape (N, 4) or (4,), got {np.shape(q)}")
    w, x, y, z = a.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    out = np.column_stack([roll, pitch, yaw])
    return out[0] if single else out
