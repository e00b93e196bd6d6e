//! What the drones tell the mission: bring-up progress, connection, loss, telemetry and
//! status, console lines, pings; and the off-board rate-mode switch before a take-off. Each
//! is logged; a loss in flight makes the drone an obstacle for the others
//! ([`super::core::failsafe::LostDrone`]); battery readings go through the battery rule; a
//! crash the supervisor reports downs the drone, and a crash recovery resets its estimator.

use std::time::Duration;

use crate::control::OffboardLqr;
use crate::profile::PositioningSystem;
use crate::record::types::{DroneState, DroneStatus};
use crate::record::{
    EventKind, Record,
    foxglove::{Time, Vector3},
};

use super::bringup::{self, DroneEvent};
use super::control;
use super::core::failsafe::{BatteryLevel, LostDrone, PM_LOW_POWER};
use super::core::preflight::{self as core_preflight, Severity};
use super::fleet::{DroneFlight, battery_name, supervisor_name};
use super::preflight::RecoverOutcome;
use super::runner::Mission;
use super::snapshot::{EstimatorView, EventLevel, LinkState};
use crate::profile::FlightMode;

impl Mission {
    /// The supervisor's bits of a status sample: a crash in flight downs the drone where it
    /// fell (the firmware has cut its motors); the host stops flying it.
    fn on_supervisor(&mut self, i: usize, bits: u16) {
        if !core_preflight::crashed(bits) {
            return;
        }
        let slot = &mut self.slots[i];
        let p = slot
            .position()
            .unwrap_or([slot.hold_m[0], slot.hold_m[1], 0.0]);
        if !slot.flight.crash([p[0], p[1]]) {
            return;
        }
        slot.plan_cmd = None;
        // The firmware nulls setpoints while crashed; a stop makes the host's last one
        // harmless for when it is recovered (see `preflight::recover`).
        if let Some(cf) = slot.link.as_ref().map(|l| l.cf.clone()) {
            tokio::spawn(async move {
                control::send_stop(&cf).await;
            });
        }
        self.event(
            EventLevel::Error,
            EventKind::Failsafe,
            Some(i),
            format!(
                "CRASHED: the supervisor saw it tumble and cut the motors (last seen at ({:.2}, {:.2}, {:.2}) m); the others fly on. Put it upright and recover it (crash-recovery key)",
                p[0], p[1], p[2]
            ),
        );
    }

    /// After a crash recovery, the estimate cannot be trusted (the drone tumbled and fell):
    /// reset the estimator where the drone was last seen flying, on the floor, with the
    /// heading it reports now (the Flow Deck's origin; the absolute systems' fixes pull the
    /// estimate to the truth from there), and wait for it to converge as at connect.
    fn reset_after_crash(&mut self, i: usize) {
        let slot = &mut self.slots[i];
        let DroneFlight::Crashed { at_m } = slot.flight else {
            return;
        };
        let Some(cf) = slot.link.as_ref().map(|l| l.cf.clone()) else {
            return;
        };
        let mut cfg = slot.cfg.clone();
        cfg.start_m = [at_m[0], at_m[1], slot.cfg.start_m[2]];
        if let Some(s) = slot.state {
            cfg.start_yaw_rad = s.attitude_rad[2];
        }
        slot.estimator = EstimatorView::Unknown;
        let timeout = Duration::from_secs_f64(self.profile.flight.origin_timeout_s);
        let tx = self.drone_tx.clone();
        tokio::spawn(async move {
            let r = tokio::time::timeout(
                timeout + Duration::from_secs(2),
                bringup::set_origin(i, &cf, &cfg, timeout, &tx),
            )
            .await
            .unwrap_or_else(|_| Err("no answer to the parameter writes".into()));
            let _ = tx.send(DroneEvent::OriginReset(i, cfg.start_m, r));
        });
    }

    pub(super) fn start_bring_up(&mut self, i: usize) {
        let slot = &mut self.slots[i];
        if slot.connecting {
            return;
        }
        slot.connecting = true;
        slot.link = None;
        slot.link_state = LinkState::Connecting("starting".into());
        slot.estimator = EstimatorView::Unknown;
        tokio::spawn(bringup::bring_up(
            i,
            slot.cfg.clone(),
            self.env.clone(),
            self.profile.flight.clone(),
            super::preflight::rules_of(&self.profile),
            self.drone_tx.clone(),
        ));
    }

