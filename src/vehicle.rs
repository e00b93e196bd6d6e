//! Physical parameters of a Crazyflie 2.1 with a Flow Deck v2, and the stock firmware's
//! default controller gains. Shared by the virtual Crazyflie ([`crate::sim`], which flies
//! them) and the linearised models ([`crate::model`], which are built from them), so that
//! the model and the simulated drone can never silently disagree.
//!
//! Units: SI (kg, m, N, s, kg·m²). Gains are in the firmware's own units (degrees, the
//! 16-bit thrust scale) because that is how the firmware applies them; the conversion to
//! SI happens where a model is built.

use serde::Deserialize;

use crate::config::{ConfigProblem, check_range};

/// Rigid-body and motor parameters. Profile section `[vehicle]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Take-off mass, kg (29 g: Crazyflie 2.1 27 g + Flow Deck v2 2 g, as the seed uses).
    pub mass_kg: f64,
    /// Diagonal inertia (Ixx, Iyy, Izz), kg·m² (Crazyswarm2 / CrazySim values).
    pub inertia_kg_m2: [f64; 3],
    /// Centre-to-motor distance, m.
    pub arm_m: f64,
    /// Thrust of one motor at full command (65535), N ("2.1+" propellers: 0.12 N).
    pub thrust_max_per_motor_n: f64,
    /// Yaw torque per unit thrust, m (firmware `THRUST2TORQUE`).
    pub thrust_to_torque_m: f64,
    /// First-order motor time constant, s (spin-up; CrazySim uses 0.0125 up, 0.025 down).
    pub motor_time_constant_s: f64,
    /// Linear aerodynamic drag coefficient, N per (m/s), applied to the body's velocity.
    pub drag_n_per_mps: f64,
    /// Standard gravity, m/s².
    pub gravity_mps2: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            mass_kg: 0.029,
            inertia_kg_m2: [16.571_71e-6, 16.655_602e-6, 29.261_652e-6],
            arm_m: 0.046,
            thrust_max_per_motor_n: 0.12,
            thrust_to_torque_m: 0.005_964_552,
            motor_time_constant_s: 0.0125,
            drag_n_per_mps: 0.0,
            gravity_mps2: 9.81,
        }
    }
}

impl VehicleParams {
    /// Hover thrust, N (the feed-forward term of (4.5)).
    pub fn hover_thrust_n(&self) -> f64 {
        self.mass_kg * self.gravity_mps2
    }

    /// Range checks, reported under `prefix` (e.g. `vehicle`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        check_range(
            problems,
            &format!("{prefix}.mass_kg"),
            self.mass_kg,
            0.01,
            0.2,
            "kg",
        );
        for (i, j) in self.inertia_kg_m2.iter().enumerate() {
            check_range(
                problems,
                &format!("{prefix}.inertia_kg_m2[{i}]"),
                *j,
                1e-7,
                1e-3,
                "kg·m²",
            );
        }
        check_range(
            problems,
            &format!("{prefix}.arm_m"),
            self.arm_m,
            0.01,
            0.5,
            "m",
        );
        check_range(
            problems,
            &format!("{prefix}.thrust_max_per_motor_n"),
            self.thrust_max_per_motor_n,
            0.01,
            2.0,
            "N",
        );
        if 4.0 * self.thrust_max_per_motor_n <= self.hover_thrust_n() {
            problems.push(ConfigProblem::new(
                format!("{prefix}.thrust_max_per_motor_n"),
                format!(
                    "four motors give {:.3} N but hovering {:.3} kg needs {:.3} N",
                    4.0 * self.thrust_max_per_motor_n,
                    self.mass_kg,
                    self.hover_thrust_n()
                ),
            ));
        }
        check_range(
            problems,
            &format!("{prefix}.thrust_to_torque_m"),
            self.thrust_to_torque_m,
            1e-4,
            0.1,
            "m",
        );
        check_range(
            problems,
            &format!("{prefix}.motor_time_constant_s"),
            self.motor_time_constant_s,
            0.0,
            0.2,
            "s",
        );
        check_range(
            problems,
            &format!("{prefix}.drag_n_per_mps"),
            self.drag_n_per_mps,
            0.0,
            1.0,
            "N/(m/s)",
        );
        check_range(
            problems,
            &format!("{prefix}.gravity_mps2"),
            self.gravity_mps2,
            9.0,
            10.0,
            "m/s²",
        );
    }
}

/// One PID loop's gains, in the firmware's units.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Pid {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// Integral limit (firmware `iLimit`), in the loop's output units.
    pub i_limit: f64,
}

impl Pid {
    const fn new(kp: f64, ki: f64, kd: f64, i_limit: f64) -> Self {
        Self {
            kp,
            ki,
            kd,
            i_limit,
        }
    }
}

