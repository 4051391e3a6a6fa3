//! One worker: the shard's cases that have no record yet, on a pool of
//! threads, each case's outcome appended to the worker's log the moment it
//! ends (one `write` a record, not synced). A failing case is recorded with
//! its error and the worker goes on; a killed worker loses only the cases
//! it was running (one a thread: their records were never written, or
//! torn), which the next run of the shard picks up.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use serde_json::Value;

use super::log;
use super::store::{Bits, CaseLines, Judged, Judgements, Store};
use super::{Campaign, CampaignError, Case, Record, Shard};
use crate::scenario::{InputError, Scenario};

/// What runs one case (given resolved): its summary as JSON, or the error (one line).
pub type Runner<'a> = dyn Fn(&Campaign, &Case, &Scenario) -> Result<Value, CampaignError> + Sync + 'a;

/// What a worker did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Worked {
    /// Cases of the shard.
    pub owned: usize,
    /// Of them, done before this run (skipped).
    pub skipped: usize,
    /// Run now and recorded ok.
    pub ok: usize,
    /// Run now and recorded failed.
    pub failed: usize,
    /// Left to another live worker that had claimed them.
    pub claimed: usize,
}

/// The value at a dotted path of a summary as table text; `None` when the
/// summary has no such key (a path through a null is null: e.g. the margins
/// of a run without control).
pub fn field(summary: &Value, path: &str) -> Option<String> {
    let v = path.split('.').try_fold(summary, |v, part| if v.is_null() { Some(v) } else { v.get(part) })?;
    Some(match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    })
}

/// This thread's CPU time, s.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the timespec it is given.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        0.0
    }
}

/// Runs one case into its record.
fn run_case(c: &Campaign, case: &Case, sc: &Scenario, runner: &Runner) -> Record {
    let (cpu0, wall0) = (thread_cpu_s(), Instant::now());
    let outcome = runner(c, case, sc).and_then(|summary| {
        c.fields
            .iter()
            .map(|f| field(&summary, f).ok_or_else(|| CampaignError::NoField { kind: c.kind.word(), field: f.clone() }))
            .collect::<Result<Vec<_>, _>>()
    });
    let (status, error, fields) = match outcome {
        Ok(fields) => ("ok", None, fields),
        Err(e) => ("failed", Some(e.to_string()), Vec::new()),
    };
    Record {
        id: case.id.clone(),
        campaign: c.id.clone(),
        status: status.into(),
        error,
        fields,
        cpu_s: thread_cpu_s() - cpu0,
        wall_s: wall0.elapsed().as_secs_f64(),
    }
}

/// The next case a worker's thread runs: the plan's lines read under a
/// lock, so each thread takes cases in increasing order (its lane of the
/// log is in case order).
struct Queue {
    lines: CaseLines,
    index: u64,
}

impl Queue {
    fn next(&mut self, todo: &Bits) -> Result<Option<(u64, String)>, CampaignError> {
        for line in self.lines.by_ref() {
            let (index, case) = (self.index, line?);
            self.index += 1;
            if todo.get(index) {
                return Ok(Some((index, case.id)));
            }
        }
        Ok(None)
    }
}

