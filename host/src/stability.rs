//! `mill-host study stability`: the linear stability of the coupled plant
//! ([`shared::stability`]) over the roll speed, and optionally the contact
//! ratio, under both neutral-point closures: the modes at every operating
//! point, the critical speeds (bisected where the least-damped mode changes
//! sign), `stability.csv` and the charts.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use shared::force::NeutralPoint;
use shared::plant::{Fidelity, Model};
use shared::stability::{self, Mode};
use shared::Words;

use crate::output::AtomicFile;
use crate::plot::{Chart, Style};
use crate::scenario::{parse_range, InputError, Scenario};
use crate::sim::{self, RunError};

/// The keys `--over` may vary.
pub const SPEED_KEY: &str = "mill.roll_speed_m_s";
/// See [`SPEED_KEY`].
pub const LAMBDA_KEY: &str = "lubrication.contact_ratio";

/// Bisection steps on a sign change of the growth rate: the speed to 1e-9 of
/// the grid spacing.
const BISECTIONS: usize = 30;

/// One operating point under one closure.
#[derive(Clone, Debug)]
pub struct Point {
    /// Roll speed v_R.
    pub speed_m_s: f64,
    /// Contact ratio λ.
    pub contact_ratio: f64,
    /// Closure.
    pub closure: NeutralPoint,
    /// The modes sorted by |λ|, or why there are none.
    pub modes: Result<Vec<Mode>, String>,
}

impl Point {
    /// Growth rate of the least-damped mode.
    pub fn growth(&self) -> Option<f64> {
        self.modes.as_ref().ok().and_then(|m| m.iter().map(|m| m.growth_1_s).reduce(f64::max))
    }

    /// Least damping ratio of the oscillatory modes.
    pub fn least_damping_ratio(&self) -> Option<f64> {
        self.modes.as_ref().ok().and_then(|m| m.iter().map(Mode::damping_ratio).reduce(f64::min))
    }
}

/// The name of mode `i` of `n` sorted by |λ|: the oscillatory ones are
/// horizontal then vertical (ω1 < ω2), the real one the film (φ ≫ ω2).
pub fn mode_name(modes: &[Mode], i: usize) -> &'static str {
    let oscillatory = modes.iter().take(i).filter(|m| m.frequency_hz > 0.0).count();
    match (modes[i].frequency_hz > 0.0, oscillatory) {
        (true, 0) => "horizontal",
        (true, _) => "vertical",
        (false, _) => "film",
    }
}

/// A critical speed: where the least-damped mode's growth rate crosses zero.
#[derive(Clone, Debug)]
pub struct Critical {
    /// Closure.
    pub closure: NeutralPoint,
    /// Contact ratio.
    pub contact_ratio: f64,
    /// Speed of the crossing (bisected).
    pub speed_m_s: f64,
    /// Stable below (true) or above.
    pub stable_below: bool,
    /// Frequency of the mode that crosses.
    pub frequency_hz: f64,
}

/// A grid value as a person reads it (0.3, not 0.30000000000000004).
fn short(x: f64) -> String {
    let s = format!("{x:.9}");
    s.trim_end_matches('0').trim_end_matches('.').to_owned()
}

/// The study's result.
#[derive(Clone, Debug)]
pub struct StabilityResult {
    /// Every point, speed fastest-varying within (λ, closure).
    pub points: Vec<Point>,
    /// The crossings found.
    pub critical: Vec<Critical>,
    /// The speeds and contact ratios of the grid.
    pub speeds: Vec<f64>,
    /// See `speeds`.
    pub lambdas: Vec<f64>,
}

