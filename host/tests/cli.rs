//! The command-line contracts of the README, end to end through the binary.

use std::os::unix::fs::FileTypeExt;
use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

// The fault table's later rows, beside these (one test target).
#[path = "cli/faults.rs"]
mod faults;
// Laws as data: bad inputs, linearize, law export.
#[path = "cli/laws.rs"]
mod laws;
// MCAP traces: read back in Python, the Foxglove layout, a failed run's.
#[path = "cli/mcap.rs"]
mod mcap;

fn mill(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mill-host")).args(args).output().expect("mill-host runs")
}

fn ok_json(args: &[&str]) -> Value {
    let out = mill(args);
    assert!(out.status.success(), "{args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

/// Exit code 2, exactly one line on stderr, naming `needle`.
fn bad_input(args: &[&str], needle: &str) {
    let out = mill(args);
    assert_eq!(out.status.code(), Some(2), "{args:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(!err.contains("panicked"));
}

/// Removes what iceoryx2 leaves under a test's prefix (one small
/// node-counter file per prefix, by design).
fn remove_prefix(prefix: &str) {
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

fn csv(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| l.split(',').map(str::to_owned).collect()).collect()
}

/// `afc` or `sweep` of the vertical axis over `sigma` (`--sigma=…`), b7 at
/// 1.87e16, to `out`: its JSON summary.
fn b7_curve(command: &str, sigma: &str, out: &Path) -> Value {
    let args = [command, "--axis", "vertical", sigma, "--set", "force.b7=1.87e16", "--out", out.to_str().unwrap()];
    ok_json(&args)
}

/// The detunings of a summary's two jump points.
fn jump_band(jumps: &Value) -> (f64, f64) {
    (jumps[0]["sigma_rad_s"].as_f64().unwrap(), jumps[1]["sigma_rad_s"].as_f64().unwrap())
}

#[test]
fn coefficients_json_has_the_contract_keys() {
    let v = ok_json(&["coefficients", "--json"]);
    for key in
        ["omega1_rad_s", "omega2_rad_s", "alpha1_1_s", "alpha2_1_s", "xi1", "eta2", "film_thickness_m", "phi_1_s"]
    {
        assert!(v[key].is_number(), "{key}");
    }
    assert_eq!(v["a"].as_array().unwrap().len(), 7);
    assert_eq!(v["b"].as_array().unwrap().len(), 7);
    assert!(v["equilibrium"]["rolling_force_n"].as_f64().unwrap() > 1e7);
    let v = ok_json(&["coefficients", "--json", "--set", "force.b7=1.87e16"]);
    assert_eq!(v["b"][6].as_f64(), Some(1.87e16));
    assert_eq!(v["overridden"][0], "force.b7");
    assert_ne!(v["derived_b"][6].as_f64(), Some(1.87e16));
}

#[test]
fn afc_writes_every_real_root_with_its_stability() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("afc.csv");
    let v = b7_curve("afc", "--sigma=-10:40:51", &out);
    let rows = csv(&out);
    assert_eq!(rows[0], ["sigma_rad_s", "amplitude_m", "stable", "valid"]);
    // valid: below the slab model's kinematic limit, 0.334 m/s / (ω2 + σ) ≈ 0.30 mm.
    for r in &rows[1..] {
        let a: f64 = r[1].parse().unwrap();
        assert_eq!(
            r[3],
            if a < 2.9e-4 {
                "true"
            } else if a > 3.0e-4 {
                "false"
            } else {
                r[3].as_str()
            },
            "{r:?}"
        );
    }
    assert!(rows[1..].iter().any(|r| r[3] == "false") && rows[1..].iter().any(|r| r[3] == "true"));
    assert!((v["kinematic_limit_m_s"].as_f64().unwrap() - 0.334).abs() < 0.002);
    let (lo, hi) = jump_band(&v["jump_points"]);
    for sigma in [15.0, 18.0] {
        assert!(sigma > lo && sigma < hi);
        let at: Vec<_> = rows[1..].iter().filter(|r| r[0].parse::<f64>().unwrap() == sigma).collect();
        assert_eq!(at.len(), 3, "three roots at σ = {sigma}");
        assert_eq!(at.iter().filter(|r| r[2] == "false").count(), 1, "one unstable");
    }
    assert_eq!(v["rows"].as_u64().unwrap() as usize, rows.len() - 1);
}

#[test]
fn sweep_shows_the_jump_and_hysteresis_of_eq43() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep.csv");
    let v = b7_curve("sweep", "--sigma=0:30:16", &out);
    let (lo, hi) = jump_band(&v["analytic_jump_points"]);
    // Sweeping up, the response falls off the upper branch at the right
    // saddle-node; sweeping down it jumps up at the left one.
    let up = &v["largest_step_up"];
    assert!(up["from_sigma_rad_s"].as_f64().unwrap() <= hi && up["to_sigma_rad_s"].as_f64().unwrap() >= hi);
    assert!(up["from_amplitude_m"].as_f64().unwrap() > 3.0 * up["to_amplitude_m"].as_f64().unwrap());
    let down = &v["largest_step_down"];
    assert!(down["from_sigma_rad_s"].as_f64().unwrap() >= lo && down["to_sigma_rad_s"].as_f64().unwrap() <= lo);
    // Hysteresis: inside (lo, hi) the two directions sit on different branches,
    // each within 3 % of a stable root of Eq. 43.
    let afc = dir.path().join("afc.csv");
    b7_curve("afc", "--sigma=0:30:16", &afc);
    let roots = csv(&afc);
    assert_eq!(csv(&out)[0], ["sigma_rad_s", "direction", "amplitude_m", "valid"]);
    for row in &csv(&out)[1..] {
        let sigma: f64 = row[0].parse().unwrap();
        let a: f64 = row[2].parse().unwrap();
        let stable: Vec<f64> = roots[1..]
            .iter()
            .filter(|r| r[0].parse::<f64>().unwrap() == sigma && r[2] == "true")
            .map(|r| r[1].parse().unwrap())
            .collect();
        // Right after a jump the new branch is still being reached (slow
        // dynamics near a saddle-node): those points are not judged.
        if (sigma - lo).abs() < 2.5 || (sigma - hi).abs() < 2.5 {
            continue;
        }
        let nearest = stable.iter().map(|s| (a / s - 1.0).abs()).fold(f64::INFINITY, f64::min);
        assert!(nearest < 0.03, "σ = {sigma} {}: {a:e} vs {stable:?}", row[1]);
        if sigma > lo + 2.0 && sigma < hi - 2.0 {
            let expect_high = row[1] == "up";
            let high = stable.iter().cloned().fold(0.0, f64::max);
            assert_eq!((a / high - 1.0).abs() < 0.03, expect_high, "σ = {sigma} {}", row[1]);
        }
    }
}

#[test]
fn simulate_is_deterministic_and_the_digest_does_not_depend_on_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trace.csv");
    let args = ["simulate", "--link", "inproc", "--set", "sim.duration_s=0.2"];
    let mut with_file = args.to_vec();
    with_file.extend(["--out", out.to_str().unwrap()]);
    let a = ok_json(&with_file);
    let b = ok_json(&args);
    assert_eq!(a["digest"], b["digest"]);
    assert!(a["digest"].as_str().unwrap().starts_with("sha256:"));
    let rows = csv(&out);
    assert_eq!(rows[0][..4], ["t_s", "x_m", "y_m", "z_m"]);
    assert_eq!(rows.len() as u64 - 1, a["samples"].as_u64().unwrap());
    let c = ok_json(&["simulate", "--set", "sim.duration_s=0.2", "--set", "disturbance.p2_n=7.7001e5"]);
    assert_ne!(a["digest"], c["digest"]);
}

