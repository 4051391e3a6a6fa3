//! A finishing train from its schedule (`mill.stands`, docs/model.md §3.11):
//! each stand the full plant at its own pass, the roll speeds set by mass
//! flow from the last stand's `mill.roll_speed_m_s`, the spans' tensions
//! and transport times; its linearisation as a delay equation and that
//! equation's characteristic roots (`crate::dde`); and the train's own time
//! domain (`shared::train::Train`) to check them.

use nalgebra::{Complex, DMatrix, DVector};

use shared::delay::DelayLine;
use shared::force::RollGap;
use shared::params::Mill;
use shared::plant::{Fidelity, Plant, PlantSpec};
use shared::strip::{Strip, TensionModel};
use shared::train::{Train, LINEAR_MAX, STANDS_MAX, STAND_STATES};

use crate::dde::{self, Band, DelaySystem, DelayedOutput, Wanted};
use crate::scenario::{InputError, Scenario};

pub mod control;
pub mod in_loop;
pub mod long_delay;

use long_delay::DelayLoop;

/// One pass of the schedule.
#[derive(Clone, Copy, Debug)]
pub struct Pass {
    /// Entry and exit thickness (m).
    pub entry_m: f64,
    /// See `entry_m`.
    pub exit_m: f64,
    /// Work-roll radius (m).
    pub radius_m: f64,
    /// Flow stress (Pa).
    pub flow_stress_pa: f64,
    /// Tension of the span after the stand (Pa; 0: the coiler's).
    pub exit_tension_pa: f64,
}

/// The built-in schedule: Ma'anshan Steel's hot strip mill 2, F1–F7, product
/// H17177777L (2017-12-26), from its Level-2 shape-setup log (the setup
/// values; 40.63 mm transfer bar to 2.43 mm at 1383.7 mm width, docs/model.md
/// §3.11 gives the source and what it does not give).
pub const SCHEDULE: [Pass; STANDS_MAX] = [
    Pass {
        entry_m: 40.6329e-3,
        exit_m: 20.0652e-3,
        radius_m: 0.5 * 818.39e-3,
        flow_stress_pa: 157.66e6,
        exit_tension_pa: 6.5e6,
    },
    Pass {
        entry_m: 20.0652e-3,
        exit_m: 11.2086e-3,
        radius_m: 0.5 * 838.90e-3,
        flow_stress_pa: 181.76e6,
        exit_tension_pa: 7.3e6,
    },
    Pass {
        entry_m: 11.2086e-3,
        exit_m: 6.8340e-3,
        radius_m: 0.5 * 843.18e-3,
        flow_stress_pa: 189.48e6,
        exit_tension_pa: 9.2e6,
    },
    Pass {
        entry_m: 6.8340e-3,
        exit_m: 4.8700e-3,
        radius_m: 0.5 * 833.48e-3,
        flow_stress_pa: 217.68e6,
        exit_tension_pa: 14.3e6,
    },
    Pass {
        entry_m: 4.8700e-3,
        exit_m: 3.5502e-3,
        radius_m: 0.5 * 699.77e-3,
        flow_stress_pa: 235.93e6,
        exit_tension_pa: 18.6e6,
    },
    Pass {
        entry_m: 3.5502e-3,
        exit_m: 2.8130e-3,
        radius_m: 0.5 * 672.97e-3,
        flow_stress_pa: 282.80e6,
        exit_tension_pa: 21.0e6,
    },
    Pass {
        entry_m: 2.8130e-3,
        exit_m: 2.4283e-3,
        radius_m: 0.5 * 637.60e-3,
        flow_stress_pa: 316.95e6,
        exit_tension_pa: 0.0,
    },
];

/// The schedule's strip width (m).
pub const SCHEDULE_WIDTH_M: f64 = 1.38366;

/// Samples of margin in each delay line beyond its transport time (the
/// interpolation reads two past it, the stages up to one period ahead).
const LINE_MARGIN: usize = 8;

