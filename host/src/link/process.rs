//! The firmware as its own process, a [`Transport`]: starts `mill-firmware`,
//! paces the ticks, watches the peer, and measures. The envelopes go over
//! iceoryx2 ([`EndpointKind::Iceoryx2`]) or a Unix domain socket
//! ([`EndpointKind::Uds`]), behind the `ipc` crate's one `Endpoint` trait.
//!
//! Timing rules, all here:
//! - **lockstep**: the host waits for actuator frame k before the command
//!   of tick k is used, at most `link.timeout_s`; the run depends on nothing
//!   but the scenario. (With an actuator delay of a sample or more the plant
//!   integrates period k while it waits: the period does not depend on
//!   command k.)
//! - **realtime**: tick k starts at t0 + k·T (sleep while it is more than 1 ms
//!   away, waking 0.5 ms early, then spin: at 10 kHz the host spins). The
//!   actuator frame must arrive within `link.response_budget`·T of the sensor
//!   frame's send; a frame that does not is an **overrun**: the previous
//!   command is held, the late frame is discarded when it comes. Overruns in
//!   the first `link.grace_s` are counted apart; past it, more than
//!   `link.max_overruns` abort the run.
//! - **late start**: a tick the host sends more than one period after its
//!   scheduled start (the host's core was taken from it) is a late start,
//!   counted apart from the firmware's overruns: the simulator, not the
//!   firmware, lost real time. The schedule is absolute, so the host catches
//!   up by sending the ticks it owes back to back, each still answered
//!   within its response budget.
//! - **watchdog**: a child that exits is noticed at the next wait (its status
//!   is polled every 10 ms); a silent one after `link.watchdog_periods`
//!   consecutive overruns (realtime) or `link.timeout_s` (lockstep).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use std::os::unix::net::{UnixListener, UnixStream};

use firmware::BoardConfig;
use ipc::iceoryx::{self, Role};
use ipc::retune::RetuneService;
use ipc::telemetry::TelemetryPublisher;
use ipc::{os, Delivery, Endpoint, EnvelopeKind, Iceoryx2Endpoint, UdsEndpoint, WaitMode};
use shared::channel::Frame;
use shared::wire::ActuatorFrame;

use shared::control::{Field, LawParams};

use super::{nanos, LinkError, LinkRequest, LinkStats, RetuneAck, Transport};
use crate::scenario::{LinkTiming, Scenario};

/// Realtime: sleep towards a tick only when it is further away than this…
const SLEEP_THRESHOLD: Duration = Duration::from_micros(1000);
/// …and wake this early, to spin the rest.
const SLEEP_MARGIN: Duration = Duration::from_micros(500);

/// A wait that returns this much past its slice means this process did not
/// run meanwhile (stopped, or a debugger attached).
const STOPPED: Duration = Duration::from_millis(200);

/// Longest run id: the service names (`mill/<run>/sensor-event`) and the
/// socket path (`$TMPDIR/mill-<run>.sock`, 108 bytes at most) stay in bounds.
pub const RUN_ID_MAX: usize = 64;
/// Longest iceoryx2 prefix (it starts every file name of a run's resources).
pub const PREFIX_MAX: usize = 32;

/// How ticks are paced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Pacing {
    /// Wait for every answer: bit-identical to in-process.
    Lockstep,
    /// Absolute deadlines at the control rate; late answers are overruns.
    Realtime,
}

impl Pacing {
    /// Command-line word.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Lockstep => "lockstep",
            Self::Realtime => "realtime",
        }
    }
}

/// The options of a process link: what carries the envelopes, how both
/// ends wait and pace, and the names of the run's resources. (The timing
/// rules are the scenario's `link.*`, [`LinkTiming`].)
#[derive(Clone, Debug, PartialEq)]
pub struct ProcessOptions {
    /// What carries the envelopes.
    pub endpoint: EndpointKind,
    /// Pacing.
    pub pacing: Pacing,
    /// Wait mode of both ends.
    pub wait: WaitMode,
    /// Pin host to CPU 0 and firmware to CPU 1 (when there are two).
    pub pin: bool,
    /// iceoryx2 prefix.
    pub prefix: String,
    /// Run id (service namespace); generated when `None`.
    pub run_id: Option<String>,
    /// The firmware echoes every envelope and runs no board (`bench`'s
    /// transport floor).
    pub echo: bool,
}

