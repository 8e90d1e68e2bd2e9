//! Spectral peaks: dominant frequencies with magnitude, prominence and width; harmonics of a
//! rotor frequency (given, or estimated from the spectrum); band RMS.
//!
//! Inputs are a one-sided spectrum `pxx` on uniformly spaced frequencies `f` (df = f1 - f0), as
//! returned by Welch. For density scaling [units^2/Hz] the power of a peak is the integral
//! sum_j P_j df over its main lobe (bins within 30 dB of the top, bounded by the minima that
//! separate it from its neighbours), and a sinusoid's amplitude is sqrt(2 power). For spectrum
//! scaling [units^2] the power is the top value itself (exact for a tone centred on a bin).
//!
//! Band: every function that takes `fmin`/`fmax` reports only lines inside [fmin, fmax]: the
//! peaks, the rotor estimate (its fundamental, not only the line it was derived from) and the
//! harmonics (expected frequency and the bin found for it). Counts (`max_peaks`, harmonics)
//! are at most [`MAX_LINES`].
//!
//! Range: sums over bins are formed after scaling by a power of two (exact), so finite spectra
//! give finite powers unless the power itself exceeds float64 (then an error names `pxx`);
//! a signal-to-noise ratio saturates at `f64::MAX` (a band median of 0).

use super::fft::{pow2, scale_exponent};
use super::spectral::Scaling;
use crate::error::check_finite;
use crate::{Error, Result};

/// Largest number of peaks or harmonics a call may ask for.
pub const MAX_LINES: usize = 10_000;

fn check_count(what: &str, n: usize) -> Result<()> {
    if n > MAX_LINES {
        return Err(Error::ResourceLimit { what: what.into(), requested: n, limit: MAX_LINES });
    }
    Ok(())
}

/// value / median, saturating at f64::MAX (also for a median of 0).
fn snr(value: f64, med: f64) -> f64 {
    if med > 0.0 {
        (value / med).min(f64::MAX)
    } else {
        f64::MAX
    }
}

/// sqrt(2 power) without forming 2 power (which could overflow).
fn amplitude(power: f64) -> f64 {
    std::f64::consts::SQRT_2 * power.sqrt()
}

fn power_range(power: f64) -> Result<f64> {
    if power.is_finite() {
        Ok(power)
    } else {
        Err(Error::invalid("pxx", "values near the float64 limit", "the power of a peak exceeds the float64 range; rescale the spectrum"))
    }
}

/// One spectral peak.
#[derive(Debug, Clone, PartialEq)]
pub struct Peak {
    pub index: usize,
    /// Frequency of the peak \[Hz\]: the top bin refined by a parabola through the logarithms of
    /// the three bins around it (exact for a Gaussian-shaped lobe; within a few % of a bin for
    /// Hann-windowed tones).
    pub freq: f64,
    /// Frequency of the top bin itself \[Hz\].
    pub bin_freq: f64,
    /// Spectrum value at the top [units of pxx].
    pub value: f64,
    /// Height above the higher of the two bases (scipy.signal.peak_prominences definition).
    pub prominence: f64,
    /// Full width where the spectrum falls to half of `value` (-3 dB), linearly interpolated
    /// and limited by the bases \[Hz\].
    pub width_hz: f64,
    /// Power of the peak [units^2] (see the module notes).
    pub power: f64,
    /// sqrt(2 power): amplitude of the equivalent sinusoid \[units\].
    pub amplitude: f64,
    /// Ratio of `value` to the median of the spectrum in the searched band.
    pub snr: f64,
}

/// Peak-search options.
#[derive(Debug, Clone, PartialEq)]
pub struct PeakOptions {
    /// Largest number of peaks returned.
    pub max_peaks: usize,
    /// A peak's value must be at least `min_snr` times the band median (linear ratio).
    pub min_snr: f64,
    pub fmin: Option<f64>,
    pub fmax: Option<f64>,
    pub scaling: Scaling,
}

impl Default for PeakOptions {
    fn default() -> Self {
        PeakOptions { max_peaks: 5, min_snr: 10.0, fmin: None, fmax: None, scaling: Scaling::Density }
    }
}

