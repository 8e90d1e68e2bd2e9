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

Units: ``welch`` / ``periodogram`` / ``spectrogram`` with ``scaling="density"`` are in
units^2/Hz (the units of ``x`` squared per hertz), ``scaling="spectrum"`` in units^2;
``amplitude_spectrum`` and ``spectrogram(mode="magnitude")`` in units of ``x``; frequencies in Hz.

Limits (checked before anything is allocated, :class:`~quadid.errors.ResourceLimitError`):
``nperseg``, ``nfft`` and window lengths at most :data:`MAX_FFT_LEN` (2**26); numbers of peaks,
harmonics and notches at most :data:`MAX_LINES` (10 000); ``bins`` at most :data:`MAX_BINS`
(100 000). Finite input gives finite output: sums and squares are formed on data scaled by a
power of two (exact), and a figure that itself exceeds the float64 range is refused with an
error naming the argument.

Vibration band and advice floor (see ``CONVENTIONS.md``): rotor lines and the peaks that drive
filter advice are sought at or above ``fmin`` = :data:`VIBRATION_FMIN_HZ` (20 Hz) unless the
caller lowers it, so slow manoeuvres, drift and the control loop's own motion are never taken
for vibration; every line a function reports (peaks, rotor estimate, harmonics) lies inside
its ``[fmin, fmax]``. An advised low-pass cut-off is never below ``5 f_max`` (THESIS eq 5.2),
``f_max`` the flight-control bandwidth, :data:`DEFAULT_BANDWIDTH_HZ` = 7 Hz (the thesis'
attitude loop) unless given, i.e. a default floor of 35 Hz.

Vibration strength (THESIS eq 3.33) is ``ACC_xyz = sqrt(ax^2 + ay^2 + az^2)``, evaluated on
consecutive 5 s windows (:func:`strength`). Peaks, harmonics of the rotor frequency and band
RMS come from :func:`peaks`; :func:`filter_advice` proposes a low-pass cut-off and notches
(THESIS eq 5.2: ``f_cutoff > 5 f_max`` and ``f_sampling > f_cutoff``); :func:`notch` and
:func:`lowpass` apply biquads so the effect can be seen; :func:`detect_clipping` finds
saturated accelerometer samples; :func:`balance_report` builds the before/after table of
THESIS section 5.4.

CSV input of the command line (``quadid vibration FILE...``): UTF-8 text, comma-separated, a
header row naming the columns; ``ax, ay, az`` (accelerometer, any unit; ``acc_x``/``accel_x``
and ``x, y, z`` are accepted too) and either ``time`` (seconds; ``t``, ``timestamp``, ``time_s``
also) or ``--fs``. Binary logs (PX4 ULog, Betaflight blackbox, ...) are recognised and refused
with exit code 2 and one line saying what was found. A FILE written as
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
from .errors import (
    InvalidParameterError,
    LogFormatError,
    QuadidError,
    QuadidWarning,
    ResourceLimitError,
    ShapeError,
    TooShortError,
)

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
    "VIBRATION_FMIN_HZ",
    "DEFAULT_BANDWIDTH_HZ",
    "MAX_FFT_LEN",
    "MAX_LINES",
    "MAX_BINS",
]


def __dir__() -> List[str]:
    return sorted(__all__)


#: Lower edge of the vibration band [Hz]: rotor lines and the peaks behind filter advice are
#: sought at or above it unless the caller lowers ``fmin``.
VIBRATION_FMIN_HZ = 20.0
#: Flight-control bandwidth f_max [Hz] assumed when none is given (THESIS: about 7 Hz); the
#: advised cut-off is never below 5 f_max (eq 5.2), 35 Hz by default.
DEFAULT_BANDWIDTH_HZ = 7.0
#: Largest nperseg / nfft / window length (as the native core's MAX_FFT_LEN).
MAX_FFT_LEN = 2**26
#: Largest number of peaks, harmonics or notches asked for.
MAX_LINES = 10_000
#: Largest number of bins of :func:`binned_spectrogram`.
MAX_BINS = 100_000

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


def _limit_error(name: str, value: int, limit: int) -> ResourceLimitError:
    err = ResourceLimitError(f"{name} = {value}: exceeds the limit {limit}")
    err.what, err.requested, err.limit = name, value, limit
    return err


def _opt_int(v: Any, name: str, minimum: int = 0, limit: int = MAX_FFT_LEN) -> Optional[int]:
    if v is None:
        return None
    return _req_int(v, name, minimum, limit)


def _req_int(v: Any, name: str, minimum: int = 0, limit: int = MAX_LINES) -> int:
    """An integer size in [minimum, limit]; above the limit a ResourceLimitError."""
    iv = nonneg_int(v, name)
    if iv < minimum:
        raise InvalidParameterError(f"{name} = {v!r}: must be >= {minimum}")
    if iv > limit:
        raise _limit_error(name, iv, limit)
    return iv


def _float(v: Any, name: str) -> float:
    """A real number (finiteness and domain are checked by the callee)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(f"{name} = {v!r}: must be a real number")
    return float(v)


def _opt_float(v: Any, name: str) -> Optional[float]:
    if v is None:
        return None
    x = _float(v, name)
    if not math.isfinite(x):
        raise InvalidParameterError(f"{name} = {v!r}: must be finite")
    return x


def _mapping(d: Any, keys: Sequence[str], name: str) -> Mapping[str, Any]:
    """A result's raw mapping (as the native core returns it) with the keys it needs."""
    if not isinstance(d, Mapping):
        raise InvalidParameterError(f"{name}: expected a mapping with keys {list(keys)}, got {type(d).__name__}")
    missing = [k for k in keys if k not in d]
    if missing:
        raise InvalidParameterError(f"{name}: missing key(s) {missing}")
    return d


def _dict_list(v: Any, name: str) -> List[Dict[str, Any]]:
    if not isinstance(v, (list, tuple)) or not all(isinstance(x, Mapping) for x in v):
        raise InvalidParameterError(f"{name}: expected a list of dicts, got {type(v).__name__}")
    return [dict(x) for x in v]


