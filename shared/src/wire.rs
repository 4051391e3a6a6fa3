//! The wire format between the plant and the board: one sensor frame and one
//! actuator frame per control tick, postcard-encoded into a fixed buffer and
//! followed by a CRC-32 (ISO-HDLC) of the encoded bytes, little-endian. The
//! same bytes would go over a serial or CAN-FD link to a real board.
//!
//! A sensor frame carries the ADC's own SPI bytes (one postcard byte
//! string), so that the board's ADC driver reads on the virtual board exactly
//! what it would read on the real one; an actuator frame carries the DAC
//! write.
//!
//! Speed: the CRC goes through the table sliced by 16 (16 KiB of flash on a
//! board; a byte-wise table is a chain of dependent lookups, about twice as
//! slow for these 20–40 byte frames at the same instruction count), and
//! postcard writes into the frame buffer a byte at a time
//! (`shared/benches/plant.rs` has the baseline beside it).

use crc::{Crc, CRC_32_ISO_HDLC};
use postcard::experimental::max_size::MaxSize;
use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::channel::{RxCounters, Sequenced};
use crate::devices::{ADC_FRAME_LEN, DAC_FRAME_LEN};

/// Capacity of an encoded frame (postcard bytes + 4 CRC bytes).
pub const WIRE_MAX: usize = 64;

const CRC32: Crc<u32, crc::Table<16>> = Crc::<u32, crc::Table<16>>::new(&CRC_32_ISO_HDLC);

/// The frames' CRC-32 (ISO-HDLC) of any bytes: what else travels with a
/// frame's guarantee (the board link's handshake) uses the same one.
pub fn crc32(bytes: &[u8]) -> u32 {
    CRC32.checksum(bytes)
}

bitflags::bitflags! {
    /// The lines the board reads with each sensor frame. On the wire: the
    /// bits as a `u16` (postcard is not human-readable).
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
    pub struct SensorStatus: u16 {
        /// The supervisory enable of the damper (the mill's PLC).
        const ENABLE = 1 << 0;
        /// An external interlock asks for the safe state.
        const EXT_FAULT = 1 << 1;
        /// The actuator's amplifier reports a failure (its fault contact is
        /// in the board's interlock chain).
        const ACT_FAULT = 1 << 2;
    }
}

bitflags::bitflags! {
    /// What the board reports with each actuator frame (bits 0–7; the
    /// host's own trace bits are `host::sim::amplifier::HostStatus`).
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
    pub struct BoardStatus: u16 {
        /// A fault is latched (safe state).
        const FAULT = 1 << 0;
        /// The last ADC frame failed its CRC.
        const ADC_CRC = 1 << 1;
        /// The last ADC frame was stale (DRDY clear).
        const ADC_STALE = 1 << 2;
        /// A channel was at full scale (clipped).
        const ADC_RANGE = 1 << 3;
        /// The command was clipped by a limit.
        const LIMITED = 1 << 4;
        /// The law is ramped in (ramp > 0).
        const ACTIVE = 1 << 5;
        /// The external interlock (or the amplifier's fault contact) was seen.
        const EXT_FAULT = 1 << 6;
        /// The sensor samples have not changed for `stuck_samples` ticks (a
        /// frozen sensor chain).
        const ADC_STUCK = 1 << 7;
        /// The chatter detector is on: the vertical mode's band energy is
        /// above its threshold (or has not yet fallen below the release).
        const CHATTER = 1 << 8;
        /// The law's output or state went non-finite this tick (a law as
        /// data): its state was reset and the fault latched.
        const LAW_DIVERGED = 1 << 9;
    }
}

// Serialised as the bare bits, so that the frames' bytes are those of a u16.
impl Serialize for SensorStatus {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.bits().serialize(s)
    }
}

impl<'de> Deserialize<'de> for SensorStatus {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        u16::deserialize(d).map(Self::from_bits_retain)
    }
}

impl Serialize for BoardStatus {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.bits().serialize(s)
    }
}

impl<'de> Deserialize<'de> for BoardStatus {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        u16::deserialize(d).map(Self::from_bits_retain)
    }
}

/// Plant → board, once per tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SensorFrame {
    /// Sequence number, +1 per frame.
    pub seq: u32,
    /// Plant tick the samples belong to.
    pub tick: u64,
    /// The board's input lines.
    pub status: SensorStatus,
    /// The ADC's SPI bytes for this tick (one byte string on the wire: a
    /// length and the bytes, copied whole rather than element by element).
    #[serde(with = "serde_bytes")]
    pub adc: [u8; ADC_FRAME_LEN],
}

