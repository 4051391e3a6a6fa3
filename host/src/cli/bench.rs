//! `mill-host bench`: the closed loop's cost over each transport ([`crate::bench`]).

use super::common::{print_json, Common};
use crate::sim::RunError;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Machine-readable output.
    #[arg(long)]
    json: bool,
    /// iceoryx2 prefix of the runs' resources.
    #[arg(long, value_name = "PREFIX", default_value = ipc::iceoryx::DEFAULT_PREFIX)]
    ipc_prefix: String,
    #[command(flatten)]
    common: Common,
}

pub fn main(a: Args) -> Result<(), RunError> {
    let sc = a.common.load()?;
    let b = crate::bench::run(&sc, &a.ipc_prefix)?;
    if a.json {
        print_json(&b)?;
    } else {
        super::common::out(format_args!("{}", b.table()))?;
    }
    Ok(())
}
