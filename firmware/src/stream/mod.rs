//! The board's link as a byte stream (a UART, a semihosting pipe, a USB CDC
//! port): records between the host and a board image, each postcard-encoded
//! and COBS-framed, ended by a `0x00` delimiter.
//!
//! COBS leaves no `0x00` inside a record, so a reader that lost or received
//! corrupt bytes is back in step at the next delimiter: the record in which
//! the damage fell fails to decode (or, rarely, decodes to a record that the
//! receiver then refuses), and the next one is whole. A sender may put a
//! lone `0x00` before its first record to end whatever half record the line
//! held; empty records are skipped.
//!
//! A session: the host sends [`HostRecord::Hello`] with the protocol version,
//! the [`BoardConfig`] and the configuration's CRC-32 ([`config_crc`]); the
//! board answers [`BoardRecord::Ready`], echoing the CRC of the configuration
//! it runs, or [`BoardRecord::Refused`]. The frames carry their own CRC; the
//! CRC of the handshake keeps a configuration damaged on a line, which may
//! still decode, from running (refused as [`Refusal::Malformed`], resent). Then, per control tick, the host sends
//! [`HostRecord::Tick`] with the frames its sensor link delivered in that
//! tick (possibly none; each the postcard + CRC bytes of
//! [`shared::wire`]), and the board answers [`BoardRecord::Answer`] with the
//! encoded actuator frame of [`VirtualBoard::tick`](crate::board::VirtualBoard::tick).
//! [`HostRecord::Stop`] ends the session. A new `Hello` starts a new session
//! on a fresh board.
//!
//! Compatibility: the variant order of both enums and the leading
//! `protocol` field of `Hello` and `Ready` are fixed for every version, so
//! that a board can always read the version of a `Hello` it cannot otherwise
//! decode and refuse it as [`Refusal::Protocol`].
//!
//! No allocation and no panic on any input: every length is bounded by
//! [`RECORD_MAX`].
//!
//! The records, their encoding and the COBS framing are here; the board's
//! end of a session ([`Session`]) is in `session.rs`.

mod session;

pub use session::{Reply, Session};

use core::fmt;

use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use shared::channel::{Frame, BUNDLE_MAX};
use shared::control::{Field, LawParams};
use shared::wire::WIRE_MAX;

use shared::wire;

use crate::controller::{BoardConfig, TickReport};

/// Version of this protocol; a `Hello` of another version is refused.
pub const PROTOCOL_VERSION: u16 = 4;

/// Bytes of the board's build id in [`BoardRecord::Ready`] (zero-padded ASCII).
pub const BUILD_ID_LEN: usize = 16;

/// Longest postcard body of a `Tick`: [`BUNDLE_MAX`] frames of [`WIRE_MAX`]
/// bytes (variant 1, tick varint 10, count 1, each frame a length byte and
/// its bytes).
pub const TICK_BODY_MAX: usize = 1 + 10 + 1 + BUNDLE_MAX * (1 + WIRE_MAX);

/// Longest postcard body of a `Hello`: variant 1, protocol varint 3, the
/// configuration, CRC varint 5.
pub const HELLO_BODY_MAX: usize = 1 + 3 + CONFIG_MAX + 5;

/// Longest postcard body of a record: a `Hello` with a law as data at its
/// largest, or a full `Tick`. Every other record is shorter (tested).
pub const BODY_MAX: usize = if HELLO_BODY_MAX > TICK_BODY_MAX { HELLO_BODY_MAX } else { TICK_BODY_MAX };

/// Longest record on the stream: [`BODY_MAX`] COBS-encoded (one overhead
/// byte per 254 and one more) and its `0x00` delimiter.
pub const RECORD_MAX: usize = BODY_MAX + BODY_MAX / 254 + 1 + 1;

/// The frames that arrived in one tick (at most [`BUNDLE_MAX`]), each as the
/// bytes of one postcard byte string.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Frames(pub heapless::Vec<Frame, BUNDLE_MAX>);

impl Frames {
    /// The frames.
    pub fn as_slice(&self) -> &[Frame] {
        &self.0
    }

