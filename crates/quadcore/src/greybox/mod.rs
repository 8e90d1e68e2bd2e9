//! Grey-box estimation of the physical parameters (THESIS §6, ch. 5.7.1).
//!
//! Owns: physical coefficients from test-bench records, with uncertainties. Leaves to others:
//! black-box models ([`crate::ident`]), the simulated benches that produce such records ([`crate::quadsim`]).
//!
//! - [`through_origin`]: `y = k x` by least squares with the standard deviation of `k`
//!   (thrust `F = kT w^2` and drag torque `Q = ktau w^2` from a test-bed sweep, `x = w^2`);
//! - [`affine`]: `y = a + b x` (the PWM-to-speed map of the ESC);
//! - [`step_time_constant`]: first-order time constant and dead time from a step response;
//! - [`estimate_period`]: robust period of a recorded oscillation (hysteresis zero crossings,
//!   outlier rejection, least-squares slope), with the logarithmic decrement;
//! - [`bifilar_inertia`] (eq 5.4) and [`pendulum_g`] (eq 5.5) with first-order uncertainty
//!   propagation;
//! - [`hover_state_space`]: the hover linearisation of eq 4.12 as `(A, B)`.

use crate::error::{check_finite, check_positive, Error, Result};

/// A fit `y = k x` through the origin.
#[derive(Debug, Clone, PartialEq)]
pub struct OriginFit {
    pub coef: f64,
    /// Standard deviation of `coef`: `sqrt(s^2 / sum x^2)`, `s^2 = RSS / (n - 1)`.
    pub std: f64,
    /// `y - coef x` per point.
    pub residuals: Vec<f64>,
    pub rss: f64,
    /// Uncentred coefficient of determination `1 - RSS / sum y^2`.
    pub r2: f64,
    pub n: usize,
}

fn check_pairs(x: &[f64], y: &[f64], min: usize) -> Result<()> {
    check_finite("x", x)?;
    check_finite("y", y)?;
    if x.len() != y.len() {
        return Err(Error::shape("y", x.len(), y.len()));
    }
    if x.len() < min {
        return Err(Error::TooShort { needed: min, got: x.len(), reason: "points of the fit".into() });
    }
    Ok(())
}

/// Least squares through the origin: `k = sum x y / sum x^2`.
pub fn through_origin(x: &[f64], y: &[f64]) -> Result<OriginFit> {
    check_pairs(x, y, 2)?;
    let sxx: f64 = x.iter().map(|v| v * v).sum();
    let xmax = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(sxx > 0.0) || xmax == 0.0 {
        return Err(Error::NotExcited { channel: "x".into(), needed: 1, achieved: 0 });
    }
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| a * b).sum();
    let k = sxy / sxx;
    let residuals: Vec<f64> = x.iter().zip(y).map(|(a, b)| b - k * a).collect();
    let rss: f64 = residuals.iter().map(|r| r * r).sum();
    let n = x.len();
    let s2 = rss / (n - 1) as f64;
    let syy: f64 = y.iter().map(|v| v * v).sum();
    Ok(OriginFit { coef: k, std: (s2 / sxx).sqrt(), residuals, rss, r2: if syy > 0.0 { 1.0 - rss / syy } else { f64::NAN }, n })
}

/// A straight-line fit `y = intercept + slope x`.
#[derive(Debug, Clone, PartialEq)]
pub struct AffineFit {
    pub intercept: f64,
    pub slope: f64,
    pub intercept_std: f64,
    pub slope_std: f64,
    /// Covariance of (intercept, slope).
    pub cov: [[f64; 2]; 2],
    /// `x` where the line crosses zero (`-intercept / slope`), e.g. the ESC's start pulse.
    pub x_zero: f64,
    pub x_zero_std: f64,
    pub residuals: Vec<f64>,
    pub n: usize,
}

