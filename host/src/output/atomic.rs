//! Atomic files, and the rules for the path an output goes to.
//!
//! - **A new path or a regular file**: written under `.NAME.tmp-PID` beside
//!   the file and renamed over it when complete, so that a failed run never
//!   leaves a file that looks complete and never damages the old one. The
//!   new file keeps an existing file's permissions.
//! - **A character device (`/dev/null`, a tty) or a FIFO**: written in
//!   place, opened for writing, no temporary, no rename; a rename would
//!   replace the device or the pipe with a plain file (as root, `--out
//!   /dev/null` turned the device into a file). A failed run there just
//!   fails: nothing is kept "incomplete", the bytes are already gone.
//! - **A symlink**: followed (every link of a chain). A link to a regular
//!   file has its *target* replaced atomically and stays a link; a dangling
//!   link is written through to the path it names when that path's folder
//!   exists; a link to a device or FIFO writes there in place. A link into
//!   a `/proc/PID/fd` folder (`/dev/stdout`, `/dev/fd/3`) to a pipe, a
//!   socket or a tty is written in place, through the descriptor (its
//!   last link, `pipe:[N]`, names no file). The
//!   `.incomplete` copy of a failed trace goes beside the file written.
//! - **Refused** ([`check_output`], also checked when a file is created,
//!   before any row): a directory, a missing folder, a folder or an
//!   existing file this process may not write, a block device (a disk),
//!   a socket (it cannot be opened as a file), a symlink loop; and, by
//!   [`check_output`], a file in a folder another live run holds
//!   (`run_dir`'s `flock`): that run would replace it, or list it for the
//!   next run to remove.
//! - **Leftovers**: a temporary is removed on every failure (and on drop).
//!   A killed process cannot remove its own; creating an output removes the
//!   `.NAME.tmp-PID` beside it whose process no longer exists
//!   (`/proc/PID`). (A reused pid keeps a leftover until that process ends
//!   too: harmless.)

use std::fs::{File, Metadata, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};

/// What may be given as an output, for the messages.
const ALLOWED: &str =
    "an output must be a new or regular file (or a symlink to one), a character device such as /dev/null, or a FIFO";

/// Where the bytes of an output go.
/// An output refused before any work: the output as named (with where its
/// links lead) and what is wrong with it and what is allowed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{shown}: {why}")]
pub struct Refused {
    /// The output as the message leads with it.
    pub shown: String,
    /// What is wrong, and what is allowed.
    pub why: String,
}

impl Refused {
    fn new(shown: impl std::fmt::Display, why: impl Into<String>) -> Self {
        Self { shown: shown.to_string(), why: why.into() }
    }
}

#[derive(Debug, PartialEq, Eq)]
enum Plan {
    /// A regular file (`exists`) or a new one at this path: temporary and rename.
    Replace { file: PathBuf, exists: bool },
    /// A character device or a FIFO: opened and written as it is.
    InPlace(PathBuf),
}

/// `path` with every symlink of a chain followed (not its folders': the
/// temporary goes beside the last name, a rename within one folder).
fn follow_links(path: &Path) -> Result<(PathBuf, Option<Metadata>), Refused> {
    let mut p = path.to_path_buf();
    // Linux's own limit on a chain (ELOOP).
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            // `/dev/stdout` → `/proc/self/fd/1` → `pipe:[N]`: the last link
            // names no file; what it opens is the file itself.
            Ok(m) if m.file_type().is_symlink() && open_fd(&p).is_some() => {
                let to = std::fs::metadata(&p).map_err(|e| Refused::new(p.display(), reason(&e)))?;
                if !to.is_file() {
                    return Ok((p, Some(to)));
                }
                // A regular file open on the descriptor: its path.
                p = std::fs::read_link(&p).map_err(|e| Refused::new(p.display(), reason(&e)))?;
            }
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&p).map_err(|e| Refused::new(p.display(), reason(&e)))?;
                p = match p.parent() {
                    Some(dir) if to.is_relative() => dir.join(to),
                    _ => to,
                };
            }
            Ok(m) => return Ok((p, Some(m))),
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok((p, None)),
            Err(e) => return Err(Refused::new(p.display(), reason(&e))),
        }
    }
    Err(Refused::new(path.display(), format!("too many levels of symbolic links; {ALLOWED}")))
}

