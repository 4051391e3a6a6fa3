//! Time-domain runs: one scenario in-process, and the detuning sweeps.

use std::fmt;
use std::path::{Path, PathBuf};

use firmware::board::VirtualBoard;
use firmware::ipc::Telemetry;
use shared::channel::{Bundle, Channel, Frame, Injected, Receiver, RxCounters};
use shared::devices::{code_to_si, dac_decode, ActuatorModel, AdcFrame, SensorModel, CH_ACCEL_Y, CH_PROBE_Y, CODE_MAX};
use shared::plant::{Model, Plant, PlantError, PlantSpec, SetupError, State};
use shared::resonance::PrimaryResonance;
use shared::wire::{self, ActuatorFrame, SensorFrame, SENSOR_ACT_FAULT, SENSOR_ENABLE, SENSOR_EXT_FAULT, WIRE_MAX};
use shared::{Axis, Words};

use crate::design::{design, Design};
use crate::link::{IpcLink, Link, LinkError, LinkOptions, LinkStats, Reply};
use crate::output::{Fingerprint, Trace};
use crate::scenario::{FaultWindow, InputError, Scenario};

/// Trace columns of a run, in order.
pub const TRACE_COLUMNS: &[&str] =
    &["t_s", "x_m", "y_m", "z_m", "xdot_m_s", "ydot_m_s", "u_y_n", "u_cmd_n", "y_meas_m", "ydd_meas_m_s2", "status"];

/// Why a run did not complete.
#[derive(Debug)]
pub enum RunError {
    /// The scenario cannot be built (bad or non-physical input).
    Input(InputError),
    /// The plant failed during the run; the rows so far are kept.
    Plant {
        /// What failed, when, which signal.
        error: PlantError,
        /// Where the rows written so far were kept.
        partial: Option<PathBuf>,
    },
    /// An output could not be written.
    Io(String),
    /// The link between plant and board failed on this side.
    Link(String),
    /// Regression cases did not match their golden fingerprints.
    Mismatch(String),
    /// Stopped by Ctrl-C (SIGINT) or SIGTERM; the rows so far are kept.
    Interrupted {
        /// Simulated time reached.
        t_s: f64,
        /// Where the rows written so far were kept.
        partial: Option<PathBuf>,
    },
    /// The peer (firmware) failed: died, hung, fell silent.
    Peer {
        /// What happened, naming the firmware.
        message: String,
        /// Where the rows written so far were kept.
        partial: Option<PathBuf>,
    },
}

impl From<LinkError> for RunError {
    fn from(e: LinkError) -> Self {
        if e.peer {
            Self::Peer { message: e.message, partial: None }
        } else {
            Self::Link(e.message)
        }
    }
}

/// "; the trace so far is in NAME (incomplete)" when rows were kept.
fn kept(partial: &Option<PathBuf>) -> String {
    partial.as_ref().map_or_else(String::new, |p| format!("; the trace so far is in {} (incomplete)", p.display()))
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Input(e) => write!(f, "{e}"),
            Self::Plant { error, partial } => write!(f, "{error}{}", kept(partial)),
            Self::Io(e) => write!(f, "{e}"),
            Self::Link(e) => write!(f, "link: {e}"),
            Self::Mismatch(e) => write!(f, "{e}"),
            Self::Interrupted { t_s, partial } => write!(f, "interrupted at t = {t_s:.4} s{}", kept(partial)),
            Self::Peer { message, partial } => write!(f, "{message}{}", kept(partial)),
        }
    }
}

impl From<InputError> for RunError {
    fn from(e: InputError) -> Self {
        Self::Input(e)
    }
}

/// Maps a model-building failure to the input it concerns.
pub fn setup_error(e: SetupError) -> InputError {
    InputError(format!("scenario: {e}"))
}

/// Builds the plant of a scenario.
pub fn build_plant(spec: &PlantSpec) -> Result<Plant, InputError> {
    Plant::new(spec).map_err(setup_error)
}