/// Ordinary least squares of `y = a + b x` on centred data (well conditioned for PWM in us).
pub fn affine(x: &[f64], y: &[f64]) -> Result<AffineFit> {
    check_pairs(x, y, 3)?;
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxx: f64 = x.iter().map(|v| (v - mx) * (v - mx)).sum();
    let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    if !(sxx > 1e-24 * scale * scale * n) {
        return Err(Error::NotExcited { channel: "x".into(), needed: 2, achieved: 1 });
    }
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let b = sxy / sxx;
    let a = my - b * mx;
    let residuals: Vec<f64> = x.iter().zip(y).map(|(u, v)| v - a - b * u).collect();
    let s2 = residuals.iter().map(|r| r * r).sum::<f64>() / (n - 2.0);
    // var(b) = s^2 / Sxx, var(a) = s^2 (1/n + mx^2 / Sxx), cov(a, b) = -mx s^2 / Sxx.
    let vb = s2 / sxx;
    let va = s2 * (1.0 / n + mx * mx / sxx);
    let cab = -mx * s2 / sxx;
    let x0 = -a / b;
    // x0 = -a / b: gradient (-1/b, a/b^2).
    let g = [-1.0 / b, a / (b * b)];
    let v0 = g[0] * g[0] * va + 2.0 * g[0] * g[1] * cab + g[1] * g[1] * vb;
    Ok(AffineFit {
        intercept: a,
        slope: b,
        intercept_std: va.sqrt(),
        slope_std: vb.sqrt(),
        cov: [[va, cab], [cab, vb]],
        x_zero: x0,
        x_zero_std: v0.max(0.0).sqrt(),
        residuals,
        n: x.len(),
    })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// A first-order step response fit.
#[derive(Debug, Clone, PartialEq)]
pub struct StepFit {
    pub tau: f64,
    pub tau_std: f64,
    /// Dead time after the step instant (s).
    pub delay: f64,
    pub y0: f64,
    pub y1: f64,
    pub t_step: f64,
    /// RMS of the data minus the fitted response after the step.
    pub residual_rms: f64,
    pub n_used: usize,
}

/// Time constant of `y(t) = y1 - (y1 - y0) exp(-(t - t_step - delay) / tau)` from a recorded
/// step. `y0` is the median before `t_step`, `y1` the median of the last `tail` fraction; the
/// normalised remainder `e = (y1 - y) / (y1 - y0)` is fitted as `ln e = (t_d - t) / tau` on the
/// samples with `0.1 < e < 0.9`, weighted by `e^2` (the variance of `ln e` is about
/// `sigma^2 / ((y1 - y0) e)^2`). When `t_step` is None it is the first sample that leaves `y0`
/// by more than 10 % of the step.
pub fn step_time_constant(t: &[f64], y: &[f64], t_step: Option<f64>, tail: f64) -> Result<StepFit> {
    check_pairs(t, y, 10)?;
    if !(tail > 0.0 && tail < 0.5) {
        return Err(Error::invalid("tail", tail, "must be in (0, 0.5)"));
    }
    if t.windows(2).any(|w| !(w[1] > w[0])) {
        return Err(Error::invalid("t", "non-increasing", "time stamps must increase strictly"));
    }
    let n = t.len();
    let nt = ((tail * n as f64).round() as usize).max(2);
    let y1 = median(&mut y[n - nt..].to_vec());
    let (ts, y0) = match t_step {
        Some(s) => {
            if !s.is_finite() {
                return Err(Error::invalid("t_step", s, "must be finite"));
            }
            let pre: Vec<f64> = t.iter().zip(y).filter(|(a, _)| **a < s).map(|(_, b)| *b).collect();
            if pre.len() < 2 {
                return Err(Error::TooShort { needed: 2, got: pre.len(), reason: "samples before the step".into() });
            }
            (s, median(&mut pre.clone()))
        }
        None => {
            let m = (n / 20).max(3);
            let y0 = median(&mut y[..m].to_vec());
            let k = y.iter().position(|v| ((v - y0) / (y1 - y0)).abs() > 0.1).unwrap_or(0);
            (t[k.saturating_sub(1)], y0)
        }
    };
    let dy = y1 - y0;
    if !(dy.abs() > 0.0) {
        return Err(Error::NotExcited { channel: "y".into(), needed: 1, achieved: 0 });
    }
    // Weighted regression ln e = c0 + c1 t, weights e^2.
    let (mut sw, mut st, mut sl, mut stt, mut stl) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut used = Vec::new();
    for k in 0..n {
        if t[k] <= ts {
            continue;
        }
        let e = (y1 - y[k]) / dy;
        if e > 0.1 && e < 0.9 {
            let w = e * e;
            let l = e.ln();
            sw += w;
            st += w * t[k];
            sl += w * l;
            stt += w * t[k] * t[k];
            stl += w * t[k] * l;
            used.push((t[k], l, w));
        }
    }
    if used.len() < 3 {
        return Err(Error::TooShort { needed: 3, got: used.len(), reason: "samples between 10 % and 90 % of the step".into() });
    }
    let det = sw * stt - st * st;
    let c1 = (sw * stl - st * sl) / det;
    let c0 = (sl - c1 * st) / sw;
    if !(c1 < 0.0) {
        return Err(Error::Calibration { reason: "the response does not decay towards the final value".into() });
    }
    let tau = -1.0 / c1;
    let delay = c0 * tau - ts;
    let m = used.len() as f64;
    let s2 = used.iter().map(|(tk, l, w)| w * (l - c0 - c1 * tk).powi(2)).sum::<f64>() / (m - 2.0) * m / sw;
    // var(c1) = s2 sw / det (weights normalised by their mean); tau = -1/c1, sd = sd(c1) tau^2.
    let var_c1 = s2 * sw / det / (m / sw);
    let tau_std = var_c1.max(0.0).sqrt() * tau * tau;
    let mut r2 = 0.0;
    let mut nr = 0usize;
    for k in 0..n {
        if t[k] > ts {
            let arg = ((t[k] - ts - delay) / tau).max(0.0);
            let f = y1 - dy * (-arg).exp();
            r2 += (y[k] - f).powi(2);
            nr += 1;
        }
    }
    Ok(StepFit { tau, tau_std, delay, y0, y1, t_step: ts, residual_rms: (r2 / nr.max(1) as f64).sqrt(), n_used: used.len() })
}

/// Period estimate of an oscillation.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodEstimate {
    /// Damped period from the crossing times (s).
    pub period: f64,
    pub period_std: f64,
    /// Undamped period `T_d sqrt(1 - zeta^2)` (s).
    pub period_undamped: f64,
    pub n_crossings: usize,
    /// Crossings rejected as outliers.
    pub n_rejected: usize,
    pub damping_ratio: f64,
    /// Peak amplitude of each half cycle.
    pub peaks: Vec<f64>,
    /// Crossing instants (upward and downward interleaved) \[s\].
    pub crossings: Vec<f64>,
    /// Hysteresis half-width used [signal units].
    pub hysteresis: f64,
}

