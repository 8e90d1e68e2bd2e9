"""Non-parametric frequency-response estimates on long simulated data: spa, etfe, H1 and the
indirect closed-loop estimate converge to the true response within their stated bands; the
model comparison table reproduces qi.compare / qi.resid cell by cell."""

import math

import numpy as np
import pytest
from scipy import signal

import quadid as qi
from quadid import ident

TS = 0.01
A, B = [1.0, -1.5, 0.7], [0.0, 0.5, 0.3]


def _true(w):
    z = np.exp(-1j * w * TS)
    return (B[1] * z + B[2] * z**2) / (1 + A[1] * z + A[2] * z**2)


def _open_loop(n, seed, noise=0.2):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = signal.lfilter(B, A, u) + noise * rng.standard_normal(n)
    return qi.IdData(y, u, TS)


def _coverage(fr, g0, k=3.0):
    err = np.abs(fr.response - g0)
    ok = fr.valid
    return float(np.mean(err[ok] <= k * fr.sd[ok]))


def test_spa_converges_within_its_band():
    d = _open_loop(60_000, 1)
    w = np.linspace(2.0, 300.0, 60)
    fr = ident.spa(d, gamma=150, w=w)
    g0 = _true(w)
    # lag-window bias is second order in the window's width; at gamma = 150 it is small
    assert _coverage(fr, g0) >= 0.9
    # away from the resonance (about 46 rad/s), where the window leaks the least
    np.testing.assert_allclose(fr.noise_spectrum[w > 120], 0.04, rtol=0.25)
    # coherence |G|^2 Phi_u / (|G|^2 Phi_u + Phi_v) with Phi_u = 1 and Phi_v = 0.04
    np.testing.assert_allclose(fr.coherence, np.abs(g0) ** 2 / (np.abs(g0) ** 2 + 0.04), atol=0.08)
    # the band shrinks as 1/sqrt(N)
    short = ident.spa(d[:15_000], gamma=150, w=w)
    assert np.median(short.sd / fr.sd) == pytest.approx(2.0, rel=0.15)


def test_spa_miso_separates_two_inputs():
    rng = np.random.default_rng(5)
    n = 40_000
    u = rng.standard_normal((n, 2))
    y = signal.lfilter(B, A, u[:, 0]) + signal.lfilter([0.0, -0.4], [1.0, -0.5], u[:, 1]) + 0.1 * rng.standard_normal(n)
    d = qi.IdData(y, u, TS)
    w = np.linspace(5.0, 250.0, 30)
    fr = ident.spa(d, gamma=120, w=w)
    z = np.exp(-1j * w * TS)
    g1 = -0.4 * z / (1 - 0.5 * z)
    assert fr.response.shape == (2, 30)
    assert np.mean(np.abs(fr.response[0] - _true(w)) <= 3 * fr.sd[0]) >= 0.9
    assert np.mean(np.abs(fr.response[1] - g1) <= 3 * fr.sd[1]) >= 0.9


def test_etfe_converges_within_its_band():
    d = _open_loop(40_000, 2)
    fr = ident.etfe(d, smoothing=30)
    band = (fr.w > 2.0) & (fr.w < 300.0)
    g0 = _true(fr.w)
    err = np.abs(fr.response - g0)[band]
    assert np.mean(err <= 3 * fr.sd[band]) >= 0.9
    assert np.median(fr.noise_spectrum[band]) == pytest.approx(0.04, rel=0.15)


def test_h1_is_unbiased_open_loop():
    d = _open_loop(80_000, 3)
    fr = ident.h1(d, nperseg=512)
    band = (fr.w > 2.0) & (fr.w < 300.0)
    g0 = _true(fr.w)
    assert np.mean((np.abs(fr.response - g0) <= 3 * fr.sd)[band]) >= 0.9
    assert fr.info["n_eff"] < fr.info["n_segments"]


