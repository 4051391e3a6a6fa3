//! The report of a run: its plots as SVG and an `index.html` that ties them
//! to the summary and the traces, readable in a browser from the folder (no
//! server, nothing fetched): the time plots also drawn interactively, to
//! zoom and read off (`report/interactive.rs`), the SVGs kept for papers.

use std::fmt::Write as _;
use std::io;
use std::path::{Path, PathBuf};

use shared::force::{GapState, RollGap};
use shared::resonance::PrimaryResonance;

use crate::link::LinkStats;
use crate::output::AtomicFile;
use crate::plot::{Chart, Style};
use crate::sim::{TraceRow, Validity};
use shared::Axis;

mod interactive;

/// Time plots keep at most this many points a series.
const MAX_POINTS: usize = 4000;

/// Why a text is not a trace a run wrote.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    /// The header is not [`TraceRow::COLUMNS`].
    #[error("not a trace (header {0:?})")]
    NotATrace(Vec<String>),
    /// A row with other than the header's number of fields.
    #[error("line {line}: {fields} fields, the header has {width}")]
    Ragged {
        /// Its line (the header is line 1).
        line: usize,
        /// Its fields.
        fields: usize,
        /// The header's.
        width: usize,
    },
    /// A field that is not a number.
    #[error("line {line}: {name} = {field:?} is not a number")]
    NotANumber {
        /// Its line.
        line: usize,
        /// Its column.
        name: String,
        /// The text.
        field: String,
    },
}

/// One run's trace, by column.
pub struct Trace {
    /// Legend label ("control off", …).
    pub label: String,
    columns: Vec<Vec<f64>>,
}

impl Trace {
    /// Reads a trace CSV written by a run (columns of [`TraceRow::COLUMNS`]).
    /// Every row must have the header's fields, each a number: a ragged or
    /// damaged row is an error naming its line, never a short column.
    pub fn read(path: &Path, label: &str) -> io::Result<Self> {
        let text = std::fs::read_to_string(path)?;
        Self::parse(&text, label).map_err(|e| io::Error::other(format!("{}: {e}", path.display())))
    }

    /// [`Trace::read`] of the text of a trace.
    pub fn parse(text: &str, label: &str) -> Result<Self, TraceError> {
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
        // A scheduled run's trace has the law_crc column after the others.
        let scheduled = header.len() == TraceRow::COLUMNS.len() + 1 && header.last() == Some(&TraceRow::LAW_CRC);
        if header[..header.len().min(TraceRow::COLUMNS.len())] != TraceRow::COLUMNS
            || !(header.len() == TraceRow::COLUMNS.len() || scheduled)
        {
            return Err(TraceError::NotATrace(header.into_iter().map(String::from).collect()));
        }
        let width = header.len();
        let mut columns = vec![Vec::new(); width];
        for (n, line) in lines.enumerate() {
            // Line 1 is the header.
            let line_no = n + 2;
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != width {
                return Err(TraceError::Ragged { line: line_no, fields: fields.len(), width });
            }
            for ((col, field), name) in columns.iter_mut().zip(fields).zip(&header) {
                let v = field.trim().parse().map_err(|_| TraceError::NotANumber {
                    line: line_no,
                    name: (*name).to_owned(),
                    field: field.to_owned(),
                })?;
                col.push(v);
            }
        }
        Ok(Self { label: label.into(), columns })
    }

    /// A column by name; empty for a name the trace does not have.
    fn col(&self, name: &str) -> &[f64] {
        TraceRow::COLUMNS.iter().position(|c| *c == name).and_then(|i| self.columns.get(i)).map_or(&[], Vec::as_slice)
    }

    /// (t, scale·column), thinned to [`MAX_POINTS`].
    fn series(&self, name: &str, scale: f64) -> Vec<(f64, f64)> {
        let (t, v) = (self.col("t_s"), self.col(name));
        let step = t.len().div_ceil(MAX_POINTS).max(1);
        t.iter().zip(v).step_by(step).map(|(&t, &v)| (t, scale * v)).collect()
    }

    /// (t, scale·(column − its mean)), thinned to [`MAX_POINTS`]: a column
    /// whose variation is far below its value (the film) reads on its own
    /// scale, not as one tick label repeated. The mean is compensated and
    /// subtracted in the column's unit before scaling: the film's swing is
    /// a few ulps of its value, and a naive sum's round-off alone would
    /// shift the curve by ten times the swing.
    fn deviation(&self, name: &str, scale: f64) -> Vec<(f64, f64)> {
        let (t, v) = (self.col("t_s"), self.col(name));
        let mean = mean(v);
        let step = t.len().div_ceil(MAX_POINTS).max(1);
        t.iter().zip(v).step_by(step).map(|(&t, &v)| (t, scale * (v - mean))).collect()
    }

