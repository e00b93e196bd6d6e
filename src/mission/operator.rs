//! The operator's actions carried out: the decisions come from [`super::core::actions`]
//! (who takes off, who lands, what may change only on the floor, …); this file does what
//! they need — spawning the rate-mode switch, starting bring-ups, logging targets and
//! events — and derives the mission's phase each tick.

use crate::profile::FlightMode;
use crate::record::EventKind;

use super::bringup::DroneEvent;
use super::control;
use super::core::actions::{self, DroneFacts, PhaseEvent};
use super::core::preflight::{self, Recovery};
use super::fleet::DroneFlight;
use super::runner::Mission;
use super::snapshot::{Action, EstimatorView, EventLevel, LinkState, Phase};

/// Before a take-off that cannot start at once: arm (`arm`), then switch to rate mode
/// (`offboard`). The error says which step failed.
async fn prepare(cf: &crazyflie_lib::Crazyflie, arm: bool, offboard: bool) -> Result<(), String> {
    if arm {
        super::preflight::arm_if_needed(cf).await?;
    }
    if offboard {
        control::set_rate_mode(cf, true)
            .await
            .map_err(|e| format!("cannot enter rate mode: {e}"))?;
    }
    Ok(())
}

impl Mission {
    /// Crash recovery (one key): every connected drone on the floor whose supervisor
    /// reports "crashed" gets a recovery request; the outcome comes back as an event.
    pub(super) fn recover_crashed(&mut self) {
        let mut asked = 0;
        for i in 0..self.slots.len() {
            let slot = &self.slots[i];
            let (Some(link), Some(status)) = (slot.link.as_ref(), slot.status) else {
                continue;
            };
            let bits = status.supervisor_bits;
            if preflight::recovery(bits) == Recovery::NotCrashed {
                continue;
            }
            asked += 1;
            let cf = link.cf.clone();
            if slot.flight.airborne() {
                self.event(
                    EventLevel::Warning,
                    EventKind::Preflight,
                    Some(i),
                    "crash recovery refused: the console still counts it airborne",
                );
                continue;
            }
            self.event(
                EventLevel::Info,
                EventKind::Preflight,
                Some(i),
                "crash recovery requested by the operator",
            );
            let tx = self.drone_tx.clone();
            tokio::spawn(async move {
                let outcome = super::preflight::recover(&cf).await;
                let _ = tx.send(DroneEvent::Recovery(i, outcome));
            });
        }
        if asked == 0 {
            self.event(
                EventLevel::Info,
                EventKind::Preflight,
                None,
                "crash recovery: no drone reports a crash",
            );
        }
    }

    /// The facts the core's rules read, one per drone.
    pub(super) fn facts(&self) -> Vec<DroneFacts> {
        self.slots
            .iter()
            .map(|s| DroneFacts {
                flight: s.flight,
                active: s.active(),
                connecting: s.connecting,
                excluded: s.excluded,
                converged: s.estimator == EstimatorView::Converged,
                link_down: matches!(s.link_state, LinkState::Failed(_) | LinkState::Lost(_)),
            })
            .collect()
    }

    pub(super) fn begin_takeoff(&mut self, i: usize, now_s: f64) {
        let slot = &mut self.slots[i];
        let p = slot.position().unwrap_or(slot.cfg.start_m);
        if !slot.flight.take_off(now_s, p[2]) {
            return;
        }
        slot.hold_m = [p[0], p[1]];
        slot.target_m = slot.hold_m;
        slot.takeover = false;
        slot.touchdown_speed_mps = None;
        self.ever_airborne[i] = true;
        self.first_takeoff_s.get_or_insert(now_s);
        self.log_target(i, "takeoff");
    }

