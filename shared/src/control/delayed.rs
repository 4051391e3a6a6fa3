//! Delayed displacement feedback, u = g·y(t − τ) (Peng 2021, 1780 mill), on
//! the washed-out probe signal, through a delay line. By first-harmonic
//! balance it adds damping g·sin(ωτ)/ω and stiffness −g·cos(ωτ).

use heapless::Deque;
use serde::{Deserialize, Serialize};

use super::{ConfigError, Field};

/// Longest delay line, in samples (51.2 ms at 10 kHz).
pub const MAX_DELAY_SAMPLES: usize = 512;

/// The delayed-displacement law's parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DelayConfig {
    /// Delayed-displacement gain g.
    pub gain_n_m: f32,
    /// Delay τ in samples (≤ [`MAX_DELAY_SAMPLES`]).
    pub delay_samples: u16,
    /// Corner of the displacement washout (high-pass).
    pub washout_hz: f32,
}

impl Default for DelayConfig {
    fn default() -> Self {
        Self { gain_n_m: 0.0, delay_samples: 14, washout_hz: 5.0 }
    }
}

impl DelayConfig {
    pub(super) fn check(&self) -> Result<(), ConfigError> {
        if self.delay_samples as usize > MAX_DELAY_SAMPLES {
            return Err(ConfigError { field: Field::Delay, allowed: "the delay line holds at most 512 samples" });
        }
        if !self.gain_n_m.is_finite() {
            return Err(ConfigError { field: Field::DelayGain, allowed: "must be finite" });
        }
        if !(self.washout_hz >= 0.0 && self.washout_hz.is_finite()) {
            return Err(ConfigError { field: Field::Washout, allowed: "must be >= 0" });
        }
        Ok(())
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

/// The delayed law's state: the washout and the delay line.
#[derive(Clone, Debug, Default)]
pub(super) struct DelayState {
    washout: Washout,
    delay: Deque<f32, { MAX_DELAY_SAMPLES + 1 }>,
}

impl DelayState {
    /// The demand and the delayed displacement.
    pub(super) fn step(&mut self, c: &DelayConfig, y_m: f32, t: f32) -> (f32, f32) {
        let y = self.washout.step(y_m, c.washout_hz, t);
        // Full line: the oldest sample is y(t − τ). Filling up, the law sees
        // zero (it is also ramped in from zero).
        if self.delay.len() > c.delay_samples as usize {
            let _ = self.delay.pop_front();
        }
        let _ = self.delay.push_back(y);
        let delayed =
            if self.delay.len() > c.delay_samples as usize { self.delay.front().copied().unwrap_or(0.0) } else { 0.0 };
        (c.gain_n_m * delayed, delayed)
    }
}
