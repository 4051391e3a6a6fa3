//! The board image under QEMU, a [`Transport`](super::Transport):
//! `mill-board` (`firmware/image`) on `qemu-system-arm -M netduinoplus2`,
//! its records on the image's `:tt` (QEMU's stdin and stdout), through
//! [`BoardLink`].
//!
//! - The image is found in `MILL_BOARD_IMAGE`, else built on first use
//!   (`cargo build --release` in `firmware/image`, again when a source of
//!   the board is newer than it). QEMU is `MILL_QEMU`, else
//!   `qemu-system-arm` on the path. Either missing, or the image's target,
//!   is exit 2 with the install hint.
//! - The child is watched: a QEMU that exits is noticed at the next read
//!   (its pipe closes), one that does not answer within `link.timeout_s` is
//!   hung; both are `LinkError::peer` naming `qemu-system-arm (pid N)` with
//!   what the image said last on its console (QEMU's stderr).
//! - It is always reaped: `Stop` at the end (the image exits 0), a kill on
//!   any failure or drop. QEMU runs in its own process group (a Ctrl-C at
//!   the terminal reaches only the host, which stops it cleanly) and dies
//!   with the host (`PR_SET_PDEATHSIG`), so no QEMU outlives a run.
//! - Semihosting `SYS_READ` blocks inside QEMU with its big lock held: a
//!   SIGTERM is not acted on while the image waits for a record, so the
//!   host ends QEMU with `Stop`, by closing its stdin (exit 3), or SIGKILL.

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, OwnedFd};
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use firmware::BoardConfig;

use super::board::{BoardLink, Port};
use super::LinkError;
use crate::scenario::LinkTiming;

/// The QEMU transport: [`BoardLink`] over [`Qemu`].
pub type QemuBoard = BoardLink<Qemu>;

/// The emulator.
pub const QEMU: &str = "qemu-system-arm";

/// The board's target.
pub const TARGET: &str = "thumbv7em-none-eabihf";

/// How to install QEMU.
pub const QEMU_HINT: &str = "apt-get install qemu-system-arm (QEMU 7.2 or newer)";

/// How to install the board's target.
pub const TARGET_HINT: &str = "rustup target add thumbv7em-none-eabihf";

/// Console bytes kept for messages.
const CONSOLE_KEEP: usize = 2048;

/// Starts the image under QEMU and greets it.
pub fn start(config: &BoardConfig, ticks: u64, timing: &LinkTiming) -> Result<QemuBoard, LinkError> {
    // The user's settings before any work: the image they named (checked,
    // never built), then their QEMU; no image is built for a QEMU that
    // cannot run.
    let named = match std::env::var_os("MILL_BOARD_IMAGE") {
        Some(_) => Some(board_image()?),
        None => None,
    };
    check_qemu_setting()?;
    let image = match named {
        Some(image) => image,
        None => board_image()?,
    };
    let qemu = Qemu::spawn(&image)?;
    BoardLink::start(qemu, "qemu", config, ticks, timing)
}

/// `firmware/image` of this source tree.
fn image_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware/image")
}

/// The QEMU binary (`MILL_QEMU` or `qemu-system-arm`).
fn qemu_binary() -> String {
    std::env::var("MILL_QEMU").unwrap_or_else(|_| QEMU.into())
}

