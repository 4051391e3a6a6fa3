//! The link between plant and board as a faulty channel, and the receiver's
//! checks that find what it did.
//!
//! A [`FaultChannel`] carries one direction: once per control tick the sender hands
//! it one frame (or none: an overrun), and it delivers a [`Bundle`] of the
//! frames that arrive in that tick: none, the frame, older frames it held
//! back, copies. The faults are drawn per frame from a seeded generator, six
//! draws per frame whatever the outcome, so that a run is a function of its
//! scenario. A channel with every probability zero delivers each frame in its
//! own tick, untouched, and draws nothing.
//!
//! A [`Receiver`] takes a tick's bundle and keeps at most one frame: the one
//! for this tick. Everything else is counted by kind ([`RxCounters`]), never
//! an error: CRC failures and bytes that cannot be a frame of this tick are
//! `corrupt`, a second copy of the frame last kept is a `duplicate`, a frame
//! for an earlier tick is `late`, and a tick without a frame is `missing`.
//! What the receiver then does (hold, safe state after N) is its owner's
//! policy: the board's in `firmware`, the plant's in `host::sim`.

use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::wire::{self, WireError, WIRE_MAX};

/// Frames one tick can deliver; more are lost (counted as `overflowed`).
pub const BUNDLE_MAX: usize = 4;
/// Frames a channel holds back at once (delayed, reordered, duplicated).
const PENDING_MAX: usize = 16;
/// Longest delay, in ticks.
pub const DELAY_TICKS_MAX: u8 = 8;

/// One frame's bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame {
    len: u8,
    bytes: [u8; WIRE_MAX],
}

impl Frame {
    /// A copy of `bytes` (at most [`WIRE_MAX`]).
    pub fn new(bytes: &[u8]) -> Self {
        let n = bytes.len().min(WIRE_MAX);
        let mut f = Self { len: n as u8, bytes: [0; WIRE_MAX] };
        f.bytes[..n].copy_from_slice(&bytes[..n]);
        f
    }

    /// The bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len)]
    }
}

/// What arrives in one tick, in order of arrival.
pub type Bundle = heapless::Vec<Frame, BUNDLE_MAX>;

/// The frames of a tick decoded (CRC checked), in order, for
/// [`Receiver::accept`]: where bytes become values, once.
pub fn decode_all<F: DeserializeOwned>(frames: &[Frame]) -> impl Iterator<Item = Result<F, WireError>> + '_ {
    frames.iter().map(|frame| wire::decode::<F>(frame.bytes()))
}

/// Fault probabilities of one direction, per frame (scenario keys
/// `fault.sensor_*`, `fault.actuator_*`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ChannelFaults {
    /// The frame is lost.
    pub drop: f64,
    /// The frame arrives `delay_ticks` ticks late.
    pub delay: f64,
    /// Ticks of a delay, 1..=[`DELAY_TICKS_MAX`].
    pub delay_ticks: u8,
    /// The frame arrives twice.
    pub duplicate: f64,
    /// The frame arrives one tick late, after the next one.
    pub reorder: f64,
    /// One bit of the frame is flipped.
    pub corrupt: f64,
    /// Seed of the draws.
    pub seed: u64,
}

impl ChannelFaults {
    /// Whether any fault can happen.
    pub fn any(&self) -> bool {
        self.drop > 0.0 || self.delay > 0.0 || self.duplicate > 0.0 || self.reorder > 0.0 || self.corrupt > 0.0
    }
}

/// What a channel did, counted by the channel (the truth the receivers'
/// counts are checked against).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Injected {
    /// Frames lost.
    pub dropped: u32,
    /// Frames delayed.
    pub delayed: u32,
    /// Frames sent twice.
    pub duplicated: u32,
    /// Frames swapped with the next.
    pub reordered: u32,
    /// Frames with a bit flipped.
    pub corrupted: u32,
    /// Frames lost because too many were held back or arrived at once.
    pub overflowed: u32,
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    due: u64,
    order: u64,
    frame: Frame,
}

/// One direction of the link with its faults.
#[derive(Clone, Debug)]
pub struct FaultChannel {
    faults: ChannelFaults,
    thresholds: [u64; 5],
    rng: Xoshiro256PlusPlus,
    pending: heapless::Vec<Pending, PENDING_MAX>,
    injected: Injected,
}

/// `p` as a threshold on a uniform `u64`: `next_u64() < threshold` has
/// probability `p` (to 2⁻⁶⁴).
fn threshold(p: f64) -> u64 {
    if !(p > 0.0) {
        0
    } else if p >= 1.0 {
        u64::MAX
    } else {
        (p * 18_446_744_073_709_551_616.0) as u64
    }
}

