//! `mill-host bench --json`: every figure of issue 8 measured, finite and in
//! its unit, and the goals computed from them (whether the goals are met is
//! the machine's business: `docs/performance.md` records the runs).

use std::process::Command;

use tests::{binary, Prefix};

#[test]
fn bench_measures_every_transport_and_reports_the_goals() {
    let prefix = Prefix::unique();
    let out = Command::new(binary("mill-host")).args(["bench", "--json", "--ipc-prefix", &prefix.0]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let figure = |name: &str| {
        let f =
            doc["figures"].as_array().unwrap().iter().find(|f| f["name"] == name).unwrap_or_else(|| panic!("{name}"));
        let (lo, med, hi) = (f["min"].as_f64().unwrap(), f["median"].as_f64().unwrap(), f["max"].as_f64().unwrap());
        assert!(lo.is_finite() && lo > 0.0 && lo <= med && med <= hi, "{name}: {lo} {med} {hi}");
        med
    };
    for name in [
        "ipc_floor_round_trip_ns",
        "lockstep_cycle_ns",
        "event_lockstep_cycle_ns",
        "hybrid_lockstep_cycle_ns",
        "uds_cycle_ns",
        "uds_blocking_cycle_ns",
    ] {
        let ns = figure(name);
        assert!((100.0..10_000_000.0).contains(&ns), "{name} = {ns} ns");
    }
    for name in ["inproc_realtime_factor", "full_model_realtime_factor"] {
        assert!(figure(name) > 0.1, "{name}");
    }
    // The board image under QEMU where it can run; a note saying why not elsewhere.
    let has = |name: &str| doc["figures"].as_array().unwrap().iter().any(|f| f["name"] == name);
    let notes = doc["notes"].as_array().unwrap();
    if has("qemu_lockstep_cycle_ns") {
        for name in ["qemu_floor_round_trip_ns", "qemu_lockstep_cycle_ns"] {
            let ns = figure(name);
            assert!((1_000.0..10_000_000.0).contains(&ns), "{name} = {ns} ns");
        }
        assert_eq!(doc["goals"].as_array().unwrap().len(), 7);
        assert!(notes.iter().any(|n| n.as_str().unwrap().contains("emulated instructions per record")));
    } else {
        assert!(std::env::var_os("MILL_REQUIRE_QEMU").is_none(), "the QEMU figures are required here");
        assert_eq!(doc["goals"].as_array().unwrap().len(), 6);
        assert!(notes.iter().any(|n| n.as_str().unwrap().contains("skipped")), "{notes:?}");
    }
    assert!(doc["machine"].as_str().unwrap().contains("CPUs online"));
}

/// `mill-host bench --trace --json`: the same run untraced, with each
/// format's trace to a file and to /dev/null, and the two goals (issue 26).
#[test]
fn bench_trace_measures_each_format_beside_the_untraced_run() {
    let child = Command::new(binary("mill-host"))
        .args(["bench", "--trace", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let figures = doc["figures"].as_array().unwrap();
    let names: Vec<&str> = figures.iter().map(|f| f["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["run_untraced_ns", "run_csv_trace_ns", "run_mcap_trace_ns", "run_csv_null_ns", "run_mcap_null_ns"]
    );
    for f in figures {
        let (lo, med, hi) = (f["min"].as_f64().unwrap(), f["median"].as_f64().unwrap(), f["max"].as_f64().unwrap());
        assert!(lo > 0.0 && lo <= med && med <= hi && hi < 1e6, "{f}");
        assert_eq!(f["ticks"], 100_000);
    }
    let goals = doc["goals"].as_array().unwrap();
    assert_eq!(goals.len(), 2);
    for g in goals {
        // A traced run writes the same rows and more: it cannot be cheaper by much.
        let v = g["value"].as_f64().unwrap();
        assert!(v > 0.8 && v.is_finite() && g["met"].is_boolean(), "{g}");
    }
    for ext in ["csv", "mcap"] {
        let scratch = std::env::temp_dir().join(format!("mill-bench-{pid}.{ext}"));
        assert!(!scratch.exists(), "{} left behind", scratch.display());
    }
}