/// `MILL_QEMU`, when set, as a program that can run: a folder, a file
/// that is not executable or not there is the user's setting to fix (exit
/// 2), named with what is allowed. A bare name is looked up on the path.
pub fn check_qemu_setting() -> Result<(), LinkError> {
    let Some(value) = std::env::var_os("MILL_QEMU") else { return Ok(()) };
    let path = PathBuf::from(&value);
    let bad = |why: &str| {
        LinkError::input(format!(
            "MILL_QEMU={}: {why}; set it to the qemu-system-arm program (or unset it to take {QEMU} from the path)",
            crate::text::clip(&path.display().to_string())
        ))
    };
    if value.is_empty() {
        return Err(bad("empty"));
    }
    if !value.as_encoded_bytes().contains(&b'/') {
        // A bare name, looked up on the path here: before any image is built.
        let found = std::env::var_os("PATH").is_some_and(|dirs| {
            std::env::split_paths(&dirs).any(|d| {
                let p = d.join(&value);
                p.is_file()
                    && std::ffi::CString::new(p.as_os_str().as_encoded_bytes())
                        // SAFETY: access(2) on a NUL-terminated path.
                        .is_ok_and(|c| unsafe { libc::access(c.as_ptr(), libc::X_OK) } == 0)
            })
        });
        return if found { Ok(()) } else { Err(bad("not found on the path")) };
    }
    let meta = std::fs::metadata(&path).map_err(|e| {
        let why = crate::text::io_reason(&e);
        match e.kind() {
            std::io::ErrorKind::NotFound => bad(&format!("{why} (to install QEMU: {QEMU_HINT})")),
            _ => bad(&why),
        }
    })?;
    if meta.is_dir() {
        return Err(bad("a folder, not a program"));
    }
    let c = std::ffi::CString::new(value.as_encoded_bytes()).map_err(|_| bad("a NUL in the path"))?;
    // SAFETY: access(2) on a NUL-terminated path.
    if !meta.is_file() || unsafe { libc::access(c.as_ptr(), libc::X_OK) } != 0 {
        return Err(bad("not an executable file"));
    }
    Ok(())
}

/// Whether QEMU and the image can be had here (for tests and `bench`):
/// `Err` says what is missing and how to install it.
pub fn available() -> Result<(), String> {
    check_qemu_setting().map_err(|e| e.message)?;
    match Command::new(qemu_binary()).arg("--version").stdout(Stdio::null()).stderr(Stdio::piped()).output() {
        Ok(o) if o.status.success() => {}
        Ok(o) => {
            return Err(format!(
                "{} --version failed ({}){}",
                qemu_binary(),
                o.status,
                Some(crate::text::said(&o.stderr, 1))
                    .filter(|s| !s.is_empty())
                    .map_or(String::new(), |s| format!(": {s}"))
            ))
        }
        Err(_) => return Err(format!("{} is not installed: {QEMU_HINT}", qemu_binary())),
    }
    if std::env::var_os("MILL_BOARD_IMAGE").is_none() && !target_installed() {
        let built = image_dir().join("target").join(TARGET).join("release/mill-board");
        if !built.is_file() {
            return Err(format!("the {TARGET} target is not installed: {TARGET_HINT}"));
        }
    }
    Ok(())
}

/// Whether the Rust toolchain that builds `firmware/image` has its target.
fn target_installed() -> bool {
    let Ok(out) = Command::new("rustc").current_dir(image_dir()).args(["--print", "sysroot"]).output() else {
        return false;
    };
    let sysroot = String::from_utf8_lossy(&out.stdout).trim().to_string();
    Path::new(&sysroot).join("lib/rustlib").join(TARGET).is_dir()
}

/// Whether a source of the board is newer than the image at `image`.
fn stale(image: &Path) -> bool {
    let root = image_dir();
    let sources = [
        root.join("src"),
        root.join("../src"),
        root.join("../../shared/src"),
        root.join("Cargo.toml"),
        root.join("memory.x"),
        root.join("../Cargo.toml"),
        root.join("../../shared/Cargo.toml"),
    ];
    crate::artifact::stale(image, &sources)
}

/// The board image: `MILL_BOARD_IMAGE`, or `firmware/image`'s release
/// build, built with cargo when missing or older than its sources.
pub fn board_image() -> Result<PathBuf, LinkError> {
    if let Some(p) = std::env::var_os("MILL_BOARD_IMAGE") {
        let p = PathBuf::from(p);
        check_elf(&p).map_err(|why| LinkError::input(format!("MILL_BOARD_IMAGE={}: {why}", p.display())))?;
        return Ok(p);
    }
    let dir = image_dir();
    let image = dir.join("target").join(TARGET).join("release/mill-board");
    let missing = !image.is_file();
    if !missing && !stale(&image) {
        return Ok(image);
    }
    if !dir.join("Cargo.toml").is_file() {
        return match missing {
            true => Err(LinkError::input(format!(
                "no board image: {} is not there and no source tree to build it; set MILL_BOARD_IMAGE",
                image.display()
            ))),
            false => Ok(image),
        };
    }
    if !target_installed() {
        return match missing {
            true => Err(LinkError::input(format!("building the board image needs the {TARGET} target: {TARGET_HINT}"))),
            // A stale image is still an image; rebuilding needs the target.
            false => Ok(image),
        };
    }
    ipc::errln!(
        "mill-host: building the board image mill-board ({}) …",
        if missing { "first use" } else { "sources changed" }
    );
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(cargo)
        .current_dir(&dir)
        .args(["build", "-q", "--release"])
        // The image's own .cargo/config.toml sets its target and link
        // script: settings meant for the host's build must not replace them.
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("CARGO_BUILD_TARGET")
        .status()
        .map_err(|e| LinkError::local(format!("cannot start cargo to build the board image: {e}")))?;
    if !status.success() || !image.is_file() {
        return Err(LinkError::local(format!(
            "building the board image in {} failed (see the cargo output above)",
            dir.display()
        )));
    }
    Ok(image)
}

