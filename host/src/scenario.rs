//! Scenarios: TOML files and `--set KEY=VALUE` overrides, checked against one
//! table of keys ([`KEYS`]) for name, type and range. Physical consistency
//! (y_d < y_e, a neutral point, a positive stiffness) is checked where the
//! model is built, in `shared`, and reported with the key it concerns.

use std::fmt;
use std::path::Path;

use shared::control::{Estimator, LawKind};
use shared::devices::{ActuatorConfig, ActuatorKind, SensorConfig};
use shared::plant::{Fidelity, PlantSpec};
use shared::{Axis, Words};

use shared::channel::{ChannelFaults, DELAY_TICKS_MAX};

use crate::link::LinkOptions;

/// What a key accepts.
#[derive(Clone, Copy, Debug)]
pub enum Kind {
    /// A finite real in [min, max]; `open_min` excludes min.
    Real {
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
        /// Whether min itself is excluded.
        open_min: bool,
    },
    /// An integer in [min, max].
    Integer {
        /// Lower bound.
        min: i64,
        /// Upper bound.
        max: i64,
    },
    /// One of a set of words.
    Choice(&'static [&'static str]),
    /// A range `MIN:MAX:N` (a string).
    Range,
}

/// One scenario key.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// Dotted name, SI unit in the suffix.
    pub name: &'static str,
    /// Accepted values.
    pub kind: Kind,
    /// One line for `--help` and the docs.
    pub help: &'static str,
}

const fn pos(max: f64) -> Kind {
    Kind::Real { min: 0.0, max, open_min: true }
}
const fn nonneg(max: f64) -> Kind {
    Kind::Real { min: 0.0, max, open_min: false }
}
const fn real(min: f64, max: f64) -> Kind {
    Kind::Real { min, max, open_min: false }
}
const COEFF: Kind = real(-1e22, 1e22);
const PROBABILITY: Kind = real(0.0, 1.0);

