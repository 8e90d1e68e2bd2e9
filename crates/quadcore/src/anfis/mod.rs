//! ANFIS: adaptive-network fuzzy inference (Takagi-Sugeno networks) trained by Jang's hybrid
//! learning, rule-base initialisation, input selection and NARX simulation.
//!
//! Owns: membership functions and their gradients, the five-layer network (premises, product
//! T-norm, normalisation, zero- or first-order consequents, sum), batch and streaming evaluation,
//! grid / subtractive-clustering / fuzzy c-means rule bases ([`init`]), hybrid learning
//! ([`train()`]), input selection ([`select`]) and free-run NARX simulation ([`narx_simulate`]).
//! Leaves to others: building lagged regressors from experiments and comparing models
//! (`quadid.anfis`, `quadid.ident`), the identification spine ([`crate::ident`]).
//!
//! The network for inputs `x = (x_1..x_n)` and rules `r = 1..R`:
//!
//! - layer 1: `mu_{i,m}(x_i)` for MF `m` of input `i` (see [`MfKind`] for each shape);
//! - layer 2: `w_r = prod_i mu_{i, m(r,i)}(x_i)` (product T-norm);
//! - layer 3: `wbar_r = w_r / sum_s w_s`;
//! - layer 4: `f_r = p_r . x + q_r` (first order) or `f_r = q_r` (zero order);
//! - layer 5: `y = sum_r wbar_r f_r`.
//!
//! Firing strengths are formed in the log domain, `ln w_r = sum_i ln mu_{i,m(r,i)}`, and
//! normalised after subtracting the largest, so that a sample far from every MF (all `w_r`
//! underflowing) still gets the normalised strengths of its nearest rules rather than 0/0. When
//! no rule fires at all (every `ln w_r = -inf`, possible only with triangular/trapezoidal MFs)
//! the sample gets equal strengths `1/R` and contributes no premise gradient.

pub mod block;
pub mod init;
pub mod select;
pub mod train;

use crate::error::{Error, Result};

pub use init::{fcm, grid, subtractive, FcmInit, RuleBase};
pub use select::{select_inputs, SelectMethod, SelectOptions, Selection, Trial};
pub use train::{train, Epoch, Termination, TrainOptions, TrainResult};

/// Largest number of rules a network may have (grid partitions are refused above it before
/// anything is allocated: 6 inputs x 5 MFs = 15 625 rules is refused with that count).
pub const MAX_RULES: usize = 1024;
/// Largest number of consequent parameters `R (n + 1)`: the normal equations are this size
/// squared (2000^2 doubles = 32 MB).
pub const MAX_CONSEQUENTS: usize = 2000;
/// Largest number of network inputs.
pub const MAX_INPUTS: usize = 64;
/// Largest number of MFs on one input.
pub const MAX_MFS: usize = 64;
/// Largest magnitude accepted in inputs and targets. Products of regressors and targets over
/// 1e8 samples stay below 1e210, so sums of squares cannot overflow.
pub const MAX_ABS: f64 = 1e100;
/// Inputs whose range (max - min) is at most this, or at most 1e-12 of their magnitude, are
/// constant: no MF width can be placed on them.
pub const MIN_RANGE: f64 = 1e-100;
/// Premise widths are kept at or above this fraction of the training range of their input
/// (Gaussian sigma, bell a, the support of triangles and trapezoids): the projection that keeps
/// widths positive whatever the gradient does.
pub const MIN_WIDTH_FRACTION: f64 = 1e-3;
/// Lower bound of the bell exponent `b`.
pub const MIN_BELL_B: f64 = 0.05;

/// Membership-function shapes. Parameters are stored in 4 slots, unused ones zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MfKind {
    /// `[c, sigma]`: `mu = exp(-(x - c)^2 / sigma^2)`, the width convention of the thesis
    /// (eq 4.18). MATLAB's `gaussmf` standard deviation `s` is `sigma / sqrt(2)`.
    Gaussian,
    /// `[a, b, c]`: `mu = 1 / (1 + |(x - c)/a|^(2b))` (generalised bell, `a` the half width).
    Bell,
    /// `[a, b, c]` with `a <= b <= c`, `a < c`: rises on `(a, b]`, falls on `(b, c)`, 1 at `b`.
    Triangular,
    /// `[a, b, c, d]` with `a <= b <= c <= d`, `a < d`: rises on `(a, b)`, 1 on `[b, c]`, falls on `(c, d)`.
    Trapezoidal,
}

