//! Step responses of a closed loop from ordinary flight data: setpoint `r(t)` -> measured
//! rate `y(t)`, estimated by regularised deconvolution over overlapping windows.
//!
//! Owns: the windowed deconvolution, the quality weighting of the windows, the mean response
//! with its spread and the step metrics. Leaves to others: turning a log into a setpoint and a
//! rate on one uniform grid (the Python layer `quadid.logs.rate_loop`).
//!
//! Algorithm, per record (an experiment without gaps) and per window `k` of `L` samples
//! starting every `hop = L - round(overlap L)` samples (hop >= 1):
//!
//! ```text
//! x = w . r[s_k .. s_k + L],  z = w . y[s_k .. s_k + L]     w: Tukey taper (alpha = taper;
//!                                                          0 rectangular, 1 Hann)
//! X, Z = FFT of x, z zero-padded to M = next power of two >= 2 L (no circular wrap of the
//!        first L lags)
//! H(f) = Z(f) X*(f) / (|X(f)|^2 + lambda),  lambda = reg * mean_f |X(f)|^2   (Tikhonov)
//! h = IFFT(H)[0 .. R],  s_k(t_j) = sum_{i <= j} h_i   (unit-step response, t_j = j ts)
//! ```
//!
//! `lambda` scales with the window's own input power, so the estimate does not depend on the
//! units of the setpoint. Before the transform both windows are divided by their largest
//! magnitudes (undone on `h`), so inputs near the f64 range do not overflow.
//!
//! Quality: the activity of a window is the standard deviation `a_k` of the setpoint over
//! the window (untapered). A window is usable when `a_k > 0` and `a_k >= min_activity`;
//! others carry too little input to deconvolve and are left out. Usable windows are weighted
//! by `a_k`: mean response `m = sum a_k s_k / sum a_k`, spread the weighted standard deviation
//! `sqrt(sum a_k (s_k - m)^2 / sum a_k)`.
//!
//! Metrics of `m` (times in seconds from the step): final value `y_ss` the mean of the last
//! `ceil(R / 5)` samples; rise time from the first crossing of `0.1 y_ss` to the first of
//! `0.9 y_ss` (linear interpolation between samples); overshoot `100 (max m - y_ss) / y_ss`
//! percent (0 when the peak does not exceed `y_ss`); settling time the time after which `m`
//! stays within `settle_band |y_ss|` of `y_ss` (the sample after the last excursion). The
//! metrics need `y_ss > 0` (a loop that follows its setpoint); otherwise they are `None`.
//!
//! Deterministic: no randomness, windows are processed in a fixed order and summed
//! sequentially, so the same input gives bit-identical output on every run and thread count.

use realfft::num_complex::Complex;
use realfft::RealFftPlanner;

use crate::error::{check_finite, Error, Result};

/// Largest window (samples).
pub const MAX_WINDOW: usize = 1 << 20;
/// Largest number of per-window response samples kept (windows x response length).
pub const MAX_CELLS: usize = 50_000_000;

/// Settings of [`step_response`].
#[derive(Debug, Clone, PartialEq)]
pub struct StepOptions {
    /// Window length `L` \[samples\], 16 ..= [`MAX_WINDOW`].
    pub window: usize,
    /// Fraction of a window shared with the next, in `[0, 1)`.
    pub overlap: f64,
    /// Tukey taper fraction in `[0, 1]` (0 rectangular, 1 Hann).
    pub taper: f64,
    /// Length `R` of the step response \[samples\], 2 ..= `window`.
    pub response: usize,
    /// Regulariser relative to the mean input power of a window, > 0.
    pub reg: f64,
    /// Smallest setpoint standard deviation of a usable window (setpoint units), >= 0.
    pub min_activity: f64,
    /// Settling band relative to the final value, in (0, 1).
    pub settle_band: f64,
}

impl StepOptions {
    /// Defaults for a loop sampled every `ts` seconds: 1 s windows overlapping by half, Hann
    /// taper, 0.5 s responses, `reg = 1e-3`, no activity floor, 2 % settling band.
    pub fn for_ts(ts: f64) -> StepOptions {
        let n = |s: f64| ((s / ts).round() as usize).max(16);
        StepOptions { window: n(1.0), overlap: 0.5, taper: 1.0, response: n(0.5), reg: 1e-3, min_activity: 0.0, settle_band: 0.02 }
    }

