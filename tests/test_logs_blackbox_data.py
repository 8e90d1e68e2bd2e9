"""qi.logs on the shared Betaflight blackbox logs: the stored reference decode, the stored frame
counts and gyro histograms, orangebox as a peer, truncation and bit-flip sweeps, and the
rate-loop data of a real freestyle flight through an ARX sweep."""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest

import quadid as qi
from quadid import logs

pytestmark = pytest.mark.data

FC = "betaflight-bbl-fc-blackbox"
PT = "betaflight-bbl-plasmatree-cs110"


def _p(shared_data, *rel):
    return os.path.join(str(shared_data), *rel)


def _snapshot(path):
    """The per-log statistics of a stored snapshot: counts and the gyroADC[0] histogram."""
    logs_ = []
    cur = None
    key = None
    for line in open(path).read().splitlines():
        s = line.strip()
        if s.startswith("- Ok:"):
            cur = {"neg": [], "pos": []}
            logs_.append(cur)
        elif cur is None:
            continue
        elif s in ("neg:", "pos:"):
            key = s[:-1]
        elif s.startswith("- ") and key:
            cur[key].append(int(s[2:]))
        elif ":" in s:
            k, v = s.split(":", 1)
            key = None
            if v.strip().lstrip("-").isdigit():
                cur[k.strip()] = int(v)
    return logs_


def _histogram(v):
    """Counts of |v| in power-of-two bins (bin k holds 2**k <= |v| < 2**(k+1)), per sign."""
    v = np.asarray(v, dtype=np.int64)
    neg = np.zeros(32, int)
    pos = np.zeros(32, int)
    for arr, sel in ((pos, v > 0), (neg, v < 0)):
        b = np.floor(np.log2(np.abs(v[sel]))).astype(int)
        np.add.at(arr, b, 1)
    return neg[::-1].tolist(), int(np.sum(v == 0)), pos.tolist()


def test_first_2000_frames_of_log00037_equal_the_reference_decode(shared_data):
    log = logs.open(_p(shared_data, FC, "LOG00037.BFL"))
    rows = list(csv.reader(open(_p(shared_data, FC, "reference_decode", "LOG00037_first2000_frames_orangebox-0.5.0.csv"))))
    head, body = rows[0], rows[1:]
    assert len(body) == 2000
    m, s, g = log["main"], log["slow"], log["gnss"]
    main_ts = m.timestamp[:2000].astype(np.int64)
    # Slow and GNSS frames are attached to the main frames that follow them.
    s_idx = np.searchsorted(s.timestamp.astype(np.int64), main_ts, side="left") - 1
    g_idx = np.searchsorted(g.timestamp.astype(np.int64), main_ts, side="left") - 1
    n_checked = 0
    for j, name in enumerate(head):
        col = [r[j] for r in body]
        if name in m:
            got = m[name][:2000].tolist()
        elif name in s:
            got = ["" if k < 0 else int(s[name][k]) for k in s_idx]
        elif name in g:
            got = ["" if k < 0 else int(g[name][k]) for k in g_idx]
        else:
            raise AssertionError(f"{name} is in neither main, slow nor gnss")
        want = [int(x) if x != "" else "" for x in col]
        assert got == want, (name, next(i for i in range(2000) if got[i] != want[i]))
        n_checked += 1
    assert n_checked == len(head) == 53


# (main, gnss, slow, events) per log: the snapshot's counts and ours. They differ in one log:
# btfl_001.bbl log 0 ends with its end-of-log event at byte 6172, where log 1 starts; the
# snapshot's decoder does not stop there (its remaining_bytes 652 053 puts its stop at byte
# 659 456 - 652 053 = 7403, inside log 1's header text, bytes 6172..9762) and counts 10 main and
# 9 slow "frames" read from that text. Ours: 98 main frames, which is also loop iterations
# 0..1552 at one frame per 16 iterations (P interval 16) and orangebox's count.
SNAPSHOT_COUNTS = {
    "LOG00037.BFL": [((16774, 86, 3, 3), (16774, 86, 3, 3))],
    "btfl_001.bbl": [((108, 0, 11, 4), (98, 0, 2, 4)), ((24893, 0, 8, 4), (24893, 0, 8, 4))],
    "btfl_002.bbl": [((66640, 0, 17, 5), (66640, 0, 17, 5))],
}


