//! Magnetometer hard- and soft-iron calibration (THESIS eq 3.6-3.14).
//!
//! Measurement model `H = A h + b + E` with `|h| = H_m` in a clean field (eq 3.6-3.11), so the raw
//! samples lie on the ellipsoid `(H - b)^T Q (H - b) = H_m^2`, `Q = A^-T A^-1` (eq 3.12-3.14).
//! The fit:
//! 1. whiten the cloud (mean and covariance), which maps the ellipsoid close to a sphere and
//!    makes the algebraic fit well conditioned;
//! 2. algebraic fit with the constraint `4J - I^2 = 1` (Li and Griffiths 2004), which can only
//!    return an ellipsoid: a 6x6 symmetric-definite generalised eigenproblem;
//! 3. Levenberg-Marquardt on the norm residual `r_i = |M (H_i - b)| - H_m` over the offset `b`
//!    and the symmetric correction `M` (9 unknowns);
//! 4. acceptance: coverage of the sphere of corrected directions, relative residual, axis ratio.
//!
//! Corrected samples: `h = M (H - b)` (the symmetric `M = H_m Q^(1/2)` is `A^-1` up to a rotation,
//! which the norm cannot see).

use std::cell::{Cell, RefCell};

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::lm::{levenberg_marquardt, sqrtm_spd3, sym_eigen3, LmOptions, Problem, Termination};
use super::mag_sums::{self, norm_normal, norm_rss, Whitening};
use crate::error::{check_finite, check_positive, Error, Result};

/// Options of [`magnetometer`].
#[derive(Debug, Clone, Copy)]
pub struct MagOptions {
    /// Local field norm `H_m` (1 for a normalised result).
    pub field_norm: f64,
    /// Minimum fraction of the 100 equal-area sphere cells that corrected directions must visit.
    pub min_coverage: f64,
    /// Largest accepted `residual_rms / field_norm`.
    pub max_rel_residual: f64,
    /// Largest accepted ratio of the longest to the shortest ellipsoid axis.
    pub max_axis_ratio: f64,
    /// Refine the algebraic fit by Levenberg-Marquardt on the norm residual.
    pub refine: bool,
    pub lm: LmOptions,
}

impl Default for MagOptions {
    fn default() -> Self {
        MagOptions {
            field_norm: 1.0,
            min_coverage: 0.3,
            max_rel_residual: 0.25,
            max_axis_ratio: 20.0,
            refine: true,
            lm: LmOptions::default(),
        }
    }
}

/// A fitted magnetometer calibration.
#[derive(Debug, Clone)]
pub struct MagCalibration {
    pub offset: [f64; 3],
    /// Row-major symmetric correction: `corrected = matrix (raw - offset)`.
    pub matrix: [[f64; 3]; 3],
    pub field_norm: f64,
    /// Fraction of the 100 equal-area cells visited by the corrected directions.
    pub coverage: f64,
    /// RMS of `|corrected_i| - field_norm`.
    pub residual_rms: f64,
    /// `std(|raw|) / mean(|raw|)` and `std(|corrected|) / mean(|corrected|)`.
    pub norm_spread_before: f64,
    pub norm_spread_after: f64,
    /// The algebraic (step 2) offset and matrix, before refinement.
    pub algebraic_offset: [f64; 3],
    pub algebraic_matrix: [[f64; 3]; 3],
    pub iterations: usize,
    pub termination: Option<Termination>,
    pub n_points: usize,
}

/// Fraction of 100 equal-area cells (10 bands uniform in z times 10 longitude sectors; equal
/// area by Archimedes' hat-box theorem) that hold at least one of the unit directions.
pub fn sphere_coverage(dirs: impl Iterator<Item = [f64; 3]>) -> f64 {
    let mut cells = 0u128;
    for d in dirs {
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if !(n > 0.0) || !n.is_finite() {
            continue;
        }
        cells |= 1u128 << mag_sums::cell(&d, n);
    }
    cells.count_ones() as f64 / 100.0
}

