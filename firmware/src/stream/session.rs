//! The board's end of the protocol: one reply per record, a fresh
//! [`VirtualBoard`] per accepted `Hello`.

use core::sync::atomic::{compiler_fence, Ordering};

use shared::channel::decode_all;

use super::{
    config_crc, decode_host, digest, encode, law_crc, BoardRecord, Deframed, HostRecord, Refusal, WireFrame,
    BUILD_ID_LEN, PROTOCOL_VERSION, RECORD_MAX,
};
use crate::board::VirtualBoard;

/// What the board does after a record.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reply {
    /// Send these many bytes of the output buffer (one record).
    Send(usize),
    /// The host said stop: the session is over (nothing to send).
    Stop,
}

/// The board's end of the protocol: a [`VirtualBoard`] per session, one
/// reply per record. The image runs it over its byte link; a host can run
/// it natively as the reference of the protocol.
///
/// `clock` reads a free-running counter of executed instructions (or any
/// unit; 0 if none); `overhead` is what two back-to-back reads differ by, so
/// that a count is `after − before − overhead`.
pub struct Session<C: FnMut() -> u32> {
    board: Option<VirtualBoard>,
    clock: C,
    overhead: u32,
    build: [u8; BUILD_ID_LEN],
}

impl<C: FnMut() -> u32> Session<C> {
    /// No session yet; `build` is the id sent in [`BoardRecord::Ready`].
    pub fn new(clock: C, overhead: u32, build: [u8; BUILD_ID_LEN]) -> Self {
        Self { board: None, clock, overhead, build }
    }

    /// Whether a `Hello` was accepted.
    pub fn running(&self) -> bool {
        self.board.is_some()
    }

    /// Handles one record as the [`Deframer`](super::Deframer) framed it; writes the reply
    /// record into `out`.
    pub fn handle(&mut self, framed: Deframed<'_>, out: &mut [u8; RECORD_MAX]) -> Reply {
        let start = (self.clock)();
        let bytes = match framed {
            Deframed::Record(bytes) => bytes,
            Deframed::TooLong => return self.send(&BoardRecord::Refused { reason: Refusal::TooLong }, out),
        };
        let record = match decode_host(bytes) {
            Ok(r) => r,
            Err(reason) => return self.send(&BoardRecord::Refused { reason }, out),
        };
        match record {
            HostRecord::Hello { protocol, config, crc } => {
                if protocol != PROTOCOL_VERSION {
                    let reason = Refusal::Protocol { board: PROTOCOL_VERSION, host: protocol };
                    return self.send(&BoardRecord::Refused { reason }, out);
                }
                if crc != config_crc(&config) {
                    return self.send(&BoardRecord::Refused { reason: Refusal::Malformed }, out);
                }
                // A new session starts on a fresh board, whatever ran before.
                self.board = None;
                match VirtualBoard::new(config) {
                    Ok(board) => {
                        self.board = Some(board);
                        self.send(&BoardRecord::Ready { protocol: PROTOCOL_VERSION, build: self.build, crc }, out)
                    }
                    Err(e) => self.send(&BoardRecord::Refused { reason: Refusal::Config { field: e.field } }, out),
                }
            }
            HostRecord::Tick { tick, frames } => {
                let Some(board) = self.board.as_mut() else {
                    return self.send(&BoardRecord::Refused { reason: Refusal::NoSession }, out);
                };
                let clock = &mut self.clock;
                compiler_fence(Ordering::SeqCst);
                let t0 = clock();
                compiler_fence(Ordering::SeqCst);
                let mut t1 = t0;
                // The instructions travel beside the frame: its exec_ns is 0.
                let served = board.serve(tick, decode_all(frames.as_slice()), || {
                    compiler_fence(Ordering::SeqCst);
                    t1 = clock();
                    compiler_fence(Ordering::SeqCst);
                    0
                });
                let frame = WireFrame(served.encode());
                let instructions = t1.wrapping_sub(t0).saturating_sub(self.overhead);
                let handling = (self.clock)().wrapping_sub(start).saturating_sub(self.overhead);
                let digest = digest(&served.report);
                self.send(&BoardRecord::Answer { tick, frame, instructions, handling, digest }, out)
            }
            HostRecord::Retune { law, crc } => {
                let Some(board) = self.board.as_mut() else {
                    return self.send(&BoardRecord::Refused { reason: Refusal::NoSession }, out);
                };
                if crc != law_crc(&law) {
                    return self.send(&BoardRecord::Refused { reason: Refusal::Malformed }, out);
                }
                match board.retune(law) {
                    Ok(crc) => self.send(&BoardRecord::Retuned { crc }, out),
                    Err(e) => self.send(&BoardRecord::Refused { reason: Refusal::Config { field: e.field } }, out),
                }
            }
            HostRecord::Stop => {
                self.board = None;
                Reply::Stop
            }
        }
    }

