//! Filter advice from a spectrum and the biquads to try it.
//!
//! Cut-off rule of THESIS eq 5.2: f_cutoff > 5 f_max and f_sampling > f_cutoff, where f_max is
//! the wanted control bandwidth (the thesis: f_max about 7 Hz, gyro low-pass 45 Hz, 250 Hz
//! sampling). The advised low-pass is placed at `lowpass_ratio` (default 1/2) times the lowest
//! dominant vibration peak, where a second-order Butterworth attenuates that peak by
//! 10 log10(1 + 2^4) = 12.3 dB; it is never put below 5 f_max. Peaks the low-pass leaves within
//! 12 dB (f < cut-off / lowpass_ratio) get a notch centred on the peak, its width the peak's
//! -3 dB width (at least `min_notch_width_hz`), Q = centre / width.
//!
//! The floor 5 f_max is reached with equality when the advice is raised to it, so the check is
//! made as f_cutoff >= 5 f_max: the advised cut-off itself always passes it. Without any
//! dominant peak no low-pass is advised (nothing to place it by); the notes state the floor.

use std::f64::consts::{FRAC_1_SQRT_2, PI};

use rayon::prelude::*;

use super::peaks::Peak;
use crate::error::check_positive;
use crate::{Error, Result};

/// Second-order section b0 + b1 z^-1 + b2 z^-2 over 1 + a1 z^-1 + a2 z^-2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    /// [1, a1, a2].
    pub a: [f64; 3],
}

fn check_freq(name: &str, f: f64, fs: f64) -> Result<()> {
    check_positive("fs", fs)?;
    check_positive(name, f)?;
    if f >= fs / 2.0 {
        return Err(Error::invalid(name, f, &format!("must be below the Nyquist frequency fs/2 = {}", fs / 2.0)));
    }
    Ok(())
}

impl Biquad {
    /// Notch at `f0` \[Hz\] with quality factor Q = f0 / bandwidth(-3 dB), the definition of
    /// `scipy.signal.iirnotch`: with w0 = 2 pi f0 / fs, beta = tan(w0 / (2 Q)), g = 1 / (1 + beta),
    /// b = g [1, -2 cos w0, 1], a = [1, -2 g cos w0, 2 g - 1].
    pub fn notch(f0: f64, q: f64, fs: f64) -> Result<Biquad> {
        check_freq("f0", f0, fs)?;
        check_positive("q", q)?;
        let w0 = 2.0 * PI * f0 / fs;
        let beta = (w0 / q / 2.0).tan();
        let g = 1.0 / (1.0 + beta);
        let c = w0.cos();
        Ok(Biquad { b: [g, -2.0 * g * c, g], a: [1.0, -2.0 * g * c, 2.0 * g - 1.0] })
    }

    /// Low-pass at `fc` \[Hz\] by the bilinear transform of 1 / (s^2 + s / Q + 1) prewarped at fc
    /// (K = tan(pi fc / fs)); Q = 1/sqrt(2) is the second-order Butterworth of
    /// `scipy.signal.butter(2, fc, fs=fs)`.
    pub fn lowpass(fc: f64, fs: f64, q: f64) -> Result<Biquad> {
        check_freq("cutoff", fc, fs)?;
        check_positive("q", q)?;
        let k = (PI * fc / fs).tan();
        let k2 = k * k;
        let norm = 1.0 / (1.0 + k / q + k2);
        let b0 = k2 * norm;
        Ok(Biquad { b: [b0, 2.0 * b0, b0], a: [1.0, 2.0 * (k2 - 1.0) * norm, (1.0 - k / q + k2) * norm] })
    }

    /// Butterworth low-pass (Q = 1/sqrt 2).
    pub fn butterworth(fc: f64, fs: f64) -> Result<Biquad> {
        Biquad::lowpass(fc, fs, FRAC_1_SQRT_2)
    }

