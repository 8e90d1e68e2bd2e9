//! The complementary filter as flown (THESIS eq 5.2, 3.24-3.31) with optional first-order
//! pre-filters.
//!
//! Accelerometer angles (rad): `roll_acc = atan(ay / sqrt(ax^2 + az^2))`,
//! `pitch_acc = atan(-ax / sqrt(ay^2 + az^2))`. The state starts at the accelerometer angles
//! of sample 0; for k >= 1, `angle_k = beta (angle_(k-1) + gyro_k ts) + (1 - beta) acc_angle_k`,
//! roll from gyro x and pitch from gyro y (small-angle, as flown), `beta = tau / (ts + tau)`.
//!
//! Time stamps: [`Complementary::step_dt`] and [`complementary_dt`] integrate each sample over
//! its own interval `dt_k` (s): `angle_k = beta_k (angle_(k-1) + gyro_k dt_k) + (1 - beta_k)
//! acc_angle_k`, with `beta_k = tau / (dt_k + tau)` when the filter was built from a time
//! constant ([`Complementary::with_tau`]) and the fixed `beta` otherwise; the pre-filters use
//! `alpha_k = dt_k / (RC + dt_k)` and `gamma_k = RC / (RC + dt_k)` likewise.

use crate::error::{check_positive, Error, Result};

/// First-order low-pass `y_k = y_(k-1) + alpha (x_k - y_(k-1))`, `alpha = ts / (RC + ts)`,
/// `RC = 1 / (2 pi fc)`; starts at `y_0 = x_0`.
#[derive(Debug, Clone, Copy)]
pub struct LowPass {
    alpha: f64,
    rc: f64,
    y: [f64; 3],
    started: bool,
}

impl LowPass {
    pub fn new(cutoff_hz: f64, ts: f64) -> Result<LowPass> {
        check_positive("cutoff", cutoff_hz)?;
        check_positive("ts", ts)?;
        let rc = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz);
        Ok(LowPass { alpha: ts / (rc + ts), rc, y: [0.0; 3], started: false })
    }

    /// One sample `dt` (s) after the previous one: `alpha = dt / (RC + dt)`.
    #[inline]
    pub fn step_dt(&mut self, x: &[f64; 3], dt: f64) -> [f64; 3] {
        let keep = self.alpha;
        self.alpha = dt / (self.rc + dt);
        let y = self.step(x);
        self.alpha = keep;
        y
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
    rc: f64,
    y: [f64; 3],
    x: [f64; 3],
}