/// The stock firmware's default PID cascade (`platform_defaults_cf2.h`; identical in 2020.02).
/// Seed Table 1 names a subset: K_zp, K_zi = `pos_z`; K_ztp, K_zti = `vel_z`;
/// K_xp, K_xi = `vel_xy`; K_xtp, K_xti = `att_rp`; K_αp, K_αi, K_αd = `att_yaw`.
/// The seed omits the rate loop (`rate_rp`, `rate_yaw`), which the virtual firmware runs.
///
/// Units: position loops m → m/s; velocity x/y m/s → degrees; velocity z m/s → thrust
/// units/1000; attitude deg → deg/s; rate deg/s → 16-bit command units.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FirmwareGains {
    pub pos_xy: Pid,
    pub pos_z: Pid,
    pub vel_xy: Pid,
    pub vel_z: Pid,
    pub att_rp: Pid,
    pub att_yaw: Pid,
    pub rate_rp: Pid,
    pub rate_yaw: Pid,
    /// Thrust base added to the velocity-z output (`posCtlPid.thrustBase`), 16-bit units.
    pub thrust_base: f64,
    /// Minimum thrust in position/velocity mode (`posCtlPid.thrustMin`), 16-bit units.
    pub thrust_min: f64,
    /// Scale from the velocity-z PID output to thrust units (firmware: 1000).
    pub thrust_scale: f64,
    /// Roll/pitch angle limit from the velocity loop (`rLimit`/`pLimit`), degrees.
    pub rp_limit_deg: f64,
    /// Velocity limits of the position loop (`xVelMax` … ×1.1 in firmware), m/s.
    pub vel_max_xy_mps: f64,
    pub vel_max_z_mps: f64,
}

impl FirmwareGains {
    /// Range checks, reported under `prefix` (e.g. `firmware`). The bounds are wide (a lab
    /// tunes gains) but keep what the firmware and the on-board model (6.9) need: gains and
    /// integral limits finite and not negative, thrust within the 16-bit command range
    /// (`motors.h`, 0 ..= 65535) with the minimum below the base, tilt and speed limits
    /// positive (`position_controller_pid.c`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        let loops = [
            ("pos_xy", &self.pos_xy),
            ("pos_z", &self.pos_z),
            ("vel_xy", &self.vel_xy),
            ("vel_z", &self.vel_z),
            ("att_rp", &self.att_rp),
            ("att_yaw", &self.att_yaw),
            ("rate_rp", &self.rate_rp),
            ("rate_yaw", &self.rate_yaw),
        ];
        for (name, pid) in loops {
            for (field, value) in [
                ("kp", pid.kp),
                ("ki", pid.ki),
                ("kd", pid.kd),
                ("i_limit", pid.i_limit),
            ] {
                check_range(
                    problems,
                    &format!("{prefix}.{name}.{field}"),
                    value,
                    0.0,
                    1e6,
                    "",
                );
            }
        }
        check_range(
            problems,
            &format!("{prefix}.thrust_base"),
            self.thrust_base,
            1.0,
            65535.0,
            "(16-bit thrust units)",
        );
        check_range(
            problems,
            &format!("{prefix}.thrust_min"),
            self.thrust_min,
            0.0,
            65535.0,
            "(16-bit thrust units)",
        );
        if self.thrust_min.is_finite()
            && self.thrust_base.is_finite()
            && self.thrust_min > self.thrust_base
        {
            problems.push(ConfigProblem::new(
                format!("{prefix}.thrust_min"),
                format!(
                    "{} is above thrust_base {}: the minimum thrust must not exceed the base",
                    self.thrust_min, self.thrust_base
                ),
            ));
        }
        check_range(
            problems,
            &format!("{prefix}.thrust_scale"),
            self.thrust_scale,
            1.0,
            1e5,
            "",
        );
        check_range(
            problems,
            &format!("{prefix}.rp_limit_deg"),
            self.rp_limit_deg,
            1.0,
            60.0,
            "°",
        );
        check_range(
            problems,
            &format!("{prefix}.vel_max_xy_mps"),
            self.vel_max_xy_mps,
            0.05,
            5.0,
            "m/s",
        );
        check_range(
            problems,
            &format!("{prefix}.vel_max_z_mps"),
            self.vel_max_z_mps,
            0.05,
            5.0,
            "m/s",
        );
    }
}

impl Default for FirmwareGains {
    fn default() -> Self {
        Self {
            pos_xy: Pid::new(2.0, 0.0, 0.0, 5000.0),
            pos_z: Pid::new(2.0, 0.5, 0.0, 5000.0),
            vel_xy: Pid::new(25.0, 1.0, 0.0, 5000.0),
            vel_z: Pid::new(25.0, 15.0, 0.0, 5000.0),
            att_rp: Pid::new(6.0, 3.0, 0.0, 20.0),
            att_yaw: Pid::new(6.0, 1.0, 0.35, 360.0),
            rate_rp: Pid::new(250.0, 500.0, 2.5, 33.3),
            rate_yaw: Pid::new(120.0, 16.7, 0.0, 166.7),
            thrust_base: 36000.0,
            thrust_min: 20000.0,
            thrust_scale: 1000.0,
            rp_limit_deg: 20.0,
            vel_max_xy_mps: 1.0,
            vel_max_z_mps: 1.0,
        }
    }
}