/// The norm residual problem of step 3 over the whitened points. After an accepted step (or at
/// the start) `rss` evaluates the normal equations in the same pass and keeps them for the
/// `normal` call that follows an accepted trial at the same parameters, so a typical iteration
/// reads the points once; after a rejected trial (growing damping) it falls back to the cheaper
/// sum of squares alone.
/// `(RSS, packed lower J^T J, J^T r)` of [`mag_sums::norm_normal`].
type NormalSums = (f64, [f64; 45], [f64; 9]);

struct NormProblem<'a> {
    ys: &'a Whitening<'a>,
    h: f64,
    cache: RefCell<Option<(Vec<f64>, NormalSums)>>,
    /// True between an `rss` call and the next `normal` call (the last trial is undecided).
    pending: Cell<bool>,
}

fn sym_from(m: &DVector<f64>) -> Matrix3<f64> {
    Matrix3::new(m[3], m[6], m[7], m[6], m[4], m[8], m[7], m[8], m[5])
}

/// Parameters `(c0, c1, c2, M00, M11, M22, M01, M02, M12)` as the centre and the row-major `M`.
fn split_params(x: &DVector<f64>) -> ([f64; 3], [[f64; 3]; 3]) {
    ([x[0], x[1], x[2]], [[x[3], x[6], x[7]], [x[6], x[4], x[8]], [x[7], x[8], x[5]]])
}

impl NormProblem<'_> {
    fn new<'b>(ys: &'b Whitening<'b>, h: f64) -> NormProblem<'b> {
        NormProblem { ys, h, cache: RefCell::new(None), pending: Cell::new(false) }
    }

    fn sums(&self, x: &DVector<f64>) -> NormalSums {
        if let Some((cx, v)) = self.cache.borrow().as_ref() {
            if cx.as_slice() == x.as_slice() {
                return *v;
            }
        }
        let (c, m) = split_params(x);
        let v = norm_normal(self.ys, &c, &m, self.h);
        *self.cache.borrow_mut() = Some((x.as_slice().to_vec(), v));
        v
    }
}

impl Problem for NormProblem<'_> {
    fn n_params(&self) -> usize {
        9
    }

    fn rss(&self, x: &DVector<f64>) -> f64 {
        // r_i = |M (y_i - c)| - H_m; RSS = sum r_i^2 (field units squared).
        if self.pending.replace(true) {
            let (c, m) = split_params(x);
            norm_rss(self.ys, &c, &m, self.h)
        } else {
            self.sums(x).0
        }
    }

    fn normal(&self, x: &DVector<f64>) -> (f64, DMatrix<f64>, DVector<f64>) {
        // Parameters: c (3), then M00, M11, M22, M01, M02, M12. r = |M (y - c)| - H_m.
        self.pending.set(false);
        let (rss, jtj, jtr) = self.sums(x);
        let tri = |i: usize, j: usize| i * (i + 1) / 2 + j;
        let a = DMatrix::from_fn(9, 9, |i, j| if j <= i { jtj[tri(i, j)] } else { jtj[tri(j, i)] });
        (rss, a, DVector::from_row_slice(&jtr))
    }
}

fn rows3(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]]
}

