//! The simulation driver: physics at `dt`, sensors at `fs`, flight software (or open-loop PWM)
//! at the control rate, everything recorded at the sensor rate.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::fsw::{FlightSoftware, FswConfig, FswInput, FswOutput};
use super::sensors::{randn, SensorState, SensorSuite};
use super::{derivative, rk4_step, specific_force_g, Mount, QuadParams, State, StepInput, NX};
use crate::error::{Error, Result};

/// A named, row-major table (`rows x cols`).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub cols: usize,
    pub data: Vec<f64>,
}

impl Table {
    pub fn new(cols: usize) -> Table {
        Table { cols, data: Vec::new() }
    }
    pub fn with_capacity(cols: usize, rows: usize) -> Table {
        Table { cols, data: Vec::with_capacity(cols * rows) }
    }
    pub fn column(v: Vec<f64>) -> Table {
        Table { cols: 1, data: v }
    }
    pub fn from_rows<const C: usize>(rows: &[[f64; C]]) -> Table {
        Table { cols: C, data: rows.iter().flatten().copied().collect() }
    }
    pub fn rows(&self) -> usize {
        self.data.len().checked_div(self.cols).unwrap_or(0)
    }
    pub fn push(&mut self, row: &[f64]) {
        debug_assert_eq!(row.len(), self.cols);
        self.data.extend_from_slice(row);
    }
    /// Column `j` as a vector.
    pub fn col(&self, j: usize) -> Vec<f64> {
        self.data.iter().skip(j).step_by(self.cols.max(1)).copied().collect()
    }
}

/// Named tables, scalars and texts: the shape in which experiments hand data over.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Named {
    pub tables: BTreeMap<String, Table>,
    pub scalars: BTreeMap<String, f64>,
    pub texts: BTreeMap<String, String>,
}

impl Named {
    pub fn table(&mut self, k: &str, t: Table) {
        self.tables.insert(k.to_string(), t);
    }
    pub fn scalar(&mut self, k: &str, v: f64) {
        self.scalars.insert(k.to_string(), v);
    }
    pub fn text(&mut self, k: &str, v: &str) {
        self.texts.insert(k.to_string(), v.to_string());
    }
    pub fn vec(&mut self, k: &str, v: &[f64]) {
        self.tables.insert(k.to_string(), Table::column(v.to_vec()));
    }
    pub fn get(&self, k: &str) -> Option<&Table> {
        self.tables.get(k)
    }
}

/// Wind and disturbances.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wind {
    /// Mean wind (world) [m/s]; acts through `QuadParams::drag`.
    pub mean: [f64; 3],
    /// Gust standard deviation per axis [m/s] (first-order Gauss-Markov).
    pub gust_std: [f64; 3],
    /// Gust correlation time \[s\].
    pub gust_tau: f64,
    /// Constant external force (world) \[N\] and torque (body) [N m].
    pub force: [f64; 3],
    pub torque: [f64; 3],
}

impl Wind {
    pub fn validate(&self) -> Result<()> {
        let fin = self.mean.iter().chain(self.force.iter()).chain(self.torque.iter()).all(|v| v.is_finite());
        if !fin {
            return Err(Error::invalid("wind", "non-finite", "mean, force and torque must be finite"));
        }
        if !self.gust_std.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(Error::invalid("gust_std", "negative or non-finite", "must be finite and >= 0"));
        }
        if self.gust_std.iter().any(|v| *v > 0.0) && !(self.gust_tau.is_finite() && self.gust_tau > 0.0) {
            return Err(Error::invalid("gust_tau", self.gust_tau, "must be finite and > 0 when gusts are on"));
        }
        Ok(())
    }
}

/// Throttle of the closed loop.
#[derive(Debug, Clone, PartialEq)]
pub enum Throttle {
    /// A fixed pulse \[us\].
    Constant(f64),
    /// One pulse per control tick \[us\].
    Series(Vec<f64>),
    /// Altitude hold to this height \[m\] (needs `FswConfig::altitude`).
    Altitude(f64),
}

