//! The control tick (100 Hz): for every airborne drone, the failsafes of this tick
//! (geofence, stale telemetry), one step of its flight state machine
//! ([`super::core::flight`]) and what that step asks for — a setpoint at the step's height
//! (on-board hover setpoint from the plan or the hold law; off-board LQR on the plan — its
//! states, or with the loop model its velocity input integrated into a reference point — or
//! on the hold point), motors off at a
//! confirmed touchdown, or the hand-over to the firmware's high-level landing.
//!
//! Units: m, m/s, rad; mission time s.

use crazyflie_lib::Crazyflie;

use crate::control::Reference;
use crate::profile::FlightMode;
use crate::record::EventKind;
use crate::record::types::SetpointCommand;

use super::control::{self, hold_velocity};
use super::core::failsafe::{self, Freshness, LinkedDrone, Obstacle, PlanPath};
use super::core::{DroneFlight, FlightChange, FlightRules, Fresh};
use super::runner::{CONTROL_PERIOD_S, Mission};
use super::snapshot::EventLevel;

/// The firmware's landing is asked for this many times (a lost packet must not leave the
/// drone hovering): repeated high-level `land` commands replan from where it is.
const FIRMWARE_LAND_SENDS: usize = 2;

fn speed_text(speed_mps: Option<f64>) -> String {
    speed_mps.map_or("touchdown speed unknown".into(), |v| {
        format!("touchdown {v:.2} m/s")
    })
}

impl Mission {
    pub(super) fn flight_rules(&self) -> FlightRules {
        FlightRules::new(&self.profile.flight, &self.profile.failsafe)
    }

    /// Where the others must not go (the rule: [`failsafe::linked_obstacle`]): drones lost
    /// in flight or whose landing was never confirmed (to the end of the flight, where they
    /// may lie), airborne drones whose telemetry is stale, each
    /// at its last known position growing with its drift, and drones landing (no longer
    /// planned) where they descend.
    pub(super) fn obstacles(&self, now_s: f64) -> Vec<Obstacle> {
        let mut out: Vec<Obstacle> = self.lost.iter().map(|l| Obstacle::of(*l)).collect();
        for (i, s) in self.slots.iter().enumerate() {
            if s.link.is_none() || self.lost.iter().any(|l| l.drone == i) {
                continue;
            }
            let Some(st) = s.state else { continue };
            let seen = LinkedDrone {
                drone: i,
                airborne: s.flight.airborne(),
                fresh: s.fresh_state(now_s).is_some(),
                // A swarm landing's planned drone is planned, not an obstacle.
                landing: matches!(
                    s.flight,
                    DroneFlight::Landing { .. } | DroneFlight::FirmwareLanding { .. }
                ) && !self.landing_planned(i),
                landing_since_s: match s.flight {
                    DroneFlight::Landing { t0_s, .. }
                    | DroneFlight::FirmwareLanding { t0_s, .. } => {
                        s.obstacle_since_s.map_or(t0_s, |t| t.min(t0_s))
                    }
                    _ => now_s,
                },
                position_m: st.position_m,
                velocity_mps: [st.velocity_mps[0], st.velocity_mps[1]],
                heard_s: s.state_t_s,
                held_mps: s.held_mps,
                last_setpoint_s: s.last_setpoint_s,
            };
            if let Some(o) = failsafe::linked_obstacle(&seen, now_s) {
                out.push(Obstacle::of(o));
            }
        }
        out
    }