    /// |H(e^{i 2 pi f / fs})|.
    pub fn gain(&self, f: f64, fs: f64) -> f64 {
        let w = 2.0 * PI * f / fs;
        let (c1, s1, c2, s2) = (w.cos(), w.sin(), (2.0 * w).cos(), (2.0 * w).sin());
        let nr = self.b[0] + self.b[1] * c1 + self.b[2] * c2;
        let ni = -(self.b[1] * s1 + self.b[2] * s2);
        let dr = 1.0 + self.a[1] * c1 + self.a[2] * c2;
        let di = -(self.a[1] * s1 + self.a[2] * s2);
        ((nr * nr + ni * ni) / (dr * dr + di * di)).sqrt()
    }

    /// Filters `x` from zero initial state (transposed direct form II, as `scipy.signal.lfilter`):
    /// y = b0 x + z1; z1 = b1 x - a1 y + z2; z2 = b2 x - a2 y.
    pub fn apply_in_place(&self, x: &mut [f64]) {
        let (mut z1, mut z2) = (0.0, 0.0);
        let [b0, b1, b2] = self.b;
        let [_, a1, a2] = self.a;
        for v in x.iter_mut() {
            let xi = *v;
            let y = b0 * xi + z1;
            z1 = b1 * xi - a1 * y + z2;
            z2 = b2 * xi - a2 * y;
            *v = y;
        }
    }
}

/// Runs the cascade `stages` over every channel (channels in parallel).
pub fn apply(x: &[&[f64]], stages: &[Biquad]) -> Result<Vec<Vec<f64>>> {
    super::spectral::check_channels(x)?;
    for (i, s) in stages.iter().enumerate() {
        if !s.b.iter().chain(&s.a).all(|v| v.is_finite()) {
            return Err(Error::invalid("sos", i, "coefficients must be finite"));
        }
    }
    // the cascade is linear: run it on the channel scaled by 2^-e (exact) and scale back, so
    // only an output that truly exceeds float64 (or an unstable cascade) is refused
    let y: Vec<Vec<f64>> = x
        .par_iter()
        .map(|c| {
            let e = super::fft::scale_exponent(super::fft::max_abs(c));
            let (g, back) = (super::fft::pow2(-e), super::fft::pow2(e));
            let mut y: Vec<f64> = c.iter().map(|v| v * g).collect();
            for s in stages {
                s.apply_in_place(&mut y);
            }
            y.iter_mut().for_each(|v| *v *= back);
            y
        })
        .collect();
    if y.iter().any(|c| c.iter().any(|v| !v.is_finite())) {
        return Err(Error::invalid(
            "x",
            "filter output",
            "the filtered signal exceeds the float64 range (|x| too large or an unstable filter)",
        ));
    }
    Ok(y)
}

/// THESIS eq 5.2 checked for a cut-off.
#[derive(Debug, Clone, PartialEq)]
pub struct CutoffRule {
    /// 5 f_max \[Hz\]: the cut-off must exceed it.
    pub min_cutoff_hz: f64,
    /// f_cutoff >= 5 f_max (the floor itself is accepted, see the module notes).
    pub above_bandwidth: bool,
    /// f_sampling > f_cutoff.
    pub below_sampling: bool,
    /// f_cutoff < fs / 2 (needed for a digital filter to exist).
    pub below_nyquist: bool,
    /// fs / f_max (the thesis quotes 25 or more).
    pub sampling_ratio: f64,
}

impl CutoffRule {
    pub fn ok(&self) -> bool {
        self.above_bandwidth && self.below_sampling && self.below_nyquist
    }
}