/// Validated spectrum: df and the searched index range [lo, hi).
fn check_spectrum(f: &[f64], p: &[f64], fmin: Option<f64>, fmax: Option<f64>) -> Result<(f64, usize, usize)> {
    if f.len() != p.len() {
        return Err(Error::shape("pxx (length of f)", f.len(), p.len()));
    }
    if f.len() < 3 {
        return Err(Error::TooShort { needed: 3, got: f.len(), reason: "a spectrum needs at least 3 bins".into() });
    }
    check_finite("f", f)?;
    check_finite("pxx", p)?;
    if let Some(i) = p.iter().position(|v| *v < 0.0) {
        return Err(Error::invalid("pxx", p[i], &format!("power values must be >= 0 (index {i})")));
    }
    let df = f[1] - f[0];
    if !(df > 0.0) || f.windows(2).any(|w| ((w[1] - w[0]) - df).abs() > 1e-6 * df) {
        return Err(Error::invalid("f", "spacing", "frequencies must be uniformly spaced and increasing"));
    }
    for (name, v) in [("fmin", fmin), ("fmax", fmax)] {
        if let Some(v) = v {
            if !v.is_finite() {
                return Err(Error::invalid(name, v, "must be finite"));
            }
        }
    }
    let lo = fmin.map(|v| f.partition_point(|x| *x < v)).unwrap_or(0);
    let hi = fmax.map(|v| f.partition_point(|x| *x <= v)).unwrap_or(f.len());
    if hi <= lo + 2 {
        return Err(Error::invalid("fmin/fmax", format!("{fmin:?}/{fmax:?}"), "the band must contain at least 3 bins"));
    }
    Ok((df, lo, hi))
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_unstable_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Bases of the peak at `i` within [lo, hi): the lowest points between it and the nearest
/// strictly higher sample on each side (or the band edge).
fn bases(p: &[f64], i: usize, lo: usize, hi: usize) -> (usize, usize) {
    let v = p[i];
    let (mut l, mut lb) = (i, i);
    while l > lo {
        l -= 1;
        if p[l] > v {
            break;
        }
        if p[l] < p[lb] {
            lb = l;
        }
    }
    let (mut r, mut rb) = (i, i);
    while r + 1 < hi {
        r += 1;
        if p[r] > v {
            break;
        }
        if p[r] < p[rb] {
            rb = r;
        }
    }
    (lb, rb)
}

/// Power of the lobe around `i` bounded by [lb, rb]: bins within 30 dB of p[i].
fn lobe_power(p: &[f64], i: usize, lb: usize, rb: usize, df: f64, scaling: Scaling) -> f64 {
    if scaling == Scaling::Spectrum {
        return p[i];
    }
    let floor = p[i] * 1e-3;
    // the sum is formed on values scaled by 2^-e (exact), e from the top value
    let e = scale_exponent(p[i]);
    let g = pow2(-e);
    let mut s = p[i] * g;
    let mut j = i;
    while j > lb && p[j - 1] > floor {
        j -= 1;
        s += p[j] * g;
    }
    let mut j = i;
    while j < rb && p[j + 1] > floor {
        j += 1;
        s += p[j] * g;
    }
    // integral of the density over the lobe: sum P_j df [units^2]
    s * df * pow2(e)
}

fn half_width(p: &[f64], i: usize, lb: usize, rb: usize, df: f64) -> f64 {
    let h = p[i] / 2.0;
    let mut l = i as f64;
    let mut j = i;
    while j > lb {
        if p[j - 1] <= h {
            // interpolate between j-1 and j
            l = (j - 1) as f64 + (h - p[j - 1]) / (p[j] - p[j - 1]);
            break;
        }
        j -= 1;
        l = j as f64;
    }
    let mut r = i as f64;
    let mut j = i;
    while j < rb {
        if p[j + 1] <= h {
            r = j as f64 + (p[j] - h) / (p[j] - p[j + 1]);
            break;
        }
        j += 1;
        r = j as f64;
    }
    (r - l) * df
}

/// Offset in bins of the vertex of the parabola through ln p at top-1, top, top+1
/// (delta = (l - r) / (2 (l - 2 c + r)), clamped to +-0.5; 0 when a neighbour is 0).
fn refine(p: &[f64], top: usize) -> f64 {
    if top == 0 || top + 1 >= p.len() || p[top - 1] <= 0.0 || p[top + 1] <= 0.0 || p[top] <= 0.0 {
        return 0.0;
    }
    let (l, c, r) = (p[top - 1].ln(), p[top].ln(), p[top + 1].ln());
    let den = l - 2.0 * c + r;
    if den >= 0.0 {
        return 0.0;
    }
    (0.5 * (l - r) / den).clamp(-0.5, 0.5)
}

/// Dominant peaks, the `max_peaks` most prominent, returned by decreasing value.
pub fn find_peaks(f: &[f64], p: &[f64], o: &PeakOptions) -> Result<Vec<Peak>> {
    let (df, lo, hi) = check_spectrum(f, p, o.fmin, o.fmax)?;
    check_count("max_peaks", o.max_peaks)?;
    if !(o.min_snr >= 0.0) || !o.min_snr.is_finite() {
        return Err(Error::invalid("min_snr", o.min_snr, "must be finite and >= 0"));
    }
    let med = median(&p[lo..hi]);
    let thr = o.min_snr * med;
    let mut out = Vec::new();
    // Both neighbours of a peak lie inside the band, so a maximum on a band edge (whose
    // outside neighbour happens to be lower) is not reported: it has no prominence in the band.
    let mut i = lo + 1;
    while i + 1 < hi {
        if p[i] > p[i - 1] && p[i] >= thr {
            // walk over a plateau; a peak must come down on the right
            let mut j = i;
            while j + 1 < hi && p[j + 1] == p[i] {
                j += 1;
            }
            if j + 1 < hi && p[j + 1] < p[i] {
                let top = (i + j) / 2;
                let (lb, rb) = bases(p, top, lo, hi);
                let prominence = p[top] - p[lb].max(p[rb]);
                let power = power_range(lobe_power(p, top, lb, rb, df, o.scaling))?;
                out.push(Peak {
                    index: top,
                    freq: f[top] + refine(p, top) * df,
                    bin_freq: f[top],
                    value: p[top],
                    prominence,
                    width_hz: half_width(p, top, lb, rb, df),
                    power,
                    amplitude: amplitude(power),
                    snr: snr(p[top], med),
                });
            }
            i = j + 1;
        } else {
            i += 1;
        }
    }
    out.sort_by(|a, b| b.prominence.total_cmp(&a.prominence));
    out.truncate(o.max_peaks);
    out.sort_by(|a, b| b.value.total_cmp(&a.value));
    Ok(out)
}

/// One harmonic of the rotor frequency.
#[derive(Debug, Clone, PartialEq)]
pub struct Harmonic {
    pub order: usize,
    /// order x f0 \[Hz\].
    pub expected_hz: f64,
    /// Frequency of the largest bin within the tolerance \[Hz\].
    pub freq: f64,
    pub value: f64,
    pub power: f64,
    pub amplitude: f64,
    /// value / band median.
    pub snr: f64,
}

/// Search half-width around h f0: max(2 df, 3 % of h f0).
fn tolerance(h: usize, f0: f64, df: f64) -> f64 {
    (2.0 * df).max(0.03 * h as f64 * f0)
}

/// The first `n` harmonics of `f0` \[Hz\] that lie below the last frequency.
pub fn harmonics(f: &[f64], p: &[f64], f0: f64, n: usize, scaling: Scaling) -> Result<Vec<Harmonic>> {
    harmonics_in_band(f, p, f0, n, scaling, None, None)
}

/// The harmonics h f0, h = 1..n, whose expected frequency lies in [fmin, fmax] (default: the
/// whole spectrum); each is searched within +-max(2 df, 3 % of h f0) of h f0, clipped to the
/// band, so the bin reported is in the band too. snr is relative to the band median.
pub fn harmonics_in_band(
    f: &[f64],
    p: &[f64],
    f0: f64,
    n: usize,
    scaling: Scaling,
    fmin: Option<f64>,
    fmax: Option<f64>,
) -> Result<Vec<Harmonic>> {
    crate::error::check_positive("rotor_hz", f0)?;
    check_count("n_harmonics", n)?;
    let (df, lo, hi) = check_spectrum(f, p, fmin, fmax)?;
    let med = median(&p[lo..hi]);
    let (first, last) = (f[lo], f[hi - 1]);
    let mut out = Vec::new();
    for h in 1..=n {
        let e = h as f64 * f0;
        if e > last {
            break;
        }
        if e < first {
            continue;
        }
        let t = tolerance(h, f0, df);
        let a = f.partition_point(|x| *x < e - t).clamp(lo, hi - 1);
        let b = f.partition_point(|x| *x <= e + t).max(a + 1).min(hi);
        let top = (a..b).max_by(|x, y| p[*x].total_cmp(&p[*y])).unwrap_or(a);
        let power = power_range(lobe_power(p, top, a.saturating_sub(2).max(lo), (b + 1).min(hi - 1), df, scaling))?;
        out.push(Harmonic {
            order: h,
            expected_hz: e,
            freq: f[top],
            value: p[top],
            power,
            amplitude: amplitude(power),
            snr: snr(p[top], med),
        });
    }
    Ok(out)
}

/// Rotor frequency estimate: among the dominant peaks (and 1/2, 1/3 of them), the f0 whose
/// harmonic series explains the spectrum best. Score = sum over orders 1..n of ln(snr) for
/// harmonics with snr >= min_snr, minus ln(min_snr) for every order below the highest matched
/// one that has no such harmonic (so subharmonics of the true f0 lose); the winner is refined by
/// a least-squares fit over its matched harmonics (below). Only fundamentals
/// inside [fmin, fmax] are candidates and only harmonics inside the band count. None without
/// a peak in the band ("no rotor line found").
pub fn estimate_rotor(f: &[f64], p: &[f64], n: usize, o: &PeakOptions) -> Result<Option<f64>> {
    check_count("n_harmonics", n)?;
    let mut po = o.clone();
    po.max_peaks = po.max_peaks.max(8);
    let pk = find_peaks(f, p, &po)?;
    let mut best: Option<(f64, f64)> = None;
    let pen = o.min_snr.max(1.0 + 1e-9).ln();
    let (lo_hz, hi_hz) = (o.fmin.unwrap_or(f[0]), o.fmax.unwrap_or(f[f.len() - 1]));
    for c in &pk {
        for d in 1..=3usize {
            let f0 = c.freq / d as f64;
            if !(f0 > f[1] - f[0]) || f0 < lo_hz || f0 > hi_hz {
                continue;
            }
            let hs = harmonics_in_band(f, p, f0, n.max(1), o.scaling, o.fmin, o.fmax)?;
            let matched: Vec<bool> = hs.iter().map(|h| h.snr >= o.min_snr).collect();
            let top = matched.iter().rposition(|m| *m);
            let Some(top) = top else { continue };
            let gain: f64 = hs.iter().zip(&matched).filter(|(_, m)| **m).map(|(h, _)| h.snr.ln()).sum();
            let missing = matched[..top].iter().filter(|m| !**m).count() as f64;
            let score = gain - pen * missing;
            let better = match best {
                None => true,
                Some((bs, bf)) => score > bs + 1e-9 || ((score - bs).abs() <= 1e-9 && f0 < bf),
            };
            if better {
                best = Some((score, f0));
            }
        }
    }
    let Some((_, f0)) = best else { return Ok(None) };
    // Refinement: candidates come from single peaks (or their halves / thirds), so f0 is off by
    // up to the 3 % harmonic tolerance; the least-squares fit of f_h = h f0 over the matched
    // harmonics, f0 = sum h f_h / sum h^2 with f_h the parabola-refined top of each, is within
    // a fraction of a bin.
    let df = f[1] - f[0];
    let hs = harmonics_in_band(f, p, f0, n.max(1), o.scaling, o.fmin, o.fmax)?;
    let (mut num, mut den) = (0.0, 0.0);
    for h in hs.iter().filter(|h| h.snr >= o.min_snr) {
        let idx = (((h.freq - f[0]) / df).round() as usize).min(f.len() - 1);
        let fh = f[idx] + refine(p, idx) * df;
        num += h.order as f64 * fh;
        den += (h.order * h.order) as f64;
    }
    let fit = if den > 0.0 { num / den } else { f0 };
    Ok(Some(if fit.is_finite() { fit.clamp(lo_hz.max(f[0]), hi_hz.min(f[f.len() - 1])) } else { f0 }))
}

/// RMS in the band lo <= f < hi from a density spectrum: sqrt(sum P_k df) \[units\].
pub fn band_rms(f: &[f64], p: &[f64], lo: f64, hi: f64) -> Result<f64> {
    let (df, _, _) = check_spectrum(f, p, None, None)?;
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err(Error::invalid("band", format!("[{lo}, {hi})"), "needs finite lo < hi"));
    }
    // the sum of values scaled by 2^-e (e even, exact); sqrt(2^e s df) = 2^(e/2) sqrt(s df)
    let sel = || f.iter().zip(p).filter(|(x, _)| **x >= lo && **x < hi).map(|(_, v)| *v);
    let mut e = scale_exponent(sel().fold(0.0, f64::max));
    e += e.rem_euclid(2);
    let g = pow2(-e);
    let s: f64 = sel().map(|v| v * g).sum();
    let r = (s * df).sqrt() * pow2(e / 2);
    if !r.is_finite() {
        return Err(Error::invalid("pxx", "values near the float64 limit", "the band RMS exceeds the float64 range"));
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic() -> (Vec<f64>, Vec<f64>) {
        // flat floor 1e-4 with narrow peaks at 50 Hz (1.0) and 100 Hz (0.25), df = 0.5 Hz
        let f: Vec<f64> = (0..1001).map(|k| k as f64 * 0.5).collect();
        let p: Vec<f64> =
            f.iter().map(|x| 1e-4 + (-(x - 50.0f64).powi(2) / 0.5).exp() + 0.25 * (-(x - 100.0f64).powi(2) / 0.5).exp()).collect();
        (f, p)
    }

    #[test]
    fn finds_two_peaks_and_rotor() {
        let (f, p) = synthetic();
        let pk = find_peaks(&f, &p, &PeakOptions::default()).unwrap();
        assert_eq!(pk.len(), 2);
        assert!((pk[0].freq - 50.0).abs() < 1e-9 && pk[0].bin_freq == 50.0);
        assert!((pk[1].freq - 100.0).abs() < 1e-9);
        // Gaussian exp(-d^2 / 0.5): half height at d = sqrt(0.5 ln 2); width 2 d = 1.1774 Hz
        assert!((pk[0].width_hz - 2.0 * (0.5f64 * 2f64.ln()).sqrt()).abs() < 0.1);
        let f0 = estimate_rotor(&f, &p, 4, &PeakOptions::default()).unwrap().unwrap();
        assert_eq!(f0, 50.0);
        let h = harmonics(&f, &p, 50.0, 3, Scaling::Density).unwrap();
        assert_eq!(h.len(), 3);
        assert_eq!(h[1].freq, 100.0);
        assert!(h[2].snr < 2.0);
        let r = band_rms(&f, &p, 0.0, 1000.0).unwrap();
        assert!(r > 0.0);
        assert!(band_rms(&f, &p, 2.0, 1.0).is_err());
        assert!(find_peaks(&f[..10], &p, &PeakOptions::default()).is_err());
    }

    #[test]
    fn every_reported_line_is_in_the_band() {
        // lines at 25.5, 51 and 76.5 Hz: 3rd, 6th and 9th harmonics of 8.5 Hz
        let f: Vec<f64> = (0..1001).map(|k| k as f64 * 0.5).collect();
        let p: Vec<f64> = f.iter().map(|x| 1e-4 + [25.5, 51.0, 76.5].iter().map(|c| (-(x - c).powi(2) / 0.5).exp()).sum::<f64>()).collect();
        let o = PeakOptions { fmin: Some(20.0), fmax: Some(60.0), ..Default::default() };
        let f0 = estimate_rotor(&f, &p, 5, &o).unwrap().unwrap();
        assert!((20.0..=60.0).contains(&f0));
        let hs = harmonics_in_band(&f, &p, 8.5, 10, Scaling::Density, Some(20.0), Some(60.0)).unwrap();
        assert_eq!(hs.iter().map(|h| h.order).collect::<Vec<_>>(), vec![3, 4, 5, 6, 7]);
        assert!(hs.iter().all(|h| (20.0..=60.0).contains(&h.freq)));
        // no line in the band: no rotor
        let o2 = PeakOptions { fmin: Some(100.0), ..Default::default() };
        assert_eq!(estimate_rotor(&f, &p, 5, &o2).unwrap(), None);
        assert!(matches!(harmonics(&f, &p, 1e-300, MAX_LINES + 1, Scaling::Density), Err(Error::ResourceLimit { .. })));
    }

    #[test]
    fn huge_spectra_give_finite_powers() {
        let f: Vec<f64> = (0..101).map(|k| k as f64).collect();
        let mut p = vec![1e300; 101];
        p[50] = 1.5e308;
        let pk = find_peaks(&f, &p, &PeakOptions { min_snr: 1.0, ..Default::default() });
        // the lobe power 1.5e308 + 2 x 1e300 is finite; its amplitude too
        let pk = pk.unwrap();
        assert!(pk[0].power.is_finite() && pk[0].amplitude.is_finite());
        assert!(band_rms(&f, &p, 0.0, 100.0).unwrap().is_finite());
    }
}
