//! `mill-host simulate`: one time-domain run over the chosen link, its JSON
//! summary, and optionally a report folder.

use std::path::{Path, PathBuf};

use serde::Serialize;

use shared::channel::{Injected, RxCounters};
use shared::control::LawKind;
use shared::{Axis, Words};

use super::common::{check_out, json_text, print_json, with_progress, write_error, Common, LinkArgs};
use super::CliError;
use crate::link::{percentile_us, sorted, LinkStats, Samples};
use crate::output::AtomicFile;
use crate::report::{AfcPanel, Report, Trace};
use crate::scenario::{InputError, Scenario};
use crate::sim::{self, BadSamples, RunError};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    link: LinkArgs,
    /// Trace CSV (t_s,x_m,y_m,z_m,xdot_m_s,ydot_m_s,u_y_n,u_cmd_n,y_meas_m,ydd_meas_m_s2,status); the digest is computed either way.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Report folder: the trace (unless --out names it), summary.json, plots and index.html.
    #[arg(long, value_name = "DIR")]
    report: Option<PathBuf>,
    #[command(flatten)]
    common: Common,
}

pub fn main(a: Args) -> Result<(), CliError> {
    let sc = a.common.load()?;
    let opts = a.link.choice()?;
    // A trace the user named may replace a file of theirs; the default one may not.
    let named = a.out.is_some();
    let out = match (&a.out, &a.report) {
        (None, Some(dir)) => Some(dir.join("trace.csv")),
        _ => a.out,
    };
    // The report's folder first (created if missing): the trace may go into it.
    let report = match &a.report {
        Some(dir) => {
            // The report reads the trace back: a device or a FIFO has nothing to read.
            if out.as_deref().is_some_and(|p| p.exists() && !p.is_file()) {
                return Err(InputError("--report reads the trace back: --out must be a regular file".into()).into());
            }
            // The trace is the folder's when it goes into it.
            let trace = out.as_deref().filter(|p| p.parent() == Some(dir.as_path())).and_then(|p| p.file_name());
            let trace = trace.map(|n| n.to_string_lossy().into_owned());
            let names: Vec<&str> = trace.as_deref().into_iter().collect();
            let (names, user) = if named { (&[][..], &names[..]) } else { (&names[..], &[][..]) };
            Some(crate::run_dir::create_run_dir(Some(dir), names, user).map_err(InputError)?)
        }
        None => None,
    };
    check_out(out.as_deref())?;
    let summary = with_progress("simulate", sc.periods(sc.duration_s), || sim::simulate(&sc, &opts, out.as_deref()))?;
    let doc = Summary::new(&sc, &summary, out.as_deref());
    if let (Some(dir), Some(trace)) = (&report, &out) {
        AtomicFile::write_all(&dir.join("summary.json"), &json_text(&doc)).map_err(|e| write_error(dir, e))?;
        let mut written = vec![trace.clone(), dir.join("summary.json")];
        written.extend(write_report(&sc, &summary, trace, dir)?);
        crate::run_dir::finish_run_dir(dir, &written).map_err(RunError::Io)?;
    }
    print_json(&doc)?;
    // Always, not only at a terminal: a script's log should say it too.
    if let Some(w) = summary.kinematics_warning() {
        ipc::errln!("warning: {w}");
    }
    if !summary.faults.board_reported {
        ipc::errln!("note: no actuator frame arrived: the board's fault and receiver counts are not reported (null)");
    }
    print_table(&summary);
    Ok(())
}

/// The JSON summary of one run (also `off` and `on` of a `run`'s summary).
#[derive(Serialize)]
pub struct Summary {
    digest: String,
    complete: bool,
    link: &'static str,
    /// Over a link; `null` in-process.
    overruns: Option<u64>,
    p99_us: Option<f64>,
    timing: Option<Timing>,
    /// A board image's instruction counts per tick (`--link qemu`, and a
    /// board on a serial line that counts); `null` otherwise.
    board_instructions: Option<BoardInstructions>,
    model: &'static str,
    samples: u64,
    duration_s: f64,
    out: Option<String>,
    x_amplitude_m: f64,
    y_amplitude_m: f64,
    poincare_y_spread_m: f64,
    poincare_x_spread_m: f64,
    peak_y_m: f64,
    /// Whether the run stayed within the slab kinematics (peak |ẏ| below
    /// the limit, docs/model.md §3.5); `false`: its amplitudes are extrapolated.
    valid: bool,
    validity: KinematicValidity,
    controller: Controller,
    actuator: Actuator,
    peak_force_n: f64,
    peak_command_n: f64,
    limited_ticks: u64,
    /// `None`: no actuator frame arrived to say.
    fault_ticks: Option<u64>,
    status_seen: u16,
    faults: Faults,
}

