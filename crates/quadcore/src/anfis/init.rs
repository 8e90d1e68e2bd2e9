//! Initial rule bases: grid partition, subtractive clustering, fuzzy c-means.
//!
//! Owns: the premises and rule lists a training starts from. Leaves to others: the training
//! itself ([`super::train()`]).
//!
//! - Grid: `n_i` MFs evenly spread over the training range of input `i`, every combination a
//!   rule (the first input varies slowest). Neighbouring MFs cross at `mu = 0.5`: Gaussian
//!   `sigma = (h/2)/sqrt(ln 2)` for centre spacing `h`, bell `a = h/2, b = 2`, triangles
//!   `(c - h, c, c + h)`, trapezoids `(c - 3h/4, c - h/4, c + h/4, c + 3h/4)`. One MF on an
//!   input spans its range (`h` = range).
//! - Subtractive clustering (Chiu 1994, the method of MATLAB's `genfis2`): on the input-output
//!   data scaled to the unit hypercube, potentials `P_k = sum_j exp(-4 |z_k - z_j|^2 / ra^2)`;
//!   the highest becomes a centre, potentials drop by `P* exp(-4 |z - z*|^2 / rb^2)`,
//!   `rb = 1.5 ra`; accept above 0.5 P1, reject below 0.15 P1, in between accept when
//!   `d_min / ra + P / P1 >= 1`. One rule per centre, Gaussian MFs at the centre's input
//!   coordinates with `sigma = ra range / 2` (thesis convention; MATLAB's `ra range / sqrt(8)`
//!   standard deviation).
//! - Fuzzy c-means (Bezdek, the method of `genfis3`): on the input-output data, exponent `m`,
//!   memberships initialised at random from `seed`, iterated until the objective changes by
//!   less than `tol` relative or `max_iter`. One rule per cluster, Gaussian MFs at the cluster
//!   centre's input coordinates, `sigma = sqrt(2) s` with `s` the membership-weighted standard
//!   deviation of the cluster along the input.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::{check_data, check_rule_count, input_ranges, Inputs, MfKind, Order, MAX_MFS, MIN_WIDTH_FRACTION};
use crate::error::{Error, Result};

/// Premises and rules of an initial network.
#[derive(Debug, Clone, PartialEq)]
pub struct RuleBase {
    pub kind: MfKind,
    pub mfs: Vec<Vec<[f64; 4]>>,
    pub rules: Vec<Vec<usize>>,
}

/// Largest number of samples subtractive clustering accepts (its cost is N^2).
pub const MAX_SUBTRACTIVE_SAMPLES: usize = 50_000;
/// Largest number of FCM iterations.
pub const MAX_FCM_ITER: usize = 100_000;

/// Grid partition with `n_mfs[i]` MFs on input `i`. Refuses more than [`super::MAX_RULES`] rules (or
/// [`super::MAX_CONSEQUENTS`] consequents for `order`) before allocating, naming the count.
pub fn grid(x: &Inputs<'_>, n_mfs: &[usize], kind: MfKind, order: Order) -> Result<RuleBase> {
    if n_mfs.len() != x.n {
        return Err(Error::shape("mfs", format!("one MF count per input ({})", x.n), n_mfs.len()));
    }
    let mut count: usize = 1;
    for (i, &m) in n_mfs.iter().enumerate() {
        if m == 0 {
            return Err(Error::invalid(&format!("mfs[{i}]"), 0, "at least one MF per input"));
        }
        if m > MAX_MFS {
            return Err(Error::ResourceLimit { what: format!("MFs on input {i}"), requested: m, limit: MAX_MFS });
        }
        count = count.saturating_mul(m);
    }
    check_rule_count(count, x.n, order)?;
    check_data("X", x.data)?;
    if x.rows() == 0 {
        return Err(Error::TooShort { needed: 1, got: 0, reason: "a grid partition needs data to span".into() });
    }
    let ranges = input_ranges(x, "X")?;
    let mfs: Vec<Vec<[f64; 4]>> = n_mfs.iter().zip(&ranges).map(|(&m, &(lo, hi))| grid_mfs(kind, m, lo, hi)).collect();
    let mut rules = Vec::with_capacity(count);
    let mut idx = vec![0usize; x.n];
    for _ in 0..count {
        rules.push(idx.clone());
        // Odometer with the last input fastest.
        for i in (0..x.n).rev() {
            idx[i] += 1;
            if idx[i] < n_mfs[i] {
                break;
            }
            idx[i] = 0;
        }
    }
    Ok(RuleBase { kind, mfs, rules })
}

