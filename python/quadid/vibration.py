"""Vibration analysis: spectra, vibration strength, peaks, filter advice, balancing reports.

The spectral estimators follow ``scipy.signal`` in signature and numbers:

- :func:`welch`, :func:`periodogram`, :func:`spectrogram` take the same arguments as their
  scipy namesakes (one-sided spectra of real data only). The windows ``hann``, ``hamming``,
  ``blackman``, ``boxcar`` and ``("tukey", alpha)`` are computed in the native core (DFT-even,
  as ``scipy.signal.get_window`` makes them); any other name or tuple is built by
  ``scipy.signal.get_window`` and used as an array window.
- ``nperseg`` larger than the signal: like scipy, a warning (:class:`~quadid.errors.QuadidWarning`,
  a ``UserWarning``) is issued and ``nperseg`` becomes the signal length. An empty signal is a
  :class:`~quadid.errors.TooShortError` (scipy returns empty arrays).
- ``detrend`` is ``"constant"``, ``"linear"`` or ``False``; callables are not accepted.

Vibration strength (THESIS eq 3.33) is ``ACC_xyz = sqrt(ax^2 + ay^2 + az^2)``, evaluated on
consecutive 5 s windows (:func:`strength`). Peaks, harmonics of the rotor frequency and band
RMS come from :func:`peaks`; :func:`filter_advice` proposes a low-pass cut-off and notches
(THESIS eq 5.2: ``f_cutoff > 5 f_max`` and ``f_sampling > f_cutoff``); :func:`notch` and
:func:`lowpass` apply biquads so the effect can be seen; :func:`detect_clipping` finds
saturated accelerometer samples; :func:`balance_report` builds the before/after table of
THESIS section 5.4.

CSV input of the command line (``quadid vibration FILE...``): a header row naming the columns;
``ax, ay, az`` (accelerometer, any unit; ``acc_x``/``accel_x`` and ``x, y, z`` are accepted
too) and either ``time`` (seconds; ``t``, ``timestamp`` also) or ``--fs``. A FILE written as
``MOTOR:CONDITION=PATH`` (for example ``M1:before=m1_before.csv``) takes part in a balancing
report.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import warnings
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from . import _core
from ._arrays import as_float_array, in_kernel_layout, nonneg_int, positive
from .errors import InvalidParameterError, QuadidError, QuadidWarning, ShapeError, TooShortError

__all__ = [
    "welch",
    "periodogram",
    "spectrogram",
    "binned_spectrogram",
    "amplitude_spectrum",
    "strength",
    "magnitude",
    "peaks",
    "band_rms",
    "filter_advice",
    "cutoff_rule",
    "notch",
    "lowpass",
    "notch_coeffs",
    "lowpass_coeffs",
    "detect_clipping",
    "balance_report",
    "cli_main",
    "StrengthResult",
    "PeaksResult",
    "FilterAdvice",
    "ClippingResult",
    "BalanceReport",
    "BinnedSpectrogram",
]

SCHEMA = "quadid/1"
_NATIVE_WINDOWS = {
    "hann",
    "hanning",
    "han",
    "hamming",
    "hamm",
    "ham",
    "blackman",
    "black",
    "blk",
    "boxcar",
    "box",
    "ones",
    "rect",
    "rectangular",
    "tukey",
    "tuk",
}


# ----------------------------------------------------------------------------------------------
# helpers


def _opt_int(v: Any, name: str, minimum: int = 0) -> Optional[int]:
    if v is None:
        return None
    iv = nonneg_int(v, name)
    if iv < minimum:
        raise InvalidParameterError(f"{name} = {v!r}: must be >= {minimum}")
    return iv


def _req_int(v: Any, name: str, minimum: int = 0) -> int:
    iv = nonneg_int(v, name)
    if iv < minimum:
        raise InvalidParameterError(f"{name} = {v!r}: must be >= {minimum}")
    return iv


def _detrend_name(detrend: Any) -> str:
    if detrend is False or detrend is None:
        return "none"
    if isinstance(detrend, str) and detrend in ("constant", "linear"):
        return detrend
    raise InvalidParameterError(f"detrend = {detrend!r}: must be 'constant', 'linear' or False")


def _onesided(return_onesided: Any) -> None:
    if return_onesided is not True:
        raise InvalidParameterError("return_onesided: only one-sided spectra of real data are provided")


def _signal(x: Any, axis: int, name: str = "x") -> Tuple[np.ndarray, Tuple[int, ...], int]:
    """(rows, outer shape, normalised axis): the data with `axis` moved last, as (channels, N)."""
    arr = as_float_array(x, name)
    if arr.ndim == 0:
        raise ShapeError(f"{name}: expected an array with at least one dimension, got a scalar")
    if not isinstance(axis, (int, np.integer)) or isinstance(axis, bool):
        raise InvalidParameterError(f"axis = {axis!r}: must be an integer")
    if not -arr.ndim <= axis < arr.ndim:
        raise InvalidParameterError(f"axis = {axis}: out of range for an array of {arr.ndim} dimension(s)")
    ax = int(axis) % arr.ndim
    moved = np.moveaxis(arr, ax, -1)
    if moved.shape[-1] == 0:
        raise TooShortError(f"{name}: the signal is empty (length 0 along axis {axis})")
    outer = moved.shape[:-1]
    rows = np.ascontiguousarray(moved.reshape(-1, moved.shape[-1]))
    if rows.shape[0] == 0:
        raise TooShortError(f"{name}: no channels (shape {arr.shape})")
    return rows, outer, ax


def _window_args(window: Any, nperseg: Optional[int], n: int, default_len: int = 256) -> Dict[str, Any]:
    """Keyword arguments of the native call describing the window."""
    if isinstance(window, str) or isinstance(window, tuple):
        name = window[0] if isinstance(window, tuple) and window else window
        param = window[1] if isinstance(window, tuple) and len(window) > 1 else None
        if not isinstance(name, str):
            raise InvalidParameterError(f"window = {window!r}: the first element must be a window name")
        base = name.lower()
        base = base[: -len("_periodic")] if base.endswith("_periodic") else base
        if base in _NATIVE_WINDOWS and (isinstance(window, str) or len(window) <= 2):
            if param is not None:
                param = float(param)
            return {"window": base, "window_param": param}
        # any other scipy window, built by scipy at the length the core will use
        m = nperseg if nperseg is not None else default_len
        m = min(m, n)
        try:
            from scipy.signal import get_window

            vals = get_window(window, m)
        except Exception as exc:  # unknown window names and bad parameters
            raise InvalidParameterError(f"window = {window!r}: {exc}") from None
        return {"window_values": as_float_array(vals, "window", ndim=1)}
    vals = as_float_array(window, "window", ndim=1, min_len=1)
    return {"window_values": vals}


def _warn_clipped(res: Mapping[str, Any], n: int) -> None:
    if res.get("nperseg_clipped"):
        warnings.warn(f"nperseg is greater than the signal length {n}, using nperseg = {n}", QuadidWarning, stacklevel=3)


def _restore(values: np.ndarray, outer: Tuple[int, ...], ax: int) -> np.ndarray:
    """(channels, k) back to the caller's layout with the new axis where `axis` was."""
    out = values.reshape(outer + (values.shape[-1],))
    return np.moveaxis(out, -1, ax)