/// What `valid` compares.
#[derive(Serialize)]
struct KinematicValidity {
    /// The vertical roll velocity at which the slab model refuses the state.
    limit_velocity_m_s: f64,
    /// The run's largest |ẏ|.
    peak_velocity_m_s: f64,
}

#[derive(Serialize)]
struct Controller {
    law: &'static str,
    velocity_gain_n_s_m: f32,
    delay_gain_n_m: f32,
    /// τ of the delayed law; `null` for the others.
    delay_s: Option<f64>,
    observer_gains: [f32; 2],
    target_damping_ratio: Option<f64>,
    loop_lag_deg: f64,
    force_limit_n: f32,
    bad_sample_tolerance: u16,
    stuck_samples: u16,
    /// `null` when the law is off (or the model could not be built).
    margins: Option<Margins>,
}

/// Stability margins; the infinite ones (no crossing) are `null`.
#[derive(Serialize)]
struct Margins {
    gain_margin_db: f64,
    gain_margin_hz: f64,
    phase_margin_deg: f64,
    crossover_hz: f64,
    delay_margin_s: f64,
}

#[derive(Serialize)]
struct Actuator {
    kind: &'static str,
    force_limit_n: f64,
    bandwidth_hz: f64,
    delay_samples: u16,
    hold_ticks: u32,
}

/// What was injected and what each receiving side counted.
#[derive(Serialize)]
struct Faults {
    sensor_link: SensorLink,
    actuator_link: ActuatorLink,
    held_ticks: u64,
    zeroed_ticks: u64,
    saturated_ticks: u64,
    failed_ticks: u64,
    dropout_ticks: u64,
    stuck_ticks: u64,
    /// `None`: the board's counts never arrived (its status rides on its
    /// actuator frames).
    bad_sample_ticks: Option<BadSamples>,
}

#[derive(Serialize)]
struct SensorLink {
    injected: Injected,
    /// `None`: the board's counts never arrived (not reported is not zero).
    detected_by_board: Option<RxCounters>,
}

#[derive(Serialize)]
struct ActuatorLink {
    injected: Injected,
    detected_by_host: RxCounters,
}

/// Latency and execution statistics of a run over a link.
#[derive(Serialize)]
struct Timing {
    ticks: u64,
    overruns: u64,
    grace_overruns: u64,
    late_answers: u64,
    late_starts: u64,
    start_lag_us: Distribution,
    grace_s: f64,
    response_budget_us: f64,
    latency_us: Distribution,
    p99_us: f64,
    host_exec_us: Distribution,
    firmware_exec_us: Distribution,
    firmware_pid: u32,
}

/// A board image's instructions per controller tick (`Answer.instructions`)
/// and per whole record (`Answer.handling`), against the board's tick.
#[derive(Serialize)]
struct BoardInstructions {
    p50: u32,
    p99: u32,
    max: u32,
    /// `max` over the cycles of one control period at 168 MHz (16,800 at
    /// 10 kHz), at one instruction per cycle.
    share_of_tick: f64,
    tick_cycles: f64,
    record_p50: u32,
    record_p99: u32,
    record_max: u32,
    count: usize,
}

impl BoardInstructions {
    fn new(sc: &Scenario, link: &LinkStats) -> Option<Self> {
        if link.board_instructions.is_empty() {
            return None;
        }
        let (ins, rec) = (sorted(&link.board_instructions), sorted(&link.board_handling));
        let q = |s: &[u32], p: f64| (1000.0 * percentile_us(s, p)).round() as u32;
        let tick_cycles = crate::link::board::BOARD_CLOCK_HZ / sc.plant.control_rate_hz;
        Some(Self {
            p50: q(&ins, 50.0),
            p99: q(&ins, 99.0),
            max: q(&ins, 100.0),
            share_of_tick: f64::from(q(&ins, 100.0)) / tick_cycles,
            tick_cycles,
            record_p50: q(&rec, 50.0),
            record_p99: q(&rec, 99.0),
            record_max: q(&rec, 100.0),
            count: ins.len(),
        })
    }
}

