//! A law on one stand of a two-stand train: the board's sampled loop
//! (`crate::sampled_loop`, exact per tick) around the train's A0, closed
//! through the span's transport delay (docs/model.md §3.11.2).
//!
//! A root λ of the loop makes every signal e^{λt} times a function of the
//! tick's phase; the delayed thickness w(t) = C x(t − T) is smooth (y is C¹
//! across the force's steps), so over tick k it is e^{−λT} e^{λτ} C x_k,
//! τ ∈ [0, h]. It drives the plant through B (∫₀ʰ e^{A0(h−τ)} e^{λτ} dτ B =
//! (μI − e^{A0h})(λI − A0)⁻¹ B, μ = e^{λh}) and the accelerometers'
//! samples through B's rows of ÿ and ẍ, the law closed on them. The
//! perturbation is rank one along C, so the determinant factors as (L1)
//! does:
//!
//! ```text
//! 1 − e^{−λT} G_h(λ) = 0,   G_h(λ) = C (μI − Φ_cl)⁻¹ [Γ_w(λ) + R D_w]       (L5)
//! ```
//!
//! Φ_cl the closed loop per tick, Γ_w the exponential input's hold above, R
//! the closed loop's response to its samples, D_w = (0, B_ÿ, 0, B_ẍ) of the
//! controlled stand. Without a law, G_h ≡ G of (L1) exactly (test
//! `without_a_law_the_sampled_gain_is_the_continuous_one`).

use nalgebra::{Complex, DMatrix, DVector, RowDVector};

use shared::control::LawKind;
use shared::train::STAND_STATES;
use shared::Words;

use crate::dde::DelaySystem;
use crate::design::Design;
use crate::sampled_loop::{PlantMap, SampledLoop, MEASUREMENTS};
use crate::scenario::{InputError, Scenario};

use super::long_delay::{self, DelayLoop};

/// The sampled loop of a law on one stand of a train with one span, and
/// what (L5) needs of it.
pub struct SampledTrain {
    a0: DMatrix<Complex<f64>>,
    phi_plant: DMatrix<Complex<f64>>,
    phi: DMatrix<Complex<f64>>,
    b: DVector<Complex<f64>>,
    c: RowDVector<Complex<f64>>,
    /// R D_w: the closed loop's next state per unit of w at the samples.
    samples: DVector<Complex<f64>>,
    /// The law's demand per state, and per unit of w at the samples.
    demand: (RowDVector<Complex<f64>>, Complex<f64>),
    period_s: f64,
    delay_s: f64,
}

fn complex(m: &DMatrix<f64>) -> DMatrix<Complex<f64>> {
    m.map(|v| Complex::new(v, 0.0))
}

impl SampledTrain {
    /// `design`'s loop on the stand whose states start at `stand` (of
    /// mass `mass_kg`), around `sys` (one delayed output), `states` naming
    /// A0's.
    pub fn new(design: &Design, sys: &DelaySystem, stand: usize, mass_kg: f64, states: Vec<String>) -> Option<Self> {
        let [d] = sys.delayed.as_slice() else { return None };
        let plant = sys.a0.nrows();
        let map = PlantMap::around(design, &sys.a0, states, stand, mass_kg);
        let phi_plant = map.phi.view((0, 0), (plant, plant)).into_owned();
        let lp = SampledLoop::around(design, map);
        let phi = lp.closed();
        let b: DVector<f64> = d.input.column(0).into_owned();
        // D_w: w reaches the accelerometers' samples through B's rows.
        let reach = DVector::from_fn(MEASUREMENTS.len(), |j, _| match j {
            1 => b[stand + 3],
            3 => b[stand + 1],
            _ => 0.0,
        });
        let samples = lp.sample_response() * &reach;
        let (demand_row, demand_samples) = lp.demand();
        let demand = (demand_row.map(|v| Complex::new(v, 0.0)), Complex::new((demand_samples * &reach)[0], 0.0));
        let mut c = RowDVector::zeros(phi.nrows());
        c.columns_mut(0, plant).copy_from(&d.output.row(0));
        Some(Self {
            a0: complex(&sys.a0),
            phi_plant: complex(&phi_plant),
            phi: complex(&phi),
            b: b.map(|v| Complex::new(v, 0.0)),
            c: c.map(|v| Complex::new(v, 0.0)),
            samples: samples.map(|v| Complex::new(v, 0.0)),
            demand,
            period_s: lp.period_s(),
            delay_s: d.delay_s,
        })
    }