/// Figs. 4–5: at the defaults the steady motion is single-period, a Poincaré
/// section of one point.
#[test]
fn default_motion_is_single_period() {
    let v = ok_json(&["simulate", "--set", "sim.duration_s=4"]);
    let a = v["y_amplitude_m"].as_f64().unwrap();
    let spread = v["poincare_y_spread_m"].as_f64().unwrap();
    assert!(a > 1e-4);
    assert!(spread < 1e-4 * a, "spread {spread:e} of amplitude {a:e}");
}

#[test]
fn run_writes_its_folder() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let prefix = format!("milltest_cli_{}_", std::process::id());
    let out =
        mill(&["run", "--out-dir", run.to_str().unwrap(), "--set", "sim.duration_s=0.5", "--ipc-prefix", &prefix]);
    remove_prefix(&prefix);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["trace-off.csv", "trace-on.csv", "afc.csv", "summary.json"] {
        assert!(run.join(f).is_file(), "{f}");
    }
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("steady amplitude") && text.contains("dB"), "{text}");
    assert!(text.contains("mill-firmware process") && text.contains("round trip"), "over iceoryx2: {text}");
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert!(summary["suppression_db"].as_f64().unwrap() < -20.0, "{}", summary["suppression_db"]);
    assert_eq!(summary["scenario"], "built-in 1780 mill, vertical primary resonance");
}

