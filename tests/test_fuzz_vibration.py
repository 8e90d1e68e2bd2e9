"""Hostile-input matrix over every public callable and result method of quadid.vibration."""

import contextlib
import io

import numpy as np

import quadid.vibration as v
from hostile import Entry, Path_, assert_clean

FS = 1000.0


def _data():
    rng = np.random.default_rng(11)
    t = np.arange(2048) / FS
    x = np.sin(2 * np.pi * 87.0 * t) + 0.5 * np.sin(2 * np.pi * 174.0 * t) + 0.05 * rng.standard_normal(t.size)
    acc = np.stack([x, np.cos(2 * np.pi * 87.0 * t), 9.81 + 0.05 * rng.standard_normal(t.size)], axis=1)
    return t, x, acc


def _cli(path, *rest):
    """The verb on one file, its report discarded (the contract is the exit code)."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return v.cli_main([path, *rest])


def _entries(tmp_path):
    t, x, acc = _data()
    f, p = v.welch(x, FS, nperseg=256)
    res = v.peaks(f, p, fmin=20.0)
    adv = v.filter_advice(f, p, fs=FS, peaks=res)
    st = v.strength(acc, FS, window=0.5)
    clip = v.detect_clipping(acc, limit=20.0)
    bs = v.binned_spectrogram(x, t, FS, bins=3, nperseg=128)
    runs = [(m, c, acc) for m in ("M1", "M2") for c in ("before", "after")]
    rep = v.balance_report(runs, FS, window=0.5, nperseg=256)
    csv = tmp_path / "acc.csv"
    np.savetxt(csv, np.column_stack([t, acc]), delimiter=",", header="time,ax,ay,az", comments="")
    st_raw = {k: getattr(st, k) for k in v.StrengthResult._ARRAYS}
    st_raw.update(window_len=st.window_len, n_unused=st.n_unused, overall_mean=st.strength, overall_rms=st.overall_rms)
    bs_raw = {
        "freqs": bs.freqs,
        "edges": bs.edges,
        "counts": bs.counts,
        "pxx": bs.pxx,
        "segment_by": bs.segment_by,
        "nperseg": bs.nperseg,
        "noverlap": bs.noverlap,
    }
    big_peaks = [{"freq": 60.0, "value": 1e300, "width_hz": 1e-300}]
    seg = dict(nperseg=256, noverlap=128, nfft=512, window="hann", detrend="constant", scaling="density", axis=-1)
    return [
        Entry(
            "welch",
            v.welch,
            (x, FS),
            dict(seg, average="mean"),
            extra=[("nfft", 10**12), ("nfft", 10**9), ("nperseg", 2**64), ("window", ("tukey", "x"))],
        ),
        Entry("welch 2-D", v.welch, (acc.T.copy(), FS), {"nperseg": 128, "axis": -1}),
        Entry(
            "periodogram",
            v.periodogram,
            (x, FS),
            {"nfft": 4096, "window": "boxcar", "detrend": "linear", "scaling": "spectrum"},
            extra=[("nfft", 10**12)],
        ),
        Entry(
            "spectrogram",
            v.spectrogram,
            (x, FS),
            {"nperseg": 128, "noverlap": 16, "nfft": 256, "mode": "psd"},
            extra=[("nfft", 10**12), ("mode", "magnitude")],
        ),
        # empty bins hold NaN by definition (no segment to average)
        Entry(
            "binned_spectrogram",
            v.binned_spectrogram,
            (x, t, FS),
            {"bins": 3, "nperseg": 128, "noverlap": 64, "by_name": "t"},
            nan_ok=("pxx",),
            extra=[("bins", 10**12), ("bins", np.array([0.0, 1.0, 3.0])), ("range", (0.0, "x"))],
        ),
        Entry("amplitude_spectrum", v.amplitude_spectrum, (x, FS), {"window": "hann", "detrend": "constant"}),
        Entry(
            "strength", v.strength, (acc, FS), {"window": 0.5, "remove_mean": True}, extra=[("arg0", np.full((2048, 3), 1e300))]
        ),
        Entry("magnitude", v.magnitude, (acc,)),
        Entry(
            "peaks",
            v.peaks,
            (f, p),
            {
                "n": 5,
                "min_snr": 10.0,
                "fmin": 20.0,
                "fmax": 400.0,
                "n_harmonics": 5,
                "estimate_rotor": True,
                "scaling": "density",
            },
            extra=[("n", 2**64), ("n_harmonics", 10**12), ("fmin", 499.0), ("bands", [(20.0, 100.0)]), ("bands", [(1.0,)])],
        ),
        Entry("peaks given rotor", v.peaks, (f, p), {"rotor_hz": 87.0, "n_harmonics": 5}, extra=[("rotor_hz", 1e-300)]),
        Entry("peaks rpm", v.peaks, (f, p), {"rpm": 5220.0}),
        Entry("band_rms", v.band_rms, (f, p, 20.0, 100.0)),
        Entry(
            "filter_advice",
            v.filter_advice,
            (f, p),
            {
                "fs": FS,
                "bandwidth": 7.0,
                "lowpass_ratio": 0.5,
                "min_notch_width": 1.0,
                "max_notches": 3,
                "n": 5,
                "min_snr": 10.0,
                "fmin": 20.0,
                "fmax": 400.0,
            },
            extra=[("max_notches", 10**12), ("n", 2**64)],
        ),
        Entry(
            "filter_advice peaks",
            v.filter_advice,
            (),
            {"fs": FS, "peaks": res},
            extra=[("peaks", np.zeros(5)), ("peaks", [1.0]), ("peaks", big_peaks), ("peaks", [{"freq": "a", "value": 1.0}])],
        ),
        Entry("cutoff_rule", v.cutoff_rule, (40.0, 7.0, FS)),
        Entry("notch_coeffs", v.notch_coeffs, (50.0, 10.0, FS)),
        Entry("lowpass_coeffs", v.lowpass_coeffs, (40.0, FS), {"q": 0.707}),
        Entry("notch", v.notch, (x, 50.0, 10.0, FS), {"axis": -1}),
        Entry("lowpass", v.lowpass, (x, 40.0, FS), {"q": 0.707, "axis": -1}),
        Entry(
            "detect_clipping",
            v.detect_clipping,
            (acc,),
            {"limit": 20.0, "rel_tol": 1e-9, "min_run": 3},
            extra=[("min_run", 2**64)],
        ),
        Entry("detect_clipping own range", v.detect_clipping, (acc,), {"rel_tol": 1e-3}),
        Entry(
            "balance_report",
            v.balance_report,
            (runs, FS),
            {"window": 0.5, "nperseg": 256, "n_peaks": 5, "min_snr": 10.0, "fmin": 20.0, "remove_mean": True},
            extra=[
                ("arg0", [("M1", "before", np.full((2048, 3), 1e300)), ("M1", "after", acc)]),
                ("conditions", "before"),
                ("nperseg", 2**64),
            ],
        ),
        Entry("cli_main", _cli, (Path_(str(csv)), "--json")),
        Entry("cli_main argv", v.cli_main, ([str(csv)],), extra=[("arg0", [3]), ("arg0", "abc"), ("arg0", ["--bogus"])]),
        # result objects: constructors and methods
        Entry("StrengthResult", v.StrengthResult, (st_raw, FS, 0.5, True, 3)),
        Entry("StrengthResult.summary", st.summary, (), {"max_rows": 12}),
        Entry("StrengthResult.to_dict", st.to_dict),
        Entry(
            "PeaksResult",
            v.PeaksResult,
            (res.peaks, res.rotor_hz, res.rotor_source, res.harmonics, [], "density", 20.0, 400.0, 10.0, True),
        ),
        Entry("PeaksResult.summary", res.summary),
        Entry("PeaksResult.to_dict", res.to_dict),
        Entry("FilterAdvice", v.FilterAdvice, (adv.to_dict(), FS, 7.0, 20.0, 400.0)),
        Entry("FilterAdvice.apply", adv.apply, (x,), {"axis": -1}),
        Entry("FilterAdvice.summary", adv.summary),
        Entry("FilterAdvice.to_dict", adv.to_dict),
        Entry("ClippingResult", v.ClippingResult, (clip.channels, 20.0)),
        Entry("ClippingResult.summary", clip.summary),
        Entry(
            "BalanceReport", v.BalanceReport, (rep.motors, rep.conditions, rep.table, rep.strengths, rep.peak_changes, 0.5, FS)
        ),
        Entry("BalanceReport.value", rep.value, ("M1", "before")),
        Entry("BalanceReport.change_percent", rep.change_percent),
        Entry("BalanceReport.summary", rep.summary),
        Entry("BalanceReport.to_dict", rep.to_dict),
        Entry("BinnedSpectrogram", v.BinnedSpectrogram, (bs_raw, FS, "t", ()), nan_ok=("pxx",)),
        Entry("BinnedSpectrogram.summary", bs.summary),
        Entry("BinnedSpectrogram.to_dict", bs.to_dict),
    ]


def test_fuzz_vibration(tmp_path, capsys):
    entries = _entries(tmp_path)
    covered = {e.name.split(" ")[0].split(".")[0] for e in entries}
    assert set(v.__all__) - covered <= {"VIBRATION_FMIN_HZ", "DEFAULT_BANDWIDTH_HZ", "MAX_FFT_LEN", "MAX_LINES", "MAX_BINS"}
    n = assert_clean(entries, str(tmp_path), min_cases=900)
    assert n >= 900