    /// The first [`BUNDLE_MAX`] of `frames`.
    pub fn from_slice(frames: &[Frame]) -> Self {
        let n = frames.len().min(BUNDLE_MAX);
        let mut v = heapless::Vec::new();
        for f in &frames[..n] {
            let _ = v.push(*f);
        }
        Self(v)
    }
}

/// One frame's bytes as a postcard byte string.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WireFrame(pub Frame);

struct Bytes<'a>(&'a [u8]);

impl Serialize for Bytes<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0)
    }
}

impl Serialize for WireFrame {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0.bytes())
    }
}

impl<'de> Deserialize<'de> for WireFrame {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = WireFrame;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "at most {WIRE_MAX} bytes")
            }
            fn visit_bytes<E: de::Error>(self, v: &[u8]) -> Result<WireFrame, E> {
                if v.len() > WIRE_MAX {
                    return Err(E::invalid_length(v.len(), &self));
                }
                Ok(WireFrame(Frame::new(v)))
            }
        }
        d.deserialize_bytes(V)
    }
}

impl Serialize for Frames {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter().map(|f| Bytes(f.bytes())))
    }
}

impl<'de> Deserialize<'de> for Frames {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Frames;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "at most {BUNDLE_MAX} frames")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Frames, A::Error> {
                let mut v = heapless::Vec::new();
                while let Some(WireFrame(f)) = seq.next_element()? {
                    v.push(f).map_err(|_| de::Error::invalid_length(BUNDLE_MAX + 1, &self))?;
                }
                Ok(Frames(v))
            }
        }
        d.deserialize_seq(V)
    }
}

/// Host → board.
// No heap on the board to box the large variant in, and one record lives at
// a time.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum HostRecord {
    /// Start a session on a fresh board with this configuration.
    Hello {
        /// [`PROTOCOL_VERSION`] of the host.
        protocol: u16,
        /// The board's configuration.
        config: BoardConfig,
        /// [`config_crc`] of `config` as the host sent it.
        crc: u32,
    },
    /// Control tick `tick`: what the sensor link delivered in it.
    Tick {
        /// The tick.
        tick: u64,
        /// The frames that arrived, in order (none: nothing arrived).
        frames: Frames,
    },
    /// End of the session: the board goes to its safe state and ends.
    Stop,
    /// Replace the running law at the next tick boundary
    /// ([`VirtualBoard::retune`](crate::board::VirtualBoard::retune)):
    /// answered [`BoardRecord::Retuned`] or refused as [`Refusal::Config`].
    Retune {
        /// The law the next tick runs.
        law: LawParams,
        /// CRC-32 of the postcard bytes of `law` as the host sent it ([`law_crc`]).
        crc: u32,
    },
}

/// Why the board refused a record.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Refusal {
    /// A `Hello` of another protocol version.
    Protocol {
        /// The board's version.
        board: u16,
        /// The version the host sent.
        host: u16,
    },
    /// Bytes that are not a record of this protocol (the board's state is
    /// unchanged; if it was running, it still is).
    Malformed,
    /// A record longer than [`RECORD_MAX`] (dropped).
    TooLong,
    /// The law refuses the configuration ([`shared::control::ConfigError`]).
    Config {
        /// The refused field.
        field: Field,
    },
    /// A `Tick` before any accepted `Hello`.
    NoSession,
}

/// Board → host.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum BoardRecord {
    /// The `Hello` was accepted: the session runs.
    Ready {
        /// [`PROTOCOL_VERSION`] of the board.
        protocol: u16,
        /// The image's build id, zero-padded ASCII.
        build: [u8; BUILD_ID_LEN],
        /// [`config_crc`] of the configuration the board runs.
        crc: u32,
    },
    /// A record was refused.
    Refused {
        /// Why.
        reason: Refusal,
    },
    /// The answer to a `Tick`.
    Answer {
        /// The tick answered.
        tick: u64,
        /// The encoded actuator frame ([`shared::wire::encode`]).
        frame: WireFrame,
        /// Instructions the controller tick took ([`VirtualBoard::tick`](crate::board::VirtualBoard::tick)),
        /// 0 when not counted.
        instructions: u32,
        /// Instructions of the whole record up to this answer: COBS and
        /// postcard decoding, the tick, the actuator frame's encoding (not
        /// the encoding of this answer record); 0 when not counted.
        handling: u32,
        /// [`digest`] of the tick's report: the law's f32 results bit for
        /// bit, for a host that checks the board against a native run (the
        /// DAC's 16 bits alone would hide a last-bit difference).
        digest: u32,
    },
    /// A `Retune` was accepted: the next tick runs the new law.
    Retuned {
        /// [`config_crc`] of the configuration the board now runs.
        crc: u32,
    },
}

