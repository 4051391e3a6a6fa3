//! `mill-host run`: the main job. The scenario at the vertical primary
//! resonance with control off and on, the Eq. 43 curve beside them, a summary
//! table on stdout and a folder with the traces, `summary.json`, the plots and
//! `index.html`.

use super::common::outln;
use super::CliError;
use std::path::PathBuf;

use serde::Serialize;

use shared::control::LawKind;
use shared::{Axis, Words};

use super::coefficients;
use super::common::{json_text, read_trace, with_progress, write_error, Common, IpcPrefix, TraceFormatArg};
use crate::link::{self, percentile_us, sorted, LinkChoice, LinkRequest};
use crate::output::AtomicFile;
use crate::output::TraceFormat;
use crate::report::{AfcPanel, Report};
use crate::scenario::InputError;
use crate::scenario::Scenario;
use crate::sim::{self, RunError};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder: traces, summary, plots and index.html (default: runs/run-YYYYMMDD-HHMMSS).
    #[arg(long, visible_alias = "report", value_name = "DIR")]
    out_dir: Option<PathBuf>,
    /// Run the firmware in this process instead of over iceoryx2 (the same as --link inproc).
    #[arg(long, conflicts_with = "link")]
    inproc: bool,
    /// Where the firmware runs: its own process over iceoryx2 (default) or a socket, in this process, the board image under QEMU, or a board on a serial line.
    #[arg(long, value_parser = super::common::link_kinds())]
    link: Option<&'static link::Kind>,
    /// The serial line of --link serial (/dev/ttyACM0, /dev/ttyUSB0, a pty).
    #[arg(long, value_name = "PATH")]
    device: Option<PathBuf>,
    /// Speed of --link serial's line.
    #[arg(long, value_name = "N", default_value_t = crate::link::board::DEFAULT_BAUD)]
    baud: u32,
    /// Wait mode of the iceoryx2 link.
    #[arg(long, value_parser = super::common::wait_modes(), default_value = "poll")]
    wait: ipc::WaitMode,
    /// Do not pin host and firmware to CPUs 0 and 1.
    #[arg(long)]
    no_pin: bool,
    #[command(flatten)]
    trace: TraceFormatArg,
    /// Refused here: run makes two runs (control off, then on); serve one live with `mill-host simulate --live`.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = crate::sim::live::DEFAULT_ADDR)]
    live: Option<String>,
    #[command(flatten)]
    prefix: IpcPrefix,
    #[command(flatten)]
    common: Common,
}

pub fn main(a: Args) -> Result<(), CliError> {
    if let Some(addr) = &a.live {
        return Err(InputError(format!(
            "--live {addr}: run makes two runs (control off, then on) and a live view serves one: use mill-host simulate --live (--link ipc --pacing realtime for real time)"
        ))
        .into());
    }
    let sc = a.common.load()?;
    let word = if a.inproc { "inproc" } else { a.link.map_or("ipc", |k| k.word) };
    let request = LinkRequest {
        wait: a.wait,
        pin: !a.no_pin,
        prefix: a.prefix.ipc_prefix,
        device: a.device,
        baud: a.baud,
        ..LinkRequest::default()
    };
    let kind = link::kind(word).ok_or_else(|| InputError(format!("--link {word}: unknown")))?;
    let opts = kind.choose(&request).map_err(|e| InputError(e.message))?;
    let title = format!("{}, vertical primary resonance", a.common.scenario_name());
    run(&sc, &title, a.out_dir, opts, a.trace.format)
}

/// `summary.json` of a run.
#[derive(Serialize)]
struct Summary {
    /// The scenario's name and what the run does with it.
    scenario: String,
    link: &'static str,
    coefficients: coefficients::Summary,
    off: crate::summary::Summary,
    on: crate::summary::Summary,
    analytic_stable_amplitudes_m: Vec<f64>,
    /// Both runs within the slab kinematics (each run's own `valid`).
    valid: bool,
    suppression_db: f64,
    wall_time_per_tick_us: f64,
}

