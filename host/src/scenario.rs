//! Scenarios: TOML files and `--set KEY=VALUE` overrides, checked against one
//! table of keys ([`KEYS`]) for name, type and range. Physical consistency
//! (y_d < y_e, a neutral point, a positive stiffness) is checked where the
//! model is built, in `shared`, and reported with the key it concerns.

use std::fmt;
use std::path::Path;

use shared::coefficients::MixedTerms;
use shared::control::{Detection, EnableMode, Estimator, LawKind};
use shared::devices::{ActuatorConfig, ActuatorKind, SensorConfig};
use shared::force::NeutralPoint;
use shared::plant::{Fidelity, PlantSpec};
use shared::{Axis, Words};

use shared::channel::{ChannelFaults, DELAY_TICKS_MAX};

use crate::text::{clip, parse_range, read_bounded, short_number};

/// What a key accepts, where it stores it and where it reads it back: a key
/// is one entry of [`KEYS`], so that its range, its help, its field and its
/// getter cannot drift apart. A getter gives `None` for a value that is not
/// set (the design, the actuator's kind or the run's end decides it then).
#[derive(Clone, Copy, Debug)]
pub enum Kind {
    /// A finite real between min and max; `open_min`/`open_max` exclude the end.
    Real {
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
        /// Whether min itself is excluded.
        open_min: bool,
        /// Whether max itself is excluded.
        open_max: bool,
        /// Stores the checked value.
        set: fn(&mut Scenario, f64),
        /// Reads it back.
        get: fn(&Scenario) -> Option<f64>,
    },
    /// An integer in [min, max].
    Integer {
        /// Lower bound.
        min: i64,
        /// Upper bound.
        max: i64,
        /// Stores the checked value.
        set: fn(&mut Scenario, i64),
        /// Reads it back.
        get: fn(&Scenario) -> Option<i64>,
    },
    /// One of a set of words.
    Choice {
        /// The words (an enum's table in `shared`).
        words: &'static [&'static str],
        /// Stores the checked word.
        set: fn(&mut Scenario, &str),
        /// Reads it back.
        get: fn(&Scenario) -> Option<&'static str>,
    },
    /// A range `MIN:MAX:N` (a string).
    Range {
        /// Stores the detunings.
        set: fn(&mut Scenario, Vec<f64>),
        /// Reads them back.
        get: fn(&Scenario) -> Option<Vec<f64>>,
    },
}

impl Kind {
    /// What is accepted, as `mill-host keys` and the errors show it.
    pub fn range(&self) -> String {
        match *self {
            Kind::Real { min, max, open_min, open_max, .. } => {
                format!("{}{min:e}, {max:e}{}", if open_min { "(" } else { "[" }, if open_max { ")" } else { "]" })
            }
            Kind::Integer { min, max, .. } => format!("[{min}, {max}]"),
            Kind::Choice { words, .. } => words.join("|"),
            Kind::Range { .. } => "\"MIN:MAX:N\"".into(),
        }
    }
}

/// One scenario key.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// Dotted name, SI unit in the suffix.
    pub name: &'static str,
    /// One line for `--help` and the docs.
    pub help: &'static str,
    /// Whether the FMU offers it as a parameter: a key of the plant, its
    /// sensors or its actuator model as instantiated (not the run's
    /// controls, the board's law, the link or the injected faults).
    pub fmu: bool,
    /// Accepted values, the field they set and its getter.
    pub kind: Kind,
}

impl Key {
    /// The key's value in `sc`, as a file or a `--set` would give it to
    /// [`Scenario::apply`]; `None` when it is not set.
    pub fn get(&self, sc: &Scenario) -> Option<toml::Value> {
        Some(match self.kind {
            Kind::Real { get, .. } => toml::Value::Float(get(sc)?),
            Kind::Integer { get, .. } => toml::Value::Integer(get(sc)?),
            Kind::Choice { get, .. } => toml::Value::String(get(sc)?.to_owned()),
            Kind::Range { get, .. } => {
                let v = get(sc)?;
                toml::Value::String(format!("{}:{}:{}", v.first()?, v.last()?, v.len()))
            }
        })
    }
}

type Set<T> = fn(&mut Scenario, T);
type Get<T> = fn(&Scenario) -> Option<T>;

const fn real(min: f64, max: f64, set: Set<f64>, get: Get<f64>) -> Kind {
    Kind::Real { min, max, open_min: false, open_max: false, set, get }
}
const fn pos(max: f64, set: Set<f64>, get: Get<f64>) -> Kind {
    Kind::Real { min: 0.0, max, open_min: true, open_max: false, set, get }
}
const fn nonneg(max: f64, set: Set<f64>, get: Get<f64>) -> Kind {
    real(0.0, max, set, get)
}
/// Both ends excluded.
const fn open(min: f64, max: f64, set: Set<f64>, get: Get<f64>) -> Kind {
    Kind::Real { min, max, open_min: true, open_max: true, set, get }
}
const fn coeff(set: Set<f64>, get: Get<f64>) -> Kind {
    real(-1e22, 1e22, set, get)
}
const fn probability(set: Set<f64>, get: Get<f64>) -> Kind {
    real(0.0, 1.0, set, get)
}
const fn int(min: i64, max: i64, set: Set<i64>, get: Get<i64>) -> Kind {
    Kind::Integer { min, max, set, get }
}

