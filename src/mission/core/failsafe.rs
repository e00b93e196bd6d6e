//! The failsafe rules, as plain decisions over one drone's telemetry and mission time:
//!
//! - battery: warning and critical thresholds under load (`[failsafe] battery_*`, debounced),
//!   the firmware's `pm.state` low power counting as critical; critical lands the drone;
//! - stale telemetry: an estimate older than `stale_telemetry_s` is stale (the firmware holds
//!   the drone), one stale for `stale_land_s` is handed to the firmware's landing;
//! - geofence: a drone `geofence_slack_m` outside the arena (or above its ceiling) lands;
//! - lost positioning: a Lighthouse or motion-capture drone in flight without fixes for
//!   `positioning.lost_land_s` lands ([`positioning_lost`]): its Kalman estimate only
//!   predicts from the IMU and drifts away;
//! - obstacles ([`linked_obstacle`], [`LostDrone`]): a drone the others cannot plan with — its
//!   link lost in flight, its telemetry stale, or landing (no planner agent any more) — is an
//!   obstacle the planner keeps Δ + its radius from ([`Obstacle::plan_obstacles`]): not a
//!   circle at its frozen estimate, but where its firmware flies it ([`LostDrone::track_at`]).
//!   A lost drone stays an obstacle after it is known down (locked by the watchdog and
//!   fallen, or its firmware landing over), as a static one where it may lie on the floor, to
//!   the end of the flight: nobody sees where it fell, and the others must not land on it. A
//!   stale drone is one again as soon as its telemetry is fresh; plans made before an
//!   obstacle was known are held ([`plan_predates`], [`plan_conflicts`]).
//!
//! What the firmware does with a drone that hears nothing more (`src/modules/src/commander.c`,
//! `supervisor.c`, `supervisor_state_machine.c` of crazyflie-firmware): the commander keeps
//! handing the stabiliser the LAST setpoint it received (`commanderGetSetpoint` peeks the
//! queue); the supervisor, once that setpoint is older than `COMMANDER_WDT_TIMEOUT_STABILIZE`
//! (500 ms), levels it out (`supervisorOverrideSetpoint`: x/y control off, roll = pitch = 0,
//! yaw rate 0, z kept) and it coasts, slowed only by drag; older than
//! `COMMANDER_WDT_TIMEOUT_SHUTDOWN` (2000 ms) it cuts the motors and locks (WarningLevelOut →
//! ExceptFreeFall → Locked), and it falls from its height h in √(2h/g), keeping its
//! horizontal speed. On board the mission sends hover setpoints (`hoverDecoder` in
//! `crtp_commander_generic.c`: a velocity, x/y in velocity mode): the last one it sent while
//! the drone was seen is the velocity it holds. Until the drone is stale the mission sends it
//! the planner's command, then zero-velocity hold setpoints, and nobody knows which of those
//! arrived. So, τ after it was last heard at p with velocity v, held setpoint c, it is within
//! r(τ) of the segment from p + v·min(τ, stale + [`VELOCITY_RESPONSE_S`]) (the hold reached it:
//! braked) to p + c·τ (nothing did: flown on, levelled at 0.5 s, coasting; drag only slows it,
//! towards the braked end), with r(τ) = `lost_level_out_m` + |v − c|·min(τ,
//! [`VELOCITY_RESPONSE_S`]) (it was still turning from v to c) + ½·[`LEVEL_OUT_DRIFT_MPS2`]·
//! (τ − 0.5 s)² after the level-out (a levelled drone holds its own idea of level); τ runs to
//! stale + 2 s + √(2h/g) and the track stays there, where it may lie. It is surely down 2 s
//! after the last setpoint the mission sent (any of them may have arrived) plus the fall.
//! `pm.state` 3 is low power (`src/hal/interface/pm.h`). Crazyswarm2's defaults of 3.8 V /
//! 3.7 V come from its `crazyflies.yaml` (`battery_voltage_warning`,
//! `battery_voltage_critical`).
//!
//! Units: V, m, m/s, s (mission time).

use crate::plan::PlanObstacle;
use crate::profile::{Arena, FailsafeConfig};

/// The firmware levels out a drone that has heard no setpoint this long, s
/// (`COMMANDER_WDT_TIMEOUT_STABILIZE`, `supervisor.c`).
pub const WATCHDOG_LEVEL_OUT_S: f64 = 0.5;
/// The firmware locks the motors of a drone that has heard no setpoint this long, s
/// (`COMMANDER_WDT_TIMEOUT_SHUTDOWN`).
pub const WATCHDOG_LOCK_S: f64 = 2.0;
/// How long the firmware's velocity loop takes to bring a drone onto a new velocity setpoint,
/// s: braking from v on a zero-velocity setpoint it stops within v·this, and one at v told
/// c is within |v − c|·this of having flown c all along. An allowance, not a measurement (the
/// velocity PID's response at the firmware's default gains is a few tenths of a second); the
/// link-cut tests (`tests/fly_failsafe.rs`) check the truth against it.
pub const VELOCITY_RESPONSE_S: f64 = 0.4;
/// The horizontal acceleration a levelled-out drone may still have, m/s²: level is roll =
/// pitch = 0 of its own attitude estimate, which is taken to be within 1° of the truth
/// (g·sin 1°); it drifts ½·a·t² off its coasting line.
pub const LEVEL_OUT_DRIFT_MPS2: f64 = 0.17;
/// At most this many discs cover one obstacle's track for the planner.
pub const TRACK_DISCS_MAX: usize = 5;
/// Standard gravity, m/s².
const G_MPS2: f64 = 9.81;
/// `pm.state` low power.
pub const PM_LOW_POWER: i8 = 3;

