//! Eq. 43 for one axis of a scenario, and the same curve in the time
//! domain: the detuning stepped up and down through the closed loop.

use std::sync::atomic::Ordering::Relaxed;

use shared::plant::Model;
use shared::resonance::PrimaryResonance;
use shared::{Axis, Words};

use super::run::Window;
use super::{build_model, ClosedLoop, RunError, PROGRESS};
use crate::design::design;
use crate::link::inproc;
use crate::scenario::{InputError, Scenario};
use crate::stop::INTERRUPTED;

/// The slab model's kinematic validity limit on one axis, as an amplitude:
/// a harmonic motion of amplitude a at the drive frequency ω + σ reaches the
/// roll velocity ω·a, and past
/// [`RollGap::kinematic_limit_m_s`](shared::force::RollGap::kinematic_limit_m_s)
/// (0.334 m/s vertically at the defaults, the strip pushed back out of the
/// entry, docs/model.md §3.5) the full model refuses the state. An amplitude
/// is valid strictly below `velocity_m_s / (ω + σ)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Validity {
    /// The roll velocity limit, m/s.
    pub velocity_m_s: f64,
    /// The mode's natural frequency ω, rad/s.
    pub omega_rad_s: f64,
}

impl Validity {
    /// The limit of `axis` of `model`, about the mode of `r`.
    pub fn new(model: &Model, r: &PrimaryResonance, axis: Axis) -> Self {
        Self { velocity_m_s: model.gap.kinematic_limit_m_s(axis), omega_rad_s: r.omega_rad_s }
    }

    /// The limit of `axis` of `model` about its linear mode: the same as
    /// [`Validity::new`] without Eq. 43, which an undriven axis has not.
    pub fn of_axis(model: &Model, axis: Axis) -> Self {
        let omega_rad_s = match axis {
            Axis::Vertical => model.modal.omega2_rad_s,
            Axis::Horizontal => model.modal.omega1_rad_s,
        };
        Self { velocity_m_s: model.gap.kinematic_limit_m_s(axis), omega_rad_s }
    }

    /// The largest valid amplitude at detuning `sigma_rad_s`, m.
    pub fn amplitude_m(&self, sigma_rad_s: f64) -> f64 {
        self.velocity_m_s / (self.omega_rad_s + sigma_rad_s)
    }

    /// Whether `amplitude_m` at `sigma_rad_s` lies below the limit.
    pub fn valid(&self, sigma_rad_s: f64, amplitude_m: f64) -> bool {
        amplitude_m < self.amplitude_m(sigma_rad_s)
    }

    /// The legend of the limit's line on a plot.
    pub fn label(&self) -> String {
        format!(
            "slab kinematics valid below ({:.3} mm at σ = 0: roll velocity {:.3} m/s)",
            1e3 * self.amplitude_m(0.0),
            self.velocity_m_s
        )
    }

    /// The legend of the limit on a velocity axis (phase portraits, Poincaré
    /// sections) of the velocity `symbol` (ẏ).
    pub fn velocity_label(&self, symbol: &str) -> String {
        format!("slab kinematics valid below |{symbol}| = {:.3} m/s (± dashed)", self.velocity_m_s)
    }

    /// The legend of the limit as ± an amplitude at detuning `sigma_rad_s`
    /// on a time plot, in `unit` (`scale` of them a metre).
    pub fn amplitude_label(&self, sigma_rad_s: f64, scale: f64, unit: &str) -> String {
        format!(
            "slab kinematics valid below ±{:.4} {unit} at {:.1} Hz (roll velocity {:.3} m/s)",
            scale * self.amplitude_m(sigma_rad_s),
            (self.omega_rad_s + sigma_rad_s) / std::f64::consts::TAU,
            self.velocity_m_s
        )
    }

    /// The limit over `lo..=hi` as plot points (σ, scale·amplitude).
    pub fn line(&self, lo: f64, hi: f64, scale: f64) -> Vec<(f64, f64)> {
        (0..=50).map(|i| lo + (hi - lo) * f64::from(i) / 50.0).map(|s| (s, scale * self.amplitude_m(s))).collect()
    }
}

