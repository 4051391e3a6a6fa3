//! The virtual board: the controller's SPI devices and input pins backed by
//! the frames of the link, so that the same controller code runs in-process,
//! across processes, and (with real drivers' devices) on the board.

use core::convert::Infallible;

use embedded_hal::digital::{ErrorType as PinErrorType, InputPin};
use embedded_hal::spi::{ErrorType, Operation, SpiDevice};

use shared::channel::{Frame, Receiver};
use shared::control::{ConfigError, LawParams};
use shared::devices::{AdcFrame, ADC_FRAME_LEN, DAC_FRAME_LEN, STATUS_DRDY};
use shared::wire::{self, ActuatorFrame, SensorFrame, SensorStatus, WireError, WIRE_MAX};

use crate::controller::{BoardConfig, Controller, TickReport};

/// An ADC whose conversions arrive in sensor frames. Read twice without a new
/// frame, it answers like the real device: the same data with DRDY clear.
#[derive(Default)]
pub struct FrameAdc {
    bytes: [u8; ADC_FRAME_LEN],
    reads: Reads,
}

/// Reads of the conversion in [`FrameAdc`] so far.
#[derive(Clone, Copy, Default, PartialEq, Eq)]
enum Reads {
    /// None: the next read shifts it out as it came, DRDY set.
    #[default]
    None,
    /// One: later reads need the DRDY-clear bytes, made on the first of them.
    Once,
    /// The bytes are the DRDY-clear repeat.
    Repeated,
}

impl FrameAdc {
    /// A new conversion has arrived.
    pub fn load(&mut self, bytes: &[u8; ADC_FRAME_LEN]) {
        self.bytes = *bytes;
        self.reads = Reads::None;
    }

    fn shift_out(&mut self) -> [u8; ADC_FRAME_LEN] {
        match self.reads {
            Reads::None => self.reads = Reads::Once,
            Reads::Once => {
                self.reads = Reads::Repeated;
                // DRDY clear, CRC recomputed as the device does; only when
                // read again, since every healthy tick brings a new frame. A
                // frame that failed its CRC stays as it is.
                if let Ok(mut f) = AdcFrame::decode(&self.bytes) {
                    f.status &= !STATUS_DRDY;
                    self.bytes = f.encode();
                }
            }
            Reads::Repeated => {}
        }
        self.bytes
    }
}

impl ErrorType for FrameAdc {
    type Error = Infallible;
}

impl SpiDevice for FrameAdc {
    fn transaction(&mut self, operations: &mut [Operation<'_, u8>]) -> Result<(), Infallible> {
        let out = self.shift_out();
        for op in operations {
            match op {
                Operation::Read(buf) | Operation::Transfer(buf, _) | Operation::TransferInPlace(buf) => {
                    let n = buf.len().min(ADC_FRAME_LEN);
                    buf[..n].copy_from_slice(&out[..n]);
                }
                Operation::Write(_) | Operation::DelayNs(_) => {}
            }
        }
        Ok(())
    }
}

/// A DAC whose last write goes into the actuator frame.
#[derive(Default)]
pub struct FrameDac {
    last: [u8; DAC_FRAME_LEN],
}

impl FrameDac {
    /// The last write.
    pub fn last(&self) -> [u8; DAC_FRAME_LEN] {
        self.last
    }
}

impl ErrorType for FrameDac {
    type Error = Infallible;
}

impl SpiDevice for FrameDac {
    fn transaction(&mut self, operations: &mut [Operation<'_, u8>]) -> Result<(), Infallible> {
        for op in operations {
            if let Operation::Write(buf) = op {
                let n = buf.len().min(DAC_FRAME_LEN);
                self.last[..n].copy_from_slice(&buf[..n]);
            }
        }
        Ok(())
    }
}

/// A digital input set from a status bit of the sensor frame.
#[derive(Default)]
pub struct FlagPin(pub bool);

impl PinErrorType for FlagPin {
    type Error = Infallible;
}

impl InputPin for FlagPin {
    fn is_high(&mut self) -> Result<bool, Infallible> {
        Ok(self.0)
    }
    fn is_low(&mut self) -> Result<bool, Infallible> {
        Ok(!self.0)
    }
}

/// The controller on its virtual board, with the receiver of its sensor link.
///
/// Each tick the board's clock (the link's tick line) says which tick it is,
/// and the link hands over what arrived. The receiver keeps that tick's
/// frame ([`Receiver::accept`]); without one, the ADC has no new conversion
/// and the controller reads a stale sample (DRDY clear), which it treats as
/// any bad sample: hold, then the safe state after `bad_sample_tolerance`.
/// The pins keep their last level.
pub struct VirtualBoard {
    controller: Controller<FrameAdc, FrameDac, FlagPin, FlagPin>,
    rx: Receiver,
    seq: u32,
    refused_retunes: u32,
}

impl VirtualBoard {
    /// Builds the board around a controller.
    pub fn new(config: BoardConfig) -> Result<Self, ConfigError> {
        // The devices live inside the controller; the board reaches them
        // through `with_devices`, as an interrupt handler would own them.
        let controller =
            Controller::new(FrameAdc::default(), FrameDac::default(), FlagPin(false), FlagPin(false), config)?;
        Ok(Self { controller, rx: Receiver::default(), seq: 0, refused_retunes: 0 })
    }

