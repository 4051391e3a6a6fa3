//! Chatter-suppression damping laws: fixed-step, f32 (the board's FPU), all
//! state in fixed-size types, no allocation and no panic in [`Law::step`].
//!
//! Every law acts on the vertical mode through the vertical actuator force u
//! (along +y_c, so m1ÿ + … = … + u), one module each, each with its typed
//! parameters:
//! - **velocity feedback** ([`velocity`]), u = −c_a·v̂;
//! - **delayed displacement feedback** ([`delayed`]), u = g·y(t − τ);
//! - **a law as data** ([`lti`]): a state space or second-order sections
//!   designed elsewhere (python-control, MATLAB), on up to four measurements.
//!
//! All pass one output stage ([`OutputStage`]): DC rejection with
//! conditional integration (anti-windup), a bumpless enable/disable ramp, the
//! force limit, the rate limit, and the safe state (force ramped to zero) on
//! a fault.
//!
//! A built-in law added in Rust is a module here with its parameters, a
//! variant of [`LawParams`] and of the state, and its arm in [`Law::step`].
//! Design rules (host side, f64, [`design_velocity_gain`],
//! [`design_delay_gain`], [`design_observer`]) are documented in
//! `docs/control.md`.

pub mod delayed;
mod design;
pub mod lti;
mod output;
pub mod velocity;

use serde::{Deserialize, Serialize};

pub use delayed::{DelayConfig, MAX_DELAY_SAMPLES};
pub use design::{design_delay_gain, design_observer, design_velocity_gain};
pub use lti::{LtiConfig, LtiForm, Signal};
pub use output::{OutputConfig, OutputStage};
pub use velocity::{Estimator, VelocityConfig};

/// Which law runs (`controller.law`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LawKind {
    /// No control force (the output stage still runs: zero).
    Off,
    /// u = −c_a·v̂.
    Velocity,
    /// u = g·y(t − τ).
    DelayedDisplacement,
    /// A state space or second-order sections given as data.
    Lti,
}

crate::words!(LawKind { Off => "off", Velocity => "velocity", DelayedDisplacement => "delayed-displacement", Lti => "lti" });

/// When the damping law's output may ramp in (`controller.enable`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum EnableMode {
    /// Whenever the supervisory enable is high (the behaviour before the detector).
    #[default]
    Always,
    /// Only once the chatter detector has first fired (and the enable is high).
    OnDetect,
}

crate::words!(EnableMode { Always => "always", OnDetect => "on-detect" });

/// Whether the board's chatter detector runs (`controller.detect`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Detection {
    /// Not run: the CHATTER bit never appears (the goldens' traces).
    #[default]
    Off,
    /// Run every tick.
    On,
}

crate::words!(Detection { Off => "off", On => "on" });

/// The law that runs, with its own parameters.
// No heap on the board to box a law as data in; one lives per board.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum LawParams {
    /// No control force.
    Off,
    /// Velocity feedback.
    Velocity(VelocityConfig),
    /// Delayed displacement feedback.
    DelayedDisplacement(DelayConfig),
    /// A law as data.
    Lti(LtiConfig),
}

impl LawParams {
    /// Its word.
    pub fn kind(&self) -> LawKind {
        match self {
            Self::Off => LawKind::Off,
            Self::Velocity(_) => LawKind::Velocity,
            Self::DelayedDisplacement(_) => LawKind::DelayedDisplacement,
            Self::Lti(_) => LawKind::Lti,
        }
    }

    /// The gain on the law's output: c_a, g or a law as data's gain (what
    /// the margins scale); 0 for no law.
    pub fn gain(&self) -> f32 {
        match self {
            Self::Off => 0.0,
            Self::Velocity(v) => v.gain_n_s_m,
            Self::DelayedDisplacement(d) => d.gain_n_m,
            Self::Lti(l) => l.gain,
        }
    }

    /// The same law with its output gain set to `gain` (a gain retune);
    /// no law stays no law.
    pub fn with_gain(self, gain: f32) -> Self {
        match self {
            Self::Off => Self::Off,
            Self::Velocity(v) => Self::Velocity(VelocityConfig { gain_n_s_m: gain, ..v }),
            Self::DelayedDisplacement(d) => Self::DelayedDisplacement(DelayConfig { gain_n_m: gain, ..d }),
            Self::Lti(l) => Self::Lti(LtiConfig { gain, ..l }),
        }
    }

