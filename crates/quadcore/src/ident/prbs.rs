//! Pseudo-random binary sequences and the persistent-excitation check.

use super::{lag_gram, LagRange, Record};
use crate::error::{check_finite, check_positive, Error, Result};

/// Feedback taps (1-based bit positions) of maximal-length Fibonacci LFSRs for 2..=20 bits.
/// Each gives period `2^n - 1`; the unit test walks every one of them through its full period.
const TAPS: [&[u32]; 19] = [
    &[2, 1],
    &[3, 2],
    &[4, 3],
    &[5, 3],
    &[6, 5],
    &[7, 6],
    &[8, 6, 5, 4],
    &[9, 5],
    &[10, 7],
    &[11, 9],
    &[12, 11, 10, 4],
    &[13, 12, 11, 8],
    &[14, 13, 12, 2],
    &[15, 14],
    &[16, 15, 13, 4],
    &[17, 14],
    &[18, 11],
    &[19, 18, 17, 14],
    &[20, 17],
];

/// Feedback taps for an `nbits` register.
pub fn taps(nbits: u32) -> Result<&'static [u32]> {
    if !(2..=20).contains(&nbits) {
        return Err(Error::invalid("nbits", nbits, "must be between 2 and 20"));
    }
    Ok(TAPS[(nbits - 2) as usize])
}

/// Maximal-length PRBS: `n_samples` values of `+-amplitude`, each register state held for
/// `clock` samples. The register starts at `state` (any non-zero value below `2^nbits`); the
/// output is the register's newest bit, 1 mapped to `+amplitude`, 0 to `-amplitude`. One period
/// is `(2^nbits - 1) * clock` samples.
pub fn prbs(nbits: u32, clock: usize, amplitude: f64, n_samples: usize, state: u32) -> Result<Vec<f64>> {
    let t = taps(nbits)?;
    if clock == 0 {
        return Err(Error::invalid("clock", clock, "must be >= 1 sample"));
    }
    check_positive("amplitude", amplitude)?;
    let mask = (1u32 << nbits) - 1;
    if state & mask == 0 || state > mask {
        return Err(Error::invalid("state", state, &format!("must be in 1..={mask} (a zero register never leaves zero)")));
    }
    if n_samples > 500_000_000 {
        return Err(Error::ResourceLimit { what: "PRBS samples".into(), requested: n_samples, limit: 500_000_000 });
    }
    let mut s = state;
    let mut out = Vec::with_capacity(n_samples);
    while out.len() < n_samples {
        let fb = t.iter().fold(0u32, |acc, k| acc ^ ((s >> (k - 1)) & 1));
        s = ((s << 1) | fb) & mask;
        let v = if s & 1 == 1 { amplitude } else { -amplitude };
        for _ in 0..clock {
            if out.len() == n_samples {
                break;
            }
            out.push(v);
        }
    }
    Ok(out)
}

/// A PRBS design from the system's time constants (THESIS eq 4.14).
#[derive(Debug, Clone, PartialEq)]
pub struct PrbsDesign {
    /// Register length n.
    pub nbits: u32,
    /// Sequence length `N = 2^n - 1`.
    pub length: usize,
    /// Clock period in samples (`dt / ts`, rounded, at least 1).
    pub clock: usize,
    /// Clock period dt in seconds as realised (`clock * ts`).
    pub dt: f64,
    /// Clock period asked for by eq 4.14 before rounding to the sample grid.
    pub dt_exact: f64,
    /// Period `T = N dt` in seconds.
    pub period: f64,
    /// `T / tau_max`, between 3 and 5 when the register length allows it.
    pub period_ratio: f64,
}

/// Designs a PRBS for time constants `tau_min <= tau_max` (seconds) and sample time `ts`.
///
/// Eq 4.14: the clock period follows from `0.3 / dt = 1 / (2 pi tau_min)`, i.e.
/// `dt = 0.6 pi tau_min`, so the PRBS spectrum stays flat up to the fastest dynamics; the
/// register length is the smallest `n` whose period `N dt` reaches `ratio * tau_max`
/// (`ratio` between 3 and 5, default 4) so the static gain is well identified.
pub fn prbs_design(tau_min: f64, tau_max: f64, ts: f64, ratio: f64) -> Result<PrbsDesign> {
    check_positive("tau_min", tau_min)?;
    check_positive("tau_max", tau_max)?;
    check_positive("ts", ts)?;
    if !(3.0..=5.0).contains(&ratio) {
        return Err(Error::invalid("ratio", ratio, "eq 4.14 asks for N dt between 3 and 5 tau_max"));
    }
    if tau_min > tau_max {
        return Err(Error::invalid("tau_min", tau_min, &format!("must not exceed tau_max = {tau_max}")));
    }
    let dt_exact = 0.6 * std::f64::consts::PI * tau_min;
    let clock = ((dt_exact / ts).round() as usize).max(1);
    let dt = clock as f64 * ts;
    let need = ratio * tau_max / dt;
    let mut nbits = 2u32;
    while (((1u64 << nbits) - 1) as f64) < need {
        nbits += 1;
        if nbits > 20 {
            return Err(Error::invalid("tau_max / tau_min", tau_max / tau_min, "needs a register longer than 20 bits"));
        }
    }
    let length = (1usize << nbits) - 1;
    let period = length as f64 * dt;
    Ok(PrbsDesign { nbits, length, clock, dt, dt_exact, period, period_ratio: period / tau_max })
}