/// Whether `path` is an entry of a `/proc/PID/fd` folder (`/dev/fd/N`,
/// `/proc/self/fd/N`): `Some(N)` when the descriptor is this process's
/// own, `Some(None)` when another's.
fn open_fd(path: &Path) -> Option<Option<i32>> {
    let n: i32 = path.file_name()?.to_str()?.parse().ok()?;
    let dir = path.parent()?.canonicalize().ok()?;
    let mut parts = dir.iter().map(|c| c.to_string_lossy().into_owned());
    let (root, proc, pid) = (parts.next()?, parts.next()?, parts.next()?);
    if root != "/" || proc != "proc" || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let rest: Vec<String> = parts.collect();
    let fd_dir = matches!(rest.as_slice(), [fd] if fd == "fd")
        || matches!(rest.as_slice(), [task, _, fd] if task == "task" && fd == "fd");
    if !fd_dir {
        return None;
    }
    Some((pid == std::process::id().to_string()).then_some(n))
}

fn reason(e: &io::Error) -> String {
    crate::text::io_reason(e)
}

/// Whether this process may write `path` (effective ids: as root, only a
/// read-only file system refuses). `shown`: the output as named, which the
/// message leads with (`x.csv: its folder is not writable (.: …)`).
fn writable(path: &Path, what: &str, shown: &str) -> Result<(), Refused> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes())
        .map_err(|_| Refused::new(path.display(), "a path with a NUL byte"))?;
    // SAFETY: a valid NUL-terminated path; faccessat reads it and nothing else.
    let rc = unsafe { libc::faccessat(libc::AT_FDCWD, c.as_ptr(), libc::W_OK, libc::AT_EACCESS) };
    if rc == 0 {
        Ok(())
    } else {
        let why = reason(&io::Error::last_os_error());
        if path.display().to_string() == shown {
            Err(Refused::new(shown, format!("{what} not writable ({why}); {ALLOWED}")))
        } else {
            Err(Refused::new(shown, format!("{what} not writable ({}: {why}); {ALLOWED}", path.display())))
        }
    }
}

/// The command's own inputs, which no output may replace.
#[derive(Default)]
struct Own {
    /// Files: device, inode, as named.
    inputs: Vec<(u64, u64, PathBuf)>,
    /// State folders, canonical: nothing inside them is an output.
    state: Vec<PathBuf>,
}

static OWN: std::sync::Mutex<Own> = std::sync::Mutex::new(Own { inputs: Vec::new(), state: Vec::new() });

fn own() -> std::sync::MutexGuard<'static, Own> {
    OWN.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Marks `file` as one of the command's inputs (`--scenario`, a campaign's
/// plan): an output that is the same file, by any path or link, is refused.
pub fn protect_input(file: &Path) {
    use std::os::unix::fs::MetadataExt;
    if let Some(m) = std::fs::metadata(file).ok().filter(|m| m.is_file()) {
        own().inputs.push((m.dev(), m.ino(), file.to_path_buf()));
    }
}

/// Marks `dir` as the command's state (a campaign's records): no output goes inside it.
pub fn protect_state(dir: &Path) {
    if let Ok(d) = dir.canonicalize() {
        own().state.push(d);
    }
}

/// Refuses `file` (links followed; `meta` when it exists) when it is one
/// of the command's own inputs or inside its state.
fn not_own(file: &Path, meta: Option<&Metadata>, shown: &str) -> Result<(), Refused> {
    use std::os::unix::fs::MetadataExt;
    let own = own();
    if let Some(m) = meta.filter(|m| m.is_file()) {
        if let Some((_, _, input)) = own.inputs.iter().find(|(dev, ino, _)| (*dev, *ino) == (m.dev(), m.ino())) {
            return Err(Refused::new(
                shown,
                format!("is {}, an input of this command; an output never replaces its own input", input.display()),
            ));
        }
    }
    let dir = file.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if let Ok(dir) = dir.canonicalize() {
        if let Some(state) = own.state.iter().find(|s| dir.starts_with(s)) {
            return Err(Refused::new(
                shown,
                format!("is inside {}, this command's own state; an output never goes there", state.display()),
            ));
        }
    }
    Ok(())
}

