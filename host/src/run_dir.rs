//! One result, one place: the folder of a run.
//!
//! - Without a folder named, each run gets a new one,
//!   `runs/run-YYYYMMDD-HHMMSS` (UTC), made with `create_dir` (which fails
//!   when it exists: the claim is atomic), and `-2`, `-3`, … when that name
//!   is taken: two runs in the same second get two folders.
//! - A folder named explicitly may hold an earlier run: its files are
//!   replaced by the new run's as they are written (atomically, see
//!   [`crate::output`]), and at the end of a successful run
//!   [`finish_run_dir`] removes every run file this run did not write, so
//!   the folder holds one run. Files that are no run's (see [`is_run_file`])
//!   are left alone. A failed run removes nothing: its `*.incomplete.csv`
//!   sits beside the last good run's files.

use std::io;
use std::path::{Path, PathBuf};

/// Where runs without a folder go.
pub const RUNS: &str = "runs";

/// Whether a file name is one a run writes: `trace.csv`, `trace-*.csv`,
/// `*.incomplete.csv`, `afc.csv`, `summary.json`, `*.svg`, `index.html`.
pub fn is_run_file(name: &str) -> bool {
    name == "trace.csv"
        || (name.starts_with("trace-") && name.ends_with(".csv"))
        || name.ends_with(".incomplete.csv")
        || name.ends_with(".svg")
        || matches!(name, "afc.csv" | "summary.json" | "index.html")
}

/// `YYYYMMDD-HHMMSS` of a time in seconds since 1970 (UTC).
pub fn stamp(unix_s: u64) -> String {
    chrono::DateTime::from_timestamp(unix_s as i64, 0)
        .map_or_else(|| "19700101-000000".into(), |t| t.format("%Y%m%d-%H%M%S").to_string())
}

fn failed(dir: &Path, e: &io::Error) -> String {
    format!("cannot create the run folder {}: {}", dir.display(), crate::scenario::io_reason(e))
}

/// Claims a new folder `root/run-STAMP`, or `-2`, `-3`, … when taken.
pub fn create_unique_dir(root: &Path, stamp: &str) -> Result<PathBuf, String> {
    std::fs::create_dir_all(root).map_err(|e| failed(root, &e))?;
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
            Err(e) => return Err(failed(&dir, &e)),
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

/// The folder of a run: `explicit` (created if missing, and it may hold an
/// earlier run), or a new `runs/run-YYYYMMDD-HHMMSS[-N]`.
pub fn create_run_dir(explicit: Option<&Path>) -> Result<PathBuf, String> {
    match explicit {
        Some(dir) => {
            if dir.exists() && !dir.is_dir() {
                return Err(format!("{}: not a folder (the run's files go into a folder)", dir.display()));
            }
            std::fs::create_dir_all(dir).map_err(|e| failed(dir, &e))?;
            Ok(dir.to_path_buf())
        }
        None => {
            let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
            create_unique_dir(Path::new(RUNS), &stamp(now))
        }
    }
}

/// At the end of a successful run: removes the run files of `dir` that
/// this run did not write (`written`: the paths it wrote, by name within
/// `dir`). Returns what was removed.
pub fn finish_run_dir(dir: &Path, written: &[PathBuf]) -> Result<Vec<PathBuf>, String> {
    let mine: Vec<&std::ffi::OsStr> = written.iter().filter_map(|p| p.file_name()).collect();
    let entries = std::fs::read_dir(dir)
        .map_err(|e| format!("cannot read the run folder {}: {}", dir.display(), crate::scenario::io_reason(&e)))?;
    let mut removed = Vec::new();
    for e in entries.flatten() {
        let name = e.file_name();
        if mine.contains(&name.as_os_str()) || !is_run_file(&name.to_string_lossy()) {
            continue;
        }
        // Only files: a folder named like one is no run's output.
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            continue;
        }
        let p = e.path();
        std::fs::remove_file(&p).map_err(|err| {
            format!("cannot remove {} of an earlier run: {}", p.display(), crate::scenario::io_reason(&err))
        })?;
        removed.push(p);
    }
    removed.sort();
    Ok(removed)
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
    fn an_explicit_folder_holds_one_run_after_a_successful_one() {
        let dir = tempfile::tempdir().unwrap();
        let d = create_run_dir(Some(&dir.path().join("today"))).unwrap();
        // An earlier run: two traces, a failed one, plots, and a user's note.
        for f in ["trace-off.csv", "trace-on.csv", "trace-on.incomplete.csv", "old.svg", "index.html", "notes.txt"] {
            std::fs::write(d.join(f), "earlier").unwrap();
        }
        std::fs::create_dir(d.join("plots.svg")).unwrap();
        // This run wrote only these.
        let written: Vec<PathBuf> = ["trace-on.csv", "summary.json", "index.html"].iter().map(|f| d.join(f)).collect();
        for p in &written {
            std::fs::write(p, "now").unwrap();
        }
        let removed = finish_run_dir(&d, &written).unwrap();
        let names =
            |v: &[PathBuf]| v.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect::<Vec<_>>();
        assert_eq!(names(&removed), ["old.svg", "trace-off.csv", "trace-on.incomplete.csv"]);
        let mut left: Vec<String> =
            std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        left.sort();
        assert_eq!(left, ["index.html", "notes.txt", "plots.svg", "summary.json", "trace-on.csv"]);
        // A file is not a folder.
        assert!(create_run_dir(Some(&d.join("notes.txt"))).is_err());
    }

    #[test]
    fn a_stale_incomplete_trace_is_removed_when_the_trace_completes() {
        let dir = tempfile::tempdir().unwrap();
        let d = create_run_dir(Some(dir.path())).unwrap();
        std::fs::write(d.join("trace-on.incomplete.csv"), "a failed run's rows").unwrap();
        let mut t = crate::output::TraceWriter::create(Some(&d.join("trace-on.csv")), &["a"]).unwrap();
        t.row(&[1.0]).unwrap();
        t.finish().unwrap();
        assert!(!d.join("trace-on.incomplete.csv").exists());
        assert!(d.join("trace-on.csv").exists());
    }
}