/// What drives the motors.
// One Drive exists per simulation; boxing the larger variant would save nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Drive {
    /// PWM per motor, one row per control tick \[us\].
    OpenLoop { pwm: Vec<[f64; 4]> },
    /// The flight software with angle references \[deg\] and excitation \[us\] per control tick.
    Closed { fsw: FswConfig, reference: Vec<[f64; 3]>, excitation: Vec<[f64; 3]>, throttle: Throttle },
}

impl Drive {
    pub fn ticks(&self) -> usize {
        match self {
            Drive::OpenLoop { pwm } => pwm.len(),
            Drive::Closed { reference, .. } => reference.len(),
        }
    }
}

/// Everything a run needs besides the drive.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    pub params: QuadParams,
    pub mount: Mount,
    pub sensors: SensorSuite,
    pub wind: Wind,
    /// RK4 step \[s\] (default 0.001).
    pub dt: f64,
    /// Control period \[s\] (0.004, 250 Hz).
    pub control_ts: f64,
    /// Barometer noise \[m\] (1-sigma).
    pub baro_noise: f64,
    pub init: State,
    pub seed: u64,
}

impl SimConfig {
    /// The thesis aircraft at hover speed on `mount`, thesis sensors, no wind.
    pub fn thesis(mount: Mount, seed: u64) -> SimConfig {
        let params = QuadParams::thesis();
        let w0 = params.hover_speed();
        let init = State { w: [w0; 4], ..State::default() };
        SimConfig {
            sensors: SensorSuite::thesis(w0),
            params,
            mount,
            wind: Wind::default(),
            dt: 0.001,
            control_ts: 0.004,
            baro_noise: 0.05,
            init,
            seed,
        }
    }
}

/// Largest number of physics steps one run may take (20 000 s of flight at the default 1 ms
/// step; a few minutes of computing).
pub const MAX_STEPS: usize = 20_000_000;
/// Largest number of recorded rows (sensor samples) of one run or recipe. A closed-loop record
/// holds about 60 columns, so this caps a record near 1 GB of `f64`.
pub const MAX_ROWS: usize = 2_000_000;
/// Largest number of control ticks (250 Hz) of one run: the per-tick inputs (PWM, references,
/// excitation, throttle) are allocated from it, so it is checked before they are.
pub const MAX_TICKS: usize = 5_000_000;
/// Largest number of orientations of a calibration session.
pub const MAX_ORIENTATIONS: usize = 10_000;
/// Largest number of thrust-stand levels.
pub const MAX_LEVELS: usize = 100_000;

/// `round(seconds * rate)` as a count, refused with [`Error::ResourceLimit`] above `limit`
/// before anything is allocated. `seconds` and `rate` are finite and >= 0 (callers validate
/// them by name first); a product that overflows `f64` is refused the same way.
pub fn count_of(what: &str, seconds: f64, rate: f64, limit: usize) -> Result<usize> {
    let x = (seconds * rate).round();
    if !(x >= 0.0) {
        return Err(Error::invalid(what, x, "must be a finite, non-negative number of samples"));
    }
    if x > limit as f64 {
        let requested = if x >= usize::MAX as f64 { usize::MAX } else { x as usize };
        return Err(Error::ResourceLimit { what: what.to_string(), requested, limit });
    }
    Ok(x as usize)
}

/// Refuses a count above `limit` with [`Error::ResourceLimit`] (`what` names it).
pub fn check_count(what: &str, n: usize, limit: usize) -> Result<usize> {
    if n > limit {
        return Err(Error::ResourceLimit { what: what.to_string(), requested: n, limit });
    }
    Ok(n)
}

/// `a * b` for sizes, refused with [`Error::ResourceLimit`] above `limit` (overflow included).
pub fn product_of(what: &str, a: usize, b: usize, limit: usize) -> Result<usize> {
    match a.checked_mul(b) {
        Some(n) => check_count(what, n, limit),
        None => Err(Error::ResourceLimit { what: what.to_string(), requested: usize::MAX, limit }),
    }
}

fn ratio(what: &str, a: f64, b: f64) -> Result<usize> {
    let r = a / b;
    let n = r.round();
    if !(n >= 1.0 && (r - n).abs() < 1e-6 * n) {
        return Err(Error::invalid(what, r, "must be a whole number >= 1"));
    }
    Ok(n as usize)
}