    /// G_h(s) of (L5).
    fn value(&self, s: Complex<f64>) -> Option<Complex<f64>> {
        let g = (&self.c * self.state(s)?)[0];
        (g.re.is_finite() && g.im.is_finite()).then_some(g)
    }

    /// The law's demand at a tick of the solution at a root `s` whose
    /// delayed output is 1 then (the scale of [`DelayLoop::mode`]).
    pub fn demand(&self, s: Complex<f64>) -> Option<Complex<f64>> {
        Some((&self.demand.0 * self.state(s)?)[0] + self.demand.1)
    }

    /// The loop's state per tick (plant and board) driven by a unit delayed
    /// output: (μI − Φ_cl)⁻¹ [Γ_w(s) + R D_w] of (L5).
    fn state(&self, s: Complex<f64>) -> Option<DVector<Complex<f64>>> {
        let (plant, n) = (self.a0.nrows(), self.phi.nrows());
        let mu = (s * self.period_s).exp();
        let mut m = -self.a0.clone();
        for i in 0..plant {
            m[(i, i)] += s;
        }
        let x = m.lu().solve(&self.b)?;
        let hold = x.map(|v| v * mu) - &self.phi_plant * &x;
        let mut u = self.samples.clone();
        for i in 0..plant {
            u[i] += hold[i];
        }
        let mut m = -self.phi.clone();
        for i in 0..n {
            m[(i, i)] += mu;
        }
        m.lu().solve(&u)
    }
}

impl DelayLoop for SampledTrain {
    fn delay_s(&self) -> f64 {
        self.delay_s
    }

    /// G_h and its derivative by central differences (G_h is analytic off
    /// its poles; a step of 1e-6 |s| leaves about 1e-8 of G′ near the modes,
    /// which Newton's convergence does not notice).
    fn gain(&self, s: Complex<f64>) -> Option<(Complex<f64>, Complex<f64>)> {
        let h = 1e-6 * s.norm().max(1.0);
        let g = self.value(s)?;
        let (p, m) = (self.value(s + h)?, self.value(s - h)?);
        Some((g, (p - m) / (2.0 * h)))
    }

    /// The closed loop's modes ln μ / h, μ its eigenvalues per tick (the
    /// delay lines' zeros left out).
    fn poles(&self) -> Vec<Complex<f64>> {
        let real = self.phi.map(|v| v.re);
        crate::linalg::eigenvalues(real)
            .unwrap_or_default()
            .into_iter()
            .filter(|mu| mu.im >= 0.0 && mu.norm() > 0.0)
            .map(|mu| mu.ln() / self.period_s)
            .collect()
    }

    /// The plant's part of `Self::state` (the board's own states start
    /// at rest in a time domain).
    fn mode(&self, s: Complex<f64>) -> Option<DVector<Complex<f64>>> {
        Some(self.state(s)?.rows(0, self.a0.nrows()).into_owned())
    }
}

/// The board on a stand of a train: its design, made once at the
/// scenario's operating point and held over the study's speeds (as a
/// single stand's study does).
pub struct Board {
    /// The stand (0 = F1).
    pub stand: usize,
    design: Design,
}

/// The rightmost root of (L5) at one speed, the loop's largest |G_h| and
/// the asymptote ln|G_h|/T; or why not.
pub type ControlledRoot = Result<(Complex<f64>, f64, f64), String>;

