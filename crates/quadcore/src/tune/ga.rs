//! Real-coded genetic algorithm for bounded minimisation.
//!
//! Genes are reals inside `[lower_i, upper_i]` (a gene with `lower == upper` is fixed). One
//! generation: the `elitism` best individuals pass unchanged; the rest of the population is
//! bred from parents picked by `tournament`-size tournaments, recombined with probability
//! `crossover_rate` by SBX (Deb and Agrawal's simulated binary crossover, distribution index
//! `eta`) or BLX-alpha blend crossover, then mutated gene by gene with probability
//! `mutation_rate` (Gaussian with standard deviation `sigma (upper - lower)`, or Deb's
//! polynomial mutation), and clipped to the bounds.
//!
//! Infeasible candidates (the objective returns `None`, e.g. a gain set that destabilises the
//! loop) are rejected: any feasible candidate beats them in a tournament and they never enter
//! the history's best or mean. All randomness comes from one `ChaCha8Rng` seeded with `seed`,
//! drawn in a fixed order on one thread; fitness values are computed in parallel but collected
//! in population order, so an identical seed gives an identical result on any number of threads.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use crate::error::{Error, Result};

/// Recombination operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Crossover {
    /// Simulated binary crossover, distribution index `eta` > 0 (larger: children nearer the parents).
    Sbx { eta: f64 },
    /// BLX-alpha: each child gene uniform in `[min - alpha d, max + alpha d]`, `d = |p1 - p2|`.
    Blend { alpha: f64 },
}

/// Mutation operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mutation {
    /// Additive normal noise with standard deviation `sigma (upper - lower)`.
    Gaussian { sigma: f64 },
    /// Deb's polynomial mutation with distribution index `eta` > 0.
    Polynomial { eta: f64 },
}

/// Options of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct GaOptions {
    pub population: usize,
    /// Number of generations bred after the initial population.
    pub generations: usize,
    pub elitism: usize,
    pub tournament: usize,
    pub crossover: Crossover,
    pub crossover_rate: f64,
    pub mutation: Mutation,
    /// Per-gene mutation probability; None: `1 / n_genes`.
    pub mutation_rate: Option<f64>,
    pub seed: u64,
    /// Stop as soon as the best cost is <= this value.
    pub target: Option<f64>,
    /// Stop when the best cost has not improved for this many generations.
    pub stall_generations: Option<usize>,
    /// Individuals placed in the initial population (clipped to the bounds); the rest is uniform.
    pub initial: Vec<Vec<f64>>,
}

impl Default for GaOptions {
    fn default() -> Self {
        GaOptions {
            population: 25,
            generations: 20,
            elitism: 2,
            tournament: 3,
            crossover: Crossover::Sbx { eta: 15.0 },
            crossover_rate: 0.9,
            mutation: Mutation::Polynomial { eta: 20.0 },
            mutation_rate: None,
            seed: 0,
            target: None,
            stall_generations: None,
            initial: Vec::new(),
        }
    }
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// All `generations` were bred.
    MaxGenerations,
    /// The best cost reached `target`.
    TargetReached,
    /// No improvement for `stall_generations` generations.
    Stalled,
    /// The evaluator asked to stop (e.g. an interrupt); the result holds the best so far.
    Interrupted,
}

impl Termination {
    pub fn as_str(&self) -> &'static str {
        match self {
            Termination::MaxGenerations => "max_generations",
            Termination::TargetReached => "target_reached",
            Termination::Stalled => "stalled",
            Termination::Interrupted => "interrupted",
        }
    }
}

/// Statistics of one generation (generation 0 is the initial population).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Generation {
    pub generation: usize,
    /// Best and mean cost over the feasible individuals (None if there was none).
    pub best: Option<f64>,
    pub mean: Option<f64>,
    /// Mean over the free genes of the population's standard deviation divided by the gene's range.
    pub diversity: f64,
    pub feasible: usize,
}

