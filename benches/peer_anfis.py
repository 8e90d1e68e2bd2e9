"""Independent numpy implementation of Jang's hybrid learning (the algorithm of quadid.anfis)
and the side-by-side benchmark against quadid (and xanfis where installed).

Owns: the reference implementation the tests compare quadid.anfis against (grid premises,
least-squares consequents by numpy.linalg.lstsq on the materialised regressor, the premise
gradient by vectorised numpy, Jang's step-size rule, the checking set), and the timing run.
Leaves to others: everything it checks (quadid.anfis).

Run ``python3 benches/peer_anfis.py`` (with ``PYTHONPATH=python``): 3 inputs x 2 Gaussian MFs
(8 rules), 10 000 samples, 100 epochs; prints the times, their ratios and the final training
RMSEs, then the input selection over 10 candidates (SFS to 3 inputs) on 10 000 samples.
xanfis, when importable (or through the interpreter named by ``QUADID_XANFIS_PYTHON``), is
trained on the same data for the same number of epochs with its own (gradient) training.
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np


def grid_premises(x: np.ndarray, n_mfs: Sequence[int]) -> Tuple[List[np.ndarray], np.ndarray]:
    """Gaussian MFs ``[c, sigma]`` evenly spread over each column's range, neighbours crossing at
    0.5 (``sigma = (h/2)/sqrt(ln 2)``), rules every combination with the last input fastest."""
    mfs = []
    for i, m in enumerate(n_mfs):
        lo, hi = float(x[:, i].min()), float(x[:, i].max())
        h = (hi - lo) / (m - 1) if m > 1 else hi - lo
        cs = [lo + j * h for j in range(m)] if m > 1 else [0.5 * (lo + hi)]
        mfs.append(np.array([[c, 0.5 * h / np.sqrt(np.log(2.0))] for c in cs]))
    rules = np.array(list(itertools.product(*[range(m) for m in n_mfs])), dtype=int)
    return mfs, rules


def strengths(x: np.ndarray, mfs: List[np.ndarray], rules: np.ndarray) -> np.ndarray:
    """Normalised firing strengths (N, R), formed from log MF values shifted by their maximum."""
    logw = np.zeros((x.shape[0], rules.shape[0]))
    for i, m in enumerate(mfs):
        lm = -(((x[:, i : i + 1] - m[:, 0]) / m[:, 1]) ** 2)  # (N, n_mfs)
        logw += lm[:, rules[:, i]]
    logw -= logw.max(axis=1, keepdims=True)
    w = np.exp(logw)
    return w / w.sum(axis=1, keepdims=True)


def regressor(x: np.ndarray, wbar: np.ndarray) -> np.ndarray:
    """Rows ``[wbar_r x^T, wbar_r]_r`` (N, R (n + 1))."""
    xt = np.hstack([x, np.ones((x.shape[0], 1))])
    return (wbar[:, :, None] * xt[:, None, :]).reshape(x.shape[0], -1)


def lstsq_consequents(x: np.ndarray, y: np.ndarray, mfs: List[np.ndarray], rules: np.ndarray) -> np.ndarray:
    phi = regressor(x, strengths(x, mfs, rules))
    c, *_ = np.linalg.lstsq(phi, y, rcond=None)
    return c.reshape(rules.shape[0], x.shape[1] + 1)


def predict(x: np.ndarray, mfs: List[np.ndarray], rules: np.ndarray, cons: np.ndarray) -> np.ndarray:
    wbar = strengths(x, mfs, rules)
    f = x @ cons[:, :-1].T + cons[:, -1]
    return (wbar * f).sum(axis=1)


def hybrid(
    x: np.ndarray,
    y: np.ndarray,
    mfs: List[np.ndarray],
    rules: np.ndarray,
    epochs: int,
    step: float = 0.01,
    check: Optional[Tuple[np.ndarray, np.ndarray]] = None,
    grow: float = 1.1,
    shrink: float = 0.9,
) -> Dict[str, object]:
    """Jang's hybrid learning: consequents by least squares, then one normalised gradient step of
    length ``step`` on the premises; step grown after four decreases of the training RMSE,
    shrunk after two oscillations; widths floored at 1e-3 of the range, centres kept within one
    range of the data. Returns the history and the parameters of the best epoch."""
    mfs = [m.copy() for m in mfs]
    lo, hi = x.min(axis=0), x.max(axis=0)
    rng = hi - lo
    hist_t, hist_c, hist_s = [], [], []
    best = None
    first = None
    n = x.shape[0]
    xt = np.hstack([x, np.ones((n, 1))])
    for epoch in range(epochs):
        wbar = strengths(x, mfs, rules)
        phi = (wbar[:, :, None] * xt[:, None, :]).reshape(n, -1)
        c, *_ = np.linalg.lstsq(phi, y, rcond=None)
        cons = c.reshape(rules.shape[0], -1)
        if first is None:
            first = cons.copy()
        f = xt @ cons.T  # (N, R)
        yh = (wbar * f).sum(axis=1)
        e = y - yh
        rt = float(np.sqrt(np.mean(e**2)))
        rc = float(np.sqrt(np.mean((check[1] - predict(check[0], mfs, rules, cons)) ** 2))) if check is not None else float("nan")
        hist_t.append(rt)
        hist_c.append(rc)
        hist_s.append(step)
        score = rc if check is not None else rt
        if best is None or score < best[0]:
            best = (score, epoch, [m.copy() for m in mfs], cons.copy())
        if len(hist_t) >= 5:
            d = np.diff(hist_t[-5:])
            if (d < 0).all():
                step *= grow
            elif (d[0] > 0 and d[1] < 0 and d[2] > 0 and d[3] < 0) or (d[0] < 0 and d[1] > 0 and d[2] < 0 and d[3] > 0):
                step *= shrink
        if epoch + 1 == epochs:
            break
        # dE/dtheta = sum_k -2 e_k sum_r wbar_r (f_r - yhat_k) dln w_r/dtheta
        q = wbar * (f - yh[:, None])  # (N, R)
        grads = []
        for i, m in enumerate(mfs):
            d = x[:, i : i + 1] - m[:, 0]  # (N, n_mfs)
            s = m[:, 1]
            gm = np.zeros((n, m.shape[0]))
            for j in range(m.shape[0]):
                gm[:, j] = q[:, rules[:, i] == j].sum(axis=1)
            coef = -2.0 * e[:, None] * gm
            gc = (coef * 2.0 * d / s**2).sum(axis=0)
            gs = (coef * 2.0 * d**2 / s**3).sum(axis=0)
            grads.append(np.column_stack([gc, gs]))
        flat = np.concatenate([g.reshape(-1) for g in grads])
        big = np.abs(flat).max()
        gn = big * np.sqrt(((flat / big) ** 2).sum()) if big > 0 else 0.0
        if not gn > 0:
            break
        for i, m in enumerate(mfs):
            m -= step * grads[i] / gn
            m[:, 0] = np.clip(m[:, 0], lo[i] - rng[i], hi[i] + rng[i])
            m[:, 1] = np.clip(m[:, 1], 1e-3 * rng[i], 10.0 * rng[i])
    assert best is not None
    return {
        "rmse_train": np.array(hist_t),
        "rmse_check": np.array(hist_c),
        "step": np.array(hist_s),
        "best_epoch": best[1],
        "mfs": best[2],
        "consequents": best[3],
        "first_consequents": first,
    }


def bench_data(n: int = 10_000, seed: int = 0) -> Tuple[np.ndarray, np.ndarray]:
    """A smooth three-input surface with noise."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (n, 3))
    y = np.sin(2.0 * x[:, 0]) * np.cos(x[:, 1]) + 0.5 * x[:, 2] ** 2 + 0.01 * rng.standard_normal(n)
    return x, y


