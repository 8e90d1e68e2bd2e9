//! Quaternion attitude estimators: EKF (THESIS eq 3.20-3.23), Mahony and Madgwick.
//!
//! Conventions (see [`super::quat`]): `q = [w, x, y, z]` rotates body vectors into a world frame
//! with z up; gyro in rad/s in the body frame; the accelerometer reads `+g` along world up at
//! rest (any unit, it is normalised); the magnetometer any unit (normalised). Without an initial
//! quaternion each filter starts from the attitude of its first accelerometer (and magnetometer)
//! sample, yaw 0 without a magnetometer. The magnetometer reference is the first magnetometer
//! sample rotated into the world frame (EKF) or the current horizontal/vertical split of the
//! measured field (Mahony, Madgwick).
//!
//! Time: every filter integrates the gyro over the interval `dt` (s) that ends at the current
//! sample. `step` uses the nominal `ts`; `step_dt` takes the true interval of that sample (a log
//! with gaps), and [`run_dt`] takes one interval per sample.

use nalgebra::{SMatrix, SVector};

use super::quat::{self, Quat};
use crate::error::{check_positive, Error, Result};

/// `v / |v|`, scaled by the largest component first so that magnitudes near 1e300 (or 1e-300)
/// do not overflow (underflow) the squares.
fn unit3(v: &[f64; 3], what: &str) -> Result<[f64; 3]> {
    let m = v[0].abs().max(v[1].abs()).max(v[2].abs());
    if !(m > 0.0) || !m.is_finite() {
        return Err(Error::Calibration { reason: format!("{what} sample has zero or non-finite norm") });
    }
    let u = [v[0] / m, v[1] / m, v[2] / m];
    let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    Ok([u[0] / n, u[1] / n, u[2] / n])
}

/// A sample interval (s): finite and > 0.
fn check_dt(dt: f64) -> Result<()> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(Error::invalid("dt", dt, "sample interval must be finite and > 0 s"));
    }
    Ok(())
}

fn check_sample(g: &[f64; 3], a: &[f64; 3], m: Option<&[f64; 3]>) -> Result<()> {
    let bad = g.iter().chain(a.iter()).chain(m.into_iter().flatten()).any(|v| !v.is_finite());
    if bad {
        return Err(Error::NonFinite { channel: "gyro/acc/mag sample".into(), index: 0, count: 1 });
    }
    Ok(())
}

/// Validates a user initial quaternion: finite and of unit norm within 1e-6.
pub fn check_unit_quaternion(q: &Quat) -> Result<()> {
    crate::error::check_finite("q0", q)?;
    let n = quat::norm(q);
    if !((n - 1.0).abs() <= 1e-6) {
        return Err(Error::invalid("q0", format!("{q:?} (norm {n})"), "must be a unit quaternion [w, x, y, z] (|q| = 1 within 1e-6)"));
    }
    Ok(())
}

/// Options of the EKF.
#[derive(Debug, Clone, Copy)]
pub struct EkfOptions {
    /// Gyro white noise (rad/s).
    pub gyro_noise: f64,
    /// Gyro bias random walk (rad/s per sqrt(s)).
    pub bias_noise: f64,
    /// Accelerometer noise on the unit gravity direction (dimensionless).
    pub acc_noise: f64,
    /// Magnetometer noise on the unit field direction (dimensionless).
    pub mag_noise: f64,
    /// Initial standard deviations of the quaternion components and of the bias (rad/s).
    pub p0_q: f64,
    pub p0_bias: f64,
    /// Estimate the gyro bias (states 4..7); false freezes it at zero.
    pub estimate_bias: bool,
}

impl Default for EkfOptions {
    fn default() -> Self {
        EkfOptions { gyro_noise: 0.005, bias_noise: 1e-5, acc_noise: 0.05, mag_noise: 0.1, p0_q: 0.1, p0_bias: 0.01, estimate_bias: true }
    }
}

impl EkfOptions {
    fn validate(&self) -> Result<()> {
        check_positive("gyro_noise", self.gyro_noise)?;
        check_positive("acc_noise", self.acc_noise)?;
        check_positive("mag_noise", self.mag_noise)?;
        check_positive("p0_q", self.p0_q)?;
        if !(self.bias_noise >= 0.0 && self.bias_noise.is_finite()) {
            return Err(Error::invalid("bias_noise", self.bias_noise, "must be finite and >= 0"));
        }
        if !(self.p0_bias >= 0.0 && self.p0_bias.is_finite()) {
            return Err(Error::invalid("p0_bias", self.p0_bias, "must be finite and >= 0"));
        }
        Ok(())
    }
}