# ----------------------------------------------------------------------------------------------
# spectra


def welch(
    x,
    fs=1.0,
    window="hann",
    nperseg=None,
    noverlap=None,
    nfft=None,
    detrend="constant",
    return_onesided=True,
    scaling="density",
    axis=-1,
    average="mean",
):
    """Welch power spectral density, as ``scipy.signal.welch``; returns ``(f, Pxx)``.

    ``Pxx`` has the shape of ``x`` with ``axis`` replaced by the ``nfft // 2 + 1`` frequencies.
    Density scaling is in units^2/Hz, spectrum scaling in units^2. Channels and segments are
    computed in parallel.
    """
    fs = positive(fs, "fs")
    _onesided(return_onesided)
    rows, outer, ax = _signal(x, axis)
    n = rows.shape[1]
    nperseg = _opt_int(nperseg, "nperseg", 1)
    kw = _window_args(window, nperseg, n)
    res = _core.vib_welch(
        rows,
        fs,
        nperseg=nperseg,
        noverlap=_opt_int(noverlap, "noverlap"),
        nfft=_opt_int(nfft, "nfft", 1),
        detrend=_detrend_name(detrend),
        scaling=str(scaling),
        average=str(average),
        **kw,
    )
    _warn_clipped(res, n)
    return res["freqs"], _restore(res["pxx"], outer, ax)


def periodogram(x, fs=1.0, window="boxcar", nfft=None, detrend="constant", return_onesided=True, scaling="density", axis=-1):
    """Periodogram, as ``scipy.signal.periodogram``; returns ``(f, Pxx)``."""
    fs = positive(fs, "fs")
    _onesided(return_onesided)
    rows, outer, ax = _signal(x, axis)
    n = rows.shape[1]
    nfft = _opt_int(nfft, "nfft", 1)
    seg = n if nfft is None else min(nfft, n)
    kw = _window_args("boxcar" if window is None else window, seg, n)
    res = _core.vib_periodogram(rows, fs, nfft=nfft, detrend=_detrend_name(detrend), scaling=str(scaling), **kw)
    return res["freqs"], _restore(res["pxx"], outer, ax)


def spectrogram(
    x,
    fs=1.0,
    window=("tukey", 0.25),
    nperseg=None,
    noverlap=None,
    nfft=None,
    detrend="constant",
    return_onesided=True,
    scaling="density",
    axis=-1,
    mode="psd",
):
    """Spectrogram, as ``scipy.signal.spectrogram`` (modes ``psd`` and ``magnitude``).

    Returns ``(f, t, Sxx)``; for ``axis=-1`` ``Sxx`` has shape ``x.shape[:-1] + (len(f), len(t))``;
    ``t`` are segment centres in seconds.
    """
    fs = positive(fs, "fs")
    _onesided(return_onesided)
    rows, outer, ax = _signal(x, axis)
    n = rows.shape[1]
    nperseg = _opt_int(nperseg, "nperseg", 1)
    kw = _window_args(window, nperseg, n)
    res = _core.vib_spectrogram(
        rows,
        fs,
        nperseg=nperseg,
        noverlap=_opt_int(noverlap, "noverlap"),
        nfft=_opt_int(nfft, "nfft", 1),
        detrend=_detrend_name(detrend),
        scaling=str(scaling),
        mode=str(mode),
        **kw,
    )
    _warn_clipped(res, n)
    f, t = res["freqs"], res["times"]
    sxx = res["sxx"].reshape(outer + (len(f), len(t)))
    if ax != len(outer):
        # scipy places the frequency axis where `axis` was and keeps time last
        sxx = np.moveaxis(np.swapaxes(sxx, -1, -2), -1, ax)
    return f, t, sxx


class BinnedSpectrogram:
    """Segment spectra averaged per bin of a second signal (throttle, RPM).

    ``pxx`` is ``(n_bins, n_freqs)`` for a 1-D signal (``(channels, n_bins, n_freqs)`` for 2-D);
    bins without a segment hold NaN and ``counts`` 0.
    """

    def __init__(self, res: Mapping[str, Any], fs: float, by_name: str, outer: Tuple[int, ...]):
        self.freqs = res["freqs"]
        self.edges = res["edges"]
        self.centers = 0.5 * (self.edges[1:] + self.edges[:-1])
        self.counts: np.ndarray = np.asarray(res["counts"], dtype=int)
        nb, nf = len(self.centers), len(self.freqs)
        self.pxx = res["pxx"].reshape(outer + (nb, nf))
        self.segment_by = res["segment_by"]
        self.nperseg = res["nperseg"]
        self.noverlap = res["noverlap"]
        self.fs = fs
        self.by_name = by_name

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "vibration.binned_spectrogram",
            "by": self.by_name,
            "fs": self.fs,
            "nperseg": self.nperseg,
            "noverlap": self.noverlap,
            "freqs": self.freqs.tolist(),
            "edges": self.edges.tolist(),
            "counts": self.counts.tolist(),
            "pxx": np.asarray(np.where(np.isnan(self.pxx), None, self.pxx)).tolist(),
        }

    def summary(self) -> str:
        lines = [f"spectra binned by {self.by_name}: {len(self.centers)} bins, nperseg {self.nperseg}"]
        for i, c in enumerate(self.centers):
            row = self.pxx[..., i, :].reshape(-1, len(self.freqs)).sum(axis=0)
            if self.counts[i] == 0:
                lines.append(f"  {self.by_name} {c:10.4g}: no segment")
                continue
            k = int(np.argmax(row[1:])) + 1
            lines.append(f"  {self.by_name} {c:10.4g}: {self.counts[i]:4d} segments, strongest {self.freqs[k]:8.2f} Hz")
        return "\n".join(lines)


