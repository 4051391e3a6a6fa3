//! The report's time plots drawn in the browser as well as in SVG: drag
//! across a plot to zoom in on a time span, double-click to see it all,
//! and the legend reads every curve at the cursor's row of the trace.
//!
//! They draw with uPlot ([`UPLOT_VERSION`], MIT; vendored unchanged in
//! `host/vendor/uplot/` with its licence), inlined into `index.html` with
//! the data: the page opens offline and stays one file wherever it is
//! copied, and a run folder holds no file more than before (its list of
//! report files, [`super::FILES`], is unchanged). The values are the
//! trace's, in the plot's unit, written to round-trip: what the legend
//! reads at a row is that row's value, not a thinned or rounded copy.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use super::{Curve, Trace, NEGATIVE_LIMIT};
use crate::plot::{css_color, Chart, Style};

/// The vendored uPlot's version (`host/vendor/uplot/README.md`).
pub const UPLOT_VERSION: &str = "1.6.32";

const UPLOT_JS: &str = include_str!("../../vendor/uplot/uPlot.iife.min.js");
/// Builds the plots from the data (`interactive.js`, beside this file).
const PAGE_JS: &str = include_str!("interactive.js");

/// What `index.html`'s head carries for the plots: uPlot's style and the page's.
pub const HEAD: &str = concat!(
    "<style>",
    include_str!("../../vendor/uplot/uPlot.min.css"),
    "</style>\n<style>.time-plot .plot{min-height:380px}.plot-range,.plot-note{font-size:90%;color:#555;margin:.3em 0}details{margin:.5em 0}</style>\n"
);

/// Rows an interactive plot keeps at most: the default run (2 s at 10 kHz)
/// whole; a longer one every n-th row, which its plot's note states (the
/// page's size grows with the rows: about 20 bytes a value).
pub const MAX_ROWS: usize = 20_000;

/// The time axis every interactive plot of a report shares: every time of
/// every run's trace (one run's when they agree, as a run's two traces
/// do), thinned to [`MAX_ROWS`], with each run's row at each time.
pub struct TimeAxis {
    t: Vec<f64>,
    /// Per run, its row at each time of `t` (none where it has no row).
    rows: Vec<Vec<Option<usize>>>,
    /// Every `step`-th time of the union is kept.
    step: usize,
}

impl TimeAxis {
    /// The axis of `runs`' traces.
    pub fn new(runs: &[(Trace, PathBuf)]) -> Self {
        let times: Vec<&[f64]> = runs.iter().map(|(tr, _)| tr.col("t_s")).collect();
        let mut all: Vec<f64> = match times.first() {
            Some(first) if times.iter().all(|t| t == first) => first.to_vec(),
            _ => {
                let mut u: Vec<f64> = times.iter().flat_map(|t| t.iter().copied()).collect();
                u.sort_by(f64::total_cmp);
                u.dedup();
                u
            }
        };
        all.retain(|t| t.is_finite());
        let step = all.len().div_ceil(MAX_ROWS).max(1);
        let t: Vec<f64> = all.into_iter().step_by(step).collect();
        let rows = times
            .iter()
            .map(|times| {
                // The first row of each time (by its bits: a trace's times are exact copies).
                let mut at = HashMap::with_capacity(times.len());
                for (i, t) in times.iter().enumerate() {
                    at.entry(t.to_bits()).or_insert(i);
                }
                t.iter().map(|t| at.get(&t.to_bits()).copied()).collect()
            })
            .collect();
        Self { t, rows, step }
    }
}

/// A limit line (or a pair, ±): its legend label and its levels.
struct Limit {
    label: String,
    levels: Vec<f64>,
}

/// One curve on the [`TimeAxis`]: none where its run has no row or a value
/// that is not a number.
struct Line {
    label: String,
    color: String,
    values: Vec<Option<f64>>,
}

/// One interactive time plot.
pub struct Plot {
    /// Its element's id: the SVG's file stem ("vertical").
    id: String,
    title: String,
    x_label: String,
    y_label: String,
    lines: Vec<Line>,
    limits: Vec<Limit>,
}

impl Plot {
    /// The plot of the SVG `file`: `chart`'s title, axes and limit lines,
    /// and `curves` at every row of `axis`.
    pub fn new(file: &str, chart: &Chart, curves: &[Curve], runs: &[(Trace, PathBuf)], axis: &TimeAxis) -> Self {
        let lines = curves
            .iter()
            .map(|c| {
                let col = runs[c.run].0.col(c.column);
                let offset = if c.about_mean { super::mean(col) } else { 0.0 };
                let values = axis.rows[c.run]
                    .iter()
                    .map(|row| row.and_then(|i| col.get(i)).map(|v| c.scale * (v - offset)).filter(|v| v.is_finite()))
                    .collect();
                Line { label: c.label.clone(), color: css_color(c.color), values }
            })
            .collect();
        let mut limits: Vec<Limit> = Vec::new();
        for s in chart.series.iter().filter(|s| s.style == Style::Dashed) {
            let Some(&(_, level)) = s.points.first() else { continue };
            match limits.last_mut() {
                Some(l) if s.label == NEGATIVE_LIMIT => l.levels.push(level),
                _ => limits.push(Limit { label: s.label.clone(), levels: vec![level] }),
            }
        }
        Self {
            id: file.trim_end_matches(".svg").to_owned(),
            title: chart.title.clone(),
            x_label: chart.x_label.clone(),
            y_label: chart.y_label.clone(),
            lines,
            limits,
        }
    }