/// Builds the linearised model of a scenario (steady state, coefficients).
pub fn build_model(spec: &PlantSpec) -> Result<Model, InputError> {
    // Plant::new also refuses overrides with the full model: build through it.
    build_plant(spec).map(|p| *p.model())
}

fn io(path: Option<&Path>, e: std::io::Error) -> RunError {
    match path {
        Some(p) => RunError::Io(format!("cannot write {}: {}", p.display(), crate::scenario::io_reason(&e))),
        None => RunError::Io(crate::scenario::io_reason(&e)),
    }
}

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
    fn new() -> Self {
        Self {
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            strobe_min: f64::INFINITY,
            strobe_max: f64::NEG_INFINITY,
            strobes: 0,
        }
    }

    fn add(&mut self, v: f64) {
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
    /// Transport name.
    pub link_name: &'static str,
    /// Timing of a paced inter-process run.
    pub link: Option<LinkStats>,
    /// Block hashes of the trace, when asked for (`regress`).
    pub fingerprint: Option<Fingerprint>,
    /// What was injected, and what each side found.
    pub faults: FaultStats,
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

/// Ticks whose actuator frame carried each of the board's bad-sample flags.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct BadSamples {
    /// No new conversion (`ACT_ADC_STALE`): a sensor frame missing or refused.
    pub stale: u64,
    /// A used channel at full scale (`ACT_ADC_RANGE`).
    pub out_of_range: u64,
    /// Unchanged for `stuck_samples` conversions (`ACT_ADC_STUCK`).
    pub stuck: u64,
    /// The ADC frame's own CRC failed (`ACT_ADC_CRC`).
    pub crc: u64,
}

impl BadSamples {
    fn count(&mut self, status: u16) {
        self.stale += u64::from(status & wire::ACT_ADC_STALE != 0);
        self.out_of_range += u64::from(status & wire::ACT_ADC_RANGE != 0);
        self.stuck += u64::from(status & wire::ACT_ADC_STUCK != 0);
        self.crc += u64::from(status & wire::ACT_ADC_CRC != 0);
    }
}

/// What the amplifier holds: the last fresh command, the board status that
/// came with it, and the ticks since.
#[derive(Clone, Copy, Debug, Default)]
struct Held {
    command_n: f64,
    status: u16,
    ticks: u32,
}

/// Cubic Hermite value at fraction `s` of a step of length `h`, from values
/// and slopes at both ends: the Poincaré samples fall between control ticks.
fn hermite(y0: f64, d0: f64, y1: f64, d1: f64, h: f64, s: f64) -> f64 {
    let s2 = s * s;
    let s3 = s2 * s;
    (2.0 * s3 - 3.0 * s2 + 1.0) * y0 + (s3 - 2.0 * s2 + s) * h * d0 + (-2.0 * s3 + 3.0 * s2) * y1 + (s3 - s2) * h * d1
}

/// The board in this process, no transport: the same frames, handed over
/// as values when the link injects no faults (the codec would give back
/// what it took: `wire`'s round-trip tests and the fuzzers check it), as
/// bytes when it does.
pub struct Inproc {
    board: VirtualBoard,
    /// The tick sent and what came with it (bytes in `bytes`).
    sent: Option<(u64, Carried)>,
    bytes: Bundle,
}

impl Inproc {
    /// The board of a design.
    pub fn new(design: &Design) -> Result<Self, InputError> {
        let board = VirtualBoard::new(design.board).map_err(|e| InputError(format!("{}: {}", e.key, e.allowed)))?;
        Ok(Self { board, sent: None, bytes: Bundle::new() })
    }
}

impl Link for Inproc {
    fn send(&mut self, tick: u64, sensor: &[Frame]) -> Result<(), LinkError> {
        self.bytes = sensor.iter().copied().collect();
        self.sent = Some((tick, Carried::Bytes));
        Ok(())
    }

    fn takes_frames(&self) -> bool {
        true
    }

