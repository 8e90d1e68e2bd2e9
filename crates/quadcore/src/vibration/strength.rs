//! Vibration strength (THESIS eq 3.33) and windowed time-domain statistics.
//!
//! ACC_xyz\[n\] = sqrt(ax\[n\]^2 + ay\[n\]^2 + az\[n\]^2) [units of the accelerometer, g or m/s^2],
//! evaluated on consecutive, non-overlapping windows of L = round(window fs) samples (5 s in
//! the thesis). With `remove_mean` each axis has its window mean (gravity and bias) removed
//! first, so the figure measures vibration only; without it the static 1 g is included.
//! A trailing part shorter than one window is not used (reported as `n_unused`).
//!
//! Range: each window is multiplied by a power of two 2^-e (exact) chosen from its largest
//! |value| before squares and sums are formed, and the figures are multiplied back by 2^e, so
//! finite data up to the float64 limit give finite figures (a figure that itself exceeds the
//! float64 range, |a| near 1e308, is refused with an error naming `acc`).

use rayon::prelude::*;

use super::fft::{pow2, scale_exponent};
use crate::error::{check_finite, check_positive};
use crate::{Error, Result};

/// Statistics of ACC_xyz per window.
#[derive(Debug, Clone, Default)]
pub struct Strength {
    /// Window length in samples.
    pub window_len: usize,
    /// Start of each window \[s\], t = start index / fs.
    pub t_start: Vec<f64>,
    /// Mean of ACC_xyz: the thesis' vibration strength.
    pub mean: Vec<f64>,
    /// sqrt(mean(ACC_xyz^2)).
    pub rms: Vec<f64>,
    /// Standard deviation of ACC_xyz (population, divisor L).
    pub std: Vec<f64>,
    /// max ACC_xyz.
    pub peak: Vec<f64>,
    /// min ACC_xyz.
    pub min: Vec<f64>,
    /// max - min of ACC_xyz.
    pub p2p: Vec<f64>,
    /// peak / rms (0 when rms is 0).
    pub crest: Vec<f64>,
    /// Pearson kurtosis m4 / m2^2 of ACC_xyz (3 for a Gaussian; 0 when m2 is 0).
    pub kurtosis: Vec<f64>,
    /// Samples after the last full window, not used.
    pub n_unused: usize,
}

impl Strength {
    pub fn n_windows(&self) -> usize {
        self.mean.len()
    }
    /// Mean strength over all windows (equal lengths, so also the mean over all samples used);
    /// summed after scaling by 2^-e (exact, see [`super::fft::scale_exponent`]), so it cannot overflow.
    pub fn overall_mean(&self) -> f64 {
        let e = scale_exponent(super::fft::max_abs(&self.mean));
        let g = pow2(-e);
        self.mean.iter().map(|v| v * g).sum::<f64>() / self.mean.len().max(1) as f64 * pow2(e)
    }
    /// RMS over all samples used: sqrt(mean of window rms^2), computed as
    /// 2^e sqrt(mean((2^-e rms)^2)) with 2^e near the largest window RMS (no overflow of the squares).
    pub fn overall_rms(&self) -> f64 {
        let e = scale_exponent(super::fft::max_abs(&self.rms));
        let g = pow2(-e);
        (self.rms.iter().map(|r| (r * g) * (r * g)).sum::<f64>() / self.rms.len().max(1) as f64).sqrt() * pow2(e)
    }
}

struct WinStats {
    mean: f64,
    rms: f64,
    std: f64,
    peak: f64,
    min: f64,
    kurt: f64,
}

impl WinStats {
    /// Figures of data that were multiplied by 2^-e, back in the data's units (kurtosis is a
    /// ratio and does not change).
    fn scaled(self, e: i32) -> WinStats {
        let g = pow2(e);
        WinStats { mean: self.mean * g, rms: self.rms * g, std: self.std * g, peak: self.peak * g, min: self.min * g, kurt: self.kurt }
    }

    fn finite(&self) -> bool {
        [self.mean, self.rms, self.std, self.peak, self.min, self.kurt, self.peak - self.min].iter().all(|v| v.is_finite())
    }
}

