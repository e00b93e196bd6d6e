//! The planner tick of the mission (every `mpc.period_s`): gathers the flying drones' fresh
//! estimates and targets and the obstacles (drones lost, unseen or landing, as the failsafe
//! core decides: `core::failsafe`), runs [`super::planning::PlannerLink::tick`], and takes in
//! its result — the velocity references, the plans flown or the fallback, the planner's status
//! events and the `/planner` record. Moved out of the runner as it was.

use crate::record::{EventKind, Record, foxglove::Time, scene};

use super::fleet::DroneFlight;
use super::planning::AgentInput;
use super::runner::Mission;
use super::snapshot::{EventLevel, Phase};

impl Mission {
    pub(super) fn planner_tick(&mut self, now_s: f64) {
        // A swarm landing keeps the planner on for its planned drones (`operator::land_all`).
        if !self.planner_on || (self.phase != Phase::Flying && self.landing_stop.is_none()) {
            return;
        }
        let offboard_model = self.planner.model().nx()
            == crate::model::offboard_loop::OFFBOARD_PLANNING_STATES.len();
        // The on-board planning model at the control step, for the latency prediction.
        let fine = if self.profile.mpc.latency_compensation && !offboard_model {
            crate::plan::PlanModel::crazyflie(
                &self.profile.vehicle,
                &self.profile.firmware,
                super::runner::CONTROL_PERIOD_S,
            )
            .ok()
        } else {
            None
        };
        let inputs: Vec<AgentInput> = (0..self.slots.len())
            .filter_map(|i| {
                let s = &self.slots[i];
                let planned = s.flight == DroneFlight::Flying || self.landing_planned(i);
                if !planned || !s.active() {
                    return None;
                }
                let st = s.fresh_state(now_s)?;
                // Where the drone will be when this request's first command reaches it:
                // its estimate predicted over the estimate's age and the setpoint's delay
                // (`latency`); the delay compensation adds the period.
                let lead = if self.profile.mpc.latency_compensation {
                    s.lead_s(now_s)
                } else {
                    0.0
                };
                // Off board the position is moved on at the estimated velocity; on board
                // the whole state is predicted below.
                let position_m = if offboard_model {
                    super::latency::predict_position(st.position_m, st.velocity_mps, lead)
                } else {
                    st.position_m
                };
                // The mode's planning state: off board the reference-point errors too.
                let x = if offboard_model {
                    let mut x = crate::model::OffboardPlanningModel::state_from_measurement(
                        position_m,
                        st.velocity_mps,
                        st.attitude_rad,
                        s.velocity_ref.position_m(),
                    );
                    // The lag states: the rate the drone turns at, as the host's own rate
                    // commands passed through the model's lag (`DroneSlot::rate_lag_radps`), body
                    // → world tilt frame at the heading (the inverse of the rotation in
                    // `offboard_reference`). Started at zero instead, a drone turning hard
                    // in a crowd was predicted to stop turning: sim-10 off board on the loop
                    // model kept 0.318–0.351 m (Δ = 0.33 m) against 0.381–0.394 m with it
                    // (README "The planning model of each mode").
                    use crate::model::offboard_loop::plan_idx;
                    let [roll_b, pitch_b] = s.rate_lag_radps;
                    let (sy, cy) = st.attitude_rad[2].sin_cos();
                    x[plan_idx::W_PITCH] = sy * roll_b + cy * pitch_b;
                    x[plan_idx::W_ROLL] = cy * roll_b - sy * pitch_b;
                    x
                } else {
                    let x = crate::model::PlanningModel::state_from_measurement(
                        position_m,
                        st.velocity_mps,
                        st.attitude_rad[0],
                        st.attitude_rad[1],
                        st.attitude_rad[2],
                    );
                    // On board: the whole state over the lead through the firmware's loop
                    // (6.9) at the control step, driven by the velocity reference in force
                    // meanwhile (the last command sent), so a drone braking or turning is
                    // predicted as one, not as coasting at its (old) estimate's velocity
                    // (`latency`).
                    let u = s.plan_cmd.unwrap_or([0.0; 2]);
                    super::latency::predict_state(fine.as_ref(), x, u, lead)
                };
                Some(AgentInput {
                    drone: i,
                    state: x.iter().copied().collect(),
                    target_m: s.target_m,
                })
            })
            .collect();
        if inputs.is_empty() {
            return;
        }
        // Plan with a buffer above Δ: the drones track their plans with a few centimetres of
        // error, and Δ is the distance they must keep, not the one they plan to.
        let delta_plan = self.profile.flight.safety_radius_m
            + self
                .profile
                .flight
                .plan_margin_for(self.planner.config().solver);
        // The obstacles as they may be from the next plan's p(0) over its horizon.
        let t0_s = now_s + self.planner.plan_start_s();
        let (period_s, horizon) = (self.planner.period_s(), self.planner.horizon());
        let fs = &self.profile.failsafe;
        let obstacles: Vec<_> = self
            .obstacles(now_s)
            .iter()
            .flat_map(|o| o.plan_obstacles(t0_s, period_s, horizon, fs))
            .collect();
        let result = self.planner.tick(&inputs, delta_plan, obstacles);
        for (i, cmd) in &result.commands {
            self.slots[*i].plan_cmd = Some(*cmd);
        }
        let period_ms = self.planner.period_s() * 1e3;
        let t = self.t_ns();
        // No usable plan this period: the drones fly the last plan's checked continuation
        // (`plan::continuation`); off board the LQR follows its predicted states.
        let flying_on = result.fallback.as_ref().map(describe_fallback);
        if let Some(f) = &result.fallback {
            for (i, rows) in &f.states {
                if let Some(slot) = self.slots.get_mut(*i) {
                    slot.plan_states = rows.clone();
                }
            }
        }
        if let Some(o) = &result.outcome {
            let usable = o.is_usable();
            let t0 = now_s; // p(0) of this plan is the state at the request time + T = now
            let hold = matches!(o.fallback.kind, crate::plan::FallbackKind::HoldPosition);
            for (k, (i, _)) in result.commands.iter().enumerate() {
                // What the drones fly: a usable plan; else the fallback — the previous plan
                // (kept, so it runs on shifted) or holding where each drone is. Off-board
                // drones fly its first input like on-board ones (`VelocityReference`).
                let slot = &mut self.slots[*i];
                if usable {
                    if let Some(a) = o.agents.get(k) {
                        slot.plan_m = a.positions_m.clone();
                        slot.plan_states = a.states.clone();
                        slot.plan_t0_s = t0;
                    }
                } else if hold && result.fallback.is_none() {
                    slot.plan_m.clear();
                    slot.plan_states.clear();
                    if let Some(p) = slot.position() {
                        slot.hold_m = [p[0], p[1]];
                    }
                }
                if let Some(a) = o.agents.get(k) {
                    let h = self.profile.flight.height_m;
                    let pts: Vec<[f64; 3]> =
                        a.positions_m.iter().map(|p| [p[0], p[1], h]).collect();
                    let drone = self.slots[*i].cfg.name.clone();
                    self.logbook.log(
                        t,
                        Record::Plan {
                            drone,
                            msg: scene::plan(t, "world", &pts),
                        },
                    );
                }
            }
            self.last_plan_ms = o.timings.total_ms;
            self.last_iterations = o.iterations as usize;
            self.last_residuals = o
                .residuals
                .last()
                .map_or((None, None), |r| (Some(r.primal_m), Some(r.dual)));
            let holding = !usable;
            if holding && !self.last_plan_holding {
                let why = o.reason.clone().unwrap_or_default();
                let flown = flying_on
                    .clone()
                    .unwrap_or_else(|| o.fallback.reason.clone());
                self.event(
                    EventLevel::Warning,
                    EventKind::Failsafe,
                    None,
                    format!("planner {}: {flown} ({why})", o.status),
                );
            }
            self.last_plan_holding = holding;
            let recovering = o.status == crate::plan::PlanStatus::Recovering;
            if recovering && !self.last_plan_recovering {
                let why = o.reason.clone().unwrap_or_default();
                self.event(
                    EventLevel::Warning,
                    EventKind::Failsafe,
                    None,
                    format!("planner {}: {why}", o.status),
                );
            }
            self.last_plan_recovering = recovering;
            // A plan that comes within Δ of an obstacle's reach: its rows asked only what the
            // agents could reach (pushed out of a grown obstacle as fast as they can).
            let short = usable
                && o.obstacle_clearance_m
                    .is_some_and(|c| c < self.profile.flight.safety_radius_m);
            if short && !self.last_plan_obstacle_short {
                self.event(
                    EventLevel::Warning,
                    EventKind::Failsafe,
                    None,
                    format!(
                        "plans come {:.2} m from an obstacle's reach (Δ {:.2} m): moving out as fast as they can",
                        o.obstacle_clearance_m.unwrap_or(0.0),
                        self.profile.flight.safety_radius_m
                    ),
                );
            }
            self.last_plan_obstacle_short = short;
            self.last_plan_status = if usable {
                o.status.to_string()
            } else {
                format!("{} (holding)", o.status)
            };
            self.logbook.log(
                t,
                Record::Planner(crate::record::types::PlannerCall {
                    timestamp: Time::from_ns(t),
                    solver: o.solver.to_string(),
                    status: o.status.to_string(),
                    objective: o.objective,
                    iterations: o.iterations,
                    assemble_ms: o.timings.assembly_ms,
                    solve_ms: o.timings.solve_ms,
                    total_ms: o.timings.total_ms,
                    deadline_ms: period_ms,
                    deadline_missed: false,
                    admm_primal_residual: o.residuals.iter().map(|r| r.primal_m).collect(),
                    admm_dual_residual: o.residuals.iter().map(|r| r.dual).collect(),
                }),
            );
        } else if result.deadline_missed {
            self.last_plan_holding = true;
            let flown = flying_on
                .clone()
                .unwrap_or_else(|| "no plan yet: holding this period".into());
            self.last_plan_status = if result.fallback.is_some() {
                "late (last plan's continuation)".into()
            } else {
                "late (holding)".into()
            };
            self.event(
                EventLevel::Warning,
                EventKind::Failsafe,
                None,
                format!("planner missed its {period_ms:.0} ms deadline; {flown}"),
            );
            self.logbook.log(
                t,
                Record::Planner(crate::record::types::PlannerCall {
                    timestamp: Time::from_ns(t),
                    solver: self.planner.solver().to_string(),
                    status: "late".into(),
                    objective: None,
                    iterations: 0,
                    assemble_ms: f64::NAN,
                    solve_ms: f64::NAN,
                    total_ms: f64::NAN,
                    deadline_ms: period_ms,
                    deadline_missed: true,
                    admm_primal_residual: vec![],
                    admm_dual_residual: vec![],
                }),
            );
        }
        if let Some(e) = result.error {
            self.event(
                EventLevel::Error,
                EventKind::Error,
                None,
                format!("planner: {e}"),
            );
        }
        for note in &result.notes {
            self.event(EventLevel::Warning, EventKind::Failsafe, None, note.clone());
        }
        for &(i, silent_s) in &result.land {
            self.event(
                EventLevel::Warning,
                EventKind::Failsafe,
                Some(i),
                format!(
                    "no plan from its agent for {:.1} s; landing",
                    super::remote::SILENT_LAND_S
                ),
            );
            self.begin_landing(i, now_s);
            // The planner has had it as an obstacle since its first silent call: plans asked
            // for since then knew of it (no blind moment when it turns into a landing one).
            self.slots[i].obstacle_since_s = Some(now_s - silent_s);
        }
        if result.planner_died {
            let flown = flying_on
                .clone()
                .unwrap_or_else(|| "no plan to continue".into());
            self.event(
                EventLevel::Error,
                EventKind::Failsafe,
                None,
                format!("the planner thread panicked; {flown}; landing once it is over"),
            );
        }
        // A dead planner lands the swarm once its continuation has it at rest (landing from
        // rest is straight down: the positions it stopped at were checked). A late one flies
        // the continuation on to rest and holds there until a plan comes back: landing in the
        // middle of a crossing is no safer than braking in it.
        let f = result.fallback.as_ref();
        if result.planner_dead && f.is_none_or(|f| f.at_rest) {
            self.end_early("the planner thread panicked".into(), now_s);
        }
    }
}

/// The continuation flown, in words with its figures: which one, where in it, and how long
/// it carries the swarm.
fn describe_fallback(f: &super::planning::FallbackFlown) -> String {
    let carry = match f.carry_s {
        None => format!(
            "keeps Δ to rest at {:.1} s, then holds for as long as needed",
            f.rest_s
        ),
        Some(c) => format!(
            "keeps the planned Δ for {c:.1} s, then less on its way to rest at {:.1} s",
            f.rest_s
        ),
    };
    let sep = f.min_separation_m.map_or(String::new(), |m| {
        format!(", predicted separation ≥ {m:.3} m")
    });
    format!(
        "flying {} (step {}, {} period(s) without a plan; {carry}{sep})",
        f.kind, f.step, f.periods
    )
}
