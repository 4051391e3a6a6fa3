//! The paper's parameter studies (Figs. 8–16) as commands: for each value of
//! one parameter, the analytic amplitude–frequency curve (Eq. 43, every real
//! root with its stability) and the time-domain sweeps up and down, written
//! as `NAME.csv` and `NAME.svg`, and the paper's claims about the figure
//! checked against both.
//!
//! Values: the paper's where its text gives them (b7), otherwise a range
//! around the default that `docs/model.md` §3.4 documents. The vertical
//! studies whose figures show the jump run with the paper's b7 = 1.87e16
//! (the derived b7 gives none, §3.3).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use shared::{Axis, Words};

use crate::output::AtomicFile;
use crate::plot::{Chart, Style};
use crate::scenario::{InputError, Scenario};
use crate::sim::{self, Direction, RunError, SweepPoint, Validity};

/// What the paper says about a figure, in a form that can be checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Claim {
    /// The peak amplitude falls as the value rises.
    PeakFalls,
    /// The peak amplitude rises with the value.
    PeakRises,
    /// The peak changes with the value (by more than 5 % end to end).
    PeakChanges,
    /// The jump (the width of the three-root interval) grows with the value.
    JumpGrows,
    /// The jump shrinks (is curbed) as the value rises.
    JumpShrinks,
    /// A jump for exactly these series.
    JumpFor(&'static [bool]),
    /// No series jumps.
    NoJump,
}

/// One study.
#[derive(Clone, Copy, Debug)]
pub struct Study {
    /// Command-line name.
    pub name: &'static str,
    /// The paper's figure.
    pub figure: u8,
    /// The axis driven and swept.
    pub axis: Axis,
    /// The scenario key varied.
    pub key: &'static str,
    /// Its values, one series each.
    pub values: &'static [f64],
    /// Settings of every series (on top of the scenario).
    pub base: &'static [&'static str],
    /// Detuning range, rad/s.
    pub sigma: (f64, f64),
    /// The paper's claims, with where it makes them.
    pub claims: &'static [(Claim, &'static str)],
}

const JUMP_B7: &[&str] = &["force.b7=1.87e16"];
const HORIZONTAL: &[&str] = &["disturbance.p1_n=5e5", "disturbance.p2_n=0"];

