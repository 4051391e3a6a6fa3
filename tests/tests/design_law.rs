//! Bring your own law, end to end as a user does it (`docs/control.md`):
//! `mill-host linearize`, a law designed by `examples/design_law.py`
//! (python-control), `mill-host run` with it; and its board's command
//! sequence against a float64 reference (scipy.signal) and a float32 one
//! (`tests/lti_reference.py`), in process and under QEMU.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use tests::binary;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn mill_host(dir: &Path, args: &[&str]) -> Output {
    let out = Command::new(binary("mill-host")).current_dir(dir).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "mill-host {}: {}{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn python(dir: &Path, script: &Path, args: &[&str]) -> serde_json::Value {
    let out = Command::new("python3").current_dir(dir).arg(script).args(args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}: {text}{}", script.display(), String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(text.lines().last().unwrap()).unwrap()
}

/// python-control, numpy and scipy (examples/requirements-design.txt): when
/// absent the test is skipped with a message, unless
/// `MILL_REQUIRE_PYTHON_CONTROL` is set (CI).
fn python_control_or_skip() -> bool {
    let ok =
        Command::new("python3").args(["-c", "import control, numpy, scipy"]).output().is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("MILL_REQUIRE_PYTHON_CONTROL").is_none(),
            "python-control is required here (python3 -m pip install -r examples/requirements-design.txt)"
        );
        eprintln!("skipped: python-control is not installed (python3 -m pip install -r examples/requirements-design.txt; CI does)");
    }
    ok
}

/// The board's commands of `law` on `link` against both references: the
/// float32 one to the bit, the float64 one within `codes` DAC steps.
fn against_references(dir: &Path, law: &str, link: &str, codes: i64) -> serde_json::Value {
    let trace = format!("trace-{link}.csv");
    let out = mill_host(
        dir,
        &[
            "simulate",
            "--link",
            link,
            "--set",
            &format!("controller.law_file={law}"),
            "--set",
            "sim.duration_s=0.5",
            "--out",
            &trace,
        ],
    );
    std::fs::write(dir.join("summary.json"), &out.stdout).unwrap();
    let r = python(
        dir,
        &root().join("tests/lti_reference.py"),
        &["--law", law, "--trace", &trace, "--summary", "summary.json"],
    );
    eprintln!("{law} over {link}: {r}");
    assert_eq!(r["ticks"], 5000);
    assert_eq!(r["float32"]["ticks_differing"], 0, "{law} over {link}: the board is not f32 op for op: {r}");
    assert!(r["float64"]["max_code_difference"].as_i64().unwrap() <= codes, "{law} over {link}: {r}");
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn a_law_designed_in_python_against_linearize_suppresses_the_resonance() {
    if !python_control_or_skip() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    mill_host(d, &["linearize", "--out", "plant.json"]);
    let plant: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("plant.json")).unwrap()).unwrap();
    assert_eq!(plant["format"], "mill-host linearize 1");
    assert_eq!(plant["discrete"]["dt"], 1e-4);
    // python-control reads it in three lines (the README's).
    let three = "import json, control\np = json.load(open('plant.json'))['discrete']\nG = control.ss(p['A'], p['B'], p['C'], p['D'], p['dt'])\nprint(G.nstates, G.ninputs, G.noutputs)";
    let out = Command::new("python3").current_dir(d).args(["-c", three]).output().unwrap();
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "9 1 4", "{}", String::from_utf8_lossy(&out.stderr));

    let design = python(d, &root().join("examples/design_law.py"), &["plant.json", "--out", "law.toml"]);
    assert!(design["closed_loop_spectral_radius"].as_f64().unwrap() < 1.0, "{design}");

    mill_host(d, &["run", "--link", "inproc", "--set", "controller.law_file=law.toml", "--out-dir", "run"]);
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("run/summary.json")).unwrap()).unwrap();
    let db = summary["suppression_db"].as_f64().unwrap();
    eprintln!("the LQG of design_law.py: {db:.1} dB");
    assert!(db < -15.0, "the designed law suppresses the resonance by {db:.1} dB only");
    let margins = &summary["on"]["controller"]["margins"];
    assert!(margins["gain_margin_db"].as_f64().unwrap() > 6.0, "{margins}");
    assert_eq!(margins["closed_loop_stable"], true);

    // Its critical speed (the paper's closure, where the plant has one).
    let out = mill_host(
        d,
        &[
            "study",
            "stability",
            "--over",
            "mill.roll_speed_m_s=0.3:6:20",
            "--out",
            "st",
            "--set",
            "force.neutral_point=paper",
            "--set",
            "controller.law_file=law.toml",
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("with the law: lti (state space of order 9"), "{text}");
    assert!(text.contains("with the law: critical speed"), "{text}");

    // Its commands, in process and on the board image, against the references:
    // a float64 LQG of 9 states differs from f32 by a few DAC steps (4.5e-4
    // of the peak, measured); the f32 one not at all.
    let inproc = against_references(d, "law.toml", "inproc", 8);
    if tests::qemu_or_skip() {
        let qemu = against_references(d, "law.toml", "qemu", 8);
        assert_eq!(inproc["digest"], qemu["digest"], "one law, one digest on both rungs");
    }
}

