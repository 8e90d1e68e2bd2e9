"""Bad input for every public entry point of quadid.vibration: typed errors, inputs untouched."""

import numpy as np
import pytest

import quadid.vibration as v
from quadid.errors import DTypeError, InvalidParameterError, NonFiniteError, QuadidError, ShapeError, TooShortError


def sig(n=2000, seed=0):
    return np.random.default_rng(seed).standard_normal(n)


def acc(n=3000, seed=0):
    return np.random.default_rng(seed).standard_normal((n, 3))


def spectrum():
    return v.welch(sig(), 100.0, nperseg=128)


SIGNAL_FUNCS = [
    lambda x, fs=100.0: v.welch(x, fs, nperseg=64),
    lambda x, fs=100.0: v.periodogram(x, fs),
    lambda x, fs=100.0: v.spectrogram(x, fs, nperseg=64),
    lambda x, fs=100.0: v.amplitude_spectrum(x, fs),
    lambda x, fs=100.0: v.binned_spectrogram(x, np.linspace(0, 1, np.shape(x)[-1]), fs, nperseg=64),
    lambda x, fs=100.0: v.notch(x, 10.0, 5.0, fs),
    lambda x, fs=100.0: v.lowpass(x, 10.0, fs),
]
ACC_FUNCS = [
    lambda a, fs=100.0: v.strength(a, fs, window=1.0),
    lambda a, fs=100.0: v.detect_clipping(a),
    lambda a, fs=100.0: v.magnitude(a),
]