#[test]
fn run_is_titled_by_its_scenario_file() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("my-stand.toml");
    std::fs::write(&file, "[disturbance]\nsigma2_rad_s = 5\n").unwrap();
    let run = dir.path().join("run");
    let args = ["run", "--inproc", "--scenario", file.to_str().unwrap(), "--set", "sim.duration_s=0.05", "--out-dir"];
    let out = mill(&[&args[..], &[run.to_str().unwrap()]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("mill-host run: my-stand.toml, vertical primary resonance (σ2 = 5 rad/s"), "{text}");
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["scenario"], "my-stand.toml, vertical primary resonance");
    let html = std::fs::read_to_string(run.join("index.html")).unwrap();
    assert!(html.contains("<title>mill-host run: my-stand.toml, vertical primary resonance"), "{html}");
}

#[test]
fn bad_input_is_one_line_exit_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.csv");
    let o = out.to_str().unwrap();
    let broken = dir.path().join("broken.toml");
    std::fs::write(&broken, "[mill]\nmass_kg = \n").unwrap();
    let b = broken.to_str().unwrap();
    bad_input(&["simulate", "--scenario", b, "--out", o], "broken.toml:2:");
    bad_input(&["simulate", "--set", "mill.mas_kg=1", "--out", o], "did you mean `mill.mass_kg`");
    bad_input(&["simulate", "--set", "mill.mass_kg=-1", "--out", o], "mill.mass_kg = -1");
    bad_input(&["simulate", "--set", "mill.exit_thickness_m=0.02", "--out", o], "mill.exit_thickness_m");
    bad_input(&["simulate", "--set", "lubrication.contact_ratio=1.2", "--out", o], "must be in [0e0, 1e0]");
    bad_input(&["simulate", "--set", "lubrication.contact_ratio=0.05", "--out", o], "no neutral point");
    bad_input(&["simulate", "--set", "disturbance.p2_n=nan", "--out", o], "disturbance.p2_n = nan");
    bad_input(&["simulate", "--set", "sim.model=full", "--set", "force.b7=1", "--out", o], "force.b7");
    bad_input(&["simulate", "--scenario", "/no/such.toml", "--out", o], "/no/such.toml");
    bad_input(&["simulate", "--set", "force.b2=-2e11", "--out", o], "force.b2");
    bad_input(&["afc", "--axis", "vertical", "--sigma", "1:0:3", "--out", o], "MAX must be >= MIN");
    bad_input(&["afc", "--axis", "horizontal", "--sigma=0:1:3", "--out", o], "disturbance.p1_n = 0");
    bad_input(&["afc", "--axis", "sideways", "--sigma=0:1:3", "--out", o], "sideways");
    bad_input(&["simulate", "--out", "/no/such/dir/t.csv"], "does not exist");
    // The command limit defaults to the actuator's: the error names the key set.
    let law = "controller.law=velocity";
    bad_input(
        &["simulate", "--set", law, "--set", "actuator.force_limit_n=1e-50", "--out", o],
        "actuator.force_limit_n",
    );
    bad_input(&["simulate", "--set", "actuator.damping_ratio=1", "--out", o], "must be in (0e0, 1e0)");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "only the scenario file");
}

