//! Jang's hybrid learning.
//!
//! Owns: the epoch loop, the least-squares consequents, the premise gradient, Jang's step-size
//! rule, the checking set and the termination reason. Leaves to others: initial rule bases
//! ([`super::init`]), evaluation ([`super::Anfis::evaluate`]).
//!
//! Each epoch, with premises `theta`:
//!
//! 1. forward pass: the consequents minimise `E = sum_k (y_k - phi_k^T c)^2`, with
//!    `phi_k = [wbar_r x_k^T, wbar_r]_r` (first order) or `[wbar_r]_r` (zero order). The normal
//!    equations `G = sum phi phi^T`, `b = sum phi y` are accumulated over fixed blocks of
//!    [`BLOCK`] samples, each distinct entry of `G` one dot product over the block (see
//!    `normal_equations`; the N x P regressor is never formed), every per-sample step a loop
//!    over the block in the structure-of-arrays layout of [`block`]. Blocks are grouped in a fixed
//!    partition that depends only on N and P, groups run in parallel and their sums are added in
//!    group order, so the result is bitwise the same for any thread count. `G` is scaled to unit
//!    diagonal, `D G D`, and solved by its eigen-decomposition: eigenvalues below
//!    [`EIG_RCOND`] times the largest are dropped (minimum-norm solution in the scaled
//!    coordinates, no ridge). The numerical rank and the condition number of the scaled
//!    regressor `sqrt(lambda_max / lambda_min)` are reported.
//! 2. training RMSE `sqrt(E / N)` and the gradient `dE/dtheta = sum_k -2 e_k sum_r wbar_r
//!    (f_r - yhat_k) d ln w_r / dtheta`, `e_k = y_k - yhat_k`, in one pass over the same blocks;
//! 3. checking RMSE (when a checking set is given); the parameters of the epoch with the lowest
//!    checking RMSE (training RMSE without a checking set) are kept;
//! 4. Jang's step-size rule on the training errors `E_1..E_e`: after four consecutive decreases
//!    the step grows by `grow` (1.1); after two consecutive oscillations (up-down-up-down or
//!    down-up-down-up over the last five errors) it shrinks by `shrink` (0.9);
//! 5. backward pass: `theta -= k g / |g|` (a step of length `k` along the negative gradient),
//!    then the projection: widths at least [`super::MIN_WIDTH_FRACTION`] of the input's
//!    training range, bell exponents at least [`super::MIN_BELL_B`], triangle/trapezoid
//!    breakpoints re-sorted, every parameter within one range of the training interval.
//!
//! Training stops after `epochs` epochs, when the training RMSE reaches `goal`, or when the
//! gradient vanishes (the premises are stationary, further epochs would repeat the last).

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use super::block::{self, Scratch};
use super::{check_data, input_ranges, Anfis, Inputs, MfKind, Order, RuleBase, Stream, MIN_BELL_B, MIN_WIDTH_FRACTION};
use crate::error::{Error, Result};

/// Samples per block of the accumulations.
pub const BLOCK: usize = 256;
/// Relative eigenvalue threshold of the scaled normal equations (directions whose relative
/// singular value in the scaled regressor is below sqrt(1e-13) = 3.2e-7 are dropped).
pub const EIG_RCOND: f64 = 1e-13;
/// Largest number of epochs.
pub const MAX_EPOCHS: usize = 1_000_000;
/// Largest N x R firing-strength table kept for an epoch (doubles; 32 MB): the strengths
/// depend only on the premises, which both passes of an epoch share, so they are formed once.
/// Above it each pass forms them again.
const STRENGTH_CACHE: usize = 1 << 22;
/// Upper bound of the partial sums kept at once (groups x P^2 doubles).
const GROUP_BUDGET: usize = 1 << 24;
const MAX_GROUPS: usize = 64;
const MIN_GROUP_BLOCKS: usize = 4;

/// Options of [`train`].
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub epochs: usize,
    /// Training RMSE at which training stops (0: never).
    pub goal: f64,
    /// Initial step size `k` (length of the premise update, in the inputs' units).
    pub step: f64,
    pub grow: f64,
    pub shrink: f64,
    pub order: Order,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions { epochs: 100, goal: 0.0, step: 0.01, grow: 1.1, shrink: 0.9, order: Order::First }
    }
}

/// Why training stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    Epochs,
    ErrorGoal,
    GradientVanished,
}

impl Termination {
    pub fn as_str(self) -> &'static str {
        match self {
            Termination::Epochs => "epochs",
            Termination::ErrorGoal => "error_goal",
            Termination::GradientVanished => "gradient_vanished",
        }
    }
}

/// One epoch of the history (`rmse_check` NaN without a checking set).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Epoch {
    pub rmse_train: f64,
    pub rmse_check: f64,
    pub step: f64,
}