/// The grid of `--over KEY=MIN:MAX:N` arguments: speeds (required) and λ
/// (the scenario's when absent).
pub fn grid(sc: &Scenario, over: &[String]) -> Result<(Vec<f64>, Vec<f64>), InputError> {
    let mut speeds = None;
    let mut lambdas = None;
    for o in over {
        let Some((key, range)) = o.split_once('=') else {
            return Err(InputError(format!("--over {o:?}: expected KEY=MIN:MAX:N, e.g. {SPEED_KEY}=0.5:30:60")));
        };
        let values = parse_range(range.trim()).map_err(|e| InputError(format!("--over {}: {}", key.trim(), e.0)))?;
        match key.trim() {
            SPEED_KEY if values.iter().all(|v| *v > 0.0 && *v <= 50.0) => speeds = Some(values),
            LAMBDA_KEY if values.iter().all(|v| (0.0..=1.0).contains(v)) => lambdas = Some(values),
            SPEED_KEY | LAMBDA_KEY => {
                return Err(InputError(format!("--over {o}: values out of the key's range (see `mill-host keys`)")))
            }
            k => return Err(InputError(format!("--over {k}: must be {SPEED_KEY} or {LAMBDA_KEY}"))),
        }
    }
    let speeds = speeds.ok_or_else(|| InputError(format!("study stability needs --over {SPEED_KEY}=MIN:MAX:N")))?;
    Ok((speeds, lambdas.unwrap_or_else(|| vec![sc.plant.lubrication.contact_ratio])))
}

fn model_at(sc: &Scenario, speed: f64, lambda: f64, closure: NeutralPoint) -> Result<Model, InputError> {
    let mut spec = sc.plant;
    spec.mill.roll_speed_m_s = speed;
    spec.lubrication.contact_ratio = lambda;
    spec.lubrication.neutral_point = closure;
    // The linear analysis uses the coefficients whichever plant integrates.
    spec.fidelity = Fidelity::Reduced;
    sim::build_model(&spec)
}

fn modes_at(sc: &Scenario, speed: f64, lambda: f64, closure: NeutralPoint) -> Result<Vec<Mode>, String> {
    let model = model_at(sc, speed, lambda, closure).map_err(|e| e.0)?;
    stability::modes(&model).map(|m| m.as_slice().to_vec()).map_err(|e| e.to_string())
}

