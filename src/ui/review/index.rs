//! [`LogIndex`]: everything a review frame needs, laid out by time in one pass over a
//! [`FlightLog`] — per-drone series of every per-drone topic, the separation series with each
//! sample's alarm level and the lowest distance so far, planner calls with prefix counts and
//! prefix p50/p99 solve times, the event lines, alarm onsets, and the phase / link / mode
//! timelines. Building it is O(messages); every lookup afterwards is a binary search, so a
//! frame anywhere in a long log costs the same as a frame at its start.
//!
//! Units: run-clock [`Nanos`] for times, metres, milliseconds where named `_ms`.

use crate::mission::snapshot::{AlarmLevel, EventLevel, EventLine, LinkState, Phase};
use crate::profile::{self, Arena, FlightMode, Profile};
use crate::record::foxglove::LogLevel;
use crate::record::{EventKind, FlightLog, Record};
use crate::time::Nanos;

use super::series::{MinPyramid, Series, prefix_quantiles};
use super::timeline::{Timeline, Tracker, event_drone, mode_named};

/// One drone's series.
#[derive(Clone, Debug, Default)]
pub struct DroneIndex {
    pub name: String,
    /// From the profile attached to the log; empty if it had none.
    pub uri: String,
    pub state: Series,
    pub setpoint: Series,
    pub target: Series,
    pub link: Series,
    pub status: Series,
    pub plan: Series,
    /// The profile's extra firmware log variables (`/<drone>/log`).
    pub vars: Series,
}

/// What the header and thresholds show when the messages do not say (from the attached
/// profile when it loads, else from the first messages that carry them).
#[derive(Clone, Debug, Default)]
pub struct RunFacts {
    pub profile_name: String,
    pub solver: String,
    pub delta_m: f64,
    pub alarm_margin_m: f64,
    pub flight_height_m: f64,
    pub arena: Option<Arena>,
    /// The profile's planning period (`[mpc] period_s`), ms; 0 when unknown.
    pub planner_period_ms: f64,
}

/// See the module docs.
#[derive(Clone, Debug)]
pub struct LogIndex {
    pub facts: RunFacts,
    pub drones: Vec<DroneIndex>,
    pub separation: Series,
    /// Per separation sample: its alarm level, its minimum (NaN if none) and the lowest
    /// minimum up to and including it (NaN if none yet).
    pub sep_level: Vec<AlarmLevel>,
    pub sep_min_m: Vec<f64>,
    pub sep_lowest_m: Vec<f64>,
    pub sep_pyramid: MinPyramid,
    /// When an alarm came on: a separation sample's level rising from clear, or a warning or
    /// error `alarm` event (the console's separation monitor); sorted, distinct.
    pub alarm_onsets_ns: Vec<Nanos>,
    pub planner: Series,
    /// Per call: deadline misses and finite solve times up to and including it.
    pub planner_misses: Vec<u64>,
    /// Per call: results over the time budget up to and including it.
    pub planner_over_budget: Vec<u64>,
    pub planner_finite: Vec<u32>,
    /// p50 / p99 of the first k finite solve times, at position k − 1.
    pub solve_p50_ms: Vec<f64>,
    pub solve_p99_ms: Vec<f64>,
    pub events: Vec<(Nanos, EventLine)>,
    /// Distinct event times, sorted.
    pub event_times_ns: Vec<Nanos>,
    pub phase: Timeline<Phase>,
    pub links: Vec<Timeline<LinkState>>,
    pub mode: Timeline<FlightMode>,
    pub start_ns: Nanos,
    pub end_ns: Nanos,
}

/// The alarm level of one separation sample.
pub fn level_of(min_m: Option<f64>, alarm: bool, delta_m: f64, margin_m: f64) -> AlarmLevel {
    match min_m.filter(|m| m.is_finite()) {
        Some(m) if m < delta_m => AlarmLevel::Violation,
        Some(m) if alarm || m < delta_m + margin_m => AlarmLevel::Warning,
        _ if alarm => AlarmLevel::Warning,
        _ => AlarmLevel::Clear,
    }
}

fn event_level(level: LogLevel) -> EventLevel {
    match level {
        LogLevel::Unknown | LogLevel::Debug => EventLevel::Debug,
        LogLevel::Info => EventLevel::Info,
        LogLevel::Warning => EventLevel::Warning,
        LogLevel::Error | LogLevel::Fatal => EventLevel::Error,
    }
}

fn attached_profile(log: &FlightLog) -> Option<Profile> {
    let text = log.profile_text()?;
    let file = if log.run().profile_file.is_empty() {
        "attached profile"
    } else {
        log.run().profile_file.as_str()
    };
    profile::load_str(text, file, None).ok()
}

