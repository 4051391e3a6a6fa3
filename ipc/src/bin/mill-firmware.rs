//! `mill-firmware`: the controller core on a virtual board whose SPI ADC, SPI
//! DAC and input pins are backed by the frames `mill-host` sends over
//! iceoryx2 shared memory or a Unix domain socket.
//!
//! Started by `mill-host` (`simulate --link ipc`, `run`), not by hand:
//!
//! ```text
//! mill-firmware (--prefix P --run-id R | --uds PATH) --config HEX [--wait poll|event|hybrid] [--cpu N]
//!               [--host-timeout-ms MS] [--tick-delay-us US] [--echo]
//! ```
//!
//! Over iceoryx2 (`--prefix`, `--run-id`) or a Unix domain socket the host
//! listens on (`--uds`). `--echo` answers every envelope with its own frames
//! and runs no board: the bare transport, for `mill-host bench`.
//!
//! It answers every tick's envelope with an actuator frame, whatever the
//! envelope carried (the board's receiver counts what was missing or
//! refused). It goes to its safe
//! state (zero force) and exits when the host says stop (exit 0), when the
//! host process is gone (exit 3), or when no frame arrives within the host
//! timeout while the host is not seen alive (exit 3). Bad input: exit 2.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use std::os::unix::net::UnixStream;

use firmware::board::VirtualBoard;
use firmware::BoardConfig;
use ipc::iceoryx::{self, Role};
use ipc::{os, Delivery, Endpoint, EnvelopeKind, Iceoryx2Endpoint, UdsEndpoint, WaitMode};
use shared::channel::{decode_all, Frame};
use shared::control::{Field, LawParams};

struct Args {
    /// iceoryx2 prefix and run id, or the socket path.
    endpoint: EndpointAddress,
    config: BoardConfig,
    wait: WaitMode,
    cpu: Option<usize>,
    host_timeout: Duration,
    tick_delay: Duration,
    echo: bool,
}

/// The endpoint the arguments name, with its address.
enum EndpointAddress {
    Iceoryx2 { prefix: String, run_id: String },
    Uds(String),
}

fn parse() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let (mut prefix, mut run_id, mut config, mut wait, mut cpu) = (None, None, None, WaitMode::Poll, None);
    let mut host_timeout = Duration::from_secs(2);
    let mut tick_delay = Duration::ZERO;
    let (mut uds, mut echo) = (None, false);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--prefix" => prefix = Some(value()?),
            "--run-id" => run_id = Some(value()?),
            "--uds" => uds = Some(value()?),
            "--echo" => echo = true,
            "--config" => {
                let v = value()?;
                let bytes = os::from_hex(&v).ok_or("--config: not hex")?;
                config = Some(postcard::from_bytes::<BoardConfig>(&bytes).map_err(|e| format!("--config: {e}"))?);
            }
            "--wait" => wait = value()?.parse::<WaitMode>().map_err(|e| format!("--wait {e}"))?,
            "--cpu" => cpu = Some(value()?.parse().map_err(|_| "--cpu: not a CPU number")?),
            "--host-timeout-ms" => {
                host_timeout = Duration::from_millis(value()?.parse().map_err(|_| "--host-timeout-ms: not a number")?)
            }
            "--tick-delay-us" => {
                tick_delay = Duration::from_micros(value()?.parse().map_err(|_| "--tick-delay-us: not a number")?)
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    let endpoint = match uds {
        Some(path) => EndpointAddress::Uds(path),
        None => EndpointAddress::Iceoryx2 {
            prefix: prefix.ok_or("--prefix (or --uds) is required")?,
            run_id: run_id.ok_or("--run-id (or --uds) is required")?,
        },
    };
    Ok(Args { endpoint, config: config.ok_or("--config is required")?, wait, cpu, host_timeout, tick_delay, echo })
}

/// `--help`: what the module documentation says, in short.
const USAGE: &str = "\
mill-firmware: the chatter-suppression controller on a virtual board, as its own process.
Started by mill-host (simulate --link ipc|uds, run, bench), not by hand.

Usage: mill-firmware (--prefix P --run-id R | --uds PATH) --config HEX [--wait poll|event|hybrid]
                     [--cpu N] [--host-timeout-ms MS] [--tick-delay-us US] [--echo]

  --prefix, --run-id   the iceoryx2 services mill/<R>/... under prefix P
  --uds PATH           the Unix domain socket mill-host listens on, instead
  --config HEX         the board configuration, postcard bytes in hex (mill-host designs it)
  --wait               busy-poll (default), block on events, or spin 50 µs then block
  --cpu N              pin to CPU N
  --host-timeout-ms    safe state and exit after this long without a frame (default 2000)
  --tick-delay-us      fault injection: sleep this long in every tick
  --echo               answer every envelope with its own frames, run no board (transport floor)

Exit: 0 stopped by the host, 1 link failure, 2 bad arguments, 3 host gone or silent.";

fn main() -> ExitCode {
    if std::env::args().skip(1).any(|a| a == "--help" || a == "-h") {
        return match os::write_stdout(format_args!("{USAGE}\n")) {
            Ok(()) => ExitCode::SUCCESS,
            Err(os::StdoutError::Closed) => ExitCode::from(os::EXIT_OUTPUT_CLOSED),
            Err(os::StdoutError::Failed(e)) => {
                ipc::errln!("mill-firmware: {e}");
                ExitCode::from(1)
            }
        };
    }
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            ipc::errln!("mill-firmware: {e}");
            return ExitCode::from(2);
        }
    };
    match serve(&args) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            ipc::errln!("mill-firmware: {e}");
            ExitCode::from(1)
        }
    }
}

