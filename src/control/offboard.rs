//! The host-side off-board controller (seed Section 4.3.1, Figure 4.6): LQR (4.12) on the
//! hover model (4.7a), optionally with integral action (LQI), feed-forward hover thrust,
//! saturation and anti-windup. Pure computation: one [`OffboardLqr::step`] per control tick.
//!
//! Input: measured position and velocity (m, m/s, world frame x forward, y left, z up),
//! Euler angles [roll, pitch, yaw] (rad), reference position and yaw, tick length dt (s).
//! Output: total thrust (N) and rate commands (rad/s) — see [`RateThrust`].
//!
//! Each reference is a new equilibrium: δs = s − s⁰ with s⁰ = [p_ref, 0, 0, 0, ψ_ref], and
//! δu = −K δs (4.12). The hover model is linearised at yaw 0, so position, velocity and
//! integral errors are rotated into the heading frame (world rotated by the measured yaw)
//! first; the gains then hold at any yaw. The LQR's rate inputs are Euler-angle rates (equal
//! to body rates at hover); roll/pitch are mapped to body rates with T(ψ) of (4.2) because
//! the firmware's rate loop tracks the gyro, while yaw stays an Euler-angle rate because the
//! firmware integrates it into a yaw-angle setpoint. Feed-forward thrust is mg/(cos φ cos θ),
//! i.e. (4.5) with the tilt's loss of vertical thrust compensated.
//!
//! Driven by the planner, the reference is either the plan's state (the mission's default:
//! position, velocity, tilt, and the tilt rate as input feed-forward u_ref, so that
//! u = u_ref − K δs and a trajectory of (4.7a) is followed with δs = 0) or, with
//! `[mpc] offboard_loop_model`, a reference point integrating the planner's velocity input
//! ([`VelocityReference`]); [`planning_model`] is the planning model of that loop
//! ([`crate::model::offboard_loop`]).
//!
//! LQI (beyond the seed): the state is augmented with ζ = ∫(p − p_ref) dt, which removes
//! the steady-state error the seed reports in Figure 4.7. Anti-windup: conditional
//! integration — an axis integrates only while its speed is below `integral_speed_band_mps`
//! (the errors LQI removes are quasi-static; this keeps reference steps from winding it up)
//! and while integrating would not push a saturated output further — plus a clamp of |ζ| at
//! `integral_limit_ms`.

use nalgebra::{Complex, DMatrix, DVector};

use super::ControlError;
use super::config::LqrConfig;
use super::rpyt::RateThrust;
use crate::model::{
    CareSolution, c2d, care, eigenvalues, hover::idx as h, hover_model, spectral_radius,
};
use crate::vehicle::VehicleParams;

/// Measured state of one drone.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measured {
    /// Position, m, world frame.
    pub position_m: [f64; 3],
    /// Velocity, m/s, world frame.
    pub velocity_mps: [f64; 3],
    /// [roll, pitch, yaw], rad (ZYX Euler; pitch positive nose down).
    pub attitude_rad: [f64; 3],
}

/// Where the drone should be (and how fast it should be moving there).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Reference {
    /// Position, m, world frame.
    pub position_m: [f64; 3],
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Velocity feed-forward, m/s, world frame: zero to hover at `position_m` (each reference
    /// a new equilibrium, (4.12)); a planned trajectory's velocity to track it without lag.
    pub velocity_mps: [f64; 3],
    /// Attitude feed-forward [roll, pitch], rad, in the estimator's Euler convention: zero
    /// to hover; a planned trajectory's tilt (the attitude its accelerations need).
    pub attitude_rad: [f64; 2],
    /// Attitude-rate feed-forward [roll, pitch], rad/s (Euler-angle rates): zero to hover; a
    /// planned trajectory's tilt rate, the input (4.7a) needs to follow its tilt.
    pub attitude_rate_radps: [f64; 2],
}

/// Outcome of one tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OffboardStatus {
    /// Unsaturated LQR/LQI command.
    Tracking,
    /// At least one output was clipped to its limit.
    Saturated,
    /// Non-finite (or absurd, |value| ≥ 1e6) measurement, reference or dt, or a negative
    /// dt: the command is hover thrust, zero rates, and the integrators are left untouched.
    InvalidInput,
}

/// Command and status of one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffboardOutput {
    pub command: RateThrust,
    pub status: OffboardStatus,
    /// Which outputs hit their limit: [thrust, roll rate, pitch rate, yaw rate].
    pub saturated: [bool; 4],
}

