//! `mill-host bench`: the closed loop's cost per control period over each
//! transport and wait, beside the bare transport's round trip, and the
//! in-process speed, measured in one run on the same pinned cores.
//!
//! Every figure is the median of [`REPEATS`] runs, each a fresh firmware
//! process (or loop) timed over many ticks by the wall clock, with the spread
//! of the runs (least, quartiles, most); the runs of all figures take turns,
//! one of each per round. A cycle is wall time / ticks: in lockstep, one
//! control period of plant sub-steps, sensor model, codec, transport both
//! ways and the firmware's tick.
//!
//! The goals are ratios, each against a baseline measured in the same round
//! (the machine's speed varies by 2x from day to day; a ratio of two runs a
//! second apart does not): the median of the rounds' ratios and their
//! spread. The absolute figures are for information.
//!
//! [`trace`] (`mill-host bench --trace`) measures what a run's trace file
//! costs beside the simulation, CSV and MCAP, the same way.

use std::io::Write;
use std::time::{Duration, Instant};

use firmware::fixture::{link_frame, sensor_frame};
use ipc::WaitMode;
use serde::Serialize;
use shared::plant::Fidelity;

use crate::link::{qemu, EndpointKind, FirmwareProcess, LinkChoice, Pacing, ProcessOptions, Transport};
use crate::output::TraceFormat;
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
    /// First quartile of the runs.
    pub q1: f64,
    /// Third quartile of the runs.
    pub q3: f64,
    /// Most of the runs.
    pub max: f64,
    /// Ticks per run.
    pub ticks: u64,
    /// What it is.
    pub what: &'static str,
}

/// The runs' quantile `q` (0..1), linear between the two nearest.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let at = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo as f64)
}

fn figure(name: &'static str, what: &'static str, ticks: u64, mut runs: Vec<f64>) -> Figure {
    runs.sort_by(f64::total_cmp);
    Figure {
        name,
        median: quantile(&runs, 0.5),
        min: runs[0],
        q1: quantile(&runs, 0.25),
        q3: quantile(&runs, 0.75),
        max: runs[runs.len() - 1],
        ticks,
        what,
    }
}

/// A goal: a ratio of two figures of the same round, and whether this run
/// met it.
#[derive(Clone, Debug, Serialize)]
pub struct Goal {
    /// The goal.
    pub goal: &'static str,
    /// The median of the rounds' ratios; `None`: not measured (a note says why).
    pub value: Option<f64>,
    /// The least and the most of the rounds' ratios.
    pub min: Option<f64>,
    /// See `min`.
    pub max: Option<f64>,
    /// Met by the median; `None`: not measured.
    pub met: Option<bool>,
}

/// Which side of its bound a goal's ratio must be on.
#[derive(Clone, Copy)]
enum Bound {
    AtMost(f64),
    AtLeast(f64),
}

/// The goal `a / b` (per round) against `bound`; not measured when either
/// figure was not.
fn goal(goal: &'static str, a: Option<&[f64]>, b: Option<&[f64]>, bound: Bound) -> Goal {
    let (Some(a), Some(b)) = (a, b) else { return Goal { goal, value: None, min: None, max: None, met: None } };
    let mut r: Vec<f64> = a.iter().zip(b).map(|(a, b)| a / b).collect();
    r.sort_by(f64::total_cmp);
    let value = quantile(&r, 0.5);
    let met = match bound {
        Bound::AtMost(x) => value <= x,
        Bound::AtLeast(x) => value >= x,
    };
    Goal { goal, value: Some(value), min: Some(r[0]), max: Some(r[r.len() - 1]), met: Some(met) }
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
    /// The goals, ratios within each round.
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

/// ns per round trip of `ticks` `Tick` records (the fixture's frame) that
/// the board image under QEMU refuses, no session being open
/// (`Refused { NoSession }`): the pipes both ways, QEMU's semihosting read
/// and write, the record's deframing and decoding, without the board's tick.
/// The floor of a QEMU tick.
fn qemu_semihosting_floor_ns(ticks: u64) -> Result<f64, RunError> {
    use crate::link::board::Port;
    use firmware::stream::{self, BoardRecord, Deframed, Deframer, Frames, HostRecord, Refusal};
    let mut port = qemu::Qemu::spawn(&qemu::board_image()?)?;
    let frames = Frames::from_slice(&[link_frame(&sensor_frame(0, 1e-4))]);
    let (mut out, mut deframer) = ([0u8; stream::RECORD_MAX], Deframer::new());
    let mut buf = vec![0u8; 4096];
    let (mut pos, mut filled) = (0, 0);
    let local = |what: &str| RunError::Link(format!("bench, QEMU floor: {what}"));
    let ns = timed_ns(ticks, |k| -> Result<(), RunError> {
        let n = stream::encode(&HostRecord::Tick { tick: k, frames: frames.clone() }, &mut out)
            .map_err(|e| local(&e.to_string()))?;
        port.write_all(&out[..n])?;
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            while pos < filled {
                let (used, framed) = deframer.feed(&buf[pos..filled]);
                pos += used;
                match framed {
                    Some(Deframed::Record(bytes)) => match stream::decode::<BoardRecord>(bytes) {
                        Ok(BoardRecord::Refused { reason: Refusal::NoSession }) => return Ok(()),
                        Ok(other) => return Err(local(&format!("the board answered {other:?}, not NoSession"))),
                        Err(e) => return Err(local(&e.to_string())),
                    },
                    Some(Deframed::TooLong) => return Err(local("an answer too long")),
                    None => {}
                }
            }
            (pos, filled) = (0, port.read(&mut buf, deadline)?);
            if filled == 0 {
                return Err(local(&format!("no answer from {} within 5 s", port.who())));
            }
        }
    });
    // Stop ends the image with or without a session.
    if let Ok(n) = stream::encode(&HostRecord::Stop, &mut out) {
        let _ = port.write_all(&out[..n]);
    }
    port.close(Duration::from_secs(2));
    ns
}

