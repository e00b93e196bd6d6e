//! What a log implies about states it does not record directly, as timelines of changes
//! built in one pass over the messages in log-time order: the mission [`Phase`], each drone's
//! [`LinkState`] and the [`FlightMode`] in use. The rules read the console's own event
//! vocabulary (`crate::mission` logs an event at each phase change) and fall back on the
//! drones' statuses and setpoints where an event is missing.
//!
//! - Phase: `connecting` until a fleet `connect` event ("N of M drones connected") or until
//!   every drone has connected, failed or sent a state (`ready`). Fleet `takeoff` events at
//!   info level: from the floor → `taking off`, in the air ("airborne and holding") →
//!   `flying`. Fleet `land` events at info level: "all drones down" → `landed`, others in the
//!   air → `landing`. A fleet `failsafe` "STOP ALL" → `STOPPED` (final). Fallbacks on the
//!   connected drones' statuses (`flight_phase`): taking off and one `flying` → `flying`;
//!   landing and all `landed`/`idle`/`stopped` → `landed`; in the air and all `stopped` →
//!   `STOPPED`; and on setpoints: in the air and every connected drone last sent `stop` →
//!   `landed` if landing, else `STOPPED`.
//! - Link, from per-drone events (`<drone>: text`): `connect` "connected…" → connected,
//!   another info `connect` ("retrying") → connecting, a warning/error `connect` → failed;
//!   `disconnect` → lost (failed if it never connected). Every drone starts `connecting` (a
//!   recording starts with the mission); one with no link events counts as connected from its
//!   first state.
//! - Mode: the run's metadata (`fly on-board`), a `mode` event (`mode: off-board`), and the
//!   setpoints sent (rates → off-board, the others → on-board).
//!
//! Times are run-clock [`Nanos`].

use crate::mission::snapshot::{LinkState, Phase};
use crate::profile::FlightMode;
use crate::record::foxglove::LogLevel;
use crate::record::types::{DroneStatus, SetpointCommand};
use crate::record::{EventEntry, EventKind};
use crate::time::Nanos;

/// Value changes over time, oldest first; `at(t)` is the value of the last change at or
/// before `t`.
#[derive(Clone, Debug)]
pub struct Timeline<T> {
    initial: T,
    changes: Vec<(Nanos, T)>,
}

impl<T: Clone + PartialEq> Timeline<T> {
    pub fn new(initial: T) -> Self {
        Self {
            initial,
            changes: Vec::new(),
        }
    }

    /// Record `value` from `t_ns` on (a repeat of the current value is not a change).
    pub fn set(&mut self, t_ns: Nanos, value: T) {
        if *self.current() != value {
            self.changes.push((t_ns, value));
        }
    }

    pub fn current(&self) -> &T {
        self.changes.last().map_or(&self.initial, |c| &c.1)
    }

    pub fn at(&self, t_ns: Nanos) -> &T {
        let k = self.changes.partition_point(|c| c.0 <= t_ns);
        k.checked_sub(1)
            .map_or(&self.initial, |k| &self.changes[k].1)
    }

    /// The time of the first change to a value satisfying `f`, if any.
    pub fn first_time(&self, f: impl Fn(&T) -> bool) -> Option<Nanos> {
        self.changes.iter().find(|c| f(&c.1)).map(|c| c.0)
    }
}

/// The drone an event is about, from its `<drone>: text` message, and the text.
pub fn event_drone<'a>(e: &'a EventEntry, drones: &[String]) -> Option<(usize, &'a str)> {
    let (name, text) = e.message.split_once(": ")?;
    drones.iter().position(|d| d == name).map(|i| (i, text))
}

/// Per drone, what the phase rules need to know.
#[derive(Clone, Debug, Default)]
struct DroneFacts {
    heard: bool,
    last_setpoint_stop: Option<bool>,
    status_phase: String,
}

/// The mode a `FlightMode` display word names (`on-board`, `off-board`).
pub fn mode_named(word: &str) -> Option<FlightMode> {
    [FlightMode::Onboard, FlightMode::Offboard]
        .into_iter()
        .find(|m| m.to_string() == word.trim())
}

