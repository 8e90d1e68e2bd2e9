//! Closed-loop simulation of identified models inside the thesis' attitude cascade.
//!
//! Owns: the single-axis identification rig ([`run_rig`]), the discrete PID and cascade gains it
//! shares with [`crate::tune`] and [`crate::quadsim`], and the thesis' ARX10105 plant. Leaves to
//! others: cascade metrics and GA tuning ([`crate::tune`]), the 6-DOF aircraft ([`crate::quadsim`]).
//!
//! The cascade of THESIS §7 (Figure 5.47), one axis, sample time `ts`:
//!
//! ```text
//! ref --(+)-- C1 (angle P) --(+)-- C2 (rate PID) --[sign]--(+)-- G2 (rate plant) --+-- rate
//!       |-                    |-                         excitation                 |
//!       +---- angle <- G1 = integrator <-------------------------------------------+
//! ```
//!
//! C2 is the discrete PID of eq 4.25, `u(k) = Kpd e(k) + Kid sum e + Kdd (e(k) - e(k-1))` with
//! `Kpd = Kp`, `Kid = Ki ts`, `Kdd = Kd / ts` from the continuous gains. The plant is a
//! polynomial model `A(q) rate = B(q) u + v`. Its steady-state gain may be negative (the rig's
//! sign convention); `sign` multiplies the controller output so that positive gains close a
//! negative-feedback loop. The excitation (a PRBS in identification runs) is added at the plant
//! input, after the sign, as in the thesis.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::error::{check_finite, check_positive, Error, Result};
use crate::linalg::max_root_radius;

/// Discrete PID of THESIS eq 4.25 with optional derivative low-pass, integrator clamping and
/// output saturation.
#[derive(Debug, Clone)]
pub struct Pid {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    pub ts: f64,
    /// Derivative low-pass cut-off in Hz (None: unfiltered difference).
    pub d_cutoff_hz: Option<f64>,
    /// Output limit (symmetric); the integrator stops growing while the output is clamped.
    pub u_limit: Option<f64>,
    integral: f64,
    e_prev: f64,
    d_state: f64,
    first: bool,
}

impl Pid {
    /// From continuous parallel gains (Kp, Ki [1/s], Kd \[s\]).
    pub fn new(kp: f64, ki: f64, kd: f64, ts: f64) -> Result<Pid> {
        for (n, v) in [("kp", kp), ("ki", ki), ("kd", kd)] {
            if !v.is_finite() {
                return Err(Error::invalid(n, v, "must be finite"));
            }
        }
        check_positive("ts", ts)?;
        Ok(Pid { kp, ki, kd, ts, d_cutoff_hz: None, u_limit: None, integral: 0.0, e_prev: 0.0, d_state: 0.0, first: true })
    }

    /// One step with error `e`; returns the controller output.
    pub fn step(&mut self, e: f64) -> f64 {
        let kid = self.ki * self.ts;
        let kdd = self.kd / self.ts;
        let de = if self.first { 0.0 } else { e - self.e_prev };
        self.first = false;
        let d = match self.d_cutoff_hz {
            Some(fc) => {
                // First-order low-pass on the difference, alpha = ts / (ts + 1 / (2 pi fc)).
                let alpha = self.ts / (self.ts + 1.0 / (2.0 * std::f64::consts::PI * fc));
                self.d_state += alpha * (de - self.d_state);
                self.d_state
            }
            None => de,
        };
        let integral_next = self.integral + e;
        let mut u = self.kp * e + kid * integral_next + kdd * d;
        match self.u_limit {
            Some(lim) if u.abs() > lim => {
                // max/min rather than clamp: a limit that is not > 0 (refused by every entry
                // point) must not panic here.
                u = u.max(-lim).min(lim);
                // Clamping anti-windup: keep the integral only if it pulls the output back.
                if (e > 0.0) != (u > 0.0) {
                    self.integral = integral_next;
                }
            }
            _ => self.integral = integral_next,
        }
        self.e_prev = e;
        u
    }
}

/// Gains of the cascade: C1 proportional on the angle, C2 PID on the rate (continuous form).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CascadeGains {
    pub c1_kp: f64,
    pub c2_kp: f64,
    pub c2_ki: f64,
    pub c2_kd: f64,
}

/// The single-axis identification rig.
#[derive(Debug, Clone)]
pub struct Rig {
    /// Plant `[a1..a_na]`.
    pub a: Vec<f64>,
    /// Plant B with delay zeros; `b[0]` must be 0 (no direct feedthrough inside a loop).
    pub b: Vec<f64>,
    pub ts: f64,
    pub gains: CascadeGains,
    /// +1 or -1; `None` takes the sign of the plant's steady-state gain.
    pub sign: Option<f64>,
    /// Controller output limit.
    pub u_limit: Option<f64>,
    /// Standard deviation of the white equation disturbance `v` (process noise, rate units).
    pub process_noise: f64,
    /// Standard deviation of the rate sensor noise.
    pub sensor_noise: f64,
    pub seed: u64,
}

