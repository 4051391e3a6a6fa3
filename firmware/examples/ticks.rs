//! Runs N controller ticks on the virtual board, for instruction counts:
//! `valgrind --tool=callgrind target/release/examples/ticks 100000`.

use firmware::board::VirtualBoard;
use firmware::fixture::{board_config, link_frame, sensor_frame, PERIOD_SAMPLES};
use shared::channel::decode_all;
use shared::control::LawKind;

fn main() {
    let n: u64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(100_000);
    let kind = match std::env::args().nth(2).as_deref() {
        Some("delayed") => LawKind::DelayedDisplacement,
        _ => LawKind::Velocity,
    };
    let mut board = VirtualBoard::new(board_config(kind)).expect("valid configuration");
    let frames: Vec<_> = (0..PERIOD_SAMPLES as u64).map(|k| link_frame(&sensor_frame(k, 1e-4))).collect();
    let mut acc = 0u64;
    for k in 0..n {
        // The fixture's frame i belongs to tick i: the board's clock follows.
        let i = k as usize % PERIOD_SAMPLES;
        let (out, _) = board.tick(i as u64, decode_all(&frames[i..=i]));
        acc = acc.wrapping_add(u64::from(out.dac[1]));
    }
    println!("{n} ticks, checksum {acc}");
}
