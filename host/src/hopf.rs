//! `mill-host study hopf`: the self-excited stand past its linear critical
//! speed in the time domain, and the amplitude of its limit cycle against
//! the roll speed (the Hopf branch), docs/model.md §3.8.
//!
//! For every speed of the grid the full model (slab forces at every stage,
//! Eqs. 11–25 inside Eq. 28) runs unforced three ways: from a small initial
//! displacement (`sim.initial_y_m`, 1 µm by default), and in a continuation
//! up and down in speed where each run starts from the previous speed's
//! final state, so that a large cycle coexisting with a stable equilibrium
//! (and the hysteresis it brings) shows. Each run ends, and is named, by
//! what happened first: the envelope settled ([`Outcome::LimitCycle`]), the
//! motion died ([`Outcome::Decayed`]), a guard of the model refused the
//! state ([`Outcome::ValidityLimit`], with the guard's own words), or the
//! run's time was up while the envelope was still moving
//! ([`Outcome::StillGrowing`], [`Outcome::StillShrinking`]): never a
//! pretended cycle.
//!
//! The study's defaults (the literal neutral-point closure, 30 s at most a
//! run, 1 µm) sit *under* the user's scenario file and `--set`s
//! ([`DEFAULTS`]); the model is always the full one, unforced: the
//! self-excited case of docs/model.md §3.7 needs the literal closure
//! (`force.neutral_point = paper`), under continuity there is no critical
//! speed and every run decays.

use std::collections::VecDeque;
use std::fmt::{self, Write as _};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering::Relaxed;

use shared::force::NeutralPoint;
use shared::plant::{Fidelity, Model, Plant, State};
use shared::Axis;

use crate::output::AtomicFile;
use crate::plot::{Chart, Style};
use crate::scenario::{InputError, Scenario};
use crate::sim::{self, RunError, Window, INTERRUPTED, PROGRESS};
use crate::stability::{self, SPEED_KEY};
use crate::text::parse_range;

/// The study's own defaults, applied before the user's file and `--set`s
/// (which win): the literal closure that makes the stand self-excited
/// (docs/model.md §3.7), the longest run, the small initial displacement.
pub const DEFAULTS: &[&str] = &["force.neutral_point=paper", "sim.duration_s=30", "sim.initial_y_m=1e-6"];

/// Where a continuation that has no previous state starts going down (at
/// the top speed, or after a run stopped at the validity limit): a large
/// displacement, 0.1 mm, the one of the hand runs of docs/model.md §3.8.
pub const LARGE_M: f64 = 1e-4;

/// Length of one envelope window: 18 cycles of the 180 Hz vertical mode.
pub const WINDOW_S: f64 = 0.1;

/// Windows over which a settled envelope must stay within [`SETTLE_TOL`]
/// (1 s, 180 cycles): an envelope still moving at the linear rate of a
/// speed more than ~0.01 m/s from v_crit changes by more than that.
pub const SETTLE_WINDOWS: usize = 10;

/// Largest max/min − 1 of the window amplitudes of a settled envelope.
pub const SETTLE_TOL: f64 = 0.01;

/// A window amplitude below this share of the run's largest is a motion
/// that died: decayed.
pub const DIED: f64 = 0.01;

/// A window amplitude below this is numerically nothing (the round-off of
/// the equilibrium's forces): decayed, never a cycle.
pub const FLOOR_M: f64 = 1e-12;

/// Windows of the end-of-run trend (2 s): the envelope's exponential rate
/// over the first and the second half of them.
pub const TREND_WINDOWS: usize = 20;

/// An envelope still shrinking at the end whose rate over the second half
/// of the trend is at least this share of the first half's decays
/// exponentially, as a linearly stable equilibrium does: decayed. One that
/// slows down is heading for something else: still shrinking.
pub const STEADY_DECAY: f64 = 0.75;

/// The shortest run the trend needs.
pub const MIN_DURATION_S: f64 = TREND_WINDOWS as f64 * WINDOW_S;

/// The most speeds of a grid (three runs each).
pub const MAX_SPEEDS: usize = 100;

/// Bisections of the start amplitude between decay and the cycle (in
/// log y0: the interval shrinks to its 2^-8 power, 2 % of a 100:1 ratio).
pub const THRESHOLD_STEPS: usize = 8;

/// How a run started.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// From the small displacement, at every speed on its own.
    Small,
    /// The continuation with the speed rising.
    ContinuedUp,
    /// The continuation with the speed falling.
    ContinuedDown,
    /// The probes of the start amplitude that parts decay from the cycle.
    Threshold,
}

impl Start {
    /// The CSV word.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Small => "small",
            Self::ContinuedUp => "continued-up",
            Self::ContinuedDown => "continued-down",
            Self::Threshold => "threshold",
        }
    }
}

/// The state a run started from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Initial {
    /// The equilibrium displaced by this y (and the scenario's x), at rest.
    Displaced(f64),
    /// The previous speed's final state (its film replaced by this speed's
    /// steady film, which the film reaches in 1/φ ≈ 4 µs anyway).
    Previous,
}

impl fmt::Display for Initial {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Displaced(y) => write!(f, "y0 = {y:e} m"),
            Self::Previous => write!(f, "previous speed's final state"),
        }
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// The envelope settled: [`SETTLE_WINDOWS`] windows within [`SETTLE_TOL`].
    LimitCycle,
    /// The motion died ([`DIED`], [`FLOOR_M`]) or shrank exponentially to the end ([`STEADY_DECAY`]).
    Decayed,
    /// A guard of the model refused the state; its message.
    ValidityLimit(String),
    /// Time was up with the envelope growing.
    StillGrowing,
    /// Time was up with the envelope shrinking, but slowing down.
    StillShrinking,
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::LimitCycle => write!(f, "limit cycle"),
            Self::Decayed => write!(f, "decayed"),
            Self::ValidityLimit(m) => write!(f, "validity limit: {m}"),
            Self::StillGrowing => write!(f, "still growing at the end"),
            Self::StillShrinking => write!(f, "still shrinking at the end"),
        }
    }
}

/// One envelope window.
#[derive(Clone, Copy, Debug)]
pub struct WindowStat {
    /// Time at the window's end, s.
    pub t_end_s: f64,
    /// Half the peak-to-peak of y, m.
    pub y_amplitude_m: f64,
    /// Half the peak-to-peak of x, m.
    pub x_amplitude_m: f64,
    /// Largest |y|, m.
    pub y_peak_m: f64,
}