/// How worried to be about a battery.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord)]
pub enum BatteryLevel {
    #[default]
    Ok,
    Warning,
    Critical,
}

/// One drone's battery watch: escalates (never de-escalates: a sagging battery recovers
/// when the load drops, which is no reason to trust it again).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BatteryWatch {
    below_warning_since_s: Option<f64>,
    below_critical_since_s: Option<f64>,
    pub level: BatteryLevel,
}

impl BatteryWatch {
    /// A status sample (`pm.vbat` V, `pm.state`) at `now_s`; only counted while airborne
    /// (the thresholds are under load). Returns the new level when it rises.
    pub fn update(
        &mut self,
        now_s: f64,
        battery_v: f64,
        pm_state: i8,
        airborne: bool,
        cfg: &FailsafeConfig,
    ) -> Option<BatteryLevel> {
        if !airborne || !battery_v.is_finite() {
            self.below_warning_since_s = None;
            self.below_critical_since_s = None;
            return None;
        }
        let held = |since: &mut Option<f64>, below: bool| {
            if below {
                let t0 = *since.get_or_insert(now_s);
                now_s - t0 >= cfg.battery_debounce_s
            } else {
                *since = None;
                false
            }
        };
        let warn = held(
            &mut self.below_warning_since_s,
            battery_v < cfg.battery_warning_v,
        );
        let crit = held(
            &mut self.below_critical_since_s,
            battery_v < cfg.battery_critical_v,
        );
        let now = if crit || pm_state == PM_LOW_POWER {
            BatteryLevel::Critical
        } else if warn {
            BatteryLevel::Warning
        } else {
            BatteryLevel::Ok
        };
        (now > self.level).then(|| {
            self.level = now;
            now
        })
    }
}

/// Telemetry freshness of a flying drone.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Freshness {
    #[default]
    Fresh,
    Stale,
    /// Stale for `stale_land_s`: land it on the firmware.
    StaleLand,
}

/// Freshness of an estimate `age_s` old.
pub fn freshness(age_s: f64, cfg: &FailsafeConfig) -> Freshness {
    if age_s >= cfg.stale_land_s {
        Freshness::StaleLand
    } else if age_s > cfg.stale_telemetry_s {
        Freshness::Stale
    } else {
        Freshness::Fresh
    }
}

/// One drone's stale-telemetry watch: reports each change of freshness once.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StaleWatch {
    pub state: Freshness,
}

impl StaleWatch {
    /// The estimate's age at this tick; returns the new freshness when it changed.
    pub fn update(&mut self, age_s: f64, cfg: &FailsafeConfig) -> Option<Freshness> {
        let f = freshness(age_s, cfg);
        (f != self.state).then(|| {
            self.state = f;
            f
        })
    }
}

/// True if `p` (m) is more than `slack_m` outside the arena's box or above its ceiling.
pub fn outside_geofence(p: [f64; 3], arena: &Arena, slack_m: f64) -> bool {
    p[0] < arena.x_m[0] - slack_m
        || p[0] > arena.x_m[1] + slack_m
        || p[1] < arena.y_m[0] - slack_m
        || p[1] > arena.y_m[1] + slack_m
        || p[2] > arena.z_max_m + slack_m
}

/// True if a drone whose absolute positioning has been lost since `lost_since_s` (mission
/// time; `None`: not lost) must land now: it has been lost `limit_s` or longer.
pub fn positioning_lost(lost_since_s: Option<f64>, now_s: f64, limit_s: f64) -> bool {
    lost_since_s.is_some_and(|t| now_s - t >= limit_s)
}

/// A drone whose link was lost in flight (or whose estimate is gone), as the others must see
/// it: its last estimate and the setpoint it may still be flying (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LostDrone {
    pub drone: usize,
    /// Last known position, m.
    pub position_m: [f64; 3],
    /// Its estimated horizontal velocity when last heard, m/s.
    pub velocity_mps: [f64; 2],
    /// The horizontal velocity it was last sent while it was seen: the setpoint its firmware
    /// keeps flying if nothing reached it afterwards, m/s.
    pub held_mps: [f64; 2],
    /// Mission time it was last heard from (its last state), s.
    pub last_heard_s: f64,
    /// From when it is known to be down (motors locked and fallen, or its firmware landing
    /// over), s.
    pub down_at_s: f64,
    /// How long after `last_heard_s` it may still move (module docs), s; `None`: the
    /// stale-telemetry limit + the watchdog's 2 s + the fall (taken from the config).
    drift_for_s: Option<f64>,
    /// Its fall from where it was last seen with the motors off, s.
    fall_s: f64,
    /// From when the planner has it as an obstacle, s; `None`: from when it went stale
    /// (`last_heard_s` + the stale-telemetry limit).
    known_from_s: Option<f64>,
}

