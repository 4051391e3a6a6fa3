//! A board on a serial line, a [`Transport`](super::Transport): a tty
//! (`/dev/ttyACM0` of a USB CDC port, `/dev/ttyUSB0` of a USB-UART, a pty of
//! QEMU's `-serial pty`) in raw mode at `--baud`, speaking
//! `firmware::stream` through [`BoardLink`].
//!
//! The line is lossy: [`BoardLink`] counts a lost answer as a missing
//! actuator frame (after `link.serial_answer_timeout_s`) and a damaged one
//! as corrupt, and goes on; `link.timeout_s` of silence is a failed board.
//! The `Hello` is repeated every 250 ms until answered (a pty drops what is
//! written before QEMU has seen it opened; a board may still be booting).

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use firmware::BoardConfig;

use super::board::{BoardLink, Port};
use super::LinkError;
use crate::scenario::LinkTiming;

/// The serial transport: [`BoardLink`] over [`Serial`].
pub type SerialBoard = BoardLink<Serial>;

/// The options of a serial link.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SerialOptions {
    /// The tty.
    pub device: PathBuf,
    /// Its speed (ignored by ptys and USB CDC ports).
    pub baud: u32,
}

/// Opens the line of `opts` and greets the board.
pub fn start(
    opts: &SerialOptions,
    config: &BoardConfig,
    ticks: u64,
    timing: &LinkTiming,
) -> Result<SerialBoard, LinkError> {
    BoardLink::start(Serial::open(&opts.device, opts.baud)?, "serial", config, ticks, timing)
}

/// The termios speed of `baud`.
fn speed(baud: u32) -> Option<libc::speed_t> {
    Some(match baud {
        9600 => libc::B9600,
        19_200 => libc::B19200,
        38_400 => libc::B38400,
        57_600 => libc::B57600,
        115_200 => libc::B115200,
        230_400 => libc::B230400,
        460_800 => libc::B460800,
        921_600 => libc::B921600,
        1_000_000 => libc::B1000000,
        2_000_000 => libc::B2000000,
        3_000_000 => libc::B3000000,
        4_000_000 => libc::B4000000,
        _ => return None,
    })
}

/// A tty in raw mode.
pub struct Serial {
    tty: File,
    device: PathBuf,
}

impl Serial {
    /// Opens `device` (not as the controlling terminal, non-blocking), sets
    /// raw mode, 8N1 and `baud`, and drops what the line held.
    pub fn open(device: &Path, baud: u32) -> Result<Self, LinkError> {
        let bad = |why: String| LinkError::input(format!("--device {}: {why}", device.display()));
        let speed = speed(baud).ok_or_else(|| {
            LinkError::input(format!(
                "--baud {baud}: one of 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600, 1000000, 2000000, 3000000, 4000000"
            ))
        })?;
        let tty = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
            .open(device)
            .map_err(|e| bad(crate::text::io_reason(&e)))?;
        let fd = tty.as_raw_fd();
        // SAFETY: termios calls on an open descriptor, on a zeroed struct they fill.
        unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            if libc::tcgetattr(fd, &mut t) != 0 {
                return Err(bad(format!(
                    "not a serial line ({})",
                    crate::text::io_reason(&std::io::Error::last_os_error())
                )));
            }
            // No echo, no line editing, no CR/LF translation, 8 bits.
            libc::cfmakeraw(&mut t);
            t.c_cflag |= libc::CLOCAL | libc::CREAD;
            t.c_cflag &= !(libc::CSTOPB | libc::PARENB | libc::CRTSCTS);
            t.c_cc[libc::VMIN] = 0;
            t.c_cc[libc::VTIME] = 0;
            libc::cfsetispeed(&mut t, speed);
            libc::cfsetospeed(&mut t, speed);
            if libc::tcsetattr(fd, libc::TCSANOW, &t) != 0 {
                return Err(bad(format!(
                    "cannot set raw mode: {}",
                    crate::text::io_reason(&std::io::Error::last_os_error())
                )));
            }
            libc::tcflush(fd, libc::TCIOFLUSH);
        }
        Ok(Self { tty, device: device.to_path_buf() })
    }

    fn wait(&self, events: libc::c_short, ms: i32) -> libc::c_short {
        let mut p = libc::pollfd { fd: self.tty.as_raw_fd(), events, revents: 0 };
        // SAFETY: one valid pollfd.
        unsafe { libc::poll(&mut p, 1, ms) };
        p.revents
    }

    fn gone(&self, what: &str) -> LinkError {
        LinkError::peer(format!("{}: {what}", self.who()))
    }
}

impl Port for Serial {
    fn write_all(&mut self, mut bytes: &[u8]) -> Result<(), LinkError> {
        let until = Instant::now() + Duration::from_secs(1);
        while !bytes.is_empty() {
            match self.tty.write(bytes) {
                Ok(n) => bytes = &bytes[n..],
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    // The line is slower than the host: wait for room.
                    if Instant::now() > until {
                        return Err(self.gone("the line takes no bytes (flow stopped for 1 s)"));
                    }
                    self.wait(libc::POLLOUT, 10);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(self.gone(&format!("writing failed: {e}"))),
            }
        }
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, LinkError> {
        loop {
            match self.tty.read(buf) {
                Ok(n) if n > 0 => return Ok(n),
                // VMIN = 0: no bytes now (a hang-up shows in poll).
                Ok(_) => {}
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                // EIO: the other end of a pty closed, a USB port went away.
                Err(e) => return Err(self.gone(&format!("the line failed: {e} (the board or its emulator ended)"))),
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(0);
            }
            let ms = (deadline - now).as_millis().clamp(1, 10) as i32;
            let ev = self.wait(libc::POLLIN, ms);
            if ev & (libc::POLLHUP | libc::POLLERR) != 0 && ev & libc::POLLIN == 0 {
                return Err(self.gone("the line hung up (the board or its emulator ended)"));
            }
        }
    }

    fn who(&self) -> String {
        format!("the board on {}", self.device.display())
    }

    fn lossy(&self) -> bool {
        true
    }

    fn hello_every(&self) -> Option<Duration> {
        Some(Duration::from_millis(250))
    }

    fn close(&mut self, _grace: Duration) {
        // Let the Stop go out before the descriptor closes.
        // SAFETY: tcdrain on an open descriptor.
        unsafe { libc::tcdrain(self.tty.as_raw_fd()) };
    }
}
