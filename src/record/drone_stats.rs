//! Per-drone statistics for [`super::FlightStats`]: path length, target segments and their
//! tracking error (defined in [`super::summary`]; on the estimate, and on a virtual drone's
//! true position where `/<drone>/truth` is logged), battery minimum, link quality.
//!
//! Units: metres, seconds (`*_s`), ns log times inside.

use super::foxglove::Vector3;
use super::summary::{DroneSummary, LinkSummary, SegmentSummary};
use super::types::LinkStats;
use crate::time::Nanos;

/// A target change smaller than this does not start a new segment, m.
const SAME_TARGET_M: f64 = 1e-3;

#[derive(Clone, Debug, Default)]
struct Segment {
    start_ns: Nanos,
    target: Vector3,
    source: String,
    samples: u64,
    last_ns: Option<Nanos>,
    last_error_m: Option<f64>,
    /// The last true position's distance from the target (virtual drones only), m.
    last_true_error_m: Option<f64>,
    settled_since_ns: Option<Nanos>,
    settled_sq_sum: f64,
    settled_n: u64,
}

#[derive(Clone, Debug, Default)]
struct LinkAcc {
    samples: u64,
    ack_n: u64,
    ack_sum: f64,
    ack_min: f64,
    latency_ms: Vec<f64>,
    up_sum: f64,
    down_sum: f64,
    lost_max: u64,
}

#[derive(Clone, Debug, Default)]
pub(super) struct DroneAcc {
    states: u64,
    last_pos: Option<Vector3>,
    path_m: f64,
    segments: Vec<Segment>,
    min_battery_v: Option<f64>,
    touchdown_speed_mps: Option<f64>,
    link: Option<LinkAcc>,
    /// The live model check: largest RMS seen, m; warnings raised; warning state now.
    model_rms_max_m: Option<f64>,
    model_warnings: u64,
    model_warned: bool,
}

/// True for targets the drone is sent to fly to (formation, manual, ladder, …), false for
/// the take-off and landing transitions.
pub fn is_goal(source: &str) -> bool {
    !matches!(source, "takeoff" | "land")
}

pub(super) fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn finite3(v: &Vector3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// Nearest-rank percentile (`p` in 0–1) of unsorted samples.
pub(super) fn percentile(samples: &[f64], p: f64) -> Option<f64> {
    if samples.is_empty() {
        return None;
    }
    let mut s = samples.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = (p * s.len() as f64).ceil() as usize;
    Some(s[rank.clamp(1, s.len()) - 1])
}

pub(super) fn s_of(ns: Nanos) -> f64 {
    ns as f64 * 1e-9
}

impl DroneAcc {
    /// A state estimate at `t_ns`: path length and the current segment's error.
    pub(super) fn on_state(&mut self, t_ns: Nanos, p: Vector3, tol: f64) {
        if !finite3(&p) {
            return;
        }
        self.states += 1;
        if let Some(last) = self.last_pos {
            self.path_m += last.distance(&p);
        }
        self.last_pos = Some(p);
        if let Some(seg) = self.segments.last_mut() {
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

    /// A virtual drone's true position (simulator): the current segment's true error.
    pub(super) fn on_truth(&mut self, p: Vector3) {
        if !finite3(&p) {
            return;
        }
        if let Some(seg) = self.segments.last_mut() {
            seg.last_true_error_m = Some(p.distance(&seg.target));
        }
    }

    /// A `/prediction` record: the model check's RMS (m) and whether it warns.
    pub(super) fn on_prediction(&mut self, rms_m: f64, warning: bool) {
        if let Some(r) = finite(rms_m) {
            self.model_rms_max_m = Some(self.model_rms_max_m.map_or(r, |m| m.max(r)));
        }
        if warning && !self.model_warned {
            self.model_warnings += 1;
        }
        self.model_warned = warning;
    }

    /// A target at `t_ns`: starts a new segment unless it is the current target.
    pub(super) fn on_target(&mut self, t_ns: Nanos, p: Vector3, source: &str) {
        if !finite3(&p) {
            return;
        }
        let same = self
            .segments
            .last()
            .is_some_and(|s| s.target.distance(&p) <= SAME_TARGET_M);
        if !same {
            self.segments.push(Segment {
                start_ns: t_ns,
                target: p,
                source: source.to_string(),
                ..Default::default()
            });
        }
    }

    /// A status record: battery minimum and the latest touchdown speed.
    pub(super) fn on_status(&mut self, battery_v: f64, touchdown_speed_mps: Option<f64>) {
        if let Some(v) = finite(battery_v) {
            self.min_battery_v = Some(self.min_battery_v.map_or(v, |m| m.min(v)));
        }
        if let Some(v) = touchdown_speed_mps.and_then(finite) {
            self.touchdown_speed_mps = Some(v);
        }
    }

    pub(super) fn on_link(&mut self, msg: &LinkStats) {
        let l = self.link.get_or_insert_with(|| LinkAcc {
            ack_min: f64::INFINITY,
            ..Default::default()
        });
        l.samples += 1;
        if let Some(a) = finite(msg.ack_rate) {
            l.ack_n += 1;
            l.ack_sum += a;
            l.ack_min = l.ack_min.min(a);
        }
        l.latency_ms.extend(msg.latency_ms.and_then(finite));
        l.up_sum += finite(msg.up_pps).unwrap_or(0.0);
        l.down_sum += finite(msg.down_pps).unwrap_or(0.0);
        l.lost_max = l.lost_max.max(msg.lost_total);
    }

    pub(super) fn summary(&self, name: &str, tol: f64) -> DroneSummary {
        let d = self;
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
                true_final_error_m: s.last_true_error_m,
                reached: s.last_error_m.is_some_and(|e| e <= tol),
                settle_time_s: settled.map(|t| s_of(t.saturating_sub(s.start_ns))),
                settled_rms_m: settled.map(|_| (s.settled_sq_sum / s.settled_n as f64).sqrt()),
            });
        }
        let link = d.link.as_ref().map(|l| LinkSummary {
            samples: l.samples,
            ack_rate_mean: l.ack_sum / l.ack_n.max(1) as f64,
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
        // Take-off and landing targets are transitions (the drone is still climbing or is on
        // the floor when they end): only the targets it was sent to fly to count as goals.
        let goals = || segments.iter().filter(|s| is_goal(&s.source));
        DroneSummary {
            name: name.to_string(),
            state_samples: d.states,
            path_length_m: d.path_m,
            targets_reached: goals().filter(|s| s.reached).count() as u64,
            targets_total: goals().count() as u64,
            worst_final_error_m: goals()
                .filter_map(|s| s.final_error_m)
                .max_by(f64::total_cmp),
            worst_true_final_error_m: goals()
                .filter_map(|s| s.true_final_error_m)
                .max_by(f64::total_cmp),
            settled_rms_m: (n > 0).then(|| (sq / n as f64).sqrt()),
            segments,
            min_battery_v: d.min_battery_v,
            touchdown_speed_mps: d.touchdown_speed_mps,
            link,
            model_rms_max_m: d.model_rms_max_m,
            model_warnings: d.model_warnings,
        }
    }
}
