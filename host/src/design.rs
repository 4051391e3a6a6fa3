//! From a scenario and its model to the board's configuration: the gain and
//! delay design of the damping laws (rules in `docs/control.md`).

use firmware::{BoardConfig, DetectorConfig};
use shared::control::{
    design_delay_gain, design_observer, design_velocity_gain, DelayConfig, Detection, EnableMode, Field, LawConfig,
    LawKind, LawParams, OutputConfig, VelocityConfig,
};
use shared::devices::{ActuatorConfig, ActuatorKind};
use shared::plant::Model;

use crate::scenario::{InputError, Retune, Scenario};

/// The stuck-sensor check by default: 50 unchanged samples (5 ms at 10 kHz)
/// when the probe's noise moves its code every sample (rms ≥ 1 LSB; the chance
/// that a live channel repeats its code 50 times is then below 1e-20), off
/// otherwise: a noiseless simulated probe at rest repeats its code.
pub fn default_stuck_samples(sensor: &shared::devices::SensorConfig) -> u16 {
    let lsb = 2.0 * sensor.full_scale[0] / f64::from(1u32 << sensor.bits);
    if sensor.noise_rms[0] >= lsb {
        50
    } else {
        0
    }
}

/// Default target damping ratio of the velocity law.
pub const VELOCITY_TARGET_ZETA: f64 = 0.08;
/// Default target damping ratio of the delayed-displacement law.
pub const DELAY_TARGET_ZETA: f64 = 0.012;

/// The designed controller and the numbers behind it.
#[derive(Clone, Copy, Debug)]
pub struct Design {
    /// What the board runs.
    pub board: BoardConfig,
    /// The plant-side actuator.
    pub actuator: ActuatorConfig,
    /// Phase lag of the loop at ω2 (transport delay, hold, actuator), rad.
    pub loop_lag_rad: f64,
    /// Target ζ used (if a gain was designed).
    pub target_damping_ratio: Option<f64>,
}

/// Phase lag of the actuator at ω: first order atan(ω/ω_c); second order
/// atan2(2ζr, 1 − r²).
pub fn actuator_lag(a: &ActuatorConfig, omega: f64) -> f64 {
    let wc = std::f64::consts::TAU * a.bandwidth_hz;
    match a.kind {
        ActuatorKind::Piezo => (omega / wc).atan(),
        ActuatorKind::Hydraulic => {
            let r = omega / wc;
            (2.0 * a.damping_ratio * r).atan2(1.0 - r * r)
        }
    }
}

