//! `--trace-format mcap` (issue 26): the recording read back by the Python
//! `mcap` reader equal to the CSV of the same run bit for bit, the digest
//! the same, the shipped Foxglove layout naming only what the file has, a
//! failed run's rows kept as `NAME.incomplete.mcap` as a CSV's are.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

use serde_json::Value;

use super::{mill, ok_json};

fn workspace(path: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

/// The same run as CSV and as MCAP in `dir`: the digests, which must agree.
fn both(dir: &Path, sets: &[&str]) -> String {
    let mut digests = Vec::new();
    for name in ["t.csv", "t.mcap"] {
        let mut args = vec!["simulate", "--out"];
        let out = dir.join(name);
        args.push(out.to_str().unwrap());
        if name.ends_with(".mcap") {
            args.extend(["--trace-format", "mcap"]);
        }
        for s in sets {
            args.extend(["--set", s]);
        }
        digests.push(ok_json(&args)["digest"].as_str().unwrap().to_string());
    }
    assert_eq!(digests[0], digests[1], "the digest hashes the values, not the file");
    digests.swap_remove(0)
}

/// Whether the Python `mcap` reader (examples/requirements-mcap.txt) is
/// here; when it is not, the test is skipped with a message, unless
/// `MILL_REQUIRE_PYTHON_MCAP` is set (CI): then it fails.
fn python_mcap_or_skip() -> bool {
    let ok = Command::new("python3").args(["-c", "import mcap.reader"]).output().is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("MILL_REQUIRE_PYTHON_MCAP").is_none(),
            "the Python mcap reader is required here (python3 -m pip install -r examples/requirements-mcap.txt)"
        );
        eprintln!("skipped: the Python mcap reader is not installed (python3 -m pip install -r examples/requirements-mcap.txt; CI does)");
    }
    ok
}

#[test]
fn an_mcap_trace_reads_back_in_python_equal_to_the_csv_of_the_same_run_bit_for_bit() {
    if !python_mcap_or_skip() {
        return;
    }
    // The built-in scenario, and the velocity law with a retune (the law_crc
    // column) and the probe dropping out (status bits 0 and 3 set).
    let runs: [&[&str]; 2] = [
        &["sim.duration_s=0.3"],
        &[
            "controller.law=velocity",
            "sim.duration_s=0.2",
            "controller.schedule=[{ at_s = 0.1, gain = 1.25e7 }]",
            "fault.sensor_dropout_at_s=0.15",
        ],
    ];
    for sets in runs {
        let dir = tempfile::tempdir().unwrap();
        let digest = both(dir.path(), sets);
        let out = Command::new("python3")
            .arg(workspace("tests/mcap_check.py"))
            .args([dir.path().join("t.csv"), dir.path().join("t.mcap")])
            .arg(&digest)
            .output()
            .unwrap();
        assert!(out.status.success(), "{sets:?}: {}", String::from_utf8_lossy(&out.stderr));
        let said: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(said["units"]["/plant"]["y_m"], "m");
        assert_eq!(said["units"]["/commands"]["u_y_n"], "N");
        assert_eq!(said["units"]["/measurements"]["ydd_meas_m_s2"], "m/s^2");
        let csv_rows = std::fs::read_to_string(dir.path().join("t.csv")).unwrap().lines().count() - 1;
        assert_eq!(said["rows"].as_u64(), Some(csv_rows as u64));
        let scheduled = sets.len() > 1;
        assert_eq!(said["units"]["/status"].get("law_crc").is_some(), scheduled);
    }
}

/// Every `/topic.field` path of the layout's panels.
fn layout_paths(v: &Value, out: &mut BTreeSet<String>) {
    match v {
        Value::Object(m) => {
            if let Some(Value::String(path)) = m.get("value") {
                out.insert(path.clone());
            }
            m.values().for_each(|v| layout_paths(v, out));
        }
        Value::Array(a) => a.iter().for_each(|v| layout_paths(v, out)),
        _ => {}
    }
}