/// Outcome of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct GaResult {
    pub best: Vec<f64>,
    pub best_cost: f64,
    pub history: Vec<Generation>,
    pub termination: Termination,
    pub evaluations: usize,
    pub seed: u64,
}

/// Largest population of a run.
pub const MAX_POPULATION: usize = 100_000;
/// Largest number of generations of a run.
pub const MAX_GENERATIONS: usize = 1_000_000;
/// Largest number of objective evaluations of a run, `population x (generations + 1)`.
pub const MAX_EVALUATIONS: usize = 100_000_000;

/// Box bounds of the genes.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl Bounds {
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Bounds> {
        if lower.is_empty() {
            return Err(Error::invalid("bounds", "empty", "at least one gene is needed"));
        }
        if lower.len() != upper.len() {
            return Err(Error::shape("upper bounds", lower.len(), upper.len()));
        }
        if lower.len() > 10_000 {
            return Err(Error::ResourceLimit { what: "genes".into(), requested: lower.len(), limit: 10_000 });
        }
        for (i, (l, u)) in lower.iter().zip(&upper).enumerate() {
            if !(l.is_finite() && u.is_finite()) {
                return Err(Error::NonFinite { channel: "bounds".into(), index: i, count: 1 });
            }
            if l > u {
                return Err(Error::invalid(&format!("bounds[{i}]"), format!("({l}, {u})"), "lower must be <= upper"));
            }
            // Mutation and crossover scale with the width: it must be a finite number.
            if !(u - l).is_finite() {
                return Err(Error::invalid(&format!("bounds[{i}]"), format!("({l}, {u})"), "the width upper - lower overflows"));
            }
        }
        Ok(Bounds { lower, upper })
    }

    pub fn len(&self) -> usize {
        self.lower.len()
    }

    pub fn is_empty(&self) -> bool {
        self.lower.is_empty()
    }

    fn clip(&self, x: &mut [f64]) {
        for (i, v) in x.iter_mut().enumerate() {
            // A child of parents near the float range can come out as inf - inf = NaN; it is
            // put at the centre of the box (clamp passes NaN through).
            *v = if v.is_nan() { self.lower[i] + 0.5 * (self.upper[i] - self.lower[i]) } else { v.clamp(self.lower[i], self.upper[i]) };
        }
    }
}

fn check_options(o: &GaOptions, bounds: &Bounds) -> Result<()> {
    if o.population < 2 {
        return Err(Error::invalid("population", o.population, "must be >= 2"));
    }
    if o.population > MAX_POPULATION {
        return Err(Error::ResourceLimit { what: "population".into(), requested: o.population, limit: MAX_POPULATION });
    }
    if o.generations > MAX_GENERATIONS {
        return Err(Error::ResourceLimit { what: "generations".into(), requested: o.generations, limit: MAX_GENERATIONS });
    }
    let evaluations = o.population.saturating_mul(o.generations.saturating_add(1));
    if evaluations > MAX_EVALUATIONS {
        return Err(Error::ResourceLimit {
            what: "evaluations (population x (generations + 1))".into(),
            requested: evaluations,
            limit: MAX_EVALUATIONS,
        });
    }

    if o.elitism >= o.population {
        return Err(Error::invalid("elitism", o.elitism, "must be < population"));
    }
    if o.tournament < 1 || o.tournament > o.population {
        return Err(Error::invalid("tournament", o.tournament, "must be in 1..=population"));
    }
    if !(0.0..=1.0).contains(&o.crossover_rate) {
        return Err(Error::invalid("crossover_rate", o.crossover_rate, "must be in [0, 1]"));
    }
    if let Some(m) = o.mutation_rate {
        if !(0.0..=1.0).contains(&m) {
            return Err(Error::invalid("mutation_rate", m, "must be in [0, 1]"));
        }
    }
    match o.crossover {
        Crossover::Sbx { eta } if !(eta.is_finite() && eta > 0.0) => {
            return Err(Error::invalid("crossover eta", eta, "must be finite and > 0"))
        }
        Crossover::Blend { alpha } if !(alpha.is_finite() && alpha >= 0.0) => {
            return Err(Error::invalid("blend alpha", alpha, "must be finite and >= 0"))
        }
        _ => {}
    }
    match o.mutation {
        Mutation::Gaussian { sigma } if !(sigma.is_finite() && sigma > 0.0) => {
            return Err(Error::invalid("mutation sigma", sigma, "must be finite and > 0"))
        }
        Mutation::Polynomial { eta } if !(eta.is_finite() && eta > 0.0) => {
            return Err(Error::invalid("mutation eta", eta, "must be finite and > 0"))
        }
        _ => {}
    }
    if let Some(t) = o.target {
        if !t.is_finite() {
            return Err(Error::invalid("target", t, "must be finite"));
        }
    }
    if o.initial.len() > o.population {
        return Err(Error::invalid("initial", o.initial.len(), "more initial individuals than the population"));
    }
    for (i, x) in o.initial.iter().enumerate() {
        if x.len() != bounds.len() {
            return Err(Error::shape(&format!("initial[{i}]"), bounds.len(), x.len()));
        }
        crate::error::check_finite(&format!("initial[{i}]"), x)?;
    }
    Ok(())
}

