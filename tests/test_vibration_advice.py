"""Vibration advice that respects the control band, the vibration band and the size limits.

Conventions under test (quadid.vibration docstring): peaks, rotor lines and the lines behind
filter advice are sought at or above ``fmin`` = 20 Hz unless lowered; every line a function
reports lies in its ``[fmin, fmax]``; an advised cut-off is at least 5 f_max (THESIS eq 5.2)
with f_max = 7 Hz by default (floor 35 Hz), and the check the advice prints is one it passes.
"""

import csv
import functools
import math

import numpy as np
import pytest
import scipy.signal as ss

import quadid as qi
import quadid.vibration as v
from quadid.errors import DataError, InvalidParameterError, ResourceLimitError

BF_CSV = "betaflight-bbl-fc-blackbox/reference_decode/LOG00037_first2000_frames_orangebox-0.5.0.csv"
PX4_LOGS = [
    "px4-ulog-robologs-fmuv5/test.ulg",
    "px4-ulog-pyulog-samples/sample_log_small.ulg",
    "px4-ulog-pyulog-samples/sample_px4_events.ulg",
    "px4-ulog-pyulog-samples/sample.ulg",
    "px4-ulog-pyulog-samples/sample_appended_multiple.ulg",
]
FLOOR = 5.0 * 7.0  # THESIS eq 5.2 with the default f_max = 7 Hz


def _path(data, rel):
    p = data / rel
    if not p.is_file():
        pytest.skip(f"{p} is not present")
    return p


def assert_advice_sane(adv, fmin=20.0, fmax=None):
    """The contract of every advice: cut-off none or >= floor and below Nyquist, the printed
    check passes, notches inside the vibration band and below Nyquist."""
    assert adv.floor_hz == pytest.approx(5.0 * adv.bandwidth, rel=1e-15)
    if adv.lowpass_hz is not None:
        assert adv.floor_hz <= adv.lowpass_hz < adv.fs / 2
        assert adv.rule is not None and adv.rule["ok"] and adv.rule["above_bandwidth"]
    for nt in adv.notches:
        assert nt["centre_hz"] >= fmin and nt["centre_hz"] < adv.fs / 2
        if fmax is not None:
            assert nt["centre_hz"] <= fmax
    text = adv.summary()
    assert ": NO" not in text


def assert_lines_in_band(res, fmin, fmax=None):
    hi = math.inf if fmax is None else fmax
    for p in res.peaks:
        assert fmin <= p["freq"] <= hi + 1e-9 and fmin <= p["bin_freq"] <= hi
    if res.rotor_source == "estimated":
        assert fmin <= res.rotor_hz <= hi
    for h in res.harmonics:
        assert fmin <= h["expected_hz"] <= hi and fmin <= h["freq"] <= hi


# ----------------------------------------------------------------------------------------------
# the observed cases, synthetic


def test_slow_manoeuvre_is_not_vibration():
    """A 0.3 Hz sine (the strongest line by far) plus noise at 1 kHz: no line in the vibration
    band, no rotor, no low-pass advised; lowering fmin to 0 finds the 0.3 Hz line but the
    cut-off stays at the 35 Hz floor (the old advice was 0.14 Hz)."""
    fs = 1000.0
    t = np.arange(60_000) / fs
    x = np.sin(2 * np.pi * 0.3 * t) + 0.05 * np.random.default_rng(1).standard_normal(t.size)
    f, p = v.welch(x, fs, nperseg=8192)
    assert f[np.argmax(p)] == pytest.approx(0.3, abs=fs / 8192)
    res = v.peaks(f, p)
    assert res.peaks == [] and res.rotor_hz is None and res.fmin == 20.0
    assert "no rotor line found in 20-Nyquist Hz" in res.summary()
    adv = v.filter_advice(f, p, fs=fs)
    assert adv.lowpass_hz is None and adv.notches == []
    assert "35.00 Hz" in adv.summary() and "no low-pass advised" in adv.summary()
    assert_advice_sane(adv)
    low = v.filter_advice(f, p, fs=fs, fmin=0)
    assert low.lowpass_hz == pytest.approx(FLOOR, rel=1e-15)
    assert low.rule["ok"] and low.notches == []  # 0.3 Hz < f_max: never notched
    assert_advice_sane(low, fmin=0.0)
    res0 = v.peaks(f, p, fmin=None)
    assert res0.peaks[0]["freq"] == pytest.approx(0.3, abs=f[1])


