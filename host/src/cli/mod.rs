//! The command line: the clap types, dispatch and exit codes. Each subcommand
//! is its own module; the pieces they share are in `common.rs`.
//!
//! Exit codes: 0 success; 1 the run failed (plant left its domain, an output
//! could not be written, too many overruns); 2 bad input (usage, scenario
//! syntax, unknown key, out-of-range or non-physical value); 3 the peer failed
//! (the firmware process died, hung or fell silent); 130 stopped by Ctrl-C or
//! SIGTERM (the trace so far kept as incomplete). Errors are one line on
//! stderr.

use clap::{Parser, Subcommand};

use crate::campaign::CampaignError;
use crate::scenario::InputError;
use crate::sim::RunError;

mod afc;
mod bench;
mod campaign;
mod coefficients;
mod common;
mod fmu;
mod keys;
mod law;
mod linearize;
mod regress;
mod run;
mod simulate;
mod study;
mod sweep;

pub use common::parse_range;

/// Exit code of a failed run.
pub const EXIT_RUN_FAILED: i32 = 1;
/// Exit code of bad input.
pub const EXIT_BAD_INPUT: i32 = 2;
/// Exit code of a failed peer (the firmware died, hung or fell silent).
pub const EXIT_PEER_FAILED: i32 = 3;
/// Exit code when standard output's reader went away (128 + SIGPIPE).
pub const EXIT_OUTPUT_CLOSED: i32 = 141;
/// Exit code of a run stopped by Ctrl-C or SIGTERM (128 + SIGINT).
pub const EXIT_INTERRUPTED: i32 = 130;

/// Why a command failed: the layers' errors, and the command line's own.
/// [`CliError::exit_code`] is the one place the exit codes are decided.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// A run, a study or its outputs failed, or the input was refused.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A campaign's worker or submit failed (its folder, Slurm); a case's
    /// own failure is recorded, not returned.
    #[error(transparent)]
    Campaign(#[from] CampaignError),
    /// Regression cases did not match their golden fingerprints.
    #[error("{0}")]
    Mismatch(String),
    /// Standard output was closed by its reader (`| head -1`): the command
    /// ends quietly.
    #[error("standard output closed")]
    OutputClosed,
}

impl From<InputError> for CliError {
    fn from(e: InputError) -> Self {
        Self::Run(RunError::Input(e))
    }
}

impl CliError {
    /// The exit code of this failure (the module documentation's table).
    pub fn exit_code(&self) -> i32 {
        match self {
            // As a process killed by SIGPIPE (128 + 13) would end.
            Self::OutputClosed => EXIT_OUTPUT_CLOSED,
            Self::Run(RunError::Interrupted { .. }) => EXIT_INTERRUPTED,
            // Whatever failed after Ctrl-C (a build or a child it also
            // reached) failed because of it.
            _ if crate::stop::INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst) => EXIT_INTERRUPTED,
            Self::Run(RunError::Input(_)) => EXIT_BAD_INPUT,
            Self::Run(RunError::Peer { .. }) => EXIT_PEER_FAILED,
            Self::Run(_) | Self::Campaign(_) | Self::Mismatch(_) => EXIT_RUN_FAILED,
        }
    }
}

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

#[derive(Subcommand, Debug)]
enum Command {
    /// The main job: the default scenario at the vertical primary resonance, with a summary table and an output folder.
    #[command(after_help = "Example:\n  mill-host run --out-dir runs/today")]
    Run(run::Args),
    /// One time-domain run; prints a JSON summary with the trace digest.
    #[command(
        after_help = "Examples:\n  mill-host simulate --out trace.csv --set sim.duration_s=1 --set sim.model=full\n  mill-host simulate --link ipc --pacing realtime --set controller.law=velocity\n  mill-host simulate --set controller.law=velocity --set fault.sensor_drop=0.01 --set fault.actuator_corrupt=0.01   # the summary's \"faults\""
    )]
    Simulate(simulate::Args),
    /// The equilibrium and the Taylor coefficients a1..a7, b1..b7 (Eq. 27) derived from the force model.
    #[command(after_help = "Example:\n  mill-host coefficients --json --set lubrication.contact_ratio=0.7")]
    Coefficients(coefficients::Args),
    /// Amplitude–frequency curve of the primary resonance (Eq. 43): every real root, with its stability.
    #[command(
        after_help = "Example:\n  mill-host afc --axis vertical --sigma=-20:60:401 --set force.b7=1.87e16 --out afc.csv"
    )]
    Afc(afc::Args),
    /// The same curve by time-domain simulation, the detuning stepped up and down (jumps and hysteresis).
    #[command(
        after_help = "Example:\n  mill-host sweep --axis vertical --sigma=-10:50:31 --set force.b7=1.87e16 --out sweep.csv"
    )]
    Sweep(sweep::Args),
    /// Every scenario of scenarios/ against its golden digest in golden/ (in parallel).
    #[command(
        after_help = "Examples:\n  mill-host regress\n  mill-host regress --bless      # after a deliberate change\n  mill-host regress --threads 1"
    )]
    Regress(regress::Args),
    /// One of the paper's parameter studies (Figs. 8–16): Eq. 43 and time-domain sweeps for each value, and which of the paper's claims they support.
    #[command(
        after_help = "Studies: contact-ratio (Fig. 8), b2 (9), b4 (10), b7 (11), c2 (12), f2 (13), f1 (14), a1 (15), a3 (16), or all.\n\nExamples:\n  mill-host study b7 --out studies\n  mill-host study all --out studies --points 21\n  mill-host study c2 --out studies --set sweep.settle_s=3   # longer settling per sweep point"
    )]
    Study(study::Args),
    /// Measures the closed loop over iceoryx2 (each wait) and a Unix domain socket, the bare transport, and the in-process speed, in one run on the pinned cores.
    #[command(after_help = "Examples:\n  mill-host bench\n  mill-host bench --json > bench.json")]
    Bench(bench::Args),
    /// Many cases of one run over grids of scenario keys: plan, run (sharded, resumable), merge, submit to Slurm.
    #[command(subcommand)]
    Campaign(campaign::Args),
    /// The plant as an FMI 2.0 (or, --fmi 3, 3.0) co-simulation FMU (Linux x86_64) for FMPy, OpenModelica, Simulink: inputs the actuator forces, outputs the state and the sensors, parameters the scenario keys.
    #[command(
        after_help = "Examples:\n  mill-host fmu --out mill-stand.fmu\n  mill-host fmu --out b7.fmu --set force.b7=1.87e16   # the paper's jump case (reduced model)\n  mill-host fmu --out full.fmu --set sim.model=full\n\nThe scenario (--scenario, --set) is baked in; its plant keys are the FMU's parameters (start values from it). See docs/fmu.md."
    )]
    Fmu(fmu::Args),
    /// The plant to design a law against: the sampled loop without its law (actuator, delays, sensors) as a discrete state space at the control rate, input the law's demand, outputs the board's measurements; and the continuous plant. JSON.
    #[command(
        after_help = "Examples:\n  mill-host linearize --out plant.json\n  mill-host linearize --out plant.json --set actuator.kind=hydraulic\n\nIn Python: p = json.load(open('plant.json'))['discrete']; G = control.ss(p['A'], p['B'], p['C'], p['D'], p['dt']). See docs/control.md."
    )]
    Linearize(linearize::Args),
    /// Laws as data: export a built-in law as a law file (`controller.law = lti`).
    #[command(subcommand)]
    Law(law::Args),
    /// Lists every scenario key with its range.
    #[command(after_help = "Examples:\n  mill-host keys\n  mill-host keys | grep fault.")]
    Keys,
}