/// Algebraic ellipsoid fit in whitened coordinates `y` from the scatter `s = sum d(y) d(y)^T`
/// of the design vector `d` (see [`mag_sums::RawMoments::whitened_scatter`]): returns the centre `c` and the
/// shape `Qn` with `(y - c)^T Qn (y - c) = 1`.
fn algebraic_whitened(s: &[[f64; 10]; 10]) -> Result<(Vector3<f64>, Matrix3<f64>)> {
    // Quadric a y0^2 + b y1^2 + c y2^2 + 2f y1y2 + 2g y0y2 + 2h y0y1 + 2p y0 + 2q y1 + 2r y2 + d = 0.
    let full = DMatrix::from_fn(10, 10, |i, j| s[i][j]);
    let s11 = full.view((0, 0), (6, 6)).into_owned();
    let s12 = full.view((0, 6), (6, 4)).into_owned();
    let s22 = full.view((6, 6), (4, 4)).into_owned();
    let fail = |what: &str| Error::Calibration { reason: format!("algebraic ellipsoid fit: {what}") };
    let s22c = nalgebra::Cholesky::new(s22).ok_or_else(|| fail("the linear-term Gram matrix is singular"))?;
    let s22i_s21 = s22c.solve(&s12.transpose());
    let mut st = &s11 - &s12 * &s22i_s21;
    st = 0.5 * (&st + st.transpose());
    // Points exactly on a quadric make st singular; a relative ridge of 1e-12 keeps the
    // factorisation defined and moves the solution by rounding only (the LM step follows).
    let ridge = 1e-12 * st.trace().abs().max(f64::MIN_POSITIVE) / 6.0;
    for i in 0..6 {
        st[(i, i)] += ridge;
    }
    let l = nalgebra::Cholesky::new(st).ok_or_else(|| fail("the reduced scatter matrix is not positive definite"))?.l();
    // Constraint 4 J - I^2 = v1^T C1 v1 = 1 (k = 4).
    let mut c1 = DMatrix::zeros(6, 6);
    for i in 0..3 {
        for j in 0..3 {
            c1[(i, j)] = if i == j { -1.0 } else { 1.0 };
        }
        c1[(3 + i, 3 + i)] = -4.0;
    }
    // S~ v = lambda C1 v  <=>  L^-1 C1 L^-T w = (1/lambda) w with w = L^T v.
    let x = l.solve_lower_triangular(&c1).ok_or_else(|| fail("triangular solve"))?;
    let n = l.solve_lower_triangular(&x.transpose()).ok_or_else(|| fail("triangular solve"))?;
    let n = 0.5 * (&n + n.transpose());
    let eig = nalgebra::SymmetricEigen::try_new(n, 1e-15, 10_000).ok_or_else(|| fail("eigen-decomposition did not converge"))?;
    let (imax, mu) = eig.eigenvalues.iter().enumerate().fold((0, f64::NEG_INFINITY), |acc, (i, v)| if *v > acc.1 { (i, *v) } else { acc });
    if !(mu > 0.0) {
        return Err(fail("no positive generalised eigenvalue (not an ellipsoid)"));
    }
    let w = eig.eigenvectors.column(imax).into_owned();
    let v1 = l.transpose().solve_upper_triangular(&w).ok_or_else(|| fail("triangular solve"))?;
    let v2 = -(&s22i_s21 * &v1);
    let q = Matrix3::new(v1[0], v1[5], v1[4], v1[5], v1[1], v1[3], v1[4], v1[3], v1[2]);
    let lin = Vector3::new(v2[0], v2[1], v2[2]);
    let qi = q.try_inverse().ok_or_else(|| fail("singular quadric"))?;
    let c = -(qi * lin);
    let rho = c.dot(&(q * c)) - v2[3];
    let qn = q / rho;
    match sym_eigen3(&qn) {
        Some((ev, _)) if ev.iter().all(|x| *x > 0.0) => Ok((c, qn)),
        _ => Err(fail("the fitted quadric is not an ellipsoid")),
    }
}

