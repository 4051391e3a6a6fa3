//! Velocity feedback (active damping), u = −c_a·v̂, with v̂ from a kinematic
//! observer fusing the displacement probe and the chock accelerometer (a
//! steady-state Kalman filter designed for the measured noise,
//! [`super::design_observer`]), or from a band-limited differentiator of the
//! probe alone.

use serde::{Deserialize, Serialize};

use super::{ConfigError, Field, Measurement};

/// How the velocity is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Estimator {
    /// Probe + accelerometer, kinematic observer with gains (l1, l2).
    Observer,
    /// Probe only, first-order band-limited differentiator (Tustin).
    Differentiator,
}

crate::words!(Estimator { Observer => "observer", Differentiator => "differentiator" });

/// The velocity law's parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VelocityConfig {
    /// Velocity gain c_a.
    pub gain_n_s_m: f32,
    /// Velocity estimator.
    pub estimator: Estimator,
    /// Observer gains of the corrector (dimensionless, see [`super::design_observer`]).
    pub observer_gains: [f32; 2],
    /// Differentiator bandwidth.
    pub differentiator_hz: f32,
}

impl Default for VelocityConfig {
    fn default() -> Self {
        Self {
            gain_n_s_m: 0.0,
            estimator: Estimator::Observer,
            observer_gains: [0.1, 0.005],
            differentiator_hz: 2000.0,
        }
    }
}

impl VelocityConfig {
    pub(super) fn check(&self) -> Result<(), ConfigError> {
        if !self.gain_n_s_m.is_finite() {
            return Err(ConfigError { field: Field::VelocityGain, allowed: "must be finite" });
        }
        if !(self.differentiator_hz > 0.0 && self.differentiator_hz.is_finite()) {
            return Err(ConfigError { field: Field::DifferentiatorBandwidth, allowed: "must be > 0" });
        }
        let [l1, l2] = self.observer_gains;
        // Error dynamics z² − (2 − l1 − l2)z + (1 − l1): Jury's conditions
        // for both poles inside the unit circle.
        if !(l1 > 0.0 && l1 < 2.0 && l2 > 0.0 && l2 < 4.0 - 2.0 * l1) {
            return Err(ConfigError {
                field: Field::ObserverGains,
                allowed: "gives observer gains outside the stable range",
            });
        }
        Ok(())
    }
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

/// The velocity law's state: both estimators (only the configured one runs).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct VelocityState {
    observer: Observer,
    differentiator: Differentiator,
}

impl VelocityState {
    /// The demand and the velocity estimate.
    pub(super) fn step(&mut self, c: &VelocityConfig, m: &Measurement, t: f32) -> (f32, f32) {
        let v = match c.estimator {
            Estimator::Observer => self.observer.step(m, c.observer_gains, t),
            Estimator::Differentiator => self.differentiator.step(m.y_m, c.differentiator_hz, t),
        };
        (-c.gain_n_s_m * v, v)
    }
}