    pub(super) async fn on_action(&mut self, a: Action, now_s: f64) {
        match a {
            Action::TakeOff => self.take_off(now_s),
            Action::Land => self.land_all(now_s),
            Action::Quit => {
                self.quit = true;
                if self.slots.iter().any(|s| s.flight.airborne()) {
                    self.event(
                        EventLevel::Info,
                        EventKind::Land,
                        None,
                        "quit: landing first",
                    );
                    self.land_all(now_s);
                }
            }
            Action::StopAll => self.stop_all("the operator's STOP ALL key").await,
            Action::RecoverCrashed => self.recover_crashed(),
            Action::TogglePlanner => {
                if self.planner_on {
                    self.stop_planner(now_s, "planner stopped by the operator; holding position");
                } else {
                    self.start_planner();
                }
            }
            Action::NextFormation => self.next_formation(now_s),
            Action::ToggleMode => match actions::toggle_mode(self.mode, &self.facts())
                .map_err(String::from)
                .and_then(|m| {
                    crate::link::budget::mode_fits(&self.profile, m)
                        .map(|()| m)
                        .map_err(|why| format!("mode stays {}: {why}", self.mode))
                }) {
                Ok(m) => {
                    self.mode = m;
                    // The planner predicts with the new mode's loop from its next plan.
                    let model = match self
                        .plan_models
                        .of(m, self.planner.config().offboard_loop_model)
                    {
                        Ok(model) => {
                            self.planner.set_model(model.clone());
                            "planning model: its closed loop".to_string()
                        }
                        Err(e) => format!("planning model: {e}; the planner cannot run"),
                    };
                    self.event(
                        EventLevel::Info,
                        EventKind::Mode,
                        None,
                        format!("mode: {m} ({model})"),
                    );
                }
                Err(why) => self.event(EventLevel::Warning, EventKind::Mode, None, why),
            },
            Action::ToggleSolver => {
                let s = actions::toggle_solver(self.planner.solver());
                self.planner.set_solver(s);
                self.event(
                    EventLevel::Info,
                    EventKind::Mode,
                    None,
                    format!("solver: {s}"),
                );
                self.warn_of_solver();
            }
            Action::RetryFailed => {
                for i in actions::retry(&self.facts()) {
                    self.event(EventLevel::Info, EventKind::Connect, Some(i), "retrying");
                    self.start_bring_up(i);
                }
            }
            Action::ToggleExclude(i) => match actions::toggle_exclude(&self.facts(), i) {
                Ok(excluded) => {
                    self.slots[i].excluded = excluded;
                    let text = if excluded {
                        "left out of the flight"
                    } else {
                        "back in the flight"
                    };
                    self.event(EventLevel::Info, EventKind::Info, Some(i), text);
                }
                Err(why) if i < self.slots.len() => {
                    self.event(EventLevel::Warning, EventKind::Info, Some(i), why)
                }
                Err(_) => {}
            },
            Action::NudgeTarget { drone, dx_m, dy_m } => {
                let Some(slot) = self.slots.get(drone) else {
                    return;
                };
                let Some(t) = actions::nudge(
                    slot.flight,
                    slot.target_m,
                    dx_m,
                    dy_m,
                    self.profile.arena.as_ref(),
                ) else {
                    return;
                };
                self.slots[drone].target_m = t;
                self.log_target(drone, "manual");
                if !self.planner_on {
                    self.start_planner();
                }
            }
        }
    }

    pub(super) fn take_off(&mut self, now_s: f64) {
        if self.quit {
            return; // ending: nothing takes off any more
        }
        // The radios must carry this mode's setpoints (off-board: one per control tick).
        let carried = crate::link::budget::mode_fits(&self.profile, self.mode)
            .map_err(|why| format!("take-off refused: {why}"));
        let ready = match carried.and_then(|()| actions::take_off(self.phase, &self.facts())) {
            Ok(r) => r,
            Err(why) => {
                let level = if matches!(self.phase, Phase::Ready | Phase::Landed) {
                    EventLevel::Error
                } else {
                    EventLevel::Warning
                };
                self.event(level, EventKind::Takeoff, None, why);
                return;
            }
        };
        let mode = self.mode;
        self.event(
            EventLevel::Info,
            EventKind::Takeoff,
            None,
            format!(
                "take-off of {} drone{} to {:.2} m ({mode})",
                ready.len(),
                if ready.len() == 1 { "" } else { "s" },
                self.profile.flight.height_m
            ),
        );
        self.formation = None;
        for i in ready {
            let bits = self.slots[i].status.map(|s| s.supervisor_bits);
            if let Some(why) = bits.and_then(preflight::takeoff_blocker) {
                self.event(
                    EventLevel::Error,
                    EventKind::Takeoff,
                    Some(i),
                    format!("stays on the floor: {why}"),
                );
                continue;
            }
            // A drone without auto-arming (Crazyflie 2.1 Brushless) is armed first.
            let arm = bits.map_or(self.slots[i].needs_arming, preflight::needs_arming);
            match (self.mode, arm) {
                (FlightMode::Onboard, false) => self.begin_takeoff(i, now_s),
                (mode, _) => {
                    let Some(cf) = self.slots[i].link.as_ref().map(|l| l.cf.clone()) else {
                        continue;
                    };
                    if arm {
                        self.event(
                            EventLevel::Info,
                            EventKind::Preflight,
                            Some(i),
                            "arming (auto-arming off)",
                        );
                    }
                    self.slots[i].flight = DroneFlight::Preparing;
                    let tx = self.prep_tx.clone();
                    tokio::spawn(async move {
                        let r = prepare(&cf, arm, mode == FlightMode::Offboard).await;
                        let _ = tx.send((i, r));
                    });
                }
            }
        }
        self.phase = Phase::TakingOff;
    }