    /// (y, ẏ) over the last quarter: the steady orbit.
    fn phase(&self) -> Vec<(f64, f64)> {
        let (y, v) = (self.col("y_m"), self.col("ydot_m_s"));
        let n = y.len().min(v.len());
        let from = n - n / 4;
        y[from..n].iter().zip(&v[from..n]).map(|(&y, &v)| (1e3 * y, 1e3 * v)).collect()
    }

    /// (y, ẏ) at every drive period of the last half (the sample nearest to
    /// n·T): one point for a single-period motion.
    fn poincare(&self, drive_rad_s: f64) -> Vec<(f64, f64)> {
        let (t, y, v) = (self.col("t_s"), self.col("y_m"), self.col("ydot_m_s"));
        let len = t.len().min(y.len()).min(v.len());
        let t = &t[..len];
        let (Some(&t0), Some(&t1)) = (t.first(), t.last()) else { return Vec::new() };
        let dt = if len > 1 { (t1 - t0) / (len - 1) as f64 } else { return Vec::new() };
        let period = std::f64::consts::TAU / drive_rad_s;
        // A period that is not a positive number (no drive, a negative
        // frequency) or a time that does not advance has no section.
        if !(period.is_finite() && period > 0.0 && dt.is_finite() && dt > 0.0) {
            return Vec::new();
        }
        let mut out = Vec::new();
        let mut n = ((t0 + 0.5 * (t1 - t0)) / period).ceil();
        // At most one point a sample: a period shorter than a sample strobes nothing new.
        while n * period <= t1 && out.len() < len {
            let i = (((n * period - t0) / dt).round().max(0.0) as usize).min(len - 1);
            out.push((1e3 * y[i], 1e3 * v[i]));
            n += 1.0;
        }
        out
    }
}

/// The mean of `v` by Neumaier's compensated sum (0 for none): correct to
/// about an ulp of the mean however many values (a naive sum errs by up to
/// n ulps).
fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let (mut sum, mut c) = (0.0f64, 0.0f64);
    for &x in v {
        let t = sum + x;
        c += if sum.abs() >= x.abs() { (sum - t) + x } else { (x - t) + sum };
        sum = t;
    }
    (sum + c) / v.len() as f64
}

/// The slab model's kinematic limits (docs/model.md §3.5) at the runs'
/// drive, for every plot that has an axis to mark them on.
pub struct Limits {
    /// Vertical: ẏ and y.
    pub vertical: Validity,
    /// Horizontal: x.
    pub horizontal: Validity,
    /// The detuning of the frequency each axis moves at from its
    /// [`Validity::omega_rad_s`], rad/s: (horizontal, vertical).
    pub sigma_rad_s: (f64, f64),
}

impl Limits {
    /// The limits of `model` under `d`: each axis moves at its own drive's
    /// frequency, an undriven one at the other axis's (the coupling carries
    /// the drive to it).
    pub fn new(model: &shared::plant::Model, d: &shared::plant::Disturbance) -> Self {
        let (vertical, horizontal) =
            (Validity::of_axis(model, Axis::Vertical), Validity::of_axis(model, Axis::Horizontal));
        let drive_y = vertical.omega_rad_s + d.sigma2_rad_s;
        let drive_x = horizontal.omega_rad_s + d.sigma1_rad_s;
        let y = if d.p2_n != 0.0 || d.p1_n == 0.0 { drive_y } else { drive_x };
        let x = if d.p1_n != 0.0 { drive_x } else { y };
        Self { vertical, horizontal, sigma_rad_s: (x - horizontal.omega_rad_s, y - vertical.omega_rad_s) }
    }
}

/// The legend label of a limit's negative line ([`mark_limit`]).
const NEGATIVE_LIMIT: &str = "(its negative)";

/// Marks the slab kinematics' limit on `c` as two dashed lines at ±`level`
/// across the x extent of its data, the first labelled `label`: the one
/// mark of every report plot that has an axis for the limit.
fn mark_limit(c: &mut Chart, label: &str, level: f64) {
    let (x0, x1) = c
        .series
        .iter()
        .flat_map(|s| &s.points)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &(x, _)| (a.min(x), b.max(x)));
    // No data: the lines have no extent and are left out by `Chart::add`; the legend stays.
    c.add(label, Style::Dashed, 5, vec![(x0, level), (x1, level)]);
    c.add(NEGATIVE_LIMIT, Style::Dashed, 5, vec![(x0, -level), (x1, -level)]);
}

