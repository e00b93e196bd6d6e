//! Rigid-body physics of the virtual Crazyflie: the nonlinear model of seed (4.1) with four
//! motors, first-order motor lag, yaw torque from `thrust_to_torque_m`, optional linear
//! drag, and floor contact.
//!
//! Frames: world x forward, y left, z up (z = 0 is the floor); body x forward, y left, z up;
//! the attitude `q` maps body to world (the seed's R^(B)_(I)). Motor layout from the mixer
//! signs: M1 front-right, M2 back-right, M3 back-left, M4 front-left, at ±arm/√2; M1/M3 spin
//! counter-clockwise (reaction torque −z), M2/M4 clockwise.
//!
//! Integrator: semi-implicit (symplectic) Euler at a fixed step (default 0.5 ms): velocity
//! first, then position with the new velocity; body rates likewise, and the attitude by the
//! exact exponential map of the body rate over the step. The fastest closed-loop mode (rate
//! loop with motor lag, ~10 ms) is ≥ 20 steps long, so this first-order scheme is stable and
//! accurate to well below sensor noise, costs one force evaluation per step, and keeps the
//! quaternion unit-norm. (4.1b)'s Euler-angle kinematics is replaced by the quaternion
//! exponential, which is equivalent but has no singularity when the drone tumbles. Motor lag
//! uses its exact discretisation.
//!
//! Floor contact: while touching the floor the drone sits flat (yaw kept), does not slide or
//! sink, and lifts off once the vertical thrust exceeds its weight. A touchdown faster than
//! `crash_impact_speed_mps`, or more than 60° tilted, tips it onto its back.

use nalgebra::{UnitQuaternion, Vector3};

use crate::vehicle::VehicleParams;

/// Firmware `THRUST_MIN` / `THRUST_MAX` (2.1+ propellers): below this share of full thrust
/// the battery-compensated motor driver outputs nothing.
const MOTOR_CUTOFF_FRACTION: f64 = 0.0128 / 0.12;
/// cos(60°): more tilted than this at touchdown and the drone falls over.
const TIP_OVER_COS: f64 = 0.5;

/// The true physical state.
#[derive(Clone, Debug)]
pub struct Body {
    /// World position, m.
    pub p: Vector3<f64>,
    /// World velocity, m/s.
    pub v: Vector3<f64>,
    /// Body → world attitude.
    pub q: UnitQuaternion<f64>,
    /// Body rates, rad/s.
    pub w: Vector3<f64>,
    /// Actual thrust of each motor, N.
    pub motor_n: [f64; 4],
    /// Resting on the floor.
    pub on_ground: bool,
    /// World acceleration over the last step (contact included), m/s².
    pub a: Vector3<f64>,
}

/// The physics of one drone.
#[derive(Clone, Debug)]
pub struct Physics {
    vp: VehicleParams,
    /// Motor positions (x, y) in the body frame, m.
    arm_xy: [(f64, f64); 4],
    /// Yaw torque per newton of each motor, m (sign = reaction direction).
    yaw_coef: [f64; 4],
    crash_speed_mps: f64,
    pub body: Body,
}

fn yaw_of(q: &UnitQuaternion<f64>) -> f64 {
    q.euler_angles().2
}

impl Physics {
    /// A drone at rest on the floor at (`x`, `y`), facing `yaw_rad`.
    pub fn new(
        vp: VehicleParams,
        start_xy_m: [f64; 2],
        start_yaw_rad: f64,
        crash_speed_mps: f64,
    ) -> Self {
        let a = vp.arm_m / std::f64::consts::SQRT_2;
        let t2t = vp.thrust_to_torque_m;
        Self {
            arm_xy: [(a, -a), (-a, -a), (-a, a), (a, a)],
            yaw_coef: [-t2t, t2t, -t2t, t2t],
            crash_speed_mps,
            body: Body {
                p: Vector3::new(start_xy_m[0], start_xy_m[1], 0.0),
                v: Vector3::zeros(),
                q: UnitQuaternion::from_euler_angles(0.0, 0.0, start_yaw_rad),
                w: Vector3::zeros(),
                motor_n: [0.0; 4],
                on_ground: true,
                a: Vector3::zeros(),
            },
            vp,
        }
    }

