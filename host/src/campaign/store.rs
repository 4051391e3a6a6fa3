//! The campaign folder:
//!
//! ```text
//! DIR/plan.json           the campaign: its id, fields, columns, every case (written once)
//! DIR/records/ID.json     one per finished case (atomically: present means done)
//! DIR/logs/…              one log per worker; the sbatch script and Slurm's output
//! ```
//!
//! Any number of workers on any number of machines may share the folder (a
//! shared file system): the plan is written once (the first worker links
//! it into place, the others check theirs against it), each record by the
//! one worker whose shard owns the case.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Campaign, CampaignError, Record};
use crate::scenario::InputError;
use crate::sim::RunError;

/// The plan as the folder keeps it.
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
    /// Every case: id and overrides, in plan order.
    pub cases: Vec<StoredCase>,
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
    /// The plan of a campaign.
    pub fn of(c: &Campaign) -> Self {
        Self {
            id: c.id.clone(),
            name: c.name.clone(),
            version: env!("CARGO_PKG_VERSION").into(),
            run: c.kind.word().into(),
            fields: c.fields.clone(),
            keys: c.keys.clone(),
            cases: c
                .cases
                .iter()
                .map(|case| StoredCase {
                    id: case.id.clone(),
                    values: c.keys.iter().map(|k| c.override_of(case, k).to_string()).collect(),
                })
                .collect(),
        }
    }
}

/// An open campaign folder.
pub struct Store {
    dir: PathBuf,
    /// The campaign's id and the number of fields a record collects (what [`judge`] checks).
    campaign: String,
    fields: usize,
}

/// A case's record as `run` and `merge` both see it ([`judge`]).
#[derive(Debug, PartialEq)]
pub enum Judged {
    /// A whole record of this case of this campaign, ok or failed: done.
    Done(Record),
    /// No record: the case has not run.
    Absent,
    /// A record that merge cannot take, and why (naming the file): `run`
    /// runs the case again and replaces it.
    Refused(String),
}