/// Robust period of a recorded oscillation sampled at `fs` Hz.
///
/// 1. remove the median; noise level from the second differences,
///    `sigma = 1.4826 MAD(d2 x) / sqrt(6)`; hysteresis `h = max(4 sigma, 2 % of the peak)`;
/// 2. zero crossings with hysteresis (the signal must pass `-h` before an upward crossing
///    counts, `+h` before a downward one), located by linear interpolation;
/// 3. half-period intervals further than 25 % from their median are rejected;
/// 4. the period is the least-squares slope of crossing time on half-cycle index (times 2),
///    its standard deviation from the regression;
/// 5. logarithmic decrement from the half-cycle peaks: `ln|peak|` against half-cycle index has
///    slope `-delta / 2`, `zeta = delta / sqrt(4 pi^2 + delta^2)`.
pub fn estimate_period(x: &[f64], fs: f64) -> Result<PeriodEstimate> {
    check_finite("x", x)?;
    check_positive("fs", fs)?;
    if x.len() < 16 {
        return Err(Error::TooShort { needed: 16, got: x.len(), reason: "samples of the oscillation".into() });
    }
    let med = median(&mut x.to_vec());
    let v: Vec<f64> = x.iter().map(|a| a - med).collect();
    let mut d2: Vec<f64> = v.windows(3).map(|w| w[2] - 2.0 * w[1] + w[0]).collect();
    let md = median(&mut d2.clone());
    let mut dev: Vec<f64> = d2.iter_mut().map(|a| (*a - md).abs()).collect();
    let sigma = 1.4826 * median(&mut dev) / 6f64.sqrt();
    let peak = v.iter().fold(0.0f64, |m, a| m.max(a.abs()));
    if !(peak > 0.0) {
        return Err(Error::NotExcited { channel: "x".into(), needed: 1, achieved: 0 });
    }
    let h = (4.0 * sigma).max(0.02 * peak);
    // 0 = unarmed, -1 = seen below -h (armed for up), +1 = seen above +h (armed for down).
    let mut side = 0i32;
    let mut cross: Vec<(f64, bool)> = Vec::new();
    for k in 0..v.len() {
        if v[k] < -h {
            if side == 1 {
                // Downward crossing between the last sample above 0 and this one.
                if let Some(tc) = last_crossing(&v, k, false) {
                    cross.push((tc / fs, false));
                }
            }
            side = -1;
        } else if v[k] > h {
            if side == -1 {
                if let Some(tc) = last_crossing(&v, k, true) {
                    cross.push((tc / fs, true));
                }
            }
            side = 1;
        }
    }
    if cross.len() < 5 {
        return Err(Error::TooShort { needed: 5, got: cross.len(), reason: "zero crossings (about two and a half cycles)".into() });
    }
    let mut halves: Vec<f64> = cross.windows(2).map(|w| w[1].0 - w[0].0).collect();
    let hmed = median(&mut halves.clone());
    // Index each crossing by its half-cycle count, rejecting intervals far from the median.
    let mut idx = vec![0.0; cross.len()];
    let mut keep = vec![true; cross.len()];
    let mut rejected = 0usize;
    for k in 1..cross.len() {
        let d = cross[k].0 - cross[k - 1].0;
        let m = (d / hmed).round();
        if (d - m * hmed).abs() > 0.25 * hmed || m < 1.0 {
            keep[k] = false;
            rejected += 1;
            idx[k] = idx[k - 1];
        } else {
            idx[k] = idx[k - 1] + m;
        }
    }
    halves.clear();
    let pts: Vec<(f64, f64)> = (0..cross.len()).filter(|&k| keep[k]).map(|k| (idx[k], cross[k].0)).collect();
    if pts.len() < 5 {
        return Err(Error::TooShort { needed: 5, got: pts.len(), reason: "consistent zero crossings".into() });
    }
    // Two intercepts (up and down crossings may be offset by a residual bias) and one slope.
    let ups: Vec<(f64, f64)> = (0..cross.len()).filter(|&k| keep[k] && cross[k].1).map(|k| (idx[k], cross[k].0)).collect();
    let downs: Vec<(f64, f64)> = (0..cross.len()).filter(|&k| keep[k] && !cross[k].1).map(|k| (idx[k], cross[k].0)).collect();
    let centre = |s: &[(f64, f64)]| {
        let n = s.len().max(1) as f64;
        (s.iter().map(|p| p.0).sum::<f64>() / n, s.iter().map(|p| p.1).sum::<f64>() / n)
    };
    let (cu, cd) = (centre(&ups), centre(&downs));
    let mut sxx = 0.0;
    let mut sxy = 0.0;
    for (s, c) in [(&ups, cu), (&downs, cd)] {
        for p in s.iter() {
            sxx += (p.0 - c.0).powi(2);
            sxy += (p.0 - c.0) * (p.1 - c.1);
        }
    }
    if !(sxx > 0.0) {
        return Err(Error::TooShort { needed: 5, got: pts.len(), reason: "crossings spanning several cycles".into() });
    }
    let slope = sxy / sxx;
    let mut rss = 0.0;
    for (s, c) in [(&ups, cu), (&downs, cd)] {
        for p in s.iter() {
            rss += (p.1 - c.1 - slope * (p.0 - c.0)).powi(2);
        }
    }
    let dof = (pts.len() as f64 - 3.0).max(1.0);
    let slope_std = (rss / dof / sxx).sqrt();
    let period = 2.0 * slope;
    // Half-cycle peaks between consecutive kept crossings.
    let mut peaks = Vec::new();
    let mut pidx = Vec::new();
    for k in 1..cross.len() {
        if !keep[k] || idx[k] - idx[k - 1] != 1.0 {
            continue;
        }
        let (a, b) = (((cross[k - 1].0 * fs).ceil() as usize).min(v.len()), ((cross[k].0 * fs).floor() as usize + 1).min(v.len()));
        if b > a {
            let pk = v[a..b].iter().fold(0.0f64, |m, x| m.max(x.abs()));
            peaks.push(pk);
            pidx.push(idx[k]);
        }
    }
    let zeta = if peaks.len() >= 3 {
        let n = peaks.len() as f64;
        let mx = pidx.iter().sum::<f64>() / n;
        let ly: Vec<f64> = peaks.iter().map(|p| p.max(1e-300).ln()).collect();
        let my = ly.iter().sum::<f64>() / n;
        let sxx: f64 = pidx.iter().map(|x| (x - mx).powi(2)).sum();
        let sxy: f64 = pidx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
        let delta = (-2.0 * sxy / sxx).max(0.0);
        delta / (4.0 * std::f64::consts::PI.powi(2) + delta * delta).sqrt()
    } else {
        0.0
    };
    Ok(PeriodEstimate {
        period,
        period_std: 2.0 * slope_std,
        period_undamped: period * (1.0 - zeta * zeta).sqrt(),
        n_crossings: pts.len(),
        n_rejected: rejected,
        damping_ratio: zeta,
        peaks,
        crossings: cross.iter().map(|c| c.0).collect(),
        hysteresis: h,
    })
}

