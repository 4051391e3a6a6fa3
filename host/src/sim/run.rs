//! One closed-loop run: the loop stepped over the scenario's ticks, each
//! [`TraceRow`] handed to its [`RowObserver`]s: the trace file ([`Trace`]),
//! the run's statistics ([`RunStats`]: peaks, steady windows, Poincaré
//! strobes, status counts) and the telemetry tap ([`TelemetryTap`]).

use std::path::Path;
use std::sync::atomic::Ordering::Relaxed;
use std::time::Instant;

use ipc::telemetry::{Telemetry, TelemetryPublisher};
use shared::channel::{Injected, RxCounters};
use shared::plant::State;
use shared::wire::BoardStatus;
use shared::Axis;

use super::closed_loop::{ClosedLoop, TraceRow};
use super::{io, RunError, PROGRESS};
use crate::design::Design;
use crate::link::LinkStats;
use crate::output::{Fingerprint, TraceFormat, TraceWriter};
use crate::scenario::Scenario;
use crate::stop::INTERRUPTED;

/// Half the peak-to-peak of a signal, and its stroboscopic (Poincaré) samples.
#[derive(Clone, Copy, Debug, Default)]
pub struct Window {
    min: f64,
    max: f64,
    strobe_min: f64,
    strobe_max: f64,
    strobes: u64,
}

impl Window {
    pub(crate) fn new() -> Self {
        Self {
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            strobe_min: f64::INFINITY,
            strobe_max: f64::NEG_INFINITY,
            strobes: 0,
        }
    }

    pub(crate) fn add(&mut self, v: f64) {
        self.min = self.min.min(v);
        self.max = self.max.max(v);
    }

    fn strobe(&mut self, v: f64) {
        self.strobe_min = self.strobe_min.min(v);
        self.strobe_max = self.strobe_max.max(v);
        self.strobes += 1;
    }

    /// (max − min)/2.
    pub fn amplitude(&self) -> f64 {
        if self.max >= self.min {
            0.5 * (self.max - self.min)
        } else {
            0.0
        }
    }

    /// Spread of the Poincaré section: 0 for a single-period motion.
    pub fn strobe_spread(&self) -> f64 {
        if self.strobes > 1 {
            self.strobe_max - self.strobe_min
        } else {
            0.0
        }
    }
}

/// What a completed run reports.
#[derive(Clone, Debug)]
pub struct RunSummary {
    /// Trace digest (`sha256:…`).
    pub digest: String,
    /// Rows in the trace.
    pub samples: u64,
    /// Simulated time.
    pub duration_s: f64,
    /// Steady window (last quarter of the run), horizontal.
    pub x: Window,
    /// Steady window, vertical.
    pub y: Window,
    /// Largest |y| over the whole run.
    pub peak_y_m: f64,
    /// Largest |ẏ| over the whole run (the slab kinematics fail at any
    /// instant, not only in the steady window).
    pub peak_ydot_m_s: f64,
    /// The slab model's vertical velocity limit at the run's operating
    /// point ([`RollGap::kinematic_limit_m_s`](shared::force::RollGap::kinematic_limit_m_s)).
    pub limit_ydot_m_s: f64,
    /// Largest |applied actuator force| over the run.
    pub peak_force_n: f64,
    /// Largest |force command| over the run.
    pub peak_command_n: f64,
    /// Ticks whose command was clipped by a limit.
    pub limited_ticks: u64,
    /// Ticks with the fault latched.
    pub fault_ticks: u64,
    /// OR of every actuator status seen.
    pub status_seen: u16,
    /// The controller design.
    pub design: Design,
    /// Wall time of the loop alone (no start-up: the firmware's build and
    /// start, the link's set-up), s.
    pub loop_s: f64,
    /// Transport name.
    pub link_name: &'static str,
    /// Timing of a paced inter-process run.
    pub link: Option<LinkStats>,
    /// Block hashes of the trace, when asked for (`regress`).
    pub fingerprint: Option<Fingerprint>,
    /// What was injected, and what each side found.
    pub faults: FaultStats,
    /// The retunes from outside the run, taken and refused.
    pub retunes: RetuneCounts,
}

