//! The envelope of one run of `study hopf`, window by window, and how the
//! run ended ([`Outcome`]): settled, died, stopped by a guard, or still
//! moving when its time was up.

use std::collections::VecDeque;
use std::fmt;

use crate::sim::Window;

/// Length of one envelope window: 18 cycles of the 180 Hz vertical mode.
pub const WINDOW_S: f64 = 0.1;

/// Windows over which a settled envelope must stay within [`SETTLE_TOL`]
/// (1 s, 180 cycles): an envelope still moving at the linear rate of a
/// speed more than ~0.01 m/s from v_crit changes by more than that.
pub const SETTLE_WINDOWS: usize = 10;

/// Largest max/min − 1 of the window amplitudes of a settled envelope.
pub const SETTLE_TOL: f64 = 0.01;

/// A window amplitude below this share of the run's largest is a motion
/// that died: decayed.
pub const DIED: f64 = 0.01;

/// A window amplitude below this is numerically nothing (the round-off of
/// the equilibrium's forces): decayed, never a cycle.
pub const FLOOR_M: f64 = 1e-12;

/// Windows of the end-of-run trend (2 s): the envelope's exponential rate
/// over the first and the second half of them.
pub const TREND_WINDOWS: usize = 20;

/// An envelope still shrinking at the end whose rate over the second half
/// of the trend is at least this share of the first half's decays
/// exponentially, as a linearly stable equilibrium does: decayed. One that
/// slows down is heading for something else: still shrinking.
pub const STEADY_DECAY: f64 = 0.75;

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// The envelope settled: [`SETTLE_WINDOWS`] windows within [`SETTLE_TOL`].
    LimitCycle,
    /// The motion died ([`DIED`], [`FLOOR_M`]) or shrank exponentially to the end ([`STEADY_DECAY`]).
    Decayed,
    /// A guard of the model refused the state; its message.
    ValidityLimit(String),
    /// Time was up with the envelope growing.
    StillGrowing,
    /// Time was up with the envelope shrinking, but slowing down.
    StillShrinking,
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::LimitCycle => write!(f, "limit cycle"),
            Self::Decayed => write!(f, "decayed"),
            Self::ValidityLimit(m) => write!(f, "validity limit: {m}"),
            Self::StillGrowing => write!(f, "still growing at the end"),
            Self::StillShrinking => write!(f, "still shrinking at the end"),
        }
    }
}

/// One envelope window.
#[derive(Clone, Copy, Debug)]
pub struct WindowStat {
    /// Time at the window's end, s.
    pub t_end_s: f64,
    /// Half the peak-to-peak of y, m.
    pub y_amplitude_m: f64,
    /// Half the peak-to-peak of x, m.
    pub x_amplitude_m: f64,
    /// Largest |y|, m.
    pub y_peak_m: f64,
}

/// What a run measured.
#[derive(Clone, Debug)]
pub struct Measured {
    /// How it ended.
    pub outcome: Outcome,
    /// Half the peak-to-peak of y over the last window (with a stop: the
    /// larger of the last window and the part before the stop), m.
    pub y_amplitude_m: f64,
    /// Largest |y| over the same, m (the figures of docs/model.md §3.8's hand runs).
    pub y_peak_m: f64,
    /// Half the peak-to-peak of x over the same, m.
    pub x_amplitude_m: f64,
    /// Frequency of y over the last second (upward crossings of its mean).
    pub frequency_hz: Option<f64>,
    /// Exponential rate of the envelope over the last second, 1/s.
    pub envelope_rate_1_s: Option<f64>,
    /// When the envelope entered its final band (a cycle) or fell below
    /// [`DIED`] (a decay), s.
    pub t_settled_s: Option<f64>,
    /// Simulated time at the end (the stop, the settling, or the duration), s.
    pub t_end_s: f64,
}

/// The envelope of a run, window by window, and the last second of y.
#[derive(Clone, Debug)]
pub struct Tracker {
    rate_hz: f64,
    per_window: u64,
    n: u64,
    y: Window,
    x: Window,
    peak: f64,
    windows: Vec<WindowStat>,
    tail: VecDeque<f64>,
    tail_len: usize,
}

