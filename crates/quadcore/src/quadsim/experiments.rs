//! One-call experiment recipes that return named data with the truth attached.
//!
//! Each recipe returns an [`Experiment`]: `data` (what a rig or a log would record), `truth` (the
//! simulator's parameters the data should let one recover) and the `seed` it ran with. Every
//! random choice (noise, orientations, PRBS register start) follows from the seed.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::fsw::{thesis_flown_gains, thesis_id_gains, AltitudeHold, FswConfig};
use super::run::{
    check_count, count_of, product_of, simulate, Drive, Named, SimConfig, Table, Throttle, Wind, MAX_LEVELS, MAX_ORIENTATIONS, MAX_ROWS,
    MAX_TICKS,
};
use super::sensors::{inv3, randn, SensorState, SensorSuite, Vibration};
use super::{Mount, QuadParams, State};
use crate::error::{check_positive, Error, Result};
use crate::filters::quat::{self, Quat};
use crate::sim::CascadeGains;

/// Output of a recipe.
#[derive(Debug, Clone)]
pub struct Experiment {
    pub kind: &'static str,
    pub data: Named,
    pub truth: Named,
    pub seed: u64,
}

fn params_truth(t: &mut Named, p: &QuadParams) {
    t.scalar("mass", p.mass);
    t.scalar("arm", p.arm);
    t.scalar("kt", p.kt);
    t.scalar("ktau", p.ktau);
    t.vec("inertia", &p.inertia);
    t.scalar("rotor_inertia", p.rotor_inertia);
    t.scalar("motor_tau", p.motor_tau);
    t.scalar("w_max", p.w_max);
    t.scalar("pwm_zero", p.pwm_zero);
    t.scalar("pwm_full", p.pwm_full);
    t.scalar("k_pwm", p.k_pwm());
    t.scalar("g", p.g);
    t.scalar("hover_speed", p.hover_speed());
    t.scalar("hover_pwm", p.hover_pwm());
}

fn sensors_truth(t: &mut Named, s: &SensorSuite) {
    let m = |x: &[[f64; 3]; 3]| Table::from_rows(x);
    t.table("gyro_matrix", m(&s.gyro.matrix));
    t.vec("gyro_offset", &s.gyro.offset);
    t.table("acc_matrix", m(&s.acc.matrix));
    t.vec("acc_offset", &s.acc.offset);
    if let Some(mg) = &s.mag {
        t.table("mag_matrix", m(&mg.matrix));
        t.vec("mag_offset", &mg.offset);
    }
    t.vec("field", &s.field);
}

/// Options of [`prbs_identification`].
#[derive(Debug, Clone)]
pub struct PrbsOptions {
    /// 0 roll, 1 pitch, 2 yaw.
    pub axis: usize,
    /// "single_axis" (default), "ball_joint" or "free".
    pub mount: String,
    /// Rig damping [N m s/rad]; None: [`Mount::rig_damping`].
    pub damping: Option<f64>,
    pub gains: Option<[CascadeGains; 3]>,
    pub nbits: u32,
    /// Samples per PRBS bit (at 250 Hz: 8 -> dt = 0.032 s, the thesis used 0.03 s).
    pub clock: usize,
    /// PRBS amplitude \[us\].
    pub amplitude: f64,
    /// Number of PRBS periods recorded.
    pub periods: usize,
    /// Seconds of settling (excitation off) before the record.
    pub settle: f64,
    pub params: QuadParams,
    /// None: the thesis sensors.
    pub sensors: Option<SensorSuite>,
    /// Apply the true inverse gyro/accelerometer models in the firmware (a calibrated aircraft).
    pub calibrated: bool,
    pub seed: u64,
}

impl Default for PrbsOptions {
    fn default() -> Self {
        PrbsOptions {
            axis: 0,
            mount: "single_axis".into(),
            damping: None,
            gains: None,
            nbits: 9,
            clock: 8,
            amplitude: 40.0,
            periods: 2,
            settle: 1.0,
            params: QuadParams::thesis(),
            sensors: None,
            calibrated: true,
            seed: 0,
        }
    }
}

/// Inverse of the sensor error models as firmware corrections (exact calibration).
pub fn exact_corrections(s: &SensorSuite, fsw: &mut FswConfig) -> Result<()> {
    let kg = inv3(&s.gyro.matrix)?;
    fsw.gyro_correction = Some((kg, s.gyro.offset));
    // The accelerometer correction as a general matrix: a_f = K^-1 (raw - o); eq 3.1's T S is
    // lower triangular, which the firmware form (b, s, t) holds exactly.
    let ka = inv3(&s.acc.matrix)?;
    let sx = ka[0][0];
    let sy = ka[1][1];
    let sz = ka[2][2];
    let t = [ka[1][0] / sx, ka[2][0] / sx, ka[2][1] / sy];
    fsw.acc_correction = Some((s.acc.offset, [sx, sy, sz], t));
    if let Some(m) = &s.mag {
        fsw.mag_correction = Some((inv3(&m.matrix)?, m.offset));
    }
    Ok(())
}

/// Linearised rate dynamics of one axis at hover, PWM differential \[us\] to rate [deg/s]:
/// `G(s) = K / ((I s + c)(tau_m s + 1))`, `K = (180/pi) dtau/dpwm` (see
/// [`QuadParams::torque_per_us`]), `c` the damping of the mount (rig bearing or aerodynamic).
/// Returns `(num, den, poles, dc_gain)` with `den` monic.
pub fn rate_tf(p: &QuadParams, axis: usize, c: f64) -> (Vec<f64>, Vec<f64>, [f64; 2], f64) {
    let k = p.torque_per_us(axis).to_degrees();
    let i = p.inertia[axis];
    let tau = p.motor_tau;
    let a = c / i;
    let b = 1.0 / tau;
    let num = vec![k / (i * tau)];
    let den = vec![1.0, a + b, a * b];
    let dc = if c > 0.0 { k / c } else { f64::INFINITY };
    (num, den, [-a, -b], dc)
}

