//! Time-domain runs: one scenario in-process, and the detuning sweeps.

use std::fmt;
use std::path::{Path, PathBuf};

use shared::plant::{Model, Plant, PlantError, PlantSpec, SetupError};

use crate::output::Trace;
use crate::scenario::{InputError, Scenario};

/// Trace columns of a run, in order.
pub const TRACE_COLUMNS: &[&str] = &["t_s", "x_m", "y_m", "z_m", "xdot_m_s", "ydot_m_s"];

/// Why a run did not complete.
#[derive(Debug)]
pub enum RunError {
    /// The scenario cannot be built (bad or non-physical input).
    Input(InputError),
    /// The plant failed during the run; the rows so far are kept.
    Plant {
        /// What failed, when, which signal.
        error: PlantError,
        /// Where the rows written so far were kept.
        partial: Option<PathBuf>,
    },
    /// An output could not be written.
    Io(String),
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Input(e) => write!(f, "{e}"),
            Self::Plant { error, partial } => {
                write!(f, "{error}")?;
                if let Some(p) = partial {
                    write!(f, "; the trace so far is in {} (incomplete)", p.display())?;
                }
                Ok(())
            }
            Self::Io(e) => write!(f, "{e}"),
        }
    }
}

impl From<InputError> for RunError {
    fn from(e: InputError) -> Self {
        Self::Input(e)
    }
}

/// Maps a model-building failure to the input it concerns.
pub fn setup_error(e: SetupError) -> InputError {
    InputError(format!("scenario: {e}"))
}

/// Builds the plant of a scenario.
pub fn build_plant(spec: &PlantSpec) -> Result<Plant, InputError> {
    Plant::new(spec).map_err(setup_error)
}

/// Builds the linearised model of a scenario (steady state, coefficients).
pub fn build_model(spec: &PlantSpec) -> Result<Model, InputError> {
    // Plant::new also refuses overrides with the full model: build through it.
    build_plant(spec).map(|p| *p.model())
}

fn io(path: Option<&Path>, e: std::io::Error) -> RunError {
    match path {
        Some(p) => RunError::Io(format!("cannot write {}: {}", p.display(), crate::scenario::io_reason(&e))),
        None => RunError::Io(crate::scenario::io_reason(&e)),
    }
}

/// Half the peak-to-peak of a signal, and its stroboscopic (Poincaré) samples.
#[derive(Clone, Copy, Debug, Default)]
pub struct Window {
    min: f64,
    max: f64,
    strobe_min: f64,
    strobe_max: f64,
    strobes: u64,
}

impl Window {
    fn new() -> Self {
        Self {
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            strobe_min: f64::INFINITY,
            strobe_max: f64::NEG_INFINITY,
            strobes: 0,
        }
    }

    fn add(&mut self, v: f64) {
        self.min = self.min.min(v);
        self.max = self.max.max(v);
    }

    fn strobe(&mut self, v: f64) {
        self.strobe_min = self.strobe_min.min(v);
        self.strobe_max = self.strobe_max.max(v);
        self.strobes += 1;
    }

    /// (max − min)/2.
    pub fn amplitude(&self) -> f64 {
        if self.max >= self.min {
            0.5 * (self.max - self.min)
        } else {
            0.0
        }
    }

    /// Spread of the Poincaré section: 0 for a single-period motion.
    pub fn strobe_spread(&self) -> f64 {
        if self.strobes > 1 {
            self.strobe_max - self.strobe_min
        } else {
            0.0
        }
    }
}

/// What a completed run reports.
#[derive(Clone, Debug)]
pub struct RunSummary {
    /// Trace digest (`sha256:…`).
    pub digest: String,
    /// Rows in the trace.
    pub samples: u64,
    /// Simulated time.
    pub duration_s: f64,
    /// Steady window (last quarter of the run), horizontal.
    pub x: Window,
    /// Steady window, vertical.
    pub y: Window,
    /// Largest |y| over the whole run.
    pub peak_y_m: f64,
}

/// Cubic Hermite value at fraction `s` of a step of length `h`, from values
/// and slopes at both ends: the Poincaré samples fall between control ticks.
fn hermite(y0: f64, d0: f64, y1: f64, d1: f64, h: f64, s: f64) -> f64 {
    let s2 = s * s;
    let s3 = s2 * s;
    (2.0 * s3 - 3.0 * s2 + 1.0) * y0 + (s3 - 2.0 * s2 + s) * h * d0 + (-2.0 * s3 + 3.0 * s2) * y1 + (s3 - s2) * h * d1
}

