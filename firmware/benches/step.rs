//! One controller tick: `cargo bench -p firmware --bench step`.
//!
//! `board_tick` is what the board does per tick (load the ADC bytes, read and
//! check the frame, run the law, write the DAC); `law_only` is the damping law
//! without the drivers, the baseline of the same run.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use firmware::board::VirtualBoard;
use firmware::BoardConfig;
use shared::control::{Law, LawConfig, LawKind, Measurement};
use shared::devices::{AdcFrame, STATUS_DRDY, STATUS_WLENGTH_24};
use shared::wire::{SensorFrame, SENSOR_ENABLE};

fn config(kind: LawKind) -> BoardConfig {
    BoardConfig {
        law: LawConfig {
            kind,
            velocity_gain_n_s_m: 2.5e7,
            delay_gain_n_m: 3.3e9,
            delay_samples: 11,
            ..LawConfig::default()
        },
        adc_full_scale: [2.5e-3, 1000.0, 1e-3, 500.0],
        dac_full_scale_n: 1.5e6,
        bad_sample_tolerance: 0,
    }
}

fn frames() -> Vec<SensorFrame> {
    (0..56u64)
        .map(|k| {
            let ph = k as f64 / 56.0 * std::f64::consts::TAU;
            let y = (1e-4 * ph.sin() / 2.5e-3 * 8_388_608.0) as i32;
            let a = (-127.0 * ph.sin() / 1000.0 * 8_388_608.0) as i32;
            let adc = AdcFrame { status: STATUS_WLENGTH_24 | STATUS_DRDY, codes: [y, a, 0, 0] }.encode();
            SensorFrame { seq: k as u32, tick: k, status: SENSOR_ENABLE, adc }
        })
        .collect()
}

fn step(c: &mut Criterion) {
    let f = frames();
    let mut g = c.benchmark_group("controller_tick");
    for (name, kind) in [("velocity", LawKind::Velocity), ("delayed", LawKind::DelayedDisplacement)] {
        let mut board = VirtualBoard::new(config(kind)).unwrap();
        let mut i = 0;
        g.bench_function(format!("board_tick_{name}"), |b| {
            b.iter(|| {
                i = (i + 1) % f.len();
                board.tick(black_box(&f[i]))
            })
        });
        let mut law = Law::new(config(kind).law).unwrap();
        let m: Vec<Measurement> = (0..56)
            .map(|k| {
                let ph = k as f32 / 56.0 * std::f32::consts::TAU;
                Measurement { y_m: 1e-4 * ph.sin(), ydd_m_s2: -127.0 * ph.sin() }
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
