//! One review frame: the [`Snapshot`] a log implies at log time t, from a [`LogIndex`] — per
//! drone the newest state, target, plan, setpoint, link figures and status at or before t
//! plus a trail of the last [`TRAIL_S`] seconds; separations (the chart over the last
//! [`HISTORY_S`], as on the live console; the lowest so far over the whole flight up to t),
//! planner figures over the calls up to t, the newest events, and the header fields. Everything is a lookup; the work per
//! frame is bounded by the drone count, the trail and chart sizes, not by the log's length.
//!
//! Units: metres, m/s, radians, seconds (`t_s` = log time since the run clock's epoch), ms
//! where named `_ms`; world frame x forward, y left, z up.

use crate::mission::snapshot::{
    AlarmLevel, DroneView, EstimatorView, LinkState, Phase, PlannerView, SeparationView, Snapshot,
};
use crate::record::types::{DroneState, DroneStatus, LinkStats, PlannerCall, Separation};
use crate::record::{FlightLog, Record};
use crate::time::Nanos;

use super::describe;
use super::index::{DroneIndex, LogIndex};

/// Length of the trail behind each drone, s.
pub const TRAIL_S: f64 = 5.0;
/// At most this many trail points (the trail is thinned evenly beyond it).
pub const TRAIL_POINTS: usize = 50;
/// The separation chart covers the last this many seconds, as on the live console.
pub const HISTORY_S: f64 = crate::mission::separation::HISTORY_S;
/// At most about this many points of separation history for the chart.
pub const HISTORY_POINTS: usize = 300;
/// The newest event lines a frame carries.
pub const MAX_EVENTS: usize = 200;
/// Data older than this at t is flagged as stale (plans are then not drawn), s.
pub const STALE_S: f64 = 1.0;

fn s_of(t_ns: Nanos) -> f64 {
    t_ns as f64 * 1e-9
}