impl FaultChannel {
    /// A channel with these faults.
    pub fn new(faults: ChannelFaults) -> Self {
        let t = [faults.drop, faults.delay, faults.duplicate, faults.reorder, faults.corrupt].map(threshold);
        Self {
            faults: ChannelFaults { delay_ticks: faults.delay_ticks.clamp(1, DELAY_TICKS_MAX), ..faults },
            thresholds: t,
            rng: Xoshiro256PlusPlus::seed_from_u64(faults.seed),
            pending: heapless::Vec::new(),
            injected: Injected::default(),
        }
    }

    /// What the channel did so far.
    pub fn injected(&self) -> Injected {
        self.injected
    }

    /// Tick `tick`: `sent` goes in (`None`: nothing was sent), and what
    /// arrives comes out.
    pub fn pass(&mut self, tick: u64, sent: Option<&[u8]>) -> Bundle {
        let mut out = Bundle::new();
        if !self.faults.any() && self.pending.is_empty() {
            if let Some(bytes) = sent {
                let _ = out.push(Frame::new(bytes));
            }
            return out;
        }
        if let Some(bytes) = sent {
            self.inject(tick, Frame::new(bytes));
        }
        // Deliver what is due, in order of arrival.
        while let Some(i) =
            self.pending.iter().enumerate().filter(|(_, p)| p.due <= tick).min_by_key(|(_, p)| p.order).map(|(i, _)| i)
        {
            let p = self.pending.swap_remove(i);
            if out.push(p.frame).is_err() {
                self.injected.overflowed += 1;
            }
        }
        out
    }

    /// Draws the faults of one frame and queues what will arrive.
    fn inject(&mut self, tick: u64, mut frame: Frame) {
        let mut draw = [0u64; 6];
        for d in &mut draw {
            *d = self.rng.next_u64();
        }
        let t = self.thresholds;
        let hit = |i: usize| draw[i] < t[i];
        if hit(0) {
            self.injected.dropped += 1;
            return;
        }
        if hit(4) && frame.len > 0 {
            let bit = draw[5] % (u64::from(frame.len) * 8);
            frame.bytes[(bit / 8) as usize] ^= 1 << (bit % 8);
            self.injected.corrupted += 1;
        }
        // Arrival order within a tick: frames of earlier ticks first, then
        // this tick's, then a reordered frame behind its successor.
        let (mut due, mut order) = (tick, 4 * tick);
        if hit(1) {
            due += u64::from(self.faults.delay_ticks);
            self.injected.delayed += 1;
        }
        if hit(3) {
            due += 1;
            order = 4 * (tick + 1) + 2;
            self.injected.reordered += 1;
        }
        self.queue(Pending { due, order, frame });
        if hit(2) {
            self.injected.duplicated += 1;
            self.queue(Pending { due, order: order + 1, frame });
        }
    }

    fn queue(&mut self, p: Pending) {
        if self.pending.push(p).is_err() {
            self.injected.overflowed += 1;
        }
    }
}

/// A frame with a sequence number and the tick it belongs to.
pub trait Sequenced: DeserializeOwned {
    /// Sequence number, +1 per frame sent.
    fn seq(&self) -> u32;
    /// Control tick.
    fn tick(&self) -> u64;
}

/// What a receiver refused or missed, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RxCounters {
    /// Ticks without a usable frame.
    pub missing: u32,
    /// Frames refused: CRC, malformed, or for a tick still to come.
    pub corrupt: u32,
    /// Second copies of the frame last kept.
    pub duplicate: u32,
    /// Frames of an earlier tick.
    pub late: u32,
}

impl RxCounters {
    /// All counts, added.
    pub fn total(&self) -> u32 {
        self.missing + self.corrupt + self.duplicate + self.late
    }
}

/// The receiving end's checks.
#[derive(Clone, Copy, Debug, Default)]
pub struct Receiver {
    last_seq: Option<u32>,
    counters: RxCounters,
}

impl Receiver {
    /// What was refused or missed so far.
    pub fn counters(&self) -> RxCounters {
        self.counters
    }

