//! One-pass sums behind the magnetometer fit of [`super::mag`].
//!
//! Every pass reads the row-major points once and keeps only fixed-size accumulators: no
//! per-point temporary vectors. The points are taken in blocks of [`MB`]: a block is first
//! spread into per-quantity arrays (deinterleaved coordinates, their products, Jacobian rows),
//! zero past the last live point, and every sum then runs over those fixed-length arrays into
//! independent partial sums per quantity that live across blocks ([`Lanes`], and the register
//! tiles of [`tile`] for products), so the compiler maps them to SIMD instructions and no chain
//! of dependent additions forms. The lanes are added together once at the end. The sums are the quantities of the straightforward loops
//! of the fit accumulated in a different order (differences are rounding).

/// Points per block.
const MB: usize = 64;
/// Independent partial sums per quantity.
const ACC: usize = 8;

/// Lanes of the register tiles ([`tile`]): one vector register's worth of f64 (two with SSE2,
/// four with AVX), so a 3x3 tile with its six operands fits the 16 vector registers.
const TL: usize = if cfg!(target_feature = "avx") { 4 } else { 2 };

/// `acc[p][q] += x_p * y_q` lane-wise over a block for a `P x Q` tile of products: the `P Q`
/// partial sums stay in registers while each step loads `P + Q` vectors (a small
/// matrix-product kernel), instead of two loads per product.
#[inline(always)]
fn tile<const P: usize, const Q: usize>(acc: &mut [[[f64; TL]; Q]; P], x: [&Blk; P], y: [&Blk; Q]) {
    let mut s = *acc;
    for i in (0..MB).step_by(TL) {
        for p in 0..P {
            for q in 0..Q {
                for l in 0..TL {
                    s[p][q][l] = fmadd(x[p][i + l], y[q][i + l], s[p][q][l]);
                }
            }
        }
    }
    *acc = s;
}

/// One block of a per-point quantity.
type Blk = [f64; MB];
const ZB: Blk = [0.0; MB];

/// Partial sums of one quantity.
type Lanes = [f64; ACC];

/// `acc += x` lane-wise over a block.
#[inline(always)]
fn add_sum(acc: &mut Lanes, x: &Blk) {
    for c in x.chunks_exact(ACC) {
        for l in 0..ACC {
            acc[l] += c[l];
        }
    }
}