/// What a run measured.
#[derive(Clone, Debug)]
pub struct Measured {
    /// How it ended.
    pub outcome: Outcome,
    /// Half the peak-to-peak of y over the last window (with a stop: the
    /// larger of the last window and the part before the stop), m.
    pub y_amplitude_m: f64,
    /// Largest |y| over the same, m (the figures of docs/model.md §3.8's hand runs).
    pub y_peak_m: f64,
    /// Half the peak-to-peak of x over the same, m.
    pub x_amplitude_m: f64,
    /// Frequency of y over the last second (upward crossings of its mean).
    pub frequency_hz: Option<f64>,
    /// Exponential rate of the envelope over the last second, 1/s.
    pub envelope_rate_1_s: Option<f64>,
    /// When the envelope entered its final band (a cycle) or fell below
    /// [`DIED`] (a decay), s.
    pub t_settled_s: Option<f64>,
    /// Simulated time at the end (the stop, the settling, or the duration), s.
    pub t_end_s: f64,
}

/// The envelope of a run, window by window, and the last second of y.
#[derive(Clone, Debug)]
pub struct Tracker {
    rate_hz: f64,
    per_window: u64,
    n: u64,
    y: Window,
    x: Window,
    peak: f64,
    windows: Vec<WindowStat>,
    tail: VecDeque<f64>,
    tail_len: usize,
}

/// Least-squares slope of `(t, v)`.
fn slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (mt, mv) = pts.iter().fold((0.0, 0.0), |(a, b), &(t, v)| (a + t / n, b + v / n));
    let (num, den) = pts.iter().fold((0.0, 0.0), |(a, b), &(t, v)| (a + (t - mt) * (v - mv), b + (t - mt) * (t - mt)));
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

impl Tracker {
    /// A tracker of samples at `rate_hz` (times as tick counts over the
    /// rate: 4.1 s, not 4.1000000000000005).
    pub fn new(rate_hz: f64) -> Self {
        let per_window = ((WINDOW_S * rate_hz).round() as u64).max(1);
        let tail_len = (per_window as usize).saturating_mul(SETTLE_WINDOWS);
        Self {
            rate_hz,
            per_window,
            n: 0,
            y: Window::new(),
            x: Window::new(),
            peak: 0.0,
            windows: Vec::new(),
            tail: VecDeque::with_capacity(tail_len),
            tail_len,
        }
    }

    /// The next sample; true when it closed a window.
    pub fn push(&mut self, y: f64, x: f64) -> bool {
        self.n += 1;
        self.y.add(y);
        self.x.add(x);
        self.peak = self.peak.max(y.abs());
        if self.tail.len() == self.tail_len {
            self.tail.pop_front();
        }
        self.tail.push_back(y);
        if !self.n.is_multiple_of(self.per_window) {
            return false;
        }
        self.windows.push(WindowStat {
            t_end_s: self.n as f64 / self.rate_hz,
            y_amplitude_m: self.y.amplitude(),
            x_amplitude_m: self.x.amplitude(),
            y_peak_m: self.peak,
        });
        (self.y, self.x, self.peak) = (Window::new(), Window::new(), 0.0);
        true
    }

    /// The closed windows.
    pub fn windows(&self) -> &[WindowStat] {
        &self.windows
    }

    fn largest(&self) -> f64 {
        self.windows.iter().map(|w| w.y_amplitude_m).fold(0.0, f64::max)
    }

    fn settled(&self) -> bool {
        let n = self.windows.len();
        if n < SETTLE_WINDOWS {
            return false;
        }
        let last = &self.windows[n - SETTLE_WINDOWS..];
        let (lo, hi) =
            last.iter().fold((f64::INFINITY, 0.0f64), |(l, h), w| (l.min(w.y_amplitude_m), h.max(w.y_amplitude_m)));
        lo >= FLOOR_M && hi / lo - 1.0 < SETTLE_TOL && lo >= DIED * self.largest()
    }

    fn died(&self) -> bool {
        match self.windows.last() {
            Some(w) if self.windows.len() >= 2 => w.y_amplitude_m < DIED * self.largest() || w.y_amplitude_m < FLOOR_M,
            _ => false,
        }
    }

    /// Whether the run can stop here: settled or died.
    pub fn early(&self) -> Option<Outcome> {
        if self.settled() {
            Some(Outcome::LimitCycle)
        } else if self.died() {
            Some(Outcome::Decayed)
        } else {
            None
        }
    }

    /// The envelope's exponential rates over the two halves of the last
    /// [`TREND_WINDOWS`] windows (fewer in a short run, at least 4).
    fn trend(&self) -> Option<(f64, f64)> {
        let n = self.windows.len().min(TREND_WINDOWS);
        let w = &self.windows[self.windows.len() - n..];
        if n < 4 || w.iter().any(|w| !(w.y_amplitude_m > 0.0)) {
            return None;
        }
        let pts: Vec<(f64, f64)> = w.iter().map(|w| (w.t_end_s, w.y_amplitude_m.ln())).collect();
        Some((slope(&pts[..n / 2]), slope(&pts[n / 2..])))
    }

    /// Frequency of the last second of y: upward crossings of its mean,
    /// interpolated between samples.
    fn frequency(&self) -> Option<f64> {
        let n = self.tail.len();
        if n < 3 {
            return None;
        }
        let mean = self.tail.iter().sum::<f64>() / n as f64;
        let mut crossings = Vec::new();
        for (i, (a, b)) in self.tail.iter().zip(self.tail.iter().skip(1)).enumerate() {
            let (a, b) = (a - mean, b - mean);
            if a < 0.0 && b >= 0.0 {
                crossings.push(i as f64 + a / (a - b));
            }
        }
        match (crossings.first(), crossings.last()) {
            (Some(&first), Some(&last)) if crossings.len() >= 3 && last > first => {
                Some((crossings.len() - 1) as f64 * self.rate_hz / (last - first))
            }
            _ => None,
        }
    }

