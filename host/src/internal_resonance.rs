//! `mill-host study internal-resonance`: does horizontal forcing near ω1
//! feed the vertical mode at 3ω1 (ω2 ≈ 3ω1 at the defaults)? The
//! horizontal disturbance P1 (`disturbance.p1_n`, the vertical one off) is
//! stepped over a range, at two tunings (Ω1 = ω1, and Ω1 = ω2/3, the exact
//! 3:1), through three plants: the paper's reduced model, the reduced model
//! with the mixed terms of Eq. 27 extended (`force.mixed_terms = on`), and
//! the full slab-force model. After settling, a Hann-windowed DFT over an
//! integer number of forcing cycles gives y's harmonics at Ω1, 2Ω1 and 3Ω1,
//! x's at Ω1, and the modal energies (docs/model.md §3.9 has the finding).

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use shared::coefficients::MixedTerms;
use shared::plant::{Fidelity, Model, Plant, PlantSpec};
use shared::Axis;

use crate::output::AtomicFile;
use crate::plot::{Chart, Style};
use crate::scenario::{InputError, Scenario};
use crate::sim::{self, RunError};

/// Study name on the command line.
pub const NAME: &str = "internal-resonance";

/// Horizontal forcing levels P1, N: from well inside the linear range to
/// 4 MN, where ẋ reaches 2 m/s at resonance (the horizontal kinematic limit
/// is 2.33 m/s at the defaults).
pub const LEVELS_N: &[f64] = &[1e5, 2e5, 5e5, 1e6, 2e6, 3e6, 4e6];

/// Time to settle before measuring: the vertical mode's free transient
/// decays as e^{−α2 t/2} (α2 = 7.0 1/s), to 1e-6 in 4 s.
pub const SETTLE_S: f64 = 4.0;
/// Measured for about this long, rounded to whole forcing cycles.
pub const MEASURE_S: f64 = 1.0;

/// The vertical amplitude the paper's forced case produces, m (Figs. 11–13:
/// 0.3–0.7 mm; the lower end, docs/model.md §3.5's validity limit).
pub const REFERENCE_Y_M: f64 = 3e-4;
/// The share of [`REFERENCE_Y_M`] at which the 3ω1 content would matter.
pub const MATTERS_SHARE: f64 = 0.01;

/// One of the three plants.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// The paper's reduced model (Eq. 31).
    Reduced,
    /// The reduced model with the mixed terms (Eq. 31 extended).
    ReducedMixed,
    /// The slab forces at every stage.
    Full,
}

impl Variant {
    /// Every variant, in the order of the report.
    pub const ALL: [Variant; 3] = [Variant::Reduced, Variant::ReducedMixed, Variant::Full];

    /// CSV word.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Reduced => "reduced",
            Self::ReducedMixed => "reduced-mixed",
            Self::Full => "full",
        }
    }

    fn apply(self, spec: &mut PlantSpec) {
        let (fidelity, mixed) = match self {
            Self::Reduced => (Fidelity::Reduced, MixedTerms::Off),
            Self::ReducedMixed => (Fidelity::Reduced, MixedTerms::On),
            Self::Full => (Fidelity::Full, MixedTerms::Off),
        };
        spec.fidelity = fidelity;
        spec.mixed_terms = mixed;
    }
}

/// The harmonics and energies of one settled run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Harmonics {
    /// Amplitude of x at Ω1, m.
    pub x1_m: f64,
    /// Mean of y, m.
    pub y0_m: f64,
    /// Amplitudes of y at Ω1, 2Ω1, 3Ω1, m.
    pub y_m: [f64; 3],
    /// Time-averaged modal energy of the vertical mode over the total,
    /// ½m ẏ² + ½(k2 + b2) y² against the same of x.
    pub vertical_share: f64,
    /// The share of the total modal energy in y's 3Ω1 component.
    pub third_share: f64,
}

/// One run of the study.
#[derive(Clone, Debug)]
pub struct Point {
    /// The plant.
    pub variant: Variant,
    /// Horizontal detuning σ1 = Ω1 − ω1, rad/s.
    pub sigma1_rad_s: f64,
    /// Forcing amplitude P1, N.
    pub p1_n: f64,
    /// What was measured, or why the run stopped.
    pub result: Result<Harmonics, String>,
}