/// The one judgement of a case's record, for `run` (what to run) and
/// `merge` (what to take): a record is done only when it is whole, of case
/// `id` of campaign `campaign`, `ok` with `fields` fields or `failed`.
pub fn judge(dir: &Path, campaign: &str, fields: usize, id: &str) -> Judged {
    let path = dir.join("records").join(format!("{id}.json"));
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Judged::Absent,
        Err(e) => return Judged::Refused(format!("{}: unreadable ({})", path.display(), crate::text::io_reason(&e))),
    };
    let refused = |why: String| Judged::Refused(format!("{}: {why}", path.display()));
    let r: Record = match serde_json::from_str(&text) {
        Ok(r) => r,
        Err(e) => return refused(format!("not a whole record ({e})")),
    };
    if r.id != id {
        return refused(format!("the record of case {}, not of {id}", r.id));
    }
    if r.campaign != campaign {
        return refused(format!("a record of campaign id {}, not of this campaign's {campaign}", r.campaign));
    }
    match r.status.as_str() {
        "ok" if r.fields.len() != fields => {
            refused(format!("ok with {} fields where the plan collects {fields}", r.fields.len()))
        }
        "ok" | "failed" => Judged::Done(r),
        other => refused(format!("status {other:?}, neither \"ok\" nor \"failed\"")),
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
    /// Opens `dir` for the campaign `c`: creates it with the plan, or checks
    /// that the plan it holds is this campaign's. Refuses a folder that
    /// holds another campaign or files that are not a campaign's.
    pub fn create(dir: &Path, c: &Campaign) -> Result<Self, RunError> {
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
        let plan = StoredPlan::of(c);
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
            // Written aside, then linked into place: of workers starting at
            // once, one plan wins and the others compare theirs with it.
            let tmp = dir.join(format!(".plan.json.tmp-{}", std::process::id()));
            let text = serde_json::to_string_pretty(&plan).unwrap_or_default();
            if let Err(e) = std::fs::write(&tmp, text) {
                let _ = std::fs::remove_file(&tmp);
                return Err(written(&tmp, e));
            }
            let linked = std::fs::hard_link(&tmp, &plan_path);
            let _ = std::fs::remove_file(&tmp);
            if let Err(e) = linked {
                if e.kind() != std::io::ErrorKind::AlreadyExists {
                    return Err(written(&plan_path, e));
                }
            }
        }
        let theirs = Self::read_plan(dir)?;
        if theirs.id != plan.id && theirs.name == c.name {
            // Same name, other cases: say what differs, not the name twice.
            return Err(RunError::Input(InputError(format!(
                "{}: holds the records of campaign {:?} as planned before (id {}); its cases have changed since (its base scenario, [set], cases or fields: id {} now); give another folder",
                dir.display(),
                c.name,
                theirs.id,
                c.id
            ))));
        }
        if theirs.id != plan.id {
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
        Ok(Self { dir: dir.to_path_buf(), campaign: c.id.clone(), fields: c.fields.len() })
    }

    /// The plan a campaign folder holds.
    pub fn read_plan(dir: &Path) -> Result<StoredPlan, InputError> {
        let path = dir.join("plan.json");
        let text = std::fs::read_to_string(&path).map_err(|e| {
            InputError(format!("{}: not a campaign folder ({})", dir.display(), crate::text::io_reason(&e)))
        })?;
        serde_json::from_str(&text).map_err(|e| InputError(format!("{}: unreadable plan: {e}", path.display())))
    }

    /// Whether the case has a record merge will take ([`judge`]).
    pub fn done(&self, id: &str) -> bool {
        matches!(judge(&self.dir, &self.campaign, self.fields, id), Judged::Done(_))
    }

    /// Writes a case's record atomically: aside, then renamed into place.
    /// Not synced to disk: a record lost or torn by a machine crash does not
    /// parse, so its case reads as not done and runs again, and a sync per
    /// record would cost more than a short case (3 ms each measured here).
    pub fn write(&self, r: &Record) -> Result<(), CampaignError> {
        let path = self.dir.join("records").join(format!("{}.json", r.id));
        let tmp = self.dir.join("records").join(format!(".{}.json.tmp-{}", r.id, std::process::id()));
        let text = serde_json::to_string(r)?;
        let failed = |source: std::io::Error| {
            let _ = std::fs::remove_file(&tmp);
            CampaignError::Record { path: path.clone(), source }
        };
        std::fs::write(&tmp, text).map_err(failed)?;
        std::fs::rename(&tmp, &path).map_err(failed)
    }

    /// Claims a case for this worker: `None` when another live worker has
    /// it (or it got its record meanwhile). The claim is an exclusive
    /// `flock` on `records/.ID.claim`, which the kernel lets go when its
    /// holder dies, so a killed worker's case is free at once.
    pub fn claim(&self, id: &str) -> Result<Option<Claim>, CampaignError> {
        use std::os::fd::AsRawFd;
        let path = self.dir.join("records").join(format!(".{id}.claim"));
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|source| CampaignError::Claim { id: id.to_owned(), path: path.clone(), source })?;
        // SAFETY: `file` is an open descriptor for the duration of the call.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            return Ok(None);
        }
        // Checked again under the claim: a worker that held it before may
        // have written the record (its claim goes only after the record).
        if self.done(id) {
            return Ok(None);
        }
        Ok(Some(Claim { path, _file: file }))
    }

    /// A worker's log, appended line by line.
    pub fn log(&self, name: &str) -> Result<Log, InputError> {
        let path = self.dir.join("logs").join(name);
        let file = std::fs::OpenOptions::new().create(true).append(true).open(&path).map_err(|e| io(&path, e))?;
        Ok(Log(file))
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// A worker's hold on one case ([`Store::claim`]): removed on drop, after
/// the record (a waiting worker then finds the case done).
pub struct Claim {
    path: PathBuf,
    _file: std::fs::File,
}

impl Drop for Claim {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// A worker's log file.
pub struct Log(std::fs::File);

impl Log {
    /// One line (errors writing a log do not stop the campaign).
    pub fn line(&mut self, text: &str) {
        let _ = writeln!(self.0, "{text}");
    }
}