impl HighPass {
    pub fn new(cutoff_hz: f64, ts: f64) -> Result<HighPass> {
        check_positive("cutoff", cutoff_hz)?;
        check_positive("ts", ts)?;
        let rc = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz);
        Ok(HighPass { gamma: rc / (rc + ts), rc, y: [0.0; 3], x: [0.0; 3] })
    }

    /// One sample `dt` (s) after the previous one: `gamma = RC / (RC + dt)`.
    #[inline]
    pub fn step_dt(&mut self, x: &[f64; 3], dt: f64) -> [f64; 3] {
        let keep = self.gamma;
        self.gamma = self.rc / (self.rc + dt);
        let y = self.step(x);
        self.gamma = keep;
        y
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

/// `atan(n_j / d_j)` (rad) of two lanes with `n_j, d_j >= 0` and `r = sqrt(n_j^2 + d_j^2)`
/// (the same for both lanes: the accelerometer norm), to a few units in the last place, with
/// no branch so that both lanes run in one vector register.
///
/// With `lo = min(n, d)`, `hi = max(n, d)` and `z = lo / hi` in [0, 1]
/// (`atan(n/d) = pi/2 - atan(d/n)` when `n > d`), the half-angle identity
/// `atan(z) = 2 atan(z / (1 + sqrt(1 + z^2))) = 2 atan(w)`, `w = lo / (hi + r)`, needs one
/// division and brings `w` into [0, tan(pi/8)]; there `atan(w) = w + w^3 P(w^2)` with `P` the
/// degree-10 Chebyshev interpolant of `(atan(sqrt s) - sqrt s) / s^(3/2)` on
/// `[0, tan(pi/8)^2]`, evaluated by Estrin's scheme (relative error of the angle below 5e-18 before rounding). `0/0` (an
/// accelerometer sample of zero norm) gives NaN.
#[inline(always)]
fn atan_pair(n: [f64; 2], d: [f64; 2], r: f64) -> [f64; 2] {
    const P: [f64; 11] = [
        -0.3333333333333333,
        0.1999999999999552,
        -0.14285714284666542,
        0.11111111015256361,
        -0.09090904578123903,
        0.07692183190826087,
        -0.06664511447381948,
        0.0585814891280221,
        -0.0508544973794026,
        0.03923165829558719,
        -0.01917688711906226,
    ];
    let mut out = [0.0; 2];
    for j in 0..2 {
        let lo = n[j].min(d[j]);
        let hi = n[j].max(d[j]);
        let w = lo / (hi + r);
        let s = w * w;
        // Estrin's scheme (short dependency chain): pairs, then powers s^2, s^4, s^8.
        let s2 = s * s;
        let s4 = s2 * s2;
        let q01 = P[0] + P[1] * s;
        let q23 = P[2] + P[3] * s;
        let q45 = P[4] + P[5] * s;
        let q67 = P[6] + P[7] * s;
        let q89 = P[8] + P[9] * s;
        let p = (q01 + s2 * q23) + s4 * ((q45 + s2 * q67) + s4 * (q89 + s2 * P[10]));
        let a = 2.0 * (w + w * s * p);
        out[j] = if n[j] > d[j] { std::f64::consts::FRAC_PI_2 - a } else { a };
    }
    out
}

/// Accelerometer roll and pitch as flown (rad): `roll = atan(ay / sqrt(ax^2 + az^2))`,
/// `pitch = atan(-ax / sqrt(ay^2 + az^2))`, evaluated as `sign(num) atan(|num| / den)`.
#[inline]
pub fn acc_angles(a: &[f64; 3]) -> [f64; 2] {
    let (x2, y2, z2) = (a[0] * a[0], a[1] * a[1], a[2] * a[2]);
    let num = [a[1], -a[0]];
    let den = [(x2 + z2).sqrt(), (y2 + z2).sqrt()];
    // |a| (same unit as a) closes both right triangles: num^2 + den^2 = |a|^2
    let r = (x2 + y2 + z2).sqrt();
    let t = atan_pair([num[0].abs(), num[1].abs()], den, r);
    [t[0].copysign(num[0]), t[1].copysign(num[1])]
}

/// Streaming complementary filter.
#[derive(Debug, Clone)]
pub struct Complementary {
    pub ts: f64,
    pub beta: f64,
    /// `beta ts` (s) and `1 - beta`: eq 5.2 is evaluated as
    /// `angle_k = beta angle_(k-1) + (beta ts gyro_k + (1 - beta) acc_angle_k)`.
    bts: f64,
    cb: f64,
    /// Time constant (s) when built by [`Complementary::with_tau`]: `beta_k = tau / (dt_k + tau)`.
    tau: Option<f64>,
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
        Ok(Complementary { ts, beta, bts: beta * ts, cb: 1.0 - beta, tau: None, angle: [0.0; 2], started: false, acc_lp, gyro_lp, gyro_hp })
    }

    /// The filter with time constant `tau` (s): `beta = tau / (ts + tau)` at the nominal
    /// interval, and `beta_k = tau / (dt_k + tau)` in [`Complementary::step_dt`].
    pub fn with_tau(ts: f64, tau: f64, opts: &ComplementaryOptions) -> Result<Complementary> {
        let beta = Complementary::beta_from_tau(tau, ts)?;
        let mut f = Complementary::new(ts, beta, opts)?;
        f.tau = Some(tau);
        Ok(f)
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

    /// One sample `dt` (s) after the previous one (see the module documentation).
    pub fn step_dt(&mut self, gyro: &[f64; 3], acc: &[f64; 3], dt: f64) -> Result<[f64; 2]> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::invalid("dt", dt, "sample interval must be finite and > 0 s"));
        }
        if gyro.iter().chain(acc.iter()).any(|v| !v.is_finite()) {
            return Err(Error::NonFinite { channel: "gyro/acc sample".into(), index: 0, count: 1 });
        }
        let a = match &mut self.acc_lp {
            Some(f) => f.step_dt(acc, dt),
            None => *acc,
        };
        let aa = acc_angles(&a);
        if !(aa[0].is_finite() && aa[1].is_finite()) {
            return Err(Error::Calibration { reason: "accelerometer sample with zero norm: roll/pitch undefined".into() });
        }
        let mut g = *gyro;
        if let Some(f) = &mut self.gyro_lp {
            g = f.step_dt(&g, dt);
        }
        if let Some(f) = &mut self.gyro_hp {
            g = f.step_dt(&g, dt);
        }
        if !self.started {
            self.angle = aa;
            self.started = true;
        } else {
            let beta = self.tau.map_or(self.beta, |tau| tau / (dt + tau));
            for j in 0..2 {
                self.angle[j] = beta * (self.angle[j] + g[j] * dt) + (1.0 - beta) * aa[j];
            }
        }
        Ok(self.angle)
    }

    /// The input term of eq 5.2, `u = beta ts gyro + (1 - beta) acc_angle` (rad).
    #[inline(always)]
    fn input(&self, g: &[f64; 3], aa: &[f64; 2]) -> [f64; 2] {
        [self.bts * g[0] + self.cb * aa[0], self.bts * g[1] + self.cb * aa[1]]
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
            let u = self.input(&g, aa);
            self.angle[0] = self.beta * self.angle[0] + u[0];
            self.angle[1] = self.beta * self.angle[1] + u[1];
        }
        self.angle
    }
}

