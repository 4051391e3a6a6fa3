//! Laws as data on the host (`docs/control.md`, "Bring your own law"): from
//! the scenario's f64 matrices or sections to the board's f32 law, with
//! every check made before a run ([`board_law`]); and the other way, any law
//! the board runs as one f64 state space ([`LinearLaw`]): what the sampled
//! loop closes, what `mill-host law export` writes.

use nalgebra::{Complex, DMatrix, DVector};

use shared::control::lti::{Entries, LtiConfig, LtiForm, Section, Signal, INPUTS_MAX, SECTIONS_MAX, STATES_MAX};
use shared::control::{Estimator, LawParams};
use shared::Words;

use crate::linalg::eigenvalues;
use crate::scenario::{InputError, LtiSpec};
use crate::text::short_number;

/// How far rounding to f32 may move a pole of the law: this share of the
/// pole's distance to the unit circle (so its decay rate changes by about
/// as much), and never less than [`POLE_FLOOR`].
pub const POLE_SHARE: f64 = 0.02;
/// The least tolerance on a pole's move (f32's resolution near 1 is 6e-8).
pub const POLE_FLOOR: f64 = 1e-6;

/// Relative tolerance between the law's sample time and the control period.
const DT_TOLERANCE: f64 = 1e-9;

/// The board's law of `spec` at control period `period_s`, or the first
/// thing wrong with it: the key or entry and what is allowed.
pub fn board_law(spec: &LtiSpec, period_s: f64) -> Result<LtiConfig, InputError> {
    let bad = |s: String| Err(InputError(s));
    let state_space = spec.a.is_some() || spec.b.is_some() || spec.c.is_some() || spec.d.is_some();
    if spec.sos.is_none() && !state_space {
        return bad("controller.law = lti: needs controller.lti.a, b, c (a state space), controller.lti.sos (sections) or controller.law_file".into());
    }
    let m = spec.inputs.len();
    if m == 0 {
        return bad(format!(
            "controller.lti.inputs: missing: name the law's measurements, e.g. [\"y_m\", \"ydd_m_s2\"] (of {})",
            Signal::WORDS.join(", ")
        ));
    }
    if let Some(dt) = spec.dt {
        if ((dt - period_s) / period_s).abs() > DT_TOLERANCE {
            return bad(format!(
                "controller.lti.dt = {dt}: the law's sample time must be the control period 1 / sim.control_rate_hz = {} s (design the law at {} Hz, or set sim.control_rate_hz = {})",
                short_number(period_s),
                short_number(1.0 / period_s),
                short_number(1.0 / dt)
            ));
        }
    }
    let inputs = Entries::from_slice(&spec.inputs).ok_or_else(|| {
        InputError(format!("controller.lti.inputs: {m} inputs, the board reads at most {INPUTS_MAX}"))
    })?;
    let form = match (&spec.sos, state_space) {
        (Some(_), true) => {
            return bad("controller.lti: give a, b, c (and d) for a state space or sos for sections, not both".into())
        }
        (Some(sos), false) => sections(sos, m)?,
        // Neither was refused above.
        (None, _) => state_space_form(spec, m)?,
    };
    let law = LtiConfig { inputs, gain: spec.gain as f32, form };
    check_rounding(spec, &law)?;
    Ok(law)
}

fn shape(m: &[Vec<f64>]) -> (usize, usize) {
    (m.len(), m.first().map_or(0, Vec::len))
}

/// The rows of `key`, each of `cols` entries, `rows` of them.
fn sized<'a>(key: &str, m: &'a [Vec<f64>], rows: usize, cols: usize, what: &str) -> Result<&'a [Vec<f64>], InputError> {
    let (r, c) = shape(m);
    if r != rows || m.iter().any(|row| row.len() != cols) {
        let ragged = if m.iter().any(|row| row.len() != c) { " with rows of unequal length" } else { "" };
        return Err(InputError(format!("controller.lti.{key} is {r} × {c}{ragged}: must be {rows} × {cols} ({what})")));
    }
    Ok(m)
}