#[test]
fn the_foxglove_layout_names_only_topics_and_fields_the_recording_has() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("t.mcap");
    ok_json(&["simulate", "--trace-format", "mcap", "--out", file.to_str().unwrap(), "--set", "sim.duration_s=0.01"]);
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    let mut has = BTreeSet::new();
    for c in summary.channels.values() {
        let schema = c.schema.as_ref().expect("a schema");
        for line in String::from_utf8_lossy(&schema.data).lines().filter(|l| !l.starts_with('#')) {
            has.insert(format!("{}.{}", c.topic, line.split_whitespace().nth(1).unwrap()));
        }
    }
    let layout: Value =
        serde_json::from_str(&std::fs::read_to_string(workspace("docs/foxglove-layout.json")).unwrap()).unwrap();
    let mut paths = BTreeSet::new();
    layout_paths(&layout["configById"], &mut paths);
    let missing: Vec<_> = paths.difference(&has).collect();
    assert!(missing.is_empty(), "the layout names {missing:?}, the file has {has:?}");
    // What the issue asks the layout to show: y, ẏ, the command, the force, the status bits.
    for p in ["/plant.y_m", "/plant.ydot_m_s", "/commands.u_cmd_n", "/commands.u_y_n", "/status.held", "/status.fault"]
    {
        assert!(paths.contains(p), "{p}");
    }
    // Each panel the layout's tree places is configured, and each configured one placed.
    let mut placed = BTreeSet::new();
    fn leaves(v: &Value, out: &mut BTreeSet<String>) {
        match v {
            Value::String(s) => {
                out.insert(s.clone());
            }
            Value::Object(m) => ["first", "second"].iter().filter_map(|k| m.get(*k)).for_each(|v| leaves(v, out)),
            _ => {}
        }
    }
    leaves(&layout["layout"], &mut placed);
    let configured: BTreeSet<String> = layout["configById"].as_object().unwrap().keys().cloned().collect();
    assert_eq!(placed, configured);
}

#[test]
fn a_failed_mcap_run_keeps_its_rows_as_incomplete_equal_to_the_csv_s_and_devices_take_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut kept = Vec::new();
    for (name, format) in [("t.csv", "csv"), ("t.mcap", "mcap")] {
        let out = dir.path().join(name);
        let o = mill(&[
            "simulate",
            "--trace-format",
            format,
            "--set",
            "sim.model=full",
            "--set",
            "sim.duration_s=1",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(1));
        let err = String::from_utf8_lossy(&o.stderr);
        let partial = host::output::incomplete_path(&out);
        assert!(err.contains(&format!("the trace so far is in {}", partial.display())), "{err}");
        assert!(!out.exists(), "no file that looks complete");
        kept.push(partial);
    }
    // The MCAP is a finished file (a viewer opens it) holding the CSV's rows, bit for bit.
    let csv = std::fs::read_to_string(&kept[0]).unwrap();
    assert!(csv.lines().count() > 100 && !csv.contains("NaN") && !csv.contains("inf"));
    assert_eq!(host::sim::recording::csv_text(&kept[1]).unwrap(), csv);
    let out = mill(&["simulate", "--trace-format", "mcap", "--out", "/dev/null", "--set", "sim.duration_s=0.01"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::os::unix::fs::FileTypeExt::is_char_device(&std::fs::metadata("/dev/null").unwrap().file_type()));
}

#[test]
fn a_report_and_the_main_job_read_their_mcap_traces_back() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("r");
    let args =
        ["simulate", "--trace-format", "mcap", "--report", report.to_str().unwrap(), "--set", "sim.duration_s=0.05"];
    ok_json(&args);
    assert!(report.join("trace.mcap").is_file() && report.join("index.html").is_file());
    let run = dir.path().join("run");
    let o = mill(&[
        "run",
        "--inproc",
        "--trace-format",
        "mcap",
        "--out-dir",
        run.to_str().unwrap(),
        "--set",
        "sim.duration_s=0.05",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("trace-off.mcap, trace-on.mcap"));
    for f in ["trace-off.mcap", "trace-on.mcap", "index.html", "summary.json"] {
        assert!(run.join(f).is_file(), "{f}");
    }
    assert!(!run.join("trace-on.csv").exists());
}
