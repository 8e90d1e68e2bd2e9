use criterion::{criterion_group, criterion_main, Criterion};
use quadcore::vibration::{strength_interleaved, welch, Average, SegmentOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn noise(n: usize, seed: u64) -> Vec<f64> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|i| (i as f64 * 0.37).sin() + r.random::<f64>() - 0.5).collect()
}

fn bench_welch(c: &mut Criterion) {
    // 3 channels x 1e6 samples at 1 kHz, nperseg 4096, Hann, 50 % overlap
    let x: Vec<Vec<f64>> = (0..3).map(|s| noise(1_000_000, s)).collect();
    let xs: Vec<&[f64]> = x.iter().map(|v| v.as_slice()).collect();
    let o = SegmentOptions { nperseg: Some(4096), ..Default::default() };
    let mut g = c.benchmark_group("vibration");
    g.sample_size(10);
    g.bench_function("welch_3ch_1e6_nperseg4096", |b| b.iter(|| welch(&xs, 1000.0, &o, Average::Mean).unwrap()));
    let acc = noise(30_000_000, 7);
    g.bench_function("strength_1e7x3_window5s_1khz", |b| b.iter(|| strength_interleaved(&acc, 3, 1000.0, 5.0, true).unwrap()));
    g.finish();
}

criterion_group!(benches, bench_welch);
criterion_main!(benches);
