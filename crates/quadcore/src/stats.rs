//! Distribution functions for the residual tests: log-gamma, regularised incomplete gamma,
//! chi-square tail and the normal quantile. Implemented here so the whole residual analysis
//! runs in the core; the Python tests compare them with scipy.stats.
//!
//! Owns: the special functions of the residual tests. Leaves to others: the tests themselves
//! ([`crate::ident::resid`](mod@crate::ident::resid)).

use std::f64::consts::PI;

/// `ln Gamma(x)` for `x > 0`: recurrence up to `x >= 10`, then Stirling's series
/// `ln G(x) = (x - 1/2) ln x - x + ln(2 pi)/2 + sum B_2k / (2k (2k - 1) x^(2k - 1))`.
pub fn ln_gamma(x: f64) -> f64 {
    if !(x > 0.0) {
        return f64::NAN;
    }
    let mut shift = 0.0;
    let mut z = x;
    while z < 10.0 {
        shift -= z.ln();
        z += 1.0;
    }
    let z2 = z * z;
    // Bernoulli numbers B2..B14 over 2k(2k-1).
    let series = 1.0 / (12.0 * z) - 1.0 / (360.0 * z * z2) + 1.0 / (1260.0 * z * z2 * z2) - 1.0 / (1680.0 * z * z2 * z2 * z2)
        + 1.0 / (1188.0 * z * z2 * z2 * z2 * z2)
        - 691.0 / (360360.0 * z * z2 * z2 * z2 * z2 * z2)
        + 1.0 / (156.0 * z * z2 * z2 * z2 * z2 * z2 * z2);
    (z - 0.5) * z.ln() - z + 0.5 * (2.0 * PI).ln() + series + shift
}

/// Regularised lower incomplete gamma `P(s, x)`; power series for `x < s + 1`, otherwise
/// `1 - Q` with `Q` from the continued fraction (modified Lentz).
pub fn gamma_p(s: f64, x: f64) -> f64 {
    if !(s > 0.0) || !(x >= 0.0) {
        return f64::NAN;
    }
    if x == 0.0 {
        return 0.0;
    }
    if x < s + 1.0 {
        series_p(s, x)
    } else {
        1.0 - cf_q(s, x)
    }
}

/// Regularised upper incomplete gamma `Q(s, x) = 1 - P(s, x)`, accurate in the far tail.
pub fn gamma_q(s: f64, x: f64) -> f64 {
    if !(s > 0.0) || !(x >= 0.0) {
        return f64::NAN;
    }
    if x == 0.0 {
        return 1.0;
    }
    if x < s + 1.0 {
        1.0 - series_p(s, x)
    } else {
        cf_q(s, x)
    }
}

fn series_p(s: f64, x: f64) -> f64 {
    // P = x^s e^-x / Gamma(s + 1) * sum_n x^n / ((s+1)...(s+n)).
    let mut term = 1.0 / s;
    let mut sum = term;
    let mut a = s;
    for _ in 0..10_000 {
        a += 1.0;
        term *= x / a;
        sum += term;
        if term.abs() < sum.abs() * 1e-17 {
            break;
        }
    }
    (sum.ln() + s * x.ln() - x - ln_gamma(s)).exp()
}

fn cf_q(s: f64, x: f64) -> f64 {
    // Q = e^-x x^s / Gamma(s) * 1 / (x + 1 - s - 1 (1 - s) / (x + 3 - s - ...)).
    let tiny = 1e-300;
    let mut b = x + 1.0 - s;
    let mut c = 1.0 / tiny;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..10_000 {
        let an = -(i as f64) * (i as f64 - s);
        b += 2.0;
        d = an * d + b;
        if d.abs() < tiny {
            d = tiny;
        }
        c = b + an / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    (s * x.ln() - x - ln_gamma(s)).exp() * h
}

/// Upper tail of the chi-square distribution with `dof` degrees of freedom.
pub fn chi2_sf(x: f64, dof: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    gamma_q(dof / 2.0, x / 2.0)
}

/// Standard normal CDF, `Phi(x) = (1 + sign(x) P(1/2, x^2/2)) / 2`.
pub fn norm_cdf(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    let p = gamma_p(0.5, x * x / 2.0);
    if x >= 0.0 {
        0.5 * (1.0 + p)
    } else {
        0.5 * gamma_q(0.5, x * x / 2.0)
    }
}

/// Standard normal quantile for `0 < p < 1`, by bisection then Newton on [`norm_cdf`].
pub fn norm_ppf(p: f64) -> f64 {
    if !(p > 0.0 && p < 1.0) {
        return f64::NAN;
    }
    let (mut lo, mut hi) = (-40.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if norm_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-15 * (1.0 + mid.abs()) {
            break;
        }
    }
    let mut x = 0.5 * (lo + hi);
    for _ in 0..3 {
        let pdf = (-0.5 * x * x).exp() / (2.0 * PI).sqrt();
        if pdf > 0.0 {
            x -= (norm_cdf(x) - p) / pdf;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gamma_values() {
        // Gamma(5) = 24, Gamma(1/2) = sqrt(pi).
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
        assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-13);
        // P(1, x) = 1 - e^-x.
        assert!((gamma_p(1.0, 2.5) - (1.0 - (-2.5f64).exp())).abs() < 1e-14);
        // chi2 with 2 dof: sf(x) = e^(-x/2).
        assert!((chi2_sf(7.0, 2.0) - (-3.5f64).exp()).abs() < 1e-14);
    }

    #[test]
    fn normal_quantiles() {
        assert!((norm_ppf(0.995) - 2.5758293035489004).abs() < 1e-9);
        assert!((norm_ppf(0.975) - 1.959963984540054).abs() < 1e-9);
        assert!((norm_cdf(0.0) - 0.5).abs() < 1e-15);
    }
}