/// Sort key: feasible before infeasible, then by cost.
fn better(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (Some(x), Some(y)) => x < y,
        (Some(_), None) => true,
        _ => false,
    }
}

fn order(cost: &[Option<f64>]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..cost.len()).collect();
    idx.sort_by(|&i, &j| match (cost[i], cost[j]) {
        (Some(x), Some(y)) => x.total_cmp(&y).then(i.cmp(&j)),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => i.cmp(&j),
    });
    idx
}

fn stats(generation: usize, pop: &[Vec<f64>], cost: &[Option<f64>], bounds: &Bounds) -> Generation {
    let feas: Vec<f64> = cost.iter().flatten().copied().collect();
    let best = feas.iter().copied().fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.min(v))));
    // Summed as v / n so that costs near the float range do not overflow the mean.
    let mean = (!feas.is_empty()).then(|| feas.iter().map(|v| v / feas.len() as f64).sum::<f64>());
    let n = pop.len() as f64;
    let mut div = 0.0;
    let mut free = 0usize;
    for g in 0..bounds.len() {
        let range = bounds.upper[g] - bounds.lower[g];
        if range <= 0.0 {
            continue;
        }
        free += 1;
        // Scaled by the range before squaring: genes near the float range stay finite.
        let m = pop.iter().map(|x| x[g] / n).sum::<f64>();
        let v = pop.iter().map(|x| ((x[g] - m) / range).powi(2)).sum::<f64>() / n;
        div += v.sqrt();
    }
    Generation { generation, best, mean, diversity: if free > 0 { div / free as f64 } else { 0.0 }, feasible: feas.len() }
}

fn tournament(rng: &mut ChaCha8Rng, cost: &[Option<f64>], k: usize) -> usize {
    let mut w = rng.random_range(0..cost.len());
    for _ in 1..k {
        let c = rng.random_range(0..cost.len());
        if better(cost[c], cost[w]) {
            w = c;
        }
    }
    w
}

