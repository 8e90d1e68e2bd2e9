//! System identification: ARX and IV estimation, structure sweeps, simulation and prediction,
//! validation fit, residual analysis, PRBS design.
//!
//! Owns: data records, polynomial model estimation, structure selection, validation. Leaves to
//! others: the rig that produces closed-loop data ([`crate::sim`]), control design on the models
//! ([`crate::tune`]), the guarded solvers ([`crate::linalg`]).
//!
//! Model (SISO shown, MISO adds one B per input):
//!
//! ```text
//! A(q) y(t) = B(q) u(t) + e(t)
//! A(q) = 1 + a1 q^-1 + ... + a_na q^-na
//! B(q) = b_nk q^-nk + ... + b_(nk+nb-1) q^-(nk+nb-1)
//! ```
//!
//! Regressor rows run over `t = t0..N-1` of every record, `t0 = max(na, nk + nb - 1)`; no row
//! reaches across the boundary between two records.

pub mod arx;
pub mod freq;
pub mod iv;
pub mod iv4;
pub mod pem;
pub mod prbs;
pub mod resid;
pub mod simulate;
pub mod steps;
pub mod sweep;

use nalgebra::DMatrix;

use crate::error::{check_finite, Error, Result};
use crate::linalg::dot;

pub use arx::{arx, ArxFit};
pub use iv::iv;
pub use iv4::iv4;
pub use pem::{pem, poly_predict, PemFit, PemOptions, PolyStructure, Polys, Termination};
pub use prbs::{excitation_order, prbs, prbs_design, PrbsDesign};
pub use resid::{analyse as resid, ResidAnalysis};
pub use simulate::{fit_percent, predict, simulate};
pub use sweep::{sweep, Criterion, RowStatus, SweepGrid, SweepOutput, SweepRow};

/// One experiment: an output and its input channels, all of the same length. Borrowed, so
/// callers keep their buffers and nothing is copied.
#[derive(Debug, Clone)]
pub struct Record<'a> {
    pub y: &'a [f64],
    pub u: Vec<&'a [f64]>,
}

impl<'a> Record<'a> {
    pub fn new(y: &'a [f64], u: Vec<&'a [f64]>) -> Self {
        Record { y, u }
    }
    pub fn len(&self) -> usize {
        self.y.len()
    }
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }
}

/// Orders and delays of an ARX-type structure. `nb[i]` and `nk[i]` belong to input `i`;
/// `nb[i] = 0` leaves that input out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Structure {
    pub na: usize,
    pub nb: Vec<usize>,
    pub nk: Vec<usize>,
}

impl Structure {
    pub fn siso(na: usize, nb: usize, nk: usize) -> Self {
        Structure { na, nb: vec![nb], nk: vec![nk] }
    }

    /// Number of estimated parameters `na + sum(nb)`.
    pub fn n_params(&self) -> usize {
        self.na + self.nb.iter().sum::<usize>()
    }

    /// First regressor row, `max(na, nk_i + nb_i - 1)`.
    pub fn t0(&self) -> usize {
        let mut t0 = self.na;
        for (nb, nk) in self.nb.iter().zip(&self.nk) {
            if *nb > 0 {
                t0 = t0.max(nk + nb - 1);
            }
        }
        t0
    }

    /// Regressor columns in parameter order: `-y(t-1..t-na)`, then for each input
    /// `u_i(t-nk_i .. t-nk_i-nb_i+1)`.
    pub fn columns(&self) -> Vec<Column> {
        let mut c = Vec::with_capacity(self.n_params());
        for l in 1..=self.na {
            c.push(Column { signal: 0, lag: l, sign: -1.0 });
        }
        for (i, (nb, nk)) in self.nb.iter().zip(&self.nk).enumerate() {
            for l in *nk..nk + nb {
                c.push(Column { signal: i + 1, lag: l, sign: 1.0 });
            }
        }
        c
    }

    pub(crate) fn validate(&self, nu: usize) -> Result<()> {
        if self.nb.len() != nu || self.nk.len() != nu {
            return Err(Error::shape(
                "nb/nk",
                format!("one entry per input ({nu})"),
                format!("nb has {}, nk has {}", self.nb.len(), self.nk.len()),
            ));
        }
        if self.n_params() == 0 {
            return Err(Error::invalid("na + nb", 0, "the structure must have at least one parameter"));
        }
        // Guard against absurd orders before any allocation.
        if self.t0() > 100_000 || self.n_params() > 2_000 {
            return Err(Error::ResourceLimit {
                what: "model structure (parameters)".into(),
                requested: self.n_params().max(self.t0()),
                limit: 2_000,
            });
        }
        Ok(())
    }
}

/// A regressor column: signal 0 is the output, signal `i + 1` is input `i`; the column holds
/// `sign * x_signal(t - lag)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Column {
    pub signal: usize,
    pub lag: usize,
    pub sign: f64,
}

