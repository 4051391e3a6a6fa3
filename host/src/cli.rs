//! The command line: parsing, dispatch, output, exit codes.
//!
//! Exit codes: 0 success; 1 the run failed (plant left its domain, an output
//! could not be written, too many overruns); 2 bad input (usage, scenario
//! syntax, unknown key, out-of-range or non-physical value); 3 the peer failed
//! (the firmware process died, hung or fell silent); 130 stopped by Ctrl-C or
//! SIGTERM (the trace so far kept as incomplete). Errors are one line on
//! stderr.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand, ValueEnum};
use serde_json::{json, Value};

use shared::coefficients::{A_NAMES, B_NAMES};
use shared::control::LawKind;
use shared::plant::{Fidelity, Model};
use shared::resonance::PrimaryResonance;

use crate::report::{AfcPanel, Report, Trace};

use crate::link::{percentile_us, sorted, EndpointKind, LinkOptions, LinkStats, Pacing};
use crate::output::AtomicFile;
use crate::scenario::{InputError, Kind, Scenario, KEYS};
use crate::sim::{self, Direction, RunError};
use ipc::WaitMode;

/// Exit code of a failed run.
pub const EXIT_RUN_FAILED: i32 = 1;
/// Exit code of bad input.
pub const EXIT_BAD_INPUT: i32 = 2;
/// Exit code of a failed peer (the firmware died, hung or fell silent).
pub const EXIT_PEER_FAILED: i32 = 3;
/// Exit code of a run stopped by Ctrl-C or SIGTERM (128 + SIGINT).
pub const EXIT_INTERRUPTED: i32 = 130;

#[derive(Parser, Debug)]
#[command(
    name = "mill-host",
    version,
    about = "Controller-in-the-loop simulator of rolling-mill chatter (1780 hot strip mill, mixed lubrication)",
    after_help = "Examples:\n  mill-host run\n  mill-host coefficients --json\n  mill-host afc --axis vertical --sigma=-30:60:181 --set force.b7=1.87e16 --out afc.csv\n  mill-host simulate --out trace.csv --set disturbance.sigma2_rad_s=5\n\nExit codes: 0 success, 1 run failed, 2 bad input, 3 firmware process failed, 130 interrupted."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args, Debug, Clone)]
struct Common {
    /// Scenario file (TOML); the built-in 1780-mill scenario when absent.
    #[arg(long, global = true, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Override one scenario key, e.g. --set force.b7=1.87e16 (repeatable; see `mill-host keys`).
    #[arg(long = "set", global = true, value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Axis {
    Vertical,
    Horizontal,
}

