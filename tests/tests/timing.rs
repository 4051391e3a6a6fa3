//! Timing: deterministic cycle budgets by instruction count (callgrind), the
//! real-time budget of a pinned 10 kHz run, and no allocation in a tick.
//!
//! `cargo test --release -p tests --test timing`. The tests of this file take
//! one lock: the counting allocator and the pinned runs must be alone.
//!
//! ## Budgets, and where they come from
//!
//! The board is a Cortex-M4F at 168 MHz. At 10 kHz a tick is 100 µs, 16,800
//! cycles, and the M4 retires about one instruction per cycle on this code
//! (single-precision FPU): a tick may use 16,800 instructions. The controller
//! step (ADC frame read and CRC, checks, law, output stage, DAC write) gets a
//! quarter of it, **4,200**, leaving the rest to the SPI transfers, interrupts
//! and the scheduler; encoding and decoding a frame get **1,000** each.
//! The same 4,200 is asserted on Thumb-2, for the board image under QEMU
//! (`thumb2_budgets_hold_and_the_counts_are_deterministic` in `qemu.rs`).
//!
//! The plant runs on the host. In a real-time tick the host has what the
//! response budget leaves it, 50 µs; counting conservatively 3 instructions
//! per ns (this machine retires 6.6–7.9 per ns on the plant), that is 150,000
//! instructions: the full plant gets **150,000**, the reduced one a tenth,
//! **15,000**. Counts are x86_64 instructions of the release build.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::process::Command;

use firmware::board::VirtualBoard;
use host::link::{LinkChoice, Pacing, ProcessOptions};
use host::sim::{build_loop, inproc_loop, simulate};
use ipc::iceoryx::{self, Role};
use ipc::{Delivery, Endpoint, EnvelopeKind, Iceoryx2Endpoint, WaitMode};
use shared::channel::{decode_all, Frame};
use shared::wire::{self, ActuatorFrame, SensorFrame, WIRE_MAX};
use tests::{binary, scenario, serial, Prefix};

/// Counts the allocations of the thread that measures (the test harness
/// prints from its own thread meanwhile).
struct Counting;

thread_local! {
    static MEASURING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    let _ = MEASURING.try_with(|m| {
        if m.get() {
            let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
        }
    });
}

// SAFETY: forwards to the system allocator, only counting.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// `target/<profile>/examples/budget`, built first: `cargo test --test
/// timing` builds this test, not the examples it runs. Cargo is asked every
/// time (a no-op when the example is up to date), so a stale binary is never
/// measured either.
fn budget_binary() -> std::path::PathBuf {
    static BUILT: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| env!("CARGO").to_string());
            let workspace = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
            let mut cmd = Command::new(cargo);
            cmd.current_dir(&workspace).args(["build", "-q", "-p", "tests", "--example", "budget"]);
            if !cfg!(debug_assertions) {
                cmd.arg("--release");
            }
            let status = cmd.status().expect("cargo starts to build the budget example");
            assert!(status.success(), "building examples/budget failed (see cargo's output above)");
            let exe = binary("examples/budget");
            assert!(exe.is_file(), "{} missing after cargo built it", exe.display());
            exe
        })
        .clone()
}

/// Instructions collected inside `budget::part_*` for `n` calls.
fn collected(part: &str, case: &str, n: u64) -> u64 {
    let out = Command::new("valgrind")
        .args(["--tool=callgrind", "--callgrind-out-file=/dev/null", "--toggle-collect=budget::part_*"])
        .arg(budget_binary())
        .args([part, case, &n.to_string()])
        .output()
        .expect("valgrind runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{part} {case}: {err}");
    err.lines()
        .find_map(|l| l.split("Collected :").nth(1))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no instruction count in: {err}"))
}

