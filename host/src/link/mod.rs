//! The link between the plant and the board, in two layers:
//!
//! - [`Link`]: what the closed loop talks to, in values. Send tick k's
//!   [`SensorFrame`](shared::wire::SensorFrame), wait for the answer, take
//!   tick k's [`ActuatorFrame`](shared::wire::ActuatorFrame) as the plant's
//!   receiver kept it (or none this tick). One trait for every place the
//!   board runs.
//! - [`Transport`]: what carries bytes to a board elsewhere (its own process
//!   over iceoryx2 or a Unix socket: [`process`]; the board image under
//!   QEMU: [`qemu`]; a board on a serial line: [`serial`]; the last two
//!   speak `firmware::stream` through [`board`]). One type per transport.
//!
//! [`Framed`] joins the two: codec, fault channels and the plant's receiver
//! in one place. A board in this process without faults needs no bytes:
//! [`inproc::Direct`] hands it the values (the codec is the identity on a
//! valid frame; `wire`'s round-trip tests and the fuzzers check it). With
//! faults it is [`Framed`] over [`inproc::Loopback`], like any transport.
//!
//! This file is the one place that knows the link kinds: [`KINDS`] (the
//! word, the help, what each takes of a [`LinkRequest`]) and
//! [`LinkChoice::open`] (how each is opened). Adding a transport is its own
//! file, its row and its arm here, and its test (`docs/link.md`, "Adding a
//! transport").

pub mod board;
mod contract;
mod framed;
pub mod inproc;
pub mod process;
pub mod qemu;
pub mod samples;
pub mod serial;
mod stats;

use std::path::PathBuf;

use ipc::WaitMode;

use crate::design::Design;
use crate::scenario::Scenario;

pub use contract::{cannot_retune, Cause, Link, LinkError, LinkFaults, RetuneAck, Transport};
pub use framed::Framed;
pub use process::{EndpointKind, FirmwareProcess, Outside, Pacing, ProcessOptions};
pub use samples::Samples;
pub use serial::SerialOptions;
pub(crate) use stats::nanos;
pub use stats::{percentile_us, sorted, LinkStats};

/// What a user asks of a link, whichever its kind: the command line's
/// flags, or a test's. Each kind takes what it needs into its own options
/// ([`LinkChoice`]) and refuses what it cannot do, before any resource is
/// made.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkRequest {
    /// How ticks are paced.
    pub pacing: Pacing,
    /// How both ends of a process link wait for a frame.
    pub wait: WaitMode,
    /// Pin host and firmware to CPUs 0 and 1.
    pub pin: bool,
    /// iceoryx2 prefix of a process link's resources.
    pub prefix: String,
    /// Run id of a process link (service namespace); generated when `None`.
    pub run_id: Option<String>,
    /// The tty of a serial link.
    pub device: Option<PathBuf>,
    /// Its speed.
    pub baud: u32,
}

impl Default for LinkRequest {
    fn default() -> Self {
        Self {
            pacing: Pacing::Lockstep,
            wait: WaitMode::Poll,
            pin: true,
            prefix: ipc::iceoryx::DEFAULT_PREFIX.to_string(),
            run_id: None,
            device: None,
            baud: board::DEFAULT_BAUD,
        }
    }
}

/// One kind of link: its `--link` word, its help, and what it takes of a
/// request.
pub struct Kind {
    /// The `--link` word.
    pub word: &'static str,
    /// One line of help.
    pub help: &'static str,
    choose: fn(&LinkRequest) -> Result<LinkChoice, LinkError>,
}

impl std::fmt::Debug for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.word)
    }
}

impl Kind {
    /// This kind's options from `request`, checked before any resource is made.
    pub fn choose(&self, request: &LinkRequest) -> Result<LinkChoice, LinkError> {
        if request.device.is_some() && self.word != "serial" {
            return Err(LinkError::input("--device is for --link serial".into()));
        }
        (self.choose)(request)
    }
}

