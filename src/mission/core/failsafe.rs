//! The failsafe rules, as plain decisions over one drone's telemetry and mission time:
//!
//! - battery: warning and critical thresholds under load (`[failsafe] battery_*`, debounced),
//!   the firmware's `pm.state` low power counting as critical; critical lands the drone;
//! - stale telemetry: an estimate older than `stale_telemetry_s` is stale (the firmware holds
//!   the drone), one stale for `stale_land_s` is handed to the firmware's landing;
//! - geofence: a drone `geofence_slack_m` outside the arena (or above its ceiling) lands;
//! - obstacles ([`linked_obstacle`], [`LostDrone`]): a drone the others cannot plan with — its
//!   link lost in flight, its telemetry stale, or landing (no planner agent any more) — is an
//!   obstacle the planner keeps Δ + its radius from ([`Obstacle::plan_obstacle`]): a circle
//!   at its last known position, grown by how far it can drift since it was last heard
//!   ([`LostDrone::drift_m`]). A lost drone stays an obstacle after it is known down (locked
//!   by the watchdog and fallen, or its firmware landing over), as a static one where it may
//!   lie on the floor, to the end of the flight: nobody sees where it fell, and the others
//!   must not land on it. A stale drone is one again as soon as its telemetry is fresh;
//!   plans made before an obstacle was known are held ([`plan_predates`], [`plan_conflicts`]).
//!
//! The drift bound: the firmware flies the last setpoint it received until it is 500 ms old,
//! then levels out (x/y control off, roll = pitch = 0, z kept) and coasts, slowed only by
//! drag; at 2000 ms the watchdog cuts and locks the motors (`src/modules/src/supervisor.c`,
//! `COMMANDER_WDT_TIMEOUT_STABILIZE` / `COMMANDER_WDT_TIMEOUT_SHUTDOWN`, WarningLevelOut →
//! ExceptFreeFall → Locked in `supervisor_state_machine.c`) and it falls from its height h
//! in √(2h/g), keeping its horizontal speed. Its horizontal speed never exceeds the larger of
//! its last estimated speed and its commands: the mission sends the planner's command until
//! the drone is stale (`stale_telemetry_s` after it was last heard), then zero-velocity hold
//! setpoints, which brake it if they get through. So it is within
//! v·min(τ, stale_telemetry_s + 2 s + √(2h/g)) + `lost_level_out_m` of where it was last seen,
//! τ after it was last heard (the allowance covers the levelling transient). It is surely
//! down 2 s after the last setpoint the mission sent (any of them may have arrived) plus the
//! fall. `pm.state` 3 is low power (`src/hal/interface/pm.h`). Crazyswarm2's defaults of
//! 3.8 V / 3.7 V come from its `crazyflies.yaml` (`battery_voltage_warning`,
//! `battery_voltage_critical`).
//!
//! Units: V, m, m/s, s (mission time).

use crate::plan::PlanObstacle;
use crate::profile::{Arena, FailsafeConfig};

/// The firmware locks the motors of a drone that has heard no setpoint this long, s.
pub const WATCHDOG_LOCK_S: f64 = 2.0;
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

/// A drone whose link was lost in flight, as the others must see it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LostDrone {
    pub drone: usize,
    /// Last known position, m.
    pub position_m: [f64; 3],
    /// Horizontal speed it may keep: the larger of its last estimated speed and what it was
    /// last commanded, m/s.
    pub speed_mps: f64,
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
}

