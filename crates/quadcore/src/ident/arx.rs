//! ARX estimation by linear least squares.
//!
//! `theta = argmin sum_t (y(t) - phi(t)^T theta)^2` with `phi(t)` the lagged outputs (negated)
//! and inputs of [`Structure::columns`]. The normal equations are formed from the lag-structured
//! Gram matrix (O(N p), never the N x p regressor), solved by Cholesky after column scaling, and
//! polished by one step of iterative refinement with residuals computed directly from the data.
//! When the scaled regressor's condition number exceeds [`GRAM_COND_LIMIT`] the fit is redone by
//! Householder QR on the materialised regressor, and the result says so.

use nalgebra::{DMatrix, DVector};

use super::prbs::pivot_order;
use super::{count_rows, lag_gram, regressor_matrix, residual_pass, validate_records, Column, LagRange, Record, Structure};
use crate::error::{Error, Result};
use crate::linalg::{qr_lstsq, GramFactor, Solver, GRAM_COND_LIMIT};

/// Upper bound on the elements of a materialised regressor (QR fallback), 2e8 doubles = 1.6 GB.
pub const MAX_REGRESSOR_ELEMENTS: usize = 200_000_000;

/// Options of [`arx`].
#[derive(Debug, Clone)]
pub struct ArxOptions {
    /// Refuse inputs whose excitation order is below `nb` (default true).
    pub check_excitation: bool,
    /// Skip the Gram path and solve by QR directly.
    pub force_qr: bool,
}

impl Default for ArxOptions {
    fn default() -> Self {
        ArxOptions { check_excitation: true, force_qr: false }
    }
}

/// An estimated ARX model with its statistics.
#[derive(Debug, Clone)]
pub struct ArxFit {
    pub structure: Structure,
    /// `[a1..a_na, b(input 0)..., b(input 1)...]`, delay zeros excluded.
    pub params: Vec<f64>,
    /// Parameter covariance `sigma2 (X^T X)^-1`.
    pub cov: DMatrix<f64>,
    /// Residual sum of squares over the regressor rows.
    pub rss: f64,
    /// Number of regressor rows N.
    pub n_obs: usize,
    /// First regressor row of each record.
    pub t0: usize,
    /// Which solver produced the estimate.
    pub solver: Solver,
    /// Condition number of the column-scaled regressor.
    pub cond: f64,
    /// Excitation order verified for each input, searched up to its `nb` (so `nb` when the check
    /// passed, 0 when the check was skipped).
    pub excitation: Vec<usize>,
}

impl ArxFit {
    /// Maximum-likelihood noise variance `V = RSS / N`.
    pub fn noise_variance(&self) -> f64 {
        self.rss / self.n_obs as f64
    }
    /// Unbiased residual variance `RSS / (N - d)` used for the parameter covariance.
    pub fn sigma2(&self) -> f64 {
        self.rss / (self.n_obs - self.structure.n_params()) as f64
    }
    /// `AIC = N ln V + 2 d + N (ln 2 pi + 1)` (Gaussian log-likelihood form).
    pub fn aic(&self) -> f64 {
        aic(self.rss, self.n_obs, self.structure.n_params())
    }
    /// `FPE = V (1 + d/N) / (1 - d/N)`.
    pub fn fpe(&self) -> f64 {
        fpe(self.rss, self.n_obs, self.structure.n_params())
    }
    /// `[1, a1, ..., a_na]`.
    pub fn a(&self) -> Vec<f64> {
        let mut a = vec![1.0];
        a.extend_from_slice(&self.params[..self.structure.na]);
        a
    }
    /// One row per input: `nk` zeros then the `nb` coefficients.
    pub fn b(&self) -> Vec<Vec<f64>> {
        split_b(&self.structure, &self.params)
    }
}

/// B polynomials with their delay zeros from a parameter vector.
pub fn split_b(s: &Structure, params: &[f64]) -> Vec<Vec<f64>> {
    let mut off = s.na;
    s.nb.iter()
        .zip(&s.nk)
        .map(|(nb, nk)| {
            let mut b = vec![0.0; nk + nb];
            b[*nk..].copy_from_slice(&params[off..off + nb]);
            off += nb;
            b
        })
        .collect()
}

/// Akaike's criterion in the Gaussian form of CONVENTIONS.md.
pub fn aic(rss: f64, n: usize, d: usize) -> f64 {
    let nf = n as f64;
    let v = rss / nf;
    nf * v.ln() + 2.0 * d as f64 + nf * ((2.0 * std::f64::consts::PI).ln() + 1.0)
}