/// Whether `path` is a 32-bit little-endian ARM ELF executable.
fn check_elf(path: &Path) -> Result<(), String> {
    if path.is_dir() {
        return Err("a folder, not a board image; set it to the mill-board ELF file (or unset it to build one)".into());
    }
    let mut head = [0u8; 20];
    let mut f = std::fs::File::open(path).map_err(|e| crate::text::io_reason(&e))?;
    f.read_exact(&mut head).map_err(|_| "not a board image (too short for an ELF file)".to_string())?;
    if &head[..4] != b"\x7fELF" {
        return Err("not a board image (not an ELF file)".into());
    }
    // EI_CLASS 1 (32-bit), EI_DATA 1 (little endian), e_machine 40 (ARM).
    if head[4] != 1 || head[5] != 1 || u16::from_le_bytes([head[18], head[19]]) != 40 {
        return Err("not a board image (an ELF file, but not for 32-bit ARM)".into());
    }
    Ok(())
}

/// The one QEMU command line of the board image (every launch here and in
/// the tests is this one): `netduinoplus2`, one instruction per virtual
/// nanosecond (`-icount shift=0`: the image's instruction counts), native
/// semihosting (the image's command line, console, files and exit status).
/// `usart`: USART1 on a pty that QEMU names on its stdout (`-serial pty`)
/// instead of none; `words`: the image's boot words (`-append`).
pub fn command(image: &Path, usart: bool, words: &str) -> Command {
    let mut cmd = Command::new(qemu_binary());
    cmd.args(["-M", "netduinoplus2", "-nographic", "-monitor", "none", "-serial", if usart { "pty" } else { "none" }])
        .args(["-icount", "shift=0", "-semihosting-config", "enable=on,target=native", "-kernel"])
        .arg(image)
        .args(["-append", words]);
    cmd
}

/// The image on USART1 (`command(image, true, "serial …")`): QEMU and the
/// pty it named (`char device redirected to /dev/pts/N`), which a
/// [`super::serial::Serial`] opens. The caller reaps the child.
pub fn spawn_usart(image: &Path, words: &str) -> Result<(Child, PathBuf), LinkError> {
    let mut child = command(image, true, &format!("serial {words}"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| spawn_error(&e))?;
    let Some(mut out) = child.stdout.take() else {
        let _ = child.kill();
        let _ = child.wait();
        return Err(LinkError::local("QEMU's stdout".into()));
    };
    let mut said = Vec::new();
    loop {
        let mut b = [0u8; 256];
        let n = out.read(&mut b).unwrap_or(0);
        if n == 0 {
            let _ = child.kill();
            let _ = child.wait();
            return Err(LinkError::peer(format!("{QEMU} named no pty; it said: {}", crate::text::said(&said, 3))));
        }
        said.extend_from_slice(&b[..n]);
        let text = String::from_utf8_lossy(&said);
        if let Some(i) = text.find("/dev/pts/") {
            if let Some(end) = text[i..].find(char::is_whitespace) {
                return Ok((child, PathBuf::from(&text[i..i + end])));
            }
        }
    }
}

fn spawn_error(e: &std::io::Error) -> LinkError {
    let qemu = qemu_binary();
    match e.kind() {
        std::io::ErrorKind::NotFound if std::env::var_os("MILL_QEMU").is_some() => {
            LinkError::input(format!("MILL_QEMU={qemu}: not found on the path; set it to the qemu-system-arm program"))
        }
        std::io::ErrorKind::NotFound => LinkError::input(format!("{qemu} not found: {QEMU_HINT}")),
        // A qemu-system-arm on the path that is not executable: the user's to fix.
        std::io::ErrorKind::PermissionDenied => LinkError::input(format!("cannot start {qemu}: permission denied")),
        _ => LinkError::local(format!("cannot start {qemu}: {e}")),
    }
}

/// Where the image's records travel under QEMU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Line {
    /// The image's `:tt`: QEMU's stdin and stdout (`--link qemu`).
    Tt,
    /// Two FIFOs by semihosting, `to-board` and `from-board` in QEMU's
    /// working directory (a temporary one, removed with the [`Qemu`]).
    Fifos,
}

