"""quadid.vibration against scipy references, analytic values and generated fixtures."""

import json
import math
import warnings

import numpy as np
import pytest
import scipy.signal as ss
import scipy.stats as st

import quadid.vibration as v
from quadid.errors import QuadidWarning

RTOL = 1e-10


def rel_err(p, ref):
    # relative error, with an absolute floor of 1e-13 of the spectrum's maximum for bins that are
    # rounding noise (the DC bin after mean removal)
    ref = np.asarray(ref)
    return float(np.max(np.abs(np.asarray(p) - ref) / (np.abs(ref) + 1e-13 * np.max(np.abs(ref)))))


@pytest.fixture(scope="module")
def noisy():
    rng = np.random.default_rng(42)
    n = 6007  # prime length
    t = np.arange(n) / 500.0
    return rng.standard_normal((3, n)) + np.sin(2 * np.pi * 37.0 * t) + 0.01 * t


@pytest.mark.parametrize("window", ["hann", "hamming", "blackman", "boxcar"])
@pytest.mark.parametrize("detrend", ["constant", "linear", False])
@pytest.mark.parametrize("scaling", ["density", "spectrum"])
def test_welch_matches_scipy(noisy, window, detrend, scaling):
    for nperseg, noverlap, nfft in [(256, None, None), (257, 100, None), (131, None, 263), (1009, 0, None)]:
        f, p = v.welch(
            noisy, 500.0, window=window, nperseg=nperseg, noverlap=noverlap, nfft=nfft, detrend=detrend, scaling=scaling
        )
        f2, p2 = ss.welch(
            noisy, 500.0, window=window, nperseg=nperseg, noverlap=noverlap, nfft=nfft, detrend=detrend, scaling=scaling
        )
        assert np.allclose(f, f2, rtol=1e-14, atol=0)
        assert p.shape == p2.shape
        assert rel_err(p, p2) < RTOL


def test_welch_defaults_median_axis_and_other_windows(noisy):
    f, p = v.welch(noisy[0])
    f2, p2 = ss.welch(noisy[0])
    assert rel_err(p, p2) < RTOL
    f, p = v.welch(noisy, 500.0, nperseg=400, average="median")
    f2, p2 = ss.welch(noisy, 500.0, nperseg=400, average="median")
    assert rel_err(p, p2) < RTOL
    f, p = v.welch(noisy.T, 500.0, nperseg=300, axis=0)
    f2, p2 = ss.welch(noisy.T, 500.0, nperseg=300, axis=0)
    assert p.shape == p2.shape == (151, 3) and rel_err(p, p2) < RTOL
    x3 = noisy.reshape(3, 1, -1)
    f, p = v.welch(x3, 500.0, nperseg=128)
    f2, p2 = ss.welch(x3, 500.0, nperseg=128)
    assert p.shape == p2.shape and rel_err(p, p2) < RTOL
    for w in [("tukey", 0.3), "flattop", np.hanning(200)]:
        f, p = v.welch(noisy[1], 500.0, window=w, nperseg=200)
        f2, p2 = ss.welch(noisy[1], 500.0, window=w, nperseg=200)
        assert rel_err(p, p2) < RTOL


def test_nperseg_longer_than_signal_warns_and_uses_n(noisy):
    x = noisy[0, :97]
    with pytest.warns(QuadidWarning, match="nperseg"):
        f, p = v.welch(x, 10.0, nperseg=256)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f2, p2 = ss.welch(x, 10.0, nperseg=256)
    assert len(f) == 97 // 2 + 1 and rel_err(p, p2) < RTOL


@pytest.mark.parametrize("nfft", [None, 3000, 6007, 9000])
def test_periodogram_matches_scipy(noisy, nfft):
    for window in ["boxcar", "hann"]:
        f, p = v.periodogram(noisy, 500.0, window=window, nfft=nfft)
        f2, p2 = ss.periodogram(noisy, 500.0, window=window, nfft=nfft)
        assert rel_err(p, p2) < RTOL