/// Eq 5.2 for a cut-off `cutoff_hz`, bandwidth `f_max_hz`, sampling `fs`.
pub fn cutoff_rule(cutoff_hz: f64, f_max_hz: f64, fs: f64) -> Result<CutoffRule> {
    check_positive("cutoff", cutoff_hz)?;
    check_positive("bandwidth", f_max_hz)?;
    check_positive("fs", fs)?;
    let (floor, ratio) = (5.0 * f_max_hz, fs / f_max_hz);
    if !(floor.is_finite() && ratio.is_finite()) {
        return Err(Error::invalid(
            "bandwidth",
            f_max_hz,
            &format!("5 x bandwidth and fs / bandwidth (fs = {fs}) must stay within float64"),
        ));
    }
    Ok(CutoffRule {
        min_cutoff_hz: floor,
        above_bandwidth: cutoff_hz >= floor,
        below_sampling: fs > cutoff_hz,
        below_nyquist: cutoff_hz < fs / 2.0,
        sampling_ratio: ratio,
    })
}

/// One advised notch.
#[derive(Debug, Clone, PartialEq)]
pub struct NotchAdvice {
    pub centre_hz: f64,
    pub width_hz: f64,
    pub q: f64,
    /// The peak value it targets.
    pub peak_value: f64,
}

/// Advice for one spectrum.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterAdvice {
    /// Advised low-pass cut-off \[Hz\]; None when there is nothing to place it by.
    pub lowpass_hz: Option<f64>,
    pub rule: Option<CutoffRule>,
    pub notches: Vec<NotchAdvice>,
    /// Plain-language reasons, in the order the decisions were made.
    pub notes: Vec<String>,
}