    /// Checks the law's own parameters (not the output stage's).
    pub fn check(&self) -> Result<(), ConfigError> {
        match self {
            Self::Off => Ok(()),
            Self::Velocity(v) => v.check(),
            Self::DelayedDisplacement(d) => d.check(),
            Self::Lti(l) => l.check(),
        }
    }
}

/// Everything a law needs; designed on the host, sent to the board.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LawConfig {
    /// Control period T.
    pub period_s: f32,
    /// The law.
    pub law: LawParams,
    /// The output stage.
    pub output: OutputConfig,
}

impl Default for LawConfig {
    fn default() -> Self {
        Self { period_s: 1e-4, law: LawParams::Off, output: OutputConfig::default() }
    }
}

/// What the law is given each tick (SI, decoded from the ADC).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement {
    /// Probe: vertical roll displacement.
    pub y_m: f32,
    /// Accelerometer: vertical chock acceleration.
    pub ydd_m_s2: f32,
    /// Probe: horizontal roll displacement.
    pub x_m: f32,
    /// Accelerometer: horizontal chock acceleration.
    pub xdd_m_s2: f32,
}

/// What the law reports each tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LawOutput {
    /// Force command after the output stage.
    pub force_n: f32,
    /// The law's raw demand before the output stage.
    pub demand_n: f32,
    /// Velocity estimate (velocity law), delayed displacement (delayed
    /// law) or the output before the gain (a law as data).
    pub signal: f32,
    /// Ramp factor in [0, 1].
    pub ramp: f32,
    /// The command was clipped by the force or rate limit.
    pub limited: bool,
    /// The law's output (or state) was not finite this tick: its state was
    /// reset and the demand is zero.
    pub diverged: bool,
}

/// A configuration field, as the board names it when it refuses one (the
/// host maps each to its scenario key).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Field {
    /// The control period.
    ControlRate,
    /// The output stage's force limit.
    ForceLimit,
    /// The output stage's rate limit.
    RateLimit,
    /// The output stage's DC rejection.
    DcReject,
    /// The enable ramp.
    Ramp,
    /// The fault ramp.
    FaultRamp,
    /// The velocity gain.
    VelocityGain,
    /// The differentiator's bandwidth.
    DifferentiatorBandwidth,
    /// The observer's gains.
    ObserverGains,
    /// The delay line's length.
    Delay,
    /// The delayed law's gain.
    DelayGain,
    /// The displacement washout.
    Washout,
    /// A law as data: its inputs.
    LtiInputs,
    /// A law as data: its matrices' or sections' sizes.
    LtiShape,
    /// A law as data: an entry of a matrix or section.
    LtiEntry,
    /// A law as data: its gain.
    LtiGain,
}

/// A configuration value that the law cannot run with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConfigError {
    /// The field.
    pub field: Field,
    /// What is allowed.
    pub allowed: &'static str,
}

/// The state of the law that runs.
// No heap on the board to box the delay line in; one lives per board.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum LawState {
    Off,
    Velocity(velocity::VelocityState),
    Delayed(delayed::DelayState),
    Lti(lti::LtiState),
}

impl LawState {
    fn at_rest(law: &LawParams) -> Self {
        match law {
            LawParams::Off => Self::Off,
            LawParams::Velocity(_) => Self::Velocity(Default::default()),
            LawParams::DelayedDisplacement(_) => Self::Delayed(Default::default()),
            LawParams::Lti(_) => Self::Lti(Default::default()),
        }
    }
}

/// A damping law with its state and output stage.
#[derive(Clone, Debug)]
pub struct Law {
    config: LawConfig,
    state: LawState,
    output: OutputStage,
}