impl Axis {
    fn index(self) -> usize {
        match self {
            Self::Horizontal => 0,
            Self::Vertical => 1,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Self::Horizontal => "horizontal",
            Self::Vertical => "vertical",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum LinkKind {
    /// The plant and the firmware in one process, through the same frames.
    Inproc,
    /// The firmware as its own process (`mill-firmware`), over iceoryx2.
    Ipc,
    /// The firmware as its own process, over a Unix domain socket.
    Uds,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum PacingArg {
    /// Wait for every answer: bit-identical to in-process.
    Lockstep,
    /// Absolute deadlines at the control rate; late answers are overruns.
    Realtime,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum WaitArg {
    /// Busy-poll (dedicated cores).
    Poll,
    /// Block on iceoryx2 events (shared machines).
    Event,
    /// Spin 50 µs, then block on iceoryx2 events.
    Hybrid,
}

/// How the firmware is reached.
#[derive(clap::Args, Debug, Clone)]
struct LinkArgs {
    /// Transport between plant and firmware.
    #[arg(long, value_enum, default_value_t = LinkKind::Inproc)]
    link: LinkKind,
    /// Pacing of an ipc run.
    #[arg(long, value_enum, default_value_t = PacingArg::Lockstep)]
    pacing: PacingArg,
    /// How both ends wait for a frame.
    #[arg(long, value_enum, default_value_t = WaitArg::Poll)]
    wait: WaitArg,
    /// Do not pin host and firmware to CPUs 0 and 1.
    #[arg(long)]
    no_pin: bool,
    /// iceoryx2 prefix of the run's resources.
    #[arg(long, value_name = "PREFIX", default_value = ipc::iceoryx::DEFAULT_PREFIX)]
    ipc_prefix: String,
    /// Run id: the services are mill/<RUN_ID>/… (default: generated).
    #[arg(long, value_name = "RUN_ID")]
    run_id: Option<String>,
}

impl LinkArgs {
    fn options(&self, sc: &Scenario) -> Result<Option<LinkOptions>, InputError> {
        if self.link == LinkKind::Inproc {
            if self.pacing == PacingArg::Realtime {
                return Err(InputError(
                    "--pacing realtime needs --link ipc or uds: in-process runs are lockstep".into(),
                ));
            }
            return Ok(None);
        }
        if let Some(id) = &self.run_id {
            if id.is_empty() || !id.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
                return Err(InputError(format!("--run-id {id:?}: use letters, digits, '-' and '_'")));
            }
        }
        let mut o = sc.link.clone();
        o.endpoint = if self.link == LinkKind::Uds { EndpointKind::Uds } else { EndpointKind::Iceoryx2 };
        o.pacing = if self.pacing == PacingArg::Realtime { Pacing::Realtime } else { Pacing::Lockstep };
        o.wait = match self.wait {
            WaitArg::Poll => WaitMode::Poll,
            WaitArg::Event => WaitMode::Event,
            WaitArg::Hybrid => WaitMode::Hybrid,
        };
        o.pin = !self.no_pin;
        o.prefix = self.ipc_prefix.clone();
        o.run_id = self.run_id.clone();
        Ok(Some(o))
    }
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The main job: the default scenario at the vertical primary resonance, with a summary table and an output folder.
    #[command(after_help = "Example:\n  mill-host run --out-dir runs/today")]
    Run {
        /// Output folder: traces, summary, plots and index.html (default: runs/run-YYYYMMDD-HHMMSS).
        #[arg(long, visible_alias = "report", value_name = "DIR")]
        out_dir: Option<PathBuf>,
        /// Run the firmware in this process instead of over iceoryx2.
        #[arg(long)]
        inproc: bool,
        /// Wait mode of the iceoryx2 link.
        #[arg(long, value_enum, default_value_t = WaitArg::Poll)]
        wait: WaitArg,
        /// Do not pin host and firmware to CPUs 0 and 1.
        #[arg(long)]
        no_pin: bool,
        /// iceoryx2 prefix of the run's resources.
        #[arg(long, value_name = "PREFIX", default_value = ipc::iceoryx::DEFAULT_PREFIX)]
        ipc_prefix: String,
        #[command(flatten)]
        common: Common,
    },
    /// One time-domain run; prints a JSON summary with the trace digest.
    #[command(
        after_help = "Examples:\n  mill-host simulate --out trace.csv --set sim.duration_s=1 --set sim.model=full\n  mill-host simulate --link ipc --pacing realtime --set controller.law=velocity\n  mill-host simulate --set controller.law=velocity --set fault.sensor_drop=0.01 --set fault.actuator_corrupt=0.01   # the summary's \"faults\""
    )]
    Simulate {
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
    },
    /// The equilibrium and the Taylor coefficients a1..a7, b1..b7 (Eq. 27) derived from the force model.
    #[command(after_help = "Example:\n  mill-host coefficients --json --set lubrication.contact_ratio=0.7")]
    Coefficients {
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        common: Common,
    },
    /// Amplitude–frequency curve of the primary resonance (Eq. 43): every real root, with its stability.
    #[command(
        after_help = "Example:\n  mill-host afc --axis vertical --sigma=-20:60:401 --set force.b7=1.87e16 --out afc.csv"
    )]
    Afc {
        /// Which axis.
        #[arg(long, value_enum)]
        axis: Axis,
        /// Detuning range MIN:MAX:N in rad/s (write --sigma=-20:60:401 for a negative MIN).
        #[arg(long, value_name = "MIN:MAX:N", allow_hyphen_values = true)]
        sigma: String,
        /// CSV sigma_rad_s,amplitude_m,stable, one row per real root.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// The same curve by time-domain simulation, the detuning stepped up and down (jumps and hysteresis).
    #[command(
        after_help = "Example:\n  mill-host sweep --axis vertical --sigma=-10:50:31 --set force.b7=1.87e16 --out sweep.csv"
    )]
    Sweep {
        /// Which axis.
        #[arg(long, value_enum)]
        axis: Axis,
        /// Detuning range MIN:MAX:N in rad/s.
        #[arg(long, value_name = "MIN:MAX:N", allow_hyphen_values = true)]
        sigma: String,
        /// CSV sigma_rad_s,direction,amplitude_m.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// Every scenario of scenarios/ against its golden digest in golden/ (in parallel).
    #[command(
        after_help = "Examples:\n  mill-host regress\n  mill-host regress --bless      # after a deliberate change\n  mill-host regress --threads 1"
    )]
    Regress {
        /// Write the golden files from this run instead of checking.
        #[arg(long)]
        bless: bool,
        /// Worker threads (default: the CPUs).
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
        /// Folder of the scenarios.
        #[arg(long, value_name = "DIR", default_value = "scenarios")]
        scenarios: PathBuf,
        /// Folder of the golden files.
        #[arg(long, value_name = "DIR", default_value = "golden")]
        golden: PathBuf,
    },
    /// One of the paper's parameter studies (Figs. 8–16): Eq. 43 and time-domain sweeps for each value, and which of the paper's claims they support.
    #[command(
        after_help = "Studies: contact-ratio (Fig. 8), b2 (9), b4 (10), b7 (11), c2 (12), f2 (13), f1 (14), a1 (15), a3 (16), or all.\n\nExamples:\n  mill-host study b7 --out studies\n  mill-host study all --out studies --points 21\n  mill-host study c2 --out studies --set sweep.settle_s=3   # longer settling per sweep point"
    )]
    Study {
        /// Study name, or `all`.
        name: String,
        /// Output folder: NAME.csv (series,sigma_rad_s,amplitude_m,stable,source) and NAME.svg.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Sweep detunings per direction.
        #[arg(long, value_name = "N", default_value_t = 26)]
        points: usize,
        #[command(flatten)]
        common: Common,
    },
    /// Measures the closed loop over iceoryx2 (each wait) and a Unix domain socket, the bare transport, and the in-process speed, in one run on the pinned cores.
    #[command(after_help = "Examples:\n  mill-host bench\n  mill-host bench --json > bench.json")]
    Bench {
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        /// iceoryx2 prefix of the runs' resources.
        #[arg(long, value_name = "PREFIX", default_value = ipc::iceoryx::DEFAULT_PREFIX)]
        ipc_prefix: String,
        #[command(flatten)]
        common: Common,
    },
    /// Lists every scenario key with its range.
    #[command(after_help = "Examples:\n  mill-host keys\n  mill-host keys | grep fault.")]
    Keys,
}

