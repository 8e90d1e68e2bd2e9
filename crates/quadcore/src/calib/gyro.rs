//! Gyro bias, scale and misalignment (THESIS eq 3.2).
//!
//! The thesis writes `Y_g - B_g = T_g M_g S_g U_g`; every product of a misalignment rotation, a
//! non-orthogonality and a scale is one invertible matrix, so the calibration is estimated as
//! `omega = K (raw - bias)` with `K = T diag(s)`: `s` the scale factors (output units per raw
//! unit, the diagonal of `K`) and `T` the unit-diagonal misalignment/non-orthogonality matrix
//! (six off-diagonal terms). `bias` comes from static data (or is given); `K` comes from
//! rotations of known angle: for a rotation about an axis fixed in the sensor, the integral of
//! the true rate is the rotation vector `theta = angle * axis` (rad), so
//! `K sum_k (raw_k - bias) ts = theta` for every rotation (linear least squares for `K`).

use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, check_positive, Error, Result};
use crate::linalg::{qr_lstsq, singular_values};

/// A fitted gyro model.
#[derive(Debug, Clone)]
pub struct GyroCalibration {
    pub bias: [f64; 3],
    pub scale: [f64; 3],
    /// Row-major unit-diagonal `T`.
    pub misalignment: [[f64; 3]; 3],
    /// Row-major `K = T diag(scale)`.
    pub matrix: [[f64; 3]; 3],
    /// Bias-free integrated raw rotation vectors per rotation (raw units x s).
    pub integrated: Vec<[f64; 3]>,
    /// `|K integrated_i - theta_i|` per rotation (angle units).
    pub residuals: Vec<f64>,
    /// Smallest over largest singular value of the integrated rotations (1 = three orthogonal
    /// equal rotations, 0 = all about one axis).
    pub spread: f64,
}

/// Mean of static gyro samples: the bias estimate.
pub fn mean3(x: &[[f64; 3]]) -> [f64; 3] {
    let n = x.len().max(1) as f64;
    let mut m = [0.0; 3];
    for v in x {
        for j in 0..3 {
            m[j] += v[j];
        }
    }
    [m[0] / n, m[1] / n, m[2] / n]
}

/// Fits `K` from `rotations[i]` (raw samples during rotation `i`) and the known rotation
/// vectors `angles[i]`, sample period `ts` (s). `bias` is subtracted before integration.
pub fn gyro(rotations: &[Vec<[f64; 3]>], angles: &[[f64; 3]], ts: f64, bias: [f64; 3]) -> Result<GyroCalibration> {
    check_positive("ts", ts)?;
    check_finite("bias", &bias)?;
    if rotations.len() != angles.len() {
        return Err(Error::shape("rotations vs angles", rotations.len(), angles.len()));
    }
    let r = rotations.len();
    if r < 3 {
        return Err(Error::TooShort { needed: 3, got: r, reason: "gyro scale and misalignment need rotations about three axes".into() });
    }
    let flat: Vec<f64> = angles.iter().flat_map(|a| a.iter().copied()).collect();
    check_finite("angles", &flat)?;
    let mut integrated = Vec::with_capacity(r);
    for (i, seg) in rotations.iter().enumerate() {
        if seg.len() < 2 {
            return Err(Error::TooShort { needed: 2, got: seg.len(), reason: format!("rotation {i} has too few samples") });
        }
        let f: Vec<f64> = seg.iter().flat_map(|a| a.iter().copied()).collect();
        check_finite(&format!("rotation {i}"), &f)?;
        // theta_raw = sum_k (raw_k - bias) ts (rectangle rule, raw units x s).
        let mut th = [0.0; 3];
        for v in seg {
            for j in 0..3 {
                th[j] += (v[j] - bias[j]) * ts;
            }
        }
        integrated.push(th);
    }
    let x = DMatrix::from_fn(r, 3, |i, j| integrated[i][j]);
    let sv = singular_values(&x)
        .ok_or_else(|| Error::NoConvergence { what: "singular values of the rotations".into(), reason: "80 Jacobi sweeps".into() })?;
    let spread = if sv[0] > 0.0 { sv[2] / sv[0] } else { 0.0 };
    if spread < 1e-3 {
        return Err(Error::Degenerate {
            reason: "the rotations do not span three axes (all about one axis or in one plane)".into(),
            coverage: spread,
        });
    }
    let mut k = [[0.0; 3]; 3];
    for row in 0..3 {
        let y = DVector::from_fn(r, |i, _| angles[i][row]);
        let (coef, _, _) = qr_lstsq(&x, &y).map_err(|e| match e {
            Error::RankDeficient { .. } => Error::Degenerate { reason: "the rotations do not span three axes".into(), coverage: spread },
            o => o,
        })?;
        for j in 0..3 {
            k[row][j] = coef[j];
        }
    }
    let scale = [k[0][0], k[1][1], k[2][2]];
    if scale.iter().any(|s| !(s.abs() > 0.0)) {
        return Err(Error::Calibration { reason: format!("a fitted scale factor is zero ({scale:?})") });
    }
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = k[i][j] / scale[j];
        }
    }
    let residuals = integrated
        .iter()
        .zip(angles)
        .map(|(th, a)| {
            let mut e2 = 0.0;
            for i in 0..3 {
                let v = k[i][0] * th[0] + k[i][1] * th[1] + k[i][2] * th[2] - a[i];
                e2 += v * v;
            }
            e2.sqrt()
        })
        .collect();
    Ok(GyroCalibration { bias, scale, misalignment: t, matrix: k, integrated, residuals, spread })
}

