//! Soak: ten minutes of the iceoryx2 loop in real time with seeded frame
//! faults in both directions. `#[ignore]`d: it runs with `--include-ignored`
//! (CI does), `cargo test --release -p tests --test soak -- --include-ignored`.
//!
//! What it holds the run to:
//! - no tick lost or counted twice: the link exchanged exactly 6,000,000
//!   ticks and the trace has as many rows;
//! - every fault counted: each side's receiver against what the other
//!   side's fault channel injected (exact on the host side; on the board
//!   side exact in lockstep, bounded in real time, where an envelope the
//!   firmware never read because it overran is counted by nobody);
//! - memory flat: the host's RSS at the end within 1 MiB of its RSS after
//!   10 s of running (the link's timing distributions are fixed-size
//!   histograms, `host::link::Samples`), and never more than 1 MiB above it
//!   meanwhile; the firmware's RSS within 1 MiB of its own after 10 s;
//! - no shared-memory file of the test's prefix left behind (but iceoryx2's
//!   one node counter of the prefix, see [`shm_files`]);
//! - the run's digest: equal to the in-process run when the real-time run
//!   had no overrun (none held a command); with overruns the run
//!   legitimately differs, and the same scenario and faults are checked in
//!   lockstep over iceoryx2 (60 s) against in-process instead.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use host::link::{LinkChoice, Pacing, ProcessOptions};
use host::sim::{simulate, simulate_inproc, FaultStats, PROGRESS};
use tests::{pids_with, scenario, serial, Prefix};

const RATE_HZ: u64 = 10_000;
const SOAK_S: u64 = 600;
const WARM_UP_TICKS: u64 = 10 * RATE_HZ;
const MIB: i64 = 1 << 20;

/// Frame faults of both directions (no delay or reorder: those make a
/// frame late, which real-time already does for its own reasons).
const FAULTS: [&str; 7] = [
    "fault.seed=2024",
    "fault.sensor_drop=0.01",
    "fault.sensor_corrupt=0.005",
    "fault.sensor_duplicate=0.005",
    "fault.actuator_drop=0.01",
    "fault.actuator_corrupt=0.005",
    "fault.actuator_duplicate=0.005",
];

/// `VmRSS` of a process, bytes.
fn rss(pid: &str) -> Option<i64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: i64 =
        s.lines().find_map(|l| l.strip_prefix("VmRSS:"))?.trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kb * 1024)
}

/// Files of `prefix` under the iceoryx2 folders and /dev/shm, but for the
/// one iceoryx2 0.10 keeps by design: the domain's node counter
/// (`…node.0_10_0.global_mgmt`, 16 bytes, created without ownership so
/// that it outlives every process). It is one per prefix, reused by every
/// run of it (checked: at most one), so runs do not accumulate it;
/// `tests::Prefix` removes it at the end of the test.
fn shm_files(prefix: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut counters = 0;
    for dir in ["/dev/shm", "/tmp/iceoryx2", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services"] {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if !name.starts_with(prefix) {
                continue;
            }
            if dir == "/dev/shm" && name.ends_with(".global_mgmt") {
                counters += 1;
            } else {
                out.push(e.path().display().to_string());
            }
        }
    }
    assert!(counters <= 1, "{counters} node counters of one prefix");
    out
}

/// What the sampler saw.
#[derive(Debug, Default, Clone, Copy)]
struct Samples {
    /// (ticks, host RSS) at the end of the warm-up.
    host_warm: Option<(u64, i64)>,
    /// Firmware RSS at the end of the warm-up and at its last sample.
    fw_warm: Option<i64>,
    fw_last: Option<i64>,
    /// Largest host RSS above its value after the warm-up, bytes.
    host_excess_max: i64,
}

