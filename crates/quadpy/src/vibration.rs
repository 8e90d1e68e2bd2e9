//! Bindings of `quadcore::vibration`.
//!
//! The multi-channel inputs (one row per channel) are read in place when C-contiguous: the
//! Python layer always passes a private copy made by `quadid._arrays.as_float_array`, so no other
//! code can hold or change it while the kernel runs detached; other layouts are copied.

use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use quadcore::vibration::{
    self as vib, spectral::Plan, Average, Biquad, Detrend, Mode, Peak, PeakOptions, Scaling, SegmentOptions, Window,
};

use crate::convert::{arr1, arr2_rows, flat2, vec1};
use crate::errors::{guarded, to_pyerr};

fn channels(data: &[f64], rows: usize, cols: usize) -> Vec<&[f64]> {
    if cols == 0 {
        return vec![&data[0..0]; rows];
    }
    data.chunks(cols).take(rows).collect()
}

fn core<T>(py: Python<'_>, r: quadcore::Result<T>) -> PyResult<T> {
    r.map_err(|e| to_pyerr(py, &e))
}

fn window(py: Python<'_>, name: Option<&str>, param: Option<f64>, values: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<Window> {
    match (values, name) {
        (Some(v), _) => Ok(Window::Custom(vec1(&v))),
        (None, Some(n)) => core(py, Window::from_name(n, param)),
        (None, None) => Ok(Window::Hann),
    }
}

#[allow(clippy::too_many_arguments)]
fn seg_opts(
    py: Python<'_>,
    win: Window,
    nperseg: Option<usize>,
    noverlap: Option<usize>,
    nfft: Option<usize>,
    detrend: &str,
    scaling: &str,
) -> PyResult<SegmentOptions> {
    Ok(SegmentOptions {
        window: win,
        nperseg,
        noverlap,
        nfft,
        detrend: core(py, Detrend::from_name(detrend))?,
        scaling: core(py, Scaling::from_name(scaling))?,
    })
}

fn plan_items(d: &Bound<'_, PyDict>, p: &Plan) -> PyResult<()> {
    d.set_item("nperseg", p.nperseg)?;
    d.set_item("noverlap", p.noverlap)?;
    d.set_item("nfft", p.nfft)?;
    d.set_item("n_segments", p.n_segments)?;
    d.set_item("nperseg_clipped", p.nperseg_clipped)?;
    Ok(())
}

/// Welch PSD of each row of `x` (channels, N).
#[pyfunction]
#[pyo3(signature = (x, fs, window=None, window_param=None, window_values=None, nperseg=None, noverlap=None, nfft=None, detrend="constant", scaling="density", average="mean"))]
#[allow(clippy::too_many_arguments)]
fn vib_welch<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    fs: f64,
    window: Option<&str>,
    window_param: Option<f64>,
    window_values: Option<PyReadonlyArray1<'py, f64>>,
    nperseg: Option<usize>,
    noverlap: Option<usize>,
    nfft: Option<usize>,
    detrend: &str,
    scaling: &str,
    average: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let w = self::window(py, window, window_param, window_values)?;
    let o = seg_opts(py, w, nperseg, noverlap, nfft, detrend, scaling)?;
    let avg = core(py, Average::from_name(average))?;
    let (data, r, c) = flat2(&x);
    let res = guarded(py, || vib::welch(&channels(&data, r, c), fs, &o, avg))?;
    let d = PyDict::new(py);
    d.set_item("freqs", arr1(py, res.freqs))?;
    d.set_item("pxx", arr2_rows(py, &res.pxx))?;
    plan_items(&d, &res.plan)?;
    Ok(d)
}

/// Periodogram of each row (scipy.signal.periodogram conventions).
#[pyfunction]
#[pyo3(signature = (x, fs, window=None, window_param=None, window_values=None, nfft=None, detrend="constant", scaling="density"))]
#[allow(clippy::too_many_arguments)]
fn vib_periodogram<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    fs: f64,
    window: Option<&str>,
    window_param: Option<f64>,
    window_values: Option<PyReadonlyArray1<'py, f64>>,
    nfft: Option<usize>,
    detrend: &str,
    scaling: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let w = match (&window_values, window) {
        (None, None) => Window::Boxcar,
        _ => self::window(py, window, window_param, window_values)?,
    };
    let dt = core(py, Detrend::from_name(detrend))?;
    let sc = core(py, Scaling::from_name(scaling))?;
    let (data, r, c) = flat2(&x);
    let res = guarded(py, || vib::periodogram(&channels(&data, r, c), fs, w, nfft, dt, sc))?;
    let d = PyDict::new(py);
    d.set_item("freqs", arr1(py, res.freqs))?;
    d.set_item("pxx", arr2_rows(py, &res.pxx))?;
    plan_items(&d, &res.plan)?;
    Ok(d)
}