fn state_space_form(spec: &LtiSpec, m: usize) -> Result<LtiForm, InputError> {
    let missing = |k: &str| {
        InputError(format!("controller.lti.{k}: missing (a state space needs a, b and c; d defaults to zero)"))
    };
    let a = spec.a.as_deref().ok_or_else(|| missing("a"))?;
    let b = spec.b.as_deref().ok_or_else(|| missing("b"))?;
    let c = spec.c.as_deref().ok_or_else(|| missing("c"))?;
    let n = a.len();
    if n > STATES_MAX {
        return Err(InputError(format!(
            "controller.lti.a: order {n} exceeds the board's capacity of {STATES_MAX} states (reduce the law, e.g. by balanced truncation)"
        )));
    }
    sized("a", a, n, n, "n × n")?;
    sized("b", b, n, m, "n × len(inputs)")?;
    sized("c", c, 1, n, "1 × n")?;
    let zero = vec![vec![0.0; m]];
    let d = sized("d", spec.d.as_deref().unwrap_or(&zero), 1, m, "1 × len(inputs)")?;
    let flat = |rows: &[Vec<f64>]| -> Vec<f32> { rows.iter().flatten().map(|&x| x as f32).collect() };
    let entries = |k: &str, v: Vec<f32>| {
        // Finite in f64 (the key checked it) but beyond f32's range.
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(InputError(format!("controller.lti.{k}: entry {i} overflows f32 (|x| > 3.4e38)")));
        }
        Ok(v)
    };
    let (fa, fb, fc, fd) =
        (entries("a", flat(a))?, entries("b", flat(b))?, entries("c", flat(c))?, entries("d", flat(d))?);
    // Sizes are within capacity: checked above.
    Ok(LtiForm::StateSpace {
        a: Entries::from_slice(&fa).unwrap_or_default(),
        b: Entries::from_slice(&fb).unwrap_or_default(),
        c: Entries::from_slice(&fc).unwrap_or_default(),
        d: Entries::from_slice(&fd).unwrap_or_default(),
    })
}

fn sections(sos: &[Vec<f64>], m: usize) -> Result<LtiForm, InputError> {
    if m != 1 {
        return Err(InputError(format!("controller.lti.inputs: second-order sections take one input, got {m}")));
    }
    if sos.len() > SECTIONS_MAX {
        return Err(InputError(format!(
            "controller.lti.sos: {} sections exceed the board's capacity of {SECTIONS_MAX} (order {STATES_MAX})",
            sos.len()
        )));
    }
    let mut out: Vec<Section> = Vec::with_capacity(sos.len());
    for (i, row) in sos.iter().enumerate() {
        let &[b0, b1, b2, a0, a1, a2] = row.as_slice() else {
            return Err(InputError(format!(
                "controller.lti.sos[{i}] has {} entries: each section is [b0, b1, b2, a0, a1, a2] (scipy's layout)",
                row.len()
            )));
        };
        if a0 == 0.0 {
            return Err(InputError(format!("controller.lti.sos[{i}][3] = 0: a0 must be nonzero")));
        }
        let s = [b0 / a0, b1 / a0, b2 / a0, a1 / a0, a2 / a0].map(|x| x as f32);
        if s.iter().any(|x| !x.is_finite()) {
            return Err(InputError(format!("controller.lti.sos[{i}]: an entry over a0 overflows f32")));
        }
        out.push(s);
    }
    Ok(LtiForm::Sections(Entries::from_slice(&out).unwrap_or_default()))
}

/// Poles of a discrete law.
type Poles = Vec<Complex<f64>>;