/// Designs the board's configuration for `sc` on `model`.
pub fn design(sc: &Scenario, model: &Model) -> Result<Design, InputError> {
    let c = &sc.controller;
    let stands = sc.plant.strip.stands;
    if c.stand > stands {
        return Err(InputError(format!(
            "controller.stand = {}: the scenario rolls {stands} stand(s); allowed: 0 (the last) or 1..={stands}",
            c.stand
        )));
    }
    let actuator = sc.actuator.resolve();
    let t = 1.0 / sc.plant.control_rate_hz;
    let (m, w, alpha) = (model.mill.mass_kg, model.modal.omega2_rad_s, model.modal.alpha2_1_s);
    // The command of sample k acts after the transport delay, held for a
    // period (half a period of lag on average), through the actuator.
    let lag = w * t * (f64::from(actuator.delay_samples) + 0.5) + actuator_lag(&actuator, w);
    let zeta0 = alpha / (2.0 * w);
    let target = |default: f64| -> Result<f64, InputError> {
        let z = c.target_damping_ratio.unwrap_or(default);
        if z <= zeta0 {
            return Err(InputError(format!(
                "controller.target_damping_ratio = {z}: must exceed the mode's own ζ2 = {zeta0:.5}"
            )));
        }
        Ok(z)
    };
    let output = OutputConfig {
        dc_reject_hz: c.dc_reject_hz as f32,
        force_limit_n: c.force_limit_n.unwrap_or(actuator.force_limit_n) as f32,
        rate_limit_n_s: c.rate_limit_n_s as f32,
        ramp_s: c.ramp_s as f32,
        fault_ramp_s: c.fault_ramp_s as f32,
    };
    let mut used_target = None;
    let params = match c.law {
        LawKind::Off => LawParams::Off,
        LawKind::Velocity => {
            let noise = sc.sensor.noise_rms;
            let [l1, l2] = design_observer(t, noise[0], noise[1], c.observer_hz);
            let gain = match c.velocity_gain_n_s_m {
                Some(g) => g,
                None => {
                    let z = target(VELOCITY_TARGET_ZETA)?;
                    used_target = Some(z);
                    // The loop's lag leaves cos(lag) of this as damping; the
                    // rule does not boost the gain for it, which would trade
                    // the gain margin away (measured: the hydraulic loop, 72°
                    // of lag, goes unstable at 1/cos(72°) = 3.2×).
                    design_velocity_gain(m, w, alpha, z)
                }
            };
            LawParams::Velocity(VelocityConfig {
                gain_n_s_m: gain as f32,
                estimator: c.estimator,
                observer_gains: [l1 as f32, l2 as f32],
                differentiator_hz: c.differentiator_hz as f32,
            })
        }
        LawKind::DelayedDisplacement => {
            // Best delay: the loop's total phase a quarter period (maximum damping).
            let tau = c.delay_s.unwrap_or(((std::f64::consts::FRAC_PI_2 - lag) / w).max(0.0));
            let samples = (tau / t).round();
            if samples > shared::control::MAX_DELAY_SAMPLES as f64 {
                return Err(InputError(format!(
                    "controller.delay_s = {tau}: the delay line holds at most {} samples ({:.4} s at this rate)",
                    shared::control::MAX_DELAY_SAMPLES,
                    shared::control::MAX_DELAY_SAMPLES as f64 * t
                )));
            }
            let gain = match c.delay_gain_n_m {
                Some(g) => g,
                None => {
                    let z = target(DELAY_TARGET_ZETA)?;
                    used_target = Some(z);
                    let phase_tau = samples * t + lag / w;
                    let g = design_delay_gain(m, w, alpha, z, phase_tau);
                    if g == 0.0 {
                        return Err(InputError(format!(
                            "controller.delay_s = {tau}: the loop phase ω2τ + lag is a multiple of π, the delayed law adds no damping"
                        )));
                    }
                    g
                }
            };
            LawParams::DelayedDisplacement(DelayConfig {
                gain_n_m: gain as f32,
                delay_samples: samples as u16,
                washout_hz: c.washout_hz as f32,
            })
        }
        LawKind::Lti => LawParams::Lti(crate::lti::board_law(&c.lti, t)?),
    };
    let law = LawConfig { period_s: t as f32, law: params, output };
    let fs = sc.sensor.full_scale;
    let board = BoardConfig {
        law,
        adc_full_scale: [fs[0] as f32, fs[1] as f32, fs[2] as f32, fs[3] as f32],
        dac_full_scale_n: actuator.dac_full_scale_n as f32,
        bad_sample_tolerance: c.bad_sample_tolerance,
        stuck_samples: c.stuck_samples.unwrap_or_else(|| default_stuck_samples(&sc.sensor)),
        detector: design_detector(sc, w, t)?,
        enable: c.enable,
    };
    shared::control::Law::new(board.law).map_err(|e| {
        // The command limit defaults to the actuator's: name the key that set it.
        let key = match e.field {
            Field::ForceLimit if c.force_limit_n.is_none() => "actuator.force_limit_n",
            field => key(field),
        };
        InputError(format!("{key}: {}", e.allowed))
    })?;
    if shared::devices::ActuatorModel::new(actuator, t).is_none() {
        return Err(InputError(
            "actuator: the configuration is outside the model (hydraulic damping_ratio must be in (0, 1))".into(),
        ));
    }
    let design = Design { board, actuator, loop_lag_rad: lag, target_damping_ratio: used_target };
    // The schedule is checked with the rest, before any link is opened.
    schedule(sc, &design)?;
    Ok(design)
}

/// A retune of the board at a tick: the law it runs from that tick on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScheduledRetune {
    /// The first tick boundary at or after the entry's `at_s`.
    pub tick: u64,
    /// The law.
    pub law: LawParams,
}

/// The scenario's `[[controller.schedule]]` as the board's retunes, checked
/// before the run: each inside the run, each law through the checks of
/// `controller.law_file` ([`crate::lti::board_law`]) and the board's own
/// ([`LawParams::check`]); a gain retunes the law running at that time.
pub fn schedule(sc: &Scenario, design: &Design) -> Result<Vec<ScheduledRetune>, InputError> {
    let rate = sc.plant.control_rate_hz;
    let ticks = sc.periods(sc.duration_s);
    let mut law = design.board.law.law;
    let mut out = Vec::with_capacity(sc.controller.schedule.len());
    for (i, e) in sc.controller.schedule.iter().enumerate() {
        let at = format!("controller.schedule[{i}]");
        // Tick k starts at k / rate; the margin keeps a time given as an
        // exact tick (0.5 s at 10 kHz) on that tick despite its rounding.
        let tick = (e.at_s * rate - 1e-6).ceil().max(0.0) as u64;
        if tick >= ticks {
            return Err(InputError(format!(
                "{at}.at_s = {}: must be inside the run (before sim.duration_s = {})",
                e.at_s, sc.duration_s
            )));
        }
        law = match &e.change {
            Retune::Law(spec) => LawParams::Lti(
                crate::lti::board_law(spec, 1.0 / rate).map_err(|e| InputError(format!("{at}: {}", e.0)))?,
            ),
            Retune::Gain(_) if law == LawParams::Off => {
                return Err(InputError(format!("{at}.gain: the law running then is off: it has no gain to retune")))
            }
            Retune::Gain(g) => law.with_gain(*g as f32),
        };
        law.check().map_err(|e| InputError(format!("{at}: {}: {}", key(e.field), e.allowed)))?;
        out.push(ScheduledRetune { tick, law });
    }
    Ok(out)
}

