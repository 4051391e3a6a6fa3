//! The closed loop: the plant (a [`LoopPlant`]: a [`Plant`], or a stand of
//! a train), its sensor chain
//! ([`SensorChain`]), the board behind a [`Link`] and the amplifier
//! ([`Amplifier`]), stepped one control tick at a time by
//! [`ClosedLoop::step`], the one place the order of a tick's stages is
//! written (sense, send, look-ahead, receive, actuate, integrate).

use shared::channel::RxCounters;
use shared::devices::{code_to_si, AdcFrame, CH_ACCEL_Y, CH_PROBE_Y};
use shared::plant::{Model, Plant, PlantError, State};
use shared::wire::{ActuatorFrame, BoardStatus, SensorFrame};

use super::amplifier::{Amplifier, HostStatus};
use super::sensor_chain::SensorChain;
use super::{setup_error, FaultStats, RetuneCounts, RunError};
use crate::design::{Design, ScheduledRetune};
use crate::link::{Link, RetuneAck};
use crate::scenario::{InputError, Scenario};
use ipc::retune::{self as outside, RetuneService};
use shared::control::LawParams;

/// Where retunes from outside a running loop come from: the iceoryx2
/// service (`controller.retune = on`) or the live view's parameters
/// (`--live`, `sim::live`). Polled at each tick boundary, never waited for.
pub trait RetuneSource {
    /// The next request that arrived, if any (never waits).
    fn poll(&self) -> Option<outside::Retune>;
    /// The answer to a request (dropped rather than waited for).
    fn answer(&self, ack: &outside::RetuneAck);
}

impl RetuneSource for RetuneService {
    fn poll(&self) -> Option<outside::Retune> {
        RetuneService::poll(self)
    }

    fn answer(&self, ack: &outside::RetuneAck) {
        RetuneService::answer(self, ack);
    }
}

/// One row of a run's trace: what the plant did in one control tick.
///
/// Its first eight fields repeat [`ipc::telemetry::Telemetry`]'s on purpose:
/// that one is a `#[repr(C)]` wire layout for outside taps (the Python tap
/// reads it by offset; a tick counter, the statuses folded into one word, no
/// measured channels), this one the trace's columns with the board's and the
/// host's statuses as types. `sim::run`'s `telemetry` maps the one onto the
/// other. A struct nested in both would have to live in `ipc` (it needs
/// iceoryx2's `ZeroCopySend`), tying the simulation's row to the transport,
/// and would change every field's path, not the copying.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceRow {
    /// Time of the tick.
    pub t_s: f64,
    /// Horizontal roll displacement at the tick.
    pub x_m: f64,
    /// Vertical roll displacement.
    pub y_m: f64,
    /// Entry film thickness.
    pub z_m: f64,
    /// Horizontal velocity.
    pub xdot_m_s: f64,
    /// Vertical velocity.
    pub ydot_m_s: f64,
    /// Actuator force applied over the period.
    pub u_y_n: f64,
    /// Force the amplifier was commanded this tick.
    pub u_cmd_n: f64,
    /// The probe's displacement as the board reads it.
    pub y_meas_m: f64,
    /// The accelerometer's reading as the board reads it.
    pub ydd_meas_m_s2: f64,
    /// What the board reported (with the command it sent, or held).
    pub board: BoardStatus,
    /// What the host's amplifier did.
    pub host: HostStatus,
    /// The CRC of the configuration the board ran this tick with, as it
    /// acknowledged it (`firmware::stream::config_crc`): the [`Self::LAW_CRC`]
    /// column of a run with a schedule.
    pub law_crc: u32,
}

