//! Guarded dense linear algebra for small systems.
//!
//! nalgebra has documented panicking paths (SVD sorting on NaN, `ColPivQR::solve` on tall
//! systems, unbounded iteration counts). Public code in quadcore calls only the routines here,
//! which check finiteness first, bound every iteration and return `Option`/`Result`.
//!
//! Owns: the only calls into nalgebra's factorisations and eigen-solvers, wrapped. Leaves to
//! others: the estimators built on them ([`crate::ident`], [`crate::calib`], [`crate::greybox`]).

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};

/// Dot product with four independent accumulators so the loop vectorises; the summation order
/// differs from a naive loop by rounding only.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 8];
    let chunks = n / 8;
    for c in 0..chunks {
        let i = c * 8;
        let xa = &a[i..i + 8];
        let xb = &b[i..i + 8];
        for k in 0..8 {
            acc[k] += xa[k] * xb[k];
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for i in chunks * 8..n {
        s += a[i] * b[i];
    }
    s
}

/// Singular values of a small dense matrix by one-sided Jacobi rotations (Hestenes), sorted
/// in decreasing order. Returns `None` for non-finite input or if 80 sweeps do not converge.
/// Accurate to a few ulps relative to the largest singular value, which is what rank and
/// condition decisions need.
pub fn singular_values(m: &DMatrix<f64>) -> Option<Vec<f64>> {
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    // Work on the orientation with more rows than columns.
    let mut a = if m.nrows() >= m.ncols() { m.clone() } else { m.transpose() };
    let (rows, cols) = a.shape();
    if cols == 0 {
        return Some(vec![]);
    }
    let eps = f64::EPSILON;
    for _sweep in 0..80 {
        let mut rotated = false;
        for p in 0..cols.saturating_sub(1) {
            for q in (p + 1)..cols {
                // Columns are contiguous (column-major storage): p < q splits them apart.
                let (left, right) = a.as_mut_slice().split_at_mut(q * rows);
                let (colp, colq) = (&mut left[p * rows..(p + 1) * rows], &mut right[..rows]);
                let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
                for (x, y) in colp.iter().zip(colq.iter()) {
                    alpha += x * x;
                    beta += y * y;
                    gamma += x * y;
                }
                if gamma == 0.0 || gamma.abs() <= eps * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                // Rotation angle that orthogonalises columns p and q.
                let zeta = (beta - alpha) / (2.0 * gamma);
                let sign = if zeta >= 0.0 { 1.0 } else { -1.0 };
                let t = sign / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                for (xp, yq) in colp.iter_mut().zip(colq.iter_mut()) {
                    let (x, y) = (*xp, *yq);
                    *xp = c * x - s * y;
                    *yq = s * x + c * y;
                }
            }
        }
        if !rotated {
            let mut sv: Vec<f64> = (0..cols).map(|j| a.column(j).norm()).collect();
            sv.sort_by(|x, y| y.total_cmp(x));
            return Some(sv);
        }
    }
    None
}

/// How a least-squares problem was solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// Normal equations from the (lag-structured) Gram matrix, Cholesky, one step of
    /// iterative refinement with directly computed residuals.
    Cholesky,
    /// Householder QR of the materialised, column-scaled regressor.
    Qr,
    /// LU with partial pivoting of the square instrumental-variable system.
    Lu,
}

impl Solver {
    pub fn as_str(&self) -> &'static str {
        match self {
            Solver::Cholesky => "cholesky",
            Solver::Qr => "qr",
            Solver::Lu => "lu",
        }
    }
}

/// Condition number of the column-scaled regressor above which the Gram path hands over to QR.
/// The Gram matrix squares it; at 1e5 the normal equations with one refinement step still
/// deliver about 1e-11 relative accuracy, beyond it QR is used.
pub const GRAM_COND_LIMIT: f64 = 1e5;

