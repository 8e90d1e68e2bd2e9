//! Replica of the thesis' flight software (THESIS §10, §3, §7), one loop every `ts` (250 Hz):
//! read sensors, apply the stored calibrations, low-pass, complementary filter (eq 5.2), cascade
//! per axis (angle P `C1`, rate PID `C2` of eq 4.25 via [`crate::sim::Pid`]), excitation added at
//! the rate controller's output, throttle (fixed or altitude hold), X mixer with the sign pattern
//! of eq 4.9, PWM limits.
//!
//! Units as in the firmware: angles in deg, rates in deg/s, controller outputs in microseconds
//! of PWM, so the thesis' gains apply unchanged.

use crate::error::{Error, Result};
use crate::filters::complementary::{Complementary, ComplementaryOptions, LowPass};
use crate::sim::{CascadeGains, Pid};

use super::sensors::{matvec, Mat3};
use super::{MIX_PITCH, MIX_ROLL, MIX_YAW};

/// Altitude hold: `thr = hover_pwm + kp e + ki sum(e) ts - kd v_est` \[us\], `e = z_ref - z_est`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AltitudeHold {
    /// [us/m]
    pub kp: f64,
    /// [us/(m s)]
    pub ki: f64,
    /// [us/(m/s)]
    pub kd: f64,
    /// Observer natural frequency of the baro/accelerometer fusion [rad/s].
    pub observer_omega: f64,
}

impl Default for AltitudeHold {
    /// Gains for the thesis aircraft: thrust slope `8 kT w0 k_pwm / m = 0.044 m/s^2 per us`,
    /// so kp = 60 us/m gives 1.6 rad/s, kd = 80 us/(m/s) a damping ratio near 1.
    fn default() -> Self {
        AltitudeHold { kp: 60.0, ki: 10.0, kd: 80.0, observer_omega: 2.0 }
    }
}

/// Configuration of the flight software.
#[derive(Debug, Clone, PartialEq)]
pub struct FswConfig {
    /// Loop period \[s\] (0.004: 250 Hz).
    pub ts: f64,
    /// Cascade gains per axis (roll, pitch, yaw), continuous form.
    pub gains: [CascadeGains; 3],
    /// Complementary filter coefficient (eq 5.2; the thesis flew 0.973).
    pub beta: f64,
    /// Accelerometer / gyro low-pass cut-offs \[Hz\] (5 and 45 as flown).
    pub acc_lowpass: Option<f64>,
    pub gyro_lowpass: Option<f64>,
    /// Derivative low-pass of the rate PIDs \[Hz\].
    pub d_cutoff_hz: Option<f64>,
    /// Rate set-point limit [deg/s].
    pub rate_limit: f64,
    /// Rate PID output limit \[us\] (the thesis' saturation 400).
    pub u_limit: f64,
    /// PWM limits \[us\].
    pub pwm_min: f64,
    pub pwm_max: f64,
    /// Feed-forward hover throttle \[us\].
    pub hover_pwm: f64,
    /// Accelerometer correction eq 3.1 `(b, s, t)`: `a_f = T S (a - b)`.
    pub acc_correction: Option<([f64; 3], [f64; 3], [f64; 3])>,
    /// Gyro correction `w = K (raw - bias)`: `(K, bias)`.
    pub gyro_correction: Option<(Mat3, [f64; 3])>,
    /// Magnetometer correction `h = M (raw - b)`: `(M, b)`; heading from the compass only then.
    pub mag_correction: Option<(Mat3, [f64; 3])>,
    pub altitude: Option<AltitudeHold>,
}

/// Identification-phase gains (THESIS §7, Figure 5.47): C1 Kp = 5.0, C2 = (1.3, 0.01, 0.025);
/// the thesis gives no yaw gains: (2.0; 0.5, 0.05, 0) are chosen for the thesis aircraft, whose
/// yaw authority per microsecond is 2.4 times its roll authority.
pub fn thesis_id_gains() -> [CascadeGains; 3] {
    let rp = CascadeGains { c1_kp: 5.0, c2_kp: 1.3, c2_ki: 0.01, c2_kd: 0.025 };
    [rp, rp, CascadeGains { c1_kp: 2.0, c2_kp: 0.5, c2_ki: 0.05, c2_kd: 0.0 }]
}

/// Gains flown after tuning (THESIS Table 5.18, trimmed): C1 Kp = 3.0, C2 = (0.55, 0.045, 0.01).
pub fn thesis_flown_gains() -> [CascadeGains; 3] {
    let rp = CascadeGains { c1_kp: 3.0, c2_kp: 0.55, c2_ki: 0.045, c2_kd: 0.01 };
    [rp, rp, CascadeGains { c1_kp: 2.0, c2_kp: 0.5, c2_ki: 0.05, c2_kd: 0.0 }]
}

impl FswConfig {
    /// The thesis' firmware settings with the given gains and hover throttle.
    pub fn thesis(gains: [CascadeGains; 3], hover_pwm: f64) -> FswConfig {
        FswConfig {
            ts: 0.004,
            gains,
            beta: 0.973,
            acc_lowpass: Some(5.0),
            gyro_lowpass: Some(45.0),
            d_cutoff_hz: None,
            rate_limit: 250.0,
            u_limit: 400.0,
            pwm_min: 1000.0,
            pwm_max: 2000.0,
            hover_pwm,
            acc_correction: None,
            gyro_correction: None,
            mag_correction: None,
            altitude: None,
        }
    }

