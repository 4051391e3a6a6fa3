//! Host and firmware as two processes over iceoryx2: determinism against the
//! in-process loop, real time, process faults and recovery, isolation, and
//! the Python telemetry tap.
//!
//! The tests of this file take one lock: spinning runs must not share the two
//! cores with each other.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use host::link::{LinkChoice, Pacing, ProcessOptions};
use host::sim::{simulate, simulate_inproc};
use ipc::WaitMode;
use tests::{alive, binary, pids_with, scenario, serial, signal, wait_for_trace, Prefix};

/// A process link with this test's prefix, pacing and wait (the timing
/// rules are the scenario's).
fn opts(prefix: &Prefix, pacing: Pacing, wait: WaitMode) -> ProcessOptions {
    ProcessOptions { pacing, wait, prefix: prefix.0.clone(), ..ProcessOptions::default() }
}

#[test]
fn lockstep_over_iceoryx2_equals_inproc_bit_for_bit_for_every_law() {
    let _g = serial();
    let prefix = Prefix::unique();
    for law in ["off", "velocity", "delayed-displacement"] {
        let law_set = format!("controller.law={law}");
        let sc = scenario(&["force.b7=1.87e16", "sim.duration_s=0.3", &law_set]);
        let inproc = simulate_inproc(&sc, None).unwrap();
        let ipc = simulate(&sc, &LinkChoice::Process(opts(&prefix, Pacing::Lockstep, WaitMode::Poll)), None).unwrap();
        assert_eq!(inproc.digest, ipc.digest, "{law}");
        let stats = ipc.link.unwrap();
        assert_eq!(stats.ticks, 3000);
        assert_eq!(stats.latency_ns.len(), 3000);
    }
    // Without the actuator's delay the period needs the answer: nothing is
    // sampled or sent ahead, and the run is the same too.
    let sc = scenario(&["sim.duration_s=0.1", "controller.law=velocity", "actuator.delay_samples=0"]);
    let inproc = simulate_inproc(&sc, None).unwrap();
    let ipc = simulate(&sc, &LinkChoice::Process(opts(&prefix, Pacing::Lockstep, WaitMode::Poll)), None).unwrap();
    assert_eq!(inproc.digest, ipc.digest, "no actuator delay");
    assert_eq!(ipc.link.unwrap().ticks, 1000);
    // The event and hybrid waits change how the ends wait, not what they compute.
    let sc = scenario(&["sim.duration_s=0.05", "controller.law=velocity"]);
    let inproc = simulate_inproc(&sc, None).unwrap();
    for wait in [WaitMode::Event, WaitMode::Hybrid] {
        let ipc = simulate(&sc, &LinkChoice::Process(opts(&prefix, Pacing::Lockstep, wait)), None).unwrap();
        assert_eq!(inproc.digest, ipc.digest, "{wait:?} wait");
    }
}

#[test]
fn both_process_endpoints_keep_the_transport_contract() {
    let _g = serial();
    let prefix = Prefix::unique();
    for endpoint in [host::link::EndpointKind::Iceoryx2, host::link::EndpointKind::Uds] {
        tests::assert_transport_contract(&format!("{endpoint:?}"), 0.1, |sc| {
            let o = ProcessOptions { endpoint, ..opts(&prefix, Pacing::Lockstep, WaitMode::Poll) };
            simulate(sc, &LinkChoice::Process(o), None).expect("process run")
        });
    }
}

#[test]
fn the_socket_transport_gives_the_same_run_with_every_wait() {
    let _g = serial();
    let prefix = Prefix::unique();
    let sc = scenario(&["sim.duration_s=0.05", "controller.law=velocity", "fault.actuator_drop=0.01"]);
    let inproc = simulate_inproc(&sc, None).unwrap();
    for wait in [WaitMode::Poll, WaitMode::Event, WaitMode::Hybrid] {
        let o = ProcessOptions { endpoint: host::link::EndpointKind::Uds, ..opts(&prefix, Pacing::Lockstep, wait) };
        let uds = simulate(&sc, &LinkChoice::Process(o), None).unwrap();
        assert_eq!((uds.digest, uds.faults), (inproc.digest.clone(), inproc.faults), "{wait:?}");
        assert_eq!(uds.link_name, "uds");
    }
}