/// The train of a scenario with `mill.stands` ≥ 2: stands F1…Fn of
/// [`SCHEDULE`], the scenario's stand structure (mass, stiffness, damping),
/// lubrication, strip keys and control rate for each.
pub fn build(sc: &Scenario) -> Result<Train<Vec<f64>>, InputError> {
    let n = usize::from(sc.plant.strip.stands);
    let strip = &sc.plant.strip;
    let base = &sc.plant.mill;
    // Span k is behind stand k: the payoff's, then each pass's exit tension.
    let tension = |k: usize| match k {
        0 => strip.payoff_tension_pa,
        k if SCHEDULE[k - 1].exit_tension_pa > 0.0 => SCHEDULE[k - 1].exit_tension_pa,
        _ => strip.coiler_tension_pa,
    };
    let mill = |k: usize, v: f64| Mill {
        entry_thickness_m: SCHEDULE[k].entry_m,
        exit_thickness_m: SCHEDULE[k].exit_m,
        roll_radius_m: SCHEDULE[k].radius_m,
        yield_stress_pa: SCHEDULE[k].flow_stress_pa,
        strip_width_m: SCHEDULE_WIDTH_M,
        roll_speed_m_s: v,
        back_tension_pa: tension(k),
        ..*base
    };
    let gap = |k: usize, v: f64| {
        RollGap::<8>::with_front_tension(&mill(k, v), &sc.plant.lubrication, tension(k + 1))
            .map_err(|e| InputError(format!("mill.stands = {n}: stand F{}: {e}", k + 1)))
    };
    // Mass flow: each stand's exit speed is the next one's entry speed, the
    // last stand at the scenario's roll speed (secant on the roll speed).
    let mut speeds = vec![0.0; n];
    speeds[n - 1] = base.roll_speed_m_s;
    for k in (0..n - 1).rev() {
        let want = gap(k + 1, speeds[k + 1])?.steady().entry_speed_m_s;
        let exit = |v: f64| gap(k, v).map(|g| g.steady().exit_speed_m_s - want);
        let (mut a, mut b) = (want, 0.9 * want);
        let (mut fa, mut fb) = (exit(a)?, exit(b)?);
        for _ in 0..40 {
            if fb == fa || fb.abs() <= 1e-13 * want {
                break;
            }
            let c = b - fb * (b - a) / (fb - fa);
            (a, fa) = (b, fb);
            b = c;
            fb = exit(b)?;
        }
        if !(fb.abs() <= 1e-9 * want) {
            return Err(InputError(format!(
                "mill.stands = {n}: no roll speed of F{} delivers the {want:.6} m/s F{} draws (mass flow off by {fb:.3e} m/s)",
                k + 1,
                k + 2
            )));
        }
        speeds[k] = b;
    }
    let mut stands = Vec::new();
    for (k, &v) in speeds.iter().enumerate() {
        let spec = PlantSpec {
            mill: Mill { back_tension_pa: 0.0, ..mill(k, v) },
            fidelity: Fidelity::Full,
            strip: Strip {
                tension_model: TensionModel::Spans,
                payoff_tension_pa: tension(k),
                coiler_tension_pa: tension(k + 1),
                stands: 1,
                ..*strip
            },
            initial_m: [0.0; 2],
            ..sc.plant
        };
        stands.push(Plant::new(&spec).map_err(|e| InputError(format!("mill.stands = {n}: stand F{}: {e}", k + 1)))?);
    }
    let period = 1.0 / sc.plant.control_rate_hz;
    let lines = (0..n - 1).map(|k| {
        let t = strip.span_length_m / stands[k].model().gap.steady().exit_speed_m_s;
        let cap = (t / period).ceil() as usize + LINE_MARGIN;
        (DelayLine::new(vec![0.0; cap], period, 0.0), t)
    });
    let stiffness = vec![strip.stiffness_pa_m(); n + 1];
    Train::new(&stands, &stiffness, lines.collect::<Vec<_>>())
        .map_err(|e| InputError(format!("mill.stands = {n}: {e}")))
}

/// The train's linearisation as a delay system (D1 of `crate::dde`): A0 and
/// one delayed output per interstand span (2·y of the stand upstream, fed to
/// the entry thickness of the one downstream after the transport time).
pub fn delay_system(train: &Train<Vec<f64>>) -> Result<DelaySystem, InputError> {
    let mut a0 = Box::new([[0.0; LINEAR_MAX]; LINEAR_MAX]);
    let mut b = Box::new([[0.0; LINEAR_MAX]; STANDS_MAX]);
    train.linearised(&mut a0, &mut b).map_err(|e| InputError(format!("linearising the train: {e}")))?;
    let len = train.linear_len();
    let delayed = train
        .transport_s()
        .iter()
        .enumerate()
        .map(|(k, &t)| DelayedOutput {
            delay_s: t,
            input: DMatrix::from_fn(len, 1, |i, _| b[k][i]),
            output: DMatrix::from_fn(1, len, |_, j| if j == STAND_STATES * k + 2 { 2.0 } else { 0.0 }),
        })
        .collect();
    Ok(DelaySystem { a0: DMatrix::from_fn(len, len, |i, j| a0[i][j]), delayed })
}

