//! Sensors and the Kalman-estimator emulation of a Crazyflie with a Flow Deck v2.
//!
//! The estimate is dead-reckoned like the Flow Deck's: after a reset (`kalman.resetEstimation`)
//! it starts at `kalman.initialX/Y/Z/Yaw`; from then on it is that origin plus the true
//! motion since the reset, rotated by the heading difference, plus a slow seeded random-walk
//! drift while airborne and white noise on position and velocity. The height comes from the
//! ToF ranger, so it is absolute (above the floor), with extra noise and a bias below 20 cm
//! (seed Section 4.3.1). External position messages pull the estimate towards them with a
//! Kalman gain. Variances jump up at a reset and converge within ~1.5 s. With
//! [`NoiseConfig::zero`] and the origin set to the true start pose, the estimate equals the
//! true state.
//!
//! Frames: true world (physics) vs estimator frame (what the host sees); m, m/s, rad;
//! accelerations in g; gyro in deg/s. Time: ms since boot.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use super::config::NoiseConfig;
use super::physics::Physics;
use super::rng::SimRng;

const TOF_MAX_RANGE_M: f64 = 4.0;
const HEIGHT_FILTER_TAU_S: f64 = 0.05;
const TOF_PERIOD_S: f64 = 0.01;
const VARIANCE_TAU_S: f64 = 0.3;
const AIRBORNE_M: f64 = 0.02;
/// Flow-sensor model (PMW3901): pixels across the field of view, field of view in rad.
const FLOW_NPIX: f64 = 35.0;
const FLOW_THETA_RAD: f64 = 0.716_74;
/// Variances at a reset and where they settle: x/y, z, velocity, attitude error.
const VAR_START: [f64; 4] = [1e4, 1.0, 1e-2, 1e-4];
const VAR_SETTLED: [f64; 4] = [1e-4, 1e-5, 1e-5, 1e-6];

/// Sensor readings of one tick.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sensors {
    pub gyro_dps: [f64; 3],
    pub acc_g: [f64; 3],
    /// Height above the floor from the ToF ranger (tilt-compensated), if in range, m.
    pub tof_height_m: Option<f64>,
    /// `range.zrange`: the raw range along the body z axis, mm.
    pub zrange_mm: f64,
    pub flow_dx: f64,
    pub flow_dy: f64,
    pub flow_squal: f64,
}

/// The state estimate, estimator frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct Estimate {
    pub position_m: [f64; 3],
    pub velocity_mps: [f64; 3],
    pub acc_g: [f64; 3],
    /// Roll, pitch, yaw, rad (right-handed).
    pub rpy_rad: [f64; 3],
    pub quat: [f64; 4],
    pub body_velocity_mps: [f64; 3],
    /// X, Y, Z, PX, PY, PZ, D0, D1, D2.
    pub variance: [f64; 9],
}

/// The estimator of one drone.
#[derive(Clone, Debug)]
pub struct Estimator {
    noise: NoiseConfig,
    initial: [f64; 4],
    ref_pos: Vector3<f64>,
    ref_yaw: f64,
    drift_xy: [f64; 2],
    yaw_drift: f64,
    offset: Vector3<f64>,
    z_est: f64,
    pos_noise: [f64; 2],
    vel_noise: [f64; 3],
    att_noise: [f64; 2],
    tof_meas: Option<f64>,
    tof_fresh: bool,
    reset_ms: u64,
    var_proc: [f64; 3],
    pub out: Estimate,
}

fn settle(start: f64, settled: f64, t_s: f64) -> f64 {
    settled * (start / settled).powf((-t_s / VARIANCE_TAU_S).exp())
}

impl Estimator {
    /// An estimator reset at boot with origin 0 (the firmware's defaults).
    pub fn new(noise: NoiseConfig, ph: &Physics) -> Self {
        let mut e = Self {
            noise,
            initial: [0.0; 4],
            ref_pos: Vector3::zeros(),
            ref_yaw: 0.0,
            drift_xy: [0.0; 2],
            yaw_drift: 0.0,
            offset: Vector3::zeros(),
            z_est: 0.0,
            pos_noise: [0.0; 2],
            vel_noise: [0.0; 3],
            att_noise: [0.0; 2],
            tof_meas: None,
            tof_fresh: false,
            reset_ms: 0,
            var_proc: [0.0; 3],
            out: Estimate::default(),
        };
        e.reset(0, ph, [0.0; 4]);
        e
    }

    /// `estimatorKalmanInit`: origin (`x`, `y`, `z` m, `yaw` rad) at the current true pose.
    pub fn reset(&mut self, now_ms: u64, ph: &Physics, initial: [f64; 4]) {
        self.initial = initial;
        self.ref_pos = ph.body.p;
        self.ref_yaw = ph.body.q.euler_angles().2;
        self.drift_xy = [0.0; 2];
        self.yaw_drift = 0.0;
        self.offset = Vector3::zeros();
        self.z_est = initial[2];
        self.reset_ms = now_ms;
        self.var_proc = [0.0; 3];
    }

