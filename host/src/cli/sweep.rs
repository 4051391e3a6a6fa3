//! `mill-host sweep`: the resonance curve by time-domain simulation, the
//! detuning stepped up and down (jumps and hysteresis), as CSV.

use std::path::Path;

use serde::Serialize;

use super::afc::{jump_points, Point};
use super::common::{print_json, terminal_table, with_progress, write_error, CurveArgs};
use super::CliError;
use crate::output::AtomicFile;
use crate::scenario::Scenario;
use crate::sim::{self, Direction};
use shared::{Axis, Words};

#[derive(clap::Args, Debug)]
#[command(mut_arg("out", |a| a.help(
    "CSV sigma_rad_s,direction,amplitude_m,valid (valid: the amplitude lies below the slab model's kinematic limit, \
     docs/model.md §3.5)"
)))]
pub struct Args {
    #[command(flatten)]
    curve: CurveArgs,
}

/// The largest amplitude change between neighbouring detunings of one direction.
#[derive(Serialize)]
struct Step {
    from_sigma_rad_s: f64,
    to_sigma_rad_s: f64,
    from_amplitude_m: f64,
    to_amplitude_m: f64,
}

#[derive(Serialize)]
pub struct Summary {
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
) -> Result<(String, Vec<sim::SweepPoint>, Summary), CliError> {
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
    let summary = Summary {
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

pub fn main(Args { curve: a }: Args) -> Result<(), CliError> {
    let (sc, sigmas) = a.load_sweep()?;
    let out = a.out;
    let total = 2 * sigmas.len() as u64 * (sc.periods(sc.settle_s) + sc.periods(sc.measure_s));
    let (csv, points, summary) = with_progress("sweep", total, || sweep(&sc, a.axis, &sigmas, &out))?;
    AtomicFile::write_all(&out, &csv).map_err(|e| write_error(&out, e))?;
    print_json(&summary)?;
    let show = |d| {
        sim::largest_step(&points, d).map_or("none".into(), |(s0, s1, a0, a1)| {
            format!("{a0:.3e} m → {a1:.3e} m between σ = {s0:.2} and {s1:.2} rad/s")
        })
    };
    terminal_table(&[
        ("largest step up".into(), show(Direction::Up)),
        ("largest step down".into(), show(Direction::Down)),
        ("points".into(), format!("{} in {}", points.len(), out.display())),
    ]);
    Ok(())
}
