"""Hostile-input matrix over every public callable of quadid.ident, quadid.data (IdData and
its methods), PolyModel / SweepResult / ResidResult / CompareResult, quadid.io and the CLI's
main() (see tests/hostile.py for the contract)."""

import warnings

import numpy as np

import quadid as qi
from conftest import simulate_arx
from hostile import Entry, Path_, assert_clean
from quadid import cli, ident, io

# NaN is documented where a statistic is not known: a model built without covariance or
# statistics (constructor defaults, SweepResult.model) holds NaN in cov / std and in the
# unknown scalars; to_dict() carries the same NaN (stored as null in files).
UNKNOWN_STATS = ("cov", "noise_variance", "aic", "fpe", "cond")


def _data():
    rng = np.random.default_rng(11)
    n = 240
    u = np.sign(rng.standard_normal(n))
    y = simulate_arx([1.0, -0.6], [[0.0, 1.0, 0.3]], u, 0.02 * rng.standard_normal(n))
    return y, u


def _entries(tmp):
    y, u = _data()
    d = qi.IdData(y, u, 0.01)
    est, val = d.split(0.6)
    u2 = np.column_stack([u, np.roll(u, 7)])
    m = qi.arx(d, 1, 2, 1)
    c = 1e300 / max(np.abs(y).max(), np.abs(u).max())
    huge = qi.IdData(y * c, u * c, 0.01)
    alt = qi.IdData(np.where(np.arange(len(y)) % 2 == 0, 1e300, -1e300), u * 1e300, 0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sw = qi.arx_sweep(est, val, na=[1, 2], nb=[1, 2], nk=[1, 2])
    rr = qi.resid(m, d, max_lag=10)
    raw_resid = qi._core.resid([np.ascontiguousarray(m.residuals(d))], [np.ascontiguousarray(u[m.t0 :][None, :])], 10, 0.99)
    mdict = m.to_dict()
    ddict = qi.IdData(y[:40], u[:40], 0.01).to_dict()
    sdict = sw.to_dict()
    csv_path = f"{tmp}/d.csv"
    with open(csv_path, "w") as f:
        f.write("rate,u_roll\n")
        for a, b in zip(y, u):
            f.write(f"{float(a)!r},{float(b)!r}\n")
    argv = [
        "identify",
        csv_path,
        "--y",
        "rate",
        "--u",
        "u_roll",
        "--ts",
        "0.01",
        "--na",
        "1:2",
        "--nb",
        "1",
        "--nk",
        "1",
        "--json",
    ]
    poly_kw = dict(
        na=1,
        nb=[2],
        nk=[1],
        params=m.params.copy(),
        cov=m.cov.copy(),
        noise_variance=m.noise_variance,
        n_obs=m.n_obs,
        aic=m.aic,
        fpe=m.fpe,
        method="arx",
        solver="cholesky",
        cond=m.cond,
        input_names=["u0"],
        output_name="y",
        info={"k": 1},
    )
    return [
        # -- data.IdData ------------------------------------------------------------------
        Entry(
            "IdData",
            qi.IdData,
            (y.copy(), u.copy(), 0.01),
            dict(output_names=["rate"], input_names=["u_roll"], units={"rate": "rad/s"}, t_start=0.0),
            extra=[
                ("arg0", y * 1e300),
                ("arg1", u2),
                ("output_names", "rate"),
                ("input_names", ["a", "a"]),
                ("units", {"a": 3}),
                ("arg2", 1e308),
            ],
        ),
        Entry(
            "IdData.merge", qi.IdData.merge, (est, val), extra=[("arg1", qi.IdData(y, u, 0.02)), ("arg1", qi.IdData(y, u2, 0.01))]
        ),
        Entry(
            "IdData.experiment", lambda dd, i: dd.experiment(i), (qi.IdData.merge(est, val), 1), extra=[("arg1", 2), ("arg1", -3)]
        ),
        Entry("IdData.experiments", lambda dd: dd.experiments(), (qi.IdData.merge(est, val),)),
        Entry("IdData.__getitem__", lambda dd, a, b: dd[a:b], (d, 10, 100), extra=[("arg1", 1.5), ("arg2", "x"), ("arg1", 99)]),
        Entry(
            "IdData.time_slice",
            lambda dd, a, b: dd.time_slice(a, b),
            (d, 0.1, 1.0),
            extra=[("arg2", float("nan")), ("arg2", 0.05)],
        ),
        Entry("IdData.split", lambda dd, f: dd.split(f), (d, 0.7), extra=[("arg1", 0.001), ("arg1", 1.0)]),
        Entry("IdData.detrend", lambda dd, k: dd.detrend(k), (d, "linear")),
        Entry("IdData.props", lambda dd: (dd.y, dd.u, dd.time, len(dd), repr(dd), dd.n_samples, dd.n_inputs), (d,)),
        Entry("IdData.to_dict", lambda dd: dd.to_dict(), (d,)),
        Entry(
            "IdData.from_dict",
            qi.IdData.from_dict,
            (ddict,),
            extra=[("arg0", {"ts": 0.01}), ("arg0", {"ts": 0.01, "experiments": [1]})],
        ),
        # -- ident functions -------------------------------------------------------------
        Entry(
            "arx",
            qi.arx,
            (d, 1, 2, 1),
            dict(check_excitation=True, solver="auto"),
            extra=[
                ("arg0", huge),
                ("arg0", alt),
                ("arg1", 2**64),
                ("arg2", [1, 2]),
                ("arg2", np.zeros((1, 1), dtype=int)),
                ("arg3", [10**12]),
            ],
        ),
        Entry(
            "iv",
            qi.iv,
            (d, 1, 2, 1),
            dict(iterations=2),
            extra=[("arg0", huge), ("arg0", alt), ("arg1", 2**64), ("iterations", 10**9)],
        ),
        Entry(
            "arx_sweep",
            qi.arx_sweep,
            (est, val),
            dict(na=[1, 2], nb=[1, 2], nk=[1, 2], criterion="aic", require_stable=True),
            extra=[
                ("na", range(10**12)),
                ("arg0", huge),
                ("arg0", alt),
                ("arg1", qi.IdData(val.y * c, val.u * c, 0.01)),
                ("nb", iter(range(3))),
                ("nk", "12"),
                ("arg1", qi.IdData(val.y, val.u, 0.02)),
                ("arg1", qi.IdData(val.y, val.u, 0.01, output_names=["p"])),
                ("criterion", "val_fit"),
                ("require_stable", False),
            ],
        ),
        Entry(
            "compare",
            qi.compare,
            (m, val),
            dict(horizon=None),
            extra=[
                ("arg1", huge),
                ("arg1", alt),
                ("horizon", 3),
                ("horizon", 10**12),
                ("arg1", qi.IdData(val.y, val.u, 0.02)),
                ("arg1", qi.IdData(val.y, u2[:96], 0.01)),
            ],
        ),
        Entry(
            "resid",
            qi.resid,
            (m, d),
            dict(max_lag=10, confidence=0.99),
            extra=[("arg1", huge), ("arg1", alt), ("confidence", 1.0), ("max_lag", 10**12)],
        ),
        Entry("check_compatible", ident.check_compatible, (m, val), extra=[("arg1", qi.IdData(val.y, val.u, 0.011))]),
        Entry(
            "prbs", qi.prbs, (7,), dict(n_samples=300, clock=2, amplitude=1.5, state=1), extra=[("arg0", 64), ("state", 2**40)]
        ),
        Entry("prbs_design", qi.prbs_design, (0.02, 0.5, 0.004), dict(ratio=4.0)),
        Entry("excitation_order", qi.excitation_order, (u.copy(),), dict(max_order=10)),
        # -- PolyModel ----------------------------------------------------------------------
        Entry(
            "PolyModel",
            qi.PolyModel,
            (m.a.copy(), m.b.copy(), 0.01),
            poly_kw,
            nan_ok=UNKNOWN_STATS + ("std",),
            extra=[
                ("nb", [10**12]),
                ("na", 2**64),
                ("arg1", np.zeros((1, 2, 2))),
                ("arg1", np.zeros(0)),
                ("nk", [0.5]),
                ("n_obs", -1),
            ],
        ),
        Entry(
            "PolyModel.poles/zeros",
            lambda mm, i: (mm.poles(), mm.zeros(i), mm.dc_gain, mm.is_stable, mm.t0),
            (m, 0),
            extra=[("arg1", 5)],
        ),
        Entry(
            "PolyModel.simulate",
            lambda mm, uu, y0: mm.simulate(uu, y0),
            (m, u.copy(), y[:2].copy()),
            extra=[("arg1", d), ("arg1", val)],
        ),
        Entry(
            "PolyModel.predict",
            lambda mm, dd, h: mm.predict(dd, h),
            (m, val, 2),
            extra=[("arg2", None), ("arg1", huge), ("arg1", alt)],
        ),
        Entry("PolyModel.residuals", lambda mm, dd: mm.residuals(dd), (m, val)),
        Entry("PolyModel.report", lambda mm: (mm.summary(), repr(mm), mm.param_names, mm.std, mm.warnings, mm.to_dict()), (m,)),
        Entry(
            "PolyModel.from_dict",
            qi.PolyModel.from_dict,
            (mdict,),
            extra=[("arg0", {**mdict, "nb": [10**12]}), ("arg0", {**mdict, "a": [1.0, float("nan")]}), ("arg0", {"a": 1})],
        ),
        Entry("PolyModel.to_control", lambda mm: mm.to_control(), (m,)),
        # -- SweepResult / ResidResult / CompareResult ---------------------------------------
        Entry("SweepResult.model", lambda s, i: s.model(i), (sw, 0), nan_ok=UNKNOWN_STATS + ("std",), extra=[("arg1", 10**12)]),
        Entry(
            "SweepResult.top/summary",
            lambda s, k: (s.top(k), s.summary(k), repr(s), s.status_counts(), s.to_dict()),
            (sw, 3),
            nan_ok=("[4].best.cov",),
        ),
        Entry(
            "SweepResult", ident.SweepResult, (sw.table, sw.best, sw.best_index, "aic", sw.n_obs, sw.t0), extra=[("arg2", 10**6)]
        ),
        Entry("SweepResult.from_dict", qi.SweepResult.from_dict, (sdict,), extra=[("arg0", {**sdict, "best_index": 10**6})]),
        Entry("ResidResult", ident.ResidResult, (raw_resid, m.residuals(d), 1)),
        Entry("ResidResult.report", lambda r: (r.summary(), r.verdict, repr(r), r.to_dict()), (rr,)),
        Entry("CompareResult", ident.CompareResult, (89.3, 0.1, 100, None), extra=[("arg3", 3), ("arg3", -1)]),
        # -- io -----------------------------------------------------------------------------
        Entry("save", qi.save, (m, Path_(f"{tmp}/m.json")), extra=[("arg1", ""), ("arg1", "/dev/null"), ("arg0", object())]),
        Entry("load", qi.load, (Path_(f"{tmp}/saved.json"),), extra=[("arg0", csv_path), ("arg0", "/dev/zero")]),
        Entry("write_text_atomic", io.write_text_atomic, (Path_(f"{tmp}/t.txt"), "text")),
        Entry("write_json_atomic", io.write_json_atomic, (Path_(f"{tmp}/t.json"), {"a": 1.0})),
        Entry("write_csv_atomic", io.write_csv_atomic, (Path_(f"{tmp}/t.csv"), ["a", "b"], [[1, 2]])),
        Entry("check_target", io.check_target, (Path_(f"{tmp}/t2.json"),)),
        Entry("register_kind", io.register_kind, ("fuzz_kind", dict), extra=[("arg1", 3)]),
        # -- CLI ----------------------------------------------------------------------------
        Entry(
            "cli.read_csv_columns",
            cli.read_csv_columns,
            (Path_(csv_path), ["rate", "u_roll"]),
            skip={"arg1": "column lists are covered by extras"},
            extra=[("arg1", ["nope"])],
        ),
        Entry(
            "cli.main",
            cli.main,
            (argv,),
            extra=[
                ("arg0", argv + ["--y", "u_roll"]),
                ("arg0", argv + ["--split", "0.5", "--val", csv_path]),
                ("arg0", argv[:7] + ["nan"] + argv[8:]),
                ("arg0", argv[:7] + ["-1"] + argv[8:]),
                ("arg0", argv[:9] + ["99999999999999999999"] + argv[10:]),
                ("arg0", argv[:9] + ["3:1"] + argv[10:]),
                ("arg0", argv + ["--out", ""]),
                ("arg0", argv + ["--out", "/dev/null"]),
                ("arg0", argv + ["--out", tmp]),
                ("arg0", argv + ["--split", "nan"]),
                ("arg0", argv + ["--criterion", "val_fit"]),
                ("arg0", ["identify", "/dev/null", "--y", "a", "--u", "b", "--ts", "1"]),
                ("arg0", ["identify", tmp, "--y", "a", "--u", "b", "--ts", "1"]),
                ("arg0", ["demo", "--seed", "x"]),
                ("arg0", ["--version"]),
                ("arg0", ["identify", "--help"]),
                ("arg0", []),
                ("arg0", ["nope"]),
                ("arg0", [3]),
            ],
        ),
    ]


#: Entries that call a method on their first argument: that argument is the object itself, not
#: an input of the method, so it is left out of the matrix.
METHODS = {
    "IdData.experiment",
    "IdData.experiments",
    "IdData.__getitem__",
    "IdData.time_slice",
    "IdData.split",
    "IdData.detrend",
    "IdData.props",
    "IdData.to_dict",
    "PolyModel.poles/zeros",
    "PolyModel.simulate",
    "PolyModel.predict",
    "PolyModel.residuals",
    "PolyModel.report",
    "PolyModel.to_control",
    "SweepResult.model",
    "SweepResult.top/summary",
    "ResidResult.report",
}


def test_fuzz_ident(tmp_path, capsys):
    y, u = _data()
    qi.save(qi.arx(qi.IdData(y, u, 0.01), 1, 2, 1), tmp_path / "saved.json")
    entries = _entries(str(tmp_path))
    for e in entries:
        if e.name in METHODS:
            e.skip = {"arg0": "the object whose method is called"}
    assert METHODS <= {e.name for e in entries}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        n = assert_clean(entries, str(tmp_path), min_cases=1000)
    capsys.readouterr()
    assert n >= 1000
