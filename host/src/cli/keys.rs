//! `mill-host keys`: every scenario key with its range and help.

use crate::scenario::KEYS;

pub fn main() {
    for k in KEYS {
        println!("{:<38} {:<24} {}", k.name, k.kind.range(), k.help);
    }
}
