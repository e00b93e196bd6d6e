//! Building the screen's [`Snapshot`] from the mission's state (20 Hz). Copies only; the
//! screen never holds a reference into the mission.

use super::fleet::{DroneFlight, battery_name, supervisor_name};
use super::runner::Mission;
use super::snapshot::{DroneView, FormationView, PlannerView, RecordingView, Snapshot};

impl Mission {
    pub(super) fn snapshot(&self, now_s: f64) -> Snapshot {
        let (p50, p99) = self.planner.percentiles();
        let drones = self
            .slots
            .iter()
            .map(|s| {
                let status = s.status;
                let note = match s.flight {
                    DroneFlight::Idle => String::new(),
                    f => f.name().to_string(),
                };
                DroneView {
                    name: s.cfg.name.clone(),
                    uri: s.cfg.uri.to_string(),
                    link: if s.excluded {
                        super::snapshot::LinkState::Excluded
                    } else {
                        s.link_state.clone()
                    },
                    ack_rate: s.ack_rate(),
                    latency_ms: s.latency_ms(),
                    up_pps: s.pps.0,
                    down_pps: s.pps.1,
                    battery_v: status.map(|st| st.battery_v),
                    battery_state: status
                        .map(|st| battery_name(st.battery_state).to_string())
                        .unwrap_or_default(),
                    supervisor: status
                        .map(|st| supervisor_name(st.supervisor_bits).to_string())
                        .unwrap_or_default(),
                    estimator: s.estimator.clone(),
                    position_m: s.state.map(|st| st.position_m),
                    velocity_mps: s.state.map(|st| st.velocity_mps),
                    yaw_rad: s.state.map(|st| st.attitude_rad[2]),
                    target_m: (s.flight.airborne() || s.flight == DroneFlight::Preparing)
                        .then_some(s.target_m),
                    plan_m: s.plan_m.clone(),
                    trail_m: s.trail.iter().copied().collect(),
                    command: if s.flight.airborne() {
                        s.command.clone()
                    } else {
                        String::new()
                    },
                    note,
                    checks: s.checks.clone(),
                }
            })
            .collect();
        Snapshot {
            t_s: now_s,
            profile_name: self.profile.name.clone(),
            mode: self.mode,
            solver: self.planner.solver().to_string(),
            phase: self.phase,
            delta_m: self.profile.flight.safety_radius_m,
            alarm_margin_m: self.profile.flight.alarm_margin_m,
            flight_height_m: self.profile.flight.height_m,
            arena: self.profile.arena.clone(),
            drones,
            radios: super::radios::views(&self.slots)
                .iter()
                .map(|v| v.line())
                .collect(),
            formation: self.formation.map(|i| FormationView {
                index: i,
                count: self.profile.formations.len(),
                name: self.profile.formations[i].name.clone(),
                elapsed_s: now_s - self.formation_t0_s,
                hold_s: self.profile.formations[i].hold_s,
                auto: false,
            }),
            planner: PlannerView {
                running: self.planner_on,
                status: self.last_plan_status.clone(),
                holding: self.planner_on && self.last_plan_holding,
                last_ms: self.last_plan_ms,
                p50_ms: p50,
                p99_ms: p99,
                iterations: self.last_iterations,
                primal_residual: self.last_residuals.0,
                dual_residual: self.last_residuals.1,
                calls: self.planner.calls,
                deadline_misses: self.planner.deadline_misses,
                over_budget: self.planner.over_budget,
                period_ms: self.planner.period_s() * 1e3,
                model: self
                    .slots
                    .iter()
                    .filter_map(|s| {
                        let c = s
                            .model_check
                            .as_ref()
                            .filter(|c| c.running() && c.judging())?;
                        Some((
                            s.cfg.name.clone(),
                            c.residual().map(|r| r.total_m),
                            c.warned(),
                        ))
                    })
                    .collect(),
                model_threshold_m: self.profile.flight.model_check_rms_m,
            },
            separations: self.separation.view().clone(),
            events: self.events.clone(),
            recording: self.recording_path.as_ref().map(|p| RecordingView {
                path: p.clone(),
                messages: self.logbook.stats().messages(),
                drops: self.logbook.recorder().map_or(0, |r| r.dropped()),
            }),
            review: None,
        }
    }
}