def binned_spectrogram(
    x,
    by,
    fs=1.0,
    bins=10,
    range=None,
    window="hann",
    nperseg=None,
    noverlap=None,
    nfft=None,
    detrend="constant",
    scaling="density",
    by_name="by",
):
    """PSD per bin of ``by`` (same length as ``x``, sampled with it), e.g. throttle or motor RPM.

    Every Welch segment of ``x`` (last axis) is assigned to the bin of the mean of ``by`` over that
    segment; ``bins`` is a count (equal bins over ``range``, default the range of ``by``) or the
    edges. Returns a :class:`BinnedSpectrogram`.
    """
    fs = positive(fs, "fs")
    rows, outer, _ = _signal(x, -1)
    n = rows.shape[1]
    b = as_float_array(by, "by", ndim=1)
    if b.shape[0] != n:
        raise ShapeError(f"by: expected {n} samples (the length of x), got {b.shape[0]}")
    if isinstance(bins, (int, np.integer)) and not isinstance(bins, bool):
        nb = _req_int(bins, "bins", 1)
        lo, hi = (float(b.min()), float(b.max())) if range is None else (float(range[0]), float(range[1]))
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise InvalidParameterError(f"range = {range!r}: must be finite")
        if hi <= lo:
            hi = lo + 1.0 if hi == lo else hi
            if hi <= lo:
                raise InvalidParameterError(f"range = {range!r}: needs lo < hi")
        edges = np.linspace(lo, hi, nb + 1)
    else:
        edges = as_float_array(bins, "bins", ndim=1, min_len=2)
    nperseg = _opt_int(nperseg, "nperseg", 1)
    kw = _window_args(window, nperseg, n)
    res = _core.vib_binned_spectrogram(
        rows,
        b,
        edges,
        fs,
        nperseg=nperseg,
        noverlap=_opt_int(noverlap, "noverlap"),
        nfft=_opt_int(nfft, "nfft", 1),
        detrend=_detrend_name(detrend),
        scaling=str(scaling),
        **kw,
    )
    _warn_clipped(res, n)
    return BinnedSpectrogram(res, fs, str(by_name), outer)


def amplitude_spectrum(x, fs=1.0, window="hann", detrend="constant", axis=-1):
    """Single-sided amplitude spectrum of the whole record (THESIS eq 3.32): returns ``(f, A)``.

    ``A_k = 2 |X_k| / sum(w)`` (DC and Nyquist not doubled), so a sinusoid of amplitude ``a``
    centred on a bin reads ``a`` (in the units of ``x``).
    """
    fs = positive(fs, "fs")
    rows, outer, ax = _signal(x, axis)
    kw = _window_args(window, rows.shape[1], rows.shape[1])
    res = _core.vib_amplitude_spectrum(rows, fs, detrend=_detrend_name(detrend), **kw)
    return res["freqs"], _restore(res["amplitude"], outer, ax)


# ----------------------------------------------------------------------------------------------
# vibration strength


