//! Helpers of the workspace-level tests in `tests/tests/`: the binaries,
//! unique iceoryx2 prefixes with their teardown, and process lookups; the
//! properties the fuzz targets check ([`fuzz`]); and headless Chromium over
//! its DevTools protocol ([`chromium`]).

pub mod chromium;
pub mod fuzz;
pub mod laws;

use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};

use host::scenario::Scenario;

/// The built-in scenario with `sets` applied (`KEY=VALUE`).
pub fn scenario(sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scenario::load(None, &sets).expect("valid scenario")
}

/// A lock for the tests of one binary that must run alone (spinning runs on
/// the two cores, the counting allocator).
pub fn serial() -> MutexGuard<'static, ()> {
    static SERIAL: Mutex<()> = Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// `target/<profile>/NAME` beside the running test binary.
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    let dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>");
    dir.join(name)
}

/// An iceoryx2 prefix no other test or run uses; its files are removed on drop.
pub struct Prefix(pub String);

impl Prefix {
    /// `milltest_<pid>_<n>_`.
    pub fn unique() -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        Self(format!("milltest_{}_{}_", std::process::id(), N.fetch_add(1, Ordering::Relaxed)))
    }
}

impl Drop for Prefix {
    fn drop(&mut self) {
        for dir in ["/dev/shm", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services", "/tmp/iceoryx2"] {
            if let Ok(entries) = std::fs::read_dir(dir) {
                for e in entries.flatten() {
                    if e.file_name().to_string_lossy().starts_with(&self.0) {
                        let p = e.path();
                        let _ = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
                    }
                }
            }
        }
    }
}

/// Pids of live processes whose command line contains every needle.
pub fn pids_with(needles: &[&str]) -> Vec<u32> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir("/proc") {
        for e in entries.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
            let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) else { continue };
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if needles.iter().all(|n| cmd.contains(n)) && alive(pid) {
                out.push(pid);
            }
        }
    }
    out
}

/// Pids of the live children of `parent` whose command line contains `needle`.
pub fn children_of(parent: u32, needle: &str) -> Vec<u32> {
    pids_with(&[needle])
        .into_iter()
        .filter(|pid| {
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            // Fields after the command's closing parenthesis: state, ppid, …
            stat.rsplit(')').next().and_then(|r| r.split_whitespace().nth(1)).and_then(|p| p.parse().ok())
                == Some(parent)
        })
        .collect()
}

/// Whether the iceoryx2 Python package (examples/requirements-tap.txt) is
/// here. When it is not, the test is skipped with a message, unless
/// `MILL_REQUIRE_PYTHON_TAP` is set (CI): then it fails.
pub fn python_iceoryx2_or_skip() -> bool {
    let have =
        std::process::Command::new("python3").args(["-c", "import iceoryx2"]).status().is_ok_and(|s| s.success());
    if !have {
        assert!(
            std::env::var_os("MILL_REQUIRE_PYTHON_TAP").is_none(),
            "the iceoryx2 Python package is required here (pip install -r examples/requirements-tap.txt)"
        );
        eprintln!("skipped: the iceoryx2 Python package is not installed (CI installs it)");
    }
    have
}

/// Whether QEMU and the board image can run here. When they cannot, the
/// test is skipped with a message, unless `MILL_REQUIRE_QEMU` is set (CI):
/// then it fails.
pub fn qemu_or_skip() -> bool {
    match host::link::qemu::available() {
        Ok(()) => true,
        Err(why) => {
            assert!(std::env::var_os("MILL_REQUIRE_QEMU").is_none(), "QEMU is required here: {why}");
            eprintln!("skipped: {why} (CI sets MILL_REQUIRE_QEMU)");
            false
        }
    }
}

/// Waits until the run of process `pid` has written at least `bytes` of
/// the trace it writes to `out` (its temporary `.NAME.tmp-PID` beside it,
/// flushed as rows accumulate): a state a test can signal in, mid-run
/// whatever the machine's speed. False if the process ended or `timeout`
/// passed first.
pub fn wait_for_trace(out: &std::path::Path, pid: u32, bytes: u64, timeout: std::time::Duration) -> bool {
    let name = out.file_name().unwrap().to_string_lossy();
    let tmp = out.with_file_name(format!(".{name}.tmp-{pid}"));
    let started = std::time::Instant::now();
    while started.elapsed() < timeout && alive(pid) {
        if std::fs::metadata(&tmp).is_ok_and(|m| m.len() >= bytes) {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    false
}

/// Whether a process exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat.rsplit(')').next().unwrap_or("").trim_start().starts_with('Z'),
        Err(_) => false,
    }
}

/// Sends a signal.
pub fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) on a pid we found; no memory is involved.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

/// Every frame fault in both directions, seeded (1 % each): the velocity
/// law, `fault.seed=42`.
pub const ALL_FRAME_FAULTS: &[&str] = &[
    "controller.law=velocity",
    "fault.seed=42",
    "fault.sensor_drop=0.01",
    "fault.sensor_delay=0.01",
    "fault.sensor_duplicate=0.01",
    "fault.sensor_reorder=0.01",
    "fault.sensor_corrupt=0.01",
    "fault.actuator_drop=0.01",
    "fault.actuator_delay=0.01",
    "fault.actuator_duplicate=0.01",
    "fault.actuator_reorder=0.01",
    "fault.actuator_corrupt=0.01",
];

/// The contract every transport keeps (`docs/link.md`, "Adding a
/// transport"): in lockstep over `run`, each law, the seeded sensor noise
/// and a scenario with every frame fault in both directions give the
/// in-process digest, and the faults are counted the same on both sides.
/// `duration_s` keeps slow transports short.
pub fn assert_transport_contract(name: &str, duration_s: f64, run: impl Fn(&Scenario) -> host::sim::RunSummary) {
    let duration = format!("sim.duration_s={duration_s}");
    let cases: [&[&str]; 5] = [
        &["controller.law=off"],
        &["controller.law=velocity"],
        &["controller.law=delayed-displacement"],
        &["controller.law=velocity", "sensor.probe_noise_m=2e-7", "sensor.accel_noise_m_s2=0.05", "sensor.seed=7"],
        ALL_FRAME_FAULTS,
    ];
    for sets in cases {
        let mut all = vec!["force.b7=1.87e16", duration.as_str()];
        all.extend_from_slice(sets);
        let sc = scenario(&all);
        let inproc = host::sim::simulate_inproc(&sc, None).expect("in-process run");
        let other = run(&sc);
        assert_eq!(other.digest, inproc.digest, "{name}: digest of {sets:?}");
        assert_eq!(other.faults, inproc.faults, "{name}: fault counts of {sets:?}");
        assert_eq!(other.samples, inproc.samples, "{name}: rows of {sets:?}");
    }
}
