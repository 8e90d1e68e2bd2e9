import os
from pathlib import Path

import numpy as np
import pytest

try:
    from hypothesis import settings

    settings.register_profile("ci", max_examples=25, deadline=None)
    settings.register_profile("dev", max_examples=10, deadline=None)
    settings.load_profile(os.getenv("HYPOTHESIS_PROFILE", "ci"))
except ImportError:  # pragma: no cover
    pass

# The shared third-party data sits beside the repository (../shared/data); QUADID_SHARED_DATA
# points elsewhere (for example from a second checkout).
DATA = Path(os.environ.get("QUADID_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


@pytest.fixture
def shared_data() -> Path:
    if not DATA.is_dir():
        pytest.skip("../shared/data is not present")
    return DATA


def regressor(y, u, na, nb, nk, t0=None):
    """numpy reference regressor of A y = B u + e (u: (N, nu), nb/nk lists)."""
    y = np.asarray(y, float)
    u = np.asarray(u, float)
    if u.ndim == 1:
        u = u[:, None]
    if t0 is None:
        t0 = max([na] + [k + b - 1 for b, k in zip(nb, nk) if b > 0])
    n = len(y)
    cols = [-y[t0 - i : n - i] for i in range(1, na + 1)]
    for j, (b, k) in enumerate(zip(nb, nk)):
        cols += [u[t0 - l : n - l, j] for l in range(k, k + b)]
    return np.column_stack(cols), y[t0:]


def simulate_arx(a, bs, u, e):
    """y(t) = -sum a_i y(t-i) + sum_j sum_l b_j[l] u_j(t-l) + e(t), zero initial state."""
    u = np.asarray(u, float)
    if u.ndim == 1:
        u = u[:, None]
    n = len(u)
    y = np.zeros(n)
    for t in range(n):
        v = e[t]
        for i, ai in enumerate(a[1:], start=1):
            if t - i >= 0:
                v -= ai * y[t - i]
        for j, b in enumerate(bs):
            for l, bl in enumerate(b):
                if t - l >= 0:
                    v += bl * u[t - l, j]
        y[t] = v
    return y


@pytest.fixture
def arx_system():
    """Second-order SISO ARX system with white equation noise; known truth."""
    rng = np.random.default_rng(42)
    n = 3000
    u = np.sign(rng.standard_normal(n))
    a = np.array([1.0, -1.5, 0.7])
    b = np.array([0.0, 0.0, 1.0, 0.5])
    e = 0.1 * rng.standard_normal(n)
    y = simulate_arx(a, [b], u, e)
    return {"y": y, "u": u, "a": a, "b": b, "e": e}
