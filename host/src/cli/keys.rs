//! `mill-host keys`: every scenario key with its range and help.

use crate::scenario::{Kind, KEYS};

pub fn main() {
    for k in KEYS {
        let range = match k.kind {
            Kind::Real { min, max, open_min } => {
                format!("{}{min:e}, {max:e}]", if open_min { "(" } else { "[" })
            }
            Kind::Integer { min, max } => format!("[{min}, {max}]"),
            Kind::Choice(w) => w.join("|"),
            Kind::Range => "\"MIN:MAX:N\"".into(),
        };
        println!("{:<38} {:<24} {}", k.name, range, k.help);
    }
}