    /// A retune between two ticks ([`Controller::retune`]): the law the
    /// next tick runs. Accepted, the CRC of the configuration now running
    /// ([`config_crc`](crate::stream::config_crc)), which the board
    /// acknowledges; refused, counted, and the running law goes on.
    pub fn retune(&mut self, law: LawParams) -> Result<u32, ConfigError> {
        match self.controller.retune(law) {
            Ok(()) => Ok(crate::stream::config_crc(self.controller.config())),
            Err(e) => {
                self.refused_retunes = self.refused_retunes.saturating_add(1);
                Err(e)
            }
        }
    }

    /// Retunes refused so far.
    pub fn refused_retunes(&self) -> u32 {
        self.refused_retunes
    }

    /// The configuration the board runs (its law as last retuned).
    pub fn config(&self) -> &BoardConfig {
        self.controller.config()
    }

    /// Tick `tick`: what the sensor link delivered in (each frame decoded
    /// or refused by the codec: `shared::channel::decode_all` of the bytes a
    /// transport carried, or the value a link in one process hands over),
    /// the actuator frame out, and what the controller did.
    pub fn tick(
        &mut self,
        tick: u64,
        arrived: impl IntoIterator<Item = Result<SensorFrame, WireError>>,
    ) -> (ActuatorFrame, TickReport) {
        let kept = self.rx.accept(tick, arrived);
        if let Some(frame) = kept {
            self.controller.devices_mut(|adc, _, en, il| {
                adc.load(&frame.adc);
                en.0 = frame.status.intersects(SensorStatus::ENABLE);
                // The amplifier's fault contact is in the interlock chain.
                il.0 = frame.status.intersects(SensorStatus::EXT_FAULT | SensorStatus::ACT_FAULT);
            });
        }
        let report = self.controller.step();
        let mut dac = [0u8; DAC_FRAME_LEN];
        self.controller.devices_mut(|_, d, _, _| dac = d.last());
        let out = ActuatorFrame { seq: self.seq, tick, status: report.status, dac, exec_ns: 0, rx: self.rx.counters() };
        self.seq = self.seq.wrapping_add(1);
        (out, report)
    }

    /// Serves tick `tick` as every host of the board does (the image's
    /// [`Session`](crate::stream::Session), `mill-firmware`, the host's
    /// in-process link), so that they cannot drift apart: [`Self::tick`] on
    /// what arrived, then `exec_ns` is read once the controller has run and
    /// stamped into the answer (the board's execution time; 0 where the
    /// time travels beside the frame, as the image's instruction counts do).
    pub fn serve(
        &mut self,
        tick: u64,
        arrived: impl IntoIterator<Item = Result<SensorFrame, WireError>>,
        exec_ns: impl FnOnce() -> u32,
    ) -> Served {
        let (mut frame, report) = self.tick(tick, arrived);
        frame.exec_ns = exec_ns();
        Served { frame, report }
    }
}

/// One served tick: the answer and what the controller did.
#[derive(Clone, Copy, Debug)]
pub struct Served {
    /// The actuator frame, its execution time stamped.
    pub frame: ActuatorFrame,
    /// What the controller did.
    pub report: TickReport,
}

impl Served {
    /// The answer's bytes on a link (postcard + CRC).
    pub fn encode(&self) -> Frame {
        let mut buf = [0u8; WIRE_MAX];
        // An actuator frame fits WIRE_MAX: a compile-time check in
        // `encode_frame`, never an empty frame at run time.
        let n = wire::encode_frame(&self.frame, &mut buf);
        Frame::new(&buf[..n])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::devices::STATUS_WLENGTH_24;

    fn read(adc: &mut FrameAdc) -> [u8; ADC_FRAME_LEN] {
        let mut buf = [0u8; ADC_FRAME_LEN];
        adc.transaction(&mut [Operation::Read(&mut buf)]).unwrap();
        buf
    }

    #[test]
    fn a_conversion_read_again_has_drdy_clear_and_a_valid_crc() {
        let conversion = AdcFrame { status: STATUS_WLENGTH_24 | STATUS_DRDY, codes: [1, -2, 3, -4] };
        let mut adc = FrameAdc::default();
        adc.load(&conversion.encode());
        assert_eq!(read(&mut adc), conversion.encode());
        let again = AdcFrame { status: STATUS_WLENGTH_24, ..conversion }.encode();
        assert_eq!(read(&mut adc), again);
        assert_eq!(read(&mut adc), again);
        adc.load(&conversion.encode());
        assert_eq!(read(&mut adc), conversion.encode());
    }

    #[test]
    fn a_corrupt_conversion_reads_the_same_every_time() {
        let mut bytes = AdcFrame { status: STATUS_WLENGTH_24 | STATUS_DRDY, codes: [5; 4] }.encode();
        bytes[4] ^= 1;
        let mut adc = FrameAdc::default();
        adc.load(&bytes);
        for _ in 0..3 {
            assert_eq!(read(&mut adc), bytes);
        }
    }
}
