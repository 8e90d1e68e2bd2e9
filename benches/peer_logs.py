"""Peer comparison of the ULog reader: qi.logs vs pyulog on the shared PX4 logs, same process,
medians of repeated runs, reported as ratios (pyulog time / quadid time).

    python benches/peer_logs.py            # all comparisons
    python benches/peer_logs.py --quick    # fewer repeats
    python benches/peer_logs.py --only dataflash   # one reader family (ulog, dataflash or blackbox)
    python benches/peer_logs.py --only ulog --stat min   # ULog rows: fastest repeat, not median

- Every topic of every shared ULog: ``qi.logs.open(path)`` followed by fetching every topic
  instance and every one of its columns (Rust decode plus the numpy columns handed to Python,
  which are built when first asked for) against ``pyulog.ULog(path)`` (which builds every
  column); both include reading the file from the page cache. The two sides are timed
  alternately in CPU time of the process (``time.process_time``, one thread each), so that
  other load on this shared machine does not enter the ratio.
- 3 topics of the largest log against all of its topics (``topics=[...]``), for quadid and pyulog
  (``message_name_filter_list``), and quadid's 3-topic time as a fraction of its all-topic time,
  beside the share of the data bytes those topics hold; two selections (one with the 250 Hz IMU
  topic, one without), and the floor: no topic selected (the file read, every message header
  walked, definitions and parameters decoded), the cost any selection pays. quadid's
  selections, floor and all-topic read are timed in turn in one loop, so that the fractions
  compare times taken in the same phase of the machine.
- A large log: every topic of the largest shared ULog written 10 times one after the other by
  ``qi.logs.write_ulog`` (40 MB), every topic against pyulog, and quadid's selections and floor
  as fractions of its all-topic read (timed in turn): the per-file costs (formats,
  parameters, Python objects per topic) that weigh on a 4 MB log shrink beside the data.
  Beside them, in the same loop, about the least any selection of a log without an index costs: the
  file mapped and one byte of each 64-byte line loaded, in order (``one_pass``), as a fraction
  of the all-topic read.
- The disk-read limit of this machine: plain Python ``f.read()`` of the same files, warm (page
  cache) and cold (after ``posix_fadvise(DONTNEED)`` asked the kernel to drop the file's cached
  pages; best effort, the kernel may keep some), in MB/s, beside the reader's MB/s.

Both sides are checked to give the same columns before timing.

- Betaflight blackbox: every log of every shared blackbox file against orangebox (see
  ``blackbox_section``).
DataFlash: every message of a synthetic ``.bin`` written by ``qi.logs.write_dataflash`` and of
the shared ArduPilot text logs, ``qi.logs.open`` against pymavlink's ``DFReader_binary`` /
``DFReader_text`` reading every message (``recv_msg`` until the end; pymavlink's text reader
fails on robert_lefebvre_octo_PM.log, which is timed for quadid only). Both sides run on one
thread; the DataFlash rows are CPU time of the process (``time.process_time``), so that other
load on the machine does not enter the ratio.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import time
from pathlib import Path

import numpy as np
from pyulog import ULog

from quadid import logs as ql

THREE = ["sensor_combined", "vehicle_attitude", "actuator_controls_0"]
#: A second selection of 3 topics of the largest log: attitude, rate setpoint and controls (the
#: attitude and rate loops without the 250 Hz IMU topic), a smaller share of its bytes.
THREE_SMALL = ["vehicle_attitude", "vehicle_rates_setpoint", "actuator_controls_0"]


def data_dir() -> Path:
    here = Path(__file__).resolve()
    for c in (
        here.parents[1] / ".." / "shared" / "data",
        here.parents[2] / ".." / "shared" / "data",
        here.parents[2] / "shared" / "data",
    ):
        if c.is_dir():
            return c.resolve()
    raise SystemExit("shared data not found")


def median_time(fn, repeats, clock=time.perf_counter):
    ts = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        ts.append(clock() - t0)
    return float(np.median(ts))


#: The statistic of the repeats reported (``--stat``): the median, or the minimum (the time each
#: side reaches when the machine is quiet; other load only adds time, and on a shared machine
#: the medians swing with it).
STAT = np.median


def interleaved_times(fns, repeats, clock=time.process_time):
    """``STAT`` of the times of the functions ``fns`` timed in turn (a, b, c, a, b, c, ...), so
    that a slow phase of the machine falls on every one alike."""
    ts = [[] for _ in fns]
    for _ in range(repeats):
        for fn, t in zip(fns, ts):
            t0 = clock()
            fn()
            t.append(clock() - t0)
    return [float(STAT(t)) for t in ts]


def paired_times(fa, fb, repeats, clock=time.process_time):
    """Medians of ``fa`` and ``fb`` timed alternately (see ``interleaved_times``)."""
    ta, tb = interleaved_times((fa, fb), repeats, clock)
    return ta, tb


def read_all(path, topics=None):
    """Opens the log and fetches every topic instance and every column (what a script reading
    every topic does)."""
    log = ql.open(path, topics=topics)
    for r in log.topic_info():
        if topics is not None and r["name"] not in topics:
            continue
        td = log[r["name"], r["instance"]]
        for k in td:
            td[k]
    return log


def byte_share(path, topics):
    """Fraction of the data-message bytes of ``path`` that belong to ``topics`` (walked here
    from the message headers: 'A' maps a subscription id to its topic, 'D' carries the id)."""
    b = open(path, "rb").read()
    pos, subs, sel, tot = 16, {}, 0, 0
    while pos + 3 <= len(b):
        size = int.from_bytes(b[pos : pos + 2], "little")
        kind = b[pos + 2]
        body = b[pos + 3 : pos + 3 + size]
        if kind == ord("A"):
            subs[int.from_bytes(body[1:3], "little")] = body[3:].decode("latin-1")
        elif kind == ord("D") and len(body) >= 2:
            tot += size
            sel += size if subs.get(int.from_bytes(body[0:2], "little")) in topics else 0
        pos += 3 + size
    return sel / tot if tot else 0.0


def header_line_share(path):
    """Fraction of the 64-byte lines of ``path`` that hold a byte of a message header (the
    lines a walk over the headers must load)."""
    b = open(path, "rb").read()
    pos, starts = 16, []
    while pos + 3 <= len(b):
        starts.append(pos)
        pos += 3 + int.from_bytes(b[pos : pos + 2], "little")
    s = np.array(starts, dtype=np.int64)
    lines = np.unique(np.concatenate([s // 64, (s + 2) // 64]))
    return len(lines) / -(-len(b) // 64)


def one_pass(path):
    """Maps ``path`` as ``qi.logs.open`` does (read-only, populated in one call) and loads one
    byte of every 64-byte line, in file order: about the least any selection costs a reader of
    a format without an index. Each message header must be read to find the next, the headers
    lie on most lines (see ``header_line_share``), and a sequential pass brings the other lines
    in with them. numpy's strided sum issues independent loads, so this runs at the memory
    system's rate; a walk cannot, the address of each header comes from the one before it."""
    with open(path, "rb") as f:
        m = ql._map(f.fileno())
        try:
            a = np.frombuffer(m, dtype=np.uint8)
            a[::64].sum()
            del a
        finally:
            m.close()