impl LostDrone {
    /// A drone lost in flight: last heard at `last_heard_s` at `position_m` with horizontal
    /// velocity `velocity_mps`; `held_mps` the horizontal velocity it was last sent while it
    /// was seen; the mission's last setpoint to it (of any kind) went out at
    /// `last_setpoint_s`. `firmware_landing_until_s`: its firmware landing (if one was handed
    /// over) ends then.
    pub fn new(
        drone: usize,
        position_m: [f64; 3],
        velocity_mps: [f64; 2],
        held_mps: [f64; 2],
        last_heard_s: f64,
        last_setpoint_s: f64,
        firmware_landing_until_s: Option<f64>,
    ) -> Self {
        let fall_s = (2.0 * position_m[2].max(0.0) / G_MPS2).sqrt();
        // The watchdog locks the motors 2 s after the last setpoint it got; the drone then
        // falls. A firmware landing under way is not stopped by the watchdog (its setpoints
        // are on board): it ends when its trajectory does, and the drone moves only until
        // then.
        let (down_at_s, drift_for_s) = match firmware_landing_until_s {
            Some(t) => (t.max(last_heard_s), Some((t - last_heard_s).max(0.0))),
            None => (
                last_setpoint_s.max(last_heard_s) + WATCHDOG_LOCK_S + fall_s,
                None,
            ),
        };
        Self {
            drone,
            position_m,
            velocity_mps,
            held_mps,
            last_heard_s,
            down_at_s,
            drift_for_s,
            fall_s,
            known_from_s: None,
        }
    }

    /// The same drone, known to the planner as an obstacle from `t_s` (a drone that began
    /// landing then: heard all along, it is an obstacle from the moment it stopped being
    /// planned, not from a staleness it never had).
    pub fn known_from(self, t_s: f64) -> Self {
        Self {
            known_from_s: Some(t_s),
            ..self
        }
    }

    /// How long after it was last heard it may still move, s (module docs).
    pub fn drift_for_s(&self, cfg: &FailsafeConfig) -> f64 {
        self.drift_for_s
            .unwrap_or(cfg.stale_telemetry_s + WATCHDOG_LOCK_S + self.fall_s)
    }

    /// Where it may be at `now_s` (module docs): the track from where it stops if the
    /// mission's hold setpoints reach it to where it flies on its held setpoint, and how far
    /// off that track it may be.
    pub fn track_at(&self, now_s: f64, cfg: &FailsafeConfig) -> Track {
        let tau = (now_s - self.last_heard_s).clamp(0.0, self.drift_for_s(cfg));
        let p = [self.position_m[0], self.position_m[1]];
        let (v, c) = (self.velocity_mps, self.held_mps);
        let braking_s = tau.min(cfg.stale_telemetry_s + VELOCITY_RESPONSE_S);
        let levelled_s = (tau - WATCHDOG_LEVEL_OUT_S).max(0.0);
        let mismatch = (v[0] - c[0]).hypot(v[1] - c[1]);
        Track {
            braked_m: [p[0] + v[0] * braking_s, p[1] + v[1] * braking_s],
            flown_on_m: [p[0] + c[0] * tau, p[1] + c[1] * tau],
            radius_m: cfg.lost_level_out_m
                + mismatch * tau.min(VELOCITY_RESPONSE_S)
                + 0.5 * LEVEL_OUT_DRIFT_MPS2 * levelled_s * levelled_s,
        }
    }

    /// The farthest it may be from its last known position at `now_s`, m.
    pub fn reach_m(&self, now_s: f64, cfg: &FailsafeConfig) -> f64 {
        let t = self.track_at(now_s, cfg);
        let p = [self.position_m[0], self.position_m[1]];
        let far = |q: [f64; 2]| (q[0] - p[0]).hypot(q[1] - p[1]);
        far(t.braked_m).max(far(t.flown_on_m)) + t.radius_m
    }

    /// When the others learnt that it cannot be planned with: it went stale, s.
    pub fn known_s(&self, cfg: &FailsafeConfig) -> f64 {
        self.known_from_s
            .unwrap_or(self.last_heard_s + cfg.stale_telemetry_s)
    }

    /// Still a possible obstacle at `now_s`.
    pub fn in_the_air(&self, now_s: f64) -> bool {
        now_s < self.down_at_s
    }
}

/// Where a lost or unseen drone may be at one instant: within `radius_m` of the segment from
/// `braked_m` (the mission's hold setpoints reached it and it stopped) to `flown_on_m` (none
/// did, and it flies on its held setpoint); anything in between — setpoints that got through
/// late, drag slowing it after the level-out — lies on that segment. Horizontal, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Track {
    pub braked_m: [f64; 2],
    pub flown_on_m: [f64; 2],
    pub radius_m: f64,
}