    /// The blind moment after a drone turns into an obstacle: the plans being flown were
    /// asked for before it was known and may cross where it may be. Every planned drone holds
    /// where it is (holding together keeps the plan's separation) while any such plan
    /// conflicts, except those near the obstacle, which fly away from it
    /// ([`failsafe::evade_velocity`], on-board; off-board they hold); the planner's next plan
    /// keeps clear of it (the obstacle rows) and is flown.
    fn update_obstacle_hold(&mut self, now_s: f64) {
        let obstacles = self.obstacles(now_s);
        let clearance_m = self.profile.flight.safety_radius_m
            + self
                .profile
                .flight
                .plan_margin_for(self.planner.config().solver);
        let period_s = self.planner.period_s();
        let fs = &self.profile.failsafe;
        let conflict = self.planner_on
            && self
                .slots
                .iter()
                .enumerate()
                .find_map(|(i, s)| {
                    if s.flight != DroneFlight::Flying || obstacles.iter().any(|o| o.drone == i) {
                        return None;
                    }
                    let p = s.fresh_state(now_s)?.position_m;
                    let path = PlanPath {
                        position_m: [p[0], p[1]],
                        plan_m: &s.plan_m,
                        plan_t0_s: s.plan_t0_s,
                        period_s,
                    };
                    obstacles
                        .iter()
                        .filter(|o| failsafe::plan_predates(s.plan_t0_s, period_s, o, fs))
                        .find(|o| failsafe::plan_conflicts(&path, now_s, o, clearance_m, fs))
                        .map(|o| (i, o.drone))
                })
                .is_some();
        if conflict == self.obstacle_hold {
            return;
        }
        self.obstacle_hold = conflict;
        if conflict {
            for s in &mut self.slots {
                if s.flight == DroneFlight::Flying
                    && let Some(p) = s.position()
                {
                    s.hold_m = [p[0], p[1]];
                }
            }
            let names: Vec<String> = obstacles
                .iter()
                .map(|o| self.slots[o.drone].cfg.name.clone())
                .collect();
            self.event(
                EventLevel::Error,
                EventKind::Failsafe,
                None,
                format!(
                    "holding: a plan made before {} was unseen crosses where it may be (those near it move away); replanning around it",
                    names.join(", ")
                ),
            );
        } else {
            self.event(
                EventLevel::Info,
                EventKind::Failsafe,
                None,
                "plans clear of every obstacle: flying on",
            );
        }
    }