impl LostDrone {
    /// A drone lost in flight: last heard at `last_heard_s` at `position_m` with horizontal
    /// velocity `velocity_mps` and last commanded horizontal velocity `command_mps`; the
    /// mission's last setpoint to it went out at `last_setpoint_s`.
    /// `firmware_landing_until_s`: its firmware landing (if one was handed over) ends then.
    pub fn new(
        drone: usize,
        position_m: [f64; 3],
        velocity_mps: [f64; 2],
        command_mps: [f64; 2],
        last_heard_s: f64,
        last_setpoint_s: f64,
        firmware_landing_until_s: Option<f64>,
    ) -> Self {
        let speed = |v: [f64; 2]| v[0].hypot(v[1]);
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
            speed_mps: speed(velocity_mps).max(speed(command_mps)),
            last_heard_s,
            down_at_s,
            drift_for_s,
            fall_s,
        }
    }

    /// How long after it was last heard it may still move, s (module docs).
    pub fn drift_for_s(&self, cfg: &FailsafeConfig) -> f64 {
        self.drift_for_s
            .unwrap_or(cfg.stale_telemetry_s + WATCHDOG_LOCK_S + self.fall_s)
    }

    /// How far from its last known position it may be at `now_s`, m (module docs).
    pub fn drift_m(&self, now_s: f64, cfg: &FailsafeConfig) -> f64 {
        let flying_s = (now_s - self.last_heard_s).clamp(0.0, self.drift_for_s(cfg));
        self.speed_mps * flying_s + cfg.lost_level_out_m
    }

    /// When the others learnt that it cannot be planned with: it went stale, s.
    pub fn known_s(&self, cfg: &FailsafeConfig) -> f64 {
        self.last_heard_s + cfg.stale_telemetry_s
    }

    /// Still a possible obstacle at `now_s`.
    pub fn in_the_air(&self, now_s: f64) -> bool {
        now_s < self.down_at_s
    }
}

/// A place the others must keep away from: a drone that cannot be flown or seen (lost, or
/// its telemetry stale) at its last known position, growing with time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    pub drone: usize,
    pub centre_m: [f64; 2],
    /// Its drift model.
    pub drone_model: LostDrone,
}

impl Obstacle {
    pub fn of(lost: LostDrone) -> Self {
        Self {
            drone: lost.drone,
            centre_m: [lost.position_m[0], lost.position_m[1]],
            drone_model: lost,
        }
    }

    /// Radius of where it may be at `t_s`, m.
    pub fn radius_m(&self, t_s: f64, cfg: &FailsafeConfig) -> f64 {
        self.drone_model.drift_m(t_s, cfg)
    }

    /// The obstacle as the planner takes it: its centre and its radius at each step
    /// k = 0..=`horizon` of a plan whose p(0) is at `t0_s`, steps `period_s` apart.
    pub fn plan_obstacle(
        &self,
        t0_s: f64,
        period_s: f64,
        horizon: usize,
        cfg: &FailsafeConfig,
    ) -> PlanObstacle {
        PlanObstacle {
            centre_m: self.centre_m,
            radius_m: (0..=horizon)
                .map(|k| self.radius_m(t0_s + k as f64 * period_s, cfg))
                .collect(),
        }
    }
}

/// What the mission knows of one drone it still has a link to, for [`linked_obstacle`].
#[derive(Clone, Copy, Debug)]
pub struct LinkedDrone {
    pub drone: usize,
    pub airborne: bool,
    /// Its estimate is fresh (within `stale_telemetry_s`).
    pub fresh: bool,
    /// Landing on the host or on the firmware: no planner agent any more.
    pub landing: bool,
    /// Its last estimate: position m, horizontal velocity m/s, heard at s.
    pub position_m: [f64; 3],
    pub velocity_mps: [f64; 2],
    pub heard_s: f64,
    /// The last horizontal velocity it was commanded, m/s, and when the last setpoint went
    /// out, s.
    pub command_mps: [f64; 2],
    pub last_setpoint_s: f64,
}

/// The obstacle rule for a linked drone: airborne and unseen (stale: it drifts from where it
/// was last seen, at most as fast as its last speed or command) or landing (it descends
/// where it is: heard now, standing) → an obstacle for the others; else none (a planner
/// agent, or on the floor).
pub fn linked_obstacle(d: &LinkedDrone, now_s: f64) -> Option<LostDrone> {
    if !d.airborne || (d.fresh && !d.landing) {
        return None;
    }
    let (heard_s, command) = if d.fresh {
        (now_s, [0.0; 2])
    } else {
        (d.heard_s, d.command_mps)
    };
    let velocity = if d.fresh { [0.0; 2] } else { d.velocity_mps };
    Some(LostDrone::new(
        d.drone,
        d.position_m,
        velocity,
        command,
        heard_s,
        d.last_setpoint_s.max(heard_s),
        None,
    ))
}

