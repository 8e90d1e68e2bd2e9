"""Vibration analysis on the real logs in ../shared/data (issue 4, "Real data").

PX4 ULogs (``px4-ulog-*``): quadid's Welch spectra and peaks against scipy on the same
``sensor_combined`` arrays, and PX4's own ``vehicle_imu_status`` vibration metrics recomputed
from the raw samples with :mod:`quadid.px4` (definition in that module's docstring).
Betaflight (``betaflight-bbl-fc-blackbox``): no blackbox decoder exists yet, so the decoded
reference CSV of LOG00037.BFL (first 2000 frames, orangebox 0.5.0) is used.

Measured on these files (fs from the logged time stamps, Welch Hann nperseg 256 for PX4 and
512 for Betaflight, peaks of the spectrum summed over the three axes, min_snr 5):

PX4 (the "rate"/"delta" definitions are explained in quadid.px4):
- test.ulg (FMUv5, PX4 1.12.3, "delta"): recomputed accel metric / logged - 1 = -1.3e-4,
  -5.8e-6, -5.1e-6 at t = 8.2, 10.2, 11.2 s; gyro +1.2e-3, +5.0e-5, +3.3e-5 (the first value
  still carries the unknown initial state after the 5.72 s IMU switch). No accelerometer peak
  above 5x the median (broadband); gyro only the 1.46 Hz manoeuvre.
- sample_log_small.ulg (CubeOrange, PX4 1.11.2, "delta"): accel -1.3e-3 (2.99 s after the
  start of the data), -2.0e-4, -2.7e-5, -4.6e-6; gyro -9.1e-4, -1.4e-4, -1.8e-5, -2.5e-6.
  Accelerometer peaks 12.9 Hz and 46.9 Hz (PSD 2.0e-4 and 1.7e-4 (m/s^2)^2/Hz, snr 11, 9).
- sample_px4_events.ulg (SITL, PX4 1.15, "rate"): 29 statuses, accel |rel| <= 5.1e-4 (first)
  and <= 2.2e-6 from the 4th on; gyro <= 9.1e-4 and <= 1.5e-6. Logged accel metric mean
  0.0401 m/s^2, gyro 0.00787 rad/s.
- sample.ulg (bench, hand-moved): accel peaks 7.61, 12.88, 14.58, 18.29, 29.42 Hz above 5 Hz;
  gyro 11.35, 18.83, 24.19, 29.20 Hz.
- sample_appended_multiple.ulg (bench): 19.33 Hz (accel PSD 5.95e-3 (m/s^2)^2/Hz, amplitude
  0.22 m/s^2) and 22.20 Hz, the same two lines on the gyro (19.37 Hz, 0.091 rad/s; 22.20 Hz).

Betaflight LOG00037 (985.3 Hz measured, 2.03 s of take-off, df = 1.92 Hz), peaks above 10 Hz
of the three gyro axes summed:
- gyroADC (filtered): 25.34 Hz (PSD 0.373 (deg/s)^2/Hz, amplitude 2.80 deg/s), 42.46 Hz
  (0.078, 2.18), 52.24 Hz (0.064, 1.67), 80.97 Hz (0.044, 1.21), 86.32 Hz (0.032, 1.00),
  72.76 Hz (0.015, 0.53).
- debug[0..2] = GYRO_SCALED (unfiltered): 25.35 Hz (0.393, 5.23), 117.50 Hz (0.168, 4.53),
  146.66 Hz (0.155, 3.79), 134.67 Hz (0.115, 1.42), 42.70 Hz (0.090, 1.85), 80.31 Hz (0.086, 1.80).
  RMS above 100 Hz: 2.98 deg/s unfiltered, 0.55 deg/s filtered (the 200/300 Hz gyro low-pass
  and the 125-350 Hz dynamic notch at work).
"""

import csv
import functools
import math

import numpy as np
import pytest
import scipy.signal as ss

