//! The playback position: play/pause, speed, steps and seeks over a log's span. Pure: the
//! caller says how much real time passed ([`Playback::advance`]); the position moves by that
//! × the speed while playing and is always clamped to `[start_s, end_s]`.
//!
//! Units: seconds of log time (the run clock), real seconds for `advance`.

/// The speeds `Faster` / `Slower` step through.
pub const SPEEDS: [f64; 7] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0];
/// Index of ×1 in [`SPEEDS`].
const NORMAL: usize = 2;
/// One step (`.` / `,`), s of log time.
pub const STEP_S: f64 = 0.1;

/// See the module docs.
#[derive(Clone, Debug, PartialEq)]
pub struct Playback {
    start_s: f64,
    end_s: f64,
    t_s: f64,
    playing: bool,
    speed: usize,
}

impl Playback {
    /// Paused at `start_s`, ×1. A span given backwards (or not finite) collapses to a point.
    pub fn new(start_s: f64, end_s: f64) -> Self {
        let start_s = if start_s.is_finite() { start_s } else { 0.0 };
        let end_s = if end_s.is_finite() {
            end_s.max(start_s)
        } else {
            start_s
        };
        Self {
            start_s,
            end_s,
            t_s: start_s,
            playing: false,
            speed: NORMAL,
        }
    }

    /// The same position, play state and speed over a longer (or shorter) span: a live
    /// flight's log grew. Standing at the old end (following the flight), it moves to the
    /// new end.
    pub fn respan(&mut self, start_s: f64, end_s: f64) {
        let following = self.t_s >= self.end_s - 1e-9;
        let mut next = Playback::new(start_s, end_s);
        next.playing = self.playing;
        next.speed = self.speed;
        next.t_s = if following {
            next.end_s
        } else {
            self.t_s.clamp(next.start_s, next.end_s)
        };
        *self = next;
    }

    pub fn t_s(&self) -> f64 {
        self.t_s
    }

    pub fn start_s(&self) -> f64 {
        self.start_s
    }

    pub fn end_s(&self) -> f64 {
        self.end_s
    }

    pub fn playing(&self) -> bool {
        self.playing
    }

    /// Log seconds per real second.
    pub fn speed(&self) -> f64 {
        SPEEDS[self.speed]
    }

    /// Move on by `dt_s` real seconds × speed while playing; at the end, playback pauses.
    /// Returns whether the position moved.
    pub fn advance(&mut self, dt_s: f64) -> bool {
        if !self.playing || !dt_s.is_finite() || dt_s <= 0.0 {
            return false;
        }
        let before = self.t_s;
        self.seek_to(self.t_s + dt_s * self.speed());
        if self.t_s >= self.end_s {
            self.playing = false;
        }
        self.t_s != before
    }

    /// Play or pause; playing from the end starts again from the beginning.
    pub fn toggle_play(&mut self) {
        if !self.playing && self.t_s >= self.end_s {
            self.t_s = self.start_s;
        }
        self.playing = !self.playing && self.end_s > self.start_s;
    }

    pub fn pause(&mut self) {
        self.playing = false;
    }

    pub fn faster(&mut self) {
        self.speed = (self.speed + 1).min(SPEEDS.len() - 1);
    }

    pub fn slower(&mut self) {
        self.speed = self.speed.saturating_sub(1);
    }

    /// One [`STEP_S`] forward or back; pauses.
    pub fn step(&mut self, forward: bool) {
        self.playing = false;
        self.seek_by(if forward { STEP_S } else { -STEP_S });
    }

    /// Jump by `delta_s` (negative = back), clamped; the play state is kept.
    pub fn seek_by(&mut self, delta_s: f64) {
        if delta_s.is_finite() {
            self.seek_to(self.t_s + delta_s);
        }
    }

    /// Jump to `t_s`, clamped to the span; the play state is kept.
    pub fn seek_to(&mut self, t_s: f64) {
        if t_s.is_finite() {
            self.t_s = t_s.clamp(self.start_s, self.end_s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plays_at_speed_and_stops_at_the_end() {
        let mut p = Playback::new(0.0, 10.0);
        assert!(!p.advance(1.0), "paused: no movement");
        p.toggle_play();
        p.faster();
        assert!(p.advance(1.5));
        assert_eq!(p.t_s(), 3.0);
        for _ in 0..10 {
            p.faster();
        }
        assert_eq!(p.speed(), 16.0);
        p.advance(1.0);
        assert_eq!((p.t_s(), p.playing()), (10.0, false));
        p.toggle_play();
        assert_eq!(
            (p.t_s(), p.playing()),
            (0.0, true),
            "play at the end restarts"
        );
    }

    #[test]
    fn steps_pause_and_seeks_clamp() {
        let mut p = Playback::new(2.0, 4.0);
        p.toggle_play();
        p.step(true);
        assert!(!p.playing());
        assert!((p.t_s() - 2.1).abs() < 1e-12);
        p.seek_by(-10.0);
        assert_eq!(p.t_s(), 2.0);
        p.seek_by(f64::NAN);
        p.seek_to(f64::INFINITY);
        assert_eq!(p.t_s(), 2.0);
        for _ in 0..10 {
            p.slower();
        }
        assert_eq!(p.speed(), 0.25);
        let empty = Playback::new(5.0, f64::NAN);
        assert_eq!((empty.start_s(), empty.end_s()), (5.0, 5.0));
    }
}