    fn validate(&self) -> Result<()> {
        if self.window < 16 {
            return Err(Error::invalid("window", self.window, "at least 16 samples"));
        }
        if self.window > MAX_WINDOW {
            return Err(Error::ResourceLimit { what: "window (samples)".into(), requested: self.window, limit: MAX_WINDOW });
        }
        if !(self.overlap.is_finite() && (0.0..1.0).contains(&self.overlap)) {
            return Err(Error::invalid("overlap", self.overlap, "a fraction in [0, 1)"));
        }
        if !(self.taper.is_finite() && (0.0..=1.0).contains(&self.taper)) {
            return Err(Error::invalid("taper", self.taper, "a fraction in [0, 1]"));
        }
        if self.response < 2 || self.response > self.window {
            return Err(Error::invalid("response", self.response, &format!("2 ..= window ({}) samples", self.window)));
        }
        if !(self.reg.is_finite() && self.reg > 0.0) {
            return Err(Error::invalid("reg", self.reg, "a finite number > 0"));
        }
        if !(self.min_activity.is_finite() && self.min_activity >= 0.0) {
            return Err(Error::invalid("min_activity", self.min_activity, "a finite number >= 0"));
        }
        if !(self.settle_band.is_finite() && self.settle_band > 0.0 && self.settle_band < 1.0) {
            return Err(Error::invalid("settle_band", self.settle_band, "a fraction in (0, 1)"));
        }
        Ok(())
    }

    /// Samples between the starts of two windows.
    pub fn hop(&self) -> usize {
        (self.window - (self.overlap * self.window as f64).round() as usize).max(1)
    }
}

/// One analysis window.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowInfo {
    /// Index of the record the window lies in.
    pub record: usize,
    /// First sample of the window in its record.
    pub start: usize,
    /// Setpoint standard deviation over the window (setpoint units).
    pub activity: f64,
    /// Whether the window entered the mean.
    pub used: bool,
}

/// Result of [`step_response`].
#[derive(Debug, Clone, PartialEq)]
pub struct StepResponse {
    pub ts: f64,
    /// Weighted mean unit-step response at `t_j = j ts`, `j = 0..R`.
    pub mean: Vec<f64>,
    /// Weighted standard deviation of the window responses around the mean.
    pub spread: Vec<f64>,
    /// The step response of every usable window (in window order).
    pub responses: Vec<Vec<f64>>,
    /// Weights of the usable windows (their activity), same order as `responses`.
    pub weights: Vec<f64>,
    /// Every window, usable or not.
    pub windows: Vec<WindowInfo>,
    pub final_value: f64,
    pub peak: f64,
    pub peak_time: f64,
    pub rise_time: Option<f64>,
    pub overshoot: Option<f64>,
    pub settling_time: Option<f64>,
    /// The options used.
    pub options: StepOptions,
}

impl StepResponse {
    /// Number of usable windows.
    pub fn n_used(&self) -> usize {
        self.responses.len()
    }
}

/// Tukey window of length `n` with taper fraction `alpha` (symmetric: w\[0\] = w[n-1]).
pub fn tukey(n: usize, alpha: f64) -> Vec<f64> {
    use std::f64::consts::PI;
    if n < 2 || alpha <= 0.0 {
        return vec![1.0; n];
    }
    (0..n)
        .map(|i| {
            let x = i as f64 / (n - 1) as f64;
            if x < alpha / 2.0 {
                0.5 * (1.0 - (2.0 * PI * x / alpha).cos())
            } else if x > 1.0 - alpha / 2.0 {
                0.5 * (1.0 - (2.0 * PI * (1.0 - x) / alpha).cos())
            } else {
                1.0
            }
        })
        .collect()
}

fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// Standard deviation of `x` (population), computed on `x / max|x|` so it cannot overflow.
fn sd(x: &[f64]) -> f64 {
    let s = max_abs(x);
    if s == 0.0 || x.is_empty() {
        return 0.0;
    }
    let n = x.len() as f64;
    let mean = x.iter().map(|v| v / s).sum::<f64>() / n;
    let var = x.iter().map(|v| (v / s - mean).powi(2)).sum::<f64>() / n;
    s * var.sqrt()
}

/// Step response of one window (see the module documentation for the equations).
struct Deconv {
    taper: Vec<f64>,
    m: usize,
    fwd: std::sync::Arc<dyn realfft::RealToComplex<f64>>,
    inv: std::sync::Arc<dyn realfft::ComplexToReal<f64>>,
}

impl Deconv {
    fn new(opts: &StepOptions) -> Deconv {
        let m = (2 * opts.window).next_power_of_two();
        let mut planner = RealFftPlanner::<f64>::new();
        Deconv { taper: tukey(opts.window, opts.taper), m, fwd: planner.plan_fft_forward(m), inv: planner.plan_fft_inverse(m) }
    }

