//! What the subcommands share: the scenario and link arguments, and the
//! output helpers (JSON on stdout, a table for a person on stderr, progress).

use std::path::{Path, PathBuf};

use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::ValueEnum;
use serde::Serialize;

use crate::link::board::{check_pacing, BoardKind};
use crate::link::{EndpointKind, LinkOptions, Pacing};
use crate::scenario::{InputError, Scenario};
use crate::sim::{self, RunError};
use ipc::WaitMode;
use shared::{Axis, Words};

/// The scenario and its overrides, accepted by every subcommand that runs one.
#[derive(clap::Args, Debug, Clone)]
pub struct Common {
    /// Scenario file (TOML); the built-in 1780-mill scenario when absent.
    #[arg(long, global = true, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Override one scenario key, e.g. --set force.b7=1.87e16 (repeatable; see `mill-host keys`).
    #[arg(long = "set", global = true, value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

impl Common {
    /// The default scenario, the file, then the overrides.
    /// A plant that cannot be built is refused here, before any work,
    /// naming the `--set` that caused it ([`crate::scenario::explain_plant`]).
    pub fn load(&self) -> Result<Scenario, InputError> {
        if let Some(p) = &self.scenario {
            crate::output::protect_input(p);
        }
        let sc = Scenario::load(self.scenario.as_deref(), &self.sets)?;
        crate::scenario::explain_plant(&sc, self.scenario.as_deref(), &self.sets)?;
        Ok(sc)
    }

    /// What titles call the scenario: the file's name, or the built-in one.
    pub fn scenario_name(&self) -> String {
        match &self.scenario {
            Some(path) => path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into()),
            None => "built-in 1780 mill".into(),
        }
    }
}

/// What `afc` and `sweep` take: a curve of one axis over a detuning range,
/// as CSV. Each words `--out`'s help for its own columns (and `afc` adds a
/// note to `--sigma`'s) with `mut_arg` on its own `Args`.
#[derive(clap::Args, Debug, Clone)]
pub struct CurveArgs {
    /// Which axis.
    #[arg(long, value_parser = words::<Axis>())]
    pub axis: Axis,
    /// Detuning range MIN:MAX:N in rad/s.
    #[arg(long, value_name = "MIN:MAX:N", allow_hyphen_values = true)]
    pub sigma: String,
    /// The CSV.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    #[command(flatten)]
    pub common: Common,
}

impl CurveArgs {
    /// The scenario and the detunings, once `--out` is known to be writable.
    pub fn load(&self) -> Result<(Scenario, Vec<f64>), InputError> {
        let sc = self.common.load()?;
        let sigmas = parse_range(&self.sigma)?;
        check_out(Some(&self.out))?;
        Ok((sc, sigmas))
    }

    /// [`CurveArgs::load`] for a time-domain sweep: at most
    /// `SWEEP_POINTS_MAX` points.
    pub fn load_sweep(&self) -> Result<(Scenario, Vec<f64>), InputError> {
        let (sc, sigmas) = self.load()?;
        crate::sim::sweep::check_points(sigmas.len())
            .map_err(|e| InputError(format!("--sigma {}: {}", self.sigma, e.0)))?;
        Ok((sc, sigmas))
    }
}

