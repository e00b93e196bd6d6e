//! `FlightStats`: a streaming accumulator over the records of one flight. The console feeds
//! it the records it logs (live); review feeds it the records read from the file, in file
//! order; both call [`FlightStats::summary`], so the two summaries agree by construction
//! (exactly, when the recorder dropped nothing).
//!
//! The tracking-error definition is in [`super::summary`]. Recorder bookkeeping events
//! (`/events` entries of kind `recorder`) are about the file, not the flight: they are not
//! counted. Non-finite values are ignored.

use std::collections::BTreeMap;

use super::drone_stats::{DroneAcc, finite, percentile, s_of};
use super::foxglove::LogLevel;
use super::message::{EventKind, Record};
use super::run::RunInfo;
use super::summary::{EventNote, FlightSummary, PlannerSummary, SeparationSummary};
use super::types::LadderStepMetrics;
use crate::time::Nanos;

/// Knobs of the statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct StatsConfig {
    /// A target counts as reached when the final error is at most this, m (default 0.05).
    pub reach_tolerance_m: f64,
}

impl Default for StatsConfig {
    fn default() -> Self {
        Self {
            reach_tolerance_m: 0.05,
        }
    }
}

#[derive(Clone, Debug, Default)]
struct SepAcc {
    best: Option<SeparationSummary>,
    samples: u64,
    below: u64,
    alarms: u64,
}

/// The `/planner` status of a result over its time budget (`PlanStatus::TimeBudgetExceeded`).
const OVER_BUDGET_STATUS: &str = "time_budget_exceeded";

#[derive(Clone, Debug, Default)]
struct PlannerAcc {
    solve_ms: Vec<f64>,
    total_ms: Vec<f64>,
    misses: u64,
    iterations: u64,
    status: BTreeMap<String, u64>,
}

/// See the module docs.
#[derive(Clone, Debug, Default)]
pub struct FlightStats {
    config: StatsConfig,
    run: RunInfo,
    first_ns: Option<Nanos>,
    last_ns: Option<Nanos>,
    per_topic: BTreeMap<String, u64>,
    order: Vec<String>,
    drones: BTreeMap<String, DroneAcc>,
    sep: SepAcc,
    planner: PlannerAcc,
    alarms: Vec<EventNote>,
    failsafes: Vec<EventNote>,
    errors: Vec<EventNote>,
    ladder: Vec<LadderStepMetrics>,
    /// Latest true position of each airborne virtual drone (`None`: on the floor).
    truth: BTreeMap<String, (Nanos, Option<super::foxglove::Vector3>)>,
    true_min_m: Option<f64>,
    dropped: u64,
}

/// Two true samples this close in time count as one instant, ns (the truth is sampled
/// every control tick, 10 ms).
const TRUTH_SAME_INSTANT_NS: Nanos = 15_000_000;

impl FlightStats {
    /// Statistics for the run described by `run` (its profile, mode, solver and drones go
    /// into the summary; the drones' order is the summary's order).
    pub fn new(run: RunInfo, config: StatsConfig) -> Self {
        let mut s = Self {
            config,
            ..Default::default()
        };
        for d in &run.drones {
            s.drone(d);
        }
        s.run = run;
        s
    }

    /// Records observed so far (all topics).
    pub fn messages(&self) -> u64 {
        self.per_topic.values().sum()
    }

    /// Set the recorder's drop count (from [`super::RecordingReport::dropped`] or the file).
    pub fn set_dropped(&mut self, dropped: u64) {
        self.dropped = dropped;
    }

    fn drone(&mut self, name: &str) -> &mut DroneAcc {
        if !self.drones.contains_key(name) {
            self.order.push(name.to_string());
        }
        self.drones.entry(name.to_string()).or_default()
    }

