//! The live view of a run (`--live`): the trace's channels
//! ([`super::recording::layout`], the MCAP trace's topics and schemas)
//! served over the Foxglove WebSocket protocol (the `foxglove` crate's
//! server: subprotocol `foxglove.sdk.v1`, the SDK's name for
//! `foxglove.websocket.v1`) while the run goes on, and the running
//! law's gain as a WebSocket parameter whose change is a retune.
//!
//! The loop never waits for the view. It hands every
//! [`LIVE_RATE_HZ`]-th-of-a-second row ([`LiveFeed`], a [`RowObserver`]) to
//! the live thread through a bounded queue with `try_send`: a full queue
//! drops the sample and counts it. Nothing is encoded on the loop's side;
//! the live thread encodes the messages (ROS 2 CDR, as the MCAP trace) and
//! runs the WebSocket server on its own single-threaded tokio runtime, so
//! its CPU time is the view's whole cost ([`LiveReport::cpu_s`]).
//!
//! A `setParameters` of the gain is checked on the live thread (a known
//! name, a finite number within the key's range) and only then queued as
//! an [`ipc::retune::Retune`] for the loop, which takes it at the next
//! tick boundary through the path a retune from outside takes
//! (`ClosedLoop::outside_retunes`: `host::lti::outside_law`, the board's
//! acknowledgement, the trace's `law_crc` column). Its answer goes back to
//! the viewer as a `parameterValues` reply and a status line naming the
//! tick.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::AtomicUsize;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc::{self, Receiver, SyncSender, TryRecvError, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use foxglove::websocket::{
    AnyClient, GetParametersResponder, Parameter, ParameterHandler, ParameterValue, SetParametersResponder, Status,
};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use ipc::retune::{Retune, RetuneAck, INPUTS, KIND_GAIN, SECTIONS, STATES};
use shared::control::LawParams;
use shared::plant::State;

use super::closed_loop::{RetuneSource, TraceRow};
use super::run::RowObserver;
use super::RunError;
use crate::output::McapLayout;
use crate::scenario::{InputError, Kind, Scenario, KEYS};

/// The rate of the live view's samples, in simulated time (every 20th tick
/// at the default 10 kHz): the smallest round rate above twice the
/// vertical mode's 179.7 Hz (`docs/model.md` §3.3), so that a plot of y
/// shows the chatter's own frequency, not an alias of it (at 200 Hz it
/// would look like 20 Hz). The trace keeps every tick.
pub const LIVE_RATE_HZ: f64 = 500.0;

/// The queue between the loop and the live thread, in samples: about 1 s
/// at [`LIVE_RATE_HZ`], fifty of the live thread's 20 ms polls.
pub const QUEUE_SAMPLES: usize = 512;

/// The address `--live` serves on when it names none (Foxglove's default port).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// How often the live thread drains the queue and the acknowledgements.
const POLL: Duration = Duration::from_millis(20);

/// `--live ADDR` as given: a loopback address and a port (0: any free one).
pub fn parse_addr(text: &str) -> Result<SocketAddr, InputError> {
    let addr: SocketAddr = text.parse().map_err(|_| {
        InputError(format!("--live {text}: not an address: give HOST:PORT, e.g. {DEFAULT_ADDR} (port 0: any free one)"))
    })?;
    if !addr.ip().is_loopback() {
        return Err(InputError(format!(
            "--live {text}: the live view takes retunes, so it listens on loopback only (127.0.0.1 or [::1]); forward the port (ssh -L) to view it from elsewhere"
        )));
    }
    Ok(addr)
}

/// The live parameter of a law: the scenario key of its gain, and the
/// key's range.
#[derive(Clone, Debug, PartialEq)]
pub struct GainParameter {
    /// The key (`controller.velocity_gain_n_s_m`).
    pub name: &'static str,
    /// The key's bounds, both included.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
}