    /// Read the sensors (gyro and accelerometer every tick; ToF and flow at 100 Hz).
    pub fn sense(
        &mut self,
        now_ms: u64,
        ph: &Physics,
        rng: &mut SimRng,
        prev: &Sensors,
    ) -> Sensors {
        let n = &self.noise;
        let gyro = ph.gyro_dps();
        let acc = ph.specific_force_g();
        let mut s = Sensors {
            gyro_dps: [0, 1, 2].map(|i| gyro[i] + rng.normal(n.gyro_std_dps)),
            acc_g: [0, 1, 2].map(|i| acc[i] + rng.normal(n.acc_std_g)),
            ..*prev
        };
        if now_ms.is_multiple_of(10) {
            let b = &ph.body;
            let cos_tilt = (b.q * Vector3::z()).z;
            let h = b.p.z;
            let low = (1.0 - h / n.low_height_m.max(1e-6)).clamp(0.0, 1.0);
            let bias = n.low_height_bias_m * low;
            let std = n.height_std_m + n.low_height_std_m * low;
            let measured = h + bias + rng.normal(std);
            let in_range = cos_tilt > 0.5 && measured <= TOF_MAX_RANGE_M;
            s.tof_height_m = in_range.then_some(measured.max(0.0));
            s.zrange_mm = if in_range {
                (measured.max(0.0) / cos_tilt * 1000.0).min(TOF_MAX_RANGE_M * 1000.0)
            } else {
                TOF_MAX_RANGE_M * 1000.0
            };
            // Optical flow over one 10 ms sample, pixels.
            let vb = b.q.inverse() * b.v;
            let k = 0.01 * FLOW_NPIX / FLOW_THETA_RAD;
            let hh = h.max(0.1);
            s.flow_dx = k * (vb.x / hh - b.w.y);
            s.flow_dy = k * (vb.y / hh + b.w.x);
            s.flow_squal = if h < 0.08 || !in_range { 0.0 } else { 80.0 };
            for v in &mut self.pos_noise {
                *v = rng.normal(n.position_std_m);
            }
            for v in &mut self.vel_noise {
                *v = rng.normal(n.velocity_std_mps);
            }
            for v in &mut self.att_noise {
                *v = rng.normal(n.attitude_std_rad);
            }
            if h > AIRBORNE_M {
                let sq = 0.01f64.sqrt();
                for d in &mut self.drift_xy {
                    *d += rng.normal(n.xy_drift_m_per_sqrt_s * sq);
                }
                self.yaw_drift += rng.normal(n.yaw_drift_rad_per_sqrt_s * sq);
            }
            self.tof_meas = s.tof_height_m;
            self.tof_fresh = true;
        }
        s
    }

    /// One 1 kHz estimator update from the true motion since the last reset.
    pub fn update(&mut self, now_ms: u64, dt_s: f64, ph: &Physics) {
        let b = &ph.body;
        let (roll, pitch, yaw) = b.q.euler_angles();
        let yaw_off = self.initial[3] - self.ref_yaw + self.yaw_drift;
        let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_off);
        let dp = rot * (b.p - self.ref_pos);
        let v = rot * b.v;
        // Height: IMU prediction, corrected towards each new ToF sample (every 10 ms).
        self.z_est += b.v.z * dt_s;
        if let (true, Some(h)) = (std::mem::take(&mut self.tof_fresh), self.tof_meas) {
            let alpha = 1.0 - (-TOF_PERIOD_S / HEIGHT_FILTER_TAU_S).exp();
            self.z_est += alpha * (h - self.z_est);
        }
        let q_proc = self.noise.xy_drift_m_per_sqrt_s.powi(2) + 1e-6;
        for var in &mut self.var_proc {
            *var += q_proc * dt_s;
        }
        let o = &mut self.out;
        o.position_m = [
            self.initial[0] + dp.x + self.drift_xy[0] + self.offset.x + self.pos_noise[0],
            self.initial[1] + dp.y + self.drift_xy[1] + self.offset.y + self.pos_noise[1],
            self.z_est,
        ];
        o.velocity_mps = [
            v.x + self.vel_noise[0],
            v.y + self.vel_noise[1],
            v.z + self.vel_noise[2],
        ];
        let a = rot * b.a / ph.gravity_mps2();
        o.acc_g = [a.x, a.y, a.z];
        let yaw_e = wrap_pi(yaw + yaw_off);
        o.rpy_rad = [roll + self.att_noise[0], pitch + self.att_noise[1], yaw_e];
        let q = UnitQuaternion::from_euler_angles(o.rpy_rad[0], o.rpy_rad[1], yaw_e);
        o.quat = [q.i, q.j, q.k, q.w];
        let vb = q.inverse() * Vector3::from(o.velocity_mps);
        o.body_velocity_mps = [vb.x, vb.y, vb.z];
        let t_s = now_ms.saturating_sub(self.reset_ms) as f64 / 1000.0;
        let conv = |k: usize| settle(VAR_START[k], VAR_SETTLED[k], t_s);
        o.variance = [
            conv(0) + self.var_proc[0],
            conv(0) + self.var_proc[1],
            conv(1) + self.var_proc[2],
            conv(2),
            conv(2),
            conv(2),
            conv(3),
            conv(3),
            conv(3),
        ];
    }

    /// Fuse an external position measurement (m, estimator frame) with std-dev `std_m`.
    pub fn external_position(&mut self, meas: [f64; 3], std_m: f64) {
        let r = std_m.max(1e-4).powi(2);
        for (i, &m) in meas.iter().enumerate() {
            if !m.is_finite() {
                return;
            }
            let var = self.out.variance[i.min(2)];
            let k = var / (var + r);
            let innovation = m - self.out.position_m[i];
            if i == 2 {
                self.z_est += k * innovation;
                self.out.position_m[2] = self.z_est;
            } else {
                self.offset[i] += k * innovation;
                self.out.position_m[i] += k * innovation;
            }
            self.var_proc[i] = ((1.0 - k) * var - (var - self.var_proc[i])).max(0.0);
        }
    }
}

fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::PI;
    (a + PI).rem_euclid(2.0 * PI) - PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::VehicleParams;

    fn physics_at(x: f64, y: f64, yaw: f64) -> Physics {
        Physics::new(VehicleParams::default(), [x, y], yaw, 4.0)
    }

    #[test]
    fn zero_noise_estimate_is_the_truth_after_setting_the_origin() {
        let mut ph = physics_at(1.0, -0.5, 0.7);
        let mut est = Estimator::new(NoiseConfig::zero(), &ph);
        let mut rng = SimRng::new(1, "cf", "noise");
        est.reset(0, &ph, [1.0, -0.5, 0.0, 0.7]);
        let mut s = Sensors::default();
        ph.body.on_ground = false;
        ph.body.v = Vector3::new(0.3, 0.2, 0.3);
        for ms in 1..=500 {
            ph.body.p += ph.body.v * 1e-3;
            s = est.sense(ms, &ph, &mut rng, &s);
            est.update(ms, 1e-3, &ph);
        }
        let o = est.out;
        for i in 0..3 {
            assert!(
                (o.position_m[i] - ph.body.p[i]).abs() < 1e-9,
                "{o:?} vs {:?}",
                ph.body.p
            );
            assert!((o.velocity_mps[i] - ph.body.v[i]).abs() < 1e-12);
        }
        assert!((o.rpy_rad[2] - 0.7).abs() < 1e-12);
        assert!(s.flow_squal > 0.0);
    }

    #[test]
    fn origin_and_heading_map_true_motion_into_the_estimator_frame() {
        let mut ph = physics_at(2.0, 2.0, std::f64::consts::FRAC_PI_2);
        let mut est = Estimator::new(NoiseConfig::zero(), &ph);
        est.reset(0, &ph, [0.0, 0.0, 0.0, 0.0]);
        // Truly moving +y (the drone's nose) reads as +x in a frame whose yaw 0 is the nose.
        ph.body.p.y += 1.0;
        est.update(1, 1e-3, &ph);
        assert!((est.out.position_m[0] - 1.0).abs() < 1e-9);
        assert!(est.out.position_m[1].abs() < 1e-9);
    }

    #[test]
    fn variances_converge_and_external_position_pulls() {
        let ph = physics_at(0.0, 0.0, 0.0);
        let mut est = Estimator::new(NoiseConfig::zero(), &ph);
        est.update(0, 1e-3, &ph);
        assert!(est.out.variance[0] > 1e3 && est.out.variance[3] > 1e-3);
        est.update(1500, 1e-3, &ph);
        assert!(
            est.out.variance[0] < 2e-4 && est.out.variance[3] < 2e-5,
            "{:?}",
            est.out.variance
        );
        for _ in 0..50 {
            est.external_position([0.3, 0.0, 0.0], 0.01);
        }
        assert!(
            (est.out.position_m[0] - 0.3).abs() < 0.01,
            "{:?}",
            est.out.position_m
        );
        est.update(1510, 1e-3, &ph);
        assert!(
            (est.out.position_m[0] - 0.3).abs() < 0.01,
            "offset persists"
        );
    }
}