def test_motors_off_noise_has_no_rotor_line():
    """Bench log with motors off: gravity, white sensor noise and a slow 0.4 Hz wobble of the
    bench. No rotor line (None, "no rotor line found"), no low-pass advised."""
    fs = 1000.0
    n = 40_000
    rng = np.random.default_rng(7)
    t = np.arange(n) / fs
    acc = 0.02 * rng.standard_normal((n, 3))
    acc[:, 2] += 9.81 + 0.3 * np.sin(2 * np.pi * 0.4 * t)
    mag = v.magnitude(acc - acc.mean(axis=0))
    f, p = v.welch(mag, fs, nperseg=1024)
    res = v.peaks(f, p)
    assert res.rotor_hz is None and res.rotor_source is None and res.harmonics == []
    assert "no rotor line found" in res.summary()
    adv = v.filter_advice(f, p, fs=fs, peaks=res)
    assert adv.lowpass_hz is None and adv.notches == []
    assert_advice_sane(adv)


def test_rotor_line_and_harmonics_recovered_within_a_bin():
    """Rotor at 87.3 Hz with 2x and 3x (amplitudes 1, 0.5, 0.3) in noise at 1 kHz: the
    estimate and the found harmonic bins lie within one bin (df = 0.49 Hz) of h x 87.3 Hz;
    the amplitudes (Hann Welch lobe power) within 10 %; orders 4 and 5 are reported but not
    seen; fmin / fmax restrict every reported line."""
    fs, f0 = 1000.0, 87.3
    t = np.arange(20_000) / fs
    amps = {1: 1.0, 2: 0.5, 3: 0.3}
    x = sum(a * np.sin(2 * np.pi * h * f0 * t + h) for h, a in amps.items())
    x = x + 0.05 * np.random.default_rng(2).standard_normal(t.size)
    f, p = v.welch(x, fs, nperseg=2048)
    df = f[1] - f[0]
    res = v.peaks(f, p)
    assert res.rotor_source == "estimated" and abs(res.rotor_hz - f0) <= df
    assert [h["order"] for h in res.harmonics] == [1, 2, 3, 4, 5]
    for h in res.harmonics:
        if h["order"] in amps:
            assert abs(h["freq"] - h["order"] * f0) <= df
            assert h["snr"] >= 10 and h["amplitude"] == pytest.approx(amps[h["order"]], rel=0.1)
        else:
            assert h["snr"] < 10
    text = res.summary()
    assert "expected [Hz]" in text and "no (below min snr)" in text
    assert_lines_in_band(res, 20.0)
    # band above the fundamental: the estimate moves into the band, every line stays there
    hi = v.peaks(f, p, fmin=100.0, fmax=300.0)
    assert_lines_in_band(hi, 100.0, 300.0)
    assert hi.rotor_hz is not None and 100.0 <= hi.rotor_hz <= 300.0
    # a given rotor frequency: only harmonics in the band are reported
    given = v.peaks(f, p, rotor_hz=f0, fmin=150.0, fmax=300.0)
    assert [h["order"] for h in given.harmonics] == [2, 3]
    # advice: the low-pass at half the lowest line (43.65 Hz, above the 35 Hz floor); the line
    # itself is at the edge of the 12 dB reach and gets no notch
    lowest = min(pk["freq"] for pk in res.peaks)
    assert abs(lowest - f0) <= df
    adv = v.filter_advice(f, p, fs=fs, peaks=res)
    assert adv.lowpass_hz == pytest.approx(0.5 * lowest, rel=1e-12) and adv.notches == []
    assert_advice_sane(adv)
    # f_max = 10 Hz: the floor 50 Hz wins and the 87.3 Hz line, left within 12 dB, is notched
    adv2 = v.filter_advice(f, p, fs=fs, peaks=res, bandwidth=10.0)
    assert adv2.lowpass_hz == pytest.approx(50.0, rel=1e-15) and adv2.rule["ok"]
    assert [nt["centre_hz"] for nt in adv2.notches] == pytest.approx([lowest])
    assert_advice_sane(adv2)