/// `a b + c`: one fused multiply-add where the build targets the instruction (x86-64-v3), else
/// a product and a sum (a fused `mul_add` without the instruction is a slow library call). The
/// fused form rounds once, so results differ between the two kinds of build by rounding only.
#[inline(always)]
fn fmadd(a: f64, b: f64, c: f64) -> f64 {
    if cfg!(target_feature = "fma") {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// `acc += x * y` lane-wise over a block.
#[inline(always)]
fn add_dot(acc: &mut Lanes, x: &Blk, y: &Blk) {
    for (a, b) in x.chunks_exact(ACC).zip(y.chunks_exact(ACC)) {
        for l in 0..ACC {
            acc[l] = fmadd(a[l], b[l], acc[l]);
        }
    }
}

/// The totals of `K` lane accumulators.
#[inline(always)]
fn totals<const K: usize>(acc: &[Lanes; K]) -> [f64; K] {
    std::array::from_fn(|k| acc[k].iter().sum())
}

/// Spreads the row-major points of `blk` (at most `MB` rows) minus `shift` into `out` by axis,
/// zero past the last row; returns the number of rows.
#[inline(always)]
fn load_block(blk: &[f64], shift: &[f64; 3], out: &mut [Blk; 3]) -> usize {
    let len = blk.len() / 3;
    for (i, p) in blk.chunks_exact(3).enumerate() {
        for a in 0..3 {
            out[a][i] = p[a] - shift[a];
        }
    }
    if len < MB {
        for o in out.iter_mut() {
            o[len..].fill(0.0);
        }
    }
    len
}

/// `out = M u - t` point by point for a row-major 3x3 `m`.
#[inline(always)]
fn affine_blk(m: &[[f64; 3]; 3], t: &[f64; 3], u: &[Blk; 3], out: &mut [Blk; 3]) {
    for a in 0..3 {
        for i in 0..MB {
            out[a][i] = fmadd(m[a][0], u[0][i], fmadd(m[a][1], u[1][i], fmadd(m[a][2], u[2][i], -t[a])));
        }
    }
}

/// Exponents `(a, b, c)` of the 35 monomials `y0^a y1^b y2^c` of degree <= 4: the order of
/// [`RawMoments::mom`].
const MONOMIALS: [[u8; 3]; 35] = [
    [0, 0, 0],
    // degree 1
    [1, 0, 0],
    [0, 1, 0],
    [0, 0, 1],
    // degree 2
    [2, 0, 0],
    [0, 2, 0],
    [0, 0, 2],
    [1, 1, 0],
    [1, 0, 1],
    [0, 1, 1],
    // degree 3
    [3, 0, 0],
    [2, 1, 0],
    [2, 0, 1],
    [1, 2, 0],
    [0, 3, 0],
    [0, 2, 1],
    [1, 0, 2],
    [0, 1, 2],
    [0, 0, 3],
    [1, 1, 1],
    // degree 4
    [4, 0, 0],
    [0, 4, 0],
    [0, 0, 4],
    [3, 1, 0],
    [3, 0, 1],
    [1, 3, 0],
    [0, 3, 1],
    [1, 0, 3],
    [0, 1, 3],
    [2, 2, 0],
    [2, 0, 2],
    [0, 2, 2],
    [2, 1, 1],
    [1, 2, 1],
    [1, 1, 2],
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

/// Sums of the single pass over the raw points, taken about a centre estimate `s` (the mean of
/// an even subsample), so the moments are those of a cloud centred near zero and translating
/// them to the exact mean cancels nothing significant.
pub(super) struct RawMoments {
    pub n: usize,
    /// `s` (units of the points).
    pub shift: [f64; 3],
    /// `m(e) = sum_i (x_i - s)^e` for the exponents of [`MONOMIALS`] (`m(0, 0, 0) = n`).
    pub mom: [f64; 35],
    /// `k0 = |s|`.
    pub norm_shift: f64,
    /// `sum (|x| - k0)` and `sum (|x| - k0)^2`.
    pub ns1: f64,
    pub ns2: f64,
    /// False when some sum is NaN or infinite (a non-finite coordinate, or an overflow).
    pub finite: bool,
}

/// Points of the subsample behind the centre estimate of [`raw_moments`].
const CENTRE_SAMPLE: usize = 256;

/// The one pass over the raw row-major points `flat` (length `3 n`, `n >= 1`): the 34
/// non-constant monomial sums of `d = x - s` up to degree 4 (per block: 3 sums of `d`, 6 sums
/// of its pairwise products `q`, 10 dot products `q . d`, 15 dot products `q . q`; zero padding
/// adds nothing), the raw norm statistics and the finiteness check.
// Kept out of line: inlined into the fit, its register allocation was measurably worse.
#[inline(never)]
pub(super) fn raw_moments(flat: &[f64]) -> RawMoments {
    let n = flat.len() / 3;
    let step = (n / CENTRE_SAMPLE).max(1);
    let mut s = [0.0f64; 3];
    let mut ns = 0.0;
    for p in flat.chunks_exact(3).step_by(step) {
        for a in 0..3 {
            s[a] += p[a];
        }
        ns += 1.0;
    }
    let s = s.map(|v| v / ns);
    let k0 = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
    // Sums of d (3), q (6) and |x| - k0; |x| - k0 squared; products by register tiles (below).
    let mut sums = [[0.0f64; ACC]; 10];
    let mut rr = [[[0.0f64; TL]; 1]; 1];
    let mut t_qd = [[[0.0f64; TL]; 3]; 3];
    let mut t_mix = [[[0.0f64; TL]; 3]; 3];
    let mut t_sq = [[[0.0f64; TL]; 3]; 3];
    let mut t_xyz = [[[0.0f64; TL]; 1]; 1];
    let mut d = [ZB; 3];
    // d0^2, d1^2, d2^2, d0 d1, d0 d2, d1 d2
    let mut q = [ZB; 6];
    let mut r = ZB;
    for blk in flat.chunks(3 * MB) {
        let len = load_block(blk, &s, &mut d);
        for i in 0..MB {
            let (d0, d1, d2) = (d[0][i], d[1][i], d[2][i]);
            q[0][i] = d0 * d0;
            q[1][i] = d1 * d1;
            q[2][i] = d2 * d2;
            q[3][i] = d0 * d1;
            q[4][i] = d0 * d2;
            q[5][i] = d1 * d2;
            let (p0, p1, p2) = (d0 + s[0], d1 + s[1], d2 + s[2]);
            // |x| - k0 (units of the points)
            r[i] = (p0 * p0 + p1 * p1 + p2 * p2).sqrt() - k0;
        }
        if len < MB {
            r[len..].fill(0.0);
        }
        for (k, x) in d.iter().chain(&q).chain([&r]).enumerate() {
            add_sum(&mut sums[k], x);
        }
        tile(&mut rr, [&r], [&r]);
        // Degree 3: the squares times d (9 monomials) and d0 d1 d2. Degree 4: the mixed
        // products times the squares (9) and the squares among themselves (6 of the 9).
        tile(&mut t_qd, rows3(&q, 0), rows3(&d, 0));
        tile(&mut t_xyz, [&q[3]], [&d[2]]);
        tile(&mut t_mix, rows3(&q, 3), rows3(&q, 0));
        tile(&mut t_sq, rows3(&q, 0), rows3(&q, 0));
    }
    let lanes = |l: &[f64; TL]| l.iter().sum::<f64>();
    let sums = totals(&sums);
    let mut mom = [0.0f64; 35];
    let mut filled = 0u64;
    let mut put = |e: [u8; 3], v: f64| {
        let k = monomial_index(e);
        mom[k] = v;
        filled |= 1 << k;
    };
    put([0, 0, 0], n as f64);
    for k in 0..9 {
        put(Q_EXP[k], sums[k]);
    }
    for a in 0..3 {
        for b in 0..3 {
            let add = |x: [u8; 3], y: [u8; 3]| [x[0] + y[0], x[1] + y[1], x[2] + y[2]];
            put(add(Q_EXP[3 + a], Q_EXP[b]), lanes(&t_qd[a][b]));
            put(add(Q_EXP[6 + a], Q_EXP[3 + b]), lanes(&t_mix[a][b]));
            if b >= a {
                put(add(Q_EXP[3 + a], Q_EXP[3 + b]), lanes(&t_sq[a][b]));
            }
        }
    }
    put([1, 1, 1], lanes(&t_xyz[0][0]));
    // Every one of the 35 monomials is assigned exactly by the tiles above.
    debug_assert_eq!(filled, (1u64 << 35) - 1);
    let ns2 = lanes(&rr[0][0]);
    // A NaN or infinite coordinate reaches every sum of its block; finite data can only make
    // them non-finite by overflowing |d|^4 (the caller tells the two apart).
    let finite = mom.iter().all(|v| v.is_finite()) && sums[9].is_finite() && ns2.is_finite();
    RawMoments { n, shift: s, mom, norm_shift: k0, ns1: sums[9], ns2, finite }
}

/// Exponents of the per-point quantities of [`raw_moments`]: `d0, d1, d2`, then the products
/// `q = d0^2, d1^2, d2^2, d0 d1, d0 d2, d1 d2`.
const Q_EXP: [[u8; 3]; 9] = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 0, 0], [0, 2, 0], [0, 0, 2], [1, 1, 0], [1, 0, 1], [0, 1, 1]];

impl RawMoments {
    /// Mean `mu = s + m(e_a) / n` (units of the points).
    pub fn mean(&self) -> [f64; 3] {
        let n = self.n as f64;
        std::array::from_fn(|a| self.shift[a] + self.mom[1 + a] / n)
    }

    /// Population covariance `C_ab = m(e_a + e_b) / n - (m(e_a) / n)(m(e_b) / n)` (units
    /// squared), row-major.
    pub fn covariance(&self) -> [[f64; 3]; 3] {
        let n = self.n as f64;
        let d = [self.mom[1] / n, self.mom[2] / n, self.mom[3] / n];
        let c = |k: usize, a: usize, b: usize| self.mom[k] / n - d[a] * d[b];
        let (c00, c11, c22, c01, c02, c12) = (c(4, 0, 0), c(5, 1, 1), c(6, 2, 2), c(7, 0, 1), c(8, 0, 2), c(9, 1, 2));
        [[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]
    }

    /// Mean and population standard deviation of the raw norms `|x|`.
    pub fn norm_mean_std(&self) -> (f64, f64) {
        let n = self.n as f64;
        let d = self.ns1 / n;
        (self.norm_shift + d, (self.ns2 / n - d * d).max(0.0).sqrt())
    }

    /// The 10x10 scatter `S = sum_i d(y_i) d(y_i)^T` of the design vector of the whitened points
    /// `y = W (x - mu)` (dimensionless), without another pass: `S_jk = f_j f_k m_y(e_j + e_k)`
    /// with the exponents `e` and factors `f` of the design terms and the monomial sums `m_y` of
    /// `y`. Those follow from the sums of `d = x - s` through the affine map in homogeneous
    /// coordinates, `[1, y] = A [1, d]` with `A = [[1, 0], [-W (mu - s), W]]`: the fourth-order
    /// moment tensor `T_ijkl = sum_i t_i t_j t_k t_l` of `t = [1, d]` holds every monomial sum
    /// of degree <= 4 and maps as `T' = T x1 A x2 A x3 A x4 A`.
    pub fn whitened_scatter(&self, mu: &[f64; 3], w: &[[f64; 3]; 3]) -> [[f64; 10]; 10] {
        let delta = [mu[0] - self.shift[0], mu[1] - self.shift[1], mu[2] - self.shift[2]];
        let mut a = [[0.0f64; 4]; 4];
        a[0][0] = 1.0;
        for p in 0..3 {
            a[1 + p][0] = -(w[p][0] * delta[0] + w[p][1] * delta[1] + w[p][2] * delta[2]);
            a[1 + p][1..].copy_from_slice(&w[p]);
        }
        let my = transform_moments(&self.mom, &a);
        scatter_from_moments(&my)
    }
}

/// Position in [`MONOMIALS`] of the exponents `e` (35 for none: degree above 4).
const fn monomial_position(e: [u8; 3]) -> usize {
    let mut k = 0;
    while k < 35 {
        let m = MONOMIALS[k];
        if m[0] == e[0] && m[1] == e[1] && m[2] == e[2] {
            return k;
        }
        k += 1;
    }
    35
}

fn monomial_index(e: [u8; 3]) -> usize {
    monomial_position(e).min(34)
}

/// For each entry `idx` of a fourth-order tensor over `t = [1, d0, d1, d2]` (four base-4
/// digits, digit 0 the homogeneous coordinate), the position of its monomial in [`MONOMIALS`].
const TENSOR_MONOMIAL: [u8; 256] = {
    let mut out = [0u8; 256];
    let mut idx = 0;
    while idx < 256 {
        let mut e = [0u8; 3];
        let mut k = 0;
        while k < 4 {
            let digit = (idx >> (2 * k)) & 3;
            if digit > 0 {
                e[digit - 1] += 1;
            }
            k += 1;
        }
        out[idx] = monomial_position(e) as u8;
        idx += 1;
    }
    out
};

/// For each monomial of [`MONOMIALS`], one tensor entry that holds it: digits 1 (a times),
/// 2 (b times), 3 (c times), then 0.
const MONOMIAL_TENSOR: [usize; 35] = {
    let mut out = [0usize; 35];
    let mut k = 0;
    while k < 35 {
        let e = MONOMIALS[k];
        let mut idx = 0;
        let mut pos = 0;
        let mut axis = 0;
        while axis < 3 {
            let mut j = 0;
            while j < e[axis] {
                idx |= (axis + 1) << (2 * pos);
                pos += 1;
                j += 1;
            }
            axis += 1;
        }
        out[k] = idx;
        k += 1;
    }
    out
};

/// Monomial sums of `A t` from those of `t` (see [`RawMoments::whitened_scatter`]).
fn transform_moments(mom: &[f64; 35], a: &[[f64; 4]; 4]) -> [f64; 35] {
    let mut t: [f64; 256] = std::array::from_fn(|idx| mom[TENSOR_MONOMIAL[idx] as usize]);
    for axis in 0..4 {
        let stride = 1usize << (2 * axis);
        let out: [f64; 256] = std::array::from_fn(|idx| {
            let p = (idx / stride) % 4;
            let base = idx - p * stride;
            a[p][0] * t[base] + a[p][1] * t[base + stride] + a[p][2] * t[base + 2 * stride] + a[p][3] * t[base + 3 * stride]
        });
        t = out;
    }
    MONOMIAL_TENSOR.map(|idx| t[idx])
}

/// `S_jk = f_j f_k m(e_j + e_k)` over the design terms.
fn scatter_from_moments(mom: &[f64; 35]) -> [[f64; 10]; 10] {
    let mut s = [[0.0f64; 10]; 10];
    for j in 0..10 {
        for k in 0..=j {
            let (ej, fj) = DESIGN[j];
            let (ek, fk) = DESIGN[k];
            let v = fj * fk * mom[monomial_index([ej[0] + ek[0], ej[1] + ek[1], ej[2] + ek[2]])];
            s[j][k] = v;
            s[k][j] = v;
        }
    }
    s
}

/// Three consecutive rows of a block set.
#[inline(always)]
fn rows3(row: &[Blk], r0: usize) -> [&Blk; 3] {
    [&row[r0], &row[r0 + 1], &row[r0 + 2]]
}

/// The raw points seen through the whitening of the fit: `y = W (x - mu)` computed block by
/// block from the row-major points (for the refinement passes, which then need no stored copy).
pub(super) struct Whitening<'a> {
    pub flat: &'a [f64],
    pub mu: [f64; 3],
    pub w: [[f64; 3]; 3],
}

impl Whitening<'_> {
    /// Block `bi` minus the centre `c`: `u = W (x - mu) - c`, zero past the end; returns its
    /// length.
    #[inline(always)]
    fn load(&self, bi: usize, c: &[f64; 3], d: &mut [Blk; 3], u: &mut [Blk; 3]) -> usize {
        let blk = &self.flat[3 * MB * bi..(3 * MB * (bi + 1)).min(self.flat.len())];
        let len = load_block(blk, &self.mu, d);
        affine_blk(&self.w, c, d, u);
        if len < MB {
            for o in u.iter_mut() {
                o[len..].fill(0.0);
            }
        }
        len
    }

    fn blocks(&self) -> usize {
        (self.flat.len() / 3).div_ceil(MB)
    }
}