/// Everything recorded in one run.
#[derive(Debug, Clone)]
pub struct RigRun {
    pub reference: Vec<f64>,
    pub angle: Vec<f64>,
    pub rate: Vec<f64>,
    /// Rate as the gyro measures it (rate + sensor noise): the identification output.
    pub rate_measured: Vec<f64>,
    /// Plant input (signed controller output + excitation): the identification input.
    pub u: Vec<f64>,
    pub controller: Vec<f64>,
    pub sign: f64,
    pub seed: u64,
}

/// Steady-state gain `B(1) / A(1)`.
pub fn dc_gain(a: &[f64], b: &[f64]) -> f64 {
    b.iter().sum::<f64>() / (1.0 + a.iter().sum::<f64>())
}

/// Runs the rig for `reference.len()` samples with the excitation added at the plant input.
pub fn run_rig(rig: &Rig, reference: &[f64], excitation: &[f64]) -> Result<RigRun> {
    check_finite("a", &rig.a)?;
    check_finite("b", &rig.b)?;
    check_finite("reference", reference)?;
    check_finite("excitation", excitation)?;
    check_positive("ts", rig.ts)?;
    if reference.len() != excitation.len() {
        return Err(Error::shape("excitation", reference.len(), excitation.len()));
    }
    if reference.len() > crate::tune::cascade::MAX_LOOP_SAMPLES {
        return Err(Error::ResourceLimit {
            what: "rig samples".into(),
            requested: reference.len(),
            limit: crate::tune::cascade::MAX_LOOP_SAMPLES,
        });
    }
    if let Some(l) = rig.u_limit {
        check_positive("u_limit", l)?;
    }
    if rig.b.first().copied().unwrap_or(0.0) != 0.0 {
        return Err(Error::invalid("b[0]", rig.b[0], "a plant inside a loop needs at least one sample of delay (nk >= 1)"));
    }
    for (n, v) in [("process_noise", rig.process_noise), ("sensor_noise", rig.sensor_noise)] {
        if !(v >= 0.0 && v.is_finite()) {
            return Err(Error::invalid(n, v, "must be finite and >= 0"));
        }
    }
    let g = rig.gains;
    let sign = match rig.sign {
        Some(s) if s == 1.0 || s == -1.0 => s,
        Some(s) => return Err(Error::invalid("sign", s, "must be +1 or -1")),
        None => {
            let k = dc_gain(&rig.a, &rig.b);
            if !(k.is_finite() && k != 0.0) {
                return Err(Error::invalid("plant steady-state gain", k, "must be finite and non-zero to take the loop sign from it"));
            }
            k.signum()
        }
    };
    let mut c2 = Pid::new(g.c2_kp, g.c2_ki, g.c2_kd, rig.ts)?;
    c2.u_limit = rig.u_limit;
    if !g.c1_kp.is_finite() {
        return Err(Error::invalid("c1_kp", g.c1_kp, "must be finite"));
    }
    let n = reference.len();
    let mut rng = ChaCha8Rng::seed_from_u64(rig.seed);
    let nd = Normal::new(0.0, 1.0).map_err(|e| Error::invalid("noise", e, "normal distribution"))?;
    let mut run = RigRun {
        reference: reference.to_vec(),
        angle: vec![0.0; n],
        rate: vec![0.0; n],
        rate_measured: vec![0.0; n],
        u: vec![0.0; n],
        controller: vec![0.0; n],
        sign,
        seed: rig.seed,
    };
    let mut angle = 0.0;
    for t in 0..n {
        // Plant output from past outputs and past inputs (b[0] = 0).
        let mut r = rig.process_noise * nd.sample(&mut rng);
        for (i, ai) in rig.a.iter().enumerate() {
            if t > i {
                r -= ai * run.rate[t - i - 1];
            }
        }
        for (l, bl) in rig.b.iter().enumerate().skip(1) {
            if t >= l {
                r += bl * run.u[t - l];
            }
        }
        if !(r.abs() < 1e12) {
            return Err(Error::UnstableSimulation {
                reason: format!("the closed loop diverged at sample {t}"),
                max_pole_radius: max_root_radius(&rig.a),
            });
        }
        run.rate[t] = r;
        let meas = r + rig.sensor_noise * nd.sample(&mut rng);
        run.rate_measured[t] = meas;
        // G1: the angle integrates the rate.
        angle += rig.ts * r;
        run.angle[t] = angle;
        let rate_ref = g.c1_kp * (reference[t] - angle);
        let c = c2.step(rate_ref - meas);
        run.controller[t] = c;
        run.u[t] = sign * c + excitation[t];
        if !(run.u[t].is_finite() && angle.is_finite() && meas.is_finite()) {
            // Finite inputs near the float range (a reference of 1e300) overflow here.
            return Err(Error::UnstableSimulation {
                reason: format!("the loop's signals overflow the float range at sample {t}; rescale the reference and excitation"),
                max_pole_radius: max_root_radius(&rig.a),
            });
        }
    }
    Ok(run)
}