/// Fits the hard/soft-iron model to raw samples `points` (rows `[mx, my, mz]`).
pub fn magnetometer(points: &[[f64; 3]], opts: &MagOptions) -> Result<MagCalibration> {
    check_positive("field_norm", opts.field_norm)?;
    if !(opts.min_coverage >= 0.0 && opts.min_coverage <= 1.0) {
        return Err(Error::invalid("min_coverage", opts.min_coverage, "must be in [0, 1]"));
    }
    check_positive("max_rel_residual", opts.max_rel_residual)?;
    if !(opts.max_axis_ratio >= 1.0) {
        return Err(Error::invalid("max_axis_ratio", opts.max_axis_ratio, "must be >= 1"));
    }
    let n = points.len();
    if n < 10 {
        return Err(Error::TooShort { needed: 10, got: n, reason: "an ellipsoid fit needs at least 10 points (9 unknowns)".into() });
    }
    let flat = points.as_flattened();
    // The one pass over the data for the algebraic fit: monomial sums up to degree 4 (mean,
    // covariance and the scatter of the whitened cloud follow from them), raw norm statistics
    // and the finiteness check.
    let raw = mag_sums::raw_moments(flat);
    if !raw.finite {
        check_finite("points", flat)?;
        return Err(Error::invalid(
            "points",
            format!("max |coordinate| {:e}", flat.iter().fold(0.0f64, |m, v| m.max(v.abs()))),
            "coordinates so large that their fourth powers overflow; rescale the samples (any consistent unit works)",
        ));
    }
    let mu = Vector3::from(raw.mean());
    let cov = Matrix3::from_fn(|i, j| raw.covariance()[i][j]);
    // Only needed to explain a refusal: computed on those paths alone.
    let pre_coverage = || sphere_coverage(points.iter().map(|x| [x[0] - mu[0], x[1] - mu[1], x[2] - mu[2]]));
    let (ev, evec) = sym_eigen3(&cov).ok_or_else(|| Error::Calibration { reason: "covariance eigen-decomposition failed".into() })?;
    let lmax = ev.iter().copied().fold(0.0, f64::max);
    let lmin = ev.iter().copied().fold(f64::INFINITY, f64::min);
    if !(lmax > 0.0) {
        return Err(Error::Degenerate { reason: "all points are identical (one cluster)".into(), coverage: pre_coverage() });
    }
    if !(lmin > 4e-4 * lmax) {
        return Err(Error::Degenerate {
            reason: format!(
                "the points are planar (spread ratio {:.2e} across the thinnest direction): rotations about one axis only; rotate the sensor through all orientations",
                (lmin.max(0.0) / lmax).sqrt()
            ),
            coverage: pre_coverage(),
        });
    }
    // Whitening y = W (x - mu), W = V diag(l^-1/2) V^T.
    let w = evec * Matrix3::from_diagonal(&ev.map(|l| 1.0 / l.sqrt())) * evec.transpose();
    let winv = evec * Matrix3::from_diagonal(&ev.map(f64::sqrt)) * evec.transpose();
    let w_rows = rows3(&w);
    let scatter = raw.whitened_scatter(&[mu[0], mu[1], mu[2]], &w_rows);
    let (cy, qy) = algebraic_whitened(&scatter)?;
    let hm = opts.field_norm;
    let my0 =
        sqrtm_spd3(&qy).ok_or_else(|| Error::Calibration { reason: "algebraic fit: shape matrix not positive definite".into() })? * hm;
    let to_x = |c: &Vector3<f64>, my: &Matrix3<f64>| -> Option<(Vector3<f64>, Matrix3<f64>)> {
        // corrected = My W (x - (mu + W^-1 c)); the symmetric polar factor keeps every norm.
        let a = my * w;
        let p = sqrtm_spd3(&(a.transpose() * a))?;
        Some((mu + winv * c, p))
    };
    let (b_alg, m_alg) = to_x(&cy, &my0).ok_or_else(|| Error::Calibration { reason: "algebraic fit: singular correction".into() })?;
    let (b, m, iterations, termination) = if opts.refine {
        // The refinement reads the raw points again and whitens them block by block.
        let ys = Whitening { flat, mu: [mu[0], mu[1], mu[2]], w: w_rows };
        let x0 = DVector::from_vec(vec![cy[0], cy[1], cy[2], my0[(0, 0)], my0[(1, 1)], my0[(2, 2)], my0[(0, 1)], my0[(0, 2)], my0[(1, 2)]]);
        // Stop once the Gauss-Newton model predicts a relative RSS gain below 1e-6 / (n - 9):
        // the remaining distance to the optimum is then under 1e-3 standard errors in every
        // parameter direction (RSS excess = (distance in standard errors)^2 RSS / (n - 9)),
        // far below any statistical meaning, and further passes only polish rounding.
        let lm = LmOptions { ftol: opts.lm.ftol.max(1e-6 / (n - 9) as f64), ..opts.lm };
        let rep = levenberg_marquardt(&NormProblem::new(&ys, hm), x0, &lm)?;
        let c = Vector3::new(rep.x[0], rep.x[1], rep.x[2]);
        let my = sym_from(&rep.x);
        let (b, m) = to_x(&c, &my).ok_or_else(|| Error::Calibration { reason: "refined correction matrix is singular".into() })?;
        (b, m, rep.iterations, Some(rep.termination))
    } else {
        (b_alg, m_alg, 0, None)
    };
    // Last pass: coverage and norm residual of the corrected points h_i = M (x_i - b).
    let post = mag_sums::corrected_sums(flat, &[b[0], b[1], b[2]], &rows3(&m), hm);
    let coverage = post.coverage();
    let nf = n as f64;
    // RMS of |h_i| - H_m; the mean and spread of |h_i| from the same shifted sums.
    let residual_rms = (post.d2 / nf).sqrt();
    if !residual_rms.is_finite() {
        return Err(Error::Calibration { reason: "non-finite residuals after the fit".into() });
    }
    if coverage < opts.min_coverage {
        return Err(Error::Degenerate {
            reason: format!(
                "the samples cover {:.0} % of the sphere of directions (minimum {:.0} %): one cluster or a partial rotation; rotate the sensor through all orientations",
                100.0 * coverage,
                100.0 * opts.min_coverage
            ),
            coverage,
        });
    }
    if residual_rms > opts.max_rel_residual * hm {
        return Err(Error::Calibration {
            reason: format!(
                "the points do not lie on an ellipsoid: relative norm residual {:.3} > {:.3} (coverage {:.3})",
                residual_rms / hm,
                opts.max_rel_residual,
                coverage
            ),
        });
    }
    let (mev, _) = sym_eigen3(&m).ok_or_else(|| Error::Calibration { reason: "eigen-decomposition of the correction failed".into() })?;
    let ratio = mev.iter().copied().fold(0.0, f64::max) / mev.iter().copied().fold(f64::INFINITY, f64::min);
    if !(ratio <= opts.max_axis_ratio) {
        return Err(Error::Degenerate {
            reason: format!("fitted ellipsoid axis ratio {ratio:.1} exceeds {}", opts.max_axis_ratio),
            coverage,
        });
    }
    let (rm, rs) = raw.norm_mean_std();
    // mean |h| = H_m + d1 / n, var |h| = d2 / n - (d1 / n)^2 (shifted by H_m).
    let dm = post.d1 / nf;
    let cm = hm + dm;
    let cs = (post.d2 / nf - dm * dm).max(0.0).sqrt();
    Ok(MagCalibration {
        offset: [b[0], b[1], b[2]],
        matrix: rows3(&(0.5 * (m + m.transpose()))),
        field_norm: hm,
        coverage,
        residual_rms,
        norm_spread_before: if rm > 0.0 { rs / rm } else { f64::INFINITY },
        norm_spread_after: cs / cm,
        algebraic_offset: [b_alg[0], b_alg[1], b_alg[2]],
        algebraic_matrix: rows3(&m_alg),
        iterations,
        termination,
        n_points: n,
    })
}