/// The whole study.
#[derive(Clone, Debug)]
pub struct InternalResonance {
    /// ω1, ω2 of the reduced model, rad/s.
    pub omega_rad_s: [f64; 2],
    /// The two detunings σ1: 0 and ω2/3 − ω1.
    pub sigmas: [f64; 2],
    /// The slab model's kinematic limits (horizontal, vertical), m/s.
    pub limit_m_s: [f64; 2],
    /// Every run.
    pub points: Vec<Point>,
}

/// Runs one plant at one detuning and level; `settle_s` then whole cycles
/// over about `measure_s`.
pub fn measure(
    sc: &Scenario,
    variant: Variant,
    sigma1_rad_s: f64,
    p1_n: f64,
    settle_s: f64,
    measure_s: f64,
) -> Result<Result<Harmonics, String>, InputError> {
    let mut spec = sc.plant;
    variant.apply(&mut spec);
    spec.disturbance.p1_n = p1_n;
    spec.disturbance.p2_n = 0.0;
    spec.disturbance.sigma1_rad_s = sigma1_rad_s;
    let mut plant = sim::build_plant(&spec)?;
    Ok(settle_and_measure(&mut plant, settle_s, measure_s))
}

fn settle_and_measure(plant: &mut Plant, settle_s: f64, measure_s: f64) -> Result<Harmonics, String> {
    let dt = plant.period_s();
    let omega = plant.drive_rad_s(Axis::Horizontal);
    let settle = (settle_s / dt).round() as u64;
    // Whole forcing cycles, then whole ticks: a Hann window takes the
    // fraction of a tick left over (its leakage between harmonics 2Ω1
    // apart is below 1e-9).
    let cycles = (measure_s * omega / (2.0 * PI)).round().max(1.0);
    let n = ((cycles * 2.0 * PI / omega) / dt).round().max(2.0) as u64;
    let step = |p: &mut Plant| p.step([0.0, 0.0]).map_err(|e| e.to_string());
    for _ in 0..settle {
        step(plant)?;
    }
    let model = *plant.model();
    let m = model.mill.mass_kg;
    let (kx, ky) = (model.mill.k1_n_m + model.coefficients.a[0], model.mill.k2_n_m + model.coefficients.b[1]);
    let mut acc_x = (0.0, 0.0);
    let mut acc_y = [(0.0, 0.0); 4];
    let (mut wsum, mut ex, mut ey) = (0.0, 0.0, 0.0);
    for j in 0..n {
        step(plant)?;
        let s = *plant.state();
        let t = plant.time_s();
        let w = 0.5 - 0.5 * (2.0 * PI * (j as f64 + 0.5) / n as f64).cos();
        wsum += w;
        let (sn, cs) = (omega * t).sin_cos();
        acc_x.0 += w * s.x_m * cs;
        acc_x.1 += w * s.x_m * sn;
        for (k, a) in acc_y.iter_mut().enumerate() {
            let (sk, ck) = (k as f64 * omega * t).sin_cos();
            a.0 += w * s.y_m * ck;
            a.1 += w * s.y_m * sk;
        }
        ex += 0.5 * (m * s.xdot_m_s * s.xdot_m_s + kx * s.x_m * s.x_m);
        ey += 0.5 * (m * s.ydot_m_s * s.ydot_m_s + ky * s.y_m * s.y_m);
    }
    let amp = |a: (f64, f64)| 2.0 * a.0.hypot(a.1) / wsum;
    let y0 = acc_y[0].0 / wsum;
    let (ex, ey) = (ex / n as f64, ey / n as f64);
    let y3 = amp(acc_y[3]);
    // The 3Ω1 component's energy, ¼(m(3Ω1)² + k_y)a², as a share of the total.
    let e3 = 0.25 * (m * 9.0 * omega * omega + ky) * y3 * y3;
    let total = ex + ey;
    let share = |e: f64| if total > 0.0 { e / total } else { 0.0 };
    Ok(Harmonics {
        x1_m: amp(acc_x),
        y0_m: y0,
        y_m: [amp(acc_y[1]), amp(acc_y[2]), y3],
        vertical_share: share(ey),
        third_share: share(e3),
    })
}

