//! A train of stands (`mill.stands`, docs/model.md §3.11): each stand is the
//! full plant of `crate::plant` (today's model), the spans between them carry
//! their tensions and the thickness a stand leaves.
//!
//! ```text
//! span 0 (payoff → stand 0):     dσ_0/dt = (E/L_0)(δu_e,0)                          (Eq. S1)
//! span k (stand k−1 → stand k):  dσ_k/dt = (E/L_k)(δu_e,k − δu_d,k−1)               (Eq. S3)
//! span n (stand n−1 → coiler):   dσ_n/dt = (E/L_n)(−δu_d,n−1)                       (Eq. S2)
//! δy_e,k(t) = δh_k−1(t − T_k),   δh = 2 y_c,   T_k = L_k / u_d,k−1                  (Eq. S4)
//! ```
//!
//! δu are the strip speeds' deviations from the steady ones (which the mill's
//! speed setup matches across each span: u_d,k−1 = u_e,k); stand k rolls with
//! span k's tension behind it and span k+1's ahead (Eq. 7 at both ends). The
//! exit thickness reaches the next stand after the span's transport time at
//! the steady exit speed (the speed's own fluctuation would move the delay
//! at second order), through a [`DelayLine`]. The train steps all stands and
//! spans in one integration (RK4 for the mechanics and spans, the exact
//! exponential for each stand's film, as `crate::plant` does), so a span's
//! rate always sees both its stands at the same stage.

use heapless::Vec;

use crate::delay::{DelayLine, TooLong};
use crate::plant::{Plant, PlantError, State};

/// The most stands a train holds (a finishing train's F1–F7).
pub const STANDS_MAX: usize = 7;
/// Spans: one behind each stand and one after the last.
pub const SPANS_MAX: usize = STANDS_MAX + 1;
/// Each stand's part of the linear state: x, ẋ, y, ẏ, z.
pub const STAND_STATES: usize = 5;
/// The largest linear state: every stand's and every span's tension.
pub const LINEAR_MAX: usize = STAND_STATES * STANDS_MAX + SPANS_MAX;

/// Why a train could not be built or stepped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TrainError {
    /// A stand's plant failed (the stand's index).
    Stand(usize, PlantError),
    /// A span's delay line is shorter than its transport time.
    Transport(usize, TooLong),
    /// The parts do not fit together (counts of stands, spans, lines).
    Shape,
}

impl core::fmt::Display for TrainError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Stand(k, e) => write!(f, "stand {}: {e}", k + 1),
            Self::Transport(k, e) => write!(
                f,
                "span {k}: the transport time is {:.0} samples, the delay line holds {}",
                e.samples, e.capacity
            ),
            Self::Shape => f.write_str("a train needs 1 to 7 stands, one span more than stands, one delay line fewer"),
        }
    }
}

/// Stands, spans and delay lines, stepped together.
#[derive(Clone, Debug)]
pub struct Train<B> {
    stands: Vec<Plant, STANDS_MAX>,
    /// Each stand's state (its tensions are filled from the spans).
    states: Vec<State, STANDS_MAX>,
    /// E/L of each span, 0 (payoff) … n (coiler).
    stiffness: Vec<f64, SPANS_MAX>,
    /// The spans' tension deviations.
    tension: Vec<f64, SPANS_MAX>,
    /// Steady entry and exit speeds of each stand.
    speeds0: Vec<(f64, f64), STANDS_MAX>,
    /// Line k carries stand k's exit-thickness deviation to stand k+1.
    lines: Vec<DelayLine<B>, STANDS_MAX>,
    /// Transport time of line k (T_{k+1} of Eq. S4).
    transport_s: Vec<f64, STANDS_MAX>,
    tick: u64,
}

/// One stage's derivatives: per stand [ẋ, ẍ, ẏ, ÿ, θū] and per span σ̇.
type Rates = (Vec<[f64; STAND_STATES], STANDS_MAX>, Vec<f64, SPANS_MAX>);

