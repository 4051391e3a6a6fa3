//! [`Framed`]: a [`Transport`] as a [`Link`]. The one place where frames
//! are encoded, pass the seeded fault channels of `shared::channel` (so that
//! faults act on bytes wherever bytes exist) and are checked and decoded,
//! once, by the plant's receiver.

use shared::channel::{decode_all, Bundle, ChannelFaults, FaultChannel, Frame, Receiver};
use shared::wire::{self, ActuatorFrame, SensorFrame, WIRE_MAX};

use super::{Link, LinkError, LinkFaults, LinkStats, Transport};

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
        let accepted = self.rx.accept::<ActuatorFrame>(tick, decode_all(&back));
        if let Some(f) = &accepted {
            self.transport.answered(f);
        }
        accepted
    }

    fn retune(&mut self, law: &shared::control::LawParams) -> Result<super::RetuneAck, LinkError> {
        self.transport.retune(law)
    }

    fn faults(&self) -> LinkFaults {
        LinkFaults {
            sensor_injected: self.sensor.injected(),
            actuator_injected: self.actuator.injected(),
            host_rx: self.rx.counters(),
        }
    }

    fn close(&mut self) -> Result<Option<LinkStats>, LinkError> {
        self.transport.close()
    }

    fn name(&self) -> &'static str {
        self.transport.name()
    }
}
