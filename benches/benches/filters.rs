//! Criterion benches of the attitude filters (array forms).

use criterion::{criterion_group, criterion_main, Criterion};
use quadcore::filters::{self, ComplementaryOptions, EkfOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Gyro [rad/s], accelerometer [g] and magnetometer samples, one row each.
type Imu = (Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<[f64; 3]>);

fn imu(n: usize, seed: u64) -> Imu {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut g = Vec::with_capacity(n);
    let mut a = Vec::with_capacity(n);
    let mut m = Vec::with_capacity(n);
    for _ in 0..n {
        g.push([rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1)]);
        a.push([rng.random_range(-0.05..0.05), rng.random_range(-0.05..0.05), 1.0 + rng.random_range(-0.05..0.05)]);
        m.push([0.4 + rng.random_range(-0.01..0.01), rng.random_range(-0.01..0.01), -0.9]);
    }
    (g, a, m)
}

fn bench(c: &mut Criterion) {
    let (g, a, m) = imu(1_000_000, 1);
    let _ = &m;
    c.bench_function("complementary_n1000000", |b| {
        b.iter(|| filters::complementary(&g, &a, 0.004, 0.973, &ComplementaryOptions::default()).unwrap())
    });
    let (g, a, m) = (&g[..100_000], &a[..100_000], &m[..100_000]);
    c.bench_function("ekf_imu_n100000", |b| {
        b.iter(|| filters::run(&mut filters::Ekf::new(0.004, None, EkfOptions::default()).unwrap(), g, a, None).unwrap())
    });
    c.bench_function("ekf_marg_n100000", |b| {
        b.iter(|| filters::run(&mut filters::Ekf::new(0.004, None, EkfOptions::default()).unwrap(), g, a, Some(m)).unwrap())
    });
    c.bench_function("mahony_imu_n100000", |b| {
        b.iter(|| filters::run(&mut filters::Mahony::new(0.004, 1.0, 0.3, None).unwrap(), g, a, None).unwrap())
    });
    c.bench_function("madgwick_imu_n100000", |b| {
        b.iter(|| filters::run(&mut filters::Madgwick::new(0.004, 0.1, None).unwrap(), g, a, None).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