#[test]
fn instruction_budgets_hold_and_counts_are_deterministic() {
    let _g = serial();
    if cfg!(debug_assertions) {
        eprintln!("skipped: instruction budgets are for the release build (cargo test --release)");
        return;
    }
    if Command::new("valgrind").arg("--version").output().is_err() {
        assert!(std::env::var_os("CI").is_none(), "valgrind is required in CI (.ci/run installs it)");
        eprintln!("skipped: valgrind not installed");
        return;
    }
    let cases: [(&str, &str, u64); 9] = [
        ("controller", "normal", 4_200),
        ("controller", "saturated", 4_200),
        ("controller", "fault", 4_200),
        // The law as data at the board's capacity: 16 states on 4 inputs, 8 sections.
        ("controller", "lti-states", 4_200),
        ("controller", "lti-sections", 4_200),
        ("plant-reduced", "-", 15_000),
        ("plant-full", "-", 150_000),
        ("encode", "-", 1_000),
        ("decode", "-", 1_000),
    ];
    let (n1, n2) = (500, 1_500);
    for (part, case, budget) in cases {
        // Per call, without the set-up: the difference of two run lengths.
        let a = collected(part, case, n1);
        let b = collected(part, case, n2);
        let again = collected(part, case, n2);
        assert_eq!(b, again, "{part} {case}: instruction count not repeatable");
        let per_call = (b - a) as f64 / (n2 - n1) as f64;
        eprintln!("{part:<14} {case:<10} {per_call:>10.1} instructions per call (budget {budget})");
        assert!(per_call <= budget as f64, "{part} {case}: {per_call} > {budget}");
    }
}

/// The real-time budget, set from repeated runs of a healthy build on these
/// 2-vCPU machines: firmware overruns 3.3–16.5 %, latency p50 1.5–1.9 µs,
/// p99 11–88 µs (8 runs of 2 s, 2026-12-13). The tail is the hypervisor's:
/// a bare spinning loop pinned to either vCPU loses 4–13 % of its time in
/// gaps over 100 µs, up to 114 ms each, and a run that has more of them than
/// usual can miss. So a healthy build must meet the budget in one of three
/// runs; a firmware that sleeps in its tick (`fault.firmware_delay_us =
/// 100`) misses it in every run, in every tick (measured: 99.99 % overruns,
/// p50 243 µs).
const MAX_OVERRUN_FRACTION: f64 = 0.25;
const MAX_P50_US: f64 = 10.0;
const MAX_P99_US: f64 = 5_000.0;
const ATTEMPTS: usize = 3;

/// What a 2 s real-time run measured, past its grace period.
#[derive(Debug)]
struct Realtime {
    overrun_fraction: f64,
    late_start_fraction: f64,
    p50_us: f64,
    p99_us: f64,
}

impl Realtime {
    fn meets_budget(&self) -> bool {
        self.overrun_fraction <= MAX_OVERRUN_FRACTION && self.p50_us <= MAX_P50_US && self.p99_us <= MAX_P99_US
    }
}

fn realtime(extra: &[&str], prefix: &Prefix) -> Realtime {
    let mut sets = vec![
        "sim.duration_s=2.1",
        "link.grace_s=0.1",
        "controller.law=velocity",
        "link.max_overruns=1000000",
        "link.watchdog_periods=1000000",
    ];
    sets.extend_from_slice(extra);
    let sc = scenario(&sets);
    let o = ProcessOptions { pacing: Pacing::Realtime, prefix: prefix.0.clone(), ..ProcessOptions::default() };
    let s = simulate(&sc, &LinkChoice::Process(o), None).unwrap().link.unwrap();

    let counted = (s.ticks - (0.1 * 10_000.0) as u64) as f64;
    let r = Realtime {
        overrun_fraction: s.overruns as f64 / counted,
        late_start_fraction: s.late_starts as f64 / counted,
        p50_us: s.latency_us(50.0),
        p99_us: s.latency_us(99.0),
    };
    eprintln!(
        "{}: overruns {:.2} %, latency p50 {:.2} µs, p99 {:.1} µs (host late starts {:.2} %)",
        if extra.is_empty() { "healthy".to_string() } else { extra.join(" ") },
        100.0 * r.overrun_fraction,
        r.p50_us,
        r.p99_us,
        100.0 * r.late_start_fraction
    );
    r
}

#[test]
fn realtime_budget_on_two_pinned_cores_and_a_sleeping_tick_misses_it() {
    let _g = serial();
    let prefix = Prefix::unique();
    let mut healthy = Vec::new();
    while healthy.len() < ATTEMPTS {
        let r = realtime(&[], &prefix);
        let met = r.meets_budget();
        healthy.push(r);
        if met {
            break;
        }
    }
    assert!(
        healthy.last().is_some_and(Realtime::meets_budget),
        "no healthy run of {ATTEMPTS} met the budget: {healthy:?}"
    );
    for _ in 0..ATTEMPTS {
        let broken = realtime(&["fault.firmware_delay_us=100"], &prefix);
        assert!(!broken.meets_budget(), "a sleeping tick must miss the budget: {broken:?}");
    }
}

