//! Closed-loop evaluation and GA tuning on ARX10105 (THESIS §9: population 25, 20 generations,
//! 10 s of the 250 Hz cascade per evaluation).

use criterion::{criterion_group, criterion_main, Criterion};
use quadcore::sim::{thesis_arx10105, CascadeGains};
use quadcore::tune::cascade::{
    closed_loop_radius, reference, simulate, Chromosome, ClosedLoopObjective, Controller, LoopOptions, Plant, ReferenceShape,
};
use quadcore::tune::ga::{Bounds, GaOptions};
use quadcore::tune::metrics::Cost;
use quadcore::tune::tune;

fn objective() -> ClosedLoopObjective {
    let (a, b) = thesis_arx10105();
    let plant = Plant::new(&a, &b, 0.004, None).unwrap();
    let r = reference(ReferenceShape::Square { amplitude: 1.0, period: 5.0 }, 2501, 0.004).unwrap();
    ClosedLoopObjective::new(plant, LoopOptions::default(), r, None, Cost::Itae, Chromosome::Cascade).unwrap()
}

fn bench_eval(c: &mut Criterion) {
    let obj = objective();
    let g = [5.0, 1.3, 0.01, 0.025];
    c.bench_function("cascade_objective_10s_250hz", |b| b.iter(|| obj.evaluate(std::hint::black_box(&g)).unwrap()));
    let ctrl0 = Controller::cascade(CascadeGains { c1_kp: 5.0, c2_kp: 1.3, c2_ki: 0.01, c2_kd: 0.025 });
    c.bench_function("closed_loop_radius", |b| b.iter(|| closed_loop_radius(&obj.plant, std::hint::black_box(&ctrl0), &obj.opts).unwrap()));
    let ctrl = Controller::cascade(CascadeGains { c1_kp: 5.0, c2_kp: 1.3, c2_ki: 0.01, c2_kd: 0.025 });
    c.bench_function("cascade_simulate_10s_recorded", |b| b.iter(|| simulate(&obj.plant, &ctrl, &obj.opts, &obj.reference, None).unwrap()));
}

fn bench_ga(c: &mut Criterion) {
    let obj = objective();
    let bounds = Bounds::new(vec![0.1, 0.01, 0.0, 0.0], vec![10.0, 3.0, 1.0, 0.1]).unwrap();
    let mut g = c.benchmark_group("ga");
    g.sample_size(20);
    g.bench_function("one_generation_pop25", |b| {
        let o = GaOptions { population: 25, generations: 1, seed: 1, ..Default::default() };
        b.iter(|| tune(&obj, &bounds, &o).unwrap())
    });
    g.bench_function("thesis_run_pop25_gen20", |b| {
        let o = GaOptions { population: 25, generations: 20, seed: 1, ..Default::default() };
        b.iter(|| tune(&obj, &bounds, &o).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench_eval, bench_ga);
criterion_main!(benches);
