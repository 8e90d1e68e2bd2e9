"""Closed-loop simulation of identified models in the thesis' attitude cascade (one axis).

``rig(...)`` runs the identification rig of THESIS §7 (Figure 5.47): an angle P controller C1
around an integrator G1, a rate PID C2 (THESIS eq 4.25) around the rate plant G2, and an
excitation (PRBS) added at the plant input. The plant is a polynomial model
``A(q) rate = B(q) u + v`` with white process noise ``v``; the gyro adds white sensor noise.
"""

from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np

from . import _core
from ._arrays import as_float_array, positive

#: The thesis' identification-phase gains (C1 Kp; C2 Kp, Ki, Kd), THESIS §7.
THESIS_ID_GAINS = {"c1_kp": 5.0, "c2_kp": 1.3, "c2_ki": 0.01, "c2_kd": 0.025}


def thesis_arx10105():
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
    reproducible."""
    a = as_float_array(a, "a", ndim=1)
    b = as_float_array(b, "b", ndim=1)
    if a.size == 0 or a[0] != 1.0:
        from .errors import InvalidParameterError

        raise InvalidParameterError("a must be monic: [1, a1, ..., a_na]")
    g = dict(THESIS_ID_GAINS if gains is None else gains)
    ref = as_float_array(reference, "reference", ndim=1)
    exc = as_float_array(excitation, "excitation", ndim=1)
    out = _core.rig_run(
        a[1:].copy(),
        b,
        positive(ts, "ts"),
        float(g["c1_kp"]),
        float(g["c2_kp"]),
        float(g["c2_ki"]),
        float(g["c2_kd"]),
        ref,
        exc,
        None if sign is None else float(sign),
        None if u_limit is None else float(u_limit),
        float(process_noise),
        float(sensor_noise),
        int(seed),
    )
    out["ts"] = float(ts)
    return RigRun(out)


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