/// Relative singular-value threshold for numerical rank, `eps * max(m, n)` as in LAPACK.
pub fn default_rcond(rows: usize, cols: usize) -> f64 {
    f64::EPSILON * rows.max(cols) as f64
}

/// Factorised symmetric positive definite system from a Gram matrix.
#[derive(Debug, Clone)]
pub struct GramFactor {
    /// Column scale: `G_scaled = D G D`, `D = diag(scale)`.
    pub scale: DVector<f64>,
    chol: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    /// Condition number of the column-scaled regressor (square root of that of the Gram).
    pub cond: f64,
}

impl GramFactor {
    /// Factorises `g` (p x p, symmetric). `rows` is the number of regressor rows (for the
    /// rank threshold). Errors with the numerical rank when the scaled Gram is singular.
    pub fn new(g: &DMatrix<f64>, rows: usize) -> Result<GramFactor> {
        let p = g.nrows();
        if g.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite { channel: "Gram matrix".into(), index: 0, count: 1 });
        }
        let mut scale = DVector::zeros(p);
        for i in 0..p {
            let d = g[(i, i)];
            if !(d > 0.0) {
                // A column of zeros: rank at most p - 1.
                return Err(Error::RankDeficient { rank: p.saturating_sub(1), cols: p, rcond: default_rcond(rows, p) });
            }
            scale[i] = 1.0 / d.sqrt();
        }
        let gs = DMatrix::from_fn(p, p, |i, j| g[(i, j)] * scale[i] * scale[j]);
        let rcond = default_rcond(rows, p);
        let chol = nalgebra::Cholesky::new(gs.clone());
        let l = match &chol {
            Some(c) => c.l(),
            None => {
                let rank = gram_rank(&gs, rcond);
                return Err(Error::RankDeficient { rank, cols: p, rcond });
            }
        };
        // Singular values of L are the singular values of the scaled regressor.
        let sv = singular_values(&l).ok_or_else(|| Error::NoConvergence {
            what: "singular values of the Cholesky factor".into(),
            reason: "80 Jacobi sweeps".into(),
        })?;
        let smax = sv.first().copied().unwrap_or(0.0);
        let smin = sv.last().copied().unwrap_or(0.0);
        // The Gram path resolves singular values only down to sqrt(eps) * smax.
        let gram_rcond = rcond.sqrt().max(rcond);
        if !(smin > gram_rcond * smax) {
            let rank = sv.iter().filter(|s| **s > gram_rcond * smax).count();
            return Err(Error::RankDeficient { rank, cols: p, rcond: gram_rcond });
        }
        Ok(GramFactor { scale, chol: chol.expect("checked above"), cond: smax / smin })
    }

    /// Factorises `g` by Cholesky only, without the singular-value condition estimate: the
    /// cheap path for sweeps that solve hundreds of small systems. Singularity is judged from
    /// the pivots, `min L_ii^2 > sqrt(eps) * max(m, n) * eps^(1/2)` on the unit-diagonal scaled
    /// Gram; `cond` is set to the pivot ratio `max L_ii / min L_ii`, a lower bound.
    pub fn new_cholesky_only(g: &DMatrix<f64>, rows: usize) -> Result<GramFactor> {
        let p = g.nrows();
        let mut scale = DVector::zeros(p);
        for i in 0..p {
            let d = g[(i, i)];
            if !(d > 0.0 && d.is_finite()) {
                return Err(Error::RankDeficient { rank: p.saturating_sub(1), cols: p, rcond: default_rcond(rows, p) });
            }
            scale[i] = 1.0 / d.sqrt();
        }
        let gs = DMatrix::from_fn(p, p, |i, j| g[(i, j)] * scale[i] * scale[j]);
        let rcond = default_rcond(rows, p).sqrt();
        let chol = nalgebra::Cholesky::new(gs).ok_or(Error::RankDeficient { rank: p.saturating_sub(1), cols: p, rcond })?;
        let l = chol.l_dirty();
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for i in 0..p {
            let v = l[(i, i)].abs();
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !(lo * lo > rcond) {
            return Err(Error::RankDeficient { rank: p.saturating_sub(1), cols: p, rcond });
        }
        Ok(GramFactor { scale, chol, cond: hi / lo })
    }

    /// Solves `G x = b`.
    pub fn solve(&self, b: &DVector<f64>) -> DVector<f64> {
        let bs = b.component_mul(&self.scale);
        let xs = self.chol.solve(&bs);
        xs.component_mul(&self.scale)
    }

    /// `G^-1`, the unscaled parameter covariance factor.
    pub fn inverse(&self) -> DMatrix<f64> {
        let inv = self.chol.inverse();
        let p = inv.nrows();
        DMatrix::from_fn(p, p, |i, j| inv[(i, j)] * self.scale[i] * self.scale[j])
    }
}