/// The law's poles as written (f64) and as the board runs them (its f32
/// values widened): the state matrix's eigenvalues, or each section's two.
fn poles(spec: &LtiSpec, law: &LtiConfig) -> Option<(Poles, Poles)> {
    match &law.form {
        LtiForm::StateSpace { a, c, .. } => {
            let n = c.len();
            let a64 = spec.a.as_ref()?;
            let wide = DMatrix::from_fn(n, n, |i, j| a64[i][j]);
            let board = DMatrix::from_fn(n, n, |i, j| f64::from(a.as_slice()[i * n + j]));
            Some((eigenvalues(wide)?, eigenvalues(board)?))
        }
        LtiForm::Sections(s) => {
            let mut wide = Vec::new();
            let mut board = Vec::new();
            for (row, sec) in spec.sos.as_ref()?.iter().zip(s.as_slice()) {
                wide.extend(quadratic_roots(row[4] / row[3], row[5] / row[3]));
                board.extend(quadratic_roots(f64::from(sec[3]), f64::from(sec[4])));
            }
            Some((wide, board))
        }
    }
}

/// Roots of z² + a1 z + a2.
fn quadratic_roots(a1: f64, a2: f64) -> [Complex<f64>; 2] {
    let disc = Complex::new(a1 * a1 - 4.0 * a2, 0.0).sqrt();
    [(-a1 + disc) / 2.0, (-a1 - disc) / 2.0]
}

/// Refuses a law whose f32 rounding moves a pole by more than the
/// tolerance ([`POLE_SHARE`], [`POLE_FLOOR`]) or across the unit circle.
fn check_rounding(spec: &LtiSpec, law: &LtiConfig) -> Result<(), InputError> {
    let key = if matches!(law.form, LtiForm::Sections(_)) { "controller.lti.sos" } else { "controller.lti.a" };
    let Some((wide, mut board)) = poles(spec, law) else {
        return Err(InputError(format!(
            "{key}: the law's poles could not be computed (the eigenvalue iteration did not converge)"
        )));
    };
    for p in wide {
        // The nearest pole of the rounded law (poles are matched greedily).
        let Some((i, q)) = board.iter().enumerate().min_by(|x, y| (x.1 - p).norm().total_cmp(&(y.1 - p).norm())) else {
            break;
        };
        let (q, moved) = (*q, (q - p).norm());
        board.swap_remove(i);
        let allowed = (POLE_SHARE * (1.0 - p.norm()).abs()).max(POLE_FLOOR);
        let crossed = (p.norm() < 1.0) != (q.norm() < 1.0) && p.norm() != 1.0;
        if moved > allowed || crossed {
            let why = if crossed {
                "across the unit circle".to_owned()
            } else {
                format!(
                    "by {moved:.2e} (allowed {allowed:.2e}, {:.0} % of its distance to the unit circle)",
                    100.0 * POLE_SHARE
                )
            };
            return Err(InputError(format!(
                "{key}: rounding the law to the board's f32 moves its pole {} {why}: realize it as second-order sections (sos) or in a balanced form",
                complex(p)
            )));
        }
    }
    Ok(())
}

fn complex(p: Complex<f64>) -> String {
    if p.im == 0.0 {
        format!("{:.6}", p.re)
    } else {
        format!("{:.6}{:+.6}j", p.re, p.im)
    }
}