def _acc(acc: Any, name: str = "acc", finite: bool = True) -> np.ndarray:
    """(N, k) float array from an (N, k) array, an (N,) array or a sequence of k 1-D axes."""
    if isinstance(acc, (list, tuple)) and acc and all(isinstance(a, np.ndarray) and a.ndim == 1 for a in acc):
        cols = [as_float_array(a, f"{name}[{i}]", ndim=1, finite=finite) for i, a in enumerate(acc)]
        lens = [c.shape[0] for c in cols]
        if len(set(lens)) > 1:
            raise ShapeError(f"{name}: the axes have different lengths {lens}; they must be equal")
        return np.ascontiguousarray(np.stack(cols, axis=1))
    arr = as_float_array(acc, name, finite=finite)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ShapeError(f"{name}: expected (N, 3) (one row per sample), got shape {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise TooShortError(f"{name}: empty array of shape {arr.shape}")
    return arr


class StrengthResult:
    """Vibration strength per window (THESIS eq 3.33) and its time-domain statistics."""

    t_start: np.ndarray
    mean: np.ndarray
    rms: np.ndarray
    std: np.ndarray
    peak: np.ndarray
    min: np.ndarray
    p2p: np.ndarray
    crest: np.ndarray
    kurtosis: np.ndarray

    _ARRAYS = ("t_start", "mean", "rms", "std", "peak", "min", "p2p", "crest", "kurtosis")

    def __init__(self, res: Mapping[str, Any], fs: float, window: float, remove_mean: bool, n_axes: int):
        self.fs, self.window, self.remove_mean, self.n_axes = fs, window, remove_mean, n_axes
        self.window_len = int(res["window_len"])
        self.n_unused = int(res["n_unused"])
        for k in self._ARRAYS:
            setattr(self, k, res[k])
        #: the thesis' figure: mean of ACC_xyz over all windows
        self.strength = float(res["overall_mean"])
        self.overall_rms = float(res["overall_rms"])
        self.n_windows = len(self.mean)

    def to_dict(self) -> Dict[str, Any]:
        d = {
            "schema": SCHEMA,
            "kind": "vibration.strength",
            "fs": self.fs,
            "window_s": self.window,
            "window_len": self.window_len,
            "remove_mean": self.remove_mean,
            "n_axes": self.n_axes,
            "n_windows": self.n_windows,
            "n_unused": self.n_unused,
            "strength": self.strength,
            "overall_rms": self.overall_rms,
        }
        d["windows"] = {k: np.asarray(getattr(self, k)).tolist() for k in self._ARRAYS}
        return d

    def summary(self, max_rows: int = 12) -> str:
        lines = [
            f"vibration strength ACC_xyz (eq 3.33): {self.strength:.4g}  (RMS {self.overall_rms:.4g}); "
            f"{self.n_windows} window(s) of {self.window:g} s" + ("" if self.remove_mean else ", static component included"),
            f"{'t0 [s]':>8} {'mean':>9} {'rms':>9} {'peak':>9} {'p2p':>9} {'crest':>7} {'kurt':>7}",
        ]
        for i in range(min(self.n_windows, max_rows)):
            lines.append(
                f"{self.t_start[i]:8.2f} {self.mean[i]:9.4g} {self.rms[i]:9.4g} {self.peak[i]:9.4g} "
                f"{self.p2p[i]:9.4g} {self.crest[i]:7.3f} {self.kurtosis[i]:7.3f}"
            )
        if self.n_windows > max_rows:
            lines.append(f"... {self.n_windows - max_rows} more window(s)")
        if self.n_unused:
            lines.append(f"({self.n_unused} trailing sample(s) shorter than a window not used)")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"StrengthResult(strength={self.strength:.4g}, n_windows={self.n_windows})"


def strength(acc, fs, window=5.0, remove_mean=True):
    """Vibration strength ACC_xyz = sqrt(ax^2 + ay^2 + az^2) per window (THESIS eq 3.33).

    ``acc`` is ``(N, 3)`` (one row per sample; any number of axes works) or a sequence of axis
    arrays. Windows are consecutive, ``round(window * fs)`` samples long (5 s as in the thesis);
    a trailing part shorter than a window is not used. With ``remove_mean`` (default) each axis
    has its window mean (gravity, bias) removed first, so the figure is vibration only.
    Per window: mean (the strength), RMS, standard deviation, peak, minimum, peak-to-peak,
    crest factor peak / RMS, and Pearson kurtosis m4 / m2^2 (3 for Gaussian data).
    """
    fs = positive(fs, "fs")
    window = positive(window, "window")
    # NaN/Inf are found by the kernel in its single pass (NonFiniteError with the flat index)
    if in_kernel_layout(acc):
        # Already in the kernel's layout: read in place (no copy of a possibly huge array); the
        # kernel checks finiteness in its pass and keeps the GIL so the array cannot change.
        a, owned = acc, True
    else:
        a, owned = _acc(acc, finite=False), False
    res = _core.vib_strength(a, fs, window=window, remove_mean=bool(remove_mean), caller_owned=owned)
    return StrengthResult(res, fs, window, bool(remove_mean), a.shape[1])


def magnitude(acc):
    """ACC_xyz sample by sample: sqrt of the sum of squares of the axes (no mean removal)."""
    a = _acc(acc)
    return _core.vib_magnitude(np.ascontiguousarray(a.T))


# ----------------------------------------------------------------------------------------------
# peaks


def _spectrum(f: Any, pxx: Any) -> Tuple[np.ndarray, np.ndarray]:
    fa = as_float_array(f, "f", ndim=1, min_len=3)
    pa = as_float_array(pxx, "pxx")
    if pa.ndim != 1:
        raise ShapeError(f"pxx: expected one spectrum (1-D), got shape {pa.shape}; pass one channel or their sum")
    if pa.shape[0] != fa.shape[0]:
        raise ShapeError(f"pxx: expected {fa.shape[0]} values (the length of f), got {pa.shape[0]}")
    return fa, pa


class PeaksResult:
    """Dominant peaks, rotor harmonics and band RMS of one spectrum."""

    def __init__(self, peaks, rotor_hz, rotor_source, harmonics, bands, scaling):
        self.peaks: List[Dict[str, Any]] = peaks
        self.rotor_hz: Optional[float] = rotor_hz
        self.rotor_source: Optional[str] = rotor_source
        self.harmonics: List[Dict[str, Any]] = harmonics
        self.bands: List[Dict[str, Any]] = bands
        self.scaling = scaling

    @property
    def freqs(self) -> np.ndarray:
        return np.array([p["freq"] for p in self.peaks])

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "vibration.peaks",
            "scaling": self.scaling,
            "peaks": self.peaks,
            "rotor_hz": self.rotor_hz,
            "rotor_source": self.rotor_source,
            "harmonics": self.harmonics,
            "bands": self.bands,
        }

    def summary(self) -> str:
        lines = [f"{'freq [Hz]':>10} {'value':>11} {'width [Hz]':>10} {'amplitude':>10} {'snr':>8}"]
        for p in self.peaks:
            lines.append(f"{p['freq']:10.2f} {p['value']:11.4g} {p['width_hz']:10.2f} {p['amplitude']:10.4g} {p['snr']:8.1f}")
        if not self.peaks:
            lines.append("  (no peak above the threshold)")
        if self.rotor_hz is not None:
            lines.append(f"rotor frequency {self.rotor_hz:.2f} Hz ({self.rotor_source}); harmonics:")
            for h in self.harmonics:
                lines.append(
                    f"  {h['order']}x {h['expected_hz']:8.2f} Hz -> {h['freq']:8.2f} Hz, amplitude {h['amplitude']:.4g}, snr {h['snr']:.1f}"
                )
        for b in self.bands:
            lines.append(f"band {b['lo']:g}-{b['hi']:g} Hz: RMS {b['rms']:.4g}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"PeaksResult(freqs={[round(p['freq'], 3) for p in self.peaks]}, rotor_hz={self.rotor_hz})"


def band_rms(f, pxx, lo, hi):
    """RMS in the band ``lo <= f < hi`` from a density spectrum: ``sqrt(sum P_k df)``."""
    fa, pa = _spectrum(f, pxx)
    return float(_core.vib_band_rms(fa, pa, float(lo), float(hi)))


def peaks(
    f,
    pxx,
    n=5,
    min_snr=10.0,
    fmin=None,
    fmax=None,
    rotor_hz=None,
    rpm=None,
    n_harmonics=5,
    estimate_rotor=True,
    bands=None,
    scaling="density",
):
    """Dominant peaks of a one-sided spectrum (from :func:`welch`), rotor harmonics, band RMS.

    A peak must stand ``min_snr`` times above the median of the spectrum in ``[fmin, fmax]``;
    the ``n`` most prominent are returned by decreasing value, each with frequency, value,
    prominence, -3 dB width, power (integral over the main lobe for density scaling) and the
    amplitude ``sqrt(2 power)`` of the equivalent sinusoid. The rotor frequency comes from
    ``rotor_hz``, else ``rpm / 60``, else (``estimate_rotor``) from the harmonic structure of
    the spectrum; its first ``n_harmonics`` harmonics are reported. ``bands`` is a list of
    ``(lo, hi)`` pairs in Hz for band RMS (density scaling only).
    """
    fa, pa = _spectrum(f, pxx)
    n = _opt_int(n, "n", 0)
    nh = _req_int(n_harmonics, "n_harmonics", 0)
    fmin = None if fmin is None else float(fmin)
    fmax = None if fmax is None else float(fmax)
    pk = _core.vib_peaks(fa, pa, max_peaks=n, min_snr=float(min_snr), fmin=fmin, fmax=fmax, scaling=str(scaling))
    source = None
    f0 = None
    if rotor_hz is not None:
        f0, source = positive(rotor_hz, "rotor_hz"), "given"
    elif rpm is not None:
        f0, source = positive(rpm, "rpm") / 60.0, "rpm"
    elif estimate_rotor:
        f0 = _core.vib_estimate_rotor(fa, pa, n=max(nh, 1), min_snr=float(min_snr), fmin=fmin, fmax=fmax, scaling=str(scaling))
        source = "estimated" if f0 is not None else None
    harm = _core.vib_harmonics(fa, pa, f0, n=nh, scaling=str(scaling)) if f0 is not None and nh > 0 else []
    out_bands = []
    for band in bands or []:
        try:
            lo, hi = band
        except (TypeError, ValueError):
            raise InvalidParameterError(f"bands: {band!r} is not a (lo, hi) pair") from None
        if scaling != "density":
            raise InvalidParameterError("bands: band RMS needs a density spectrum (scaling='density')")
        out_bands.append({"lo": float(lo), "hi": float(hi), "rms": float(_core.vib_band_rms(fa, pa, float(lo), float(hi)))})
    return PeaksResult(list(pk), f0, source, list(harm), out_bands, str(scaling))


# ----------------------------------------------------------------------------------------------
# filters


class FilterAdvice:
    """Advised low-pass cut-off and notches for one spectrum."""

    def __init__(self, d: Mapping[str, Any], fs: float, bandwidth: Optional[float]):
        self.lowpass_hz: Optional[float] = d["lowpass_hz"]
        self.rule: Optional[Dict[str, Any]] = d["rule"]
        self.notches: List[Dict[str, Any]] = list(d["notches"])
        self.notes: List[str] = list(d["notes"])
        self.fs = fs
        self.bandwidth = bandwidth

    def apply(self, x, axis=-1):
        """Runs the advised notches and the 2nd-order Butterworth low-pass over ``x``."""
        y = x
        for nt in self.notches:
            y = notch(y, nt["centre_hz"], nt["q"], self.fs, axis=axis)
        if self.lowpass_hz is not None:
            y = lowpass(y, self.lowpass_hz, self.fs, axis=axis)
        return as_float_array(y, "x")

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "vibration.filter_advice",
            "fs": self.fs,
            "bandwidth_hz": self.bandwidth,
            "lowpass_hz": self.lowpass_hz,
            "rule": self.rule,
            "notches": self.notches,
            "notes": self.notes,
        }

    def summary(self) -> str:
        lp = "none" if self.lowpass_hz is None else f"{self.lowpass_hz:.2f} Hz (2nd-order Butterworth)"
        lines = [f"low-pass: {lp}"]
        if self.rule is not None:
            r = self.rule
            lines.append(
                f"THESIS eq 5.2: cut-off > 5 f_max = {r['min_cutoff_hz']:.2f} Hz: {r['above_bandwidth']}; "
                f"fs > cut-off: {r['below_sampling']}; fs / f_max = {r['sampling_ratio']:.1f}"
            )
        for nt in self.notches:
            lines.append(f"notch: centre {nt['centre_hz']:.2f} Hz, width {nt['width_hz']:.2f} Hz, Q {nt['q']:.2f}")
        lines += [f"  - {s}" for s in self.notes]
        return "\n".join(lines)


