//! Timing samples in fixed memory: a log-linear histogram of nanoseconds
//! (exact below 128 ns, then 64 buckets per octave: under 1.6 % from the true
//! value), so that a run of any length keeps its percentiles without
//! growing (7 KiB per distribution, where a 10-minute soak at 10 kHz would
//! keep 24 MB of per-tick values).

/// Sub-buckets per octave above the exact range.
const PER_OCTAVE: u32 = 64;
/// Values below this are counted exactly.
const EXACT: u32 = 2 * PER_OCTAVE;
/// Buckets: the exact range, then 25 octaves up to `u32::MAX` ns (4.3 s).
const BUCKETS: usize = (EXACT + (32 - 7) * PER_OCTAVE) as usize;

/// A distribution of durations, ns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Samples {
    counts: Box<[u32]>,
    len: u64,
    max: u32,
}

impl Default for Samples {
    fn default() -> Self {
        Self { counts: vec![0; BUCKETS].into_boxed_slice(), len: 0, max: 0 }
    }
}

/// The bucket of a value.
fn bucket(v: u32) -> usize {
    if v < EXACT {
        return v as usize;
    }
    let octave = 31 - v.leading_zeros(); // ≥ 7
    let sub = (v >> (octave - 6)) & (PER_OCTAVE - 1);
    (EXACT + (octave - 7) * PER_OCTAVE + sub) as usize
}

/// The least value of a bucket.
fn lower(b: usize) -> u32 {
    let b = b as u32;
    if b < EXACT {
        return b;
    }
    let octave = (b - EXACT) / PER_OCTAVE + 7;
    let sub = (b - EXACT) % PER_OCTAVE;
    (1 << octave) | (sub << (octave - 6))
}

impl Samples {
    /// Counts one sample.
    pub fn push(&mut self, ns: u32) {
        let c = &mut self.counts[bucket(ns)];
        *c = c.saturating_add(1);
        self.len += 1;
        self.max = self.max.max(ns);
    }

    /// Samples counted.
    pub fn len(&self) -> usize {
        self.len as usize
    }

    /// None counted.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Percentile (nearest rank) in µs: the least value of the bucket that
    /// holds it (the largest sample exactly at 100); 0 when empty.
    pub fn percentile_us(&self, p: f64) -> f64 {
        if self.len == 0 {
            return 0.0;
        }
        if p >= 100.0 {
            return f64::from(self.max) / 1000.0;
        }
        let rank = ((p / 100.0) * self.len as f64).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                return f64::from(lower(b)) / 1000.0;
            }
        }
        f64::from(self.max) / 1000.0
    }

    /// Non-empty buckets: (least value, ns; count), in order (for plots).
    pub fn buckets(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        self.counts.iter().enumerate().filter(|(_, c)| **c > 0).map(|(b, c)| (lower(b), *c))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_cover_every_value_within_their_resolution() {
        for v in (0..5000).chain([65_535, 1_000_000, 123_456_789, u32::MAX - 1, u32::MAX]) {
            let b = bucket(v);
            assert!(b < BUCKETS, "{v}");
            let lo = lower(b);
            assert!(lo <= v && (v - lo) as f64 <= v as f64 / 64.0 + 0.5, "{v} in bucket from {lo}");
            assert_eq!(bucket(lo), b, "{v}");
        }
    }

    #[test]
    fn percentiles_are_those_of_the_sorted_samples_within_resolution() {
        let mut s = Samples::default();
        let values: Vec<u32> = (1..=10_000u32).map(|i| i * 37 % 9_973 + 100).collect();
        for &v in &values {
            s.push(v);
        }
        let mut sorted = values.clone();
        sorted.sort_unstable();
        for p in [1.0, 50.0, 99.0, 99.9] {
            let exact = f64::from(sorted[((p / 100.0) * 10_000.0_f64).ceil() as usize - 1]) / 1000.0;
            let got = s.percentile_us(p);
            assert!(got <= exact && exact - got <= exact / 60.0, "p{p}: {got} vs {exact}");
        }
        assert_eq!(s.percentile_us(100.0), f64::from(*sorted.last().unwrap()) / 1000.0);
        assert_eq!(s.len(), 10_000);
        assert_eq!(Samples::default().percentile_us(50.0), 0.0);
    }
}
