//! Order and delay sweeps of ARX structures.
//!
//! Every structure of the grid is scored on the same regressor rows (`t >= t0_max`, the largest
//! `t0` of the grid), so loss and AIC are comparable. The Gram matrix of the largest regressor
//! (output lags 0..na_max, input lags nk_min..nk_max + nb_max - 1) is built once from the lag
//! structure; each structure is then solved from its sub-block by Cholesky, and its loss follows
//! from the same numbers (`RSS = y'y - theta' X'y`), so a sweep of hundreds of structures costs
//! about one fit and never materialises an N x p regressor. Validation fits, when asked for, are
//! simulations run in parallel.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use super::arx::{aic, fpe, solve_structure, split_b};
use super::prbs::pivot_order;
use super::simulate::{model_t0, simulate};
use super::{count_rows, lag_gram, validate_records, Column, LagRange, Record, Structure};
use crate::error::{Error, Result};
use crate::linalg::{GramFactor, Solver};

/// Grid of a sweep. `nb` and `nk` apply to every input alike.
#[derive(Debug, Clone)]
pub struct SweepGrid {
    pub na: Vec<usize>,
    pub nb: Vec<usize>,
    pub nk: Vec<usize>,
}

/// How the best structure is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Criterion {
    Aic,
    Fpe,
    /// Highest validation fit (needs validation data).
    ValFit,
}

/// Outcome of one structure. Only `Ok` rows (and `Unstable` rows when stability is not
/// required) can be chosen; the others are listed with the reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowStatus {
    /// Estimated and rankable (its `solver` and `cond` say how well conditioned it was).
    Ok,
    /// The structure has no parameter (`na = 0` and `nb = 0`).
    Empty,
    /// The regressor is numerically rank deficient even for Householder QR, or the structure
    /// has at least as many parameters as common rows.
    RankDeficient,
    /// An input excites fewer than nb coefficients.
    NotExcited,
    /// The Gram path could not resolve the structure and the QR fallback regressor would exceed
    /// [`super::arx::MAX_REGRESSOR_ELEMENTS`].
    IllConditioned,
    /// Estimated, but the estimated A has a pole on or outside the unit circle.
    Unstable,
    /// Estimated and stable, but its simulation on the validation data did not stay finite.
    UnstableValidation,
}

impl RowStatus {
    pub fn as_str(&self) -> &'static str {
        match self {
            RowStatus::Ok => "ok",
            RowStatus::Empty => "empty",
            RowStatus::RankDeficient => "rank_deficient",
            RowStatus::NotExcited => "not_excited",
            RowStatus::IllConditioned => "ill_conditioned",
            RowStatus::Unstable => "unstable",
            RowStatus::UnstableValidation => "unstable_on_validation",
        }
    }
}

/// Pivot ratio `max L_ii / min L_ii` of the scaled Gram's Cholesky factor up to which a
/// structure's sub-block is solved directly; beyond it the structure is solved as [`super::arx()`]
/// does (singular-value condition number, refinement, QR beyond
/// [`crate::linalg::GRAM_COND_LIMIT`]). The pivot ratio is a lower bound of the regressor's
/// condition number, so 100 leaves a wide margin below the QR hand-over at 1e5.
pub const SWEEP_PIVOT_RATIO: f64 = 100.0;

/// One structure of the sweep.
#[derive(Debug, Clone)]
pub struct SweepRow {
    pub na: usize,
    pub nb: usize,
    pub nk: usize,
    pub n_params: usize,
    /// `V = RSS / N` on the common rows (NaN when not estimated).
    pub loss: f64,
    pub aic: f64,
    pub fpe: f64,
    pub val_fit: Option<f64>,
    pub status: RowStatus,
    /// Largest pole modulus of the estimated A (NaN when not estimated).
    pub max_pole_radius: f64,
    /// Parameters of the structure (empty when not estimated).
    pub params: Vec<f64>,
    /// Solver that produced the estimate (None when not estimated).
    pub solver: Option<Solver>,
    /// Condition number of the column-scaled regressor: from singular values for rows solved
    /// like `arx`, the Cholesky pivot ratio (a lower bound) for the direct path; NaN when not
    /// estimated.
    pub cond: f64,
}

/// A whole sweep.
#[derive(Debug, Clone)]
pub struct SweepOutput {
    pub rows: Vec<SweepRow>,
    /// Index of the chosen row.
    pub best: usize,
    /// Common number of regressor rows.
    pub n_obs: usize,
    /// Common first regressor row.
    pub t0: usize,
}

/// Limit on the number of structures in one sweep.
pub const MAX_STRUCTURES: usize = 1_000_000;

