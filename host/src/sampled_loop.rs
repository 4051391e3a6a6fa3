//! The closed loop as one linear map per control tick (docs/control.md, "The
//! sampled loop"): what the loop's stability margins and the critical speeds
//! with control are computed from.
//!
//! The map holds, per tick k and in the order [`crate::sim::ClosedLoop`]
//! steps them: the linearised plant ([`plant_matrix`]: Eq. 31, both axes and
//! the film, and with tension spans the spans' tensions) discretised exactly over a period with
//! the actuator's force held; the probe's y_k and the accelerometer's ÿ_k,
//! which sees the force of the period that just ended; the law as the board
//! runs it (observer, differentiator or washout and delay line; the output
//! stage's DC rejection); the amplifier's transport delay; the actuator's
//! dynamics over its sub-steps and the trapezoidal period average. Noise,
//! quantisation, limits and the ramp (at 1) are the nonlinear or inactive
//! parts left out. Written from the equations, not by calling the board's
//! code, so that the time domain checks it.

use nalgebra::{Complex, DMatrix, DVector, RowDVector};

use shared::control::Signal;
use shared::devices::{ActuatorKind, ACTUATOR_SUBSTEPS};
use shared::force::NeutralPoint;
use shared::plant::{Fidelity, Model, Plant, PlantSpec, LINEAR_NAMES, LINEAR_STATES};
use shared::stability::{self, Mode};
use shared::strip::TensionModel;

use crate::design::Design;
use crate::linalg::eigenvalues;
use crate::lti::LinearLaw;

/// The open loop from the law's demand u_k (into the output stage) to the
/// demand c_k the law computes from the samples: s_{k+1} = Φ s_k + Γ u_k,
/// c_k = C s_k (no feedthrough: c_k depends on the samples of tick k, which
/// u_k does not reach). Closing it (u_k = c_k) gives the loop that runs.
#[derive(Clone, Debug)]
pub struct SampledLoop {
    phi: DMatrix<f64>,
    gamma: DVector<f64>,
    c: RowDVector<f64>,
    /// The next state's and the demand's response to the samples of tick
    /// k moved by one unit each ([`MEASUREMENTS`]' order): how a signal the
    /// plant map does not hold (a delayed input) reaches the law.
    samples_next: DMatrix<f64>,
    samples_demand: RowDVector<f64>,
    period_s: f64,
}

/// Exact zero-order hold of ẋ = A x + b u over `t`: (e^{At}, ∫₀ᵗ e^{Aτ} dτ b),
/// from the exponential of the augmented matrix [[A, b], [0, 0]]·t.
fn zoh(a: &DMatrix<f64>, b: &DVector<f64>, t: f64) -> (DMatrix<f64>, DVector<f64>) {
    let n = a.nrows();
    let mut m = DMatrix::zeros(n + 1, n + 1);
    m.view_mut((0, 0), (n, n)).copy_from(&(a * t));
    m.view_mut((0, n), (n, 1)).copy_from(&(b * t));
    let e = m.exp();
    (e.view((0, 0), (n, n)).into_owned(), e.view((0, n), (n, 1)).column(0).into_owned())
}

/// The plant's continuous state matrix about its equilibrium and its
/// states' names: [x, ẋ, y, ẏ, z] and, with tension spans, the spans'
/// tensions after them. With fixed tensions the coefficients' closed form
/// ([`shared::stability::state_matrix`], the reduced model's); with spans the
/// full plant's own linearisation ([`shared::plant::Plant::linearised`]).
/// Under the literal closure the entry speed is frozen, so the back
/// tension never moves (its row is round-off): it is left out rather than
/// reported as a neutral mode. Every linear analysis (modes, critical
/// speeds, margins, the exported plant) starts here.
pub fn plant_matrix(model: &Model) -> (DMatrix<f64>, Vec<&'static str>) {
    if model.strip.tension_model == TensionModel::Fixed {
        let rows = stability::state_matrix(model);
        return (
            DMatrix::from_fn(stability::N, stability::N, |i, j| rows[i][j]),
            LINEAR_NAMES[..stability::N].to_vec(),
        );
    }
    let keep: Vec<usize> = match model.gap.closure() {
        NeutralPoint::Continuity => (0..LINEAR_STATES).collect(),
        NeutralPoint::Paper => (0..LINEAR_STATES).filter(|&i| LINEAR_NAMES[i] != "back_tension_pa").collect(),
    };
    let names = keep.iter().map(|&i| LINEAR_NAMES[i]).collect();
    let spec = PlantSpec { fidelity: Fidelity::Full, strip: model.strip, ..PlantSpec::default() };
    // At the equilibrium just solved the slab force has an answer for steps
    // of 0.1 µm; should it not, NaN makes every eigenvalue solver refuse the
    // matrix (`linalg::eigenvalues` → None).
    let n = keep.len();
    match Plant::from_model(model, &spec).map_err(|_| ()).and_then(|p| p.linearised().map_err(|_| ())) {
        Ok(a) => (DMatrix::from_fn(n, n, |i, j| a[keep[i]][keep[j]]), names),
        Err(()) => (DMatrix::from_element(n, n, f64::NAN), names),
    }
}

