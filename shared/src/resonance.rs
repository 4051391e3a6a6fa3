//! Primary resonance by multiple scales (Eqs. 39–43), for either axis.
//!
//! Each axis reduces to a forced, damped Duffing oscillator
//! `q̈ + α q̇ + ω² q + η q³ = F cos((ω + σ)t)` (F in N/kg), whose slow flow is
//! Eqs. 41–42 (typo 11: cos ψ2 in the second line of Eq. 42):
//!
//! ```text
//! a'   = −(α/2) a + F/(2ω) sin ψ
//! a ψ' = σ a − κ a³ + F/(2ω) cos ψ,          κ = 3η/(8ω)
//! ```
//!
//! Its fixed points satisfy Eq. 43, [(α/2)² + (σ − κa²)²] a² = F²/(4ω²): a
//! cubic f(X) in X = a². A fixed point is stable when α > 0 and
//! f'(X) = (σ − κX)(σ − 3κX) + α²/4 > 0 (the Jacobian of the slow flow has
//! trace −α and determinant f'(X)); f'(X) = 0 are the saddle-nodes where the
//! response jumps.

use heapless::Vec;

/// One axis of Eq. 43. All quantities per unit mass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrimaryResonance {
    /// Linear damping α (α1 or α2), 1/s.
    pub alpha_1_s: f64,
    /// Linear natural frequency ω (ω1 or ω2), rad/s.
    pub omega_rad_s: f64,
    /// Cubic stiffness η per unit mass (ξ1 = a6/m1 or η2 = b7/m1), 1/(m²·s²).
    pub cubic_1_m2_s2: f64,
    /// Forcing F = P/m1, m/s².
    pub forcing_m_s2: f64,
}

/// One real root of Eq. 43.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Branch {
    /// Steady amplitude a.
    pub amplitude_m: f64,
    /// Whether the fixed point of the slow flow is stable.
    pub stable: bool,
}

/// A saddle-node (jump) point of the amplitude–frequency curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JumpPoint {
    /// Detuning σ at the saddle-node.
    pub sigma_rad_s: f64,
    /// Amplitude where the stable and unstable branches meet.
    pub amplitude_m: f64,
}

impl PrimaryResonance {
    /// κ = 3η/(8ω): the backbone is σ = κ a².
    pub fn kappa(&self) -> f64 {
        3.0 * self.cubic_1_m2_s2 / (8.0 * self.omega_rad_s)
    }

    fn c(&self) -> f64 {
        let f = self.forcing_m_s2 / (2.0 * self.omega_rad_s);
        f * f
    }

    /// Eq. 43 as the cubic f(X) = κ²X³ − 2σκX² + (σ² + α²/4)X − F²/(4ω²).
    fn f(&self, x: f64, sigma: f64) -> f64 {
        let k = self.kappa();
        let q = sigma * sigma + 0.25 * self.alpha_1_s * self.alpha_1_s;
        ((k * k * x - 2.0 * sigma * k) * x + q) * x - self.c()
    }

    /// f'(X), the determinant of the slow-flow Jacobian.
    fn df(&self, x: f64, sigma: f64) -> f64 {
        let k = self.kappa();
        (sigma - k * x) * (sigma - 3.0 * k * x) + 0.25 * self.alpha_1_s * self.alpha_1_s
    }

    /// Whether the fixed point (a, σ) is stable.
    pub fn is_stable(&self, amplitude_m: f64, sigma_rad_s: f64) -> bool {
        self.alpha_1_s > 0.0 && self.df(amplitude_m * amplitude_m, sigma_rad_s) > 0.0
    }

    /// Backbone σ(a) = 3η a²/(8ω).
    pub fn backbone_sigma(&self, amplitude_m: f64) -> f64 {
        self.kappa() * amplitude_m * amplitude_m
    }

    /// The peak of the curve, on the backbone: a_max = F/(αω) (needs α > 0).
    pub fn peak(&self) -> Option<JumpPoint> {
        if !(self.alpha_1_s > 0.0) {
            return None;
        }
        let a = libm::fabs(self.forcing_m_s2) / (self.alpha_1_s * self.omega_rad_s);
        Some(JumpPoint { sigma_rad_s: self.backbone_sigma(a), amplitude_m: a })
    }

