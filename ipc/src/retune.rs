//! Retunes from outside a running loop: requests on `mill/<run>/retune`,
//! acknowledgements on `mill/<run>/retune-ack`, both publish-subscribe.
//! The payloads are `#[repr(C)]` under the type names `MillRetune` and
//! `MillRetuneAck`, so that the Python client (`examples/retune.py`) writes
//! and reads them as they are. The host polls the requests at each tick
//! boundary and never waits for one (`docs/control.md`, "Switching and
//! retuning").

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::iceoryx::Iceoryx2Endpoint;

/// Most states of a law in a request (the board's capacity).
pub const STATES: usize = 16;
/// Most inputs.
pub const INPUTS: usize = 4;
/// Most second-order sections.
pub const SECTIONS: usize = 8;

/// [`Retune::kind`]: the running law's gain becomes [`Retune::gain`].
pub const KIND_GAIN: u32 = 0;
/// [`Retune::kind`]: a state space of order [`Retune::order`].
pub const KIND_STATE_SPACE: u32 = 1;
/// [`Retune::kind`]: [`Retune::sections`] second-order sections.
pub const KIND_SECTIONS: u32 = 2;

/// A retune request: a gain, or a law as data (the keys of a law file).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("MillRetune")]
pub struct Retune {
    /// The client's number for it, echoed in the acknowledgement.
    pub seq: u64,
    /// [`KIND_GAIN`], [`KIND_STATE_SPACE`] or [`KIND_SECTIONS`].
    pub kind: u32,
    /// States of a state space.
    pub order: u32,
    /// Inputs in use (`inputs[..n_inputs]`).
    pub n_inputs: u32,
    /// Sections in use.
    pub sections: u32,
    /// The inputs by number: 0 y_m, 1 ydd_m_s2, 2 x_m, 3 xdd_m_s2.
    pub inputs: [u32; INPUTS],
    /// The gain (of the running law, or of the new one).
    pub gain: f64,
    /// A, row-major, `order × order` in use.
    pub a: [f64; STATES * STATES],
    /// B, row-major, `order × n_inputs` in use.
    pub b: [f64; STATES * INPUTS],
    /// C, `order` in use.
    pub c: [f64; STATES],
    /// D, `n_inputs` in use.
    pub d: [f64; INPUTS],
    /// Sections, scipy's layout [b0, b1, b2, a0, a1, a2], `sections` in use.
    pub sos: [[f64; 6]; SECTIONS],
}

/// The answer to a request.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("MillRetuneAck")]
pub struct RetuneAck {
    /// The request's [`Retune::seq`].
    pub seq: u64,
    /// The first tick that runs the new law (accepted), else the tick it
    /// was refused at.
    pub tick: u64,
    /// The CRC of the configuration the board now runs (`config_crc`).
    pub crc: u32,
    /// 1 accepted, 0 refused (the running law goes on).
    pub accepted: u32,
    /// Retunes refused in this run so far, this one included.
    pub refused: u32,
    /// Reserved (keeps the layout 8-byte aligned).
    pub _reserved: u32,
    /// Why it was refused, as one line of ASCII (zero-padded).
    pub reason: [u8; 120],
}

impl RetuneAck {
    /// The answer to request `seq` at `tick`, the board on configuration
    /// `crc`: refused until marked accepted.
    pub fn new(seq: u64, tick: u64, crc: u32) -> Self {
        Self { seq, tick, crc, accepted: 0, refused: 0, _reserved: 0, reason: [0; 120] }
    }
}

/// The run's end of the two services.
pub struct RetuneService {
    requests: Subscriber<ipc::Service, Retune, ()>,
    acks: Publisher<ipc::Service, RetuneAck, ()>,
}

impl RetuneService {
    /// Opens (or creates) `mill/<run_id>/retune` and `…/retune-ack` on the
    /// endpoint's node.
    pub fn open(ep: &Iceoryx2Endpoint, run_id: &str) -> Result<Self, String> {
        let service = |name: String| ServiceName::new(&name).map_err(|e| format!("{name}: {e:?}"));
        let requests = ep
            .node()
            .service_builder(&service(format!("mill/{run_id}/retune"))?)
            .publish_subscribe::<Retune>()
            .open_or_create()
            .map_err(|e| format!("iceoryx2: retune service: {e:?}"))?
            .subscriber_builder()
            .create()
            .map_err(|e| format!("iceoryx2: retune subscriber: {e:?}"))?;
        let acks = ep
            .node()
            .service_builder(&service(format!("mill/{run_id}/retune-ack"))?)
            .publish_subscribe::<RetuneAck>()
            .open_or_create()
            .map_err(|e| format!("iceoryx2: retune-ack service: {e:?}"))?
            .publisher_builder()
            .create()
            .map_err(|e| format!("iceoryx2: retune-ack publisher: {e:?}"))?;
        Ok(Self { requests, acks })
    }

    /// The next request that arrived, if any (never waits).
    pub fn poll(&self) -> Option<Retune> {
        self.requests.receive().ok().flatten().map(|s| *s.payload())
    }

    /// Sends an acknowledgement; a full queue or a failed loan drops it.
    pub fn answer(&self, ack: &RetuneAck) {
        if let Ok(s) = self.acks.loan_uninit() {
            let _ = s.write_payload(*ack).send();
        }
    }
}

/// `text` as an acknowledgement's reason (cut at 119 bytes, ASCII kept).
pub fn reason(text: &str) -> [u8; 120] {
    let mut out = [0u8; 120];
    for (o, b) in out.iter_mut().take(119).zip(text.bytes().filter(u8::is_ascii)) {
        *o = b;
    }
    out
}