/// ns per communication step of the FMU (`host::fmu::Stand`, the body of
/// the shared library's C functions): the commanded force set, one control
/// period stepped, the seven outputs of an importer's loop read.
fn fmu_step_ns(sc: &Scenario, ticks: u64) -> Result<f64, RunError> {
    use crate::fmu::{by_name, Stand};
    let failed = |e: crate::fmu::Failure| RunError::Link(format!("bench, FMU: {}", e.message));
    let vr = |name: &str| by_name(name).map(|v| v.vr).ok_or_else(|| RunError::Link(format!("bench: no FMU {name}")));
    let input = vr("u_cmd_y_n")?;
    let outputs = ["x_m", "y_m", "z_m", "xdot_m_s", "ydot_m_s", "y_meas_m", "ydd_meas_m_s2"]
        .map(vr)
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
    let mut stand = Stand::new(sc.clone(), "bench");
    stand.setup_experiment(0.0).map_err(failed)?;
    stand.enter_initialization().map_err(failed)?;
    stand.exit_initialization().map_err(failed)?;
    let h = stand.period_s();
    let mut sink = 0.0;
    let ns = timed_ns(ticks, |k| -> Result<(), RunError> {
        stand.set_real(input, 0.0).map_err(failed)?;
        stand.do_step(k as f64 * h, h).map_err(failed)?;
        for &o in &outputs {
            sink += stand.get_real(o).map_err(failed)?;
        }
        Ok(())
    })?;
    std::hint::black_box(sink);
    Ok(ns)
}

/// ns per control period of the scenario's plant alone (`Plant::step`, no
/// force): the FMU step's baseline.
fn plant_step_ns(sc: &Scenario, ticks: u64) -> Result<f64, RunError> {
    let mut plant = shared::plant::Plant::new(&sc.plant)
        .map_err(|e| RunError::Input(crate::scenario::InputError(format!("plant: {e}"))))?;
    timed_ns(ticks, |_| plant.step(std::hint::black_box([0.0, 0.0])).map(drop))
        .map_err(|e| RunError::Link(format!("bench, plant: {e}")))
}

/// The SciPy peer (`bench/scipy_closed_loop.py --peer`): the same reduced
/// plant and velocity law integrated with `solve_ivp`, period by period;
/// its simulated seconds per wall second, timed inside Python. Where it is
/// (the workspace's `bench/`), or why it cannot run.
fn scipy_peer() -> Result<std::path::PathBuf, String> {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/scipy_closed_loop.py");
    if !script.is_file() {
        return Err(format!("{} not found (the workspace is not here)", script.display()));
    }
    let ok = std::process::Command::new("python3")
        .args(["-c", "import numpy, scipy"])
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        return Err("python3 with numpy and scipy not found (pip install -r bench/requirements.txt)".into());
    }
    Ok(script)
}

fn scipy_realtime_factor(script: &std::path::Path, seconds: f64) -> Result<f64, RunError> {
    let exe = std::env::current_exe().map_err(|e| RunError::Link(format!("bench: cannot locate mill-host: {e}")))?;
    let out = std::process::Command::new("python3")
        .arg(script)
        .args(["--peer", "--seconds", &seconds.to_string(), "--mill-host"])
        .arg(exe)
        .output()
        .map_err(|e| RunError::Link(format!("bench: python3 did not start: {e}")))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let factor = text.trim().parse::<f64>().ok().filter(|f| out.status.success() && f.is_finite() && *f > 0.0);
    factor.ok_or_else(|| {
        RunError::Link(format!("bench: the SciPy peer failed ({}): {}", out.status, crate::text::said(&out.stderr, 1)))
    })
}

