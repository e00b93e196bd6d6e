//! What a log implies about states it does not record directly, as timelines of changes
//! built in one pass over the messages in log-time order: the mission [`Phase`], each drone's
//! [`LinkState`] and the [`FlightMode`] in use.
//!
//! Rules (the recorder logs events and telemetry, not the mission's state machine):
//! - Phase: `connecting` until every drone has connected, failed or sent a state (`ready`);
//!   a `takeoff` event → `taking off`; a `formation` event, or a drone status reporting
//!   `flying` while taking off → `flying`; a `land` event → `landing`; while landing, every
//!   drone's status `landed`/`idle` → `landed`; while airborne, every connected drone that
//!   was sent setpoints last sent `stop` → `landed` if it was landing, `STOPPED` otherwise.
//! - Link: `connect` events (messages `<drone>: …`) → connected; `disconnect` → lost (or
//!   failed, before the drone ever connected), with the message as the reason. A drone with no
//!   link events counts as connected from its first state.
//! - Mode: off-board while the newest non-stop setpoint is a rates setpoint, on-board for the
//!   other setpoint kinds.
//!
//! Times are run-clock [`Nanos`].

use crate::mission::snapshot::{LinkState, Phase};
use crate::profile::FlightMode;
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
            links: vec![Timeline::new(LinkState::Idle); drones],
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

    fn check_ready(&mut self, t_ns: Nanos) {
        if *self.phase.current() == Phase::Connecting && self.facts.iter().all(|f| f.heard) {
            self.phase.set(t_ns, Phase::Ready);
        }
    }

    /// An `/events` entry about drone `drone` (if it names one).
    pub fn on_event(&mut self, e: &EventEntry, drone: Option<(usize, &str)>) {
        let t = e.t_ns;
        match (e.kind, drone) {
            (Some(EventKind::Connect), Some((i, _))) => {
                self.links[i].set(t, LinkState::Connected);
                self.facts[i].heard = true;
            }
            (Some(EventKind::Disconnect), Some((i, why))) => {
                let was_up = self.links[i]
                    .first_time(|l| *l == LinkState::Connected)
                    .is_some();
                let why = why.to_string();
                self.links[i].set(
                    t,
                    if was_up {
                        LinkState::Lost(why)
                    } else {
                        LinkState::Failed(why)
                    },
                );
                self.facts[i].heard = true;
            }
            (Some(EventKind::Takeoff), None) => self.phase.set(t, Phase::TakingOff),
            (Some(EventKind::Formation), None) if self.airborne() => {
                self.phase.set(t, Phase::Flying)
            }
            (Some(EventKind::Land), None) if self.airborne() => self.phase.set(t, Phase::Landing),
            _ => {}
        }
        self.check_ready(t);
    }

    /// A state estimate of drone `i`.
    pub fn on_state(&mut self, t_ns: Nanos, i: usize) {
        if !self.facts[i].heard {
            self.facts[i].heard = true;
            if *self.links[i].current() == LinkState::Idle {
                self.links[i].set(t_ns, LinkState::Connected);
            }
            self.check_ready(t_ns);
        }
    }

    /// A status of drone `i`.
    pub fn on_status(&mut self, t_ns: Nanos, i: usize, s: &DroneStatus) {
        self.facts[i].status_phase = s.flight_phase.clone();
        let phase = *self.phase.current();
        if phase == Phase::TakingOff && s.flight_phase == "flying" {
            self.phase.set(t_ns, Phase::Flying);
        }
        if phase == Phase::Landing
            && self
                .facts
                .iter()
                .all(|f| matches!(f.status_phase.as_str(), "landed" | "idle"))
        {
            self.phase.set(t_ns, Phase::Landed);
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
            if self.mode_seen {
                self.mode.set(t_ns, mode);
            } else {
                // The first setpoint says what the run started in.
                self.mode = Timeline::new(mode);
                self.mode_seen = true;
            }
        }
        // Drones whose link is gone cannot be sent anything: they do not hold up the rule.
        let all_stopped = self
            .facts
            .iter()
            .zip(&self.links)
            .filter(|(_, l)| *l.current() == LinkState::Connected)
            .all(|(f, _)| f.last_setpoint_stop != Some(false));
        if stop && self.airborne() && all_stopped {
            let next = if *self.phase.current() == Phase::Landing {
                Phase::Landed
            } else {
                Phase::Stopped
            };
            self.phase.set(t_ns, next);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::foxglove::LogLevel;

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
        feed(&mut tr, ev(4, EventKind::Formation, "formation 1"), &names);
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
        assert_eq!(*tr.links[0].at(0), LinkState::Idle);
    }

    #[test]
    fn a_drop_after_connecting_is_a_loss_and_states_imply_a_link() {
        let names = vec!["cf1".to_string(), "cf2".to_string()];
        let mut tr = Tracker::new(2, FlightMode::Onboard);
        tr.on_state(10, 1);
        feed(&mut tr, ev(11, EventKind::Connect, "cf1: ok"), &names);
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
}