#[test]
fn a_failed_run_keeps_its_rows_as_incomplete_and_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.csv");
    let o = mill(&["simulate", "--set", "sim.model=full", "--set", "sim.duration_s=1", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("ydot_m_s") && err.contains("t = "), "{err}");
    assert!(!out.exists(), "no file that looks complete");
    let partial = dir.path().join("t.incomplete.csv");
    let rows = csv(&partial);
    assert!(rows.len() > 100);
    assert!(rows.iter().flatten().all(|v| !v.contains("NaN") && !v.contains("inf")));
}

#[test]
fn outputs_are_checked_before_the_run_and_devices_stay_devices() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    bad_input(&["simulate", "--out", d], "is a directory");
    bad_input(&["simulate", "--out", &format!("{d}/no/such/trace.csv")], "does not exist");
    bad_input(&["afc", "--axis", "vertical", "--sigma=0:1:3", "--out", d], "is a directory");
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none(), "nothing left behind");
    let out = mill(&["simulate", "--out", "/dev/null", "--set", "sim.duration_s=0.01"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let kind = std::fs::metadata("/dev/null").unwrap();
    assert!(std::os::unix::fs::FileTypeExt::is_char_device(&kind.file_type()), "/dev/null is still a device");
    // A FIFO gets the trace in place.
    let fifo = dir.path().join("trace.fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    let out = mill(&["simulate", "--out", fifo.to_str().unwrap(), "--set", "sim.duration_s=0.01"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = reader.join().unwrap();
    assert!(text.starts_with("t_s,x_m") && text.lines().count() == 101, "{} lines", text.lines().count());
    assert!(FileTypeExt::is_fifo(&std::fs::symlink_metadata(&fifo).unwrap().file_type()));
}

#[test]
fn a_closed_or_full_standard_output_ends_quietly_with_a_non_zero_exit() {
    // The reader is gone before the first byte (its end of the pipe closed
    // before the command starts): EPIPE, not a panic.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = Command::new(env!("CARGO_BIN_EXE_mill-host"))
        .args(["keys"])
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(141), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stderr.is_empty(), "quiet: {}", String::from_utf8_lossy(&out.stderr));
    // A full disk: one line, exit 1.
    let full = std::fs::File::create("/dev/full").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mill-host")).args(["coefficients"]).stdout(full).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no space left on device") && err.trim().lines().count() == 1 && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn two_runs_in_the_same_second_get_two_folders_and_a_folder_holds_one_run() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_mill-host"))
            .current_dir(dir.path())
            .args(["run", "--inproc", "--set", "sim.duration_s=0.02"])
            .args(extra)
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    let (a, b) = (run(&[]), run(&[]));
    for mut c in [a, b] {
        assert!(c.wait().unwrap().success());
    }
    let folders: Vec<_> = std::fs::read_dir(dir.path().join("runs")).unwrap().flatten().collect();
    assert_eq!(folders.len(), 2, "one folder per run");
    // A folder that holds an earlier run holds only the new run's files,
    // whether the new one completes or fails; the user's own files stay,
    // even those named like a run's.
    let reused = dir.path().join("reused");
    let out_dir = ["--out-dir", reused.to_str().unwrap()];
    assert!(run(&out_dir).wait().unwrap().success());
    for f in ["notes.txt", "trace-notes.csv", "my-diagram.svg"] {
        std::fs::write(reused.join(f), "mine").unwrap();
    }
    let listing = || {
        let mut v: Vec<String> = std::fs::read_dir(&reused)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert!(listing().contains(&"trace-on.csv".to_string()) && listing().contains(&"index.html".to_string()));
    // The full model leaves the slab kinematics at the resonance: the run fails (exit 1).
    let failed = run(&[&out_dir[..], &["--set", "sim.model=full", "--set", "sim.duration_s=1"]].concat());
    assert_eq!(failed.wait_with_output().unwrap().status.code(), Some(1));
    assert_eq!(
        listing(),
        [".mill-run", "my-diagram.svg", "notes.txt", "trace-notes.csv", "trace-off.incomplete.csv"],
        "nothing of the earlier run beside the failed one's"
    );
    assert!(run(&out_dir).wait().unwrap().success());
    let after = listing();
    assert!(!after.iter().any(|f| f.ends_with(".incomplete.csv")), "{after:?}");
    for f in ["notes.txt", "trace-notes.csv", "my-diagram.svg", "trace-off.csv", "trace-on.csv", "index.html"] {
        assert!(after.contains(&f.to_string()), "{f} in {after:?}");
    }
}

#[test]
fn counts_that_never_arrived_are_not_reported_as_zero() {
    let out = mill(&[
        "simulate",
        "--set",
        "sim.duration_s=0.05",
        "--set",
        "controller.law=velocity",
        "--set",
        "fault.sensor_drop=1",
        "--set",
        "fault.actuator_drop=1",
    ]);
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["fault_ticks"].is_null(), "{}", v["fault_ticks"]);
    assert!(v["faults"]["sensor_link"]["detected_by_board"].is_null());
    assert_eq!(v["faults"]["actuator_link"]["detected_by_host"]["missing"], 500, "the host's own count is known");
    assert!(String::from_utf8_lossy(&out.stderr).contains("not reported"));
}