/// The law a retune from outside asks for (`ipc::retune::Retune`): the
/// running law with a new gain, or a law as data, checked as a law file's
/// law is ([`board_law`], then the board's own checks); the running law is
/// what a gain retune changes.
pub fn outside_law(r: &ipc::retune::Retune, running: &LawParams, period_s: f64) -> Result<LawParams, InputError> {
    use ipc::retune::{INPUTS, KIND_GAIN, KIND_SECTIONS, KIND_STATE_SPACE, SECTIONS, STATES};
    let bad = |s: String| Err(InputError(s));
    let law = match r.kind {
        KIND_GAIN if *running == LawParams::Off => return bad("gain: the running law is off: it has no gain".into()),
        KIND_GAIN if !r.gain.is_finite() => return bad(format!("gain = {}: must be finite", r.gain)),
        KIND_GAIN => running.with_gain(r.gain as f32),
        KIND_STATE_SPACE | KIND_SECTIONS => {
            let (n, m, k) = (r.order as usize, r.n_inputs as usize, r.sections as usize);
            if m == 0 || m > INPUTS {
                return bad(format!("n_inputs = {m}: must be 1 to {INPUTS}"));
            }
            let inputs = r.inputs[..m]
                .iter()
                .map(|&i| Signal::ALL.get(i as usize).copied())
                .collect::<Option<Vec<Signal>>>()
                .ok_or_else(|| {
                    InputError(format!("inputs = {:?}: each must be 0 (y_m) to 3 (xdd_m_s2)", &r.inputs[..m]))
                })?;
            let mut spec = LtiSpec { inputs, gain: r.gain, ..LtiSpec::default() };
            if r.kind == KIND_STATE_SPACE {
                if n == 0 || n > STATES {
                    return bad(format!("order {n}: must be 1 to the board's capacity of {STATES} states"));
                }
                let rows = |v: &[f64], cols: usize| v.chunks_exact(cols).map(<[f64]>::to_vec).collect::<Vec<_>>();
                spec.a = Some(rows(&r.a[..n * n], n));
                spec.b = Some(rows(&r.b[..n * m], m));
                spec.c = Some(vec![r.c[..n].to_vec()]);
                spec.d = Some(vec![r.d[..m].to_vec()]);
            } else {
                if k == 0 || k > SECTIONS {
                    return bad(format!("sections = {k}: must be 1 to the board's capacity of {SECTIONS}"));
                }
                spec.sos = Some(r.sos[..k].iter().map(|s| s.to_vec()).collect());
            }
            let finite = [&spec.a, &spec.b, &spec.c, &spec.d, &spec.sos]
                .iter()
                .all(|m| m.as_ref().is_none_or(|rows| rows.iter().flatten().all(|x| x.is_finite())));
            if !finite || !r.gain.is_finite() {
                return bad("an entry is not finite".into());
            }
            LawParams::Lti(board_law(&spec, period_s)?)
        }
        other => return bad(format!("kind {other}: must be 0 (a gain), 1 (a state space) or 2 (sections)")),
    };
    law.check().map_err(|e| InputError(format!("{}: {}", crate::design::key(e.field), e.allowed)))?;
    Ok(law)
}

/// A law the board runs, as one f64 state space on its inputs:
/// x_{k+1} = A x_k + B u_k, demand_k = gain · (C x_k + D u_k).
#[derive(Clone, Debug, PartialEq)]
pub struct LinearLaw {
    /// The measurements u, in order.
    pub inputs: Vec<Signal>,
    /// The gain on the output (c_a, g, or a law as data's gain).
    pub gain: f64,
    /// A, n × n.
    pub a: DMatrix<f64>,
    /// B, n × m.
    pub b: DMatrix<f64>,
    /// C, 1 × n.
    pub c: DMatrix<f64>,
    /// D, 1 × m.
    pub d: DMatrix<f64>,
}