/// FNV-1a over the bits of a tick's report: the law's force, demand,
/// signal and ramp, the measurement, the limited flag and the status.
pub fn digest(report: &TickReport) -> u32 {
    let l = &report.law;
    let words = [
        l.force_n.to_bits(),
        l.demand_n.to_bits(),
        l.signal.to_bits(),
        l.ramp.to_bits(),
        report.measurement.y_m.to_bits(),
        report.measurement.ydd_m_s2.to_bits(),
        u32::from(l.limited) | u32::from(report.status.bits()) << 16,
    ];
    let mut h = 0x811C_9DC5u32;
    for w in words {
        for b in w.to_le_bytes() {
            h = (h ^ u32::from(b)).wrapping_mul(0x0100_0193);
        }
    }
    h
}

/// Longest postcard encoding of a [`BoardConfig`]: a state-space law at
/// [`shared::control::lti::STATES_MAX`] states and
/// [`shared::control::lti::INPUTS_MAX`] inputs is 1,380 bytes of it (tested).
pub const CONFIG_MAX: usize = 1536;

/// CRC-32 of the postcard bytes of `config` (postcard's encoding of a value
/// is unique, so both ends compute it from the value).
pub fn config_crc(config: &BoardConfig) -> u32 {
    let mut buf = [0u8; CONFIG_MAX];
    // A configuration always fits CONFIG_MAX (tested).
    let n = postcard::to_slice(config, &mut buf).map_or(0, |b| b.len());
    wire::crc32(&buf[..n])
}

/// CRC-32 of the postcard bytes of `law` (a `Retune` damaged on a line
/// that still decodes is refused as [`Refusal::Malformed`], as a `Hello` is).
pub fn law_crc(law: &LawParams) -> u32 {
    let mut buf = [0u8; CONFIG_MAX];
    // A law fits CONFIG_MAX: a whole configuration does (tested).
    let n = postcard::to_slice(law, &mut buf).map_or(0, |b| b.len());
    wire::crc32(&buf[..n])
}

impl HostRecord {
    /// The `Retune` of `law`, with its CRC.
    pub fn retune(law: LawParams) -> Self {
        Self::Retune { crc: law_crc(&law), law }
    }

    /// The `Hello` of this protocol for `config`, with its CRC.
    pub fn hello(config: BoardConfig) -> Self {
        Self::Hello { protocol: PROTOCOL_VERSION, crc: config_crc(&config), config }
    }
}

/// Why a record could not be written or read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StreamError {
    /// The record does not fit [`RECORD_MAX`].
    TooLong,
    /// The bytes are not a record of this type (bad COBS or postcard).
    Malformed,
}

impl fmt::Display for StreamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooLong => write!(f, "record exceeds {RECORD_MAX} bytes"),
            Self::Malformed => write!(f, "bytes are not a record"),
        }
    }
}

/// Encodes `record` into `buf`, delimiter included; returns its length.
pub fn encode<T: Serialize>(record: &T, buf: &mut [u8; RECORD_MAX]) -> Result<usize, StreamError> {
    postcard::to_slice_cobs(record, buf).map(|s| s.len()).map_err(|_| StreamError::TooLong)
}

/// Decodes one record from its COBS bytes (with or without the delimiter),
/// in place.
pub fn decode<'a, T: Deserialize<'a>>(bytes: &'a mut [u8]) -> Result<T, StreamError> {
    postcard::from_bytes_cobs(bytes).map_err(|_| StreamError::Malformed)
}