/// Lockstep round trips of 2,000 ticks with `wait`.
fn lockstep_round_trips(prefix: &Prefix, wait: WaitMode) -> host::link::Samples {
    let sc = scenario(&["sim.duration_s=0.2", "controller.law=velocity"]);
    simulate(&sc, &LinkChoice::Process(opts(prefix, Pacing::Lockstep, wait)), None).unwrap().link.unwrap().latency_ns
}

#[test]
fn the_hybrid_wait_answers_at_polling_speed_where_the_event_wait_does_not() {
    let _g = serial();
    let prefix = Prefix::unique();
    let p50 = |wait| lockstep_round_trips(&prefix, wait).percentile_us(50.0);
    let (poll, hybrid, event) = (p50(WaitMode::Poll), p50(WaitMode::Hybrid), p50(WaitMode::Event));
    eprintln!("lockstep round trip p50: poll {poll:.2} µs, hybrid {hybrid:.2} µs, event {event:.2} µs");
    // Not a wall-clock budget: an order between two ways of waiting in the
    // same run. The hybrid wait catches the answer spinning (and pays one
    // notify per frame); the event wait sleeps and is woken.
    assert!(hybrid < event / 2.0, "hybrid {hybrid} µs, event {event} µs");
}

#[test]
fn realtime_runs_report_their_timing_and_reproduce_lockstep_without_overruns() {
    let _g = serial();
    let prefix = Prefix::unique();
    // A 2 s run at 10 kHz on the pinned cores: its distribution, for the record.
    let sc = scenario(&[
        "sim.duration_s=2",
        "controller.law=velocity",
        "link.max_overruns=20000",
        "link.watchdog_periods=20000",
    ]);
    let run = simulate(&sc, &LinkChoice::Process(opts(&prefix, Pacing::Realtime, WaitMode::Poll)), None).unwrap();
    let s = run.link.unwrap();
    let p = |q| s.latency_ns.percentile_us(q);
    eprintln!(
        "realtime 10 kHz, 20,000 ticks: overruns {} (+{} in the grace period), latency p50 {:.2} µs, p99 {:.2} µs, p99.9 {:.2} µs, max {:.0} µs",
        s.overruns,
        s.grace_overruns,
        p(50.0),
        p(99.0),
        p(99.9),
        p(100.0)
    );
    assert_eq!(s.ticks, 20_000);
    // Every tick was answered in time or counted as an overrun; the latency
    // sample also holds the late answers, timed when they arrived.
    assert_eq!(
        s.latency_ns.len() as u64 - s.late_answers + s.overruns + s.grace_overruns,
        20_000,
        "every tick accounted for"
    );
    // Short runs until one has no overrun (this VM steals its vCPUs for
    // milliseconds at a time): that one must equal lockstep bit for bit.
    let short = scenario(&["sim.duration_s=0.02", "controller.law=velocity", "link.response_budget=0.9"]);
    let lockstep = simulate_inproc(&short, None).unwrap().digest;
    let mut clean = None;
    for _ in 0..20 {
        let r = simulate(&short, &LinkChoice::Process(opts(&prefix, Pacing::Realtime, WaitMode::Poll)), None).unwrap();
        let st = r.link.unwrap();
        if st.overruns + st.grace_overruns == 0 {
            clean = Some(r.digest);
            break;
        }
        assert_ne!(r.digest, lockstep, "overruns hold commands: the digest must show it");
    }
    assert_eq!(clean.expect("one of 20 short runs without overruns"), lockstep);
}

