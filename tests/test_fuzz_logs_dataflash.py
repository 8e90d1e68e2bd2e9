"""The hostile-input matrix over the DataFlash paths of qi.logs: write_dataflash, open and
read_bytes on binary and text DataFlash logs, the ArduPilot rate-loop preset, the CLI."""

from __future__ import annotations

import numpy as np
import pytest

import quadid as qi
from hostile import Entry, Path_, assert_clean
from quadid import logs


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzdf")
    n = 600
    t = 1_000_000 + 2500 * np.arange(n, dtype=np.uint64)
    rng = np.random.default_rng(2)
    u = rng.standard_normal(n).astype(np.float32) * np.float32(0.1)
    y = np.cumsum(u).astype(np.float32)
    path = d / "f.bin"
    qi.logs.write_dataflash(
        path,
        {"RATE": {"R": y, "ROut": u, "RDes": y, "P": y, "POut": u, "Y": y, "YOut": u}, "ATT": {"Roll": np.linspace(-5, 5, n)}},
        t,
        formats={"ATT": {"Roll": "c"}},
        parameters={"ATC_RAT_RLL_P": 0.1},
        texts=[(1_000_500, "ArduCopter V4.5.7 (2a3dc4b7)")],
    )
    text = d / "f.log"
    text.write_bytes(
        b"ArduCopter V3.0.1 (5c6503e2)\r\nFMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format\r\n"
        b"FMT, 1, 17, ATT, cccccCC, RollIn,Roll,PitchIn,Pitch,YawIn,Yaw,NavYaw\r\n"
        b"FMT, 3, 6, MODE, Mh, Mode,ThrCrs\r\n"
        + b"".join(b"ATT, %d.00, 0.25, 1.00, 2.00, 0.00, 111.47, 110.71\r\n" % k for k in range(50))
        + b"MODE, LOITER, 269\r\nATT, 1.0, x\r\n"
    )
    return str(path), str(text), d


