//! The plant to design a law against (`mill-host linearize`): the sampled
//! loop without its law ([`PlantMap`]) as one discrete state space at the
//! control rate, input the law's demand, outputs the board's measurements,
//! with names, units and the operating point; and the continuous plant
//! (Eq. 31 linearised) beside it. python-control reads either in three
//! lines (`docs/control.md`, "Designing against the plant").

use serde::Serialize;

use shared::plant::Model;
use shared::stability::{self, N as PLANT};
use shared::Words;

use crate::design::Design;
use crate::sampled_loop::{PlantMap, MEASUREMENTS};
use crate::scenario::Scenario;

/// Version of the file's layout.
pub const FORMAT: &str = "mill-host linearize 1";

/// One signal: its name (the law file's word for a measurement), unit and meaning.
#[derive(Clone, Debug, Serialize)]
pub struct Signal {
    /// Name.
    pub name: String,
    /// SI unit.
    pub unit: &'static str,
    /// What it is.
    pub description: &'static str,
}

/// A state space, row-major matrices (`dt` 0: continuous).
#[derive(Clone, Debug, Serialize)]
#[allow(non_snake_case)]
pub struct StateSpace {
    /// A.
    pub A: Vec<Vec<f64>>,
    /// B.
    pub B: Vec<Vec<f64>>,
    /// C.
    pub C: Vec<Vec<f64>>,
    /// D.
    pub D: Vec<Vec<f64>>,
    /// Sample time (s), 0 for the continuous plant.
    pub dt: f64,
    /// The states' names.
    pub states: Vec<String>,
    /// The inputs.
    pub inputs: Vec<Signal>,
    /// The outputs.
    pub outputs: Vec<Signal>,
}

/// Where the plant is linearised.
#[derive(Clone, Debug, Serialize)]
pub struct OperatingPoint {
    /// Roll speed.
    pub roll_speed_m_s: f64,
    /// Static horizontal deflection x_c0 (Eq. 29).
    pub x_c0_m: f64,
    /// Static vertical deflection y_c0.
    pub y_c0_m: f64,
    /// Rolling force at the equilibrium.
    pub rolling_force_n: f64,
    /// Horizontal force.
    pub horizontal_force_n: f64,
    /// Vertical mode ω2 and its damping ratio.
    pub omega2_rad_s: f64,
    /// ζ2 = α2 / (2 ω2).
    pub zeta2: f64,
    /// Horizontal mode ω1.
    pub omega1_rad_s: f64,
}

/// What surrounds the plant in the discrete map.
#[derive(Clone, Debug, Serialize)]
pub struct LoopParts {
    /// Control rate.
    pub control_rate_hz: f64,
    /// Actuator kind.
    pub actuator: &'static str,
    /// Its bandwidth.
    pub actuator_bandwidth_hz: f64,
    /// The amplifier's transport delay, in control periods.
    pub delay_samples: u16,
    /// The output stage's DC rejection (0: off), part of the map.
    pub dc_reject_hz: f64,
    /// The command limit (the map is linear: the limit is left out).
    pub force_limit_n: f64,
}

/// `plant.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Linearization {
    /// [`FORMAT`].
    pub format: &'static str,
    /// The sampled loop without its law, at the control rate.
    pub discrete: StateSpace,
    /// Eq. 31 linearised, input the actuator force on the roll.
    pub continuous: StateSpace,
    /// Where.
    pub operating_point: OperatingPoint,
    /// With what.
    #[serde(rename = "loop")]
    pub parts: LoopParts,
}

fn measurements() -> Vec<Signal> {
    MEASUREMENTS
        .iter()
        .map(|s| {
            let (unit, description) = match s {
                shared::control::Signal::ProbeY => ("m", "vertical probe: roll displacement y"),
                shared::control::Signal::AccelY => ("m/s^2", "vertical chock accelerometer: ÿ"),
                shared::control::Signal::ProbeX => ("m", "horizontal probe: roll displacement x"),
                shared::control::Signal::AccelX => ("m/s^2", "horizontal chock accelerometer: ẍ"),
            };
            Signal { name: s.as_str().to_owned(), unit, description }
        })
        .collect()
}

fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows()).map(|i| m.row(i).iter().copied().collect()).collect()
}

