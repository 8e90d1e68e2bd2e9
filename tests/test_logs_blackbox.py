"""qi.logs on Betaflight blackbox files: synthetic logs with known values (every encoding and
predictor path the reader takes), several logs per file, damage, and the rate-loop preset."""

from __future__ import annotations

import numpy as np
import pytest

import quadid as qi
from quadid import logs

START = b"H Product:Blackbox flight data recorder by Nicholas Sherlock\n"


def uvb(v: int) -> bytes:
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        if v:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def svb(v: int) -> bytes:
    return uvb(((v << 1) ^ (v >> 31)) & 0xFFFFFFFF)


HEAD = (
    START + b"H Data version:2\n"
    b"H I interval:4\n"
    b"H P interval:2\n"
    b"H minthrottle:1070\n"
    b"H motorOutput:158,2047\n"
    b"H vbatref:2277\n"
    b"H Firmware revision:Betaflight 4.2.0 (test) STM32F745\n"
    b"H rollPID:45,80,40\n"
    b"H Field I name:loopIteration,time,a,b,vbatLatest,motor[0],motor[1]\n"
    b"H Field I signed:0,0,1,1,0,0,0\n"
    b"H Field I predictor:0,0,0,0,9,11,5\n"
    b"H Field I encoding:1,1,0,0,3,1,0\n"
    b"H Field P predictor:6,2,1,1,1,3,3\n"
    b"H Field P encoding:9,0,7,7,7,6,6\n"
    b"H Field S name:flightModeFlags,stateFlags\n"
    b"H Field S signed:0,0\n"
    b"H Field S predictor:0,0\n"
    b"H Field S encoding:1,1\n"
)


def i_frame(it, t, a, b, vbat, m0, m1):
    return b"I" + uvb(it) + uvb(t) + svb(a) + svb(b) + uvb((2277 - vbat) & 0x3FFF) + uvb(m0 - 158) + svb(m1 - m0)


def log_bytes(frames: bytes, end: bool = True) -> bytes:
    return HEAD + frames + (b"E\xffEnd of log\x00" if end else b"")


def _p_frame(dt, da, db, dvbat):
    # tag2_3s32 with 4-bit fields (selector 01): a, b, vbatLatest deltas; then tag8_8svb pair.
    lead = 0x40 | (da & 0x0F)
    tag = bytes([lead, ((db & 0x0F) << 4) | (dvbat & 0x0F)])
    return b"P" + svb(dt) + tag + bytes([0b11]) + svb(1) + svb(-1)


def _synthetic():
    f = i_frame(0, 1_000_000, -3, 7, 2270, 200, 210)
    f += b"S" + uvb(1) + uvb(3)
    f += _p_frame(5, 1, -2, 3)
    f += _p_frame(-1, -1, 1, 0)
    f += b"E\x1e" + uvb(5) + uvb(1)  # flight mode 1 -> 5
    f += i_frame(4, 1_000_250, 10, 11, 2265, 300, 290)
    return log_bytes(f)