import quadid.px4 as px4
import quadid.vibration as v
from conftest import DATA  # noqa: E402
from quadid.errors import DTypeError, InvalidParameterError, LogFormatError, NonFiniteError, ShapeError, TooShortError

PX4_LOGS = {
    "test": "px4-ulog-robologs-fmuv5/test.ulg",
    "small": "px4-ulog-pyulog-samples/sample_log_small.ulg",
    "events": "px4-ulog-pyulog-samples/sample_px4_events.ulg",
    "sample": "px4-ulog-pyulog-samples/sample.ulg",
    "appended": "px4-ulog-pyulog-samples/sample_appended_multiple.ulg",
}
BF_CSV = "betaflight-bbl-fc-blackbox/reference_decode/LOG00037_first2000_frames_orangebox-0.5.0.csv"
RTOL = 1e-10


def _path(rel):
    p = DATA / rel
    if not p.is_file():
        pytest.skip(f"{p} is not present")
    return p


def _ulog_path(key):
    pytest.importorskip("pyulog")
    return _path(PX4_LOGS[key])


@functools.lru_cache(maxsize=None)
def _sensor(key):
    return px4.read_sensor_combined(_ulog_path(key))


@functools.lru_cache(maxsize=None)
def _status(key):
    return px4.read_imu_status(_ulog_path(key))


@functools.lru_cache(maxsize=None)
def _selection(key):
    """(time [s], accel_device_id) of the IMU selections; sensor_combined follows the selected IMU."""
    from pyulog import ULog

    u = ULog(str(_ulog_path(key)), ["sensor_selection"])
    d = u.get_dataset("sensor_selection").data
    return d["timestamp"].astype(float) * 1e-6, d["accel_device_id"].astype(int)


@functools.lru_cache(maxsize=None)
def _betaflight():
    with open(_path(BF_CSV), newline="") as fh:
        rows = csv.reader(fh)
        head = next(rows)
        body = [r for r in rows]
    col = {h: i for i, h in enumerate(head)}

    def c(name):
        return np.array([float(r[col[name]]) for r in body])

    t = c("time") * 1e-6
    return {
        "t": t,
        "loop": c("loopIteration"),
        "gyro": np.vstack([c(f"gyroADC[{i}]") for i in range(3)]),
        "raw": np.vstack([c(f"debug[{i}]") for i in range(3)]),
        # measured frame rate: (N - 1) / span (the header's nominal rate is 1 kHz)
        "fs": (len(t) - 1) / (t[-1] - t[0]),
    }


def rel_err(p, ref):
    ref = np.asarray(ref)
    return float(np.max(np.abs(np.asarray(p) - ref) / (np.abs(ref) + 1e-13 * np.max(np.abs(ref)))))


def reference_peaks(f, p, n, min_snr, fmin=None):
    """Independent peak list from scipy.signal.find_peaks / peak_prominences.

    Same selection rule as documented for quadid.vibration.peaks: local maxima of the spectrum
    whose top lies strictly inside the band f >= fmin (both neighbours in the band) and is at
    least min_snr x the band median, the n most prominent (prominence measured inside the band),
    reported by decreasing value.
    """
    lo = 0 if fmin is None else int(np.searchsorted(f, fmin, side="left"))
    band = p[lo:]
    idx, _ = ss.find_peaks(p, height=min_snr * np.median(band))
    idx = idx[idx >= lo + 1] - lo
    prom = ss.peak_prominences(band, idx)[0]
    keep = np.argsort(-prom, kind="stable")[:n]
    idx, prom = idx[keep], prom[keep]
    order = np.argsort(-band[idx], kind="stable")
    return [(lo + int(i), float(pr)) for i, pr in zip(idx[order], prom[order])]


