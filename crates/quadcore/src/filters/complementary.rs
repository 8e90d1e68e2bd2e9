//! The complementary filter as flown (THESIS eq 5.2, 3.24-3.31) with optional first-order
//! pre-filters.
//!
//! Accelerometer angles (rad): `roll_acc = atan(ay / sqrt(ax^2 + az^2))`,
//! `pitch_acc = atan(-ax / sqrt(ay^2 + az^2))`. The state starts at the accelerometer angles
//! of sample 0; for k >= 1, `angle_k = beta (angle_(k-1) + gyro_k ts) + (1 - beta) acc_angle_k`,
//! roll from gyro x and pitch from gyro y (small-angle, as flown), `beta = tau / (ts + tau)`.

use crate::error::{check_positive, Error, Result};

/// First-order low-pass `y_k = y_(k-1) + alpha (x_k - y_(k-1))`, `alpha = ts / (RC + ts)`,
/// `RC = 1 / (2 pi fc)`; starts at `y_0 = x_0`.
#[derive(Debug, Clone, Copy)]
pub struct LowPass {
    alpha: f64,
    y: [f64; 3],
    started: bool,
}

impl LowPass {
    pub fn new(cutoff_hz: f64, ts: f64) -> Result<LowPass> {
        check_positive("cutoff", cutoff_hz)?;
        check_positive("ts", ts)?;
        let rc = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz);
        Ok(LowPass { alpha: ts / (rc + ts), y: [0.0; 3], started: false })
    }

    #[inline]
    pub fn step(&mut self, x: &[f64; 3]) -> [f64; 3] {
        if !self.started {
            self.y = *x;
            self.started = true;
        } else {
            for j in 0..3 {
                self.y[j] += self.alpha * (x[j] - self.y[j]);
            }
        }
        self.y
    }
}

/// First-order high-pass `y_k = gamma (y_(k-1) + x_k - x_(k-1))`, `gamma = RC / (RC + ts)`,
/// from rest (`x_(-1) = y_(-1) = 0`, so `y_0 = gamma x_0`).
#[derive(Debug, Clone, Copy)]
pub struct HighPass {
    gamma: f64,
    y: [f64; 3],
    x: [f64; 3],
}

impl HighPass {
    pub fn new(cutoff_hz: f64, ts: f64) -> Result<HighPass> {
        check_positive("cutoff", cutoff_hz)?;
        check_positive("ts", ts)?;
        let rc = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz);
        Ok(HighPass { gamma: rc / (rc + ts), y: [0.0; 3], x: [0.0; 3] })
    }

    #[inline]
    pub fn step(&mut self, x: &[f64; 3]) -> [f64; 3] {
        for j in 0..3 {
            self.y[j] = self.gamma * (self.y[j] + x[j] - self.x[j]);
        }
        self.x = *x;
        self.y
    }
}

/// Options of the complementary filter.
#[derive(Debug, Clone, Copy, Default)]
pub struct ComplementaryOptions {
    /// Low-pass cut-off (Hz) on the accelerometer (the thesis flew 5 Hz).
    pub acc_lowpass: Option<f64>,
    /// Low-pass cut-off (Hz) on the gyro (the thesis flew 45 Hz).
    pub gyro_lowpass: Option<f64>,
    /// High-pass cut-off (Hz) on the gyro.
    pub gyro_highpass: Option<f64>,
}

/// Accelerometer roll and pitch as flown (rad).
#[inline]
pub fn acc_angles(a: &[f64; 3]) -> [f64; 2] {
    let roll = (a[1] / (a[0] * a[0] + a[2] * a[2]).sqrt()).atan();
    let pitch = (-a[0] / (a[1] * a[1] + a[2] * a[2]).sqrt()).atan();
    [roll, pitch]
}

/// Streaming complementary filter.
#[derive(Debug, Clone)]
pub struct Complementary {
    pub ts: f64,
    pub beta: f64,
    angle: [f64; 2],
    started: bool,
    acc_lp: Option<LowPass>,
    gyro_lp: Option<LowPass>,
    gyro_hp: Option<HighPass>,
}

impl Complementary {
    /// `beta` in [0, 1] (1 = gyro only).
    pub fn new(ts: f64, beta: f64, opts: &ComplementaryOptions) -> Result<Complementary> {
        check_positive("ts", ts)?;
        if !(0.0..=1.0).contains(&beta) {
            return Err(Error::invalid("beta", beta, "must be in [0, 1]"));
        }
        let acc_lp = opts.acc_lowpass.map(|f| LowPass::new(f, ts)).transpose()?;
        let gyro_lp = opts.gyro_lowpass.map(|f| LowPass::new(f, ts)).transpose()?;
        let gyro_hp = opts.gyro_highpass.map(|f| HighPass::new(f, ts)).transpose()?;
        for (name, f) in [("acc_lowpass", opts.acc_lowpass), ("gyro_lowpass", opts.gyro_lowpass), ("gyro_highpass", opts.gyro_highpass)] {
            if let Some(f) = f {
                if f >= 0.5 / ts {
                    return Err(Error::invalid(name, f, "must be below the Nyquist frequency 1 / (2 ts)"));
                }
            }
        }
        Ok(Complementary { ts, beta, angle: [0.0; 2], started: false, acc_lp, gyro_lp, gyro_hp })
    }

