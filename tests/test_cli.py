import json
import subprocess
import sys

import numpy as np
import pytest

import quadid as qi
from quadid.cli import main
from conftest import simulate_arx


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
    rc = main(["identify", str(tmp_path / "est.csv"), "--y", "rate", "--u", "u_roll", "--ts", "0.004", "--na", "1:3",
               "--nb", "1:3", "--nk", "1:3", "--val", str(tmp_path / "val.csv"), "--json", "--out", str(tmp_path / "m.json")])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    sw = qi.arx_sweep(qi.IdData(y[:1400], u[:1400], 0.004), qi.IdData(y[1400:], u[1400:], 0.004), na=range(1, 4), nb=range(1, 4), nk=range(1, 4))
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
    r = subprocess.run([sys.executable, "-m", "quadid", "demo", "--out", str(tmp_path / "d"), "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    # The sweep recovers the thesis structure ARX(10,10,5) from the simulated rig.
    assert (s["best"]["na"], s["best"]["nb"], s["best"]["nk"]) == (10, 10, 5)
    assert s["best"]["stable"]
    assert s["best"]["fit_validation"] > 80.0
    for f in ("model.json", "sweep.json", "estimation.csv", "validation.csv", "summary.json", "summary.txt"):
        assert (tmp_path / "d" / f).exists()
    m = qi.load(tmp_path / "d" / "model.json")
    assert m.na == 10 and m.nk == 5