/// Where each part of the plant map's state sits.
#[derive(Clone, Copy, Debug)]
struct Layout {
    /// F_{k−1}, the force of the last period.
    last_force: usize,
    /// Actuator state (force, and its rate for the hydraulic one).
    actuator: usize,
    /// Queued commands, oldest first: u_{k−d} … u_{k−1}.
    queue: usize,
    /// The output stage's slow mean.
    dc: usize,
    len: usize,
}

/// The measurements in the order of [`PlantMap`]'s outputs.
pub const MEASUREMENTS: [Signal; 4] = [Signal::ProbeY, Signal::AccelY, Signal::ProbeX, Signal::AccelX];

/// The loop without its law, one tick at a time: from the law's demand d_k
/// (N) to the board's measurements m_k ([`MEASUREMENTS`]):
/// s_{k+1} = Φ s_k + Γ d_k, m_k = C s_k (no feedthrough: the samples of
/// tick k are taken before its demand exists). The state holds the plant
/// (Eq. 31 linearised, ZOH over the period), the force of the last period
/// (what the accelerometer sees), the actuator, the amplifier's queue and
/// the output stage's DC rejection. What `mill-host linearize` exports and
/// what a law is designed against.
#[derive(Clone, Debug)]
pub struct PlantMap {
    /// Φ.
    pub phi: DMatrix<f64>,
    /// Γ.
    pub gamma: DVector<f64>,
    /// C, one row per measurement.
    pub c: DMatrix<f64>,
    /// The control period.
    pub period_s: f64,
    /// Each state's name.
    pub states: Vec<String>,
}

impl PlantMap {
    /// The map of `design`'s actuator, delays and output stage around the
    /// plant of `model`.
    pub fn new(design: &Design, model: &Model) -> Self {
        let (a, names) = plant_matrix(model);
        let mut states: Vec<String> = ["x_m", "xd_m_s", "y_m", "yd_m_s", "film_dz"].map(String::from).to_vec();
        states.extend(names[stability::N..].iter().map(|n| format!("{n}_dev")));
        Self::around(design, &a, states, 0, model.mill.mass_kg)
    }