    /// Every real root a > 0 of Eq. 43 at detuning σ, smallest first.
    pub fn roots(&self, sigma_rad_s: f64) -> Vec<Branch, 3> {
        let mut out = Vec::new();
        let sigma = sigma_rad_s;
        let c = self.c();
        if !(c > 0.0) || !sigma.is_finite() {
            return out;
        }
        let k = self.kappa();
        let alpha2 = self.alpha_1_s * self.alpha_1_s;
        // Breakpoints: 0, the critical points of f (where it turns), an upper bound.
        let mut cuts: Vec<f64, 4> = Vec::new();
        let _ = cuts.push(0.0);
        let disc = 4.0 * sigma * sigma - 3.0 * alpha2;
        if k != 0.0 && disc > 0.0 {
            let r = libm::fabs(k) * libm::sqrt(disc);
            for x in [(4.0 * sigma * k - r) / (6.0 * k * k), (4.0 * sigma * k + r) / (6.0 * k * k)] {
                if x > 0.0 {
                    let _ = cuts.push(x);
                }
            }
        }
        let upper = self.upper_bound(sigma);
        if !(upper > 0.0) {
            return out;
        }
        let _ = cuts.push(upper);
        for w in cuts.windows(2) {
            let (lo, hi) = (w[0], libm::fmin(w[1], upper));
            if !(hi > lo) {
                continue;
            }
            let (flo, fhi) = (self.f(lo, sigma), self.f(hi, sigma));
            if flo == 0.0 && lo > 0.0 {
                // A double root at a critical point: the saddle-node itself.
                push_root(&mut out, self, lo, sigma);
                continue;
            }
            if (flo < 0.0) != (fhi < 0.0) || fhi == 0.0 {
                let x = bisect(|x| self.f(x, sigma), lo, hi, flo);
                push_root(&mut out, self, x, sigma);
            }
        }
        out
    }

    /// An X beyond every root: (α²/4)X ≤ F²/(4ω²) bounds the roots when α ≠ 0;
    /// otherwise grow until f > 0 (f is a cubic with positive leading term).
    fn upper_bound(&self, sigma: f64) -> f64 {
        let c = self.c();
        let alpha2 = self.alpha_1_s * self.alpha_1_s;
        let mut x = if alpha2 > 0.0 {
            4.0 * c / alpha2 * (1.0 + 1e-9)
        } else {
            let q = sigma * sigma;
            if q > 0.0 {
                c / q
            } else {
                libm::cbrt(c / (self.kappa() * self.kappa()))
            }
        };
        for _ in 0..200 {
            if self.f(x, sigma) > 0.0 {
                return x;
            }
            x *= 2.0;
        }
        f64::NAN
    }

    /// The two saddle-nodes bounding the three-root interval, by σ; `None`
    /// when the curve is single-valued: a jump needs |κ|·F²/(4ω²) > α³/√27.
    pub fn jump_points(&self) -> Option<[JumpPoint; 2]> {
        let k = self.kappa();
        let c = self.c();
        let a = self.alpha_1_s;
        if k == 0.0 || !(a > 0.0) || !(c > 0.0) || 27.0 * k * k * c * c <= a * a * a * a * a * a {
            return None;
        }
        // dσ/dX = 0 along σ = κX ± √(C/X − α²/4) gives q(X) = κ²α²X⁴ − 4κ²CX³ + C² = 0,
        // with one root on each side of its minimum at X = 3C/α².
        let q = |x: f64| ((k * k * a * a * x - 4.0 * k * k * c) * x * x) * x + c * c;
        let xm = 3.0 * c / (a * a);
        let xmax = 4.0 * c / (a * a);
        let x1 = bisect(q, 0.0, xm, q(0.0));
        let x2 = bisect(q, xm, xmax, q(xm));
        let point = |x: f64| JumpPoint { sigma_rad_s: k * x + c / (2.0 * k * x * x), amplitude_m: libm::sqrt(x) };
        let (p1, p2) = (point(x1), point(x2));
        Some(if p1.sigma_rad_s <= p2.sigma_rad_s { [p1, p2] } else { [p2, p1] })
    }
}

fn push_root(out: &mut Vec<Branch, 3>, r: &PrimaryResonance, x: f64, sigma: f64) {
    let a = libm::sqrt(x);
    if out.last().is_some_and(|b| b.amplitude_m == a) {
        return;
    }
    let _ = out.push(Branch { amplitude_m: a, stable: r.is_stable(a, sigma) });
}