    /// What the run measured; `stopped` is the guard's message when the
    /// model refused a state.
    pub fn finish(&self, stopped: Option<String>) -> Measured {
        let last = self.windows.last().copied();
        let partial = (!self.n.is_multiple_of(self.per_window)).then(|| WindowStat {
            t_end_s: self.n as f64 / self.rate_hz,
            y_amplitude_m: self.y.amplitude(),
            x_amplitude_m: self.x.amplitude(),
            y_peak_m: self.peak,
        });
        let shown = match (stopped.is_some(), last, partial) {
            (true, Some(l), Some(p)) => WindowStat {
                t_end_s: p.t_end_s,
                y_amplitude_m: l.y_amplitude_m.max(p.y_amplitude_m),
                x_amplitude_m: l.x_amplitude_m.max(p.x_amplitude_m),
                y_peak_m: l.y_peak_m.max(p.y_peak_m),
            },
            (_, Some(l), _) => l,
            (_, None, Some(p)) => p,
            (_, None, None) => WindowStat { t_end_s: 0.0, y_amplitude_m: 0.0, x_amplitude_m: 0.0, y_peak_m: 0.0 },
        };
        let trend = self.trend();
        let outcome = match (stopped, self.early(), trend) {
            (Some(m), _, _) => Outcome::ValidityLimit(m),
            (None, Some(o), _) => o,
            (None, None, Some((r1, r2))) if r2 < 0.0 && r1 < 0.0 && r2 <= STEADY_DECAY * r1 => Outcome::Decayed,
            (None, None, Some((_, r2))) if r2 < 0.0 => Outcome::StillShrinking,
            (None, None, Some(_)) => Outcome::StillGrowing,
            (None, None, None) => {
                let first = self.windows.first().map_or(0.0, |w| w.y_amplitude_m);
                if shown.y_amplitude_m < first {
                    Outcome::StillShrinking
                } else {
                    Outcome::StillGrowing
                }
            }
        };
        let t_settled_s = match outcome {
            Outcome::LimitCycle => {
                // Back from the end while within the band of the final window.
                let a = shown.y_amplitude_m;
                let inside = self.windows.iter().rev().take_while(|w| (w.y_amplitude_m / a - 1.0).abs() < SETTLE_TOL);
                let k = self.windows.len() - inside.count();
                Some(if k == 0 { 0.0 } else { self.windows[k - 1].t_end_s })
            }
            Outcome::Decayed if self.died() => {
                let floor = (DIED * self.largest()).max(FLOOR_M);
                let k = self.windows.iter().position(|w| w.y_amplitude_m < floor).unwrap_or(0);
                Some(if k == 0 { 0.0 } else { self.windows[k - 1].t_end_s })
            }
            _ => None,
        };
        Measured {
            outcome,
            y_amplitude_m: shown.y_amplitude_m,
            y_peak_m: shown.y_peak_m,
            x_amplitude_m: shown.x_amplitude_m,
            frequency_hz: self.frequency(),
            envelope_rate_1_s: trend.map(|t| t.1),
            t_settled_s,
            t_end_s: self.n as f64 / self.rate_hz,
        }
    }
}

/// The speeds of `--over mill.roll_speed_m_s=MIN:MAX:N` (the only key).
pub fn speeds(over: &[String]) -> Result<Vec<f64>, InputError> {
    let example = format!("--over {SPEED_KEY}=1:6:11");
    let o = match over {
        [] => return Err(InputError(format!("study hopf needs the speeds: {example}"))),
        [o] => o,
        _ => return Err(InputError(format!("study hopf takes one --over, over {SPEED_KEY} ({example})"))),
    };
    let Some((key, range)) = o.split_once('=') else {
        return Err(InputError(format!("--over {o:?}: expected KEY=MIN:MAX:N, e.g. {example}")));
    };
    if key.trim() != SPEED_KEY {
        return Err(InputError(format!("--over {}: study hopf varies {SPEED_KEY} only", key.trim())));
    }
    let values = parse_range(range.trim()).map_err(|e| InputError(format!("--over {SPEED_KEY}: {}", e.0)))?;
    if !(2..=MAX_SPEEDS).contains(&values.len()) {
        return Err(InputError(format!(
            "--over {o}: {} speeds; study hopf needs 2 to {MAX_SPEEDS} (three runs each)",
            values.len()
        )));
    }
    if !values.iter().all(|v| *v > 0.0 && *v <= 50.0) {
        return Err(InputError(format!("--over {o}: every speed must be in (0, 50] m/s (see `mill-host keys`)")));
    }
    Ok(values)
}

/// The scenario of the study: [`DEFAULTS`], then the user's file and
/// `--set`s; then always the full model, unforced.
pub fn scenario(file: Option<&Path>, sets: &[String]) -> Result<Scenario, InputError> {
    let mut base = Scenario::default();
    for d in DEFAULTS {
        base.apply_set(d)?;
    }
    let mut sc = Scenario::load_on(base, file, sets)?;
    sc.plant.fidelity = Fidelity::Full;
    sc.plant.disturbance.p1_n = 0.0;
    sc.plant.disturbance.p2_n = 0.0;
    if !(sc.duration_s >= MIN_DURATION_S) {
        return Err(InputError(format!(
            "sim.duration_s = {}: study hopf needs at least {MIN_DURATION_S} s a run (the envelope's trend over {TREND_WINDOWS} windows of {WINDOW_S} s)",
            sc.duration_s
        )));
    }
    let y0 = sc.plant.initial_m[1];
    if !(y0 != 0.0) {
        return Err(InputError(
            "sim.initial_y_m = 0: the unforced stand would stay at its equilibrium; study hopf starts from a small displacement, e.g. 1e-6".into(),
        ));
    }
    Ok(sc)
}

/// One speed of the grid: its model and what the linear analysis says.
#[derive(Clone, Debug)]
pub struct Point {
    /// Roll speed v_R, m/s.
    pub speed_m_s: f64,
    /// The model at this speed.
    pub model: Model,
    /// Growth rate of the least-damped mode of the linearised Eq. 31 (docs/model.md §3.7), 1/s.
    pub linear_growth_1_s: f64,
    /// The slab kinematics' limit as a vertical amplitude (docs/model.md §3.5):
    /// the roll-velocity limit over ω2, m.
    pub valid_below_m: f64,
}

