//! `mill-host law export`: a built-in law, as the scenario designs it, as a
//! law file (`controller.law = lti`): the same observer, filter or delay
//! line and gain, as one state space (`host::lti::LinearLaw`).

use std::path::PathBuf;

use shared::control::LawKind;
use shared::Words;

use super::common::{check_out, words, write_text, Common};
use super::CliError;
use crate::lti::LinearLaw;
use crate::scenario::InputError;

#[derive(clap::Subcommand, Debug)]
pub enum Args {
    /// Writes a built-in law (velocity or delayed-displacement, designed
    /// for the scenario as `run` would) as a law file.
    #[command(
        after_help = "Examples:\n  mill-host law export velocity --out velocity.toml\n  mill-host run --set controller.law_file=velocity.toml   # the same law, as data"
    )]
    Export(Export),
}

#[derive(clap::Args, Debug)]
pub struct Export {
    /// The built-in law.
    #[arg(value_parser = words::<LawKind>())]
    law: LawKind,
    /// The law file to write (standard output when absent).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    #[command(flatten)]
    common: Common,
}

pub fn main(a: Args) -> Result<(), CliError> {
    let Args::Export(a) = a;
    if !matches!(a.law, LawKind::Velocity | LawKind::DelayedDisplacement) {
        return Err(InputError(format!(
            "law export {}: must be a built-in law (velocity, delayed-displacement)",
            a.law.as_str()
        ))
        .into());
    }
    let mut sc = a.common.load()?;
    check_out(a.out.as_deref())?;
    sc.controller.law = a.law;
    let model = crate::sim::build_model(&sc.plant)?;
    let design = crate::design::design(&sc, &model)?;
    // The exact period (the board holds it as f32): what `dt` is checked against.
    let t = 1.0 / sc.plant.control_rate_hz;
    let law = LinearLaw::of(&design.board.law.law, f64::from(design.board.law.period_s))
        .ok_or_else(|| InputError(format!("law export {}: the law has no linear map", a.law.as_str())))?;
    if law.order() > shared::control::lti::STATES_MAX {
        return Err(InputError(format!(
            "law export {}: {} states (a delay line of {} samples), the board's law as data holds at most {}: shorten controller.delay_s",
            a.law.as_str(),
            law.order(),
            law.order() - 2,
            shared::control::lti::STATES_MAX
        ))
        .into());
    }
    let comment = format!(
        "The built-in {} law as data: mill-host law export {} ({}).\nDesigned for the scenario as `run` designs it; the gain is the built-in's ({}).\nRun it with --set controller.law_file=FILE; scale it with --set controller.lti.gain=…",
        a.law.as_str(),
        a.law.as_str(),
        crate::design::describe(&design.board.law),
        if a.law == LawKind::Velocity { "c_a, N·s/m" } else { "g, N/m" }
    );
    let text = law.to_toml(t, &comment);
    if let Some(path) = write_text(a.out.as_deref(), &text)? {
        ipc::errln!("law export: wrote {} ({} states)", path.display(), law.order());
    }
    Ok(())
}