    pub(super) fn on_drone_event(&mut self, ev: DroneEvent, now_s: f64) {
        match ev {
            DroneEvent::Stage(i, s) => {
                if self.slots[i].connecting {
                    self.slots[i].link_state = LinkState::Connecting(s);
                }
            }
            DroneEvent::Converging(i, spread) => {
                self.slots[i].estimator = EstimatorView::Converging { spread };
            }
            DroneEvent::OriginReset(i, [x, y, z], outcome) => {
                let slot = &mut self.slots[i];
                let (level, text) = match outcome {
                    Ok(true) => {
                        slot.estimator = EstimatorView::Converged;
                        slot.flight.recovered();
                        (
                            EventLevel::Info,
                            format!(
                                "estimator reset at ({x:.2}, {y:.2}, {z:.2}) m, where it was last seen flying; converged: ready to take off"
                            ),
                        )
                    }
                    Ok(false) => {
                        slot.estimator = EstimatorView::TimedOut;
                        (
                            EventLevel::Error,
                            "estimator did not converge after the reset that follows the crash recovery: it stays on the floor".to_string(),
                        )
                    }
                    Err(why) => {
                        slot.estimator = EstimatorView::TimedOut;
                        (
                            EventLevel::Error,
                            format!("estimator reset after the crash recovery failed: {why}"),
                        )
                    }
                };
                self.event(level, EventKind::Origin, Some(i), text);
            }
            DroneEvent::OriginSet(i, converged) => {
                let [x, y, z] = self.slots[i].cfg.start_m;
                let system = self.slots[i].cfg.positioning;
                if converged {
                    self.slots[i].estimator = EstimatorView::Converged;
                    let text = match system {
                        PositioningSystem::Flowdeck => format!(
                            "Kalman origin set to ({x:.2}, {y:.2}, {z:.2}) m; estimator converged"
                        ),
                        _ => format!("positioning ({system}) ready; estimator converged"),
                    };
                    self.event(EventLevel::Info, EventKind::Origin, Some(i), text);
                } else {
                    self.slots[i].estimator = EstimatorView::TimedOut;
                    self.event(
                        EventLevel::Error,
                        EventKind::Origin,
                        Some(i),
                        "estimator did not converge after the origin reset",
                    );
                }
            }
            DroneEvent::Ready(i, link) => {
                let slot = &mut self.slots[i];
                slot.connecting = false;
                slot.link = Some(*link);
                slot.link_state = LinkState::Connected;
                slot.flight = DroneFlight::Idle;
                let uri = slot.cfg.uri.to_string();
                self.event(
                    EventLevel::Info,
                    EventKind::Connect,
                    Some(i),
                    format!("connected on {uri}"),
                );
            }
            DroneEvent::Failed(i, reason) => {
                let slot = &mut self.slots[i];
                slot.connecting = false;
                slot.link = None;
                slot.link_state = LinkState::Failed(reason.clone());
                self.event(
                    EventLevel::Error,
                    EventKind::Connect,
                    Some(i),
                    format!("failed: {reason}"),
                );
            }
            DroneEvent::Lost(i, reason) => {
                let slot = &mut self.slots[i];
                if slot.link.is_none() {
                    return;
                }
                slot.link = None;
                slot.link_state = LinkState::Lost(reason.clone());
                let flight = slot.flight;
                let airborne = flight.airborne();
                if !airborne {
                    self.event(
                        EventLevel::Error,
                        EventKind::Disconnect,
                        Some(i),
                        format!("link lost ({reason})"),
                    );
                    return;
                }
                slot.flight = DroneFlight::Stopped;
                // Where it may still be, for the others: its last known position, grown by
                // how far it can drift until the firmware has it down.
                let p = slot
                    .position()
                    .unwrap_or([slot.hold_m[0], slot.hold_m[1], 0.5]);
                let v = slot
                    .state
                    .map_or([0.0; 2], |s| [s.velocity_mps[0], s.velocity_mps[1]]);
                let until = match flight {
                    DroneFlight::FirmwareLanding { until_s, .. } => Some(until_s),
                    _ => None,
                };
                let last_heard_s = slot.state_t_s.max(now_s - 10.0);
                let lost = LostDrone::new(
                    i,
                    p,
                    v,
                    slot.held_mps,
                    last_heard_s,
                    slot.last_setpoint_s.max(last_heard_s),
                    until,
                );
                self.lost.retain(|l| l.drone != i);
                self.lost.push(lost);
                let fs = &self.profile.failsafe;
                let end = lost.track_at(lost.down_at_s, fs);
                let text = format!(
                    "link lost in flight ({reason}); last seen at ({:.2}, {:.2}, {:.2}) m, held setpoint ({:+.2}, {:+.2}) m/s; {}; the others plan around it: an obstacle along its track to ({:.2}, {:.2}) m, radius {:.2} m, down by {:.1} s and kept where it may lie",
                    p[0],
                    p[1],
                    p[2],
                    lost.held_mps[0],
                    lost.held_mps[1],
                    if until.is_some() {
                        "the firmware's landing goes on"
                    } else {
                        "the firmware flies it on, the watchdog levels it out and stops it"
                    },
                    end.flown_on_m[0],
                    end.flown_on_m[1],
                    end.radius_m,
                    lost.down_at_s
                );
                self.event(EventLevel::Error, EventKind::Disconnect, Some(i), text);
            }
            DroneEvent::State(i, s) => {
                let slot = &mut self.slots[i];
                slot.state = Some(s);
                slot.state_t_s = now_s;
                slot.clock.observe(s.cf_time_ms, now_s);
                let name = slot.cfg.name.clone();
                let t = self.t_ns();
                let msg = DroneState {
                    timestamp: Time::from_ns(t),
                    cf_time_ms: s.cf_time_ms,
                    position_m: Vector3::from_array(s.position_m),
                    velocity_mps: Vector3::from_array(s.velocity_mps),
                    roll_rad: s.attitude_rad[0],
                    pitch_rad: s.attitude_rad[1],
                    yaw_rad: s.attitude_rad[2],
                };
                self.logbook.log(t, Record::State { drone: name, msg });
            }
            DroneEvent::Status(i, s) => {
                self.slots[i].status = Some(s);
                self.on_supervisor(i, s.supervisor_bits);
                self.check_thrust(i, now_s, s);
                self.on_battery(i, s.battery_v, s.battery_state, now_s);
                self.log_status(i);
            }
            DroneEvent::Console(i, line) => {
                let t = self.t_ns();
                let drone = self.slots[i].cfg.name.clone();
                self.logbook.log(
                    t,
                    Record::Console {
                        drone,
                        msg: crate::record::types::ConsoleLine {
                            timestamp: Time::from_ns(t),
                            text: line,
                        },
                    },
                );
            }
            DroneEvent::Ping(i, rtt) => {
                let p = &mut self.slots[i].pings;
                p.push_back(rtt);
                if p.len() > 10 {
                    p.pop_front();
                }
            }
            DroneEvent::Warning(i, text) => {
                self.event(EventLevel::Warning, EventKind::Info, Some(i), text);
            }
            DroneEvent::Info(i, text) => {
                self.event(EventLevel::Info, EventKind::Info, Some(i), text);
            }
            DroneEvent::PoseLost(i, lost) => {
                let slot = &mut self.slots[i];
                slot.pose_lost_since_s = match (lost, slot.pose_lost_since_s) {
                    (true, Some(t)) => Some(t),
                    // Mocap: not forwarded for `stale_ms` already, lost since then; a
                    // Lighthouse report is of now.
                    (true, None) => Some(match slot.cfg.positioning {
                        PositioningSystem::Mocap => {
                            now_s - f64::from(self.profile.positioning.mocap.stale_ms) * 1e-3
                        }
                        _ => now_s,
                    }),
                    (false, _) => None,
                };
            }
            DroneEvent::Mocap(i, pose) => {
                let t = self.t_ns();
                let drone = self.slots[i].cfg.name.clone();
                let msg = crate::record::types::MocapPose {
                    timestamp: Time::from_ns(t),
                    rigid_body: pose.rigid_body,
                    position_m: Vector3::from_array(pose.position_m),
                    orientation: pose
                        .quat_xyzw
                        .map(|[x, y, z, w]| crate::record::foxglove::Quaternion { x, y, z, w }),
                    age_s: pose.age_s,
                };
                self.logbook.log(t, Record::Mocap { drone, msg });
            }
            DroneEvent::Recovery(i, outcome) => {
                if matches!(outcome, RecoverOutcome::Recovered) {
                    self.reset_after_crash(i);
                }
                let (level, text) = match outcome {
                    RecoverOutcome::Recovered => (
                        EventLevel::Info,
                        "crash recovery done: no longer crashed".to_string(),
                    ),
                    RecoverOutcome::NotCrashed => {
                        (EventLevel::Info, "crash recovery: not crashed".to_string())
                    }
                    RecoverOutcome::Refused(why) => (
                        EventLevel::Warning,
                        format!("crash recovery refused: {why}"),
                    ),
                };
                self.event(level, EventKind::Preflight, Some(i), text);
            }
            DroneEvent::Preflight(i, report) => {
                for (severity, line) in report.lines() {
                    let level = match severity {
                        Severity::Block => EventLevel::Error,
                        Severity::Warn => EventLevel::Warning,
                        Severity::Note => EventLevel::Info,
                    };
                    self.event(level, EventKind::Preflight, Some(i), line);
                }
                self.slots[i].checks = report.summary;
                self.slots[i].needs_arming = report.verdict.needs_arming;
            }
            DroneEvent::Vars(i, cf_time_ms, vars) => {
                let t = self.t_ns();
                let drone = self.slots[i].cfg.name.clone();
                self.logbook.log(
                    t,
                    Record::Vars {
                        drone,
                        msg: crate::record::types::LogVariables {
                            timestamp: Time::from_ns(t),
                            cf_time_ms,
                            variables: vars
                                .into_iter()
                                .map(|(name, value)| crate::record::types::LogVariable {
                                    name,
                                    value,
                                })
                                .collect(),
                        },
                    },
                );
            }
        }
    }

