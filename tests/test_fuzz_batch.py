"""The hostile-input matrix over every public callable of qi.batch and the methods of its results."""

from __future__ import annotations

import numpy as np
import pytest

import quadid as qi
from hostile import Entry, Path_, assert_clean
from test_batch_fleet import flight, write_flight

GRID = {"na": [1, 2], "nb": [1, 2], "nk": [1]}


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzbatch")
    u, y = flight(0, 0, 800)
    log = str(d / "f.ulg")
    write_flight(log, u, y, {"sys_uuid": "v0"})
    cat = str(d / "c.sqlite")
    spec = qi.batch.Spec(axes=["roll"], **GRID)
    res = qi.batch.run([log], spec, catalog=cat, workers=1, progress=False)
    return d, log, cat, spec, res, (y, u)


def test_fuzz_matrix_over_qi_batch(setup, tmp_path):
    d, log, cat, spec, res, (y, u) = setup
    c = qi.batch.open(cat)
    spec_d = spec.to_dict()
    rows = c.rows()
    m = qi.arx(qi.IdData(y, u, 0.004), 2, 2, 1)
    # The numpy results table holds NaN where a figure is absent (no vibration data here, no
    # 0 dB crossing): documented in Catalog.results.
    table_nan = ("vib_strength", "crossover_hz", "flight_time")
    entries = [
        Entry(
            "Spec",
            qi.batch.Spec,
            (["roll"],),
            {
                "na": [1, 2],
                "nb": [1, 2],
                "nk": [1],
                "split": 0.7,
                "min_duration": 1.0,
                "max_lag": 10,
                "confidence": 0.99,
                "criterion": "aic",
                "model": "arx_sweep",
                "resid": True,
            },
            extra=[
                ("arg0", ["roll", "roll"]),
                ("arg0", []),
                ("na", range(3000, 3002)),
                ("model", "arx"),
                ("job", 3),
                ("detrend", "cubic"),
                ("split", 1.0),
            ],
        ),
        Entry("Spec arx", qi.batch.Spec, ("pitch",), {"model": "arx", "na": 2, "nb": 2, "nk": 1}),
        Entry(
            "Spec.from_dict",
            qi.batch.Spec.from_dict,
            (spec_d,),
            extra=[("arg0", {**spec_d, "zzz": 1}), ("arg0", {**spec_d, "job": "no.such:thing"}), ("arg0", {**spec_d, "job": 5})],
        ),
        Entry("Spec.to_dict", spec.to_dict),
        Entry(
            "run",
            qi.batch.run,
            (Path_(log), spec),
            {"catalog": Path_(cat), "workers": 1, "progress": False, "resume": True, "engine": "local"},
            skip={"catalog": "a device node or symlink to one is refused by the catalogue's path check (covered by extra)"},
            extra=[
                ("arg0", [log, 3]),
                ("arg0", []),
                ("arg0", str(d / "*.nothing")),
                ("catalog", str(d)),
                ("catalog", log),
                ("catalog", "/dev/null"),
                ("catalog", str(d / "no" / "such" / "c.sqlite")),
                ("engine", "dask"),
                ("workers", 10**6),
                ("timeout_per_log", -1.0),
                ("arg1", {"axes": ["up"]}),
            ],
        ),
        Entry("open", qi.batch.open, (Path_(cat),), extra=[("arg0", log)]),
        Entry("Catalog.rows", c.rows, (), {"spec": spec.hash}),
        Entry(
            "Catalog.results",
            c.results,
            (),
            {"kind": "numpy"},
            nan_ok=table_nan,
            extra=[("kind", "dicts"), ("kind", "pandas"), ("kind", "polars")],
        ),
        Entry("Catalog.failures", c.failures),
        Entry("Catalog.runs", c.runs),
        Entry("Catalog.logs", c.logs),
        Entry("Catalog.to_csv", c.to_csv, (Path_(str(tmp_path / "out.csv")),)),
        Entry("Catalog.to_parquet", c.to_parquet, (Path_(str(tmp_path / "out.parquet")),)),
        Entry("Catalog.summary", c.summary, (), {"threshold": 6.0, "window": 20, "min_history": 5}),
        Entry(
            "fleet_summary",
            qi.batch.fleet_summary,
            (rows,),
            {"figures": ["dc_gain"], "threshold": 6.0, "window": 20, "min_history": 5, "rel_floor": 0.05},
            extra=[
                ("arg0", [{"path": "x", "dc_gain": float("nan")}]),
                ("figures", ["nope"]),
                ("min_history", 30),
                ("arg0", [1, 2]),
            ],
        ),
        Entry(
            "fit_records",
            qi.batch.fit_records,
            ([(y, u), (y[:400], u[:400])], 2, 2, 1),
            {"workers": 2},
            extra=[
                ("arg0", [(y, u[:10])]),
                ("arg0", [(y, np.ones((2, 800)))]),
                ("arg0", [(y, u), (y, np.ones((2, 800)))]),
                ("arg0", [3]),
            ],
        ),
        Entry(
            "sweep_records",
            qi.batch.sweep_records,
            ([(y, u)],),
            {"na": [1, 2], "nb": [1, 2], "nk": [1], "criterion": "aic", "workers": 1},
            extra=[("arg0", [(np.zeros(800), np.zeros(800))])],
        ),
        Entry(
            "identify_log", qi.batch.identify_log, (Path_(log), {k: v for k, v in spec_d.items() if k not in ("job", "schema")})
        ),
        Entry("model_figures", qi.batch.model_figures, (m,)),
        Entry("BatchResult.rows", res.rows),
        Entry("BatchResult.results", res.results, (), {"kind": "numpy"}, nan_ok=table_nan),
        Entry("BatchResult.summary", res.summary),
        Entry("BatchResult.to_dict", res.to_dict),
        Entry(
            "cli_main",
            qi.batch.cli_main,
            (["--summary", "--catalog", cat, "--json"],),
            extra=[("arg0", ["--na", "x", log]), ("arg0", [log, "--catalog", str(d)]), ("arg0", "--summary")],
        ),
    ]
    n = assert_clean(entries, str(tmp_path), min_cases=250)
    assert n >= 250
    c.close()


def test_identify_log_never_raises_for_bad_files(setup, tmp_path):
    d, log, cat, spec, res, _ = setup
    spec_d = {k: v for k, v in spec.to_dict().items() if k not in ("job", "schema")}
    raw = open(log, "rb").read()
    rng = np.random.default_rng(5)
    for i in range(40):
        b = bytearray(raw[: int(rng.integers(0, len(raw)))])
        for j in rng.integers(0, max(1, len(b)), int(rng.integers(0, 20))):
            if len(b):
                b[j] = int(rng.integers(0, 256))
        p = tmp_path / f"d{i}.ulg"
        p.write_bytes(bytes(b))
        out = qi.batch.identify_log(str(p), spec_d)
        assert out["ok"] or out["failure"]["stage"] in qi.batch.STAGES
        if not out["ok"]:
            assert out["failure"]["message"]