type M7 = SMatrix<f64, 7, 7>;

/// Streaming EKF on the state `[q (4), gyro bias (3)]`.
#[derive(Debug, Clone)]
pub struct Ekf {
    pub ts: f64,
    opts: EkfOptions,
    q: Quat,
    bias: [f64; 3],
    p: M7,
    mag_ref: Option<[f64; 3]>,
    started: bool,
}

impl Ekf {
    pub fn new(ts: f64, q0: Option<Quat>, opts: EkfOptions) -> Result<Ekf> {
        check_positive("ts", ts)?;
        opts.validate()?;
        if let Some(q) = &q0 {
            check_unit_quaternion(q)?;
        }
        let mut p = M7::zeros();
        for i in 0..4 {
            p[(i, i)] = opts.p0_q * opts.p0_q;
        }
        let pb = if opts.estimate_bias { opts.p0_bias * opts.p0_bias } else { 0.0 };
        for i in 4..7 {
            p[(i, i)] = pb;
        }
        Ok(Ekf {
            ts,
            opts,
            q: q0.map(|q| quat::normalize(&q)).unwrap_or([1.0, 0.0, 0.0, 0.0]),
            bias: [0.0; 3],
            p,
            mag_ref: None,
            started: q0.is_some(),
        })
    }

    pub fn quaternion(&self) -> Quat {
        self.q
    }
    pub fn bias(&self) -> [f64; 3] {
        self.bias
    }

    /// Prediction over the interval `ts` (s) ending at this sample.
    fn predict(&mut self, g: &[f64; 3], ts: f64) {
        let w = [g[0] - self.bias[0], g[1] - self.bias[1], g[2] - self.bias[2]];
        // eq 3.20: q_k = q_(k-1) (x) exp(omega ts / 2).
        let dq = quat::exp_rotvec(&[w[0] * ts, w[1] * ts, w[2] * ts]);
        let q = self.q;
        self.q = quat::normalize(&quat::mul(&q, &dq));
        // Jacobian F = [[R(dq), -(ts/2) Xi(q)], [0, I]], R(dq) the right-multiplication matrix.
        let mut f = M7::identity();
        let r =
            [[dq[0], -dq[1], -dq[2], -dq[3]], [dq[1], dq[0], dq[3], -dq[2]], [dq[2], -dq[3], dq[0], dq[1]], [dq[3], dq[2], -dq[1], dq[0]]];
        let xi = [[-q[1], -q[2], -q[3]], [q[0], -q[3], q[2]], [q[3], q[0], -q[1]], [-q[2], q[1], q[0]]];
        for i in 0..4 {
            for j in 0..4 {
                f[(i, j)] = r[i][j];
            }
            if self.opts.estimate_bias {
                for j in 0..3 {
                    f[(i, 4 + j)] = -0.5 * ts * xi[i][j];
                }
            }
        }
        // Q = G sg^2 G^T (G = (ts/2) Xi(q)) + sb^2 ts on the bias (eq 3.21).
        let mut qn = M7::zeros();
        let sg2 = self.opts.gyro_noise * self.opts.gyro_noise;
        for i in 0..4 {
            for j in 0..4 {
                let mut s = 0.0;
                for k in 0..3 {
                    s += xi[i][k] * xi[j][k];
                }
                qn[(i, j)] = 0.25 * ts * ts * sg2 * s;
            }
        }
        if self.opts.estimate_bias {
            let sb2 = self.opts.bias_noise * self.opts.bias_noise * ts;
            for i in 4..7 {
                qn[(i, i)] = sb2;
            }
        }
        self.p = f * self.p * f.transpose() + qn;
    }

