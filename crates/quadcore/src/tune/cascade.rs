//! Closed-loop simulation of a polynomial plant inside the thesis' attitude cascade, or under
//! angle/rate state feedback, with references, a disturbance, response metrics and an exact
//! stability test.
//!
//! Signals at sample `k` (time `k ts`, seconds), in the order the loop computes them:
//!
//! ```text
//! rate(k)     = -sum_i a_i rate(k-i) + sum_(l>=1) b_l u(k-l)      A(q) rate = B(q) u   (b_0 = 0)
//! angle(k)    = angle(k-1) + ts rate(k)                           G1 = ts / (1 - q^-1)
//! rate_ref(k) = C1(q) (r(k) - angle(k))                           outer loop (P, PI or PID)
//! c(k)        = C2(q) (rate_ref(k) - rate(k))                     THESIS eq 4.25
//! u(k)        = sign c(k) + d(k)                                  d: disturbance at the plant input
//! ```
//!
//! State feedback (THESIS §9, Figure 5.66) replaces the two controllers by
//! `c(k) = k1 (r(k) - angle(k)) - k2 rate(k)`.
//!
//! Stability is decided on the closed-loop characteristic polynomial (in `q^-1`), obtained from
//! `1 + P C2 (1 + C1 G1) = 0` with `P = sign B / A`, `C1 = N1 / D1`, `C2 = N2 / D2`:
//!
//! ```text
//! A D2 D1 (1 - q^-1) + sign B N2 (D1 (1 - q^-1) + ts N1) = 0
//! ```
//!
//! (state feedback: `A (1 - q^-1) + sign B (k1 ts + k2 (1 - q^-1)) = 0`). The loop is stable
//! when every root lies strictly inside the unit circle. Saturation makes the loop non-linear;
//! the test then describes its small-signal behaviour, and a run that still diverges is
//! reported as [`Error::UnstableSimulation`] (values never reach inf/NaN).

use super::metrics::{effort, step_metrics, Cost, Effort, IntegralAcc, LoopMetrics, StepMetrics};
use crate::error::{check_finite, check_positive, Error, Result};
use crate::linalg::poly_roots;
use crate::sim::{dc_gain, CascadeGains, Pid};

/// Continuous parallel gains of THESIS eq 4.24 (`Kp`, `Ki` [1/s], `Kd` \[s\]), run as eq 4.25.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PidGains {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
}

impl PidGains {
    pub fn p(kp: f64) -> Self {
        PidGains { kp, ki: 0.0, kd: 0.0 }
    }
    pub fn new(kp: f64, ki: f64, kd: f64) -> Self {
        PidGains { kp, ki, kd }
    }
}

/// The control law around the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Controller {
    /// Outer angle controller C1 around the integrator, inner rate PID C2 around the plant.
    Cascade { c1: PidGains, c2: PidGains },
    /// `c = k1 (r - angle) - k2 rate`.
    StateFeedback { k1: f64, k2: f64 },
}

impl Controller {
    /// The thesis cascade: C1 proportional, C2 PID.
    pub fn cascade(g: CascadeGains) -> Self {
        Controller::Cascade { c1: PidGains::p(g.c1_kp), c2: PidGains::new(g.c2_kp, g.c2_ki, g.c2_kd) }
    }

    fn check(&self) -> Result<()> {
        let vals: Vec<(&str, f64)> = match self {
            Controller::Cascade { c1, c2 } => {
                vec![("c1_kp", c1.kp), ("c1_ki", c1.ki), ("c1_kd", c1.kd), ("c2_kp", c2.kp), ("c2_ki", c2.ki), ("c2_kd", c2.kd)]
            }
            Controller::StateFeedback { k1, k2 } => vec![("k1", *k1), ("k2", *k2)],
        };
        for (n, v) in vals {
            if !v.is_finite() {
                return Err(Error::invalid(n, v, "gains must be finite"));
            }
        }
        Ok(())
    }

    /// Weights of the two loops' criteria in the total: (1, 1) for the cascade (THESIS §9:
    /// ITAE of C1 + ITAE of C2), (1, 0) for state feedback (the angle error only: there is no
    /// rate reference).
    pub fn loop_weights(&self) -> (f64, f64) {
        match self {
            Controller::Cascade { .. } => (1.0, 1.0),
            Controller::StateFeedback { .. } => (1.0, 0.0),
        }
    }
}

/// A validated polynomial plant `A(q) y = B(q) u` with its loop sign.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    a: Vec<f64>,
    b: Vec<f64>,
    ts: f64,
    sign: f64,
}