fn crossover(rng: &mut ChaCha8Rng, op: Crossover, p1: &[f64], p2: &[f64], bounds: &Bounds) -> (Vec<f64>, Vec<f64>) {
    let mut c1 = p1.to_vec();
    let mut c2 = p2.to_vec();
    for g in 0..p1.len() {
        match op {
            Crossover::Sbx { eta } => {
                // SBX spread factor beta from u ~ U(0,1): beta = (2u)^(1/(eta+1)) for u <= 1/2,
                // (1 / (2 (1 - u)))^(1/(eta+1)) otherwise; children 0.5 ((1 +- beta) p1 + (1 -+ beta) p2).
                let u: f64 = rng.random();
                let swap: bool = rng.random();
                if (p1[g] - p2[g]).abs() < 1e-14 || swap {
                    continue;
                }
                let e = 1.0 / (eta + 1.0);
                let beta = if u <= 0.5 { (2.0 * u).powf(e) } else { (1.0 / (2.0 * (1.0 - u))).powf(e) };
                c1[g] = 0.5 * ((1.0 + beta) * p1[g] + (1.0 - beta) * p2[g]);
                c2[g] = 0.5 * ((1.0 - beta) * p1[g] + (1.0 + beta) * p2[g]);
            }
            Crossover::Blend { alpha } => {
                let lo = p1[g].min(p2[g]);
                let hi = p1[g].max(p2[g]);
                let d = hi - lo;
                let (a, b) = (lo - alpha * d, hi + alpha * d);
                let u1: f64 = rng.random();
                let u2: f64 = rng.random();
                c1[g] = a + u1 * (b - a);
                c2[g] = a + u2 * (b - a);
            }
        }
    }
    bounds.clip(&mut c1);
    bounds.clip(&mut c2);
    (c1, c2)
}

fn mutate(rng: &mut ChaCha8Rng, op: Mutation, rate: f64, x: &mut [f64], bounds: &Bounds, normal: &Normal<f64>) {
    for g in 0..x.len() {
        let range = bounds.upper[g] - bounds.lower[g];
        let u: f64 = rng.random();
        if u >= rate || range <= 0.0 {
            continue;
        }
        match op {
            Mutation::Gaussian { sigma } => x[g] += sigma * range * normal.sample(rng),
            Mutation::Polynomial { eta } => {
                // delta = (2v)^(1/(eta+1)) - 1 for v < 1/2, 1 - (2 (1 - v))^(1/(eta+1)) otherwise.
                let v: f64 = rng.random();
                let e = 1.0 / (eta + 1.0);
                let delta = if v < 0.5 { (2.0 * v).powf(e) - 1.0 } else { 1.0 - (2.0 * (1.0 - v)).powf(e) };
                x[g] += delta * range;
            }
        }
    }
    bounds.clip(x);
}