_XANFIS_SCRIPT = r"""
import json, sys, time
import numpy as np
from xanfis import AnfisRegressor
d = np.load(sys.argv[1])
x, y, epochs = d["x"], d["y"], int(d["epochs"])
m = AnfisRegressor(num_rules=8, mf_class="Gaussian", act_output=None, vanishing_strategy="prod",
                   reg_lambda=None, epochs=epochs, batch_size=len(y), optim="Adam",
                   optim_params={"lr": 0.01}, early_stopping=False, valid_rate=None, seed=0, verbose=False)
t = time.perf_counter()
m.fit(x, y)
dt = time.perf_counter() - t
r = float(np.sqrt(np.mean((m.predict(x).reshape(-1) - y) ** 2)))
print(json.dumps({"time": dt, "rmse": r}))
"""


def run_xanfis(x: np.ndarray, y: np.ndarray, epochs: int) -> Optional[Dict[str, float]]:
    py = os.environ.get("QUADID_XANFIS_PYTHON")
    if py is None:
        try:
            import xanfis  # noqa: F401

            py = sys.executable
        except ImportError:
            return None
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "data.npz")
        np.savez(path, x=x, y=y, epochs=epochs)
        out = subprocess.run([py, "-c", _XANFIS_SCRIPT, path], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        print("xanfis failed:", out.stderr.strip().splitlines()[-1:] or out.stderr)
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    import quadid as qi

    x, y = bench_data()
    epochs = 100
    mfs, rules = grid_premises(x, [2, 2, 2])
    # Both warmed by a 2-epoch run first (thread pools, BLAS, first-touch pages), then timed:
    # quadid as the median of 3 runs, numpy once (it takes seconds).
    qi.anfis.fit(x, y, mfs=2, epochs=2, step=0.01)
    hybrid(x, y, mfs, rules, 2, step=0.01)
    ts = []
    for _ in range(3):
        t = time.perf_counter()
        m = qi.anfis.fit(x, y, mfs=2, epochs=epochs, step=0.01)
        ts.append(time.perf_counter() - t)
    t_q = float(np.median(ts))
    t = time.perf_counter()
    ref = hybrid(x, y, mfs, rules, epochs, step=0.01)
    t_np = time.perf_counter() - t
    rq, rn = m.history["rmse_train"][-1], ref["rmse_train"][-1]
    print(f"hybrid learning, 3 inputs x 2 MFs (8 rules), {len(y)} samples, {epochs} epochs")
    print(f"  quadid  {t_q * 1e3:9.1f} ms  final RMSE {rq:.6f}")
    print(f"  numpy   {t_np * 1e3:9.1f} ms  final RMSE {rn:.6f}  ratio {t_np / t_q:.1f}x")
    xa = run_xanfis(x, y, epochs)
    if xa is None:
        print("  xanfis  not installed (skipped)")
    else:
        print(f"  xanfis  {xa['time'] * 1e3:9.1f} ms  final RMSE {xa['rmse']:.6f}  ratio {xa['time'] / t_q:.1f}x")
    # Input selection: 10 candidates y(k-1..4), u(k-1..6), SFS to 3 inputs, 10 000 samples.
    rng = np.random.default_rng(1)
    n = 10_000
    u = rng.standard_normal(n)
    yy = np.zeros(n)
    for k in range(2, n):
        yy[k] = 1.2 * yy[k - 1] - 0.5 * yy[k - 2] + np.tanh(u[k - 1]) + 0.01 * rng.standard_normal()
    data = qi.IdData(yy, u, 0.01)
    t = time.perf_counter()
    sel = qi.anfis.select_inputs(data, range(1, 5), range(1, 7), max_inputs=3)
    t_sel = time.perf_counter() - t
    print(f"input selection (SFS, 10 candidates, 3 inputs, {n} samples): {t_sel * 1e3:.1f} ms, selected {sel.selected}")


if __name__ == "__main__":
    main()