/// The studies, in the paper's order.
#[rustfmt::skip]
pub const STUDIES: &[Study] = &[
    Study { name: "contact-ratio", figure: 8, axis: Axis::Vertical, key: "lubrication.contact_ratio", values: &[0.3, 0.5, 0.8], base: JUMP_B7, sigma: (-10.0, 40.0),
        claims: &[(Claim::PeakFalls, "Fig. 8 text: as λ increases the amplitude decreases"),
                  (Claim::JumpGrows, "Fig. 8 text: as λ increases the jump is more obvious"),
                  (Claim::JumpShrinks, "conclusion 3: more hydrodynamic lubrication (smaller λ), stronger jump")] },
    Study { name: "b2", figure: 9, axis: Axis::Vertical, key: "force.b2", values: &[1e9, 3.52e9, 1e10], base: JUMP_B7, sigma: (-10.0, 40.0),
        claims: &[(Claim::PeakFalls, "Figs. 9–10 text: the amplitude decreases as b2 increases"),
                  (Claim::JumpShrinks, "Figs. 9–10 text: the jump is curbed as b2 increases")] },
    Study { name: "b4", figure: 10, axis: Axis::Vertical, key: "force.b4", values: &[1.43e5, 5e5, 1e6], base: JUMP_B7, sigma: (-10.0, 40.0),
        claims: &[(Claim::PeakFalls, "Figs. 9–10 text: the amplitude decreases as b4 increases"),
                  (Claim::JumpShrinks, "Figs. 9–10 text: the jump is curbed as b4 increases")] },
    Study { name: "b7", figure: 11, axis: Axis::Vertical, key: "force.b7", values: &[-1.87e16, 1.87e14, 1.87e16], base: &[], sigma: (-30.0, 30.0),
        claims: &[(Claim::JumpFor(&[true, false, true]), "Fig. 11, conclusion 2: b7 causes the jump")] },
    Study { name: "c2", figure: 12, axis: Axis::Vertical, key: "mill.c2_n_s_m", values: &[4e5, 8.65e5, 1.5e6], base: &[], sigma: (-20.0, 20.0),
        claims: &[(Claim::PeakFalls, "Fig. 12, conclusion 2: the amplitude decreases as c2 increases")] },
    Study { name: "f2", figure: 13, axis: Axis::Vertical, key: "disturbance.p2_n", values: &[3e5, 7.7e5, 1.2e6], base: &[], sigma: (-20.0, 20.0),
        claims: &[(Claim::PeakRises, "Fig. 13, conclusion 2: a larger F2 raises the amplitude")] },
    Study { name: "f1", figure: 14, axis: Axis::Horizontal, key: "disturbance.p1_n", values: &[2.5e5, 5e5, 1e6], base: &["disturbance.p2_n=0"], sigma: (-20.0, 20.0),
        claims: &[(Claim::PeakRises, "Fig. 14: a larger F1 raises the amplitude"),
                  (Claim::NoJump, "Figs. 14–16, conclusion 2: no jump in the horizontal direction")] },
    Study { name: "a1", figure: 15, axis: Axis::Horizontal, key: "force.a1", values: &[0.0, 2.5e9, 5e9], base: HORIZONTAL, sigma: (-20.0, 20.0),
        claims: &[(Claim::PeakChanges, "Figs. 14–16: the parameter affects the amplitude"),
                  (Claim::NoJump, "Figs. 14–16, conclusion 2: no jump in the horizontal direction")] },
    Study { name: "a3", figure: 16, axis: Axis::Horizontal, key: "force.a3", values: &[1e5, 5e5, 1e6], base: HORIZONTAL, sigma: (-20.0, 20.0),
        claims: &[(Claim::PeakChanges, "Figs. 14–16: the parameter affects the amplitude"),
                  (Claim::NoJump, "Figs. 14–16, conclusion 2: no jump in the horizontal direction")] },
];

/// What this model says about a study beyond the claims' verdicts: the
/// mechanism behind them, where the study's own setting decides it.
pub fn finding(study: &Study) -> Option<&'static str> {
    match study.name {
        "contact-ratio" => Some(
            "this study holds b7 at 1.87e16 for every λ, so the three-root interval widens with λ because \
             α2 = (c2 + b4)/m1 falls (the fluid shear is the only source of b4: 2.30e5, 1.43e5, 5.5e4 N·s/m at \
             λ = 0.3, 0.5, 0.8), not because b7 grows; for the same reason the peak F/(α2 ω2) RISES with λ \
             (0.625, 0.677, 0.738 mm), which contradicts both Fig. 8's text (the amplitude decreases as λ \
             increases) and conclusion 3 (more hydrodynamic lubrication, stronger jump); docs/model.md §3.4",
        ),
        _ => None,
    }
}

/// The study named `name`.
pub fn find(name: &str) -> Result<&'static Study, InputError> {
    STUDIES.iter().find(|s| s.name == name).ok_or_else(|| {
        let names: Vec<&str> = STUDIES.iter().map(|s| s.name).collect();
        InputError(format!(
            "study {name:?}: must be one of {}, stability, hopf, internal-resonance (or all)",
            names.join(", ")
        ))
    })
}

/// Points of the analytic curve per series.
const ANALYTIC_POINTS: usize = 801;