/// The head of a `Hello` of any version: its variant and version.
#[derive(Deserialize)]
enum Head {
    Hello { protocol: u16 },
}

/// The version of a `Hello` in postcard bytes, whatever follows it
/// (`None`: not a `Hello`).
pub fn hello_version(body: &[u8]) -> Option<u16> {
    match postcard::take_from_bytes::<Head>(body) {
        Ok((Head::Hello { protocol }, _)) => Some(protocol),
        Err(_) => None,
    }
}

/// A host record out of its COBS bytes (decoded in place), or the refusal
/// the board answers: [`Refusal::Protocol`] for a `Hello` of another
/// version, even when the rest of it does not decode in this version.
pub fn decode_host(bytes: &mut [u8]) -> Result<HostRecord, Refusal> {
    let n = cobs::decode_in_place(bytes).map_err(|_| Refusal::Malformed)?;
    let body = &bytes[..n];
    if body.first() == Some(&0) {
        match hello_version(body) {
            Some(v) if v != PROTOCOL_VERSION => return Err(Refusal::Protocol { board: PROTOCOL_VERSION, host: v }),
            _ => {}
        }
    }
    postcard::from_bytes::<HostRecord>(body).map_err(|_| Refusal::Malformed)
}

/// [`StreamError::TooLong`].
pub struct Deframer {
    buf: [u8; RECORD_MAX],
    len: usize,
    overflow: bool,
}

impl Default for Deframer {
    fn default() -> Self {
        Self { buf: [0; RECORD_MAX], len: 0, overflow: false }
    }
}

/// What a delimiter ended.
#[derive(Debug)]
pub enum Deframed<'a> {
    /// A record's COBS bytes (without the delimiter), to [`decode`] in place.
    Record(&'a mut [u8]),
    /// A record that did not fit, dropped.
    TooLong,
}

