//! 200 records of 20 000 samples of a fourth-order system whose poles vary a few per cent from
//! record to record, ARX(4,4,1) fitted on each, with 1 and 2 workers side by side.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use quadcore::batch::arx_many;
use quadcore::ident::arx::ArxOptions;
use quadcore::ident::{Record, Structure};
use rand::{Rng, SeedableRng};

/// `A(q) y = B(q) u + e` with poles `r1 e^{+-j 0.3}`, `r2 e^{+-j 1.1}`; `r1`, `r2` vary by up
/// to 3 % from record to record.
fn fleet(n_rec: usize, n: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    (0..n_rec)
        .map(|_| {
            let s: f64 = 1.0 - 0.03 * rng.random::<f64>();
            let (r1, r2) = (0.9 * s, 0.7 * s);
            let p1 = [1.0, -2.0 * r1 * f64::cos(0.3), r1 * r1];
            let p2 = [1.0, -2.0 * r2 * f64::cos(1.1), r2 * r2];
            let mut a = [0.0; 5];
            for i in 0..3 {
                for j in 0..3 {
                    a[i + j] += p1[i] * p2[j];
                }
            }
            let b = [0.0, 0.5, 0.3, -0.1, 0.05];
            let u: Vec<f64> = (0..n).map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 }).collect();
            let mut y = vec![0.0; n];
            for t in 0..n {
                let mut v = 0.01 * (rng.random::<f64>() - 0.5);
                for k in 1..5 {
                    if t >= k {
                        v += b[k] * u[t - k] - a[k] * y[t - k];
                    }
                }
                y[t] = v;
            }
            (y, u)
        })
        .collect()
}

fn bench_batch(c: &mut Criterion) {
    let data = fleet(200, 20_000);
    let sets: Vec<Vec<Record<'_>>> = data.iter().map(|(y, u)| vec![Record::new(y, vec![u.as_slice()])]).collect();
    let s = Structure::siso(4, 4, 1);
    let opts = ArxOptions::default();
    let mut g = c.benchmark_group("batch_arx_4_4_1_200x20000");
    g.sample_size(10);
    for w in [1usize, 2] {
        g.bench_with_input(BenchmarkId::new("workers", w), &w, |b, &w| b.iter(|| arx_many(&sets, &s, &opts, w).unwrap()));
    }
    g.finish();
}

criterion_group!(benches, bench_batch);
criterion_main!(benches);