/// The host side: every frame the actuator channel let through reached the
/// plant's receiver, every tick without a usable answer is counted missing.
fn host_side_counted(f: &FaultStats, unanswered: u64) {
    let (i, rx) = (f.actuator_injected, f.host_rx);
    assert_eq!(u64::from(rx.missing), u64::from(i.dropped + i.corrupted) + unanswered, "host missing: {f:?}");
    // A corrupted frame that is also duplicated is two refused copies: the
    // two counts trade, their sum is exact.
    assert_eq!(rx.corrupt + rx.duplicate, i.corrupted + i.duplicated, "host refused: {f:?}");
    assert!(rx.corrupt >= i.corrupted && rx.late == 0, "{f:?}");
}

#[test]
#[ignore = "ten minutes of real time; runs with --include-ignored"]
fn ten_minutes_realtime_with_frame_faults_lose_nothing_and_leak_nothing() {
    let _g = serial();
    let prefix = Prefix::unique();
    let duration = format!("sim.duration_s={SOAK_S}");
    let ticks = SOAK_S * RATE_HZ;
    // This 2-vCPU VM loses 4–13 % of a spinning core's time in hypervisor
    // gaps (tests/tests/timing.rs), and more when its cores are shared with
    // other builds: a first soak here met 36 % overruns over its first
    // 164 s. The budget is timing.rs's to judge; here overruns are the path
    // where the bookkeeping is most stressed, so none aborts the run, and a
    // firmware silent for 5 s is still called hung by the watchdog.
    let max_overruns = format!("link.max_overruns={ticks}");
    let mut sets =
        vec!["controller.law=velocity", duration.as_str(), max_overruns.as_str(), "link.watchdog_periods=50000"];
    sets.extend_from_slice(&FAULTS);
    let sc = scenario(&sets);

    let done = Arc::new(AtomicBool::new(false));
    let samples = Arc::new(Mutex::new(Samples::default()));
    let base = PROGRESS.load(Ordering::Relaxed);
    let sampler = {
        let (done, samples, prefix) = (done.clone(), samples.clone(), prefix.0.clone());
        std::thread::spawn(move || {
            let mut fw_pid = None;
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(250));
                let k = PROGRESS.load(Ordering::Relaxed) - base;
                let Some(host) = rss("self") else { continue };
                if fw_pid.is_none() {
                    fw_pid = pids_with(&["mill-firmware", &prefix]).first().copied();
                }
                let fw = fw_pid.and_then(|p| rss(&p.to_string()));
                let mut s = samples.lock().unwrap();
                if k >= WARM_UP_TICKS && s.host_warm.is_none() {
                    s.host_warm = Some((k, host));
                    s.fw_warm = fw;
                }
                if let Some((_, r0)) = s.host_warm {
                    s.host_excess_max = s.host_excess_max.max(host - r0);
                    if fw.is_some() {
                        s.fw_last = fw;
                    }
                }
            }
        })
    };
    let started = Instant::now();
    let o = ProcessOptions { pacing: Pacing::Realtime, prefix: prefix.0.clone(), ..ProcessOptions::default() };
    let run = simulate(&sc, &LinkChoice::Process(o), None);
    let wall = started.elapsed().as_secs_f64();
    let rss_end = rss("self").unwrap();
    done.store(true, Ordering::Relaxed);
    sampler.join().unwrap();
    let s = run.expect("the soak run completes");
    let l = s.link.as_ref().expect("link statistics");
    let m = *samples.lock().unwrap();
    let unanswered = l.overruns + l.grace_overruns;
    eprintln!(
        "soak: {wall:.1} s wall for {SOAK_S} s; {} ticks, overruns {} ({:.2} %, +{} in grace), late answers {}, late starts {}",
        l.ticks,
        l.overruns,
        100.0 * l.overruns as f64 / ticks as f64,
        l.grace_overruns,
        l.late_answers,
        l.late_starts
    );
    eprintln!("soak: faults {:?}", s.faults);

    // No tick lost or counted twice.
    assert_eq!(l.ticks, ticks);
    assert_eq!(s.samples, ticks, "one trace row a tick");
    assert_eq!(l.start_lag_ns.len() as u64, ticks);
    assert_eq!(l.latency_ns.len() as u64, ticks - unanswered + l.late_answers);

    // Every fault counted.
    let f = s.faults;
    assert!(f.sensor_injected.dropped > 30_000 && f.actuator_injected.duplicated > 15_000, "{f:?}");
    host_side_counted(&f, unanswered);
    assert_eq!(f.held_ticks, u64::from(f.host_rx.missing), "every tick without a command held it");
    // The board: what it read it counted; an envelope it never read (it was
    // overrun) holds at most one drop or corruption and one copy.
    let (i, b) = (f.sensor_injected, f.board_rx);
    // (The counts travel back in the actuator frames: the last few ticks'
    // may never have reached the host, hence a slack of 4.)
    assert!(b.late == 0 && b.corrupt + b.duplicate <= i.corrupted + i.duplicated, "{f:?}");
    assert!(u64::from(b.corrupt + b.duplicate) + 2 * unanswered + 4 >= u64::from(i.corrupted + i.duplicated), "{f:?}");
    assert!(b.missing <= i.dropped + i.corrupted, "{f:?}");
    assert!(u64::from(b.missing) + unanswered + 4 >= u64::from(i.dropped + i.corrupted), "{f:?}");

    // Memory flat: past the warm-up nothing grows.
    let (k0, r0) = m.host_warm.expect("a sample after the warm-up");
    let growth = rss_end - r0;
    eprintln!(
        "soak: host RSS {:.1} MiB after {k0} ticks, {:.1} MiB at the end (growth {:.0} KiB, largest while running {:.0} KiB); firmware RSS {:?} → {:?} KiB",
        r0 as f64 / MIB as f64,
        rss_end as f64 / MIB as f64,
        growth as f64 / 1024.0,
        m.host_excess_max as f64 / 1024.0,
        m.fw_warm.map(|r| r / 1024),
        m.fw_last.map(|r| r / 1024),
    );
    assert!(
        growth.abs() <= MIB && m.host_excess_max <= MIB,
        "host RSS grew {growth} B (at most {} B meanwhile)",
        m.host_excess_max
    );
    let (fw0, fw1) = (m.fw_warm.expect("firmware sampled"), m.fw_last.expect("firmware sampled"));
    assert!((fw1 - fw0).abs() <= MIB, "firmware RSS {fw0} → {fw1} B");

    // Nothing of the run left in shared memory.
    let left = shm_files(&prefix.0);
    assert!(left.is_empty(), "left behind: {left:?}");

    // The digest.
    if unanswered == 0 {
        let inproc = simulate_inproc(&sc, None).unwrap();
        assert_eq!(s.digest, inproc.digest, "no overrun: the real-time run is the in-process one");
        assert_eq!(s.faults, inproc.faults);
    } else {
        // Overruns held commands: the run is not the in-process one, and
        // need not be. The same scenario and faults in lockstep must be.
        let mut short = sets.clone();
        short[1] = "sim.duration_s=60";
        let sc = scenario(&short);
        let inproc = simulate_inproc(&sc, None).unwrap();
        let o = ProcessOptions { pacing: Pacing::Lockstep, prefix: prefix.0.clone(), ..ProcessOptions::default() };
        let lock = simulate(&sc, &LinkChoice::Process(o), None).unwrap();
        assert_eq!(lock.digest, inproc.digest, "lockstep over iceoryx2 is the in-process run");
        assert_eq!(lock.faults, inproc.faults);
        assert_eq!((lock.samples, lock.link.as_ref().unwrap().ticks), (600_000, 600_000));
        host_side_counted(&lock.faults, 0);
        let (i, b) = (lock.faults.sensor_injected, lock.faults.board_rx);
        // Every envelope read: the board's counts are exact but for the
        // last ticks, whose counts no kept actuator frame carried back.
        assert!(b.corrupt + b.duplicate <= i.corrupted + i.duplicated, "{:?}", lock.faults);
        assert!(b.corrupt + b.duplicate + 4 >= i.corrupted + i.duplicated, "{:?}", lock.faults);
        assert!(b.missing <= i.dropped + i.corrupted && b.missing + 2 >= i.dropped + i.corrupted, "{:?}", lock.faults);
        let left = shm_files(&prefix.0);
        assert!(left.is_empty(), "left behind after lockstep: {left:?}");
    }
}