    /// The map around a linear plant ẋ = A x of several stands (a train's
    /// A0), the actuator on the stand whose states [x, ẋ, y, ẏ] start at
    /// `stand` (mass `mass_kg`), the measurements that stand's; `states`
    /// names A's.
    pub fn around(design: &Design, a: &DMatrix<f64>, states: Vec<String>, stand: usize, mass_kg: f64) -> Self {
        let law = &design.board.law;
        let act = &design.actuator;
        let t = f64::from(law.period_s);
        let m = mass_kg;
        // Plant, linearised; the actuator force enters ÿ as u/m.
        let plant = a.nrows();
        let mut b = DVector::zeros(plant);
        b[stand + 3] = 1.0 / m;
        let (phi_p, gamma_p) = zoh(a, &b, t);
        let accel_row: RowDVector<f64> = a.row(stand + 3).into_owned();
        let horizontal_row: RowDVector<f64> = a.row(stand + 1).into_owned();
        // Actuator: first order u → F at ω_c, or second order at ω_h, ζ_h
        // (docs/control.md), stepped exactly over its sub-steps.
        let wc = std::f64::consts::TAU * act.bandwidth_hz;
        let (a_act, b_act) = match act.kind {
            ActuatorKind::Piezo => (DMatrix::from_element(1, 1, -wc), DVector::from_element(1, wc)),
            ActuatorKind::Hydraulic => (
                DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -wc * wc, -2.0 * act.damping_ratio * wc]),
                DVector::from_column_slice(&[0.0, wc * wc]),
            ),
        };
        let (phi_a, gamma_a) = zoh(&a_act, &b_act, t / ACTUATOR_SUBSTEPS as f64);
        let na = a_act.nrows();
        let d = act.delay_samples as usize;
        let last_force = plant;
        let l = Layout {
            last_force,
            actuator: last_force + 1,
            queue: last_force + 1 + na,
            dc: last_force + 1 + na + d,
            len: last_force + 1 + na + d + 1,
        };
        let dc_weight = std::f64::consts::TAU * f64::from(law.output.dc_reject_hz) * t;

        // One tick from state s with demand u: the next state and the
        // samples of tick k. The map is linear, so its matrices are its
        // values on unit vectors.
        let tick = |s: &DVector<f64>, u: f64| -> (DVector<f64>, [f64; 4]) {
            let mut n = DVector::zeros(l.len);
            let p = s.rows(0, plant);
            // 1. The samples of tick k: the probes see the state, the
            // vertical accelerometer the force of the period that just ended.
            let y = p[stand + 2];
            let ydd = (&accel_row * p)[0] + s[l.last_force] / m;
            let (x, xdd) = (p[stand], (&horizontal_row * p)[0]);
            // 2. The output stage: the demand less its slow mean.
            let c = u - s[l.dc];
            n[l.dc] = s[l.dc] + dc_weight * c;
            // 3. The amplifier: the command of d ticks ago drives period k.
            let drive = if d == 0 { c } else { s[l.queue] };
            for i in 0..d {
                n[l.queue + i] = if i + 1 < d { s[l.queue + i + 1] } else { c };
            }
            let mut xa = s.rows(l.actuator, na).into_owned();
            let mut sum = 0.5 * xa[0];
            for j in 0..ACTUATOR_SUBSTEPS {
                xa = &phi_a * &xa + &gamma_a * drive;
                sum += if j + 1 == ACTUATOR_SUBSTEPS { 0.5 } else { 1.0 } * xa[0];
            }
            let force = sum / ACTUATOR_SUBSTEPS as f64;
            n.rows_mut(l.actuator, na).copy_from(&xa);
            // 4. The plant over the period with that force held.
            n.rows_mut(0, plant).copy_from(&(&phi_p * p + &gamma_p * force));
            n[l.last_force] = force;
            (n, [y, ydd, x, xdd])
        };
        let mut phi = DMatrix::zeros(l.len, l.len);
        let mut c = DMatrix::zeros(MEASUREMENTS.len(), l.len);
        for j in 0..l.len {
            let (next, out) = tick(&DVector::from_fn(l.len, |i, _| f64::from(u8::from(i == j))), 0.0);
            phi.set_column(j, &next);
            c.set_column(j, &DVector::from_column_slice(&out));
        }
        let (gamma, _) = tick(&DVector::zeros(l.len), 1.0);
        let mut states = states;
        states.push("last_force_n".into());
        states.push("actuator_force_n".into());
        if na == 2 {
            states.push("actuator_force_rate_n_s".into());
        }
        states.extend((0..d).map(|i| format!("queued_command_{}_n", d - i)));
        states.push("dc_mean_n".into());
        Self { phi, gamma, c, period_s: t, states }
    }
}

impl SampledLoop {
    /// The loop of `design` around the plant of `model`: the plant map and
    /// the law as its linear map ([`LinearLaw`]), broken at the demand.
    pub fn new(design: &Design, model: &Model) -> Self {
        Self::around(design, PlantMap::new(design, model))
    }

    /// The loop of `design`'s law around a plant map.
    pub fn around(design: &Design, plant: PlantMap) -> Self {
        let np = plant.phi.nrows();
        let law = LinearLaw::of(&design.board.law.law, plant.period_s);
        let nl = law.as_ref().map_or(0, LinearLaw::order);
        let n = np + nl;
        let mut phi = DMatrix::zeros(n, n);
        phi.view_mut((0, 0), (np, np)).copy_from(&plant.phi);
        let mut gamma = DVector::zeros(n);
        gamma.rows_mut(0, np).copy_from(&plant.gamma);
        let mut c = RowDVector::zeros(n);
        let mut samples_next = DMatrix::zeros(n, MEASUREMENTS.len());
        let mut samples_demand = RowDVector::zeros(MEASUREMENTS.len());
        if let Some(law) = &law {
            let select = DMatrix::from_fn(law.inputs.len(), MEASUREMENTS.len(), |i, j| {
                f64::from(u8::from(MEASUREMENTS.iter().position(|s| *s == law.inputs[i]) == Some(j)))
            });
            samples_next.view_mut((np, 0), (nl, MEASUREMENTS.len())).copy_from(&(&law.b * &select));
            samples_demand.copy_from(&((&law.d * &select) * law.gain).row(0));
            // The law's inputs, as rows of the plant map's outputs.
            let pick = DMatrix::from_fn(law.inputs.len(), np, |i, j| {
                plant.c[(MEASUREMENTS.iter().position(|s| *s == law.inputs[i]).unwrap_or(0), j)]
            });
            phi.view_mut((np, 0), (nl, np)).copy_from(&(&law.b * &pick));
            phi.view_mut((np, np), (nl, nl)).copy_from(&law.a);
            c.columns_mut(0, np).copy_from(&((&law.d * &pick) * law.gain).row(0));
            c.columns_mut(np, nl).copy_from(&(&law.c * law.gain).row(0));
        }
        Self { phi, gamma, c, samples_next, samples_demand, period_s: plant.period_s }
    }

