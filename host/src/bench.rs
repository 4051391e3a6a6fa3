//! `mill-host bench`: the closed loop's cost per control period over each
//! transport and wait, beside the bare transport's round trip, and the
//! in-process speed, measured in one run on the same pinned cores.
//!
//! Every figure is the median of [`REPEATS`] runs, each a fresh firmware
//! process (or loop) timed over many ticks by the wall clock, with the spread
//! (least, most) of the runs; the runs of all figures take turns. A cycle is wall time / ticks: in lockstep, one
//! control period of plant sub-steps, sensor model, codec, transport both
//! ways and the firmware's tick.

use std::time::Instant;

use firmware::fixture::{link_frame, sensor_frame};
use ipc::WaitMode;
use serde::Serialize;
use shared::plant::Fidelity;

use crate::link::{qemu, EndpointKind, FirmwareProcess, LinkChoice, Pacing, ProcessOptions, Transport};
use crate::scenario::Scenario;
use crate::sim::{self, RunError};

/// Runs per figure.
pub const REPEATS: usize = 7;

/// Ticks run before the clock starts (caches, page faults, the peer's start).
const WARM_UP: u64 = 1000;

/// One measured figure.
#[derive(Clone, Debug, Serialize)]
pub struct Figure {
    /// Key (`lockstep_cycle_ns`, …).
    pub name: &'static str,
    /// Median of the runs.
    pub median: f64,
    /// Least of the runs.
    pub min: f64,
    /// Most of the runs.
    pub max: f64,
    /// Ticks per run.
    pub ticks: u64,
    /// What it is.
    pub what: &'static str,
}

fn figure(name: &'static str, what: &'static str, ticks: u64, mut runs: Vec<f64>) -> Figure {
    runs.sort_by(f64::total_cmp);
    Figure { name, median: runs[runs.len() / 2], min: runs[0], max: runs[runs.len() - 1], ticks, what }
}

/// A goal of issue 8 and whether this run met it.
#[derive(Clone, Debug, Serialize)]
pub struct Goal {
    /// The goal.
    pub goal: &'static str,
    /// The measured ratio or factor.
    pub value: f64,
    /// Met.
    pub met: bool,
}

/// A whole bench run.
#[derive(Clone, Debug, Serialize)]
pub struct Bench {
    /// The machine (CPU model, CPUs online).
    pub machine: String,
    /// Where the processes ran.
    pub pinning: String,
    /// The figures.
    pub figures: Vec<Figure>,
    /// The goals, from the medians.
    pub goals: Vec<Goal>,
    /// What was skipped and why; where the time of a QEMU tick goes.
    pub notes: Vec<String>,
}

impl Bench {
    /// The median of a figure.
    pub fn median(&self, name: &str) -> f64 {
        self.figures.iter().find(|f| f.name == name).map_or(f64::NAN, |f| f.median)
    }
}

fn link_opts(endpoint: EndpointKind, wait: WaitMode, prefix: &str) -> ProcessOptions {
    ProcessOptions { pacing: Pacing::Lockstep, wait, endpoint, prefix: prefix.to_string(), ..ProcessOptions::default() }
}

/// The scenario without telemetry: a bench times the loop, not a tap.
fn untapped(sc: &Scenario) -> Scenario {
    let mut sc = sc.clone();
    sc.link.telemetry_every = 0;
    sc
}

/// ns per call of `tick` over the `ticks` ticks after the warm-up; it is
/// called with each tick's number, from 0 (the warm-up's first).
fn timed_ns<E>(ticks: u64, mut tick: impl FnMut(u64) -> Result<(), E>) -> Result<f64, E> {
    for k in 0..WARM_UP {
        tick(k)?;
    }
    let t = Instant::now();
    for k in WARM_UP..WARM_UP + ticks {
        tick(k)?;
    }
    Ok(t.elapsed().as_nanos() as f64 / ticks as f64)
}

