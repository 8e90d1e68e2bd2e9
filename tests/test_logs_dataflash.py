"""qi.logs on ArduPilot DataFlash logs with known truth: the writer round trip, pymavlink's
DFReader_binary as a peer field by field, damage (truncation sweep, bit flips, garbage), the
ArduPilot rate-loop preset (frames, units, arming) and the CLI."""

from __future__ import annotations

import array
import json
import math

import numpy as np
import pytest

import quadid as qi
from quadid import logs

N = 1000
DT = 2500  # µs: a 400 Hz rate loop
T0 = 5_000_000


def _truth(seed=4):
    rng = np.random.default_rng(seed)
    t = T0 + DT * np.arange(N, dtype=np.uint64)
    # Rate-controller outputs (normalised) and the achieved rates (deg/s) of a first-order loop
    # y[k] = 0.9 y[k-1] + 40 u[k-1] per axis.
    u = (np.sign(rng.standard_normal((N, 3))) * 0.1).astype(np.float32)
    y = np.zeros((N, 3), dtype=np.float32)
    for k in range(1, N):
        y[k] = np.float32(0.9) * y[k - 1] + np.float32(40.0) * u[k - 1]
    sp = (y + np.float32(1.0)).astype(np.float32)
    return t, u, y, sp


def _write(path, armed=None, extra=None):
    t, u, y, sp = _truth()
    msgs = {
        "RATE": {
            "RDes": sp[:, 0],
            "R": y[:, 0],
            "ROut": u[:, 0],
            "PDes": sp[:, 1],
            "P": y[:, 1],
            "POut": u[:, 1],
            "YDes": sp[:, 2],
            "Y": y[:, 2],
            "YOut": u[:, 2],
        },
        "ATT": {
            "Roll": np.linspace(-20.0, 20.0, 250),
            "Yaw": np.linspace(0.0, 359.99, 250),
            "Lat": 44.0290459 + 1e-7 * np.arange(250),
            "Mode": np.arange(250, dtype=np.uint8) % 7,
            "Name": [f"a{k % 13}" for k in range(250)],
            "Half": np.linspace(-2.0, 2.0, 250),
            "Arr": (np.arange(250 * 32, dtype=np.int16) - 4000).reshape(250, 32),
            "Big": np.arange(250, dtype=np.uint64) * (2**40),
            "Neg": -np.arange(250, dtype=np.int64),
            "Dbl": np.linspace(0, 1, 250),
            "Cm": np.linspace(0.0, 600.0, 250),
        },
    }
    ts = {"RATE": t, "ATT": t[::4]}
    fmts = {"ATT": {"Roll": "c", "Yaw": "C", "Lat": "L", "Mode": "M", "Half": "g", "Cm": "e"}}
    if armed is not None:
        msgs["EV"] = {"Id": np.asarray([i for _, i in armed], dtype=np.uint8)}
        ts["EV"] = np.asarray([a for a, _ in armed], dtype=np.uint64)
    if extra:
        msgs.update(extra[0])
        ts.update(extra[1])
    qi.logs.write_dataflash(
        path,
        msgs,
        ts,
        formats=fmts,
        units={"RATE": {"R": "deg/s", "ROut": "-"}},
        multipliers={"RATE": {"R": 1.0}},
        parameters={"ATC_RAT_RLL_P": 0.135, "INS_GYRO_FILTER": 20},
        texts=[(T0 + 1000, "ArduCopter V4.5.7 (2a3dc4b7)"), (T0 + 2000, "Frame: QUAD/X")],
        start_timestamp=T0 - 1000,
    )
    return path


@pytest.fixture(scope="module")
def binlog(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("df") / "flight.bin")