/// A temporary directory, removed on drop.
struct FifoDir(PathBuf);

impl FifoDir {
    fn new() -> Result<Self, LinkError> {
        let base = std::env::temp_dir();
        for i in 0..1000 {
            let p = base.join(format!("mill-board-{}-{i}", std::process::id()));
            if std::fs::create_dir(&p).is_ok() {
                return Ok(Self(p));
            }
        }
        Err(LinkError::local("cannot make a temporary directory for the board's FIFOs".into()))
    }

    fn fifo(&self, name: &str) -> Result<PathBuf, LinkError> {
        let p = self.0.join(name);
        let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes())
            .map_err(|_| LinkError::local(format!("{}: a NUL in the path", p.display())))?;
        // SAFETY: a valid NUL-terminated path.
        if unsafe { libc::mkfifo(c.as_ptr(), 0o600) } != 0 {
            return Err(LinkError::local(format!("mkfifo {}: {}", p.display(), std::io::Error::last_os_error())));
        }
        Ok(p)
    }
}

impl Drop for FifoDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Sets `O_NONBLOCK` on `fd`.
fn nonblocking(fd: &impl AsRawFd) {
    // SAFETY: fcntl on an open descriptor of ours.
    unsafe {
        let fl = libc::fcntl(fd.as_raw_fd(), libc::F_GETFL);
        libc::fcntl(fd.as_raw_fd(), libc::F_SETFL, fl | libc::O_NONBLOCK);
    }
}

/// `qemu-system-arm` running the image, its records on our pipes (`:tt`)
/// or on two FIFOs.
pub struct Qemu {
    child: Option<Child>,
    tx: Option<File>,
    rx: File,
    pid: u32,
    console: Arc<Mutex<Vec<u8>>>,
    /// Whether the board's end of `rx` is known to be open: a FIFO's reader
    /// sees ends until the image opens its write end.
    heard: bool,
    _dir: Option<FifoDir>,
}

impl Qemu {
    /// Starts QEMU on `image` (`-append "tt quiet"`, and the words of
    /// `MILL_BOARD_APPEND`, for tests: `panic`).
    pub fn spawn(image: &Path) -> Result<Self, LinkError> {
        let mut words = String::from("quiet");
        if let Ok(extra) = std::env::var("MILL_BOARD_APPEND") {
            words.push(' ');
            words.push_str(&extra);
        }
        Self::launch(image, Line::Tt, &words)
    }

