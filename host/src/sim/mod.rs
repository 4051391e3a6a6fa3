//! Time-domain runs: the closed loop of plant, sensors, link and board
//! ([`closed_loop`], its stages [`sensor_chain`] and [`amplifier`]), one
//! run of it with its observers ([`run`]) and what its MCAP trace holds
//! ([`recording`]), its live view ([`live`]), and the detuning sweeps
//! ([`mod@sweep`]).

pub mod amplifier;
pub mod closed_loop;
pub mod live;
pub mod recording;
pub mod run;
pub mod sensor_chain;
pub mod sweep;

use std::path::{Path, PathBuf};

use shared::plant::{Model, Plant, PlantError, PlantSpec, SetupError};
use shared::Words;

use crate::design::{design, Design};
use crate::link::{Cause, LinkChoice, LinkError};
use crate::output::TraceFormat;
use crate::scenario::{InputError, Scenario};

pub use amplifier::HostStatus;
pub use closed_loop::{ClosedLoop, LoopPlant, RetuneSource, TraceRow};
pub use run::{
    records_law, run_loop, run_loop_observed, run_loop_with, BadSamples, FaultStats, RetuneCounts, RowObserver,
    RunStats, RunSummary, TelemetryTap, Trace, Window,
};
pub use sweep::{largest_step, resonance, sweep, Direction, SweepPoint, Validity};

/// Why a run did not complete: the simulator's error (the command line
/// wraps it in its own, `cli::CliError`, which maps it to an exit code).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The scenario cannot be built (bad or non-physical input).
    #[error("{0}")]
    Input(#[from] InputError),
    /// The plant failed during the run; the rows so far are kept.
    #[error("{error}{}", kept(partial))]
    Plant {
        /// What failed, when, which signal.
        error: PlantError,
        /// Where the rows written so far were kept.
        partial: Option<PathBuf>,
    },
    /// An output could not be written.
    #[error("{0}")]
    Io(String),
    /// The link between plant and board failed on this side.
    #[error("link: {0}")]
    Link(String),
    /// Stopped by Ctrl-C (SIGINT) or SIGTERM; the rows so far are kept.
    #[error("{}{}", interrupted_at(*t_s), kept(partial))]
    Interrupted {
        /// Simulated time reached (NaN: not within a run).
        t_s: f64,
        /// Where the rows written so far were kept.
        partial: Option<PathBuf>,
    },
    /// The peer (firmware) failed: died, hung, fell silent.
    #[error("{message}{}", kept(partial))]
    Peer {
        /// What happened, naming the firmware.
        message: String,
        /// Where the rows written so far were kept.
        partial: Option<PathBuf>,
    },
}

impl From<LinkError> for RunError {
    fn from(e: LinkError) -> Self {
        match e.cause {
            Cause::Peer => Self::Peer { message: e.message, partial: None },
            Cause::Local => Self::Link(e.message),
            Cause::Input => Self::Input(InputError(e.message)),
        }
    }
}

/// "; the trace so far is in NAME (incomplete)" when rows were kept.
fn kept(partial: &Option<PathBuf>) -> String {
    partial.as_ref().map_or_else(String::new, |p| format!("; the trace so far is in {} (incomplete)", p.display()))
}

/// "interrupted at t = …" within a run; NaN: stopped outside one run's
/// time (between a bench's runs).
fn interrupted_at(t_s: f64) -> String {
    if t_s.is_finite() {
        format!("interrupted at t = {t_s:.4} s")
    } else {
        "interrupted".into()
    }
}

impl RunError {
    /// The error with the place where the rows so far were kept (a failed
    /// plant, a dead peer, a stop); other errors keep no rows.
    fn with_partial(self, kept: Option<PathBuf>) -> Self {
        match self {
            Self::Plant { error, .. } => Self::Plant { error, partial: kept },
            Self::Peer { message, .. } => Self::Peer { message, partial: kept },
            Self::Interrupted { t_s, .. } => Self::Interrupted { t_s, partial: kept },
            other => other,
        }
    }
}

/// Maps a model-building failure to the input it concerns.
pub fn setup_error(e: SetupError) -> InputError {
    InputError(format!("scenario: {e}"))
}

/// Builds the plant of a scenario.
pub fn build_plant(spec: &PlantSpec) -> Result<Plant, InputError> {
    if spec.strip.stands > 1 {
        return Err(InputError(format!(
            "mill.stands = {}: a train is analysed by `mill-host study stability` (its delay equation and the train's own time domain); this command rolls one stand: set mill.stands = 1",
            spec.strip.stands
        )));
    }
    Plant::new(spec).map_err(setup_error)
}

/// Builds the linearised model of a scenario (steady state, coefficients).
pub fn build_model(spec: &PlantSpec) -> Result<Model, InputError> {
    // Plant::new also refuses overrides with the full model: build through it.
    build_plant(spec).map(|p| *p.model())
}

fn io(path: Option<&Path>, e: std::io::Error) -> RunError {
    match path {
        Some(p) => RunError::Io(format!("cannot write {}: {}", p.display(), crate::text::io_reason(&e))),
        None => RunError::Io(crate::text::io_reason(&e)),
    }
}

/// Whether Ctrl-C (or SIGTERM) was pressed; the error to return if so.
pub fn check_interrupt(t_s: f64) -> Result<(), RunError> {
    if crate::stop::INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed) {
        Err(RunError::Interrupted { t_s, partial: None })
    } else {
        Ok(())
    }
}

