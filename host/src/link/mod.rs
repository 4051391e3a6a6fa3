//! The link between the plant and the board, in two layers:
//!
//! - [`Link`]: what the closed loop talks to, in values. Send tick k's
//!   [`SensorFrame`], wait for the answer, take tick k's [`ActuatorFrame`] as
//!   the plant's receiver kept it (or none this tick). One trait for every
//!   place the board runs.
//! - [`Transport`]: what carries bytes to a board elsewhere (its own process
//!   over iceoryx2 or a Unix socket: [`process`]; the board image under
//!   QEMU: [`qemu`]; a board on a serial line: [`serial`]; the last two
//!   speak `firmware::stream` through [`board`]). One type per transport.
//!
//! [`Framed`] joins the two: it is the one place where frames are encoded,
//! pass the seeded fault channels of `shared::channel` (so that faults act
//! on bytes wherever bytes exist) and are checked and decoded, once, by the
//! plant's receiver. A board in this process without faults needs no bytes:
//! [`inproc::Direct`] hands it the values (the codec is the identity on a
//! valid frame; `wire`'s round-trip tests and the fuzzers check it). With
//! faults it is [`Framed`] over [`inproc::Loopback`], like any transport.
//!
//! Adding a transport is one type implementing [`Transport`]; the steps and
//! the test it must pass are in `docs/link.md`.

pub mod board;
pub mod inproc;
pub mod process;
pub mod qemu;
pub mod samples;
pub mod serial;

use std::time::Duration;

use ipc::telemetry::Telemetry;
use shared::channel::{decode_all, Bundle, ChannelFaults, FaultChannel, Frame, Injected, Receiver, RxCounters};
use shared::wire::{self, ActuatorFrame, SensorFrame, WIRE_MAX};

pub use process::{EndpointKind, FirmwareProcess, LinkOptions, Pacing};
pub use samples::Samples;

/// A link failure: one line naming what failed, and whose failure it is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LinkError {
    /// One line naming what failed.
    pub message: String,
    /// Whose failure.
    pub cause: Cause,
}

/// Whose failure a [`LinkError`] is (it decides the exit code).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    /// This process (exit 1).
    Local,
    /// The peer, the firmware: died, hung, fell silent (exit 3).
    Peer,
    /// What the user asked for cannot be had: a name in use or not allowed
    /// (exit 2, before any resource is made).
    Input,
}

impl LinkError {
    /// A failure on this side.
    pub fn local(message: String) -> Self {
        Self { message, cause: Cause::Local }
    }

    /// A failure of the peer.
    pub fn peer(message: String) -> Self {
        Self { message, cause: Cause::Peer }
    }

    /// A request that cannot be had.
    pub fn input(message: String) -> Self {
        Self { message, cause: Cause::Input }
    }
}

/// What a link's fault channels injected and the plant's receiver found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkFaults {
    /// What the sensor channel did to the frames.
    pub sensor_injected: Injected,
    /// What the actuator channel did to the frames.
    pub actuator_injected: Injected,
    /// What the plant's receiver counted of the actuator frames.
    pub host_rx: RxCounters,
}

/// The closed loop's view of the board: frames as values, one tick at a time.
///
/// Per tick k, in this order: [`Link::send`] frame k (possibly made ready
/// earlier with [`Link::prepare`]), [`Link::receive`] (wait for the answer),
/// then [`Link::answer`] (the answer as the plant's receiver kept it). The
/// loop may send frame k + 1 between `receive` and `answer`: the check of
/// answer k is then off the round trip's critical path.
pub trait Link {
    /// Makes tick `frame.tick`'s sensor frame ready to go (codec, faults)
    /// ahead of its send, while the board computes; optional.
    fn prepare(&mut self, _frame: &SensorFrame) {}

    /// Hands the sensor frame of tick `frame.tick` to the board; in real
    /// time, at the tick's start.
    fn send(&mut self, frame: &SensorFrame) -> Result<(), LinkError>;

    /// Waits for the board's answer to `tick`: until it arrives (lockstep)
    /// or its deadline passes (realtime). Between `send` and `receive` the
    /// host may work while the board computes.
    fn receive(&mut self, tick: u64) -> Result<(), LinkError>;

    /// Tick `tick`'s actuator frame as the plant's receiver kept it, after
    /// [`Link::receive`]; `None` when nothing usable arrived.
    fn answer(&mut self, tick: u64) -> Option<ActuatorFrame>;

    /// Injected faults and the plant's receiver's counts so far.
    fn faults(&self) -> LinkFaults {
        LinkFaults::default()
    }

    /// Publishes one telemetry sample for outside taps (if the link has them).
    fn telemetry(&mut self, _sample: &Telemetry) {}

    /// Ends the run: the peer is told to stop and is reaped; the timing of a
    /// paced run.
    fn finish(&mut self) -> Result<Option<LinkStats>, LinkError> {
        Ok(None)
    }

    /// Name for summaries (`inproc`, `ipc`, `uds`).
    fn name(&self) -> &'static str;
}

/// What carries encoded frames to a board and back.
pub trait Transport {
    /// Delivers what the sensor channel let through in tick `tick` (none to
    /// `BUNDLE_MAX` frames).
    fn send(&mut self, tick: u64, frames: &[Frame]) -> Result<(), LinkError>;

    /// The board's answer to `tick`, sent before; `None` when none came in
    /// time (realtime).
    fn receive(&mut self, tick: u64) -> Result<Option<Frame>, LinkError>;