/// For a plot with no axis for the limit: which rows of each run lie beyond
/// the vertical velocity limit (|ẏ| ≥ v_lim, the complement of valid).
fn beyond_rows(runs: &[(Trace, PathBuf)], limit_m_s: f64) -> String {
    let each: Vec<String> = runs
        .iter()
        .map(|(tr, _)| {
            let (t, v) = (tr.col("t_s"), tr.col("ydot_m_s"));
            let beyond: Vec<f64> = t.iter().zip(v).filter(|(_, v)| !(v.abs() < limit_m_s)).map(|(&t, _)| t).collect();
            match (beyond.first(), beyond.last()) {
                (Some(a), Some(b)) => {
                    format!("{}: {} of {} rows, t = {a:.4} s to {b:.4} s", tr.label, beyond.len(), t.len())
                }
                _ => format!("{}: none", tr.label),
            }
        })
        .collect();
    format!(
        " Rows beyond the slab kinematics' limit (|ẏ| ≥ {limit_m_s:.3} m/s, docs/model.md §3.5): {}.",
        each.join("; ")
    )
}

/// Eq. 43 of the vertical axis over a detuning range, with each run's
/// simulated amplitude at the operating detuning.
pub struct AfcPanel {
    /// Eq. 43.
    pub resonance: PrimaryResonance,
    /// Detuning range drawn, rad/s.
    pub sigma_range: (f64, f64),
    /// The runs' detuning, rad/s.
    pub sigma: f64,
    /// Each run's steady amplitude, m (in the order of the runs).
    pub measured: Vec<f64>,
}

/// What a report shows.
pub struct Report<'a> {
    /// Page title.
    pub title: String,
    /// Summary rows (name, value) for the table at the top.
    pub summary: Vec<(String, String)>,
    /// The runs, with the file each trace was read from.
    pub runs: Vec<(Trace, PathBuf)>,
    /// Vertical drive frequency, rad/s (Poincaré sections).
    pub drive_rad_s: f64,
    /// The amplitude–frequency curve, when the run is driven vertically.
    pub afc: Option<AfcPanel>,
    /// Response latencies of an inter-process run.
    pub latency: Option<&'a LinkStats>,
    /// The runs' roll gap: the film along the bite, z(ξ, t) (the paper's Fig. 6a).
    pub gap: Option<RollGap>,
    /// The slab kinematics' limits, marked on every plot (or named in its caption).
    pub limits: Option<Limits>,
    /// Other files of the folder to link (summary, CSVs).
    pub files: Vec<String>,
}

/// One curve of a time plot: a run's column against time in the plot's
/// unit, about the run's mean for a column whose swing is far below its
/// value (the film, [`Trace::deviation`]). The SVG and the interactive plot
/// draw the same curves from it.
struct Curve {
    label: String,
    color: usize,
    run: usize,
    column: &'static str,
    scale: f64,
    about_mean: bool,
}

impl Curve {
    /// Its points for the SVG, thinned to [`MAX_POINTS`].
    fn points(&self, runs: &[(Trace, PathBuf)]) -> Vec<(f64, f64)> {
        let tr = &runs[self.run].0;
        if self.about_mean {
            tr.deviation(self.column, self.scale)
        } else {
            tr.series(self.column, self.scale)
        }
    }
}

/// The time plots, by file: drawn as SVG and interactively.
const TIME_PLOTS: [&str; 4] = ["vertical.svg", "horizontal.svg", "film.svg", "force.svg"];

fn time_chart(title: &str, unit: &str, runs: &[(Trace, PathBuf)], curves: &[Curve]) -> Chart {
    let mut c = Chart::new(title, "time t (s)", unit);
    for curve in curves {
        c.add(&curve.label, Style::Line, curve.color, curve.points(runs));
    }
    c
}

/// Histogram of `values` (µs) in `bins` bins: (bin centre, count).
/// `bins` equal bins over the range of `(value, count)` pairs.
fn histogram(counted_us: &[(f64, f64)], bins: usize) -> Vec<(f64, f64)> {
    let bins = bins.max(1);
    let (lo, hi) = counted_us.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &(v, _)| (l.min(v), h.max(v)));
    if !(hi > lo) {
        let total = counted_us.iter().map(|(_, n)| n).sum();
        return counted_us.first().map(|&(v, _)| vec![(v, total)]).unwrap_or_default();
    }
    let w = (hi - lo) / bins as f64;
    let mut counts = vec![0.0; bins];
    for &(v, n) in counted_us {
        counts[(((v - lo) / w) as usize).min(bins - 1)] += n;
    }
    counts.into_iter().enumerate().map(|(i, n)| (lo + (i as f64 + 0.5) * w, n)).collect()
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Instants of the film-along-the-bite chart: quarters of the last drive period.
const FILM_INSTANTS: usize = 4;

