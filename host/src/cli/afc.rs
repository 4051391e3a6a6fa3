//! `mill-host afc`: the amplitude–frequency curve of Eq. 43, every real root
//! with its stability, as CSV.

use super::common::{print_json, terminal_table, write_error, CurveArgs};
use super::CliError;
use crate::output::AtomicFile;
use crate::sim;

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

pub fn main(Args { curve: a }: Args) -> Result<(), CliError> {
    let (sc, sigmas) = a.load()?;
    let out = a.out;
    let (csv, summary) = crate::curve::afc(&sc, a.axis, &sigmas, &out)?;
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