/// Runs the study on top of `sc` (its P1, P2 and σ1 are set by the study).
pub fn run(sc: &Scenario) -> Result<InternalResonance, RunError> {
    let model: Model = sim::build_model(&sc.plant)?;
    let omega = [model.modal.omega1_rad_s, model.modal.omega2_rad_s];
    let sigmas = [0.0, omega[1] / 3.0 - omega[0]];
    let limit_m_s = [model.gap.kinematic_limit_m_s(Axis::Horizontal), model.gap.kinematic_limit_m_s(Axis::Vertical)];
    // Build every plant once up front: a bad scenario is one error, not 42.
    for v in Variant::ALL {
        let mut spec = sc.plant;
        v.apply(&mut spec);
        spec.disturbance.p1_n = LEVELS_N[0];
        sim::build_plant(&spec)?;
    }
    let _active = crate::stop::Active::start();
    let jobs: Vec<(Variant, f64, f64)> = Variant::ALL
        .iter()
        .flat_map(|&v| sigmas.iter().flat_map(move |&s| LEVELS_N.iter().map(move |&p| (v, s, p))))
        .collect();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(jobs.len()).max(1);
    let chunks: Vec<&[(Variant, f64, f64)]> = jobs.chunks(jobs.len().div_ceil(threads)).collect();
    let results: Vec<Result<Vec<Point>, RunError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = chunks
            .iter()
            .map(|chunk| {
                scope.spawn(move || {
                    chunk
                        .iter()
                        .map(|&(variant, sigma1_rad_s, p1_n)| {
                            if crate::stop::INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed) {
                                return Err(RunError::Interrupted { t_s: 0.0, partial: None });
                            }
                            let result = measure(sc, variant, sigma1_rad_s, p1_n, SETTLE_S, MEASURE_S)?;
                            Ok(Point { variant, sigma1_rad_s, p1_n, result })
                        })
                        .collect::<Result<Vec<_>, RunError>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Err(RunError::Io("study thread panicked".into()))))
            .collect()
    });
    let mut points = Vec::with_capacity(jobs.len());
    for r in results {
        points.extend(r?);
    }
    Ok(InternalResonance { omega_rad_s: omega, sigmas, limit_m_s, points })
}

impl InternalResonance {
    fn find(&self, v: Variant, sigma: f64, p1: f64) -> Option<&Harmonics> {
        self.points
            .iter()
            .find(|p| p.variant == v && p.sigma1_rad_s == sigma && p.p1_n == p1)
            .and_then(|p| p.result.as_ref().ok())
    }

    /// Whether a run's motion lies below the slab kinematics' limits: ẋ's
    /// and ẏ's amplitudes (the harmonics' sum) below the limit velocities.
    fn valid(&self, p: &Point, h: &Harmonics) -> bool {
        let w = self.omega_rad_s[0] + p.sigma1_rad_s;
        let ydot: f64 = h.y_m.iter().enumerate().map(|(k, a)| (k + 1) as f64 * w * a).sum();
        w * h.x1_m < self.limit_m_s[0] && ydot < self.limit_m_s[1]
    }

    /// `model,sigma1_rad_s,p1_n,x_amplitude_m,y_mean_m,y_1_m,y_2_m,y_3_m,
    /// vertical_energy_share,third_energy_share,valid`; a run that stopped
    /// has no row (the report names it).
    pub fn csv(&self) -> String {
        let mut out = String::from(
            "model,sigma1_rad_s,p1_n,x_amplitude_m,y_mean_m,y_1_m,y_2_m,y_3_m,vertical_energy_share,third_energy_share,valid\n",
        );
        for p in &self.points {
            if let Ok(h) = &p.result {
                let _ = writeln!(
                    out,
                    "{},{:?},{:e},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{}",
                    p.variant.as_str(),
                    p.sigma1_rad_s,
                    p.p1_n,
                    h.x1_m,
                    h.y0_m,
                    h.y_m[0],
                    h.y_m[1],
                    h.y_m[2],
                    h.vertical_share,
                    h.third_share,
                    self.valid(p, h)
                );
            }
        }
        out
    }