/// Minimises with a batch evaluator: `eval(population)` returns one cost per individual
/// (`None`: infeasible), or `Ok(None)` to stop the run ([`Termination::Interrupted`]).
pub fn minimize_with<E>(mut eval: E, bounds: &Bounds, opts: &GaOptions) -> Result<GaResult>
where
    E: FnMut(&[Vec<f64>]) -> Result<Option<Vec<Option<f64>>>>,
{
    check_options(opts, bounds)?;
    let n = bounds.len();
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let normal = Normal::new(0.0, 1.0).map_err(|e| Error::invalid("normal", e, "distribution"))?;
    let rate = opts.mutation_rate.unwrap_or(1.0 / n as f64);
    let mut pop: Vec<Vec<f64>> = Vec::with_capacity(opts.population);
    for x in &opts.initial {
        let mut x = x.clone();
        bounds.clip(&mut x);
        pop.push(x);
    }
    while pop.len() < opts.population {
        let x: Vec<f64> = (0..n)
            .map(|g| {
                let u: f64 = rng.random();
                bounds.lower[g] + u * (bounds.upper[g] - bounds.lower[g])
            })
            .collect();
        pop.push(x);
    }
    let check_len = |c: &Vec<Option<f64>>, want: usize| -> Result<()> {
        if c.len() != want {
            return Err(Error::shape("objective values", want, c.len()));
        }
        Ok(())
    };
    let sanitize = |c: Vec<Option<f64>>| -> Vec<Option<f64>> { c.into_iter().map(|v| v.filter(|x| x.is_finite())).collect() };
    let mut evaluations = 0usize;
    let mut cost = match eval(&pop)? {
        Some(c) => {
            check_len(&c, pop.len())?;
            sanitize(c)
        }
        None => {
            return Err(Error::NoConvergence {
                what: "genetic algorithm".into(),
                reason: "interrupted before the initial population was evaluated".into(),
            })
        }
    };
    evaluations += pop.len();
    let mut history = vec![stats(0, &pop, &cost, bounds)];
    let mut best_ever = history[0].best;
    let mut stall = 0usize;
    let mut termination = Termination::MaxGenerations;
    let reached = |b: Option<f64>| matches!((b, opts.target), (Some(b), Some(t)) if b <= t);
    if reached(best_ever) {
        termination = Termination::TargetReached;
    } else {
        for generation in 1..=opts.generations {
            let idx = order(&cost);
            let mut next: Vec<Vec<f64>> = idx[..opts.elitism].iter().map(|&i| pop[i].clone()).collect();
            let elite_cost: Vec<Option<f64>> = idx[..opts.elitism].iter().map(|&i| cost[i]).collect();
            while next.len() < opts.population {
                let a = tournament(&mut rng, &cost, opts.tournament);
                let b = tournament(&mut rng, &cost, opts.tournament);
                let u: f64 = rng.random();
                let (mut c1, mut c2) = if u < opts.crossover_rate {
                    crossover(&mut rng, opts.crossover, &pop[a], &pop[b], bounds)
                } else {
                    (pop[a].clone(), pop[b].clone())
                };
                mutate(&mut rng, opts.mutation, rate, &mut c1, bounds, &normal);
                mutate(&mut rng, opts.mutation, rate, &mut c2, bounds, &normal);
                next.push(c1);
                if next.len() < opts.population {
                    next.push(c2);
                }
            }
            let children = &next[opts.elitism..];
            let child_cost = match eval(children)? {
                Some(c) => {
                    check_len(&c, children.len())?;
                    sanitize(c)
                }
                None => {
                    termination = Termination::Interrupted;
                    break;
                }
            };
            evaluations += children.len();
            pop = next;
            cost = elite_cost.into_iter().chain(child_cost).collect();
            let s = stats(generation, &pop, &cost, bounds);
            history.push(s);
            let improved = match (s.best, best_ever) {
                (Some(b), Some(e)) => b < e - 1e-12 * e.abs(),
                (Some(_), None) => true,
                _ => false,
            };
            if improved {
                stall = 0;
            } else {
                stall += 1;
            }
            if better(s.best, best_ever) {
                best_ever = s.best;
            }
            if reached(best_ever) {
                termination = Termination::TargetReached;
                break;
            }
            if opts.stall_generations.is_some_and(|m| stall >= m) {
                termination = Termination::Stalled;
                break;
            }
        }
    }
    let idx = order(&cost);
    let i = idx[0];
    match cost[i] {
        Some(c) => Ok(GaResult { best: pop[i].clone(), best_cost: c, history, termination, evaluations, seed: opts.seed }),
        None => Err(Error::NoConvergence {
            what: "genetic algorithm".into(),
            reason: format!("no feasible candidate in {evaluations} evaluations; widen or move the bounds"),
        }),
    }
}