def test_subharmonic_estimate_never_below_fmin():
    """Lines at 25.65, 51.3 and 76.95 Hz are the 3rd, 6th and 9th harmonics of 8.55 Hz: with
    fmin = 20 no reported rotor frequency or harmonic lies below 20 Hz."""
    fs = 1000.0
    t = np.arange(30_000) / fs
    x = sum(a * np.sin(2 * np.pi * fr * t) for fr, a in ((25.65, 1.0), (51.3, 0.7), (76.95, 0.5)))
    x = x + 0.02 * np.random.default_rng(3).standard_normal(t.size)
    f, p = v.welch(x, fs, nperseg=4096)
    res = v.peaks(f, p, fmin=20.0)
    assert res.rotor_hz is not None
    assert_lines_in_band(res, 20.0)
    assert res.rotor_hz == pytest.approx(25.65, abs=f[1])


def test_explicit_floor_is_passed_by_the_printed_check():
    """Advice raised to the floor prints a check that it passes (cut-off >= 5 f_max)."""
    fs = 1000.0
    pk = [{"freq": 60.0, "value": 1.0, "width_hz": 1.0}]
    adv = v.filter_advice(fs=fs, peaks=pk, bandwidth=10.0)
    assert adv.lowpass_hz == pytest.approx(50.0) and adv.rule["ok"]
    assert "check: cut-off 50.00 Hz >= 50.00 Hz" in adv.summary() and ": yes" in adv.summary()
    assert v.cutoff_rule(50.0, 10.0, fs)["above_bandwidth"]
    assert not v.cutoff_rule(49.999, 10.0, fs)["above_bandwidth"]
    # a floor above Nyquist: no low-pass, no check printed
    adv3 = v.filter_advice(fs=100.0, peaks=pk[:0] + [{"freq": 30.0, "value": 1.0, "width_hz": 1.0}], bandwidth=12.0)
    assert adv3.lowpass_hz is None and adv3.rule is None
    assert_advice_sane(adv3)


def test_filter_advice_bad_peaks_are_typed():
    for bad in (np.zeros(5), [1.0, 2.0], "peaks", {"freq": 1.0}, [{"value": 1.0}], 3):
        with pytest.raises(InvalidParameterError, match="peaks"):
            v.filter_advice(fs=1000.0, peaks=bad)
    with pytest.raises(InvalidParameterError, match="PeaksResult or a list of dicts"):
        v.filter_advice(fs=1000.0, peaks=np.zeros(5))


# ----------------------------------------------------------------------------------------------
# real data


@functools.lru_cache(maxsize=None)
def _betaflight(data):
    with open(_path(data, BF_CSV), newline="") as fh:
        rows = csv.reader(fh)
        head = next(rows)
        body = list(rows)
    col = {h: i for i, h in enumerate(head)}

    def c(name):
        return np.array([float(r[col[name]]) for r in body])

    t = c("time") * 1e-6
    return {
        "gyro": np.vstack([c(f"gyroADC[{i}]") for i in range(3)]),
        "raw": np.vstack([c(f"debug[{i}]") for i in range(3)]),
        "fs": (len(t) - 1) / (t[-1] - t[0]),
    }


def _reference_lines(f, p, n, min_snr, fmin):
    """scipy.signal.find_peaks on the band f >= fmin: the n most prominent local maxima at
    least min_snr x the band median (the documented selection of quadid.vibration.peaks)."""
    lo = int(np.searchsorted(f, fmin, side="left"))
    band = p[lo:]
    idx, _ = ss.find_peaks(band, height=min_snr * np.median(band))
    prom = ss.peak_prominences(band, idx)[0]
    keep = np.argsort(-prom, kind="stable")[:n]
    return f[lo + idx[keep]], band[idx[keep]]


