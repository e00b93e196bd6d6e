//! The failsafe rules, as plain decisions over one drone's telemetry and mission time:
//!
//! - battery: warning and critical thresholds under load (`[failsafe] battery_*`, debounced),
//!   the firmware's `pm.state` low power counting as critical; critical lands the drone;
//! - stale telemetry: an estimate older than `stale_telemetry_s` is stale (the firmware holds
//!   the drone), one stale for `stale_land_s` is handed to the firmware's landing;
//! - geofence: a drone `geofence_slack_m` outside the arena (or above its ceiling) lands;
//! - lost link: the drone is an obstacle at its last known position, grown by how far it can
//!   drift — its last speed × the time since it was last heard (capped where the firmware's
//!   watchdog locks its motors) plus the level-out allowance — until it is known to be down.
//!
//! Firmware facts: the commander watchdog levels a drone out 500 ms after its last setpoint
//! and cuts and locks its motors after 2000 ms (`src/modules/src/supervisor.c`,
//! `COMMANDER_WDT_TIMEOUT_STABILIZE` / `COMMANDER_WDT_TIMEOUT_SHUTDOWN`); `pm.state` 3 is
//! low power (`src/hal/interface/pm.h`). Crazyswarm2's defaults of 3.8 V / 3.7 V come from its
//! `crazyflies.yaml` (`battery_voltage_warning`, `battery_voltage_critical`).
//!
//! Units: V, m, m/s, s (mission time).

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
}

impl LostDrone {
    /// A drone lost in flight: last heard at `last_heard_s` at `position_m` with horizontal
    /// velocity `velocity_mps` and last commanded horizontal velocity `command_mps`.
    /// `firmware_landing_until_s`: its firmware landing (if one was handed over) ends then.
    pub fn new(
        drone: usize,
        position_m: [f64; 3],
        velocity_mps: [f64; 2],
        command_mps: [f64; 2],
        last_heard_s: f64,
        firmware_landing_until_s: Option<f64>,
    ) -> Self {
        let speed = |v: [f64; 2]| v[0].hypot(v[1]);
        let fall_s = (2.0 * position_m[2].max(0.0) / G_MPS2).sqrt();
        // The watchdog locks the motors 2 s after the last setpoint; the drone then falls.
        // A firmware landing under way is not stopped by the watchdog (its setpoints are
        // on board): it ends when its trajectory does.
        let down_at_s = match firmware_landing_until_s {
            Some(t) => t.max(last_heard_s),
            None => last_heard_s + WATCHDOG_LOCK_S + fall_s,
        };
        Self {
            drone,
            position_m,
            speed_mps: speed(velocity_mps).max(speed(command_mps)),
            last_heard_s,
            down_at_s,
        }
    }

    /// How far from its last known position it may be at `now_s`, m.
    pub fn drift_m(&self, now_s: f64, cfg: &FailsafeConfig) -> f64 {
        let flying_s = (now_s - self.last_heard_s).clamp(0.0, WATCHDOG_LOCK_S);
        self.speed_mps * flying_s + cfg.lost_level_out_m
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
        let l = LostDrone::new(2, [0.0, 0.0, 0.5], [0.3, 0.4], [0.1, 0.0], 10.0, None);
        assert_eq!(l.drone, 2);
        assert!(
            (l.speed_mps - 0.5).abs() < 1e-12,
            "the faster of estimate and command"
        );
        assert!((l.drift_m(10.0, &c) - c.lost_level_out_m).abs() < 1e-12);
        assert!((l.drift_m(11.0, &c) - (0.5 + c.lost_level_out_m)).abs() < 1e-12);
        let capped = 0.5 * WATCHDOG_LOCK_S + c.lost_level_out_m;
        assert!(
            (l.drift_m(20.0, &c) - capped).abs() < 1e-12,
            "locked at 2 s"
        );
        let fall = (2.0 * 0.5 / G_MPS2).sqrt();
        assert!(l.in_the_air(10.0 + WATCHDOG_LOCK_S + fall - 1e-6));
        assert!(!l.in_the_air(10.0 + WATCHDOG_LOCK_S + fall));
        // Commanded faster than it was seen moving: the command counts.
        let k = LostDrone::new(0, [0.0; 3], [0.0, 0.0], [0.0, -0.8], 0.0, None);
        assert!((k.speed_mps - 0.8).abs() < 1e-12);
        // Lost during its firmware landing: down when that landing ends.
        let f = LostDrone::new(1, [0.0, 0.0, 0.3], [0.0; 2], [0.0; 2], 5.0, Some(6.5));
        assert!(f.in_the_air(6.4) && !f.in_the_air(6.5));
    }

    #[test]
    fn a_plan_into_the_lost_drones_reach_conflicts_and_one_beside_it_does_not() {
        let c = cfg();
        let lost = LostDrone::new(1, [0.0, 0.0, 0.5], [0.2, 0.0], [0.0; 2], 10.0, None);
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
        // Passing 1.5 m to the side: radius at most 0.2·2 + 0.1 = 0.5 m, clearance 0.36.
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