    pub(super) async fn control_tick(&mut self, now_s: f64, setpoint_due: bool) {
        let rules = self.flight_rules();
        let fs = self.profile.failsafe.clone();
        self.landing_stop_tick(now_s);
        self.update_obstacle_hold(now_s);
        let blind_obstacles = if self.obstacle_hold {
            self.obstacles(now_s)
        } else {
            Vec::new()
        };
        let clearance_m = self.profile.flight.safety_radius_m
            + self
                .profile
                .flight
                .plan_margin_for(self.planner.config().solver);
        let evade_mps = self.planner.config().u_max_mps;
        for i in 0..self.slots.len() {
            let phase = self.slots[i].flight;
            if !phase.airborne() {
                continue;
            }
            let Some(cf) = self.slots[i].link.as_ref().map(|l| l.cf.clone()) else {
                continue;
            };
            // Geofence: far outside the arena → land this drone.
            if let (Some(a), Some(p)) = (&self.profile.arena, self.slots[i].position())
                && phase == DroneFlight::Flying
                && failsafe::outside_geofence(p, a, fs.geofence_slack_m)
            {
                self.event(
                    EventLevel::Error,
                    EventKind::Failsafe,
                    Some(i),
                    format!(
                        "left the arena at ({:.2}, {:.2}, {:.2}) m: landing",
                        p[0], p[1], p[2]
                    ),
                );
                self.begin_landing(i, now_s);
                continue;
            }
            // Absolute positioning lost (no mocap pose, no Lighthouse fix): its estimate only
            // predicts and drifts → land this drone.
            let lost_land_s = self.profile.positioning.lost_land_s;
            if matches!(phase, DroneFlight::Flying | DroneFlight::TakingOff { .. })
                && failsafe::positioning_lost(self.slots[i].pose_lost_since_s, now_s, lost_land_s)
            {
                let what = match self.slots[i].cfg.positioning {
                    crate::profile::PositioningSystem::Lighthouse => {
                        "no Lighthouse fix (base stations out of sight)"
                    }
                    _ => "no motion-capture pose",
                };
                self.event(
                    EventLevel::Error,
                    EventKind::Failsafe,
                    Some(i),
                    format!(
                        "{what} for {lost_land_s:.1} s: landing (its estimate only predicts from the IMU and drifts)"
                    ),
                );
                self.begin_landing(i, now_s);
                continue;
            }
            // Stale telemetry: the firmware holds the drone; too long, the firmware lands it.
            if phase.host_flown() {
                let age_s = now_s - self.slots[i].state_t_s;
                match self.slots[i].stale.update(age_s, &fs) {
                    Some(Freshness::Stale) => self.event(
                        EventLevel::Warning,
                        EventKind::Failsafe,
                        Some(i),
                        format!(
                            "telemetry stale (no estimate for {:.1} s): holding on the firmware; the others plan around it",
                            age_s.min(1e3)
                        ),
                    ),
                    Some(Freshness::StaleLand) => {
                        let z = self.slots[i].position().map_or(rules.height_m, |p| p[2]);
                        if let Some(d) = self.slots[i].flight.hand_to_firmware(now_s, z, &rules) {
                            self.event(
                                EventLevel::Error,
                                EventKind::Failsafe,
                                Some(i),
                                format!(
                                    "telemetry stale for {:.1} s: handed to the firmware's landing ({d:.1} s)",
                                    fs.stale_land_s
                                ),
                            );
                            self.firmware_land(i, &cf, d).await;
                            continue;
                        }
                    }
                    Some(Freshness::Fresh) => self.event(
                        EventLevel::Info,
                        EventKind::Failsafe,
                        Some(i),
                        "telemetry fresh again",
                    ),
                    None => {}
                }
            }
            let state = self.slots[i].fresh_state(now_s).copied();
            let fresh = state.map(|s| Fresh {
                z_m: s.position_m[2],
                vz_mps: s.velocity_mps[2],
            });
            let step = self.slots[i].flight.step(now_s, fresh, &rules);
            match step.change {
                Some(FlightChange::Touchdown { speed_mps }) => {
                    control::send_stop(&cf).await;
                    self.record_setpoint(i, SetpointCommand::Stop);
                    self.on_down(i, speed_mps, &cf);
                    self.event(
                        EventLevel::Info,
                        EventKind::Land,
                        Some(i),
                        format!("landed ({}); motors off", speed_text(speed_mps)),
                    );
                    continue;
                }
                Some(FlightChange::HandToFirmware {
                    from_z_m,
                    duration_s,
                }) => {
                    self.event(
                        EventLevel::Warning,
                        EventKind::Failsafe,
                        Some(i),
                        format!(
                            "not confirmed down ({}): handed to the firmware's landing from {from_z_m:.2} m",
                            match state {
                                Some(s) => format!("estimate {:.2} m, {:+.2} m/s", s.position_m[2], s.velocity_mps[2]),
                                None => "no fresh telemetry".into(),
                            }
                        ),
                    );
                    self.firmware_land(i, &cf, duration_s).await;
                    continue;
                }
                Some(FlightChange::FirmwareTouchdown { speed_mps }) => {
                    control::send_stop(&cf).await;
                    self.record_setpoint(i, SetpointCommand::Stop);
                    self.on_down(i, speed_mps, &cf);
                    self.event(
                        EventLevel::Info,
                        EventKind::Land,
                        Some(i),
                        format!(
                            "landed by the firmware's landing ({}); motors off",
                            speed_text(speed_mps)
                        ),
                    );
                    continue;
                }
                Some(FlightChange::Unconfirmed) => {
                    // Nobody sees where it came down: it stays an obstacle where it may lie
                    // (its reach while it was unseen), as a lost drone does.
                    let s = &self.slots[i];
                    if let Some(st) = s.state {
                        let seen = LinkedDrone {
                            drone: i,
                            airborne: true,
                            fresh: false,
                            landing: false,
                            landing_since_s: now_s,
                            position_m: st.position_m,
                            velocity_mps: [st.velocity_mps[0], st.velocity_mps[1]],
                            heard_s: s.state_t_s,
                            held_mps: s.held_mps,
                            last_setpoint_s: s.last_setpoint_s,
                        };
                        if let Some(o) = failsafe::linked_obstacle(&seen, now_s) {
                            self.lost.retain(|l| l.drone != i);
                            self.lost.push(o);
                        }
                    }
                    self.event(
                        EventLevel::Error,
                        EventKind::Failsafe,
                        Some(i),
                        "landing UNCONFIRMED: the firmware's landing should be over but no fresh telemetry shows the drone down; check it",
                    );
                    continue;
                }
                Some(FlightChange::Airborne) | None => {}
            }
            let Some(z_ref) = step.z_ref_m else { continue };
            self.check_model(i, now_s, state, z_ref);
            let phase = self.slots[i].flight;
            let slot = &self.slots[i];
            let planned_phase = phase == DroneFlight::Flying || self.landing_planned(i);
            let planned = (planned_phase && self.planner_on && !self.obstacle_hold)
                .then_some(slot.plan_cmd)
                .flatten();
            let offboard = self.mode == FlightMode::Offboard && slot.lqr.is_some();
            if offboard && state.is_none() && !slot.takeover {
                self.slots[i].takeover = true;
                self.event(
                    EventLevel::Error,
                    EventKind::Failsafe,
                    Some(i),
                    "telemetry stale in off-board flight: the firmware's own controller takes over (hover)",
                );
            }
            let slot = &self.slots[i];
            let cmd = if offboard && !slot.takeover {
                let Some(st) = state else { continue };
                let reference =
                    self.offboard_reference(i, now_s, [st.position_m[0], st.position_m[1]], z_ref);
                let map = self.thrust_map;
                let slot = &mut self.slots[i];
                let Some(lqr) = slot.lqr.as_mut() else {
                    continue;
                };
                let (cmd, _ok) =
                    control::send_offboard(&cf, lqr, &map, &st, &reference, CONTROL_PERIOD_S).await;
                slot.held_mps = [st.velocity_mps[0], st.velocity_mps[1]];
                if let SetpointCommand::Rates {
                    roll_rate_rad_s,
                    pitch_rate_rad_s,
                    ..
                } = cmd
                {
                    let k = (CONTROL_PERIOD_S / crate::model::offboard_loop::LOOP_LAG_S).min(1.0);
                    for (w, c) in slot
                        .rate_lag_radps
                        .iter_mut()
                        .zip([roll_rate_rad_s, pitch_rate_rad_s])
                    {
                        *w += (c - *w) * k;
                    }
                }
                cmd
            } else {
                // The blind moment of a new obstacle (see `update_obstacle_hold`): a drone near
                // it flies away from it, at every control tick.
                let evade = state
                    .filter(|_| self.obstacle_hold && phase == DroneFlight::Flying)
                    .and_then(|st| {
                        failsafe::evade_velocity(
                            [st.position_m[0], st.position_m[1]],
                            &blind_obstacles,
                            now_s,
                            clearance_m,
                            evade_mps,
                            &fs,
                        )
                    });
                if !setpoint_due && evade.is_none() {
                    continue;
                }
                let (v, yaw) = match state {
                    Some(st) => (
                        planned
                            .or(evade)
                            .unwrap_or_else(|| hold_velocity(slot.hold_m, st.position_m)),
                        st.attitude_rad[2],
                    ),
                    // No fresh estimate: ask the firmware to hold still at the height.
                    None => ([0.0, 0.0], slot.cfg.start_yaw_rad),
                };
                let (cmd, _ok) = control::send_hover(&cf, v, yaw, z_ref).await;
                if state.is_some() {
                    self.slots[i].held_mps = v;
                }
                cmd
            };
            self.slots[i].last_setpoint_s = now_s;
            self.slots[i].command = control::describe(&cmd);
            self.record_setpoint(i, cmd);
        }
    }