/// Percentiles of a set of durations.
#[derive(Serialize)]
struct Distribution {
    p50_us: f64,
    p99_us: f64,
    p99_9_us: f64,
    max_us: f64,
    count: usize,
}

impl Distribution {
    fn new(s: &Samples) -> Self {
        Self {
            p50_us: s.percentile_us(50.0),
            p99_us: s.percentile_us(99.0),
            p99_9_us: s.percentile_us(99.9),
            max_us: s.percentile_us(100.0),
            count: s.len(),
        }
    }
}

impl Timing {
    fn new(sc: &Scenario, link: &LinkStats) -> Self {
        Self {
            ticks: link.ticks,
            overruns: link.overruns,
            grace_overruns: link.grace_overruns,
            late_answers: link.late_answers,
            late_starts: link.late_starts,
            start_lag_us: Distribution::new(&link.start_lag_ns),
            grace_s: sc.link.grace_s,
            response_budget_us: 1e6 * sc.link.response_budget / sc.plant.control_rate_hz,
            latency_us: Distribution::new(&link.latency_ns),
            p99_us: link.latency_us(99.0),
            host_exec_us: Distribution::new(&link.host_exec_ns),
            firmware_exec_us: Distribution::new(&link.firmware_exec_ns),
            firmware_pid: link.firmware_pid,
        }
    }
}

impl Faults {
    fn new(f: &sim::FaultStats) -> Self {
        Self {
            sensor_link: SensorLink {
                injected: f.sensor_injected,
                detected_by_board: f.board_reported.then_some(f.board_rx),
            },
            actuator_link: ActuatorLink { injected: f.actuator_injected, detected_by_host: f.host_rx },
            held_ticks: f.held_ticks,
            zeroed_ticks: f.zeroed_ticks,
            saturated_ticks: f.saturated_ticks,
            failed_ticks: f.failed_ticks,
            dropout_ticks: f.dropout_ticks,
            stuck_ticks: f.stuck_ticks,
            bad_sample_ticks: f.board_reported.then_some(f.bad_samples),
        }
    }
}

impl Summary {
    pub fn new(sc: &Scenario, s: &sim::RunSummary, out: Option<&Path>) -> Self {
        let law = &s.design.board.law;
        let margins = match law.kind {
            LawKind::Off => None,
            _ => sim::build_model(&sc.plant).ok().map(|m| {
                let g = crate::design::margins(&s.design, &m);
                Margins {
                    gain_margin_db: g.gain_margin_db(),
                    gain_margin_hz: g.gain_margin_hz,
                    phase_margin_deg: g.phase_margin_deg,
                    crossover_hz: g.crossover_hz,
                    delay_margin_s: g.delay_margin_s,
                }
            }),
        };
        Self {
            digest: s.digest.clone(),
            complete: true,
            link: s.link_name,
            overruns: s.link.as_ref().map(|l| l.overruns),
            p99_us: s.link.as_ref().map(|l| l.latency_us(99.0)),
            timing: s.link.as_ref().map(|l| Timing::new(sc, l)),
            board_instructions: s.link.as_ref().and_then(|l| BoardInstructions::new(sc, l)),
            model: sc.plant.fidelity.as_str(),
            samples: s.samples,
            duration_s: s.duration_s,
            out: out.map(|p| p.display().to_string()),
            x_amplitude_m: s.x.amplitude(),
            y_amplitude_m: s.y.amplitude(),
            poincare_y_spread_m: s.y.strobe_spread(),
            poincare_x_spread_m: s.x.strobe_spread(),
            peak_y_m: s.peak_y_m,
            valid: s.kinematics_valid(),
            validity: KinematicValidity { limit_velocity_m_s: s.limit_ydot_m_s, peak_velocity_m_s: s.peak_ydot_m_s },
            controller: Controller {
                law: law.kind.as_str(),
                velocity_gain_n_s_m: law.velocity_gain_n_s_m,
                delay_gain_n_m: law.delay_gain_n_m,
                delay_s: (law.kind == LawKind::DelayedDisplacement)
                    .then(|| f64::from(law.delay_samples) * f64::from(law.period_s)),
                observer_gains: law.observer_gains,
                target_damping_ratio: s.design.target_damping_ratio,
                loop_lag_deg: s.design.loop_lag_rad.to_degrees(),
                force_limit_n: law.force_limit_n,
                bad_sample_tolerance: s.design.board.bad_sample_tolerance,
                stuck_samples: s.design.board.stuck_samples,
                margins,
            },
            actuator: Actuator {
                kind: sc.actuator.kind.as_str(),
                force_limit_n: s.design.actuator.force_limit_n,
                bandwidth_hz: s.design.actuator.bandwidth_hz,
                delay_samples: s.design.actuator.delay_samples,
                hold_ticks: sc.actuator.hold_ticks,
            },
            peak_force_n: s.peak_force_n,
            peak_command_n: s.peak_command_n,
            limited_ticks: s.limited_ticks,
            fault_ticks: s.faults.board_reported.then_some(s.fault_ticks),
            status_seen: s.status_seen,
            faults: Faults::new(&s.faults),
        }
    }
}