/// The name of state `i` of the train's linearisation (`Train::linearised`'s
/// order) of `stands` stands.
pub fn linear_name(stands: usize, i: usize) -> String {
    const STAND: [&str; STAND_STATES] = ["x_m", "xd_m_s", "y_m", "yd_m_s", "film_dz"];
    match i.checked_sub(STAND_STATES * stands) {
        None => format!("f{}_{}", i / STAND_STATES + 1, STAND[i % STAND_STATES]),
        Some(j) => format!("span{j}_tension_dev_pa"),
    }
}

/// The highest frequency the train's roots are wanted to: 1.5 times its
/// fastest stand's vertical mode.
pub fn band_rad_s(train: &Train<Vec<f64>>) -> f64 {
    1.5 * train.stands().iter().map(|p| p.model().modal.omega2_rad_s).fold(0.0, f64::max)
}

/// Each span's nodes from the node rule for the band, scaled.
fn nodes_at(sys: &DelaySystem, band: f64, scale: f64) -> Vec<usize> {
    sys.delayed.iter().map(|d| ((dde::nodes_for_band(band, d.delay_s) as f64) * scale).ceil() as usize).collect()
}

/// The rightmost Newton-corrected root with |Im λ| in the band from the
/// collocation at `nodes` (a row below the node rule asks without the band).
fn rightmost_at(sys: &DelaySystem, band: f64, nodes: &[usize]) -> Result<Complex<f64>, InputError> {
    let wanted = Wanted { rightmost: 4, band: Some(Band { max_frequency_rad_s: band, min_growth_1_s: -50.0 }) };
    let roots = match dde::roots_per_output(sys, nodes, &wanted) {
        Err(dde::DdeError::Unresolved { .. }) => {
            dde::roots_per_output(sys, nodes, &Wanted { rightmost: 8, band: None })
        }
        r => r,
    }
    .map_err(|e| InputError(format!("train roots: {e}")))?;
    roots
        .iter()
        .filter(|r| r.value.im.abs() <= band)
        .map(|r| r.value)
        .reduce(|a, b| if b.re > a.re { b } else { a })
        .ok_or_else(|| InputError("train roots: none in the band".into()))
}

/// The rightmost characteristic root with |Im λ| in the band, and the nodes
/// of the rule (scaled by `scale`). The dense eigensolver can lose a root of
/// the collocation at high order (docs/model.md §3.11), and every
/// Newton-corrected root is an exact root: so the rightmost of the roots
/// found at the rule's nodes and at three quarters of them.
pub fn rightmost(sys: &DelaySystem, band: f64, scale: f64) -> Result<(Complex<f64>, Vec<usize>), InputError> {
    let nodes = nodes_at(sys, band, scale);
    let top = rightmost_at(sys, band, &nodes)?;
    let other = rightmost_at(sys, band, &nodes_at(sys, band, 0.75 * scale));
    Ok((other.ok().filter(|o| o.re > top.re).unwrap_or(top), nodes))
}

/// Starts `train` on the solution e^{λt} of its linearisation `sys` at the
/// root `root` with the plant's `mode` there (`DelayLoop::mode`), scaled
/// so that F1's vertical displacement is `start_m`: its state and its
/// span's history, so that the time domain sees that root and hardly any
/// of the chain's others, which decay nearly as slowly.
pub fn start_on_mode(
    train: &mut Train<Vec<f64>>,
    sys: &DelaySystem,
    root: Complex<f64>,
    mode: &DVector<Complex<f64>>,
    start_m: f64,
) {
    let v = mode * Complex::new(start_m / mode[2].norm(), 0.0);
    let linear: Vec<f64> = v.iter().map(|c| c.re).collect();
    let outputs: Vec<Complex<f64>> =
        sys.delayed.iter().map(|d| d.output.row(0).iter().zip(v.iter()).map(|(c, x)| x * *c).sum()).collect();
    let h = train.stands()[0].period_s();
    train.perturb(&linear, |k, j| outputs.get(k).map_or(0.0, |w| (w * (-root * (j as f64 * h)).exp()).re));
}

/// Δ(λ)'s null vector, Δ(λ) = λI − A0 − Σ B_k C_k e^{−λT_k} (D2): the
/// right singular vector of its smallest singular value, its columns
/// scaled to unit norm first (the tensions' units make them 1e14 apart).
fn null_vector(sys: &DelaySystem, root: Complex<f64>) -> Option<DVector<Complex<f64>>> {
    let mut m: DMatrix<Complex<f64>> = sys.a0.map(|v| Complex::new(-v, 0.0));
    for i in 0..m.nrows() {
        m[(i, i)] += root;
    }
    for d in &sys.delayed {
        let e = (-root * d.delay_s).exp();
        m -= (&d.input * &d.output).map(|v| Complex::new(v, 0.0) * e);
    }
    let scale: Vec<f64> = m.column_iter().map(|c| 1.0 / c.norm()).collect();
    for (j, s) in scale.iter().enumerate() {
        m.column_mut(j).scale_mut(*s);
    }
    let svd = m.svd(false, true);
    let v_t = svd.v_t?;
    let i = svd.singular_values.imin();
    Some(DVector::from_fn(scale.len(), |j, _| v_t[(i, j)].conj() * scale[j]))
}

