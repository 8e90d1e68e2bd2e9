//! Prediction-error fits (ARMAX, OE, BJ) and the ARMAX structure sweep on N = 10 000.

use criterion::{criterion_group, criterion_main, Criterion};
use quadcore::ident::pem::pem_sweep;
use quadcore::ident::{pem, PemOptions, PolyStructure, Record};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `A y = B u + C e` with A = 1 - 1.5 q^-1 + 0.7 q^-2 - 0.1 q^-3, B = q^-1 + 0.5 q^-2 + 0.2 q^-3,
/// C = 1 - 0.5 q^-1 + 0.2 q^-2 + 0.1 q^-3, a +-1 input and uniform noise (seeded).
fn armax_data(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let u: Vec<f64> = (0..n).map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 }).collect();
    let e: Vec<f64> = (0..n).map(|_| 0.3 * rng.random_range(-1.7..1.7)).collect();
    let (a, b, c) = ([-1.5, 0.7, -0.1], [1.0, 0.5, 0.2], [-0.5, 0.2, 0.1]);
    let mut y = vec![0.0; n];
    for t in 0..n {
        let mut v = e[t];
        for k in 0..3 {
            if t > k {
                v += -a[k] * y[t - 1 - k] + b[k] * u[t - 1 - k] + c[k] * e[t - 1 - k];
            }
        }
        y[t] = v;
    }
    (y, u)
}

fn bench_fits(c: &mut Criterion) {
    let (y, u) = armax_data(10_000, 1);
    let rec = [Record::new(&y, vec![&u])];
    let opts = PemOptions::default();
    let mut g = c.benchmark_group("pem_n10000");
    g.bench_function("armax_3_3_3_1", |b| b.iter(|| pem(&rec, &PolyStructure::armax(3, vec![3], 3, vec![1]), None, &opts).unwrap()));
    g.bench_function("oe_3_3_1", |b| b.iter(|| pem(&rec, &PolyStructure::oe(vec![3], vec![3], vec![1]), None, &opts).unwrap()));
    g.bench_function("bj_3_2_2_3_1", |b| b.iter(|| pem(&rec, &PolyStructure::bj(vec![3], 2, 2, vec![3], vec![1]), None, &opts).unwrap()));
    g.finish();
}

fn bench_sweep(c: &mut Criterion) {
    let (y, u) = armax_data(10_000, 2);
    let rec = [Record::new(&y, vec![&u])];
    // na 1..5 x nb 1..5 x nc 1..4 x nk 1 = 100 structures.
    let mut grid = Vec::new();
    for na in 1..=5 {
        for nb in 1..=5 {
            for nc in 1..=4 {
                grid.push((na, nb, nc, 0, 0, 1));
            }
        }
    }
    let mut g = c.benchmark_group("pem_sweep");
    g.sample_size(10);
    g.bench_function("armax_100_structures_n10000", |b| b.iter(|| pem_sweep(&rec, &grid, None, &PemOptions::default()).unwrap()));
    g.finish();
}

criterion_group!(benches, bench_fits, bench_sweep);
criterion_main!(benches);