/// Runs the command line; returns the exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if !e.use_stderr() => {
            let _ = e.print(); // --help, --version
            return 0;
        }
        Err(e) => {
            // One line: clap's message without the usage block.
            let text = e.to_string();
            let line: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .collect();
            eprintln!("{}", line.join(" "));
            return EXIT_BAD_INPUT;
        }
    };
    // Ctrl-C and SIGTERM stop a run at the next tick: the trace so far is
    // kept as NAME.incomplete.csv, the firmware is told to stop and reaped.
    let _ = ctrlc::set_handler(|| sim::INTERRUPTED.store(true, std::sync::atomic::Ordering::Relaxed));
    match dispatch(cli.command) {
        Ok(()) => 0,
        Err(e @ RunError::Interrupted { .. }) => {
            eprintln!("error: {e}");
            EXIT_INTERRUPTED
        }
        Err(RunError::Input(e)) => {
            eprintln!("error: {e}");
            EXIT_BAD_INPUT
        }
        Err(e @ RunError::Peer { .. }) => {
            eprintln!("error: {e}");
            EXIT_PEER_FAILED
        }
        Err(e) => {
            eprintln!("error: {e}");
            EXIT_RUN_FAILED
        }
    }
}

fn load(common: &Common) -> Result<Scenario, InputError> {
    Scenario::load(common.scenario.as_deref(), &common.sets)
}