/// What carries the envelopes between the processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndpointKind {
    /// iceoryx2 shared memory (blackboards).
    Iceoryx2,
    /// A Unix domain stream socket.
    Uds,
}

impl ProcessOptions {
    /// A process link over `endpoint` as `request` asks for it, its names
    /// checked.
    pub fn from_request(endpoint: EndpointKind, request: &LinkRequest) -> Result<Self, LinkError> {
        let o = Self {
            endpoint,
            pacing: request.pacing,
            wait: request.wait,
            pin: request.pin,
            prefix: request.prefix.clone(),
            run_id: request.run_id.clone(),
            echo: false,
        };
        o.check_names()?;
        Ok(o)
    }

    /// Checks the process names before any resource is made: the prefix and
    /// the run id are file-name parts, so letters, digits, '-' and '_' only
    /// (and '.' in the prefix), bounded in length.
    pub fn check_names(&self) -> Result<(), LinkError> {
        let word = |name: &str, what: &str, max: usize, extra: &[char]| {
            let ok_char = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_' || extra.contains(&c);
            if name.is_empty() || name.len() > max || !name.chars().all(ok_char) || name.starts_with('.') {
                let shown: String = name.chars().take(40).collect();
                let cut = if name.chars().count() > 40 { "…" } else { "" };
                let more = if extra.is_empty() { "" } else { ", '.' inside" };
                return Err(LinkError::input(format!(
                    "{what} {shown:?}{cut}: use 1 to {max} letters, digits, '-' and '_'{more}"
                )));
            }
            Ok(())
        };
        word(&self.prefix, "--ipc-prefix", PREFIX_MAX, &['.'])?;
        if let Some(id) = &self.run_id {
            word(id, "--run-id", RUN_ID_MAX, &[])?;
        }
        Ok(())
    }
}

impl Default for ProcessOptions {
    fn default() -> Self {
        Self::from_request(EndpointKind::Iceoryx2, &LinkRequest::default()).expect("the default names are valid")
    }
}

/// `<pid>-<nanoseconds>` in hex: unique per run on a machine.
pub fn default_run_id() -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    format!("{:x}-{:x}", std::process::id(), nanos & 0xffff_ffff_ffff)
}

/// `mill-firmware`: beside this executable, built with cargo on first use
/// or when its sources changed ([`crate::artifact`]; `MILL_FIRMWARE` names
/// another).
pub fn firmware_binary() -> Result<PathBuf, LinkError> {
    crate::artifact::FIRMWARE.locate(&crate::stop::INTERRUPTED).map_err(|e| LinkError::local(e.to_string()))
}