/// The models at every speed, before any run: a speed whose model cannot
/// be built (or whose start lies outside the gap) is bad input.
pub fn prepare(sc: &Scenario, speeds: &[f64]) -> Result<Vec<Point>, InputError> {
    speeds
        .iter()
        .map(|&v| {
            let mut spec = sc.plant;
            spec.mill.roll_speed_m_s = v;
            let at = |e: InputError| InputError(format!("at {SPEED_KEY} = {v}: {}", e.0));
            let plant = sim::build_plant(&spec).map_err(at)?;
            let model = *plant.model();
            for y in [sc.plant.initial_m[1], LARGE_M] {
                Plant::from_model(&model, &spec_at(sc, v, [sc.plant.initial_m[0], y]))
                    .map_err(|e| at(sim::setup_error(e)))?;
            }
            let modes = shared::stability::modes(&model)
                .map_err(|e| at(InputError(format!("no eigenvalues of the linearised plant: {e}"))))?;
            let linear_growth_1_s = modes.as_slice().iter().map(|m| m.growth_1_s).fold(f64::NEG_INFINITY, f64::max);
            let valid_below_m = model.gap.kinematic_limit_m_s(Axis::Vertical) / model.modal.omega2_rad_s;
            Ok(Point { speed_m_s: v, model, linear_growth_1_s, valid_below_m })
        })
        .collect()
}

fn spec_at(sc: &Scenario, speed: f64, initial: [f64; 2]) -> shared::plant::PlantSpec {
    let mut spec = sc.plant;
    spec.mill.roll_speed_m_s = speed;
    spec.initial_m = initial;
    spec
}

/// One run of the study.
#[derive(Clone, Debug)]
pub struct Row {
    /// Roll speed, m/s.
    pub speed_m_s: f64,
    /// Which set of runs.
    pub start: Start,
    /// Its initial state.
    pub initial: Initial,
    /// What it measured.
    pub measured: Measured,
    /// See [`Point::linear_growth_1_s`].
    pub linear_growth_1_s: f64,
    /// See [`Point::valid_below_m`].
    pub valid_below_m: f64,
}

impl Row {
    /// Below the slab kinematics' limit, and not stopped by a guard.
    pub fn valid(&self) -> bool {
        !matches!(self.measured.outcome, Outcome::ValidityLimit(_)) && self.measured.y_amplitude_m < self.valid_below_m
    }
}

/// Runs one case; returns its row and its final state.
fn run_one(
    sc: &Scenario,
    p: &Point,
    start: Start,
    initial: Initial,
    previous: Option<&State>,
) -> Result<(Row, State), RunError> {
    let x0 = sc.plant.initial_m[0];
    let y0 = match initial {
        Initial::Displaced(y) => y,
        Initial::Previous => 0.0,
    };
    let spec = spec_at(sc, p.speed_m_s, if previous.is_some() { [0.0, 0.0] } else { [x0, y0] });
    let mut plant = Plant::from_model(&p.model, &spec).map_err(sim::setup_error)?;
    if let Some(prev) = previous {
        let mut snap = plant.snapshot();
        snap.state = State { film_m: snap.state.film_m, ..*prev };
        plant.restore(&snap);
    }
    let periods = sc.periods(sc.duration_s);
    let mut tracker = Tracker::new(sc.plant.control_rate_hz);
    let mut stopped = None;
    let mut done = 0;
    while done < periods {
        if let Err(e) = plant.step([0.0, 0.0]) {
            stopped = Some(e.to_string());
            break;
        }
        done += 1;
        PROGRESS.fetch_add(1, Relaxed);
        let s = plant.state();
        if tracker.push(s.y_m, s.x_m) {
            if INTERRUPTED.load(Relaxed) {
                return Err(RunError::Interrupted { t_s: plant.time_s(), partial: None });
            }
            if tracker.early().is_some() {
                break;
            }
        }
    }
    PROGRESS.fetch_add(periods - done, Relaxed);
    let row = Row {
        speed_m_s: p.speed_m_s,
        start,
        initial,
        measured: tracker.finish(stopped),
        linear_growth_1_s: p.linear_growth_1_s,
        valid_below_m: p.valid_below_m,
    };
    Ok((row, *plant.state()))
}

/// A continuation over the grid: up from the lowest speed (starting from
/// the small displacement) or down from the highest (from [`LARGE_M`]),
/// each run from the previous one's final state; after a run stopped at
/// the validity limit the next starts afresh as the first did.
fn continuation(sc: &Scenario, points: &[Point], start: Start) -> Result<Vec<Row>, RunError> {
    let (order, fresh): (Vec<&Point>, f64) = match start {
        Start::ContinuedDown => (points.iter().rev().collect(), LARGE_M),
        _ => (points.iter().collect(), sc.plant.initial_m[1]),
    };
    let mut rows = Vec::with_capacity(order.len());
    let mut previous: Option<State> = None;
    for p in order {
        let initial = if previous.is_some() { Initial::Previous } else { Initial::Displaced(fresh) };
        let (row, end) = run_one(sc, p, start, initial, previous.as_ref())?;
        previous = (!matches!(row.measured.outcome, Outcome::ValidityLimit(_))).then_some(end);
        rows.push(row);
    }
    Ok(rows)
}

/// Where a start parts decay from the cycle at a bistable speed: the
/// unstable cycle (the separatrix) lies between the two start amplitudes.
#[derive(Clone, Copy, Debug)]
pub struct Threshold {
    /// Roll speed, m/s.
    pub speed_m_s: f64,
    /// The largest start (y0 at rest) seen to decay, m.
    pub decays_from_m: f64,
    /// The smallest start seen to grow to the cycle (or past the model's
    /// validity limit), m.
    pub grows_from_m: f64,
}

impl Threshold {
    /// The geometric mean of the two starts, m.
    pub fn amplitude_m(&self) -> f64 {
        (self.decays_from_m * self.grows_from_m).sqrt()
    }
}

/// Bisects, at the speed of `p`, the start amplitude between `decays`
/// (a start that decays) and `grows` (one that reaches the cycle).
fn threshold(sc: &Scenario, p: &Point, mut decays: f64, mut grows: f64) -> Result<Threshold, RunError> {
    for _ in 0..THRESHOLD_STEPS {
        let y0 = (decays * grows).sqrt();
        let (row, _) = run_one(sc, p, Start::Threshold, Initial::Displaced(y0), None)?;
        match row.measured.outcome {
            Outcome::Decayed | Outcome::StillShrinking => decays = y0,
            Outcome::LimitCycle | Outcome::StillGrowing | Outcome::ValidityLimit(_) => grows = y0,
        }
    }
    Ok(Threshold { speed_m_s: p.speed_m_s, decays_from_m: decays, grows_from_m: grows })
}

/// The linear critical speed within the grid (from [`stability`]).
#[derive(Clone, Copy, Debug)]
pub struct Critical {
    /// v_crit, m/s.
    pub speed_m_s: f64,
    /// Stable below it (else above).
    pub stable_below: bool,
    /// Frequency of the mode that crosses, Hz.
    pub frequency_hz: f64,
}