/// Retunes from outside a run (`controller.retune = on`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RetuneCounts {
    /// Applied at a tick boundary, acknowledged by the board.
    pub accepted: u64,
    /// Refused by the host's checks or the board's; the running law went on.
    pub refused: u64,
}

impl RunSummary {
    /// Whether the run stayed within the slab kinematics: its peak |ẏ|
    /// strictly below the limit (docs/model.md §3.5); beyond it the
    /// amplitudes are the reduced model's extrapolation.
    pub fn kinematics_valid(&self) -> bool {
        self.peak_ydot_m_s < self.limit_ydot_m_s
    }

    /// The warning a person is shown when the run is not
    /// [`kinematics_valid`](Self::kinematics_valid).
    pub fn kinematics_warning(&self) -> Option<String> {
        (!self.kinematics_valid()).then(|| {
            format!(
                "beyond the slab kinematics' limit: amplitudes extrapolated (peak |ẏ| {:.3} m/s, limit {:.3} m/s)",
                self.peak_ydot_m_s, self.limit_ydot_m_s
            )
        })
    }
}

/// Injected faults and what the receiving sides counted (the README's fault
/// table is made of these).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultStats {
    /// What the sensor link did to the frames.
    pub sensor_injected: Injected,
    /// What the actuator link did to the frames.
    pub actuator_injected: Injected,
    /// What the board's receiver counted of the sensor link (as its last
    /// accepted actuator frame reported it).
    pub board_rx: RxCounters,
    /// Whether any actuator frame arrived to report the board's counts: if
    /// none did, `board_rx` and the run's `fault_ticks` are unknown, not zero.
    pub board_reported: bool,
    /// What the plant's receiver counted of the actuator link.
    pub host_rx: RxCounters,
    /// Ticks the amplifier held the last command (no fresh frame).
    pub held_ticks: u64,
    /// Ticks the amplifier's watchdog forced zero force (held too long).
    pub zeroed_ticks: u64,
    /// Ticks the actuator force was clipped at `fault.actuator_limit_n`.
    pub saturated_ticks: u64,
    /// Ticks with the amplifier failed.
    pub failed_ticks: u64,
    /// Ticks the probe was dropped out.
    pub dropout_ticks: u64,
    /// Ticks the sensor chain was frozen.
    pub stuck_ticks: u64,
    /// Ticks the board flagged a bad sample, by kind.
    pub bad_samples: BadSamples,
}

impl FaultStats {
    /// Whether anything was injected or found (whether the board reported
    /// does not count).
    pub fn any(&self) -> bool {
        *self != Self { board_reported: self.board_reported, ..Self::default() }
    }
}

/// Ticks whose actuator frame carried each of the board's bad-sample flags.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct BadSamples {
    /// No new conversion (`BoardStatus::ADC_STALE`): a sensor frame missing or refused.
    pub stale: u64,
    /// A used channel at full scale (`BoardStatus::ADC_RANGE`).
    pub out_of_range: u64,
    /// Unchanged for `stuck_samples` conversions (`BoardStatus::ADC_STUCK`).
    pub stuck: u64,
    /// The ADC frame's own CRC failed (`BoardStatus::ADC_CRC`).
    pub crc: u64,
}

/// Cubic Hermite value at fraction `s` of a step of length `h`, from values
/// and slopes at both ends: the Poincaré samples fall between control ticks.
fn hermite(y0: f64, d0: f64, y1: f64, d1: f64, h: f64, s: f64) -> f64 {
    let s2 = s * s;
    let s3 = s2 * s;
    (2.0 * s3 - 3.0 * s2 + 1.0) * y0 + (s3 - 2.0 * s2 + s) * h * d0 + (-2.0 * s3 + 3.0 * s2) * y1 + (s3 - s2) * h * d1
}