/// Spectrogram of each row; `sxx` is flat (channels x n_freqs x n_times).
#[pyfunction]
#[pyo3(signature = (x, fs, window=None, window_param=None, window_values=None, nperseg=None, noverlap=None, nfft=None, detrend="constant", scaling="density", mode="psd"))]
#[allow(clippy::too_many_arguments)]
fn vib_spectrogram<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    fs: f64,
    window: Option<&str>,
    window_param: Option<f64>,
    window_values: Option<PyReadonlyArray1<'py, f64>>,
    nperseg: Option<usize>,
    noverlap: Option<usize>,
    nfft: Option<usize>,
    detrend: &str,
    scaling: &str,
    mode: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let w = self::window(py, window, window_param, window_values)?;
    let o = seg_opts(py, w, nperseg, noverlap, nfft, detrend, scaling)?;
    let m = match mode {
        "psd" => Mode::Psd,
        "magnitude" => Mode::Magnitude,
        other => return Err(to_pyerr(py, &quadcore::Error::invalid("mode", other, "one of 'psd', 'magnitude'"))),
    };
    let (data, r, c) = flat2(&x);
    let res = guarded(py, || vib::spectrogram(&channels(&data, r, c), fs, &o, m))?;
    let d = PyDict::new(py);
    d.set_item("freqs", arr1(py, res.freqs))?;
    d.set_item("times", arr1(py, res.times))?;
    d.set_item("sxx", arr1(py, res.sxx.concat()))?;
    plan_items(&d, &res.plan)?;
    Ok(d)
}

/// Segment PSDs averaged per bin of `by`; `pxx` flat (channels x n_bins x n_freqs).
#[pyfunction]
#[pyo3(signature = (x, by, edges, fs, window=None, window_param=None, window_values=None, nperseg=None, noverlap=None, nfft=None, detrend="constant", scaling="density"))]
#[allow(clippy::too_many_arguments)]
fn vib_binned_spectrogram<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    by: PyReadonlyArray1<'py, f64>,
    edges: PyReadonlyArray1<'py, f64>,
    fs: f64,
    window: Option<&str>,
    window_param: Option<f64>,
    window_values: Option<PyReadonlyArray1<'py, f64>>,
    nperseg: Option<usize>,
    noverlap: Option<usize>,
    nfft: Option<usize>,
    detrend: &str,
    scaling: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let w = self::window(py, window, window_param, window_values)?;
    let o = seg_opts(py, w, nperseg, noverlap, nfft, detrend, scaling)?;
    let (by, edges) = (vec1(&by), vec1(&edges));
    let (data, r, c) = flat2(&x);
    let res = guarded(py, || vib::binned_spectrogram(&channels(&data, r, c), &by, &edges, fs, &o))?;
    let d = PyDict::new(py);
    d.set_item("freqs", arr1(py, res.freqs))?;
    d.set_item("edges", arr1(py, res.edges))?;
    d.set_item("counts", res.counts)?;
    d.set_item("segment_by", arr1(py, res.segment_by))?;
    d.set_item("pxx", arr1(py, res.pxx.concat()))?;
    plan_items(&d, &res.plan)?;
    Ok(d)
}

/// Single-sided amplitude spectrum of each row.
#[pyfunction]
#[pyo3(signature = (x, fs, window=None, window_param=None, window_values=None, detrend="constant"))]
fn vib_amplitude_spectrum<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    fs: f64,
    window: Option<&str>,
    window_param: Option<f64>,
    window_values: Option<PyReadonlyArray1<'py, f64>>,
    detrend: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let w = self::window(py, window, window_param, window_values)?;
    let dt = core(py, Detrend::from_name(detrend))?;
    let (data, r, c) = flat2(&x);
    let (f, a) = guarded(py, || vib::amplitude_spectrum(&channels(&data, r, c), fs, w, dt))?;
    let d = PyDict::new(py);
    d.set_item("freqs", arr1(py, f))?;
    d.set_item("amplitude", arr2_rows(py, &a))?;
    Ok(d)
}

