//! Levenberg-Marquardt for the small nonlinear least-squares problems of calibration.
//!
//! Minimises `RSS(x) = sum_i r_i(x)^2` with Marquardt's diagonal scaling:
//! `(J^T J + lambda diag(J^T J)) delta = -J^T r` (dimensionless damping `lambda`). The problem
//! supplies `J^T J` and `J^T r` directly, so long residual vectors are never stored. Every run is
//! bounded by `max_iter` and ends with a typed [`Termination`].

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};

/// A least-squares problem: residuals `r(x)` and their normal-equation pieces.
pub trait Problem {
    /// Number of unknowns.
    fn n_params(&self) -> usize;
    /// `sum r_i(x)^2`; may be `+inf` where the model is undefined.
    fn rss(&self, x: &DVector<f64>) -> f64;
    /// `(RSS, J^T J, J^T r)` at `x`.
    fn normal(&self, x: &DVector<f64>) -> (f64, DMatrix<f64>, DVector<f64>);
}

/// Why the iteration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// `max |J^T r| <= gtol * max(RSS, tiny)`: first-order optimality.
    Gradient,
    /// Relative step below `xtol`.
    Step,
    /// Relative RSS reduction below `ftol`, achieved by the last step or predicted by the
    /// Gauss-Newton model for the next one.
    Cost,
    /// RSS is zero to rounding.
    ZeroResidual,
    /// The damping grew past 1e16 without a decrease: at a minimum to rounding.
    Stalled,
    /// `max_iter` iterations were used.
    MaxIterations,
}

impl Termination {
    pub fn as_str(&self) -> &'static str {
        match self {
            Termination::Gradient => "gradient_tolerance",
            Termination::Step => "step_tolerance",
            Termination::Cost => "cost_tolerance",
            Termination::ZeroResidual => "zero_residual",
            Termination::Stalled => "stalled",
            Termination::MaxIterations => "max_iterations",
        }
    }

    /// All but `MaxIterations` count as converged.
    pub fn converged(&self) -> bool {
        !matches!(self, Termination::MaxIterations)
    }
}

/// Tolerances and bounds of [`levenberg_marquardt`].
#[derive(Debug, Clone, Copy)]
pub struct LmOptions {
    pub max_iter: usize,
    pub gtol: f64,
    pub xtol: f64,
    pub ftol: f64,
    pub lambda0: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions { max_iter: 200, gtol: 1e-12, xtol: 1e-13, ftol: 1e-14, lambda0: 1e-3 }
    }
}

/// Outcome of a run.
#[derive(Debug, Clone)]
pub struct LmReport {
    pub x: DVector<f64>,
    pub rss: f64,
    /// `J^T J` at `x` (for the parameter covariance).
    pub jtj: DMatrix<f64>,
    pub iterations: usize,
    pub termination: Termination,
}

fn solve_damped(a: &DMatrix<f64>, g: &DVector<f64>, lambda: f64) -> Option<DVector<f64>> {
    let p = a.nrows();
    let mut m = a.clone();
    let amax = (0..p).map(|i| a[(i, i)]).fold(0.0, f64::max);
    for i in 0..p {
        // Marquardt scaling; a floor keeps columns that vanish at this point solvable.
        let d = a[(i, i)].max(1e-15 * amax).max(f64::MIN_POSITIVE);
        m[(i, i)] += lambda * d;
    }
    let ch = nalgebra::Cholesky::new(m)?;
    let delta = ch.solve(&(-g));
    if delta.iter().all(|v| v.is_finite()) {
        Some(delta)
    } else {
        None
    }
}

