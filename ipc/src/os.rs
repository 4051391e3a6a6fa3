//! Process helpers of both ends: CPUs, pinning, the board configuration as
//! hex on `mill-firmware`'s command line, writing to standard output and
//! standard error, and the room in `/dev/shm`.

/// Why standard output could not be written.
#[derive(Debug, PartialEq, Eq)]
pub enum StdoutError {
    /// Its reader went away (`| head -1`): end quietly, as a process killed
    /// by SIGPIPE would (exit 141).
    Closed,
    /// Anything else (`> /dev/full`): one line, the reason (exit 1).
    Failed(String),
}

/// Exit code when standard output's reader went away (128 + SIGPIPE).
pub const EXIT_OUTPUT_CLOSED: u8 = 141;

/// Writes to standard output and flushes: never a panic (`println!` panics
/// on a closed or full stdout, since Rust ignores SIGPIPE).
pub fn write_stdout(text: std::fmt::Arguments) -> Result<(), StdoutError> {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    o.write_fmt(text).and_then(|()| o.flush()).map_err(|e| {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            StdoutError::Closed
        } else {
            let s = e.to_string();
            let reason = match s.find(" (os error") {
                Some(i) => s[..i].to_lowercase(),
                None => s,
            };
            StdoutError::Failed(format!("cannot write to standard output: {reason}"))
        }
    })
}

/// Writes to standard error and ignores a failure: `eprintln!` panics
/// when stderr is `/dev/full` or a closed pipe (exit 101), and the exit
/// codes are a contract that a lost message must not change. Use it
/// through [`crate::errln`] and [`crate::err`].
pub fn write_stderr(text: std::fmt::Arguments) {
    use std::io::Write;
    let mut e = std::io::stderr().lock();
    let _ = e.write_fmt(text).and_then(|()| e.flush());
}

/// `eprintln!` that never panics ([`write_stderr`]).
#[macro_export]
macro_rules! errln {
    () => {
        $crate::os::write_stderr(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::os::write_stderr(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `eprint!` that never panics ([`write_stderr`]).
#[macro_export]
macro_rules! err {
    ($($arg:tt)*) => {
        $crate::os::write_stderr(format_args!($($arg)*))
    };
}

/// Where iceoryx2 keeps its shared memory.
pub const SHM: &str = "/dev/shm";

/// Bytes of `SHM` one run's iceoryx2 services take, both ends: measured
/// as 57,344 allocated (14 pages of 4 KiB in 13 files) during a
/// `simulate --link ipc` with its telemetry.
pub const SHM_PER_RUN: u64 = 57_344;

/// Whether the file system of `dir` is writable and has `need` bytes free for this
/// process: a full `/dev/shm` otherwise kills the run with SIGBUS when the
/// memory is first touched, in either process. `Err` is the one line.
pub fn shm_room(dir: &str, need: u64) -> Result<(), String> {
    let c = std::ffi::CString::new(dir).map_err(|_| format!("{dir}: a path with a NUL byte"))?;
    // SAFETY: a zeroed statvfs is a valid buffer; statvfs writes it for a valid path.
    let (rc, st) = unsafe {
        let mut st: libc::statvfs = std::mem::zeroed();
        (libc::statvfs(c.as_ptr(), &mut st), st)
    };
    if rc != 0 {
        // No such file system: iceoryx2 says why when it tries.
        return Ok(());
    }
    // SAFETY: access(2) on a NUL-terminated path.
    let writable = unsafe { libc::access(c.as_ptr(), libc::W_OK) } == 0;
    let read_only = st.f_flag & libc::ST_RDONLY != 0;
    if read_only || !writable {
        // iceoryx2 would fail with "UnableToGenerateUniqueNodeId", naming nothing.
        let what = if read_only { "mounted read-only" } else { "not writable by this user" };
        return Err(format!(
            "{dir} is {what}: the iceoryx2 link makes its shared memory there; make it writable or choose --link uds or inproc"
        ));
    }
    let free = st.f_bavail.saturating_mul(st.f_frsize);
    if free >= need {
        Ok(())
    } else {
        Err(format!(
            "{dir} is full: {} KiB free, the iceoryx2 link needs {} KiB; free some room there or choose --link uds or inproc",
            free / 1024,
            need.div_ceil(1024)
        ))
    }
}

/// CPUs online on the machine (not the process's affinity mask, which
/// pinning narrows: a second run in the same process must still see two).
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if n > 0 {
        n as usize
    } else {
        1
    }
}

/// Pins the calling process to one CPU.
pub fn pin_to_cpu(cpu: usize) -> Result<(), String> {
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes inside it;
    // sched_setaffinity reads `size` bytes of it for the calling process.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!("cannot pin to CPU {cpu}: {}", std::io::Error::last_os_error()))
    }
}

/// Encodes bytes as lower-case hex (the board configuration on the command line).
pub fn to_hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Decodes [`to_hex`].
pub fn from_hex(text: &str) -> Option<std::vec::Vec<u8>> {
    if !text.len().is_multiple_of(2) {
        return None;
    }
    (0..text.len()).step_by(2).map(|i| u8::from_str_radix(text.get(i..i + 2)?, 16).ok()).collect()
}

/// Whether process `pid` is stopped (SIGSTOP, Ctrl-Z) or held by a
/// debugger: state `T` or `t` in `/proc/PID/stat`. A process that cannot
/// be read is not stopped (it may be gone: the caller checks that itself).
pub fn is_stopped(pid: u32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return false };
    // The state follows the command name, which is in parentheses and may hold any byte.
    stat.rfind(')').and_then(|i| stat[i + 1..].trim_start().chars().next()).is_some_and(|c| c == 'T' || c == 't')
}
