//! The campaign folder:
//!
//! ```text
//! DIR/plan.json              the campaign (line 1), then its cases, one a line, in plan order (written once)
//! DIR/records/I-of-N.A.log   the records of shard I of N, attempt A (framed: `log`)
//! DIR/records/claims         one byte per case: who runs it, and done
//! DIR/logs/…                 one log per worker; the sbatch script and Slurm's output
//! ```
//!
//! Any number of workers on any number of machines may share the folder (a
//! shared file system): the plan is written once (the first worker links
//! it into place, the others check theirs against it), each log by one
//! worker. A folder of the layout before shard logs (`plan.json`, one
//! `records/ID.json` per case) still merges ([`super::merge`]).

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::log::{self, Claims, Records, ShardLog};
use super::{Campaign, CampaignError, Record, Shard};
use crate::scenario::InputError;
use crate::sim::RunError;

/// The campaign as line 1 of `plan.json` keeps it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredPlan {
    /// Campaign id.
    pub id: String,
    /// Campaign name.
    pub name: String,
    /// `mill-host` version that planned it.
    pub version: String,
    /// What each case runs.
    pub run: String,
    /// The collected fields.
    pub fields: Vec<String>,
    /// The override columns.
    pub keys: Vec<String>,
    /// Cases in all (one line each after this one).
    pub cases: usize,
    /// The hash of the campaign's inputs ([`Campaign::inputs`]).
    pub inputs: Option<String>,
}

/// One case of the stored plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredCase {
    /// Stable id.
    pub id: String,
    /// Its value for each of the plan's keys ("" when it does not set it).
    pub values: Vec<String>,
}

impl StoredPlan {
    /// The plan of a checked campaign.
    pub fn of(c: &Campaign) -> Self {
        Self {
            id: c.id.clone(),
            name: c.name.clone(),
            version: env!("CARGO_PKG_VERSION").into(),
            run: c.kind.word().into(),
            fields: c.fields.clone(),
            keys: c.keys.clone(),
            cases: c.count,
            inputs: c.inputs.clone(),
        }
    }
}

impl StoredCase {
    /// A case as its plan line keeps it.
    pub fn of(c: &Campaign, case: &super::Case) -> Self {
        Self { id: case.id.clone(), values: c.keys.iter().map(|k| c.override_of(case, k).to_string()).collect() }
    }
}

/// The cases of `plan.json` (its lines after the first), streamed in plan order.
pub struct CaseLines {
    input: BufReader<std::fs::File>,
    path: PathBuf,
    /// The line read last (one buffer for all: no allocation a line).
    line: Vec<u8>,
    /// Whether the values are read too (merge), or only the ids (run,
    /// submit: a worker of one shard among 100 reads every line of the
    /// plan, twice, to find its cases).
    values: bool,
}

impl CaseLines {
    /// The ids alone: each case's `values` left empty. A line is then
    /// read up to its id's closing quote (an id is 16 hex digits: no
    /// escapes), not parsed as JSON.
    pub fn ids_only(mut self) -> Self {
        self.values = false;
        self
    }
}

/// The id of a plan line `["ID",…]` or `["ID"]`, when it has that plain form.
fn plain_id(line: &[u8]) -> Option<&str> {
    let rest = line.strip_prefix(b"[\"")?;
    let end = rest.iter().position(|&b| b == b'"')?;
    let (id, after) = rest.split_at(end);
    let plain = !id.is_empty() && id.iter().all(u8::is_ascii_alphanumeric);
    (plain && matches!(after.get(1), Some(b',' | b']'))).then(|| std::str::from_utf8(id).ok()).flatten()
}

