"""qi.batch engines: worker processes (Python callables, timeouts, crashed workers) and Dask
distributed on a real LocalCluster; results equal the thread engine's bit for bit."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

import quadid as qi
from test_batch_fleet import make_fleet

SPEC_KW = {"axes": ["roll"], "na": range(1, 5), "nb": range(1, 4), "nk": range(1, 3)}


def slow_or_crash_job(path, spec):
    """A Python job: sleeps on 'slow' logs, kills its own process on 'crash' logs, raises on
    'raise' logs, and otherwise runs the built-in job."""
    name = os.path.basename(path)
    if "slow" in name:
        time.sleep(120)
    if "crash" in name:
        os.kill(os.getpid(), signal.SIGKILL)
    if "raise" in name:
        raise RuntimeError("this job refuses the log")
    return qi.batch.identify_log(path, spec)


@pytest.fixture(scope="module")
def small_fleet(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("small"))
    f = make_fleet(root, vehicles=2, flights=12, n=1200)
    f["root"] = root
    return f


def _rows(cat):
    with qi.batch.open(cat) as c:
        return sorted(({k: v for k, v in r.items() if k != "run_id"} for r in c.rows()), key=lambda r: r["path"])


def test_processes_isolate_timeouts_crashes_and_raising_jobs(small_fleet, tmp_path):
    import shutil

    good = [p for p, v, k in small_fleet["good"]]
    d = tmp_path / "mixed"
    d.mkdir()
    for i, p in enumerate(good[:3]):
        shutil.copy(p, d / f"ok_{i}.ulg")
    for i, tag in enumerate(("slow", "crash", "raise")):
        shutil.copy(good[6 + i], d / f"{tag}.ulg")
    spec = qi.batch.Spec(job=slow_or_crash_job, **SPEC_KW)
    t0 = time.monotonic()
    res = qi.batch.run([str(d)], spec, catalog=str(tmp_path / "p.sqlite"), workers=2, timeout_per_log=3.0, progress=False)
    # The sleeping log was stopped, not waited for (it sleeps 120 s).
    assert time.monotonic() - t0 < 110
    assert res.engine == "processes"
    stages = {os.path.basename(f["path"]): f["stage"] for f in res.failures}
    assert stages == {"slow.ulg": "timeout", "crash.ulg": "worker", "raise.ulg": "job"}
    assert res.n_done == 3
    # The same logs through the thread engine and the built-in job: equal results.
    ref = qi.batch.run(
        [str(d / f"ok_{i}.ulg") for i in range(3)],
        qi.batch.Spec(**SPEC_KW),
        catalog=str(tmp_path / "t.sqlite"),
        engine="threads",
        progress=False,
    )
    a = [{k: v for k, v in r.items() if k not in ("spec_hash",)} for r in _rows(str(tmp_path / "p.sqlite"))]
    b = [{k: v for k, v in r.items() if k not in ("spec_hash",)} for r in _rows(ref.catalog)]
    assert a == b


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as lc:
        with distributed.Client(lc) as client:
            yield lc, client


def test_dask_equals_local_bit_for_bit(small_fleet, cluster, tmp_path):
    _, client = cluster
    spec = qi.batch.Spec(**SPEC_KW)
    loc = qi.batch.run([small_fleet["root"]], spec, catalog=str(tmp_path / "l.sqlite"), workers=2, progress=False)
    dk = qi.batch.run(
        [small_fleet["root"]], spec, catalog=str(tmp_path / "d.sqlite"), engine="dask", client=client, progress=False
    )
    assert dk.n_done == loc.n_done == len(small_fleet["good"])
    assert sorted((f["path"], f["stage"]) for f in dk.failures) == sorted((f["path"], f["stage"]) for f in loc.failures)
    assert _rows(dk.catalog) == _rows(loc.catalog)


def test_dask_survives_a_worker_killed_mid_run(small_fleet, cluster, tmp_path):
    _, client = cluster
    spec = qi.batch.Spec(**{**SPEC_KW, "na": range(1, 9), "nb": range(1, 7)})
    out = {}

    def go():
        out["res"] = qi.batch.run(
            [small_fleet["root"]], spec, catalog=str(tmp_path / "k.sqlite"), engine="dask", client=client, progress=False
        )

    th = threading.Thread(target=go)
    th.start()
    pids = client.run(os.getpid)
    # Kill one worker process once the first logs are in the catalogue.
    import sqlite3

    t0 = time.monotonic()
    while time.monotonic() - t0 < 60 and th.is_alive():
        try:
            with sqlite3.connect(str(tmp_path / "k.sqlite"), timeout=10) as db:
                if db.execute("SELECT count(*) FROM outcomes").fetchone()[0] >= 3:
                    break
        except sqlite3.Error:
            pass
        time.sleep(0.02)
    os.kill(sorted(pids.values())[0], signal.SIGKILL)
    th.join(180)
    assert not th.is_alive()
    res = out["res"]
    assert res.n_done == len(small_fleet["good"]), res.failures
    ref = qi.batch.run([small_fleet["root"]], spec, catalog=str(tmp_path / "kr.sqlite"), workers=2, progress=False)
    assert _rows(res.catalog) == _rows(ref.catalog)
