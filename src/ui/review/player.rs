//! [`Player`]: a read log, its [`LogIndex`] and a [`Playback`] position, driven by
//! [`ReviewAction`]s; [`Player::snapshot`] is the review screen's frame at the position.
//!
//! Action semantics: play/pause (playing from the end restarts), speed ×0.25 … ×16, a step is
//! [`super::playback::STEP_S`] and pauses, seeks are clamped to the log's span and keep the
//! play state; next / previous event jump to the nearest event strictly after / before the
//! position (keeping the play state); next alarm jumps to the next time an alarm came on
//! (a separation warning or violation starting, or an alarm/failsafe event) and pauses there,
//! so the operator sees it. A jump with nowhere to go leaves the position alone.
//!
//! Units: seconds of log time (the run clock); the log's first message is the start.

use crate::mission::snapshot::{ReviewView, Snapshot};
use crate::record::FlightLog;
use crate::time::Nanos;
use crate::ui::keys::ReviewAction;

use super::index::LogIndex;
use super::playback::Playback;

fn ns_of(t_s: f64) -> Nanos {
    if t_s.is_finite() && t_s > 0.0 {
        (t_s * 1e9).round() as Nanos
    } else {
        0
    }
}

fn s_of(t_ns: Nanos) -> f64 {
    t_ns as f64 * 1e-9
}

/// See the module docs.
#[derive(Clone, Debug)]
pub struct Player {
    log: FlightLog,
    index: LogIndex,
    playback: Playback,
    file: String,
}

impl Player {
    /// Index `log` (one pass) and stand paused at its first message, ×1.
    pub fn new(log: FlightLog) -> Self {
        let index = LogIndex::new(&log);
        let playback = Playback::new(s_of(index.start_ns), s_of(index.end_ns));
        let file = log.path().display().to_string();
        Self {
            log,
            index,
            playback,
            file,
        }
    }

    /// A newer `log` of the same (live) flight: re-indexed, the position kept, or at the
    /// new end while following ([`Playback::respan`]).
    pub fn refresh(&mut self, log: FlightLog) {
        let index = LogIndex::new(&log);
        self.playback
            .respan(s_of(index.start_ns), s_of(index.end_ns));
        self.file = log.path().display().to_string();
        self.log = log;
        self.index = index;
    }

    pub fn log(&self) -> &FlightLog {
        &self.log
    }

    pub fn index(&self) -> &LogIndex {
        &self.index
    }

    pub fn playback(&self) -> &Playback {
        &self.playback
    }

    /// The playback position, s.
    pub fn t_s(&self) -> f64 {
        self.playback.t_s()
    }

    /// Apply one action. Returns false for [`ReviewAction::Quit`] (the caller stops).
    pub fn apply(&mut self, action: ReviewAction) -> bool {
        let p = &mut self.playback;
        match action {
            ReviewAction::TogglePlay => p.toggle_play(),
            ReviewAction::Faster => p.faster(),
            ReviewAction::Slower => p.slower(),
            ReviewAction::StepForward => p.step(true),
            ReviewAction::StepBack => p.step(false),
            ReviewAction::Seek { delta_s } => p.seek_by(delta_s),
            ReviewAction::NextEvent => {
                if let Some(t) = self.next_event_s() {
                    self.playback.seek_to(t);
                }
            }
            ReviewAction::PrevEvent => {
                if let Some(t) = self.prev_event_s() {
                    self.playback.seek_to(t);
                }
            }
            ReviewAction::NextAlarm => {
                if let Some(t) = self.next_alarm_s() {
                    self.playback.seek_to(t);
                    self.playback.pause();
                }
            }
            ReviewAction::Quit => return false,
        }
        true
    }

    /// Let `dt_s` real seconds pass (moves the position while playing).
    pub fn advance(&mut self, dt_s: f64) -> bool {
        self.playback.advance(dt_s)
    }

    /// Jump to `t_s` (clamped), keeping the play state.
    pub fn seek_to(&mut self, t_s: f64) {
        self.playback.seek_to(t_s);
    }

    /// The first event strictly after the position, s.
    pub fn next_event_s(&self) -> Option<f64> {
        let t = ns_of(self.t_s());
        let times = &self.index.event_times_ns;
        times
            .get(times.partition_point(|&e| e <= t))
            .map(|&e| s_of(e))
    }

    /// The last event strictly before the position, s.
    pub fn prev_event_s(&self) -> Option<f64> {
        let t = ns_of(self.t_s());
        let times = &self.index.event_times_ns;
        let k = times.partition_point(|&e| e < t);
        k.checked_sub(1).map(|k| s_of(times[k]))
    }

    /// The next time after the position that an alarm came on, s.
    pub fn next_alarm_s(&self) -> Option<f64> {
        let t = ns_of(self.t_s());
        let on = &self.index.alarm_onsets_ns;
        on.get(on.partition_point(|&a| a <= t)).map(|&a| s_of(a))
    }

    /// The review frame at the playback position.
    pub fn snapshot(&self) -> Snapshot {
        self.snapshot_at(self.t_s())
    }

    /// The review frame at `t_s` (with the current play state and speed).
    pub fn snapshot_at(&self, t_s: f64) -> Snapshot {
        let mut s = self.index.frame(&self.log, ns_of(t_s));
        s.review = Some(ReviewView {
            file: self.file.clone(),
            duration_s: self.playback.end_s(),
            playing: self.playback.playing(),
            speed: self.playback.speed(),
        });
        s
    }
}