def test_spectrogram_matches_scipy(noisy):
    f, t, s = v.spectrogram(noisy, 500.0)
    f2, t2, s2 = ss.spectrogram(noisy, 500.0)
    assert s.shape == s2.shape and np.allclose(t, t2, rtol=0, atol=1e-12)
    assert rel_err(s, s2) < RTOL
    f, t, s = v.spectrogram(noisy.T, 500.0, window="hamming", nperseg=300, noverlap=50, axis=0, mode="magnitude")
    f2, t2, s2 = ss.spectrogram(noisy.T, 500.0, window="hamming", nperseg=300, noverlap=50, axis=0, mode="magnitude")
    assert s.shape == s2.shape and rel_err(s, s2) < RTOL


def test_binned_spectrogram_against_welch_per_bin():
    # throttle steps 0.2 / 0.8; the tone follows the throttle (50 Hz then 120 Hz)
    fs, n = 1000.0, 8192
    thr = np.where(np.arange(n) < n // 2, 0.2, 0.8)
    t = np.arange(n) / fs
    x = np.where(thr < 0.5, np.sin(2 * np.pi * 50 * t), np.sin(2 * np.pi * 120 * t))
    x = x + 0.01 * np.random.default_rng(9).standard_normal(n)
    b = v.binned_spectrogram(x, thr, fs, bins=[0.0, 0.5, 1.0], nperseg=256, noverlap=0, by_name="throttle")
    assert b.counts.tolist() == [16, 16]
    # each bin holds exactly the segments of one half: equals Welch on that half
    f1, p1 = ss.welch(x[: n // 2], fs, nperseg=256, noverlap=0)
    f2, p2 = ss.welch(x[n // 2 :], fs, nperseg=256, noverlap=0)
    assert rel_err(b.pxx[0], p1) < RTOL and rel_err(b.pxx[1], p2) < RTOL
    assert b.freqs[np.argmax(b.pxx[1])] == pytest.approx(120.0, abs=fs / 256)
    assert json.loads(json.dumps(b.to_dict()))["kind"] == "vibration.binned_spectrogram"
    assert "throttle" in b.summary()


def test_amplitude_spectrum_reads_tone_amplitude():
    fs, n = 1000.0, 4000
    t = np.arange(n) / fs
    x = 0.7 * np.sin(2 * np.pi * 125.0 * t) + 0.2
    f, a = v.amplitude_spectrum(x, fs)
    k = int(np.argmin(np.abs(f - 125.0)))
    assert a[k] == pytest.approx(0.7, rel=1e-9)
    # reference: numpy rfft with the stated scaling
    w = ss.get_window("hann", n)
    ref = 2 * np.abs(np.fft.rfft((x - x.mean()) * w)) / w.sum()
    ref[0] /= 2
    assert np.allclose(a, ref, rtol=1e-9, atol=1e-12)


def imbalance(fs, seconds, amp, f_rot, harmonics=(0.3, 0.1), noise=0.02, seed=0):
    """(N, 3) accelerometer record [g]: rotating 1x imbalance amp at f_rot in x/y, harmonics in z,
    1 g gravity on z and white noise."""
    rng = np.random.default_rng(seed)
    n = int(round(fs * seconds))
    t = np.arange(n) / fs
    ax = amp * np.cos(2 * np.pi * f_rot * t)
    ay = amp * np.sin(2 * np.pi * f_rot * t)
    az = np.ones(n) + sum(h * amp * np.sin(2 * np.pi * (k + 2) * f_rot * t) for k, h in enumerate(harmonics))
    return np.column_stack([ax, ay, az]) + noise * rng.standard_normal((n, 3))


def numpy_strength(acc, fs, window, remove_mean=True):
    l = int(round(window * fs))
    nw = acc.shape[0] // l
    a = acc[: nw * l].reshape(nw, l, acc.shape[1])
    if remove_mean:
        a = a - a.mean(axis=1, keepdims=True)
    m = np.sqrt((a**2).sum(axis=2))
    return {
        "mean": m.mean(axis=1),
        "rms": np.sqrt((m**2).mean(axis=1)),
        "std": m.std(axis=1),
        "peak": m.max(axis=1),
        "p2p": m.max(axis=1) - m.min(axis=1),
        "crest": m.max(axis=1) / np.sqrt((m**2).mean(axis=1)),
        "kurtosis": st.kurtosis(m, axis=1, fisher=False),
    }


def test_strength_matches_numpy_reference():
    acc = imbalance(500.0, 23.3, 0.4, 80.0, noise=0.1, seed=3)
    s = v.strength(acc, 500.0)
    ref = numpy_strength(acc, 500.0, 5.0)
    assert s.n_windows == 4 and s.window_len == 2500 and s.n_unused == acc.shape[0] - 4 * 2500
    for k, r in ref.items():
        assert np.allclose(getattr(s, k), r, rtol=1e-10, atol=0), k
    s2 = v.strength([acc[:, 0], acc[:, 1], acc[:, 2]], 500.0, window=2.0, remove_mean=False)
    ref2 = numpy_strength(acc, 500.0, 2.0, remove_mean=False)
    assert np.allclose(s2.mean, ref2["mean"], rtol=1e-12)
    d = json.loads(json.dumps(s.to_dict()))
    assert d["schema"] == "quadid/1" and d["kind"] == "vibration.strength"
    assert "eq 3.33" in s.summary()


def test_strength_of_rotating_imbalance_is_its_amplitude():
    # ACC_xyz of (A cos, A sin, const) after mean removal is exactly A
    acc = imbalance(1000.0, 10.0, 0.5, 50.0, harmonics=(), noise=0.0)
    s = v.strength(acc, 1000.0)
    assert np.allclose(s.mean, 0.5, rtol=1e-9) and np.allclose(s.crest, 1.0, rtol=1e-9)
    assert np.allclose(v.magnitude(acc - acc.mean(axis=0)), 0.5, rtol=1e-6)


def test_peaks_harmonics_and_band_rms_against_truth():
    fs, f_rot, amp = 1000.0, 62.5, 0.4
    acc = imbalance(fs, 30.0, amp, f_rot, harmonics=(0.5, 0.25), noise=0.01, seed=1)
    f, p = v.welch(acc[:, 2], fs, nperseg=1024)
    r = v.peaks(f, p, n=5)
    # z holds 2x (0.2) and 3x (0.1) of the rotor: the two largest peaks, amplitudes recovered
    assert r.peaks[0]["freq"] == pytest.approx(2 * f_rot, abs=fs / 1024)
    assert r.peaks[0]["amplitude"] == pytest.approx(0.5 * amp, rel=0.02)
    assert r.peaks[1]["freq"] == pytest.approx(3 * f_rot, abs=fs / 1024)
    assert r.peaks[1]["amplitude"] == pytest.approx(0.25 * amp, rel=0.02)
    # rotor from rpm; 2x harmonic amplitude
    r2 = v.peaks(f, p, rpm=60 * f_rot, n_harmonics=3)
    assert r2.rotor_hz == pytest.approx(f_rot) and r2.rotor_source == "rpm"
    assert [h["order"] for h in r2.harmonics] == [1, 2, 3]
    assert r2.harmonics[1]["amplitude"] == pytest.approx(0.2, rel=0.02)
    # x axis: 1x only plus the estimated rotor frequency from a spectrum with 1x, 2x, 3x
    fx, px = v.welch(acc[:, 0] + acc[:, 2], fs, nperseg=1024)
    r3 = v.peaks(fx, px, n_harmonics=4)
    assert r3.rotor_source == "estimated" and r3.rotor_hz == pytest.approx(f_rot, abs=fs / 1024)
    # band RMS of a tone: amplitude / sqrt 2; whole band equals the variance of the signal (Parseval)
    r4 = v.peaks(fx, px, bands=[(55, 70), (0, 500.1)])
    assert r4.bands[0]["rms"] == pytest.approx(amp / math.sqrt(2), rel=0.02)
    fb, pb = v.periodogram(acc[:, 0], fs)
    assert v.band_rms(fb, pb, 0, 1e9) == pytest.approx(acc[:, 0].std(), rel=1e-10)
    assert r.to_dict()["kind"] == "vibration.peaks" and "Hz" in r2.summary()


def test_filters_match_scipy():
    fs = 1000.0
    rng = np.random.default_rng(5)
    x = rng.standard_normal((2, 5000))
    b, a = v.notch_coeffs(80.0, 12.0, fs)
    b2, a2 = ss.iirnotch(80.0, 12.0, fs)
    assert np.allclose(b, b2, rtol=1e-13) and np.allclose(a, a2, rtol=1e-13)
    assert np.allclose(v.notch(x, 80.0, 12.0, fs), ss.lfilter(b2, a2, x), rtol=1e-9, atol=1e-12)
    b, a = v.lowpass_coeffs(45.0, 250.0)
    b2, a2 = ss.butter(2, 45.0, fs=250.0)
    assert np.allclose(b, b2, rtol=1e-12) and np.allclose(a, a2, rtol=1e-12)
    y = v.lowpass(x.T, 45.0, 250.0, axis=0)
    assert np.allclose(y, ss.lfilter(b2, a2, x.T, axis=0), rtol=1e-9, atol=1e-12)


def test_filter_advice_and_thesis_rule():
    r = v.cutoff_rule(45.0, 7.0, 250.0)  # THESIS: gyro 45 Hz, f_max 7 Hz, 250 Hz sampling
    assert r["ok"] and r["min_cutoff_hz"] == pytest.approx(35.0) and r["sampling_ratio"] > 25
    assert not v.cutoff_rule(5.0, 7.0, 250.0)["above_bandwidth"]
    fs, f_rot = 1000.0, 150.0
    acc = imbalance(fs, 20.0, 0.3, f_rot, harmonics=(0.6,), noise=0.01, seed=2)
    f, p = v.welch(acc[:, 0] + acc[:, 2], fs, nperseg=1024)
    adv = v.filter_advice(f, p, fs=fs, bandwidth=7.0)
    # lowest peak 150 Hz -> low-pass at 75 Hz (> 35 Hz rule), every peak >= 2x cut-off: no notch
    assert adv.lowpass_hz == pytest.approx(f_rot / 2, abs=1.0) and adv.notches == []
    assert adv.rule["ok"]
    # bandwidth 20 Hz pushes the cut-off to 100 Hz: the 150 Hz peak needs a notch
    adv2 = v.filter_advice(f, p, fs=fs, bandwidth=20.0)
    assert adv2.lowpass_hz == pytest.approx(100.0)
    assert adv2.notches and adv2.notches[0]["centre_hz"] == pytest.approx(f_rot, abs=1.0)
    # applying the advice removes the 150 Hz line
    y = adv2.apply(acc[:, 0], axis=-1)
    fy, py = v.welch(y[2000:], fs, nperseg=1024)
    k = int(np.argmin(np.abs(fy - f_rot)))
    assert py[k] < 1e-3 * p[k]
    assert adv2.to_dict()["kind"] == "vibration.filter_advice" and "notch" in adv2.summary()


def test_clipping_detection():
    t = np.arange(4000) / 1000.0
    clean = np.column_stack([np.sin(2 * np.pi * 7 * t), np.cos(2 * np.pi * 3 * t), 0.1 * t])
    r = v.detect_clipping(clean)
    assert not r.clipped
    sat = clean.copy()
    sat[:, 0] = np.clip(3 * sat[:, 0], -2.0, 2.0)
    r2 = v.detect_clipping(sat)
    assert r2.channels[0]["clipped"] and not r2.channels[1]["clipped"]
    assert r2.channels[0]["n_clipped"] == int(np.sum(np.abs(sat[:, 0]) >= 2.0))
    r3 = v.detect_clipping(sat, limit=2.0)
    assert r3.channels[0]["n_clipped"] == int(np.sum(np.abs(sat[:, 0]) >= 2.0 * (1 - 1e-9)))
    assert "CLIPPED" in r2.summary()


THESIS_TABLE = {"M1": (1.09, 0.56), "M2": (0.52, 0.42), "M3": (0.48, 0.38), "M4": (0.41, 0.39)}


def test_balance_report_reproduces_thesis_table_5_9():
    # imbalance amplitude chosen so ACC_xyz equals the thesis values (noise-free rotating 1x)
    fs = 500.0
    runs = []
    for i, (m, (before, after)) in enumerate(THESIS_TABLE.items()):
        runs.append((m, "before", imbalance(fs, 10.0, before, 40.0 + 5 * i, harmonics=(), noise=0.0)))
        runs.append((m, "after", imbalance(fs, 10.0, after, 40.0 + 5 * i, harmonics=(), noise=0.0)))
    rep = v.balance_report(runs, fs)
    assert rep.motors == list(THESIS_TABLE)
    for m, (b, a) in THESIS_TABLE.items():
        assert rep.value(m, "before") == pytest.approx(b, rel=1e-6)
        assert rep.value(m, "after") == pytest.approx(a, rel=1e-6)
    # thesis totals: 0.62 and 0.43 (means over the motors, rounded in the thesis)
    assert rep.table[0]["total"] == pytest.approx(0.625, abs=1e-6)
    assert rep.table[1]["total"] == pytest.approx(0.4375, abs=1e-6)
    m1 = rep.peak_changes["M1"]
    assert m1 and m1[0]["change_db"] == pytest.approx(20 * math.log10(0.56 / 1.09), abs=0.3)
    text = rep.summary()
    assert "M1" in text and "1.090" in text and "0.560" in text
    d = json.loads(json.dumps(rep.to_dict()))
    assert d["kind"] == "vibration.balance_report" and d["change_percent"]["M1"] == pytest.approx(
        100 * (0.56 - 1.09) / 1.09, rel=1e-5
    )
    # the other accepted layout
    rep2 = v.balance_report({m: {c: a for mm, c, a in runs if mm == m} for m in THESIS_TABLE}, fs)
    assert rep2.table == rep.table


def test_cli_table_json_and_balance(tmp_path, capsys):
    fs = 250.0
    acc = imbalance(fs, 12.0, 0.3, 40.0, noise=0.01)
    t = np.arange(acc.shape[0]) / fs
    p = tmp_path / "run.csv"
    np.savetxt(p, np.column_stack([t, acc]), delimiter=",", header="time,ax,ay,az", comments="")
    assert v.cli_main([str(p)]) == 0
    out = capsys.readouterr().out
    assert "vibration strength" in out and "low-pass" in out
    assert v.cli_main([str(p), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["files"][0]["fs"] == pytest.approx(fs) and d["files"][0]["strength"]["strength"] == pytest.approx(0.3, rel=0.05)
    q = tmp_path / "after.csv"
    np.savetxt(
        q, np.column_stack([t, imbalance(fs, 12.0, 0.1, 40.0, noise=0.01)]), delimiter=",", header="time,ax,ay,az", comments=""
    )
    assert v.cli_main([f"M1:before={p}", f"M1:after={q}"]) == 0
    assert "M1" in capsys.readouterr().out
    assert v.cli_main([f"M1:before={p}", f"M2:after={q}"]) == 2
    assert "ShapeError" in capsys.readouterr().err
