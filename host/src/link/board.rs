//! A board that speaks `firmware::stream` over a byte stream, as a
//! [`Transport`]: [`BoardLink`] over a [`Port`] (QEMU's stdin and stdout:
//! [`super::qemu::Qemu`]; a tty: [`super::serial::Serial`]).
//!
//! The session: a lone `0x00` (ends whatever half record the line held),
//! `Hello { protocol, config }` with the design's `BoardConfig`, then
//! `Ready` (or `Refused`: the configuration is the user's to fix, exit 2;
//! any other reason is the board's, exit 3), waited for the larger of
//! `link.timeout_s` and 10 s (a cold start on a loaded machine is slow). Per tick, `Tick { tick, frames }`
//! with exactly the frames [`super::Framed`] passes (0 to 4), and the
//! `Answer` of that tick; `Stop` at the end.
//!
//! Timing rules, all here:
//! - **lockstep only**. A board image under QEMU runs on virtual time
//!   (`-icount shift=0`: 1 ns per instruction), not the wall clock, so a
//!   wall-clock deadline would measure the emulator; a serial line takes
//!   ~4 ms a tick at 115,200 Bd. `--pacing realtime` is refused (exit 2).
//! - **reliable port** (QEMU's pipes): no answer within `link.timeout_s` is
//!   a hung board (exit 3, QEMU killed); a record the host cannot read, or a
//!   refused tick, is the board's failure.
//! - **lossy port** (a serial line): bytes may be lost or damaged, and the
//!   COBS stream is back in step at the next delimiter. An answer that does
//!   not come within `link.serial_answer_timeout_s` (0.1 s) is a missing
//!   actuator frame that tick, and the run goes on; a record that does not
//!   decode is a corrupt one (the plant's receiver counts both); a tick
//!   record the board could not read (it answers `Refused`) gets no answer.
//!   A board silent for longer than `link.timeout_s` has failed (exit 3).

use std::time::{Duration, Instant};

use firmware::stream::{
    self, BoardRecord, Deframed as Record, Deframer, Frames, HostRecord, Refusal, PROTOCOL_VERSION, RECORD_MAX,
};
use firmware::BoardConfig;
use shared::channel::Frame;
use shared::control::LawParams;
use shared::wire::WIRE_MAX;

use super::{nanos, Cause, LinkError, LinkStats, Pacing, RetuneAck, Transport};
use crate::scenario::LinkTiming;

/// The board's core clock (STM32F405 at 168 MHz): what an instruction count
/// is turned into time and a share of the tick with, at one instruction per
/// cycle (the M4's best case; `docs/hil.md`).
pub const BOARD_CLOCK_HZ: f64 = 168e6;

/// What a board's build id starts with (`BoardRecord::Ready.build`).
pub const BUILD_PREFIX: &[u8] = b"mill-board";

/// A serial line's default speed.
pub const DEFAULT_BAUD: u32 = 115_200;

/// A byte stream to a board.
pub trait Port {
    /// Writes every byte.
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), LinkError>;

    /// Reads what has come, waiting until `deadline` at most; `Ok(0)`:
    /// nothing in time. A peer that ended is an error naming it.
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, LinkError>;

    /// The board in messages: `qemu-system-arm (pid N)`, `the board on /dev/ttyACM0`.
    fn who(&self) -> String;

    /// The process id of the board's emulator (0: none).
    fn pid(&self) -> u32 {
        0
    }

    /// Whether bytes can be lost or damaged on the way (a serial line).
    fn lossy(&self) -> bool;

    /// Resend the `Hello` this often until it is answered (a pty drops what
    /// is written before QEMU has seen it opened); `None`: send it once.
    fn hello_every(&self) -> Option<Duration> {
        None
    }

    /// After `Stop` (or on any failure): lets the board end within `grace`,
    /// then ends it; always reaps.
    fn close(&mut self, grace: Duration);
}

/// A record read from a board, or the bytes of one that did not decode.
enum Read {
    Record(BoardRecord),
    Garbage(Frame),
}

/// A board over a [`Port`], speaking `firmware::stream`.
pub struct BoardLink<P: Port> {
    port: P,
    name: &'static str,
    deframer: Deframer,
    buf: Box<[u8; 4096]>,
    /// `buf[pos..filled]`: bytes read, not yet fed to the deframer.
    pos: usize,
    filled: usize,
    out: [u8; RECORD_MAX],
    timeout: Duration,
    answer_timeout: Duration,
    sent: Option<(u64, Instant)>,
    last_answer: Option<Instant>,
    /// When the last answer came (lossy port: silence watch).
    heard: Instant,
    stats: LinkStats,
    done: bool,
}

