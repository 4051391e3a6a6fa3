//! `mill-board-driver`: runs the board image under QEMU and checks it.
//!
//! ```text
//! mill-board-driver [--kernel PATH] [--ticks N] [--law velocity|delayed] [--mix]
//!                   [--spin] [--runs R] [--faults] [--serial-pty] [--link fifo|tt] [--qemu PATH]
//! ```
//!
//! Makes two FIFOs in a temporary directory, starts QEMU there
//! ([`qemu_command`]), sends `Hello` with the fixture's board, then N
//! `Tick`s of the fixture's sensor frames, and checks every `Answer`
//! against [`VirtualBoard::tick`] run natively on the same input: the
//! encoded actuator frame byte for byte and the report's digest (the law's
//! f32 results bit for bit). Prints the instruction counts (p50/p99/max) and
//! the wall time per tick in lockstep. `--runs 2` also checks that the
//! counts of two runs are identical. `--mix` adds missing, corrupt,
//! duplicated and late frames. `--faults` runs the refusal and exit cases
//! instead. `--serial-pty` runs a short session over the emulated USART1
//! through a pty. `--link tt` puts the records on the image's `:tt`
//! (QEMU's stdin and stdout) instead of the FIFOs.

use std::ffi::CString;
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use firmware::board::VirtualBoard;
use firmware::fixture::{board_config, link_frame, sensor_frame};
use firmware::stream::{
    self, digest, BoardRecord, Deframed, Deframer, Frames, HostRecord, Refusal, PROTOCOL_VERSION, RECORD_MAX,
};
use firmware::BoardConfig;
use shared::channel::{decode_all, Frame};
use shared::control::LawKind;
use shared::wire::{self, WIRE_MAX};

type Result<T> = std::result::Result<T, String>;

struct Args {
    kernel: PathBuf,
    qemu: String,
    ticks: u64,
    law: LawKind,
    mix: bool,
    spin: bool,
    runs: u32,
    faults: bool,
    serial_pty: bool,
    /// The image's `:tt` (QEMU's stdin and stdout) instead of FIFOs.
    tt: bool,
}

