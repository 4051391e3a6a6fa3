//! What a scenario is: the plant, the run's controls, the controller, the
//! actuator, the sensors, the link's timing rules and the faults, as data,
//! with the built-in scenario's values. The key table (`keys`) sets and
//! reads it; nothing here depends on what runs it.

use shared::channel::ChannelFaults;
use shared::control::{Detection, EnableMode, Estimator, LawKind, Signal};
use shared::devices::{ActuatorConfig, ActuatorKind, SensorConfig};
use shared::plant::PlantSpec;
use shared::Axis;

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
    /// A law as data (`controller.lti.*`, `controller.law_file`).
    pub lti: LtiSpec,
    /// Retunes from outside during the run (`controller.retune = on`:
    /// over iceoryx2, `mill/<run>/retune`).
    pub outside_retunes: bool,
    /// Retunes at given times (`[[controller.schedule]]`), in time order.
    pub schedule: Vec<ScheduleEntry>,
    /// The stand of a train the board sits on (1 = F1); 0: the last.
    pub stand: u8,
}

/// One retune of `[[controller.schedule]]`: at the first tick boundary at
/// or after `at_s`, the board's law becomes another.
#[derive(Clone, Debug, PartialEq)]
pub struct ScheduleEntry {
    /// When (s from the run's start).
    pub at_s: f64,
    /// What the law becomes.
    pub change: Retune,
}

/// What a scheduled retune changes.
#[derive(Clone, Debug, PartialEq)]
pub enum Retune {
    /// A law file's law replaces the running one (`law_file`).
    Law(LtiSpec),
    /// The running law's gain becomes this (`gain`: c_a, g or the law as
    /// data's gain).
    Gain(f64),
}

/// A law as data as the scenario gives it (f64, as written; the design
/// checks it and rounds it to the board's f32, `docs/control.md`).
#[derive(Clone, Debug, PartialEq)]
pub struct LtiSpec {
    /// The measurements it reads, in order.
    pub inputs: Vec<Signal>,
    /// State space: A (n × n).
    pub a: Option<Vec<Vec<f64>>>,
    /// State space: B (n × m).
    pub b: Option<Vec<Vec<f64>>>,
    /// State space: C (1 × n).
    pub c: Option<Vec<Vec<f64>>>,
    /// State space: D (1 × m); zero when not given.
    pub d: Option<Vec<Vec<f64>>>,
    /// Second-order sections, scipy's layout [b0, b1, b2, a0, a1, a2].
    pub sos: Option<Vec<Vec<f64>>>,
    /// Scales the output.
    pub gain: f64,
    /// The law's sample time, if given (it must be the control period).
    pub dt: Option<f64>,
    /// The file it was read from, as given (`controller.law_file`).
    pub file: Option<String>,
}

impl Default for LtiSpec {
    fn default() -> Self {
        Self { inputs: Vec::new(), a: None, b: None, c: None, d: None, sos: None, gain: 1.0, dt: None, file: None }
    }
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
            lti: LtiSpec::default(),
            outside_retunes: false,
            stand: 0,
            schedule: Vec::new(),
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
pub(super) const ACTUATOR_SEED_SALT: u64 = 0x9e37_79b9_7f4a_7c15;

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