fn dispatch(cmd: Command) -> Result<(), RunError> {
    match cmd {
        Command::Run { out_dir, inproc, wait, no_pin, ipc_prefix, common } => {
            let sc = load(&common)?;
            let link = LinkArgs {
                link: if inproc { LinkKind::Inproc } else { LinkKind::Ipc },
                pacing: PacingArg::Lockstep,
                wait,
                no_pin,
                ipc_prefix,
                run_id: None,
            };
            let opts = link.options(&sc)?;
            run(&sc, out_dir, opts)
        }
        Command::Simulate { link, out, report, common } => {
            let sc = load(&common)?;
            let opts = link.options(&sc)?;
            let out = match (&out, &report) {
                (None, Some(dir)) => Some(dir.join("trace.csv")),
                _ => out,
            };
            if let Some(dir) = &report {
                std::fs::create_dir_all(dir).map_err(|e| write_error(dir, e))?;
            }
            check_out(out.as_deref())?;
            let summary = with_progress("simulate", sc.periods(sc.duration_s), || simulate(&sc, opts, out.as_deref()))?;
            let doc = simulate_json(&sc, &summary, out.as_deref());
            if let (Some(dir), Some(trace)) = (&report, &out) {
                let text = serde_json::to_string_pretty(&doc).unwrap_or_default();
                AtomicFile::write_all(&dir.join("summary.json"), &text).map_err(|e| write_error(dir, e))?;
                simulate_report(&sc, &summary, trace, dir)?;
            }
            print_json(&doc);
            print_simulate_table(&summary);
            Ok(())
        }
        Command::Coefficients { json, common } => {
            let sc = load(&common)?;
            let model = sim::build_model(&sc.plant)?;
            let v = coefficients_json(&sc, &model);
            if json {
                print_json(&v);
            } else {
                print_coefficients(&model, &sc);
            }
            Ok(())
        }
        Command::Afc { axis, sigma, out, common } => {
            let sc = load(&common)?;
            let sigmas = parse_range(&sigma)?;
            check_out(Some(&out))?;
            let model = sim::build_model(&sc.plant)?;
            let r = resonance(&sc, &model, axis)?;
            let mut csv = String::from("sigma_rad_s,amplitude_m,stable\n");
            let mut rows = 0;
            for s in &sigmas {
                for b in r.roots(*s) {
                    csv.push_str(&format!("{s:?},{:?},{}\n", b.amplitude_m, b.stable));
                    rows += 1;
                }
            }
            AtomicFile::write_all(&out, &csv).map_err(|e| write_error(&out, e))?;
            print_json(&json!({
                "axis": axis.name(),
                "out": out.display().to_string(),
                "rows": rows,
                "omega_rad_s": r.omega_rad_s,
                "alpha_1_s": r.alpha_1_s,
                "cubic_1_m2_s2": r.cubic_1_m2_s2,
                "forcing_m_s2": r.forcing_m_s2,
                "peak": r.peak().map(|p| json!({"sigma_rad_s": p.sigma_rad_s, "amplitude_m": p.amplitude_m})),
                "jump_points": jump_json(&r),
            }));
            let jumps = r.jump_points().map(|[a, b]| (a.sigma_rad_s, b.sigma_rad_s));
            terminal_table(&[
                (
                    "peak".into(),
                    r.peak().map_or("none".into(), |p| {
                        format!("{:.4e} m at σ = {:.2} rad/s", p.amplitude_m, p.sigma_rad_s)
                    }),
                ),
                (
                    "three roots".into(),
                    jumps.map_or("nowhere (no jump)".into(), |(a, b)| format!("σ from {a:.2} to {b:.2} rad/s")),
                ),
                ("rows".into(), format!("{rows} in {}", out.display())),
            ]);
            Ok(())
        }
        Command::Sweep { axis, sigma, out, common } => {
            let sc = load(&common)?;
            let sigmas = parse_range(&sigma)?;
            check_out(Some(&out))?;
            let model = sim::build_model(&sc.plant)?;
            let r = resonance(&sc, &model, axis)?;
            let total = 2 * sigmas.len() as u64 * (sc.periods(sc.settle_s) + sc.periods(sc.measure_s));
            let points = with_progress("sweep", total, || sim::sweep(&sc, axis.index(), &sigmas))?;
            let mut csv = String::from("sigma_rad_s,direction,amplitude_m\n");
            for p in &points {
                csv.push_str(&format!("{:?},{},{:?}\n", p.sigma_rad_s, p.direction.as_str(), p.amplitude_m));
            }
            AtomicFile::write_all(&out, &csv).map_err(|e| write_error(&out, e))?;
            let step = |d| {
                sim::largest_step(&points, d).map(|(s0, s1, a0, a1)| {
                    json!({"from_sigma_rad_s": s0, "to_sigma_rad_s": s1, "from_amplitude_m": a0, "to_amplitude_m": a1})
                })
            };
            print_json(&json!({
                "axis": axis.name(),
                "out": out.display().to_string(),
                "points": points.len(),
                "largest_step_up": step(Direction::Up),
                "largest_step_down": step(Direction::Down),
                "analytic_jump_points": jump_json(&r),
                "settle_s": sc.settle_s,
                "measure_s": sc.measure_s,
            }));
            let show = |d| {
                sim::largest_step(&points, d).map_or("none".into(), |(s0, s1, a0, a1)| {
                    format!("{a0:.3e} m → {a1:.3e} m between σ = {s0:.2} and {s1:.2} rad/s")
                })
            };
            terminal_table(&[
                ("largest step up".into(), show(Direction::Up)),
                ("largest step down".into(), show(Direction::Down)),
                ("points".into(), format!("{} in {}", points.len(), out.display())),
            ]);
            Ok(())
        }
        Command::Bench { json, ipc_prefix, common } => {
            let sc = load(&common)?;
            let b = crate::bench::run(&sc, &ipc_prefix)?;
            if json {
                print_json(&serde_json::to_value(&b).unwrap_or_default());
            } else {
                print!("{}", b.table());
            }
            Ok(())
        }
        Command::Study { name, out, points, common } => {
            let sc = load(&common)?;
            if !(2..=1000).contains(&points) {
                return Err(InputError(format!("--points {points}: must be in [2, 1000]")).into());
            }
            let studies: Vec<&'static crate::study::Study> =
                if name == "all" { crate::study::STUDIES.iter().collect() } else { vec![crate::study::find(&name)?] };
            let mut unsupported = 0;
            for st in studies {
                let per_point = sc.periods(sc.settle_s) + sc.periods(sc.measure_s);
                let total = st.values.len() as u64 * 2 * points as u64 * per_point;
                let r = with_progress(st.name, total, || crate::study::run(st, &sc, points))?;
                let [csv, svg] = r.write(&out)?;
                print!("{}", r.report());
                println!("  wrote {} and {}", csv.display(), svg.display());
                unsupported += r.verdicts.iter().filter(|v| !v.supported).count();
            }
            if unsupported > 0 {
                println!(
                    "{unsupported} of the paper's claims not supported by this model (docs/model.md §3.4 says why)"
                );
            }
            Ok(())
        }
        Command::Regress { bless, threads, scenarios, golden } => {
            let cases = crate::regress::cases(&scenarios)?;
            if threads == Some(0) {
                return Err(InputError("--threads 0: need at least one worker".into()).into());
            }
            if bless {
                std::fs::create_dir_all(&golden).map_err(|e| write_error(&golden, e))?;
            } else if !golden.is_dir() {
                return Err(InputError(format!(
                    "{}: no golden folder (run `mill-host regress --bless` first)",
                    golden.display()
                ))
                .into());
            }
            let n = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let started = std::time::Instant::now();
            let outcomes = crate::regress::regress(&cases, &golden, bless, n);
            let mut failed = Vec::new();
            for o in &outcomes {
                let (word, detail) = match &o.verdict {
                    crate::regress::Verdict::Pass => ("pass", String::new()),
                    crate::regress::Verdict::Blessed => ("blessed", String::new()),
                    crate::regress::Verdict::Fail(why) => {
                        failed.push(o.name.clone());
                        ("FAIL", format!("  {why}"))
                    }
                };
                println!(
                    "{:<24} {:<8} {:>6.2} s  {}{detail}",
                    o.name,
                    word,
                    o.seconds,
                    &o.digest.get(..23).unwrap_or("")
                );
            }
            println!(
                "{} scenarios, {} failed, {:.2} s on {n} worker(s)",
                outcomes.len(),
                failed.len(),
                started.elapsed().as_secs_f64()
            );
            if failed.is_empty() {
                Ok(())
            } else {
                Err(RunError::Mismatch(format!("regression failed: {}", failed.join(", "))))
            }
        }
        Command::Keys => {
            for k in KEYS {
                let range = match k.kind {
                    Kind::Real { min, max, open_min } => {
                        format!("{}{min:e}, {max:e}]", if open_min { "(" } else { "[" })
                    }
                    Kind::Integer { min, max } => format!("[{min}, {max}]"),
                    Kind::Choice(w) => w.join("|"),
                    Kind::Range => "\"MIN:MAX:N\"".into(),
                };
                println!("{:<38} {:<24} {}", k.name, range, k.help);
            }
            Ok(())
        }
    }
}

/// A compact table on stderr, when a person is watching (stdout keeps the
/// JSON for programs).
fn terminal_table(rows: &[(String, String)]) {
    if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        for (k, v) in rows {
            eprintln!("  {k:<18} {v}");
        }
    }
}

/// A compact table of a `simulate` run on stderr, when a person is watching
/// (stdout keeps the JSON for programs).
fn print_simulate_table(s: &sim::RunSummary) {
    if !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        return;
    }
    let f = &s.faults;
    eprintln!("  steady amplitude   y {:.4e} m, x {:.4e} m", s.y.amplitude(), s.x.amplitude());
    eprintln!(
        "  actuator           peak {:.3e} N, limited {} ticks, fault {} ticks",
        s.peak_force_n, s.limited_ticks, s.fault_ticks
    );
    if let Some(l) = &s.link {
        let lat = l.sorted_latency();
        eprintln!(
            "  link               {}: {} ticks, overruns {}, round trip p50 {:.2} µs, p99 {:.2} µs",
            s.link_name,
            l.ticks,
            l.overruns,
            percentile_us(&lat, 50.0),
            percentile_us(&lat, 99.0)
        );
    }
    if *f != sim::FaultStats::default() {
        eprintln!(
            "  faults             board found {} of the sensor link, host {} of the actuator link; held {} ticks",
            f.board_rx.total(),
            f.host_rx.total(),
            f.held_ticks
        );
    }
    eprintln!("  digest             {}", s.digest);
}

