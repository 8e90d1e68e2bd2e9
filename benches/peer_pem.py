"""Peer comparison of the prediction-error fits: quadid vs a numpy + scipy ``least_squares``
PEM of the same criterion (and SIPPY's ARMAX, PyPI ``sippy-unipi``, where it is installed), on the same data, in the
same process, medians of repeated runs, reported as ratios.

    python benches/peer_pem.py            # ARMAX(3,3,3,1) on N = 10000, ARMAX sweep of 100 structures
    python benches/peer_pem.py --quick    # fewer repeats

scipy reference: the one-step errors ``e = (A y - B u) / C`` from rest by ``scipy.signal.lfilter``
over the same rows ``t >= t0``, minimised by ``scipy.optimize.least_squares`` (method "lm",
finite-difference Jacobian). Two rows: the complete numpy + scipy PEM, which computes its own
Hannan-Rissanen start with numpy (``numpy_init``, the recipe quadid uses) and then minimises,
against the complete quadid fit; and ``least_squares`` alone started from quadid's own initial
estimate (the peer then skips the start quadid's time includes). Both reach the same minimum
(the parameter differences are printed).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

import quadid as qi


def data(n: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    u = np.sign(rng.standard_normal(n))
    e = 0.3 * rng.standard_normal(n)
    a, b, c = [1, -1.5, 0.7, -0.1], [0, 1.0, 0.5, 0.2], [1, -0.5, 0.2, 0.1]
    y = lfilter(b, a, u) + lfilter(c, a, e)
    return y, u


def armax_errors(th, y, u, na, nb, nc, nk, t0):
    """One-step errors ``e = (A y - B u) / C`` from rest, rows ``t >= t0``."""
    a = np.r_[1.0, th[:na]]
    b = np.r_[np.zeros(nk), th[na : na + nb]]
    c = np.r_[1.0, th[na + nb :]]
    return lfilter([1.0], c, lfilter(a, [1.0], y) - lfilter(b, [1.0], u))[t0:]


def numpy_init(y, u, na, nb, nc, nk):
    """The Hannan-Rissanen start a complete numpy PEM computes for itself (the recipe quadid
    uses): innovations ``ehat`` of a high-order ARX model (``nh = min(2 (na + nc) + 4, 30)``
    lags of y and u, lstsq), then the regression ``y - ehat = -A' y + B u + (C - 1) ehat`` by
    lstsq, and the roots of C outside the unit circle reflected inside."""
    n = y.size
    nh = min(2 * (na + nc) + 4, 30)
    X = np.column_stack([-y[nh - k : n - k] for k in range(1, nh + 1)] + [u[nh - j : n - j] for j in range(nh)])
    e = np.zeros(n)
    e[nh:] = y[nh:] - X @ np.linalg.lstsq(X, y[nh:], rcond=None)[0]
    t1 = max(na, nk + nb - 1, nc, nh)
    cols = (
        [-y[t1 - k : n - k] for k in range(1, na + 1)]
        + [u[t1 - nk - j : n - nk - j] for j in range(nb)]
        + [e[t1 - k : n - k] for k in range(1, nc + 1)]
    )
    th = np.linalg.lstsq(np.column_stack(cols), y[t1:] - e[t1:], rcond=None)[0]
    r = np.roots(np.r_[1.0, th[na + nb :]])
    r = np.where(np.abs(r) > 1.0, 1.0 / np.conj(r), r)
    th[na + nb :] = np.real(np.poly(r))[1:]
    return th


def numpy_pem(y, u, na, nb, nc, nk, t0):
    """A complete numpy + scipy ARMAX PEM: its own start, then ``least_squares``."""
    return scipy_armax(y, u, na, nb, nc, nk, numpy_init(y, u, na, nb, nc, nk), t0)


def scipy_armax(y, u, na, nb, nc, nk, x0, t0):
    return least_squares(
        lambda th: armax_errors(th, y, u, na, nb, nc, nk, t0), x0, method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12
    ).x


def _sippy():
    """SIPPY's ``system_identification`` (PyPI ``sippy-unipi``; the PyPI name ``sippy`` is an
    unrelated SIP stack), or None."""
    for mod in ("sippy_unipi", "sippy"):
        try:
            m = __import__(mod)
        except ImportError:
            continue
        f = getattr(m, "system_identification", None)
        if f is not None:
            return f
    return None


def _sippy_params(model):
    """[a1..a3, b1..b3, c1..c3] of SIPPY's SISO ARMAX result."""
    den = np.ravel(np.asarray(model.DENOMINATOR[0][0], dtype=float))
    num = np.ravel(np.asarray(model.NUMERATOR[0][0], dtype=float))
    numh = np.ravel(np.asarray(model.NUMERATOR_H[0][0], dtype=float))
    return np.r_[den[1:4], num[:3], numh[1:4]]


