//! Four-stage optimal instrumental variables (Ljung, "System Identification", section 15.3)
//! for the ARX structure `A(q) y = B(q) u + v` with coloured `v`.
//!
//! 1. ARX least squares gives `A1, B1`.
//! 2. Instruments `x1 = B1/A1 u` (simulated from rest); IV with `zeta = [-x1 lags, u lags]`
//!    gives `A2, B2`.
//! 3. The equation error `w = A2 y - B2 u` is fitted by an AR model `L(q) w = e` of order
//!    `na + sum(nb)` (least squares).
//! 4. Instruments `x2 = B2/A2 u`; `y`, `u` and `x2` are prefiltered by `L` (from rest) and the
//!    IV estimate is computed on the filtered signals.
//!
//! The covariance is `sigma2 M^-1 (Z'Z) M^-T`, `M = Z'Phi` on the filtered signals, with
//! `sigma2` the variance of the filtered equation errors (white when `L` whitens the noise,
//! which the prefilter is designed to achieve). The reported RSS is that of the unfiltered
//! equation errors, the one-step prediction errors of the ARX-structure model.

use nalgebra::{DMatrix, DVector};

use super::arx::{arx, split_b, ArxFit, ArxOptions};
use super::pem::filter;
use super::simulate::simulate;
use super::{count_rows, equation_errors, validate_records, Column, Record, Structure};
use crate::error::{Error, Result};
use crate::linalg::{dot, solve_square, Solver};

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

fn instruments(records: &[Record<'_>], s: &Structure, theta: &[f64]) -> Result<Vec<Vec<f64>>> {
    let a = &theta[..s.na];
    let b = split_b(s, theta);
    records
        .iter()
        .map(|rec| {
            simulate(a, &b, &rec.u, &[]).map_err(|e| match e {
                Error::UnstableSimulation { max_pole_radius, .. } => Error::UnstableSimulation {
                    reason: "the auxiliary model that generates the instruments is unstable".into(),
                    max_pole_radius,
                },
                other => other,
            })
        })
        .collect()
}

/// Estimate, `M^-1`, `Z'Z` and the condition number of `M` of one IV solve.
type IvSolution = (Vec<f64>, DMatrix<f64>, DMatrix<f64>, f64);

/// One IV solve on (possibly filtered) signals `[y, u.., x]` per record.
fn iv_solve(signals: &[Vec<&[f64]>], s: &Structure, t0: usize) -> Result<IvSolution> {
    let nu = s.nb.len();
    let cols = s.columns();
    let xsig = nu + 1;
    let inst: Vec<Column> = cols.iter().map(|c| if c.signal == 0 { Column { signal: xsig, lag: c.lag, sign: -1.0 } } else { *c }).collect();
    let target = [Column { signal: 0, lag: 0, sign: 1.0 }];
    let m = cross(signals, &inst, &cols, t0);
    let zy = cross(signals, &inst, &target, t0);
    let (th, minv, cond) = solve_square(&m, &DVector::from_column_slice(zy.as_slice()))?;
    let zz = cross(signals, &inst, &inst, t0);
    Ok((th.as_slice().to_vec(), minv, zz, cond))
}

fn stack<'a>(ys: &[&'a [f64]], us: &[Vec<&'a [f64]>], xs: &'a [Vec<f64>]) -> Vec<Vec<&'a [f64]>> {
    ys.iter()
        .zip(us)
        .zip(xs)
        .map(|((y, u), x)| {
            let mut v = vec![*y];
            v.extend(u.iter().copied());
            v.push(x.as_slice());
            v
        })
        .collect()
}