/// The train's own time domain started on the root `root` (F1 at
/// `start_m`): the least-squares slope of ln √(y² + (ẏ/ω)²) of stand `k`
/// over the second half of `duration_s` (1/s).
pub fn measured_growth(
    sc: &Scenario,
    k: usize,
    root: Complex<f64>,
    duration_s: f64,
    start_m: f64,
) -> Result<f64, String> {
    let mut train = build(sc).map_err(|e| e.0)?;
    let sys = delay_system(&train).map_err(|e| e.0)?;
    let mode = match sys.delayed.len() {
        1 => long_delay::Continuous(&sys).mode(root),
        _ => null_vector(&sys, root),
    }
    .ok_or("no mode at the root")?;
    start_on_mode(&mut train, &sys, root, &mode, start_m);
    let n = sc.periods(duration_s);
    let mut fit = crate::stability::EnvelopeFit::new(root.im / std::f64::consts::TAU);
    for i in 0..n {
        train.step().map_err(|e| e.to_string())?;
        if i >= n / 2 {
            fit.add(train.time_s(), &train.state(k));
        }
    }
    fit.slope()
}

/// The train at one roll speed of its last stand.
#[derive(Clone, Debug)]
pub struct TrainPoint {
    /// The last stand's roll speed.
    pub speed_m_s: f64,
    /// Each interstand span's transport time.
    pub transport_s: Vec<f64>,
    /// The rightmost root in the band and the collocation's nodes per span
    /// (none when it came from the long-delay spectrum), or why not.
    pub root: Result<(Complex<f64>, Vec<usize>), String>,
    /// With one interstand span: the largest |G(iω)| of the loop's gain
    /// (L1) with its ω, and the long-delay asymptote ln|G|/T (L3).
    pub loop_gain: Option<(long_delay::Peak, f64)>,
    /// The least-damped oscillatory eigenvalue without the delayed term
    /// (A0) and with the delay set to zero (A0 + Σ B C): what the
    /// transport's delay adds.
    pub undelayed: Option<(Complex<f64>, Complex<f64>)>,
}

/// How the rightmost root at one speed converges in the nodes: the
/// collocation's own approximation (before Newton) and the corrected root.
#[derive(Clone, Debug)]
pub struct Convergence {
    /// Nodes per span.
    pub nodes: Vec<usize>,
    /// The approximation nearest the root, before Newton.
    pub approximation: Complex<f64>,
    /// After Newton.
    pub root: Complex<f64>,
}

/// `study stability` of a train (`mill.stands` ≥ 2).
#[derive(Clone, Debug)]
pub struct TrainStudy {
    /// Stands.
    pub stands: u8,
    /// One per speed of the grid.
    pub points: Vec<TrainPoint>,
    /// Speeds where the rightmost root's growth changes sign (linear
    /// between grid points), stable below or not, frequency (Hz).
    pub critical: Vec<(f64, bool, f64)>,
    /// At the fastest speed with a root: nodes × 0.5, 0.75, 1, 1.25.
    pub convergence: Vec<Convergence>,
    /// With a law on a stand: its roots and critical speeds.
    pub controlled: Option<control::Controlled>,
    /// Rows of that table left out, over [`CHECK_ORDER`] (a root from the
    /// long-delay spectrum needs no collocation).
    pub skipped: Vec<Vec<usize>>,
    /// The train's time domain on both sides of each critical speed (the
    /// grid points beside it), or at the fastest speed when there is none:
    /// (speed, predicted, measured).
    pub confirmation: Vec<(f64, f64, Result<f64, String>)>,
}

/// The longest time-domain confirmation, simulated seconds.
const CONFIRM_MAX_S: f64 = 120.0;

/// The largest collocation order of the check of a long-delay root: the
/// dense eigenproblem costs order³ (about 2 s at 1200 here).
pub const CHECK_ORDER: usize = 1200;

/// The node scales of the convergence table. Beyond 1.25, rows lost the
/// rightmost root (docs/model.md §3.11; each row says so when it does).
const NODE_SCALES: [f64; 4] = [0.5, 0.75, 1.0, 1.25];