fn machine() -> String {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = cpuinfo
        .lines()
        .find_map(|l| l.strip_prefix("model name").and_then(|r| r.split_once(':')).map(|(_, m)| m.trim().to_string()))
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{model}, {} CPUs online", ipc::os::online_cpus())
}

/// The figures of the board image under QEMU, in notes.
const QEMU_FIGURES: &str = "qemu_lockstep_cycle_ns, qemu_floor_round_trip_ns and qemu_semihosting_floor_ns";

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
        (
            "fmu_step_ns",
            "the FMU's communication step in-process (set the force, one period, get 7 outputs), reduced plant",
            inproc_ticks,
            Box::new(|| fmu_step_ns(&sc, inproc_ticks)),
        ),
        (
            "plant_step_ns",
            "one control period of the plant alone (Plant::step), reduced plant",
            inproc_ticks,
            Box::new(|| plant_step_ns(&sc, inproc_ticks)),
        ),
    ];
    let mut plan = plan;
    let mut notes = Vec::new();
    let qemu_ok = match qemu::available().and_then(|()| qemu::board_image().map(drop).map_err(|e| e.message)) {
        Ok(()) => true,
        Err(why) => {
            notes.push(format!("{QEMU_FIGURES} skipped: {why}"));
            false
        }
    };
    if qemu_ok {
        plan.push((
            "qemu_semihosting_floor_ns",
            "the board image under QEMU, a Tick record refused (no session): pipes, semihosting, no board tick",
            slow,
            Box::new(|| qemu_semihosting_floor_ns(slow)),
        ));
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
    // Long enough that its period loop, not Python's start, is timed.
    let scipy_seconds = 0.02;
    match scipy_peer() {
        Ok(script) => plan.push((
            "scipy_realtime_factor",
            "simulated s per wall s of the SciPy peer (bench/scipy_closed_loop.py: solve_ivp per period)",
            (scipy_seconds * sc.plant.control_rate_hz) as u64,
            Box::new(move || scipy_realtime_factor(&script, scipy_seconds)),
        )),
        Err(why) => notes.push(format!("scipy_realtime_factor skipped: {why}")),
    }
    // Round robin: every figure's runs spread over the whole bench, so that
    // a stretch of a noisy VM (or a vCPU placement) weighs on all alike,
    // and each goal's two figures of a round are seconds apart.
    let mut runs = vec![Vec::with_capacity(REPEATS); plan.len()];
    let _active = crate::stop::Active::start();
    // A QEMU that is there but fails (a broken build, a wrapper that exits
    // 1) costs its figures only, as a missing one does.
    let mut qemu_failed = None;
    let is_qemu = |name: &str| name.starts_with("qemu_");
    for round in 1..=REPEATS {
        // Progress (a bench takes a minute or more); a stderr that cannot
        // be written changes nothing.
        let _ = writeln!(std::io::stderr(), "mill-host bench: round {round}/{REPEATS}");
        for (r, (name, _, _, measure)) in runs.iter_mut().zip(&plan) {
            if qemu_failed.is_some() && is_qemu(name) {
                continue;
            }
            // Between measurements (each well under a second): Ctrl-C ends
            // the bench promptly, its children reaped.
            // No simulated time to name: a bench is many short runs.
            sim::check_interrupt(f64::NAN)?;
            match measure() {
                Ok(x) => r.push(x),
                Err(sim::RunError::Interrupted { partial, .. }) => {
                    return Err(sim::RunError::Interrupted { t_s: f64::NAN, partial })
                }
                Err(e) if is_qemu(name) && !crate::stop::INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst) => {
                    let why = format!("{QEMU_FIGURES} skipped: QEMU failed in round {round} ({name}): {e}");
                    ipc::errln!("mill-host bench: {why}");
                    qemu_failed = Some(why);
                }
                Err(e) => return Err(e),
            }
        }
    }
    let qemu_ok = qemu_ok && qemu_failed.is_none();
    if let Some(why) = qemu_failed {
        notes.push(why);
        let keep: Vec<bool> = plan.iter().map(|p| !is_qemu(p.0)).collect();
        let mut k = keep.iter();
        plan.retain(|_| *k.next().unwrap_or(&true));
        let mut k = keep.iter();
        runs.retain(|_| *k.next().unwrap_or(&true));
    }
    let of = |name: &str| plan.iter().position(|p| p.0 == name).map(|i| runs[i].as_slice());
    let goals = vec![
        goal(
            "lockstep cycle / iceoryx2 floor <= 1.25",
            of("lockstep_cycle_ns"),
            of("ipc_floor_round_trip_ns"),
            Bound::AtMost(1.25),
        ),
        goal(
            "socket cycle / iceoryx2 cycle >= 1.8 (busy-polling both)",
            of("uds_cycle_ns"),
            of("lockstep_cycle_ns"),
            Bound::AtLeast(1.8),
        ),
        goal(
            "event cycle / blocking-socket cycle <= 1",
            of("event_lockstep_cycle_ns"),
            of("uds_blocking_cycle_ns"),
            Bound::AtMost(1.0),
        ),
        goal(
            "hybrid cycle / blocking-socket cycle <= 1",
            of("hybrid_lockstep_cycle_ns"),
            of("uds_blocking_cycle_ns"),
            Bound::AtMost(1.0),
        ),
        // Per simulated second: the in-process loop's real-time factor over SciPy's.
        goal(
            "in-process loop / SciPy peer >= 100 (per simulated s)",
            of("inproc_realtime_factor"),
            of("scipy_realtime_factor"),
            Bound::AtLeast(100.0),
        ),
        goal("FMU step / plant step <= 2", of("fmu_step_ns"), of("plant_step_ns"), Bound::AtMost(2.0)),
    ];
    let mut goals = goals;
    if qemu_ok {
        goals.push(goal(
            "qemu tick / qemu semihosting floor <= 1.25",
            of("qemu_lockstep_cycle_ns"),
            of("qemu_semihosting_floor_ns"),
            Bound::AtMost(1.25),
        ));
    }
    let figures = plan
        .iter()
        .zip(runs.iter().cloned())
        .map(|((name, what, ticks, _), r)| figure(name, what, *ticks, r))
        .collect();
    let mut b = Bench {
        machine: machine(),
        pinning: if ipc::os::online_cpus() >= 2 { "host on CPU 0, firmware on CPU 1" } else { "one CPU: not pinned" }
            .into(),
        figures,
        goals,
        notes,
    };
    if qemu_ok {
        let m = |n| b.median(n);
        let (cycle, floor, semihosting) =
            (m("qemu_lockstep_cycle_ns"), m("qemu_floor_round_trip_ns"), m("qemu_semihosting_floor_ns"));
        let mut h = handling.borrow().clone();
        h.sort_unstable();
        let record = h.get(h.len() / 2).copied().unwrap_or(0);
        // The host's share as measured (not the cycle less the floor, which
        // two runs at different moments of a loaded machine can make negative).
        let mut hx = host_ns.borrow().clone();
        hx.sort_unstable_by(f64::total_cmp);
        let host = hx.get(hx.len() / 2).copied().unwrap_or(0.0).max(0.0);
        b.notes.push(format!(
            "a QEMU tick: {:.1} µs; the semihosting floor {:.1} µs (the pipes both ways, QEMU's semihosting read and \
             write, no board tick); the bare round trip {:.1} µs (the floor and {record} emulated instructions per \
             record at TCG speed); the host {:.1} µs a tick (plant, sensor model, codec, trace: its measured time \
             from an answer to the next send, p50)",
            cycle / 1000.0,
            semihosting / 1000.0,
            floor / 1000.0,
            host / 1000.0
        ));
    }
    Ok(b)
}