def _closed_loop(n, seed):
    """Proportional feedback u = k (r - y) around the plant with coloured output noise."""
    rng = np.random.default_rng(seed)
    r = rng.standard_normal(n)
    v = signal.lfilter([1.0], [1.0, -0.9], 0.3 * rng.standard_normal(n))
    k = 0.5
    y = np.zeros(n)
    u = np.zeros(n)
    x = np.zeros(n)  # noise-free plant output
    for t in range(n):
        x[t] = (-A[1] * x[t - 1] if t >= 1 else 0.0) - (A[2] * x[t - 2] if t >= 2 else 0.0)
        x[t] += (B[1] * u[t - 1] if t >= 1 else 0.0) + (B[2] * u[t - 2] if t >= 2 else 0.0)
        y[t] = x[t] + v[t]
        u[t] = k * (r[t] - y[t])
    return qi.IdData(y, u, TS), r


def test_indirect_estimate_is_consistent_in_closed_loop_where_h1_is_not():
    d, r = _closed_loop(80_000, 4)
    ind = ident.closed_loop_frf(d, r, nperseg=512)
    h = ident.h1(d, nperseg=512)
    band = (ind.w > 1.0) & (ind.w < 100.0)
    g0 = _true(ind.w)
    assert np.mean((np.abs(ind.response - g0) <= 3 * ind.sd)[band]) >= 0.9
    # H1 sees the feedback of the noise: -1/k at low frequency, far outside its own band
    assert np.mean((np.abs(h.response - g0) <= 3 * h.sd)[band]) < 0.5
    assert len(ind.info["coherence_ru"]) == ind.w.size


def test_nonparametric_refusals():
    d = _open_loop(2000, 6)
    with pytest.raises(qi.TooShortError):
        ident.spa(d[:50], gamma=30)
    with pytest.raises(qi.InvalidParameterError):
        ident.spa(d, window="kaiser")
    two = qi.IdData(d.y, np.column_stack([d.u[:, 0], d.u[:, 0] ** 2]), TS)
    with pytest.raises(qi.ShapeError, match="one input"):
        ident.etfe(two)
    with pytest.raises(qi.ShapeError, match="reference"):
        ident.closed_loop_frf(d, np.ones(10))


def test_compare_models_cells_equal_compare_and_resid(tmp_path):
    est = _open_loop(3000, 7, noise=0.05)
    val = _open_loop(2000, 8, noise=0.05)
    val2 = _open_loop(1500, 9, noise=0.05)
    m1 = qi.arx(est, 2, 2, 1)
    m2 = qi.arx(est, 1, 1, 1)
    m3 = qi.iv(est, 2, 2, 1)
    sets = {"PRBS": val, "square": val2, "estimation": est}
    cmp = ident.compare_models([m1, m2, m3], sets)
    assert cmp.names == ["ARX221", "ARX111", "IV221"]
    for name, m in zip(cmp.names, [m1, m2, m3]):
        row = cmp.rows[cmp.names.index(name)]
        for col, d in sets.items():
            assert cmp.fit(name, col) == pytest.approx(float(qi.compare(m, d)), abs=1e-12)
            r = qi.resid(m, d)
            assert row["white"][col] == r.white and row["independent"][col] == r.independent
            assert row["p_white"][col] == pytest.approx(r.p_white)
        assert row["aic"] == pytest.approx(m.aic)
    assert cmp.best("PRBS") in ("ARX221", "IV221")
    text = str(cmp)
    assert "ARX221" in text and "square" in text
    back = qi.load(qi.save(cmp, tmp_path / "cmp.json"))
    assert back.to_dict() == cmp.to_dict()
    with pytest.raises(qi.ShapeError):
        ident.compare_models([m1], {"other ts": qi.IdData(val.y, val.u, 0.02)})


def test_compare_models_prediction_mode_and_names():
    est = _open_loop(1500, 10)
    m = qi.arx(est, 2, 2, 1)
    cmp = ident.compare_models({"mine": m, "again": m}, {"data0": est}, horizon=1)
    assert cmp.names == ["mine", "again"] and cmp.datasets == ["data0"]
    assert cmp.fit("mine", "data0") == pytest.approx(float(qi.compare(m, est, horizon=1)))
    assert cmp.mode == "prediction" and cmp.horizon == 1
    assert math.isfinite(cmp.fit("again", "data0"))