/// Fits the ARX structure by the four-stage IV method.
pub fn iv4(records: &[Record<'_>], s: &Structure) -> Result<ArxFit> {
    let nu = validate_records(records)?;
    s.validate(nu)?;
    let t0 = s.t0();
    let p = s.n_params();
    let rows = count_rows(records, t0, p)?;
    // Stage 1.
    let first = arx(records, s, &ArxOptions::default())?;
    // Stage 2.
    let x1 = instruments(records, s, &first.params)?;
    let ys: Vec<&[f64]> = records.iter().map(|r| r.y).collect();
    let us: Vec<Vec<&[f64]>> = records.iter().map(|r| r.u.clone()).collect();
    let (th2, _, _, _) = iv_solve(&stack(&ys, &us, &x1), s, t0)?;
    // Stage 3: AR model of the equation error.
    let cols = s.columns();
    let nl = p.min(rows / 4).max(1);
    let ws: Vec<Vec<f64>> = records
        .iter()
        .map(|rec| {
            let e = equation_errors(rec, &cols, &th2, t0);
            let mut full = vec![0.0; rec.len()];
            full[t0..].copy_from_slice(&e);
            full
        })
        .collect();
    let ar_s = Structure { na: nl, nb: vec![], nk: vec![] };
    let wrecs: Vec<Record<'_>> = ws.iter().map(|w| Record::new(&w[t0..], vec![])).collect();
    let lpoly = match arx(&wrecs, &ar_s, &ArxOptions { check_excitation: false, force_qr: false }) {
        Ok(f) => f.params,
        // An equation error that an AR model cannot describe (for example exactly zero): no prefilter.
        Err(_) => vec![0.0; nl],
    };
    let lnum: Vec<f64> = std::iter::once(1.0).chain(lpoly.iter().copied()).collect();
    // Stage 4.
    let x2 = instruments(records, s, &th2)?;
    let yf: Vec<Vec<f64>> = records.iter().map(|r| filter(&lnum, &[], r.y)).collect();
    let uf: Vec<Vec<Vec<f64>>> = records.iter().map(|r| r.u.iter().map(|u| filter(&lnum, &[], u)).collect()).collect();
    let xf: Vec<Vec<f64>> = x2.iter().map(|x| filter(&lnum, &[], x)).collect();
    let yfr: Vec<&[f64]> = yf.iter().map(|v| v.as_slice()).collect();
    let ufr: Vec<Vec<&[f64]>> = uf.iter().map(|r| r.iter().map(|v| v.as_slice()).collect()).collect();
    let (theta, minv, zz, cond) = iv_solve(&stack(&yfr, &ufr, &xf), s, t0)?;
    let mut rss = 0.0;
    for rec in records {
        let e = equation_errors(rec, &cols, &theta, t0);
        rss += dot(&e, &e);
    }
    let mut rss_f = 0.0;
    for (y, u) in yfr.iter().zip(&ufr) {
        let e = equation_errors(&Record::new(y, u.clone()), &cols, &theta, t0);
        rss_f += dot(&e, &e);
    }
    if theta.iter().any(|v| !v.is_finite()) || !rss.is_finite() || !rss_f.is_finite() {
        return Err(Error::NoConvergence { what: "IV4 estimate".into(), reason: "non-finite estimate".into() });
    }
    let sigma2 = rss_f / (rows - p) as f64;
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
    fn iv4_is_consistent_under_coloured_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let nd = Normal::new(0.0, 1.0).unwrap();
        let n = 20_000;
        let u: Vec<f64> = (0..n).map(|_| nd.sample(&mut rng)).collect();
        let e: Vec<f64> = (0..n).map(|_| nd.sample(&mut rng)).collect();
        // A y = B u + v, v = 1/(1 - 0.9 q^-1) e (strongly coloured).
        let v = filter(&[1.0], &[-0.9], &e);
        let a = [-1.5, 0.7];
        let bu = filter(&[0.0, 1.0, 0.5], &[], &u);
        let rhs: Vec<f64> = bu.iter().zip(&v).map(|(x, y)| x + 0.5 * y).collect();
        let y = filter(&[1.0], &a, &rhs);
        let s = Structure::siso(2, 2, 1);
        let fit = iv4(&[Record::new(&y, vec![&u])], &s).unwrap();
        let truth = [-1.5, 0.7, 1.0, 0.5];
        for (k, t) in truth.iter().enumerate() {
            let sd = fit.cov[(k, k)].sqrt();
            assert!((fit.params[k] - t).abs() < 4.0 * sd, "param {k}: {} +- {sd}", fit.params[k]);
        }
    }
}
