"""qi.logs on the shared PX4 ULogs: field-by-field equality with pyulog, truncation and
bit-flip sweeps, and rate-loop ARX sweeps end to end."""

from __future__ import annotations

import glob
import os
import struct

import numpy as np
import pytest

import quadid as qi
from quadid import logs

pyulog = pytest.importorskip("pyulog")

pytestmark = pytest.mark.data


def _ulogs(shared_data):
    files = sorted(glob.glob(os.path.join(str(shared_data), "px4-ulog-*", "*.ulg")))
    assert len(files) >= 5, files
    return files


def test_every_shared_ulog_equals_pyulog_field_by_field(shared_data):
    for path in _ulogs(shared_data):
        ref = pyulog.ULog(path)
        log = qi.logs.open(path)
        name = os.path.basename(path)
        assert log.format == "ulog"
        assert log.complete == (not ref.file_corruption), name
        assert log.start_timestamp == ref.start_timestamp and log.last_timestamp == ref.last_timestamp, name
        keys = {(d.name, d.multi_id) for d in ref.data_list}
        assert keys == set(log._topics), (name, keys ^ set(log._topics))
        n_fields = 0
        for d in ref.data_list:
            td = log[d.name, d.multi_id]
            assert [k for k in td if k != "t"] == list(d.data.keys()), (name, d.name)
            for k, ref_col in d.data.items():
                col = td[k]
                assert col.dtype == ref_col.dtype.newbyteorder("="), (name, d.name, k, col.dtype, ref_col.dtype)
                assert np.array_equal(col, ref_col, equal_nan=True), (name, d.name, k)
                n_fields += 1
            assert np.array_equal(td.t, d.data["timestamp"] * 1e-6)
        assert n_fields > 100, name
        assert log.parameters == ref.initial_parameters, name
        assert log.changed_parameters == list(ref.changed_parameters), name
        assert log.default_parameters == ref._default_parameters, name
        assert log.info == ref.msg_info_dict, name
        assert log.info_multiple == ref.msg_info_multiple_dict, name
        plain = [(m.timestamp, m.level, m.text) for m in log.messages if m.tag is None]
        assert plain == [(m.timestamp, m.log_level_str(), m.message) for m in ref.logged_messages], name
        tagged = {}
        for m in log.messages:
            if m.tag is not None:
                tagged.setdefault(m.tag, []).append((m.timestamp, m.level, m.text))
        ref_tagged = {t: [(m.timestamp, m.log_level_str(), m.message) for m in v] for t, v in ref.logged_messages_tagged.items()}
        assert tagged == ref_tagged, name
        assert [(d.timestamp, d.duration_ms) for d in log.dropouts] == [(d.timestamp, d.duration) for d in ref.dropouts], name


_SIZES = {"int8_t": 1, "uint8_t": 1, "bool": 1, "char": 1, "int16_t": 2, "uint16_t": 2, "int32_t": 4, "uint32_t": 4, "float": 4}
_SIZES.update({"int64_t": 8, "uint64_t": 8, "double": 8})