/// In the blind moment (plans made before an obstacle was known are held): a drone within
/// `clearance_m` (Δ + planning margin) + an obstacle's reach now + [`EVADE_MARGIN_M`] flies
/// straight away from that obstacle's centre at `speed_mps` until the next plan, which plans
/// around it, arrives; braking in place (the hold) would let it coast on into where the
/// obstacle may be (the firmware's velocity loop needs a few tenths of a second to stop it).
/// The nearest such obstacle counts; None: hold where it is.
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
            let d = [position_m[0] - o.centre_m[0], position_m[1] - o.centre_m[1]];
            let r = d[0].hypot(d[1]);
            let near = clearance_m + o.radius_m(now_s, cfg) + EVADE_MARGIN_M;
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
        let c = obstacle.centre_m;
        (p[0] - c[0]).hypot(p[1] - c[1]) < clearance_m + obstacle.radius_m(t, cfg)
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
    fn a_lost_drone_grows_with_its_speed_until_the_watchdog_and_is_down_after_its_fall() {
        let c = cfg();
        // Heard at 10 s; setpoints went out until the link was declared lost at 11 s.
        let l = LostDrone::new(2, [0.0, 0.0, 0.5], [0.3, 0.4], [0.1, 0.0], 10.0, 11.0, None);
        assert_eq!(l.drone, 2);
        assert!(
            (l.speed_mps - 0.5).abs() < 1e-12,
            "the faster of estimate and command"
        );
        assert!((l.drift_m(10.0, &c) - c.lost_level_out_m).abs() < 1e-12);
        assert!((l.drift_m(11.0, &c) - (0.5 + c.lost_level_out_m)).abs() < 1e-12);
        let fall = (2.0 * 0.5 / G_MPS2).sqrt();
        // It moves until the stale limit + the watchdog's 2 s + the fall, then no more.
        let moving_s = c.stale_telemetry_s + WATCHDOG_LOCK_S + fall;
        assert!((l.drift_for_s(&c) - moving_s).abs() < 1e-12);
        let capped = 0.5 * moving_s + c.lost_level_out_m;
        assert!((l.drift_m(20.0, &c) - capped).abs() < 1e-12, "capped");
        assert!(l.drift_m(10.0 + moving_s - 0.1, &c) < capped);
        // Down 2 s after the last setpoint that may have reached it, plus the fall.
        assert!(l.in_the_air(11.0 + WATCHDOG_LOCK_S + fall - 1e-6));
        assert!(!l.in_the_air(11.0 + WATCHDOG_LOCK_S + fall));
        assert!((l.known_s(&c) - (10.0 + c.stale_telemetry_s)).abs() < 1e-12);
        // Commanded faster than it was seen moving: the command counts.
        let k = LostDrone::new(0, [0.0; 3], [0.0, 0.0], [0.0, -0.8], 0.0, 0.0, None);
        assert!((k.speed_mps - 0.8).abs() < 1e-12);
        // Lost during its firmware landing: down when that landing ends, drifting until then.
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
        assert!((f.drift_m(9.0, &c) - (0.1 * 1.5 + c.lost_level_out_m)).abs() < 1e-12);
    }

    #[test]
    fn in_the_blind_moment_only_drones_near_an_obstacle_fly_away_from_it() {
        let c = cfg();
        let l = LostDrone::new(0, [0.0, 0.0, 0.5], [0.3, 0.0], [0.0; 2], 10.0, 10.0, None);
        let o = [Obstacle::of(l)];
        // At 10.1 s the reach is 0.03 + 0.1 m: near within 0.36 + 0.13 + 0.1 m.
        let v = evade_velocity([0.3, 0.4], &o, 10.1, 0.36, 1.0, &c).unwrap();
        assert!(
            (v[0] - 0.6).abs() < 1e-12 && (v[1] - 0.8).abs() < 1e-12,
            "{v:?}"
        );
        assert!(evade_velocity([0.0, 0.6], &o, 10.1, 0.36, 1.0, &c).is_none());
        assert!(evade_velocity([0.0, 0.0], &o, 10.1, 0.36, 1.0, &c).is_none());
    }

    #[test]
    fn the_planner_gets_the_obstacle_growing_over_its_horizon() {
        let c = cfg();
        let l = LostDrone::new(0, [0.2, 0.1, 0.5], [0.3, 0.0], [0.0; 2], 10.0, 10.0, None);
        let o = Obstacle::of(l).plan_obstacle(10.5, 0.1, 10, &c);
        assert_eq!(o.centre_m, [0.2, 0.1]);
        assert_eq!(o.radius_m.len(), 11);
        assert!((o.radius_m[0] - (0.3 * 0.5 + c.lost_level_out_m)).abs() < 1e-12);
        assert!((o.radius_m[10] - (0.3 * 1.5 + c.lost_level_out_m)).abs() < 1e-12);
        assert!(o.radius_m.windows(2).all(|w| w[1] >= w[0]));
        // Long after: a static obstacle where it may lie.
        let late = Obstacle::of(l).plan_obstacle(60.0, 0.1, 10, &c);
        assert!(
            late.radius_m
                .iter()
                .all(|r| (r - late.radius_m[0]).abs() < 1e-12)
        );
        let most = l.speed_mps * l.drift_for_s(&c) + c.lost_level_out_m;
        assert!((late.radius_m[0] - most).abs() < 1e-12);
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
            command_mps: [0.4, 0.0],
            last_setpoint_s: 9.99,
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
        assert!((stale.speed_mps - 0.4).abs() < 1e-12, "its command counts");
        let landing = linked_obstacle(&LinkedDrone { landing: true, ..d }, 10.0).unwrap();
        assert_eq!(landing.speed_mps, 0.0);
        assert!((landing.drift_m(10.0, &c) - c.lost_level_out_m).abs() < 1e-12);
        // A plan asked for before the drone went stale may cross it; one asked after may not.
        let o = Obstacle::of(stale);
        let known = 9.95 + c.stale_telemetry_s;
        assert!(plan_predates(known + 0.05, 0.1, &o, &c));
        assert!(!plan_predates(known + 0.1, 0.1, &o, &c));
    }

    #[test]
    fn a_plan_into_the_lost_drones_reach_conflicts_and_one_beside_it_does_not() {
        let c = cfg();
        let lost = LostDrone::new(1, [0.0, 0.0, 0.5], [0.2, 0.0], [0.0; 2], 10.0, 10.0, None);
        let o = Obstacle::of(lost);
        assert_eq!(o.centre_m, [0.0, 0.0]);
        // Crossing the centre within the next second: conflict.
        let crossing: Vec<[f64; 2]> = (0..=10).map(|k| [-1.0 + 0.1 * k as f64, 0.0]).collect();
        assert!(plan_conflicts(
            &PlanPath {
                position_m: [-1.0, 0.0],
                plan_m: &crossing,
                plan_t0_s: 10.0,
                period_s: 0.1
            },
            10.0,
            &o,
            0.36,
            &c
        ));
        // Passing 1.5 m to the side: radius at most 0.2·(0.1 + 2 + 0.32) + 0.1 = 0.58 m,
        // clearance 0.36.
        let beside: Vec<[f64; 2]> = (0..=10).map(|k| [-1.0 + 0.1 * k as f64, 1.5]).collect();
        assert!(!plan_conflicts(
            &PlanPath {
                position_m: [-1.0, 1.5],
                plan_m: &beside,
                plan_t0_s: 10.0,
                period_s: 0.1
            },
            10.0,
            &o,
            0.36,
            &c
        ));
        // Standing 0.8 m away: fine now, inside once it may have drifted 0.4 m (t = 12 s).
        let here = [[0.8, 0.0]];
        assert!(!plan_conflicts(
            &PlanPath {
                position_m: [0.8, 0.0],
                plan_m: &here,
                plan_t0_s: 10.0,
                period_s: 0.1
            },
            10.0,
            &o,
            0.36,
            &c
        ));
        assert!(plan_conflicts(
            &PlanPath {
                position_m: [0.8, 0.0],
                plan_m: &here,
                plan_t0_s: 12.0,
                period_s: 0.1
            },
            12.0,
            &o,
            0.36,
            &c
        ));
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
