//! The scenario files of `scenarios/` load and run; `default.toml` is the
//! built-in scenario written out.

use std::path::PathBuf;

use host::scenario::Scenario;
use host::sim::simulate_inproc;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

#[test]
fn default_file_is_the_built_in_scenario() {
    let file = Scenario::load(Some(&dir().join("default.toml")), &[]).unwrap();
    assert_eq!(file, Scenario::default());
}

#[test]
fn every_scenario_file_runs() {
    let mut n = 0;
    for entry in std::fs::read_dir(dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let mut sc = Scenario::load(Some(&path), &[]).unwrap();
            // Short, but long enough for the controller to act.
            sc.duration_s = sc.duration_s.min(0.3f64.max(sc.controller.enable_at_s + 0.1));
            simulate_inproc(&sc, None).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            n += 1;
        }
    }
    assert!(n >= 3);
}