impl Plant {
    /// `a = [a1..a_na]` (without the leading 1), `b` with its delay zeros (`b[0]` must be 0),
    /// sample time `ts` \[s\]. `sign = None` takes the sign of the steady-state gain `B(1)/A(1)`.
    pub fn new(a: &[f64], b: &[f64], ts: f64, sign: Option<f64>) -> Result<Plant> {
        check_finite("a", a)?;
        check_finite("b", b)?;
        check_positive("ts", ts)?;
        if b.iter().all(|v| *v == 0.0) {
            return Err(Error::invalid("b", "all zeros", "the plant has no input path"));
        }
        if b[0] != 0.0 {
            return Err(Error::invalid("b[0]", b[0], "a plant inside a loop needs at least one sample of delay (nk >= 1)"));
        }
        if a.len() > 512 || b.len() > 512 {
            return Err(Error::ResourceLimit { what: "plant polynomial length".into(), requested: a.len().max(b.len()), limit: 512 });
        }
        let sign = match sign {
            Some(s) if s == 1.0 || s == -1.0 => s,
            Some(s) => return Err(Error::invalid("sign", s, "must be +1 or -1")),
            None => {
                let k = dc_gain(a, b);
                if !(k.is_finite() && k != 0.0) {
                    return Err(Error::invalid(
                        "plant steady-state gain",
                        k,
                        "must be finite and non-zero to take the loop sign from it; give sign",
                    ));
                }
                k.signum()
            }
        };
        Ok(Plant { a: a.to_vec(), b: b.to_vec(), ts, sign })
    }

    pub fn a(&self) -> &[f64] {
        &self.a
    }
    pub fn b(&self) -> &[f64] {
        &self.b
    }
    pub fn ts(&self) -> f64 {
        self.ts
    }
    pub fn sign(&self) -> f64 {
        self.sign
    }
}

/// Options of the loop shared by every run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopOptions {
    /// Low-pass cut-off \[Hz\] of C2's derivative (None: plain difference).
    pub d_cutoff_hz: Option<f64>,
    /// Symmetric limit of the controller output `c` (clamping anti-windup in C2).
    pub u_limit: Option<f64>,
}

impl LoopOptions {
    fn check(&self, ts: f64) -> Result<()> {
        if let Some(fc) = self.d_cutoff_hz {
            check_positive("d_cutoff_hz", fc)?;
            if fc >= 0.5 / ts {
                return Err(Error::invalid("d_cutoff_hz", fc, "must be below the Nyquist frequency 1 / (2 ts)"));
            }
        }
        if let Some(l) = self.u_limit {
            check_positive("u_limit", l)?;
        }
        Ok(())
    }
}

/// Built-in reference shapes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReferenceShape {
    /// 0 before `t_step` \[s\], `amplitude` from then on.
    Step { amplitude: f64, t_step: f64 },
    /// `+amplitude` for the first half of each period \[s\], `-amplitude` for the second.
    Square { amplitude: f64, period: f64 },
    /// Maximal-length PRBS of `+-amplitude` (see [`crate::ident::prbs::prbs`]).
    Prbs { amplitude: f64, nbits: u32, clock: usize, state: u32 },
}

/// `n` samples of a reference at sample time `ts`.
pub fn reference(shape: ReferenceShape, n: usize, ts: f64) -> Result<Vec<f64>> {
    check_positive("ts", ts)?;
    if n > 100_000_000 {
        return Err(Error::ResourceLimit { what: "reference samples".into(), requested: n, limit: 100_000_000 });
    }
    match shape {
        ReferenceShape::Step { amplitude, t_step } => {
            if !(amplitude.is_finite() && t_step.is_finite() && t_step >= 0.0) {
                return Err(Error::invalid("step", format!("amplitude {amplitude}, t_step {t_step}"), "must be finite, t_step >= 0"));
            }
            let k0 = (t_step / ts).round() as usize;
            Ok((0..n).map(|k| if k >= k0 { amplitude } else { 0.0 }).collect())
        }
        ReferenceShape::Square { amplitude, period } => {
            if !amplitude.is_finite() {
                return Err(Error::invalid("amplitude", amplitude, "must be finite"));
            }
            check_positive("period", period)?;
            let half = ((period / ts) / 2.0).round().max(1.0) as usize;
            Ok((0..n).map(|k| if (k / half).is_multiple_of(2) { amplitude } else { -amplitude }).collect())
        }
        ReferenceShape::Prbs { amplitude, nbits, clock, state } => crate::ident::prbs::prbs(nbits, clock, amplitude, n, state),
    }
}

/// One sample of a run, handed to the sink of [`run_loop`].
#[derive(Debug, Clone, Copy, Default)]
pub struct Sample {
    pub k: usize,
    pub reference: f64,
    pub angle: f64,
    pub rate: f64,
    pub rate_ref: f64,
    /// Angle error `r - angle` (loop C1) and rate error `rate_ref - rate` (loop C2).
    pub e1: f64,
    pub e2: f64,
    /// Controller output before the sign and the disturbance.
    pub controller: f64,
    /// Plant input.
    pub u: f64,
}