/// One series of a study: its value and what was found.
#[derive(Clone, Debug)]
pub struct SeriesResult {
    /// The parameter's value.
    pub value: f64,
    /// Legend label, `key = value`.
    pub label: String,
    /// (σ, amplitude, stable) of every real root.
    pub analytic: Vec<(f64, f64, bool)>,
    /// Peak of the analytic curve (σ, amplitude).
    pub peak: Option<(f64, f64)>,
    /// Saddle-nodes of the analytic curve (σ), when it has three roots somewhere.
    pub jump: Option<(f64, f64)>,
    /// The time-domain sweeps.
    pub sweep: Vec<SweepPoint>,
    /// Largest |up − down| over the sweep's detunings, as a share of the peak.
    pub hysteresis: f64,
    /// The slab model's kinematic limit of this series.
    pub validity: Validity,
}

impl SeriesResult {
    /// Width of the three-root interval, rad/s (0 without a jump).
    pub fn jump_width(&self) -> f64 {
        self.jump.map_or(0.0, |(a, b)| (b - a).abs())
    }
}

/// A verdict on one claim.
#[derive(Clone, Debug)]
pub struct Verdict {
    /// The claim.
    pub claim: Claim,
    /// Where the paper makes it.
    pub source: &'static str,
    /// Whether the analytic curves support it.
    pub supported: bool,
    /// Whether the time-domain sweeps agree with the analytic jumps.
    pub sweeps_agree: bool,
    /// The figures behind the verdict.
    pub detail: String,
}

/// What a study found.
#[derive(Clone, Debug)]
pub struct StudyResult {
    /// The study.
    pub study: &'static Study,
    /// One per value.
    pub series: Vec<SeriesResult>,
    /// One per claim.
    pub verdicts: Vec<Verdict>,
}

/// Hysteresis above this share of the peak is a jump seen in the time domain.
const HYSTERESIS_JUMP: f64 = 0.1;

fn monotone(v: &[f64], rising: bool) -> bool {
    v.windows(2).all(|w| if rising { w[1] >= w[0] } else { w[1] <= w[0] }) && v.first() != v.last()
}

fn judge(claim: Claim, series: &[SeriesResult]) -> (bool, String) {
    let peaks: Vec<f64> = series.iter().map(|s| s.peak.map_or(0.0, |p| p.1)).collect();
    let widths: Vec<f64> = series.iter().map(SeriesResult::jump_width).collect();
    let jumps: Vec<bool> = series.iter().map(|s| s.jump.is_some()).collect();
    let mm = |v: &[f64]| v.iter().map(|p| format!("{:.3}", p * 1e3)).collect::<Vec<_>>().join(", ");
    let peak_text = format!("peaks {} mm", mm(&peaks));
    let width_text =
        format!("three-root widths {} rad/s", widths.iter().map(|w| format!("{w:.2}")).collect::<Vec<_>>().join(", "));
    match claim {
        Claim::PeakFalls => (monotone(&peaks, false), peak_text),
        Claim::PeakRises => (monotone(&peaks, true), peak_text),
        Claim::PeakChanges => {
            let (lo, hi) = peaks.iter().fold((f64::INFINITY, 0.0f64), |(l, h), &p| (l.min(p), h.max(p)));
            (hi > 1.05 * lo, peak_text)
        }
        Claim::JumpGrows => (monotone(&widths, true), width_text),
        Claim::JumpShrinks => (monotone(&widths, false), width_text),
        Claim::JumpFor(expected) => (jumps == expected, format!("jump {jumps:?}, {width_text}")),
        Claim::NoJump => (jumps.iter().all(|j| !j), format!("jump {jumps:?}")),
    }
}

