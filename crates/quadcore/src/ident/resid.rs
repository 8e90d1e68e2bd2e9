//! Residual analysis: whiteness of the one-step prediction errors and their independence from
//! the inputs (CONVENTIONS.md definitions).
//!
//! With means removed (pooled over records), for lags k >= 0
//! `r_ee(k) = sum_t e(t) e(t+k) / sum_t e(t)^2` and, for all k in -M..M,
//! `r_eu(k) = sum_t e(t+k) u(t) / sqrt(sum e^2 sum u^2)`; sums never cross a record boundary.
//! The confidence bound is `z / sqrt(N)`, z the two-sided normal quantile. Whiteness is the
//! Ljung-Box test `Q = N (N + 2) sum_{k=1}^{M} r_ee(k)^2 / (N - k)` against chi-square(M);
//! independence the portmanteau `S = N sum_{k=-M}^{M} r_eu(k)^2` against chi-square(2M + 1), which
//! assumes a roughly white input such as a PRBS.

use crate::error::{check_finite, Error, Result};
use crate::stats::{chi2_sf, norm_ppf};

/// One record of residuals and the inputs at the same instants.
#[derive(Debug, Clone)]
pub struct ResidSegment<'a> {
    pub e: &'a [f64],
    pub u: Vec<&'a [f64]>,
}

/// All numbers of the residual analysis.
#[derive(Debug, Clone)]
pub struct ResidAnalysis {
    pub max_lag: usize,
    pub n: usize,
    /// `r_ee(0..=M)`, `r_ee(0) = 1`.
    pub autocorr: Vec<f64>,
    /// Per input, `r_eu(-M..=M)`.
    pub crosscorr: Vec<Vec<f64>>,
    pub bound: f64,
    pub confidence: f64,
    pub q_white: f64,
    pub p_white: f64,
    /// Per input.
    pub q_indep: Vec<f64>,
    pub p_indep: Vec<f64>,
    /// Lags 1..M of the autocorrelation outside the bound.
    pub n_outside_auto: usize,
    /// Per input, lags -M..M of the cross-correlation outside the bound.
    pub n_outside_cross: Vec<usize>,
    pub white: bool,
    pub independent: bool,
}

/// The signal divided by its largest magnitude, then centred on its pooled mean. Every
/// statistic here is a normalised correlation, invariant to the scale of each signal, so the
/// division changes no result; it keeps the sums of squares finite for any finite input (values
/// up to f64::MAX would otherwise overflow to inf).
fn centred(x: &[&[f64]]) -> Vec<Vec<f64>> {
    let n: usize = x.iter().map(|s| s.len()).sum();
    let peak = x.iter().flat_map(|s| s.iter()).fold(0.0f64, |m, v| m.max(v.abs()));
    let inv = if peak > 0.0 { 1.0 / peak } else { 1.0 };
    let mean = x.iter().flat_map(|s| s.iter()).map(|v| v * inv).sum::<f64>() / n as f64;
    x.iter().map(|s| s.iter().map(|v| v * inv - mean).collect()).collect()
}