fn pmul(p: &[f64], q: &[f64]) -> Vec<f64> {
    let mut r = vec![0.0; p.len() + q.len() - 1];
    for (i, a) in p.iter().enumerate() {
        for (j, b) in q.iter().enumerate() {
            r[i + j] += a * b;
        }
    }
    r
}

fn padd(p: &[f64], q: &[f64]) -> Vec<f64> {
    let mut r = vec![0.0; p.len().max(q.len())];
    for (i, a) in p.iter().enumerate() {
        r[i] += a;
    }
    for (i, b) in q.iter().enumerate() {
        r[i] += b;
    }
    r
}

fn pscale(p: &[f64], s: f64) -> Vec<f64> {
    p.iter().map(|v| v * s).collect()
}

/// `N/D` in `q^-1` of the discrete PID of eq 4.25 (`Kid = Ki ts`, `Kdd = Kd / ts`) with the
/// optional derivative low-pass `alpha / (1 - (1 - alpha) q^-1)`. Integral-free forms drop the
/// common `(1 - q^-1)` factor so that no spurious pole at z = 1 appears.
fn pid_tf(g: &PidGains, ts: f64, d_cutoff_hz: Option<f64>) -> (Vec<f64>, Vec<f64>) {
    let kid = g.ki * ts;
    let kdd = g.kd / ts;
    let delta = [1.0, -1.0];
    let (fnum, fden) = match d_cutoff_hz {
        Some(fc) if g.kd != 0.0 => {
            let alpha = ts / (ts + 1.0 / (2.0 * std::f64::consts::PI * fc));
            (vec![alpha], vec![1.0, -(1.0 - alpha)])
        }
        _ => (vec![1.0], vec![1.0]),
    };
    let d_term = pscale(&pmul(&fnum, &delta), kdd); // Kdd F (1 - q^-1)
    if g.ki == 0.0 {
        // Kp + Kdd F (1 - q^-1) = (Kp Fden + Kdd Fnum (1 - q^-1)) / Fden
        let n = padd(&pscale(&fden, g.kp), &d_term);
        (n, fden)
    } else {
        // Kp + Kid / (1 - q^-1) + Kdd F (1 - q^-1)
        let n = padd(&padd(&pscale(&pmul(&delta, &fden), g.kp), &pscale(&fden, kid)), &pmul(&d_term, &delta));
        (n, pmul(&delta, &fden))
    }
}

/// Closed-loop characteristic polynomial `[1, c1, ..., cn]` in `q^-1`.
pub fn closed_loop_poly(plant: &Plant, ctrl: &Controller, opts: &LoopOptions) -> Vec<f64> {
    let ts = plant.ts;
    let mut a = Vec::with_capacity(plant.a.len() + 1);
    a.push(1.0);
    a.extend_from_slice(&plant.a);
    let sb = pscale(&plant.b, plant.sign);
    let delta = [1.0, -1.0];
    let p = match ctrl {
        Controller::Cascade { c1, c2 } => {
            let (n1, d1) = pid_tf(c1, ts, None);
            let (n2, d2) = pid_tf(c2, ts, opts.d_cutoff_hz);
            let lhs = pmul(&pmul(&pmul(&a, &d2), &d1), &delta);
            let inner = padd(&pmul(&d1, &delta), &pscale(&n1, ts));
            padd(&lhs, &pmul(&pmul(&sb, &n2), &inner))
        }
        Controller::StateFeedback { k1, k2 } => {
            let lhs = pmul(&a, &delta);
            let fb = [k1 * ts + k2, -k2];
            padd(&lhs, &pmul(&sb, &fb))
        }
    };
    let lead = p[0];
    let mut p: Vec<f64> = p.iter().map(|v| v / lead).collect();
    while p.len() > 1 && p[p.len() - 1] == 0.0 {
        p.pop();
    }
    p
}

/// Largest modulus of the closed-loop poles (< 1: stable).
pub fn closed_loop_radius(plant: &Plant, ctrl: &Controller, opts: &LoopOptions) -> Result<f64> {
    ctrl.check()?;
    let p = closed_loop_poly(plant, ctrl, opts);
    check_finite("closed-loop polynomial", &p)?;
    let roots = poly_roots(&p[1..])
        .ok_or_else(|| Error::NoConvergence { what: "closed-loop poles".into(), reason: "the Schur iteration did not converge".into() })?;
    Ok(roots.iter().map(|(re, im)| re.hypot(*im)).fold(0.0, f64::max))
}