def test_written_bin_reads_back_with_known_content(binlog):
    t, u, y, sp = _truth()
    log = qi.logs.open(binlog)
    assert log.format == "dataflash" and log.complete and not log.damage
    assert {"RATE", "ATT", "PARM", "MSG", "FMT", "FMTU", "UNIT", "MULT"} <= set(log.topics())
    r = log["RATE"]
    assert list(r)[:4] == ["timestamp", "t", "TimeUS", "RDes"]
    assert np.array_equal(r["timestamp"], t) and np.array_equal(r["TimeUS"], t)
    assert np.array_equal(r.t, t * 1e-6) and r.rate == pytest.approx(400.0, rel=1e-12)
    assert r["POut"].dtype == np.float32 and np.array_equal(r["POut"], u[:, 1])
    a = log["ATT"]
    # Scaled letters: stored round(x * 100) (c, C, e) and round(x * 1e7) (L), read as stored / scale.
    assert np.array_equal(a["Roll"], np.round(np.linspace(-20.0, 20.0, 250) * 100) / 100)
    assert np.array_equal(a["Yaw"], np.round(np.linspace(0.0, 359.99, 250) * 100) / 100)
    assert np.array_equal(a["Cm"], np.round(np.linspace(0.0, 600.0, 250) * 100) / 100)
    assert np.array_equal(a["Lat"], np.round((44.0290459 + 1e-7 * np.arange(250)) * 1e7) / 1e7)
    assert np.array_equal(a["Half"], np.linspace(-2.0, 2.0, 250).astype(np.float16).astype(np.float32))
    assert a["Mode"].dtype == np.uint8 and np.array_equal(a["Mode"], np.arange(250) % 7)
    assert a["Name"].dtype.kind == "U" and list(a["Name"][:3]) == ["a0", "a1", "a2"]
    assert np.array_equal(a["Arr[31]"], np.arange(250) * 32 + 31 - 4000)
    assert a["Big"].dtype == np.uint64 and int(a["Big"][-1]) == 249 * 2**40
    assert log.parameters == {"ATC_RAT_RLL_P": float(np.float32(0.135)), "INS_GYRO_FILTER": 20.0}
    assert [(m.timestamp, m.text) for m in log.messages] == [
        (T0 + 1000, "ArduCopter V4.5.7 (2a3dc4b7)"),
        (T0 + 2000, "Frame: QUAD/X"),
    ]
    assert log.info["firmware_version"] == "V4.5.7" and log.info["firmware_hash"] == "2a3dc4b7"
    assert log.info["vehicle"] == "ArduCopter"
    assert log.units["RATE"]["R"] == ("deg/s", 1.0) and log.units["RATE"]["ROut"] == ("-", None)
    assert log.start_timestamp == T0 - 1000 and log.last_timestamp == int(t[-1])


def test_pymavlink_reads_our_bin_identically_field_by_field(binlog):
    DFReader = pytest.importorskip("pymavlink.DFReader")
    ref = DFReader.DFReader_binary(str(binlog), zero_time_base=True)
    got = {}
    while True:
        m = ref.recv_msg()
        if m is None:
            break
        got.setdefault(m.get_type(), []).append(m)
    log = qi.logs.open(binlog)
    assert set(got) == set(log.topics())
    n_values = 0
    for name, ms in got.items():
        td = log[name]
        assert td.n_records == len(ms), name
        for f in ms[0]._fieldnames:
            ref_vals = [getattr(m, f) for m in ms]
            if isinstance(ref_vals[0], array.array):
                for j in range(len(ref_vals[0])):
                    assert td[f"{f}[{j}]"].tolist() == [v[j] for v in ref_vals], (name, f, j)
                    n_values += len(ms)
                continue
            ours = td[f].tolist()
            assert ours == ref_vals, (name, f, ours[:3], ref_vals[:3])
            assert all(type(a) is type(b) or isinstance(b, float) for a, b in zip(ours, ref_vals)), (name, f)
            n_values += len(ms)
    assert n_values > 15000


def test_selection_decodes_only_what_is_named(binlog):
    log = qi.logs.open(binlog, topics=["ATT"], fields={"ATT": ["Roll", "Name"]})
    assert list(log["ATT"]) == ["timestamp", "t", "Roll", "Name"]
    with pytest.raises(qi.InvalidParameterError, match="not selected"):
        log["RATE"]
    with pytest.raises(qi.InvalidParameterError, match="ATT.nope"):
        qi.logs.open(binlog, fields={"ATT": ["nope"]})