/// This end of the link the arguments name.
fn open(args: &Args) -> Result<Box<dyn Endpoint>, String> {
    match &args.endpoint {
        EndpointAddress::Iceoryx2 { prefix, run_id } => {
            let config = iceoryx::config(prefix)?;
            iceoryx::cleanup_dead_nodes(&config);
            Ok(Box::new(Iceoryx2Endpoint::open(&config, run_id, Role::Firmware, args.wait)?))
        }
        EndpointAddress::Uds(path) => {
            let stream = UnixStream::connect(path).map_err(|e| format!("cannot connect to {path}: {e}"))?;
            Ok(Box::new(UdsEndpoint::new(stream, args.wait)?))
        }
    }
}

/// Takes one piece of a retune; at its last, retunes the board between two
/// ticks and gives the answer frame (`Result<u32, Field>`, postcard). A
/// piece out of order, or a law that does not decode, is refused as the
/// field of the law's shape, and the running law goes on.
fn retune_piece(board: &mut VirtualBoard, buf: &mut Vec<u8>, tick: u64, frames: &[Frame]) -> Option<Frame> {
    let (len, offset) = ((tick >> 32) as usize, (tick & 0xFFFF_FFFF) as usize);
    if offset == 0 {
        buf.clear();
    }
    if offset != buf.len() || len > firmware::stream::CONFIG_MAX {
        buf.clear();
        return Some(answer(&Err(Field::LtiShape)));
    }
    frames.iter().for_each(|f| buf.extend_from_slice(f.bytes()));
    if buf.len() < len {
        return None;
    }
    let result = match postcard::from_bytes::<LawParams>(&buf[..]) {
        Ok(law) if buf.len() == len => board.retune(law).map_err(|e| e.field),
        _ => Err(Field::LtiShape),
    };
    buf.clear();
    Some(answer(&result))
}

/// The answer frame of a retune.
fn answer(result: &Result<u32, Field>) -> Frame {
    let mut bytes = [0u8; shared::wire::WIRE_MAX];
    // A CRC or a field is a few bytes.
    let n = postcard::to_slice(result, &mut bytes).map_or(0, |b| b.len());
    Frame::new(&bytes[..n])
}

fn serve(args: &Args) -> Result<u8, String> {
    iceoryx::quiet();
    // Ctrl-C in a terminal signals the whole process group: the host stops
    // the run (and this process) itself, with the trace flushed.
    // SAFETY: installing SIG_IGN has no preconditions.
    unsafe {
        libc::signal(libc::SIGINT, libc::SIG_IGN);
    }
    if let Some(cpu) = args.cpu {
        os::pin_to_cpu(cpu)?;
    }
    let parent = std::os::unix::process::parent_id();
    let mut port = open(args)?;
    let ep = port.as_mut();
    let crc = firmware::stream::config_crc(&args.config);
    let mut board =
        VirtualBoard::new(args.config).map_err(|e| format!("configuration field {:?}: {}", e.field, e.allowed))?;
    // Tell the host we are up, and which configuration we run (its CRC, as
    // a board's Ready carries it).
    ep.send(0, EnvelopeKind::Ready, &[Frame::new(&crc.to_le_bytes())])?;
    let mut got = Delivery::default();
    // The retune being received, piece by piece.
    let mut retune: Vec<u8> = Vec::new();
    // One clock read per frame: it times the tick, dates the last frame and
    // starts the wait for the next (every 20 ms of silence: a health check).
    let mut last_frame = Instant::now();
    let mut waiting_since = last_frame;
    loop {
        let until = waiting_since + Duration::from_millis(20);
        if !ep.recv_until(&mut got, until)? {
            let now = Instant::now();
            // Time this process did not run (the process group stopped by
            // Ctrl-Z, a debugger) is not the host's silence.
            let overshoot = now.saturating_duration_since(until);
            if overshoot > Duration::from_millis(200) {
                last_frame += overshoot;
            }
            waiting_since = now;
            // Silence: is the host still there?
            if std::os::unix::process::parent_id() != parent {
                ipc::errln!("mill-firmware: host process gone; safe state, exiting");
                return Ok(3);
            }
            // A host stopped alone (a debugger on it, SIGSTOP) is not gone:
            // its stopped time is not its silence either.
            if os::is_stopped(parent) {
                last_frame = now;
                continue;
            }
            if last_frame.elapsed() > args.host_timeout {
                // A host that keeps a silent link open past the timeout is
                // treated as gone: the board must not hold a command forever.
                ipc::errln!("mill-firmware: no frame for {:?}; safe state, exiting", args.host_timeout);
                return Ok(3);
            }
            continue;
        }
        let started = Instant::now();
        last_frame = started;
        waiting_since = started;
        match got.kind {
            EnvelopeKind::Stop => return Ok(0),
            EnvelopeKind::Ready | EnvelopeKind::Retuned => continue,
            EnvelopeKind::Retune => {
                let answer = retune_piece(&mut board, &mut retune, got.tick, &got.frames);
                ep.send(got.tick, EnvelopeKind::Retuned, answer.as_slice())?;
                continue;
            }
            EnvelopeKind::Data => {}
        }
        if args.echo {
            ep.send(got.tick, EnvelopeKind::Data, &got.frames)?;
            continue;
        }
        // Every tick is answered, whatever arrived: the board's receiver
        // counts what was missing or refused, and the counts travel back in
        // the actuator frame.
        let served = board.serve(got.tick, decode_all(&got.frames), || {
            if !args.tick_delay.is_zero() {
                // Fault injection (`fault.firmware_delay_us`): a board too slow for its rate.
                std::thread::sleep(args.tick_delay);
            }
            started.elapsed().as_nanos().min(u128::from(u32::MAX)) as u32
        });
        ep.send(got.tick, EnvelopeKind::Data, &[served.encode()])?;
    }
}
