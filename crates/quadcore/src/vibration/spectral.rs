//! Welch power spectral density, periodogram, spectrogram (also binned against a second
//! signal such as throttle or motor RPM) and the single-sided amplitude spectrum.
//!
//! Definitions follow `scipy.signal` so that results agree to rounding:
//! segments k = 0..K-1 start at k (nperseg - noverlap), K = (N - nperseg) / hop + 1 (floor);
//! each segment is detrended, multiplied by the window w and zero-padded to nfft;
//! density scaling P_k = |X_k|^2 / (fs sum w^2) [units^2/Hz], spectrum scaling
//! P_k = |X_k|^2 / (sum w)^2 [units^2]; the one-sided spectrum doubles every bin except DC and,
//! for even nfft, the Nyquist bin. Welch averages the K segment spectra (mean, or median divided
//! by the median bias of K exponential variates).
//!
//! Sizes: nperseg and nfft are at most [`MAX_FFT_LEN`] (2^26), checked before anything is
//! allocated. Range: each channel is scaled by a power of two (exact) before the transform, so
//! finite data never overflow inside the computation; a spectrum whose true values exceed the
//! float64 range (|x| of order 1e150 and more for PSDs in units^2) is refused with an error
//! naming `x`, never returned as inf.
//!
//! Channels and segments run in parallel (rayon); every worker owns its FFT buffers and the plan
//! is cached per length, so a transform allocates nothing.

use rayon::prelude::*;

use super::fft::{max_abs, plan, pow2, rfft_freqs, scale_exponent, Window, Workspace, MAX_FFT_LEN};
use crate::error::{check_finite, check_positive};
use crate::{Error, Result};

/// Largest number of stored spectrum values (segments x bins x channels) for median averaging
/// and spectrograms: 2^28 doubles (2 GiB).
pub const MAX_STORED: usize = 1 << 28;

/// Trend removed from each segment before windowing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detrend {
    /// Nothing removed (scipy `detrend=False`).
    None,
    /// The segment mean.
    Constant,
    /// The least-squares straight line over the segment.
    Linear,
}

impl Detrend {
    pub fn from_name(s: &str) -> Result<Detrend> {
        match s {
            "constant" => Ok(Detrend::Constant),
            "linear" => Ok(Detrend::Linear),
            "none" | "false" | "False" | "" => Ok(Detrend::None),
            _ => Err(Error::invalid("detrend", s, "one of 'constant', 'linear' or False")),
        }
    }
}

/// Units of the spectrum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scaling {
    /// Power spectral density, units^2 / Hz.
    Density,
    /// Power spectrum, units^2 (a tone of amplitude A on a bin reads A^2 / 2).
    Spectrum,
}

impl Scaling {
    pub fn from_name(s: &str) -> Result<Scaling> {
        match s {
            "density" => Ok(Scaling::Density),
            "spectrum" => Ok(Scaling::Spectrum),
            _ => Err(Error::invalid("scaling", s, "one of 'density', 'spectrum'")),
        }
    }
}

/// How Welch combines the segment spectra.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Average {
    Mean,
    /// Median over segments divided by the median bias (ratio of the median to the mean of K
    /// independent chi-square(2) periodogram values).
    Median,
}

impl Average {
    pub fn from_name(s: &str) -> Result<Average> {
        match s {
            "mean" => Ok(Average::Mean),
            "median" => Ok(Average::Median),
            _ => Err(Error::invalid("average", s, "one of 'mean', 'median'")),
        }
    }
}

/// Segmenting options shared by Welch and the spectrogram. `None` takes the scipy defaults:
/// nperseg 256 (or the custom window's length), noverlap nperseg/2 (Welch) or nperseg/8
/// (spectrogram), nfft = nperseg.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentOptions {
    pub window: Window,
    pub nperseg: Option<usize>,
    pub noverlap: Option<usize>,
    pub nfft: Option<usize>,
    pub detrend: Detrend,
    pub scaling: Scaling,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        SegmentOptions {
            window: Window::Hann,
            nperseg: None,
            noverlap: None,
            nfft: None,
            detrend: Detrend::Constant,
            scaling: Scaling::Density,
        }
    }
}