/// A built-in law exported as data runs as the built-in does: the same
/// margins, its trace within f32 rounding (the exported law's commands one
/// DAC step from the float64 reference at most), and the built-in's own
/// trace within a few DAC steps.
#[test]
fn an_exported_built_in_runs_as_the_built_in() {
    if !python_control_or_skip() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    mill_host(d, &["law", "export", "velocity", "--out", "velocity.toml"]);
    let exported = against_references(d, "velocity.toml", "inproc", 1);
    let out = mill_host(
        d,
        &["simulate", "--set", "controller.law=velocity", "--set", "sim.duration_s=0.5", "--out", "builtin.csv"],
    );
    let builtin: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (a, b) = (&exported["controller"]["margins"], &builtin["controller"]["margins"]);
    let db = (a["gain_margin_db"].as_f64().unwrap() - b["gain_margin_db"].as_f64().unwrap()).abs();
    assert!(db < 1e-6, "gain margins {a} vs {b}");
    let commands = |name: &str| -> Vec<f64> {
        let text = std::fs::read_to_string(d.join(name)).unwrap();
        let mut lines = text.lines();
        let col = lines.next().unwrap().split(',').position(|c| c == "u_cmd_n").unwrap();
        lines.map(|l| l.split(',').nth(col).unwrap().parse().unwrap()).collect()
    };
    let (x, y) = (commands("trace-inproc.csv"), commands("builtin.csv"));
    let lsb = 1.5e6 / 32768.0;
    let worst = x.iter().zip(&y).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!(
        "exported velocity law vs the built-in: largest command difference {worst} N ({:.1} DAC steps)",
        worst / lsb
    );
    assert!(worst <= 8.0 * lsb, "{worst} N");
}

/// Campaigns over laws as data: a grid over `controller.lti.gain`, a list of
/// law files, the margins as fields; the gain margin falls by 6.02 dB per
/// doubling of the gain (the law is linear in it).
#[test]
fn campaigns_grid_the_gain_and_list_law_files() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    mill_host(d, &["law", "export", "velocity", "--out", "velocity.toml"]);
    mill_host(d, &["law", "export", "delayed-displacement", "--out", "delayed.toml"]);
    std::fs::write(
        d.join("c.toml"),
        "[campaign]\nname = \"laws\"\nrun = \"simulate\"\nfields = [\"y_amplitude_m\", \"controller.margins.gain_margin_db\", \"controller.lti.order\"]\n\n[set]\n\"sim.duration_s\" = 0.05\n\n[[cases]]\ngrid = { \"controller.law_file\" = [\"velocity.toml\"], \"controller.lti.gain\" = [1e7, 2e7] }\n[[cases]]\nlist = [{ \"controller.law_file\" = \"delayed.toml\" }]\n",
    )
    .unwrap();
    mill_host(d, &["campaign", "run", "c.toml", "--out", "camp", "--threads", "1"]);
    mill_host(d, &["campaign", "merge", "camp", "--out", "table.csv"]);
    let table = std::fs::read_to_string(d.join("table.csv")).unwrap();
    let rows: Vec<Vec<&str>> = table.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3, "{table}");
    let header: Vec<&str> = table.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("{name} in {table}"));
    let gm = |r: &[&str]| r[col("controller.margins.gain_margin_db")].parse::<f64>().unwrap();
    assert!((gm(&rows[0]) - gm(&rows[1]) - 20.0 * 2f64.log10()).abs() < 1e-6, "{table}");
    assert_eq!(rows[0][col("controller.lti.order")], "3");
    // The delayed law's line of 11 samples and its washout: 13 states.
    assert!(rows[2][col("controller.lti.order")].parse::<usize>().unwrap() > 2, "{table}");
    assert!(rows.iter().all(|r| r[col("status")] == "ok"), "{table}");
}
