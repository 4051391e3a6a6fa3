//! The process's stop request: set by `mill-host`'s signal handler (Ctrl-C,
//! SIGTERM), read by every piece of work that stops cleanly (a run, a
//! sweep, a study, a bench, a campaign worker, a build of an artifact).
//! Its own module: a build does not depend on the simulator to see it.

/// Set by the signal handler of `mill-host` (Ctrl-C, SIGTERM); every run
/// checks it once per tick and stops cleanly.
pub static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Pieces of work under way that check [`INTERRUPTED`] and stop cleanly
/// (a run, a sweep, a bench, a campaign worker). With none, Ctrl-C ends the
/// process at once: nothing is half-written, and a blocked read (a scenario
/// from a pipe that never ends) must not keep it alive.
pub static ACTIVE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Counts one piece of work in [`ACTIVE`] while it lives.
pub struct Active(());

impl Active {
    /// Starts counting.
    pub fn start() -> Self {
        ACTIVE.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Self(())
    }
}

impl Drop for Active {
    fn drop(&mut self) {
        ACTIVE.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
    }
}