fn print_json(v: &Value) {
    let mut out = std::io::stdout().lock();
    let _ = serde_json::to_writer_pretty(&mut out, v);
    let _ = writeln!(out);
}

fn write_error(path: &Path, e: std::io::Error) -> RunError {
    RunError::Io(format!("cannot write {}: {}", path.display(), crate::scenario::io_reason(&e)))
}

/// Fails early, before any work, when an output's folder does not exist.
fn check_out(out: Option<&Path>) -> Result<(), InputError> {
    if let Some(p) = out {
        let dir = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        if !dir.is_dir() {
            return Err(InputError(format!("--out {}: folder {} does not exist", p.display(), dir.display())));
        }
    }
    Ok(())
}

/// `--sigma MIN:MAX:N` → N evenly spaced values.
pub fn parse_range(text: &str) -> Result<Vec<f64>, InputError> {
    crate::scenario::parse_range(text).map_err(|e| InputError(format!("--sigma {}", e.0)))
}

/// Eq. 43 for one axis of the scenario.
fn resonance(sc: &Scenario, model: &Model, axis: Axis) -> Result<PrimaryResonance, InputError> {
    sim::resonance(sc, model, axis.index())
}

fn jump_json(r: &PrimaryResonance) -> Value {
    match r.jump_points() {
        Some(j) => json!(j
            .iter()
            .map(|p| json!({"sigma_rad_s": p.sigma_rad_s, "amplitude_m": p.amplitude_m}))
            .collect::<Vec<_>>()),
        None => Value::Null,
    }
}

fn overridden(sc: &Scenario) -> Vec<String> {
    let o = &sc.plant.overrides;
    A_NAMES
        .iter()
        .zip(o.a.iter())
        .chain(B_NAMES.iter().zip(o.b.iter()))
        .filter(|(_, v)| v.is_some())
        .map(|(n, _)| format!("force.{n}"))
        .collect()
}

fn coefficients_json(sc: &Scenario, model: &Model) -> Value {
    let st = model.gap.steady();
    let c = &model.modal;
    let m = &model.mill;
    json!({
        "equilibrium": {
            "x_c0_m": st.x_c0_m,
            "y_c0_m": st.y_c0_m,
            "neutral_point_m": st.neutral_m,
            "entry_speed_m_s": st.entry_speed_m_s,
            "exit_speed_m_s": st.exit_speed_m_s,
            "rolling_force_n": st.forces.y_n,
            "horizontal_force_n": st.forces.x_n,
            "peak_pressure_pa": st.peak_pressure_pa,
        },
        "a": model.coefficients.a,
        "b": model.coefficients.b,
        "derived_a": model.derived.a,
        "derived_b": model.derived.b,
        "overridden": overridden(sc),
        "omega1_rad_s": c.omega1_rad_s,
        "omega2_rad_s": c.omega2_rad_s,
        "alpha1_1_s": c.alpha1_1_s,
        "alpha2_1_s": c.alpha2_1_s,
        "zeta1": c.alpha1_1_s / (2.0 * c.omega1_rad_s),
        "zeta2": c.alpha2_1_s / (2.0 * c.omega2_rad_s),
        "xi1": c.xi1,
        "eta2": c.eta2,
        "film_thickness_m": st.film_m,
        "phi_1_s": model.film().phi_1_s,
        "theta_rad": model.film().theta_rad,
        "mass_kg": m.mass_kg,
    })
}

fn print_coefficients(model: &Model, sc: &Scenario) {
    let st = model.gap.steady();
    let c = &model.modal;
    let over = overridden(sc);
    println!("Equilibrium (Eq. 29)");
    println!("  rolling force Q_y      {:>12.4e} N", st.forces.y_n);
    println!("  horizontal force Q_x   {:>12.4e} N", st.forces.x_n);
    println!("  y_c0, x_c0             {:>12.4e} m, {:.4e} m", st.y_c0_m, st.x_c0_m);
    println!("  neutral point ξn       {:>12.4e} m", st.neutral_m);
    println!("  entry, exit speed      {:>12.4} m/s, {:.4} m/s", st.entry_speed_m_s, st.exit_speed_m_s);
    println!("  film z_c*, φ           {:>12.4e} m, {:.4e} 1/s", st.film_m, model.film().phi_1_s);
    println!("Coefficients (Eq. 27; F = -Q)");
    for (i, name) in A_NAMES.iter().chain(B_NAMES.iter()).enumerate() {
        let (used, derived) = if i < 7 {
            (model.coefficients.a[i], model.derived.a[i])
        } else {
            (model.coefficients.b[i - 7], model.derived.b[i - 7])
        };
        let mark = if over.iter().any(|o| o.ends_with(name)) {
            format!("  (override; derived {derived:.4e})")
        } else {
            String::new()
        };
        println!("  {name}  {used:>12.4e}{mark}");
    }
    println!("Modal (Eq. 31, per unit mass)");
    println!("  ω1, ω2  {:.2} rad/s, {:.2} rad/s", c.omega1_rad_s, c.omega2_rad_s);
    println!("  α1, α2  {:.4} 1/s, {:.4} 1/s", c.alpha1_1_s, c.alpha2_1_s);
    println!("  ξ1, η2  {:.4e}, {:.4e} 1/(m²s²)", c.xi1, c.eta2);
}

