//! Injected faults (`fault.*`), one test per row of the README's fault table:
//! each fault is found by the side that receives it, counted as what it is,
//! and handled by its policy; nothing is used that failed a check.

use host::link::{LinkChoice, Pacing, ProcessOptions};
use host::sim::{simulate, simulate_inproc, RunSummary};
use shared::channel::{Injected, RxCounters};
use shared::wire::BoardStatus;
use tests::{scenario, serial, Prefix};

/// One second of the velocity law at the default resonance, with `sets`.
fn run(sets: &[&str]) -> RunSummary {
    let mut all = vec!["controller.law=velocity", "sim.duration_s=1"];
    all.extend_from_slice(sets);
    simulate_inproc(&scenario(&all), None).unwrap()
}

fn clean() -> RunSummary {
    run(&[])
}

/// Only the given counts are non-zero.
fn only(rx: RxCounters, expected: RxCounters) {
    assert_eq!(rx, expected);
}

#[test]
fn a_clean_run_injects_and_counts_nothing() {
    let f = clean().faults;
    assert!(!f.any() && f.board_reported, "{f:?}");
}

#[test]
fn frames_passed_as_values_in_process_give_the_run_of_frames_passed_as_bytes() {
    // A fault too rare ever to strike still sends both links' frames through
    // the codec and the fault channels as bytes; without it they pass as values.
    for delay in ["0", "1"] {
        let sets = [format!("actuator.delay_samples={delay}")];
        let values = run(&[&sets[0]]);
        let bytes = run(&[&sets[0], "fault.sensor_delay=1e-300", "fault.actuator_delay=1e-300"]);
        assert!(!bytes.faults.any(), "nothing struck: {:?}", bytes.faults);
        assert_eq!(values.digest, bytes.digest, "delay {delay}");
    }
}

#[test]
fn lost_sensor_frames_are_missing_ticks_on_the_board_that_hold_the_last_sample() {
    let s = run(&["fault.sensor_drop=0.01"]);
    let f = s.faults;
    assert!(f.sensor_injected.dropped > 50, "{f:?}");
    only(f.board_rx, RxCounters { missing: f.sensor_injected.dropped, ..Default::default() });
    // Each missing tick is a stale ADC read, held; 1 % never loses 4 in a row
    // with this seed, so the fault never latches.
    assert_eq!(f.bad_samples.stale, u64::from(f.sensor_injected.dropped));
    assert_eq!(s.fault_ticks, 0);
    assert!(s.status_seen & BoardStatus::ADC_STALE.bits() != 0);
}

#[test]
fn a_burst_of_lost_sensor_frames_puts_the_board_in_its_safe_state() {
    let s = run(&["fault.sensor_drop=0.6"]);
    assert!(s.fault_ticks > 0, "more than bad_sample_tolerance (3) in a row latch the fault");
    assert!(s.status_seen & BoardStatus::FAULT.bits() != 0);
    // Latched, the law ramps to zero and stays there: the run ends undamped.
    assert!(s.y.amplitude() > 2.0 * clean().y.amplitude());
}

#[test]
fn delayed_and_reordered_sensor_frames_are_missing_in_their_tick_and_late_after() {
    let f = run(&["fault.sensor_delay=0.02", "fault.delay_ticks=3"]).faults;
    let d = f.sensor_injected.delayed;
    assert!(d > 100);
    assert_eq!(f.board_rx.missing, d);
    // A frame delayed past the end of the run never arrives.
    assert!(f.board_rx.late <= d && f.board_rx.late + 3 >= d, "{f:?}");
    let f = run(&["fault.sensor_reorder=0.02"]).faults;
    let r = f.sensor_injected.reordered;
    assert!(r > 100);
    assert_eq!(f.board_rx.missing, r);
    assert!(f.board_rx.late <= r && f.board_rx.late + 1 >= r, "{f:?}");
}

#[test]
fn duplicated_frames_are_counted_and_change_nothing() {
    let base = clean();
    let s = run(&["fault.sensor_duplicate=0.05", "fault.actuator_duplicate=0.05"]);
    let f = s.faults;
    assert!(f.sensor_injected.duplicated > 300 && f.actuator_injected.duplicated > 300, "{f:?}");
    only(f.board_rx, RxCounters { duplicate: f.sensor_injected.duplicated, ..Default::default() });
    only(f.host_rx, RxCounters { duplicate: f.actuator_injected.duplicated, ..Default::default() });
    assert_eq!(s.digest, base.digest, "a discarded copy must not change the run");
}

#[test]
fn corrupted_frames_fail_their_crc_and_are_never_used() {
    let f = run(&["fault.sensor_corrupt=0.02"]).faults;
    let c = f.sensor_injected.corrupted;
    assert!(c > 100);
    only(f.board_rx, RxCounters { missing: c, corrupt: c, ..Default::default() });
    let f = run(&["fault.actuator_corrupt=0.02"]).faults;
    let c = f.actuator_injected.corrupted;
    assert!(c > 100);
    only(f.host_rx, RxCounters { missing: c, corrupt: c, ..Default::default() });
    assert_eq!(f.held_ticks, u64::from(c), "the amplifier holds the last good command");
}

