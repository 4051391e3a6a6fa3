//! `mill-host regress`: every scenario of `scenarios/` against its golden
//! fingerprint in `golden/`, in parallel on the cores.
//!
//! A golden file holds the trace digest and per-column hashes of blocks of
//! the trace (10 ms of a run, one point of a sweep), so that a mismatch names
//! the scenario, the first differing signal and where it first differs. Runs
//! are in-process and lockstep: the same bits as over iceoryx2 (tested).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use serde_json::{json, Value};

use crate::output::{AtomicFile, Fingerprint, TraceDigest};
use crate::scenario::{InputError, Scenario};
use crate::sim::{self, Direction, RunError};

/// Columns of a sweep's fingerprint.
const SWEEP_COLUMNS: &[&str] = &["sigma_rad_s", "direction", "amplitude_m"];

/// What happened to one scenario.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// Same digest as the golden one.
    Pass,
    /// Different: where.
    Fail(String),
    /// Golden written (`--bless`).
    Blessed,
    /// Not run to the end: stopped by Ctrl-C (or SIGTERM) before or during it.
    NotRun,
}

/// One scenario's result.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// File stem of the scenario.
    pub name: String,
    /// Verdict.
    pub verdict: Verdict,
    /// Its digest.
    pub digest: String,
    /// Wall time of the run.
    pub seconds: f64,
}

/// The scenario files of a folder, sorted.
pub fn cases(dir: &Path) -> Result<Vec<PathBuf>, InputError> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| InputError(format!("cannot read {}: {}", dir.display(), crate::text::io_reason(&e))))?;
    let mut out: Vec<PathBuf> =
        entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "toml")).collect();
    out.sort();
    if out.is_empty() {
        return Err(InputError(format!("{}: no scenario files (*.toml)", dir.display())));
    }
    Ok(out)
}

/// Runs one scenario and fingerprints what it produces.
pub fn fingerprint(sc: &Scenario) -> Result<(String, Fingerprint), RunError> {
    match &sc.sweep {
        Some((axis, sigmas)) => {
            let points = sim::sweep(sc, *axis, sigmas)?;
            let mut digest = TraceDigest::new(SWEEP_COLUMNS);
            let mut f = Fingerprint::new(SWEEP_COLUMNS, points.len(), 1);
            for (i, p) in points.iter().enumerate() {
                let dir = if p.direction == Direction::Up { 1.0 } else { -1.0 };
                let row = [p.sigma_rad_s, dir, p.amplitude_m];
                digest.row(&row);
                f.row(i as u64, &row);
            }
            Ok((digest.finish(), f))
        }
        None => {
            let lp = sim::inproc_loop(sc)?;
            let s = sim::run_loop_with(sc, lp, None, sim::Trace::create(sc, None, true)?)?;
            let f = s.fingerprint.unwrap_or_default();
            Ok((s.digest, f))
        }
    }
}

/// The digest a golden file holds, if it is readable.
pub fn golden_digest(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    from_json(&serde_json::from_str::<Value>(&text).ok()?).map(|(digest, _)| digest)
}

fn to_json(name: &str, digest: &str, f: &Fingerprint) -> Value {
    json!({
        "scenario": name,
        "digest": digest,
        "columns": f.columns,
        "block_rows": f.block_rows,
        "block_start": f.block_start,
        "blocks": f.blocks.iter().map(|b| b.iter().map(|h| format!("{h:016x}")).collect::<Vec<_>>()).collect::<Vec<_>>(),
    })
}

fn from_json(v: &Value) -> Option<(String, Fingerprint)> {
    let digest = v["digest"].as_str()?.to_string();
    let columns = v["columns"].as_array()?.iter().map(|c| c.as_str().map(str::to_string)).collect::<Option<_>>()?;
    let block_start = v["block_start"].as_array()?.iter().map(Value::as_f64).collect::<Option<_>>()?;
    let blocks = v["blocks"]
        .as_array()?
        .iter()
        .map(|b| b.as_array()?.iter().map(|h| u64::from_str_radix(h.as_str()?, 16).ok()).collect::<Option<Vec<_>>>())
        .collect::<Option<_>>()?;
    let block_rows = v["block_rows"].as_u64()? as usize;
    Some((digest, Fingerprint { columns, block_rows, blocks, block_start }))
}

fn judge(path: &Path, golden_dir: &Path, bless: bool) -> Outcome {
    let name = stem(path);
    let started = Instant::now();
    let outcome = |verdict, digest: String| Outcome {
        name: name.clone(),
        verdict,
        digest,
        seconds: started.elapsed().as_secs_f64(),
    };
    let stopped = || crate::stop::INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed);
    if stopped() {
        return outcome(Verdict::NotRun, String::new());
    }
    let sc = match Scenario::load(Some(path), &[]) {
        Ok(s) => s,
        Err(e) => return outcome(Verdict::Fail(format!("bad scenario: {e}")), String::new()),
    };
    let (digest, f) = match fingerprint(&sc) {
        Ok(x) => x,
        // A case Ctrl-C stopped did not fail: it was not run to the end.
        Err(crate::sim::RunError::Interrupted { .. }) => return outcome(Verdict::NotRun, String::new()),
        Err(_) if stopped() => return outcome(Verdict::NotRun, String::new()),
        Err(e) => return outcome(Verdict::Fail(format!("run failed: {e}")), String::new()),
    };
    let golden = golden_dir.join(format!("{name}.json"));
    if bless {
        let text = serde_json::to_string_pretty(&to_json(&name, &digest, &f)).unwrap_or_default();
        return match AtomicFile::write_all(&golden, &text) {
            Ok(()) => outcome(Verdict::Blessed, digest),
            Err(e) => outcome(Verdict::Fail(format!("cannot write {}: {e}", golden.display())), digest),
        };
    }
    let Some((want, wf)) = std::fs::read_to_string(&golden)
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .and_then(|v| from_json(&v))
    else {
        return outcome(
            Verdict::Fail(format!("no readable golden {} (run `mill-host regress --bless`)", golden.display())),
            digest,
        );
    };
    if want == digest {
        return outcome(Verdict::Pass, digest);
    }
    let at = match wf.first_difference(&f) {
        Some((t, column)) if sc.sweep.is_some() => format!("{column} first differs at sigma = {t} rad/s"),
        Some((t, column)) => format!(
            "{column} first differs in t = [{t:.4}, {:.4}) s",
            t + wf.block_rows as f64 / sc.plant.control_rate_hz * sc.record_every as f64
        ),
        None => "the digest differs but every block matches (the golden file is inconsistent)".into(),
    };
    outcome(Verdict::Fail(format!("digest {digest} ≠ golden {want}: {at}")), digest)
}

