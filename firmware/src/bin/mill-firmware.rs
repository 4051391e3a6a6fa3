//! `mill-firmware`: the controller core on a virtual board whose SPI ADC, SPI
//! DAC and input pins are backed by iceoryx2 frames from `mill-host`.
//!
//! Started by `mill-host` (`simulate --link ipc`, `run`), not by hand:
//!
//! ```text
//! mill-firmware --prefix P --run-id R --config HEX [--wait poll|event|hybrid] [--cpu N] [--host-timeout-ms MS] [--tick-delay-us US]
//! ```
//!
//! It answers every tick's envelope with an actuator frame, whatever the
//! envelope carried (the board's receiver counts what was missing or
//! refused). It goes to its safe
//! state (zero force) and exits when the host says stop (exit 0), when the
//! host process is gone (exit 3), or when no frame arrives within the host
//! timeout while the host is not seen alive (exit 3). Bad input: exit 2.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use firmware::board::VirtualBoard;
use firmware::ipc::{self, Delivery, Endpoint, Kind, Role, WaitMode};
use firmware::BoardConfig;
use shared::channel::Frame;
use shared::wire::{self, ActuatorFrame, WIRE_MAX};

struct Args {
    prefix: String,
    run_id: String,
    config: BoardConfig,
    wait: WaitMode,
    cpu: Option<usize>,
    host_timeout: Duration,
    tick_delay: Duration,
}

fn parse() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let (mut prefix, mut run_id, mut config, mut wait, mut cpu) = (None, None, None, WaitMode::Poll, None);
    let mut host_timeout = Duration::from_secs(2);
    let mut tick_delay = Duration::ZERO;
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--prefix" => prefix = Some(value()?),
            "--run-id" => run_id = Some(value()?),
            "--config" => {
                let v = value()?;
                let bytes = ipc::from_hex(&v).ok_or("--config: not hex")?;
                config = Some(postcard::from_bytes::<BoardConfig>(&bytes).map_err(|e| format!("--config: {e}"))?);
            }
            "--wait" => {
                wait = match value()?.as_str() {
                    "poll" => WaitMode::Poll,
                    "event" => WaitMode::Event,
                    "hybrid" => WaitMode::Hybrid,
                    other => return Err(format!("--wait {other}: must be poll, event or hybrid")),
                }
            }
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
    Ok(Args {
        prefix: prefix.ok_or("--prefix is required")?,
        run_id: run_id.ok_or("--run-id is required")?,
        config: config.ok_or("--config is required")?,
        wait,
        cpu,
        host_timeout,
        tick_delay,
    })
}

fn main() -> ExitCode {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("mill-firmware: {e}");
            return ExitCode::from(2);
        }
    };
    match serve(&args) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("mill-firmware: {e}");
            ExitCode::from(1)
        }
    }
}

fn send(ep: &Endpoint, frame: &ActuatorFrame) -> Result<(), String> {
    let mut buf = [0u8; WIRE_MAX];
    let n = wire::encode(frame, &mut buf).map_err(|e| e.to_string())?;
    ep.send(frame.tick, Kind::Data, &[Frame::new(&buf[..n])])
}

fn serve(args: &Args) -> Result<u8, String> {
    ipc::quiet();
    // Ctrl-C in a terminal signals the whole process group: the host stops
    // the run (and this process) itself, with the trace flushed.
    // SAFETY: installing SIG_IGN has no preconditions.
    unsafe {
        libc::signal(libc::SIGINT, libc::SIG_IGN);
    }
    if let Some(cpu) = args.cpu {
        ipc::pin_to_cpu(cpu)?;
    }
    let parent = std::os::unix::process::parent_id();
    let config = ipc::config(&args.prefix)?;
    ipc::cleanup_dead_nodes(&config);
    let mut ep = Endpoint::open(&config, &args.run_id, Role::Firmware, args.wait)?;
    let mut board = VirtualBoard::new(args.config).map_err(|e| format!("{}: {}", e.key, e.allowed))?;
    // Tell the host we are up.
    ep.send(0, Kind::Ready, &[])?;
    let mut got = Delivery::default();
    let mut last_frame = Instant::now();
    loop {
        let deadline = Instant::now() + Duration::from_millis(20);
        if !ep.recv_until(&mut got, deadline)? {
            // Silence: is the host still there?
            if std::os::unix::process::parent_id() != parent {
                eprintln!("mill-firmware: host process gone; safe state, exiting");
                return Ok(3);
            }
            if last_frame.elapsed() > args.host_timeout {
                // A host that keeps a silent link open past the timeout is
                // treated as gone: the board must not hold a command forever.
                eprintln!("mill-firmware: no frame for {:?}; safe state, exiting", args.host_timeout);
                return Ok(3);
            }
            continue;
        }
        last_frame = Instant::now();
        match got.kind {
            Kind::Stop => return Ok(0),
            Kind::Ready => continue,
            Kind::Data => {}
        }
        let started = Instant::now();
        // Every tick is answered, whatever arrived: the board's receiver
        // counts what was missing or refused, and the counts travel back in
        // the actuator frame.
        let (mut out, _) = board.tick(got.tick, &got.frames);
        if !args.tick_delay.is_zero() {
            // Fault injection (`fault.firmware_delay_us`): a board too slow for its rate.
            std::thread::sleep(args.tick_delay);
        }
        out.exec_ns = started.elapsed().as_nanos().min(u128::from(u32::MAX)) as u32;
        send(&ep, &out)?;
    }
}