/// The firmware's connection on the run's socket, within `timeout`, while it runs.
fn accept(l: &UnixListener, child: &mut Child, timeout: Duration) -> Result<UnixStream, LinkError> {
    let deadline = Instant::now() + timeout;
    loop {
        match l.accept() {
            Ok((stream, _)) => return Ok(stream),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => return Err(LinkError::local(format!("socket: accept: {e}"))),
        }
        if let Ok(Some(status)) = child.try_wait() {
            return Err(LinkError::peer(format!("mill-firmware (pid {}) exited: {status}", child.id())));
        }
        if Instant::now() >= deadline {
            return Err(LinkError::peer(format!(
                "mill-firmware (pid {}) did not connect within {timeout:?}",
                child.id()
            )));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// A `mill-firmware` child over iceoryx2 or a Unix domain socket.
pub struct FirmwareProcess {
    endpoint: Box<dyn Endpoint>,
    child: Option<Child>,
    opts: ProcessOptions,
    timing: LinkTiming,
    period: Duration,
    t0: Option<Instant>,
    last_answer: Option<Instant>,
    next_child_check: Instant,
    misses_in_a_row: u32,
    grace_ticks: u64,
    stats: LinkStats,
    /// Send time of recent ticks, by tick % 64, to time late answers.
    sent_at: [Option<(u64, Instant)>; 64],
    got: Delivery,
}

/// What a process link over iceoryx2 offers outside programs during a
/// run; the run owns both (its observers publish, its loop polls), not
/// the link.
#[derive(Default)]
pub struct Outside {
    /// Where the run's telemetry goes (`link.telemetry_every > 0`).
    pub telemetry: Option<TelemetryPublisher>,
    /// Where retunes come from (`controller.retune = on`).
    pub retunes: Option<RetuneService>,
}

impl FirmwareProcess {
    /// Cleans stale resources, opens the services, starts the firmware with
    /// `sc`'s timing rules and firmware delay, and waits for its "ready"
    /// frame. Over iceoryx2, also what outside programs reach: the
    /// telemetry publisher for the run's tap (`link.telemetry_every > 0`)
    /// and the retune service (`controller.retune = on`).
    pub fn start(board: &BoardConfig, sc: &Scenario, opts: &ProcessOptions) -> Result<(Self, Outside), LinkError> {
        iceoryx::quiet();
        let mut opts = opts.clone();
        let (timing, control_rate_hz) = (sc.link.clone(), sc.plant.control_rate_hz);
        opts.check_names()?;
        let run_id = opts.run_id.get_or_insert_with(default_run_id).clone();
        let two_cores = os::online_cpus() >= 2;
        let pin = opts.pin && two_cores;
        if pin {
            os::pin_to_cpu(0).map_err(LinkError::local)?;
        }
        // Open this end before the firmware starts: it creates the iceoryx2
        // services, or listens on the socket.
        let (mut endpoint, outside, listener) = match opts.endpoint {
            EndpointKind::Iceoryx2 => {
                let config = iceoryx::config(&opts.prefix).map_err(LinkError::local)?;
                iceoryx::cleanup_dead_nodes(&config);
                if iceoryx::run_in_use(&config, &run_id) {
                    return Err(LinkError::input(format!(
                        "--run-id {run_id}: a live run uses it (mill/{run_id}/… under prefix {}); choose another",
                        opts.prefix
                    )));
                }
                // Before any service: a full /dev/shm is a SIGBUS later, in either process.
                os::shm_room(os::SHM, os::SHM_PER_RUN).map_err(LinkError::input)?;
                let ep = Iceoryx2Endpoint::open(&config, &run_id, Role::Host, opts.wait).map_err(LinkError::local)?;
                let telemetry = if timing.telemetry_every > 0 {
                    Some(TelemetryPublisher::open(&ep, &run_id).map_err(LinkError::local)?)
                } else {
                    None
                };
                let retunes = if sc.controller.outside_retunes {
                    Some(RetuneService::open(&ep, &run_id).map_err(LinkError::local)?)
                } else {
                    None
                };
                (Some(Box::new(ep) as Box<dyn Endpoint>), Outside { telemetry, retunes }, None)
            }
            EndpointKind::Uds => {
                let path = std::env::temp_dir().join(format!("mill-{run_id}.sock"));
                socket_room(&path)?;
                let _ = std::fs::remove_file(&path);
                let l = UnixListener::bind(&path).map_err(|e| {
                    // A missing or read-only TMPDIR is the user's environment (exit 2).
                    let user = matches!(
                        e.kind(),
                        std::io::ErrorKind::PermissionDenied | std::io::ErrorKind::ReadOnlyFilesystem
                    );
                    let why = crate::text::io_reason(&e);
                    if user {
                        LinkError::input(format!(
                            "TMPDIR={}: {why}; --link uds makes its socket there: set TMPDIR to a writable folder",
                            path.parent().unwrap_or(std::path::Path::new("/")).display()
                        ))
                    } else {
                        LinkError::local(format!("cannot listen on {}: {why}", path.display()))
                    }
                })?;
                l.set_nonblocking(true).map_err(|e| LinkError::local(format!("socket: {e}")))?;
                (None, Outside::default(), Some((l, path)))
            }
        };
        let binary = firmware_binary()?;
        let mut bytes = [0u8; firmware::stream::CONFIG_MAX];
        let config_bytes =
            postcard::to_slice(board, &mut bytes).map_err(|e| LinkError::local(format!("board config: {e}")))?;
        let mut cmd = Command::new(&binary);
        match &listener {
            Some((_, path)) => cmd.arg("--uds").arg(path),
            None => cmd.args(["--prefix", &opts.prefix, "--run-id", &run_id]),
        };
        cmd.args(["--config", &os::to_hex(config_bytes)])
            .args(["--wait", opts.wait.as_str()])
            .args(["--host-timeout-ms", &format!("{}", (timing.timeout_s * 1000.0).max(500.0) as u64)])
            .args(["--tick-delay-us", &sc.fault.firmware_delay_us.to_string()])
            .stdin(Stdio::null());
        if opts.echo {
            cmd.arg("--echo");
        }
        if pin {
            cmd.args(["--cpu", "1"]);
        }
        let mut child = cmd.spawn().map_err(|e| LinkError::local(format!("cannot start {}: {e}", binary.display())))?;
        if let Some((l, path)) = listener {
            let accepted = accept(&l, &mut child, Duration::from_secs_f64(timing.timeout_s.max(10.0)));
            let _ = std::fs::remove_file(&path);
            let stream = accepted.inspect_err(|_| {
                let _ = child.kill();
                let _ = child.wait();
            })?;
            endpoint = Some(Box::new(UdsEndpoint::new(stream, opts.wait).map_err(LinkError::local)?));
        }
        let endpoint = endpoint.ok_or_else(|| LinkError::local("no endpoint".into()))?;
        let period = Duration::from_secs_f64(1.0 / control_rate_hz);
        let mut link = Self {
            endpoint,
            stats: LinkStats { firmware_pid: child.id(), ..LinkStats::default() },
            child: Some(child),
            grace_ticks: (timing.grace_s * control_rate_hz).round() as u64,
            opts,
            timing,
            period,
            t0: None,
            last_answer: None,
            next_child_check: Instant::now(),
            misses_in_a_row: 0,
            sent_at: [None; 64],
            got: Delivery::default(),
        };
        // Start-up: the firmware's ready frame.
        let deadline = Instant::now() + Duration::from_secs_f64(link.timing.timeout_s.max(10.0));
        loop {
            link.check_child()?;
            match link.endpoint.recv_until(&mut link.got, (Instant::now() + Duration::from_millis(10)).min(deadline)) {
                Ok(true) => {
                    if link.got.kind == EnvelopeKind::Ready {
                        // Its one frame: the CRC of the configuration it runs.
                        let crc = firmware::stream::config_crc(board);
                        let echoed = link.got.frames.first().and_then(|f| <[u8; 4]>::try_from(f.bytes()).ok());
                        if echoed != Some(crc.to_le_bytes()) {
                            return Err(link.fail(format!(
                                "mill-firmware (pid {}) runs a configuration of CRC {}, not the {crc:08x} sent",
                                link.stats.firmware_pid,
                                echoed.map_or("(none)".into(), |b| format!("{:08x}", u32::from_le_bytes(b)))
                            )));
                        }
                        link.stats.config_crc = Some(crc);
                        break;
                    }
                }
                Ok(false) if Instant::now() >= deadline => {
                    let pid = link.stats.firmware_pid;
                    return Err(link.fail(format!(
                        "mill-firmware (pid {pid}) did not come up within {:.0} s",
                        link.timing.timeout_s.max(10.0)
                    )));
                }
                Ok(false) => {}
                Err(e) => return Err(link.fail(e)),
            }
        }
        Ok((link, outside))
    }

    /// Kills and reaps the child, returns the error to report.
    fn fail(&mut self, message: String) -> LinkError {
        self.reap(Duration::ZERO);
        LinkError::peer(message)
    }

    /// Whether the child is still running; an error naming it if not.
    fn check_child(&mut self) -> Result<(), LinkError> {
        if let Some(child) = self.child.as_mut() {
            if let Ok(Some(status)) = child.try_wait() {
                let pid = child.id();
                self.child = None;
                return Err(LinkError::peer(format!("mill-firmware (pid {pid}) exited: {status}")));
            }
        }
        Ok(())
    }

    /// The error of a failed endpoint: a peer that died closes its end, so
    /// the child's exit is looked for first (its status can lag the closed
    /// socket by a few ms) and named with its pid.
    fn endpoint_failed(&mut self, e: &str) -> LinkError {
        let until = Instant::now() + Duration::from_millis(200);
        while Instant::now() < until {
            if let Err(exited) = self.check_child() {
                return self.fail(exited.message);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let pid = self.stats.firmware_pid;
        self.fail(format!("mill-firmware (pid {pid}): the link failed: {e}"))
    }

    /// Waits for the child up to `grace`, then kills it; always reaps.
    fn reap(&mut self, grace: Duration) {
        if let Some(mut child) = self.child.take() {
            let until = Instant::now() + grace;
            while Instant::now() < until {
                if let Ok(Some(_)) = child.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// Receives tick `tick`'s answer until `deadline`, dropping stale ones.
    fn answer(&mut self, tick: u64, mut deadline: Instant) -> Result<Option<Frame>, LinkError> {
        loop {
            // Poll the child's status every 10 ms while waiting.
            let now = Instant::now();
            if now >= self.next_child_check {
                self.check_child()?;
                self.next_child_check = now + Duration::from_millis(10);
            }
            let slice = deadline.min(self.next_child_check);
            let got = self.endpoint.recv_until(&mut self.got, slice);
            // Time this process did not run (stopped by Ctrl-Z or a
            // debugger, then continued) is not the peer's silence: in
            // lockstep the deadline moves by it.
            let overshoot = Instant::now().saturating_duration_since(slice);
            if overshoot > STOPPED && self.opts.pacing == Pacing::Lockstep {
                deadline += overshoot;
            }
            let got = match got {
                Ok(g) => g,
                Err(e) => return Err(self.endpoint_failed(&e)),
            };
            if got {
                let got = &self.got;
                let Some(&frame) = got.frames.first().filter(|_| got.kind == EnvelopeKind::Data) else {
                    continue;
                };
                if got.tick == tick {
                    return Ok(Some(frame));
                }
                // A late answer to an earlier tick (realtime): timed and dropped.
                if let Some((t, at)) = self.sent_at[(got.tick % 64) as usize] {
                    if t == got.tick && t < tick {
                        self.stats.latency_ns.push(nanos(at.elapsed()));
                        self.stats.late_answers += 1;
                    }
                }
            } else if slice >= deadline {
                return Ok(None);
            }
        }
    }
}

impl Transport for FirmwareProcess {
    fn send(&mut self, tick: u64, sensor: &[Frame]) -> Result<(), LinkError> {
        let entered = Instant::now();
        if let Some(last) = self.last_answer {
            self.stats.host_exec_ns.push(nanos(entered - last));
        }
        if self.opts.pacing == Pacing::Realtime {
            let t0 = *self.t0.get_or_insert_with(|| entered + Duration::from_millis(1));
            let target = t0 + self.period.mul_f64(tick as f64);
            // Sleep only when the wake-up latency of the OS (tens of µs,
            // more on a loaded machine) cannot make the tick late; at
            // 10 kHz that means spinning on the dedicated core.
            if target > entered + SLEEP_THRESHOLD {
                std::thread::sleep(target - entered - SLEEP_MARGIN);
            }
            while Instant::now() < target {
                std::hint::spin_loop();
            }
            let lag = Instant::now() - target;
            self.stats.start_lag_ns.push(nanos(lag));
            if lag > self.period && tick >= self.grace_ticks {
                self.stats.late_starts += 1;
            }
        }
        let sent = Instant::now();
        if let Err(e) = self.endpoint.send(tick, EnvelopeKind::Data, sensor) {
            return Err(self.endpoint_failed(&e));
        }
        self.sent_at[(tick % 64) as usize] = Some((tick, sent));
        self.stats.ticks += 1;
        Ok(())
    }

    fn receive(&mut self, tick: u64) -> Result<Option<Frame>, LinkError> {
        let Some((_, sent)) = self.sent_at[(tick % 64) as usize].filter(|(t, _)| *t == tick) else {
            return Err(LinkError::local(format!("tick {tick} received before it was sent")));
        };
        let deadline = match self.opts.pacing {
            Pacing::Lockstep => sent + Duration::from_secs_f64(self.timing.timeout_s),
            Pacing::Realtime => sent + self.period.mul_f64(self.timing.response_budget),
        };
        let got = self.answer(tick, deadline);
        let got = match got {
            Ok(g) => g,
            Err(e) => return Err(self.fail(e.message)),
        };
        match got {
            Some(frame) => {
                let now = Instant::now();
                self.stats.latency_ns.push(nanos(now - sent));
                self.last_answer = Some(now);
                self.misses_in_a_row = 0;
                Ok(Some(frame))
            }
            None if self.opts.pacing == Pacing::Lockstep => {
                let pid = self.stats.firmware_pid;
                Err(self.fail(format!(
                    "mill-firmware (pid {pid}) did not answer tick {tick} within {} s (hung or silent)",
                    self.timing.timeout_s
                )))
            }
            None => {
                self.last_answer = Some(Instant::now());
                self.misses_in_a_row += 1;
                if tick < self.grace_ticks {
                    self.stats.grace_overruns += 1;
                } else {
                    self.stats.overruns += 1;
                }
                let pid = self.stats.firmware_pid;
                if self.misses_in_a_row >= self.timing.watchdog_periods {
                    self.check_child().map_err(|e| self.fail(e.message))?;
                    return Err(self.fail(format!(
                        "mill-firmware (pid {pid}) silent for {} control periods at tick {tick} (hung)",
                        self.misses_in_a_row
                    )));
                }
                if self.stats.overruns > self.timing.max_overruns {
                    return Err(LinkError::local(format!(
                        "{} overruns after the {} s grace period exceed link.max_overruns = {}; the machine cannot hold {:.0} Hz",
                        self.stats.overruns,
                        self.timing.grace_s,
                        self.timing.max_overruns,
                        1.0 / self.period.as_secs_f64()
                    )));
                }
                Ok(None)
            }
        }
    }

    fn answered(&mut self, frame: &ActuatorFrame) {
        self.stats.firmware_exec_ns.push(frame.exec_ns);
    }

    fn retune(&mut self, law: &LawParams) -> Result<RetuneAck, LinkError> {
        let mut buf = [0u8; firmware::stream::CONFIG_MAX];
        let bytes = postcard::to_slice(law, &mut buf).map_err(|e| LinkError::local(format!("retune: {e}")))?;
        let len = bytes.len();
        // Piece by piece, each answered before the next goes: the
        // blackboard holds one envelope.
        for offset in (0..len).step_by(ipc::RETUNE_PIECE) {
            let piece = &bytes[offset..(offset + ipc::RETUNE_PIECE).min(len)];
            let frames: Vec<Frame> = piece.chunks(shared::wire::WIRE_MAX).map(Frame::new).collect();
            let tick = ipc::retune_tick(len, offset);
            if let Err(e) = self.endpoint.send(tick, EnvelopeKind::Retune, &frames) {
                return Err(self.endpoint_failed(&e));
            }
            let deadline = Instant::now() + Duration::from_secs_f64(self.timing.timeout_s);
            loop {
                self.check_child()?;
                let slice = (Instant::now() + Duration::from_millis(10)).min(deadline);
                match self.endpoint.recv_until(&mut self.got, slice) {
                    Ok(true) if self.got.kind == EnvelopeKind::Retuned && self.got.tick == tick => break,
                    Ok(_) if Instant::now() < deadline => {}
                    Ok(_) => {
                        let pid = self.stats.firmware_pid;
                        return Err(self.fail(format!(
                            "mill-firmware (pid {pid}) did not answer a retune within {} s",
                            self.timing.timeout_s
                        )));
                    }
                    Err(e) => return Err(self.endpoint_failed(&e)),
                }
            }
        }
        let answer = self.got.frames.first().and_then(|f| postcard::from_bytes::<Result<u32, Field>>(f.bytes()).ok());
        match answer {
            Some(Ok(crc)) => Ok(RetuneAck::Retuned { crc }),
            Some(Err(field)) => Ok(RetuneAck::Refused { field }),
            None => {
                let pid = self.stats.firmware_pid;
                Err(self.fail(format!("mill-firmware (pid {pid}) answered a retune with no answer")))
            }
        }
    }

    fn close(&mut self) -> Result<Option<LinkStats>, LinkError> {
        let _ = self.endpoint.send(u64::MAX, EnvelopeKind::Stop, &[]);
        self.reap(Duration::from_secs(2));
        Ok(Some(std::mem::take(&mut self.stats)))
    }

    fn name(&self) -> &'static str {
        match self.opts.endpoint {
            EndpointKind::Iceoryx2 => "ipc",
            EndpointKind::Uds => "uds",
        }
    }
}

impl Drop for FirmwareProcess {
    fn drop(&mut self) {
        self.reap(Duration::ZERO);
    }
}

/// Whether the socket of `--link uds` can be made at `path` (under
/// `TMPDIR`): its folder exists and the path fits a socket address
/// (`sun_path`, 108 bytes with its NUL). `Err` names `TMPDIR` (exit 2).
fn socket_room(path: &std::path::Path) -> Result<(), LinkError> {
    let dir = path.parent().unwrap_or(std::path::Path::new("/"));
    if !dir.is_dir() {
        return Err(LinkError::input(format!(
            "TMPDIR={}: not a folder; --link uds makes its socket there: set TMPDIR to a writable folder",
            dir.display()
        )));
    }
    let len = path.as_os_str().len();
    if len > 107 {
        return Err(LinkError::input(format!(
            "TMPDIR={}: too long for a socket path ({len} bytes with the socket's name, at most 107): set a shorter TMPDIR",
            dir.display()
        )));
    }
    Ok(())
}
