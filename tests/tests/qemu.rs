//! The board image `mill-board` in the loop: under QEMU on its `:tt`
//! (`--link qemu`), and on its emulated USART1 through a pty
//! (`--link serial`). Bit for bit against the in-process loop, the board's
//! instruction budgets on Thumb-2, and the faults: a killed, hung or
//! interrupted QEMU, a wrong image, a refused handshake.
//!
//! Skipped with a message when `qemu-system-arm` or the thumb target is
//! missing, unless `MILL_REQUIRE_QEMU` is set (then they fail). The tests
//! take one lock: QEMU and the host each want a core.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use host::link::{Cause, LinkChoice, SerialOptions};
use host::scenario::LinkTiming;
use host::scenario::Scenario;
use host::sim::{simulate, simulate_inproc};
use tests::laws::LawFile;
use tests::{alive, binary, children_of, qemu_or_skip, scenario, serial, signal, wait_for_trace};

fn over_qemu(sc: &Scenario) -> host::sim::RunSummary {
    simulate(sc, &LinkChoice::Qemu, None).expect("run over qemu")
}

#[test]
fn the_board_image_under_qemu_keeps_the_transport_contract() {
    let _g = serial();
    if !qemu_or_skip() {
        return;
    }
    tests::assert_transport_contract("qemu", 0.05, over_qemu);
}

/// p50, p99 and max of `s`.
fn quantiles(s: &[u32]) -> [u32; 3] {
    let mut s = s.to_vec();
    s.sort_unstable();
    let q = |p: f64| s[((s.len() - 1) as f64 * p).round() as usize];
    [q(0.5), q(0.99), s[s.len() - 1]]
}

#[test]
fn thumb2_budgets_hold_and_the_counts_are_deterministic() {
    let _g = serial();
    if !qemu_or_skip() {
        return;
    }
    // The laws as data at the board's capacity, as a user gives them: law
    // files (16 states on 4 inputs; 8 sections, and 4 for the cost of one).
    let (states, sections, half) = (LawFile::states_at_capacity(), LawFile::sections(8), LawFile::sections(4));
    let laws = [
        ("velocity", "controller.law=velocity".to_string()),
        ("delayed-displacement", "controller.law=delayed-displacement".to_string()),
        ("lti, 16 states, 4 inputs", states.set()),
        ("lti, 8 sections", sections.set()),
        ("lti, 4 sections", half.set()),
    ];
    let mut p50 = std::collections::HashMap::new();
    for ((law, law_set), faults) in laws.iter().flat_map(|l| [(l, false), (l, true)]) {
        // The chatter detector on: its worst case (it filters every tick).
        let mut sets = vec!["force.b7=1.87e16", "controller.detect=on"];
        // Every frame fault: ticks that bring 0, 2, 3 or 4 sensor frames,
        // copies and damaged ones (the receiver's checks are the tick's).
        if faults {
            sets.extend_from_slice(tests::ALL_FRAME_FAULTS);
            sets.push("sim.duration_s=0.1");
        } else {
            sets.push("sim.duration_s=0.2");
        }
        sets.push(law_set);
        let law = if faults { format!("{law}, every frame fault") } else { law.to_string() };
        let sc = scenario(&sets);
        let runs: Vec<_> = (0..2).map(|_| over_qemu(&sc).link.expect("board statistics")).collect();
        let (a, b) = (&runs[0], &runs[1]);
        assert_eq!(a.board_instructions.len(), if faults { 1000 } else { 2000 }, "{law}");
        assert_eq!(a.board_instructions, b.board_instructions, "{law}: two runs, tick for tick");
        assert_eq!(a.board_handling, b.board_handling, "{law}: whole records, tick for tick");
        let ins = quantiles(&a.board_instructions);
        let rec = quantiles(&a.board_handling);
        eprintln!(
            "{law}: controller tick p50 {} p99 {} max {} instructions; whole record p50 {} p99 {} max {}",
            ins[0], ins[1], ins[2], rec[0], rec[1], rec[2]
        );
        // The budget of tests/tests/timing.rs: a quarter of the 16,800-cycle tick.
        assert!(ins[2] <= 4200, "{law}: controller tick max {} > 4,200", ins[2]);
        assert!(ins[0] > 100, "{law}: counted");
        p50.insert(law, ins[0]);
    }
    // A section's cost: the difference of 8 and 4 sections, the rest of the
    // tick the same (docs/performance.md compares it with CMSIS-DSP's).
    let (eight, four) = (p50["lti, 8 sections"], p50["lti, 4 sections"]);
    assert!(eight > four, "8 sections cost more than 4: {eight} against {four}");
    eprintln!("a section: {:.2} instructions (p50 of 8 sections {eight}, of 4 {four})", f64::from(eight - four) / 4.0);
}

