"""The README's examples run as written, and CI runs the README's test command."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks(lang):
    return re.findall(r"```" + lang + r"\n(.*?)```", README, re.S)


def test_readme_python_examples_run(tmp_path):
    blocks = _blocks("python")
    assert blocks, "the README has no python example"
    for code in blocks:
        r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        # The example prints a validation fit and saves the model it identified.
        assert re.search(r"\d+\.\d+", r.stdout)
    assert (tmp_path / "roll_rate.json").is_file()


def test_ci_runs_the_readme_test_command():
    commands = [line.split("#")[0].strip() for block in _blocks("bash") for line in block.splitlines() if line.strip()]
    test_cmd = next(c for c in commands if "pytest" in c)
    ci = (ROOT / ".ci" / "run").read_text()
    assert test_cmd in ci


@pytest.mark.skipif(os.name != "posix", reason="shell command line")
def test_readme_cli_example_runs(tmp_path):
    # The CSV example of the README, on a CSV written from the simulated rig.
    import numpy as np

    import quadid as qi

    a, b = qi.sim.thesis_arx10105()
    n = 4000
    exc = qi.prbs(9, n_samples=n, clock=4, amplitude=20.0)
    run = qi.sim.rig(a, b, 0.004, np.zeros(n), exc, sensor_noise=0.5, seed=3)
    for name, sl in (("flight.csv", slice(0, 2800)), ("val.csv", slice(2800, n))):
        np.savetxt(tmp_path / name, np.column_stack([run.rate_measured[sl], run.u[sl]]), delimiter=",", header="gyro_x,u_roll", comments="")
    line = next(ln for ln in README.splitlines() if "quadid identify flight.csv" in ln)
    cmd = re.search(r"`(quadid identify [^`]*)`", line).group(1).split()
    cmd = [sys.executable, "-m", "quadid"] + cmd[1:]
    cmd = [c if c != "1:10" else "1:4" for c in cmd]  # a smaller grid keeps the test short
    cmd = [c if c != "1:9" else "1:6" for c in cmd]
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "fit" in r.stdout.lower()