/// Whether the temporary `.NAME.tmp-PID` of `file` is a legal name (255
/// bytes; a pid has at most 10 digits): a legal name near the limit would
/// otherwise fail only when written, after the work.
fn temporary_fits(file: &Path, shown: &str) -> Result<(), Refused> {
    let len = file.file_name().map_or(0, |n| n.len()) + ".".len() + ".tmp-".len() + 10;
    if len > 255 {
        return Err(Refused::new(
            shown,
            "a name too long for its temporary (.NAME.tmp-PID past 255 bytes); an output's name has at most 239 bytes",
        ));
    }
    Ok(())
}

/// The plan for `path`, or one line on what is wrong and what is allowed.
fn plan(path: &Path) -> Result<Plan, Refused> {
    // `x.csv/` is a folder's name to the system, though `Path` drops the slash.
    if path.file_name().is_none() || (path.as_os_str().as_encoded_bytes().ends_with(b"/") && !path.is_dir()) {
        return Err(Refused::new(path.display(), format!("names no file; {ALLOWED}")));
    }
    let (file, meta) = follow_links(path)?;
    let shown =
        if file == path { path.display().to_string() } else { format!("{} (→ {})", path.display(), file.display()) };
    not_own(&file, meta.as_ref(), &shown)?;
    let Some(meta) = meta else {
        let dir = file.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        if !dir.is_dir() {
            return Err(Refused::new(shown, format!("folder {} does not exist; {ALLOWED}", dir.display())));
        }
        writable(dir, "its folder is", &shown)?;
        temporary_fits(&file, &shown)?;
        return Ok(Plan::Replace { file, exists: false });
    };
    let t = meta.file_type();
    if open_fd(&file).is_some() && !t.is_dir() && !t.is_block_device() {
        // A pipe, a socket or a tty the caller opened (`--out /dev/stdout |
        // cat`): written in place, through the descriptor.
        return Ok(Plan::InPlace(file));
    }
    if t.is_dir() {
        return Err(Refused::new(shown, format!("is a directory; {ALLOWED}")));
    }
    if t.is_block_device() {
        return Err(Refused::new(shown, format!("is a block device (a disk), not overwritten; {ALLOWED}")));
    }
    if t.is_socket() {
        return Err(Refused::new(shown, format!("is a socket, which cannot be opened as a file; {ALLOWED}")));
    }
    writable(&file, "the file is", &shown)?;
    if t.is_file() {
        let dir = file.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        writable(dir, "its folder is", &shown)?;
        temporary_fits(&file, &shown)?;
        return Ok(Plan::Replace { file, exists: true });
    }
    // Character devices and FIFOs.
    Ok(Plan::InPlace(file))
}

/// Checks an output path before any work: `Err` is one line saying what is
/// wrong and what is allowed (the command line exits with status 2).
pub fn check_output(path: &Path) -> Result<(), Refused> {
    let file = match plan(path)? {
        Plan::Replace { file, .. } | Plan::InPlace(file) => file,
    };
    let dir = file.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if let Some(pid) = live_holder(dir) {
        return Err(Refused::new(
            path.display(),
            format!(
                "its folder {} is in use by a live run (pid {pid}); wait for it to end or choose another folder",
                dir.display()
            ),
        ));
    }
    Ok(())
}

