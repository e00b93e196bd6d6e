//! Sensors and the Kalman-estimator emulation of a Crazyflie with a Flow Deck v2, a
//! Lighthouse deck, or motion-capture markers only ([`PositioningDeck`]).
//!
//! Flow Deck: the estimate is dead-reckoned like the Flow Deck's: after a reset
//! (`kalman.resetEstimation`) it starts at `kalman.initialX/Y/Z/Yaw`; from then on it is that
//! origin plus the true motion since the reset, rotated by the heading difference, plus a slow
//! seeded random-walk drift while airborne and white noise on position and velocity. The
//! height comes from the ToF ranger, so it is absolute (above the floor), with extra noise and
//! a bias below 20 cm (seed Section 4.3.1). With [`NoiseConfig::zero`] and the origin set to
//! the true start pose, the estimate equals the true state.
//!
//! Lighthouse deck and markers only ("absolute" decks): the estimate is the truth plus an
//! error that the IMU integration grows (a random walk of the velocity error,
//! `imu_velocity_drift_mps_per_sqrt_s`, and of the yaw) and that absolute fixes shrink. A
//! reset puts the estimate at `kalman.initial*` (the error becomes initial − truth). The
//! Lighthouse deck gives a fix every 10 ms while its base stations are in view (the firmware
//! fuses sweeps at about that rate, `lighthouse_position_est.c`); a markers-only drone gets
//! fixes only from the host's external position / pose packets. Without fixes the Kalman only
//! predicts: the estimate drifts and the position variances grow (`kalman_core.c` bounds them
//! at 100; `kalman_supervisor.c` resets beyond 100 m or 10 m/s). The motion itself is not
//! rotated by a yaw error here (the drone's yaw is corrected within a second by the fixes).
//!
//! Every fix (Lighthouse or external) is a scalar Kalman update per axis with gain
//! var / (var + σ²); an external pose also corrects the yaw towards its quaternion's, with the
//! attitude variance and `locSrv.extQuatStdDev` (`kalmanCoreUpdateWithPose`). Variances jump
//! up at a reset and converge within ~1.5 s.
//!
//! Frames: true world (physics) vs estimator frame (what the host sees; for the absolute
//! decks, the base stations' or the mocap's frame, which is the world frame here); m, m/s,
//! rad; accelerations in g; gyro in deg/s. Time: ms since boot.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use super::config::{NoiseConfig, PositioningDeck};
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
/// Position-variance growth of an absolute-deck drone without fixes, m²/s (plus the IMU
/// drift's square): the Kalman's prediction without measurements.
const VAR_GROWTH_NO_FIX: f64 = 0.01;
/// `kalman_core.c` `MAX_COVARIANCE`.
const MAX_COVARIANCE: f64 = 100.0;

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
    deck: PositioningDeck,
    /// Absolute decks: estimate − truth (position), and of the yaw.
    abs_offset: Vector3<f64>,
    abs_yaw_off: f64,
    /// Absolute decks: the IMU-integrated velocity's error, m/s.
    vel_err: Vector3<f64>,
    /// A Lighthouse fix drawn at the last 100 Hz sample, applied after the next update:
    /// (position m, yaw rad, position σ m, yaw σ rad).
    lh_fix: Option<([f64; 3], f64, f64, f64)>,
    /// Lighthouse: base stations in view, and the fix noise (position σ m, yaw σ rad).
    lh_visible: bool,
    lh_std: [f64; 2],
    pub out: Estimate,
}

fn settle(start: f64, settled: f64, t_s: f64) -> f64 {
    settled * (start / settled).powf((-t_s / VARIANCE_TAU_S).exp())
}

impl Estimator {
    /// An estimator reset at boot with origin 0 (the firmware's defaults), Flow Deck fitted.
    #[cfg(test)]
    pub fn new(noise: NoiseConfig, ph: &Physics) -> Self {
        Self::with_deck(noise, ph, PositioningDeck::Flow)
    }

    /// [`Self::new`] with the positioning deck `deck`.
    pub fn with_deck(noise: NoiseConfig, ph: &Physics, deck: PositioningDeck) -> Self {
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
            deck,
            abs_offset: Vector3::zeros(),
            abs_yaw_off: 0.0,
            vel_err: Vector3::zeros(),
            lh_fix: None,
            lh_visible: false,
            lh_std: [0.0; 2],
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
        self.abs_offset = Vector3::new(initial[0], initial[1], initial[2]) - ph.body.p;
        self.abs_yaw_off = wrap_pi(initial[3] - self.ref_yaw);
        self.vel_err = Vector3::zeros();
        self.lh_fix = None;
    }

