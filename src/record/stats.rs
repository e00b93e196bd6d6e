//! `FlightStats`: a streaming accumulator over the records of one flight. The console feeds
//! it the records it logs (live); review feeds it the records read from the file, in file
//! order; both call [`FlightStats::summary`], so the two summaries agree by construction
//! (exactly, when the recorder dropped nothing).
//!
//! The tracking-error definition is in [`super::summary`]. Recorder bookkeeping events
//! (`/events` entries of kind `recorder`) are about the file, not the flight: they are not
//! counted. Non-finite values are ignored.

use std::collections::BTreeMap;

use super::foxglove::{LogLevel, Vector3};
use super::message::{EventKind, Record};
use super::run::RunInfo;
use super::summary::{
    DroneSummary, EventNote, FlightSummary, LinkSummary, PlannerSummary, SegmentSummary,
    SeparationSummary,
};
use super::types::LadderStepMetrics;
use crate::time::Nanos;

/// A target change smaller than this does not start a new segment, m.
const SAME_TARGET_M: f64 = 1e-3;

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
struct Segment {
    start_ns: Nanos,
    target: Vector3,
    source: String,
    samples: u64,
    last_ns: Option<Nanos>,
    last_error_m: Option<f64>,
    settled_since_ns: Option<Nanos>,
    settled_sq_sum: f64,
    settled_n: u64,
}

#[derive(Clone, Debug, Default)]
struct LinkAcc {
    samples: u64,
    ack_sum: f64,
    ack_min: f64,
    latency_ms: Vec<f64>,
    up_sum: f64,
    down_sum: f64,
    lost_max: u64,
}

#[derive(Clone, Debug, Default)]
struct DroneAcc {
    states: u64,
    last_pos: Option<Vector3>,
    last_state_ns: Option<Nanos>,
    path_m: f64,
    segments: Vec<Segment>,
    min_battery_v: Option<f64>,
    link: Option<LinkAcc>,
}

#[derive(Clone, Debug, Default)]
struct SepAcc {
    best: Option<SeparationSummary>,
    samples: u64,
    below: u64,
    alarms: u64,
}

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
    dropped: u64,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn finite3(v: &Vector3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// Nearest-rank percentile (`p` in 0–1) of unsorted samples.
fn percentile(samples: &[f64], p: f64) -> Option<f64> {
    if samples.is_empty() {
        return None;
    }
    let mut s = samples.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = (p * s.len() as f64).ceil() as usize;
    Some(s[rank.clamp(1, s.len()) - 1])
}

fn s_of(ns: Nanos) -> f64 {
    ns as f64 * 1e-9
}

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
            Record::State { drone, msg } => {
                let p = msg.position_m;
                if !finite3(&p) {
                    return;
                }
                let d = self.drone(drone);
                d.states += 1;
                if let Some(last) = d.last_pos {
                    d.path_m += last.distance(&p);
                }
                d.last_pos = Some(p);
                d.last_state_ns = Some(t_ns);
                if let Some(seg) = d.segments.last_mut() {
                    let e = p.distance(&seg.target);
                    seg.samples += 1;
                    seg.last_ns = Some(t_ns);
                    seg.last_error_m = Some(e);
                    if e <= tol {
                        seg.settled_since_ns.get_or_insert(t_ns);
                        seg.settled_sq_sum += e * e;
                        seg.settled_n += 1;
                    } else {
                        seg.settled_since_ns = None;
                        seg.settled_sq_sum = 0.0;
                        seg.settled_n = 0;
                    }
                }
            }
            Record::Target { drone, msg } => {
                let p = msg.position_m;
                if !finite3(&p) {
                    return;
                }
                let d = self.drone(drone);
                let same = d
                    .segments
                    .last()
                    .is_some_and(|s| s.target.distance(&p) <= SAME_TARGET_M);
                if !same {
                    d.segments.push(Segment {
                        start_ns: t_ns,
                        target: p,
                        source: msg.source.clone(),
                        ..Default::default()
                    });
                }
            }
            Record::Status { drone, msg } => {
                if let Some(v) = finite(msg.battery_v) {
                    let d = self.drone(drone);
                    d.min_battery_v = Some(d.min_battery_v.map_or(v, |m| m.min(v)));
                }
            }
            Record::Link { drone, msg } => {
                let l = self.drone(drone).link.get_or_insert_with(|| LinkAcc {
                    ack_min: f64::INFINITY,
                    ..Default::default()
                });
                l.samples += 1;
                if let Some(a) = finite(msg.ack_rate) {
                    l.ack_sum += a;
                    l.ack_min = l.ack_min.min(a);
                }
                l.latency_ms.extend(msg.latency_ms.and_then(finite));
                l.up_sum += finite(msg.up_pps).unwrap_or(0.0);
                l.down_sum += finite(msg.down_pps).unwrap_or(0.0);
                l.lost_max = l.lost_max.max(msg.lost_total);
            }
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
            Record::Scene(_) | Record::Tf(_) | Record::Other { .. } => {}
        }
    }

    /// The summary of everything observed so far.
    pub fn summary(&self) -> FlightSummary {
        let tol = self.config.reach_tolerance_m;
        let drones = self
            .order
            .iter()
            .filter_map(|name| self.drones.get(name).map(|d| drone_summary(name, d, tol)))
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
            alarms: self.alarms.clone(),
            failsafes: self.failsafes.clone(),
            errors: self.errors.clone(),
            planner,
            ladder_steps: self.ladder.clone(),
        }
    }
}