fn gram_rank(gs: &DMatrix<f64>, rcond: f64) -> usize {
    // Eigenvalues of the scaled Gram via singular values (it is symmetric PSD up to rounding).
    match singular_values(gs) {
        Some(sv) => {
            let smax = sv.first().copied().unwrap_or(0.0);
            // Eigenvalues of the Gram are squared singular values of the regressor, so the
            // regressor threshold rcond becomes rcond^2 here; the Gram cannot resolve below eps.
            let thr = rcond.max(f64::EPSILON) * smax;
            sv.iter().filter(|s| **s > thr).count()
        }
        None => 0,
    }
}

/// Least squares `min |y - X theta|` by Householder QR with column scaling and rank detection
/// from the singular values of R. Returns `theta`, `(X^T X)^-1` and the condition number of the
/// column-scaled `X`.
pub fn qr_lstsq(x: &DMatrix<f64>, y: &DVector<f64>) -> Result<(DVector<f64>, DMatrix<f64>, f64)> {
    let (m, p) = x.shape();
    if m < p {
        return Err(Error::TooShort { needed: p, got: m, reason: "least squares needs at least as many rows as unknowns".into() });
    }
    if x.iter().chain(y.iter()).any(|v| !v.is_finite()) {
        return Err(Error::NonFinite { channel: "regressor".into(), index: 0, count: 1 });
    }
    let mut scale = DVector::zeros(p);
    for j in 0..p {
        let n = x.column(j).norm();
        if !(n > 0.0) {
            return Err(Error::RankDeficient { rank: p - 1, cols: p, rcond: default_rcond(m, p) });
        }
        scale[j] = 1.0 / n;
    }
    let mut xs = x.clone();
    for j in 0..p {
        let s = scale[j];
        xs.column_mut(j).scale_mut(s);
    }
    let qr = nalgebra::QR::new(xs);
    let r_full = qr.r();
    let r = r_full.rows(0, p).into_owned();
    let sv = singular_values(&r)
        .ok_or_else(|| Error::NoConvergence { what: "singular values of R".into(), reason: "80 Jacobi sweeps".into() })?;
    let smax = sv.first().copied().unwrap_or(0.0);
    let smin = sv.last().copied().unwrap_or(0.0);
    let rcond = default_rcond(m, p);
    if !(smin > rcond * smax) {
        let rank = sv.iter().filter(|s| **s > rcond * smax).count();
        return Err(Error::RankDeficient { rank, cols: p, rcond });
    }
    let mut qty = y.clone();
    qr.q_tr_mul(&mut qty);
    let qty = qty.rows(0, p).into_owned();
    let theta_s = r.solve_upper_triangular(&qty).ok_or(Error::RankDeficient { rank: p - 1, cols: p, rcond })?;
    let theta = theta_s.component_mul(&scale);
    // (X^T X)^-1 = D R^-1 R^-T D.
    let rinv = r.solve_upper_triangular(&DMatrix::identity(p, p)).ok_or(Error::RankDeficient { rank: p - 1, cols: p, rcond })?;
    let ginv_s = &rinv * rinv.transpose();
    let ginv = DMatrix::from_fn(p, p, |i, j| ginv_s[(i, j)] * scale[i] * scale[j]);
    Ok((theta, ginv, smax / smin))
}

