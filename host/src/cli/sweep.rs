//! `mill-host sweep`: the resonance curve by time-domain simulation, the
//! detuning stepped up and down (jumps and hysteresis), as CSV.

use super::common::{print_json, terminal_table, with_progress, write_error, CurveArgs};
use super::CliError;
use crate::output::AtomicFile;
use crate::sim::{self, Direction};

#[derive(clap::Args, Debug)]
#[command(mut_arg("out", |a| a.help(
    "CSV sigma_rad_s,direction,amplitude_m,valid (valid: the amplitude lies below the slab model's kinematic limit, \
     docs/model.md §3.5)"
)))]
pub struct Args {
    #[command(flatten)]
    curve: CurveArgs,
}

pub fn main(Args { curve: a }: Args) -> Result<(), CliError> {
    let (sc, sigmas) = a.load_sweep()?;
    let out = a.out;
    let total = 2 * sigmas.len() as u64 * (sc.periods(sc.settle_s) + sc.periods(sc.measure_s));
    let (csv, points, summary) = with_progress("sweep", total, || crate::curve::sweep(&sc, a.axis, &sigmas, &out))?;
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
