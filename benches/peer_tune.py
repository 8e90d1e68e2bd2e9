"""Peer comparison for quadid.tune: the thesis' GA run (population 25, 20 generations, 10 s of
the 250 Hz cascade on ARX10105 per evaluation, ITAE_C1 + ITAE_C2) with quadid against PyGAD
driving a numpy/Python simulation of the same loop, in the same process on the same data.
Also one closed-loop evaluation against the same Python loop and against python-control's
forced_response of the closed-loop transfer function. Prints medians of several repeats and
the ratios.

    PYTHONPATH=python python benches/peer_tune.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import quadid._core as core
from quadid import tune
from quadid.sim import thesis_arx10105

TS = 0.004
N = 2501  # 10 s at 250 Hz
BOUNDS = [(0.1, 10.0), (0.01, 3.0), (0.0, 1.0), (0.0, 0.1)]


def python_loop_itae(a, b, ts, r, g):
    """The cascade of quadid.tune written as a plain numpy/Python loop (eq 4.25, G1, sign)."""
    c1_kp, kp, ki, kd = g
    kid, kdd = ki * ts, kd / ts
    sign = np.sign(b.sum() / a.sum())
    na, nb = len(a) - 1, len(b)
    ar = a[1:]
    n = len(r)
    rate = np.zeros(n)
    u = np.zeros(n)
    angle = 0.0
    integ = 0.0
    e_prev = 0.0
    j1 = j2 = 0.0
    first1 = first2 = 0.0
    for k in range(n):
        y = 0.0
        m = min(na, k)
        if m:
            y -= float(np.dot(ar[:m], rate[k - 1 :: -1][:m]))
        m = min(nb, k + 1)
        if m > 1:
            y += float(np.dot(b[1:m], u[k - 1 :: -1][: m - 1]))
        angle += ts * y
        e1 = r[k] - angle
        rr = c1_kp * e1
        e2 = rr - y
        integ += e2
        de = 0.0 if k == 0 else e2 - e_prev
        e_prev = e2
        c = kp * e2 + kid * integ + kdd * de
        rate[k] = y
        u[k] = sign * c
        if abs(y) > 1e8:
            return None
        t = k * ts
        f1, f2 = t * abs(e1), t * abs(e2)
        if k == 0:
            first1, first2 = f1, f2
        j1 += f1
        j2 += f2
    return ts * (j1 - 0.5 * (first1 + f1)) + ts * (j2 - 0.5 * (first2 + f2))


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    a, b = thesis_arx10105()
    r = core.cascade_reference("square", N, TS, amplitude=1.0, period=5.0)
    g = [5.0, 1.3, 0.01, 0.025]

    # Same number from both simulations.
    j_q = core.cascade_objective(a[1:], b, TS, "cascade", g, r)
    j_p = python_loop_itae(a, b, TS, r, g)
    print(f"ITAE of the identification gains: quadid {j_q:.12g}, python loop {j_p:.12g} (rel diff {abs(j_q - j_p) / j_q:.1e})")

    rows = []
    t_q = median_time(lambda: [core.cascade_objective(a[1:], b, TS, "cascade", g, r) for _ in range(100)], args.repeats) / 100
    t_p = median_time(lambda: python_loop_itae(a, b, TS, r, g), args.repeats)
    rows.append(("one evaluation (10 s, 250 Hz)", "numpy/python loop", t_q, t_p))
    try:
        import control

        z = control.tf([1, 0], [1], TS)
        P = -control.tf(b, np.pad(a, (0, len(b) - len(a))), TS)

        def pc_eval():
            C2 = g[1] + g[2] * TS * z / (z - 1) + (g[3] / TS) * (z - 1) / z
            T2 = control.feedback(C2 * P, 1)
            T = control.feedback(g[0] * TS * z / (z - 1) * T2, 1)
            y = control.forced_response(T, np.arange(N) * TS, r).outputs
            t = np.arange(N) * TS
            return np.trapezoid(t * np.abs(r - y), t)

        t_c = median_time(pc_eval, args.repeats)
        rows.append(("one evaluation (10 s, 250 Hz)", "python-control forced_response (angle loop only)", t_q, t_c))
    except ImportError:  # pragma: no cover
        pass

    t_ga_q = median_time(lambda: tune.pid_cascade((a, b, TS), seed=1, margins=False), args.repeats)
    try:
        import pygad

        def pygad_run():
            def fitness(ga, sol, idx):
                j = python_loop_itae(a, b, TS, r, sol)
                return -1e12 if j is None else -j

            ga = pygad.GA(
                num_generations=20,
                num_parents_mating=10,
                sol_per_pop=25,
                num_genes=4,
                fitness_func=fitness,
                gene_space=[{"low": lo, "high": hi} for lo, hi in BOUNDS],
                random_seed=1,
                keep_elitism=2,
                parent_selection_type="tournament",
                K_tournament=3,
                crossover_type="single_point",
                mutation_type="random",
                mutation_percent_genes=25,
                suppress_warnings=True,
            )
            ga.run()
            return ga.best_solution()

        reps = max(1, min(args.repeats, 2))
        t_ga_p = median_time(pygad_run, reps)
        rows.append(("thesis GA run (pop 25, 20 generations)", f"PyGAD {pygad.__version__} + numpy/python loop", t_ga_q, t_ga_p))
    except ImportError:
        print("PyGAD is not installed: pip install pygad (GA comparison skipped)")

    print(f"\n{'task':42s} {'peer':52s} {'quadid':>10s} {'peer':>10s} {'ratio':>9s}")
    for task, peer, tq, tp in rows:
        print(f"{task:42s} {peer:52s} {tq * 1e3:8.3f}ms {tp * 1e3:8.1f}ms {tp / tq:8.0f}x")


if __name__ == "__main__":
    main()