    /// A drone finished preparing for take-off: arming (a drone without auto-arming) and,
    /// off-board, switching to rate mode.
    pub(super) async fn on_prepared(&mut self, i: usize, r: Result<(), String>, now_s: f64) {
        if self.slots[i].flight != DroneFlight::Preparing {
            return;
        }
        match r {
            Ok(()) if self.mode == FlightMode::Onboard => {
                // Armed (on-board flight needs no rate mode).
                self.event(
                    EventLevel::Info,
                    EventKind::Preflight,
                    Some(i),
                    "armed: the supervisor lets it fly",
                );
                self.begin_takeoff(i, now_s);
            }
            Ok(()) => {
                let Some(cf) = self.slots[i].link.as_ref().map(|l| l.cf.clone()) else {
                    return;
                };
                control::send_rpyt_zero(&cf).await;
                match OffboardLqr::new(&self.profile.vehicle, &self.profile.lqr) {
                    Ok(lqr) => {
                        self.slots[i].lqr = Some(lqr);
                        self.begin_takeoff(i, now_s);
                    }
                    Err(e) => {
                        self.slots[i].flight = DroneFlight::Idle;
                        self.event(
                            EventLevel::Error,
                            EventKind::Error,
                            Some(i),
                            format!("off-board LQR design failed: {e}"),
                        );
                    }
                }
            }
            Err(e) => {
                self.slots[i].flight = DroneFlight::Idle;
                self.event(
                    EventLevel::Error,
                    EventKind::Takeoff,
                    Some(i),
                    format!("stays on the floor: {e}"),
                );
            }
        }
    }

