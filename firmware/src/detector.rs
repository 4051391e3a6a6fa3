//! Chatter onset detection on the board: the band energy of the vertical
//! mode, with hysteresis and a minimum hold (`docs/control.md`, "Chatter
//! detection").
//!
//! Per tick, f32, fixed memory (four state words), no square root or
//! logarithm: the probe displacement y passes a second-order band-pass
//! around ω2 (RBJ, unit gain at its centre; transposed direct form II), its
//! square a one-pole average e ≈ mean(y_band²), and e is compared with the
//! squared thresholds: on above `on_m2`, off below `off_m2` (< `on_m2`) once
//! it has been on for at least `hold_ticks`. All coefficients are designed
//! on the host (`host::design::design_detector`).

use serde::{Deserialize, Serialize};

/// The detector's coefficients, designed on the host.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DetectorConfig {
    /// Whether the detector runs at all (off: it never fires, costs a branch).
    pub enabled: bool,
    /// Band-pass numerator: b0 (b1 = 0, b2 = −b0).
    pub b0: f32,
    /// Band-pass denominator a1 (normalised, a0 = 1).
    pub a1: f32,
    /// Band-pass denominator a2.
    pub a2: f32,
    /// One-pole weight of the energy average, 1 − exp(−T/τ).
    pub energy_weight: f32,
    /// On threshold of the band energy (mean square, m²).
    pub on_m2: f32,
    /// Off threshold of the band energy (m², below `on_m2`).
    pub off_m2: f32,
    /// Least ticks on before the detector may turn off.
    pub hold_ticks: u32,
}

/// The detector's state.
#[derive(Clone, Copy, Debug, Default)]
pub struct Detector {
    config: DetectorConfig,
    s1: f32,
    s2: f32,
    energy: f32,
    on_ticks: u32,
    on: bool,
    fired: bool,
}

impl Detector {
    /// A detector at rest.
    pub fn new(config: DetectorConfig) -> Self {
        Self { config, ..Self::default() }
    }

    /// One tick with the probe's displacement; whether chatter is detected.
    #[inline]
    pub fn step(&mut self, y_m: f32) -> bool {
        let c = &self.config;
        if !c.enabled {
            return false;
        }
        let band = c.b0 * y_m + self.s1;
        self.s1 = -c.a1 * band + self.s2;
        self.s2 = -c.b0 * y_m - c.a2 * band;
        self.energy += c.energy_weight * (band * band - self.energy);
        if self.on {
            self.on_ticks = self.on_ticks.saturating_add(1);
            if self.energy < c.off_m2 && self.on_ticks >= c.hold_ticks {
                self.on = false;
            }
        } else if self.energy > c.on_m2 {
            self.on = true;
            self.fired = true;
            self.on_ticks = 0;
        }
        self.on
    }

    /// Whether chatter is detected now.
    pub fn on(&self) -> bool {
        self.on
    }

    /// Whether the detector has fired since it was built.
    pub fn fired(&self) -> bool {
        self.fired
    }
}
