//! `[lqr]`: settings of the host-side off-board LQR/LQI controller (seed (4.12), Section 4.3.1).
//!
//! Weights are the diagonals of Q and R in SI units of the hover model (4.7a): position
//! 1/m², velocity 1/(m/s)², attitude 1/rad², integral of position error 1/(m·s)², thrust
//! 1/N², body rates 1/(rad/s)². Order per axis `[x, y, z]`, attitude `[roll, pitch, yaw]`,
//! rates `[x, y, z]`. Limits are SI (N, rad/s, m, m·s); conversion to firmware units happens
//! only in [`super::rpyt`].

use serde::{Deserialize, Serialize};

use crate::config::{ConfigProblem, check_range};

/// Which map turns newtons into the 16-bit thrust command.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ThrustMapKind {
    /// Current stock firmware (battery-compensated, "2.1+" props): per motor
    /// f = command/65535 · `thrust_max_per_motor_n` (0.12 N) — linear in force.
    #[default]
    Linear,
    /// The older PWM map the seed used through D-FaLL: Förster (ETH 2015) per motor
    /// f = 2.130295e-11·c² + 1.032633e-6·c + 5.484560e-4 N (c = command, 0…65535).
    Quadratic,
}

/// Profile section `[lqr]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LqrConfig {
    /// Q weights on the position error [x, y, z], 1/m².
    pub q_position: [f64; 3],
    /// Q weights on velocity [x, y, z], 1/(m/s)².
    pub q_velocity: [f64; 3],
    /// Q weights on attitude [roll, pitch, yaw error], 1/rad².
    pub q_attitude: [f64; 3],
    /// R weight on the thrust deviation from hover, 1/N².
    pub r_thrust: f64,
    /// R weights on the body-rate commands [x, y, z], 1/(rad/s)².
    pub r_rate: [f64; 3],
    /// Integral action (LQI): augment the hover model with ∫(p − p_ref) dt. Removes the
    /// steady-state error the seed reports (thrust-map and mass errors, battery sag).
    pub integral: bool,
    /// Q weights on the integral of the position error [x, y, z], 1/(m·s)².
    pub q_integral: [f64; 3],
    /// Clamp of each integral state, m·s (anti-windup backstop).
    pub integral_limit_ms: f64,
    /// An axis integrates only while its speed is below this, m/s. The errors LQI is for
    /// (thrust-map, mass, battery) are quasi-static; freezing the integrator while the drone
    /// moves stops it winding up on reference steps (0.3 m height step: 10 mm overshoot
    /// instead of 62 mm with the default weights). A large value disables the gate.
    pub integral_speed_band_mps: f64,
    /// Control rate, Hz (the loop's tick; at least 100).
    pub rate_hz: f64,
    /// Newtons → 16-bit thrust map.
    pub thrust_map: ThrustMapKind,
    /// Body-rate command limits [x, y, z], rad/s.
    pub max_rate_radps: [f64; 3],
    /// Total thrust bounds, N (keep the minimum well above the firmware's cut-off at
    /// command 1000; the maximum below its cap at 60000).
    pub thrust_min_n: f64,
    pub thrust_max_n: f64,
    /// Per-axis clamp of the position error fed to the controller, m (limits tilt on big steps).
    pub max_position_error_m: f64,
}

impl Default for LqrConfig {
    /// Moderate weights for a 29 g Crazyflie: closed-loop poles between −2.1 and −2.9 rad/s
    /// (no faster than the on-board rate loop can follow), an initial pitch-rate command of
    /// about 2.2 rad/s for a 0.5 m step; LQI on; 100 Hz; current firmware's linear map.
    fn default() -> Self {
        Self {
            q_position: [20.0, 20.0, 60.0],
            q_velocity: [2.0, 2.0, 6.0],
            q_attitude: [5.0, 5.0, 5.0],
            r_thrust: 1500.0,
            r_rate: [1.0, 1.0, 1.0],
            integral: true,
            q_integral: [5.0, 5.0, 20.0],
            integral_limit_ms: 0.5,
            integral_speed_band_mps: 0.1,
            rate_hz: 100.0,
            thrust_map: ThrustMapKind::Linear,
            max_rate_radps: [3.0, 3.0, 1.5],
            thrust_min_n: 0.08,
            thrust_max_n: 0.42,
            max_position_error_m: 0.5,
        }
    }
}