/// Builds the timelines; feed it the log's messages in time order.
#[derive(Clone, Debug)]
pub struct Tracker {
    pub phase: Timeline<Phase>,
    pub links: Vec<Timeline<LinkState>>,
    pub mode: Timeline<FlightMode>,
    facts: Vec<DroneFacts>,
    mode_seen: bool,
}

impl Tracker {
    pub fn new(drones: usize, mode: FlightMode) -> Self {
        Self {
            phase: Timeline::new(Phase::Connecting),
            // A recording starts with the mission, which starts by connecting every drone.
            links: vec![Timeline::new(LinkState::Connecting("connecting".into())); drones],
            mode: Timeline::new(mode),
            facts: vec![DroneFacts::default(); drones],
            mode_seen: false,
        }
    }

    fn airborne(&self) -> bool {
        matches!(
            self.phase.current(),
            Phase::TakingOff | Phase::Flying | Phase::Landing
        )
    }

    fn set_phase(&mut self, t_ns: Nanos, phase: Phase) {
        // An emergency stop is final: the drones are locked until rebooted.
        if *self.phase.current() != Phase::Stopped {
            self.phase.set(t_ns, phase);
        }
    }

    fn check_ready(&mut self, t_ns: Nanos) {
        if *self.phase.current() == Phase::Connecting && self.facts.iter().all(|f| f.heard) {
            self.set_phase(t_ns, Phase::Ready);
        }
    }

    /// The facts of the drones whose link is up.
    fn connected(&self) -> impl Iterator<Item = &DroneFacts> {
        self.facts
            .iter()
            .zip(&self.links)
            .filter(|(_, l)| *l.current() == LinkState::Connected)
            .map(|(f, _)| f)
    }

    /// True when there is a connected drone and every connected drone's status says one of
    /// `phases`.
    fn all_status(&self, phases: &[&str]) -> bool {
        let mut any = false;
        let all = self.connected().all(|f| {
            any = true;
            phases.contains(&f.status_phase.as_str())
        });
        any && all
    }

    /// An `/events` entry; `drone` is the drone it names, if any, and the rest of its text.
    pub fn on_event(&mut self, e: &EventEntry, drone: Option<(usize, &str)>) {
        let t = e.t_ns;
        let info = e.level <= LogLevel::Info;
        match (e.kind, drone) {
            (Some(EventKind::Connect), Some((i, text))) => {
                let state = if !info {
                    LinkState::Failed(text.strip_prefix("failed: ").unwrap_or(text).into())
                } else if text.starts_with("connected") {
                    LinkState::Connected
                } else {
                    LinkState::Connecting(text.into())
                };
                self.links[i].set(t, state);
                self.facts[i].heard = true;
            }
            (Some(EventKind::Disconnect), Some((i, why))) => {
                let was_up = self.links[i]
                    .first_time(|l| *l == LinkState::Connected)
                    .is_some();
                let why = why.to_string();
                let state = if was_up {
                    LinkState::Lost(why)
                } else {
                    LinkState::Failed(why)
                };
                self.links[i].set(t, state);
                self.facts[i].heard = true;
            }
            (Some(EventKind::Connect), None)
                if info && *self.phase.current() == Phase::Connecting =>
            {
                self.set_phase(t, Phase::Ready);
            }
            (Some(EventKind::Takeoff), None) if info => {
                let next = match self.phase.current() {
                    Phase::Connecting | Phase::Ready | Phase::Landed => Phase::TakingOff,
                    _ => Phase::Flying,
                };
                self.set_phase(t, next);
            }
            (Some(EventKind::Land), None) if info => {
                if e.message.starts_with("all drones down") {
                    self.set_phase(t, Phase::Landed);
                } else if self.airborne() {
                    self.set_phase(t, Phase::Landing);
                }
            }
            (Some(EventKind::Failsafe), None) if e.message.starts_with("STOP ALL") => {
                self.set_phase(t, Phase::Stopped);
            }
            (Some(EventKind::Mode), None) if info => {
                if let Some(m) = e.message.strip_prefix("mode: ").and_then(mode_named) {
                    self.mode.set(t, m);
                }
            }
            _ => {}
        }
        self.check_ready(t);
    }