    /// Starts QEMU on `image` with its records on `line` and the boot
    /// `words` (`tt` is added for [`Line::Tt`]).
    pub fn launch(image: &Path, line: Line, words: &str) -> Result<Self, LinkError> {
        let (dir, words) = match line {
            Line::Tt => (None, format!("tt {words}")),
            Line::Fifos => (Some(FifoDir::new()?), words.to_owned()),
        };
        let mut cmd = command(image, false, &words);
        cmd.stdout(Stdio::piped())
            .stderr(Stdio::piped())
            // Ctrl-C at the terminal is the host's to handle (it stops QEMU).
            .process_group(0);
        let fifos = match &dir {
            Some(d) => {
                cmd.current_dir(&d.0).stdin(Stdio::null());
                Some((d.fifo("to-board")?, d.fifo("from-board")?))
            }
            None => {
                cmd.stdin(Stdio::piped());
                None
            }
        };
        // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                // QEMU dies with the host, whatever kills the host.
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                Ok(())
            });
        }
        let mut child = cmd.spawn().map_err(|e| spawn_error(&e))?;
        let pid = child.id();
        let (stdin, Some(stdout), Some(stderr)) = (child.stdin.take(), child.stdout.take(), child.stderr.take()) else {
            let _ = child.kill();
            let _ = child.wait();
            return Err(LinkError::local("QEMU's pipes".into()));
        };
        // The image's console and QEMU's messages: the last of them kept
        // for the error of a run that fails.
        let console = Arc::new(Mutex::new(Vec::new()));
        keep_console(stderr, &console);
        let (mut qemu, to_board) = match fifos {
            None => {
                nonblocking(&stdout);
                let tx = stdin.map(|s| File::from(OwnedFd::from(s)));
                let rx = File::from(OwnedFd::from(stdout));
                (Self { child: Some(child), tx, rx, pid, console, heard: true, _dir: dir }, None)
            }
            Some((to, from)) => {
                // QEMU's own messages and the console come on its stdout here.
                keep_console(stdout, &console);
                // Our read end first (it opens at once), as the image opens
                // its ends in that order (module documentation of the image).
                let rx = OpenOptions::new()
                    .read(true)
                    .custom_flags(libc::O_NONBLOCK)
                    .open(&from)
                    .map_err(|e| LinkError::local(format!("open {}: {e}", from.display())))?;
                (Self { child: Some(child), tx: None, rx, pid, console, heard: false, _dir: dir }, Some(to))
            }
        };
        if let Some(to) = to_board {
            qemu.tx = Some(qemu.open_to_board(&to)?);
        }
        Ok(qemu)
    }

    /// The write end of `to-board`, once the image has opened its read end
    /// (within 10 s).
    fn open_to_board(&mut self, to: &Path) -> Result<File, LinkError> {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            match OpenOptions::new().write(true).custom_flags(libc::O_NONBLOCK).open(to) {
                Ok(f) => {
                    // Writes block from here on, as a pipe's do.
                    // SAFETY: fcntl on an open descriptor of ours.
                    unsafe {
                        let fl = libc::fcntl(f.as_raw_fd(), libc::F_GETFL);
                        libc::fcntl(f.as_raw_fd(), libc::F_SETFL, fl & !libc::O_NONBLOCK);
                    }
                    return Ok(f);
                }
                Err(e) if e.raw_os_error() == Some(libc::ENXIO) => {
                    if let Some(e) = self.ended(Duration::ZERO) {
                        return Err(e);
                    }
                    if Instant::now() > deadline {
                        self.close(Duration::ZERO);
                        return Err(LinkError::peer(format!(
                            "{QEMU} (pid {}): the image did not open its FIFO within 10 s{}",
                            self.pid,
                            self.said()
                        )));
                    }
                    std::thread::sleep(Duration::from_micros(200));
                }
                Err(e) => return Err(LinkError::local(format!("open {}: {e}", to.display()))),
            }
        }
    }

    /// Closes the image's input (`close_input`: it then exits 3 at its next
    /// read, unless `Stop` ended it already) and waits for QEMU to end
    /// within `timeout`: its exit status, or `None` if it did not end.
    pub fn exit_status(&mut self, close_input: bool, timeout: Duration) -> Option<ExitStatus> {
        if close_input {
            self.tx = None;
        }
        let child = self.child.as_mut()?;
        let until = Instant::now() + timeout;
        loop {
            match child.try_wait() {
                Ok(Some(st)) => {
                    self.child = None;
                    return Some(st);
                }
                _ if Instant::now() >= until => return None,
                _ => std::thread::sleep(Duration::from_millis(2)),
            }
        }
    }

    /// What QEMU and the image said last, one line (empty: nothing).
    fn said(&self) -> String {
        // The reader thread may still be taking the last bytes.
        std::thread::sleep(Duration::from_millis(20));
        let c = self.console.lock().unwrap_or_else(|e| e.into_inner());
        let tail = crate::text::said(&c, 3);
        if tail.is_empty() {
            String::new()
        } else {
            format!("; it said: {tail}")
        }
    }

    /// The error of a QEMU that ended, once it has (within `wait`).
    fn ended(&mut self, wait: Duration) -> Option<LinkError> {
        let child = self.child.as_mut()?;
        let until = Instant::now() + wait;
        let status = loop {
            match child.try_wait() {
                Ok(Some(st)) => break st,
                _ if Instant::now() >= until => return None,
                _ => std::thread::sleep(Duration::from_millis(2)),
            }
        };
        self.child = None;
        let why = match status.code() {
            Some(101) => " (the image panicked)",
            Some(102) => " (HardFault)",
            Some(103) => " (an unexpected exception)",
            Some(3) => " (the image saw its input closed)",
            _ => "",
        };
        Some(LinkError::peer(format!("{QEMU} (pid {}) exited: {status}{why}{}", self.pid, self.said())))
    }
}