/// A trained network with its history.
#[derive(Debug, Clone)]
pub struct TrainResult {
    /// The parameters of the best epoch.
    pub model: Anfis,
    /// Index (from 0) of the kept epoch.
    pub best_epoch: usize,
    pub rmse_train: f64,
    /// NaN without a checking set.
    pub rmse_check: f64,
    pub history: Vec<Epoch>,
    pub termination: Termination,
    /// Numerical rank of the kept epoch's consequent least squares, and the parameter count.
    pub rank: usize,
    pub n_consequents: usize,
    /// Condition number of the kept epoch's scaled regressor.
    pub cond: f64,
    /// Consequents of the first forward pass (for checks against other implementations).
    pub first_consequents: Vec<f64>,
}

struct Layout {
    off: Vec<usize>,
    n_mf: usize,
    np: usize,
}

fn layout(m: &Anfis) -> Layout {
    let (off, n_mf) = m.offsets();
    Layout { off, n_mf, np: m.kind.n_params() }
}

/// Fixed partition of `n` samples into groups of whole blocks (at least [`MIN_GROUP_BLOCKS`]
/// blocks per group when there are enough, so that a group's setup is spread over several).
fn groups(n: usize, p: usize) -> Vec<(usize, usize)> {
    let blocks = n.div_ceil(BLOCK).max(1);
    let g = (GROUP_BUDGET / (p * p).max(1)).clamp(1, MAX_GROUPS).min(blocks.div_ceil(MIN_GROUP_BLOCKS));
    let per = blocks.div_ceil(g);
    (0..g).map(|i| (i * per * BLOCK, ((i + 1) * per * BLOCK).min(n))).filter(|(a, b)| a < b).collect()
}

/// The normalised firing strengths of every sample, block after block (block `b` holds samples
/// `b BLOCK ..` rule-major at `b BLOCK R`, see [`block`]), or None when the table would exceed
/// [`STRENGTH_CACHE`]. Blocks are independent, so the parallel fill is exact.
fn firing(m: &Anfis, lay: &Layout, x: &Inputs<'_>) -> Option<Vec<f64>> {
    let nr = m.n_rules();
    let n = x.rows();
    if n.saturating_mul(nr) > STRENGTH_CACHE {
        return None;
    }
    let mut w = vec![0.0; n * nr];
    w.par_chunks_mut(BLOCK * nr).enumerate().for_each_init(
        || Scratch::new(m, lay.n_mf),
        |sc, (b, chunk)| {
            let nb = chunk.len() / nr;
            block::transpose(x, b * BLOCK, nb, &mut sc.xs);
            block::strengths(m, &lay.off, x, b * BLOCK, nb, sc, chunk);
        },
    );
    Some(w)
}

/// Runs `f(s, nb, sc, wbar)` on each block `s..s + nb` of the group `a..b` (`a` a multiple of
/// [`BLOCK`]), with the block's inputs in `sc.xs` and its strengths `wbar` (rule-major): from
/// the table of [`firing`] when kept, else formed here.
fn for_each_block(
    m: &Anfis,
    lay: &Layout,
    x: &Inputs<'_>,
    wt: Option<&[f64]>,
    a: usize,
    b: usize,
    mut f: impl FnMut(usize, usize, &mut Scratch, &[f64]),
) {
    let nr = m.n_rules();
    let mut sc = Scratch::new(m, lay.n_mf);
    let mut local = vec![0.0; if wt.is_none() { BLOCK * nr } else { 0 }];
    let mut s = a;
    while s < b {
        let nb = (s + BLOCK).min(b) - s;
        block::transpose(x, s, nb, &mut sc.xs);
        let wb: &[f64] = match wt {
            Some(t) => &t[s * nr..(s + nb) * nr],
            None => {
                block::strengths(m, &lay.off, x, s, nb, &mut sc, &mut local[..nb * nr]);
                &local[..nb * nr]
            }
        };
        f(s, nb, &mut sc, wb);
        s += nb;
    }
}