/// Runs a study on top of `sc` with `points` sweep detunings per direction.
pub fn run(study: &'static Study, sc: &Scenario, points: usize) -> Result<StudyResult, RunError> {
    let (lo, hi) = study.sigma;
    let scenarios = study
        .values
        .iter()
        .map(|&v| {
            let mut s = sc.clone();
            for set in study.base {
                s.apply_set(set)?;
            }
            s.apply_set(&format!("{}={v:e}", study.key))?;
            Ok((v, s))
        })
        .collect::<Result<Vec<_>, InputError>>()?;
    let sweep_sigmas: Vec<f64> = (0..points).map(|i| lo + (hi - lo) * i as f64 / (points.max(2) - 1) as f64).collect();
    let results: Vec<Result<SeriesResult, RunError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = scenarios
            .iter()
            .map(|(v, s)| {
                let sigmas = &sweep_sigmas;
                scope.spawn(move || one_series(study, *v, s, sigmas))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Err(RunError::Io("study thread panicked".into()))))
            .collect()
    });
    let series = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    let verdicts = study
        .claims
        .iter()
        .map(|&(claim, source)| {
            let (supported, detail) = judge(claim, &series);
            let sweeps_agree = series.iter().all(|s| (s.hysteresis > HYSTERESIS_JUMP) == s.jump.is_some());
            Verdict { claim, source, supported, sweeps_agree, detail }
        })
        .collect();
    Ok(StudyResult { study, series, verdicts })
}

fn one_series(study: &Study, value: f64, sc: &Scenario, sigmas: &[f64]) -> Result<SeriesResult, RunError> {
    let model = sim::build_model(&sc.plant)?;
    let r = sim::resonance(sc, &model, study.axis)?;
    let (lo, hi) = study.sigma;
    let mut analytic = Vec::new();
    for i in 0..ANALYTIC_POINTS {
        let s = lo + (hi - lo) * i as f64 / (ANALYTIC_POINTS - 1) as f64;
        analytic.extend(r.roots(s).iter().map(|b| (s, b.amplitude_m, b.stable)));
    }
    let sweep = sim::sweep(sc, study.axis, sigmas)?;
    let up: Vec<f64> = sweep.iter().filter(|p| p.direction == Direction::Up).map(|p| p.amplitude_m).collect();
    let mut down: Vec<f64> = sweep.iter().filter(|p| p.direction == Direction::Down).map(|p| p.amplitude_m).collect();
    down.reverse();
    let top = up.iter().chain(&down).fold(0.0f64, |m, &a| m.max(a));
    let hysteresis =
        if top > 0.0 { up.iter().zip(&down).map(|(u, d)| (u - d).abs()).fold(0.0, f64::max) / top } else { 0.0 };
    Ok(SeriesResult {
        value,
        label: format!("{} = {value:e}", study.key),
        analytic,
        peak: r.peak().map(|p| (p.sigma_rad_s, p.amplitude_m)),
        jump: r.jump_points().map(|[a, b]| (a.sigma_rad_s, b.sigma_rad_s)),
        sweep,
        hysteresis,
        validity: Validity::new(&model, &r, study.axis),
    })
}

impl StudyResult {
    /// `series,sigma_rad_s,amplitude_m,stable,source,valid` (valid: below the
    /// slab model's kinematic limit, docs/model.md §3.5).
    pub fn csv(&self) -> String {
        let mut out = String::from("series,sigma_rad_s,amplitude_m,stable,source,valid\n");
        for s in &self.series {
            for &(sigma, a, stable) in &s.analytic {
                let valid = s.validity.valid(sigma, a);
                let _ = writeln!(out, "{:e},{sigma:?},{a:?},{stable},analytic,{valid}", s.value);
            }
            for p in &s.sweep {
                let source = if p.direction == Direction::Up { "sweep-up" } else { "sweep-down" };
                let (sigma, a) = (p.sigma_rad_s, p.amplitude_m);
                let valid = s.validity.valid(sigma, a);
                let _ = writeln!(out, "{:e},{sigma:?},{a:?},true,{source},{valid}", s.value);
            }
        }
        out
    }