/// Validates a set of records against a number of inputs: equal lengths, finite values.
pub fn validate_records(records: &[Record<'_>]) -> Result<usize> {
    if records.is_empty() {
        return Err(Error::TooShort { needed: 1, got: 0, reason: "no record given".into() });
    }
    let nu = records[0].u.len();
    for (r, rec) in records.iter().enumerate() {
        if rec.u.len() != nu {
            return Err(Error::shape(&format!("inputs of record {r}"), nu, rec.u.len()));
        }
        let tag = |s: &str| if records.len() > 1 { format!("{s} (record {r})") } else { s.to_string() };
        check_finite(&tag("y"), rec.y)?;
        for (i, u) in rec.u.iter().enumerate() {
            if u.len() != rec.y.len() {
                return Err(Error::shape(&tag(&format!("length of u[{i}]")), rec.y.len(), u.len()));
            }
            check_finite(&tag(&format!("u[{i}]")), u)?;
        }
    }
    Ok(nu)
}

/// Largest magnitude the identification kernels accept in a record (the Python layer's
/// `quadid.ident.MAX_ABS`): squares and products of 1e150 stay finite (1e300), so sums of
/// squares over any record length that fits in memory cannot overflow.
pub const MAX_ABS: f64 = 1e150;

/// Fails with [`Error::OutOfRange`] when a finite value of a record exceeds [`MAX_ABS`] in
/// magnitude (NaN and inf are left to [`validate_records`], which names their index).
pub fn check_range(records: &[Record<'_>]) -> Result<()> {
    for (r, rec) in records.iter().enumerate() {
        let tag = |s: &str| if records.len() > 1 { format!("{s} (record {r})") } else { s.to_string() };
        let peak = |x: &[f64]| x.iter().filter(|v| v.is_finite()).fold(0.0_f64, |m, v| m.max(v.abs()));
        let py = peak(rec.y);
        if py > MAX_ABS {
            return Err(Error::OutOfRange { what: tag("y"), value: py, limit: MAX_ABS });
        }
        for (i, u) in rec.u.iter().enumerate() {
            let pu = peak(u);
            if pu > MAX_ABS {
                return Err(Error::OutOfRange { what: tag(&format!("u[{i}]")), value: pu, limit: MAX_ABS });
            }
        }
    }
    Ok(())
}

/// Number of regressor rows over all records for a given `t0`; errors if some record is
/// too short to contribute a row, or the total is too small for `p` parameters.
pub fn count_rows(records: &[Record<'_>], t0: usize, p: usize) -> Result<usize> {
    let mut n = 0;
    for (r, rec) in records.iter().enumerate() {
        if rec.len() <= t0 {
            return Err(Error::TooShort {
                needed: t0 + 1,
                got: rec.len(),
                reason: if records.len() > 1 {
                    format!("record {r} is shorter than the first regressor row")
                } else {
                    "the data is shorter than the first regressor row".into()
                },
            });
        }
        n += rec.len() - t0;
    }
    if n <= p {
        return Err(Error::TooShort {
            needed: p + t0 * records.len() + 1,
            got: records.iter().map(|r| r.len()).sum(),
            reason: format!("{p} parameters need more than {p} regressor rows"),
        });
    }
    Ok(n)
}

fn signal<'a>(rec: &Record<'a>, s: usize) -> &'a [f64] {
    if s == 0 {
        rec.y
    } else {
        rec.u[s - 1]
    }
}

/// Contiguous lag range of one signal: lags `lo .. lo + n`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LagRange {
    pub signal: usize,
    pub lo: usize,
    pub n: usize,
}