/// The statistics of a run, built row by row.
pub struct RunStats {
    /// Rows from which the steady windows are measured (the last quarter).
    steady_from: u64,
    /// The axis strobed.
    axis: Axis,
    drive_period_s: f64,
    dt: f64,
    x: Window,
    y: Window,
    peak_y_m: f64,
    peak_ydot_m_s: f64,
    limit_ydot_m_s: f64,
    peak_force_n: f64,
    peak_command_n: f64,
    limited_ticks: u64,
    fault_ticks: u64,
    status_seen: u16,
}

impl RunStats {
    /// Statistics of a run of `periods` ticks of the loop's plant.
    pub fn new(sc: &Scenario, lp: &ClosedLoop, periods: u64) -> Self {
        // Strobe at the vertical drive period (or horizontal when only it is driven).
        let d = &sc.plant.disturbance;
        let axis = if d.p2_n == 0.0 && d.p1_n != 0.0 { Axis::Horizontal } else { Axis::Vertical };
        Self {
            steady_from: periods - periods / 4,
            axis,
            drive_period_s: std::f64::consts::TAU / lp.plant().drive_rad_s(axis),
            dt: lp.plant().period_s(),
            x: Window::new(),
            y: Window::new(),
            peak_y_m: 0.0,
            peak_ydot_m_s: 0.0,
            limit_ydot_m_s: lp.plant().model().gap.kinematic_limit_m_s(Axis::Vertical),
            peak_force_n: 0.0,
            peak_command_n: 0.0,
            limited_ticks: 0,
            fault_ticks: 0,
            status_seen: 0,
        }
    }

    /// Row `k`, and the state at the end of its period.
    fn add(&mut self, k: u64, r: &TraceRow, after: &State) {
        self.peak_force_n = self.peak_force_n.max(r.u_y_n.abs());
        self.peak_command_n = self.peak_command_n.max(r.u_cmd_n.abs());
        self.limited_ticks += u64::from(r.board.contains(BoardStatus::LIMITED));
        self.fault_ticks += u64::from(r.board.contains(BoardStatus::FAULT));
        self.status_seen |= r.status_bits();
        self.peak_y_m = self.peak_y_m.max(after.y_m.abs());
        self.peak_ydot_m_s = self.peak_ydot_m_s.max(after.ydot_m_s.abs());
        if k < self.steady_from {
            return;
        }
        self.x.add(after.x_m);
        self.y.add(after.y_m);
        // Every drive period that ends inside (t0, t0 + dt]: a Poincaré point.
        let (t0, dt, period) = (r.t_s, self.dt, self.drive_period_s);
        let n0 = (t0 / period).floor() as u64;
        let n1 = ((t0 + dt) / period).floor() as u64;
        for n in (n0 + 1)..=n1 {
            let frac = (n as f64 * period - t0) / dt;
            if self.axis == Axis::Vertical {
                self.y.strobe(hermite(r.y_m, r.ydot_m_s, after.y_m, after.ydot_m_s, dt, frac));
            } else {
                self.x.strobe(hermite(r.x_m, r.xdot_m_s, after.x_m, after.xdot_m_s, dt, frac));
            }
        }
    }
}

/// What watches a run tick by tick: each row and the plant's state at the
/// end of its period, in tick order, as rapier hands its events to an
/// `EventHandler`. The run owns its observers: the trace file ([`Trace`]),
/// the statistics ([`RunStats`]) and the telemetry tap ([`TelemetryTap`]).
/// A new statistic is an observer (or a field of [`RunStats`]).
pub trait RowObserver {
    /// Row `k`, and the state at the end of its period.
    fn observe(&mut self, k: u64, row: &TraceRow, after: &State) -> Result<(), RunError>;
}

