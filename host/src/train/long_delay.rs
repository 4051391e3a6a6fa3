//! The characteristic roots of a train with one delayed output (two stands,
//! one interstand span) at any transport time, without the collocation,
//! whose order grows as the delay (docs/model.md §3.11.1).
//!
//! With one delayed output of rank one, w = C x into B, the determinant of
//! (D2) factors through the loop's gain G:
//!
//! ```text
//! det Δ(λ) = det(λI − A0) · (1 − e^{−λT} G(λ)),  G(λ) = C (λI − A0)⁻¹ B      (L1)
//! ```
//!
//! so off A0's spectrum a root satisfies e^{λT} = G(λ). On a long delay
//! (Lichtner, Wolfrum & Yanchuk, "The spectrum of delay differential
//! equations with large delay", SIAM J. Math. Anal. 43 (2011) 788–802) the
//! roots with A0 stable lie on the pseudo-continuous spectrum
//!
//! ```text
//! λ ≈ iω + ln|G(iω)| / T,   ωT − arg G(iω) = 2πm,   m integer               (L2)
//! ```
//!
//! spaced 2π/T apart along the axis. The train is stable at every long
//! enough delay iff A0 is stable and |G(iω)| < 1 for every ω, and it grows
//! at about max ln|G| / T otherwise (L3). Each root of (L2) near the peaks of
//! |G| (and each eigenvalue of A0, which a root follows when A0 itself is
//! unstable) seeds Newton on (D2) (`dde::refine`): the roots are exact, and
//! the asymptote is only where they start.

use nalgebra::{Complex, DMatrix, DVector};

use crate::dde::{self, DelaySystem};

/// A loop with one delayed output, closed through its delay T: what the
/// root-finder needs of it. [`Continuous`] is (L1) itself; a sampled loop
/// with a law on a stand (`super::control`) has its own G (L5).
pub trait DelayLoop {
    /// The transport time T.
    fn delay_s(&self) -> f64;
    /// G(s) and G′(s); `None` at a pole.
    fn gain(&self, s: Complex<f64>) -> Option<(Complex<f64>, Complex<f64>)>;
    /// G's poles (the undelayed loop's modes), upper half plane.
    fn poles(&self) -> Vec<Complex<f64>>;
    /// The plant's state at a tick boundary of the solution e^{λt} at a
    /// root `s`, scaled so that its delayed output is 1 now (at a root,
    /// C·mode = e^{sT}): where a time domain starts to excite that root
    /// alone.
    fn mode(&self, s: Complex<f64>) -> Option<DVector<Complex<f64>>>;
}

/// The train's own delay system with one delayed output (L1).
pub struct Continuous<'a>(pub &'a DelaySystem);

impl DelayLoop for Continuous<'_> {
    fn delay_s(&self) -> f64 {
        self.0.delayed.first().map_or(f64::NAN, |d| d.delay_s)
    }

    fn gain(&self, s: Complex<f64>) -> Option<(Complex<f64>, Complex<f64>)> {
        loop_gain(self.0, s)
    }

    fn poles(&self) -> Vec<Complex<f64>> {
        crate::linalg::eigenvalues(self.0.a0.clone()).unwrap_or_default().into_iter().filter(|l| l.im >= 0.0).collect()
    }

    /// (sI − A0)⁻¹ B: Δ(s)'s null vector at a root of (L1).
    fn mode(&self, s: Complex<f64>) -> Option<DVector<Complex<f64>>> {
        let d = self.0.delayed.first()?;
        let mut m: DMatrix<Complex<f64>> = self.0.a0.map(|v| Complex::new(-v, 0.0));
        for i in 0..m.nrows() {
            m[(i, i)] += s;
        }
        m.lu().solve(&d.input.column(0).map(|v| Complex::new(v, 0.0)))
    }
}

/// G(s) and G′(s) = −C (sI − A0)⁻² B of the system's one delayed output
/// (L1); `None` at an eigenvalue of A0.
pub fn loop_gain(sys: &DelaySystem, s: Complex<f64>) -> Option<(Complex<f64>, Complex<f64>)> {
    let d = sys.delayed.first()?;
    let n = sys.a0.nrows();
    let mut m: DMatrix<Complex<f64>> = sys.a0.map(|v| Complex::new(-v, 0.0));
    for i in 0..n {
        m[(i, i)] += s;
    }
    let lu = m.lu();
    let b: DVector<Complex<f64>> = d.input.column(0).map(|v| Complex::new(v, 0.0));
    let x = lu.solve(&b)?;
    let x2 = lu.solve(&x)?;
    let c: DVector<Complex<f64>> = d.output.row(0).transpose().map(|v| Complex::new(v, 0.0));
    let (g, dg) = (c.dot(&x), -c.dot(&x2));
    (g.re.is_finite() && g.im.is_finite()).then_some((g, dg))
}

/// A local maximum of |G(iω)| over the band.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Peak {
    /// ω at the maximum, rad/s.
    pub omega_rad_s: f64,
    /// G(iω) there.
    pub gain: Complex<f64>,
}