def check_peaks_against_scipy(f, pxx_q, pxx_s, n=5, min_snr=5.0, fmin=None):
    """quadid's peaks on quadid's spectrum versus scipy's peaks on scipy's spectrum."""
    res = v.peaks(f, pxx_q, n=n, min_snr=min_snr, fmin=fmin, estimate_rotor=False)
    ref = reference_peaks(f, pxx_s, n, min_snr, fmin)
    df = f[1] - f[0]
    total = float(np.sum(pxx_s) * df)
    assert [pk["index"] for pk in res.peaks] == [i for i, _ in ref]
    for pk, (i, prom) in zip(res.peaks, ref):
        assert pk["bin_freq"] == pytest.approx(f[i], rel=1e-14)
        assert pk["value"] == pytest.approx(pxx_s[i], rel=1e-9)
        assert pk["prominence"] == pytest.approx(prom, rel=1e-8, abs=1e-12 * pxx_s.max())
        # parabolic refinement stays within half a bin of the top bin
        assert abs(pk["freq"] - pk["bin_freq"]) <= 0.5 * df + 1e-12
        # the lobe holds at least the top bin and at most the whole spectrum
        assert 2.0 * pxx_s[i] * df * (1 - 1e-9) <= pk["amplitude"] ** 2 <= 2.0 * total * (1 + 1e-9)
        assert pk["snr"] == pytest.approx(
            pxx_s[i] / np.median(pxx_s[0 if fmin is None else np.searchsorted(f, fmin) :]), rel=1e-9
        )
    return res


# ----------------------------------------------------------------------------------------------
# PX4: spectra and peaks


@pytest.mark.data
@pytest.mark.parametrize("key", list(PX4_LOGS))
def test_px4_welch_and_peaks_match_scipy(key):
    """Welch spectra of sensor_combined accel and gyro (3, N) equal scipy's to 1e-10; peaks
    equal scipy.signal.find_peaks' on the summed spectrum, over the whole band and above 5 Hz."""
    sc = _sensor(key)
    fs = sc["fs"]
    for x in (sc["acc"], sc["gyro"]):
        xt = np.ascontiguousarray(x.T)
        before = xt.copy()
        f, p = v.welch(xt, fs, nperseg=256)
        f2, p2 = ss.welch(xt, fs, nperseg=256)
        assert np.array_equal(xt, before)
        assert np.allclose(f, f2, rtol=1e-14, atol=0)
        assert p.shape == p2.shape == (3, 129)
        assert rel_err(p, p2) < RTOL
        for fmin in (None, 5.0):
            check_peaks_against_scipy(f, p.sum(axis=0), p2.sum(axis=0), fmin=fmin)


@pytest.mark.data
def test_px4_same_vibration_lines_on_accel_and_gyro():
    """sample_appended_multiple.ulg: the two dominant lines (19.3 and 22.2 Hz) are found on the
    accelerometer and on the gyro, two independent sensors, within one frequency bin."""
    sc = _sensor("appended")
    fs = sc["fs"]
    found = []
    for x in (sc["acc"], sc["gyro"]):
        f, p = v.welch(x.T, fs, nperseg=256)
        res = v.peaks(f, p.sum(axis=0), n=2, min_snr=5.0, fmin=5.0, estimate_rotor=False)
        found.append(sorted(pk["freq"] for pk in res.peaks))
    df = fs / 256
    assert len(found[0]) == len(found[1]) == 2
    assert np.all(np.abs(np.subtract(*found)) < df)
    assert found[0][0] == pytest.approx(19.35, abs=df) and found[0][1] == pytest.approx(22.2, abs=df)


# ----------------------------------------------------------------------------------------------
# PX4: vehicle_imu_status vibration metrics recomputed from sensor_combined


