"""Peer comparison of the simulator: quadid's Rust RK4 against the same rigid-body equations
(eq 4.4-4.10, first-order motors, RK4 at dt = 1 ms) written in numpy, and scipy's solve_ivp
(RK45, rtol 1e-8), on the same open-loop flight. Prints medians of several repeats, the ratios
and the agreement of the final states.

    PYTHONPATH=python python benches/peer_quadsim.py [seconds_of_flight]
"""

import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

import quadid.quadsim as qs

P = qs.QuadParams()
T = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
DT = 0.001
N_TICKS = int(round(T / 0.004))
H = np.sqrt(2) / 2 * P.arm * P.kt
MIX = np.array([[-1, 1, -1, 1], [1, -1, -1, 1], [1, 1, -1, -1]], float)
I = np.array(P.inertia)
K_PWM = P.w_max / (P.pwm_full - P.pwm_zero)
# A gentle manoeuvre: differential PWM on roll and yaw.
PWM = np.full((N_TICKS, 4), P.hover_pwm)
t_tick = np.arange(N_TICKS) * 0.004
PWM += 3.0 * np.sin(2 * np.pi * 0.5 * t_tick)[:, None] * MIX[0] + 1.0 * np.cos(2 * np.pi * 0.3 * t_tick)[:, None] * MIX[2]
W0 = np.full(4, P.hover_speed)


def qmul(p, q):
    return np.array(
        [
            p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
            p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
            p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
            p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0],
        ]
    )


def f(x, wcmd):
    q, om, w = x[6:10], x[10:13], x[13:17]
    dw = (wcmd - w) / P.motor_tau
    w2 = w * w
    ob = w[0] - w[2] + w[1] - w[3]
    dob = dw[0] - dw[2] + dw[1] - dw[3]
    tau = np.array(
        [
            H * MIX[0] @ w2 + P.rotor_inertia * ob * om[1],
            H * MIX[1] @ w2 - P.rotor_inertia * ob * om[0],
            P.ktau * MIX[2] @ w2 + P.rotor_inertia * dob,
        ]
    )
    dom = (tau - np.cross(om, I * om)) / I
    dq = 0.5 * qmul(q, np.r_[0.0, om])
    qw, qx, qy, qz = q
    thrust = P.kt * w2.sum()
    fz = np.array([2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)]) * thrust
    acc = (fz - np.array(P.drag) * x[3:6]) / P.mass - np.array([0, 0, P.g])
    return np.concatenate([x[3:6], acc, dq, dom, dw])


def x0():
    return np.concatenate([np.zeros(6), [1.0, 0, 0, 0], np.zeros(3), W0])


def numpy_rk4():
    x = x0()
    for k in range(N_TICKS):
        wcmd = np.clip(K_PWM * (PWM[k] - P.pwm_zero), 0, P.w_max)
        for _ in range(4):
            k1 = f(x, wcmd)
            k2 = f(x + 0.5 * DT * k1, wcmd)
            k3 = f(x + 0.5 * DT * k2, wcmd)
            k4 = f(x + DT * k3, wcmd)
            x = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x[6:10] /= np.linalg.norm(x[6:10])
    return x


def scipy_rk45():
    x = x0()
    for k in range(N_TICKS):
        wcmd = np.clip(K_PWM * (PWM[k] - P.pwm_zero), 0, P.w_max)
        x = solve_ivp(lambda t, y: f(y, wcmd), (0, 0.004), x, rtol=1e-8, atol=1e-10).y[:, -1]
    return x


def quadid_run():
    return qs.simulate(T, pwm=PWM, init={"w": W0}, sensors={"ideal": True}, dt=DT)


def timeit(fn, reps):
    ts = []
    out = None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


def main():
    tq, rq = timeit(quadid_run, 7)
    tn, xn = timeit(numpy_rk4, 3)
    ts_, xs = timeit(scipy_rk45, 1)
    # quadid records the state at the start of each tick: one more tick gives the final state.
    r2 = qs.simulate(T + 0.004, pwm=np.vstack([PWM, PWM[-1:]]), init={"w": W0}, sensors={"ideal": True}, dt=DT)
    xq = np.concatenate([r2.pos[-1], r2.vel[-1], r2.quat[-1], r2.omega[-1], r2.w[-1]])
    print(f"open-loop flight of {T:g} s, RK4 dt = {DT} s ({int(T / DT)} steps)")
    print(f"  quadid (Rust)      median {tq * 1e3:9.2f} ms")
    print(f"  numpy RK4          median {tn * 1e3:9.2f} ms   ratio numpy/quadid = {tn / tq:8.1f}")
    print(f"  scipy solve_ivp    median {ts_ * 1e3:9.2f} ms   ratio scipy/quadid = {ts_ / tq:8.1f}")
    print(
        f"  max |state difference| quadid vs numpy RK4: {np.max(np.abs(xq - xn)):.3e}; vs scipy RK45: {np.max(np.abs(xq - xs)):.3e}"
    )


if __name__ == "__main__":
    main()