/// Relative threshold on a Cholesky pivot (the Schur complement of the next lag, relative to
/// its variance) below which the covariance matrix of the next order is taken as singular.
pub const EXCITATION_TOL: f64 = 1e-9;

/// Persistent-excitation order of an input: the largest `n` for which the sample covariance
/// matrix `R_n = sum_t phi(t) phi(t)^T`, `phi(t) = [u(t), u(t-1), ..., u(t-n+1)]`, over a common
/// range of rows, is numerically non-singular. Decided by a Cholesky factorisation of the largest
/// matrix, one column at a time: `R_(n+1)` is singular when the pivot of column n + 1 (the
/// variance of `u(t-n)` not explained by the n newer lags) falls below `EXCITATION_TOL` times its
/// variance. The mean is not removed, so a constant input excites order 1 and a zero input
/// order 0; a sinusoid excites order 2; a PRBS of period P excites order P. The search stops at
/// `max_order` (default `min(N / 3, 50)`, as MATLAB's `pexcit`).
pub fn excitation_order(u: &[f64], max_order: Option<usize>) -> Result<usize> {
    check_finite("u", u)?;
    if u.is_empty() {
        return Err(Error::TooShort { needed: 1, got: 0, reason: "empty input".into() });
    }
    Ok(excitation_order_pooled(&[u], max_order))
}

/// [`excitation_order`] over several records (sums pooled, never across records).
pub(crate) fn excitation_order_pooled(chans: &[&[f64]], max_order: Option<usize>) -> usize {
    let ntot: usize = chans.iter().map(|c| c.len()).sum();
    let longest = chans.iter().map(|c| c.len()).max().unwrap_or(0);
    let cap = max_order.unwrap_or_else(|| (ntot / 3).min(50)).min(longest.saturating_sub(1)).max(1);
    if longest == 0 {
        return 0;
    }
    let t0 = cap - 1;
    let recs: Vec<Record<'_>> = chans.iter().filter(|c| c.len() > t0).map(|c| Record::new(c, vec![])).collect();
    if recs.is_empty() {
        return 0;
    }
    let g = lag_gram(&recs, &[LagRange { signal: 0, lo: 0, n: cap }], t0);
    let idx: Vec<usize> = (0..cap).collect();
    pivot_order(&g, &idx)
}

/// Number of leading columns of the sub-block `g[idx][idx]` (consecutive lags of one signal)
/// that a column-by-column Cholesky accepts before the first negligible pivot (a pivot below
/// `EXCITATION_TOL` times its column's variance): the excitation order over those rows.
pub(crate) fn pivot_order(g: &nalgebra::DMatrix<f64>, idx: &[usize]) -> usize {
    let cap = idx.len();
    let mut l = vec![vec![0.0f64; cap]; cap];
    for j in 0..cap {
        let gjj = g[(idx[j], idx[j])];
        let mut d = gjj;
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if !(gjj > 0.0) || !(d > EXCITATION_TOL * gjj) {
            return j;
        }
        let dj = d.sqrt();
        l[j][j] = dj;
        for i in (j + 1)..cap {
            let mut s = g[(idx[i], idx[j])];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / dj;
        }
    }
    cap
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_register_is_maximal_length() {
        for n in 2..=20u32 {
            let t = taps(n).unwrap();
            let mask = (1u32 << n) - 1;
            let start = 1u32;
            let mut s = start;
            let mut period = 0u64;
            loop {
                let fb = t.iter().fold(0u32, |acc, k| acc ^ ((s >> (k - 1)) & 1));
                s = ((s << 1) | fb) & mask;
                period += 1;
                if s == start {
                    break;
                }
            }
            assert_eq!(period, (1u64 << n) - 1, "nbits {n}");
        }
    }

    #[test]
    fn prbs_balance_and_clock() {
        let x = prbs(7, 3, 2.0, 127 * 3, 1).unwrap();
        let plus = x.iter().filter(|v| **v > 0.0).count();
        // A maximal sequence has 2^(n-1) ones and 2^(n-1) - 1 zeros per period.
        assert_eq!(plus, 64 * 3);
        assert!(x.chunks(3).all(|c| c[0] == c[1] && c[1] == c[2]));
        assert!(prbs(7, 1, 1.0, 10, 0).is_err());
        assert!(prbs(21, 1, 1.0, 10, 1).is_err());
        assert!(prbs(7, 0, 1.0, 10, 1).is_err());
    }

    #[test]
    fn excitation_orders() {
        assert_eq!(excitation_order(&[1.0; 300], None).unwrap(), 1);
        assert_eq!(excitation_order(&[0.0; 300], None).unwrap(), 0);
        // A single sinusoid is persistently exciting of order 2.
        let s: Vec<f64> = (0..3000).map(|i| (i as f64 * 0.3).sin()).collect();
        assert_eq!(excitation_order(&s, Some(20)).unwrap(), 2);
        let p = prbs(5, 1, 1.0, 31 * 40, 1).unwrap();
        assert!(excitation_order(&p, Some(50)).unwrap() >= 31);
    }

    #[test]
    fn design_follows_eq_4_14() {
        let d = prbs_design(0.05, 10.0, 0.004, 4.0).unwrap();
        let dt_exact = 0.6 * std::f64::consts::PI * 0.05;
        assert!((d.dt_exact - dt_exact).abs() < 1e-15);
        assert_eq!(d.clock, (dt_exact / 0.004_f64).round() as usize);
        assert!(d.period >= 40.0 && ((d.length - 1) / 2) as f64 * d.dt < 40.0);
    }
}