def _str(v: Any, name: str) -> str:
    if not isinstance(v, str):
        raise InvalidParameterError(f"{name} = {v!r}: must be a string")
    return v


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
                param = _opt_float(param, "window parameter")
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
    x: Any,
    fs: float = 1.0,
    window: Any = "hann",
    nperseg: Optional[int] = None,
    noverlap: Optional[int] = None,
    nfft: Optional[int] = None,
    detrend: Any = "constant",
    return_onesided: bool = True,
    scaling: str = "density",
    axis: int = -1,
    average: str = "mean",
) -> Tuple[np.ndarray, np.ndarray]:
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
        scaling=_str(scaling, "scaling"),
        average=_str(average, "average"),
        **kw,
    )
    _warn_clipped(res, n)
    return res["freqs"], _restore(res["pxx"], outer, ax)


def periodogram(
    x: Any,
    fs: float = 1.0,
    window: Any = "boxcar",
    nfft: Optional[int] = None,
    detrend: Any = "constant",
    return_onesided: bool = True,
    scaling: str = "density",
    axis: int = -1,
) -> Tuple[np.ndarray, np.ndarray]:
    """Periodogram, as ``scipy.signal.periodogram``; returns ``(f, Pxx)``."""
    fs = positive(fs, "fs")
    _onesided(return_onesided)
    rows, outer, ax = _signal(x, axis)
    n = rows.shape[1]
    nfft = _opt_int(nfft, "nfft", 1)
    seg = n if nfft is None else min(nfft, n)
    kw = _window_args("boxcar" if window is None else window, seg, n)
    res = _core.vib_periodogram(rows, fs, nfft=nfft, detrend=_detrend_name(detrend), scaling=_str(scaling, "scaling"), **kw)
    return res["freqs"], _restore(res["pxx"], outer, ax)


def spectrogram(
    x: Any,
    fs: float = 1.0,
    window: Any = ("tukey", 0.25),
    nperseg: Optional[int] = None,
    noverlap: Optional[int] = None,
    nfft: Optional[int] = None,
    detrend: Any = "constant",
    return_onesided: bool = True,
    scaling: str = "density",
    axis: int = -1,
    mode: str = "psd",
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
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
        scaling=_str(scaling, "scaling"),
        mode=_str(mode, "mode"),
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
        res = _mapping(res, ("freqs", "edges", "counts", "pxx", "segment_by", "nperseg", "noverlap"), "res")
        fs = positive(fs, "fs")
        if not isinstance(outer, tuple) or not all(isinstance(k, (int, np.integer)) and k >= 0 for k in outer):
            raise InvalidParameterError(f"outer = {outer!r}: expected a tuple of dimensions")
        self.freqs = as_float_array(res["freqs"], "res['freqs']", ndim=1, max_abs=None)
        self.edges = as_float_array(res["edges"], "res['edges']", ndim=1, min_len=2, max_abs=None)
        self.centers = 0.5 * (self.edges[1:] + self.edges[:-1])
        self.counts: np.ndarray = np.asarray(res["counts"], dtype=int)
        nb, nf = len(self.centers), len(self.freqs)
        pxx = as_float_array(res["pxx"], "res['pxx']", finite=False, max_abs=None)
        if pxx.size != int(np.prod(outer + (nb, nf))) or self.counts.shape != (nb,):
            raise ShapeError(f"res['pxx']: expected {outer + (nb, nf)} values and {nb} counts")
        #: NaN where a bin has no segment (counts 0), as documented
        self.pxx = pxx.reshape(outer + (nb, nf))
        self.segment_by = res["segment_by"]
        self.nperseg = res["nperseg"]
        self.noverlap = res["noverlap"]
        self.fs = fs
        self.by_name = by_name

    def plot(self, ax: Any = None) -> Any:
        """Mean spectrum per bin in dB (see :func:`quadid.plot.binned_spectrogram`); returns the axes."""
        from . import plot

        return plot.binned_spectrogram(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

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
            "pxx": self._pxx_json(),
        }

    def _pxx_json(self) -> Any:
        """pxx as nested lists, None for the NaN of empty bins (JSON has no NaN)."""
        out = self.pxx.astype(object)
        out[np.isnan(self.pxx)] = None
        return out.tolist()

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

    def __repr__(self) -> str:
        return (
            f"BinnedSpectrogram(by={self.by_name!r}, n_bins={len(self.centers)}, n_freqs={len(self.freqs)}, "
            f"nperseg={self.nperseg}, segments={int(self.counts.sum())})"
        )


def binned_spectrogram(
    x: Any,
    by: Any,
    fs: float = 1.0,
    bins: Any = 10,
    range: Optional[Tuple[float, float]] = None,
    window: Any = "hann",
    nperseg: Optional[int] = None,
    noverlap: Optional[int] = None,
    nfft: Optional[int] = None,
    detrend: Any = "constant",
    scaling: str = "density",
    by_name: str = "by",
) -> BinnedSpectrogram:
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
        nb = _req_int(bins, "bins", 1, MAX_BINS)
        if range is None:
            lo, hi = float(b.min()), float(b.max())
        else:
            try:
                r0, r1 = range
            except (TypeError, ValueError):
                raise InvalidParameterError(f"range = {range!r}: expected a (lo, hi) pair") from None
            lo, hi = _float(r0, "range[0]"), _float(r1, "range[1]")
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise InvalidParameterError(f"range = {range!r}: must be finite")
        if hi <= lo:
            hi = lo + 1.0 if hi == lo else hi
            if hi <= lo:
                raise InvalidParameterError(f"range = {range!r}: needs lo < hi")
        edges = np.linspace(lo, hi, nb + 1)
    else:
        edges = as_float_array(bins, "bins", ndim=1, min_len=2)
        if edges.shape[0] > MAX_BINS + 1:
            raise _limit_error("bins (number of edges - 1)", edges.shape[0] - 1, MAX_BINS)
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
        scaling=_str(scaling, "scaling"),
        **kw,
    )
    _warn_clipped(res, n)
    return BinnedSpectrogram(res, fs, str(by_name), outer)


