"""Peer comparison of batch identification, same process, medians of repeated runs, ratios
side by side (peer time / quadid time).

    python benches/peer_batch.py            # all comparisons
    python benches/peer_batch.py --quick    # fewer repeats, fewer logs
    python benches/peer_batch.py --json

1. In memory: 200 records of 20 000 samples of a fourth-order system whose poles vary by up to
   3 % from record to record; ARX(4,4,1) on each. ``qi.batch.fit_records`` with 1 and 2
   workers against a loop of ``numpy.linalg.lstsq`` on the explicit regressor (the numpy side
   builds the regressor with array slicing, so its loop is numpy, not Python, per sample).
   Both give the same parameters (checked before timing).
2. End to end from ULog files: read, roll rate-loop extraction onto a uniform grid, 70/30
   split, the 900-structure sweep na 1:10 x nb 1:10 x nk 1:9 scored by AIC, the best refitted
   and its simulation fit on the validation part. ``qi.batch.run`` (threads, 1 and 2 workers,
   catalogue writes included) against the same pipeline with pyulog and numpy (``lstsq`` on
   column subsets of the largest regressor, the sweep's common rows, as quadid does). Both
   choose the same structure on every log (checked). Logs per second stated.
3. The catalogue's overhead per log: ``os.stat`` + content hash + one log's outcome written in
   its own transaction (``Catalog._record``), median over many logs, on the same outcomes the
   batch produced.
"""

from __future__ import annotations

import os

# One BLAS thread: numpy's lstsq on tall thin matrices only loses to thread start-up and, on a
# shared 2-core machine, to oversubscription; quadid's workers are sized explicitly.
for _k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
from scipy.signal import lfilter  # noqa: E402

import quadid as qi  # noqa: E402
from quadid import _core  # noqa: E402
from quadid import batch as qb  # noqa: E402

TS = 0.004  # 250 Hz


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def interleaved(fns, repeats):
    """Median time of each of ``fns``, run in turn within every repeat: a slow spell of the
    shared machine then hits every contender alike instead of whichever ran during it."""
    ts = [[] for _ in fns]
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            ts[i].append(time.perf_counter() - t0)
    return [float(np.median(t)) for t in ts]


# -- 1. in-memory records ------------------------------------------------------------------------