/// ns per round trip of `ticks` bare echoes (no board, no plant).
fn floor_ns(sc: &Scenario, prefix: &str, ticks: u64) -> Result<f64, RunError> {
    let model = sim::build_model(&sc.plant)?;
    let d = crate::design::design(sc, &model)?;
    let opts = ProcessOptions { echo: true, ..link_opts(EndpointKind::Iceoryx2, WaitMode::Poll, prefix) };
    let (mut link, _) = FirmwareProcess::start(&d.board, &untapped(sc), &opts)?;
    let frame = link_frame(&sensor_frame(0, 1e-4));
    let ns = timed_ns(ticks, |k| {
        link.send(k, &[frame])?;
        link.receive(k).map(drop)
    })?;
    link.close()?;
    Ok(ns)
}

/// ns per control period of a closed loop over `ticks` after the warm-up;
/// the loop's link is finished after.
fn loop_ns(mut lp: sim::ClosedLoop, ticks: u64) -> Result<f64, RunError> {
    let ns = timed_ns(ticks, |_| lp.step().map(drop))?;
    lp.close_link()?;
    Ok(ns)
}

/// ns per control period of the closed loop over a transport and wait.
fn cycle_ns(sc: &Scenario, endpoint: EndpointKind, wait: WaitMode, prefix: &str, ticks: u64) -> Result<f64, RunError> {
    loop_ns(sim::build_loop(&untapped(sc), &LinkChoice::Process(link_opts(endpoint, wait, prefix)))?.0, ticks)
}

/// ns per round trip of `ticks` ticks to the board image under QEMU, no
/// plant (the fixture's frame): the pipes both ways and the emulated record;
/// the board's instructions per record are pushed to `handling`.
fn qemu_floor_ns(sc: &Scenario, ticks: u64, handling: &std::cell::RefCell<Vec<u32>>) -> Result<f64, RunError> {
    let model = sim::build_model(&sc.plant)?;
    let d = crate::design::design(sc, &model)?;
    let mut link = qemu::start(&d.board, WARM_UP + ticks, &sc.link)?;
    let ns = timed_ns(ticks, |k| {
        link.send(k, &[link_frame(&sensor_frame(k, 1e-4))])?;
        link.receive(k).map(drop)
    })?;
    if let Some(stats) = link.close()? {
        let mut h = stats.board_handling;
        h.sort_unstable();
        handling.borrow_mut().push(h.get(h.len() / 2).copied().unwrap_or(0));
    }
    Ok(ns)
}

/// ns per control period of the closed loop over the board image under QEMU;
/// the host's own time per tick (its measured `host_exec_ns`, p50: plant,
/// sensor model, codec, trace, from an answer to the next send) is pushed to
/// `host_ns`.
fn qemu_cycle_ns(sc: &Scenario, ticks: u64, host_ns: &std::cell::RefCell<Vec<f64>>) -> Result<f64, RunError> {
    let (mut lp, _) = sim::build_loop(sc, &LinkChoice::Qemu)?;
    let ns = timed_ns(ticks, |_| lp.step().map(drop))?;
    if let Some(stats) = lp.close_link()? {
        if !stats.host_exec_ns.is_empty() {
            host_ns.borrow_mut().push(1000.0 * stats.host_exec_ns.percentile_us(0.5));
        }
    }
    Ok(ns)
}

/// Simulated seconds per wall-clock second, in-process.
fn realtime_factor(sc: &Scenario, ticks: u64) -> Result<f64, RunError> {
    Ok(1e9 / (sc.plant.control_rate_hz * loop_ns(sim::inproc_loop(sc)?, ticks)?))
}

fn machine() -> String {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = cpuinfo
        .lines()
        .find_map(|l| l.strip_prefix("model name").and_then(|r| r.split_once(':')).map(|(_, m)| m.trim().to_string()))
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{model}, {} CPUs online", ipc::os::online_cpus())
}

