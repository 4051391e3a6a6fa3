//! The controlled train's own time domain: the board's firmware in process
//! on one stand of the train (`crate::sim::ClosedLoop` around a
//! [`TrainStand`]), started on a root's mode of (L5), its growth beside the
//! root's (docs/model.md §3.11.2).
//!
//! (L5) is linear: it leaves out the sensors' noise and quantisation and the
//! DAC's. Between the chain's passes the board's stand moves by nanometres,
//! below the default probe's and DAC's resolution, so the time domain that
//! checks (L5) runs the same law, observer and output stage with the noise
//! off, no injected faults, a 24-bit ADC, the enable ramp off and every
//! full scale (probes, accelerometers, DAC) set from the mode's own
//! amplitudes with a margin for its growth: the linear loop (L5)
//! describes, measured through the board's own code.

use nalgebra::Complex;

use shared::plant::{PlantError, PlantErrorKind, State};
use shared::train::{Train, TrainError, STANDS_MAX, STAND_STATES};

use crate::design::Design;
use crate::scenario::Scenario;
use crate::sim::{ClosedLoop, LoopPlant};

use super::control::SampledTrain;
use super::long_delay::DelayLoop;

/// One stand of a train as the closed loop's plant: the board's sensors
/// read it, its actuator pushes it; the train steps every stand and span.
pub struct TrainStand {
    train: Train<Vec<f64>>,
    stand: usize,
}

impl TrainStand {
    /// Stand `stand` (0 = F1) of `train`.
    pub fn new(train: Train<Vec<f64>>, stand: usize) -> Self {
        Self { train, stand }
    }

    /// A train's error as a plant's: a stand's own, or the span's transport
    /// (which its construction has checked).
    fn error(&self, e: TrainError) -> PlantError {
        let domain = |signal, value, allowed| PlantError {
            t_s: self.train.time_s(),
            kind: PlantErrorKind::Domain { signal, value, allowed },
        };
        match e {
            TrainError::Stand(_, e) => e,
            TrainError::Transport(_, t) => domain("transport_samples", t.samples, "within the span's delay line"),
            TrainError::Shape => domain("stands", self.train.stands().len() as f64, "1 to 7 stands"),
        }
    }
}

impl LoopPlant for TrainStand {
    fn tick(&self) -> u64 {
        self.train.tick()
    }
    fn time_s(&self) -> f64 {
        self.train.time_s()
    }
    fn period_s(&self) -> f64 {
        self.train.stands()[0].period_s()
    }
    fn state(&self) -> State {
        self.train.state(self.stand)
    }
    fn acceleration(&mut self, u_n: [f64; 2]) -> Result<[f64; 2], PlantError> {
        self.train.acceleration(self.stand, u_n).map_err(|e| self.error(e))
    }
    fn step(&mut self, u_n: [f64; 2]) -> Result<(), PlantError> {
        let mut u = [[0.0; 2]; STANDS_MAX];
        u[self.stand] = u_n;
        self.train.step_forced(&u[..=self.stand]).map_err(|e| self.error(e))
    }
}

/// F1's vertical displacement at the start (as the open train's check).
const START_M: f64 = 1e-11;

/// Transport times a run lasts. The board starts at rest (its law's ramp
/// off: (L5) has it at 1), so the fit over the second half agrees with the
/// decaying root at 16 m/s to 2.1 % after 2, 0.33 % after 4, 0.40 % after
/// 6 and 0.11 % after 8 (docs/model.md §3.11.2).
const TRANSPORTS: f64 = 6.0;

/// Each full scale over the largest value the mode reaches in the run.
const MARGIN: f64 = 8.0;

/// The growth of the board's stand in the controlled train's own time
/// domain, started on the root `root` of (L5) (`lp`, the loop of `design`
/// on `stand` at `sc`'s speed): the least-squares slope of its envelope
/// ln √(y² + (ẏ/ω)²) over the second half of `TRANSPORTS` transport
/// times (1/s).
pub fn measured_growth(
    sc: &Scenario,
    design: &Design,
    stand: usize,
    lp: &SampledTrain,
    root: Complex<f64>,
) -> Result<f64, String> {
    let mut train = super::build(sc).map_err(|e| e.0)?;
    let sys = super::delay_system(&train).map_err(|e| e.0)?;
    let mode = lp.mode(root).ok_or("the root is a mode of the undelayed loop")?;
    super::start_on_mode(&mut train, &sys, root, &mode, START_M);
    let duration_s = TRANSPORTS * lp.delay_s();
    // The mode's amplitudes on the board's stand, at their largest in the run.
    let scale = START_M / mode[2].norm() * MARGIN * (root.re.max(0.0) * duration_s).exp();
    let at = |i: usize| mode[STAND_STATES * stand + i].norm() * scale;
    let (y, x, w2) = (at(2), at(0).max(1e-3 * at(2)), root.norm_sqr());
    let full_scale = [y, y * w2, x, x * w2];
    if !full_scale.iter().all(|v| v.is_finite() && *v > 0.0) {
        return Err(format!("the root's mode does not move F{}: nothing for its sensors to read", stand + 1));
    }
    // A law whose demand is zero on this mode (a zero gain) commands nothing.
    let dac_n = lp.demand(root).map(|d| d.norm() * scale).filter(|v| v.is_finite() && *v > 0.0).unwrap_or(1.0);
    let mut quiet = sc.clone();
    quiet.sensor.noise_rms = [0.0; 4];
    quiet.sensor.bits = 24;
    quiet.sensor.full_scale = full_scale;
    quiet.duration_s = duration_s;
    // (L5) has no faults either: none injected.
    quiet.fault = Default::default();
    let mut design = *design;
    design.board.adc_full_scale = full_scale.map(|v| v as f32);
    design.board.dac_full_scale_n = dac_n as f32;
    design.board.stuck_samples = 0;
    design.board.law.output.ramp_s = 0.0;
    design.actuator.dac_full_scale_n = dac_n;
    let link = crate::link::inproc::link(&design, &quiet.fault).map_err(|e| e.message)?;
    let mut cl = ClosedLoop::around(&quiet, TrainStand::new(train, stand), design, link).map_err(|e| e.0)?;
    let n = quiet.periods(duration_s);
    let mut fit = crate::stability::EnvelopeFit::new(root.im / std::f64::consts::TAU);
    for i in 0..n {
        cl.step().map_err(|e| e.to_string())?;
        if i >= n / 2 {
            fit.add(cl.plant().time_s(), &cl.plant().state());
        }
    }
    fit.slope()
}