/// Allocations made by this thread while `f` runs.
fn allocations_during(mut f: impl FnMut()) -> u64 {
    ALLOCATIONS.with(|a| a.set(0));
    MEASURING.with(|m| m.set(true));
    f();
    MEASURING.with(|m| m.set(false));
    ALLOCATIONS.with(|a| a.get())
}

/// No allocation in a tick, on either side: the whole loop in-process
/// (plant, sensors, codec, board, actuator), both ends of the iceoryx2 frame
/// exchange in this process, and the host's loop with the firmware as a
/// process. (Publish-subscribe would allocate an `Arc` per loaned sample in
/// iceoryx2 0.10: the frames go through blackboards, see `ipc::iceoryx`.
/// Telemetry is publish-subscribe, so it is off here: one loan per sample.)
#[test]
fn no_allocation_in_a_tick_on_either_side() {
    let _g = serial();
    // The counter sees an allocation of this thread.
    assert_eq!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))), 1);
    // The whole loop in-process: plant, sensors, codec, board, actuator.
    let sc = scenario(&["controller.law=velocity", "sim.duration_s=2"]);
    let mut lp = inproc_loop(&sc).unwrap();
    for _ in 0..1000 {
        lp.step().unwrap();
    }
    let n = allocations_during(|| {
        for _ in 0..10_000 {
            lp.step().unwrap();
        }
    });
    assert_eq!(n, 0, "in-process loop: {n} allocations in 10,000 ticks");

    // Both ends of the iceoryx2 link in this process: the host's send and
    // receive, the firmware's receive, board tick and send.
    let prefix = Prefix::unique();
    let config = iceoryx::config(&prefix.0).unwrap();
    let mut host = Iceoryx2Endpoint::open(&config, "alloc", Role::Host, WaitMode::Poll).unwrap();
    let mut fw = Iceoryx2Endpoint::open(&config, "alloc", Role::Firmware, WaitMode::Poll).unwrap();
    let model = host::sim::build_model(&sc.plant).unwrap();
    let mut board = VirtualBoard::new(host::design::design(&sc, &model).unwrap().board).unwrap();
    let adc = shared::devices::AdcFrame::default().encode();
    let (mut at_fw, mut at_host) = (Delivery::default(), Delivery::default());
    let mut tick = |k: u64| {
        let mut buf = [0u8; WIRE_MAX];
        let frame = SensorFrame { seq: k as u32, tick: k, status: shared::wire::SensorStatus::ENABLE, adc };
        let n = wire::encode(&frame, &mut buf).unwrap();
        host.send(k, EnvelopeKind::Data, &[Frame::new(&buf[..n])]).unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(1);
        assert!(fw.recv_until(&mut at_fw, deadline).unwrap());
        let (out, _) = board.tick(at_fw.tick, decode_all(&at_fw.frames));
        let m = wire::encode(&out, &mut buf).unwrap();
        fw.send(out.tick, EnvelopeKind::Data, &[Frame::new(&buf[..m])]).unwrap();
        assert!(host.recv_until(&mut at_host, deadline).unwrap());
        let a: ActuatorFrame = wire::decode(at_host.frames[0].bytes()).unwrap();
        assert_eq!((a.tick, a.rx.total()), (k, 0));
    };
    for k in 0..100 {
        tick(k);
    }
    let n = allocations_during(|| {
        for k in 100..10_100 {
            tick(k);
        }
    });
    assert_eq!(n, 0, "iceoryx2 exchange: {n} allocations in 10,000 ticks");

    // The host's closed loop with the firmware as a process (telemetry off:
    // each telemetry sample is one more loan).
    let sc = scenario(&["controller.law=velocity", "sim.duration_s=2", "link.telemetry_every=0"]);
    let o = ProcessOptions { prefix: prefix.0.clone(), ..ProcessOptions::default() };
    let mut lp = build_loop(&sc, &LinkChoice::Process(o)).map(|(lp, _)| lp).unwrap();
    for _ in 0..1000 {
        lp.step().unwrap();
    }
    let n = allocations_during(|| {
        for _ in 0..10_000 {
            lp.step().unwrap();
        }
    });
    assert_eq!(n, 0, "host loop over iceoryx2: {n} allocations in 10,000 ticks");
}
