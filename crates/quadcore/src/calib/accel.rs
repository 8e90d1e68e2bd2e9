//! Accelerometer error model from static orientations (THESIS eq 3.1, 3.3-3.5).
//!
//! Model: `a_f = T S (a_n - b)` with offsets `b` (raw units), scale factors `S = diag(s)`
//! (output units per raw unit) and the lower-triangular non-orthogonality
//! `T = [[1,0,0],[Txy,1,0],[Txz,Tyz,1]]`. Only the norm of `a_f` is known in a static pose, so
//! the fit minimises `sum_i (|a_f,i| - g)^2` over the orientation means (eq 3.3-3.5) with
//! Levenberg-Marquardt. The 6-parameter model fixes `T = I`.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::lm::{levenberg_marquardt, LmOptions, Problem, Termination};
use crate::error::{Error, Result};
use crate::linalg::{qr_lstsq, GramFactor};

/// Which error model to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AccelModel {
    /// Offsets, scales and the three non-orthogonality terms (9 unknowns).
    Nine,
    /// Offsets and scales (6 unknowns).
    Six,
}

impl AccelModel {
    pub fn n_params(&self) -> usize {
        match self {
            AccelModel::Nine => 9,
            AccelModel::Six => 6,
        }
    }
}

/// Names of the parameters in the order of [`AccelCalibration::params`].
pub const ACCEL_PARAM_NAMES: [&str; 9] = ["bx", "by", "bz", "sx", "sy", "sz", "txy", "txz", "tyz"];

/// Options of [`accelerometer`].
#[derive(Debug, Clone, Copy)]
pub struct AccelOptions {
    pub model: AccelModel,
    /// Reference norm (1 for g units, 9.80665 for m/s^2, ...).
    pub g: f64,
    /// A raw component with `|a| >= saturation` marks the orientation as saturated.
    pub saturation: Option<f64>,
    pub lm: LmOptions,
}

impl Default for AccelOptions {
    fn default() -> Self {
        AccelOptions { model: AccelModel::Nine, g: 1.0, saturation: None, lm: LmOptions::default() }
    }
}

/// A fitted accelerometer model.
#[derive(Debug, Clone)]
pub struct AccelCalibration {
    pub model: AccelModel,
    pub g: f64,
    pub offset: [f64; 3],
    pub scale: [f64; 3],
    /// Row-major `T` (ones on the diagonal, zeros above).
    pub misalignment: [[f64; 3]; 3],
    /// Fitted parameters in the order of [`ACCEL_PARAM_NAMES`] (first 6 for the 6 model).
    pub params: Vec<f64>,
    /// Standard deviations `sqrt(diag(sigma^2 (J^T J)^-1))`, `sigma^2 = RSS / (m - p)`;
    /// `None` when `m == p` (no degrees of freedom).
    pub std: Option<Vec<f64>>,
    /// RMSE of `|a_n,i| - g` (eq 3.5) before and of `|a_f,i| - g` after calibration.
    pub rmse_before: f64,
    pub rmse_after: f64,
    /// `|a_f,i| - g` per orientation.
    pub residuals: Vec<f64>,
    pub iterations: usize,
    pub termination: Termination,
}

fn unpack(model: AccelModel, x: &DVector<f64>) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let b = [x[0], x[1], x[2]];
    let s = [x[3], x[4], x[5]];
    let t = if model == AccelModel::Nine { [x[6], x[7], x[8]] } else { [0.0; 3] };
    (b, s, t)
}

/// `a_f = T S (a - b)` (eq 3.1).
#[inline]
pub fn apply_model(b: &[f64; 3], s: &[f64; 3], t: &[f64; 3], a: &[f64; 3]) -> [f64; 3] {
    let v0 = s[0] * (a[0] - b[0]);
    let v1 = s[1] * (a[1] - b[1]);
    let v2 = s[2] * (a[2] - b[2]);
    [v0, t[0] * v0 + v1, t[1] * v0 + t[2] * v1 + v2]
}

struct AccelProblem<'a> {
    means: &'a [[f64; 3]],
    g: f64,
    model: AccelModel,
}

