//! Linear stability of the coupled plant: the linearised Eq. 31 about the
//! equilibrium, state [x, ẋ, y, ẏ, δz],
//!
//! ```text
//! ẍ  = −ω1²x − α1ẋ − β1y − ρ1ẏ − ς1δz                       (Eq. 31, line 1)
//! ÿ  = −β2x − ρ2ẋ − ω2²y − α2ẏ − ς2δz                       (Eq. 31, line 2)
//! δż = (θ/2)ẋ − φδz                                          (Eq. 31, line 3; Eq. 10)
//! ```
//!
//! from the coefficients in use (derived under the chosen neutral-point
//! closure, with any overrides), and its eigenvalues by a balanced Hessenberg
//! reduction and the shifted (Francis double-step) QR iteration: a 5×5 real
//! matrix, no allocation. The cubic terms (ξ, η) do not enter the linear
//! analysis; they decide what happens past the critical speed (`docs/model.md`).

// The matrix algorithms index rows and columns as the textbooks write them.
#![allow(clippy::needless_range_loop)]

use crate::plant::Model;

/// Size of the linearised state.
pub const N: usize = 5;

/// One eigenvalue λ = growth + i·2π·frequency of the linearised plant; a
/// complex pair is one mode (the one with positive imaginary part).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mode {
    /// Re λ (1/s): > 0 grows.
    pub growth_1_s: f64,
    /// Im λ / 2π (Hz), ≥ 0.
    pub frequency_hz: f64,
}

impl Mode {
    /// ζ = −Re λ / |λ| (negative when the mode grows; 1 for a decaying real root).
    pub fn damping_ratio(&self) -> f64 {
        let w = 2.0 * core::f64::consts::PI * self.frequency_hz;
        let mag = libm::hypot(self.growth_1_s, w);
        if mag > 0.0 {
            -self.growth_1_s / mag
        } else {
            0.0
        }
    }

    /// Whether the mode decays.
    pub fn stable(&self) -> bool {
        self.growth_1_s < 0.0
    }
}

/// The modes of the plant, sorted by |λ| (horizontal, vertical, film at the
/// defaults); a pair counts once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Modes {
    list: [Mode; N],
    len: usize,
}

impl Modes {
    /// The modes.
    pub fn as_slice(&self) -> &[Mode] {
        &self.list[..self.len]
    }

    /// Whether every mode decays.
    pub fn stable(&self) -> bool {
        self.as_slice().iter().all(Mode::stable)
    }
}

/// The QR iteration did not converge (30 iterations on one eigenvalue).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NoConvergence;

impl core::fmt::Display for NoConvergence {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("the eigenvalue iteration of the linearised plant did not converge")
    }
}

/// The state matrix of the linearised Eq. 31, state [x, ẋ, y, ẏ, δz].
pub fn state_matrix(model: &Model) -> [[f64; N]; N] {
    let c = &model.modal;
    let film = model.film();
    [
        [0.0, 1.0, 0.0, 0.0, 0.0],
        [-c.omega1_rad_s * c.omega1_rad_s, -c.alpha1_1_s, -c.beta1, -c.rho1, -c.varsigma1],
        [0.0, 0.0, 0.0, 1.0, 0.0],
        [-c.beta2, -c.rho2, -c.omega2_rad_s * c.omega2_rad_s, -c.alpha2_1_s, -c.varsigma2],
        // ∂(θū)/∂ẋ = θ/2 (ū = (u_e + v_R + ẋ)/2, typo 1); the film's own rate −φ.
        [0.0, 0.5 * film.theta_rad, 0.0, 0.0, -film.phi_1_s],
    ]
}

/// The modes of the linearised plant of `model`.
pub fn modes(model: &Model) -> Result<Modes, NoConvergence> {
    let ev = eigenvalues(state_matrix(model))?;
    let mut list = [Mode::default(); N];
    let mut mag = [0.0; N];
    let mut len = 0;
    for (re, im) in ev {
        if im < 0.0 {
            continue;
        }
        list[len] = Mode { growth_1_s: re, frequency_hz: im / (2.0 * core::f64::consts::PI) };
        mag[len] = libm::hypot(re, im);
        len += 1;
    }
    // Insertion sort by |λ|: five entries at most.
    for i in 1..len {
        let mut j = i;
        while j > 0 && mag[j - 1] > mag[j] {
            mag.swap(j - 1, j);
            list.swap(j - 1, j);
            j -= 1;
        }
    }
    Ok(Modes { list, len })
}

