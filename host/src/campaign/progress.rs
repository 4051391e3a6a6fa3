//! Progress of a plan, a run or a merge: cases done, rate and time left.
//! On a terminal (stderr) the line is redrawn five times a second; in a
//! file or a pipe (a Slurm job's log) it is written once a minute, so that
//! a short command writes nothing more than before and a long one shows
//! that it lives.

use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Seconds as `1 h 02 min`, `3 min 05 s`, `12.3 s` or `250 ms`.
pub fn duration(s: f64) -> String {
    if s >= 3600.0 {
        format!("{} h {:02} min", (s / 3600.0) as u64, ((s % 3600.0) / 60.0) as u64)
    } else if s >= 60.0 {
        format!("{} min {:02} s", (s / 60.0) as u64, (s % 60.0) as u64)
    } else if s >= 1.0 {
        format!("{s:.1} s")
    } else {
        format!("{:.0} ms", 1e3 * s)
    }
}

/// The progress line of `done` of `total` cases after `elapsed`.
pub fn line(label: &str, done: usize, total: usize, elapsed: Duration) -> String {
    let t = elapsed.as_secs_f64();
    let rate = if t > 0.0 { done as f64 / t } else { 0.0 };
    let left = if rate > 0.0 { duration(total.saturating_sub(done) as f64 / rate) } else { "?".into() };
    format!("{label}: {done} of {total} cases, {rate:.0} cases/s, {left} left")
}

/// A progress meter of one command.
pub struct Progress {
    label: String,
    tty: bool,
    started: Instant,
    /// When it last wrote, and whether it wrote at all.
    last: Mutex<(Instant, bool)>,
}

impl Progress {
    /// Progress of `label` on stderr.
    pub fn new(label: &str) -> Self {
        Self::with(label, std::io::IsTerminal::is_terminal(&std::io::stderr()))
    }

    /// Progress as on a terminal (`tty`) or in a log.
    pub fn with(label: &str, tty: bool) -> Self {
        let now = Instant::now();
        Self { label: label.into(), tty, started: now, last: Mutex::new((now, false)) }
    }

    /// The line to write now for `done` of `total`, if any.
    pub fn due(&self, done: usize, total: usize) -> Option<String> {
        let every = if self.tty { Duration::from_millis(200) } else { Duration::from_secs(60) };
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        let now = Instant::now();
        let end = self.tty && done >= total && last.1;
        if now.duration_since(last.0) < every && !end {
            return None;
        }
        *last = (now, true);
        Some(line(&self.label, done, total, now.duration_since(self.started)))
    }

    /// Tells it `done` of `total` cases (any thread).
    pub fn tick(&self, done: usize, total: usize) {
        if let Some(text) = self.due(done, total) {
            if self.tty {
                ipc::err!("\r  {text}\x1b[K");
            } else {
                ipc::errln!("  {text}");
            }
        }
    }

    /// Ends the line on a terminal.
    pub fn finish(&self) {
        if self.tty && self.last.lock().unwrap_or_else(|e| e.into_inner()).1 {
            ipc::errln!();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_gets_a_line_a_minute_and_a_terminal_a_redraw() {
        let log = Progress::with("shard 0/1", false);
        assert_eq!(log.due(10, 100), None, "nothing in the first minute");
        *log.last.lock().unwrap() = (Instant::now() - Duration::from_secs(61), false);
        let text = log.due(50, 100).unwrap();
        assert!(text.starts_with("shard 0/1: 50 of 100 cases, ") && text.ends_with(" left"), "{text}");
        assert_eq!(log.due(51, 100), None);
        let tty = Progress::with("plan", true);
        *tty.last.lock().unwrap() = (Instant::now() - Duration::from_secs(1), false);
        assert!(tty.due(1, 4).is_some());
        assert!(tty.due(4, 4).is_some(), "the last count is always drawn");
        assert_eq!(line("merge", 30, 90, Duration::from_secs(10)), "merge: 30 of 90 cases, 3 cases/s, 20.0 s left");
    }
}