/// The law's parameters in a few words (the run's controller line).
pub fn describe(law: &LawConfig) -> String {
    match &law.law {
        LawParams::Off => String::new(),
        LawParams::Velocity(v) => format!("c_a = {:.3e} N·s/m", v.gain_n_s_m),
        LawParams::DelayedDisplacement(d) => format!(
            "g = {:.3e} N/m, τ = {:.2} ms",
            d.gain_n_m,
            1e3 * f64::from(d.delay_samples) * f64::from(law.period_s)
        ),
        LawParams::Lti(l) => {
            let form = match &l.form {
                shared::control::LtiForm::StateSpace { .. } => format!("state space of order {}", l.order()),
                shared::control::LtiForm::Sections(s) => format!("{} second-order sections", s.len()),
            };
            let inputs: Vec<&str> = l.inputs.as_slice().iter().map(|s| shared::Words::as_str(*s)).collect();
            format!("{form} on {}, gain {:.4e}", inputs.join(", "), l.gain)
        }
    }
}

/// The scenario key of a configuration field the law refuses (the one
/// place a board's [`Field`] is named for the user).
pub fn key(field: Field) -> &'static str {
    match field {
        Field::ControlRate => "sim.control_rate_hz",
        Field::ForceLimit => "controller.force_limit_n",
        Field::RateLimit => "controller.rate_limit_n_s",
        Field::DcReject => "controller.dc_reject_hz",
        Field::Ramp => "controller.ramp_s",
        Field::FaultRamp => "controller.fault_ramp_s",
        Field::VelocityGain => "controller.velocity_gain_n_s_m",
        Field::DifferentiatorBandwidth => "controller.differentiator_hz",
        Field::ObserverGains => "controller.observer_hz",
        Field::Delay => "controller.delay_s",
        Field::DelayGain => "controller.delay_gain_n_m",
        Field::Washout => "controller.washout_hz",
        Field::LtiInputs => "controller.lti.inputs",
        Field::LtiShape | Field::LtiEntry => "controller.lti",
        Field::LtiGain => "controller.lti.gain",
    }
}

/// The chatter detector (`firmware::detector`): a band-pass around the
/// vertical mode ω2 (RBJ, unit gain at ω2, Q = f2 / bandwidth), a one-pole
/// average of its square with weight 1 − exp(−T/τ), and the squared
/// thresholds (a sinusoid of amplitude A in the band has mean square A²/2, so
/// the thresholds are rms). Off (`controller.detect = off`): all zero.
pub fn design_detector(sc: &Scenario, omega2_rad_s: f64, t: f64) -> Result<DetectorConfig, InputError> {
    let c = &sc.controller;
    if c.detect == Detection::Off {
        if c.enable == EnableMode::OnDetect {
            return Err(InputError("controller.enable = on-detect: needs controller.detect = on".into()));
        }
        return Ok(DetectorConfig::default());
    }
    let on = c.detect_threshold_m;
    let off = c.detect_release_m.unwrap_or(0.5 * on);
    if !(off < on) {
        return Err(InputError(format!(
            "controller.detect_release_m = {off:e}: must be below controller.detect_threshold_m = {on:e}"
        )));
    }
    let w0 = omega2_rad_s * t;
    let q = omega2_rad_s / std::f64::consts::TAU / c.detect_bandwidth_hz;
    if !(w0 > 0.0 && w0 < std::f64::consts::PI && q > 0.5) {
        return Err(InputError(format!(
            "controller.detect_bandwidth_hz = {}: the band around ω2 = {omega2_rad_s:.1} rad/s must be narrower than 2·f2, below the Nyquist frequency",
            c.detect_bandwidth_hz
        )));
    }
    let alpha = w0.sin() / (2.0 * q);
    Ok(DetectorConfig {
        enabled: true,
        b0: (alpha / (1.0 + alpha)) as f32,
        a1: (-2.0 * w0.cos() / (1.0 + alpha)) as f32,
        a2: ((1.0 - alpha) / (1.0 + alpha)) as f32,
        energy_weight: (1.0 - (-t / c.detect_time_constant_s).exp()) as f32,
        on_m2: (on * on) as f32,
        off_m2: (off * off) as f32,
        hold_ticks: (c.detect_hold_s / t).round() as u32,
    })
}