impl<P: Port> BoardLink<P> {
    /// Greets the board on `port` with `config`, waits for `Ready`.
    pub fn start(
        port: P,
        name: &'static str,
        config: &BoardConfig,
        ticks: u64,
        timing: &LinkTiming,
    ) -> Result<Self, LinkError> {
        let n = ticks as usize;
        let mut link = Self {
            stats: LinkStats {
                board_instructions: Vec::with_capacity(n),
                board_handling: Vec::with_capacity(n),
                firmware_pid: port.pid(),
                ..LinkStats::default()
            },
            port,
            name,
            deframer: Deframer::new(),
            buf: Box::new([0; 4096]),
            pos: 0,
            filled: 0,
            out: [0; RECORD_MAX],
            timeout: Duration::from_secs_f64(timing.timeout_s),
            answer_timeout: Duration::from_secs_f64(timing.serial_answer_timeout_s),
            sent: None,
            last_answer: None,
            heard: Instant::now(),
            done: false,
        };
        if let Err(mut e) = link.handshake(config, Duration::from_secs_f64(timing.timeout_s.max(10.0))) {
            link.port.close(Duration::ZERO);
            link.done = true;
            if e.cause == Cause::Peer && !e.message.contains("Hello") {
                e.message.push_str(" (before it answered the Hello: is it a mill-board image?)");
            }
            return Err(e);
        }
        Ok(link)
    }

    /// The port.
    pub fn port(&self) -> &P {
        &self.port
    }

    fn send_record(&mut self, record: &HostRecord) -> Result<(), LinkError> {
        let n = stream::encode(record, &mut self.out).map_err(|e| LinkError::local(format!("record: {e}")))?;
        let bytes = self.out;
        self.port.write_all(&bytes[..n])
    }

    /// The next record, until `deadline` (`None`: none in time).
    fn next(&mut self, deadline: Instant) -> Result<Option<Read>, LinkError> {
        loop {
            while self.pos < self.filled {
                let (used, framed) = self.deframer.feed(&self.buf[self.pos..self.filled]);
                self.pos += used;
                match framed {
                    Some(Record::Record(bytes)) => {
                        let raw = Frame::new(&bytes[..bytes.len().min(WIRE_MAX)]);
                        return Ok(Some(match stream::decode::<BoardRecord>(bytes) {
                            Ok(r) => Read::Record(r),
                            Err(_) => Read::Garbage(raw),
                        }));
                    }
                    Some(Record::TooLong) => return Ok(Some(Read::Garbage(Frame::new(&[0xFF; 4])))),
                    None => {}
                }
            }
            self.pos = 0;
            self.filled = self.port.read(&mut self.buf[..], deadline)?;
            if self.filled == 0 {
                return Ok(None);
            }
        }
    }

