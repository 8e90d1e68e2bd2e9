//! Sensor models with the thesis' error models, so calibrations can be checked against truth.
//!
//! Every three-axis sensor is `raw = K x + o + n`, then saturated to `+-range` and quantised to
//! `lsb`, where `x` is the true quantity (after an optional first-order low-pass standing for the
//! chip's digital low-pass filter), `n` white Gaussian noise (standard deviation per sample, output
//! units) plus an optional bias random walk. `K` and `o` come from the thesis' models:
//!
//! - accelerometer, eq 3.1 `a_f = T S (a_n - b)` is the correction, so the raw reading is
//!   `a_n = (T S)^-1 a + b` \[g\], with `T = [[1,0,0],[Txy,1,0],[Txz,Tyz,1]]`, `S = diag(s)`; the
//!   defaults are the thesis' fitted values (THESIS §2), so an exact calibration returns them;
//! - gyro, eq 3.2 `Y_g - B_g = T_g M_g S_g U_g`: `raw = T_g M_g S_g w + B_g` [rad/s] with
//!   `T_g` unit lower-triangular (non-orthogonality), `M_g` the ZYX rotation of three small
//!   misalignment angles, `S_g` the scale factors;
//! - magnetometer, eq 3.6 `H = A h + b + E` \[uT\] with `A = S M A_s` (scale, non-orthogonality,
//!   soft iron) and `b` (hard iron + offset; the default is the thesis' fitted b).
//!
//! Rotor imbalance adds to the accelerometer, per rotor `i`, a vector rotating with the rotor
//! angle `theta_i` (integrated rotor speed, spin sign included):
//! `a_vib,i = A_i (w_i / w_ref)^2 sum_k h_k [cos k theta_i, sin k theta_i, a_z [k = 1] cos theta_i]`
//! \[g\]: the centrifugal force of an imbalance grows with the square of the speed; `h_1 = 1`,
//! higher entries are the harmonics (misalignment, looseness, blade passing). The amplitudes are
//! accelerations at the IMU (the frame's transmissibility folded in), not rigid-body forces.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};

pub type Mat3 = [[f64; 3]; 3];

/// One standard normal draw.
#[inline]
pub fn randn<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
}

pub const I3: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