/// Starts `mill-host simulate --link ipc` as a child and waits for its firmware.
/// The child is returned to the caller, who waits on it.
#[allow(clippy::zombie_processes)]
fn start_host(prefix: &Prefix, run_id: &str, out: &std::path::Path, extra: &[&str]) -> (std::process::Child, u32) {
    let mut cmd = Command::new(binary("mill-host"));
    cmd.arg("simulate");
    if !extra.contains(&"--link") {
        cmd.args(["--link", "ipc"]);
    }
    cmd.args(["--ipc-prefix", &prefix.0, "--run-id", run_id])
        .args(["--out", out.to_str().unwrap(), "--set", "sim.duration_s=60"])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().unwrap();
    let started = Instant::now();
    loop {
        if let Some(&pid) = pids_with(&["mill-firmware", run_id]).first() {
            // Mid-run: rows written (64 KiB, a few hundred of the 600,000).
            assert!(wait_for_trace(out, child.id(), 64 << 10, Duration::from_secs(30)), "the run never wrote rows");
            return (child, pid);
        }
        if started.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the firmware never started");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_killed_firmware_is_noticed_named_and_an_immediate_rerun_works() {
    let _g = serial();
    let prefix = Prefix::unique();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trace.csv");
    let (child, fw) = start_host(&prefix, "killed", &out, &[]);
    let killed = Instant::now();
    signal(fw, libc::SIGKILL);
    let result = child.wait_with_output().unwrap();
    let noticed = killed.elapsed();
    let err = String::from_utf8_lossy(&result.stderr);
    eprintln!("noticed after {noticed:?}: {err}");
    assert_eq!(result.status.code(), Some(3), "{err}");
    assert!(err.contains(&format!("mill-firmware (pid {fw})")), "{err}");
    assert!(noticed < Duration::from_secs(2), "{noticed:?}");
    assert!(!out.exists() && dir.path().join("trace.incomplete.csv").exists(), "partial trace kept and marked");
    // The dead node's resources are cleaned by the next run, which just works.
    let sc = scenario(&["sim.duration_s=0.05"]);
    simulate(&sc, &LinkChoice::Process(opts(&prefix, Pacing::Lockstep, WaitMode::Poll)), None).unwrap();
}

#[test]
fn a_hung_firmware_is_noticed_within_the_lockstep_timeout() {
    let _g = serial();
    let prefix = Prefix::unique();
    let dir = tempfile::tempdir().unwrap();
    let (child, fw) = start_host(&prefix, "hung", &dir.path().join("t.csv"), &["--set", "link.timeout_s=1"]);
    let stopped = Instant::now();
    signal(fw, libc::SIGSTOP);
    let result = child.wait_with_output().unwrap();
    let noticed = stopped.elapsed();
    let err = String::from_utf8_lossy(&result.stderr);
    eprintln!("noticed after {noticed:?}: {err}");
    assert_eq!(result.status.code(), Some(3), "{err}");
    assert!(err.contains("did not answer") && err.contains(&format!("pid {fw}")), "{err}");
    assert!(noticed < Duration::from_secs(3));
    signal(fw, libc::SIGCONT);
    let t = Instant::now();
    while alive(fw) && t.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!alive(fw), "the host killed and reaped its hung firmware");
}

#[test]
fn the_firmware_goes_safe_and_exits_when_the_host_disappears() {
    let _g = serial();
    let prefix = Prefix::unique();
    let dir = tempfile::tempdir().unwrap();
    let (child, fw) = start_host(&prefix, "orphan", &dir.path().join("t.csv"), &[]);
    let t = Instant::now();
    signal(child.id(), libc::SIGKILL);
    let _ = child.wait_with_output(); // returns when the firmware, holding the stderr pipe too, is gone
    while alive(fw) && t.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(10));
    }
    eprintln!("firmware gone {:?} after its host", t.elapsed());
    assert!(!alive(fw), "the orphaned firmware must exit");
    // And the next run cleans up after both and works.
    let sc = scenario(&["sim.duration_s=0.05"]);
    simulate(&sc, &LinkChoice::Process(opts(&prefix, Pacing::Lockstep, WaitMode::Poll)), None).unwrap();
}

