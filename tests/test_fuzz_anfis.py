"""The hostile-input matrix over every public callable of quadid.anfis, with the specific bad
inputs of the module (constant input, rule explosion, a check set of the wrong width, too few
samples for the consequents) as extra cases."""

from __future__ import annotations

import numpy as np

import quadid as qi
from hostile import Entry, Path_, assert_clean
from quadid import anfis

RNG = np.random.default_rng(0)
X = RNG.uniform(-1.0, 1.0, (120, 2))
Y = np.sin(2.0 * X[:, 0]) + X[:, 1]
XC = RNG.uniform(-1.0, 1.0, (40, 2))
YC = np.sin(2.0 * XC[:, 0]) + XC[:, 1]
SMALL = dict(epochs=2)


def _data(n=150, seed=1):
    r = np.random.default_rng(seed)
    u = r.uniform(-1.0, 1.0, n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 0.5 * y[k - 1] + np.tanh(u[k - 1])
    return qi.IdData(y, u, 0.01)


DATA = _data()
VAL = _data(120, 2)
MODEL = anfis.fit(X, Y, mfs=2, epochs=2, check=(XC, YC))
NARX = anfis.narx(DATA, [1], [[1]], epochs=2)
CONST = X.copy()
CONST[:, 1] = 0.5


def _save(model, path):
    qi.save(model, path)
    return qi.load(path)


def entries(tmp):
    d = MODEL.to_dict()
    return [
        Entry(
            "fit",
            anfis.fit,
            (X, Y),
            dict(mfs=2, mf="gaussian", init="grid", order=1, epochs=2, check=(XC, YC), step=0.01, goal=0.0, seed=0),
            extra=[
                ("arg0", CONST),
                ("arg0", np.zeros((120, 6))),
                ("mfs", 40),
                ("check", (XC[:, :1], YC)),
                ("check", (XC, YC[:-1])),
                ("check", "x"),
                ("arg0", X[:5]),
            ],
        ),
        Entry("fit(subtractive)", anfis.fit, (X, Y), dict(init="subtractive", radius=0.5, epochs=2)),
        Entry(
            "fit(fcm)", anfis.fit, (X, Y), dict(init="fcm", clusters=3, exponent=2.0, seed=3, epochs=2), extra=[("clusters", 500)]
        ),
        Entry("fit(bell)", anfis.fit, (X, Y), dict(mf="bell", mfs=[2, 3], epochs=2)),
        Entry("fit(trapezoidal)", anfis.fit, (X, Y), dict(mf="trapezoidal", mfs=2, order=0, epochs=2)),
        Entry("AnfisModel.predict", MODEL.predict, (XC,), extra=[("arg0", XC * 1e90)]),
        Entry("AnfisModel.membership", MODEL.membership, (1,)),
        Entry("AnfisModel.summary", MODEL.summary, ()),
        Entry("AnfisModel.to_dict", MODEL.to_dict, ()),
        Entry("AnfisModel.stream().step", MODEL.stream().step, (XC[0],)),
        Entry(
            "AnfisModel",
            anfis.AnfisModel,
            ("gaussian", MODEL.mfs, MODEL.rule_indices, MODEL.consequents),
            dict(order=1),
            extra=[("arg2", MODEL.rule_indices + 5), ("arg1", [m * np.array([1.0, -1.0]) for m in MODEL.mfs])],
        ),
        Entry("anfis.from_dict", anfis.from_dict, (d,), extra=[("arg0", {**d, "mf": "spline"}), ("arg0", {**d, "schema": "x"})]),
        Entry("save/load", _save, (MODEL, Path_(f"{tmp}/m.json"))),
        Entry(
            "narx",
            anfis.narx,
            (DATA,),
            dict(y_lags=[1, 2], u_lags=[[1]], check=VAL, mfs=2, epochs=2),
            extra=[("y_lags", [0]), ("u_lags", [[1], [2]]), ("y_lags", [100000]), ("y_lags", [200])],
        ),
        Entry("NarxModel.predict", NARX.predict, (VAL,), dict(horizon=3), extra=[("horizon", 10**6)]),
        Entry("NarxModel.simulate", NARX.simulate, (VAL,)),
        Entry("compare(NarxModel)", qi.compare, (NARX, VAL)),
        Entry("NarxModel.to_dict", NARX.to_dict, ()),
        Entry(
            "select_inputs",
            anfis.select_inputs,
            (DATA,),
            dict(y_lags=[1, 2], u_lags=[1, 2], method="sfs", max_inputs=2, check=VAL, mfs=2, epochs=1),
            extra=[("max_inputs", 5), ("method", "exhaustive"), ("mfs", 40)],
        ),
    ]


def test_fuzz_anfis(tmp_path):
    assert_clean(entries(str(tmp_path)), str(tmp_path), min_cases=800)
