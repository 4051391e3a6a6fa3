//! A law given as data (`controller.law = "lti"`): a discrete state space
//! (A, B, C, D) or a cascade of second-order sections, at the control rate,
//! on up to four of the board's measurements; its output, times the gain,
//! is the force demand that the output stage limits, ramps and gates like
//! every law's (`docs/control.md`, "Bring your own law").
//!
//! f32, fixed capacity, no allocation: [`STATES_MAX`] states, [`INPUTS_MAX`]
//! inputs, [`SECTIONS_MAX`] sections. A tick is, for n states and m inputs,
//! n² + n·m + n + m multiply-adds (state space) or five per section
//! (transposed direct form II, as CMSIS-DSP's `arm_biquad_cascade_df2T_f32`
//! and scipy's `sosfilt`), in a fixed order, so that x86 and Thumb-2 give the
//! same bits.

use core::fmt;
use core::marker::PhantomData;

use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{ConfigError, Field, Measurement};

/// Most states of a state-space law (and of a cascade: two per section).
pub const STATES_MAX: usize = 16;
/// Most inputs (the board's four measurements).
pub const INPUTS_MAX: usize = 4;
/// Most second-order sections.
pub const SECTIONS_MAX: usize = STATES_MAX / 2;

/// A measurement the board reads, by the name a law file gives it (SI, as
/// the board decodes it from its ADC).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Signal {
    /// The vertical displacement probe, m.
    #[default]
    ProbeY,
    /// The vertical chock accelerometer, m/s².
    AccelY,
    /// The horizontal displacement probe, m.
    ProbeX,
    /// The horizontal chock accelerometer, m/s².
    AccelX,
}

crate::words!(Signal { ProbeY => "y_m", AccelY => "ydd_m_s2", ProbeX => "x_m", AccelX => "xdd_m_s2" });

impl Signal {
    /// Its value in a measurement.
    pub fn of(self, m: &Measurement) -> f32 {
        match self {
            Self::ProbeY => m.y_m,
            Self::AccelY => m.ydd_m_s2,
            Self::ProbeX => m.x_m,
            Self::AccelX => m.xdd_m_s2,
        }
    }

    /// The ADC channel it is read from.
    pub fn channel(self) -> usize {
        match self {
            Self::ProbeY => crate::devices::CH_PROBE_Y,
            Self::AccelY => crate::devices::CH_ACCEL_Y,
            Self::ProbeX => crate::devices::CH_PROBE_X,
            Self::AccelX => crate::devices::CH_ACCEL_X,
        }
    }
}

/// Up to `N` values of a fixed-capacity array: `Copy`, and on the wire only
/// the values in use (a postcard sequence: a length, then each value).
#[derive(Clone, Copy)]
pub struct Entries<T: Copy + Default, const N: usize> {
    len: u16,
    items: [T; N],
}

impl<T: Copy + Default, const N: usize> Entries<T, N> {
    /// The first `N` values of `values`; `None` if there are more.
    pub fn from_slice(values: &[T]) -> Option<Self> {
        if values.len() > N {
            return None;
        }
        let mut items = [T::default(); N];
        items[..values.len()].copy_from_slice(values);
        Some(Self { len: values.len() as u16, items })
    }

    /// The values in use.
    pub fn as_slice(&self) -> &[T] {
        &self.items[..self.len as usize]
    }

    /// How many values are in use.
    pub fn len(&self) -> usize {
        self.len as usize
    }

    /// Whether none is.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl<T: Copy + Default, const N: usize> Default for Entries<T, N> {
    fn default() -> Self {
        Self { len: 0, items: [T::default(); N] }
    }
}

impl<T: Copy + Default + PartialEq, const N: usize> PartialEq for Entries<T, N> {
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl<T: Copy + Default + fmt::Debug, const N: usize> fmt::Debug for Entries<T, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

impl<T: Copy + Default + Serialize, const N: usize> Serialize for Entries<T, N> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.as_slice())
    }
}

