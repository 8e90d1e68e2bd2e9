//! Prediction-error models of the general polynomial form (ARMAX, OE, BJ and their relatives).
//!
//! ```text
//! A(q) y(t) = sum_i B_i(q) / F_i(q) u_i(t) + C(q) / D(q) e(t)
//! C(q) = 1 + c1 q^-1 + ... + c_nc q^-nc,  D, F_i likewise (monic)
//! B_i(q) = b_i1 q^-nk_i + ... + b_i,nb_i q^-(nk_i + nb_i - 1)
//! ```
//!
//! The one-step prediction error is `e(t) = D/C (A y - sum_i B_i/F_i u_i)` and the estimate
//! minimises `V = (1/N) sum_t e(t)^2` over `t = t0..N_r-1` of every record, `t0` the largest lag of
//! any polynomial (`max(na, nc, nd, nf_i, nk_i + nb_i - 1)`), so that every regressor of the
//! criterion has its full past inside the record.
//!
//! Initial conditions: every signal before sample 0 is zero and every filter starts from rest at
//! sample 0 (MATLAB's `InitialCondition = 'zero'`). The criterion therefore has exact derivatives
//! that are shifted copies of a few filtered signals (see `gradient_signals`), which is what the
//! Gauss-Newton step uses: no numerical differentiation.
//!
//! The minimisation is a damped Gauss-Newton / Levenberg-Marquardt iteration on
//! `(J'J + lambda diag(J'J)) dtheta = -J'e`, `J = de/dtheta`. After every trial step the roots of
//! `C` and of every `F_i` outside the unit circle are reflected to `1/conj(r)` (and roots within
//! `1e-7` of the circle pulled to radius `1 - 1e-7`), which keeps the predictor stable. The
//! parameter covariance is `sigma2 (J'J)^-1` at the minimum with `sigma2 = RSS / (N - d)`.

use nalgebra::{DMatrix, DVector};

use super::arx::{aic, arx, fpe, ArxOptions};
use super::{count_rows, lag_gram, validate_records, LagRange, Record, Structure};
use crate::error::{check_finite, Error, Result};
use crate::linalg::{poly_roots, qr_lstsq, GramFactor, GRAM_COND_LIMIT};

/// Largest number of estimated parameters of a polynomial structure.
pub const MAX_POLY_PARAMS: usize = 2_000;
/// Largest lag of any polynomial.
pub const MAX_LAG: usize = 100_000;
/// Largest number of iterations a caller may ask for.
pub const MAX_ITER: usize = 10_000;
/// Window (accepted iterations) and relative decrease of V below which the iteration stalls.
const STALL_WINDOW: usize = 10;
const STALL_REL: f64 = 1e-9;
/// Root radius beyond which a root of C or F is reflected or pulled inside.
const ROOT_LIMIT: f64 = 1.0 - 1e-7;

/// Orders and delays of the general structure. Per-input vectors `nb`, `nf`, `nk`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PolyStructure {
    pub na: usize,
    pub nb: Vec<usize>,
    pub nc: usize,
    pub nd: usize,
    pub nf: Vec<usize>,
    pub nk: Vec<usize>,
}

impl PolyStructure {
    /// ARMAX `A y = B u + C e`.
    pub fn armax(na: usize, nb: Vec<usize>, nc: usize, nk: Vec<usize>) -> Self {
        let nf = vec![0; nb.len()];
        PolyStructure { na, nb, nc, nd: 0, nf, nk }
    }
    /// Output error `y = B/F u + e`.
    pub fn oe(nb: Vec<usize>, nf: Vec<usize>, nk: Vec<usize>) -> Self {
        PolyStructure { na: 0, nb, nc: 0, nd: 0, nf, nk }
    }
    /// Box-Jenkins `y = B/F u + C/D e`.
    pub fn bj(nb: Vec<usize>, nc: usize, nd: usize, nf: Vec<usize>, nk: Vec<usize>) -> Self {
        PolyStructure { na: 0, nb, nc, nd, nf, nk }
    }

    pub fn n_inputs(&self) -> usize {
        self.nb.len()
    }

    /// Number of estimated parameters `na + sum nb + nc + nd + sum nf`.
    pub fn n_params(&self) -> usize {
        self.na + self.nb.iter().sum::<usize>() + self.nc + self.nd + self.nf.iter().sum::<usize>()
    }

    /// First sample of the criterion, the largest lag of any polynomial.
    pub fn t0(&self) -> usize {
        let mut t0 = self.na.max(self.nc).max(self.nd);
        for i in 0..self.nb.len() {
            t0 = t0.max(self.nf[i]);
            if self.nb[i] > 0 {
                t0 = t0.max(self.nk[i] + self.nb[i] - 1);
            }
        }
        t0
    }

    /// The ARX structure of the A and B parts.
    pub fn arx_part(&self) -> Structure {
        Structure { na: self.na, nb: self.nb.clone(), nk: self.nk.clone() }
    }

    pub fn validate(&self, nu: usize) -> Result<()> {
        if self.nb.len() != nu || self.nk.len() != nu || self.nf.len() != nu {
            return Err(Error::shape(
                "nb/nf/nk",
                format!("one entry per input ({nu})"),
                format!("nb has {}, nf has {}, nk has {}", self.nb.len(), self.nf.len(), self.nk.len()),
            ));
        }
        let lags = [self.na, self.nc, self.nd]
            .into_iter()
            .chain(self.nb.iter().copied())
            .chain(self.nf.iter().copied())
            .chain(self.nk.iter().copied());
        for l in lags {
            if l > MAX_LAG {
                return Err(Error::ResourceLimit { what: "polynomial order or delay".into(), requested: l, limit: MAX_LAG });
            }
        }
        let p = self.n_params();
        if p == 0 {
            return Err(Error::invalid("orders", 0, "the structure must have at least one parameter"));
        }
        if p > MAX_POLY_PARAMS {
            return Err(Error::ResourceLimit { what: "model structure (parameters)".into(), requested: p, limit: MAX_POLY_PARAMS });
        }
        for i in 0..nu {
            if self.nb[i] == 0 && self.nf[i] > 0 {
                return Err(Error::invalid(&format!("nf[{i}]"), self.nf[i], "an input with nb = 0 cannot have an F polynomial"));
            }
        }
        Ok(())
    }
}

/// The polynomials of a model; `a`, `c`, `d` and every `f[i]` without their leading 1, `b[i]`
/// with its `nk_i` leading zeros (`b[i][l]` multiplies `u_i(t - l)`).
#[derive(Debug, Clone, PartialEq)]
pub struct Polys {
    pub a: Vec<f64>,
    pub b: Vec<Vec<f64>>,
    pub c: Vec<f64>,
    pub d: Vec<f64>,
    pub f: Vec<Vec<f64>>,
}

impl Polys {
    /// Splits a parameter vector in the order a, b (per input), c, d, f (per input).
    pub fn from_params(s: &PolyStructure, p: &[f64]) -> Polys {
        let mut o = 0;
        let mut take = |n: usize| {
            let v = p[o..o + n].to_vec();
            o += n;
            v
        };
        let a = take(s.na);
        let b =
            s.nb.iter()
                .zip(&s.nk)
                .map(|(nb, nk)| {
                    let mut v = vec![0.0; nk + nb];
                    v[*nk..].copy_from_slice(&take(*nb));
                    v
                })
                .collect();
        let c = take(s.nc);
        let d = take(s.nd);
        let f = s.nf.iter().map(|nf| take(*nf)).collect();
        Polys { a, b, c, d, f }
    }

