//! What the fuzz targets of `tests/fuzz/` check, one function per target, so
//! that the inputs a fuzzer found (`tests/fuzz/regressions/TARGET/`) and the
//! seeds replay in an ordinary test (`tests/tests/fuzz_replay.rs`).
//!
//! Run a target: `RUSTC_BOOTSTRAP=1 cargo fuzz run --fuzz-dir tests/fuzz -O
//! TARGET` (cargo-fuzz needs nightly flags; `RUSTC_BOOTSTRAP` lets the stable
//! toolchain take them).

use firmware::board::VirtualBoard;
use firmware::fixture::board_config;
use host::scenario::Scenario;
use serde::{de::DeserializeOwned, Serialize};
use shared::channel::{decode_all, Frame, BUNDLE_MAX};
use shared::control::LawKind;
use shared::devices::{AdcFrame, ADC_FRAME_LEN};
use shared::wire::{self, ActuatorFrame, SensorFrame, WIRE_MAX};

/// A target's check of one input.
pub type Check = fn(&[u8]);

/// The fuzz targets, by name.
pub const TARGETS: &[(&str, Check)] = &[
    ("frame_decode", frame_decode),
    ("scenario_parse", scenario_parse),
    ("board_receive", board_receive),
    ("campaign_parse", campaign_parse),
];

fn round_trip<T: Serialize + DeserializeOwned + PartialEq + core::fmt::Debug>(data: &[u8]) {
    if let Ok(frame) = wire::decode::<T>(data) {
        let mut buf = [0u8; WIRE_MAX];
        let n = wire::encode(&frame, &mut buf).expect("a decoded frame fits");
        assert_eq!(wire::decode::<T>(&buf[..n]).as_ref(), Ok(&frame));
    }
}

/// The frame decoders on any bytes: a typed error or a frame, never a panic;
/// a frame that decodes encodes and decodes back to itself.
pub fn frame_decode(data: &[u8]) {
    round_trip::<SensorFrame>(data);
    round_trip::<ActuatorFrame>(data);
    if data.len() >= ADC_FRAME_LEN {
        let mut adc = [0u8; ADC_FRAME_LEN];
        adc.copy_from_slice(&data[..ADC_FRAME_LEN]);
        let _ = AdcFrame::decode(&adc);
    }
}

/// The scenario parser on any text, as a file and as `--set` lines: a
/// scenario or an error of one line, never a panic; a scenario that parses
/// builds its model or refuses it with an error.
pub fn scenario_parse(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let mut sc = Scenario::default();
    match sc.apply_toml(text, "fuzz.toml") {
        Ok(()) => {
            let _ = host::sim::build_model(&sc.plant);
        }
        Err(e) => assert!(!e.0.contains('\n'), "one line: {e}"),
    }
    let mut sc = Scenario::default();
    for line in text.lines() {
        if let Err(e) = sc.apply_set(line) {
            assert!(!e.0.contains('\n'), "one line: {e}");
        }
    }
}

/// The board's receiver and controller on any bytes as the frames of its
/// ticks (split at 0xFF, up to four frames of 24 bytes a tick): counted or
/// used, never a panic, and every tick answered.
/// The campaign file parser on any text: a plan or an error of one line,
/// never a panic; a plan's cases have distinct ids and as many override
/// values as there are columns in its stored plan.
pub fn campaign_parse(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    // At most 1,000 cases: the size limits themselves are tested apart.
    match host::campaign::Campaign::parse(text, "fuzz.toml", std::path::Path::new("."), 1000) {
        Ok(c) => {
            let plan = host::campaign::store::StoredPlan::of(&c);
            let cases: Vec<host::campaign::Case> = (0..c.count).map(|i| c.case(i).unwrap()).collect();
            let mut ids: Vec<&str> = cases.iter().map(|case| case.id.as_str()).collect();
            ids.sort_unstable();
            ids.dedup();
            assert_eq!(ids.len(), plan.cases, "distinct ids");
            let stored = cases.iter().map(|case| host::campaign::store::StoredCase::of(&c, case));
            assert!(stored.into_iter().all(|case| case.values.len() == plan.keys.len()));
        }
        Err(e) => assert!(!e.0.contains('\n'), "one line: {e}"),
    }
}

pub fn board_receive(data: &[u8]) {
    let Ok(mut board) = VirtualBoard::new(board_config(LawKind::Velocity)) else { return };
    for (tick, chunk) in data.split(|&b| b == 0xFF).enumerate() {
        let frames: Vec<Frame> = chunk.chunks(24).take(BUNDLE_MAX).map(Frame::new).collect();
        let (out, _) = board.tick(tick as u64, decode_all(&frames));
        assert_eq!(out.tick, tick as u64);
    }
}
