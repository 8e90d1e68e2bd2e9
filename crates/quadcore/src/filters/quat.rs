//! Unit quaternions `[w, x, y, z]` rotating body-frame vectors into the world frame
//! (`v_world = R(q) v_body`), world z up. Kinematics `q' = q (x) [0, omega] / 2` with `omega` the
//! body rate (rad/s). At rest an accelerometer reads `+g` along the body image of world up,
//! `R(q)^T e_z`.

pub type Quat = [f64; 4];

/// Hamilton product `p (x) q`.
#[inline]
pub fn mul(p: &Quat, q: &Quat) -> Quat {
    [
        p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
        p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
        p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
        p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0],
    ]
}

#[inline]
pub fn norm(q: &Quat) -> f64 {
    (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt()
}

/// `q / |q|`, sign fixed so that `w >= 0` is not imposed (continuity is kept).
#[inline]
pub fn normalize(q: &Quat) -> Quat {
    let n = norm(q);
    if n > 0.0 && n.is_finite() {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    } else {
        [1.0, 0.0, 0.0, 0.0]
    }
}

/// `exp([0, theta / 2])`: the rotation by the rotation vector `theta` (rad).
#[inline]
pub fn exp_rotvec(theta: &[f64; 3]) -> Quat {
    let a = (theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2]).sqrt();
    if !a.is_finite() {
        // A rotation vector whose squares overflow (|theta| > ~1e154 rad): the angle by scaling.
        let m = theta[0].abs().max(theta[1].abs()).max(theta[2].abs());
        let u = [theta[0] / m, theta[1] / m, theta[2] / m];
        let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        let a = m * n;
        if !a.is_finite() {
            return [1.0, 0.0, 0.0, 0.0];
        }
        let s = (0.5 * a).sin();
        return [(0.5 * a).cos(), u[0] / n * s, u[1] / n * s, u[2] / n * s];
    }
    if a < 1e-8 {
        // Taylor series to second order: cos(a/2) ~ 1 - a^2/8, sin(a/2)/a ~ 1/2 - a^2/48.
        let s = 0.5 - a * a / 48.0;
        [1.0 - a * a / 8.0, theta[0] * s, theta[1] * s, theta[2] * s]
    } else {
        let s = (0.5 * a).sin() / a;
        [(0.5 * a).cos(), theta[0] * s, theta[1] * s, theta[2] * s]
    }
}

