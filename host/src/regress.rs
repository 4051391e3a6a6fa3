//! `mill-host regress`: every scenario of `scenarios/` against its golden
//! fingerprint in `golden/`, in parallel on the cores.
//!
//! A golden file holds the trace digest and per-column hashes of blocks of
//! the trace (10 ms of a run, one point of a sweep), so that a mismatch names
//! the scenario, the first differing signal and where it first differs. Runs
//! are in-process and lockstep: the same bits as over iceoryx2 (tested).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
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
        .map_err(|e| InputError(format!("cannot read {}: {}", dir.display(), crate::scenario::io_reason(&e))))?;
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
            let s = sim::run_loop_with(sc, lp, None, true)?;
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
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let started = Instant::now();
    let outcome = |verdict, digest: String| Outcome {
        name: name.clone(),
        verdict,
        digest,
        seconds: started.elapsed().as_secs_f64(),
    };
    let sc = match Scenario::load(Some(path), &[]) {
        Ok(s) => s,
        Err(e) => return outcome(Verdict::Fail(format!("bad scenario: {e}")), String::new()),
    };
    let (digest, f) = match fingerprint(&sc) {
        Ok(x) => x,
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

/// Runs every case on `threads` workers; results in the order of `cases`.
pub fn regress(cases: &[PathBuf], golden: &Path, bless: bool, threads: usize) -> Vec<Outcome> {
    let next = AtomicUsize::new(0);
    let mut results: Vec<Option<Outcome>> = vec![None; cases.len()];
    let chunks: Vec<Vec<(usize, Outcome)>> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads.max(1))
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(path) = cases.get(i) else { break };
                        mine.push((i, judge(path, golden, bless)));
                    }
                    mine
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().unwrap_or_default()).collect()
    });
    for (i, o) in chunks.into_iter().flatten() {
        results[i] = Some(o);
    }
    results.into_iter().flatten().collect()
}