impl TraceRow {
    /// Trace columns, in the order of [`TraceRow::values`].
    pub const COLUMNS: [&'static str; 11] =
        ["t_s", "x_m", "y_m", "z_m", "xdot_m_s", "ydot_m_s", "u_y_n", "u_cmd_n", "y_meas_m", "ydd_meas_m_s2", "status"];

    /// The column of the active law, after [`Self::COLUMNS`], in the trace
    /// of a run with a `controller.schedule` only (so that every other
    /// trace, and its digest, is as before).
    pub const LAW_CRC: &'static str = "law_crc";

    /// The row's values, in the order of [`TraceRow::COLUMNS`].
    pub fn values(&self) -> [f64; 11] {
        [
            self.t_s,
            self.x_m,
            self.y_m,
            self.z_m,
            self.xdot_m_s,
            self.ydot_m_s,
            self.u_y_n,
            self.u_cmd_n,
            self.y_meas_m,
            self.ydd_meas_m_s2,
            f64::from(self.status_bits()),
        ]
    }

    /// The `status` column: the board's bits and the host's in one word.
    pub fn status_bits(&self) -> u16 {
        self.board.bits() | self.host.bits()
    }
}

/// One tick's sensor sample: the state it saw and its frame.
#[derive(Clone, Copy, Debug)]
struct Sample {
    t_s: f64,
    state: State,
    adc: AdcFrame,
    /// The amplifier has failed (the fault contact is open).
    failed: bool,
    frame: SensorFrame,
    /// Already handed to the link (sent ahead).
    sent: bool,
    /// The CRC of the board's configuration when the frame was sent: the
    /// law the board runs this tick with.
    law_crc: u32,
}

/// What the board's answers said about the board.
#[derive(Clone, Copy, Debug, Default)]
struct BoardCounts {
    /// The board's receiver's counts, as its last kept answer reported them.
    rx: RxCounters,
    /// An answer was kept (the counts are the board's, not the default).
    reported: bool,
    bad_samples: super::BadSamples,
}

/// What the loop needs of its plant: one stand, stepped a control period
/// at a time under its actuator's force, that its sensors read. A single
/// stand ([`Plant`]) or one stand of a train (`crate::train::TrainStand`).
pub trait LoopPlant {
    /// Control periods stepped.
    fn tick(&self) -> u64;
    /// Simulated time.
    fn time_s(&self) -> f64;
    /// The control period.
    fn period_s(&self) -> f64;
    /// The stand's state now.
    fn state(&self) -> State;
    /// The stand's accelerations (ẍ, ÿ) now under the forces `u_n`.
    fn acceleration(&mut self, u_n: [f64; 2]) -> Result<[f64; 2], PlantError>;
    /// One control period with the forces `u_n` = (u_x, u_y) held.
    fn step(&mut self, u_n: [f64; 2]) -> Result<(), PlantError>;
}

impl LoopPlant for Plant {
    fn tick(&self) -> u64 {
        Plant::tick(self)
    }
    fn time_s(&self) -> f64 {
        Plant::time_s(self)
    }
    fn period_s(&self) -> f64 {
        Plant::period_s(self)
    }
    fn state(&self) -> State {
        *Plant::state(self)
    }
    fn acceleration(&mut self, u_n: [f64; 2]) -> Result<[f64; 2], PlantError> {
        Plant::acceleration(self, u_n)
    }
    fn step(&mut self, u_n: [f64; 2]) -> Result<(), PlantError> {
        Plant::step(self, u_n)
    }
}

/// The plant, its sensors and actuator, and the board behind a link.
pub struct ClosedLoop<P: LoopPlant = Plant> {
    plant: P,
    sensors: SensorChain,
    amplifier: Amplifier,
    link: Box<dyn Link>,
    design: Design,
    /// The force applied over the last period (the accelerometer sees it).
    applied_n: f64,
    board: BoardCounts,
    /// The next tick's sample, made by the look-ahead while the board computes.
    ahead: Option<Result<Sample, PlantError>>,
    /// Ticks of the run: nothing is sampled ahead for a tick past them.
    horizon: u64,
    /// The retunes still to come, in tick order.
    schedule: std::collections::VecDeque<ScheduledRetune>,
    /// The CRC of the configuration the board last acknowledged.
    law_crc: u32,
    /// The law the board runs (what a gain retune changes).
    running: LawParams,
    /// Where retunes from outside come from (`controller.retune = on`,
    /// `--live`).
    outside: Vec<Box<dyn RetuneSource>>,
    /// Those taken and refused.
    retunes: RetuneCounts,
}

impl ClosedLoop {
    /// Builds the loop of a scenario around `link`.
    pub fn new(sc: &Scenario, model: &Model, design: Design, link: Box<dyn Link>) -> Result<Self, InputError> {
        let plant = Plant::from_model(model, &sc.plant).map_err(setup_error)?;
        Self::around(sc, plant, design, link)
    }
}

impl<P: LoopPlant> ClosedLoop<P> {
    /// The loop of a scenario's sensors, actuator and board around `plant`
    /// and `link`.
    pub fn around(sc: &Scenario, plant: P, design: Design, link: Box<dyn Link>) -> Result<Self, InputError> {
        let amplifier = Amplifier::new(sc, &design, plant.period_s())?;
        let schedule = crate::design::schedule(sc, &design)?.into();
        let law_crc = firmware::stream::config_crc(&design.board);
        Ok(Self {
            plant,
            sensors: SensorChain::new(sc),
            amplifier,
            link,
            design,
            applied_n: 0.0,
            board: BoardCounts::default(),
            ahead: None,
            horizon: sc.periods(sc.duration_s),
            schedule,
            law_crc,
            running: design.board.law.law,
            outside: Vec::new(),
            retunes: RetuneCounts::default(),
        })
    }

    /// The loop polling `service` for retunes from outside at each tick
    /// boundary (none: it takes none).
    pub fn with_outside_retunes(mut self, service: Option<RetuneService>) -> Self {
        if let Some(service) = service {
            self.outside.push(Box::new(service));
        }
        self
    }