impl<'de, T: Copy + Default + Deserialize<'de>, const N: usize> Deserialize<'de> for Entries<T, N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T, const N: usize>(PhantomData<T>);
        impl<'de, T: Copy + Default + Deserialize<'de>, const N: usize> Visitor<'de> for V<T, N> {
            type Value = Entries<T, N>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "at most {N} values")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut out = Entries::<T, N>::default();
                while let Some(v) = seq.next_element()? {
                    if out.len() == N {
                        return Err(de::Error::invalid_length(N + 1, &self));
                    }
                    out.items[out.len()] = v;
                    out.len += 1;
                }
                Ok(out)
            }
        }
        d.deserialize_seq(V::<T, N>(PhantomData))
    }
}

/// One second-order section, normalised (a0 = 1): [b0, b1, b2, a1, a2] of
/// (b0 + b1 z⁻¹ + b2 z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²).
pub type Section = [f32; 5];

/// The law's realization.
// No heap on the board to box the state space in; one lives per board.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum LtiForm {
    /// x_{k+1} = A x_k + B u_k, y_k = C x_k + D u_k; matrices row-major,
    /// n = the length of C.
    StateSpace {
        /// A, n × n.
        a: Entries<f32, { STATES_MAX * STATES_MAX }>,
        /// B, n × m.
        b: Entries<f32, { STATES_MAX * INPUTS_MAX }>,
        /// C, 1 × n.
        c: Entries<f32, STATES_MAX>,
        /// D, 1 × m.
        d: Entries<f32, INPUTS_MAX>,
    },
    /// A cascade of sections on one input.
    Sections(Entries<Section, SECTIONS_MAX>),
}

/// A law as data: its inputs, its realization and the gain on its output.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LtiConfig {
    /// The measurements u, in order.
    pub inputs: Entries<Signal, INPUTS_MAX>,
    /// Scales the output: the force demand is gain · y (N).
    pub gain: f32,
    /// The realization.
    pub form: LtiForm,
}

impl LtiConfig {
    /// States of the realization.
    pub fn order(&self) -> usize {
        match &self.form {
            LtiForm::StateSpace { c, .. } => c.len(),
            LtiForm::Sections(s) => 2 * s.len(),
        }
    }

    pub(super) fn check(&self) -> Result<(), ConfigError> {
        let bad = |field, allowed| Err(ConfigError { field, allowed });
        let m = self.inputs.len();
        if m == 0 {
            return bad(Field::LtiInputs, "must name at least one measurement");
        }
        if !self.gain.is_finite() {
            return bad(Field::LtiGain, "must be finite");
        }
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        match &self.form {
            LtiForm::StateSpace { a, b, c, d } => {
                let n = c.len();
                if a.len() != n * n || b.len() != n * m || d.len() != m {
                    return bad(Field::LtiShape, "A must be n × n, B n × m, C 1 × n, D 1 × m");
                }
                if !(finite(a.as_slice()) && finite(b.as_slice()) && finite(c.as_slice()) && finite(d.as_slice())) {
                    return bad(Field::LtiEntry, "every entry must be finite");
                }
            }
            LtiForm::Sections(s) => {
                if m != 1 {
                    return bad(Field::LtiInputs, "second-order sections take one input");
                }
                if s.is_empty() {
                    return bad(Field::LtiShape, "must hold at least one section");
                }
                if !s.as_slice().iter().all(|sec| finite(sec)) {
                    return bad(Field::LtiEntry, "every entry must be finite");
                }
            }
        }
        Ok(())
    }
}

/// s + Σ_j a[j] x[j], added in index order (so that every target, and
/// [`dot4`], give the same bits), four terms an iteration.
#[inline(always)]
fn dot(mut s: f32, a: &[f32], x: &[f32]) -> f32 {
    // Equal lengths, so that the remainders pair up.
    let n = a.len().min(x.len());
    let (mut a4, mut x4) = (a[..n].chunks_exact(4), x[..n].chunks_exact(4));
    for (a, x) in (&mut a4).zip(&mut x4) {
        for k in 0..4 {
            s += a[k] * x[k];
        }
    }
    for (a, x) in a4.remainder().iter().zip(x4.remainder()) {
        s += a * x;
    }
    s
}

