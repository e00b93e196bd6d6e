//! `Logbook`: what the live console holds for one flight — the recorder (if recording) and
//! the live [`FlightStats`], fed together with one call so the summary printed at the end
//! is computed from exactly the records that were logged, in the same order review reads
//! them back.

use super::config::RecordError;
use super::message::Record;
use super::run::RunInfo;
use super::stats::{FlightStats, StatsConfig};
use super::summary::FlightSummary;
use super::writer::{Recorder, RecordingReport};
use crate::time::Nanos;

/// See the module docs.
pub struct Logbook {
    stats: FlightStats,
    recorder: Option<Recorder>,
}

impl Logbook {
    /// A logbook for `run`; `recorder` is `None` when recording is off.
    pub fn new(run: RunInfo, recorder: Option<Recorder>) -> Self {
        Self::with_stats(run, recorder, StatsConfig::default())
    }

    /// A logbook whose statistics use `stats` (e.g. the profile's reach tolerance).
    pub fn with_stats(run: RunInfo, recorder: Option<Recorder>, stats: StatsConfig) -> Self {
        Self {
            stats: FlightStats::new(run, stats),
            recorder,
        }
    }

    /// Account for `record` and queue it for the file (never blocks). Returns false if the
    /// recorder dropped it (it still counts in the live statistics).
    pub fn log(&mut self, t_ns: Nanos, record: Record) -> bool {
        self.stats.observe(t_ns, &record);
        match &self.recorder {
            Some(r) => r.log(t_ns, record),
            None => true,
        }
    }

    pub fn stats(&self) -> &FlightStats {
        &self.stats
    }

    pub fn recorder(&self) -> Option<&Recorder> {
        self.recorder.as_ref()
    }

    /// The summary so far (with the recorder's drops so far).
    pub fn summary(&self) -> FlightSummary {
        let mut s = self.stats.summary();
        s.dropped = self.recorder.as_ref().map_or(0, Recorder::dropped);
        s
    }

    /// Finish the recording and return the final summary and the recorder's report.
    pub fn finish(mut self) -> (FlightSummary, Option<Result<RecordingReport, RecordError>>) {
        let report = self.recorder.take().map(Recorder::finish);
        if let Some(Ok(r)) = &report {
            self.stats.set_dropped(r.dropped);
        }
        (self.stats.summary(), report)
    }
}
