//! `mill-host linearize`: the plant to design a law against, as JSON
//! (`host::linearize`; `docs/control.md`, "Designing against the plant").

use std::path::PathBuf;

use super::common::{check_out, json_text, write_text, Common};
use super::CliError;
use crate::linearize::Linearization;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The JSON file to write (standard output when absent).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    #[command(flatten)]
    common: Common,
}

pub fn main(a: Args) -> Result<(), CliError> {
    let sc = a.common.load()?;
    check_out(a.out.as_deref())?;
    let model = crate::sim::build_model(&sc.plant)?;
    let design = crate::design::design(&sc, &model)?;
    let text = json_text(&Linearization::new(&sc, &model, &design)) + "\n";
    if let Some(path) = write_text(a.out.as_deref(), &text)? {
        ipc::errln!("linearize: wrote {}", path.display());
    }
    Ok(())
}