fn ns_of(t_s: f64) -> Nanos {
    if t_s.is_finite() && t_s > 0.0 {
        (t_s * 1e9).round() as Nanos
    } else {
        0
    }
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl LogIndex {
    /// The screen's content at `t_ns` (playback fields are left to the caller).
    pub fn frame(&self, log: &FlightLog, t_ns: Nanos) -> Snapshot {
        let msgs = log.messages();
        let rec = |i: u32| msgs.get(i as usize).map(|m| (m.log_time_ns, &m.record));
        let phase = *self.phase.at(t_ns);
        let drones = self
            .drones
            .iter()
            .enumerate()
            .map(|(i, d)| self.drone_view(i, d, &rec, t_ns, phase))
            .collect();
        let sep = self
            .separation
            .latest(t_ns)
            .and_then(rec)
            .and_then(|(_, r)| match r {
                Record::Separation(s) => Some(s),
                _ => None,
            });
        let (delta_m, alarm_margin_m) = match sep {
            Some(s) if s.delta_m.is_finite() && s.alarm_margin_m.is_finite() => {
                (s.delta_m, s.alarm_margin_m)
            }
            _ => (self.facts.delta_m, self.facts.alarm_margin_m),
        };
        let call = self.planner.latest(t_ns).and_then(rec);
        let solver = match call {
            Some((_, Record::Planner(p))) if !p.solver.is_empty() => p.solver.clone(),
            _ => self.facts.solver.clone(),
        };
        let first_event = self.events.partition_point(|e| e.0 <= t_ns);
        let events = self.events[first_event.saturating_sub(MAX_EVENTS)..first_event]
            .iter()
            .map(|e| e.1.clone())
            .collect();
        Snapshot {
            t_s: s_of(t_ns),
            profile_name: self.facts.profile_name.clone(),
            mode: *self.mode.at(t_ns),
            solver,
            phase,
            delta_m,
            alarm_margin_m,
            flight_height_m: self.facts.flight_height_m,
            arena: self.facts.arena.clone(),
            separations: self.separations(&self.drones, sep, t_ns),
            planner: self.planner_view(call, t_ns),
            drones,
            radios: Vec::new(),
            formation: None,
            events,
            recording: None,
            review: None,
        }
    }

    fn drone_view<'a>(
        &self,
        i: usize,
        d: &DroneIndex,
        rec: &impl Fn(u32) -> Option<(Nanos, &'a Record)>,
        t_ns: Nanos,
        phase: Phase,
    ) -> DroneView {
        let mut v = DroneView {
            name: d.name.clone(),
            uri: d.uri.clone(),
            link: self
                .links
                .get(i)
                .map(|l| l.at(t_ns).clone())
                .unwrap_or_default(),
            ..Default::default()
        };
        let age_s = |t: Nanos| s_of(t_ns.saturating_sub(t));
        let mut notes: Vec<String> = Vec::new();
        if let Some((t, Record::State { msg, .. })) = d.state.latest(t_ns).and_then(rec) {
            v.position_m = Some(msg.position_m.to_array());
            v.velocity_mps = Some(msg.velocity_mps.to_array());
            v.yaw_rad = finite(msg.yaw_rad);
            if age_s(t) > STALE_S && v.link == LinkState::Connected {
                notes.push(format!("no state for {:.1} s", age_s(t)));
            }
        }
        v.trail_m = self.trail(d, rec, t_ns);
        if let Some((_, Record::Target { msg, .. })) = d.target.latest(t_ns).and_then(rec) {
            v.target_m = Some([msg.position_m.x, msg.position_m.y]);
        }
        if let Some((t, Record::Plan { msg, .. })) = d.plan.latest(t_ns).and_then(rec)
            && age_s(t) <= STALE_S
        {
            v.plan_m = msg
                .poses
                .iter()
                .map(|p| [p.position.x, p.position.y])
                .collect();
        }
        if let Some((t, Record::Setpoint { msg, .. })) = d.setpoint.latest(t_ns).and_then(rec) {
            v.command = describe::command(&msg.command);
            if age_s(t) > STALE_S {
                v.command.push_str(&format!(" ({:.1} s ago)", age_s(t)));
            }
        }
        if let Some((_, Record::Link { msg, .. })) = d.link.latest(t_ns).and_then(rec) {
            apply_link(&mut v, msg);
        }
        if let Some((_, Record::Status { msg, .. })) = d.status.latest(t_ns).and_then(rec) {
            apply_status(&mut v, msg, phase, &mut notes);
        }
        // The profile's extra log variables, as last logged.
        if let Some((t, Record::Vars { msg, .. })) = d.vars.latest(t_ns).and_then(rec)
            && age_s(t) <= STALE_S
        {
            notes.extend(
                msg.variables
                    .iter()
                    .map(|v| format!("{} {}", v.name, describe::log_value(v.value))),
            );
        }
        v.note = notes.join(", ");
        v
    }

    /// The drone's positions over the last [`TRAIL_S`], at most [`TRAIL_POINTS`], oldest first.
    fn trail<'a>(
        &self,
        d: &DroneIndex,
        rec: &impl Fn(u32) -> Option<(Nanos, &'a Record)>,
        t_ns: Nanos,
    ) -> Vec<[f64; 2]> {
        let r = d.state.range(t_ns.saturating_sub(ns_of(TRAIL_S)), t_ns);
        if r.is_empty() {
            return Vec::new();
        }
        let stride = r.len().div_ceil(TRAIL_POINTS).max(1);
        let last = r.end - 1;
        let picks = r.clone().step_by(stride).chain(
            // Always end at the newest state.
            (!(last - r.start).is_multiple_of(stride)).then_some(last),
        );
        picks
            .filter_map(|k| match rec(d.state.idx[k]) {
                Some((_, Record::State { msg, .. })) => Some(xy(msg)),
                _ => None,
            })
            .collect()
    }

    fn separations(
        &self,
        drones: &[DroneIndex],
        sep: Option<&Separation>,
        t_ns: Nanos,
    ) -> SeparationView {
        let Some(pos) = self.separation.pos_at(t_ns) else {
            return SeparationView::default();
        };
        let index_of = |name: &str| drones.iter().position(|d| d.name == name);
        let mut view = SeparationView {
            alarm: self
                .sep_level
                .get(pos)
                .copied()
                .unwrap_or(AlarmLevel::Clear),
            min_so_far_m: self.sep_lowest_m.get(pos).copied().and_then(finite),
            history: self
                .sep_pyramid
                .range_blocks(
                    self.separation
                        .range(t_ns.saturating_sub(ns_of(HISTORY_S)), t_ns)
                        .start,
                    pos + 1,
                    HISTORY_POINTS,
                )
                .into_iter()
                .filter(|b| !b.1.is_nan())
                .map(|(k, m)| (s_of(self.separation.t_ns[k]), m))
                .collect(),
            ..Default::default()
        };
        if let Some(s) = sep {
            view.pairs = s
                .pairs
                .iter()
                .filter_map(|p| Some((index_of(&p.a)?, index_of(&p.b)?, p.distance_m)))
                .collect();
            view.min = s
                .min_distance_m
                .and_then(|m| Some((index_of(&s.min_a)?, index_of(&s.min_b)?, m)));
        }
        view
    }

    fn planner_view(&self, call: Option<(Nanos, &Record)>, t_ns: Nanos) -> PlannerView {
        let (Some(pos), Some((t, Record::Planner(p)))) = (self.planner.pos_at(t_ns), call) else {
            return PlannerView::default();
        };
        let period_ms = finite(p.deadline_ms)
            .filter(|&d| d > 0.0)
            .or(finite(self.facts.planner_period_ms).filter(|&d| d > 0.0))
            .unwrap_or(0.0);
        let running_window_s = if period_ms > 0.0 {
            2.0 * period_ms * 1e-3 + 0.05
        } else {
            STALE_S
        };
        let solved = matches!(p.status.as_str(), "solved" | "almost_solved");
        let holding = !solved || p.deadline_missed;
        let finite_n = self.planner_finite.get(pos).copied().unwrap_or(0) as usize;
        let quantile = |q: &[f64]| finite_n.checked_sub(1).and_then(|k| q.get(k)).copied();
        PlannerView {
            running: s_of(t_ns.saturating_sub(t)) <= running_window_s,
            status: status_words(p),
            holding,
            last_ms: finite(p.solve_ms).unwrap_or(0.0),
            p50_ms: quantile(&self.solve_p50_ms).unwrap_or(0.0),
            p99_ms: quantile(&self.solve_p99_ms).unwrap_or(0.0),
            iterations: p.iterations as usize,
            primal_residual: p.admm_primal_residual.last().copied(),
            dual_residual: p.admm_dual_residual.last().copied(),
            calls: pos as u64 + 1,
            deadline_misses: self.planner_misses.get(pos).copied().unwrap_or(0),
            over_budget: self.planner_over_budget.get(pos).copied().unwrap_or(0),
            period_ms,
            model: Vec::new(),
            model_threshold_m: 0.0,
        }
    }
}

fn xy(s: &DroneState) -> [f64; 2] {
    [s.position_m.x, s.position_m.y]
}

/// `solved`, `late (holding)`, `infeasible (holding)`.
fn status_words(p: &PlannerCall) -> String {
    if p.deadline_missed {
        "late (holding)".into()
    } else if matches!(p.status.as_str(), "solved" | "almost_solved") {
        p.status.clone()
    } else {
        format!("{} (holding)", p.status)
    }
}

fn apply_link(v: &mut DroneView, l: &LinkStats) {
    v.ack_rate = finite(l.ack_rate);
    v.latency_ms = l.latency_ms.and_then(finite);
    v.up_pps = l.up_pps;
    v.down_pps = l.down_pps;
}

/// Whether a drone's own flight phase word says what the mission phase says.
fn agrees(phase: Phase, word: &str) -> bool {
    let word = word.replace(['_', '-', ' '], "");
    let same: &[&str] = match phase {
        Phase::Connecting | Phase::Ready | Phase::Landed => &["idle", "ready", "landed"],
        Phase::TakingOff => &["takeoff", "takingoff"],
        Phase::Flying => &["flying", "hover", "hovering"],
        Phase::Landing => &["landing", "land"],
        Phase::Stopped => &["stopped", "stop"],
    };
    same.contains(&word.as_str())
}

fn apply_status(v: &mut DroneView, s: &DroneStatus, phase: Phase, notes: &mut Vec<String>) {
    v.battery_v = finite(s.battery_v);
    v.battery_state = s.battery_state.clone();
    v.supervisor = s.supervisor_state.clone();
    if s.estimator_converged {
        v.estimator = EstimatorView::Converged;
    } else {
        v.estimator = EstimatorView::Unknown;
        notes.push("estimator not converged".into());
    }
    if !s.flight_phase.is_empty() && !agrees(phase, &s.flight_phase) {
        notes.insert(0, s.flight_phase.clone());
    }
}