/// One run in-process with the controller off; trace to `out` if given.
pub fn simulate_inproc(sc: &Scenario, out: Option<&Path>) -> Result<RunSummary, RunError> {
    let mut plant = build_plant(&sc.plant)?;
    let mut trace = Trace::create(out, TRACE_COLUMNS).map_err(|e| io(out, e))?;
    let periods = sc.periods(sc.duration_s);
    let steady_from = periods - periods / 4;
    let (mut x, mut y) = (Window::new(), Window::new());
    let mut peak_y: f64 = 0.0;
    // Strobe at the vertical drive period (or horizontal when only it is driven).
    let axis = if sc.plant.disturbance.p2_n == 0.0 && sc.plant.disturbance.p1_n != 0.0 { 0 } else { 1 };
    let drive_period = std::f64::consts::TAU / plant.drive_rad_s(axis);
    let dt = plant.period_s();
    let row = |p: &Plant| {
        let s = p.state();
        [p.time_s(), s.x_m, s.y_m, s.film_m, s.xdot_m_s, s.ydot_m_s]
    };
    trace.row(&row(&plant)).map_err(|e| io(out, e))?;
    for k in 0..periods {
        let before = *plant.state();
        let t0 = plant.time_s();
        if let Err(error) = plant.step([0.0, 0.0]) {
            let partial = trace.abandon().map_err(|e| io(out, e))?;
            return Err(RunError::Plant { error, partial });
        }
        let s = *plant.state();
        peak_y = peak_y.max(s.y_m.abs());
        if k >= steady_from {
            x.add(s.x_m);
            y.add(s.y_m);
            // Every drive period that ends inside (t0, t0 + dt]: a Poincaré point.
            let n0 = (t0 / drive_period).floor() as u64;
            let n1 = ((t0 + dt) / drive_period).floor() as u64;
            for n in (n0 + 1)..=n1 {
                let frac = (n as f64 * drive_period - t0) / dt;
                let (a, da, b, db) = if axis == 1 {
                    (before.y_m, before.ydot_m_s, s.y_m, s.ydot_m_s)
                } else {
                    (before.x_m, before.xdot_m_s, s.x_m, s.xdot_m_s)
                };
                let v = hermite(a, da, b, db, dt, frac);
                if axis == 1 {
                    y.strobe(v);
                } else {
                    x.strobe(v);
                }
            }
        }
        if (k + 1) % sc.record_every as u64 == 0 {
            trace.row(&row(&plant)).map_err(|e| io(out, e))?;
        }
    }
    let samples = trace.rows();
    let digest = trace.finish().map_err(|e| io(out, e))?;
    Ok(RunSummary { digest, samples, duration_s: plant.time_s(), x, y, peak_y_m: peak_y })
}

/// Sweep direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Detuning rising.
    Up,
    /// Detuning falling.
    Down,
}

impl Direction {
    /// CSV word.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Up => "up",
            Self::Down => "down",
        }
    }
}

/// One measured point of a sweep.
#[derive(Clone, Copy, Debug)]
pub struct SweepPoint {
    /// Detuning.
    pub sigma_rad_s: f64,
    /// Direction of the sweep it belongs to.
    pub direction: Direction,
    /// Steady amplitude (half peak-to-peak over the measuring window).
    pub amplitude_m: f64,
}

/// Steps the detuning of `axis` (0 horizontal, 1 vertical) through `sigmas` up,
/// and back down, each direction on its own thread starting from the
/// equilibrium at its first detuning; the state carries over between steps, so
/// each direction follows its branch until the branch ends.
pub fn sweep(sc: &Scenario, axis: usize, sigmas: &[f64]) -> Result<Vec<SweepPoint>, RunError> {
    let model = build_model(&sc.plant)?;
    let settle = sc.periods(sc.settle_s);
    let measure = sc.periods(sc.measure_s);
    let one = |dir: Direction| -> Result<Vec<SweepPoint>, RunError> {
        let order: Vec<f64> = match dir {
            Direction::Up => sigmas.to_vec(),
            Direction::Down => sigmas.iter().rev().copied().collect(),
        };
        let mut plant = Plant::from_model(&model, &sc.plant).map_err(|e| RunError::Input(setup_error(e)))?;
        let mut points = Vec::with_capacity(order.len());
        for sigma in order {
            plant.set_detuning(axis, sigma);
            let mut w = Window::new();
            for k in 0..(settle + measure) {
                plant.step([0.0, 0.0]).map_err(|error| RunError::Plant { error, partial: None })?;
                if k >= settle {
                    let s = plant.state();
                    w.add(if axis == 0 { s.x_m } else { s.y_m });
                }
            }
            points.push(SweepPoint { sigma_rad_s: sigma, direction: dir, amplitude_m: w.amplitude() });
        }
        Ok(points)
    };
    let (up, down) = std::thread::scope(|s| {
        let down = s.spawn(|| one(Direction::Down));
        let up = one(Direction::Up);
        (up, down.join().unwrap_or_else(|_| Err(RunError::Io("sweep thread panicked".into()))))
    });
    let mut all = up?;
    all.extend(down?);
    Ok(all)
}

/// The largest amplitude change between neighbouring points of one direction:
/// (σ before, σ after, amplitude before, amplitude after).
pub fn largest_step(points: &[SweepPoint], dir: Direction) -> Option<(f64, f64, f64, f64)> {
    let pts: Vec<&SweepPoint> = points.iter().filter(|p| p.direction == dir).collect();
    pts.windows(2)
        .map(|w| (w[0].sigma_rad_s, w[1].sigma_rad_s, w[0].amplitude_m, w[1].amplitude_m))
        .max_by(|a, b| (a.3 - a.2).abs().total_cmp(&(b.3 - b.2).abs()))
}