impl LogIndex {
    pub fn new(log: &FlightLog) -> Self {
        let names = log.drones();
        let profile = attached_profile(log);
        let mut drones: Vec<DroneIndex> = names
            .iter()
            .map(|n| DroneIndex {
                name: n.clone(),
                uri: profile
                    .as_ref()
                    .and_then(|p| p.drones.iter().find(|d| &d.name == n))
                    .map(|d| d.uri.to_string())
                    .unwrap_or_default(),
                ..Default::default()
            })
            .collect();
        // `fly on-board`, `headless off-board`: the run's kind and its flight mode.
        let run_mode = log
            .run()
            .mode
            .split_whitespace()
            .last()
            .and_then(mode_named);
        let mode = run_mode
            .or(profile.as_ref().map(|p| p.mode))
            .unwrap_or_default();
        let mut tracker = Tracker::new(names.len(), mode);
        let mut ix = Self {
            facts: RunFacts::default(),
            drones: Vec::new(),
            separation: Series::default(),
            sep_level: Vec::new(),
            sep_min_m: Vec::new(),
            sep_lowest_m: Vec::new(),
            sep_pyramid: MinPyramid::default(),
            alarm_onsets_ns: Vec::new(),
            planner: Series::default(),
            planner_misses: Vec::new(),
            planner_over_budget: Vec::new(),
            planner_finite: Vec::new(),
            solve_p50_ms: Vec::new(),
            solve_p99_ms: Vec::new(),
            events: Vec::new(),
            event_times_ns: Vec::new(),
            phase: Timeline::new(Phase::Connecting),
            links: Vec::new(),
            mode: Timeline::new(mode),
            start_ns: log.start_ns().unwrap_or(0),
            end_ns: log.end_ns().unwrap_or(0),
        };
        let mut first_sep: Option<(f64, f64)> = None;
        let mut first_target_z: Option<f64> = None;
        let mut lowest = f64::NAN;
        let mut misses = 0u64;
        let mut over_budget = 0u64;
        let mut finite_solves = Vec::new();
        let mut last_level = AlarmLevel::Clear;
        let drone_of = |name: &str| names.iter().position(|n| n == name);
        for (k, m) in log.messages().iter().enumerate() {
            let (t, k) = (m.log_time_ns, k as u32);
            if let Some(i) = m.record.drone().and_then(drone_of) {
                let d = &mut drones[i];
                match &m.record {
                    Record::State { .. } => {
                        d.state.push(t, k);
                        tracker.on_state(t, i);
                    }
                    Record::Setpoint { msg, .. } => {
                        d.setpoint.push(t, k);
                        tracker.on_setpoint(t, i, &msg.command);
                    }
                    Record::Target { msg, .. } => {
                        d.target.push(t, k);
                        first_target_z.get_or_insert(msg.position_m.z);
                    }
                    Record::Link { .. } => d.link.push(t, k),
                    Record::Status { msg, .. } => {
                        d.status.push(t, k);
                        tracker.on_status(t, i, msg);
                    }
                    Record::Plan { .. } => d.plan.push(t, k),
                    Record::Vars { .. } => d.vars.push(t, k),
                    _ => {}
                }
                continue;
            }
            match &m.record {
                Record::Separation(s) => {
                    first_sep.get_or_insert((s.delta_m, s.alarm_margin_m));
                    let level = level_of(s.min_distance_m, s.alarm, s.delta_m, s.alarm_margin_m);
                    let min = s
                        .min_distance_m
                        .filter(|m| m.is_finite())
                        .unwrap_or(f64::NAN);
                    if !min.is_nan() && (lowest.is_nan() || min < lowest) {
                        lowest = min;
                    }
                    if level != AlarmLevel::Clear && last_level == AlarmLevel::Clear {
                        ix.alarm_onsets_ns.push(t);
                    }
                    last_level = level;
                    ix.separation.push(t, k);
                    ix.sep_level.push(level);
                    ix.sep_min_m.push(min);
                    ix.sep_lowest_m.push(lowest);
                }
                Record::Planner(p) => {
                    misses += u64::from(p.deadline_missed);
                    over_budget += u64::from(p.status == "time_budget_exceeded");
                    if p.solve_ms.is_finite() {
                        finite_solves.push(p.solve_ms);
                    }
                    ix.planner.push(t, k);
                    ix.planner_misses.push(misses);
                    ix.planner_over_budget.push(over_budget);
                    ix.planner_finite.push(finite_solves.len() as u32);
                }
                Record::Event(l) => {
                    let e = crate::record::EventEntry {
                        t_ns: t,
                        level: l.level,
                        kind: EventKind::parse(&l.name),
                        name: l.name.clone(),
                        message: l.message.clone(),
                    };
                    tracker.on_event(&e, event_drone(&e, &names));
                    // The separation monitor's own events (a "separation clear" is info).
                    if e.kind == Some(EventKind::Alarm) && e.level >= LogLevel::Warning {
                        ix.alarm_onsets_ns.push(t);
                    }
                    if ix.event_times_ns.last() != Some(&t) {
                        ix.event_times_ns.push(t);
                    }
                    let line = EventLine {
                        t_s: t as f64 * 1e-9,
                        level: event_level(l.level),
                        text: l.message.clone(),
                    };
                    ix.events.push((t, line));
                }
                _ => {}
            }
        }
        ix.alarm_onsets_ns.sort_unstable();
        ix.alarm_onsets_ns.dedup();
        ix.sep_pyramid = MinPyramid::new(ix.sep_min_m.clone());
        ix.solve_p50_ms = prefix_quantiles(finite_solves.iter().copied(), 0.5);
        ix.solve_p99_ms = prefix_quantiles(finite_solves.iter().copied(), 0.99);
        ix.phase = tracker.phase;
        ix.links = tracker.links;
        ix.mode = tracker.mode;
        ix.drones = drones;
        let (delta_m, alarm_margin_m) = match (&profile, first_sep) {
            (Some(p), _) => (p.flight.safety_radius_m, p.flight.alarm_margin_m),
            (None, Some(s)) => s,
            (None, None) => (0.0, 0.0),
        };
        ix.facts = RunFacts {
            profile_name: log.run().profile_name.clone(),
            solver: log.run().solver.clone(),
            delta_m,
            alarm_margin_m,
            flight_height_m: profile
                .as_ref()
                .map(|p| p.flight.height_m)
                .or(first_target_z.filter(|z| z.is_finite()))
                .unwrap_or(0.0),
            planner_period_ms: profile.as_ref().map_or(0.0, |p| p.mpc.period_s * 1e3),
            arena: profile.and_then(|p| p.arena),
        };
        ix
    }
}