    fn send_frame(&mut self, tick: u64, sensor: &SensorFrame) -> Result<(), LinkError> {
        self.sent = Some((tick, Carried::Frame(*sensor)));
        Ok(())
    }

    fn receive(&mut self, tick: u64) -> Result<Reply, LinkError> {
        let (sent, what) = self
            .sent
            .take()
            .ok_or_else(|| LinkError { message: format!("tick {tick} received before it was sent"), peer: false })?;
        let (out, _) = match what {
            Carried::Frame(f) => self.board.tick_decoded(sent, Some(f)),
            Carried::Bytes => self.board.tick(sent, &self.bytes),
        };
        Ok(Reply::Decoded(out))
    }

    fn name(&self) -> &'static str {
        "inproc"
    }
}

/// Set by the signal handler of `mill-host` (Ctrl-C, SIGTERM); every run
/// checks it once per tick and stops cleanly.
pub static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Control ticks simulated by this process so far, in every run and sweep:
/// the command line draws its progress bar from it.
pub static PROGRESS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Trace status bit set by the host: no usable actuator frame this tick (a
/// realtime overrun, or a frame lost, late or corrupt on the link); the
/// amplifier held the previous command. The board's bits are below.
pub const STATUS_HELD: u16 = 1 << 15;
/// Trace status bit set by the host: held longer than `actuator.hold_ticks`,
/// the amplifier's watchdog forced zero force.
pub const STATUS_ZEROED: u16 = 1 << 14;

/// One tick's record.
#[derive(Clone, Copy, Debug)]
pub struct Tick {
    /// The trace row (columns of [`TRACE_COLUMNS`]).
    pub row: [f64; 11],
    /// Actuator status bits.
    pub status: u16,
}

/// The plant, its sensors and actuator, and the board behind a link.
pub struct ClosedLoop<L> {
    plant: Plant,
    sensors: SensorModel,
    actuator: ActuatorModel,
    link: L,
    design: Design,
    seq: u32,
    applied_n: f64,
    held: Held,
    hold_ticks: u32,
    enable: (u64, u64),
    interlock: u64,
    sensor_link: Channel,
    actuator_link: Channel,
    rx: Receiver,
    plant_faults: PlantFaults,
    last_adc: AdcFrame,
    stats: FaultStats,
    sensor_buf: [u8; WIRE_MAX],
    sensor_arrived: Bundle,
    /// The next tick's sensor sample, made ahead while the board computes.
    next: Option<Result<Sample, PlantError>>,
    /// Ticks of the run: nothing is sampled ahead for a tick past them.
    horizon: u64,
}

/// One tick's sensor sample: the state it saw, and what the link carries.
#[derive(Clone, Debug)]
struct Sample {
    tick: u64,
    t_s: f64,
    state: State,
    adc: AdcFrame,
    /// The amplifier has failed (the fault contact is open).
    failed: bool,
    carried: Carried,
    /// Already handed to the link (sent ahead).
    sent: bool,
}

/// What the sensor link carries in one tick.
#[derive(Clone, Copy, Debug)]
enum Carried {
    /// A link without faults to a board that takes values: the frame itself.
    Frame(SensorFrame),
    /// What arrived through the link's faults, encoded, in a buffer beside
    /// it (the loop's `sensor_arrived`, refilled only after it was sent).
    Bytes,
}

/// The faults of the plant's own devices: windows of simulated time, and the
/// tick the amplifier fails.
#[derive(Clone, Copy, Debug)]
struct PlantFaults {
    dropout: Option<FaultWindow>,
    stuck: Option<FaultWindow>,
    limit_n: Option<f64>,
    fail_at: u64,
}

impl<L: Link> ClosedLoop<L> {
    /// Builds the loop of a scenario around `link`.
    pub fn new(sc: &Scenario, model: &Model, design: Design, link: L) -> Result<Self, InputError> {
        let plant = Plant::from_model(model, &sc.plant).map_err(setup_error)?;
        let t = plant.period_s();
        let actuator = ActuatorModel::new(design.actuator, t)
            .ok_or_else(|| InputError("actuator: configuration outside the model".into()))?;
        let tick_at = |s: f64| (s * sc.plant.control_rate_hz).round() as u64;
        let c = &sc.controller;
        Ok(Self {
            plant,
            sensors: SensorModel::new(sc.sensor),
            actuator,
            link,
            design,
            seq: 0,
            applied_n: 0.0,
            held: Held::default(),
            hold_ticks: sc.actuator.hold_ticks,
            enable: (tick_at(c.enable_at_s), c.disable_at_s.map_or(u64::MAX, tick_at)),
            interlock: c.interlock_at_s.map_or(u64::MAX, tick_at),
            sensor_link: Channel::new(sc.fault.sensor),
            actuator_link: Channel::new(sc.fault.actuator),
            rx: Receiver::default(),
            plant_faults: PlantFaults {
                dropout: sc.fault.sensor_dropout,
                stuck: sc.fault.sensor_stuck,
                limit_n: sc.fault.actuator_limit_n,
                fail_at: sc.fault.actuator_fail_at_s.map_or(u64::MAX, tick_at),
            },
            last_adc: AdcFrame::default(),
            stats: FaultStats::default(),
            sensor_buf: [0; WIRE_MAX],
            sensor_arrived: Bundle::new(),
            next: None,
            horizon: sc.periods(sc.duration_s),
        })
    }

    /// The actuator's force over this period: its model's output, zero when
    /// the amplifier failed, clipped at an injected saturation.
    fn apply(&mut self, failed: bool) -> f64 {
        let mut applied = self.actuator.advance();
        if failed {
            // A failed amplifier drives nothing, whatever the valve's state.
            applied = 0.0;
            self.stats.failed_ticks += 1;
        }
        if let Some(limit) = self.plant_faults.limit_n {
            if applied.abs() > limit {
                applied = applied.clamp(-limit, limit);
                self.stats.saturated_ticks += 1;
            }
        }
        applied
    }

    /// Injected faults and what each side counted, so far.
    pub fn fault_stats(&self) -> FaultStats {
        FaultStats {
            sensor_injected: self.sensor_link.injected(),
            actuator_injected: self.actuator_link.injected(),
            host_rx: self.rx.counters(),
            ..self.stats
        }
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The plant, to change its drive (sweeps). The loop then samples each
    /// tick at its start, never ahead: a sample made ahead would have seen
    /// the plant before the change.
    pub fn plant_mut(&mut self) -> &mut Plant {
        self.horizon = 0;
        debug_assert!(self.next.is_none(), "plant changed after a sample was made ahead");
        &mut self.plant
    }

    /// The design in use.
    pub fn design(&self) -> &Design {
        &self.design
    }

    /// The link.
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// Samples the plant at the current tick into a sensor frame, through
    /// the sensor link's faults.
    fn sample(&mut self) -> Result<Sample, PlantError> {
        let k = self.plant.tick();
        let state = *self.plant.state();
        // The chock accelerometer sees the acceleration just before the
        // command of this tick takes over (the force of the last period).
        let [xdd, ydd] = self.plant.acceleration([0.0, self.applied_n])?;
        let mut adc = self.sensors.sample([state.y_m, ydd, state.x_m, xdd]);
        let t_s = self.plant.time_s();
        let pf = self.plant_faults;
        // A frozen chain repeats its last live conversion, DRDY and all.
        if pf.stuck.is_some_and(|w| w.contains(t_s)) {
            adc = self.last_adc;
            self.stats.stuck_ticks += 1;
        } else {
            self.last_adc = adc;
        }
        // An open eddy-current probe reads full scale.
        if pf.dropout.is_some_and(|w| w.contains(t_s)) {
            adc.codes[CH_PROBE_Y] = CODE_MAX;
            self.stats.dropout_ticks += 1;
        }
        let failed = k >= pf.fail_at;
        let mut status = 0;
        if k >= self.enable.0 && k < self.enable.1 {
            status |= SENSOR_ENABLE;
        }
        if k >= self.interlock {
            status |= SENSOR_EXT_FAULT;
        }
        if failed {
            status |= SENSOR_ACT_FAULT;
        }
        let frame = SensorFrame { seq: self.seq, tick: k, status, adc: adc.encode() };
        self.seq = self.seq.wrapping_add(1);
        let carried = if self.link.takes_frames() && self.sensor_link.is_transparent() {
            Carried::Frame(frame)
        } else {
            // A sensor frame always fits (`wire`'s test encodes the largest).
            let n = wire::encode(&frame, &mut self.sensor_buf).unwrap_or(0);
            self.sensor_arrived = self.sensor_link.pass(k, Some(&self.sensor_buf[..n]));
            Carried::Bytes
        };
        Ok(Sample { tick: k, t_s, state, adc, failed, carried, sent: false })
    }

    /// Hands a tick's sample to the link.
    fn send(&mut self, sample: &Sample) -> Result<(), LinkError> {
        match &sample.carried {
            Carried::Frame(f) => self.link.send_frame(sample.tick, f),
            Carried::Bytes => self.link.send(sample.tick, &self.sensor_arrived),
        }
    }

    /// The board's answer to tick `k`, through the actuator link's faults.
    fn answer(&mut self, k: u64, reply: Reply) -> Option<ActuatorFrame> {
        let bytes = match reply {
            Reply::Decoded(f) if self.actuator_link.is_transparent() => {
                return self.rx.accept_decoded(k, [Some(f)]);
            }
            Reply::Decoded(f) => {
                let mut buf = [0u8; WIRE_MAX];
                // An actuator frame always fits (`wire`'s test encodes the largest).
                let n = wire::encode(&f, &mut buf).unwrap_or(0);
                Some(Frame::new(&buf[..n]))
            }
            Reply::Frame(f) => Some(f),
            Reply::Missed => None,
        };
        let back = self.actuator_link.pass(k, bytes.as_ref().map(Frame::bytes));
        self.rx.accept::<ActuatorFrame>(k, &back)
    }

    /// Integrates one control period with the actuator's force, then samples
    /// the next tick (an error in that sample is the next tick's).
    fn integrate(&mut self, failed: bool) -> Result<f64, PlantError> {
        let applied = self.apply(failed);
        self.plant.step([0.0, applied])?;
        self.applied_n = applied;
        if self.plant.tick() < self.horizon {
            self.next = Some(self.sample());
        }
        Ok(applied)
    }

    /// One control tick: sample, exchange frames, actuate, integrate.
    ///
    /// With a transport delay the period's force does not depend on this
    /// tick's command: the plant integrates and the next tick is sampled
    /// while the board computes, and the next sensor frame leaves as soon as
    /// the answer is in. The same operations in the same order as without
    /// the overlap, so the same digest.
    pub fn step(&mut self) -> Result<Tick, RunError> {
        let plant_error = |error| RunError::Plant { error, partial: None };
        let now = match self.next.take() {
            Some(sample) => sample,
            None => self.sample(),
        }
        .map_err(plant_error)?;
        let k = now.tick;
        if !now.sent {
            self.send(&now)?;
        }
        let overlap = self.design.actuator.delay_samples > 0;
        let mut applied = 0.0;
        if overlap {
            applied = self.integrate(now.failed).map_err(plant_error)?;
        }
        let reply = self.link.receive(k)?;
        match self.next.take() {
            Some(Ok(mut next)) => {
                self.send(&next)?;
                next.sent = true;
                self.next = Some(Ok(next));
            }
            // Nothing made ahead, or its error: the next tick's to report.
            other => self.next = other,
        }
        let (command, board_status) = match self.answer(k, reply) {
            Some(f) => {
                let command = dac_decode(&f.dac, self.design.actuator.dac_full_scale_n).unwrap_or(0.0);
                self.held = Held { command_n: command, status: f.status, ticks: 0 };
                self.stats.board_rx = f.rx;
                self.stats.bad_samples.count(f.status);
                (command, f.status)
            }
            // No fresh command: the amplifier holds its last one, then its
            // watchdog forces zero force.
            None => {
                let h = &mut self.held;
                h.ticks = h.ticks.saturating_add(1);
                self.stats.held_ticks += 1;
                if h.ticks > self.hold_ticks {
                    self.stats.zeroed_ticks += 1;
                    (0.0, h.status | STATUS_HELD | STATUS_ZEROED)
                } else {
                    (h.command_n, h.status | STATUS_HELD)
                }
            }
        };
        self.actuator.push(if now.failed { 0.0 } else { command });
        if !overlap {
            applied = self.integrate(now.failed).map_err(plant_error)?;
        }
        let (s, adc) = (now.state, now.adc);
        let fs = self.sensors.config().full_scale;
        Ok(Tick {
            row: [
                now.t_s,
                s.x_m,
                s.y_m,
                s.film_m,
                s.xdot_m_s,
                s.ydot_m_s,
                applied,
                command,
                f64::from(code_to_si(adc.codes[CH_PROBE_Y], fs[CH_PROBE_Y] as f32)),
                f64::from(code_to_si(adc.codes[CH_ACCEL_Y], fs[CH_ACCEL_Y] as f32)),
                f64::from(board_status),
            ],
            status: board_status,
        })
    }
}

/// Builds the in-process loop of a scenario.
pub fn inproc_loop(sc: &Scenario) -> Result<ClosedLoop<Inproc>, InputError> {
    let model = build_model(&sc.plant)?;
    let d = design(sc, &model)?;
    ClosedLoop::new(sc, &model, d, Inproc::new(&d)?)
}

/// One closed-loop run; trace to `out` if given.
pub fn run_loop<L: Link>(sc: &Scenario, lp: ClosedLoop<L>, out: Option<&Path>) -> Result<RunSummary, RunError> {
    run_loop_with(sc, lp, out, false)
}

/// [`run_loop`], keeping a [`Fingerprint`] of the trace when `fingerprint`.
pub fn run_loop_with<L: Link>(
    sc: &Scenario,
    mut lp: ClosedLoop<L>,
    out: Option<&Path>,
    fingerprint: bool,
) -> Result<RunSummary, RunError> {
    let telemetry_every = u64::from(sc.link.telemetry_every);
    let mut trace = Trace::create(out, TRACE_COLUMNS).map_err(|e| io(out, e))?;
    if fingerprint {
        trace = trace.with_fingerprint(TRACE_COLUMNS, sc.periods(sc.duration_s) as usize);
    }
    let periods = sc.periods(sc.duration_s);
    let steady_from = periods - periods / 4;
    let (mut x, mut y) = (Window::new(), Window::new());
    let (mut peak_y, mut peak_u, mut peak_cmd) = (0.0f64, 0.0f64, 0.0f64);
    let (mut limited, mut faults, mut seen) = (0u64, 0u64, 0u16);
    // Strobe at the vertical drive period (or horizontal when only it is driven).
    let axis = if sc.plant.disturbance.p2_n == 0.0 && sc.plant.disturbance.p1_n != 0.0 {
        Axis::Horizontal
    } else {
        Axis::Vertical
    };
    let drive_period = std::f64::consts::TAU / lp.plant().drive_rad_s(axis);
    let dt = lp.plant().period_s();
    for k in 0..periods {
        PROGRESS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed) {
            let _ = lp.link_mut().finish();
            let partial = trace.abandon().map_err(|e| io(out, e))?;
            return Err(RunError::Interrupted { t_s: lp.plant().time_s(), partial });
        }
        let tick = match lp.step() {
            Ok(t) => t,
            Err(RunError::Plant { error, .. }) => {
                let _ = lp.link_mut().finish();
                let partial = trace.abandon().map_err(|e| io(out, e))?;
                return Err(RunError::Plant { error, partial });
            }
            Err(RunError::Peer { message, .. }) => {
                let partial = trace.abandon().map_err(|e| io(out, e))?;
                return Err(RunError::Peer { message, partial });
            }
            Err(e) => {
                let _ = trace.abandon();
                return Err(e);
            }
        };
        let r = tick.row;
        peak_u = peak_u.max(r[6].abs());
        peak_cmd = peak_cmd.max(r[7].abs());
        limited += u64::from(tick.status & wire::ACT_LIMITED != 0);
        faults += u64::from(tick.status & wire::ACT_FAULT != 0);
        seen |= tick.status;
        let after = *lp.plant().state();
        peak_y = peak_y.max(after.y_m.abs());
        if k >= steady_from {
            x.add(after.x_m);
            y.add(after.y_m);
            let t0 = r[0];
            // Every drive period that ends inside (t0, t0 + dt]: a Poincaré point.
            let n0 = (t0 / drive_period).floor() as u64;
            let n1 = ((t0 + dt) / drive_period).floor() as u64;
            for n in (n0 + 1)..=n1 {
                let frac = (n as f64 * drive_period - t0) / dt;
                let (a, da, b, db) = if axis == Axis::Vertical {
                    (r[2], r[5], after.y_m, after.ydot_m_s)
                } else {
                    (r[1], r[4], after.x_m, after.xdot_m_s)
                };
                let v = hermite(a, da, b, db, dt, frac);
                if axis == Axis::Vertical {
                    y.strobe(v);
                } else {
                    x.strobe(v);
                }
            }
        }
        if k % u64::from(sc.record_every) == 0 {
            trace.row(&r).map_err(|e| io(out, e))?;
        }
        if telemetry_every > 0 && k % telemetry_every == 0 {
            lp.link_mut().telemetry(&Telemetry {
                tick: k,
                t_s: r[0],
                x_m: r[1],
                y_m: r[2],
                z_m: r[3],
                xdot_m_s: r[4],
                ydot_m_s: r[5],
                u_y_n: r[6],
                u_cmd_n: r[7],
                status: u32::from(tick.status),
                _reserved: 0,
            });
        }
    }
    let link = lp.link_mut().finish()?;
    let fault_stats = lp.fault_stats();
    let fingerprint = trace.take_fingerprint();
    let samples = trace.rows();
    let digest = trace.finish().map_err(|e| io(out, e))?;
    Ok(RunSummary {
        digest,
        samples,
        duration_s: lp.plant().time_s(),
        x,
        y,
        peak_y_m: peak_y,
        peak_force_n: peak_u,
        peak_command_n: peak_cmd,
        limited_ticks: limited,
        fault_ticks: faults,
        status_seen: seen,
        design: *lp.design(),
        link_name: lp.link_mut().name(),
        link,
        fingerprint,
        faults: fault_stats,
    })
}

/// One run in-process; trace to `out` if given.
pub fn simulate_inproc(sc: &Scenario, out: Option<&Path>) -> Result<RunSummary, RunError> {
    run_loop(sc, inproc_loop(sc)?, out)
}

/// Builds the loop of a scenario with the firmware in its own process.
pub fn ipc_loop(sc: &Scenario, opts: LinkOptions) -> Result<ClosedLoop<IpcLink>, RunError> {
    let model = build_model(&sc.plant)?;
    let d = design(sc, &model)?;
    let link = IpcLink::start(&d.board, sc.plant.control_rate_hz, sc.periods(sc.duration_s), opts)?;
    Ok(ClosedLoop::new(sc, &model, d, link)?)
}

/// One run with the firmware in its own process; trace to `out` if given.
pub fn simulate_ipc(sc: &Scenario, opts: LinkOptions, out: Option<&Path>) -> Result<RunSummary, RunError> {
    run_loop(sc, ipc_loop(sc, opts)?, out)
}

/// Eq. 43 for one axis of the scenario.
pub fn resonance(sc: &Scenario, model: &Model, axis: Axis) -> Result<PrimaryResonance, InputError> {
    let c = &model.modal;
    let m = sc.plant.mill.mass_kg;
    let d = &sc.plant.disturbance;
    let (r, key) = if axis == Axis::Vertical {
        let r = PrimaryResonance {
            alpha_1_s: c.alpha2_1_s,
            omega_rad_s: c.omega2_rad_s,
            cubic_1_m2_s2: c.eta2,
            forcing_m_s2: d.p2_n / m,
        };
        (r, "disturbance.p2_n")
    } else {
        let r = PrimaryResonance {
            alpha_1_s: c.alpha1_1_s,
            omega_rad_s: c.omega1_rad_s,
            cubic_1_m2_s2: c.xi1,
            forcing_m_s2: d.p1_n / m,
        };
        (r, "disturbance.p1_n")
    };
    if r.forcing_m_s2 == 0.0 {
        let name = axis.as_str();
        return Err(InputError(format!(
            "{key} = 0: the {name} response is identically zero; set e.g. --set {key}=5e5"
        )));
    }
    Ok(r)
}

/// Sweep direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Detuning rising.
    Up,
    /// Detuning falling.
    Down,
}