fn parse() -> Result<Args> {
    let default_kernel =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/thumbv7em-none-eabihf/release/mill-board");
    let mut a = Args {
        kernel: default_kernel,
        qemu: "qemu-system-arm".into(),
        ticks: 10_000,
        law: LawKind::Velocity,
        mix: false,
        spin: false,
        runs: 1,
        faults: false,
        serial_pty: false,
        tt: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--kernel" => a.kernel = value()?.into(),
            "--qemu" => a.qemu = value()?,
            "--ticks" => a.ticks = value()?.parse().map_err(|_| "--ticks: not a number")?,
            "--runs" => a.runs = value()?.parse().map_err(|_| "--runs: not a number")?,
            "--law" => {
                a.law = match value()?.as_str() {
                    "velocity" => LawKind::Velocity,
                    "delayed" => LawKind::DelayedDisplacement,
                    other => return Err(format!("--law {other}: velocity or delayed")),
                }
            }
            "--mix" => a.mix = true,
            "--spin" => a.spin = true,
            "--faults" => a.faults = true,
            "--serial-pty" => a.serial_pty = true,
            "--link" => {
                a.tt = match value()?.as_str() {
                    "fifo" => false,
                    "tt" => true,
                    other => return Err(format!("--link {other}: fifo or tt")),
                }
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(a)
}

/// The QEMU command line of the image (data over semihosting FIFOs in the
/// working directory; `append`: the image's command-line words).
fn qemu_command(qemu: &str, kernel: &Path, append: &str) -> Command {
    let mut c = Command::new(qemu);
    c.args(["-M", "netduinoplus2", "-nographic", "-monitor", "none", "-serial", "none"])
        .args(["-icount", "shift=0", "-semihosting-config", "enable=on,target=native", "-kernel"])
        .arg(kernel)
        .args(["-append", append]);
    c
}

/// A temporary directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Result<Self> {
        let base = std::env::temp_dir();
        for i in 0..1000 {
            let p = base.join(format!("mill-board-{}-{i}", std::process::id()));
            if std::fs::create_dir(&p).is_ok() {
                return Ok(Self(p));
            }
        }
        Err("cannot make a temporary directory".into())
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn mkfifo(p: &Path) -> Result<()> {
    let c = CString::new(p.as_os_str().as_encoded_bytes()).map_err(|e| e.to_string())?;
    // SAFETY: a valid NUL-terminated path.
    if unsafe { libc::mkfifo(c.as_ptr(), 0o600) } != 0 {
        return Err(format!("mkfifo {}: {}", p.display(), std::io::Error::last_os_error()));
    }
    Ok(())
}

/// Sets (`on`) or clears `O_NONBLOCK` on `f`.
fn set_nonblocking(f: &File, on: bool) {
    // SAFETY: fcntl on an open descriptor.
    unsafe {
        let fl = libc::fcntl(f.as_raw_fd(), libc::F_GETFL);
        let fl = if on { fl | libc::O_NONBLOCK } else { fl & !libc::O_NONBLOCK };
        libc::fcntl(f.as_raw_fd(), libc::F_SETFL, fl);
    }
}

/// The image under QEMU, over its semihosting FIFOs.
struct Board {
    child: Child,
    dir: TempDir,
    tx: File,
    rx: File,
    spin: bool,
    buf: Vec<u8>,
    pos: usize,
    deframer: Deframer,
    heard: bool,
}

impl Board {
    /// The board behind QEMU `child`, written on `tx` and read on `rx`
    /// (non-blocking); `heard`: the board's end of `rx` is known to be open,
    /// so that an end of `rx` is the board closing it (a FIFO's reader sees
    /// ends until the image opens its write end).
    fn over(child: Child, dir: TempDir, tx: File, rx: File, spin: bool, heard: bool) -> Self {
        Self { child, dir, tx, rx, spin, buf: vec![0; 4096], pos: 0, deframer: Deframer::new(), heard }
    }

    fn start(args: &Args, append: &str) -> Result<Self> {
        if args.tt {
            return Self::start_tt(args, append);
        }
        let dir = TempDir::new()?;
        let (to, from) = (dir.0.join("to-board"), dir.0.join("from-board"));
        mkfifo(&to)?;
        mkfifo(&from)?;
        let log = File::create(dir.0.join("qemu.log")).map_err(|e| e.to_string())?;
        let log2 = log.try_clone().map_err(|e| e.to_string())?;
        let mut child = qemu_command(&args.qemu, &args.kernel, append)
            .current_dir(&dir.0)
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(log2)
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", args.qemu))?;
        // Our read end first (it opens at once); then the write end, which
        // opens once the image has opened its read end.
        let rx = OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(&from)
            .map_err(|e| format!("open {}: {e}", from.display()))?;
        let deadline = Instant::now() + Duration::from_secs(10);
        let tx = loop {
            match OpenOptions::new().write(true).custom_flags(libc::O_NONBLOCK).open(&to) {
                Ok(f) => break f,
                Err(e) if e.raw_os_error() == Some(libc::ENXIO) => {
                    if let Some(st) = child.try_wait().map_err(|e| e.to_string())? {
                        let log = std::fs::read_to_string(dir.0.join("qemu.log")).unwrap_or_default();
                        return Err(format!("QEMU ended ({st}) before opening the FIFOs: {log}"));
                    }
                    if Instant::now() > deadline {
                        let _ = child.kill();
                        return Err("the image did not open its FIFO within 10 s".into());
                    }
                    std::thread::sleep(Duration::from_micros(200));
                }
                Err(e) => return Err(format!("open {}: {e}", to.display())),
            }
        };
        set_nonblocking(&tx, false);
        Ok(Self::over(child, dir, tx, rx, args.spin, false))
    }

    /// The image on `:tt`: its records on QEMU's stdin and stdout (QEMU's
    /// own messages and the image's console go to stderr).
    fn start_tt(args: &Args, append: &str) -> Result<Self> {
        let dir = TempDir::new()?;
        let log = File::create(dir.0.join("qemu.log")).map_err(|e| e.to_string())?;
        let mut child = qemu_command(&args.qemu, &args.kernel, &format!("tt {append}"))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", args.qemu))?;
        let tx = File::from(std::os::fd::OwnedFd::from(child.stdin.take().ok_or("no stdin")?));
        let rx = File::from(std::os::fd::OwnedFd::from(child.stdout.take().ok_or("no stdout")?));
        set_nonblocking(&rx, true);
        Ok(Self::over(child, dir, tx, rx, args.spin, true))
    }

    fn send_bytes(&mut self, bytes: &[u8]) -> Result<()> {
        self.tx.write_all(bytes).map_err(|e| format!("write to the board: {e}"))
    }

    fn send(&mut self, r: &HostRecord) -> Result<()> {
        let mut b = [0u8; RECORD_MAX];
        let n = stream::encode(r, &mut b).map_err(|e| e.to_string())?;
        self.send_bytes(&b[..n])
    }

    /// The next record from the board.
    fn recv(&mut self, timeout: Duration) -> Result<BoardRecord> {
        let deadline = Instant::now() + timeout;
        let mut filled = self.pos;
        // `buf[..filled]` holds bytes not yet fed; `pos` marks them.
        loop {
            let mut start = 0;
            while start < filled {
                let (used, framed) = self.deframer.feed(&self.buf[start..filled]);
                start += used;
                match framed {
                    Some(Deframed::Record(bytes)) => {
                        let r = stream::decode::<BoardRecord>(bytes).map_err(|e| format!("from the board: {e}"));
                        self.buf.copy_within(start..filled, 0);
                        self.pos = filled - start;
                        return r;
                    }
                    Some(Deframed::TooLong) => return Err("from the board: record too long".into()),
                    None => {}
                }
            }
            filled = 0;
            self.pos = 0;
            match self.rx.read(&mut self.buf[..]) {
                Ok(0) if self.heard => return Err("the board closed its FIFO".into()),
                Ok(0) => self.wait(deadline)?,
                Ok(n) => {
                    self.heard = true;
                    filled = n;
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => self.wait(deadline)?,
                Err(e) => return Err(format!("read from the board: {e}")),
            }
        }
    }

    fn wait(&mut self, deadline: Instant) -> Result<()> {
        if Instant::now() > deadline {
            return Err("no answer from the board in time".into());
        }
        if self.spin {
            std::hint::spin_loop();
            return Ok(());
        }
        let mut p = libc::pollfd { fd: self.rx.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd.
        unsafe { libc::poll(&mut p, 1, 5) };
        if !self.heard {
            if let Some(st) = self.child.try_wait().map_err(|e| e.to_string())? {
                return Err(format!("QEMU ended ({st}): {}", self.log()));
            }
            // No writer yet: the read end reports nothing until there is.
            std::thread::sleep(Duration::from_micros(100));
        }
        Ok(())
    }

    fn log(&self) -> String {
        std::fs::read_to_string(self.dir.0.join("qemu.log")).unwrap_or_default()
    }

    /// Waits for QEMU to end.
    fn finish(mut self, timeout: Duration) -> Result<(ExitStatus, String)> {
        drop(self.tx);
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(st) = self.child.try_wait().map_err(|e| e.to_string())? {
                let log = std::fs::read_to_string(self.dir.0.join("qemu.log")).unwrap_or_default();
                return Ok((st, log));
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                return Err("QEMU did not end in time".into());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

/// The frames that arrive in tick `k`: the fixture's frame, and with `mix`
/// a deterministic share of missing, corrupt, duplicated and late ones.
fn arrivals(k: u64, mix: bool) -> Vec<Frame> {
    let own = link_frame(&sensor_frame(k, 1e-4));
    if !mix {
        return vec![own];
    }
    match k % 50 {
        7 => vec![],
        19 => {
            let mut b = own.bytes().to_vec();
            b[5] ^= 0x10;
            vec![Frame::new(&b)]
        }
        23 => vec![own, own],
        31 if k > 0 => vec![link_frame(&sensor_frame(k - 1, 1e-4)), own],
        41 => vec![Frame::new(&[0xAB; WIRE_MAX])],
        _ => vec![own],
    }
}

fn percentile(sorted: &[u32], p: f64) -> u32 {
    if sorted.is_empty() {
        return 0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

struct RunStats {
    instructions: Vec<u32>,
    handling: Vec<u32>,
    lat_ns: Vec<u32>,
    wall: Duration,
}

fn hello(config: BoardConfig) -> HostRecord {
    HostRecord::hello(config)
}

/// One lockstep run of `args.ticks` ticks, checked against the native board.
fn run(args: &Args) -> Result<RunStats> {
    let config = board_config(args.law);
    let mut board = Board::start(args, "quiet")?;
    board.send_bytes(&[0])?;
    board.send(&hello(config))?;
    match board.recv(Duration::from_secs(10))? {
        BoardRecord::Ready { protocol: PROTOCOL_VERSION, crc, .. } if crc == stream::config_crc(&config) => {}
        other => return Err(format!("handshake: {other:?}")),
    }
    let mut native = VirtualBoard::new(config).map_err(|e| e.key.to_string())?;
    let inputs: Vec<Vec<Frame>> = (0..args.ticks).map(|k| arrivals(k, args.mix)).collect();
    let mut st = RunStats {
        instructions: Vec::with_capacity(args.ticks as usize),
        handling: Vec::with_capacity(args.ticks as usize),
        lat_ns: Vec::with_capacity(args.ticks as usize),
        wall: Duration::ZERO,
    };
    let mut rec = [0u8; RECORD_MAX];
    let mut mismatches = 0u64;
    let t_start = Instant::now();
    for (k, frames) in inputs.iter().enumerate() {
        let k = k as u64;
        let t0 = Instant::now();
        let n = stream::encode(&HostRecord::Tick { tick: k, frames: Frames::from_slice(frames) }, &mut rec)
            .map_err(|e| e.to_string())?;
        board.send_bytes(&rec[..n])?;
        let answer = board.recv(Duration::from_secs(5))?;
        st.lat_ns.push(t0.elapsed().as_nanos().min(u32::MAX as u128) as u32);
        let BoardRecord::Answer { tick, frame, instructions, handling, digest: d } = answer else {
            return Err(format!("tick {k}: {answer:?}"));
        };
        let (want, report) = native.tick(k, decode_all(frames));
        let mut buf = [0u8; WIRE_MAX];
        let wn = wire::encode(&want, &mut buf).map_err(|e| e.to_string())?;
        if tick != k || frame.0.bytes() != &buf[..wn] || d != digest(&report) {
            mismatches += 1;
            if mismatches <= 5 {
                eprintln!(
                    "tick {k}: board {:?} digest {d:#x}, native {:?} digest {:#x} (force {:e})",
                    wire::decode::<wire::ActuatorFrame>(frame.0.bytes()),
                    want,
                    digest(&report),
                    report.law.force_n
                );
            }
        }
        st.instructions.push(instructions);
        st.handling.push(handling);
    }
    st.wall = t_start.elapsed();
    board.send(&HostRecord::Stop)?;
    let (status, log) = board.finish(Duration::from_secs(5))?;
    if status.code() != Some(0) {
        return Err(format!("QEMU ended with {status}: {log}"));
    }
    if mismatches > 0 {
        return Err(format!("{mismatches} of {} ticks differ from the native board", args.ticks));
    }
    Ok(st)
}

fn report(args: &Args, st: &RunStats) {
    let mut ins = st.instructions.clone();
    ins.sort_unstable();
    let mut han = st.handling.clone();
    han.sort_unstable();
    let mut lat = st.lat_ns.clone();
    lat.sort_unstable();
    println!(
        "{} ticks ({:?}{}{}): all answers bit-identical to the native board",
        args.ticks,
        args.law,
        if args.mix { ", mixed faults" } else { "" },
        match (args.tt, args.spin) {
            (false, false) => ", FIFOs, host polls",
            (false, true) => ", FIFOs, host spins",
            (true, false) => ", :tt, host polls",
            (true, true) => ", :tt, host spins",
        }
    );
    println!(
        "  controller tick, instructions: min {} p50 {} p99 {} max {}",
        ins[0],
        percentile(&ins, 0.5),
        percentile(&ins, 0.99),
        ins[ins.len() - 1]
    );
    println!(
        "  whole record,    instructions: min {} p50 {} p99 {} max {}",
        han[0],
        percentile(&han, 0.5),
        percentile(&han, 0.99),
        han[han.len() - 1]
    );
    println!(
        "  lockstep wall: {:.1} us/tick mean; round trip p50 {:.1} us, p99 {:.1} us, max {:.1} us",
        st.wall.as_secs_f64() * 1e6 / args.ticks as f64,
        percentile(&lat, 0.5) as f64 / 1e3,
        percentile(&lat, 0.99) as f64 / 1e3,
        lat[lat.len() - 1] as f64 / 1e3
    );
}

/// Refusals, exits and the panic path.
fn faults(args: &Args) -> Result<()> {
    let config = board_config(LawKind::Velocity);
    let timeout = Duration::from_secs(5);
    let mut b = Board::start(args, "quiet")?;
    let expect = |got: BoardRecord, want: Refusal, what: &str| -> Result<()> {
        match got {
            BoardRecord::Refused { reason } if reason == want => {
                println!("  {what}: refused, {reason:?}");
                Ok(())
            }
            other => Err(format!("{what}: {other:?}, expected {want:?}")),
        }
    };
    // A tick before any Hello.
    b.send(&HostRecord::Tick { tick: 0, frames: Frames::default() })?;
    expect(b.recv(timeout)?, Refusal::NoSession, "tick before hello")?;
    // Wrong protocol version.
    b.send(&HostRecord::Hello { protocol: PROTOCOL_VERSION + 1, crc: stream::config_crc(&config), config })?;
    expect(b.recv(timeout)?, Refusal::Protocol { board: PROTOCOL_VERSION, host: PROTOCOL_VERSION + 1 }, "hello v+1")?;
    // A future Hello whose body this version cannot read.
    // Postcard [0 (Hello), 7 (version), 1, 0xFF], COBS-encoded.
    b.send_bytes(&[0x01, 0x04, 0x07, 0x01, 0xFF, 0x00])?;
    expect(b.recv(timeout)?, Refusal::Protocol { board: PROTOCOL_VERSION, host: 7 }, "hello v7, unknown body")?;
    // Garbage.
    let mut x = 0x9E37_79B9u32;
    let junk: Vec<u8> = (0..200)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            (x as u8) | 1
        })
        .chain([0])
        .collect();
    b.send_bytes(&junk)?;
    expect(b.recv(timeout)?, Refusal::Malformed, "200 bytes of garbage")?;
    // Too long.
    let mut long = vec![0x55u8; RECORD_MAX + 100];
    long.push(0);
    b.send_bytes(&long)?;
    expect(b.recv(timeout)?, Refusal::TooLong, "an overlong record")?;
    // A configuration damaged on the line that still decodes: its CRC is stale.
    let mut damaged = config;
    damaged.law.velocity_gain_n_s_m *= 2.0;
    b.send(&HostRecord::Hello { protocol: PROTOCOL_VERSION, crc: stream::config_crc(&config), config: damaged })?;
    expect(b.recv(timeout)?, Refusal::Malformed, "a damaged configuration")?;
    // A configuration the law refuses.
    let mut bad = config;
    bad.law.observer_gains = [3.0, 0.1];
    b.send(&hello(bad))?;
    expect(
        b.recv(timeout)?,
        Refusal::Config { key: stream::KeyName::new("controller.observer_hz") },
        "unstable observer",
    )?;
    // A good session, garbage in the middle, the session goes on.
    b.send(&hello(config))?;
    match b.recv(timeout)? {
        BoardRecord::Ready { protocol, build, crc } if crc == stream::config_crc(&config) => {
            println!("  good hello: ready, protocol {protocol}, build {:?}", String::from_utf8_lossy(&build))
        }
        other => return Err(format!("good hello: {other:?}")),
    }
    let mut native = VirtualBoard::new(config).map_err(|e| e.key.to_string())?;
    for k in 0..20u64 {
        if k == 10 {
            b.send_bytes(&[0x02, 0x01, 0x02, 0x00])?;
            expect(b.recv(timeout)?, Refusal::Malformed, "garbage mid-session")?;
        }
        let frames = vec![link_frame(&sensor_frame(k, 1e-4))];
        b.send(&HostRecord::Tick { tick: k, frames: Frames::from_slice(&frames) })?;
        let BoardRecord::Answer { frame, .. } = b.recv(timeout)? else { return Err(format!("tick {k}: no answer")) };
        let (want, _) = native.tick(k, decode_all(&frames));
        if wire::decode::<wire::ActuatorFrame>(frame.0.bytes()) != Ok(want) {
            return Err(format!("tick {k} after garbage differs"));
        }
    }
    println!("  20 ticks around the garbage: answered as the native board");
    b.send(&HostRecord::Stop)?;
    let (st, _) = b.finish(timeout)?;
    println!("  stop: QEMU exit {:?}", st.code());
    if st.code() != Some(0) {
        return Err("stop did not exit 0".into());
    }
    // The host goes away: the image sees the end of its FIFO.
    let mut b = Board::start(args, "quiet")?;
    b.send(&hello(config))?;
    let _ = b.recv(timeout)?;
    let (st, _) = b.finish(timeout)?;
    println!("  host closes its FIFO: QEMU exit {:?}", st.code());
    if st.code() != Some(3) {
        return Err("closing the FIFO did not exit 3".into());
    }
    // The panic path.
    let out =
        qemu_command(&args.qemu, &args.kernel, "panic").stdin(Stdio::null()).output().map_err(|e| e.to_string())?;
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    println!("  panic: QEMU exit {:?}, said {:?}", out.status.code(), text.trim());
    if out.status.code() != Some(101) {
        return Err("the panic did not exit 101".into());
    }
    Ok(())
}

/// A short session over USART1 through a pty.
fn serial_pty(args: &Args) -> Result<()> {
    let mut child = Command::new(&args.qemu)
        .args(["-M", "netduinoplus2", "-nographic", "-monitor", "none", "-serial", "pty"])
        .args(["-icount", "shift=0", "-semihosting-config", "enable=on,target=native", "-kernel"])
        .arg(&args.kernel)
        .args(["-append", "serial quiet"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| e.to_string())?;
    // QEMU says "char device redirected to /dev/pts/N (label serial0)" on
    // its stdout (the image's semihosting console is its stderr).
    let mut err = child.stdout.take().ok_or("no stdout")?;
    let mut seen = Vec::new();
    let pts = loop {
        let mut b = [0u8; 256];
        let n = err.read(&mut b).map_err(|e| e.to_string())?;
        if n == 0 {
            return Err(format!("QEMU said: {}", String::from_utf8_lossy(&seen)));
        }
        seen.extend_from_slice(&b[..n]);
        let s = String::from_utf8_lossy(&seen);
        if let Some(i) = s.find("/dev/pts/") {
            let rest = &s[i..];
            if let Some(end) = rest.find(|c: char| c.is_whitespace()) {
                break rest[..end].to_string();
            }
        }
    };
    let mut tty = OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY)
        .open(&pts)
        .map_err(|e| format!("{pts}: {e}"))?;
    // Raw mode: no echo, no line editing, no CR/LF translation.
    // SAFETY: termios calls on an open tty.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        libc::tcgetattr(tty.as_raw_fd(), &mut t);
        libc::cfmakeraw(&mut t);
        libc::tcsetattr(tty.as_raw_fd(), libc::TCSANOW, &t);
    }
    let config = board_config(LawKind::Velocity);
    let send = |tty: &mut File, r: &HostRecord| -> Result<()> {
        let mut b = [0u8; RECORD_MAX];
        let n = stream::encode(r, &mut b).map_err(|e| e.to_string())?;
        tty.write_all(&b[..n]).map_err(|e| e.to_string())
    };
    let mut d = Deframer::new();
    // The next record, or None after `timeout` without one.
    let mut recv = |tty: &mut File, timeout: Duration| -> Result<Option<BoardRecord>> {
        let deadline = Instant::now() + timeout;
        let mut b = [0u8; 1];
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            let mut p = libc::pollfd { fd: tty.as_raw_fd(), events: libc::POLLIN, revents: 0 };
            // SAFETY: one valid pollfd.
            if unsafe { libc::poll(&mut p, 1, left.as_millis().max(1) as i32) } <= 0 {
                continue;
            }
            let n = tty.read(&mut b).map_err(|e| e.to_string())?;
            if n == 0 {
                return Err("pty closed".into());
            }
            if let (_, Some(Deframed::Record(bytes))) = d.feed(&b[..n]) {
                return stream::decode::<BoardRecord>(bytes).map(Some).map_err(|e| e.to_string());
            }
        }
    };
    // QEMU reads the pty only once it has seen it opened (it checks once a
    // second); what was written before is lost. So the Hello is repeated
    // (each after a delimiter) until one is answered; each starts the same
    // fresh session, and the answers to the others are drained.
    let t_hs = Instant::now();
    loop {
        tty.write_all(&[0]).map_err(|e| e.to_string())?;
        send(&mut tty, &hello(config))?;
        match recv(&mut tty, Duration::from_millis(250))? {
            Some(BoardRecord::Ready { .. }) => break,
            Some(other) => return Err(format!("serial handshake: {other:?}")),
            None if t_hs.elapsed() > Duration::from_secs(10) => return Err("no answer over the pty".into()),
            None => {}
        }
    }
    while recv(&mut tty, Duration::from_millis(300))?.is_some() {}
    println!("serial handshake after {:.2} s", t_hs.elapsed().as_secs_f64());
    let mut native = VirtualBoard::new(config).map_err(|e| e.key.to_string())?;
    let n = 200u64;
    let t0 = Instant::now();
    for k in 0..n {
        let frames = vec![link_frame(&sensor_frame(k, 1e-4))];
        send(&mut tty, &HostRecord::Tick { tick: k, frames: Frames::from_slice(&frames) })?;
        let Some(BoardRecord::Answer { frame, .. }) = recv(&mut tty, Duration::from_secs(5))? else {
            return Err(format!("serial tick {k}: no answer"));
        };
        let (want, _) = native.tick(k, decode_all(&frames));
        if wire::decode::<wire::ActuatorFrame>(frame.0.bytes()) != Ok(want) {
            return Err(format!("serial tick {k} differs"));
        }
    }
    let per = t0.elapsed().as_secs_f64() * 1e6 / n as f64;
    send(&mut tty, &HostRecord::Stop)?;
    let st = child.wait().map_err(|e| e.to_string())?;
    println!("serial (USART1 over a pty): {n} ticks bit-identical, {per:.0} us/tick, QEMU exit {:?}", st.code());
    Ok(())
}

fn main() {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("mill-board-driver: {e}");
            std::process::exit(2);
        }
    };
    let result = (|| -> Result<()> {
        if args.faults {
            println!("faults:");
            return faults(&args);
        }
        if args.serial_pty {
            return serial_pty(&args);
        }
        let mut first: Option<Vec<u32>> = None;
        for r in 0..args.runs {
            let st = run(&args)?;
            report(&args, &st);
            match &first {
                None => first = Some(st.instructions.clone()),
                Some(f) if *f == st.instructions && r > 0 => {
                    println!("  run {}: instruction counts identical to run 1, tick for tick", r + 1)
                }
                Some(f) => {
                    let diff = f.iter().zip(&st.instructions).filter(|(a, b)| a != b).count();
                    return Err(format!("run {}: {diff} ticks' instruction counts differ from run 1", r + 1));
                }
            }
        }
        Ok(())
    })();
    if let Err(e) = result {
        eprintln!("mill-board-driver: {e}");
        std::process::exit(1);
    }
}