/// The segmentation actually used.
#[derive(Debug, Clone)]
pub struct Plan {
    pub win: Vec<f64>,
    pub nperseg: usize,
    pub noverlap: usize,
    pub nfft: usize,
    pub hop: usize,
    pub n_segments: usize,
    /// True when the requested nperseg exceeded the signal length and was reduced to it
    /// (scipy warns and does the same).
    pub nperseg_clipped: bool,
    /// |X|^2 multiplier: 1 / (fs sum w^2) or 1 / (sum w)^2.
    pub scale: f64,
    pub detrend: Detrend,
}

impl Plan {
    pub fn n_freqs(&self) -> usize {
        self.nfft / 2 + 1
    }
}

/// Checks the channels (non-empty, equal length, finite) and returns their common length.
pub fn check_channels(x: &[&[f64]]) -> Result<usize> {
    let first = x.first().ok_or_else(|| Error::shape("channels", "at least one channel", 0))?;
    let n = first.len();
    if n == 0 {
        return Err(Error::TooShort { needed: 1, got: 0, reason: "the signal is empty".into() });
    }
    for (i, c) in x.iter().enumerate() {
        if c.len() != n {
            return Err(Error::shape(&format!("channel {i} length"), n, c.len()));
        }
        check_finite(&format!("x[{i}]"), c)?;
    }
    Ok(n)
}

/// Resolves the options for a signal of `n` samples.
pub fn resolve(opts: &SegmentOptions, n: usize, fs: f64, default_overlap_div: usize) -> Result<Plan> {
    check_positive("fs", fs)?;
    if n == 0 {
        return Err(Error::TooShort { needed: 1, got: 0, reason: "the signal is empty".into() });
    }
    // sizes first: nothing below may allocate more than MAX_FFT_LEN values per buffer
    for (name, v) in [("nperseg", opts.nperseg), ("nfft", opts.nfft), ("window length", opts.window.custom_len())] {
        if let Some(v) = v {
            if v > MAX_FFT_LEN {
                return Err(Error::ResourceLimit { what: name.into(), requested: v, limit: MAX_FFT_LEN });
            }
        }
    }
    let mut clipped = false;
    let nperseg = match opts.window.custom_len() {
        Some(len) => {
            if let Some(p) = opts.nperseg {
                if p != len {
                    return Err(Error::shape("nperseg (must equal the window length)", len, p));
                }
            }
            if len > n {
                return Err(Error::TooShort { needed: len, got: n, reason: "the window is longer than the signal".into() });
            }
            len
        }
        None => {
            let p = opts.nperseg.unwrap_or(256);
            if p == 0 {
                return Err(Error::invalid("nperseg", p, "must be >= 1"));
            }
            if p > n {
                clipped = true;
                n
            } else {
                p
            }
        }
    };
    let nfft = opts.nfft.unwrap_or(nperseg);
    if nfft < nperseg {
        return Err(Error::invalid("nfft", nfft, &format!("must be >= nperseg = {nperseg}")));
    }
    let noverlap = opts.noverlap.unwrap_or(nperseg / default_overlap_div);
    if noverlap >= nperseg {
        return Err(Error::invalid("noverlap", noverlap, &format!("must be < nperseg = {nperseg}")));
    }
    let win = opts.window.values(nperseg)?;
    let hop = nperseg - noverlap;
    let n_segments = (n - nperseg) / hop + 1;
    let s1: f64 = win.iter().sum();
    let s2: f64 = win.iter().map(|w| w * w).sum();
    let scale = match opts.scaling {
        // density: P = |X|^2 / (fs sum w^2)   [units^2 / Hz]
        Scaling::Density => 1.0 / (fs * s2),
        // spectrum: P = |X|^2 / (sum w)^2     [units^2]
        Scaling::Spectrum => 1.0 / (s1 * s1),
    };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::invalid("window", "sum of values", "the window must have a non-zero sum and energy"));
    }
    Ok(Plan { win, nperseg, noverlap, nfft, hop, n_segments, nperseg_clipped: clipped, scale, detrend: opts.detrend })
}

