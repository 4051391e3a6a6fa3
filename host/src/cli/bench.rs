//! `mill-host bench`: the closed loop's cost over each transport ([`crate::bench`]).

use super::common::{print_json, Common, IpcPrefix};
use super::CliError;

#[derive(clap::Args, Debug)]
#[command(mut_arg("ipc_prefix", |a| a.help("iceoryx2 prefix of the runs' resources")))]
pub struct Args {
    /// Machine-readable output.
    #[arg(long)]
    json: bool,
    /// Only what a run's trace costs: the same in-process run untraced, with the CSV trace and with the MCAP trace.
    #[arg(long)]
    trace: bool,
    #[command(flatten)]
    prefix: IpcPrefix,
    #[command(flatten)]
    common: Common,
}

pub fn main(a: Args) -> Result<(), CliError> {
    let sc = a.common.load()?;
    let b = if a.trace { crate::bench::trace(&sc)? } else { crate::bench::run(&sc, &a.prefix.ipc_prefix)? };
    if a.json {
        print_json(&b)?;
    } else {
        super::common::out(format_args!("{}", b.table()))?;
    }
    Ok(())
}