def records(n_rec=200, n=20_000, seed=7):
    """A(q) y = B(q) u + e with poles r1 e^{+-j 0.3}, r2 e^{+-j 1.1}; r1 = 0.9 s, r2 = 0.7 s,
    s drawn in [0.97, 1] per record (a few per cent of pole variation)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_rec):
        s = 1.0 - 0.03 * rng.random()
        r1, r2 = 0.9 * s, 0.7 * s
        a = np.convolve([1.0, -2 * r1 * np.cos(0.3), r1 * r1], [1.0, -2 * r2 * np.cos(1.1), r2 * r2])
        b = np.array([0.0, 0.5, 0.3, -0.1, 0.05])
        u = rng.choice([-1.0, 1.0], size=n)
        e = 0.01 * (rng.random(n) - 0.5)
        y = lfilter(b, a, u) + lfilter([1.0], a, e)
        out.append((y, u))
    return out


def numpy_arx(y, u, na=4, nb=4, nk=1):
    t0 = max(na, nk + nb - 1)
    n = y.size
    cols = [-y[t0 - i : n - i] for i in range(1, na + 1)] + [u[t0 - nk - j : n - nk - j] for j in range(nb)]
    X = np.column_stack(cols)
    return np.linalg.lstsq(X, y[t0:], rcond=None)[0]


def bench_records(rep):
    recs = records()
    ref = [numpy_arx(y, u) for y, u in recs]
    got = qb.fit_records(recs, 4, 4, 1, workers=1)
    for m, r in zip(got, ref):
        np.testing.assert_allclose(m.params, r, rtol=1e-8, atol=1e-10)
    # The Rust kernel alone (no PolyModel objects built in Python).
    ys = [[y] for y, _ in recs]
    us = [[u[None, :]] for _, u in recs]
    t_np, t1, t2, k1, k2 = interleaved(
        [
            lambda: [numpy_arx(y, u) for y, u in recs],
            lambda: qb.fit_records(recs, 4, 4, 1, workers=1),
            lambda: qb.fit_records(recs, 4, 4, 1, workers=2),
            lambda: _core.batch_arx(ys, us, 4, [4], [1], True, False, 1),
            lambda: _core.batch_arx(ys, us, 4, [4], [1], True, False, 2),
        ],
        rep,
    )
    return {
        "kernel_1_worker_s": k1,
        "kernel_2_workers_s": k2,
        "ratio_numpy_over_kernel_2": t_np / k2,
        "ratio_kernel_1_over_2": k1 / k2,
        "records": len(recs),
        "samples": recs[0][0].size,
        "numpy_lstsq_s": t_np,
        "quadid_1_worker_s": t1,
        "quadid_2_workers_s": t2,
        "ratio_numpy_over_1": t_np / t1,
        "ratio_numpy_over_2": t_np / t2,
        "ratio_1_over_2": t1 / t2,
    }


# -- 2. end to end from log files ----------------------------------------------------------------


def plant(k):
    r1 = 0.95 * (1.0 - 2e-3 * (k % 7))
    a = np.convolve([1.0, -2 * r1 * np.cos(0.08), r1 * r1], [1.0, -2 * 0.6 * np.cos(0.5), 0.36])
    b0 = np.array([0.0, 0.02, 0.015])
    return a, b0 * a.sum() / b0.sum()


def write_logs(root, n_logs, n):
    paths = []
    for k in range(n_logs):
        rng = np.random.default_rng(100 + k)
        u = np.repeat(rng.choice([-0.2, 0.2], size=n), rng.integers(1, 7, size=n))[:n]
        a, b = plant(k)
        y = lfilter(b, a, u) + lfilter([1.0], a, 5e-5 * rng.standard_normal(n))
        t = 1_000_000 + 4000 * np.arange(n, dtype=np.uint64)
        uu = np.column_stack([u, 0.5 * u, 0.1 * u]).astype(np.float32)
        yy = np.column_stack([y, -0.5 * y, -0.1 * y]).astype(np.float32)
        p = os.path.join(root, f"flight_{k:03d}.ulg")
        qi.logs.write_ulog(
            p, {"vehicle_torque_setpoint": {"xyz": uu}, "vehicle_angular_velocity": {"xyz": yy}}, t, info={"sys_uuid": "bench"}
        )
        paths.append(p)
    return paths


NA, NB, NK = range(1, 11), range(1, 11), range(1, 10)


def peer_pipeline(path):
    """The same per-log job with pyulog and numpy: (na, nb, nk, fit %)."""
    from pyulog import ULog

    log = ULog(path, message_name_filter_list=["vehicle_torque_setpoint", "vehicle_angular_velocity"])
    d = {m.name: m.data for m in log.data_list}
    tu = d["vehicle_torque_setpoint"]["timestamp"].astype(np.int64)
    uu = d["vehicle_torque_setpoint"]["xyz[0]"].astype(np.float64)
    ty = d["vehicle_angular_velocity"]["timestamp"].astype(np.int64)
    yy = d["vehicle_angular_velocity"]["xyz[0]"].astype(np.float64)
    # Uniform grid at the slower median rate; input as a zero-order hold, output interpolated.
    step = max(np.median(np.diff(tu)), np.median(np.diff(ty)))
    t0, t1 = max(tu[0], ty[0]), min(tu[-1], ty[-1])
    grid = t0 + step * np.arange(int((t1 - t0) // step) + 1)
    u = uu[np.searchsorted(tu, grid, side="right") - 1]
    y = np.interp(grid, ty, yy)
    ne = int(round(0.7 * y.size))
    ye, ue, yv, uv = y[:ne], u[:ne], y[ne:], u[ne:]
    # Largest regressor once, on the sweep's common rows; every structure a column subset.
    tc = max(max(NA), max(NK) + max(NB) - 1)
    n = ye.size
    ycols = np.column_stack([-ye[tc - i : n - i] for i in range(1, max(NA) + 1)])
    lag_max = max(NK) + max(NB) - 1
    ucols = np.column_stack([ue[tc - j : n - j] for j in range(0, lag_max + 1)])
    target = ye[tc:]
    nobs = target.size
    best = None
    for na in NA:
        for nb in NB:
            for nk in NK:
                X = np.hstack([ycols[:, :na], ucols[:, nk : nk + nb]])
                th, res, rank, _ = np.linalg.lstsq(X, target, rcond=None)
                r = target - X @ th
                v = float(r @ r) / nobs
                aic = nobs * np.log(v) + 2 * (na + nb)
                if best is None or aic < best[0]:
                    best = (aic, na, nb, nk)
    _, na, nb, nk = best
    th = numpy_arx(ye, ue, na, nb, nk)
    a = np.r_[1.0, th[:na]]
    b = np.r_[np.zeros(nk), th[na:]]
    ysim = lfilter(b, a, uv)
    fit = 100 * (1 - np.linalg.norm(yv - ysim) / np.linalg.norm(yv - yv.mean()))
    return na, nb, nk, float(fit)


def bench_end_to_end(n_logs, n, rep):
    root = tempfile.mkdtemp(prefix="peer_batch_")
    try:
        paths = write_logs(root, n_logs, n)
        spec = qb.Spec(axes=["roll"], na=NA, nb=NB, nk=NK, split=0.7, resid=False)
        cat = os.path.join(root, "c.sqlite")

        def run_q(w):
            for suffix in ("", "-wal", "-shm"):
                if os.path.exists(cat + suffix):
                    os.remove(cat + suffix)
            return qb.run(paths, spec, catalog=cat, workers=w, engine="threads", progress=False)

        res = run_q(2)
        assert res.n_done == n_logs, res.failures
        rows = {r["path"]: r for r in res.rows()}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            peer = {p: peer_pipeline(p) for p in paths}
        same = sum((rows[p]["na"], rows[p]["nb"], rows[p]["nk"]) == peer[p][:3] for p in paths)
        t_peer = median_time(lambda: [peer_pipeline(p) for p in paths], max(1, rep // 2))
        t1 = median_time(lambda: run_q(1), rep)
        t2 = median_time(lambda: run_q(2), rep)
        # 3. the catalogue's own cost per log, on the outcomes this batch produced.
        out = {p: qb.identify_log(p, {k: v for k, v in spec.to_dict().items() if k not in ("job", "schema")}) for p in paths[:5]}
        c = qb.Catalog(os.path.join(root, "overhead.sqlite"))
        run_id = c._begin_run(spec, "threads", 1, 0)
        spec_hash = spec.hash  # computed once per batch, as run() does
        per = []
        for i in range(300):
            p = paths[i % len(paths)]
            o = out[paths[i % 5]]
            t0 = time.perf_counter()
            st = os.stat(p)
            h = qb._hash_file(p) + f"-{i}"
            c._record(run_id, spec_hash, f"{p}#{i}", (st.st_size, st.st_mtime_ns), h, o)
            per.append(time.perf_counter() - t0)
        c.close()
        size = float(np.mean([os.path.getsize(p) for p in paths]))
        return {
            "logs": n_logs,
            "samples_per_log": n,
            "log_bytes": size,
            "structures": len(NA) * len(NB) * len(NK),
            "same_structure": f"{same}/{n_logs}",
            "peer_s": t_peer,
            "quadid_1_worker_s": t1,
            "quadid_2_workers_s": t2,
            "peer_logs_per_s": n_logs / t_peer,
            "quadid_1_logs_per_s": n_logs / t1,
            "quadid_2_logs_per_s": n_logs / t2,
            "ratio_peer_over_1": t_peer / t1,
            "ratio_peer_over_2": t_peer / t2,
            "catalog_ms_per_log_median": 1e3 * float(np.median(per)),
            "catalog_ms_per_log_p90": 1e3 * float(np.quantile(per, 0.9)),
        }
    finally:
        shutil.rmtree(root, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rep = 3 if a.quick else 7
    r1 = bench_records(rep)
    r2 = bench_end_to_end(8 if a.quick else 20, 15_000, 3 if a.quick else 5)
    if a.json:
        print(json.dumps({"records": r1, "end_to_end": r2}, indent=1))
        return
    print(f"ARX(4,4,1) on {r1['records']} records x {r1['samples']} samples (median s):")
    print(
        f"  numpy lstsq loop {r1['numpy_lstsq_s']:.3f}  quadid 1 worker {r1['quadid_1_worker_s']:.4f}  2 workers {r1['quadid_2_workers_s']:.4f}"
    )
    print(
        f"  ratios: numpy/quadid(1) {r1['ratio_numpy_over_1']:.1f}x  numpy/quadid(2) {r1['ratio_numpy_over_2']:.1f}x  "
        f"quadid 1/2 workers {r1['ratio_1_over_2']:.2f}x"
    )
    print(
        f"  Rust kernel alone: 1 worker {r1['kernel_1_worker_s']:.4f}  2 workers {r1['kernel_2_workers_s']:.4f}  "
        f"numpy/kernel(2) {r1['ratio_numpy_over_kernel_2']:.1f}x  kernel 1/2 workers {r1['ratio_kernel_1_over_2']:.2f}x"
    )
    print(
        f"End to end, {r2['logs']} ULogs x {r2['samples_per_log']} samples, {r2['structures']} structures (same structure chosen: {r2['same_structure']}):"
    )
    print(
        f"  pyulog+numpy {r2['peer_logs_per_s']:.2f} logs/s  quadid 1 worker {r2['quadid_1_logs_per_s']:.1f} logs/s  "
        f"2 workers {r2['quadid_2_logs_per_s']:.1f} logs/s"
    )
    print(f"  ratios: peer/quadid(1) {r2['ratio_peer_over_1']:.1f}x  peer/quadid(2) {r2['ratio_peer_over_2']:.1f}x")
    print(
        f"Catalogue overhead per log (stat + hash + one transaction): median {r2['catalog_ms_per_log_median']:.3f} ms, p90 {r2['catalog_ms_per_log_p90']:.3f} ms"
    )


if __name__ == "__main__":
    main()