impl MfKind {
    /// Number of parameters of one MF.
    pub fn n_params(self) -> usize {
        match self {
            MfKind::Gaussian => 2,
            MfKind::Bell | MfKind::Triangular => 3,
            MfKind::Trapezoidal => 4,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            MfKind::Gaussian => "gaussian",
            MfKind::Bell => "bell",
            MfKind::Triangular => "triangular",
            MfKind::Trapezoidal => "trapezoidal",
        }
    }
    pub fn parse(s: &str) -> Result<MfKind> {
        match s {
            "gaussian" => Ok(MfKind::Gaussian),
            "bell" => Ok(MfKind::Bell),
            "triangular" => Ok(MfKind::Triangular),
            "trapezoidal" => Ok(MfKind::Trapezoidal),
            other => Err(Error::invalid("mf", other, "one of 'gaussian', 'bell', 'triangular', 'trapezoidal'")),
        }
    }

    /// Checks one MF's parameters (finite, widths positive, breakpoints ordered).
    pub fn validate(self, p: &[f64; 4], what: &str) -> Result<()> {
        let k = self.n_params();
        if p[..k].iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(what, format!("{:?}", &p[..k]), "MF parameters must be finite"));
        }
        let ok = match self {
            MfKind::Gaussian => p[1] >= f64::MIN_POSITIVE,
            MfKind::Bell => p[0] >= f64::MIN_POSITIVE && p[1] >= f64::MIN_POSITIVE,
            MfKind::Triangular => p[0] <= p[1] && p[1] <= p[2] && p[0] < p[2],
            MfKind::Trapezoidal => p[0] <= p[1] && p[1] <= p[2] && p[2] <= p[3] && p[0] < p[3],
        };
        if ok {
            Ok(())
        } else {
            let c = match self {
                MfKind::Gaussian => "gaussian [c, sigma] needs sigma > 0",
                MfKind::Bell => "bell [a, b, c] needs a > 0 and b > 0",
                MfKind::Triangular => "triangular [a, b, c] needs a <= b <= c and a < c",
                MfKind::Trapezoidal => "trapezoidal [a, b, c, d] needs a <= b <= c <= d and a < d",
            };
            Err(Error::invalid(what, format!("{:?}", &p[..k]), c))
        }
    }
}

/// Normalised strengths below this are set to zero. A rule that fires at 1e-100 of the total
/// moves no output by a representable amount (its share of `yhat` is 1e-100 of its output), but
/// its products in the normal equations and the gradient fall into the subnormal range, where
/// every multiplication costs a hundred times more: training that sharpens its MFs slowed by
/// half from epoch to epoch before this floor.
pub const TINY_STRENGTH: f64 = 1e-100;

/// Smallest sum of the fast path's rule products accepted by [`Anfis::strengths`] (far above
/// the subnormals, so the normalised strengths keep full precision).
const MIN_SUM: f64 = 1e-250;

#[inline]
fn flush(w: f64) -> f64 {
    if w < TINY_STRENGTH {
        0.0
    } else {
        w
    }
}

/// `e^x` for `x <= 0` (the shifted log-MF values of [`Anfis::strengths`]), to within 2 ulp of
/// the correctly rounded value on `[-708, 0]`, and 0 below -708 (where `e^x` is subnormal;
/// such a factor cannot change a normalised strength by more than 1e-300 relative).
///
/// Inlined instead of a libm call, which dominated the firing strengths: `x = k ln2 + r` with
/// `k` the integer nearest to `x / ln2` and `|r| <= ln2/2` (Cody and Waite's two-part ln2,
/// exact products), `e^r` by its Taylor polynomial of degree 12 (remainder below
/// `0.3466^13/13! = 1.7e-16` relative), times `2^k` formed from its exponent bits. Branch-free
/// (selects, integer arithmetic on the bits, `k` by the 1.5 * 2^52 shifter rather than a
/// float-to-integer conversion), so that a loop of it over a block of samples compiles to
/// vector instructions.
#[inline(always)]
pub(crate) fn exp_nonpos(x: f64) -> f64 {
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    const INV_LN2: f64 = std::f64::consts::LOG2_E;
    // 1.5 * 2^52: x / ln2 + SHIFT rounds to an integer, held in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let under = !(x >= -708.0);
    let xc = if under { -708.0 } else { x };
    let kd = xc.mul_add(INV_LN2, SHIFT);
    let k = kd - SHIFT;
    let r = (xc - k * LN2_HI) - k * LN2_LO;
    // 1/n! for n = 12 down to 1, Horner from the highest power.
    const C: [f64; 12] = [
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
    ];
    let mut p = C[0];
    for &c in &C[1..] {
        p = p.mul_add(r, c);
    }
    p = p.mul_add(r, 1.0);
    // k in [-1022, 0]: the low 12 bits of kd's representation are k mod 4096, and k + 1023 in
    // the exponent field is 2^k, a normal double.
    let scale = f64::from_bits(kd.to_bits().wrapping_add(1023) << 52);
    let v = p * scale;
    if under {
        if x.is_nan() {
            x
        } else {
            0.0
        }
    } else {
        v
    }
}