def test_every_value_of_a_synthetic_log_is_what_was_written():
    log = logs.read_bytes(_synthetic())
    assert log.format == "blackbox" and log.complete and not log.damage
    m = log["main"]
    assert m.n_records == 4
    # loopIteration: increment predictor with P interval 1/2 -> 0, 2, 4 (skipping odd iterations)
    assert m["loopIteration"].tolist() == [0, 2, 4, 4]
    # time: straight line; after the I frame prev = prev2 = I: 1e6 + 5, then 2*(1e6+5) - 1e6 - 1
    assert m["time"].tolist() == [1_000_000, 1_000_005, 1_000_009, 1_000_250]
    assert m["timestamp"].dtype == np.uint64 and m["timestamp"].tolist() == m["time"].tolist()
    assert m["a"].tolist() == [-3, -2, -3, 10]
    assert m["b"].tolist() == [7, 5, 6, 11]
    # vbatLatest: neg-14-bit against vbatref in I frames, previous + delta in P frames
    assert m["vbatLatest"].tolist() == [2270, 2273, 2273, 2265]
    # motor[0]: minmotor (motorOutput[0]) in I; average of the two previous + delta in P
    # motor[1]: motor[0] of the same frame in I
    assert m["motor[0]"].tolist() == [200, 200 + 1, (201 + 200) // 2 + 1, 300]
    assert m["motor[1]"].tolist() == [210, 210 - 1, (209 + 210) // 2 - 1, 290]
    assert m["a"].dtype == np.int32 and m["time"].dtype == np.uint32
    s = log["slow"]
    assert s["flightModeFlags"].tolist() == [1] and s["stateFlags"].tolist() == [3]
    assert s.timestamp.tolist() == [1_000_000]
    ev = log["events"]
    assert ev["event"].tolist() == [30, 255] and ev["arg0"].tolist()[0] == 5 and ev["arg1"].tolist()[0] == 1
    assert log.info["Firmware revision"].startswith("Betaflight 4.2.0")
    assert log.parameters["rollPID"] == "45,80,40" and log.parameters["minthrottle"] == 1070
    assert log.info["Field I name"].startswith("loopIteration,time")
    assert log.log_index == 0 and log.log_count == 1


def test_two_logs_in_one_file_are_read_by_index(tmp_path):
    p = tmp_path / "two.bbl"
    second = log_bytes(i_frame(0, 5, 1, 2, 2277, 158, 158))
    p.write_bytes(_synthetic() + b"\xff" * 100 + second)
    assert logs.log_count(p) == 2
    a, b = logs.open(p), logs.open(p, index=1)
    assert a["main"].n_records == 4 and b["main"].n_records == 1
    assert (a.log_index, a.log_count, b.log_index, b.log_count) == (0, 2, 1, 2)
    assert b["main"]["time"].tolist() == [5]
    with pytest.raises(qi.InvalidParameterError, match="index"):
        logs.open(p, index=2)
    for bad in (-1, 1.5, True, "1"):
        with pytest.raises(qi.InvalidParameterError, match="index"):
            logs.open(p, index=bad)


def test_a_corrupt_frame_is_skipped_and_the_stream_resumes_at_the_next_i_frame():
    f = i_frame(0, 1_000_000, -3, 7, 2270, 200, 210)
    f += _p_frame(5, 1, -2, 3)[:-1] + b"\x99"  # the second tag8_8svb value replaced by garbage
    f += _p_frame(5, 1, -2, 3)
    f += i_frame(4, 1_000_250, 10, 11, 2265, 300, 290)
    log = logs.read_bytes(log_bytes(f))
    assert not log.complete
    assert log["main"]["loopIteration"].tolist() == [0, 4]
    reasons = " | ".join(d.reason for d in log.damage)
    assert "corrupt" in reasons or "not synchronised" in reasons, reasons


def test_a_cut_log_keeps_its_prefix():
    full = _synthetic()
    ref = logs.read_bytes(full)["main"]["time"].tolist()
    for cut in range(len(HEAD), len(full) - 1):
        log = logs.read_bytes(full[:cut])
        assert not log.complete, cut
        got = log["main"]["time"].tolist() if "main" in log else []
        assert got == ref[: len(got)], cut
        assert any("cut" in d.reason for d in log.damage), (cut, log.damage)


def test_time_going_backwards_desynchronises_the_main_stream():
    f = i_frame(0, 1_000_000, 0, 0, 2277, 158, 158)
    f += i_frame(4, 999_000, 0, 0, 2277, 158, 158)  # time went back: refused
    f += i_frame(8, 1_000_500, 0, 0, 2277, 158, 158)
    log = logs.read_bytes(log_bytes(f))
    assert log["main"]["loopIteration"].tolist() == [0, 8]
    assert any("out of sequence" in d.reason for d in log.damage)


def test_rate_loop_preset_units_signs_and_arming(tmp_path):
    # A 2 s synthetic log at 500 Hz: PID sum and gyro known, armed for the first 1.5 s.
    head = (
        START + b"H Data version:2\nH I interval:32\nH P interval:1\n"
        b"H Field I name:loopIteration,time,axisP[0],axisI[0],axisD[0],setpoint[0],gyroADC[0]\n"
        b"H Field I signed:0,0,1,1,1,1,1\nH Field I predictor:0,0,0,0,0,0,0\nH Field I encoding:1,1,0,0,0,0,0\n"
        b"H Field P predictor:6,2,1,1,1,1,1\nH Field P encoding:9,0,0,0,0,0,0\n"
    )
    n = 1000
    rng = np.random.default_rng(3)
    p = rng.integers(-300, 300, n)
    i_ = rng.integers(-50, 50, n)
    d = rng.integers(-100, 100, n)
    sp = rng.integers(-500, 500, n)
    g = rng.integers(-500, 500, n)
    body = bytearray()
    for k in range(n):
        body += b"I" + uvb(k) + uvb(10_000 + 2000 * k) + b"".join(svb(int(x[k])) for x in (p, i_, d, sp, g))
    idx = int(0.75 * n)
    raw = head + bytes(body[: _offset_of_frame(body, idx)]) + b"E\x0f" + uvb(4) + bytes(body[_offset_of_frame(body, idx) :])
    raw += b"E\xffEnd of log\x00"
    log = logs.read_bytes(raw)
    assert log.complete, log.damage
    data = logs.rate_loop(log, axis="roll", setpoint=True, min_duration=0.2)
    assert data.frame == "FLU" and data.source_frame == "FLU" and data.units["y"] == "rad/s"
    t_disarm = 10_000 + 2000 * (idx - 1)
    assert data.n_experiments == 1 and data.start_timestamps[0] == 10_000
    e0 = data.experiment(0)
    k = len(e0)
    # the disarm event carries the time of the newest main frame before it
    assert k == idx and 10_000 + 2000 * (k - 1) == t_disarm
    np.testing.assert_allclose(e0.y, g[:k] * np.pi / 180, rtol=0, atol=1e-12)
    np.testing.assert_allclose(e0.u[:, 0], (p + i_ + d)[:k].astype(float), rtol=0, atol=0)
    np.testing.assert_allclose(e0.u[:, 1], sp[:k] * np.pi / 180, rtol=0, atol=1e-12)
    assert data.sources["input"] == "main.axisP[0]+axisI[0]+axisD[0]"
    # Without arming the whole span is used.
    assert len(logs.rate_loop(log, armed_only=False, min_duration=0.2).experiment(0)) == n
    with pytest.raises(logs.MissingTopicError, match="axisP\\[1\\]"):
        logs.rate_loop(log, axis="pitch")
    with pytest.raises(logs.MissingTopicError, match="motor"):
        logs.rate_loop_betaflight(log, input="motor")
    with pytest.raises(qi.InvalidParameterError, match="input"):
        logs.rate_loop_betaflight(log, input="torque")


def _offset_of_frame(body: bytearray, k: int) -> int:
    # Frames here start with b"I" followed by uvb(k): find the k-th frame start by decoding.
    pos, count = 0, 0
    while count < k:
        pos += 1
        for _ in range(7):  # iteration, time, 5 values
            while body[pos] & 0x80:
                pos += 1
            pos += 1
        count += 1
    return pos
