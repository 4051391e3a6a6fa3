//! Every input kept for a fuzz target (its seeds, and the regressions: inputs
//! a fuzzer once found, fixed since) through the target's checks.

use std::path::Path;

#[test]
fn kept_fuzz_inputs_pass_their_checks() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let mut replayed = 0;
    for (name, check) in tests::fuzz::TARGETS {
        for kind in ["seeds", "regressions"] {
            let Ok(dir) = std::fs::read_dir(root.join(kind).join(name)) else { continue };
            for entry in dir.flatten() {
                let data = std::fs::read(entry.path()).unwrap();
                check(&data);
                replayed += 1;
            }
        }
    }
    assert!(replayed >= 7, "the seeds are there ({replayed} inputs)");
}