/// `mill-host simulate --link qemu` of 60 s as a child, once its QEMU runs:
/// the host, QEMU's pid, the trace's folder.
#[allow(clippy::zombie_processes)]
fn start_host(extra: &[&str]) -> (Child, u32, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(binary("mill-host"))
        .args(["simulate", "--link", "qemu", "--set", "sim.duration_s=60", "--out"])
        .arg(dir.path().join("trace.csv"))
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    loop {
        if let Some(&pid) = children_of(child.id(), "qemu-system-arm").first() {
            // Mid-run: rows written (64 KiB, a few hundred of the 600,000).
            let out = dir.path().join("trace.csv");
            assert!(wait_for_trace(&out, child.id(), 64 << 10, Duration::from_secs(60)), "the run never wrote rows");
            return (child, pid, dir);
        }
        if started.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("QEMU never started");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_killed_qemu_is_noticed_named_and_the_trace_kept() {
    let _g = serial();
    if !qemu_or_skip() {
        return;
    }
    let (host, qemu, dir) = start_host(&[]);
    let killed = Instant::now();
    signal(qemu, libc::SIGKILL);
    let out = host.wait_with_output().unwrap();
    let noticed = killed.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("noticed after {noticed:?}: {err}");
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains(&format!("qemu-system-arm (pid {qemu}) exited: signal: 9")), "{err}");
    assert!(noticed < Duration::from_secs(3), "{noticed:?}");
    assert!(dir.path().join("trace.incomplete.csv").exists() && !dir.path().join("trace.csv").exists());
    assert!(!alive(qemu), "no QEMU left");
}

#[test]
fn a_hung_qemu_is_named_killed_and_reaped() {
    let _g = serial();
    if !qemu_or_skip() {
        return;
    }
    let (host, qemu, dir) = start_host(&["--set", "link.timeout_s=1"]);
    // A stopped QEMU answers nothing: hung, as far as the host can tell.
    signal(qemu, libc::SIGSTOP);
    let out = host.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains(&format!("qemu-system-arm (pid {qemu}) did not answer tick")), "{err}");
    assert!(err.contains("within 1 s (hung or silent)"), "{err}");
    assert!(dir.path().join("trace.incomplete.csv").exists());
    assert!(!alive(qemu), "the hung QEMU killed and reaped");
}

#[test]
fn ctrl_c_stops_a_qemu_run_cleanly() {
    let _g = serial();
    if !qemu_or_skip() {
        return;
    }
    let (host, qemu, dir) = start_host(&[]);
    let pid = host.id();
    signal(pid, libc::SIGINT);
    let out = host.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted at t = "), "{err}");
    assert!(dir.path().join("trace.incomplete.csv").exists());
    assert!(!alive(qemu), "QEMU stopped and reaped");
}

#[test]
fn a_wrong_image_or_a_failing_one_is_reported_as_such() {
    let _g = serial();
    if !qemu_or_skip() {
        return;
    }
    let simulate = |env: (&str, &str)| {
        let out = Command::new(binary("mill-host"))
            .args(["simulate", "--link", "qemu", "--set", "sim.duration_s=0.01"])
            .env(env.0, env.1)
            .output()
            .unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).to_string())
    };
    // Not an image at all: the user's to fix, before QEMU starts.
    let (code, err) = simulate(("MILL_BOARD_IMAGE", "/etc/hostname"));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("MILL_BOARD_IMAGE=/etc/hostname: not a board image"), "{err}");
    // The image fails at start (its `panic` word): the board's failure, named.
    let (code, err) = simulate(("MILL_BOARD_APPEND", "panic"));
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("qemu-system-arm (pid ") && err.contains("exit status: 101 (the image panicked)"), "{err}");
    assert!(err.contains("panicked at"), "what the image said: {err}");
}