    /// `Hello` until `Ready`, within `timeout`.
    fn handshake(&mut self, config: &BoardConfig, timeout: Duration) -> Result<(), LinkError> {
        let hello = HostRecord::hello(*config);
        let crc = stream::config_crc(config);
        let deadline = Instant::now() + timeout;
        let mut hellos = 0u32;
        'greet: loop {
            self.port.write_all(&[0])?;
            self.send_record(&hello)?;
            hellos += 1;
            let again = self.port.hello_every().map_or(deadline, |every| (Instant::now() + every).min(deadline));
            loop {
                match self.next(again)? {
                    Some(Read::Record(BoardRecord::Ready { protocol, build, crc: echoed })) => {
                        if !build.starts_with(BUILD_PREFIX) {
                            let who = self.port.who();
                            let hint = self.not_a_board_hint();
                            let ready = BoardRecord::Ready { protocol, build, crc: echoed };
                            return Err(LinkError::input(if is_echo(&hello, &ready) {
                                format!(
                                    "{who} sends back what the host writes: the line echoes (a terminal, a \
                                     loopback or a modem), it is not a board running mill-board; {hint}"
                                )
                            } else {
                                format!(
                                    "{who} answered as {:?}, not a mill-board image; {hint}",
                                    String::from_utf8_lossy(&build).trim_end_matches('\0')
                                )
                            }));
                        }
                        if protocol != PROTOCOL_VERSION {
                            return Err(LinkError::peer(format!(
                                "{} is mill-board of protocol {protocol}, the host speaks {PROTOCOL_VERSION}: rebuild the image",
                                self.port.who()
                            )));
                        }
                        if echoed == crc {
                            self.stats.config_crc = Some(echoed);
                            break 'greet;
                        }
                        // A Ready that is not this Hello's (damaged, or an
                        // earlier session's): greeted again.
                        if !self.port.lossy() {
                            return Err(LinkError::peer(format!(
                                "{} runs a configuration of CRC {echoed:08x}, not the {crc:08x} sent",
                                self.port.who()
                            )));
                        }
                        continue 'greet;
                    }
                    // A Hello damaged on a serial line: sent again.
                    Some(Read::Record(BoardRecord::Refused { reason: Refusal::Malformed | Refusal::TooLong }))
                        if self.port.lossy() => {}
                    Some(Read::Record(BoardRecord::Refused { reason })) => return Err(self.refused(config, reason)),
                    // What an earlier session left on the line.
                    Some(_) => {}
                    None if Instant::now() >= deadline => {
                        return Err(LinkError::peer(format!(
                            "{} did not answer the Hello within {:.0} s (is it a mill-board image?)",
                            self.port.who(),
                            timeout.as_secs_f64()
                        )));
                    }
                    None => continue 'greet,
                }
            }
        }
        // Every Hello that got through starts the same fresh session: their
        // answers are drained, so that none of them comes after the first tick.
        if hellos > 1 {
            while self.next(Instant::now() + Duration::from_millis(300))?.is_some() {}
        }
        self.heard = Instant::now();
        Ok(())
    }

    /// What to do about a peer that is not a mill-board image, by link
    /// kind: the image QEMU runs is `MILL_BOARD_IMAGE`'s; on a serial line
    /// the variable means nothing, the board's flash and `--device` do.
    fn not_a_board_hint(&self) -> &'static str {
        match self.name {
            "qemu" => "set MILL_BOARD_IMAGE to a mill-board image, or unset it",
            _ => "flash mill-board onto the board (docs/hil.md), or name the board's port with --device",
        }
    }

    /// The error of a refused `Hello`.
    fn refused(&self, config: &BoardConfig, reason: Refusal) -> LinkError {
        let who = self.port.who();
        match reason {
            Refusal::Config { field } => {
                // The board names the field; the host knows what the law allows.
                let allowed = firmware::board::VirtualBoard::new(*config)
                    .err()
                    .filter(|e| e.field == field)
                    .map_or(String::new(), |e| format!(": {}", e.allowed));
                LinkError::input(format!("{who} refused the configuration: {}{allowed}", crate::design::key(field)))
            }
            Refusal::Protocol { board, host } => LinkError::peer(format!(
                "{who} refused the handshake: it speaks protocol {board}, the host {host} (rebuild the image)"
            )),
            other => LinkError::peer(format!("{who} refused the handshake: {other:?}")),
        }
    }

    /// Ends the session once: `Stop`, then the port is closed.
    fn stop(&mut self) {
        if !self.done {
            self.done = true;
            let _ = self.send_record(&HostRecord::Stop);
            self.port.close(Duration::from_secs(2));
        }
    }

    /// Closes the port at once and returns the error to report.
    fn fail(&mut self, e: LinkError) -> LinkError {
        self.done = true;
        self.port.close(Duration::ZERO);
        e
    }
}

/// Whether `ready` is `hello` read back: the `Hello`'s bytes decode as a
/// `Ready` (both variant 0, the protocol first) on a line that echoes.
fn is_echo(hello: &HostRecord, ready: &BoardRecord) -> bool {
    match (postcard::to_allocvec(hello), postcard::to_allocvec(ready)) {
        (Ok(h), Ok(r)) => h.starts_with(&r),
        _ => false,
    }
}

/// Board links are lockstep only (module documentation).
pub fn check_pacing(pacing: Pacing) -> Result<(), LinkError> {
    if pacing == Pacing::Realtime {
        return Err(LinkError::input(
            "--pacing realtime needs --link ipc or uds: the board image under QEMU runs on virtual time \
             (-icount shift=0, 1 ns per instruction), not the wall clock, so wall-clock deadlines would \
             measure the emulator, not the board (its timing is its instruction count, in the summary's \
             board_instructions); a serial line is lockstep too (docs/hil.md)"
                .into(),
        ));
    }
    Ok(())
}