/// Keeps the last [`CONSOLE_KEEP`] bytes of `from` (QEMU's messages, the
/// image's console) in `console`, on a thread of its own.
fn keep_console(mut from: impl Read + Send + 'static, console: &Arc<Mutex<Vec<u8>>>) {
    let keep = Arc::clone(console);
    std::thread::spawn(move || {
        let mut b = [0u8; 512];
        while let Ok(n) = from.read(&mut b) {
            if n == 0 {
                break;
            }
            let mut c = keep.lock().unwrap_or_else(|e| e.into_inner());
            c.extend_from_slice(&b[..n]);
            let cut = c.len().saturating_sub(CONSOLE_KEEP);
            c.drain(..cut);
        }
    });
}
impl Port for Qemu {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        let Some(tx) = self.tx.as_mut() else { return Err(LinkError::local("the board's input is closed".into())) };
        if let Err(e) = tx.write_all(bytes) {
            return Err(self
                .ended(Duration::from_millis(200))
                .unwrap_or_else(|| LinkError::peer(format!("{QEMU} (pid {}): writing to it failed: {e}", self.pid))));
        }
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, LinkError> {
        loop {
            match self.rx.read(buf) {
                // A FIFO without its writer yet: nothing has come.
                Ok(0) if !self.heard => {
                    if let Some(e) = self.ended(Duration::ZERO) {
                        return Err(e);
                    }
                    // No writer: poll reports nothing until there is one.
                    std::thread::sleep(Duration::from_micros(100));
                }
                Ok(0) => {
                    // Its stdout closed: QEMU is ending.
                    return Err(self.ended(Duration::from_secs(2)).unwrap_or_else(|| {
                        LinkError::peer(format!("{QEMU} (pid {}) closed its output{}", self.pid, self.said()))
                    }));
                }
                Ok(n) => {
                    self.heard = true;
                    return Ok(n);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    return Err(LinkError::peer(format!("{QEMU} (pid {}): reading from it failed: {e}", self.pid)))
                }
            }
            let now = Instant::now();
            if now >= deadline {
                // A killed QEMU closes its pipe; a hung one is the caller's call.
                return Ok(0);
            }
            // Block until bytes come, 10 ms at most: the child's exit is
            // seen by its closed pipe, a hang by the deadline.
            let ms = (deadline - now).as_millis().clamp(1, 10) as i32;
            let mut p = libc::pollfd { fd: self.rx.as_raw_fd(), events: libc::POLLIN, revents: 0 };
            // SAFETY: one valid pollfd.
            unsafe { libc::poll(&mut p, 1, ms) };
        }
    }

    fn who(&self) -> String {
        format!("{QEMU} (pid {})", self.pid)
    }

    fn pid(&self) -> u32 {
        self.pid
    }

    fn lossy(&self) -> bool {
        false
    }

    fn close(&mut self, grace: Duration) {
        // Its input closed, the image ends at its next read (exit 3), if
        // `Stop` did not end it already (exit 0).
        self.tx = None;
        if let Some(mut child) = self.child.take() {
            let until = Instant::now() + grace;
            while Instant::now() < until {
                if let Ok(Some(_)) = child.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            // Its whole process group (its own, `process_group(0)`): a
            // wrapper script's children too. Not yet reaped, so the id is
            // still this child's.
            // SAFETY: kill(2) with a negative id signals that group only.
            unsafe { libc::kill(-(self.pid as i32), libc::SIGKILL) };
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

impl Drop for Qemu {
    fn drop(&mut self) {
        self.close(Duration::ZERO);
    }
}