    /// Tick `tick`'s frame out of what arrived (in order of arrival, each
    /// decoded or refused by the codec: [`decode_all`] of the bytes a
    /// transport delivered, or a value a link inside one process handed
    /// over), if one is usable.
    pub fn accept<F: Sequenced>(
        &mut self,
        tick: u64,
        arrived: impl IntoIterator<Item = Result<F, WireError>>,
    ) -> Option<F> {
        let mut kept: Option<F> = None;
        for decoded in arrived {
            match decoded {
                Err(_) => self.counters.corrupt += 1,
                Ok(f) if Some(f.seq()) == self.last_seq => self.counters.duplicate += 1,
                Ok(f) if f.tick() < tick => self.counters.late += 1,
                Ok(f) if f.tick() == tick && kept.is_none() => {
                    self.last_seq = Some(f.seq());
                    kept = Some(f);
                }
                Ok(_) => self.counters.corrupt += 1,
            }
        }
        if kept.is_none() {
            self.counters.missing += 1;
        }
        kept
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{encode, ActuatorFrame};

    fn frame(tick: u64) -> Frame {
        let f = ActuatorFrame { seq: tick as u32, tick, ..ActuatorFrame::default() };
        let mut buf = [0u8; WIRE_MAX];
        let n = encode(&f, &mut buf).unwrap();
        Frame::new(&buf[..n])
    }

    /// Runs `ticks` ticks through a channel into a receiver.
    fn run(faults: ChannelFaults, ticks: u64) -> (Injected, RxCounters, u64) {
        let mut ch = FaultChannel::new(faults);
        let mut rx = Receiver::default();
        let mut kept = 0;
        for k in 0..ticks {
            let sent = frame(k);
            let got = ch.pass(k, Some(sent.bytes()));
            if let Some(f) = rx.accept::<ActuatorFrame>(k, decode_all(&got)) {
                assert_eq!(f.tick, k);
                kept += 1;
            }
        }
        (ch.injected(), rx.counters(), kept)
    }

    #[test]
    fn a_clean_channel_delivers_every_frame_in_its_tick() {
        let (inj, rx, kept) = run(ChannelFaults::default(), 1000);
        assert_eq!((inj, rx, kept), (Injected::default(), RxCounters::default(), 1000));
    }

    #[test]
    fn each_fault_is_found_by_the_receiver_as_what_it_is() {
        let n = 20_000;
        let one = |f: ChannelFaults| run(ChannelFaults { seed: 7, delay_ticks: 3, ..f }, n);
        let (i, r, kept) = one(ChannelFaults { drop: 0.05, ..Default::default() });
        assert!(i.dropped > 800 && i.dropped < 1200, "{i:?}");
        assert_eq!(r, RxCounters { missing: i.dropped, ..Default::default() });
        assert_eq!(kept, n - u64::from(i.dropped));
        let (i, r, _) = one(ChannelFaults { corrupt: 0.05, ..Default::default() });
        assert_eq!(r, RxCounters { missing: i.corrupted, corrupt: i.corrupted, ..Default::default() });
        let (i, r, _) = one(ChannelFaults { duplicate: 0.05, ..Default::default() });
        assert_eq!(r, RxCounters { duplicate: i.duplicated, ..Default::default() });
        // A delayed frame leaves its tick without a frame, and arrives late
        // (unless the run ends first).
        let (i, r, _) = one(ChannelFaults { delay: 0.05, ..Default::default() });
        assert_eq!(r.missing, i.delayed);
        assert!(r.late <= i.delayed && r.late + 3 >= i.delayed, "{i:?} {r:?}");
        let (i, r, _) = one(ChannelFaults { reorder: 0.05, ..Default::default() });
        assert_eq!(r.missing, i.reordered);
        assert!(r.late <= i.reordered && r.late + 1 >= i.reordered, "{i:?} {r:?}");
        assert_eq!(i.overflowed, 0);
    }

    #[test]
    fn the_draws_are_a_function_of_the_seed() {
        let f = ChannelFaults {
            drop: 0.1,
            delay: 0.1,
            delay_ticks: 2,
            duplicate: 0.1,
            reorder: 0.1,
            corrupt: 0.1,
            seed: 3,
        };
        assert_eq!(run(f, 5000), run(f, 5000));
        assert_ne!(run(f, 5000).0, run(ChannelFaults { seed: 4, ..f }, 5000).0);
    }

    #[test]
    fn a_channel_that_loses_everything_still_counts() {
        let f = ChannelFaults { drop: 1.0, ..Default::default() };
        let (i, r, kept) = run(f, 100);
        assert_eq!((i.dropped, r.missing, kept), (100, 100, 0));
        // Everything delayed by the longest delay: nothing in time, and the
        // held-back frames stay within the channel's capacity.
        let f = ChannelFaults { delay: 1.0, delay_ticks: DELAY_TICKS_MAX, ..Default::default() };
        let (i, r, kept) = run(f, 100);
        assert_eq!((i.delayed, r.missing, r.late, i.overflowed, kept), (100, 100, 92, 0, 0));
    }
}