def test_upstream_oracle_of_sample_ulg(shared_data):
    # pyulog's own expected output for sample.ulg (reference_pyulog_outputs/sample_info.txt and
    # sample_messages.txt): dropouts "count: 4, total duration: 0.1 s, max: 62 ms, mean: 29 ms",
    # the table of record counts and record sizes, and the four logged errors.
    folder = os.path.join(str(shared_data), "px4-ulog-pyulog-samples")
    log = qi.logs.open(os.path.join(folder, "sample.ulg"))
    ms = [d.duration_ms for d in log.dropouts]
    assert len(ms) == 4 and max(ms) == 62 and round(sum(ms) / 1000, 1) == 0.1 and int(sum(ms) / 4) == 29
    info = open(os.path.join(folder, "reference_pyulog_outputs", "sample_info.txt")).read().splitlines()
    rows = [ln.split() for ln in info if ln.startswith(" ") and "(" in ln and ln.split()[-1].isdigit()]
    assert len(rows) == 15
    for r in rows:
        name, multi, size, count = r[0], int(r[1].strip("(,")), int(r[2].strip(")")), int(r[3])
        td = log[name, multi]
        assert td.n_records == count, name
        assert sum(_SIZES[ty] for _, ty in td.fields) == size, name
    for k in ("sys_name", "ver_hw", "ver_sw"):
        line = next(ln for ln in info if ln.startswith(f" {k}:"))
        assert str(log.info[k]) == line.split(": ", 1)[1]
    expected = open(os.path.join(folder, "reference_pyulog_outputs", "sample_messages.txt")).read().splitlines()
    got = []
    for m in log.messages:
        sec = int(m.timestamp // 1_000_000)
        got.append(f"{sec // 3600}:{sec // 60 % 60:02d}:{sec % 60:02d} {m.level}: {m.text}")
    assert got == expected


def test_appended_data_sections_are_read(shared_data):
    path = os.path.join(str(shared_data), "px4-ulog-pyulog-samples", "sample_appended_multiple.ulg")
    log = qi.logs.open(path)
    ref = pyulog.ULog(path)
    assert ref._appended_offsets and "hardfault_plain" in log.info_multiple
    assert log.info_multiple["hardfault_plain"] == ref.msg_info_multiple_dict["hardfault_plain"]


def test_selection_decodes_three_topics_equal_to_the_full_read(shared_data):
    path = os.path.join(str(shared_data), "px4-ulog-pyulog-samples", "sample_log_small.ulg")
    full = qi.logs.open(path)
    sel = ["sensor_combined", "vehicle_angular_velocity", "actuator_controls_0"]
    part = qi.logs.open(path, topics=sel, fields={"sensor_combined": ["gyro_rad[0]"]})
    assert part.topics() == full.topics()  # layouts and counts of every topic are known
    assert list(part["sensor_combined"]) == ["timestamp", "t", "gyro_rad[0]"]
    assert np.array_equal(part["sensor_combined"]["gyro_rad[0]"], full["sensor_combined"]["gyro_rad[0]"])
    assert np.array_equal(part["actuator_controls_0"]["control[2]"], full["actuator_controls_0"]["control[2]"])
    with pytest.raises(qi.InvalidParameterError, match="not selected"):
        part["vehicle_attitude"]


def _boundaries(b: bytes):
    """Message boundaries of a clean ULog without appended data, walked independently."""
    pos, out = 16, {16}
    while pos + 3 <= len(b):
        size = struct.unpack_from("<H", b, pos)[0]
        pos += 3 + size
        out.add(pos)
    assert pos == len(b)
    return out


def _prefix_equal(cut, full):
    for key in cut._topics:
        ft = full[key]
        td = cut[key]
        assert td.n_records <= ft.n_records
        for k in td:
            assert np.array_equal(td[k], ft[k][: td.n_records], equal_nan=True), (key, k)


def test_truncation_sweep_returns_the_prefix_and_flags_it(shared_data):
    path = os.path.join(str(shared_data), "px4-ulog-robologs-fmuv5", "test.ulg")
    b = open(path, "rb").read()
    full = qi.logs.read_bytes(b)
    assert full.complete
    bounds = _boundaries(b)
    rng = np.random.default_rng(12)
    cuts = sorted(set(rng.integers(7, len(b), 110).tolist()) | {7, 8, 15, 16, 17, 18, 19, len(b) - 1, len(b) - 2})
    cuts += sorted(bounds)[1:40:7]
    n_mid = 0
    for c in cuts:
        log = qi.logs.read_bytes(b[:c])
        _prefix_equal(log, full)
        if c not in bounds:
            n_mid += 1
            assert not log.complete, c
            assert log.damage and log.damage[-1].end == c and "cut" in log.damage[-1].reason, (c, log.damage)
        else:
            # A cut between two messages cannot be told from a complete file.
            assert log.complete and not log.damage, c
    assert n_mid > 100
    for c in range(0, 7):
        with pytest.raises(qi.LogFormatError):
            qi.logs.read_bytes(b[:c])


def test_flipped_bytes_never_break_the_reader(shared_data):
    path = os.path.join(str(shared_data), "px4-ulog-pyulog-samples", "sample_log_small.ulg")
    b = bytearray(open(path, "rb").read())
    full = qi.logs.read_bytes(bytes(b))
    rng = np.random.default_rng(5)
    data_start = bytes(b).find(b"A", 20000)  # well inside the data section of this file
    n_damaged = 0
    for k in range(60):
        d = bytearray(b)
        where = rng.integers(data_start if k % 3 else 16, len(d), rng.integers(1, 20))
        for i in where:
            d[i] ^= int(rng.integers(1, 256))
        try:
            log = qi.logs.read_bytes(bytes(d))
        except qi.LogFormatError:
            assert k % 3 == 0  # only flips that may reach the definitions can make it unreadable
            continue
        n_damaged += not log.complete
        for key in log._topics:
            assert log._topics[key]["n_records"] <= full._topics.get(key, {"n_records": 10**9})["n_records"] + 50
    # Most flips land in record values, which no reader can detect; those that hit headers must show.
    assert n_damaged > 15


def test_not_a_log_and_other_formats_are_named(shared_data, tmp_path):
    csv = tmp_path / "x.ulg"
    csv.write_text("time,gyro\n0,1\n")
    with pytest.raises(qi.LogFormatError, match=r"found 14 bytes starting with 74 69 6d 65.*time,gyro"):
        qi.logs.open(csv)
    bfl = os.path.join(str(shared_data), "betaflight-bbl-fc-blackbox", "LOG00037.BFL")
    apm = os.path.join(str(shared_data), "ardupilot-text-logs-loganalyzer", "underpowered.log")
    assert qi.logs.open(apm).format == "dataflash_text"
    assert qi.logs.detect(apm) == "dataflash_text" and qi.logs.detect(bfl) == "blackbox"


def _independent_grid(ref, topic, field, ts_us, s, n, hold):
    d = ref.get_dataset(topic)
    t = d.data["timestamp"].astype(np.float64)
    v = d.data[field].astype(np.float64)
    g = s + ts_us * np.arange(n)
    if hold:
        return v[np.clip(np.searchsorted(t, g, side="right") - 1, 0, v.size - 1)]
    return np.interp(g, t, v)


@pytest.mark.parametrize(
    "name,inp",
    [("sample_log_small.ulg", "actuator_controls_0"), ("sample_px4_events.ulg", "vehicle_torque_setpoint")],
)
def test_rate_loop_arx_sweep_on_shared_px4_logs(shared_data, name, inp):
    path = os.path.join(str(shared_data), "px4-ulog-pyulog-samples", name)
    ref = pyulog.ULog(path)
    log = qi.logs.open(path)
    print(f"\n{name}:")
    for axis, sign, i in (("roll", 1.0, 0), ("pitch", -1.0, 1)):
        data = qi.logs.rate_loop(log, axis=axis)
        assert data.frame == "FLU" and data.source_frame == "FRD"
        assert data.sources["input"].startswith(inp) and data.sources["output"].startswith("vehicle_angular_velocity")
        # The grid step is the slower median logging interval, computed here from pyulog's data.
        med = [
            np.median(np.diff(ref.get_dataset(t).data["timestamp"].astype(np.float64))) for t in (inp, "vehicle_angular_velocity")
        ]
        assert data.ts == pytest.approx(max(med) * 1e-6, rel=1e-12)
        # The first experiment equals an independent resampling of pyulog's columns.
        e0 = data.experiment(0)
        s = float(data.start_timestamps[0])
        f_in = "xyz[%d]" % i if inp == "vehicle_torque_setpoint" else "control[%d]" % i
        u_ref = sign * _independent_grid(ref, inp, f_in, max(med), s, len(e0), hold=True)
        y_ref = sign * _independent_grid(ref, "vehicle_angular_velocity", "xyz[%d]" % i, max(med), s, len(e0), hold=False)
        np.testing.assert_allclose(e0.u[:, 0], u_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(e0.y, y_ref, rtol=0, atol=1e-12)
        est, val = data.split(0.7)
        sweep = qi.arx_sweep(est, val, na=range(1, 5), nb=range(1, 5), nk=range(0, 4))
        m = sweep.best
        fit = qi.compare(m, val)
        fit1 = qi.compare(m, val, horizon=1)
        r = qi.resid(m, val)
        fits = fit if isinstance(fit, list) else [fit]
        fits1 = fit1 if isinstance(fit1, list) else [fit1]
        print(
            f"  {axis}: {data.n_experiments} experiment(s), {data.n_samples} samples at {1 / data.ts:.1f} Hz; "
            f"best ARX na={m.na} nb={m.nb} nk={m.nk}; simulation fit {[round(f, 1) for f in fits]} %, "
            f"1-step fit {[round(f, 1) for f in fits1]} %; residuals white={r.white} independent={r.independent}"
        )
        assert all(np.isfinite(fits)) and all(np.isfinite(fits1))


def test_rate_loop_names_missing_topics(shared_data):
    # The fmu-v5 log has gyro and rate setpoints but neither torque setpoints nor actuator controls.
    log = qi.logs.open(os.path.join(str(shared_data), "px4-ulog-robologs-fmuv5", "test.ulg"))
    with pytest.raises(logs.MissingTopicError, match="vehicle_torque_setpoint, actuator_controls_0"):
        qi.logs.rate_loop(log)


def test_rate_loop_of_an_old_firmware_log_falls_back_and_is_swept(shared_data):
    # sample.ulg (PX4 of 2016) has neither vehicle_angular_velocity nor vehicle_torque_setpoint:
    # the preset takes sensor_combined.gyro_rad and actuator_controls_0. It is a disarmed bench
    # log, so the armed-only default finds nothing; with armed_only=False the sweep runs on a
    # vehicle at rest or moved by hand: the gyro is noise around a bias, and the strongly negative
    # fits printed say so. It shows what the reader hands over, not a rate-loop model.
    path = os.path.join(str(shared_data), "px4-ulog-pyulog-samples", "sample.ulg")
    ref = pyulog.ULog(path)
    log = qi.logs.open(path)
    with pytest.raises(qi.TooShortError, match="while armed"):
        qi.logs.rate_loop(log, axis="roll")
    data = qi.logs.rate_loop(log, axis="roll", armed_only=False)
    assert data.sources["input"] == "actuator_controls_0.control[0]"
    assert data.sources["output"] == "sensor_combined.gyro_rad[0]"
    med = [
        np.median(np.diff(ref.get_dataset(t).data["timestamp"].astype(np.float64)))
        for t in ("actuator_controls_0", "sensor_combined")
    ]
    assert data.ts == pytest.approx(max(med) * 1e-6, rel=1e-12)
    # Dropouts (4 in this log, see test_upstream_oracle_of_sample_ulg) and gaps split the data.
    assert data.n_experiments > 1
    for k in range(data.n_experiments):
        e = data.experiment(k)
        s = float(data.start_timestamps[k])
        u_ref = _independent_grid(ref, "actuator_controls_0", "control[0]", max(med), s, len(e), hold=True)
        y_ref = _independent_grid(ref, "sensor_combined", "gyro_rad[0]", max(med), s, len(e), hold=False)
        np.testing.assert_allclose(e.u[:, 0], u_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(e.y, y_ref, rtol=0, atol=1e-12)
    est, val = data.split(0.7)
    sweep = qi.arx_sweep(est, val, na=range(1, 4), nb=range(1, 4), nk=range(0, 3))
    m = sweep.best
    fits = np.atleast_1d(qi.compare(m, val, horizon=1))
    r = qi.resid(m, val)
    print(
        f"\nsample.ulg (bench, disarmed) roll: {data.n_experiments} experiments, {data.n_samples} samples at "
        f"{1 / data.ts:.1f} Hz; best ARX na={m.na} nb={m.nb} nk={m.nk}; 1-step fit {np.round(fits, 1).tolist()} %; "
        f"residuals white={r.white} independent={r.independent}"
    )
    assert np.all(np.isfinite(fits))