/// The study's result.
#[derive(Clone, Debug)]
pub struct HopfResult {
    /// The grid, with the linear analysis.
    pub points: Vec<Point>,
    /// Every run: the small starts by speed, then the up and the down
    /// continuation in the order they ran.
    pub rows: Vec<Row>,
    /// The closure of the scenario.
    pub closure: NeutralPoint,
    /// Contact ratio λ.
    pub contact_ratio: f64,
    /// The longest run, s.
    pub duration_s: f64,
    /// The small initial displacement, m.
    pub small_m: f64,
    /// The linear critical speeds within the grid (the first is used).
    pub critical: Vec<Critical>,
    /// At each bistable speed, where the start parts decay from the cycle.
    pub thresholds: Vec<Threshold>,
}

/// Ticks the study runs at most (for the progress bar): three runs a speed,
/// and the threshold's probes at each linearly stable one.
pub fn total_ticks(sc: &Scenario, points: &[Point]) -> u64 {
    let stable = points.iter().filter(|p| p.linear_growth_1_s < 0.0).count();
    (3 * points.len() + THRESHOLD_STEPS * stable) as u64 * sc.periods(sc.duration_s)
}

/// Runs the study: the small starts on one thread, each continuation on
/// its own (deterministic: every run depends only on its inputs).
pub fn run(sc: &Scenario, points: Vec<Point>) -> Result<HopfResult, RunError> {
    let _active = sim::Active::start();
    let speeds: Vec<f64> = points.iter().map(|p| p.speed_m_s).collect();
    let lambda = sc.plant.lubrication.contact_ratio;
    let closure = sc.plant.lubrication.neutral_point;
    let lin = stability::run(sc, &speeds, &[lambda])?;
    let critical = lin
        .critical
        .iter()
        .filter(|c| c.closure == closure)
        .map(|c| Critical { speed_m_s: c.speed_m_s, stable_below: c.stable_below, frequency_hz: c.frequency_hz })
        .collect();
    let small = Initial::Displaced(sc.plant.initial_m[1]);
    let (small_rows, up, down) = std::thread::scope(|s| {
        let up = s.spawn(|| continuation(sc, &points, Start::ContinuedUp));
        let down = s.spawn(|| continuation(sc, &points, Start::ContinuedDown));
        let small_rows: Result<Vec<Row>, RunError> =
            points.iter().map(|p| run_one(sc, p, Start::Small, small, None).map(|r| r.0)).collect();
        let join = |h: std::thread::ScopedJoinHandle<'_, Result<Vec<Row>, RunError>>| {
            h.join().unwrap_or_else(|_| Err(RunError::Io("study thread panicked".into())))
        };
        (small_rows, join(up), join(down))
    });
    let mut rows = small_rows?;
    rows.extend(up?);
    rows.extend(down?);
    let mut result = HopfResult {
        points,
        rows,
        closure,
        contact_ratio: lambda,
        duration_s: sc.duration_s,
        small_m: sc.plant.initial_m[1],
        critical,
        thresholds: Vec::new(),
    };
    // The unstable cycle at each bistable speed, the speeds split over two threads.
    let bistable = result.bistable();
    let probe = |list: &[(f64, f64)]| -> Result<Vec<Threshold>, RunError> {
        list.iter()
            .filter_map(|&(speed, cycle)| {
                let p = result.points.iter().find(|p| p.speed_m_s == speed)?;
                Some(threshold(sc, p, result.small_m, cycle))
            })
            .collect()
    };
    let (first, second) = bistable.split_at(bistable.len() / 2);
    let (a, b) = std::thread::scope(|s| {
        let h = s.spawn(|| probe(second));
        let a = probe(first);
        (a, h.join().unwrap_or_else(|_| Err(RunError::Io("study thread panicked".into()))))
    });
    result.thresholds = a?;
    result.thresholds.extend(b?);
    Ok(result)
}

/// A CSV field, quoted when it holds a comma or a quote (RFC 4180).
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// An optional number: empty when there is none (never NaN).
fn opt(v: Option<f64>) -> String {
    v.filter(|v| v.is_finite()).map_or_else(String::new, |v| format!("{v:?}"))
}

/// Millimetres to four decimals.
fn mm(m: f64) -> String {
    format!("{:.4}", 1e3 * m)
}

/// Picks the runs of one kind of outcome for a chart's series.
type OutcomeFilter = fn(&Outcome) -> bool;

/// The verdict on the branch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Branch {
    /// A cycle coexists with the stable equilibrium past v_crit: hard onset, hysteresis.
    Subcritical,
    /// No coexistence, and the amplitude falls towards v_crit: soft onset.
    Supercritical,
    /// The data do not decide.
    Undetermined,
}

impl HopfResult {
    fn at(&self, speed: f64, start: Start) -> Option<&Row> {
        self.rows.iter().find(|r| r.speed_m_s == speed && r.start == start)
    }

    /// Speeds on the linearly stable side where the equilibrium decayed
    /// from the small start while a continued run kept a cycle, with the
    /// largest such cycle's amplitude.
    pub fn bistable(&self) -> Vec<(f64, f64)> {
        self.points
            .iter()
            .filter(|p| p.linear_growth_1_s < 0.0)
            .filter(|p| self.at(p.speed_m_s, Start::Small).is_some_and(|r| r.measured.outcome == Outcome::Decayed))
            .filter_map(|p| {
                let cycles = [Start::ContinuedUp, Start::ContinuedDown]
                    .into_iter()
                    .filter_map(|s| self.at(p.speed_m_s, s))
                    .filter(|r| r.measured.outcome == Outcome::LimitCycle);
                let a = cycles.map(|r| r.measured.y_amplitude_m).reduce(f64::max)?;
                Some((p.speed_m_s, a))
            })
            .collect()
    }