@pytest.mark.data
@pytest.mark.parametrize("signal", ["gyro", "raw"])
def test_betaflight_advice_respects_the_floor(shared_data, signal):
    """LOG00037 gyro (filtered gyroADC and unfiltered debug): the advice was a 1.35 Hz
    low-pass from the stick motion. Now: lines only from 20 Hz; cut-off = max(lowest line / 2,
    35 Hz) with the lowest line taken from scipy's find_peaks on scipy's spectrum; notches =
    the (at most 3) strongest lines below twice the cut-off."""
    bf = _betaflight(shared_data)
    fs = bf["fs"]
    x = bf[signal]
    f, p = v.welch(x, fs, nperseg=512)
    _, p2 = ss.welch(x, fs, nperseg=512)
    df = f[1] - f[0]
    res = v.peaks(f, p.sum(axis=0))
    assert_lines_in_band(res, 20.0)
    ref_f, ref_v = _reference_lines(f, p2.sum(axis=0), 5, 10.0, 20.0)
    assert len(res.peaks) == len(ref_f) >= 1
    assert np.all(np.abs(np.sort([pk["bin_freq"] for pk in res.peaks]) - np.sort(ref_f)) < 1e-9)
    adv = v.filter_advice(f, p.sum(axis=0), fs=fs, peaks=res)
    expected = max(0.5 * ref_f.min(), FLOOR)
    assert adv.lowpass_hz == pytest.approx(expected, abs=0.5 * df)
    assert adv.lowpass_hz >= FLOOR  # the old 1.35 Hz is gone
    reach = 2.0 * adv.lowpass_hz
    want = sorted(zip(ref_v, ref_f), reverse=True)
    want = [fr for _, fr in want if 7.0 < fr < reach][:3]
    assert sorted(nt["centre_hz"] for nt in adv.notches) == pytest.approx(sorted(want), abs=df)
    assert_advice_sane(adv)
    # the stick motion below 20 Hz is the strongest content of the record
    assert f[np.argmax(p.sum(axis=0))] < 20.0


@pytest.mark.data
@pytest.mark.parametrize("rel", PX4_LOGS)
def test_px4_advice_and_lines_in_band(shared_data, rel):
    """Every PX4 log (flights, bench, SITL): accelerometer and gyro lines, rotor estimate and
    harmonics lie in the 20 Hz-Nyquist band, and the advice respects the 35 Hz floor."""
    pytest.importorskip("pyulog")
    import quadid.px4 as px4

    sc = px4.read_sensor_combined(_path(shared_data, rel))
    fs = sc["fs"]
    for x in (sc["acc"], sc["gyro"]):
        f, p = v.welch(x.T, fs, nperseg=256)
        s = p.sum(axis=0)
        res = v.peaks(f, s, min_snr=5.0)
        assert_lines_in_band(res, 20.0)
        if res.rotor_source is None:
            assert "no rotor line found" in res.summary()
        adv = v.filter_advice(f, s, fs=fs, peaks=res)
        assert_advice_sane(adv)
        if res.peaks:
            assert adv.lowpass_hz == pytest.approx(max(0.5 * min(pk["freq"] for pk in res.peaks), FLOOR))


# ----------------------------------------------------------------------------------------------
# size limits and range


def test_sizes_are_refused_before_allocation():
    x = np.random.default_rng(0).standard_normal(4096)
    for fn, kw in (
        (v.welch, {"nfft": 10**12}),
        (v.welch, {"nfft": 10**9}),
        (v.periodogram, {"nfft": 10**12}),
        (v.periodogram, {"nfft": 10**9}),
        (v.spectrogram, {"nfft": 10**12}),
        (v.welch, {"nperseg": 2**64}),
        (v.welch, {"noverlap": 2**64}),
    ):
        with pytest.raises(ResourceLimitError) as e:
            fn(x, 1000.0, **kw)
        name = next(iter(kw))
        assert name in str(e.value) and str(v.MAX_FFT_LEN) in str(e.value)
    f, p = v.welch(x, 1000.0)
    for kw in ({"n": 2**64}, {"n_harmonics": 10**12}, {"n": v.MAX_LINES + 1}):
        with pytest.raises(ResourceLimitError, match=next(iter(kw))):
            v.peaks(f, p, **kw)
    with pytest.raises(ResourceLimitError, match="max_notches"):
        v.filter_advice(f, p, fs=1000.0, max_notches=10**12)
    with pytest.raises(ResourceLimitError, match="bins"):
        v.binned_spectrogram(x, x, 1000.0, bins=10**12)
    # within the limit the harmonic count is bounded by the band, not by n_harmonics
    res = v.peaks(f, p, rotor_hz=1e-300, n_harmonics=v.MAX_LINES)
    assert res.harmonics == []