/// Eigenvalues (re, im) of a real N×N matrix: balancing, reduction to upper
/// Hessenberg form by stabilised elementary similarity transforms, then the
/// shifted QR iteration (the classical balanc / elmhes / hqr sequence).
pub fn eigenvalues(mut a: [[f64; N]; N]) -> Result<[(f64, f64); N], NoConvergence> {
    balance(&mut a);
    hessenberg(&mut a);
    hqr(&mut a)
}

/// Scales rows and columns by powers of 2 so that their norms match: the
/// plant's entries span 1 … 1e6, which QR alone would resolve poorly.
fn balance(a: &mut [[f64; N]; N]) {
    const RADIX: f64 = 2.0;
    let sqrdx = RADIX * RADIX;
    let mut done = false;
    while !done {
        done = true;
        for i in 0..N {
            let (mut r, mut c) = (0.0, 0.0);
            for j in 0..N {
                if j != i {
                    c += libm::fabs(a[j][i]);
                    r += libm::fabs(a[i][j]);
                }
            }
            if c != 0.0 && r != 0.0 {
                let mut g = r / RADIX;
                let mut f = 1.0;
                let s = c + r;
                while c < g {
                    f *= RADIX;
                    c *= sqrdx;
                }
                g = r * RADIX;
                while c > g {
                    f /= RADIX;
                    c /= sqrdx;
                }
                if (c + r) / f < 0.95 * s {
                    done = false;
                    let g = 1.0 / f;
                    for j in 0..N {
                        a[i][j] *= g;
                    }
                    for row in a.iter_mut() {
                        row[i] *= f;
                    }
                }
            }
        }
    }
}

/// Upper Hessenberg form by Gaussian elimination with pivoting (similarity).
fn hessenberg(a: &mut [[f64; N]; N]) {
    for m in 1..N - 1 {
        let mut x = 0.0;
        let mut i = m;
        for j in m..N {
            if libm::fabs(a[j][m - 1]) > libm::fabs(x) {
                x = a[j][m - 1];
                i = j;
            }
        }
        if i != m {
            for j in (m - 1)..N {
                let t = a[i][j];
                a[i][j] = a[m][j];
                a[m][j] = t;
            }
            for row in a.iter_mut() {
                row.swap(i, m);
            }
        }
        if x != 0.0 {
            for i in (m + 1)..N {
                let mut y = a[i][m - 1];
                if y != 0.0 {
                    y /= x;
                    a[i][m - 1] = y;
                    for j in m..N {
                        a[i][j] -= y * a[m][j];
                    }
                    for row in a.iter_mut() {
                        row[m] += y * row[i];
                    }
                }
            }
        }
    }
    // The multipliers left below the subdiagonal are not part of the form.
    for (i, row) in a.iter_mut().enumerate() {
        for v in row.iter_mut().take(i.saturating_sub(1)) {
            *v = 0.0;
        }
    }
}

fn sign(a: f64, b: f64) -> f64 {
    if b >= 0.0 {
        libm::fabs(a)
    } else {
        -libm::fabs(a)
    }
}

