//! The two traits of the link layer and its error: [`Link`] (frames as
//! values, what the closed loop talks to) and [`Transport`] (frames as
//! bytes, what carries them to a board elsewhere).

use shared::channel::{Frame, Injected, RxCounters};
use shared::control::{Field, LawParams};
use shared::wire::{ActuatorFrame, SensorFrame};

use super::LinkStats;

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

/// What the board answered to a retune.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RetuneAck {
    /// Accepted: the next tick runs the new law; the CRC of the
    /// configuration the board now runs (`firmware::stream::config_crc`).
    Retuned {
        /// The CRC.
        crc: u32,
    },
    /// Refused (counted by the board): the running law goes on.
    Refused {
        /// The field the board refused.
        field: Field,
    },
}

/// The error of a link that cannot retune its board.
pub fn cannot_retune(name: &str) -> LinkError {
    LinkError::input(format!(
        "controller.schedule: the {name} link cannot retune its board yet (allowed: --link inproc, ipc, uds, qemu or serial)"
    ))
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

    /// Replaces the board's law at the next tick boundary: called between
    /// answer k − 1 and the send of frame k, it waits for the board's
    /// acknowledgement, so tick k runs the new law on every rung.
    fn retune(&mut self, _law: &LawParams) -> Result<RetuneAck, LinkError> {
        Err(cannot_retune(self.name()))
    }

    /// Injected faults and the plant's receiver's counts so far.
    fn faults(&self) -> LinkFaults {
        LinkFaults::default()
    }

    /// Ends the link: the peer is told to stop and is reaped. Returns what
    /// only the link measured (the round trips and the board's counts of a
    /// link to a board elsewhere). The run's own observers (trace,
    /// statistics, telemetry) are not the link's: `sim::run` owns them.
    fn close(&mut self) -> Result<Option<LinkStats>, LinkError> {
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

    /// [`Link::retune`] over this transport.
    fn retune(&mut self, _law: &LawParams) -> Result<RetuneAck, LinkError> {
        Err(cannot_retune(self.name()))
    }

    /// The answer the plant's receiver accepted, for the transport's
    /// statistics (the board's execution time).
    fn answered(&mut self, _frame: &ActuatorFrame) {}

    /// Ends the transport: the peer told to stop and reaped ([`Link::close`]).
    fn close(&mut self) -> Result<Option<LinkStats>, LinkError> {
        Ok(None)
    }

    /// Name for summaries.
    fn name(&self) -> &'static str;
}
