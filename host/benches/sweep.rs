//! The detuning sweep, time domain: `cargo bench -p host --bench sweep`.
//!
//! Baseline in the same run: one in-process run as long as one direction of
//! the sweep, on one core. The sweep runs its up and down directions on the
//! two cores, so on an idle two-core machine it takes about as long as the
//! baseline, for twice the simulated time.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use host::scenario::Scenario;
use host::sim;
use shared::Axis;

fn sweep(c: &mut Criterion) {
    let sc = Scenario { settle_s: 0.1, measure_s: 0.02, ..Scenario::default() };
    let sigmas = [-10.0, 0.0, 10.0, 20.0, 30.0];
    // One direction: 5 points of 0.12 s.
    let mut one = sc.clone();
    one.duration_s = sigmas.len() as f64 * (sc.settle_s + sc.measure_s);
    let mut g = c.benchmark_group("sweep");
    g.sample_size(20);
    g.bench_function("up_and_down_5_points_two_threads", |b| {
        b.iter(|| sim::sweep(black_box(&sc), Axis::Vertical, &sigmas).expect("sweeps"))
    });
    g.bench_function("one_run_as_long_as_one_direction_baseline", |b| {
        b.iter(|| sim::simulate_inproc(black_box(&one), None).expect("runs"))
    });
    g.finish();
}

criterion_group!(benches, sweep);
criterion_main!(benches);
