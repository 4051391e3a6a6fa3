//! Helpers of the workspace-level tests in `tests/tests/`: the binaries,
//! unique iceoryx2 prefixes with their teardown, and process lookups; and the
//! properties the fuzz targets check ([`fuzz`]).

pub mod fuzz;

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
