//! `mill-host linearize`: the plant to design a law against, as JSON
//! (`host::linearize`; `docs/control.md`, "Designing against the plant").

use std::io::Write;
use std::path::PathBuf;

use super::common::{check_out, json_text, out, write_error, Common};
use super::CliError;
use crate::linearize::Linearization;
use crate::output::AtomicFile;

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
    let text = json_text(&Linearization::new(&sc, &model, &design));
    match &a.out {
        None => out(format_args!("{text}\n")),
        Some(path) => {
            let mut file = AtomicFile::create(path).map_err(|e| write_error(path, e))?;
            writeln!(file.out(), "{text}").map_err(|e| write_error(path, e))?;
            let path = file.commit().map_err(|e| write_error(path, e))?;
            ipc::errln!("linearize: wrote {}", path.display());
            Ok(())
        }
    }
}