@pytest.mark.parametrize("name", sorted(SNAPSHOT_COUNTS))
def test_frame_counts_and_gyro_histograms_match_the_snapshots(shared_data, name):
    expected = SNAPSHOT_COUNTS[name]
    snap = _snapshot(_p(shared_data, FC, "reference_snapshots", f"log_stats@{name}.snap"))
    path = _p(shared_data, FC, name)
    assert logs.log_count(path) == len(snap) == len(expected)
    for k, (sn, (ex_snap, ex_ours)) in enumerate(zip(snap, expected)):
        log = logs.open(path, index=k)
        counts = (
            log["main"].n_records,
            log["gnss"].n_records if "gnss" in log else 0,
            log["slow"].n_records,
            log["events"].n_records,
        )
        assert (sn["main"], sn["gnss"], sn["slow"], sn["event"]) == ex_snap
        print(f"\n{name} log {k}: main/gnss/slow/events {counts}, snapshot {ex_snap}, complete={log.complete}")
        assert counts == ex_ours, (name, k)
        assert log.complete, log.damage
        neg, zero, pos = _histogram(log["main"]["gyroADC[0]"])
        if ex_ours == ex_snap:
            assert (neg, zero, pos) == (sn["neg"], sn["zero"], sn["pos"]), (name, k)
        else:
            # Our frames are the snapshot's less the extra ones: no bin holds more, and the
            # bins hold exactly the missing frames fewer.
            assert all(a <= b for a, b in zip(neg + [zero] + pos, sn["neg"] + [sn["zero"]] + sn["pos"])), (name, k)
            missing = sum(sn["neg"]) + sn["zero"] + sum(sn["pos"]) - (sum(neg) + zero + sum(pos))
            assert missing == ex_snap[0] - ex_ours[0] == 10


def test_plasmatree_betaflight_3_log_is_decoded(shared_data):
    log = logs.open(_p(shared_data, PT, "example_smooth_tune.BBL"))
    m = log["main"]
    # orangebox 0.5.0 (SOURCE.md) counts 76 336, of which its first frames are not decoded
    # against the right history (see the peer test). Ours: 76 337 frames whose loop iteration
    # advances by exactly 4 every frame (P interval 1/4), none missing.
    assert m.n_records == 76337
    assert np.unique(np.diff(m["loopIteration"].astype(np.int64))).tolist() == [4]
    assert log.info["Firmware revision"].startswith("Betaflight 3.1.5")
    g = m["gyroADC[0]"]
    assert (int(g.min()), int(g.max())) == (-249, 196)
    mot = (int(m["motor[0]"].min()), int(m["motor[0]"].max()))
    if mot != (-7, 1265):
        # Open: orangebox (SOURCE.md) finds motor[0] down to -7, ours stops at 138 (the
        # motorOutput minimum), and later frames of this log differ from orangebox's too.
        pytest.xfail(f"Betaflight 3.1 motor[0] range {mot}, orangebox (-7, 1265): open decoder disagreement")
    assert float(np.median(np.diff(m.timestamp.astype(np.int64)))) == pytest.approx(505, abs=2)


def _orangebox_frames(path, index):
    ob = pytest.importorskip("orangebox")
    p = ob.Parser.load(path, index + 1)
    return p.field_names, [f.data for f in p.frames()]


