//! The parts of a control tick, each behind a non-inlined function so that
//! callgrind can count its instructions alone (`--toggle-collect=budget::part_*`).
//!
//! `budget PART CASE N`: PART is controller | plant-reduced | plant-full |
//! encode | decode; CASE is normal | saturated | fault (controller only).
//! Run by `tests/tests/timing.rs`.

use std::hint::black_box;

use firmware::board::VirtualBoard;
use firmware::BoardConfig;
use shared::control::{LawConfig, LawKind};
use shared::devices::{AdcFrame, STATUS_DRDY, STATUS_WLENGTH_24};
use shared::plant::{Fidelity, Plant, PlantSpec};
use shared::wire::{self, ActuatorFrame, SensorFrame, SENSOR_ENABLE, WIRE_MAX};

#[inline(never)]
fn part_controller(board: &mut VirtualBoard, frame: &SensorFrame) -> ActuatorFrame {
    board.tick(frame).0
}

#[inline(never)]
fn part_plant(plant: &mut Plant) {
    plant.step([0.0, 0.0]).expect("inside the domain");
}

#[inline(never)]
fn part_encode(frame: &SensorFrame, buf: &mut [u8; WIRE_MAX]) -> usize {
    wire::encode(frame, buf).expect("fits")
}

#[inline(never)]
fn part_decode(bytes: &[u8]) -> SensorFrame {
    wire::decode(bytes).expect("valid")
}

/// Sensor frames of a 0.1 mm, 180 Hz vibration; `amplitude` scales it.
fn frames(amplitude: f64, corrupt: bool) -> Vec<SensorFrame> {
    (0..56u64)
        .map(|k| {
            let ph = k as f64 / 56.0 * std::f64::consts::TAU;
            let y = (amplitude * ph.sin() / 2.5e-3 * 8_388_608.0) as i32;
            let a = (-1.27e6 * amplitude * ph.sin() / 1000.0 * 8_388_608.0).clamp(-8e6, 8e6) as i32;
            let mut adc = AdcFrame { status: STATUS_WLENGTH_24 | STATUS_DRDY, codes: [y, a, 0, 0] }.encode();
            if corrupt {
                adc[5] ^= 0x40;
            }
            SensorFrame { seq: k as u32, tick: k, status: SENSOR_ENABLE, adc }
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let part = args.get(1).map_or("controller", String::as_str);
    let case = args.get(2).map_or("normal", String::as_str);
    let n: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(10_000);
    match part {
        "controller" => {
            let law = LawConfig {
                kind: LawKind::Velocity,
                velocity_gain_n_s_m: 2.5e7,
                ramp_s: 0.0,
                // Saturated: a small limit; the law's demand exceeds it every tick.
                force_limit_n: if case == "saturated" { 1e3 } else { 1.5e6 },
                ..LawConfig::default()
            };
            let config = BoardConfig {
                law,
                adc_full_scale: [2.5e-3, 1000.0, 1e-3, 500.0],
                dac_full_scale_n: 1.5e6,
                bad_sample_tolerance: 0,
            };
            let mut board = VirtualBoard::new(config).expect("valid");
            let f = frames(1e-4, case == "fault");
            for k in 0..n {
                black_box(part_controller(&mut board, &f[(k % 56) as usize]));
            }
        }
        "plant-reduced" | "plant-full" => {
            let mut spec = PlantSpec {
                fidelity: if part == "plant-full" { Fidelity::Full } else { Fidelity::Reduced },
                ..PlantSpec::default()
            };
            spec.disturbance.p2_n = 7e4;
            let mut plant = Plant::new(&spec).expect("valid");
            for _ in 0..n {
                part_plant(&mut plant);
            }
        }
        "encode" | "decode" => {
            let f = frames(1e-4, false);
            let mut buf = [0u8; WIRE_MAX];
            let mut bytes = Vec::new();
            for fr in &f {
                let m = wire::encode(fr, &mut buf).expect("fits");
                bytes.push(buf[..m].to_vec());
            }
            for k in 0..n {
                let i = (k % 56) as usize;
                if part == "encode" {
                    black_box(part_encode(&f[i], &mut buf));
                } else {
                    black_box(part_decode(&bytes[i]));
                }
            }
        }
        other => {
            eprintln!("budget: unknown part {other}");
            std::process::exit(2);
        }
    }
}