/// Akaike's final prediction error.
pub fn fpe(rss: f64, n: usize, d: usize) -> f64 {
    let nf = n as f64;
    let r = d as f64 / nf;
    (rss / nf) * (1.0 + r) / (1.0 - r)
}

/// Condition number of the scaled regressor above which the Cholesky solution is refined.
/// Below it the normal equations are accurate to about eps * cond^2 < 2e-9 relative.
pub const REFINE_COND: f64 = 3e3;

/// `RSS = y'y - theta' X'y` from the Gram matrix is used when it is at least this fraction of
/// `y'y`: its rounding error is then below about eps / RSS_FROM_GRAM = 2e-10 relative. Smaller
/// residuals are summed from the data.
pub const RSS_FROM_GRAM: f64 = 1e-6;

/// Checks that every input used by the structure excites at least `nb` coefficients, from the
/// input's block of the Gram matrix `full` (lags nk..nk+nb-1 over the regressor rows; the
/// definition of [`super::excitation_order`], searched up to nb).
pub(crate) fn excitation_from_gram(full: &DMatrix<f64>, s: &Structure) -> Result<Vec<usize>> {
    let mut orders = Vec::with_capacity(s.nb.len());
    let mut off = s.na + 1;
    for (i, nb) in s.nb.iter().enumerate() {
        let order = if *nb > 0 {
            let idx: Vec<usize> = (off..off + nb).collect();
            pivot_order(full, &idx)
        } else {
            0
        };
        if *nb > 0 && order < *nb {
            return Err(Error::NotExcited { channel: format!("input u[{i}]"), needed: *nb, achieved: order });
        }
        off += nb;
        orders.push(order);
    }
    Ok(orders)
}

/// Lag ranges for a structure with the output's lag 0 first (the target column).
pub(crate) fn ranges_with_target(s: &Structure) -> (Vec<LagRange>, Vec<usize>) {
    let mut ranges = vec![LagRange { signal: 0, lo: 0, n: s.na + 1 }];
    // Index into the full Gram of each regressor column, in parameter order.
    let mut idx: Vec<usize> = (1..=s.na).collect();
    let mut off = s.na + 1;
    for (i, (nb, nk)) in s.nb.iter().zip(&s.nk).enumerate() {
        if *nb > 0 {
            ranges.push(LagRange { signal: i + 1, lo: *nk, n: *nb });
            idx.extend(off..off + nb);
            off += nb;
        }
    }
    (ranges, idx)
}

/// A least-squares solution of one structure: parameters, `(X^T X)^-1`, the condition number of
/// the column-scaled regressor, the solver that produced it and the residual sum of squares.
#[derive(Debug, Clone)]
pub(crate) struct Solved {
    pub theta: DVector<f64>,
    pub ginv: DMatrix<f64>,
    pub cond: f64,
    pub solver: Solver,
    pub rss: f64,
}