/// Solves the square system `M x = b` by LU with partial pivoting after column and row
/// scaling; errors with the numerical rank when `M` is singular. Returns `x` and `M^-1`.
pub fn solve_square(m: &DMatrix<f64>, b: &DVector<f64>) -> Result<(DVector<f64>, DMatrix<f64>, f64)> {
    let p = m.nrows();
    if m.ncols() != p || b.len() != p {
        return Err(Error::shape("square system", format!("{p} x {p}"), format!("{} x {}", m.nrows(), m.ncols())));
    }
    if m.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return Err(Error::NonFinite { channel: "system matrix".into(), index: 0, count: 1 });
    }
    let mut cs = DVector::zeros(p);
    let mut rs = DVector::zeros(p);
    for j in 0..p {
        let n = m.column(j).norm();
        cs[j] = if n > 0.0 { 1.0 / n } else { 1.0 };
    }
    for i in 0..p {
        let n = m.row(i).norm();
        rs[i] = if n > 0.0 { 1.0 / n } else { 1.0 };
    }
    let ms = DMatrix::from_fn(p, p, |i, j| m[(i, j)] * rs[i] * cs[j]);
    let sv =
        singular_values(&ms).ok_or_else(|| Error::NoConvergence { what: "singular values".into(), reason: "80 Jacobi sweeps".into() })?;
    let smax = sv.first().copied().unwrap_or(0.0);
    let smin = sv.last().copied().unwrap_or(0.0);
    let rcond = default_rcond(p, p) * 1e3;
    if !(smin > rcond * smax) {
        let rank = sv.iter().filter(|s| **s > rcond * smax).count();
        return Err(Error::RankDeficient { rank, cols: p, rcond });
    }
    let lu = nalgebra::LU::new(ms);
    let bs = b.component_mul(&rs);
    let xs = lu.solve(&bs).ok_or(Error::RankDeficient { rank: p - 1, cols: p, rcond })?;
    let inv_s = lu.try_inverse().ok_or(Error::RankDeficient { rank: p - 1, cols: p, rcond })?;
    // M = R^-1 Ms C^-1  =>  M^-1 = C Ms^-1 R.
    let inv = DMatrix::from_fn(p, p, |i, j| cs[i] * inv_s[(i, j)] * rs[j]);
    Ok((xs.component_mul(&cs), inv, smax / smin))
}

/// Roots of the monic polynomial `1 + c1 z^-1 + ... + cn z^-n`, i.e. of `z^n + c1 z^(n-1) + ... + cn`,
/// as the eigenvalues of its companion matrix. Returns `(re, im)` pairs; `None` if the bounded
/// Schur iteration fails.
pub fn poly_roots(c: &[f64]) -> Option<Vec<(f64, f64)>> {
    let n = c.len();
    if n == 0 {
        return Some(vec![]);
    }
    if c.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut comp = DMatrix::zeros(n, n);
    for j in 0..n {
        comp[(0, j)] = -c[j];
    }
    for i in 1..n {
        comp[(i, i - 1)] = 1.0;
    }
    let schur = nalgebra::Schur::try_new(comp, f64::EPSILON, 10_000)?;
    let ev = schur.complex_eigenvalues();
    Some(ev.iter().map(|z| (z.re, z.im)).collect())
}

/// Largest root modulus of `1 + c1 z^-1 + ... + cn z^-n` (0 for an empty polynomial).
pub fn max_root_radius(c: &[f64]) -> f64 {
    match poly_roots(c) {
        Some(r) => r.iter().map(|(re, im)| re.hypot(*im)).fold(0.0, f64::max),
        None => f64::NAN,
    }
}

