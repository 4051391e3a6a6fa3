//! The inter-process transport over iceoryx2 shared memory, used by both
//! ends: `mill-host` (the plant) and `mill-firmware` (the board).
//!
//! Per run, under the iceoryx2 prefix of the run (default `mill_`; tests use
//! their own so that parallel runs never meet), the services are
//!
//! | service | pattern | direction | payload |
//! |---|---|---|---|
//! | `mill/<run>/sensor` | blackboard, key 0 | host → firmware | [`WireSample`]: a tick and the sensor frames that arrived in it |
//! | `mill/<run>/actuator` | blackboard, key 0 | firmware → host | [`WireSample`]: a tick and the actuator frame |
//! | `mill/<run>/sensor-event`, `mill/<run>/actuator-event` | event | paired with the above | wake-ups for the event wait |
//! | `mill/<run>/telemetry` | publish-subscribe | host → outside taps | [`Telemetry`](crate::telemetry::Telemetry), `#[repr(C)]`, type name `MillTelemetry` |
//!
//! The frames go through blackboards, not publish-subscribe: a blackboard
//! entry is updated in place by a lock-free single-writer store, while every
//! publish-subscribe send of iceoryx2 0.10 allocates (an `Arc` per loaned
//! sample), and a control tick must not allocate. One frame is in flight each
//! way per tick, so the latest value is all the protocol needs: a reader sees
//! a frame when the entry's generation changes; a frame overwritten before it
//! was read (the reader fell behind in real time) is an overrun, which the
//! host counts. The CRC of every frame would catch a torn read.
//!
//! A sample is one envelope (see the crate's documentation).
//!
//! Two wait modes: busy-polling (default, dedicated cores) and event-based
//! (shared machines): the writer notifies the paired event service after each
//! update, the reader blocks on it.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::reader::{BlackboardValue, EntryHandle, Reader};
use iceoryx2::port::writer::{EntryHandleMut, Writer};
use iceoryx2::prelude::*;
use shared::channel::{Frame, BUNDLE_MAX};
use shared::wire::WIRE_MAX;

use crate::{Delivery, Endpoint, EnvelopeKind, WaitMode, HYBRID_SPIN};

/// One tick's envelope as a shared-memory sample.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("MillWireBundle")]
pub struct WireSample {
    /// The tick.
    pub tick: u64,
    /// [`EnvelopeKind`] as a number.
    pub kind: u32,
    /// Frames used.
    pub count: u32,
    /// Bytes used of each frame.
    pub lens: [u32; BUNDLE_MAX],
    /// The encoded frames (postcard + CRC-32).
    pub bytes: [[u8; WIRE_MAX]; BUNDLE_MAX],
}

/// Which end of the link.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The plant: publishes sensor frames, receives actuator frames.
    Host,
    /// The board: the other way round.
    Firmware,
}

/// Default iceoryx2 prefix of the simulator's resources.
pub const DEFAULT_PREFIX: &str = "mill_";

/// The iceoryx2 configuration with the run's prefix.
pub fn config(prefix: &str) -> Result<Config, String> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| format!("iceoryx2 prefix {prefix:?} is not a file name: {e:?}"))?;
    Ok(config)
}