    /// Land every host-flown drone (the operator's land, a quit, an exit, a fatal fault).
    /// The drones the planner flies stay planned to the floor, their targets where they are:
    /// they keep their height until the planner has them at rest, then descend
    /// (`actions::landing_wait_s`, `actions::LandingStop`). Left to brake on their own, two
    /// drones closing mid-crossing come closer than Δ. Without a running planner, or while
    /// the plans flown predate an obstacle, every drone descends at once on the hold law.
    pub(super) fn land_all(&mut self, now_s: f64) {
        let planned = self.planner_on && self.planner.is_running() && !self.obstacle_hold;
        let (land, cancel) = actions::land(&self.facts());
        let mut stop = Vec::new();
        for &i in &land {
            let wait_s =
                actions::landing_wait_s(planned && self.slots[i].flight == DroneFlight::Flying);
            let plan_cmd = self.slots[i].plan_cmd;
            if self.begin_landing_after(i, now_s, wait_s) && wait_s > 0.0 {
                // Still flown by the planner (its target: where it is).
                self.slots[i].plan_cmd = plan_cmd;
                stop.push(i);
            }
        }
        for i in cancel {
            self.slots[i].flight = DroneFlight::Idle;
        }
        let waiting = stop.len();
        if waiting > 0 {
            self.landing_stop = Some(actions::LandingStop::new(stop, now_s));
        } else if self.planner_on {
            self.stop_planner(now_s, "planner stopped for landing");
        }
        let n = land.len();
        if n > 0 {
            self.phase = Phase::Landing;
            let how = if waiting > 0 {
                format!(
                    ": the planner stops {waiting} where they are (at most {:.1} s) and flies them down",
                    actions::LANDING_BRAKE_MAX_S
                )
            } else {
                String::new()
            };
            self.event(
                EventLevel::Info,
                EventKind::Land,
                None,
                format!("landing {n} drone{}{how}", if n == 1 { "" } else { "s" }),
            );
        }
    }

    /// A swarm landing's planned drones (`land_all`): once the planner has them at rest (or
    /// the wait is over) they descend, their targets where they are then; each leaves the
    /// planner when it is down, and the planner stops with the last.
    pub(super) fn landing_stop_tick(&mut self, now_s: f64) {
        let Some(mut stop) = self.landing_stop.take() else {
            return;
        };
        if !stop.keep(|i| matches!(self.slots[i].flight, DroneFlight::Landing { .. })) {
            self.stop_planner(now_s, "planner stopped: the landing drones are down");
            return;
        }
        let speeds: Vec<Option<f64>> = stop
            .drones
            .iter()
            .map(|&i| {
                self.slots[i]
                    .fresh_state(now_s)
                    .map(|s| s.velocity_mps[0].hypot(s.velocity_mps[1]))
            })
            .collect();
        if stop.descend(now_s, &speeds) {
            for &i in &stop.drones {
                let slot = &mut self.slots[i];
                slot.flight.descend_now(now_s);
                if let Some(p) = slot.position() {
                    slot.hold_m = [p[0], p[1]];
                    slot.target_m = slot.hold_m;
                }
            }
            let fastest = speeds.iter().flatten().fold(0.0, |a: f64, b| a.max(*b));
            self.event(
                EventLevel::Info,
                EventKind::Land,
                None,
                format!(
                    "{} drone(s) {} after {:.2} s (fastest {fastest:.2} m/s): descending, planned to the floor",
                    stop.drones.len(),
                    if stop.stopped_at_rest() { "at rest" } else { "not yet at rest" },
                    now_s - stop.since_s
                ),
            );
        }
        self.landing_stop = Some(stop);
    }