fn simulate_json(sc: &Scenario, s: &sim::RunSummary, out: Option<&Path>) -> Value {
    let law = &s.design.board.law;
    let finite = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
    let margins = sim::build_model(&sc.plant).ok().map(|m| crate::design::margins(&s.design, &m));
    let margins_json = margins.map(|g| {
        json!({
            "gain_margin_db": finite(g.gain_margin_db()),
            "gain_margin_hz": finite(g.gain_margin_hz),
            "phase_margin_deg": finite(g.phase_margin_deg),
            "crossover_hz": finite(g.crossover_hz),
            "delay_margin_s": finite(g.delay_margin_s),
        })
    });
    let (overruns, p99) = match &s.link {
        Some(l) => (json!(l.overruns), json!(percentile_us(&l.sorted_latency(), 99.0))),
        None => (Value::Null, Value::Null),
    };
    json!({
        "digest": s.digest,
        "complete": true,
        "link": s.link_name,
        "overruns": overruns,
        "p99_us": p99,
        "timing": s.link.as_ref().map(|l| stats_json(sc, l)),
        "model": if sc.plant.fidelity == Fidelity::Full { "full" } else { "reduced" },
        "samples": s.samples,
        "duration_s": s.duration_s,
        "out": out.map(|p| p.display().to_string()),
        "x_amplitude_m": s.x.amplitude(),
        "y_amplitude_m": s.y.amplitude(),
        "poincare_y_spread_m": s.y.strobe_spread(),
        "poincare_x_spread_m": s.x.strobe_spread(),
        "peak_y_m": s.peak_y_m,
        "controller": {
            "law": law_name(law.kind),
            "velocity_gain_n_s_m": law.velocity_gain_n_s_m,
            "delay_gain_n_m": law.delay_gain_n_m,
            "delay_s": if law.kind == LawKind::DelayedDisplacement {
                json!(f64::from(law.delay_samples) * f64::from(law.period_s))
            } else {
                Value::Null
            },
            "observer_gains": law.observer_gains,
            "target_damping_ratio": s.design.target_damping_ratio,
            "loop_lag_deg": s.design.loop_lag_rad.to_degrees(),
            "force_limit_n": law.force_limit_n,
            "bad_sample_tolerance": s.design.board.bad_sample_tolerance,
            "stuck_samples": s.design.board.stuck_samples,
            "margins": if law.kind == LawKind::Off { Value::Null } else { json!(margins_json) },
        },
        "actuator": {
            "kind": sc.actuator.kind_name(),
            "force_limit_n": s.design.actuator.force_limit_n,
            "bandwidth_hz": s.design.actuator.bandwidth_hz,
            "delay_samples": s.design.actuator.delay_samples,
            "hold_ticks": sc.actuator.hold_ticks,
        },
        "peak_force_n": s.peak_force_n,
        "peak_command_n": s.peak_command_n,
        "limited_ticks": s.limited_ticks,
        "fault_ticks": s.fault_ticks,
        "status_seen": s.status_seen,
        "faults": faults_json(&s.faults),
    })
}

/// What was injected and what each receiving side counted.
fn faults_json(f: &sim::FaultStats) -> Value {
    json!({
        "sensor_link": { "injected": f.sensor_injected, "detected_by_board": f.board_rx },
        "actuator_link": { "injected": f.actuator_injected, "detected_by_host": f.host_rx },
        "held_ticks": f.held_ticks,
        "zeroed_ticks": f.zeroed_ticks,
        "saturated_ticks": f.saturated_ticks,
        "failed_ticks": f.failed_ticks,
        "dropout_ticks": f.dropout_ticks,
        "stuck_ticks": f.stuck_ticks,
        "bad_sample_ticks": f.bad_samples,
    })
}