/// Points along the bite per curve.
const FILM_POINTS: usize = 41;

/// The paper's Fig. 6a from this model: the film z(ξ) along the bite at
/// [`FILM_INSTANTS`] instants of each run's last drive period, from the
/// trace's state (x, y, ẋ, ẏ, z_c) through film continuity
/// ([`shared::force::FilmProfile`], docs/model.md §3 item 4). The colour
/// is the instant, the style the run (line, then dots). An instant whose
/// state the slab kinematics refuse (docs/model.md §3.5) has no curve and
/// says why in its legend.
fn film_along(runs: &[(Trace, PathBuf)], gap: &RollGap, drive_rad_s: f64) -> Chart {
    let mut c = Chart::new(
        "Film thickness along the bite z(ξ, t) over the last vibration period (Fig. 6a)",
        "position in the bite ξ (mm): 0 exit, L entry",
        "film thickness z (µm)",
    );
    let period = std::f64::consts::TAU / drive_rad_s;
    for (run, (tr, _)) in runs.iter().enumerate().take(2) {
        let t = tr.col("t_s");
        let (Some(&t0), Some(&t1)) = (t.first(), t.last()) else { continue };
        if !(period.is_finite() && period > 0.0 && t1 - t0 >= period && t.len() > 1) {
            continue;
        }
        let dt = (t1 - t0) / (t.len() - 1) as f64;
        let col = |name: &str, i: usize| tr.col(name).get(i).copied().unwrap_or(f64::NAN);
        for k in 0..FILM_INSTANTS {
            let at = t1 - period + period * k as f64 / FILM_INSTANTS as f64;
            let i = (((at - t0) / dt).round().max(0.0) as usize).min(t.len() - 1);
            let state = GapState {
                x_m: col("x_m", i),
                y_m: col("y_m", i),
                xdot_m_s: col("xdot_m_s", i),
                ydot_m_s: col("ydot_m_s", i),
                film_m: col("z_m", i),
                // A spans trace has the tensions; a fixed one rolls at the held ones.
                back_tension_dev_pa: tr.col("back_tension_pa").get(i).map_or(0.0, |v| v - gap.tensions_pa().0),
                front_tension_dev_pa: tr.col("front_tension_pa").get(i).map_or(0.0, |v| v - gap.tensions_pa().1),
                entry_thickness_dev_m: 0.0,
            };
            let phase = 360 * k / FILM_INSTANTS;
            let label = format!("{}, t = {:.5} s ({phase}° into the period)", tr.label, t[i]);
            let style = if run == 0 { Style::Line } else { Style::Dots };
            match gap.film_profile(&state) {
                Ok(f) => {
                    let l = f.length_m();
                    let pts = (0..FILM_POINTS)
                        .map(|j| l * j as f64 / (FILM_POINTS - 1) as f64)
                        .map(|xi| (1e3 * xi, 1e6 * f.z_m(xi)))
                        .collect();
                    c.add(&label, style, k, pts);
                }
                Err(e) => {
                    // The guard's words up to its figures: the legend stays one short line.
                    let text = e.to_string();
                    let why = text.split(':').next().unwrap_or_default();
                    c.add(&format!("{label}: no curve, beyond the slab kinematics ({why})"), style, k, Vec::new());
                }
            }
        }
    }
    c
}

/// Every file [`Report::write`] may write: its charts (which depend on the
/// run) and `index.html`. A run folder refuses a user's file of these names.
pub const FILES: &[&str] = &[
    "vertical.svg",
    "horizontal.svg",
    "film.svg",
    "film-along.svg",
    "phase.svg",
    "poincare.svg",
    "force.svg",
    "afc.svg",
    "latency.svg",
    "index.html",
];