impl GainParameter {
    /// The parameter of `law` (none for no law: it has no gain).
    pub fn of(law: &LawParams) -> Option<Self> {
        let name = match law {
            LawParams::Off => return None,
            LawParams::Velocity(_) => "controller.velocity_gain_n_s_m",
            LawParams::DelayedDisplacement(_) => "controller.delay_gain_n_m",
            LawParams::Lti(_) => "controller.lti.gain",
        };
        match KEYS.iter().find(|k| k.name == name)?.kind {
            Kind::Real { min, max, .. } => Some(Self { name, min, max }),
            _ => None,
        }
    }

    /// The gain a viewer's value asks for, or why it is refused.
    pub fn check(&self, value: Option<&ParameterValue>) -> Result<f64, String> {
        let v = match value {
            Some(ParameterValue::Float64(v)) => *v,
            Some(ParameterValue::Integer(i)) => *i as f64,
            _ => return Err(format!("{}: must be a number", self.name)),
        };
        if !v.is_finite() {
            return Err(format!("{} = {v}: must be finite", self.name));
        }
        if !(self.min..=self.max).contains(&v) {
            return Err(format!("{} = {v:e}: must be in [{:e}, {:e}]", self.name, self.min, self.max));
        }
        Ok(v)
    }
}

/// A retune of the running law's gain (the other fields unused).
fn gain_retune(seq: u64, gain: f64) -> Retune {
    Retune {
        seq,
        kind: KIND_GAIN,
        order: 0,
        n_inputs: 0,
        sections: 0,
        inputs: [0; INPUTS],
        gain,
        a: [0.0; STATES * STATES],
        b: [0.0; STATES * INPUTS],
        c: [0.0; STATES],
        d: [0.0; INPUTS],
        sos: [[0.0; 6]; SECTIONS],
    }
}

/// One sample for the view: a row's trace values, `law_crc` last.
type Sample = [f64; 12];

/// What the live view did, at the end of the run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LiveReport {
    /// Samples handed to the live thread (each one message per channel).
    pub served: u64,
    /// Samples dropped because the queue was full.
    pub dropped: u64,
    /// CPU time of the live thread (encoding, the server, its clients), s.
    pub cpu_s: f64,
}

/// The loop's end of the view: a [`RowObserver`] that queues every
/// `every`-th row, never waiting.
pub struct LiveFeed {
    samples: SyncSender<Sample>,
    every: u64,
    served: u64,
    dropped: u64,
}

impl RowObserver for LiveFeed {
    fn observe(&mut self, k: u64, row: &TraceRow, _after: &State) -> Result<(), RunError> {
        if k.is_multiple_of(self.every) {
            let values = row.values();
            let sample: Sample = std::array::from_fn(|i| values.get(i).copied().unwrap_or(f64::from(row.law_crc)));
            match self.samples.try_send(sample) {
                Ok(()) => self.served += 1,
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => self.dropped += 1,
            }
        }
        Ok(())
    }
}

/// The loop's end of the live parameter: gain retunes the live thread
/// checked, and their acknowledgements back.
pub struct LiveRetunes {
    requests: Receiver<Retune>,
    /// Requests queued and not yet taken: one load a tick when none is
    /// (an empty channel's `try_recv` took 13–22 ns a tick, measured).
    waiting: Arc<AtomicUsize>,
    acks: SyncSender<RetuneAck>,
}

impl RetuneSource for LiveRetunes {
    fn poll(&self) -> Option<Retune> {
        if self.waiting.load(Relaxed) == 0 {
            return None;
        }
        let request = self.requests.try_recv().ok()?;
        self.waiting.fetch_sub(1, Relaxed);
        Some(request)
    }

    fn answer(&self, ack: &RetuneAck) {
        // At most `QUEUE_SAMPLES` retunes wait (the live thread takes one
        // request at a time): never full, and never waited for.
        let _ = self.acks.try_send(*ack);
    }
}

/// The live thread's parameter state: the gain now, the requests waiting
/// for the loop's answer.
struct Parameters {
    gain: Option<GainParameter>,
    value: f64,
    next_seq: u64,
    pending: HashMap<u64, (SetParametersResponder, AnyClient, f64)>,
}

struct Handler {
    state: Arc<Mutex<Parameters>>,
    requests: SyncSender<Retune>,
    waiting: Arc<AtomicUsize>,
}