    fn spectrum(&self, x: &[f64], scale: f64) -> Result<Vec<Complex<f64>>> {
        let mut buf = vec![0.0; self.m];
        for ((b, v), w) in buf.iter_mut().zip(x).zip(&self.taper) {
            *b = v / scale * w;
        }
        let mut out = self.fwd.make_output_vec();
        self.fwd.process(&mut buf, &mut out).map_err(|e| Error::NoConvergence { what: "forward FFT".into(), reason: e.to_string() })?;
        Ok(out)
    }

    fn step(&self, r: &[f64], y: &[f64], opts: &StepOptions) -> Result<Vec<f64>> {
        let (sr, sy) = (max_abs(r), max_abs(y));
        let sy = if sy > 0.0 { sy } else { 1.0 };
        let xs = self.spectrum(r, sr)?;
        let zs = self.spectrum(y, sy)?;
        let power: f64 = xs.iter().map(|c| c.norm_sqr()).sum::<f64>() / xs.len() as f64;
        let lambda = opts.reg * power;
        let mut hs: Vec<Complex<f64>> = zs.iter().zip(&xs).map(|(z, x)| z * x.conj() / (x.norm_sqr() + lambda)).collect();
        // The DC and Nyquist bins of a real signal's spectrum are real.
        let last = hs.len() - 1;
        hs[0].im = 0.0;
        hs[last].im = 0.0;
        let mut h = self.inv.make_output_vec();
        self.inv.process(&mut hs, &mut h).map_err(|e| Error::NoConvergence { what: "inverse FFT".into(), reason: e.to_string() })?;
        // realfft's inverse is unnormalised (factor M); undo it and the window scaling.
        let k = sy / sr / self.m as f64;
        let mut acc = 0.0;
        Ok(h[..opts.response]
            .iter()
            .map(|v| {
                acc += v * k;
                acc
            })
            .collect())
    }
}