impl LinearLaw {
    /// The law of `params` at period `t` as the board runs it (its f32
    /// values widened), linear: the built-ins' start-up (the first sample
    /// primes the estimator) left out. `None` for no law.
    pub fn of(params: &LawParams, t: f64) -> Option<Self> {
        match params {
            LawParams::Off => None,
            LawParams::Velocity(v) => {
                let g = f64::from(v.gain_n_s_m);
                Some(match v.estimator {
                    Estimator::Observer => {
                        // State (x, v, a_{k−1}), inputs (y, ÿ): predict with the
                        // accelerometer, correct with the probe
                        // (shared::control::velocity); the demand is −c_a·v_{k+1}.
                        let [l1, l2] = v.observer_gains.map(f64::from);
                        // x_p = x + T v + T²(2a + ÿ)/6, v_p = v + T(a + ÿ)/2, e = y − x_p.
                        let xp = [1.0, t, t * t / 3.0, 0.0, t * t / 6.0];
                        let vp = [0.0, 1.0, t / 2.0, 0.0, t / 2.0];
                        let e = [-xp[0], -xp[1], -xp[2], 1.0, -xp[4]];
                        let row = |p: [f64; 5], gain: f64| -> [f64; 5] { core::array::from_fn(|i| p[i] + gain * e[i]) };
                        let x1 = row(xp, l1);
                        let v1 = row(vp, l2 / t);
                        let a1 = [0.0, 0.0, 0.0, 0.0, 1.0];
                        let rows = [x1, v1, a1];
                        Self {
                            inputs: vec![Signal::ProbeY, Signal::AccelY],
                            gain: g,
                            a: DMatrix::from_fn(3, 3, |i, j| rows[i][j]),
                            b: DMatrix::from_fn(3, 2, |i, j| rows[i][3 + j]),
                            c: DMatrix::from_fn(1, 3, |_, j| -v1[j]),
                            d: DMatrix::from_fn(1, 2, |_, j| -v1[3 + j]),
                        }
                    }
                    Estimator::Differentiator => {
                        // State (y_{k−1}, v), input y: Tustin s/(1 + s/ω_d).
                        let wd = std::f64::consts::TAU * f64::from(v.differentiator_hz);
                        let k = 2.0 / t;
                        let (p, q) = (wd * k / (k + wd), (wd - k) / (k + wd));
                        // v_{k+1} = p (y − y_{k−1}) − q v.
                        Self {
                            inputs: vec![Signal::ProbeY],
                            gain: g,
                            a: DMatrix::from_row_slice(2, 2, &[0.0, 0.0, -p, -q]),
                            b: DMatrix::from_row_slice(2, 1, &[1.0, p]),
                            c: DMatrix::from_row_slice(1, 2, &[p, q]),
                            d: DMatrix::from_row_slice(1, 1, &[-p]),
                        }
                    }
                })
            }
            LawParams::DelayedDisplacement(dl) => {
                // State (y_{k−1}, w_{k−1}, w(k−1) … w(k−D)), input y: the
                // Tustin washout w, then the line; the demand g·w(k − D).
                let depth = usize::from(dl.delay_samples);
                let half = std::f64::consts::PI * f64::from(dl.washout_hz) * t;
                let (p, q) = (1.0 / (1.0 + half), (1.0 - half) / (1.0 + half));
                let n = 2 + depth;
                let g = f64::from(dl.gain_n_m);
                let mut a = DMatrix::zeros(n, n);
                let mut b = DMatrix::zeros(n, 1);
                // w_k = p (y − y_{k−1}) + q w_{k−1}.
                b[(0, 0)] = 1.0;
                a[(1, 0)] = -p;
                a[(1, 1)] = q;
                b[(1, 0)] = p;
                let mut c = DMatrix::zeros(1, n);
                let mut d = DMatrix::zeros(1, 1);
                if depth == 0 {
                    c[(0, 0)] = -p;
                    c[(0, 1)] = q;
                    d[(0, 0)] = p;
                } else {
                    // The line's head takes w_k; each slot the one before.
                    a[(2, 0)] = -p;
                    a[(2, 1)] = q;
                    b[(2, 0)] = p;
                    for i in 1..depth {
                        a[(2 + i, 1 + i)] = 1.0;
                    }
                    c[(0, 1 + depth)] = 1.0;
                }
                Some(Self { inputs: vec![Signal::ProbeY], gain: g, a, b, c, d })
            }
            LawParams::Lti(l) => {
                let gain = f64::from(l.gain);
                let inputs = l.inputs.as_slice().to_vec();
                let m = inputs.len();
                let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>();
                Some(match &l.form {
                    LtiForm::StateSpace { a, b, c, d } => {
                        let n = c.len();
                        Self {
                            inputs,
                            gain,
                            a: DMatrix::from_row_slice(n, n, &wide(a.as_slice())),
                            b: DMatrix::from_row_slice(n, m, &wide(b.as_slice())),
                            c: DMatrix::from_row_slice(1, n, &wide(c.as_slice())),
                            d: DMatrix::from_row_slice(1, m, &wide(d.as_slice())),
                        }
                    }
                    LtiForm::Sections(s) => {
                        // Each section in transposed direct form II, states
                        // (z1, z2): y = b0 v + z1, z1' = (b1 − a1 b0) v − a1 z1 + z2,
                        // z2' = (b2 − a2 b0) v − a2 z1; a section's y is the
                        // next one's v.
                        let k = s.len();
                        let n = 2 * k;
                        let mut a = DMatrix::zeros(n, n);
                        let mut b = DMatrix::zeros(n, 1);
                        // v of the current section as a row over (state, input).
                        let mut v_state = DVector::<f64>::zeros(n);
                        let mut v_in = 1.0;
                        for (i, sec) in s.as_slice().iter().enumerate() {
                            let [b0, b1, b2, a1, a2] = sec.map(f64::from);
                            let (z1, z2) = (2 * i, 2 * i + 1);
                            for j in 0..n {
                                a[(z1, j)] = (b1 - a1 * b0) * v_state[j];
                                a[(z2, j)] = (b2 - a2 * b0) * v_state[j];
                            }
                            a[(z1, z1)] -= a1;
                            a[(z1, z2)] += 1.0;
                            a[(z2, z1)] -= a2;
                            b[(z1, 0)] = (b1 - a1 * b0) * v_in;
                            b[(z2, 0)] = (b2 - a2 * b0) * v_in;
                            // y = b0 v + z1 feeds the next section.
                            v_state *= b0;
                            v_state[z1] += 1.0;
                            v_in *= b0;
                        }
                        Self {
                            inputs,
                            gain,
                            a,
                            b,
                            c: DMatrix::from_fn(1, n, |_, j| v_state[j]),
                            d: DMatrix::from_element(1, 1, v_in),
                        }
                    }
                })
            }
        }
    }