/// A clap parser of an enum's words (`shared`'s table, so that the command
/// line, the scenario keys and the summaries spell it alike).
pub fn words<E: Words + Send + Sync>() -> impl TypedValueParser<Value = E> {
    PossibleValuesParser::new(E::WORDS).map(|w| E::from_word(&w).unwrap_or(E::ALL[0]))
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LinkKind {
    /// The plant and the firmware in one process, through the same frames.
    Inproc,
    /// The firmware as its own process (`mill-firmware`), over iceoryx2.
    Ipc,
    /// The firmware as its own process, over a Unix domain socket.
    Uds,
    /// The board image `mill-board` under qemu-system-arm (Cortex-M4F), over its stdin and stdout.
    Qemu,
    /// A board on a serial line (--device, --baud), e.g. a real STM32F4 running mill-board.
    Serial,
}

/// Where a run's board is, as the subcommands pass it to [`one_run`].
#[derive(Clone, Debug)]
pub enum RunLink {
    /// In this process.
    Inproc,
    /// `mill-firmware` over iceoryx2 or a socket.
    Process(LinkOptions),
    /// A board speaking `firmware::stream`: QEMU or a serial line.
    Board(LinkOptions, BoardKind),
}

/// A clap parser of the wait modes (`ipc`'s table of words).
pub fn wait_modes() -> impl TypedValueParser<Value = WaitMode> {
    PossibleValuesParser::new(WaitMode::WORDS).map(|w| w.parse::<WaitMode>().unwrap_or(WaitMode::Poll))
}

/// `--ipc-prefix`, for [`LinkArgs`] and the subcommands that take it alone.
#[derive(clap::Args, Debug, Clone)]
pub struct IpcPrefix {
    /// iceoryx2 prefix of the run's resources.
    #[arg(long, value_name = "PREFIX", default_value = ipc::iceoryx::DEFAULT_PREFIX)]
    pub ipc_prefix: String,
}

/// How the firmware is reached.
#[derive(clap::Args, Debug, Clone)]
pub struct LinkArgs {
    /// Transport between plant and firmware.
    #[arg(long, value_enum, default_value_t = LinkKind::Inproc)]
    pub link: LinkKind,
    /// Pacing of an ipc run.
    #[arg(long, value_enum, default_value_t = Pacing::Lockstep)]
    pub pacing: Pacing,
    /// How both ends wait for a frame: busy-poll (dedicated cores), block on
    /// iceoryx2 events (shared machines), or spin 50 µs then block.
    #[arg(long, value_parser = wait_modes(), default_value = "poll")]
    pub wait: WaitMode,
    /// Do not pin host and firmware to CPUs 0 and 1.
    #[arg(long)]
    pub no_pin: bool,
    #[command(flatten)]
    pub prefix: IpcPrefix,
    /// Run id: the services are mill/<RUN_ID>/… (default: generated).
    #[arg(long, value_name = "RUN_ID")]
    pub run_id: Option<String>,
    /// The serial line of --link serial (/dev/ttyACM0, /dev/ttyUSB0, a pty).
    #[arg(long, value_name = "PATH")]
    pub device: Option<PathBuf>,
    /// Speed of --link serial's line (ignored by USB CDC ports and ptys).
    #[arg(long, value_name = "N", default_value_t = crate::link::board::DEFAULT_BAUD)]
    pub baud: u32,
}

impl LinkArgs {
    /// Where the run's board is, with the scenario's timing rules.
    pub fn options(&self, sc: &Scenario) -> Result<RunLink, InputError> {
        if self.device.is_some() && self.link != LinkKind::Serial {
            return Err(InputError("--device is for --link serial".into()));
        }
        if self.link == LinkKind::Inproc {
            if self.pacing == Pacing::Realtime {
                return Err(InputError(
                    "--pacing realtime needs --link ipc or uds: in-process runs are lockstep".into(),
                ));
            }
            return Ok(RunLink::Inproc);
        }
        let mut o = sc.link.clone();
        o.endpoint = if self.link == LinkKind::Uds { EndpointKind::Uds } else { EndpointKind::Iceoryx2 };
        o.pacing = self.pacing;
        o.wait = self.wait;
        o.pin = !self.no_pin;
        o.prefix = self.prefix.ipc_prefix.clone();
        o.run_id = self.run_id.clone();
        let board = match self.link {
            LinkKind::Qemu => Some(BoardKind::Qemu),
            LinkKind::Serial => {
                let device = self
                    .device
                    .clone()
                    .ok_or_else(|| InputError("--link serial needs --device PATH (e.g. /dev/ttyACM0)".into()))?;
                Some(BoardKind::Serial { device, baud: self.baud })
            }
            _ => None,
        };
        match board {
            Some(kind) => {
                check_pacing(&o).map_err(|e| InputError(e.message))?;
                Ok(RunLink::Board(o, kind))
            }
            None => {
                o.check_names().map_err(|e| InputError(e.message))?;
                Ok(RunLink::Process(o))
            }
        }
    }
}

/// One run over the chosen link.
pub fn one_run(sc: &Scenario, link: &RunLink, out: Option<&Path>) -> Result<sim::RunSummary, RunError> {
    match link {
        RunLink::Inproc => sim::simulate_inproc(sc, out),
        RunLink::Process(o) => sim::simulate_process(sc, o.clone(), out),
        RunLink::Board(o, kind) => sim::simulate_board(sc, o, kind, out),
    }
}

/// A summary as pretty JSON. Through `serde_json::Value`, whose map is
/// ordered by key: the keys come out sorted, as they always have, whatever
/// the order of a struct's fields. Non-finite numbers become `null`.
pub fn json_text<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v).and_then(|v| serde_json::to_string_pretty(&v)).unwrap_or_default()
}

/// A summary as pretty JSON on stdout, for programs.
pub fn print_json<T: Serialize>(v: &T) -> Result<(), RunError> {
    out(format_args!("{}\n", json_text(v)))
}

/// Writes to standard output. A reader that went away (`| head -1`) ends
/// the command quietly ([`RunError::OutputClosed`]); a full disk or another
/// failure is a one-line error: never a panic.
pub fn out(text: std::fmt::Arguments) -> Result<(), RunError> {
    ipc::os::write_stdout(text).map_err(|e| match e {
        ipc::os::StdoutError::Closed => RunError::OutputClosed,
        ipc::os::StdoutError::Failed(line) => RunError::Io(line),
    })
}

/// `println!` through [`out`]: `?` on the result.
macro_rules! outln {
    ($($t:tt)*) => {
        $crate::cli::common::out(format_args!("{}\n", format_args!($($t)*)))
    };
}
pub(crate) use outln;

/// A compact table on stderr, when a person is watching (stdout keeps the
/// JSON for programs).
pub fn terminal_table(rows: &[(String, String)]) {
    if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        for (k, v) in rows {
            ipc::errln!("  {k:<18} {v}");
        }
    }
}

/// Runs `f` with a progress bar of `total` control ticks on stderr when it
/// is a terminal (none in pipes and CI), fed by [`sim::PROGRESS`].
pub fn with_progress<T: Send>(label: &str, total: u64, f: impl FnOnce() -> T + Send) -> T {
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

/// A failed write, naming the path.
pub fn write_error(path: &Path, e: std::io::Error) -> RunError {
    RunError::Io(format!("cannot write {}: {}", path.display(), crate::scenario::io_reason(&e)))
}

/// Fails early, before any work, when an output cannot be written where it
/// is asked for (`output::check_output`: a folder, a missing folder, no
/// permission, …).
pub fn check_out(out: Option<&Path>) -> Result<(), InputError> {
    if let Some(p) = out {
        crate::output::check_output(p).map_err(|e| InputError(format!("--out {e}")))?;
    }
    Ok(())
}

/// `--sigma MIN:MAX:N` → N evenly spaced values.
pub fn parse_range(text: &str) -> Result<Vec<f64>, InputError> {
    crate::scenario::parse_range(text).map_err(|e| InputError(format!("--sigma {}", e.0)))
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