    fn send(&mut self, record: &BoardRecord, out: &mut [u8; RECORD_MAX]) -> Reply {
        // Every board record fits RECORD_MAX (tested).
        Reply::Send(encode(record, out).unwrap_or(0))
    }
}

/// Splits a byte stream into records: bytes go in, at each delimiter a
/// record (or why not) comes out. A record longer than [`RECORD_MAX`] is
/// dropped up to the next delimiter and reported once as
#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixture::board_config;
    use crate::stream::tests::tick_record;
    use crate::stream::{decode, Deframer};
    use shared::control::LawKind;
    use shared::wire;

    fn session() -> Session<impl FnMut() -> u32> {
        let mut t = 0u32;
        Session::new(
            move || {
                t += 10;
                t
            },
            3,
            *b"test            ",
        )
    }

    /// The session's reply to `record`.
    fn reply<C: FnMut() -> u32>(s: &mut Session<C>, record: &HostRecord) -> Option<BoardRecord> {
        let mut buf = [0u8; RECORD_MAX];
        let n = encode(record, &mut buf).unwrap();
        let mut d = Deframer::new();
        let (_, framed) = d.feed(&buf[..n]);
        let mut out = [0u8; RECORD_MAX];
        match s.handle(framed.unwrap(), &mut out) {
            Reply::Send(n) => Some(decode(&mut out[..n]).unwrap()),
            Reply::Stop => None,
        }
    }

    #[test]
    fn a_session_answers_every_tick_as_the_board_does() {
        let config = board_config(LawKind::Velocity);
        let mut s = session();
        assert_eq!(reply(&mut s, &tick_record(0, 1)), Some(BoardRecord::Refused { reason: Refusal::NoSession }));
        let hello = HostRecord::hello(config);
        assert_eq!(
            reply(&mut s, &hello),
            Some(BoardRecord::Ready {
                protocol: PROTOCOL_VERSION,
                build: *b"test            ",
                crc: config_crc(&config)
            })
        );
        let mut board = VirtualBoard::new(config).unwrap();
        for k in 0..200u64 {
            // Every fifth tick brings nothing.
            let rec = tick_record(k, usize::from(k % 5 != 0));
            let HostRecord::Tick { frames, .. } = &rec else { unreachable!() };
            let (want, report) = board.tick(k, decode_all(frames.as_slice()));
            let Some(BoardRecord::Answer { tick, frame, instructions, handling, digest: d }) = reply(&mut s, &rec)
            else {
                panic!("no answer")
            };
            assert_eq!(d, digest(&report));
            // Reads at the start, around the tick, at the end: 10 apart.
            assert_eq!((tick, instructions, handling), (k, 7, 27));
            assert_eq!(wire::decode::<shared::wire::ActuatorFrame>(frame.0.bytes()), Ok(want));
        }
        assert_eq!(reply(&mut s, &HostRecord::Stop), None);
        assert!(!s.running());
    }

    #[test]
    fn a_retune_is_acknowledged_with_the_new_crc_and_a_bad_one_is_refused() {
        let config = board_config(LawKind::Velocity);
        let mut s = session();
        let law = config.law.law;
        assert_eq!(reply(&mut s, &HostRecord::retune(law)), Some(BoardRecord::Refused { reason: Refusal::NoSession }));
        reply(&mut s, &HostRecord::hello(config));
        let mut native = VirtualBoard::new(config).unwrap();
        let answer = |s: &mut Session<_>, native: &mut VirtualBoard, k: u64| {
            let rec = tick_record(k, 1);
            let HostRecord::Tick { frames, .. } = &rec else { unreachable!() };
            let (_, report) = native.tick(k, decode_all(frames.as_slice()));
            let Some(BoardRecord::Answer { digest: d, .. }) = reply(s, &rec) else { panic!("no answer") };
            assert_eq!(d, digest(&report), "tick {k}");
        };
        for k in 0..50 {
            answer(&mut s, &mut native, k);
        }
        let doubled = law.with_gain(2.0 * law.gain());
        let mut want = config;
        want.law.law = doubled;
        assert_eq!(native.retune(doubled), Ok(config_crc(&want)));
        assert_eq!(reply(&mut s, &HostRecord::retune(doubled)), Some(BoardRecord::Retuned { crc: config_crc(&want) }));
        // Non-finite: refused, and the board goes on with the doubled gain.
        let bad = law.with_gain(f32::INFINITY);
        let field = native.retune(bad).unwrap_err().field;
        assert_eq!(
            reply(&mut s, &HostRecord::retune(bad)),
            Some(BoardRecord::Refused { reason: Refusal::Config { field } })
        );
        assert_eq!(native.refused_retunes(), 1);
        // Damaged on the line: its CRC no longer matches.
        let damaged = HostRecord::Retune { law: law.with_gain(3.0), crc: crate::stream::law_crc(&law) };
        assert_eq!(reply(&mut s, &damaged), Some(BoardRecord::Refused { reason: Refusal::Malformed }));
        for k in 50..100 {
            answer(&mut s, &mut native, k);
        }
        assert_eq!(native.config().law.law, doubled);
    }

    #[test]
    fn bad_handshakes_are_refused() {
        let mut s = session();
        let config = board_config(LawKind::Velocity);
        let old = HostRecord::Hello { protocol: PROTOCOL_VERSION + 1, crc: config_crc(&config), config };
        assert_eq!(
            reply(&mut s, &old),
            Some(BoardRecord::Refused {
                reason: Refusal::Protocol { board: PROTOCOL_VERSION, host: PROTOCOL_VERSION + 1 }
            })
        );
        let mut bad = config;
        bad.law.period_s = -1.0;
        let r = reply(&mut s, &HostRecord::hello(bad));
        assert_eq!(
            r,
            Some(BoardRecord::Refused { reason: Refusal::Config { field: shared::control::Field::ControlRate } })
        );
        assert!(!s.running());
        // A configuration damaged on the line that still decodes: its CRC
        // no longer matches, and the board does not run it.
        let mut damaged = config;
        damaged.law.output.force_limit_n *= 2.0;
        let r =
            reply(&mut s, &HostRecord::Hello { protocol: PROTOCOL_VERSION, crc: config_crc(&config), config: damaged });
        assert_eq!(r, Some(BoardRecord::Refused { reason: Refusal::Malformed }));
        assert!(!s.running());
        // Garbage between delimiters.
        let mut d = Deframer::new();
        let junk = [0x31u8, 0x99, 0x12, 0x00];
        let (_, framed) = d.feed(&junk);
        let mut out = [0u8; RECORD_MAX];
        let Reply::Send(n) = s.handle(framed.unwrap(), &mut out) else { panic!() };
        assert_eq!(decode::<BoardRecord>(&mut out[..n]), Ok(BoardRecord::Refused { reason: Refusal::Malformed }));
    }
}
