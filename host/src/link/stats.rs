//! What a link to a board elsewhere measures: round trips, overruns, the
//! board's own times and instruction counts.

use std::time::Duration;

use super::Samples;

/// Measurements of a paced run.
#[derive(Clone, Debug, Default)]
pub struct LinkStats {
    /// Send → answer, per answered tick, in time or late (a late answer is
    /// measured when it arrives and is discarded), ns.
    pub latency_ns: Samples,
    /// Answers that came after their deadline (realtime).
    pub late_answers: u64,
    /// Host work between an answer and the next tick's send (plant, sensor
    /// model, codec, trace), ns.
    pub host_exec_ns: Samples,
    /// Realtime: how late the host sent each tick after its scheduled start, ns.
    pub start_lag_ns: Samples,
    /// Realtime: ticks after the grace period sent more than one period late.
    pub late_starts: u64,
    /// Firmware tick time as it reports it, ns.
    pub firmware_exec_ns: Samples,
    /// Overruns after the grace period.
    pub overruns: u64,
    /// Overruns during the grace period.
    pub grace_overruns: u64,
    /// Ticks exchanged.
    pub ticks: u64,
    /// Firmware process id (QEMU's over `--link qemu`; 0 for a board on a
    /// serial line).
    pub firmware_pid: u32,
    /// A board image's instructions per controller tick, per answered tick
    /// (`firmware::stream` `Answer.instructions`; empty when the board
    /// does not count them).
    pub board_instructions: Vec<u32>,
    /// A board image's instructions per whole record, per answered tick
    /// (`Answer.handling`: decoding, the tick, encoding the frame).
    pub board_handling: Vec<u32>,
    /// The CRC of the configuration the board confirmed at start
    /// (`firmware::stream::config_crc`: a board's `Ready`, `mill-firmware`'s
    /// ready envelope), checked against the host's; `None` in-process.
    pub config_crc: Option<u32>,
}

impl LinkStats {
    /// Response latency percentile, µs.
    pub fn latency_us(&self, p: f64) -> f64 {
        self.latency_ns.percentile_us(p)
    }
}

/// A duration as a sample, saturating at `u32::MAX` ns (4.3 s).
pub(crate) fn nanos(d: Duration) -> u32 {
    d.as_nanos().min(u128::from(u32::MAX)) as u32
}

/// A copy of a sample, sorted.
pub fn sorted(v: &[u32]) -> Vec<u32> {
    let mut s = v.to_vec();
    s.sort_unstable();
    s
}

/// Percentile (nearest rank) of a sorted sample, in µs.
pub fn percentile_us(sorted: &[u32], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((p / 100.0) * sorted.len() as f64).ceil().max(1.0) as usize;
    f64::from(sorted[rank.min(sorted.len()) - 1]) / 1000.0
}