/// [`dot`] of four rows on the same x, each row's terms added in the same
/// order, the loads of x shared: at 16 states on 4 inputs a controller
/// tick cost 4,114 Thumb-2 instructions a row and a term at a time (4,976
/// with frame faults, over the 4,200 budget), 3,440 two rows at a time,
/// 3,092 four at a time (`docs/performance.md`).
#[inline(always)]
fn dot4(mut s: [f32; 4], a: [&[f32]; 4], x: &[f32]) -> [f32; 4] {
    let n = a.iter().fold(x.len(), |n, r| n.min(r.len()));
    let [p, q, r, t] = a.map(|row| row[..n].chunks_exact(4));
    let mut x4 = x[..n].chunks_exact(4);
    let (mut p, mut q, mut r, mut t) = (p, q, r, t);
    for ((((p, q), r), t), x) in (&mut p).zip(&mut q).zip(&mut r).zip(&mut t).zip(&mut x4) {
        for k in 0..4 {
            s[0] += p[k] * x[k];
            s[1] += q[k] * x[k];
            s[2] += r[k] * x[k];
            s[3] += t[k] * x[k];
        }
    }
    let rest = [p.remainder(), q.remainder(), r.remainder(), t.remainder()];
    for (k, x) in x4.remainder().iter().enumerate() {
        for (s, row) in s.iter_mut().zip(rest) {
            *s += row[k] * x;
        }
    }
    s
}

/// The law's state: n states, or two per section.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct LtiState {
    x: [f32; STATES_MAX],
}

impl LtiState {
    /// The law's output y (before the gain), or `None` if it or the next
    /// state is not finite: the state is then reset to zero.
    pub(super) fn step(&mut self, c: &LtiConfig, m: &Measurement) -> Option<f32> {
        let mut u = [0.0f32; INPUTS_MAX];
        let inputs = c.inputs.as_slice();
        for (u, s) in u.iter_mut().zip(inputs) {
            *u = s.of(m);
        }
        let u = &u[..inputs.len()];
        let (y, check) = match &c.form {
            LtiForm::StateSpace { a, b, c: cm, d } => {
                let n = cm.len();
                let x = &self.x[..n];
                let y = dot(dot(0.0, cm.as_slice(), x), d.as_slice(), u);
                let mut next = [0.0f32; STATES_MAX];
                let mut sum = 0.0f32;
                let m = u.len();
                let mut blocks = next[..n].chunks_exact_mut(4);
                // n = 0 (a gain D alone) must not make a chunk size of 0.
                let mut a_rows = a.as_slice().chunks_exact(4 * n.max(1));
                let mut b_rows = b.as_slice().chunks_exact(4 * m);
                for ((xn, ab), bb) in (&mut blocks).zip(&mut a_rows).zip(&mut b_rows) {
                    let ar: [&[f32]; 4] = core::array::from_fn(|r| &ab[r * n..(r + 1) * n]);
                    let br: [&[f32]; 4] = core::array::from_fn(|r| &bb[r * m..(r + 1) * m]);
                    let s = dot4(dot4([0.0; 4], ar, x), br, u);
                    for (xn, s) in xn.iter_mut().zip(s) {
                        *xn = s;
                        sum += s;
                    }
                }
                // The last n mod 4 rows, one at a time.
                let rest = blocks.into_remainder();
                let (ar, br) = (a_rows.remainder().chunks_exact(n.max(1)), b_rows.remainder().chunks_exact(m));
                for ((xn, ar), br) in rest.iter_mut().zip(ar).zip(br) {
                    let s = dot(dot(0.0, ar, x), br, u);
                    *xn = s;
                    sum += s;
                }
                self.x[..n].copy_from_slice(&next[..n]);
                (y, sum)
            }
            LtiForm::Sections(s) => {
                let mut v = u[0];
                let mut sum = 0.0f32;
                for (sec, z) in s.as_slice().iter().zip(self.x.chunks_exact_mut(2)) {
                    let [b0, b1, b2, a1, a2] = *sec;
                    let y = b0 * v + z[0];
                    z[0] = b1 * v - a1 * y + z[1];
                    z[1] = b2 * v - a2 * y;
                    sum += z[0] + z[1];
                    v = y;
                }
                (v, sum)
            }
        };
        // One sum for the whole state: finite only if every state is (or
        // the states are so large that the law is lost anyway).
        if y.is_finite() && check.is_finite() {
            Some(y)
        } else {
            self.reset();
            None
        }
    }