/// Fractional sample index of the last zero crossing before sample `k` (upward if `up`).
fn last_crossing(v: &[f64], k: usize, up: bool) -> Option<f64> {
    let mut j = k;
    while j > 0 {
        let (a, b) = (v[j - 1], v[j]);
        let hit = if up { a <= 0.0 && b > 0.0 } else { a >= 0.0 && b < 0.0 };
        if hit {
            return Some((j - 1) as f64 + a / (a - b));
        }
        j -= 1;
    }
    None
}

/// Measurement uncertainties (1-sigma) of the pendulum rig.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RigSigmas {
    pub mass: f64,
    pub b: f64,
    pub length: f64,
    /// Of each period measurement \[s\].
    pub period: f64,
    pub g: f64,
}

/// Result of [`bifilar_inertia`].
#[derive(Debug, Clone, PartialEq)]
pub struct Inertia {
    pub inertia: f64,
    pub std: f64,
    pub period_mean: f64,
    /// Standard deviation of the mean period used.
    pub period_std: f64,
    pub n_periods: usize,
    /// Relative variance contributions `(2 sigma_x / x)^2` etc. of m, b, L, T, g.
    pub contributions: [f64; 5],
}

fn check_periods(periods: &[f64]) -> Result<()> {
    if periods.is_empty() {
        return Err(Error::TooShort { needed: 1, got: 0, reason: "periods".into() });
    }
    for (i, t) in periods.iter().enumerate() {
        if !(t.is_finite() && *t > 0.0) {
            return Err(Error::invalid(&format!("periods[{i}]"), t, "must be finite and > 0"));
        }
    }
    Ok(())
}

