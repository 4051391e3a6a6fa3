//! One result, one place: the folder of a run.
//!
//! - Without a folder named, each run gets a new one,
//!   `runs/run-YYYYMMDD-HHMMSS` (UTC), made with `create_dir` (which fails
//!   when it exists: the claim is atomic), and `-2`, `-3`, … when that name
//!   is taken: two runs in the same second get two folders.
//! - A folder named explicitly may hold an earlier run. Each run lists the
//!   files it writes in the folder's manifest, [`MANIFEST`]: when the next
//!   run starts, [`create_run_dir`] removes the files the manifest lists
//!   (the earlier run, complete or failed) and writes the new run's names,
//!   so the folder always holds one run's files, never two runs' mixed
//!   (a failed run leaves its `*.incomplete.csv` or `.mcap` and nothing of the run
//!   before). Only listed files are removed: the user's own files, even
//!   ones named like a run's (`trace-notes.csv`, `my-diagram.svg`), are
//!   never touched. [`finish_run_dir`] writes the final list at the end.
//! - A file the run would write that the manifest does not list (a folder
//!   without a manifest holding the user's `summary.json`, a symlink named
//!   `index.html`) refuses the run before anything is touched, naming the
//!   files: a run writes no file over the user's, and never follows a
//!   symlink the user did not name as an output.
//! - A live run holds its folder (an exclusive `flock` on the folder, let go
//!   when the process ends, killed or not): a second run in it is refused,
//!   naming the live run's pid (from `/proc/locks`), instead of removing the
//!   files the first is writing.

use std::fs::File;
use std::io;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::text::io_reason;

/// Where runs without a folder go.
pub const RUNS: &str = "runs";

/// The manifest of an explicit run folder: the names of the files the run
/// in it wrote (or was writing), one per line.
pub const MANIFEST: &str = ".mill-run";

/// `YYYYMMDD-HHMMSS` of a time in seconds since 1970 (UTC).
pub fn stamp(unix_s: u64) -> String {
    chrono::DateTime::from_timestamp(unix_s as i64, 0)
        .map_or_else(|| "19700101-000000".into(), |t| t.format("%Y%m%d-%H%M%S").to_string())
}

/// Why a run folder cannot be had or finished: the folder the user chose
/// refused (it is not a folder, holds the user's files, is in use), or a
/// file-system call on it failed.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    /// The path named is a file, not a folder.
    #[error("{}: not a folder (the run's files go into a folder)", .0.display())]
    NotAFolder(PathBuf),
    /// The path named is a symlink to nothing.
    #[error("{}: a symlink to {}, which does not exist; make that folder or choose another", dir.display(), to.display())]
    DanglingLink {
        /// The folder named.
        dir: PathBuf,
        /// Where its link points.
        to: PathBuf,
    },
    /// The folder cannot be created or opened.
    #[error("cannot create the run folder {}: {}", dir.display(), io_reason(source))]
    Create {
        /// The folder.
        dir: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The folder's lock cannot be taken (other than being held).
    #[error("cannot lock the run folder {}: {}", dir.display(), io_reason(source))]
    Lock {
        /// The folder.
        dir: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// A live run holds the folder.
    #[error("{}: in use by a live run (pid {pid}); wait for it to end or choose another folder", dir.display())]
    InUse {
        /// The folder.
        dir: PathBuf,
        /// The live run's pid, or "unknown".
        pid: String,
    },
    /// The folder holds files under the run's names that no earlier run wrote.
    #[error("{}: holds {names} that no earlier run in it wrote ({MANIFEST} does not list them): the run would write over them; move them or choose another folder", dir.display())]
    Theirs {
        /// The folder.
        dir: PathBuf,
        /// Their names, comma-separated.
        names: String,
    },
    /// The manifest's name is taken by something that is not a regular file.
    #[error("{}: not a manifest written by mill-host (not a regular file); move it or choose another folder", .0.display())]
    NotAManifest(PathBuf),
    /// A file of the folder cannot be read, removed or written.
    #[error("cannot {action} {}{}: {}", path.display(), if *earlier { " of an earlier run" } else { "" }, io_reason(source))]
    File {
        /// "read", "remove", "write".
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// A file an earlier run listed (not the manifest).
        earlier: bool,
        /// Why.
        source: io::Error,
    },
    /// A file the run wrote was removed before its end.
    #[error("{}: written by this run but gone by its end (removed during the run)", .0.display())]
    Gone(PathBuf),
}

type Result<T> = std::result::Result<T, RunDirError>;

fn failed(dir: &Path, e: io::Error) -> RunDirError {
    RunDirError::Create { dir: dir.to_path_buf(), source: e }
}

fn file(action: &'static str, path: &Path, earlier: bool) -> impl FnOnce(io::Error) -> RunDirError {
    let path = path.to_path_buf();
    move |source| RunDirError::File { action, path, earlier, source }
}

/// Claims a new folder `root/run-STAMP`, or `-2`, `-3`, … when taken.
pub fn create_unique_dir(root: &Path, stamp: &str) -> Result<PathBuf> {
    std::fs::create_dir_all(root).map_err(|e| failed(root, e))?;
    for n in 1u32.. {
        let dir = match n {
            1 => root.join(format!("run-{stamp}")),
            _ => root.join(format!("run-{stamp}-{n}")),
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => {
                sweep_siblings(root, &dir);
                return Ok(dir);
            }
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(failed(&dir, e)),
        }
    }
    unreachable!("more than 2^32 runs in one second")
}

/// The dead processes' temporaries in the run folders of `root` other than
/// `mine` ([`crate::output::remove_dead_temporaries`]).
fn sweep_siblings(root: &Path, mine: &Path) -> Vec<PathBuf> {
    let mut removed = Vec::new();
    for e in std::fs::read_dir(root).into_iter().flatten().flatten() {
        let run = e.file_name().to_string_lossy().starts_with("run-");
        if run && e.file_type().is_ok_and(|t| t.is_dir()) && e.path() != mine {
            removed.extend(crate::output::remove_dead_temporaries(&e.path()));
        }
    }
    removed
}

/// The files a run writes into its folder besides its traces.
fn products() -> impl Iterator<Item = &'static str> {
    ["summary.json", "afc.csv"].into_iter().chain(crate::report::FILES.iter().copied())
}