/// Where the rightmost root's growth changes sign between grid points
/// (linear between them): (speed, stable below, frequency in Hz), and the
/// indices of the points a time domain confirms: those beside each
/// crossing, or the fastest with a root when there is none.
pub fn crossings(roots: &[(f64, Option<Complex<f64>>)]) -> (Vec<(f64, bool, f64)>, Vec<usize>) {
    let (mut critical, mut beside) = (Vec::new(), Vec::new());
    for (i, w) in roots.windows(2).enumerate() {
        let ((v0, Some(r0)), (v1, Some(r1))) = (w[0], w[1]) else { continue };
        if (r0.re < 0.0) != (r1.re < 0.0) {
            beside.retain(|&j| j != i);
            beside.extend([i, i + 1]);
            let u = r0.re / (r0.re - r1.re);
            critical.push((v0 + u * (v1 - v0), r0.re < 0.0, (r0.im + u * (r1.im - r0.im)) / std::f64::consts::TAU));
        }
    }
    if beside.is_empty() {
        beside.extend(roots.iter().rposition(|(_, r)| r.is_some()));
    }
    (critical, beside)
}

/// `sc` at roll speed `v` of its last stand.
pub fn at_speed(sc: &Scenario, v: f64) -> Scenario {
    let mut sc = sc.clone();
    sc.plant.mill.roll_speed_m_s = v;
    sc
}

/// Runs the train's study over the last stand's roll speeds.
pub fn study(sc: &Scenario, speeds: &[f64]) -> Result<TrainStudy, InputError> {
    build(sc)?; // the scenario's own train, for its errors before any work
    let law = control::Board::of(sc)?;
    let at = |v: f64| at_speed(sc, v);
    let mut points = Vec::new();
    for &v in speeds {
        let sc = at(v);
        let (transport_s, root, undelayed, loop_gain) = match build(&sc).and_then(|t| delay_system(&t).map(|s| (t, s)))
        {
            Ok((train, sys)) => {
                let least = |m: DMatrix<f64>| {
                    crate::linalg::eigenvalues(m)?.into_iter().filter(|l| l.im > 0.0).reduce(|a, b| {
                        if b.re > a.re {
                            b
                        } else {
                            a
                        }
                    })
                };
                let zero = sys.delayed.iter().fold(sys.a0.clone(), |a, d| a + &d.input * &d.output);
                let undelayed = least(sys.a0.clone()).zip(least(zero));
                let band = band_rad_s(&train);
                // One span: Newton from the long-delay spectrum, at any
                // delay; more: the collocation (checked against each other
                // at the fastest speed below).
                let (root, loop_gain) = if sys.delayed.len() == 1 {
                    match long_delay::analyse(&sys, band) {
                        Ok(l) => (Ok((l.root.value, Vec::new())), Some((l.peaks[0], l.asymptote_1_s))),
                        Err(e) => (Err(format!("train roots: {e}")), None),
                    }
                } else {
                    (rightmost(&sys, band, 1.0).map_err(|e| e.0), None)
                };
                (train.transport_s().to_vec(), root, undelayed, loop_gain)
            }
            Err(e) => (Vec::new(), Err(e.0), None, None),
        };
        points.push(TrainPoint { speed_m_s: v, transport_s, root, undelayed, loop_gain });
    }
    let roots: Vec<(f64, Option<Complex<f64>>)> =
        points.iter().map(|p| (p.speed_m_s, p.root.as_ref().ok().map(|(r, _)| *r))).collect();
    let (critical, beside) = crossings(&roots);
    let (mut convergence, mut skipped) = (Vec::new(), Vec::new());
    if let Some(p) = points.iter().rev().find(|p| p.root.is_ok()) {
        let sc = at(p.speed_m_s);
        let train = build(&sc)?;
        let sys = delay_system(&train)?;
        let band = band_rad_s(&train);
        let (root, _) = p.root.as_ref().map_err(|e| InputError(e.clone()))?;
        for scale in NODE_SCALES {
            let nodes = nodes_at(&sys, band, scale);
            let order = sys.a0.nrows() + nodes.iter().sum::<usize>();
            if p.root.as_ref().is_ok_and(|(_, n)| n.is_empty()) && order > CHECK_ORDER {
                skipped.push(nodes);
                continue;
            }
            let approx = dde::approximations(&sys, &nodes).map_err(|e| InputError(format!("train roots: {e}")))?;
            let near = approx.iter().copied().min_by(|a, b| (a - root).norm().total_cmp(&(b - root).norm()));
            // This row's own rightmost, so a row that lost the root shows it.
            let own = rightmost_at(&sys, band, &nodes).unwrap_or(Complex::new(f64::NAN, f64::NAN));
            convergence.push(Convergence {
                nodes,
                approximation: near.unwrap_or(Complex::new(f64::NAN, f64::NAN)),
                root: own,
            });
        }
    }
    let mut confirmation = Vec::new();
    for i in beside {
        let p = &points[i];
        let Ok((root, _)) = &p.root else { continue };
        // Started on the root's mode, two transport times let the history
        // pass through the span twice: the slope agrees to 4–5 digits.
        let longest = p.transport_s.iter().fold(0.0f64, |a, b| a.max(*b));
        let duration = (2.0 * longest).min(CONFIRM_MAX_S);
        let measured = measured_growth(&at(p.speed_m_s), 0, *root, duration, 1e-11);
        confirmation.push((p.speed_m_s, root.re, measured));
    }
    let controlled = match law {
        Some(board) => Some(board.study(sc, speeds)?),
        None => None,
    };
    Ok(TrainStudy { stands: sc.plant.strip.stands, points, critical, convergence, skipped, confirmation, controlled })
}

