//! One case of a campaign: its run, summarised as JSON ([`run_one`]), and
//! the estimate of its time from two shortened runs ([`probe`]). The same
//! library calls as `mill-host simulate`, `afc`, `sweep` and `regress` make.

use std::path::Path;
use std::time::Instant;

use serde_json::Value;

use super::{Campaign, CampaignError, Case, RunKind};
use crate::output::TraceFormat;
use crate::scenario::{InputError, Scenario};
use crate::sim;

/// Runs two shortened copies of a case: its summary (to check the fields)
/// and the seconds the whole case is expected to take, from a line through
/// the two times (a fixed cost, the design and set-up, plus a cost per
/// simulated second; one short run scaled up would count the fixed cost
/// once per hundredth of a second).
pub fn probe(c: &Campaign, case: &Case) -> Result<(Value, f64), InputError> {
    let sc = c.scenario(case)?;
    // A copy of the case whose simulated time is at most `cap` (per sweep
    // point: settling and measuring), with that simulated time.
    let shortened = |cap: f64| -> (Scenario, f64) {
        let mut s = sc.clone();
        match c.kind {
            RunKind::Simulate => {
                s.duration_s = sc.duration_s.min(cap);
                let d = s.duration_s;
                (s, d)
            }
            RunKind::Sweep { .. } => {
                s.settle_s = sc.settle_s.min(cap / 2.0);
                s.measure_s = sc.measure_s.min(cap / 2.0);
                let d = s.settle_s + s.measure_s;
                (s, d)
            }
            RunKind::Afc { .. } | RunKind::Regress { .. } => (s, 1.0),
        }
    };
    let timed = |s: &Scenario| -> Result<(Value, f64), InputError> {
        let started = Instant::now();
        let summary = run_one(&c.kind, s, case, None).map_err(|e| InputError(format!("case 1: {e}")))?;
        Ok((summary, started.elapsed().as_secs_f64()))
    };
    let full = match c.kind {
        RunKind::Simulate => sc.duration_s,
        RunKind::Sweep { .. } => sc.settle_s + sc.measure_s,
        RunKind::Afc { .. } | RunKind::Regress { .. } => 1.0,
    };
    let (short, d1) = shortened(0.01);
    let (summary, t0) = timed(&short)?;
    if matches!(c.kind, RunKind::Afc { .. } | RunKind::Regress { .. }) {
        return Ok((summary, t0));
    }
    // The first run paid what a process pays once (pages, caches): timed again.
    let (_, t1) = timed(&short)?;
    if d1 >= full {
        return Ok((summary, t1));
    }
    let (longer, d2) = shortened(0.05);
    let (_, t2) = timed(&longer)?;
    let per_second = if d2 > d1 { ((t2 - t1) / (d2 - d1)).max(0.0) } else { 0.0 };
    Ok((summary, t2 + per_second * (full - d2)))
}

/// One case's summary as JSON; a simulate case writes its trace to
/// `trace` when given (`campaign run --traces`).
pub fn run_one(
    kind: &RunKind,
    sc: &Scenario,
    case: &Case,
    trace: Option<(&Path, TraceFormat)>,
) -> Result<Value, CampaignError> {
    match kind {
        RunKind::Simulate => {
            let (out, format) = trace.map_or((None, TraceFormat::Csv), |(p, f)| (Some(p), f));
            let s = sim::simulate_as(sc, &crate::link::LinkChoice::Inproc, out, format)?;
            Ok(serde_json::to_value(crate::summary::Summary::new(sc, &s, out))?)
        }
        RunKind::Afc { axis, sigma } => {
            let sigmas = crate::text::parse_range(sigma)?;
            let (_, s) = crate::curve::afc(sc, *axis, &sigmas, Path::new("-"))?;
            Ok(serde_json::to_value(s)?)
        }
        RunKind::Sweep { axis, sigma } => {
            let sigmas = crate::text::parse_range(sigma)?;
            let (_, _, s) = crate::curve::sweep(sc, *axis, &sigmas, Path::new("-"))?;
            Ok(serde_json::to_value(s)?)
        }
        RunKind::Regress { golden } => {
            let name = case.overrides.first().map(|(_, v)| v.clone()).unwrap_or_default();
            let (digest, _) = crate::regress::fingerprint(sc)?;
            let want = crate::regress::golden_digest(&golden.join(format!("{name}.json")));
            let verdict = match &want {
                Some(w) if *w == digest => "pass",
                Some(_) => "fail",
                None => "no golden",
            };
            Ok(serde_json::json!({ "scenario": name, "digest": digest, "golden": want, "verdict": verdict }))
        }
    }
}