def filter_advice(
    f=None,
    pxx=None,
    fs=None,
    peaks=None,
    bandwidth=None,
    lowpass_ratio=0.5,
    min_notch_width=None,
    max_notches=3,
    n=5,
    min_snr=10.0,
):
    """Low-pass cut-off and notch advice (see :mod:`quadcore::vibration::filter` notes).

    The low-pass goes to ``lowpass_ratio`` (1/2) times the lowest dominant peak, where a
    2nd-order Butterworth attenuates it by 12.3 dB, but never below ``5 * bandwidth``
    (THESIS eq 5.2, ``bandwidth`` = wanted control bandwidth f_max in Hz). Peaks the low-pass
    leaves within 12 dB get notches (centre = interpolated peak frequency, width = its -3 dB
    width, at least ``min_notch_width``; by default at least two frequency bins and a tenth of
    the centre frequency, i.e. Q <= 10, so that small speed changes stay inside the notch). ``peaks`` may be a :class:`PeaksResult`;
    otherwise they are found in ``(f, pxx)``.
    """
    if fs is None:
        raise InvalidParameterError("fs: the sampling frequency is required")
    fs = positive(fs, "fs")
    bw = None if bandwidth is None else positive(bandwidth, "bandwidth")
    df = None
    if peaks is None:
        if f is None or pxx is None:
            raise InvalidParameterError("filter_advice needs (f, pxx) or peaks")
        fa, pa = _spectrum(f, pxx)
        df = float(fa[1] - fa[0])
        pk = globals()["peaks"](fa, pa, n=n, min_snr=min_snr, estimate_rotor=False).peaks
    elif isinstance(peaks, PeaksResult):
        pk = peaks.peaks
    else:
        pk = list(peaks)
    if f is not None and df is None:
        fa = as_float_array(f, "f", ndim=1, min_len=2)
        df = float(fa[1] - fa[0])
    mnw = (2.0 * df if df is not None else 0.0) if min_notch_width is None else float(min_notch_width)
    relw = 0.1 if min_notch_width is None else 0.0
    try:
        freqs = [float(p["freq"]) for p in pk]
        values = [float(p["value"]) for p in pk]
        # default notch width: at least two bins and a tenth of the centre (Q <= 10)
        widths = [max(float(p.get("width_hz", 0.0)), relw * float(p["freq"])) for p in pk]
    except (TypeError, KeyError):
        raise InvalidParameterError("peaks: expected dicts with 'freq', 'value' and 'width_hz'") from None
    d = _core.vib_filter_advice(
        freqs,
        values,
        widths,
        fs,
        bandwidth=bw,
        lowpass_ratio=float(lowpass_ratio),
        min_notch_width=mnw,
        max_notches=_req_int(max_notches, "max_notches"),
    )
    return FilterAdvice(d, fs, bw)