/// Schur-Cohn stability test of `[1, c1..cn]` (roots of `z^n + c1 z^(n-1) + ... + cn`) by the
/// step-down recursion: with `k = c_m` (the last coefficient of the degree-m polynomial),
/// `c_j <- (c_j - k c_(m-j)) / (1 - k^2)`, j = 0..m-1; all roots lie inside the unit circle iff
/// every `|k| < 1`. O(n^2), no eigenvalues. Returns None when some `1 - |k|` falls below 1e-6
/// (a root very near the circle, where the recursion loses accuracy): decide with the roots then.
pub fn schur_cohn_stable(p: &[f64]) -> Option<bool> {
    if p.is_empty() || p[0] != 1.0 || p.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut c = p.to_vec();
    let mut ambiguous = false;
    for m in (1..c.len()).rev() {
        let k = c[m] / c[0];
        if k.abs() >= 1.0 {
            return if 1.0 - k.abs() > -1e-6 { None } else { Some(false) };
        }
        if 1.0 - k.abs() < 1e-6 {
            ambiguous = true;
        }
        let d = 1.0 - k * k;
        let old: Vec<f64> = c[..=m].to_vec();
        for j in 0..m {
            c[j] = (old[j] - k * old[m - j]) / d;
        }
        c.truncate(m);
    }
    if ambiguous {
        None
    } else {
        Some(true)
    }
}

/// Largest number of samples of one recorded run ([`simulate`], and the rig of
/// [`crate::sim::run_rig`]): eight signals of 8 bytes each, 640 MB at the limit.
pub const MAX_LOOP_SAMPLES: usize = 10_000_000;

/// Margin of the stability test: radius must be below `1 - STABILITY_EPS`.
pub const STABILITY_EPS: f64 = 1e-9;

/// Runs the loop over `reference.len()` samples from rest, handing each sample to `sink`.
/// A run whose signals exceed `1e8 max(1, |r|max, |d|max)` is stopped with
/// [`Error::UnstableSimulation`].
pub fn run_loop(
    plant: &Plant,
    ctrl: &Controller,
    opts: &LoopOptions,
    reference: &[f64],
    disturbance: Option<&[f64]>,
    mut sink: impl FnMut(&Sample),
) -> Result<()> {
    ctrl.check()?;
    opts.check(plant.ts)?;
    check_finite("reference", reference)?;
    if let Some(d) = disturbance {
        check_finite("disturbance", d)?;
        if d.len() != reference.len() {
            return Err(Error::shape("disturbance", reference.len(), d.len()));
        }
    }
    let n = reference.len();
    let ts = plant.ts;
    let scale = reference.iter().chain(disturbance.unwrap_or(&[]).iter()).fold(1.0f64, |m, v| m.max(v.abs()));
    let limit = 1e8 * scale;
    let (mut c1, mut c2, sf) = match ctrl {
        Controller::Cascade { c1, c2 } => {
            let p1 = Pid::new(c1.kp, c1.ki, c1.kd, ts)?;
            let mut p2 = Pid::new(c2.kp, c2.ki, c2.kd, ts)?;
            p2.d_cutoff_hz = opts.d_cutoff_hz;
            p2.u_limit = opts.u_limit;
            (Some(p1), Some(p2), None)
        }
        Controller::StateFeedback { k1, k2 } => (None, None, Some((*k1, *k2))),
    };
    let na = plant.a.len();
    let nb = plant.b.len();
    let a_rev: Vec<f64> = plant.a.iter().rev().copied().collect();
    // b_rev[j] multiplies u(k - nb + 1 + j), i.e. b_(nb-1-j), for j = 0..nb-2.
    let b_rev: Vec<f64> = plant.b[1..].iter().rev().copied().collect();
    let mut rate = vec![0.0; n];
    let mut u = vec![0.0; n];
    let mut angle = 0.0;
    for k in 0..n {
        // Plant: A(q) rate = B(q) u, rate(k) = -sum a_i rate(k-i) + sum_(l>=1) b_l u(k-l).
        let mut y = 0.0;
        if k >= na && k + 1 >= nb {
            // Steady state: contiguous histories against the reversed coefficients.
            y -= a_rev.iter().zip(&rate[k - na..k]).map(|(c, v)| c * v).sum::<f64>();
            y += b_rev.iter().zip(&u[k + 1 - nb..k]).map(|(c, v)| c * v).sum::<f64>();
        } else {
            for i in 0..na.min(k) {
                y -= plant.a[i] * rate[k - i - 1];
            }
            for l in 1..nb.min(k + 1) {
                y += plant.b[l] * u[k - l];
            }
        }
        // G1: angle(k) = angle(k-1) + ts rate(k)  [angle units = rate units x s]
        angle += ts * y;
        let r = reference[k];
        let e1 = r - angle;
        let (rate_ref, c) = match (&mut c1, &mut c2, sf) {
            (Some(p1), Some(p2), _) => {
                let rr = p1.step(e1);
                (rr, p2.step(rr - y))
            }
            (_, _, Some((k1, k2))) => {
                let mut c = k1 * e1 - k2 * y;
                if let Some(l) = opts.u_limit {
                    c = c.clamp(-l, l);
                }
                (0.0, c)
            }
            _ => (0.0, 0.0),
        };
        let uk = plant.sign * c + disturbance.map(|d| d[k]).unwrap_or(0.0);
        if !(y.abs() < limit && angle.abs() < limit && c.abs() < limit) {
            let radius = closed_loop_radius(plant, ctrl, opts).unwrap_or(f64::NAN);
            return Err(Error::UnstableSimulation {
                reason: format!("the closed loop diverged at sample {k} (t = {:.4} s)", k as f64 * ts),
                max_pole_radius: radius,
            });
        }
        rate[k] = y;
        u[k] = uk;
        sink(&Sample { k, reference: r, angle, rate: y, rate_ref, e1, e2: rate_ref - y, controller: c, u: uk });
    }
    Ok(())
}

