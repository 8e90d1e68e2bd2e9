//! Linear Kalman filter with user matrices (THESIS eq 3.17-3.19).
//!
//! Model `x_k = A x_(k-1) + B u_k + w`, `y_k = C x_k + v`, `w ~ N(0, Q)`, `v ~ N(0, R)`.
//! One step:
//! - predict (eq 3.17): `x- = A x + B u`, `P- = A P A^T + Q`;
//! - gain (eq 3.18): `K = P- C^T (C P- C^T + R)^-1`;
//! - update (eq 3.19): `x = x- + K (y - C x-)`, `P = (I - K C) P-`.

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};

/// Streaming linear Kalman filter.
#[derive(Debug, Clone)]
pub struct KalmanFilter {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    pub x: DVector<f64>,
    pub p: DMatrix<f64>,
}

fn finite(name: &str, m: &DMatrix<f64>) -> Result<()> {
    crate::error::check_finite(name, m.as_slice())
}

fn check_psd(name: &str, m: &DMatrix<f64>, strict: bool) -> Result<()> {
    let n = m.nrows();
    for i in 0..n {
        for j in 0..i {
            let tol = 1e-9 * (m[(i, j)].abs() + m[(j, i)].abs()).max(1.0);
            if (m[(i, j)] - m[(j, i)]).abs() > tol {
                return Err(Error::invalid(
                    name,
                    format!("entry ({i},{j}) = {} vs ({j},{i}) = {}", m[(i, j)], m[(j, i)]),
                    "must be symmetric",
                ));
            }
        }
    }
    if n == 0 {
        return Ok(());
    }
    let e = nalgebra::SymmetricEigen::try_new(m.clone(), 1e-14, 10_000)
        .ok_or_else(|| Error::NoConvergence { what: format!("eigenvalues of {name}"), reason: "bounded iteration".into() })?;
    let lmax = e.eigenvalues.iter().copied().fold(0.0f64, |a, v| a.max(v.abs()));
    let lmin = e.eigenvalues.iter().copied().fold(f64::INFINITY, f64::min);
    let tol = 1e-12 * lmax.max(f64::MIN_POSITIVE);
    if strict && !(lmin > tol) {
        return Err(Error::invalid(name, format!("smallest eigenvalue {lmin:.3e}"), "must be symmetric positive definite"));
    }
    if !strict && lmin < -tol {
        return Err(Error::invalid(name, format!("smallest eigenvalue {lmin:.3e}"), "must be symmetric positive semi-definite"));
    }
    Ok(())
}

impl KalmanFilter {
    /// `A` (n x n), `B` (n x m, m may be 0), `C` (p x n), `Q` (n x n, PSD), `R` (p x p, PD),
    /// initial state `x0` (n) and covariance `P0` (n x n, PSD).
    pub fn new(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        q: DMatrix<f64>,
        r: DMatrix<f64>,
        x0: DVector<f64>,
        p0: DMatrix<f64>,
    ) -> Result<KalmanFilter> {
        let n = a.nrows();
        if n == 0 || a.ncols() != n {
            return Err(Error::shape("A", "n x n with n >= 1", format!("{} x {}", a.nrows(), a.ncols())));
        }
        if b.nrows() != n {
            return Err(Error::shape("B rows", n, b.nrows()));
        }
        let p = c.nrows();
        if p == 0 || c.ncols() != n {
            return Err(Error::shape("C", format!("p x {n} with p >= 1"), format!("{} x {}", c.nrows(), c.ncols())));
        }
        if q.shape() != (n, n) {
            return Err(Error::shape("Q", format!("{n} x {n}"), format!("{} x {}", q.nrows(), q.ncols())));
        }
        if r.shape() != (p, p) {
            return Err(Error::shape("R", format!("{p} x {p}"), format!("{} x {}", r.nrows(), r.ncols())));
        }
        if x0.len() != n {
            return Err(Error::shape("x0", n, x0.len()));
        }
        if p0.shape() != (n, n) {
            return Err(Error::shape("P0", format!("{n} x {n}"), format!("{} x {}", p0.nrows(), p0.ncols())));
        }
        for (name, m) in [("A", &a), ("B", &b), ("C", &c), ("Q", &q), ("R", &r), ("P0", &p0)] {
            finite(name, m)?;
        }
        crate::error::check_finite("x0", x0.as_slice())?;
        check_psd("Q", &q, false)?;
        check_psd("R", &r, true)?;
        check_psd("P0", &p0, false)?;
        Ok(KalmanFilter { a, b, c, q, r, x: x0, p: p0 })
    }

