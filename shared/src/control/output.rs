//! The output stage between every law and the DAC: DC rejection with
//! conditional integration (anti-windup), the bumpless enable/disable ramp,
//! the force limit, the rate limit and the safe state (force ramped to zero)
//! on a fault.

use serde::{Deserialize, Serialize};

/// What the output stage does with a law's demand (shared by every law).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OutputConfig {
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

impl Default for OutputConfig {
    fn default() -> Self {
        Self { dc_reject_hz: 2.0, force_limit_n: 1.5e6, rate_limit_n_s: 1e10, ramp_s: 0.05, fault_ramp_s: 0.01 }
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
    /// One tick of period `t`: `enabled` and not `fault` ramps the law in;
    /// otherwise the force ramps to zero (over `fault_ramp_s` on a fault).
    /// Returns the command and whether a limit clipped it.
    pub fn step(&mut self, demand: f32, enabled: bool, fault: bool, t: f32, c: &OutputConfig) -> (f32, bool) {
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