#[test]
fn ctrl_c_stops_the_run_cleanly_with_the_partial_trace_flushed_and_marked() {
    let _g = serial();
    let prefix = Prefix::unique();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trace.csv");
    let (child, fw) = start_host(&prefix, "interrupted", &out, &[]);
    signal(child.id(), libc::SIGINT);
    let result = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted at t = "), "{err}");
    assert!(!out.exists());
    let partial = std::fs::read_to_string(dir.path().join("trace.incomplete.csv")).unwrap();
    assert!(partial.lines().count() > 100 && partial.ends_with('\n'), "flushed, whole rows");
    assert!(!alive(fw), "the firmware was stopped and reaped");
}

#[test]
fn ctrl_c_while_blocking_on_events_is_an_interrupt_not_a_firmware_failure() {
    let _g = serial();
    let prefix = Prefix::unique();
    for wait in ["event", "hybrid"] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("trace.csv");
        let (child, fw) = start_host(&prefix, &format!("sigint-{wait}"), &out, &["--wait", wait]);
        signal(child.id(), libc::SIGINT);
        let result = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&result.stderr);
        assert_eq!(result.status.code(), Some(130), "{wait}: {err}");
        assert!(err.contains("interrupted at t = ") && !err.contains("InterruptSignal"), "{wait}: {err}");
        assert!(dir.path().join("trace.incomplete.csv").exists(), "{wait}");
        assert!(!alive(fw), "{wait}: the firmware was stopped and reaped");
    }
}

#[test]
fn a_stopped_and_continued_run_goes_on() {
    // Ctrl-Z and `fg` stop the whole process group: the time neither
    // process ran is nobody's silence. A debugger on the host stops it
    // alone: the firmware waits for it, however long.
    let _g = serial();
    let prefix = Prefix::unique();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trace.csv");
    for (wait, whole_group) in [("poll", true), ("event", true), ("poll", false)] {
        let mut cmd = Command::new(binary("mill-host"));
        let run_id = format!("stopped-{wait}-{whole_group}");
        cmd.args(["simulate", "--link", "ipc", "--ipc-prefix", &prefix.0, "--run-id", &run_id])
            .args(["--out", out.to_str().unwrap(), "--wait", wait, "--set", "sim.duration_s=10"])
            .args(["--set", "link.timeout_s=1", "--no-pin"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let child = cmd.spawn().unwrap();
        // The group (the host leads it), or the host alone.
        let target = if whole_group { -(child.id() as i32) } else { child.id() as i32 };
        // Stopped mid-run: once rows are written (16 KiB of 100,000 rows).
        assert!(wait_for_trace(&out, child.id(), 16 << 10, Duration::from_secs(30)), "{run_id}: no rows written");
        // SAFETY: kill(2) on the process (group) we made; no memory involved.
        unsafe { libc::kill(target, libc::SIGSTOP) };
        // Longer than both timeouts (the firmware's is 2 s).
        std::thread::sleep(Duration::from_millis(2500));
        // SAFETY: as above.
        unsafe { libc::kill(target, libc::SIGCONT) };
        let result = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&result.stderr);
        assert_eq!(result.status.code(), Some(0), "{run_id}: {err}");
        assert!(out.exists(), "{run_id}");
    }
}

#[test]
fn process_names_are_checked_before_any_resource_is_made() {
    let _g = serial();
    let prefix = Prefix::unique();
    let run = |args: &[&str]| {
        let out = Command::new(binary("mill-host"))
            .args(["simulate", "--link", "ipc", "--set", "sim.duration_s=0.01"])
            .args(args)
            .output()
            .unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    for (args, says) in [
        (vec!["--ipc-prefix", ""], "--ipc-prefix \"\": use 1 to 32"),
        (vec!["--ipc-prefix", "../etc/x"], "--ipc-prefix \"../etc/x\""),
        (vec!["--ipc-prefix", &prefix.0, "--run-id", "a/b"], "--run-id \"a/b\": use"),
    ] {
        let (code, err) = run(&args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(says) && err.lines().count() == 1, "{args:?}: {err}");
    }
    let long = "r".repeat(200);
    let (code, err) = run(&["--ipc-prefix", &prefix.0, "--run-id", &long]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains('…') && err.len() < 200, "long values are cut: {err}");
    // A run id a live run uses.
    let dir = tempfile::tempdir().unwrap();
    let (child, _fw) = start_host(&prefix, "taken", &dir.path().join("t.csv"), &[]);
    let (code, err) = run(&["--ipc-prefix", &prefix.0, "--run-id", "taken"]);
    signal(child.id(), libc::SIGINT);
    let _ = child.wait_with_output();
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("a live run uses it"), "{err}");
}

#[test]
fn a_killed_firmware_over_the_socket_is_named_with_its_pid() {
    let _g = serial();
    let prefix = Prefix::unique();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trace.csv");
    let (child, fw) = start_host(&prefix, "uds-killed", &out, &["--link", "uds"]);
    signal(fw, libc::SIGKILL);
    let result = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(3), "{err}");
    assert!(err.contains(&format!("mill-firmware (pid {fw})")), "{err}");
    assert!(dir.path().join("trace.incomplete.csv").exists());
}