/// Every key a scenario may set. The defaults are in `shared::params` (Table 1
/// plus the documented assumptions) and [`Scenario::default`].
#[rustfmt::skip]
pub const KEYS: &[Key] = &[
    Key { name: "mill.mass_kg", kind: pos(1e8), help: "equivalent work-roll mass m1" },
    Key { name: "mill.entry_thickness_m", kind: pos(0.5), help: "strip entry thickness y_e" },
    Key { name: "mill.exit_thickness_m", kind: pos(0.5), help: "strip exit thickness y_d (< y_e)" },
    Key { name: "mill.roll_radius_m", kind: pos(5.0), help: "work-roll radius R" },
    Key { name: "mill.roll_speed_m_s", kind: pos(50.0), help: "roll surface speed v_R" },
    Key { name: "mill.yield_stress_pa", kind: pos(5e9), help: "deformation resistance σ" },
    Key { name: "mill.back_tension_pa", kind: nonneg(5e9), help: "back tension s (< σ)" },
    Key { name: "mill.strip_width_m", kind: pos(5.0), help: "strip width" },
    Key { name: "mill.k1_n_m", kind: pos(1e14), help: "horizontal stiffness k1" },
    Key { name: "mill.k2_n_m", kind: pos(1e14), help: "vertical stiffness k2" },
    Key { name: "mill.c1_n_s_m", kind: nonneg(1e10), help: "horizontal damping c1" },
    Key { name: "mill.c2_n_s_m", kind: nonneg(1e10), help: "vertical damping c2" },
    Key { name: "lubrication.viscosity_pa_s", kind: pos(1e3), help: "emulsion viscosity μ0" },
    Key { name: "lubrication.pressure_viscosity_1_pa", kind: pos(1e-6), help: "Barus coefficient γ" },
    Key { name: "lubrication.contact_ratio", kind: real(0.0, 1.0), help: "contact ratio λ (dry share)" },
    Key { name: "force.a1", kind: COEFF, help: "override ∂F_x/∂x (N/m)" },
    Key { name: "force.a2", kind: COEFF, help: "override ∂F_x/∂y (N/m)" },
    Key { name: "force.a3", kind: COEFF, help: "override ∂F_x/∂ẋ (N·s/m)" },
    Key { name: "force.a4", kind: COEFF, help: "override ∂F_x/∂ẏ (N·s/m)" },
    Key { name: "force.a5", kind: COEFF, help: "override ∂F_x/∂z (N/m)" },
    Key { name: "force.a6", kind: COEFF, help: "override x³ coefficient of F_x (N/m³)" },
    Key { name: "force.a7", kind: COEFF, help: "override y³ coefficient of F_x (N/m³)" },
    Key { name: "force.b1", kind: COEFF, help: "override ∂F_y/∂x (N/m)" },
    Key { name: "force.b2", kind: COEFF, help: "override ∂F_y/∂y (N/m)" },
    Key { name: "force.b3", kind: COEFF, help: "override ∂F_y/∂ẋ (N·s/m)" },
    Key { name: "force.b4", kind: COEFF, help: "override ∂F_y/∂ẏ (N·s/m)" },
    Key { name: "force.b5", kind: COEFF, help: "override ∂F_y/∂z (N/m)" },
    Key { name: "force.b6", kind: COEFF, help: "override x³ coefficient of F_y (N/m³)" },
    Key { name: "force.b7", kind: COEFF, help: "override y³ coefficient of F_y (N/m³)" },
    Key { name: "disturbance.p1_n", kind: nonneg(1e9), help: "horizontal disturbance amplitude P1" },
    Key { name: "disturbance.p2_n", kind: nonneg(1e9), help: "vertical disturbance amplitude P2" },
    Key { name: "disturbance.sigma1_rad_s", kind: real(-1e4, 1e4), help: "horizontal detuning σ1 = Ω1 − ω1" },
    Key { name: "disturbance.sigma2_rad_s", kind: real(-1e4, 1e4), help: "vertical detuning σ2 = Ω2 − ω2" },
    Key { name: "sim.control_rate_hz", kind: real(100.0, 1e6), help: "control rate (one plant period per tick)" },
    Key { name: "sim.plant_substeps", kind: Kind::Integer { min: 1, max: 1000 }, help: "plant sub-steps per control period" },
    Key { name: "sim.duration_s", kind: pos(3600.0), help: "simulated time" },
    Key { name: "sim.model", kind: Kind::Choice(Fidelity::WORDS), help: "reduced (Taylor, Eq. 27) or full (slab forces)" },
    Key { name: "sim.record_every", kind: Kind::Integer { min: 1, max: 1_000_000 }, help: "trace decimation, in control periods" },
    Key { name: "sim.initial_x_m", kind: real(-0.01, 0.01), help: "initial horizontal displacement" },
    Key { name: "sim.initial_y_m", kind: real(-0.01, 0.01), help: "initial vertical displacement" },
    Key { name: "sweep.settle_s", kind: pos(60.0), help: "time to settle at each detuning of a sweep" },
    Key { name: "controller.law", kind: Kind::Choice(LawKind::WORDS), help: "damping law of the firmware" },
    Key { name: "controller.target_damping_ratio", kind: pos(0.5), help: "design the gain for this ζ of the vertical mode (default 0.08 velocity, 0.012 delayed)" },
    Key { name: "controller.velocity_gain_n_s_m", kind: real(-1e10, 1e10), help: "velocity gain c_a, instead of the design" },
    Key { name: "controller.delay_gain_n_m", kind: real(-1e12, 1e12), help: "delayed-displacement gain g, instead of the design" },
    Key { name: "controller.delay_s", kind: nonneg(0.05), help: "delay τ (default: quarter period less the loop's lag)" },
    Key { name: "controller.estimator", kind: Kind::Choice(Estimator::WORDS), help: "velocity from probe + accelerometer, or probe alone" },
    Key { name: "controller.observer_hz", kind: pos(5000.0), help: "observer bandwidth when the sensor noise is zero (else Kalman)" },
    Key { name: "controller.differentiator_hz", kind: pos(50_000.0), help: "differentiator bandwidth" },
    Key { name: "controller.washout_hz", kind: nonneg(100.0), help: "displacement washout of the delayed law" },
    Key { name: "controller.dc_reject_hz", kind: nonneg(100.0), help: "DC rejection of the command (0: off)" },
    Key { name: "controller.force_limit_n", kind: pos(1e8), help: "command limit (default: the actuator's)" },
    Key { name: "controller.rate_limit_n_s", kind: pos(1e13), help: "command rate limit" },
    Key { name: "controller.ramp_s", kind: nonneg(10.0), help: "bumpless enable/disable ramp" },
    Key { name: "controller.fault_ramp_s", kind: nonneg(10.0), help: "ramp to zero force on a fault (safe state)" },
    Key { name: "controller.enable_at_s", kind: nonneg(3600.0), help: "the supervisory enable goes high at this time" },
    Key { name: "controller.disable_at_s", kind: nonneg(3600.0), help: "the supervisory enable goes low at this time" },
    Key { name: "controller.interlock_at_s", kind: nonneg(3600.0), help: "an external interlock (fault) from this time" },
    Key { name: "controller.bad_sample_tolerance", kind: Kind::Integer { min: 0, max: 1000 }, help: "consecutive bad samples held before the fault latches (default 3)" },
    Key { name: "controller.stuck_samples", kind: Kind::Integer { min: 0, max: 60_000 }, help: "unchanged samples that make a sensor stuck (default 50 with probe noise ≥ 1 LSB, else 0: off)" },
    Key { name: "actuator.kind", kind: Kind::Choice(ActuatorKind::WORDS), help: "piezo-assisted damper or hydraulic gap cylinder (sets the defaults below)" },
    Key { name: "actuator.force_limit_n", kind: pos(1e8), help: "stall force (piezo 1.5e6, hydraulic 4.8e6)" },
    Key { name: "actuator.bandwidth_hz", kind: pos(1e5), help: "corner (piezo 1000) or natural frequency (hydraulic 250)" },
    Key { name: "actuator.damping_ratio", kind: Kind::Real { min: 0.0, max: 1.0, open_min: true }, help: "hydraulic resonance damping (0.5), < 1" },
    Key { name: "actuator.delay_samples", kind: Kind::Integer { min: 0, max: 64 }, help: "transport delay (piezo 1, hydraulic 2)" },
    Key { name: "actuator.hold_ticks", kind: Kind::Integer { min: 0, max: 1_000_000 }, help: "ticks the amplifier holds its last command without a fresh frame, then zero force (default 10)" },
    Key { name: "sensor.probe_noise_m", kind: nonneg(1e-3), help: "displacement probe noise, rms (both axes; default 0.2e-6)" },
    Key { name: "sensor.accel_noise_m_s2", kind: nonneg(100.0), help: "accelerometer noise, rms (both axes; default 0.05)" },
    Key { name: "sensor.probe_range_m", kind: pos(0.1), help: "vertical probe full scale, ± (default 2.5e-3)" },
    Key { name: "sensor.accel_range_m_s2", kind: pos(1e5), help: "vertical accelerometer full scale, ± (default 1000)" },
    Key { name: "sensor.adc_bits", kind: Kind::Integer { min: 8, max: 24 }, help: "effective ADC resolution" },
    Key { name: "link.timeout_s", kind: Kind::Real { min: 0.01, max: 3600.0, open_min: false }, help: "lockstep: longest wait for an answer (watchdog), and start-up" },
    Key { name: "link.response_budget", kind: Kind::Real { min: 0.0, max: 1.0, open_min: true }, help: "realtime: share of the period an answer may take" },
    Key { name: "link.grace_s", kind: nonneg(60.0), help: "realtime: start-up period whose overruns are counted apart" },
    Key { name: "link.max_overruns", kind: Kind::Integer { min: 0, max: i64::MAX }, help: "realtime: overruns after the grace period that abort the run" },
    Key { name: "link.watchdog_periods", kind: Kind::Integer { min: 1, max: 1_000_000 }, help: "realtime: consecutive overruns that declare the firmware hung" },
    Key { name: "link.telemetry_every", kind: Kind::Integer { min: 0, max: 1_000_000 }, help: "ticks per telemetry sample for outside taps (0: off)" },
    Key { name: "fault.firmware_delay_us", kind: Kind::Integer { min: 0, max: 1_000_000 }, help: "fault injection: the firmware sleeps this long in every tick (ipc)" },
    Key { name: "fault.seed", kind: Kind::Integer { min: 0, max: i64::MAX }, help: "seed of the frame faults (default 1)" },
    Key { name: "fault.delay_ticks", kind: Kind::Integer { min: 1, max: DELAY_TICKS_MAX as i64 }, help: "ticks a delayed frame is late (default 2)" },
    Key { name: "fault.sensor_drop", kind: PROBABILITY, help: "probability that a sensor frame is lost" },
    Key { name: "fault.sensor_delay", kind: PROBABILITY, help: "probability that a sensor frame is delayed fault.delay_ticks" },
    Key { name: "fault.sensor_duplicate", kind: PROBABILITY, help: "probability that a sensor frame arrives twice" },
    Key { name: "fault.sensor_reorder", kind: PROBABILITY, help: "probability that a sensor frame arrives after the next" },
    Key { name: "fault.sensor_corrupt", kind: PROBABILITY, help: "probability that a sensor frame has a bit flipped" },
    Key { name: "fault.actuator_drop", kind: PROBABILITY, help: "probability that an actuator frame is lost" },
    Key { name: "fault.actuator_delay", kind: PROBABILITY, help: "probability that an actuator frame is delayed fault.delay_ticks" },
    Key { name: "fault.actuator_duplicate", kind: PROBABILITY, help: "probability that an actuator frame arrives twice" },
    Key { name: "fault.actuator_reorder", kind: PROBABILITY, help: "probability that an actuator frame arrives after the next" },
    Key { name: "fault.actuator_corrupt", kind: PROBABILITY, help: "probability that an actuator frame has a bit flipped" },
    Key { name: "fault.sensor_dropout_at_s", kind: nonneg(3600.0), help: "the vertical probe drops out (reads full scale) from this time" },
    Key { name: "fault.sensor_dropout_s", kind: pos(3600.0), help: "for this long (default: to the end)" },
    Key { name: "fault.sensor_stuck_at_s", kind: nonneg(3600.0), help: "the sensor chain freezes (repeats its last conversion) from this time" },
    Key { name: "fault.sensor_stuck_s", kind: pos(3600.0), help: "for this long (default: to the end)" },
    Key { name: "fault.actuator_limit_n", kind: pos(1e8), help: "the actuator saturates at this force, below its rating" },
    Key { name: "fault.actuator_fail_at_s", kind: nonneg(3600.0), help: "the actuator's amplifier fails (zero force, fault contact open) from this time" },
    Key { name: "sensor.seed", kind: Kind::Integer { min: 0, max: i64::MAX }, help: "seed of the sensor noise" },
    Key { name: "sweep.measure_s", kind: pos(10.0), help: "time over which a sweep point's amplitude is measured" },
    Key { name: "sweep.axis", kind: Kind::Choice(Axis::WORDS), help: "axis of a scenario that is a sweep (for regress)" },
    Key { name: "sweep.sigma_rad_s", kind: Kind::Range, help: "MIN:MAX:N: makes the scenario a detuning sweep (for regress)" },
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
    /// The link's timing rules (the transport itself is chosen on the command line).
    pub link: LinkOptions,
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

/// A time window of a fault: from `at_s`, for `for_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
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
            link: LinkOptions::default(),
            fault: FaultSpec::default(),
            sweep: None,
        }
    }
}