/// `R(q)^T v` (world to body), homogeneous quadratic form (exact for unit q).
#[inline]
pub fn rotate_inv(q: &Quat, v: &[f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = *q;
    [
        (w * w + x * x - y * y - z * z) * v[0] + 2.0 * (x * y + w * z) * v[1] + 2.0 * (x * z - w * y) * v[2],
        2.0 * (x * y - w * z) * v[0] + (w * w - x * x + y * y - z * z) * v[1] + 2.0 * (y * z + w * x) * v[2],
        2.0 * (x * z + w * y) * v[0] + 2.0 * (y * z - w * x) * v[1] + (w * w - x * x - y * y + z * z) * v[2],
    ]
}

/// `R(q) v` (body to world).
#[inline]
pub fn rotate(q: &Quat, v: &[f64; 3]) -> [f64; 3] {
    rotate_inv(&[q[0], -q[1], -q[2], -q[3]], v)
}

/// Jacobian `d (R(q)^T v) / d q` (3 x 4, row-major) of [`rotate_inv`] at fixed `v`.
#[inline]
pub fn rotate_inv_jacobian(q: &Quat, v: &[f64; 3]) -> [[f64; 4]; 3] {
    let [w, x, y, z] = *q;
    let (a, b, c) = (v[0], v[1], v[2]);
    [
        [2.0 * (w * a + z * b - y * c), 2.0 * (x * a + y * b + z * c), 2.0 * (-y * a + x * b - w * c), 2.0 * (-z * a + w * b + x * c)],
        [2.0 * (-z * a + w * b + x * c), 2.0 * (y * a - x * b + w * c), 2.0 * (x * a + y * b + z * c), 2.0 * (-w * a - z * b + y * c)],
        [2.0 * (y * a - x * b + w * c), 2.0 * (z * a - w * b - x * c), 2.0 * (w * a + z * b - y * c), 2.0 * (x * a + y * b + z * c)],
    ]
}

/// ZYX Euler angles (roll about x, pitch about y, yaw about z; rad) to a quaternion,
/// `q = q_z(yaw) (x) q_y(pitch) (x) q_x(roll)`.
pub fn from_euler(roll: f64, pitch: f64, yaw: f64) -> Quat {
    let (sr, cr) = (0.5 * roll).sin_cos();
    let (sp, cp) = (0.5 * pitch).sin_cos();
    let (sy, cy) = (0.5 * yaw).sin_cos();
    [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
}

/// ZYX Euler angles `[roll, pitch, yaw]` (rad) of a unit quaternion.
pub fn to_euler(q: &Quat) -> [f64; 3] {
    let [w, x, y, z] = *q;
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll, pitch, yaw]
}

/// Attitude from one accelerometer (and optionally magnetometer) sample: roll and pitch from
/// gravity (`roll = atan2(ay, az)`, `pitch = atan2(-ax, sqrt(ay^2 + az^2))`), yaw 0 without a
/// magnetometer, else the tilt-compensated heading that puts the horizontal field on world +x.
pub fn from_acc_mag(acc: &[f64; 3], mag: Option<&[f64; 3]>) -> Quat {
    let roll = acc[1].atan2(acc[2]);
    let pitch = (-acc[0]).atan2((acc[1] * acc[1] + acc[2] * acc[2]).sqrt());
    let q0 = from_euler(roll, pitch, 0.0);
    match mag {
        None => q0,
        Some(m) => {
            let h = rotate(&q0, m);
            let yaw = h[1].atan2(h[0]);
            // With heading psi the world field is R_z(psi) h; psi = -atan2(hy, hx) puts its
            // horizontal part on world +x.
            normalize(&mul(&from_euler(0.0, 0.0, -yaw), &q0))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_finite_differences() {
        let q = normalize(&[0.9, 0.2, -0.3, 0.25]);
        let v = [0.3, -0.5, 0.8];
        let j = rotate_inv_jacobian(&q, &v);
        for k in 0..4 {
            let mut qp = q;
            let mut qm = q;
            qp[k] += 1e-6;
            qm[k] -= 1e-6;
            let (a, b) = (rotate_inv(&qp, &v), rotate_inv(&qm, &v));
            for i in 0..3 {
                assert!(((a[i] - b[i]) / 2e-6 - j[i][k]).abs() < 1e-8);
            }
        }
    }

    #[test]
    fn euler_round_trip_and_gravity() {
        let (r, p, y) = (0.3, -0.4, 1.1);
        let q = from_euler(r, p, y);
        let e = to_euler(&q);
        assert!((e[0] - r).abs() < 1e-12 && (e[1] - p).abs() < 1e-12 && (e[2] - y).abs() < 1e-12);
        let g = rotate_inv(&q, &[0.0, 0.0, 1.0]);
        // Body image of world up: (-sin p, cos p sin r, cos p cos r).
        assert!((g[0] + p.sin()).abs() < 1e-12 && (g[1] - p.cos() * r.sin()).abs() < 1e-12 && (g[2] - p.cos() * r.cos()).abs() < 1e-12);
        let q2 = from_acc_mag(&g, None);
        let e2 = to_euler(&q2);
        assert!((e2[0] - r).abs() < 1e-12 && (e2[1] - p).abs() < 1e-12 && e2[2].abs() < 1e-12);
        let m_world = [0.5, 0.0, -0.8];
        let m = rotate_inv(&q, &m_world);
        let q3 = from_acc_mag(&g, Some(&m));
        for k in 0..4 {
            assert!((q3[k] - q[k]).abs() < 1e-12, "{q3:?} {q:?}");
        }
    }
}