#[test]
fn lost_delayed_and_reordered_actuator_frames_hold_the_last_command() {
    let f = run(&["fault.actuator_drop=0.01", "fault.actuator_delay=0.01", "fault.actuator_reorder=0.01"]).faults;
    let i = f.actuator_injected;
    assert!(i.dropped > 50 && i.delayed > 50 && i.reordered > 50, "{i:?}");
    // Every one of them leaves its tick without a command. (A frame both
    // delayed and reordered is one missing tick: a draw can hit both.)
    let lost = f.host_rx.missing;
    assert!(lost <= i.dropped + i.delayed + i.reordered && lost + 10 >= i.dropped + i.delayed + i.reordered, "{f:?}");
    assert_eq!(f.held_ticks, u64::from(lost));
    assert_eq!(f.zeroed_ticks, 0, "never more than actuator.hold_ticks (10) in a row at 3 %");
}

#[test]
fn a_dead_actuator_link_holds_then_the_amplifier_goes_to_zero_force() {
    let s = run(&["fault.actuator_drop=1"]);
    let f = s.faults;
    assert_eq!(f.actuator_injected.dropped, 10_000);
    assert_eq!(f.held_ticks, 10_000);
    assert_eq!(f.zeroed_ticks, 10_000 - 10, "held for actuator.hold_ticks = 10, then zero");
    assert_eq!(s.peak_force_n, 0.0, "nothing ever reached the actuator");
}

#[test]
fn a_dropped_out_probe_is_out_of_range_and_the_board_goes_safe() {
    let s = run(&["fault.sensor_dropout_at_s=0.5"]);
    let f = s.faults;
    assert_eq!(f.dropout_ticks, 5000);
    assert_eq!(f.bad_samples.out_of_range, 5000);
    assert!(s.status_seen & BoardStatus::ADC_RANGE.bits() != 0);
    assert_eq!(s.fault_ticks, 5000 - 3, "latched after bad_sample_tolerance = 3 held samples");
}

#[test]
fn a_frozen_sensor_chain_is_found_stuck_after_50_samples() {
    let s = run(&["fault.sensor_stuck_at_s=0.5", "fault.sensor_stuck_s=0.2"]);
    let f = s.faults;
    assert_eq!(f.stuck_ticks, 2000);
    assert_eq!(f.bad_samples.stuck, 2000 - 49, "flagged from the 50th unchanged sample");
    assert!(s.status_seen & BoardStatus::ADC_STUCK.bits() != 0);
    assert!(s.fault_ticks > 0);
    // Without sensor noise the check is off by design (a probe at rest
    // repeats its code); the frozen chain then goes unseen.
    let quiet = run(&["fault.sensor_stuck_at_s=0.5", "sensor.probe_noise_m=0", "sensor.accel_noise_m_s2=0"]);
    assert_eq!(quiet.faults.bad_samples.stuck, 0);
}

#[test]
fn a_saturating_actuator_is_clipped_and_counted() {
    let s = run(&["fault.actuator_limit_n=2e5"]);
    assert!(s.faults.saturated_ticks > 1000, "{:?}", s.faults);
    assert!(s.peak_force_n <= 2e5);
    assert!(s.peak_command_n > 2e5, "the board asked for more than it got");
}

#[test]
fn a_failed_amplifier_opens_the_interlock_chain_and_the_board_goes_safe() {
    let s = run(&["fault.actuator_fail_at_s=0.5"]);
    assert_eq!(s.faults.failed_ticks, 5000);
    assert_eq!(s.fault_ticks, 5000, "the board latches in the tick the contact opens");
    assert!(s.status_seen & BoardStatus::EXT_FAULT.bits() != 0);
}

#[test]
fn faults_are_seeded_and_the_same_over_iceoryx2_as_in_process() {
    let _g = serial();
    let sets = [tests::ALL_FRAME_FAULTS, &["sim.duration_s=0.3"]].concat();
    let sc = scenario(&sets);
    let a = simulate_inproc(&sc, None).unwrap();
    assert_ne!(a.faults.sensor_injected, Injected::default());
    assert_eq!(a.digest, simulate_inproc(&sc, None).unwrap().digest, "same seed, same run");
    let mut other = sets.to_vec();
    other[1] = "fault.seed=43";
    assert_ne!(a.digest, simulate_inproc(&scenario(&other), None).unwrap().digest, "another seed, other faults");
    // Over iceoryx2 in lockstep: no frame is waited for in vain (every tick
    // is answered), and the run is the in-process one bit for bit.
    let prefix = Prefix::unique();
    let o = ProcessOptions { pacing: Pacing::Lockstep, prefix: prefix.0.clone(), ..ProcessOptions::default() };
    let b = simulate(&sc, &LinkChoice::Process(o), None).unwrap();
    assert_eq!((b.digest, b.faults), (a.digest, a.faults));
}