/// Runs `f` with a progress bar of `total` control ticks on stderr when it
/// is a terminal (none in pipes and CI), fed by [`sim::PROGRESS`].
fn with_progress<T: Send>(label: &str, total: u64, f: impl FnOnce() -> T + Send) -> T {
    use std::sync::atomic::Ordering::Relaxed;
    if !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        return f();
    }
    let bar = indicatif::ProgressBar::new(total).with_message(label.to_string());
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:>14} [{bar:40}] {percent:>3}% {elapsed_precise} (eta {eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let start = sim::PROGRESS.load(Relaxed);
    let out = std::thread::scope(|scope| {
        let work = scope.spawn(f);
        while !work.is_finished() {
            bar.set_position(sim::PROGRESS.load(Relaxed) - start);
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        work.join()
    });
    bar.finish_and_clear();
    out.unwrap_or_else(|p| std::panic::resume_unwind(p))
}

/// The report of one `simulate` run: its plots and `index.html` in `dir`.
fn simulate_report(sc: &Scenario, s: &sim::RunSummary, trace: &Path, dir: &Path) -> Result<(), RunError> {
    let model = sim::build_model(&sc.plant)?;
    let d = &sc.plant.disturbance;
    let vertical = d.p2_n != 0.0 || d.p1_n == 0.0;
    let afc = if vertical {
        sim::resonance(sc, &model, 1).ok().map(|resonance| AfcPanel {
            resonance,
            sigma_range: (-40.0, 60.0),
            sigma: d.sigma2_rad_s,
            measured: vec![s.y.amplitude()],
        })
    } else {
        None
    };
    let law = &s.design.board.law;
    let run = Trace::read(trace, &format!("{} law", law_name(law.kind))).map_err(|e| write_error(trace, e))?;
    let report = Report {
        title: format!(
            "mill-host simulate: {} model, {} law, {} link",
            if sc.plant.fidelity == Fidelity::Full { "full" } else { "reduced" },
            law_name(law.kind),
            s.link_name
        ),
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
        files: vec!["summary.json".into()],
    };
    report.write(dir).map_err(|e| write_error(dir, e))?;
    Ok(())
}

/// One run over the chosen link.
fn simulate(sc: &Scenario, opts: Option<LinkOptions>, out: Option<&Path>) -> Result<sim::RunSummary, RunError> {
    match opts {
        None => sim::simulate_inproc(sc, out),
        Some(o) => sim::simulate_process(sc, o, out),
    }
}

/// Latency and execution statistics of an ipc run.
fn stats_json(sc: &Scenario, link: &LinkStats) -> Value {
    let dist = |v: &[u32]| {
        let s = sorted(v);
        json!({
            "p50_us": percentile_us(&s, 50.0),
            "p99_us": percentile_us(&s, 99.0),
            "p99_9_us": percentile_us(&s, 99.9),
            "max_us": percentile_us(&s, 100.0),
            "count": s.len(),
        })
    };
    let lat = link.sorted_latency();
    json!({
        "ticks": link.ticks,
        "overruns": link.overruns,
        "grace_overruns": link.grace_overruns,
        "late_answers": link.late_answers,
        "late_starts": link.late_starts,
        "start_lag_us": dist(&link.start_lag_ns),
        "grace_s": sc.link.grace_s,
        "response_budget_us": 1e6 * sc.link.response_budget / sc.plant.control_rate_hz,
        "latency_us": dist(&link.latency_ns),
        "p99_us": percentile_us(&lat, 99.0),
        "host_exec_us": dist(&link.host_exec_ns),
        "firmware_exec_us": dist(&link.firmware_exec_ns),
        "firmware_pid": link.firmware_pid,
    })
}

/// Scenario word of a law.
pub fn law_name(kind: LawKind) -> &'static str {
    match kind {
        LawKind::Off => "off",
        LawKind::Velocity => "velocity",
        LawKind::DelayedDisplacement => "delayed-displacement",
    }
}

/// `runs/run-YYYYMMDD-HHMMSS` in UTC.
fn default_run_dir() -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    PathBuf::from(format!("runs/run-{y:04}{m:02}{d:02}-{:02}{:02}{:02}", rem / 3600, rem / 60 % 60, rem % 60))
}

