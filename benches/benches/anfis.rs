//! Hybrid learning of a 3-input, 2-MF (8-rule) Gaussian network on 10 000 samples: one epoch and
//! a whole 100-epoch training; input selection over 10 candidates (SFS to 3 inputs).

use criterion::{criterion_group, criterion_main, Criterion};
use quadcore::anfis::{grid, select_inputs, train, Inputs, MfKind, Order, SelectMethod, SelectOptions, TrainOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn surface(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let x: Vec<f64> = (0..3 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let y = (0..n).map(|k| (2.0 * x[3 * k]).sin() * x[3 * k + 1].cos() + 0.5 * x[3 * k + 2] * x[3 * k + 2]).collect();
    (x, y)
}

fn bench_train(c: &mut Criterion) {
    let (x, y) = surface(10_000);
    let xi = Inputs::new(&x, 3, "X").unwrap();
    let rb = grid(&xi, &[2, 2, 2], MfKind::Gaussian, Order::First).unwrap();
    c.bench_function("anfis_one_epoch_8_rules_n10000", |b| {
        b.iter(|| train(&xi, &y, None, &rb, &TrainOptions { epochs: 1, ..Default::default() }).unwrap())
    });
    c.bench_function("anfis_100_epochs_8_rules_n10000", |b| {
        b.iter(|| train(&xi, &y, None, &rb, &TrainOptions { epochs: 100, ..Default::default() }).unwrap())
    });
}

fn bench_select(c: &mut Criterion) {
    let n = 10_000;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let u: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = 1.2 * y[k - 1] - 0.5 * y[k - 2] + u[k - 1].tanh();
    }
    // Candidates y(k-1..4), u(k-1..6) on the common rows t >= 6.
    let rows: Vec<f64> = (6..n)
        .flat_map(|t| (1..=4).map(move |l| (0, l, t)).chain((1..=6).map(move |l| (1, l, t))))
        .map(|(s, l, t)| if s == 0 { y[t - l] } else { u[t - l] })
        .collect();
    let target: Vec<f64> = y[6..].to_vec();
    let split = 7000;
    let xa = Inputs::new(&rows[..split * 10], 10, "X").unwrap();
    let xb = Inputs::new(&rows[split * 10..], 10, "X").unwrap();
    let o = SelectOptions {
        method: SelectMethod::Sfs,
        max_inputs: 3,
        mfs: 2,
        kind: MfKind::Gaussian,
        train: TrainOptions { epochs: 2, ..Default::default() },
    };
    c.bench_function("anfis_sfs_10_candidates_3_inputs_n10000", |b| {
        b.iter(|| select_inputs(&xa, &target[..split], &xb, &target[split..], &o).unwrap())
    });
}

criterion_group!(benches, bench_train, bench_select);
criterion_main!(benches);