impl TrainStudy {
    /// `stability-train.csv`: one row per speed.
    pub fn csv(&self) -> String {
        let mut out = String::from(
            "speed_m_s,transport_s,nodes,growth_1_s,frequency_hz,stable,loop_gain,asymptote_1_s,law_growth_1_s,law_frequency_hz,error\n",
        );
        let hz = |r: &Complex<f64>| (r.im / std::f64::consts::TAU).to_string();
        for (i, p) in self.points.iter().enumerate() {
            let t: Vec<String> = p.transport_s.iter().map(|t| format!("{t}")).collect();
            let mut row = vec![p.speed_m_s.to_string(), t.join(" ")];
            let mut errors = Vec::new();
            match &p.root {
                Ok((r, n)) => {
                    let n: Vec<String> = n.iter().map(|n| n.to_string()).collect();
                    row.extend([n.join(" "), r.re.to_string(), hz(r), (r.re < 0.0).to_string()]);
                }
                Err(e) => {
                    row.extend(["".into(), "".into(), "".into(), "".into()]);
                    errors.push(e.clone());
                }
            }
            match p.loop_gain {
                Some((g, a)) => row.extend([g.gain.norm().to_string(), a.to_string()]),
                None => row.extend(["".into(), "".into()]),
            }
            match self.controlled.as_ref().map(|c| &c.points[i].1) {
                Some(Ok((r, _, _))) => row.extend([r.re.to_string(), hz(r)]),
                Some(Err(e)) => {
                    row.extend(["".into(), "".into()]);
                    errors.push(format!("with the law: {e}"));
                }
                None => row.extend(["".into(), "".into()]),
            }
            row.push(errors.join("; ").replace(',', ";"));
            out += &row.join(",");
            out.push('\n');
        }
        out
    }