impl Problem for AccelProblem<'_> {
    fn n_params(&self) -> usize {
        self.model.n_params()
    }

    fn rss(&self, x: &DVector<f64>) -> f64 {
        let (b, s, t) = unpack(self.model, x);
        self.means
            .iter()
            .map(|a| {
                let w = apply_model(&b, &s, &t, a);
                let r = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt() - self.g;
                r * r
            })
            .sum()
    }

    fn normal(&self, x: &DVector<f64>) -> (f64, DMatrix<f64>, DVector<f64>) {
        let p = self.n_params();
        let (b, s, t) = unpack(self.model, x);
        let mut jtj = DMatrix::zeros(p, p);
        let mut jtr = DVector::zeros(p);
        let mut rss = 0.0;
        let mut row = [0.0f64; 9];
        for a in self.means {
            let u = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
            let v = [s[0] * u[0], s[1] * u[1], s[2] * u[2]];
            let w = [v[0], t[0] * v[0] + v[1], t[1] * v[0] + t[2] * v[1] + v[2]];
            let n = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt().max(f64::MIN_POSITIVE);
            let r = n - self.g;
            // dr/dw = w / |w|; e^T T gives the sensitivity to v.
            let e = [w[0] / n, w[1] / n, w[2] / n];
            let et = [e[0] + t[0] * e[1] + t[1] * e[2], e[1] + t[2] * e[2], e[2]];
            for j in 0..3 {
                row[j] = -et[j] * s[j]; // dr/db_j
                row[3 + j] = et[j] * u[j]; // dr/ds_j
            }
            if self.model == AccelModel::Nine {
                row[6] = e[1] * v[0]; // dr/dTxy
                row[7] = e[2] * v[0]; // dr/dTxz
                row[8] = e[2] * v[1]; // dr/dTyz
            }
            rss += r * r;
            for i in 0..p {
                jtr[i] += row[i] * r;
                for j in 0..=i {
                    jtj[(i, j)] += row[i] * row[j];
                }
            }
        }
        for i in 0..p {
            for j in 0..i {
                jtj[(j, i)] = jtj[(i, j)];
            }
        }
        (rss, jtj, jtr)
    }
}

/// Initial offsets and scales from the axis-aligned quadric `sum_j c_j a_j^2 + d_j a_j = 1`
/// (linear least squares): `b_j = -d_j / (2 c_j)`, `s_j = g sqrt(c_j / rho)`,
/// `rho = 1 + sum_j c_j b_j^2`. Falls back to `b = 0`, `s = g / mean|a|`.
fn initial_guess(means: &[[f64; 3]], g: f64) -> ([f64; 3], [f64; 3]) {
    let mean_norm = means.iter().map(|a| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()).sum::<f64>() / means.len() as f64;
    let fallback = ([0.0; 3], [g / mean_norm; 3]);
    if means.len() < 6 {
        return fallback;
    }
    let x = DMatrix::from_fn(means.len(), 6, |i, j| if j < 3 { means[i][j] * means[i][j] } else { means[i][j - 3] });
    let y = DVector::from_element(means.len(), 1.0);
    let Ok((c, _, _)) = qr_lstsq(&x, &y) else { return fallback };
    if !(c[0] > 0.0 && c[1] > 0.0 && c[2] > 0.0) {
        return fallback;
    }
    let b = [-c[3] / (2.0 * c[0]), -c[4] / (2.0 * c[1]), -c[5] / (2.0 * c[2])];
    let rho = 1.0 + c[0] * b[0] * b[0] + c[1] * b[1] * b[1] + c[2] * b[2] * b[2];
    if !(rho > 0.0) {
        return fallback;
    }
    let s = [g * (c[0] / rho).sqrt(), g * (c[1] / rho).sqrt(), g * (c[2] / rho).sqrt()];
    if b.iter().chain(s.iter()).all(|v| v.is_finite()) {
        (b, s)
    } else {
        fallback
    }
}

/// Smallest eigenvalue of the mean outer product of the unit directions, times 3
/// (1 for directions spread evenly in 3-D, 0 when they all lie in one plane).
pub fn direction_spread(dirs: &[[f64; 3]]) -> f64 {
    let mut m = Matrix3::zeros();
    let mut n = 0usize;
    for d in dirs {
        let v = Vector3::new(d[0], d[1], d[2]);
        let l = v.norm();
        if l > 0.0 && l.is_finite() {
            let u = v / l;
            m += u * u.transpose();
            n += 1;
        }
    }
    if n == 0 {
        return 0.0;
    }
    m /= n as f64;
    match super::lm::sym_eigen3(&m) {
        Some((l, _)) => 3.0 * l.iter().copied().fold(f64::INFINITY, f64::min).max(0.0),
        None => 0.0,
    }
}