    /// Its `<figure>`: the plot, its readouts, `caption` (HTML-escaped)
    /// and the SVG, embedded as before below a summary line.
    pub fn figure(&self, caption: &str) -> String {
        format!(
            "<figure class=\"time-plot\"><div class=\"plot\" id=\"plot-{id}\"></div>\
             <p class=\"plot-range\" id=\"range-{id}\"></p><p class=\"plot-note\" id=\"note-{id}\"></p>\
             <figcaption>{caption}</figcaption>\
             <details><summary>Static SVG, for papers: <a href=\"{id}.svg\">{id}.svg</a></summary>\
             <img src=\"{id}.svg\" alt=\"{caption}\"></details></figure>\n",
            id = self.id
        )
    }
}

/// A number as JSON: the shortest text that reads back as the same f64
/// (Rust's `{:?}`, which JSON accepts), null for none.
fn number(out: &mut String, v: Option<f64>) {
    match v {
        Some(v) => {
            let _ = write!(out, "{v:?}");
        }
        None => out.push_str("null"),
    }
}

fn numbers(out: &mut String, values: impl IntoIterator<Item = Option<f64>>) {
    out.push('[');
    for (i, v) in values.into_iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        number(out, v);
    }
    out.push(']');
}

/// A string as JSON (its quotes and escapes).
fn string(out: &mut String, s: &str) {
    out.push_str(&serde_json::Value::from(s).to_string());
}

/// The plots' data as JSON, in a fixed order (the page is deterministic).
fn data(axis: &TimeAxis, plots: &[Plot]) -> String {
    let mut out = String::from("{\"step\":");
    let _ = write!(out, "{},\"t\":", axis.step);
    numbers(&mut out, axis.t.iter().map(|&t| Some(t)));
    out.push_str(",\"plots\":[");
    for (i, p) in plots.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        for (key, value) in
            [("{\"id\":", &p.id), (",\"title\":", &p.title), (",\"x\":", &p.x_label), (",\"y\":", &p.y_label)]
        {
            out.push_str(key);
            string(&mut out, value);
        }
        out.push_str(",\"series\":[");
        for (j, l) in p.lines.iter().enumerate() {
            out.push_str(if j > 0 { ",{\"label\":" } else { "{\"label\":" });
            string(&mut out, &l.label);
            out.push_str(",\"color\":");
            string(&mut out, &l.color);
            out.push_str(",\"values\":");
            numbers(&mut out, l.values.iter().copied());
            out.push('}');
        }
        out.push_str("],\"limits\":[");
        for (j, l) in p.limits.iter().enumerate() {
            out.push_str(if j > 0 { ",{\"label\":" } else { "{\"label\":" });
            string(&mut out, &l.label);
            out.push_str(",\"levels\":");
            numbers(&mut out, l.levels.iter().map(|&v| Some(v)));
            out.push('}');
        }
        out.push_str("]}");
    }
    out.push_str("]}");
    out
}