/// Most workers `regress` accepts. Each case is one single-threaded run,
/// so workers beyond the cores only queue; 256 is above the cores of any
/// machine this runs on, and its stacks (2 MiB of address space each) are
/// bounded. The command line refuses more (exit status 2).
pub const MAX_THREADS: usize = 256;

/// Runs every case on `threads` workers (at most one a case); results in
/// the order of `cases`. A case whose run panicked is a failure, never lost.
/// Each case prints a progress line on stderr when it is done (`regress:
/// NAME done (K/N)`): a long regression shows it is moving, and a test
/// that interrupts it has a state to wait for.
pub fn regress(cases: &[PathBuf], golden: &Path, bless: bool, threads: usize) -> Vec<Outcome> {
    let done = AtomicUsize::new(0);
    run_cases(cases, threads, |path| {
        let o = judge(path, golden, bless);
        let k = done.fetch_add(1, Ordering::Relaxed) + 1;
        // A stderr that cannot be written changes nothing (issue 25.3).
        let _ = writeln!(std::io::stderr(), "regress: {} done ({k}/{})", o.name, cases.len());
        o
    })
}

/// The panic's message, when it has one.
fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".into())
}

fn stem(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
}

fn lost(path: &Path, why: &str) -> Outcome {
    Outcome { name: stem(path), verdict: Verdict::Fail(format!("lost: {why}")), digest: String::new(), seconds: 0.0 }
}

/// [`regress`] with the per-case work as a parameter: `min(threads,
/// cases)` workers take cases in turn; each outcome is kept the moment it
/// exists, so a panic loses no other case; a case that panicked, and any
/// case left without an outcome, is a `Fail` starting with "lost:".
pub fn run_cases<F>(cases: &[PathBuf], threads: usize, work: F) -> Vec<Outcome>
where
    F: Fn(&Path) -> Outcome + Sync,
{
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Outcome>>> = Mutex::new(vec![None; cases.len()]);
    let workers = threads.clamp(1, cases.len().max(1));
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(path) = cases.get(i) else { break };
                // The worker goes on after a panic: one case is lost, not its queue.
                let o = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(path)))
                    .unwrap_or_else(|p| lost(path, &format!("worker panicked: {}", panic_message(&*p))));
                results.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(o);
            });
        }
    });
    let results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    results
        .into_iter()
        .zip(cases)
        .map(|(o, path)| o.unwrap_or_else(|| lost(path, "worker panicked before recording an outcome")))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    fn paths(n: usize) -> Vec<PathBuf> {
        (0..n).map(|i| PathBuf::from(format!("case{i}.toml"))).collect()
    }

    fn pass(path: &Path) -> Outcome {
        Outcome { name: stem(path), verdict: Verdict::Pass, digest: "d".into(), seconds: 0.0 }
    }

    #[test]
    fn workers_are_at_most_the_cases() {
        let seen = Mutex::new(HashSet::new());
        let out = run_cases(&paths(3), 64, |p| {
            seen.lock().unwrap().insert(std::thread::current().id());
            // Long enough that every worker would have taken one.
            std::thread::sleep(std::time::Duration::from_millis(20));
            pass(p)
        });
        assert_eq!(out.len(), 3);
        assert!(seen.lock().unwrap().len() <= 3);
        assert!(out.iter().all(|o| o.verdict == Verdict::Pass));
        assert!(run_cases(&[], MAX_THREADS, pass).is_empty());
    }

    #[test]
    fn a_panicking_case_is_a_failure_and_the_others_still_run() {
        for threads in [1, 2, 8] {
            let out = run_cases(&paths(6), threads, |p| {
                if p == Path::new("case2.toml") || p == Path::new("case5.toml") {
                    panic!("boom in {}", p.display());
                }
                pass(p)
            });
            let names: Vec<&str> = out.iter().map(|o| o.name.as_str()).collect();
            assert_eq!(names, ["case0", "case1", "case2", "case3", "case4", "case5"], "in the order of the cases");
            for (i, o) in out.iter().enumerate() {
                match (i, &o.verdict) {
                    (2 | 5, Verdict::Fail(why)) => {
                        assert!(why.starts_with("lost: worker panicked") && why.contains("boom"), "{why}")
                    }
                    (2 | 5, v) => panic!("case {i}: {v:?}"),
                    (_, v) => assert_eq!(*v, Verdict::Pass, "case {i} ({threads} threads)"),
                }
            }
            let failed = out.iter().filter(|o| matches!(o.verdict, Verdict::Fail(_))).count();
            assert_eq!(failed, 2, "never \"0 failed\" after a panic");
        }
    }
}