/// Sends SIGINT to a child once `ready` has seen it reach the state under
/// test (a line it printed, a file it opened: never a fixed time, which a
/// fast or a loaded machine gets wrong), and returns its exit code and how
/// long it took to end after the signal. The child's stderr is piped for
/// `ready` to read.
fn interrupted(mut cmd: Command, ready: impl FnOnce(&mut std::process::Child)) -> (Option<i32>, std::time::Duration) {
    let mut child = cmd.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    ready(&mut child);
    // SAFETY: kill(2) on our child; no memory involved.
    unsafe { libc_kill(child.id() as i32, 2) };
    let t = std::time::Instant::now();
    let out = child.wait_with_output().unwrap();
    (out.status.code(), t.elapsed())
}

/// Reads the child's stderr until a line contains `needle` (panics if it
/// ends first), then keeps draining it on a thread so the child never
/// blocks on a full pipe.
fn wait_for_stderr(child: &mut std::process::Child, needle: &str) {
    use std::io::BufRead;
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let mut seen = String::new();
    loop {
        match lines.next() {
            Some(Ok(l)) if l.contains(needle) => break,
            Some(Ok(l)) => seen.push_str(&(l + "\n")),
            _ => panic!("stderr ended before {needle:?}: {seen}"),
        }
    }
    std::thread::spawn(move || lines.for_each(drop));
}

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

#[test]
fn ctrl_c_gives_130_promptly_in_bench_and_while_reading_a_scenario_that_never_ends() {
    let prefix = format!("milltest_clibench_{}_", std::process::id());
    let mut bench = Command::new(env!("CARGO_BIN_EXE_mill-host"));
    bench.args(["bench", "--ipc-prefix", &prefix]);
    // Mid-measurement: the first round's firmware starts right after the line.
    let (code, took) = interrupted(bench, |c| wait_for_stderr(c, "round 1/"));
    remove_prefix(&prefix);
    assert_eq!(code, Some(130));
    assert!(took < std::time::Duration::from_secs(5), "{took:?}");
    // A FIFO nobody writes to: the read blocks; Ctrl-C still ends it.
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("scenario.toml");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let mut c = Command::new(env!("CARGO_BIN_EXE_mill-host"));
    c.args(["simulate", "--scenario", fifo.to_str().unwrap()]);
    // Once mill-host has opened the FIFO to read: opening it to write
    // succeeds (without blocking) only then. It stays open and silent, so the
    // read blocks.
    let mut writer = None;
    let (code, took) = interrupted(c, |child| {
        let started = std::time::Instant::now();
        while writer.is_none() {
            use std::os::unix::fs::OpenOptionsExt;
            match std::fs::OpenOptions::new().write(true).custom_flags(libc::O_NONBLOCK).open(&fifo) {
                Ok(f) => writer = Some(f),
                Err(_) if started.elapsed() < std::time::Duration::from_secs(20) => {
                    assert!(child.try_wait().unwrap().is_none(), "mill-host ended before reading the FIFO");
                    std::thread::sleep(std::time::Duration::from_millis(5));
                }
                Err(e) => panic!("mill-host never opened the FIFO: {e}"),
            }
        }
    });
    drop(writer);
    assert_eq!(code, Some(130));
    assert!(took < std::time::Duration::from_secs(2), "{took:?}");
    // A source that never ends is refused at its size bound.
    bad_input(&["simulate", "--scenario", "/dev/zero"], "more than 1024 KiB");
}

