"""Peer comparison of the vibration kernels: quadid vs scipy / numpy on the same data, in the
same process, medians of repeated runs, reported as ratios (peer time / quadid time).

    python benches/peer_vibration.py            # all comparisons
    python benches/peer_vibration.py --quick    # fewer repeats

- Welch, 3 channels x 1 000 000 samples at 1 kHz, nperseg 4096 (Hann, 50 % overlap):
  ``scipy.signal.welch`` and a numpy ``rfft`` over ``sliding_window_view`` segments.
- Vibration strength (THESIS eq 3.33) with per-window mean, RMS, std, peak, p2p, crest factor
  and kurtosis over 10 000 000 samples x 3 axes, 5 s windows at 1 kHz: the numpy equivalent
  (reshape into windows, vectorised moments).

Both sides are checked to give the same numbers before timing.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import scipy.signal as ss

from quadid import vibration as qv


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def numpy_welch(x, fs, nperseg):
    hop = nperseg // 2
    w = ss.get_window("hann", nperseg)
    seg = np.lib.stride_tricks.sliding_window_view(x, nperseg, axis=-1)[..., ::hop, :]
    seg = seg - seg.mean(axis=-1, keepdims=True)
    p = np.abs(np.fft.rfft(seg * w, axis=-1)) ** 2
    p = p.mean(axis=-2) / (fs * (w * w).sum())
    p[..., 1:-1] *= 2
    return np.fft.rfftfreq(nperseg, 1 / fs), p


def numpy_strength(acc, fs, window):
    l = int(round(window * fs))
    nw = acc.shape[0] // l
    a = acc[: nw * l].reshape(nw, l, acc.shape[1])
    a = a - a.mean(axis=1, keepdims=True)
    m = np.sqrt((a * a).sum(axis=2))
    mean = m.mean(axis=1)
    rms = np.sqrt((m * m).mean(axis=1))
    d = m - mean[:, None]
    m2 = (d * d).mean(axis=1)
    kurt = (d**4).mean(axis=1) / m2**2
    peak, mn = m.max(axis=1), m.min(axis=1)
    return {"mean": mean, "rms": rms, "std": np.sqrt(m2), "peak": peak, "p2p": peak - mn, "crest": peak / rms, "kurtosis": kurt}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    reps = 3 if args.quick else 7
    rng = np.random.default_rng(0)
    out = {}

    fs, nperseg = 1000.0, 4096
    x = rng.standard_normal((3, 1_000_000)) + np.sin(2 * np.pi * 123.0 * np.arange(1_000_000) / fs)
    f1, p1 = qv.welch(x, fs, nperseg=nperseg)
    f2, p2 = ss.welch(x, fs, nperseg=nperseg)
    f3, p3 = numpy_welch(x, fs, nperseg)
    assert np.allclose(p1, p2, rtol=1e-10) and np.allclose(p1, p3, rtol=1e-10)
    t_q = median_time(lambda: qv.welch(x, fs, nperseg=nperseg), reps)
    t_s = median_time(lambda: ss.welch(x, fs, nperseg=nperseg), reps)
    t_n = median_time(lambda: numpy_welch(x, fs, nperseg), reps)
    out["welch_3x1e6_nperseg4096"] = {
        "quadid_s": t_q,
        "scipy_s": t_s,
        "numpy_s": t_n,
        "ratio_vs_scipy": t_s / t_q,
        "ratio_vs_numpy": t_n / t_q,
    }

    n = 10_000_000
    acc = 0.3 * rng.standard_normal((n, 3)) + np.array([0.0, 0.0, 1.0])
    s = qv.strength(acc, fs, window=5.0)
    r = numpy_strength(acc, fs, 5.0)
    for k, v in r.items():
        assert np.allclose(getattr(s, k), v, rtol=1e-9), k
    reps_s = max(3, reps // 2)
    t_q = median_time(lambda: qv.strength(acc, fs, window=5.0), reps_s)
    t_n = median_time(lambda: numpy_strength(acc, fs, 5.0), reps_s)
    # the native kernel alone, without the defensive input copy of the Python layer
    from quadid import _core

    t_k = median_time(lambda: _core.vib_strength(acc, fs, window=5.0), reps_s)
    out["strength_1e7x3_window5s"] = {
        "quadid_s": t_q,
        "kernel_s": t_k,
        "numpy_s": t_n,
        "ratio_vs_numpy": t_n / t_q,
        "ratio_kernel_vs_numpy": t_n / t_k,
    }

    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for name, d in out.items():
            ratios = ", ".join(f"{k} {v:.2f}x" for k, v in d.items() if k.startswith("ratio"))
            times = ", ".join(f"{k[:-2]} {1e3 * v:.1f} ms" for k, v in d.items() if k.endswith("_s"))
            print(f"{name}: {ratios}  ({times}, medians)")


if __name__ == "__main__":
    main()