/// Removes the trend of `seg` in place.
pub fn detrend_in_place(seg: &mut [f64], d: Detrend) {
    let l = seg.len();
    if l == 0 || d == Detrend::None {
        return;
    }
    let mean = seg.iter().sum::<f64>() / l as f64;
    match d {
        Detrend::None => {}
        Detrend::Constant => seg.iter_mut().for_each(|v| *v -= mean),
        Detrend::Linear => {
            // least-squares line about the centre tm = (L-1)/2:
            // slope = sum (t - tm) x_t / sum (t - tm)^2, sum (t - tm)^2 = L (L^2 - 1) / 12
            let tm = (l as f64 - 1.0) / 2.0;
            let stt = l as f64 * ((l * l) as f64 - 1.0) / 12.0;
            let slope = if stt > 0.0 { seg.iter().enumerate().map(|(t, v)| (t as f64 - tm) * v).sum::<f64>() / stt } else { 0.0 };
            seg.iter_mut().enumerate().for_each(|(t, v)| *v -= mean + slope * (t as f64 - tm));
        }
    }
}

/// What a segment transform produces per bin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// One-sided power: scale |X_k|^2, doubled except DC (and Nyquist for even nfft).
    Psd,
    /// sqrt(scale) |X_k|, not doubled (scipy spectrogram mode 'magnitude').
    Magnitude,
}

/// Scale exponent of each channel (see [`scale_exponent`]).
fn channel_exponents(x: &[&[f64]]) -> Vec<i32> {
    x.iter().map(|c| scale_exponent(max_abs(c))).collect()
}

/// Refuses a result that left the float64 range (the data were finite, so only their size can
/// have caused it).
fn check_range(values: &[f64], x: &[&[f64]]) -> Result<()> {
    if values.iter().all(|v| v.is_finite()) {
        return Ok(());
    }
    let m = x.iter().map(|c| max_abs(c)).fold(0.0, f64::max);
    Err(Error::invalid(
        "x",
        format!("max |x| = {m:e}"),
        "the spectrum exceeds the float64 range (about 1.8e308); rescale the data (e.g. to SI units)",
    ))
}

/// Spectrum of the segment x[start .. start + nperseg] into `out` (n_freqs values). The
/// segment is first multiplied by 2^-e (exact), the result by 2^e (magnitude) or 2^2e (power).
fn segment(x: &[f64], start: usize, p: &Plan, mode: Mode, e: i32, ws: &mut Workspace, out: &mut [f64]) -> Result<()> {
    let m = p.nperseg;
    let (head, tail) = ws.input.split_at_mut(m);
    let g = pow2(-e);
    head.iter_mut().zip(&x[start..start + m]).for_each(|(h, v)| *h = v * g);
    detrend_in_place(head, p.detrend);
    head.iter_mut().zip(&p.win).for_each(|(v, w)| *v *= w);
    tail.iter_mut().for_each(|v| *v = 0.0);
    ws.forward()?;
    let nf = p.n_freqs();
    match mode {
        Mode::Psd => {
            // one-sided: bins 1..nf-1 (even nfft) or 1..nf (odd nfft) carry the power of -f too
            let last_doubled = if p.nfft.is_multiple_of(2) { nf.saturating_sub(1) } else { nf };
            for (k, (o, c)) in out.iter_mut().zip(&ws.output).enumerate() {
                let f = if k >= 1 && k < last_doubled { 2.0 } else { 1.0 };
                *o = c.norm_sqr() * p.scale * f * pow2(e) * pow2(e);
            }
        }
        Mode::Magnitude => {
            let s = p.scale.sqrt();
            for (o, c) in out.iter_mut().zip(&ws.output) {
                *o = c.norm() * s * pow2(e);
            }
        }
    }
    Ok(())
}