def large_log(src, out, repeat):
    """A large ULog with known content: every topic instance of ``src`` written ``repeat`` times
    one after the other (timestamps shifted by the span of ``src`` each time) by
    ``qi.logs.write_ulog``, with its parameters; field names flattened to ULog identifiers
    (``xyz[0]`` -> ``xyz_0``). Returns the path."""
    import re

    log = ql.open(src)
    t0, t1 = log.start_timestamp, log.last_timestamp
    span = int(t1 - t0) + 1000
    topics, stamps = {}, {}
    for r in log.topic_info():
        td = log[r["name"], r["instance"]]
        if td.n_records == 0:
            continue
        key = (r["name"], r["instance"])
        cols = {}
        for k in td:
            if k in ("timestamp", "t") or td[k].dtype.kind not in "biuf":
                continue
            cols[re.sub(r"[^A-Za-z0-9_]", "_", k)[:60]] = np.tile(td[k], repeat)
        if not cols:
            continue
        ts = td["timestamp"].astype(np.uint64)
        topics[key] = cols
        stamps[key] = np.concatenate([ts + np.uint64(i * span) for i in range(repeat)])
    params = {k: v for k, v in log.parameters.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    ql.write_ulog(out, topics, stamps, parameters=params, start_timestamp=int(t0), sync_every=0)
    return out


def large_section(src, rep):
    """Every topic of a large log (``large_log`` of the largest shared ULog, 10 times) against
    pyulog, and quadid's selections as fractions of its all-topic read (timed in turn)."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = large_log(src, os.path.join(d, "large.ulg"), 10)
        same(path)
        tq, tp = paired_times(lambda: read_all(path), lambda: ULog(path), max(3, rep // 2))
        sels = {"3 topics with sensor_combined": THREE, "3 topics without it": THREE_SMALL, "no topic": []}
        fns = [lambda: read_all(path)] + [lambda s=s: read_all(path, topics=s) for s in sels.values()]
        ts = interleaved_times(fns + [lambda: one_pass(path)], 2 * rep)
        fr = {f"{k} ({100 * byte_share(path, v):.0f} % of the bytes)": t / ts[0] for (k, v), t in zip(sels.items(), ts[1:-1])}
        return {
            "source": os.path.basename(src),
            "repeat": 10,
            "bytes": os.path.getsize(path),
            "quadid_s": tq,
            "pyulog_s": tp,
            "ratio": tp / tq,
            "quadid_all_s": ts[0],
            "fractions": fr,
            "one_pass_s": ts[-1],
            "one_pass_fraction_of_all": ts[-1] / ts[0],
            "header_line_share": header_line_share(path),
        }


def disk_read(files, repeats):
    """Plain-Python read throughput of ``files`` in MB/s: (warm, cold)."""
    total = sum(os.path.getsize(f) for f in files)

    def read(drop):
        for f in files:
            with open(f, "rb") as fh:
                if drop and hasattr(os, "posix_fadvise"):
                    os.posix_fadvise(fh.fileno(), 0, 0, os.POSIX_FADV_DONTNEED)
                fh.read()

    warm = median_time(lambda: read(False), repeats)
    cold = median_time(lambda: read(True), repeats)
    read(False)  # leave the files cached for the timings that follow
    return total / warm / 1e6, total / cold / 1e6


def same(path):
    ref = ULog(path)
    log = ql.open(path)
    for d in ref.data_list:
        td = log[d.name, d.multi_id]
        for k, v in d.data.items():
            assert np.array_equal(td[k], v, equal_nan=True), (path, d.name, k)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--only", choices=("ulog", "dataflash", "blackbox"), help="compare one reader family only")
    ap.add_argument(
        "--stat", choices=("median", "min"), default="median", help="statistic of the repeats in the ULog comparisons"
    )
    a = ap.parse_args()
    global STAT
    STAT = np.min if a.stat == "min" else np.median
    rep = 3 if a.quick else 7
    if a.only == "dataflash":
        rows_df = dataflash_rows(rep)
        if a.json:
            print(json.dumps({"dataflash": rows_df}, indent=1))
        else:
            print_dataflash(rows_df)
        return
    if a.only == "blackbox":
        bb = blackbox_section(rep)
        if a.json:
            print(json.dumps({"blackbox": bb}, indent=1))
        else:
            print_blackbox(bb)
        return
    files = sorted(glob.glob(str(data_dir() / "px4-ulog-*" / "*.ulg")))
    rows = []
    tot_q = tot_p = 0.0
    tot_b = 0
    for f in files:
        same(f)
        tq, tp = paired_times(lambda: read_all(f), lambda: ULog(f), rep)
        n = os.path.getsize(f)
        tot_q += tq
        tot_p += tp
        tot_b += n
        rows.append(
            {
                "file": os.path.basename(f),
                "bytes": n,
                "quadid_s": tq,
                "pyulog_s": tp,
                "ratio": tp / tq,
                "quadid_MB_s": n / tq / 1e6,
            }
        )
    big = max(files, key=os.path.getsize)
    allp = next(r["pyulog_s"] for r in rows if r["file"] == os.path.basename(big))
    # quadid's fractions: every selection, no topic and all topics timed in turn, in one loop
    # (each takes milliseconds, so many repeats); pyulog's selections paired with quadid's.
    t3s_q = interleaved_times(
        [lambda: read_all(big)] + [lambda sel=sel: read_all(big, topics=sel) for sel in (THREE, THREE_SMALL, [])], 10 * rep
    )
    all_q, floor = t3s_q[0], t3s_q[3]
    selections = []
    for sel, t3q_own in zip((THREE, THREE_SMALL), t3s_q[1:3]):
        t3q, t3p = paired_times(lambda: read_all(big, topics=sel), lambda: ULog(big, message_name_filter_list=sel), rep)
        selections.append(
            {
                "file": os.path.basename(big),
                "topics": sel,
                "quadid_s": t3q_own,
                "quadid_all_s": all_q,
                "quadid_fraction_of_all": t3q_own / all_q,
                "byte_share": byte_share(big, sel),
                "pyulog_s": t3p,
                "pyulog_all_s": allp,
                "ratio": t3p / t3q,
            }
        )
    large = large_section(big, rep)
    warm, cold = disk_read(files, rep)
    out = {
        "large": large,
        "disk_read_MB_s": {"warm": warm, "cold": cold},
        "files": rows,
        "all_files": {
            "bytes": tot_b,
            "quadid_s": tot_q,
            "pyulog_s": tot_p,
            "ratio": tot_p / tot_q,
            "quadid_MB_s": tot_b / tot_q / 1e6,
        },
        "selections": selections,
        "no_topic": {"file": os.path.basename(big), "quadid_s": floor, "quadid_fraction_of_all": floor / all_q},
    }
    if a.only is None:
        out["blackbox"] = blackbox_section(rep)
        out["dataflash"] = dataflash_rows(rep)
    if a.json:
        print(json.dumps(out, indent=1))
        return
    print(f"{'file':<32} {'bytes':>9} {'quadid ms':>10} {'pyulog ms':>10} {'ratio':>7} {'MB/s':>7}")
    for r in rows:
        print(
            f"{r['file']:<32} {r['bytes']:>9} {r['quadid_s'] * 1e3:>10.2f} {r['pyulog_s'] * 1e3:>10.1f} {r['ratio']:>7.1f} {r['quadid_MB_s']:>7.0f}"
        )
    s = out["all_files"]
    print(
        f"{'all shared ULogs':<32} {s['bytes']:>9} {s['quadid_s'] * 1e3:>10.2f} {s['pyulog_s'] * 1e3:>10.1f} {s['ratio']:>7.1f} {s['quadid_MB_s']:>7.0f}"
    )
    print(
        f"disk read (plain Python f.read of the same files): warm {warm:.0f} MB/s, cold {cold:.0f} MB/s; "
        f"quadid reads every topic at {s['quadid_MB_s']:.0f} MB/s"
    )
    for t in out["selections"]:
        print(
            f"3 topics of {t['file']} ({', '.join(t['topics'])}; {100 * t['byte_share']:.0f} % of its data bytes): "
            f"quadid {t['quadid_s'] * 1e3:.2f} ms ({100 * t['quadid_fraction_of_all']:.0f} % of all topics), "
            f"pyulog {t['pyulog_s'] * 1e3:.1f} ms (all: {t['pyulog_all_s'] * 1e3:.1f} ms), ratio {t['ratio']:.1f}"
        )
    z = out["no_topic"]
    print(
        f"no topic of {z['file']} (file read, headers walked, definitions and parameters decoded): "
        f"quadid {z['quadid_s'] * 1e3:.2f} ms ({100 * z['quadid_fraction_of_all']:.0f} % of all topics)"
    )
    g = out["large"]
    print(
        f"large log ({g['bytes'] / 1e6:.0f} MB: every topic of {g['source']} written {g['repeat']} times by write_ulog): "
        f"every topic quadid {g['quadid_s'] * 1e3:.1f} ms, pyulog {g['pyulog_s'] * 1e3:.0f} ms, ratio {g['ratio']:.1f}; "
        + "; ".join(f"{k} {100 * v:.0f} % of all topics" for k, v in g["fractions"].items())
    )
    print(
        f"  about the least any selection of it costs without an index: mapping the file and loading each 64-byte line once "
        f"({100 * g['header_line_share']:.0f} % of the lines hold a message header) takes {g['one_pass_s'] * 1e3:.1f} ms, "
        f"{100 * g['one_pass_fraction_of_all']:.0f} % of quadid's all-topic read"
    )
    if "blackbox" in out:
        print_blackbox(out["blackbox"])
    if "dataflash" in out:
        print_dataflash(out["dataflash"])


# -- Betaflight blackbox ----------------------------------------------------------------
#
# Every log of every shared blackbox file: ``qi.logs.open(path, index=k)`` (all frames and
# topics into numpy columns) against orangebox decoding every frame of the same log
# (``list(Parser.load(path, k + 1).frames())``); orangebox is timed once per log (it takes
# seconds), quadid as the median of the repeats. Both are checked to give the same last main
# frame and frame counts within 10.


def blackbox_section(rep):
    try:
        from orangebox import Parser
    except ImportError:
        return {"skipped": "orangebox is not installed"}
    files = sorted(
        glob.glob(str(data_dir() / "betaflight-bbl-*" / "*.bbl"))
        + glob.glob(str(data_dir() / "betaflight-bbl-*" / "*.BBL"))
        + glob.glob(str(data_dir() / "betaflight-bbl-*" / "*.BFL"))
    )
    rows = []
    for f in files:
        for k in range(ql.log_count(f)):
            ours = ql.open(f, index=k)["main"]
            t0 = time.perf_counter()
            p = Parser.load(f, k + 1)
            frames = list(p.frames())
            to = time.perf_counter() - t0
            assert abs(len(frames) - ours.n_records) <= 10, (f, k)
            # The Betaflight 3.1 log is exempt: an open decoding disagreement with orangebox
            # (tests/test_logs_blackbox_data.py); its timing is still the same work.
            if frames and "example_smooth_tune" not in f:
                names = [n for n in p.field_names if n in ours]
                # Compared on the last frame: orangebox decodes the first frames of two logs
                # against a wrong history (tests/test_logs_blackbox_data.py).
                assert [int(v) for v in frames[-1].data[: len(names)]] == [int(ours[n][-1]) for n in names], (f, k)
            tq = median_time(lambda: ql.open(f, index=k), rep)
            n = os.path.getsize(f)
            rows.append(
                {
                    "file": f"{os.path.basename(f)}#{k}",
                    "bytes": n,
                    "frames": ours.n_records,
                    "quadid_s": tq,
                    "orangebox_s": to,
                    "ratio": to / tq,
                }
            )
    return {"logs": rows}


def print_blackbox(bb):
    if "skipped" in bb:
        print(f"blackbox: {bb['skipped']}")
        return
    print(f"{'blackbox log':<32} {'frames':>9} {'quadid ms':>10} {'orangebox ms':>13} {'ratio':>7}")
    for r in bb["logs"]:
        print(f"{r['file']:<32} {r['frames']:>9} {r['quadid_s'] * 1e3:>10.2f} {r['orangebox_s'] * 1e3:>13.0f} {r['ratio']:>7.0f}")


def print_dataflash(rows) -> None:
    print(f"{'DataFlash file':<32} {'bytes':>9} {'quadid ms':>10} {'pymavlink ms':>12} {'ratio':>7} {'MB/s':>7}")
    for r in rows:
        pm = f"{r['pymavlink_s'] * 1e3:>12.1f}" if r["pymavlink_s"] is not None else f"{'fails':>12}"
        ratio = f"{r['ratio']:>7.1f}" if r["ratio"] is not None else f"{'-':>7}"
        print(f"{r['file']:<32} {r['bytes']:>9} {r['quadid_s'] * 1e3:>10.2f} {pm} {ratio} {r['quadid_MB_s']:>7.0f}")


# -- ArduPilot DataFlash -----------------------------------------------------------------


def _pymavlink_all(cls, path):
    r = cls(path)
    n = 0
    while r.recv_msg() is not None:
        n += 1
    return n


def _pymavlink_fmt(cls, path):
    r = cls(path)
    n = 0
    while (m := r.recv_msg()) is not None:
        n += m.get_type() == "FMT"
    return n


def dataflash_rows(rep):
    import tempfile

    from pymavlink import DFReader

    rows = []
    with tempfile.TemporaryDirectory() as d:
        n = 100_000
        t = 1000 + 2500 * np.arange(n, dtype=np.uint64)
        v = np.linspace(-1, 1, n).astype(np.float32)
        syn = os.path.join(d, "synthetic.bin")
        ql.write_dataflash(
            syn,
            {
                "RATE": {k: v for k in ("RDes", "R", "ROut", "PDes", "P", "POut", "YDes", "Y", "YOut")},
                "IMU": {"I": np.zeros(n, np.uint8), **{k: v for k in ("GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ")}},
                "ATT": {"Roll": np.linspace(-30, 30, n), "Lat": np.full(n, 44.0290459)},
            },
            t,
            formats={"ATT": {"Roll": "c", "Lat": "L"}},
        )
        files = [(syn, DFReader.DFReader_binary)]
        files += [(f, DFReader.DFReader_text) for f in sorted(glob.glob(str(data_dir() / "ardupilot-text-logs-*" / "*.log")))]
        for f, cls in files:
            log = ql.open(f)
            tq = median_time(lambda: ql.open(f), rep, time.process_time)
            try:
                # Same records on both sides (the text reader keeps no FMT topic: its FMT lines
                # are definitions, which pymavlink also returns as messages).
                n_ref = _pymavlink_all(cls, f) - (_pymavlink_fmt(cls, f) if "FMT" not in log.topics() else 0)
                assert n_ref == sum(log[k].n_records for k in log.topics()), (f, n_ref)
                tp = median_time(lambda: _pymavlink_all(cls, f), max(1, rep // 2), time.process_time)
            except TypeError:
                tp = None
            size = os.path.getsize(f)
            rows.append(
                {
                    "file": os.path.basename(f),
                    "bytes": size,
                    "quadid_s": tq,
                    "pymavlink_s": tp,
                    "ratio": tp / tq if tp is not None else None,
                    "quadid_MB_s": size / tq / 1e6,
                }
            )
    return rows


if __name__ == "__main__":
    main()
