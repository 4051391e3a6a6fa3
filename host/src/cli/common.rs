//! What the subcommands share: the scenario and link arguments, and the
//! output helpers (JSON on stdout, a table for a person on stderr, progress).

use std::path::{Path, PathBuf};

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use serde::Serialize;

use super::CliError;
use crate::link::{self, LinkChoice, LinkRequest, Pacing};
use crate::output::TraceFormat;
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
        // A law file is an input too: no output may replace it.
        if let Some(f) = &sc.controller.lti.file {
            crate::output::protect_input(Path::new(f));
        }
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

/// A clap parser of the link kinds (`host::link::KINDS`: each kind's word
/// and help come from its row there).
pub fn link_kinds() -> impl TypedValueParser<Value = &'static link::Kind> {
    let values = link::KINDS.iter().map(|k| PossibleValue::new(k.word).help(k.help));
    PossibleValuesParser::new(values).map(|w| link::kind(&w).unwrap_or(&link::KINDS[0]))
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
    #[arg(long, value_parser = link_kinds(), default_value = "inproc")]
    pub link: &'static link::Kind,
    #[command(flatten)]
    pub request: RequestArgs,
}

/// What the link flags ask for, whichever the kind (`host::link::LinkRequest`).
#[derive(clap::Args, Debug, Clone)]
pub struct RequestArgs {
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
    #[arg(long, value_name = "N", default_value_t = crate::link::board::DEFAULT_BAUD, requires = "device")]
    pub baud: u32,
}

impl RequestArgs {
    /// The flags as the link layer takes them.
    pub fn request(&self) -> LinkRequest {
        LinkRequest {
            pacing: self.pacing,
            wait: self.wait,
            pin: !self.no_pin,
            prefix: self.prefix.ipc_prefix.clone(),
            run_id: self.run_id.clone(),
            device: self.device.clone(),
            baud: self.baud,
        }
    }

    /// `kind` with what these flags ask of it, checked before any resource
    /// is made.
    pub fn choose(&self, kind: &link::Kind) -> Result<LinkChoice, InputError> {
        kind.choose(&self.request()).map_err(|e| InputError(e.message))
    }
}

impl LinkArgs {
    /// The chosen link with its options.
    pub fn choice(&self) -> Result<LinkChoice, InputError> {
        self.request.choose(self.link)
    }
}

/// A summary as pretty JSON. Through `serde_json::Value`, whose map is
/// ordered by key: the keys come out sorted, as they always have, whatever
/// the order of a struct's fields. Non-finite numbers become `null`.
pub fn json_text<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v).and_then(|v| serde_json::to_string_pretty(&v)).unwrap_or_default()
}

/// A summary as pretty JSON on stdout, for programs.
pub fn print_json<T: Serialize>(v: &T) -> Result<(), CliError> {
    out(format_args!("{}\n", json_text(v)))
}

/// Writes to standard output. A reader that went away (`| head -1`) ends
/// the command quietly ([`CliError::OutputClosed`]); a full disk or another
/// failure is a one-line error: never a panic.
pub fn out(text: std::fmt::Arguments) -> Result<(), CliError> {
    ipc::os::write_stdout(text).map_err(|e| match e {
        ipc::os::StdoutError::Closed => CliError::OutputClosed,
        ipc::os::StdoutError::Failed(line) => RunError::Io(line).into(),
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
    RunError::Io(format!("cannot write {}: {}", path.display(), crate::text::io_reason(&e)))
}

/// `text` into `file`, written whole or not at all (`AtomicFile`),
/// or on standard output when there is none; the file written, if any.
pub fn write_text(file: Option<&Path>, text: &str) -> Result<Option<PathBuf>, CliError> {
    let Some(path) = file else {
        out(format_args!("{text}"))?;
        return Ok(None);
    };
    use std::io::Write;
    let mut file = crate::output::AtomicFile::create(path).map_err(|e| write_error(path, e))?;
    file.out().write_all(text.as_bytes()).map_err(|e| write_error(path, e))?;
    Ok(Some(file.commit().map_err(|e| write_error(path, e))?))
}

/// `--trace-format` of the commands that write traces.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct TraceFormatArg {
    /// Trace file format: csv (text), or mcap (an MCAP recording for Foxglove and PlotJuggler, a channel per signal group, docs/foxglove-layout.json); the digest is the same either way.
    #[arg(long = "trace-format", value_parser = words::<TraceFormat>(), default_value = "csv")]
    pub format: TraceFormat,
}

/// A run's trace read back for its report: an MCAP as the CSV text the same
/// run writes (`sim::recording::csv_text`).
pub fn read_trace(path: &Path, format: TraceFormat, label: &str) -> Result<crate::report::Trace, RunError> {
    let read = match format {
        TraceFormat::Csv => crate::report::Trace::read(path, label),
        TraceFormat::Mcap => sim::recording::csv_text(path).and_then(|text| {
            crate::report::Trace::parse(&text, label)
                .map_err(|e| std::io::Error::other(format!("{}: {e}", path.display())))
        }),
    };
    read.map_err(|e| write_error(path, e))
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
    crate::text::parse_range(text).map_err(|e| InputError(format!("--sigma {}", e.0)))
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