    /// The loop polling `source` too (the live view's parameters).
    pub fn with_retune_source(mut self, source: Box<dyn RetuneSource>) -> Self {
        self.outside.push(source);
        self
    }

    /// The retunes from outside so far.
    pub fn retunes(&self) -> RetuneCounts {
        self.retunes
    }

    /// A retune from outside that arrived by the boundary before frame
    /// `tick` (one a boundary from all the sources, so that a flood of
    /// requests cannot stall the loop; the next waits for the next
    /// boundary): checked as a law file's law (`host::lti::outside_law`),
    /// sent to the board, and answered; a refused one leaves the running
    /// law and is counted. Never waits for a request.
    fn outside_retunes(&mut self, tick: u64) -> Result<(), RunError> {
        let Some((source, request)) = self.outside.iter().enumerate().find_map(|(i, s)| s.poll().map(|r| (i, r)))
        else {
            return Ok(());
        };
        let verdict = match crate::lti::outside_law(&request, &self.running, self.plant.period_s()) {
            Err(e) => Err(e.0),
            Ok(law) => match self.link.retune(&law)? {
                RetuneAck::Retuned { crc } => {
                    self.law_crc = crc;
                    self.running = law;
                    Ok(crc)
                }
                RetuneAck::Refused { field } => Err(format!("the board refused it: {}", crate::design::key(field))),
            },
        };
        let mut ack = outside::RetuneAck::new(request.seq, tick, self.law_crc);
        match verdict {
            Ok(_) => {
                self.retunes.accepted += 1;
                ack.accepted = 1;
            }
            Err(why) => {
                self.retunes.refused += 1;
                ack.reason = outside::reason(&why);
            }
        }
        ack.refused = self.retunes.refused as u32;
        self.outside[source].answer(&ack);
        Ok(())
    }

    /// Sends frame `sample.tick`, the retunes due at or before its tick
    /// first: a tick boundary is between answer k − 1 and frame k, on every
    /// rung (the link waits for each acknowledgement).
    fn send(&mut self, sample: &mut Sample) -> Result<(), RunError> {
        let k = sample.frame.tick;
        while self.schedule.front().is_some_and(|r| r.tick <= k) {
            let Some(r) = self.schedule.pop_front() else { break };
            match self.link.retune(&r.law)? {
                RetuneAck::Retuned { crc } => {
                    self.law_crc = crc;
                    self.running = r.law;
                }
                // Checked before the run (`design::schedule`): a board that
                // refuses it disagrees with the host's checks.
                RetuneAck::Refused { field } => {
                    return Err(RunError::Peer {
                        message: format!(
                            "the board refused the retune scheduled at tick {}: {} (the host's checks passed it)",
                            r.tick,
                            crate::design::key(field)
                        ),
                        partial: None,
                    })
                }
            }
        }
        self.outside_retunes(k)?;
        sample.law_crc = self.law_crc;
        self.link.send(&sample.frame)?;
        sample.sent = true;
        Ok(())
    }

    /// One control tick, its stages in the one order they run:
    ///
    /// 1. **sense**: tick k's sample (made by tick k − 1's look-ahead, or now);
    /// 2. **send**: frame k to the board, unless the look-ahead sent it;
    /// 3. **look-ahead** (an actuator delay of a sample or more): period k
    ///    does not depend on command k, so it is integrated while the board
    ///    computes, and tick k + 1 is sensed and its frame made ready;
    /// 4. **receive**: answer k; frame k + 1, if sensed ahead, leaves the
    ///    moment answer k is in, before answer k is checked;
    /// 5. **actuate**: the answer's command through the amplifier;
    /// 6. **integrate** (no delay): period k with command k.
    ///
    /// With or without the look-ahead the same operations meet the same
    /// data in the same order: the trace is the same bit for bit.
    pub fn step(&mut self) -> Result<TraceRow, RunError> {
        let plant_error = |error| RunError::Plant { error, partial: None };
        // 1. Sense.
        let mut now = match self.ahead.take() {
            Some(sample) => sample,
            None => self.sense(),
        }
        .map_err(plant_error)?;
        let k = now.frame.tick;
        // 2. Send.
        if !now.sent {
            self.send(&mut now)?;
        }
        // 3. Look-ahead.
        let ahead = self.design.actuator.delay_samples > 0;
        let applied_ahead = if ahead { Some(self.look_ahead(now.failed).map_err(plant_error)?) } else { None };
        // 4. Receive.
        self.link.receive(k)?;
        if let Some(Ok(mut next)) = self.ahead.take_if(|a| a.is_ok()) {
            self.send(&mut next)?;
            self.ahead = Some(Ok(next));
        }
        let answer = self.link.answer(k);
        if let Some(f) = &answer {
            self.count_board(f);
        }
        // 5. Actuate.
        let (command, board, host) = self.amplifier.command(answer.as_ref(), now.failed);
        // 6. Integrate.
        let applied = match applied_ahead {
            Some(applied) => applied,
            None => self.integrate(now.failed).map_err(plant_error)?,
        };
        let (s, fs) = (now.state, self.sensors.full_scale());
        Ok(TraceRow {
            t_s: now.t_s,
            x_m: s.x_m,
            y_m: s.y_m,
            z_m: s.film_m,
            xdot_m_s: s.xdot_m_s,
            ydot_m_s: s.ydot_m_s,
            u_y_n: applied,
            u_cmd_n: command,
            y_meas_m: f64::from(code_to_si(now.adc.codes[CH_PROBE_Y], fs[CH_PROBE_Y] as f32)),
            ydd_meas_m_s2: f64::from(code_to_si(now.adc.codes[CH_ACCEL_Y], fs[CH_ACCEL_Y] as f32)),
            board,
            host,
            law_crc: now.law_crc,
        })
    }