    /// The parameter vector (inverse of [`Polys::from_params`]).
    pub fn to_params(&self, s: &PolyStructure) -> Vec<f64> {
        let mut p = self.a.clone();
        for (b, nk) in self.b.iter().zip(&s.nk) {
            p.extend_from_slice(&b[*nk..]);
        }
        p.extend_from_slice(&self.c);
        p.extend_from_slice(&self.d);
        for f in &self.f {
            p.extend_from_slice(f);
        }
        p
    }
}

/// `y = N(q)/(1 + den(q)) x`, direct form from rest: `y(t) = sum_j num[j] x(t-j) - sum_j den[j] y(t-1-j)`.
pub(crate) fn filter(num: &[f64], den: &[f64], x: &[f64]) -> Vec<f64> {
    filter_many(num, den, &[x]).pop().unwrap_or_default()
}

/// One sample of [`filter`]: `x_past` ends at `x(t)`, `y_past` at `y(t-1)`. Zipping the
/// coefficients with the reversed past stops at the record's start, which is the filter at rest
/// before sample 0. The summation order is `num[0], num[1], ..., den[0], den[1], ...` in every
/// code path, so all of them round identically.
#[inline(always)]
fn filter_step(num: &[f64], den: &[f64], x_past: &[f64], y_past: &[f64]) -> f64 {
    let mut v = 0.0;
    for (c, x) in num.iter().zip(x_past.iter().rev()) {
        v += c * x;
    }
    for (c, y) in den.iter().zip(y_past.iter().rev()) {
        v -= c * y;
    }
    v
}

/// [`filter`] of several equally long signals through the same `num/(1 + den)`, advanced
/// together sample by sample. Each recursion is a latency chain (`y(t)` waits for `y(t-1)`),
/// so independent ones interleaved overlap instead of running one after another; the
/// denominators of the usual orders are fixed-size arrays (unrolled loops, no bounds checks).
/// Every output is bit for bit the direct form of [`filter`].
fn filter_many(num: &[f64], den: &[f64], xs: &[&[f64]]) -> Vec<Vec<f64>> {
    let n = xs.first().map_or(0, |x| x.len());
    if xs.iter().any(|x| x.len() != n) {
        return xs.iter().map(|x| filter_many(num, den, &[x]).pop().unwrap_or_default()).collect();
    }
    let mut ys: Vec<Vec<f64>> = xs.iter().map(|_| vec![0.0; n]).collect();
    match den.len() {
        0 => filter_fixed::<0>(num, den, xs, &mut ys),
        1 => filter_fixed::<1>(num, den, xs, &mut ys),
        2 => filter_fixed::<2>(num, den, xs, &mut ys),
        3 => filter_fixed::<3>(num, den, xs, &mut ys),
        4 => filter_fixed::<4>(num, den, xs, &mut ys),
        5 => filter_fixed::<5>(num, den, xs, &mut ys),
        6 => filter_fixed::<6>(num, den, xs, &mut ys),
        7 => filter_fixed::<7>(num, den, xs, &mut ys),
        8 => filter_fixed::<8>(num, den, xs, &mut ys),
        _ => {
            for t in 0..n {
                for (y, x) in ys.iter_mut().zip(xs) {
                    y[t] = filter_step(num, den, &x[..=t], &y[..t]);
                }
            }
        }
    }
    ys
}

/// [`filter_many`] with `den.len() == ND`: the first `max(len(num) - 1, ND)` samples (whose
/// past reaches before sample 0) by [`filter_step`], the rest with full windows.
fn filter_fixed<const ND: usize>(num: &[f64], den: &[f64], xs: &[&[f64]], ys: &mut [Vec<f64>]) {
    let mut dc = [0.0; ND];
    dc.copy_from_slice(den);
    let n = xs.first().map_or(0, |x| x.len());
    let nn = num.len();
    let warm = nn.saturating_sub(1).max(ND).min(n);
    for t in 0..warm {
        for (y, x) in ys.iter_mut().zip(xs) {
            y[t] = filter_step(num, den, &x[..=t], &y[..t]);
        }
    }
    for t in warm..n {
        for (y, x) in ys.iter_mut().zip(xs) {
            let mut v = 0.0;
            for (c, xv) in num.iter().zip(x[t + 1 - nn..=t].iter().rev()) {
                v += c * xv;
            }
            let yp: &[f64; ND] = y[t - ND..t].try_into().expect("window of ND samples");
            for j in 0..ND {
                v -= dc[j] * yp[ND - 1 - j];
            }
            y[t] = v;
        }
    }
}

/// Product of two polynomials given without their leading 1: `(1 + p)(1 + q) - 1`.
pub(crate) fn conv_monic(p: &[f64], q: &[f64]) -> Vec<f64> {
    let mut full = vec![0.0; p.len() + q.len() + 1];
    let pf: Vec<f64> = std::iter::once(1.0).chain(p.iter().copied()).collect();
    let qf: Vec<f64> = std::iter::once(1.0).chain(q.iter().copied()).collect();
    for (i, x) in pf.iter().enumerate() {
        for (j, y) in qf.iter().enumerate() {
            full[i + j] += x * y;
        }
    }
    full[1..].to_vec()
}

fn monic(p: &[f64]) -> Vec<f64> {
    std::iter::once(1.0).chain(p.iter().copied()).collect()
}

/// Magnitude beyond which a filtered signal counts as diverged.
const DIVERGENCE: f64 = 1e150;

fn bounded(x: &[f64], what: &str, poly: &[f64]) -> Result<()> {
    if x.iter().all(|v| v.abs() < DIVERGENCE) {
        return Ok(());
    }
    Err(Error::UnstableSimulation {
        reason: format!("{what} grew beyond 1e150 (rescale the data or check the model)"),
        max_pole_radius: crate::linalg::max_root_radius(poly),
    })
}

/// Forward pass of one record: the input contributions `w_i = B_i/F_i u_i`, the equation
/// error `v = A y - sum w_i` and the prediction error `e = D/C v`, all from rest at sample 0.
pub(crate) struct Forward {
    pub w: Vec<Vec<f64>>,
    pub v: Vec<f64>,
    pub e: Vec<f64>,
}

pub(crate) fn forward(p: &Polys, rec: &Record<'_>) -> Result<Forward> {
    let n = rec.len();
    let mut w = Vec::with_capacity(rec.u.len());
    for (i, u) in rec.u.iter().enumerate() {
        let wi = filter(&p.b[i], &p.f[i], u);
        bounded(&wi, &format!("B/F u of input {i}"), &p.f[i])?;
        w.push(wi);
    }
    let mut v = rec.y.to_vec();
    for (k, ak) in p.a.iter().enumerate() {
        let l = k + 1;
        for t in l..n {
            v[t] += ak * rec.y[t - l];
        }
    }
    for wi in &w {
        for (vt, wt) in v.iter_mut().zip(wi) {
            *vt -= wt;
        }
    }
    let e = filter(&monic(&p.d), &p.c, &v);
    bounded(&e, "the prediction error", &p.c)?;
    Ok(Forward { w, v, e })
}