/// Normal equations of the consequents for the current premises (`wt`: the strengths of
/// [`firing`], when kept).
///
/// `phi = wbar (x) xt` (Kronecker product of the strengths and `xt = [x, 1]`; zero order:
/// `xt = [1]`), so `G[(r,i),(q,j)] = sum_k wbar_r wbar_q xt_i xt_j` depends only on the
/// unordered pairs {r, q} and {i, j}: per block, the products `wbar_r wbar_q` and `xt_i xt_j`
/// are formed once and each distinct entry is one dot product over the block's samples,
/// `R(R+1)/2 (w)(w+1)/2` of them instead of the `(R w)^2` of `Phi^T Phi` (360 instead of 1024
/// for 8 rules of 3 inputs). `b[(r,i)] = sum_k wbar_r y_k xt_i` likewise.
fn normal_equations(m: &Anfis, lay: &Layout, x: &Inputs<'_>, y: &[f64], wt: Option<&[f64]>) -> (DMatrix<f64>, DVector<f64>) {
    let nr = m.n_rules();
    let w = m.width();
    let p = nr * w;
    // Distinct (i <= j) pairs of xt, and (r <= q) pairs of rules.
    let pairs_x: Vec<(usize, usize)> = (0..w).flat_map(|i| (i..w).map(move |j| (i, j))).collect();
    let pairs_r: Vec<(usize, usize)> = (0..nr).flat_map(|r| (r..nr).map(move |q| (r, q))).collect();
    let (nx, nrq) = (pairs_x.len(), pairs_r.len());
    let parts: Vec<(Vec<f64>, Vec<f64>)> = groups(x.rows(), p)
        .into_par_iter()
        .map(|(a, b)| {
            let mut sacc = vec![0.0; nrq * nx];
            let mut bacc = vec![0.0; p];
            let mut xt = vec![1.0; w * BLOCK];
            let mut xx = vec![0.0; nx * BLOCK];
            let mut ww = vec![0.0; BLOCK];
            for_each_block(m, lay, x, wt, a, b, |s, nb, sc, wb| {
                let e = s + nb;
                // xt rows (the last row stays 1) and their pairwise products.
                xt[(w - 1) * nb..w * nb].fill(1.0);
                xt[..(w - 1) * nb].copy_from_slice(&sc.xs[..(w - 1) * nb]);
                for (k, &(i, j)) in pairs_x.iter().enumerate() {
                    let (xi, xj) = (&xt[i * nb..(i + 1) * nb], &xt[j * nb..(j + 1) * nb]);
                    for ((o, &u), &v) in xx[k * nb..(k + 1) * nb].iter_mut().zip(xi).zip(xj) {
                        *o = u * v;
                    }
                }
                let ww = &mut ww[..nb];
                for (k, &(r, q)) in pairs_r.iter().enumerate() {
                    let (wr, wq) = (&wb[r * nb..(r + 1) * nb], &wb[q * nb..(q + 1) * nb]);
                    for ((o, &u), &v) in ww.iter_mut().zip(wr).zip(wq) {
                        *o = u * v;
                    }
                    for (l, acc) in sacc[k * nx..(k + 1) * nx].iter_mut().enumerate() {
                        *acc += block::dot(ww, &xx[l * nb..(l + 1) * nb]);
                    }
                }
                for r in 0..nr {
                    let wr = &wb[r * nb..(r + 1) * nb];
                    for ((o, &u), &v) in ww.iter_mut().zip(wr).zip(&y[s..e]) {
                        *o = u * v;
                    }
                    for i in 0..w {
                        bacc[r * w + i] += block::dot(ww, &xt[i * nb..(i + 1) * nb]);
                    }
                }
            });
            (sacc, bacc)
        })
        .collect();
    let mut it = parts.into_iter();
    let (mut sacc, mut bacc) = it.next().unwrap_or_else(|| (vec![0.0; nrq * nx], vec![0.0; p]));
    for (si, bi) in it {
        sacc.iter_mut().zip(si).for_each(|(a, b)| *a += b);
        bacc.iter_mut().zip(bi).for_each(|(a, b)| *a += b);
    }
    // Entry (i, j) of the xt pairs, i <= j.
    let mut px = vec![0usize; w * w];
    for (k, &(i, j)) in pairs_x.iter().enumerate() {
        px[i * w + j] = k;
        px[j * w + i] = k;
    }
    let mut g = DMatrix::<f64>::zeros(p, p);
    for (k, &(r, q)) in pairs_r.iter().enumerate() {
        for i in 0..w {
            for j in 0..w {
                let v = sacc[k * nx + px[i * w + j]];
                g[(r * w + i, q * w + j)] = v;
                g[(q * w + j, r * w + i)] = v;
            }
        }
    }
    (g, DVector::from_vec(bacc))
}

/// Minimum-norm solution of the scaled normal equations: `(c, rank, cond)`.
fn solve(g: &DMatrix<f64>, rhs: &DVector<f64>) -> Result<(DVector<f64>, usize, f64)> {
    let p = g.nrows();
    if g.iter().any(|v| !v.is_finite()) || rhs.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite { channel: "consequent normal equations".into(), index: 0, count: 1 });
    }
    let scale = DVector::from_fn(p, |i, _| if g[(i, i)] > 0.0 { 1.0 / g[(i, i)].sqrt() } else { 0.0 });
    let gs = DMatrix::from_fn(p, p, |i, j| g[(i, j)] * scale[i] * scale[j]);
    let bs = DVector::from_fn(p, |i, _| rhs[i] * scale[i]);
    let eig = nalgebra::SymmetricEigen::try_new(gs, f64::EPSILON, 200 * p.max(10)).ok_or_else(|| Error::NoConvergence {
        what: "eigen-decomposition of the consequent normal equations".into(),
        reason: "iteration bound reached".into(),
    })?;
    let lmax = eig.eigenvalues.iter().fold(0.0f64, |a, v| a.max(*v));
    let thr = EIG_RCOND * lmax;
    let mut c = DVector::zeros(p);
    let mut rank = 0;
    let mut lmin = f64::INFINITY;
    for (j, &l) in eig.eigenvalues.iter().enumerate() {
        if l > thr && l > 0.0 {
            rank += 1;
            lmin = lmin.min(l);
            let v = eig.eigenvectors.column(j);
            let coef = v.dot(&bs) / l;
            c.axpy(coef, &v, 1.0);
        }
    }
    for i in 0..p {
        c[i] *= scale[i];
    }
    let cond = if rank > 0 { (lmax / lmin).sqrt() } else { f64::INFINITY };
    Ok((c, rank, cond))
}