/// Removes the resources of dead nodes under the prefix (a run killed
/// earlier); returns how many nodes were cleaned.
pub fn cleanup_dead_nodes(config: &Config) -> usize {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Whether a run with this id is live under the configuration's prefix (its
/// sensor blackboard exists after the dead nodes were cleaned).
pub fn run_in_use(config: &Config, run_id: &str) -> bool {
    service_name(run_id, "sensor")
        .is_ok_and(|name| ipc::Service::does_exist(&name, config, MessagingPattern::Blackboard).unwrap_or(false))
}

/// Quiet iceoryx2's log (it warns about the missing config file).
pub fn quiet() {
    set_log_level(LogLevel::Error);
}

fn service_name(run_id: &str, leaf: &str) -> Result<ServiceName, String> {
    let name = format!("mill/{run_id}/{leaf}");
    ServiceName::new(&name).map_err(|e| format!("service name {name:?}: {e:?}"))
}

/// The key of the one entry of each frame blackboard.
const FRAME_KEY: u64 = 0;

/// One end of the link: a writer on its outgoing frame blackboard, a reader
/// on the incoming one, with the paired notifier and listener.
pub struct Iceoryx2Endpoint {
    // Entry handles before their ports: fields drop in order.
    outgoing: EntryHandleMut<ipc::Service, u64, WireSample>,
    incoming: EntryHandle<ipc::Service, u64, WireSample>,
    last_seen: Option<BlackboardValue<WireSample>>,
    _writer: Writer<ipc::Service, u64>,
    _reader: Reader<ipc::Service, u64>,
    notifier: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
    wait: WaitMode,
    node: Node<ipc::Service>,
}

impl Iceoryx2Endpoint {
    /// The host creates the run's services, the firmware opens them; then
    /// each opens this end's ports.
    pub fn open(config: &Config, run_id: &str, role: Role, wait: WaitMode) -> Result<Self, String> {
        let e = |what: &str| {
            let what = what.to_string();
            move |err: &dyn core::fmt::Debug| format!("iceoryx2: {what}: {err:?}")
        };
        let node_name = match role {
            Role::Host => "mill-host",
            Role::Firmware => "mill-firmware",
        };
        let node = NodeBuilder::new()
            .name(&NodeName::new(node_name).map_err(|x| e("node name")(&x))?)
            .config(config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|x| e("node")(&x))?;
        let empty =
            WireSample { tick: 0, kind: 0, count: 0, lens: [0; BUNDLE_MAX], bytes: [[0; WIRE_MAX]; BUNDLE_MAX] };
        let board = |leaf: &str| {
            let name = service_name(run_id, leaf)?;
            let builder = node.service_builder(&name);
            match role {
                Role::Host => builder
                    .blackboard_creator::<u64>()
                    .add::<WireSample>(FRAME_KEY, empty)
                    .create()
                    .map_err(|x| e(leaf)(&x)),
                Role::Firmware => builder.blackboard_opener::<u64>().open().map_err(|x| e(leaf)(&x)),
            }
        };
        let (sensor, actuator) = (board("sensor")?, board("actuator")?);
        let event = |leaf: &str| {
            node.service_builder(&service_name(run_id, leaf)?).event().open_or_create().map_err(|x| e(leaf)(&x))
        };
        let (out_board, in_board, out_leaf, in_leaf) = match role {
            Role::Host => (&sensor, &actuator, "sensor", "actuator"),
            Role::Firmware => (&actuator, &sensor, "actuator", "sensor"),
        };
        let writer = out_board.writer_builder().create().map_err(|x| e("writer")(&x))?;
        let reader = in_board.reader_builder().create().map_err(|x| e("reader")(&x))?;
        let outgoing = writer.entry::<WireSample>(&FRAME_KEY).map_err(|x| e("writer entry")(&x))?;
        let incoming = reader.entry::<WireSample>(&FRAME_KEY).map_err(|x| e("reader entry")(&x))?;
        let notifier =
            event(&format!("{out_leaf}-event"))?.notifier_builder().create().map_err(|x| e("notifier")(&x))?;
        let listener =
            event(&format!("{in_leaf}-event"))?.listener_builder().create().map_err(|x| e("listener")(&x))?;
        Ok(Self {
            outgoing,
            incoming,
            last_seen: None,
            _writer: writer,
            _reader: reader,
            notifier,
            listener,
            wait,
            node,
        })
    }

    /// The node (its config names the prefix).
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// Writes one tick's envelope (and wakes the peer in event mode).
    fn write(&self, tick: u64, kind: EnvelopeKind, frames: &[Frame]) -> Result<(), String> {
        let mut sample = WireSample {
            tick,
            kind: kind as u32,
            count: frames.len().min(BUNDLE_MAX) as u32,
            lens: [0; BUNDLE_MAX],
            bytes: [[0; WIRE_MAX]; BUNDLE_MAX],
        };
        for (i, f) in frames.iter().take(BUNDLE_MAX).enumerate() {
            let b = f.bytes();
            sample.lens[i] = b.len() as u32;
            sample.bytes[i][..b.len()].copy_from_slice(b);
        }
        self.outgoing.update_with_copy(sample);
        if self.wait != WaitMode::Poll {
            self.notifier.notify().map_err(|x| format!("iceoryx2: notify: {x:?}"))?;
        }
        Ok(())
    }

    /// The incoming envelope into `out`, if it changed since the last call.
    pub fn try_recv(&mut self, out: &mut Delivery) -> Result<bool, String> {
        if let Some(last) = &self.last_seen {
            if self.incoming.is_up_to_date(last) {
                return Ok(false);
            }
        }
        let value = self.incoming.get();
        let kind = match EnvelopeKind::from_number(value.kind) {
            Some(kind) => kind,
            // The entry's initial value (kind 0) is not an envelope.
            None => {
                self.last_seen = Some(value);
                return Ok(false);
            }
        };
        out.tick = value.tick;
        out.kind = kind;
        out.frames.clear();
        for i in 0..(value.count as usize).min(BUNDLE_MAX) {
            let n = (value.lens[i] as usize).min(WIRE_MAX);
            let _ = out.frames.push(Frame::new(&value.bytes[i][..n]));
        }
        self.last_seen = Some(value);
        Ok(true)
    }

    /// Waits for the next envelope until `deadline`; `false` when it passed.
    fn wait_until(&mut self, out: &mut Delivery, deadline: Instant) -> Result<bool, String> {
        let spin_until = match self.wait {
            WaitMode::Poll => deadline,
            WaitMode::Event => Instant::now(),
            WaitMode::Hybrid => deadline.min(Instant::now() + HYBRID_SPIN),
        };
        loop {
            if self.try_recv(out)? {
                return Ok(true);
            }
            if self.wait == WaitMode::Poll || Instant::now() < spin_until {
                // Reading the clock costs ~20 ns; check it every 64 polls.
                for _ in 0..64 {
                    if self.try_recv(out)? {
                        return Ok(true);
                    }
                    core::hint::spin_loop();
                }
                if Instant::now() >= deadline {
                    return Ok(false);
                }
            } else {
                let now = Instant::now();
                if now >= deadline {
                    return Ok(false);
                }
                let slice = (deadline - now).min(Duration::from_millis(5));
                match self.listener.timed_wait(|_| {}, slice) {
                    // A signal (Ctrl-C, a stop and continue, a debugger)
                    // interrupts the wait: wait again; the loop's own
                    // check of the interrupt flag decides whether to stop.
                    Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                    Err(x) => return Err(format!("iceoryx2: wait: {x:?}")),
                }
            }
        }
    }
}

impl Endpoint for Iceoryx2Endpoint {
    fn send(&mut self, tick: u64, kind: EnvelopeKind, frames: &[Frame]) -> Result<(), String> {
        self.write(tick, kind, frames)
    }
    fn recv_until(&mut self, out: &mut Delivery, deadline: Instant) -> Result<bool, String> {
        self.wait_until(out, deadline)
    }
}