/// Estimates the closed-loop unit-step response setpoint -> output from records
/// `(setpoint, output)` sampled every `ts` seconds (see the module documentation).
///
/// Errors: `InvalidParameter` for options out of range or a bad `ts`, `Shape` for records of
/// unequal lengths, `NonFinite` for NaN/Inf samples, `TooShort` when no record holds a window
/// or no window is usable, `ResourceLimit` when windows x response exceeds [`MAX_CELLS`].
pub fn step_response(setpoints: &[&[f64]], outputs: &[&[f64]], ts: f64, opts: &StepOptions) -> Result<StepResponse> {
    opts.validate()?;
    if !(ts.is_finite() && ts > 0.0) {
        return Err(Error::invalid("ts", ts, "a finite sample time > 0 s"));
    }
    if setpoints.len() != outputs.len() {
        return Err(Error::shape("records", format!("{} outputs", setpoints.len()), format!("{} outputs", outputs.len())));
    }
    if setpoints.is_empty() {
        return Err(Error::TooShort { needed: 1, got: 0, reason: "no record given".into() });
    }
    let hop = opts.hop();
    let mut starts = Vec::new();
    for (i, (r, y)) in setpoints.iter().zip(outputs).enumerate() {
        if r.len() != y.len() {
            return Err(Error::shape(&format!("record {i}"), format!("{} output samples", r.len()), y.len()));
        }
        check_finite(&format!("setpoint (record {i})"), r)?;
        check_finite(&format!("output (record {i})"), y)?;
        if r.len() >= opts.window {
            let n = (r.len() - opts.window) / hop + 1;
            if starts.len().saturating_add(n).saturating_mul(opts.response) > MAX_CELLS {
                return Err(Error::ResourceLimit {
                    what: "step-response windows x response samples".into(),
                    requested: (starts.len().saturating_add(n)).saturating_mul(opts.response),
                    limit: MAX_CELLS,
                });
            }
            starts.extend((0..n).map(|k| (i, k * hop)));
        }
    }
    if starts.is_empty() {
        let longest = setpoints.iter().map(|r| r.len()).max().unwrap_or(0);
        return Err(Error::TooShort {
            needed: opts.window,
            got: longest,
            reason: "no record is as long as one step-response window".into(),
        });
    }
    let windows: Vec<WindowInfo> = starts
        .iter()
        .map(|&(i, s)| {
            let a = sd(&setpoints[i][s..s + opts.window]);
            WindowInfo { record: i, start: s, activity: a, used: a > 0.0 && a >= opts.min_activity }
        })
        .collect();
    let used: Vec<usize> = (0..windows.len()).filter(|&k| windows[k].used).collect();
    if used.is_empty() {
        let best = windows.iter().fold(0.0f64, |m, w| m.max(w.activity));
        return Err(Error::TooShort {
            needed: 1,
            got: 0,
            reason: format!(
                "no window has setpoint activity (standard deviation) >= min_activity = {} and > 0; the most active has {best:.6e}",
                opts.min_activity
            ),
        });
    }
    let dec = Deconv::new(opts);
    let responses = {
        use rayon::prelude::*;
        used.par_iter()
            .map(|&k| {
                let w = &windows[k];
                let (r, y) = (setpoints[w.record], outputs[w.record]);
                dec.step(&r[w.start..w.start + opts.window], &y[w.start..w.start + opts.window], opts)
            })
            .collect::<Result<Vec<Vec<f64>>>>()?
    };
    // Relative weights (activity / largest activity) so the sums cannot overflow.
    let amax = used.iter().fold(0.0f64, |m, &k| m.max(windows[k].activity));
    let weights: Vec<f64> = used.iter().map(|&k| windows[k].activity).collect();
    let rel: Vec<f64> = weights.iter().map(|a| a / amax).collect();
    let wsum: f64 = rel.iter().sum();
    let rlen = opts.response;
    let mut mean = vec![0.0; rlen];
    for (s, w) in responses.iter().zip(&rel) {
        for (m, v) in mean.iter_mut().zip(s) {
            *m += w * v;
        }
    }
    for m in mean.iter_mut() {
        *m /= wsum;
    }
    let mut spread = vec![0.0; rlen];
    for (s, w) in responses.iter().zip(&rel) {
        for ((d, v), m) in spread.iter_mut().zip(s).zip(&mean) {
            *d += w * (v - m) * (v - m);
        }
    }
    for d in spread.iter_mut() {
        *d = (*d / wsum).sqrt();
    }
    if mean.iter().chain(&spread).any(|v| !v.is_finite()) {
        return Err(Error::invalid(
            "output / setpoint",
            "a ratio beyond the f64 range",
            "output and setpoint of comparable magnitude (the response overflows)",
        ));
    }
    let metrics = metrics(&mean, ts, opts.settle_band);
    Ok(StepResponse {
        ts,
        mean,
        spread,
        responses,
        weights,
        windows,
        final_value: metrics.final_value,
        peak: metrics.peak,
        peak_time: metrics.peak_time,
        rise_time: metrics.rise_time,
        overshoot: metrics.overshoot,
        settling_time: metrics.settling_time,
        options: opts.clone(),
    })
}

/// Step metrics of a response sampled every `ts` (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct StepMetrics {
    pub final_value: f64,
    pub peak: f64,
    pub peak_time: f64,
    pub rise_time: Option<f64>,
    pub overshoot: Option<f64>,
    pub settling_time: Option<f64>,
}