/// Zero-order-hold equivalent of `k / ((s + a)(s + b))` at period `ts`, one sample of delay:
/// `(b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)`; returns `([a1, a2], [0, b1, b2])`.
pub fn zoh2(k: f64, a: f64, b: f64, ts: f64) -> ([f64; 2], [f64; 3]) {
    let (p1, p2) = ((-a * ts).exp(), (-b * ts).exp());
    // Step response k/(ab) + B e^-at + C e^-bt: partial fractions of k / (s (s+a)(s+b)).
    let (aa, bb, cc) = if a > 0.0 { (k / (a * b), k / (a * (a - b)), -k / (b * (a - b))) } else { (f64::NAN, f64::NAN, f64::NAN) };
    let b1 = -aa * (p1 + p2) - bb * (1.0 + p2) - cc * (1.0 + p1);
    let b2 = aa * p1 * p2 + bb * p2 + cc * p1;
    ([-(p1 + p2), p1 * p2], [0.0, b1, b2])
}

/// Closed-loop PRBS identification of one axis (THESIS §7, Figure 5.47): the cascade holds the
/// angle at zero, a PRBS is added at the rate controller's output; `data.u` is the plant input
/// (controller output + PRBS) \[us\], `data.y` the measured rate (calibrated gyro) [deg/s].
pub fn prbs_identification(o: &PrbsOptions) -> Result<Experiment> {
    let p = &o.params;
    p.validate()?;
    if o.axis > 2 {
        return Err(Error::invalid("axis", o.axis, "must be 0 (roll), 1 (pitch) or 2 (yaw)"));
    }
    check_positive("amplitude", o.amplitude)?;
    if o.periods == 0 {
        return Err(Error::invalid("periods", 0, "must be >= 1"));
    }
    if !(o.settle.is_finite() && o.settle >= 0.0) {
        return Err(Error::invalid("settle", o.settle, "must be finite and >= 0"));
    }
    let rig_c = Mount::rig_damping(p);
    let c = o.damping.unwrap_or(rig_c[o.axis]);
    let mount = match o.mount.as_str() {
        "single_axis" => Mount::SingleAxis { axis: o.axis, damping: c },
        "ball_joint" => {
            let mut d = rig_c;
            d[o.axis] = c;
            Mount::BallJoint { damping: d }
        }
        "free" => Mount::Free,
        other => return Err(Error::invalid("mount", other, "one of 'single_axis', 'ball_joint', 'free'")),
    };
    mount.validate()?;
    let mut cfg = SimConfig::thesis(mount, o.seed);
    cfg.params = p.clone();
    cfg.init.w = [p.hover_speed(); 4];
    cfg.sensors = o.sensors.clone().unwrap_or_else(|| SensorSuite::thesis(p.hover_speed()));
    let gains = o.gains.unwrap_or_else(thesis_id_gains);
    let mut fsw = FswConfig::thesis(gains, p.hover_pwm());
    if o.calibrated {
        exact_corrections(&cfg.sensors, &mut fsw)?;
    }
    let mut throttle = Throttle::Constant(p.hover_pwm());
    if let Mount::Free = mount {
        fsw.altitude = Some(AltitudeHold::default());
        throttle = Throttle::Altitude(0.0);
    }
    if !(2..=20).contains(&o.nbits) {
        return Err(Error::invalid("nbits", o.nbits, "must be in 2..=20 (PRBS register length)"));
    }
    if o.clock == 0 {
        return Err(Error::invalid("clock", o.clock, "must be >= 1 sample per bit"));
    }
    let tick_rate = (1.0 / cfg.control_ts).round();
    // Every size follows from the caller's numbers: check them before allocating anything.
    let n_settle = count_of("settle ticks (settle x 250 Hz)", o.settle, tick_rate, MAX_TICKS)?;
    let period = product_of("PRBS period ticks (2^nbits - 1) x clock", (1usize << o.nbits) - 1, o.clock, MAX_TICKS)?;
    let n_rec = product_of("recorded ticks (PRBS period x periods)", period, o.periods, MAX_TICKS)?;
    let n = check_count("control ticks (settle + record)", n_settle + n_rec, MAX_TICKS)?;
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed ^ 0x5052_4253);
    let mask = (1u32 << o.nbits.clamp(2, 20)) - 1;
    let state = rng.random_range(1..=mask);
    let seq = crate::ident::prbs(o.nbits, o.clock, o.amplitude, n_rec, state)?;
    let mut exc = vec![[0.0; 3]; n];
    for (k, v) in seq.iter().enumerate() {
        exc[n_settle + k][o.axis] = *v;
    }
    let drive = Drive::Closed { fsw, reference: vec![[0.0; 3]; n], excitation: exc, throttle };
    let rec = simulate(&cfg, &drive)?;
    // Keep the recorded part at the control rate.
    let sps = (cfg.sensors.fs * cfg.control_ts).round() as usize;
    let pick = |name: &str, col: usize| -> Vec<f64> {
        rec.get(name).map(|t| t.col(col).into_iter().skip(n_settle * sps).step_by(sps).collect()).unwrap_or_default()
    };
    let mut data = Named::default();
    let t: Vec<f64> = pick("t", 0);
    let t0 = t.first().copied().unwrap_or(0.0);
    data.vec("t", &t.iter().map(|v| v - t0).collect::<Vec<_>>());
    data.vec("u", &pick("u", o.axis));
    data.vec("y", &pick("rate_raw", o.axis));
    data.vec("y_filtered", &pick("rate", o.axis));
    data.vec("rate_true", &pick("omega", o.axis).iter().map(|v| v.to_degrees()).collect::<Vec<_>>());
    data.vec("angle_true", &pick("euler", o.axis).iter().map(|v| v.to_degrees()).collect::<Vec<_>>());
    data.vec("angle_est", &pick("angle_est", o.axis));
    data.vec("prbs", &seq);
    data.vec("controller", &pick("c2", o.axis));
    data.vec("gyro_raw", &pick("gyro", o.axis).iter().map(|v| v.to_degrees()).collect::<Vec<_>>());
    let pwm_rows: Vec<[f64; 4]> = {
        let cols: Vec<Vec<f64>> = (0..4).map(|j| pick("pwm", j)).collect();
        (0..cols[0].len()).map(|k| [cols[0][k], cols[1][k], cols[2][k], cols[3][k]]).collect()
    };
    data.table("pwm", Table::from_rows(&pwm_rows));
    data.scalar("ts", cfg.control_ts);
    let mut truth = Named::default();
    let c_eff = match mount {
        Mount::Free => p.rot_damping[o.axis],
        _ => c,
    };
    let (num, den, poles, dc) = rate_tf(p, o.axis, c_eff);
    truth.vec("num", &num);
    truth.vec("den", &den);
    truth.vec("poles", &poles);
    truth.scalar("dc_gain", dc);
    truth.scalar("damping", c_eff);
    let (ad, bd) = zoh2(num[0], -poles[0], -poles[1], cfg.control_ts);
    truth.vec("a_zoh", &[1.0, ad[0], ad[1]]);
    truth.vec("b_zoh", &bd);
    truth.vec("poles_z", &[(poles[0] * cfg.control_ts).exp(), (poles[1] * cfg.control_ts).exp()]);
    truth.scalar("torque_per_us", p.torque_per_us(o.axis));
    truth.scalar("axis", o.axis as f64);
    truth.scalar("ts", cfg.control_ts);
    truth.scalar("nbits", o.nbits as f64);
    truth.scalar("clock", o.clock as f64);
    truth.scalar("amplitude", o.amplitude);
    truth.scalar("prbs_state", state as f64);
    truth.scalar("gyro_lowpass_hz", cfg.sensors.gyro.lowpass_hz.unwrap_or(f64::INFINITY));
    let g = gains[o.axis];
    truth.vec("gains", &[g.c1_kp, g.c2_kp, g.c2_ki, g.c2_kd]);
    truth.text("mount", mount.name());
    params_truth(&mut truth, p);
    Ok(Experiment { kind: "prbs_identification", data, truth, seed: o.seed })
}

