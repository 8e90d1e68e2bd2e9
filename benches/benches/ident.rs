use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use quadbench::arx10105_data;
use quadcore::ident::arx::ArxOptions;
use quadcore::ident::{arx, resid, resid::ResidSegment, sweep, Criterion as Sel, Record, Structure, SweepGrid};

fn bench_arx(c: &mut Criterion) {
    let mut g = c.benchmark_group("arx");
    for n in [10_000usize, 100_000] {
        let (y, u) = arx10105_data(n, 1);
        g.bench_with_input(BenchmarkId::new("arx_10_10_5", n), &n, |bch, _| {
            bch.iter(|| arx(&[Record::new(&y, vec![&u])], &Structure::siso(10, 10, 5), &ArxOptions::default()).unwrap())
        });
    }
    g.finish();
}

fn bench_sweep(c: &mut Criterion) {
    let (y, u) = arx10105_data(10_000, 2);
    let grid = SweepGrid { na: (1..=10).collect(), nb: (1..=10).collect(), nk: (1..=9).collect() };
    c.bench_function("sweep_900_structures_n10000", |b| {
        b.iter(|| sweep(&[Record::new(&y, vec![&u])], &grid, None, Sel::Aic, false).unwrap())
    });
}

fn bench_resid(c: &mut Criterion) {
    let (y, u) = arx10105_data(100_000, 3);
    c.bench_function("resid_25_lags_n100000", |b| b.iter(|| resid(&[ResidSegment { e: &y, u: vec![&u] }], 25, 0.99).unwrap()));
}

criterion_group!(benches, bench_arx, bench_sweep, bench_resid);
criterion_main!(benches);
