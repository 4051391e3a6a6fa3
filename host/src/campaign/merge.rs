//! The records of a campaign folder → one result table and a summary. The
//! table is a function of the plan and the records' fields alone (rows in
//! plan order, no times), so it is byte-identical however the cases were
//! sharded, resumed or scheduled. It is written as it is read: the plan's
//! lines and the logs streamed side by side, in case order.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::store::{is_legacy, judge, Judged, Judgements, LegacyPlan, Store, StoredCase};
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

/// The table's rows and the summary, built one case at a time.
struct Table<'a, W: Write> {
    out: &'a mut W,
    fields: usize,
    summary: MergeSummary,
}

impl<W: Write> Table<'_, W> {
    fn header(&mut self, keys: &[String], fields: &[String]) -> std::io::Result<()> {
        let header: Vec<String> = std::iter::once("case_id".to_string())
            .chain(keys.iter().cloned())
            .chain(fields.iter().cloned())
            .chain(std::iter::once("status".to_string()))
            .map(|h| cell(&h))
            .collect();
        writeln!(self.out, "{}", header.join(","))
    }

    fn row(&mut self, case: &StoredCase, judged: Judged) -> std::io::Result<()> {
        let s = &mut self.summary;
        let record = match judged {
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
                (vec![String::new(); self.fields], "failed")
            }
            None => {
                s.missing.push(case.id.clone());
                (vec![String::new(); self.fields], "missing")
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
        writeln!(self.out, "{}", row.join(","))
    }
}

fn summary_of(name: &str, id: &str, cases: usize) -> MergeSummary {
    MergeSummary {
        campaign: name.into(),
        id: id.into(),
        cases,
        done: 0,
        failed: Vec::new(),
        missing: Vec::new(),
        refused: Vec::new(),
        cpu_s: 0.0,
        wall_s: 0.0,
        cases_per_core_s: 0.0,
        table: String::new(),
    }
}

/// Writes the table of a folder to `out`, streaming the plan's lines and
/// the logs in case order (or, for a folder of the layout before shard
/// logs, its record files); `progress` is told each row.
pub fn table(dir: &Path, out: &mut impl Write, progress: &dyn Fn(usize, usize)) -> Result<MergeSummary, RunError> {
    let wrote = |e: std::io::Error| RunError::Io(format!("cannot write the table: {}", crate::text::io_reason(&e)));
    if is_legacy(dir) {
        return legacy(dir, out).map_err(wrote);
    }
    let (plan, _) = Store::read_plan(dir)?;
    let mut t = Table { out, fields: plan.fields.len(), summary: summary_of(&plan.name, &plan.id, plan.cases) };
    t.header(&plan.keys, &plan.fields).map_err(wrote)?;
    let mut judgements = Judgements::open(dir, &plan, None, true)?;
    let mut rows = 0;
    for j in judgements.by_ref() {
        let (_, case, judged) = j?;
        t.row(&case, judged).map_err(wrote)?;
        rows += 1;
        progress(rows, plan.cases);
    }
    if rows != plan.cases {
        return Err(InputError(format!(
            "{}: unreadable plan: {rows} case lines where it plans {}",
            dir.join("plan.json").display(),
            plan.cases
        ))
        .into());
    }
    let records = &judgements.records;
    for (path, at, why) in &records.torn {
        t.summary
            .refused
            .push(format!("{}: {why} at byte {at} (a killed worker's last; its case runs again)", path.display()));
    }
    for (path, why) in &records.unreadable {
        t.summary.refused.push(format!("{}: {why}", path.display()));
    }
    let mut s = t.summary;
    let recorded = s.done + s.failed.len();
    s.cases_per_core_s = if s.cpu_s > 0.0 { recorded as f64 / s.cpu_s } else { 0.0 };
    Ok(s)
}

/// The table of a folder of the layout before shard logs: `plan.json` and
/// one `records/ID.json` per case, judged by the same rule.
fn legacy(dir: &Path, out: &mut impl Write) -> std::io::Result<MergeSummary> {
    let path = dir.join("plan.json");
    let plan: LegacyPlan = serde_json::from_str(&std::fs::read_to_string(&path)?).map_err(std::io::Error::other)?;
    let mut t = Table { out, fields: plan.fields.len(), summary: summary_of(&plan.name, &plan.id, plan.cases.len()) };
    t.header(&plan.keys, &plan.fields)?;
    for case in &plan.cases {
        let file = dir.join("records").join(format!("{}.json", case.id));
        let judged = match std::fs::read(&file) {
            Ok(text) => match judge(&text, &plan.id, plan.fields.len(), &case.id) {
                Ok(r) => Judged::Done(r),
                Err(why) => Judged::Refused(format!("{}: {why}", file.display())),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Judged::Absent,
            Err(e) => Judged::Refused(format!("{}: unreadable ({})", file.display(), crate::text::io_reason(&e))),
        };
        t.row(case, judged)?;
    }
    let mut s = t.summary;
    let recorded = s.done + s.failed.len();
    s.cases_per_core_s = if s.cpu_s > 0.0 { recorded as f64 / s.cpu_s } else { 0.0 };
    Ok(s)
}

/// Merges a campaign folder: writes `out` (default `DIR/results.csv`). A
/// folder that is no campaign's or an `out` that cannot be written where it
/// is asked for (a missing folder, a directory: `output::check_output`) is
/// bad input, refused before the table; a failed write (a full disk) is a
/// failed run.
pub fn merge(dir: &Path, out: Option<&Path>, progress: &dyn Fn(usize, usize)) -> Result<MergeSummary, RunError> {
    // The table never replaces the plan or goes among the records.
    crate::output::protect_input(&dir.join("plan.json"));
    for state in ["records", "logs"] {
        crate::output::protect_state(&dir.join(state));
    }
    if let Some(p) = out {
        crate::output::check_output(p).map_err(|e| InputError(format!("--out {e}")))?;
    }
    if !is_legacy(dir) {
        Store::read_plan(dir)?;
    }
    let target = out.map_or_else(|| dir.join("results.csv"), Path::to_path_buf);
    let failed =
        |e: std::io::Error| RunError::Io(format!("cannot write {}: {}", target.display(), crate::text::io_reason(&e)));
    let mut file = crate::output::AtomicFile::create(&target).map_err(failed)?;
    let mut summary = table(dir, file.out(), progress)?;
    file.commit().map_err(failed)?;
    summary.table = target.display().to_string();
    Ok(summary)
}