/// First non-finite value of rows `x`: (flat index `3 k + j`, count).
fn first_non_finite(x: &[[f64; 3]]) -> Option<(usize, usize)> {
    let flat = x.as_flattened();
    let first = flat.iter().position(|v| !v.is_finite())?;
    Some((first, flat[first..].iter().filter(|v| !v.is_finite()).count()))
}

fn annotate(e: Error, k: usize) -> Error {
    match e {
        Error::NonFinite { channel, count, .. } => Error::NonFinite { channel, index: k, count },
        Error::Calibration { reason } => Error::Calibration { reason: format!("sample {k}: {reason}") },
        o => o,
    }
}

/// The array form with one interval per sample (s): `dt[k]` is the time from sample `k - 1` to
/// sample `k` (`dt[0]` only enters the pre-filters' first step; sample 0 initialises the
/// angles); each sample is a [`Complementary::step_dt`] of `filter`
/// (built by [`Complementary::new`] or [`Complementary::with_tau`]). Errors carry the sample
/// index (non-finite values: the flat index `3 k + j`, as in [`complementary_into`]).
pub fn complementary_dt(filter: &mut Complementary, gyro: &[[f64; 3]], acc: &[[f64; 3]], dt: &[f64]) -> Result<Vec<[f64; 2]>> {
    if gyro.len() != acc.len() {
        return Err(Error::shape("gyro vs acc samples", acc.len(), gyro.len()));
    }
    crate::filters::attitude::check_intervals(dt, acc.len())?;
    for (name, x) in [("gyro", gyro), ("acc", acc)] {
        if let Some((index, count)) = first_non_finite(x) {
            return Err(Error::NonFinite { channel: name.into(), index, count });
        }
    }
    let mut out = Vec::with_capacity(acc.len());
    for k in 0..acc.len() {
        out.push(filter.step_dt(&gyro[k], &acc[k], dt[k]).map_err(|e| annotate(e, k))?);
    }
    Ok(out)
}

/// Samples per parallel block of the array form.
const BLOCK: usize = 16_384;

/// The array form; returns `[roll, pitch]` per sample. See [`complementary_into`].
pub fn complementary(gyro: &[[f64; 3]], acc: &[[f64; 3]], ts: f64, beta: f64, opts: &ComplementaryOptions) -> Result<Vec<[f64; 2]>> {
    let mut out = vec![[0.0; 2]; acc.len()];
    complementary_into(gyro, acc, ts, beta, opts, &mut out)?;
    Ok(out)
}