    /// The answer the plant's receiver kept, for the transport's statistics
    /// (the board's execution time).
    fn kept(&mut self, _frame: &ActuatorFrame) {}

    /// Publishes one telemetry sample (if the transport has taps).
    fn telemetry(&mut self, _sample: &Telemetry) {}

    /// Ends the run.
    fn finish(&mut self) -> Result<Option<LinkStats>, LinkError> {
        Ok(None)
    }

    /// Name for summaries.
    fn name(&self) -> &'static str;
}

/// A [`Transport`] as a [`Link`]: the codec, the two fault channels and
/// the plant's receiver.
pub struct Framed<T> {
    transport: T,
    sensor: FaultChannel,
    actuator: FaultChannel,
    rx: Receiver,
    /// A sensor frame made ready ahead: its tick, what the channel let through.
    ready: Option<(u64, Bundle)>,
    /// The answer received for a tick, not yet checked.
    received: Option<(u64, Option<Frame>)>,
}

impl<T: Transport> Framed<T> {
    /// The transport behind these fault channels.
    pub fn new(transport: T, sensor: ChannelFaults, actuator: ChannelFaults) -> Self {
        Self {
            transport,
            sensor: FaultChannel::new(sensor),
            actuator: FaultChannel::new(actuator),
            rx: Receiver::default(),
            ready: None,
            received: None,
        }
    }

    /// The transport.
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }
}

impl<T: Transport> Link for Framed<T> {
    fn prepare(&mut self, frame: &SensorFrame) {
        let mut buf = [0u8; WIRE_MAX];
        let n = wire::encode_frame(frame, &mut buf);
        self.ready = Some((frame.tick, self.sensor.pass(frame.tick, Some(&buf[..n]))));
    }

    fn send(&mut self, frame: &SensorFrame) -> Result<(), LinkError> {
        if self.ready.as_ref().is_none_or(|(tick, _)| *tick != frame.tick) {
            self.prepare(frame);
        }
        let (tick, arrived) = self.ready.take().unwrap_or_default();
        self.transport.send(tick, &arrived)
    }

    fn receive(&mut self, tick: u64) -> Result<(), LinkError> {
        self.received = Some((tick, self.transport.receive(tick)?));
        Ok(())
    }

    fn answer(&mut self, tick: u64) -> Option<ActuatorFrame> {
        let got = self.received.take().filter(|(t, _)| *t == tick).and_then(|(_, f)| f);
        let back = self.actuator.pass(tick, got.as_ref().map(Frame::bytes));
        let kept = self.rx.accept::<ActuatorFrame>(tick, decode_all(&back));
        if let Some(f) = &kept {
            self.transport.kept(f);
        }
        kept
    }

    fn faults(&self) -> LinkFaults {
        LinkFaults {
            sensor_injected: self.sensor.injected(),
            actuator_injected: self.actuator.injected(),
            host_rx: self.rx.counters(),
        }
    }

    fn telemetry(&mut self, sample: &Telemetry) {
        self.transport.telemetry(sample);
    }

    fn finish(&mut self) -> Result<Option<LinkStats>, LinkError> {
        self.transport.finish()
    }

    fn name(&self) -> &'static str {
        self.transport.name()
    }
}

/// Measurements of a paced run.
#[derive(Clone, Debug, Default)]
pub struct LinkStats {
    /// Send → answer, per answered tick, in time or late (a late answer is
    /// measured when it arrives and is discarded), ns.
    pub latency_ns: Samples,
    /// Answers that came after their deadline (realtime).
    pub late_answers: u64,
    /// Host work between an answer and the next tick's send (plant, sensor
    /// model, codec, trace), ns.
    pub host_exec_ns: Samples,
    /// Realtime: how late the host sent each tick after its scheduled start, ns.
    pub start_lag_ns: Samples,
    /// Realtime: ticks after the grace period sent more than one period late.
    pub late_starts: u64,
    /// Firmware tick time as it reports it, ns.
    pub firmware_exec_ns: Samples,
    /// Overruns after the grace period.
    pub overruns: u64,
    /// Overruns during the grace period.
    pub grace_overruns: u64,
    /// Ticks exchanged.
    pub ticks: u64,
    /// Firmware process id (QEMU's over `--link qemu`; 0 for a board on a
    /// serial line).
    pub firmware_pid: u32,
    /// A board image's instructions per controller tick, per answered tick
    /// (`firmware::stream` `Answer.instructions`; empty when the board
    /// does not count them).
    pub board_instructions: Vec<u32>,
    /// A board image's instructions per whole record, per answered tick
    /// (`Answer.handling`: decoding, the tick, encoding the frame).
    pub board_handling: Vec<u32>,
}

impl LinkStats {
    /// Response latency percentile, µs.
    pub fn latency_us(&self, p: f64) -> f64 {
        self.latency_ns.percentile_us(p)
    }
}

/// A duration as a sample, saturating at `u32::MAX` ns (4.3 s).
pub(crate) fn nanos(d: Duration) -> u32 {
    d.as_nanos().min(u128::from(u32::MAX)) as u32
}

/// A copy of a sample, sorted.
pub fn sorted(v: &[u32]) -> Vec<u32> {
    let mut s = v.to_vec();
    s.sort_unstable();
    s
}

/// Percentile (nearest rank) of a sorted sample, in µs.
pub fn percentile_us(sorted: &[u32], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((p / 100.0) * sorted.len() as f64).ceil().max(1.0) as usize;
    f64::from(sorted[rank.min(sorted.len()) - 1]) / 1000.0
}