impl LqrConfig {
    /// Control period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Deserialize from a profile's raw `[lqr]` table (absent → defaults) and validate.
    pub fn from_table(
        table: Option<&toml::Table>,
        prefix: &str,
    ) -> Result<Self, Vec<ConfigProblem>> {
        let cfg = match table {
            None => Self::default(),
            Some(t) => Self::deserialize(toml::Value::Table(t.clone()))
                .map_err(|e| vec![ConfigProblem::new(prefix, e.to_string())])?,
        };
        let mut problems = Vec::new();
        cfg.validate(prefix, &mut problems);
        if problems.is_empty() {
            Ok(cfg)
        } else {
            Err(problems)
        }
    }

    /// Range and consistency checks, reported under `prefix` (e.g. `lqr`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        let p = problems;
        let each =
            |p: &mut Vec<ConfigProblem>, key: &str, v: &[f64], lo: f64, hi: f64, unit: &str| {
                for (i, x) in v.iter().enumerate() {
                    check_range(p, &format!("{prefix}.{key}[{i}]"), *x, lo, hi, unit);
                }
            };
        // Position and yaw are integrators of the hover model: they must be weighted, or the
        // Riccati equation has no stabilising solution.
        each(p, "q_position", &self.q_position, 1e-6, 1e6, "1/m²");
        each(p, "q_velocity", &self.q_velocity, 0.0, 1e6, "1/(m/s)²");
        each(p, "q_attitude", &self.q_attitude[..2], 0.0, 1e6, "1/rad²");
        check_range(
            p,
            &format!("{prefix}.q_attitude[2]"),
            self.q_attitude[2],
            1e-6,
            1e6,
            "1/rad²",
        );
        check_range(
            p,
            &format!("{prefix}.r_thrust"),
            self.r_thrust,
            1e-6,
            1e8,
            "1/N²",
        );
        each(p, "r_rate", &self.r_rate, 1e-6, 1e6, "1/(rad/s)²");
        if self.integral {
            each(p, "q_integral", &self.q_integral, 1e-6, 1e6, "1/(m·s)²");
        }
        check_range(
            p,
            &format!("{prefix}.integral_limit_ms"),
            self.integral_limit_ms,
            1e-3,
            10.0,
            "m·s",
        );
        check_range(
            p,
            &format!("{prefix}.integral_speed_band_mps"),
            self.integral_speed_band_mps,
            1e-3,
            1e3,
            "m/s",
        );
        check_range(
            p,
            &format!("{prefix}.rate_hz"),
            self.rate_hz,
            100.0,
            1000.0,
            "Hz",
        );
        each(
            p,
            "max_rate_radps",
            &self.max_rate_radps,
            0.1,
            20.0,
            "rad/s",
        );
        check_range(
            p,
            &format!("{prefix}.thrust_min_n"),
            self.thrust_min_n,
            0.0,
            2.0,
            "N",
        );
        check_range(
            p,
            &format!("{prefix}.thrust_max_n"),
            self.thrust_max_n,
            0.01,
            2.0,
            "N",
        );
        if self.thrust_max_n <= self.thrust_min_n {
            p.push(ConfigProblem::new(
                format!("{prefix}.thrust_max_n"),
                format!(
                    "{} N must be above thrust_min_n = {} N",
                    self.thrust_max_n, self.thrust_min_n
                ),
            ));
        }
        check_range(
            p,
            &format!("{prefix}.max_position_error_m"),
            self.max_position_error_m,
            0.01,
            10.0,
            "m",
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_tables_parse() {
        let mut p = Vec::new();
        LqrConfig::default().validate("lqr", &mut p);
        assert!(p.is_empty(), "{p:?}");
        let t: toml::Table =
            toml::from_str("integral = false\nthrust_map = \"quadratic\"\nrate_hz = 200.0")
                .unwrap();
        let c = LqrConfig::from_table(Some(&t), "lqr").unwrap();
        assert!(!c.integral && c.thrust_map == ThrustMapKind::Quadratic && c.rate_hz == 200.0);
        assert_eq!(c.q_position, LqrConfig::default().q_position);
    }

    #[test]
    fn bad_values_name_their_key() {
        let t: toml::Table =
            toml::from_str("rate_hz = 50.0\nq_position = [1.0, 0.0, 1.0]\nthrust_min_n = 0.5")
                .unwrap();
        let keys: Vec<String> = LqrConfig::from_table(Some(&t), "lqr")
            .unwrap_err()
            .into_iter()
            .map(|p| p.key)
            .collect();
        assert_eq!(
            keys,
            ["lqr.q_position[1]", "lqr.rate_hz", "lqr.thrust_max_n"]
        );
        let t: toml::Table = toml::from_str("gain = 3").unwrap();
        let e = LqrConfig::from_table(Some(&t), "lqr").unwrap_err();
        assert!(e[0].reason.contains("unknown field"), "{e:?}");
    }
}
