//! `mill-board`: the controller firmware ([`firmware::board::VirtualBoard`],
//! the same code the host runs) as a Cortex-M4F image for the STM32F405,
//! run under QEMU's `netduinoplus2`, speaking the records of
//! [`firmware::stream`] with a host process.
//!
//! Built with the `hardware` feature (a real board): the link is USART1,
//! there is no semihosting at all (no command line, no console, no exit: a
//! board without a debugger attached would stop at the first semihosting
//! `bkpt`), and after `Stop` the image waits for the next `Hello`, so that
//! one flashing serves many runs. A panic or fault halts the core.
//!
//! Under QEMU (the default build) the link is chosen at boot from the
//! semihosting command line (QEMU's `-append`, or
//! `-semihosting-config …,arg=…`), so one image serves every case:
//!
//! - default: two host FIFOs by semihosting, `to-board` (read) and
//!   `from-board` (write), paths relative to QEMU's working directory, or
//!   `in=PATH out=PATH`. Opened in that order; the host opens them in the
//!   same order.
//! - `serial`: USART1 (QEMU's first `-serial`), one byte per poll.
//! - `calibrate`: prints the counters' deltas over known instruction blocks
//!   and exits.
//! - `quiet`: no banner on the console.
//! - `panic`: panics at once (tests the panic path: message, exit 101).
//!
//! The configuration comes in the first record (`Hello`); the image then
//! answers every `Tick` with the actuator frame and the instructions the
//! tick took (see [`counter`]). On `Stop` it exits 0; when the host closes
//! its FIFO, 3; on a panic or fault, it prints why and exits 101–103
//! (semihosting SYS_EXIT_EXTENDED, so QEMU ends with that status).
#![no_std]
#![no_main]

mod board;
mod counter;
mod semi;

use core::fmt::Write;
use core::panic::PanicInfo;

use cortex_m_rt::{entry, exception, ExceptionFrame};
use firmware::stream::{Deframer, Reply, Session, BUILD_ID_LEN, RECORD_MAX};

use semi::Line;

/// The build id of `Ready`: the package name and version, zero-padded.
const BUILD: [u8; BUILD_ID_LEN] = {
    let s = concat!("mill-board ", env!("CARGO_PKG_VERSION")).as_bytes();
    let mut b = [0u8; BUILD_ID_LEN];
    let mut i = 0;
    while i < s.len() && i < BUILD_ID_LEN {
        b[i] = s[i];
        i += 1;
    }
    b
};

/// Where the records travel.
enum Link {
    /// Two host files (FIFOs) by semihosting.
    Fifo { rx: usize, tx: usize },
    /// USART1.
    Serial,
}

impl Link {
    /// Some bytes (at least one), or 0 when the host closed the link.
    fn read(&mut self, buf: &mut [u8]) -> usize {
        match self {
            Link::Fifo { rx, .. } => semi::read(*rx, buf),
            Link::Serial => {
                // QEMU hands the USART a byte per turn of its main loop.
                board::usart1_wait();
                buf[0] = board::usart1_read();
                1
            }
        }
    }

    fn write(&mut self, bytes: &[u8]) -> bool {
        match self {
            Link::Fifo { tx, .. } => semi::write(*tx, bytes),
            Link::Serial => {
                for &b in bytes {
                    while !board::usart1_can_write() {}
                    board::usart1_write(b);
                }
                true
            }
        }
    }
}

/// What the command line asks for.
struct Options {
    serial: bool,
    calibrate: bool,
    quiet: bool,
    panic: bool,
    rx: [u8; 96],
    tx: [u8; 96],
}

/// `path` with a NUL, into `buf` (cut at 95 bytes).
fn set_path(buf: &mut [u8; 96], path: &[u8]) {
    let n = path.len().min(buf.len() - 1);
    *buf = [0; 96];
    buf[..n].copy_from_slice(&path[..n]);
}