/// The folder of a run: `explicit` (created if missing; an earlier run in
/// it is removed, see the module documentation), or a new
/// `runs/run-YYYYMMDD-HHMMSS[-N]`. `names`: the traces the run writes
/// (with their `*.incomplete.csv` or `.mcap`), recorded with every other file it may
/// write before it starts, so that even a killed run's files go with the
/// next run. `named`: those of them the user named as an output (`--out`),
/// which may replace a file of the user's.
pub fn create_run_dir(explicit: Option<&Path>, names: &[&str], named: &[&str]) -> Result<PathBuf> {
    let dir = match explicit {
        Some(dir) => {
            if dir.exists() && !dir.is_dir() {
                return Err(RunDirError::NotAFolder(dir.to_path_buf()));
            }
            // A dangling link: create_dir_all would say only "file exists".
            if let (false, Ok(to)) = (dir.exists(), std::fs::read_link(dir)) {
                return Err(RunDirError::DanglingLink { dir: dir.to_path_buf(), to });
            }
            std::fs::create_dir_all(dir).map_err(|e| failed(dir, e))?;
            dir.to_path_buf()
        }
        None => {
            let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
            create_unique_dir(Path::new(RUNS), &stamp(now))?
        }
    };
    hold(&dir)?;
    let mut listed: Vec<String> = Vec::new();
    for n in names.iter().chain(named) {
        listed.push(n.to_string());
        if n.ends_with(".csv") || n.ends_with(".mcap") {
            listed.push(crate::output::incomplete_path(Path::new(n)).to_string_lossy().into_owned());
        }
    }
    listed.extend(products().map(String::from));
    if explicit.is_some() {
        let earlier = earlier_run(&dir)?;
        // Only a regular file the earlier run listed is its own; anything
        // else under a name the run writes is the user's (a symlink too).
        let own = |n: &str| {
            earlier.iter().any(|e| e == n) && std::fs::symlink_metadata(dir.join(n)).is_ok_and(|m| m.is_file())
        };
        let theirs: Vec<&str> = listed
            .iter()
            .map(String::as_str)
            .filter(|n| !named.contains(n) && std::fs::symlink_metadata(dir.join(n)).is_ok() && !own(n))
            .collect();
        if !theirs.is_empty() {
            return Err(RunDirError::Theirs { dir, names: theirs.join(", ") });
        }
        remove_earlier_run(&dir, &earlier)?;
    }
    write_manifest(&dir, &listed)?;
    Ok(dir)
}