impl Iterator for CaseLines {
    type Item = Result<StoredCase, InputError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.line.clear();
        let bad = |why: String| InputError(format!("{}: unreadable plan: {why}", self.path.display()));
        match self.input.read_until(b'\n', &mut self.line) {
            Ok(0) => return None,
            Ok(_) => {}
            Err(e) => return Some(Err(bad(crate::text::io_reason(&e)))),
        }
        let line = self.line.strip_suffix(b"\n").unwrap_or(&self.line);
        if !self.values {
            if let Some(id) = plain_id(line) {
                return Some(Ok(StoredCase { id: id.to_owned(), values: Vec::new() }));
            }
        }
        Some(serde_json::from_slice::<Vec<String>>(line).map_err(|e| bad(e.to_string())).and_then(|mut cells| {
            if cells.is_empty() {
                return Err(bad("an empty case line".into()));
            }
            let id = cells.remove(0);
            Ok(StoredCase { id, values: if self.values { cells } else { Vec::new() } })
        }))
    }
}

/// Whether `dir` is a campaign folder of the layout before shard logs: its
/// `plan.json` one pretty-printed JSON document (the plan of today is a
/// line of JSON, then a line per case).
pub fn is_legacy(dir: &Path) -> bool {
    let mut head = [0u8; 2];
    std::fs::File::open(dir.join("plan.json"))
        .is_ok_and(|mut f| std::io::Read::read_exact(&mut f, &mut head).is_ok() && &head == b"{\n")
}

/// The plan a folder of the layout before shard logs keeps (`plan.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LegacyPlan {
    /// Campaign id.
    pub id: String,
    /// Campaign name.
    pub name: String,
    /// The collected fields.
    pub fields: Vec<String>,
    /// The override columns.
    pub keys: Vec<String>,
    /// Every case.
    pub cases: Vec<StoredCase>,
}

/// An open campaign folder.
pub struct Store {
    dir: PathBuf,
    /// The campaign's id and the number of fields a record collects (what [`judge`] checks).
    campaign: String,
    fields: usize,
    claims: Claims,
    /// Whether this process checked every case (its ids are its own).
    checked: bool,
}

/// A case's records as `run` and `merge` both see them ([`judge`]).
#[derive(Debug, PartialEq)]
pub enum Judged {
    /// A whole record of this case of this campaign, ok or failed: done.
    Done(Record),
    /// No record: the case has not run.
    Absent,
    /// A record that merge cannot take, and why (naming the file): `run`
    /// runs the case again.
    Refused(String),
}

/// The one judgement of a record, for `run` (what to run) and `merge`
/// (what to take): a record is done only when it is whole, of case `id` of
/// campaign `campaign`, `ok` with `fields` fields or `failed`; else why not.
pub fn judge(text: &[u8], campaign: &str, fields: usize, id: &str) -> Result<Record, String> {
    let r: Record = serde_json::from_slice(text).map_err(|e| format!("not a whole record ({e})"))?;
    if r.id != id {
        return Err(format!("the record of case {}, not of {id}", r.id));
    }
    if r.campaign != campaign {
        return Err(format!("a record of campaign id {}, not of this campaign's {campaign}", r.campaign));
    }
    match r.status.as_str() {
        "ok" if r.fields.len() != fields => {
            Err(format!("ok with {} fields where the plan collects {fields}", r.fields.len()))
        }
        "ok" | "failed" => Ok(r),
        other => Err(format!("status {other:?}, neither \"ok\" nor \"failed\"")),
    }
}

/// Every case of a folder with its records judged, in plan order: the
/// plan's lines and the logs streamed side by side (memory: one cursor per
/// log and lane). A case with several records (a case run twice) is done
/// when one of them is; refused only when none is.
pub struct Judgements {
    lines: CaseLines,
    /// The logs' records (their torn tails, after the last case).
    pub records: Records,
    index: u64,
    campaign: String,
    fields: usize,
}

impl Judgements {
    /// The cases of `dir`'s plan, with the records of the logs that can
    /// hold a case of `shard` (all for `None`); their `values` read only
    /// when `values` is set ([`CaseLines::ids_only`]).
    pub fn open(dir: &Path, plan: &StoredPlan, shard: Option<Shard>, values: bool) -> Result<Self, InputError> {
        let (_, lines) = Store::read_plan(dir)?;
        let lines = if values { lines } else { lines.ids_only() };
        Ok(Self {
            lines,
            records: Records::open(&dir.join("records"), shard),
            index: 0,
            campaign: plan.id.clone(),
            fields: plan.fields.len(),
        })
    }
}

