"""Peer comparison of quadid's filters and ellipsoid fit, same data, same process.

Run after `.ci/dev-build`:  PYTHONPATH=python python benches/peer_filters.py [--quick] [--ellipsoid]
(`--ellipsoid`: the ellipsoid fit alone, without the filter runs before it)

Peers: `ahrs` (optional, `pip install ahrs`; not a dependency of quadid), scipy.signal.lfilter
(the complementary recursion as one linear filter per axis) and a plain numpy algebraic
ellipsoid fit, alone and with the quality figures quadid returns (residual RMS, norm spreads,
coverage). Prints the median of several repeats and the ratio peer / quadid. The pure-Python
ahrs filters are timed on a prefix of the data and scaled per sample (stated in the output).
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np
from scipy import signal

import quadid.calib as qc
import quadid.filters as qf

try:
    import ahrs.filters as af
except ImportError:  # optional peer
    af = None

QUICK = "--quick" in sys.argv
REPEATS = 3 if QUICK else 5


def median_time(fn, repeats=REPEATS):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def imu(n, seed=0):
    rng = np.random.default_rng(seed)
    gyro = 0.1 * rng.normal(size=(n, 3))
    acc = np.array([0.0, 0.0, 9.81]) + 0.3 * rng.normal(size=(n, 3))
    mag = np.array([20.0, 0.0, -40.0]) + 0.5 * rng.normal(size=(n, 3))
    return gyro, acc, mag


def lfilter_complementary(gyro, acc, ts, beta):
    """x_k = beta x_(k-1) + beta ts g_k + (1 - beta) acc_angle_k, x_0 = acc_angle_0: one lfilter per axis."""
    roll = np.arctan(acc[:, 1] / np.sqrt(acc[:, 0] ** 2 + acc[:, 2] ** 2))
    pitch = np.arctan(-acc[:, 0] / np.sqrt(acc[:, 1] ** 2 + acc[:, 2] ** 2))
    out = np.empty((len(acc), 2))
    for j, ang in enumerate((roll, pitch)):
        u = beta * ts * gyro[1:, j] + (1 - beta) * ang[1:]
        y, _ = signal.lfilter([1.0], [1.0, -beta], u, zi=[beta * ang[0]])
        out[0, j] = ang[0]
        out[1:, j] = y
    return out


def numpy_ellipsoid(x):
    """Plain algebraic fit: least squares on the 9-term quadric = 1, centre and shape."""
    D = np.column_stack(
        [
            x[:, 0] ** 2,
            x[:, 1] ** 2,
            x[:, 2] ** 2,
            2 * x[:, 1] * x[:, 2],
            2 * x[:, 0] * x[:, 2],
            2 * x[:, 0] * x[:, 1],
            2 * x[:, 0],
            2 * x[:, 1],
            2 * x[:, 2],
        ]
    )
    v, *_ = np.linalg.lstsq(D, np.ones(len(x)), rcond=None)
    Q = np.array([[v[0], v[5], v[4]], [v[5], v[1], v[3]], [v[4], v[3], v[2]]])
    c = -np.linalg.solve(Q, v[6:9])
    rho = 1 + c @ Q @ c
    w, V = np.linalg.eigh(Q / rho)
    return c, V @ np.diag(np.sqrt(w)) @ V.T


def numpy_figures(x, c, m, field_norm=1.0):
    """The quality figures quadid reports with a fit, in numpy: RMS of |corrected| - H_m, norm
    spread (std / mean) before and after, and the fraction of 100 equal-area cells (10 bands
    uniform in z times 10 longitude sectors) visited by the corrected directions."""
    h = (x - c) @ m.T
    nh = np.sqrt(np.einsum("ij,ij->i", h, h))
    nx = np.sqrt(np.einsum("ij,ij->i", x, x))
    band = np.minimum(((h[:, 2] / nh + 1.0) * 5.0).astype(int), 9)
    sector = np.minimum(((np.arctan2(h[:, 1], h[:, 0]) + np.pi) / (2 * np.pi) * 10.0).astype(int), 9)
    coverage = np.count_nonzero(np.bincount(band * 10 + sector, minlength=100)) / 100.0
    return np.sqrt(np.mean((nh - field_norm) ** 2)), nx.std() / nx.mean(), nh.std() / nh.mean(), coverage


def numpy_ellipsoid_with_figures(x):
    c, m = numpy_ellipsoid(x)
    return c, m, numpy_figures(x, c, m)


def interleaved_medians(fns, rounds):
    """Median time of each callable, the calls interleaved round by round so that a change of
    machine load hits all of them alike."""
    ts = {k: [] for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            t = time.perf_counter()
            f()
            ts[k].append(time.perf_counter() - t)
    return {k: statistics.median(v) for k, v in ts.items()}


def report(name, t_quadid, peers):
    print(f"{name}: quadid {t_quadid * 1e3:9.2f} ms")
    for pname, t, note in peers:
        print(f"    {pname:38s} {t * 1e3:10.2f} ms  ratio {t / t_quadid:8.1f}x {note}")


def filters():
    ts = 0.004
    n = 200_000 if QUICK else 1_000_000
    gyro, acc, mag = imu(n)
    ours = qf.complementary(gyro, acc, ts, beta=0.973)
    np.testing.assert_allclose(lfilter_complementary(gyro, acc, ts, 0.973), ours, rtol=1e-9, atol=1e-12)
    t_q = median_time(lambda: qf.complementary(gyro, acc, ts, beta=0.973))
    peers = [("scipy.signal.lfilter per axis", median_time(lambda: lfilter_complementary(gyro, acc, ts, 0.973)), "")]
    if af is not None:
        m = 20_000
        t = median_time(lambda: af.Complementary(gyr=gyro[:m], acc=acc[:m], frequency=1 / ts, gain=0.973), repeats=3)
        peers.append(("ahrs.filters.Complementary", t * n / m, f"(timed on {m} samples, scaled)"))
    report(f"complementary, {n} samples", t_q, peers)

    n = 20_000 if QUICK else 100_000
    g, a = gyro[:n], acc[:n]
    for name, fn, peer in (
        ("ekf", qf.ekf, "EKF"),
        ("mahony", qf.mahony, "Mahony"),
        ("madgwick", qf.madgwick, "Madgwick"),
    ):
        t_q = median_time(lambda: fn(g, a, ts))
        peers = []
        if af is not None:
            m = 5_000
            cls = getattr(af, peer)
            t = median_time(lambda: cls(gyr=g[:m], acc=a[:m], frequency=1 / ts), repeats=3)
            peers.append((f"ahrs.filters.{peer}", t * n / m, f"(timed on {m} samples, scaled)"))
        report(f"{name} (IMU), {n} samples", t_q, peers)


def ellipsoid():
    rng = np.random.default_rng(3)
    u = rng.normal(size=(10_000, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    pts = u @ np.diag([1090.0, 720.0, 1600.0]) + [6200.0, 240.0, 3500.0] + 3 * rng.normal(size=u.shape)
    # The quadid result carries residual RMS, norm spreads and coverage: the figures computed
    # in numpy from quadid's own offset and matrix must agree (same definitions).
    res = qc.magnetometer(pts, refine=False)
    fig = numpy_figures(pts, res.offset, res.matrix)
    np.testing.assert_allclose(fig[:3], [res.residual_rms, res.norm_spread_before, res.norm_spread_after], rtol=1e-9)
    assert fig[3] == res.coverage, (fig[3], res.coverage)
    # Sub-millisecond calls: many interleaved rounds for stable medians. numpy's lstsq goes
    # through BLAS, whose thread pool is slowed down badly on a loaded machine;
    # OPENBLAS_NUM_THREADS=1 gives its uncontended single-thread time.
    m = interleaved_medians(
        {
            "full": lambda: qc.magnetometer(pts),
            "alg": lambda: qc.magnetometer(pts, refine=False),
            "np": lambda: numpy_ellipsoid(pts),
            "np_fig": lambda: numpy_ellipsoid_with_figures(pts),
        },
        rounds=21 if QUICK else 61,
    )
    peers = [("numpy algebraic lstsq fit (fit only)", m["np"], ""), ("numpy fit + the same figures", m["np_fig"], "")]
    report("ellipsoid fit, 10000 points (algebraic, with figures)", m["alg"], peers)
    report("ellipsoid fit, 10000 points (full: algebraic + LM, with figures)", m["full"], peers)


def main():
    if "--ellipsoid" not in sys.argv:
        filters()
    ellipsoid()


if __name__ == "__main__":
    main()