/// The signals whose lagged copies are the columns of `J = de/dtheta` (all from rest):
///
/// ```text
/// de/da_k  = + (D/C) y(t-k)            de/db_il = - (D/(C F_i)) u_i(t-l)
/// de/dc_k  = - (1/C) e(t-k)            de/dd_k  = + (1/C) v(t-k)
/// de/df_ik = + (D/(C F_i)) w_i(t-k)
/// ```
/// Returned as (signals, ranges, signs) with signal 0 = e itself, in parameter order.
fn gradient_signals(s: &PolyStructure, p: &Polys, rec: &Record<'_>, fw: &Forward) -> (Vec<Vec<f64>>, Vec<LagRange>, Vec<f64>) {
    let nu = rec.u.len();
    let dm = monic(&p.d);
    let one = [1.0];
    let cf: Vec<Vec<f64>> = (0..nu).map(|i| conv_monic(&p.c, &p.f[i])).collect();
    // (numerator, denominator, input) of every filtered signal, in parameter order, with the
    // lags its shifted copies cover and the sign of the derivative.
    let mut jobs: Vec<(&[f64], &[f64], &[f64])> = Vec::new();
    let mut lags: Vec<(usize, usize, f64)> = Vec::new();
    if s.na > 0 {
        jobs.push((&dm, &p.c, rec.y));
        lags.push((1, s.na, 1.0));
    }
    for i in 0..nu {
        if s.nb[i] > 0 {
            jobs.push((&dm, &cf[i], rec.u[i]));
            lags.push((s.nk[i], s.nb[i], -1.0));
        }
    }
    if s.nc > 0 {
        jobs.push((&one, &p.c, &fw.e));
        lags.push((1, s.nc, -1.0));
    }
    if s.nd > 0 {
        jobs.push((&one, &p.c, &fw.v));
        lags.push((1, s.nd, 1.0));
    }
    for i in 0..nu {
        if s.nf[i] > 0 {
            jobs.push((&dm, &cf[i], &fw.w[i]));
            lags.push((1, s.nf[i], 1.0));
        }
    }
    // Signals sharing a filter (all of them for ARMAX: 1/C) are filtered in one pass.
    let mut out: Vec<Option<Vec<f64>>> = vec![None; jobs.len()];
    for k in 0..jobs.len() {
        if out[k].is_some() {
            continue;
        }
        let (num, den, _) = jobs[k];
        let group: Vec<usize> = (k..jobs.len()).filter(|&j| out[j].is_none() && jobs[j].0 == num && jobs[j].1 == den).collect();
        let xs: Vec<&[f64]> = group.iter().map(|&j| jobs[j].2).collect();
        for (j, y) in group.into_iter().zip(filter_many(num, den, &xs)) {
            out[j] = Some(y);
        }
    }
    let mut sig: Vec<Vec<f64>> = Vec::with_capacity(1 + jobs.len());
    sig.push(fw.e.clone());
    let mut ranges = vec![LagRange { signal: 0, lo: 0, n: 1 }];
    let mut signs = Vec::with_capacity(s.n_params());
    for (y, (lo, n, sign)) in out.into_iter().zip(lags) {
        sig.push(y.unwrap_or_default());
        ranges.push(LagRange { signal: sig.len() - 1, lo, n });
        signs.extend(std::iter::repeat_n(sign, n));
    }
    (sig, ranges, signs)
}

