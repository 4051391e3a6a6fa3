//! `mill-host keys`: every scenario key with its range and help.

use super::common::outln;
use super::CliError;
use crate::scenario::KEYS;

pub fn main() -> Result<(), CliError> {
    for k in KEYS {
        outln!("{:<38} {:<24} {}", k.name, k.kind.range(), k.help)?;
    }
    Ok(())
}