impl Track {
    /// Length of the segment, m.
    pub fn length_m(&self) -> f64 {
        (self.flown_on_m[0] - self.braked_m[0]).hypot(self.flown_on_m[1] - self.braked_m[1])
    }

    /// The point of the segment nearest to `p`, m.
    pub fn nearest_m(&self, p: [f64; 2]) -> [f64; 2] {
        let (a, b) = (self.braked_m, self.flown_on_m);
        let ab = [b[0] - a[0], b[1] - a[1]];
        let l2 = ab[0] * ab[0] + ab[1] * ab[1];
        let f = if l2 > 1e-18 {
            (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        [a[0] + f * ab[0], a[1] + f * ab[1]]
    }

    /// Distance from `p` to the segment (the predicted position nearest to it), m.
    pub fn distance_m(&self, p: [f64; 2]) -> f64 {
        let q = self.nearest_m(p);
        (p[0] - q[0]).hypot(p[1] - q[1])
    }

    /// The point `f` ∈ [0, 1] of the way from `braked_m` to `flown_on_m`, m.
    fn at(&self, f: f64) -> [f64; 2] {
        let (a, b) = (self.braked_m, self.flown_on_m);
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
    }
}

/// A place the others must keep away from: a drone that cannot be flown or seen (lost, its
/// telemetry stale, or landing) where it may be, moving and growing with time
/// ([`LostDrone::track_at`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    pub drone: usize,
    /// Its drift model.
    pub drone_model: LostDrone,
}

impl Obstacle {
    pub fn of(lost: LostDrone) -> Self {
        Self {
            drone: lost.drone,
            drone_model: lost,
        }
    }

    /// Where it may be at `t_s`.
    pub fn track_at(&self, t_s: f64, cfg: &FailsafeConfig) -> Track {
        self.drone_model.track_at(t_s, cfg)
    }

    /// The obstacle as the planner takes it, at each step k = 0..=`horizon` of a plan whose
    /// p(0) is at `t0_s`, steps `period_s` apart: discs along its track (at most
    /// [`TRACK_DISCS_MAX`], spaced s apart; each of radius √(r² + (s/2)²), so together they
    /// cover every point within r of the track).
    pub fn plan_obstacles(
        &self,
        t0_s: f64,
        period_s: f64,
        horizon: usize,
        cfg: &FailsafeConfig,
    ) -> Vec<PlanObstacle> {
        let tracks: Vec<Track> = (0..=horizon)
            .map(|k| self.track_at(t0_s + k as f64 * period_s, cfg))
            .collect();
        let longest = tracks.iter().map(Track::length_m).fold(0.0, f64::max);
        let thinnest = tracks
            .iter()
            .map(|t| t.radius_m)
            .fold(f64::INFINITY, f64::min)
            .max(0.02);
        let n = if longest <= 1e-3 {
            1
        } else {
            ((longest / thinnest).ceil() as usize + 1).clamp(2, TRACK_DISCS_MAX)
        };
        (0..n)
            .map(|j| {
                let f = if n == 1 {
                    0.0
                } else {
                    j as f64 / (n - 1) as f64
                };
                PlanObstacle {
                    centre_m: tracks.iter().map(|t| t.at(f)).collect(),
                    radius_m: tracks
                        .iter()
                        .map(|t| {
                            if n == 1 {
                                t.radius_m + t.length_m()
                            } else {
                                let half = 0.5 * t.length_m() / (n - 1) as f64;
                                t.radius_m.hypot(half)
                            }
                        })
                        .collect(),
                }
            })
            .collect()
    }
}

/// What the mission knows of one drone it still has a link to, for [`linked_obstacle`].
#[derive(Clone, Copy, Debug)]
pub struct LinkedDrone {
    pub drone: usize,
    pub airborne: bool,
    /// Its estimate is fresh (within `stale_telemetry_s`).
    pub fresh: bool,
    /// Landing on the host or on the firmware: no planner agent any more …
    pub landing: bool,
    /// … since then, s (mission time; read only when `landing`).
    pub landing_since_s: f64,
    /// Its last estimate: position m, horizontal velocity m/s, heard at s.
    pub position_m: [f64; 3],
    pub velocity_mps: [f64; 2],
    pub heard_s: f64,
    /// The last horizontal velocity it was sent while its estimate was fresh, m/s, and when
    /// the last setpoint (of any kind) went out, s.
    pub held_mps: [f64; 2],
    pub last_setpoint_s: f64,
}

/// The obstacle rule for a linked drone: airborne and unseen (stale: it may fly on its held
/// setpoint from where it was last seen, or have stopped) or landing (it descends where it
/// is: heard now, standing) → an obstacle for the others; else none (a planner agent, or on
/// the floor).
pub fn linked_obstacle(d: &LinkedDrone, now_s: f64) -> Option<LostDrone> {
    if !d.airborne || (d.fresh && !d.landing) {
        return None;
    }
    let (heard_s, velocity, held) = if d.fresh {
        (now_s, [0.0; 2], [0.0; 2])
    } else {
        (d.heard_s, d.velocity_mps, d.held_mps)
    };
    let o = LostDrone::new(
        d.drone,
        d.position_m,
        velocity,
        held,
        heard_s,
        d.last_setpoint_s.max(heard_s),
        None,
    );
    // Seen and landing: an obstacle since it stopped being planned. Unseen: since it went
    // stale (its last estimate + the limit), whatever it was doing.
    Some(if d.fresh {
        o.known_from(d.landing_since_s)
    } else {
        o
    })
}

/// In the blind moment (plans made before an obstacle was known are held): a drone within
/// `clearance_m` (Δ + planning margin) + an obstacle's radius + [`EVADE_MARGIN_M`] of its
/// track now flies straight away from the track's nearest point at `speed_mps` until the
/// next plan, which plans around it, arrives; braking in place (the hold) would let it coast
/// on into where the obstacle may be (the firmware's velocity loop needs a few tenths of a
/// second to stop it). The nearest such obstacle counts; None: hold where it is.
pub fn evade_velocity(
    position_m: [f64; 2],
    obstacles: &[Obstacle],
    now_s: f64,
    clearance_m: f64,
    speed_mps: f64,
    cfg: &FailsafeConfig,
) -> Option<[f64; 2]> {
    obstacles
        .iter()
        .filter_map(|o| {
            let t = o.track_at(now_s, cfg);
            let q = t.nearest_m(position_m);
            let d = [position_m[0] - q[0], position_m[1] - q[1]];
            let r = d[0].hypot(d[1]);
            let near = clearance_m + t.radius_m + EVADE_MARGIN_M;
            (r < near && r > 1e-6).then_some((r, [d[0] / r * speed_mps, d[1] / r * speed_mps]))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, v)| v)
}

/// How far beyond an obstacle's clearance a drone still evades it in the blind moment, m.
pub const EVADE_MARGIN_M: f64 = 0.1;

/// True if a plan whose p(0) is at `plan_t0_s` was asked for before `obstacle` was known —
/// it was requested `period_s` before p(0) (delay compensation) — so that it may cross it.
pub fn plan_predates(
    plan_t0_s: f64,
    period_s: f64,
    obstacle: &Obstacle,
    cfg: &FailsafeConfig,
) -> bool {
    plan_t0_s - period_s < obstacle.drone_model.known_s(cfg) - 1e-9
}

/// Where a flying drone is and what it is about to fly.
#[derive(Clone, Copy, Debug)]
pub struct PlanPath<'a> {
    pub position_m: [f64; 2],
    /// The plan's positions, p(0) at `plan_t0_s`, one per `period_s`, m.
    pub plan_m: &'a [[f64; 2]],
    pub plan_t0_s: f64,
    pub period_s: f64,
}