/// The LQR design of a configuration: (augmented) hover model, weights, Riccati solution.
#[derive(Clone, Debug)]
pub struct LqrDesign {
    /// State names of the design model (9, or 12 with LQI).
    pub states: Vec<&'static str>,
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
    /// P, K (4 × n), iterations, residual.
    pub solution: CareSolution,
    /// Eigenvalues of A − BK (continuous time).
    pub closed_loop: Vec<Complex<f64>>,
    /// Spectral radius of the loop sampled at `rate_hz` (ZOH plant, K applied each tick).
    pub sampled_spectral_radius: f64,
}

/// Names of the integral states added by LQI.
pub const INTEGRAL_STATES: [&str; 3] = ["int_x_ms", "int_y_ms", "int_z_ms"];

/// Build and solve the LQR (4.12) (or LQI) of `cfg` on the hover model of `vehicle`.
pub fn design(vehicle: &VehicleParams, cfg: &LqrConfig) -> Result<LqrDesign, ControlError> {
    let mut problems = Vec::new();
    cfg.validate("lqr", &mut problems);
    if !problems.is_empty() {
        return Err(ControlError::Config(problems));
    }
    let hover = hover_model(vehicle);
    let n = if cfg.integral { 12 } else { 9 };
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut b = DMatrix::<f64>::zeros(n, 4);
    a.view_mut((0, 0), (9, 9)).copy_from(&hover.a);
    b.view_mut((0, 0), (9, 4)).copy_from(&hover.b);
    let mut q_diag: Vec<f64> = cfg
        .q_position
        .iter()
        .chain(&cfg.q_velocity)
        .chain(&cfg.q_attitude)
        .copied()
        .collect();
    let mut states = hover.states.clone();
    if cfg.integral {
        for i in 0..3 {
            a[(9 + i, i)] = 1.0; // ζ̇ = p − p_ref
        }
        q_diag.extend(cfg.q_integral);
        states.extend(INTEGRAL_STATES);
    }
    let q = DMatrix::from_diagonal(&DVector::from_vec(q_diag));
    let r_diag = [cfg.r_thrust, cfg.r_rate[0], cfg.r_rate[1], cfg.r_rate[2]];
    let r = DMatrix::from_diagonal(&DVector::from_row_slice(&r_diag));
    let solution = care(&a, &b, &q, &r)?;
    let a_cl = &a - &b * &solution.k;
    let closed_loop = eigenvalues(&a_cl)?;
    let (a_d, b_d) = c2d(&a, &b, cfg.period_s())?;
    let sampled_spectral_radius = spectral_radius(&(a_d - b_d * &solution.k))?;
    Ok(LqrDesign {
        states,
        a,
        b,
        q,
        r,
        solution,
        closed_loop,
        sampled_spectral_radius,
    })
}

/// The planning model (6.9)–(6.11) of the off-board loop of `cfg` driven by velocity
/// references through [`VelocityReference`] ([`crate::model::offboard_loop`]), discretised
/// with step `t_s` seconds: what the planner predicts with in off-board mode.
pub fn planning_model(
    vehicle: &VehicleParams,
    cfg: &LqrConfig,
    t_s: f64,
) -> Result<crate::model::OffboardPlanningModel, ControlError> {
    let d = design(vehicle, cfg)?;
    Ok(crate::model::offboard_planning_model(
        vehicle,
        &d.solution.k,
        t_s,
    )?)
}

/// The LQR's reference when the planner flies the drone off-board by velocity references
/// u = [vx_ref, vy_ref] (6.11): a reference point p_r that integrates them (ṗ_r = u, Euler
/// at the control tick), the reference velocity u, level attitude, height and yaw held — the
/// loop [`crate::model::offboard_loop`] models. Starts at the drone's position when first
/// stepped after a [`Self::reset`]. (A step of u steps the velocity error: the rate command
/// jumps by K_v·Δu, at the planner's 0.7 m/s steps up to the rate limit.)
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VelocityReference {
    position_m: Option<[f64; 2]>,
}

impl VelocityReference {
    /// Forget the reference point (the planner stopped driving the drone).
    pub fn reset(&mut self) {
        self.position_m = None;
    }

    /// The reference point p_r, m, world frame (`None`: not driven).
    pub fn position_m(&self) -> Option<[f64; 2]> {
        self.position_m
    }