/// Runs the simulation for `drive.ticks()` control periods. The record (one row per sensor
/// sample) holds `t`, `pos`, `vel`, `quat`, `euler` \[rad\], `omega` [rad/s], `w` [rad/s], `pwm` \[us\],
/// `force` (true specific force \[g\]), `gyro`, `acc`, `mag` (raw sensor readings), `baro` \[m\] and,
/// in closed loop, the flight software's `angle_est`, `rate`, `rate_raw`, `rate_sp`, `c2`, `u`,
/// `excitation`, `throttle`, `z_est`. Sensors are sampled, and the control computed, at the start
/// of each period from the state at that instant; the PWM then holds over the period.
pub fn simulate(cfg: &SimConfig, drive: &Drive) -> Result<Named> {
    cfg.params.validate()?;
    cfg.mount.validate()?;
    cfg.sensors.validate()?;
    cfg.wind.validate()?;
    crate::error::check_positive("dt", cfg.dt)?;
    crate::error::check_positive("control_ts", cfg.control_ts)?;
    if !(cfg.baro_noise.is_finite() && cfg.baro_noise >= 0.0) {
        return Err(Error::invalid("baro_noise", cfg.baro_noise, "must be finite and >= 0"));
    }
    let x0 = cfg.init.pack();
    crate::error::check_finite("initial state", &x0)?;
    let qn = (x0[6] * x0[6] + x0[7] * x0[7] + x0[8] * x0[8] + x0[9] * x0[9]).sqrt();
    if (qn - 1.0).abs() > 1e-6 {
        return Err(Error::invalid("initial quaternion norm", qn, "must be 1"));
    }
    let spc = ratio("control_ts / dt", cfg.control_ts, cfg.dt)?;
    let sps = ratio("1 / (fs dt)", 1.0 / cfg.sensors.fs, cfg.dt)?;
    let ticks = check_count("control ticks", drive.ticks(), MAX_TICKS)?;
    let steps = ticks.saturating_mul(spc);
    if steps > MAX_STEPS {
        return Err(Error::ResourceLimit { what: "physics steps".into(), requested: steps, limit: MAX_STEPS });
    }
    let rows = steps / sps;
    if rows > MAX_ROWS {
        return Err(Error::ResourceLimit { what: "recorded samples".into(), requested: rows, limit: MAX_ROWS });
    }
    let mut fsw = None;
    match drive {
        Drive::OpenLoop { pwm } => {
            for (k, r) in pwm.iter().enumerate() {
                if !r.iter().all(|v| v.is_finite()) {
                    return Err(Error::NonFinite { channel: "pwm".into(), index: k, count: 1 });
                }
            }
        }
        Drive::Closed { fsw: f, reference, excitation, throttle } => {
            if excitation.len() != reference.len() {
                return Err(Error::shape("excitation rows", reference.len(), excitation.len()));
            }
            for (name, rowsv) in [("reference", reference), ("excitation", excitation)] {
                for (k, r) in rowsv.iter().enumerate() {
                    if !r.iter().all(|v| v.is_finite()) {
                        return Err(Error::NonFinite { channel: name.into(), index: k, count: 1 });
                    }
                }
            }
            match throttle {
                Throttle::Series(s) if s.len() != reference.len() => return Err(Error::shape("throttle rows", reference.len(), s.len())),
                Throttle::Series(s) => crate::error::check_finite("throttle", s)?,
                Throttle::Constant(v) | Throttle::Altitude(v) if !v.is_finite() => {
                    return Err(Error::invalid("throttle", v, "must be finite"))
                }
                Throttle::Altitude(_) if f.altitude.is_none() => {
                    return Err(Error::invalid("throttle", "altitude", "needs FswConfig::altitude"))
                }
                _ => {}
            }
            if spc % sps != 0 {
                return Err(Error::invalid(
                    "sensor rate",
                    cfg.sensors.fs,
                    "closed loop needs the sensor rate to be a multiple of the control rate",
                ));
            }
            if (f.ts - cfg.control_ts).abs() > 1e-12 {
                return Err(Error::invalid("fsw.ts", f.ts, "must equal control_ts"));
            }
            fsw = Some(FlightSoftware::new(f.clone())?);
        }
    }
    let closed = fsw.is_some();
    let p = &cfg.params;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut sens = SensorState::new();
    let mut x: [f64; NX] = x0;
    let mut gust = [0.0; 3];
    let mut pwm = [p.pwm_zero; 4];
    let mut last = FswOutput::default();
    let mut exc_now = [0.0; 3];
    let has_mag = cfg.sensors.mag.is_some();

    let names3 = ["pos", "vel", "euler", "omega", "force", "gyro", "acc"];
    let mut rec: BTreeMap<&str, Table> = BTreeMap::new();
    for n in names3 {
        rec.insert(n, Table::with_capacity(3, rows));
    }
    rec.insert("t", Table::with_capacity(1, rows));
    rec.insert("quat", Table::with_capacity(4, rows));
    rec.insert("w", Table::with_capacity(4, rows));
    rec.insert("pwm", Table::with_capacity(4, rows));
    rec.insert("baro", Table::with_capacity(1, rows));
    if has_mag {
        rec.insert("mag", Table::with_capacity(3, rows));
    }
    if closed {
        for n in ["angle_est", "rate", "rate_raw", "rate_sp", "c2", "u", "excitation"] {
            rec.insert(n, Table::with_capacity(3, rows));
        }
        rec.insert("throttle", Table::with_capacity(1, rows));
        rec.insert("z_est", Table::with_capacity(1, rows));
    }
    let put = |rec: &mut BTreeMap<&str, Table>, k: &str, v: &[f64]| {
        if let Some(t) = rec.get_mut(k) {
            t.push(v);
        }
    };

    if let Some(fs) = &mut fsw {
        // Ground alignment: one second of static readings at the initial attitude, rotors off.
        let mut quiet = cfg.sensors.clone();
        quiet.vibration = super::sensors::Vibration::none();
        let st0 = State::unpack(&x);
        let f0 = crate::filters::quat::rotate_inv(&st0.q, &[0.0, 0.0, 1.0]);
        let mut ss = SensorState::new();
        let n_align = count_of("alignment ticks", 1.0, 1.0 / cfg.control_ts, MAX_TICKS)?;
        for _ in 0..n_align {
            ss.advance(&quiet, cfg.control_ts, &[0.0; 4], &[0.0; 4], &[0.0; 3], &f0, &mut rng);
            let (g, a, m) = ss.sample(&quiet, &st0.q, &mut rng);
            let zb = st0.pos[2] + if cfg.baro_noise > 0.0 { cfg.baro_noise * randn(&mut rng) } else { 0.0 };
            fs.align(&g, &a, m, Some(zb))?;
        }
    }
    let mut u = StepInput { torque: cfg.wind.torque, force: cfg.wind.force, ..Default::default() };
    // Sensor low-pass states start at the initial truth.
    let mut started = false;
    for step in 0..steps {
        let tick = step / spc;
        let at_sample = step % sps == 0;
        let at_tick = step % spc == 0;
        u.wind = [cfg.wind.mean[0] + gust[0], cfg.wind.mean[1] + gust[1], cfg.wind.mean[2] + gust[2]];
        u.w_cmd = [p.speed_command(pwm[0]), p.speed_command(pwm[1]), p.speed_command(pwm[2]), p.speed_command(pwm[3])];
        let dx = derivative(p, &cfg.mount, &x, &u);
        let f = specific_force_g(p, &x, &dx);
        let st = State::unpack(&x);
        if !started {
            sens.advance(&cfg.sensors, cfg.dt, &st.w, &st.w, &st.omega, &f, &mut rng);
            started = true;
        }
        if at_sample {
            let (g, a, m) = sens.sample(&cfg.sensors, &st.q, &mut rng);
            let baro = st.pos[2] + if cfg.baro_noise > 0.0 { cfg.baro_noise * randn(&mut rng) } else { 0.0 };
            if at_tick {
                match (drive, &mut fsw) {
                    (Drive::OpenLoop { pwm: series }, _) => pwm = series[tick],
                    (Drive::Closed { reference, excitation, throttle, .. }, Some(fs)) => {
                        let thr = match throttle {
                            Throttle::Constant(v) | Throttle::Altitude(v) => *v,
                            Throttle::Series(s) => s[tick],
                        };
                        exc_now = excitation[tick];
                        let inp = FswInput {
                            gyro: g,
                            acc: a,
                            mag: m,
                            baro: Some(baro),
                            reference: reference[tick],
                            throttle_or_z: thr,
                            excitation: exc_now,
                        };
                        last = fs.step(&inp).map_err(|e| match e {
                            Error::Calibration { reason } => Error::UnstableSimulation {
                                reason: format!("flight software at tick {tick}: {reason}"),
                                max_pole_radius: f64::NAN,
                            },
                            o => o,
                        })?;
                        pwm = last.pwm;
                    }
                    _ => {}
                }
                u.w_cmd = [p.speed_command(pwm[0]), p.speed_command(pwm[1]), p.speed_command(pwm[2]), p.speed_command(pwm[3])];
            }
            put(&mut rec, "t", &[step as f64 * cfg.dt]);
            put(&mut rec, "pos", &st.pos);
            put(&mut rec, "vel", &st.vel);
            put(&mut rec, "quat", &st.q);
            put(&mut rec, "euler", &st.euler());
            put(&mut rec, "omega", &st.omega);
            put(&mut rec, "w", &st.w);
            put(&mut rec, "pwm", &pwm);
            put(&mut rec, "force", &f);
            put(&mut rec, "gyro", &g);
            put(&mut rec, "acc", &a);
            put(&mut rec, "baro", &[baro]);
            if let Some(m) = m {
                put(&mut rec, "mag", &m);
            }
            if closed {
                put(&mut rec, "angle_est", &last.angle);
                put(&mut rec, "rate", &last.rate);
                put(&mut rec, "rate_raw", &last.rate_raw);
                put(&mut rec, "rate_sp", &last.rate_sp);
                put(&mut rec, "c2", &last.c2);
                put(&mut rec, "u", &last.u);
                put(&mut rec, "excitation", &exc_now);
                put(&mut rec, "throttle", &[last.throttle]);
                put(&mut rec, "z_est", &[last.z_est]);
            }
        }
        let xn = rk4_step(p, &cfg.mount, &x, &u, cfg.dt);
        let ok = xn.iter().all(|v| v.is_finite()) && xn[10..13].iter().all(|v| v.abs() < 1e4) && xn[0..3].iter().all(|v| v.abs() < 1e7);
        if !ok {
            return Err(Error::UnstableSimulation {
                reason: format!(
                    "the state left its physical range at t = {:.4} s (body rate above 1e4 rad/s or position above 1e7 m)",
                    (step + 1) as f64 * cfg.dt
                ),
                max_pole_radius: f64::NAN,
            });
        }
        let stn = State::unpack(&xn);
        let dxn = derivative(p, &cfg.mount, &xn, &u);
        let fnext = specific_force_g(p, &xn, &dxn);
        sens.advance(&cfg.sensors, cfg.dt, &st.w, &stn.w, &stn.omega, &fnext, &mut rng);
        // Gusts: g += -g dt / tau + sigma sqrt(2 dt / tau) n (Gauss-Markov, stationary std sigma).
        for k in 0..3 {
            if cfg.wind.gust_std[k] > 0.0 {
                let n: f64 = randn(&mut rng);
                gust[k] += -gust[k] * cfg.dt / cfg.wind.gust_tau + cfg.wind.gust_std[k] * (2.0 * cfg.dt / cfg.wind.gust_tau).sqrt() * n;
            }
        }
        x = xn;
    }
    let mut out = Named::default();
    for (k, t) in rec {
        out.tables.insert(k.to_string(), t);
    }
    out.scalar("dt", cfg.dt);
    out.scalar("control_ts", cfg.control_ts);
    out.scalar("fs", cfg.sensors.fs);
    out.scalar("seed", cfg.seed as f64);
    out.text("mount", cfg.mount.name());
    Ok(out)
}