#[test]
fn meaningless_combinations_are_refused_naming_the_key_that_fixes_them() {
    bad_input(
        &[
            "afc",
            "--axis",
            "horizontal",
            "--sigma=0:1:3",
            "--out",
            "/tmp/never.csv",
            "--set",
            "mill.k1_n_m=1",
            "--set",
            "disturbance.p1_n=5e5",
        ],
        "mill.k1_n_m = 1.000e0: the horizontal mode",
    );
    bad_input(
        &[
            "simulate",
            "--set",
            "controller.law=velocity",
            "--set",
            "controller.enable_at_s=5",
            "--set",
            "sim.duration_s=1",
        ],
        "would never act",
    );
    bad_input(
        &[
            "simulate",
            "--set",
            "controller.law=velocity",
            "--set",
            "controller.enable_at_s=0.5",
            "--set",
            "controller.disable_at_s=0.2",
        ],
        "controller.disable_at_s = 0.2 is not after controller.enable_at_s = 0.5",
    );
    bad_input(
        &["run", "--inproc", "--set", "controller.enable_at_s=5", "--set", "sim.duration_s=1"],
        "would never act",
    );
    bad_input(
        &["simulate", "--set", "sim.control_rate_hz=200", "--set", "sim.plant_substeps=1"],
        "use sim.plant_substeps >= 3",
    );
    assert!(!Path::new("/tmp/never.csv").exists());
}

/// `study internal-resonance` writes its CSV (no NaN, one row a run) and
/// SVG and states its verdict; bad input is one line and exit 2.
#[test]
fn internal_resonance_study_writes_its_table_and_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let out = mill(&["study", "internal-resonance", "--out", d]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(report.contains("verdict:") && report.contains("does not matter"), "{report}");
    let csv = std::fs::read_to_string(dir.path().join("internal-resonance.csv")).unwrap();
    assert!(!csv.contains("NaN") && !csv.contains("inf"), "{csv}");
    assert_eq!(csv.lines().count(), 1 + 3 * 2 * 7, "{csv}");
    assert!(dir.path().join("internal-resonance.svg").exists());
    bad_input(&["study", "internal-resonance", "--out", d, "--over", "mill.roll_speed_m_s=1:2:3"], "--over");
    bad_input(&["study", "internal-resonance", "--out", d, "--set", "force.mixed_terms=maybe"], "force.mixed_terms");
    bad_input(&["study", "internal-resonance", "--out", d, "--set", "force.b7=1e16"], "force.b7");
    bad_input(&["study", "internal-resonance", "--out", d, "--set", "lubrication.contact_ratio=0.05"], "contact_ratio");
    bad_input(&["study", "internal-ressonance", "--out", d], "internal-resonance");
}

/// `simulate --report DIR` makes a missing folder (a nested one too), and
/// the report's film plot (the paper's Fig. 6a) is in it.
#[test]
fn simulate_report_creates_its_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("new").join("report");
    let d = dir.to_str().unwrap();
    ok_json(&["simulate", "--report", d, "--set", "sim.duration_s=0.05"]);
    for f in ["trace.csv", "summary.json", "index.html", "film-along.svg"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
}