/// Every kind of link, in the order `--help` lists them.
pub static KINDS: [Kind; 5] = [
    Kind {
        word: "inproc",
        help: "The plant and the firmware in one process, through the same frames",
        choose: |r| {
            if r.pacing == Pacing::Realtime {
                return Err(LinkError::input(
                    "--pacing realtime needs --link ipc or uds: in-process runs are lockstep".into(),
                ));
            }
            Ok(LinkChoice::Inproc)
        },
    },
    Kind {
        word: "ipc",
        help: "The firmware as its own process (`mill-firmware`), over iceoryx2",
        choose: |r| ProcessOptions::from_request(EndpointKind::Iceoryx2, r).map(LinkChoice::Process),
    },
    Kind {
        word: "uds",
        help: "The firmware as its own process, over a Unix domain socket",
        choose: |r| ProcessOptions::from_request(EndpointKind::Uds, r).map(LinkChoice::Process),
    },
    Kind {
        word: "qemu",
        help: "The board image `mill-board` under qemu-system-arm (Cortex-M4F), over its stdin and stdout",
        choose: |r| board::check_pacing(r.pacing).map(|()| LinkChoice::Qemu),
    },
    Kind {
        word: "serial",
        help: "A board on a serial line (--device, --baud), e.g. a real STM32F4 running mill-board",
        choose: |r| {
            board::check_pacing(r.pacing)?;
            let device = r
                .device
                .clone()
                .ok_or_else(|| LinkError::input("--link serial needs --device PATH (e.g. /dev/ttyACM0)".into()))?;
            Ok(LinkChoice::Serial(SerialOptions { device, baud: r.baud }))
        },
    },
];

/// The kind of `word`.
pub fn kind(word: &str) -> Option<&'static Kind> {
    KINDS.iter().find(|k| k.word == word)
}

/// A link kind with its own options: what a run is opened over.
#[derive(Clone, Debug, PartialEq)]
pub enum LinkChoice {
    /// The board in this process ([`inproc`]).
    Inproc,
    /// `mill-firmware` over iceoryx2 or a Unix socket ([`process`]).
    Process(ProcessOptions),
    /// The board image under QEMU ([`qemu`]).
    Qemu,
    /// A board on a serial line ([`serial`]).
    Serial(SerialOptions),
}

/// An opened link, and what its peer offers outside programs (a process
/// link over iceoryx2: the telemetry tap, the retune service): the run
/// publishes and polls on them, not the link.
pub struct Opened {
    /// The link.
    pub link: Box<dyn Link>,
    /// The telemetry publisher and the retune service, where there are.
    pub outside: Outside,
}

impl LinkChoice {
    /// Opens the link for one run of `sc` with the board of `design`: the
    /// peer started and greeted, its faults in place.
    pub fn open(&self, sc: &Scenario, design: &Design) -> Result<Opened, LinkError> {
        let (sensor, actuator) = (sc.fault.sensor, sc.fault.actuator);
        let ticks = sc.periods(sc.duration_s);
        let framed = |t| -> Box<dyn Link> { Box::new(Framed::new(t, sensor, actuator)) };
        let iceoryx2 = matches!(self, Self::Process(o) if o.endpoint == EndpointKind::Iceoryx2);
        if sc.controller.outside_retunes && !iceoryx2 {
            return Err(LinkError::input(
                "controller.retune = on: needs --link ipc (retunes from outside come over iceoryx2)".to_string(),
            ));
        }
        let none = Outside::default;
        Ok(match self {
            Self::Inproc => Opened { link: inproc::link(design, &sc.fault)?, outside: none() },
            Self::Process(o) => {
                let (process, outside) = FirmwareProcess::start(&design.board, sc, o)?;
                Opened { link: Box::new(Framed::new(process, sensor, actuator)), outside }
            }
            Self::Qemu => Opened { link: framed(qemu::start(&design.board, ticks, &sc.link)?), outside: none() },
            Self::Serial(o) => {
                let board = serial::start(o, &design.board, ticks, &sc.link)?;
                Opened { link: Box::new(Framed::new(board, sensor, actuator)), outside: none() }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_has_one_word_and_refuses_what_it_cannot_do() {
        let mut words: Vec<_> = KINDS.iter().map(|k| k.word).collect();
        words.sort_unstable();
        words.dedup();
        assert_eq!(words.len(), KINDS.len(), "one word per kind");
        let realtime = LinkRequest { pacing: Pacing::Realtime, ..LinkRequest::default() };
        for k in &KINDS {
            let takes_realtime = matches!(k.word, "ipc" | "uds");
            assert_eq!(k.choose(&realtime).is_ok(), takes_realtime, "{}: realtime", k.word);
            let device = LinkRequest { device: Some("/dev/null".into()), ..LinkRequest::default() };
            assert_eq!(k.choose(&device).is_ok(), k.word == "serial", "{}: --device", k.word);
            assert!(kind(k.word).is_some_and(|found| std::ptr::eq(found, k)));
        }
        let e = kind("serial").unwrap().choose(&LinkRequest::default()).unwrap_err();
        assert_eq!(e.cause, Cause::Input, "{e:?}");
    }
}