/// Gauss-Newton pieces of the norm residual `r_i = |M (y_i - c)| - h` over the parameters
/// `(c0, c1, c2, M00, M11, M22, M01, M02, M12)`: `(RSS = sum r_i^2, J^T J` (lower triangle,
/// packed by rows), `J^T r)`. With `u = y - c` and `e = M u / |M u|`: `dr/dc = -(M e)^T`,
/// `dr/dM_ab = e_a u_b + e_b u_a` (`e_a u_a` on the diagonal). Per block the augmented rows
/// `[J_i, r_i]` are spread into ten arrays (zero for padding) and each of the 55 entries of the
/// lower triangle of `sum [J_i, r_i]^T [J_i, r_i]` gathers their lane-wise products ([`tile`]).
pub(super) fn norm_normal(ys: &Whitening<'_>, c: &[f64; 3], m: &[[f64; 3]; 3], h: f64) -> (f64, [f64; 45], [f64; 9]) {
    // Tiles (ga, gb), gb <= ga, of rows 3 ga.. by 3 gb..; row 9 against each group; row 9 alone.
    let mut acc3 = [[[[[0.0f64; TL]; 3]; 3]; 3]; 3];
    let mut acc_r = [[[[0.0f64; TL]; 3]; 1]; 3];
    let mut acc_rr = [[[0.0f64; TL]; 1]; 1];
    let mut d = [ZB; 3];
    let mut u = [ZB; 3];
    let mut wv = [ZB; 3];
    let mut row = [ZB; 10];
    for bi in 0..ys.blocks() {
        let len = ys.load(bi, c, &mut d, &mut u);
        affine_blk(m, &[0.0; 3], &u, &mut wv);
        for i in 0..MB {
            let (w0, w1, w2) = (wv[0][i], wv[1][i], wv[2][i]);
            let nw = (w0 * w0 + w1 * w1 + w2 * w2).sqrt().max(f64::MIN_POSITIVE);
            let (e0, e1, e2) = (w0 / nw, w1 / nw, w2 / nw);
            let (u0, u1, u2) = (u[0][i], u[1][i], u[2][i]);
            row[0][i] = -(m[0][0] * e0 + m[0][1] * e1 + m[0][2] * e2);
            row[1][i] = -(m[1][0] * e0 + m[1][1] * e1 + m[1][2] * e2);
            row[2][i] = -(m[2][0] * e0 + m[2][1] * e1 + m[2][2] * e2);
            row[3][i] = e0 * u0;
            row[4][i] = e1 * u1;
            row[5][i] = e2 * u2;
            row[6][i] = e0 * u1 + e1 * u0;
            row[7][i] = e0 * u2 + e2 * u0;
            row[8][i] = e1 * u2 + e2 * u1;
            // r (field units)
            row[9][i] = nw - h;
        }
        if len < MB {
            for r in row.iter_mut() {
                r[len..].fill(0.0);
            }
        }
        // Register tiles of the product: rows 0..9 in three groups of three, row 9 alone.
        for ga in 0..3 {
            for gb in 0..=ga {
                tile(&mut acc3[ga][gb], rows3(&row, 3 * ga), rows3(&row, 3 * gb));
            }
            tile(&mut acc_r[ga], [&row[9]], rows3(&row, 3 * ga));
        }
        tile(&mut acc_rr, [&row[9]], [&row[9]]);
    }
    let entry = |a: usize, b: usize| -> f64 {
        let lanes = if a == 9 && b == 9 {
            acc_rr[0][0]
        } else if a == 9 {
            acc_r[b / 3][0][b % 3]
        } else {
            acc3[a / 3][b / 3][a % 3][b % 3]
        };
        lanes.iter().sum()
    };
    // Packed lower triangle of the 10x10 augmented matrix, row a from a (a + 1) / 2.
    let mut t = [0.0f64; 55];
    let mut k = 0;
    for a in 0..10 {
        for b in 0..=a {
            t[k] = entry(a, b);
            k += 1;
        }
    }
    (t[54], std::array::from_fn(|k| t[k]), std::array::from_fn(|b| t[45 + b]))
}

