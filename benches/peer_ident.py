"""Peer comparison of the identification kernels: quadid vs plain numpy on the same data, in
the same process, medians of repeated runs, reported as ratios.

    python benches/peer_ident.py            # all three comparisons
    python benches/peer_ident.py --quick    # fewer repeats

numpy reference: the regressor built with numpy slicing and ``numpy.linalg.lstsq``; for the
sweep, that loop over every structure (the way a script without quadid does it).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np

import quadid as qi


def data(n: int, seed: int = 1):
    a, b = qi.sim.thesis_arx10105()
    rng = np.random.default_rng(seed)
    u = 20.0 * np.sign(rng.standard_normal(n // 8 + 1)).repeat(8)[:n]
    y = qi.PolyModel(a, b, 0.004, na=10, nb=[10], nk=[5]).simulate(u) + 0.05 * rng.standard_normal(n)
    return y, u


def numpy_arx(y, u, na, nb, nk, t0=None):
    if t0 is None:
        t0 = max(na, nk + nb - 1)
    n = len(y)
    cols = [-y[t0 - i : n - i] for i in range(1, na + 1)] + [u[t0 - l : n - l] for l in range(nk, nk + nb)]
    X = np.column_stack(cols)
    theta, rss, *_ = np.linalg.lstsq(X, y[t0:], rcond=None)
    return theta, rss[0], X.shape[0]


def median_time(f, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def bench_arx(repeats):
    y, u = data(100_000)
    d = qi.IdData(y, u, 0.004)
    m = qi.arx(d, 10, 10, 5)
    th, _, _ = numpy_arx(y, u, 10, 10, 5)
    rel = float(np.max(np.abs(m.params - th) / np.maximum(np.abs(th), 1e-12)))
    tq = median_time(lambda: qi.arx(d, 10, 10, 5), repeats)
    tn = median_time(lambda: numpy_arx(y, u, 10, 10, 5), repeats)
    return {"case": "ARX(10,10,5), N=100000", "quadid_s": tq, "numpy_s": tn, "ratio": tn / tq, "max_rel_param_diff": rel}


def bench_sweep(repeats):
    y, u = data(10_000, seed=2)
    d = qi.IdData(y, u, 0.004)
    grid = dict(na=range(1, 11), nb=range(1, 11), nk=range(1, 10))

    def numpy_loop():
        t0 = max(10, 9 + 10 - 1)
        best = None
        for na in grid["na"]:
            for nb in grid["nb"]:
                for nk in grid["nk"]:
                    _, rss, n = numpy_arx(y, u, na, nb, nk, t0=t0)
                    p = na + nb
                    aic = n * np.log(rss / n) + 2 * p + n * (np.log(2 * np.pi) + 1)
                    if best is None or aic < best[0]:
                        best = (aic, na, nb, nk)
        return best

    sw = qi.arx_sweep(d, **grid)
    ref = numpy_loop()
    same = (sw.best.na, sw.best.nb, sw.best.nk) == ref[1:]
    tq = median_time(lambda: qi.arx_sweep(d, **grid), repeats)
    tn = median_time(numpy_loop, max(1, repeats // 3))
    return {
        "case": "sweep 900 structures, N=10000",
        "quadid_s": tq,
        "numpy_s": tn,
        "ratio": tn / tq,
        "same_best": same,
        "best": [sw.best.na, sw.best.nb, sw.best.nk],
    }


_MEM_CHILD = r"""
import resource, numpy as np, quadid as qi, sys
n = 1_000_000
rng = np.random.default_rng(0)
u = np.sign(rng.standard_normal(n)); y = np.cumsum(u) * 0.01 + rng.standard_normal(n)
d = qi.IdData(y, u, 0.004)
qi.arx_sweep(qi.IdData(y[:5000], u[:5000], 0.004), na=[1], nb=[1], nk=[1])  # warm up allocator and code
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
qi.arx_sweep(d, na=range(1, 11), nb=range(1, 11), nk=range(1, 10))
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print((peak - base) * 1024, y.nbytes + u.nbytes)
"""


def bench_memory():
    out = subprocess.run([sys.executable, "-c", _MEM_CHILD], capture_output=True, text=True, check=True).stdout.split()
    extra, inputs = int(out[0]), int(out[1])
    return {
        "case": "sweep 900 structures, N=1000000: peak extra memory",
        "extra_bytes": extra,
        "input_bytes": inputs,
        "ratio_to_inputs": extra / inputs,
        "regressor_bytes_if_materialised": 1_000_000 * 20 * 8,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    reps = 3 if args.quick else 9
    results = [bench_arx(reps), bench_sweep(reps), bench_memory()]
    if args.json:
        print(json.dumps(results, indent=1))
        return
    for r in results:
        if "ratio" in r:
            extra = (
                f"max rel param diff {r['max_rel_param_diff']:.1e}"
                if "max_rel_param_diff" in r
                else f"same best structure: {r['same_best']} {r['best']}"
            )
            print(
                f"{r['case']:<34} quadid {r['quadid_s'] * 1e3:9.2f} ms   numpy {r['numpy_s'] * 1e3:10.2f} ms   ratio {r['ratio']:7.1f}x   {extra}"
            )
        else:
            print(
                f"{r['case']:<34} extra {r['extra_bytes'] / 2**20:.1f} MiB = {r['ratio_to_inputs']:.2f} x inputs "
                f"({r['input_bytes'] / 2**20:.1f} MiB); a materialised regressor would be {r['regressor_bytes_if_materialised'] / 2**20:.0f} MiB"
            )


if __name__ == "__main__":
    main()