    /// A state estimate of drone `i`.
    pub fn on_state(&mut self, t_ns: Nanos, i: usize) {
        if !self.facts[i].heard {
            self.facts[i].heard = true;
            // No link events for this drone: its telemetry says it is connected.
            self.links[i].set(t_ns, LinkState::Connected);
            self.check_ready(t_ns);
        }
    }

    /// A status of drone `i`.
    pub fn on_status(&mut self, t_ns: Nanos, i: usize, s: &DroneStatus) {
        self.facts[i].status_phase = s.flight_phase.clone();
        match self.phase.current() {
            Phase::TakingOff if s.flight_phase == "flying" => self.set_phase(t_ns, Phase::Flying),
            Phase::Landing if self.all_status(&["landed", "idle", "stopped"]) => {
                self.set_phase(t_ns, Phase::Landed)
            }
            _ => {}
        }
        if self.airborne() && self.all_status(&["stopped"]) {
            self.set_phase(t_ns, Phase::Stopped);
        }
    }

    /// A setpoint sent to drone `i`.
    pub fn on_setpoint(&mut self, t_ns: Nanos, i: usize, c: &SetpointCommand) {
        let stop = matches!(c, SetpointCommand::Stop);
        self.facts[i].last_setpoint_stop = Some(stop);
        if !stop {
            let mode = match c {
                SetpointCommand::Rates { .. } => FlightMode::Offboard,
                _ => FlightMode::Onboard,
            };
            if !self.mode_seen && self.mode.changes.is_empty() {
                // The first setpoint says what the run started in.
                self.mode = Timeline::new(mode);
            } else {
                self.mode.set(t_ns, mode);
            }
            self.mode_seen = true;
        }
        // Drones whose link is gone cannot be sent anything: they do not hold up the rule.
        let all_stopped = self
            .connected()
            .all(|f| f.last_setpoint_stop != Some(false));
        if stop && self.airborne() && all_stopped {
            let next = if *self.phase.current() == Phase::Landing {
                Phase::Landed
            } else {
                Phase::Stopped
            };
            self.set_phase(t_ns, next);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(t_ns: Nanos, kind: EventKind, message: &str) -> EventEntry {
        EventEntry {
            t_ns,
            level: LogLevel::Info,
            kind: Some(kind),
            name: kind.as_str().into(),
            message: message.into(),
        }
    }

    fn feed(tr: &mut Tracker, e: EventEntry, drones: &[String]) {
        let d = event_drone(&e, drones);
        tr.on_event(&e, d);
    }

    #[test]
    fn phases_follow_events_and_an_all_stop() {
        let names = vec!["cf1".to_string(), "cf2".to_string()];
        let mut tr = Tracker::new(2, FlightMode::Onboard);
        feed(&mut tr, ev(1, EventKind::Connect, "cf1: connected"), &names);
        assert_eq!(*tr.phase.current(), Phase::Connecting);
        feed(
            &mut tr,
            ev(2, EventKind::Disconnect, "cf2: timeout"),
            &names,
        );
        assert_eq!(*tr.phase.at(2), Phase::Ready);
        assert_eq!(*tr.links[1].at(2), LinkState::Failed("timeout".into()));
        feed(&mut tr, ev(3, EventKind::Takeoff, "take-off"), &names);
        feed(
            &mut tr,
            ev(4, EventKind::Takeoff, "airborne and holding"),
            &names,
        );
        let hover = SetpointCommand::Stop;
        let rates = SetpointCommand::Rates {
            roll_rate_rad_s: 0.0,
            pitch_rate_rad_s: 0.0,
            yaw_rate_rad_s: 0.0,
            thrust_n: 0.3,
            wire: Default::default(),
        };
        tr.on_setpoint(5, 0, &rates);
        tr.on_setpoint(6, 0, &hover);
        assert_eq!(*tr.phase.at(6), Phase::Stopped);
        assert_eq!(*tr.phase.at(5), Phase::Flying);
        assert_eq!(*tr.phase.at(3), Phase::TakingOff);
        assert_eq!(
            *tr.mode.at(0),
            FlightMode::Offboard,
            "the first setpoint's mode"
        );
        assert_eq!(
            *tr.links[0].at(0),
            LinkState::Connecting("connecting".into())
        );
    }

    #[test]
    fn a_drop_after_connecting_is_a_loss_and_states_imply_a_link() {
        let names = vec!["cf1".to_string(), "cf2".to_string()];
        let mut tr = Tracker::new(2, FlightMode::Onboard);
        tr.on_state(10, 1);
        feed(
            &mut tr,
            ev(11, EventKind::Connect, "cf1: connected on sim://cf1"),
            &names,
        );
        feed(
            &mut tr,
            ev(20, EventKind::Disconnect, "cf1: no acks"),
            &names,
        );
        assert_eq!(*tr.links[1].at(10), LinkState::Connected);
        assert_eq!(*tr.links[0].at(20), LinkState::Lost("no acks".into()));
        assert_eq!(*tr.phase.at(11), Phase::Ready);
        assert_eq!(tr.phase.first_time(|p| *p == Phase::Ready), Some(11));
    }

    #[test]
    fn the_consoles_own_event_vocabulary_drives_links_phases_and_mode() {
        let names = vec!["cf1".to_string(), "cf2".to_string()];
        let mut tr = Tracker::new(2, FlightMode::Onboard);
        let mut failed = ev(1, EventKind::Connect, "cf2: failed: no answer on sim://cf2");
        failed.level = LogLevel::Error;
        feed(&mut tr, failed, &names);
        assert_eq!(
            *tr.links[1].at(1),
            LinkState::Failed("no answer on sim://cf2".into())
        );
        feed(&mut tr, ev(2, EventKind::Connect, "cf2: retrying"), &names);
        assert_eq!(*tr.links[1].at(2), LinkState::Connecting("retrying".into()));
        feed(
            &mut tr,
            ev(3, EventKind::Connect, "2 of 2 drones connected and ready"),
            &names,
        );
        assert_eq!(*tr.phase.at(3), Phase::Ready);
        feed(&mut tr, ev(4, EventKind::Mode, "mode: off-board"), &names);
        assert_eq!(*tr.mode.at(4), FlightMode::Offboard);
        assert_eq!(*tr.mode.at(3), FlightMode::Onboard);
        let mut refused = ev(5, EventKind::Takeoff, "cannot take off while connecting");
        refused.level = LogLevel::Warning;
        feed(&mut tr, refused, &names);
        assert_eq!(
            *tr.phase.at(5),
            Phase::Ready,
            "a refused take-off changes nothing"
        );
        feed(
            &mut tr,
            ev(6, EventKind::Takeoff, "take-off of 2 drones"),
            &names,
        );
        feed(
            &mut tr,
            ev(7, EventKind::Takeoff, "airborne and holding"),
            &names,
        );
        feed(
            &mut tr,
            ev(8, EventKind::Land, "quit: landing first"),
            &names,
        );
        feed(&mut tr, ev(8, EventKind::Land, "landing 2 drones"), &names);
        feed(&mut tr, ev(9, EventKind::Land, "all drones down"), &names);
        let phases: Vec<Phase> = (5..=9).map(|t| *tr.phase.at(t)).collect();
        assert_eq!(
            phases,
            [
                Phase::Ready,
                Phase::TakingOff,
                Phase::Flying,
                Phase::Landing,
                Phase::Landed
            ]
        );
        feed(
            &mut tr,
            ev(10, EventKind::Takeoff, "take-off of 2 drones"),
            &names,
        );
        feed(
            &mut tr,
            ev(11, EventKind::Failsafe, "STOP ALL: emergency stop sent"),
            &names,
        );
        feed(
            &mut tr,
            ev(12, EventKind::Takeoff, "take-off of 2 drones"),
            &names,
        );
        assert_eq!(*tr.phase.at(10), Phase::TakingOff);
        assert_eq!(*tr.phase.at(12), Phase::Stopped, "a stop is final");
        assert_eq!(mode_named("on-board"), Some(FlightMode::Onboard));
        assert_eq!(mode_named("sideways"), None);
    }
}