/// The controlled train over the study's speeds.
#[derive(Clone, Debug)]
pub struct Controlled {
    /// The stand the board sits on (0 = F1).
    pub stand: usize,
    /// The law's name.
    pub law: &'static str,
    /// Per speed: the rightmost root of (L5) with the loop's largest |G_h|
    /// and the asymptote ln|G_h|/T, or why not.
    pub points: Vec<(f64, ControlledRoot)>,
    /// Where its growth changes sign: (speed, stable below, Hz).
    pub critical: Vec<(f64, bool, f64)>,
    /// The controlled train's own time domain (`super::in_loop`) at the
    /// grid points beside each critical speed, or at the fastest speed
    /// when there is none: (speed, predicted, measured).
    pub confirmation: Vec<(f64, f64, Result<f64, String>)>,
}

impl Board {
    /// The scenario's board, if it has a law; refused on more than two
    /// stands or on a stand the train has not.
    pub fn of(sc: &Scenario) -> Result<Option<Self>, InputError> {
        let n = sc.plant.strip.stands;
        if sc.controller.law == LawKind::Off {
            return Ok(None);
        }
        if n != 2 {
            return Err(InputError(format!(
                "mill.stands = {n} with controller.law = {}: a law on a train is analysed on two stands (one span's loop equation, docs/model.md §3.11.2); set mill.stands = 2 or controller.law = off",
                sc.controller.law.as_str()
            )));
        }
        let stand = match sc.controller.stand {
            0 => n,
            s if s <= n => s,
            s => {
                return Err(InputError(format!(
                    "controller.stand = {s}: the train has {n} stands; allowed: 0 (the last) or 1..={n}"
                )))
            }
        } as usize
            - 1;
        let train = super::build(sc)?;
        let design = crate::design::design(sc, train.stands()[stand].model())?;
        Ok(Some(Self { stand, design }))
    }

    /// The sampled loop at `sc`'s speed and the train's band.
    fn sampled(&self, sc: &Scenario) -> Result<(SampledTrain, f64), String> {
        let train = super::build(sc).map_err(|e| e.0)?;
        let sys = super::delay_system(&train).map_err(|e| e.0)?;
        let names = (0..sys.a0.nrows()).map(|i| super::linear_name(train.stands().len(), i)).collect();
        let mass = train.stands()[self.stand].model().mill.mass_kg;
        let lp = SampledTrain::new(&self.design, &sys, STAND_STATES * self.stand, mass, names)
            .ok_or("the train has no span to close the loop through")?;
        Ok((lp, super::band_rad_s(&train)))
    }

    /// The loop at one speed of the study: (L5)'s rightmost root, its
    /// largest |G_h| and asymptote.
    fn at(&self, sc: &Scenario) -> ControlledRoot {
        let (lp, band) = self.sampled(sc)?;
        let l = long_delay::analyse_loop(&lp, band).map_err(|e| format!("train roots: {e}"))?;
        Ok((l.root.value, l.peaks[0].gain.norm(), l.asymptote_1_s))
    }