/// `ln mu(x)` of one MF (may be `-inf` for triangles and trapezoids outside their support).
#[inline]
pub fn log_mu(kind: MfKind, p: &[f64; 4], x: f64) -> f64 {
    match kind {
        MfKind::Gaussian => {
            let q = (x - p[0]) / p[1];
            -(q * q)
        }
        MfKind::Bell => {
            let z = ((x - p[2]) / p[0]).abs();
            if z == 0.0 {
                return 0.0;
            }
            let lt = 2.0 * p[1] * z.ln();
            if lt > 700.0 {
                -lt
            } else {
                -lt.exp().ln_1p()
            }
        }
        MfKind::Triangular => {
            let (a, b, c) = (p[0], p[1], p[2]);
            if x == b {
                0.0
            } else if x < b {
                if x <= a {
                    f64::NEG_INFINITY
                } else {
                    ((x - a) / (b - a)).ln()
                }
            } else if x >= c {
                f64::NEG_INFINITY
            } else {
                ((c - x) / (c - b)).ln()
            }
        }
        MfKind::Trapezoidal => {
            let (a, b, c, d) = (p[0], p[1], p[2], p[3]);
            if x >= b && x <= c {
                0.0
            } else if x < b {
                if x <= a {
                    f64::NEG_INFINITY
                } else {
                    ((x - a) / (b - a)).ln()
                }
            } else if x >= d {
                f64::NEG_INFINITY
            } else {
                ((d - x) / (d - c)).ln()
            }
        }
    }
}

/// Gradient of `ln mu(x)` with respect to the MF's parameters, written into `g[..n_params]`.
/// Zero where `mu = 0` (no rule using it carries weight there) and at kinks the one-sided value.
#[inline]
pub fn dlog_mu(kind: MfKind, p: &[f64; 4], x: f64, g: &mut [f64; 4]) {
    *g = [0.0; 4];
    match kind {
        MfKind::Gaussian => {
            // l = -(x-c)^2/s^2: dl/dc = 2 (x-c)/s^2, dl/ds = 2 (x-c)^2/s^3.
            let s = p[1];
            let q = (x - p[0]) / s;
            g[0] = 2.0 * q / s;
            g[1] = 2.0 * q * q / s;
        }
        MfKind::Bell => {
            // l = -ln(1 + t), t = |d/a|^(2b), d = x - c; with h = t/(1+t):
            // dl/da = 2b h/a, dl/db = -2 ln|d/a| h, dl/dc = 2b h/d.
            let (a, b, c) = (p[0], p[1], p[2]);
            let d = x - c;
            let z = (d / a).abs();
            if z == 0.0 {
                return;
            }
            let lz = z.ln();
            let lt = 2.0 * b * lz;
            let h = if lt > 700.0 { 1.0 } else { 1.0 / (1.0 + (-lt).exp()) };
            g[0] = 2.0 * b * h / a;
            g[1] = -2.0 * lz * h;
            g[2] = 2.0 * b * h / d;
        }
        MfKind::Triangular => {
            let (a, b, c) = (p[0], p[1], p[2]);
            if x < b && x > a {
                // l = ln(x-a) - ln(b-a)
                g[0] = -1.0 / (x - a) + 1.0 / (b - a);
                g[1] = -1.0 / (b - a);
            } else if x > b && x < c {
                // l = ln(c-x) - ln(c-b)
                g[2] = 1.0 / (c - x) - 1.0 / (c - b);
                g[1] = 1.0 / (c - b);
            }
        }
        MfKind::Trapezoidal => {
            let (a, b, c, d) = (p[0], p[1], p[2], p[3]);
            if x < b && x > a {
                g[0] = -1.0 / (x - a) + 1.0 / (b - a);
                g[1] = -1.0 / (b - a);
            } else if x > c && x < d {
                g[3] = 1.0 / (d - x) - 1.0 / (d - c);
                g[2] = 1.0 / (d - c);
            }
        }
    }
}