@pytest.mark.parametrize("fn", SIGNAL_FUNCS + ACC_FUNCS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_is_refused_and_input_kept(fn, bad):
    x = acc() if fn in ACC_FUNCS else sig()
    x.flat[17] = bad
    keep = x.copy()
    with pytest.raises(NonFiniteError) as e:
        fn(x)
    assert isinstance(e.value, ValueError) and e.value.count == 1
    np.testing.assert_array_equal(x, keep)


@pytest.mark.parametrize("fn", SIGNAL_FUNCS + ACC_FUNCS[:1])
@pytest.mark.parametrize("fs", [0.0, -1.0, np.nan, np.inf, "fast"])
def test_bad_sampling_rate(fn, fs):
    x = acc() if fn in ACC_FUNCS else sig()
    keep = x.copy()
    with pytest.raises(InvalidParameterError):
        fn(x, fs)
    np.testing.assert_array_equal(x, keep)


@pytest.mark.parametrize("fn", SIGNAL_FUNCS + ACC_FUNCS)
def test_empty_input(fn):
    x = np.zeros((0, 3)) if fn in ACC_FUNCS else np.zeros(0)
    with pytest.raises((TooShortError, ShapeError)):
        fn(x)


@pytest.mark.parametrize("fn", SIGNAL_FUNCS + ACC_FUNCS)
@pytest.mark.parametrize("dtype", [bool, complex, object])
def test_wrong_dtype(fn, dtype):
    x = (acc() if fn in ACC_FUNCS else sig()).astype(dtype)
    with pytest.raises(DTypeError) as e:
        fn(x)
    assert isinstance(e.value, TypeError)


def test_mismatched_lengths():
    a = np.zeros(100)
    with pytest.raises(ShapeError):
        v.strength((a, a, np.zeros(99)), 10.0, window=1.0)
    with pytest.raises(ShapeError):
        v.binned_spectrogram(sig(), np.zeros(10), 100.0)
    f, p = spectrum()
    with pytest.raises(ShapeError):
        v.peaks(f, p[:-1])
    with pytest.raises(ShapeError):
        v.peaks(f, np.vstack([p, p]))
    with pytest.raises(ShapeError):
        v.strength(np.zeros((10, 3, 2)), 10.0)


def test_segment_parameters():
    x = sig(500)
    keep = x.copy()
    for kw in [
        dict(nperseg=0),
        dict(nperseg=64, noverlap=64),
        dict(nperseg=64, nfft=32),
        dict(nperseg=-3),
        dict(nperseg=2.5),
        dict(window="nosuchwindow"),
        dict(detrend="quadratic"),
        dict(detrend=np.mean),
        dict(scaling="power"),
        dict(average="mode"),
        dict(return_onesided=False),
        dict(axis=3),
    ]:
        with pytest.raises(InvalidParameterError):
            v.welch(x, 10.0, **kw)
    with pytest.raises(ShapeError):
        v.welch(x, 10.0, window=np.hanning(64), nperseg=32)
    with pytest.raises(TooShortError):
        v.welch(x[:10], 10.0, window=np.hanning(64))
    with pytest.raises(InvalidParameterError):
        v.spectrogram(x, 10.0, mode="angle")
    np.testing.assert_array_equal(x, keep)


def test_strength_window_parameters():
    a = acc(100)
    with pytest.raises(TooShortError):
        v.strength(a, 10.0, window=20.0)  # 200-sample window, 100 samples
    for w in [0.0, -1.0, np.nan, 0.05]:
        with pytest.raises(InvalidParameterError):
            v.strength(a, 10.0, window=w)


def test_peak_and_advice_parameters():
    f, p = spectrum()
    with pytest.raises(InvalidParameterError):
        v.peaks(f, -p)
    with pytest.raises(InvalidParameterError):
        v.peaks(f[::-1], p)
    with pytest.raises(InvalidParameterError):
        v.peaks(f, p, rotor_hz=0.0)
    with pytest.raises(InvalidParameterError):
        v.peaks(f, p, fmin=40.0, fmax=40.1)
    with pytest.raises(InvalidParameterError):
        v.band_rms(f, p, 10.0, 5.0)
    with pytest.raises(InvalidParameterError):
        v.filter_advice(f, p)  # no fs
    with pytest.raises(InvalidParameterError):
        v.filter_advice(f, p, fs=100.0, lowpass_ratio=2.0)
    with pytest.raises(InvalidParameterError):
        v.filter_advice(f, p, fs=100.0, bandwidth=-1.0)
    with pytest.raises(InvalidParameterError):
        v.cutoff_rule(45.0, 0.0, 250.0)
    for f0 in [0.0, 50.0, 80.0, np.nan]:
        with pytest.raises(InvalidParameterError):
            v.notch_coeffs(f0, 5.0, 100.0)
    with pytest.raises(InvalidParameterError):
        v.notch_coeffs(10.0, 0.0, 100.0)
    with pytest.raises(InvalidParameterError):
        v.lowpass_coeffs(60.0, 100.0)
    with pytest.raises(InvalidParameterError):
        v.detect_clipping(acc(), limit=0.0)
    with pytest.raises(InvalidParameterError):
        v.detect_clipping(acc(), min_run=0)


def test_balance_report_missing_motor_and_bad_runs():
    a = acc(1000)
    keep = a.copy()
    runs = [("M1", "before", a), ("M1", "after", a), ("M2", "before", a)]
    with pytest.raises(ShapeError) as e:
        v.balance_report(runs, 100.0, window=1.0)
    assert e.value.motor == "M2" and e.value.missing == ["after"]
    with pytest.raises(ShapeError):
        v.balance_report(runs[:2], 100.0, motors=["M1", "M3"], window=1.0)
    with pytest.raises(ShapeError):
        v.balance_report(runs, 100.0, motors=["M1"], window=1.0)
    with pytest.raises(InvalidParameterError):
        v.balance_report([("M1", "during", a)], 100.0)
    with pytest.raises(InvalidParameterError):
        v.balance_report(runs[:2] + [("M1", "after", a)], 100.0)
    with pytest.raises(TooShortError):
        v.balance_report([], 100.0)
    bad = a.copy()
    bad[3, 1] = np.nan
    with pytest.raises(NonFiniteError):
        v.balance_report([("M1", "before", a), ("M1", "after", bad)], 100.0, window=1.0)
    np.testing.assert_array_equal(a, keep)


def test_cli_bad_input(tmp_path, capsys):
    assert v.cli_main([str(tmp_path / "missing.csv")]) == 2
    assert "cannot read" in capsys.readouterr().err
    p = tmp_path / "nocols.csv"
    p.write_text("time,foo\n0,1\n")
    assert v.cli_main([str(p)]) == 2
    q = tmp_path / "notime.csv"
    q.write_text("ax,ay,az\n" + "\n".join("1,2,3" for _ in range(50)))
    assert v.cli_main([str(q)]) == 2
    r = tmp_path / "nan.csv"
    r.write_text("time,ax,ay,az\n" + "\n".join(f"{i / 100},nan,0,1" for i in range(500)))
    assert v.cli_main([str(r)]) == 2
    assert "NonFiniteError" in capsys.readouterr().err
    assert v.cli_main(["--help"]) == 0
    assert issubclass(ShapeError, QuadidError)
