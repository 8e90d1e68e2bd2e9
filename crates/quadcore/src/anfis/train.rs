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
//!    [`BLOCK`] samples (each block's `phi` rows formed in a small buffer and multiplied as one
//!    matrix product; the N x P regressor is never formed). Blocks are grouped in a fixed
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

use nalgebra::{DMatrix, DMatrixView, DVector, DVectorView};
use rayon::prelude::*;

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

/// Fixed partition of `n` samples into groups of whole blocks.
fn groups(n: usize, p: usize) -> Vec<(usize, usize)> {
    let blocks = n.div_ceil(BLOCK).max(1);
    let g = (GROUP_BUDGET / (p * p).max(1)).clamp(1, MAX_GROUPS).min(blocks);
    let per = blocks.div_ceil(g);
    (0..g).map(|i| (i * per * BLOCK, ((i + 1) * per * BLOCK).min(n))).filter(|(a, b)| a < b).collect()
}

/// The normalised firing strengths of every sample (row-major N x R), or None when the table
/// would exceed [`STRENGTH_CACHE`]. Rows are independent, so the parallel fill is exact.
fn firing(m: &Anfis, lay: &Layout, x: &Inputs<'_>) -> Option<Vec<f64>> {
    let nr = m.n_rules();
    let n = x.rows();
    if n.saturating_mul(nr) > STRENGTH_CACHE {
        return None;
    }
    let mut w = vec![0.0; n * nr];
    w.par_chunks_mut(BLOCK * nr).enumerate().for_each(|(b, chunk)| {
        let mut lm = vec![0.0; lay.n_mf];
        for (j, row) in chunk.chunks_exact_mut(nr).enumerate() {
            m.strengths(x.row(b * BLOCK + j), &lay.off, &mut lm, row);
        }
    });
    Some(w)
}

