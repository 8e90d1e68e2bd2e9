"""The hostile-input matrix over every public callable of qi.logs and the methods of its results."""

from __future__ import annotations

import numpy as np
import pytest

import quadid as qi
from hostile import Entry, Path_, assert_clean
from quadid import logs


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzlogs")
    n = 600
    t = 1_000_000 + 4000 * np.arange(n, dtype=np.uint64)
    rng = np.random.default_rng(1)
    u = rng.standard_normal((n, 3)).astype(np.float32)
    y = np.cumsum(u, axis=0).astype(np.float32) * np.float32(0.01)
    path = d / "f.ulg"
    qi.logs.write_ulog(path, {"vehicle_torque_setpoint": {"xyz": u}, "vehicle_angular_velocity": {"xyz": y}}, t)
    return str(path), t, u, y, d


def test_fuzz_matrix_over_qi_logs(flight, tmp_path):
    path, t, u, y, d = flight
    log = qi.logs.open(path)
    td = log["vehicle_angular_velocity"]
    raw = open(path, "rb").read()
    out = str(tmp_path / "w.ulg")
    entries = [
        Entry(
            "open", qi.logs.open, (Path_(path),), extra=[("topics", ["nope"]), ("fields", {"vehicle_angular_velocity": ["nope"]})]
        ),
        Entry("open topics", qi.logs.open, (Path_(path),), {"topics": ["vehicle_angular_velocity"]}),
        Entry(
            "read_bytes",
            qi.logs.read_bytes,
            (raw,),
            extra=[("arg0", raw[:100]), ("arg0", b"ULog\x01\x12\x35" + bytes(40)), ("arg0", b"")],
        ),
        Entry("detect", qi.logs.detect, (Path_(path),)),
        Entry(
            "write_ulog",
            qi.logs.write_ulog,
            (Path_(out), {"x": {"v": np.arange(5.0), "w": np.ones((5, 2), np.float32)}}, np.arange(5)),
            {
                "parameters": {"P": 1.5},
                "info": {"sys_name": "sim"},
                "messages": [(1, "INFO", "hello")],
                "start_timestamp": 0,
                "sync_every": 2,
            },
            extra=[
                ("arg2", np.arange(5)[::-1].copy()),
                ("arg1", {"x": {"v": np.arange(4.0)}}),
                ("arg1", {"x y": {"v": np.arange(5.0)}}),
                ("arg1", {"x": {"timestamp": np.arange(5.0)}}),
                ("arg1", {("x", 300): {"v": np.arange(5.0)}}),
                ("arg1", {"x": {"v": np.zeros((5, 0))}}),
                ("arg1", {"x": {"v": np.zeros((5, 70000), np.uint8)}}),
                ("arg1", {}),
                ("parameters", {"P": 2**40}),
                ("parameters", {"P": float("nan")}),
                ("info", {"k": float("inf")}),
                ("info", {"k": 2**70}),
                ("messages", [(1, 9, "x")]),
                ("messages", [(1, "INFO")]),
                ("messages", [(-1, "INFO", "x")]),
            ],
        ),
        Entry(
            "rate_loop",
            qi.logs.rate_loop,
            (log,),
            {"axis": "pitch", "rate": 200.0, "max_gap": 0.05, "min_duration": 0.5, "armed_only": True, "setpoint": False},
            extra=[("setpoint", True), ("rate", 1e7), ("rate", 1e-3)],
        ),
        Entry(
            "FlightLog.__getitem__",
            log.__getitem__,
            ("vehicle_angular_velocity",),
            extra=[("arg0", ("vehicle_angular_velocity", 5)), ("arg0", ("x", "y"))],
        ),
        Entry("FlightLog.instances", log.instances, ("vehicle_angular_velocity",)),
        Entry("FlightLog.topics", log.topics),
        Entry("FlightLog.topic_info", log.topic_info),
        Entry("FlightLog.summary", log.summary),
        Entry("FlightLog.__contains__", log.__contains__, ("vehicle_angular_velocity",)),
        Entry("TopicData.__getitem__", td.__getitem__, ("xyz[0]",)),
        Entry("FlightLog()", logs.FlightLog, ({},), skip={"arg0": "internal constructor from the core's dict"}),
        Entry(
            "cli_main",
            logs.cli_main,
            ([path],),
            extra=[("arg0", [path, "--topic", "nope"]), ("arg0", [path, "--topic", "vehicle_angular_velocity", "--csv", str(d)])],
        ),
    ]
    # FlightLog() is built by open(); its valid call needs the core's dict, so it is exercised there.
    entries = [e for e in entries if e.name != "FlightLog()"]
    for module, method in (("pandas", "to_pandas"), ("pyarrow", "to_arrow")):
        try:
            __import__(module)
            entries.append(Entry(f"FlightLog.{method}", getattr(log, method), ("vehicle_angular_velocity",), {"instance": 0}))
            entries.append(Entry(f"TopicData.{method}", getattr(td, method)))
        except ImportError:
            # Without the package both refuse with a typed error that says what to install.
            for fn in (lambda: getattr(log, method)("vehicle_angular_velocity"), getattr(td, method)):
                with pytest.raises(qi.InvalidParameterError, match=module):
                    fn()
    n = assert_clean(entries, str(tmp_path), min_cases=200)
    print(f"qi.logs hostile matrix: {n} cases, 0 failures")


