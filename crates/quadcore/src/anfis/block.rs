//! Block kernels of hybrid learning: the firing strengths, the rule outputs and the Gaussian
//! premise gradient of up to [`BLOCK`] samples at once.
//!
//! Owns: the structure-of-arrays layout of a block and the loops over its samples. Leaves to
//! others: the epoch loop, the normal equations and the sums over blocks ([`mod@super::train`]),
//! single-sample evaluation (`Anfis::strengths`, [`super::Stream`]).
//!
//! A block's inputs are held input-major (`xs[i * nb + s]` is input `i` of sample `s`), its
//! normalised strengths rule-major (`w[r * nb + s]`), its MF values MF-major. Every step is
//! then a loop over the block's samples with no dependence between them, which the compiler
//! turns into vector instructions (4 samples per instruction with AVX2); the per-sample form
//! of the same arithmetic spent most of an epoch on one lane. The results are those of the
//! per-sample functions, operation for operation: the same products, sums and shifts in the
//! same order (the sums over samples aside, which the callers own).

use super::train::BLOCK;
use super::{exp_nonpos, flush, Anfis, Inputs, MfKind, MIN_SUM};

/// Scratch of one block (allocated once per parallel task, reused block after block).
pub(crate) struct Scratch {
    /// Inputs of the block, input-major (n_inputs x nb).
    pub xs: Vec<f64>,
    /// MF values (or, in the gradient, the normalised distances `d = (x - c) / sigma`), MF-major.
    pub lm: Vec<f64>,
    top: Vec<f64>,
    sum: Vec<f64>,
    ok: Vec<bool>,
    wrow: Vec<f64>,
    lrow: Vec<f64>,
}

impl Scratch {
    pub fn new(m: &Anfis, n_mf: usize) -> Self {
        Scratch {
            xs: vec![0.0; m.n_inputs() * BLOCK],
            lm: vec![0.0; n_mf * BLOCK],
            top: vec![0.0; BLOCK],
            sum: vec![0.0; BLOCK],
            ok: vec![true; BLOCK],
            wrow: vec![0.0; m.n_rules()],
            lrow: vec![0.0; n_mf],
        }
    }
}

/// Rows `start..start + nb` of `x` into `xs`, input-major.
pub(crate) fn transpose(x: &Inputs<'_>, start: usize, nb: usize, xs: &mut [f64]) {
    let n = x.n;
    let rows = &x.data[start * n..(start + nb) * n];
    for (s, row) in rows.chunks_exact(n).enumerate() {
        for (i, &v) in row.iter().enumerate() {
            xs[i * nb + s] = v;
        }
    }
}

/// Normalised firing strengths of samples `start..start + nb` (inputs already in `sc.xs`) into
/// `w` (rule-major, R x nb), as [`Anfis::strengths`] forms them for each sample.
pub(crate) fn strengths(m: &Anfis, off: &[usize], x: &Inputs<'_>, start: usize, nb: usize, sc: &mut Scratch, w: &mut [f64]) {
    if m.kind != MfKind::Gaussian {
        for s in 0..nb {
            m.strengths(x.row(start + s), off, &mut sc.lrow, &mut sc.wrow);
            for (r, &v) in sc.wrow.iter().enumerate() {
                w[r * nb + s] = v;
            }
        }
        return;
    }
    let ok = &mut sc.ok[..nb];
    ok.fill(true);
    // Per input: ln mu = -((x - c) / sigma)^2 of each MF, shifted by the input's largest, then
    // mu~ = exp(ln mu - max) in (0, 1].
    for (i, mfs) in m.mfs.iter().enumerate() {
        let xi = &sc.xs[i * nb..(i + 1) * nb];
        let top = &mut sc.top[..nb];
        top.fill(f64::NEG_INFINITY);
        for (j, p) in mfs.iter().enumerate() {
            let row = &mut sc.lm[(off[i] + j) * nb..(off[i] + j + 1) * nb];
            let (c, sg) = (p[0], p[1]);
            for ((v, t), &xv) in row.iter_mut().zip(top.iter_mut()).zip(xi) {
                let q = (xv - c) / sg;
                *v = -(q * q);
                *t = t.max(*v);
            }
        }
        for (o, t) in ok.iter_mut().zip(top.iter()) {
            *o &= t.is_finite();
        }
        for j in 0..mfs.len() {
            let row = &mut sc.lm[(off[i] + j) * nb..(off[i] + j + 1) * nb];
            for (v, &t) in row.iter_mut().zip(top.iter()) {
                *v = exp_nonpos(*v - t);
            }
        }
    }
    // Rule products w_r = prod_i mu~_{i, m_ri} and their sum, rule by rule.
    let sum = &mut sc.sum[..nb];
    sum.fill(0.0);
    for (r, rule) in m.rules.iter().enumerate() {
        let wr = &mut w[r * nb..(r + 1) * nb];
        wr.copy_from_slice(&sc.lm[off[0] * nb + rule[0] * nb..][..nb]);
        for (i, &mi) in rule.iter().enumerate().skip(1) {
            let f = &sc.lm[(off[i] + mi) * nb..(off[i] + mi + 1) * nb];
            for (a, &b) in wr.iter_mut().zip(f) {
                *a *= b;
            }
        }
        for (t, &a) in sum.iter_mut().zip(wr.iter()) {
            *t += a;
        }
    }
    // Normalised by 1 / sum (kept in `sum`); a sample whose sum left the fast path's range, or
    // with an input without any MF above zero, is formed again in the log domain.
    for (o, t) in ok.iter_mut().zip(sum.iter_mut()) {
        *o = *o && *t >= MIN_SUM && t.is_finite();
        *t = 1.0 / *t;
    }
    for r in 0..m.rules.len() {
        let wr = &mut w[r * nb..(r + 1) * nb];
        for (a, &inv) in wr.iter_mut().zip(sum.iter()) {
            *a = flush(*a * inv);
        }
    }
    for s in 0..nb {
        if !sc.ok[s] {
            m.strengths_log(x.row(start + s), off, &mut sc.lrow, &mut sc.wrow);
            for (r, &v) in sc.wrow.iter().enumerate() {
                w[r * nb + s] = v;
            }
        }
    }
}

