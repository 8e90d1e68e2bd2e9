//! Criterion benches of the calibration fits.

use criterion::{criterion_group, criterion_main, Criterion};
use quadcore::calib::{self, AccelOptions, MagOptions};
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn unit(rng: &mut ChaCha8Rng) -> [f64; 3] {
    loop {
        let v: [f64; 3] = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if n > 0.1 && n <= 1.0 {
            return [v[0] / n, v[1] / n, v[2] / n];
        }
    }
}

fn bench(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // Ellipsoid semi-axes of the QMC5883L recording, hard iron ~ (6200, 240, 3500) counts.
    let pts: Vec<[f64; 3]> = (0..10_000)
        .map(|_| {
            let u = unit(&mut rng);
            [6200.0 + 1090.0 * u[0] + 30.0 * u[1], 240.0 + 720.0 * u[1], 3500.0 + 1600.0 * u[2] + rng.random_range(-3.0..3.0)]
        })
        .collect();
    c.bench_function("magnetometer_fit_n10000", |b| b.iter(|| calib::magnetometer(&pts, &MagOptions::default()).unwrap()));
    c.bench_function("magnetometer_algebraic_n10000", |b| {
        b.iter(|| calib::magnetometer(&pts, &MagOptions { refine: false, ..Default::default() }).unwrap())
    });
    let means: Vec<[f64; 3]> = (0..24)
        .map(|_| {
            let u = unit(&mut rng);
            [0.01 + u[0] / 1.006, -0.005 + u[1] / 0.997, 0.013 + u[2] / 0.994]
        })
        .collect();
    c.bench_function("accelerometer_9_m24", |b| b.iter(|| calib::accelerometer(&means, &AccelOptions::default()).unwrap()));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
