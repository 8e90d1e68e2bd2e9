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

use super::arx::{aic, fpe, split_b};
use super::prbs::pivot_order;
use super::simulate::{model_t0, simulate};
use super::{count_rows, lag_gram, validate_records, LagRange, Record, Structure};
use crate::error::{Error, Result};
use crate::linalg::GramFactor;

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

/// Outcome of one structure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowStatus {
    Ok,
    /// The sub-block of the Gram matrix is numerically singular.
    RankDeficient,
    /// An input excites fewer than nb coefficients.
    NotExcited,
    /// Estimated fine, but its simulation on the validation data diverged.
    UnstableValidation,
}

impl RowStatus {
    pub fn as_str(&self) -> &'static str {
        match self {
            RowStatus::Ok => "ok",
            RowStatus::RankDeficient => "rank_deficient",
            RowStatus::NotExcited => "not_excited",
            RowStatus::UnstableValidation => "unstable_on_validation",
        }
    }
}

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
            };
            if d == 0 || d >= n_obs {
                row.status = RowStatus::RankDeficient;
                return row;
            }
            if nb > min_exc {
                row.status = RowStatus::NotExcited;
                return row;
            }
            // Indices into `full` and signs of the columns, in parameter order.
            let mut idx = Vec::with_capacity(d);
            let mut sign = Vec::with_capacity(d);
            for l in 1..=na {
                idx.push(l);
                sign.push(-1.0);
            }
            for i in 0..nu {
                let base = na_max + 1 + i * span;
                for l in nk..nk + nb {
                    idx.push(base + (l - nk_min));
                    sign.push(1.0);
                }
            }
            let g = DMatrix::from_fn(d, d, |r, c| sign[r] * sign[c] * full[(idx[r], idx[c])]);
            let rhs = DVector::from_fn(d, |r, _| sign[r] * full[(idx[r], 0)]);
            let f = match GramFactor::new_cholesky_only(&g, n_obs) {
                Ok(f) => f,
                Err(_) => {
                    row.status = RowStatus::RankDeficient;
                    return row;
                }
            };
            let theta = f.solve(&rhs);
            let rss = (yy - theta.dot(&rhs)).max(yy * f64::EPSILON);
            row.loss = rss / n_obs as f64;
            row.aic = aic(rss, n_obs, d);
            row.fpe = fpe(rss, n_obs, d);
            row.params = theta.as_slice().to_vec();
            row.max_pole_radius = crate::linalg::max_root_radius(&row.params[..na]);
            if let Some(v) = val {
                let s = Structure { na, nb: vec![nb; nu], nk: vec![nk; nu] };
                let a = &row.params[..na];
                let b = split_b(&s, &row.params);
                match val_fit(a, &b, v) {
                    Some(fit) => row.val_fit = Some(fit),
                    None => row.status = RowStatus::UnstableValidation,
                }
            }
            row
        })
        .collect();

    let score = |r: &SweepRow| -> Option<f64> {
        if r.status != RowStatus::Ok || (require_stable && !(r.max_pole_radius < 1.0)) {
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
    let best = best.ok_or_else(|| Error::RankDeficient { rank: 0, cols: p_full, rcond: crate::linalg::default_rcond(n_obs, p_full) })?;
    Ok(SweepOutput { rows, best, n_obs, t0 })
}