    /// The controlled train over the last stand's roll speeds, and its own
    /// time domain beside each critical speed.
    pub fn study(&self, sc: &Scenario, speeds: &[f64]) -> Result<Controlled, InputError> {
        let at = |v: f64| super::at_speed(sc, v);
        let points: Vec<_> = speeds.iter().map(|&v| (v, self.at(&at(v)))).collect();
        let roots: Vec<_> = points.iter().map(|(v, r)| (*v, r.as_ref().ok().map(|r| r.0))).collect();
        let (critical, beside) = super::crossings(&roots);
        let confirmation = beside
            .into_iter()
            .filter_map(|i| {
                let (v, root) = (points[i].0, points[i].1.as_ref().ok()?.0);
                let sc = at(v);
                let measured = self
                    .sampled(&sc)
                    .and_then(|(lp, _)| super::in_loop::measured_growth(&sc, &self.design, self.stand, &lp, root));
                Some((v, root.re, measured))
            })
            .collect();
        Ok(Controlled { stand: self.stand, law: sc.controller.law.as_str(), points, critical, confirmation })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(speed: f64, law: &str) -> Scenario {
        let sets = ["strip.tension_model=spans", "sim.model=full", "mill.stands=2"];
        let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        sets.push(format!("mill.roll_speed_m_s={speed}"));
        sets.push(format!("controller.law={law}"));
        Scenario::load(None, &sets).unwrap()
    }

    /// (L5) without a law is (L1): the hold of the exponential input
    /// cancels the plant's own map, (μI − e^{A0h})⁻¹(μI − e^{A0h}) = I.
    #[test]
    fn without_a_law_the_sampled_gain_is_the_continuous_one() {
        let sc = pair(3.0, "off");
        let train = super::super::build(&sc).unwrap();
        let sys = super::super::delay_system(&train).unwrap();
        let design = crate::design::design(&sc, train.stands()[1].model()).unwrap();
        let names = (0..sys.a0.nrows()).map(|i| super::super::linear_name(2, i)).collect();
        let mass = train.stands()[1].model().mill.mass_kg;
        let lp = SampledTrain::new(&design, &sys, STAND_STATES, mass, names).unwrap();
        let continuous = long_delay::Continuous(&sys);
        for s in
            [Complex::new(0.0, 1157.5), Complex::new(0.3, 1142.0), Complex::new(-1.0, 370.0), Complex::new(0.1, 5.0)]
        {
            let (a, b) = (lp.gain(s).unwrap(), continuous.gain(s).unwrap());
            assert!((a.0 - b.0).norm() < 1e-9 * b.0.norm(), "at {s}: {a:?} vs {b:?}");
            assert!((a.1 - b.1).norm() < 1e-5 * b.1.norm(), "at {s}: {a:?} vs {b:?}");
        }
    }

    /// The delayed law on F2 moves the pair's critical speed to 16.3 m/s,
    /// and the controlled train's own time domain (the board's firmware in
    /// process) agrees with (L5)'s root within 1 % on both sides of it.
    #[test]
    #[ignore = "long: two controlled runs of the train and three speeds' analyses, about 10 s"]
    fn a_law_on_f2_is_confirmed_by_its_own_time_domain_on_both_sides_of_its_critical_speed() {
        let c = super::super::study(&pair(16.0, "delayed-displacement"), &[16.0, 18.0]).unwrap();
        let c = c.controlled.unwrap();
        let [(v, below, f)] = c.critical[..] else { panic!("{c:?}") };
        assert!(below && (16.0..18.0).contains(&v) && (150.0..250.0).contains(&f), "{c:?}");
        assert_eq!(c.confirmation.len(), 2, "{c:?}");
        for (v, predicted, measured) in &c.confirmation {
            let m = *measured.as_ref().unwrap();
            assert!((m - predicted).abs() < 0.01 * predicted.abs(), "{v} m/s: {m} vs {predicted}");
        }
    }

    /// A law on a stand of more than two, or on a stand the train has not,
    /// is refused before any work, naming what is allowed.
    #[test]
    fn a_board_on_a_train_is_refused_where_it_cannot_be_analysed() {
        let mut sc = pair(3.0, "velocity");
        sc.controller.stand = 3;
        let e = Board::of(&sc).err().unwrap().0;
        assert!(e.contains("controller.stand = 3") && e.contains("1..=2"), "{e}");
        sc.controller.stand = 1;
        sc.plant.strip.stands = 3;
        let e = Board::of(&sc).err().unwrap().0;
        assert!(e.contains("mill.stands = 3") && e.contains("two stands"), "{e}");
        assert!(Board::of(&pair(3.0, "off")).unwrap().is_none());
        // One stand: any command with a board refuses a stand it has not.
        let mut one = Scenario::load(None, &["controller.law=velocity".into()]).unwrap();
        one.controller.stand = 2;
        let model = crate::sim::build_model(&one.plant).unwrap();
        let e = crate::design::design(&one, &model).err().unwrap().0;
        assert!(e.contains("controller.stand = 2") && e.contains("1..=1"), "{e}");
    }
}