/// The pid of another live process holding a `flock` on folder `dir` (a
/// run's folder, `run_dir`), or `None`: a probe for a shared lock fails
/// only while someone holds the exclusive one.
fn live_holder(dir: &Path) -> Option<u32> {
    use std::os::fd::AsRawFd;
    use std::os::unix::fs::MetadataExt;
    let f = File::open(dir).ok()?;
    // SAFETY: `f` is an open descriptor for the duration of the calls.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) } == 0 {
        // SAFETY: as above; the probe's lock goes at once.
        unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_UN) };
        return None;
    }
    // This process's own run folder (`--out D/t.csv --report D`) is no other run's.
    flock_holder(f.metadata().ok()?.ino()).filter(|&pid| pid != std::process::id())
}

/// The pid holding a `flock` on inode `ino`, from `/proc/locks` (lines
/// `N: FLOCK ADVISORY WRITE PID MAJ:MIN:INODE 0 EOF`; `->` marks a waiter).
pub fn flock_holder(ino: u64) -> Option<u32> {
    let text = std::fs::read_to_string("/proc/locks").ok()?;
    text.lines().find_map(|l| {
        let f: Vec<&str> = l.split_whitespace().collect();
        match f.as_slice() {
            [_, "FLOCK", _, _, pid, id, ..] if id.rsplit(':').next() == Some(&ino.to_string()) => pid.parse().ok(),
            _ => None,
        }
    })
}

/// The pid of a temporary `.NAME.tmp-PID` of `name` (of any name: `None`).
fn leftover_pid(entry: &str, name: Option<&str>) -> Option<u32> {
    let rest = entry.strip_prefix('.')?;
    let pid = match name {
        Some(name) => rest.strip_prefix(name)?.strip_prefix(".tmp-")?,
        None => rest.rsplit_once(".tmp-").filter(|(n, _)| !n.is_empty())?.1,
    };
    if pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    pid.parse().ok()
}

/// Removes the temporaries of `file` left by processes that are gone.
/// Returns what was removed.
pub fn remove_leftovers(file: &Path) -> Vec<PathBuf> {
    let (Some(dir), Some(name)) = (file.parent(), file.file_name()) else { return Vec::new() };
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    sweep(dir, Some(&name.to_string_lossy()))
}

/// Removes every `.NAME.tmp-PID` in `dir` whose process is gone (the
/// folder of a run that was killed). Returns what was removed.
pub fn remove_dead_temporaries(dir: &Path) -> Vec<PathBuf> {
    sweep(dir, None)
}

/// The dead-pid sweep of a folder: the temporaries of `name` (any: `None`).
fn sweep(dir: &Path, name: Option<&str>) -> Vec<PathBuf> {
    let mut removed = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let entry = e.file_name();
        let Some(pid) = leftover_pid(&entry.to_string_lossy(), name) else { continue };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let p = e.path();
            if e.file_type().is_ok_and(|t| t.is_file()) && std::fs::remove_file(&p).is_ok() {
                removed.push(p);
            }
        }
    }
    removed
}