    /// Drone `i` is one of a swarm landing's planned drones, on the host's landing
    /// (`operator::land_all`).
    pub(super) fn landing_planned(&self, i: usize) -> bool {
        matches!(self.slots[i].flight, DroneFlight::Landing { .. })
            && self.landing_stop.as_ref().is_some_and(|s| s.plans(i))
    }

    /// Drone `i` is confirmed down: keep its touchdown speed, drop its controller, give the
    /// firmware its angle mode back after off-board flight.
    fn on_down(&mut self, i: usize, speed_mps: Option<f64>, cf: &std::sync::Arc<Crazyflie>) {
        let slot = &mut self.slots[i];
        slot.touchdown_speed_mps = speed_mps;
        slot.lqr = None;
        if let Some(c) = slot.model_check.as_mut() {
            c.stop();
        }
        slot.plan_cmd = None;
        // The touchdown in the log now, not at the next status sample (the mission may end
        // before it).
        self.log_status(i);
        if self.mode == FlightMode::Offboard {
            let cf = cf.clone();
            tokio::spawn(async move {
                let _ = control::set_rate_mode(&cf, false).await;
            });
        }
    }

    /// Hand drone `i` to the firmware's high-level landing: stop streaming (notify, so the
    /// high-level commander's priority wins again: `commander.c`, `commanderRelaxPriority`)
    /// and ask it to land to the floor over `duration_s`. It flies that on board, whatever
    /// the link does next.
    pub(super) async fn firmware_land(&mut self, i: usize, cf: &Crazyflie, duration_s: f64) {
        for _ in 0..FIRMWARE_LAND_SENDS {
            let _ = cf.commander.notify_setpoint_stop(0).await;
            let _ = cf
                .high_level_commander
                .land(0.0, None, duration_s as f32, None)
                .await;
        }
        let slot = &mut self.slots[i];
        slot.plan_cmd = None;
        if let Some(c) = slot.model_check.as_mut() {
            c.stop();
        }
        slot.command = format!("firmware landing ({duration_s:.1} s)");
    }