    /// The verdict and its reasons, from the data.
    pub fn verdict(&self) -> (Branch, String) {
        let Some(c) = self.critical.first() else {
            return (
                Branch::Undetermined,
                format!(
                    "no linear critical speed within the grid under the {} closure: no Hopf point to classify",
                    self.closure
                ),
            );
        };
        let v = c.speed_m_s;
        let by_distance = |mut v_a: Vec<(f64, f64)>| {
            v_a.sort_by(|a, b| (a.0 - v).abs().total_cmp(&(b.0 - v).abs()));
            v_a
        };
        let unstable: Vec<(f64, f64)> = by_distance(
            self.rows
                .iter()
                .filter(|r| r.start == Start::Small && r.linear_growth_1_s > 0.0)
                .filter(|r| r.measured.outcome == Outcome::LimitCycle)
                .map(|r| (r.speed_m_s, r.measured.y_amplitude_m))
                .collect(),
        );
        let bistable = by_distance(self.bistable());
        let near = |list: &[(f64, f64)]| list.first().map(|(s, a)| format!("{} mm at {s} m/s", mm(*a)));
        if let Some(&(s, a)) = bistable.first() {
            let mut unstable_text = near(&unstable).map_or_else(String::new, |t| format!(", {t} on the unstable side"));
            let mut t = self.thresholds.clone();
            t.sort_by(|a, b| (a.speed_m_s - v).abs().total_cmp(&(b.speed_m_s - v).abs()));
            if let (Some(near), Some(far)) = (t.first(), t.last()) {
                let _ = write!(
                    unstable_text,
                    "; the unstable cycle between them grows from {:.2} µm at {} m/s to {:.2} µm at {} m/s, away from v_crit",
                    1e6 * near.amplitude_m(),
                    near.speed_m_s,
                    1e6 * far.amplitude_m(),
                    far.speed_m_s
                );
            }
            return (
                Branch::Subcritical,
                format!(
                    "subcritical (hard) Hopf at v_crit = {v:.4} m/s: on the linearly stable side the equilibrium decays from {:e} m while a limit cycle coexists (continued runs), {} mm at {s} m/s{unstable_text}; the branch does not go to zero at v_crit",
                    self.small_m,
                    mm(a)
                ),
            );
        }
        match unstable.as_slice() {
            [(s0, a0), (s1, a1), ..] if a0 < a1 => (
                Branch::Supercritical,
                format!(
                    "supercritical (soft) Hopf at v_crit = {v:.4} m/s: no cycle coexists with the stable equilibrium past v_crit, and the amplitude falls towards it ({} mm at {s1} m/s, {} mm at {s0} m/s)",
                    mm(*a1),
                    mm(*a0)
                ),
            ),
            [] => (
                Branch::Undetermined,
                format!("undetermined: no limit cycle from the small start on the unstable side of v_crit = {v:.4} m/s"),
            ),
            _ => (
                Branch::Undetermined,
                format!(
                    "undetermined: no cycle coexists with the stable equilibrium past v_crit = {v:.4} m/s, but the amplitude does not fall towards it either; refine the grid near v_crit"
                ),
            ),
        }
    }