/// Row-major copy `(rows, cols, data)` of a matrix, for callers that do not use nalgebra.
pub fn row_major(m: &DMatrix<f64>) -> (usize, usize, Vec<f64>) {
    let (r, c) = m.shape();
    let mut d = Vec::with_capacity(r * c);
    for i in 0..r {
        for j in 0..c {
            d.push(m[(i, j)]);
        }
    }
    (r, c, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn dot_matches_naive_sum() {
        let a: Vec<f64> = (0..1003).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..1003).map(|i| (i as f64 * 0.11).cos()).collect();
        let naive: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert_relative_eq!(dot(&a, &b), naive, max_relative = 1e-13);
    }

    #[test]
    fn jacobi_singular_values_of_known_matrix() {
        // diag(3, 2, 1) rotated on both sides keeps its singular values.
        let c = (0.3f64).cos();
        let s = (0.3f64).sin();
        let r = DMatrix::from_row_slice(3, 3, &[c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0]);
        let d = DMatrix::from_diagonal(&DVector::from_vec(vec![3.0, 2.0, 1.0]));
        let m = &r * d * r.transpose();
        let sv = singular_values(&m).unwrap();
        assert_relative_eq!(sv[0], 3.0, epsilon = 1e-13);
        assert_relative_eq!(sv[1], 2.0, epsilon = 1e-13);
        assert_relative_eq!(sv[2], 1.0, epsilon = 1e-13);
        assert!(singular_values(&DMatrix::from_element(2, 2, f64::NAN)).is_none());
    }

    #[test]
    fn qr_and_gram_agree_on_a_small_problem() {
        let x = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0]);
        let y = DVector::from_vec(vec![1.0, 3.0, 4.9, 7.2]);
        let (t, _, _) = qr_lstsq(&x, &y).unwrap();
        let g = x.transpose() * &x;
        let f = GramFactor::new(&g, 4).unwrap();
        let t2 = f.solve(&(x.transpose() * &y));
        // Hand solution of the 2x2 normal equations: [[4, 6], [6, 14]] t = [16.1, 34.4].
        let det = 4.0 * 14.0 - 36.0;
        let t0 = (14.0 * 16.1 - 6.0 * 34.4) / det;
        let t1 = (4.0 * 34.4 - 6.0 * 16.1) / det;
        assert_relative_eq!(t[0], t0, epsilon = 1e-12);
        assert_relative_eq!(t[1], t1, epsilon = 1e-12);
        assert_relative_eq!(t2[0], t0, epsilon = 1e-12);
        assert_relative_eq!(t2[1], t1, epsilon = 1e-12);
    }

    #[test]
    fn rank_deficiency_is_reported_with_rank() {
        let x = DMatrix::from_row_slice(4, 3, &[1.0, 2.0, 1.0, 2.0, 4.0, 1.0, 3.0, 6.0, 0.0, 4.0, 8.0, 2.0]);
        let y = DVector::from_vec(vec![1.0, 2.0, 3.0, 4.0]);
        match qr_lstsq(&x, &y) {
            Err(Error::RankDeficient { rank, cols, .. }) => {
                assert_eq!(rank, 2);
                assert_eq!(cols, 3);
            }
            other => panic!("expected rank deficiency, got {other:?}"),
        }
        let g = x.transpose() * &x;
        assert!(matches!(GramFactor::new(&g, 4), Err(Error::RankDeficient { .. })));
    }

    #[test]
    fn roots_of_a_quadratic() {
        // z^2 - 1.5 z + 0.56 = (z - 0.8)(z - 0.7)
        let mut r = poly_roots(&[-1.5, 0.56]).unwrap();
        r.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert_relative_eq!(r[0].0, 0.7, epsilon = 1e-12);
        assert_relative_eq!(r[1].0, 0.8, epsilon = 1e-12);
        assert_relative_eq!(max_root_radius(&[0.0, 0.25]), 0.5, epsilon = 1e-12);
    }
}