    pub fn validate(&self) -> Result<()> {
        crate::error::check_positive("fsw.ts", self.ts)?;
        if !(0.0..=1.0).contains(&self.beta) {
            return Err(Error::invalid("beta", self.beta, "must be in [0, 1]"));
        }
        crate::error::check_positive("rate_limit", self.rate_limit)?;
        crate::error::check_positive("u_limit", self.u_limit)?;
        if !(self.pwm_min.is_finite() && self.pwm_max.is_finite() && self.pwm_min < self.pwm_max) {
            return Err(Error::invalid("pwm_min", self.pwm_min, "must be finite and below pwm_max"));
        }
        if !self.hover_pwm.is_finite() {
            return Err(Error::invalid("hover_pwm", self.hover_pwm, "must be finite"));
        }
        for g in &self.gains {
            for (n, v) in [("c1_kp", g.c1_kp), ("c2_kp", g.c2_kp), ("c2_ki", g.c2_ki), ("c2_kd", g.c2_kd)] {
                if !v.is_finite() {
                    return Err(Error::invalid(n, v, "must be finite"));
                }
            }
        }
        if let Some(a) = &self.altitude {
            for v in [a.kp, a.ki, a.kd] {
                if !v.is_finite() {
                    return Err(Error::invalid("altitude gains", v, "must be finite"));
                }
            }
            crate::error::check_positive("observer_omega", a.observer_omega)?;
        }
        Ok(())
    }
}

/// One loop's measurements and commands.
#[derive(Debug, Clone, Copy)]
pub struct FswInput {
    /// Gyro [rad/s], accelerometer \[g\], magnetometer \[uT\] as read (raw).
    pub gyro: [f64; 3],
    pub acc: [f64; 3],
    pub mag: Option<[f64; 3]>,
    /// Barometric altitude \[m\].
    pub baro: Option<f64>,
    /// Angle references (roll, pitch, yaw) \[deg\].
    pub reference: [f64; 3],
    /// Throttle \[us\] without altitude hold; altitude reference \[m\] with it.
    pub throttle_or_z: f64,
    /// Added to the rate controllers' outputs \[us\].
    pub excitation: [f64; 3],
}

/// What the loop computed (logged every loop).
#[derive(Debug, Clone, Copy, Default)]
pub struct FswOutput {
    pub pwm: [f64; 4],
    /// Estimated angles \[deg\].
    pub angle: [f64; 3],
    /// Corrected, filtered rates used by the rate loop [deg/s].
    pub rate: [f64; 3],
    /// Corrected, unfiltered gyro rates [deg/s].
    pub rate_raw: [f64; 3],
    pub rate_sp: [f64; 3],
    /// Rate PID outputs \[us\].
    pub c2: [f64; 3],
    /// Plant inputs: PID output + excitation \[us\].
    pub u: [f64; 3],
    pub throttle: f64,
    pub z_est: f64,
}

/// The running flight software.
#[derive(Debug, Clone)]
pub struct FlightSoftware {
    pub cfg: FswConfig,
    cf: Complementary,
    gyro_lp: Option<LowPass>,
    pids: [Pid; 3],
    yaw: f64,
    yaw_started: bool,
    z: f64,
    vz: f64,
    z_started: bool,
    z_int: f64,
}

fn wrap180(a: f64) -> f64 {
    let mut x = (a + 180.0) % 360.0;
    if x < 0.0 {
        x += 360.0;
    }
    x - 180.0
}

impl FlightSoftware {
    pub fn new(cfg: FswConfig) -> Result<FlightSoftware> {
        cfg.validate()?;
        let opts = ComplementaryOptions { acc_lowpass: cfg.acc_lowpass, gyro_lowpass: cfg.gyro_lowpass, gyro_highpass: None };
        let cf = Complementary::new(cfg.ts, cfg.beta, &opts)?;
        let gyro_lp = cfg.gyro_lowpass.map(|f| LowPass::new(f, cfg.ts)).transpose()?;
        let mk = |g: &CascadeGains| -> Result<Pid> {
            let mut p = Pid::new(g.c2_kp, g.c2_ki, g.c2_kd, cfg.ts)?;
            p.u_limit = Some(cfg.u_limit);
            p.d_cutoff_hz = cfg.d_cutoff_hz;
            Ok(p)
        };
        let pids = [mk(&cfg.gains[0])?, mk(&cfg.gains[1])?, mk(&cfg.gains[2])?];
        Ok(FlightSoftware { cfg, cf, gyro_lp, pids, yaw: 0.0, yaw_started: false, z: 0.0, vz: 0.0, z_started: false, z_int: 0.0 })
    }