impl Iterator for Judgements {
    type Item = Result<(u64, StoredCase, Judged), InputError>;
    fn next(&mut self) -> Option<Self::Item> {
        let case = match self.lines.next()? {
            Ok(c) => c,
            Err(e) => return Some(Err(e)),
        };
        let index = self.index;
        self.index += 1;
        let mut judged = Judged::Absent;
        for (frame, path) in self.records.take(index) {
            match judge(&frame.payload, &self.campaign, self.fields, &case.id) {
                Ok(r) => {
                    judged = Judged::Done(r);
                    break;
                }
                Err(why) if judged == Judged::Absent => {
                    judged = Judged::Refused(format!("{}: {why} (the record at byte {})", path.display(), frame.offset))
                }
                Err(_) => {}
            }
        }
        Some(Ok((index, case, judged)))
    }
}

/// A set of case indices, one bit each.
pub struct Bits(Vec<u64>);

impl Bits {
    /// `n` cases, none set.
    pub fn new(n: usize) -> Self {
        Self(vec![0; n.div_ceil(64)])
    }
    /// Sets case `i`.
    pub fn set(&mut self, i: u64) {
        if let Some(w) = self.0.get_mut((i / 64) as usize) {
            *w |= 1 << (i % 64);
        }
    }
    /// Whether case `i` is set.
    pub fn get(&self, i: u64) -> bool {
        self.0.get((i / 64) as usize).is_some_and(|w| w & (1 << (i % 64)) != 0)
    }
}

fn io(path: &Path, e: std::io::Error) -> InputError {
    InputError(format!("{}: {}", path.display(), crate::text::io_reason(&e)))
}

/// A failed write of the folder: a full disk or quota is a failed run (exit
/// 1), not bad input; anything else (no permission, a file in the way) is
/// the folder the user gave.
fn written(path: &Path, e: std::io::Error) -> RunError {
    if is_full(&e) {
        RunError::Io(format!("cannot write {}: {}", path.display(), crate::text::io_reason(&e)))
    } else {
        RunError::Input(io(path, e))
    }
}

/// Whether an error is a full disk or an exhausted quota.
pub fn is_full(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::StorageFull || matches!(e.raw_os_error(), Some(libc::ENOSPC | libc::EDQUOT))
}

