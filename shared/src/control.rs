//! Chatter-suppression damping laws: fixed-step, f32 (the board's FPU), all
//! state in fixed-size types, no allocation and no panic in [`Law::step`].
//!
//! Two laws act on the vertical mode through the vertical actuator force u
//! (along +y_c, so m1ÿ + … = … + u):
//! - **velocity feedback** (active damping), u = −c_a·v̂, with v̂ from a
//!   kinematic observer fusing the displacement probe and the chock
//!   accelerometer (a steady-state Kalman filter designed for the measured
//!   noise), or from a band-limited differentiator of the probe alone;
//! - **delayed displacement feedback**, u = g·y(t − τ) (Peng 2021, 1780 mill),
//!   on the washed-out probe signal, through a delay line. By first-harmonic
//!   balance it adds damping g·sin(ωτ)/ω and stiffness −g·cos(ωτ).
//!
//! Both pass one output stage ([`OutputStage`]): DC rejection with
//! conditional integration (anti-windup), a bumpless enable/disable ramp, the
//! force limit, the rate limit, and the safe state (force ramped to zero) on
//! a fault.
//!
//! Design rules (host side, f64, [`design_velocity_gain`],
//! [`design_delay_gain`], [`design_observer`]) are documented in
//! `docs/control.md`.

use heapless::Deque;
use serde::{Deserialize, Serialize};

/// Longest delay line, in samples (51.2 ms at 10 kHz).
pub const MAX_DELAY_SAMPLES: usize = 512;

/// Which law runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LawKind {
    /// No control force (the output stage still runs: zero).
    Off,
    /// u = −c_a·v̂.
    Velocity,
    /// u = g·y(t − τ).
    DelayedDisplacement,
}

crate::words!(LawKind { Off => "off", Velocity => "velocity", DelayedDisplacement => "delayed-displacement" });

/// How the velocity is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Estimator {
    /// Probe + accelerometer, kinematic observer with gains (l1, l2).
    Observer,
    /// Probe only, first-order band-limited differentiator (Tustin).
    Differentiator,
}

crate::words!(Estimator { Observer => "observer", Differentiator => "differentiator" });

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

/// Everything a law needs; designed on the host, sent to the board.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LawConfig {
    /// Law.
    pub kind: LawKind,
    /// Control period T.
    pub period_s: f32,
    /// Velocity gain c_a.
    pub velocity_gain_n_s_m: f32,
    /// Velocity estimator.
    pub estimator: Estimator,
    /// Observer gains of the corrector (dimensionless, see [`design_observer`]).
    pub observer_gains: [f32; 2],
    /// Differentiator bandwidth.
    pub differentiator_hz: f32,
    /// Delayed-displacement gain g.
    pub delay_gain_n_m: f32,
    /// Delay τ in samples (≤ [`MAX_DELAY_SAMPLES`]).
    pub delay_samples: u16,
    /// Corner of the displacement washout (high-pass) of the delayed law.
    pub washout_hz: f32,
    /// Corner of the DC rejection of the output (0 disables it).
    pub dc_reject_hz: f32,
    /// Force limit of the command.
    pub force_limit_n: f32,
    /// Rate limit of the command.
    pub rate_limit_n_s: f32,
    /// Enable/disable ramp time (bumpless transfer).
    pub ramp_s: f32,
    /// Ramp time to zero force on a fault (the safe state).
    pub fault_ramp_s: f32,
}

impl Default for LawConfig {
    fn default() -> Self {
        Self {
            kind: LawKind::Off,
            period_s: 1e-4,
            velocity_gain_n_s_m: 0.0,
            estimator: Estimator::Observer,
            observer_gains: [0.1, 0.005],
            differentiator_hz: 2000.0,
            delay_gain_n_m: 0.0,
            delay_samples: 14,
            washout_hz: 5.0,
            dc_reject_hz: 2.0,
            force_limit_n: 1.5e6,
            rate_limit_n_s: 1e10,
            ramp_s: 0.05,
            fault_ramp_s: 0.01,
        }
    }
}

/// What the law is given each tick (SI, decoded from the ADC).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement {
    /// Probe: vertical roll displacement.
    pub y_m: f32,
    /// Accelerometer: vertical chock acceleration.
    pub ydd_m_s2: f32,
}