    /// The closed loop's map per tick, Φ + Γ C (the law's gain as designed).
    pub fn closed(&self) -> DMatrix<f64> {
        &self.phi + &self.gamma * &self.c
    }

    /// The closed loop's next state per unit of each sample of tick k
    /// ([`MEASUREMENTS`]' order) moved from outside the map, the law
    /// closed: its own update and its demand through Γ.
    pub fn sample_response(&self) -> DMatrix<f64> {
        &self.samples_next + &self.gamma * &self.samples_demand
    }

    /// The control period.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The demand's rows: c_k = C s_k + D m_k, m_k the samples of tick k
    /// moved from outside the map ([`MEASUREMENTS`]' order).
    pub fn demand(&self) -> (&RowDVector<f64>, &RowDVector<f64>) {
        (&self.c, &self.samples_demand)
    }

    /// The open loop's frequency response L(e^{jωT}) = −C (zI − Φ)⁻¹ Γ, the
    /// sign such that the closed loop's poles are the zeros of 1 + L (as for
    /// a law u = −C·y).
    pub fn response(&self, omega_rad_s: f64) -> Complex<f64> {
        let n = self.phi.nrows();
        let z = Complex::from_polar(1.0, omega_rad_s * self.period_s);
        let m = DMatrix::from_fn(n, n, |i, j| {
            let d = if i == j { z } else { Complex::new(0.0, 0.0) };
            d - Complex::new(self.phi[(i, j)], 0.0)
        });
        let g = DVector::from_fn(n, |i, _| Complex::new(self.gamma[i], 0.0));
        match m.lu().solve(&g) {
            Some(x) => -(0..n).map(|i| x[i] * self.c[i]).sum::<Complex<f64>>(),
            None => Complex::new(f64::NAN, f64::NAN),
        }
    }

    /// The closed loop's eigenvalues μ (one tick), or `None` if the QR
    /// iteration did not converge.
    pub fn closed_loop_eigenvalues(&self, gain_factor: f64) -> Option<Vec<Complex<f64>>> {
        let m = &self.phi + &self.gamma * (&self.c * gain_factor);
        eigenvalues(m)
    }

    /// The closed loop's modes as continuous rates: growth σ = ln|μ|/T (1/s)
    /// and frequency arg μ/(2πT) (Hz), one per conjugate pair; the zero
    /// eigenvalues of the delay lines left out.
    pub fn modes(&self, gain_factor: f64) -> Option<Vec<Mode>> {
        let ev = self.closed_loop_eigenvalues(gain_factor)?;
        Some(
            ev.into_iter()
                .filter(|mu| mu.im >= 0.0 && mu.norm() > 0.0)
                .map(|mu| Mode {
                    growth_1_s: mu.norm().ln() / self.period_s,
                    frequency_hz: mu.arg() / (std::f64::consts::TAU * self.period_s),
                })
                .collect(),
        )
    }

    /// The closed loop's least-damped mode (largest |μ|).
    pub fn dominant(&self, gain_factor: f64) -> Option<Mode> {
        self.modes(gain_factor)?.into_iter().reduce(|a, b| if b.growth_1_s > a.growth_1_s { b } else { a })
    }