/// All segment spectra of every channel, row `c * K + k` = channel c, segment k.
fn all_segments(x: &[&[f64]], p: &Plan, mode: Mode) -> Result<Vec<f64>> {
    let nf = p.n_freqs();
    let rows = x.len() * p.n_segments;
    let total = rows.saturating_mul(nf);
    if total > MAX_STORED {
        return Err(Error::ResourceLimit { what: "stored segment spectra (values)".into(), requested: total, limit: MAX_STORED });
    }
    let fft = plan(p.nfft)?;
    let ex = channel_exponents(x);
    let mut out = vec![0.0; total];
    out.par_chunks_mut(nf).enumerate().with_min_len(8).try_for_each_init(
        || Workspace::new(fft.clone()),
        |ws, (r, row)| {
            let (c, k) = (r / p.n_segments, r % p.n_segments);
            segment(x[c], k * p.hop, p, mode, ex[c], ws, row)
        },
    )?;
    check_range(&out, x)?;
    Ok(out)
}

/// Welch estimate.
#[derive(Debug, Clone)]
pub struct Psd {
    /// Frequencies f_k = k fs / nfft \[Hz\].
    pub freqs: Vec<f64>,
    /// One spectrum per channel.
    pub pxx: Vec<Vec<f64>>,
    pub plan: Plan,
}

/// Median bias of `k` periodograms: 1 + sum_{i=1}^{(k-1)/2} (1/(2i+1) - 1/(2i)).
pub fn median_bias(k: usize) -> f64 {
    1.0 + (1..=(k.saturating_sub(1)) / 2).map(|i| 1.0 / (2 * i + 1) as f64 - 1.0 / (2 * i) as f64).sum::<f64>()
}

