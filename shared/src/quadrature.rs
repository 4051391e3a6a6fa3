//! Gauss–Legendre quadrature with the nodes computed once, at construction.
//!
//! The slab integrals of the rolling force (Eqs. 22–23) are smooth on each side
//! of the neutral point, so a fixed Gauss rule per zone converges geometrically;
//! `docs/model.md` gives the measured error against the order.

/// An `N`-point Gauss–Legendre rule on [−1, 1].
#[derive(Clone, Copy, Debug)]
pub struct GaussLegendre<const N: usize> {
    nodes: [f64; N],
    weights: [f64; N],
}

impl<const N: usize> GaussLegendre<N> {
    /// Computes the nodes by Newton iteration on the Legendre polynomial P_N.
    pub fn new() -> Self {
        assert!(N >= 1, "a quadrature rule needs at least one node");
        let mut nodes = [0.0; N];
        let mut weights = [0.0; N];
        let n = N as f64;
        for i in 0..N.div_ceil(2) {
            // Tricomi's initial guess, then Newton to machine precision.
            let mut x = libm::cos(core::f64::consts::PI * (i as f64 + 0.75) / (n + 0.5));
            let mut dp = 0.0;
            for _ in 0..100 {
                let (p, d) = legendre(N, x);
                dp = d;
                let dx = p / d;
                x -= dx;
                if libm::fabs(dx) < 1e-16 {
                    break;
                }
            }
            let (_, d) = legendre(N, x);
            dp = if d != 0.0 { d } else { dp };
            let w = 2.0 / ((1.0 - x * x) * dp * dp);
            nodes[i] = -x;
            weights[i] = w;
            nodes[N - 1 - i] = x;
            weights[N - 1 - i] = w;
        }
        Self { nodes, weights }
    }

    /// Integrates `f` over [a, b].
    #[inline]
    pub fn integrate(&self, a: f64, b: f64, mut f: impl FnMut(f64) -> f64) -> f64 {
        let half = 0.5 * (b - a);
        let mid = 0.5 * (a + b);
        let mut sum = 0.0;
        for k in 0..N {
            sum += self.weights[k] * f(mid + half * self.nodes[k]);
        }
        sum * half
    }

    /// Nodes on [−1, 1].
    pub fn nodes(&self) -> &[f64; N] {
        &self.nodes
    }

    /// Weights matching [`Self::nodes`].
    pub fn weights(&self) -> &[f64; N] {
        &self.weights
    }
}

impl<const N: usize> Default for GaussLegendre<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// P_n(x) and P_n'(x) by the three-term recurrence.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    if n == 0 {
        return (1.0, 0.0);
    }
    for k in 2..=n {
        let k = k as f64;
        let p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    let n = n as f64;
    (p1, n * (x * p1 - p0) / (x * x - 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_for_polynomials_up_to_degree_2n_minus_1() {
        let g = GaussLegendre::<5>::new();
        for deg in 0..10 {
            let got = g.integrate(0.0, 2.0, |x| libm::pow(x, deg as f64));
            let want = libm::pow(2.0, deg as f64 + 1.0) / (deg as f64 + 1.0);
            assert!((got - want).abs() < 1e-13 * want, "degree {deg}: {got} vs {want}");
        }
    }

    #[test]
    fn weights_sum_to_two_and_nodes_are_symmetric() {
        let g = GaussLegendre::<8>::new();
        let s: f64 = g.weights().iter().sum();
        assert!((s - 2.0).abs() < 1e-14);
        for k in 0..8 {
            assert_eq!(g.nodes()[k], -g.nodes()[7 - k]);
        }
    }

    #[test]
    fn odd_order_has_a_node_at_zero() {
        let g = GaussLegendre::<7>::new();
        assert!(g.nodes()[3].abs() < 1e-15);
        let got = g.integrate(-1.0, 1.0, libm::exp);
        assert!((got - (libm::exp(1.0) - libm::exp(-1.0))).abs() < 1e-14);
    }
}
