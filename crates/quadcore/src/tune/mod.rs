//! GA tuning of the cascade and of state feedback on an identified plant (THESIS §9).
//!
//! Owns: closed-loop simulation of a polynomial plant ([`cascade`]), response metrics ([`metrics`]),
//! the real-coded GA ([`ga`]) and the tuning that combines them. Leaves to others: the models
//! ([`crate::ident`]), the PID element ([`crate::sim::Pid`]); LQR and Bryson's rule live in the
//! Python layer (Riccati equations by scipy).
//!
//! The chromosome is (C1 Kp, C2 Kp, C2 Ki, C2 Kd) for the cascade (the thesis' option 2) or
//! (k1, k2) for state feedback; the fitness is the chosen criterion of the angle error plus
//! (cascade only) that of the rate error, THESIS §9: `F = ITAE_C1 + ITAE_C2`. Candidates that
//! do not stabilise the loop are rejected ([`ClosedLoopObjective::evaluate`] returns None).
//! Fitness is evaluated across the population in parallel.

pub mod cascade;
pub mod ga;
pub mod metrics;

use crate::error::{Error, Result};
use cascade::{closed_loop_radius, ClosedLoopObjective, Controller};
use ga::{minimize, Bounds, GaOptions, GaResult};

/// A tuned controller with the GA run that found it.
#[derive(Debug, Clone)]
pub struct Tuned {
    pub controller: Controller,
    pub ga: GaResult,
    pub max_pole_radius: f64,
}

/// Runs the GA on the built-in closed-loop objective. If no candidate in the bounds stabilises
/// the loop, fails with [`Error::UnstableSimulation`].
pub fn tune(objective: &ClosedLoopObjective, bounds: &Bounds, opts: &GaOptions) -> Result<Tuned> {
    if bounds.len() != objective.chromosome.n_genes() {
        return Err(Error::shape("bounds (genes)", objective.chromosome.n_genes(), bounds.len()));
    }
    let ga = match minimize(|x| objective.evaluate(x), bounds, opts) {
        Ok(r) => r,
        Err(Error::NoConvergence { reason, .. }) => {
            // Report the radius of the centre of the box for orientation.
            let mid: Vec<f64> = bounds.lower.iter().zip(&bounds.upper).map(|(l, u)| 0.5 * (l + u)).collect();
            let radius = objective
                .chromosome
                .controller(&mid)
                .and_then(|c| closed_loop_radius(&objective.plant, &c, &objective.opts))
                .unwrap_or(f64::NAN);
            return Err(Error::UnstableSimulation {
                reason: format!("no candidate stabilised the closed loop ({reason})"),
                max_pole_radius: radius,
            });
        }
        Err(e) => return Err(e),
    };
    let controller = objective.chromosome.controller(&ga.best)?;
    let max_pole_radius = closed_loop_radius(&objective.plant, &controller, &objective.opts)?;
    Ok(Tuned { controller, ga, max_pole_radius })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::thesis_arx10105;
    use crate::tune::cascade::{reference, Chromosome, LoopOptions, Plant, ReferenceShape};
    use crate::tune::metrics::Cost;

    fn objective(ch: Chromosome) -> ClosedLoopObjective {
        let (a, b) = thesis_arx10105();
        let plant = Plant::new(&a, &b, 0.004, None).unwrap();
        let r = reference(ReferenceShape::Square { amplitude: 20.0, period: 5.0 }, 2500, 0.004).unwrap();
        ClosedLoopObjective::new(plant, LoopOptions::default(), r, None, Cost::Itae, ch).unwrap()
    }

    #[test]
    fn ga_beats_the_identification_gains_and_is_reproducible() {
        let obj = objective(Chromosome::Cascade);
        let j_id = obj.evaluate(&[5.0, 1.3, 0.01, 0.025]).unwrap();
        let b = Bounds::new(vec![0.5, 0.05, 0.0, 0.0], vec![10.0, 3.0, 1.0, 0.1]).unwrap();
        let o = GaOptions { population: 25, generations: 20, seed: 5, ..Default::default() };
        let t1 = tune(&obj, &b, &o).unwrap();
        let t2 = tune(&obj, &b, &o).unwrap();
        assert_eq!(t1.ga, t2.ga);
        assert!(t1.ga.best_cost < j_id, "{} vs {}", t1.ga.best_cost, j_id);
        assert!(t1.max_pole_radius < 1.0);
    }

    #[test]
    fn no_stabilising_candidate_is_a_typed_error() {
        let obj = objective(Chromosome::StateFeedback);
        // Negative rate feedback of this size destabilises every candidate.
        let b = Bounds::new(vec![50.0, -40.0], vec![60.0, -30.0]).unwrap();
        let o = GaOptions { population: 10, generations: 2, ..Default::default() };
        assert!(matches!(tune(&obj, &b, &o), Err(Error::UnstableSimulation { .. })));
        let b3 = Bounds::new(vec![0.0; 3], vec![1.0; 3]).unwrap();
        assert!(matches!(tune(&obj, &b3, &o), Err(Error::Shape { .. })));
    }
}