impl Handler {
    fn current(p: &Parameters) -> Vec<Parameter> {
        p.gain.iter().map(|g| Parameter::float64(g.name, p.value)).collect()
    }
}

impl ParameterHandler for Handler {
    fn get(&self, _client: AnyClient, names: Vec<String>, _id: Option<String>, responder: GetParametersResponder) {
        let p = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let all = Self::current(&p);
        responder.respond(all.into_iter().filter(|q| names.is_empty() || names.contains(&q.name)).collect());
    }

    fn set(
        &self,
        client: AnyClient,
        parameters: Vec<Parameter>,
        _id: Option<String>,
        responder: SetParametersResponder,
    ) {
        let mut p = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let mut asked = None;
        for q in parameters {
            let verdict = match &p.gain {
                Some(g) if q.name == g.name => g.check(q.value.as_ref()),
                Some(g) => Err(format!("{}: unknown parameter: this run's is {}", q.name, g.name)),
                None => Err(format!("{}: unknown parameter: the running law is off and has none", q.name)),
            };
            match verdict {
                Ok(v) => asked = Some(v),
                Err(why) => client.send_error(format!("refused: {why}; the running law goes on")),
            }
        }
        let Some(gain) = asked else { return responder.respond(Self::current(&p)) };
        let seq = p.next_seq;
        match self.requests.try_send(gain_retune(seq, gain)) {
            Ok(()) => {
                self.waiting.fetch_add(1, Relaxed);
                p.next_seq += 1;
                p.pending.insert(seq, (responder, client, gain));
            }
            Err(_) => {
                client.send_error("refused: retunes are still waiting for the loop; try again".to_string());
                responder.respond(Self::current(&p));
            }
        }
    }
}

/// The view's server, on its own thread.
pub struct LiveServer {
    addr: SocketAddr,
    rate_hz: f64,
    thread: JoinHandle<f64>,
    feed: LiveFeed,
    retunes: Option<LiveRetunes>,
}

impl LiveServer {
    /// Starts serving the channels of a run of `sc` whose law starts as
    /// `law` on `addr`; returns once it listens (the address it bound), or
    /// why it cannot.
    pub fn start(sc: &Scenario, law: &LawParams, addr: SocketAddr) -> Result<Self, InputError> {
        let every = ((sc.plant.control_rate_hz / LIVE_RATE_HZ).round() as u64).max(1);
        let (samples_tx, samples_rx) = mpsc::sync_channel(QUEUE_SAMPLES);
        let (requests_tx, requests_rx) = mpsc::sync_channel(QUEUE_SAMPLES);
        let (acks_tx, acks_rx) = mpsc::sync_channel(QUEUE_SAMPLES);
        let (bound_tx, bound_rx) = mpsc::channel();
        let gain = GainParameter::of(law);
        let state = Arc::new(Mutex::new(Parameters {
            gain,
            value: f64::from(law.gain()),
            next_seq: 0,
            pending: HashMap::new(),
        }));
        let waiting = Arc::new(AtomicUsize::new(0));
        let handler = Handler { state: state.clone(), requests: requests_tx, waiting: waiting.clone() };
        let thread = std::thread::Builder::new()
            .name("mill-live".into())
            .spawn(move || serve(addr, handler, state, samples_rx, acks_rx, bound_tx))
            .map_err(|e| InputError(format!("--live: cannot start its thread: {e}")))?;
        let addr = bound_rx.recv().map_err(|_| InputError("--live: its thread ended before it listened".into()))??;
        Ok(Self {
            addr,
            rate_hz: sc.plant.control_rate_hz / every as f64,
            thread,
            feed: LiveFeed { samples: samples_tx, every, served: 0, dropped: 0 },
            retunes: Some(LiveRetunes { requests: requests_rx, waiting, acks: acks_tx }),
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Rows between two samples of the view.
    pub fn every(&self) -> u64 {
        self.feed.every
    }

    /// The view's rate in simulated time, Hz (the control rate over [`Self::every`]).
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// The loop's end of the live parameter (once).
    pub fn take_retunes(&mut self) -> Option<LiveRetunes> {
        self.retunes.take()
    }

    /// The loop's end of the samples.
    pub fn feed(&mut self) -> &mut LiveFeed {
        &mut self.feed
    }

    /// Stops serving once the queue is drained; what the view did.
    pub fn finish(self) -> LiveReport {
        let Self { feed, thread, retunes, .. } = self;
        let (served, dropped) = (feed.served, feed.dropped);
        // The queue's sender gone: the live thread drains it and ends.
        drop((feed, retunes));
        let cpu_s = thread.join().unwrap_or(f64::NAN);
        LiveReport { served, dropped, cpu_s }
    }
}

/// The channels of `layout` in `ctx`, with their `ros2msg` schemas.
fn channels(ctx: &Arc<Context>, layout: &McapLayout, columns: &[&str]) -> Result<Vec<Arc<RawChannel>>, String> {
    layout
        .channels
        .iter()
        .map(|c| {
            let schema = Schema::new(c.schema, "ros2msg", c.schema_text(columns).into_bytes());
            ChannelBuilder::new(c.topic)
                .context(ctx)
                .message_encoding("cdr")
                .schema(schema)
                .build_raw()
                .map_err(|e| format!("{}: {e}", c.topic))
        })
        .collect()
}

/// The CPU time of the calling thread, s.
fn thread_cpu_s() -> f64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid timespec to fill; the clock exists on Linux.
    if unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) } != 0 {
        return f64::NAN;
    }
    t.tv_sec as f64 + 1e-9 * t.tv_nsec as f64
}

