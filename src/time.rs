//! One time type for the whole crate: `u64` nanoseconds since the start of a run, as MCAP
//! uses. All control, simulation and logging code takes time from `tokio::time::Instant`
//! (so tests can run on tokio's paused clock) and converts it here.

use tokio::time::Instant;

/// Nanoseconds since a run's epoch.
pub type Nanos = u64;

/// The clock of one run: a tokio instant (virtual or real) plus the wall-clock time of that
/// instant, so that logs carry real UTC times while everything inside uses one monotonic base.
#[derive(Clone, Copy, Debug)]
pub struct RunClock {
    start: Instant,
    /// Wall-clock time of `start`, nanoseconds since the Unix epoch.
    start_unix_ns: u64,
}

impl RunClock {
    /// A clock whose epoch is now.
    pub fn start_now() -> Self {
        let start_unix_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        Self {
            start: Instant::now(),
            start_unix_ns,
        }
    }

    /// Nanoseconds since this clock's epoch.
    pub fn now_ns(&self) -> Nanos {
        self.ns_at(Instant::now())
    }

    /// Nanoseconds since this clock's epoch at `t` (0 for instants before the epoch).
    pub fn ns_at(&self, t: Instant) -> Nanos {
        t.saturating_duration_since(self.start).as_nanos() as u64
    }

    /// Seconds since this clock's epoch.
    pub fn now_s(&self) -> f64 {
        self.now_ns() as f64 * 1e-9
    }

    /// The tokio instant of this clock's epoch.
    pub fn start(&self) -> Instant {
        self.start
    }

    /// Unix time (ns) of this clock's epoch: add to a [`Nanos`] to get wall-clock time.
    pub fn start_unix_ns(&self) -> u64 {
        self.start_unix_ns
    }
}