impl<B: AsRef<[f64]> + AsMut<[f64]>> Train<B> {
    /// A train of `stands` (full plants at their equilibria, every one with
    /// the control rate and sub-steps of the first), the spans' stiffness
    /// E/L (one more than stands) and a delay line per interstand span with
    /// its transport time. The states start at the stands' own.
    pub fn new(
        stands: &[Plant],
        stiffness_pa_m: &[f64],
        lines: impl IntoIterator<Item = (DelayLine<B>, f64)>,
    ) -> Result<Self, TrainError> {
        let n = stands.len();
        if n == 0 || n > STANDS_MAX || stiffness_pa_m.len() != n + 1 {
            return Err(TrainError::Shape);
        }
        let mut t = Self {
            stands: Vec::new(),
            states: Vec::new(),
            stiffness: Vec::from_slice(stiffness_pa_m).map_err(|_| TrainError::Shape)?,
            tension: Vec::new(),
            speeds0: Vec::new(),
            lines: Vec::new(),
            transport_s: Vec::new(),
            tick: 0,
        };
        for p in stands {
            let st = p.model().gap.steady();
            let _ = t.stands.push(p.clone());
            let _ = t.states.push(*p.state());
            let _ = t.speeds0.push((st.forces.entry_speed_m_s, st.forces.exit_speed_m_s));
        }
        let _ = t.tension.resize(n + 1, 0.0);
        for (k, (line, delay)) in lines.into_iter().enumerate() {
            if k + 1 >= n {
                return Err(TrainError::Shape);
            }
            // The stages of a period read up to one period nearer than the
            // transport time (Eq. S4 at t0 + P): both ends must be held.
            let period = stands[0].period_s();
            line.at(delay).and_then(|_| line.at(delay - period)).map_err(|e| TrainError::Transport(k + 1, e))?;
            let _ = t.lines.push(line);
            let _ = t.transport_s.push(delay);
        }
        if t.lines.len() + 1 != n {
            return Err(TrainError::Shape);
        }
        Ok(t)
    }

    /// The stands.
    pub fn stands(&self) -> &[Plant] {
        &self.stands
    }

    /// Stand `k`'s state, its tensions those of its spans.
    pub fn state(&self, k: usize) -> State {
        self.with_tensions(k, &self.states[k], &self.tension)
    }

    /// The spans' tension deviations, 0 (payoff) … n (coiler).
    pub fn tension_devs_pa(&self) -> &[f64] {
        &self.tension
    }

    /// Transport time of each interstand span.
    pub fn transport_s(&self) -> &[f64] {
        &self.transport_s
    }

    /// Simulated time.
    pub fn time_s(&self) -> f64 {
        self.tick as f64 * self.stands[0].period_s()
    }

    fn with_tensions(&self, k: usize, s: &State, tension: &[f64]) -> State {
        State { back_tension_dev_pa: tension[k], front_tension_dev_pa: tension[k + 1], ..*s }
    }

    /// The derivatives at one stage, with each stand's entry-thickness
    /// deviation given (Eq. S4's delayed value) and the actuator forces
    /// (u_x, u_y) on the stands `u` has (Eq. 28's u).
    fn rates(&self, t: f64, s: &[State], tension: &[f64], entry: &[f64], u: &[[f64; 2]]) -> Result<Rates, TrainError> {
        let n = self.stands.len();
        let mut stands = Vec::new();
        let mut du = [(0.0, 0.0); STANDS_MAX];
        for k in 0..n {
            let r = self.stands[k]
                .stand_rate(t, &self.with_tensions(k, &s[k], tension), entry[k])
                .map_err(|e| TrainError::Stand(k, e))?;
            let (e0, d0) = self.speeds0[k];
            du[k] = (r.entry_speed_m_s - e0, r.exit_speed_m_s - d0);
            let (mut ax, mut ay) = (r.rate[1], r.rate[3]);
            if let Some(f) = u.get(k) {
                let m = self.stands[k].model().mill.mass_kg;
                (ax, ay) = (ax + f[0] / m, ay + f[1] / m);
            }
            let _ = stands.push([r.rate[0], ax, r.rate[2], ay, r.rate[4]]);
        }
        let mut spans = Vec::new();
        for j in 0..=n {
            let drawn = if j < n { du[j].0 } else { 0.0 };
            let delivered = if j > 0 { du[j - 1].1 } else { 0.0 };
            let _ = spans.push(self.stiffness[j] * (drawn - delivered)); // Eqs. S1–S3
        }
        Ok((stands, spans))
    }