/// The live thread: the server on a single-threaded runtime, the queue
/// drained and encoded every [`POLL`], the loop's answers relayed; ends
/// when the loop's end is dropped. Returns its CPU time.
fn serve(
    addr: SocketAddr,
    handler: Handler,
    state: Arc<Mutex<Parameters>>,
    samples: Receiver<Sample>,
    acks: Receiver<RetuneAck>,
    bound: mpsc::Sender<Result<SocketAddr, InputError>>,
) -> f64 {
    let runtime = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            let _ = bound.send(Err(InputError(format!("--live: cannot start its runtime: {e}"))));
            return thread_cpu_s();
        }
    };
    runtime.block_on(async move {
        let fail = |why: String| {
            let _ = bound.send(Err(InputError(format!("--live {addr}: {why}"))));
        };
        let ctx = Context::new();
        let layout = super::recording::layout(true);
        let mut columns = TraceRow::COLUMNS.to_vec();
        columns.push(TraceRow::LAW_CRC);
        let chans = match channels(&ctx, &layout, &columns) {
            Ok(c) => c,
            Err(why) => return fail(why),
        };
        let server = WebSocketServer::new()
            .name(concat!("mill-host ", env!("CARGO_PKG_VERSION")))
            .bind(addr.ip().to_string(), addr.port())
            .context(&ctx)
            .parameter_handler(Arc::new(handler))
            .start()
            .await;
        let server = match server {
            Ok(s) => s,
            Err(e) => return fail(format!("cannot listen: {e}")),
        };
        let _ = bound.send(Ok(SocketAddr::new(addr.ip(), server.port())));
        let mut buf = Vec::with_capacity(128);
        loop {
            let ended = loop {
                match samples.try_recv() {
                    Ok(s) => {
                        // Simulated seconds to ns, as the MCAP trace's log time.
                        let log_time = Some((s[layout.time_column] * 1e9).round() as u64);
                        for (c, chan) in layout.channels.iter().zip(&chans) {
                            crate::output::encode_cdr(&mut buf, &c.fields, &s);
                            chan.log_with_meta(&buf, PartialMetadata { log_time });
                        }
                    }
                    Err(TryRecvError::Empty) => break false,
                    Err(TryRecvError::Disconnected) => break true,
                }
            };
            while let Ok(ack) = acks.try_recv() {
                relay(&server, &state, &ack);
            }
            if ended {
                break;
            }
            tokio::time::sleep(POLL).await;
        }
        let _ = server.stop().wait().await;
    });
    thread_cpu_s()
}

