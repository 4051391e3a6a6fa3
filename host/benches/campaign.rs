//! The campaign machinery's cost and scaling, through the binary as a user
//! runs it: `cargo bench -p host --bench campaign`. A campaign of 64 cases
//! of 1 s simulated (in-process, velocity law) is planned, run on one thread
//! and on two, and merged, five times; the figures are medians:
//!
//! - overhead: (plan + run + merge wall time − the cases' own wall time) /
//!   the cases' own wall time, on one thread (goal ≤ 5 %);
//! - scaling: cases per second on two threads / on one (goal ≥ 1.8);
//! - cases per core-second: recorded cases / their CPU time.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

const CAMPAIGN: &str = r#"[campaign]
name = "bench"
run = "simulate"
fields = ["y_amplitude_m", "digest"]
[set]
"sim.duration_s" = 1.0
"controller.law" = "velocity"
[[cases]]
grid = { "controller.velocity_gain_n_s_m" = [5e6, 1e7, 2e7, 4e7, 8e7, 1.6e8, 3.2e8, 6.4e8], "actuator.delay_samples" = [1, 2, 3, 4], "disturbance.sigma2_rad_s" = [0.0, 5.0] }
"#;

fn mill(args: &[&str]) -> f64 {
    let t = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_mill-host")).args(args).output().expect("mill-host runs");
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    t.elapsed().as_secs_f64()
}

/// The records' wall and CPU time, added (every whole record of the logs).
fn case_times(dir: &Path) -> (f64, f64, usize) {
    use host::campaign::log::{logs, Next, Reader};
    let mut sums = (0.0, 0.0, 0);
    for (path, _) in logs(&dir.join("records")) {
        let Ok(mut log) = Reader::open(&path) else { continue };
        while let Next::Frame(f) = log.next_frame() {
            if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&f.payload) {
                sums.0 += v["wall_s"].as_f64().unwrap_or(0.0);
                sums.1 += v["cpu_s"].as_f64().unwrap_or(0.0);
                sums.2 += 1;
            }
        }
    }
    sums
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let file = tmp.path().join("bench.toml");
    std::fs::write(&file, CAMPAIGN).expect("campaign file");
    let f = file.to_str().unwrap();
    let (mut overhead, mut scaling, mut per_core) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..5 {
        let one = tmp.path().join(format!("one-{i}"));
        let two = tmp.path().join(format!("two-{i}"));
        let plan = mill(&["campaign", "plan", f]);
        let run1 = mill(&["campaign", "run", f, "--out", one.to_str().unwrap(), "--threads", "1"]);
        let merge = mill(&["campaign", "merge", one.to_str().unwrap()]);
        let (wall, cpu, n) = case_times(&one);
        let run2 = mill(&["campaign", "run", f, "--out", two.to_str().unwrap(), "--threads", "2"]);
        overhead.push((plan + run1 + merge - wall) / wall);
        scaling.push(run1 / run2);
        per_core.push(n as f64 / cpu);
        eprintln!(
            "run {i}: plan {plan:.3} s, run on 1 thread {run1:.3} s (cases {wall:.3} s wall, {cpu:.3} s CPU), merge {merge:.3} s, run on 2 threads {run2:.3} s"
        );
    }
    println!("campaign of 64 cases of 1 s simulated, medians of 5:");
    println!("  machinery overhead          {:.1} % of the cases' own time (goal <= 5 %)", 100.0 * median(overhead));
    println!("  two threads / one thread    {:.2}x (goal >= 1.8)", median(scaling));
    println!("  cases per core-second       {:.0}", median(per_core));
}
