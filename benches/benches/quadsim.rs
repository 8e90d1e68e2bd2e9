//! Simulator speed: 60 s of flight of the thesis aircraft, RK4 at dt = 1 ms (60 000 steps,
//! four derivative evaluations each), flight software and sensors at 250 Hz.

use criterion::{criterion_group, criterion_main, Criterion};
use quadcore::quadsim::experiments::{hover_hold, prbs_identification, HoverOptions, PrbsOptions};
use quadcore::quadsim::run::{simulate, Drive, SimConfig};
use quadcore::quadsim::sensors::SensorSuite;
use quadcore::quadsim::Mount;

fn bench_hover_60s(c: &mut Criterion) {
    let mut g = c.benchmark_group("quadsim");
    g.sample_size(20);
    g.bench_function("hover_hold_60s_closed_loop_dt1ms", |b| {
        b.iter(|| hover_hold(&HoverOptions { duration: 60.0, seed: 1, ..Default::default() }).unwrap())
    });
    g.bench_function("open_loop_60s_ideal_sensors_dt1ms", |b| {
        let mut cfg = SimConfig::thesis(Mount::Free, 1);
        cfg.sensors = SensorSuite::ideal();
        let pwm = vec![[cfg.params.hover_pwm(); 4]; 15_000];
        let drive = Drive::OpenLoop { pwm };
        b.iter(|| simulate(&cfg, &drive).unwrap())
    });
    g.bench_function("prbs_identification_roll_2_periods", |b| {
        b.iter(|| prbs_identification(&PrbsOptions { seed: 1, ..Default::default() }).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench_hover_60s);
criterion_main!(benches);
