"""Closed-loop simulation of identified models in the thesis' attitude cascade (one axis).

``rig(...)`` runs the identification rig of THESIS §7 (Figure 5.47): an angle P controller C1
around an integrator G1, a rate PID C2 (THESIS eq 4.25) around the rate plant G2, and an
excitation (PRBS) added at the plant input. The plant is a polynomial model
``A(q) rate = B(q) u + v`` with white process noise ``v``; the gyro adds white sensor noise.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np

from . import _core
from ._arrays import as_float_array
from .errors import InvalidParameterError, ShapeError
from .tune import (
    MAX_LOOP_SAMPLES,
    _bounded_signal,
    _check_sign,
    _check_u_limit,
    _finite,
    _limit,
    _real,
    _sample_time,
    _seed,
)

#: The thesis' identification-phase gains (C1 Kp; C2 Kp, Ki, Kd), THESIS §7.
THESIS_ID_GAINS = {"c1_kp": 5.0, "c2_kp": 1.3, "c2_ki": 0.01, "c2_kd": 0.025}


def thesis_arx10105() -> Tuple[np.ndarray, np.ndarray]:
    """``(a, b)`` of ARX10105 (THESIS Table 5.16): ``a = [1, a1..a10]``, ``b`` with 5 delay zeros."""
    a, b = _core.thesis_arx10105()
    return np.concatenate([[1.0], a]), b


class RigRun(dict):
    """Signals of one rig run (a dict with attribute access): ``reference``, ``angle``,
    ``rate`` (true), ``rate_measured`` (gyro), ``u`` (plant input), ``controller`` (C2 output),
    ``sign`` (loop sign used), ``seed``, ``ts``."""

    def __getattr__(self, k: str) -> Any:
        try:
            return self[k]
        except KeyError:
            raise AttributeError(k) from None

    def plot(self, ax: Any = None) -> Any:
        """Angle, rate and plant input over time (see :func:`quadid.plot.rig_run`); returns the axes."""
        from . import plot

        return plot.rig_run(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def __repr__(self) -> str:
        n = len(self["reference"]) if "reference" in self else 0
        return f"RigRun(n={n}, ts={self.get('ts')}, sign={self.get('sign')}, seed={self.get('seed')})"


def rig(
    a: Any,
    b: Any,
    ts: float,
    reference: Any,
    excitation: Any,
    gains: Optional[Dict[str, float]] = None,
    sign: Optional[float] = None,
    u_limit: Optional[float] = None,
    process_noise: float = 0.0,
    sensor_noise: float = 0.0,
    seed: int = 0,
) -> RigRun:
    """Runs the cascade rig. ``a = [1, a1..]`` and ``b`` (with its delay zeros, ``b[0] = 0``)
    define the rate plant; ``reference`` is the angle reference and ``excitation`` the signal
    added at the plant input, both of length N. ``sign`` (+1/-1) multiplies the controller
    output; by default the sign of the plant's steady-state gain, so positive gains close a
    negative-feedback loop. Noise levels are standard deviations; ``seed`` makes them
    reproducible. Limits: at most ``MAX_LOOP_SAMPLES`` samples, signals and noise levels within
    ``|x| <= MAX_SIGNAL`` (quadid.tune), ``u_limit`` None or > 0."""
    a = as_float_array(a, "a", ndim=1)
    b = as_float_array(b, "b", ndim=1)
    if a.size == 0 or a[0] != 1.0:
        raise InvalidParameterError(f"a: must be monic [1, a1, ..., a_na], got a[0] = {a[0] if a.size else 'nothing'}")
    if b.size == 0:
        raise ShapeError("b: needs at least one coefficient (b[0] = 0, then the delayed ones)")
    if a.size > 512 or b.size > 512:
        _limit("plant polynomial length", max(a.size, b.size), 512)
    ts_f = _sample_time(ts, "ts")
    g = _rig_gains(THESIS_ID_GAINS if gains is None else gains)
    ref = as_float_array(reference, "reference", ndim=1)
    exc = as_float_array(excitation, "excitation", ndim=1)
    _limit("reference samples", ref.size, MAX_LOOP_SAMPLES)
    if exc.size != ref.size:
        raise ShapeError(f"excitation: expected {ref.size} samples (one per reference sample), got {exc.size}")
    _bounded_signal(ref, "reference")
    _bounded_signal(exc, "excitation")
    noise = []
    for v, n in ((process_noise, "process_noise"), (sensor_noise, "sensor_noise")):
        x = _real(v, n)
        if x < 0.0:
            raise InvalidParameterError(f"{n} = {v!r}: a standard deviation must be >= 0")
        noise.append(x)
    seed_i = _seed(seed)
    out = _core.rig_run(
        a[1:].copy(),
        b,
        ts_f,
        g["c1_kp"],
        g["c2_kp"],
        g["c2_ki"],
        g["c2_kd"],
        ref,
        exc,
        _check_sign(sign),
        _check_u_limit(u_limit),
        noise[0],
        noise[1],
        seed_i,
    )
    out["ts"] = ts_f
    return RigRun(out)


def _rig_gains(gains: Any) -> Dict[str, float]:
    if not isinstance(gains, Mapping):
        raise InvalidParameterError(f"gains: expected a dict with c1_kp, c2_kp, c2_ki, c2_kd, got {type(gains).__name__}")
    keys = ("c1_kp", "c2_kp", "c2_ki", "c2_kd")
    missing = [k for k in keys if k not in gains]
    unknown = sorted(set(gains) - set(keys))
    if missing or unknown:
        raise InvalidParameterError(f"gains: expected exactly {list(keys)}; missing {missing}, unknown {unknown}")
    return {k: _finite(k, gains[k]) for k in keys}


# The 6-DOF aircraft, its flight software and its test benches (see quadid.quadsim).
# They stay reachable as qi.sim.<name>, as they were before quadid.quadsim existed.
from .quadsim import (  # noqa: E402
    THESIS_FLOWN_GAINS,
    VIBRATION_AFTER,
    VIBRATION_BEFORE,
    Experiment,
    QuadParams,
    SimRun,
    accel_session,
    balancing_runs,
    bifilar_run,
    hover_hold,
    mag_session,
    motor_step,
    pendulum_run,
    prbs_experiment,
    rate_model,
    simulate,
    thesis_params,
    thrust_stand,
)
from .quadsim import THESIS_ID_GAINS as THESIS_AXIS_GAINS  # noqa: E402  per-axis lists [c1_kp, c2_kp, c2_ki, c2_kd]


def __dir__() -> List[str]:
    return sorted(__all__)


__all__ = [
    "THESIS_ID_GAINS",
    "RigRun",
    "rig",
    "thesis_arx10105",
    # re-exported from quadid.quadsim
    "THESIS_AXIS_GAINS",
    "THESIS_FLOWN_GAINS",
    "VIBRATION_AFTER",
    "VIBRATION_BEFORE",
    "Experiment",
    "QuadParams",
    "SimRun",
    "accel_session",
    "balancing_runs",
    "bifilar_run",
    "hover_hold",
    "mag_session",
    "motor_step",
    "pendulum_run",
    "prbs_experiment",
    "rate_model",
    "simulate",
    "thesis_params",
    "thrust_stand",
]