/// Final value, peak, rise time (10-90 %), overshoot (%) and settling time of `m`.
pub fn metrics(m: &[f64], ts: f64, band: f64) -> StepMetrics {
    let n = m.len();
    let tail = n.div_ceil(5).max(1);
    let final_value = m[n - tail..].iter().sum::<f64>() / tail as f64;
    let (mut ipk, mut peak) = (0, f64::NEG_INFINITY);
    for (i, v) in m.iter().enumerate() {
        if *v > peak {
            peak = *v;
            ipk = i;
        }
    }
    let peak_time = ipk as f64 * ts;
    if !(final_value > 0.0) {
        return StepMetrics { final_value, peak, peak_time, rise_time: None, overshoot: None, settling_time: None };
    }
    let cross = |level: f64| -> Option<f64> {
        let k = m.iter().position(|v| *v >= level)?;
        if k == 0 {
            return Some(0.0);
        }
        let (a, b) = (m[k - 1], m[k]);
        Some(((k - 1) as f64 + (level - a) / (b - a)) * ts)
    };
    let rise_time = match (cross(0.1 * final_value), cross(0.9 * final_value)) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let overshoot = Some((100.0 * (peak - final_value) / final_value).max(0.0));
    let tol = band * final_value;
    let settling_time = match m.iter().rposition(|v| (v - final_value).abs() > tol) {
        None => Some(0.0),
        Some(k) if k + 1 < n => Some((k + 1) as f64 * ts),
        Some(_) => None,
    };
    StepMetrics { final_value, peak, peak_time, rise_time, overshoot, settling_time }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Output of the discrete closed loop `y(t) = a1 y(t-1) + a2 y(t-2) + b r(t-d)`.
    fn second_order(r: &[f64], d: usize) -> (Vec<f64>, [f64; 3]) {
        let (a1, a2) = (1.6, -0.7);
        let b = 1.0 - a1 - a2; // unit DC gain
        let mut y = vec![0.0; r.len()];
        for t in 0..r.len() {
            let mut v = if t >= d { b * r[t - d] } else { 0.0 };
            if t >= 1 {
                v += a1 * y[t - 1];
            }
            if t >= 2 {
                v += a2 * y[t - 2];
            }
            y[t] = v;
        }
        (y, [a1, a2, b])
    }

    fn stick(n: usize) -> Vec<f64> {
        // Deterministic stick-like steps of varying length and height.
        let mut r = vec![0.0; n];
        let mut state: u64 = 0x2545_F491_4F6C_DD1D;
        let mut t = 0;
        while t < n {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let len = 20 + (state % 80) as usize;
            let level = ((state >> 20) % 2001) as f64 / 1000.0 - 1.0;
            for v in r.iter_mut().skip(t).take(len) {
                *v = level;
            }
            t += len;
        }
        r
    }

    #[test]
    fn recovers_a_known_closed_loop() {
        let r = stick(20_000);
        let d = 3;
        let (y, _) = second_order(&r, d);
        let mut opts = StepOptions::for_ts(0.004);
        opts.reg = 1e-6;
        opts.window = 500; // 2 s, the default of qi.logs.step_response
        let res = step_response(&[&r], &[&y], 0.004, &opts).unwrap();
        // True step response of the same recursion.
        let unit = vec![1.0; opts.response];
        let (truth, _) = second_order(&unit, d);
        let err = res.mean.iter().zip(&truth).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(err < 0.02, "max error {err}");
        assert!((res.final_value - 1.0).abs() < 0.01);
        let tm = metrics(&truth, 0.004, 0.02);
        assert!((res.rise_time.unwrap() - tm.rise_time.unwrap()).abs() < 0.004);
        assert!((res.overshoot.unwrap() - tm.overshoot.unwrap()).abs() < 2.0);
    }

    #[test]
    fn metrics_of_a_first_order_step() {
        // m_j = 1 - exp(-j ts / tau): rise 10-90 % = tau ln 9, no overshoot, 2 % settling at tau ln 50.
        let (ts, tau) = (0.001, 0.05);
        let m: Vec<f64> = (0..2000).map(|j| 1.0 - (-(j as f64) * ts / tau).exp()).collect();
        let k = metrics(&m, ts, 0.02);
        assert!((k.rise_time.unwrap() - tau * 9f64.ln()).abs() < 1e-4);
        assert!(k.overshoot.unwrap().abs() < 1e-9, "{:?}", k.overshoot);
        let settle = k.settling_time.unwrap();
        assert!((settle - tau * 50f64.ln()).abs() < 2.0 * ts, "{settle}");
    }

    #[test]
    fn refuses_bad_input_with_typed_errors() {
        let r = stick(1000);
        let opts = StepOptions::for_ts(0.004);
        assert!(matches!(step_response(&[&r], &[&r[..999]], 0.004, &opts), Err(Error::Shape { .. })));
        let z = vec![0.0; 1000];
        assert!(matches!(step_response(&[&z], &[&r], 0.004, &opts), Err(Error::TooShort { .. })));
        let mut bad = r.clone();
        bad[5] = f64::NAN;
        assert!(matches!(step_response(&[&bad], &[&r], 0.004, &opts), Err(Error::NonFinite { .. })));
        let mut o = opts.clone();
        o.window = MAX_WINDOW + 1;
        assert!(matches!(step_response(&[&r], &[&r], 0.004, &o), Err(Error::ResourceLimit { .. })));
        let huge: Vec<f64> = r.iter().map(|v| v * 1e300).collect();
        let res = step_response(&[&huge], &[&huge], 0.004, &opts).unwrap();
        assert!(res.mean.iter().all(|v| v.is_finite()));
        assert!((res.final_value - 1.0).abs() < 0.05, "{}", res.final_value);
    }

    #[test]
    fn deterministic() {
        let r = stick(5000);
        let (y, _) = second_order(&r, 2);
        let opts = StepOptions::for_ts(0.004);
        let a = step_response(&[&r], &[&y], 0.004, &opts).unwrap();
        let b = step_response(&[&r], &[&y], 0.004, &opts).unwrap();
        assert_eq!(a, b);
    }
}
