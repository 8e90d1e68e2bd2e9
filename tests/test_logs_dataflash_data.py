"""qi.logs on the shared ArduPilot text logs (ArduCopter 3.0/3.1, LogAnalyzer examples): the
reference facts of their SOURCE.md, every value against an independent line-by-line parse,
pymavlink's text reader where it does not fail, and the rate-loop preset's refusal."""

from __future__ import annotations

import os

import numpy as np
import pytest

import quadid as qi
from quadid import logs

pytestmark = pytest.mark.data

FILES = ("robert_lefebvre_octo_PM.log", "mechanical_fail.log", "underpowered.log")


def _path(shared_data, name):
    return os.path.join(str(shared_data), "ardupilot-text-logs-loganalyzer", name)


def _naive(path):
    """An independent parse: {name: (format letters, labels, [records as token lists])}."""
    fmts, recs = {}, {}
    with open(path, "rb") as f:
        for line in f.read().decode("latin-1").split("\n"):
            tok = [x.strip() for x in line.rstrip("\r").split(",")]
            if tok[0] == "FMT" and len(tok) >= 6:
                fmts[tok[3]] = (tok[4], [x for x in tok[5:] if x])
            elif tok[0] in fmts:
                recs.setdefault(tok[0], []).append(tok[1:])
    return fmts, recs


def test_reference_facts_of_robert_lefebvre_octo_pm(shared_data):
    # ArduPilot's LogAnalyzer UnitTest facts, as transcribed in the folder's SOURCE.md.
    path = _path(shared_data, "robert_lefebvre_octo_PM.log")
    log = qi.logs.open(path)
    assert log.format == "dataflash_text" and log.complete
    assert log.info["formats"] == 27
    assert log.info["vehicle"] == "ArduCopter"
    assert (log.info["firmware_version"], log.info["firmware_hash"]) == ("V3.0.1", "5c6503e2")
    assert log.info["free_ram"] == 1331 and log.info["hardware"] == "APM 2"
    gps, att = log["GPS"], log["ATT"]
    assert [f for f, _ in gps.fields] == ["Status", "Time", "NSats", "HDop", "Lat", "Lng", "RelAlt", "Alt", "Spd", "GCrs"]
    assert [f for f, _ in att.fields] == ["RollIn", "Roll", "PitchIn", "Pitch", "YawIn", "Yaw", "NavYaw"]
    assert gps["NSats"].min() == 6 and gps["NSats"].max() == 8
    assert gps["HDop"][0] == 4.68 and log["CTUN"]["ThrOut"][5] == 139
    p = log.parameters
    assert [p[f"COMPASS_OFS_{a}"] for a in "XYZ"] == [-20.490345, 46.709824, -5.120774]
    assert [p[f"INS_ACCSCAL_{a}"] for a in "XYZ"] == [0.992788, 1.00147, 0.97621]
    assert int(log.duration) == 155  # GPS time of week is the only clock: 594438.201 .. 594593.600 s
    raw = open(path, "rb").read()
    # LogAnalyzer numbers lines from 1 above the file's (its first GPS record, line 551 of the
    # file, is its line 552), so its lineCount 4750 is 4749 line breaks.
    assert log.info["lines"] == raw.count(b"\n") == 4749
    assert list(log["MODE"]["Mode"]) == ["ALT_HOLD", "LOITER", "ALT_HOLD", "STABILIZE"]
    # The GPS record pymavlink's text reader fails on (a fix without a GPS week) is flagged, not lost.
    flagged = [d for d in log.damage if "flagged" in d.reason]
    assert len(flagged) == 1 and "GPS" in flagged[0].reason and "week" in flagged[0].reason
    assert raw[flagged[0].start : flagged[0].end].startswith(b"GPS, 3, 594438201, 6, 4.68")
    assert gps.n_records == 777


@pytest.mark.parametrize("name", FILES)
def test_every_value_equals_an_independent_parse(shared_data, name):
    path = _path(shared_data, name)
    log = qi.logs.open(path)
    assert log.complete, log.damage
    fmts, recs = _naive(path)
    assert set(log.topics()) == set(recs)
    n = 0
    for msg, rows in recs.items():
        letters, labels = fmts[msg]
        td = log[msg]
        assert td.n_records == len(rows), msg
        for j, (letter, label) in enumerate(zip(letters, labels)):
            tok = [r[j] for r in rows]
            col = td[label]
            if letter in "nNZM":
                assert list(col) == tok, (msg, label)
            else:
                assert np.array_equal(col.astype(np.float64), np.array([float(x) for x in tok])), (msg, label)
            n += len(rows)
    assert n > 20000
    assert len(log.parameters) == len({r[0] for r in recs["PARM"]})


def test_pymavlink_text_reader_agrees_where_it_does_not_fail(shared_data):
    DFReader = pytest.importorskip("pymavlink.DFReader")
    # pymavlink's text reader fails on the GPS record without a week of robert_lefebvre_octo_PM.log
    # (TypeError); it reads underpowered.log, which has no GPS.
    with pytest.raises(TypeError):
        r = DFReader.DFReader_text(_path(shared_data, "robert_lefebvre_octo_PM.log"))
        while r.recv_msg() is not None:
            pass
    path = _path(shared_data, "underpowered.log")
    r = DFReader.DFReader_text(path)
    got = {}
    while True:
        m = r.recv_msg()
        if m is None:
            break
        got.setdefault(m.get_type(), []).append(m)
    log = qi.logs.open(path)
    for name in ("ATT", "CTUN", "CURR"):
        td = log[name]
        assert td.n_records == len(got[name])
        for f in got[name][0]._fieldnames:
            assert td[f].tolist() == [getattr(m, f) for m in got[name]], (name, f)


def test_rate_loop_names_the_messages_these_logs_lack(shared_data):
    log = qi.logs.open(_path(shared_data, "mechanical_fail.log"))
    with pytest.raises(logs.MissingTopicError, match=r"no rate-loop data.*RATE\.ROut.*PIDR.*RATE\.R, IMU\.GyrX") as e:
        qi.logs.rate_loop(log, axis="roll")
    assert len(e.value.missing) == 2 and "ATT" in str(e.value)


def test_cli_on_a_text_log(shared_data, tmp_path, capsys):
    path = _path(shared_data, "mechanical_fail.log")
    assert logs.cli_main([path]) == 0
    o = capsys.readouterr().out
    assert "ArduPilot DataFlash (text)" in o and "MOT" in o
    out = tmp_path / "mot.csv"
    assert logs.cli_main([path, "--topic", "MOT", "--csv", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "timestamp,t,Mot1,Mot2,Mot3,Mot4" and len(lines) == 1101