def test_truncation_sweep_keeps_the_prefix(binlog):
    raw = binlog.read_bytes()
    full = qi.logs.read_bytes(raw)
    cuts = sorted(set(np.linspace(3, len(raw) - 1, 120).astype(int).tolist()) | {len(raw) - 1, 4, 90, 200})
    n_cut = 0
    for c in cuts:
        log = qi.logs.read_bytes(raw[:c])
        # A cut between two messages cannot be told from a complete file (no end marker).
        assert (not log.complete and log.damage[-1].end == c) or (log.complete and not log.damage), c
        n_cut += not log.complete
        for name in log.topics():
            td, fd = log[name], full[name]
            assert td.n_records <= fd.n_records
            for k in td:
                if name == "FMT" and k in ("timestamp", "t"):
                    continue  # FMT has no clock; it takes the first clock value, later in the file
                assert np.array_equal(td[k], fd[k][: td.n_records]), (c, name, k)
    assert n_cut >= len(cuts) - 5


def test_bit_flips_and_garbage_never_escape(binlog):
    raw = binlog.read_bytes()
    rng = np.random.default_rng(12)
    full = qi.logs.read_bytes(raw)
    for _ in range(150):
        b = bytearray(raw)
        for i in rng.integers(3, len(b), int(rng.integers(1, 20))):
            b[i] ^= int(rng.integers(1, 256))
        log = qi.logs.read_bytes(bytes(b))
        for name in log.topics():
            log[name]
    # 200 bytes of garbage inside the records: skipped, reported, and reading resumes after them.
    mid = len(raw) // 2
    b = raw[:mid] + bytes(range(1, 201)) + raw[mid:]
    log = qi.logs.read_bytes(b)
    assert not log.complete
    d = [x for x in log.damage if "unreadable" in x.reason]
    # The message holding `mid` is read as it is framed (at most 255 bytes); the rest is skipped.
    assert len(d) == 1 and mid - 255 <= d[0].start <= mid + 200 <= d[0].end
    assert log["RATE"].n_records >= full["RATE"].n_records - 2


def test_rate_loop_preset_frames_units_and_arming(tmp_path):
    t, u, y, sp = _truth()
    arm_t, disarm_t = int(t[100]), int(t[900])
    path = _write(tmp_path / "armed.bin", armed=[(arm_t, 10), (disarm_t, 11)])
    log = qi.logs.open(path)
    d = qi.logs.rate_loop(log, axis="pitch", setpoint=True)
    assert d.frame == "FLU" and d.source_frame == "FRD" and d.axis == "pitch"
    assert d.sources == {"input": "RATE.POut", "output": "RATE.P", "setpoint": "RATE.PDes"}
    assert d.units["y"] == "rad/s"
    assert d.start_timestamps == [arm_t]
    # Grid at the logging rate from the arming time: samples are the records themselves.
    assert d.ts == pytest.approx(DT * 1e-6, rel=1e-12)
    n = d.y.shape[0]
    k = np.arange(100, 100 + n)
    # FRD -> FLU: pitch negated; deg/s -> rad/s.
    np.testing.assert_array_equal(d.u[:, 0], -u[k, 1].astype(np.float64))
    np.testing.assert_allclose(d.y, -np.deg2rad(y[k, 1].astype(np.float64)), rtol=1e-15, atol=0)
    np.testing.assert_allclose(d.u[:, 1], -np.deg2rad(sp[k, 1].astype(np.float64)), rtol=1e-15, atol=0)
    assert n == (disarm_t - arm_t) // DT + 1  # the span [arm, disarm] on the record grid
    # Roll keeps its sign.
    r = qi.logs.rate_loop(log, axis="roll")
    np.testing.assert_array_equal(r.u[:, 0], u[100 : 100 + r.y.shape[0], 0].astype(np.float64))
    # Identification on it recovers the loop: y[k] = 0.9 y[k-1] + 40 (pi/180) u[k-1] (rad/s).
    m = qi.arx(r, 1, 1, 1)
    np.testing.assert_allclose(m.a, [1.0, -0.9], atol=1e-5)
    np.testing.assert_allclose(np.ravel(m.b)[-1], 40 * math.pi / 180, rtol=1e-4)