/// Rows of a trace run: the 100,000-row trace (10 s at 10 kHz).
const TRACE_ROWS: u64 = 100_000;

/// ns per row of an in-process run of `sc` with its trace to `out` in
/// `format` (none: the digest alone), from the trace's creation to its
/// commit (the loop, every observer, the file's flush, fsync and rename);
/// the loop's building (the design) is not timed.
fn traced_run_ns(sc: &Scenario, out: Option<&std::path::Path>, format: TraceFormat) -> Result<f64, RunError> {
    let (lp, tap) = sim::build_loop(sc, &LinkChoice::Inproc)?;
    let t = Instant::now();
    let s = sim::run_loop_with(sc, lp, tap, sim::Trace::create_as(sc, out, format, false)?)?;
    let ns = t.elapsed().as_nanos() as f64 / s.samples as f64;
    if let Some(p) = out.filter(|p| p.is_file()) {
        // The bench's own scratch file.
        let _ = std::fs::remove_file(p);
    }
    Ok(ns)
}

/// What a run's trace costs beside the simulation (`mill-host bench
/// --trace`): the same in-process run of 100,000 rows (`TRACE_ROWS`) with the
/// digest alone, with the CSV trace and with the MCAP trace, taking turns
/// over [`REPEATS`] rounds (and each to `/dev/null`: its formatting or
/// encoding without the disk); the goals, each format's run to a file at
/// most 1.5 times the untraced one (the trace at most half the simulation).
pub fn trace(sc: &Scenario) -> Result<Bench, RunError> {
    let sc = Scenario {
        controller: crate::scenario::ControllerSpec {
            law: shared::control::LawKind::Velocity,
            ..sc.controller.clone()
        },
        duration_s: TRACE_ROWS as f64 / sc.plant.control_rate_hz,
        record_every: 1,
        ..untapped(sc)
    };
    let scratch = |ext: &str| std::env::temp_dir().join(format!("mill-bench-{}.{ext}", std::process::id()));
    let (csv, mcap) = (scratch("csv"), scratch("mcap"));
    let null = std::path::Path::new("/dev/null");
    let plan: [(&'static str, &'static str, Option<&std::path::Path>, TraceFormat); 5] = [
        (
            "run_untraced_ns",
            "in-process run per row, reduced plant, the digest alone (no file)",
            None,
            TraceFormat::Csv,
        ),
        (
            "run_csv_trace_ns",
            "the same, the CSV trace written to a file (flushed, fsynced, renamed)",
            Some(&csv),
            TraceFormat::Csv,
        ),
        ("run_mcap_trace_ns", "the same, the MCAP trace written to a file", Some(&mcap), TraceFormat::Mcap),
        (
            "run_csv_null_ns",
            "the same, the CSV trace to /dev/null (the formatting, no disk)",
            Some(null),
            TraceFormat::Csv,
        ),
        (
            "run_mcap_null_ns",
            "the same, the MCAP trace to /dev/null (the encoding, no disk)",
            Some(null),
            TraceFormat::Mcap,
        ),
    ];
    let mut runs = vec![Vec::with_capacity(REPEATS); plan.len()];
    let _active = crate::stop::Active::start();
    for round in 1..=REPEATS {
        let _ = writeln!(std::io::stderr(), "mill-host bench --trace: round {round}/{REPEATS}");
        for (r, (_, _, out, format)) in runs.iter_mut().zip(&plan) {
            sim::check_interrupt(f64::NAN)?;
            r.push(traced_run_ns(&sc, *out, *format)?);
        }
    }
    let goals = vec![
        goal("CSV-traced run / untraced run <= 1.5", Some(&runs[1]), Some(&runs[0]), Bound::AtMost(1.5)),
        goal("MCAP-traced run / untraced run <= 1.5", Some(&runs[2]), Some(&runs[0]), Bound::AtMost(1.5)),
    ];
    let figures = plan.iter().zip(runs).map(|((name, what, _, _), r)| figure(name, what, TRACE_ROWS, r)).collect();
    Ok(Bench {
        machine: machine(),
        pinning: "in-process, not pinned".into(),
        figures,
        goals,
        notes: vec![format!("traces written to {}", std::env::temp_dir().display())],
    })
}