/// A parsed value before it is stored.
enum Value {
    Real(f64),
    Integer(i64),
    Word(String),
    Range(Vec<f64>),
}

impl Scenario {
    /// The default scenario, then the file (if any), then each `--set` in order.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Self, InputError> {
        let mut s = Self::default();
        if let Some(path) = file {
            let text = std::fs::read_to_string(path)
                .map_err(|e| InputError(format!("cannot read scenario file {}: {}", path.display(), io_reason(&e))))?;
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
            return Err(InputError(format!("--set {set:?}: expected KEY=VALUE, e.g. --set force.b7=1.87e16")));
        };
        let (key, raw) = (key.trim(), raw.trim());
        let value = match format!("v = {raw}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.to_owned())),
            Err(_) => toml::Value::String(raw.to_owned()),
        };
        self.apply(key, &value).map_err(|e| InputError(format!("--set {}", e.0)))
    }

    fn apply(&mut self, key: &str, value: &toml::Value) -> Result<(), InputError> {
        let Some(spec) = KEYS.iter().find(|k| k.name == key) else {
            return Err(InputError(format!("unknown key `{key}`{}", suggestion(key))));
        };
        let v = check(spec, value)?;
        self.store(spec.name, v);
        Ok(())
    }

    fn store(&mut self, key: &'static str, v: Value) {
        let p = &mut self.plant;
        let m = &mut p.mill;
        let real = match v {
            Value::Range(sigmas) => {
                let axis = self.sweep.as_ref().map_or(Axis::Vertical, |s| s.0);
                self.sweep = Some((axis, sigmas));
                return;
            }
            Value::Real(x) => x,
            Value::Integer(i) if key == "sensor.seed" => {
                self.sensor.seed = i as u64; // every bit of it, not through f64
                return;
            }
            Value::Integer(i) if key == "fault.seed" => {
                self.fault.sensor.seed = i as u64;
                self.fault.actuator.seed = i as u64 ^ ACTUATOR_SEED_SALT;
                return;
            }
            Value::Integer(i) => i as f64,
            Value::Word(w) => {
                match key {
                    "sim.model" => p.fidelity = word(&w),
                    "controller.law" => self.controller.law = word(&w),
                    "controller.estimator" => self.controller.estimator = word(&w),
                    "actuator.kind" => self.actuator.kind = word(&w),
                    "sweep.axis" => {
                        let axis = word(&w);
                        let sigmas = self.sweep.take().map(|s| s.1).unwrap_or_default();
                        self.sweep = Some((axis, sigmas));
                    }
                    _ => {}
                }
                return;
            }
        };
        if let Some(name) = key.strip_prefix("force.") {
            let idx = name[1..].parse::<usize>().unwrap_or(1) - 1;
            if name.starts_with('a') {
                p.overrides.a[idx] = Some(real);
            } else {
                p.overrides.b[idx] = Some(real);
            }
            return;
        }
        match key {
            "mill.mass_kg" => m.mass_kg = real,
            "mill.entry_thickness_m" => m.entry_thickness_m = real,
            "mill.exit_thickness_m" => m.exit_thickness_m = real,
            "mill.roll_radius_m" => m.roll_radius_m = real,
            "mill.roll_speed_m_s" => m.roll_speed_m_s = real,
            "mill.yield_stress_pa" => m.yield_stress_pa = real,
            "mill.back_tension_pa" => m.back_tension_pa = real,
            "mill.strip_width_m" => m.strip_width_m = real,
            "mill.k1_n_m" => m.k1_n_m = real,
            "mill.k2_n_m" => m.k2_n_m = real,
            "mill.c1_n_s_m" => m.c1_n_s_m = real,
            "mill.c2_n_s_m" => m.c2_n_s_m = real,
            "lubrication.viscosity_pa_s" => p.lubrication.viscosity_pa_s = real,
            "lubrication.pressure_viscosity_1_pa" => p.lubrication.pressure_viscosity_1_pa = real,
            "lubrication.contact_ratio" => p.lubrication.contact_ratio = real,
            "disturbance.p1_n" => p.disturbance.p1_n = real,
            "disturbance.p2_n" => p.disturbance.p2_n = real,
            "disturbance.sigma1_rad_s" => p.disturbance.sigma1_rad_s = real,
            "disturbance.sigma2_rad_s" => p.disturbance.sigma2_rad_s = real,
            "sim.control_rate_hz" => p.control_rate_hz = real,
            "sim.plant_substeps" => p.substeps = real as u32,
            "sim.duration_s" => self.duration_s = real,
            "sim.record_every" => self.record_every = real as u32,
            "sim.initial_x_m" => p.initial_m[0] = real,
            "sim.initial_y_m" => p.initial_m[1] = real,
            "sweep.settle_s" => self.settle_s = real,
            "sweep.measure_s" => self.measure_s = real,
            "controller.target_damping_ratio" => self.controller.target_damping_ratio = Some(real),
            "controller.velocity_gain_n_s_m" => self.controller.velocity_gain_n_s_m = Some(real),
            "controller.delay_gain_n_m" => self.controller.delay_gain_n_m = Some(real),
            "controller.delay_s" => self.controller.delay_s = Some(real),
            "controller.observer_hz" => self.controller.observer_hz = real,
            "controller.differentiator_hz" => self.controller.differentiator_hz = real,
            "controller.washout_hz" => self.controller.washout_hz = real,
            "controller.dc_reject_hz" => self.controller.dc_reject_hz = real,
            "controller.force_limit_n" => self.controller.force_limit_n = Some(real),
            "controller.rate_limit_n_s" => self.controller.rate_limit_n_s = real,
            "controller.ramp_s" => self.controller.ramp_s = real,
            "controller.fault_ramp_s" => self.controller.fault_ramp_s = real,
            "controller.enable_at_s" => self.controller.enable_at_s = real,
            "controller.disable_at_s" => self.controller.disable_at_s = Some(real),
            "controller.interlock_at_s" => self.controller.interlock_at_s = Some(real),
            "controller.bad_sample_tolerance" => self.controller.bad_sample_tolerance = real as u16,
            "actuator.force_limit_n" => self.actuator.force_limit_n = Some(real),
            "actuator.bandwidth_hz" => self.actuator.bandwidth_hz = Some(real),
            "actuator.damping_ratio" => self.actuator.damping_ratio = Some(real),
            "actuator.delay_samples" => self.actuator.delay_samples = Some(real as u16),
            "link.timeout_s" => self.link.timeout_s = real,
            "link.response_budget" => self.link.response_budget = real,
            "link.grace_s" => self.link.grace_s = real,
            "link.max_overruns" => self.link.max_overruns = real as u64,
            "link.watchdog_periods" => self.link.watchdog_periods = real as u32,
            "link.telemetry_every" => self.link.telemetry_every = real as u32,
            "fault.firmware_delay_us" => self.link.firmware_delay_us = real as u32,
            "fault.delay_ticks" => {
                (self.fault.sensor.delay_ticks, self.fault.actuator.delay_ticks) = (real as u8, real as u8)
            }
            "fault.sensor_drop" => self.fault.sensor.drop = real,
            "fault.sensor_delay" => self.fault.sensor.delay = real,
            "fault.sensor_duplicate" => self.fault.sensor.duplicate = real,
            "fault.sensor_reorder" => self.fault.sensor.reorder = real,
            "fault.sensor_corrupt" => self.fault.sensor.corrupt = real,
            "fault.actuator_drop" => self.fault.actuator.drop = real,
            "fault.actuator_delay" => self.fault.actuator.delay = real,
            "fault.actuator_duplicate" => self.fault.actuator.duplicate = real,
            "fault.actuator_reorder" => self.fault.actuator.reorder = real,
            "fault.actuator_corrupt" => self.fault.actuator.corrupt = real,
            "fault.sensor_dropout_at_s" => {
                let for_s = self.fault.sensor_dropout.map_or(f64::INFINITY, |w| w.for_s);
                self.fault.sensor_dropout = Some(FaultWindow { at_s: real, for_s });
            }
            "fault.sensor_dropout_s" => {
                let at_s = self.fault.sensor_dropout.map_or(0.0, |w| w.at_s);
                self.fault.sensor_dropout = Some(FaultWindow { at_s, for_s: real });
            }
            "fault.sensor_stuck_at_s" => {
                let for_s = self.fault.sensor_stuck.map_or(f64::INFINITY, |w| w.for_s);
                self.fault.sensor_stuck = Some(FaultWindow { at_s: real, for_s });
            }
            "fault.sensor_stuck_s" => {
                let at_s = self.fault.sensor_stuck.map_or(0.0, |w| w.at_s);
                self.fault.sensor_stuck = Some(FaultWindow { at_s, for_s: real });
            }
            "fault.actuator_limit_n" => self.fault.actuator_limit_n = Some(real),
            "fault.actuator_fail_at_s" => self.fault.actuator_fail_at_s = Some(real),
            "controller.stuck_samples" => self.controller.stuck_samples = Some(real as u16),
            "actuator.hold_ticks" => self.actuator.hold_ticks = real as u32,
            "sensor.probe_noise_m" => (self.sensor.noise_rms[0], self.sensor.noise_rms[2]) = (real, real),
            "sensor.accel_noise_m_s2" => (self.sensor.noise_rms[1], self.sensor.noise_rms[3]) = (real, real),
            "sensor.probe_range_m" => self.sensor.full_scale[0] = real,
            "sensor.accel_range_m_s2" => self.sensor.full_scale[1] = real,
            "sensor.adc_bits" => self.sensor.bits = real as u8,
            // Every key of KEYS is handled above; a new key without a field is
            // caught by the test `every_key_is_stored`.
            _ => {}
        }
    }

    /// Control periods in a run of `duration_s`.
    pub fn periods(&self, duration_s: f64) -> u64 {
        (duration_s * self.plant.control_rate_hz).round().max(1.0) as u64
    }
}

