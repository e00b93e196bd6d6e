//! The flight summary: what `cfswarm review FILE --summary [--json]` prints and what the
//! console prints when a flight ends. Produced by [`super::stats::FlightStats`]; plain data
//! (serde) with a human-readable `Display`.
//!
//! Units: seconds since the run's start (`*_s`), metres, milliseconds, volts.
//!
//! Tracking error (per drone, per target segment): a segment starts when the drone's
//! `/target` changes by more than 1 mm and lasts until the next change (or the drone's
//! last state). Over the segment, e(t) = |p(t) − target| for each state sample.
//! - `final_error_m`: e at the segment's last state sample;
//! - `reached`: `final_error_m` ≤ `reach_tolerance_m` (default 0.05 m, the console's
//!   acceptance criterion);
//! - `settle_time_s`: time from the segment's start to the first sample from which e stays
//!   ≤ tolerance until the segment ends (`None`: it never settled);
//! - `settled_rms_m`: RMS of e over those settled samples.
//!
//! The drone's `settled_rms_m` pools the settled samples of all its segments.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use super::types::LadderStepMetrics;

/// One target segment of one drone. See the module docs for the definitions.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SegmentSummary {
    pub start_s: f64,
    pub end_s: f64,
    pub target_m: [f64; 3],
    pub source: String,
    pub samples: u64,
    pub final_error_m: Option<f64>,
    /// The same on a virtual drone's true position (simulator only), m.
    #[serde(default)]
    pub true_final_error_m: Option<f64>,
    pub reached: bool,
    pub settle_time_s: Option<f64>,
    pub settled_rms_m: Option<f64>,
}

/// Link quality of one drone over the flight.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkSummary {
    pub samples: u64,
    pub ack_rate_mean: f64,
    pub ack_rate_min: f64,
    pub latency_p50_ms: Option<f64>,
    pub latency_p99_ms: Option<f64>,
    pub latency_max_ms: Option<f64>,
    pub up_pps_mean: f64,
    pub down_pps_mean: f64,
    /// Highest cumulative loss count reported.
    pub lost_total: u64,
}

/// Everything about one drone.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DroneSummary {
    pub name: String,
    pub state_samples: u64,
    /// Sum of the distances between consecutive state positions, m.
    pub path_length_m: f64,
    pub segments: Vec<SegmentSummary>,
    pub targets_reached: u64,
    pub targets_total: u64,
    pub worst_final_error_m: Option<f64>,
    /// The same on a virtual drone's true positions (simulator only), m.
    #[serde(default)]
    pub worst_true_final_error_m: Option<f64>,
    pub settled_rms_m: Option<f64>,
    pub min_battery_v: Option<f64>,
    /// Descent speed at its last confirmed touchdown, m/s (`None`: never confirmed down).
    #[serde(default)]
    pub touchdown_speed_mps: Option<f64>,
    pub link: Option<LinkSummary>,
    /// The live model check (`/<drone>/prediction`): largest RMS of measured − predicted
    /// over its window, m, and how many times it warned that the model no longer describes
    /// the drone.
    #[serde(default)]
    pub model_rms_max_m: Option<f64>,
    #[serde(default)]
    pub model_warnings: u64,
}

/// The closest approach of any two drones.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SeparationSummary {
    pub min_distance_m: f64,
    pub t_s: f64,
    pub a: String,
    pub b: String,
    pub delta_m: f64,
    /// `min_distance_m − delta_m` (negative: Δ was violated).
    pub clearance_m: f64,
    pub samples: u64,
    /// `/separation` messages whose minimum was below Δ.
    pub below_delta_samples: u64,
    /// `/separation` messages with the alarm set.
    pub alarm_samples: u64,
}

/// Planner timing over the flight (percentiles are nearest-rank).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlannerSummary {
    pub calls: u64,
    pub solve_p50_ms: f64,
    pub solve_p99_ms: f64,
    pub solve_max_ms: f64,
    pub total_p50_ms: f64,
    pub total_p99_ms: f64,
    pub total_max_ms: f64,
    pub deadline_misses: u64,
    /// Results that came back over the time budget (status `time_budget_exceeded`): flown
    /// as the fallback, counted next to the misses.
    #[serde(default)]
    pub over_budget: u64,
    pub iterations_mean: f64,
    pub status_counts: BTreeMap<String, u64>,
}

/// One event worth listing (alarm, failsafe, error).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EventNote {
    pub t_s: f64,
    pub kind: String,
    /// `foxglove.Log` level (2 info, 3 warning, 4 error, 5 fatal).
    pub level: u8,
    pub message: String,
}

/// The whole flight.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FlightSummary {
    pub profile: String,
    pub mode: String,
    pub solver: String,
    pub start_utc: String,
    pub software_version: String,
    /// First to last record, s.
    pub duration_s: f64,
    pub messages: u64,
    pub per_topic: BTreeMap<String, u64>,
    /// Records the recorder dropped (queue full).
    pub dropped: u64,
    pub reach_tolerance_m: f64,
    pub drones: Vec<DroneSummary>,
    pub separation: Option<SeparationSummary>,
    /// Smallest true distance between two airborne virtual drones (simulator only), m.
    #[serde(default)]
    pub true_min_separation_m: Option<f64>,
    pub alarms: Vec<EventNote>,
    pub failsafes: Vec<EventNote>,
    pub errors: Vec<EventNote>,
    pub planner: Option<PlannerSummary>,
    pub ladder_steps: Vec<LadderStepMetrics>,
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