/// ARX10105, the thesis' roll/pitch rate model (Table 5.16): na = nb = 10, nk = 5, ts = 0.004 s.
pub fn thesis_arx10105() -> (Vec<f64>, Vec<f64>) {
    let a = vec![-0.579, -0.115, -0.571, -0.010, 0.0728, 0.035, -0.012, 0.075, 0.052, 0.055];
    let mut b = vec![0.0; 5];
    b.extend_from_slice(&[-0.005, -0.004, -0.004, -0.003, -0.002, -0.002, -0.0017, -0.0008, -0.0007, -0.0007]);
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pid_matches_eq_4_25_by_hand() {
        let mut p = Pid::new(1.3, 0.01, 0.025, 0.004).unwrap();
        let e = [1.0, 0.5, -0.25];
        let mut sum = 0.0;
        let mut prev = None;
        for &ek in &e {
            sum += ek;
            let d = prev.map(|p: f64| ek - p).unwrap_or(0.0);
            let expect = 1.3 * ek + 0.01 * 0.004 * sum + 0.025 / 0.004 * d;
            assert!((p.step(ek) - expect).abs() < 1e-14);
            prev = Some(ek);
        }
    }

    #[test]
    fn thesis_loop_is_stable_and_tracks_the_angle() {
        let (a, b) = thesis_arx10105();
        assert!((dc_gain(&a, &b) + 8.5357).abs() < 1e-3);
        let rig = Rig {
            a,
            b,
            ts: 0.004,
            gains: CascadeGains { c1_kp: 5.0, c2_kp: 1.3, c2_ki: 0.01, c2_kd: 0.025 },
            sign: None,
            u_limit: None,
            process_noise: 0.0,
            sensor_noise: 0.0,
            seed: 1,
        };
        let n = 2500;
        let reference = vec![10.0; n];
        let run = run_rig(&rig, &reference, &vec![0.0; n]).unwrap();
        assert_eq!(run.sign, -1.0);
        // The angle loop has an integrator: zero steady-state error on a step.
        assert!((run.angle[n - 1] - 10.0).abs() < 0.05, "{}", run.angle[n - 1]);
        // The wrong sign destabilises it.
        let bad = Rig { sign: Some(1.0), ..rig };
        assert!(matches!(run_rig(&bad, &vec![10.0; 20_000], &vec![0.0; 20_000]), Err(Error::UnstableSimulation { .. })));
    }

    #[test]
    fn oversized_run_is_refused_before_allocating_outputs() {
        let (a, b) = thesis_arx10105();
        let rig = Rig {
            a,
            b,
            ts: 0.004,
            gains: CascadeGains { c1_kp: 5.0, c2_kp: 1.3, c2_ki: 0.01, c2_kd: 0.025 },
            sign: None,
            u_limit: None,
            process_noise: 0.0,
            sensor_noise: 0.0,
            seed: 1,
        };
        let n = crate::tune::cascade::MAX_LOOP_SAMPLES + 1;
        let z = vec![0.0; n];
        assert!(matches!(run_rig(&rig, &z, &z), Err(Error::ResourceLimit { .. })));
    }

    mod fuzz {
        use super::*;
        use proptest::prelude::*;

        fn extreme() -> impl Strategy<Value = f64> {
            prop_oneof![
                6 => -10.0f64..10.0,
                1 => Just(0.0),
                1 => Just(f64::NAN),
                1 => Just(f64::INFINITY),
                1 => Just(1e300),
                1 => Just(-1e300),
                1 => Just(1e-300),
            ]
        }

        fn all_finite(r: &RigRun) -> bool {
            [&r.angle, &r.rate, &r.rate_measured, &r.u, &r.controller].iter().all(|v| v.iter().all(|x| x.is_finite()))
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(300))]
            /// Extreme options are refused with an error; extreme signals give an error or a
            /// finite run; nothing panics.
            #[test]
            fn rig_never_panics(ts in extreme(), u_limit in proptest::option::of(extreme()), sign in proptest::option::of(extreme()),
                                c1 in extreme(), c2 in extreme(), ki in extreme(), kd in extreme(),
                                noise in extreme(), reference in proptest::collection::vec(extreme(), 0..60)) {
                let (a, b) = thesis_arx10105();
                let rig = Rig {
                    a,
                    b,
                    ts,
                    gains: CascadeGains { c1_kp: c1, c2_kp: c2, c2_ki: ki, c2_kd: kd },
                    sign,
                    u_limit,
                    process_noise: noise,
                    sensor_noise: 0.0,
                    seed: 3,
                };
                let exc = vec![0.0; reference.len()];
                let out = run_rig(&rig, &reference, &exc);
                let bad_option = !(ts.is_finite() && ts > 0.0)
                    || u_limit.is_some_and(|l| !(l.is_finite() && l > 0.0))
                    || sign.is_some_and(|s| s != 1.0 && s != -1.0)
                    || !(noise.is_finite() && noise >= 0.0)
                    || [c1, c2, ki, kd].iter().any(|g| !g.is_finite())
                    || reference.iter().any(|r| !r.is_finite());
                if bad_option {
                    prop_assert!(out.is_err());
                }
                if let Ok(run) = out {
                    prop_assert!(all_finite(&run));
                }
            }
        }
    }
}