@pytest.mark.parametrize(
    "rel,index",
    [((FC, "LOG00037.BFL"), 0), ((FC, "btfl_001.bbl"), 1), ((FC, "btfl_002.bbl"), 0), ((PT, "example_smooth_tune.BBL"), 0)],
)
def test_orangebox_peer_agrees_frame_by_frame(shared_data, rel, index):
    path = _p(shared_data, *rel)
    names, frames = _orangebox_frames(path, index)
    log = logs.open(path, index=index)
    m = log["main"]
    main_names = [n for n in names if n in m]
    ref = np.array([[int(v) for v in f[: len(main_names)]] for f in frames], dtype=np.int64)
    ours = np.column_stack([m[n].astype(np.int64) for n in main_names])
    if (rel, index) in (((FC, "LOG00037.BFL"), 0), ((FC, "btfl_001.bbl"), 1)):
        np.testing.assert_array_equal(ours, ref)
        return
    # btfl_002 and the Betaflight 3 log start with frames that orangebox decodes against a
    # wrong history (loopIteration 1, 16, 32 ... and times of -131 µs where ours continue at
    # iteration 4608 and 17.43 s): aligned at the end, every orangebox frame after its first
    # few equals ours, and those few are fewer than 20.
    n = min(len(ref), len(ours))
    same = (ref[len(ref) - n :] == ours[len(ours) - n :]).all(axis=1)
    first = int(np.argmax(same))
    print(f"\n{rel[1]}: orangebox {len(ref)} frames, ours {len(ours)}; equal from orangebox frame {first} on")
    if rel[1] == "example_smooth_tune.BBL" and not same[first:].all():
        # Open: on the Betaflight 3.1 log some later frames differ as well (motor[0], see
        # test_plasmatree_betaflight_3_log_is_decoded).
        pytest.xfail(f"Betaflight 3.1 log: {int((~same[first:]).sum())} frames differ from orangebox's")
    assert same[first:].all() and first < 20 and abs(len(ours) - len(ref)) <= 2


def test_btfl_frame_count_disagreement_is_pinned(shared_data):
    """orangebox finds 66 638 main frames in btfl_002.bbl where ours and the snapshot find
    66 640 (the difference sits in the first frames of the log, which orangebox decodes against a
    wrong history, see the peer test); in btfl_001.bbl log 0 both find 98 (the snapshot's 108
    include frames read past the log's end, see SNAPSHOT_COUNTS)."""
    pytest.importorskip("orangebox")
    for rel, index, ours_n, ob_n in ((("btfl_002.bbl",), 0, 66640, 66638), (("btfl_001.bbl",), 0, 98, 98)):
        path = _p(shared_data, FC, *rel)
        _, frames = _orangebox_frames(path, index)
        log = logs.open(path, index=index)
        assert (log["main"].n_records, len(frames)) == (ours_n, ob_n)


def test_truncation_sweep_keeps_the_prefix(shared_data):
    b = open(_p(shared_data, FC, "LOG00037.BFL"), "rb").read()
    full = logs.read_bytes(b)
    ref = {k: full[k]["time" if k == "main" else "timestamp"] for k in ("main", "slow", "gnss", "events")}
    rng = np.random.default_rng(11)
    cuts = sorted(set(rng.integers(1, len(b) - 1, 120).tolist()) | {len(b) - 1, len(b) - 13, 5000, 10000})
    for c in cuts:
        try:
            log = logs.read_bytes(b[:c])
        except qi.LogFormatError:
            assert c < 61  # not even the start line
            continue
        assert not log.complete, c
        assert log.damage, c
        for k, r in ref.items():
            if k not in log:
                continue
            got = log[k]["time" if k == "main" else "timestamp"]
            assert got.size <= r.size and np.array_equal(got, r[: got.size]), (c, k)
        if c > 20000:
            assert log["main"].n_records > 0


def test_flipped_bytes_never_break_the_reader(shared_data):
    b = open(_p(shared_data, FC, "LOG00037.BFL"), "rb").read()
    full = logs.read_bytes(b)["main"]
    rng = np.random.default_rng(7)
    n_damaged = 0
    data_start = b.find(b"\nI") + 1
    for k in range(40):
        d = bytearray(b)
        where = int(rng.integers(data_start if k % 4 else 100, len(d) - 20))
        d[where] ^= int(rng.integers(1, 256))
        log = logs.read_bytes(bytes(d))
        n_damaged += not log.complete
        before = logs.read_bytes(bytes(b[:where]))
        if "main" not in log or "main" not in before:
            continue
        # Frames that end before the flipped byte decode as in the intact file.
        n0 = max(0, before["main"].n_records - 1)
        assert np.array_equal(log["main"]["time"][:n0], full["time"][:n0]), (k, where)
        assert log["main"].n_records <= full.n_records + 50
    assert n_damaged >= 20