/// Fits the accelerometer model to orientation means (rows `[ax, ay, az]`, raw units).
pub fn accelerometer(means: &[[f64; 3]], opts: &AccelOptions) -> Result<AccelCalibration> {
    let p = opts.model.n_params();
    crate::error::check_positive("g", opts.g)?;
    if let Some(s) = opts.saturation {
        crate::error::check_positive("saturation", s)?;
    }
    let m = means.len();
    if m < p {
        return Err(Error::TooShort {
            needed: p,
            got: m,
            reason: format!("the {p}-parameter accelerometer model needs one static orientation per unknown (21+ recommended)"),
        });
    }
    let flat: Vec<f64> = means.iter().flat_map(|a| a.iter().copied()).collect();
    crate::error::check_finite("orientation means", &flat)?;
    let norms: Vec<f64> = means.iter().map(|a| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()).collect();
    let max_norm = norms.iter().copied().fold(0.0, f64::max);
    for (i, n) in norms.iter().enumerate() {
        if !(*n > 1e-9 * max_norm) || *n == 0.0 {
            return Err(Error::Calibration { reason: format!("orientation {i} has zero norm (sensor not powered or not connected?)") });
        }
    }
    if let Some(sat) = opts.saturation {
        for (i, a) in means.iter().enumerate() {
            if let Some(j) = (0..3).find(|&j| a[j].abs() >= sat) {
                return Err(Error::Calibration { reason: format!("orientation {i} is saturated on axis {j} (|{}| >= {sat})", a[j]) });
            }
        }
    }
    let mut sorted = norms.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[m / 2];
    for (i, n) in norms.iter().enumerate() {
        if (n / median - 1.0).abs() > 0.5 {
            return Err(Error::Calibration {
                reason: format!("orientation {i} has norm {n:.6} while the median is {median:.6}: saturated, moving or mislabelled sample"),
            });
        }
    }
    let spread = direction_spread(means);
    if spread < 0.02 {
        return Err(Error::Degenerate {
            reason: "the orientations all lie in one plane (rotations about a single axis); tilt the sensor about all three axes".into(),
            coverage: spread,
        });
    }
    let (b0, s0) = initial_guess(means, opts.g);
    let mut x0 = vec![b0[0], b0[1], b0[2], s0[0], s0[1], s0[2]];
    if opts.model == AccelModel::Nine {
        x0.extend_from_slice(&[0.0, 0.0, 0.0]);
    }
    let problem = AccelProblem { means, g: opts.g, model: opts.model };
    let x0 = DVector::from_vec(x0);
    let rmse_before = (norms.iter().map(|n| (n - opts.g).powi(2)).sum::<f64>() / m as f64).sqrt();
    let rep = levenberg_marquardt(&problem, x0, &opts.lm)?;
    let (b, s, t) = unpack(opts.model, &rep.x);
    if s.iter().any(|v| !(*v > 0.0)) {
        return Err(Error::Calibration { reason: format!("fitted scale factors {s:?} are not positive") });
    }
    // Identifiability: the Gram matrix of the Jacobian must have full rank.
    let gram = GramFactor::new(&rep.jtj, m).map_err(|e| match e {
        Error::RankDeficient { rank, cols, .. } => Error::Degenerate {
            reason: format!("the orientations determine only {rank} of the {cols} parameters; add orientations about every axis"),
            coverage: spread,
        },
        other => other,
    })?;
    let residuals: Vec<f64> = means
        .iter()
        .map(|a| {
            let w = apply_model(&b, &s, &t, a);
            (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt() - opts.g
        })
        .collect();
    let rss: f64 = residuals.iter().map(|r| r * r).sum();
    let rmse_after = (rss / m as f64).sqrt();
    let std = if m > p {
        // cov = sigma^2 (J^T J)^-1, sigma^2 = RSS / (m - p).
        let sigma2 = rss / (m - p) as f64;
        let inv = gram.inverse();
        Some((0..p).map(|i| (sigma2 * inv[(i, i)]).max(0.0).sqrt()).collect())
    } else {
        None
    };
    Ok(AccelCalibration {
        model: opts.model,
        g: opts.g,
        offset: b,
        scale: s,
        misalignment: [[1.0, 0.0, 0.0], [t[0], 1.0, 0.0], [t[1], t[2], 1.0]],
        params: rep.x.iter().copied().collect(),
        std,
        rmse_before,
        rmse_after,
        residuals,
        iterations: rep.iterations,
        termination: rep.termination,
    })
}

impl AccelCalibration {
    /// Corrected samples `T S (a - b)`.
    pub fn apply(&self, raw: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let t = [self.misalignment[1][0], self.misalignment[2][0], self.misalignment[2][1]];
        raw.iter().map(|a| apply_model(&self.offset, &self.scale, &t, a)).collect()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Raw means that the model `(b, s, t)` maps onto `g` times random unit directions,
    /// plus white noise of `sigma` on the raw means.
    pub fn fixture(n: usize, b: [f64; 3], s: [f64; 3], t: [f64; 3], g: f64, sigma: f64, seed: u64) -> Vec<[f64; 3]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let nrm = Normal::new(0.0, 1.0).unwrap();
        (0..n)
            .map(|_| {
                let mut d: [f64; 3] = [nrm.sample(&mut rng), nrm.sample(&mut rng), nrm.sample(&mut rng)];
                let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                d.iter_mut().for_each(|v| *v *= g / l);
                // Invert a_f = T S (a - b): v = T^-1 a_f (forward substitution), a = v / s + b.
                let v0 = d[0];
                let v1 = d[1] - t[0] * v0;
                let v2 = d[2] - t[1] * v0 - t[2] * v1;
                let a = [v0 / s[0] + b[0], v1 / s[1] + b[1], v2 / s[2] + b[2]];
                [a[0] + sigma * nrm.sample(&mut rng), a[1] + sigma * nrm.sample(&mut rng), a[2] + sigma * nrm.sample(&mut rng)]
            })
            .collect()
    }

    #[test]
    fn recovers_thesis_error_model() {
        // THESIS §2: T lower terms (-0.0156, 0.0531, 0.0034), S = (1.0064, 0.9969, 0.9937),
        // b = (0.0009, -0.0052, 0.0136) g, 24 orientations.
        let (b, s, t) = ([0.0009, -0.0052, 0.0136], [1.0064, 0.9969, 0.9937], [-0.0156, 0.0531, 0.0034]);
        let means = fixture(24, b, s, t, 1.0, 0.0, 7);
        let cal = accelerometer(&means, &AccelOptions::default()).unwrap();
        for j in 0..3 {
            assert!((cal.offset[j] - b[j]).abs() < 1e-9, "{:?}", cal.offset);
            assert!((cal.scale[j] - s[j]).abs() < 1e-9, "{:?}", cal.scale);
        }
        assert!((cal.misalignment[1][0] - t[0]).abs() < 1e-9);
        assert!((cal.misalignment[2][0] - t[1]).abs() < 1e-9);
        assert!((cal.misalignment[2][1] - t[2]).abs() < 1e-9);
        assert!(cal.rmse_after < 1e-10);
        // Same order of magnitude as the thesis' 0.0155 g before calibration.
        assert!(cal.rmse_before > 0.003 && cal.rmse_before < 0.06, "{}", cal.rmse_before);
    }

    #[test]
    fn raw_counts_and_noise_give_std_covering_the_truth() {
        let (b, s, t) = ([-711.5, 358.5, 1840.1], [6.02e-4, 5.97e-4, 5.86e-4], [0.004, -0.01, 0.002]);
        let means = fixture(30, b, s, t, 9.81, 2.0, 3);
        let cal = accelerometer(&means, &AccelOptions { g: 9.81, ..Default::default() }).unwrap();
        let std = cal.std.clone().unwrap();
        let truth = [b[0], b[1], b[2], s[0], s[1], s[2], t[0], t[1], t[2]];
        for i in 0..9 {
            assert!((cal.params[i] - truth[i]).abs() < 5.0 * std[i], "param {i}: {} vs {} (std {})", cal.params[i], truth[i], std[i]);
        }
        assert!(cal.rmse_after < cal.rmse_before / 100.0);
    }

    #[test]
    fn planar_orientations_are_refused() {
        let means: Vec<[f64; 3]> = (0..12)
            .map(|k| {
                let a = k as f64 * 0.5;
                [0.0, a.cos(), a.sin()]
            })
            .collect();
        let e = accelerometer(&means, &AccelOptions::default()).unwrap_err();
        assert!(matches!(e, Error::Degenerate { .. }), "{e:?}");
    }

    #[test]
    fn too_few_and_zero_norm() {
        let means = fixture(8, [0.0; 3], [1.0; 3], [0.0; 3], 1.0, 0.0, 1);
        assert!(matches!(accelerometer(&means, &AccelOptions::default()), Err(Error::TooShort { needed: 9, got: 8, .. })));
        let mut means = fixture(12, [0.0; 3], [1.0; 3], [0.0; 3], 1.0, 0.0, 1);
        means[3] = [0.0; 3];
        assert!(matches!(accelerometer(&means, &AccelOptions::default()), Err(Error::Calibration { .. })));
    }
}