/// Every temporary of this process not yet renamed or removed: an exit on
/// a signal runs no `Drop`, so [`remove_temporaries`] removes them first.
static LIVE: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn live() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Removes every temporary this process has open (before it ends on
/// Ctrl-C or SIGTERM with no run under way to stop at a tick); returns
/// what was removed.
pub fn remove_temporaries() -> Vec<PathBuf> {
    let mut live = live();
    // Closed under the lock: a temporary created after this (the process is
    // about to end) would be left behind, so none is.
    CLOSED.store(true, std::sync::atomic::Ordering::SeqCst);
    live.drain(..).filter(|t| std::fs::remove_file(t).is_ok()).collect()
}

/// Set by [`remove_temporaries`]: the process is ending, no new temporary.
static CLOSED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// A scratch file of this process (`strip`'s output): removed on drop, and
/// by [`remove_temporaries`] on a signal.
pub struct Temporary(PathBuf);

impl Temporary {
    /// Claims `path` as a temporary (nothing is created).
    pub fn new(path: PathBuf) -> Self {
        live().push(path.clone());
        Self(path)
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Temporary {
    fn drop(&mut self) {
        live().retain(|t| t != &self.0);
        let _ = std::fs::remove_file(&self.0);
    }
}

/// A file that appears under its name only on [`AtomicFile::commit`] (a
/// device or FIFO is written in place: see the module documentation).
pub struct AtomicFile {
    /// The file written (symlinks followed).
    path: PathBuf,
    /// The temporary, `None` in place.
    tmp: Option<PathBuf>,
    out: Option<BufWriter<File>>,
    /// Renamed into place: nothing left to clean.
    committed: bool,
}

impl AtomicFile {
    /// Opens `.NAME.tmp-PID` beside `path` (or `path` itself when it is a
    /// device or FIFO); refuses what [`check_output`] refuses.
    pub fn create(path: &Path) -> io::Result<Self> {
        let plan = plan(path).map_err(io::Error::other)?;
        let (file, exists) = match plan {
            Plan::InPlace(file) => {
                // No truncation: a device or a pipe has nothing to truncate.
                let f = match open_fd(&file) {
                    // This process's descriptor (a socket cannot be opened
                    // by its /proc name): a duplicate of it.
                    Some(Some(n)) => {
                        // SAFETY: `n` is a descriptor of this process (it is
                        // listed in /proc/self/fd); borrowed only to be duplicated.
                        let fd = unsafe { std::os::fd::BorrowedFd::borrow_raw(n) };
                        File::from(fd.try_clone_to_owned()?)
                    }
                    _ => OpenOptions::new().write(true).open(&file)?,
                };
                return Ok(Self { path: file, tmp: None, out: Some(BufWriter::new(f)), committed: false });
            }
            Plan::Replace { file, exists } => (file, exists),
        };
        remove_leftovers(&file);
        let name = file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let tmp = file.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
        // Created and registered under one lock: a signal's
        // `remove_temporaries` sees either neither or both.
        let f = {
            let mut live = live();
            if CLOSED.load(std::sync::atomic::Ordering::SeqCst) {
                return Err(io::Error::new(io::ErrorKind::Interrupted, "interrupted"));
            }
            let f = File::create(&tmp)?;
            live.push(tmp.clone());
            f
        };
        let me = Self { path: file, tmp: Some(tmp), out: Some(BufWriter::new(f)), committed: false };
        if exists {
            // The replacement keeps the old file's mode (a 0600 stays 0600).
            if let Ok(m) = std::fs::metadata(&me.path) {
                let _ = std::fs::set_permissions(me.tmp.as_ref().expect("temporary"), m.permissions());
            }
        }
        Ok(me)
    }

    /// The file written (symlinks followed).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Written in place (a device or FIFO): no rename, nothing kept on failure.
    pub fn in_place(&self) -> bool {
        self.tmp.is_none()
    }

    /// The writer.
    pub fn out(&mut self) -> &mut BufWriter<File> {
        self.out.as_mut().expect("an AtomicFile is written only before commit")
    }

    /// Flushes and renames to the final name; returns the file written.
    pub fn commit(self) -> io::Result<PathBuf> {
        let path = self.path.clone();
        self.commit_as(&path)
    }

    /// Flushes and renames to `target` instead (an incomplete trace); in
    /// place, flushes only and returns the file written. On any error the
    /// temporary is removed.
    pub fn commit_as(mut self, target: &Path) -> io::Result<PathBuf> {
        let Some(out) = self.out.take() else { return Ok(self.path.clone()) };
        let file = out.into_inner().map_err(|e| e.into_error())?;
        let Some(tmp) = self.tmp.clone() else {
            // fsync is not defined on a pipe or a device.
            return Ok(self.path.clone());
        };
        file.sync_all()?;
        drop(file);
        std::fs::rename(&tmp, target)?;
        self.committed = true;
        Ok(target.to_owned())
    }

    /// Writes a whole text file atomically.
    pub fn write_all(path: &Path, text: &str) -> io::Result<()> {
        let mut f = Self::create(path)?;
        f.out().write_all(text.as_bytes())?;
        f.commit().map(|_| ())
    }
}

/// Writes go to [`AtomicFile::out`] (for writers that own theirs: MCAP's).
impl Write for AtomicFile {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        self.out().write(bytes)
    }

    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out().write_all(bytes)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.out().flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(tmp) = &self.tmp {
            live().retain(|t| t != tmp);
            if !self.committed {
                let _ = std::fs::remove_file(tmp);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::names;
    use super::*;
    use crate::output::TraceWriter;

    #[test]
    fn nothing_appears_before_commit_and_drop_cleans_up() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.csv");
        {
            let mut f = AtomicFile::create(&p).unwrap();
            f.out().write_all(b"x").unwrap();
            assert!(!p.exists());
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn dev_null_is_written_in_place_and_stays_a_device() {
        use std::os::unix::fs::FileTypeExt;
        let null = Path::new("/dev/null");
        // Checked first: a regression must fail here, not replace the device.
        assert_eq!(plan(null), Ok(Plan::InPlace(null.to_path_buf())));
        AtomicFile::write_all(null, "x\n").unwrap();
        let mut t = TraceWriter::create(Some(null), &["a"]).unwrap();
        t.row(&[1.0]).unwrap();
        t.finish().unwrap();
        let mut t = TraceWriter::create(Some(null), &["a"]).unwrap();
        t.row(&[1.0]).unwrap();
        assert_eq!(t.abandon().unwrap(), None, "nothing is kept of a run to a device");
        assert!(std::fs::symlink_metadata(null).unwrap().file_type().is_char_device());
        assert!(check_output(null).is_ok());
    }

    #[test]
    fn a_fifo_gets_the_bytes_and_stays_a_fifo() {
        use std::os::unix::ffi::OsStrExt;
        use std::os::unix::fs::FileTypeExt;
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("pipe.csv");
        let c = std::ffi::CString::new(fifo.as_os_str().as_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        assert_eq!(plan(&fifo), Ok(Plan::InPlace(fifo.clone())));
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
        };
        let mut t = TraceWriter::create(Some(&fifo), &["a", "b"]).unwrap();
        t.row(&[1.0, 2.5]).unwrap();
        t.finish().unwrap();
        assert_eq!(reader.join().unwrap(), "a,b\n1.0,2.5\n");
        assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
        assert_eq!(names(dir.path()), ["pipe.csv"], "no temporary");
    }

    #[test]
    fn dev_stdout_into_a_pipe_is_written_in_place_through_the_descriptor() {
        use std::io::Read;
        use std::os::fd::{AsRawFd, FromRawFd};
        let mut fds = [0; 2];
        // SAFETY: pipe writes two descriptors into the array.
        assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
        // SAFETY: both descriptors were just made and are owned here.
        let (mut r, w) = unsafe { (File::from_raw_fd(fds[0]), File::from_raw_fd(fds[1])) };
        let path = PathBuf::from(format!("/dev/fd/{}", w.as_raw_fd()));
        assert_eq!(plan(&path), Ok(Plan::InPlace(path.clone())));
        let proc_path = PathBuf::from(format!("/proc/self/fd/{}", w.as_raw_fd()));
        assert!(check_output(&proc_path).is_ok());
        let mut t = TraceWriter::create(Some(&path), &["a"]).unwrap();
        t.row(&[1.0]).unwrap();
        t.finish().unwrap();
        drop(w);
        let mut got = String::new();
        r.read_to_string(&mut got).unwrap();
        assert_eq!(got, "a\n1.0\n");
    }

    #[test]
    fn the_sweep_of_a_folder_takes_every_dead_processs_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        for f in [format!(".trace-off.csv.tmp-{dead}"), format!(".summary.json.tmp-{dead}"), ".a.csv.tmp-1".into()] {
            std::fs::write(dir.path().join(f), "left").unwrap();
        }
        std::fs::write(dir.path().join(".tmp-5"), "no name").unwrap();
        std::fs::write(dir.path().join("trace.csv"), "kept").unwrap();
        let mut removed = remove_dead_temporaries(dir.path());
        removed.sort();
        assert_eq!(removed.len(), 2, "{removed:?}");
        assert_eq!(names(dir.path()), [".a.csv.tmp-1", ".tmp-5", "trace.csv"]);
    }

    #[test]
    fn a_symlink_stays_a_link_and_its_target_is_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real.csv");
        std::fs::write(&real, "old").unwrap();
        let link = dir.path().join("link.csv");
        std::os::unix::fs::symlink("real.csv", &link).unwrap();
        AtomicFile::write_all(&link, "new").unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read_to_string(&real).unwrap(), "new");
        // A dangling link is written through to the path it names…
        let dangling = dir.path().join("dangling.csv");
        std::os::unix::fs::symlink(dir.path().join("made.csv"), &dangling).unwrap();
        AtomicFile::write_all(&dangling, "made").unwrap();
        assert!(std::fs::symlink_metadata(&dangling).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read_to_string(dir.path().join("made.csv")).unwrap(), "made");
        // …when that path's folder exists.
        let nowhere = dir.path().join("nowhere.csv");
        std::os::unix::fs::symlink(dir.path().join("no/such/dir/x.csv"), &nowhere).unwrap();
        assert!(check_output(&nowhere).unwrap_err().to_string().contains("does not exist"));
        // A loop is refused.
        let a = dir.path().join("loop.csv");
        std::os::unix::fs::symlink("loop.csv", &a).unwrap();
        assert!(check_output(&a).unwrap_err().to_string().contains("symbolic links"));
        assert_eq!(names(dir.path()), ["dangling.csv", "link.csv", "loop.csv", "made.csv", "nowhere.csv", "real.csv"]);
    }

    #[test]
    fn a_directory_and_a_missing_folder_are_refused_before_any_work() {
        let dir = tempfile::tempdir().unwrap();
        let e = check_output(dir.path()).unwrap_err().to_string();
        assert!(e.contains("is a directory") && e.contains("/dev/null"), "{e}");
        let e = check_output(&dir.path().join("no/t.csv")).unwrap_err().to_string();
        assert!(e.contains("does not exist"), "{e}");
        assert!(check_output(&dir.path().join("t.csv")).is_ok());
        // Creating refuses them too, before a row: no full-size temporary.
        assert!(TraceWriter::create(Some(dir.path()), &["a"]).is_err());
        assert!(AtomicFile::create(&dir.path().join("no/t.csv")).is_err());
        assert!(names(dir.path()).is_empty());
    }

    #[test]
    fn an_unwritable_file_or_folder_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } == 0 {
            eprintln!("skipped: root may write anything (only a read-only file system refuses)");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("ro.csv");
        std::fs::write(&f, "x").unwrap();
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o444)).unwrap();
        assert!(check_output(&f).unwrap_err().to_string().contains("not writable"));
        let sub = dir.path().join("ro");
        std::fs::create_dir(&sub).unwrap();
        std::fs::set_permissions(&sub, std::fs::Permissions::from_mode(0o555)).unwrap();
        assert!(check_output(&sub.join("t.csv")).unwrap_err().to_string().contains("folder is not writable"));
    }

    #[test]
    fn a_dead_processs_temporary_is_removed_and_a_live_ones_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        assert!(!Path::new(&format!("/proc/{dead}")).exists());
        // pid 1 is always alive.
        for pid in [dead, 1] {
            std::fs::write(dir.path().join(format!(".a.csv.tmp-{pid}")), "left").unwrap();
        }
        std::fs::write(dir.path().join(".b.csv.tmp-999999999"), "another file's").unwrap();
        AtomicFile::write_all(&dir.path().join("a.csv"), "new").unwrap();
        assert_eq!(names(dir.path()), [".a.csv.tmp-1", ".b.csv.tmp-999999999", "a.csv"]);
    }

    #[test]
    fn a_failed_commit_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let mut f = AtomicFile::create(&dir.path().join("a.csv")).unwrap();
        f.out().write_all(b"rows").unwrap();
        assert!(f.commit_as(&dir.path().join("gone/a.csv")).is_err());
        assert!(names(dir.path()).is_empty());
    }
}
