//! What the mission writes besides events: targets and setpoints as they are sent, the
//! separation monitor (20 Hz, `/separation` and its alarm events), the scene and transforms
//! (10 Hz, `/scene`, `/tf`) and the link statistics (1 Hz, `/cfN/link`).
//!
//! Units: m, m/s, packets/s; log times in ns since the Unix epoch.

use crate::record::types::{DroneState, LinkStats, Setpoint, Target};
use crate::record::{
    EventKind, Record,
    foxglove::{Time, Vector3},
    scene,
};

use super::fleet::TRAIL_LEN;
use super::runner::Mission;
use super::snapshot::{AlarmLevel, EventLevel};

impl Mission {
    /// Record drone `i`'s target (at flight height; `landing` targets are on the floor).
    pub(super) fn log_target(&mut self, i: usize, source: &str) {
        let t = self.t_ns();
        let slot = &self.slots[i];
        let z = if source == "land" {
            0.0
        } else {
            self.profile.flight.height_m
        };
        let msg = Target {
            timestamp: Time::from_ns(t),
            position_m: Vector3::new(slot.target_m[0], slot.target_m[1], z),
            yaw_rad: slot.cfg.start_yaw_rad,
            source: source.into(),
        };
        let drone = slot.cfg.name.clone();
        self.logbook.log(t, Record::Target { drone, msg });
    }

    pub(super) fn record_setpoint(
        &mut self,
        i: usize,
        command: crate::record::types::SetpointCommand,
    ) {
        let t = self.t_ns();
        let drone = self.slots[i].cfg.name.clone();
        self.logbook.log(
            t,
            Record::Setpoint {
                drone,
                msg: Setpoint {
                    timestamp: Time::from_ns(t),
                    command,
                },
            },
        );
    }

    /// The separation monitor on the fresh estimates, and the distance from them to the
    /// obstacles' predicted tracks. An estimate older than `stale_telemetry_s` no longer says
    /// where its drone is (it flies on its last setpoint or has braked): that drone is an
    /// obstacle, and the distance to it is measured to where it is predicted to be, the
    /// nearest point of its track (`core::failsafe::Track`, horizontal, without its radius) —
    /// the console's own figure for it, kept apart from the separation between estimates.
    pub(super) fn separation_tick(&mut self, now_s: f64) {
        let positions: Vec<Option<[f64; 3]>> = self
            .slots
            .iter()
            .map(|s| {
                s.active()
                    .then(|| s.fresh_state(now_s).map(|st| st.position_m))
                    .flatten()
            })
            .collect();
        let fs = self.profile.failsafe.clone();
        for o in self.obstacles(now_s) {
            let track = o.track_at(now_s, &fs);
            for (i, p) in positions.iter().enumerate() {
                let Some(p) = p else { continue };
                if i == o.drone || !self.slots[i].flight.airborne() {
                    continue;
                }
                let d = track.distance_m([p[0], p[1]]);
                if self.obstacle_min.is_none_or(|m| d < m.3) {
                    self.obstacle_min = Some((now_s, i, o.drone, d));
                }
            }
        }
        for (slot, p) in self.slots.iter_mut().zip(&positions) {
            if let Some(p) = p {
                slot.trail.push_back([p[0], p[1]]);
                if slot.trail.len() > TRAIL_LEN {
                    slot.trail.pop_front();
                }
            }
        }
        let change = self.separation.update(now_s, &positions);
        let t = self.t_ns();
        let named: Vec<(&str, [f64; 3])> = self
            .slots
            .iter()
            .zip(&positions)
            .filter_map(|(s, p)| p.map(|p| (s.cfg.name.as_str(), p)))
            .collect();
        if named.len() >= 2 {
            let sep = scene::separation(
                t,
                named,
                self.profile.flight.safety_radius_m,
                self.profile.flight.alarm_margin_m,
            );
            self.logbook.log(t, Record::Separation(sep));
        }
        if let Some(c) = change {
            let pair = c.pair.map(|(a, b, d)| {
                format!(
                    "{}–{} {:.3} m",
                    self.slots[a].cfg.name, self.slots[b].cfg.name, d
                )
            });
            let delta = self.profile.flight.safety_radius_m;
            let margin = self.profile.flight.alarm_margin_m;
            let pair = pair.unwrap_or_default();
            match c.to {
                AlarmLevel::Violation => self.event(
                    EventLevel::Error,
                    EventKind::Alarm,
                    None,
                    format!("SEPARATION VIOLATION {pair} < Δ {delta:.2} m"),
                ),
                AlarmLevel::Warning => self.event(
                    EventLevel::Warning,
                    EventKind::Alarm,
                    None,
                    format!("separation warning {pair} < Δ + {margin:.2} m"),
                ),
                AlarmLevel::Clear => {
                    self.event(EventLevel::Info, EventKind::Alarm, None, "separation clear")
                }
            }
        }
    }