/// The scripts at the end of the page: uPlot, the data, and the page's
/// script that draws the plots from them.
pub fn scripts(axis: &TimeAxis, plots: &[Plot]) -> String {
    // "</" cannot end the data's element early ("<\/" is the same JSON string).
    let data = data(axis, plots).replace("</", "<\\/");
    format!(
        "<script>/* uPlot {UPLOT_VERSION}, MIT licence (host/vendor/uplot/LICENSE) */\n{UPLOT_JS}</script>\n\
         <script type=\"application/json\" id=\"mill-plot-data\">{data}</script>\n<script>{PAGE_JS}</script>\n"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::TraceRow;

    /// A trace with rows at `times`, y = 1e-4·(row + 1) m and x not a
    /// number in its second row.
    fn trace(times: &[f64]) -> Trace {
        let mut text = TraceRow::COLUMNS.join(",");
        for (i, t) in times.iter().enumerate() {
            let row: Vec<String> = TraceRow::COLUMNS
                .iter()
                .map(|c| match *c {
                    "t_s" => format!("{t:?}"),
                    "y_m" => format!("{:?}", 1e-4 * (i + 1) as f64),
                    "x_m" if i == 1 => "NaN".into(),
                    _ => "0.0".into(),
                })
                .collect();
            text.push('\n');
            text.push_str(&row.join(","));
        }
        Trace::parse(&text, "run").unwrap()
    }

    fn curve(run: usize, column: &'static str) -> Curve {
        Curve { label: format!("run {run}"), color: run, run, column, scale: 1e3, about_mean: false }
    }

    /// Runs with other times share the union of them, each curve none
    /// where its run has no row; a value that is not a number is none too.
    #[test]
    fn runs_with_other_times_share_their_union_each_curve_empty_where_it_has_no_row() {
        let runs = vec![(trace(&[0.0, 0.1, 0.2]), PathBuf::new()), (trace(&[0.1, 0.15, 0.2, 0.3]), PathBuf::new())];
        let axis = TimeAxis::new(&runs);
        assert_eq!(axis.t, [0.0, 0.1, 0.15, 0.2, 0.3]);
        assert_eq!(axis.step, 1);
        let chart = Chart::new("t", "time t (s)", "y (mm)");
        let plot = Plot::new("vertical.svg", &chart, &[curve(0, "y_m"), curve(1, "y_m")], &runs, &axis);
        let values: Vec<&[Option<f64>]> = plot.lines.iter().map(|l| l.values.as_slice()).collect();
        let mm = |rows: f64| Some(1e3 * (1e-4 * rows));
        assert_eq!(values[0], [mm(1.0), mm(2.0), None, mm(3.0), None]);
        assert_eq!(values[1], [None, mm(1.0), mm(2.0), mm(3.0), mm(4.0)]);
        let x = Plot::new("horizontal.svg", &chart, &[curve(0, "x_m")], &runs, &axis);
        assert_eq!(x.lines[0].values, [Some(0.0), None, None, Some(0.0), None]);
        let json = data(&axis, &[plot, x]);
        let doc: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert_eq!(doc["plots"][1]["series"][0]["values"], serde_json::json!([0.0, null, null, 0.0, null]));
        // Each number as Rust's shortest round-trip text: JavaScript reads the same f64.
        assert!(json.contains(&format!("{:?}", 1e3 * (1e-4 * 3.0))), "{json}");
    }

    /// A long run is every n-th row, at most MAX_ROWS, each time a row's.
    #[test]
    fn a_long_run_keeps_every_nth_row_and_at_most_max_rows() {
        let times: Vec<f64> = (0..2 * MAX_ROWS + 1).map(|i| i as f64 * 1e-4).collect();
        let runs = vec![(trace(&times), PathBuf::new())];
        let axis = TimeAxis::new(&runs);
        assert_eq!(axis.step, 3);
        assert!(axis.t.len() <= MAX_ROWS && axis.t.len() > MAX_ROWS / 2, "{}", axis.t.len());
        assert!(axis.t.iter().zip(times.iter().step_by(3)).all(|(a, b)| a == b));
        assert!(axis.rows[0].iter().enumerate().all(|(i, r)| *r == Some(3 * i)));
    }

    /// The same runs make the same page, byte for byte, with a plot per
    /// time plot and the SVG embedded in each.
    #[test]
    fn the_same_runs_make_the_same_page() {
        let times: Vec<f64> = (0..500).map(|i| f64::from(i) * 1e-4).collect();
        let pages: Vec<String> = (0..2)
            .map(|_| {
                let dir = tempfile::tempdir().unwrap();
                let report = super::super::Report {
                    title: "t".into(),
                    summary: vec![],
                    runs: vec![(trace(&times), dir.path().join("trace.csv"))],
                    drive_rad_s: 1129.0,
                    afc: None,
                    latency: None,
                    gap: None,
                    limits: None,
                    files: vec![],
                };
                report.write(dir.path()).unwrap();
                std::fs::read_to_string(dir.path().join("index.html")).unwrap()
            })
            .collect();
        assert_eq!(pages[0], pages[1]);
        for id in ["vertical", "horizontal", "film"] {
            assert!(pages[0].contains(&format!("<div class=\"plot\" id=\"plot-{id}\">")), "{id}");
            assert!(pages[0].contains(&format!("<img src=\"{id}.svg\"")), "{id}");
        }
    }

    /// The chart's limit lines become the plot's, a label and its ± levels;
    /// no text of a label can end its script early.
    #[test]
    fn limits_pair_with_their_negatives_and_no_label_ends_the_script() {
        let runs = vec![(trace(&[0.0, 1.0]), PathBuf::new())];
        let axis = TimeAxis::new(&runs);
        let mut chart = Chart::new("t</script><b>", "time t (s)", "y (mm)");
        chart.add("limit", Style::Dashed, 5, vec![(0.0, 0.3), (1.0, 0.3)]);
        chart.add(NEGATIVE_LIMIT, Style::Dashed, 5, vec![(0.0, -0.3), (1.0, -0.3)]);
        chart.add("another", Style::Dashed, 5, vec![(0.0, 2.0), (1.0, 2.0)]);
        let plot = Plot::new("vertical.svg", &chart, &[curve(0, "y_m")], &runs, &axis);
        let limits: Vec<(&str, &[f64])> = plot.limits.iter().map(|l| (l.label.as_str(), l.levels.as_slice())).collect();
        assert_eq!(limits, [("limit", &[0.3, -0.3][..]), ("another", &[2.0][..])]);
        let page = scripts(&axis, &[plot]);
        let data = page.split("id=\"mill-plot-data\">").nth(1).unwrap().split("</script>").next().unwrap();
        assert!(data.contains(r#""title":"t<\/script><b>""#), "{data}");
        let doc: serde_json::Value = serde_json::from_str(data).unwrap();
        assert_eq!(doc["plots"][0]["title"], "t</script><b>");
    }
}