/// Zero-order (`f_r = q_r`) or first-order (`f_r = p_r . x + q_r`) consequents.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    Zero,
    First,
}

impl Order {
    pub fn parse(v: usize) -> Result<Order> {
        match v {
            0 => Ok(Order::Zero),
            1 => Ok(Order::First),
            _ => Err(Error::invalid("order", v, "0 (constant consequents) or 1 (linear consequents)")),
        }
    }
    pub fn as_usize(self) -> usize {
        match self {
            Order::Zero => 0,
            Order::First => 1,
        }
    }
}

/// Inputs as a row-major `N x n` buffer (one sample per row).
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    pub data: &'a [f64],
    pub n: usize,
}

impl<'a> Inputs<'a> {
    /// Checks the buffer holds whole rows of `n > 0` values.
    pub fn new(data: &'a [f64], n: usize, what: &str) -> Result<Inputs<'a>> {
        if n == 0 {
            return Err(Error::shape(what, "at least one input column", "0 columns"));
        }
        if n > MAX_INPUTS {
            return Err(Error::ResourceLimit { what: format!("{what}: input columns"), requested: n, limit: MAX_INPUTS });
        }
        if !data.len().is_multiple_of(n) {
            return Err(Error::shape(what, format!("a multiple of {n} values"), data.len()));
        }
        Ok(Inputs { data, n })
    }
    pub fn rows(&self) -> usize {
        self.data.len() / self.n
    }
    #[inline]
    pub fn row(&self, k: usize) -> &'a [f64] {
        &self.data[k * self.n..(k + 1) * self.n]
    }
}

/// Checks finiteness and the magnitude bound [`MAX_ABS`] of a data buffer.
pub(crate) fn check_data(what: &str, x: &[f64]) -> Result<()> {
    crate::error::check_finite(what, x)?;
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if peak > MAX_ABS {
        return Err(Error::invalid(what, format!("{peak:e}"), "magnitudes up to 1e100 are accepted; rescale the data (a change of unit)"));
    }
    Ok(())
}

/// Per-column `(min, max)` of the inputs, refusing constant columns (zero MF width).
pub fn input_ranges(x: &Inputs<'_>, what: &str) -> Result<Vec<(f64, f64)>> {
    let mut r = vec![(f64::INFINITY, f64::NEG_INFINITY); x.n];
    for k in 0..x.rows() {
        for (i, v) in x.row(k).iter().enumerate() {
            r[i].0 = r[i].0.min(*v);
            r[i].1 = r[i].1.max(*v);
        }
    }
    for (i, (lo, hi)) in r.iter().enumerate() {
        let range = hi - lo;
        if !(range > MIN_RANGE) || !(range > 1e-12 * lo.abs().max(hi.abs())) {
            return Err(Error::invalid(
                &format!("{what}[:, {i}]"),
                format!("range {range:e}"),
                "an input must vary over the data (a constant input gives MFs of zero width); drop it or rescale",
            ));
        }
    }
    Ok(r)
}

/// A Takagi-Sugeno network: MFs per input, rules (one MF index per input), consequents.
#[derive(Debug, Clone, PartialEq)]
pub struct Anfis {
    pub kind: MfKind,
    /// `mfs[i][m]`: parameters of MF `m` of input `i` (see [`MfKind`]).
    pub mfs: Vec<Vec<[f64; 4]>>,
    /// `rules[r][i]`: which MF of input `i` rule `r` uses.
    pub rules: Vec<Vec<usize>>,
    pub order: Order,
    /// Row-major `R x (n + 1)` `[p_1..p_n, q]` (first order) or `R x 1` `[q]` (zero order).
    pub consequents: Vec<f64>,
}