/// A figure with the digits it needs: ns to 0.1, a factor below 0.1 (the
/// SciPy peer's) with three significant ones.
fn short(x: f64) -> String {
    if x.abs() >= 0.1 {
        format!("{x:.1}")
    } else {
        format!("{x:.3}")
    }
}

impl Bench {
    /// The table for a terminal.
    pub fn table(&self) -> String {
        let mut out = format!(
            "mill-host bench: {}; {}; median of {REPEATS} runs (least, quartiles, most)\n",
            self.machine, self.pinning
        );
        for f in &self.figures {
            let [med, lo, q1, q3, hi] = [f.median, f.min, f.q1, f.q3, f.max].map(short);
            out.push_str(&format!(
                "  {:<28} {med:>11} ({lo}, {q1} .. {q3}, {hi})  {} ticks  {}\n",
                f.name, f.ticks, f.what
            ));
        }
        out.push_str("  goals, each a ratio within a round: the median of the rounds (least .. most)\n");
        for g in &self.goals {
            let (word, value) = match (g.met, g.value, g.min, g.max) {
                (Some(met), Some(v), Some(lo), Some(hi)) => {
                    (if met { "met" } else { "MISS" }, format!("{v:.2} ({lo:.2} .. {hi:.2})"))
                }
                _ => ("skip", "not measured".to_string()),
            };
            out.push_str(&format!("  {word:<4} {:<58} {value}\n", g.goal));
        }
        for n in &self.notes {
            out.push_str(&format!("  note: {n}\n"));
        }
        out
    }
}
