//! `[failsafe]`: the thresholds of the mission's failsafe rules, where a lab tunes them
//! (battery, stale telemetry, geofence, touchdown confirmation, lost drones). The rules
//! themselves live in `mission::core`.
//!
//! Units: V, s, m, m/s.

use serde::Deserialize;

use crate::config::{ConfigProblem, check_range};

/// `[failsafe]`, every key optional.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FailsafeConfig {
    /// Battery warning under load, V (Crazyswarm2's `battery_voltage_warning` default 3.8).
    pub battery_warning_v: f64,
    /// Battery critical under load: the drone lands, V (Crazyswarm2's
    /// `battery_voltage_critical` default 3.7). The firmware's `pm.state` low power counts
    /// as critical too.
    pub battery_critical_v: f64,
    /// A threshold counts once the voltage stays below it this long (noise, short sags), s.
    pub battery_debounce_s: f64,
    /// A state estimate older than this is stale: the drone is held by the firmware and the
    /// others plan around it as an obstacle, s (10 periods of 100 Hz telemetry: until then a
    /// cut drone is planned as a moving agent at its frozen estimate, and a neighbour in a
    /// close pass flies on towards where it was last seen; 0.2 s let one come within 0.315 m
    /// of it in the sim-3 crossing, Δ = 0.33 m, `tests/fly_failsafe.rs`).
    pub stale_telemetry_s: f64,
    /// Stale this long in flight: handed to the firmware's own landing, s.
    pub stale_land_s: f64,
    /// A drone this far outside the arena lands (geofence), m.
    pub geofence_slack_m: f64,
    /// Down means below this height …, m
    pub landed_z_m: f64,
    /// … with at most this vertical speed, m/s …
    pub landed_speed_mps: f64,
    /// … for this long (fresh telemetry), s.
    pub landed_confirm_s: f64,
    /// Not confirmed down this long after the descent ramp: the firmware's landing, s.
    pub land_confirm_timeout_s: f64,
    /// Descent speed asked of the firmware's high-level landing, m/s.
    pub firmware_land_speed_mps: f64,
    /// A lost drone may drift this far beyond its last speed × time while the firmware
    /// levels it out, m (added to the obstacle the others plan around).
    pub lost_level_out_m: f64,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            battery_warning_v: 3.8,
            battery_critical_v: 3.7,
            battery_debounce_s: 1.0,
            stale_telemetry_s: 0.1,
            stale_land_s: 2.0,
            geofence_slack_m: 0.3,
            landed_z_m: 0.06,
            landed_speed_mps: 0.1,
            landed_confirm_s: 0.2,
            land_confirm_timeout_s: 2.0,
            firmware_land_speed_mps: 0.25,
            lost_level_out_m: 0.1,
        }
    }
}

impl FailsafeConfig {
    pub(crate) fn validate(&self, problems: &mut Vec<ConfigProblem>) {
        let p = problems;
        let k = |n: &str| format!("failsafe.{n}");
        check_range(
            p,
            &k("battery_warning_v"),
            self.battery_warning_v,
            3.0,
            4.2,
            "V",
        );
        check_range(
            p,
            &k("battery_critical_v"),
            self.battery_critical_v,
            3.0,
            4.2,
            "V",
        );
        if self.battery_critical_v > self.battery_warning_v {
            p.push(ConfigProblem::new(
                k("battery_critical_v"),
                format!(
                    "{} V is above battery_warning_v {} V; the critical threshold must be the lower one",
                    self.battery_critical_v, self.battery_warning_v
                ),
            ));
        }
        check_range(
            p,
            &k("battery_debounce_s"),
            self.battery_debounce_s,
            0.0,
            10.0,
            "s",
        );
        check_range(
            p,
            &k("stale_telemetry_s"),
            self.stale_telemetry_s,
            0.05,
            5.0,
            "s",
        );
        check_range(p, &k("stale_land_s"), self.stale_land_s, 0.1, 30.0, "s");
        if self.stale_land_s < self.stale_telemetry_s {
            p.push(ConfigProblem::new(
                k("stale_land_s"),
                format!(
                    "{} s is below stale_telemetry_s {} s; a drone must be stale before it is landed for it",
                    self.stale_land_s, self.stale_telemetry_s
                ),
            ));
        }
        check_range(
            p,
            &k("geofence_slack_m"),
            self.geofence_slack_m,
            0.0,
            5.0,
            "m",
        );
        check_range(p, &k("landed_z_m"), self.landed_z_m, 0.01, 0.3, "m");
        check_range(
            p,
            &k("landed_speed_mps"),
            self.landed_speed_mps,
            0.01,
            1.0,
            "m/s",
        );
        check_range(
            p,
            &k("landed_confirm_s"),
            self.landed_confirm_s,
            0.0,
            5.0,
            "s",
        );
        check_range(
            p,
            &k("land_confirm_timeout_s"),
            self.land_confirm_timeout_s,
            0.1,
            30.0,
            "s",
        );
        check_range(
            p,
            &k("firmware_land_speed_mps"),
            self.firmware_land_speed_mps,
            0.05,
            1.0,
            "m/s",
        );
        check_range(
            p,
            &k("lost_level_out_m"),
            self.lost_level_out_m,
            0.0,
            3.0,
            "m",
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_inverted_battery_thresholds_are_not() {
        let mut problems = Vec::new();
        FailsafeConfig::default().validate(&mut problems);
        assert!(problems.is_empty(), "{problems:?}");
        let f = FailsafeConfig {
            battery_warning_v: 3.6,
            battery_critical_v: 3.7,
            stale_telemetry_s: 0.2,
            stale_land_s: 0.15,
            ..FailsafeConfig::default()
        };
        f.validate(&mut problems);
        let keys: Vec<_> = problems.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(
            keys,
            ["failsafe.battery_critical_v", "failsafe.stale_land_s"]
        );
    }
}