/// The folders this process holds: (device, inode) and the open folder
/// whose `flock` holds it. Held until the process ends; a second claim of
/// the same folder by this process (a test's runs) is granted.
static HELD: Mutex<Vec<(u64, u64, File)>> = Mutex::new(Vec::new());

/// Takes the folder's exclusive lock, or says which live run holds it.
fn hold(dir: &Path) -> Result<()> {
    use std::os::fd::AsRawFd;
    let f = File::open(dir).map_err(|e| failed(dir, e))?;
    let m = f.metadata().map_err(|e| failed(dir, e))?;
    let mut held = HELD.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if held.iter().any(|(dev, ino, _)| (*dev, *ino) == (m.dev(), m.ino())) {
        return Ok(());
    }
    // SAFETY: `f` is an open descriptor for the duration of the call.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let e = io::Error::last_os_error();
        if e.kind() != io::ErrorKind::WouldBlock {
            return Err(RunDirError::Lock { dir: dir.to_path_buf(), source: e });
        }
        let pid = crate::output::flock_holder(m.ino()).map_or_else(|| "unknown".to_string(), |p| p.to_string());
        return Err(RunDirError::InUse { dir: dir.to_path_buf(), pid });
    }
    held.push((m.dev(), m.ino(), f));
    Ok(())
}

/// The names the folder's manifest lists (none without one). A manifest
/// that is not a regular file is not this module's: refused, not followed.
fn earlier_run(dir: &Path) -> Result<Vec<String>> {
    let manifest = dir.join(MANIFEST);
    match std::fs::symlink_metadata(&manifest) {
        Ok(m) if !m.is_file() => return Err(RunDirError::NotAManifest(manifest)),
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
        _ => {}
    }
    let text = std::fs::read_to_string(&manifest).map_err(file("read", &manifest, false))?;
    // A name with a separator or a dot-dot is no file this module wrote.
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|n| !(n.is_empty() || n.contains('/') || *n == "." || *n == ".." || *n == MANIFEST))
        .map(String::from)
        .collect())
}

/// Removes the files an earlier run's manifest listed (`earlier`: plain
/// names in `dir`, regular files only), then the manifest.
fn remove_earlier_run(dir: &Path, earlier: &[String]) -> Result<()> {
    for name in earlier {
        let p = dir.join(name);
        if std::fs::symlink_metadata(&p).is_ok_and(|m| m.is_file()) {
            std::fs::remove_file(&p).map_err(file("remove", &p, true))?;
        }
    }
    let manifest = dir.join(MANIFEST);
    std::fs::remove_file(&manifest)
        .or_else(|e| if e.kind() == io::ErrorKind::NotFound { Ok(()) } else { Err(e) })
        .map_err(file("remove", &manifest, false))
}

fn write_manifest(dir: &Path, names: &[String]) -> Result<()> {
    let mut text = names.join("\n");
    text.push('\n');
    let manifest = dir.join(MANIFEST);
    crate::output::AtomicFile::write_all(&manifest, &text).map_err(file("write", &manifest, false))
}