fn drone_summary(name: &str, d: &DroneAcc, tol: f64) -> DroneSummary {
    let mut segments = Vec::with_capacity(d.segments.len());
    let (mut sq, mut n) = (0.0, 0u64);
    for (i, s) in d.segments.iter().enumerate() {
        let end_ns = d
            .segments
            .get(i + 1)
            .map(|next| next.start_ns)
            .or(s.last_ns)
            .unwrap_or(s.start_ns);
        sq += s.settled_sq_sum;
        n += s.settled_n;
        let settled = s.settled_since_ns.filter(|_| s.settled_n > 0);
        segments.push(SegmentSummary {
            start_s: s_of(s.start_ns),
            end_s: s_of(end_ns),
            target_m: s.target.to_array(),
            source: s.source.clone(),
            samples: s.samples,
            final_error_m: s.last_error_m,
            reached: s.last_error_m.is_some_and(|e| e <= tol),
            settle_time_s: settled.map(|t| s_of(t.saturating_sub(s.start_ns))),
            settled_rms_m: settled.map(|_| (s.settled_sq_sum / s.settled_n as f64).sqrt()),
        });
    }
    let link = d.link.as_ref().map(|l| LinkSummary {
        samples: l.samples,
        ack_rate_mean: l.ack_sum / l.samples.max(1) as f64,
        ack_rate_min: if l.ack_min.is_finite() {
            l.ack_min
        } else {
            0.0
        },
        latency_p50_ms: percentile(&l.latency_ms, 0.5),
        latency_p99_ms: percentile(&l.latency_ms, 0.99),
        latency_max_ms: percentile(&l.latency_ms, 1.0),
        up_pps_mean: l.up_sum / l.samples.max(1) as f64,
        down_pps_mean: l.down_sum / l.samples.max(1) as f64,
        lost_total: l.lost_max,
    });
    DroneSummary {
        name: name.to_string(),
        state_samples: d.states,
        path_length_m: d.path_m,
        targets_reached: segments.iter().filter(|s| s.reached).count() as u64,
        targets_total: segments.len() as u64,
        worst_final_error_m: segments
            .iter()
            .filter_map(|s| s.final_error_m)
            .max_by(f64::total_cmp),
        settled_rms_m: (n > 0).then(|| (sq / n as f64).sqrt()),
        segments,
        min_battery_v: d.min_battery_v,
        link,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::foxglove::Time;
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
