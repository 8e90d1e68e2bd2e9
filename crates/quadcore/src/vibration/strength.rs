//! Vibration strength (THESIS eq 3.33) and windowed time-domain statistics.
//!
//! ACC_xyz[n] = sqrt(ax[n]^2 + ay[n]^2 + az[n]^2) [units of the accelerometer, g or m/s^2],
//! evaluated on consecutive, non-overlapping windows of L = round(window fs) samples (5 s in
//! the thesis). With `remove_mean` each axis has its window mean (gravity and bias) removed
//! first, so the figure measures vibration only; without it the static 1 g is included.
//! A trailing part shorter than one window is not used (reported as `n_unused`).

use rayon::prelude::*;

use crate::error::check_positive;
use crate::{Error, Result};

/// Statistics of ACC_xyz per window.
#[derive(Debug, Clone, Default)]
pub struct Strength {
    /// Window length in samples.
    pub window_len: usize,
    /// Start of each window [s], t = start index / fs.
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
    /// Mean strength over all windows (equal lengths, so also the mean over all samples used).
    pub fn overall_mean(&self) -> f64 {
        self.mean.iter().sum::<f64>() / self.mean.len().max(1) as f64
    }
    /// RMS over all samples used: sqrt(mean of window rms^2).
    pub fn overall_rms(&self) -> f64 {
        (self.rms.iter().map(|r| r * r).sum::<f64>() / self.rms.len().max(1) as f64).sqrt()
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

fn window_stats(ch: &[&[f64]], s: usize, l: usize, remove_mean: bool, buf: &mut Vec<f64>) -> WinStats {
    buf.clear();
    buf.resize(l, 0.0);
    for c in ch {
        let seg = &c[s..s + l];
        let m = if remove_mean { seg.iter().sum::<f64>() / l as f64 } else { 0.0 };
        buf.iter_mut().zip(seg).for_each(|(b, v)| *b += (v - m) * (v - m));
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
    let lf = l as f64;
    let mean = sum / lf;
    let rms = (sum2 / lf).sqrt();
    // central moments m2, m4 (second pass over the window, cache-resident)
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

/// Windowed vibration strength of channels `ch` (normally ax, ay, az; any number >= 1).
pub fn strength(ch: &[&[f64]], fs: f64, window_s: f64, remove_mean: bool) -> Result<Strength> {
    check_positive("fs", fs)?;
    check_positive("window", window_s)?;
    let n = super::spectral::check_channels(ch)?;
    let lf = (window_s * fs).round();
    if !(lf >= 2.0) {
        return Err(Error::invalid("window", window_s, &format!("window x fs must be at least 2 samples (fs = {fs})")));
    }
    if lf > n as f64 {
        return Err(Error::TooShort { needed: lf as usize, got: n, reason: format!("one {window_s} s window at {fs} Hz") });
    }
    let l = lf as usize;
    let nw = n / l;
    let stats: Vec<WinStats> = (0..nw)
        .into_par_iter()
        .with_min_len(4)
        .map_init(Vec::new, |buf, w| window_stats(ch, w * l, l, remove_mean, buf))
        .collect();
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
    Ok(out)
}

/// ACC_xyz sample by sample (eq 3.33), no windowing or mean removal.
pub fn magnitude(ch: &[&[f64]]) -> Result<Vec<f64>> {
    let n = super::spectral::check_channels(ch)?;
    Ok((0..n).into_par_iter().with_min_len(4096).map(|i| ch.iter().map(|c| c[i] * c[i]).sum::<f64>().sqrt()).collect())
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
}