    /// The factor on the law's gain at which the closed loop first loses
    /// stability (the spectral radius reaches 1), searched up to `max`;
    /// `None` if it is stable up to there or unstable already at 1.
    pub fn gain_limit(&self, max: f64) -> Option<f64> {
        let unstable = |k: f64| self.dominant(k).is_none_or(|m| m.growth_1_s >= 0.0);
        if unstable(1.0) {
            return None;
        }
        // Log-spaced scan, then bisection on the first step that crosses.
        let steps = 200;
        let mut lo = 1.0;
        for i in 1..=steps {
            let hi = max.powf(i as f64 / steps as f64);
            if unstable(hi) {
                let mut hi = hi;
                for _ in 0..50 {
                    let mid = (lo * hi).sqrt();
                    if unstable(mid) {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                return Some((lo * hi).sqrt());
            }
            lo = hi;
        }
        None
    }

    /// Gain and phase margins over 0.1 Hz … Nyquist, from [`Self::response`]:
    /// a log grid, each interval split until L turns by less than 5° and
    /// changes by less than 20 % across it (a lightly damped mode sweeps 180°
    /// within a hertz), then each crossing bisected to round-off.
    pub fn margins(&self) -> Margins {
        let at = |f: f64| (f, self.response(std::f64::consts::TAU * f));
        // The last point just short of Nyquist, where L is real.
        let (lo, hi) = (0.1f64.ln(), (0.999_999 * 0.5 / self.period_s).ln());
        let coarse = 400;
        let mut points = vec![at(lo.exp())];
        for i in 1..=coarse {
            let mut end = at((lo + (hi - lo) * i as f64 / coarse as f64).exp());
            // Split [last, end] until it is smooth (depth-first, in order).
            let mut pending = Vec::new();
            loop {
                let start = points[points.len() - 1];
                let turn = (end.1 / start.1).arg().abs().to_degrees();
                let ratio = (end.1.norm() / start.1.norm()).ln().abs();
                if (turn > 5.0 || ratio > 1.2f64.ln()) && end.0 / start.0 > 1.0 + 1e-9 {
                    pending.push(end);
                    end = at((start.0 * end.0).sqrt());
                    continue;
                }
                points.push(end);
                match pending.pop() {
                    Some(next) => end = next,
                    None => break,
                }
            }
        }
        let bisect = |mut a: (f64, Complex<f64>), mut b: (f64, Complex<f64>), side: &dyn Fn(Complex<f64>) -> bool| {
            for _ in 0..60 {
                let mid = at((a.0 * b.0).sqrt());
                if side(mid.1) == side(a.1) {
                    a = mid;
                } else {
                    b = mid;
                }
            }
            a
        };
        let mut out = Margins {
            gain_margin: f64::INFINITY,
            gain_margin_hz: f64::NAN,
            phase_margin_deg: 180.0,
            crossover_hz: f64::NAN,
            delay_margin_s: f64::INFINITY,
        };
        for w in points.windows(2) {
            let (a, b) = (w[0], w[1]);
            // Phase crossing: L real and negative.
            if (a.1.im < 0.0) != (b.1.im < 0.0) {
                let (f, l) = bisect(a, b, &|l| l.im < 0.0);
                if l.re < 0.0 && 1.0 / -l.re < out.gain_margin {
                    out.gain_margin = 1.0 / -l.re;
                    out.gain_margin_hz = f;
                }
            }
            // Gain crossover: |L| = 1.
            if (a.1.norm() < 1.0) != (b.1.norm() < 1.0) {
                let (f, l) = bisect(a, b, &|l| l.norm() < 1.0);
                let pm = 180.0 - l.arg().abs().to_degrees();
                if pm < out.phase_margin_deg {
                    out.phase_margin_deg = pm;
                    out.crossover_hz = f;
                    out.delay_margin_s = pm.to_radians() / (std::f64::consts::TAU * f);
                }
            }
        }
        out
    }
}

/// Stability margins of the vertical loop, from its frequency response.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Margins {
    /// Factor by which the gain may grow before the loop is unstable
    /// (infinite when the phase never crosses −180°).
    pub gain_margin: f64,
    /// Frequency of that phase crossing.
    pub gain_margin_hz: f64,
    /// Smallest phase margin over the gain crossovers (180° if none).
    pub phase_margin_deg: f64,
    /// Frequency of that crossover.
    pub crossover_hz: f64,
    /// Extra delay the loop tolerates: phase margin / crossover frequency.
    pub delay_margin_s: f64,
}

impl Margins {
    /// Gain margin in dB.
    pub fn gain_margin_db(&self) -> f64 {
        20.0 * self.gain_margin.log10()
    }
}

/// Gain and phase margins of the loop that runs: from the sampled loop's
/// frequency response ([`SampledLoop`]).
pub fn margins(d: &Design, model: &Model) -> Margins {
    SampledLoop::new(d, model).margins()
}