impl Store {
    /// Opens `dir` for the campaign `c`: creates it with the plan (checking
    /// every case, `visit`ed as it is), or checks that the plan it holds is
    /// this campaign's (trusting its case ids when it was planned from the
    /// same inputs: [`Campaign::inputs`]; each case a worker runs is
    /// resolved again and compared). Refuses a folder that holds another
    /// campaign, files that are not a campaign's, or the layout before
    /// shard logs.
    pub fn create(
        dir: &Path,
        c: &mut Campaign,
        visit: &mut dyn FnMut(&super::Case) -> Result<(), InputError>,
    ) -> Result<Self, RunError> {
        std::fs::create_dir_all(dir).map_err(|e| written(dir, e))?;
        // Before the plan is written: a file where a subfolder goes.
        for sub in ["records", "logs"] {
            let p = dir.join(sub);
            if std::fs::symlink_metadata(&p).is_ok() && !p.is_dir() {
                return Err(RunError::Input(InputError(format!(
                    "{}: not a folder (a campaign keeps its {sub} there); move it",
                    p.display()
                ))));
            }
        }
        let plan_path = dir.join("plan.json");
        if is_legacy(dir) {
            return Err(RunError::Input(InputError(format!(
                "{}: a campaign folder of the layout before shard logs (plan.json, one record file per case): `mill-host campaign merge {}` still reads it; run the campaign into a new folder to go on",
                dir.display(),
                dir.display()
            ))));
        }
        if !plan_path.exists() {
            let strangers: Vec<String> = std::fs::read_dir(dir)
                .map_err(|e| io(dir, e))?
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n != "records" && n != "logs" && !n.starts_with(".plan.json"))
                .collect();
            if !strangers.is_empty() {
                return Err(RunError::Input(InputError(format!(
                    "{}: holds {} that no campaign wrote; give an empty or new folder",
                    dir.display(),
                    strangers.join(", ")
                ))));
            }
            write_plan(dir, c, visit)?;
        }
        let mut checked = !c.id.is_empty();
        let (theirs, _) = Self::read_plan(dir)?;
        let trusted = c.inputs.is_some() && theirs.inputs == c.inputs && theirs.name == c.name;
        if trusted && c.id.is_empty() {
            c.id = theirs.id.clone();
        } else if c.id.is_empty() {
            c.check(visit)?;
            checked = true;
        }
        if theirs.id != c.id && theirs.name == c.name {
            // Same name, other cases: say what differs, not the name twice.
            return Err(RunError::Input(InputError(format!(
                "{}: holds the records of campaign {:?} as planned before (id {}); its cases have changed since (its base scenario, [set], cases or fields: id {} now); give another folder",
                dir.display(),
                c.name,
                theirs.id,
                c.id
            ))));
        }
        if theirs.id != c.id {
            return Err(RunError::Input(InputError(format!(
                "{}: holds the records of campaign {:?} (id {}), not of {:?} (id {}); give another folder",
                dir.display(),
                theirs.name,
                theirs.id,
                c.name,
                c.id
            ))));
        }
        // Only a folder found to be this campaign's gets its subfolders.
        std::fs::create_dir_all(dir.join("records")).map_err(|e| written(dir, e))?;
        std::fs::create_dir_all(dir.join("logs")).map_err(|e| written(dir, e))?;
        let claims = Claims::open(&dir.join("records")).map_err(|e| written(&dir.join("records/claims"), e))?;
        Ok(Self { dir: dir.to_path_buf(), campaign: c.id.clone(), fields: c.fields.len(), claims, checked })
    }

    /// The plan a campaign folder holds: the campaign and its case lines.
    pub fn read_plan(dir: &Path) -> Result<(StoredPlan, CaseLines), InputError> {
        let path = dir.join("plan.json");
        let file = std::fs::File::open(&path).map_err(|e| {
            InputError(format!("{}: not a campaign folder ({})", dir.display(), crate::text::io_reason(&e)))
        })?;
        let mut input = BufReader::with_capacity(1 << 16, file);
        let mut first = String::new();
        let plan = input
            .read_line(&mut first)
            .map_err(|e| e.to_string())
            .and_then(|_| serde_json::from_str::<StoredPlan>(first.trim_end_matches('\n')).map_err(|e| e.to_string()))
            .map_err(|e| InputError(format!("{}: unreadable plan: {e}", path.display())))?;
        Ok((plan, CaseLines { input, path, line: Vec::new(), values: true }))
    }

    /// The id of the campaign whose records this folder holds.
    pub fn campaign(&self) -> &str {
        &self.campaign
    }

    /// Whether this process resolved every case of the plan itself (when
    /// it did not, each case it runs is resolved again and its id compared).
    pub fn checked(&self) -> bool {
        self.checked
    }

    /// The fields a record of it collects.
    pub fn fields(&self) -> usize {
        self.fields
    }

    /// A new log of this worker's shard, for `lanes` threads.
    pub fn shard_log(&self, shard: Shard, lanes: u32) -> Result<ShardLog, CampaignError> {
        let records = self.dir.join("records");
        ShardLog::create(&records, shard, lanes).map_err(|source| CampaignError::Record { path: records, source })
    }

    /// Claims case `index` for this worker: `None` when another live worker
    /// has it or has recorded it ([`log::Claims`]).
    pub fn claim(&self, index: u64, id: &str, stale: bool) -> Result<Option<log::Claim<'_>>, CampaignError> {
        self.claims.claim(index, stale).map_err(|source| CampaignError::Claim {
            id: id.to_owned(),
            path: self.dir.join("records").join("claims"),
            source,
        })
    }

    /// A worker's log, appended line by line.
    pub fn log(&self, name: &str) -> Result<Log, InputError> {
        let path = self.dir.join("logs").join(name);
        let file = std::fs::OpenOptions::new().create(true).append(true).open(&path).map_err(|e| io(&path, e))?;
        Ok(Log { file: std::io::BufWriter::with_capacity(1 << 16, file), flushed: None })
    }

    /// The claims' marks now ([`log::Claims::snapshot`]).
    pub fn marks(&self, cases: usize) -> Result<Bits, CampaignError> {
        self.claims.snapshot(cases).map_err(|source| CampaignError::Claim {
            id: "(all)".into(),
            path: self.dir.join("records").join("claims"),
            source,
        })
    }

    /// Cases marked recorded in the claims file (a count for progress: the
    /// logs are what [`judge`] reads).
    pub fn marked(&self) -> usize {
        std::fs::read(self.dir.join("records").join("claims")).map_or(0, |b| b.iter().filter(|&&m| m != 0).count())
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// Checks every case of `c` into a plan written aside, then linked into
/// place: of workers starting at once, one plan wins and the others
/// compare theirs with it.
fn write_plan(
    dir: &Path,
    c: &mut Campaign,
    visit: &mut dyn FnMut(&super::Case) -> Result<(), InputError>,
) -> Result<(), RunError> {
    let pid = std::process::id();
    let (body, tmp) = (dir.join(format!(".plan.json.cases-{pid}")), dir.join(format!(".plan.json.tmp-{pid}")));
    let clean = || {
        let _ = std::fs::remove_file(&body);
        let _ = std::fs::remove_file(&tmp);
    };
    let result = (|| -> Result<(), RunError> {
        let mut out = std::io::BufWriter::new(std::fs::File::create(&body).map_err(|e| written(&body, e))?);
        let mut failed = None;
        {
            let keys = c.keys.clone();
            let mut lines = |case: &super::Case| -> Result<(), InputError> {
                let values = keys.iter().map(|k| case.overrides.iter().find(|(o, _)| o == k).map_or("", |(_, v)| v));
                let cells: Vec<&str> = std::iter::once(case.id.as_str()).chain(values).collect();
                let line = serde_json::to_string(&cells).unwrap_or_default();
                if let Err(e) = writeln!(out, "{line}") {
                    failed.get_or_insert(e);
                }
                visit(case)
            };
            c.check(&mut lines)?;
        }
        if let Some(e) = failed {
            return Err(written(&body, e));
        }
        out.flush().map_err(|e| written(&body, e))?;
        drop(out);
        let mut plan = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(|e| written(&tmp, e))?);
        let head = serde_json::to_string(&StoredPlan::of(c)).unwrap_or_default();
        writeln!(plan, "{head}").map_err(|e| written(&tmp, e))?;
        std::io::copy(&mut std::fs::File::open(&body).map_err(|e| written(&body, e))?, &mut plan)
            .map_err(|e| written(&tmp, e))?;
        plan.flush().map_err(|e| written(&tmp, e))?;
        match std::fs::hard_link(&tmp, dir.join("plan.json")) {
            Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists => Err(written(&dir.join("plan.json"), e)),
            _ => Ok(()),
        }
    })();
    clean();
    result
}

/// A worker's log file, written at its first line, then at most once a
/// second and at its end (a worker writes a line a case: a `write` each
/// costs a one-tick case about 1 %; a killed worker loses its last second
/// of lines, never a record).
pub struct Log {
    file: std::io::BufWriter<std::fs::File>,
    flushed: Option<std::time::Instant>,
}

impl Log {
    /// One line (errors writing a log do not stop the campaign).
    pub fn line(&mut self, text: &str) {
        let _ = writeln!(self.file, "{text}");
        if self.flushed.is_none_or(|t| t.elapsed() >= std::time::Duration::from_secs(1)) {
            self.flushed = Some(std::time::Instant::now());
            let _ = self.file.flush();
        }
    }
}