    /// Whether the estimator's frame is absolute (Lighthouse, markers) rather than the Flow
    /// Deck's dead reckoning from the origin.
    fn absolute(&self) -> bool {
        self.deck != PositioningDeck::Flow
    }

    /// Lighthouse: whether the base stations are in view now, and the noise of a fix
    /// (position σ m, yaw σ rad). Set by the firmware every tick.
    pub fn set_lighthouse(&mut self, visible: bool, position_std_m: f64, yaw_std_rad: f64) {
        self.lh_visible = visible;
        self.lh_std = [position_std_m, yaw_std_rad];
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
            let flow = self.deck == PositioningDeck::Flow;
            let in_range = flow && cos_tilt > 0.5 && measured <= TOF_MAX_RANGE_M;
            s.tof_height_m = in_range.then_some(measured.max(0.0));
            s.zrange_mm = if in_range {
                (measured.max(0.0) / cos_tilt * 1000.0).min(TOF_MAX_RANGE_M * 1000.0)
            } else if flow {
                TOF_MAX_RANGE_M * 1000.0
            } else {
                0.0 // no ranger fitted: the variable logs 0
            };
            // Optical flow over one 10 ms sample, pixels.
            let vb = b.q.inverse() * b.v;
            let k = 0.01 * FLOW_NPIX / FLOW_THETA_RAD;
            let hh = h.max(0.1);
            let on = if flow { 1.0 } else { 0.0 };
            s.flow_dx = on * k * (vb.x / hh - b.w.y);
            s.flow_dy = on * k * (vb.y / hh + b.w.x);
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
            let sq = 0.01f64.sqrt();
            if h > AIRBORNE_M && flow {
                for d in &mut self.drift_xy {
                    *d += rng.normal(n.xy_drift_m_per_sqrt_s * sq);
                }
                self.yaw_drift += rng.normal(n.yaw_drift_rad_per_sqrt_s * sq);
            }
            if !flow {
                // The IMU integration's error, with no flow to bound the velocity.
                for i in 0..3 {
                    self.vel_err[i] += rng.normal(n.imu_velocity_drift_mps_per_sqrt_s * sq);
                }
                if h > AIRBORNE_M {
                    self.abs_yaw_off += rng.normal(n.yaw_drift_rad_per_sqrt_s * sq);
                }
            }
            if self.deck == PositioningDeck::Lighthouse && self.lh_visible {
                let [ps, ys] = self.lh_std;
                let fix = [0, 1, 2].map(|i| b.p[i] + rng.normal(ps));
                let yaw = b.q.euler_angles().2 + rng.normal(ys);
                self.lh_fix = Some((fix, yaw, ps, ys));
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
        let absolute = self.absolute();
        let q_proc = if absolute {
            VAR_GROWTH_NO_FIX + self.noise.imu_velocity_drift_mps_per_sqrt_s.powi(2)
        } else {
            self.noise.xy_drift_m_per_sqrt_s.powi(2) + 1e-6
        };
        for var in &mut self.var_proc {
            *var = (*var + q_proc * dt_s).min(MAX_COVARIANCE);
        }
        if absolute {
            self.abs_offset += self.vel_err * dt_s;
        }
        let o = &mut self.out;
        let (yaw_e, a) = if absolute {
            let p = b.p + self.abs_offset;
            o.position_m = [p.x + self.pos_noise[0], p.y + self.pos_noise[1], p.z];
            let v = b.v + self.vel_err;
            o.velocity_mps = [
                v.x + self.vel_noise[0],
                v.y + self.vel_noise[1],
                v.z + self.vel_noise[2],
            ];
            (wrap_pi(yaw + self.abs_yaw_off), b.a / ph.gravity_mps2())
        } else {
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
            (wrap_pi(yaw + yaw_off), rot * b.a / ph.gravity_mps2())
        };
        o.acc_g = [a.x, a.y, a.z];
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
        if let Some((fix, fix_yaw, ps, ys)) = self.lh_fix.take() {
            self.external_position(fix, ps);
            self.external_yaw(fix_yaw, ys);
        }
    }

    /// Fuse an external attitude's yaw (rad, estimator frame) with std-dev `std_rad`: the
    /// yaw part of `kalmanCoreUpdateWithPose` (the quaternion's other angles are observable
    /// from the accelerometer anyway). Absolute decks only; the Flow Deck's yaw is its own.
    pub fn external_yaw(&mut self, meas_rad: f64, std_rad: f64) {
        if !meas_rad.is_finite() || !self.absolute() {
            return;
        }
        let var = self.out.variance[8];
        let k = var / (var + std_rad.max(1e-4).powi(2));
        let innovation = wrap_pi(meas_rad - self.out.rpy_rad[2]);
        self.abs_yaw_off = wrap_pi(self.abs_yaw_off + k * innovation);
        self.out.rpy_rad[2] = wrap_pi(self.out.rpy_rad[2] + k * innovation);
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
            if self.absolute() {
                self.abs_offset[i] += k * innovation;
                self.out.position_m[i] += k * innovation;
                self.vel_err[i] *= 1.0 - k;
            } else if i == 2 {
                self.z_est += k * innovation;
                self.out.position_m[2] = self.z_est;
            } else {
                self.offset[i] += k * innovation;
                self.out.position_m[i] += k * innovation;
            }
            let settling = var - self.var_proc[i];
            self.var_proc[i] = (self.var_proc[i] - k * var).max(0.0);
            self.out.variance[i] = settling + self.var_proc[i];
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

    type Fix<'a> = dyn Fn(&mut Estimator, &Physics) + 'a;

    /// Hover (on the spot, airborne) for `ms` milliseconds from `t0`, with `fix` called every
    /// 20 ms (an external pose at 50 Hz) if given.
    fn hover(
        est: &mut Estimator,
        ph: &mut Physics,
        rng: &mut SimRng,
        t0: u64,
        ms: u64,
        fix: Option<&Fix<'_>>,
    ) {
        ph.body.on_ground = false;
        ph.body.p.z = 0.5;
        let mut s = Sensors::default();
        for k in t0..t0 + ms {
            s = est.sense(k, ph, rng, &s);
            est.update(k, 1e-3, ph);
            if let (Some(f), true) = (fix, k % 20 == 0) {
                f(est, ph);
            }
        }
    }

    fn error_m(est: &Estimator, ph: &Physics) -> f64 {
        (0..3)
            .map(|i| (est.out.position_m[i] - ph.body.p[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    #[test]
    fn lighthouse_is_absolute_and_drifts_once_the_base_stations_are_gone() {
        let mut ph = physics_at(0.4, -0.3, 0.0);
        let mut est =
            Estimator::with_deck(NoiseConfig::default(), &ph, PositioningDeck::Lighthouse);
        let mut rng = SimRng::new(3, "cf", "noise");
        // No origin written: the estimate starts at 0 and the fixes bring it to the truth.
        est.set_lighthouse(true, 0.003, 0.005);
        hover(&mut est, &mut ph, &mut rng, 0, 30_000, None);
        let e = error_m(&est, &ph);
        assert!(e < 0.01, "with base stations in view after 30 s: {e:.4} m");
        assert!(est.out.variance[0] < 1e-3, "{:?}", est.out.variance);
        est.set_lighthouse(false, 0.003, 0.005);
        hover(&mut est, &mut ph, &mut rng, 30_000, 5_000, None);
        let e = error_m(&est, &ph);
        assert!(e > 0.02, "5 s without fixes drifts: {e:.4} m");
        assert!(est.out.variance[0] > 0.04, "{:?}", est.out.variance);
    }

    #[test]
    fn markers_only_follow_external_poses_and_drift_without_them() {
        let mut ph = physics_at(-0.7, 0.2, 0.3);
        let mut est = Estimator::with_deck(NoiseConfig::default(), &ph, PositioningDeck::Markers);
        let mut rng = SimRng::new(4, "cf", "noise");
        let pose = |e: &mut Estimator, ph: &Physics| {
            let p = ph.body.p;
            e.external_position([p.x, p.y, p.z], 0.01);
            e.external_yaw(ph.body.q.euler_angles().2, 4.5e-3);
        };
        hover(&mut est, &mut ph, &mut rng, 0, 20_000, Some(&pose));
        let e = error_m(&est, &ph);
        assert!(e < 0.01, "at 50 Hz of poses: {e:.4} m");
        assert!(
            (est.out.rpy_rad[2] - 0.3).abs() < 0.01,
            "yaw from the quaternion"
        );
        hover(&mut est, &mut ph, &mut rng, 20_000, 5_000, None);
        let e = error_m(&est, &ph);
        assert!(
            e > 0.02,
            "stale poses: the estimate only predicts: {e:.4} m"
        );
    }
}