/// Sum of squares `sum_i (|M (y_i - c)| - h)^2` alone.
pub(super) fn norm_rss(ys: &Whitening<'_>, c: &[f64; 3], m: &[[f64; 3]; 3], h: f64) -> f64 {
    let mut acc = [[0.0f64; ACC]; 1];
    let mut d = [ZB; 3];
    let mut u = [ZB; 3];
    let mut wv = [ZB; 3];
    let mut r = ZB;
    for bi in 0..ys.blocks() {
        let len = ys.load(bi, c, &mut d, &mut u);
        affine_blk(m, &[0.0; 3], &u, &mut wv);
        for i in 0..MB {
            r[i] = (wv[0][i] * wv[0][i] + wv[1][i] * wv[1][i] + wv[2][i] * wv[2][i]).sqrt() - h;
        }
        if len < MB {
            r[len..].fill(0.0);
        }
        add_dot(&mut acc[0], &r, &r);
    }
    totals(&acc)[0]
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

/// Last pass: coverage cells and norm residual sums of `v_i = M (x_i - b)` (shifted by `h`).
/// The norms come from the quadratic form `|v|^2 = u^T (M^T M) u`, `u = x - b` (six products
/// instead of the matrix-vector product); `v` itself is formed only while the cells are still
/// filling: once all 100 are visited the count cannot change any more.
pub(super) fn corrected_sums(flat: &[f64], b: &[f64; 3], m: &[[f64; 3]; 3], h: f64) -> CorrectedSums {
    const ALL: u128 = (1u128 << 100) - 1;
    // Q = M^T M as the coefficients of u0^2, u1^2, u2^2, u0 u1, u0 u2, u1 u2.
    let qm = |i: usize, j: usize| m[0][i] * m[0][j] + m[1][i] * m[1][j] + m[2][i] * m[2][j];
    let qf = [qm(0, 0), qm(1, 1), qm(2, 2), 2.0 * qm(0, 1), 2.0 * qm(0, 2), 2.0 * qm(1, 2)];
    let mut cells = 0u128;
    let mut acc = [[0.0f64; ACC]; 2];
    let mut u = [ZB; 3];
    let mut v = [ZB; 3];
    let mut r = ZB;
    for blk in flat.chunks(3 * MB) {
        let len = load_block(blk, b, &mut u);
        if cells != ALL {
            affine_blk(m, &[0.0; 3], &u, &mut v);
            for i in 0..len {
                let nn = (v[0][i] * v[0][i] + v[1][i] * v[1][i] + v[2][i] * v[2][i]).sqrt();
                if nn > 0.0 && nn.is_finite() {
                    cells |= 1u128 << cell(&[v[0][i], v[1][i], v[2][i]], nn);
                }
            }
        }
        for i in 0..MB {
            let (u0, u1, u2) = (u[0][i], u[1][i], u[2][i]);
            // u0 (Q00 u0 + 2 Q01 u1 + 2 Q02 u2) + u1 (Q11 u1 + 2 Q12 u2) + Q22 u2^2
            let s2 = fmadd(u0, fmadd(qf[0], u0, fmadd(qf[3], u1, qf[4] * u2)), fmadd(u1, fmadd(qf[1], u1, qf[5] * u2), qf[2] * u2 * u2));
            // |v| - h (field units); rounding cannot make the form of an SPD Q negative by more
            // than an ulp, the clamp keeps the root defined.
            r[i] = s2.max(0.0).sqrt() - h;
        }
        if len < MB {
            r[len..].fill(0.0);
        }
        add_sum(&mut acc[0], &r);
        add_dot(&mut acc[1], &r, &r);
    }
    let [d1, d2] = totals(&acc);
    CorrectedSums { cells, d1, d2 }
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

    /// The scatter of `d(W (x - mu))` and the Gauss-Newton sums, straight from their definitions.
    fn direct(pts: &[f64], mu: &[f64; 3], w: &[[f64; 3]; 3]) -> ([[f64; 10]; 10], Vec<[f64; 3]>) {
        let mut s = [[0.0f64; 10]; 10];
        let mut ys = Vec::new();
        for p in pts.chunks_exact(3) {
            let d0 = [p[0] - mu[0], p[1] - mu[1], p[2] - mu[2]];
            let y: [f64; 3] = std::array::from_fn(|a| w[a][0] * d0[0] + w[a][1] * d0[1] + w[a][2] * d0[2]);
            let d = [
                y[0] * y[0],
                y[1] * y[1],
                y[2] * y[2],
                2.0 * y[1] * y[2],
                2.0 * y[0] * y[2],
                2.0 * y[0] * y[1],
                2.0 * y[0],
                2.0 * y[1],
                2.0 * y[2],
                1.0,
            ];
            for j in 0..10 {
                for k in 0..10 {
                    s[j][k] += d[j] * d[k];
                }
            }
            ys.push(y);
        }
        (s, ys)
    }

    fn assert_scatter_close(s: &[[f64; 10]; 10], direct: &[[f64; 10]; 10], rel: f64) {
        // Relative to the diagonal scale of the row and column (the entries' natural size).
        for j in 0..10 {
            for k in 0..10 {
                let scale = (direct[j][j] * direct[k][k]).sqrt().max(1.0);
                assert!((s[j][k] - direct[j][k]).abs() <= rel * scale, "{j} {k}: {} vs {}", s[j][k], direct[j][k]);
            }
        }
    }

    #[test]
    fn moments_match_direct_scatter() {
        // 37 points: the last block is partial, the centre subsample takes every point.
        let pts: Vec<f64> = (0..37)
            .flat_map(|i| {
                let t = i as f64;
                [3.0 + (0.7 * t).sin(), -1.0 + (1.3 * t).cos(), 0.5 * (0.4 * t).sin() + 0.1 * t]
            })
            .collect();
        let mu = [0.2, -0.1, 0.3];
        let w = [[1.1, 0.2, 0.0], [0.2, 0.9, -0.1], [0.0, -0.1, 1.4]];
        let raw = raw_moments(&pts);
        let (direct_s, _) = direct(&pts, &mu, &w);
        assert_scatter_close(&raw.whitened_scatter(&mu, &w), &direct_s, 1e-13);
        // Mean, covariance and norm statistics against two-pass formulas.
        let n = 37.0;
        let mean: [f64; 3] = std::array::from_fn(|a| pts.chunks_exact(3).map(|p| p[a]).sum::<f64>() / n);
        for a in 0..3 {
            assert!((raw.mean()[a] - mean[a]).abs() < 1e-14);
            for b in 0..3 {
                let c = pts.chunks_exact(3).map(|p| (p[a] - mean[a]) * (p[b] - mean[b])).sum::<f64>() / n;
                assert!((raw.covariance()[a][b] - c).abs() < 1e-13, "{a} {b}");
            }
        }
        let norms: Vec<f64> = pts.chunks_exact(3).map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).collect();
        let nm = norms.iter().sum::<f64>() / n;
        let ns = (norms.iter().map(|v| (v - nm) * (v - nm)).sum::<f64>() / n).sqrt();
        let (m, sd) = raw.norm_mean_std();
        assert!((m - nm).abs() < 1e-13 && (sd - ns).abs() < 1e-12, "{m} {nm} {sd} {ns}");
        assert!(raw.finite);
        let mut bad = pts.clone();
        bad[50] = f64::NAN;
        assert!(!raw_moments(&bad).finite);
        bad[50] = f64::NEG_INFINITY;
        assert!(!raw_moments(&bad).finite);
    }

    #[test]
    fn far_offset_cloud_keeps_its_digits() {
        // A magnetometer-like cloud: offset 6200 counts, radii ~1000, 10 001 points ordered along
        // a rotation (so no single block is representative); whitened with its own statistics.
        let n = 10_001;
        let pts: Vec<f64> = (0..n)
            .flat_map(|i| {
                let t = i as f64 / n as f64;
                let (th, ph) = (std::f64::consts::PI * t, 40.0 * std::f64::consts::PI * t);
                [6200.0 + 1090.0 * th.sin() * ph.cos(), 240.0 + 720.0 * th.sin() * ph.sin(), 3500.0 + 1600.0 * th.cos()]
            })
            .collect();
        let raw = raw_moments(&pts);
        let mu = raw.mean();
        let w = [[1.0 / 1090.0, 0.0, 0.0], [0.0, 1.0 / 720.0, 0.0], [0.0, 0.0, 1.0 / 1600.0]];
        let (direct_s, ys) = direct(&pts, &mu, &w);
        assert_scatter_close(&raw.whitened_scatter(&mu, &w), &direct_s, 1e-12);
        // The refinement view of the same points.
        let view = Whitening { flat: &pts, mu, w };
        let (mut d, mut u) = ([ZB; 3], [ZB; 3]);
        let c = [0.1, -0.2, 0.05];
        for bi in [0, 77, view.blocks() - 1] {
            let len = view.load(bi, &c, &mut d, &mut u);
            for i in 0..MB {
                for a in 0..3 {
                    let want = if i < len { ys[bi * MB + i][a] - c[a] } else { 0.0 };
                    assert!((u[a][i] - want).abs() < 1e-14, "{bi} {i} {a}");
                }
            }
        }
    }

    #[test]
    fn normal_sums_match_direct_jacobian() {
        // 150 points (a partial last block); J from the closed form checked against central
        // differences of r, then J^T J, J^T r and RSS summed directly.
        let pts: Vec<f64> = (0..150)
            .flat_map(|i| {
                let t = i as f64;
                [10.0 + 2.0 * (0.3 * t).sin(), -5.0 + 1.5 * (0.71 * t).cos(), 3.0 + (0.13 * t).sin() * 2.5]
            })
            .collect();
        let view = Whitening { flat: &pts, mu: [10.0, -5.0, 3.0], w: [[0.5, 0.02, 0.0], [0.02, 0.66, 0.01], [0.0, 0.01, 0.4]] };
        let c = [0.05, -0.1, 0.02];
        let m = [[1.1, 0.05, -0.02], [0.05, 0.9, 0.03], [-0.02, 0.03, 1.2]];
        let h = 1.0;
        let (rss, jtj, jtr) = norm_normal(&view, &c, &m, h);
        assert!((norm_rss(&view, &c, &m, h) - rss).abs() < 1e-12 * rss);
        let resid = |x: &[f64; 9], y: &[f64; 3]| {
            let mm = [[x[3], x[6], x[7]], [x[6], x[4], x[8]], [x[7], x[8], x[5]]];
            let u = [y[0] - x[0], y[1] - x[1], y[2] - x[2]];
            let v: [f64; 3] = std::array::from_fn(|a| mm[a][0] * u[0] + mm[a][1] * u[1] + mm[a][2] * u[2]);
            (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() - h
        };
        let x = [c[0], c[1], c[2], m[0][0], m[1][1], m[2][2], m[0][1], m[0][2], m[1][2]];
        let (mut a, mut g, mut f) = ([[0.0f64; 9]; 9], [0.0f64; 9], 0.0);
        for p in pts.chunks_exact(3) {
            let d0 = [p[0] - view.mu[0], p[1] - view.mu[1], p[2] - view.mu[2]];
            let y: [f64; 3] = std::array::from_fn(|k| view.w[k][0] * d0[0] + view.w[k][1] * d0[1] + view.w[k][2] * d0[2]);
            let r = resid(&x, &y);
            let j: [f64; 9] = std::array::from_fn(|k| {
                let (mut xp, mut xm) = (x, x);
                xp[k] += 1e-6;
                xm[k] -= 1e-6;
                (resid(&xp, &y) - resid(&xm, &y)) / 2e-6
            });
            for k in 0..9 {
                g[k] += j[k] * r;
                for l in 0..9 {
                    a[k][l] += j[k] * j[l];
                }
            }
            f += r * r;
        }
        assert!((rss - f).abs() < 1e-12 * f);
        let mut idx = 0;
        for k in 0..9 {
            for l in 0..=k {
                assert!((jtj[idx] - a[k][l]).abs() < 1e-7 * (a[k][k] * a[l][l]).sqrt(), "{k} {l}");
                idx += 1;
            }
            assert!((jtr[k] - g[k]).abs() < 1e-7 * (a[k][k] * f).sqrt(), "{k}");
        }
    }
}