#[inline]
pub fn matvec(m: &Mat3, v: &[f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

pub fn matmul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// Inverse of a 3x3 matrix by cofactors; `Degenerate` when it is (numerically) singular.
pub fn inv3(m: &Mat3) -> Result<Mat3> {
    let c = |i: usize, j: usize| {
        let (r0, r1) = ((i + 1) % 3, (i + 2) % 3);
        let (c0, c1) = ((j + 1) % 3, (j + 2) % 3);
        m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    let scale = m.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    if !(det.is_finite() && det.abs() > 1e-12 * scale.powi(3)) {
        return Err(Error::Degenerate { reason: "sensor error matrix is singular".into(), coverage: 0.0 });
    }
    let mut inv = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            inv[j][i] = c(i, j) / det;
        }
    }
    Ok(inv)
}

/// ZYX rotation matrix of the angles (roll, pitch, yaw) \[rad\].
pub fn rot_zyx(a: &[f64; 3]) -> Mat3 {
    let (sr, cr) = a[0].sin_cos();
    let (sp, cp) = a[1].sin_cos();
    let (sy, cy) = a[2].sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// `T = [[1,0,0],[t0,1,0],[t1,t2,1]]` (the order Txy, Txz, Tyz of eq 3.1).
pub fn lower_unit(t: &[f64; 3]) -> Mat3 {
    [[1.0, 0.0, 0.0], [t[0], 1.0, 0.0], [t[1], t[2], 1.0]]
}

fn diag(s: &[f64; 3]) -> Mat3 {
    [[s[0], 0.0, 0.0], [0.0, s[1], 0.0], [0.0, 0.0, s[2]]]
}

/// One three-axis sensor chain `raw = quantise(saturate(K x + o + n))`.
#[derive(Debug, Clone, PartialEq)]
pub struct Triad {
    /// Forward error matrix `K` (raw units per true unit).
    pub matrix: Mat3,
    /// Offset `o` (raw units).
    pub offset: [f64; 3],
    /// White-noise standard deviation per sample (raw units).
    pub noise: [f64; 3],
    /// Bias random-walk intensity (raw units / sqrt(s)); 0 = constant offset.
    pub bias_walk: f64,
    /// Quantisation step (raw units); 0 = none.
    pub lsb: f64,
    /// Saturation `|raw| <= range`; infinity = none.
    pub range: f64,
    /// Cut-off of the first-order low-pass on the true signal (Hz); None = none.
    pub lowpass_hz: Option<f64>,
}

impl Triad {
    /// An ideal sensor.
    pub fn ideal() -> Triad {
        Triad { matrix: I3, offset: [0.0; 3], noise: [0.0; 3], bias_walk: 0.0, lsb: 0.0, range: f64::INFINITY, lowpass_hz: None }
    }

    /// Accelerometer from the eq 3.1 correction parameters: `K = (T S)^-1`, `o = b` \[g\].
    pub fn accel_eq31(b: [f64; 3], s: [f64; 3], t: [f64; 3]) -> Result<Triad> {
        let k = inv3(&matmul(&lower_unit(&t), &diag(&s)))?;
        Ok(Triad { matrix: k, offset: b, ..Triad::ideal() })
    }

    /// Gyro from eq 3.2: `K = T_g M_g S_g`, `o = B_g` [rad/s].
    pub fn gyro_eq32(bias: [f64; 3], scale: [f64; 3], nonorth: [f64; 3], misalign: [f64; 3]) -> Triad {
        let k = matmul(&matmul(&lower_unit(&nonorth), &rot_zyx(&misalign)), &diag(&scale));
        Triad { matrix: k, offset: bias, ..Triad::ideal() }
    }

    /// Magnetometer from eq 3.6: `K = A`, `o = b` \[uT\].
    pub fn mag_eq36(a: Mat3, b: [f64; 3]) -> Triad {
        Triad { matrix: a, offset: b, ..Triad::ideal() }
    }

    pub fn validate(&self, name: &str) -> Result<()> {
        let fin = self.matrix.iter().flatten().chain(self.offset.iter()).all(|v| v.is_finite());
        if !fin {
            return Err(Error::invalid(&format!("{name}.matrix/offset"), "non-finite", "must be finite"));
        }
        inv3(&self.matrix).map_err(|_| Error::invalid(&format!("{name}.matrix"), "singular", "must be invertible"))?;
        for v in self.noise.iter().chain([self.bias_walk, self.lsb].iter()) {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(Error::invalid(&format!("{name}.noise/bias_walk/lsb"), v, "must be finite and >= 0"));
            }
        }
        if !(self.range > 0.0) {
            return Err(Error::invalid(&format!("{name}.range"), self.range, "must be > 0 (infinity for none)"));
        }
        if let Some(f) = self.lowpass_hz {
            if !(f.is_finite() && f > 0.0) {
                return Err(Error::invalid(&format!("{name}.lowpass_hz"), f, "must be finite and > 0"));
            }
        }
        Ok(())
    }

    /// Applies error model, noise, saturation and quantisation to the (filtered) true value.
    pub fn read<R: Rng>(&self, x: &[f64; 3], walk: &[f64; 3], rng: &mut R) -> [f64; 3] {
        let kx = matvec(&self.matrix, x);
        let mut out = [0.0; 3];
        for j in 0..3 {
            let n: f64 = if self.noise[j] > 0.0 { self.noise[j] * randn(rng) } else { 0.0 };
            let mut v = (kx[j] + self.offset[j] + walk[j] + n).clamp(-self.range, self.range);
            if self.lsb > 0.0 {
                v = (v / self.lsb).round() * self.lsb;
            }
            out[j] = v;
        }
        out
    }
}

/// Rotor-imbalance vibration seen by the accelerometer (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct Vibration {
    /// 1x radial amplitude of each rotor at `w_ref` \[g\].
    pub amplitude: [f64; 4],
    /// Reference rotor speed of the amplitudes [rad/s] (default: hover).
    pub w_ref: f64,
    /// Relative amplitudes of the orders 1, 2, 3, ... (`harmonics[0]` is the 1x order).
    pub harmonics: Vec<f64>,
    /// Axial (body z) component of the 1x order, relative to the radial one.
    pub axial: f64,
    /// Phase of each rotor's imbalance at t = 0 \[rad\].
    pub phase: [f64; 4],
}

impl Vibration {
    pub fn none() -> Vibration {
        Vibration { amplitude: [0.0; 4], w_ref: 1.0, harmonics: vec![1.0], axial: 0.0, phase: [0.0; 4] }
    }

    /// Motor + propeller imbalance as balanced in the thesis (Table "after", THESIS §4) \[g\].
    pub const AFTER: [f64; 4] = [1.09, 0.89, 1.28, 1.12];
    /// Motor + propeller imbalance before balancing (Table "before") \[g\].
    pub const BEFORE: [f64; 4] = [1.99, 1.89, 1.78, 1.92];

    pub fn with_amplitudes(amplitude: [f64; 4], w_ref: f64) -> Vibration {
        Vibration { amplitude, w_ref, harmonics: vec![1.0, 0.3, 0.1], axial: 0.5, phase: [0.0, 1.3, 2.6, 4.1] }
    }