@pytest.mark.data
@pytest.mark.parametrize("key, definition", [("test", "delta"), ("small", "delta"), ("events", "rate")])
def test_px4_vibration_metric_reproduces_logged(key, definition):
    """PX4's accel/gyro vibration metric (EMA, alpha 0.01, of |v[n] - v[n-1]|; v = delta
    velocity / delta angle up to PX4 1.12, acceleration / angular rate from 1.13; see
    quadid.px4) recomputed from sensor_combined equals the logged vehicle_imu_status values.

    Compared instance: the IMU that sensor_combined carries (the last sensor_selection entry).
    Compared statuses: k >= 600 EMA updates after the start of the data or after the last IMU
    switch. Tolerance 1e-4 + 3 * 0.99^k relative: the recomputation starts from an unknown
    state (the first difference), whose error decays as 0.99^k and is at most about 3 times
    the metric (a single length of a 3-axis difference rarely exceeds 3 times its mean); 1e-4
    covers PX4's float32 arithmetic and the float32 values in the log (the measured residual in
    steady state is ~1e-6). The definition of the other PX4 generation misses by the factor
    1 / dt (~200-250).
    """
    sc = _sensor(key)
    assert sc["definition"] == definition
    t_sel, dev_sel = _selection(key)
    st = [s for s in _status(key) if s["accel_device_id"] == dev_sel[-1]]
    assert len(st) == 1
    st = st[0]
    t = sc["t"]
    t_start = max(t[0], t_sel[-1])
    for field, x, dt in (("accel", sc["acc"], sc["acc_dt"]), ("gyro", sc["gyro"], sc["gyro_dt"])):
        before = x.copy()
        m = px4.vibration_metric(x, dt if definition == "delta" else None)
        assert np.array_equal(x, before)
        est = px4.value_at(t[1:], m, st["t"])
        k = np.searchsorted(t, st["t"], side="right") - np.searchsorted(t, t_start, side="left")
        use = (k >= 600) & (st["t"] <= t[-1] + 0.05)
        assert use.sum() >= 3
        logged = st[f"{field}_vibration_metric"][use]
        rel = np.abs(est[use] / logged - 1.0)
        assert np.all(rel <= 1e-4 + 3.0 * 0.99 ** k[use]), (field, rel)
        # the other definition is off by the integration interval
        other = px4.vibration_metric(x, None if definition == "delta" else dt)
        ratio = px4.value_at(t[1:], other, st["t"])[use] / logged
        mean_dt = float(np.mean(dt))
        expected = 1.0 / mean_dt if definition == "delta" else mean_dt
        assert np.all(np.abs(ratio / expected - 1.0) < 0.25)


@pytest.mark.data
def test_px4_metric_relation_to_quadid_strength():
    """sample_px4_events.ulg (PX4 1.15, rate definition, 31 s at 250 Hz).

    PX4's accel metric is the thesis' ACC_xyz (eq 3.33) of the first difference without mean
    removal, smoothed by an EMA instead of averaged over 5 s: quadid.vibration.strength of
    np.diff(acc) with remove_mean=False equals numpy's mean |a[n] - a[n-1]| per window, and the
    mean of the 4-5 logged metric values inside each window agrees with it within 10% (observed
    within 3.3%; the logged value is the EMA, time constant 0.4 s, sampled once a second, whose
    scatter here is ~5% per sample). The thesis figure on the accelerometer itself (mean removed)
    is 0.149 m/s^2 against 0.040 m/s^2 for PX4's metric: the difference suppresses the
    low-frequency content that dominates this record.
    """
    sc = _sensor("events")
    st = _status("events")[0]
    fs, a, t = sc["fs"], sc["acc"], sc["t"]
    d = np.diff(a, axis=0)
    s = v.strength(d, fs, window=5.0, remove_mean=False)
    L = s.window_len
    assert L == 1250 and s.n_windows == 6
    lengths = np.sqrt(np.sum(d**2, axis=1))
    ref = lengths[: s.n_windows * L].reshape(s.n_windows, L).mean(axis=1)
    assert np.allclose(s.mean, ref, rtol=1e-12, atol=0)
    for w in range(s.n_windows):
        t0, t1 = t[1 + w * L], t[(w + 1) * L]
        inside = (st["t"] >= t0 + 0.5) & (st["t"] <= t1)
        assert inside.sum() >= 4
        assert st["accel_vibration_metric"][inside].mean() == pytest.approx(s.mean[w], rel=0.10)
    thesis = v.strength(a, fs, window=5.0).strength
    assert thesis == pytest.approx(0.1489, rel=0.01) and s.strength == pytest.approx(0.0397, rel=0.01)