    /// Each stand's entry-thickness deviation at `t` in the period that
    /// started at `t0` (Eq. S4).
    fn entries(&self, t: f64, t0: f64) -> Result<[f64; STANDS_MAX], TrainError> {
        let mut e = [0.0; STANDS_MAX];
        for (k, line) in self.lines.iter().enumerate() {
            e[k + 1] = line.at(self.transport_s[k] - (t - t0)).map_err(|err| TrainError::Transport(k + 1, err))?;
        }
        Ok(e)
    }

    /// Advances one control period, unforced.
    pub fn step(&mut self) -> Result<(), TrainError> {
        self.step_forced(&[])
    }

    /// Advances one control period with the actuator forces (u_x, u_y)
    /// held on the first `u.len()` stands (the others unforced).
    pub fn step_forced(&mut self, u: &[[f64; 2]]) -> Result<(), TrainError> {
        let n = self.stands.len();
        let (m, h) = (self.stands[0].substeps(), self.stands[0].substep_s());
        let t0 = self.time_s();
        for j in 0..m {
            let t = t0 + j as f64 * h;
            self.substep(t, t0, h, u)?;
            // Every sub-step, as the single stand checks (slack, break, the gap).
            for k in 0..n {
                let s = self.state(k);
                self.stands[k].check_state(t + h, &s).map_err(|e| TrainError::Stand(k, e))?;
            }
        }
        self.tick += 1;
        for (k, line) in self.lines.iter_mut().enumerate() {
            line.push(2.0 * self.states[k].y_m); // δh = 2 y_c (Eq. 11 at ξ = 0)
        }
        Ok(())
    }

    /// One ETDRK4 step of every stand and span (`crate::plant`'s scheme).
    fn substep(&mut self, t: f64, t0: f64, h: f64, u: &[[f64; 2]]) -> Result<(), TrainError> {
        let n = self.stands.len();
        let s0: Vec<State, STANDS_MAX> = self.states.clone();
        let q0: Vec<f64, SPANS_MAX> = self.tension.clone();
        let mech = |s: &[State], q: &[f64], r: &Rates, dt: f64| -> (Vec<State, STANDS_MAX>, Vec<f64, SPANS_MAX>) {
            let states = s
                .iter()
                .zip(r.0.iter())
                .map(|(s, r)| State {
                    x_m: s.x_m + dt * r[0],
                    xdot_m_s: s.xdot_m_s + dt * r[1],
                    y_m: s.y_m + dt * r[2],
                    ydot_m_s: s.ydot_m_s + dt * r[3],
                    ..*s
                })
                .collect();
            (states, q.iter().zip(r.1.iter()).map(|(q, r)| q + dt * r).collect())
        };
        let film = |k: usize| self.stands[k].film_weights();
        let e_start = self.entries(t, t0)?;
        let e_half = self.entries(t + 0.5 * h, t0)?;
        let e_end = self.entries(t + h, t0)?;
        let k1 = self.rates(t, &s0, &q0, &e_start, u)?;
        let (mut a, qa) = mech(&s0, &q0, &k1, 0.5 * h);
        for k in 0..n {
            a[k].film_m = film(k).half * s0[k].film_m + film(k).q * k1.0[k][4];
        }
        let k2 = self.rates(t + 0.5 * h, &a, &qa, &e_half, u)?;
        let (mut b, qb) = mech(&s0, &q0, &k2, 0.5 * h);
        for k in 0..n {
            b[k].film_m = film(k).half * s0[k].film_m + film(k).q * k2.0[k][4];
        }
        let k3 = self.rates(t + 0.5 * h, &b, &qb, &e_half, u)?;
        let (mut c, qc) = mech(&s0, &q0, &k3, h);
        for k in 0..n {
            c[k].film_m = film(k).half * a[k].film_m + film(k).q * (2.0 * k3.0[k][4] - k1.0[k][4]);
        }
        let k4 = self.rates(t + h, &c, &qc, &e_end, u)?;
        let sixth = h / 6.0;
        let combine = |i: usize, k: usize| k1.0[k][i] + 2.0 * (k2.0[k][i] + k3.0[k][i]) + k4.0[k][i];
        for k in 0..n {
            let (s, w) = (&s0[k], film(k));
            self.states[k] = State {
                x_m: s.x_m + sixth * combine(0, k),
                xdot_m_s: s.xdot_m_s + sixth * combine(1, k),
                y_m: s.y_m + sixth * combine(2, k),
                ydot_m_s: s.ydot_m_s + sixth * combine(3, k),
                film_m: w.full * s.film_m + w.f1 * k1.0[k][4] + w.f2 * (k2.0[k][4] + k3.0[k][4]) + w.f3 * k4.0[k][4],
                ..*s
            };
        }
        for j in 0..=n {
            self.tension[j] = q0[j] + sixth * (k1.1[j] + 2.0 * (k2.1[j] + k3.1[j]) + k4.1[j]);
        }
        Ok(())
    }