/// Statistics of one window; `get(c, i)` reads channel c at sample i.
fn window_stats(k: usize, get: impl Fn(usize, usize) -> f64, s: usize, l: usize, remove_mean: bool, buf: &mut Vec<f64>) -> WinStats {
    buf.clear();
    buf.resize(l, 0.0);
    let amax = (0..k).flat_map(|c| (s..s + l).map(move |i| (c, i))).fold(0.0f64, |m, (c, i)| m.max(get(c, i).abs()));
    let e = scale_exponent(amax);
    let g = pow2(-e);
    for c in 0..k {
        let m = if remove_mean { (s..s + l).map(|i| get(c, i) * g).sum::<f64>() / l as f64 } else { 0.0 };
        buf.iter_mut().enumerate().for_each(|(j, b)| {
            let d = get(c, s + j) * g - m;
            *b += d * d;
        });
    }
    // eq 3.33: ACC_xyz = sqrt(sum over axes of a^2)
    let (mut sum, mut sum2, mut peak, mut min) = (0.0, 0.0, f64::NEG_INFINITY, f64::INFINITY);
    for b in buf.iter_mut() {
        sum2 += *b;
        *b = b.sqrt();
        sum += *b;
        peak = peak.max(*b);
        min = min.min(*b);
    }
    finish(buf, sum, sum2, peak, min).scaled(e)
}

/// Window statistics from the ACC_xyz values of a window (`buf`, cache-resident), their sum,
/// sum of squares and extremes: mean, RMS = sqrt(sum2 / l), std and Pearson kurtosis
/// m4 / m2^2 from the central moments (a second pass over `buf`).
fn finish(buf: &[f64], sum: f64, sum2: f64, peak: f64, min: f64) -> WinStats {
    let lf = buf.len() as f64;
    let mean = sum / lf;
    let rms = (sum2 / lf).sqrt();
    let (mut m2, mut m4) = (0.0, 0.0);
    for b in buf.iter() {
        let d = b - mean;
        let d2 = d * d;
        m2 += d2;
        m4 += d2 * d2;
    }
    m2 /= lf;
    m4 /= lf;
    let kurt = if m2 > 0.0 { m4 / (m2 * m2) } else { 0.0 };
    WinStats { mean, rms, std: m2.sqrt(), peak, min, kurt }
}

/// Refuses figures beyond the float64 range (only |acc| near 1e308 can cause them).
fn check_stats(stats: &[WinStats]) -> Result<()> {
    if stats.iter().all(WinStats::finite) {
        return Ok(());
    }
    Err(Error::invalid("acc", "values near the float64 limit", "ACC_xyz exceeds the float64 range (about 1.8e308); rescale the data"))
}

fn window_len(n: usize, fs: f64, window_s: f64) -> Result<usize> {
    check_positive("fs", fs)?;
    check_positive("window", window_s)?;
    let lf = (window_s * fs).round();
    if !(lf >= 2.0) {
        return Err(Error::invalid("window", window_s, &format!("window x fs must be at least 2 samples (fs = {fs})")));
    }
    if lf > n as f64 {
        return Err(Error::TooShort { needed: lf as usize, got: n, reason: format!("one {window_s} s window at {fs} Hz") });
    }
    Ok(lf as usize)
}

fn collect(stats: Vec<WinStats>, n: usize, l: usize, fs: f64) -> Strength {
    let nw = stats.len();
    let mut out = Strength { window_len: l, n_unused: n - nw * l, ..Default::default() };
    for (w, s) in stats.iter().enumerate() {
        out.t_start.push((w * l) as f64 / fs);
        out.mean.push(s.mean);
        out.rms.push(s.rms);
        out.std.push(s.std);
        out.peak.push(s.peak);
        out.min.push(s.min);
        out.p2p.push(s.peak - s.min);
        out.crest.push(if s.rms > 0.0 { s.peak / s.rms } else { 0.0 });
        out.kurtosis.push(s.kurt);
    }
    out
}