    /// The reference for this tick (from `from_m`, the drone's x/y position, m, if not
    /// driven yet), then p_r advanced by `velocity_mps`·`dt_s`. Non-finite velocities or dt
    /// hold p_r.
    pub fn step(
        &mut self,
        from_m: [f64; 2],
        velocity_mps: [f64; 2],
        z_m: f64,
        yaw_rad: f64,
        dt_s: f64,
    ) -> Reference {
        let p = *self.position_m.get_or_insert(from_m);
        let ok = velocity_mps.iter().all(|v| v.is_finite()) && dt_s.is_finite() && dt_s >= 0.0;
        let v = if ok { velocity_mps } else { [0.0; 2] };
        self.position_m = Some([p[0] + v[0] * dt_s, p[1] + v[1] * dt_s]);
        Reference {
            position_m: [p[0], p[1], z_m],
            yaw_rad,
            velocity_mps: [v[0], v[1], 0.0],
            ..Default::default()
        }
    }
}

/// The off-board LQR/LQI controller of one drone.
#[derive(Clone, Debug)]
pub struct OffboardLqr {
    cfg: LqrConfig,
    k: DMatrix<f64>,
    weight_n: f64,
    integral_ms: [f64; 3],
}

impl OffboardLqr {
    /// Design the controller; fails on an invalid configuration, a hover thrust outside the
    /// thrust bounds, or a Riccati equation without a stabilising solution.
    pub fn new(vehicle: &VehicleParams, cfg: &LqrConfig) -> Result<Self, ControlError> {
        let weight_n = vehicle.hover_thrust_n();
        if !(cfg.thrust_min_n < weight_n && weight_n < cfg.thrust_max_n) {
            return Err(ControlError::HoverOutsideBounds {
                hover_n: weight_n,
                min_n: cfg.thrust_min_n,
                max_n: cfg.thrust_max_n,
            });
        }
        let d = design(vehicle, cfg)?;
        Ok(Self {
            cfg: cfg.clone(),
            k: d.solution.k,
            weight_n,
            integral_ms: [0.0; 3],
        })
    }

    /// The feedback gain K (4 × 9, or 4 × 12 with LQI), u = −K δs.
    pub fn gain(&self) -> &DMatrix<f64> {
        &self.k
    }

    /// The configuration the controller was built from.
    pub fn config(&self) -> &LqrConfig {
        &self.cfg
    }

    /// Integral states ∫(p − p_ref) dt, m·s, world frame.
    pub fn integral_ms(&self) -> [f64; 3] {
        self.integral_ms
    }

    /// Forget the integral action (e.g. before take-off).
    pub fn reset(&mut self) {
        self.integral_ms = [0.0; 3];
    }

    fn hover_command(&self) -> RateThrust {
        RateThrust {
            thrust_n: self.weight_n,
            ..RateThrust::default()
        }
    }