/// Least-squares slope of `(t, v)`.
fn slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (mt, mv) = pts.iter().fold((0.0, 0.0), |(a, b), &(t, v)| (a + t / n, b + v / n));
    let (num, den) = pts.iter().fold((0.0, 0.0), |(a, b), &(t, v)| (a + (t - mt) * (v - mv), b + (t - mt) * (t - mt)));
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

impl Tracker {
    /// A tracker of samples at `rate_hz` (times as tick counts over the
    /// rate: 4.1 s, not 4.1000000000000005).
    pub fn new(rate_hz: f64) -> Self {
        let per_window = ((WINDOW_S * rate_hz).round() as u64).max(1);
        let tail_len = (per_window as usize).saturating_mul(SETTLE_WINDOWS);
        Self {
            rate_hz,
            per_window,
            n: 0,
            y: Window::new(),
            x: Window::new(),
            peak: 0.0,
            windows: Vec::new(),
            tail: VecDeque::with_capacity(tail_len),
            tail_len,
        }
    }

    /// The next sample; true when it closed a window.
    pub fn push(&mut self, y: f64, x: f64) -> bool {
        self.n += 1;
        self.y.add(y);
        self.x.add(x);
        self.peak = self.peak.max(y.abs());
        if self.tail.len() == self.tail_len {
            self.tail.pop_front();
        }
        self.tail.push_back(y);
        if !self.n.is_multiple_of(self.per_window) {
            return false;
        }
        self.windows.push(WindowStat {
            t_end_s: self.n as f64 / self.rate_hz,
            y_amplitude_m: self.y.amplitude(),
            x_amplitude_m: self.x.amplitude(),
            y_peak_m: self.peak,
        });
        (self.y, self.x, self.peak) = (Window::new(), Window::new(), 0.0);
        true
    }

    /// The closed windows.
    pub fn windows(&self) -> &[WindowStat] {
        &self.windows
    }

    fn largest(&self) -> f64 {
        self.windows.iter().map(|w| w.y_amplitude_m).fold(0.0, f64::max)
    }

    fn settled(&self) -> bool {
        let n = self.windows.len();
        if n < SETTLE_WINDOWS {
            return false;
        }
        let last = &self.windows[n - SETTLE_WINDOWS..];
        let (lo, hi) =
            last.iter().fold((f64::INFINITY, 0.0f64), |(l, h), w| (l.min(w.y_amplitude_m), h.max(w.y_amplitude_m)));
        lo >= FLOOR_M && hi / lo - 1.0 < SETTLE_TOL && lo >= DIED * self.largest()
    }

    fn died(&self) -> bool {
        match self.windows.last() {
            Some(w) if self.windows.len() >= 2 => w.y_amplitude_m < DIED * self.largest() || w.y_amplitude_m < FLOOR_M,
            _ => false,
        }
    }

    /// Whether the run can stop here: settled or died.
    pub fn early(&self) -> Option<Outcome> {
        if self.settled() {
            Some(Outcome::LimitCycle)
        } else if self.died() {
            Some(Outcome::Decayed)
        } else {
            None
        }
    }

    /// The envelope's exponential rates over the two halves of the last
    /// [`TREND_WINDOWS`] windows (fewer in a short run, at least 4).
    fn trend(&self) -> Option<(f64, f64)> {
        let n = self.windows.len().min(TREND_WINDOWS);
        let w = &self.windows[self.windows.len() - n..];
        if n < 4 || w.iter().any(|w| !(w.y_amplitude_m > 0.0)) {
            return None;
        }
        let pts: Vec<(f64, f64)> = w.iter().map(|w| (w.t_end_s, w.y_amplitude_m.ln())).collect();
        Some((slope(&pts[..n / 2]), slope(&pts[n / 2..])))
    }