    /// States.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// The law as a law file (`controller.lti`'s keys), headed by
    /// `comment` lines. Every number is written to round-trip (f64's
    /// shortest form).
    pub fn to_toml(&self, t: f64, comment: &str) -> String {
        let rows = |m: &DMatrix<f64>| -> String {
            let rows: Vec<String> = (0..m.nrows())
                .map(|i| {
                    format!("[{}]", (0..m.ncols()).map(|j| format!("{:e}", m[(i, j)])).collect::<Vec<_>>().join(", "))
                })
                .collect();
            format!("[\n    {},\n]", rows.join(",\n    "))
        };
        let names: Vec<String> = self.inputs.iter().map(|s| format!("\"{}\"", s.as_str())).collect();
        let mut out = String::new();
        for line in comment.lines() {
            out.push_str(&format!("# {line}\n"));
        }
        out.push_str(&format!("inputs = [{}]\n", names.join(", ")));
        out.push_str(&format!("dt = {t:e}\ngain = {:e}\n", self.gain));
        for (k, m) in [("a", &self.a), ("b", &self.b), ("c", &self.c), ("d", &self.d)] {
            out.push_str(&format!("{k} = {}\n", rows(m)));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::control::{DelayConfig, Law, LawConfig, Measurement, OutputConfig, VelocityConfig};

    fn spec(a: Vec<Vec<f64>>, b: Vec<Vec<f64>>, c: Vec<Vec<f64>>) -> LtiSpec {
        LtiSpec { inputs: vec![Signal::ProbeY], a: Some(a), b: Some(b), c: Some(c), ..LtiSpec::default() }
    }

    /// Each law the board runs and its [`LinearLaw`], on the same inputs
    /// after the built-in's first (priming) sample: the demands agree to
    /// f32 rounding.
    #[test]
    fn the_linear_law_is_the_law_the_board_runs() {
        let t = 1e-4;
        let laws = [
            LawParams::Velocity(VelocityConfig { gain_n_s_m: 2.5e7, ..VelocityConfig::default() }),
            LawParams::Velocity(VelocityConfig {
                gain_n_s_m: 2.5e7,
                estimator: Estimator::Differentiator,
                ..VelocityConfig::default()
            }),
            LawParams::DelayedDisplacement(DelayConfig { gain_n_m: 3.3e9, delay_samples: 11, washout_hz: 5.0 }),
            LawParams::DelayedDisplacement(DelayConfig { gain_n_m: 3.3e9, delay_samples: 0, washout_hz: 5.0 }),
            LawParams::Lti(
                board_law(
                    &LtiSpec {
                        sos: Some(vec![vec![0.5, 0.1, -0.2, 1.0, -1.6, 0.8], vec![1.0, -1.0, 0.0, 2.0, -1.0, 0.2]]),
                        inputs: vec![Signal::ProbeY],
                        gain: 3.0,
                        ..LtiSpec::default()
                    },
                    t,
                )
                .unwrap(),
            ),
        ];
        for params in laws {
            let lin = LinearLaw::of(&params, t).unwrap();
            let output = OutputConfig {
                dc_reject_hz: 0.0,
                ramp_s: 0.0,
                force_limit_n: 1e30,
                rate_limit_n_s: 1e38,
                ..OutputConfig::default()
            };
            let mut board = Law::new(LawConfig { period_s: t as f32, law: params, output }).unwrap();
            let sample = |k: usize| {
                let ph = k as f64 * 0.113;
                Measurement {
                    y_m: (1e-4 * ph.sin()) as f32,
                    ydd_m_s2: (-127.0 * ph.sin()) as f32,
                    ..Measurement::default()
                }
            };
            let u = |m: &Measurement| {
                DVector::from_iterator(lin.inputs.len(), lin.inputs.iter().map(|s| f64::from(s.of(m))))
            };
            // The built-ins prime on the first sample (x = y_0 and a = ÿ_0 for
            // the observer, y_{k−1} = y_0 for the differentiator and the
            // washout); a law as data starts from rest.
            let m0 = sample(0);
            let mut x = DVector::<f64>::zeros(lin.order());
            let first = if let LawParams::Lti(_) = params {
                0
            } else {
                board.step(&m0, true, false);
                x[0] = f64::from(m0.y_m);
                if let LawParams::Velocity(VelocityConfig { estimator: Estimator::Observer, .. }) = params {
                    x[2] = f64::from(m0.ydd_m_s2);
                }
                1
            };
            let mut worst = 0.0f64;
            let mut scale = 0.0f64;
            for k in first..400 {
                let m = sample(k);
                let got = f64::from(board.step(&m, true, false).demand_n);
                let want = lin.gain * (&lin.c * &x + &lin.d * u(&m))[0];
                x = &lin.a * &x + &lin.b * u(&m);
                worst = worst.max((got - want).abs());
                scale = scale.max(want.abs());
            }
            assert!(scale > 0.0 && worst <= 1e-4 * scale, "{params:?}: worst {worst:e} of {scale:e}");
        }
    }

    #[test]
    fn every_shape_and_rate_is_checked_before_the_run() {
        let t = 1e-4;
        let err = |s: &LtiSpec| board_law(s, t).unwrap_err().0;
        let ok = spec(vec![vec![0.5]], vec![vec![1.0]], vec![vec![1.0]]);
        assert!(board_law(&ok, t).is_ok());
        assert_eq!(
            err(&spec(vec![vec![0.5, 0.0]], vec![vec![1.0]], vec![vec![1.0]])),
            "controller.lti.a is 1 × 2: must be 1 × 1 (n × n)"
        );
        assert_eq!(
            err(&spec(vec![vec![0.5]], vec![vec![1.0, 2.0]], vec![vec![1.0]])),
            "controller.lti.b is 1 × 2: must be 1 × 1 (n × len(inputs))"
        );
        assert!(err(&LtiSpec { dt: Some(2e-4), ..ok.clone() })
            .starts_with("controller.lti.dt = 0.0002: the law's sample time must be the control period"));
        assert!(board_law(&LtiSpec { dt: Some(1e-4), ..ok.clone() }, t).is_ok());
        let big = vec![vec![0.0; 17]; 17];
        assert!(err(&spec(big, vec![vec![0.0]; 17], vec![vec![0.0; 17]]))
            .contains("exceeds the board's capacity of 16 states"));
        assert!(err(&LtiSpec { inputs: vec![], ..ok.clone() }).starts_with("controller.lti.inputs: missing"));
        assert!(err(&LtiSpec { sos: Some(vec![vec![1.0; 6]]), ..ok.clone() }).contains("not both"));
        let sos = |rows: Vec<Vec<f64>>| LtiSpec { inputs: vec![Signal::ProbeY], sos: Some(rows), ..LtiSpec::default() };
        assert!(err(&sos(vec![vec![1.0; 5]])).contains("sos[0] has 5 entries"));
        assert_eq!(
            err(&sos(vec![vec![1.0, 0.0, 0.0, 0.0, 0.1, 0.1]])),
            "controller.lti.sos[0][3] = 0: a0 must be nonzero"
        );
        assert!(err(&sos(vec![vec![1.0, 0.0, 0.0, 1.0, 0.0, 0.0]; 9])).contains("9 sections exceed"));
        assert!(err(&LtiSpec {
            inputs: vec![Signal::ProbeY, Signal::AccelY],
            ..sos(vec![vec![1.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
        })
        .contains("take one input, got 2"));
    }

    /// Eight poles at radius 0.99 (four pairs at 0.05 … 0.2 rad, 80–320 Hz
    /// at 10 kHz) as one companion matrix: f32 rounding of its
    /// coefficients moves them by ~0.14 (measured with numpy too); the
    /// same poles as four sections move by 2.4e-7.
    #[test]
    fn a_law_that_f32_rounding_would_move_is_refused() {
        let r = 0.99f64;
        let pairs: Vec<(f64, f64)> = (1..=4).map(|k| (-2.0 * r * (0.05 * k as f64).cos(), r * r)).collect();
        // The product of z² + a1 z + a2, highest power first.
        let mut coeff = vec![1.0];
        for &(a1, a2) in &pairs {
            let mut next = vec![0.0; coeff.len() + 2];
            for (i, c) in coeff.iter().enumerate() {
                next[i] += c;
                next[i + 1] += c * a1;
                next[i + 2] += c * a2;
            }
            coeff = next;
        }
        let mut a = vec![vec![0.0; 8]; 8];
        for j in 0..8 {
            a[0][j] = -coeff[j + 1];
        }
        for (i, row) in a.iter_mut().enumerate().skip(1) {
            row[i - 1] = 1.0;
        }
        let mut b = vec![vec![0.0]; 8];
        b[0][0] = 1.0;
        let companion = spec(a, b, vec![vec![1.0; 8]]);
        let e = board_law(&companion, 1e-4).unwrap_err().0;
        assert!(e.starts_with("controller.lti.a: rounding the law to the board's f32 moves its pole"), "{e}");
        assert!(e.ends_with("realize it as second-order sections (sos) or in a balanced form"), "{e}");
        let sections = LtiSpec {
            inputs: vec![Signal::ProbeY],
            sos: Some(pairs.iter().map(|&(a1, a2)| vec![1.0, 0.0, 0.0, 1.0, a1, a2]).collect()),
            ..LtiSpec::default()
        };
        assert!(board_law(&sections, 1e-4).is_ok());
    }

    /// The export writes what the scenario reads: a built-in as a law file
    /// loads back to the same f64 matrices.
    #[test]
    fn an_exported_law_reads_back() {
        let params = LawParams::Velocity(VelocityConfig { gain_n_s_m: 2.5e7, ..VelocityConfig::default() });
        let lin = LinearLaw::of(&params, 1e-4).unwrap();
        let text = lin.to_toml(1e-4, "velocity law\nexported");
        let dir = std::env::temp_dir().join(format!("mill-lti-export-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("law.toml");
        std::fs::write(&path, &text).unwrap();
        let sc = crate::scenario::Scenario::load(None, &[format!("controller.law_file={}", path.display())]).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(sc.controller.law, shared::control::LawKind::Lti);
        let l = &sc.controller.lti;
        assert_eq!(l.inputs, lin.inputs);
        let a = l.a.as_ref().unwrap();
        assert!((0..3).all(|i| (0..3).all(|j| a[i][j] == lin.a[(i, j)])), "{text}");
        assert_eq!(l.d.as_ref().unwrap()[0][1], lin.d[(0, 1)]);
    }
}
