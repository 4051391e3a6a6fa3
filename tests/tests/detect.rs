//! The board's chatter detector in the closed loop (`docs/control.md`,
//! "Chatter detection"): it fires soon after a self-excited vibration's band
//! amplitude crosses its threshold, and never on a forced vibration below it
//! with sensor noise.

use host::sim::{build_model, inproc_loop, simulate_inproc};
use shared::wire::BoardStatus;
use tests::scenario;

/// The detector's default on threshold (rms in the band), m.
const THRESHOLD_M: f64 = 5e-6;

/// A self-excited vibration: the literal closure below its critical speed,
/// no forcing, 10 nm to start from (the speed and the model are the case's).
const SELF_EXCITED: [&str; 3] = ["force.neutral_point=paper", "disturbance.p2_n=0", "sim.initial_y_m=1e-8"];

/// Runs a self-excited case with the detector watching (law off): the times
/// the true band amplitude crossed the threshold and CHATTER rose.
fn crossing_and_alarm(case: &[&str]) -> (f64, f64) {
    let sc = scenario(&[SELF_EXCITED.as_slice(), case, &["controller.detect=on", "sim.duration_s=30"]].concat());
    let w = build_model(&sc.plant).unwrap().modal.omega2_rad_s;
    let mut lp = inproc_loop(&sc).unwrap();
    let mut crossed = None;
    for _ in 0..sc.periods(sc.duration_s) {
        let r = lp.step().unwrap();
        // The band amplitude of the true motion, as rms: √(y² + (ẏ/ω)²)/√2.
        let rms = (r.y_m * r.y_m + (r.ydot_m_s / w).powi(2)).sqrt() / std::f64::consts::SQRT_2;
        if crossed.is_none() && rms > THRESHOLD_M {
            crossed = Some(r.t_s);
        }
        if r.board.contains(BoardStatus::CHATTER) {
            let crossed =
                crossed.unwrap_or_else(|| panic!("{case:?}: a false alarm at t = {} s, {rms:e} m rms", r.t_s));
            return (crossed, r.t_s);
        }
    }
    panic!("{case:?}: no alarm in {} s (crossed: {crossed:?})", sc.duration_s)
}

#[test]
fn the_detector_fires_soon_after_a_self_excited_vibration_crosses_its_threshold() {
    // docs/model.md §3.8: the literal closure below its critical speed (3.40
    // m/s) grows from 10 nm (≈ 0.4 1/s at 3.0 m/s, faster further below):
    // two speeds through the reduced model and one through the full model
    // (slab forces at every stage). The law is off: the detector only watches.
    for case in [
        ["mill.roll_speed_m_s=3.0", "sim.model=reduced"],
        ["mill.roll_speed_m_s=2.5", "sim.model=reduced"],
        ["mill.roll_speed_m_s=3.0", "sim.model=full"],
    ] {
        let (crossed, fired) = crossing_and_alarm(&case);
        let delay = fired - crossed;
        eprintln!(
            "{case:?}: band rms crossed {THRESHOLD_M:e} m at t = {crossed:.4} s; CHATTER at {fired:.4} s: {:.1} ms",
            1e3 * delay
        );
        assert!((0.0..0.05).contains(&delay), "{case:?}: detection delay {delay} s");
    }
}

#[test]
fn no_false_alarm_on_a_forced_vibration_below_the_threshold_with_sensor_noise() {
    // 20 s of the built-in scenario at a small force with probe noise, the
    // law off: P2 = 5e3 N gives ≈ 4.4 µm at resonance, 3.1 µm rms in the
    // band, 62 % of the 5 µm threshold (and above the 2.5 µm release: the
    // hysteresis does not help), under 2e-7 m of probe noise.
    let s = simulate_inproc(
        &scenario(&[
            "disturbance.p2_n=5e3",
            "sensor.probe_noise_m=2e-7",
            "controller.detect=on",
            "sim.model=reduced",
            "sim.duration_s=20",
        ]),
        None,
    )
    .unwrap();
    assert_eq!(s.samples, 200_000);
    let a = s.y.amplitude();
    eprintln!("forced amplitude, law off: {a:e} m ({:e} m rms) over 20 s, no CHATTER", a / std::f64::consts::SQRT_2);
    assert!(a / std::f64::consts::SQRT_2 > 0.5 * THRESHOLD_M && a / std::f64::consts::SQRT_2 < THRESHOLD_M, "{a}");
    assert_eq!(s.status_seen & BoardStatus::CHATTER.bits(), 0, "no CHATTER in 20 s");
}

#[test]
fn on_detect_the_law_ramps_in_only_after_the_first_alarm_and_stops_the_growth() {
    let keys = ["controller.law=velocity", "controller.detect=on", "controller.enable=on-detect", "sim.duration_s=20"];
    let sc = scenario(&[SELF_EXCITED.as_slice(), &["mill.roll_speed_m_s=3.0", "sim.model=reduced"], &keys].concat());
    let mut lp = inproc_loop(&sc).unwrap();
    let (mut fired, mut last) = (None, 0.0f64);
    for _ in 0..sc.periods(sc.duration_s) {
        let r = lp.step().unwrap();
        if fired.is_none() {
            if r.board.contains(BoardStatus::CHATTER) {
                fired = Some(r.t_s);
            } else {
                assert!(!r.board.contains(BoardStatus::ACTIVE) && r.u_cmd_n == 0.0, "law off before the alarm");
            }
        }
        if r.t_s > 19.0 {
            last = last.max(r.y_m.abs());
        }
    }
    let fired = fired.expect("it fires");
    eprintln!("on-detect: fired at {fired:.3} s, largest |y| over the last second {last:e} m");
    assert!(fired > 10.0 && last < 0.2 * THRESHOLD_M, "the damped mode decays: {last}");
}
