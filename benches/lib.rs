//! Shared fixtures of the Criterion benches.

use quadcore::ident::simulate;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A PRBS-like +-1 input and the ARX10105 response with white equation noise; known truth.
pub fn arx10105_data(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let (a, b) = quadcore::sim::thesis_arx10105();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut u = Vec::with_capacity(n);
    let mut level = 1.0;
    for _ in 0..n {
        if rng.random_bool(0.125) {
            level = -level;
        }
        u.push(20.0 * level);
    }
    let x = simulate(&a, &[b], &[&u], &[]).expect("stable model");
    let y = x.iter().map(|v| v + rng.random_range(-0.05..0.05)).collect();
    (y, u)
}