impl Report<'_> {
    /// The curves of the time plot `file` (one of [`TIME_PLOTS`]; none for another).
    fn curves(&self, file: &str) -> Vec<Curve> {
        let curve = |label: String, color, run, column, scale, about_mean| Curve {
            label,
            color,
            run,
            column,
            scale,
            about_mean,
        };
        let runs = self.runs.iter().enumerate();
        match file {
            "vertical.svg" => runs.map(|(i, (tr, _))| curve(tr.label.clone(), i, i, "y_m", 1e3, false)).collect(),
            "horizontal.svg" => runs.map(|(i, (tr, _))| curve(tr.label.clone(), i, i, "x_m", 1e6, false)).collect(),
            "film.svg" => runs
                .map(|(i, (tr, _))| {
                    let label = format!("{}: z̄ = {:.6} µm", tr.label, 1e6 * mean(tr.col("z_m")));
                    curve(label, i, i, "z_m", 1e9, true)
                })
                .collect(),
            // Only a run whose board commanded a force.
            "force.svg" => runs
                .filter(|(_, (tr, _))| tr.col("u_cmd_n").iter().any(|&u| u != 0.0))
                .flat_map(|(i, (tr, _))| {
                    [
                        curve(format!("{}: applied u_y", tr.label), i, i, "u_y_n", 1e-3, false),
                        curve(format!("{}: command", tr.label), i + 2, i, "u_cmd_n", 1e-3, false),
                    ]
                })
                .collect(),
            _ => Vec::new(),
        }
    }

    /// The charts, by file name (each one of [`FILES`]), with a caption each.
    pub fn charts(&self) -> Vec<(&'static str, String, Chart)> {
        let runs = &self.runs;
        let beyond = self.limits.as_ref().map_or_else(String::new, |l| beyond_rows(runs, l.vertical.velocity_m_s));
        let mut vertical = time_chart("Vertical displacement", "y (mm)", runs, &self.curves("vertical.svg"));
        let mut horizontal = time_chart("Horizontal displacement", "x (µm)", runs, &self.curves("horizontal.svg"));
        if let Some(Limits { vertical: v, horizontal: h, sigma_rad_s: (sx, sy) }) = &self.limits {
            mark_limit(&mut vertical, &v.amplitude_label(*sy, 1e3, "mm"), 1e3 * v.amplitude_m(*sy));
            mark_limit(&mut horizontal, &h.amplitude_label(*sx, 1e6, "µm"), 1e6 * h.amplitude_m(*sx));
        }
        let mut out = vec![
            ("vertical.svg", "Vertical roll displacement y".to_owned(), vertical),
            ("horizontal.svg", "Horizontal roll displacement x".to_owned(), horizontal),
            (
                "film.svg",
                format!("Entry film thickness z (Eq. 10), as its deviation from the run's mean.{beyond}"),
                time_chart("Lubricant film at the entry, about its mean", "z − z̄ (nm)", runs, &self.curves("film.svg")),
            ),
        ];
        if let Some(gap) = &self.gap {
            out.push((
                "film-along.svg",
                format!("Film thickness along the bite z(ξ, t) at four instants of the last vibration period (the paper's Fig. 6a; film continuity, docs/model.md §3 item 4); an instant the slab kinematics refuse has no curve.{beyond}"),
                film_along(runs, gap, self.drive_rad_s),
            ));
        }
        let mut phase = Chart::new("Phase portrait, last quarter of the run", "y (mm)", "ẏ (mm/s)");
        let mut poincare = Chart::new("Poincaré section at the drive period, last half", "y (mm)", "ẏ (mm/s)");
        let force = time_chart("Actuator force", "force (kN)", runs, &self.curves("force.svg"));
        for (i, (tr, _)) in runs.iter().enumerate() {
            phase.add(&tr.label, Style::Line, i, tr.phase());
            poincare.add(&tr.label, Style::Dots, i, tr.poincare(self.drive_rad_s));
        }
        if let Some(l) = &self.limits {
            for c in [&mut phase, &mut poincare] {
                mark_limit(c, &l.vertical.velocity_label("ẏ"), 1e3 * l.vertical.velocity_m_s);
            }
        }
        out.push(("phase.svg", "Phase portrait of the vertical motion".to_owned(), phase));
        out.push(("poincare.svg", "Poincaré section (one point: a single-period motion)".to_owned(), poincare));
        if !force.series.is_empty() {
            out.push((
                "force.svg",
                format!("Actuator force: what the board commanded and what the actuator applied.{beyond}"),
                force,
            ));
        }
        if let Some(AfcPanel { resonance: r, sigma_range: (lo, hi), sigma, measured }) = &self.afc {
            let mut c =
                Chart::new("Amplitude–frequency curve, vertical (Eq. 43)", "detuning σ2 (rad/s)", "amplitude (mm)");
            let (mut stable, mut unstable) = (Vec::new(), Vec::new());
            for i in 0..=800 {
                let s = lo + (hi - lo) * f64::from(i) / 800.0;
                for b in r.roots(s) {
                    if b.stable { &mut stable } else { &mut unstable }.push((s, 1e3 * b.amplitude_m));
                }
            }
            c.add("Eq. 43, stable", Style::Dots, 0, stable);
            if !unstable.is_empty() {
                c.add("Eq. 43, unstable", Style::HollowDots, 0, unstable);
            }
            if let Some(l) = &self.limits {
                c.add(&l.vertical.label(), Style::Dashed, 5, l.vertical.line(*lo, *hi, 1e3));
            }
            for (i, ((tr, _), a)) in runs.iter().zip(measured).enumerate() {
                c.add(&format!("{}: simulated", tr.label), Style::Up, i + 1, vec![(*sigma, 1e3 * a)]);
            }
            out.push((
                "afc.svg",
                "The analytic curve and the simulated amplitudes at the operating point".to_owned(),
                c,
            ));
        }
        if let Some(l) = self.latency {
            let us: Vec<(f64, f64)> = l
                .latency_ns
                .buckets()
                .map(|(ns, n)| (f64::from(ns) / 1e3, f64::from(n)))
                .filter(|&(v, _)| v < 100.0)
                .collect();
            let under: f64 = us.iter().map(|(_, n)| n).sum();
            let mut c =
                Chart::new("Response latency, sensor frame sent to actuator frame received", "latency (µs)", "ticks");
            c.add(&format!("{under} ticks under 100 µs of {}", l.latency_ns.len()), Style::Bars, 0, histogram(&us, 60));
            out.push(("latency.svg", "Latency histogram of the inter-process link".to_owned(), c));
        }
        out
    }

    /// Writes the plots and `index.html` into `dir`; returns the files written.
    pub fn write(&self, dir: &Path) -> io::Result<Vec<PathBuf>> {
        let mut written = Vec::new();
        let mut html = String::new();
        let _ = write!(
            html,
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}}table{{border-collapse:collapse}}td,th{{border-bottom:1px solid #ddd;padding:4px 10px;text-align:left}}figure{{margin:2em 0}}img{{max-width:100%}}</style>\n{head}</head>\n<body><h1>{t}</h1>\n<table>\n",
            t = html_escape(&self.title),
            head = interactive::HEAD,
        );
        for (k, v) in &self.summary {
            let _ = writeln!(html, "<tr><th>{}</th><td>{}</td></tr>", html_escape(k), html_escape(v));
        }
        html.push_str("</table>\n");
        let axis = interactive::TimeAxis::new(&self.runs);
        let mut plots = Vec::new();
        for (file, caption, chart) in self.charts() {
            // The run folder checked these names before the run (a user's file of another would be overwritten).
            if !FILES.contains(&file) {
                return Err(io::Error::other(format!("{file}: a chart missing from report::FILES")));
            }
            let path = dir.join(file);
            chart.write(&path)?;
            written.push(path);
            let c = html_escape(&caption);
            if TIME_PLOTS.contains(&file) {
                let plot = interactive::Plot::new(file, &chart, &self.curves(file), &self.runs, &axis);
                html.push_str(&plot.figure(&c));
                plots.push(plot);
            } else {
                let _ = writeln!(html, "<figure><img src=\"{file}\" alt=\"{c}\"><figcaption>{c}</figcaption></figure>");
            }
        }
        html.push_str("<h2>Files</h2>\n<ul>\n");
        let traces = self.runs.iter().filter_map(|(_, p)| p.file_name().map(|n| n.to_string_lossy().into_owned()));
        for f in self.files.iter().cloned().chain(traces) {
            let _ = writeln!(html, "<li><a href=\"{f}\">{f}</a></li>", f = html_escape(&f));
        }
        html.push_str("</ul>\n");
        if !plots.is_empty() {
            html.push_str(&interactive::scripts(&axis, &plots));
        }
        html.push_str("</body></html>\n");
        let index = dir.join("index.html");
        AtomicFile::write_all(&index, &html)?;
        written.push(index);
        Ok(written)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> String {
        TraceRow::COLUMNS.join(",")
    }

    fn row(t: f64) -> String {
        TraceRow::COLUMNS
            .iter()
            .map(|c| match *c {
                "t_s" => format!("{t:?}"),
                "y_m" => format!("{:?}", 1e-4 * (100.0 * t).sin()),
                _ => "0.0".into(),
            })
            .collect::<Vec<_>>()
            .join(",")
    }

    #[test]
    fn a_ragged_row_is_an_error_naming_its_line() {
        let mut text = format!("{}\n{}\n{}\n", header(), row(0.0), row(1e-4));
        // Line 4 short by one field, then a full line.
        let short = row(2e-4);
        text.push_str(&short[..short.rfind(',').unwrap()]);
        text.push('\n');
        text.push_str(&row(3e-4));
        let e = Trace::parse(&text, "x").err().unwrap().to_string();
        assert!(e.starts_with("line 4:") && e.contains("fields"), "{e}");
        // One field too many.
        let text = format!("{}\n{},0.0\n", header(), row(0.0));
        assert!(Trace::parse(&text, "x").err().unwrap().to_string().starts_with("line 2:"));
        // A field that is not a number.
        let text = format!("{}\n{}\n", header(), row(0.0).replacen("0.0", "x", 1));
        assert!(Trace::parse(&text, "x").err().unwrap().to_string().contains("is not a number"));
    }

    /// Fig. 6a: one curve a quarter of the last drive period, z_c at the
    /// entry (ξ = L), and an instant the kinematics refuse named, not drawn.
    #[test]
    fn the_film_along_the_bite_has_a_curve_per_instant_from_the_entry_film() {
        let gap = RollGap::new(&shared::params::Mill::default(), &shared::params::Lubrication::default()).unwrap();
        let z = gap.steady().film_m;
        let w = 1129.0;
        let text: Vec<String> = std::iter::once(header())
            .chain((0..200).map(|i| {
                let t = f64::from(i) * 1e-4;
                TraceRow::COLUMNS
                    .iter()
                    .map(|c| match *c {
                        "t_s" => format!("{t:?}"),
                        "y_m" => format!("{:?}", 1e-5 * (w * t).sin()),
                        // A closing roll too fast for the mass flow from 15 ms on.
                        "ydot_m_s" => format!("{:?}", if t > 0.015 { -1.0 } else { 1e-5 * w * (w * t).cos() }),
                        "z_m" => format!("{z:?}"),
                        _ => "0.0".into(),
                    })
                    .collect::<Vec<_>>()
                    .join(",")
            }))
            .collect();
        let tr = Trace::parse(&text.join("\n"), "run").unwrap();
        let c = film_along(&[(tr, PathBuf::from("t.csv"))], &gap, w);
        assert_eq!(c.series.len(), FILM_INSTANTS);
        let drawn: Vec<_> = c.series.iter().filter(|s| !s.points.is_empty()).collect();
        assert!(
            !drawn.is_empty() && drawn.len() < FILM_INSTANTS,
            "{:?}",
            c.series.iter().map(|s| &s.label).collect::<Vec<_>>()
        );
        for s in &drawn {
            assert_eq!(s.points.len(), FILM_POINTS);
            let (xi, entry) = s.points[FILM_POINTS - 1];
            assert!(xi > 40.0 && (entry / (1e6 * z) - 1.0).abs() < 1e-9, "{xi} {entry}");
        }
        let refused = c.series.iter().find(|s| s.points.is_empty()).unwrap();
        assert!(
            refused.label.contains("no curve, beyond the slab kinematics (strip speed at the entry reversed)"),
            "{}",
            refused.label
        );
        assert!(c.svg().unwrap().contains("film thickness z (µm)"));
    }

    /// Every report plot with an axis for the slab kinematics' limit marks
    /// it; the others name in their caption the rows beyond it. The film
    /// deviation is centred on its mean to well within its swing.
    #[test]
    fn every_report_plot_marks_the_kinematic_limit_or_names_the_rows_beyond_it() {
        let sc = crate::scenario::Scenario::default();
        let model = crate::sim::build_model(&sc.plant).unwrap();
        let limits = Limits::new(&model, &sc.plant.disturbance);
        let v_lim = limits.vertical.velocity_m_s;
        let w = model.modal.omega2_rad_s + sc.plant.disturbance.sigma2_rad_s;
        let z0 = model.gap.steady().film_m;
        // Growing from 0.1 to 2 times the limit's amplitude over 0.4 s; the
        // film swings by ~150 ulps of its value, as a run's does.
        let text: Vec<String> = std::iter::once(header())
            .chain((0..4000).map(|i| {
                let t = f64::from(i) * 1e-4;
                let a = (0.1 + 1.9 * t / 0.4) * v_lim / w;
                TraceRow::COLUMNS
                    .iter()
                    .map(|c| match *c {
                        "t_s" => format!("{t:?}"),
                        "y_m" => format!("{:?}", a * (w * t).sin()),
                        "ydot_m_s" => format!("{:?}", a * w * (w * t).cos()),
                        "z_m" => format!("{:?}", z0 + 1.6e-20 * (w * t).sin()),
                        "u_y_n" | "u_cmd_n" => format!("{:?}", 1e5 * (w * t).cos()),
                        _ => "0.0".into(),
                    })
                    .collect::<Vec<_>>()
                    .join(",")
            }))
            .collect();
        let tr = Trace::parse(&text.join("\n"), "run").unwrap();
        let beyond = tr.col("ydot_m_s").iter().filter(|v| v.abs() >= v_lim).count();
        assert!(beyond > 100 && beyond < 4000, "{beyond}");
        let resonance = crate::sim::resonance(&sc, &model, Axis::Vertical).unwrap();
        let report = Report {
            title: "t".into(),
            summary: vec![],
            runs: vec![(tr, PathBuf::from("trace.csv"))],
            drive_rad_s: w,
            afc: Some(AfcPanel { resonance, sigma_range: (-40.0, 60.0), sigma: 0.0, measured: vec![6.8e-4] }),
            latency: None,
            gap: Some(model.gap),
            limits: Some(limits),
            files: vec![],
        };
        let charts = report.charts();
        let names: Vec<&str> = charts.iter().map(|(f, _, _)| *f).collect();
        assert!(names.iter().all(|n| FILES.contains(n)), "{names:?}");
        assert_eq!(
            names,
            [
                "vertical.svg",
                "horizontal.svg",
                "film.svg",
                "film-along.svg",
                "phase.svg",
                "poincare.svg",
                "force.svg",
                "afc.svg"
            ]
        );
        for (file, caption, chart) in &charts {
            let svg = chart.svg().unwrap();
            match *file {
                "vertical.svg" | "horizontal.svg" | "afc.svg" => {
                    assert!(svg.contains("slab kinematics valid below"), "{file}")
                }
                "phase.svg" | "poincare.svg" => {
                    assert!(svg.contains("slab kinematics valid below |ẏ| = 0.334 m/s"), "{file}");
                    let limit = chart.series.iter().find(|s| s.style == Style::Dashed).unwrap();
                    assert!(limit.points.iter().all(|p| (p.1 - 1e3 * v_lim).abs() < 1e-9), "{file}");
                }
                _ => assert!(
                    caption.contains(&format!("Rows beyond the slab kinematics' limit (|ẏ| ≥ 0.334 m/s, docs/model.md §3.5): run: {beyond} of 4000 rows")),
                    "{file}: {caption}"
                ),
            }
        }
        // ± the amplitude at the drive on the vertical plot.
        let vertical = &charts[0].2;
        let dashed: Vec<f64> =
            vertical.series.iter().filter(|s| s.style == Style::Dashed).map(|s| s.points[0].1).collect();
        assert_eq!(dashed.len(), 2);
        assert!((dashed[0] - 1e3 * v_lim / w).abs() < 1e-12 && dashed[1] == -dashed[0], "{dashed:?}");
        // The film about its mean: centred to 5 % of its swing.
        let film = &charts[2].2.series[0].points;
        let (lo, hi) = film.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let centre = film.iter().map(|p| p.1).sum::<f64>() / film.len() as f64;
        assert!(hi > 0.0 && lo < 0.0 && centre.abs() < 0.05 * (hi - lo), "{lo} {hi} {centre}");
    }

    #[test]
    fn a_compensated_mean_is_exact_where_a_naive_sum_is_not() {
        let v = [1.0, 1e100, 1.0, -1e100];
        assert_eq!(mean(&v), 0.5);
        assert_eq!(mean(&[]), 0.0);
    }

    #[test]
    fn the_report_of_short_or_odd_traces_never_panics() {
        let dir = tempfile::tempdir().unwrap();
        let gap = RollGap::new(&shared::params::Mill::default(), &shared::params::Lubrication::default()).unwrap();
        let rows: Vec<String> = (0..50).map(|i| row(f64::from(i) * 1e-4)).collect();
        for text in [header(), format!("{}\n{}", header(), rows[0]), format!("{}\n{}", header(), rows.join("\n"))] {
            let tr = Trace::parse(&text, "run").unwrap();
            for drive in [0.0, -100.0, 1e9, f64::NAN, 100.0] {
                assert!(tr.poincare(drive).len() <= 50);
            }
            let report = Report {
                title: "t".into(),
                summary: vec![],
                runs: vec![(tr, dir.path().join("trace.csv"))],
                drive_rad_s: -3.0,
                afc: None,
                latency: None,
                gap: Some(gap),
                limits: None,
                files: vec![],
            };
            report.write(dir.path()).unwrap();
        }
        assert!(histogram(&[(1.0, 1.0), (2.0, 1.0)], 0).len() == 1);
        assert!(histogram(&[], 10).is_empty());
    }
}