    /// The printed study.
    pub fn report(&self) -> String {
        use std::fmt::Write;
        let (lo, hi) = (self.points[0].speed_m_s, self.points[self.points.len() - 1].speed_m_s);
        let mut out = format!(
            "study stability: a train of {} stands (F1–F{} of the built-in schedule), its linearisation a delay equation (thickness carried over each span), rightmost characteristic root by {}, over the last stand's v_R = {lo}..{hi} m/s ({} points)\n",
            self.stands,
            self.stands,
            if self.stands == 2 {
                "Newton on the loop's equation from its long-delay spectrum (checked by the spectral collocation at the fastest speed)"
            } else {
                "spectral collocation and Newton"
            },
            self.points.len()
        );
        for p in &self.points {
            match &p.root {
                Ok((r, n)) => {
                    let how = match p.loop_gain {
                        Some((peak, asymptote)) => format!(
                            "loop gain {:.4} at {:.2} Hz, long-delay asymptote {:+.5} 1/s",
                            peak.gain.norm(),
                            peak.omega_rad_s / std::f64::consts::TAU,
                            asymptote
                        ),
                        None => format!("nodes {n:?}"),
                    };
                    let _ = writeln!(
                        out,
                        "  {:>6.2} m/s: rightmost root {:+.5} {:+.3}i (growth {:+.5} 1/s, {:.2} Hz), transport {:.3} s, {how}",
                        p.speed_m_s,
                        r.re,
                        r.im,
                        r.re,
                        r.im / std::f64::consts::TAU,
                        p.transport_s.iter().fold(0.0f64, |a, b| a.max(*b)),
                    );
                    if let Some((a0, zero)) = p.undelayed {
                        let _ = writeln!(
                            out,
                            "{:12}without the delayed term {:+.5} 1/s, with the delay set to zero {:+.5} 1/s",
                            "", a0.re, zero.re
                        );
                    }
                }
                Err(e) => {
                    let _ = writeln!(out, "  {:>6.2} m/s: no root ({e})", p.speed_m_s);
                }
            }
        }
        if self.critical.is_empty() {
            let all = self.points.iter().filter_map(|p| p.root.as_ref().ok()).all(|(r, _)| r.re > 0.0);
            let word = if all { "unstable at every speed with a root" } else { "stable at every speed with a root" };
            let _ = writeln!(out, "  no critical speed in {lo}..{hi} m/s: {word}");
        }
        for (v, below, f) in &self.critical {
            let side = if *below { "unstable above" } else { "stable above" };
            let _ = writeln!(out, "  critical speed {v:.3} m/s ({side}, {f:.1} Hz; linear between grid points)");
        }
        let reference = self.points.iter().rev().find_map(|p| p.root.as_ref().ok().map(|(r, _)| *r));
        for c in &self.convergence {
            let Some(root) = reference else { break };
            let lost = if (c.root - root).norm() > 1e-6 * root.norm() {
                " (this row's dense eigensolver missed the rightmost root)"
            } else {
                ""
            };
            let _ = writeln!(
                out,
                "  nodes {:?}: collocation {:+.9} {:+.6}i (off the root by {:.2e}), its rightmost after Newton {:+.9} {:+.6}i{lost}",
                c.nodes,
                c.approximation.re,
                c.approximation.im,
                (c.approximation - root).norm(),
                c.root.re,
                c.root.im
            );
        }
        if let Some(c) = &self.controlled {
            let _ = writeln!(
                out,
                "  with the {} law on F{} (designed once at the scenario's speed, its sampled loop closed through the span; docs/model.md §3.11.2):",
                c.law,
                c.stand + 1
            );
            for (v, r) in &c.points {
                match r {
                    Ok((r, gain, asymptote)) => {
                        let _ = writeln!(
                            out,
                            "  {v:>6.2} m/s: rightmost root {:+.5} {:+.3}i (growth {:+.5} 1/s, {:.2} Hz), loop gain {gain:.4}, long-delay asymptote {asymptote:+.5} 1/s",
                            r.re,
                            r.im,
                            r.re,
                            r.im / std::f64::consts::TAU
                        );
                    }
                    Err(e) => {
                        let _ = writeln!(out, "  {v:>6.2} m/s: no root with the law ({e})");
                    }
                }
            }
            if c.critical.is_empty() {
                let all = c.points.iter().filter_map(|(_, r)| r.as_ref().ok()).all(|(r, _, _)| r.re > 0.0);
                let word =
                    if all { "unstable at every speed with a root" } else { "stable at every speed with a root" };
                let _ = writeln!(out, "  with the law, no critical speed in {lo}..{hi} m/s: {word}");
            }
            for (v, below, f) in &c.critical {
                let side = if *below { "unstable above" } else { "stable above" };
                let gained = match self.critical.iter().find(|o| o.1 == *below) {
                    Some((o, _, _)) => format!(", {:+.3} m/s against the train without it", v - o),
                    None => String::new(),
                };
                let _ = writeln!(out, "  critical speed with the law {v:.3} m/s ({side}, {f:.1} Hz{gained})");
            }
            for (v, predicted, measured) in &c.confirmation {
                let m = match measured {
                    Ok(m) => format!("{m:+.5} 1/s"),
                    Err(e) => format!("not measured ({e})"),
                };
                let _ = writeln!(
                    out,
                    "  time domain with the law at {v} m/s (the board's firmware in process on F{}, started on the root's mode, noise off, full scales from its amplitudes): y of F{} grows at {m}, the root {predicted:+.5} 1/s",
                    c.stand + 1,
                    c.stand + 1
                );
            }
        }
        for nodes in &self.skipped {
            let _ = writeln!(
                out,
                "  nodes {nodes:?}: collocation not run (order above {CHECK_ORDER}; its cost grows as the order cubed: a faster top speed gives the check)"
            );
        }
        for (v, predicted, measured) in &self.confirmation {
            let m = match measured {
                Ok(g) => format!("{g:+.5} 1/s"),
                Err(e) => format!("no rate ({e})"),
            };
            let _ = writeln!(
                out,
                "  time domain at {v} m/s (the train itself, started on the root's mode, 1e-11 m on F1): y of F1 grows at {m}, the root {predicted:+.5} 1/s"
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) fn two_stands(speed: f64) -> Scenario {
        let sets = ["strip.tension_model=spans", "sim.model=full", "mill.stands=2"];
        let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        sets.push(format!("mill.roll_speed_m_s={speed}"));
        Scenario::load(None, &sets).unwrap()
    }

    /// The mass flow holds across the span, and the spans start at rest.
    #[test]
    fn the_schedule_builds_a_train_whose_speeds_match_across_the_span() {
        let train = build(&two_stands(20.0)).unwrap();
        let [f1, f2] = [0, 1].map(|k| *train.stands()[k].model().gap.steady());
        assert!((f1.exit_speed_m_s / f2.entry_speed_m_s - 1.0).abs() < 1e-10, "{f1:?} {f2:?}");
        assert!((train.stands()[1].model().gap.roll_speed_m_s() - 20.0).abs() < 1e-12);
        assert!((train.transport_s()[0] - 5.5 / f1.exit_speed_m_s).abs() < 1e-12);
        assert!(train.tension_devs_pa().iter().all(|t| *t == 0.0));
    }

    /// The delay equation's rightmost root against the train's own time
    /// domain, and its convergence in the collocation's nodes.
    #[test]
    fn the_delay_equation_predicts_the_trains_growth_and_converges_in_the_nodes() {
        let r = study(&two_stands(20.0), &[20.0]).unwrap();
        let (root, _) = r.points[0].root.clone().unwrap();
        assert!(root.re > 0.0 && (150.0..250.0).contains(&(root.im / std::f64::consts::TAU)), "{root}");
        let [(_, predicted, measured)] = r.confirmation.clone().try_into().unwrap();
        let m = measured.unwrap();
        assert!((m - predicted).abs() < 0.01 * predicted.abs(), "{m} vs {predicted}");
        // Spectral convergence: the collocation's own approximation lands on
        // the root once the nodes resolve the band, and Newton agrees.
        let c = &r.convergence;
        assert_eq!(c.len(), NODE_SCALES.len());
        assert!((c[0].approximation - root).norm() > 1e-3, "{:?}", c[0]);
        for c in &c[1..] {
            assert!((c.approximation - root).norm() < 1e-6 && (c.root - root).norm() < 1e-9, "{c:?}");
        }
        assert!(r.report().contains("time domain at 20 m/s"), "{}", r.report());
        assert!(r.csv().lines().count() == 2 && !r.csv().contains("NaN"));
    }

    /// Two stands' roots from the loop's equation (L1–L4) are the
    /// collocation's, at 12 m/s where F2's own mode is right of the axis
    /// and the rule's nodes missed the root.
    #[test]
    fn the_long_delay_roots_are_the_collocations() {
        let train = build(&two_stands(12.0)).unwrap();
        let (sys, band) = (delay_system(&train).unwrap(), band_rad_s(&train));
        let l = long_delay::analyse(&sys, band).unwrap();
        let (c, _) = rightmost(&sys, band, 1.0).unwrap();
        assert!((l.root.value - c).norm() < 1e-9 * c.norm(), "{} vs {c}", l.root.value);
        assert!(l.root.value.re > 1.4 && l.root.residual <= 1e-9, "{:?}", l.root);
    }

    /// The pair is stable below and chatters above a critical speed, where
    /// |G| crosses 1 (L3), and the train's own time domain says so on both
    /// sides within 1 % (runs of two transport times from the root's mode).
    #[test]
    fn the_pair_is_stable_below_and_chatters_above_a_critical_speed() {
        let r = study(&two_stands(2.0), &[2.0, 3.0]).unwrap();
        let [(v, below, f)] = r.critical[..] else { panic!("{}", r.report()) };
        assert!(below && (2.0..3.0).contains(&v) && (150.0..250.0).contains(&f), "{}", r.report());
        for p in &r.points {
            let ((root, nodes), (peak, asymptote)) = (p.root.clone().unwrap(), p.loop_gain.unwrap());
            assert!(nodes.is_empty() && (peak.gain.norm() > 1.0) == (root.re > 0.0), "{}", r.report());
            // A transport time over 3 s: (L3) within 0.005 1/s of the root.
            assert!((asymptote - root.re).abs() < 5e-3, "{}", r.report());
        }
        assert_eq!(r.skipped.len(), NODE_SCALES.len(), "{}", r.report());
        assert_eq!(r.confirmation.len(), 2, "{}", r.report());
        for (v, predicted, measured) in &r.confirmation {
            let m = *measured.as_ref().unwrap();
            assert!((m > 0.0) == (*predicted > 0.0), "{v} m/s: {m} vs {predicted}\n{}", r.report());
            assert!((m - predicted).abs() < 0.01 * predicted.abs(), "{v} m/s: {m} vs {predicted}");
        }
        println!("{}", r.report());
    }

    #[test]
    fn a_train_refuses_commands_that_roll_one_stand_and_a_fixed_tension_model() {
        let sc = two_stands(8.0);
        let e = crate::sim::build_plant(&sc.plant).unwrap_err();
        assert!(e.0.contains("mill.stands = 2") && e.0.contains("study stability"), "{}", e.0);
        let fixed = Scenario::load(None, &["mill.stands=2".into()]).unwrap();
        let e = Plant::new(&fixed.plant).unwrap_err().to_string();
        assert!(e.contains("mill.stands") && e.contains("spans"), "{e}");
    }
}