/// Metrics of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CascadeMetrics {
    /// Criteria of the angle error (C1) and of the rate error (C2).
    pub loop1: LoopMetrics,
    pub loop2: LoopMetrics,
    /// `w1 loop1 + w2 loop2` with [`Controller::loop_weights`].
    pub total: LoopMetrics,
    /// Step metrics of the angle on the reference's first step (None if it never steps).
    pub angle_step: Option<StepMetrics>,
    /// Effort of the controller output `c`.
    pub effort: Effort,
}

/// A recorded run.
#[derive(Debug, Clone)]
pub struct Response {
    pub ts: f64,
    pub reference: Vec<f64>,
    pub angle: Vec<f64>,
    pub rate: Vec<f64>,
    pub rate_ref: Vec<f64>,
    pub e1: Vec<f64>,
    pub e2: Vec<f64>,
    pub controller: Vec<f64>,
    pub u: Vec<f64>,
    pub sign: f64,
    pub max_pole_radius: f64,
    /// `max_pole_radius < 1`.
    pub stable: bool,
    pub metrics: CascadeMetrics,
}

/// Simulates the loop, records every signal and computes the metrics (settling band 2 %).
pub fn simulate(plant: &Plant, ctrl: &Controller, opts: &LoopOptions, reference: &[f64], disturbance: Option<&[f64]>) -> Result<Response> {
    if reference.len() < 2 {
        return Err(Error::TooShort { needed: 2, got: reference.len(), reason: "reference samples".into() });
    }
    if reference.len() > MAX_LOOP_SAMPLES {
        return Err(Error::ResourceLimit { what: "closed-loop samples".into(), requested: reference.len(), limit: MAX_LOOP_SAMPLES });
    }
    let radius = closed_loop_radius(plant, ctrl, opts)?;
    let n = reference.len();
    let mut r = Response {
        ts: plant.ts,
        reference: Vec::with_capacity(n),
        angle: Vec::with_capacity(n),
        rate: Vec::with_capacity(n),
        rate_ref: Vec::with_capacity(n),
        e1: Vec::with_capacity(n),
        e2: Vec::with_capacity(n),
        controller: Vec::with_capacity(n),
        u: Vec::with_capacity(n),
        sign: plant.sign,
        max_pole_radius: radius,
        stable: radius < 1.0 - STABILITY_EPS,
        metrics: CascadeMetrics {
            loop1: LoopMetrics::default(),
            loop2: LoopMetrics::default(),
            total: LoopMetrics::default(),
            angle_step: None,
            effort: Effort::default(),
        },
    };
    let mut acc1 = IntegralAcc::new(plant.ts);
    let mut acc2 = IntegralAcc::new(plant.ts);
    run_loop(plant, ctrl, opts, reference, disturbance, |s| {
        r.reference.push(s.reference);
        r.angle.push(s.angle);
        r.rate.push(s.rate);
        r.rate_ref.push(s.rate_ref);
        r.e1.push(s.e1);
        r.e2.push(s.e2);
        r.controller.push(s.controller);
        r.u.push(s.u);
        acc1.push(s.e1);
        acc2.push(s.e2);
    })?;
    let (w1, w2) = ctrl.loop_weights();
    let l1 = acc1.finish();
    let l2 = acc2.finish();
    super::metrics::check_criteria("rate error (loop C2)", &l2)?;
    super::metrics::check_criteria("angle error (loop C1)", &l1)?;
    let sc = |m: &LoopMetrics, w: f64| LoopMetrics { itae: w * m.itae, iae: w * m.iae, ise: w * m.ise, itse: w * m.itse };
    r.metrics = CascadeMetrics {
        loop1: l1,
        loop2: l2,
        total: sc(&l1, w1).add(&sc(&l2, w2)),
        angle_step: step_metrics(&r.reference, &r.angle, plant.ts, 0.02)?,
        effort: effort(&r.controller, plant.ts)?,
    };
    Ok(r)
}

