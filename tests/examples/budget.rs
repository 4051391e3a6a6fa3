//! The parts of a control tick, each behind a non-inlined function so that
//! callgrind can count its instructions alone (`--toggle-collect=budget::part_*`).
//!
//! `budget PART CASE N`: PART is controller | plant-reduced | plant-full |
//! encode | decode; CASE is normal | saturated | fault | normal-no-detector
//! | lti-states | lti-sections (controller only; all but `normal-no-detector`
//! with the chatter detector on; the first four the velocity law, the last
//! two the law as data at the board's capacity: 16 states on 4 inputs, 8
//! sections).
//! Run by `tests/tests/timing.rs`.

use std::hint::black_box;

use firmware::board::VirtualBoard;
use firmware::fixture::{board_config, link_frame, lti_sections_at_capacity, sensor_frame, PERIOD_SAMPLES};
use shared::channel::{decode_all, Frame};
use shared::control::lti::SECTIONS_MAX;
use shared::control::{LawKind, LawParams};
use shared::plant::{Fidelity, Plant, PlantSpec};
use shared::wire::{self, ActuatorFrame, SensorFrame, WIRE_MAX};

/// The board's tick: the link frame's check and decode, then the controller.
#[inline(never)]
fn part_controller(board: &mut VirtualBoard, tick: u64, arrived: &[Frame]) -> ActuatorFrame {
    board.tick(tick, decode_all(arrived)).0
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

/// The fixture's vibration frames, CRC-corrupted for the fault case.
fn frames(amplitude: f64, corrupt: bool) -> Vec<SensorFrame> {
    (0..PERIOD_SAMPLES as u64)
        .map(|k| {
            let mut f = sensor_frame(k, amplitude);
            if corrupt {
                f.adc[5] ^= 0x40;
            }
            f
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
            let mut config = match case {
                "lti-states" => board_config(LawKind::Lti),
                "lti-sections" => {
                    let mut c = board_config(LawKind::Lti);
                    c.law.law = LawParams::Lti(lti_sections_at_capacity(SECTIONS_MAX));
                    c
                }
                _ => board_config(LawKind::Velocity),
            };
            config.law.output.ramp_s = 0.0;
            // The chatter detector runs (its worst case: every tick filters);
            // `normal-no-detector` measures the tick without it.
            if case != "normal-no-detector" {
                config.detector = firmware::fixture::detector_config();
            }
            // Saturated: a small limit; the law's demand exceeds it every tick.
            if case == "saturated" {
                config.law.output.force_limit_n = 1e3;
            }
            let mut board = VirtualBoard::new(config).expect("valid");
            let f = frames(1e-4, case == "fault");
            let link: Vec<Frame> = f.iter().map(link_frame).collect();
            for k in 0..n {
                // The fixture's frame i belongs to tick i: the board's clock follows.
                let i = k as usize % PERIOD_SAMPLES;
                black_box(part_controller(&mut board, i as u64, &link[i..=i]));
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
                let i = k as usize % PERIOD_SAMPLES;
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