    pub(super) fn begin_landing(&mut self, i: usize, now_s: f64) {
        self.begin_landing_after(i, now_s, 0.0);
    }

    /// Start drone `i`'s landing, holding its height for `wait_s` first; false if it was not
    /// host-flown (nothing to land).
    pub(super) fn begin_landing_after(&mut self, i: usize, now_s: f64, wait_s: f64) -> bool {
        let slot = &mut self.slots[i];
        let p = slot
            .position()
            .unwrap_or([slot.hold_m[0], slot.hold_m[1], 0.3]);
        if !slot.flight.land_after(now_s, p[2], wait_s) {
            return false;
        }
        slot.hold_m = [p[0], p[1]];
        slot.target_m = slot.hold_m;
        slot.plan_cmd = None;
        slot.obstacle_since_s = None;
        self.log_target(i, "land");
        true
    }

    pub(super) fn start_planner(&mut self) {
        if let Err(why) = actions::start_planner(self.phase) {
            self.event(EventLevel::Warning, EventKind::Info, None, why);
            return;
        }
        self.planner_on = true;
        let s = self.planner.solver();
        self.event(
            EventLevel::Info,
            EventKind::Info,
            None,
            format!(
                "planner started ({s}, N = {}, T = {:.2} s)",
                self.planner.config().horizon,
                self.planner.period_s()
            ),
        );
        self.warn_of_solver();
    }

    /// Warns when the solver is not meant for this many drones (`actions::solver_warning`).
    fn warn_of_solver(&mut self) {
        let drones = self.slots.iter().filter(|s| s.active()).count();
        if let Some(w) = actions::solver_warning(self.planner.config(), drones) {
            self.event(EventLevel::Warning, EventKind::Mode, None, w);
        }
    }

    pub(super) fn stop_planner(&mut self, now_s: f64, why: &str) {
        self.planner_on = false;
        self.planner.stop();
        for slot in &mut self.slots {
            if slot.flight == DroneFlight::Flying
                && let Some(p) = slot.position()
            {
                slot.hold_m = [p[0], p[1]];
            }
            slot.plan_cmd = None;
            slot.plan_m.clear();
            slot.plan_states.clear();
        }
        let _ = now_s;
        self.last_plan_status = "stopped".into();
        self.event(EventLevel::Info, EventKind::Info, None, why.to_string());
    }

    pub(super) fn next_formation(&mut self, now_s: f64) {
        let next = match actions::next_formation(
            self.phase,
            self.formation,
            self.profile.formations.len(),
        ) {
            Ok(n) => n,
            Err(why) => {
                self.event(EventLevel::Warning, EventKind::Formation, None, why);
                return;
            }
        };
        self.formation = Some(next);
        self.formation_t0_s = now_s;
        let f = self.profile.formations[next].clone();
        for i in 0..self.slots.len() {
            self.slots[i].target_m = f.targets_m[i];
            if self.slots[i].flight == DroneFlight::Flying {
                self.log_target(i, "formation");
            }
        }
        self.event(
            EventLevel::Info,
            EventKind::Formation,
            None,
            format!(
                "formation {}/{} `{}`",
                next + 1,
                self.profile.formations.len(),
                f.name
            ),
        );
        if !self.planner_on {
            self.start_planner();
        }
    }

    /// Derive the mission phase from the drones' phases.
    pub(super) fn update_phase(&mut self) {
        let (phase, ev) = actions::mission_phase(self.phase, &self.facts());
        self.phase = phase;
        match ev {
            Some(PhaseEvent::Connected { ok, n }) => self.event(
                EventLevel::Info,
                EventKind::Connect,
                None,
                format!("{ok} of {n} drones connected and ready"),
            ),
            Some(PhaseEvent::Airborne) => self.event(
                EventLevel::Info,
                EventKind::Takeoff,
                None,
                "airborne and holding",
            ),
            Some(PhaseEvent::AllDown) => {
                self.event(EventLevel::Info, EventKind::Land, None, "all drones down")
            }
            None => {}
        }
    }

    /// Every drone that flew is down, and nothing is in the air or about to be.
    pub(super) fn finished(&self) -> bool {
        actions::finished(self.phase, &self.facts())
    }
}