impl Anfis {
    /// Builds and validates a network.
    pub fn new(kind: MfKind, mfs: Vec<Vec<[f64; 4]>>, rules: Vec<Vec<usize>>, order: Order, consequents: Vec<f64>) -> Result<Anfis> {
        let n = mfs.len();
        if n == 0 {
            return Err(Error::shape("mfs", "at least one input", "0 inputs"));
        }
        if n > MAX_INPUTS {
            return Err(Error::ResourceLimit { what: "inputs".into(), requested: n, limit: MAX_INPUTS });
        }
        for (i, m) in mfs.iter().enumerate() {
            if m.is_empty() {
                return Err(Error::shape(&format!("mfs[{i}]"), "at least one MF", "none"));
            }
            if m.len() > MAX_MFS {
                return Err(Error::ResourceLimit { what: format!("MFs of input {i}"), requested: m.len(), limit: MAX_MFS });
            }
            for (j, p) in m.iter().enumerate() {
                kind.validate(p, &format!("mfs[{i}][{j}]"))?;
            }
        }
        if rules.is_empty() {
            return Err(Error::shape("rules", "at least one rule", "none"));
        }
        check_rule_count(rules.len(), n, order)?;
        for (r, rule) in rules.iter().enumerate() {
            if rule.len() != n {
                return Err(Error::shape(&format!("rules[{r}]"), format!("{n} MF indices"), rule.len()));
            }
            for (i, &m) in rule.iter().enumerate() {
                if m >= mfs[i].len() {
                    return Err(Error::invalid(&format!("rules[{r}][{i}]"), m, &format!("an MF index below {}", mfs[i].len())));
                }
            }
        }
        let width = n_consequent_cols(n, order);
        if consequents.len() != rules.len() * width {
            return Err(Error::shape("consequents", format!("{} x {width} values", rules.len()), consequents.len()));
        }
        crate::error::check_finite("consequents", &consequents)?;
        Ok(Anfis { kind, mfs, rules, order, consequents })
    }

    pub fn n_inputs(&self) -> usize {
        self.mfs.len()
    }
    pub fn n_rules(&self) -> usize {
        self.rules.len()
    }
    /// Consequent parameters per rule.
    pub fn width(&self) -> usize {
        n_consequent_cols(self.n_inputs(), self.order)
    }

    /// Normalised firing strengths `wbar` of one sample into `wbar` (length R); `lm` (scratch,
    /// length sum of MF counts) and the MF offsets `off`.
    ///
    /// `wbar_r = w_r / sum_s w_s` with `w_r = prod_i mu_{i, m_ri}(x_i)`. Fast path: each input's
    /// MF values are taken relative to that input's largest, `mu~ = exp(ln mu - max_j ln mu)`
    /// (one `exp` per MF rather than one per rule: 6 instead of 8 for 3 inputs x 2 MFs, 9
    /// instead of 27 for 3 x 3), and the rule products of these factors in (0, 1] cannot
    /// overflow; the common shift cancels in the normalisation. When some input has no MF
    /// above zero (a sample outside every triangle) or the products underflow (a rule base
    /// without the rule of every input's largest MF, far from all rules), the strengths are
    /// formed in the log domain instead, shifted by the largest rule log-strength, which is
    /// exact for any sample; with every rule at zero the strengths are uniform. On return `lm`
    /// holds the factors `mu~` (fast path) or the `ln mu` (log domain).
    #[inline]
    pub(crate) fn strengths(&self, x: &[f64], off: &[usize], lm: &mut [f64], wbar: &mut [f64]) {
        let mut fast = true;
        for (i, m) in self.mfs.iter().enumerate() {
            let seg = &mut lm[off[i]..off[i] + m.len()];
            let mut top = f64::NEG_INFINITY;
            for (v, p) in seg.iter_mut().zip(m) {
                *v = log_mu(self.kind, p, x[i]);
                top = top.max(*v);
            }
            if !top.is_finite() {
                fast = false;
                continue;
            }
            for v in seg.iter_mut() {
                *v = exp_nonpos(*v - top);
            }
        }
        if fast {
            let mut s = 0.0;
            for (w, rule) in wbar.iter_mut().zip(&self.rules) {
                let mut p = 1.0;
                for (i, &m) in rule.iter().enumerate() {
                    p *= lm[off[i] + m];
                }
                *w = p;
                s += p;
            }
            if s >= MIN_SUM && s.is_finite() {
                let inv = 1.0 / s;
                for w in wbar.iter_mut() {
                    *w = flush(*w * inv);
                }
                return;
            }
        }
        self.strengths_log(x, off, lm, wbar);
    }

    /// The log-domain form of [`Anfis::strengths`] (see there).
    pub(crate) fn strengths_log(&self, x: &[f64], off: &[usize], lm: &mut [f64], wbar: &mut [f64]) {
        for (i, m) in self.mfs.iter().enumerate() {
            for (j, p) in m.iter().enumerate() {
                lm[off[i] + j] = log_mu(self.kind, p, x[i]);
            }
        }
        let mut top = f64::NEG_INFINITY;
        for (r, rule) in self.rules.iter().enumerate() {
            let mut l = 0.0;
            for (i, &m) in rule.iter().enumerate() {
                l += lm[off[i] + m];
            }
            wbar[r] = l;
            top = top.max(l);
        }
        let nr = self.rules.len();
        if top == f64::NEG_INFINITY || !top.is_finite() {
            wbar.iter_mut().for_each(|w| *w = 1.0 / nr as f64);
            return;
        }
        let mut s = 0.0;
        for w in wbar.iter_mut() {
            *w = (*w - top).exp();
            s += *w;
        }
        for w in wbar.iter_mut() {
            *w = flush(*w / s);
        }
    }