/// Quaternion whose body frame sees gravity (world up) along the unit vector `d`, then yawed.
fn attitude_for(d: &[f64; 3], yaw: f64) -> Quat {
    let roll = d[1].atan2(d[2]);
    let pitch = (-d[0]).atan2((d[1] * d[1] + d[2] * d[2]).sqrt());
    // Yaw about the world vertical does not change the body image of world up.
    quat::mul(&quat::from_euler(0.0, 0.0, yaw), &quat::from_euler(roll, pitch, 0.0))
}

fn conj(q: &Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// Rotation vector of a unit quaternion (shortest way).
fn log_q(q: &Quat) -> [f64; 3] {
    let q = if q[0] < 0.0 { [-q[0], -q[1], -q[2], -q[3]] } else { *q };
    let s = (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if s < 1e-12 {
        return [2.0 * q[1], 2.0 * q[2], 2.0 * q[3]];
    }
    let ang = 2.0 * s.atan2(q[0]);
    [q[1] / s * ang, q[2] / s * ang, q[3] / s * ang]
}

/// Sensor tracks of a playback: gyro [rad/s], accelerometer [g], magnetometer (NaN when absent),
/// true attitude, true body rate [rad/s].
type SensorTracks = (Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<Quat>, Vec<[f64; 3]>);

/// Kinematic playback of an attitude path through the sensors (no dynamics; motors off unless
/// `w` is given). `path(t) -> (q, omega_body)` is sampled at the sensor rate.
fn kinematic<F: FnMut(f64) -> (Quat, [f64; 3])>(
    s: &SensorSuite,
    n: usize,
    mut path: F,
    g_local: f64,
    rng: &mut ChaCha8Rng,
) -> SensorTracks {
    let dt = 1.0 / s.fs;
    let mut st = SensorState::new();
    let (mut gy, mut ac, mut mg, mut qs, mut om) =
        (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    let _ = g_local;
    for k in 0..n {
        let (q, w) = path(k as f64 * dt);
        let f = quat::rotate_inv(&q, &[0.0, 0.0, 1.0]);
        st.advance(s, dt, &[0.0; 4], &[0.0; 4], &w, &f, rng);
        let (g, a, m) = st.sample(s, &q, rng);
        gy.push(g);
        ac.push(a);
        mg.push(m.unwrap_or([f64::NAN; 3]));
        qs.push(q);
        om.push(w);
    }
    (gy, ac, mg, qs, om)
}

/// Static multi-orientation accelerometer session (THESIS §2, eq 3.3-3.5): `n_orient` static
/// poses spread over the sphere (Fibonacci lattice, random yaw and jitter from the seed), each
/// held `hold` s, joined by `transition`-second rotations about fixed axes (usable for the gyro
/// calibration: their rotation vectors are in `data.rotation_vectors`).
pub fn accel_session(n_orient: usize, hold: f64, transition: f64, sensors: Option<SensorSuite>, seed: u64) -> Result<Experiment> {
    if n_orient < 2 {
        return Err(Error::invalid("n_orient", n_orient, "must be >= 2"));
    }
    check_count("orientations (n_orient)", n_orient, MAX_ORIENTATIONS)?;
    check_positive("hold", hold)?;
    check_positive("transition", transition)?;
    let p = QuadParams::thesis();
    let mut s = sensors.unwrap_or_else(|| SensorSuite::thesis(p.hover_speed()));
    s.vibration = Vibration::none();
    s.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut poses = Vec::with_capacity(n_orient);
    for i in 0..n_orient {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / n_orient as f64;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let ph = golden * i as f64 + rng.random_range(-0.2..0.2);
        let d = [r * ph.cos(), r * ph.sin(), z];
        poses.push(attitude_for(&d, rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)));
    }
    let nh = count_of("samples per pose (hold x fs)", hold, s.fs, MAX_ROWS)?.max(1);
    let nt = count_of("samples per transition (transition x fs)", transition, s.fs, MAX_ROWS)?.max(1);
    let n_hold = product_of("session samples", n_orient, nh, MAX_ROWS)?;
    let n_tr = product_of("session samples", n_orient - 1, nt, MAX_ROWS)?;
    let n = check_count("session samples (n_orient x hold + transitions, at fs)", n_hold + n_tr, MAX_ROWS)?;
    let t_tr = nt as f64 / s.fs;
    let rotvecs: Vec<[f64; 3]> = (0..n_orient - 1).map(|i| log_q(&quat::mul(&conj(&poses[i]), &poses[i + 1]))).collect();
    let dt = 1.0 / s.fs;
    let seg_len = nh + nt;
    let path = |t: f64| -> (Quat, [f64; 3]) {
        let k = (t / dt).round() as usize;
        let seg = (k / seg_len).min(n_orient - 1);
        let j = k - seg * seg_len;
        if j < nh || seg == n_orient - 1 {
            (poses[seg], [0.0; 3])
        } else {
            // Constant body rate about the fixed axis: q(t) = q_i exp(theta (t - t_i) / T).
            let frac = (j - nh) as f64 / nt as f64;
            let rv = rotvecs[seg];
            let w = [rv[0] / t_tr, rv[1] / t_tr, rv[2] / t_tr];
            let q = quat::normalize(&quat::mul(&poses[seg], &quat::exp_rotvec(&[rv[0] * frac, rv[1] * frac, rv[2] * frac])));
            (q, w)
        }
    };
    let (gy, ac, mg, qs, om) = kinematic(&s, n, path, p.g, &mut rng);
    let mut segment = vec![-1.0; n];
    let mut means = Vec::with_capacity(n_orient);
    let mut gravity = Vec::with_capacity(n_orient);
    let skip = ((0.3 * s.fs).round() as usize).min(nh.saturating_sub(1));
    for i in 0..n_orient {
        let a = i * seg_len;
        let mut m = [0.0; 3];
        for k in a..a + nh {
            segment[k] = i as f64;
        }
        for k in a + skip..a + nh {
            for j in 0..3 {
                m[j] += ac[k][j];
            }
        }
        let c = (nh - skip) as f64;
        means.push([m[0] / c, m[1] / c, m[2] / c]);
        gravity.push(quat::rotate_inv(&poses[i], &[0.0, 0.0, 1.0]));
    }
    let mut tr_seg = vec![-1.0; n];
    for i in 0..n_orient - 1 {
        let a = i * seg_len + nh;
        for k in a..a + nt {
            tr_seg[k] = i as f64;
        }
    }
    let mut data = Named::default();
    data.vec("t", &(0..n).map(|k| k as f64 * dt).collect::<Vec<_>>());
    data.table("acc", Table::from_rows(&ac));
    data.table("gyro", Table::from_rows(&gy));
    if s.mag.is_some() {
        data.table("mag", Table::from_rows(&mg));
    }
    data.table("quat", Table::from_rows(&qs));
    data.table("omega", Table::from_rows(&om));
    data.vec("segment", &segment);
    data.vec("transition", &tr_seg);
    data.table("means", Table::from_rows(&means));
    data.table("gravity_body", Table::from_rows(&gravity));
    data.table("rotation_vectors", Table::from_rows(&rotvecs));
    data.scalar("fs", s.fs);
    let mut truth = Named::default();
    sensors_truth(&mut truth, &s);
    // The eq 3.1 correction parameters: T S = K^-1.
    let ka = inv3(&s.acc.matrix)?;
    let (sx, sy, sz) = (ka[0][0], ka[1][1], ka[2][2]);
    truth.vec("acc_params", &[s.acc.offset[0], s.acc.offset[1], s.acc.offset[2], sx, sy, sz, ka[1][0] / sx, ka[2][0] / sx, ka[2][1] / sy]);
    truth.table("gyro_correction", Table::from_rows(&inv3(&s.gyro.matrix)?));
    truth.scalar("g", 1.0);
    Ok(Experiment { kind: "accel_session", data, truth, seed })
}

/// Magnetometer rotation session (THESIS eq 3.6-3.14): the aircraft is turned by hand through
/// all orientations (smooth random body rates, `duration` s at `fs` Hz).
pub fn mag_session(duration: f64, fs: f64, sensors: Option<SensorSuite>, seed: u64) -> Result<Experiment> {
    check_positive("duration", duration)?;
    check_positive("fs", fs)?;
    let p = QuadParams::thesis();
    let mut s = sensors.unwrap_or_else(|| SensorSuite::thesis(p.hover_speed()));
    s.vibration = Vibration::none();
    s.fs = fs;
    if s.mag.is_none() {
        return Err(Error::invalid("sensors.mag", "None", "the session needs a magnetometer"));
    }
    s.validate()?;
    let n = count_of("mag session samples (duration x fs)", duration, fs, MAX_ROWS)?;
    if n < 10 {
        return Err(Error::TooShort { needed: 10, got: n, reason: "mag session samples".into() });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Body rate = sum of three sines per axis with random frequencies (0.05-0.4 Hz) and phases.
    let mut comps = [[(0.0, 0.0, 0.0); 3]; 3];
    for ax in comps.iter_mut() {
        for c in ax.iter_mut() {
            *c = (
                rng.random_range(0.4..1.0),
                std::f64::consts::TAU * rng.random_range(0.05..0.4),
                rng.random_range(0.0..std::f64::consts::TAU),
            );
        }
    }
    let dt = 1.0 / fs;
    let mut q: Quat = [1.0, 0.0, 0.0, 0.0];
    let path = |t: f64| -> (Quat, [f64; 3]) {
        let mut w = [0.0; 3];
        for (j, ax) in comps.iter().enumerate() {
            w[j] = ax.iter().map(|(a, f, ph)| a * (f * t + ph).sin()).sum();
        }
        let out = (q, w);
        q = quat::normalize(&quat::mul(&q, &quat::exp_rotvec(&[w[0] * dt, w[1] * dt, w[2] * dt])));
        out
    };
    let (gy, ac, mg, qs, om) = kinematic(&s, n, path, p.g, &mut rng);
    let hb: Vec<[f64; 3]> = qs.iter().map(|q| quat::rotate_inv(q, &s.field)).collect();
    let mut data = Named::default();
    data.vec("t", &(0..n).map(|k| k as f64 * dt).collect::<Vec<_>>());
    data.table("mag", Table::from_rows(&mg));
    data.table("acc", Table::from_rows(&ac));
    data.table("gyro", Table::from_rows(&gy));
    data.table("quat", Table::from_rows(&qs));
    data.table("omega", Table::from_rows(&om));
    data.table("field_body", Table::from_rows(&hb));
    data.scalar("fs", fs);
    let mut truth = Named::default();
    sensors_truth(&mut truth, &s);
    let m = s.mag.as_ref().map(|m| m.matrix).unwrap_or(super::sensors::I3);
    truth.table("mag_correction", Table::from_rows(&inv3(&m)?));
    let fnorm = (s.field.iter().map(|v| v * v).sum::<f64>()).sqrt();
    truth.scalar("field_norm", fnorm);
    Ok(Experiment { kind: "mag_session", data, truth, seed })
}

/// Motor/propeller balancing runs (THESIS §4, §5.4): on the bench, each motor alone and then all
/// four at `pwm` for `duration` s, accelerometer at `fs` Hz without the chip low-pass, once with
/// the `before` and once with the `after` imbalance amplitudes [g at hover speed].
/// Keys: `before/m1`..`before/m4`, `before/all`, `after/...` (accelerometer \[g\], N x 3).
pub fn balancing(pwm: Option<f64>, duration: f64, fs: f64, before: [f64; 4], after: [f64; 4], seed: u64) -> Result<Experiment> {
    check_positive("duration", duration)?;
    check_positive("fs", fs)?;
    let p = QuadParams::thesis();
    let pwm = pwm.unwrap_or_else(|| p.hover_pwm());
    if !(pwm.is_finite() && pwm > p.pwm_zero && pwm <= p.pwm_full) {
        return Err(Error::invalid("pwm", pwm, &format!("must be in ({}, {}]", p.pwm_zero, p.pwm_full)));
    }
    let mut data = Named::default();
    let mut truth = Named::default();
    let ticks = count_of("balancing ticks (duration x 250 Hz)", duration, 250.0, MAX_TICKS)?;
    // Ten runs of `duration` s recorded at `fs`: refuse the total before the first run.
    let rows = count_of("balancing samples (duration x fs)", duration, fs, MAX_ROWS)?;
    product_of("balancing samples of the ten runs", rows, 10, MAX_ROWS)?;
    let w_bench = p.speed_command(pwm);
    for (ci, (cond, amps)) in [("before", before), ("after", after)].into_iter().enumerate() {
        for which in 0..5 {
            let mut cfg = SimConfig::thesis(Mount::Fixed, seed.wrapping_add((ci * 5 + which) as u64));
            cfg.sensors.fs = fs;
            cfg.sensors.acc.lowpass_hz = None;
            cfg.sensors.gyro.lowpass_hz = None;
            cfg.sensors.vibration = Vibration::with_amplitudes(amps, p.hover_speed());
            cfg.dt = 1.0 / fs.max(1000.0);
            let mut row = [p.pwm_zero - 50.0; 4];
            let mut w0 = [0.0; 4];
            if which == 4 {
                row = [pwm; 4];
                w0 = [w_bench; 4];
            } else {
                row[which] = pwm;
                w0[which] = w_bench;
            }
            cfg.init = State { w: w0, ..State::default() };
            let rec = simulate(&cfg, &Drive::OpenLoop { pwm: vec![row; ticks] })?;
            let key = if which == 4 { format!("{cond}/all") } else { format!("{cond}/m{}", which + 1) };
            if let Some(a) = rec.get("acc") {
                data.table(&key, a.clone());
            }
            if ci == 0 && which == 0 {
                if let Some(t) = rec.get("t") {
                    data.table("t", t.clone());
                }
            }
        }
        truth.vec(&format!("{cond}_amplitude"), &amps);
        // Amplitude at the bench speed: A (w / w_ref)^2.
        let r = (w_bench / p.hover_speed()).powi(2);
        truth.vec(&format!("{cond}_amplitude_bench"), &amps.iter().map(|a| a * r).collect::<Vec<_>>());
    }
    data.scalar("fs", fs);
    data.scalar("pwm", pwm);
    truth.scalar("rotor_speed", w_bench);
    truth.scalar("rotor_hz", w_bench / std::f64::consts::TAU);
    truth.vec("harmonics", &Vibration::with_amplitudes([0.0; 4], 1.0).harmonics);
    truth.scalar("axial", Vibration::with_amplitudes([0.0; 4], 1.0).axial);
    params_truth(&mut truth, &p);
    Ok(Experiment { kind: "balancing", data, truth, seed })
}

/// Options of [`hover_hold`].
#[derive(Debug, Clone)]
pub struct HoverOptions {
    pub duration: f64,
    pub z_ref: f64,
    pub wind: Wind,
    pub gains: Option<[CascadeGains; 3]>,
    pub params: QuadParams,
    pub sensors: Option<SensorSuite>,
    pub calibrated: bool,
    /// Angle reference per control tick \[deg\] (None: level).
    pub reference: Option<Vec<[f64; 3]>>,
    pub seed: u64,
}

impl Default for HoverOptions {
    fn default() -> Self {
        HoverOptions {
            duration: 30.0,
            z_ref: 1.0,
            wind: Wind::default(),
            gains: None,
            params: QuadParams::thesis(),
            sensors: None,
            calibrated: true,
            reference: None,
            seed: 0,
        }
    }
}

/// Hover hold in free flight: the cascade holds level attitude, the altitude loop holds `z_ref`
/// (the aircraft starts there at hover speed; there is no ground model).
pub fn hover_hold(o: &HoverOptions) -> Result<Experiment> {
    check_positive("duration", o.duration)?;
    if !o.z_ref.is_finite() {
        return Err(Error::invalid("z_ref", o.z_ref, "must be finite"));
    }
    let p = &o.params;
    p.validate()?;
    let mut cfg = SimConfig::thesis(Mount::Free, o.seed);
    cfg.params = p.clone();
    cfg.sensors = o.sensors.clone().unwrap_or_else(|| SensorSuite::thesis(p.hover_speed()));
    cfg.wind = o.wind;
    cfg.init = State { pos: [0.0, 0.0, o.z_ref], w: [p.hover_speed(); 4], ..State::default() };
    let mut fsw = FswConfig::thesis(o.gains.unwrap_or_else(thesis_flown_gains), p.hover_pwm());
    fsw.altitude = Some(AltitudeHold::default());
    if o.calibrated {
        exact_corrections(&cfg.sensors, &mut fsw)?;
    }
    let n = count_of("hover ticks (duration x 250 Hz)", o.duration, 1.0 / cfg.control_ts, MAX_TICKS)?;
    let reference = match &o.reference {
        Some(r) if r.len() != n => return Err(Error::shape("reference rows", n, r.len())),
        Some(r) => r.clone(),
        None => vec![[0.0; 3]; n],
    };
    let drive = Drive::Closed { fsw, reference, excitation: vec![[0.0; 3]; n], throttle: Throttle::Altitude(o.z_ref) };
    let data = simulate(&cfg, &drive)?;
    let mut truth = Named::default();
    params_truth(&mut truth, p);
    sensors_truth(&mut truth, &cfg.sensors);
    truth.vec("wind_mean", &o.wind.mean);
    truth.vec("wind_gust_std", &o.wind.gust_std);
    truth.scalar("z_ref", o.z_ref);
    Ok(Experiment { kind: "hover_hold", data, truth, seed: o.seed })
}

/// Thrust-stand sweep (THESIS §5.7.1, Figure 5.42): one motor on the bench stepped through
/// `pwm_levels`, each settled `settle` s then recorded `hold` s at 1 kHz: tachometer speed
/// [rad/s], load-cell thrust \[N\] and reaction torque [N m], each with white noise.
pub fn thrust_stand(
    pwm_levels: &[f64],
    settle: f64,
    hold: f64,
    motor: usize,
    noise: [f64; 3],
    params: Option<QuadParams>,
    seed: u64,
) -> Result<Experiment> {
    let p = params.unwrap_or_else(QuadParams::thesis);
    p.validate()?;
    crate::error::check_finite("pwm_levels", pwm_levels)?;
    if pwm_levels.is_empty() {
        return Err(Error::TooShort { needed: 1, got: 0, reason: "pwm levels".into() });
    }
    check_count("thrust-stand levels", pwm_levels.len(), MAX_LEVELS)?;
    if motor > 3 {
        return Err(Error::invalid("motor", motor, "must be 0..3"));
    }
    if !(settle.is_finite() && settle >= 0.0) {
        return Err(Error::invalid("settle", settle, "must be finite and >= 0"));
    }
    check_positive("hold", hold)?;
    if !noise.iter().all(|v| v.is_finite() && *v >= 0.0) {
        return Err(Error::invalid("noise", "negative or non-finite", "must be finite and >= 0"));
    }
    let mut cfg = SimConfig::thesis(Mount::Fixed, seed);
    cfg.params = p.clone();
    cfg.sensors = SensorSuite::ideal();
    cfg.sensors.mag = None;
    cfg.sensors.fs = 1000.0;
    cfg.init = State::default();
    let ns = count_of("settle ticks (settle x 250 Hz)", settle, 250.0, MAX_TICKS)?;
    let nh = count_of("hold ticks (hold x 250 Hz)", hold, 250.0, MAX_TICKS)?.max(1);
    let per_level = check_count("ticks per level (settle + hold)", ns + nh, MAX_TICKS)?;
    let total = product_of("thrust-stand ticks (levels x (settle + hold))", pwm_levels.len(), per_level, MAX_TICKS)?;
    // The record is at 1 kHz: four rows per tick.
    product_of("thrust-stand samples (ticks x 4 at 1 kHz)", total, 4, MAX_ROWS)?;
    let mut pwm = Vec::with_capacity(total);
    for &l in pwm_levels {
        let mut row = [p.pwm_zero - 50.0; 4];
        row[motor] = l;
        for _ in 0..ns + nh {
            pwm.push(row);
        }
    }
    let rec = simulate(&cfg, &Drive::OpenLoop { pwm })?;
    let w = rec.get("w").map(|t| t.col(motor)).unwrap_or_default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7468_7275);
    let spl = (ns + nh) * 4;
    let (mut sp, mut sw, mut sf, mut sq, mut lvl) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (li, &l) in pwm_levels.iter().enumerate() {
        for k in li * spl + ns * 4..(li + 1) * spl {
            let wk = w[k];
            let nz = |s: f64, r: &mut ChaCha8Rng| if s > 0.0 { s * randn(r) } else { 0.0 };
            // Thrust F = kT w^2 [N], torque Q = ktau w^2 [N m] (eq 4.9 per rotor).
            sp.push(l);
            sw.push(wk + nz(noise[0], &mut rng));
            sf.push(p.kt * wk * wk + nz(noise[1], &mut rng));
            sq.push(p.ktau * wk * wk + nz(noise[2], &mut rng));
            lvl.push(li as f64);
        }
    }
    let mut data = Named::default();
    data.vec("pwm", &sp);
    data.vec("speed", &sw);
    data.vec("thrust", &sf);
    data.vec("torque", &sq);
    data.vec("level", &lvl);
    data.vec("levels", pwm_levels);
    let mut truth = Named::default();
    params_truth(&mut truth, &p);
    truth.vec("noise", &noise);
    Ok(Experiment { kind: "thrust_stand", data, truth, seed })
}

/// Motor step on the bench: PWM from `pwm0` to `pwm1` at `t_step`, tachometer at 1 kHz with
/// `noise` [rad/s]; truth: the motor time constant.
pub fn motor_step(
    pwm0: f64,
    pwm1: f64,
    t_step: f64,
    duration: f64,
    noise: f64,
    params: Option<QuadParams>,
    seed: u64,
) -> Result<Experiment> {
    let p = params.unwrap_or_else(QuadParams::thesis);
    p.validate()?;
    for (n, v) in [("pwm0", pwm0), ("pwm1", pwm1)] {
        if !(v.is_finite() && v >= p.pwm_zero && v <= p.pwm_full) {
            return Err(Error::invalid(n, v, &format!("must be in [{}, {}] (no saturation)", p.pwm_zero, p.pwm_full)));
        }
    }
    if pwm0 == pwm1 {
        return Err(Error::invalid("pwm1", pwm1, "must differ from pwm0"));
    }
    check_positive("t_step", t_step)?;
    if !(duration.is_finite() && duration > t_step) {
        return Err(Error::invalid("duration", duration, "must be finite and > t_step"));
    }
    if !(noise.is_finite() && noise >= 0.0) {
        return Err(Error::invalid("noise", noise, "must be finite and >= 0"));
    }
    let mut cfg = SimConfig::thesis(Mount::Fixed, seed);
    cfg.params = p.clone();
    cfg.sensors = SensorSuite::ideal();
    cfg.sensors.mag = None;
    cfg.sensors.fs = 1000.0;
    let w0 = p.speed_command(pwm0);
    cfg.init = State { w: [w0, 0.0, 0.0, 0.0], ..State::default() };
    let n = count_of("motor-step ticks (duration x 250 Hz)", duration, 250.0, MAX_TICKS)?;
    product_of("motor-step samples (ticks x 4 at 1 kHz)", n, 4, MAX_ROWS)?;
    let k_step = count_of("step tick (t_step x 250 Hz)", t_step, 250.0, MAX_TICKS)?;
    let pwm: Vec<[f64; 4]> = (0..n).map(|k| [if k < k_step { pwm0 } else { pwm1 }, 0.0, 0.0, 0.0]).collect();
    let rec = simulate(&cfg, &Drive::OpenLoop { pwm })?;
    let w = rec.get("w").map(|t| t.col(0)).unwrap_or_default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7374_6570);
    let wm: Vec<f64> = w.iter().map(|v| v + if noise > 0.0 { noise * randn(&mut rng) } else { 0.0 }).collect();
    let mut data = Named::default();
    if let Some(t) = rec.get("t") {
        data.table("t", t.clone());
    }
    data.vec("speed", &wm);
    data.vec("speed_true", &w);
    data.vec("pwm", &rec.get("pwm").map(|t| t.col(0)).unwrap_or_default());
    let mut truth = Named::default();
    params_truth(&mut truth, &p);
    truth.scalar("tau", p.motor_tau);
    truth.scalar("w0", w0);
    truth.scalar("w1", p.speed_command(pwm1));
    truth.scalar("t_step", k_step as f64 * 0.004);
    Ok(Experiment { kind: "motor_step", data, truth, seed })
}

/// Bifilar pendulum (THESIS eq 5.2-5.4) about body `axis`: wires of length `l_wire` at distance
/// `b` from the centre of gravity, released from `theta0` \[rad\], light viscous damping ratio
/// `zeta`; records the angle \[rad\] and the rate [rad/s] at `fs` with white noise `noise`
/// (angle, rate). The exact geometry is integrated (RK4, 10 steps per sample):
/// `I theta'' = -m g b^2 sin(theta) / sqrt(L^2 - 2 b^2 (1 - cos theta)) - 2 zeta w_n I theta'`,
/// whose small-angle form is eq 5.2.
#[allow(clippy::too_many_arguments)]
pub fn bifilar(
    axis: usize,
    b: f64,
    l_wire: f64,
    theta0: f64,
    zeta: f64,
    duration: f64,
    fs: f64,
    noise: [f64; 2],
    params: Option<QuadParams>,
    seed: u64,
) -> Result<Experiment> {
    let p = params.unwrap_or_else(QuadParams::thesis);
    p.validate()?;
    if axis > 2 {
        return Err(Error::invalid("axis", axis, "must be 0, 1 or 2"));
    }
    check_positive("b", b)?;
    check_positive("l_wire", l_wire)?;
    if b >= l_wire {
        return Err(Error::invalid("b", b, "must be smaller than the wire length"));
    }
    let i = p.inertia[axis];
    let k = p.mass * p.g * b * b / l_wire;
    let wn = (k / i).sqrt();
    let restoring =
        move |th: f64| -p.mass * p.g * b * b * th.sin() / (l_wire * l_wire - 2.0 * b * b * (1.0 - th.cos())).max(1e-12).sqrt() / i;
    let (data, truth) = oscillation(restoring, wn, theta0, zeta, duration, fs, noise, seed)?;
    let mut truth = truth;
    truth.scalar("inertia", i);
    truth.scalar("period", std::f64::consts::TAU / wn);
    truth.scalar("mass", p.mass);
    truth.scalar("g", p.g);
    truth.scalar("b", b);
    truth.scalar("l_wire", l_wire);
    truth.scalar("axis", axis as f64);
    Ok(Experiment { kind: "bifilar", data, truth, seed })
}

/// Simple pendulum of length `l_wire` (the rig self-check, eq 5.5): `theta'' = -(g/L) sin theta`.
#[allow(clippy::too_many_arguments)]
pub fn pendulum(l_wire: f64, theta0: f64, zeta: f64, duration: f64, fs: f64, noise: [f64; 2], g: f64, seed: u64) -> Result<Experiment> {
    check_positive("l_wire", l_wire)?;
    check_positive("g", g)?;
    let wn = (g / l_wire).sqrt();
    let (data, mut truth) = oscillation(move |th: f64| -(g / l_wire) * th.sin(), wn, theta0, zeta, duration, fs, noise, seed)?;
    truth.scalar("g", g);
    truth.scalar("l_wire", l_wire);
    truth.scalar("period", std::f64::consts::TAU / wn);
    Ok(Experiment { kind: "pendulum", data, truth, seed })
}

#[allow(clippy::too_many_arguments)]
fn oscillation<F: Fn(f64) -> f64>(
    acc: F,
    wn: f64,
    theta0: f64,
    zeta: f64,
    duration: f64,
    fs: f64,
    noise: [f64; 2],
    seed: u64,
) -> Result<(Named, Named)> {
    if !(theta0.is_finite() && theta0.abs() > 0.0 && theta0.abs() < 1.0) {
        return Err(Error::invalid("theta0", theta0, "must be finite, non-zero and below 1 rad"));
    }
    if !(zeta.is_finite() && (0.0..0.5).contains(&zeta)) {
        return Err(Error::invalid("zeta", zeta, "must be in [0, 0.5)"));
    }
    check_positive("duration", duration)?;
    check_positive("fs", fs)?;
    if !noise.iter().all(|v| v.is_finite() && *v >= 0.0) {
        return Err(Error::invalid("noise", "negative or non-finite", "must be finite and >= 0"));
    }
    let n = count_of("pendulum samples (duration x fs)", duration, fs, MAX_ROWS)?;
    let sub = 10usize;
    let h = 1.0 / (fs * sub as f64);
    // RK4 on theta'' = -wn^2 sin(theta) is accurate (and stable) only for wn h well below 1;
    // extreme parameters (a 1e300 kg airframe, a 1e-300 s sample rate) are refused, not
    // integrated into NaN.
    if !(wn.is_finite() && wn > 0.0 && wn * h <= 0.1) {
        return Err(Error::invalid(
            "fs",
            fs,
            &format!("too low for the natural frequency {wn:.3e} rad/s: needs fs >= {:.3e} Hz (10 RK4 steps per sample, wn h <= 0.1)", wn),
        ));
    }
    let f = |x: [f64; 2]| [x[1], acc(x[0]) - 2.0 * zeta * wn * x[1]];
    let mut x = [theta0, 0.0];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut th, mut om, mut tt) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    for k in 0..n {
        tt.push(k as f64 / fs);
        let n0: f64 = randn(&mut rng);
        let n1: f64 = randn(&mut rng);
        th.push(x[0] + noise[0] * n0);
        om.push(x[1] + noise[1] * n1);
        for _ in 0..sub {
            let k1 = f(x);
            let k2 = f([x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1]]);
            let k3 = f([x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1]]);
            let k4 = f([x[0] + h * k3[0], x[1] + h * k3[1]]);
            x = [
                x[0] + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
                x[1] + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            ];
        }
    }
    if !th.iter().chain(om.iter()).all(|v| v.is_finite()) {
        return Err(Error::UnstableSimulation {
            reason: "the pendulum integration left the finite range".into(),
            max_pole_radius: f64::NAN,
        });
    }
    let mut data = Named::default();
    data.vec("t", &tt);
    data.vec("angle", &th);
    data.vec("rate", &om);
    data.scalar("fs", fs);
    let mut truth = Named::default();
    truth.scalar("theta0", theta0);
    truth.scalar("zeta", zeta);
    truth.scalar("omega_n", wn);
    Ok((data, truth))
}