/// What the law reports each tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LawOutput {
    /// Force command after the output stage.
    pub force_n: f32,
    /// The law's raw demand before the output stage.
    pub demand_n: f32,
    /// Velocity estimate (velocity law) or delayed displacement (delayed law).
    pub signal: f32,
    /// Ramp factor in [0, 1].
    pub ramp: f32,
    /// The command was clipped by the force or rate limit.
    pub limited: bool,
}

/// Kinematic observer: position and velocity from the probe and the
/// accelerometer. Predict with the accelerometer (exact for piecewise-linear
/// acceleration), correct with the probe.
#[derive(Clone, Copy, Debug, Default)]
struct Observer {
    x: f32,
    v: f32,
    last_a: f32,
    primed: bool,
}

impl Observer {
    fn step(&mut self, m: &Measurement, gains: [f32; 2], t: f32) -> f32 {
        if !self.primed {
            *self = Self { x: m.y_m, v: 0.0, last_a: m.ydd_m_s2, primed: true };
            return 0.0;
        }
        let (a0, a1) = (self.last_a, m.ydd_m_s2);
        let x = self.x + t * self.v + t * t * (2.0 * a0 + a1) / 6.0;
        let v = self.v + 0.5 * t * (a0 + a1);
        let e = m.y_m - x;
        self.x = x + gains[0] * e;
        self.v = v + gains[1] * e / t;
        self.last_a = a1;
        self.v
    }
}

/// v = s/(1 + s/ω_c)·y by Tustin: a first-order band-limited differentiator.
#[derive(Clone, Copy, Debug, Default)]
struct Differentiator {
    last_y: f32,
    v: f32,
    primed: bool,
}

impl Differentiator {
    fn step(&mut self, y: f32, hz: f32, t: f32) -> f32 {
        if !self.primed {
            self.last_y = y;
            self.primed = true;
            return 0.0;
        }
        let wc = core::f32::consts::TAU * hz;
        let k = 2.0 / t;
        // v_k = [ω_c k (y_k − y_{k−1}) − (ω_c − k) v_{k−1}] / (k + ω_c)
        self.v = (wc * k * (y - self.last_y) - (wc - k) * self.v) / (k + wc);
        self.last_y = y;
        self.v
    }
}

/// First-order high-pass (Tustin), removes the static part of a signal.
#[derive(Clone, Copy, Debug, Default)]
struct Washout {
    last_in: f32,
    out: f32,
    primed: bool,
}

impl Washout {
    fn step(&mut self, x: f32, hz: f32, t: f32) -> f32 {
        if !self.primed {
            self.last_in = x;
            self.primed = true;
            return 0.0;
        }
        let a = core::f32::consts::PI * hz * t; // ω_c T / 2
        self.out = ((x - self.last_in) + (1.0 - a) * self.out) / (1.0 + a);
        self.last_in = x;
        self.out
    }
}

/// Ramp, DC rejection, limits and the safe state between a law and the DAC.
#[derive(Clone, Copy, Debug, Default)]
pub struct OutputStage {
    ramp: f32,
    dc: f32,
    last: f32,
}

impl OutputStage {
    /// One tick: `enabled` and not `fault` ramps the law in; otherwise the
    /// force ramps to zero (over `fault_ramp_s` on a fault). Returns the
    /// command and whether a limit clipped it.
    pub fn step(&mut self, demand: f32, enabled: bool, fault: bool, c: &LawConfig) -> (f32, bool) {
        let t = c.period_s;
        let (target, ramp_s) = if fault {
            (0.0, c.fault_ramp_s)
        } else if enabled {
            (1.0, c.ramp_s)
        } else {
            (0.0, c.ramp_s)
        };
        let step = if ramp_s > 0.0 { t / ramp_s } else { 1.0 };
        self.ramp = if self.ramp < target { (self.ramp + step).min(target) } else { (self.ramp - step).max(target) };
        // DC rejection: the damper must not carry static load (the gauge
        // control does); w is the demand less its slow mean.
        let w = demand - self.dc;
        let wanted = self.ramp * w;
        let limit = c.force_limit_n;
        let clipped = wanted.clamp(-limit, limit);
        let max_step = c.rate_limit_n_s * t;
        let change = clipped - self.last;
        let rate_limited = change.abs() > max_step;
        // Not `last + change`: that need not round back to `clipped`.
        let out = if rate_limited { self.last + max_step.copysign(change) } else { clipped };
        let limited = rate_limited || clipped != wanted;
        // Anti-windup by conditional integration: the mean is not updated
        // while the output is limited, so saturation cannot wind it up.
        if !limited && c.dc_reject_hz > 0.0 {
            self.dc += core::f32::consts::TAU * c.dc_reject_hz * t * w;
        }
        self.last = out;
        (out, limited)
    }