/// Runs Levenberg-Marquardt from `x0`.
pub fn levenberg_marquardt<P: Problem>(problem: &P, x0: DVector<f64>, opts: &LmOptions) -> Result<LmReport> {
    if x0.len() != problem.n_params() {
        return Err(Error::shape("initial parameters", problem.n_params(), x0.len()));
    }
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite { channel: "initial parameters".into(), index: 0, count: 1 });
    }
    let mut x = x0;
    let (mut f, mut a, mut g) = problem.normal(&x);
    if !f.is_finite() {
        return Err(Error::Calibration { reason: "the model is undefined at the initial parameters (non-finite residuals)".into() });
    }
    let mut lambda = opts.lambda0;
    let mut termination = Termination::MaxIterations;
    let mut iterations = 0;
    let scale0 = f.max(f64::MIN_POSITIVE);
    for it in 0..opts.max_iter {
        iterations = it + 1;
        if f <= 1e-30 * scale0 || f == 0.0 {
            termination = Termination::ZeroResidual;
            break;
        }
        let gmax = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if gmax <= opts.gtol * f.max(1e-300) {
            termination = Termination::Gradient;
            break;
        }
        // Gauss-Newton predicted reduction g^T A^-1 g (RSS units): the most the local quadratic
        // model RSS(x + d) ~ RSS + 2 g^T d + d^T A d can still gain. Below ftol * RSS it is lost
        // in the rounding of evaluating RSS itself, so further trials could only stall.
        if let Some(d_gn) = solve_damped(&a, &g, 0.0) {
            let pred = -g.dot(&d_gn);
            if pred.is_finite() && pred >= 0.0 && pred <= opts.ftol * f {
                termination = Termination::Cost;
                break;
            }
        }
        let mut accepted = false;
        while lambda <= 1e16 {
            match solve_damped(&a, &g, lambda) {
                Some(delta) => {
                    let xn = &x + &delta;
                    let fnew = problem.rss(&xn);
                    if fnew.is_finite() && fnew < f {
                        let rel = (f - fnew) / f;
                        let step = delta.norm() / (x.norm() + opts.xtol);
                        x = xn;
                        let (f2, a2, g2) = problem.normal(&x);
                        f = f2;
                        a = a2;
                        g = g2;
                        lambda = (lambda / 10.0).max(1e-12);
                        accepted = true;
                        if step <= opts.xtol {
                            termination = Termination::Step;
                        } else if rel <= opts.ftol {
                            termination = Termination::Cost;
                        }
                        break;
                    }
                    lambda *= 10.0;
                }
                None => lambda *= 10.0,
            }
        }
        if !accepted {
            termination = Termination::Stalled;
            break;
        }
        if termination != Termination::MaxIterations {
            break;
        }
    }
    Ok(LmReport { x, rss: f, jtj: a, iterations, termination })
}

/// Eigenvalues and eigenvectors of a symmetric 3x3 matrix (bounded iteration; `None` on
/// non-finite input or no convergence).
pub(crate) fn sym_eigen3(m: &nalgebra::Matrix3<f64>) -> Option<(nalgebra::Vector3<f64>, nalgebra::Matrix3<f64>)> {
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let s = 0.5 * (m + m.transpose());
    let e = nalgebra::SymmetricEigen::try_new(s, 1e-15, 1000)?;
    Some((e.eigenvalues, e.eigenvectors))
}

/// Symmetric square root `V diag(sqrt(l)) V^T` of a symmetric positive definite 3x3 matrix.
pub(crate) fn sqrtm_spd3(m: &nalgebra::Matrix3<f64>) -> Option<nalgebra::Matrix3<f64>> {
    let (l, v) = sym_eigen3(m)?;
    if l.iter().any(|x| !(*x > 0.0)) {
        return None;
    }
    let d = nalgebra::Matrix3::from_diagonal(&l.map(f64::sqrt));
    Some(v * d * v.transpose())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as residuals r = (10 (x1 - x0^2), 1 - x0).
    struct Rosen;
    impl Problem for Rosen {
        fn n_params(&self) -> usize {
            2
        }
        fn rss(&self, x: &DVector<f64>) -> f64 {
            let r0 = 10.0 * (x[1] - x[0] * x[0]);
            let r1 = 1.0 - x[0];
            r0 * r0 + r1 * r1
        }
        fn normal(&self, x: &DVector<f64>) -> (f64, DMatrix<f64>, DVector<f64>) {
            let r = DVector::from_vec(vec![10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0]]);
            let j = DMatrix::from_row_slice(2, 2, &[-20.0 * x[0], 10.0, -1.0, 0.0]);
            (r.norm_squared(), j.transpose() * &j, j.transpose() * r)
        }
    }

    #[test]
    fn rosenbrock_converges_to_one_one() {
        let rep = levenberg_marquardt(&Rosen, DVector::from_vec(vec![-1.2, 1.0]), &LmOptions::default()).unwrap();
        assert!(rep.termination.converged(), "{:?}", rep.termination);
        assert!((rep.x[0] - 1.0).abs() < 1e-8 && (rep.x[1] - 1.0).abs() < 1e-8, "{:?}", rep.x);
    }

    #[test]
    fn iteration_bound_is_typed() {
        let opts = LmOptions { max_iter: 2, ..Default::default() };
        let rep = levenberg_marquardt(&Rosen, DVector::from_vec(vec![-1.2, 1.0]), &opts).unwrap();
        assert_eq!(rep.termination, Termination::MaxIterations);
        assert_eq!(rep.iterations, 2);
    }
}