    /// Rule output `f_r(x)`.
    #[inline]
    pub(crate) fn rule_output(&self, r: usize, x: &[f64]) -> f64 {
        let w = self.width();
        let c = &self.consequents[r * w..(r + 1) * w];
        let mut f = c[w - 1];
        if self.order == Order::First {
            for (p, v) in c[..w - 1].iter().zip(x) {
                f += p * v;
            }
        }
        f
    }

    pub(crate) fn offsets(&self) -> (Vec<usize>, usize) {
        let mut off = Vec::with_capacity(self.mfs.len());
        let mut t = 0;
        for m in &self.mfs {
            off.push(t);
            t += m.len();
        }
        (off, t)
    }

    /// Batch evaluation of every row of `x`; rows run in parallel.
    pub fn evaluate(&self, x: &Inputs<'_>) -> Result<Vec<f64>> {
        use rayon::prelude::*;
        if x.n != self.n_inputs() {
            return Err(Error::shape("X", format!("{} columns", self.n_inputs()), x.n));
        }
        check_data("X", x.data)?;
        let n = x.rows();
        let mut out = vec![0.0; n];
        out.par_chunks_mut(train::BLOCK).enumerate().for_each(|(b, chunk)| {
            let mut s = Stream::new(self);
            for (k, o) in chunk.iter_mut().enumerate() {
                *o = s.eval(x.row(b * train::BLOCK + k));
            }
        });
        if let Some(i) = out.iter().position(|v| !v.is_finite()) {
            return Err(overflow_error(i));
        }
        Ok(out)
    }
}

pub(crate) fn overflow_error(row: usize) -> Error {
    Error::invalid(
        "X",
        format!("row {row}"),
        "the model's output overflows for this input; it lies far outside the range the model was trained on",
    )
}

/// Consequent columns per rule.
pub fn n_consequent_cols(n_inputs: usize, order: Order) -> usize {
    match order {
        Order::Zero => 1,
        Order::First => n_inputs + 1,
    }
}

/// Refuses rule bases above [`MAX_RULES`] or whose consequents exceed [`MAX_CONSEQUENTS`].
pub fn check_rule_count(rules: usize, n_inputs: usize, order: Order) -> Result<()> {
    if rules > MAX_RULES {
        return Err(Error::ResourceLimit { what: "rules".into(), requested: rules, limit: MAX_RULES });
    }
    let p = rules.saturating_mul(n_consequent_cols(n_inputs, order));
    if p > MAX_CONSEQUENTS {
        return Err(Error::ResourceLimit {
            what: "consequent parameters (rules x (inputs + 1))".into(),
            requested: p,
            limit: MAX_CONSEQUENTS,
        });
    }
    Ok(())
}

/// Streaming single-sample evaluation: the form flight code would run (no allocation per
/// sample; scratch owned by the stream).
#[derive(Debug, Clone)]
pub struct Stream<'m> {
    model: std::borrow::Cow<'m, Anfis>,
    off: Vec<usize>,
    lm: Vec<f64>,
    wbar: Vec<f64>,
}

impl<'m> Stream<'m> {
    pub fn new(model: &'m Anfis) -> Stream<'m> {
        let (off, t) = model.offsets();
        Stream { model: std::borrow::Cow::Borrowed(model), off, lm: vec![0.0; t], wbar: vec![0.0; model.n_rules()] }
    }
    /// A stream that owns its network (for callers that keep it beyond the network's scope).
    pub fn owned(model: Anfis) -> Stream<'static> {
        let (off, t) = model.offsets();
        let nr = model.n_rules();
        Stream { model: std::borrow::Cow::Owned(model), off, lm: vec![0.0; t], wbar: vec![0.0; nr] }
    }
    /// Output for one sample; the caller has checked its length and finiteness.
    #[inline]
    pub(crate) fn eval(&mut self, x: &[f64]) -> f64 {
        self.model.strengths(x, &self.off, &mut self.lm, &mut self.wbar);
        let mut y = 0.0;
        for r in 0..self.wbar.len() {
            if self.wbar[r] > 0.0 {
                y += self.wbar[r] * self.model.rule_output(r, x);
            }
        }
        y
    }
    /// Output for one sample, checked: `x` has one value per input, finite, within [`MAX_ABS`].
    pub fn step(&mut self, x: &[f64]) -> Result<f64> {
        if x.len() != self.model.n_inputs() {
            return Err(Error::shape("x", format!("{} values", self.model.n_inputs()), x.len()));
        }
        check_data("x", x)?;
        let y = self.eval(x);
        if y.is_finite() {
            Ok(y)
        } else {
            Err(overflow_error(0))
        }
    }
}