    /// Frequency of the last second of y: upward crossings of its mean,
    /// interpolated between samples.
    fn frequency(&self) -> Option<f64> {
        let n = self.tail.len();
        if n < 3 {
            return None;
        }
        let mean = self.tail.iter().sum::<f64>() / n as f64;
        let mut crossings = Vec::new();
        for (i, (a, b)) in self.tail.iter().zip(self.tail.iter().skip(1)).enumerate() {
            let (a, b) = (a - mean, b - mean);
            if a < 0.0 && b >= 0.0 {
                crossings.push(i as f64 + a / (a - b));
            }
        }
        match (crossings.first(), crossings.last()) {
            (Some(&first), Some(&last)) if crossings.len() >= 3 && last > first => {
                Some((crossings.len() - 1) as f64 * self.rate_hz / (last - first))
            }
            _ => None,
        }
    }

    /// What the run measured; `stopped` is the guard's message when the
    /// model refused a state.
    pub fn finish(&self, stopped: Option<String>) -> Measured {
        let last = self.windows.last().copied();
        let partial = (!self.n.is_multiple_of(self.per_window)).then(|| WindowStat {
            t_end_s: self.n as f64 / self.rate_hz,
            y_amplitude_m: self.y.amplitude(),
            x_amplitude_m: self.x.amplitude(),
            y_peak_m: self.peak,
        });
        let shown = match (stopped.is_some(), last, partial) {
            (true, Some(l), Some(p)) => WindowStat {
                t_end_s: p.t_end_s,
                y_amplitude_m: l.y_amplitude_m.max(p.y_amplitude_m),
                x_amplitude_m: l.x_amplitude_m.max(p.x_amplitude_m),
                y_peak_m: l.y_peak_m.max(p.y_peak_m),
            },
            (_, Some(l), _) => l,
            (_, None, Some(p)) => p,
            (_, None, None) => WindowStat { t_end_s: 0.0, y_amplitude_m: 0.0, x_amplitude_m: 0.0, y_peak_m: 0.0 },
        };
        let trend = self.trend();
        let outcome = match (stopped, self.early(), trend) {
            (Some(m), _, _) => Outcome::ValidityLimit(m),
            (None, Some(o), _) => o,
            (None, None, Some((r1, r2))) if r2 < 0.0 && r1 < 0.0 && r2 <= STEADY_DECAY * r1 => Outcome::Decayed,
            (None, None, Some((_, r2))) if r2 < 0.0 => Outcome::StillShrinking,
            (None, None, Some(_)) => Outcome::StillGrowing,
            (None, None, None) => {
                let first = self.windows.first().map_or(0.0, |w| w.y_amplitude_m);
                if shown.y_amplitude_m < first {
                    Outcome::StillShrinking
                } else {
                    Outcome::StillGrowing
                }
            }
        };
        let t_settled_s = match outcome {
            Outcome::LimitCycle => {
                // Back from the end while within the band of the final window.
                let a = shown.y_amplitude_m;
                let inside = self.windows.iter().rev().take_while(|w| (w.y_amplitude_m / a - 1.0).abs() < SETTLE_TOL);
                let k = self.windows.len() - inside.count();
                Some(if k == 0 { 0.0 } else { self.windows[k - 1].t_end_s })
            }
            Outcome::Decayed if self.died() => {
                let floor = (DIED * self.largest()).max(FLOOR_M);
                let k = self.windows.iter().position(|w| w.y_amplitude_m < floor).unwrap_or(0);
                Some(if k == 0 { 0.0 } else { self.windows[k - 1].t_end_s })
            }
            _ => None,
        };
        Measured {
            outcome,
            y_amplitude_m: shown.y_amplitude_m,
            y_peak_m: shown.y_peak_m,
            x_amplitude_m: shown.x_amplitude_m,
            frequency_hz: self.frequency(),
            envelope_rate_1_s: trend.map(|t| t.1),
            t_settled_s,
            t_end_s: self.n as f64 / self.rate_hz,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-4;

    /// Feeds y = a(t) sin(2π·180 t) and a small x until the tracker would
    /// stop (as a run does) or `t_max`; returns what it measured.
    fn track(a: impl Fn(f64) -> f64, t_max: f64) -> Measured {
        let mut tr = Tracker::new(1.0 / DT);
        let n = (t_max / DT).round() as u64;
        for k in 1..=n {
            let t = k as f64 * DT;
            let w = std::f64::consts::TAU * 180.0 * t;
            if tr.push(a(t) * w.sin(), 1e-2 * a(t) * (w / 3.0).sin()) && tr.early().is_some() {
                break;
            }
        }
        tr.finish(None)
    }

    #[test]
    fn a_saturating_envelope_is_a_limit_cycle_with_its_amplitude_frequency_and_settling_time() {
        // Logistic growth from 1 µm to 0.2 mm at 8 1/s.
        let m = track(|t| 2e-4 / (1.0 + 199.0 * (-8.0 * t).exp()), 30.0);
        assert_eq!(m.outcome, Outcome::LimitCycle);
        assert!((m.y_amplitude_m / 2e-4 - 1.0).abs() < 0.01, "{}", m.y_amplitude_m);
        assert!((m.frequency_hz.unwrap() / 180.0 - 1.0).abs() < 1e-3, "{:?}", m.frequency_hz);
        let ts = m.t_settled_s.unwrap();
        // Within 1 % of the final amplitude from about t = 1.2 s.
        assert!((0.9..1.5).contains(&ts), "{ts}");
        assert!(m.t_end_s < 3.0, "stopped once settled: {}", m.t_end_s);
        assert!((m.x_amplitude_m / 2e-6 - 1.0).abs() < 0.02, "{}", m.x_amplitude_m);
    }

    #[test]
    fn steady_exponential_decay_is_decayed_and_steady_growth_is_still_growing() {
        // A slow decay (0.05 1/s: 2 s of trend shrink 10 %) never dies within
        // the run but is named decayed from its steady rate.
        let m = track(|t| 1e-6 * (-0.05 * t).exp(), 10.0);
        assert_eq!(m.outcome, Outcome::Decayed);
        assert!((m.envelope_rate_1_s.unwrap() + 0.05).abs() < 0.005, "{:?}", m.envelope_rate_1_s);
        // A fast one dies (below 1 % of its largest window) and stops early.
        let m = track(|t| 1e-6 * (-3.0 * t).exp(), 10.0);
        assert_eq!(m.outcome, Outcome::Decayed);
        assert!(m.t_end_s < 2.0 && m.t_settled_s.is_some(), "{m:?}");
        // A motion at round-off (a continuation from a decayed state) is no cycle.
        let m = track(|_| 3e-17, 5.0);
        assert_eq!(m.outcome, Outcome::Decayed);
        // Growth at 0.09 1/s (3.3 m/s, docs/model.md §3.8) is not a cycle.
        let m = track(|t| 1e-6 * (0.09 * t).exp(), 10.0);
        assert_eq!(m.outcome, Outcome::StillGrowing);
        assert!(m.t_settled_s.is_none());
    }

    #[test]
    fn an_envelope_slowing_towards_a_smaller_cycle_is_still_shrinking_until_it_settles() {
        // From 0.3 mm towards 0.2 mm at 1 1/s: after 3 s still 5 % above.
        let a = |t: f64| 2e-4 + 1e-4 * (-t).exp();
        assert_eq!(track(a, 3.0).outcome, Outcome::StillShrinking);
        let m = track(a, 20.0);
        assert_eq!(m.outcome, Outcome::LimitCycle);
        assert!((m.y_amplitude_m / 2e-4 - 1.0).abs() < 0.01);
    }

    #[test]
    fn a_stop_is_the_validity_limit_with_the_guards_message() {
        let mut tr = Tracker::new(1.0 / DT);
        for k in 1..=1234 {
            tr.push(1e-5 * (k as f64).sin(), 0.0);
        }
        let m = tr.finish(Some("strip speed at the exit reversed".into()));
        assert_eq!(m.outcome.to_string(), "validity limit: strip speed at the exit reversed");
        assert!(m.y_amplitude_m > 0.9e-5 && (m.t_end_s - 0.1234).abs() < 1e-12, "{m:?}");
        // A run stopped at its first step measured nothing, and says so without NaN.
        let m = Tracker::new(1.0 / DT).finish(Some("x".into()));
        assert!(m.y_amplitude_m == 0.0 && m.frequency_hz.is_none() && m.envelope_rate_1_s.is_none());
    }
}