    /// Back to rest (the safe state, a non-finite output).
    pub(super) fn reset(&mut self) {
        self.x = [0.0; STATES_MAX];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measurement(y: f32) -> Measurement {
        Measurement { y_m: y, ..Measurement::default() }
    }

    fn ss(a: &[f32], b: &[f32], c: &[f32], d: &[f32]) -> LtiConfig {
        LtiConfig {
            inputs: Entries::from_slice(&[Signal::ProbeY]).unwrap(),
            gain: 1.0,
            form: LtiForm::StateSpace {
                a: Entries::from_slice(a).unwrap(),
                b: Entries::from_slice(b).unwrap(),
                c: Entries::from_slice(c).unwrap(),
                d: Entries::from_slice(d).unwrap(),
            },
        }
    }

    /// An accumulator x_{k+1} = x_k + u_k, y_k = x_k: the running sum of
    /// the inputs before this one (integrators are allowed).
    #[test]
    fn a_state_space_law_runs_its_equations() {
        let c = ss(&[1.0], &[1.0], &[1.0], &[0.5]);
        c.check().unwrap();
        let mut s = LtiState::default();
        let ys: [f32; 4] = core::array::from_fn(|k| s.step(&c, &measurement(k as f32 + 1.0)).unwrap());
        // y_k = Σ_{j<k} u_j + 0.5 u_k with u = 1, 2, 3, 4.
        assert_eq!(ys, [0.5, 2.0, 4.5, 8.0]);
    }

    /// A section with b = (1, 0, 0), a1 = −0.5: y_k = u_k + 0.5 y_{k−1},
    /// the impulse response 0.5^k exactly in binary.
    #[test]
    fn a_section_runs_its_difference_equation() {
        let c = LtiConfig {
            inputs: Entries::from_slice(&[Signal::ProbeY]).unwrap(),
            gain: 1.0,
            form: LtiForm::Sections(Entries::from_slice(&[[1.0, 0.0, 0.0, -0.5, 0.0]]).unwrap()),
        };
        c.check().unwrap();
        let mut s = LtiState::default();
        let ys: [f32; 4] = core::array::from_fn(|k| s.step(&c, &measurement(if k == 0 { 1.0 } else { 0.0 })).unwrap());
        assert_eq!(ys, [1.0, 0.5, 0.25, 0.125]);
    }

    /// The update four rows at a time adds each state's terms in the order
    /// of one row at a time, one term at a time (the order x86 and Thumb-2
    /// both follow): the same bits, for every order and input count.
    #[test]
    fn the_blocked_update_gives_the_bits_of_the_plain_one() {
        let e = |k: usize, scale: f32| scale * libm::sinf(0.7 + 1.3 * k as f32);
        let signals = [Signal::ProbeY, Signal::AccelY, Signal::ProbeX, Signal::AccelX];
        let m = Measurement { y_m: 1e-4, ydd_m_s2: -12.5, x_m: 3e-5, xdd_m_s2: 7.25 };
        for n in 0..=STATES_MAX {
            for inputs in 1..=INPUTS_MAX {
                let a: [f32; STATES_MAX * STATES_MAX] = core::array::from_fn(|k| e(k, 0.2));
                let b: [f32; STATES_MAX * INPUTS_MAX] = core::array::from_fn(|k| e(k + 300, 50.0));
                let (c, d): ([f32; STATES_MAX], [f32; INPUTS_MAX]) =
                    (core::array::from_fn(|k| e(k + 400, 1.0)), core::array::from_fn(|k| e(k + 500, 2.0)));
                let law = LtiConfig {
                    inputs: Entries::from_slice(&signals[..inputs]).unwrap(),
                    gain: 1.0,
                    form: LtiForm::StateSpace {
                        a: Entries::from_slice(&a[..n * n]).unwrap(),
                        b: Entries::from_slice(&b[..n * inputs]).unwrap(),
                        c: Entries::from_slice(&c[..n]).unwrap(),
                        d: Entries::from_slice(&d[..inputs]).unwrap(),
                    },
                };
                law.check().unwrap();
                let u: [f32; INPUTS_MAX] = core::array::from_fn(|j| signals[j].of(&m));
                let (mut s, mut x) = (LtiState::default(), [0.0f32; STATES_MAX]);
                for _ in 0..3 {
                    let mut y = 0.0f32;
                    (0..n).for_each(|j| y += c[j] * x[j]);
                    (0..inputs).for_each(|j| y += d[j] * u[j]);
                    let mut next = [0.0f32; STATES_MAX];
                    for (i, xn) in next.iter_mut().enumerate().take(n) {
                        (0..n).for_each(|j| *xn += a[i * n + j] * x[j]);
                        (0..inputs).for_each(|j| *xn += b[i * inputs + j] * u[j]);
                    }
                    x = next;
                    let got = s.step(&law, &m).unwrap();
                    assert_eq!(got.to_bits(), y.to_bits(), "n = {n}, {inputs} inputs");
                    assert_eq!(s.x.map(f32::to_bits), x.map(f32::to_bits), "n = {n}, {inputs} inputs");
                }
            }
        }
    }

    #[test]
    fn a_diverging_law_is_caught_and_reset() {
        let c = ss(&[1e30], &[1e30], &[1.0], &[0.0]);
        let mut s = LtiState::default();
        let mut none_at = None;
        for k in 0..10 {
            if s.step(&c, &measurement(1.0)).is_none() {
                none_at = Some(k);
                break;
            }
        }
        assert_eq!(none_at, Some(1), "1e30 then 1e60: the second state overflows");
        assert_eq!(s.x, [0.0; STATES_MAX]);
    }

    #[test]
    fn shapes_and_entries_are_checked() {
        let field = |c: &LtiConfig| c.check().unwrap_err().field;
        assert_eq!(field(&ss(&[1.0, 0.0], &[1.0], &[1.0], &[0.0])), Field::LtiShape);
        assert_eq!(field(&ss(&[f32::NAN], &[1.0], &[1.0], &[0.0])), Field::LtiEntry);
        let mut c = ss(&[1.0], &[1.0], &[1.0], &[0.0]);
        c.inputs = Entries::default();
        assert_eq!(field(&c), Field::LtiInputs);
        assert!(Entries::<f32, 2>::from_slice(&[1.0, 2.0, 3.0]).is_none());
    }

    #[test]
    fn entries_travel_as_the_values_in_use() {
        let e = Entries::<f32, 256>::from_slice(&[1.5, -2.0]).unwrap();
        let mut buf = [0u8; 32];
        let bytes = postcard::to_slice(&e, &mut buf).unwrap();
        assert_eq!(bytes.len(), 1 + 2 * 4);
        let back: Entries<f32, 256> = postcard::from_bytes(bytes).unwrap();
        assert_eq!(back, e);
        let too_many = postcard::to_slice(&Entries::<f32, 3>::from_slice(&[1.0; 3]).unwrap(), &mut buf).unwrap();
        assert!(postcard::from_bytes::<Entries<f32, 2>>(too_many).is_err());
    }
}