    /// The hysteresis range in words, when there is one.
    pub fn hysteresis(&self) -> Option<String> {
        let c = self.critical.first()?;
        let bistable = self.bistable();
        let (lo, hi) =
            bistable.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), (s, _)| (l.min(*s), h.max(*s)));
        if bistable.is_empty() {
            return None;
        }
        // The side of v_crit the coexistence lies on, and its grid's end there.
        let above = lo > c.speed_m_s;
        let far = if above { hi } else { lo };
        let end =
            if above { self.points.last().map(|p| p.speed_m_s) } else { self.points.first().map(|p| p.speed_m_s) };
        let beyond = if end == Some(far) {
            format!("at least to {far} m/s (the grid's end: the large cycle may persist beyond)")
        } else {
            let next = self
                .points
                .iter()
                .map(|p| p.speed_m_s)
                .filter(|s| if above { *s > far } else { *s < far })
                .min_by(|a, b| (a - far).abs().total_cmp(&(b - far).abs()));
            match next {
                Some(n) => format!("to {far} m/s (the large cycle is not kept at {n} m/s)"),
                None => format!("to {far} m/s"),
            }
        };
        Some(format!(
            "bistable at {} m/s: the hysteresis loop spans v_crit = {:.4} m/s {beyond}",
            bistable.iter().map(|(s, _)| format!("{s}")).collect::<Vec<_>>().join(", "),
            c.speed_m_s
        ))
    }

    /// `speed_m_s,start,from,outcome,y_amplitude_m,y_peak_m,x_amplitude_m,frequency_hz,envelope_rate_1_s,t_settled_s,t_end_s,linear_growth_1_s,valid_below_m,valid`:
    /// one row per run; a value that does not exist is an empty field.
    pub fn csv(&self) -> String {
        let mut out = String::from(
            "speed_m_s,start,from,outcome,y_amplitude_m,y_peak_m,x_amplitude_m,frequency_hz,envelope_rate_1_s,t_settled_s,t_end_s,linear_growth_1_s,valid_below_m,valid\n",
        );
        for r in &self.rows {
            let m = &r.measured;
            let _ = writeln!(
                out,
                "{:?},{},{},{},{:?},{:?},{:?},{},{},{},{:?},{:?},{:?},{}",
                r.speed_m_s,
                r.start.as_str(),
                field(&r.initial.to_string()),
                field(&m.outcome.to_string()),
                m.y_amplitude_m,
                m.y_peak_m,
                m.x_amplitude_m,
                opt(m.frequency_hz),
                opt(m.envelope_rate_1_s),
                opt(m.t_settled_s),
                m.t_end_s,
                r.linear_growth_1_s,
                r.valid_below_m,
                r.valid()
            );
        }
        // The unstable cycle: its amplitude, no run of its own.
        for t in &self.thresholds {
            let p = self.points.iter().find(|p| p.speed_m_s == t.speed_m_s);
            let (growth, valid_below) = p.map_or((String::new(), String::new()), |p| {
                (format!("{:?}", p.linear_growth_1_s), format!("{:?}", p.valid_below_m))
            });
            let from = format!("y0 between {:e} m (decays) and {:e} m (grows)", t.decays_from_m, t.grows_from_m);
            let valid = p.is_some_and(|p| t.amplitude_m() < p.valid_below_m);
            let _ = writeln!(
                out,
                "{:?},{},{},unstable cycle,{:?},,,,,,,{growth},{valid_below},{valid}",
                t.speed_m_s,
                Start::Threshold.as_str(),
                field(&from),
                t.amplitude_m()
            );
        }
        out
    }

    /// Amplitude against speed: the marker says how the run started (dot
    /// from the small displacement, triangle continued up, cross continued
    /// down, as the detuning sweeps draw theirs), the colour how it ended
    /// (a cycle, decayed, stopped at the validity limit, not settled); v_crit
    /// as a vertical line and the slab kinematics' limit dashed.
    pub fn chart(&self) -> Chart {
        let mut c = Chart::new(
            &format!(
                "Hopf branch: limit-cycle amplitude against roll speed (full model, {} closure, λ = {})",
                self.closure, self.contact_ratio
            ),
            "roll speed v_R (m/s)",
            "vertical amplitude (mm, half peak-to-peak)",
        );
        let starts = [
            (Start::Small, Style::Dots, format!("from y0 = {:e} m", self.small_m)),
            (Start::ContinuedUp, Style::Up, "continued, speed rising".to_string()),
            (Start::ContinuedDown, Style::Down, format!("continued, speed falling (first from {LARGE_M:e} m)")),
        ];
        let kinds: [(&str, usize, OutcomeFilter); 4] = [
            ("limit cycle", 0, |o| *o == Outcome::LimitCycle),
            ("decayed", 2, |o| *o == Outcome::Decayed),
            ("stopped at the validity limit", 1, |o| matches!(o, Outcome::ValidityLimit(_))),
            ("not settled at the end", 4, |o| matches!(o, Outcome::StillGrowing | Outcome::StillShrinking)),
        ];
        for (start, style, name) in &starts {
            for (word, color, pick) in kinds {
                let pts: Vec<(f64, f64)> = self
                    .rows
                    .iter()
                    .filter(|r| r.start == *start && pick(&r.measured.outcome))
                    .map(|r| (r.speed_m_s, 1e3 * r.measured.y_amplitude_m))
                    .collect();
                if !pts.is_empty() {
                    c.add(&format!("{name}: {word}"), *style, color, pts);
                }
            }
        }
        if !self.thresholds.is_empty() {
            let pts = self.thresholds.iter().map(|t| (t.speed_m_s, 1e3 * t.amplitude_m())).collect();
            c.add("unstable cycle: the start that parts decay from the cycle", Style::HollowDots, 6, pts);
        }
        let top = self.rows.iter().map(|r| 1e3 * r.measured.y_amplitude_m).fold(0.0, f64::max);
        for k in &self.critical {
            let side = if k.stable_below { "unstable above" } else { "unstable below" };
            c.add(
                &format!("linear critical speed v_crit = {:.4} m/s ({side}, {:.1} Hz)", k.speed_m_s, k.frequency_hz),
                Style::Line,
                3,
                vec![(k.speed_m_s, 0.0), (k.speed_m_s, top.max(1e-6))],
            );
        }
        let limit: Vec<(f64, f64)> = self.points.iter().map(|p| (p.speed_m_s, 1e3 * p.valid_below_m)).collect();
        c.add("slab kinematics valid below (roll-velocity limit / ω2)", Style::Dashed, 5, limit);
        c
    }

    /// The terminal report: the runs by speed, the verdict, the hysteresis,
    /// the guards' messages.
    pub fn report(&self) -> String {
        let (lo, hi) = (self.points[0].speed_m_s, self.points[self.points.len() - 1].speed_m_s);
        let mut out = format!(
            "study hopf: full model (slab forces at every stage), unforced, {} closure, λ = {}, v_R = {lo}..{hi} m/s ({} speeds), at most {} s a run\n",
            self.closure,
            self.contact_ratio,
            self.points.len(),
            self.duration_s
        );
        match self.critical.first() {
            Some(c) => {
                let _ = writeln!(
                    out,
                    "  linear critical speed {:.4} m/s ({} above, {:.1} Hz; study stability)",
                    c.speed_m_s,
                    if c.stable_below { "unstable" } else { "stable" },
                    c.frequency_hz
                );
            }
            None => {
                let _ = writeln!(out, "  no linear critical speed within the grid");
            }
        }
        let _ = writeln!(
            out,
            "  {:>7} {:>11} {:>24} {:>24} {:>24} {:>10}",
            "v_R",
            "Re λ (1/s)",
            format!("from {:e} m (mm)", self.small_m),
            "continued up (mm)",
            "continued down (mm)",
            "valid (mm)"
        );
        let cell = |r: Option<&Row>| -> String {
            let Some(r) = r else { return "-".into() };
            let m = &r.measured;
            match &m.outcome {
                Outcome::LimitCycle => format!("cycle {}", mm(m.y_amplitude_m)),
                Outcome::Decayed => format!("decayed {:.1e}", 1e3 * m.y_amplitude_m),
                Outcome::ValidityLimit(_) => format!("limit at {:.3} s", m.t_end_s),
                Outcome::StillGrowing => format!("growing {}", mm(m.y_amplitude_m)),
                Outcome::StillShrinking => format!("shrinking {}", mm(m.y_amplitude_m)),
            }
        };
        for p in &self.points {
            let s = p.speed_m_s;
            let _ = writeln!(
                out,
                "  {s:>7.3} {:>+11.4} {:>24} {:>24} {:>24} {:>10.4}",
                p.linear_growth_1_s,
                cell(self.at(s, Start::Small)),
                cell(self.at(s, Start::ContinuedUp)),
                cell(self.at(s, Start::ContinuedDown)),
                1e3 * p.valid_below_m
            );
        }
        let (_, text) = self.verdict();
        let _ = writeln!(out, "  verdict: {text}");
        match self.hysteresis() {
            Some(h) => {
                let _ = writeln!(out, "  hysteresis: {h}");
            }
            None => {
                let _ = writeln!(out, "  hysteresis: none within the grid");
            }
        }
        if !self.thresholds.is_empty() {
            let list: Vec<String> = self
                .thresholds
                .iter()
                .map(|t| {
                    format!(
                        "{} m/s {:.2} µm [{:.2}, {:.2}]",
                        t.speed_m_s,
                        1e6 * t.amplitude_m(),
                        1e6 * t.decays_from_m,
                        1e6 * t.grows_from_m
                    )
                })
                .collect();
            let _ = writeln!(
                out,
                "  unstable cycle (the start y0, at rest, that parts decay from the cycle; {THRESHOLD_STEPS} bisections): {}",
                list.join(", ")
            );
        }
        for r in &self.rows {
            if let Outcome::ValidityLimit(m) = &r.measured.outcome {
                let _ = writeln!(out, "  {} m/s, {}, from {}: {m}", r.speed_m_s, r.start.as_str(), r.initial);
            }
        }
        out
    }

    /// Writes `hopf.csv` and `hopf.svg` into `dir`; returns their paths.
    pub fn write(&self, dir: &Path) -> Result<[PathBuf; 2], RunError> {
        let io = |p: &Path, e: std::io::Error| RunError::Io(format!("cannot write {}: {e}", p.display()));
        let [csv, svg] = paths(dir);
        AtomicFile::write_all(&csv, &self.csv()).map_err(|e| io(&csv, e))?;
        self.chart().write(&svg).map_err(|e| io(&svg, e))?;
        Ok([csv, svg])
    }
}