def test_fuzz_matrix_over_the_dataflash_paths(flight, tmp_path):
    path, text, d = flight
    log = qi.logs.open(path)
    tlog = qi.logs.open(text)
    raw = open(path, "rb").read()
    traw = open(text, "rb").read()
    out = str(tmp_path / "w.bin")
    t5 = np.arange(5, dtype=np.uint64) * 1000
    entries = [
        Entry("open bin", qi.logs.open, (Path_(path),), extra=[("topics", ["nope"]), ("fields", {"ATT": ["nope"]})]),
        Entry("open bin topics", qi.logs.open, (Path_(path),), {"topics": ["ATT"], "fields": {"ATT": ["Roll"]}}),
        Entry("open text", qi.logs.open, (Path_(text),), {"topics": ["ATT"]}, extra=[("fields", {"ATT": ["nope"]})]),
        Entry(
            "read_bytes bin",
            qi.logs.read_bytes,
            (raw,),
            extra=[
                ("arg0", raw[:100]),
                ("arg0", raw[:89] + bytes(200)),
                ("arg0", bytes([0xA3, 0x95, 0x80])),
                ("arg0", raw[:89] + b"\xa3\x95\x80" * 40),
                ("arg0", raw[: len(raw) // 2] + bytes(range(256)) * 4 + raw[len(raw) // 2 :]),
            ],
        ),
        Entry(
            "read_bytes text",
            qi.logs.read_bytes,
            (traw,),
            extra=[
                ("arg0", traw[:150]),
                ("arg0", b"FMT, 1, 200, ATT, " + b"Z" * 300 + b", a\n"),
                ("arg0", b"FMT, 1, 5, A, BB, x,y\nA, 300, 1\nA, -1, 1\nA, 1e999, 1\nA, nan, 1\n"),
                ("arg0", b"FMT, 1, 7, A, ff, x,y\nA, inf, nan\nA, 1e400, -1e400\n"),
            ],
        ),
        Entry(
            "write_dataflash",
            qi.logs.write_dataflash,
            (Path_(out), {"ATT": {"Roll": np.linspace(-1, 1, 5), "N": np.arange(5, dtype=np.int16), "S": ["a"] * 5}}, t5),
            {
                "formats": {"ATT": {"Roll": "c"}},
                "units": {"ATT": {"Roll": "deg"}},
                "multipliers": {"ATT": {"Roll": 0.01}},
                "parameters": {"P": 1.5},
                "texts": [(1, "hello")],
                "start_timestamp": 0,
            },
            extra=[
                ("arg2", t5[::-1].copy()),
                ("arg1", {"ATT": {"Roll": np.arange(4.0)}}),
                ("arg1", {"AT T": {"Roll": np.arange(5.0)}}),
                ("arg1", {"ATTITUDE": {"Roll": np.arange(5.0)}}),
                ("arg1", {"FMT": {"Roll": np.arange(5.0)}}),
                ("arg1", {"ATT": {"TimeUS": np.arange(5.0)}}),
                ("arg1", {"ATT": {"x" * 70: np.arange(5.0)}}),
                ("arg1", {"ATT": {f"F{i}": np.arange(5.0) for i in range(16)}}),
                ("arg1", {"ATT": {"S": ["x" * 65] * 5}}),
                ("arg1", {"ATT": {"S": ["a\0b"] * 5}}),
                ("arg1", {"ATT": {"A": np.zeros((5, 31), np.int16)}}),
                ("arg1", {"ATT": {"A": np.zeros((5, 3, 2))}}),
                ("arg1", {"ATT": {"A": np.array([1 + 2j] * 5)}}),
                ("arg1", {}),
                ("formats", {"ATT": {"Roll": "h"}}),
                ("formats", {"ATT": {"Roll": "L"}}),
                ("formats", {"ATT": {"Roll": "g"}}),
                ("formats", {"ATT": {"N": "Z"}}),
                ("formats", {"ATT": {"Roll": "XY"}}),
                ("formats", {"ATT": {"Nope": "f"}}),
                ("units", {"ATT": {"Roll": ""}}),
                ("units", {"ATT": {"Roll": 3}}),
                ("multipliers", {"ATT": {"Roll": float("nan")}}),
                ("parameters", {"P": float("inf")}),
                ("parameters", {"A_VERY_LONG_PARAMETER_NAME": 1.0}),
                ("texts", [(1, "x" * 65)]),
                ("texts", [(-1, "x")]),
                ("texts", [(1,)]),
            ],
        ),
        Entry(
            "rate_loop dataflash",
            qi.logs.rate_loop,
            (log,),
            {"axis": "roll", "rate": 200.0, "max_gap": 0.05, "min_duration": 0.5, "armed_only": True, "setpoint": True},
            extra=[("arg0", tlog), ("rate", 1e7), ("axis", "yaw")],
        ),
        Entry("FlightLog.__getitem__ bin", log.__getitem__, ("ATT",), extra=[("arg0", ("ATT", 1)), ("arg0", "RATE")]),
        Entry("FlightLog.__getitem__ text", tlog.__getitem__, ("MODE",)),
        Entry("FlightLog.summary", log.summary),
        Entry("FlightLog.topic_info text", tlog.topic_info),
        Entry("TopicData.__getitem__", log["ATT"].__getitem__, ("Roll",)),
        Entry(
            "cli_main",
            logs.cli_main,
            ([path],),
            extra=[("arg0", [text, "--topic", "MODE", "--csv", str(d / "m.csv")]), ("arg0", [path, "--topic", "nope"])],
        ),
    ]
    n = assert_clean(entries, str(tmp_path), min_cases=150)
    print(f"qi.logs DataFlash hostile matrix: {n} cases, 0 failures")


def test_random_dataflash_bytes_never_escape_the_contract(flight):
    path, text, _ = flight
    rng = np.random.default_rng(5)
    raw = open(path, "rb").read()
    traw = open(text, "rb").read()
    for k in range(300):
        src = raw if k % 2 else traw
        b = bytearray(src)
        if k % 3 == 0:
            b = bytearray(src[: int(rng.integers(3, 400))]) + bytearray(
                rng.integers(0, 256, int(rng.integers(0, 3000))).astype(np.uint8).tobytes()
            )
        else:
            for i in rng.integers(3, len(b), int(rng.integers(1, 30))):
                b[i] = int(rng.integers(0, 256))
        try:
            log = qi.logs.read_bytes(bytes(b))
        except qi.LogFormatError:
            continue
        for key in log._topics:
            if log._topics[key]["decoded"]:
                log[key]
