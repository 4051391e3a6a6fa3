//! A campaign as a Slurm job array: the sbatch script (kept in the campaign
//! folder for the user to read and reuse), `sbatch --array=…%M`, the wait
//! (`squeue`, then `sacct` for how the tasks ended). Each array task runs
//! `mill-host campaign run FILE --out DIR --shard TASK/N`; a second submit
//! after a failure runs only the shards that still have cases without a
//! record. Slurm schedules; this module writes no scheduler of its own.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

pub use super::error::SlurmError;
use super::store::{Judged, Judgements, Store};
use super::{Campaign, Shard};
use crate::scenario::InputError;

/// How to submit.
#[derive(Clone, Debug)]
pub struct SubmitOptions {
    /// Array tasks (shards), N.
    pub array_tasks: u64,
    /// Tasks running at once, M (`%M`).
    pub max_parallel: u64,
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` (Slurm's format, e.g. `30:00`).
    pub time: Option<String>,
    /// Threads per task (`--cpus-per-task`).
    pub threads: usize,
}

/// A Slurm command that failed, in one line with the command.
fn failed(cmd: &Command, why: &str) -> SlurmError {
    let args: Vec<String> = cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
    let text = why.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ");
    SlurmError::Command { command: format!("{} {}", cmd.get_program().to_string_lossy(), args.join(" ")), said: text }
}

/// Runs a Slurm command; its stdout, or one line naming it and its error.
pub fn slurm(program: &str, args: &[&str]) -> Result<String, SlurmError> {
    let mut cmd = Command::new(program);
    cmd.args(args);
    let out = cmd.output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            SlurmError::NotInstalled(program.to_owned())
        } else {
            failed(&cmd, &e.to_string())
        }
    })?;
    if !out.status.success() {
        let err = crate::text::said(&out.stderr, 3);
        return Err(failed(&cmd, if err.is_empty() { "failed" } else { &err }));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The shell-quoted form of a path.
fn quoted(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', "'\\''"))
}

/// The sbatch script of a campaign: one array task runs one shard.
pub fn script(c: &Campaign, file: &Path, dir: &Path, exe: &Path, o: &SubmitOptions) -> String {
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!(
        "# mill-host campaign {:?} (id {}), {} cases in {} shards.\n",
        c.name, c.id, c.count, o.array_tasks
    ));
    s.push_str("# Submitted by `mill-host campaign submit` as: sbatch --array=SHARDS%M THIS_FILE\n");
    s.push_str("# (task I runs shard I of N; the folder and the files must be on a shared file system).\n");
    s.push_str(&format!(
        "#SBATCH --job-name=mill-{}\n",
        c.name.chars().filter(|ch| ch.is_ascii_alphanumeric() || *ch == '-').collect::<String>()
    ));
    s.push_str(&format!("#SBATCH --cpus-per-task={}\n", o.threads));
    s.push_str(&format!("#SBATCH --output={}/logs/slurm-%A_%a.out\n", dir.display()));
    if let Some(p) = &o.partition {
        s.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(t) = &o.time {
        s.push_str(&format!("#SBATCH --time={t}\n"));
    }
    s.push_str("set -eu\n");
    s.push_str(&format!(
        "exec {} campaign run {} --out {} --shard \"${{SLURM_ARRAY_TASK_ID}}/{}\" --threads {}\n",
        quoted(exe),
        quoted(file),
        quoted(dir),
        o.array_tasks,
        o.threads
    ));
    s
}

/// The shards of `n` that still have a case without a record (the plan
/// and the logs streamed once; memory: a flag per shard).
pub fn shards_to_run(store: &Store, n: u64) -> Result<Vec<u64>, InputError> {
    let (plan, _) = Store::read_plan(store.dir())?;
    let mut open = vec![false; n as usize];
    for j in Judgements::open(store.dir(), &plan, None, false)? {
        let (_, case, judged) = j?;
        if !matches!(judged, Judged::Done(_)) {
            open[Shard::of(&case.id, n) as usize] = true;
        }
    }
    Ok((0..n).filter(|&i| open[i as usize]).collect())
}

/// `0-7` for every shard of 8, else `1,3,6`.
pub fn array_spec(shards: &[u64], n: u64) -> String {
    if shards.len() as u64 == n {
        format!("0-{}", n - 1)
    } else {
        shards.iter().map(u64::to_string).collect::<Vec<_>>().join(",")
    }
}

/// Writes the script and submits the shards still to run; the job id, or
/// `None` when every case already has its record.
pub fn submit(
    c: &Campaign,
    store: &Store,
    file: &Path,
    exe: &Path,
    o: &SubmitOptions,
) -> Result<Option<String>, SlurmError> {
    let dir =
        store.dir().canonicalize().map_err(|source| SlurmError::Path { path: store.dir().to_path_buf(), source })?;
    let file = file.canonicalize().map_err(|source| SlurmError::Path { path: file.to_path_buf(), source })?;
    let path: PathBuf = dir.join("campaign.sbatch");
    crate::output::AtomicFile::write_all(&path, &script(c, &file, &dir, exe, o))
        .map_err(|source| SlurmError::Script { path: path.clone(), source })?;
    let shards = shards_to_run(store, o.array_tasks)?;
    if shards.is_empty() {
        return Ok(None);
    }
    let array = format!("--array={}%{}", array_spec(&shards, o.array_tasks), o.max_parallel);
    let out = slurm("sbatch", &["--parsable", &array, &path.to_string_lossy()])?;
    // `--parsable` prints "JOBID" or "JOBID;CLUSTER".
    let id = out.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|ch| ch.is_ascii_digit()) {
        return Err(SlurmError::NoJobId(out.trim().to_owned()));
    }
    Ok(Some(id))
}

/// Tasks of a job still pending or running (`squeue`).
pub fn active_tasks(job: &str) -> Result<usize, SlurmError> {
    match slurm("squeue", &["-h", "-j", job, "-o", "%i %T"]) {
        Ok(out) => Ok(out.lines().filter(|l| !l.trim().is_empty()).count()),
        // A job that ended a while ago is no longer known to squeue.
        Err(e) if e.said("Invalid job id") => Ok(0),
        Err(e) => Err(e),
    }
}

/// How the tasks of a finished job ended: `(task, state)` of every task
/// that did not complete. From `sacct`; on a cluster without accounting,
/// from `scontrol show job` (which knows a job for `MinJobAge` after it ends).
pub fn unfinished_tasks(job: &str) -> Result<Vec<(String, String)>, SlurmError> {
    let rows: Vec<(String, String)> = match slurm("sacct", &["-n", "-P", "-X", "-j", job, "-o", "JobID,State"]) {
        Ok(out) => out.lines().filter_map(|l| l.split_once('|')).map(|(a, b)| (a.into(), b.into())).collect(),
        Err(e) if e.said("accounting storage is disabled") => {
            let out = slurm("scontrol", &["show", "job", "-o", job])?;
            out.lines()
                .map(|l| {
                    let get =
                        |k: &str| l.split_whitespace().find_map(|w| w.strip_prefix(k)).unwrap_or_default().to_string();
                    (format!("{job}_{}", get("ArrayTaskId=")), get("JobState="))
                })
                .collect()
        }
        Err(e) => return Err(e),
    };
    Ok(rows.into_iter().filter(|(_, state)| !state.starts_with("COMPLETED")).collect())
}

/// Waits until the job has no task left in the queue, calling `tick` with
/// the tasks still active every `every`; stops early when `stop` says so.
pub fn wait(job: &str, every: Duration, tick: &dyn Fn(usize), stop: &dyn Fn() -> bool) -> Result<(), SlurmError> {
    loop {
        let active = active_tasks(job)?;
        tick(active);
        if active == 0 || stop() {
            return Ok(());
        }
        std::thread::sleep(every);
    }
}