fn check(spec: &Key, value: &toml::Value) -> Result<Value, InputError> {
    let name = spec.name;
    let shown = value.to_string();
    match spec.kind {
        Kind::Real { min, max, open_min } => {
            let x = match value {
                toml::Value::Float(f) => *f,
                toml::Value::Integer(i) => *i as f64,
                _ => return Err(InputError(format!("{name} = {shown}: expected a number"))),
            };
            let lo_ok = if open_min { x > min } else { x >= min };
            if !x.is_finite() || !lo_ok || x > max {
                let lo = if open_min { "(" } else { "[" };
                return Err(InputError(format!("{name} = {shown}: must be in {lo}{min:e}, {max:e}]")));
            }
            Ok(Value::Real(x))
        }
        Kind::Integer { min, max } => match value {
            toml::Value::Integer(i) if (min..=max).contains(i) => Ok(Value::Integer(*i)),
            _ => Err(InputError(format!("{name} = {shown}: must be an integer in [{min}, {max}]"))),
        },
        Kind::Choice(words) => match value {
            toml::Value::String(w) if words.contains(&w.as_str()) => Ok(Value::Word(w.clone())),
            _ => Err(InputError(format!("{name} = {shown}: must be one of {}", words.join(", ")))),
        },
        Kind::Range => match value {
            toml::Value::String(w) => parse_range(w).map(Value::Range).map_err(|e| InputError(format!("{name}: {e}"))),
            _ => Err(InputError(format!("{name} = {shown}: must be a string \"MIN:MAX:N\""))),
        },
    }
}