/// Eigenvalues of an upper Hessenberg matrix by the Francis double-shift QR
/// iteration with deflation (exceptional shifts at iterations 10 and 20).
fn hqr(a: &mut [[f64; N]; N]) -> Result<[(f64, f64); N], NoConvergence> {
    let mut wr = [0.0; N];
    let mut wi = [0.0; N];
    let mut anorm = 0.0;
    for (i, row) in a.iter().enumerate() {
        for v in row.iter().skip(i.saturating_sub(1)) {
            anorm += libm::fabs(*v);
        }
    }
    let mut nn = N as isize - 1;
    let mut t = 0.0;
    while nn >= 0 {
        let mut its = 0;
        loop {
            let n = nn as usize;
            // A negligible subdiagonal element splits the matrix.
            let mut l = n;
            while l >= 1 {
                let mut s = libm::fabs(a[l - 1][l - 1]) + libm::fabs(a[l][l]);
                if s == 0.0 {
                    s = anorm;
                }
                if libm::fabs(a[l][l - 1]) + s == s {
                    a[l][l - 1] = 0.0;
                    break;
                }
                l -= 1;
            }
            let mut x = a[n][n];
            if l == n {
                wr[n] = x + t;
                wi[n] = 0.0;
                nn -= 1;
                break;
            }
            let mut y = a[n - 1][n - 1];
            let mut w = a[n][n - 1] * a[n - 1][n];
            if l == n - 1 {
                // A 2×2 block: its pair in closed form.
                let p = 0.5 * (y - x);
                let q = p * p + w;
                let z = libm::sqrt(libm::fabs(q));
                x += t;
                if q >= 0.0 {
                    let z = p + sign(z, p);
                    wr[n - 1] = x + z;
                    wr[n] = if z != 0.0 { x - w / z } else { x + z };
                    wi[n - 1] = 0.0;
                    wi[n] = 0.0;
                } else {
                    wr[n - 1] = x + p;
                    wr[n] = x + p;
                    wi[n - 1] = -z;
                    wi[n] = z;
                }
                nn -= 2;
                break;
            }
            if its == 30 {
                return Err(NoConvergence);
            }
            if its == 10 || its == 20 {
                // Exceptional shift, to break a cycle.
                t += x;
                for (i, row) in a.iter_mut().enumerate().take(n + 1) {
                    row[i] -= x;
                }
                let s = libm::fabs(a[n][n - 1]) + libm::fabs(a[n - 1][n - 2]);
                x = 0.75 * s;
                y = x;
                w = -0.4375 * s * s;
            }
            its += 1;
            // Two consecutive small subdiagonal elements: start the step there.
            let mut m = n - 2;
            let (mut p, mut q, mut r);
            loop {
                let z = a[m][m];
                r = x - z;
                let s = y - z;
                p = (r * s - w) / a[m + 1][m] + a[m][m + 1];
                q = a[m + 1][m + 1] - z - r - s;
                r = a[m + 2][m + 1];
                let s = libm::fabs(p) + libm::fabs(q) + libm::fabs(r);
                p /= s;
                q /= s;
                r /= s;
                if m == l {
                    break;
                }
                let u = libm::fabs(a[m][m - 1]) * (libm::fabs(q) + libm::fabs(r));
                let v = libm::fabs(p) * (libm::fabs(a[m - 1][m - 1]) + libm::fabs(z) + libm::fabs(a[m + 1][m + 1]));
                if u + v == v {
                    break;
                }
                m -= 1;
            }
            for i in (m + 2)..=n {
                a[i][i - 2] = 0.0;
                if i != m + 2 {
                    a[i][i - 3] = 0.0;
                }
            }
            // The double QR step on rows l..n, columns m..n.
            let mut k = m;
            while k < n {
                if k != m {
                    p = a[k][k - 1];
                    q = a[k + 1][k - 1];
                    r = if k != n - 1 { a[k + 2][k - 1] } else { 0.0 };
                    x = libm::fabs(p) + libm::fabs(q) + libm::fabs(r);
                    if x != 0.0 {
                        p /= x;
                        q /= x;
                        r /= x;
                    }
                }
                let s = sign(libm::sqrt(p * p + q * q + r * r), p);
                if s != 0.0 {
                    if k == m {
                        if l != m {
                            a[k][k - 1] = -a[k][k - 1];
                        }
                    } else {
                        a[k][k - 1] = -s * x;
                    }
                    p += s;
                    x = p / s;
                    y = q / s;
                    let z = r / s;
                    q /= p;
                    r /= p;
                    for j in k..=n {
                        let mut pp = a[k][j] + q * a[k + 1][j];
                        if k != n - 1 {
                            pp += r * a[k + 2][j];
                            a[k + 2][j] -= pp * z;
                        }
                        a[k + 1][j] -= pp * y;
                        a[k][j] -= pp * x;
                    }
                    let mmin = if n < k + 3 { n } else { k + 3 };
                    for row in a.iter_mut().take(mmin + 1).skip(l) {
                        let mut pp = x * row[k] + y * row[k + 1];
                        if k != n - 1 {
                            pp += z * row[k + 2];
                            row[k + 2] -= pp * r;
                        }
                        row[k + 1] -= pp * q;
                        row[k] -= pp;
                    }
                }
                k += 1;
            }
        }
    }
    let mut out = [(0.0, 0.0); N];
    for i in 0..N {
        out[i] = (wr[i], wi[i]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::force::NeutralPoint;
    use crate::params::{Lubrication, Mill};
    use crate::plant::CoefficientOverrides;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        libm::fabs(a - b) <= tol * libm::fmax(libm::fabs(b), 1.0)
    }

    /// Decoupled (β = ρ = ς = 0): each axis a damped oscillator,
    /// λ = −α/2 ± i√(ω² − α²/4), and the film −φ, all analytic.
    #[test]
    fn decoupled_plant_has_the_analytic_eigenvalues() {
        let (w1, a1, w2, a2, phi) = (373.6, 13.9, 1128.9, -2.17, 2.65e5);
        let m = [
            [0.0, 1.0, 0.0, 0.0, 0.0],
            [-w1 * w1, -a1, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, -w2 * w2, -a2, 0.0],
            [0.0, 0.0593, 0.0, 0.0, -phi],
        ];
        let ev = eigenvalues(m).unwrap();
        let want = [(-a1 / 2.0, libm::sqrt(w1 * w1 - a1 * a1 / 4.0)), (-a2 / 2.0, libm::sqrt(w2 * w2 - a2 * a2 / 4.0))];
        for (re, im) in want {
            for s in [1.0, -1.0] {
                assert!(
                    ev.iter().any(|&(r, i)| close(r, re, 1e-9) && close(i, s * im, 1e-12)),
                    "{re} ± {im}i not in {ev:?}"
                );
            }
        }
        assert!(ev.iter().any(|&(r, i)| close(r, -phi, 1e-12) && i == 0.0), "{ev:?}");
    }

    /// Coupled, against independent facts: the sum of the eigenvalues is the
    /// trace, and det(A − λI) vanishes at each (complex 5×5 determinant by
    /// Gaussian elimination, relative to the product of the |λ|'s).
    #[test]
    fn coupled_eigenvalues_annihilate_the_characteristic_polynomial() {
        let lub = Lubrication { neutral_point: NeutralPoint::Paper, ..Lubrication::default() };
        let model = Model::new(&Mill::default(), &lub, &CoefficientOverrides::default()).unwrap();
        let a = state_matrix(&model);
        let ev = eigenvalues(a).unwrap();
        let trace: f64 = (0..N).map(|i| a[i][i]).sum();
        let sum: f64 = ev.iter().map(|e| e.0).sum();
        assert!(close(sum, trace, 1e-10), "{sum} vs {trace}");
        for &(re, im) in &ev {
            let mut m = [[(0.0f64, 0.0f64); N]; N];
            for i in 0..N {
                for j in 0..N {
                    m[i][j] = (a[i][j] - if i == j { re } else { 0.0 }, if i == j { -im } else { 0.0 });
                }
            }
            let det = complex_det(m);
            let scale: f64 = ev.iter().map(|&(r, i)| libm::hypot(r - re, i - im) + libm::hypot(r, i)).product();
            assert!(libm::hypot(det.0, det.1) < 1e-9 * scale, "det {det:?} at {re} + {im}i");
        }
    }

    fn complex_det(mut m: [[(f64, f64); N]; N]) -> (f64, f64) {
        let mul = |a: (f64, f64), b: (f64, f64)| (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0);
        let div = |a: (f64, f64), b: (f64, f64)| {
            let d = b.0 * b.0 + b.1 * b.1;
            ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
        };
        let abs = |a: (f64, f64)| libm::hypot(a.0, a.1);
        let mut det = (1.0, 0.0);
        for c in 0..N {
            let p = (c..N).max_by(|&i, &j| abs(m[i][c]).total_cmp(&abs(m[j][c]))).unwrap();
            if p != c {
                m.swap(p, c);
                det = (-det.0, -det.1);
            }
            det = mul(det, m[c][c]);
            if abs(m[c][c]) == 0.0 {
                return (0.0, 0.0);
            }
            for r in (c + 1)..N {
                let f = div(m[r][c], m[c][c]);
                for k in c..N {
                    let t = mul(f, m[c][k]);
                    m[r][k] = (m[r][k].0 - t.0, m[r][k].1 - t.1);
                }
            }
        }
        det
    }

    /// The continuity closure at the defaults: every mode decays, the
    /// vertical one at −α2/2 (the film and x do not feed back into y).
    #[test]
    fn default_plant_is_stable_and_the_literal_one_is_not() {
        let model = Model::new(&Mill::default(), &Lubrication::default(), &CoefficientOverrides::default()).unwrap();
        let modes = modes(&model).unwrap();
        assert_eq!(modes.as_slice().len(), 3);
        assert!(modes.stable());
        let v = modes.as_slice()[1];
        assert!(close(v.growth_1_s, -0.5 * model.modal.alpha2_1_s, 1e-6), "{v:?}");
        let lub = Lubrication { neutral_point: NeutralPoint::Paper, ..Lubrication::default() };
        let model = Model::new(&Mill::default(), &lub, &CoefficientOverrides::default()).unwrap();
        assert!(!modes_of(&model).stable());
    }

    fn modes_of(model: &Model) -> Modes {
        modes(model).unwrap()
    }
}