/// Bisection to round-off on a bracketing interval; deterministic.
fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64, flo: f64) -> f64 {
    let neg_lo = flo < 0.0;
    for _ in 0..2000 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        let fm = f(mid);
        if fm == 0.0 {
            return mid;
        }
        if (fm < 0.0) == neg_lo {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vertical axis of the 1780 mill with the paper's b7 = 1.87e16 N/m³
    /// and P2 = 7.7e5 N (docs/paper-notes.md §2).
    fn jump_case() -> PrimaryResonance {
        let m = 1.44e5;
        PrimaryResonance {
            alpha_1_s: 8.65e5 / m,
            omega_rad_s: libm::sqrt(1.8e11 / m),
            cubic_1_m2_s2: 1.87e16 / m,
            forcing_m_s2: 7.7e5 / m,
        }
    }

    #[test]
    fn peak_lies_on_the_backbone_at_f_over_alpha_omega() {
        let r = jump_case();
        let peak = r.peak().unwrap();
        assert!((peak.amplitude_m - 0.8e-3).abs() < 0.01e-3, "{}", peak.amplitude_m);
        let roots = r.roots(peak.sigma_rad_s);
        let top = roots.last().unwrap();
        assert!((top.amplitude_m / peak.amplitude_m - 1.0).abs() < 1e-6);
        assert!(top.stable);
        // No root anywhere exceeds the peak.
        for i in -300..300 {
            for b in r.roots(i as f64) {
                assert!(b.amplitude_m <= peak.amplitude_m * (1.0 + 1e-9));
            }
        }
    }

    #[test]
    fn linear_limit_is_the_harmonic_oscillator() {
        let r = PrimaryResonance { cubic_1_m2_s2: 0.0, ..jump_case() };
        for sigma in [-40.0, -3.0, 0.0, 2.5, 17.0] {
            let roots = r.roots(sigma);
            assert_eq!(roots.len(), 1);
            let want =
                r.forcing_m_s2 / (2.0 * r.omega_rad_s * libm::sqrt(sigma * sigma + 0.25 * r.alpha_1_s * r.alpha_1_s));
            assert!((roots[0].amplitude_m / want - 1.0).abs() < 1e-12);
            assert!(roots[0].stable);
        }
        assert!(r.jump_points().is_none());
    }

    #[test]
    fn three_roots_exactly_on_the_jump_interval_middle_unstable() {
        let r = jump_case();
        let [lo, hi] = r.jump_points().unwrap();
        // Both saddle-nodes satisfy Eq. 43 and f' = 0.
        for p in [lo, hi] {
            let x = p.amplitude_m * p.amplitude_m;
            let scale = r.c();
            assert!(r.f(x, p.sigma_rad_s).abs() < 1e-9 * scale);
            assert!(r.df(x, p.sigma_rad_s).abs() < 1e-6 * r.alpha_1_s * r.alpha_1_s);
        }
        let n = 400;
        for i in 0..=n {
            let sigma = -20.0 + 80.0 * i as f64 / n as f64;
            let roots = r.roots(sigma);
            let inside = sigma > lo.sigma_rad_s && sigma < hi.sigma_rad_s;
            assert_eq!(roots.len(), if inside { 3 } else { 1 }, "σ = {sigma}");
            if inside {
                assert!(roots[0].stable && !roots[1].stable && roots[2].stable);
            } else {
                assert!(roots[0].stable);
            }
        }
    }

    #[test]
    fn jump_threshold_matches_the_model_notes() {
        // docs/paper-notes.md §2: three-valued once the peak exceeds about 0.33 mm.
        let base = jump_case();
        let at_peak = |a: f64| PrimaryResonance { forcing_m_s2: a * base.alpha_1_s * base.omega_rad_s, ..base };
        assert!(at_peak(0.32e-3).jump_points().is_none());
        assert!(at_peak(0.34e-3).jump_points().is_some());
        // With b7 = 1.87e14 the same peak stays single-valued up to about 3.3 mm.
        let weak = |a: f64| PrimaryResonance { cubic_1_m2_s2: 1.87e14 / 1.44e5, ..at_peak(a) };
        assert!(weak(3.2e-3).jump_points().is_none());
        assert!(weak(3.4e-3).jump_points().is_some());
    }

    #[test]
    fn softening_bends_the_other_way() {
        let r = PrimaryResonance { cubic_1_m2_s2: -jump_case().cubic_1_m2_s2, ..jump_case() };
        let peak = r.peak().unwrap();
        assert!(peak.sigma_rad_s < 0.0);
        let [lo, hi] = r.jump_points().unwrap();
        assert!(hi.sigma_rad_s < 0.0 && lo.sigma_rad_s < hi.sigma_rad_s);
    }

    #[test]
    fn negative_damping_has_no_stable_branch() {
        let r = PrimaryResonance { alpha_1_s: -1.0, ..jump_case() };
        for sigma in [-10.0, 0.0, 10.0, 40.0] {
            assert!(r.roots(sigma).iter().all(|b| !b.stable));
        }
        assert!(r.peak().is_none());
    }
}