    /// Update with the unit measurement `z` of the world vector `v` (eq 3.22-3.23).
    fn update(&mut self, z: &[f64; 3], v: &[f64; 3], sigma: f64) {
        let h = quat::rotate_inv(&self.q, v);
        let jq = quat::rotate_inv_jacobian(&self.q, v);
        let mut hm = SMatrix::<f64, 3, 7>::zeros();
        for i in 0..3 {
            for j in 0..4 {
                hm[(i, j)] = jq[i][j];
            }
        }
        let s = hm * self.p * hm.transpose() + SMatrix::<f64, 3, 3>::identity() * (sigma * sigma);
        let Some(si) = s.try_inverse() else { return };
        let k = self.p * hm.transpose() * si;
        let innov = SVector::<f64, 3>::new(z[0] - h[0], z[1] - h[1], z[2] - h[2]);
        let dx = k * innov;
        if dx.iter().any(|v| !v.is_finite()) {
            return;
        }
        let q = [self.q[0] + dx[0], self.q[1] + dx[1], self.q[2] + dx[2], self.q[3] + dx[3]];
        self.q = quat::normalize(&q);
        if self.opts.estimate_bias {
            for j in 0..3 {
                self.bias[j] += dx[4 + j];
            }
        }
        self.p = (M7::identity() - k * hm) * self.p;
        self.p = 0.5 * (self.p + self.p.transpose());
    }

    /// One sample at the nominal interval `ts`; returns the updated quaternion.
    pub fn step(&mut self, gyro: &[f64; 3], acc: &[f64; 3], mag: Option<&[f64; 3]>) -> Result<Quat> {
        self.step_dt(gyro, acc, mag, self.ts)
    }

    /// One sample `dt` seconds after the previous one; returns the updated quaternion.
    pub fn step_dt(&mut self, gyro: &[f64; 3], acc: &[f64; 3], mag: Option<&[f64; 3]>, dt: f64) -> Result<Quat> {
        check_dt(dt)?;
        check_sample(gyro, acc, mag)?;
        let a = unit3(acc, "accelerometer")?;
        let m = mag.map(|m| unit3(m, "magnetometer")).transpose()?;
        if !self.started {
            self.q = quat::from_acc_mag(&a, m.as_ref());
            self.started = true;
            if let Some(m) = &m {
                self.mag_ref = Some(quat::rotate(&self.q, m));
            }
            return Ok(self.q);
        }
        self.predict(gyro, dt);
        self.update(&a, &[0.0, 0.0, 1.0], self.opts.acc_noise);
        if let Some(m) = &m {
            match self.mag_ref {
                None => self.mag_ref = Some(quat::rotate(&self.q, m)),
                Some(r) => self.update(m, &r, self.opts.mag_noise),
            }
        }
        Ok(self.q)
    }
}

/// Streaming Mahony filter: predict `q- = q (x) exp(omega ts / 2)`, then with the errors
/// `e = a x v + m x w` (measured x estimated directions at `q-`), `b_I += ki e ts`,
/// `q = q- (x) exp((kp e + b_I) ts / 2)`.
#[derive(Debug, Clone)]
pub struct Mahony {
    pub ts: f64,
    pub kp: f64,
    pub ki: f64,
    q: Quat,
    integral: [f64; 3],
    started: bool,
}

#[inline]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// World reference of the field: `[sqrt(hx^2 + hy^2), 0, hz]` with `h = R(q) m`.
#[inline]
fn mag_reference(q: &Quat, m: &[f64; 3]) -> [f64; 3] {
    let h = quat::rotate(q, m);
    [(h[0] * h[0] + h[1] * h[1]).sqrt(), 0.0, h[2]]
}