/// Board → plant, once per tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActuatorFrame {
    /// Sequence number, +1 per frame.
    pub seq: u32,
    /// Plant tick of the sensor frame this answers.
    pub tick: u64,
    /// What the board reports.
    pub status: BoardStatus,
    /// The DAC write of this tick.
    pub dac: [u8; DAC_FRAME_LEN],
    /// The board's execution time for this tick, ns (0 when not measured).
    pub exec_ns: u32,
    /// What the board's receiver refused or missed of the sensor frames so
    /// far (cumulative, so that a lost actuator frame loses no count).
    pub rx: RxCounters,
}

impl Sequenced for SensorFrame {
    fn seq(&self) -> u32 {
        self.seq
    }
    fn tick(&self) -> u64 {
        self.tick
    }
}

impl Sequenced for ActuatorFrame {
    fn seq(&self) -> u32 {
        self.seq
    }
    fn tick(&self) -> u64 {
        self.tick
    }
}

/// Why bytes were refused as a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WireError {
    /// Fewer bytes than a CRC.
    TooShort {
        /// Bytes received.
        len: usize,
    },
    /// The CRC does not match.
    Crc {
        /// CRC in the frame.
        received: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// The bytes are not a frame of this type.
    Malformed,
    /// Bytes left over after the frame.
    Trailing {
        /// How many.
        extra: usize,
    },
    /// The frame does not fit [`WIRE_MAX`].
    Overflow,
}

impl core::fmt::Display for WireError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::TooShort { len } => write!(f, "frame of {len} bytes is shorter than its CRC"),
            Self::Crc { received, computed } => {
                write!(f, "frame CRC {received:08x} does not match {computed:08x}")
            }
            Self::Malformed => write!(f, "frame bytes do not decode"),
            Self::Trailing { extra } => write!(f, "{extra} bytes after the frame"),
            Self::Overflow => write!(f, "frame exceeds {WIRE_MAX} bytes"),
        }
    }
}

/// Bytes of the CRC-32 behind every frame.
pub const CRC_LEN: usize = 4;

// The largest encoding of each frame type, field by field as serde lays it
// out (test `the_largest_frames_encode_to_their_max_size` checks it), so
// that "it fits in WIRE_MAX" is a fact the compiler checks.
impl MaxSize for SensorFrame {
    const POSTCARD_MAX_SIZE: usize = u32::POSTCARD_MAX_SIZE
        + u64::POSTCARD_MAX_SIZE
        + u16::POSTCARD_MAX_SIZE
        + 1 // the byte string's length, a one-byte varint below 128
        + ADC_FRAME_LEN;
}

impl MaxSize for ActuatorFrame {
    const POSTCARD_MAX_SIZE: usize = u32::POSTCARD_MAX_SIZE
        + u64::POSTCARD_MAX_SIZE
        + u16::POSTCARD_MAX_SIZE
        + DAC_FRAME_LEN
        + u32::POSTCARD_MAX_SIZE
        + 4 * u32::POSTCARD_MAX_SIZE;
}

/// Encodes a frame whose largest encoding fits [`WIRE_MAX`] (checked at
/// compile time) and its CRC into `buf`; returns the length.
pub fn encode_frame<T: Serialize + MaxSize>(frame: &T, buf: &mut [u8; WIRE_MAX]) -> usize {
    const { assert!(T::POSTCARD_MAX_SIZE + CRC_LEN <= WIRE_MAX, "a frame type outgrew WIRE_MAX") };
    // Cannot fail: the buffer is large enough for any value of T.
    encode(frame, buf).unwrap_or(0)
}

/// Encodes `frame` and its CRC into `buf`; returns the length.
pub fn encode<T: Serialize>(frame: &T, buf: &mut [u8; WIRE_MAX]) -> Result<usize, WireError> {
    let body = FrameBody { buf: &mut buf[..WIRE_MAX - 4], len: 0 };
    let n = postcard::serialize_with_flavor(frame, body).map_err(|_| WireError::Overflow)?;
    let crc = CRC32.checksum(&buf[..n]);
    buf[n..n + 4].copy_from_slice(&crc.to_le_bytes());
    Ok(n + 4)
}

/// postcard's output into a frame buffer, a byte at a time: a frame's
/// fields are a few bytes each, where postcard's own slice output calls
/// `memcpy` for every one.
struct FrameBody<'a> {
    buf: &'a mut [u8],
    len: usize,
}