    /// Account for one record logged at `t_ns`.
    pub fn observe(&mut self, t_ns: Nanos, record: &Record) {
        if let Record::Event(log) = record
            && EventKind::parse(&log.name) == Some(EventKind::Recorder)
        {
            return;
        }
        self.first_ns = Some(self.first_ns.map_or(t_ns, |f| f.min(t_ns)));
        self.last_ns = Some(self.last_ns.map_or(t_ns, |l| l.max(t_ns)));
        *self.per_topic.entry(record.topic()).or_insert(0) += 1;
        let tol = self.config.reach_tolerance_m;
        match record {
            Record::State { drone, msg } => self.drone(drone).on_state(t_ns, msg.position_m, tol),
            Record::Target { drone, msg } => {
                self.drone(drone)
                    .on_target(t_ns, msg.position_m, &msg.source)
            }
            Record::Status { drone, msg } => self
                .drone(drone)
                .on_status(msg.battery_v, msg.touchdown_speed_mps),
            r @ Record::Link { .. } if r.is_radio_link() => {}
            Record::Link { drone, msg } => self.drone(drone).on_link(msg),
            Record::Setpoint { drone, .. }
            | Record::Console { drone, .. }
            | Record::Plan { drone, .. } => {
                self.drone(drone);
            }
            Record::Separation(s) => {
                self.sep.samples += 1;
                self.sep.alarms += u64::from(s.alarm);
                let Some(m) = s.min_distance_m.and_then(finite) else {
                    return;
                };
                self.sep.below += u64::from(m < s.delta_m);
                if self.sep.best.as_ref().is_none_or(|b| m < b.min_distance_m) {
                    self.sep.best = Some(SeparationSummary {
                        min_distance_m: m,
                        t_s: s_of(t_ns),
                        a: s.min_a.clone(),
                        b: s.min_b.clone(),
                        delta_m: s.delta_m,
                        clearance_m: m - s.delta_m,
                        ..Default::default()
                    });
                }
            }
            Record::Planner(p) => {
                self.planner.solve_ms.extend(finite(p.solve_ms));
                self.planner.total_ms.extend(finite(p.total_ms));
                self.planner.misses += u64::from(p.deadline_missed);
                self.planner.iterations += u64::from(p.iterations);
                *self.planner.status.entry(p.status.clone()).or_insert(0) += 1;
            }
            Record::Event(log) => {
                let kind = EventKind::parse(&log.name);
                let note = EventNote {
                    t_s: s_of(t_ns),
                    kind: log.name.clone(),
                    level: log.level as u8,
                    message: log.message.clone(),
                };
                match kind {
                    Some(EventKind::Alarm) => self.alarms.push(note),
                    Some(EventKind::Failsafe) => self.failsafes.push(note),
                    _ if kind == Some(EventKind::Error) || log.level >= LogLevel::Error => {
                        self.errors.push(note)
                    }
                    _ => {}
                }
            }
            Record::Ladder(l) => self.ladder.extend(l.step.clone()),
            Record::Truth { drone, msg } => {
                // Only drones of the run (a simulator name that is not one adds nobody).
                if let Some(d) = self.drones.get_mut(drone) {
                    d.on_truth(msg.position_m);
                }
                let p = (!msg.on_ground).then_some(msg.position_m);
                if let Some(p) = p {
                    for (other, (t, q)) in &self.truth {
                        if other != drone
                            && let Some(q) = q
                            && t.abs_diff(t_ns) <= TRUTH_SAME_INSTANT_NS
                            && let Some(d) = finite(p.distance(q))
                        {
                            self.true_min_m = Some(self.true_min_m.map_or(d, |m| m.min(d)));
                        }
                    }
                }
                self.truth.insert(drone.clone(), (t_ns, p));
            }
            Record::Prediction { drone, msg } => {
                if let Some(d) = self.drones.get_mut(drone) {
                    d.on_prediction(msg.rms_m, msg.warning);
                }
            }
            Record::Scene(_)
            | Record::Tf(_)
            | Record::Vars { .. }
            | Record::Mocap { .. }
            | Record::Other { .. } => {}
        }
    }

