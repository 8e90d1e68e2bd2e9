"""The hostile-input matrix over the blackbox paths of qi.logs: open/read_bytes with an index,
log_count, the Betaflight rate-loop preset and rate_loop_betaflight, and hostile bytes."""

from __future__ import annotations

import numpy as np
import pytest

import quadid as qi
from hostile import Entry, Path_, assert_clean
from test_logs_blackbox import START, log_bytes, svb, uvb


def _flight_bytes(n=800, second=True):
    head = (
        START + b"H Data version:2\nH I interval:32\nH P interval:1\n"
        b"H Field I name:loopIteration,time,axisP[0],axisI[0],axisD[0],axisF[0],setpoint[0],gyroADC[0],"
        b"motor[0],motor[1],motor[2],motor[3]\n"
        b"H Field I signed:0,0,1,1,1,1,1,1,0,0,0,0\nH Field I predictor:0,0,0,0,0,0,0,0,0,0,0,0\n"
        b"H Field I encoding:1,1,0,0,0,0,0,0,1,1,1,1\n"
        b"H Field P predictor:6,2,1,1,1,1,1,1,1,1,1,1\nH Field P encoding:9,0,0,0,0,0,0,0,0,0,0,0\n"
    )
    rng = np.random.default_rng(2)
    body = bytearray()
    for k in range(n):
        vals = rng.integers(-200, 200, 6)
        mot = rng.integers(100, 1000, 4)
        body += b"I" + uvb(k) + uvb(5000 + 2000 * k) + b"".join(svb(int(v)) for v in vals) + b"".join(uvb(int(v)) for v in mot)
    raw = head + bytes(body) + b"E\xffEnd of log\x00"
    if second:
        raw += raw
    return raw


@pytest.fixture(scope="module")
def bbfile(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzbb")
    p = d / "f.bbl"
    raw = _flight_bytes()
    p.write_bytes(raw)
    return str(p), raw


def test_fuzz_matrix_over_the_blackbox_paths(bbfile, tmp_path):
    path, raw = bbfile
    log = qi.logs.open(path)
    assert log.format == "blackbox" and log.complete and log.log_count == 2
    entries = [
        Entry("open index", qi.logs.open, (Path_(path),), {"index": 1}, extra=[("index", 2), ("index", 10**7)]),
        Entry(
            "read_bytes index",
            qi.logs.read_bytes,
            (raw,),
            {"index": 1},
            extra=[("arg0", raw[:300]), ("arg0", START), ("arg0", START + b"H Field I name:" + b"a," * 500 + b"\n")],
        ),
        Entry("log_count", qi.logs.log_count, (Path_(path),)),
        Entry(
            "rate_loop blackbox",
            qi.logs.rate_loop,
            (log,),
            {"axis": "roll", "min_duration": 0.5, "armed_only": True, "setpoint": True},
            extra=[("axis", "pitch"), ("rate", 1e7)],
        ),
        Entry(
            "rate_loop_betaflight",
            qi.logs.rate_loop_betaflight,
            (log,),
            {"axis": "roll", "input": "motor", "min_duration": 0.5},
            extra=[("input", "nope"), ("arg0", qi.logs.read_bytes(log_bytes(b"")))],
        ),
        Entry("FlightLog.__getitem__ main", log.__getitem__, ("main",), extra=[("arg0", ("main", 1))]),
        Entry("TopicData.__getitem__ gyro", log["main"].__getitem__, ("gyroADC[0]",)),
    ]
    n = assert_clean(entries, str(tmp_path), min_cases=80)
    print(f"qi.logs blackbox hostile matrix: {n} cases, 0 failures")


def test_hostile_blackbox_bytes_never_escape_the_contract():
    raw = _flight_bytes(200, second=False)
    rng = np.random.default_rng(4)
    for k in range(300):
        b = bytearray(raw)
        if k % 3 == 0:
            b = bytearray(START) + bytearray(rng.integers(0, 256, int(rng.integers(0, 3000))).astype(np.uint8).tobytes())
        elif k % 3 == 1:
            for i in rng.integers(62, len(b), int(rng.integers(1, 30))):
                b[i] = int(rng.integers(0, 256))
        else:
            b = b[: int(rng.integers(0, len(b)))]
        try:
            log = qi.logs.read_bytes(bytes(b))
        except qi.LogFormatError:
            assert not bytes(b).startswith(START)
            continue
        for key in log._topics:
            if log._topics[key]["decoded"]:
                td = log[key]
                for c in td:
                    assert np.all(np.isfinite(td[c].astype(np.float64)))