@pytest.mark.data
@pytest.mark.parametrize("key", ["events", "sample"])
def test_px4_difference_power_from_spectrum(key):
    """The spectrum predicts the mean square of the difference PX4 filters:
    E|a[n] - a[n-1]|^2 = sum_axes int P(f) 4 sin^2(pi f / fs) df, within 5% of the time-domain
    value on the regularly sampled records of >= 30 s (Welch's estimate of a non-stationary
    record; observed 0.978-1.032)."""
    sc = _sensor(key)
    fs = sc["fs"]
    for x in (sc["acc"], sc["gyro"]):
        f, p = v.welch(x.T, fs, nperseg=256)
        pred = px4.diff_power_from_psd(f, p, fs)
        direct = float(np.mean(np.sum(np.diff(x, axis=0) ** 2, axis=1)))
        assert pred == pytest.approx(direct, rel=0.05)


# ----------------------------------------------------------------------------------------------
# Betaflight (decoded reference CSV)


@pytest.mark.data
def test_betaflight_gyro_spectra_and_peaks():
    """LOG00037.BFL, first 2000 frames decoded by orangebox 0.5.0: gyroADC (filtered) and
    debug[0..2] (GYRO_SCALED, unfiltered) at the measured 985.3 Hz frame rate.

    Welch spectra equal scipy's to 1e-10 and the peaks above 10 Hz equal scipy's find_peaks
    (values in the module docstring). Independent physical checks: no frame was dropped
    (loopIteration advances by the P interval 8 every frame); the 25.3 Hz line, far below
    the 200/300 Hz gyro low-pass and the 125-350 Hz dynamic notch, has the same PSD in both
    signals within 20% (a first-order 200 Hz low-pass passes 98.5% of its power; observed ratio
    0.947); the band 100 Hz-Nyquist, where the filters act, keeps less than 30% of its RMS
    (observed 0.55 / 2.98 deg/s); the band RMS equals numpy's sum over scipy's PSD.
    """
    bf = _betaflight()
    assert np.all(np.diff(bf["loop"]) == 8)
    fs = bf["fs"]
    assert fs == pytest.approx(985.3, abs=0.1)
    out = {}
    for name in ("gyro", "raw"):
        x = bf[name]
        f, p = v.welch(x, fs, nperseg=512)
        f2, p2 = ss.welch(x, fs, nperseg=512)
        assert np.allclose(f, f2, rtol=1e-14, atol=0)
        assert rel_err(p, p2) < RTOL
        res = check_peaks_against_scipy(f, p.sum(axis=0), p2.sum(axis=0), n=6, min_snr=5.0, fmin=10.0)
        hi = v.band_rms(f, p.sum(axis=0), 100.0, fs)
        sel = (f2 >= 100.0) & (f2 < fs)
        assert hi == pytest.approx(math.sqrt(np.sum(p2.sum(axis=0)[sel]) * (f2[1] - f2[0])), rel=1e-10)
        out[name] = (res, hi)
    top_f, top_r = out["gyro"][0].peaks[0], out["raw"][0].peaks[0]
    df = fs / 512
    assert abs(top_f["freq"] - top_r["freq"]) < df
    assert top_f["value"] / top_r["value"] == pytest.approx(1.0, rel=0.2)
    assert out["gyro"][1] < 0.3 * out["raw"][1]
    # the unfiltered gyro shows lines above 100 Hz that the filtered one does not
    assert any(pk["freq"] > 100.0 for pk in out["raw"][0].peaks)
    assert not any(pk["freq"] > 100.0 for pk in out["gyro"][0].peaks)


# ----------------------------------------------------------------------------------------------
# quadid.px4 helpers: analytic checks and bad input (no data needed)