def cutoff_rule(cutoff, bandwidth, fs):
    """THESIS eq 5.2: ``f_cutoff > 5 f_max`` and ``f_sampling > f_cutoff`` (dict of the checks)."""
    return dict(_core.vib_cutoff_rule(positive(cutoff, "cutoff"), positive(bandwidth, "bandwidth"), positive(fs, "fs")))


def notch_coeffs(f0, q, fs):
    """``(b, a)`` of the notch at ``f0`` Hz, Q = f0 / -3 dB bandwidth (``scipy.signal.iirnotch``)."""
    b, a = _core.vib_notch_coeffs(positive(f0, "f0"), positive(q, "q"), positive(fs, "fs"))
    return np.array(b), np.array(a)


#: Q of the 2nd-order Butterworth low-pass, 1 / sqrt(2).
_BUTTERWORTH_Q = 1.0 / math.sqrt(2.0)


def lowpass_coeffs(cutoff, fs, q=_BUTTERWORTH_Q):
    """``(b, a)`` of the 2nd-order low-pass; the default Q is ``scipy.signal.butter(2, cutoff, fs=fs)``."""
    b, a = _core.vib_lowpass_coeffs(positive(cutoff, "cutoff"), positive(fs, "fs"), positive(q, "q"))
    return np.array(b), np.array(a)


def _sos_filter(x, sos, axis):
    rows, outer, ax = _signal(x, axis)
    y = _core.vib_apply_sos(rows, [list(map(float, s)) for s in sos])
    return _restore(y, outer, ax)


def notch(x, f0, q, fs, axis=-1):
    """Applies the biquad notch (zero initial state; equals ``lfilter(*iirnotch(f0, q, fs), x)``)."""
    b, a = notch_coeffs(f0, q, fs)
    return _sos_filter(x, [np.concatenate([b, a])], axis)


def lowpass(x, cutoff, fs, q=_BUTTERWORTH_Q, axis=-1):
    """Applies the 2nd-order low-pass (zero initial state; Butterworth for the default Q)."""
    b, a = lowpass_coeffs(cutoff, fs, q)
    return _sos_filter(x, [np.concatenate([b, a])], axis)


# ----------------------------------------------------------------------------------------------
# clipping


class ClippingResult:
    """Clipped samples per channel."""

    def __init__(self, channels: List[Dict[str, Any]], limit: Optional[float]):
        self.channels = channels
        self.limit = limit
        self.clipped = any(c["clipped"] for c in channels)
        self.n_clipped = int(sum(c["n_clipped"] for c in channels))

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "vibration.clipping",
            "limit": self.limit,
            "clipped": self.clipped,
            "n_clipped": self.n_clipped,
            "channels": self.channels,
        }

    def summary(self) -> str:
        lines = []
        for c in self.channels:
            lines.append(
                f"channel {c['channel']}: {'CLIPPED' if c['clipped'] else 'ok'}, {c['n_clipped']} sample(s) "
                f"({100 * c['fraction']:.3f} %) at or beyond [{c['lo']:.4g}, {c['hi']:.4g}] in {len(c['runs'])} run(s)"
            )
        return "\n".join(lines)


def detect_clipping(acc, limit=None, rel_tol=1e-9, min_run=3):
    """Accelerometer clipping per axis of ``acc`` (``(N, k)`` or ``(N,)``).

    With ``limit`` (full-scale range in the units of ``acc``) every sample with
    ``|x| >= limit (1 - rel_tol)`` is clipped. Without it the channel's own max/min are the range
    and runs of at least ``min_run`` consecutive samples at an extreme count as clipped.
    """
    a = _acc(acc)
    lim = None if limit is None else positive(limit, "limit")
    mr = _req_int(min_run, "min_run", 1)
    rep = _core.vib_detect_clipping(np.ascontiguousarray(a.T), limit=lim, rel_tol=float(rel_tol), min_run=mr)
    return ClippingResult([dict(c) for c in rep], lim)


# ----------------------------------------------------------------------------------------------
# balancing


class BalanceReport:
    """Vibration strength per motor and condition (THESIS tables 5.9 / 5.10) and changed peaks."""

    def __init__(self, motors, conditions, table, strengths, peak_changes, window, fs):
        self.motors: List[str] = motors
        self.conditions: List[str] = conditions
        #: one row per condition: {"condition", motor: strength..., "total"}
        self.table: List[Dict[str, Any]] = table
        self.strengths: Dict[Tuple[str, str], StrengthResult] = strengths
        #: per motor, peaks matched between the first and last condition
        self.peak_changes: Dict[str, List[Dict[str, Any]]] = peak_changes
        self.window = window
        self.fs = fs

    def value(self, motor: str, condition: str) -> float:
        for row in self.table:
            if row["condition"] == condition:
                return row[motor]
        raise KeyError(condition)

    def change_percent(self) -> Dict[str, float]:
        """100 (last - first) / first per motor and for the total."""
        first, last = self.table[0], self.table[-1]
        return {m: 100.0 * (last[m] - first[m]) / first[m] if first[m] else float("nan") for m in self.motors + ["total"]}

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "vibration.balance_report",
            "window_s": self.window,
            "fs": self.fs,
            "motors": self.motors,
            "conditions": self.conditions,
            "table": self.table,
            "change_percent": self.change_percent(),
            "peak_changes": self.peak_changes,
        }

    def summary(self) -> str:
        w = max(10, *(len(m) + 2 for m in self.motors))
        cw = max(20, *(len(c) + 2 for c in self.conditions))
        head = f"{'Vibration strength':<{cw}}" + "".join(f"{m:>{w}}" for m in self.motors) + f"{'Total':>{w}}"
        lines = [head]
        for row in self.table:
            lines.append(
                f"{row['condition']:<{cw}}" + "".join(f"{row[m]:>{w}.3f}" for m in self.motors) + f"{row['total']:>{w}.3f}"
            )
        ch = self.change_percent()
        lines.append(f"{'change %':<{cw}}" + "".join(f"{ch[m]:>{w}.1f}" for m in self.motors) + f"{ch['total']:>{w}.1f}")
        for m in self.motors:
            pcs = self.peak_changes.get(m, [])
            if pcs:
                lines.append(
                    f"{m}: peaks "
                    + "; ".join(
                        f"{p['freq']:.1f} Hz {p['change_db']:+.1f} dB"
                        if p["change_db"] is not None
                        else f"{p['freq']:.1f} Hz ({p['status']})"
                        for p in pcs
                    )
                )
        return "\n".join(lines)