    /// [`KalmanFilter::new`] from row lists (for callers without nalgebra types).
    pub fn from_rows(
        a: &[Vec<f64>],
        b: &[Vec<f64>],
        c: &[Vec<f64>],
        q: &[Vec<f64>],
        r: &[Vec<f64>],
        x0: &[f64],
        p0: &[Vec<f64>],
    ) -> Result<KalmanFilter> {
        fn m(name: &str, rows: &[Vec<f64>]) -> Result<DMatrix<f64>> {
            let nc = rows.first().map(|r| r.len()).unwrap_or(0);
            if let Some(i) = rows.iter().position(|r| r.len() != nc) {
                return Err(Error::shape(&format!("{name} row {i}"), nc, rows[i].len()));
            }
            Ok(DMatrix::from_fn(rows.len(), nc, |i, j| rows[i][j]))
        }
        KalmanFilter::new(m("A", a)?, m("B", b)?, m("C", c)?, m("Q", q)?, m("R", r)?, DVector::from_column_slice(x0), m("P0", p0)?)
    }

    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }
    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }
    pub fn n_outputs(&self) -> usize {
        self.c.nrows()
    }

    /// Predict with `u` (length m; empty when m = 0) and update with `y` (length p).
    pub fn step(&mut self, y: &[f64], u: &[f64]) -> Result<&DVector<f64>> {
        if y.len() != self.n_outputs() {
            return Err(Error::shape("y sample", self.n_outputs(), y.len()));
        }
        if u.len() != self.n_inputs() {
            return Err(Error::shape("u sample", self.n_inputs(), u.len()));
        }
        if y.iter().chain(u).any(|v| !v.is_finite()) {
            return Err(Error::NonFinite { channel: "y/u sample".into(), index: 0, count: 1 });
        }
        // eq 3.17
        let mut xm = &self.a * &self.x;
        if !u.is_empty() {
            xm += &self.b * DVector::from_column_slice(u);
        }
        let pm = &self.a * &self.p * self.a.transpose() + &self.q;
        // eq 3.18: K = P- C^T S^-1, S = C P- C^T + R (S is SPD: R is PD).
        let s = &self.c * &pm * self.c.transpose() + &self.r;
        let chol = nalgebra::Cholesky::new(s).ok_or_else(|| Error::UnstableSimulation {
            reason: "innovation covariance lost positive definiteness".into(),
            max_pole_radius: f64::NAN,
        })?;
        let pct = &pm * self.c.transpose();
        let k = chol.solve(&pct.transpose()).transpose();
        // eq 3.19
        let innov = DVector::from_column_slice(y) - &self.c * &xm;
        self.x = xm + &k * innov;
        let n = self.n_states();
        self.p = (DMatrix::identity(n, n) - &k * &self.c) * pm;
        if self.x.iter().any(|v| !v.is_finite()) {
            return Err(Error::UnstableSimulation {
                reason: "Kalman state diverged to non-finite values".into(),
                max_pole_radius: f64::NAN,
            });
        }
        Ok(&self.x)
    }

    /// Filters a record: rows of `y` (N x p) and `u` (N x m, or empty for m = 0); returns the
    /// updated states (N x n). Same code path as [`KalmanFilter::step`].
    pub fn filter(&mut self, y: &[Vec<f64>], u: Option<&[Vec<f64>]>) -> Result<Vec<Vec<f64>>> {
        if let Some(u) = u {
            if u.len() != y.len() {
                return Err(Error::shape("u samples", y.len(), u.len()));
            }
        } else if self.n_inputs() != 0 {
            return Err(Error::shape("u", format!("N x {}", self.n_inputs()), "none"));
        }
        let mut out = Vec::with_capacity(y.len());
        for (k, yk) in y.iter().enumerate() {
            let uk: &[f64] = match u {
                Some(u) => &u[k],
                None => &[],
            };
            let x = self.step(yk, uk).map_err(|e| match e {
                Error::NonFinite { channel, count, .. } => Error::NonFinite { channel, index: k, count },
                o => o,
            })?;
            out.push(x.iter().copied().collect());
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_filter_matches_hand_recursion() {
        let mut kf = KalmanFilter::new(
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::zeros(1, 0),
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::from_element(1, 1, 0.01),
            DMatrix::from_element(1, 1, 0.5),
            DVector::from_element(1, 0.0),
            DMatrix::from_element(1, 1, 1.0),
        )
        .unwrap();
        let ys = [1.0, 0.8, 1.3, 0.9];
        let (mut x, mut p) = (0.0f64, 1.0f64);
        for y in ys {
            let pm = p + 0.01;
            let k = pm / (pm + 0.5);
            x += k * (y - x);
            p = (1.0 - k) * pm;
            let got = kf.step(&[y], &[]).unwrap()[0];
            assert!((got - x).abs() < 1e-15);
        }
        assert!((kf.p[(0, 0)] - p).abs() < 1e-15);
    }
}
