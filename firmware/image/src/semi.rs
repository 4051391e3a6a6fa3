//! ARM semihosting (`bkpt 0xab` on M-profile), the few calls the image uses.
//! QEMU serves them with `-semihosting-config enable=on,target=native`:
//! file calls go to the host's files (paths relative to QEMU's working
//! directory), the console to QEMU's stdout/stderr.
//!
//! Without semihosting enabled, the first call faults (HardFault, and the
//! image spins): the QEMU image always needs it, whichever link carries the
//! data.
//!
//! With the `hardware` feature there is no semihosting at all (no `bkpt` in
//! the image): a board without a debugger attached would stop on the first
//! one. Every call then does nothing and fails (no command line, no file, no
//! console), and [`exit`] halts the core.

use core::arch::asm;

const SYS_OPEN: u32 = 0x01;
const SYS_WRITE0: u32 = 0x04;
const SYS_WRITE: u32 = 0x05;
const SYS_READ: u32 = 0x06;
const SYS_GET_CMDLINE: u32 = 0x15;
#[cfg(not(feature = "hardware"))]
const SYS_EXIT_EXTENDED: u32 = 0x20;
/// `ADP_Stopped_ApplicationExit`: a normal exit, with the status as subcode.
#[cfg(not(feature = "hardware"))]
const ADP_STOPPED_APPLICATION_EXIT: u32 = 0x20026;

/// `fopen` modes of SYS_OPEN.
#[derive(Clone, Copy)]
pub enum Mode {
    /// "rb"
    Read = 1,
    /// "wb" (create, truncate; a FIFO is neither)
    Write = 5,
}

/// One semihosting call: operation in r0, argument (block address) in r1.
///
/// # Safety
/// `arg` must be what the operation expects (a valid parameter block).
#[cfg(not(feature = "hardware"))]
#[inline(always)]
unsafe fn call(op: u32, arg: usize) -> isize {
    let r: isize;
    // SAFETY: the caller passes a valid block; QEMU reads/writes only it and
    // the buffers it names (the asm is not `nomem`, so the compiler keeps
    // those accesses ordered around it).
    unsafe { asm!("bkpt #0xab", inout("r0") op as isize => r, in("r1") arg, options(nostack, preserves_flags)) };
    r
}

/// The real board: no semihosting, every call fails (returns -1).
///
/// # Safety
/// None needed; `unsafe` only to match the semihosting build.
#[cfg(feature = "hardware")]
#[inline(always)]
unsafe fn call(_op: u32, _arg: usize) -> isize {
    -1
}

/// Opens a host file; `path` must end with a NUL.
pub fn open(path: &[u8], mode: Mode) -> Option<usize> {
    if path.last() != Some(&0) {
        return None;
    }
    let block = [path.as_ptr() as usize, mode as usize, path.len() - 1];
    // SAFETY: SYS_OPEN takes [name, mode, length] with a NUL-terminated name.
    let fd = unsafe { call(SYS_OPEN, block.as_ptr() as usize) };
    (fd >= 0).then_some(fd as usize)
}

/// Reads up to `buf.len()` bytes; returns how many (0: end of file).
/// Blocks in QEMU (with its big lock held) until the host has bytes.
pub fn read(fd: usize, buf: &mut [u8]) -> usize {
    let block = [fd, buf.as_mut_ptr() as usize, buf.len()];
    // SAFETY: SYS_READ takes [fd, buffer, length] and writes at most length
    // bytes; it returns the number of bytes *not* read.
    let left = unsafe { call(SYS_READ, block.as_ptr() as usize) };
    if left < 0 {
        return 0;
    }
    buf.len().saturating_sub(left as usize)
}

/// Writes all of `bytes`; false if the host refused some.
pub fn write(fd: usize, bytes: &[u8]) -> bool {
    let block = [fd, bytes.as_ptr() as usize, bytes.len()];
    // SAFETY: SYS_WRITE takes [fd, buffer, length]; returns bytes not written.
    unsafe { call(SYS_WRITE, block.as_ptr() as usize) == 0 }
}

/// Writes a NUL-terminated text to the debug console (QEMU's stdout).
pub fn write0(text: &[u8]) {
    if text.last() == Some(&0) {
        // SAFETY: SYS_WRITE0 takes the address of a NUL-terminated string.
        unsafe { call(SYS_WRITE0, text.as_ptr() as usize) };
    }
}

/// The command line (QEMU: the kernel's name, a space, `-append`); returns
/// its length in `buf`.
pub fn cmdline(buf: &mut [u8]) -> usize {
    let mut block = [buf.as_mut_ptr() as usize, buf.len()];
    // SAFETY: SYS_GET_CMDLINE takes [buffer, length] and sets the length.
    let r = unsafe { call(SYS_GET_CMDLINE, block.as_mut_ptr() as usize) };
    if r != 0 {
        return 0;
    }
    block[1].min(buf.len())
}

/// Ends the program (QEMU exits with `code`).
#[cfg(not(feature = "hardware"))]
pub fn exit(code: u32) -> ! {
    let block = [ADP_STOPPED_APPLICATION_EXIT as usize, code as usize];
    loop {
        // SAFETY: SYS_EXIT_EXTENDED takes [reason, subcode].
        unsafe { call(SYS_EXIT_EXTENDED, block.as_ptr() as usize) };
    }
}

/// The real board: halts (asleep, interrupts masked); a debugger can look,
/// the reset button starts the image again.
#[cfg(feature = "hardware")]
pub fn exit(_code: u32) -> ! {
    loop {
        // SAFETY: masking interrupts and `wfi` have no memory effects.
        unsafe { asm!("cpsid i", "wfi", options(nomem, nostack)) };
    }
}

/// A fixed-capacity text, NUL-terminated for [`write0`].
pub struct Line {
    buf: [u8; 256],
    len: usize,
}

impl Line {
    /// An empty line.
    pub const fn new() -> Self {
        Self { buf: [0; 256], len: 0 }
    }

    /// Prints the line (and a newline) on the console.
    pub fn print(&mut self) {
        let n = self.len.min(self.buf.len() - 2);
        self.buf[n] = b'\n';
        self.buf[n + 1] = 0;
        write0(&self.buf[..n + 2]);
        self.len = 0;
    }
}

impl core::fmt::Write for Line {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for &b in s.as_bytes() {
            // Room kept for the newline and the NUL; the rest is cut.
            if self.len < self.buf.len() - 2 && b != 0 {
                self.buf[self.len] = b;
                self.len += 1;
            }
        }
        Ok(())
    }
}