def test_rate_loop_falls_back_to_pid_terms_and_imu(tmp_path):
    t, u, y, sp = _truth()
    n = t.size
    p_term = u[:, 0] * np.float32(0.6)
    i_term = u[:, 0] - p_term
    extra = (
        {
            "PIDR": {"Tar": sp[:, 0], "P": p_term, "I": i_term, "D": np.zeros(n, np.float32)},
            # Two gyros interleaved (instance in I): instance 0 holds the truth, instance 1 junk.
            "IMU": {
                "I": np.tile(np.array([0, 1], np.uint8), n),
                "GyrX": np.column_stack([np.deg2rad(y[:, 0]), np.full(n, 99.0)]).ravel().astype(np.float32),
            },
        },
        {"PIDR": t, "IMU": np.column_stack([t, t + 1]).ravel()},
    )
    path = tmp_path / "pid.bin"
    qi.logs.write_dataflash(path, extra[0], extra[1])
    log = qi.logs.open(path)
    d = qi.logs.rate_loop(log, axis="roll", armed_only=False)
    assert d.sources["input"] == "PIDR.P+I+D" and d.sources["output"] == "IMU.GyrX"
    np.testing.assert_allclose(d.u[:, 0], (p_term + i_term).astype(np.float64), rtol=0, atol=1e-7)
    np.testing.assert_allclose(d.y, np.deg2rad(y[: d.y.shape[0], 0]).astype(np.float32), rtol=0, atol=0)
    with pytest.raises(logs.MissingTopicError, match=r"setpoint: RATE\.RDes"):
        qi.logs.rate_loop(log, axis="roll", setpoint=True)


def test_rate_loop_names_the_missing_messages(tmp_path):
    path = tmp_path / "att.bin"
    qi.logs.write_dataflash(path, {"ATT": {"Roll": np.zeros(10)}}, np.arange(10) * 1000)
    with pytest.raises(logs.MissingTopicError, match=r"RATE\.ROut.*PIDR.*RATE\.R, IMU\.GyrX, GYR\.GyrX") as e:
        qi.logs.rate_loop(qi.logs.open(path))
    assert len(e.value.missing) == 2


def test_writer_refuses_what_dataflash_cannot_hold(tmp_path):
    out = tmp_path / "w.bin"
    t = np.arange(5)
    with pytest.raises(qi.InvalidParameterError, match="message name"):
        qi.logs.write_dataflash(out, {"TOOLONG": {"x": np.ones(5)}}, t)
    with pytest.raises(qi.InvalidParameterError, match="ATT.Roll"):
        qi.logs.write_dataflash(out, {"ATT": {"Roll": np.full(5, 400.0)}}, t, formats={"ATT": {"Roll": "c"}})
    with pytest.raises(qi.InvalidParameterError, match="letter"):
        qi.logs.write_dataflash(out, {"ATT": {"Roll": np.ones(5)}}, t, formats={"ATT": {"Roll": "X"}})
    with pytest.raises(qi.ResourceLimitError):
        qi.logs.write_dataflash(out, {"ATT": {f"F{i}": np.ones(5) for i in range(16)}}, t)
    with pytest.raises(qi.InvalidParameterError, match="reserved|TimeUS"):
        qi.logs.write_dataflash(out, {"ATT": {"TimeUS": np.ones(5)}}, t)
    with pytest.raises(qi.InvalidParameterError, match="not a field"):
        qi.logs.write_dataflash(out, {"ATT": {"R": np.ones(5)}}, t, units={"ATT": {"Q": "m"}})
    with pytest.raises(qi.ShapeError):
        qi.logs.write_dataflash(out, {"ATT": {"R": np.ones(4)}}, t)
    with pytest.raises(qi.InvalidParameterError, match="fit"):
        qi.logs.write_dataflash(out, {"MSGS": {"S": ["x" * 70] * 5}}, t)
    assert not out.exists()


def test_cli_summary_and_csv(binlog, tmp_path, capsys):
    assert logs.cli_main([str(binlog)]) == 0
    o = capsys.readouterr().out
    assert "ArduPilot DataFlash (binary)" in o and "RATE" in o and "complete: yes" in o
    assert logs.cli_main([str(binlog), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    rate = next(r for r in s["topics"] if r["name"] == "RATE")
    assert rate["records"] == N and rate["rate"] == pytest.approx(400.0)
    out_csv = tmp_path / "att.csv"
    assert logs.cli_main([str(binlog), "--topic", "ATT", "--csv", str(out_csv)]) == 0
    lines = out_csv.read_text().splitlines()
    assert lines[0].split(",")[:4] == ["timestamp", "t", "TimeUS", "Roll"] and len(lines) == 251
    assert lines[1].split(",")[3] == "-20.0"