impl MagCalibration {
    /// Corrected samples `matrix (raw - offset)`.
    pub fn apply(&self, raw: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let m = &self.matrix;
        let b = &self.offset;
        raw.iter()
            .map(|v| {
                let u = [v[0] - b[0], v[1] - b[1], v[2] - b[2]];
                [
                    m[0][0] * u[0] + m[0][1] * u[1] + m[0][2] * u[2],
                    m[1][0] * u[0] + m[1][1] * u[1] + m[1][2] * u[2],
                    m[2][0] * u[0] + m[2][1] * u[1] + m[2][2] * u[2],
                ]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Raw samples `A u + b` for random unit `u` times `hm` (A = inverse of the correction).
    fn cloud(n: usize, a: Matrix3<f64>, b: Vector3<f64>, hm: f64, noise: f64, seed: u64) -> Vec<[f64; 3]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let nr = Normal::new(0.0, 1.0).unwrap();
        (0..n)
            .map(|_| {
                let u = Vector3::new(nr.sample(&mut rng), nr.sample(&mut rng), nr.sample(&mut rng)).normalize() * hm;
                let h = a * u + b + Vector3::new(nr.sample(&mut rng), nr.sample(&mut rng), nr.sample(&mut rng)) * noise;
                [h[0], h[1], h[2]]
            })
            .collect()
    }

    #[test]
    fn recovers_symmetric_correction_and_offset() {
        // A symmetric positive definite so that A^-1 is the symmetric correction itself.
        let a = Matrix3::new(1.3, 0.1, -0.05, 0.1, 0.8, 0.07, -0.05, 0.07, 1.9) * 500.0;
        let b = Vector3::new(6200.0, 240.0, 3500.0);
        let pts = cloud(2000, a, b, 1.0, 0.0, 5);
        let cal = magnetometer(&pts, &MagOptions::default()).unwrap();
        let minv = a.try_inverse().unwrap();
        for i in 0..3 {
            assert!((cal.offset[i] - b[i]).abs() < 1e-6, "{:?}", cal.offset);
            for j in 0..3 {
                assert!((cal.matrix[i][j] - minv[(i, j)]).abs() < 1e-10 * minv.norm(), "{:?}", cal.matrix);
            }
        }
        assert!(cal.residual_rms < 1e-9);
        assert!(cal.coverage > 0.95);
    }

    #[test]
    fn planar_and_cluster_clouds_are_refused() {
        let planar: Vec<[f64; 3]> = (0..500)
            .map(|k| {
                let t = k as f64 * 0.05;
                [100.0 + 30.0 * t.cos(), -20.0 + 30.0 * t.sin(), 5.0]
            })
            .collect();
        assert!(matches!(magnetometer(&planar, &MagOptions::default()), Err(Error::Degenerate { .. })));
        // A 15 degree cap around +x.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let nr = Normal::new(0.0, 0.13).unwrap();
        let cap: Vec<[f64; 3]> = (0..500)
            .map(|_| {
                let v = Vector3::new(1.0, nr.sample(&mut rng), nr.sample(&mut rng)).normalize();
                [v[0], v[1], v[2]]
            })
            .collect();
        let e = magnetometer(&cap, &MagOptions::default()).unwrap_err();
        assert!(matches!(e, Error::Degenerate { .. } | Error::Calibration { .. }), "{e:?}");
    }

    #[test]
    fn overflowing_coordinates_are_refused_not_fitted() {
        let a = Matrix3::identity() * 1e80;
        let pts = cloud(200, a, Vector3::new(3e80, 0.0, 0.0), 1.0, 0.0, 2);
        let e = magnetometer(&pts, &MagOptions::default()).unwrap_err();
        assert!(matches!(e, Error::InvalidParameter { ref name, .. } if name == "points"), "{e:?}");
        // The same cloud in a sane unit fits.
        let scaled: Vec<[f64; 3]> = pts.iter().map(|p| [p[0] * 1e-80, p[1] * 1e-80, p[2] * 1e-80]).collect();
        assert!(magnetometer(&scaled, &MagOptions::default()).is_ok());
    }
}