/// `RSS = sum e^2` over the criterion rows of every record.
#[cfg(test)]
fn rss_at(records: &[Record<'_>], p: &Polys, t0: usize) -> Result<f64> {
    forward_all(records, p, t0).map(|(_, rss)| rss)
}

/// The forward pass of every record and the RSS over their criterion rows.
fn forward_all(records: &[Record<'_>], p: &Polys, t0: usize) -> Result<(Vec<Forward>, f64)> {
    let mut rss = 0.0;
    let mut fws = Vec::with_capacity(records.len());
    for rec in records {
        let fw = forward(p, rec)?;
        rss += crate::linalg::dot(&fw.e[t0..], &fw.e[t0..]);
        fws.push(fw);
    }
    Ok((fws, rss))
}

/// `J'J`, `J'e` and `e'e` over every record.
fn normal_equations(records: &[Record<'_>], s: &PolyStructure, p: &Polys, t0: usize) -> Result<(DMatrix<f64>, DVector<f64>, f64)> {
    let (fws, _) = forward_all(records, p, t0)?;
    normal_equations_from(records, s, p, t0, &fws)
}

/// [`normal_equations`] from the forward passes at `p` (those of the accepted trial step, so
/// that an iteration filters the data for the criterion once).
fn normal_equations_from(
    records: &[Record<'_>],
    s: &PolyStructure,
    p: &Polys,
    t0: usize,
    fws: &[Forward],
) -> Result<(DMatrix<f64>, DVector<f64>, f64)> {
    let d = s.n_params();
    let mut h = DMatrix::zeros(d, d);
    let mut g = DVector::zeros(d);
    let mut ee = 0.0;
    for (rec, fw) in records.iter().zip(fws) {
        let (sig, ranges, signs) = gradient_signals(s, p, rec, fw);
        for (k, x) in sig.iter().enumerate() {
            bounded(x, &format!("gradient signal {k}"), &p.c)?;
        }
        let view = Record::new(&sig[0], sig[1..].iter().map(|v| v.as_slice()).collect());
        // Signal indices of `ranges` already count e as 0 and the others from 1, as a Record.
        let gm = lag_gram(std::slice::from_ref(&view), &ranges, t0);
        ee += gm[(0, 0)];
        for i in 0..d {
            g[i] += signs[i] * gm[(1 + i, 0)];
            for j in 0..d {
                h[(i, j)] += signs[i] * signs[j] * gm[(1 + i, 1 + j)];
            }
        }
    }
    Ok((h, g, ee))
}

/// Polynomial `1 + c1 z^-1 + ...` with every root of modulus above `ROOT_LIMIT` moved inside
/// (reflected to `1/conj(r)` when outside, then pulled to the limit). Returns whether anything
/// moved.
pub fn stabilize(c: &[f64]) -> Result<(Vec<f64>, bool)> {
    if c.is_empty() {
        return Ok((vec![], false));
    }
    let roots = poly_roots(c)
        .ok_or_else(|| Error::NoConvergence { what: "polynomial roots".into(), reason: "the Schur iteration failed".into() })?;
    let mut moved = false;
    let fixed: Vec<(f64, f64)> = roots
        .iter()
        .map(|&(re, im)| {
            let r = re.hypot(im);
            if r <= ROOT_LIMIT {
                return (re, im);
            }
            moved = true;
            // 1/conj(z) = z / |z|^2 keeps the argument.
            let (mut re2, mut im2) = (re / (r * r), im / (r * r));
            let r2 = re2.hypot(im2);
            if r2 > ROOT_LIMIT {
                re2 *= ROOT_LIMIT / r2;
                im2 *= ROOT_LIMIT / r2;
            }
            (re2, im2)
        })
        .collect();
    if !moved {
        return Ok((c.to_vec(), false));
    }
    // prod (z - r_i), complex arithmetic; the imaginary parts cancel for conjugate pairs.
    let mut re = vec![1.0];
    let mut im = vec![0.0];
    for (rr, ri) in fixed {
        let mut nre = vec![0.0; re.len() + 1];
        let mut nim = vec![0.0; re.len() + 1];
        for k in 0..re.len() {
            nre[k] += re[k];
            nim[k] += im[k];
            nre[k + 1] -= re[k] * rr - im[k] * ri;
            nim[k + 1] -= re[k] * ri + im[k] * rr;
        }
        re = nre;
        im = nim;
    }
    Ok((re[1..].to_vec(), true))
}

fn stabilize_polys(p: &mut Polys) -> Result<bool> {
    let (c, mut moved) = stabilize(&p.c)?;
    p.c = c;
    for f in p.f.iter_mut() {
        let (g, m) = stabilize(f)?;
        *f = g;
        moved |= m;
    }
    Ok(moved)
}

/// Why the iteration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// The expected relative improvement of the Gauss-Newton step fell below `tol`.
    Gradient,
    /// The step became smaller than `tol_step` relative to the parameters.
    Step,
    /// No damped step decreased the criterion, or the last `STALL_WINDOW` steps together lowered
    /// it by less than `STALL_REL` of itself (a minimum to working precision).
    NoProgress,
    /// `max_iter` iterations without meeting a tolerance.
    IterationLimit,
    /// A sweep row stopped once its remaining decrease of V was bounded below the sweep's
    /// resolution (see [`pem_sweep`]); never the result of [`pem`].
    Screened,
}

impl Termination {
    pub fn as_str(&self) -> &'static str {
        match self {
            Termination::Gradient => "gradient",
            Termination::Step => "step",
            Termination::NoProgress => "no_progress",
            Termination::IterationLimit => "iteration_limit",
            Termination::Screened => "screened",
        }
    }
    /// Whether the stopping point is accepted as a minimum.
    pub fn converged(&self) -> bool {
        !matches!(self, Termination::IterationLimit)
    }
}

/// One iteration of the minimisation.
#[derive(Debug, Clone, PartialEq)]
pub struct IterRecord {
    /// Criterion `V = RSS / N` after the iteration.
    pub loss: f64,
    /// Damping `lambda` of the accepted step.
    pub lambda: f64,
    /// Euclidean norm of the accepted step.
    pub step: f64,
    /// Expected relative improvement `g'(J'J)^-1 g / e'e` before the step.
    pub expected: f64,
    /// Whether a root of C or F was reflected at this step.
    pub reflected: bool,
}

/// Options of [`pem`].
#[derive(Debug, Clone)]
pub struct PemOptions {
    pub max_iter: usize,
    /// Stop when the expected relative improvement `g'(J'J)^-1 g / e'e < tol`.
    pub tol: f64,
    /// Stop when `|dtheta| < tol_step (|theta| + tol_step)`.
    pub tol_step: f64,
}

impl Default for PemOptions {
    fn default() -> Self {
        PemOptions { max_iter: 100, tol: 1e-18, tol_step: 1e-10 }
    }
}

/// A fitted general polynomial model.
#[derive(Debug, Clone)]
pub struct PemFit {
    pub structure: PolyStructure,
    /// a, b (per input, without delay zeros), c, d, f (per input).
    pub params: Vec<f64>,
    pub cov: DMatrix<f64>,
    pub rss: f64,
    pub n_obs: usize,
    pub t0: usize,
    /// Condition number of the column-scaled Jacobian at the minimum (NaN if singular).
    pub cond: f64,
    pub termination: Termination,
    pub iterations: usize,
    pub history: Vec<IterRecord>,
    /// The starting point (after stabilisation).
    pub init: Vec<f64>,
    /// Whether the starting point's C or F had to be stabilised.
    pub init_reflected: bool,
}

impl PemFit {
    pub fn polys(&self) -> Polys {
        Polys::from_params(&self.structure, &self.params)
    }
    /// `V = RSS / N`.
    pub fn noise_variance(&self) -> f64 {
        self.rss / self.n_obs as f64
    }
    /// `RSS / (N - d)`, the scale of the covariance.
    pub fn sigma2(&self) -> f64 {
        self.rss / (self.n_obs - self.structure.n_params()) as f64
    }
    pub fn aic(&self) -> f64 {
        aic(self.rss, self.n_obs, self.structure.n_params())
    }
    pub fn fpe(&self) -> f64 {
        fpe(self.rss, self.n_obs, self.structure.n_params())
    }
}

/// Least squares on an explicitly built regressor (initial estimates only; small p).
///
/// Normal equations `X^T X theta = X^T y` (one matrix product over the N x p regressor) solved
/// by Cholesky of the column-scaled Gram matrix, with one refinement step on the residual of
/// the normal equations; when the scaled regressor's condition number exceeds
/// [`GRAM_COND_LIMIT`] (the Gram matrix squares it) or the Gram is singular, Householder QR of
/// the regressor instead. A start only needs to lie in the minimum's basin, but both paths
/// give the least-squares solution to about 1e-11 relative.
fn lstsq(x: DMatrix<f64>, y: Vec<f64>) -> Result<Vec<f64>> {
    let y = DVector::from_vec(y);
    if x.iter().chain(y.iter()).all(|v| v.is_finite()) && x.nrows() >= x.ncols() {
        let g = x.tr_mul(&x);
        let b = x.tr_mul(&y);
        if let Ok(f) = GramFactor::new(&g, x.nrows()) {
            if f.cond <= GRAM_COND_LIMIT {
                let mut th = f.solve(&b);
                let r = &b - &g * &th;
                th += f.solve(&r);
                return Ok(th.as_slice().to_vec());
            }
        }
    }
    let (th, _, _) = qr_lstsq(&x, &y)?;
    Ok(th.as_slice().to_vec())
}

/// Upper bound on the elements of an initial-estimate regressor.
const MAX_INIT_ELEMENTS: usize = 50_000_000;

/// Innovations of a high-order ARX model of order `n` (zero before its first row), the
/// usual first step of Hannan-Rissanen.
fn innovations(records: &[Record<'_>], n: usize) -> Result<Vec<Vec<f64>>> {
    let nu = records[0].u.len();
    let s = Structure { na: n, nb: vec![n; nu], nk: vec![0; nu] };
    let fit = arx(records, &s, &ArxOptions { check_excitation: false, force_qr: false })?;
    let cols = s.columns();
    Ok(records
        .iter()
        .map(|rec| {
            let e = super::equation_errors(rec, &cols, &fit.params, s.t0());
            let mut full = vec![0.0; rec.len()];
            full[s.t0()..].copy_from_slice(&e);
            full
        })
        .collect())
}

fn high_order(records: &[Record<'_>], s: &PolyStructure) -> usize {
    let shortest = records.iter().map(|r| r.len()).min().unwrap_or(0);
    let nu = records[0].u.len();
    let want = (2 * (s.na + s.nc + s.nd) + 4).clamp(4, 30);
    // At least four rows per parameter of the auxiliary model.
    let cap = shortest / (4 * (1 + nu)).max(1);
    want.min(cap.saturating_sub(1)).max(1)
}

/// Hannan-Rissanen ARMA fit `D v = C ehat`: `v(t) = -sum d_k v(t-k) + sum c_k ehat(t-k) + e(t)`
/// with `ehat` the innovations of a long AR model of `v`.
fn arma_init(vs: &[Vec<f64>], nc: usize, nd: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    if nc == 0 && nd == 0 {
        return Ok((vec![], vec![]));
    }
    let shortest = vs.iter().map(|v| v.len()).min().unwrap_or(0);
    let nh = (2 * (nc + nd) + 4).min(shortest / 4).max(1);
    let recs: Vec<Record<'_>> = vs.iter().map(|v| Record::new(v, vec![])).collect();
    let s_ar = Structure { na: nh, nb: vec![], nk: vec![] };
    let ar = arx(&recs, &s_ar, &ArxOptions { check_excitation: false, force_qr: false })?;
    let t0 = nh + nc.max(nd);
    let rows: usize = vs.iter().map(|v| v.len().saturating_sub(t0)).sum();
    let p = nc + nd;
    if rows <= p {
        return Err(Error::TooShort {
            needed: t0 + p + 1,
            got: shortest,
            reason: "the noise model's initial estimate needs more samples".into(),
        });
    }
    if rows.saturating_mul(p) > MAX_INIT_ELEMENTS {
        return Err(Error::ResourceLimit {
            what: "initial-estimate regressor (elements)".into(),
            requested: rows * p,
            limit: MAX_INIT_ELEMENTS,
        });
    }
    let mut x = DMatrix::zeros(rows, p);
    let mut y = Vec::with_capacity(rows);
    let mut r = 0;
    for v in vs {
        let cols = s_ar.columns();
        let eh = super::equation_errors(&Record::new(v, vec![]), &cols, &ar.params, nh);
        let mut e = vec![0.0; v.len()];
        e[nh..].copy_from_slice(&eh);
        for t in t0..v.len() {
            for k in 0..nc {
                x[(r, k)] = e[t - 1 - k];
            }
            for k in 0..nd {
                x[(r, nc + k)] = -v[t - 1 - k];
            }
            y.push(v[t]);
            r += 1;
        }
    }
    let th = lstsq(x, y)?;
    Ok((th[..nc].to_vec(), th[nc..].to_vec()))
}

/// Initial estimate, following the usual practice:
///
/// * no F (ARX, ARMAX, ARARX...): the A and B of an ARX fit when `nc = 0`, otherwise
///   Hannan-Rissanen: innovations `ehat` of a high-order ARX model, then the linear regression
///   `y = -A' y + B u + (C - 1) ehat`;
/// * with F (OE, BJ, general): each input's `B_i/F_i` by instrumental variables on the output
///   less the other inputs' current contributions (two passes over the inputs), `A = 1`;
/// * then a noise part not estimated so far (D, and C after an F path) by Hannan-Rissanen
///   on the residual `A y - sum B_i/F_i u_i`.
///
/// C and F are stabilised by root reflection.
pub fn initial_estimate(records: &[Record<'_>], s: &PolyStructure) -> Result<Polys> {
    let nu = s.n_inputs();
    let has_f = s.nf.iter().any(|&f| f > 0);
    let mut p = Polys::from_params(s, &vec![0.0; s.n_params()]);
    let mut noise_done = false;
    let mut c_done = false;
    if !has_f {
        let arx_s = s.arx_part();
        if arx_s.n_params() == 0 && s.nc == 0 {
            // Pure noise model.
        } else if s.nc == 0 {
            let fit = arx(records, &arx_s, &ArxOptions { check_excitation: false, force_qr: false })?;
            let q = Polys::from_params(&PolyStructure { nc: 0, nd: 0, nf: vec![0; nu], ..s.clone() }, &fit.params);
            p.a = q.a;
            p.b = q.b;
        } else {
            let nh = high_order(records, s);
            let eh = innovations(records, nh)?;
            let t0 = arx_s.t0().max(s.nc).max(nh);
            let cols = arx_s.columns();
            let pp = arx_s.n_params() + s.nc;
            let rows = count_rows(records, t0, pp)?;
            if rows.saturating_mul(pp) > MAX_INIT_ELEMENTS {
                return Err(Error::ResourceLimit {
                    what: "initial-estimate regressor (elements)".into(),
                    requested: rows * pp,
                    limit: MAX_INIT_ELEMENTS,
                });
            }
            let mut x = DMatrix::zeros(rows, pp);
            let mut y = Vec::with_capacity(rows);
            let mut r = 0;
            for (rec, e) in records.iter().zip(&eh) {
                for t in t0..rec.len() {
                    for (j, c) in cols.iter().enumerate() {
                        let sigv = if c.signal == 0 { rec.y } else { rec.u[c.signal - 1] };
                        x[(r, j)] = c.sign * sigv[t - c.lag];
                    }
                    for k in 0..s.nc {
                        x[(r, cols.len() + k)] = e[t - 1 - k];
                    }
                    y.push(rec.y[t] - e[t]);
                    r += 1;
                }
            }
            let th = lstsq(x, y)?;
            let q = Polys::from_params(&PolyStructure { nd: 0, nf: vec![0; nu], ..s.clone() }, &th);
            p.a = q.a;
            p.b = q.b;
            p.c = q.c;
            c_done = true;
            noise_done = s.nd == 0;
        }
    } else {
        // Input by input: target y - sum_{j != i} w_j.
        let mut w: Vec<Vec<Vec<f64>>> = records.iter().map(|r| vec![vec![0.0; r.len()]; nu]).collect();
        for _pass in 0..2 {
            for i in 0..nu {
                if s.nb[i] == 0 {
                    continue;
                }
                let targets: Vec<Vec<f64>> = records
                    .iter()
                    .zip(&w)
                    .map(|(rec, wr)| {
                        let mut t = rec.y.to_vec();
                        for (j, wj) in wr.iter().enumerate() {
                            if j != i {
                                for (a, b) in t.iter_mut().zip(wj) {
                                    *a -= b;
                                }
                            }
                        }
                        t
                    })
                    .collect();
                let recs: Vec<Record<'_>> = targets.iter().zip(records).map(|(t, rec)| Record::new(t, vec![rec.u[i]])).collect();
                let st = Structure::siso(s.nf[i], s.nb[i], s.nk[i]);
                let fit = match super::iv(&recs, &st, 1) {
                    Ok(f) => f,
                    // An unstable auxiliary model or a singular instrument matrix: plain ARX.
                    Err(_) => arx(&recs, &st, &ArxOptions { check_excitation: false, force_qr: false })?,
                };
                let (fi, _) = stabilize(&fit.params[..s.nf[i]])?;
                let mut bi = vec![0.0; s.nk[i] + s.nb[i]];
                bi[s.nk[i]..].copy_from_slice(&fit.params[s.nf[i]..]);
                p.f[i] = fi;
                p.b[i] = bi;
                for (rec, wr) in records.iter().zip(w.iter_mut()) {
                    wr[i] = filter(&p.b[i], &p.f[i], rec.u[i]);
                }
            }
        }
    }
    if !noise_done && (s.nc > 0 || s.nd > 0) {
        let mut vs = Vec::with_capacity(records.len());
        for rec in records {
            let q = Polys { c: vec![], d: vec![], ..p.clone() };
            vs.push(forward(&q, rec)?.v);
        }
        // A residual that no ARMA model describes (for example noise-free data) leaves the
        // noise polynomials at 1; the minimisation starts from there.
        let (c, d) =
            arma_init(&vs, if c_done { 0 } else { s.nc }, s.nd).unwrap_or((vec![0.0; if c_done { 0 } else { s.nc }], vec![0.0; s.nd]));
        if !c_done {
            p.c = c;
        }
        p.d = d;
    }
    stabilize_polys(&mut p)?;
    if p.to_params(s).iter().any(|v| !v.is_finite()) {
        return Err(Error::NoConvergence { what: "initial estimate".into(), reason: "non-finite initial parameters".into() });
    }
    Ok(p)
}

/// Minimises the prediction-error criterion from `init` (or from [`initial_estimate`]).
/// An iteration limit is returned as `Ok` with [`Termination::IterationLimit`] so that callers
/// keep the last iterate and the history; `PemFit::termination.converged()` says whether the
/// minimum was reached.
pub fn pem(records: &[Record<'_>], s: &PolyStructure, init: Option<&[f64]>, opts: &PemOptions) -> Result<PemFit> {
    pem_run(records, s, init, opts, None).map(|(fit, _)| fit)
}

/// Safety factor on the estimated remaining decrease of V when a sweep row is screened.
const SCREEN_SAFETY: f64 = 4.0;

/// Estimated decrease of `V` still to come, from the last iterations: the larger of the
/// Gauss-Newton prediction `expected V` and the geometric tail `delta rho / (1 - rho)` of the
/// last two decreases (`rho` their ratio). Far from a zero-residual fit (misspecified structures)
/// Gauss-Newton converges linearly, `V_k - V* ~ rho^k`, and the tail is what remains; the GN
/// prediction covers the first iterations and a quadratic finish. Infinite while the decreases
/// do not shrink.
fn remaining_decrease(history: &[IterRecord], expected: f64) -> f64 {
    let k = history.len();
    if k < 3 || !expected.is_finite() {
        return f64::INFINITY;
    }
    let v = history[k - 1].loss;
    let d_last = history[k - 2].loss - history[k - 1].loss;
    let d_prev = history[k - 3].loss - history[k - 2].loss;
    if !(d_prev > 0.0) || !(d_last >= 0.0) || d_last >= d_prev {
        return f64::INFINITY;
    }
    let rho = d_last / d_prev;
    (expected * v).max(d_last * rho / (1.0 - rho))
}

/// [`pem`], optionally screened: with `screen = Some(tau)` the iteration also stops
/// ([`Termination::Screened`]) once `SCREEN_SAFETY` times the estimated remaining decrease of
/// V is at most `tau V`. Returns the fit and that bound on `V - V*` (0 unless screened).
fn pem_run(
    records: &[Record<'_>],
    s: &PolyStructure,
    init: Option<&[f64]>,
    opts: &PemOptions,
    screen: Option<f64>,
) -> Result<(PemFit, f64)> {
    let nu = validate_records(records)?;
    s.validate(nu)?;
    if opts.max_iter > MAX_ITER {
        return Err(Error::ResourceLimit { what: "iterations".into(), requested: opts.max_iter, limit: MAX_ITER });
    }
    if !(opts.tol >= 0.0 && opts.tol.is_finite()) {
        return Err(Error::invalid("tol", opts.tol, "must be finite and >= 0"));
    }
    if !(opts.tol_step >= 0.0 && opts.tol_step.is_finite()) {
        return Err(Error::invalid("tol_step", opts.tol_step, "must be finite and >= 0"));
    }
    let t0 = s.t0();
    let d = s.n_params();
    let rows = count_rows(records, t0, d)?;
    for (i, _) in s.nb.iter().enumerate().filter(|(_, nb)| **nb > 0) {
        let var: f64 = {
            let all: Vec<f64> = records.iter().flat_map(|r| r.u[i].iter().copied()).collect();
            let m = all.iter().sum::<f64>() / all.len() as f64;
            all.iter().map(|v| (v - m) * (v - m)).sum::<f64>()
        };
        if !(var > 0.0) {
            return Err(Error::NotExcited { channel: format!("u[{i}] (constant)"), needed: s.nb[i], achieved: 0 });
        }
    }
    let mut init_reflected = false;
    let mut p = match init {
        Some(th) => {
            if th.len() != d {
                return Err(Error::shape("initial parameters", d, th.len()));
            }
            check_finite("initial parameters", th)?;
            let mut q = Polys::from_params(s, th);
            for (name, poly) in std::iter::once(("C", &q.c)).chain(q.f.iter().map(|f| ("F", f))) {
                let r = crate::linalg::max_root_radius(poly);
                if !(r < 1.0) {
                    return Err(Error::invalid(
                        &format!("initial {name}"),
                        format!("largest root radius {r:.6}"),
                        "C and F of the initial model must have every root inside the unit circle (the predictor would be unstable)",
                    ));
                }
            }
            init_reflected = stabilize_polys(&mut q)?;
            q
        }
        None => initial_estimate(records, s)?,
    };
    let init_params = p.to_params(s);
    let mut theta = DVector::from_vec(init_params.clone());
    let (mut h, mut g, mut ee) = normal_equations(records, s, &p, t0)?;
    let mut lambda = 1e-4;
    let mut history = Vec::new();
    let mut termination = Termination::IterationLimit;
    let mut iterations = 0;
    let mut gap_bound = 0.0;
    while iterations < opts.max_iter {
        // Expected relative improvement of the undamped step, g' H^-1 g / e'e.
        // A relative ridge of 1e-10 keeps it finite where J'J is singular (over-parameterised
        // structures, whose valley floor is flat); elsewhere it changes nothing that matters.
        let expected = {
            let mut m = h.clone();
            for i in 0..d {
                m[(i, i)] += 1e-10 * h[(i, i)] + f64::MIN_POSITIVE;
            }
            match nalgebra::Cholesky::new(m) {
                Some(c) => g.dot(&c.solve(&g)) / ee.max(f64::MIN_POSITIVE),
                None => f64::INFINITY,
            }
        };
        if expected.is_finite() && expected <= opts.tol {
            termination = Termination::Gradient;
            break;
        }
        if let Some(tau) = screen {
            let bound = SCREEN_SAFETY * remaining_decrease(&history, expected);
            if bound <= tau * ee / rows as f64 {
                termination = Termination::Screened;
                gap_bound = bound;
                break;
            }
        }
        let mut accepted = None;
        for _ in 0..30 {
            let mut m = h.clone();
            for i in 0..d {
                m[(i, i)] += lambda * h[(i, i)].max(1e-12 * (1.0 + ee));
            }
            let step = match nalgebra::Cholesky::new(m) {
                Some(c) => -c.solve(&g),
                None => {
                    lambda *= 10.0;
                    continue;
                }
            };
            let cand = &theta + &step;
            let mut q = Polys::from_params(s, cand.as_slice());
            let reflected = stabilize_polys(&mut q)?;
            let (fws, rss) = match forward_all(records, &q, t0) {
                Ok((f, v)) if v.is_finite() => (f, v),
                _ => {
                    lambda *= 10.0;
                    continue;
                }
            };
            if rss < ee {
                accepted = Some((q, rss, step.norm(), reflected, fws));
                break;
            }
            lambda *= 10.0;
        }
        iterations += 1;
        let Some((q, rss, step_norm, reflected, fws)) = accepted else {
            termination = Termination::NoProgress;
            break;
        };
        let old = theta.clone();
        p = q;
        theta = DVector::from_vec(p.to_params(s));
        history.push(IterRecord { loss: rss / rows as f64, lambda, step: step_norm, expected, reflected });
        lambda = (lambda / 10.0).max(1e-12);
        let (h2, g2, ee2) = normal_equations_from(records, s, &p, t0, &fws)?;
        h = h2;
        g = g2;
        let improvement = (ee - ee2) / ee.max(f64::MIN_POSITIVE);
        ee = ee2;
        if (&theta - &old).norm() <= opts.tol_step * (theta.norm() + opts.tol_step) {
            termination = Termination::Step;
            break;
        }
        if improvement <= 1e-15 {
            termination = Termination::NoProgress;
            break;
        }
        // A crawl along a flat valley floor (misspecified or nearly cancelling structures):
        // STALL_WINDOW accepted steps that together lowered V by less than STALL_REL of itself
        // change AIC = N ln V + ... by less than STALL_REL N, far below any structure decision.
        if history.len() > STALL_WINDOW {
            let before = history[history.len() - 1 - STALL_WINDOW].loss;
            let now = history[history.len() - 1].loss;
            if before - now <= STALL_REL * now {
                termination = Termination::NoProgress;
                break;
            }
        }
    }
    let rss = ee;
    if !rss.is_finite() || theta.iter().any(|v| !v.is_finite()) {
        return Err(Error::NoConvergence { what: "prediction-error minimisation".into(), reason: "non-finite criterion".into() });
    }
    let sigma2 = rss / (rows - d) as f64;
    let (cov, cond) = match GramFactor::new(&h, rows) {
        Ok(f) => (f.inverse() * sigma2, f.cond),
        // A singular Hessian (for example a pole-zero cancellation): the parameters are not
        // identifiable and their covariance is not known.
        Err(_) => (DMatrix::from_element(d, d, f64::NAN), f64::NAN),
    };
    Ok((
        PemFit {
            structure: s.clone(),
            params: theta.as_slice().to_vec(),
            cov,
            rss,
            n_obs: rows,
            t0,
            cond,
            termination,
            iterations,
            history,
            init: init_params,
            init_reflected,
        },
        gap_bound,
    ))
}

/// `horizon`-step prediction of one record with the general model: `yhat = y - Hbar_k e1`,
/// `e1 = D/C (A y - sum B_i/F_i u_i)` the one-step errors (from rest) and `Hbar_k` the first
/// `k` terms of the impulse response of `H = C/(A D)`. `horizon = None` is the simulation
/// `sum_i B_i/(A F_i) u_i` with the first `t0` outputs taken from the data as initial
/// conditions. Samples before `t0` are the measured outputs.
pub fn poly_predict(p: &Polys, rec: &Record<'_>, horizon: Option<usize>) -> Result<Vec<f64>> {
    validate_records(std::slice::from_ref(rec))?;
    let nu = rec.u.len();
    if p.b.len() != nu || p.f.len() != nu {
        return Err(Error::shape("B and F polynomials", format!("{nu} (one per input)"), format!("{} and {}", p.b.len(), p.f.len())));
    }
    for (name, v) in [("a", &p.a), ("c", &p.c), ("d", &p.d)] {
        check_finite(name, v)?;
    }
    for i in 0..nu {
        check_finite(&format!("b[{i}]"), &p.b[i])?;
        check_finite(&format!("f[{i}]"), &p.f[i])?;
    }
    let n = rec.len();
    let mut t0 = p.a.len().max(p.c.len()).max(p.d.len());
    for i in 0..nu {
        t0 = t0.max(p.f[i].len()).max(p.b[i].len().saturating_sub(1));
    }
    let t0 = t0.min(n);
    let out = match horizon {
        Some(0) => return Err(Error::invalid("horizon", 0, "must be >= 1 (or None for simulation)")),
        None => {
            let mut wsum = vec![0.0; n];
            for i in 0..nu {
                let wi = filter(&p.b[i], &p.f[i], rec.u[i]);
                bounded(&wi, &format!("B/F u of input {i}"), &p.f[i])?;
                for (s, w) in wsum.iter_mut().zip(&wi) {
                    *s += w;
                }
            }
            super::simulate(&p.a, &[vec![1.0]], &[&wsum], &rec.y[..t0])?
        }
        Some(k) => {
            let fw = forward(p, rec)?;
            let k = k.min(n.max(1));
            // Impulse response of C/(A D), first k terms.
            let mut imp = vec![0.0; k];
            imp[0] = 1.0;
            let hk = filter(&monic(&p.c), &conv_monic(&p.a, &p.d), &imp);
            bounded(&hk, "the noise model's impulse response", &conv_monic(&p.a, &p.d))?;
            let ek = filter(&hk, &[], &fw.e);
            let mut out: Vec<f64> = rec.y.iter().zip(&ek).map(|(y, e)| y - e).collect();
            bounded(&out, "the prediction", &p.c)?;
            out[..t0].copy_from_slice(&rec.y[..t0]);
            out
        }
    };
    Ok(out)
}

/// Largest number of structures in one [`pem_sweep`].
pub const MAX_SWEEP_STRUCTURES: usize = 10_000;

/// One row of a prediction-error structure sweep.
#[derive(Debug, Clone)]
pub struct PemSweepRow {
    /// `ok`, `unstable` (a pole of A or a root of F on or outside the unit circle),
    /// `not_converged` (iteration limit), `unstable_on_validation`, or `failed: <reason>`.
    pub status: String,
    pub params: Vec<f64>,
    pub loss: f64,
    pub aic: f64,
    pub fpe: f64,
    pub n_obs: usize,
    pub val_fit: Option<f64>,
    pub termination: Option<Termination>,
    /// Upper bound on `loss` above the structure's minimum: 0 when fitted to full tolerance,
    /// positive for a `screened` row (see [`pem_sweep`]).
    pub gap: f64,
}

/// Pooled simulation fit % over validation records.
fn pooled_val_fit(p: &Polys, val: &[Record<'_>]) -> Option<f64> {
    let (mut num, mut sum, mut sq, mut cnt) = (0.0, 0.0, 0.0, 0usize);
    for rec in val {
        let yh = poly_predict(p, rec, None).ok()?;
        let mut t0 = p.a.len().max(p.c.len()).max(p.d.len());
        for i in 0..p.b.len() {
            t0 = t0.max(p.f[i].len()).max(p.b[i].len().saturating_sub(1));
        }
        for t in t0..rec.len() {
            let d = rec.y[t] - yh[t];
            num += d * d;
            sum += rec.y[t];
            sq += rec.y[t] * rec.y[t];
            cnt += 1;
        }
    }
    if cnt < 2 {
        return None;
    }
    let mean = sum / cnt as f64;
    let den = sq - cnt as f64 * mean * mean;
    if !(den > 0.0) || !num.is_finite() {
        return None;
    }
    Some(100.0 * (1.0 - (num / den).sqrt()))
}

/// Resolution of the criteria of screened sweep rows, in AIC units: a screened row's AIC is
/// within this of its full fit's (its V within `SWEEP_AIC_RESOLUTION / N` relative). AIC
/// differences of this size are well inside the sampling spread of AIC itself (the difference
/// of two nested structures' AIC has a standard deviation of order sqrt(2 dd)), so the table's
/// non-contending rows read the same; the contenders are fitted to full tolerance.
pub const SWEEP_AIC_RESOLUTION: f64 = 1.0;
/// Validation fit (percentage points) within which a screened row counts as a contender of the
/// best validation fit. The fit % of a screened iterate differs from its minimum's by far less
/// (its parameters are within `sqrt(gap / lambda_min)` of the minimum), the margin is generous.
const SWEEP_VAL_FIT_MARGIN: f64 = 1.0;

impl PemSweepRow {
    fn screened(&self) -> bool {
        self.termination == Some(Termination::Screened)
    }
}

fn sweep_row(est: &[Record<'_>], s: &PolyStructure, val: Option<&[Record<'_>]>, opts: &PemOptions, screen: Option<f64>) -> PemSweepRow {
    let mut row = PemSweepRow {
        status: "ok".into(),
        params: vec![],
        loss: f64::NAN,
        aic: f64::NAN,
        fpe: f64::NAN,
        n_obs: 0,
        val_fit: None,
        termination: None,
        gap: 0.0,
    };
    match pem_run(est, s, None, opts, screen) {
        Err(e) => row.status = format!("failed: {e}"),
        Ok((fit, gap)) => {
            row.loss = fit.noise_variance();
            row.aic = fit.aic();
            row.fpe = fit.fpe();
            row.n_obs = fit.n_obs;
            row.termination = Some(fit.termination);
            row.gap = gap;
            let p = fit.polys();
            let unstable = crate::linalg::max_root_radius(&p.a) >= 1.0 || p.f.iter().any(|f| crate::linalg::max_root_radius(f) >= 1.0);
            if !fit.termination.converged() {
                row.status = "not_converged".into();
            } else if unstable {
                row.status = "unstable".into();
            }
            if let Some(v) = val {
                row.val_fit = pooled_val_fit(&p, v);
                if row.val_fit.is_none() && row.status == "ok" {
                    row.status = "unstable_on_validation".into();
                }
            }
            row.params = fit.params;
        }
    }
    row
}

/// Fits every structure `(na, nb, nc, nd, nf, nk)` (nb, nf, nk shared by the inputs) in
/// parallel; each row is scored on its own criterion rows (`n_obs`), with the validation
/// simulation fit when `val` is given.
///
/// Screening. Misspecified structures are large-residual problems on which Gauss-Newton
/// converges only linearly (`V_k - V* ~ rho^k`, rho up to 0.8 or more), so a full-tolerance fit of
/// every row spends most of the sweep polishing structures that cannot be chosen. Each row is
/// therefore first fitted until `SCREEN_SAFETY` times its estimated remaining decrease of V is
/// below `SWEEP_AIC_RESOLUTION / N` of V (N the number of samples), i.e. its AIC is known to
/// within `SWEEP_AIC_RESOLUTION` (termination `screened`, bound in `gap`). Then, for AIC, FPE and
/// (with `val`) the validation fit, the best row with status `ok` is fitted to full tolerance,
/// and so is every screened row whose criterion could still reach it: AIC or FPE evaluated at
/// `V - gap` no worse than the best's, or a validation fit within `SWEEP_VAL_FIT_MARGIN`
/// points. This repeats until the best rows are exact, so the rows any criterion can choose, and
/// their order, are those of full fits (a refitted row is its single fit from the start, bit for
/// bit); the other rows keep their screened scores.
pub fn pem_sweep(
    est: &[Record<'_>],
    structures: &[(usize, usize, usize, usize, usize, usize)],
    val: Option<&[Record<'_>]>,
    opts: &PemOptions,
) -> Result<Vec<PemSweepRow>> {
    use rayon::prelude::*;
    let nu = validate_records(est)?;
    if let Some(v) = val {
        let nv = validate_records(v)?;
        if nv != nu {
            return Err(Error::shape("inputs of the validation data", nu, nv));
        }
    }
    if structures.is_empty() {
        return Err(Error::invalid("structures", "[]", "the sweep needs at least one structure"));
    }
    if structures.len() > MAX_SWEEP_STRUCTURES {
        return Err(Error::ResourceLimit {
            what: "structures in the sweep".into(),
            requested: structures.len(),
            limit: MAX_SWEEP_STRUCTURES,
        });
    }
    let shaped: Vec<PolyStructure> = structures
        .iter()
        .map(|&(na, nb, nc, nd, nf, nk)| PolyStructure { na, nb: vec![nb; nu], nc, nd, nf: vec![nf; nu], nk: vec![nk; nu] })
        .collect();
    for s in &shaped {
        s.validate(nu)?;
    }
    let n_samples: usize = est.iter().map(|r| r.len()).sum();
    let tau = SWEEP_AIC_RESOLUTION / n_samples.max(1) as f64;
    let mut rows: Vec<PemSweepRow> = shaped.par_iter().map(|s| sweep_row(est, s, val, opts, Some(tau))).collect();
    // Scores, lower is better: (value, most optimistic value a full fit could reach).
    let aic_score = |r: &PemSweepRow| {
        let rss_low = (r.n_obs as f64 * (r.loss - r.gap)).max(0.0);
        let low = if rss_low > 0.0 { aic(rss_low, r.n_obs, r.params.len()) } else { f64::NEG_INFINITY };
        (r.aic, low)
    };
    let fpe_score = |r: &PemSweepRow| {
        let rss_low = (r.n_obs as f64 * (r.loss - r.gap)).max(0.0);
        (r.fpe, fpe(rss_low, r.n_obs, r.params.len()))
    };
    let val_score = |r: &PemSweepRow| match r.val_fit {
        Some(f) => (-f, -f - if r.screened() { SWEEP_VAL_FIT_MARGIN } else { 0.0 }),
        None => (f64::NAN, f64::NAN),
    };
    type Score<'a> = &'a dyn Fn(&PemSweepRow) -> (f64, f64);
    let mut scores: Vec<Score<'_>> = vec![&aic_score, &fpe_score];
    if val.is_some() {
        scores.push(&val_score);
    }
    // A row a criterion can choose: `ok`, or `unstable` when stability is not required; a row
    // unstable only on validation may become `ok` when fitted fully.
    let contending = |r: &PemSweepRow| matches!(r.status.as_str(), "ok" | "unstable" | "unstable_on_validation");
    loop {
        let mut todo = vec![false; rows.len()];
        for score in &scores {
            let best = (0..rows.len())
                .filter(|&i| rows[i].status == "ok" && score(&rows[i]).0.is_finite())
                .min_by(|&i, &j| score(&rows[i]).0.total_cmp(&score(&rows[j]).0));
            let threshold = match best {
                Some(b) if rows[b].screened() => {
                    todo[b] = true;
                    continue;
                }
                Some(b) => score(&rows[b]).0,
                None => f64::INFINITY,
            };
            // Ties are broken on the number of parameters: equal is a contender too.
            let slack = 1e-9 * threshold.abs();
            for (i, r) in rows.iter().enumerate() {
                if r.screened() && contending(r) {
                    let low = score(r).1;
                    if low.is_nan() || low <= threshold + slack {
                        todo[i] = true;
                    }
                }
            }
        }
        let idx: Vec<usize> = (0..rows.len()).filter(|&i| todo[i]).collect();
        if idx.is_empty() {
            break;
        }
        let refits: Vec<PemSweepRow> = idx.par_iter().map(|&i| sweep_row(est, &shaped[i], val, opts, None)).collect();
        for (i, r) in idx.into_iter().zip(refits) {
            rows[i] = r;
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn gen(p: &Polys, u: &[f64], e: &[f64]) -> Vec<f64> {
        // A y = B/F u + C/D e.
        let w = filter(&p.b[0], &p.f[0], u);
        let nse = filter(&monic(&p.c), &p.d, e);
        let rhs: Vec<f64> = w.iter().zip(&nse).map(|(a, b)| a + b).collect();
        filter(&[1.0], &p.a, &rhs)
    }

    #[test]
    fn armax_recovers_truth() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let nd = Normal::new(0.0, 1.0).unwrap();
        let n = 5000;
        let u: Vec<f64> = (0..n).map(|_| if nd.sample(&mut rng) > 0.0 { 1.0 } else { -1.0 }).collect();
        let e: Vec<f64> = (0..n).map(|_| 0.3 * nd.sample(&mut rng)).collect();
        let truth = Polys { a: vec![-1.5, 0.7], b: vec![vec![0.0, 1.0, 0.5]], c: vec![-1.0, 0.2], d: vec![], f: vec![vec![]] };
        let y = gen(&truth, &u, &e);
        let s = PolyStructure::armax(2, vec![2], 2, vec![1]);
        let fit = pem(&[Record::new(&y, vec![&u])], &s, None, &PemOptions::default()).unwrap();
        assert!(fit.termination.converged(), "{:?}", fit.termination);
        let tp = truth.to_params(&s);
        for (k, (a, b)) in fit.params.iter().zip(&tp).enumerate() {
            let sd = fit.cov[(k, k)].sqrt();
            assert!((a - b).abs() < 4.0 * sd, "param {k}: {a} vs {b} (sd {sd})");
        }
    }

    #[test]
    fn gradient_matches_finite_difference_of_the_criterion() {
        // Check of the filtered derivatives (not used by the estimator): central differences of
        // V against 2 J'e / N.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let nd = Normal::new(0.0, 1.0).unwrap();
        let n = 400;
        let u: Vec<f64> = (0..n).map(|_| nd.sample(&mut rng)).collect();
        let y: Vec<f64> = (0..n).map(|_| nd.sample(&mut rng)).collect();
        let s = PolyStructure { na: 1, nb: vec![2], nc: 1, nd: 2, nf: vec![1], nk: vec![1] };
        let th = [0.2, 0.5, -0.3, 0.4, -0.2, 0.1, -0.5];
        let rec = [Record::new(&y, vec![&u])];
        let p = Polys::from_params(&s, &th);
        let (_, g, _) = normal_equations(&rec, &s, &p, s.t0()).unwrap();
        for k in 0..th.len() {
            let h = 1e-6;
            let mut tp = th.to_vec();
            tp[k] += h;
            let mut tm = th.to_vec();
            tm[k] -= h;
            let vp = rss_at(&rec, &Polys::from_params(&s, &tp), s.t0()).unwrap();
            let vm = rss_at(&rec, &Polys::from_params(&s, &tm), s.t0()).unwrap();
            let fd = (vp - vm) / (2.0 * h);
            assert!((fd - 2.0 * g[k]).abs() < 1e-5 * (1.0 + fd.abs()), "param {k}: {fd} vs {}", 2.0 * g[k]);
        }
    }

    #[test]
    fn reflection_moves_roots_inside() {
        // 1 - 2.5 z^-1 + z^-2 = (1 - 2 z^-1)(1 - 0.5 z^-1): root 2 becomes 0.5.
        let (c, moved) = stabilize(&[-2.5, 1.0]).unwrap();
        assert!(moved);
        assert!((c[0] + 1.0).abs() < 1e-12 && (c[1] - 0.25).abs() < 1e-12, "{c:?}");
    }
}