/// Measures everything, the velocity law on, the scenario's plant.
pub fn run(sc: &Scenario, prefix: &str) -> Result<Bench, RunError> {
    let sc = Scenario {
        controller: crate::scenario::ControllerSpec {
            law: shared::control::LawKind::Velocity,
            ..sc.controller.clone()
        },
        ..sc.clone()
    };
    let (fast, slow, inproc_ticks) = (20_000, 2_000, 100_000);
    // The board's instructions per record, per QEMU floor run.
    let handling = std::cell::RefCell::new(Vec::new());
    // The host's measured time per QEMU tick, per closed-loop run.
    let host_ns = std::cell::RefCell::new(Vec::new());
    // The run covers warm-up and measurement: the loop sends each sensor
    // frame ahead only inside the run.
    let sc = Scenario { duration_s: (WARM_UP + inproc_ticks) as f64 / sc.plant.control_rate_hz, ..sc };
    let mut full = sc.clone();
    full.plant.fidelity = Fidelity::Full;
    let i = EndpointKind::Iceoryx2;
    type Measure<'a> = Box<dyn Fn() -> Result<f64, RunError> + 'a>;
    let plan: Vec<(&'static str, &'static str, u64, Measure)> = vec![
        (
            "ipc_floor_round_trip_ns",
            "bare iceoryx2 echo of a sensor frame, busy-polling",
            fast,
            Box::new(|| floor_ns(&sc, prefix, fast)),
        ),
        (
            "lockstep_cycle_ns",
            "closed loop over iceoryx2, lockstep, busy-polling",
            fast,
            Box::new(|| cycle_ns(&sc, i, WaitMode::Poll, prefix, fast)),
        ),
        (
            "event_lockstep_cycle_ns",
            "the same, both ends blocking on iceoryx2 events",
            slow,
            Box::new(|| cycle_ns(&sc, i, WaitMode::Event, prefix, slow)),
        ),
        (
            "hybrid_lockstep_cycle_ns",
            "the same, spinning 50 µs then blocking on events",
            fast,
            Box::new(|| cycle_ns(&sc, i, WaitMode::Hybrid, prefix, fast)),
        ),
        (
            "uds_cycle_ns",
            "closed loop over a Unix domain socket, non-blocking busy-polling",
            fast,
            Box::new(|| cycle_ns(&sc, EndpointKind::Uds, WaitMode::Poll, prefix, fast)),
        ),
        (
            "uds_blocking_cycle_ns",
            "the same, blocking reads",
            slow,
            Box::new(|| cycle_ns(&sc, EndpointKind::Uds, WaitMode::Event, prefix, slow)),
        ),
        (
            "inproc_realtime_factor",
            "simulated s per wall s in-process, reduced plant",
            inproc_ticks,
            Box::new(|| realtime_factor(&sc, inproc_ticks)),
        ),
        (
            "full_model_realtime_factor",
            "simulated s per wall s in-process, full plant",
            slow,
            Box::new(|| realtime_factor(&full, slow)),
        ),
    ];
    let mut plan = plan;
    let mut notes = Vec::new();
    let qemu_ok = match qemu::available().and_then(|()| qemu::board_image().map(drop).map_err(|e| e.message)) {
        Ok(()) => true,
        Err(why) => {
            notes.push(format!("qemu_lockstep_cycle_ns and qemu_floor_round_trip_ns skipped: {why}"));
            false
        }
    };
    if qemu_ok {
        plan.push((
            "qemu_floor_round_trip_ns",
            "the board image under QEMU, lockstep, no plant: pipes both ways and the emulated record",
            fast,
            Box::new(|| qemu_floor_ns(&sc, fast, &handling)),
        ));
        plan.push((
            "qemu_lockstep_cycle_ns",
            "closed loop over the board image under QEMU (--link qemu), lockstep",
            fast,
            Box::new(|| qemu_cycle_ns(&sc, fast, &host_ns)),
        ));
    }
    // Round robin: every figure's runs spread over the whole bench, so that
    // a stretch of a noisy VM (or a vCPU placement) weighs on all alike.
    let mut runs = vec![Vec::with_capacity(REPEATS); plan.len()];
    let _active = sim::Active::start();
    for _ in 0..REPEATS {
        for (r, (_, _, _, measure)) in runs.iter_mut().zip(&plan) {
            // Between measurements (each well under a second): Ctrl-C ends
            // the bench promptly, its children reaped.
            // No simulated time to name: a bench is many short runs.
            sim::check_interrupt(f64::NAN)?;
            r.push(measure().map_err(|e| match e {
                sim::RunError::Interrupted { partial, .. } => sim::RunError::Interrupted { t_s: f64::NAN, partial },
                other => other,
            })?);
        }
    }
    let figures = plan.iter().zip(runs).map(|((name, what, ticks, _), r)| figure(name, what, *ticks, r)).collect();
    let mut b = Bench {
        machine: machine(),
        pinning: if ipc::os::online_cpus() >= 2 { "host on CPU 0, firmware on CPU 1" } else { "one CPU: not pinned" }
            .into(),
        figures,
        goals: Vec::new(),
        notes,
    };
    let m = |n| b.median(n);
    let lockstep_over_floor = m("lockstep_cycle_ns") / m("ipc_floor_round_trip_ns");
    let uds_over_ipc = m("uds_cycle_ns") / m("lockstep_cycle_ns");
    let event_over_uds = m("event_lockstep_cycle_ns") / m("uds_blocking_cycle_ns");
    let hybrid_over_uds = m("hybrid_lockstep_cycle_ns") / m("uds_blocking_cycle_ns");
    let (inproc, full_factor) = (m("inproc_realtime_factor"), m("full_model_realtime_factor"));
    let qemu_figures = qemu_ok.then(|| (m("qemu_lockstep_cycle_ns"), m("qemu_floor_round_trip_ns")));
    b.goals = vec![
        Goal {
            goal: "lockstep cycle / iceoryx2 floor <= 1.25",
            value: lockstep_over_floor,
            met: lockstep_over_floor <= 1.25,
        },
        Goal {
            goal: "socket cycle / iceoryx2 cycle >= 1.8 (busy-polling both)",
            value: uds_over_ipc,
            met: uds_over_ipc >= 1.8,
        },
        Goal { goal: "event cycle / blocking-socket cycle <= 1", value: event_over_uds, met: event_over_uds <= 1.0 },
        Goal { goal: "hybrid cycle / blocking-socket cycle <= 1", value: hybrid_over_uds, met: hybrid_over_uds <= 1.0 },
        Goal { goal: "in-process reduced plant >= 200x real time", value: inproc, met: inproc >= 200.0 },
        Goal { goal: "in-process full plant >= 5x real time", value: full_factor, met: full_factor >= 5.0 },
    ];
    if let Some((cycle, floor)) = qemu_figures {
        let mut h = handling.borrow().clone();
        h.sort_unstable();
        let record = h.get(h.len() / 2).copied().unwrap_or(0);
        b.goals.push(Goal {
            goal: "qemu lockstep cycle <= 50 µs (>= 2x real time at 10 kHz)",
            value: cycle / 1000.0,
            met: cycle <= 50_000.0,
        });
        // The host's share as measured (not the cycle less the floor, which
        // two runs at different moments of a loaded machine can make negative).
        let mut hx = host_ns.borrow().clone();
        hx.sort_unstable_by(f64::total_cmp);
        let host = hx.get(hx.len() / 2).copied().unwrap_or(0.0).max(0.0);
        b.notes.push(format!(
            "a QEMU tick: {:.1} µs; the bare round trip {:.1} µs (the pipes both ways, QEMU's semihosting \
             read and write, and {record} emulated instructions per record at TCG speed); the host {:.1} µs a tick \
             (plant, sensor model, codec, trace: its measured time from an answer to the next send, p50)",
            cycle / 1000.0,
            floor / 1000.0,
            host / 1000.0
        ));
    }
    Ok(b)
}

impl Bench {
    /// The table for a terminal.
    pub fn table(&self) -> String {
        let mut out =
            format!("mill-host bench: {}; {}; median of {REPEATS} runs (least .. most)\n", self.machine, self.pinning);
        for f in &self.figures {
            out.push_str(&format!(
                "  {:<28} {:>11.1} ({:.1} .. {:.1})  {} ticks  {}\n",
                f.name, f.median, f.min, f.max, f.ticks, f.what
            ));
        }
        for g in &self.goals {
            out.push_str(&format!("  {:<4} {:<58} {:.2}\n", if g.met { "met" } else { "MISS" }, g.goal, g.value));
        }
        for n in &self.notes {
            out.push_str(&format!("  note: {n}\n"));
        }
        out
    }
}