impl Mahony {
    pub fn new(ts: f64, kp: f64, ki: f64, q0: Option<Quat>) -> Result<Mahony> {
        check_positive("ts", ts)?;
        for (n, v) in [("kp", kp), ("ki", ki)] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(Error::invalid(n, v, "must be finite and >= 0"));
            }
        }
        if let Some(q) = &q0 {
            check_unit_quaternion(q)?;
        }
        Ok(Mahony {
            ts,
            kp,
            ki,
            q: q0.map(|q| quat::normalize(&q)).unwrap_or([1.0, 0.0, 0.0, 0.0]),
            integral: [0.0; 3],
            started: q0.is_some(),
        })
    }

    pub fn quaternion(&self) -> Quat {
        self.q
    }

    /// One sample at the nominal interval `ts`.
    pub fn step(&mut self, gyro: &[f64; 3], acc: &[f64; 3], mag: Option<&[f64; 3]>) -> Result<Quat> {
        self.step_dt(gyro, acc, mag, self.ts)
    }

    /// One sample `dt` seconds after the previous one.
    pub fn step_dt(&mut self, gyro: &[f64; 3], acc: &[f64; 3], mag: Option<&[f64; 3]>, dt: f64) -> Result<Quat> {
        check_dt(dt)?;
        check_sample(gyro, acc, mag)?;
        let a = unit3(acc, "accelerometer")?;
        let m = mag.map(|m| unit3(m, "magnetometer")).transpose()?;
        if !self.started {
            self.q = quat::from_acc_mag(&a, m.as_ref());
            self.started = true;
            return Ok(self.q);
        }
        // Predict with the gyro, then correct with the measurements of the same instant.
        let dq = quat::exp_rotvec(&[gyro[0] * dt, gyro[1] * dt, gyro[2] * dt]);
        let qp = quat::normalize(&quat::mul(&self.q, &dq));
        let v = quat::rotate_inv(&qp, &[0.0, 0.0, 1.0]);
        let mut e = cross(&a, &v);
        if let Some(m) = &m {
            let w = quat::rotate_inv(&qp, &mag_reference(&qp, m));
            let em = cross(m, &w);
            for j in 0..3 {
                e[j] += em[j];
            }
        }
        let mut w = [0.0; 3];
        for j in 0..3 {
            self.integral[j] += self.ki * e[j] * dt;
            w[j] = self.kp * e[j] + self.integral[j];
        }
        let dq = quat::exp_rotvec(&[w[0] * dt, w[1] * dt, w[2] * dt]);
        self.q = quat::normalize(&quat::mul(&qp, &dq));
        Ok(self.q)
    }
}

/// Streaming Madgwick filter: gradient `grad = J^T f` of `f = R(q)^T e_z - a` (plus
/// `R(q)^T b - m` with the field reference `b`) at the prediction `q- = q (x) exp(omega ts / 2)`,
/// then `q = (q- - beta ts grad / |grad|)` normalised.
#[derive(Debug, Clone)]
pub struct Madgwick {
    pub ts: f64,
    pub beta: f64,
    q: Quat,
    started: bool,
}

impl Madgwick {
    pub fn new(ts: f64, beta: f64, q0: Option<Quat>) -> Result<Madgwick> {
        check_positive("ts", ts)?;
        if !(beta >= 0.0 && beta.is_finite()) {
            return Err(Error::invalid("beta", beta, "must be finite and >= 0"));
        }
        if let Some(q) = &q0 {
            check_unit_quaternion(q)?;
        }
        Ok(Madgwick { ts, beta, q: q0.map(|q| quat::normalize(&q)).unwrap_or([1.0, 0.0, 0.0, 0.0]), started: q0.is_some() })
    }

    pub fn quaternion(&self) -> Quat {
        self.q
    }

    /// One sample at the nominal interval `ts`.
    pub fn step(&mut self, gyro: &[f64; 3], acc: &[f64; 3], mag: Option<&[f64; 3]>) -> Result<Quat> {
        self.step_dt(gyro, acc, mag, self.ts)
    }

    /// One sample `dt` seconds after the previous one.
    pub fn step_dt(&mut self, gyro: &[f64; 3], acc: &[f64; 3], mag: Option<&[f64; 3]>, dt: f64) -> Result<Quat> {
        check_dt(dt)?;
        check_sample(gyro, acc, mag)?;
        let a = unit3(acc, "accelerometer")?;
        let m = mag.map(|m| unit3(m, "magnetometer")).transpose()?;
        if !self.started {
            self.q = quat::from_acc_mag(&a, m.as_ref());
            self.started = true;
            return Ok(self.q);
        }
        // Predict with the gyro, then one normalised gradient step at the predicted attitude.
        let dq = quat::exp_rotvec(&[gyro[0] * dt, gyro[1] * dt, gyro[2] * dt]);
        let q = quat::normalize(&quat::mul(&self.q, &dq));
        let mut grad = [0.0; 4];
        let mut add = |v: &[f64; 3], meas: &[f64; 3]| {
            let f = quat::rotate_inv(&q, v);
            let j = quat::rotate_inv_jacobian(&q, v);
            for k in 0..4 {
                for i in 0..3 {
                    grad[k] += j[i][k] * (f[i] - meas[i]);
                }
            }
        };
        add(&[0.0, 0.0, 1.0], &a);
        if let Some(m) = &m {
            add(&mag_reference(&q, m), m);
        }
        let gn = quat::norm(&grad);
        let mut qn = q;
        // The normalised step has a fixed length beta ts; a gradient at rounding level (an
        // attitude error below ~1e-9 rad) would be blown up to that length, so it counts as zero.
        if gn > 1e-9 {
            for k in 0..4 {
                qn[k] -= self.beta * dt * grad[k] / gn;
            }
        }
        self.q = quat::normalize(&qn);
        Ok(self.q)
    }
}