/// Rule outputs `f_r = c_r0 x_0 + ... + c_r,n-1 x_n-1 + c_rn` of the block (inputs in `xs`) into
/// `f` (rule-major), as [`Anfis::rule_output`] forms them.
pub(crate) fn rule_outputs(m: &Anfis, xs: &[f64], nb: usize, f: &mut [f64]) {
    let w = m.width();
    for r in 0..m.rules.len() {
        let c = &m.consequents[r * w..(r + 1) * w];
        let fr = &mut f[r * nb..(r + 1) * nb];
        fr.fill(c[w - 1]);
        if m.order == super::Order::First {
            for (i, &ci) in c[..w - 1].iter().enumerate() {
                let xi = &xs[i * nb..(i + 1) * nb];
                for (a, &xv) in fr.iter_mut().zip(xi) {
                    *a += ci * xv;
                }
            }
        }
    }
}

/// `sum_s a_s b_s` with [`LANES`] partial sums (added lane by lane at the end), so that the
/// products run as vector fused multiply-adds.
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..LANES {
            acc[l] = x[l].mul_add(y[l], acc[l]);
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail = x.mul_add(*y, tail);
    }
    acc.iter().sum::<f64>() + tail
}

/// Lanes of the gradient sums (partial sums kept per lane so that the sums over the block's
/// samples run as vector additions; they are added lane by lane at the end).
const LANES: usize = 8;

/// Adds to `grad` the Gaussian premise gradient of the block: per MF `(c, sigma)` flat at
/// `2 fl`, `2 fl + 1`,
/// `dE/dc = sum_s -2 e_s gm_s 2 d_s / sigma`, `dE/dsigma = sum_s -2 e_s gm_s 2 d_s^2 / sigma`,
/// with `gm_s = sum over the rules using the MF of wbar_r (f_r - yhat)` (rules with wbar_r = 0
/// left out), `d = (x - c) / sigma` (`1/sigma` per MF in `gauss`). A sample where no `d^2` is
/// finite moves no premise, nor does an MF with `gm_s = 0`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gaussian_gradient(
    m: &Anfis,
    off: &[usize],
    gauss: &[(f64, f64)],
    sc: &mut Scratch,
    nb: usize,
    wb: &[f64],
    f: &[f64],
    yh: &[f64],
    e: &[f64],
    gm: &mut [f64],
    grad: &mut [f64],
) {
    let n_mf = gauss.len();
    let gm = &mut gm[..n_mf * nb];
    gm.fill(0.0);
    let q = &mut sc.top[..nb];
    for (r, rule) in m.rules.iter().enumerate() {
        let wr = &wb[r * nb..(r + 1) * nb];
        let fr = &f[r * nb..(r + 1) * nb];
        for ((qv, &wv), (&fv, &hv)) in q.iter_mut().zip(wr).zip(fr.iter().zip(yh)) {
            *qv = if wv > 0.0 { wv * (fv - hv) } else { 0.0 };
        }
        for (i, &mi) in rule.iter().enumerate() {
            let g = &mut gm[(off[i] + mi) * nb..(off[i] + mi + 1) * nb];
            for (gv, &qv) in g.iter_mut().zip(q.iter()) {
                *gv += qv;
            }
        }
    }
    // d of every MF into `lm`; `ok` marks the samples with some finite d^2.
    let live = &mut sc.ok[..nb];
    live.fill(false);
    for (i, mfs) in m.mfs.iter().enumerate() {
        let xi = &sc.xs[i * nb..(i + 1) * nb];
        for j in 0..mfs.len() {
            let fl = off[i] + j;
            let (c, inv) = gauss[fl];
            let d = &mut sc.lm[fl * nb..(fl + 1) * nb];
            for ((dv, l), &xv) in d.iter_mut().zip(live.iter_mut()).zip(xi) {
                *dv = (xv - c) * inv;
                *l |= (*dv * *dv).is_finite();
            }
        }
    }
    // -2 e per sample (the common factor of both derivatives).
    let ce = &mut sc.sum[..nb];
    for (c, &ev) in ce.iter_mut().zip(e) {
        *c = -2.0 * ev;
    }
    let live = &sc.ok[..nb];
    for fl in 0..n_mf {
        let inv = gauss[fl].1;
        let g = &gm[fl * nb..(fl + 1) * nb];
        let d = &sc.lm[fl * nb..(fl + 1) * nb];
        let (mut a0, mut a1) = ([0.0f64; LANES], [0.0f64; LANES]);
        let full = nb - nb % LANES;
        let term = |s: usize| -> (f64, f64) {
            if g[s] != 0.0 && live[s] {
                let c = ce[s] * g[s];
                let t = 2.0 * d[s] * inv;
                (c * t, c * t * d[s])
            } else {
                (0.0, 0.0)
            }
        };
        for s0 in (0..full).step_by(LANES) {
            for l in 0..LANES {
                let (u, v) = term(s0 + l);
                a0[l] += u;
                a1[l] += v;
            }
        }
        for s in full..nb {
            let (u, v) = term(s);
            a0[0] += u;
            a1[0] += v;
        }
        grad[2 * fl] += a0.iter().sum::<f64>();
        grad[2 * fl + 1] += a1.iter().sum::<f64>();
    }
}