/// Instructions as time on the board's clock, ns.
pub fn board_ns(instructions: u32) -> u32 {
    (f64::from(instructions) * 1e9 / BOARD_CLOCK_HZ).round() as u32
}

impl<P: Port> Transport for BoardLink<P> {
    fn send(&mut self, tick: u64, frames: &[Frame]) -> Result<(), LinkError> {
        let entered = Instant::now();
        if let Some(last) = self.last_answer {
            self.stats.host_exec_ns.push(nanos(entered - last));
        }
        let record = HostRecord::Tick { tick, frames: Frames::from_slice(frames) };
        if let Err(e) = self.send_record(&record) {
            return Err(self.fail(e));
        }
        self.sent = Some((tick, Instant::now()));
        self.stats.ticks += 1;
        Ok(())
    }

    fn receive(&mut self, tick: u64) -> Result<Option<Frame>, LinkError> {
        let Some((_, sent)) = self.sent.filter(|(t, _)| *t == tick) else {
            return Err(LinkError::local(format!("tick {tick} received before it was sent")));
        };
        let lossy = self.port.lossy();
        let deadline = sent + if lossy { self.answer_timeout } else { self.timeout };
        loop {
            let got = match self.next(deadline) {
                Ok(g) => g,
                Err(e) => return Err(self.fail(e)),
            };
            match got {
                Some(Read::Record(BoardRecord::Answer { tick: t, frame, instructions, handling, .. })) if t == tick => {
                    let now = Instant::now();
                    self.stats.latency_ns.push(nanos(now - sent));
                    self.stats.board_instructions.push(instructions);
                    self.stats.board_handling.push(handling);
                    self.stats.firmware_exec_ns.push(board_ns(instructions));
                    self.last_answer = Some(now);
                    self.heard = now;
                    return Ok(Some(frame.0));
                }
                // An answer that came after its tick gave up on it (lossy).
                Some(Read::Record(BoardRecord::Answer { tick: t, .. })) if t < tick => self.stats.late_answers += 1,
                // Lossy: the tick record was damaged on the way, the board
                // could not read it: no answer this tick.
                Some(Read::Record(BoardRecord::Refused { .. })) if lossy => break,
                // Lossy: damaged on the way back: a corrupt frame.
                Some(Read::Garbage(raw)) if lossy => {
                    self.last_answer = Some(Instant::now());
                    return Ok(Some(raw));
                }
                Some(Read::Record(other)) if !lossy => {
                    let who = self.port.who();
                    return Err(self.fail(LinkError::peer(format!("{who} answered tick {tick} with {other:?}"))));
                }
                Some(Read::Garbage(_)) if !lossy => {
                    let who = self.port.who();
                    return Err(
                        self.fail(LinkError::peer(format!("{who} sent bytes that are not a record at tick {tick}")))
                    );
                }
                Some(_) => {}
                None if !lossy => {
                    let who = self.port.who();
                    return Err(self.fail(LinkError::peer(format!(
                        "{who} did not answer tick {tick} within {} s (hung or silent)",
                        self.timeout.as_secs_f64()
                    ))));
                }
                None => break,
            }
        }
        // Lossy and nothing usable: a missing actuator frame, unless the
        // board has been silent too long.
        let now = Instant::now();
        self.last_answer = Some(now);
        if now - self.heard > self.timeout {
            let who = self.port.who();
            return Err(self.fail(LinkError::peer(format!(
                "{who} silent for {:.1} s (no answer since before tick {tick})",
                (now - self.heard).as_secs_f64()
            ))));
        }
        Ok(None)
    }