/// Solves one structure over the regressor rows `t0..N-1` of every record (`rows` in all), from
/// the Gram matrix `full` of the lag ranges whose index 0 is the output at lag 0 (the target)
/// and whose indices `idx` are the regressor columns `cols` in parameter order. The normal
/// equations are solved by Cholesky when the scaled regressor's condition number is at most
/// [`GRAM_COND_LIMIT`] (refined above [`REFINE_COND`]); otherwise, or when the Gram looks
/// singular, Householder QR on the materialised regressor decides (it resolves rank far
/// better). `arx` and the sweep share this path, so a structure the one can fit the other can
/// rank.
pub(crate) fn solve_structure(
    records: &[Record<'_>],
    cols: &[Column],
    t0: usize,
    rows: usize,
    full: &DMatrix<f64>,
    idx: &[usize],
    force_qr: bool,
) -> Result<Solved> {
    let p = cols.len();
    let gram_try = if force_qr {
        None
    } else {
        let sign: Vec<f64> = cols.iter().map(|c| c.sign).collect();
        let g = DMatrix::from_fn(p, p, |i, j| sign[i] * sign[j] * full[(idx[i], idx[j])]);
        let rhs = DVector::from_fn(p, |i, _| sign[i] * full[(idx[i], 0)]);
        match GramFactor::new(&g, rows) {
            Ok(f) if f.cond <= GRAM_COND_LIMIT => Some((f, rhs)),
            // Ill-conditioned or apparently singular: QR decides.
            _ => None,
        }
    };
    match gram_try {
        Some((f, rhs)) => {
            let mut theta = f.solve(&rhs);
            // The normal equations lose about eps cond^2; above REFINE_COND one step of iterative
            // refinement, theta += G^-1 X^T (y - X theta), with directly computed residuals
            // restores the accuracy of a QR solution.
            if f.cond > REFINE_COND {
                let mut corr = DVector::zeros(p);
                for rec in records {
                    let (_, xe) = residual_pass(rec, cols, theta.as_slice(), t0, true);
                    for k in 0..p {
                        corr[k] += xe[k];
                    }
                }
                theta += f.solve(&corr);
            }
            // y'y - theta'X'y cancels for very good fits; then the residuals are summed from the data.
            let yy = full[(0, 0)];
            let rss_gram = yy - theta.dot(&rhs);
            let rss = if f.cond <= REFINE_COND && rss_gram >= RSS_FROM_GRAM * yy {
                rss_gram
            } else {
                records.iter().map(|rec| residual_pass(rec, cols, theta.as_slice(), t0, false).0).sum()
            };
            Ok(Solved { theta, ginv: f.inverse(), cond: f.cond, solver: Solver::Cholesky, rss })
        }
        None => {
            if rows.saturating_mul(p) > MAX_REGRESSOR_ELEMENTS {
                return Err(Error::ResourceLimit {
                    what: "QR fallback regressor (elements)".into(),
                    requested: rows.saturating_mul(p),
                    limit: MAX_REGRESSOR_ELEMENTS,
                });
            }
            let (x, y) = regressor_matrix(records, cols, t0, rows);
            let y = DVector::from_vec(y);
            let (theta, ginv, cond) = qr_lstsq(&x, &y)?;
            let e = &y - &x * &theta;
            Ok(Solved { theta, ginv, cond, solver: Solver::Qr, rss: e.norm_squared() })
        }
    }
}

/// Fits an ARX model of the given structure to one or more records.
pub fn arx(records: &[Record<'_>], s: &Structure, opts: &ArxOptions) -> Result<ArxFit> {
    let nu = validate_records(records)?;
    s.validate(nu)?;
    let t0 = s.t0();
    let p = s.n_params();
    let rows = count_rows(records, t0, p)?;
    let cols = s.columns();
    let (ranges, idx) = ranges_with_target(s);
    // One Gram matrix serves the excitation check and the normal equations.
    let full = lag_gram(records, &ranges, t0);
    let excitation = if opts.check_excitation { excitation_from_gram(&full, s)? } else { vec![0; nu] };

    let sol = solve_structure(records, &cols, t0, rows, &full, &idx, opts.force_qr)?;
    let (theta, ginv, cond, solver, rss) = (sol.theta, sol.ginv, sol.cond, sol.solver, sol.rss);
    let sigma2 = rss / (rows - p) as f64;
    let cov = ginv * sigma2;
    Ok(ArxFit { structure: s.clone(), params: theta.as_slice().to_vec(), cov, rss, n_obs: rows, t0, solver, cond, excitation })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// y(t) = -a1 y(t-1) - a2 y(t-2) + b u(t-nk) ... generated exactly.
    fn generate(a: &[f64], b: &[Vec<f64>], u: &[Vec<f64>], noise: &[f64]) -> Vec<f64> {
        let n = u[0].len();
        let mut y = vec![0.0; n];
        for t in 0..n {
            let mut v = noise[t];
            for (i, ai) in a.iter().enumerate() {
                if t > i {
                    v -= ai * y[t - i - 1];
                }
            }
            for (bi, ui) in b.iter().zip(u) {
                for (l, bl) in bi.iter().enumerate() {
                    if t >= l {
                        v += bl * ui[t - l];
                    }
                }
            }
            y[t] = v;
        }
        y
    }

    #[test]
    fn noise_free_miso_is_recovered_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 2000;
        let u0: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let u1: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a = [-1.2, 0.5];
        let b = vec![vec![0.0, 0.0, 0.8, -0.3], vec![0.0, 1.5]];
        let y = generate(&a, &b, &[u0.clone(), u1.clone()], &vec![0.0; n]);
        let rec = Record::new(&y, vec![&u0, &u1]);
        let s = Structure { na: 2, nb: vec![2, 1], nk: vec![2, 1] };
        let fit = arx(&[rec], &s, &ArxOptions::default()).unwrap();
        let truth = [-1.2, 0.5, 0.8, -0.3, 1.5];
        for (p, t) in fit.params.iter().zip(truth) {
            assert!((p - t).abs() < 1e-9, "{p} vs {t}");
        }
        assert_eq!(fit.solver, Solver::Cholesky);
        let b0 = &fit.b()[0];
        assert_eq!(b0.len(), 4);
        assert_eq!(&b0[..2], &[0.0, 0.0]);
        assert!((b0[2] - 0.8).abs() < 1e-9 && (b0[3] + 0.3).abs() < 1e-9);
        let qr = arx(&[Record::new(&y, vec![&u0, &u1])], &s, &ArxOptions { force_qr: true, ..Default::default() }).unwrap();
        for (p, t) in qr.params.iter().zip(truth) {
            assert!((p - t).abs() < 1e-9);
        }
    }

    #[test]
    fn constant_input_is_not_exciting() {
        let u = vec![1.0; 500];
        let y: Vec<f64> = (0..500).map(|i| (i as f64 * 0.1).sin()).collect();
        let e = arx(&[Record::new(&y, vec![&u])], &Structure::siso(2, 2, 1), &ArxOptions::default()).unwrap_err();
        assert!(matches!(e, Error::NotExcited { needed: 2, achieved: 1, .. }), "{e:?}");
    }

    #[test]
    fn duplicate_inputs_are_rank_deficient() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let u: Vec<f64> = (0..400).map(|_| rng.random_range(-1.0..1.0)).collect();
        let y: Vec<f64> = (0..400).map(|_| rng.random_range(-1.0..1.0)).collect();
        let e = arx(&[Record::new(&y, vec![&u, &u])], &Structure { na: 1, nb: vec![1, 1], nk: vec![1, 1] }, &ArxOptions::default())
            .unwrap_err();
        assert!(matches!(e, Error::RankDeficient { rank: 2, cols: 3, .. }), "{e:?}");
    }

    #[test]
    fn too_short_and_bad_lengths_are_typed() {
        let y = vec![0.0; 5];
        let u = vec![1.0; 5];
        assert!(matches!(
            arx(&[Record::new(&y, vec![&u])], &Structure::siso(4, 4, 1), &ArxOptions::default()),
            Err(Error::TooShort { .. })
        ));
        let u2 = vec![1.0; 4];
        assert!(matches!(arx(&[Record::new(&y, vec![&u2])], &Structure::siso(1, 1, 1), &ArxOptions::default()), Err(Error::Shape { .. })));
        let mut yn = vec![0.0; 50];
        yn[7] = f64::NAN;
        let un = vec![1.0; 50];
        assert!(matches!(
            arx(&[Record::new(&yn, vec![&un])], &Structure::siso(1, 1, 1), &ArxOptions::default()),
            Err(Error::NonFinite { index: 7, .. })
        ));
    }
}