/// Free-run (recursive) simulation of a NARX network whose inputs are, in order, `y(t - l)`
/// for `l` in `y_lags` then `u_i(t - l)` for `l` in `u_lags[i]`. Samples `t < t0` are the
/// measured `y` (initial conditions); from `t0` on each output is fed back. Refused as an
/// unstable simulation when it leaves the magnitude bound [`MAX_ABS`].
pub fn narx_simulate(model: &Anfis, y_lags: &[usize], u_lags: &[Vec<usize>], y: &[f64], u: &[&[f64]], t0: usize) -> Result<Vec<f64>> {
    let n = y.len();
    check_narx(model, y_lags, u_lags, u, n, t0)?;
    check_data("y", y)?;
    for (i, ui) in u.iter().enumerate() {
        check_data(&format!("u[{i}]"), ui)?;
    }
    let mut out = y.to_vec();
    let mut s = Stream::new(model);
    let mut x = vec![0.0; model.n_inputs()];
    for t in t0.min(n)..n {
        let mut k = 0;
        for &l in y_lags {
            x[k] = out[t - l];
            k += 1;
        }
        for (i, ls) in u_lags.iter().enumerate() {
            for &l in ls {
                x[k] = u[i][t - l];
                k += 1;
            }
        }
        let v = s.eval(&x);
        if !(v.abs() <= MAX_ABS) {
            return Err(Error::UnstableSimulation {
                reason: format!("the free-run output left |y| <= 1e100 at sample {t}"),
                max_pole_radius: f64::NAN,
            });
        }
        out[t] = v;
    }
    Ok(out)
}

