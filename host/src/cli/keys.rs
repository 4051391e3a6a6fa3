//! `mill-host keys`: every scenario key with its range and help.

use super::common::outln;
use crate::scenario::KEYS;
use crate::sim::RunError;

pub fn main() -> Result<(), RunError> {
    for k in KEYS {
        outln!("{:<38} {:<24} {}", k.name, k.kind.range(), k.help)?;
    }
    Ok(())
}