    /// Moves stand `k`'s vertical displacement (an initial disturbance).
    pub fn displace(&mut self, k: usize, y_m: f64) {
        self.states[k].y_m += y_m;
    }

    /// Control periods stepped.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Stand `k`'s accelerations (ẍ, ÿ) now with the actuator force `u_n`
    /// on it: what its chock accelerometer reads.
    pub fn acceleration(&self, k: usize, u_n: [f64; 2]) -> Result<[f64; 2], TrainError> {
        let t = self.time_s();
        let entry = self.entries(t, t)?;
        let s = self.with_tensions(k, &self.states[k], &self.tension);
        let r = self.stands[k].stand_rate(t, &s, entry[k]).map_err(|e| TrainError::Stand(k, e))?;
        let m = self.stands[k].model().mill.mass_kg;
        Ok([r.rate[1] + u_n[0] / m, r.rate[3] + u_n[1] / m])
    }

    /// Starts the train on a solution of its linearisation: `linear` added
    /// to the state (the order of [`Self::linearised`]), and line k's
    /// history, `history(k, j)` the exit-thickness deviation j periods
    /// before now (j = 0 now). An eigenfunction started this way excites
    /// its own root and hardly any other.
    pub fn perturb(&mut self, linear: &[f64], history: impl Fn(usize, usize) -> f64) {
        let n = self.stands.len();
        for (k, s) in self.states.iter_mut().enumerate() {
            let v = |i: usize| linear.get(STAND_STATES * k + i).copied().unwrap_or(0.0);
            s.x_m += v(0);
            s.xdot_m_s += v(1);
            s.y_m += v(2);
            s.ydot_m_s += v(3);
            s.film_m += v(4);
        }
        for (j, q) in self.tension.iter_mut().enumerate() {
            *q += linear.get(STAND_STATES * n + j).copied().unwrap_or(0.0);
        }
        for (k, line) in self.lines.iter_mut().enumerate() {
            line.fill(|j| history(k, j));
        }
    }

    /// Size of the linear state: five per stand, then each span's tension.
    pub fn linear_len(&self) -> usize {
        STAND_STATES * self.stands.len() + self.stands.len() + 1
    }