    /// log10 of y's 3Ω1 amplitude against log10 P1, one colour a plant, the
    /// 3:1 tuning as dots and lines, Ω1 = ω1 as triangles; the level that
    /// would matter dashed.
    pub fn chart(&self) -> Chart {
        let mut c = Chart::new(
            "3:1 internal resonance: y at 3Ω1 under horizontal forcing",
            "log10 horizontal forcing P1 (N)",
            "log10 amplitude of y at 3Ω1 (m)",
        );
        for (i, v) in Variant::ALL.iter().enumerate() {
            for (j, &sigma) in self.sigmas.iter().enumerate() {
                let pts: Vec<(f64, f64)> = LEVELS_N
                    .iter()
                    .filter_map(|&p| self.find(*v, sigma, p).map(|h| (p.log10(), h.y_m[2].log10())))
                    .collect();
                let tuning =
                    if j == 0 { "Ω1 = ω1".to_string() } else { format!("Ω1 = ω2/3 (σ1 = {sigma:.2} rad/s)") };
                let style = if j == 0 { Style::Up } else { Style::Line };
                c.add(&format!("{}, {tuning}", v.as_str()), style, i, pts);
            }
        }
        let (lo, hi) = (LEVELS_N[0].log10(), LEVELS_N[LEVELS_N.len() - 1].log10());
        let level = (MATTERS_SHARE * REFERENCE_Y_M).log10();
        c.add(
            "1 % of 0.3 mm (the paper's forced amplitude, the slab kinematics' limit)",
            Style::Dashed,
            5,
            vec![(lo, level), (hi, level)],
        );
        c
    }

    /// The P1 at which y's 3Ω1 content of `v` at the 3:1 tuning would reach
    /// `target_m`, from its largest valid run by the cubic law (y3 ∝ P1³),
    /// with the run it extrapolates from: (P1 needed, P1 of the run, its y
    /// at 3Ω1, its ẋ amplitude Ω1·x).
    pub fn extrapolate(&self, v: Variant, target_m: f64) -> Option<(f64, f64, f64, f64)> {
        let sigma = self.sigmas[1];
        let (p, h) = self
            .points
            .iter()
            .filter(|p| p.variant == v && p.sigma1_rad_s == sigma)
            .filter_map(|p| p.result.as_ref().ok().filter(|h| self.valid(p, h)).map(|h| (p.p1_n, *h)))
            .rfind(|(_, h)| h.y_m[2] > 0.0)?;
        let xdot = (self.omega_rad_s[0] + sigma) * h.x1_m;
        Some((p * (target_m / h.y_m[2]).cbrt(), p, h.y_m[2], xdot))
    }