impl postcard::ser_flavors::Flavor for FrameBody<'_> {
    type Output = usize;

    #[inline]
    fn try_push(&mut self, byte: u8) -> postcard::Result<()> {
        let slot = self.buf.get_mut(self.len).ok_or(postcard::Error::SerializeBufferFull)?;
        *slot = byte;
        self.len += 1;
        Ok(())
    }

    fn finalize(self) -> postcard::Result<usize> {
        Ok(self.len)
    }
}

/// Checks the CRC and decodes; never panics on any input.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, WireError> {
    if bytes.len() < 4 {
        return Err(WireError::TooShort { len: bytes.len() });
    }
    let (body, tail) = bytes.split_at(bytes.len() - 4);
    let received = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
    let computed = CRC32.checksum(body);
    if received != computed {
        return Err(WireError::Crc { received, computed });
    }
    let (frame, rest) = postcard::take_from_bytes::<T>(body).map_err(|_| WireError::Malformed)?;
    if !rest.is_empty() {
        return Err(WireError::Trailing { extra: rest.len() });
    }
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor() -> SensorFrame {
        SensorFrame { seq: 7, tick: 1 << 40, status: SensorStatus::ENABLE, adc: [0xA5; ADC_FRAME_LEN] }
    }

    #[test]
    fn frames_round_trip() {
        let mut buf = [0u8; WIRE_MAX];
        let n = encode(&sensor(), &mut buf).unwrap();
        assert_eq!(decode::<SensorFrame>(&buf[..n]), Ok(sensor()));
        let a = ActuatorFrame {
            seq: u32::MAX,
            tick: u64::MAX,
            status: BoardStatus::FAULT | BoardStatus::LIMITED,
            dac: [0, 0x80, 0],
            exec_ns: 1234,
            rx: RxCounters { missing: 1, corrupt: 2, duplicate: 3, late: u32::MAX },
        };
        let n = encode(&a, &mut buf).unwrap();
        assert_eq!(decode::<ActuatorFrame>(&buf[..n]), Ok(a));
    }

    #[test]
    fn the_largest_frames_encode_to_their_max_size() {
        let mut buf = [0u8; WIRE_MAX];
        let s = SensorFrame {
            seq: u32::MAX,
            tick: u64::MAX,
            status: SensorStatus::from_bits_retain(u16::MAX),
            adc: [0xFF; ADC_FRAME_LEN],
        };
        assert_eq!(encode_frame(&s, &mut buf), SensorFrame::POSTCARD_MAX_SIZE + CRC_LEN);
        let m = u32::MAX;
        let rx = RxCounters { missing: m, corrupt: m, duplicate: m, late: m };
        let a = ActuatorFrame {
            seq: m,
            tick: u64::MAX,
            status: BoardStatus::from_bits_retain(u16::MAX),
            dac: [0xFF; DAC_FRAME_LEN],
            exec_ns: m,
            rx,
        };
        assert_eq!(encode_frame(&a, &mut buf), ActuatorFrame::POSTCARD_MAX_SIZE + CRC_LEN);
    }

    #[test]
    fn the_largest_sensor_frame_fits() {
        let f = SensorFrame {
            seq: u32::MAX,
            tick: u64::MAX,
            status: SensorStatus::from_bits_retain(u16::MAX),
            adc: [0xFF; ADC_FRAME_LEN],
        };
        let mut buf = [0u8; WIRE_MAX];
        let n = encode(&f, &mut buf).unwrap();
        assert_eq!(decode::<SensorFrame>(&buf[..n]), Ok(f));
    }

    #[test]
    fn every_corruption_is_a_typed_error() {
        let mut buf = [0u8; WIRE_MAX];
        let n = encode(&sensor(), &mut buf).unwrap();
        for i in 0..n {
            for bit in 0..8 {
                let mut b = buf;
                b[i] ^= 1 << bit;
                assert!(decode::<SensorFrame>(&b[..n]).is_err(), "byte {i} bit {bit}");
            }
        }
        assert_eq!(decode::<SensorFrame>(&buf[..3]), Err(WireError::TooShort { len: 3 }));
        // A valid CRC over bytes that are not a frame.
        let mut junk = [0xFFu8; 12];
        let crc = CRC32.checksum(&junk[..8]);
        junk[8..].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(decode::<SensorFrame>(&junk), Err(WireError::Malformed));
    }
}