/// Sum of squared errors and the premise gradient `dE/dtheta` (flat, per input, MF, parameter).
fn error_and_gradient(m: &Anfis, lay: &Layout, x: &Inputs<'_>, y: &[f64], want_grad: bool, wt: Option<&[f64]>) -> (f64, Vec<f64>) {
    let nr = m.n_rules();
    let ng = lay.n_mf * lay.np;
    // (c, 1/sigma) of every Gaussian MF, flat in MF order: the gradient's block path.
    let gauss: Option<Vec<(f64, f64)>> =
        (want_grad && m.kind == MfKind::Gaussian).then(|| m.mfs.iter().flat_map(|mfs| mfs.iter().map(|p| (p[0], 1.0 / p[1]))).collect());
    let parts: Vec<(f64, Vec<f64>)> = groups(x.rows(), 1)
        .into_par_iter()
        .map(|(a, b)| {
            let mut f = vec![0.0; BLOCK * nr];
            let mut yh = vec![0.0; BLOCK];
            let mut err = vec![0.0; BLOCK];
            let mut gmb = vec![0.0; if gauss.is_some() { BLOCK * lay.n_mf } else { 0 }];
            let mut lm = vec![0.0; lay.n_mf];
            let mut wbar = vec![0.0; nr];
            let mut gm = vec![0.0; lay.n_mf];
            let mut grad = vec![0.0; if want_grad { ng } else { 0 }];
            let mut dl = [0.0; 4];
            let mut sse = 0.0;
            for_each_block(m, lay, x, wt, a, b, |s0, nb, sc, wb| {
                let e0 = s0 + nb;
                // yhat = sum_r wbar_r f_r over the rules that fire, e = y - yhat.
                block::rule_outputs(m, &sc.xs, nb, &mut f);
                let yh = &mut yh[..nb];
                yh.fill(0.0);
                for r in 0..nr {
                    let (wr, fr) = (&wb[r * nb..(r + 1) * nb], &f[r * nb..(r + 1) * nb]);
                    for ((h, &wv), &fv) in yh.iter_mut().zip(wr).zip(fr) {
                        *h += if wv > 0.0 { wv * fv } else { 0.0 };
                    }
                }
                let err = &mut err[..nb];
                for ((ev, &yv), &h) in err.iter_mut().zip(&y[s0..e0]).zip(yh.iter()) {
                    *ev = yv - h;
                }
                // In sample order, as one sum per group.
                for &ev in err.iter() {
                    sse += ev * ev;
                }
                if !want_grad {
                    return;
                }
                if let Some(gp) = &gauss {
                    block::gaussian_gradient(m, &lay.off, gp, sc, nb, wb, &f, yh, err, &mut gmb, &mut grad);
                    return;
                }
                // Other MF kinds, sample by sample: d yhat / d ln w_r = wbar_r (f_r - yhat),
                // collected per MF, times d ln mu / dtheta.
                for s in 0..nb {
                    let xk = x.row(s0 + s);
                    for r in 0..nr {
                        wbar[r] = wb[r * nb + s];
                    }
                    let (yk, e) = (yh[s], err[s]);
                    gm.iter_mut().for_each(|v| *v = 0.0);
                    let mut any = false;
                    for (r, rule) in m.rules.iter().enumerate() {
                        if wbar[r] > 0.0 {
                            let q = wbar[r] * (f[r * nb + s] - yk);
                            for (i, &mi) in rule.iter().enumerate() {
                                gm[lay.off[i] + mi] += q;
                            }
                            any = true;
                        }
                    }
                    if !any {
                        continue;
                    }
                    // A sample with no MF above zero moves no premise.
                    for (i, mfs) in m.mfs.iter().enumerate() {
                        for (j, p) in mfs.iter().enumerate() {
                            lm[lay.off[i] + j] = super::log_mu(m.kind, p, xk[i]);
                        }
                    }
                    if lm.iter().all(|v| *v == f64::NEG_INFINITY) {
                        continue;
                    }
                    for (i, mfs) in m.mfs.iter().enumerate() {
                        for (j, p) in mfs.iter().enumerate() {
                            let fl = lay.off[i] + j;
                            if gm[fl] == 0.0 {
                                continue;
                            }
                            super::dlog_mu(m.kind, p, xk[i], &mut dl);
                            let c = -2.0 * e * gm[fl];
                            for t in 0..lay.np {
                                grad[fl * lay.np + t] += c * dl[t];
                            }
                        }
                    }
                }
            });
            (sse, grad)
        })
        .collect();
    let mut sse = 0.0;
    let mut grad = vec![0.0; if want_grad { ng } else { 0 }];
    for (s, g) in parts {
        sse += s;
        for (a, b) in grad.iter_mut().zip(g) {
            *a += b;
        }
    }
    (sse, grad)
}

