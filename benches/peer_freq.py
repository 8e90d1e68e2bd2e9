"""Peer comparison of the frequency-domain kernels: quadid vs python-control and plain numpy on
the same model and data, in the same process, medians of repeated runs, reported as ratios.

    python benches/peer_freq.py            # all comparisons
    python benches/peer_freq.py --quick    # fewer repeats

- Response of the thesis' ARX10105 model on 1000 log-spaced frequencies: python-control's
  ``frequency_response`` of the same discrete transfer function (no band), and a numpy
  evaluation of the response with its first-order band (the Jacobian of ``B / A`` written
  out, propagated as ``J P J^T``) against ``qi.freqresp`` with its band.
- Blackman-Tukey ``spa`` on N = 10 000 (gamma = 30, 128 frequencies): the covariances by
  dot products over the ``gamma`` lags, the lag-windowed sums by a matrix product.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

import quadid as qi
from quadid import ident

TS = 0.004


def median_time(f, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def model():
    a, b = qi.sim.thesis_arx10105()
    d = 20
    cov = 1e-6 * (np.eye(d) + 0.1 * np.ones((d, d)))
    return qi.PolyModel(a, b, TS, na=10, nb=[10], nk=[5], cov=cov)


def numpy_band(m, w):
    """G = B(x) / A(x), x = exp(-i w ts); dG/da_k = -G x^k / A, dG/db_l = x^l / A."""
    x = np.exp(-1j * w * TS)
    a = np.asarray(m.a)
    b = np.asarray(m.b).reshape(-1)
    pa = np.polyval(a[::-1], x)
    g = np.polyval(b[::-1], x) / pa
    na, nk, nb = 10, 5, 10
    ja = -(g / pa)[None, :] * x[None, :] ** np.arange(1, na + 1)[:, None]
    jb = (1.0 / pa)[None, :] * x[None, :] ** np.arange(nk, nk + nb)[:, None]
    j = np.vstack([ja, jb])
    vr = np.einsum("iw,ij,jw->w", j.real, m.cov, j.real)
    vi = np.einsum("iw,ij,jw->w", j.imag, m.cov, j.imag)
    cri = np.einsum("iw,ij,jw->w", j.real, m.cov, j.imag)
    m2 = np.abs(g) ** 2
    sm = np.sqrt((g.real**2 * vr + 2 * g.real * g.imag * cri + g.imag**2 * vi) / m2)
    return g, sm


def bench_response(repeats):
    import control

    m = model()
    # up to just below Nyquist: python-control warns about a point that rounds above it
    w = np.logspace(math.log10(math.pi / TS) - 3.0, math.log10(0.999 * math.pi / TS), 1000)
    tf = m.to_control()
    fr = m.freqresp(w)
    g_ref = np.asarray(control.frequency_response(tf, w).complex).reshape(-1)
    g_np, sm_np = numpy_band(m, w)
    diff = float(np.max(np.abs(fr.response - g_ref) / np.abs(g_ref)))
    diff_band = float(np.max(np.abs(fr.sd_mag - sm_np) / sm_np))
    tq_plain = median_time(lambda: ident._model_response(m, ident._norm_w(w, TS), False), repeats)
    tq = median_time(lambda: m.freqresp(w), repeats)
    tc = median_time(lambda: control.frequency_response(tf, w), repeats)
    tn = median_time(lambda: numpy_band(m, w), repeats)
    return [
        {
            "case": "ARX10105 response, 1000 freqs",
            "quadid_s": tq_plain,
            "peer": "python-control",
            "peer_s": tc,
            "ratio": tc / tq_plain,
            "max_rel_diff": diff,
        },
        {
            "case": "ARX10105 response + band, 1000",
            "quadid_s": tq,
            "peer": "numpy",
            "peer_s": tn,
            "ratio": tn / tq,
            "max_rel_diff": diff_band,
        },
    ]


def numpy_spa(y, u, wn, gamma):
    """Phi_xz(w) = sum_{|tau| < gamma} W(tau) R_xz(tau) e^{-i w tau}, Hann lag window."""
    n = y.size
    y = y - y.mean()
    u = u - u.mean()
    lags = np.arange(-gamma + 1, gamma)
    win = 0.5 * (1 + np.cos(np.pi * np.abs(lags) / gamma))

    def r(x, z):
        # R_xz(tau) = (1/N) sum_t x(t + tau) z(t) for |tau| < gamma only (not the full correlation)
        pos = np.array([x[t:] @ z[: n - t] for t in range(gamma)]) / n
        neg = np.array([z[t:] @ x[: n - t] for t in range(1, gamma)]) / n
        return np.concatenate([neg[::-1], pos])

    e = np.exp(-1j * np.outer(wn, lags))
    phi_yu = e @ (win * r(y, u))
    phi_uu = (e @ (win * r(u, u))).real
    return phi_yu / phi_uu


def bench_spa(repeats):
    a, b = qi.sim.thesis_arx10105()
    rng = np.random.default_rng(4)
    n = 10_000
    u = 20.0 * np.sign(rng.standard_normal(n // 8 + 1)).repeat(8)[:n]
    y = qi.PolyModel(a, b, TS, na=10, nb=[10], nk=[5]).simulate(u) + 0.05 * rng.standard_normal(n)
    d = qi.IdData(y, u, TS)
    w = np.linspace(math.pi / TS / 128, math.pi / TS, 128)
    fr = ident.spa(d, gamma=30, w=w)
    ref = numpy_spa(y, u, w * TS, 30)
    diff = float(np.max(np.abs(fr.response - ref) / np.abs(ref)))
    tq = median_time(lambda: ident.spa(d, gamma=30, w=w), repeats)
    tn = median_time(lambda: numpy_spa(y, u, w * TS, 30), repeats)
    return [
        {
            "case": "spa N=10000, gamma 30, 128 freqs",
            "quadid_s": tq,
            "peer": "numpy",
            "peer_s": tn,
            "ratio": tn / tq,
            "max_rel_diff": diff,
        }
    ]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    reps = 5 if args.quick else 21
    results = bench_response(reps) + bench_spa(reps)
    if args.json:
        print(json.dumps(results, indent=1))
        return
    for r in results:
        print(
            f"{r['case']:<34} quadid {r['quadid_s'] * 1e3:8.3f} ms   {r['peer']:<14} {r['peer_s'] * 1e3:8.3f} ms   "
            f"ratio {r['ratio']:6.1f}x   max rel diff {r['max_rel_diff']:.1e}"
        )


if __name__ == "__main__":
    main()