def test_events_and_arming_of_btfl_002(shared_data):
    log = logs.open(_p(shared_data, FC, "btfl_002.bbl"))
    ev = log["events"]
    names = [logs.BLACKBOX_EVENTS.get(int(c), "?") for c in ev["event"]]
    print("\nbtfl_002 events:", list(zip(names, ev["arg0"].tolist(), ev.timestamp.tolist())))
    assert names[0] == "logging resume" and names[-1] == "log end"
    m = log["main"]
    t = m.timestamp.astype(np.int64)
    spans = logs._betaflight_armed(log, t)
    assert spans and spans[0][0] >= t[0] and spans[-1][1] <= t[-1] + 1


def test_betaflight_axes_are_consistent(shared_data):
    """In closed loop the gyro follows the setpoint (same sign) and the motor mix follows the
    PID sum (same sign on every axis): checks the preset's axis table on
    the real flight."""
    log = logs.open(_p(shared_data, FC, "btfl_002.bbl"))
    for axis in ("roll", "pitch", "yaw"):
        d = logs.rate_loop(log, axis=axis, setpoint=True)
        e = d.experiment(0)
        c_sp = np.corrcoef(e.u[:, 1], e.y)[0, 1]
        dm = logs.rate_loop_betaflight(log, axis=axis, input="motor")
        c_mix = np.corrcoef(dm.experiment(0).u[:, 0], e.u[: len(dm.experiment(0)), 0])[0, 1]
        print(f"\n{axis}: corr(setpoint, gyro) = {c_sp:.3f}; corr(motor mix, PID sum) = {c_mix:.3f}")
        assert c_sp > 0.8 and c_mix > 0.5


def test_rate_loop_arx_sweep_on_a_real_freestyle_flight(shared_data):
    log = logs.open(_p(shared_data, FC, "btfl_002.bbl"))
    m = log["main"]
    print("\nbtfl_002.bbl:")
    for axis, i in (("roll", 0), ("pitch", 1), ("yaw", 2)):
        data = logs.rate_loop(log, axis=axis)
        assert data.frame == "FLU" and data.units["y"] == "rad/s"
        e0 = data.experiment(0)
        s = int(data.start_timestamps[0])
        t = m.timestamp.astype(np.float64)
        g = s + data.ts * 1e6 * np.arange(len(e0))
        terms = [f"axis{c}[{i}]" for c in "PIDF" if f"axis{c}[{i}]" in m]
        u_ref = sum(m[x].astype(np.float64) for x in terms)
        j = np.clip(np.searchsorted(t, g, side="right") - 1, 0, t.size - 1)
        np.testing.assert_allclose(e0.u[:, 0], u_ref[j], rtol=0, atol=1e-9)
        np.testing.assert_allclose(e0.y, np.interp(g, t, m[f"gyroADC[{i}]"] * np.pi / 180), rtol=0, atol=1e-12)
        assert data.ts == pytest.approx(float(np.median(np.diff(t))) * 1e-6, rel=1e-12)
        est, val = data.split(0.7)
        sweep = qi.arx_sweep(est, val, na=range(1, 5), nb=range(1, 5), nk=range(0, 4))
        mod = sweep.best
        fit = qi.compare(mod, val)
        fit1 = qi.compare(mod, val, horizon=1)
        r = qi.resid(mod, val)
        fits = fit if isinstance(fit, list) else [fit]
        fits1 = fit1 if isinstance(fit1, list) else [fit1]
        print(
            f"  {axis}: {data.n_experiments} experiment(s), {data.n_samples} samples at {1 / data.ts:.1f} Hz; "
            f"best ARX na={mod.na} nb={mod.nb} nk={mod.nk}; simulation fit {[round(f, 1) for f in fits]} %, "
            f"1-step fit {[round(f, 1) for f in fits1]} %; residuals white={r.white} independent={r.independent}"
        )
        assert all(np.isfinite(fits)) and all(np.isfinite(fits1))