    pub fn validate(&self) -> Result<()> {
        let ok = self.amplitude.iter().chain(self.harmonics.iter()).chain([self.axial].iter()).all(|v| v.is_finite() && *v >= 0.0)
            && self.phase.iter().all(|v| v.is_finite());
        if !ok {
            return Err(Error::invalid("vibration", "amplitudes/harmonics/axial", "must be finite and >= 0"));
        }
        if !(self.w_ref.is_finite() && self.w_ref > 0.0) {
            return Err(Error::invalid("vibration.w_ref", self.w_ref, "must be finite and > 0"));
        }
        if self.harmonics.len() > 32 {
            return Err(Error::invalid("vibration.harmonics", self.harmonics.len(), "at most 32 orders"));
        }
        Ok(())
    }

    /// Vibration acceleration \[g\] for rotor speeds `w` and rotor angles `theta`.
    pub fn accel(&self, w: &[f64; 4], theta: &[f64; 4]) -> [f64; 3] {
        let mut a = [0.0; 3];
        for i in 0..4 {
            if self.amplitude[i] == 0.0 {
                continue;
            }
            let s = self.amplitude[i] * (w[i] / self.w_ref).powi(2);
            for (k, hk) in self.harmonics.iter().enumerate() {
                let (sn, cs) = (((k + 1) as f64) * theta[i] + self.phase[i]).sin_cos();
                a[0] += s * hk * cs;
                a[1] += s * hk * sn;
                if k == 0 {
                    a[2] += s * self.axial * cs;
                }
            }
        }
        a
    }
}

/// The aircraft's sensors.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSuite {
    /// Gyro [rad/s].
    pub gyro: Triad,
    /// Accelerometer \[g\].
    pub acc: Triad,
    /// Magnetometer \[uT\] (None: not fitted).
    pub mag: Option<Triad>,
    /// Earth field in the world frame (x north, z up) \[uT\].
    pub field: [f64; 3],
    pub vibration: Vibration,
    /// Sample rate of the IMU \[Hz\]; a multiple of it must be the integration rate.
    pub fs: f64,
}

impl SensorSuite {
    /// The thesis aircraft's sensors (THESIS §10: MPU6050 at +-8 g and 500 deg/s with its 43 Hz
    /// low-pass, HMC5883L) with error models that calibration should recover:
    /// - accelerometer: the thesis' fitted eq 3.1 values `T = (-0.0156, 0.0531, 0.0034)`,
    ///   `S = (1.0064, 0.9969, 0.9937)`, `b = (0.0009, -0.0052, 0.0136)` g; noise 3.3e-3 g
    ///   (400 ug/sqrt(Hz) over the filter's noise bandwidth), lsb 1/4096 g, range 8 g;
    /// - gyro: bias (0.02, -0.015, 0.01) rad/s, scale (1.012, 0.993, 1.006), non-orthogonality
    ///   (0.004, -0.003, 0.002), misalignment (0.003, -0.002, 0.004) rad (chosen, of the size
    ///   datasheets allow); noise 7e-4 rad/s (0.005 deg/s/sqrt(Hz)), lsb (1/65.5) deg/s,
    ///   range 500 deg/s;
    /// - magnetometer: hard iron the thesis' fitted b = (-84.4699, -37.8363, -7.3886) uT, a soft
    ///   iron/scale matrix with a few percent of distortion (chosen), noise 0.2 uT, lsb 100/820 uT
    ///   (1.9 Ga range), field (28, 0, -35) uT (norm 44.8 uT, inclination 51 deg);
    /// - vibration: the balanced motor + propeller levels (`Vibration::AFTER`) at hover speed.
    pub fn thesis(hover_speed: f64) -> SensorSuite {
        let mut acc = Triad::accel_eq31([0.0009, -0.0052, 0.0136], [1.0064, 0.9969, 0.9937], [-0.0156, 0.0531, 0.0034])
            .unwrap_or_else(|_| Triad::ideal());
        acc.noise = [3.3e-3; 3];
        acc.lsb = 1.0 / 4096.0;
        acc.range = 8.0;
        acc.lowpass_hz = Some(43.0);
        let mut gyro = Triad::gyro_eq32([0.02, -0.015, 0.01], [1.012, 0.993, 1.006], [0.004, -0.003, 0.002], [0.003, -0.002, 0.004]);
        gyro.noise = [7e-4; 3];
        gyro.lsb = (1.0 / 65.5f64).to_radians();
        gyro.range = 500f64.to_radians();
        gyro.lowpass_hz = Some(43.0);
        let mut mag = Triad::mag_eq36([[1.06, 0.03, -0.02], [0.025, 0.96, 0.015], [-0.018, 0.012, 1.03]], [-84.4699, -37.8363, -7.3886]);
        mag.noise = [0.2; 3];
        mag.lsb = 100.0 / 820.0;
        mag.range = 190.0;
        SensorSuite {
            gyro,
            acc,
            mag: Some(mag),
            field: [28.0, 0.0, -35.0],
            vibration: Vibration::with_amplitudes(Vibration::AFTER, hover_speed),
            fs: 250.0,
        }
    }

