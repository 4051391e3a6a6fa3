//! Determinism and regression: `mill-host regress` against the committed
//! golden files, its failure report, and independence from the worker count.

use std::path::{Path, PathBuf};
use std::process::Command;

use host::scenario::Scenario;
use tests::binary;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn regress(args: &[&str]) -> (i32, String) {
    let out = Command::new(binary("mill-host")).current_dir(root()).arg("regress").args(args).output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.code().unwrap_or(-1), text)
}

/// The digest column of the report, per scenario.
fn digests(report: &str) -> Vec<String> {
    report.lines().filter(|l| l.contains("sha256:")).map(|l| l.to_string()).collect()
}

#[test]
fn every_scenario_matches_its_golden_file_with_one_or_two_workers() {
    let (code1, one) = regress(&["--threads", "1"]);
    let (code2, two) = regress(&["--threads", "2"]);
    assert_eq!(code1, 0, "{one}");
    assert_eq!(code2, 0, "{two}");
    let strip =
        |r: &str| digests(r).iter().map(|l| l.split_whitespace().last().unwrap().to_string()).collect::<Vec<_>>();
    assert_eq!(strip(&one), strip(&two));
    assert!(strip(&one).len() >= 5);
}

#[test]
fn a_scenario_run_twice_gives_the_same_fingerprint() {
    let sc = Scenario::load(Some(&root().join("scenarios/sensor-noise.toml")), &[]).unwrap();
    let a = host::regress::fingerprint(&sc).unwrap();
    let b = host::regress::fingerprint(&sc).unwrap();
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
}

#[test]
fn an_altered_golden_file_fails_naming_the_scenario_signal_and_time() {
    let dir = tempfile::tempdir().unwrap();
    for e in std::fs::read_dir(root().join("golden")).unwrap().flatten() {
        std::fs::copy(e.path(), dir.path().join(e.file_name())).unwrap();
    }
    // Alter the digest and the y_m hash of the block at 0.5 s of one scenario.
    let path = dir.path().join("velocity-feedback.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    v["digest"] = "sha256:0000".into();
    let y = v["columns"].as_array().unwrap().iter().position(|c| c == "y_m").unwrap();
    v["blocks"][50][y] = "0123456789abcdef".into();
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    let (code, report) = regress(&["--golden", dir.path().to_str().unwrap()]);
    eprintln!("{report}");
    assert_eq!(code, 1);
    let line = report.lines().find(|l| l.starts_with("velocity-feedback")).unwrap();
    assert!(line.contains("FAIL") && line.contains("y_m first differs in t = [0.5000, 0.5100) s"), "{line}");
    assert!(report.lines().filter(|l| l.contains(" pass ")).count() >= 5, "the others still pass");
}
