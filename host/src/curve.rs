//! A scenario's resonance curve two ways, each as CSV text and a summary:
//! Eq. 43's roots over a detuning range ([`afc`]) and the time-domain sweep
//! up and down ([`sweep`]). `mill-host afc` and `sweep` print them; a
//! campaign's cases make the same calls.

use std::path::Path;

use serde::Serialize;

use shared::resonance::PrimaryResonance;
use shared::{Axis, Words};

use crate::scenario::Scenario;
use crate::sim::{self, Direction, RunError};

/// A point of the curve.
#[derive(Serialize)]
pub struct Point {
    sigma_rad_s: f64,
    amplitude_m: f64,
}

/// The two ends of the three-root band; `None` when the curve does not fold.
pub fn jump_points(r: &PrimaryResonance) -> Option<Vec<Point>> {
    r.jump_points()
        .map(|j| j.iter().map(|p| Point { sigma_rad_s: p.sigma_rad_s, amplitude_m: p.amplitude_m }).collect())
}

/// What `afc` reports of a curve.
#[derive(Serialize)]
pub struct AfcSummary {
    axis: &'static str,
    out: String,
    /// Rows of the CSV.
    pub rows: usize,
    omega_rad_s: f64,
    alpha_1_s: f64,
    cubic_1_m2_s2: f64,
    forcing_m_s2: f64,
    peak: Option<Point>,
    jump_points: Option<Vec<Point>>,
    /// The slab model's kinematic limit on the roll velocity, m/s.
    kinematic_limit_m_s: f64,
    /// The largest valid amplitude at σ = 0, m.
    valid_below_m: f64,
}

/// Eq. 43's curve of a scenario over `sigmas` (CSV) and its summary; `out` is
/// where the CSV is said to go.
pub fn afc(sc: &Scenario, axis: Axis, sigmas: &[f64], out: &Path) -> Result<(String, AfcSummary), RunError> {
    let model = sim::build_model(&sc.plant)?;
    let r = sim::resonance(sc, &model, axis)?;
    let v = sim::Validity::new(&model, &r, axis);
    let mut csv = String::from("sigma_rad_s,amplitude_m,stable,valid\n");
    let mut rows = 0;
    for s in sigmas {
        for b in r.roots(*s) {
            csv.push_str(&format!("{s:?},{:?},{},{}\n", b.amplitude_m, b.stable, v.valid(*s, b.amplitude_m)));
            rows += 1;
        }
    }
    let summary = AfcSummary {
        axis: axis.as_str(),
        out: out.display().to_string(),
        rows,
        omega_rad_s: r.omega_rad_s,
        alpha_1_s: r.alpha_1_s,
        cubic_1_m2_s2: r.cubic_1_m2_s2,
        forcing_m_s2: r.forcing_m_s2,
        peak: r.peak().map(|p| Point { sigma_rad_s: p.sigma_rad_s, amplitude_m: p.amplitude_m }),
        jump_points: jump_points(&r),
        kinematic_limit_m_s: v.velocity_m_s,
        valid_below_m: v.amplitude_m(0.0),
    };
    Ok((csv, summary))
}

/// The largest amplitude change between neighbouring detunings of one direction.
#[derive(Serialize)]
struct Step {
    from_sigma_rad_s: f64,
    to_sigma_rad_s: f64,
    from_amplitude_m: f64,
    to_amplitude_m: f64,
}

/// What `sweep` reports of a sweep.
#[derive(Serialize)]
pub struct SweepSummary {
    axis: &'static str,
    out: String,
    points: usize,
    largest_step_up: Option<Step>,
    largest_step_down: Option<Step>,
    analytic_jump_points: Option<Vec<Point>>,
    settle_s: f64,
    measure_s: f64,
    /// The slab model's kinematic limit on the roll velocity, m/s.
    kinematic_limit_m_s: f64,
    /// Sweep points at or beyond it.
    invalid_points: usize,
}

/// The sweep of a scenario over `sigmas` (CSV), its points and its summary;
/// `out` is where the CSV is said to go.
pub fn sweep(
    sc: &Scenario,
    axis: Axis,
    sigmas: &[f64],
    out: &Path,
) -> Result<(String, Vec<sim::SweepPoint>, SweepSummary), RunError> {
    let model = sim::build_model(&sc.plant)?;
    let r = sim::resonance(sc, &model, axis)?;
    let points = sim::sweep(sc, axis, sigmas)?;
    let v = sim::Validity::new(&model, &r, axis);
    let mut csv = String::from("sigma_rad_s,direction,amplitude_m,valid\n");
    for p in &points {
        let valid = v.valid(p.sigma_rad_s, p.amplitude_m);
        csv.push_str(&format!("{:?},{},{:?},{valid}\n", p.sigma_rad_s, p.direction.as_str(), p.amplitude_m));
    }
    let step = |d| {
        sim::largest_step(&points, d).map(|(s0, s1, a0, a1)| Step {
            from_sigma_rad_s: s0,
            to_sigma_rad_s: s1,
            from_amplitude_m: a0,
            to_amplitude_m: a1,
        })
    };
    let summary = SweepSummary {
        axis: axis.as_str(),
        out: out.display().to_string(),
        points: points.len(),
        largest_step_up: step(Direction::Up),
        largest_step_down: step(Direction::Down),
        analytic_jump_points: jump_points(&r),
        settle_s: sc.settle_s,
        measure_s: sc.measure_s,
        kinematic_limit_m_s: v.velocity_m_s,
        invalid_points: points.iter().filter(|p| !v.valid(p.sigma_rad_s, p.amplitude_m)).count(),
    };
    Ok((csv, points, summary))
}