fn val_fit(a: &[f64], b: &[Vec<f64>], val: &[Record<'_>]) -> Option<f64> {
    // Pooled fit over the validation records: 100 (1 - sqrt(sum |y - yhat|^2) / sqrt(sum |y - ybar|^2)).
    let t0 = model_t0(a, b);
    let mut num = 0.0;
    let mut sum = 0.0;
    let mut sq = 0.0;
    let mut cnt = 0usize;
    for rec in val {
        let init = &rec.y[..t0.min(rec.len())];
        let yh = simulate(a, b, &rec.u, init).ok()?;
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
    if !(den > 0.0) {
        return None;
    }
    Some(100.0 * (1.0 - (num / den).sqrt()))
}

/// Runs the sweep. `val` adds a validation fit to every row; `criterion` picks the best row
/// (ties go to fewer parameters); with `require_stable` only structures whose estimated A has
/// all poles inside the unit circle can be chosen (all are still scored and reported).
pub fn sweep(
    est: &[Record<'_>],
    grid: &SweepGrid,
    val: Option<&[Record<'_>]>,
    criterion: Criterion,
    require_stable: bool,
) -> Result<SweepOutput> {
    let nu = validate_records(est)?;
    if let Some(v) = val {
        let nv = validate_records(v)?;
        if nv != nu {
            return Err(Error::shape("inputs of the validation data", nu, nv));
        }
    }
    if criterion == Criterion::ValFit && val.is_none() {
        return Err(Error::invalid("criterion", "val_fit", "needs validation data"));
    }
    for (name, g) in [("na", &grid.na), ("nb", &grid.nb), ("nk", &grid.nk)] {
        if g.is_empty() {
            return Err(Error::invalid(name, "[]", "the grid needs at least one value"));
        }
    }
    let count = grid.na.len() * grid.nb.len() * grid.nk.len();
    if count > MAX_STRUCTURES {
        return Err(Error::ResourceLimit { what: "structures in the sweep".into(), requested: count, limit: MAX_STRUCTURES });
    }
    let na_max = *grid.na.iter().max().unwrap_or(&0);
    let nb_max = *grid.nb.iter().max().unwrap_or(&0);
    let nk_min = *grid.nk.iter().min().unwrap_or(&0);
    let nk_max = *grid.nk.iter().max().unwrap_or(&0);
    let big = Structure { na: na_max, nb: vec![nb_max; nu], nk: vec![nk_max; nu] };
    big.validate(nu)?;
    let t0 = big.t0();
    let span = if nb_max > 0 { nk_max + nb_max - nk_min } else { 0 };
    let p_full = na_max + nu * span;
    let n_obs = count_rows(est, t0, na_max + nu * nb_max)?;
    if p_full > 2_000 {
        return Err(Error::ResourceLimit { what: "columns of the sweep's Gram matrix".into(), requested: p_full, limit: 2_000 });
    }

    // Full Gram: [y lags 0..na_max | u_i lags nk_min..nk_min+span-1 for each input].
    let mut ranges = vec![LagRange { signal: 0, lo: 0, n: na_max + 1 }];
    for i in 0..nu {
        ranges.push(LagRange { signal: i + 1, lo: nk_min, n: span });
    }
    let full = lag_gram(est, &ranges, t0);
    let yy = full[(0, 0)];

    // Excitation of each input from its block of the same Gram (lags nk_min.., searched up to
    // nb_max), as `arx` does.
    let excitation: Vec<usize> = (0..nu)
        .map(|i| {
            let base = na_max + 1 + i * span;
            let idx: Vec<usize> = (base..base + nb_max.min(span)).collect();
            pivot_order(&full, &idx)
        })
        .collect();
    let min_exc = excitation.iter().copied().min().unwrap_or(0);

    let mut structs = Vec::with_capacity(count);
    for &na in &grid.na {
        for &nb in &grid.nb {
            for &nk in &grid.nk {
                structs.push((na, nb, nk));
            }
        }
    }

    let rows: Vec<SweepRow> = structs
        .par_iter()
        .map(|&(na, nb, nk)| {
            let d = na + nu * nb;
            let mut row = SweepRow {
                na,
                nb,
                nk,
                n_params: d,
                loss: f64::NAN,
                aic: f64::NAN,
                fpe: f64::NAN,
                val_fit: None,
                status: RowStatus::Ok,
                max_pole_radius: f64::NAN,
                params: vec![],
                solver: None,
                cond: f64::NAN,
            };
            if d == 0 {
                row.status = RowStatus::Empty;
                return row;
            }
            if d >= n_obs {
                row.status = RowStatus::RankDeficient;
                return row;
            }
            if nb > min_exc {
                row.status = RowStatus::NotExcited;
                return row;
            }
            // Indices into `full` and the regressor columns, in parameter order.
            let mut idx = Vec::with_capacity(d);
            let mut cols = Vec::with_capacity(d);
            for l in 1..=na {
                idx.push(l);
                cols.push(Column { signal: 0, lag: l, sign: -1.0 });
            }
            for i in 0..nu {
                let base = na_max + 1 + i * span;
                for l in nk..nk + nb {
                    idx.push(base + (l - nk_min));
                    cols.push(Column { signal: i + 1, lag: l, sign: 1.0 });
                }
            }
            let g = DMatrix::from_fn(d, d, |r, c| cols[r].sign * cols[c].sign * full[(idx[r], idx[c])]);
            let rhs = DVector::from_fn(d, |r, _| cols[r].sign * full[(idx[r], 0)]);
            // Direct path: a well-conditioned sub-block, RSS = y'y - theta' X'y.
            let direct = match GramFactor::new_cholesky_only(&g, n_obs) {
                Ok(f) if f.cond <= SWEEP_PIVOT_RATIO => {
                    let theta = f.solve(&rhs);
                    let rss = (yy - theta.dot(&rhs)).max(yy * f64::EPSILON);
                    Some((theta.as_slice().to_vec(), rss, Solver::Cholesky, f.cond))
                }
                _ => None,
            };
            let solved = match direct {
                Some(s) => s,
                // Otherwise exactly as `arx` solves it (on the common rows).
                None => match solve_structure(est, &cols, t0, n_obs, &full, &idx, false) {
                    Ok(s) => (s.theta.as_slice().to_vec(), s.rss, s.solver, s.cond),
                    Err(Error::ResourceLimit { .. }) => {
                        row.status = RowStatus::IllConditioned;
                        return row;
                    }
                    Err(_) => {
                        row.status = RowStatus::RankDeficient;
                        return row;
                    }
                },
            };
            let (params, rss, solver, cond) = solved;
            if params.iter().any(|v| !v.is_finite()) || !rss.is_finite() {
                row.status = RowStatus::RankDeficient;
                return row;
            }
            row.loss = rss / n_obs as f64;
            row.aic = aic(rss, n_obs, d);
            row.fpe = fpe(rss, n_obs, d);
            row.params = params;
            row.solver = Some(solver);
            row.cond = cond;
            row.max_pole_radius = crate::linalg::max_root_radius(&row.params[..na]);
            let stable = row.max_pole_radius < 1.0;
            if !stable {
                row.status = RowStatus::Unstable;
            }
            if let Some(v) = val {
                let s = Structure { na, nb: vec![nb; nu], nk: vec![nk; nu] };
                let a = &row.params[..na];
                let b = split_b(&s, &row.params);
                match val_fit(a, &b, v) {
                    Some(fit) => row.val_fit = Some(fit),
                    None if stable => row.status = RowStatus::UnstableValidation,
                    None => {}
                }
            }
            row
        })
        .collect();

    let score = |r: &SweepRow| -> Option<f64> {
        let rankable = r.status == RowStatus::Ok || (!require_stable && r.status == RowStatus::Unstable);
        if !rankable {
            return None;
        }
        match criterion {
            Criterion::Aic => Some(r.aic),
            Criterion::Fpe => Some(r.fpe),
            Criterion::ValFit => r.val_fit.map(|f| -f),
        }
    };
    let mut best: Option<usize> = None;
    for (i, r) in rows.iter().enumerate() {
        if let Some(s) = score(r) {
            let better = match best {
                None => true,
                Some(b) => {
                    let sb = score(&rows[b]).unwrap_or(f64::INFINITY);
                    s < sb || (s == sb && r.n_params < rows[b].n_params)
                }
            };
            if better {
                best = Some(i);
            }
        }
    }
    let best = best.ok_or_else(|| {
        // Say why nothing could be chosen, by status.
        let mut counts: Vec<(&str, usize)> = Vec::new();
        for r in &rows {
            let k = if r.status == RowStatus::Ok && criterion == Criterion::ValFit { "no validation fit" } else { r.status.as_str() };
            match counts.iter_mut().find(|(name, _)| *name == k) {
                Some(c) => c.1 += 1,
                None => counts.push((k, 1)),
            }
        }
        let listing: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
        Error::NoConvergence {
            what: "structure selection".into(),
            reason: format!("no structure of the grid can be chosen ({})", listing.join(", ")),
        }
    })?;
    Ok(SweepOutput { rows, best, n_obs, t0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ident::arx::{arx, ArxOptions};

    /// Noise-free `y(t) = -a1 y(t-1) + b1 u(t-1) + b2 u(t-2)` from zero initial conditions.
    fn generate(u: &[f64], a1: f64, b: [f64; 2]) -> Vec<f64> {
        let mut y = vec![0.0; u.len()];
        for t in 0..u.len() {
            let mut v = 0.0;
            if t >= 1 {
                v += -a1 * y[t - 1] + b[0] * u[t - 1];
            }
            if t >= 2 {
                v += b[1] * u[t - 2];
            }
            y[t] = v;
        }
        y
    }

    fn lcg_signs(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                if (s >> 33) & 1 == 1 {
                    1.0
                } else {
                    -1.0
                }
            })
            .collect()
    }

    #[test]
    fn over_parameterised_noise_free_structure_is_rank_deficient_others_exact() {
        // With y(t-1) = -a1 y(t-2) + b1 u(t-2) + b2 u(t-3) exactly, the columns of na = 2,
        // nb = 3 are linearly dependent (a common factor in A and B), so that structure is rank
        // deficient; every smaller one contains the truth and is fitted exactly.
        let u = lcg_signs(600, 11);
        let y = generate(&u, -0.6, [1.0, 0.4]);
        let rec = [Record::new(&y, vec![&u])];
        let grid = SweepGrid { na: vec![1, 2], nb: vec![2, 3], nk: vec![1] };
        let out = sweep(&rec, &grid, None, Criterion::Aic, true).unwrap();
        for r in &out.rows {
            if (r.na, r.nb) == (2, 3) {
                assert_eq!(r.status, RowStatus::RankDeficient, "{r:?}");
                assert!(r.params.is_empty());
            } else {
                assert_eq!(r.status, RowStatus::Ok, "{r:?}");
                assert!((r.params[0] + 0.6).abs() < 1e-9, "{r:?}");
                assert!((r.params[r.na] - 1.0).abs() < 1e-9 && (r.params[r.na + 1] - 0.4).abs() < 1e-9, "{r:?}");
            }
        }
    }

    #[test]
    fn ill_conditioned_structures_are_ranked_through_the_arx_fallback() {
        // An input low-passed three times (pole 0.98) makes neighbouring input lags nearly
        // collinear: from nb = 5 on the scaled regressor's condition number exceeds the Gram
        // path's limit (about 1.5e5), while every input lag still passes the excitation test (the
        // smallest relative Cholesky pivot squared is about 9e-9 > 1e-9). Those structures are
        // full rank and must be estimated (by QR, as `arx` does) with the noise-free truth
        // recovered, not dropped.
        let mut u = lcg_signs(3000, 5);
        for _ in 0..3 {
            let mut v = vec![0.0; u.len()];
            for t in 1..u.len() {
                v[t] = 0.98 * v[t - 1] + 0.02 * u[t];
            }
            u = v;
        }
        let y = generate(&u, -0.9, [0.5, -0.2]);
        let rec = [Record::new(&y, vec![&u])];
        let grid = SweepGrid { na: vec![1], nb: vec![2, 3, 4, 5, 6, 7], nk: vec![1] };
        let out = sweep(&rec, &grid, None, Criterion::Aic, true).unwrap();
        let mut qr_rows = 0;
        for r in &out.rows {
            assert_eq!(r.status, RowStatus::Ok, "{r:?}");
            assert!((r.params[0] + 0.9).abs() < 1e-6, "{r:?}");
            assert!((r.params[1] - 0.5).abs() < 1e-6 && (r.params[2] + 0.2).abs() < 1e-6, "{r:?}");
            for extra in &r.params[3..] {
                assert!(extra.abs() < 1e-6, "{r:?}");
            }
            if r.solver == Some(Solver::Qr) {
                qr_rows += 1;
                assert!(r.cond > crate::linalg::GRAM_COND_LIMIT);
                // The same structure by `arx` on the same rows gives the same parameters.
                let s = Structure::siso(r.na, r.nb, r.nk);
                let f = arx(&rec, &s, &ArxOptions { check_excitation: false, force_qr: true }).unwrap();
                for (p, q) in f.params.iter().zip(&r.params) {
                    assert!((p - q).abs() < 1e-6);
                }
            }
        }
        assert!(qr_rows >= 1, "the construction must exercise the fallback: {:?}", out.rows.iter().map(|r| r.cond).collect::<Vec<_>>());
    }

    #[test]
    fn unstable_structures_have_their_own_status() {
        // An integrator-like output that a first-order model fits with a pole just outside 1.
        let u = lcg_signs(400, 3);
        let y = generate(&u, -1.01, [1.0, 0.0]);
        let rec = [Record::new(&y, vec![&u])];
        let grid = SweepGrid { na: vec![1], nb: vec![1], nk: vec![1] };
        let e = sweep(&rec, &grid, None, Criterion::Aic, true).unwrap_err();
        assert!(format!("{e}").contains("1 unstable"), "{e}");
        let out = sweep(&rec, &grid, None, Criterion::Aic, false).unwrap();
        assert_eq!(out.rows[0].status, RowStatus::Unstable);
        assert!((out.rows[0].max_pole_radius - 1.01).abs() < 1e-9);
    }
}