    /// The summary of everything observed so far.
    pub fn summary(&self) -> FlightSummary {
        let tol = self.config.reach_tolerance_m;
        let drones = self
            .order
            .iter()
            .filter_map(|name| self.drones.get(name).map(|d| d.summary(name, tol)))
            .collect();
        let separation = self.sep.best.clone().map(|b| SeparationSummary {
            samples: self.sep.samples,
            below_delta_samples: self.sep.below,
            alarm_samples: self.sep.alarms,
            ..b
        });
        let p = &self.planner;
        let calls: u64 = p.status.values().sum();
        let planner = (calls > 0).then(|| PlannerSummary {
            calls,
            solve_p50_ms: percentile(&p.solve_ms, 0.5).unwrap_or(0.0),
            solve_p99_ms: percentile(&p.solve_ms, 0.99).unwrap_or(0.0),
            solve_max_ms: percentile(&p.solve_ms, 1.0).unwrap_or(0.0),
            total_p50_ms: percentile(&p.total_ms, 0.5).unwrap_or(0.0),
            total_p99_ms: percentile(&p.total_ms, 0.99).unwrap_or(0.0),
            total_max_ms: percentile(&p.total_ms, 1.0).unwrap_or(0.0),
            deadline_misses: p.misses,
            over_budget: p.status.get(OVER_BUDGET_STATUS).copied().unwrap_or(0),
            iterations_mean: p.iterations as f64 / calls as f64,
            status_counts: p.status.clone(),
        });
        FlightSummary {
            profile: self.run.profile_name.clone(),
            mode: self.run.mode.clone(),
            solver: self.run.solver.clone(),
            start_utc: if self.run.start_unix_ns > 0 {
                self.run.start_utc()
            } else {
                String::new()
            },
            software_version: self.run.software_version.clone(),
            duration_s: match (self.first_ns, self.last_ns) {
                (Some(a), Some(b)) => s_of(b - a),
                _ => 0.0,
            },
            messages: self.per_topic.values().sum(),
            per_topic: self.per_topic.clone(),
            dropped: self.dropped,
            reach_tolerance_m: tol,
            drones,
            separation,
            true_min_separation_m: self.true_min_m,
            alarms: self.alarms.clone(),
            failsafes: self.failsafes.clone(),
            errors: self.errors.clone(),
            planner,
            ladder_steps: self.ladder.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::foxglove::{Time, Vector3};
    use crate::record::types::{DroneState, PlannerCall, Target};

    fn state(x: f64) -> Record {
        Record::State {
            drone: "cf1".into(),
            msg: DroneState {
                position_m: Vector3::new(x, 0.0, 1.0),
                ..Default::default()
            },
        }
    }

    fn target(x: f64) -> Record {
        Record::Target {
            drone: "cf1".into(),
            msg: Target {
                position_m: Vector3::new(x, 0.0, 1.0),
                source: "test".into(),
                timestamp: Time::default(),
                yaw_rad: 0.0,
            },
        }
    }

    const S: Nanos = 1_000_000_000;

    #[test]
    fn tracking_error_follows_the_documented_definition() {
        let mut st = FlightStats::default();
        st.observe(0, &target(1.0));
        // Approaches 1.0 m: errors 1.0, 0.5, 0.04 (settled), 0.1 (leaves), 0.03, 0.02.
        for (i, x) in [0.0, 0.5, 0.96, 0.9, 0.97, 0.98].iter().enumerate() {
            st.observe((i as u64 + 1) * S, &state(*x));
        }
        st.observe(10 * S, &target(1.0005)); // below 1 mm: same segment
        st.observe(11 * S, &target(2.0));
        st.observe(12 * S, &state(1.5));
        let sum = st.summary();
        let d = &sum.drones[0];
        assert_eq!(d.targets_total, 2);
        assert_eq!(d.targets_reached, 1);
        let s0 = &d.segments[0];
        assert!((s0.final_error_m.unwrap() - 0.02).abs() < 1e-9);
        assert!(s0.reached);
        assert_eq!(s0.end_s, 11.0);
        assert!(
            (s0.settle_time_s.unwrap() - 5.0).abs() < 1e-9,
            "settled from the 5th sample"
        );
        let rms = ((0.03f64.powi(2) + 0.02f64.powi(2)) / 2.0).sqrt();
        assert!((s0.settled_rms_m.unwrap() - rms).abs() < 1e-9);
        let s1 = &d.segments[1];
        assert!(!s1.reached && s1.settle_time_s.is_none());
        assert!((d.worst_final_error_m.unwrap() - 0.5).abs() < 1e-9);
        assert!((d.path_length_m - (0.5 + 0.46 + 0.06 + 0.07 + 0.01 + 0.52)).abs() < 1e-9);
    }

    #[test]
    fn planner_percentiles_are_nearest_rank_and_recorder_events_are_ignored() {
        let mut st = FlightStats::default();
        for i in 1..=100 {
            let call = PlannerCall {
                solve_ms: i as f64,
                total_ms: i as f64 + 1.0,
                status: "solved".into(),
                deadline_missed: i > 98,
                ..Default::default()
            };
            st.observe(i * S / 10, &Record::Planner(call));
        }
        st.observe(
            20 * S,
            &Record::event(0, LogLevel::Warning, EventKind::Recorder, None, "dropped"),
        );
        let p = st.summary().planner.unwrap();
        assert_eq!(
            (p.solve_p50_ms, p.solve_p99_ms, p.solve_max_ms),
            (50.0, 99.0, 100.0)
        );
        assert_eq!(p.deadline_misses, 2);
        let sum = st.summary();
        assert_eq!(sum.messages, 100);
        assert!((sum.duration_s - 9.9).abs() < 1e-9);
    }
}
