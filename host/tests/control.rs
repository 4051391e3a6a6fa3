//! The damping laws in the closed loop (plant, sensors, frames, firmware,
//! actuator), in-process.

use host::design::design;
use host::sampled_loop::margins;
use host::scenario::Scenario;
use host::sim::{self, build_model, inproc_loop, largest_step, simulate_inproc, Direction, RunSummary};
use shared::Axis;

fn scenario(sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scenario::load(None, &sets).unwrap()
}

/// The jump case of issue 3: b7 = 1.87e16, P2 = 7.7e5 N, σ2 = 0.
const JUMP: [&str; 4] =
    ["force.b7=1.87e16", "disturbance.p2_n=7.7e5", "disturbance.sigma2_rad_s=0", "sim.duration_s=3"];

fn run(extra: &[&str]) -> RunSummary {
    let mut sets = JUMP.to_vec();
    sets.extend_from_slice(extra);
    simulate_inproc(&scenario(&sets), None).unwrap()
}

fn db(on: &RunSummary, off: &RunSummary) -> f64 {
    20.0 * (on.y.amplitude() / off.y.amplitude()).log10()
}

#[test]
fn velocity_feedback_suppresses_the_jump_case_by_20_db() {
    let off = run(&[]);
    for (actuator, floor) in [("piezo", -20.0), ("hydraulic", -20.0)] {
        let on = run(&["controller.law=velocity", &format!("actuator.kind={actuator}")]);
        let gain = db(&on, &off);
        eprintln!(
            "velocity, {actuator}: {:.3e} → {:.3e} m, {gain:.1} dB, peak force {:.3e} N of {:.2e}",
            off.y.amplitude(),
            on.y.amplitude(),
            on.peak_force_n,
            on.design.actuator.force_limit_n
        );
        assert!(gain <= floor, "{actuator}: {gain} dB");
        assert!(on.peak_force_n <= on.design.actuator.force_limit_n);
        assert_eq!(on.fault_ticks, 0);
        assert_eq!(on.limited_ticks, 0);
    }
}

#[test]
fn delayed_displacement_gains_6_db_at_its_best_delay() {
    let off = run(&[]);
    let designed = run(&["controller.law=delayed-displacement"]);
    let g = designed.design.board.law.law.gain();
    let t = f64::from(designed.design.board.law.period_s);
    let mut best = (0.0, f64::INFINITY, 0.0);
    for samples in 4..=20 {
        let tau = samples as f64 * t;
        let on = run(&[
            "controller.law=delayed-displacement",
            &format!("controller.delay_gain_n_m={g}"),
            &format!("controller.delay_s={tau}"),
        ]);
        let gain = db(&on, &off);
        if gain < best.1 {
            best = (tau, gain, on.peak_force_n);
        }
    }
    let (tau, gain, force) = best;
    eprintln!("delayed, piezo: best τ = {:.2} ms, {gain:.1} dB, peak force {force:.3e} N", 1e3 * tau);
    assert!(gain <= -6.0, "{gain} dB");
    assert!(force <= 1.5e6);
    // The design rule's delay (maximum added damping) is within 0.5 dB of the
    // scan's best (which also profits from the stiffness the law adds).
    let designed_db = db(&designed, &off);
    eprintln!("delayed, piezo, designed τ: {designed_db:.1} dB");
    assert!(designed_db <= gain + 0.5, "{designed_db} vs {gain}");
    // The hydraulic actuator, for the record.
    let h = run(&["controller.law=delayed-displacement", "actuator.kind=hydraulic"]);
    eprintln!("delayed, hydraulic: {:.1} dB, peak force {:.3e} N", db(&h, &off), h.peak_force_n);
    assert!(db(&h, &off) <= -6.0);
}

