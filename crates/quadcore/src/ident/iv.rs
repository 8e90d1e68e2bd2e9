//! Instrumental-variable estimation of ARX structures.
//!
//! Classic IV (Soderstrom and Stoica, "Instrumental variable methods", the variant MATLAB calls
//! `iv` with model-generated instruments): a first-stage ARX fit of the same structure is
//! simulated from the inputs alone, `x(t) = B/A u(t)` (zero initial conditions), and the
//! instruments are `zeta(t) = [-x(t-1..t-na), u lags]`, uncorrelated with the noise even when
//! the equation error is coloured. Then `theta = (Z' Phi)^-1 Z' y`. With `iterations > 1` the
//! instruments are regenerated from the previous IV estimate. The covariance is the standard
//! `sigma2 M^-1 (Z'Z) M^-T`, `M = Z' Phi`, `sigma2` from the equation errors.

use nalgebra::{DMatrix, DVector};

use super::arx::{arx, split_b, ArxFit, ArxOptions};
use super::simulate::simulate;
use super::{count_rows, equation_errors, validate_records, Column, Record, Structure};
use crate::error::{Error, Result};
use crate::linalg::{dot, solve_square, Solver};

/// `sum_t L_i(t) R_j(t)` over rows `t0..N-1` of every record, for explicit column lists whose
/// signals are looked up in `signals[record]` (signal index as in [`Column`]).
fn cross(signals: &[Vec<&[f64]>], left: &[Column], right: &[Column], t0: usize) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(left.len(), right.len());
    for sig in signals {
        let n = sig[0].len();
        for (i, l) in left.iter().enumerate() {
            let xl = &sig[l.signal][t0 - l.lag..n - l.lag];
            for (j, r) in right.iter().enumerate() {
                let xr = &sig[r.signal][t0 - r.lag..n - r.lag];
                m[(i, j)] += l.sign * r.sign * dot(xl, xr);
            }
        }
    }
    m
}

/// Fits the structure by instrumental variables; `iterations >= 1`.
pub fn iv(records: &[Record<'_>], s: &Structure, iterations: usize) -> Result<ArxFit> {
    let nu = validate_records(records)?;
    s.validate(nu)?;
    if iterations == 0 || iterations > 50 {
        return Err(Error::invalid("iterations", iterations, "must be between 1 and 50"));
    }
    let t0 = s.t0();
    let p = s.n_params();
    let rows = count_rows(records, t0, p)?;
    let first = arx(records, s, &ArxOptions::default())?;
    let cols = s.columns();
    // Signal layout per record: 0 = y, 1..=nu inputs, nu + 1 = instrument x.
    let xsig = nu + 1;
    let inst: Vec<Column> = cols.iter().map(|c| if c.signal == 0 { Column { signal: xsig, lag: c.lag, sign: -1.0 } } else { *c }).collect();
    let target = [Column { signal: 0, lag: 0, sign: 1.0 }];
    let mut theta = first.params.clone();
    let mut last = None;
    for _ in 0..iterations {
        let a = &theta[..s.na];
        let b = split_b(s, &theta);
        let mut xs = Vec::with_capacity(records.len());
        for rec in records {
            let x = simulate(a, &b, &rec.u, &[]).map_err(|e| match e {
                Error::UnstableSimulation { max_pole_radius, .. } => Error::UnstableSimulation {
                    reason: "the auxiliary model that generates the instruments is unstable".into(),
                    max_pole_radius,
                },
                other => other,
            })?;
            xs.push(x);
        }
        let signals: Vec<Vec<&[f64]>> = records
            .iter()
            .zip(&xs)
            .map(|(rec, x)| {
                let mut v = vec![rec.y];
                v.extend(rec.u.iter().copied());
                v.push(x.as_slice());
                v
            })
            .collect();
        let m = cross(&signals, &inst, &cols, t0);
        let zy = cross(&signals, &inst, &target, t0);
        let zy = DVector::from_column_slice(zy.as_slice());
        let (th, minv, cond) = solve_square(&m, &zy)?;
        let zz = cross(&signals, &inst, &inst, t0);
        theta = th.as_slice().to_vec();
        last = Some((minv, zz, cond));
    }
    let (minv, zz, cond) = last.expect("at least one iteration");
    let mut rss = 0.0;
    for rec in records {
        let e = equation_errors(rec, &cols, &theta, t0);
        rss += dot(&e, &e);
    }
    if theta.iter().any(|v| !v.is_finite()) || !rss.is_finite() {
        return Err(Error::NoConvergence { what: "IV estimate".into(), reason: "non-finite estimate".into() });
    }
    let sigma2 = rss / (rows - p) as f64;
    let cov = &minv * zz * minv.transpose() * sigma2;
    Ok(ArxFit { structure: s.clone(), params: theta, cov, rss, n_obs: rows, t0, solver: Solver::Lu, cond, excitation: first.excitation })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn iv_is_consistent_under_coloured_noise_where_arx_is_biased() {
        // y = B/A u + v with v white measurement noise (an output-error system): ARX is biased,
        // IV is not.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let nd = Normal::new(0.0, 1.0).unwrap();
        let n = 40_000;
        let u: Vec<f64> = (0..n).map(|_| nd.sample(&mut rng)).collect();
        let a = [-1.5, 0.7];
        let b = vec![vec![0.0, 1.0, 0.5]];
        let x = simulate(&a, &b, &[&u], &[]).unwrap();
        let y: Vec<f64> = x.iter().map(|v| v + 1.0 * nd.sample(&mut rng)).collect();
        let s = Structure::siso(2, 2, 1);
        let rec = [Record::new(&y, vec![&u])];
        let fit_iv = iv(&rec, &s, 2).unwrap();
        let fit_arx = arx(&rec, &s, &ArxOptions::default()).unwrap();
        let truth = [-1.5, 0.7, 1.0, 0.5];
        let err = |p: &[f64]| p.iter().zip(truth).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(err(&fit_iv.params) < 0.05, "iv {:?}", fit_iv.params);
        assert!(err(&fit_arx.params) > 0.1, "arx should be biased: {:?}", fit_arx.params);
        // The reported standard deviations cover the error.
        for (k, t) in truth.iter().enumerate() {
            let sd = fit_iv.cov[(k, k)].sqrt();
            assert!((fit_iv.params[k] - t).abs() < 5.0 * sd, "param {k}: {} +- {sd}", fit_iv.params[k]);
        }
    }
}