/// How a chromosome maps to a controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Chromosome {
    /// THESIS §9 option 2: (C1 Kp, C2 Kp, C2 Ki, C2 Kd).
    Cascade,
    /// (k1, k2) of `c = k1 (r - angle) - k2 rate`.
    StateFeedback,
}

impl Chromosome {
    pub fn n_genes(&self) -> usize {
        match self {
            Chromosome::Cascade => 4,
            Chromosome::StateFeedback => 2,
        }
    }

    pub fn controller(&self, g: &[f64]) -> Result<Controller> {
        if g.len() != self.n_genes() {
            return Err(Error::shape("chromosome", self.n_genes(), g.len()));
        }
        Ok(match self {
            Chromosome::Cascade => Controller::Cascade { c1: PidGains::p(g[0]), c2: PidGains::new(g[1], g[2], g[3]) },
            Chromosome::StateFeedback => Controller::StateFeedback { k1: g[0], k2: g[1] },
        })
    }
}

/// The built-in closed-loop objective: a criterion of the run on a fixed reference.
#[derive(Debug, Clone)]
pub struct ClosedLoopObjective {
    pub plant: Plant,
    pub opts: LoopOptions,
    pub reference: Vec<f64>,
    pub disturbance: Option<Vec<f64>>,
    pub cost: Cost,
    pub chromosome: Chromosome,
}

impl ClosedLoopObjective {
    /// Checks the inputs once (so that [`Self::evaluate`] can stay allocation-light).
    pub fn new(
        plant: Plant,
        opts: LoopOptions,
        reference: Vec<f64>,
        disturbance: Option<Vec<f64>>,
        cost: Cost,
        chromosome: Chromosome,
    ) -> Result<Self> {
        opts.check(plant.ts)?;
        check_finite("reference", &reference)?;
        if reference.len() < 2 {
            return Err(Error::TooShort { needed: 2, got: reference.len(), reason: "reference samples".into() });
        }
        if let Some(d) = &disturbance {
            check_finite("disturbance", d)?;
            if d.len() != reference.len() {
                return Err(Error::shape("disturbance", reference.len(), d.len()));
            }
        }
        Ok(ClosedLoopObjective { plant, opts, reference, disturbance, cost, chromosome })
    }