/// Eq. 43 for one axis of the scenario.
pub fn resonance(sc: &Scenario, model: &Model, axis: Axis) -> Result<PrimaryResonance, InputError> {
    let c = &model.modal;
    let m = sc.plant.mill.mass_kg;
    let d = &sc.plant.disturbance;
    // The axis's own damping, frequency, cubic term and forcing (Eq. 31).
    let (alpha_1_s, omega_rad_s, cubic_1_m2_s2, p_n, key) = match axis {
        Axis::Vertical => (c.alpha2_1_s, c.omega2_rad_s, c.eta2, d.p2_n, "disturbance.p2_n"),
        Axis::Horizontal => (c.alpha1_1_s, c.omega1_rad_s, c.xi1, d.p1_n, "disturbance.p1_n"),
    };
    let r = PrimaryResonance { alpha_1_s, omega_rad_s, cubic_1_m2_s2, forcing_m_s2: p_n / m };
    if r.forcing_m_s2 == 0.0 {
        let name = axis.as_str();
        return Err(InputError(format!(
            "{key} = 0: the {name} response is identically zero; set e.g. --set {key}=5e5"
        )));
    }
    // Eq. 43 is a multiple-scales result for weak damping (α = O(ε) against
    // ω): a mode damped past ZETA_MAX has no resonance for it to describe
    // (the curve would be empty, its "jump" meaningless).
    let zeta = r.alpha_1_s / (2.0 * r.omega_rad_s);
    if !(zeta.abs() < ZETA_MAX) {
        let (k_key, k, tangent) = match axis {
            Axis::Vertical => ("mill.k2_n_m", sc.plant.mill.k2_n_m, model.coefficients.b[1]),
            Axis::Horizontal => ("mill.k1_n_m", sc.plant.mill.k1_n_m, model.coefficients.a[0]),
        };
        let omega_min = r.alpha_1_s.abs() / (2.0 * ZETA_MAX);
        let k_min = m * omega_min * omega_min - tangent;
        return Err(InputError(format!(
            "{k_key} = {k:.3e}: the {} mode (ω = {:.3e} rad/s, damping ratio {}) is no resonance Eq. 43 describes (it needs a damping ratio below {ZETA_MAX}); use {k_key} >= {k_min:.3e}",
            axis.as_str(),
            r.omega_rad_s,
            crate::text::short_number(zeta)
        )));
    }
    Ok(r)
}

/// Most detunings a time-domain sweep takes: each is seconds of simulated
/// time both ways (10,000 is hours; 100,000 would be days).
pub const SWEEP_POINTS_MAX: usize = 10_000;

/// Refuses a sweep of more than [`SWEEP_POINTS_MAX`] detunings.
pub fn check_points(n: usize) -> Result<(), InputError> {
    if n > SWEEP_POINTS_MAX {
        return Err(InputError(format!(
            "{n} sweep points: a time-domain sweep takes at most {SWEEP_POINTS_MAX} (each is a settled run both ways); use fewer, or `afc` for the analytic curve"
        )));
    }
    Ok(())
}

/// The largest damping ratio for which Eq. 43 is used.
pub const ZETA_MAX: f64 = 0.2;

/// Sweep direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Detuning rising.
    Up,
    /// Detuning falling.
    Down,
}

impl Direction {
    /// CSV word.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Up => "up",
            Self::Down => "down",
        }
    }
}

/// One measured point of a sweep.
#[derive(Clone, Copy, Debug)]
pub struct SweepPoint {
    /// Detuning.
    pub sigma_rad_s: f64,
    /// Direction of the sweep it belongs to.
    pub direction: Direction,
    /// Steady amplitude (half peak-to-peak over the measuring window).
    pub amplitude_m: f64,
}

/// Steps the detuning of `axis` through `sigmas` up,
/// and back down, each direction on its own thread starting from the
/// equilibrium at its first detuning; the state carries over between steps, so
/// each direction follows its branch until the branch ends.
pub fn sweep(sc: &Scenario, axis: Axis, sigmas: &[f64]) -> Result<Vec<SweepPoint>, RunError> {
    check_points(sigmas.len())?;
    let model = build_model(&sc.plant)?;
    let d = design(sc, &model)?;
    let _active = crate::stop::Active::start();
    let settle = sc.periods(sc.settle_s);
    let measure = sc.periods(sc.measure_s);
    let one = |dir: Direction| -> Result<Vec<SweepPoint>, RunError> {
        let order: Vec<f64> = match dir {
            Direction::Up => sigmas.to_vec(),
            Direction::Down => sigmas.iter().rev().copied().collect(),
        };
        let mut lp = ClosedLoop::new(sc, &model, d, inproc::link(&d, &sc.fault)?)?;
        let mut points = Vec::with_capacity(order.len());
        for sigma in order {
            if INTERRUPTED.load(Relaxed) {
                return Err(RunError::Interrupted { t_s: lp.plant().time_s(), partial: None });
            }
            lp.plant_mut().set_detuning(axis, sigma);
            let mut w = Window::new();
            for k in 0..(settle + measure) {
                PROGRESS.fetch_add(1, Relaxed);
                lp.step()?;
                if k >= settle {
                    let s = lp.plant().state();
                    w.add(if axis == Axis::Horizontal { s.x_m } else { s.y_m });
                }
            }
            points.push(SweepPoint { sigma_rad_s: sigma, direction: dir, amplitude_m: w.amplitude() });
        }
        Ok(points)
    };
    let (up, down) = std::thread::scope(|s| {
        let down = s.spawn(|| one(Direction::Down));
        let up = one(Direction::Up);
        (up, down.join().unwrap_or_else(|_| Err(RunError::Io("sweep thread panicked".into()))))
    });
    let mut all = up?;
    all.extend(down?);
    Ok(all)
}

/// The largest amplitude change between neighbouring points of one direction:
/// (σ before, σ after, amplitude before, amplitude after).
pub fn largest_step(points: &[SweepPoint], dir: Direction) -> Option<(f64, f64, f64, f64)> {
    let pts: Vec<&SweepPoint> = points.iter().filter(|p| p.direction == dir).collect();
    pts.windows(2)
        .map(|w| (w[0].sigma_rad_s, w[1].sigma_rad_s, w[0].amplitude_m, w[1].amplitude_m))
        .max_by(|a, b| (a.3 - a.2).abs().total_cmp(&(b.3 - b.2).abs()))
}