def test_huge_finite_inputs_give_finite_figures_or_typed_errors():
    """1e300 data: the strength figures are exact (ACC_xyz = sqrt(3) 1e300 for the constant
    record without mean removal, ~0 with it); a 1e150-scaled signal gives scipy's spectrum times
    1e300; a spectrum beyond float64 (1e300 data -> 1e600 units^2/Hz) is refused naming x (values beyond 1e300 already at the input)."""
    big = np.full((2048, 3), 1e300)
    s = v.strength(big, 1000.0, window=0.5)
    # the window mean of a constant carries the rounding of a sum of 500 values (~1e-14 relative)
    assert np.all(np.abs(s.mean) <= 1e-12 * 1e300) and math.isfinite(s.strength)
    s2 = v.strength(big, 1000.0, window=0.5, remove_mean=False)
    assert np.allclose(s2.mean, math.sqrt(3) * 1e300, rtol=1e-14, atol=0) and math.isfinite(s2.overall_rms)
    assert s2.overall_rms == pytest.approx(math.sqrt(3) * 1e300, rel=1e-14)
    alt = np.where(np.arange(6144).reshape(2048, 3) % 2 == 0, 1e300, -1e300)
    s3 = v.strength(alt, 1000.0, window=0.5)
    assert np.all(np.isfinite(s3.mean)) and np.allclose(s3.mean, math.sqrt(3) * 1e300, rtol=1e-12)
    assert np.all(np.isfinite(v.magnitude(big)))
    rng = np.random.default_rng(4)
    y = rng.standard_normal(4096)
    f, p = v.welch(y * 1e150, 1000.0)
    _, p_ref = ss.welch(y, 1000.0)
    assert np.all(np.isfinite(p)) and np.allclose(p, p_ref * 1e300, rtol=1e-10)
    with pytest.raises((InvalidParameterError, DataError), match="x"):
        v.welch(np.full(4096, 1e300) * np.sign(y), 1000.0)
    with pytest.raises((InvalidParameterError, DataError), match="x"):
        v.periodogram(y * 1e300, 1000.0)
    # filters are linear: scaled data give the scaled output exactly
    lp = v.lowpass(y * 2.0**900, 50.0, 1000.0)
    assert np.array_equal(lp, v.lowpass(y, 50.0, 1000.0) * 2.0**900)
    # peaks of a spectrum of 1e300 values: finite powers, or a typed refusal
    fp = np.linspace(0, 500, 257)
    pp = np.full(257, 1e-3)
    pp[100] = 1e300
    res = v.peaks(fp, pp)
    assert all(math.isfinite(x) for pk in res.peaks for x in (pk["power"], pk["amplitude"], pk["snr"]))
    assert v.band_rms(fp, pp, 0.0, 500.0) == pytest.approx(math.sqrt(1e300 * fp[1]), rel=1e-12)


# ----------------------------------------------------------------------------------------------
# API surface


def test_module_surface_and_reprs():
    names = dir(qi.vibration)
    assert names == sorted(v.__all__)
    for hidden in ("np", "argparse", "annotations", "math", "json", "csv"):
        assert hidden not in names
    for name in v.__all__:
        assert hasattr(v, name)
    fs = 1000.0
    t = np.arange(8000) / fs
    acc = np.stack([np.sin(2 * np.pi * 90 * t), np.cos(2 * np.pi * 90 * t), np.ones_like(t)], axis=1)
    f, p = v.welch(v.magnitude(acc), fs, nperseg=1024)
    res = v.peaks(f, p, rotor_hz=90.0)
    adv = v.filter_advice(f, p, fs=fs, peaks=res)
    clip = v.detect_clipping(acc)
    st = v.strength(acc, fs, window=2.0)
    bs = v.binned_spectrogram(acc[:, 0], t, fs, bins=4, nperseg=256)
    for obj, head in (
        (res, "PeaksResult("),
        (adv, "FilterAdvice("),
        (clip, "ClippingResult("),
        (st, "StrengthResult("),
        (bs, "BinnedSpectrogram("),
    ):
        r = repr(obj)
        assert r.startswith(head) and "object at 0x" not in r
        assert isinstance(obj.summary(), str) and obj.summary()
    assert "floor_hz=35" in repr(adv)
    runs = [(m, c, acc) for m in ("M1", "M2") for c in ("before", "after")]
    rep = v.balance_report(runs, fs, window=2.0)
    assert repr(rep).startswith("BalanceReport(motors=['M1', 'M2']")
    import inspect

    for name in v.__all__:
        obj = getattr(v, name)
        if inspect.isfunction(obj):
            assert "return" in obj.__annotations__, name