#[cfg(test)]
mod no_panic {
    //! Random structures and data, including degenerate ones: every entry point returns
    //! `Ok` or a typed `Err`, never panics.
    use super::*;
    use crate::ident::{predict, resid, resid::ResidSegment, simulate, sweep, Criterion, SweepGrid};
    use proptest::prelude::*;

    fn value() -> impl Strategy<Value = f64> {
        prop_oneof![8 => -1e3f64..1e3, 1 => Just(0.0), 1 => Just(f64::NAN), 1 => Just(1e200)]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn never_panics(y in proptest::collection::vec(value(), 0..40), u in proptest::collection::vec(value(), 0..40),
                        na in 0usize..6, nb in 0usize..6, nk in 0usize..4, h in 0usize..5) {
            let n = y.len().min(u.len());
            let (y, u) = (&y[..n], &u[..n]);
            let rec = [Record::new(y, vec![u])];
            let s = Structure::siso(na, nb, nk);
            let _ = arx(&rec, &s, &ArxOptions::default());
            let _ = arx(&rec, &s, &ArxOptions { check_excitation: false, force_qr: true });
            let _ = crate::ident::iv(&rec, &s, 2);
            let grid = SweepGrid { na: vec![0, na], nb: vec![nb], nk: vec![nk, 0] };
            let _ = sweep(&rec, &grid, Some(&rec), Criterion::ValFit, true);
            let a: Vec<f64> = y.iter().take(na).copied().collect();
            let b = vec![u.iter().take(nb).copied().collect::<Vec<f64>>()];
            let _ = simulate(&a, &b, &[u], &y[..y.len().min(na)]);
            let _ = predict(&a, &b, &rec[0], if h == 0 { None } else { Some(h) });
            let _ = resid(&[ResidSegment { e: y, u: vec![u] }], na.max(1), 0.99);
            let _ = crate::ident::excitation_order(u, Some(nb));
        }
    }
}