/// A pipe whose reader is already gone: a write to it fails with EPIPE.
fn closed_pipe() -> std::io::PipeWriter {
    let (r, w) = std::io::pipe().unwrap();
    drop(r);
    w
}

#[test]
fn fmu_and_merge_outputs_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let t = std::time::Instant::now();
    bad_input(&["fmu", "--out", dir.path().to_str().unwrap()], "is a directory");
    let missing = dir.path().join("nope/x.fmu");
    bad_input(&["fmu", "--out", missing.to_str().unwrap()], "does not exist");
    // Refused before the library's build (minutes the first time).
    assert!(t.elapsed() < std::time::Duration::from_secs(20), "{:?}", t.elapsed());
    // `campaign merge --out` into a missing folder: refused, the folder not made.
    let file = dir.path().join("c.toml");
    std::fs::write(
        &file,
        "[campaign]\nname = \"m\"\nrun = \"simulate\"\nfields = [\"digest\"]\n\n[set]\n\"sim.duration_s\" = 0.005\n\n\
         [[cases]]\ngrid = { \"controller.velocity_gain_n_s_m\" = [1e7, 2e7] }\n",
    )
    .unwrap();
    let camp = dir.path().join("camp");
    let out = mill(&["campaign", "run", file.to_str().unwrap(), "--out", camp.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = dir.path().join("nope2/x.csv");
    bad_input(&["campaign", "merge", camp.to_str().unwrap(), "--out", table.to_str().unwrap()], "--out");
    assert!(!dir.path().join("nope2").exists());
}

#[test]
fn out_dev_stdout_into_a_pipe_is_written_in_place() {
    let out = Command::new(env!("CARGO_BIN_EXE_mill-host"))
        .args(["simulate", "--set", "sim.duration_s=0.01", "--out", "/dev/stdout"])
        .stdout(std::process::Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("t_s,x_m,y_m"), "the trace first: {}", &text[..text.len().min(200)]);
    assert!(text.contains("\"digest\""), "then the summary");
}

#[test]
fn help_on_a_full_or_closed_stdout_ends_quietly() {
    let full = || std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
    let host = env!("CARGO_BIN_EXE_mill-host");
    let firmware = Path::new(host).with_file_name("mill-firmware");
    let mut exes = vec![Path::new(host).to_path_buf()];
    // Built by `cargo build -p ipc` (the firmware is its own package).
    if firmware.exists() {
        exes.push(firmware);
    }
    for exe in exes {
        let out = Command::new(&exe).arg("--help").stdout(full()).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{exe:?} > /dev/full: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
        assert!(err.contains("no space left") && !err.contains("panicked"), "{err}");
        let out = Command::new(&exe).arg("--help").stdout(closed_pipe()).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(141), "{exe:?} | head: {err}");
        assert!(err.is_empty(), "quietly: {err}");
    }
}

