//! A fixed-capacity delay line with interpolation: what a span carries from
//! one stand to the next (the exit thickness, after the transport time).
//!
//! The line never allocates: its storage is given at construction (an array
//! on a board, a `Vec` on the host) and its capacity is that storage's
//! length. Samples are pushed once a control period; a value at any delay
//! between one period and the capacity is read by four-point Lagrange
//! (cubic) interpolation, whose error for a sinusoid of ω sampled at h is
//! at most 3(ωh)⁴/128 of its amplitude (4.0e-6 at 182 Hz, 10 kHz).

/// Why a delay cannot be read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TooLong {
    /// The delay asked for, in samples.
    pub samples: f64,
    /// The most the storage holds.
    pub capacity: usize,
}

/// A delay line over storage `B` (`[f64; N]`, `Vec<f64>`, `&mut [f64]`).
#[derive(Clone, Debug)]
pub struct DelayLine<B> {
    buf: B,
    /// Where the next sample goes.
    head: usize,
    period_s: f64,
}

impl<B: AsRef<[f64]> + AsMut<[f64]>> DelayLine<B> {
    /// A line sampled every `period_s`, its history all `initial` (the
    /// strip upstream at rest).
    pub fn new(mut buf: B, period_s: f64, initial: f64) -> Self {
        buf.as_mut().fill(initial);
        Self { buf, head: 0, period_s }
    }

    /// Samples the storage holds.
    pub fn capacity(&self) -> usize {
        self.buf.as_ref().len()
    }

    /// Pushes the newest sample (taken now).
    pub fn push(&mut self, v: f64) {
        let n = self.capacity();
        if n == 0 {
            return;
        }
        self.buf.as_mut()[self.head] = v;
        self.head = (self.head + 1) % n;
    }

    /// Sets the history: `f(k)` the sample `k` periods before the newest.
    pub fn fill(&mut self, f: impl Fn(usize) -> f64) {
        let n = self.capacity();
        for k in 0..n {
            let at = (self.head + n - 1 - k) % n;
            self.buf.as_mut()[at] = f(k);
        }
    }

    /// The sample `k` periods before the newest.
    fn back(&self, k: usize) -> f64 {
        let n = self.capacity();
        self.buf.as_ref()[(self.head + n - 1 - k % n) % n]
    }

    /// The value `delay_s` before the newest sample's time, by cubic
    /// Lagrange interpolation on the four samples around it (the two nearest
    /// on each side).
    pub fn at(&self, delay_s: f64) -> Result<f64, TooLong> {
        let p = delay_s / self.period_s;
        let capacity = self.capacity();
        if !(p >= 1.0 && p + 3.0 <= capacity as f64) {
            return Err(TooLong { samples: p, capacity });
        }
        let k = libm::floor(p) as usize;
        let f = p - k as f64; // between sample k (f = 0) and k + 1
        let (a, b, c, d) = (self.back(k - 1), self.back(k), self.back(k + 1), self.back(k + 2));
        // Lagrange basis on nodes −1, 0, 1, 2 at f.
        let wa = -f * (f - 1.0) * (f - 2.0) / 6.0;
        let wb = (f + 1.0) * (f - 1.0) * (f - 2.0) / 2.0;
        let wc = -(f + 1.0) * f * (f - 2.0) / 2.0;
        let wd = (f + 1.0) * f * (f - 1.0) / 6.0;
        Ok(wa * a + wb * b + wc * c + wd * d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sinusoid_comes_out_delayed_to_the_interpolation_error() {
        let (h, w) = (1e-4, 2.0 * core::f64::consts::PI * 182.0);
        let mut line = DelayLine::new([0.0; 20_000], h, 0.0);
        let n = 15_000;
        for i in 0..n {
            line.push(libm::sin(w * i as f64 * h));
        }
        let now = (n - 1) as f64 * h;
        for delay in [0.5, 1.0 + 0.37e-4, 1.23456] {
            let want = libm::sin(w * (now - delay));
            let got = line.at(delay).unwrap();
            assert!((got - want).abs() < 4.1e-6, "{delay}: {got} vs {want}");
        }
        // Exactly on a sample: the sample itself.
        assert_eq!(line.at(10.0 * h).unwrap(), libm::sin(w * (now - 10.0 * h)));
        assert!(line.at(0.5 * h).is_err() && line.at(2.0).is_err());
    }

    #[test]
    fn the_history_starts_at_rest() {
        let mut line = DelayLine::new([0.0; 16], 1.0, 7.0);
        line.push(1.0);
        assert_eq!(line.at(5.5).unwrap(), 7.0);
    }
}
