//! `mill-host regress`: every scenario against its golden digest ([`crate::regress`]).

use super::common::outln;
use super::CliError;
use std::path::PathBuf;

use super::common::write_error;
use crate::regress::{self, Verdict};
use crate::scenario::InputError;
use crate::sim::RunError;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Write the golden files from this run instead of checking.
    #[arg(long)]
    bless: bool,
    /// Worker threads (default: the CPUs).
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// Folder of the scenarios.
    #[arg(long, value_name = "DIR", default_value = "scenarios")]
    scenarios: PathBuf,
    /// Folder of the golden files.
    #[arg(long, value_name = "DIR", default_value = "golden")]
    golden: PathBuf,
}

pub fn main(a: Args) -> Result<(), CliError> {
    let cases = regress::cases(&a.scenarios)?;
    if let Some(t) = a.threads {
        if t == 0 || t > regress::MAX_THREADS {
            return Err(InputError(format!(
                "--threads {t}: need 1 to {} workers (at most one runs per case)",
                regress::MAX_THREADS
            ))
            .into());
        }
    }
    let golden = &a.golden;
    if a.bless {
        std::fs::create_dir_all(golden).map_err(|e| write_error(golden, e))?;
    } else if !golden.is_dir() {
        return Err(InputError(format!(
            "{}: no golden folder (run `mill-host regress --bless` first)",
            golden.display()
        ))
        .into());
    }
    let n = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let started = std::time::Instant::now();
    // Work under way from the first case to the table: Ctrl-C between two
    // cases' runs stops the rest ("not run") instead of ending the process
    // before the table.
    let _active = crate::stop::Active::start();
    let outcomes = regress::regress(&cases, golden, a.bless, n);
    let mut failed = Vec::new();
    let mut not_run = 0;
    for o in &outcomes {
        let (word, detail) = match &o.verdict {
            Verdict::Pass => ("pass", String::new()),
            Verdict::Blessed => ("blessed", String::new()),
            Verdict::NotRun => {
                not_run += 1;
                ("not run", "  (interrupted)".into())
            }
            Verdict::Fail(why) => {
                failed.push(o.name.clone());
                ("FAIL", format!("  {why}"))
            }
        };
        outln!("{:<24} {:<8} {:>6.2} s  {}{detail}", o.name, word, o.seconds, &o.digest.get(..23).unwrap_or(""))?;
    }
    // As many workers as ran: one a case at most.
    let workers = n.clamp(1, cases.len().max(1));
    let not_run_text = if not_run > 0 { format!(", {not_run} not run (interrupted)") } else { String::new() };
    outln!(
        "{} scenarios, {} failed{not_run_text}, {:.2} s on {workers} worker(s)",
        outcomes.len(),
        failed.len(),
        started.elapsed().as_secs_f64()
    )?;
    if not_run > 0 {
        return Err(RunError::Interrupted { t_s: f64::NAN, partial: None }.into());
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(CliError::Mismatch(format!("regression failed: {}", failed.join(", "))))
    }
}