impl Deframer {
    /// A deframer at the start of a record.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes bytes up to and including the next delimiter that ends a
    /// non-empty record; returns how many bytes it took and, if a delimiter
    /// ended a record, that record. Call again with the rest.
    pub fn feed<'s>(&'s mut self, bytes: &[u8]) -> (usize, Option<Deframed<'s>>) {
        for (i, &b) in bytes.iter().enumerate() {
            if b == 0 {
                let (len, overflow) = (self.len, self.overflow);
                self.len = 0;
                self.overflow = false;
                if overflow {
                    return (i + 1, Some(Deframed::TooLong));
                }
                if len > 0 {
                    return (i + 1, Some(Deframed::Record(&mut self.buf[..len])));
                }
                continue;
            }
            if self.len < RECORD_MAX {
                self.buf[self.len] = b;
                self.len += 1;
            } else {
                self.overflow = true;
            }
        }
        (bytes.len(), None)
    }

    /// Bytes of the current record held so far.
    pub fn pending(&self) -> usize {
        self.len
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixture::{board_config, link_frame, sensor_frame};
    use shared::control::{LawKind, LawParams};

    pub(super) fn tick_record(tick: u64, n: usize) -> HostRecord {
        let frames: heapless::Vec<Frame, BUNDLE_MAX> =
            (0..n as u64).map(|i| link_frame(&sensor_frame(tick + i, 1e-4))).collect();
        HostRecord::Tick { tick, frames: Frames(frames) }
    }

    /// Every record out of `stream`, as the board reads it.
    fn read_all(stream: &[u8]) -> heapless::Vec<Result<HostRecord, StreamError>, 64> {
        let mut d = Deframer::new();
        let mut out = heapless::Vec::new();
        let mut rest = stream;
        while !rest.is_empty() {
            let (used, got) = d.feed(rest);
            rest = &rest[used..];
            match got {
                Some(Deframed::Record(bytes)) => out.push(decode::<HostRecord>(bytes)).unwrap(),
                Some(Deframed::TooLong) => out.push(Err(StreamError::TooLong)).unwrap(),
                None => {}
            }
        }
        out
    }

    #[test]
    fn records_round_trip_through_a_stream() {
        let records = [
            HostRecord::hello(board_config(LawKind::Velocity)),
            tick_record(0, 0),
            tick_record(1, 1),
            tick_record(u64::MAX - 4, BUNDLE_MAX),
            HostRecord::Stop,
        ];
        let mut stream = [0u8; 5 * RECORD_MAX];
        let mut n = 0;
        for r in &records {
            let mut buf = [0u8; RECORD_MAX];
            let len = encode(r, &mut buf).unwrap();
            assert_eq!(buf[len - 1], 0);
            assert!(!buf[..len - 1].contains(&0));
            stream[n..n + len].copy_from_slice(&buf[..len]);
            n += len;
        }
        let got = read_all(&stream[..n]);
        assert_eq!(got.len(), records.len());
        for (g, r) in got.iter().zip(&records) {
            assert_eq!(g.as_ref().unwrap(), r);
        }
    }

    #[test]
    fn the_longest_records_fit() {
        let mut buf = [0u8; RECORD_MAX];
        let big = [0xFFu8; WIRE_MAX];
        let frames = Frames((0..BUNDLE_MAX).map(|_| Frame::new(&big)).collect());
        let n = encode(&HostRecord::Tick { tick: u64::MAX, frames }, &mut buf).unwrap();
        assert_eq!(n, TICK_BODY_MAX + TICK_BODY_MAX / 254 + 2, "TICK_BODY_MAX is the Tick's exact worst case");
        for law in [LawKind::DelayedDisplacement, LawKind::Lti] {
            let config = board_config(law);
            let hello = HostRecord::Hello { protocol: u16::MAX, crc: u32::MAX, config };
            assert!(encode(&hello, &mut buf).unwrap() <= RECORD_MAX, "{law:?}");
            let retune = HostRecord::Retune { law: config.law.law, crc: u32::MAX };
            assert!(encode(&retune, &mut buf).unwrap() <= RECORD_MAX, "{law:?}");
        }
        let retuned = BoardRecord::Retuned { crc: u32::MAX };
        let n = encode(&retuned, &mut buf).unwrap();
        assert_eq!(decode::<BoardRecord>(&mut buf[..n]), Ok(retuned));
        let answer = BoardRecord::Answer {
            tick: u64::MAX,
            frame: WireFrame(Frame::new(&big)),
            instructions: u32::MAX,
            handling: u32::MAX,
            digest: u32::MAX,
        };
        assert!(encode(&answer, &mut buf).unwrap() < RECORD_MAX);
        let refused = BoardRecord::Refused { reason: Refusal::Config { field: Field::LtiGain } };
        let n = encode(&refused, &mut buf).unwrap();
        let back: BoardRecord = decode(&mut buf[..n]).unwrap();
        assert_eq!(back, refused);
    }

    #[test]
    fn a_stream_resynchronises_after_lost_and_corrupt_bytes() {
        let mut a = [0u8; RECORD_MAX];
        let na = encode(&tick_record(7, 1), &mut a).unwrap();
        let mut b = [0u8; RECORD_MAX];
        let nb = encode(&tick_record(8, 1), &mut b).unwrap();
        // Record a with its middle lost, then a whole record b.
        let mut s = heapless::Vec::<u8, 1024>::new();
        s.extend_from_slice(&a[..5]).unwrap();
        s.extend_from_slice(&a[20..na]).unwrap();
        s.extend_from_slice(&b[..nb]).unwrap();
        let got = read_all(&s);
        assert_eq!(got.len(), 2);
        assert!(got[0].is_err() || got[0] != Ok(tick_record(7, 1)));
        assert_eq!(got[1], Ok(tick_record(8, 1)));
        // Every single-bit flip of a record: never a panic, and the next
        // record always comes through whole. (A flip inside a frame's bytes
        // decodes as a record whose frame the wire CRC then refuses.)
        for i in 0..na - 1 {
            for bit in 0..8 {
                let mut c = a;
                c[i] ^= 1 << bit;
                let mut s = heapless::Vec::<u8, 1024>::new();
                s.extend_from_slice(&c[..na]).unwrap();
                s.extend_from_slice(&b[..nb]).unwrap();
                let got = read_all(&s);
                assert_eq!(got.last(), Some(&Ok(tick_record(8, 1))), "byte {i} bit {bit}");
                assert!(got.len() <= 3);
            }
        }
    }

    #[test]
    fn garbage_and_overlong_records_are_refused_without_panic() {
        let mut junk = [0u8; 3 * RECORD_MAX];
        let mut x = 0x1234_5678u32;
        for b in junk.iter_mut() {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            *b = x as u8;
        }
        let _ = read_all(&junk);
        // An overlong record is one TooLong, then the next record is fine.
        let mut s = heapless::Vec::<u8, 2048>::new();
        s.extend_from_slice(&[0x55; RECORD_MAX + 10]).unwrap();
        s.push(0).unwrap();
        let mut b = [0u8; RECORD_MAX];
        let nb = encode(&HostRecord::Stop, &mut b).unwrap();
        s.extend_from_slice(&b[..nb]).unwrap();
        let got = read_all(&s);
        assert_eq!(got.as_slice(), &[Err(StreamError::TooLong), Ok(HostRecord::Stop)]);
        // Empty records (a leading delimiter) are skipped.
        assert_eq!(read_all(&[0, 0, 0]).len(), 0);
        // A frame longer than WIRE_MAX or a fifth frame is refused.
        let mut raw = [0u8; 400];
        raw[0] = 1; // Tick
        raw[1] = 3; // tick
        raw[2] = 1; // one frame
        raw[3] = (WIRE_MAX + 1) as u8;
        let mut enc = [0u8; 500];
        let n = cobs::encode(&raw[..4 + WIRE_MAX + 1], &mut enc);
        assert_eq!(decode::<HostRecord>(&mut enc[..n]), Err(StreamError::Malformed));
        raw[2] = (BUNDLE_MAX + 1) as u8;
        for i in 0..=BUNDLE_MAX {
            raw[3 + 2 * i] = 1;
            raw[4 + 2 * i] = 0xAA;
        }
        let n = cobs::encode(&raw[..3 + 2 * (BUNDLE_MAX + 1)], &mut enc);
        assert_eq!(decode::<HostRecord>(&mut enc[..n]), Err(StreamError::Malformed));
    }

    #[test]
    fn every_configuration_fits_its_crc_buffer() {
        // The longest encoding: every varint at its widest.
        let mut c = board_config(LawKind::DelayedDisplacement);
        if let LawParams::DelayedDisplacement(d) = &mut c.law.law {
            d.delay_samples = u16::MAX;
        }
        c.bad_sample_tolerance = u16::MAX;
        c.stuck_samples = u16::MAX;
        c.detector.hold_ticks = u32::MAX;
        let mut buf = [0u8; 2 * CONFIG_MAX];
        let n = postcard::to_slice(&c, &mut buf).unwrap().len();
        assert!(n <= CONFIG_MAX, "{n} bytes");
        assert_ne!(config_crc(&c), config_crc(&board_config(LawKind::DelayedDisplacement)));
        // The largest law as data (the fixture is at full capacity).
        let mut c = board_config(LawKind::Lti);
        c.bad_sample_tolerance = u16::MAX;
        c.stuck_samples = u16::MAX;
        c.detector.hold_ticks = u32::MAX;
        let n = postcard::to_slice(&c, &mut buf).unwrap().len();
        assert!(n <= CONFIG_MAX, "{n} bytes");
    }

    #[test]
    fn the_version_of_a_future_hello_can_be_read() {
        // A Hello of version 9 whose config this version cannot decode.
        let raw = [0u8, 9, 0xFF, 0xFF];
        let mut enc = [0u8; 16];
        let n = cobs::encode(&raw, &mut enc);
        let mut copy = enc;
        assert!(decode::<HostRecord>(&mut copy[..n]).is_err());
        assert_eq!(decode_host(&mut enc[..n]), Err(Refusal::Protocol { board: PROTOCOL_VERSION, host: 9 }));
        let mut stop = [0u8; RECORD_MAX];
        let n = encode(&HostRecord::Stop, &mut stop).unwrap();
        assert_eq!(decode_host(&mut stop[..n]), Ok(HostRecord::Stop));
        assert_eq!(hello_version(&[2]), None);
    }
}