fn median(v: &mut [f64]) -> f64 {
    let n = v.len();
    v.sort_unstable_by(|a, b| a.total_cmp(b));
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Welch power spectral density of each channel (all channels of equal length).
pub fn welch(x: &[&[f64]], fs: f64, opts: &SegmentOptions, average: Average) -> Result<Psd> {
    let n = check_channels(x)?;
    let p = resolve(opts, n, fs, 2)?;
    let nf = p.n_freqs();
    let k = p.n_segments;
    let pxx = match average {
        Average::Mean if k == 1 => {
            let rows = all_segments(x, &p, Mode::Psd)?;
            rows.chunks(nf).map(|r| r.to_vec()).collect()
        }
        Average::Mean => {
            // chunks of consecutive segments per task; each task sums its segment spectra
            let threads = rayon::current_num_threads().max(1);
            let per = k.div_ceil((4 * threads).div_ceil(x.len()).max(1)).max(1);
            let tasks: Vec<(usize, usize, usize)> =
                (0..x.len()).flat_map(|c| (0..k).step_by(per).map(move |s| (c, s, (s + per).min(k)))).collect();
            let fft = plan(p.nfft)?;
            let ex = channel_exponents(x);
            let partial: Vec<(usize, Vec<f64>)> = tasks
                .par_iter()
                .map_init(
                    || (Workspace::new(fft.clone()), vec![0.0; nf]),
                    |(ws, buf), &(c, s, e)| -> Result<(usize, Vec<f64>)> {
                        let mut acc = vec![0.0; nf];
                        for seg in s..e {
                            segment(x[c], seg * p.hop, &p, Mode::Psd, ex[c], ws, buf)?;
                            acc.iter_mut().zip(buf.iter()).for_each(|(a, b)| *a += b);
                        }
                        Ok((c, acc))
                    },
                )
                .collect::<Result<_>>()?;
            let mut sums = vec![vec![0.0; nf]; x.len()];
            for (c, acc) in partial {
                sums[c].iter_mut().zip(acc).for_each(|(a, b)| *a += b);
            }
            // mean over the K segments
            sums.iter_mut().for_each(|s| s.iter_mut().for_each(|v| *v /= k as f64));
            for s in &sums {
                check_range(s, x)?;
            }
            sums
        }
        Average::Median => {
            let rows = all_segments(x, &p, Mode::Psd)?;
            let bias = if k > 1 { median_bias(k) } else { 1.0 };
            (0..x.len())
                .into_par_iter()
                .map(|c| {
                    let mut col = vec![0.0; k];
                    (0..nf)
                        .map(|f| {
                            for (s, v) in col.iter_mut().enumerate() {
                                *v = rows[(c * k + s) * nf + f];
                            }
                            median(&mut col) / bias
                        })
                        .collect()
                })
                .collect()
        }
    };
    Ok(Psd { freqs: rfft_freqs(p.nfft, fs), pxx, plan: p })
}

/// Periodogram as `scipy.signal.periodogram`: one segment of the whole signal (window boxcar
/// unless given); `nfft < N` keeps only the first nfft samples, `nfft > N` zero-pads.
pub fn periodogram(x: &[&[f64]], fs: f64, window: Window, nfft: Option<usize>, detrend: Detrend, scaling: Scaling) -> Result<Psd> {
    let n = check_channels(x)?;
    let (m, nfft_used) = match nfft {
        None => (n, None),
        Some(0) => return Err(Error::invalid("nfft", 0, "must be >= 1")),
        Some(f) if f > MAX_FFT_LEN => return Err(Error::ResourceLimit { what: "nfft".into(), requested: f, limit: MAX_FFT_LEN }),
        Some(f) if f >= n => (n, Some(f)),
        Some(f) => (f, None),
    };
    let xs: Vec<&[f64]> = x.iter().map(|c| &c[..m]).collect();
    let opts = SegmentOptions { window, nperseg: Some(m), noverlap: Some(0), nfft: nfft_used, detrend, scaling };
    welch(&xs, fs, &opts, Average::Mean)
}

/// Spectrogram: one spectrum per segment.
#[derive(Debug, Clone)]
pub struct Spectrogram {
    pub freqs: Vec<f64>,
    /// Segment centres (start + nperseg / 2) / fs \[s\].
    pub times: Vec<f64>,
    /// Per channel, row-major (n_freqs x n_segments), the layout of `scipy.signal.spectrogram`.
    pub sxx: Vec<Vec<f64>>,
    pub plan: Plan,
}

/// Spectrogram with scipy's defaults (noverlap nperseg / 8 when not given).
pub fn spectrogram(x: &[&[f64]], fs: f64, opts: &SegmentOptions, mode: Mode) -> Result<Spectrogram> {
    let n = check_channels(x)?;
    let p = resolve(opts, n, fs, 8)?;
    let rows = all_segments(x, &p, mode)?;
    let (nf, k) = (p.n_freqs(), p.n_segments);
    let sxx = (0..x.len())
        .map(|c| {
            let mut t = vec![0.0; nf * k];
            for s in 0..k {
                for f in 0..nf {
                    t[f * k + s] = rows[(c * k + s) * nf + f];
                }
            }
            t
        })
        .collect();
    let times = (0..k).map(|s| (p.nperseg as f64 / 2.0 + (s * p.hop) as f64) / fs).collect();
    Ok(Spectrogram { freqs: rfft_freqs(p.nfft, fs), times, sxx, plan: p })
}

/// Spectra averaged per bin of a second signal (throttle, RPM) sampled with `x`.
#[derive(Debug, Clone)]
pub struct BinnedSpectrogram {
    pub freqs: Vec<f64>,
    /// Bin edges (n_bins + 1), increasing.
    pub edges: Vec<f64>,
    /// Segments that fell in each bin.
    pub counts: Vec<usize>,
    /// Per channel, row-major (n_bins x n_freqs): mean segment PSD of the bin; NaN where the
    /// bin has no segment (count 0).
    pub pxx: Vec<Vec<f64>>,
    /// Mean of `by` over each segment.
    pub segment_by: Vec<f64>,
    pub plan: Plan,
}

/// Each segment's PSD goes to the bin of the segment mean of `by`: bin i holds
/// edges\[i\] <= mean < edges[i+1] (the last bin includes its right edge); values outside the
/// edges are not counted.
pub fn binned_spectrogram(x: &[&[f64]], by: &[f64], edges: &[f64], fs: f64, opts: &SegmentOptions) -> Result<BinnedSpectrogram> {
    let n = check_channels(x)?;
    if by.len() != n {
        return Err(Error::shape("by (length of the binning signal)", n, by.len()));
    }
    check_finite("by", by)?;
    if edges.len() < 2 {
        return Err(Error::invalid("bins", edges.len().saturating_sub(1), "need at least one bin (two edges)"));
    }
    check_finite("edges", edges)?;
    if edges.windows(2).any(|w| !(w[1] > w[0])) {
        return Err(Error::invalid("edges", "not increasing", "bin edges must be strictly increasing"));
    }
    let p = resolve(opts, n, fs, 2)?;
    let rows = all_segments(x, &p, Mode::Psd)?;
    let (nf, k, nb) = (p.n_freqs(), p.n_segments, edges.len() - 1);
    let segment_by: Vec<f64> = (0..k).map(|s| by[s * p.hop..s * p.hop + p.nperseg].iter().sum::<f64>() / p.nperseg as f64).collect();
    let bin_of = |v: f64| -> Option<usize> {
        if v < edges[0] || v > edges[nb] {
            return None;
        }
        // first edge greater than v, minus one; v == last edge goes to the last bin
        let i = edges.partition_point(|e| *e <= v);
        Some(i.saturating_sub(1).min(nb - 1))
    };
    let bins: Vec<Option<usize>> = segment_by.iter().map(|v| bin_of(*v)).collect();
    let mut counts = vec![0usize; nb];
    bins.iter().flatten().for_each(|b| counts[*b] += 1);
    let pxx = (0..x.len())
        .map(|c| {
            let mut acc = vec![0.0; nb * nf];
            for (s, b) in bins.iter().enumerate() {
                if let Some(b) = b {
                    let row = &rows[(c * k + s) * nf..(c * k + s + 1) * nf];
                    acc[b * nf..(b + 1) * nf].iter_mut().zip(row).for_each(|(a, v)| *a += v);
                }
            }
            for (b, cnt) in counts.iter().enumerate() {
                let d = if *cnt > 0 { *cnt as f64 } else { f64::NAN };
                acc[b * nf..(b + 1) * nf].iter_mut().for_each(|v| *v /= d);
            }
            acc
        })
        .collect();
    Ok(BinnedSpectrogram { freqs: rfft_freqs(p.nfft, fs), edges: edges.to_vec(), counts, pxx, segment_by, plan: p })
}

/// Single-sided amplitude spectrum of the whole record (THESIS eq 3.32 FFT):
/// A_k = c_k |X_k| / sum w with c_k = 2 except DC (and Nyquist for even N), so a sinusoid of
/// amplitude A centred on a bin reads A [units of x].
pub fn amplitude_spectrum(x: &[&[f64]], fs: f64, window: Window, detrend: Detrend) -> Result<(Vec<f64>, Vec<Vec<f64>>)> {
    let n = check_channels(x)?;
    let opts = SegmentOptions { window, nperseg: Some(n), noverlap: Some(0), nfft: None, detrend, scaling: Scaling::Spectrum };
    let p = resolve(&opts, n, fs, 2)?;
    let nf = p.n_freqs();
    let rows = all_segments(x, &p, Mode::Magnitude)?;
    let last_doubled = if n % 2 == 0 { nf.saturating_sub(1) } else { nf };
    let amp = rows
        .chunks(nf)
        .map(|r| r.iter().enumerate().map(|(k, v)| if k >= 1 && k < last_doubled { 2.0 * v } else { *v }).collect())
        .collect();
    Ok((rfft_freqs(n, fs), amp))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn tone(n: usize, fs: f64, f: f64, a: f64) -> Vec<f64> {
        (0..n).map(|i| a * (2.0 * PI * f * i as f64 / fs).sin()).collect()
    }

    #[test]
    fn parseval_boxcar_periodogram() {
        // sum P_k df = mean((x - mean x)^2) exactly for a boxcar periodogram with density scaling
        let x: Vec<f64> = (0..101).map(|i| ((i * 37 % 11) as f64).sin() + 0.1 * i as f64).collect();
        let r = periodogram(&[&x], 50.0, Window::Boxcar, None, Detrend::Constant, Scaling::Density).unwrap();
        let df = 50.0 / 101.0;
        let m = x.iter().sum::<f64>() / 101.0;
        let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 101.0;
        let tot: f64 = r.pxx[0].iter().sum::<f64>() * df;
        assert!((tot - var).abs() < 1e-12 * var);
    }

    #[test]
    fn tone_power_in_spectrum_scaling() {
        // a 1.5-amplitude tone on bin 64 of 1024-point boxcar segments: P = A^2 / 2
        let fs = 1024.0;
        let x = tone(8192, fs, 64.0, 1.5);
        let o = SegmentOptions { window: Window::Boxcar, nperseg: Some(1024), scaling: Scaling::Spectrum, ..Default::default() };
        let r = welch(&[&x], fs, &o, Average::Mean).unwrap();
        assert!((r.pxx[0][64] - 1.125).abs() < 1e-9);
        let (_, a) = amplitude_spectrum(&[&x], fs, Window::Hann, Detrend::Constant).unwrap();
        assert!((a[0][512] - 1.5).abs() < 1e-9);
    }

    #[test]
    fn median_equals_mean_for_stationary_tone() {
        let x = tone(4096, 100.0, 12.5, 1.0);
        let o = SegmentOptions { nperseg: Some(256), ..Default::default() };
        let a = welch(&[&x], 100.0, &o, Average::Mean).unwrap();
        let b = welch(&[&x], 100.0, &o, Average::Median).unwrap();
        let kb = median_bias(a.plan.n_segments);
        assert!((b.pxx[0][32] * kb - a.pxx[0][32]).abs() < 1e-9 * a.pxx[0][32]);
        assert!((median_bias(3) - (1.0 + 1.0 / 3.0 - 0.5)).abs() < 1e-15);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let x = vec![0.0; 10];
        let o = SegmentOptions::default();
        assert!(matches!(welch(&[&[]], 1.0, &o, Average::Mean), Err(Error::TooShort { .. })));
        assert!(matches!(welch(&[&x], 0.0, &o, Average::Mean), Err(Error::InvalidParameter { .. })));
        assert!(matches!(welch(&[&x], f64::NAN, &o, Average::Mean), Err(Error::InvalidParameter { .. })));
        assert!(matches!(welch(&[&x, &x[..9]], 1.0, &o, Average::Mean), Err(Error::Shape { .. })));
        let y = [1.0, f64::INFINITY, 2.0];
        assert!(matches!(welch(&[&y], 1.0, &o, Average::Mean), Err(Error::NonFinite { index: 1, .. })));
        let r = welch(&[&x], 1.0, &o, Average::Mean).unwrap();
        assert!(r.plan.nperseg_clipped && r.plan.nperseg == 10);
        let o2 = SegmentOptions { nperseg: Some(8), noverlap: Some(8), ..Default::default() };
        assert!(welch(&[&x], 1.0, &o2, Average::Mean).is_err());
    }

    #[test]
    fn sizes_refused_before_allocation_and_scaling_is_exact() {
        let x: Vec<f64> = (0..4096).map(|i| ((i * 7919 % 1013) as f64).sin()).collect();
        let o = SegmentOptions { nfft: Some(1_000_000_000_000), ..Default::default() };
        assert!(matches!(welch(&[&x], 1.0, &o, Average::Mean), Err(Error::ResourceLimit { .. })));
        let r = periodogram(&[&x], 1.0, Window::Boxcar, Some(1 << 40), Detrend::Constant, Scaling::Density);
        assert!(matches!(r, Err(Error::ResourceLimit { .. })));
        // 2^600 x: the spectrum is 2^1200 times that of x, bit for bit (power-of-two scaling)
        let big: Vec<f64> = x.iter().map(|v| v * pow2(600)).collect();
        let a = welch(&[&x], 1.0, &SegmentOptions::default(), Average::Mean).unwrap();
        let b = welch(&[&big], 1.0, &SegmentOptions::default(), Average::Mean);
        assert!(matches!(b, Err(Error::InvalidParameter { .. })));
        let mid: Vec<f64> = x.iter().map(|v| v * pow2(500)).collect();
        let c = welch(&[&mid], 1.0, &SegmentOptions::default(), Average::Mean).unwrap();
        for (u, w) in a.pxx[0].iter().zip(&c.pxx[0]) {
            assert_eq!(*u * pow2(500) * pow2(500), *w);
        }
    }
}