impl Law {
    /// Checks the configuration and builds the law at rest.
    pub fn new(config: LawConfig) -> Result<Self, ConfigError> {
        let bad = |field, allowed| Err(ConfigError { field, allowed });
        let c = &config;
        if !(c.period_s > 0.0 && c.period_s.is_finite()) {
            return bad(Field::ControlRate, "must give a positive period");
        }
        c.law.check()?;
        let o = &c.output;
        for (field, v) in [(Field::ForceLimit, o.force_limit_n), (Field::RateLimit, o.rate_limit_n_s)] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(field, "must be > 0");
            }
        }
        for (field, v) in
            [(Field::DcReject, o.dc_reject_hz), (Field::Ramp, o.ramp_s), (Field::FaultRamp, o.fault_ramp_s)]
        {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(field, "must be >= 0");
            }
        }
        Ok(Self { config, state: LawState::at_rest(&c.law), output: OutputStage::default() })
    }

    /// Replaces the running law between two ticks (a retune), checked as
    /// [`Law::new`] checks it; refused, the running law goes on unchanged.
    /// Bumpless: the output stage keeps its ramp, DC mean and last command,
    /// so the command moves from where it was by at most the rate limit.
    /// The new law starts at rest, unless only its gain changed: then its
    /// state (observer, delay line, states) goes on.
    pub fn retune(&mut self, law: LawParams) -> Result<(), ConfigError> {
        law.check()?;
        if law.with_gain(0.0) != self.config.law.with_gain(0.0) {
            self.state = LawState::at_rest(&law);
        }
        self.config.law = law;
        Ok(())
    }

    /// The configuration.
    pub fn config(&self) -> &LawConfig {
        &self.config
    }

    /// One control tick. The estimators and the delay line run whether or
    /// not the law is enabled, so that enabling it is bumpless; a law as
    /// data rests (zero state) while `fault` holds the safe state.
    pub fn step(&mut self, m: &Measurement, enabled: bool, fault: bool) -> LawOutput {
        let c = &self.config;
        let t = c.period_s;
        let mut diverged = false;
        let (demand, signal) = match (&c.law, &mut self.state) {
            (LawParams::Velocity(p), LawState::Velocity(s)) => s.step(p, m, t),
            (LawParams::DelayedDisplacement(p), LawState::Delayed(s)) => s.step(p, m.y_m, t),
            (LawParams::Lti(p), LawState::Lti(s)) => {
                if fault {
                    s.reset();
                    (0.0, 0.0)
                } else {
                    match s.step(p, m) {
                        Some(y) => (p.gain * y, y),
                        None => {
                            diverged = true;
                            (0.0, 0.0)
                        }
                    }
                }
            }
            _ => (0.0, 0.0),
        };
        // A non-finite measurement must not reach the DAC: treat it as a fault.
        let (demand, fault) = if demand.is_finite() { (demand, fault) } else { (0.0, true) };
        let (force, limited) = self.output.step(demand, enabled, fault, t, &c.output);
        LawOutput { force_n: force, demand_n: demand, signal, ramp: self.output.ramp(), limited, diverged }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn velocity(v: VelocityConfig) -> LawConfig {
        LawConfig {
            law: LawParams::Velocity(v),
            output: OutputConfig { ramp_s: 0.01, ..OutputConfig::default() },
            ..LawConfig::default()
        }
    }

    fn observer() -> LawConfig {
        velocity(VelocityConfig { gain_n_s_m: 1e7, ..VelocityConfig::default() })
    }

    fn delayed(d: DelayConfig, output: OutputConfig) -> LawConfig {
        LawConfig { law: LawParams::DelayedDisplacement(d), output, ..LawConfig::default() }
    }

    fn probe(y_m: f32) -> Measurement {
        Measurement { y_m, ..Measurement::default() }
    }

    /// Sampled y = A sin ωt with its exact acceleration.
    fn sample(k: u32, t: f32) -> Measurement {
        let w = 1129.0f64;
        let a = 1e-4;
        let time = k as f64 * t as f64;
        Measurement {
            y_m: (a * (w * time).sin()) as f32,
            ydd_m_s2: (-a * w * w * (w * time).sin()) as f32,
            ..Measurement::default()
        }
    }

    #[test]
    fn observer_recovers_the_velocity_of_a_sinusoid() {
        let c = observer();
        let mut law = Law::new(c).unwrap();
        let mut worst = 0.0f32;
        for k in 0..5000 {
            let out = law.step(&sample(k, c.period_s), true, false);
            if k > 2000 {
                let time = k as f64 * c.period_s as f64;
                let v = (1e-4 * 1129.0 * (1129.0 * time).cos()) as f32;
                worst = worst.max((out.signal - v).abs());
            }
        }
        // 0.113 m/s amplitude; the estimate is within 1 %.
        assert!(worst < 1.2e-3, "worst velocity error {worst}");
    }

    #[test]
    fn differentiator_lags_by_its_bandwidth() {
        let c = velocity(VelocityConfig {
            gain_n_s_m: 1e7,
            estimator: Estimator::Differentiator,
            ..VelocityConfig::default()
        });
        let mut law = Law::new(c).unwrap();
        let mut peak = 0.0f32;
        for k in 0..5000 {
            let out = law.step(&sample(k, c.period_s), true, false);
            if k > 2000 {
                peak = peak.max(out.signal.abs());
            }
        }
        // |H| = 1/√(1 + (f/f_c)²) at 180 Hz with f_c = 2 kHz: −0.4 %.
        let want = 1e-4 * 1129.0 / (1.0 + (179.7f32 / 2000.0).powi(2)).sqrt();
        assert!((peak / want - 1.0).abs() < 0.01, "{peak} vs {want}");
    }

    #[test]
    fn delay_line_delays_by_the_configured_samples() {
        let c = delayed(
            DelayConfig { gain_n_m: 1e9, delay_samples: 7, washout_hz: 0.0 },
            OutputConfig { ramp_s: 0.01, ..OutputConfig::default() },
        );
        let mut law = Law::new(c).unwrap();
        let mut seen = [0.0f32; 40];
        for (k, s) in seen.iter_mut().enumerate() {
            *s = law.step(&probe(k as f32), true, false).signal;
        }
        // Washout at 0 Hz passes differences from the first sample: y_k − y_0 = k.
        assert_eq!(seen[7], 0.0);
        assert_eq!(seen[20], 13.0);
    }

    #[test]
    fn enabling_is_bumpless_and_a_fault_ramps_to_zero() {
        let c = observer();
        let mut law = Law::new(c).unwrap();
        let mut prev = 0.0f32;
        let mut max_jump = 0.0f32;
        let ramp_ticks = (c.output.ramp_s / c.period_s) as u32;
        for k in 0..4000 {
            let enabled = k >= 1000;
            let fault = k >= 3000;
            let out = law.step(&sample(k, c.period_s), enabled, fault);
            if k < 1000 {
                assert_eq!(out.force_n, 0.0);
            }
            max_jump = max_jump.max((out.force_n - prev).abs());
            prev = out.force_n;
            if k == 3000 + (c.output.fault_ramp_s / c.period_s) as u32 + 1 {
                assert_eq!(out.force_n, 0.0, "safe state reached after the fault ramp");
            }
        }
        // The largest tick-to-tick change is that of the running law
        // (1e7 · 0.113 m/s · ω T ≈ 1.3e5 N), not a step to full force.
        let running = 1e7 * 1e-4 * 1129.0 * 1129.0 * c.period_s;
        assert!(max_jump <= 1.05 * running, "jump {max_jump} vs {running} ({ramp_ticks} ramp ticks)");
    }

    #[test]
    fn limits_hold_and_saturation_does_not_wind_up() {
        // Delayed law with no delay and no washout: demand = g·(y − y_0).
        let c = delayed(
            DelayConfig { gain_n_m: 1.0, delay_samples: 0, washout_hz: 0.0 },
            OutputConfig {
                force_limit_n: 100.0,
                rate_limit_n_s: 1e6, // 100 N per tick
                ramp_s: 0.0,
                dc_reject_hz: 5.0,
                ..OutputConfig::default()
            },
        );
        let mut law = Law::new(c).unwrap();
        law.step(&Measurement::default(), true, false);
        // One second of a 1000 N demand: saturated at 100 N throughout.
        for _ in 0..10_000 {
            let out = law.step(&probe(1000.0), true, false);
            assert!(out.force_n.abs() <= 100.0 && out.limited);
        }
        // Then 10 N. The slow mean was frozen while the output was limited,
        // so the command is back on the demand at once (less the few ticks of
        // DC rejection since). Integrating regardless would have wound the
        // mean up towards 1000 N and held the output at −100 N.
        let mut last = 0.0;
        for _ in 0..3 {
            last = law.step(&probe(10.0), true, false).force_n;
        }
        assert!((last - 10.0).abs() < 0.1, "{last}");
    }

    #[test]
    fn rate_limit_bounds_each_step() {
        let c = LawConfig {
            law: LawParams::Velocity(VelocityConfig {
                estimator: Estimator::Differentiator,
                gain_n_s_m: -1.0,
                ..VelocityConfig::default()
            }),
            output: OutputConfig {
                rate_limit_n_s: 1e4, // 1 N per tick
                ramp_s: 0.0,
                dc_reject_hz: 0.0,
                ..OutputConfig::default()
            },
            ..LawConfig::default()
        };
        let mut law = Law::new(c).unwrap();
        let mut prev = 0.0f32;
        for k in 0..100 {
            let y = if k > 10 { 1.0 } else { 0.0 }; // a step: a huge derivative
            let out = law.step(&probe(y), true, false);
            assert!((out.force_n - prev).abs() <= 1.0001);
            prev = out.force_n;
        }
    }

    #[test]
    fn a_retune_is_bumpless_and_a_bad_one_leaves_the_law_running() {
        let mut c = observer();
        c.output.rate_limit_n_s = 1e8; // 1e4 N per tick
        let mut law = Law::new(c).unwrap();
        let mut prev = 0.0f32;
        let max_step = c.output.rate_limit_n_s * c.period_s;
        for k in 0..3000 {
            if k == 1500 {
                // A different law, at rest, with a demand far from the running one's.
                let d = DelayConfig { gain_n_m: 5e10, delay_samples: 3, washout_hz: 0.0 };
                law.retune(LawParams::DelayedDisplacement(d)).unwrap();
            }
            let out = law.step(&sample(k, c.period_s), true, false);
            assert!((out.force_n - prev).abs() <= max_step * 1.0001, "tick {k}: {} → {}", prev, out.force_n);
            prev = out.force_n;
        }
        let running = *law.config();
        let bad = LawParams::Velocity(VelocityConfig { gain_n_s_m: f32::NAN, ..VelocityConfig::default() });
        assert_eq!(law.retune(bad).unwrap_err().field, Field::VelocityGain);
        assert_eq!(*law.config(), running, "the refused retune changed nothing");
    }

    #[test]
    fn a_gain_retune_keeps_the_law_state() {
        let c = observer();
        let (mut kept, mut fresh) = (Law::new(c).unwrap(), Law::new(c).unwrap());
        for k in 0..2000 {
            kept.step(&sample(k, c.period_s), true, false);
            fresh.step(&sample(k, c.period_s), true, false);
        }
        let doubled = c.law.with_gain(2.0 * c.law.gain());
        kept.retune(doubled).unwrap();
        // A law rebuilt at rest has no velocity estimate; the retuned one does.
        let mut rebuilt = Law::new(LawConfig { law: doubled, ..c }).unwrap();
        let k = 2000;
        let (a, b) = (kept.step(&sample(k, c.period_s), true, false), fresh.step(&sample(k, c.period_s), true, false));
        assert_eq!(a.signal, b.signal, "the observer went on");
        assert_eq!(a.demand_n, 2.0 * b.demand_n);
        assert_ne!(rebuilt.step(&sample(k, c.period_s), true, false).signal, a.signal);
    }

    #[test]
    fn non_finite_input_goes_to_the_safe_state() {
        let mut c = observer();
        c.output = OutputConfig { ramp_s: 0.0, fault_ramp_s: 0.0, ..c.output };
        let mut law = Law::new(c).unwrap();
        for k in 0..10 {
            law.step(&sample(k, 1e-4), true, false);
        }
        let out = law.step(&probe(f32::NAN), true, false);
        assert_eq!(out.force_n, 0.0);
    }

    #[test]
    fn observer_design_is_stable_and_kalman_when_noise_is_known() {
        let [l1, l2] = design_observer(1e-4, 0.2e-6, 0.05, 50.0);
        assert!(l1 > 0.0 && l1 < 1.0 && l2 > 0.0 && l2 < 4.0 - 2.0 * l1, "{l1} {l2}");
        let [p1, p2] = design_observer(1e-4, 0.0, 0.0, 50.0);
        let p = (-core::f64::consts::TAU * 50.0 * 1e-4f64).exp();
        assert!((p1 - (1.0 - p * p)).abs() < 1e-15 && (p2 - (1.0 - p) * (1.0 - p)).abs() < 1e-15);
    }

    #[test]
    fn gain_design_rules() {
        let (m, w, a) = (1.44e5, 1129.0, 7.0);
        let c = design_velocity_gain(m, w, a, 0.05);
        assert!((a + c / m) / (2.0 * w) - 0.05 < 1e-12);
        let tau = core::f64::consts::FRAC_PI_2 / w;
        assert!((design_delay_gain(m, w, a, 0.05, tau) - c * w).abs() < 1e-6 * c * w);
    }
}