/// True if the drone on `path` comes within `clearance_m` (Δ + planning margin) of where
/// `obstacle` may be at that time, from `now_s` on: it must hold instead of flying on.
pub fn plan_conflicts(
    path: &PlanPath,
    now_s: f64,
    obstacle: &Obstacle,
    clearance_m: f64,
    cfg: &FailsafeConfig,
) -> bool {
    let PlanPath {
        position_m,
        plan_m,
        plan_t0_s,
        period_s,
    } = *path;
    let near = |p: [f64; 2], t: f64| {
        let track = obstacle.track_at(t, cfg);
        track.distance_m(p) < clearance_m + track.radius_m
    };
    if near(position_m, now_s) {
        return true;
    }
    plan_m.iter().enumerate().any(|(k, p)| {
        let t = plan_t0_s + k as f64 * period_s;
        t >= now_s - period_s && near(*p, t.max(now_s))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> FailsafeConfig {
        FailsafeConfig::default()
    }

    #[test]
    fn battery_warns_then_goes_critical_after_the_debounce_and_never_back() {
        let c = cfg();
        let mut w = BatteryWatch::default();
        assert_eq!(w.update(0.0, 3.75, 0, true, &c), None, "not yet held");
        assert_eq!(w.update(0.5, 3.75, 0, true, &c), None);
        assert_eq!(
            w.update(1.0, 3.75, 0, true, &c),
            Some(BatteryLevel::Warning)
        );
        assert_eq!(w.update(1.1, 3.75, 0, true, &c), None, "reported once");
        assert_eq!(w.update(1.2, 3.65, 0, true, &c), None);
        assert_eq!(
            w.update(2.2, 3.65, 0, true, &c),
            Some(BatteryLevel::Critical)
        );
        assert_eq!(w.update(3.0, 4.1, 0, true, &c), None, "no recovery");
        assert_eq!(w.level, BatteryLevel::Critical);
    }

    #[test]
    fn battery_short_sags_and_the_floor_do_not_count_but_low_power_does() {
        let c = cfg();
        let mut w = BatteryWatch::default();
        for k in 0..50 {
            // 0.5 s dips below critical, every second: never held for the debounce.
            let t = k as f64 * 0.1;
            let v = if (k / 5) % 2 == 0 { 3.6 } else { 3.9 };
            assert_eq!(w.update(t, v, 0, true, &c), None, "t {t}");
        }
        let mut floor = BatteryWatch::default();
        assert_eq!(floor.update(0.0, 3.5, 0, false, &c), None);
        assert_eq!(floor.update(5.0, 3.5, 0, false, &c), None, "on the floor");
        assert_eq!(floor.update(5.0, f64::NAN, 0, true, &c), None);
        let mut low = BatteryWatch::default();
        assert_eq!(
            low.update(0.0, 3.9, PM_LOW_POWER, true, &c),
            Some(BatteryLevel::Critical)
        );
    }

    #[test]
    fn freshness_escalates_and_reports_each_change_once() {
        let c = cfg();
        let mut s = StaleWatch::default();
        assert_eq!(s.update(0.01, &c), None);
        assert_eq!(
            s.update(c.stale_telemetry_s + 0.01, &c),
            Some(Freshness::Stale)
        );
        assert_eq!(s.update(c.stale_telemetry_s + 0.2, &c), None);
        assert_eq!(s.update(c.stale_land_s, &c), Some(Freshness::StaleLand));
        assert_eq!(s.update(0.0, &c), Some(Freshness::Fresh));
    }

    #[test]
    fn lost_positioning_lands_only_after_its_limit() {
        assert!(!positioning_lost(None, 100.0, 1.0), "never lost");
        assert!(!positioning_lost(Some(10.0), 10.99, 1.0));
        assert!(positioning_lost(Some(10.0), 11.0, 1.0));
        assert!(positioning_lost(Some(10.0), 30.0, 1.0));
    }

    #[test]
    fn geofence_has_slack_and_a_ceiling() {
        let a = Arena {
            x_m: [-1.0, 1.0],
            y_m: [-1.0, 1.0],
            z_max_m: 2.0,
        };
        assert!(!outside_geofence([1.2, 0.0, 0.5], &a, 0.3));
        assert!(outside_geofence([1.31, 0.0, 0.5], &a, 0.3));
        assert!(outside_geofence([0.0, -1.31, 0.5], &a, 0.3));
        assert!(outside_geofence([0.0, 0.0, 2.31], &a, 0.3));
        assert!(!outside_geofence([-1.3, 1.3, 2.3], &a, 0.3));
    }

    #[test]
    fn a_lost_drone_flies_on_its_held_setpoint_or_brakes_and_is_down_after_its_fall() {
        let c = cfg();
        // Heard at 10 s at the origin, moving +x at 0.4 m/s, last sent +x 0.4 m/s; setpoints
        // went out until the link was declared lost at 11 s.
        let l = LostDrone::new(2, [0.0, 0.0, 0.5], [0.4, 0.0], [0.4, 0.0], 10.0, 11.0, None);
        assert_eq!(l.drone, 2);
        let t0 = l.track_at(10.0, &c);
        assert_eq!(t0.braked_m, [0.0, 0.0]);
        assert_eq!(t0.flown_on_m, [0.0, 0.0]);
        assert!((t0.radius_m - c.lost_level_out_m).abs() < 1e-12);
        // 1 s later: flown on 0.4 m along +x, or braked after the stale limit and the
        // velocity loop's response; levelled for 0.5 s.
        let t1 = l.track_at(11.0, &c);
        assert!((t1.flown_on_m[0] - 0.4).abs() < 1e-12 && t1.flown_on_m[1] == 0.0);
        let braked = 0.4 * (c.stale_telemetry_s + VELOCITY_RESPONSE_S);
        assert!((t1.braked_m[0] - braked).abs() < 1e-12);
        let r1 = c.lost_level_out_m + 0.5 * LEVEL_OUT_DRIFT_MPS2 * 0.25;
        assert!((t1.radius_m - r1).abs() < 1e-12, "{}", t1.radius_m);
        // Not where it was last seen: a point 0.45 m ahead of its last estimate, on its way,
        // is within the track's reach; one 0.45 m behind it is not.
        assert!(t1.distance_m([0.45, 0.0]) < t1.radius_m);
        assert!(t1.distance_m([-0.45, 0.0]) > t1.radius_m + 0.2);
        // It moves until the stale limit + the watchdog's 2 s + the fall, then no more.
        let fall = (2.0 * 0.5 / G_MPS2).sqrt();
        let moving_s = c.stale_telemetry_s + WATCHDOG_LOCK_S + fall;
        assert!((l.drift_for_s(&c) - moving_s).abs() < 1e-12);
        let end = l.track_at(10.0 + moving_s, &c);
        assert_eq!(l.track_at(60.0, &c), end, "where it may lie");
        assert!((end.flown_on_m[0] - 0.4 * moving_s).abs() < 1e-12);
        assert!((l.reach_m(60.0, &c) - (0.4 * moving_s + end.radius_m)).abs() < 1e-12);
        // Down 2 s after the last setpoint that may have reached it, plus the fall.
        assert!(l.in_the_air(11.0 + WATCHDOG_LOCK_S + fall - 1e-6));
        assert!(!l.in_the_air(11.0 + WATCHDOG_LOCK_S + fall));
        assert!((l.known_s(&c) - (10.0 + c.stale_telemetry_s)).abs() < 1e-12);
        // Told to turn (held −y while still moving +x): it was still turning, the radius says
        // by how much.
        let k = LostDrone::new(0, [0.0; 3], [0.3, 0.0], [0.0, -0.4], 0.0, 0.0, None);
        let tk = k.track_at(1.0, &c);
        assert!((tk.flown_on_m[1] + 0.4).abs() < 1e-12);
        assert!(tk.radius_m >= c.lost_level_out_m + 0.5 * VELOCITY_RESPONSE_S - 1e-12);
        // Lost during its firmware landing: down when that landing ends, moving until then.
        let f = LostDrone::new(
            1,
            [0.0, 0.0, 0.3],
            [0.1, 0.0],
            [0.0; 2],
            5.0,
            5.0,
            Some(6.5),
        );
        assert!(f.in_the_air(6.4) && !f.in_the_air(6.5));
        assert!((f.drift_for_s(&c) - 1.5).abs() < 1e-12);
        assert_eq!(f.track_at(9.0, &c), f.track_at(6.5, &c));
    }

    #[test]
    fn track_distance_is_to_the_nearest_point_of_the_segment() {
        let t = Track {
            braked_m: [0.0, 0.0],
            flown_on_m: [1.0, 0.0],
            radius_m: 0.1,
        };
        assert!((t.length_m() - 1.0).abs() < 1e-12);
        assert!((t.distance_m([0.5, 0.3]) - 0.3).abs() < 1e-12);
        assert!((t.distance_m([-0.3, 0.4]) - 0.5).abs() < 1e-12);
        assert!((t.distance_m([1.3, -0.4]) - 0.5).abs() < 1e-12);
        let dot = Track {
            braked_m: [1.0, 1.0],
            flown_on_m: [1.0, 1.0],
            radius_m: 0.1,
        };
        assert!((dot.distance_m([1.0, 2.0]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn in_the_blind_moment_only_drones_near_an_obstacle_fly_away_from_its_track() {
        let c = cfg();
        let l = LostDrone::new(0, [0.0, 0.0, 0.5], [0.3, 0.0], [0.3, 0.0], 10.0, 10.0, None);
        let o = [Obstacle::of(l)];
        // At 10.1 s the track runs from x = 0.03 (braked so far) to x = 0.03 (flown on), radius
        // 0.1 m: near within 0.36 + 0.1 + 0.1 m.
        let v = evade_velocity([0.33, 0.4], &o, 10.1, 0.36, 1.0, &c).unwrap();
        assert!(
            (v[0] - 0.6).abs() < 1e-9 && (v[1] - 0.8).abs() < 1e-9,
            "{v:?}"
        );
        assert!(evade_velocity([0.03, 0.6], &o, 10.1, 0.36, 1.0, &c).is_none());
        // Beside the track later on: away from its nearest point, sideways.
        let v = evade_velocity([0.2, 0.4], &o, 11.0, 0.36, 1.0, &c).unwrap();
        assert!(v[0].abs() < 1e-9 && (v[1] - 1.0).abs() < 1e-9, "{v:?}");
    }

    #[test]
    fn the_planner_gets_discs_covering_the_track_over_its_horizon() {
        let c = cfg();
        let l = LostDrone::new(0, [0.2, 0.1, 0.5], [0.3, 0.0], [0.3, 0.0], 10.0, 10.0, None);
        let o = Obstacle::of(l);
        let discs = o.plan_obstacles(10.5, 0.1, 10, &c);
        assert!(
            (2..=TRACK_DISCS_MAX).contains(&discs.len()),
            "{}",
            discs.len()
        );
        for d in &discs {
            assert_eq!(d.centre_m.len(), 11);
            assert_eq!(d.radius_m.len(), 11);
        }
        // Every point within r(k) of the track at step k is inside one of the discs; the
        // discs' centres move with the track.
        for k in 0..=10 {
            let t = o.track_at(10.5 + 0.1 * k as f64, &c);
            for f in 0..=20 {
                let a = t.at(f as f64 / 20.0);
                for side in [-1.0, 1.0] {
                    let q = [a[0], a[1] + side * t.radius_m];
                    let inside = discs.iter().any(|d| {
                        let cc = d.centre_m[k];
                        (q[0] - cc[0]).hypot(q[1] - cc[1]) <= d.radius_m[k] + 1e-9
                    });
                    assert!(inside, "step {k}, point {q:?}");
                }
            }
        }
        assert!(discs.last().unwrap().centre_m[10][0] > discs.last().unwrap().centre_m[0][0]);
        // Long after: static discs where it may lie.
        let late = o.plan_obstacles(60.0, 0.1, 10, &c);
        for d in &late {
            assert!(d.centre_m.iter().all(|p| *p == d.centre_m[0]));
            assert!(d.radius_m.iter().all(|r| (r - d.radius_m[0]).abs() < 1e-12));
        }
        // A landing drone (standing, heard now): one disc of the base radius.
        let standing = LostDrone::new(1, [1.0, 1.0, 0.3], [0.0; 2], [0.0; 2], 10.0, 10.0, None);
        let one = Obstacle::of(standing).plan_obstacles(10.0, 0.1, 4, &c);
        assert_eq!(one.len(), 1);
        assert!((one[0].radius_m[0] - c.lost_level_out_m).abs() < 1e-12);
    }

    #[test]
    fn linked_drones_are_obstacles_when_unseen_or_landing_and_plans_before_them_are_held() {
        let c = cfg();
        let d = LinkedDrone {
            drone: 1,
            airborne: true,
            fresh: true,
            landing: false,
            position_m: [0.5, 0.0, 0.5],
            velocity_mps: [0.2, 0.0],
            heard_s: 9.95,
            held_mps: [0.4, 0.0],
            last_setpoint_s: 9.99,
            landing_since_s: 9.8,
        };
        assert!(linked_obstacle(&d, 10.0).is_none(), "a planner agent");
        assert!(
            linked_obstacle(
                &LinkedDrone {
                    airborne: false,
                    fresh: false,
                    ..d
                },
                10.0
            )
            .is_none(),
            "on the floor"
        );
        let stale = linked_obstacle(&LinkedDrone { fresh: false, ..d }, 10.3).unwrap();
        assert_eq!(stale.last_heard_s, 9.95);
        assert_eq!(stale.held_mps, [0.4, 0.0], "its held setpoint counts");
        let landing = linked_obstacle(&LinkedDrone { landing: true, ..d }, 10.0).unwrap();
        assert_eq!(landing.held_mps, [0.0; 2]);
        assert!((landing.reach_m(10.0, &c) - c.lost_level_out_m).abs() < 1e-12);
        // A landing drone is an obstacle since its landing began (9.8 s): a plan asked for
        // after that knew it (the planner had it as an obstacle), one asked before did not —
        // however recently it was heard.
        let o = Obstacle::of(landing);
        assert!(plan_predates(9.85, 0.1, &o, &c));
        assert!(!plan_predates(9.95, 0.1, &o, &c));
        // Landing but unseen: from when it went stale, as any unseen drone.
        let unseen = linked_obstacle(
            &LinkedDrone {
                landing: true,
                fresh: false,
                ..d
            },
            10.3,
        )
        .unwrap();
        assert!((unseen.known_s(&c) - (9.95 + c.stale_telemetry_s)).abs() < 1e-12);
        // A plan asked for before the drone went stale may cross it; one asked after may not.
        let o = Obstacle::of(stale);
        let known = 9.95 + c.stale_telemetry_s;
        assert!(plan_predates(known + 0.05, 0.1, &o, &c));
        assert!(!plan_predates(known + 0.1, 0.1, &o, &c));
    }

    #[test]
    fn a_plan_into_the_lost_drones_track_conflicts_and_one_beside_it_does_not() {
        let c = cfg();
        let lost = LostDrone::new(1, [0.0, 0.0, 0.5], [0.2, 0.0], [0.2, 0.0], 10.0, 10.0, None);
        let o = Obstacle::of(lost);
        let path = |p: [f64; 2], plan: &[[f64; 2]], t0: f64| {
            plan_conflicts(
                &PlanPath {
                    position_m: p,
                    plan_m: plan,
                    plan_t0_s: t0,
                    period_s: 0.1,
                },
                t0,
                &o,
                0.36,
                &c,
            )
        };
        // Crossing its track within the next second: conflict.
        let crossing: Vec<[f64; 2]> = (0..=10).map(|k| [0.1, -1.0 + 0.1 * k as f64]).collect();
        assert!(path([0.1, -1.0], &crossing, 10.0));
        // Passing 1.2 m to the side: the track is at most 0.2·2.42 m long, r ≤ 0.1 +
        // ½·0.17·1.92² ≈ 0.41 m, clearance 0.36.
        let beside: Vec<[f64; 2]> = (0..=10).map(|k| [-1.0 + 0.1 * k as f64, 1.2]).collect();
        assert!(!path([-1.0, 1.2], &beside, 10.0));
        // Standing 0.8 m ahead of it: fine now, inside once it may have flown on (t = 12 s).
        let here = [[0.8, 0.0]];
        assert!(!path([0.8, 0.0], &here, 10.0));
        assert!(path([0.8, 0.0], &here, 12.0));
        // Standing 0.8 m behind where it was seen: it flies away from there, never a conflict.
        let behind = [[-0.8, 0.0]];
        assert!(!path([-0.8, 0.0], &behind, 12.0));
        // Plan steps already in the past do not count.
        let old = [[0.0, 0.0], [2.0, 2.0]];
        assert!(!plan_conflicts(
            &PlanPath {
                position_m: [2.0, 2.0],
                plan_m: &old,
                plan_t0_s: 0.0,
                period_s: 0.1
            },
            10.0,
            &o,
            0.36,
            &c
        ));
    }
}