fn run(sc: &Scenario, out_dir: Option<PathBuf>, link: Option<LinkOptions>) -> Result<(), RunError> {
    let dir = out_dir.unwrap_or_else(default_run_dir);
    let model = sim::build_model(&sc.plant)?;
    let r = resonance(sc, &model, Axis::Vertical)?;
    // Control off, then on: the scenario's law, or velocity feedback when it names none.
    let mut off = sc.clone();
    off.controller.law = LawKind::Off;
    let mut on = sc.clone();
    if on.controller.law == LawKind::Off {
        on.controller.law = LawKind::Velocity;
    }
    std::fs::create_dir_all(&dir).map_err(|e| write_error(&dir, e))?;
    let started = std::time::Instant::now();
    let total = off.periods(off.duration_s) + on.periods(on.duration_s);
    let (s_off, s_on) = with_progress("run", total, || {
        let s_off = simulate(&off, link.clone(), Some(&dir.join("trace-off.csv")))?;
        let s_on = simulate(&on, link.clone(), Some(&dir.join("trace-on.csv")))?;
        Ok::<_, RunError>((s_off, s_on))
    })?;
    let wall = started.elapsed().as_secs_f64();
    let sigma = sc.plant.disturbance.sigma2_rad_s;
    let mut afc = String::from("sigma_rad_s,amplitude_m,stable\n");
    for i in 0..=400 {
        let s = -40.0 + 0.25 * i as f64;
        for b in r.roots(s) {
            afc.push_str(&format!("{s:?},{:?},{}\n", b.amplitude_m, b.stable));
        }
    }
    AtomicFile::write_all(&dir.join("afc.csv"), &afc).map_err(|e| write_error(&dir, e))?;
    let analytic: Vec<f64> = r.roots(sigma).iter().filter(|b| b.stable).map(|b| b.amplitude_m).collect();
    let suppression_db = 20.0 * (s_on.y.amplitude() / s_off.y.amplitude()).log10();
    let g = crate::design::margins(&s_on.design, &model);
    let ticks = (s_off.samples + s_on.samples) as f64;
    let doc = json!({
        "scenario": "built-in 1780 mill, vertical primary resonance",
        "link": s_on.link_name,
        "coefficients": coefficients_json(sc, &model),
        "off": simulate_json(&off, &s_off, Some(&dir.join("trace-off.csv"))),
        "on": simulate_json(&on, &s_on, Some(&dir.join("trace-on.csv"))),
        "analytic_stable_amplitudes_m": analytic,
        "suppression_db": suppression_db,
        "wall_time_per_tick_us": 1e6 * wall / ticks,
    });
    let text = serde_json::to_string_pretty(&doc).unwrap_or_default();
    AtomicFile::write_all(&dir.join("summary.json"), &text).map_err(|e| write_error(&dir, e))?;
    let c = &model.modal;
    let law = &s_on.design.board.law;
    let read = |name: &str, label: &str| {
        let path = dir.join(name);
        Trace::read(&path, label).map(|t| (t, path.clone())).map_err(|e| write_error(&path, e))
    };
    let report = Report {
        title: format!("mill-host run: 1780 mill, vertical primary resonance (σ2 = {sigma} rad/s)"),
        summary: vec![
            ("suppression".into(), format!("{suppression_db:.1} dB ({} law)", law_name(law.kind))),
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
        runs: vec![read("trace-off.csv", "control off")?, read("trace-on.csv", "control on")?],
        drive_rad_s: c.omega2_rad_s + sigma,
        afc: Some(AfcPanel {
            resonance: r,
            sigma_range: (-40.0, 60.0),
            sigma,
            measured: vec![s_off.y.amplitude(), s_on.y.amplitude()],
        }),
        latency: s_on.link.as_ref(),
        files: vec!["summary.json".into(), "afc.csv".into()],
    };
    report.write(&dir).map_err(|e| write_error(&dir, e))?;
    println!(
        "mill-host run: 1780 mill, vertical primary resonance (σ2 = {sigma} rad/s, P2 = {:.3e} N)",
        sc.plant.disturbance.p2_n
    );
    println!(
        "  plant              {} model, {} Hz control, {} sub-steps, {} s per run",
        if sc.plant.fidelity == Fidelity::Full { "full" } else { "reduced" },
        sc.plant.control_rate_hz,
        sc.plant.substeps,
        sc.duration_s
    );
    println!(
        "  mode               ω2 = {:.2} rad/s ({:.2} Hz), ζ2 = {:.4}; Eq. 43 amplitude {}",
        c.omega2_rad_s,
        c.omega2_rad_s / std::f64::consts::TAU,
        c.alpha2_1_s / (2.0 * c.omega2_rad_s),
        analytic.iter().map(|a| format!("{a:.4e} m")).collect::<Vec<_>>().join(" / ")
    );
    let transport = match &s_on.link {
        Some(l) => format!("mill-firmware process (pid {}) over iceoryx2, lockstep", l.firmware_pid),
        None => "firmware in-process over the frame codec".to_string(),
    };
    println!(
        "  controller         {} law ({}), {} actuator, {transport}",
        law_name(law.kind),
        match law.kind {
            LawKind::Velocity => format!("c_a = {:.3e} N·s/m", law.velocity_gain_n_s_m),
            LawKind::DelayedDisplacement => format!(
                "g = {:.3e} N/m, τ = {:.2} ms",
                law.delay_gain_n_m,
                1e3 * f64::from(law.delay_samples) * f64::from(law.period_s)
            ),
            LawKind::Off => String::new(),
        },
        on.actuator.kind_name()
    );
    println!("                     control off        control on");
    println!(
        "  steady amplitude   {:<18} {:<18} {:+.1} dB",
        format!("{:.4e} m", s_off.y.amplitude()),
        format!("{:.4e} m", s_on.y.amplitude()),
        suppression_db
    );
    println!(
        "  peak force         {:<18} {:<18} limit {:.2e} N",
        format!("{:.3e} N", s_off.peak_force_n),
        format!("{:.3e} N", s_on.peak_force_n),
        s_on.design.actuator.force_limit_n
    );
    println!(
        "  Poincaré spread    {:<18} {:<18} (0: single-period)",
        format!("{:.2e} m", s_off.y.strobe_spread()),
        format!("{:.2e} m", s_on.y.strobe_spread())
    );
    println!(
        "  margins            gain {:.1} dB at {:.0} Hz, phase {:.0}° at {:.0} Hz",
        g.gain_margin_db(),
        g.gain_margin_hz,
        g.phase_margin_deg,
        g.crossover_hz
    );
    if s_on.faults != sim::FaultStats::default() {
        let f = &s_on.faults;
        println!(
            "  faults             sensor link: board found {} missing, {} corrupt, {} duplicate, {} late; actuator link: host found {} missing, {} corrupt, {} duplicate, {} late; held {} ticks, zeroed {}",
            f.board_rx.missing,
            f.board_rx.corrupt,
            f.board_rx.duplicate,
            f.board_rx.late,
            f.host_rx.missing,
            f.host_rx.corrupt,
            f.host_rx.duplicate,
            f.host_rx.late,
            f.held_ticks,
            f.zeroed_ticks
        );
    }
    match &s_on.link {
        Some(l) => {
            let (lat, hx, fx) = (sorted(&l.latency_ns), sorted(&l.host_exec_ns), sorted(&l.firmware_exec_ns));
            println!(
                "  round trip         p50 {:.2} µs, p99 {:.2} µs, p99.9 {:.2} µs, max {:.1} µs over {} ticks",
                percentile_us(&lat, 50.0),
                percentile_us(&lat, 99.0),
                percentile_us(&lat, 99.9),
                percentile_us(&lat, 100.0),
                l.ticks
            );
            println!(
                "  execution          host p50 {:.2} µs (p99 {:.2}), firmware p50 {:.2} µs (p99 {:.2}); {:.2} µs per tick in all",
                percentile_us(&hx, 50.0),
                percentile_us(&hx, 99.0),
                percentile_us(&fx, 50.0),
                percentile_us(&fx, 99.0),
                1e6 * wall / ticks
            );
        }
        None => println!(
            "  cycle              {:.2} µs per control tick in-process (plant + sensors + codec + firmware)",
            1e6 * wall / ticks
        ),
    }
    println!(
        "  outputs            {}/{{index.html, trace-off.csv, trace-on.csv, afc.csv, summary.json, *.svg}}",
        dir.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges() {
        assert_eq!(parse_range("-1:1:3").unwrap(), vec![-1.0, 0.0, 1.0]);
        assert_eq!(parse_range("2:2:1").unwrap(), vec![2.0]);
        for bad in ["1:0:3", "0:1", "a:1:2", "0:1:0", "0:1:1", "0:nan:3", "0:1:2.5"] {
            assert!(parse_range(bad).is_err(), "{bad}");
        }
    }
}