fn options() -> Options {
    // The real board: USART1, and no command line to read.
    let serial = cfg!(feature = "hardware");
    let mut o = Options { serial, calibrate: false, quiet: serial, panic: false, rx: [0; 96], tx: [0; 96] };
    set_path(&mut o.rx, b"to-board");
    set_path(&mut o.tx, b"from-board");
    let mut line = [0u8; 256];
    let n = semi::cmdline(&mut line);
    for word in line[..n].split(|&b| b == b' ').filter(|w| !w.is_empty()) {
        match word {
            b"serial" => o.serial = true,
            b"tt" => {
                set_path(&mut o.rx, b":tt");
                set_path(&mut o.tx, b":tt");
            }
            b"calibrate" => o.calibrate = true,
            b"quiet" => o.quiet = true,
            b"panic" => o.panic = true,
            _ if word.starts_with(b"in=") => set_path(&mut o.rx, &word[3..]),
            _ if word.starts_with(b"out=") => set_path(&mut o.tx, &word[4..]),
            _ => {} // the kernel's name, or words for someone else
        }
    }
    o
}

fn nul_len(p: &[u8]) -> usize {
    p.iter().position(|&b| b == 0).map_or(p.len(), |i| i + 1)
}

#[entry]
fn main() -> ! {
    board::init();
    counter::init();
    let o = options();
    let mut line = Line::new();
    if o.panic {
        panic!("asked for by the command line");
    }
    if o.calibrate {
        let overhead = counter::overhead();
        let c = counter::calibrate();
        let _ = write!(
            line,
            "calibrate: back-to-back TIM2 {overhead}; nops 0/100/1000 -> TIM2 {}/{}/{}, SysTick {}/{}/{}; \
             FPU {}, FPSCR {:#010x}",
            c[0].0,
            c[1].0,
            c[2].0,
            c[0].1,
            c[1].1,
            c[2].1,
            board::fpu_enabled(),
            board::fpscr()
        );
        line.print();
        semi::exit(0);
    }
    let mut link = if o.serial {
        board::usart1_init();
        Link::Serial
    } else {
        let Some(rx) = semi::open(&o.rx[..nul_len(&o.rx)], semi::Mode::Read) else {
            let _ = write!(line, "mill-board: cannot open the host FIFO for reading");
            line.print();
            semi::exit(4);
        };
        let Some(tx) = semi::open(&o.tx[..nul_len(&o.tx)], semi::Mode::Write) else {
            let _ = write!(line, "mill-board: cannot open the host FIFO for writing");
            line.print();
            semi::exit(4);
        };
        Link::Fifo { rx, tx }
    };
    if !o.quiet {
        let _ = write!(
            line,
            "mill-board {}: link {}, FPU {}, FPSCR {:#010x}, counter TIM2 (overhead {})",
            env!("CARGO_PKG_VERSION"),
            if o.serial { "USART1" } else { "semihosting FIFOs" },
            if board::fpu_enabled() { "on" } else { "OFF" },
            board::fpscr(),
            counter::overhead()
        );
        line.print();
    }
    if cfg!(feature = "hardware") {
        // No one to exit to: each `Stop` ends a session, the next `Hello`
        // starts one (a fresh board).
        loop {
            serve(&mut link);
        }
    }
    let code = serve(&mut link);
    semi::exit(code)
}

/// Answers records until the host says stop (0) or goes (3).
fn serve(link: &mut Link) -> u32 {
    let mut session = Session::new(counter::tim2, counter::overhead(), BUILD);
    let mut deframer = Deframer::new();
    let mut rx = [0u8; 512];
    let mut out = [0u8; RECORD_MAX];
    loop {
        let n = link.read(&mut rx);
        if n == 0 {
            return 3;
        }
        let mut rest = &rx[..n];
        while !rest.is_empty() {
            let (used, framed) = deframer.feed(rest);
            rest = &rest[used..];
            let Some(framed) = framed else { break };
            match session.handle(framed, &mut out) {
                Reply::Send(len) => {
                    if !link.write(&out[..len]) {
                        return 3;
                    }
                }
                Reply::Stop => return 0,
            }
        }
    }
}

#[panic_handler]
fn panic(info: &PanicInfo) -> ! {
    let mut line = Line::new();
    let _ = write!(line, "mill-board: panic: {info}");
    line.print();
    semi::exit(101)
}

#[exception]
unsafe fn HardFault(frame: &ExceptionFrame) -> ! {
    let mut line = Line::new();
    let _ = write!(line, "mill-board: HardFault at pc {:#010x}", frame.pc());
    line.print();
    semi::exit(102)
}

#[exception]
unsafe fn DefaultHandler(irq: i16) {
    let mut line = Line::new();
    let _ = write!(line, "mill-board: unexpected exception {irq}");
    line.print();
    semi::exit(103)
}