#[test]
fn board_counts_that_never_arrived_are_not_reported_in_run_and_bad_samples() {
    let dir = tempfile::tempdir().unwrap();
    let lost = ["--set", "fault.sensor_drop=1", "--set", "fault.actuator_drop=1", "--set", "sim.duration_s=0.05"];
    let mut args = vec!["run", "--inproc", "--out-dir", dir.path().to_str().unwrap()];
    args.extend(lost);
    let out = mill(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(!table.contains("board found 0"), "{table}");
    assert!(table.contains("not reported"), "{table}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("not reported"));
    let mut args = vec!["simulate", "--set", "controller.law=velocity"];
    args.extend(lost);
    let v = ok_json(&args);
    assert!(v["faults"]["bad_sample_ticks"].is_null(), "{}", v["faults"]["bad_sample_ticks"]);
    // With the board's counts known, they are there.
    let v = ok_json(&["simulate", "--set", "sim.duration_s=0.05", "--set", "fault.sensor_drop=0.5"]);
    assert!(v["faults"]["bad_sample_ticks"]["stale"].as_u64().unwrap() > 0);
}

#[test]
fn plant_errors_name_the_key_that_was_set_and_print_numbers_short() {
    let out = mill(&[
        "afc",
        "--axis",
        "horizontal",
        "--sigma=-1:1:3",
        "--out",
        "/dev/null",
        "--set",
        "mill.k1_n_m=1e-300",
        "--set",
        "disturbance.p1_n=5e5",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.len() < 300 && err.contains("damping ratio 2.635e153"), "{err}");
    let out = mill(&["simulate", "--set", "force.a1=1e22"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(err.contains("force.a1 = 1e22") && err.contains("maximum 1000") && !err.contains(">= 10541"), "{err}");
    bad_input(
        &["simulate", "--set", "mill.yield_stress_pa=5e9"],
        "mill.yield_stress_pa = 5e9: with it, coefficient a5",
    );
    let out = mill(&["simulate", "--set", "mill.yield_stress_pa=5e9"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("1.3845359099025754e-4") && err.contains("1.38e-4"), "{err}");
    bad_input(
        &["simulate", "--set", "mill.entry_thickness_m=0.5"],
        "mill.entry_thickness_m = 0.5: with it, mill.roll_radius_m",
    );
    // NaN however spelled: a range error, not "expected a number".
    for nan in ["NaN", "nan", "inf", "Infinity"] {
        bad_input(&["simulate", "--set", &format!("disturbance.p2_n={nan}")], "must be in [0e0, 1e9]");
    }
}

#[test]
fn sweep_points_are_bounded_and_regress_names_its_clamped_workers() {
    bad_input(&["sweep", "--axis", "vertical", "--sigma=0:30:100000", "--out", "/dev/null"], "at most 10000");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mill-host"))
        .current_dir(root)
        .args(["regress", "--threads", "256"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let cases = text.lines().filter(|l| l.contains(" pass ")).count();
    assert!(text.contains(&format!("on {cases} worker(s)")), "{text}");
}

#[test]
fn ctrl_c_in_regress_says_not_run_and_exits_130() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_mill-host"))
        .current_dir(root)
        .args(["regress", "--threads", "1"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // One worker: once the first case is done the second is under way and
    // five more wait, whatever the machine's speed.
    wait_for_stderr(&mut child, "done (1/");
    // SAFETY: kill(2) on our child; no memory involved.
    unsafe { libc_kill(child.id() as i32, 2) };
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(130), "{text}");
    assert!(!text.contains("FAIL"), "{text}");
    assert!(text.contains("not run"), "{text}");
}

#[test]
fn a_full_disk_in_a_campaign_is_a_failed_run() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("tiny");
    std::fs::create_dir(&mnt).unwrap();
    let mounted = Command::new("mount")
        // Four pages: the plan, the claims, the worker log and the first
        // page of the records' log; the records fill the second.
        .args(["-t", "tmpfs", "-o", "size=16k", "tmpfs", mnt.to_str().unwrap()])
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    }
    let file = dir.path().join("c.toml");
    std::fs::write(
        &file,
        "[campaign]\nname = \"full\"\nrun = \"simulate\"\nfields = [\"digest\"]\n\n[set]\n\"sim.duration_s\" = 0.005\n\n\
         [[cases]]\ngrid = { \"controller.velocity_gain_n_s_m\" = [1e7, 2e7, 3e7, 4e7, 5e7, 6e7, 7e7, 8e7], \"actuator.delay_samples\" = [1, 2, 3] }\n",
    )
    .unwrap();
    let camp = mnt.join("camp");
    let run = mill(&["campaign", "run", file.to_str().unwrap(), "--out", camp.to_str().unwrap(), "--threads", "1"]);
    let _ = std::fs::write(mnt.join("fill"), vec![0u8; 1 << 20]);
    let merge = mill(&["campaign", "merge", camp.to_str().unwrap()]);
    let _ = Command::new("umount").arg(&mnt).status();
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "campaign run: {err}");
    assert!(err.contains("no space left"), "{err}");
    let err = String::from_utf8_lossy(&merge.stderr);
    assert_eq!(merge.status.code(), Some(1), "campaign merge: {err}");
    assert!(err.contains("no space left"), "{err}");
}