/// Grid points over the band for the scan of |G(iω)|: 0.05 rad/s apart at
/// the stands' modes (half-power widths of tens of rad/s), then refined.
const SCAN_POINTS: usize = 40_000;

/// The local maxima of |G(iω)| over ω ∈ [0, band], largest first (ω = 0
/// counts when |G| falls from it).
pub fn peaks(sys: &impl DelayLoop, band_rad_s: f64) -> Vec<Peak> {
    let at = |w: f64| sys.gain(Complex::new(0.0, w)).map_or(0.0, |(g, _)| g.norm());
    let h = band_rad_s / SCAN_POINTS as f64;
    let values: Vec<f64> = (0..=SCAN_POINTS).map(|i| at(i as f64 * h)).collect();
    let mut found = Vec::new();
    for i in 0..=SCAN_POINTS {
        let left = if i == 0 { f64::NEG_INFINITY } else { values[i - 1] };
        let right = values.get(i + 1).copied().unwrap_or(f64::NEG_INFINITY);
        if values[i] > left && values[i] >= right {
            // Golden section on the bracket to 1e-9 rad/s.
            let (mut a, mut b) = (((i as f64) - 1.0).max(0.0) * h, ((i as f64) + 1.0).min(SCAN_POINTS as f64) * h);
            let r = 0.5 * (5f64.sqrt() - 1.0);
            while b - a > 1e-9 {
                let (c, d) = (b - r * (b - a), a + r * (b - a));
                if at(c) >= at(d) {
                    b = d;
                } else {
                    a = c;
                }
            }
            let w = 0.5 * (a + b);
            if let Some((g, _)) = sys.gain(Complex::new(0.0, w)) {
                found.push(Peak { omega_rad_s: w, gain: g });
            }
        }
    }
    found.sort_by(|a, b| b.gain.norm().total_cmp(&a.gain.norm()));
    found
}

/// Peaks whose chains seed Newton, and how far along the axis on either
/// side of each peak (the stands' half-power widths are tens of rad/s;
/// far from the axis a chain's rightmost root moves from its peak).
const SEED_PEAKS: usize = 4;
const SEED_HALF_WIDTH_RAD_S: f64 = 60.0;

/// Fixed-point steps along a chain from the axis: λ ← (ln G(λ) + 2πik)/T,
/// k keeping Im λ where it was ((L2) off the axis; a contraction where
/// |G′/G| < T, true near the modes on these delays).
const CHAIN_STEPS: usize = 12;

/// A chain member of (L2) from `start` on the axis, moved off it by
/// [`CHAIN_STEPS`] (Newton then finishes it).
fn chain_member(sys: &impl DelayLoop, delay: f64, start: Complex<f64>) -> Option<Complex<f64>> {
    let mut l = start;
    for _ in 0..CHAIN_STEPS {
        let log = sys.gain(l)?.0.ln();
        let k = ((l.im * delay - log.im) / std::f64::consts::TAU).round();
        l = (log + Complex::new(0.0, std::f64::consts::TAU * k)) / delay;
    }
    (l.re.is_finite() && l.im.is_finite()).then_some(l)
}

/// A system with one delayed output at its delay: the peaks of its loop's
/// gain, the asymptote (L3) and the rightmost root.
#[derive(Clone, Debug)]
pub struct LongDelay {
    /// Local maxima of |G(iω)| over the band, largest first.
    pub peaks: Vec<Peak>,
    /// ln max|G(iω)| / T, 1/s: the rightmost growth as T → ∞ (L3).
    pub asymptote_1_s: f64,
    /// The rightmost root with |Im λ| ≤ band, after Newton on (D2).
    pub root: dde::Root,
}

/// Why [`analyse`] found no root.
#[derive(Clone, Debug, PartialEq)]
pub enum LongDelayError {
    /// Not exactly one delayed output.
    Outputs(usize),
    /// |G(iω)| has no maximum on the band (A0 singular on the whole axis).
    NoPeak,
    /// No seed's Newton converged to a root inside the band.
    NoRoot { tried: usize },
}

impl std::fmt::Display for LongDelayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Outputs(n) => write!(f, "the long-delay roots need one delayed output (two stands), not {n}"),
            Self::NoPeak => write!(f, "the loop's gain has no maximum on the band"),
            Self::NoRoot { tried } => {
                write!(f, "Newton converged from none of {tried} seeds of the long-delay spectrum")
            }
        }
    }
}

/// A0's eigenvalues this far left of the axis (1/s) seed no roots: their
/// neighbours are the chains' business.
const POLE_REACH_1_S: f64 = 50.0;

/// Branches of Lambert's W on either side of the principal one.
const POLE_BRANCHES: i64 = 4;