#[test]
fn with_control_the_sweep_has_no_jump() {
    let base = ["force.b7=1.87e16", "disturbance.p2_n=7.7e5"];
    let sigmas: Vec<f64> = (0..=15).map(|i| 2.0 * i as f64).collect();
    for law in ["off", "velocity", "delayed-displacement"] {
        let mut sets = base.to_vec();
        let law_set = format!("controller.law={law}");
        sets.push(&law_set);
        let sc = scenario(&sets);
        let pts = sim::sweep(&sc, Axis::Vertical, &sigmas).unwrap();
        let top = pts.iter().map(|p| p.amplitude_m).fold(0.0, f64::max);
        let (_, _, a0, a1) = largest_step(&pts, Direction::Up).unwrap();
        let jump = (a1 - a0).abs() / top;
        // Up and down agree point by point when there is no hysteresis.
        let up: Vec<f64> = pts.iter().filter(|p| p.direction == Direction::Up).map(|p| p.amplitude_m).collect();
        let mut down: Vec<f64> = pts.iter().filter(|p| p.direction == Direction::Down).map(|p| p.amplitude_m).collect();
        down.reverse();
        let hysteresis = up.iter().zip(&down).map(|(u, d)| (u - d).abs() / top).fold(0.0, f64::max);
        eprintln!("{law}: largest step {jump:.3} of the peak, largest up/down gap {hysteresis:.3}");
        if law == "off" {
            assert!(jump > 0.5 && hysteresis > 0.5, "the uncontrolled sweep jumps");
        } else {
            assert!(jump < 0.15 && hysteresis < 0.02, "{law}");
        }
    }
}

#[test]
fn the_horizontal_mode_is_not_destabilised() {
    for law in ["velocity", "delayed-displacement"] {
        let law_set = format!("controller.law={law}");
        // Forced horizontally at its resonance, beside the vertical jump case.
        let forced = |with: bool| {
            let mut sets = JUMP.to_vec();
            sets.push("disturbance.p1_n=5e5");
            if with {
                sets.push(&law_set);
            }
            simulate_inproc(&scenario(&sets), None).unwrap().x.amplitude()
        };
        let (off, on) = (forced(false), forced(true));
        assert!((on / off - 1.0).abs() < 0.02, "{law}: x {off:e} → {on:e}");
        // A free horizontal decay still decays.
        let sc = scenario(&["disturbance.p2_n=0", "sim.initial_x_m=1e-5", "sim.duration_s=1", &law_set]);
        let s = simulate_inproc(&sc, None).unwrap();
        assert!(s.x.amplitude() < 1e-7, "{law}: x after 1 s {:e}", s.x.amplitude());
    }
}

#[test]
fn laws_stay_stable_with_noise_quantisation_and_an_extra_sample_of_delay() {
    let off = run(&[]);
    let harsh =
        ["sensor.adc_bits=12", "sensor.probe_noise_m=1e-6", "sensor.accel_noise_m_s2=0.25", "actuator.delay_samples=2"];
    for (law, floor) in [("velocity", -18.0), ("delayed-displacement", -5.0)] {
        let mut extra = harsh.to_vec();
        let law_set = format!("controller.law={law}");
        extra.push(&law_set);
        let on = run(&extra);
        let gain = db(&on, &off);
        eprintln!("{law} with 12 bits, 5× noise, 2 samples of delay: {gain:.1} dB");
        assert!(gain <= floor, "{law}: {gain}");
        assert_eq!(on.fault_ticks, 0);
    }
}

/// The design targets: gain margin ≥ 6 dB, phase margin ≥ 30° with the
/// default piezo actuator, for both laws.
#[test]
fn default_designs_meet_their_margins() {
    for law in ["velocity", "delayed-displacement"] {
        let mut sets = JUMP.to_vec();
        let law_set = format!("controller.law={law}");
        sets.push(&law_set);
        let sc = scenario(&sets);
        let model = build_model(&sc.plant).unwrap();
        let g = margins(&design(&sc, &model).unwrap(), &model);
        eprintln!(
            "{law}: gain margin {:.1} dB at {:.0} Hz, phase margin {:.0}° at {:.0} Hz, delay margin {:.2} ms",
            g.gain_margin_db(),
            g.gain_margin_hz,
            g.phase_margin_deg,
            g.crossover_hz,
            1e3 * g.delay_margin_s
        );
        assert!(g.gain_margin_db() >= 6.0 && g.phase_margin_deg >= 30.0, "{law}: {g:?}");
    }
}