fn grid_mfs(kind: MfKind, m: usize, lo: f64, hi: f64) -> Vec<[f64; 4]> {
    let range = hi - lo;
    let h = if m > 1 { range / (m - 1) as f64 } else { range };
    (0..m)
        .map(|j| {
            let c = if m > 1 { lo + j as f64 * h } else { 0.5 * (lo + hi) };
            match kind {
                MfKind::Gaussian => [c, 0.5 * h / std::f64::consts::LN_2.sqrt(), 0.0, 0.0],
                MfKind::Bell => [0.5 * h, 2.0, c, 0.0],
                MfKind::Triangular => [c - h, c, c + h, 0.0],
                MfKind::Trapezoidal => [c - 0.75 * h, c - 0.25 * h, c + 0.25 * h, c + 0.75 * h],
            }
        })
        .collect()
}

/// Scaled samples (row-major) and the `(lo, range)` of every column.
type Scaled = (Vec<f64>, Vec<(f64, f64)>);

/// Input-output data scaled to the unit hypercube: `z[k] = [(x - lo)/range..., (y - lo)/range]`,
/// with the ranges.
fn scaled(x: &Inputs<'_>, y: &[f64]) -> Result<Scaled> {
    check_data("X", x.data)?;
    check_data("y", y)?;
    if y.len() != x.rows() {
        return Err(Error::shape("y", format!("{} samples (rows of X)", x.rows()), y.len()));
    }
    if x.rows() < 2 {
        return Err(Error::TooShort { needed: 2, got: x.rows(), reason: "clustering needs samples".into() });
    }
    let mut ranges = input_ranges(x, "X")?;
    let (ylo, yhi) = y.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    // A constant target is a valid (if dull) clustering dimension: unit range.
    ranges.push(if yhi > ylo { (ylo, yhi) } else { (ylo, ylo + 1.0) });
    let d = x.n + 1;
    let mut z = vec![0.0; x.rows() * d];
    for k in 0..x.rows() {
        for (i, v) in x.row(k).iter().chain(std::iter::once(&y[k])).enumerate() {
            z[k * d + i] = (v - ranges[i].0) / (ranges[i].1 - ranges[i].0);
        }
    }
    Ok((z, ranges))
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum()
}

/// Subtractive clustering with cluster radius `radius` (in units of the data range, 0..1].
pub fn subtractive(x: &Inputs<'_>, y: &[f64], radius: f64, order: Order) -> Result<RuleBase> {
    if !(radius > 0.0 && radius <= 1.0) {
        return Err(Error::invalid("radius", radius, "must be in (0, 1] (a fraction of each variable's range)"));
    }
    if radius < 0.01 {
        return Err(Error::invalid("radius", radius, "must be at least 0.01 (smaller radii make one rule per sample)"));
    }
    let n = x.rows();
    if n > MAX_SUBTRACTIVE_SAMPLES {
        return Err(Error::ResourceLimit {
            what: "samples for subtractive clustering (cost N^2)".into(),
            requested: n,
            limit: MAX_SUBTRACTIVE_SAMPLES,
        });
    }
    let (z, ranges) = scaled(x, y)?;
    let d = x.n + 1;
    let alpha = 4.0 / (radius * radius);
    let rb = 1.5 * radius;
    let beta = 4.0 / (rb * rb);
    let mut pot: Vec<f64> = (0..n)
        .into_par_iter()
        .with_min_len(64)
        .map(|k| {
            let zk = &z[k * d..(k + 1) * d];
            (0..n).map(|j| (-alpha * dist2(zk, &z[j * d..(j + 1) * d])).exp()).sum()
        })
        .collect();
    let mut centres: Vec<usize> = Vec::new();
    let (mut first, _) = argmax(&pot);
    let p1 = pot[first];
    // Each pass either accepts a centre, or zeroes a candidate's potential: at most 2N passes.
    for _ in 0..2 * n {
        let (k, pk) = argmax(&pot);
        if !(pk > 0.0) {
            break;
        }
        let accept = if centres.is_empty() || pk > 0.5 * p1 {
            true
        } else if pk < 0.15 * p1 {
            break;
        } else {
            let dmin = centres.iter().map(|&c| dist2(&z[k * d..(k + 1) * d], &z[c * d..(c + 1) * d]).sqrt()).fold(f64::INFINITY, f64::min);
            dmin / radius + pk / p1 >= 1.0
        };
        if accept {
            centres.push(k);
            check_rule_count(centres.len(), x.n, order)?;
            let zk: Vec<f64> = z[k * d..(k + 1) * d].to_vec();
            pot.par_iter_mut().enumerate().with_min_len(256).for_each(|(j, p)| {
                *p -= pk * (-beta * dist2(&zk, &z[j * d..(j + 1) * d])).exp();
                if *p < 0.0 {
                    *p = 0.0;
                }
            });
        } else {
            pot[k] = 0.0;
        }
        first = k;
    }
    let _ = first;
    let mfs: Vec<Vec<[f64; 4]>> = (0..x.n)
        .map(|i| {
            let (lo, hi) = ranges[i];
            let sigma = (radius * (hi - lo) / 2.0).max(MIN_WIDTH_FRACTION * (hi - lo));
            centres.iter().map(|&k| [x.row(k)[i], sigma, 0.0, 0.0]).collect()
        })
        .collect();
    let rules = (0..centres.len()).map(|r| vec![r; x.n]).collect();
    Ok(RuleBase { kind: MfKind::Gaussian, mfs, rules })
}