    /// `beta = tau / (ts + tau)` (eq 5.2), `tau` in s.
    pub fn beta_from_tau(tau: f64, ts: f64) -> Result<f64> {
        check_positive("tau", tau)?;
        check_positive("ts", ts)?;
        Ok(tau / (ts + tau))
    }

    /// One sample: gyro (rad/s) and accelerometer (any unit); returns `[roll, pitch]` (rad).
    pub fn step(&mut self, gyro: &[f64; 3], acc: &[f64; 3]) -> Result<[f64; 2]> {
        if gyro.iter().chain(acc.iter()).any(|v| !v.is_finite()) {
            return Err(Error::NonFinite { channel: "gyro/acc sample".into(), index: 0, count: 1 });
        }
        let a = match &mut self.acc_lp {
            Some(f) => f.step(acc),
            None => *acc,
        };
        let aa = acc_angles(&a);
        if !(aa[0].is_finite() && aa[1].is_finite()) {
            return Err(Error::Calibration { reason: "accelerometer sample with zero norm: roll/pitch undefined".into() });
        }
        Ok(self.fuse(gyro, &aa))
    }

    /// Gyro pre-filters and the recursion of eq 5.2, given the accelerometer angles.
    #[inline]
    fn fuse(&mut self, gyro: &[f64; 3], aa: &[f64; 2]) -> [f64; 2] {
        let mut g = *gyro;
        if let Some(f) = &mut self.gyro_lp {
            g = f.step(&g);
        }
        if let Some(f) = &mut self.gyro_hp {
            g = f.step(&g);
        }
        if !self.started {
            self.angle = *aa;
            self.started = true;
        } else {
            let b = self.beta;
            self.angle[0] = b * (self.angle[0] + g[0] * self.ts) + (1.0 - b) * aa[0];
            self.angle[1] = b * (self.angle[1] + g[1] * self.ts) + (1.0 - b) * aa[1];
        }
        self.angle
    }
}

/// The array form: one [`Complementary`] stepped over all samples (so both agree exactly).
pub fn complementary(gyro: &[[f64; 3]], acc: &[[f64; 3]], ts: f64, beta: f64, opts: &ComplementaryOptions) -> Result<Vec<[f64; 2]>> {
    if gyro.len() != acc.len() {
        return Err(Error::shape("gyro vs acc samples", acc.len(), gyro.len()));
    }
    let mut f = Complementary::new(ts, beta, opts)?;
    if f.acc_lp.is_some() {
        let mut out = Vec::with_capacity(gyro.len());
        for (k, (g, a)) in gyro.iter().zip(acc).enumerate() {
            out.push(f.step(g, a).map_err(|e| match e {
                Error::NonFinite { channel, count, .. } => Error::NonFinite { channel, index: k, count },
                Error::Calibration { reason } => Error::Calibration { reason: format!("sample {k}: {reason}") },
                o => o,
            })?);
        }
        return Ok(out);
    }
    // Without an accelerometer pre-filter the accelerometer angles of the samples are
    // independent: computed in parallel with the same function as `step`, then the serial
    // recursion (bit-identical to stepping).
    for (name, x) in [("gyro", gyro), ("acc", acc)] {
        if let Some(k) = x.iter().position(|v| !(v[0].is_finite() && v[1].is_finite() && v[2].is_finite())) {
            let count = x.iter().flat_map(|v| v.iter()).filter(|v| !v.is_finite()).count();
            return Err(Error::NonFinite { channel: name.into(), index: k, count });
        }
    }
    use rayon::prelude::*;
    let aa: Vec<[f64; 2]> = acc.par_iter().with_min_len(4096).map(acc_angles).collect();
    if let Some(k) = aa.iter().position(|v| !(v[0].is_finite() && v[1].is_finite())) {
        return Err(Error::Calibration { reason: format!("sample {k}: accelerometer sample with zero norm: roll/pitch undefined") });
    }
    Ok(gyro.iter().zip(&aa).map(|(g, a)| f.fuse(g, a)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn static_tilt_gives_acc_angles_and_recursion_is_exact() {
        let (r, p) = (0.2f64, -0.3f64);
        let acc = [-p.sin(), p.cos() * r.sin(), p.cos() * r.cos()];
        let n = 50;
        let out = complementary(&vec![[0.0; 3]; n], &vec![acc; n], 0.004, 0.973, &Default::default()).unwrap();
        let aa = acc_angles(&acc);
        for o in &out {
            assert!((o[0] - aa[0]).abs() < 1e-14 && (o[1] - aa[1]).abs() < 1e-14);
        }
        // Pitch as flown is exact; with zero pitch the roll formula is exact too.
        assert!((aa[1] - p).abs() < 1e-12);
        let flat = [0.0, r.sin(), r.cos()];
        assert!((acc_angles(&flat)[0] - r).abs() < 1e-12);
    }

    #[test]
    fn gyro_only_integrates() {
        let n = 100;
        let out = complementary(&vec![[0.1, -0.2, 0.0]; n], &vec![[0.0, 0.0, 1.0]; n], 0.01, 1.0, &Default::default()).unwrap();
        assert!((out[n - 1][0] - 0.1 * 0.01 * 99.0).abs() < 1e-12);
        assert!((out[n - 1][1] + 0.2 * 0.01 * 99.0).abs() < 1e-12);
    }
}