/// The job, titled `title`: control off, then on, the Eq. 43 curve, the summary and the report.
fn run(
    sc: &Scenario,
    title: &str,
    out_dir: Option<PathBuf>,
    link: LinkChoice,
    format: TraceFormat,
) -> Result<(), CliError> {
    let [trace_off, trace_on] = ["trace-off", "trace-on"].map(|t| format!("{t}.{}", format.extension()));
    let model = sim::build_model(&sc.plant)?;
    let r = sim::resonance(sc, &model, Axis::Vertical)?;
    // Control off, then on: the scenario's law, or velocity feedback when it names none.
    let mut off = sc.clone();
    off.controller.law = LawKind::Off;
    let mut on = sc.clone();
    if on.controller.law == LawKind::Off {
        on.controller.law = LawKind::Velocity;
    }
    // Both runs' inputs are checked before the first starts.
    sim::check_controller_timing(&on)?;
    // Only now, with the inputs checked, does an earlier run in the folder go.
    let dir = crate::run_dir::create_run_dir(out_dir.as_deref(), &[&trace_off, &trace_on], &[])
        .map_err(|e| InputError(e.to_string()))?;
    let total = off.periods(off.duration_s) + on.periods(on.duration_s);
    let (s_off, s_on) = with_progress("run", total, || {
        let s_off = sim::simulate_as(&off, &link, Some(&dir.join(&trace_off)), format)?;
        let s_on = sim::simulate_as(&on, &link, Some(&dir.join(&trace_on)), format)?;
        Ok::<_, CliError>((s_off, s_on))
    })?;
    // The loops alone: not the firmware's build on first use, nor its start.
    let wall = s_off.loop_s + s_on.loop_s;
    let sigma = sc.plant.disturbance.sigma2_rad_s;
    let validity = sim::Validity::new(&model, &r, shared::Axis::Vertical);
    let mut afc = String::from("sigma_rad_s,amplitude_m,stable,valid\n");
    for i in 0..=400 {
        let s = -40.0 + 0.25 * i as f64;
        for b in r.roots(s) {
            afc.push_str(&format!("{s:?},{:?},{},{}\n", b.amplitude_m, b.stable, validity.valid(s, b.amplitude_m)));
        }
    }
    AtomicFile::write_all(&dir.join("afc.csv"), &afc).map_err(|e| write_error(&dir, e))?;
    let analytic: Vec<f64> = r.roots(sigma).iter().filter(|b| b.stable).map(|b| b.amplitude_m).collect();
    let suppression_db = 20.0 * (s_on.y.amplitude() / s_off.y.amplitude()).log10();
    let g = crate::sampled_loop::margins(&s_on.design, &model);
    let ticks = (s_off.samples + s_on.samples) as f64;
    let doc = Summary {
        scenario: title.to_string(),
        link: s_on.link_name,
        coefficients: coefficients::Summary::new(sc, &model),
        off: crate::summary::Summary::new(&off, &s_off, Some(&dir.join(&trace_off))),
        on: crate::summary::Summary::new(&on, &s_on, Some(&dir.join(&trace_on))),
        analytic_stable_amplitudes_m: analytic.clone(),
        valid: s_off.kinematics_valid() && s_on.kinematics_valid(),
        suppression_db,
        wall_time_per_tick_us: 1e6 * wall / ticks,
    };
    AtomicFile::write_all(&dir.join("summary.json"), &json_text(&doc)).map_err(|e| write_error(&dir, e))?;
    let c = &model.modal;
    let law = &s_on.design.board.law;
    let read = |name: &str, label: &str| {
        let path = dir.join(name);
        read_trace(&path, format, label).map(|t| (t, path.clone()))
    };
    let report = Report {
        title: format!("mill-host run: {title} (σ2 = {sigma} rad/s)"),
        summary: vec![
            ("suppression".into(), format!("{suppression_db:.1} dB ({} law)", law.law.kind().as_str())),
            ("amplitude, control off".into(), format!("{:.4} mm", 1e3 * s_off.y.amplitude())),
            ("amplitude, control on".into(), format!("{:.4} mm", 1e3 * s_on.y.amplitude())),
            (
                "Eq. 43 amplitude".into(),
                analytic.iter().map(|a| format!("{:.4} mm", 1e3 * a)).collect::<Vec<_>>().join(" / "),
            ),
            ("peak actuator force".into(), format!("{:.0} kN", 1e-3 * s_on.peak_force_n)),
            ("margins".into(), format!("gain {:.1} dB, phase {:.0}°", g.gain_margin_db(), g.phase_margin_deg)),
            ("link".into(), s_on.link_name.to_string()),
            ("wall time per tick".into(), format!("{:.2} µs", 1e6 * wall / ticks)),
        ],
        runs: vec![read(&trace_off, "control off")?, read(&trace_on, "control on")?],
        drive_rad_s: c.omega2_rad_s + sigma,
        afc: Some(AfcPanel {
            resonance: r,
            sigma_range: (-40.0, 60.0),
            sigma,
            measured: vec![s_off.y.amplitude(), s_on.y.amplitude()],
        }),
        latency: s_on.link.as_ref(),
        gap: Some(model.gap),
        limits: Some(crate::report::Limits::new(&model, &sc.plant.disturbance)),
        files: vec!["summary.json".into(), "afc.csv".into()],
    };
    let mut written: Vec<PathBuf> =
        [&trace_off, &trace_on, "afc.csv", "summary.json"].iter().map(|f| dir.join(f)).collect();
    written.extend(report.write(&dir).map_err(|e| write_error(&dir, e))?);
    crate::run_dir::finish_run_dir(&dir, &written).map_err(|e| RunError::Io(e.to_string()))?;
    outln!("mill-host run: {title} (σ2 = {sigma} rad/s, P2 = {:.3e} N)", sc.plant.disturbance.p2_n)?;
    outln!(
        "  plant              {} model, {} Hz control, {} sub-steps, {} s per run",
        sc.plant.fidelity.as_str(),
        sc.plant.control_rate_hz,
        sc.plant.substeps,
        sc.duration_s
    )?;
    outln!(
        "  mode               ω2 = {:.2} rad/s ({:.2} Hz), ζ2 = {:.4}; Eq. 43 amplitude {}",
        c.omega2_rad_s,
        c.omega2_rad_s / std::f64::consts::TAU,
        c.alpha2_1_s / (2.0 * c.omega2_rad_s),
        analytic.iter().map(|a| format!("{a:.4e} m")).collect::<Vec<_>>().join(" / ")
    )?;
    let transport = match (&s_on.link, s_on.link_name) {
        (Some(l), "qemu") => format!("board image under qemu-system-arm (pid {}), lockstep", l.firmware_pid),
        (Some(_), "serial") => "board on a serial line, lockstep".to_string(),
        (Some(l), name) => format!(
            "mill-firmware process (pid {}) over {}, lockstep",
            l.firmware_pid,
            if name == "uds" { "a Unix socket" } else { "iceoryx2" }
        ),
        (None, _) => "firmware in-process over the frame codec".to_string(),
    };
    outln!(
        "  controller         {} law ({}), {} actuator, {transport}",
        law.law.kind().as_str(),
        crate::design::describe(law),
        on.actuator.kind.as_str()
    )?;
    outln!("                     control off        control on")?;
    outln!(
        "  steady amplitude   {:<18} {:<18} {:+.1} dB",
        format!("{:.4e} m", s_off.y.amplitude()),
        format!("{:.4e} m", s_on.y.amplitude()),
        suppression_db
    )?;
    outln!(
        "  peak |ẏ|           {:<18} {:<18} limit {:.3} m/s (slab kinematics)",
        format!("{:.3} m/s", s_off.peak_ydot_m_s),
        format!("{:.3} m/s", s_on.peak_ydot_m_s),
        s_on.limit_ydot_m_s
    )?;
    for (name, s) in [("control off", &s_off), ("control on", &s_on)] {
        if let Some(w) = s.kinematics_warning() {
            outln!("  warning            {name}: {w}")?;
        }
    }
    outln!(
        "  peak force         {:<18} {:<18} limit {:.2e} N",
        format!("{:.3e} N", s_off.peak_force_n),
        format!("{:.3e} N", s_on.peak_force_n),
        s_on.design.actuator.force_limit_n
    )?;
    outln!(
        "  Poincaré spread    {:<18} {:<18} (0: single-period)",
        format!("{:.2e} m", s_off.y.strobe_spread()),
        format!("{:.2e} m", s_on.y.strobe_spread())
    )?;
    outln!(
        "  margins            gain {:.1} dB at {:.0} Hz, phase {:.0}° at {:.0} Hz",
        g.gain_margin_db(),
        g.gain_margin_hz,
        g.phase_margin_deg,
        g.crossover_hz
    )?;
    if s_on.faults.any() {
        let f = &s_on.faults;
        // No actuator frame arrived: the board's counts are unknown, not 0.
        let board = if f.board_reported {
            format!(
                "board found {} missing, {} corrupt, {} duplicate, {} late",
                f.board_rx.missing, f.board_rx.corrupt, f.board_rx.duplicate, f.board_rx.late
            )
        } else {
            "board's counts not reported".to_string()
        };
        outln!(
            "  faults             sensor link: {board}; actuator link: host found {} missing, {} corrupt, {} duplicate, {} late; held {} ticks, zeroed {}",
            f.host_rx.missing,
            f.host_rx.corrupt,
            f.host_rx.duplicate,
            f.host_rx.late,
            f.held_ticks,
            f.zeroed_ticks
        )?;
    }
    if !s_on.faults.board_reported || !s_off.faults.board_reported {
        ipc::errln!("note: no actuator frame arrived: the board's fault and receiver counts are not reported (null)");
    }
    match &s_on.link {
        Some(l) => {
            let (lat, hx, fx) = (&l.latency_ns, &l.host_exec_ns, &l.firmware_exec_ns);
            outln!(
                "  round trip         p50 {:.2} µs, p99 {:.2} µs, p99.9 {:.2} µs, max {:.1} µs over {} ticks",
                lat.percentile_us(50.0),
                lat.percentile_us(99.0),
                lat.percentile_us(99.9),
                lat.percentile_us(100.0),
                l.ticks
            )?;
            outln!(
                "  execution          host p50 {:.2} µs (p99 {:.2}), firmware p50 {:.2} µs (p99 {:.2}); {:.2} µs per tick in all",
                hx.percentile_us(50.0),
                hx.percentile_us(99.0),
                fx.percentile_us(50.0),
                fx.percentile_us(99.0),
                1e6 * wall / ticks
            )?;
            if !l.board_instructions.is_empty() {
                let (ins, rec) = (sorted(&l.board_instructions), sorted(&l.board_handling));
                let q = |s: &[u32], p: f64| 1000.0 * percentile_us(s, p);
                outln!(
                    "  board              controller tick p50 {:.0}, p99 {:.0}, max {:.0} instructions ({:.1} % of the {:.0}-cycle tick at 168 MHz); whole record p50 {:.0}, max {:.0}",
                    q(&ins, 50.0),
                    q(&ins, 99.0),
                    q(&ins, 100.0),
                    100.0 * q(&ins, 100.0) / (crate::link::board::BOARD_CLOCK_HZ / sc.plant.control_rate_hz),
                    crate::link::board::BOARD_CLOCK_HZ / sc.plant.control_rate_hz,
                    q(&rec, 50.0),
                    q(&rec, 100.0)
                )?;
            }
        }
        None => outln!(
            "  cycle              {:.2} µs per control tick in-process (plant + sensors + codec + firmware)",
            1e6 * wall / ticks
        )?,
    }
    outln!(
        "  outputs            {}/{{index.html, {trace_off}, {trace_on}, afc.csv, summary.json, *.svg}}",
        dir.display()
    )?;
    Ok(())
}