    /// Stage 1, sense: the sensor chain samples the plant at its current tick.
    fn sense(&mut self) -> Result<Sample, PlantError> {
        let k = self.plant.tick();
        let state = self.plant.state();
        // The chock accelerometer sees the acceleration just before the
        // command of this tick takes over (the force of the last period).
        let accel = self.plant.acceleration([0.0, self.applied_n])?;
        let t_s = self.plant.time_s();
        let failed = self.amplifier.failed(k);
        let (adc, frame) = self.sensors.sample(k, t_s, &state, accel, failed);
        Ok(Sample { t_s, state, adc, failed, frame, sent: false, law_crc: self.law_crc })
    }

    /// Stage 3, look-ahead: period k integrated with the force already in
    /// the actuator's delay line, then (within the run) tick k + 1 sensed
    /// and its frame made ready to go (`Link::prepare`: codec and fault
    /// channel) while the board computes tick k. Its contract: nothing it
    /// touches depends on answer k. A failed sample stays the next tick's
    /// to report.
    fn look_ahead(&mut self, failed: bool) -> Result<f64, PlantError> {
        let applied = self.integrate(failed)?;
        if self.plant.tick() < self.horizon {
            let next = self.sense();
            if let Ok(sample) = &next {
                self.link.prepare(&sample.frame);
            }
            self.ahead = Some(next);
        }
        Ok(applied)
    }

    /// Stages 3 and 6: one control period with the actuator's force.
    fn integrate(&mut self, failed: bool) -> Result<f64, PlantError> {
        let applied = self.amplifier.force(failed);
        self.plant.step([0.0, applied])?;
        self.applied_n = applied;
        Ok(applied)
    }

    fn count_board(&mut self, f: &ActuatorFrame) {
        self.board.rx = f.rx;
        self.board.reported = true;
        let b = &mut self.board.bad_samples;
        b.stale += u64::from(f.status.intersects(BoardStatus::ADC_STALE));
        b.out_of_range += u64::from(f.status.intersects(BoardStatus::ADC_RANGE));
        b.stuck += u64::from(f.status.intersects(BoardStatus::ADC_STUCK));
        b.crc += u64::from(f.status.intersects(BoardStatus::ADC_CRC));
    }

    /// Injected faults and what each side counted, so far.
    pub fn fault_stats(&self) -> FaultStats {
        let link = self.link.faults();
        let amp = self.amplifier.ticks();
        let sensors = self.sensors.fault_ticks();
        FaultStats {
            sensor_injected: link.sensor_injected,
            actuator_injected: link.actuator_injected,
            board_rx: self.board.rx,
            board_reported: self.board.reported,
            host_rx: link.host_rx,
            held_ticks: amp.held,
            zeroed_ticks: amp.zeroed,
            saturated_ticks: amp.saturated,
            failed_ticks: amp.failed,
            dropout_ticks: sensors.dropout,
            stuck_ticks: sensors.stuck,
            bad_samples: self.board.bad_samples,
        }
    }

    /// The plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// The plant, to change its drive (sweeps). The loop then samples each
    /// tick at its start, never ahead: a sample made ahead would have seen
    /// the plant before the change.
    pub fn plant_mut(&mut self) -> &mut P {
        self.horizon = 0;
        debug_assert!(self.ahead.is_none(), "plant changed after a sample was made ahead");
        &mut self.plant
    }

    /// The design in use.
    pub fn design(&self) -> &Design {
        &self.design
    }

    /// Ends the link ([`Link::close`]): the peer stopped and reaped, what
    /// the link measured.
    pub fn close_link(&mut self) -> Result<Option<crate::link::LinkStats>, RunError> {
        Ok(self.link.close()?)
    }

    /// The link's name for summaries.
    pub fn link_name(&self) -> &'static str {
        self.link.name()
    }
}
