//! The process link: the board (`mill-firmware`) as its own process beside
//! `mill-host`, one envelope per tick each way over an [`Endpoint`]:
//! iceoryx2 shared memory ([`iceoryx::Iceoryx2Endpoint`]) or a Unix domain
//! socket ([`uds::UdsEndpoint`]). Telemetry for outside taps
//! ([`telemetry`]) and the process helpers (pinning, the configuration on
//! the command line: [`os`]) live here too, so that `firmware` stays a plain
//! `no_std` crate.
//!
//! An envelope is the tick (the line that clocks a board in a
//! hardware-in-the-loop rig), what it is ([`EnvelopeKind`]: data, the firmware's
//! ready, the host's stop), and the frames the link delivered in that tick
//! (none to [`BUNDLE_MAX`]; the injected faults of `shared::channel` act on
//! the frames, never on the envelope).
#![deny(missing_docs)]

use std::time::{Duration, Instant};

#[allow(unused_imports)] // named in the docs
use shared::channel::BUNDLE_MAX;
use shared::channel::{Bundle, Frame};

pub mod iceoryx;
pub mod os;
pub mod retune;
pub mod telemetry;
pub mod uds;

pub use iceoryx::Iceoryx2Endpoint;
pub use uds::UdsEndpoint;

/// What an envelope is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvelopeKind {
    /// A control tick's frames.
    Data = 1,
    /// The firmware is up.
    Ready = 2,
    /// The host is stopping: the board goes safe and exits.
    Stop = 3,
    /// Host → firmware: a piece of a retune, the postcard bytes of the new
    /// `LawParams` in the frames; the tick is [`retune_tick`] of the law's
    /// length and the piece's offset. Each piece is answered [`Self::Retuned`].
    Retune = 4,
    /// Firmware → host: a piece of a retune taken (same tick, no frames),
    /// or, for the last, the board's answer in one frame: the postcard
    /// bytes of `Result<u32, Field>` (the new configuration's CRC, or the
    /// field refused).
    Retuned = 5,
}

/// Bytes of a retune in one envelope: every frame full.
pub const RETUNE_PIECE: usize = shared::channel::BUNDLE_MAX * shared::wire::WIRE_MAX;

/// The tick of a retune piece: the law's length in the high 32 bits, the
/// piece's offset in the low (a piece is told from the next by its offset,
/// which a blackboard needs: it shows a value only when it changed).
pub fn retune_tick(len: usize, offset: usize) -> u64 {
    (len as u64) << 32 | offset as u64
}

impl EnvelopeKind {
    /// The kind of its number on the wire.
    pub fn from_number(n: u32) -> Option<Self> {
        Some(match n {
            1 => Self::Data,
            2 => Self::Ready,
            3 => Self::Stop,
            4 => Self::Retune,
            5 => Self::Retuned,
            _ => return None,
        })
    }
}

/// An envelope as received.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Delivery {
    /// The tick.
    pub tick: u64,
    /// What it is.
    pub kind: EnvelopeKind,
    /// The frames, in order of arrival.
    pub frames: Bundle,
}

impl Default for Delivery {
    fn default() -> Self {
        Self { tick: 0, kind: EnvelopeKind::Data, frames: Bundle::new() }
    }
}

/// How a receiver waits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitMode {
    /// Spin on the subscriber (dedicated cores).
    Poll,
    /// Block on the paired event service.
    Event,
    /// Spin for [`HYBRID_SPIN`], then block on the event service: the
    /// polled latency when the answer comes quickly (it does, in lockstep),
    /// a free core when it does not.
    Hybrid,
}

/// How long [`WaitMode::Hybrid`] spins before it blocks: half a 10 kHz
/// period, about 40 times the busy-polled lockstep round trip (1.1–1.3 µs,
/// `docs/link.md`), so that a healthy
/// peer's answer is caught spinning.
pub const HYBRID_SPIN: Duration = Duration::from_micros(50);

impl WaitMode {
    /// Every mode, in the order of [`WaitMode::WORDS`].
    pub const ALL: [Self; 3] = [Self::Poll, Self::Event, Self::Hybrid];
    /// The command-line words.
    pub const WORDS: [&'static str; 3] = ["poll", "event", "hybrid"];

    /// Command-line word.
    pub fn as_str(self) -> &'static str {
        Self::WORDS[self as usize]
    }
}

impl std::str::FromStr for WaitMode {
    type Err = String;

    fn from_str(word: &str) -> Result<Self, String> {
        Self::WORDS
            .iter()
            .position(|w| *w == word)
            .map(|i| Self::ALL[i])
            .ok_or_else(|| format!("{word}: must be one of {}", Self::WORDS.join(", ")))
    }
}

/// One end of the process link, whatever carries it.
pub trait Endpoint {
    /// Sends one tick's envelope.
    fn send(&mut self, tick: u64, kind: EnvelopeKind, frames: &[Frame]) -> Result<(), String>;
    /// Waits for the next envelope until `deadline`; `false` when it passed.
    fn recv_until(&mut self, out: &mut Delivery, deadline: Instant) -> Result<bool, String>;
}