def test_vibration_metric_analytic():
    # a constant step s per sample along x: |v[n] - v[n-1]| = s, EMA from init 0 -> s (1 - 0.99^n)
    n, s = 400, 0.3
    x = np.zeros((n, 3))
    x[:, 0] = s * np.arange(n)
    m = px4.vibration_metric(x, init=0.0)
    assert np.allclose(m, s * (1.0 - 0.99 ** np.arange(1, n)), rtol=1e-12)
    # delta definition: increments x * dt
    m2 = px4.vibration_metric(x, dt=0.005)
    assert np.allclose(m2, s * 0.005, rtol=1e-12)
    # white noise: steady state is E|d| for d ~ N(0, 2 sigma^2 I_3) = 2 sqrt(2) sigma sqrt(2 / pi)
    rng = np.random.default_rng(3)
    sigma = 0.2
    w = sigma * rng.standard_normal((200_000, 3))
    m3 = px4.vibration_metric(w)
    assert np.mean(m3[1000:]) == pytest.approx(2.0 * sigma * math.sqrt(2.0 / math.pi) * math.sqrt(2.0), rel=0.01)
    # the spectrum predicts E|d|^2 = 2 * 3 sigma^2 for white noise
    f, p = v.welch(w.T, 250.0, nperseg=256)
    assert px4.diff_power_from_psd(f, p, 250.0) == pytest.approx(6.0 * sigma**2, rel=0.02)


def test_metric_definition_and_value_at():
    assert px4.metric_definition(0x010C0300) == "delta"
    assert px4.metric_definition(0x010B02FF) == "delta"
    assert px4.metric_definition(0x010D0000) == "rate"
    assert px4.metric_definition(0x010F0000) == "rate"
    assert px4.metric_definition(0x02000000) == "rate"
    for bad in (None, 0, True, "x"):
        with pytest.raises(InvalidParameterError):
            px4.metric_definition(bad)
    vals = px4.value_at([1.0, 2.0, 3.0], [10.0, 20.0, 30.0], [0.5, 1.0, 2.5, 9.0])
    assert np.isnan(vals[0]) and vals[1:].tolist() == [10.0, 20.0, 30.0]


def test_px4_helpers_bad_input(tmp_path):
    x = np.ones((10, 3))
    x0 = x.copy()
    with pytest.raises(TooShortError):
        px4.vibration_metric(np.ones((1, 3)))
    with pytest.raises(ShapeError):
        px4.vibration_metric(np.ones(10))
    with pytest.raises(ShapeError):
        px4.vibration_metric(x, dt=np.ones(4))
    with pytest.raises(InvalidParameterError):
        px4.vibration_metric(x, dt=np.zeros(10))
    with pytest.raises(InvalidParameterError):
        px4.vibration_metric(x, alpha=1.5)
    with pytest.raises(InvalidParameterError):
        px4.vibration_metric(x, alpha=0.0)
    bad = x.copy()
    bad[3, 1] = np.nan
    with pytest.raises(NonFiniteError):
        px4.vibration_metric(bad)
    with pytest.raises(DTypeError):
        px4.vibration_metric(x.astype(bool))
    assert np.array_equal(x, x0)
    with pytest.raises(ShapeError):
        px4.diff_power_from_psd(np.arange(5.0), np.ones(4), 10.0)
    with pytest.raises(InvalidParameterError):
        px4.diff_power_from_psd(np.arange(5.0), np.ones(5), -1.0)
    with pytest.raises(ShapeError):
        px4.value_at([1.0, 2.0], [1.0], [1.0])
    pytest.importorskip("pyulog")
    junk = tmp_path / "junk.ulg"
    junk.write_bytes(b"not a ulog file at all")
    with pytest.raises(LogFormatError):
        px4.read_sensor_combined(junk)
    with pytest.raises(LogFormatError):
        px4.read_imu_status(tmp_path / "missing.ulg")
