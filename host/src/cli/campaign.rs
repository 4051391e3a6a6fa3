//! `mill-host campaign plan|run|merge|submit`: many cases of one run over a
//! grid of scenario keys, sharded over machines ([`crate::campaign`]).

use super::common::outln;
use super::CliError;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

use serde::Serialize;

use super::common::print_json;
use crate::campaign::merge::{self, MergeSummary};
use crate::campaign::progress::{duration, Progress};
use crate::campaign::slurm::{self, SubmitOptions};
use crate::campaign::store::Store;
use crate::campaign::worker::{self, Runner};
use crate::campaign::{case, Campaign, CampaignError, Case, RunKind, Shard};
use crate::output::TraceFormat;
use crate::scenario::InputError;
use crate::sim::{self, RunError};

/// Threads a worker may run.
const THREADS_MAX: usize = 256;

#[derive(clap::Subcommand, Debug)]
pub enum Args {
    /// Validates every case, prints the case count, the expected time and each case's stable id.
    #[command(after_help = "Example:\n  mill-host campaign plan campaigns/gain-delay.toml")]
    Plan {
        /// Campaign file (TOML).
        file: PathBuf,
        /// Allow more than 1,000,000 cases.
        #[arg(long)]
        force: bool,
        /// Print every case's id and overrides.
        #[arg(long)]
        cases: bool,
    },
    /// Runs the cases of one shard (all without --shard or a scheduler's variables), one record each; resumes.
    #[command(
        after_help = "Shard from --shard I/N, else SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT, else JOB_COMPLETION_INDEX/MILL_SHARD_COUNT (Kubernetes Indexed Job), else all.\n\nExamples:\n  mill-host campaign run campaigns/gain-delay.toml --out results/gd --threads 2\n  mill-host campaign run campaigns/gain-delay.toml --out results/gd --shard 3/8"
    )]
    Run {
        /// Campaign file (TOML).
        file: PathBuf,
        /// Campaign folder: the plan, one record per case, the logs.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// This worker's shard, I/N.
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Cases run at once (default: the CPUs).
        #[arg(long, value_name = "T")]
        threads: Option<usize>,
        /// Allow more than 1,000,000 cases.
        #[arg(long)]
        force: bool,
        /// Also keep each case's trace, DIR/traces/ID.csv or ID.mcap (run = simulate; one file a case, so for
        /// the cases you will look at, not a million).
        #[arg(long, value_name = "FORMAT", value_parser = crate::cli::common::words::<TraceFormat>())]
        traces: Option<TraceFormat>,
    },
    /// Writes the result table (CSV) of a campaign folder and prints what is done, failed and missing.
    #[command(after_help = "Example:\n  mill-host campaign merge results/gd            # results/gd/results.csv")]
    Merge {
        /// Campaign folder.
        dir: PathBuf,
        /// The table (default DIR/results.csv).
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Submits the campaign as a Slurm job array, waits, merges; again after a failure, only what is missing.
    #[command(
        after_help = "Example:\n  mill-host campaign submit campaigns/gain-delay.toml --out /shared/gd --slurm --array-tasks 8 --max-parallel 4 --time 30:00"
    )]
    Submit {
        /// Campaign file (TOML).
        file: PathBuf,
        /// Campaign folder, on a file system every node sees.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Submit to Slurm (the scheduler this command drives).
        #[arg(long, required = true)]
        slurm: bool,
        /// Array tasks (shards).
        #[arg(long, value_name = "N", default_value_t = 8)]
        array_tasks: u64,
        /// Tasks running at once.
        #[arg(long, value_name = "M", default_value_t = 8)]
        max_parallel: u64,
        /// Slurm partition.
        #[arg(long, value_name = "P")]
        partition: Option<String>,
        /// Slurm time limit per task (e.g. 30:00).
        #[arg(long, value_name = "T")]
        time: Option<String>,
        /// Threads per task.
        #[arg(long, value_name = "T", default_value_t = 1)]
        threads: usize,
        /// Print the job id and return instead of waiting.
        #[arg(long)]
        no_wait: bool,
        /// Allow more than 1,000,000 cases.
        #[arg(long)]
        force: bool,
    },
}

pub fn main(a: Args) -> Result<(), CliError> {
    match a {
        Args::Plan { file, force, cases } => plan(&file, force, cases),
        Args::Run { file, out, shard, threads, force, traces } => {
            let shard = match shard {
                Some(s) => Shard::parse(&s)?,
                None => Shard::from_env(|k| std::env::var(k).ok())?.unwrap_or(Shard::ALL),
            };
            run(&file, &out, shard, threads_of(threads)?, force, traces)
        }
        Args::Merge { dir, out } => {
            let meter = Progress::new("merge");
            let s = merge::merge(&dir, out.as_deref(), &|d, n| meter.tick(d, n));
            meter.finish();
            report(&s?)
        }
        Args::Submit { file, out, slurm: _, array_tasks, max_parallel, partition, time, threads, no_wait, force } => {
            if !(1..=crate::campaign::shard::SHARDS_MAX).contains(&array_tasks) {
                return Err(InputError(format!("--array-tasks {array_tasks}: must be in [1, 100000]")).into());
            }
            if max_parallel == 0 {
                return Err(InputError("--max-parallel 0: at least one task must run".into()).into());
            }
            let o = SubmitOptions { array_tasks, max_parallel, partition, time, threads: threads_of(Some(threads))? };
            submit(&file, &out, &o, no_wait, force)
        }
    }
}