/// Statistics of one window of sample-major data (`w` holds l samples of k axes); fails with
/// the offset of the first non-finite value inside the window.
fn window_stats_interleaved(w: &[f64], k: usize, remove_mean: bool, buf: &mut Vec<f64>) -> std::result::Result<WinStats, usize> {
    let l = w.len() / k;
    let mut means = [0.0f64; 16];
    let mut big = Vec::new();
    let means: &mut [f64] = if k <= 16 {
        &mut means[..k]
    } else {
        big.resize(k, 0.0);
        &mut big
    };
    // pass 0: finiteness and the largest |value|, which fixes the scale 2^-e of the window
    let mut amax = 0.0f64;
    for (i, v) in w.iter().enumerate() {
        if !v.is_finite() {
            return Err(i);
        }
        amax = amax.max(v.abs());
    }
    let e = scale_exponent(amax);
    let g = pow2(-e);
    // pass 1: axis sums of the scaled values (|v| 2^-e < 2, so L of them cannot overflow)
    for row in w.chunks_exact(k) {
        for (m, v) in means.iter_mut().zip(row) {
            *m += v * g;
        }
    }
    for m in means.iter_mut() {
        *m = if remove_mean { *m / l as f64 } else { 0.0 };
    }
    // pass 2: eq 3.33 ACC_xyz = sqrt(sum_c (a_c - mean_c)^2), with its sums and extremes
    buf.clear();
    buf.reserve(l);
    let (mut sum, mut sum2, mut peak, mut min) = (0.0, 0.0, f64::NEG_INFINITY, f64::INFINITY);
    if k == 3 {
        let (m0, m1, m2) = (means[0], means[1], means[2]);
        for r in w.chunks_exact(3) {
            let (a, b, c) = (r[0] * g - m0, r[1] * g - m1, r[2] * g - m2);
            let d = a * a + b * b + c * c;
            let s = d.sqrt();
            sum2 += d;
            sum += s;
            peak = peak.max(s);
            min = min.min(s);
            buf.push(s);
        }
    } else {
        for r in w.chunks_exact(k) {
            let d: f64 = r.iter().zip(means.iter()).map(|(v, m)| (v * g - m) * (v * g - m)).sum();
            let s = d.sqrt();
            sum2 += d;
            sum += s;
            peak = peak.max(s);
            min = min.min(s);
            buf.push(s);
        }
    }
    Ok(finish(buf, sum, sum2, peak, min).scaled(e))
}

/// As [`strength`] for sample-major data: `data` is (N, k) row-major (sample n, axis c at
/// data[n k + c]), the layout of a CSV or of a numpy (N, 3) array. Finiteness is checked in
/// the same pass as the statistics.
pub fn strength_interleaved(data: &[f64], k: usize, fs: f64, window_s: f64, remove_mean: bool) -> Result<Strength> {
    if k == 0 {
        return Err(Error::shape("axes per sample", "at least 1", 0));
    }
    if !data.len().is_multiple_of(k) {
        return Err(Error::shape("data length (a multiple of the axes per sample)", k, data.len()));
    }
    let n = data.len() / k;
    if n == 0 {
        return Err(Error::TooShort { needed: 1, got: 0, reason: "the signal is empty".into() });
    }
    check_positive("fs", fs)?;
    let l = window_len(n, fs, window_s)?;
    let nw = n / l;
    // the unused tail must be finite too
    check_finite("acc (after the last window)", &data[nw * l * k..]).map_err(|e| match e {
        Error::NonFinite { index, count, .. } => Error::NonFinite { channel: "acc".into(), index: nw * l * k + index, count },
        other => other,
    })?;
    let stats: std::result::Result<Vec<WinStats>, usize> = data[..nw * l * k]
        .par_chunks(l * k)
        .enumerate()
        .map_init(Vec::new, |buf, (wi, w)| window_stats_interleaved(w, k, remove_mean, buf).map_err(|i| wi * l * k + i))
        .collect();
    match stats {
        Ok(s) => {
            check_stats(&s)?;
            Ok(collect(s, n, l, fs))
        }
        Err(_) => {
            // report the first index and the total count, as every other finiteness check does
            check_finite("acc", data)?;
            Err(Error::invalid("acc", "non-finite", "contains NaN or Inf"))
        }
    }
}

/// Windowed vibration strength of channels `ch` (normally ax, ay, az; any number >= 1).
pub fn strength(ch: &[&[f64]], fs: f64, window_s: f64, remove_mean: bool) -> Result<Strength> {
    check_positive("fs", fs)?;
    let n = super::spectral::check_channels(ch)?;
    let l = window_len(n, fs, window_s)?;
    let stats: Vec<WinStats> = (0..n / l)
        .into_par_iter()
        .with_min_len(4)
        .map_init(Vec::new, |buf, w| window_stats(ch.len(), |c, i| ch[c][i], w * l, l, remove_mean, buf))
        .collect();
    check_stats(&stats)?;
    Ok(collect(stats, n, l, fs))
}