    /// The terminal report: a row per run, the agreement and the verdict.
    pub fn report(&self) -> String {
        let [w1, w2] = self.omega_rad_s;
        let mut out = format!(
            "study {NAME}: horizontal forcing P1 near ω1 = {w1:.2} rad/s, ω2 = {w2:.2} rad/s (ω2/ω1 = {:.4}); y's content at 3Ω1\n",
            w2 / w1
        );
        let _ = writeln!(
            out,
            "  {:<14} {:>9} {:>9} {:>11} {:>11} {:>11} {:>11} {:>11} {:>10}",
            "model", "σ1", "P1 (N)", "x (mm)", "y@Ω1 (m)", "y@2Ω1 (m)", "y@3Ω1 (m)", "E_y share", "valid"
        );
        for p in &self.points {
            match &p.result {
                Ok(h) => {
                    let _ = writeln!(
                        out,
                        "  {:<14} {:>9.3} {:>9.1e} {:>11.4} {:>11.3e} {:>11.3e} {:>11.3e} {:>11.2e} {:>10}",
                        p.variant.as_str(),
                        p.sigma1_rad_s,
                        p.p1_n,
                        1e3 * h.x1_m,
                        h.y_m[0],
                        h.y_m[1],
                        h.y_m[2],
                        h.vertical_share,
                        self.valid(p, h)
                    );
                }
                Err(e) => {
                    let _ = writeln!(
                        out,
                        "  {:<14} {:>9.3} {:>9.1e} stopped: {e}",
                        p.variant.as_str(),
                        p.sigma1_rad_s,
                        p.p1_n
                    );
                }
            }
        }
        // Agreement of the reduced model with the terms against the full one.
        let sigma = self.sigmas[1];
        let ratios: Vec<String> = LEVELS_N
            .iter()
            .filter_map(|&p| {
                let (r, f) = (self.find(Variant::ReducedMixed, sigma, p)?, self.find(Variant::Full, sigma, p)?);
                Some(format!("{:.1e} N: {:+.2} %", p, 100.0 * (r.y_m[2] / f.y_m[2] - 1.0)))
            })
            .collect();
        let _ = writeln!(out, "  reduced-mixed against full, y at 3Ω1 (3:1 tuning): {}", ratios.join(", "));
        let target = MATTERS_SHARE * REFERENCE_Y_M;
        if let Some((p_star, p_from, y_from, xdot_from)) = self.extrapolate(Variant::Full, target) {
            // x is linear (Q_x does not move), so ẋ scales with P1.
            let xdot = xdot_from * p_star / p_from;
            let limit = self.limit_m_s[0];
            // At the horizontal limit itself, by the same law.
            let at_limit = y_from * (limit / xdot_from).powi(3);
            let verdict = if xdot >= limit {
                format!("beyond the slab kinematics' horizontal limit of {limit:.2} m/s: the 3:1 internal resonance does not matter in this model")
            } else {
                format!("inside the slab kinematics' horizontal limit of {limit:.2} m/s: the 3:1 internal resonance matters from there on")
            };
            let _ = writeln!(
                out,
                "  verdict: y at 3Ω1 is {y_from:.2e} m at P1 = {p_from:.1e} N (full model, 3:1 tuning); by the cubic law it reaches 1 % of 0.3 mm ({target:.0e} m) at P1 ≈ {p_star:.2e} N, i.e. a roll velocity ẋ ≈ {xdot:.2} m/s, {verdict}; at the limit itself it would be {at_limit:.2e} m ({:.2} % of 0.3 mm) (docs/model.md §3.9)",
                100.0 * at_limit / REFERENCE_Y_M
            );
        }
        out
    }

    /// Writes `internal-resonance.csv` and `.svg` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<[PathBuf; 2], RunError> {
        let io = |p: &Path, e: std::io::Error| RunError::Io(format!("cannot write {}: {e}", p.display()));
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let csv = dir.join(format!("{NAME}.csv"));
        let svg = dir.join(format!("{NAME}.svg"));
        AtomicFile::write_all(&csv, &self.csv()).map_err(|e| io(&csv, e))?;
        self.chart().write(&svg).map_err(|e| io(&svg, e))?;
        Ok([csv, svg])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reduced model with the mixed terms against the full model at one
    /// forcing level, the exact 3:1 tuning, P1 = 1e6 N (ẋ ≈ 0.47 m/s): y's
    /// 3Ω1 content within 1.5 % (measured −0.63 %, docs/model.md §3.9); the
    /// paper's reduced model has none of it (below 1e-6 of the full's), and
    /// x is the same in all three (the horizontal force does not move).
    #[test]
    fn reduced_with_the_mixed_terms_agrees_with_the_full_model_at_3_to_1() {
        let sc = Scenario::load(None, &[]).unwrap();
        let model = sim::build_model(&sc.plant).unwrap();
        let sigma = model.modal.omega2_rad_s / 3.0 - model.modal.omega1_rad_s;
        let at = |v| measure(&sc, v, sigma, 1e6, SETTLE_S, MEASURE_S).unwrap().unwrap();
        let (reduced, mixed, full) = (at(Variant::Reduced), at(Variant::ReducedMixed), at(Variant::Full));
        let rel = mixed.y_m[2] / full.y_m[2] - 1.0;
        assert!(rel.abs() < 0.015, "y at 3Ω1: reduced-mixed {:e}, full {:e}", mixed.y_m[2], full.y_m[2]);
        assert!(full.y_m[2] > 1e-9, "{full:?}");
        assert!(reduced.y_m[2] < 1e-6 * full.y_m[2], "{reduced:?}");
        for h in [&reduced, &mixed] {
            assert!((h.x1_m / full.x1_m - 1.0).abs() < 1e-6, "{h:?} vs {full:?}");
        }
        // The 2Ω1 content comes from the quadratic terms alone.
        assert!((mixed.y_m[1] / full.y_m[1] - 1.0).abs() < 0.02, "{mixed:?} vs {full:?}");
    }
}