    /// Ramp factor in [0, 1].
    pub fn ramp(&self) -> f32 {
        self.ramp
    }
}

/// A damping law with its estimator, delay line and output stage.
#[derive(Clone, Debug)]
pub struct Law {
    config: LawConfig,
    observer: Observer,
    differentiator: Differentiator,
    washout: Washout,
    delay: Deque<f32, { MAX_DELAY_SAMPLES + 1 }>,
    output: OutputStage,
}

/// A configuration value that the law cannot run with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConfigError {
    /// Scenario key of the field.
    pub key: &'static str,
    /// What is allowed.
    pub allowed: &'static str,
}

impl Law {
    /// Checks the configuration and builds the law at rest.
    pub fn new(config: LawConfig) -> Result<Self, ConfigError> {
        let bad = |key, allowed| Err(ConfigError { key, allowed });
        let c = &config;
        if !(c.period_s > 0.0 && c.period_s.is_finite()) {
            return bad("sim.control_rate_hz", "must give a positive period");
        }
        if c.delay_samples as usize > MAX_DELAY_SAMPLES {
            return bad("controller.delay_s", "the delay line holds at most 512 samples");
        }
        for (key, v) in
            [("controller.velocity_gain_n_s_m", c.velocity_gain_n_s_m), ("controller.delay_gain_n_m", c.delay_gain_n_m)]
        {
            if !v.is_finite() {
                return bad(key, "must be finite");
            }
        }
        for (key, v) in [
            ("controller.force_limit_n", c.force_limit_n),
            ("controller.rate_limit_n_s", c.rate_limit_n_s),
            ("controller.differentiator_hz", c.differentiator_hz),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(key, "must be > 0");
            }
        }
        for (key, v) in [
            ("controller.washout_hz", c.washout_hz),
            ("controller.dc_reject_hz", c.dc_reject_hz),
            ("controller.ramp_s", c.ramp_s),
            ("controller.fault_ramp_s", c.fault_ramp_s),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(key, "must be >= 0");
            }
        }
        let [l1, l2] = c.observer_gains;
        // Error dynamics z² − (2 − l1 − l2)z + (1 − l1): Jury's conditions
        // for both poles inside the unit circle.
        if !(l1 > 0.0 && l1 < 2.0 && l2 > 0.0 && l2 < 4.0 - 2.0 * l1) {
            return bad("controller.observer_hz", "gives observer gains outside the stable range");
        }
        Ok(Self {
            config,
            observer: Observer::default(),
            differentiator: Differentiator::default(),
            washout: Washout::default(),
            delay: Deque::new(),
            output: OutputStage::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LawConfig {
        &self.config
    }

    /// One control tick. The estimators and the delay line run whether or
    /// not the law is enabled, so that enabling it is bumpless.
    pub fn step(&mut self, m: &Measurement, enabled: bool, fault: bool) -> LawOutput {
        let c = self.config;
        let t = c.period_s;
        let (demand, signal) = match c.kind {
            LawKind::Off => (0.0, 0.0),
            LawKind::Velocity => {
                let v = match c.estimator {
                    Estimator::Observer => self.observer.step(m, c.observer_gains, t),
                    Estimator::Differentiator => self.differentiator.step(m.y_m, c.differentiator_hz, t),
                };
                (-c.velocity_gain_n_s_m * v, v)
            }
            LawKind::DelayedDisplacement => {
                let y = self.washout.step(m.y_m, c.washout_hz, t);
                // Full line: the oldest sample is y(t − τ). Filling up, the
                // law sees zero (it is also ramped in from zero).
                if self.delay.len() > c.delay_samples as usize {
                    let _ = self.delay.pop_front();
                }
                let _ = self.delay.push_back(y);
                let delayed = if self.delay.len() > c.delay_samples as usize {
                    self.delay.front().copied().unwrap_or(0.0)
                } else {
                    0.0
                };
                (c.delay_gain_n_m * delayed, delayed)
            }
        };
        // A non-finite measurement must not reach the DAC: treat it as a fault.
        let (demand, fault) = if demand.is_finite() { (demand, fault) } else { (0.0, true) };
        let (force, limited) = self.output.step(demand, enabled, fault, &c);
        LawOutput { force_n: force, demand_n: demand, signal, ramp: self.output.ramp(), limited }
    }
}

/// Velocity gain for a target damping ratio of the vertical mode:
/// c_a = 2·m·ω·(ζ_target − ζ_0), with ζ_0 = α/(2ω) the mode's own.
pub fn design_velocity_gain(mass_kg: f64, omega_rad_s: f64, alpha_1_s: f64, zeta_target: f64) -> f64 {
    let zeta0 = alpha_1_s / (2.0 * omega_rad_s);
    2.0 * mass_kg * omega_rad_s * (zeta_target - zeta0)
}

/// Delay gain for a target damping ratio at delay τ: g·sin(ωτ)/ω adds the
/// damping 2·m·ω·(ζ_target − ζ_0), so g = 2·m·ω²·(ζ_target − ζ_0)/sin(ωτ).
pub fn design_delay_gain(mass_kg: f64, omega_rad_s: f64, alpha_1_s: f64, zeta_target: f64, delay_s: f64) -> f64 {
    let s = libm::sin(omega_rad_s * delay_s);
    let c = design_velocity_gain(mass_kg, omega_rad_s, alpha_1_s, zeta_target);
    if s.abs() < 1e-3 {
        return 0.0;
    }
    c * omega_rad_s / s
}

/// Observer gains (l1, l2) of the predict–correct kinematic observer.
///
/// With both noise levels given, the steady-state Kalman gains: state
/// (position, velocity), the accelerometer noise σ_a drives the prediction
/// (Q = G Gᵀ σ_a², G = (T²/2, T)), the probe noise σ_y is the measurement
/// noise; the Riccati equation is iterated to a fixed point. Otherwise both
/// error poles are placed at exp(−2π·f·T) for the bandwidth `fallback_hz`:
/// l1 = 1 − p², l2 = (1 − p)².
pub fn design_observer(period_s: f64, probe_noise_m: f64, accel_noise_m_s2: f64, fallback_hz: f64) -> [f64; 2] {
    let t = period_s;
    if probe_noise_m > 0.0 && accel_noise_m_s2 > 0.0 {
        let (g0, g1) = (0.5 * t * t, t);
        let q = accel_noise_m_s2 * accel_noise_m_s2;
        let r = probe_noise_m * probe_noise_m;
        // P is the a-priori covariance [[p00, p01], [p01, p11]].
        let (mut p00, mut p01, mut p11) = (r, 0.0, r / (t * t));
        let mut k = (0.0, 0.0);
        for _ in 0..100_000 {
            // Correct.
            let s = p00 + r;
            let (k0, k1) = (p00 / s, p01 / s);
            let (c00, c01, c11) = ((1.0 - k0) * p00, (1.0 - k0) * p01, p11 - k1 * p01);
            // Predict: A P Aᵀ + Q, A = [[1, T], [0, 1]].
            let n00 = c00 + 2.0 * t * c01 + t * t * c11 + g0 * g0 * q;
            let n01 = c01 + t * c11 + g0 * g1 * q;
            let n11 = c11 + g1 * g1 * q;
            let done = libm::fabs(n00 - p00) <= 1e-14 * n00 && libm::fabs(n11 - p11) <= 1e-14 * n11;
            (p00, p01, p11) = (n00, n01, n11);
            k = (k0, k1);
            if done {
                break;
            }
        }
        [k.0, k.1 * t]
    } else {
        let p = libm::exp(-core::f64::consts::TAU * fallback_hz * t);
        [1.0 - p * p, (1.0 - p) * (1.0 - p)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(kind: LawKind) -> LawConfig {
        LawConfig { kind, velocity_gain_n_s_m: 1e7, delay_gain_n_m: 1e9, ramp_s: 0.01, ..LawConfig::default() }
    }

    /// Sampled y = A sin ωt with its exact acceleration.
    fn sample(k: u32, t: f32) -> Measurement {
        let w = 1129.0f64;
        let a = 1e-4;
        let time = k as f64 * t as f64;
        Measurement { y_m: (a * (w * time).sin()) as f32, ydd_m_s2: (-a * w * w * (w * time).sin()) as f32 }
    }

    #[test]
    fn observer_recovers_the_velocity_of_a_sinusoid() {
        let c = config(LawKind::Velocity);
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
        let c = LawConfig { estimator: Estimator::Differentiator, ..config(LawKind::Velocity) };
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
        let c = LawConfig { washout_hz: 0.0, delay_samples: 7, ..config(LawKind::DelayedDisplacement) };
        let mut law = Law::new(c).unwrap();
        let mut seen = [0.0f32; 40];
        for (k, s) in seen.iter_mut().enumerate() {
            *s = law.step(&Measurement { y_m: k as f32, ydd_m_s2: 0.0 }, true, false).signal;
        }
        // Washout at 0 Hz passes differences from the first sample: y_k − y_0 = k.
        assert_eq!(seen[7], 0.0);
        assert_eq!(seen[20], 13.0);
    }

    #[test]
    fn enabling_is_bumpless_and_a_fault_ramps_to_zero() {
        let c = config(LawKind::Velocity);
        let mut law = Law::new(c).unwrap();
        let mut prev = 0.0f32;
        let mut max_jump = 0.0f32;
        let ramp_ticks = (c.ramp_s / c.period_s) as u32;
        for k in 0..4000 {
            let enabled = k >= 1000;
            let fault = k >= 3000;
            let out = law.step(&sample(k, c.period_s), enabled, fault);
            if k < 1000 {
                assert_eq!(out.force_n, 0.0);
            }
            max_jump = max_jump.max((out.force_n - prev).abs());
            prev = out.force_n;
            if k == 3000 + (c.fault_ramp_s / c.period_s) as u32 + 1 {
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
        let c = LawConfig {
            kind: LawKind::DelayedDisplacement,
            delay_gain_n_m: 1.0,
            delay_samples: 0,
            washout_hz: 0.0,
            force_limit_n: 100.0,
            rate_limit_n_s: 1e6, // 100 N per tick
            ramp_s: 0.0,
            dc_reject_hz: 5.0,
            ..LawConfig::default()
        };
        let mut law = Law::new(c).unwrap();
        law.step(&Measurement::default(), true, false);
        // One second of a 1000 N demand: saturated at 100 N throughout.
        for _ in 0..10_000 {
            let out = law.step(&Measurement { y_m: 1000.0, ydd_m_s2: 0.0 }, true, false);
            assert!(out.force_n.abs() <= 100.0 && out.limited);
        }
        // Then 10 N. The slow mean was frozen while the output was limited,
        // so the command is back on the demand at once (less the few ticks of
        // DC rejection since). Integrating regardless would have wound the
        // mean up towards 1000 N and held the output at −100 N.
        let mut last = 0.0;
        for _ in 0..3 {
            last = law.step(&Measurement { y_m: 10.0, ydd_m_s2: 0.0 }, true, false).force_n;
        }
        assert!((last - 10.0).abs() < 0.1, "{last}");
    }

    #[test]
    fn rate_limit_bounds_each_step() {
        let c = LawConfig {
            kind: LawKind::Velocity,
            estimator: Estimator::Differentiator,
            velocity_gain_n_s_m: -1.0,
            rate_limit_n_s: 1e4, // 1 N per tick
            ramp_s: 0.0,
            dc_reject_hz: 0.0,
            ..LawConfig::default()
        };
        let mut law = Law::new(c).unwrap();
        let mut prev = 0.0f32;
        for k in 0..100 {
            let y = if k > 10 { 1.0 } else { 0.0 }; // a step: a huge derivative
            let out = law.step(&Measurement { y_m: y, ydd_m_s2: 0.0 }, true, false);
            assert!((out.force_n - prev).abs() <= 1.0001);
            prev = out.force_n;
        }
    }

    #[test]
    fn non_finite_input_goes_to_the_safe_state() {
        let mut law = Law::new(LawConfig { ramp_s: 0.0, fault_ramp_s: 0.0, ..config(LawKind::Velocity) }).unwrap();
        for k in 0..10 {
            law.step(&sample(k, 1e-4), true, false);
        }
        let out = law.step(&Measurement { y_m: f32::NAN, ydd_m_s2: 0.0 }, true, false);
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