    /// One control tick of length `dt_s` seconds.
    pub fn step(&mut self, meas: &Measured, reference: &Reference, dt_s: f64) -> OffboardOutput {
        let finite = meas
            .position_m
            .iter()
            .chain(&meas.velocity_mps)
            .chain(&meas.attitude_rad)
            .chain(&reference.position_m)
            .chain(&reference.velocity_mps)
            .chain(&reference.attitude_rad)
            .chain(&reference.attitude_rate_radps)
            .chain([&reference.yaw_rad, &dt_s])
            // Finite and physically possible (so no product below can overflow).
            .all(|v| v.is_finite() && v.abs() < 1e6);
        if !finite || dt_s < 0.0 {
            return OffboardOutput {
                command: self.hover_command(),
                status: OffboardStatus::InvalidInput,
                saturated: [false; 4],
            };
        }
        let [roll, pitch, yaw] = meas.attitude_rad;
        let (sy, cy) = yaw.sin_cos();
        // World → heading frame (rotate by −yaw).
        let to_heading = |v: [f64; 3]| [cy * v[0] + sy * v[1], -sy * v[0] + cy * v[1], v[2]];
        let lim = self.cfg.max_position_error_m;
        let e_p = to_heading([0, 1, 2].map(|i| meas.position_m[i] - reference.position_m[i]))
            .map(|e| e.clamp(-lim, lim));
        let v_h = to_heading(meas.velocity_mps);
        let v_ref_h = to_heading(reference.velocity_mps);
        let zeta_h = to_heading(self.integral_ms);
        let yaw_err = wrap_pi(yaw - reference.yaw_rad);
        let mut ds = DVector::<f64>::zeros(self.k.ncols());
        for i in 0..3 {
            ds[h::X + i] = e_p[i];
            ds[h::VX + i] = v_h[i] - v_ref_h[i];
        }
        ds[h::ROLL] = roll - reference.attitude_rad[0];
        ds[h::PITCH] = pitch - reference.attitude_rad[1];
        ds[h::YAW] = yaw_err;
        if self.cfg.integral {
            for i in 0..3 {
                ds[9 + i] = zeta_h[i];
            }
        }
        // (4.12): δu = −K δs; u = u⁰ + δu with the tilt-compensated hover thrust.
        let du = -(&self.k * &ds);
        let tilt = (roll.cos() * pitch.cos()).max(0.5);
        let thrust_raw = self.weight_n / tilt + du[0];
        // Euler-rate commands → body rates for roll/pitch via ω = T(ψ) ψ̇ (4.2).
        // Plus the reference's tilt rates: u = u_ref − K δs along a planned trajectory.
        let (d_roll, d_pitch, d_yaw) = (
            du[1] + reference.attitude_rate_radps[0],
            du[2] + reference.attitude_rate_radps[1],
            du[3],
        );
        let (sr, cr, sp, cp) = (roll.sin(), roll.cos(), pitch.sin(), pitch.cos());
        let raw = [
            thrust_raw,
            d_roll - sp * d_yaw,
            cr * d_pitch + sr * cp * d_yaw,
            d_yaw,
        ];
        let lo = [
            self.cfg.thrust_min_n,
            -self.cfg.max_rate_radps[0],
            -self.cfg.max_rate_radps[1],
            -self.cfg.max_rate_radps[2],
        ];
        let hi = [
            self.cfg.thrust_max_n,
            self.cfg.max_rate_radps[0],
            self.cfg.max_rate_radps[1],
            self.cfg.max_rate_radps[2],
        ];
        let out: [f64; 4] = [0, 1, 2, 3].map(|j| raw[j].clamp(lo[j], hi[j]));
        let high = [0, 1, 2, 3].map(|j| raw[j] >= hi[j]);
        let low = [0, 1, 2, 3].map(|j| raw[j] <= lo[j]);
        if self.cfg.integral {
            self.integrate(e_p, v_h, dt_s.min(0.1), high, low, yaw);
        }
        let saturated = [0, 1, 2, 3].map(|j| high[j] || low[j]);
        OffboardOutput {
            command: RateThrust {
                thrust_n: out[0],
                roll_rate_radps: out[1],
                pitch_rate_radps: out[2],
                yaw_rate_radps: out[3],
            },
            status: if saturated.iter().any(|s| *s) {
                OffboardStatus::Saturated
            } else {
                OffboardStatus::Tracking
            },
            saturated,
        }
    }

    /// Conditional integration of the heading-frame error `e_h` (speeds `v_h`), then the clamp.
    fn integrate(
        &mut self,
        e_h: [f64; 3],
        v_h: [f64; 3],
        dt_s: f64,
        high: [bool; 4],
        low: [bool; 4],
        yaw: f64,
    ) {
        let mut dz_h = e_h.map(|e| e * dt_s);
        for (i, dz) in dz_h.iter_mut().enumerate() {
            if v_h[i].abs() >= self.cfg.integral_speed_band_mps {
                *dz = 0.0;
                continue;
            }
            // Change of each output this increment would cause: −K[j, ζ_i]·dζ_i.
            let pushes_further = (0..4).any(|j| {
                let du = -self.k[(j, 9 + i)] * *dz;
                (high[j] && du > 0.0) || (low[j] && du < 0.0)
            });
            if pushes_further {
                *dz = 0.0;
            }
        }
        let (sy, cy) = yaw.sin_cos();
        let dz_w = [
            cy * dz_h[0] - sy * dz_h[1],
            sy * dz_h[0] + cy * dz_h[1],
            dz_h[2],
        ];
        let lim = self.cfg.integral_limit_ms;
        for (z, dz) in self.integral_ms.iter_mut().zip(dz_w) {
            *z = (*z + dz).clamp(-lim, lim);
        }
    }
}