/// Whether a run's loop is unstable, from the actuator force: it grows to
/// half the limit (unstable), falls to 50 DAC steps (stable: below that the
/// DAC's quantisation, not the loop, sets the motion), or else the sign of
/// the slope of the log of each 10 ms window's peak over the run's second
/// half. The first 0.1 s (the start's fast transients) are skipped.
fn unstable(sc: &Scenario) -> bool {
    let mut lp = inproc_loop(sc).unwrap();
    let limit = lp.design().actuator.force_limit_n;
    let lsb = lp.design().actuator.dac_full_scale_n / 32768.0;
    let rate = sc.plant.control_rate_hz;
    let (window, skip) = ((0.01 * rate) as usize, (0.1 * rate) as usize);
    let mut peaks = Vec::new();
    let mut peak = 0.0f64;
    for k in 0..sc.periods(sc.duration_s) as usize {
        let Ok(row) = lp.step() else { return true };
        if k < skip {
            continue;
        }
        peak = peak.max(row.u_y_n.abs());
        if (k + 1) % window == 0 {
            if peak > 0.5 * limit {
                return true;
            }
            if peak < 50.0 * lsb {
                return false;
            }
            peaks.push(peak.ln());
            peak = 0.0;
        }
    }
    let tail = &peaks[peaks.len() / 2..];
    let n = tail.len() as f64;
    let (mt, my) = ((n - 1.0) / 2.0, tail.iter().sum::<f64>() / n);
    let slope: f64 = tail.iter().enumerate().map(|(i, y)| (i as f64 - mt) * (y - my)).sum();
    slope > 0.0
}

/// The velocity law designed for the scenario of `sets` as a law file: the
/// observer as a state space, the differentiator as one section
/// p (1 − z⁻¹) / (1 + q z⁻¹) (its Tustin form), the gain c_a.
fn velocity_as_data(sets: &[String]) -> String {
    let sc = Scenario::load(None, sets).unwrap();
    let model = build_model(&sc.plant).unwrap();
    let d = design(&sc, &model).unwrap();
    let lin = host::lti::LinearLaw::of(&d.board.law.law, 1e-4).unwrap();
    if lin.order() == 3 {
        return lin.to_toml(1.0 / sc.plant.control_rate_hz, "the velocity law with its observer");
    }
    // The differentiator's state space: C = (p, q), D = −p (host::lti).
    let (p, q) = (-lin.d[(0, 0)], lin.c[(0, 1)]);
    format!("inputs = [\"y_m\"]\ngain = {:e}\nsos = [[{:e}, {:e}, 0.0, 1.0, {:e}, 0.0]]\n", -lin.gain, p, -p, q)
}