impl GyroCalibration {
    /// Corrected rates `K (raw - bias)`.
    pub fn apply(&self, raw: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let k = &self.matrix;
        raw.iter()
            .map(|v| {
                let u = [v[0] - self.bias[0], v[1] - self.bias[1], v[2] - self.bias[2]];
                [
                    k[0][0] * u[0] + k[0][1] * u[1] + k[0][2] * u[2],
                    k[1][0] * u[0] + k[1][1] * u[1] + k[1][2] * u[2],
                    k[2][0] * u[0] + k[2][1] * u[1] + k[2][2] * u[2],
                ]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_scale_and_misalignment_from_known_rotations() {
        // True K and bias; constant-rate rotations of 90 deg about x, y, z and one diagonal.
        let k = [[1.02, 0.01, -0.005], [0.004, 0.98, 0.012], [-0.008, 0.006, 1.01]];
        let bias = [0.02, -0.01, 0.005];
        let kinv = nalgebra::Matrix3::from_row_slice(&k.concat()).try_inverse().unwrap();
        let ts = 0.01;
        let axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.6, 0.0, 0.8]];
        let mut rots = vec![];
        let mut angles = vec![];
        for a in axes {
            let n = 200;
            let rate = std::f64::consts::FRAC_PI_2 / (n as f64 * ts);
            let w = nalgebra::Vector3::new(a[0], a[1], a[2]) * rate;
            let raw = kinv * w;
            rots.push((0..n).map(|_| [raw[0] + bias[0], raw[1] + bias[1], raw[2] + bias[2]]).collect());
            angles.push([a[0] * std::f64::consts::FRAC_PI_2, a[1] * std::f64::consts::FRAC_PI_2, a[2] * std::f64::consts::FRAC_PI_2]);
        }
        let cal = gyro(&rots, &angles, ts, bias).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                assert!((cal.matrix[i][j] - k[i][j]).abs() < 1e-10);
            }
            assert!((cal.misalignment[i][i] - 1.0).abs() < 1e-15);
        }
        let one_axis: Vec<Vec<[f64; 3]>> = (0..3).map(|_| vec![[1.0, 0.0, 0.0]; 10]).collect();
        assert!(matches!(gyro(&one_axis, &[[1.0, 0.0, 0.0]; 3], ts, [0.0; 3]), Err(Error::Degenerate { .. })));
    }
}