impl Linearization {
    /// The plant of `sc` with the loop parts of `design` (its law is not
    /// part of it).
    pub fn new(sc: &Scenario, model: &Model, design: &Design) -> Self {
        let map = PlantMap::new(design, model);
        let np = map.phi.nrows();
        let demand = Signal {
            name: "demand_n".into(),
            unit: "N",
            description: "the law's force demand, into the output stage (DC rejection, then the amplifier's delay and the actuator)",
        };
        let discrete = StateSpace {
            A: rows(&map.phi),
            B: (0..np).map(|i| vec![map.gamma[i]]).collect(),
            C: rows(&map.c),
            D: vec![vec![0.0]; MEASUREMENTS.len()],
            // The exact period (the board holds it as f32).
            dt: 1.0 / sc.plant.control_rate_hz,
            states: map.states.clone(),
            inputs: vec![demand],
            outputs: measurements(),
        };
        let a = stability::state_matrix(model);
        let m = model.mill.mass_kg;
        // ÿ and ẍ are rows 3 and 1 of A; the force enters ÿ as u/m.
        let continuous = StateSpace {
            A: a.iter().map(|r| r.to_vec()).collect(),
            B: (0..PLANT).map(|i| vec![if i == 3 { 1.0 / m } else { 0.0 }]).collect(),
            C: vec![
                (0..PLANT).map(|j| f64::from(u8::from(j == 2))).collect(),
                a[3].to_vec(),
                (0..PLANT).map(|j| f64::from(u8::from(j == 0))).collect(),
                a[1].to_vec(),
            ],
            D: vec![vec![0.0], vec![1.0 / m], vec![0.0], vec![0.0]],
            dt: 0.0,
            states: map.states[..PLANT].to_vec(),
            inputs: vec![Signal {
                name: "force_n".into(),
                unit: "N",
                description: "actuator force on the roll, along +y",
            }],
            outputs: measurements(),
        };
        let st = model.gap.steady();
        let c = &model.modal;
        Self {
            format: FORMAT,
            discrete,
            continuous,
            operating_point: OperatingPoint {
                roll_speed_m_s: sc.plant.mill.roll_speed_m_s,
                x_c0_m: st.x_c0_m,
                y_c0_m: st.y_c0_m,
                rolling_force_n: st.forces.y_n,
                horizontal_force_n: st.forces.x_n,
                omega2_rad_s: c.omega2_rad_s,
                zeta2: c.alpha2_1_s / (2.0 * c.omega2_rad_s),
                omega1_rad_s: c.omega1_rad_s,
            },
            parts: LoopParts {
                control_rate_hz: sc.plant.control_rate_hz,
                actuator: design.actuator.kind.as_str(),
                actuator_bandwidth_hz: design.actuator.bandwidth_hz,
                delay_samples: design.actuator.delay_samples,
                dc_reject_hz: f64::from(design.board.law.output.dc_reject_hz),
                force_limit_n: f64::from(design.board.law.output.force_limit_n),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    /// The exported map closed by a law gives the sampled loop's poles:
    /// the file is the model the margins come from.
    #[test]
    fn the_exported_plant_closed_by_the_law_is_the_sampled_loop() {
        let sc = Scenario::load(None, &["controller.law=velocity".into()]).unwrap();
        let model = crate::sim::build_model(&sc.plant).unwrap();
        let d = crate::design::design(&sc, &model).unwrap();
        let lin = Linearization::new(&sc, &model, &d);
        let law = crate::lti::LinearLaw::of(&d.board.law.law, lin.discrete.dt).unwrap();
        let np = lin.discrete.A.len();
        let nl = law.order();
        let p = |i: usize, j: usize| lin.discrete.A[i][j];
        // Rows of C for the law's inputs (y, ÿ).
        let pick: Vec<&Vec<f64>> =
            law.inputs.iter().map(|s| &lin.discrete.C[MEASUREMENTS.iter().position(|m| m == s).unwrap()]).collect();
        let n = np + nl;
        let mut m = nalgebra::DMatrix::<f64>::zeros(n, n);
        for i in 0..np {
            for j in 0..np {
                m[(i, j)] = p(i, j);
            }
        }
        // demand = g (C_l x_l + D_l C_p s) drives B_p.
        for i in 0..np {
            let b = lin.discrete.B[i][0] * law.gain;
            for j in 0..np {
                m[(i, j)] += b * (0..pick.len()).map(|k| law.d[(0, k)] * pick[k][j]).sum::<f64>();
            }
            for j in 0..nl {
                m[(i, np + j)] += b * law.c[(0, j)];
            }
        }
        for i in 0..nl {
            for j in 0..np {
                m[(np + i, j)] = (0..pick.len()).map(|k| law.b[(i, k)] * pick[k][j]).sum();
            }
            for j in 0..nl {
                m[(np + i, np + j)] = law.a[(i, j)];
            }
        }
        let mut mine: Vec<f64> = crate::linalg::eigenvalues(m).unwrap().iter().map(|z| z.norm()).collect();
        let mut theirs: Vec<f64> = crate::sampled_loop::SampledLoop::new(&d, &model)
            .closed_loop_eigenvalues(1.0)
            .unwrap()
            .iter()
            .map(|z| z.norm())
            .collect();
        mine.sort_by(f64::total_cmp);
        theirs.sort_by(f64::total_cmp);
        assert_eq!(mine.len(), theirs.len());
        for (a, b) in mine.iter().zip(&theirs) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        assert_eq!(lin.discrete.states.len(), np);
        assert_eq!(lin.continuous.A.len(), PLANT);
    }
}