/// The loop's answer to a gain retune: to the viewer that asked, its
/// `parameterValues` reply (and, refused, an error status with the
/// reason); to every viewer, the status line of an applied one with its
/// tick, and the value to those subscribed to the parameter.
fn relay(server: &foxglove::WebSocketServerHandle, state: &Mutex<Parameters>, ack: &RetuneAck) {
    let mut p = state.lock().unwrap_or_else(|e| e.into_inner());
    let Some((responder, client, asked)) = p.pending.remove(&ack.seq) else { return };
    let Some(name) = p.gain.as_ref().map(|g| g.name) else { return };
    if ack.accepted == 1 {
        // The board holds an f32: the gain it runs.
        p.value = f64::from(asked as f32);
        // Every viewer is told: the law changed for all of them.
        server.publish_status(Status::info(format!(
            "{name} = {:e}: applied from tick {} (law_crc {})",
            p.value, ack.tick, ack.crc
        )));
    } else {
        let end = ack.reason.iter().position(|&b| b == 0).unwrap_or(ack.reason.len());
        let why = String::from_utf8_lossy(&ack.reason[..end]);
        client.send_error(format!("refused at tick {}: {why}; the running law goes on", ack.tick));
    }
    let now = Handler::current(&p);
    responder.respond(now.clone());
    server.publish_parameter_values(now);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_address_is_loopback_with_a_port() {
        assert_eq!(parse_addr("127.0.0.1:0").unwrap().port(), 0);
        assert!(parse_addr("[::1]:8765").is_ok());
        let e = parse_addr("0.0.0.0:8765").unwrap_err().0;
        assert!(e.starts_with("--live 0.0.0.0:8765: ") && e.contains("loopback only"), "{e}");
        assert!(parse_addr("localhost").unwrap_err().0.contains("give HOST:PORT"));
    }

    #[test]
    fn the_gain_is_the_law_s_key_and_a_value_is_checked_against_its_range() {
        let sc = Scenario::default();
        let model = crate::sim::build_model(&sc.plant).unwrap();
        let mut velocity = sc.clone();
        velocity.controller.law = shared::control::LawKind::Velocity;
        let law = crate::design::design(&velocity, &model).unwrap().board.law.law;
        let g = GainParameter::of(&law).unwrap();
        assert_eq!((g.name, g.min, g.max), ("controller.velocity_gain_n_s_m", -1e10, 1e10));
        assert_eq!(GainParameter::of(&LawParams::Off), None);
        assert_eq!(g.check(Some(&ParameterValue::Float64(1.25e7))), Ok(1.25e7));
        assert_eq!(g.check(Some(&ParameterValue::Integer(3))), Ok(3.0));
        let refused = |v: Option<ParameterValue>| g.check(v.as_ref()).unwrap_err();
        assert!(refused(Some(ParameterValue::Float64(f64::NAN))).contains("must be finite"));
        assert!(refused(Some(ParameterValue::Float64(2e10))).contains("must be in [-1e10, 1e10]"));
        assert!(refused(Some(ParameterValue::String("fast".into()))).contains("must be a number"));
        assert!(refused(None).contains("must be a number"));
    }

    #[test]
    fn a_full_queue_drops_and_counts_and_never_waits() {
        let (samples, rx) = mpsc::sync_channel(2);
        let mut feed = LiveFeed { samples, every: 20, served: 0, dropped: 0 };
        let row = TraceRow {
            t_s: 0.0,
            x_m: 0.0,
            y_m: 1.5,
            z_m: 0.0,
            xdot_m_s: 0.0,
            ydot_m_s: 0.0,
            u_y_n: 0.0,
            u_cmd_n: 0.0,
            y_meas_m: 0.0,
            ydd_meas_m_s2: 0.0,
            board: shared::wire::BoardStatus::ACTIVE,
            host: super::super::HostStatus::empty(),
            law_crc: 7,
        };
        let after = State::default();
        for k in 0..100 {
            feed.observe(k, &row, &after).unwrap();
        }
        // Ticks 0, 20, …, 80: two queued, three dropped.
        assert_eq!((feed.served, feed.dropped), (2, 3));
        let s = rx.try_recv().unwrap();
        assert_eq!((s[2], s[10], s[11]), (1.5, f64::from(shared::wire::BoardStatus::ACTIVE.bits()), 7.0));
    }
}