impl Direction {
    /// CSV word.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Up => "up",
            Self::Down => "down",
        }
    }
}

/// One measured point of a sweep.
#[derive(Clone, Copy, Debug)]
pub struct SweepPoint {
    /// Detuning.
    pub sigma_rad_s: f64,
    /// Direction of the sweep it belongs to.
    pub direction: Direction,
    /// Steady amplitude (half peak-to-peak over the measuring window).
    pub amplitude_m: f64,
}

/// Steps the detuning of `axis` through `sigmas` up,
/// and back down, each direction on its own thread starting from the
/// equilibrium at its first detuning; the state carries over between steps, so
/// each direction follows its branch until the branch ends.
pub fn sweep(sc: &Scenario, axis: Axis, sigmas: &[f64]) -> Result<Vec<SweepPoint>, RunError> {
    let model = build_model(&sc.plant)?;
    let d = design(sc, &model)?;
    let settle = sc.periods(sc.settle_s);
    let measure = sc.periods(sc.measure_s);
    let one = |dir: Direction| -> Result<Vec<SweepPoint>, RunError> {
        let order: Vec<f64> = match dir {
            Direction::Up => sigmas.to_vec(),
            Direction::Down => sigmas.iter().rev().copied().collect(),
        };
        let mut lp = ClosedLoop::new(sc, &model, d, Inproc::new(&d)?)?;
        let mut points = Vec::with_capacity(order.len());
        for sigma in order {
            if INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed) {
                return Err(RunError::Interrupted { t_s: lp.plant().time_s(), partial: None });
            }
            lp.plant_mut().set_detuning(axis, sigma);
            let mut w = Window::new();
            for k in 0..(settle + measure) {
                PROGRESS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                lp.step()?;
                if k >= settle {
                    let s = lp.plant().state();
                    w.add(if axis == Axis::Horizontal { s.x_m } else { s.y_m });
                }
            }
            points.push(SweepPoint { sigma_rad_s: sigma, direction: dir, amplitude_m: w.amplitude() });
        }
        Ok(points)
    };
    let (up, down) = std::thread::scope(|s| {
        let down = s.spawn(|| one(Direction::Down));
        let up = one(Direction::Up);
        (up, down.join().unwrap_or_else(|_| Err(RunError::Io("sweep thread panicked".into()))))
    });
    let mut all = up?;
    all.extend(down?);
    Ok(all)
}

/// The largest amplitude change between neighbouring points of one direction:
/// (σ before, σ after, amplitude before, amplitude after).
pub fn largest_step(points: &[SweepPoint], dir: Direction) -> Option<(f64, f64, f64, f64)> {
    let pts: Vec<&SweepPoint> = points.iter().filter(|p| p.direction == dir).collect();
    pts.windows(2)
        .map(|w| (w[0].sigma_rad_s, w[1].sigma_rad_s, w[0].amplitude_m, w[1].amplitude_m))
        .max_by(|a, b| (a.3 - a.2).abs().total_cmp(&(b.3 - b.2).abs()))
}