/// Any of the three estimators, for the array form.
pub trait AttitudeFilter {
    fn step(&mut self, gyro: &[f64; 3], acc: &[f64; 3], mag: Option<&[f64; 3]>) -> Result<Quat>;
    /// One sample `dt` (s) after the previous one.
    fn step_dt(&mut self, gyro: &[f64; 3], acc: &[f64; 3], mag: Option<&[f64; 3]>, dt: f64) -> Result<Quat>;
}

impl AttitudeFilter for Ekf {
    fn step(&mut self, g: &[f64; 3], a: &[f64; 3], m: Option<&[f64; 3]>) -> Result<Quat> {
        Ekf::step(self, g, a, m)
    }
    fn step_dt(&mut self, g: &[f64; 3], a: &[f64; 3], m: Option<&[f64; 3]>, dt: f64) -> Result<Quat> {
        Ekf::step_dt(self, g, a, m, dt)
    }
}
impl AttitudeFilter for Mahony {
    fn step(&mut self, g: &[f64; 3], a: &[f64; 3], m: Option<&[f64; 3]>) -> Result<Quat> {
        Mahony::step(self, g, a, m)
    }
    fn step_dt(&mut self, g: &[f64; 3], a: &[f64; 3], m: Option<&[f64; 3]>, dt: f64) -> Result<Quat> {
        Mahony::step_dt(self, g, a, m, dt)
    }
}
impl AttitudeFilter for Madgwick {
    fn step(&mut self, g: &[f64; 3], a: &[f64; 3], m: Option<&[f64; 3]>) -> Result<Quat> {
        Madgwick::step(self, g, a, m)
    }
    fn step_dt(&mut self, g: &[f64; 3], a: &[f64; 3], m: Option<&[f64; 3]>, dt: f64) -> Result<Quat> {
        Madgwick::step_dt(self, g, a, m, dt)
    }
}

/// Runs `filter` over all samples (the loop of the array functions); errors carry the index.
pub fn run<F: AttitudeFilter>(filter: &mut F, gyro: &[[f64; 3]], acc: &[[f64; 3]], mag: Option<&[[f64; 3]]>) -> Result<Vec<Quat>> {
    run_dt(filter, gyro, acc, mag, None)
}

/// [`run`] with one sample interval per sample (s): `dt[k]` is the time from sample `k - 1` to
/// sample `k` (`dt[0]`, from the initial attitude `q0` to sample 0, matters only when the
/// filter was given `q0`; otherwise sample 0 initialises the attitude); `None` steps at the
/// filter's nominal `ts`. Intervals must be finite and > 0 (checked before the first step).
pub fn run_dt<F: AttitudeFilter>(
    filter: &mut F,
    gyro: &[[f64; 3]],
    acc: &[[f64; 3]],
    mag: Option<&[[f64; 3]]>,
    dt: Option<&[f64]>,
) -> Result<Vec<Quat>> {
    if gyro.len() != acc.len() {
        return Err(Error::shape("gyro vs acc samples", acc.len(), gyro.len()));
    }
    if let Some(m) = mag {
        if m.len() != acc.len() {
            return Err(Error::shape("mag vs acc samples", acc.len(), m.len()));
        }
    }
    if let Some(d) = dt {
        check_intervals(d, acc.len())?;
    }
    let mut out = Vec::with_capacity(gyro.len());
    for k in 0..gyro.len() {
        let m = mag.map(|m| &m[k]);
        let r = match dt {
            Some(d) => filter.step_dt(&gyro[k], &acc[k], m, d[k]),
            None => filter.step(&gyro[k], &acc[k], m),
        };
        let q = r.map_err(|e| match e {
            Error::NonFinite { channel, count, .. } => Error::NonFinite { channel, index: k, count },
            Error::Calibration { reason } => Error::Calibration { reason: format!("sample {k}: {reason}") },
            o => o,
        })?;
        out.push(q);
    }
    Ok(out)
}