/// RMSE of a network on data (checked shapes assumed).
pub(crate) fn rmse(m: &Anfis, x: &Inputs<'_>, y: &[f64]) -> f64 {
    let lay = layout(m);
    let (sse, _) = error_and_gradient(m, &lay, x, y, false, None);
    (sse / x.rows() as f64).sqrt()
}

/// Euclidean norm without overflow (scaled by the largest magnitude).
fn norm(v: &[f64]) -> f64 {
    let big = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    if big == 0.0 || !big.is_finite() {
        return big;
    }
    big * v.iter().map(|x| (x / big) * (x / big)).sum::<f64>().sqrt()
}

/// Keeps premises valid: widths floored, breakpoints ordered, parameters near the data.
fn project(kind: MfKind, p: &mut [f64; 4], lo: f64, hi: f64) {
    let range = hi - lo;
    let wmin = MIN_WIDTH_FRACTION * range;
    let clamp = |v: f64| v.clamp(lo - range, hi + range);
    match kind {
        MfKind::Gaussian => {
            p[0] = clamp(p[0]);
            p[1] = p[1].clamp(wmin, 10.0 * range);
        }
        MfKind::Bell => {
            p[0] = p[0].clamp(wmin, 10.0 * range);
            p[1] = p[1].clamp(MIN_BELL_B, 100.0);
            p[2] = clamp(p[2]);
        }
        MfKind::Triangular | MfKind::Trapezoidal => {
            let k = kind.n_params();
            for v in p[..k].iter_mut() {
                *v = v.clamp(lo - 2.0 * range, hi + 2.0 * range);
            }
            p[..k].sort_by(f64::total_cmp);
            let spread = p[k - 1] - p[0];
            if spread < wmin {
                let mid = 0.5 * (p[k - 1] + p[0]);
                p[0] = mid - 0.5 * wmin;
                p[k - 1] = mid + 0.5 * wmin;
                let (a, b) = (p[0], p[k - 1]);
                for v in p[1..k - 1].iter_mut() {
                    *v = v.clamp(a, b);
                }
            }
        }
    }
}

/// Validates the training data and returns the input ranges.
pub(crate) fn check_xy(x: &Inputs<'_>, y: &[f64], xname: &str, yname: &str) -> Result<()> {
    check_data(xname, x.data)?;
    check_data(yname, y)?;
    if y.len() != x.rows() {
        return Err(Error::shape(yname, format!("{} samples (rows of {xname})", x.rows()), y.len()));
    }
    Ok(())
}