    /// Ground alignment before take-off: runs the estimators (complementary filter, heading,
    /// gyro low-pass, altitude observer) on one loop's static readings without driving the
    /// controllers, as the firmware does while it sits disarmed.
    pub fn align(&mut self, gyro: &[f64; 3], acc: &[f64; 3], mag: Option<[f64; 3]>, baro: Option<f64>) -> Result<()> {
        let saved = self.pids.clone();
        let inp =
            FswInput { gyro: *gyro, acc: *acc, mag, baro, reference: [0.0; 3], throttle_or_z: baro.unwrap_or(0.0), excitation: [0.0; 3] };
        self.step(&inp)?;
        self.pids = saved;
        self.z_int = 0.0;
        Ok(())
    }

    /// One loop.
    pub fn step(&mut self, inp: &FswInput) -> Result<FswOutput> {
        let c = &self.cfg;
        let ts = c.ts;
        let gyro = match &c.gyro_correction {
            Some((k, b)) => matvec(k, &[inp.gyro[0] - b[0], inp.gyro[1] - b[1], inp.gyro[2] - b[2]]),
            None => inp.gyro,
        };
        let acc = match &c.acc_correction {
            Some((b, s, t)) => crate::calib::accel::apply_model(b, s, t, &inp.acc),
            None => inp.acc,
        };
        let rp = self.cf.step(&gyro, &acc)?;
        let gf = match &mut self.gyro_lp {
            Some(f) => f.step(&gyro),
            None => gyro,
        };
        let rate = [gf[0].to_degrees(), gf[1].to_degrees(), gf[2].to_degrees()];
        let (roll, pitch) = (rp[0], rp[1]);
        // Heading: gyro integration, fused with the tilt-compensated compass when calibrated.
        let mag_heading = match (&c.mag_correction, inp.mag) {
            (Some((m, b)), Some(raw)) => {
                let h = matvec(m, &[raw[0] - b[0], raw[1] - b[1], raw[2] - b[2]]);
                // Level the field with the estimated roll and pitch: h_l = Ry(pitch) Rx(roll) h.
                let (sr, cr) = roll.sin_cos();
                let (sp, cp) = pitch.sin_cos();
                let hy = cr * h[1] - sr * h[2];
                let hz1 = sr * h[1] + cr * h[2];
                let hx = cp * h[0] + sp * hz1;
                Some((-hy).atan2(hx).to_degrees())
            }
            _ => None,
        };
        if !self.yaw_started {
            self.yaw = mag_heading.unwrap_or(0.0);
            self.yaw_started = true;
        } else {
            let pred = self.yaw + rate[2] * ts;
            self.yaw = match mag_heading {
                Some(hd) => wrap180(pred + (1.0 - c.beta) * wrap180(hd - pred)),
                None => wrap180(pred),
            };
        }
        let angle = [roll.to_degrees(), pitch.to_degrees(), self.yaw];
        let mut out =
            FswOutput { angle, rate, rate_raw: [gyro[0].to_degrees(), gyro[1].to_degrees(), gyro[2].to_degrees()], ..Default::default() };
        for k in 0..3 {
            let mut e = inp.reference[k] - angle[k];
            if k == 2 {
                e = wrap180(e);
            }
            let sp = (c.gains[k].c1_kp * e).clamp(-c.rate_limit, c.rate_limit);
            out.rate_sp[k] = sp;
            out.c2[k] = self.pids[k].step(sp - rate[k]);
            out.u[k] = out.c2[k] + inp.excitation[k];
        }
        // Throttle.
        let thr = match (&c.altitude, inp.baro) {
            (Some(alt), Some(zb)) => {
                // Vertical acceleration from the corrected accelerometer and the estimated tilt:
                // a_up = g ((R f)_z - 1), (R f)_z = -sin(pitch) fx + sin(roll) cos(pitch) fy + cos(roll) cos(pitch) fz.
                let (sr, cr) = roll.sin_cos();
                let (sp, cp) = pitch.sin_cos();
                let fz = -sp * acc[0] + sr * cp * acc[1] + cr * cp * acc[2];
                let a_up = 9.81 * (fz - 1.0);
                if !self.z_started {
                    self.z = zb;
                    self.vz = 0.0;
                    self.z_started = true;
                }
                // Second-order observer z' = v + 2 zeta w e, v' = a + w^2 e (zeta = 0.7).
                let e = zb - self.z;
                let w = alt.observer_omega;
                self.z += ts * (self.vz + 1.4 * w * e);
                self.vz += ts * (a_up + w * w * e);
                let ez = inp.throttle_or_z - self.z;
                let unclamped = c.hover_pwm + alt.kp * ez + alt.ki * (self.z_int + ez * ts) - alt.kd * self.vz;
                if unclamped > c.pwm_min && unclamped < c.pwm_max {
                    self.z_int += ez * ts;
                }
                unclamped
            }
            _ => inp.throttle_or_z,
        };
        out.throttle = thr.clamp(c.pwm_min, c.pwm_max);
        out.z_est = self.z;
        for i in 0..4 {
            let p = out.throttle + MIX_ROLL[i] * out.u[0] + MIX_PITCH[i] * out.u[1] + MIX_YAW[i] * out.u[2];
            out.pwm[i] = p.clamp(c.pwm_min, c.pwm_max);
        }
        Ok(out)
    }
}
