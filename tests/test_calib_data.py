"""Calibration on the third-party recordings in ../shared/data, against their published results.

Model differences (why the comparisons are on invariants, not on every parameter):
- Tedaldi (MPU-6050 repository): ``a = T K (raw + b)`` with an upper-triangular ``T`` and the
  opposite sign of the bias; quadid uses ``T S (raw - b)`` with a lower-triangular ``T`` (THESIS
  eq 3.1). Both families describe every symmetric ``A^T A`` with 9 numbers, so the bias (sign
  flipped) and the scale factors compare directly when the misalignments are negligible (the
  reference ones are ~1e-5); with only 10 poses the 9-parameter fit is poorly conditioned, so
  the parameter check uses the 6-parameter model and the norm check uses both.
- Ferraris (imucal): ``R^-1 K^-1 (raw - b)`` fitted from labelled poses (12 accelerometer
  numbers from 6 poses); quadid fits the 6-parameter norm model to the same 6 pose means, so
  offsets and the diagonal of ``R^-1 K^-1`` compare, the off-diagonal misalignment does not.
  imucal's gyro also removes a g-sensitivity ``K_ga a`` that quadid does not model.
- Dorveaux (QMC5883L repository): ``m = A raw + B`` with a general ``A``; quadid's symmetric
  ``M`` equals the symmetric polar factor of ``A``, so only the norm residual is comparable.
"""

import json

import numpy as np
import pytest

import quadid.calib as qc
from conftest import DATA  # noqa: E402
from quadid.errors import IllConditionedWarning

pytestmark = pytest.mark.data


def need(folder):
    p = DATA / folder
    if not p.is_dir():
        pytest.skip(f"{p} not present")
    return p


def test_tedaldi_mpu6050_accelerometer():
    d = need("imu-mpu6050-tedaldi-calib")
    x = np.loadtxt(d / "example_data_calibration.csv", delimiter=",", skiprows=5)
    acc = x[:, :3]
    ref = np.loadtxt(d / "reference_results" / "params_acc.csv")
    b_ref, k_ref = -ref[6:], ref[3:6]  # their bias is added, ours subtracted
    # The recording starts with 36.5 s at rest (its metadata): Tedaldi's threshold protocol.
    si = qc.static_intervals(acc, 100.0, init_time=36.5)
    ref_iv = np.loadtxt(d / "reference_results" / "static_intervals.csv", delimiter=",")
    assert len(si) == ref_iv.shape[1] == 10
    # Intervals are the same poses: each reference interval lies in or next to one of ours
    # (ours start after the window's half-length, the reference's first one skips 150 samples).
    for s0, s1 in ref_iv.T:
        assert np.any((si.start <= s0 + 200) & (si.stop >= s1 - 200))
    # Raw counts at the datasheet 16384 LSB/g; reference norm 9.81 m/s^2 in g; 10 poses warn.
    kw = dict(unit="counts", lsb_per_g=16384.0, g=9.81 / qc.STANDARD_GRAVITY)
    with pytest.warns(IllConditionedWarning):
        r9 = qc.accelerometer(si, **kw)
    with pytest.warns(IllConditionedWarning):
        r6 = qc.accelerometer(si, model="6", **kw)
    # The thesis criterion: RMSE of |a| - g drops at least tenfold. "Before" is the datasheet
    # conversion (16384 LSB/g, +-2 g range), in g units like the thesis' 0.0155 -> 0.0004 g.
    before = np.sqrt(np.mean((np.linalg.norm(si.mean, axis=1) / 16384.0 - 1.0) ** 2))
    np.testing.assert_allclose(r9.rmse_before, np.sqrt(np.mean((np.linalg.norm(si.mean, axis=1) / 16384.0 - kw["g"]) ** 2)))
    assert r9.rmse_after_g < before / 10 and r6.rmse_after_g < before / 10
    assert r9.rmse_after_g < 4.26e-4  # at least as good as the thesis' 0.000426 g
    # Parameters against the repository's, within 3 std of our fit plus 2 LSB for the
    # difference in interval selection; scale factors within 0.2 % (their g is not stated:
    # their calibrated pose norms average 9.805 m/s^2, ours are 9.81 by construction).
    std = np.array([r6.std[n] for n in ("bx", "by", "bz")])
    assert np.all(np.abs(r6.offset - b_ref) < 3 * std + 2.0), (r6.offset, b_ref, std)
    np.testing.assert_allclose(r6.scale * qc.STANDARD_GRAVITY, k_ref, rtol=2e-3)
    # Calibrated pose norms of the reference parameters agree with ours within 0.2 % (their own
    # spread on these means is 0.3 %), and ours are tighter about their own mean.
    T = np.array([[1, -ref[0], ref[1]], [0, 1, -ref[2]], [0, 0, 1]])
    ref_norms = np.linalg.norm((si.mean - b_ref) @ (T @ np.diag(k_ref)).T, axis=1)
    ours = np.linalg.norm(r6.apply(si.mean), axis=1) * qc.STANDARD_GRAVITY
    np.testing.assert_allclose(ours, ref_norms, rtol=2e-3)
    assert np.std(ours) < np.std(ref_norms)