    /// Thrust a motor settles at for a 16-bit command, N (current firmware: linear).
    pub fn commanded_thrust_n(&self, cmd: u16) -> f64 {
        let share = cmd as f64 / 65535.0;
        if share < MOTOR_CUTOFF_FRACTION {
            0.0
        } else {
            share * self.vp.thrust_max_per_motor_n
        }
    }

    /// Sum of the motor thrusts, N.
    pub fn total_thrust_n(&self) -> f64 {
        self.body.motor_n.iter().sum()
    }

    /// Local gravity, m/s² (the accelerometer's g).
    pub fn gravity_mps2(&self) -> f64 {
        self.vp.gravity_mps2
    }

    /// Hover thrust of this vehicle, N.
    pub fn hover_thrust_n(&self) -> f64 {
        self.vp.hover_thrust_n()
    }

    /// Advance by `dt_s` with the motors commanded to `cmd`.
    pub fn step(&mut self, dt_s: f64, cmd: [u16; 4]) {
        let tau = self.vp.motor_time_constant_s;
        let alpha = if tau > 0.0 {
            1.0 - (-dt_s / tau).exp()
        } else {
            1.0
        };
        for (i, &c) in cmd.iter().enumerate() {
            let target = self.commanded_thrust_n(c);
            self.body.motor_n[i] += (target - self.body.motor_n[i]) * alpha;
        }
        let m = self.vp.mass_kg;
        let g = self.vp.gravity_mps2;
        let j = Vector3::from(self.vp.inertia_kg_m2);
        let b = &mut self.body;
        let f = b.motor_n;
        let thrust: f64 = f.iter().sum();
        // (4.1a): translational dynamics, with linear drag on the velocity.
        let a = (b.q * Vector3::new(0.0, 0.0, thrust) - self.vp.drag_n_per_mps * b.v) / m
            + Vector3::new(0.0, 0.0, -g);
        // (4.1c): torques Σ f_i y_i, Σ −f_i x_i, Σ f_i c_i, minus the gyroscopic term.
        let mut torque = Vector3::zeros();
        for ((fi, (x, y)), c) in f.iter().zip(self.arm_xy).zip(self.yaw_coef) {
            torque += Vector3::new(fi * y, -fi * x, fi * c);
        }
        let jw = j.component_mul(&b.w);
        let w_dot = (torque - b.w.cross(&jw)).component_div(&j);
        let v_old = b.v;
        if b.on_ground {
            let upright = (b.q * Vector3::z()).z > TIP_OVER_COS;
            if !(upright && a.z > 0.0) {
                // Held by the floor: flat (or on its back), no sliding, no spinning.
                b.v = Vector3::zeros();
                b.w = Vector3::zeros();
                b.p.z = 0.0;
                if upright {
                    b.q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_of(&b.q));
                }
                b.a = Vector3::zeros();
                return;
            }
            b.on_ground = false;
        }
        b.v += a * dt_s;
        b.p += b.v * dt_s;
        b.w += w_dot * dt_s;
        b.q *= UnitQuaternion::from_scaled_axis(b.w * dt_s);
        if b.p.z <= 0.0 {
            let impact_mps = -b.v.z;
            let upright = (b.q * Vector3::z()).z;
            let yaw = yaw_of(&b.q);
            b.q = if impact_mps > self.crash_speed_mps || upright < TIP_OVER_COS {
                UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, yaw)
            } else {
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
            };
            b.p.z = 0.0;
            b.v = Vector3::zeros();
            b.w = Vector3::zeros();
            b.on_ground = true;
        }
        b.a = (b.v - v_old) / dt_s;
    }

    /// Knock the body down: on its back (roll π, yaw kept), at rest on the floor below
    /// where it is. (Flipped in the air, the accelerometer would still read the thrust
    /// along body z and the attitude loop would right it.)
    pub fn knock_over(&mut self) {
        let b = &mut self.body;
        b.q = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, yaw_of(&b.q));
        b.p.z = 0.0;
        b.v = Vector3::zeros();
        b.w = Vector3::zeros();
        b.a = Vector3::zeros();
        b.on_ground = true;
    }

    /// Set the body upright and at rest on the floor below where it is.
    pub fn set_upright(&mut self) {
        let b = &mut self.body;
        b.q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_of(&b.q));
        b.p.z = 0.0;
        b.v = Vector3::zeros();
        b.w = Vector3::zeros();
        b.a = Vector3::zeros();
        b.on_ground = true;
    }

    /// What the accelerometer measures: body-frame specific force, g.
    pub fn specific_force_g(&self) -> Vector3<f64> {
        let g = self.vp.gravity_mps2;
        self.body.q.inverse() * (self.body.a + Vector3::new(0.0, 0.0, g)) / g
    }

    /// What the gyro measures: body rates, deg/s.
    pub fn gyro_dps(&self) -> Vector3<f64> {
        self.body.w.map(f64::to_degrees)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hover_cmd(ph: &Physics) -> u16 {
        let per_motor = ph.vp.hover_thrust_n() / 4.0;
        (per_motor / ph.vp.thrust_max_per_motor_n * 65535.0).round() as u16
    }

    #[test]
    fn sits_on_the_floor_until_thrust_exceeds_weight() {
        let mut ph = Physics::new(VehicleParams::default(), [1.0, 2.0], 0.5, 4.0);
        let below = hover_cmd(&ph) - 500;
        for _ in 0..2000 {
            ph.step(5e-4, [below; 4]);
        }
        assert!(ph.body.on_ground);
        assert_eq!(ph.body.p, Vector3::new(1.0, 2.0, 0.0));
        assert!((ph.specific_force_g().z - 1.0).abs() < 1e-12);
        let above = hover_cmd(&ph) + 2000;
        for _ in 0..2000 {
            ph.step(5e-4, [above; 4]);
        }
        assert!(!ph.body.on_ground);
        assert!(ph.body.p.z > 0.05 && ph.body.v.z > 0.0);
        assert!(
            (ph.body.p.x - 1.0).abs() < 1e-9,
            "symmetric thrust: no drift"
        );
        assert!((yaw_of(&ph.body.q) - 0.5).abs() < 1e-9);
    }

    #[test]
    fn differential_thrust_rolls_and_yaws_with_the_right_signs() {
        let mut ph = Physics::new(VehicleParams::default(), [0.0, 0.0], 0.0, 4.0);
        ph.body.on_ground = false;
        ph.body.p.z = 1.0;
        let h = hover_cmd(&ph);
        // More thrust on the left motors (M3, M4) → positive roll rate.
        for _ in 0..20 {
            ph.step(5e-4, [h - 300, h - 300, h + 300, h + 300]);
        }
        assert!(ph.body.w.x > 0.0 && ph.body.w.y.abs() < 1e-9);
        // CW rotors (M2, M4) faster → body turns counter-clockwise (positive yaw rate).
        let mut ph = Physics::new(VehicleParams::default(), [0.0, 0.0], 0.0, 4.0);
        ph.body.on_ground = false;
        ph.body.p.z = 1.0;
        for _ in 0..20 {
            ph.step(5e-4, [h - 300, h + 300, h - 300, h + 300]);
        }
        assert!(ph.body.w.z > 0.0 && ph.body.w.x.abs() < 1e-9);
    }

    #[test]
    fn a_hard_fall_ends_on_its_back() {
        let mut ph = Physics::new(VehicleParams::default(), [0.0, 0.0], 0.0, 4.0);
        ph.body.on_ground = false;
        ph.body.p.z = 1.5;
        for _ in 0..4000 {
            ph.step(5e-4, [0; 4]);
        }
        assert!(ph.body.on_ground);
        assert!(ph.specific_force_g().z < -0.99, "upside down: acc.z = −1 g");
        // A gentle touchdown stays upright.
        let mut ph = Physics::new(VehicleParams::default(), [0.0, 0.0], 0.0, 4.0);
        ph.body.on_ground = false;
        ph.body.p.z = 0.05;
        for _ in 0..1000 {
            ph.step(5e-4, [0; 4]);
        }
        assert!(ph.body.on_ground && ph.specific_force_g().z > 0.99);
    }
}
