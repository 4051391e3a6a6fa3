//! The board in this process: the same `VirtualBoard` that `mill-firmware`
//! runs, called directly. [`Direct`] hands it values (a link without
//! faults); [`Loopback`] is a byte [`Transport`] for [`super::Framed`] when
//! the scenario injects frame faults.

use firmware::board::VirtualBoard;
use shared::channel::{decode_all, Bundle, Frame};
use shared::wire::{ActuatorFrame, SensorFrame};

use super::{Framed, Link, LinkError, RetuneAck, Transport};
use crate::design::Design;
use crate::scenario::FaultSpec;

/// A retune of the board in this process, as the board protocol's session does it.
fn retune(board: &mut VirtualBoard, law: &shared::control::LawParams) -> RetuneAck {
    match board.retune(*law) {
        Ok(crc) => RetuneAck::Retuned { crc },
        Err(e) => RetuneAck::Refused { field: e.field },
    }
}

fn board(design: &Design) -> Result<VirtualBoard, LinkError> {
    VirtualBoard::new(design.board)
        .map_err(|e| LinkError::input(format!("{}: {}", crate::design::key(e.field), e.allowed)))
}

/// The in-process link of a scenario: values when its frame faults are
/// off, bytes through the fault channels when they are on.
pub fn link(design: &Design, faults: &FaultSpec) -> Result<Box<dyn Link>, LinkError> {
    let board = board(design)?;
    Ok(if faults.sensor.any() || faults.actuator.any() {
        Box::new(Framed::new(Loopback { board, arrived: Bundle::new(), answer: None }, faults.sensor, faults.actuator))
    } else {
        Box::new(Direct { board, sent: None, answer: None })
    })
}

/// The board called with the frames as values. It computes tick k in
/// [`Link::receive`], as a board elsewhere computes between the send and the
/// answer: the next tick's frame may be sent before answer k is taken.
pub struct Direct {
    board: VirtualBoard,
    sent: Option<SensorFrame>,
    answer: Option<ActuatorFrame>,
}

impl Link for Direct {
    fn send(&mut self, frame: &SensorFrame) -> Result<(), LinkError> {
        self.sent = Some(*frame);
        Ok(())
    }

    fn receive(&mut self, tick: u64) -> Result<(), LinkError> {
        let frame = self.sent.take().filter(|f| f.tick == tick);
        self.answer = Some(self.board.serve(tick, frame.map(Ok), || 0).frame);
        Ok(())
    }

    fn answer(&mut self, tick: u64) -> Option<ActuatorFrame> {
        self.answer.take().filter(|a| a.tick == tick)
    }

    fn retune(&mut self, law: &shared::control::LawParams) -> Result<RetuneAck, LinkError> {
        Ok(retune(&mut self.board, law))
    }

    fn name(&self) -> &'static str {
        "inproc"
    }
}

/// The board behind bytes: it takes what the sensor channel let through and
/// answers with its encoded actuator frame.
pub struct Loopback {
    board: VirtualBoard,
    arrived: Bundle,
    answer: Option<(u64, Frame)>,
}

impl Transport for Loopback {
    fn send(&mut self, tick: u64, frames: &[Frame]) -> Result<(), LinkError> {
        self.arrived = frames.iter().copied().collect();
        self.answer = Some((tick, self.board.serve(tick, decode_all(&self.arrived), || 0).encode()));
        Ok(())
    }

    fn receive(&mut self, tick: u64) -> Result<Option<Frame>, LinkError> {
        Ok(self.answer.take().filter(|(t, _)| *t == tick).map(|(_, f)| f))
    }

    fn retune(&mut self, law: &shared::control::LawParams) -> Result<RetuneAck, LinkError> {
        Ok(retune(&mut self.board, law))
    }

    fn name(&self) -> &'static str {
        "inproc"
    }
}