    pub(super) fn scene_tick(&mut self, _now_s: f64) {
        let t = self.t_ns();
        let h = self.profile.flight.height_m;
        let drones: Vec<scene::SceneDrone> = self
            .slots
            .iter()
            .filter(|s| s.active())
            .filter_map(|s| {
                let p = s.position()?;
                Some(scene::SceneDrone {
                    name: s.cfg.name.clone(),
                    position_m: p,
                    target_m: s
                        .flight
                        .airborne()
                        .then_some([s.target_m[0], s.target_m[1], h]),
                    plan_m: s.plan_m.iter().map(|q| [q[0], q[1], h]).collect(),
                })
            })
            .collect();
        if drones.is_empty() {
            return;
        }
        let states: Vec<(String, DroneState)> = self
            .slots
            .iter()
            .filter(|s| s.active())
            .filter_map(|s| {
                let st = s.state?;
                Some((
                    s.cfg.name.clone(),
                    DroneState {
                        timestamp: Time::from_ns(t),
                        cf_time_ms: st.cf_time_ms,
                        position_m: Vector3::from_array(st.position_m),
                        velocity_mps: Vector3::from_array(st.velocity_mps),
                        roll_rad: st.attitude_rad[0],
                        pitch_rad: st.attitude_rad[1],
                        yaw_rad: st.attitude_rad[2],
                    },
                ))
            })
            .collect();
        let update = scene::update(&scene::SceneInput {
            t_ns: t,
            frame_id: "world".into(),
            delta_m: self.profile.flight.safety_radius_m,
            alarm_margin_m: self.profile.flight.alarm_margin_m,
            drones,
        });
        self.logbook.log(t, Record::Scene(update));
        let tf = scene::transforms(t, "world", states.iter().map(|(n, s)| (n.as_str(), s)));
        self.logbook.log(t, Record::Tf(tf));
    }

    pub(super) fn link_tick(&mut self, now_s: f64) {
        let t = self.t_ns();
        for i in 0..self.slots.len() {
            let Some(link) = &self.slots[i].link else {
                continue;
            };
            let (up, down) = link.probe.counters.packets();
            let radio = link.probe.radio_stats();
            let (t0, up0, down0) = self.slots[i].counters_at;
            let dt = (now_s - t0).max(1e-3);
            let pps = ((up - up0) as f64 / dt, (down - down0) as f64 / dt);
            let slot = &mut self.slots[i];
            slot.pps = pps;
            slot.counters_at = (now_s, up, down);
            let lost = slot.pings.iter().filter(|p| p.is_none()).count() as u64;
            slot.radio = radio;
            let r = slot.radio.as_ref();
            let msg = LinkStats {
                timestamp: Time::from_ns(t),
                ack_rate: slot.ack_rate().unwrap_or(f64::NAN),
                latency_ms: slot.latency_ms(),
                up_pps: pps.0,
                down_pps: pps.1,
                lost_total: lost,
                radio_ack_rate: r.map(|r| r.link_quality as f64),
                radio_retries: r.map(|r| r.avg_retries as f64),
                radio_tx_per_s: r.map(|r| r.radio_send_rate as f64),
                radio: crate::link::budget::RadioKey::of(&slot.cfg.uri).map(|k| k.tag()),
                rssi_dbm: r.and_then(|r| r.rssi).map(|v| v as f64),
            };
            let drone = slot.cfg.name.clone();
            self.logbook.log(t, Record::Link { drone, msg });
        }
        for (radio, msg) in super::radios::records(&self.slots, t) {
            self.logbook.log(t, Record::Link { drone: radio, msg });
        }
    }

    /// The radio budget before take-off: one event per radio, and a warning when the
    /// telemetry had to be slowed to fit.
    pub(super) fn radio_budget_events(&mut self, fit: &crate::link::budget::FitReport) {
        for (fits, line) in fit.lines() {
            let level = if fits {
                EventLevel::Info
            } else {
                EventLevel::Warning
            };
            self.event(level, EventKind::Info, None, line);
        }
        if fit.flown_period_ms != fit.asked_period_ms {
            self.event(
                EventLevel::Warning,
                EventKind::Info,
                None,
                format!(
                    "radio budget: telemetry flies at {} ms ({:.0} Hz) instead of the profile's {} ms",
                    fit.flown_period_ms,
                    1000.0 / fit.flown_period_ms as f64,
                    fit.asked_period_ms
                ),
            );
        }
    }
}