/// Gram matrix of several lag ranges over all records (rows `t0..N-1` of each record), i.e.
/// `X^T X` for the matrix `X` whose columns are every `(signal, lag)` of the ranges, never
/// materialised. Only the first row and column of each block are dot products (the first
/// column of a diagonal block is its first row, by symmetry); the rest follows from the shift
/// recursion `M(l+1, l'+1) = M(l, l') + xa(t0-1-l) xb(t0-1-l') - xa(N-1-l) xb(N-1-l')`
/// (requires `t0 >= ` every lag and `N > t0`). Cost O(N * (sum of range lengths)) instead of O(N p^2); the dot
/// products of long records run in parallel.
pub(crate) fn lag_gram(records: &[Record<'_>], ranges: &[LagRange], t0: usize) -> DMatrix<f64> {
    use rayon::prelude::*;
    let p: usize = ranges.iter().map(|r| r.n).sum();
    let mut g = DMatrix::zeros(p, p);
    let offsets: Vec<usize> = ranges
        .iter()
        .scan(0, |acc, r| {
            let o = *acc;
            *acc += r.n;
            Some(o)
        })
        .collect();
    for rec in records {
        let n = rec.len();
        let len = n - t0;
        // (block a, block b, i, j) of every entry computed directly.
        let mut tasks = Vec::new();
        for ia in 0..ranges.len() {
            for ib in ia..ranges.len() {
                let (ra, rb) = (ranges[ia], ranges[ib]);
                if ra.n == 0 || rb.n == 0 {
                    continue;
                }
                for j in 0..rb.n {
                    tasks.push((ia, ib, 0usize, j));
                }
                if ia != ib {
                    for i in 1..ra.n {
                        tasks.push((ia, ib, i, 0usize));
                    }
                }
            }
        }
        // All dot products advance together over blocks of rows that stay in the cache, so the
        // data streams from memory once instead of once per product.
        const B: usize = 4096;
        let chunk = |c0: usize| -> Vec<f64> {
            let c1 = (c0 + B).min(n);
            tasks
                .iter()
                .map(|&(ia, ib, i, j)| {
                    let (ra, rb) = (ranges[ia], ranges[ib]);
                    let (la, lb) = (ra.lo + i, rb.lo + j);
                    dot(&signal(rec, ra.signal)[c0 - la..c1 - la], &signal(rec, rb.signal)[c0 - lb..c1 - lb])
                })
                .collect()
        };
        let add = |mut a: Vec<f64>, b: Vec<f64>| {
            if a.is_empty() {
                return b;
            }
            for (x, y) in a.iter_mut().zip(&b) {
                *x += y;
            }
            a
        };
        let starts: Vec<usize> = (t0..n).step_by(B).collect();
        // Parallel only when the work outweighs the scheduling (about 1e6 multiply-adds).
        let vals: Vec<f64> = if len * tasks.len() > 1_000_000 {
            starts.par_iter().map(|c| chunk(*c)).reduce(Vec::new, add)
        } else {
            starts.iter().map(|c| chunk(*c)).fold(Vec::new(), add)
        };
        let vals = if vals.is_empty() { vec![0.0; tasks.len()] } else { vals };
        let mut part = DMatrix::zeros(p, p);
        for (&(ia, ib, i, j), v) in tasks.iter().zip(&vals) {
            part[(offsets[ia] + i, offsets[ib] + j)] = *v;
            if ia == ib && i == 0 {
                part[(offsets[ia] + j, offsets[ib])] = *v;
            }
        }
        // Each record's block uses this record's values only in the recursion.
        for ia in 0..ranges.len() {
            for ib in ia..ranges.len() {
                let (ra, rb) = (ranges[ia], ranges[ib]);
                let (xa, xb) = (signal(rec, ra.signal), signal(rec, rb.signal));
                let (ro, co) = (offsets[ia], offsets[ib]);
                for i in 1..ra.n {
                    let la = ra.lo + i - 1;
                    for j in 1..rb.n {
                        let lb = rb.lo + j - 1;
                        // M(l+1, l'+1) = M(l, l') + xa(t0-1-l) xb(t0-1-l') - xa(N-1-l) xb(N-1-l')
                        let delta = xa[t0 - 1 - la] * xb[t0 - 1 - lb] - xa[n - 1 - la] * xb[n - 1 - lb];
                        part[(ro + i, co + j)] = part[(ro + i - 1, co + j - 1)] + delta;
                    }
                }
            }
        }
        g += part;
    }
    // Mirror the upper block triangle.
    for i in 0..p {
        for j in 0..i {
            let v = g[(j, i)];
            g[(i, j)] = v;
        }
    }
    g
}

/// One pass over a record's regressor rows `t0..N-1` at `theta`: the residual sum of squares
/// `sum_t e(t)^2` and, when `with_xte`, `X^T e`, with `e(t) = y(t) - phi(t)^T theta`. The rows
/// are processed in blocks that stay in the L1 cache, blocks of long records in parallel.
pub(crate) fn residual_pass(rec: &Record<'_>, cols: &[Column], theta: &[f64], t0: usize, with_xte: bool) -> (f64, Vec<f64>) {
    use rayon::prelude::*;
    const B: usize = 2048;
    let n = rec.len();
    let p = cols.len();
    let block = |start: usize| -> (f64, Vec<f64>) {
        let end = (start + B).min(n);
        let m = end - start;
        let mut buf = [0.0f64; B];
        buf[..m].copy_from_slice(&rec.y[start..end]);
        for (c, th) in cols.iter().zip(theta) {
            let x = signal(rec, c.signal);
            let coef = c.sign * th;
            for (b, xv) in buf[..m].iter_mut().zip(&x[start - c.lag..end - c.lag]) {
                *b -= coef * xv;
            }
        }
        let e = &buf[..m];
        let xte = if with_xte {
            cols.iter().map(|c| c.sign * dot(&signal(rec, c.signal)[start - c.lag..end - c.lag], e)).collect()
        } else {
            Vec::new()
        };
        (dot(e, e), xte)
    };
    let starts: Vec<usize> = (t0..n).step_by(B).collect();
    let add = |mut a: (f64, Vec<f64>), b: (f64, Vec<f64>)| {
        a.0 += b.0;
        if a.1.is_empty() {
            a.1 = b.1;
        } else {
            for (x, y) in a.1.iter_mut().zip(&b.1) {
                *x += y;
            }
        }
        a
    };
    let empty = || (0.0, Vec::new());
    let (ss, xte) = if (n - t0) * p > 400_000 {
        starts.par_iter().map(|s| block(*s)).reduce(empty, add)
    } else {
        starts.iter().map(|s| block(*s)).fold(empty(), add)
    };
    let xte = if with_xte && xte.is_empty() { vec![0.0; p] } else { xte };
    (ss, xte)
}

/// Equation errors `e(t) = y(t) - phi(t)^T theta` for `t = t0..N-1` of one record.
pub(crate) fn equation_errors(rec: &Record<'_>, cols: &[Column], theta: &[f64], t0: usize) -> Vec<f64> {
    let n = rec.len();
    let mut e: Vec<f64> = rec.y[t0..n].to_vec();
    // Column by column keeps memory access sequential.
    for (c, th) in cols.iter().zip(theta) {
        let x = signal(rec, c.signal);
        let coef = c.sign * th;
        let src = &x[t0 - c.lag..n - c.lag];
        for (ei, xi) in e.iter_mut().zip(src) {
            *ei -= coef * xi;
        }
    }
    e
}

/// Materialises the regressor of all records (QR fallback only).
pub(crate) fn regressor_matrix(records: &[Record<'_>], cols: &[Column], t0: usize, rows: usize) -> (DMatrix<f64>, Vec<f64>) {
    let p = cols.len();
    let mut x = DMatrix::zeros(rows, p);
    let mut y = Vec::with_capacity(rows);
    let mut r0 = 0;
    for rec in records {
        let n = rec.len();
        for (j, c) in cols.iter().enumerate() {
            let s = signal(rec, c.signal);
            for (k, t) in (t0..n).enumerate() {
                x[(r0 + k, j)] = c.sign * s[t - c.lag];
            }
        }
        y.extend_from_slice(&rec.y[t0..n]);
        r0 += n - t0;
    }
    (x, y)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_gram(records: &[Record<'_>], ranges: &[LagRange], t0: usize) -> DMatrix<f64> {
        let cols: Vec<(usize, usize)> = ranges.iter().flat_map(|r| (r.lo..r.lo + r.n).map(move |l| (r.signal, l))).collect();
        let p = cols.len();
        let mut g = DMatrix::zeros(p, p);
        for rec in records {
            for t in t0..rec.len() {
                for i in 0..p {
                    for j in 0..p {
                        g[(i, j)] += signal(rec, cols[i].0)[t - cols[i].1] * signal(rec, cols[j].0)[t - cols[j].1];
                    }
                }
            }
        }
        g
    }

    #[test]
    fn lag_gram_equals_brute_force_over_two_records() {
        let y1: Vec<f64> = (0..200).map(|i| ((i * i) as f64 * 0.013).sin()).collect();
        let u1: Vec<f64> = (0..200).map(|i| ((i as f64) * 0.7).cos() + 0.1).collect();
        let y2: Vec<f64> = (0..150).map(|i| ((i as f64) * 0.29).sin() * 2.0).collect();
        let u2: Vec<f64> = (0..150).map(|i| if (i / 3) % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let recs = vec![Record::new(&y1, vec![&u1]), Record::new(&y2, vec![&u2])];
        let ranges = [LagRange { signal: 0, lo: 0, n: 4 }, LagRange { signal: 1, lo: 2, n: 5 }];
        let t0 = 6;
        let g = lag_gram(&recs, &ranges, t0);
        let b = brute_gram(&recs, &ranges, t0);
        for i in 0..g.nrows() {
            for j in 0..g.ncols() {
                assert!((g[(i, j)] - b[(i, j)]).abs() < 1e-10 * (1.0 + b[(i, j)].abs()), "({i},{j}) {} vs {}", g[(i, j)], b[(i, j)]);
            }
        }
    }

    #[test]
    fn structure_t0_and_columns() {
        let s = Structure { na: 2, nb: vec![3, 0], nk: vec![1, 9] };
        assert_eq!(s.t0(), 3);
        assert_eq!(s.n_params(), 5);
        let c = s.columns();
        assert_eq!(c[0], Column { signal: 0, lag: 1, sign: -1.0 });
        assert_eq!(c[4], Column { signal: 1, lag: 3, sign: 1.0 });
    }
}
