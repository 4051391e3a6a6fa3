//! Output files: [`AtomicFile`] and the rules for the path an output goes
//! to (`atomic.rs`), the trace writer with its digest and fingerprint
//! (`trace.rs`), CSV or MCAP (`mcap.rs`).

mod atomic;
mod mcap;
mod trace;

pub use self::mcap::{encode as encode_cdr, read_rows, ChannelSpec, Field, FieldKind, McapLayout};
pub use atomic::{
    check_output, flock_holder, protect_input, protect_state, remove_dead_temporaries, remove_leftovers,
    remove_temporaries, AtomicFile, Refused, Temporary,
};
pub use trace::{incomplete_path, push_f64, Fingerprint, TraceDigest, TraceFormat, TraceWriter, BLOCK_ROWS};

#[cfg(test)]
/// The names in a folder.
pub(crate) fn names(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}
