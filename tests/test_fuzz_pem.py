"""Hostile-input matrix over the prediction-error functions of quadid.ident (armax, oe, bj,
pem, iv4, pem_sweep), the general-form PolyModel (constructor, from_dict, predict, simulate,
residuals, reports) and PemSweepResult (see tests/hostile.py for the contract)."""

import warnings

import numpy as np
from scipy.signal import lfilter

import quadid as qi
from hostile import Entry, assert_clean
from quadid import ident

# NaN is documented where a statistic is not known: a model built without covariance or
# statistics holds NaN in cov / std and the unknown scalars.
UNKNOWN_STATS = ("cov", "noise_variance", "aic", "fpe", "cond")


def _data():
    rng = np.random.default_rng(21)
    n = 200
    u = np.sign(rng.standard_normal(n))
    y = lfilter([0, 1.0, 0.5], [1, -0.7], u) + lfilter([1, 0.4], [1, -0.7], 0.1 * rng.standard_normal(n))
    return y, u


def _entries():
    y, u = _data()
    d = qi.IdData(y, u, 0.01)
    est, val = d.split(0.6)
    c = 1e300 / max(np.abs(y).max(), np.abs(u).max())
    huge = qi.IdData(y * c, u * c, 0.01)
    alt = qi.IdData(np.where(np.arange(len(y)) % 2 == 0, 1e300, -1e300), u * 1e300, 0.01)
    const = qi.IdData(y, np.ones_like(u), 0.01)
    m_armax = qi.armax(d, 1, 2, 1, 1, max_iter=50)
    m_bj = qi.bj(d, 2, 1, 1, 1, 1, max_iter=50)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sw = qi.pem_sweep(est, val, "oe", nb=[1, 2], nf=[1], nk=[1], max_iter=30)
    bdict = m_bj.to_dict()
    cmp = qi.compare_models([m_armax, m_bj], {"val": val, "est": est}, max_lag=10)
    cdict = cmp.to_dict()
    row0 = cdict["rows"][0]
    kw = dict(na=0, nb=[2], nk=[1], c=m_bj.c.copy(), d=m_bj.d.copy(), f=m_bj.f.copy(), nf=[1], method="bj")
    common_data_extras = [("arg0", huge), ("arg0", alt), ("arg0", const), ("arg0", d[:8])]
    return [
        Entry(
            "armax",
            qi.armax,
            (d, 1, 2, 1, 1),
            dict(max_iter=40, tol=1e-10),
            extra=common_data_extras + [("arg1", 2**64), ("arg3", 10**9), ("max_iter", 10**9), ("tol", float("inf"))],
        ),
        Entry("oe", qi.oe, (d, 2, 1, 1), dict(max_iter=40, tol=1e-10), extra=common_data_extras + [("arg2", [1, 2])]),
        Entry("bj", qi.bj, (d, 2, 1, 1, 1, 1), dict(max_iter=40, tol=1e-10), extra=common_data_extras + [("arg4", 3000)]),
        Entry(
            "pem",
            qi.pem,
            (d, m_armax),
            dict(max_iter=40, tol=1e-10),
            extra=common_data_extras
            + [
                ("arg1", qi.PolyModel([1.0, -0.5], [0.0, 1.0], 0.01, na=1, nb=[1], nk=[1], c=[1.0, -3.0])),
                ("arg1", qi.PolyModel([1.0], [0.0, 1.0], 0.02, na=0, nb=[1], nk=[1], f=[1.0, -0.5])),
                ("arg0", qi.IdData(y, np.column_stack([u, u]), 0.01)),
            ],
        ),
        Entry("iv4", qi.iv4, (d, 1, 2, 1), extra=common_data_extras + [("arg1", 2**64)]),
        Entry(
            "pem_sweep",
            qi.pem_sweep,
            (est, val, "armax"),
            dict(na=[1], nb=[1, 2], nc=[1], nk=[1], criterion="aic", require_stable=True, max_iter=30),
            extra=[
                ("arg0", huge),
                ("arg0", alt),
                ("arg2", "arx"),
                ("na", range(10**9)),
                ("criterion", "val_fit"),
                ("arg1", qi.IdData(val.y, val.u, 0.02)),
            ],
        ),
        Entry(
            "PolyModel general",
            qi.PolyModel,
            ([1.0], m_bj.b.copy(), 0.01),
            kw,
            nan_ok=UNKNOWN_STATS + ("std",),
            extra=[
                ("c", [2.0, 0.1]),
                ("f", np.ones((2, 2))),
                ("f", [1.0, 0.5, 0.3]),
                ("nf", [5]),
                ("nf", [10**12]),
                ("d", [1.0, float("nan")]),
                ("c", np.r_[1.0, np.zeros(5000)]),
            ],
        ),
        Entry(
            "PolyModel.from_dict general",
            qi.PolyModel.from_dict,
            (bdict,),
            nan_ok=UNKNOWN_STATS,
            extra=[
                ("arg0", {**bdict, "nf": [7]}),
                ("arg0", {**bdict, "c": [1.0, float("inf")]}),
                ("arg0", {**bdict, "f": "x"}),
                ("arg0", {k: v for k, v in bdict.items() if k not in ("c", "d", "f", "nf", "params", "cov")}),
            ],
        ),
        Entry(
            "PolyModel.predict general",
            lambda mm, dd, h: mm.predict(dd, h),
            (m_bj, val, 3),
            extra=[("arg2", None), ("arg2", 1), ("arg2", 10**12), ("arg1", huge), ("arg1", alt)],
        ),
        Entry("PolyModel.simulate general", lambda mm, uu, y0: mm.simulate(uu, y0), (m_bj, u.copy(), y[:1].copy())),
        Entry("PolyModel.residuals general", lambda mm, dd: mm.residuals(dd), (m_bj, val)),
        Entry(
            "PolyModel.report general",
            lambda mm: (mm.summary(), repr(mm), mm.param_names, mm.std, mm.poles(), mm.dc_gain, mm.warnings, mm.to_dict()),
            (m_bj,),
        ),
        Entry("compare general", qi.compare, (m_bj, val), dict(horizon=2), extra=[("arg1", huge), ("horizon", None)]),
        Entry("resid general", qi.resid, (m_armax, d), dict(max_lag=10)),
        Entry(
            "compare_models",
            qi.compare_models,
            ([m_armax, m_bj], {"val": val, "est": est}),
            dict(max_lag=10, confidence=0.99),
            extra=[
                ("arg0", {"": m_armax}),
                ("arg0", {"a": m_armax, "b": "x"}),
                ("arg0", [m_armax, 3]),
                ("arg0", []),
                ("arg0", [m_armax] * 1001),
                ("arg1", {}),
                ("arg1", {"val": huge}),
                ("arg1", {"val": alt}),
                ("arg1", {"val": d[:8]}),
                ("arg1", {"val": qi.IdData(y, u, 0.02)}),
                ("arg1", {"val": qi.IdData(y, np.column_stack([u, u]), 0.01)}),
                ("arg1", {1: val}),
                ("arg1", [val]),
                ("horizon", 3),
                ("horizon", 0),
                ("horizon", 10**12),
                ("horizon", -1),
                ("horizon", 2.5),
            ],
        ),
        Entry(
            "ModelComparison methods",
            lambda c, name, ds: (c.fit(name, ds), c.best(ds), str(c), repr(c), c.to_dict(), c.best_or_none()),
            (cmp, "ARMAX1211", "val"),
            extra=[("arg1", "nope"), ("arg2", "nope"), ("arg2", None)],
        ),
        Entry(
            "ModelComparison.from_dict",
            qi.ModelComparison.from_dict,
            (cdict,),
            extra=[
                ("arg0", {**cdict, "kind": "poly_model"}),
                ("arg0", {**cdict, "rows": []}),
                ("arg0", {**cdict, "rows": "x"}),
                ("arg0", {**cdict, "datasets": ["val", "missing"]}),
                ("arg0", {**cdict, "horizon": -3}),
                ("arg0", {**cdict, "confidence": float("nan")}),
                ("arg0", {**cdict, "rows": [{**row0, "fit": {"val": float("inf"), "est": 1.0}}]}),
                ("arg0", {**cdict, "rows": [{**row0, "white": {"val": "yes", "est": True}}]}),
                ("arg0", {**cdict, "rows": [{**row0, "n_params": -1}]}),
                ("arg0", {k: v for k, v in cdict.items() if k != "max_lag"}),
                ("arg0", [cdict]),
            ],
        ),
        Entry(
            "PemSweepResult.top/summary", lambda s, k: (s.top(k), s.summary(k), repr(s), s.status_counts(), s.to_dict()), (sw, 2)
        ),
    ]


METHODS = {
    "PolyModel.predict general",
    "PolyModel.simulate general",
    "PolyModel.residuals general",
    "PolyModel.report general",
    "PemSweepResult.top/summary",
    "ModelComparison methods",
}


def test_fuzz_pem(tmp_path, capsys):
    entries = _entries()
    for e in entries:
        if e.name in METHODS:
            e.skip = {"arg0": "the object whose method is called"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        n = assert_clean(entries, str(tmp_path), min_cases=600)
    capsys.readouterr()
    assert n >= 600
    _ = ident