/// The files the study writes in its folder.
pub const FILES: [&str; 2] = ["hopf.csv", "hopf.svg"];

/// `DIR/hopf.csv`, `DIR/hopf.svg`.
pub fn paths(dir: &Path) -> [PathBuf; 2] {
    FILES.map(|f| dir.join(f))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-4;

    /// Feeds y = a(t) sin(2π·180 t) and a small x until the tracker would
    /// stop (as a run does) or `t_max`; returns what it measured.
    fn track(a: impl Fn(f64) -> f64, t_max: f64) -> Measured {
        let mut tr = Tracker::new(1.0 / DT);
        let n = (t_max / DT).round() as u64;
        for k in 1..=n {
            let t = k as f64 * DT;
            let w = std::f64::consts::TAU * 180.0 * t;
            if tr.push(a(t) * w.sin(), 1e-2 * a(t) * (w / 3.0).sin()) && tr.early().is_some() {
                break;
            }
        }
        tr.finish(None)
    }

    #[test]
    fn a_saturating_envelope_is_a_limit_cycle_with_its_amplitude_frequency_and_settling_time() {
        // Logistic growth from 1 µm to 0.2 mm at 8 1/s.
        let m = track(|t| 2e-4 / (1.0 + 199.0 * (-8.0 * t).exp()), 30.0);
        assert_eq!(m.outcome, Outcome::LimitCycle);
        assert!((m.y_amplitude_m / 2e-4 - 1.0).abs() < 0.01, "{}", m.y_amplitude_m);
        assert!((m.frequency_hz.unwrap() / 180.0 - 1.0).abs() < 1e-3, "{:?}", m.frequency_hz);
        let ts = m.t_settled_s.unwrap();
        // Within 1 % of the final amplitude from about t = 1.2 s.
        assert!((0.9..1.5).contains(&ts), "{ts}");
        assert!(m.t_end_s < 3.0, "stopped once settled: {}", m.t_end_s);
        assert!((m.x_amplitude_m / 2e-6 - 1.0).abs() < 0.02, "{}", m.x_amplitude_m);
    }

    #[test]
    fn steady_exponential_decay_is_decayed_and_steady_growth_is_still_growing() {
        // A slow decay (0.05 1/s: 2 s of trend shrink 10 %) never dies within
        // the run but is named decayed from its steady rate.
        let m = track(|t| 1e-6 * (-0.05 * t).exp(), 10.0);
        assert_eq!(m.outcome, Outcome::Decayed);
        assert!((m.envelope_rate_1_s.unwrap() + 0.05).abs() < 0.005, "{:?}", m.envelope_rate_1_s);
        // A fast one dies (below 1 % of its largest window) and stops early.
        let m = track(|t| 1e-6 * (-3.0 * t).exp(), 10.0);
        assert_eq!(m.outcome, Outcome::Decayed);
        assert!(m.t_end_s < 2.0 && m.t_settled_s.is_some(), "{m:?}");
        // A motion at round-off (a continuation from a decayed state) is no cycle.
        let m = track(|_| 3e-17, 5.0);
        assert_eq!(m.outcome, Outcome::Decayed);
        // Growth at 0.09 1/s (3.3 m/s, docs/model.md §3.8) is not a cycle.
        let m = track(|t| 1e-6 * (0.09 * t).exp(), 10.0);
        assert_eq!(m.outcome, Outcome::StillGrowing);
        assert!(m.t_settled_s.is_none());
    }

    #[test]
    fn an_envelope_slowing_towards_a_smaller_cycle_is_still_shrinking_until_it_settles() {
        // From 0.3 mm towards 0.2 mm at 1 1/s: after 3 s still 5 % above.
        let a = |t: f64| 2e-4 + 1e-4 * (-t).exp();
        assert_eq!(track(a, 3.0).outcome, Outcome::StillShrinking);
        let m = track(a, 20.0);
        assert_eq!(m.outcome, Outcome::LimitCycle);
        assert!((m.y_amplitude_m / 2e-4 - 1.0).abs() < 0.01);
    }

    #[test]
    fn a_stop_is_the_validity_limit_with_the_guards_message() {
        let mut tr = Tracker::new(1.0 / DT);
        for k in 1..=1234 {
            tr.push(1e-5 * (k as f64).sin(), 0.0);
        }
        let m = tr.finish(Some("strip speed at the exit reversed".into()));
        assert_eq!(m.outcome.to_string(), "validity limit: strip speed at the exit reversed");
        assert!(m.y_amplitude_m > 0.9e-5 && (m.t_end_s - 0.1234).abs() < 1e-12, "{m:?}");
        // A run stopped at its first step measured nothing, and says so without NaN.
        let m = Tracker::new(1.0 / DT).finish(Some("x".into()));
        assert!(m.y_amplitude_m == 0.0 && m.frequency_hz.is_none() && m.envelope_rate_1_s.is_none());
    }

    #[test]
    fn speeds_are_checked() {
        let over = |s: &str| speeds(&[s.to_string()]);
        assert_eq!(over("mill.roll_speed_m_s=1:3:3").unwrap(), vec![1.0, 2.0, 3.0]);
        assert!(speeds(&[]).unwrap_err().0.contains("needs the speeds"));
        assert!(over("mill.roll_speed_m_s=0:3:3").unwrap_err().0.contains("(0, 50]"));
        assert!(over("mill.roll_speed_m_s=1:3:1000").unwrap_err().0.contains("2 to 100"));
        assert!(over("mill.roll_speed_m_s=2:2:1").unwrap_err().0.contains("2 to 100"));
        assert!(over("lubrication.contact_ratio=0.2:1:3").unwrap_err().0.contains("only"));
        assert!(over("mill.roll_speed_m_s").unwrap_err().0.contains("KEY=MIN:MAX:N"));
    }

    #[test]
    fn csv_fields_with_commas_are_quoted_and_missing_numbers_are_empty() {
        assert_eq!(field("a, b"), "\"a, b\"");
        assert_eq!(field("plain"), "plain");
        assert_eq!(opt(None), "");
        assert_eq!(opt(Some(f64::NAN)), "");
        assert_eq!(opt(Some(1.5)), "1.5");
    }
}