/// Runs the command line; returns the exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if !e.use_stderr() => {
            // --help, --version: through `out`, as every other output (a
            // closed pipe 141, a full disk one line and 1).
            return match common::out(format_args!("{}", e.render())) {
                Ok(()) => 0,
                Err(e) => {
                    if !matches!(e, CliError::OutputClosed) {
                        ipc::errln!("error: {e}");
                    }
                    e.exit_code()
                }
            };
        }
        Err(e) => {
            // One line: clap's message without the usage block.
            let text = e.to_string();
            let line: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .collect();
            ipc::errln!("{}", line.join(" "));
            return EXIT_BAD_INPUT;
        }
    };
    // Relative paths and the defaults (runs/, scenarios/, golden/) are
    // taken from the current directory: one that was deleted is named
    // before any work, not found out by the first file written after a run.
    if let Err(e) = std::env::current_dir() {
        let shown = std::env::var("PWD").map(|p| format!(" {p}")).unwrap_or_default();
        ipc::errln!(
            "error: the current directory{shown} is gone ({}): run mill-host from a folder that exists",
            crate::text::io_reason(&e)
        );
        return EXIT_BAD_INPUT;
    }
    // Ctrl-C and SIGTERM stop a run at the next tick: the trace so far is
    // kept as NAME.incomplete.csv, the firmware is told to stop and reaped.
    // With no such work under way (reading input, writing a small file)
    // they end the process at once.
    let _ = ctrlc::set_handler(on_stop_signal);
    // The other signals that end a process by default and can be caught
    // (SIGUSR1, SIGALRM, …): the same stop, so that no temporary is left.
    use signal_hook::consts::signal::{SIGALRM, SIGPROF, SIGUSR1, SIGUSR2, SIGVTALRM, SIGXCPU, SIGXFSZ};
    if let Ok(mut signals) =
        signal_hook::iterator::Signals::new([SIGUSR1, SIGUSR2, SIGALRM, SIGVTALRM, SIGPROF, SIGXCPU, SIGXFSZ])
    {
        std::thread::spawn(move || signals.forever().for_each(|_| on_stop_signal()));
    }
    match dispatch(cli.command) {
        Ok(()) => 0,
        Err(e) => {
            if !matches!(e, CliError::OutputClosed) {
                ipc::errln!("error: {e}");
            }
            e.exit_code()
        }
    }
}

/// A stop request (Ctrl-C, SIGTERM, SIGHUP, or another terminating signal
/// that can be caught): work under way stops at its next step; with none,
/// the open temporaries are removed and the process ends at once.
fn on_stop_signal() {
    use std::sync::atomic::Ordering::SeqCst;
    crate::stop::INTERRUPTED.store(true, SeqCst);
    if crate::stop::ACTIVE.load(SeqCst) == 0 {
        // No Drop runs on exit: the open temporaries go first.
        crate::output::remove_temporaries();
        ipc::errln!("error: interrupted");
        std::process::exit(EXIT_INTERRUPTED);
    }
}

fn dispatch(cmd: Command) -> Result<(), CliError> {
    match cmd {
        Command::Run(a) => run::main(a),
        Command::Simulate(a) => simulate::main(a),
        Command::Coefficients(a) => coefficients::main(a),
        Command::Afc(a) => afc::main(a),
        Command::Sweep(a) => sweep::main(a),
        Command::Regress(a) => regress::main(a),
        Command::Study(a) => study::main(a),
        Command::Bench(a) => bench::main(a),
        Command::Campaign(a) => campaign::main(a),
        Command::Fmu(a) => fmu::main(a),
        Command::Linearize(a) => linearize::main(a),
        Command::Law(a) => law::main(a),
        Command::Keys => keys::main(),
    }
}