/// Windowed vibration strength of `acc` (N, k): one row per sample, one column per axis.
#[pyfunction]
/// `caller_owned`: the array is the caller's own buffer, read in place; the GIL is then kept for
/// the call so no Python code can modify it meanwhile (quadid's private copies run detached).
#[pyo3(signature = (acc, fs, window=5.0, remove_mean=true, caller_owned=false))]
fn vib_strength<'py>(
    py: Python<'py>,
    acc: PyReadonlyArray2<'py, f64>,
    fs: f64,
    window: f64,
    remove_mean: bool,
    caller_owned: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (data, _, k) = flat2(&acc);
    let s = if caller_owned {
        crate::errors::guarded_attached(py, || vib::strength_interleaved(&data, k, fs, window, remove_mean))?
    } else {
        guarded(py, || vib::strength_interleaved(&data, k, fs, window, remove_mean))?
    };
    let d = PyDict::new(py);
    d.set_item("window_len", s.window_len)?;
    d.set_item("n_unused", s.n_unused)?;
    d.set_item("overall_mean", s.overall_mean())?;
    d.set_item("overall_rms", s.overall_rms())?;
    for (k, v) in [
        ("t_start", s.t_start),
        ("mean", s.mean),
        ("rms", s.rms),
        ("std", s.std),
        ("peak", s.peak),
        ("min", s.min),
        ("p2p", s.p2p),
        ("crest", s.crest),
        ("kurtosis", s.kurtosis),
    ] {
        d.set_item(k, arr1(py, v))?;
    }
    Ok(d)
}

/// ACC_xyz sample by sample.
#[pyfunction]
fn vib_magnitude<'py>(py: Python<'py>, x: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let (data, r, c) = flat2(&x);
    let m = guarded(py, || vib::magnitude(&channels(&data, r, c)))?;
    Ok(arr1(py, m))
}

fn peak_dict<'py>(py: Python<'py>, p: &Peak) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("index", p.index)?;
    d.set_item("freq", p.freq)?;
    d.set_item("bin_freq", p.bin_freq)?;
    d.set_item("value", p.value)?;
    d.set_item("prominence", p.prominence)?;
    d.set_item("width_hz", p.width_hz)?;
    d.set_item("power", p.power)?;
    d.set_item("amplitude", p.amplitude)?;
    d.set_item("snr", p.snr)?;
    Ok(d)
}

fn peak_opts(py: Python<'_>, max_peaks: usize, min_snr: f64, fmin: Option<f64>, fmax: Option<f64>, scaling: &str) -> PyResult<PeakOptions> {
    Ok(PeakOptions { max_peaks, min_snr, fmin, fmax, scaling: core(py, Scaling::from_name(scaling))? })
}

/// Dominant peaks of a one-sided spectrum.
#[pyfunction]
#[pyo3(signature = (f, pxx, max_peaks=5, min_snr=10.0, fmin=None, fmax=None, scaling="density"))]
#[allow(clippy::too_many_arguments)] // the Python signature, one argument per keyword
fn vib_peaks<'py>(
    py: Python<'py>,
    f: PyReadonlyArray1<'py, f64>,
    pxx: PyReadonlyArray1<'py, f64>,
    max_peaks: usize,
    min_snr: f64,
    fmin: Option<f64>,
    fmax: Option<f64>,
    scaling: &str,
) -> PyResult<Bound<'py, PyList>> {
    let o = peak_opts(py, max_peaks, min_snr, fmin, fmax, scaling)?;
    let (f, p) = (vec1(&f), vec1(&pxx));
    let pk = guarded(py, || vib::find_peaks(&f, &p, &o))?;
    let l = PyList::empty(py);
    for p in &pk {
        l.append(peak_dict(py, p)?)?;
    }
    Ok(l)
}

/// Harmonics of `f0` [Hz] inside [fmin, fmax].
#[pyfunction]
#[pyo3(signature = (f, pxx, f0, n=5, scaling="density", fmin=None, fmax=None))]
#[allow(clippy::too_many_arguments)]
fn vib_harmonics<'py>(
    py: Python<'py>,
    f: PyReadonlyArray1<'py, f64>,
    pxx: PyReadonlyArray1<'py, f64>,
    f0: f64,
    n: usize,
    scaling: &str,
    fmin: Option<f64>,
    fmax: Option<f64>,
) -> PyResult<Bound<'py, PyList>> {
    let sc = core(py, Scaling::from_name(scaling))?;
    let (f, p) = (vec1(&f), vec1(&pxx));
    let hs = guarded(py, || vib::harmonics_in_band(&f, &p, f0, n, sc, fmin, fmax))?;
    let l = PyList::empty(py);
    for h in &hs {
        let d = PyDict::new(py);
        d.set_item("order", h.order)?;
        d.set_item("expected_hz", h.expected_hz)?;
        d.set_item("freq", h.freq)?;
        d.set_item("value", h.value)?;
        d.set_item("power", h.power)?;
        d.set_item("amplitude", h.amplitude)?;
        d.set_item("snr", h.snr)?;
        l.append(d)?;
    }
    Ok(l)
}