def median_time(f, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def bench_armax(repeats):
    y, u = data(10_000)
    d = qi.IdData(y, u, 0.01)
    m = qi.armax(d, 3, 3, 3, 1)
    x0 = np.asarray(m.info["init_params"])
    th = scipy_armax(y, u, 3, 3, 3, 1, x0, m.t0)
    rel = float(np.max(np.abs(m.params - th) / np.maximum(np.abs(th), 1e-12)))
    th_full = numpy_pem(y, u, 3, 3, 3, 1, m.t0)
    rel_full = float(np.max(np.abs(m.params - th_full) / np.maximum(np.abs(th_full), 1e-12)))
    tq = median_time(lambda: qi.armax(d, 3, 3, 3, 1), repeats)
    ts = median_time(lambda: scipy_armax(y, u, 3, 3, 3, 1, x0, m.t0), max(1, repeats // 3))
    tf = median_time(lambda: numpy_pem(y, u, 3, 3, 3, 1, m.t0), max(1, repeats // 3))
    out = {
        "case": "ARMAX(3,3,3,1), N=10000",
        "quadid_s": tq,
        "scipy_s": ts,
        "ratio": ts / tq,
        "max_rel_param_diff": rel,
        "numpy_pem_s": tf,
        "ratio_numpy_pem": tf / tq,
        "max_rel_param_diff_numpy_pem": rel_full,
    }
    sid = _sippy()
    if sid is None:
        out["sippy_s"] = None
    else:
        # SIPPY's ARMAX (iterative linear least squares, its default): its delay counts the
        # samples beyond the one-sample lag, so nk = 1 is its delay 0.
        def run_sippy():
            return sid(y, u, "ARMAX", ARMAX_orders=[3, 3, 3, 0], max_iterations=100)

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tsp = median_time(run_sippy, 1)
            ms = run_sippy()
        th_s = _sippy_params(ms)
        out["sippy_s"] = tsp
        out["ratio_sippy"] = tsp / tq
        out["sippy_loss_ratio"] = float(np.mean(armax_errors(th_s, y, u, 3, 3, 3, 1, m.t0) ** 2)) / m.noise_variance
    return out


def bench_sweep(repeats):
    y, u = data(10_000, 2)
    d = qi.IdData(y, u, 0.01)
    grid = dict(na=range(1, 6), nb=range(1, 6), nc=range(1, 5), nk=[1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = median_time(lambda: qi.pem_sweep(d, None, "armax", **grid), repeats)
        sw = qi.pem_sweep(d, None, "armax", **grid)
    return {"case": "ARMAX sweep, 100 structures, N=10000", "quadid_s": t, "structures": len(sw.table), "best": sw.best._orders()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    reps = 3 if args.quick else 9
    results = [bench_armax(reps), bench_sweep(max(1, reps // 3))]
    if args.json:
        print(json.dumps(results, indent=1))
        return
    r = results[0]
    print(
        f"{r['case']:<38} quadid {r['quadid_s'] * 1e3:9.2f} ms   numpy+scipy PEM (own start) {r['numpy_pem_s'] * 1e3:10.2f} ms   "
        f"ratio {r['ratio_numpy_pem']:7.1f}x   max rel param diff {r['max_rel_param_diff_numpy_pem']:.1e}"
    )
    print(
        f"{'  scipy least_squares from quadid start':<38} {'':6} {'':9}      scipy {r['scipy_s'] * 1e3:10.2f} ms   "
        f"ratio {r['ratio']:7.1f}x   max rel param diff {r['max_rel_param_diff']:.1e}"
    )
    if r.get("sippy_s") is None:
        print("SIPPY is not installed: no SIPPY comparison")
    else:
        print(
            f"{'SIPPY ARMAX (ILLS)':<38} {r['sippy_s'] * 1e3:10.2f} ms   ratio {r['ratio_sippy']:7.1f}x   "
            f"its criterion / quadid's {r['sippy_loss_ratio']:.4f}"
        )
    s = results[1]
    print(f"{s['case']:<38} quadid {s['quadid_s'] * 1e3:9.2f} ms   ({s['structures']} structures, best {s['best']})")


if __name__ == "__main__":
    main()