def amplitude_spectrum(
    x: Any, fs: float = 1.0, window: Any = "hann", detrend: Any = "constant", axis: int = -1
) -> Tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum of the whole record (THESIS eq 3.32): returns ``(f, A)``.

    ``A_k = 2 |X_k| / sum(w)`` (DC and Nyquist not doubled), so a sinusoid of amplitude ``a``
    centred on a bin reads ``a`` (in the units of ``x``).
    """
    fs = positive(fs, "fs")
    rows, outer, ax = _signal(x, axis)
    if rows.shape[1] > MAX_FFT_LEN:
        raise _limit_error("x (length: the FFT length of the amplitude spectrum)", rows.shape[1], MAX_FFT_LEN)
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
        res = _mapping(res, ("window_len", "n_unused", "overall_mean", "overall_rms") + self._ARRAYS, "res")
        self.fs, self.window = positive(fs, "fs"), positive(window, "window")
        self.remove_mean, self.n_axes = bool(remove_mean), _req_int(n_axes, "n_axes", 1, 2**31)
        self.window_len = nonneg_int(res["window_len"], "res['window_len']")
        self.n_unused = nonneg_int(res["n_unused"], "res['n_unused']")
        for k in self._ARRAYS:
            setattr(self, k, as_float_array(res[k], f"res[{k!r}]", ndim=1, max_abs=None))
        for k in ("overall_mean", "overall_rms"):
            if not math.isfinite(_float(res[k], f"res[{k!r}]")):
                raise InvalidParameterError(f"res[{k!r}] = {res[k]!r}: must be finite")
        #: the thesis' figure: mean of ACC_xyz over all windows
        self.strength = float(res["overall_mean"])
        self.overall_rms = float(res["overall_rms"])
        self.n_windows = len(self.mean)

    def plot(self, ax: Any = None) -> Any:
        """Vibration strength per window (see :func:`quadid.plot.strength`); returns the axes."""
        from . import plot

        return plot.strength(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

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
        max_rows = _req_int(max_rows, "max_rows", 0, 2**31)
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


def strength(acc: Any, fs: float, window: float = 5.0, remove_mean: bool = True) -> StrengthResult:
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
    if not isinstance(remove_mean, (bool, np.bool_)):
        raise InvalidParameterError(f"remove_mean = {remove_mean!r}: must be True or False")
    # NaN/Inf are found by the kernel in its single pass (NonFiniteError with the flat index)
    if in_kernel_layout(acc):
        # Already in the kernel's layout: read in place (no copy of a possibly huge array); the
        # kernel checks finiteness in its pass and keeps the GIL so the array cannot change.
        a, owned = acc, True
    else:
        a, owned = _acc(acc, finite=False), False
    res = _core.vib_strength(a, fs, window=window, remove_mean=bool(remove_mean), caller_owned=owned)
    return StrengthResult(res, fs, window, bool(remove_mean), a.shape[1])


def magnitude(acc: Any) -> np.ndarray:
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
    """Dominant peaks, rotor harmonics and band RMS of one spectrum, all inside ``[fmin, fmax]``."""

    def __init__(
        self,
        peaks: List[Dict[str, Any]],
        rotor_hz: Optional[float],
        rotor_source: Optional[str],
        harmonics: List[Dict[str, Any]],
        bands: List[Dict[str, Any]],
        scaling: str,
        fmin: Optional[float] = None,
        fmax: Optional[float] = None,
        min_snr: float = 10.0,
        rotor_searched: bool = False,
    ):
        self.peaks: List[Dict[str, Any]] = _dict_list(peaks, "peaks")
        self.rotor_hz: Optional[float] = None if rotor_hz is None else positive(rotor_hz, "rotor_hz")
        if rotor_source is not None and not isinstance(rotor_source, str):
            raise InvalidParameterError(f"rotor_source = {rotor_source!r}: must be a string or None")
        self.rotor_source: Optional[str] = rotor_source
        self.harmonics: List[Dict[str, Any]] = _dict_list(harmonics, "harmonics")
        self.bands: List[Dict[str, Any]] = _dict_list(bands, "bands")
        self.scaling = _str(scaling, "scaling")
        #: the searched band [Hz] (None: open end)
        self.fmin, self.fmax = _opt_float(fmin, "fmin"), _opt_float(fmax, "fmax")
        self.min_snr = _float(min_snr, "min_snr")
        if not (math.isfinite(self.min_snr) and self.min_snr >= 0):
            raise InvalidParameterError(f"min_snr = {min_snr!r}: must be finite and >= 0")
        #: True when the rotor frequency was sought in the spectrum (and possibly not found)
        self.rotor_searched = bool(rotor_searched)

    @property
    def freqs(self) -> np.ndarray:
        return np.array([p["freq"] for p in self.peaks])

    def _band(self) -> str:
        lo = "0" if self.fmin is None else f"{self.fmin:g}"
        hi = "Nyquist" if self.fmax is None else f"{self.fmax:g}"
        return f"{lo}-{hi} Hz"

    def plot(self, freqs: Any, psd: Any, ax: Any = None) -> Any:
        """The spectrum ``(freqs, psd)`` the peaks were found in, peaks marked (see :func:`quadid.plot.spectrum`); returns the axes."""
        from . import plot

        return plot.spectrum(freqs, psd, peaks=self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "vibration.peaks",
            "scaling": self.scaling,
            "fmin_hz": self.fmin,
            "fmax_hz": self.fmax,
            "min_snr": self.min_snr,
            "peaks": self.peaks,
            "rotor_hz": self.rotor_hz,
            "rotor_source": self.rotor_source,
            "harmonics": self.harmonics,
            "bands": self.bands,
        }

    def summary(self) -> str:
        band = self._band()
        lines = [f"peaks in {band} (min snr {self.min_snr:g}):"]
        lines.append(f"{'freq [Hz]':>10} {'value':>11} {'width [Hz]':>10} {'amplitude':>10} {'snr':>9}")
        for p in self.peaks:
            lines.append(f"{p['freq']:10.2f} {p['value']:11.4g} {p['width_hz']:10.2f} {p['amplitude']:10.4g} {p['snr']:9.3g}")
        if not self.peaks:
            lines.append("  (no peak above the threshold in the band)")
        if self.rotor_hz is not None:
            lines.append(f"rotor frequency {self.rotor_hz:.2f} Hz ({self.rotor_source}); harmonics in the band:")
            if self.harmonics:
                lines.append(f"  {'order':>5} {'expected [Hz]':>13} {'found [Hz]':>10} {'amplitude':>10} {'snr':>9}  line")
                for h in self.harmonics:
                    seen = "yes" if h["snr"] >= self.min_snr else "no (below min snr)"
                    lines.append(
                        f"  {h['order']:>4}x {h['expected_hz']:13.2f} {h['freq']:10.2f} {h['amplitude']:10.4g} {h['snr']:9.3g}  {seen}"
                    )
            else:
                lines.append("  (none: no harmonic falls inside the band)")
        elif self.rotor_searched:
            lines.append(f"no rotor line found in {band}")
        for b in self.bands:
            lines.append(f"band {b['lo']:g}-{b['hi']:g} Hz: RMS {b['rms']:.4g}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (
            f"PeaksResult(freqs={[round(p['freq'], 3) for p in self.peaks]}, rotor_hz={self.rotor_hz}, "
            f"rotor_source={self.rotor_source!r}, harmonics={len(self.harmonics)}, fmin={self.fmin}, fmax={self.fmax})"
        )


def band_rms(f: Any, pxx: Any, lo: float, hi: float) -> float:
    """RMS in the band ``lo <= f < hi`` from a density spectrum: ``sqrt(sum P_k df)``."""
    fa, pa = _spectrum(f, pxx)
    return float(_core.vib_band_rms(fa, pa, _float(lo, "lo"), _float(hi, "hi")))


def _check_band(fa: np.ndarray, fmin: Optional[float], fmax: Optional[float]) -> None:
    """At least 3 bins in [fmin, fmax], with a message that says how to lower the band."""
    if fmin is not None and fmin < 0:
        raise InvalidParameterError(f"fmin = {fmin}: must be >= 0 Hz")
    if fmin is not None and fmax is not None and fmax <= fmin:
        raise InvalidParameterError(f"fmax = {fmax}: must be above fmin = {fmin} Hz")
    sel = np.ones(fa.shape, bool)
    if fmin is not None:
        sel &= fa >= fmin
    if fmax is not None:
        sel &= fa <= fmax
    k = int(sel.sum())
    if k < 3:
        raise InvalidParameterError(
            f"fmin = {fmin}, fmax = {fmax}: the band holds {k} bin(s) of the spectrum ({fa[0]:g}-{fa[-1]:g} Hz), "
            f"at least 3 are needed (the vibration band starts at fmin = {VIBRATION_FMIN_HZ:g} Hz by default; "
            "lower fmin for slowly sampled data)"
        )


def peaks(
    f: Any,
    pxx: Any,
    n: int = 5,
    min_snr: float = 10.0,
    fmin: Optional[float] = VIBRATION_FMIN_HZ,
    fmax: Optional[float] = None,
    rotor_hz: Optional[float] = None,
    rpm: Optional[float] = None,
    n_harmonics: int = 5,
    estimate_rotor: bool = True,
    bands: Optional[Sequence[Tuple[float, float]]] = None,
    scaling: str = "density",
) -> PeaksResult:
    """Dominant peaks of a one-sided spectrum (from :func:`welch`), rotor harmonics, band RMS.

    Only the band ``[fmin, fmax]`` Hz is searched; ``fmin`` defaults to
    :data:`VIBRATION_FMIN_HZ` (20 Hz: rotor lines lie above it, slow manoeuvres and drift
    below), ``fmin=None`` or ``0`` searches from 0 Hz, ``fmax=None`` up to the last frequency.
    Every line reported lies in the band: the peaks, the estimated rotor frequency and the
    harmonics (expected frequency and the bin found for it).

    A peak must stand ``min_snr`` times above the median of the spectrum in the band; the ``n``
    (at most :data:`MAX_LINES`) most prominent are returned by decreasing value, each with
    frequency, value, prominence, -3 dB width, power (integral over the main lobe for density
    scaling) and the amplitude ``sqrt(2 power)`` of the equivalent sinusoid. The rotor
    frequency comes from ``rotor_hz``, else ``rpm / 60``, else (``estimate_rotor``) from the
    harmonic structure of the spectrum in the band (``rotor_hz is None`` and the summary says
    "no rotor line found" when the band holds none, e.g. motors off). Its harmonics of order
    1..``n_harmonics`` that fall in the band are reported. ``bands`` is a list of ``(lo, hi)``
    pairs in Hz for band RMS (density scaling only).
    """
    fa, pa = _spectrum(f, pxx)
    n = _req_int(n, "n", 0)
    nh = _req_int(n_harmonics, "n_harmonics", 0)
    fmin = _opt_float(fmin, "fmin")
    fmax = _opt_float(fmax, "fmax")
    if fmin == 0.0:
        fmin = None
    _check_band(fa, fmin, fmax)
    snr = _float(min_snr, "min_snr")
    scaling = _str(scaling, "scaling")
    pk = _core.vib_peaks(fa, pa, max_peaks=n, min_snr=snr, fmin=fmin, fmax=fmax, scaling=scaling)
    source = None
    f0 = None
    if rotor_hz is not None:
        f0, source = positive(rotor_hz, "rotor_hz"), "given"
    elif rpm is not None:
        f0, source = positive(rpm, "rpm") / 60.0, "rpm"
    elif estimate_rotor:
        f0 = _core.vib_estimate_rotor(fa, pa, n=max(nh, 1), min_snr=snr, fmin=fmin, fmax=fmax, scaling=scaling)
        source = "estimated" if f0 is not None else None
    harm = _core.vib_harmonics(fa, pa, f0, n=nh, scaling=scaling, fmin=fmin, fmax=fmax) if f0 is not None and nh > 0 else []
    out_bands = []
    for band in bands or []:
        try:
            lo, hi = band
        except (TypeError, ValueError):
            raise InvalidParameterError(f"bands: {band!r} is not a (lo, hi) pair") from None
        if scaling != "density":
            raise InvalidParameterError("bands: band RMS needs a density spectrum (scaling='density')")
        lo, hi = _float(lo, "bands lo"), _float(hi, "bands hi")
        out_bands.append({"lo": lo, "hi": hi, "rms": float(_core.vib_band_rms(fa, pa, lo, hi))})
    searched = rotor_hz is None and rpm is None and bool(estimate_rotor)
    return PeaksResult(list(pk), f0, source, list(harm), out_bands, scaling, fmin, fmax, snr, searched)


# ----------------------------------------------------------------------------------------------
# filters


class FilterAdvice:
    """Advised low-pass cut-off and notches for one spectrum.

    ``lowpass_hz`` is never below ``floor_hz`` = 5 x ``bandwidth`` (THESIS eq 5.2); it is None
    when the spectrum has no vibration line in the band (nothing to place it by) or when no
    cut-off between the floor and Nyquist exists.
    """

    def __init__(
        self, d: Mapping[str, Any], fs: float, bandwidth: float, fmin: Optional[float] = None, fmax: Optional[float] = None
    ):
        d = _mapping(d, ("lowpass_hz", "rule", "notches", "notes"), "d")
        self.fs = positive(fs, "fs")
        self.bandwidth = positive(bandwidth, "bandwidth")
        self.lowpass_hz: Optional[float] = None if d["lowpass_hz"] is None else positive(d["lowpass_hz"], "d['lowpass_hz']")
        self.rule: Optional[Dict[str, Any]] = None if d["rule"] is None else dict(_mapping(d["rule"], ("ok",), "d['rule']"))
        self.notches: List[Dict[str, Any]] = _dict_list(d["notches"], "d['notches']")
        if not isinstance(d["notes"], (list, tuple)):
            raise InvalidParameterError("d['notes']: expected a list of strings")
        self.notes: List[str] = [str(x) for x in d["notes"]]
        #: the lowest cut-off advice may propose: 5 f_max [Hz]
        self.floor_hz = 5.0 * self.bandwidth
        if not math.isfinite(self.floor_hz):
            raise InvalidParameterError(f"bandwidth = {bandwidth!r}: 5 x bandwidth exceeds the float64 range")
        self.fmin, self.fmax = _opt_float(fmin, "fmin"), _opt_float(fmax, "fmax")

    def apply(self, x: Any, axis: int = -1) -> np.ndarray:
        """Runs the advised notches and the 2nd-order Butterworth low-pass over ``x``."""
        y = x
        for nt in self.notches:
            y = notch(y, nt["centre_hz"], nt["q"], self.fs, axis=axis)
        if self.lowpass_hz is not None:
            y = lowpass(y, self.lowpass_hz, self.fs, axis=axis)
        return as_float_array(y, "x")

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": SCHEMA,
            "kind": "vibration.filter_advice",
            "fs": self.fs,
            "bandwidth_hz": self.bandwidth,
            "floor_hz": self.floor_hz,
            "fmin_hz": self.fmin,
            "fmax_hz": self.fmax,
            "lowpass_hz": self.lowpass_hz,
            "rule": self.rule,
            "notches": self.notches,
            "notes": self.notes,
        }

    def summary(self) -> str:
        lp = "none advised" if self.lowpass_hz is None else f"{self.lowpass_hz:.2f} Hz (2nd-order Butterworth)"
        lines = [f"low-pass: {lp}"]
        lines.append(
            f"control bandwidth f_max {self.bandwidth:g} Hz: cut-off floor 5 x f_max = {self.floor_hz:.2f} Hz (THESIS eq 5.2)"
        )
        if self.rule is not None:
            r = self.rule
            ok = "yes" if r["ok"] else "NO"
            lines.append(
                f"check: cut-off {self.lowpass_hz:.2f} Hz >= {r['min_cutoff_hz']:.2f} Hz and below fs/2 = {self.fs / 2:.2f} Hz: "
                f"{ok}; fs / f_max = {r['sampling_ratio']:.1f}"
            )
        for nt in self.notches:
            lines.append(f"notch: centre {nt['centre_hz']:.2f} Hz, width {nt['width_hz']:.2f} Hz, Q {nt['q']:.2f}")
        lines += [f"  - {s}" for s in self.notes]
        return "\n".join(lines)

    def __repr__(self) -> str:
        lp = None if self.lowpass_hz is None else round(self.lowpass_hz, 3)
        return (
            f"FilterAdvice(lowpass_hz={lp}, floor_hz={self.floor_hz:g}, "
            f"notches_hz={[round(nt['centre_hz'], 3) for nt in self.notches]}, fs={self.fs:g})"
        )


_PEAKS_FORM = "a PeaksResult or a list of dicts with 'freq' and 'value' [and 'width_hz'] (as PeaksResult.peaks)"


def _peak_list(peaks: Any) -> List[Mapping[str, Any]]:
    if isinstance(peaks, PeaksResult):
        return list(peaks.peaks)
    if isinstance(peaks, (str, bytes, Mapping, np.ndarray)) or not isinstance(peaks, (list, tuple)):
        what = f"an array of shape {peaks.shape}" if isinstance(peaks, np.ndarray) else f"{type(peaks).__name__}"
        raise InvalidParameterError(f"peaks: expected {_PEAKS_FORM}, got {what}")
    for i, p in enumerate(peaks):
        if not isinstance(p, Mapping) or "freq" not in p or "value" not in p:
            raise InvalidParameterError(f"peaks[{i}] = {p!r}: expected {_PEAKS_FORM}")
    return list(peaks)


def filter_advice(
    f: Any = None,
    pxx: Any = None,
    fs: Optional[float] = None,
    peaks: Any = None,
    bandwidth: Optional[float] = DEFAULT_BANDWIDTH_HZ,
    lowpass_ratio: float = 0.5,
    min_notch_width: Optional[float] = None,
    max_notches: int = 3,
    n: int = 5,
    min_snr: float = 10.0,
    fmin: Optional[float] = VIBRATION_FMIN_HZ,
    fmax: Optional[float] = None,
) -> FilterAdvice:
    """Low-pass cut-off and notch advice from the vibration lines of a spectrum.

    Lines: ``peaks`` (a :class:`PeaksResult` or a list of its peak dicts), else the peaks of
    ``(f, pxx)`` found by :func:`peaks`; lines outside the vibration band ``[fmin, fmax]``
    (default from :data:`VIBRATION_FMIN_HZ` = 20 Hz) are ignored, so a manoeuvre or drift
    never places a filter.

    The low-pass goes to ``lowpass_ratio`` (1/2) times the lowest line, where a 2nd-order
    Butterworth attenuates it by 12.3 dB, but never below the floor ``5 * bandwidth``
    (THESIS eq 5.2: cut-off > 5 f_max; ``bandwidth`` = flight-control bandwidth f_max in Hz,
    :data:`DEFAULT_BANDWIDTH_HZ` = 7 Hz when None or not given, a floor of 35 Hz). The floor
    itself is accepted by the check (``cut-off >= 5 f_max``), so the advice always passes the
    check it prints. No line in the band: no low-pass is advised. Lines the low-pass leaves
    within 12 dB get notches (centre = interpolated peak frequency, width = its -3 dB width, at
    least ``min_notch_width``; by default at least two frequency bins and a tenth of the centre
    frequency, i.e. Q <= 10, so that small speed changes stay inside the notch).
    """
    if fs is None:
        raise InvalidParameterError("fs: the sampling frequency is required")
    fs = positive(fs, "fs")
    bw = DEFAULT_BANDWIDTH_HZ if bandwidth is None else positive(bandwidth, "bandwidth")
    lo = _opt_float(fmin, "fmin")
    hi = _opt_float(fmax, "fmax")
    if lo == 0.0:
        lo = None
    if lo is not None and lo < 0:
        raise InvalidParameterError(f"fmin = {fmin}: must be >= 0 Hz")
    df = None
    if peaks is None:
        if f is None or pxx is None:
            raise InvalidParameterError("filter_advice needs (f, pxx) or peaks")
        fa, pa = _spectrum(f, pxx)
        df = float(fa[1] - fa[0])
        pk: List[Mapping[str, Any]] = list(
            globals()["peaks"](fa, pa, n=n, min_snr=min_snr, fmin=lo, fmax=hi, estimate_rotor=False).peaks
        )
    else:
        pk = _peak_list(peaks)
    if f is not None and df is None:
        fa = as_float_array(f, "f", ndim=1, min_len=2)
        df = float(fa[1] - fa[0])
    mnw = (2.0 * df if df is not None else 0.0) if min_notch_width is None else _float(min_notch_width, "min_notch_width")
    relw = 0.1 if min_notch_width is None else 0.0
    try:
        freqs = [float(p["freq"]) for p in pk]
        values = [float(p["value"]) for p in pk]
        # default notch width: at least two bins and a tenth of the centre (Q <= 10)
        widths = [max(float(p.get("width_hz", 0.0)), relw * float(p["freq"])) for p in pk]
    except (TypeError, KeyError, ValueError):
        raise InvalidParameterError(f"peaks: expected {_PEAKS_FORM}") from None
    keep = [i for i, fr in enumerate(freqs) if (lo is None or fr >= lo) and (hi is None or fr <= hi)]
    dropped = len(freqs) - len(keep)
    freqs, values, widths = [freqs[i] for i in keep], [values[i] for i in keep], [widths[i] for i in keep]
    d = dict(
        _core.vib_filter_advice(
            freqs,
            values,
            widths,
            fs,
            bandwidth=bw,
            lowpass_ratio=_float(lowpass_ratio, "lowpass_ratio"),
            min_notch_width=mnw,
            max_notches=_req_int(max_notches, "max_notches"),
        )
    )
    if dropped:
        band = f"{0 if lo is None else lo:g}-{'Nyquist' if hi is None else f'{hi:g}'} Hz"
        d["notes"] = [f"{dropped} line(s) outside the vibration band {band} ignored"] + list(d["notes"])
    return FilterAdvice(d, fs, bw, lo, hi)


def cutoff_rule(cutoff: float, bandwidth: float, fs: float) -> Dict[str, Any]:
    """THESIS eq 5.2: cut-off at least ``5 f_max`` and below ``f_sampling`` (dict of the checks).

    ``above_bandwidth`` is ``cutoff >= 5 * bandwidth`` (the floor itself passes, so advice
    raised to the floor satisfies the check it prints); ``below_sampling`` is ``fs > cutoff``,
    ``below_nyquist`` ``cutoff < fs / 2``; ``ok`` all three.
    """
    return dict(_core.vib_cutoff_rule(positive(cutoff, "cutoff"), positive(bandwidth, "bandwidth"), positive(fs, "fs")))


def notch_coeffs(f0: float, q: float, fs: float) -> Tuple[np.ndarray, np.ndarray]:
    """``(b, a)`` of the notch at ``f0`` Hz, Q = f0 / -3 dB bandwidth (``scipy.signal.iirnotch``)."""
    b, a = _core.vib_notch_coeffs(positive(f0, "f0"), positive(q, "q"), positive(fs, "fs"))
    return np.array(b), np.array(a)


#: Q of the 2nd-order Butterworth low-pass, 1 / sqrt(2).
_BUTTERWORTH_Q = 1.0 / math.sqrt(2.0)


def lowpass_coeffs(cutoff: float, fs: float, q: float = _BUTTERWORTH_Q) -> Tuple[np.ndarray, np.ndarray]:
    """``(b, a)`` of the 2nd-order low-pass; the default Q is ``scipy.signal.butter(2, cutoff, fs=fs)``."""
    b, a = _core.vib_lowpass_coeffs(positive(cutoff, "cutoff"), positive(fs, "fs"), positive(q, "q"))
    return np.array(b), np.array(a)


def _sos_filter(x: Any, sos: Sequence[Any], axis: int) -> np.ndarray:
    rows, outer, ax = _signal(x, axis)
    y = _core.vib_apply_sos(rows, [list(map(float, s)) for s in sos])
    return _restore(y, outer, ax)


def notch(x: Any, f0: float, q: float, fs: float, axis: int = -1) -> np.ndarray:
    """Applies the biquad notch (zero initial state; equals ``lfilter(*iirnotch(f0, q, fs), x)``)."""
    b, a = notch_coeffs(f0, q, fs)
    return _sos_filter(x, [np.concatenate([b, a])], axis)


def lowpass(x: Any, cutoff: float, fs: float, q: float = _BUTTERWORTH_Q, axis: int = -1) -> np.ndarray:
    """Applies the 2nd-order low-pass (zero initial state; Butterworth for the default Q)."""
    b, a = lowpass_coeffs(cutoff, fs, q)
    return _sos_filter(x, [np.concatenate([b, a])], axis)


# ----------------------------------------------------------------------------------------------
# clipping


class ClippingResult:
    """Clipped samples per channel."""

    def __init__(self, channels: List[Dict[str, Any]], limit: Optional[float]):
        channels = _dict_list(channels, "channels")
        for i, c in enumerate(channels):
            _mapping(c, ("clipped", "n_clipped"), f"channels[{i}]")
        self.channels = channels
        self.limit = None if limit is None else positive(limit, "limit")
        self.clipped = any(c["clipped"] for c in channels)
        self.n_clipped = int(sum(c["n_clipped"] for c in channels))

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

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

    def __repr__(self) -> str:
        return f"ClippingResult(clipped={self.clipped}, n_clipped={self.n_clipped}, channels={len(self.channels)}, limit={self.limit})"


def detect_clipping(acc: Any, limit: Optional[float] = None, rel_tol: float = 1e-9, min_run: int = 3) -> ClippingResult:
    """Accelerometer clipping per axis of ``acc`` (``(N, k)`` or ``(N,)``).

    With ``limit`` (full-scale range in the units of ``acc``) every sample with
    ``|x| >= limit (1 - rel_tol)`` is clipped. Without it the channel's own max/min are the range
    and runs of at least ``min_run`` consecutive samples at an extreme count as clipped.
    """
    a = _acc(acc)
    lim = None if limit is None else positive(limit, "limit")
    mr = _req_int(min_run, "min_run", 1, max(a.shape[0], 1))
    rep = _core.vib_detect_clipping(np.ascontiguousarray(a.T), limit=lim, rel_tol=_float(rel_tol, "rel_tol"), min_run=mr)
    return ClippingResult([dict(c) for c in rep], lim)


# ----------------------------------------------------------------------------------------------
# balancing


class BalanceReport:
    """Vibration strength per motor and condition (THESIS tables 5.9 / 5.10) and changed peaks."""

    def __init__(
        self,
        motors: List[str],
        conditions: List[str],
        table: List[Dict[str, Any]],
        strengths: Dict[Tuple[str, str], StrengthResult],
        peak_changes: Dict[str, List[Dict[str, Any]]],
        window: float,
        fs: float,
    ):
        if not isinstance(motors, (list, tuple)) or not isinstance(conditions, (list, tuple)) or len(conditions) < 1:
            raise InvalidParameterError("motors, conditions: expected lists of names")
        table = _dict_list(table, "table")
        for row in table:
            _mapping(row, ["condition", "total"] + [str(m) for m in motors], "table row")
            for m in list(motors) + ["total"]:
                if not math.isfinite(_float(row[m], f"table[{m!r}]")):
                    raise InvalidParameterError(f"table: the value of {m!r} must be finite")
        if not isinstance(strengths, Mapping) or not isinstance(peak_changes, Mapping):
            raise InvalidParameterError("strengths, peak_changes: expected mappings")
        window, fs = positive(window, "window"), positive(fs, "fs")
        motors, conditions = [str(m) for m in motors], [str(c) for c in conditions]
        self.motors: List[str] = motors
        self.conditions: List[str] = conditions
        #: one row per condition: {"condition", motor: strength..., "total"}
        self.table: List[Dict[str, Any]] = table
        self.strengths: Dict[Tuple[str, str], StrengthResult] = strengths
        #: per motor, peaks matched between the first and last condition
        self.peak_changes: Dict[str, List[Dict[str, Any]]] = peak_changes
        self.window = window
        self.fs = fs

    def __repr__(self) -> str:
        total = [round(float(r["total"]), 4) for r in self.table]
        return f"BalanceReport(motors={self.motors}, conditions={self.conditions}, total={total})"

    def value(self, motor: str, condition: str) -> float:
        """The strength of ``motor`` under ``condition`` (InvalidParameterError for unknown names)."""
        if motor not in self.motors and motor != "total":
            raise InvalidParameterError(f"motor = {motor!r}: not in the report (motors {self.motors} or 'total')")
        for row in self.table:
            if row["condition"] == condition:
                return float(row[motor])
        raise InvalidParameterError(f"condition = {condition!r}: not in the report (conditions {self.conditions})")

    def change_percent(self) -> Dict[str, float]:
        """100 (last - first) / first per motor and for the total."""
        first, last = self.table[0], self.table[-1]
        return {m: 100.0 * (last[m] - first[m]) / first[m] if first[m] else float("nan") for m in self.motors + ["total"]}

    def plot(self, ax: Any = None) -> Any:
        """Strength per motor and condition as grouped bars (see :func:`quadid.plot.balance`); returns the axes."""
        from . import plot

        return plot.balance(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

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
    if isinstance(runs, (str, bytes, np.ndarray)) or not isinstance(runs, (Mapping, list, tuple)):
        raise InvalidParameterError(
            "runs: expected a list of (motor, condition, acc), {motor: {condition: acc}} or {(motor, condition): acc}"
        )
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
    runs: Any,
    fs: float,
    motors: Optional[Sequence[str]] = None,
    conditions: Sequence[str] = ("before", "after"),
    window: float = 5.0,
    remove_mean: bool = True,
    nperseg: int = 1024,
    n_peaks: int = 5,
    min_snr: float = 10.0,
    fmin: Optional[float] = VIBRATION_FMIN_HZ,
) -> BalanceReport:
    """Before/after balancing table of THESIS section 5.4 (tables 5.9 and 5.10).

    ``runs`` is a list of ``(motor, condition, acc)``, or ``{motor: {condition: acc}}``, or
    ``{(motor, condition): acc}``, with ``acc`` as for :func:`strength` sampled at ``fs`` Hz.
    Each cell is the mean vibration strength ACC_xyz over ``window``-second windows; "total" is
    the mean over the motors (as in the thesis tables). For every motor the dominant peaks of the
    Welch PSD of ACC_xyz (mean removed) are matched between the first and last condition and
    their change in dB reported (peaks sought in the vibration band from ``fmin``, see
    :func:`peaks`). A motor missing from a condition (or from ``motors``) raises
    :class:`~quadid.errors.ShapeError`.
    """
    fs = positive(fs, "fs")
    nperseg = _req_int(nperseg, "nperseg", 1, MAX_FFT_LEN)
    n_peaks = _req_int(n_peaks, "n_peaks", 0)
    rl = _runs(runs)
    if isinstance(conditions, str) or not isinstance(conditions, (list, tuple)):
        raise InvalidParameterError(
            f"conditions = {conditions!r}: expected a list of condition names such as ('before', 'after')"
        )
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
            spectra[(m, c)] = peaks(f, p, n=n_peaks, min_snr=min_snr, fmin=fmin, estimate_rotor=False).peaks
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
_CSV_LAYOUT = "CSV (UTF-8 text, header row) with columns ax, ay, az and time [s] (or --fs)"


def _sniff(path: str, head: bytes) -> None:
    """Refuses a file that is not text, naming what it looks like (LogFormatError)."""
    what = None
    if head.startswith(b"ULog\x01\x12\x35"):
        what = "a PX4 ULog (magic ULog header)"
    elif head.startswith(b"H Product:Blackbox") or b"H Product:Blackbox flight data recorder" in head[:256]:
        what = "a Betaflight / INAV blackbox log (header 'H Product:Blackbox')"
    elif head[:1] == b"\xa3" and head[1:2] == b"\x95":
        what = "an ArduPilot DataFlash binary log (0xA3 0x95 message header)"
    elif b"\x00" in head:
        what = "binary data (NUL bytes), not text"
    else:
        try:
            head.decode("utf-8")
        except UnicodeDecodeError as exc:
            # a multi-byte character cut at the end of the sample is still text
            if exc.start < len(head) - 4:
                what = f"binary data (not UTF-8 text at byte {exc.start})"
    if what is not None:
        raise LogFormatError(f"{path}: looks like {what}; quadid vibration reads {_CSV_LAYOUT}")


def _read_csv(path: str, fs: Optional[float]) -> Tuple[np.ndarray, float]:
    try:
        with open(path, "rb") as bh:
            _sniff(path, bh.read(4096))
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise TooShortError(f"{path}: empty file; quadid vibration reads {_CSV_LAYOUT}")
            names = [h.strip().lower() for h in header]
            rows = [r for r in reader if r and any(v.strip() for v in r)]
    except OSError as exc:
        raise InvalidParameterError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise LogFormatError(
            f"{path}: not UTF-8 text (byte {exc.start} of a line); quadid vibration reads {_CSV_LAYOUT}"
        ) from None
    except csv.Error as exc:
        raise LogFormatError(f"{path}: not a readable CSV ({exc}); quadid vibration reads {_CSV_LAYOUT}") from None
    cols = next((ax for ax in _AXES if all(a in names for a in ax)), None)
    if cols is None:
        shown = ", ".join(header[:8]) + (", ..." if len(header) > 8 else "")
        raise ShapeError(f"{path}: found columns [{shown}]; quadid vibration reads {_CSV_LAYOUT}")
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
            raise InvalidParameterError(f"{path}: no time column ({', '.join(_TIME)}); give --fs")
        dt = np.diff(t)
        if not np.all(np.isfinite(dt)) or np.any(dt <= 0):
            raise ShapeError(f"{path}: time stamps must be finite and increasing")
        fs = 1.0 / float(np.median(dt))
    return data, fs


def _file_report(data: np.ndarray, fs: float, args: argparse.Namespace) -> Dict[str, Any]:
    s = strength(data, fs, window=min(args.window, data.shape[0] / fs))
    mag = magnitude(data - data.mean(axis=0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QuadidWarning)
        f, p = welch(mag, fs, nperseg=args.nperseg)
    pk = peaks(f, p, n=args.peaks, min_snr=args.min_snr, fmin=args.fmin, fmax=args.fmax, rotor_hz=args.rotor_hz, rpm=args.rpm)
    adv = filter_advice(f, p, fs=fs, peaks=pk, bandwidth=args.bandwidth, fmin=args.fmin, fmax=args.fmax)
    clip = detect_clipping(data, limit=args.limit)
    return {"fs": fs, "n_samples": int(data.shape[0]), "strength": s, "peaks": pk, "advice": adv, "clipping": clip}


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line on stderr, exit code 2."""

    def error(self, message: str) -> Any:  # argparse's signature returns NoReturn
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _build_parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="quadid vibration",
        description="Vibration analysis of accelerometer CSV files: strength (THESIS eq 3.33), peaks and rotor "
        f"harmonics in the vibration band (from {VIBRATION_FMIN_HZ:g} Hz), low-pass and notch advice that never "
        f"goes below 5 x the control bandwidth (default {DEFAULT_BANDWIDTH_HZ:g} Hz, floor "
        f"{5 * DEFAULT_BANDWIDTH_HZ:g} Hz; THESIS eq 5.2), clipping. Input: {_CSV_LAYOUT}; the column names "
        "acc_x/accel_x/x and t/timestamp/time_s are accepted too. Label files MOTOR:CONDITION=PATH for a "
        "balancing report. Exit code 0 on success, 2 on bad input (one line on stderr).",
    )
    ap.add_argument(
        "files",
        nargs="+",
        metavar="FILE",
        help="accelerometer CSV file(s); MOTOR:CONDITION=PATH (e.g. M1:before=m1_before.csv) for a balancing report",
    )
    ap.add_argument("--fs", type=float, default=None, help="sampling rate [Hz] (default: from the time column)")
    ap.add_argument("--window", type=float, default=5.0, help="strength window [s] (default 5)")
    ap.add_argument("--nperseg", type=int, default=1024, help="Welch segment length in samples (default 1024)")
    ap.add_argument("--peaks", type=int, default=5, help="number of peaks reported (default 5)")
    ap.add_argument("--min-snr", type=float, default=10.0, help="peak threshold as a ratio to the band median (default 10)")
    ap.add_argument(
        "--fmin",
        type=float,
        default=VIBRATION_FMIN_HZ,
        help=f"lower edge of the vibration band [Hz] where peaks and rotor lines are sought (default {VIBRATION_FMIN_HZ:g})",
    )
    ap.add_argument("--fmax", type=float, default=None, help="upper edge of the vibration band [Hz] (default: Nyquist)")
    ap.add_argument("--rotor-hz", type=float, default=None, help="rotor frequency [Hz] for harmonics (default: estimated)")
    ap.add_argument("--rpm", type=float, default=None, help="rotor speed [rpm] for harmonics (instead of --rotor-hz)")
    ap.add_argument(
        "--bandwidth",
        type=float,
        default=DEFAULT_BANDWIDTH_HZ,
        help=f"flight-control bandwidth f_max [Hz]; the advised cut-off is at least 5 f_max (default {DEFAULT_BANDWIDTH_HZ:g})",
    )
    ap.add_argument(
        "--limit", type=float, default=None, help="accelerometer full-scale range for clipping (default: the data's extremes)"
    )
    ap.add_argument(
        "--conditions",
        default="before,after",
        help="condition order of a balancing report: a comma-separated list, first and last compared (default before,after)",
    )
    ap.add_argument("--json", action="store_true", help="machine-readable output (JSON, schema quadid/1)")
    return ap


def cli_main(argv: Optional[Sequence[str]] = None) -> int:
    """``quadid vibration FILE...``: strength, peaks, filter advice and clipping per CSV file;
    a balancing table when the files are labelled ``MOTOR:CONDITION=PATH``. Exit code 0 on
    success, 2 on bad input (one-line reason on stderr)."""
    ap = _build_parser()
    if argv is not None:
        if isinstance(argv, (str, bytes)) or not isinstance(argv, (list, tuple)) or not all(isinstance(a, str) for a in argv):
            print("quadid vibration: error: the arguments must be a list of strings", file=sys.stderr)
            return 2
    try:
        args = ap.parse_args(list(argv) if argv is not None else None)
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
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
                fmin=args.fmin,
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
        msg = " ".join(str(exc).split())
        print(f"quadid vibration: {type(exc).__name__}: {msg}", file=sys.stderr)
        return 2