/// Normal equations of the consequents for the current premises (`wt`: the strengths of
/// [`firing`], when kept).
fn normal_equations(m: &Anfis, lay: &Layout, x: &Inputs<'_>, y: &[f64], wt: Option<&[f64]>) -> (DMatrix<f64>, DVector<f64>) {
    let nr = m.n_rules();
    let w = m.width();
    let p = nr * w;
    let parts: Vec<(DMatrix<f64>, DVector<f64>)> = groups(x.rows(), p)
        .into_par_iter()
        .map(|(a, b)| {
            let mut g = DMatrix::<f64>::zeros(p, p);
            let mut rhs = DVector::<f64>::zeros(p);
            let mut lm = vec![0.0; lay.n_mf];
            let mut wbar = vec![0.0; nr];
            let mut buf = vec![0.0; BLOCK * p];
            let mut s = a;
            while s < b {
                let e = (s + BLOCK).min(b);
                let nb = e - s;
                for k in s..e {
                    let xk = x.row(k);
                    let wbar: &[f64] = match wt {
                        Some(t) => &t[k * nr..(k + 1) * nr],
                        None => {
                            m.strengths(xk, &lay.off, &mut lm, &mut wbar);
                            &wbar
                        }
                    };
                    let row = &mut buf[(k - s) * p..(k - s + 1) * p];
                    // phi_k = [wbar_r x_k^T, wbar_r]_r (first order) or [wbar_r]_r (zero order).
                    for (c, &wr) in row.chunks_exact_mut(w).zip(wbar) {
                        let (head, last) = c.split_at_mut(w - 1);
                        for (ci, xi) in head.iter_mut().zip(xk) {
                            *ci = wr * xi;
                        }
                        last[0] = wr;
                    }
                }
                // buf as a column-major p x nb matrix has the phi rows as columns; its
                // transpose is the same buffer with swapped strides. G += Phi^T Phi and
                // b += Phi^T y, both as matrix products of the block.
                let pt = DMatrixView::from_slice(&buf[..nb * p], p, nb);
                let ph = DMatrixView::from_slice_with_strides(&buf[..nb * p], nb, p, p, 1);
                g.gemm(1.0, &pt, &ph, 1.0);
                rhs.gemv(1.0, &pt, &DVectorView::from_slice(&y[s..e], nb), 1.0);
                s = e;
            }
            (g, rhs)
        })
        .collect();
    let mut it = parts.into_iter();
    let (mut g, mut rhs) = it.next().unwrap_or_else(|| (DMatrix::zeros(p, p), DVector::zeros(p)));
    for (gi, ri) in it {
        g += gi;
        rhs += ri;
    }
    (g, rhs)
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
    // (c, 1/sigma) of every Gaussian MF, flat in MF order: the gradient's fast path.
    let gauss: Option<Vec<(f64, f64)>> =
        (want_grad && m.kind == MfKind::Gaussian).then(|| m.mfs.iter().flat_map(|mfs| mfs.iter().map(|p| (p[0], 1.0 / p[1]))).collect());
    let parts: Vec<(f64, Vec<f64>)> = groups(x.rows(), 1)
        .into_par_iter()
        .map(|(a, b)| {
            let mut lm = vec![0.0; lay.n_mf];
            let mut wbar = vec![0.0; nr];
            let mut f = vec![0.0; nr];
            let mut gm = vec![0.0; lay.n_mf];
            let mut grad = vec![0.0; if want_grad { ng } else { 0 }];
            let mut dl = [0.0; 4];
            let mut sse = 0.0;
            for k in a..b {
                let xk = x.row(k);
                let wbar: &[f64] = match wt {
                    Some(t) => &t[k * nr..(k + 1) * nr],
                    None => {
                        m.strengths(xk, &lay.off, &mut lm, &mut wbar);
                        &wbar
                    }
                };
                let mut yh = 0.0;
                for r in 0..nr {
                    f[r] = m.rule_output(r, xk);
                    if wbar[r] > 0.0 {
                        yh += wbar[r] * f[r];
                    }
                }
                let e = y[k] - yh;
                sse += e * e;
                if !want_grad {
                    continue;
                }
                // d yhat / d ln w_r = wbar_r (f_r - yhat); collected per MF.
                gm.iter_mut().for_each(|v| *v = 0.0);
                let mut any = false;
                for (r, rule) in m.rules.iter().enumerate() {
                    if wbar[r] > 0.0 {
                        let q = wbar[r] * (f[r] - yh);
                        for (i, &mi) in rule.iter().enumerate() {
                            gm[lay.off[i] + mi] += q;
                        }
                        any = true;
                    }
                }
                if !any {
                    continue;
                }
                if let Some(gp) = &gauss {
                    // Gaussian premises, ln mu = -d^2 with d = (x - c)/sigma (1/sigma kept per
                    // MF, no division per sample): d ln mu/dc = 2 d/sigma, d ln mu/dsigma =
                    // 2 d^2/sigma. `lm` holds d; a sample where every d^2 overflows (no MF
                    // above zero) moves no premise.
                    let mut live = false;
                    for (i, mfs) in m.mfs.iter().enumerate() {
                        for j in 0..mfs.len() {
                            let fl = lay.off[i] + j;
                            let d = (xk[i] - gp[fl].0) * gp[fl].1;
                            lm[fl] = d;
                            live |= (d * d).is_finite();
                        }
                    }
                    if !live {
                        continue;
                    }
                    for (fl, (&d, &(_, inv))) in lm.iter().zip(gp.iter()).enumerate() {
                        if gm[fl] == 0.0 {
                            continue;
                        }
                        let c = -2.0 * e * gm[fl];
                        let t = 2.0 * d * inv;
                        grad[2 * fl] += c * t;
                        grad[2 * fl + 1] += c * t * d;
                    }
                    continue;
                }
                if wt.is_some() {
                    // With the strengths from the table, `lm` is not this sample's: only the
                    // test below needs it (a sample with no MF above zero moves no premise).
                    for (i, mfs) in m.mfs.iter().enumerate() {
                        for (j, p) in mfs.iter().enumerate() {
                            lm[lay.off[i] + j] = super::log_mu(m.kind, p, xk[i]);
                        }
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