/// Runs the shard's unfinished cases on `threads` threads; `stop` ends it
/// between cases (Ctrl-C), `progress` is told each finished case. Memory:
/// a bit per case (what to run) and a cursor per log and lane.
pub fn run(
    c: &Campaign,
    store: &Store,
    shard: Shard,
    threads: usize,
    runner: &Runner<'_>,
    stop: &AtomicBool,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Worked, CampaignError> {
    let (plan, _) = Store::read_plan(store.dir())?;
    let mut todo = Bits::new(plan.cases);
    let mut worked = Worked::default();
    let marked = store.marks(plan.cases)?;
    let mut judgements = Judgements::open(store.dir(), &plan, Some(shard), false)?;
    for j in judgements.by_ref() {
        let (index, case, judged) = j?;
        if shard.owns(&case.id) {
            worked.owned += 1;
            match judged {
                Judged::Done(_) => worked.skipped += 1,
                Judged::Absent | Judged::Refused(_) => todo.set(index),
            }
        }
    }
    let to_run = worked.owned - worked.skipped;
    let log = Mutex::new(store.log(&format!("worker-{}-of-{}.log", shard.index, shard.count))?);
    let line = |t: String| {
        if let Ok(mut l) = log.lock() {
            l.line(&t);
        }
    };
    // A killed worker's torn last record: its case is in `todo`; the tail
    // is cut so that the merge does not name it once the case is done.
    for (path, at, why) in &judgements.records.torn {
        if log::cut_torn(path, *at).is_some() {
            line(format!("{}: cut {why} at byte {at} (a killed worker's last); its case runs again", path.display()));
        }
    }
    line(format!(
        "campaign {} ({}), shard {}/{}: {} cases, {} done before, {to_run} to run on {threads} thread(s), pid {}",
        c.name,
        c.id,
        shard.index,
        shard.count,
        worked.owned,
        worked.skipped,
        std::process::id()
    ));
    if to_run == 0 {
        // Nothing to run: no new log (a shard run again when done adds no file).
        line(format!("shard {}/{} ended: nothing to run", shard.index, shard.count));
        return Ok(worked);
    }
    let lanes = threads.clamp(1, to_run);
    let records = Mutex::new(store.shard_log(shard, lanes as u32)?);
    let (_, lines) = Store::read_plan(store.dir())?;
    let queue = Mutex::new(Queue { lines: lines.ids_only(), index: 0 });
    // A record that cannot be written (a full disk) stops the worker, but
    // is no Ctrl-C: `stop` stays as the user left it.
    let write_failed = AtomicBool::new(false);
    let finished = AtomicUsize::new(0);
    let results = Mutex::new((0usize, 0usize, None::<CampaignError>));
    let claimed = AtomicUsize::new(0);
    let fail = |e: CampaignError| {
        results.lock().unwrap_or_else(|e| e.into_inner()).2 = Some(e);
        write_failed.store(true, Ordering::Relaxed);
    };
    std::thread::scope(|s| {
        for lane in 0..lanes as u32 {
            let (records, queue, todo, fail, marked) = (&records, &queue, &todo, &fail, &marked);
            let (line, finished, claimed, results) = (&line, &finished, &claimed, &results);
            let write_failed = &write_failed;
            s.spawn(move || loop {
                if stop.load(Ordering::Relaxed) || write_failed.load(Ordering::Relaxed) {
                    break;
                }
                let next = queue.lock().unwrap_or_else(|e| e.into_inner()).next(todo);
                let (index, id) = match next {
                    Ok(Some(next)) => next,
                    Ok(None) => break,
                    Err(e) => break fail(e),
                };
                // Another `campaign run` on the folder may be running it now.
                let mut claim = match store.claim(index, &id, marked.get(index)) {
                    Ok(Some(claim)) => claim,
                    Ok(None) => {
                        claimed.fetch_add(1, Ordering::Relaxed);
                        progress(finished.fetch_add(1, Ordering::Relaxed) + 1, to_run);
                        continue;
                    }
                    Err(e) => break fail(e),
                };
                // Resolved once, for its id (unless this process planned the
                // folder and so computed it) and for its run.
                let (case, sc) = match c.resolve_as(index as usize, store.checked().then(|| id.clone())) {
                    Ok((case, sc)) if case.id == id => (case, sc),
                    Ok((case, _)) => {
                        break fail(CampaignError::Input(InputError(format!(
                            "{}: case {} is {} now where the folder's plan has {id}: the campaign's cases have changed since it was planned; give another folder",
                            store.dir().display(),
                            index + 1,
                            case.id
                        ))))
                    }
                    Err(e) => break fail(CampaignError::Input(e)),
                };
                let record = run_case(c, &case, &sc, runner);
                if stop.load(Ordering::Relaxed) && record.status != "ok" {
                    // Stopped mid-case (Ctrl-C): not the case's failure; the
                    // next run of the shard runs it again.
                    break;
                }
                let written = serde_json::to_vec(&record).map_err(CampaignError::from).and_then(|payload| {
                    let mut log = records.lock().unwrap_or_else(|e| e.into_inner());
                    let path = log.path.clone();
                    log.append(index, lane, &payload).map_err(|source| CampaignError::Record { path, source })
                });
                claim.recorded = written.is_ok();
                drop(claim);
                let mut r = results.lock().unwrap_or_else(|e| e.into_inner());
                let write_error = match (written, record.status.as_str()) {
                    (Err(e), _) => {
                        r.2 = Some(e);
                        true
                    }
                    (Ok(()), "ok") => {
                        r.0 += 1;
                        false
                    }
                    (Ok(()), _) => {
                        r.1 += 1;
                        false
                    }
                };
                drop(r);
                line(format!(
                    "case {} {} {} in {:.3} s{}",
                    case.index + 1,
                    case.id,
                    record.status,
                    record.wall_s,
                    record.error.as_deref().map_or(String::new(), |e| format!(": {e}"))
                ));
                progress(finished.fetch_add(1, Ordering::Relaxed) + 1, to_run);
                if write_error {
                    write_failed.store(true, Ordering::Relaxed);
                }
            });
        }
    });
    let (ok, failed, write_error) = results.into_inner().unwrap_or_else(|e| e.into_inner());
    worked.ok = ok;
    worked.failed = failed;
    worked.claimed = claimed.into_inner();
    if let Some(e) = write_error {
        return Err(e);
    }
    line(format!(
        "shard {}/{} ended: {ok} ok, {failed} failed, {} left to another live worker",
        shard.index, shard.count, worked.claimed
    ));
    Ok(worked)
}