fn check_narx(model: &Anfis, y_lags: &[usize], u_lags: &[Vec<usize>], u: &[&[f64]], n: usize, t0: usize) -> Result<()> {
    let nin = y_lags.len() + u_lags.iter().map(|v| v.len()).sum::<usize>();
    if nin != model.n_inputs() {
        return Err(Error::shape("lags", format!("{} regressors (the model's inputs)", model.n_inputs()), nin));
    }
    if u_lags.len() != u.len() {
        return Err(Error::shape("u", format!("{} input channels", u_lags.len()), u.len()));
    }
    for (i, ui) in u.iter().enumerate() {
        if ui.len() != n {
            return Err(Error::shape(&format!("u[{i}]"), format!("{n} samples"), ui.len()));
        }
    }
    let maxlag = y_lags.iter().chain(u_lags.iter().flatten()).copied().max().unwrap_or(0);
    if y_lags.contains(&0) {
        return Err(Error::invalid("y_lags", 0, "output lags must be >= 1"));
    }
    if t0 < maxlag {
        return Err(Error::invalid("t0", t0, "must be at least the largest lag"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fd(kind: MfKind, p: [f64; 4], x: f64) {
        let mut g = [0.0; 4];
        dlog_mu(kind, &p, x, &mut g);
        for k in 0..kind.n_params() {
            let h = 1e-6 * p[k].abs().max(1.0);
            let mut pp = p;
            let mut pm = p;
            pp[k] += h;
            pm[k] -= h;
            let num = (log_mu(kind, &pp, x) - log_mu(kind, &pm, x)) / (2.0 * h);
            assert!((num - g[k]).abs() < 1e-5 * num.abs().max(1.0), "{kind:?} param {k}: {num} vs {}", g[k]);
        }
    }

    #[test]
    fn mf_gradients_match_finite_differences() {
        fd(MfKind::Gaussian, [0.3, 0.7, 0.0, 0.0], 1.1);
        fd(MfKind::Bell, [0.8, 1.7, 0.2, 0.0], -0.9);
        fd(MfKind::Triangular, [-1.0, 0.2, 1.5, 0.0], -0.3);
        fd(MfKind::Triangular, [-1.0, 0.2, 1.5, 0.0], 0.9);
        fd(MfKind::Trapezoidal, [-1.0, -0.5, 0.5, 1.5], -0.8);
        fd(MfKind::Trapezoidal, [-1.0, -0.5, 0.5, 1.5], 1.0);
    }

    #[test]
    fn inlined_exp_is_within_two_ulp_of_libm() {
        let mut worst = 0.0f64;
        let n = 200_000;
        for i in 0..=n {
            let x = -708.0 * (i as f64 / n as f64).powi(3);
            let (a, b) = (exp_nonpos(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        // Tiny arguments and exact points.
        for x in [0.0, -0.0, -1e-300, -1e-17, -f64::MIN_POSITIVE, -std::f64::consts::LN_2, -1.0, -707.9] {
            let (a, b) = (exp_nonpos(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst <= 2.0 * f64::EPSILON, "worst relative error {worst:e}");
        assert_eq!(exp_nonpos(0.0), 1.0);
        assert_eq!(exp_nonpos(-709.0), 0.0);
        assert_eq!(exp_nonpos(f64::NEG_INFINITY), 0.0);
        assert!(exp_nonpos(f64::NAN).is_nan());
    }

    #[test]
    fn fast_and_log_domain_strengths_agree() {
        // A grid rule base (fast path) and a far sample of a two-rule base whose products
        // underflow (log-domain path) both give the exact normalised strengths.
        let m = Anfis::new(
            MfKind::Gaussian,
            vec![vec![[0.0, 1.0, 0.0, 0.0], [2.0, 0.7, 0.0, 0.0]], vec![[-1.0, 0.5, 0.0, 0.0], [1.0, 2.0, 0.0, 0.0]]],
            vec![vec![0, 0], vec![0, 1], vec![1, 0], vec![1, 1]],
            Order::Zero,
            vec![0.0; 4],
        )
        .unwrap();
        let (off, n_mf) = m.offsets();
        let (mut lm, mut w, mut w2) = (vec![0.0; n_mf], vec![0.0; 4], vec![0.0; 4]);
        for x in [[0.3, -0.2], [5.0, 4.0], [-30.0, 25.0]] {
            m.strengths(&x, &off, &mut lm, &mut w);
            m.strengths_log(&x, &off, &mut lm, &mut w2);
            // exp of a sum against a product of exps: the rounding of an argument near -100
            // is 1.4e-14 absolute, so small strengths agree to about that relative error.
            for (a, b) in w.iter().zip(&w2) {
                assert!((a - b).abs() <= 1e-13 * b.max(1e-300), "{x:?}: {w:?} vs {w2:?}");
            }
        }
        // Rules (0, 1) and (1, 0) only: at x = (-40, 40) every product underflows.
        let far = Anfis::new(
            MfKind::Gaussian,
            vec![vec![[0.0, 0.5, 0.0, 0.0], [2.0, 0.5, 0.0, 0.0]], vec![[0.0, 0.5, 0.0, 0.0], [2.0, 0.5, 0.0, 0.0]]],
            vec![vec![0, 1], vec![1, 0]],
            Order::Zero,
            vec![0.0; 2],
        )
        .unwrap();
        let (off, n_mf) = far.offsets();
        let mut lm = vec![0.0; n_mf];
        let (mut w, mut w2) = (vec![0.0; 2], vec![0.0; 2]);
        far.strengths(&[-40.0, 40.0], &off, &mut lm, &mut w);
        far.strengths_log(&[-40.0, 40.0], &off, &mut lm, &mut w2);
        assert_eq!(w, w2);
        assert!((w[0] + w[1] - 1.0).abs() < 1e-15 && w.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn gaussian_is_the_thesis_form() {
        let p = [1.0, 2.0, 0.0, 0.0];
        assert!((log_mu(MfKind::Gaussian, &p, 3.0).exp() - (-1.0f64).exp()).abs() < 1e-15);
    }

    #[test]
    fn far_samples_keep_finite_strengths() {
        let m = Anfis::new(
            MfKind::Gaussian,
            vec![vec![[0.0, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]]],
            vec![vec![0], vec![1]],
            Order::Zero,
            vec![-1.0, 2.0],
        )
        .unwrap();
        let mut s = Stream::new(&m);
        // exp(-1e4) underflows for both MFs; the nearer one (centre 1) takes all the weight.
        assert_eq!(s.step(&[100.0]).unwrap(), 2.0);
        assert_eq!(s.step(&[-100.0]).unwrap(), -1.0);
        assert!(s.step(&[f64::NAN]).is_err());
        assert!(s.step(&[1.0, 2.0]).is_err());
    }
}