impl RowObserver for RunStats {
    fn observe(&mut self, k: u64, row: &TraceRow, after: &State) -> Result<(), RunError> {
        self.add(k, row, after);
        Ok(())
    }
}

/// Whether the trace of a run of `sc` has the active law's column: it has
/// a schedule or takes retunes from outside (and a live view's, `--live`,
/// which asks for the column itself).
pub fn records_law(sc: &Scenario) -> bool {
    !sc.controller.schedule.is_empty() || sc.controller.outside_retunes
}

/// The trace file of a run: every `sim.record_every`-th row, its digest
/// and (for `regress`) its fingerprint.
pub struct Trace<'a> {
    writer: TraceWriter,
    every: u64,
    out: Option<&'a Path>,
    /// The run has a schedule or takes retunes from outside: the active
    /// law's column follows the others.
    law_crc: bool,
}

impl<'a> Trace<'a> {
    /// The CSV trace of a run of `sc` to `out` (none: the digest alone).
    pub fn create(sc: &Scenario, out: Option<&'a Path>, fingerprint: bool) -> Result<Self, RunError> {
        Self::create_as(sc, out, TraceFormat::Csv, fingerprint)
    }

    /// The trace of a run of `sc` to `out` in `format` (an MCAP's channels
    /// and scenario: [`super::recording`]).
    pub fn create_as(
        sc: &Scenario,
        out: Option<&'a Path>,
        format: TraceFormat,
        fingerprint: bool,
    ) -> Result<Self, RunError> {
        Self::create_recording(sc, out, format, fingerprint, records_law(sc))
    }

    /// [`Self::create_as`], with the active law's column when `law_crc`
    /// (a run that takes retunes, from its schedule or outside).
    pub fn create_recording(
        sc: &Scenario,
        out: Option<&'a Path>,
        format: TraceFormat,
        fingerprint: bool,
        law_crc: bool,
    ) -> Result<Self, RunError> {
        let mut columns = TraceRow::COLUMNS.to_vec();
        if law_crc {
            columns.push(TraceRow::LAW_CRC);
        }
        let writer = match format {
            TraceFormat::Csv => TraceWriter::create(out, &columns),
            TraceFormat::Mcap => TraceWriter::create_mcap(
                out,
                &columns,
                super::recording::layout(law_crc),
                &[("scenario", super::recording::scenario_metadata(sc))],
            ),
        };
        let mut writer = writer.map_err(|e| io(out, e))?;
        if fingerprint {
            writer = writer.with_fingerprint(&columns, sc.periods(sc.duration_s) as usize);
        }
        Ok(Self { writer, every: u64::from(sc.record_every), out, law_crc })
    }
}

impl RowObserver for Trace<'_> {
    fn observe(&mut self, k: u64, row: &TraceRow, _after: &State) -> Result<(), RunError> {
        if k.is_multiple_of(self.every) {
            let values = row.values();
            // A u32 is exact in an f64.
            let with_crc: [f64; 12] = std::array::from_fn(|i| values.get(i).copied().unwrap_or(f64::from(row.law_crc)));
            let written = if self.law_crc { &with_crc[..] } else { &values[..] };
            self.writer.row(written).map_err(|e| io(self.out, e))?;
        }
        Ok(())
    }
}

/// The telemetry of a run for outside taps: every `link.telemetry_every`-th
/// row, published where the link's peer offers it.
pub struct TelemetryTap {
    publisher: TelemetryPublisher,
    every: u64,
}

impl TelemetryTap {
    /// A tap on `publisher`, one sample every `every` ticks (0: none).
    pub fn new(publisher: TelemetryPublisher, every: u32) -> Self {
        Self { publisher, every: u64::from(every) }
    }
}

