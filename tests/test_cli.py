import json
import subprocess
import sys

import numpy as np
import pytest

import quadid as qi
from conftest import simulate_arx
from quadid.cli import main


def _csv(path, y, u):
    with open(path, "w") as f:
        f.write("t,rate,u_roll\n")
        for k, (a, b) in enumerate(zip(y, u)):
            f.write(f"{k * 0.004},{float(a)!r},{float(b)!r}\n")


def test_identify_on_csv_matches_the_api(tmp_path, capsys):
    rng = np.random.default_rng(4)
    u = np.sign(rng.standard_normal(2000))
    y = simulate_arx([1.0, -1.2, 0.5], [[0.0, 0.0, 0.7, 0.2]], u, 0.05 * rng.standard_normal(2000))
    _csv(tmp_path / "est.csv", y[:1400], u[:1400])
    _csv(tmp_path / "val.csv", y[1400:], u[1400:])
    rc = main(
        [
            "identify",
            str(tmp_path / "est.csv"),
            "--y",
            "rate",
            "--u",
            "u_roll",
            "--ts",
            "0.004",
            "--na",
            "1:3",
            "--nb",
            "1:3",
            "--nk",
            "1:3",
            "--val",
            str(tmp_path / "val.csv"),
            "--json",
            "--out",
            str(tmp_path / "m.json"),
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    sw = qi.arx_sweep(
        qi.IdData(y[:1400], u[:1400], 0.004), qi.IdData(y[1400:], u[1400:], 0.004), na=range(1, 4), nb=range(1, 4), nk=range(1, 4)
    )
    assert (out["best"]["na"], out["best"]["nb"], out["best"]["nk"]) == (sw.best.na, sw.best.nb, sw.best.nk)
    assert out["validation"]["fit"] == pytest.approx(qi.compare(sw.best, qi.IdData(y[1400:], u[1400:], 0.004)), rel=1e-6)
    m = qi.load(tmp_path / "m.json")
    np.testing.assert_allclose(m.params, sw.best.params, rtol=1e-6)


def test_identify_bad_input_exit_code(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("rate,u\n1,2\n3,x\n")
    assert main(["identify", str(p), "--y", "rate", "--u", "u", "--ts", "0.004"]) == 2
    assert "not a number" in capsys.readouterr().err
    assert main(["identify", str(tmp_path / "none.csv"), "--y", "a", "--u", "b", "--ts", "0.004"]) == 2
    p.write_text("rate,u\n1,2\n")
    assert main(["identify", str(p), "--y", "nope", "--u", "u", "--ts", "0.004"]) == 2


def test_demo_end_to_end(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "quadid", "demo", "--out", str(tmp_path / "d"), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    # Calibration recovers the simulator's error models.
    acc = s["calibration"]["accelerometer"]
    assert acc["rmse_after_g"] < acc["rmse_before_g"] / 10 and acc["max_abs_error"] < 2e-3
    assert s["calibration"]["magnetometer"]["offset_error_uT"] < 0.5
    assert s["calibration"]["magnetometer"]["ellipsoid_rel_error"] < 0.01
    # Balancing lowers the total vibration strength.
    assert s["balancing"]["total_after"] < s["balancing"]["total_before"]
    # Grey box within three reported standard deviations of the simulator's values.
    g = s["greybox"]
    assert abs(g["kt"] - g["kt_truth"]) < 3 * g["kt_std"]
    for v, sd, tr in zip(g["inertia"], g["inertia_std"], g["inertia_truth"]):
        assert abs(v - tr) < 3 * sd
    # Identification: the simulator has one sample of delay; gain and dominant poles recovered.
    i = s["identification"]
    assert i["best"]["nk"] == 1 and i["fit_validation"] > 95.0
    assert abs(i["dc_gain"] - i["dc_gain_truth"]) < 0.03 * abs(i["dc_gain_truth"])
    for est, tr in zip(i["dominant_pole_radii"], i["dominant_pole_radii_truth"]):
        assert abs(est - tr) < 0.005
    # Tuning improves the thesis cost on the model and in the 6-DOF flight.
    assert s["control"]["ga"]["cost_itae"] < s["control"]["ga"]["baseline_cost_itae"]
    assert s["flight"]["itae_improvement_percent"] > 0.0
    # The spine recovers the thesis' published structure from its own rig.
    assert s["thesis_model_check"]["best"] == [10, 10, 5]
    for f in (
        "model.json",
        "sweep.json",
        "accel_calibration.json",
        "mag_calibration.json",
        "tuned_gains.json",
        "lqr_roll.json",
        "quadid_params.h",
        "flights.csv",
        "summary.json",
        "summary.txt",
    ):
        assert (tmp_path / "d" / f).exists(), f
    m = qi.load(tmp_path / "d" / "model.json")
    assert isinstance(m, qi.PolyModel) and m.nk == 1
    assert qi.load(tmp_path / "d" / "tuned_gains.json").gains == s["control"]["ga"]["gains"]
    assert not [p for p in (tmp_path / "d").iterdir() if p.name.startswith(".")]  # no temporary files left


def _tiny_csv(tmp_path):
    rng = np.random.default_rng(2)
    u = np.sign(rng.standard_normal(600))
    y = simulate_arx([1.0, -0.6], [[0.0, 1.0]], u, 0.02 * rng.standard_normal(600))
    p = tmp_path / "d.csv"
    with open(p, "w") as f:
        f.write("rate,u_roll,other\n")
        for a, b in zip(y, u):
            f.write(f"{float(a)!r},{float(b)!r},0\n")
    return str(p)


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--y", "other"], "--y given 2 times"),
        (["--val", "VAL", "--split", "0.5"], "--val and --split"),
        (["--ts", "0.01"], "--ts given more than once"),
        (["--na", "1:2"], "--na given more than once"),
        (["--criterion", "val_fit"], "needs validation data"),
    ],
)
def test_identify_refuses_options_it_would_ignore(tmp_path, capsys, extra, match):
    f = _tiny_csv(tmp_path)
    extra = [f if x == "VAL" else x for x in extra]
    rc = main(
        ["identify", f, "--y", "rate", "--u", "u_roll", "--ts", "0.004", "--na", "1:2", "--nb", "1:2", "--nk", "1:2"] + extra
    )
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert match in err[-1]


def test_version_and_help_texts(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"quadid {qi.__version__}"
    from quadid.cli import build_parser

    p = build_parser()
    assert p.description
    sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    for verb in ("identify", "demo"):
        sp = sub.choices[verb]
        assert sp.description, verb
        for action in sp._actions:
            assert action.help, (verb, action.dest)
    for action in p._actions:
        assert action.help, action.dest
    assert main(["identify", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "1:10 means 1, 2, ..., 10" in text and "CSV layout" in text


def test_identify_reports_statuses_edges_and_both_aics(tmp_path, capsys):
    f = _tiny_csv(tmp_path)
    rc = main(
        [
            "identify",
            f,
            "--y",
            "rate",
            "--u",
            "u_roll",
            "--ts",
            "0.004",
            "--na",
            "0:1",
            "--nb",
            "1:2",
            "--nk",
            "1:2",
            "--json",
            "--split",
            "0.6",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["best"]["n_obs"] >= out["best"]["n_sweep"] and "aic_sweep" in out["best"]
    assert sum(out["status_counts"].values()) == out["structures"] == 8
    # The truth (na = 1, nb = 1, nk = 1) sits on the upper na bound of 0:1: a warning says so.
    assert any(e["order"] == "na" and e["bound"] == "upper" for e in out["edges"])
    assert out["validation"]["mode"] == "simulation" and out["validation"]["rms"] > 0
    rc = main(["identify", f, "--y", "rate", "--u", "u_roll", "--ts", "0.004", "--na", "0:1", "--nb", "1:2", "--nk", "1:2"])
    text = capsys.readouterr().out
    assert rc == 0 and "status:" in text and "widen the na grid upward" in text and "AIC (N=" in text


def test_identify_to_a_device_is_refused(tmp_path, capsys):
    f = _tiny_csv(tmp_path)
    rc = main(
        [
            "identify",
            f,
            "--y",
            "rate",
            "--u",
            "u_roll",
            "--ts",
            "0.004",
            "--na",
            "1",
            "--nb",
            "1",
            "--nk",
            "1",
            "--out",
            "/dev/null",
        ]
    )
    assert rc == 2 and "regular files only" in capsys.readouterr().err
    import os
    import stat

    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