    /// The off-board LQR's reference for drone `i` (estimated x/y position `from_m`) at
    /// `now_s`, at height `z_ref`. While the planner drives the drone: with the off-board
    /// loop's own planning model (`[mpc] offboard_loop_model`), the plan's velocity input for
    /// this period integrated into a reference point ([`crate::control::VelocityReference`]:
    /// the loop that model describes); otherwise the plan's state interpolated at `now_s` —
    /// position, velocity, tilt and tilt rate, so the LQR tracks the planned trajectory with
    /// its velocity, attitude and attitude rate as feed-forward. Not driven: the hold point,
    /// at rest, level.
    pub(super) fn offboard_reference(
        &mut self,
        i: usize,
        now_s: f64,
        from_m: [f64; 2],
        z_ref: f64,
    ) -> Reference {
        use crate::model::PlanningModel as Pm;
        let loop_model = self.planner.model().nx()
            == crate::model::offboard_loop::OFFBOARD_PLANNING_STATES.len();
        let t = self.planner.period_s();
        let driven = self.planner_on && !self.obstacle_hold;
        let landing_planned = self.landing_planned(i);
        let slot = &mut self.slots[i];
        let yaw = slot.cfg.start_yaw_rad;
        // Planned: flying, or a swarm landing's planned drone (`operator::land_all`).
        let flying = slot.flight == DroneFlight::Flying || landing_planned;
        if loop_model && let Some(v) = slot.plan_cmd.filter(|_| driven && flying) {
            return slot
                .velocity_ref
                .step(from_m, v, z_ref, yaw, CONTROL_PERIOD_S);
        }
        slot.velocity_ref.reset();
        let states = &slot.plan_states;
        let planned = driven
            && flying
            && states.len() >= 2
            && states
                .iter()
                .all(|s| s.len() > Pm::TILT[0].max(Pm::TILT[1]));
        if !planned {
            return Reference {
                position_m: [slot.hold_m[0], slot.hold_m[1], z_ref],
                yaw_rad: yaw,
                ..Default::default()
            };
        }
        let last = states.len() - 1;
        // The plan's state now, with its velocity, tilt and tilt rate as feed-forward: along
        // the plan's trajectory (4.7a) then holds with δs = 0, so the LQR only corrects what
        // the plan did not foresee. (Before the tilt rate was fed forward the reference was
        // taken a period ahead to make up for the lag that leaves; with it that lead runs the
        // drones ahead of their plans — sim-3 off board, minimum separation estimated / true
        // (Δ = 0.33 m, README "The planning model of each mode"): 0.351 / 0.348 m; with the
        // lead kept as well 0.320 / 0.301 m (measured while making this change); the lead
        // and no rate feed-forward, as before, 0.336 / 0.320 m.)
        let f = ((now_s - slot.plan_t0_s) / t).clamp(0.0, last as f64);
        let k = (f.floor() as usize).min(last - 1);
        let a = f - k as f64;
        let at = |row: usize| states[k][row] * (1.0 - a) + states[k + 1][row] * a;
        let [pitch_w, roll_w] = Pm::TILT.map(at);
        // The interpolation's slope: the tilt rate the plan flies between its steps.
        let [pitch_rate_w, roll_rate_w] =
            Pm::TILT.map(|row| (states[k + 1][row] - states[k][row]) / t);
        // World-frame tilt → body Euler angles at the heading (the inverse of
        // `PlanningModel::state_from_measurement`).
        let (sy, cy) = yaw.sin_cos();
        let to_body =
            |pitch_w: f64, roll_w: f64| [sy * pitch_w + cy * roll_w, cy * pitch_w - sy * roll_w];
        Reference {
            position_m: [at(Pm::POSITION[0]), at(Pm::POSITION[1]), z_ref],
            velocity_mps: [at(Pm::VELOCITY[0]), at(Pm::VELOCITY[1]), 0.0],
            attitude_rad: to_body(pitch_w, roll_w),
            attitude_rate_radps: to_body(pitch_rate_w, roll_rate_w),
            yaw_rad: yaw,
        }
    }
}