    /// The weighted criterion, or None when the candidate does not stabilise the loop (poles on
    /// or outside the unit circle, or a diverging run): such candidates are rejected, not ranked.
    pub fn evaluate(&self, genes: &[f64]) -> Option<f64> {
        let ctrl = self.chromosome.controller(genes).ok()?;
        if genes.iter().any(|g| !g.is_finite()) {
            return None;
        }
        // Fast exact test first; the eigenvalue radius only when a pole is very near the circle.
        match schur_cohn_stable(&closed_loop_poly(&self.plant, &ctrl, &self.opts)) {
            Some(true) => {}
            Some(false) => return None,
            None => {
                let radius = closed_loop_radius(&self.plant, &ctrl, &self.opts).ok()?;
                if !(radius < 1.0 - STABILITY_EPS) {
                    return None;
                }
            }
        }
        let mut a1 = IntegralAcc::new(self.plant.ts);
        let mut a2 = IntegralAcc::new(self.plant.ts);
        run_loop(&self.plant, &ctrl, &self.opts, &self.reference, self.disturbance.as_deref(), |s| {
            a1.push(s.e1);
            a2.push(s.e2);
        })
        .ok()?;
        let (w1, w2) = ctrl.loop_weights();
        let j = w1 * self.cost.of(&a1.finish()) + w2 * self.cost.of(&a2.finish());
        j.is_finite().then_some(j)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{run_rig, thesis_arx10105, Rig};

    fn arx() -> Plant {
        let (a, b) = thesis_arx10105();
        Plant::new(&a, &b, 0.004, None).unwrap()
    }

    const ID: CascadeGains = CascadeGains { c1_kp: 5.0, c2_kp: 1.3, c2_ki: 0.01, c2_kd: 0.025 };

    #[test]
    fn matches_the_rig_without_noise() {
        let (a, b) = thesis_arx10105();
        let n = 2000;
        let r = reference(ReferenceShape::Square { amplitude: 20.0, period: 4.0 }, n, 0.004).unwrap();
        let rig = Rig { a, b, ts: 0.004, gains: ID, sign: None, u_limit: None, process_noise: 0.0, sensor_noise: 0.0, seed: 0 };
        let run = run_rig(&rig, &r, &vec![0.0; n]).unwrap();
        let s = simulate(&arx(), &Controller::cascade(ID), &LoopOptions::default(), &r, None).unwrap();
        for k in 0..n {
            assert!((run.angle[k] - s.angle[k]).abs() < 1e-10);
            assert!((run.u[k] - s.u[k]).abs() < 1e-10);
        }
        assert!(s.stable, "{}", s.max_pole_radius);
        assert_eq!(s.sign, -1.0);
    }

    #[test]
    fn pole_test_agrees_with_divergence() {
        let p = arx();
        let opts = LoopOptions::default();
        let good = Controller::cascade(ID);
        assert!(closed_loop_radius(&p, &good, &opts).unwrap() < 1.0);
        let flipped = Plant::new(p.a(), p.b(), p.ts(), Some(1.0)).unwrap();
        let rad = closed_loop_radius(&flipped, &good, &opts).unwrap();
        assert!(rad > 1.0);
        let r = vec![10.0; 20_000];
        match simulate(&flipped, &good, &opts, &r, None) {
            Err(Error::UnstableSimulation { max_pole_radius, .. }) => assert!((max_pole_radius - rad).abs() < 1e-12),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn pole_test_classifies_a_gain_sweep_like_the_free_response() {
        // Impulse at the plant input; a stable loop's response dies out, an unstable one grows
        // (or is stopped as diverged). Cases within 0.002 of the unit circle are skipped.
        let p = arx();
        let opts = LoopOptions { d_cutoff_hz: Some(30.0), u_limit: None };
        let n = 20_000;
        let mut d = vec![0.0; n];
        d[1] = 1.0;
        let mut seen = (0, 0);
        for i in 0..40 {
            let kp2 = 0.05 + 0.25 * i as f64;
            let ctrl = Controller::Cascade { c1: PidGains::new(3.0, 0.0, 0.0), c2: PidGains::new(kp2, 0.0, 0.02) };
            let rho = closed_loop_radius(&p, &ctrl, &opts).unwrap();
            if (rho - 1.0).abs() < 2e-3 {
                continue;
            }
            let grows = match simulate(&p, &ctrl, &opts, &vec![0.0; n], Some(&d)) {
                Err(Error::UnstableSimulation { .. }) => true,
                Ok(s) => {
                    let head = s.rate[..2000].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    let tail = s.rate[n - 2000..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    tail > head
                }
                Err(e) => panic!("{e}"),
            };
            assert_eq!(grows, rho > 1.0, "kp2 {kp2}: radius {rho}");
            if grows {
                seen.1 += 1
            } else {
                seen.0 += 1
            }
        }
        assert!(seen.0 > 3 && seen.1 > 3, "{seen:?}");
    }

    #[test]
    fn schur_cohn_agrees_with_the_roots() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut decided = 0;
        for _ in 0..2000 {
            let n = rng.random_range(1..18);
            let scale: f64 = rng.random_range(0.2..1.5);
            let p: Vec<f64> = std::iter::once(1.0).chain((0..n).map(|_| scale * rng.random_range(-1.0..1.0))).collect();
            let rho = crate::linalg::max_root_radius(&p[1..]);
            if let Some(s) = schur_cohn_stable(&p) {
                decided += 1;
                assert_eq!(s, rho < 1.0, "{p:?}: radius {rho}");
            }
        }
        assert!(decided > 1900);
        // ARX10105 with the identification gains: a pole at radius 0.99997 is still decided or deferred, never wrong.
        let p = closed_loop_poly(&arx(), &Controller::cascade(ID), &LoopOptions::default());
        assert_ne!(schur_cohn_stable(&p), Some(false));
    }

    #[test]
    fn thesis_state_feedback_is_stable_and_tracks() {
        let p = arx();
        let ctrl = Controller::StateFeedback { k1: 6.72, k2: 1.44 };
        let r = vec![1.0; 5000];
        let s = simulate(&p, &ctrl, &LoopOptions::default(), &r, None).unwrap();
        assert!(s.stable);
        // Type-1 loop (integrator G1): zero steady-state angle error on a step.
        assert!(s.metrics.angle_step.unwrap().steady_state_error.abs() < 1e-3);
        assert_eq!(s.metrics.total.itae, s.metrics.loop1.itae);
    }

    #[test]
    fn objective_rejects_destabilising_candidates() {
        let r = reference(ReferenceShape::Square { amplitude: 20.0, period: 5.0 }, 2500, 0.004).unwrap();
        let obj = ClosedLoopObjective::new(arx(), LoopOptions::default(), r, None, Cost::Itae, Chromosome::Cascade).unwrap();
        let j = obj.evaluate(&[5.0, 1.3, 0.01, 0.025]).unwrap();
        assert!(j > 0.0 && j.is_finite());
        assert!(obj.evaluate(&[5.0, 40.0, 0.0, 0.0]).is_none());
        assert!(obj.evaluate(&[f64::NAN, 1.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn bad_inputs() {
        let (a, b) = thesis_arx10105();
        assert!(matches!(Plant::new(&a, &[0.5, 1.0], 0.004, None), Err(Error::InvalidParameter { .. })));
        assert!(matches!(Plant::new(&a, &b, 0.0, None), Err(Error::InvalidParameter { .. })));
        assert!(matches!(Plant::new(&[f64::NAN], &b, 0.004, None), Err(Error::NonFinite { .. })));
        assert!(matches!(Plant::new(&[-1.0], &[0.0, 1.0], 0.004, None), Err(Error::InvalidParameter { .. })));
        let p = arx();
        let bad = Controller::Cascade { c1: PidGains::p(f64::NAN), c2: PidGains::p(1.0) };
        assert!(matches!(simulate(&p, &bad, &LoopOptions::default(), &[1.0; 10], None), Err(Error::InvalidParameter { .. })));
        assert!(matches!(
            simulate(&p, &Controller::cascade(ID), &LoopOptions::default(), &[1.0; 10], Some(&[0.0; 9])),
            Err(Error::Shape { .. })
        ));
        let o = LoopOptions { d_cutoff_hz: Some(500.0), u_limit: None };
        assert!(simulate(&p, &Controller::cascade(ID), &o, &[1.0; 10], None).is_err());
    }

    mod fuzz {
        use super::*;
        use crate::sim::thesis_arx10105;
        use proptest::prelude::*;

        fn extreme() -> impl Strategy<Value = f64> {
            prop_oneof![
                6 => -10.0f64..10.0,
                1 => Just(0.0),
                1 => Just(f64::NAN),
                1 => Just(f64::NEG_INFINITY),
                1 => Just(1e300),
                1 => Just(-1e300),
                1 => Just(1e-300),
            ]
        }

        fn finite(r: &Response) -> bool {
            let m = &r.metrics;
            let sig = [&r.angle, &r.rate, &r.rate_ref, &r.e1, &r.e2, &r.controller, &r.u].iter().all(|v| v.iter().all(|x| x.is_finite()));
            let crit = [m.loop1, m.loop2, m.total].iter().all(|l| [l.itae, l.iae, l.ise, l.itse].iter().all(|x| x.is_finite()));
            sig && crit && m.effort.energy.is_finite() && m.effort.total_variation.is_finite() && r.max_pole_radius.is_finite()
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(300))]
            /// Extreme options give an error, extreme signals an error or a finite run; no panic.
            #[test]
            fn simulate_never_panics(ts in extreme(), sign in proptest::option::of(extreme()),
                                     fc in proptest::option::of(extreme()), u_limit in proptest::option::of(extreme()),
                                     g in proptest::collection::vec(extreme(), 6), a_scale in extreme(),
                                     reference in proptest::collection::vec(extreme(), 0..50), sf in any::<bool>()) {
                let (mut a, b) = thesis_arx10105();
                a[0] *= a_scale;
                let ctrl = if sf {
                    Controller::StateFeedback { k1: g[0], k2: g[1] }
                } else {
                    Controller::Cascade { c1: PidGains::new(g[0], g[1], g[2]), c2: PidGains::new(g[3], g[4], g[5]) }
                };
                let opts = LoopOptions { d_cutoff_hz: fc, u_limit };
                let out = Plant::new(&a, &b, ts, sign).and_then(|p| simulate(&p, &ctrl, &opts, &reference, None));
                let bad = !(ts.is_finite() && ts > 0.0 && a_scale.is_finite())
                    || sign.is_some_and(|s| s != 1.0 && s != -1.0)
                    || fc.is_some_and(|f| !(f.is_finite() && f > 0.0))
                    || u_limit.is_some_and(|l| !(l.is_finite() && l > 0.0))
                    // state feedback reads k1, k2 only; the cascade all six gains
                    || g.iter().take(if sf { 2 } else { 6 }).any(|v| !v.is_finite())
                    || reference.iter().any(|v| !v.is_finite())
                    || reference.len() < 2;
                if bad {
                    prop_assert!(out.is_err());
                }
                if let Ok(r) = out {
                    prop_assert!(finite(&r));
                }
            }
        }
    }
}