impl RowObserver for TelemetryTap {
    fn observe(&mut self, k: u64, r: &TraceRow, _after: &State) -> Result<(), RunError> {
        if self.every > 0 && k.is_multiple_of(self.every) {
            self.publisher.publish(&Telemetry {
                tick: k,
                t_s: r.t_s,
                x_m: r.x_m,
                y_m: r.y_m,
                z_m: r.z_m,
                xdot_m_s: r.xdot_m_s,
                ydot_m_s: r.ydot_m_s,
                u_y_n: r.u_y_n,
                u_cmd_n: r.u_cmd_n,
                status: u32::from(r.status_bits()),
                _reserved: 0,
            });
        }
        Ok(())
    }
}

/// One closed-loop run; trace to `out` if given, telemetry to `tap`.
pub fn run_loop(
    sc: &Scenario,
    lp: ClosedLoop,
    tap: Option<TelemetryTap>,
    out: Option<&Path>,
) -> Result<RunSummary, RunError> {
    run_loop_with(sc, lp, tap, Trace::create(sc, out, false)?)
}

/// [`run_loop`] into a [`Trace`] made by the caller (with a fingerprint:
/// `regress`).
pub fn run_loop_with(
    sc: &Scenario,
    lp: ClosedLoop,
    tap: Option<TelemetryTap>,
    trace: Trace,
) -> Result<RunSummary, RunError> {
    run_loop_observed(sc, lp, tap, trace, None)
}

/// [`run_loop_with`], each row handed to `extra` too (the live view's
/// feed) after the others.
pub fn run_loop_observed(
    sc: &Scenario,
    mut lp: ClosedLoop,
    mut tap: Option<TelemetryTap>,
    mut trace: Trace,
    mut extra: Option<&mut dyn RowObserver>,
) -> Result<RunSummary, RunError> {
    let periods = sc.periods(sc.duration_s);
    let mut stats = RunStats::new(sc, &lp, periods);
    let _active = crate::stop::Active::start();
    let started = Instant::now();
    for k in 0..periods {
        PROGRESS.fetch_add(1, Relaxed);
        let stopped = if INTERRUPTED.load(Relaxed) {
            Err(RunError::Interrupted { t_s: lp.plant().time_s(), partial: None })
        } else {
            lp.step()
        };
        let row = match stopped {
            Ok(row) => row,
            Err(e) => {
                // A dead peer cannot be told to stop; everything else can.
                if !matches!(e, RunError::Peer { .. }) {
                    let _ = lp.close_link();
                }
                let partial = trace.writer.abandon().map_err(|e| io(trace.out, e))?;
                return Err(e.with_partial(partial));
            }
        };
        let after = lp.plant().state();
        stats.observe(k, &row, after)?;
        trace.observe(k, &row, after)?;
        if let Some(tap) = &mut tap {
            tap.observe(k, &row, after)?;
        }
        if let Some(extra) = &mut extra {
            extra.observe(k, &row, after)?;
        }
    }
    let loop_s = started.elapsed().as_secs_f64();
    let link = lp.close_link()?;
    let fingerprint = trace.writer.take_fingerprint();
    let summary = RunSummary {
        digest: trace.writer.digest(),
        samples: trace.writer.rows(),
        duration_s: lp.plant().time_s(),
        x: stats.x,
        y: stats.y,
        peak_y_m: stats.peak_y_m,
        peak_ydot_m_s: stats.peak_ydot_m_s,
        limit_ydot_m_s: stats.limit_ydot_m_s,
        peak_force_n: stats.peak_force_n,
        peak_command_n: stats.peak_command_n,
        limited_ticks: stats.limited_ticks,
        fault_ticks: stats.fault_ticks,
        status_seen: stats.status_seen,
        design: *lp.design(),
        loop_s,
        link_name: lp.link_name(),
        link,
        fingerprint,
        faults: lp.fault_stats(),
        retunes: lp.retunes(),
    };
    let out = trace.out;
    trace.writer.metadata("summary", &super::recording::summary_metadata(&summary)).map_err(|e| io(out, e))?;
    trace.writer.finish().map_err(|e| io(out, e))?;
    Ok(summary)
}