#[test]
fn a_qemu_that_never_answers_the_hello_is_named_and_nothing_is_left_behind() {
    let _g = serial();
    if !qemu_or_skip() {
        return;
    }
    // A "QEMU" that starts and says nothing: a shell and its sleep, whose
    // pids it writes down.
    let dir = tempfile::tempdir().unwrap();
    let pids = dir.path().join("pids");
    let script = dir.path().join("silent-qemu");
    std::fs::write(&script, format!("#!/bin/sh\nsleep 60 &\necho $$ $! > {}\nwait\n", pids.display())).unwrap();
    std::fs::set_permissions(&script, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let image = host::link::qemu::board_image().expect("board image");
    let started = Instant::now();
    let out = Command::new(binary("mill-host"))
        .args(["simulate", "--link", "qemu", "--set", "sim.duration_s=0.01", "--out"])
        .arg(dir.path().join("trace.csv"))
        .env("MILL_QEMU", &script)
        .env("MILL_BOARD_IMAGE", &image)
        .output()
        .unwrap();
    let took = started.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    // max(link.timeout_s, 10 s): the handshake allows for a slow start.
    assert!(err.contains("did not answer the Hello within 10 s"), "{err}");
    assert!(err.contains(&format!("{} (pid ", host::link::qemu::QEMU)), "{err}");
    assert!(took < Duration::from_secs(20), "{took:?}");
    let pids: Vec<u32> =
        std::fs::read_to_string(&pids).unwrap().split_whitespace().map(|p| p.parse().unwrap()).collect();
    assert_eq!(pids.len(), 2);
    for pid in pids {
        assert!(!alive(pid), "pid {pid} of the silent QEMU left behind");
    }
    assert!(!dir.path().join("trace.csv").exists(), "no trace of a run that never started");
}

#[test]
fn a_missing_qemu_is_exit_2_with_the_install_hint() {
    // Needs no QEMU: the point is its absence.
    let out = Command::new(binary("mill-host"))
        .args(["simulate", "--link", "qemu", "--set", "sim.duration_s=0.01"])
        .env("MILL_QEMU", "/nonexistent/qemu-system-arm")
        .env("MILL_BOARD_IMAGE", binary("mill-host"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    // The image is checked first: mill-host itself is not an ARM image.
    assert!(err.contains("not for 32-bit ARM"), "{err}");
    let out = Command::new(binary("mill-host"))
        .args(["simulate", "--link", "qemu", "--set", "sim.duration_s=0.01"])
        .env("MILL_QEMU", "/nonexistent/qemu-system-arm")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    if err.contains("thumbv7em-none-eabihf") {
        // No image and no target to build it: that hint instead.
        assert!(err.contains("rustup target add thumbv7em-none-eabihf"), "{err}");
    } else {
        assert!(err.contains("apt-get install qemu-system-arm"), "{err}");
    }
    assert_eq!(out.status.code(), Some(2), "{err}");
    // Realtime pacing is refused on the board's virtual clock.
    let out = Command::new(binary("mill-host")).args(["simulate", "--link", "qemu", "--pacing", "realtime"]).output();
    let out = out.unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("virtual time"), "{err}");
}

#[test]
fn a_refused_handshake_names_the_key_and_is_the_users_to_fix() {
    let _g = serial();
    if !qemu_or_skip() {
        return;
    }
    // The host's design never sends a configuration the law refuses; a
    // configuration made by hand can be, and the board says which key.
    let mut config = firmware::fixture::board_config(shared::control::LawKind::Velocity);
    if let shared::control::LawParams::Velocity(v) = &mut config.law.law {
        v.observer_gains = [3.0, 0.1];
    }
    let e = match host::link::qemu::start(&config, 10, &LinkTiming::default()) {
        Ok(_) => panic!("the board accepted an unstable observer"),
        Err(e) => e,
    };
    assert_eq!(e.cause, Cause::Input, "{}", e.message);
    assert!(
        e.message.contains(
            "refused the configuration: controller.observer_hz: gives observer gains outside the stable range"
        ),
        "{}",
        e.message
    );
    assert!(e.message.starts_with("qemu-system-arm (pid "), "{}", e.message);
}

/// QEMU running the image on USART1 (`-serial pty`, image word `serial`),
/// killed on drop.
struct SerialQemu {
    child: Child,
    pty: PathBuf,
}

impl SerialQemu {
    fn start() -> Self {
        let image = host::link::qemu::board_image().expect("board image");
        let (child, pty) = host::link::qemu::spawn_usart(&image, "quiet").expect("QEMU on the USART");
        Self { child, pty }
    }

    /// QEMU's exit code, within `timeout`.
    fn exit_code(&mut self, timeout: Duration) -> Option<i32> {
        let until = Instant::now() + timeout;
        while Instant::now() < until {
            if let Ok(Some(st)) = self.child.try_wait() {
                return st.code();
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }
}

impl Drop for SerialQemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn the_serial_transport_over_the_emulated_usart_equals_in_process() {
    let _g = serial();
    if !qemu_or_skip() {
        return;
    }
    // The USART through a pty takes ~1 ms a tick: 200 ticks.
    let sc = scenario(&["force.b7=1.87e16", "sim.duration_s=0.02", "controller.law=velocity"]);
    let mut board = SerialQemu::start();
    let kind = LinkChoice::Serial(SerialOptions { device: board.pty.clone(), baud: 115_200 });
    let run = simulate(&sc, &kind, None).expect("run over the pty");
    let inproc = simulate_inproc(&sc, None).unwrap();
    assert_eq!(run.digest, inproc.digest);
    assert_eq!(run.faults, inproc.faults);
    assert_eq!(run.link_name, "serial");
    let stats = run.link.unwrap();
    assert_eq!(stats.board_instructions.len(), 200, "every tick answered and counted");
    eprintln!(
        "serial over QEMU's USART1 pty: {:.0} µs per tick ({} ticks)",
        1e6 * run.loop_s / run.samples as f64,
        run.samples
    );
    assert_eq!(board.exit_code(Duration::from_secs(5)), Some(0), "Stop ends the image");
    drop(board);
    // The frame faults act on this link as over iceoryx2, with the same counts.
    let sets = [&["force.b7=1.87e16", "sim.duration_s=0.02"], tests::ALL_FRAME_FAULTS].concat();
    let sc = scenario(&sets);
    let board = SerialQemu::start();
    let kind = LinkChoice::Serial(SerialOptions { device: board.pty.clone(), baud: 115_200 });
    let run = simulate(&sc, &kind, None).expect("run over the pty, frame faults");
    let inproc = simulate_inproc(&sc, None).unwrap();
    assert_eq!(run.digest, inproc.digest, "frame faults over the pty");
    assert_eq!(run.faults, inproc.faults, "frame fault counts over the pty");
    assert_eq!(run.samples, inproc.samples);
    assert_ne!(inproc.faults, host::sim::FaultStats::default(), "some fault happened in 200 ticks");
}

/// A pty pair of this process: the host opens the slave's path; the master
/// is relayed to the board's line, damaging bytes on the way.
struct Pty {
    master: std::fs::File,
    /// Held open so that the master never sees a hang-up between opens.
    _slave: std::fs::File,
    path: PathBuf,
}

fn raw(fd: i32) {
    // SAFETY: termios calls on an open descriptor, on a struct they fill.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        libc::tcgetattr(fd, &mut t);
        libc::cfmakeraw(&mut t);
        libc::tcsetattr(fd, libc::TCSANOW, &t);
    }
}

fn openpty() -> Pty {
    use std::os::fd::FromRawFd;
    let (mut m, mut s) = (0, 0);
    // SAFETY: openpty fills two descriptors; no name, termios or size given.
    let r = unsafe { libc::openpty(&mut m, &mut s, std::ptr::null_mut(), std::ptr::null(), std::ptr::null()) };
    assert_eq!(r, 0, "openpty");
    // Raw at once: no echo of the relayed bytes back to the board.
    raw(s);
    // SAFETY: ttyname of an open tty returns a static NUL-terminated string.
    let path = unsafe { std::ffi::CStr::from_ptr(libc::ttyname(s)) }.to_string_lossy().to_string();
    // SAFETY: both descriptors are ours alone from here on.
    let (master, slave) = unsafe { (std::fs::File::from_raw_fd(m), std::fs::File::from_raw_fd(s)) };
    Pty { master, _slave: slave, path: PathBuf::from(path) }
}

#[test]
fn a_lossy_serial_line_counts_corrupt_and_missing_frames_and_the_run_goes_on() {
    use std::io::Write;
    use std::os::fd::AsRawFd;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let _g = serial();
    if !qemu_or_skip() {
        return;
    }
    let board = SerialQemu::start();
    let mut line = std::fs::OpenOptions::new().read(true).write(true).open(&board.pty).unwrap();
    raw(line.as_raw_fd());
    let pty = openpty();
    let mut host_end = pty.master.try_clone().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let done = Arc::clone(&stop);
    // The line: bytes both ways, a flipped byte now and then, a lost one
    // (after the handshake's first few hundred bytes: records carry no
    // checksum of their own, only the frames inside them do).
    let relay = std::thread::spawn(move || {
        let (mut to_board, mut to_host) = (0u64, 0u64);
        let mut b = [0u8; 512];
        while !done.load(Ordering::Relaxed) {
            let mut p = [
                libc::pollfd { fd: host_end.as_raw_fd(), events: libc::POLLIN, revents: 0 },
                libc::pollfd { fd: line.as_raw_fd(), events: libc::POLLIN, revents: 0 },
            ];
            // SAFETY: two valid pollfds.
            unsafe { libc::poll(p.as_mut_ptr(), 2, 10) };
            if p[0].revents & libc::POLLIN != 0 {
                let Ok(n) = host_end.read(&mut b) else { break };
                let mut out = Vec::with_capacity(n);
                for &x in &b[..n] {
                    to_board += 1;
                    match to_board {
                        // Only once the board has answered: a Hello sent again
                        // while a slow emulator boots must not be the one damaged.
                        i if to_host > 500 && i % 1499 == 0 => out.push(x ^ 0x5A),
                        _ => out.push(x),
                    }
                }
                let _ = line.write_all(&out);
            }
            if p[1].revents & libc::POLLIN != 0 {
                let Ok(n) = line.read(&mut b) else { break };
                let mut out = Vec::with_capacity(n);
                for &x in &b[..n] {
                    to_host += 1;
                    match to_host {
                        i if i > 500 && i % 701 == 0 => out.push(x ^ 0x5A),
                        i if i > 500 && i % 1999 == 0 => {}
                        _ => out.push(x),
                    }
                }
                let _ = host_end.write_all(&out);
            }
        }
    });
    let sc = scenario(&["force.b7=1.87e16", "sim.duration_s=0.05", "controller.law=velocity"]);
    let kind = LinkChoice::Serial(SerialOptions { device: pty.path.clone(), baud: 115_200 });
    let started = Instant::now();
    let run = simulate(&sc, &kind, None).expect("the run goes on over a lossy line");
    stop.store(true, Ordering::Relaxed);
    relay.join().unwrap();
    let f = run.faults;
    eprintln!(
        "lossy line, {} ticks in {:.1} s: host found {:?}, board found {:?}",
        run.samples,
        started.elapsed().as_secs_f64(),
        f.host_rx,
        f.board_rx
    );
    assert_eq!(run.samples, 500);
    assert!(f.host_rx.corrupt > 0, "damaged answers counted corrupt: {:?}", f.host_rx);
    assert!(f.host_rx.missing > 0, "lost answers counted missing: {:?}", f.host_rx);
    assert!(f.board_rx.missing + f.board_rx.corrupt > 0, "damaged ticks seen by the board: {:?}", f.board_rx);
    assert_ne!(run.digest, simulate_inproc(&sc, None).unwrap().digest, "the damage shows in the trace");
}