fn threads_of(threads: Option<usize>) -> Result<usize, InputError> {
    match threads {
        Some(0) => Err(InputError("--threads 0: need at least one".into())),
        Some(t) if t > THREADS_MAX => Err(InputError(format!("--threads {t}: at most {THREADS_MAX}"))),
        Some(t) => Ok(t),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

/// Reads a campaign (its cases not yet checked: `Campaign::check` or the
/// folder's plan does that), with its fields checked against what a case
/// of its kind reports (one short probe run of case 1).
fn load(file: &Path, force: bool) -> Result<(Campaign, f64), CliError> {
    let c = Campaign::open(file, force)?;
    let first = c.case(0).map_err(|e| InputError(format!("{}: {e}", file.display())))?;
    let (summary, seconds) = case::probe(&c, &first)?;
    let missing: Vec<&String> = c.fields.iter().filter(|f| worker::field(&summary, f).is_none()).collect();
    if let Some(f) = missing.first() {
        let top: Vec<String> = summary.as_object().map(|o| o.keys().cloned().collect()).unwrap_or_default();
        return Err(InputError(format!(
            "{}: fields: the {} summary has no {f:?} (it has {})",
            file.display(),
            c.kind.word(),
            top.join(", ")
        ))
        .into());
    }
    Ok((c, seconds))
}

#[derive(Serialize)]
struct PlanSummary<'a> {
    campaign: &'a str,
    id: &'a str,
    run: &'static str,
    cases: usize,
    columns: &'a [String],
    fields: &'a [String],
    expected_cpu_s: f64,
}

fn plan(file: &Path, force: bool, cases: bool) -> Result<(), CliError> {
    let (mut c, per_case) = load(file, force)?;
    let meter = Progress::new("plan");
    let (total, mut printed) = (c.count, Ok(()));
    c.check(&mut |case| {
        meter.tick(case.index + 1, total);
        if cases && printed.is_ok() {
            let o: Vec<String> = case.overrides.iter().map(|(k, v)| format!("{k}={v}")).collect();
            printed = outln!("{} {:>6} {}", case.id, case.index + 1, o.join(" "));
        }
        Ok(())
    })?;
    meter.finish();
    printed?;
    let cpu = per_case * c.count as f64;
    ipc::errln!(
        "campaign {:?} (id {}): {} {} cases; about {} of CPU ({} per case, from two short runs of case 1), {} on 2 cores",
        c.name,
        c.id,
        c.count,
        c.kind.word(),
        duration(cpu),
        duration(per_case),
        duration(cpu / 2.0)
    );
    if !cases {
        print_json(&PlanSummary {
            campaign: &c.name,
            id: &c.id,
            run: c.kind.word(),
            cases: c.count,
            columns: &c.keys,
            fields: &c.fields,
            expected_cpu_s: cpu,
        })?;
    }
    Ok(())
}

/// Refuses a campaign file that is where its folder keeps its plan
/// (`campaign run DIR/plan.json --out DIR`): it would be read back as a
/// plan and called unreadable, or written over.
fn check_not_plan(file: &Path, out: &Path) -> Result<(), CliError> {
    use std::os::unix::fs::MetadataExt;
    let plan = out.join("plan.json");
    if let (Ok(f), Ok(p)) = (std::fs::metadata(file), std::fs::metadata(&plan)) {
        if (f.dev(), f.ino()) == (p.dev(), p.ino()) {
            return Err(crate::scenario::InputError(format!(
                "{}: is the plan file of --out {}; keep the campaign file outside its folder",
                file.display(),
                out.display()
            ))
            .into());
        }
    }
    Ok(())
}

/// Opens the campaign folder, planning it (with progress) when it is new.
fn planned(out: &Path, c: &mut Campaign) -> Result<Store, CliError> {
    let meter = Progress::new("plan");
    let total = c.count;
    let store = Store::create(out, c, &mut |case| {
        meter.tick(case.index + 1, total);
        Ok(())
    });
    meter.finish();
    Ok(store?)
}

fn run(
    file: &Path,
    out: &Path,
    shard: Shard,
    threads: usize,
    force: bool,
    traces: Option<TraceFormat>,
) -> Result<(), CliError> {
    check_not_plan(file, out)?;
    let (mut c, _) = load(file, force)?;
    let traces = match (traces, &c.kind) {
        (None, _) => None,
        (Some(format), RunKind::Simulate) => Some((out.join("traces"), format)),
        (Some(_), kind) => {
            return Err(InputError(format!(
                "--traces: a campaign of run = {} writes no time trace per case; allowed with run = simulate",
                kind.word()
            ))
            .into())
        }
    };
    let store = planned(out, &mut c)?;
    if let Some((dir, _)) = &traces {
        std::fs::create_dir_all(dir)
            .map_err(|e| RunError::Io(format!("{}: cannot make it ({})", dir.display(), crate::text::io_reason(&e))))?;
    }
    let runner: &Runner = &|c: &Campaign, case: &Case, sc: &crate::scenario::Scenario| {
        let trace =
            traces.as_ref().map(|(dir, format)| (dir.join(format!("{}.{}", case.id, format.extension())), *format));
        crate::campaign::case::run_one(&c.kind, sc, case, trace.as_ref().map(|(p, f)| (p.as_path(), *f)))
    };
    let _active = crate::stop::Active::start();
    let started = Instant::now();
    let meter = Progress::new(&format!("shard {}/{}", shard.index, shard.count));
    let w = worker::run(&c, &store, shard, threads, runner, &crate::stop::INTERRUPTED, &|d, n| meter.tick(d, n));
    meter.finish();
    let w = w?;
    ipc::errln!(
        "campaign {:?} shard {}/{}: {} cases, {} done before, {} ok, {} failed now, {} run by another live worker, {:.1} s; records in {}",
        c.name,
        shard.index,
        shard.count,
        w.owned,
        w.skipped,
        w.ok,
        w.failed,
        w.claimed,
        started.elapsed().as_secs_f64(),
        out.join("records").display()
    );
    Ok(sim::check_interrupt(f64::NAN)?)
}

fn report(s: &MergeSummary) -> Result<(), CliError> {
    print_json(s)?;
    ipc::errln!(
        "campaign {:?}: {} of {} cases done, {} failed, {} missing; {:.1} s CPU ({:.2} cases per core-second); table {}",
        s.campaign,
        s.done,
        s.cases,
        s.failed.len(),
        s.missing.len(),
        s.cpu_s,
        s.cases_per_core_s,
        s.table
    );
    if s.missing.is_empty() {
        Ok(())
    } else if let Some(first) = s.refused.first() {
        // The same judgement as `run`'s: running again replaces these records.
        Err(RunError::Io(format!(
            "{} cases have no record merge can take ({} refused, first {first}); run or submit the campaign again to run only them",
            s.missing.len(),
            s.refused.len()
        ))
        .into())
    } else {
        Err(RunError::Io(format!(
            "{} cases have no record yet (first {}); run or submit the campaign again to run only them",
            s.missing.len(),
            s.missing[0]
        ))
        .into())
    }
}

fn submit(file: &Path, out: &Path, o: &SubmitOptions, no_wait: bool, force: bool) -> Result<(), CliError> {
    check_not_plan(file, out)?;
    let (mut c, _) = load(file, force)?;
    let store = planned(out, &mut c)?;
    let exe = std::env::current_exe().map_err(|e| RunError::Io(format!("cannot locate mill-host: {e}")))?;
    let job = slurm::submit(&c, &store, file, &exe, o).map_err(CampaignError::from)?;
    let Some(job) = job else {
        ipc::errln!("campaign {:?}: every case has its record; merging", c.name);
        return report(&merge::merge(out, None, &|_, _| ())?);
    };
    std::fs::write(out.join("logs").join("last-job"), format!("{job}\n"))
        .map_err(|e| super::common::write_error(out, e))?;
    if no_wait {
        outln!("{job}")?;
        ipc::errln!(
            "submitted job {job}: {} cases in {} array tasks; `mill-host campaign merge {}` when it ends",
            c.count,
            o.array_tasks,
            out.display()
        );
        return Ok(());
    }
    ipc::errln!(
        "submitted job {job}: {} cases in {} array tasks, at most {} at once",
        c.count,
        o.array_tasks,
        o.max_parallel
    );
    let _active = crate::stop::Active::start();
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let total = c.count;
    // In a log (not a terminal), a line a minute, as `run` writes its progress.
    let last = std::sync::Mutex::new(Instant::now());
    let tick = |active: usize| {
        let line =
            || format!("job {job}: {} of {total} cases recorded, {active} tasks queued or running", store.marked());
        if tty {
            ipc::err!("\r  {} ", line());
        } else if let Ok(mut at) = last.lock() {
            if at.elapsed() >= Duration::from_secs(60) {
                *at = Instant::now();
                ipc::errln!("  {}", line());
            }
        }
    };
    slurm::wait(&job, Duration::from_secs(2), &tick, &|| crate::stop::INTERRUPTED.load(Relaxed))
        .map_err(CampaignError::from)?;
    if tty {
        ipc::errln!();
    }
    if crate::stop::INTERRUPTED.load(Relaxed) {
        ipc::errln!("stopped waiting; job {job} goes on (scancel {job} to cancel it)");
        return Ok(sim::check_interrupt(f64::NAN)?);
    }
    for (task, state) in slurm::unfinished_tasks(&job).map_err(CampaignError::from)? {
        ipc::errln!("  task {task}: {state}");
    }
    report(&merge::merge(out, None, &|_, _| ())?)
}
