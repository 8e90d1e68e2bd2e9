//! One-pass sums behind the magnetometer fit of [`super::mag`].
//!
//! Every pass reads the points once and keeps only fixed-size accumulators: no per-point
//! temporary vectors. The loops work on [`V`], `LANES` independent points side by side with one
//! partial sum per lane (the compiler maps the lane arithmetic to SIMD instructions); lanes are
//! added together at the end. A last, partial block is evaluated on a padded copy into fresh
//! accumulators of which only the live lanes are kept, so the main loops carry no masks. The
//! sums are the same quantities as the straightforward loops of the fit, accumulated in a
//! different order (differences are rounding).

use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub};

/// Points per step of the accumulation loops (independent partial sums per lane).
const LANES: usize = 2;

/// `LANES` values, one per point, with lane-wise arithmetic.
#[derive(Clone, Copy)]
struct V([f64; LANES]);

impl V {
    const ZERO: V = V([0.0; LANES]);

    #[inline(always)]
    fn splat(x: f64) -> V {
        V([x; LANES])
    }
    #[inline(always)]
    fn sqrt(self) -> V {
        V(self.0.map(f64::sqrt))
    }
    #[inline(always)]
    fn sum(self) -> f64 {
        self.0.iter().sum()
    }
}

macro_rules! lane_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for V {
            type Output = V;
            #[inline(always)]
            fn $f(self, o: V) -> V {
                V(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl AddAssign for V {
    #[inline(always)]
    fn add_assign(&mut self, o: V) {
        *self = *self + o;
    }
}

impl Neg for V {
    type Output = V;
    #[inline(always)]
    fn neg(self) -> V {
        V(self.0.map(|x| -x))
    }
}

/// `M v` for a row-major 3x3 `m` and a lane vector `v`.
#[inline(always)]
fn mat_vec(m: &[[f64; 3]; 3], v: &[V; 3]) -> [V; 3] {
    std::array::from_fn(|a| V::splat(m[a][0]) * v[0] + V::splat(m[a][1]) * v[1] + V::splat(m[a][2]) * v[2])
}

/// Lanes of the points `block[3 l .. 3 l + 3]` by axis (block of `3 LANES` row-major values).
#[inline(always)]
fn load_rows(block: &[f64]) -> [V; 3] {
    std::array::from_fn(|a| V(std::array::from_fn(|l| block[3 * l + a])))
}

/// Row-major tail (fewer than `LANES` points) padded with copies of its first point.
#[inline(always)]
fn pad_rows(rem: &[f64]) -> [V; 3] {
    let k = rem.len() / 3;
    load_rows(&std::array::from_fn::<f64, { 3 * LANES }, _>(|j| if j / 3 < k { rem[j] } else { rem[j % 3] }))
}

/// `acc += t` on the first `live` lanes.
#[inline(always)]
fn add_live<const K: usize>(acc: &mut [V; K], t: &[V; K], live: usize) {
    for (a, b) in acc.iter_mut().zip(t) {
        for l in 0..live {
            a.0[l] += b.0[l];
        }
    }
}

/// Sums of pass 1 over the raw points, shifted by the first point `x0` and the first norm `k0`
/// (shifted data keep the variance formulas free of cancellation).
pub(super) struct RawSums {
    pub n: usize,
    /// `x0`.
    pub shift: [f64; 3],
    /// `sum (x - x0)` per axis.
    pub s1: [f64; 3],
    /// `sum (x - x0)_a (x - x0)_b` for (a, b) = 00, 11, 22, 01, 02, 12.
    pub s2: [f64; 6],
    /// `k0 = |x0|`.
    pub norm_shift: f64,
    /// `sum (|x| - k0)` and `sum (|x| - k0)^2`.
    pub ns1: f64,
    pub ns2: f64,
    /// False when some coordinate is NaN or infinite.
    pub finite: bool,
}

impl RawSums {
    /// Mean `mu = x0 + s1 / n` (units of the points).
    pub fn mean(&self) -> [f64; 3] {
        let n = self.n as f64;
        [self.shift[0] + self.s1[0] / n, self.shift[1] + self.s1[1] / n, self.shift[2] + self.s1[2] / n]
    }

    /// Population covariance `C_ab = s2_ab / n - (s1_a / n)(s1_b / n)` (units squared), row-major.
    pub fn covariance(&self) -> [[f64; 3]; 3] {
        let n = self.n as f64;
        let d = [self.s1[0] / n, self.s1[1] / n, self.s1[2] / n];
        let c = |k: usize, a: usize, b: usize| self.s2[k] / n - d[a] * d[b];
        let (c00, c11, c22, c01, c02, c12) = (c(0, 0, 0), c(1, 1, 1), c(2, 2, 2), c(3, 0, 1), c(4, 0, 2), c(5, 1, 2));
        [[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]
    }

    /// Mean and population standard deviation of the raw norms `|x|`.
    pub fn norm_mean_std(&self) -> (f64, f64) {
        let n = self.n as f64;
        let d = self.ns1 / n;
        (self.norm_shift + d, (self.ns2 / n - d * d).max(0.0).sqrt())
    }
}

/// One step of [`raw_sums`]: `acc = [s1 (3), s2 (6), ns1, ns2, flag]`.
#[inline(always)]
fn raw_step(acc: &mut [V; 12], p: [V; 3], x0: &[f64; 3], k0: f64) {
    let d: [V; 3] = std::array::from_fn(|a| p[a] - V::splat(x0[a]));
    acc[0] += d[0];
    acc[1] += d[1];
    acc[2] += d[2];
    acc[3] += d[0] * d[0];
    acc[4] += d[1] * d[1];
    acc[5] += d[2] * d[2];
    acc[6] += d[0] * d[1];
    acc[7] += d[0] * d[2];
    acc[8] += d[1] * d[2];
    // |x| - k0 (units of the points)
    let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - V::splat(k0);
    acc[9] += r;
    acc[10] += r * r;
    // 0 * (non-finite) is NaN, 0 * finite is 0: the flag cannot overflow.
    acc[11] += V::ZERO * (p[0] + p[1] + p[2]);
}

/// Pass 1: shifted first and second moments, raw norm statistics and the finiteness check of
/// row-major points `flat` (length `3 n`, `n >= 1`).
pub(super) fn raw_sums(flat: &[f64]) -> RawSums {
    let n = flat.len() / 3;
    let x0 = [flat[0], flat[1], flat[2]];
    let k0 = (x0[0] * x0[0] + x0[1] * x0[1] + x0[2] * x0[2]).sqrt();
    let mut acc = [V::ZERO; 12];
    let mut blocks = flat.chunks_exact(3 * LANES);
    for b in blocks.by_ref() {
        raw_step(&mut acc, load_rows(b), &x0, k0);
    }
    let rem = blocks.remainder();
    if !rem.is_empty() {
        let mut t = [V::ZERO; 12];
        raw_step(&mut t, pad_rows(rem), &x0, k0);
        add_live(&mut acc, &t, rem.len() / 3);
    }
    let s = acc.map(V::sum);
    RawSums {
        n,
        shift: x0,
        s1: [s[0], s[1], s[2]],
        s2: [s[3], s[4], s[5], s[6], s[7], s[8]],
        norm_shift: k0,
        ns1: s[9],
        ns2: s[10],
        finite: s[11] == 0.0,
    }
}

/// Exponents `(a, b, c)` of the 35 monomials `y0^a y1^b y2^c` of degree <= 4, in the order in
/// which [`whitened_moments`] accumulates them.
const MONOMIALS: [[u8; 3]; 35] = [
    [0, 0, 0],
    // degree 1
    [1, 0, 0], [0, 1, 0], [0, 0, 1],
    // degree 2
    [2, 0, 0], [0, 2, 0], [0, 0, 2], [1, 1, 0], [1, 0, 1], [0, 1, 1],
    // degree 3
    [3, 0, 0], [2, 1, 0], [2, 0, 1], [1, 2, 0], [0, 3, 0], [0, 2, 1], [1, 0, 2], [0, 1, 2], [0, 0, 3], [1, 1, 1],
    // degree 4
    [4, 0, 0], [0, 4, 0], [0, 0, 4], [3, 1, 0], [3, 0, 1], [1, 3, 0], [0, 3, 1], [1, 0, 3], [0, 1, 3],
    [2, 2, 0], [2, 0, 2], [0, 2, 2], [2, 1, 1], [1, 2, 1], [1, 1, 2],
];

/// Terms of the design vector `d(y) = [y0^2, y1^2, y2^2, 2 y1 y2, 2 y0 y2, 2 y0 y1, 2 y0, 2 y1,
/// 2 y2, 1]` of the quadric of [`super::mag`]: exponents and factors.
const DESIGN: [([u8; 3], f64); 10] = [
    ([2, 0, 0], 1.0),
    ([0, 2, 0], 1.0),
    ([0, 0, 2], 1.0),
    ([0, 1, 1], 2.0),
    ([1, 0, 1], 2.0),
    ([1, 1, 0], 2.0),
    ([1, 0, 0], 2.0),
    ([0, 1, 0], 2.0),
    ([0, 0, 1], 2.0),
    ([0, 0, 0], 1.0),
];

/// Whitened points `y = W (x - mu)` stored by axis (for the refinement passes).
pub(super) struct Whitened {
    pub y: [Vec<f64>; 3],
}

/// One step of [`whitened_moments`]: whitens the points and adds their 34 non-constant
/// monomials (order of `MONOMIALS`); returns the whitened points.
#[inline(always)]
fn moment_step(acc: &mut [V; 34], p: [V; 3], mu: &[f64; 3], w: &[[f64; 3]; 3]) -> [V; 3] {
    let d: [V; 3] = std::array::from_fn(|a| p[a] - V::splat(mu[a]));
    let y = mat_vec(w, &d);
    let [y0, y1, y2] = y;
    let (a, b, c, p, q, r) = (y0 * y0, y1 * y1, y2 * y2, y0 * y1, y0 * y2, y1 * y2);
    let m = [
        y0, y1, y2, a, b, c, p, q, r,
        a * y0, a * y1, a * y2, b * y0, b * y1, b * y2, c * y0, c * y1, c * y2, p * y2,
        a * a, b * b, c * c, a * p, a * q, b * p, b * r, c * q, c * r, a * b, a * c, b * c, a * r, b * q, c * p,
    ];
    for (s, v) in acc.iter_mut().zip(m) {
        *s += v;
    }
    y
}

/// Pass 2: the 10x10 scatter `S = sum_i d(y_i) d(y_i)^T` of the whitened points
/// `y = W (x - mu)` (dimensionless), from the 35 monomial sums
/// `m(a, b, c) = sum_i y0^a y1^b y2^c`: `S_jk = f_j f_k m(e_j + e_k)` with the exponents `e` and
/// factors `f` of the design terms. With `keep`, the whitened points are returned too.
pub(super) fn whitened_moments(flat: &[f64], mu: &[f64; 3], w: &[[f64; 3]; 3], keep: bool) -> ([[f64; 10]; 10], Option<Whitened>) {
    let n = flat.len() / 3;
    let mut acc = [V::ZERO; 34];
    let mut blocks = flat.chunks_exact(3 * LANES);
    let store = if keep {
        let mut y = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        let [y0, y1, y2] = &mut y;
        for ((b, o0), (o1, o2)) in blocks.by_ref().zip(y0.chunks_exact_mut(LANES)).zip(y1.chunks_exact_mut(LANES).zip(y2.chunks_exact_mut(LANES))) {
            let v = moment_step(&mut acc, load_rows(b), mu, w);
            o0.copy_from_slice(&v[0].0);
            o1.copy_from_slice(&v[1].0);
            o2.copy_from_slice(&v[2].0);
        }
        Some(Whitened { y })
    } else {
        for b in blocks.by_ref() {
            moment_step(&mut acc, load_rows(b), mu, w);
        }
        None
    };
    let mut store = store;
    let rem = blocks.remainder();
    if !rem.is_empty() {
        let mut t = [V::ZERO; 34];
        let v = moment_step(&mut t, pad_rows(rem), mu, w);
        let k = rem.len() / 3;
        add_live(&mut acc, &t, k);
        if let Some(st) = store.as_mut() {
            for a in 0..3 {
                st.y[a][n - k..].copy_from_slice(&v[a].0[..k]);
            }
        }
    }
    let mut mom = [0.0f64; 35];
    mom[0] = n as f64;
    for (m, s) in mom[1..].iter_mut().zip(&acc) {
        *m = s.sum();
    }
    let index = |e: [u8; 3]| MONOMIALS.iter().position(|m| *m == e).unwrap_or(0);
    let mut s = [[0.0f64; 10]; 10];
    for j in 0..10 {
        for k in 0..=j {
            let (ej, fj) = DESIGN[j];
            let (ek, fk) = DESIGN[k];
            let v = fj * fk * mom[index([ej[0] + ek[0], ej[1] + ek[1], ej[2] + ek[2]])];
            s[j][k] = v;
            s[k][j] = v;
        }
    }
    (s, store)
}

/// Lanes `i .. i + LANES` of the stored whitened points (indices past the end repeat `i`).
#[inline(always)]
fn load_y(ys: &Whitened, i: usize) -> [V; 3] {
    let n = ys.y[0].len();
    std::array::from_fn(|a| V(std::array::from_fn(|l| ys.y[a][if i + l < n { i + l } else { i }])))
}

/// Points per block of [`norm_normal`].
const BLOCK: usize = 32;

/// Gauss-Newton pieces of the norm residual `r_i = |M (y_i - c)| - h` over the parameters
/// `(c0, c1, c2, M00, M11, M22, M01, M02, M12)`: `(RSS = sum r_i^2, J^T J` (lower triangle,
/// packed by rows), `J^T r)`, rows as in [`jacobian_rows`]. Per block of points the augmented
/// rows `[J_i, r_i]` are written to a small buffer, then each of the 55 entries of the lower
/// triangle of `sum [J_i, r_i]^T [J_i, r_i]` is one dot product over the block (accumulators
/// stay in registers).
pub(super) fn norm_normal(ys: &Whitened, c: &[f64; 3], m: &[[f64; 3]; 3], h: f64) -> (f64, [f64; 45], [f64; 9]) {
    let n = ys.y[0].len();
    let mut acc = [0.0f64; 55];
    let mut buf = [[V::ZERO; BLOCK / LANES]; 10];
    let mut i = 0;
    while i < n {
        let len = (n - i).min(BLOCK);
        let lanes = len.div_ceil(LANES);
        for j in 0..lanes {
            let row = jacobian_rows(load_y(ys, i + j * LANES), c, m, h);
            let live = (len - j * LANES).min(LANES);
            for a in 0..10 {
                let mut v = row[a];
                for l in live..LANES {
                    v.0[l] = 0.0;
                }
                buf[a][j] = v;
            }
        }
        let mut k = 0;
        for a in 0..9 {
            for b in 0..=a {
                acc[k] += dot(&buf[a][..lanes], &buf[b][..lanes]);
                k += 1;
            }
        }
        for a in 0..10 {
            acc[45 + a] += dot(&buf[a][..lanes], &buf[9][..lanes]);
        }
        i += len;
    }
    (acc[54], std::array::from_fn(|k| acc[k]), std::array::from_fn(|a| acc[45 + a]))
}

/// `sum_j sum_l x_j,l y_j,l`.
#[inline(always)]
fn dot(x: &[V], y: &[V]) -> f64 {
    let mut s = V::ZERO;
    for (a, b) in x.iter().zip(y) {
        s += *a * *b;
    }
    s.sum()
}

/// Jacobian rows of `r = |M (y - c)| - h` at `LANES` points, and `r`: with `u = y - c`,
/// `e = M u / |M u|`, `dr/dc = -(M e)^T` and `dr/dM_ab = e_a u_b + e_b u_a` (`e_a u_a` on the
/// diagonal); entries 0..9 are the row, entry 9 is `r` (field units).
#[inline(always)]
fn jacobian_rows(y: [V; 3], c: &[f64; 3], m: &[[f64; 3]; 3], h: f64) -> [V; 10] {
    let u: [V; 3] = std::array::from_fn(|a| y[a] - V::splat(c[a]));
    let w = mat_vec(m, &u);
    let nw = V((w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt().0.map(|x| x.max(f64::MIN_POSITIVE)));
    let e = [w[0] / nw, w[1] / nw, w[2] / nw];
    let me = mat_vec(m, &e);
    [
        -me[0],
        -me[1],
        -me[2],
        e[0] * u[0],
        e[1] * u[1],
        e[2] * u[2],
        e[0] * u[1] + e[1] * u[0],
        e[0] * u[2] + e[2] * u[0],
        e[1] * u[2] + e[2] * u[1],
        nw - V::splat(h),
    ]
}

/// One step of [`norm_rss`]: `acc += (|M (y - c)| - h)^2`.
#[inline(always)]
fn rss_step(acc: &mut [V; 1], y: [V; 3], c: &[f64; 3], m: &[[f64; 3]; 3], h: f64) {
    let u: [V; 3] = std::array::from_fn(|a| y[a] - V::splat(c[a]));
    let w = mat_vec(m, &u);
    let r = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt() - V::splat(h);
    acc[0] += r * r;
}

/// Sum of squares `sum_i (|M (y_i - c)| - h)^2` alone.
pub(super) fn norm_rss(ys: &Whitened, c: &[f64; 3], m: &[[f64; 3]; 3], h: f64) -> f64 {
    let n = ys.y[0].len();
    let full = n - n % LANES;
    let mut acc = [V::ZERO; 1];
    for i in (0..full).step_by(LANES) {
        rss_step(&mut acc, load_y(ys, i), c, m, h);
    }
    if full < n {
        let mut t = [V::ZERO; 1];
        rss_step(&mut t, load_y(ys, full), c, m, h);
        add_live(&mut acc, &t, n - full);
    }
    acc[0].sum()
}

/// `cos` and `sin` of the interior longitude-sector boundaries 36, 72, 108 and 144 degrees.
const SECTOR_EDGES: [(f64, f64); 4] = [
    (0.809_016_994_374_947_5, 0.587_785_252_292_473_1),
    (0.309_016_994_374_947_45, 0.951_056_516_295_153_5),
    (-0.309_016_994_374_947_45, 0.951_056_516_295_153_5),
    (-0.809_016_994_374_947_5, 0.587_785_252_292_473_1),
];

/// Cell `band * 10 + sector` of the 100 equal-area cells of [`super::mag::sphere_coverage`] for
/// the vector `d` of norm `n > 0`: band `floor(5 (z / n + 1))` (10 bands uniform in z) and
/// sector `floor(10 (lon + pi) / (2 pi))` of the longitude `lon = atan2(d1, d0)`. The sector is
/// counted from sign tests against the boundary directions instead of an `atan2`: for `d1 > 0`
/// (lon in (0, pi)) it is `5 + #{k : d1 cos t_k - d0 sin t_k >= 0}`, for `d1 < 0` the same
/// count on `-d` without the 5; `d1 = 0` keeps the `atan2` form for its signed-zero cases.
#[inline]
pub(super) fn cell(d: &[f64; 3], n: f64) -> usize {
    let z = (d[2] / n).clamp(-1.0, 1.0);
    let band = (((z + 1.0) * 5.0) as usize).min(9);
    let sector = if d[1] != 0.0 {
        let (x, y, base) = if d[1] > 0.0 { (d[0], d[1], 5) } else { (-d[0], -d[1], 0) };
        base + SECTOR_EDGES.iter().filter(|(ct, st)| y * ct - x * st >= 0.0).count()
    } else {
        let lon = d[1].atan2(d[0]);
        (((lon + std::f64::consts::PI) / (2.0 * std::f64::consts::PI) * 10.0) as usize).min(9)
    };
    band * 10 + sector
}

/// Sums of the acceptance pass over the corrected raw points `v = M (x - b)`.
pub(super) struct CorrectedSums {
    /// Bit `k` set when cell `k` holds a corrected direction.
    pub cells: u128,
    /// `sum (|v| - h)` and `sum (|v| - h)^2`.
    pub d1: f64,
    pub d2: f64,
}

impl CorrectedSums {
    /// Visited fraction of the 100 cells.
    pub fn coverage(&self) -> f64 {
        self.cells.count_ones() as f64 / 100.0
    }
}

/// One step of [`corrected_sums`]: `acc += [|v| - h, (|v| - h)^2]` for `v = M (x - b)`;
/// returns `v` and `|v|`.
#[inline(always)]
fn corrected_step(acc: &mut [V; 2], p: [V; 3], b: &[f64; 3], m: &[[f64; 3]; 3], h: f64) -> ([V; 3], V) {
    let u: [V; 3] = std::array::from_fn(|a| p[a] - V::splat(b[a]));
    let v = mat_vec(m, &u);
    let nv = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    // |v| - h (field units)
    let r = nv - V::splat(h);
    acc[0] += r;
    acc[1] += r * r;
    (v, nv)
}

/// Sets the cells of the first `live` lanes.
#[inline(always)]
fn mark_cells(cells: &mut u128, v: &[V; 3], nv: V, live: usize) {
    for l in 0..live {
        let n = nv.0[l];
        if n > 0.0 && n.is_finite() {
            *cells |= 1u128 << cell(&[v[0].0[l], v[1].0[l], v[2].0[l]], n);
        }
    }
}

/// Pass 3: coverage cells and norm residual sums of `v_i = M (x_i - b)` (shifted by `h`). Once
/// all 100 cells are visited the cell search stops (the count cannot change any more).
pub(super) fn corrected_sums(flat: &[f64], b: &[f64; 3], m: &[[f64; 3]; 3], h: f64) -> CorrectedSums {
    const ALL: u128 = (1u128 << 100) - 1;
    let mut cells = 0u128;
    let mut acc = [V::ZERO; 2];
    let mut blocks = flat.chunks_exact(3 * LANES);
    for blk in blocks.by_ref() {
        let (v, nv) = corrected_step(&mut acc, load_rows(blk), b, m, h);
        if cells != ALL {
            mark_cells(&mut cells, &v, nv, LANES);
        }
    }
    let rem = blocks.remainder();
    if !rem.is_empty() {
        let mut t = [V::ZERO; 2];
        let (v, nv) = corrected_step(&mut t, pad_rows(rem), b, m, h);
        add_live(&mut acc, &t, rem.len() / 3);
        mark_cells(&mut cells, &v, nv, rem.len() / 3);
    }
    CorrectedSums { cells, d1: acc[0].sum(), d2: acc[1].sum() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sector_tests_match_atan2() {
        // Away from the boundaries (where only rounding can differ) both forms agree.
        let mut k = 0;
        for i in 0..2000 {
            let t = -std::f64::consts::PI + (i as f64 + 0.37) * 2.0 * std::f64::consts::PI / 2000.0;
            for zz in [-0.95, -0.3, 0.0, 0.41, 0.99] {
                let r = (1.0f64 - zz * zz).sqrt();
                let d = [r * t.cos(), r * t.sin(), zz];
                let lon = d[1].atan2(d[0]);
                let sector = (((lon + std::f64::consts::PI) / (2.0 * std::f64::consts::PI) * 10.0) as usize).min(9);
                let band = ((((d[2] / 1.0f64).clamp(-1.0, 1.0) + 1.0) * 5.0) as usize).min(9);
                assert_eq!(cell(&d, 1.0), band * 10 + sector, "{d:?}");
                k += 1;
            }
        }
        assert_eq!(k, 10_000);
        // Signed zeros of the longitude.
        for d in [[1.0f64, 0.0, 0.0], [-1.0, 0.0, 0.0], [-1.0, -0.0, 0.0], [1.0, -0.0, 0.0]] {
            let lon = d[1].atan2(d[0]);
            let sector = (((lon + std::f64::consts::PI) / (2.0 * std::f64::consts::PI) * 10.0) as usize).min(9);
            assert_eq!(cell(&d, 1.0) % 10, sector);
        }
    }

    #[test]
    fn moments_match_direct_scatter() {
        let pts: Vec<f64> = (0..37).flat_map(|i| {
            let t = i as f64;
            [3.0 + (0.7 * t).sin(), -1.0 + (1.3 * t).cos(), 0.5 * (0.4 * t).sin() + 0.1 * t]
        }).collect();
        let mu = [0.2, -0.1, 0.3];
        let w = [[1.1, 0.2, 0.0], [0.2, 0.9, -0.1], [0.0, -0.1, 1.4]];
        let (s, st) = whitened_moments(&pts, &mu, &w, true);
        let st = st.unwrap();
        let mut direct = [[0.0f64; 10]; 10];
        for (i, p) in pts.chunks_exact(3).enumerate() {
            let d0 = [p[0] - mu[0], p[1] - mu[1], p[2] - mu[2]];
            let y: Vec<f64> = (0..3).map(|a| w[a][0] * d0[0] + w[a][1] * d0[1] + w[a][2] * d0[2]).collect();
            for a in 0..3 {
                assert!((st.y[a][i] - y[a]).abs() < 1e-15);
            }
            let d = [y[0] * y[0], y[1] * y[1], y[2] * y[2], 2.0 * y[1] * y[2], 2.0 * y[0] * y[2], 2.0 * y[0] * y[1], 2.0 * y[0], 2.0 * y[1], 2.0 * y[2], 1.0];
            for j in 0..10 {
                for k in 0..10 {
                    direct[j][k] += d[j] * d[k];
                }
            }
        }
        for j in 0..10 {
            for k in 0..10 {
                assert!((s[j][k] - direct[j][k]).abs() <= 1e-12 * direct[j][k].abs().max(1.0), "{j} {k}");
            }
        }
    }
}
