"""qi.batch over a simulated fleet: equality with one-by-one runs, failure stages, fleet flags,
SIGKILL and resume, two batches on one catalogue, the process engine's isolation."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

import quadid as qi
import quadid.cli
from test_batch_fleet import FAULT_AT, FAULT_VEHICLE, dc_gain, make_fleet

GRID = {"na": range(1, 5), "nb": range(1, 4), "nk": range(1, 3)}
SPEC = qi.batch.Spec(axes=["roll"], **GRID)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("fleet"))
    f = make_fleet(root)
    f["root"] = root
    return f


@pytest.fixture(scope="module")
def reference(fleet, tmp_path_factory):
    cat = str(tmp_path_factory.mktemp("ref") / "ref.sqlite")
    res = qi.batch.run([fleet["root"]], SPEC, catalog=cat, workers=2, progress=False)
    return cat, res


def _table(cat):
    with qi.batch.open(cat) as c:
        rows = c.rows(SPEC)
        fails = [f for f in c.failures() if f["spec_hash"] == SPEC.hash]
    key = lambda r: (r["path"], r["axis"])  # noqa: E731
    strip = lambda r: {k: v for k, v in r.items() if k != "run_id"}  # noqa: E731
    return sorted((strip(r) for r in rows), key=key), sorted(((f["path"], f["stage"], f["error_type"]) for f in fails))


def test_every_good_log_equals_a_one_by_one_run(fleet, reference):
    cat, res = reference
    good, bad = fleet["good"], fleet["bad"]
    assert res.n_logs == len(good) + len(bad)
    assert res.n_done == len(good) and res.n_failed == len(bad) and res.status == "finished"
    rows = {r["path"]: r for r in res.rows()}
    assert len(rows) == len(good)
    # One by one, with the public calls, on a sample of the fleet.
    for path, v, k in good[::7]:
        log = qi.logs.open(path)
        d = qi.logs.rate_loop(log, axis="roll")
        est, val = d.split(0.7)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qi.QuadidWarning)
            sw = qi.arx_sweep(est, None, **GRID)
        m = sw.best
        r = rows[path]
        assert (r["na"], r["nb"], r["nk"]) == (m.na, m.nb, m.nk)
        np.testing.assert_array_equal(np.array(r["params"]), m.params)
        np.testing.assert_array_equal(np.array(r["cov"]), m.cov)
        assert r["aic"] == m.aic
        assert r["fit_percent"] == pytest.approx(float(qi.compare(m, val)), rel=1e-12)
        rr = qi.resid(m, val)
        assert r["white"] == rr.white and r["independent"] == rr.independent
        assert r["dc_gain"] == pytest.approx(float(m.dc_gain), rel=1e-12)
        # Against the simulated truth: DC gain within 3 %, the dominant pole near the slow pair.
        assert r["dc_gain"] == pytest.approx(dc_gain(v, k), rel=0.03)
        assert r["vehicle"] == f"veh{v}"


def test_dominant_pole_and_bandwidth_match_the_true_plant(fleet, reference):
    from scipy.signal import freqz

    from test_batch_fleet import plant

    rows = {r["path"]: r for r in reference[1].rows()}
    path, v, k = fleet["good"][3]
    a, b = plant(v, k)
    z = np.roots(a)
    zd = z[np.argmax(np.abs(z))]
    s = np.log(zd) / 0.004
    r = rows[path]
    assert r["dominant_hz"] == pytest.approx(abs(s) / (2 * np.pi), rel=0.05)
    w, h = freqz(b, a, worN=np.geomspace(1e-3 * np.pi, np.pi, 4000))
    g = np.abs(h)
    i = int(np.flatnonzero(g < g[0] / np.sqrt(2))[0])
    f_bw = w[i] / (2 * np.pi * 0.004)
    assert r["bandwidth_hz"] == pytest.approx(f_bw, rel=0.05)


def test_every_bad_file_fails_at_its_stage(fleet, reference):
    fails = {f["path"]: f for f in reference[1].failures}
    assert set(fails) == set(fleet["bad"])
    for p, stage in fleet["bad"].items():
        assert fails[p]["stage"] == stage, (p, fails[p])
        assert fails[p]["message"]
    assert fails[os.path.join(fleet["root"], "bad", "battery_only.ulg")]["error_type"] == "MissingTopicError"


def test_the_faulty_vehicle_is_flagged_after_the_fault_and_not_before(fleet, reference):
    s = reference[1].summary()
    flagged = {}
    for f in s["flagged"]:
        flagged.setdefault(f["path"], set()).add(f["figure"])
    faulty_after = {p for p, v, k in fleet["good"] if v == FAULT_VEHICLE and k >= FAULT_AT}
    assert set(flagged) == faulty_after
    for p in faulty_after:
        assert "dc_gain" in flagged[p]
    # Per-vehicle distributions: the median DC gain of a healthy vehicle is its true one.
    med = s["vehicles"]["veh1"]["roll"]["dc_gain"]["median"]
    assert med == pytest.approx(dc_gain(1, 15), rel=0.02)


def test_resume_skips_everything_and_catalogue_exports(reference, fleet, tmp_path):
    cat, _ = reference
    res = qi.batch.run([fleet["root"]], SPEC, catalog=cat, workers=2, progress=False)
    assert res.n_skipped == len(fleet["good"]) + len(fleet["bad"]) and res.n_done == 0
    with qi.batch.open(cat) as c:
        t = c.results()
        assert t.shape[0] == len(fleet["good"])
        assert np.all(np.isfinite(t.dc_gain))
        out = c.to_csv(str(tmp_path / "r.csv"))
        with open(out) as f:
            lines = f.read().splitlines()
        assert len(lines) == 1 + len(fleet["good"])
        assert len(c.runs()) == 2
        with pytest.raises(qi.InvalidParameterError):
            c.results(kind="nope")
    # A changed spec is a new result set; only its logs are recomputed.
    sub = [p for p, v, k in fleet["good"][:5]]
    spec2 = qi.batch.Spec(axes=["roll"], model="arx", na=4, nb=2, nk=1)
    res2 = qi.batch.run(sub, spec2, catalog=cat, workers=1, progress=False)
    assert res2.n_done == 5 and res2.n_skipped == 0
    for r in res2.rows():
        assert (r["na"], r["nb"], r["nk"]) == (4, 2, 1)


_CHILD = """
import sys, quadid as qi
spec = qi.batch.Spec.from_dict({spec!r})
qi.batch.run([{root!r}], spec, catalog={cat!r}, workers=2, progress=False)
"""


def _child(fleet, cat):
    code = _CHILD.format(spec=SPEC.to_dict(), root=fleet["root"], cat=cat)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    return subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _count(cat):
    try:
        with sqlite3.connect(cat, timeout=30) as db:
            return db.execute("SELECT count(*) FROM outcomes").fetchone()[0]
    except sqlite3.Error:
        return 0


def test_sigkill_part_way_then_resume_equals_an_uninterrupted_run(fleet, reference, tmp_path):
    cat = str(tmp_path / "killed.sqlite")
    p = _child(fleet, cat)
    t0 = time.monotonic()
    while _count(cat) < 15 and p.poll() is None and time.monotonic() - t0 < 60:
        time.sleep(0.02)
    assert p.poll() is None, "the batch finished before it could be killed"
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    n_kept = _count(cat)
    total = len(fleet["good"]) + len(fleet["bad"])
    assert 15 <= n_kept < total
    with sqlite3.connect(cat) as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        # Every kept log is whole: an ok outcome has its result row, a failed one its failure row.
        n_ok = db.execute("SELECT count(*) FROM outcomes WHERE status='ok'").fetchone()[0]
        assert db.execute("SELECT count(*) FROM results").fetchone()[0] == n_ok
    res = qi.batch.run([fleet["root"]], SPEC, catalog=cat, workers=2, progress=False)
    assert res.n_skipped == n_kept and res.n_done + res.n_failed == total - n_kept
    assert _table(cat) == _table(reference[0]), _diff(_table(cat), _table(reference[0]))


def test_two_batches_at_once_on_one_catalogue(fleet, reference, tmp_path):
    cat = str(tmp_path / "shared.sqlite")
    a, b = _child(fleet, cat), _child(fleet, cat)
    for p in (a, b):
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err.decode()[-2000:]
    with sqlite3.connect(cat) as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        n = db.execute("SELECT count(*) FROM results").fetchone()[0]
        assert n == len(fleet["good"])
    assert _table(cat) == _table(reference[0]), _diff(_table(cat), _table(reference[0]))


def test_cli_end_to_end_and_summary(fleet, tmp_path, capsys):
    cat = str(tmp_path / "cli.sqlite")
    src = [p for p, v, k in fleet["good"][:6]] + [os.path.join(fleet["root"], "bad", "*.txt")]
    rc = qi.cli.main(["batch", *src, "--axis", "roll", "--na", "1:4", "--nb", "1:3", "--nk", "1:2", "--catalog", cat, "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["done"] == 6 and out["failed"] == 1 and out["failures"][0]["stage"] == "read"
    rc = qi.cli.main(["batch", "--summary", "--catalog", cat, "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["vehicles"]["veh0"]["roll"]["dc_gain"]["n"] == 6
    assert qi.cli.main(["batch", "--summary", "--catalog", str(tmp_path / "missing.sqlite")]) == 2
    assert qi.cli.main(["batch", str(tmp_path / "nothing_here"), "--catalog", cat]) == 2


@pytest.mark.data
def test_shared_real_logs_end_to_end(shared_data, tmp_path, capsys):
    ulogs = sorted(str(p) for p in shared_data.rglob("*.ulg"))
    if not ulogs:
        pytest.skip("no ULog in the shared data")
    cat = str(tmp_path / "real.sqlite")
    rc = qi.cli.main(["batch", *ulogs, "--na", "1:4", "--nb", "1:4", "--nk", "1:3", "--catalog", cat, "--json", "--workers", "2"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["done"] + out["failed"] == len(set(ulogs)) - out["skipped"]
    with qi.batch.open(cat) as c:
        rows = c.rows()
        fails = c.failures()
    assert out["done"] == len({r["path"] for r in rows})
    for f in fails:
        assert f["stage"] in qi.batch.STAGES and f["message"]
    # A real log identified in the batch equals the one-by-one run.
    if rows:
        r = rows[0]
        d = qi.logs.rate_loop(qi.logs.open(r["path"]), axis=r["axis"])
        est, _ = d.split(0.7)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qi.QuadidWarning)
            m = qi.arx_sweep(est, None, na=range(1, 5), nb=range(1, 5), nk=range(1, 4)).best
        np.testing.assert_allclose(r["params"], m.params, rtol=1e-9, atol=1e-12)


def test_in_memory_records_equal_one_by_one_arx():
    from test_batch_fleet import flight

    recs = [flight(v, 0, 3000)[::-1] for v in range(6)]  # (y, u)
    recs.append((np.zeros(50), np.zeros(50)))
    out1 = qi.batch.fit_records(recs, 4, 2, 1, workers=1)
    out2 = qi.batch.fit_records(recs, 4, 2, 1, workers=2)
    assert isinstance(out1[-1], qi.QuadidError) and isinstance(out2[-1], qi.QuadidError)
    for i, (a, b) in enumerate(zip(out1[:-1], out2[:-1])):
        np.testing.assert_array_equal(a.params, b.params)
        y, u = recs[i]
        m = qi.arx(qi.IdData(y, u, 1.0), 4, 2, 1)
        np.testing.assert_allclose(a.params, m.params, rtol=1e-12, atol=1e-15)
        # And against numpy's least squares on the explicit regressor.
        t = np.arange(4, y.size)
        X = np.column_stack([-y[t - 1], -y[t - 2], -y[t - 3], -y[t - 4], u[t - 1], u[t - 2]])
        th = np.linalg.lstsq(X, y[t], rcond=None)[0]
        np.testing.assert_allclose(a.params, th, rtol=1e-8, atol=1e-10)
    sw = qi.batch.sweep_records(recs[:3], na=range(1, 6), nb=range(1, 4), nk=range(1, 3), workers=2)
    for i, s in enumerate(sw):
        y, u = recs[i]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qi.QuadidWarning)
            ref = qi.arx_sweep(qi.IdData(y, u, 1.0), None, na=range(1, 6), nb=range(1, 4), nk=range(1, 3))
        assert (s["na"], s["nb"], s["nk"]) == (ref.best.na, ref.best.nb, ref.best.nk)


def test_batch_models_equal_full_models_attribute_by_attribute():
    """fit_records builds its models without re-validation; they must be exactly the models
    quadid.arx builds (same attributes, same values), for (y, u) pairs and for IdData."""
    from test_batch_fleet import flight

    y, u = flight(0, 0, 2000)[::-1]
    y2 = np.column_stack([u, 0.3 * np.roll(u, 3)])
    d = qi.IdData(y, y2, 0.004, input_names=["tau", "aux"], output_names=["p"])
    for rec, data, nb, nk in (((y, u), qi.IdData(y, u, 1.0), [3], [2]), (d, d, [2, 1], [1, 3])):
        got = qi.batch.fit_records([rec], 3, nb, nk, workers=1)[0]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qi.QuadidWarning)
            ref = qi.arx(data, 3, nb, nk)
        assert type(got) is type(ref) and set(vars(got)) == set(vars(ref))
        for k, v in vars(ref).items():
            g = vars(got)[k]
            if isinstance(v, np.ndarray):
                assert g.dtype == v.dtype and g.shape == v.shape, k
                np.testing.assert_allclose(g, v, rtol=1e-12, atol=1e-15, err_msg=k)
            elif isinstance(v, float) and np.isnan(v):
                assert np.isnan(g), k
            elif k == "info":
                assert g.keys() == v.keys()
                assert g["excitation_checked"] == v["excitation_checked"] and g["n_experiments"] == v["n_experiments"]
                np.testing.assert_allclose([g["rss"], g["sigma2"]], [v["rss"], v["sigma2"]], rtol=1e-12)
            elif isinstance(v, float):
                assert g == pytest.approx(v, rel=1e-12, abs=1e-300), k
            else:
                assert g == v, k
        assert got.is_stable == ref.is_stable
        np.testing.assert_allclose(got.simulate(data), ref.simulate(data), rtol=1e-12, atol=1e-12)


def test_bad_records_cost_only_their_entry_and_inputs_are_not_modified():
    from test_batch_fleet import flight

    y, u = flight(1, 0, 1500)[::-1]
    y_nan = y.copy()
    y_nan[123] = np.nan
    u_big = u.copy()
    u_big[7] = 2e150
    keep = [a.copy() for a in (y, u, y_nan, u_big)]
    out = qi.batch.fit_records([(y, u), (y_nan, u), (y, u_big), (y.astype(np.float32), u.tolist())], 2, 2, 1, workers=2)
    assert isinstance(out[0], qi.ident.PolyModel) and isinstance(out[3], qi.ident.PolyModel)
    assert isinstance(out[1], qi.NonFiniteError) and out[1].index == 123 and out[1].count == 1
    assert type(out[2]) is qi.DataError and out[2].requested == 2e150 and out[2].limit == 1e150
    assert "rescale" in str(out[2])
    # float32 and list input give the same fit as float64 arrays (up to the float32 rounding of y).
    ref = qi.arx(qi.IdData(y.astype(np.float32).astype(float), u, 1.0), 2, 2, 1)
    np.testing.assert_allclose(out[3].params, ref.params, rtol=1e-10)
    for a, b in zip(keep, (y, u, y_nan, u_big)):
        np.testing.assert_array_equal(a, b)
    sw = qi.batch.sweep_records([(y, u), (y, u_big)], na=[1, 2], nb=[1, 2], nk=[1], workers=1)
    assert isinstance(sw[0], dict) and type(sw[1]) is qi.DataError


def test_content_hash_is_blake3_and_json_text_round_trips(tmp_path):
    from quadid import batch as qb

    e = tmp_path / "empty"
    e.write_bytes(b"")
    # BLAKE3 of the empty input (the BLAKE3 specification's test vector).
    assert qb._hash_file(str(e)) == "af1349b9f5f9a1a6a0404dea36dcc9499bcb25c9adc112b7cc9a93cae41f3262"
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_bytes(bytes(range(256)) * 5000)
    b.write_bytes(bytes(range(256)) * 4999 + bytes(range(255)) + b"\x00")
    assert qb._hash_file(str(a)) != qb._hash_file(str(b)) and len(qb._hash_file(str(a))) == 64
    with pytest.raises(FileNotFoundError):
        qb._hash_file(str(tmp_path / "missing"))
    with pytest.raises(IsADirectoryError):
        qb._hash_file(str(tmp_path))
    rng = np.random.default_rng(3)
    cov = rng.standard_normal((7, 7)) * 10.0 ** rng.integers(-300, 300, (7, 7))
    cases = [
        cov, cov.tolist(), [0.1, 1 / 3, -0.0, 5e-324, 1.7976931348623157e308], [float("nan"), 1.0, float("inf")],
        np.zeros((2, 0)), [], [[1.0, 2.0], [3.0]], [1, 2, 3], {"f": [1.5, float("nan")], "n": 2}, [True, False],
        [[1.0, None]], 2.5, "text",
    ]  # fmt: skip
    for v in cases:
        ref = json.dumps(qb._jsonable(v))
        got = qb._json_text(v)
        assert json.loads(got) == json.loads(ref), (v, got, ref)
        if isinstance(v, np.ndarray) and v.size:
            assert np.array_equal(np.array(json.loads(got)), v)  # every double exactly
    assert qb._json_text(None) is None


def test_spec_round_trip_and_hash():
    s = qi.batch.Spec(axes=["roll", "yaw"], na=[2, 1], split=None, vibration=True)
    d = s.to_dict()
    assert json.loads(json.dumps(d)) == d
    s2 = qi.batch.Spec.from_dict(d)
    assert s2 == s and s2.hash == s.hash and len(s.hash) == 64
    assert s.na == [1, 2]
    assert qi.batch.Spec(axes=["roll"]).hash != qi.batch.Spec(axes=["pitch"]).hash
    for bad in ({"axes": ["up"]}, {"model": "nn"}, {"split": 1.5}, {"criterion": "val_fit", "split": None}, {"job": 3}):
        with pytest.raises(qi.InvalidParameterError):
            qi.batch.Spec(**bad)
    with pytest.raises(qi.ResourceLimitError):
        qi.batch.Spec(na=range(200), nb=range(200), nk=range(200))


def _diff(a, b):
    ra, fa = a
    rb, fb = b
    out = [fa == fb, len(ra), len(rb)]
    for x, y in zip(ra, rb):
        for k in x:
            if x[k] != y[k]:
                out.append((k, x[k], y[k]))
                break
        if len(out) > 6:
            break
    return out