    /// Record drone `i`'s status (`/cfN/status`) from its latest status sample and flight.
    pub(super) fn log_status(&mut self, i: usize) {
        let slot = &self.slots[i];
        let Some(s) = slot.status else { return };
        let t = self.t_ns();
        let msg = DroneStatus {
            timestamp: Time::from_ns(t),
            battery_v: s.battery_v,
            battery_state: battery_name(s.battery_state).into(),
            supervisor_state: supervisor_name(s.supervisor_bits).into(),
            supervisor_bits: s.supervisor_bits,
            estimator_converged: slot.estimator == EstimatorView::Converged,
            flight_phase: slot.flight.name().into(),
            touchdown_speed_mps: slot.touchdown_speed_mps,
        };
        let drone = slot.cfg.name.clone();
        self.logbook.log(t, Record::Status { drone, msg });
    }

    /// A battery reading of drone `i`: warn, or land it when critical.
    fn on_battery(&mut self, i: usize, battery_v: f64, pm_state: i8, now_s: f64) {
        let fs = self.profile.failsafe.clone();
        let airborne = self.slots[i].flight.airborne();
        let Some(level) = self.slots[i]
            .battery
            .update(now_s, battery_v, pm_state, airborne, &fs)
        else {
            return;
        };
        let low_power = if pm_state == PM_LOW_POWER {
            "; the firmware reports low power"
        } else {
            ""
        };
        match level {
            BatteryLevel::Warning => self.event(
                EventLevel::Warning,
                EventKind::Failsafe,
                Some(i),
                format!(
                    "battery warning: {battery_v:.2} V under load (< {:.2} V){low_power}: land soon",
                    fs.battery_warning_v
                ),
            ),
            BatteryLevel::Critical => {
                self.event(
                    EventLevel::Error,
                    EventKind::Failsafe,
                    Some(i),
                    format!(
                        "battery CRITICAL: {battery_v:.2} V under load (critical {:.2} V){low_power}: landing",
                        fs.battery_critical_v
                    ),
                );
                self.begin_landing(i, now_s);
            }
            BatteryLevel::Ok => {}
        }
    }
}