/// The loop's stability limit, predicted from the sampled loop (the gain
/// margin, and the gain at which the closed-loop spectral radius reaches 1),
/// against the time domain (the factor on the law's gain at which the run's
/// vibration stops decaying, bisected): within 0.5 dB for every law on both
/// actuators, laws as data included (docs/control.md, "The sampled loop").
#[test]
fn the_sampled_loop_predicts_the_time_domain_stability_limit_within_half_a_db() {
    // Laws as data: the velocity law with its observer as one state space
    // (`mill-host law export`), and with its differentiator as one
    // second-order section; their gain key is controller.lti.gain.
    let dir = tempfile::tempdir().unwrap();
    let laws = [
        ("velocity", "observer", "controller.velocity_gain_n_s_m"),
        ("velocity", "differentiator", "controller.velocity_gain_n_s_m"),
        ("delayed-displacement", "observer", "controller.delay_gain_n_m"),
        ("lti", "observer", "controller.lti.gain"),
        ("lti", "differentiator", "controller.lti.gain"),
    ];
    for (law, estimator, key) in laws {
        for actuator in ["piezo", "hydraulic"] {
            let mut base = vec![
                format!("controller.law={law}"),
                format!("controller.estimator={estimator}"),
                format!("actuator.kind={actuator}"),
                "disturbance.p2_n=0".into(),
                "sensor.probe_noise_m=0".into(),
                "sensor.accel_noise_m_s2=0".into(),
                "controller.ramp_s=0".into(),
                "sim.duration_s=6".into(),
            ];
            if law == "lti" {
                base[0] = "controller.law=velocity".into();
                let file = dir.path().join(format!("{estimator}-{actuator}.toml"));
                std::fs::write(&file, velocity_as_data(&base)).unwrap();
                base.push(format!("controller.law_file={}", file.display()));
            }
            let sc = Scenario::load(None, &base).unwrap();
            let model = build_model(&sc.plant).unwrap();
            let d = design(&sc, &model).unwrap();
            let g = margins(&d, &model);
            let limit = host::sampled_loop::SampledLoop::new(&d, &model).gain_limit(1e4).unwrap();
            let gain = f64::from(d.board.law.law.gain());
            // Start where the force is well inside the linear range of the
            // loop: far above the DAC's step, far below the limit.
            let a = &d.actuator;
            let force = (0.5 * a.force_limit_n * 50.0 * a.dac_full_scale_n / 32768.0).sqrt();
            let per_m = g.gain_margin
                * match law {
                    "velocity" | "lti" => gain * model.modal.omega2_rad_s,
                    _ => gain,
                };
            let at = |db: f64| {
                let mut sets = base.clone();
                sets.push(format!("sim.initial_y_m={}", force / per_m));
                sets.push(format!("{key}={}", gain * g.gain_margin * 10f64.powf(db / 20.0)));
                unstable(&Scenario::load(None, &sets).unwrap())
            };
            // Bracket the time domain's limit at ±2 dB of the prediction, then bisect.
            let (mut lo, mut hi) = (-2.0, 2.0);
            assert!(!at(lo) && at(hi), "{law}, {actuator}: not bracketed by ±2 dB");
            for _ in 0..8 {
                let mid = 0.5 * (lo + hi);
                if at(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            let measured = 0.5 * (lo + hi);
            eprintln!(
                "{law} ({estimator}), {actuator}: gain margin {:.2} dB at {:.1} Hz (spectral radius 1 at {:.2} dB); time domain {:+.3} dB from it",
                g.gain_margin_db(),
                g.gain_margin_hz,
                20.0 * limit.log10(),
                measured
            );
            assert!((20.0 * limit.log10() - g.gain_margin_db()).abs() < 0.05, "{law}, {actuator}: two predictions");
            assert!(measured.abs() < 0.5, "{law}, {actuator}: time domain {measured:+.3} dB from the prediction");
        }
    }
}

#[test]
fn enabling_mid_run_is_bumpless_and_an_interlock_ramps_the_force_to_zero() {
    // The command around the switch-on at 1 s, with the ramp and without.
    let commands = |ramp_s: f64| {
        let sc = scenario(&[
            "force.b7=1.87e16",
            "controller.law=velocity",
            "controller.enable_at_s=1.0",
            "controller.interlock_at_s=2.0",
            "sim.duration_s=2.2",
            "sensor.probe_noise_m=0",
            "sensor.accel_noise_m_s2=0",
            &format!("controller.ramp_s={ramp_s}"),
        ]);
        let mut lp = inproc_loop(&sc).unwrap();
        let cmd: Vec<f64> = (0..sc.periods(sc.duration_s)).map(|_| lp.step().unwrap().u_cmd_n).collect();
        (sc, cmd)
    };
    let (sc, cmd) = commands(0.05);
    let (_, hard) = commands(0.0);
    let rate = sc.plant.control_rate_hz;
    let at = |s: f64| (s * rate).round() as usize;
    assert!(cmd[..at(1.0)].iter().all(|&u| u == 0.0), "disabled: no force");
    // Switched on hard, the first command is a step to the full law on the
    // 0.36 mm vibration (c_a·ẏ ≈ 1e7 N, held to 1 MN in one tick by the rate
    // limit); ramped, it is one ramp increment (1/500) of the demand.
    let kick = |c: &[f64]| c[at(1.0)].abs();
    eprintln!("switch-on step: ramped {:.3e} N, hard {:.3e} N", kick(&cmd), kick(&hard));
    assert!(kick(&hard) >= 0.5e6, "the hard switch kicks");
    assert!(kick(&cmd) < 0.02 * kick(&hard), "the ramp does not");
    // After the interlock the force ramps to zero (not a cut: halfway down
    // the ramp about half of it is left) and stays there.
    let full = cmd[at(1.5)..at(2.0)].iter().map(|u| u.abs()).fold(0.0, f64::max);
    let n = (sc.controller.fault_ramp_s * rate).round() as usize;
    let start = at(2.0);
    let middle = cmd[start + 2 * n / 5..start + 3 * n / 5].iter().map(|u| u.abs()).fold(0.0, f64::max);
    eprintln!("interlock: running {full:.3e} N, halfway down the ramp {middle:.3e} N");
    assert!(middle > 0.2 * full && middle < 0.9 * full);
    let lsb = 1.5e6 / 32768.0;
    assert!(cmd[start + n + 1..].iter().all(|u| u.abs() <= lsb), "safe state: zero force");
}