    /// Error-free, noise-free sensors without vibration.
    pub fn ideal() -> SensorSuite {
        SensorSuite {
            gyro: Triad::ideal(),
            acc: Triad::ideal(),
            mag: Some(Triad::ideal()),
            field: [28.0, 0.0, -35.0],
            vibration: Vibration::none(),
            fs: 250.0,
        }
    }

    pub fn validate(&self) -> Result<()> {
        self.gyro.validate("gyro")?;
        self.acc.validate("acc")?;
        if let Some(m) = &self.mag {
            m.validate("mag")?;
        }
        if !self.field.iter().all(|v| v.is_finite()) {
            return Err(Error::invalid("field", "non-finite", "must be finite"));
        }
        self.vibration.validate()?;
        if !(self.fs.is_finite() && self.fs > 0.0) {
            return Err(Error::invalid("fs", self.fs, "must be finite and > 0"));
        }
        Ok(())
    }
}

/// Dynamic state of the sensors: low-pass states, bias walks, rotor angles.
#[derive(Debug, Clone)]
pub struct SensorState {
    gyro_lp: [f64; 3],
    acc_lp: [f64; 3],
    gyro_walk: [f64; 3],
    acc_walk: [f64; 3],
    /// Rotor angles \[rad\].
    pub theta: [f64; 4],
    started: bool,
}

impl SensorState {
    pub fn new() -> SensorState {
        SensorState { gyro_lp: [0.0; 3], acc_lp: [0.0; 3], gyro_walk: [0.0; 3], acc_walk: [0.0; 3], theta: [0.0; 4], started: false }
    }

    /// Advances the continuous parts by `dt` \[s\]: rotor angles (trapezoid of the speeds before
    /// and after the step), the low-pass filters on the true rate `omega` [rad/s] and specific
    /// force + vibration `f` \[g\], the bias random walks.
    // One argument per physical input of the sensor model; a struct would only rename them.
    #[allow(clippy::too_many_arguments)]
    pub fn advance<R: Rng>(
        &mut self,
        s: &SensorSuite,
        dt: f64,
        w_before: &[f64; 4],
        w_after: &[f64; 4],
        omega: &[f64; 3],
        f: &[f64; 3],
        rng: &mut R,
    ) {
        for i in 0..4 {
            self.theta[i] += super::ROTOR_SPIN[i] * 0.5 * (w_before[i] + w_after[i]) * dt;
            // Keep the angle bounded so the phase keeps its precision over long runs.
            if self.theta[i].abs() > 1e6 {
                self.theta[i] %= std::f64::consts::TAU;
            }
        }
        let vib = s.vibration.accel(w_after, &self.theta);
        let a = [f[0] + vib[0], f[1] + vib[1], f[2] + vib[2]];
        if !self.started {
            self.gyro_lp = *omega;
            self.acc_lp = a;
            self.started = true;
        } else {
            // First-order low-pass y += alpha (x - y), alpha = dt / (RC + dt), RC = 1 / (2 pi fc).
            let alpha = |fc: Option<f64>| fc.map(|f| dt / (1.0 / (std::f64::consts::TAU * f) + dt)).unwrap_or(1.0);
            let (ag, aa) = (alpha(s.gyro.lowpass_hz), alpha(s.acc.lowpass_hz));
            for j in 0..3 {
                self.gyro_lp[j] += ag * (omega[j] - self.gyro_lp[j]);
                self.acc_lp[j] += aa * (a[j] - self.acc_lp[j]);
            }
        }
        for (walk, t) in [(&mut self.gyro_walk, &s.gyro), (&mut self.acc_walk, &s.acc)] {
            if t.bias_walk > 0.0 {
                for w in walk.iter_mut() {
                    let n: f64 = randn(rng);
                    *w += t.bias_walk * dt.sqrt() * n;
                }
            }
        }
    }

    /// Samples the gyro [rad/s], accelerometer \[g\] and magnetometer \[uT\]; `q` is the attitude.
    pub fn sample<R: Rng>(&self, s: &SensorSuite, q: &crate::filters::quat::Quat, rng: &mut R) -> ([f64; 3], [f64; 3], Option<[f64; 3]>) {
        let g = s.gyro.read(&self.gyro_lp, &self.gyro_walk, rng);
        let a = s.acc.read(&self.acc_lp, &self.acc_walk, rng);
        let m = s.mag.as_ref().map(|t| {
            let hb = crate::filters::quat::rotate_inv(q, &s.field);
            t.read(&hb, &[0.0; 3], rng)
        });
        (g, a, m)
    }
}

impl Default for SensorState {
    fn default() -> Self {
        SensorState::new()
    }
}