/// The array form writing into `out` (one row per sample); the numbers are those of stepping
/// one [`Complementary`] over the samples, bit for bit.
///
/// Non-finite inputs fail with [`Error::NonFinite`] whose `index` is the flat index `3 k + j`
/// of the first offending value of the (N, 3) channel (gyro checked before acc).
///
/// Without an accelerometer pre-filter the per-sample work is independent: a parallel pass over
/// blocks checks finiteness and writes the input term `u_k` of eq 5.2 (the accelerometer
/// angles, the same [`acc_angles`] as `step`) into `out`; a serial pass then runs
/// `angle_k = beta angle_(k-1) + u_k` in place. No per-sample allocation.
// `v - v` is deliberate throughout: it is 0 for finite v and NaN for NaN and +-Inf, the
// branch-free finiteness screen of the vectorised passes.
#[allow(clippy::eq_op)]
pub fn complementary_into(
    gyro: &[[f64; 3]],
    acc: &[[f64; 3]],
    ts: f64,
    beta: f64,
    opts: &ComplementaryOptions,
    out: &mut [[f64; 2]],
) -> Result<()> {
    if gyro.len() != acc.len() {
        return Err(Error::shape("gyro vs acc samples", acc.len(), gyro.len()));
    }
    if out.len() != acc.len() {
        return Err(Error::shape("output rows", acc.len(), out.len()));
    }
    let mut f = Complementary::new(ts, beta, opts)?;
    let plain = opts.acc_lowpass.is_none() && opts.gyro_lowpass.is_none() && opts.gyro_highpass.is_none();
    for (name, x) in [("gyro", gyro), ("acc", acc)] {
        // A cheap vectorised screen first (v - v is NaN exactly for NaN and +-Inf).
        let screen = || x.as_flattened().iter().fold(0.0, |s, v| s + (v - v));
        if opts.acc_lowpass.is_some() && screen().is_nan() {
            if let Some((index, count)) = first_non_finite(x) {
                return Err(Error::NonFinite { channel: name.into(), index, count });
            }
        }
    }
    if opts.acc_lowpass.is_some() {
        for (k, (g, a)) in gyro.iter().zip(acc).enumerate() {
            out[k] = f.step(g, a).map_err(|e| annotate(e, k))?;
        }
        return Ok(());
    }
    use rayon::prelude::*;
    let (bts, cb) = (f.bts, f.cb);
    // Pass 1 (parallel): u_k (or the plain angles when the gyro is pre-filtered) and screens.
    let flags = out
        .par_chunks_mut(BLOCK)
        .zip(acc.par_chunks(BLOCK))
        .zip(gyro.par_chunks(BLOCK))
        .map(|((o, a), g)| {
            let (mut sg, mut sa, mut su) = (0.0f64, 0.0f64, 0.0f64);
            for ((o, a), g) in o.iter_mut().zip(a).zip(g) {
                sg += (g[0] - g[0]) + (g[1] - g[1]) + (g[2] - g[2]);
                sa += (a[0] - a[0]) + (a[1] - a[1]) + (a[2] - a[2]);
                let aa = acc_angles(a);
                su += (aa[0] - aa[0]) + (aa[1] - aa[1]);
                *o = if plain { [bts * g[0] + cb * aa[0], bts * g[1] + cb * aa[1]] } else { aa };
            }
            (sg.is_nan(), sa.is_nan(), su.is_nan())
        })
        .reduce(|| (false, false, false), |x, y| (x.0 | y.0, x.1 | y.1, x.2 | y.2));
    for (bad, name, x) in [(flags.0, "gyro", gyro), (flags.1, "acc", acc)] {
        if bad {
            if let Some((index, count)) = first_non_finite(x) {
                return Err(Error::NonFinite { channel: name.into(), index, count });
            }
        }
    }
    if flags.2 {
        if let Some(k) = acc.iter().position(|a| acc_angles(a).iter().any(|v| !v.is_finite())) {
            return Err(Error::Calibration { reason: format!("sample {k}: accelerometer sample with zero norm: roll/pitch undefined") });
        }
    }
    if out.is_empty() {
        return Ok(());
    }
    if plain {
        // Pass 2 (serial): out[0] = acc angles of sample 0, then angle_k = beta angle_(k-1) + u_k.
        out[0] = acc_angles(&acc[0]);
        let mut x = out[0];
        for o in out[1..].iter_mut() {
            x = [beta * x[0] + o[0], beta * x[1] + o[1]];
            *o = x;
        }
    } else {
        for (o, g) in out.iter_mut().zip(gyro) {
            let aa = *o;
            *o = f.fuse(g, &aa);
        }
    }
    Ok(())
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

    #[test]
    fn acc_angles_match_libm_atan() {
        // Against the formula written with the standard library: a few units in the last place.
        let mut worst = 0.0f64;
        for i in 0..200_000u32 {
            let t = i as f64 * 1e-3;
            let a = [3.0 * (0.7 * t).sin() * (t * 1e-3).exp(), -2.0 * (1.3 * t).cos(), 0.5 + (0.11 * t).sin()];
            let ours = acc_angles(&a);
            let roll = (a[1] / (a[0] * a[0] + a[2] * a[2]).sqrt()).atan();
            let pitch = (-a[0] / (a[1] * a[1] + a[2] * a[2]).sqrt()).atan();
            for (o, r) in ours.iter().zip([roll, pitch]) {
                worst = worst.max((o - r).abs() / r.abs().max(1e-300));
            }
        }
        assert!(worst < 2e-15, "worst relative difference {worst:e}");
        // Limits: vertical axis, exact zero, zero norm.
        let v = acc_angles(&[0.0, 1.0, 0.0]);
        assert_eq!(v, [std::f64::consts::FRAC_PI_2, 0.0]);
        assert_eq!(acc_angles(&[0.0, 0.0, 1.0]), [0.0, 0.0]);
        assert!(acc_angles(&[0.0, 0.0, 0.0])[0].is_nan());
    }

    #[test]
    fn non_finite_reports_flat_index_and_zero_norm_the_sample() {
        let mut g = vec![[0.0; 3]; 40_000];
        let mut a = vec![[0.0, 0.0, 1.0]; 40_000];
        g[20_001][2] = f64::NAN;
        g[30_000][0] = f64::INFINITY;
        let e = complementary(&g, &a, 0.01, 0.9, &Default::default()).unwrap_err();
        assert_eq!(e, Error::NonFinite { channel: "gyro".into(), index: 3 * 20_001 + 2, count: 2 });
        g[20_001][2] = 0.0;
        g[30_000][0] = 0.0;
        a[33_333] = [0.0; 3];
        match complementary(&g, &a, 0.01, 0.9, &Default::default()).unwrap_err() {
            Error::Calibration { reason } => assert!(reason.starts_with("sample 33333:"), "{reason}"),
            e => panic!("{e:?}"),
        }
    }

    #[test]
    fn per_sample_intervals_follow_the_recursion() {
        // Reference: eq 5.2 written out with the interval of each sample and beta_k from tau.
        let n = 400;
        let dt: Vec<f64> = (0..n).map(|k| if k % 37 == 0 { 0.03 } else { 0.004 + 0.001 * ((k % 3) as f64) }).collect();
        let g: Vec<[f64; 3]> = (0..n).map(|k| [(k as f64 * 0.05).sin(), 0.5 * (k as f64 * 0.03).cos(), 0.0]).collect();
        let a: Vec<[f64; 3]> = (0..n).map(|k| [0.1 * (k as f64 * 0.01).sin(), 0.2, 1.0]).collect();
        let tau = 0.15;
        let mut f = Complementary::with_tau(0.004, tau, &Default::default()).unwrap();
        let out = complementary_dt(&mut f, &g, &a, &dt).unwrap();
        let mut x = acc_angles(&a[0]);
        assert_eq!(out[0], x);
        for k in 1..n {
            let aa = acc_angles(&a[k]);
            let b = tau / (dt[k] + tau);
            x = [b * (x[0] + g[k][0] * dt[k]) + (1.0 - b) * aa[0], b * (x[1] + g[k][1] * dt[k]) + (1.0 - b) * aa[1]];
            assert!((out[k][0] - x[0]).abs() < 1e-14 && (out[k][1] - x[1]).abs() < 1e-14, "sample {k}");
        }
        // Constant intervals equal to ts give the fixed-ts filter (to rounding).
        let even = vec![0.004; n];
        let opts = ComplementaryOptions { gyro_lowpass: Some(20.0), acc_lowpass: Some(5.0), ..Default::default() };
        let mut f = Complementary::new(0.004, 0.97, &opts).unwrap();
        let a1 = complementary_dt(&mut f, &g, &a, &even).unwrap();
        let a2 = complementary(&g, &a, 0.004, 0.97, &opts).unwrap();
        for k in 0..n {
            assert!((a1[k][0] - a2[k][0]).abs() < 1e-12 && (a1[k][1] - a2[k][1]).abs() < 1e-12);
        }
    }

    #[test]
    fn array_equals_stepping_bit_for_bit() {
        let n = 50_000;
        let g: Vec<[f64; 3]> = (0..n).map(|k| [(k as f64 * 0.01).sin(), (k as f64 * 0.02).cos(), 0.1]).collect();
        let a: Vec<[f64; 3]> = (0..n).map(|k| [0.2 * (k as f64 * 0.003).sin(), -0.1, 1.0 + 0.1 * (k as f64 * 0.05).cos()]).collect();
        for opts in [ComplementaryOptions::default(), ComplementaryOptions { gyro_lowpass: Some(20.0), ..Default::default() }] {
            let out = complementary(&g, &a, 0.004, 0.97, &opts).unwrap();
            let mut f = Complementary::new(0.004, 0.97, &opts).unwrap();
            for k in 0..n {
                assert_eq!(out[k], f.step(&g[k], &a[k]).unwrap(), "sample {k}");
            }
        }
    }
}