def test_hostile_ulog_bytes_never_escape_the_contract():
    rng = np.random.default_rng(9)
    t = np.arange(200, dtype=np.uint64) * 4000
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = qi.logs.write_ulog(
            d + "/a.ulg", {"a": {"v": np.arange(200.0)}, "b": {"w": np.ones((200, 3), np.float32)}}, t, sync_every=20
        )
        raw = p.read_bytes()
    for k in range(300):
        b = bytearray(raw)
        if k % 2:
            b = bytearray(b"ULog\x01\x12\x35") + bytearray(
                rng.integers(0, 256, int(rng.integers(0, 3000))).astype(np.uint8).tobytes()
            )
        else:
            for i in rng.integers(16, len(b), int(rng.integers(1, 30))):
                b[i] = int(rng.integers(0, 256))
        try:
            log = qi.logs.read_bytes(bytes(b))
        except qi.LogFormatError:
            continue
        for key in log._topics:
            if log._topics[key]["decoded"]:
                log[key]


def test_rate_loop_on_damaged_logs_gives_clean_data_or_a_typed_error(flight):
    # Bytes of a rate-loop log overwritten at random (records, timestamps, headers): the rate
    # loop and the step response either give finite data in disjoint experiments in time order,
    # or a typed error; never a numpy warning (a silent cast or NaN) or an internal error.
    import warnings

    path, t, u, y, d = flight
    raw = open(path, "rb").read()
    rng = np.random.default_rng(21)
    ok = 0
    for _ in range(150):
        b = bytearray(raw)
        for i in rng.integers(16, len(b), int(rng.integers(1, 40))):
            b[i] = int(rng.integers(0, 256))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                log = qi.logs.read_bytes(bytes(b))
                data = qi.logs.rate_loop(log, axis="roll", min_duration=0.1)
                try:
                    qi.logs.step_response(data, "roll", window=0.2, response=0.1, min_activity=0.0)
                except qi.TooShortError:
                    pass
            except qi.QuadidError as e:
                assert not isinstance(e, qi.InternalError), e
                continue
        ts_us = data.ts * 1e6
        exps = data.experiments()
        assert len(exps) == len(data.start_timestamps) == data.n_experiments
        for k, e in enumerate(exps):
            assert np.all(np.isfinite(e.y)) and np.all(np.isfinite(e.u))
            assert (len(e) - 1) * data.ts >= 0.1 - 1e-9
            if k + 1 < len(exps):
                assert data.start_timestamps[k] + (len(e) - 1) * ts_us < data.start_timestamps[k + 1]
        assert sum(data.left_out.values()) <= len(t)
        ok += 1
    # Most damage leaves some rate-loop data.
    assert ok >= 30, ok