    fn retune(&mut self, law: &LawParams) -> Result<RetuneAck, LinkError> {
        let record = HostRecord::retune(*law);
        let lossy = self.port.lossy();
        let deadline = Instant::now() + self.timeout;
        // On a lossy line a retune damaged either way is sent again: the
        // same law again keeps its state (`Law::retune`), so a repeat is harmless.
        'send: loop {
            if let Err(e) = self.send_record(&record) {
                return Err(self.fail(e));
            }
            let again = if lossy { (Instant::now() + self.answer_timeout).min(deadline) } else { deadline };
            loop {
                let got = match self.next(again) {
                    Ok(g) => g,
                    Err(e) => return Err(self.fail(e)),
                };
                match got {
                    Some(Read::Record(BoardRecord::Retuned { crc })) => return Ok(RetuneAck::Retuned { crc }),
                    Some(Read::Record(BoardRecord::Refused { reason: Refusal::Config { field } })) => {
                        return Ok(RetuneAck::Refused { field })
                    }
                    Some(Read::Record(BoardRecord::Refused { .. }) | Read::Garbage(_)) if lossy => continue 'send,
                    // A late answer of an earlier tick (lossy).
                    Some(Read::Record(BoardRecord::Answer { .. })) if lossy => {}
                    None if lossy && Instant::now() < deadline => continue 'send,
                    other => {
                        let who = self.port.who();
                        let what = other.map_or("nothing".to_owned(), |r| match r {
                            Read::Record(r) => format!("{r:?}"),
                            Read::Garbage(_) => "bytes that are not a record".to_owned(),
                        });
                        return Err(self.fail(LinkError::peer(format!("{who} answered a retune with {what}"))));
                    }
                }
            }
        }
    }

    fn close(&mut self) -> Result<Option<LinkStats>, LinkError> {
        self.stop();
        Ok(Some(std::mem::take(&mut self.stats)))
    }

    fn name(&self) -> &'static str {
        self.name
    }
}