/// Rotor frequency estimated from the harmonic structure of the spectrum (None without peaks).
#[pyfunction]
#[pyo3(signature = (f, pxx, n=5, min_snr=10.0, fmin=None, fmax=None, scaling="density"))]
#[allow(clippy::too_many_arguments)]
fn vib_estimate_rotor(
    py: Python<'_>,
    f: PyReadonlyArray1<'_, f64>,
    pxx: PyReadonlyArray1<'_, f64>,
    n: usize,
    min_snr: f64,
    fmin: Option<f64>,
    fmax: Option<f64>,
    scaling: &str,
) -> PyResult<Option<f64>> {
    let o = peak_opts(py, 8, min_snr, fmin, fmax, scaling)?;
    let (f, p) = (vec1(&f), vec1(&pxx));
    guarded(py, || vib::estimate_rotor(&f, &p, n, &o))
}

/// RMS in [lo, hi) from a density spectrum.
#[pyfunction]
fn vib_band_rms(py: Python<'_>, f: PyReadonlyArray1<'_, f64>, pxx: PyReadonlyArray1<'_, f64>, lo: f64, hi: f64) -> PyResult<f64> {
    let (f, p) = (vec1(&f), vec1(&pxx));
    guarded(py, || vib::band_rms(&f, &p, lo, hi))
}

/// Filter advice from peaks given as arrays (frequency, value, -3 dB width).
#[pyfunction]
#[pyo3(signature = (freqs, values, widths, fs, bandwidth=None, lowpass_ratio=0.5, min_notch_width=0.0, max_notches=3))]
#[allow(clippy::too_many_arguments)]
fn vib_filter_advice<'py>(
    py: Python<'py>,
    freqs: Vec<f64>,
    values: Vec<f64>,
    widths: Vec<f64>,
    fs: f64,
    bandwidth: Option<f64>,
    lowpass_ratio: f64,
    min_notch_width: f64,
    max_notches: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let a = guarded(py, || {
        if values.len() != freqs.len() || widths.len() != freqs.len() {
            return Err(quadcore::Error::shape("peak arrays", freqs.len(), format!("{} values, {} widths", values.len(), widths.len())));
        }
        quadcore::error::check_finite("peak freqs", &freqs)?;
        quadcore::error::check_finite("peak values", &values)?;
        quadcore::error::check_finite("peak widths", &widths)?;
        let pk: Vec<Peak> = (0..freqs.len())
            .map(|i| Peak {
                index: 0,
                freq: freqs[i],
                bin_freq: freqs[i],
                value: values[i],
                prominence: values[i],
                width_hz: widths[i],
                power: 0.0,
                amplitude: 0.0,
                snr: 0.0,
            })
            .collect();
        vib::filter_advice(&pk, fs, bandwidth, lowpass_ratio, min_notch_width, max_notches)
    })?;
    let d = PyDict::new(py);
    d.set_item("lowpass_hz", a.lowpass_hz)?;
    match &a.rule {
        Some(r) => {
            let rd = PyDict::new(py);
            rd.set_item("min_cutoff_hz", r.min_cutoff_hz)?;
            rd.set_item("above_bandwidth", r.above_bandwidth)?;
            rd.set_item("below_sampling", r.below_sampling)?;
            rd.set_item("below_nyquist", r.below_nyquist)?;
            rd.set_item("sampling_ratio", r.sampling_ratio)?;
            rd.set_item("ok", r.ok())?;
            d.set_item("rule", rd)?;
        }
        None => d.set_item("rule", py.None())?,
    }
    let l = PyList::empty(py);
    for n in &a.notches {
        let nd = PyDict::new(py);
        nd.set_item("centre_hz", n.centre_hz)?;
        nd.set_item("width_hz", n.width_hz)?;
        nd.set_item("q", n.q)?;
        nd.set_item("peak_value", n.peak_value)?;
        l.append(nd)?;
    }
    d.set_item("notches", l)?;
    d.set_item("notes", a.notes)?;
    Ok(d)
}