/// A compact table of the run on stderr, when a person is watching (stdout
/// keeps the JSON for programs).
fn print_table(s: &sim::RunSummary) {
    if !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        return;
    }
    let f = &s.faults;
    // What the board reports rides on its actuator frames: with none
    // arrived, its counts are unknown, not 0.
    let reported = |n: u64| if f.board_reported { n.to_string() } else { "not reported".into() };
    ipc::errln!("  steady amplitude   y {:.4e} m, x {:.4e} m", s.y.amplitude(), s.x.amplitude());
    ipc::errln!("  peak |ẏ|           {:.3} m/s, slab kinematics' limit {:.3} m/s", s.peak_ydot_m_s, s.limit_ydot_m_s);
    ipc::errln!(
        "  actuator           peak {:.3e} N, limited {} ticks, fault {} ticks",
        s.peak_force_n,
        s.limited_ticks,
        reported(s.fault_ticks)
    );
    if let Some(l) = &s.link {
        ipc::errln!(
            "  link               {}: {} ticks, overruns {}, round trip p50 {:.2} µs, p99 {:.2} µs",
            s.link_name,
            l.ticks,
            l.overruns,
            l.latency_us(50.0),
            l.latency_us(99.0)
        );
    }
    if f.any() {
        ipc::errln!(
            "  faults             board found {} of the sensor link, host {} of the actuator link; held {} ticks",
            reported(u64::from(f.board_rx.total())),
            f.host_rx.total(),
            f.held_ticks
        );
    }
    ipc::errln!("  digest             {}", s.digest);
}

/// The report of the run: its plots and `index.html` in `dir`.
/// Writes the report's plots and page; the files it wrote.
fn write_report(sc: &Scenario, s: &sim::RunSummary, trace: &Path, dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    let model = sim::build_model(&sc.plant)?;
    let d = &sc.plant.disturbance;
    let vertical = d.p2_n != 0.0 || d.p1_n == 0.0;
    let afc = if vertical {
        sim::resonance(sc, &model, Axis::Vertical).ok().map(|resonance| AfcPanel {
            resonance,
            sigma_range: (-40.0, 60.0),
            sigma: d.sigma2_rad_s,
            measured: vec![s.y.amplitude()],
        })
    } else {
        None
    };
    let law = match s.design.board.law.kind {
        shared::control::LawKind::Off => "control off".to_owned(),
        kind => format!("{} law", kind.as_str()),
    };
    let run = Trace::read(trace, &law).map_err(|e| write_error(trace, e))?;
    let report = Report {
        title: format!("mill-host simulate: {} model, {law}, {} link", sc.plant.fidelity.as_str(), s.link_name),
        summary: vec![
            ("vertical amplitude".into(), format!("{:.4} mm", 1e3 * s.y.amplitude())),
            ("horizontal amplitude".into(), format!("{:.3} µm", 1e6 * s.x.amplitude())),
            ("peak actuator force".into(), format!("{:.0} kN", 1e-3 * s.peak_force_n)),
            ("simulated".into(), format!("{} s, {} samples", s.duration_s, s.samples)),
            ("digest".into(), s.digest.clone()),
        ],
        runs: vec![(run, trace.to_path_buf())],
        drive_rad_s: model.modal.omega2_rad_s + d.sigma2_rad_s,
        afc,
        latency: s.link.as_ref(),
        gap: Some(model.gap),
        limits: Some(crate::report::Limits::new(&model, &sc.plant.disturbance)),
        files: vec!["summary.json".into()],
    };
    Ok(report.write(dir).map_err(|e| write_error(dir, e))?)
}