/// Runs the residual analysis over one or more segments.
pub fn analyse(segments: &[ResidSegment<'_>], max_lag: usize, confidence: f64) -> Result<ResidAnalysis> {
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(Error::invalid("confidence", confidence, "must be in (0, 1)"));
    }
    if segments.is_empty() {
        return Err(Error::TooShort { needed: 1, got: 0, reason: "no residuals".into() });
    }
    let nu = segments[0].u.len();
    for (r, s) in segments.iter().enumerate() {
        check_finite("residuals", s.e)?;
        if s.u.len() != nu {
            return Err(Error::shape(&format!("inputs of segment {r}"), nu, s.u.len()));
        }
        for (i, u) in s.u.iter().enumerate() {
            if u.len() != s.e.len() {
                return Err(Error::shape(&format!("length of u[{i}] in segment {r}"), s.e.len(), u.len()));
            }
            check_finite(&format!("u[{i}]"), u)?;
        }
    }
    let n: usize = segments.iter().map(|s| s.e.len()).sum();
    let shortest = segments.iter().map(|s| s.e.len()).min().unwrap_or(0);
    if max_lag == 0 {
        return Err(Error::invalid("max_lag", 0, "must be >= 1"));
    }
    if max_lag + 2 > shortest {
        return Err(Error::TooShort {
            needed: max_lag + 2,
            got: shortest,
            reason: format!("max_lag = {max_lag} needs longer residual records"),
        });
    }
    let es = centred(&segments.iter().map(|s| s.e).collect::<Vec<_>>());
    let ee: f64 = es.iter().flat_map(|s| s.iter()).map(|v| v * v).sum();
    if !(ee > 0.0) {
        return Err(Error::NotExcited {
            channel: "residuals (all zero: the model reproduces the data exactly)".into(),
            needed: 1,
            achieved: 0,
        });
    }
    let lagged = |a: &[Vec<f64>], b: &[Vec<f64>], k: isize| -> f64 {
        // sum_t a(t + k) b(t)
        let mut s = 0.0;
        for (x, y) in a.iter().zip(b) {
            let len = x.len();
            if k >= 0 {
                let k = k as usize;
                s += crate::linalg::dot(&x[k..], &y[..len - k]);
            } else {
                let k = (-k) as usize;
                s += crate::linalg::dot(&x[..len - k], &y[k..]);
            }
        }
        s
    };
    let autocorr: Vec<f64> = (0..=max_lag).map(|k| lagged(&es, &es, k as isize) / ee).collect();
    let nf = n as f64;
    let z = norm_ppf(0.5 + confidence / 2.0);
    let bound = z / nf.sqrt();
    let q_white = nf * (nf + 2.0) * (1..=max_lag).map(|k| autocorr[k] * autocorr[k] / (nf - k as f64)).sum::<f64>();
    let p_white = chi2_sf(q_white, max_lag as f64);
    let n_outside_auto = autocorr[1..].iter().filter(|r| r.abs() > bound).count();
    let alpha = 1.0 - confidence;
    let mut crosscorr = Vec::with_capacity(nu);
    let mut q_indep = Vec::with_capacity(nu);
    let mut p_indep = Vec::with_capacity(nu);
    let mut n_outside_cross = Vec::with_capacity(nu);
    for i in 0..nu {
        let us = centred(&segments.iter().map(|s| s.u[i]).collect::<Vec<_>>());
        let uu: f64 = us.iter().flat_map(|s| s.iter()).map(|v| v * v).sum();
        if !(uu > 0.0) {
            return Err(Error::NotExcited { channel: format!("input u[{i}] (constant over the residual range)"), needed: 1, achieved: 0 });
        }
        let norm = (ee * uu).sqrt();
        let m = max_lag as isize;
        let cc: Vec<f64> = (-m..=m).map(|k| lagged(&es, &us, k) / norm).collect();
        let q = nf * cc.iter().map(|r| r * r).sum::<f64>();
        q_indep.push(q);
        p_indep.push(chi2_sf(q, (2 * max_lag + 1) as f64));
        n_outside_cross.push(cc.iter().filter(|r| r.abs() > bound).count());
        crosscorr.push(cc);
    }
    let white = p_white > alpha;
    let independent = p_indep.iter().all(|p| *p > alpha);
    Ok(ResidAnalysis {
        max_lag,
        n,
        autocorr,
        crosscorr,
        bound,
        confidence,
        q_white,
        p_white,
        q_indep,
        p_indep,
        n_outside_auto,
        n_outside_cross,
        white,
        independent,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_values_give_the_same_correlations_as_unit_ones() {
        let e = [1.0, -1.0, 2.0, 0.0, -2.0, 0.5, 1.5];
        let u = [0.5, 1.5, -1.0, 0.0, -1.0, 2.0, -0.3];
        let big_e: Vec<f64> = e.iter().map(|v| v * 1e300).collect();
        let big_u: Vec<f64> = u.iter().map(|v| v * 1e300).collect();
        let a = analyse(&[ResidSegment { e: &e, u: vec![&u] }], 2, 0.99).unwrap();
        let b = analyse(&[ResidSegment { e: &big_e, u: vec![&big_u] }], 2, 0.99).unwrap();
        for (x, y) in a.autocorr.iter().zip(&b.autocorr) {
            assert!((x - y).abs() < 1e-14 && y.is_finite());
        }
        for (x, y) in a.crosscorr[0].iter().zip(&b.crosscorr[0]) {
            assert!((x - y).abs() < 1e-14 && y.is_finite());
        }
        assert!((a.q_white - b.q_white).abs() < 1e-12 && b.p_white.is_finite());
    }

    #[test]
    fn hand_computed_correlations() {
        let e = [1.0, -1.0, 2.0, 0.0, -2.0];
        let u = [0.5, 1.5, -1.0, 0.0, -1.0];
        let a = analyse(&[ResidSegment { e: &e, u: vec![&u] }], 2, 0.99).unwrap();
        // Mean of e is 0, of u is 0: r_ee(1) = (-1 - 2 + 0 + 0) / 10.
        assert!((a.autocorr[1] - (-0.3)).abs() < 1e-15);
        assert!((a.autocorr[2] - ((2.0 + 0.0 - 4.0) / 10.0)).abs() < 1e-15);
        // r_eu(0) = sum e u / sqrt(10 * 4.5).
        let s0 = 0.5 - 1.5 - 2.0 + 0.0 + 2.0;
        assert!((a.crosscorr[0][2] - s0 / (10.0f64 * 4.5).sqrt()).abs() < 1e-15);
        // r_eu(1) = sum e(t+1) u(t).
        let s1 = -0.5 + 3.0 + 0.0 + 0.0;
        assert!((a.crosscorr[0][3] - s1 / 45f64.sqrt()).abs() < 1e-15);
        assert!((a.bound - 2.5758293035489004 / 5f64.sqrt()).abs() < 1e-9);
    }
}