/// Jang's hybrid learning from the initial rule base `init`.
pub fn train(x: &Inputs<'_>, y: &[f64], check: Option<(&Inputs<'_>, &[f64])>, init: &RuleBase, opts: &TrainOptions) -> Result<TrainResult> {
    if opts.epochs == 0 || opts.epochs > MAX_EPOCHS {
        return Err(Error::invalid("epochs", opts.epochs, "must be in 1..1000000"));
    }
    if !(opts.goal >= 0.0) || !opts.goal.is_finite() {
        return Err(Error::invalid("goal", opts.goal, "must be finite and >= 0"));
    }
    crate::error::check_positive("step", opts.step)?;
    if !(opts.grow >= 1.0 && opts.grow <= 10.0) {
        return Err(Error::invalid("grow", opts.grow, "must be in [1, 10]"));
    }
    if !(opts.shrink > 0.0 && opts.shrink <= 1.0) {
        return Err(Error::invalid("shrink", opts.shrink, "must be in (0, 1]"));
    }
    let n_in = init.mfs.len();
    let width = super::n_consequent_cols(n_in, opts.order);
    let mut model = Anfis::new(init.kind, init.mfs.clone(), init.rules.clone(), opts.order, vec![0.0; init.rules.len() * width])?;
    if x.n != n_in {
        return Err(Error::shape("X", format!("{n_in} columns (the rule base's inputs)"), x.n));
    }
    check_xy(x, y, "X", "y")?;
    let p = model.n_rules() * width;
    if x.rows() < p {
        return Err(Error::TooShort {
            needed: p,
            got: x.rows(),
            reason: format!("{} rules x {width} consequent parameters need at least as many training samples", model.n_rules()),
        });
    }
    let ranges = input_ranges(x, "X")?;
    if let Some((xc, yc)) = check {
        if xc.n != n_in {
            return Err(Error::shape("check X", format!("{n_in} columns (as the training X)"), xc.n));
        }
        check_xy(xc, yc, "check X", "check y")?;
        if xc.rows() == 0 {
            return Err(Error::TooShort { needed: 1, got: 0, reason: "the checking set needs samples".into() });
        }
    }
    let lay = layout(&model);
    let nf = x.rows() as f64;
    let mut step = opts.step;
    let mut history: Vec<Epoch> = Vec::with_capacity(opts.epochs.min(10_000));
    let mut best: Option<(f64, usize, Anfis, usize, f64)> = None;
    let mut first_consequents = Vec::new();
    let mut termination = Termination::Epochs;
    for epoch in 0..opts.epochs {
        let wt = firing(&model, &lay, x);
        let (g, rhs) = normal_equations(&model, &lay, x, y, wt.as_deref());
        let (c, rank, cond) = solve(&g, &rhs)?;
        model.consequents = c.as_slice().to_vec();
        if epoch == 0 {
            first_consequents = model.consequents.clone();
        }
        let (sse, grad) = error_and_gradient(&model, &lay, x, y, true, wt.as_deref());
        let rmse_train = (sse / nf).sqrt();
        let rmse_check = check.map(|(xc, yc)| rmse(&model, xc, yc)).unwrap_or(f64::NAN);
        if !rmse_train.is_finite() || (check.is_some() && !rmse_check.is_finite()) {
            return Err(Error::NoConvergence { what: "hybrid learning".into(), reason: format!("the error overflowed at epoch {epoch}") });
        }
        history.push(Epoch { rmse_train, rmse_check, step });
        let score = if check.is_some() { rmse_check } else { rmse_train };
        if best.as_ref().is_none_or(|b| score < b.0) {
            best = Some((score, epoch, model.clone(), rank, cond));
        }
        if rmse_train <= opts.goal {
            termination = Termination::ErrorGoal;
            break;
        }
        // Jang's rule on the last five training errors.
        let h = history.len();
        if h >= 5 {
            let e: Vec<f64> = history[h - 5..].iter().map(|r| r.rmse_train).collect();
            let d: Vec<f64> = e.windows(2).map(|w| w[1] - w[0]).collect();
            if d.iter().all(|v| *v < 0.0) {
                step *= opts.grow;
            } else if (d[0] > 0.0 && d[1] < 0.0 && d[2] > 0.0 && d[3] < 0.0) || (d[0] < 0.0 && d[1] > 0.0 && d[2] < 0.0 && d[3] > 0.0) {
                step *= opts.shrink;
            }
        }
        if epoch + 1 == opts.epochs {
            break;
        }
        let gn = norm(&grad);
        if !(gn > 0.0) || !gn.is_finite() {
            termination = Termination::GradientVanished;
            break;
        }
        for (i, mfs) in model.mfs.iter_mut().enumerate() {
            for (j, prm) in mfs.iter_mut().enumerate() {
                let fl = lay.off[i] + j;
                for t in 0..lay.np {
                    prm[t] -= step * (grad[fl * lay.np + t] / gn);
                }
                project(model.kind, prm, ranges[i].0, ranges[i].1);
            }
        }
    }
    let (_, best_epoch, model, rank, cond) =
        best.ok_or_else(|| Error::NoConvergence { what: "hybrid learning".into(), reason: "no epoch ran".into() })?;
    let h = history[best_epoch];
    Ok(TrainResult {
        model,
        best_epoch,
        rmse_train: h.rmse_train,
        rmse_check: h.rmse_check,
        history,
        termination,
        rank,
        n_consequents: p,
        cond,
        first_consequents,
    })
}

/// A streaming evaluator is cheap to build; re-exported for symmetry with batch evaluation.
pub fn stream(m: &Anfis) -> Stream<'_> {
    Stream::new(m)
}

