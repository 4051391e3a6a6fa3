//! Dense linear algebra the loop's analyses share (nalgebra underneath).

use nalgebra::{Complex, DMatrix};

/// Eigenvalues of a real square matrix: diagonal balancing by powers of two
/// (exact; the state mixes metres and meganewtons), then nalgebra's real Schur
/// form.
pub fn eigenvalues(mut m: DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let n = m.nrows();
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    // Parlett–Reinsch: scale row and column i until their norms balance.
    for _ in 0..100 {
        let mut done = true;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += m[(j, i)].abs();
                    r += m[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let mut f = 1.0;
            let s = c + r;
            while c < r / 2.0 {
                c *= 2.0;
                r /= 2.0;
                f *= 2.0;
            }
            while c >= r * 2.0 {
                c /= 2.0;
                r *= 2.0;
                f /= 2.0;
            }
            if (c + r) < 0.95 * s {
                done = false;
                for j in 0..n {
                    m[(i, j)] /= f;
                    m[(j, i)] *= f;
                }
            }
        }
        if done {
            break;
        }
    }
    let schur = nalgebra::Schur::try_new(m, f64::EPSILON, 10_000)?;
    Some(schur.complex_eigenvalues().iter().copied().collect())
}
