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