fn times(notes: &[EventNote]) -> String {
    let shown: Vec<String> = notes
        .iter()
        .take(8)
        .map(|n| format!("{:.2} s", n.t_s))
        .collect();
    let more = if notes.len() > 8 { ", …" } else { "" };
    format!("{}{more}", shown.join(", "))
}

impl fmt::Display for FlightSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "Flight: profile {}, mode {}, solver {}, started {} (cfswarm {})",
            or_dash(&self.profile),
            or_dash(&self.mode),
            or_dash(&self.solver),
            or_dash(&self.start_utc),
            or_dash(&self.software_version)
        )?;
        writeln!(
            f,
            "Duration {:.2} s, {} drones, {} messages, {} dropped",
            self.duration_s,
            self.drones.len(),
            self.messages,
            self.dropped
        )?;
        match &self.separation {
            Some(s) => writeln!(
                f,
                "Minimum separation {:.3} m ({}–{} at {:.2} s), Δ {:.3} m: {} ({:+.3} m); below Δ in {} of {} samples",
                s.min_distance_m,
                s.a,
                s.b,
                s.t_s,
                s.delta_m,
                if s.clearance_m >= 0.0 {
                    "kept"
                } else {
                    "VIOLATED"
                },
                s.clearance_m,
                s.below_delta_samples,
                s.samples
            )?,
            None => writeln!(f, "Minimum separation: no /separation data")?,
        }
        if let Some(m) = self.true_min_separation_m {
            writeln!(
                f,
                "True minimum separation (virtual drones, from the simulator): {m:.3} m"
            )?;
        }
        writeln!(
            f,
            "Alarms {}{}, failsafes {}{}, errors {}",
            self.alarms.len(),
            if self.alarms.is_empty() {
                String::new()
            } else {
                format!(" at {}", times(&self.alarms))
            },
            self.failsafes.len(),
            if self.failsafes.is_empty() {
                String::new()
            } else {
                format!(" at {}", times(&self.failsafes))
            },
            self.errors.len()
        )?;
        for e in self.failsafes.iter().chain(&self.errors).take(10) {
            writeln!(f, "  {:8.2} s  {:<9} {}", e.t_s, e.kind, e.message)?;
        }
        writeln!(
            f,
            "Tracking (goal targets; reached = final error ≤ {:.3} m):",
            self.reach_tolerance_m
        )?;
        writeln!(
            f,
            "  {:<8} {:>8} {:>9} {:>13} {:>12} {:>12} {:>9} {:>11} {:>7} {:>14}",
            "drone",
            "path m",
            "reached",
            "worst final m",
            "(true) m",
            "settled RMS",
            "min batt",
            "touchdown",
            "states",
            "model RMS max"
        )?;
        for d in &self.drones {
            writeln!(
                f,
                "  {:<8} {:>8.2} {:>9} {:>13} {:>12} {:>12} {:>9} {:>11} {:>7} {:>14}",
                d.name,
                d.path_length_m,
                format!("{}/{}", d.targets_reached, d.targets_total),
                opt(d.worst_final_error_m, 3),
                opt(d.worst_true_final_error_m, 3),
                opt(d.settled_rms_m, 4),
                opt(d.min_battery_v, 2),
                d.touchdown_speed_mps
                    .map_or("-".to_string(), |v| format!("{v:.2} m/s")),
                d.state_samples,
                match (d.model_rms_max_m, d.model_warnings) {
                    (None, _) => "-".to_string(),
                    (Some(r), 0) => format!("{r:.3} m"),
                    (Some(r), n) => format!("{r:.3} m, {n} warn"),
                }
            )?;
        }
        match &self.planner {
            Some(p) => {
                let status: Vec<String> = p
                    .status_counts
                    .iter()
                    .map(|(k, v)| format!("{k} {v}"))
                    .collect();
                writeln!(
                    f,
                    "Planner: {} calls, solve p50 {:.2} ms p99 {:.2} ms max {:.2} ms; total p99 {:.2} ms; deadline misses {}; over budget {}; {}",
                    p.calls,
                    p.solve_p50_ms,
                    p.solve_p99_ms,
                    p.solve_max_ms,
                    p.total_p99_ms,
                    p.deadline_misses,
                    p.over_budget,
                    status.join(", ")
                )?;
            }
            None => writeln!(f, "Planner: no calls recorded")?,
        }
        for d in &self.drones {
            if let Some(l) = &d.link {
                writeln!(
                    f,
                    "Link {}: ack {:.1} % (min {:.1} %), latency p50 {} ms p99 {} ms, up {:.0}/s down {:.0}/s, lost {}",
                    d.name,
                    100.0 * l.ack_rate_mean,
                    100.0 * l.ack_rate_min,
                    opt(l.latency_p50_ms, 1),
                    opt(l.latency_p99_ms, 1),
                    l.up_pps_mean,
                    l.down_pps_mean,
                    l.lost_total
                )?;
            }
        }
        for s in &self.ladder_steps {
            writeln!(
                f,
                "Ladder step {}: {:.2} → {:.2} m, rise {} s, overshoot {:.1} %, settling {} s, steady-state error {:.3} m, max error after settling {:.3} m (estimate), {} m (true)",
                s.step_index,
                s.from_m,
                s.to_m,
                opt(s.rise_time_s, 2),
                s.overshoot_pct,
                opt(s.settling_time_s, 2),
                s.steady_state_error_m,
                s.max_error_after_settling_m,
                opt(s.true_max_error_after_settling_m, 3)
            )?;
        }
        let topics: Vec<String> = self
            .per_topic
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        write!(f, "Messages per topic: {}", topics.join(", "))
    }
}

fn or_dash(s: &str) -> &str {
    if s.is_empty() { "-" } else { s }
}