/// ACC_xyz sample by sample (eq 3.33), no windowing or mean removal.
pub fn magnitude(ch: &[&[f64]]) -> Result<Vec<f64>> {
    let n = super::spectral::check_channels(ch)?;
    // sqrt(sum c^2) of the sample scaled by 2^-e (exact), then times 2^e: no overflow of the squares
    let out: Vec<f64> = (0..n)
        .into_par_iter()
        .with_min_len(4096)
        .map(|i| {
            let e = scale_exponent(ch.iter().fold(0.0f64, |m, c| m.max(c[i].abs())));
            let g = pow2(-e);
            ch.iter().map(|c| (c[i] * g) * (c[i] * g)).sum::<f64>().sqrt() * pow2(e)
        })
        .collect();
    if out.iter().any(|v| !v.is_finite()) {
        return Err(Error::invalid("acc", "values near the float64 limit", "ACC_xyz exceeds the float64 range (about 1.8e308)"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn rotating_imbalance_has_constant_strength() {
        // ax = A cos(wt), ay = A sin(wt), az = 1 g: after mean removal ACC_xyz = A for every sample
        let fs = 1000.0;
        let n = 12_345;
        let a = 0.3;
        // 50 Hz: an integer number of periods per 5 s window, so the window means are 0 and 1
        let ax: Vec<f64> = (0..n).map(|i| a * (2.0 * PI * 50.0 * i as f64 / fs).cos()).collect();
        let ay: Vec<f64> = (0..n).map(|i| a * (2.0 * PI * 50.0 * i as f64 / fs).sin()).collect();
        let az = vec![1.0; n];
        let s = strength(&[&ax, &ay, &az], fs, 5.0, true).unwrap();
        assert_eq!(s.n_windows(), 2);
        assert_eq!(s.n_unused, 2345);
        for w in 0..2 {
            assert!((s.mean[w] - a).abs() < 1e-9 && (s.rms[w] - a).abs() < 1e-9 && s.p2p[w] < 1e-9);
            assert!((s.crest[w] - 1.0).abs() < 1e-9);
        }
        let inter: Vec<f64> = (0..n).flat_map(|i| [ax[i], ay[i], az[i]]).collect();
        let si = strength_interleaved(&inter, 3, fs, 5.0, true).unwrap();
        assert_eq!(si.mean, s.mean);
        assert_eq!(si.kurtosis, s.kurtosis);
        let s2 = strength(&[&ax, &ay, &az], fs, 5.0, false).unwrap();
        assert!((s2.rms[0] - (1.0f64 + a * a).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn bad_inputs() {
        let x = vec![0.0; 10];
        assert!(matches!(strength(&[&x], 10.0, 5.0, true), Err(Error::TooShort { .. })));
        assert!(matches!(strength(&[&x], -1.0, 0.5, true), Err(Error::InvalidParameter { .. })));
        assert!(matches!(strength(&[&x], 10.0, 0.01, true), Err(Error::InvalidParameter { .. })));
        assert!(matches!(strength(&[&x, &x[..5]], 10.0, 0.5, true), Err(Error::Shape { .. })));
    }

    #[test]
    fn huge_values_give_exact_figures() {
        // constant 1e300 on three axes without mean removal: ACC_xyz = sqrt(3) 1e300 everywhere
        let data = vec![1e300; 3 * 2048];
        let s = strength_interleaved(&data, 3, 1000.0, 0.5, false).unwrap();
        let want = 3f64.sqrt() * 1e300;
        assert!(s.mean.iter().all(|m| ((m - want) / want).abs() < 1e-14));
        assert!(((s.overall_rms() - want) / want).abs() < 1e-14 && s.overall_mean().is_finite());
        let ch = vec![1e300; 2048];
        let m = magnitude(&[&ch, &ch, &ch]).unwrap();
        assert!(m.iter().all(|v| ((v - want) / want).abs() < 1e-14));
        let s2 = strength(&[&ch, &ch, &ch], 1000.0, 0.5, true).unwrap();
        // a window mean of a constant carries the rounding of its sum (~1e-14 relative)
        assert!(s2.mean.iter().all(|v| v.abs() < 1e-12 * 1e300));
    }
}