impl<P: Port> Drop for BoardLink<P> {
    fn drop(&mut self) {
        if !self.done {
            self.done = true;
            self.port.close(Duration::ZERO);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use firmware::stream::{Reply, Session, BUILD_ID_LEN};

    /// A board of this process: `firmware::stream::Session` answering on a
    /// reliable port, with the build id it is given.
    struct Native {
        session: Session<fn() -> u32>,
        deframer: Deframer,
        answers: Vec<u8>,
        /// A line that echoes: what is written comes back, no board answers.
        echo: bool,
    }

    impl Native {
        fn new(build: &str) -> Self {
            let mut id = [0u8; BUILD_ID_LEN];
            id[..build.len()].copy_from_slice(build.as_bytes());
            Self { session: Session::new(|| 0, 0, id), deframer: Deframer::new(), answers: Vec::new(), echo: false }
        }
    }

    impl Port for Native {
        fn write_all(&mut self, mut bytes: &[u8]) -> Result<(), LinkError> {
            if self.echo {
                self.answers.extend_from_slice(bytes);
                return Ok(());
            }
            let mut out = [0u8; RECORD_MAX];
            while !bytes.is_empty() {
                let (used, framed) = self.deframer.feed(bytes);
                bytes = &bytes[used..];
                if let Some(framed) = framed {
                    if let Reply::Send(n) = self.session.handle(framed, &mut out) {
                        self.answers.extend_from_slice(&out[..n]);
                    }
                }
            }
            Ok(())
        }

        fn read(&mut self, buf: &mut [u8], _deadline: Instant) -> Result<usize, LinkError> {
            let n = buf.len().min(self.answers.len());
            buf[..n].copy_from_slice(&self.answers[..n]);
            self.answers.drain(..n);
            Ok(n)
        }

        fn who(&self) -> String {
            "the native board".into()
        }

        fn lossy(&self) -> bool {
            false
        }

        fn close(&mut self, _grace: Duration) {}
    }

    fn start_as(port: Native, kind: &'static str) -> Result<BoardLink<Native>, LinkError> {
        let config = firmware::fixture::board_config(shared::control::LawKind::Velocity);
        BoardLink::start(port, kind, &config, 10, &LinkTiming::default())
    }

    fn start(build: &str) -> Result<BoardLink<Native>, LinkError> {
        start_as(Native::new(build), "qemu")
    }

    #[test]
    fn a_board_of_the_right_build_is_greeted() {
        let mut link = start("mill-board 0.1.0").expect("handshake");
        let frame = firmware::fixture::link_frame(&firmware::fixture::sensor_frame(0, 1e-4));
        link.send(0, &[frame]).unwrap();
        assert!(link.receive(0).unwrap().is_some(), "answered");
    }

    /// A scheduled scenario (a gain retune, then a law file's law) over
    /// the board protocol against the native `Session` gives the trace of
    /// the board called in process, bit for bit, the switches in it.
    #[test]
    fn a_scheduled_run_is_the_same_over_the_board_protocol_as_in_process() {
        let dir = std::env::temp_dir().join(format!("mill-board-schedule-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let law = dir.join("law.toml");
        // A velocity-like law on the probe: a damped differentiator.
        std::fs::write(&law, "inputs = [\"y_m\"]\na = [[0.5]]\nb = [[1.0]]\nc = [[-0.5]]\nd = [[1.0]]\ngain = -2e8\n")
            .unwrap();
        let toml = format!(
            "[sim]\nduration_s = 0.3\n[controller]\nlaw = \"velocity\"\n\
             [[controller.schedule]]\nat_s = 0.1\ngain = 1e7\n\
             [[controller.schedule]]\nat_s = 0.2\nlaw_file = {:?}\n",
            law.display().to_string()
        );
        let mut sc = crate::scenario::Scenario::default();
        sc.apply_toml(&toml, "scheduled.toml").unwrap();
        let inproc = dir.join("inproc.csv");
        let direct = crate::sim::simulate_inproc(&sc, Some(&inproc)).unwrap();
        let model = crate::sim::build_model(&sc.plant).unwrap();
        let design = crate::design::design(&sc, &model).unwrap();
        let ticks = sc.periods(sc.duration_s);
        let board = BoardLink::start(Native::new("mill-board 0.1.0"), "native", &design.board, ticks, &sc.link)
            .expect("handshake");
        let link = Box::new(super::super::Framed::new(board, sc.fault.sensor, sc.fault.actuator));
        let lp = crate::sim::ClosedLoop::new(&sc, &model, design, link).unwrap();
        let native = crate::sim::run_loop(&sc, lp, None, None).unwrap();
        assert_eq!(native.digest, direct.digest);
        // The column names the law of each tick, as the board acknowledged it.
        let text = std::fs::read_to_string(&inproc).unwrap();
        let mut lines = text.lines();
        assert!(lines.next().unwrap().ends_with(",status,law_crc"));
        let crcs: Vec<(f64, u32)> = lines
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[0].parse().unwrap(), f[f.len() - 1].parse::<f64>().unwrap() as u32)
            })
            .collect();
        let mut switches: Vec<f64> = crcs.windows(2).filter(|w| w[0].1 != w[1].1).map(|w| w[1].0).collect();
        switches.iter_mut().for_each(|t| *t = (*t * 1e4).round() / 1e4);
        assert_eq!(switches, [0.1, 0.2], "a switch at each entry's first tick");
        let mut gained = design.board;
        gained.law.law = design.board.law.law.with_gain(1e7);
        assert_eq!(crcs[0].1, stream::config_crc(&design.board));
        assert_eq!(crcs[1000].1, stream::config_crc(&gained));
    }

    #[test]
    fn a_board_of_another_build_is_named_and_the_users_to_fix() {
        let e = match start("other-board 1.0") {
            Ok(_) => panic!("a board that is not mill-board was accepted"),
            Err(e) => e,
        };
        assert_eq!(e.cause, Cause::Input, "{}", e.message);
        assert!(
            e.message.contains("the native board answered as \"other-board 1.0\", not a mill-board image"),
            "{}",
            e.message
        );
        // Under QEMU the image run is MILL_BOARD_IMAGE's.
        assert!(e.message.contains("set MILL_BOARD_IMAGE"), "{}", e.message);
        // On a serial line the variable is irrelevant: the board's flash is.
        let e = start_as(Native::new("other-board 1.0"), "serial").err().expect("refused");
        assert!(!e.message.contains("MILL_BOARD_IMAGE") && e.message.contains("flash mill-board"), "{}", e.message);
    }

    #[test]
    fn a_line_that_echoes_is_named_as_such_with_the_hint_of_its_link_kind() {
        let echoing = || Native { echo: true, ..Native::new("") };
        let e = start_as(echoing(), "serial").err().expect("an echo was taken for a board");
        assert_eq!(e.cause, Cause::Input, "{}", e.message);
        assert!(e.message.contains("sends back what the host writes: the line echoes"), "{}", e.message);
        assert!(!e.message.contains("MILL_BOARD_IMAGE") && e.message.contains("--device"), "{}", e.message);
        let e = start_as(echoing(), "qemu").err().expect("an echo was taken for a board");
        assert!(e.message.contains("the line echoes") && e.message.contains("MILL_BOARD_IMAGE"), "{}", e.message);
    }
}
