//! `mill-host afc`: the amplitude–frequency curve of Eq. 43, every real root
//! with its stability, as CSV.

use std::path::Path;

use serde::Serialize;

use shared::resonance::PrimaryResonance;

use super::common::{print_json, terminal_table, write_error, CurveArgs};
use super::CliError;
use crate::output::AtomicFile;
use crate::scenario::Scenario;
use crate::sim;
use shared::{Axis, Words};

#[derive(clap::Args, Debug)]
#[command(
    mut_arg("sigma", |a| a.help("Detuning range MIN:MAX:N in rad/s (write --sigma=-20:60:401 for a negative MIN)")),
    mut_arg("out", |a| a.help(
        "CSV sigma_rad_s,amplitude_m,stable,valid, one row per real root (valid: the amplitude lies below the slab \
         model's kinematic limit, roll velocity / (ω + σ), docs/model.md §3.5)"
    )),
)]
pub struct Args {
    #[command(flatten)]
    curve: CurveArgs,
}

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

#[derive(Serialize)]
pub struct Summary {
    axis: &'static str,
    out: String,
    rows: usize,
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

/// The curve of a scenario over `sigmas` (CSV) and its summary; `out` is
/// where the CSV is said to go.
pub fn curve(sc: &Scenario, axis: Axis, sigmas: &[f64], out: &Path) -> Result<(String, Summary), CliError> {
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
    let summary = Summary {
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

pub fn main(Args { curve: a }: Args) -> Result<(), CliError> {
    let (sc, sigmas) = a.load()?;
    let out = a.out;
    let (csv, summary) = curve(&sc, a.axis, &sigmas, &out)?;
    AtomicFile::write_all(&out, &csv).map_err(|e| write_error(&out, e))?;
    print_json(&summary)?;
    let rows = summary.rows;
    let model = sim::build_model(&sc.plant)?;
    let r = sim::resonance(&sc, &model, a.axis)?;
    let jumps = r.jump_points().map(|[a, b]| (a.sigma_rad_s, b.sigma_rad_s));
    terminal_table(&[
        (
            "peak".into(),
            r.peak().map_or("none".into(), |p| format!("{:.4e} m at σ = {:.2} rad/s", p.amplitude_m, p.sigma_rad_s)),
        ),
        (
            "three roots".into(),
            jumps.map_or("nowhere (no jump)".into(), |(a, b)| format!("σ from {a:.2} to {b:.2} rad/s")),
        ),
        ("rows".into(), format!("{rows} in {}", out.display())),
    ]);
    Ok(())
}