def test_ferraris_imucal_accelerometer_and_gyro():
    d = need("imu-ferraris-imucal")
    x = np.loadtxt(d / "example_ferraris_session.csv", delimiter=",", skiprows=1)
    gy, acc = x[:, 1:4], x[:, 4:7]
    fs = 102.4
    sec = json.loads((d / "example_ferraris_session_list.json").read_text())
    ref = json.loads((d / "reference_cal_example_ferraris_session_imucal-2.6.0.json").read_text())
    poses = ["x_p", "x_a", "y_p", "y_a", "z_p", "z_a"]
    means = np.array([acc[sec[p]["start"] : sec[p]["end"]].mean(axis=0) for p in poses])
    with pytest.warns(IllConditionedWarning):  # six poses, fewer than 14
        r = qc.accelerometer(means, g=9.81, model="6", unit="m/s^2")
    m_ref = np.linalg.inv(np.array(ref["R_a"])) @ np.linalg.inv(np.array(ref["K_a"]))
    # Offsets within 1e-3 m/s^2 (0.01 % of g), scales within 2e-4 of the diagonal of R^-1 K^-1.
    np.testing.assert_allclose(r.offset, ref["b_a"], atol=1e-3)
    np.testing.assert_allclose(r.scale, np.diag(m_ref), atol=2e-4)
    # Calibrated norms of the poses agree within 0.02 %.
    ref_norm = np.linalg.norm((means - ref["b_a"]) @ m_ref.T, axis=1)
    np.testing.assert_allclose(np.linalg.norm(r.apply(means), axis=1), ref_norm, rtol=2e-4)
    # Gyro: bias from the six static poses, K from the three 360 deg rotations (deg/s -> deg).
    static = np.vstack([gy[sec[p]["start"] : sec[p]["end"]] for p in poses])
    rots = [gy[sec[k]["start"] : sec[k]["end"]] for k in ("x_rot", "y_rot", "z_rot")]
    sign = [np.sign(rr[:, i].sum()) for i, rr in enumerate(rots)]
    g = qc.gyro(rots, np.diag([360.0 * s for s in sign]), fs, static=static)
    k_ref = np.linalg.inv(np.array(ref["R_g"])) @ np.linalg.inv(np.array(ref["K_g"]))
    np.testing.assert_allclose(g.bias, ref["b_g"], atol=1e-9)
    np.testing.assert_allclose(g.matrix, k_ref, atol=1e-4)
    # Calibrated samples of the reference file: differences are imucal's g-sensitivity term
    # (|K_ga a| ~ 0.005 deg/s), well below the gyro noise.
    cal50 = np.loadtxt(d / "reference_calibrated_first50_example_ferraris_session.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(g.apply(gy[:50]), cal50[:, 1:4], atol=0.01)
    # Detector on the raw stream: every labelled pose is inside one detected interval.
    si = qc.static_intervals(acc, fs, gyro=gy)
    for p in poses:
        s0, s1 = sec[p]["start"], sec[p]["end"]
        assert np.any((si.start <= s0 + 0.5 * fs) & (si.stop >= s1 - 0.5 * fs)), p


def test_dorveaux_qmc5883l_magnetometer():
    d = need("mag-qmc5883l-dorveaux-calib")
    p = np.loadtxt(d / "reference_results" / "parameters_mag.csv")
    published = {
        "file": (p[:9].reshape(3, 3), p[9:]),
        "readme": (
            np.array(
                [
                    [9.23963302e-04, -2.28276038e-05, -1.26491570e-05],
                    [-3.26463689e-05, 1.39419601e-03, -8.31640876e-05],
                    [9.24662679e-07, 5.04342440e-05, 6.25530654e-04],
                ]
            ),
            np.array([-5.6742573, 0.1399525, -2.19375634]),
        ),
    }
    for name in ("filtered_raw_data.csv", "noisy_raw_data.csv"):
        x = np.loadtxt(d / name, delimiter=",", skiprows=3)
        r = qc.magnetometer(x, field_norm=1.0)
        ours = np.sqrt(np.mean((np.linalg.norm(r.apply(x), axis=1) - 1.0) ** 2))
        np.testing.assert_allclose(ours, r.residual_rms, rtol=1e-9)
        assert r.coverage > 0.9
        for key, (A, B) in published.items():
            theirs = np.sqrt(np.mean((np.linalg.norm(x @ A.T + B, axis=1) - 1.0) ** 2))
            # LM minimises exactly this residual over a family containing theirs.
            assert ours <= theirs * (1 + 1e-6), (name, key, ours, theirs)
        # SOURCE.md: hard-iron offset about (6200, 240, 3500) counts.
        np.testing.assert_allclose(r.offset, [6200, 240, 3500], rtol=0, atol=80)


def test_tedaldi_upper_triangular_conversion_on_the_real_file():
    d = need("imu-mpu6050-tedaldi-calib")
    x = np.loadtxt(d / "example_data_calibration.csv", delimiter=",", skiprows=5)
    acc = x[:, :3]
    si = qc.static_intervals(acc, 100.0, init_time=36.5)
    with pytest.warns(IllConditionedWarning):
        r = qc.accelerometer(si, unit="counts", lsb_per_g=16384.0, g=9.81 / qc.STANDARD_GRAVITY)
    u = r.to_upper_triangular()
    assert np.allclose(np.tril(u["T"], -1), 0) and np.allclose(np.diag(u["T"]), 1)
    # Every raw sample of the recording maps to the same calibrated vector up to Q.
    a_u = (acc + u["bias"]) @ u["matrix"].T
    np.testing.assert_allclose(a_u, r.apply(acc) @ u["rotation"], rtol=0, atol=1e-12)
    # Against the repository's own upper-triangular parameters (m/s^2 per LSB, added bias):
    # scale factors within 0.5 %, biases within 3 standard deviations of our 9-parameter fit
    # plus 10 LSB (0.6 mg: the two tools pick different samples of the 10 poses and their g is
    # not stated).
    ref = np.loadtxt(d / "reference_results" / "params_acc.csv")
    np.testing.assert_allclose(u["scale"] * qc.STANDARD_GRAVITY, ref[3:6], rtol=5e-3)
    std = np.array([r.std[n] for n in ("bx", "by", "bz")])
    assert np.all(np.abs(u["bias"] - ref[6:]) < 3 * std + 10.0), (u["bias"], ref[6:], std)
    # Misalignments: to first order a_yz = -txy, a_zy = txz, a_zx = -tyz, whose standard
    # deviations our fit reports; 10 poses leave txy poorly determined (about 0.025 rad), so
    # the check is within 4 of them.
    sd = np.array([r.std[n] for n in ("txy", "txz", "tyz")])
    assert np.all(np.abs(u["misalignment"] - ref[:3]) < 4 * sd), (u["misalignment"], ref[:3], sd)