/// Control ticks simulated by this process so far, in every run and sweep:
/// the command line draws its progress bar from it.
pub static PROGRESS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// The tick of time `s` at the scenario's control rate.
pub fn tick_at(sc: &Scenario, s: f64) -> u64 {
    (s * sc.plant.control_rate_hz).round() as u64
}

/// Refuses timings under which a run means nothing: shorter than one
/// control period ([`check_duration`]), or the law never acting (enabled at
/// or after the run's end, or disabled before or when it is enabled).
pub fn check_controller_timing(sc: &Scenario) -> Result<(), InputError> {
    check_duration(sc)?;
    let c = &sc.controller;
    if c.law == shared::control::LawKind::Off {
        return Ok(());
    }
    if tick_at(sc, c.enable_at_s) >= sc.periods(sc.duration_s) {
        return Err(InputError(format!(
            "controller.enable_at_s = {} is at or after the run's end (sim.duration_s = {}): the {} law would never act; enable it earlier or run longer",
            c.enable_at_s,
            sc.duration_s,
            c.law.as_str()
        )));
    }
    if let Some(off) = c.disable_at_s.filter(|off| tick_at(sc, *off) <= tick_at(sc, c.enable_at_s)) {
        return Err(InputError(format!(
            "controller.disable_at_s = {off} is not after controller.enable_at_s = {}: the {} law would never act",
            c.enable_at_s,
            c.law.as_str()
        )));
    }
    Ok(())
}

/// Refuses a run shorter than one control period: `sim.duration_s = 1e-9`
/// would otherwise be rounded up to a whole tick (100 µs) without a word.
pub fn check_duration(sc: &Scenario) -> Result<(), InputError> {
    let period = 1.0 / sc.plant.control_rate_hz;
    // A hair of slack: 1e-4 s at 10 kHz is one period, whatever its last bit.
    if sc.duration_s * sc.plant.control_rate_hz < 1.0 - 1e-9 {
        return Err(InputError(format!(
            "sim.duration_s = {} is shorter than one control period ({} s at sim.control_rate_hz = {}): a run is whole ticks; use sim.duration_s >= {}",
            crate::text::short_number(sc.duration_s),
            crate::text::short_number(period),
            crate::text::short_number(sc.plant.control_rate_hz),
            crate::text::short_number(period)
        )));
    }
    Ok(())
}

/// The model and the controller design of a scenario.
fn designed(sc: &Scenario) -> Result<(Model, Design), InputError> {
    check_controller_timing(sc)?;
    let model = build_model(&sc.plant)?;
    let d = design(sc, &model)?;
    Ok((model, d))
}

/// Builds the loop of a scenario over `link`, and the telemetry tap its
/// peer offers (the run's observer publishes on it).
pub fn build_loop(sc: &Scenario, link: &LinkChoice) -> Result<(ClosedLoop, Option<TelemetryTap>), RunError> {
    let (model, d) = designed(sc)?;
    let opened = link.open(sc, &d)?;
    let tap = opened.outside.telemetry.map(|publisher| TelemetryTap::new(publisher, sc.link.telemetry_every));
    let lp = ClosedLoop::new(sc, &model, d, opened.link)?.with_outside_retunes(opened.outside.retunes);
    Ok((lp, tap))
}

/// One run over `link`; CSV trace to `out` if given.
pub fn simulate(sc: &Scenario, link: &LinkChoice, out: Option<&Path>) -> Result<RunSummary, RunError> {
    simulate_as(sc, link, out, TraceFormat::Csv)
}

/// One run over `link`; trace to `out` in `format` if given.
pub fn simulate_as(
    sc: &Scenario,
    link: &LinkChoice,
    out: Option<&Path>,
    format: TraceFormat,
) -> Result<RunSummary, RunError> {
    let (lp, tap) = build_loop(sc, link)?;
    run_loop_with(sc, lp, tap, Trace::create_as(sc, out, format, false)?)
}

/// One run over `link` with its live view served by `live` (started for
/// it, `live::LiveServer::start`): the view's parameter a retune source of
/// the loop, the trace with the active law's column; what the view did.
pub fn simulate_live(
    sc: &Scenario,
    link: &LinkChoice,
    out: Option<&Path>,
    format: TraceFormat,
    mut live: live::LiveServer,
) -> Result<(RunSummary, live::LiveReport), RunError> {
    let (mut lp, tap) = build_loop(sc, link)?;
    if let Some(retunes) = live.take_retunes() {
        lp = lp.with_retune_source(Box::new(retunes));
    }
    let trace = Trace::create_recording(sc, out, format, false, true)?;
    let summary = run_loop_observed(sc, lp, tap, trace, Some(live.feed()));
    let report = live.finish();
    summary.map(|s| (s, report))
}

/// The in-process loop of a scenario (the board called directly), which
/// studies, sweeps and tests step themselves.
pub fn inproc_loop(sc: &Scenario) -> Result<ClosedLoop, InputError> {
    let (model, d) = designed(sc)?;
    let link = LinkChoice::Inproc.open(sc, &d).map_err(|e| InputError(e.message))?.link;
    ClosedLoop::new(sc, &model, d, link)
}

/// One run in-process; trace to `out` if given.
pub fn simulate_inproc(sc: &Scenario, out: Option<&Path>) -> Result<RunSummary, RunError> {
    simulate(sc, &LinkChoice::Inproc, out)
}