fn argmax(v: &[f64]) -> (usize, f64) {
    let mut best = (0, f64::NEG_INFINITY);
    for (i, &p) in v.iter().enumerate() {
        if p > best.1 {
            best = (i, p);
        }
    }
    best
}

/// An FCM rule base with what the clustering did.
#[derive(Debug, Clone, PartialEq)]
pub struct FcmInit {
    pub base: RuleBase,
    pub iterations: usize,
    pub objective: f64,
    pub converged: bool,
    pub seed: u64,
}

/// Fuzzy c-means with `clusters` clusters and exponent `m > 1`.
// The arguments are MATLAB's genfis3 options one by one; a struct would only rename them.
#[allow(clippy::too_many_arguments)]
pub fn fcm(x: &Inputs<'_>, y: &[f64], clusters: usize, m: f64, max_iter: usize, tol: f64, seed: u64, order: Order) -> Result<FcmInit> {
    if clusters < 2 {
        return Err(Error::invalid("clusters", clusters, "at least 2 clusters"));
    }
    check_rule_count(clusters, x.n, order)?;
    if !(m > 1.0 && m <= 10.0) {
        return Err(Error::invalid("exponent", m, "must be in (1, 10]"));
    }
    if max_iter == 0 || max_iter > MAX_FCM_ITER {
        return Err(Error::invalid("max_iter", max_iter, "must be in 1..100000"));
    }
    if !(tol > 0.0 && tol < 1.0) {
        return Err(Error::invalid("tol", tol, "must be in (0, 1)"));
    }
    let n = x.rows();
    if n < clusters {
        return Err(Error::TooShort { needed: clusters, got: n, reason: "fuzzy c-means needs at least one sample per cluster".into() });
    }
    let (z, ranges) = scaled(x, y)?;
    let d = x.n + 1;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // u[k * c + j]: membership of sample k in cluster j, rows summing to 1.
    let mut u: Vec<f64> = (0..n * clusters).map(|_| rng.random_range(0.01..1.0)).collect();
    for k in 0..n {
        let s: f64 = u[k * clusters..(k + 1) * clusters].iter().sum();
        u[k * clusters..(k + 1) * clusters].iter_mut().for_each(|v| *v /= s);
    }
    let mut centres = vec![0.0; clusters * d];
    let mut prev = f64::INFINITY;
    let mut objective = f64::INFINITY;
    let mut iterations = 0;
    let mut converged = false;
    let expo = 2.0 / (m - 1.0);
    for it in 0..max_iter {
        iterations = it + 1;
        // Centres: c_j = sum_k u_kj^m z_k / sum_k u_kj^m.
        centres.iter_mut().for_each(|v| *v = 0.0);
        let mut den = vec![0.0; clusters];
        for k in 0..n {
            for j in 0..clusters {
                let w = u[k * clusters + j].powf(m);
                den[j] += w;
                for i in 0..d {
                    centres[j * d + i] += w * z[k * d + i];
                }
            }
        }
        for j in 0..clusters {
            for i in 0..d {
                centres[j * d + i] /= den[j].max(f64::MIN_POSITIVE);
            }
        }
        // Memberships: u_kj = 1 / sum_l (d_kj / d_kl)^(2/(m-1)); a sample on a centre belongs to it.
        objective = 0.0;
        for k in 0..n {
            let zk = &z[k * d..(k + 1) * d];
            let dk: Vec<f64> = (0..clusters).map(|j| dist2(zk, &centres[j * d..(j + 1) * d])).collect();
            for j in 0..clusters {
                objective += u[k * clusters + j].powf(m) * dk[j];
            }
            if let Some(j0) = dk.iter().position(|&v| v == 0.0) {
                for j in 0..clusters {
                    u[k * clusters + j] = if j == j0 { 1.0 } else { 0.0 };
                }
                continue;
            }
            for j in 0..clusters {
                let s: f64 = (0..clusters).map(|l| (dk[j] / dk[l]).powf(expo / 2.0)).sum();
                u[k * clusters + j] = 1.0 / s;
            }
        }
        if (prev - objective).abs() <= tol * objective.abs().max(f64::MIN_POSITIVE) {
            converged = true;
            break;
        }
        prev = objective;
    }
    let mfs: Vec<Vec<[f64; 4]>> = (0..x.n)
        .map(|i| {
            let (lo, hi) = ranges[i];
            let range = hi - lo;
            (0..clusters)
                .map(|j| {
                    let (mut num, mut den) = (0.0, 0.0);
                    for k in 0..n {
                        let w = u[k * clusters + j].powf(m);
                        let dz = z[k * d + i] - centres[j * d + i];
                        num += w * dz * dz;
                        den += w;
                    }
                    let s = if den > 0.0 { (num / den).sqrt() } else { 0.0 };
                    let sigma = (std::f64::consts::SQRT_2 * s * range).max(MIN_WIDTH_FRACTION * range);
                    [lo + centres[j * d + i] * range, sigma, 0.0, 0.0]
                })
                .collect()
        })
        .collect();
    let rules = (0..clusters).map(|r| vec![r; x.n]).collect();
    Ok(FcmInit { base: RuleBase { kind: MfKind::Gaussian, mfs, rules }, iterations, objective, converged, seed })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_counts_and_crossings() {
        let x: Vec<f64> = (0..50).flat_map(|k| [k as f64, (k * k) as f64]).collect();
        let xi = Inputs::new(&x, 2, "X").unwrap();
        let rb = grid(&xi, &[2, 3], MfKind::Gaussian, Order::First).unwrap();
        assert_eq!(rb.rules.len(), 6);
        assert_eq!(rb.rules[1], vec![0, 1]);
        let (c0, c1, s) = (rb.mfs[0][0][0], rb.mfs[0][1][0], rb.mfs[0][0][1]);
        let mid = 0.5 * (c0 + c1);
        assert!(((-(mid - c0).powi(2) / (s * s)).exp() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn rule_explosion_is_refused_with_its_count() {
        let x = vec![0.0; 12];
        let xi = Inputs::new(&x, 6, "X").unwrap();
        let e = grid(&xi, &[5; 6], MfKind::Gaussian, Order::First).unwrap_err();
        assert!(matches!(e, Error::ResourceLimit { requested: 15625, .. }), "{e:?}");
    }

    #[test]
    fn subtractive_finds_separated_clusters() {
        let mut x = Vec::new();
        let mut y = Vec::new();
        for k in 0..60 {
            let (cx, cy) = if k % 3 == 0 {
                (0.0, 0.0)
            } else if k % 3 == 1 {
                (5.0, 5.0)
            } else {
                (10.0, 0.0)
            };
            let e = (k as f64 * 0.37).sin() * 0.1;
            x.push(cx + e);
            y.push(cy - e);
        }
        let xi = Inputs::new(&x, 1, "X").unwrap();
        let rb = subtractive(&xi, &y, 0.3, Order::First).unwrap();
        assert_eq!(rb.rules.len(), 3);
        let f = fcm(&xi, &y, 3, 2.0, 200, 1e-9, 4, Order::First).unwrap();
        let mut cs: Vec<f64> = f.base.mfs[0].iter().map(|p| p[0]).collect();
        cs.sort_by(f64::total_cmp);
        for (c, t) in cs.iter().zip([0.0, 5.0, 10.0]) {
            assert!((c - t).abs() < 0.1, "{cs:?}");
        }
        assert_eq!(f.seed, 4);
    }
}
