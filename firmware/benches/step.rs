//! One controller tick: `cargo bench -p firmware --bench step`.
//!
//! `board_tick` is what the board does per tick (check and decode the link
//! frame, load the ADC bytes, read and check the ADC frame, run the law, write
//! the DAC); `law_only` is the damping law
//! without the drivers, the baseline of the same run.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use firmware::board::VirtualBoard;
use firmware::fixture::{board_config, link_frame, sensor_frame, PERIOD_SAMPLES};
use shared::channel::decode_all;
use shared::control::{Law, LawKind, Measurement};

fn step(c: &mut Criterion) {
    let f: Vec<_> = (0..PERIOD_SAMPLES as u64).map(|k| link_frame(&sensor_frame(k, 1e-4))).collect();
    let mut g = c.benchmark_group("controller_tick");
    for (name, kind) in
        [("velocity", LawKind::Velocity), ("delayed", LawKind::DelayedDisplacement), ("lti_max", LawKind::Lti)]
    {
        let mut board = VirtualBoard::new(board_config(kind)).unwrap();
        let mut i = 0;
        g.bench_function(format!("board_tick_{name}"), |b| {
            b.iter(|| {
                i = (i + 1) % f.len();
                board.tick(i as u64, decode_all(black_box(&f[i..=i])))
            })
        });
        let mut law = Law::new(board_config(kind).law).unwrap();
        let m: Vec<Measurement> = (0..56)
            .map(|k| {
                let ph = k as f32 / 56.0 * std::f32::consts::TAU;
                Measurement { y_m: 1e-4 * ph.sin(), ydd_m_s2: -127.0 * ph.sin(), ..Measurement::default() }
            })
            .collect();
        let mut j = 0;
        g.bench_function(format!("law_only_{name}"), |b| {
            b.iter(|| {
                j = (j + 1) % m.len();
                law.step(black_box(&m[j]), true, false)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