/// Wrap an angle to (−π, π].
fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_the_short_way_round() {
        assert!((wrap_pi(3.5) - (3.5 - std::f64::consts::TAU)).abs() < 1e-12);
        assert!((wrap_pi(-0.2) + 0.2).abs() < 1e-12);
    }

    #[test]
    fn invalid_input_gives_hover_and_keeps_integrators() {
        let v = VehicleParams::default();
        let mut c = OffboardLqr::new(&v, &LqrConfig::default()).unwrap();
        let meas = Measured {
            position_m: [f64::NAN, 0.0, 0.0],
            ..Measured::default()
        };
        let out = c.step(&meas, &Reference::default(), 0.01);
        assert_eq!(out.status, OffboardStatus::InvalidInput);
        assert!((out.command.thrust_n - v.hover_thrust_n()).abs() < 1e-12);
        assert_eq!(c.integral_ms(), [0.0; 3]);
    }

    #[test]
    fn hover_outside_thrust_bounds_is_an_error() {
        let cfg = LqrConfig {
            thrust_max_n: 0.2,
            ..LqrConfig::default()
        };
        assert!(matches!(
            OffboardLqr::new(&VehicleParams::default(), &cfg),
            Err(ControlError::HoverOutsideBounds { .. })
        ));
    }
    /// A trajectory of the hover model (4.7a) driven by a pitch rate u_ref(t): with its tilt
    /// rate fed forward the LQR follows it with δs = 0 from the start (only the thrust's
    /// tilt compensation and the rate mapping are not linear); without, the tilt lags and
    /// so does the position.
    #[test]
    fn rate_feed_forward_follows_a_hover_model_trajectory() {
        let v = VehicleParams::default();
        let cfg = LqrConfig::default();
        let hover = hover_model(&v);
        let dt = cfg.period_s();
        let sub = 10;
        let u_ref = |t: f64| 0.3 * (std::f64::consts::PI * t).cos(); // rad/s
        let worst_x_error = |feed_forward: bool| {
            let mut c = OffboardLqr::new(&v, &cfg).unwrap();
            let (mut s, mut r) = (DVector::<f64>::zeros(9), DVector::<f64>::zeros(9));
            let mut worst: f64 = 0.0;
            for n in 0..200 {
                let t = n as f64 * dt;
                let reference = Reference {
                    position_m: [r[h::X], r[h::Y], r[h::Z]],
                    velocity_mps: [r[h::VX], r[h::VY], r[h::VZ]],
                    attitude_rad: [r[h::ROLL], r[h::PITCH]],
                    attitude_rate_radps: [0.0, if feed_forward { u_ref(t) } else { 0.0 }],
                    yaw_rad: 0.0,
                };
                let meas = Measured {
                    position_m: [s[h::X], s[h::Y], s[h::Z]],
                    velocity_mps: [s[h::VX], s[h::VY], s[h::VZ]],
                    attitude_rad: [s[h::ROLL], s[h::PITCH], s[h::YAW]],
                };
                let out = c.step(&meas, &reference, dt);
                assert_eq!(out.status, OffboardStatus::Tracking);
                let cmd = out.command;
                let du = DVector::from_row_slice(&[
                    cmd.thrust_n - v.hover_thrust_n(),
                    cmd.roll_rate_radps,
                    cmd.pitch_rate_radps,
                    cmd.yaw_rate_radps,
                ]);
                let mut ur = DVector::<f64>::zeros(4);
                ur[h::U_RATE_Y] = u_ref(t);
                // Both held over the tick (zero-order hold), Euler at dt / sub.
                for _ in 0..sub {
                    s += (&hover.a * &s + &hover.b * &du) * (dt / sub as f64);
                    r += (&hover.a * &r + &hover.b * &ur) * (dt / sub as f64);
                }
                worst = worst.max((s[h::X] - r[h::X]).abs());
            }
            // The trajectory really moves: 2 s at up to 0.6 m/s.
            assert!(r[h::X] > 0.5, "x_ref {}", r[h::X]);
            worst
        };
        let (with, without) = (worst_x_error(true), worst_x_error(false));
        eprintln!(
            "worst x error over 2 s: {with:.5} m with the rate fed forward, {without:.5} m without"
        );
        assert!(with < 1e-3, "with the rate fed forward: {with:.4} m");
        assert!(
            without > 5.0 * with,
            "without {without:.4} m, with {with:.4} m"
        );
    }
}
