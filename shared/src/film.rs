//! The lubricant film at the entry of the deformation zone (Eqs. 1–10).
//!
//! With the entry angle frozen (θ̇ = 0, as the paper imposes after Eq. 9) the
//! film obeys the linear ODE of Eq. 10,
//!
//! ```text
//! ż_c = θ·ū − φ·z_c,   ū = (u_e + v_R + ẋ_c)/2   (Eq. 4, typo fixed: ẋ_c, not x_c)
//! φ   = θ²·(1 − exp(−γ(σ − s))) / (6γμ0)        (after Eq. 31)
//! ```
//!
//! φ ≈ 2.65e5 1/s at the defaults: the film is stiff (time constant 3.8 µs),
//! so it is advanced exactly, never by an explicit step.

use crate::params::{Lubrication, Mill};

/// Constants of the film equation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Film {
    /// Entry angle θ = √((y_e − y_d)/R), held fixed (θ̇ = 0).
    pub theta_rad: f64,
    /// Film rate φ of Eq. 10.
    pub phi_1_s: f64,
}

impl Film {
    /// Eq. 8 at the entry pressure p = σ − s (Eq. 7) gives φ.
    pub fn new(mill: &Mill, lub: &Lubrication) -> Self {
        let theta = libm::sqrt(mill.draft_m() / mill.roll_radius_m);
        let g = lub.pressure_viscosity_1_pa;
        let phi = theta * theta * (-libm::expm1(-g * (mill.yield_stress_pa - mill.back_tension_pa)))
            / (6.0 * g * lub.viscosity_pa_s);
        Self { theta_rad: theta, phi_1_s: phi }
    }

    /// Right-hand side θ·ū of Eq. 10 without the decay term.
    #[inline]
    pub fn source(&self, entry_speed_m_s: f64, roll_speed_m_s: f64, xdot_m_s: f64) -> f64 {
        0.5 * self.theta_rad * (entry_speed_m_s + roll_speed_m_s + xdot_m_s)
    }

    /// Steady film z* = θ·ū/φ for a constant mean speed (ż_c = 0 in Eq. 10).
    #[inline]
    pub fn steady(&self, entry_speed_m_s: f64, roll_speed_m_s: f64, xdot_m_s: f64) -> f64 {
        self.source(entry_speed_m_s, roll_speed_m_s, xdot_m_s) / self.phi_1_s
    }

    /// Exact solution of Eq. 10 over `dt` with the source held constant:
    /// z ← z* + (z − z*)·exp(−φ·dt).
    #[inline]
    pub fn exact_step(&self, z_m: f64, source: f64, dt_s: f64) -> f64 {
        let zs = source / self.phi_1_s;
        zs + (z_m - zs) * libm::exp(-self.phi_1_s * dt_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn film_rate_and_steady_thickness_match_the_model_notes() {
        let f = Film::new(&Mill::default(), &Lubrication::default());
        // docs/paper-notes.md §2: θ ≈ 0.1185 rad, φ ≈ 2.65e5 1/s, z* ≈ 0.45 µm per m/s of ū.
        assert!((f.theta_rad - 0.1185).abs() < 5e-4);
        assert!((f.phi_1_s / 2.65e5 - 1.0).abs() < 2e-3);
        let per_speed = f.steady(1.0, 1.0, 0.0); // ū = 1 m/s
        assert!((per_speed / 0.447e-6 - 1.0).abs() < 1e-2);
    }

    #[test]
    fn exact_step_composes_and_is_stable_for_any_step() {
        let f = Film::new(&Mill::default(), &Lubrication::default());
        let src = f.source(1.5, 2.5, 0.0);
        let z0 = 3e-6;
        let one = f.exact_step(z0, src, 2e-5);
        let two = f.exact_step(f.exact_step(z0, src, 1e-5), src, 1e-5);
        assert!((one - two).abs() < 1e-20);
        // 1 ms is φh = 265: an explicit method would explode; the exact one lands on z*.
        let z = f.exact_step(z0, src, 1e-3);
        assert!((z - src / f.phi_1_s).abs() < 1e-18);
    }
}