/// Minimises `f` over the bounds, evaluating each generation in parallel with rayon.
pub fn minimize<F>(f: F, bounds: &Bounds, opts: &GaOptions) -> Result<GaResult>
where
    F: Fn(&[f64]) -> Option<f64> + Sync,
{
    minimize_with(|pop: &[Vec<f64>]| Ok(Some(pop.par_iter().map(|x| f(x)).collect())), bounds, opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(x: &[f64]) -> Option<f64> {
        Some(x.iter().map(|v| (v - 0.5) * (v - 0.5)).sum())
    }

    fn rastrigin(x: &[f64]) -> Option<f64> {
        // f = 10 n + sum (x^2 - 10 cos 2 pi x), global minimum 0 at x = 0.
        Some(10.0 * x.len() as f64 + x.iter().map(|v| v * v - 10.0 * (2.0 * std::f64::consts::PI * v).cos()).sum::<f64>())
    }

    #[test]
    fn sphere_converges_to_its_centre() {
        let b = Bounds::new(vec![-5.0; 4], vec![5.0; 4]).unwrap();
        let o = GaOptions { population: 60, generations: 150, seed: 7, ..Default::default() };
        let r = minimize(sphere, &b, &o).unwrap();
        for v in &r.best {
            assert!((v - 0.5).abs() < 0.02, "{:?}", r.best);
        }
        assert_eq!(r.termination, Termination::MaxGenerations);
        assert_eq!(r.history.len(), 151);
        assert_eq!(r.evaluations, 60 + 150 * 58);
        // Elitism: the best never gets worse.
        for w in r.history.windows(2) {
            assert!(w[1].best.unwrap() <= w[0].best.unwrap());
        }
        assert!(r.history.last().unwrap().diversity < r.history[0].diversity);
    }

    #[test]
    fn rastrigin_finds_the_global_basin() {
        let b = Bounds::new(vec![-5.12; 2], vec![5.12; 2]).unwrap();
        for crossover in [Crossover::Sbx { eta: 10.0 }, Crossover::Blend { alpha: 0.5 }] {
            let o = GaOptions {
                population: 80,
                generations: 150,
                seed: 3,
                crossover,
                mutation: Mutation::Gaussian { sigma: 0.05 },
                mutation_rate: Some(0.3),
                ..Default::default()
            };
            let r = minimize(rastrigin, &b, &o).unwrap();
            assert!(r.best_cost < 0.05, "{crossover:?}: {:?} {}", r.best, r.best_cost);
        }
    }

    #[test]
    fn bounded_optimum_sits_on_the_bound() {
        // min (x - 3)^2 on [-1, 2] is at x = 2; the fixed gene stays at its value.
        let b = Bounds::new(vec![-1.0, 4.0], vec![2.0, 4.0]).unwrap();
        let o = GaOptions { population: 20, generations: 40, seed: 1, ..Default::default() };
        let r = minimize(|x| Some((x[0] - 3.0).powi(2) + x[1]), &b, &o).unwrap();
        assert!((r.best[0] - 2.0).abs() < 1e-3);
        assert_eq!(r.best[1], 4.0);
    }

    #[test]
    fn identical_seed_identical_result_and_infeasible_rejected() {
        let b = Bounds::new(vec![-2.0; 3], vec![2.0; 3]).unwrap();
        // Infeasible half-space x0 < 0.
        let f = |x: &[f64]| if x[0] < 0.0 { None } else { sphere(x) };
        let o = GaOptions { population: 30, generations: 25, seed: 11, ..Default::default() };
        let r1 = minimize(f, &b, &o).unwrap();
        let r2 = minimize(f, &b, &o).unwrap();
        assert_eq!(r1, r2);
        assert!(r1.best[0] >= 0.0);
        let r3 = minimize(f, &b, &GaOptions { seed: 12, ..o.clone() }).unwrap();
        assert_ne!(r1.best, r3.best);
        // Sequential batch evaluation gives the same numbers as the parallel path.
        let r4 = minimize_with(|p: &[Vec<f64>]| Ok(Some(p.iter().map(|x| f(x)).collect())), &b, &o).unwrap();
        assert_eq!(r1, r4);
    }

    #[test]
    fn terminations() {
        let b = Bounds::new(vec![-1.0; 2], vec![1.0; 2]).unwrap();
        let o = GaOptions { target: Some(1.0), ..Default::default() };
        assert_eq!(minimize(sphere, &b, &o).unwrap().termination, Termination::TargetReached);
        let o = GaOptions { stall_generations: Some(3), generations: 1000, ..Default::default() };
        let r = minimize(|_| Some(1.0), &b, &o).unwrap();
        assert_eq!(r.termination, Termination::Stalled);
        assert_eq!(r.history.len(), 4);
        let mut calls = 0;
        let r = minimize_with(
            |p: &[Vec<f64>]| {
                calls += 1;
                Ok(if calls > 2 { None } else { Some(p.iter().map(|x| sphere(x)).collect()) })
            },
            &b,
            &GaOptions::default(),
        )
        .unwrap();
        assert_eq!(r.termination, Termination::Interrupted);
        assert_eq!(r.history.len(), 2);
    }

    #[test]
    fn bad_inputs() {
        assert!(matches!(Bounds::new(vec![], vec![]), Err(Error::InvalidParameter { .. })));
        assert!(matches!(Bounds::new(vec![1.0], vec![0.0]), Err(Error::InvalidParameter { .. })));
        assert!(matches!(Bounds::new(vec![f64::NAN], vec![0.0]), Err(Error::NonFinite { .. })));
        assert!(matches!(Bounds::new(vec![0.0], vec![0.0, 1.0]), Err(Error::Shape { .. })));
        let b = Bounds::new(vec![0.0], vec![1.0]).unwrap();
        for o in [
            GaOptions { population: 0, ..Default::default() },
            GaOptions { elitism: 25, ..Default::default() },
            GaOptions { tournament: 0, ..Default::default() },
            GaOptions { crossover_rate: 1.5, ..Default::default() },
            GaOptions { mutation: Mutation::Gaussian { sigma: -1.0 }, ..Default::default() },
        ] {
            assert!(matches!(minimize(sphere, &b, &o), Err(Error::InvalidParameter { .. })), "{o:?}");
        }
        assert!(matches!(minimize(|_| None, &b, &GaOptions::default()), Err(Error::NoConvergence { .. })));
        let o = GaOptions { initial: vec![vec![0.0, 1.0]], ..Default::default() };
        assert!(matches!(minimize(sphere, &b, &o), Err(Error::Shape { .. })));
    }

    mod fuzz {
        use super::*;
        use proptest::prelude::*;

        fn extreme() -> impl Strategy<Value = f64> {
            prop_oneof![
                6 => -10.0f64..10.0,
                1 => Just(f64::NAN),
                1 => Just(f64::INFINITY),
                1 => Just(1e300),
                1 => Just(-1e300),
            ]
        }

        fn size() -> impl Strategy<Value = usize> {
            prop_oneof![6 => 0usize..12, 1 => Just(MAX_POPULATION + 1), 1 => Just(usize::MAX), 1 => Just(10_000_000)]
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(300))]
            /// Inverted or non-finite bounds and oversized runs are refused; a run that returns
            /// has a finite best inside the box; no panic.
            #[test]
            fn minimize_never_panics(lower in proptest::collection::vec(extreme(), 1..4), width in proptest::collection::vec(extreme(), 4),
                                     population in size(), generations in size(), scale in extreme(), seed in any::<u64>()) {
                let upper: Vec<f64> = lower.iter().zip(&width).map(|(l, w)| l + w).collect();
                let o = GaOptions { population, generations, seed, ..Default::default() };
                let f = |x: &[f64]| {
                    let c = scale * x.iter().map(|v| v * v).sum::<f64>();
                    c.is_finite().then_some(c)
                };
                let out = Bounds::new(lower.clone(), upper.clone()).and_then(|b| minimize(f, &b, &o));
                let bad_bounds = lower.iter().zip(&upper).any(|(l, u)| !(l.is_finite() && u.is_finite() && l <= u && (u - l).is_finite()));
                let bad_size = !(2..=MAX_POPULATION).contains(&population) || generations > MAX_GENERATIONS
                    || population.saturating_mul(generations.saturating_add(1)) > MAX_EVALUATIONS;
                if bad_bounds || bad_size {
                    prop_assert!(out.is_err());
                }
                if let Ok(r) = out {
                    prop_assert!(r.best_cost.is_finite());
                    for (i, x) in r.best.iter().enumerate() {
                        prop_assert!(x.is_finite() && *x >= lower[i] && *x <= upper[i]);
                    }
                    for g in &r.history {
                        prop_assert!(g.diversity.is_finite());
                        prop_assert!(g.mean.is_none_or(|m| m.is_finite()) && g.best.is_none_or(|m| m.is_finite()));
                    }
                }
            }
        }
    }
}
