"""qi.logs on logs with known truth: the ULog writer round trip, damage reports, the rate-loop
preset (frames, resampling, experiments) and the CLI."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

import quadid as qi
from quadid import logs


def _flight(tmp_path, n=2000, rate=250.0, dropout=None, armed=None, seed=3):
    """A synthetic PX4 rate loop: torque -> rate through y[k] = 0.9 y[k-1] + 0.5 u[k-1] per axis."""
    rng = np.random.default_rng(seed)
    dt_us = int(round(1e6 / rate))
    t = 1_000_000 + dt_us * np.arange(n, dtype=np.uint64)
    u = np.sign(rng.standard_normal((n, 3))).astype(np.float32) * np.float32(0.2)
    y = np.zeros((n, 3), dtype=np.float32)
    for k in range(1, n):
        y[k] = np.float32(0.9) * y[k - 1] + np.float32(0.5) * u[k - 1]
    topics = {
        "vehicle_torque_setpoint": {"xyz": u},
        "vehicle_angular_velocity": {"xyz": y},
    }
    ts = {"vehicle_torque_setpoint": t, "vehicle_angular_velocity": t}
    if armed is not None:
        at, av = armed
        topics["actuator_armed"] = {"armed": np.asarray(av, dtype=bool)}
        ts["actuator_armed"] = np.asarray(at, dtype=np.uint64)
    path = tmp_path / "flight.ulg"
    qi.logs.write_ulog(
        path,
        topics,
        ts,
        parameters={"MC_ROLLRATE_P": 0.15, "SYS_AUTOSTART": 4001},
        info={"sys_name": "PX4", "ver_sw_release": 0x010D00FF},
        messages=[(1_500_000, "INFO", "Takeoff detected"), (1_600_000, 4, "low battery", 3)],
        dropouts=dropout or [],
    )
    return path, t, u, y


def test_write_read_round_trip_is_exact(tmp_path):
    path, t, u, y = _flight(tmp_path)
    log = qi.logs.open(path)
    assert log.complete and not log.damage and log.format == "ulog"
    assert log.topics() == ["vehicle_angular_velocity", "vehicle_torque_setpoint"]
    av = log["vehicle_angular_velocity"]
    assert list(av) == ["timestamp", "t", "xyz[0]", "xyz[1]", "xyz[2]"]
    for i in range(3):
        assert av[f"xyz[{i}]"].dtype == np.float32
        assert np.array_equal(av[f"xyz[{i}]"], y[:, i])
    assert np.array_equal(av["timestamp"], t) and av["timestamp"].dtype == np.uint64
    assert np.array_equal(av.t, t * 1e-6)
    assert av.rate == pytest.approx(250.0, rel=1e-12)
    assert log.parameters == {"MC_ROLLRATE_P": float(np.float32(0.15)), "SYS_AUTOSTART": 4001}
    assert log.info == {"sys_name": "PX4", "ver_sw_release": 0x010D00FF}
    assert [(m.timestamp, m.level, m.text, m.tag) for m in log.messages] == [
        (1_500_000, "INFO", "Takeoff detected", None),
        (1_600_000, "WARNING", "low battery", 3),
    ]
    assert log.last_timestamp == int(t[-1])
    # The columns are read-only rows of one array per run of same-typed fields, and cannot be
    # made writeable again (numpy refuses once the owning array is read-only).
    col = av["xyz[1]"]
    assert not col.flags.writeable and col.shape == (len(t),) and col.strides == (4,)
    with pytest.raises(ValueError):
        col.setflags(write=True)
    with pytest.raises(ValueError):
        av["timestamp"][0] = 1


def test_topic_columns_are_a_dict_with_seconds_after_the_timestamp(tmp_path):
    t = (np.arange(40, dtype=np.uint64) * 4000 + 1_000_003).astype(np.uint64)
    path = tmp_path / "t.ulg"
    qi.logs.write_ulog(
        path,
        {"a": {"t": np.arange(40, dtype=np.float32), "x": np.ones(40)}, "b": {"y": np.arange(40, dtype=np.int16)}},
        {"a": t, "b": t},
    )
    log = qi.logs.open(path)
    a, b = log["a"], log["b"]
    assert isinstance(b, dict) and list(b) == ["timestamp", "t", "y"] and len(b) == 3
    # Seconds as numpy computes them from the integer microseconds (bit for bit).
    assert np.array_equal(b["t"], t.astype(np.float64) * 1e-6) and b["t"].dtype == np.float64
    assert b.t is b["t"]
    # A field of the log named "t" keeps its key; the seconds stay at .t.
    assert list(a) == ["timestamp", "t", "x"]
    assert a["t"].dtype == np.float32 and np.array_equal(a["t"], np.arange(40, dtype=np.float32))
    assert np.array_equal(a.t, t.astype(np.float64) * 1e-6)
    # A one-column run (the timestamp here) is handed over as its own array, read-only for good.
    for col in (b["timestamp"], b["t"], b["y"]):
        assert not col.flags.writeable
        with pytest.raises(ValueError):
            col.setflags(write=True)
    with pytest.raises(qi.logs.MissingTopicError, match=r"b\[0\] has no decoded field 'nope'; fields: timestamp, t, y") as e:
        b["nope"]
    assert e.value.missing == "nope"
    with pytest.raises(qi.logs.MissingTopicError):
        b[3]
    assert b.get("nope") is None and "y" in b and "nope" not in b
    # The log's columns cannot be replaced or removed; a copy can.
    for edit in (
        lambda: b.__setitem__("y", np.zeros(40)),
        lambda: b.__delitem__("y"),
        lambda: b.pop("y"),
        lambda: b.update(y=1),
        lambda: b.clear(),
        lambda: b.setdefault("z", 1),
        lambda: b.popitem(),
    ):
        with pytest.raises(qi.errors.InvalidParameterError, match="read-only"):
            edit()
    assert list(log["b"]) == ["timestamp", "t", "y"]
    mine = dict(b)
    mine["z"] = mine.pop("y")
    assert list(mine) == ["timestamp", "t", "z"] and list(b) == ["timestamp", "t", "y"]
    # copy and pickle rebuild the same topic.
    import copy
    import pickle

    for c in (copy.copy(b), copy.deepcopy(b), pickle.loads(pickle.dumps(b))):
        assert type(c) is qi.logs.TopicData and list(c) == list(b) and c.name == "b" and c.n_records == 40
        assert all(np.array_equal(c[k], b[k]) for k in b) and c.fields == b.fields
    ca = pickle.loads(pickle.dumps(a))
    assert np.array_equal(ca.t, a.t) and ca["t"].dtype == np.float32


def test_pyulog_reads_our_ulog_identically(tmp_path):
    pyulog = pytest.importorskip("pyulog")
    path, t, u, y = _flight(tmp_path, n=300)
    ref = pyulog.ULog(str(path))
    assert not ref.file_corruption
    d = ref.get_dataset("vehicle_torque_setpoint")
    assert np.array_equal(d.data["xyz[1]"], u[:, 1]) and np.array_equal(d.data["timestamp"], t)
    assert ref.initial_parameters["SYS_AUTOSTART"] == 4001
    assert [m.message for m in ref.logged_messages] == ["Takeoff detected"]
    assert [m.message for m in ref.logged_messages_tagged[3]] == ["low battery"]


def test_multi_instance_and_every_dtype(tmp_path):
    n = 7
    t = np.arange(n, dtype=np.uint64) * 1000
    cols = {
        "a": np.arange(n, dtype=np.int8) - 3,
        "b": np.arange(n, dtype=np.uint16),
        "c": -np.arange(n, dtype=np.int64) * 10**15,
        "d": np.arange(n, dtype=np.uint64) * 2**60,
        "e": np.linspace(0, 1, n),
        "f": np.array([True, False] * 3 + [True]),
        "g": np.arange(2 * n, dtype=np.int32).reshape(n, 2),
    }
    p = qi.logs.write_ulog(tmp_path / "m.ulg", {("sensor_x", 0): cols, ("sensor_x", 2): cols}, t)
    log = qi.logs.open(p)
    assert log.instances("sensor_x") == [0, 2]
    s2 = log["sensor_x", 2]
    for k in "abcde":
        assert s2[k].dtype == cols[k].dtype and np.array_equal(s2[k], cols[k]), k
    assert s2["f"].dtype == np.int8 and np.array_equal(s2["f"], cols["f"].astype(np.int8))
    assert np.array_equal(s2["g[1]"], cols["g"][:, 1])
    with pytest.raises(logs.MissingTopicError, match=r"instances: \[0, 2\]"):
        log["sensor_x", 1]
    with pytest.raises(KeyError):
        log["nothing"]


def test_truncated_and_damaged_files_report_what_was_skipped(tmp_path):
    path, t, u, y = _flight(tmp_path, n=500)
    b = path.read_bytes()
    full = qi.logs.read_bytes(b)
    # The file ends with a sync message (11 bytes, after every 500 records) preceded by the last
    # vehicle_angular_velocity record: cutting 18 bytes cuts into that record.
    assert b[-11:-8] == bytes([8, 0, ord("S")])
    cut = qi.logs.read_bytes(b[:-18])
    assert not cut.complete and cut.damage[-1].end == len(b) - 18 and "cut by the end" in cut.damage[-1].reason
    n_full = full["vehicle_angular_velocity"].n_records
    assert cut["vehicle_angular_velocity"].n_records == n_full - 1
    # 64 zero bytes in the middle: skipped, and reading resumes at the next sync or valid pair of messages.
    d = bytearray(b)
    mid = len(d) // 2
    d[mid : mid + 64] = bytes(64)
    dm = qi.logs.read_bytes(bytes(d))
    assert not dm.complete
    hit = [x for x in dm.damage if x.start <= mid + 64 and x.end >= mid]
    assert hit, dm.damage
    # The 64 bytes overlap 3 or 4 messages of 3 + 2 + 8 + 12 = 25 bytes. Those whose header was
    # zeroed are lost; the first one keeps its header when the zeros start inside its payload, and
    # is then read with zeroed values (no reader can tell). So 2 to 4 records are lost.
    names = ["vehicle_angular_velocity", "vehicle_torque_setpoint"]
    lost = sum(full[k].n_records - dm[k].n_records for k in names)
    assert 2 <= lost <= 4, lost
    for k in names:
        foreign = ~np.isin(dm[k]["timestamp"], t)
        assert foreign.sum() <= 1, k


def test_unknown_message_type_is_skipped_without_damage(tmp_path):
    path, *_ = _flight(tmp_path, n=50)
    b = path.read_bytes()
    # Insert a well-framed message of a type ULog does not define right after the header's flag bits.
    extra = struct.pack("<HB", 4, ord("X")) + b"abcd"
    pos = 16 + 3 + 40
    log = qi.logs.read_bytes(b[:pos] + extra + b[pos:])
    assert log.complete
    assert log.damage and "unknown type 0x58" in log.damage[0].reason
    assert log["vehicle_angular_velocity"].n_records == 50


def test_dataflash_is_read_and_blackbox_recognised_and_refused(tmp_path):
    bin_ = tmp_path / "a.bin"
    bin_.write_bytes(bytes([0xA3, 0x95, 0x80, 0x80, 89]) + bytes(100))
    df = qi.logs.open(bin_)  # a FMT without a name, then zeros: read as damaged, nothing decoded
    assert df.format == "dataflash" and not df.complete and df.topics() == []
    assert "FMT message skipped" in df.damage[0].reason and df.damage[-1].end == 105
    # A blackbox file cut inside its headers is read: no frames, not complete.
    bb = tmp_path / "a.txt"
    bb.write_bytes(b"H Product:Blackbox flight data recorder by Nicholas Sherlock\nH Data version:2\n")
    log = qi.logs.open(bb)
    assert log.format == "blackbox" and not log.complete and "main" not in log
    empty = tmp_path / "e.ulg"
    empty.write_bytes(b"")
    with pytest.raises(qi.LogFormatError, match="an empty file"):
        qi.logs.open(empty)


def test_rate_loop_frames_grid_and_known_truth(tmp_path):
    path, t, u, y = _flight(tmp_path)
    log = qi.logs.open(path)
    for axis, i, sign in (("roll", 0, 1.0), ("pitch", 1, -1.0), ("yaw", 2, -1.0)):
        data = qi.logs.rate_loop(log, axis=axis)
        assert data.frame == "FLU" and data.source_frame == "FRD" and data.axis == axis
        assert data.ts == pytest.approx(0.004) and data.n_experiments == 1
        # Grid times coincide with the records: the resampled data is the logged data, FLU signs.
        assert np.array_equal(data.y, sign * y[:, i].astype(float))
        assert np.array_equal(data.u[:, 0], sign * u[:, i].astype(float))
        # ARX(1,1,1) recovers the simulated plant exactly (noise-free, FLU sign cancels in a, b).
        m = qi.arx(data, 1, 1, 1)
        np.testing.assert_allclose(m.a, [1.0, -0.9], atol=1e-6)
        np.testing.assert_allclose(np.ravel(m.b)[-1], 0.5, atol=1e-6)


def test_rate_loop_resamples_zero_order_hold_and_linear(tmp_path):
    # Input at 100 Hz, output at 250 Hz: the grid runs at 100 Hz (the slower channel).
    tu = 1_000_000 + 10_000 * np.arange(300, dtype=np.uint64)
    ty = 1_000_000 + 4_000 * np.arange(750, dtype=np.uint64)
    u = np.sin(np.arange(300) * 0.1).astype(np.float32)
    yv = np.cos(np.arange(750) * 0.04)
    p = qi.logs.write_ulog(
        tmp_path / "r.ulg",
        {
            "vehicle_torque_setpoint": {"xyz": np.column_stack([u, u, u])},
            "vehicle_angular_velocity": {"xyz": np.column_stack([yv, yv, yv]).astype(np.float32)},
        },
        {"vehicle_torque_setpoint": tu, "vehicle_angular_velocity": ty},
    )
    data = qi.logs.rate_loop(qi.logs.open(p), axis="roll", min_duration=0.5)
    assert data.ts == pytest.approx(0.01)
    g = 1_000_000 + 10_000 * np.arange(len(data))
    assert np.array_equal(data.u[:, 0], u[: len(data)].astype(float))
    np.testing.assert_allclose(data.y, np.interp(g, ty.astype(float), yv.astype(np.float32).astype(float)), atol=1e-12)
    assert "zero-order hold" in data.method and "linear interpolation" in data.method


def test_rate_loop_splits_at_dropouts_gaps_and_arming(tmp_path):
    n = 2500
    t0 = 1_000_000
    armed = ([t0, t0 + 4_000 * 1200, t0 + 4_000 * 1300], [True, False, True])
    path, t, u, y = _flight(tmp_path, n=n, dropout=[(t0 + 4_000 * 600, 20)], armed=armed)
    data = qi.logs.rate_loop(qi.logs.open(path), axis="roll")
    # Armed [0, 1200) with a dropout at 600 -> two spans; armed again from 1300 -> a third.
    assert data.n_experiments == 3
    starts = [round(s * 1e6) for s in data._t_start]
    assert starts[0] == t0
    assert starts[1] == t0 + 4_000 * 600 + 20_000
    assert starts[2] == t0 + 4_000 * 1300
    lens = [len(e) for e in data.experiments()]
    assert lens[0] == 601 and lens[2] == n - 1300
    whole = qi.logs.rate_loop(qi.logs.open(path), axis="roll", armed_only=False)
    assert whole.n_experiments == 2


def _ulog_messages(b):
    """(position, type, payload start, payload size) of every message of ULog bytes ``b``
    after the 16-byte header, from the message headers (u16 size, u8 type)."""
    pos, out = 16, []
    while pos + 3 <= len(b):
        size = int.from_bytes(b[pos : pos + 2], "little")
        out.append((pos, b[pos + 2], pos + 3, size))
        pos += 3 + size
    return out


def _record_starts(b, topic):
    """Where each record of ``topic`` starts in ULog bytes ``b`` (after its 2-byte msg_id), in
    record order; 'A' messages map a msg_id to its topic."""
    ids, out = {}, []
    for _, kind, body, size in _ulog_messages(b):
        if kind == ord("A"):
            ids[int.from_bytes(b[body + 1 : body + 3], "little")] = bytes(b[body + 3 : body + size]).decode()
        elif kind == ord("D") and ids.get(int.from_bytes(b[body : body + 2], "little")) == topic:
            out.append(body + 2)
    return out


def _set_record_times(path, topic, times):
    """Overwrites the timestamps of ``topic``'s records in the ULog at ``path``: record k gets
    ``times[k]`` where that is not None (the writer puts ``timestamp`` first in a record)."""
    b = bytearray(path.read_bytes())
    for k, r in enumerate(_record_starts(b, topic)):
        if times[k] is not None:
            b[r : r + 8] = int(times[k]).to_bytes(8, "little")
    path.write_bytes(bytes(b))


def test_rate_loop_leaves_out_records_whose_clock_went_back(tmp_path):
    # Records 1000-1099 of the rate topic carry the times of records 500-599 again (a clock
    # that went back over logged time): they cannot sit on one time axis with the first ones.
    path, t, u, y = _flight(tmp_path, n=2000)
    times = [None] * 2000
    for k in range(1000, 1100):
        times[k] = t[k - 500]
    _set_record_times(path, "vehicle_angular_velocity", times)
    data = qi.logs.rate_loop(qi.logs.open(path), axis="roll")
    # Two experiments: records 0-999 and 1100-1999 (the jump from 599's time to 1100's is a gap).
    assert data.n_experiments == 2
    e0, e1 = data.experiments()
    assert np.array_equal(e0.y, y[:1000, 0].astype(float)) and np.array_equal(e0.u[:, 0], u[:1000, 0].astype(float))
    assert np.array_equal(e1.y, y[1100:, 0].astype(float)) and np.array_equal(e1.u[:, 0], u[1100:, 0].astype(float))
    assert data.start_timestamps == [int(t[0]), int(t[1100])]
    assert data.left_out == {"vehicle_angular_velocity.xyz[0]": 100}
    assert "left out (100 of vehicle_angular_velocity.xyz[0])" in data.method
    # In time order nothing is left out.
    (tmp_path / "c").mkdir()
    clean, *_ = _flight(tmp_path / "c", n=2000)
    assert qi.logs.rate_loop(qi.logs.open(clean), axis="roll").left_out == {}


def test_rate_loop_splits_around_a_record_with_a_wrong_time(tmp_path):
    # One record stamped far in the past (a damaged record) splits the run around it; it
    # overlaps no logged time, so nothing is left out, and no record is resampled across it.
    path, t, u, y = _flight(tmp_path, n=2000)
    times = [None] * 2000
    times[700] = 5
    _set_record_times(path, "vehicle_angular_velocity", times)
    data = qi.logs.rate_loop(qi.logs.open(path), axis="roll")
    assert data.n_experiments == 2 and data.left_out == {}
    e0, e1 = data.experiments()
    assert np.array_equal(e0.y, y[:700, 0].astype(float))
    assert np.array_equal(e1.y, y[701:, 0].astype(float)) and np.array_equal(e1.u[:, 0], u[701:, 0].astype(float))


def test_rate_loop_record_stamped_a_little_early_costs_that_record(tmp_path):
    # Record 800 stamped 1 ms before record 799: it lies in time already logged and is left
    # out; the records after it keep their place (the run is cut around it, not dropped).
    path, t, u, y = _flight(tmp_path, n=2000)
    times = [None] * 2000
    times[800] = int(t[799]) - 1000
    _set_record_times(path, "vehicle_angular_velocity", times)
    data = qi.logs.rate_loop(qi.logs.open(path), axis="roll")
    assert data.left_out == {"vehicle_angular_velocity.xyz[0]": 1}
    assert data.n_experiments == 2
    e0, e1 = data.experiments()
    assert np.array_equal(e0.y, y[:800, 0].astype(float))
    assert np.array_equal(e1.y, y[801:, 0].astype(float)) and np.array_equal(e1.u[:, 0], u[801:, 0].astype(float))


def test_runs_of_records_out_of_time_order_are_cut_to_disjoint_time():
    rng = np.random.default_rng(5)
    for _ in range(300):
        n = int(rng.integers(1, 80))
        steps = rng.choice([-300, -40, -1, 0, 1, 10, 10, 10, 10, 500], size=n)
        t = (10_000 + np.cumsum(steps)).astype(np.int64)
        runs = logs._segments(t, 50)
        kept, out = logs._disjoint(t, runs)
        # Every record is kept once or counted as left out.
        assert out + sum(r[3] - r[2] + 1 for r in kept) == n
        for a, b in zip(kept, kept[1:]):
            assert a[1] < b[0]  # sorted by time, disjoint
        for r in kept:
            seg = t[r[2] : r[3] + 1]
            assert seg[0] == r[0] and seg[-1] == r[1] and np.all(np.diff(seg) >= 0)
            assert any(q[2] <= r[2] and r[3] <= q[3] for q in runs)  # inside one run of records
        # Records in time order: one run per gap-free stretch, nothing left out.
        mono = np.sort(t)
        kept, out = logs._disjoint(mono, logs._segments(mono, 50))
        assert out == 0 and len(kept) == len(logs._segments(mono, 50))


def test_rate_loop_drops_a_signalling_nan_without_a_numpy_warning(tmp_path):
    # Record 900's roll rate overwritten with a signalling NaN (random bytes of a damaged log can
    # be one): casting it to float64 sets numpy's "invalid value" flag. The rate loop keeps the
    # finite runs around it and warns of nothing.
    import warnings

    path, t, u, y = _flight(tmp_path, n=2000)
    b = bytearray(path.read_bytes())
    r = _record_starts(b, "vehicle_angular_velocity")[900]
    b[r + 8 : r + 12] = struct.pack("<I", 0x7F800001)  # xyz[0], after the timestamp
    path.write_bytes(bytes(b))
    log = qi.logs.open(path)
    assert np.isnan(log["vehicle_angular_velocity"]["xyz[0]"][900])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        data = qi.logs.rate_loop(log, axis="roll")
    assert data.n_experiments == 2
    e0, e1 = data.experiments()
    assert np.array_equal(e0.y, y[:900, 0].astype(float)) and np.array_equal(e1.y, y[901:, 0].astype(float))


def test_rate_loop_with_thousands_of_gaps(tmp_path):
    # 1500 bursts of 10 records at 1 kHz, 5 ms apart: 1500 experiments of 10 samples each,
    # exactly the logged samples (the spans of every channel are intersected in one sweep).
    k = np.arange(15000)
    t = (1_000_000 + 1000 * k + 5000 * (k // 10)).astype(np.uint64)
    v = np.sin(0.01 * k).astype(np.float32)
    p = qi.logs.write_ulog(
        tmp_path / "g.ulg",
        {
            "vehicle_torque_setpoint": {"xyz": np.column_stack([v, v, v])},
            "vehicle_angular_velocity": {"xyz": np.column_stack([v, v, v])},
        },
        {"vehicle_torque_setpoint": t, "vehicle_angular_velocity": t},
    )
    data = qi.logs.rate_loop(qi.logs.open(p), axis="roll", min_duration=0.005)
    assert data.n_experiments == 1500
    assert data.start_timestamps == [int(x) for x in t[::10]]
    exps = data.experiments()
    assert all(len(e) == 10 for e in exps)
    assert np.array_equal(np.concatenate([e.y for e in exps]), v.astype(float))
    assert np.array_equal(np.concatenate([e.u[:, 0] for e in exps]), v.astype(float))


def _pairwise(a, b):
    """Every non-empty overlap of a span of a with a span of b, sorted (the definition)."""
    return sorted((max(s1, s2), min(e1, e2)) for s1, e1 in a for s2, e2 in b if min(e1, e2) > max(s1, s2))


def _random_spans(rng, n, disjoint):
    if disjoint:
        # Sorted cut points: consecutive pairs are disjoint spans, some touching, some empty.
        pts = np.sort(rng.integers(0, 200, 2 * n))
        spans = [(int(pts[2 * i]), int(pts[2 * i + 1])) for i in range(n)]
        if n > 1:
            spans.append((spans[0][1], spans[1][0]))  # touches both neighbours
        return [spans[i] for i in rng.permutation(len(spans))]
    return [(int(a), int(a + rng.integers(-5, 40))) for a in rng.integers(0, 200, n)]


def test_span_intersection_and_subtraction_against_their_definitions():
    rng = np.random.default_rng(11)
    for _ in range(400):
        a = _random_spans(rng, int(rng.integers(0, 12)), True)
        b = _random_spans(rng, int(rng.integers(0, 12)), True)
        # Disjoint spans (touching allowed): exactly the pairwise overlaps.
        assert logs._intersect(a, b) == _pairwise(a, b)
        # Subtracting: the removed spans taken out one after the other, as intervals.
        removed = _random_spans(rng, int(rng.integers(0, 6)), False)
        ref = [p for p in a if p[1] > p[0]]
        for s_off, e_off in removed:
            ref = sorted(q for s, e in ref for q in ((s, min(e, s_off)), (max(s, e_off), e)) if q[1] > q[0])
        got = logs._subtract(a, removed)
        # The same time covered, in sorted disjoint spans (overlapping leftovers of reversed
        # removed spans are merged).
        cover = lambda spans: {x for s, e in spans for x in range(s, e)}  # noqa: E731
        assert cover(got) == cover(ref)
        assert all(got[i][1] <= got[i + 1][0] for i in range(len(got) - 1))
        # Overlapping input spans are merged first: the result covers the common time once.
        c = _random_spans(rng, int(rng.integers(0, 12)), False)
        got = logs._intersect(c, b)
        assert cover(got) == cover(c) & cover(b)
        assert all(got[i][1] <= got[i + 1][0] for i in range(len(got) - 1))


def test_rate_loop_refuses_a_float_timestamp(tmp_path):
    # The format of the rate topic redefined with a float64 timestamp (same size, so the
    # records still read): its times are not microseconds, and must not be cast silently.
    path, *_ = _flight(tmp_path, n=300)
    b = path.read_bytes()
    old = b"vehicle_angular_velocity:uint64_t timestamp;float[3] xyz;"
    new = b"vehicle_angular_velocity:double timestamp;float[3] xyz;"
    i = b.index(old)
    assert b[i - 1 : i] == b"F"
    path.write_bytes(b[: i - 3] + len(new).to_bytes(2, "little") + b"F" + new + b[i + len(old) :])
    log = qi.logs.open(path)
    assert log["vehicle_angular_velocity"]["timestamp"].dtype == np.float64
    with pytest.raises(qi.LogFormatError, match="vehicle_angular_velocity.timestamp is float64"):
        qi.logs.rate_loop(log, axis="roll")
    with pytest.raises(qi.LogFormatError, match="not an integer count of microseconds"):
        qi.logs.step_response(log, "roll")


def test_rate_loop_missing_topics_are_named(tmp_path):
    t = np.arange(10, dtype=np.uint64) * 1000
    p = qi.logs.write_ulog(tmp_path / "g.ulg", {"sensor_combined": {"gyro_rad": np.zeros((10, 3), np.float32)}}, t)
    with pytest.raises(logs.MissingTopicError, match="vehicle_torque_setpoint, actuator_controls_0"):
        qi.logs.rate_loop(qi.logs.open(p))


def test_writer_refuses_bad_specs(tmp_path):
    t = np.arange(3, dtype=np.uint64)
    with pytest.raises(qi.ShapeError):
        qi.logs.write_ulog(tmp_path / "a.ulg", {"x": {"v": np.zeros(4)}}, t)
    with pytest.raises(qi.InvalidParameterError, match="non-decreasing"):
        qi.logs.write_ulog(tmp_path / "a.ulg", {"x": {"v": np.zeros(3)}}, t[::-1])
    with pytest.raises(qi.DTypeError):
        qi.logs.write_ulog(tmp_path / "a.ulg", {"x": {"v": np.zeros(3, complex)}}, t)
    with pytest.raises(qi.InvalidParameterError, match="timestamp"):
        qi.logs.write_ulog(tmp_path / "a.ulg", {"x": {"timestamp": np.zeros(3)}}, t)
    with pytest.raises(qi.InvalidParameterError):
        qi.logs.write_ulog(tmp_path / "a.ulg", {"bad name": {"v": np.zeros(3)}}, t)
    with pytest.raises(qi.InvalidParameterError, match="float32"):
        qi.logs.write_ulog(tmp_path / "a.ulg", {"x": {"v": np.zeros(3)}}, t, parameters={"P": 1e300})
    assert not (tmp_path / "a.ulg").exists()


def test_cli_summary_and_csv(tmp_path, capsys):
    path, t, u, y = _flight(tmp_path, n=100)
    assert logs.cli_main([str(path)]) == 0
    out = capsys.readouterr().out
    assert "PX4 ULog" in out and "vehicle_angular_velocity" in out and "complete: yes" in out and "250.0" in out
    assert logs.cli_main([str(path), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["complete"] and {r["name"] for r in s["topics"]} == {"vehicle_angular_velocity", "vehicle_torque_setpoint"}
    out_csv = tmp_path / "av.csv"
    assert logs.cli_main([str(path), "--topic", "vehicle_angular_velocity", "--csv", str(out_csv)]) == 0
    rows = out_csv.read_text().splitlines()
    assert rows[0] == "timestamp,t,xyz[0],xyz[1],xyz[2]" and len(rows) == 101
    first = rows[1].split(",")
    assert int(first[0]) == int(t[0]) and float(first[3]) == float(y[0, 1])
    bad = tmp_path / "bad.ulg"
    bad.write_text("hello")
    assert logs.cli_main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "LogFormatError" in err
    assert logs.cli_main([str(tmp_path / "missing.ulg")]) == 2
    assert logs.cli_main([str(path), "--csv", str(out_csv)]) == 2
    assert logs.cli_main(["--help"]) == 0
    help_text = capsys.readouterr().out
    for opt in ("--topic", "--instance", "--csv", "--json"):
        assert opt in help_text


def _open_fds():
    import os

    return len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else None


@pytest.mark.parametrize("map_from", [0, 1 << 40])
def test_mapped_and_read_files_decode_identically(tmp_path, monkeypatch, map_from):
    """A file at or above MAP_FROM_BYTES is decoded in place over a memory map, a smaller one from
    one read; both give what the bytes decode to, and the map is closed afterwards."""
    path, t, u, y = _flight(tmp_path, n=3000)
    raw = path.read_bytes()
    ref = qi.logs.read_bytes(raw)
    monkeypatch.setattr(logs, "MAP_FROM_BYTES", map_from)
    seen = []
    real = logs._log_bytes

    def spy(p):
        cm = real(p)
        data = cm.__enter__()
        seen.append(isinstance(data, np.ndarray))
        return _Wrapped(cm, data)

    monkeypatch.setattr(logs, "_log_bytes", spy)
    fds = _open_fds()
    log = qi.logs.open(path)
    assert seen == [map_from == 0]
    assert _open_fds() == fds
    av = log["vehicle_angular_velocity"]
    assert np.array_equal(av["timestamp"], t)
    for i in range(3):
        assert np.array_equal(av[f"xyz[{i}]"], y[:, i])
        assert np.array_equal(log["vehicle_torque_setpoint"][f"xyz[{i}]"], u[:, i])
    assert log.parameters == ref.parameters and log.topic_info() == ref.topic_info()
    assert qi.logs.log_count(path) == 1
    # A cut file read through a map reports the same damage as its bytes.
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(raw[:-18])
    assert qi.logs.open(cut).damage == qi.logs.read_bytes(raw[:-18]).damage != []


class _Wrapped:
    def __init__(self, cm, data):
        self.cm, self.data = cm, data

    def __enter__(self):
        return self.data

    def __exit__(self, *exc):
        return self.cm.__exit__(*exc)


def test_mapping_an_empty_or_non_log_file_refuses_cleanly(tmp_path, monkeypatch):
    monkeypatch.setattr(logs, "MAP_FROM_BYTES", 0)
    empty = tmp_path / "empty.ulg"
    empty.write_bytes(b"")
    with pytest.raises(qi.LogFormatError, match="found"):
        qi.logs.open(empty)
    junk = tmp_path / "junk.ulg"
    junk.write_bytes(b"PK\x03\x04" + bytes(5000))
    with pytest.raises(qi.LogFormatError, match="50 4b 03 04"):
        qi.logs.open(junk)
    with pytest.raises(qi.LogFormatError):
        qi.logs.log_count(junk)
    with pytest.raises(qi.InvalidParameterError, match="regular file"):
        qi.logs.open(tmp_path)


def test_core_takes_bytes_or_a_contiguous_uint8_array(tmp_path):
    """The private decode entry: bytes, a read-only or a writable uint8 array give one decode;
    other objects, dtypes, shapes and strides are refused with a typed error."""
    from quadid import _core

    path, t, u, y = _flight(tmp_path, n=200)
    raw = path.read_bytes()
    ref = _core.logs_read_log(raw, 0)
    ro = np.frombuffer(raw, dtype=np.uint8)
    rw = ro.copy()
    for data in (ro, rw):
        d = _core.logs_read_log(data, 0)
        assert d["topics"][0]["n_records"] == ref["topics"][0]["n_records"] == 200
        assert d["parameters"] == ref["parameters"]
    assert _core.logs_log_count(rw) == 1
    doubled = np.repeat(ro, 2)
    for bad in ("text", bytearray(raw), ro.astype(np.int16), ro.reshape(1, -1), doubled[::2], None):
        with pytest.raises(qi.InvalidParameterError, match="uint8"):
            _core.logs_read_log(bad, 0)


def test_topic_tables_for_arrow_and_pandas(tmp_path):
    """to_arrow hands the numeric columns over without a copy and names the topic in the schema;
    to_pandas gives the same columns; text fields become string columns."""
    pa = pytest.importorskip("pyarrow")
    pytest.importorskip("pandas")
    path, t, u, y = _flight(tmp_path, n=300)
    log = qi.logs.open(path)
    td = log["vehicle_angular_velocity"]
    tab = log.to_arrow("vehicle_angular_velocity")
    assert tab.column_names == list(td) == ["timestamp", "t", "xyz[0]", "xyz[1]", "xyz[2]"]
    assert tab.schema.field("timestamp").type == pa.uint64() and tab.schema.field("xyz[1]").type == pa.float32()
    assert tab.schema.field("t").type == pa.float64()
    assert tab.schema.metadata == {b"topic": b"vehicle_angular_velocity", b"instance": b"0"}
    assert tab.num_rows == 300
    col = tab.column("xyz[1]").chunk(0)
    assert np.array_equal(col.to_numpy(), y[:, 1])
    # The Arrow data buffer is the log's array itself.
    assert col.buffers()[1].address == td["xyz[1]"].ctypes.data
    assert np.array_equal(tab.column("timestamp").to_numpy(), t)
    df = log.to_pandas("vehicle_angular_velocity", instance=0)
    assert list(df.columns) == list(td) and len(df) == 300
    assert np.array_equal(df["xyz[2]"].to_numpy(), y[:, 2]) and df["timestamp"].dtype == np.uint64
    # DataFlash text fields (MSG) as Arrow strings.
    bin_path = tmp_path / "t.bin"
    qi.logs.write_dataflash(
        bin_path,
        {"ATT": {"Roll": np.arange(4.0)}},
        np.arange(4) * 1000,
        texts=[(500, "ArduCopter V4.5.0"), (1500, "EKF3 IMU0 is using GPS")],
    )
    msg = qi.logs.open(bin_path).to_arrow("MSG")
    assert msg.schema.field("Message").type == pa.string()
    assert msg.column("Message").to_pylist() == ["ArduCopter V4.5.0", "EKF3 IMU0 is using GPS"]


@pytest.mark.parametrize("module, method, extra", [("pyarrow", "to_arrow", "arrow"), ("pandas", "to_pandas", "pandas")])
def test_tables_without_the_optional_package_say_what_to_install(tmp_path, monkeypatch, module, method, extra):
    import sys

    path, *_ = _flight(tmp_path, n=50)
    log = qi.logs.open(path)
    monkeypatch.setitem(sys.modules, module, None)  # import of it raises ImportError
    for fn in (getattr(log, method), getattr(log["vehicle_angular_velocity"], method)):
        with pytest.raises(
            qi.InvalidParameterError, match=rf"needs {module}, which is not installed \(pip install quadid\[{extra}\]\)"
        ):
            fn("vehicle_angular_velocity") if fn.__self__ is log else fn()


@pytest.mark.parametrize("n, shared", [(300, True), (3000, False)])
def test_columns_are_read_only_whether_merged_or_not(tmp_path, n, shared):
    """Consecutive same-typed columns of at most 4 KiB are rows of one array; longer ones are
    arrays of their own (handed over without a copy). Either way every column is read-only and
    cannot be made writeable again, and the values are the written ones."""
    path, t, u, y = _flight(tmp_path, n=n)
    av = qi.logs.open(path)["vehicle_angular_velocity"]
    cols = [av[f"xyz[{i}]"] for i in range(3)]
    bases = {id(c.base) for c in cols}
    assert (len(bases) == 1) is shared
    for i, c in enumerate(cols):
        assert np.array_equal(c, y[:, i]) and c.dtype == np.float32 and not c.flags.writeable
        with pytest.raises(ValueError):
            c.setflags(write=True)
        with pytest.raises(ValueError):
            c[0] = 1.0
