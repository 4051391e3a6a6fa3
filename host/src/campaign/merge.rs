//! The records of a campaign folder → one result table and a summary. The
//! table is a function of the plan and the records' fields alone (rows in
//! plan order, no times), so it is byte-identical however the cases were
//! sharded, resumed or scheduled.

use std::path::Path;

use serde::Serialize;

use super::store::{judge, Judged, Store, StoredPlan};
use crate::scenario::InputError;
use crate::sim::RunError;

/// What a merge found.
#[derive(Clone, Debug, Serialize)]
pub struct MergeSummary {
    /// Campaign name.
    pub campaign: String,
    /// Campaign id.
    pub id: String,
    /// Cases planned.
    pub cases: usize,
    /// Recorded ok.
    pub done: usize,
    /// Recorded failed: id and error.
    pub failed: Vec<(String, String)>,
    /// Without a record merge can take: their ids.
    pub missing: Vec<String>,
    /// Of them, those whose record was refused: why, naming the file.
    pub refused: Vec<String>,
    /// CPU time of the recorded cases, s.
    pub cpu_s: f64,
    /// Wall time of the recorded cases, added, s.
    pub wall_s: f64,
    /// Recorded cases per CPU second.
    pub cases_per_core_s: f64,
    /// Where the table went.
    pub table: String,
}

/// One CSV cell: quoted when it holds a comma, a quote or a line break.
fn cell(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// An override as the table shows it: a TOML string without its quotes.
fn shown(toml_text: &str) -> String {
    match format!("v = {toml_text}").parse::<toml::Table>().ok().and_then(|mut t| t.remove("v")) {
        Some(toml::Value::String(s)) => s,
        _ => toml_text.to_string(),
    }
}

/// The table of a folder's plan and records.
pub fn table(dir: &Path, plan: &StoredPlan) -> (String, MergeSummary) {
    let mut out = String::new();
    let header: Vec<String> = std::iter::once("case_id".to_string())
        .chain(plan.keys.iter().cloned())
        .chain(plan.fields.iter().cloned())
        .chain(std::iter::once("status".to_string()))
        .map(|h| cell(&h))
        .collect();
    out.push_str(&header.join(","));
    out.push('\n');
    let mut s = MergeSummary {
        campaign: plan.name.clone(),
        id: plan.id.clone(),
        cases: plan.cases.len(),
        done: 0,
        failed: Vec::new(),
        missing: Vec::new(),
        refused: Vec::new(),
        cpu_s: 0.0,
        wall_s: 0.0,
        cases_per_core_s: 0.0,
        table: String::new(),
    };
    for case in &plan.cases {
        let record = match judge(dir, &plan.id, plan.fields.len(), &case.id) {
            Judged::Done(r) => Some(r),
            Judged::Absent => None,
            Judged::Refused(why) => {
                s.refused.push(why);
                None
            }
        };
        let (fields, status) = match &record {
            Some(r) if r.status == "ok" => {
                s.done += 1;
                (r.fields.clone(), "ok")
            }
            Some(r) => {
                let error = r.error.clone().filter(|e| !e.is_empty()).unwrap_or_else(|| "no error recorded".into());
                s.failed.push((case.id.clone(), error));
                (vec![String::new(); plan.fields.len()], "failed")
            }
            None => {
                s.missing.push(case.id.clone());
                (vec![String::new(); plan.fields.len()], "missing")
            }
        };
        if let Some(r) = &record {
            s.cpu_s += r.cpu_s;
            s.wall_s += r.wall_s;
        }
        let row: Vec<String> = std::iter::once(case.id.clone())
            .chain(case.values.iter().map(|v| if v.is_empty() { String::new() } else { shown(v) }))
            .chain(fields)
            .chain(std::iter::once(status.to_string()))
            .map(|c| cell(&c))
            .collect();
        out.push_str(&row.join(","));
        out.push('\n');
    }
    let recorded = s.done + s.failed.len();
    s.cases_per_core_s = if s.cpu_s > 0.0 { recorded as f64 / s.cpu_s } else { 0.0 };
    (out, s)
}

/// Merges a campaign folder: writes `out` (default `DIR/results.csv`). A
/// folder that is no campaign's or an `out` that cannot be written where it
/// is asked for (a missing folder, a directory: `output::check_output`) is
/// bad input, refused before the table; a failed write (a full disk) is a
/// failed run.
pub fn merge(dir: &Path, out: Option<&Path>) -> Result<MergeSummary, RunError> {
    // The table never replaces the plan or goes among the records.
    crate::output::protect_input(&dir.join("plan.json"));
    for state in ["records", "logs"] {
        crate::output::protect_state(&dir.join(state));
    }
    if let Some(p) = out {
        crate::output::check_output(p).map_err(|e| InputError(format!("--out {e}")))?;
    }
    let plan = Store::read_plan(dir)?;
    let (csv, mut summary) = table(dir, &plan);
    let target = out.map_or_else(|| dir.join("results.csv"), Path::to_path_buf);
    crate::output::AtomicFile::write_all(&target, &csv)
        .map_err(|e| RunError::Io(format!("cannot write {}: {}", target.display(), crate::text::io_reason(&e))))?;
    summary.table = target.display().to_string();
    Ok(summary)
}