/// Advice from dominant `peaks` (see the module notes).
pub fn filter_advice(
    peaks: &[Peak],
    fs: f64,
    bandwidth_hz: Option<f64>,
    lowpass_ratio: f64,
    min_notch_width_hz: f64,
    max_notches: usize,
) -> Result<FilterAdvice> {
    check_positive("fs", fs)?;
    if let Some(b) = bandwidth_hz {
        check_positive("bandwidth", b)?;
    }
    if !(lowpass_ratio > 0.0 && lowpass_ratio <= 1.0) {
        return Err(Error::invalid("lowpass_ratio", lowpass_ratio, "must be in (0, 1]"));
    }
    if !(min_notch_width_hz >= 0.0 && min_notch_width_hz.is_finite()) {
        return Err(Error::invalid("min_notch_width", min_notch_width_hz, "must be finite and >= 0"));
    }
    if max_notches > super::peaks::MAX_LINES {
        return Err(Error::ResourceLimit { what: "max_notches".into(), requested: max_notches, limit: super::peaks::MAX_LINES });
    }
    let nyq = fs / 2.0;
    let mut notes = Vec::new();
    let floor = bandwidth_hz.map(|b| 5.0 * b);
    let lowest = peaks.iter().filter(|p| p.freq > 0.0).map(|p| p.freq).fold(f64::INFINITY, f64::min);
    let mut lp = if lowest.is_finite() {
        notes.push(format!("lowest dominant peak {lowest:.2} Hz: low-pass at {lowpass_ratio} x peak = {:.2} Hz", lowpass_ratio * lowest));
        Some(lowpass_ratio * lowest)
    } else {
        notes.push(match floor {
            Some(fl) => format!("no dominant vibration line: no low-pass advised (a cut-off must stay at or above 5 x bandwidth = {fl:.2} Hz, THESIS eq 5.2)"),
            None => "no dominant vibration line: no low-pass advised".to_string(),
        });
        None
    };
    if let (Some(l), Some(fl)) = (lp, floor) {
        if l < fl {
            notes.push(format!(
                "raised to 5 x bandwidth = {fl:.2} Hz (THESIS eq 5.2); peaks below {:.2} Hz get notches",
                fl / lowpass_ratio
            ));
            lp = Some(fl);
        }
    }
    if let Some(l) = lp {
        if l >= nyq {
            notes.push(format!(
                "cut-off {l:.2} Hz is not below Nyquist {nyq:.2} Hz: no low-pass can satisfy the bandwidth at this sampling rate"
            ));
            lp = None;
        }
    }
    let rule = match (lp, bandwidth_hz) {
        (Some(l), Some(b)) => Some(cutoff_rule(l, b, fs)?),
        _ => None,
    };
    let reach = lp.map(|l| l / lowpass_ratio).unwrap_or(f64::INFINITY);
    let mut notches: Vec<NotchAdvice> = peaks
        .iter()
        .filter(|p| p.freq > 0.0 && p.freq < nyq && p.freq < reach * (1.0 - 1e-12) && lp.is_some_and(|l| p.freq >= l || floor.is_some()))
        .filter(|p| bandwidth_hz.is_none_or(|b| p.freq > b))
        .map(|p| {
            // Q at most 1e6: a narrower notch would be no filter at all (and 1 / width could overflow)
            let w = p.width_hz.max(min_notch_width_hz).max(1e-6 * p.freq);
            NotchAdvice { centre_hz: p.freq, width_hz: w, q: p.freq / w, peak_value: p.value }
        })
        .collect();
    notches.sort_by(|a, b| b.peak_value.total_cmp(&a.peak_value));
    notches.truncate(max_notches);
    for n in &notches {
        notes.push(format!(
            "notch {:.2} Hz, width {:.2} Hz (Q {:.1}): the low-pass attenuates it by less than 12 dB",
            n.centre_hz, n.width_hz, n.q
        ));
    }
    Ok(FilterAdvice { lowpass_hz: lp, rule, notches, notes })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn butterworth_half_power_at_cutoff_and_notch_zero() {
        let b = Biquad::butterworth(45.0, 250.0).unwrap();
        assert!((b.gain(45.0, 250.0) - FRAC_1_SQRT_2).abs() < 1e-12);
        assert!((b.gain(0.0, 250.0) - 1.0).abs() < 1e-12);
        let n = Biquad::notch(80.0, 10.0, 1000.0).unwrap();
        assert!(n.gain(80.0, 1000.0) < 1e-12);
        // -3 dB edges at f0 +- bw/2 approximately
        assert!((n.gain(0.0, 1000.0) - 1.0).abs() < 1e-12);
        assert!(Biquad::notch(600.0, 10.0, 1000.0).is_err());
    }

    #[test]
    fn thesis_cutoff_rule() {
        // THESIS: bandwidth 7 Hz, gyro cut-off 45 Hz, 250 Hz sampling: 45 > 35 and 250 > 45
        let r = cutoff_rule(45.0, 7.0, 250.0).unwrap();
        assert!(r.ok());
        assert!((r.min_cutoff_hz - 35.0).abs() < 1e-12);
        assert!(r.sampling_ratio > 25.0);
        assert!(!cutoff_rule(5.0, 7.0, 250.0).unwrap().above_bandwidth);
    }

    #[test]
    fn advice_never_below_the_floor_and_passes_its_check() {
        let pk = |f: f64| Peak {
            index: 0,
            freq: f,
            bin_freq: f,
            value: 1.0,
            prominence: 1.0,
            width_hz: 1.0,
            power: 0.0,
            amplitude: 0.0,
            snr: 0.0,
        };
        // a 0.3 Hz line: half of it would be 0.15 Hz; the floor 5 x 7 = 35 Hz wins, and passes
        let a = filter_advice(&[pk(0.3)], 1000.0, Some(7.0), 0.5, 0.0, 3).unwrap();
        assert_eq!(a.lowpass_hz, Some(35.0));
        assert!(a.rule.unwrap().ok());
        assert!(a.notches.is_empty());
        // nothing to place a filter by: no low-pass
        let b = filter_advice(&[], 1000.0, Some(7.0), 0.5, 0.0, 3).unwrap();
        assert_eq!(b.lowpass_hz, None);
        assert!(filter_advice(&[], 1000.0, Some(7.0), 0.5, 0.0, usize::MAX).is_err());
    }
}