#[test]
fn two_runs_at_once_do_not_interfere() {
    let _g = serial();
    let prefix = Prefix::unique();
    let a = scenario(&["sim.duration_s=0.1", "controller.law=velocity"]);
    let b = scenario(&["sim.duration_s=0.1", "controller.law=delayed-displacement", "force.b7=1.87e16"]);
    let (da, db) = (simulate_inproc(&a, None).unwrap().digest, simulate_inproc(&b, None).unwrap().digest);
    // Four processes on two cores: the event wait, unpinned.
    let o = || ProcessOptions { pin: false, ..opts(&prefix, Pacing::Lockstep, WaitMode::Event) };
    let (ra, rb) = std::thread::scope(|s| {
        let ta = s.spawn(|| simulate(&a, &LinkChoice::Process(o()), None).map(|r| r.digest));
        let tb = s.spawn(|| simulate(&b, &LinkChoice::Process(o()), None).map(|r| r.digest));
        (ta.join().unwrap(), tb.join().unwrap())
    });
    assert_eq!(ra.unwrap(), da);
    assert_eq!(rb.unwrap(), db);
}

#[test]
fn the_python_tap_receives_live_samples() {
    let _g = serial();
    if !tests::python_iceoryx2_or_skip() {
        return;
    }
    let prefix = Prefix::unique();
    let tap_script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/telemetry_tap.py");
    let tap = Command::new("python3")
        .arg(&tap_script)
        .args(["--prefix", &prefix.0, "--run-id", "tapped", "--samples", "20", "--timeout", "20"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let host = Command::new(binary("mill-host"))
        .args(["simulate", "--link", "ipc", "--pacing", "realtime", "--ipc-prefix", &prefix.0, "--run-id", "tapped"])
        .args([
            "--set",
            "sim.duration_s=5",
            "--set",
            "link.max_overruns=1000000",
            "--set",
            "link.watchdog_periods=100000",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let tapped = tap.wait_with_output().unwrap();
    let ran = host.wait_with_output().unwrap();
    let lines = String::from_utf8_lossy(&tapped.stdout);
    eprintln!("tap: {}", lines.lines().take(3).collect::<Vec<_>>().join(" | "));
    assert!(tapped.status.success(), "tap: {}", String::from_utf8_lossy(&tapped.stderr));
    assert!(lines.lines().count() >= 20);
    assert!(ran.status.success(), "host: {}", String::from_utf8_lossy(&ran.stderr));
}
