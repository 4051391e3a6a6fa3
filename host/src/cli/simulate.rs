//! `mill-host simulate`: one time-domain run over the chosen link, its JSON
//! summary, and optionally a report folder.

use std::path::{Path, PathBuf};

use shared::{Axis, Words};

use super::common::{
    check_out, json_text, print_json, read_trace, with_progress, write_error, Common, LinkArgs, TraceFormatArg,
};
use super::CliError;
use crate::output::AtomicFile;
use crate::output::TraceFormat;
use crate::report::{AfcPanel, Report};
use crate::scenario::{InputError, Scenario};
use crate::sim::{self, RunError};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    link: LinkArgs,
    /// Trace file (t_s,x_m,y_m,z_m,xdot_m_s,ydot_m_s,u_y_n,u_cmd_n,y_meas_m,ydd_meas_m_s2,status), in --trace-format; the digest is computed either way.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Report folder: the trace (trace.csv or trace.mcap, unless --out names it), summary.json, plots and index.html.
    #[arg(long, value_name = "DIR")]
    report: Option<PathBuf>,
    #[command(flatten)]
    trace: TraceFormatArg,
    /// Serve the run live to Foxglove (its WebSocket protocol) on ADDR (default 127.0.0.1:8765; port 0: any free one, printed on stderr): the trace's channels at 500 Hz of simulated time (every 20th tick at 10 kHz), the law's gain as a parameter (a change is a retune at the next tick boundary, in the trace's law_crc column); the loop never waits for the view: a full queue drops samples, counted on stderr.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = sim::live::DEFAULT_ADDR)]
    live: Option<String>,
    #[command(flatten)]
    common: Common,
}

pub fn main(a: Args) -> Result<(), CliError> {
    let sc = a.common.load()?;
    let opts = a.link.choice()?;
    let live_addr = a.live.as_deref().map(sim::live::parse_addr).transpose()?;
    // A trace the user named may replace a file of theirs; the default one may not.
    let named = a.out.is_some();
    let out = match (&a.out, &a.report) {
        (None, Some(dir)) => Some(dir.join(format!("trace.{}", a.trace.format.extension()))),
        _ => a.out,
    };
    // Listening before any file is made: a port in use leaves nothing behind.
    let live = live_addr.map(|addr| start_live(&sc, addr)).transpose()?;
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
            Some(crate::run_dir::create_run_dir(Some(dir), names, user).map_err(|e| InputError(e.to_string()))?)
        }
        None => None,
    };
    check_out(out.as_deref())?;
    let summary = with_progress("simulate", sc.periods(sc.duration_s), || match live {
        None => sim::simulate_as(&sc, &opts, out.as_deref(), a.trace.format),
        Some(live) => {
            let rate_hz = live.rate_hz();
            let (summary, report) = sim::simulate_live(&sc, &opts, out.as_deref(), a.trace.format, live)?;
            ipc::errln!(
                "live: {} samples served at {rate_hz} Hz ({} messages), {} dropped (queue full); live thread {:.1} ms CPU",
                report.served,
                4 * report.served,
                report.dropped,
                1e3 * report.cpu_s
            );
            Ok(summary)
        }
    })?;
    let doc = crate::summary::Summary::new(&sc, &summary, out.as_deref());
    if let (Some(dir), Some(trace)) = (&report, &out) {
        AtomicFile::write_all(&dir.join("summary.json"), &json_text(&doc)).map_err(|e| write_error(dir, e))?;
        let mut written = vec![trace.clone(), dir.join("summary.json")];
        written.extend(write_report(&sc, &summary, trace, a.trace.format, dir)?);
        crate::run_dir::finish_run_dir(dir, &written).map_err(|e| RunError::Io(e.to_string()))?;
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

/// The live view of a run of `sc` on `addr`, listening; its address on
/// stderr, in one line a program can wait for.
fn start_live(sc: &Scenario, addr: std::net::SocketAddr) -> Result<sim::live::LiveServer, CliError> {
    sim::check_controller_timing(sc)?;
    let model = sim::build_model(&sc.plant)?;
    let law = crate::design::design(sc, &model)?.board.law.law;
    let live = sim::live::LiveServer::start(sc, &law, addr)?;
    let parameter =
        sim::live::GainParameter::of(&law).map_or("none (the law is off)".to_string(), |g| g.name.to_string());
    ipc::errln!(
        "live: ws://{} (Foxglove WebSocket; every {} ticks, {} Hz of simulated time; parameter {parameter})",
        live.addr(),
        live.every(),
        live.rate_hz()
    );
    Ok(live)
}

/// The JSON summary of one run (also `off` and `on` of a `run`'s summary).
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
fn write_report(
    sc: &Scenario,
    s: &sim::RunSummary,
    trace: &Path,
    format: TraceFormat,
    dir: &Path,
) -> Result<Vec<PathBuf>, CliError> {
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
    let law = match s.design.board.law.law.kind() {
        shared::control::LawKind::Off => "control off".to_owned(),
        kind => format!("{} law", kind.as_str()),
    };
    let run = read_trace(trace, format, &law)?;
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