    /// The figure: analytic stable roots as dots, unstable as hollow dots,
    /// the sweeps as triangles (up) and crosses (down), one colour a value.
    pub fn chart(&self) -> Chart {
        let st = self.study;
        let axis = st.axis.as_str();
        let mut c = Chart::new(
            &format!("Fig. {}: primary resonance ({axis}) for {}", st.figure, st.key),
            &format!("detuning σ{} (rad/s)", st.axis.index() + 1),
            "amplitude (mm)",
        );
        for (i, s) in self.series.iter().enumerate() {
            let pick = |stable: bool| -> Vec<(f64, f64)> {
                s.analytic.iter().filter(|p| p.2 == stable).map(|p| (p.0, 1e3 * p.1)).collect()
            };
            c.add(&format!("{}, Eq. 43 stable", s.label), Style::Dots, i, pick(true));
            let unstable = pick(false);
            if !unstable.is_empty() {
                c.add(&format!("{}, Eq. 43 unstable", s.label), Style::HollowDots, i, unstable);
            }
            for (dir, style, word) in
                [(Direction::Up, Style::Up, "sweep up"), (Direction::Down, Style::Down, "sweep down")]
            {
                let pts = s.sweep.iter().filter(|p| p.direction == dir).map(|p| (p.sigma_rad_s, 1e3 * p.amplitude_m));
                c.add(&format!("{}, {word}", s.label), style, i, pts.collect());
            }
        }
        // The kinematic limit: one line when every series shares it (to 0.1 %),
        // else one a series in its colour.
        let (lo, hi) = st.sigma;
        let first = self.series.first().map(|s| s.validity);
        let shared = self
            .series
            .iter()
            .all(|s| first.is_some_and(|f| (s.validity.amplitude_m(0.0) / f.amplitude_m(0.0) - 1.0).abs() < 1e-3));
        match first {
            Some(v) if shared => {
                c.add(&v.label(), Style::Dashed, 5, v.line(lo, hi, 1e3));
            }
            _ => {
                for (i, s) in self.series.iter().enumerate() {
                    let v = s.validity;
                    c.add(&format!("{}: {}", s.label, v.label()), Style::Dashed, i, v.line(lo, hi, 1e3));
                }
            }
        }
        c
    }

    /// The terminal report: a row per series, a line per claim.
    pub fn report(&self) -> String {
        let st = self.study;
        let values: Vec<String> = st.values.iter().map(|v| format!("{v:e}")).collect();
        let mut out = format!("study {} (Fig. {}): {} over {}\n", st.name, st.figure, st.key, values.join(", "));
        let _ = writeln!(
            out,
            "  {:<14} {:>12} {:>12} {:>22} {:>11}",
            "value", "peak (mm)", "at σ (rad/s)", "three roots (rad/s)", "hysteresis"
        );
        for s in &self.series {
            let (ps, pa) = s.peak.unwrap_or((f64::NAN, f64::NAN));
            let jump = s.jump.map_or("none".to_string(), |(a, b)| format!("{a:.2} .. {b:.2}"));
            let _ = writeln!(
                out,
                "  {:<14} {:>12.4} {:>12.2} {:>22} {:>10.0} %",
                format!("{:e}", s.value),
                1e3 * pa,
                ps,
                jump,
                100.0 * s.hysteresis
            );
        }
        for v in &self.verdicts {
            let word = if v.supported { "supported" } else { "NOT supported" };
            let sweeps = if v.sweeps_agree { "the sweeps agree" } else { "the sweeps do not agree" };
            let _ = writeln!(out, "  {word}: {} ({}; {sweeps})", v.source, v.detail);
        }
        if let Some(f) = finding(st) {
            let _ = writeln!(out, "  finding: {f}");
        }
        out
    }

    /// Writes `NAME.csv` and `NAME.svg` into `dir`; returns their paths.
    pub fn write(&self, dir: &Path) -> Result<[PathBuf; 2], RunError> {
        let io = |p: &Path, e: std::io::Error| RunError::Io(format!("cannot write {}: {e}", p.display()));
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let csv = dir.join(format!("{}.csv", self.study.name));
        let svg = dir.join(format!("{}.svg", self.study.name));
        AtomicFile::write_all(&csv, &self.csv()).map_err(|e| io(&csv, e))?;
        self.chart().write(&svg).map_err(|e| io(&svg, e))?;
        Ok([csv, svg])
    }
}