/// Every key a scenario may set. The defaults are in `shared::params` (Table 1
/// plus the documented assumptions) and [`Scenario::default`].
#[rustfmt::skip]
pub const KEYS: &[Key] = &[
    Key { name: "mill.mass_kg", help: "equivalent work-roll mass m1", fmu: true, kind: pos(1e8, |s, x| s.plant.mill.mass_kg = x, |s| Some(s.plant.mill.mass_kg)) },
    Key { name: "mill.entry_thickness_m", help: "strip entry thickness y_e", fmu: true, kind: pos(0.5, |s, x| s.plant.mill.entry_thickness_m = x, |s| Some(s.plant.mill.entry_thickness_m)) },
    Key { name: "mill.exit_thickness_m", help: "strip exit thickness y_d (< y_e)", fmu: true, kind: pos(0.5, |s, x| s.plant.mill.exit_thickness_m = x, |s| Some(s.plant.mill.exit_thickness_m)) },
    Key { name: "mill.roll_radius_m", help: "work-roll radius R", fmu: true, kind: pos(5.0, |s, x| s.plant.mill.roll_radius_m = x, |s| Some(s.plant.mill.roll_radius_m)) },
    Key { name: "mill.roll_speed_m_s", help: "roll surface speed v_R", fmu: true, kind: pos(50.0, |s, x| s.plant.mill.roll_speed_m_s = x, |s| Some(s.plant.mill.roll_speed_m_s)) },
    Key { name: "mill.yield_stress_pa", help: "deformation resistance σ", fmu: true, kind: pos(5e9, |s, x| s.plant.mill.yield_stress_pa = x, |s| Some(s.plant.mill.yield_stress_pa)) },
    Key { name: "mill.back_tension_pa", help: "back tension s (< σ)", fmu: true, kind: nonneg(5e9, |s, x| s.plant.mill.back_tension_pa = x, |s| Some(s.plant.mill.back_tension_pa)) },
    Key { name: "mill.strip_width_m", help: "strip width", fmu: true, kind: pos(5.0, |s, x| s.plant.mill.strip_width_m = x, |s| Some(s.plant.mill.strip_width_m)) },
    Key { name: "mill.k1_n_m", help: "horizontal stiffness k1", fmu: true, kind: pos(1e14, |s, x| s.plant.mill.k1_n_m = x, |s| Some(s.plant.mill.k1_n_m)) },
    Key { name: "mill.k2_n_m", help: "vertical stiffness k2", fmu: true, kind: pos(1e14, |s, x| s.plant.mill.k2_n_m = x, |s| Some(s.plant.mill.k2_n_m)) },
    Key { name: "mill.c1_n_s_m", help: "horizontal damping c1", fmu: true, kind: nonneg(1e10, |s, x| s.plant.mill.c1_n_s_m = x, |s| Some(s.plant.mill.c1_n_s_m)) },
    Key { name: "mill.c2_n_s_m", help: "vertical damping c2", fmu: true, kind: nonneg(1e10, |s, x| s.plant.mill.c2_n_s_m = x, |s| Some(s.plant.mill.c2_n_s_m)) },
    Key { name: "lubrication.viscosity_pa_s", help: "emulsion viscosity μ0", fmu: true, kind: pos(1e3, |s, x| s.plant.lubrication.viscosity_pa_s = x, |s| Some(s.plant.lubrication.viscosity_pa_s)) },
    Key { name: "lubrication.pressure_viscosity_1_pa", help: "Barus coefficient γ", fmu: true, kind: pos(1e-6, |s, x| s.plant.lubrication.pressure_viscosity_1_pa = x, |s| Some(s.plant.lubrication.pressure_viscosity_1_pa)) },
    Key { name: "lubrication.contact_ratio", help: "contact ratio λ (dry share)", fmu: true, kind: real(0.0, 1.0, |s, x| s.plant.lubrication.contact_ratio = x, |s| Some(s.plant.lubrication.contact_ratio)) },
    Key { name: "force.a1", help: "override ∂F_x/∂x (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[0] = Some(x), |s| s.plant.overrides.a[0]) },
    Key { name: "force.a2", help: "override ∂F_x/∂y (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[1] = Some(x), |s| s.plant.overrides.a[1]) },
    Key { name: "force.a3", help: "override ∂F_x/∂ẋ (N·s/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[2] = Some(x), |s| s.plant.overrides.a[2]) },
    Key { name: "force.a4", help: "override ∂F_x/∂ẏ (N·s/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[3] = Some(x), |s| s.plant.overrides.a[3]) },
    Key { name: "force.a5", help: "override ∂F_x/∂z (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[4] = Some(x), |s| s.plant.overrides.a[4]) },
    Key { name: "force.a6", help: "override x³ coefficient of F_x (N/m³)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[5] = Some(x), |s| s.plant.overrides.a[5]) },
    Key { name: "force.a7", help: "override y³ coefficient of F_x (N/m³)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[6] = Some(x), |s| s.plant.overrides.a[6]) },
    Key { name: "force.b1", help: "override ∂F_y/∂x (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[0] = Some(x), |s| s.plant.overrides.b[0]) },
    Key { name: "force.b2", help: "override ∂F_y/∂y (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[1] = Some(x), |s| s.plant.overrides.b[1]) },
    Key { name: "force.b3", help: "override ∂F_y/∂ẋ (N·s/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[2] = Some(x), |s| s.plant.overrides.b[2]) },
    Key { name: "force.b4", help: "override ∂F_y/∂ẏ (N·s/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[3] = Some(x), |s| s.plant.overrides.b[3]) },
    Key { name: "force.b5", help: "override ∂F_y/∂z (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[4] = Some(x), |s| s.plant.overrides.b[4]) },
    Key { name: "force.b6", help: "override x³ coefficient of F_y (N/m³)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[5] = Some(x), |s| s.plant.overrides.b[5]) },
    Key { name: "force.b7", help: "override y³ coefficient of F_y (N/m³)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[6] = Some(x), |s| s.plant.overrides.b[6]) },
    Key { name: "force.neutral_point", help: "neutral point of a moving gap: continuity (pressure continuous, entry speed floats) or paper (Eq. 15 literally, entry speed frozen)", fmu: false, kind: Kind::Choice { words: NeutralPoint::WORDS, set: |s, w| s.plant.lubrication.neutral_point = word(w), get: |s| Some(s.plant.lubrication.neutral_point.as_str()) } },
    Key { name: "force.mixed_terms", help: "reduced model: off (Eq. 31 as the paper) or on (Eq. 31 extended by the quadratic and cubic terms in ẋ and the film, and their products with y, ẏ, derived from the slab force; docs/model.md §3.9); the full model has them anyway", fmu: false, kind: Kind::Choice { words: MixedTerms::WORDS, set: |s, w| s.plant.mixed_terms = word(w), get: |s| Some(s.plant.mixed_terms.as_str()) } },
    Key { name: "disturbance.p1_n", help: "horizontal disturbance amplitude P1", fmu: true, kind: nonneg(1e9, |s, x| s.plant.disturbance.p1_n = x, |s| Some(s.plant.disturbance.p1_n)) },
    Key { name: "disturbance.p2_n", help: "vertical disturbance amplitude P2", fmu: true, kind: nonneg(1e9, |s, x| s.plant.disturbance.p2_n = x, |s| Some(s.plant.disturbance.p2_n)) },
    Key { name: "disturbance.sigma1_rad_s", help: "horizontal detuning σ1 = Ω1 − ω1", fmu: true, kind: real(-1e4, 1e4, |s, x| s.plant.disturbance.sigma1_rad_s = x, |s| Some(s.plant.disturbance.sigma1_rad_s)) },
    Key { name: "disturbance.sigma2_rad_s", help: "vertical detuning σ2 = Ω2 − ω2", fmu: true, kind: real(-1e4, 1e4, |s, x| s.plant.disturbance.sigma2_rad_s = x, |s| Some(s.plant.disturbance.sigma2_rad_s)) },
    Key { name: "sim.control_rate_hz", help: "control rate (one plant period per tick)", fmu: true, kind: real(100.0, 1e6, |s, x| s.plant.control_rate_hz = x, |s| Some(s.plant.control_rate_hz)) },
    Key { name: "sim.plant_substeps", help: "plant sub-steps per control period", fmu: true, kind: int(1, 1000, |s, i| s.plant.substeps = i as u32, |s| Some(i64::from(s.plant.substeps))) },
    Key { name: "sim.duration_s", help: "simulated time", fmu: false, kind: pos(3600.0, |s, x| s.duration_s = x, |s| Some(s.duration_s)) },
    Key { name: "sim.model", help: "reduced (Taylor, Eq. 27) or full (slab forces)", fmu: true, kind: Kind::Choice { words: Fidelity::WORDS, set: |s, w| s.plant.fidelity = word(w), get: |s| Some(s.plant.fidelity.as_str()) } },
    Key { name: "sim.record_every", help: "trace decimation, in control periods", fmu: false, kind: int(1, 1_000_000, |s, i| s.record_every = i as u32, |s| Some(i64::from(s.record_every))) },
    Key { name: "sim.initial_x_m", help: "initial horizontal displacement", fmu: true, kind: real(-0.01, 0.01, |s, x| s.plant.initial_m[0] = x, |s| Some(s.plant.initial_m[0])) },
    Key { name: "sim.initial_y_m", help: "initial vertical displacement", fmu: true, kind: real(-0.01, 0.01, |s, x| s.plant.initial_m[1] = x, |s| Some(s.plant.initial_m[1])) },
    Key { name: "sweep.settle_s", help: "time to settle at each detuning of a sweep", fmu: false, kind: pos(60.0, |s, x| s.settle_s = x, |s| Some(s.settle_s)) },
    Key { name: "controller.law", help: "damping law of the firmware", fmu: false, kind: Kind::Choice { words: LawKind::WORDS, set: |s, w| s.controller.law = word(w), get: |s| Some(s.controller.law.as_str()) } },
    Key { name: "controller.target_damping_ratio", help: "design the gain for this ζ of the vertical mode (default 0.08 velocity, 0.012 delayed)", fmu: false, kind: pos(0.5, |s, x| s.controller.target_damping_ratio = Some(x), |s| s.controller.target_damping_ratio) },
    Key { name: "controller.velocity_gain_n_s_m", help: "velocity gain c_a, instead of the design", fmu: false, kind: real(-1e10, 1e10, |s, x| s.controller.velocity_gain_n_s_m = Some(x), |s| s.controller.velocity_gain_n_s_m) },
    Key { name: "controller.delay_gain_n_m", help: "delayed-displacement gain g, instead of the design", fmu: false, kind: real(-1e12, 1e12, |s, x| s.controller.delay_gain_n_m = Some(x), |s| s.controller.delay_gain_n_m) },
    Key { name: "controller.delay_s", help: "delay τ (default: quarter period less the loop's lag)", fmu: false, kind: nonneg(0.05, |s, x| s.controller.delay_s = Some(x), |s| s.controller.delay_s) },
    Key { name: "controller.estimator", help: "velocity from probe + accelerometer, or probe alone", fmu: false, kind: Kind::Choice { words: Estimator::WORDS, set: |s, w| s.controller.estimator = word(w), get: |s| Some(s.controller.estimator.as_str()) } },
    Key { name: "controller.observer_hz", help: "observer bandwidth when the sensor noise is zero (else Kalman)", fmu: false, kind: pos(5000.0, |s, x| s.controller.observer_hz = x, |s| Some(s.controller.observer_hz)) },
    Key { name: "controller.differentiator_hz", help: "differentiator bandwidth", fmu: false, kind: pos(50_000.0, |s, x| s.controller.differentiator_hz = x, |s| Some(s.controller.differentiator_hz)) },
    Key { name: "controller.washout_hz", help: "displacement washout of the delayed law", fmu: false, kind: nonneg(100.0, |s, x| s.controller.washout_hz = x, |s| Some(s.controller.washout_hz)) },
    Key { name: "controller.dc_reject_hz", help: "DC rejection of the command (0: off)", fmu: false, kind: nonneg(100.0, |s, x| s.controller.dc_reject_hz = x, |s| Some(s.controller.dc_reject_hz)) },
    Key { name: "controller.force_limit_n", help: "command limit (default: the actuator's)", fmu: false, kind: pos(1e8, |s, x| s.controller.force_limit_n = Some(x), |s| s.controller.force_limit_n) },
    Key { name: "controller.rate_limit_n_s", help: "command rate limit", fmu: false, kind: pos(1e13, |s, x| s.controller.rate_limit_n_s = x, |s| Some(s.controller.rate_limit_n_s)) },
    Key { name: "controller.ramp_s", help: "bumpless enable/disable ramp", fmu: false, kind: nonneg(10.0, |s, x| s.controller.ramp_s = x, |s| Some(s.controller.ramp_s)) },
    Key { name: "controller.fault_ramp_s", help: "ramp to zero force on a fault (safe state)", fmu: false, kind: nonneg(10.0, |s, x| s.controller.fault_ramp_s = x, |s| Some(s.controller.fault_ramp_s)) },
    Key { name: "controller.enable_at_s", help: "the supervisory enable goes high at this time", fmu: false, kind: nonneg(3600.0, |s, x| s.controller.enable_at_s = x, |s| Some(s.controller.enable_at_s)) },
    Key { name: "controller.disable_at_s", help: "the supervisory enable goes low at this time", fmu: false, kind: nonneg(3600.0, |s, x| s.controller.disable_at_s = Some(x), |s| s.controller.disable_at_s) },
    Key { name: "controller.interlock_at_s", help: "an external interlock (fault) from this time", fmu: false, kind: nonneg(3600.0, |s, x| s.controller.interlock_at_s = Some(x), |s| s.controller.interlock_at_s) },
    Key { name: "controller.bad_sample_tolerance", help: "consecutive bad samples held before the fault latches (default 3)", fmu: false, kind: int(0, 1000, |s, i| s.controller.bad_sample_tolerance = i as u16, |s| Some(i64::from(s.controller.bad_sample_tolerance))) },
    Key { name: "controller.stuck_samples", help: "unchanged samples that make a sensor stuck (default 50 with probe noise ≥ 1 LSB, else 0: off)", fmu: false, kind: int(0, 60_000, |s, i| s.controller.stuck_samples = Some(i as u16), |s| s.controller.stuck_samples.map(i64::from)) },
    Key { name: "controller.detect", help: "the board's chatter detector: off (default) or on (raises the CHATTER status bit while on)", fmu: false, kind: Kind::Choice { words: Detection::WORDS, set: |s, w| s.controller.detect = word(w), get: |s| Some(s.controller.detect.as_str()) } },
    Key { name: "controller.enable", help: "the law ramps in always (with the enable) or on-detect (once the detector first fires; needs controller.detect = on)", fmu: false, kind: Kind::Choice { words: EnableMode::WORDS, set: |s, w| s.controller.enable = word(w), get: |s| Some(s.controller.enable.as_str()) } },
    Key { name: "controller.detect_threshold_m", help: "detector on threshold: rms displacement in the band around ω2 (default 5e-6)", fmu: false, kind: real(1e-9, 1e-2, |s, x| s.controller.detect_threshold_m = x, |s| Some(s.controller.detect_threshold_m)) },
    Key { name: "controller.detect_release_m", help: "detector off threshold, rms, below the on threshold (default half of it)", fmu: false, kind: real(1e-10, 1e-2, |s, x| s.controller.detect_release_m = Some(x), |s| s.controller.detect_release_m) },
    Key { name: "controller.detect_hold_s", help: "least time the detector stays on (default 0.1)", fmu: false, kind: nonneg(100.0, |s, x| s.controller.detect_hold_s = x, |s| Some(s.controller.detect_hold_s)) },
    Key { name: "controller.detect_time_constant_s", help: "time constant of the band energy's average (default 0.02)", fmu: false, kind: real(1e-4, 10.0, |s, x| s.controller.detect_time_constant_s = x, |s| Some(s.controller.detect_time_constant_s)) },
    Key { name: "controller.detect_bandwidth_hz", help: "bandwidth of the detector's band-pass around ω2 (default 40)", fmu: false, kind: real(1.0, 1000.0, |s, x| s.controller.detect_bandwidth_hz = x, |s| Some(s.controller.detect_bandwidth_hz)) },
    Key { name: "actuator.kind", help: "piezo-assisted damper or hydraulic gap cylinder (sets the defaults below)", fmu: true, kind: Kind::Choice { words: ActuatorKind::WORDS, set: |s, w| s.actuator.kind = word(w), get: |s| Some(s.actuator.kind.as_str()) } },
    Key { name: "actuator.force_limit_n", help: "stall force (piezo 1.5e6, hydraulic 4.8e6)", fmu: true, kind: pos(1e8, |s, x| s.actuator.force_limit_n = Some(x), |s| Some(s.actuator.resolve().force_limit_n)) },
    Key { name: "actuator.bandwidth_hz", help: "corner (piezo 1000) or natural frequency (hydraulic 250)", fmu: true, kind: pos(1e5, |s, x| s.actuator.bandwidth_hz = Some(x), |s| Some(s.actuator.resolve().bandwidth_hz)) },
    Key { name: "actuator.damping_ratio", help: "hydraulic resonance damping (0.5), < 1", fmu: true, kind: open(0.0, 1.0, |s, x| s.actuator.damping_ratio = Some(x), |s| Some(s.actuator.resolve().damping_ratio)) },
    Key { name: "actuator.delay_samples", help: "transport delay (piezo 1, hydraulic 2)", fmu: true, kind: int(0, 64, |s, i| s.actuator.delay_samples = Some(i as u16), |s| Some(i64::from(s.actuator.resolve().delay_samples))) },
    Key { name: "actuator.hold_ticks", help: "ticks the amplifier holds its last command without a fresh frame, then zero force (default 10)", fmu: false, kind: int(0, 1_000_000, |s, i| s.actuator.hold_ticks = i as u32, |s| Some(i64::from(s.actuator.hold_ticks))) },
    Key { name: "sensor.probe_noise_m", help: "displacement probe noise, rms (both axes; default 0.2e-6)", fmu: true, kind: nonneg(1e-3, |s, x| (s.sensor.noise_rms[0], s.sensor.noise_rms[2]) = (x, x), |s| Some(s.sensor.noise_rms[0])) },
    Key { name: "sensor.accel_noise_m_s2", help: "accelerometer noise, rms (both axes; default 0.05)", fmu: true, kind: nonneg(100.0, |s, x| (s.sensor.noise_rms[1], s.sensor.noise_rms[3]) = (x, x), |s| Some(s.sensor.noise_rms[1])) },
    Key { name: "sensor.probe_range_m", help: "vertical probe full scale, ± (default 2.5e-3)", fmu: true, kind: pos(0.1, |s, x| s.sensor.full_scale[0] = x, |s| Some(s.sensor.full_scale[0])) },
    Key { name: "sensor.accel_range_m_s2", help: "vertical accelerometer full scale, ± (default 1000)", fmu: true, kind: pos(1e5, |s, x| s.sensor.full_scale[1] = x, |s| Some(s.sensor.full_scale[1])) },
    Key { name: "sensor.adc_bits", help: "effective ADC resolution", fmu: true, kind: int(8, 24, |s, i| s.sensor.bits = i as u8, |s| Some(i64::from(s.sensor.bits))) },
    Key { name: "link.timeout_s", help: "lockstep: longest wait for an answer (watchdog), and start-up", fmu: false, kind: real(0.01, 3600.0, |s, x| s.link.timeout_s = x, |s| Some(s.link.timeout_s)) },
    Key { name: "link.serial_answer_timeout_s", help: "--link serial: an answer not in within this is a missing frame that tick", fmu: false, kind: real(0.001, 60.0, |s, x| s.link.serial_answer_timeout_s = x, |s| Some(s.link.serial_answer_timeout_s)) },
    Key { name: "link.response_budget", help: "realtime: share of the period an answer may take", fmu: false, kind: pos(1.0, |s, x| s.link.response_budget = x, |s| Some(s.link.response_budget)) },
    Key { name: "link.grace_s", help: "realtime: start-up period whose overruns are counted apart", fmu: false, kind: nonneg(60.0, |s, x| s.link.grace_s = x, |s| Some(s.link.grace_s)) },
    Key { name: "link.max_overruns", help: "realtime: overruns after the grace period that abort the run", fmu: false, kind: int(0, i64::MAX, |s, i| s.link.max_overruns = i as u64, |s| Some(s.link.max_overruns as i64)) },
    Key { name: "link.watchdog_periods", help: "realtime: consecutive overruns that declare the firmware hung", fmu: false, kind: int(1, 1_000_000, |s, i| s.link.watchdog_periods = i as u32, |s| Some(i64::from(s.link.watchdog_periods))) },
    Key { name: "link.telemetry_every", help: "ticks per telemetry sample for outside taps (0: off)", fmu: false, kind: int(0, 1_000_000, |s, i| s.link.telemetry_every = i as u32, |s| Some(i64::from(s.link.telemetry_every))) },
    Key { name: "fault.firmware_delay_us", help: "fault injection: the firmware sleeps this long in every tick (ipc)", fmu: false, kind: int(0, 1_000_000, |s, i| s.fault.firmware_delay_us = i as u32, |s| Some(i64::from(s.fault.firmware_delay_us))) },
    Key { name: "fault.seed", help: "seed of the frame faults (default 1)", fmu: false, kind: int(0, i64::MAX, |s, i| {
        s.fault.sensor.seed = i as u64;
        s.fault.actuator.seed = i as u64 ^ ACTUATOR_SEED_SALT;
    }, |s| Some(s.fault.sensor.seed as i64)) },
    Key { name: "fault.delay_ticks", help: "ticks a delayed frame is late (default 2)", fmu: false, kind: int(1, DELAY_TICKS_MAX as i64, |s, i| (s.fault.sensor.delay_ticks, s.fault.actuator.delay_ticks) = (i as u8, i as u8), |s| Some(i64::from(s.fault.sensor.delay_ticks))) },
    Key { name: "fault.sensor_drop", help: "probability that a sensor frame is lost", fmu: false, kind: probability(|s, x| s.fault.sensor.drop = x, |s| Some(s.fault.sensor.drop)) },
    Key { name: "fault.sensor_delay", help: "probability that a sensor frame is delayed fault.delay_ticks", fmu: false, kind: probability(|s, x| s.fault.sensor.delay = x, |s| Some(s.fault.sensor.delay)) },
    Key { name: "fault.sensor_duplicate", help: "probability that a sensor frame arrives twice", fmu: false, kind: probability(|s, x| s.fault.sensor.duplicate = x, |s| Some(s.fault.sensor.duplicate)) },
    Key { name: "fault.sensor_reorder", help: "probability that a sensor frame arrives after the next", fmu: false, kind: probability(|s, x| s.fault.sensor.reorder = x, |s| Some(s.fault.sensor.reorder)) },
    Key { name: "fault.sensor_corrupt", help: "probability that a sensor frame has a bit flipped", fmu: false, kind: probability(|s, x| s.fault.sensor.corrupt = x, |s| Some(s.fault.sensor.corrupt)) },
    Key { name: "fault.actuator_drop", help: "probability that an actuator frame is lost", fmu: false, kind: probability(|s, x| s.fault.actuator.drop = x, |s| Some(s.fault.actuator.drop)) },
    Key { name: "fault.actuator_delay", help: "probability that an actuator frame is delayed fault.delay_ticks", fmu: false, kind: probability(|s, x| s.fault.actuator.delay = x, |s| Some(s.fault.actuator.delay)) },
    Key { name: "fault.actuator_duplicate", help: "probability that an actuator frame arrives twice", fmu: false, kind: probability(|s, x| s.fault.actuator.duplicate = x, |s| Some(s.fault.actuator.duplicate)) },
    Key { name: "fault.actuator_reorder", help: "probability that an actuator frame arrives after the next", fmu: false, kind: probability(|s, x| s.fault.actuator.reorder = x, |s| Some(s.fault.actuator.reorder)) },
    Key { name: "fault.actuator_corrupt", help: "probability that an actuator frame has a bit flipped", fmu: false, kind: probability(|s, x| s.fault.actuator.corrupt = x, |s| Some(s.fault.actuator.corrupt)) },
    Key { name: "fault.sensor_dropout_at_s", help: "the vertical probe drops out (reads full scale) from this time", fmu: false, kind: nonneg(3600.0, |s, x| {
        let for_s = s.fault.sensor_dropout.map_or(f64::INFINITY, |w| w.for_s);
        s.fault.sensor_dropout = Some(FaultWindow { at_s: x, for_s });
    }, |s| s.fault.sensor_dropout.map(|w| w.at_s)) },
    Key { name: "fault.sensor_dropout_s", help: "for this long (default: to the end)", fmu: false, kind: pos(3600.0, |s, x| {
        let at_s = s.fault.sensor_dropout.map_or(0.0, |w| w.at_s);
        s.fault.sensor_dropout = Some(FaultWindow { at_s, for_s: x });
    }, |s| s.fault.sensor_dropout.map(|w| w.for_s).filter(|x| x.is_finite())) },
    Key { name: "fault.sensor_stuck_at_s", help: "the sensor chain freezes (repeats its last conversion) from this time", fmu: false, kind: nonneg(3600.0, |s, x| {
        let for_s = s.fault.sensor_stuck.map_or(f64::INFINITY, |w| w.for_s);
        s.fault.sensor_stuck = Some(FaultWindow { at_s: x, for_s });
    }, |s| s.fault.sensor_stuck.map(|w| w.at_s)) },
    Key { name: "fault.sensor_stuck_s", help: "for this long (default: to the end)", fmu: false, kind: pos(3600.0, |s, x| {
        let at_s = s.fault.sensor_stuck.map_or(0.0, |w| w.at_s);
        s.fault.sensor_stuck = Some(FaultWindow { at_s, for_s: x });
    }, |s| s.fault.sensor_stuck.map(|w| w.for_s).filter(|x| x.is_finite())) },
    Key { name: "fault.actuator_limit_n", help: "the actuator saturates at this force, below its rating", fmu: false, kind: pos(1e8, |s, x| s.fault.actuator_limit_n = Some(x), |s| s.fault.actuator_limit_n) },
    Key { name: "fault.actuator_fail_at_s", help: "the actuator's amplifier fails (zero force, fault contact open) from this time", fmu: false, kind: nonneg(3600.0, |s, x| s.fault.actuator_fail_at_s = Some(x), |s| s.fault.actuator_fail_at_s) },
    Key { name: "sensor.seed", help: "seed of the sensor noise", fmu: true, kind: int(0, i64::MAX, |s, i| s.sensor.seed = i as u64, |s| Some(s.sensor.seed as i64)) },
    Key { name: "sweep.measure_s", help: "time over which a sweep point's amplitude is measured", fmu: false, kind: pos(10.0, |s, x| s.measure_s = x, |s| Some(s.measure_s)) },
    Key { name: "sweep.axis", help: "axis of a scenario that is a sweep (for regress)", fmu: false, kind: Kind::Choice { words: Axis::WORDS, set: |s, w| {
        let sigmas = s.sweep.take().map(|s| s.1).unwrap_or_default();
        s.sweep = Some((word(w), sigmas));
    }, get: |s| s.sweep.as_ref().map(|s| s.0.as_str()) } },
    Key { name: "sweep.sigma_rad_s", help: "MIN:MAX:N: makes the scenario a detuning sweep (for regress)", fmu: false, kind: Kind::Range { set: |s, sigmas| {
        let axis = s.sweep.as_ref().map_or(Axis::Vertical, |s| s.0);
        s.sweep = Some((axis, sigmas));
    }, get: |s| s.sweep.as_ref().map(|s| s.1.clone()).filter(|v| !v.is_empty()) } },
];

/// A bad input: one line, naming what is wrong and what is allowed.
#[derive(Clone, Debug, PartialEq)]
pub struct InputError(pub String);

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

/// A run described completely: the plant and the run controls.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The plant.
    pub plant: PlantSpec,
    /// Simulated time of a run.
    pub duration_s: f64,
    /// Trace decimation.
    pub record_every: u32,
    /// Sweep: settling time per detuning.
    pub settle_s: f64,
    /// Sweep: measuring time per detuning.
    pub measure_s: f64,
    /// The firmware's law and its timing of enable and interlock.
    pub controller: ControllerSpec,
    /// The actuator: a kind and the overrides of its defaults.
    pub actuator: ActuatorSpec,
    /// The sensor chain (noise, ranges, resolution, seed).
    pub sensor: SensorConfig,
    /// The link's timing rules (`link.*`; the transport itself is chosen on
    /// the command line).
    pub link: LinkTiming,
    /// Injected faults (`fault.*`).
    pub fault: FaultSpec,
    /// When set, the scenario is a detuning sweep: the axis and the detunings.
    pub sweep: Option<(Axis, Vec<f64>)>,
}

/// The controller as the scenario describes it; the gains are designed from
/// the model when not given ([`crate::design`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerSpec {
    /// Law.
    pub law: LawKind,
    /// Target ζ of the vertical mode for the gain design.
    pub target_damping_ratio: Option<f64>,
    /// c_a given directly.
    pub velocity_gain_n_s_m: Option<f64>,
    /// g given directly.
    pub delay_gain_n_m: Option<f64>,
    /// τ given directly.
    pub delay_s: Option<f64>,
    /// Velocity estimator.
    pub estimator: Estimator,
    /// Observer bandwidth without noise figures.
    pub observer_hz: f64,
    /// Differentiator bandwidth.
    pub differentiator_hz: f64,
    /// Washout of the delayed law.
    pub washout_hz: f64,
    /// DC rejection of the command.
    pub dc_reject_hz: f64,
    /// Command limit; default the actuator's.
    pub force_limit_n: Option<f64>,
    /// Command rate limit.
    pub rate_limit_n_s: f64,
    /// Enable/disable ramp.
    pub ramp_s: f64,
    /// Fault ramp.
    pub fault_ramp_s: f64,
    /// Enable from this time.
    pub enable_at_s: f64,
    /// Disable from this time.
    pub disable_at_s: Option<f64>,
    /// External interlock from this time.
    pub interlock_at_s: Option<f64>,
    /// Bad samples held before the fault latches.
    pub bad_sample_tolerance: u16,
    /// Unchanged samples that make a sensor stuck; `None`: the design's rule.
    pub stuck_samples: Option<u16>,
    /// Whether the board's chatter detector runs.
    pub detect: Detection,
    /// When the law may ramp in.
    pub enable: EnableMode,
    /// The detector's on threshold: rms displacement in the band.
    pub detect_threshold_m: f64,
    /// Its off threshold (rms); `None`: half the on threshold.
    pub detect_release_m: Option<f64>,
    /// Least time on before it may turn off.
    pub detect_hold_s: f64,
    /// Time constant of the band energy's average.
    pub detect_time_constant_s: f64,
    /// Bandwidth of the band-pass around ω2.
    pub detect_bandwidth_hz: f64,
}

impl Default for ControllerSpec {
    fn default() -> Self {
        Self {
            law: LawKind::Off,
            target_damping_ratio: None,
            velocity_gain_n_s_m: None,
            delay_gain_n_m: None,
            delay_s: None,
            estimator: Estimator::Observer,
            observer_hz: 50.0,
            differentiator_hz: 2000.0,
            washout_hz: 5.0,
            dc_reject_hz: 2.0,
            force_limit_n: None,
            rate_limit_n_s: 1e10,
            ramp_s: 0.05,
            fault_ramp_s: 0.01,
            enable_at_s: 0.0,
            disable_at_s: None,
            interlock_at_s: None,
            bad_sample_tolerance: 3,
            stuck_samples: None,
            detect: Detection::Off,
            enable: EnableMode::Always,
            detect_threshold_m: 5e-6,
            detect_release_m: None,
            detect_hold_s: 0.1,
            detect_time_constant_s: 0.02,
            detect_bandwidth_hz: 40.0,
        }
    }
}

/// The actuator: its kind gives the defaults, each field may override them.
#[derive(Clone, Debug, PartialEq)]
pub struct ActuatorSpec {
    /// Piezo-assisted damper or hydraulic gap cylinder: gives the defaults.
    pub kind: ActuatorKind,
    /// Stall force.
    pub force_limit_n: Option<f64>,
    /// Bandwidth.
    pub bandwidth_hz: Option<f64>,
    /// Hydraulic damping ratio.
    pub damping_ratio: Option<f64>,
    /// Transport delay.
    pub delay_samples: Option<u16>,
    /// Ticks the amplifier holds its last command when no fresh frame comes.
    pub hold_ticks: u32,
}

impl Default for ActuatorSpec {
    fn default() -> Self {
        Self {
            kind: ActuatorKind::Piezo,
            force_limit_n: None,
            bandwidth_hz: None,
            damping_ratio: None,
            delay_samples: None,
            hold_ticks: 10,
        }
    }
}

/// The timing rules of a link to a board elsewhere (`link.*`): data, read
/// by the link kinds that need them (`host::link`, whose module
/// documentation says which rule is whose).
#[derive(Clone, Debug, PartialEq)]
pub struct LinkTiming {
    /// Lockstep answer timeout, and the start-up timeout.
    pub timeout_s: f64,
    /// A board on a serial line: an answer not in within this is missing
    /// that tick (the run goes on).
    pub serial_answer_timeout_s: f64,
    /// Realtime: share of the period an answer may take.
    pub response_budget: f64,
    /// Realtime: start-up grace period.
    pub grace_s: f64,
    /// Realtime: overruns allowed after the grace period.
    pub max_overruns: u64,
    /// Realtime: consecutive overruns that make the firmware "silent".
    pub watchdog_periods: u32,
    /// Telemetry decimation (ticks per sample; 0: off).
    pub telemetry_every: u32,
}

impl Default for LinkTiming {
    fn default() -> Self {
        Self {
            timeout_s: 5.0,
            serial_answer_timeout_s: 0.1,
            response_budget: 0.5,
            grace_s: 0.1,
            max_overruns: 1000,
            watchdog_periods: 500,
            telemetry_every: 10,
        }
    }
}

/// A time window of a fault: from `at_s`, for `for_s`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FaultWindow {
    /// Start.
    pub at_s: f64,
    /// Length (infinite: to the end of the run).
    pub for_s: f64,
}

impl FaultWindow {
    /// Whether `t_s` is inside.
    pub fn contains(&self, t_s: f64) -> bool {
        t_s >= self.at_s && t_s - self.at_s < self.for_s
    }
}

/// Injected faults, all seeded or timed: a run with faults is as
/// reproducible as one without.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultSpec {
    /// Sensor frames, plant → board.
    pub sensor: ChannelFaults,
    /// Actuator frames, board → plant.
    pub actuator: ChannelFaults,
    /// The vertical probe reads full scale.
    pub sensor_dropout: Option<FaultWindow>,
    /// The ADC repeats its last conversion.
    pub sensor_stuck: Option<FaultWindow>,
    /// The actuator saturates here.
    pub actuator_limit_n: Option<f64>,
    /// The amplifier fails from here.
    pub actuator_fail_at_s: Option<f64>,
    /// The firmware sleeps this long in every tick (a process link).
    pub firmware_delay_us: u32,
}

/// The actuator channel's seed from `fault.seed`: a different stream.
const ACTUATOR_SEED_SALT: u64 = 0x9e37_79b9_7f4a_7c15;

impl Default for FaultSpec {
    fn default() -> Self {
        let c = ChannelFaults { delay_ticks: 2, seed: 1, ..ChannelFaults::default() };
        Self {
            sensor: c,
            actuator: ChannelFaults { seed: 1 ^ ACTUATOR_SEED_SALT, ..c },
            sensor_dropout: None,
            sensor_stuck: None,
            actuator_limit_n: None,
            actuator_fail_at_s: None,
            firmware_delay_us: 0,
        }
    }
}

impl ActuatorSpec {
    /// The actuator configuration (the DAC spans the force limit).
    pub fn resolve(&self) -> ActuatorConfig {
        let mut c = match self.kind {
            ActuatorKind::Piezo => ActuatorConfig::piezo(),
            ActuatorKind::Hydraulic => ActuatorConfig::hydraulic(),
        };
        if let Some(v) = self.force_limit_n {
            c.force_limit_n = v;
        }
        c.dac_full_scale_n = c.force_limit_n;
        if let Some(v) = self.bandwidth_hz {
            c.bandwidth_hz = v;
        }
        if let Some(v) = self.damping_ratio {
            c.damping_ratio = v;
        }
        if let Some(v) = self.delay_samples {
            c.delay_samples = v;
        }
        c
    }
}

/// Default sensor chain: an eddy-current probe of 0.2 µm rms noise and a
/// chock accelerometer of 0.05 m/s² rms (`docs/control.md`).
pub fn default_sensor() -> SensorConfig {
    SensorConfig { noise_rms: [0.2e-6, 0.05, 0.2e-6, 0.05], ..SensorConfig::default() }
}

impl Default for Scenario {
    /// The built-in scenario: the 1780 mill at the vertical primary resonance,
    /// P2 = 7.7e5 N (the force that gives Fig. 11 its 0.8 mm peak).
    fn default() -> Self {
        let mut plant = PlantSpec::default();
        plant.disturbance.p2_n = 7.7e5;
        Self {
            plant,
            duration_s: 2.0,
            record_every: 1,
            settle_s: 1.5,
            measure_s: 0.2,
            controller: ControllerSpec::default(),
            actuator: ActuatorSpec::default(),
            sensor: default_sensor(),
            link: LinkTiming::default(),
            fault: FaultSpec::default(),
            sweep: None,
        }
    }
}

impl Scenario {
    /// The default scenario, then the file (if any), then each `--set` in order.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Self, InputError> {
        Self::load_on(Self::default(), file, sets)
    }

    /// [`Scenario::load`] on top of `base` instead of the default: a command
    /// whose own defaults sit under the user's file and `--set`s
    /// (`study hopf`).
    pub fn load_on(base: Self, file: Option<&Path>, sets: &[String]) -> Result<Self, InputError> {
        let mut s = base;
        if let Some(path) = file {
            let text = read_bounded(path)?;
            s.apply_toml(&text, &path.display().to_string())?;
        }
        for set in sets {
            s.apply_set(set)?;
        }
        Ok(s)
    }

    /// Applies a whole TOML document; `origin` names it in errors.
    pub fn apply_toml(&mut self, text: &str, origin: &str) -> Result<(), InputError> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let (line, col) = e.span().map(|r| line_col(text, r.start)).unwrap_or((1, 1));
            InputError(format!("{origin}:{line}:{col}: invalid TOML: {}", e.message().replace('\n', " ")))
        })?;
        let mut flat = Vec::new();
        flatten("", &toml::Value::Table(table), &mut flat);
        for (key, value) in flat {
            self.apply(&key, &value).map_err(|e| InputError(format!("{origin}: {}", e.0)))?;
        }
        Ok(())
    }

    /// Applies one `KEY=VALUE`; VALUE is a TOML value, or a bare word.
    pub fn apply_set(&mut self, set: &str) -> Result<(), InputError> {
        let Some((key, raw)) = set.split_once('=') else {
            return Err(InputError(format!(
                "--set {}: expected KEY=VALUE, e.g. --set force.b7=1.87e16",
                clip(&format!("{set:?}"))
            )));
        };
        let (key, raw) = (key.trim(), raw.trim());
        let value = match format!("v = {raw}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.to_owned())),
            Err(_) => toml::Value::String(raw.to_owned()),
        };
        self.apply(key, &value).map_err(|e| InputError(format!("--set {}", e.0)))
    }

    /// Applies one key's value through the key table (range and setter):
    /// what a file, a `--set` and an FMU's parameter all pass.
    pub fn apply(&mut self, key: &str, value: &toml::Value) -> Result<(), InputError> {
        let Some(spec) = KEYS.iter().find(|k| k.name == key) else {
            return Err(InputError(format!("unknown key `{}`{}", clip(key), suggestion(key))));
        };
        check_and_set(self, spec, value)
    }

    /// Control periods in a run of `duration_s`.
    pub fn periods(&self, duration_s: f64) -> u64 {
        (duration_s * self.plant.control_rate_hz).round().max(1.0) as u64
    }
}

/// Checks `value` against the key's kind and stores it.
fn check_and_set(sc: &mut Scenario, spec: &Key, value: &toml::Value) -> Result<(), InputError> {
    let name = spec.name;
    let shown = clip(&value.to_string());
    match spec.kind {
        Kind::Real { min, max, open_min, open_max, set, .. } => {
            let x = match value {
                toml::Value::Float(f) => *f,
                toml::Value::Integer(i) => *i as f64,
                // `NaN`, `Inf`, `infinity`: not TOML's spelling (`nan`,
                // `inf`), but a number all the same, refused by its range
                // as `nan` is, not as "not a number".
                toml::Value::String(w) if w.trim().parse::<f64>().is_ok_and(|x| !x.is_finite()) => {
                    w.trim().parse::<f64>().unwrap_or(f64::NAN)
                }
                _ => return Err(InputError(format!("{name} = {shown}: expected a number"))),
            };
            let lo_ok = if open_min { x > min } else { x >= min };
            let hi_ok = if open_max { x < max } else { x <= max };
            if !x.is_finite() || !lo_ok || !hi_ok {
                return Err(InputError(format!("{name} = {shown}: must be in {}", spec.kind.range())));
            }
            set(sc, x);
        }
        Kind::Integer { min, max, set, .. } => match value {
            toml::Value::Integer(i) if (min..=max).contains(i) => set(sc, *i),
            _ => return Err(InputError(format!("{name} = {shown}: must be an integer in [{min}, {max}]"))),
        },
        Kind::Choice { words, set, .. } => match value {
            toml::Value::String(w) if words.contains(&w.as_str()) => set(sc, w),
            _ => return Err(InputError(format!("{name} = {shown}: must be one of {}", words.join(", ")))),
        },
        Kind::Range { set, .. } => match value {
            toml::Value::String(w) => set(sc, parse_range(w).map_err(|e| InputError(format!("{name}: {e}")))?),
            _ => return Err(InputError(format!("{name} = {shown}: must be a string \"MIN:MAX:N\""))),
        },
    }
    Ok(())
}

/// Why the plant of a scenario cannot be built, naming the `--set` that
/// caused it when the message names another key (a sub-step count, a
/// roll radius, a derived coefficient): each `--set` is left out in turn,
/// and the ones without which the plant builds are the cause. `Ok` when
/// the plant builds.
pub fn explain_plant(sc: &Scenario, file: Option<&Path>, sets: &[String]) -> Result<(), InputError> {
    let Err(e) = shared::plant::Plant::new(&sc.plant) else { return Ok(()) };
    let builds =
        |rest: &[String]| Scenario::load(file, rest).is_ok_and(|s| shared::plant::Plant::new(&s.plant).is_ok());
    let causes: Vec<(String, String)> = (0..sets.len())
        .filter(|&i| {
            let rest: Vec<String> = sets.iter().enumerate().filter(|&(j, _)| j != i).map(|(_, s)| s.clone()).collect();
            builds(&rest)
        })
        .filter_map(|i| sets[i].split_once('=').map(|(k, v)| (k.trim().to_owned(), clip(v.trim()))))
        .collect();
    let named = causes.iter().map(|(k, v)| format!("{k} = {v}")).collect::<Vec<_>>().join(", ");
    if let shared::plant::SetupError::StepTooLong { substeps, omega_h, needed } = &e {
        let max = KEYS
            .iter()
            .find(|k| k.name == "sim.plant_substeps")
            .and_then(|k| match k.kind {
                Kind::Integer { max, .. } => u32::try_from(max).ok(),
                _ => None,
            })
            .unwrap_or(u32::MAX);
        if *needed > max {
            let cause = if named.is_empty() { "the scenario".to_owned() } else { named.clone() };
            let fix = if causes.is_empty() {
                "a less stiff plant".to_owned()
            } else {
                format!("another {}", causes.iter().map(|(k, _)| k.as_str()).collect::<Vec<_>>().join(" or "))
            };
            return Err(InputError(format!(
                "scenario: {cause}: makes the fastest mode too fast for the integrator (ω·h = {} at sim.plant_substeps = {substeps}, stable only up to {}); it would take {needed} sub-steps, past that key's maximum {max}: use {fix}",
                short_number(*omega_h),
                shared::plant::OMEGA_H_MAX
            )));
        }
    }
    let text = e.to_string();
    if causes.is_empty() || causes.iter().any(|(k, _)| text.starts_with(k.as_str())) {
        return Err(InputError(format!("scenario: {text}")));
    }
    Err(InputError(format!("scenario: {named}: with it, {text}")))
}

/// The value of a word that `check_and_set` found in the same table.
fn word<E: Words>(w: &str) -> E {
    E::from_word(w).unwrap_or(E::ALL[0])
}

/// The dotted `KEY`, value pairs of a (possibly nested) TOML table.
pub fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&key, v, out);
            }
        }
        _ => out.push((prefix.to_owned(), v.clone())),
    }
}

/// ", did you mean `x`?" for the nearest known key, if it is close enough.
fn suggestion(key: &str) -> String {
    let best = KEYS.iter().map(|k| (strsim::jaro_winkler(key, k.name), k.name)).max_by(|a, b| a.0.total_cmp(&b.0));
    match best {
        Some((score, name)) if score > 0.7 => format!(", did you mean `{name}`?"),
        _ => String::from("; see `mill-host keys` for the list"),
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_is_stored() {
        for key in KEYS {
            let mut s = Scenario::default();
            let value = match key.kind {
                Kind::Real { min, max, .. } => toml::Value::Float(min + 0.3141 * (max - min)),
                // Off the defaults (sub-steps 3, delay ticks 2, seeds 1).
                Kind::Integer { min, .. } => toml::Value::Integer(min + 4),
                Kind::Choice { words, .. } => toml::Value::String(words[words.len() - 1].to_owned()),
                Kind::Range { .. } => toml::Value::String("0:1:3".into()),
            };
            let before = s.clone();
            s.apply(key.name, &value).unwrap();
            assert_ne!(s, before, "{} has no field", key.name);
        }
    }

    /// Every key reads back what its setter stored, as the value it was
    /// given: the getter beside the setter cannot drift from it. A second
    /// value catches a getter that reads another key's field.
    #[test]
    fn every_key_reads_back_what_it_stored() {
        for key in KEYS {
            for share in [0.3141, 0.7] {
                let value = match key.kind {
                    Kind::Real { min, max, .. } => toml::Value::Float(min + share * (max - min)),
                    Kind::Integer { min, max, .. } => {
                        toml::Value::Integer(min + (share * 10.0) as i64 % (max - min + 1))
                    }
                    Kind::Choice { words, .. } => {
                        toml::Value::String(words[(share * 10.0) as usize % words.len()].to_owned())
                    }
                    Kind::Range { .. } => toml::Value::String(format!("0:{share}:3")),
                };
                let mut s = Scenario::default();
                s.apply(key.name, &value).unwrap();
                assert_eq!(key.get(&s), Some(value), "{}", key.name);
            }
        }
    }

    /// Each end of a real key's range, as `mill-host keys` prints it, is what
    /// `apply` accepts: `[` and `]` take the end, `(` and `)` refuse it, and
    /// just beyond either end is refused.
    #[test]
    fn printed_ends_are_the_validated_ends() {
        for key in KEYS {
            let Kind::Real { min, max, .. } = key.kind else { continue };
            let printed = key.kind.range();
            let takes = |x: f64| Scenario::default().apply(key.name, &toml::Value::Float(x)).is_ok();
            assert_eq!(takes(min), printed.starts_with('['), "{} at {min}: {printed}", key.name);
            assert_eq!(takes(max), printed.ends_with(']'), "{} at {max}: {printed}", key.name);
            assert!(!takes(min - min.abs().max(1.0) * 1e-9), "{} below {printed}", key.name);
            assert!(!takes(max + max.abs().max(1.0) * 1e-9), "{} above {printed}", key.name);
            assert_eq!(printed, format!("{}{min:e}, {max:e}{}", &printed[..1], &printed[printed.len() - 1..]));
        }
    }

    /// The model refuses a hydraulic damping ratio of 1 (no second-order
    /// resonance): the key refuses it too, and takes a value just below.
    #[test]
    fn damping_ratio_of_one_is_refused_where_it_is_set() {
        let e = Scenario::load(None, &["actuator.damping_ratio=1".into()]).unwrap_err();
        assert_eq!(e.0, "--set actuator.damping_ratio = 1: must be in (0e0, 1e0)");
        assert!(Scenario::load(None, &["actuator.damping_ratio=0.999".into()]).is_ok());
    }

    #[test]
    fn long_values_are_cut_in_errors() {
        let long = "x".repeat(200);
        for set in
            [format!("mill.mass_kg={long}"), format!("{long}=1"), long.clone(), format!("sweep.sigma_rad_s={long}")]
        {
            let e = Scenario::load(None, &[set]).unwrap_err();
            assert!(e.0.contains('…') && e.0.len() < 200, "{e}");
        }
        assert_eq!(clip("short"), "short");
        assert_eq!(clip(&"é".repeat(41)), format!("{}…", "é".repeat(40)));
    }

    #[test]
    fn unknown_key_names_the_nearest() {
        let e = Scenario::load(None, &["mill.mas_kg=1".into()]).unwrap_err();
        assert!(e.0.contains("did you mean `mill.mass_kg`"), "{e}");
    }

    #[test]
    fn out_of_range_names_key_value_and_range() {
        let e = Scenario::load(None, &["lubrication.contact_ratio=1.5".into()]).unwrap_err();
        assert_eq!(e.0, "--set lubrication.contact_ratio = 1.5: must be in [0e0, 1e0]");
        let e = Scenario::load(None, &["sim.model=fast".into()]).unwrap_err();
        assert!(e.0.contains("must be one of reduced, full"), "{e}");
        let e = Scenario::load(None, &["disturbance.p2_n=nan".into()]).unwrap_err();
        assert!(e.0.contains("disturbance.p2_n = nan"), "{e}");
    }

    #[test]
    fn toml_errors_have_line_and_column() {
        let mut s = Scenario::default();
        let e = s.apply_toml("[mill]\nmass_kg = = 3\n", "x.toml").unwrap_err();
        assert!(e.0.starts_with("x.toml:2:"), "{e}");
        assert!(!e.0.contains('\n'));
    }

    #[test]
    fn file_then_sets_in_order() {
        let mut s = Scenario::default();
        s.apply_toml("[force]\nb7 = 1.87e16\n[sim]\nmodel = \"reduced\"\nplant_substeps = 4\n", "f").unwrap();
        s.apply_set("force.b7=-1.87e16").unwrap();
        assert_eq!(s.plant.overrides.b[6], Some(-1.87e16));
        assert_eq!(s.plant.substeps, 4);
    }
}