fn check_sigmas(s: &RigSigmas) -> Result<()> {
    for (n, v) in [("sigma_mass", s.mass), ("sigma_b", s.b), ("sigma_length", s.length), ("sigma_period", s.period), ("sigma_g", s.g)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::invalid(n, v, "must be finite and >= 0"));
        }
    }
    Ok(())
}

/// Mean period and its standard deviation: `s / sqrt(n)` with `s` the larger of the sample
/// standard deviation (n >= 2) and the stated per-measurement uncertainty.
fn mean_period(periods: &[f64], sigma: f64) -> (f64, f64) {
    let n = periods.len() as f64;
    let m = periods.iter().sum::<f64>() / n;
    let s = if periods.len() >= 2 { (periods.iter().map(|t| (t - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    (m, s.max(sigma) / n.sqrt())
}

/// Moment of inertia from a bifilar pendulum, eq 5.4: `I = m g b^2 T^2 / (4 pi^2 L)` [kg m^2]
/// with `m` \[kg\], `b` \[m\] the distance of each wire from the centre of gravity, `L` \[m\] the wire
/// length and `T` \[s\] the mean period. First-order propagation:
/// `(sigma_I / I)^2 = (sigma_m/m)^2 + (2 sigma_b/b)^2 + (sigma_L/L)^2 + (2 sigma_T/T)^2 + (sigma_g/g)^2`.
pub fn bifilar_inertia(mass: f64, b: f64, length: f64, periods: &[f64], g: f64, sig: &RigSigmas) -> Result<Inertia> {
    check_positive("mass", mass)?;
    check_positive("b", b)?;
    check_positive("length", length)?;
    check_positive("g", g)?;
    check_periods(periods)?;
    check_sigmas(sig)?;
    let (t, st) = mean_period(periods, sig.period);
    let four_pi2 = 4.0 * std::f64::consts::PI * std::f64::consts::PI;
    let i = mass * g * b * b * t * t / (four_pi2 * length);
    let c =
        [(sig.mass / mass).powi(2), (2.0 * sig.b / b).powi(2), (sig.length / length).powi(2), (2.0 * st / t).powi(2), (sig.g / g).powi(2)];
    let rel = c.iter().sum::<f64>().sqrt();
    Ok(Inertia { inertia: i, std: i * rel, period_mean: t, period_std: st, n_periods: periods.len(), contributions: c })
}

/// Result of [`pendulum_g`].
#[derive(Debug, Clone, PartialEq)]
pub struct GCheck {
    pub g: f64,
    pub std: f64,
    pub period_mean: f64,
    pub period_std: f64,
    pub n_periods: usize,
}

/// Rig self-check as a simple pendulum, eq 5.5: `g = 4 pi^2 L / T^2` [m/s^2] with
/// `(sigma_g / g)^2 = (sigma_L / L)^2 + (2 sigma_T / T)^2`.
pub fn pendulum_g(length: f64, periods: &[f64], sig: &RigSigmas) -> Result<GCheck> {
    check_positive("length", length)?;
    check_periods(periods)?;
    check_sigmas(sig)?;
    let (t, st) = mean_period(periods, sig.period);
    let g = 4.0 * std::f64::consts::PI * std::f64::consts::PI * length / (t * t);
    let rel = ((sig.length / length).powi(2) + (2.0 * st / t).powi(2)).sqrt();
    Ok(GCheck { g, std: g * rel, period_mean: t, period_std: st, n_periods: periods.len() })
}

/// Hover linearisation (eq 4.12, small angles, `U1 = m g` nominal), state
/// `[phi, phi', theta, theta', psi, psi', x, x', y, y', z, z']` (rad, rad/s, m, m/s; world z up,
/// body x forward, y left as in `quadsim`), input `[dU1, U2, U3, U4]` (N, N m):
/// `phi'' = U2/Ix`, `theta'' = U3/Iy`, `psi'' = U4/Iz`, `x'' = g theta`, `y'' = -g phi`,
/// `z'' = dU1/m`. Returns `(A, B, B_std)` row-major (12x12, 12x4, 12x4) where `B_std` carries
/// the first-order uncertainty of `1/I` and `1/m` (`sigma(1/I) = sigma_I / I^2`).
pub fn hover_state_space(
    mass: f64,
    inertia: [f64; 3],
    g: f64,
    mass_std: f64,
    inertia_std: [f64; 3],
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    check_positive("mass", mass)?;
    check_positive("g", g)?;
    for (n, v) in ["ix", "iy", "iz"].iter().zip(inertia) {
        check_positive(n, v)?;
    }
    for v in [mass_std, inertia_std[0], inertia_std[1], inertia_std[2]] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::invalid("std", v, "must be finite and >= 0"));
        }
    }
    let mut a = vec![0.0; 144];
    let mut b = vec![0.0; 48];
    let mut bs = vec![0.0; 48];
    for k in 0..6 {
        // Position/angle rows integrate their rates.
        a[(2 * k) * 12 + 2 * k + 1] = 1.0;
    }
    a[7 * 12 + 2] = g; // x'' = g theta
    a[9 * 12] = -g; // y'' = -g phi
    for k in 0..3 {
        b[(2 * k + 1) * 4 + k + 1] = 1.0 / inertia[k];
        bs[(2 * k + 1) * 4 + k + 1] = inertia_std[k] / (inertia[k] * inertia[k]);
    }
    b[11 * 4] = 1.0 / mass;
    bs[11 * 4] = mass_std / (mass * mass);
    Ok((a, b, bs))
}

#[cfg(test)]
mod tests;
