//! Runs N controller ticks on the virtual board, for instruction counts:
//! `valgrind --tool=callgrind target/release/examples/ticks 100000`.

use firmware::board::VirtualBoard;
use firmware::BoardConfig;
use shared::control::{LawConfig, LawKind};
use shared::devices::{AdcFrame, STATUS_DRDY, STATUS_WLENGTH_24};
use shared::wire::{SensorFrame, SENSOR_ENABLE};

fn main() {
    let n: u64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(100_000);
    let kind = match std::env::args().nth(2).as_deref() {
        Some("delayed") => LawKind::DelayedDisplacement,
        _ => LawKind::Velocity,
    };
    let config = BoardConfig {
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
    };
    let mut board = VirtualBoard::new(config).expect("valid configuration");
    let frames: Vec<SensorFrame> = (0..56u64)
        .map(|k| {
            let ph = k as f64 / 56.0 * std::f64::consts::TAU;
            let y = (1e-4 * ph.sin() / 2.5e-3 * 8_388_608.0) as i32;
            let a = (-127.0 * ph.sin() / 1000.0 * 8_388_608.0) as i32;
            let adc = AdcFrame { status: STATUS_WLENGTH_24 | STATUS_DRDY, codes: [y, a, 0, 0] }.encode();
            SensorFrame { seq: k as u32, tick: k, status: SENSOR_ENABLE, adc }
        })
        .collect();
    let mut acc = 0u64;
    for k in 0..n {
        let (out, _) = board.tick(&frames[(k % 56) as usize]);
        acc = acc.wrapping_add(u64::from(out.dac[1]));
    }
    println!("{n} ticks, checksum {acc}");
}