def _runs(runs: Any) -> List[Tuple[str, str, Any]]:
    if isinstance(runs, Mapping):
        out = []
        for k, v in runs.items():
            if isinstance(k, tuple) and len(k) == 2:
                out.append((str(k[0]), str(k[1]), v))
            elif isinstance(v, Mapping):
                out += [(str(k), str(c), a) for c, a in v.items()]
            else:
                raise InvalidParameterError("runs: a mapping must be {(motor, condition): acc} or {motor: {condition: acc}}")
        return out
    out = []
    for r in runs:
        try:
            m, c, a = r
        except (TypeError, ValueError):
            raise InvalidParameterError("runs: each run must be (motor, condition, acc)") from None
        out.append((str(m), str(c), a))
    return out


def _match_peaks(pa: List[Dict[str, Any]], pb: List[Dict[str, Any]], tol: float) -> List[Dict[str, Any]]:
    out, used = [], set()
    for p in pa:
        j = min((j for j in range(len(pb)) if j not in used), key=lambda j: abs(pb[j]["freq"] - p["freq"]), default=None)
        if j is not None and abs(pb[j]["freq"] - p["freq"]) <= tol:
            used.add(j)
            q = pb[j]
            out.append(
                {
                    "freq": p["freq"],
                    "freq_after": q["freq"],
                    "value_before": p["value"],
                    "value_after": q["value"],
                    "change_db": 10.0 * math.log10(q["value"] / p["value"]) if p["value"] > 0 and q["value"] > 0 else None,
                    "status": "changed",
                }
            )
        else:
            out.append(
                {
                    "freq": p["freq"],
                    "freq_after": None,
                    "value_before": p["value"],
                    "value_after": None,
                    "change_db": None,
                    "status": "gone",
                }
            )
    for j, q in enumerate(pb):
        if j not in used:
            out.append(
                {
                    "freq": q["freq"],
                    "freq_after": q["freq"],
                    "value_before": None,
                    "value_after": q["value"],
                    "change_db": None,
                    "status": "new",
                }
            )
    return sorted(out, key=lambda d: d["freq"])


def balance_report(
    runs, fs, motors=None, conditions=("before", "after"), window=5.0, remove_mean=True, nperseg=1024, n_peaks=5, min_snr=10.0
):
    """Before/after balancing table of THESIS section 5.4 (tables 5.9 and 5.10).

    ``runs`` is a list of ``(motor, condition, acc)``, or ``{motor: {condition: acc}}``, or
    ``{(motor, condition): acc}``, with ``acc`` as for :func:`strength` sampled at ``fs`` Hz.
    Each cell is the mean vibration strength ACC_xyz over ``window``-second windows; "total" is
    the mean over the motors (as in the thesis tables). For every motor the dominant peaks of the
    Welch PSD of ACC_xyz (mean removed) are matched between the first and last condition and
    their change in dB reported. A motor missing from a condition (or from ``motors``) raises
    :class:`~quadid.errors.ShapeError`.
    """
    fs = positive(fs, "fs")
    rl = _runs(runs)
    conds = [str(c) for c in conditions]
    if len(conds) < 2:
        raise InvalidParameterError("conditions: need at least two (e.g. 'before', 'after')")
    seen: Dict[Tuple[str, str], Any] = {}
    for m, c, a in rl:
        if c not in conds:
            raise InvalidParameterError(f"run ({m!r}, {c!r}): condition must be one of {conds}")
        if (m, c) in seen:
            raise InvalidParameterError(f"run ({m!r}, {c!r}) is given twice")
        seen[(m, c)] = a
    labels = list(dict.fromkeys(m for m, _, _ in rl)) if motors is None else [str(m) for m in motors]
    if not labels:
        raise TooShortError("runs: no recording given")
    for m in labels:
        missing = [c for c in conds if (m, c) not in seen]
        if missing:
            err = ShapeError(f"motor {m!r} has no recording for condition(s) {missing}; every motor needs {conds}")
            err.motor, err.missing = m, missing
            raise err
    extra = sorted({m for m, _ in seen} - set(labels))
    if extra:
        raise ShapeError(f"runs for motor(s) {extra} that are not in motors={labels}")
    strengths: Dict[Tuple[str, str], StrengthResult] = {}
    spectra: Dict[Tuple[str, str], List[Dict[str, Any]]] = {}
    dfs = []
    for m in labels:
        for c in conds:
            a = _acc(seen[(m, c)], f"runs[{m!r}, {c!r}]")
            s = strength(a, fs, window=window, remove_mean=remove_mean)
            strengths[(m, c)] = s
            mag = _core.vib_magnitude(np.ascontiguousarray((a - a.mean(axis=0)).T))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", QuadidWarning)
                f, p = welch(mag, fs, nperseg=nperseg)
            dfs.append(f[1] - f[0])
            spectra[(m, c)] = peaks(f, p, n=n_peaks, min_snr=min_snr, estimate_rotor=False).peaks
    table = []
    for c in conds:
        row: Dict[str, Any] = {"condition": c}
        for m in labels:
            row[m] = strengths[(m, c)].strength
        row["total"] = float(np.mean([row[m] for m in labels]))
        table.append(row)
    tol = 3.0 * max(dfs)
    changes = {m: _match_peaks(spectra[(m, conds[0])], spectra[(m, conds[-1])], tol) for m in labels}
    return BalanceReport(labels, conds, table, strengths, changes, window, fs)


# ----------------------------------------------------------------------------------------------
# command line

_TIME = ("time", "t", "timestamp", "time_s")
_AXES = (("ax", "ay", "az"), ("acc_x", "acc_y", "acc_z"), ("accel_x", "accel_y", "accel_z"), ("x", "y", "z"))