/// The value of a word `check` accepted from the same table.
fn word<E: Words>(w: &str) -> E {
    E::from_word(w).unwrap_or(E::ALL[0])
}

/// `MIN:MAX:N` → N evenly spaced values.
pub fn parse_range(text: &str) -> Result<Vec<f64>, InputError> {
    let bad = |why: &str| InputError(format!("{text:?}: {why}; expected MIN:MAX:N, e.g. -20:60:401"));
    let parts: Vec<&str> = text.split(':').collect();
    if parts.len() != 3 {
        return Err(bad("three fields needed"));
    }
    let min: f64 = parts[0].trim().parse().map_err(|_| bad("MIN is not a number"))?;
    let max: f64 = parts[1].trim().parse().map_err(|_| bad("MAX is not a number"))?;
    let n: usize = parts[2].trim().parse().map_err(|_| bad("N is not a whole number"))?;
    if !(min.is_finite() && max.is_finite()) || min.abs() > 1e4 || max.abs() > 1e4 {
        return Err(bad("MIN and MAX must be finite, within ±1e4 rad/s"));
    }
    if max < min {
        return Err(bad("MAX must be >= MIN"));
    }
    if !(1..=1_000_000).contains(&n) || (n == 1 && max != min) {
        return Err(bad("N must be in [2, 1000000] (or 1 with MIN = MAX)"));
    }
    Ok((0..n).map(|i| if n == 1 { min } else { min + (max - min) * i as f64 / (n - 1) as f64 }).collect())
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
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

/// The reason of an I/O error without the "(os error N)" tail.
pub fn io_reason(e: &std::io::Error) -> String {
    let s = e.to_string();
    match s.find(" (os error") {
        Some(i) => s[..i].to_lowercase(),
        None => s,
    }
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
                Kind::Choice(w) => toml::Value::String(w[w.len() - 1].to_owned()),
                Kind::Range => toml::Value::String("0:1:3".into()),
            };
            let before = s.clone();
            s.apply(key.name, &value).unwrap();
            assert_ne!(s, before, "{} has no field", key.name);
        }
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
