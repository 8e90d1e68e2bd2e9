//! Frequency domain kernels: the response of the thesis' ARX10105 roll-rate model with and
//! without its first-order band on 1000 frequencies, and Blackman-Tukey `spa` on N = 10 000.

use criterion::{criterion_group, criterion_main, Criterion};
use quadbench::arx10105_data;
use quadcore::ident::freq::{poly_response, spa, LagWindow, PolyParts};

fn bench_response(c: &mut Criterion) {
    let (a_tail, b) = quadcore::sim::thesis_arx10105();
    let mut a = vec![1.0];
    a.extend_from_slice(&a_tail);
    let one = [1.0];
    // theta = (a1..a10, b5..b14): 20 parameters; F = 1 sits after them
    let p =
        PolyParts { a: &a, b: vec![&b], nb: vec![10], nk: vec![5], f: vec![&one], b_offset: vec![10], f_offset: vec![20], n_params: 20 };
    // a dense symmetric positive-definite covariance: 1e-6 (I + 0.1 * 11^T)
    let d = 20;
    let cov: Vec<f64> = (0..d * d).map(|k| 1e-6 * (if k / d == k % d { 1.1 } else { 0.1 })).collect();
    // 1000 log-spaced frequencies from 1e-3 rad/sample to the Nyquist point
    let w: Vec<f64> = (0..1000).map(|k| 1e-3 * (std::f64::consts::PI / 1e-3).powf(k as f64 / 999.0)).collect();
    let mut g = c.benchmark_group("freqresp_arx10105_1000_freqs");
    g.bench_function("response", |bch| bch.iter(|| poly_response(&p, &w, None).unwrap()));
    g.bench_function("response_with_band", |bch| bch.iter(|| poly_response(&p, &w, Some(&cov)).unwrap()));
    g.finish();
}

fn bench_spa(c: &mut Criterion) {
    let (y, u) = arx10105_data(10_000, 4);
    // qi.spa's defaults: gamma = min(N / 10, 30), 128 frequencies up to Nyquist
    let w: Vec<f64> = (1..=128).map(|k| std::f64::consts::PI * k as f64 / 128.0).collect();
    c.bench_function("spa_n10000_gamma30_128_freqs", |bch| bch.iter(|| spa(&y, &[&u], &w, 30, LagWindow::Hann).unwrap()));
}

criterion_group!(benches, bench_response, bench_spa);
criterion_main!(benches);