    /// The linearised train about its equilibrium as a delay equation
    /// (docs/model.md §3.11): d(δs)/dt = A0 δs(t) + Σ_k b_k (2 δy_k)(t − T_k),
    /// state [x, ẋ, y, ẏ, z per stand; σ per span]; `b[k]` is the column of
    /// line k (stand k's exit thickness into stand k+1's entry), its
    /// output 2·y of stand k. Central differences with a Richardson step.
    pub fn linearised(
        &self,
        a0: &mut [[f64; LINEAR_MAX]; LINEAR_MAX],
        b: &mut [[f64; LINEAR_MAX]; STANDS_MAX],
    ) -> Result<(), TrainError> {
        let n = self.stands.len();
        let len = self.linear_len();
        let rest: Vec<State, STANDS_MAX> =
            self.stands.iter().map(|p| State { film_m: p.steady_film_m(), ..State::default() }).collect();
        let zero = [0.0; SPANS_MAX];
        let flat = |s: &[State], q: &[f64], e: &[f64]| -> Result<[f64; LINEAR_MAX], TrainError> {
            let (r, spans) = self.rates(0.0, s, q, e, &[])?;
            let mut out = [0.0; LINEAR_MAX];
            for k in 0..n {
                let phi = self.stands[k].model().film().phi_1_s;
                let mut v = r[k];
                v[4] -= phi * s[k].film_m; // ż = θū − φz
                out[STAND_STATES * k..STAND_STATES * (k + 1)].copy_from_slice(&v);
            }
            out[STAND_STATES * n..len].copy_from_slice(&spans);
            Ok(out)
        };
        let derivative = |shift: &dyn Fn(f64) -> (Vec<State, STANDS_MAX>, [f64; SPANS_MAX], [f64; STANDS_MAX]),
                          h: f64|
         -> Result<[f64; LINEAR_MAX], TrainError> {
            let d = |h: f64| -> Result<[f64; LINEAR_MAX], TrainError> {
                let (sp, qp, ep) = shift(h);
                let (sm, qm, em) = shift(-h);
                let (p, m) = (flat(&sp, &qp[..=n], &ep)?, flat(&sm, &qm[..=n], &em)?);
                Ok(core::array::from_fn(|i| (p[i] - m[i]) / (2.0 * h)))
            };
            let (coarse, fine) = (d(h)?, d(0.5 * h)?);
            Ok(core::array::from_fn(|i| (4.0 * fine[i] - coarse[i]) / 3.0))
        };
        for j in 0..len {
            let (k, i) = (j / STAND_STATES, j % STAND_STATES);
            let step = if j >= STAND_STATES * n { 1e3 } else { [1e-7, 1e-5, 1e-7, 1e-5, 1e-4 * rest[k].film_m][i] };
            let shift = |h: f64| {
                let mut s = rest.clone();
                let mut q = zero;
                if j >= STAND_STATES * n {
                    q[j - STAND_STATES * n] += h;
                } else {
                    let v = &mut s[k];
                    match i {
                        0 => v.x_m += h,
                        1 => v.xdot_m_s += h,
                        2 => v.y_m += h,
                        3 => v.ydot_m_s += h,
                        _ => v.film_m += h,
                    }
                }
                (s, q, [0.0; STANDS_MAX])
            };
            let col = derivative(&shift, step)?;
            for (row, v) in a0.iter_mut().zip(col.iter()).take(len) {
                row[j] = *v;
            }
        }
        for (k, column) in b.iter_mut().enumerate().take(n.saturating_sub(1)) {
            let shift = |h: f64| {
                let mut e = [0.0; STANDS_MAX];
                e[k + 1] = h;
                (rest.clone(), zero, e)
            };
            *column = derivative(&shift, 1e-7)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Fidelity, PlantSpec};
    use crate::strip::Strip;

    /// A train of one stand is the single stand with spans: the same
    /// equations (S1–S2) stepped by the train's integration.
    #[test]
    fn a_one_stand_train_follows_the_stand_with_spans() {
        let strip = Strip { tension_model: crate::strip::TensionModel::Spans, ..Strip::default() };
        let spec = PlantSpec { fidelity: Fidelity::Full, strip, initial_m: [0.0, 1e-6], ..PlantSpec::default() };
        let mut plant = Plant::new(&spec).unwrap();
        let k = strip.stiffness_pa_m();
        let mut train: Train<[f64; 0]> = Train::new(core::slice::from_ref(&plant), &[k, k], []).unwrap();
        for _ in 0..2000 {
            plant.step([0.0; 2]).unwrap();
            train.step().unwrap();
        }
        let (a, b) = (plant.state(), train.state(0));
        assert!((a.y_m - b.y_m).abs() < 1e-9 * 1e-6, "{a:?} vs {b:?}");
        assert!((a.back_tension_dev_pa - b.back_tension_dev_pa).abs() < 1e-6 * a.back_tension_dev_pa.abs().max(1.0));
        assert!((a.front_tension_dev_pa - b.front_tension_dev_pa).abs() < 1e-6 * a.front_tension_dev_pa.abs().max(1.0));
        assert!(a.back_tension_dev_pa.abs() > 1.0, "the spans moved: {a:?}");
    }
}