/// Roots near a pole p of G with residue r: (λ − p)e^{λT} ≈ r, so
/// λ = p + W_k(rT e^{−pT})/T over branches k of Lambert's W (L4): where a
/// mode of A0 lies near or right of the axis, G's peak there is no chain's.
fn near_pole(sys: &impl DelayLoop, delay: f64, pole: Complex<f64>) -> Vec<Complex<f64>> {
    let offset = 1e-7 * pole.norm().max(1.0);
    let Some((g, _)) = sys.gain(pole + offset) else { return Vec::new() };
    let z = g * offset * delay * (-pole * delay).exp();
    (-POLE_BRANCHES..=POLE_BRANCHES).filter_map(|k| lambert_w(z, k)).map(|w| pole + w / delay).collect()
}

/// Branch k of Lambert's W (w e^w = z) by Halley's iteration from the
/// asymptotic start ln z + 2πik − ln(ln z + 2πik) (z itself on the
/// principal branch near 0).
fn lambert_w(z: Complex<f64>, k: i64) -> Option<Complex<f64>> {
    let l1 = z.ln() + Complex::new(0.0, std::f64::consts::TAU * k as f64);
    let mut w = if k == 0 && z.norm() < 1.0 { z } else { l1 - l1.ln() };
    for _ in 0..50 {
        let e = w.exp();
        let f = w * e - z;
        let step = f / (e * (w + 1.0) - (w + 2.0) * f / (2.0 * w + 2.0));
        if !(step.re.is_finite() && step.im.is_finite()) {
            return None;
        }
        w -= step;
        if step.norm() <= 1e-14 * w.norm().max(1.0) {
            break;
        }
    }
    (w.re.is_finite() && w.im.is_finite()).then_some(w)
}

/// Newton on the scalar form of (L1), f(λ) = e^{λT}/G(λ) − 1 (analytic at
/// A0's eigenvalues, where G has its poles), f′ = (f + 1)(T − G′/G); a root
/// when the step falls below 1e-13 |λ| and |f| ≤ 1e-9 (its `residual`).
/// The system's own matrix norm, about 1e14 from the tensions' units, makes
/// (D2)'s bordered Newton accept points that are no roots here.
fn newton(sys: &impl DelayLoop, delay: f64, seed: Complex<f64>) -> Option<dde::Root> {
    let mut l = seed;
    for _ in 0..NEWTON_STEPS {
        let (g, dg) = sys.gain(l)?;
        let q = (l * delay).exp() / g;
        let step = (q - 1.0) / (q * (delay - dg / g));
        if !(step.re.is_finite() && step.im.is_finite()) {
            return None;
        }
        l -= step;
        if step.norm() <= 1e-13 * l.norm().max(1.0) {
            let (g, _) = sys.gain(l)?;
            let residual = ((l * delay).exp() / g - 1.0).norm();
            return (residual <= 1e-9).then_some(dde::Root { value: l, residual, converged: true });
        }
    }
    None
}

const NEWTON_STEPS: usize = 60;

/// Peaks, asymptote and the rightmost root with |Im λ| ≤ band of the train's
/// delay system with one delayed output, at any delay.
pub fn analyse(sys: &DelaySystem, band_rad_s: f64) -> Result<LongDelay, LongDelayError> {
    match sys.delayed.len() {
        1 => analyse_loop(&Continuous(sys), band_rad_s),
        n => Err(LongDelayError::Outputs(n)),
    }
}

/// [`analyse`] of any loop with one delay.
pub fn analyse_loop(sys: &impl DelayLoop, band_rad_s: f64) -> Result<LongDelay, LongDelayError> {
    let delay = sys.delay_s();
    let peaks = peaks(sys, band_rad_s);
    let top = peaks.first().ok_or(LongDelayError::NoPeak)?;
    let asymptote_1_s = top.gain.norm().ln() / delay;
    let mut seeds: Vec<Complex<f64>> = Vec::new();
    let side = (SEED_HALF_WIDTH_RAD_S * delay / std::f64::consts::TAU).ceil() as i64;
    for p in peaks.iter().take(SEED_PEAKS) {
        let m0 = ((p.omega_rad_s * delay - p.gain.arg()) / std::f64::consts::TAU).round() as i64;
        for m in m0 - side..=m0 + side {
            let w = (p.gain.arg() + std::f64::consts::TAU * m as f64) / delay;
            if let Some(s) = chain_member(sys, delay, Complex::new(0.0, w)) {
                seeds.push(Complex::new(s.re, s.im.abs()));
            }
        }
    }
    for pole in sys.poles() {
        if pole.im <= band_rad_s && pole.re > -POLE_REACH_1_S {
            seeds.extend(near_pole(sys, delay, pole));
        }
    }
    let tried = seeds.len();
    let root = seeds
        .into_iter()
        .filter_map(|s| newton(sys, delay, s))
        .filter(|r| r.value.im.abs() <= band_rad_s)
        .map(|r| dde::Root { value: Complex::new(r.value.re, r.value.im.abs()), ..r })
        .reduce(|a, b| if b.value.re > a.value.re { b } else { a })
        .ok_or(LongDelayError::NoRoot { tried })?;
    Ok(LongDelay { peaks, asymptote_1_s, root })
}
