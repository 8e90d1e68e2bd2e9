"""The C99 firmware kernels against quadid's own Rust kernels and numpy on the same inputs."""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import quadid as qi
from quadid import firmware

ROOT = Path(__file__).resolve().parents[1]
GCC = shutil.which("gcc") or shutil.which("cc")
pytestmark = pytest.mark.skipif(GCC is None, reason="no C compiler")

GAINS = {"c1_kp": 5.0, "c2_kp": 1.3, "c2_ki": 0.01, "c2_kd": 0.025}
AIRCRAFT = {"kt": 1.075e-5, "ktau": 9.7e-6, "arm": 0.235}


def build(tmp_path, real="double", **kw):
    params = dict(ts=0.004, gains=GAINS, complementary_beta=0.973, aircraft=AIRCRAFT)
    params.update(kw)
    firmware.export_header(tmp_path / "quadid_params.h", **params)
    exe = tmp_path / "harness"
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-DQUADID_REAL={real}"]
    if real == "double":
        flags.append("-DQUADID_F(x)=x")
    subprocess.run(
        [
            GCC,
            *flags,
            "-I",
            str(ROOT / "firmware"),
            "-I",
            str(tmp_path),
            str(ROOT / "tests" / "firmware_harness.c"),
            str(ROOT / "firmware" / "quadid_fc.c"),
            "-lm",
            "-o",
            str(exe),
        ],
        check=True,
        capture_output=True,
    )
    return exe


def run(exe, text):
    r = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    return np.array([[float(x) for x in line.split()] for line in r.stdout.strip().splitlines()])


def test_pid_matches_the_simulator_controller(tmp_path):
    exe = build(tmp_path)
    a, b = qi.sim.thesis_arx10105()
    exc = qi.prbs(8, clock=8, amplitude=20.0)
    ref = np.where(np.arange(exc.size) % 1000 < 500, 10.0, -10.0)
    r = qi.sim.rig(a, b, 0.004, ref, exc, sensor_noise=0.3, seed=3)
    # The rate error C2 saw at each step, reconstructed from the recorded signals.
    e2 = GAINS["c1_kp"] * (r.reference - r.angle) - r.rate_measured
    out = run(exe, f"pid {e2.size}\n" + "\n".join(repr(float(v)) for v in e2))[:, 0]
    np.testing.assert_allclose(out, r.controller, rtol=1e-9, atol=1e-9)


def test_pid_limit_and_derivative_filter_match_numpy(tmp_path):
    exe = build(tmp_path, d_cutoff_hz=20.0, u_limit=2.0)
    e = np.sin(np.arange(400) * 0.05) * 3.0
    out = run(exe, f"pid {e.size}\n" + "\n".join(repr(float(v)) for v in e))[:, 0]
    ts, kp, kid, kdd = 0.004, GAINS["c2_kp"], GAINS["c2_ki"] * 0.004, GAINS["c2_kd"] / 0.004
    alpha = ts / (ts + 1.0 / (2 * np.pi * 20.0))
    integ, prev, ds, ref = 0.0, None, 0.0, []
    for ek in e:
        de = 0.0 if prev is None else ek - prev
        ds += alpha * (de - ds)
        nxt = integ + ek
        u = kp * ek + kid * nxt + kdd * ds
        if abs(u) > 2.0:
            u = np.clip(u, -2.0, 2.0)
            if (ek > 0) != (u > 0):
                integ = nxt
        else:
            integ = nxt
        prev = ek
        ref.append(u)
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12)


def test_complementary_matches_quadid_filters(tmp_path):
    exe = build(tmp_path)
    rng = np.random.default_rng(2)
    n = 500
    gyro = 0.2 * rng.standard_normal((n, 3))
    acc = np.column_stack([0.1 * rng.standard_normal(n), 0.1 * rng.standard_normal(n), 1.0 + 0.05 * rng.standard_normal(n)])
    text = f"comp {n}\n" + "\n".join(" ".join(repr(float(v)) for v in np.r_[g, a]) for g, a in zip(gyro, acc))
    out = run(exe, text)
    ref = qi.filters.complementary(gyro, acc, 0.004, beta=0.973)
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-13)


def test_mixer_inverts_eq_4_9(tmp_path):
    exe = build(tmp_path)
    kt, ktau, l = AIRCRAFT["kt"], AIRCRAFT["ktau"], AIRCRAFT["arm"]
    h = np.sqrt(2) / 2 * l * kt
    M = np.array([[kt, kt, kt, kt], [-h, h, -h, h], [h, -h, -h, h], [ktau, ktau, -ktau, -ktau]])
    w2 = np.array([2.6e5, 2.4e5, 2.5e5, 2.55e5])
    u = M @ w2
    out = run(exe, "mix " + " ".join(repr(float(v)) for v in u))[0]
    np.testing.assert_allclose(out, w2, rtol=1e-10)


def test_affine_calibration_matches_apply(tmp_path):
    m = np.array([[1.01, 0.0, 0.0], [0.02, 0.99, 0.0], [-0.01, 0.03, 1.005]])
    b = np.array([0.01, -0.02, 0.03])
    exe = build(tmp_path, accel=(m, b))
    raw = np.random.default_rng(1).standard_normal((20, 3))
    out = run(exe, "acc 20\n" + "\n".join(" ".join(repr(float(v)) for v in r) for r in raw))
    np.testing.assert_allclose(out, (raw - b) @ m.T, rtol=1e-13, atol=1e-15)


def test_float_build_compiles_and_stays_close(tmp_path):
    exe = build(tmp_path, real="float")
    e = np.linspace(-1, 1, 50)
    out = run(exe, f"pid {e.size}\n" + "\n".join(repr(float(v)) for v in e))[:, 0]
    (tmp_path / "d").mkdir()
    exe_d = build(tmp_path / "d", real="double")
    ref = run(exe_d, f"pid {e.size}\n" + "\n".join(repr(float(v)) for v in e))[:, 0]
    np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-5)


def test_export_bad_input_writes_nothing(tmp_path):
    p = tmp_path / "p.h"
    with pytest.raises(qi.InvalidParameterError):
        firmware.export_header(p, ts=0.004, gains={"c1_kp": 1.0})
    with pytest.raises(qi.InvalidParameterError):
        firmware.export_header(p, ts=0.004, gains={**GAINS, "c2_kp": float("nan")})
    with pytest.raises(qi.InvalidParameterError):
        firmware.export_header(p, ts=0.0)
    with pytest.raises(qi.InvalidParameterError):
        firmware.export_header(p, ts=0.004, complementary_beta=1.5)
    with pytest.raises(qi.InvalidParameterError):
        firmware.export_header(p, ts=0.004, accel=(np.eye(2), np.zeros(2)))
    assert not p.exists() and not list(tmp_path.iterdir())