/// At the end of a successful run: the manifest lists what it wrote
/// (`written`, paths in `dir`).
pub fn finish_run_dir(dir: &Path, written: &[PathBuf]) -> Result<()> {
    // A run never reports a file that is not there (removed by hand during the run).
    if let Some(gone) = written.iter().find(|p| std::fs::symlink_metadata(p).is_err()) {
        return Err(RunDirError::Gone(gone.clone()));
    }
    // A trace written elsewhere (`simulate --out X --report DIR`) is not the folder's.
    let names: Vec<String> = written
        .iter()
        .filter(|p| p.parent() == Some(dir))
        .filter_map(|p| p.file_name())
        .map(|n| n.to_string_lossy().into_owned())
        .collect();
    write_manifest(dir, &names)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stamp_is_the_utc_date_and_time() {
        assert_eq!(stamp(0), "19700101-000000");
        // 2024-02-29 23:59:59 UTC.
        assert_eq!(stamp(1_709_251_199), "20240229-235959");
    }

    #[test]
    fn two_runs_in_the_same_second_get_two_folders() {
        let root = tempfile::tempdir().unwrap();
        let runs = root.path().join("runs");
        let a = create_unique_dir(&runs, "20260101-120000").unwrap();
        let b = create_unique_dir(&runs, "20260101-120000").unwrap();
        let c = create_unique_dir(&runs, "20260101-120000").unwrap();
        assert_eq!(a, runs.join("run-20260101-120000"));
        assert_eq!(b, runs.join("run-20260101-120000-2"));
        assert_eq!(c, runs.join("run-20260101-120000-3"));
        // From many threads at once: every claim is a different folder.
        let claimed: Vec<PathBuf> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..8).map(|_| s.spawn(|| create_unique_dir(&runs, "20260101-130000").unwrap())).collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let mut unique = claimed.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), 8, "{claimed:?}");
    }

    #[test]
    fn a_new_run_folder_sweeps_a_killed_runs_temporaries_beside_it() {
        let root = tempfile::tempdir().unwrap();
        let runs = root.path().join("runs");
        let killed = create_unique_dir(&runs, "20260101-120000").unwrap();
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let left = killed.join(format!(".trace-off.csv.tmp-{dead}"));
        let live = killed.join(".trace-on.csv.tmp-1");
        for p in [&left, &live] {
            std::fs::write(p, "rows").unwrap();
        }
        std::fs::write(runs.join(format!(".x.tmp-{dead}")), "not a run folder's").unwrap();
        let next = create_unique_dir(&runs, "20260101-120001").unwrap();
        assert!(!left.exists(), "the dead run's temporary is swept");
        assert!(live.exists(), "a live process's temporary is kept");
        assert!(runs.join(format!(".x.tmp-{dead}")).exists());
        assert!(next.is_dir());
    }

    #[test]
    fn an_explicit_folder_holds_one_run_and_never_loses_a_users_file() {
        let dir = tempfile::tempdir().unwrap();
        let today = dir.path().join("today");
        let d = create_run_dir(Some(&today), &["trace-off.csv", "trace-on.csv"], &[]).unwrap();
        // The user's own files, two of them named like a run's.
        for f in ["notes.txt", "trace-notes.csv", "my-diagram.svg"] {
            std::fs::write(d.join(f), "mine").unwrap();
        }
        // A run that wrote its traces, a plot and a summary.
        let written: Vec<PathBuf> =
            ["trace-off.csv", "trace-on.csv", "vertical.svg", "summary.json"].iter().map(|f| d.join(f)).collect();
        for p in &written {
            std::fs::write(p, "first run").unwrap();
        }
        finish_run_dir(&d, &written).unwrap();
        // A second run starts and fails in its second trace.
        let d = create_run_dir(Some(&today), &["trace-off.csv", "trace-on.csv"], &[]).unwrap();
        std::fs::write(d.join("trace-off.csv"), "second run").unwrap();
        std::fs::write(d.join("trace-on.incomplete.csv"), "second run, cut").unwrap();
        let names = |d: &Path| {
            let mut v: Vec<String> =
                std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
            v.sort();
            v
        };
        // Nothing of the first run beside the second's.
        assert_eq!(
            names(&d),
            [MANIFEST, "my-diagram.svg", "notes.txt", "trace-notes.csv", "trace-off.csv", "trace-on.incomplete.csv"]
        );
        // A third run removes the failed one's files too, the user's never.
        let d = create_run_dir(Some(&today), &["trace.csv"], &[]).unwrap();
        assert_eq!(names(&d), [MANIFEST, "my-diagram.svg", "notes.txt", "trace-notes.csv"]);
        // A file is not a folder.
        assert!(create_run_dir(Some(&d.join("notes.txt")), &[], &[]).is_err());
    }

    #[test]
    fn a_stale_incomplete_trace_is_removed_when_the_trace_completes() {
        let dir = tempfile::tempdir().unwrap();
        let d = create_run_dir(Some(dir.path()), &["trace-on.csv"], &[]).unwrap();
        std::fs::write(d.join("trace-on.incomplete.csv"), "a failed run's rows").unwrap();
        let mut t = crate::output::TraceWriter::create(Some(&d.join("trace-on.csv")), &["a"]).unwrap();
        t.row(&[1.0]).unwrap();
        t.finish().unwrap();
        assert!(!d.join("trace-on.incomplete.csv").exists());
        assert!(d.join("trace-on.csv").exists());
    }
}