#[cfg(test)]
mod tests {
    use super::super::{grid, Inputs, MfKind, Order};
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn known_sugeno_system_is_recovered() {
        // Two inputs, 2 Gaussian MFs each at the grid positions, first-order consequents known:
        // with the premises exact, the first forward pass recovers the consequents exactly.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = 400;
        let x: Vec<f64> = (0..2 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let xi = Inputs::new(&x, 2, "X").unwrap();
        let rb = grid(&xi, &[2, 2], MfKind::Gaussian, Order::First).unwrap();
        let truth = vec![1.0, -2.0, 0.5, 0.3, 0.7, -1.0, -1.5, 2.0, 0.1, 0.4, -0.6, 1.2];
        let m = Anfis::new(rb.kind, rb.mfs.clone(), rb.rules.clone(), Order::First, truth.clone()).unwrap();
        let y = m.evaluate(&xi).unwrap();
        let r = train(&xi, &y, None, &rb, &TrainOptions { epochs: 3, ..Default::default() }).unwrap();
        for (a, b) in r.first_consequents.iter().zip(&truth) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        assert!(r.rmse_train < 1e-10);
        assert_eq!(r.rank, 12);
    }

    /// A 3-input Gaussian network with 2, 3 and 2 MFs (12 rules) and random consequents, and
    /// inputs spread far beyond the MFs (some samples take the log-domain strengths).
    fn block_case(n: usize) -> (Vec<f64>, Anfis) {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let x: Vec<f64> = (0..3 * n).map(|k| rng.random_range(-1.0..1.0) * if k % 97 == 0 { 40.0 } else { 1.5 }).collect();
        let xi = Inputs::new(&x, 3, "X").unwrap();
        let rb = grid(&xi, &[2, 3, 2], MfKind::Gaussian, Order::First).unwrap();
        let mut mfs = rb.mfs.clone();
        for m in mfs.iter_mut() {
            for p in m.iter_mut() {
                p[1] *= 0.05;
            }
        }
        // Every other rule of the grid: far samples whose largest MFs form no rule have rule
        // products below the fast path's range.
        let rules: Vec<Vec<usize>> = rb.rules.into_iter().step_by(2).collect();
        let c: Vec<f64> = (0..rules.len() * 4).map(|_| rng.random_range(-2.0..2.0)).collect();
        (x, Anfis::new(rb.kind, mfs, rules, Order::First, c).unwrap())
    }

    #[test]
    fn block_kernels_give_the_per_sample_values() {
        let n = 3 * BLOCK + 17;
        let (x, m) = block_case(n);
        let xi = Inputs::new(&x, 3, "X").unwrap();
        let lay = layout(&m);
        let nr = m.n_rules();
        let table = firing(&m, &lay, &xi).unwrap();
        let (mut lm, mut wbar) = (vec![0.0; lay.n_mf], vec![0.0; nr]);
        let mut slow = 0;
        for k in 0..n {
            let (b, s) = (k / BLOCK, k % BLOCK);
            let nb = BLOCK.min(n - b * BLOCK);
            m.strengths(xi.row(k), &lay.off, &mut lm, &mut wbar);
            for r in 0..nr {
                // Bit for bit: the same operations in the same order.
                assert_eq!(table[b * BLOCK * nr + r * nb + s].to_bits(), wbar[r].to_bits(), "sample {k} rule {r}");
            }
            // The fast path's sum of rule products, each input's MFs shifted by its largest.
            let lmu: Vec<Vec<f64>> =
                m.mfs.iter().enumerate().map(|(i, mfs)| mfs.iter().map(|p| -((xi.row(k)[i] - p[0]) / p[1]).powi(2)).collect()).collect();
            let tops: Vec<f64> = lmu.iter().map(|v| v.iter().fold(f64::NEG_INFINITY, |a, b| a.max(*b))).collect();
            let sum: f64 =
                m.rules.iter().map(|rule| rule.iter().enumerate().map(|(i, &mi)| (lmu[i][mi] - tops[i]).exp()).product::<f64>()).sum();
            slow += usize::from(sum < 1e-250);
        }
        assert!(slow >= 3, "{slow} samples took the log-domain path");
        let mut sc = Scratch::new(&m, lay.n_mf);
        let mut f = vec![0.0; BLOCK * nr];
        block::transpose(&xi, BLOCK, BLOCK, &mut sc.xs);
        block::rule_outputs(&m, &sc.xs, BLOCK, &mut f);
        for s in 0..BLOCK {
            for r in 0..nr {
                assert_eq!(f[r * BLOCK + s].to_bits(), m.rule_output(r, xi.row(BLOCK + s)).to_bits());
            }
        }
    }

    #[test]
    fn normal_equations_equal_the_regressor_products() {
        // G = Phi^T Phi and b = Phi^T y from the materialised regressor (rows phi_k =
        // [wbar_r x_k^T, wbar_r]_r), both with and without the strength table.
        let n = 2 * BLOCK + 5;
        let (x, m) = block_case(n);
        let xi = Inputs::new(&x, 3, "X").unwrap();
        let y: Vec<f64> = (0..n).map(|k| (x[3 * k] + 0.3 * x[3 * k + 2]).sin()).collect();
        let lay = layout(&m);
        let (nr, w) = (m.n_rules(), m.width());
        let p = nr * w;
        let mut phi = DMatrix::<f64>::zeros(n, p);
        let (mut lm, mut wbar) = (vec![0.0; lay.n_mf], vec![0.0; nr]);
        for k in 0..n {
            m.strengths(xi.row(k), &lay.off, &mut lm, &mut wbar);
            for r in 0..nr {
                for i in 0..3 {
                    phi[(k, r * w + i)] = wbar[r] * xi.row(k)[i];
                }
                phi[(k, r * w + 3)] = wbar[r];
            }
        }
        let g_ref = phi.transpose() * &phi;
        let b_ref = phi.transpose() * DVector::from_column_slice(&y);
        let table = firing(&m, &lay, &xi).unwrap();
        for wt in [Some(table.as_slice()), None] {
            let (g, b) = normal_equations(&m, &lay, &xi, &y, wt);
            let scale = g_ref.amax();
            assert!((&g - &g_ref).amax() <= 1e-13 * scale, "G differs by {:e}", (&g - &g_ref).amax());
            assert!((&b - &b_ref).amax() <= 1e-13 * b_ref.amax());
            assert_eq!(g, g.transpose());
        }
    }

    #[test]
    fn block_gradient_matches_finite_differences() {
        // dE/dtheta of the Gaussian block path against central differences of E.
        let n = BLOCK + 40;
        let (x, mut m) = block_case(n);
        for mf in m.mfs.iter_mut() {
            for p in mf.iter_mut() {
                p[1] *= 10.0;
            }
        }
        let xi = Inputs::new(&x, 3, "X").unwrap();
        let y: Vec<f64> = (0..n).map(|k| (x[3 * k] * x[3 * k + 1]).cos()).collect();
        let lay = layout(&m);
        let (_, grad) = error_and_gradient(&m, &lay, &xi, &y, true, None);
        let table = firing(&m, &lay, &xi).unwrap();
        let (_, grad_t) = error_and_gradient(&m, &lay, &xi, &y, true, Some(&table));
        assert_eq!(grad, grad_t);
        // Central differences are good to ~1e-8 of the largest component here (truncation and
        // rounding of E); smaller components are compared to that floor.
        let gmax = grad.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let mut fl = 0;
        for i in 0..m.mfs.len() {
            for j in 0..m.mfs[i].len() {
                for t in 0..2 {
                    let h = 1e-6 * m.mfs[i][j][t].abs().max(1e-3);
                    let e_at = |d: f64| {
                        let mut q = m.clone();
                        q.mfs[i][j][t] += d;
                        error_and_gradient(&q, &lay, &xi, &y, false, None).0
                    };
                    let fd = (e_at(h) - e_at(-h)) / (2.0 * h);
                    let g = grad[2 * fl + t];
                    assert!((g - fd).abs() <= 1e-5 * fd.abs().max(1e-3 * gmax), "input {i} MF {j} param {t}: {g} vs {fd} (max {gmax})");
                }
                fl += 1;
            }
        }
    }

    #[test]
    fn deterministic_across_thread_counts() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let n = 3000;
        let x: Vec<f64> = (0..3 * n).map(|_| rng.random_range(-2.0..2.0)).collect();
        let y: Vec<f64> = (0..n).map(|k| (x[3 * k] * x[3 * k + 1]).sin() + x[3 * k + 2]).collect();
        let xi = Inputs::new(&x, 3, "X").unwrap();
        let rb = grid(&xi, &[2, 2, 2], MfKind::Gaussian, Order::First).unwrap();
        let run = |t: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
            pool.install(|| train(&xi, &y, None, &rb, &TrainOptions { epochs: 5, ..Default::default() }).unwrap())
        };
        let (a, b) = (run(1), run(3));
        // Bitwise equal (the checking RMSE is NaN here: no checking set, so compare the rest).
        let key = |r: &TrainResult| r.history.iter().map(|h| (h.rmse_train.to_bits(), h.step.to_bits())).collect::<Vec<_>>();
        assert_eq!(key(&a), key(&b));
        assert_eq!(a.first_consequents, b.first_consequents);
        assert_eq!(a.model, b.model);
    }

    #[test]
    fn widths_stay_positive_under_huge_steps() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 500;
        let x: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
        let y: Vec<f64> = x.iter().map(|v| (8.0 * v).sin()).collect();
        let xi = Inputs::new(&x, 1, "X").unwrap();
        for kind in [MfKind::Gaussian, MfKind::Bell, MfKind::Triangular, MfKind::Trapezoidal] {
            let rb = grid(&xi, &[4], kind, Order::First).unwrap();
            let r = train(&xi, &y, None, &rb, &TrainOptions { epochs: 20, step: 50.0, ..Default::default() }).unwrap();
            for p in &r.model.mfs[0] {
                kind.validate(p, "mf").unwrap();
            }
            assert!(r.history.iter().all(|h| h.rmse_train.is_finite()));
        }
    }

    #[test]
    fn too_few_samples_is_typed() {
        let x: Vec<f64> = (0..10).map(|k| k as f64).collect();
        let y = x.clone();
        let xi = Inputs::new(&x, 1, "X").unwrap();
        let rb = grid(&xi, &[6], MfKind::Gaussian, Order::First).unwrap();
        assert!(matches!(train(&xi, &y, None, &rb, &TrainOptions::default()), Err(Error::TooShort { needed: 12, got: 10, .. })));
    }
}