/// Runs the study on top of `sc` (its closure key is ignored: both are run).
pub fn run(sc: &Scenario, speeds: &[f64], lambdas: &[f64]) -> Result<StabilityResult, RunError> {
    let mut points = Vec::new();
    let mut critical = Vec::new();
    for &closure in NeutralPoint::ALL {
        for &lambda in lambdas {
            let row: Vec<Point> = speeds
                .iter()
                .map(|&v| Point {
                    speed_m_s: v,
                    contact_ratio: lambda,
                    closure,
                    modes: modes_at(sc, v, lambda, closure),
                })
                .collect();
            for w in row.windows(2) {
                let (Some(g0), Some(g1)) = (w[0].growth(), w[1].growth()) else { continue };
                if (g0 < 0.0) == (g1 < 0.0) {
                    continue;
                }
                let (mut lo, mut hi) = (w[0].speed_m_s, w[1].speed_m_s);
                let below_stable = g0 < 0.0;
                let mut freq = f64::NAN;
                for _ in 0..BISECTIONS {
                    let mid = 0.5 * (lo + hi);
                    let Ok(m) = modes_at(sc, mid, lambda, closure) else { break };
                    let top = m.iter().copied().reduce(|a, b| if b.growth_1_s > a.growth_1_s { b } else { a });
                    let Some(top) = top else { break };
                    freq = top.frequency_hz;
                    if (top.growth_1_s < 0.0) == below_stable {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                critical.push(Critical {
                    closure,
                    contact_ratio: lambda,
                    speed_m_s: 0.5 * (lo + hi),
                    stable_below: below_stable,
                    frequency_hz: freq,
                });
            }
            points.extend(row);
        }
    }
    Ok(StabilityResult { points, critical, speeds: speeds.to_vec(), lambdas: lambdas.to_vec() })
}

impl StabilityResult {
    /// `speed_m_s,contact_ratio,closure,mode,growth_1_s,frequency_hz,damping_ratio,stable`,
    /// one row per mode (a point whose model has no answer: one row, `error`).
    pub fn csv(&self) -> String {
        let mut out =
            String::from("speed_m_s,contact_ratio,closure,mode,growth_1_s,frequency_hz,damping_ratio,stable\n");
        for p in &self.points {
            match &p.modes {
                Ok(modes) => {
                    for (i, m) in modes.iter().enumerate() {
                        let _ = writeln!(
                            out,
                            "{:?},{:?},{},{},{:?},{:?},{:?},{}",
                            p.speed_m_s,
                            p.contact_ratio,
                            p.closure,
                            mode_name(modes, i),
                            m.growth_1_s,
                            m.frequency_hz,
                            m.damping_ratio(),
                            m.stable()
                        );
                    }
                }
                Err(_) => {
                    let _ =
                        writeln!(out, "{:?},{:?},{},error,NaN,NaN,NaN,false", p.speed_m_s, p.contact_ratio, p.closure);
                }
            }
        }
        out
    }

    fn series(&self, closure: NeutralPoint, lambda: f64, name: &str, f: impl Fn(&Mode) -> f64) -> Vec<(f64, f64)> {
        self.points
            .iter()
            .filter(|p| p.closure == closure && p.contact_ratio == lambda)
            .filter_map(|p| {
                let modes = p.modes.as_ref().ok()?;
                let i = (0..modes.len()).find(|&i| mode_name(modes, i) == name)?;
                Some((p.speed_m_s, f(&modes[i])))
            })
            .collect()
    }

    /// Growth rate (`which = 0`) or frequency (`1`) of the oscillatory modes against speed.
    pub fn chart(&self, which: usize) -> Chart {
        let (title, y) = if which == 0 {
            ("Linear stability: growth rate Re λ against roll speed", "growth rate Re λ (1/s), > 0 unstable")
        } else {
            ("Linear stability: mode frequency against roll speed", "frequency Im λ/2π (Hz)")
        };
        let mut c = Chart::new(title, "roll speed v_R (m/s)", y);
        let mut color = 0;
        for &closure in NeutralPoint::ALL {
            for &lambda in &self.lambdas {
                for (name, style) in [("vertical", Style::Line), ("horizontal", Style::Dots)] {
                    let pts =
                        self.series(closure, lambda, name, |m| if which == 0 { m.growth_1_s } else { m.frequency_hz });
                    c.add(&format!("{closure}, λ = {}, {name}", short(lambda)), style, color, pts);
                }
                color += 1;
            }
        }
        if which == 0 {
            let (lo, hi) = (self.speeds[0], self.speeds[self.speeds.len() - 1]);
            c.add("stability limit Re λ = 0", Style::Line, 5, vec![(lo, 0.0), (hi, 0.0)]);
        }
        c
    }

    /// The speed × λ map: stable points as dots, unstable as hollow dots.
    pub fn map(&self) -> Chart {
        let mut c = Chart::new(
            "Linear stability: stable region over roll speed and contact ratio",
            "roll speed v_R (m/s)",
            "contact ratio λ",
        );
        for (i, &closure) in NeutralPoint::ALL.iter().enumerate() {
            let pick = |stable: bool| -> Vec<(f64, f64)> {
                self.points
                    .iter()
                    .filter(|p| p.closure == closure && p.growth().is_some_and(|g| (g < 0.0) == stable))
                    .map(|p| (p.speed_m_s, p.contact_ratio))
                    .collect()
            };
            c.add(&format!("{closure}: stable"), Style::Dots, i, pick(true));
            c.add(&format!("{closure}: unstable"), Style::HollowDots, i, pick(false));
        }
        c
    }

    /// The terminal report: the critical speeds under each closure, or the
    /// margin (least damping ratio) where there is none.
    pub fn report(&self) -> String {
        let (lo, hi) = (self.speeds[0], self.speeds[self.speeds.len() - 1]);
        let mut out = format!(
            "study stability: linearised Eq. 31 [x, ẋ, y, ẏ, δz] over v_R = {lo}..{hi} m/s ({} points), λ = {}\n",
            self.speeds.len(),
            self.lambdas.iter().map(|l| short(*l)).collect::<Vec<_>>().join(", ")
        );
        for &closure in NeutralPoint::ALL {
            for &lambda in &self.lambdas {
                let here: Vec<&Critical> =
                    self.critical.iter().filter(|c| c.closure == closure && c.contact_ratio == lambda).collect();
                let pts: Vec<&Point> =
                    self.points.iter().filter(|p| p.closure == closure && p.contact_ratio == lambda).collect();
                let failed = pts.iter().filter(|p| p.modes.is_err()).count();
                let least = pts
                    .iter()
                    .filter_map(|p| p.least_damping_ratio().map(|z| (z, p.speed_m_s)))
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                let _ = write!(out, "  {closure:<10} λ = {:<5}: ", short(lambda));
                if here.is_empty() {
                    let all_stable = pts.iter().all(|p| p.growth().is_none_or(|g| g < 0.0));
                    let word = if all_stable { "stable at every speed" } else { "unstable at every speed" };
                    let _ = write!(out, "no critical speed in {lo}..{hi} m/s, {word}");
                } else {
                    let list: Vec<String> = here
                        .iter()
                        .map(|c| {
                            format!(
                                "{:.4} m/s ({} above, {:.1} Hz)",
                                c.speed_m_s,
                                if c.stable_below { "unstable" } else { "stable" },
                                c.frequency_hz
                            )
                        })
                        .collect();
                    let _ = write!(out, "critical speed {}", list.join(", "));
                }
                if let Some((z, v)) = least {
                    let _ = write!(out, "; least damping ratio {z:.5} at {v:.3} m/s");
                }
                if failed > 0 {
                    let first = pts.iter().find_map(|p| p.modes.as_ref().err()).cloned().unwrap_or_default();
                    let _ = write!(out, "; {failed} point(s) without a model ({first})");
                }
                out.push('\n');
            }
        }
        out
    }

    /// Writes `stability.csv`, `stability.svg` (growth rate),
    /// `stability-frequency.svg` and, over two keys, `stability-map.svg`.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, RunError> {
        let io = |p: &Path, e: std::io::Error| RunError::Io(format!("cannot write {}: {e}", p.display()));
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let csv = dir.join("stability.csv");
        AtomicFile::write_all(&csv, &self.csv()).map_err(|e| io(&csv, e))?;
        let mut paths = vec![csv];
        let mut charts = vec![("stability.svg", self.chart(0)), ("stability-frequency.svg", self.chart(1))];
        if self.lambdas.len() > 1 {
            charts.push(("stability-map.svg", self.map()));
        }
        for (name, chart) in charts {
            let p = dir.join(name);
            chart.write(&p).map_err(|e| io(&p, e))?;
            paths.push(p);
        }
        Ok(paths)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At the defaults the continuity closure is stable everywhere and the
    /// literal one has one crossing, near 3.40 m/s, stable above (its negative
    /// damping wλσ(ξn − L)/v_R falls with speed).
    #[test]
    fn critical_speed_under_each_closure() {
        let sc = Scenario::default();
        let speeds: Vec<f64> = (0..7).map(|i| 0.5 + 5.0 * i as f64).collect();
        let r = run(&sc, &speeds, &[0.5]).unwrap();
        assert!(r.points.iter().all(|p| p.modes.is_ok()));
        let cont: Vec<&Critical> = r.critical.iter().filter(|c| c.closure == NeutralPoint::Continuity).collect();
        assert!(cont.is_empty());
        let paper: Vec<&Critical> = r.critical.iter().filter(|c| c.closure == NeutralPoint::Paper).collect();
        assert_eq!(paper.len(), 1);
        assert!((paper[0].speed_m_s - 3.40).abs() < 0.01 && !paper[0].stable_below, "{paper:?}");
        assert!((paper[0].frequency_hz - 179.6).abs() < 0.5);
        assert!(r
            .csv()
            .starts_with("speed_m_s,contact_ratio,closure,mode,growth_1_s,frequency_hz,damping_ratio,stable\n"));
        assert!(r.report().contains("no critical speed in 0.5..30.5 m/s, stable at every speed"), "{}", r.report());
    }
}