/// THESIS eq 5.2 for one cut-off.
#[pyfunction]
fn vib_cutoff_rule<'py>(py: Python<'py>, cutoff: f64, bandwidth: f64, fs: f64) -> PyResult<Bound<'py, PyDict>> {
    let r = guarded(py, || vib::cutoff_rule(cutoff, bandwidth, fs))?;
    let d = PyDict::new(py);
    d.set_item("min_cutoff_hz", r.min_cutoff_hz)?;
    d.set_item("above_bandwidth", r.above_bandwidth)?;
    d.set_item("below_sampling", r.below_sampling)?;
    d.set_item("below_nyquist", r.below_nyquist)?;
    d.set_item("sampling_ratio", r.sampling_ratio)?;
    d.set_item("ok", r.ok())?;
    Ok(d)
}

/// Notch coefficients (b, a).
#[pyfunction]
fn vib_notch_coeffs(py: Python<'_>, f0: f64, q: f64, fs: f64) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let b = guarded(py, || Biquad::notch(f0, q, fs))?;
    Ok((b.b.to_vec(), b.a.to_vec()))
}

/// Low-pass coefficients (b, a).
#[pyfunction]
fn vib_lowpass_coeffs(py: Python<'_>, fc: f64, fs: f64, q: f64) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let b = guarded(py, || Biquad::lowpass(fc, fs, q))?;
    Ok((b.b.to_vec(), b.a.to_vec()))
}

/// Runs the biquad cascade `sos` (rows b0 b1 b2 1 a1 a2) over each row of `x`.
#[pyfunction]
fn vib_apply_sos<'py>(py: Python<'py>, x: PyReadonlyArray2<'py, f64>, sos: Vec<[f64; 6]>) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let (data, r, c) = flat2(&x);
    let stages: Vec<Biquad> = sos.iter().map(|s| Biquad { b: [s[0], s[1], s[2]], a: [1.0, s[4], s[5]] }).collect();
    let y = guarded(py, || vib::filter::apply(&channels(&data, r, c), &stages))?;
    Ok(arr2_rows(py, &y))
}

/// Clipping per row of `x`.
#[pyfunction]
#[pyo3(signature = (x, limit=None, rel_tol=1e-9, min_run=3))]
fn vib_detect_clipping<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    limit: Option<f64>,
    rel_tol: f64,
    min_run: usize,
) -> PyResult<Bound<'py, PyList>> {
    let (data, r, c) = flat2(&x);
    let rep = guarded(py, || vib::detect_clipping(&channels(&data, r, c), limit, rel_tol, min_run))?;
    let l = PyList::empty(py);
    for c in &rep {
        let d = PyDict::new(py);
        d.set_item("channel", c.channel)?;
        d.set_item("hi", c.hi)?;
        d.set_item("lo", c.lo)?;
        d.set_item("n_clipped", c.n_clipped)?;
        d.set_item("fraction", c.fraction)?;
        d.set_item("runs", c.runs.clone())?;
        d.set_item("clipped", c.clipped)?;
        l.append(d)?;
    }
    Ok(l)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(vib_welch, m)?)?;
    m.add_function(wrap_pyfunction!(vib_periodogram, m)?)?;
    m.add_function(wrap_pyfunction!(vib_spectrogram, m)?)?;
    m.add_function(wrap_pyfunction!(vib_binned_spectrogram, m)?)?;
    m.add_function(wrap_pyfunction!(vib_amplitude_spectrum, m)?)?;
    m.add_function(wrap_pyfunction!(vib_strength, m)?)?;
    m.add_function(wrap_pyfunction!(vib_magnitude, m)?)?;
    m.add_function(wrap_pyfunction!(vib_peaks, m)?)?;
    m.add_function(wrap_pyfunction!(vib_harmonics, m)?)?;
    m.add_function(wrap_pyfunction!(vib_estimate_rotor, m)?)?;
    m.add_function(wrap_pyfunction!(vib_band_rms, m)?)?;
    m.add_function(wrap_pyfunction!(vib_filter_advice, m)?)?;
    m.add_function(wrap_pyfunction!(vib_cutoff_rule, m)?)?;
    m.add_function(wrap_pyfunction!(vib_notch_coeffs, m)?)?;
    m.add_function(wrap_pyfunction!(vib_lowpass_coeffs, m)?)?;
    m.add_function(wrap_pyfunction!(vib_apply_sos, m)?)?;
    m.add_function(wrap_pyfunction!(vib_detect_clipping, m)?)?;
    Ok(())
}