/// Checks per-sample intervals: `n` of them, each finite and > 0.
pub fn check_intervals(dt: &[f64], n: usize) -> Result<()> {
    if dt.len() != n {
        return Err(Error::shape("dt (one interval per sample)", n, dt.len()));
    }
    if let Some(k) = dt.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(Error::invalid(&format!("dt[{k}]"), dt[k], "sample intervals must be finite and > 0 s"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Constant rate about a tilted axis from the identity; consistent accelerometer and
    /// magnetometer; returns (gyro, acc, mag, truth).
    #[allow(clippy::type_complexity)]
    fn constant_rate(n: usize, ts: f64, w: [f64; 3]) -> (Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<Quat>) {
        let mref = [0.4, 0.0, -0.9];
        let mut g = vec![];
        let mut a = vec![];
        let mut m = vec![];
        let mut t = vec![];
        for k in 0..n {
            let th = [w[0] * ts * k as f64, w[1] * ts * k as f64, w[2] * ts * k as f64];
            let q = quat::exp_rotvec(&th);
            g.push(w);
            a.push(quat::rotate_inv(&q, &[0.0, 0.0, 1.0]));
            m.push(quat::rotate_inv(&q, &mref));
            t.push(q);
        }
        (g, a, m, t)
    }

    /// Largest rotation angle of `conj(a) (x) b` (2 asin of its vector norm: accurate near 0).
    fn max_err(a: &[Quat], b: &[Quat]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| {
                let e = quat::mul(&[x[0], -x[1], -x[2], -x[3]], y);
                2.0 * (e[1] * e[1] + e[2] * e[2] + e[3] * e[3]).sqrt().min(1.0).asin()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn constant_rate_matches_analytic_quaternion() {
        let ts = 0.01;
        let (g, a, m, truth) = constant_rate(1000, ts, [0.0, 0.0, 0.8]);
        let q0 = Some([1.0, 0.0, 0.0, 0.0]);
        let mut ekf = Ekf::new(ts, q0, EkfOptions::default()).unwrap();
        let qs = run(&mut ekf, &g[1..], &a[1..], Some(&m[1..])).unwrap();
        assert!(max_err(&qs, &truth[1..]) < 1e-6, "ekf {}", max_err(&qs, &truth[1..]));
        let mut mh = Mahony::new(ts, 1.0, 0.3, q0).unwrap();
        let qs = run(&mut mh, &g[1..], &a[1..], Some(&m[1..])).unwrap();
        assert!(max_err(&qs, &truth[1..]) < 1e-9, "mahony {}", max_err(&qs, &truth[1..]));
        let mut md = Madgwick::new(ts, 0.1, q0).unwrap();
        let qs = run(&mut md, &g[1..], &a[1..], None).unwrap();
        assert!(max_err(&qs, &truth[1..]) < 1e-9, "madgwick {}", max_err(&qs, &truth[1..]));
    }

    #[test]
    fn filters_converge_from_a_wrong_start_and_ekf_learns_bias() {
        let ts = 0.01;
        let n = 6000;
        let truth = quat::from_euler(0.3, -0.2, 0.0);
        let acc = quat::rotate_inv(&truth, &[0.0, 0.0, 1.0]);
        let bias = [0.01, -0.02, 0.0];
        let g = vec![bias; n];
        let a = vec![acc; n];
        let q0 = Some([1.0, 0.0, 0.0, 0.0]);
        let tilt_err = |q: &Quat| {
            let v = quat::rotate_inv(q, &[0.0, 0.0, 1.0]);
            (v[0] - acc[0]).abs() + (v[1] - acc[1]).abs() + (v[2] - acc[2]).abs()
        };
        let mut ekf = Ekf::new(ts, q0, EkfOptions::default()).unwrap();
        let qs = run(&mut ekf, &g, &a, None).unwrap();
        assert!(tilt_err(&qs[n - 1]) < 1e-3, "{}", tilt_err(&qs[n - 1]));
        let b = ekf.bias();
        assert!((b[0] - bias[0]).abs() < 2e-3 && (b[1] - bias[1]).abs() < 2e-3, "{b:?}");
        let mut mh = Mahony::new(ts, 1.0, 0.3, q0).unwrap();
        let qs = run(&mut mh, &g, &a, None).unwrap();
        assert!(tilt_err(&qs[n - 1]) < 1e-3);
        let mut md = Madgwick::new(ts, 0.1, q0).unwrap();
        let qs = run(&mut md, &vec![[0.0; 3]; n], &a, None).unwrap();
        // The normalised gradient step chatters with amplitude of order beta ts.
        assert!(tilt_err(&qs[n - 1]) < 5.0 * 0.1 * ts, "{}", tilt_err(&qs[n - 1]));
    }

    #[test]
    fn irregular_intervals_integrate_to_the_analytic_quaternion() {
        // Constant body rate w: the exact attitude at time t is exp(w t / 2) whatever the
        // sampling; intervals alternate 4 ms and 10 ms with a 60 ms gap every 50 samples.
        let w = [0.3, -0.2, 0.7];
        let n = 600;
        // dt[0] = 4 ms: the filters start from q0 = identity one interval before sample 0.
        let mut dt = vec![0.004; n];
        let mut t = vec![0.004; n];
        for k in 1..n {
            dt[k] = if k % 50 == 0 {
                0.06
            } else if k % 2 == 0 {
                0.004
            } else {
                0.01
            };
            t[k] = t[k - 1] + dt[k];
        }
        let mref = [0.4, 0.0, -0.9];
        let truth: Vec<Quat> = t.iter().map(|&tk| quat::exp_rotvec(&[w[0] * tk, w[1] * tk, w[2] * tk])).collect();
        let a: Vec<[f64; 3]> = truth.iter().map(|q| quat::rotate_inv(q, &[0.0, 0.0, 1.0])).collect();
        let m: Vec<[f64; 3]> = truth.iter().map(|q| quat::rotate_inv(q, &mref)).collect();
        let g = vec![w; n];
        let q0 = Some([1.0, 0.0, 0.0, 0.0]);
        let mut mh = Mahony::new(0.004, 1.0, 0.3, q0).unwrap();
        let qs = run_dt(&mut mh, &g, &a, Some(&m), Some(&dt)).unwrap();
        assert!(max_err(&qs[1..], &truth[1..]) < 1e-9, "mahony {}", max_err(&qs[1..], &truth[1..]));
        let mut ekf = Ekf::new(0.004, q0, EkfOptions::default()).unwrap();
        let qs = run_dt(&mut ekf, &g, &a, Some(&m), Some(&dt)).unwrap();
        assert!(max_err(&qs[1..], &truth[1..]) < 1e-6, "ekf {}", max_err(&qs[1..], &truth[1..]));
        // The nominal interval misses the gaps: an error of the order of |w| * sum(dt - ts).
        let mut md = Madgwick::new(0.004, 0.0, q0).unwrap();
        let fixed = run(&mut md, &g, &a, None).unwrap();
        assert!(max_err(&fixed[1..], &truth[1..]) > 0.5);
        let mut md = Madgwick::new(0.004, 0.0, q0).unwrap();
        let qs = run_dt(&mut md, &g, &a, None, Some(&dt)).unwrap();
        assert!(max_err(&qs[1..], &truth[1..]) < 1e-9, "madgwick {}", max_err(&qs[1..], &truth[1..]));
        // Bad intervals are refused by index before any step.
        let mut bad = dt.clone();
        bad[7] = -0.004;
        match run_dt(&mut Mahony::new(0.004, 1.0, 0.3, q0).unwrap(), &g, &a, None, Some(&bad)) {
            Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, "dt[7]"),
            e => panic!("{e:?}"),
        }
        assert!(matches!(run_dt(&mut Mahony::new(0.004, 1.0, 0.3, q0).unwrap(), &g, &a, None, Some(&dt[1..])), Err(Error::Shape { .. })));
    }

    #[test]
    fn bad_inputs_are_typed() {
        assert!(matches!(Ekf::new(0.01, Some([1.0, 0.1, 0.0, 0.0]), EkfOptions::default()), Err(Error::InvalidParameter { .. })));
        assert!(matches!(Ekf::new(0.0, None, EkfOptions::default()), Err(Error::InvalidParameter { .. })));
        let mut e = Ekf::new(0.01, None, EkfOptions::default()).unwrap();
        assert!(matches!(e.step(&[0.0; 3], &[0.0; 3], None), Err(Error::Calibration { .. })));
        assert!(matches!(e.step(&[f64::NAN, 0.0, 0.0], &[0.0, 0.0, 1.0], None), Err(Error::NonFinite { .. })));
    }
}
