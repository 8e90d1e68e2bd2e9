"""`quadid vibration`: one-line refusals of files it cannot read, help on every option, and a
report whose advice respects the vibration band and the cut-off floor."""

import argparse

import numpy as np
import pytest

import quadid.cli as qcli
import quadid.vibration as v


def _path(data, rel):
    p = data / rel
    if not p.is_file():
        pytest.skip(f"{p} is not present")
    return p


def _run(capsys, argv, via_main=False):
    rc = qcli.main(["vibration"] + argv) if via_main else v.cli_main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def _one_line(err):
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.data
@pytest.mark.parametrize(
    "rel, found",
    [
        ("px4-ulog-pyulog-samples/sample.ulg", "PX4 ULog (magic ULog header)"),
        ("px4-ulog-robologs-fmuv5/test.ulg", "PX4 ULog"),
        ("betaflight-bbl-fc-blackbox/btfl_001.bbl", "blackbox"),
        ("betaflight-bbl-fc-blackbox/LOG00037.BFL", "blackbox"),
    ],
)
@pytest.mark.parametrize("via_main", [False, True])
def test_binary_logs_are_refused_in_one_line(capsys, shared_data, rel, found, via_main):
    rc, out, err = _run(capsys, [str(_path(shared_data, rel))], via_main)
    assert rc == 2 and out == ""
    line = _one_line(err)
    assert found in line and "columns ax, ay, az" in line and "Traceback" not in err


@pytest.mark.parametrize("via_main", [False, True])
def test_junk_and_bad_csv_are_refused_in_one_line(capsys, tmp_path, via_main):
    junk = tmp_path / "junk.csv"
    junk.write_bytes(bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8)))
    rc, _, err = _run(capsys, [str(junk)], via_main)
    assert rc == 2 and "binary data" in _one_line(err) and "columns ax, ay, az" in err
    latin = tmp_path / "latin.csv"
    latin.write_bytes(b"time,ax,ay,az\n" + b"0,1,2,3\n" * 2000 + b"\xe9\xe9\xe9,1,2,3\n")
    rc, _, err = _run(capsys, [str(latin)], via_main)
    assert rc == 2 and "not UTF-8" in _one_line(err)
    wrong = tmp_path / "wrong.csv"
    wrong.write_text("time,gx,gy,gz\n0,1,2,3\n")
    rc, _, err = _run(capsys, [str(wrong)], via_main)
    assert rc == 2 and "found columns [time, gx, gy, gz]" in _one_line(err)
    rc, _, err = _run(capsys, [str(tmp_path / "missing.csv")], via_main)
    assert rc == 2 and _one_line(err)
    rc, _, err = _run(capsys, ["--nperseg", "many", str(wrong)], via_main)
    assert rc == 2 and "--nperseg" in _one_line(err)


def test_every_option_has_help_and_lists_are_described():
    ap = v._build_parser()
    for act in ap._actions:
        assert act.help and act.help is not argparse.SUPPRESS, act.dest
    helps = {a.dest: a.help for a in ap._actions}
    assert "comma-separated" in helps["conditions"]
    assert "MOTOR:CONDITION=PATH" in helps["files"]
    assert "5 f_max" in helps["bandwidth"] and "20" in helps["fmin"]


def test_report_of_a_rotor_csv(capsys, tmp_path):
    """A CSV with a 60 Hz imbalance line at 1 kHz and a 0.3 Hz manoeuvre: the rotor is found
    within a bin (df = 0.98 Hz), half of it (30 Hz) is below the floor so the low-pass is at
    35 Hz with its check passed and the 60 Hz line is notched; nothing below 20 Hz is reported."""
    fs = 1000.0
    t = np.arange(10_000) / fs
    rng = np.random.default_rng(5)
    a = 0.5 * np.stack([np.sin(2 * np.pi * 60 * t), np.cos(2 * np.pi * 60 * t), np.zeros_like(t)], axis=1)
    a[:, 0] += 2.0 * np.sin(2 * np.pi * 0.3 * t)  # a slow manoeuvre
    a[:, 2] += 9.81
    a += 0.01 * rng.standard_normal(a.shape)
    path = tmp_path / "rotor.csv"
    np.savetxt(path, np.column_stack([t, a]), delimiter=",", header="time,ax,ay,az", comments="")
    rc, out, err = _run(capsys, [str(path)])
    assert rc == 0, err
    assert "low-pass: 35.00 Hz" in out and ": yes" in out and ": NO" not in out
    rc, out, _ = _run(capsys, ["--json", str(path)])
    import json

    d = json.loads(out)["files"][0]
    assert abs(d["peaks"]["rotor_hz"] - 60.0) <= fs / 1024
    assert [round(nt["centre_hz"]) for nt in d["advice"]["notches"]] == [60]
    assert all(p["freq"] >= 20.0 for p in d["peaks"]["peaks"])
    assert d["advice"]["lowpass_hz"] == pytest.approx(35.0) and d["advice"]["rule"]["ok"]