def _read_csv(path: str, fs: Optional[float]) -> Tuple[np.ndarray, float]:
    try:
        with open(path, newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise TooShortError(f"{path}: empty file")
            names = [h.strip().lower() for h in header]
            rows = [r for r in reader if r and any(v.strip() for v in r)]
    except OSError as exc:
        raise InvalidParameterError(f"{path}: cannot read ({exc.strerror})") from None
    cols = next((ax for ax in _AXES if all(a in names for a in ax)), None)
    if cols is None:
        raise ShapeError(f"{path}: needs accelerometer columns ax, ay, az (header has {header})")
    try:
        data = np.array([[float(r[names.index(c)]) for c in cols] for r in rows], dtype=float)
        tcol = next((t for t in _TIME if t in names), None)
        t = np.array([float(r[names.index(tcol)]) for r in rows]) if tcol else None
    except (ValueError, IndexError) as exc:
        raise ShapeError(f"{path}: a row is not numeric or is short ({exc})") from None
    if data.shape[0] < 2:
        raise TooShortError(f"{path}: needs at least 2 samples, got {data.shape[0]}")
    if fs is None:
        if t is None:
            raise InvalidParameterError(f"{path}: no time column; give --fs")
        dt = np.diff(t)
        if not np.all(np.isfinite(dt)) or np.any(dt <= 0):
            raise ShapeError(f"{path}: time stamps must be finite and increasing")
        fs = 1.0 / float(np.median(dt))
    return data, fs


def _file_report(data: np.ndarray, fs: float, args) -> Dict[str, Any]:
    s = strength(data, fs, window=min(args.window, data.shape[0] / fs))
    mag = magnitude(data - data.mean(axis=0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QuadidWarning)
        f, p = welch(mag, fs, nperseg=args.nperseg)
    pk = peaks(f, p, n=args.peaks, min_snr=args.min_snr, rotor_hz=args.rotor_hz, rpm=args.rpm)
    adv = filter_advice(f, p, fs=fs, peaks=pk, bandwidth=args.bandwidth)
    clip = detect_clipping(data, limit=args.limit)
    return {"fs": fs, "n_samples": int(data.shape[0]), "strength": s, "peaks": pk, "advice": adv, "clipping": clip}


def cli_main(argv: Optional[Sequence[str]] = None) -> int:
    """``quadid vibration FILE...``: strength, peaks, filter advice and clipping per CSV file;
    a balancing table when the files are labelled ``MOTOR:CONDITION=PATH``. Exit code 0 on
    success, 2 on bad input (one-line reason on stderr)."""
    ap = argparse.ArgumentParser(
        prog="quadid vibration",
        description="Vibration analysis of accelerometer CSV files "
        "(columns time, ax, ay, az). Label files MOTOR:CONDITION=PATH for a balancing report.",
    )
    ap.add_argument("files", nargs="+", metavar="FILE")
    ap.add_argument("--fs", type=float, default=None, help="sampling rate [Hz] (default: from the time column)")
    ap.add_argument("--window", type=float, default=5.0, help="strength window [s] (default 5)")
    ap.add_argument("--nperseg", type=int, default=1024, help="Welch segment length (default 1024)")
    ap.add_argument("--peaks", type=int, default=5, help="number of peaks (default 5)")
    ap.add_argument("--min-snr", type=float, default=10.0, help="peak threshold over the median (default 10)")
    ap.add_argument("--rotor-hz", type=float, default=None, help="rotor frequency [Hz] for harmonics")
    ap.add_argument("--rpm", type=float, default=None, help="rotor speed [rpm] for harmonics")
    ap.add_argument("--bandwidth", type=float, default=None, help="control bandwidth f_max [Hz] for THESIS eq 5.2")
    ap.add_argument("--limit", type=float, default=None, help="accelerometer full-scale range for clipping")
    ap.add_argument("--conditions", default="before,after", help="condition order of a balancing report")
    ap.add_argument("--json", action="store_true", help="machine-readable output")
    try:
        args = ap.parse_args(list(argv) if argv is not None else None)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        labelled = ["=" in f and ":" in f.split("=", 1)[0] for f in args.files]
        if any(labelled) and not all(labelled):
            raise InvalidParameterError("either every FILE is labelled MOTOR:CONDITION=PATH or none is")
        if all(labelled):
            runs, fss = [], []
            for spec in args.files:
                lab, path = spec.split("=", 1)
                motor, cond = lab.split(":", 1)
                data, fs = _read_csv(path, args.fs)
                runs.append((motor, cond, data))
                fss.append(fs)
            if max(fss) - min(fss) > 1e-3 * max(fss):
                raise InvalidParameterError(f"the files have different sampling rates {sorted(set(round(v, 3) for v in fss))}")
            rep = balance_report(
                runs,
                fss[0],
                conditions=[c.strip() for c in args.conditions.split(",")],
                window=args.window,
                nperseg=args.nperseg,
                n_peaks=args.peaks,
                min_snr=args.min_snr,
            )
            if args.json:
                print(json.dumps(rep.to_dict(), indent=2, default=float))
            else:
                print(rep.summary())
            return 0
        out = []
        for path in args.files:
            r = _file_report(*_read_csv(path, args.fs), args)
            out.append((path, r))
        if args.json:
            print(
                json.dumps(
                    {
                        "schema": SCHEMA,
                        "kind": "vibration.cli",
                        "files": [
                            {
                                "path": p,
                                "fs": r["fs"],
                                "n_samples": r["n_samples"],
                                "strength": r["strength"].to_dict(),
                                "peaks": r["peaks"].to_dict(),
                                "advice": r["advice"].to_dict(),
                                "clipping": r["clipping"].to_dict(),
                            }
                            for p, r in out
                        ],
                    },
                    indent=2,
                    default=float,
                )
            )
        else:
            for p, r in out:
                print(f"== {p}: {r['n_samples']} samples at {r['fs']:.2f} Hz")
                print(r["strength"].summary())
                print("dominant peaks of ACC_xyz:")
                print(r["peaks"].summary())
                print(r["advice"].summary())
                print(r["clipping"].summary())
        return 0
    except QuadidError as exc:
        print(f"quadid vibration: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
