//! The stock firmware's PID cascade (`controller_pid.c`, `position_controller_pid.c`,
//! `attitude_pid_controller.c`, `pid.c`) and the legacy quadrotor mixer, in the firmware's
//! units: position m → velocity m/s (100 Hz) → roll/pitch deg and thrust (16-bit) → body
//! rates deg/s (500 Hz) → int16 roll/pitch/yaw commands → four 16-bit motor commands.
//! x/y loops run in the yaw-rotated body frame; pitch uses the legacy sign (positive = nose
//! up), so the pitch-rate loop measures `−gyro.y`. The mixer is in [`super::mixer`]. PID derivative terms act on the
//! measurement, integrals are clamped to `i_limit` before the gain, as in `pid.c`. The yaw
//! attitude loop wraps both its error and its derivative's measurement step at ±180°
//! (`pid.c` `pidUpdate(…, isYawAngle = true)`, called so by `attitude_pid_controller.c`), so a
//! drone facing −x sees no spike when its yaw estimate crosses ±180°. The position and
//! velocity loops low-pass their D terms (20 Hz second-order at 100 Hz,
//! `position_controller_pid.c` with `platform_defaults.h` `PID_*_FILT_ENABLE/CUTOFF`); the
//! attitude and rate loops do not (`ATTITUDE_LPF_ENABLE`, `ATTITUDE_RATE_LPF_ENABLE` false).
//!
//! Every limit that comes from a parameter is applied the way the firmware's `constrain`
//! (`num.c`: `fminf(max, fmaxf(min, v))`) does, which never fails: a client may write any
//! value (NaN, negative, huge) and the cascade keeps running, as on the real drone.
//!
//! The seed's Table 1 gains are the defaults (see [`crate::vehicle::FirmwareGains`]); the
//! live values come from the parameter store on every update.

use crate::vehicle::FirmwareGains;

use super::filter::Lpf2p;
use super::params::{P, ParamStore};
use super::setpoint::{Mode, Modes, Setpoint};

/// Attitude/rate loop period (500 Hz) and position/velocity loop period (100 Hz), s.
pub const ATTITUDE_DT_S: f64 = 1.0 / 500.0;
pub const POSITION_DT_S: f64 = 1.0 / 100.0;
const VEL_MAX_OVERHEAD: f64 = 1.10;
const RP_LIMIT_OVERHEAD: f64 = 1.10;
/// D-term low-pass of the position and velocity loops: sampled at `POSITION_RATE`, cut-off
/// `PID_POS_XY_FILT_CUTOFF` = `PID_POS_Z_FILT_CUTOFF` = `PID_VEL_XY_FILT_CUTOFF` =
/// `PID_VEL_Z_FILT_CUTOFF` = 20 Hz, all enabled (`platform_defaults.h`).
pub const POSITION_D_FILTER_SAMPLE_HZ: f64 = 100.0;
pub const POSITION_D_FILTER_CUTOFF_HZ: f64 = 20.0;

/// The firmware's `constrain` (`num.c`): `fminf(max, fmaxf(min, v))`. Unlike `f64::clamp`
/// it cannot panic: with `min > max` it returns `max`, NaN bounds are ignored, a NaN value
/// gives `min`.
pub fn constrain(v: f64, min: f64, max: f64) -> f64 {
    v.max(min).min(max)
}

/// `±180°` wrap applied once, as `pid.c` does for the yaw error and measurement step.
fn wrap_once_deg(a: f64) -> f64 {
    if a > 180.0 {
        a - 360.0
    } else if a < -180.0 {
        a + 360.0
    } else {
        a
    }
}

/// One loop's gains; `limit_*` of 0 means "no limit", as in the firmware.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Gains {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    pub i_limit: f64,
    pub output_limit: f64,
}

/// A PID loop's memory (`PidObject`), with its optional D-term low-pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct Pid {
    integ: f64,
    prev_measured: f64,
    /// D-term filter design (sample Hz, cut-off Hz) and state, when enabled.
    d_filter: Option<(f64, f64, Lpf2p)>,
}

impl Pid {
    /// A loop whose D term is low-passed (`pidInit(…, enableDFilter = true)`).
    pub fn with_d_filter(sample_hz: f64, cutoff_hz: f64) -> Self {
        Self {
            d_filter: Some((sample_hz, cutoff_hz, Lpf2p::new(sample_hz, cutoff_hz))),
            ..Self::default()
        }
    }

    /// One update (`pidUpdate`); `error` is `desired − measured`. With `yaw_angle` the error
    /// and the measurement step are wrapped at ±180° (`pid.c`: "take care of spikes when
    /// crossing 180deg <-> -180deg").
    pub fn update(
        &mut self,
        g: &Gains,
        error: f64,
        measured: f64,
        dt: f64,
        yaw_angle: bool,
    ) -> f64 {
        let mut error = error;
        let mut delta = -(measured - self.prev_measured);
        if yaw_angle {
            error = wrap_once_deg(error);
            delta = wrap_once_deg(delta);
        }
        let mut deriv = delta / dt;
        if let Some((_, _, f)) = &mut self.d_filter {
            deriv = f.apply(deriv);
        }
        if deriv.is_nan() {
            deriv = 0.0;
        }
        self.integ += error * dt;
        if g.i_limit != 0.0 {
            self.integ = constrain(self.integ, -g.i_limit, g.i_limit);
        }
        let mut out = g.kp * error + g.kd * deriv + g.ki * self.integ;
        if g.output_limit != 0.0 {
            out = constrain(out, -g.output_limit, g.output_limit);
        }
        self.prev_measured = measured;
        out
    }

    /// `pidReset`: integral and derivative memory (the D filter keeps its state).
    pub fn reset(&mut self, actual: f64) {
        self.integ = 0.0;
        self.prev_measured = actual;
    }

    /// `filterReset`: re-initialise the D filter (zeroed delay elements).
    pub fn reset_filter(&mut self) {
        if let Some((sample_hz, cutoff_hz, f)) = &mut self.d_filter {
            *f = Lpf2p::new(*sample_hz, *cutoff_hz);
        }
    }
}

/// What the cascade needs of the state estimate: estimator frame, m, m/s, deg (legacy pitch).
#[derive(Clone, Copy, Debug, Default)]
pub struct ControlState {
    pub position_m: [f64; 3],
    pub velocity_mps: [f64; 3],
    pub attitude_deg: [f64; 3],
}

/// Controller output: thrust (16-bit units) and int16 roll/pitch/yaw commands (yaw already
/// negated for the mixer, as `controller_pid.c` does).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Control {
    pub thrust: f64,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

fn cap_angle_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

/// `saturateSignedInt16` (`attitude_pid_controller.c`); NaN (undefined in C) gives 0.
fn sat_i16(v: f64) -> f64 {
    if v.is_nan() {
        return 0.0;
    }
    v.clamp(-32767.0, 32767.0).trunc()
}

/// The cascade's memory and outputs (some are logged).
#[derive(Clone, Debug)]
pub struct PidController {
    pos: [Pid; 3],
    vel: [Pid; 3],
    att: [Pid; 3],
    rate: [Pid; 3],
    prev_modes: Option<Modes>,
    /// Attitude setpoint, deg (legacy pitch).
    pub attitude_desired_deg: [f64; 3],
    pub rate_desired_dps: [f64; 3],
    pub actuator_thrust: f64,
    /// Position and velocity targets of the position loop (body-yaw frame for x/y).
    pub position_target: [f64; 3],
    pub velocity_target: [f64; 3],
    pub control: Control,
}

/// Gains of every loop and the limits, read from the parameter store.
struct Cascade {
    pos: [Gains; 3],
    vel: [Gains; 3],
    att: [Gains; 3],
    rate: [Gains; 3],
    thrust_base: f64,
    thrust_min: f64,
    thrust_scale: f64,
    rp_limit: [f64; 2],
    yaw_max_delta: f64,
}

impl Cascade {
    fn read(s: &ParamStore, fw: &FirmwareGains) -> Self {
        let g = |kp: P, ki: P, kd: P, i_limit: f64, output_limit: f64| Gains {
            kp: s.f(kp),
            ki: s.f(ki),
            kd: s.f(kd),
            i_limit,
            output_limit,
        };
        let (r_limit, p_limit) = (s.f(P::PosRLimit), s.f(P::PosPLimit));
        let vz_max = s.f(P::PosZVelMax).max(0.5);
        Self {
            pos: [
                g(
                    P::PosXKp,
                    P::PosXKi,
                    P::PosXKd,
                    fw.pos_xy.i_limit,
                    s.f(P::PosXVelMax) * VEL_MAX_OVERHEAD,
                ),
                g(
                    P::PosYKp,
                    P::PosYKi,
                    P::PosYKd,
                    fw.pos_xy.i_limit,
                    s.f(P::PosYVelMax) * VEL_MAX_OVERHEAD,
                ),
                g(
                    P::PosZKp,
                    P::PosZKi,
                    P::PosZKd,
                    fw.pos_z.i_limit,
                    vz_max * VEL_MAX_OVERHEAD,
                ),
            ],
            vel: [
                g(
                    P::VelXKp,
                    P::VelXKi,
                    P::VelXKd,
                    fw.vel_xy.i_limit,
                    p_limit * RP_LIMIT_OVERHEAD,
                ),
                g(
                    P::VelYKp,
                    P::VelYKi,
                    P::VelYKd,
                    fw.vel_xy.i_limit,
                    r_limit * RP_LIMIT_OVERHEAD,
                ),
                g(
                    P::VelZKp,
                    P::VelZKi,
                    P::VelZKd,
                    fw.vel_z.i_limit,
                    65535.0 / 2.0 / fw.thrust_scale,
                ),
            ],
            att: [
                g(
                    P::AttRollKp,
                    P::AttRollKi,
                    P::AttRollKd,
                    fw.att_rp.i_limit,
                    0.0,
                ),
                g(
                    P::AttPitchKp,
                    P::AttPitchKi,
                    P::AttPitchKd,
                    fw.att_rp.i_limit,
                    0.0,
                ),
                g(
                    P::AttYawKp,
                    P::AttYawKi,
                    P::AttYawKd,
                    fw.att_yaw.i_limit,
                    0.0,
                ),
            ],
            rate: [
                g(
                    P::RateRollKp,
                    P::RateRollKi,
                    P::RateRollKd,
                    fw.rate_rp.i_limit,
                    0.0,
                ),
                g(
                    P::RatePitchKp,
                    P::RatePitchKi,
                    P::RatePitchKd,
                    fw.rate_rp.i_limit,
                    0.0,
                ),
                g(
                    P::RateYawKp,
                    P::RateYawKi,
                    P::RateYawKd,
                    fw.rate_yaw.i_limit,
                    0.0,
                ),
            ],
            thrust_base: s.f(P::PosThrustBase),
            thrust_min: s.f(P::PosThrustMin),
            thrust_scale: fw.thrust_scale,
            rp_limit: [r_limit, p_limit],
            yaw_max_delta: s.f(P::AttYawMaxDelta),
        }
    }
}

impl Default for PidController {
    fn default() -> Self {
        let filtered = Pid::with_d_filter(POSITION_D_FILTER_SAMPLE_HZ, POSITION_D_FILTER_CUTOFF_HZ);
        Self {
            pos: [filtered; 3],
            vel: [filtered; 3],
            att: [Pid::default(); 3],
            rate: [Pid::default(); 3],
            prev_modes: None,
            attitude_desired_deg: [0.0; 3],
            rate_desired_dps: [0.0; 3],
            actuator_thrust: 0.0,
            position_target: [0.0; 3],
            velocity_target: [0.0; 3],
            control: Control::default(),
        }
    }
}

impl PidController {
    /// `controllerPidReinitialize`: every PID reset, the position/velocity D filters too.
    fn reset_all(&mut self, st: &ControlState) {
        for i in 0..3 {
            self.pos[i].reset(st.position_m[i]);
            self.pos[i].reset_filter();
            self.vel[i].reset(0.0);
            self.vel[i].reset_filter();
            self.att[i].reset(st.attitude_deg[i]);
            self.rate[i].reset(0.0);
        }
        self.attitude_desired_deg[0] = st.attitude_deg[0];
        self.attitude_desired_deg[1] = st.attitude_deg[1];
    }

    /// One 1 kHz controller call (`tick` = ms since boot); the loops run at their rates.
    pub fn update(
        &mut self,
        tick: u64,
        sp: &Setpoint,
        st: &ControlState,
        gyro_dps: [f64; 3],
        params: &ParamStore,
        fw: &FirmwareGains,
    ) -> Control {
        let c = Cascade::read(params, fw);
        if self.prev_modes != Some(sp.mode) {
            self.prev_modes = Some(sp.mode);
            self.reset_all(st);
        }
        let attitude_tick = tick.is_multiple_of(2);
        if attitude_tick {
            let yaw = &mut self.attitude_desired_deg[2];
            if sp.mode.yaw == Mode::Velocity {
                *yaw = cap_angle_deg(*yaw + sp.attitude_rate_dps[2] * ATTITUDE_DT_S);
                if c.yaw_max_delta != 0.0 {
                    let delta = cap_angle_deg(*yaw - st.attitude_deg[2]);
                    if delta.abs() > c.yaw_max_delta {
                        *yaw = st.attitude_deg[2] + c.yaw_max_delta * delta.signum();
                    }
                }
            } else if sp.mode.yaw == Mode::Abs {
                *yaw = sp.attitude_deg[2];
            } else if sp.mode.quat == Mode::Abs {
                let [x, y, z, w] = sp.quat;
                *yaw = (2.0 * (w * z + x * y))
                    .atan2(1.0 - 2.0 * (y * y + z * z))
                    .to_degrees();
            }
            *yaw = cap_angle_deg(*yaw);
        }
        if tick.is_multiple_of(10) {
            self.position_loop(sp, st, &c);
        }
        if attitude_tick {
            if sp.mode.z == Mode::Disable {
                self.actuator_thrust = sp.thrust;
            }
            if sp.mode.x == Mode::Disable || sp.mode.y == Mode::Disable {
                self.attitude_desired_deg[0] = sp.attitude_deg[0];
                self.attitude_desired_deg[1] = sp.attitude_deg[1];
            }
            let d = ATTITUDE_DT_S;
            for i in 0..3 {
                // Yaw (i = 2) wraps error and D step (`attitudeControllerCorrectAttitudePID`
                // passes isYawAngle = true for yaw only).
                let error = self.attitude_desired_deg[i] - st.attitude_deg[i];
                self.rate_desired_dps[i] =
                    self.att[i].update(&c.att[i], error, st.attitude_deg[i], d, i == 2);
            }
            if sp.mode.roll == Mode::Velocity {
                self.rate_desired_dps[0] = sp.attitude_rate_dps[0];
            }
            if sp.mode.pitch == Mode::Velocity {
                self.rate_desired_dps[1] = sp.attitude_rate_dps[1];
            }
            let measured = [gyro_dps[0], -gyro_dps[1], gyro_dps[2]];
            let mut out = [0.0; 3];
            for i in 0..3 {
                let error = self.rate_desired_dps[i] - measured[i];
                out[i] = sat_i16(self.rate[i].update(&c.rate[i], error, measured[i], d, false));
            }
            self.control.roll = out[0];
            self.control.pitch = out[1];
            self.control.yaw = -out[2];
        }
        self.control.thrust = self.actuator_thrust;
        if self.control.thrust == 0.0 {
            self.control = Control::default();
            self.reset_all(st);
            self.attitude_desired_deg[2] = st.attitude_deg[2];
        }
        self.control
    }

    fn position_loop(&mut self, sp: &Setpoint, st: &ControlState, c: &Cascade) {
        let dt = POSITION_DT_S;
        let (sy, cy) = st.attitude_deg[2].to_radians().sin_cos();
        let to_body = |x: f64, y: f64| (x * cy + y * sy, -x * sy + y * cy);
        let (sp_bx, sp_by) = to_body(sp.position_m[0], sp.position_m[1]);
        let (st_bx, st_by) = to_body(st.position_m[0], st.position_m[1]);
        let mut vel_sp = sp.velocity_mps;
        if !sp.velocity_body {
            let (bx, by) = to_body(sp.velocity_mps[0], sp.velocity_mps[1]);
            if sp.mode.x != Mode::Abs {
                vel_sp[0] = bx;
            }
            if sp.mode.y != Mode::Abs {
                vel_sp[1] = by;
            }
        }
        self.position_target = [sp_bx, sp_by, sp.position_m[2]];
        if sp.mode.x == Mode::Abs {
            vel_sp[0] = self.pos[0].update(&c.pos[0], sp_bx - st_bx, st_bx, dt, false);
        }
        if sp.mode.y == Mode::Abs {
            vel_sp[1] = self.pos[1].update(&c.pos[1], sp_by - st_by, st_by, dt, false);
        }
        if sp.mode.z == Mode::Abs {
            let z = st.position_m[2];
            vel_sp[2] = self.pos[2].update(&c.pos[2], sp.position_m[2] - z, z, dt, false);
        }
        self.velocity_target = vel_sp;
        // Velocity loop (seed Figure 4.4): body vx → pitch (negated), vy → roll (negated).
        let (st_bvx, st_bvy) = to_body(st.velocity_mps[0], st.velocity_mps[1]);
        let pitch = -self.vel[0].update(&c.vel[0], vel_sp[0] - st_bvx, st_bvx, dt, false);
        let roll = -self.vel[1].update(&c.vel[1], vel_sp[1] - st_bvy, st_bvy, dt, false);
        self.attitude_desired_deg[0] = constrain(roll, -c.rp_limit[0], c.rp_limit[0]);
        self.attitude_desired_deg[1] = constrain(pitch, -c.rp_limit[1], c.rp_limit[1]);
        // Height (seed Figure 4.3): vz → thrust = out × 1000 + thrustBase, floor thrustMin,
        // then saturated to 0 ..= 65535 (`velocityController`).
        let vz = st.velocity_mps[2];
        let raw = self.vel[2].update(&c.vel[2], vel_sp[2] - vz, vz, dt, false);
        let mut thrust = raw * c.thrust_scale + c.thrust_base;
        if thrust < c.thrust_min {
            thrust = c.thrust_min;
        }
        self.actuator_thrust = constrain(thrust, 0.0, 65535.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::codec::Generic;
    use crate::sim::setpoint::from_generic;

    #[test]
    fn pid_clamps_integral_before_gain_and_uses_measurement_derivative() {
        let g = Gains {
            kp: 1.0,
            ki: 10.0,
            kd: 0.5,
            i_limit: 0.1,
            output_limit: 0.0,
        };
        let mut pid = Pid::default();
        pid.reset(0.0);
        let out = pid.update(&g, 1.0, 0.0, 1.0, false);
        assert_eq!(out, 1.0 + 10.0 * 0.1);
        // Measurement moved up by 0.2 in 0.1 s: D = −0.5 × 2.
        let out = pid.update(&g, 1.0, 0.2, 0.1, false);
        assert!((out - (1.0 - 1.0 + 1.0)).abs() < 1e-12);
    }

    #[test]
    fn yaw_wraps_error_and_derivative_step_other_axes_do_not() {
        let g = Gains {
            kp: 0.0,
            ki: 0.0,
            kd: 1.0,
            i_limit: 0.0,
            output_limit: 0.0,
        };
        let mut yaw = Pid::default();
        yaw.reset(179.9);
        // 179.9° → −179.9° is a 0.2° turn, not −359.8° (`pid.c` isYawAngle).
        let out = yaw.update(&g, 0.0, -179.9, 0.002, true);
        assert!((out - -100.0).abs() < 1e-6, "{out}");
        let mut roll = Pid::default();
        roll.reset(179.9);
        let out = roll.update(&g, 0.0, -179.9, 0.002, false);
        assert!((out - 179_900.0).abs() < 1e-6, "{out}");
        let p = Gains {
            kp: 1.0,
            kd: 0.0,
            ..g
        };
        let mut yaw = Pid::default();
        assert!((yaw.update(&p, 350.0, 0.0, 0.002, true) - -10.0).abs() < 1e-9);
    }

    #[test]
    fn position_and_velocity_d_terms_are_low_passed_at_20_hz() {
        let g = Gains {
            kp: 0.0,
            ki: 0.0,
            kd: 1.0,
            i_limit: 0.0,
            output_limit: 0.0,
        };
        // A 1 m measurement step: unfiltered D = −100 at once; through the 20 Hz / 100 Hz
        // biquad the first sample is b0 × (−100) with b0 = Ω²/(1 + √2 Ω + Ω²),
        // Ω = tan(π · 20/100).
        let mut raw = Pid::default();
        assert!((raw.update(&g, 0.0, 1.0, POSITION_DT_S, false) + 100.0).abs() < 1e-9);
        let mut filtered =
            Pid::with_d_filter(POSITION_D_FILTER_SAMPLE_HZ, POSITION_D_FILTER_CUTOFF_HZ);
        let w = (std::f64::consts::PI * 0.2).tan();
        let b0 = w * w / (1.0 + std::f64::consts::SQRT_2 * w + w * w);
        let first = filtered.update(&g, 0.0, 1.0, POSITION_DT_S, false);
        assert!((first + 100.0 * b0).abs() < 1e-9, "{first}");
        // The cascade's position and velocity loops carry the filter, attitude/rate not.
        let c = PidController::default();
        assert!(c.pos.iter().chain(&c.vel).all(|p| p.d_filter.is_some()));
        assert!(c.att.iter().chain(&c.rate).all(|p| p.d_filter.is_none()));
    }

    #[test]
    fn constrain_never_panics_and_matches_fminf_fmaxf() {
        assert_eq!(constrain(5.0, -1.0, 1.0), 1.0);
        assert_eq!(constrain(0.5, 1.0, -1.0), -1.0, "min > max gives max");
        assert_eq!(constrain(f64::NAN, -1.0, 1.0), -1.0);
        assert_eq!(constrain(0.3, f64::NAN, f64::NAN), 0.3);
        // A negative roll/pitch limit from a parameter write no longer panics the cascade.
        let mut params = ParamStore::new(&FirmwareGains::default());
        params.set(P::PosRLimit, -5.0);
        params.set(P::PosXVelMax, -1.0);
        let mut pid = PidController::default();
        let sp = from_generic(&Generic::Hover {
            vx: 0.3,
            vy: 0.0,
            yaw_rate: 0.0,
            z: 0.5,
            legacy: false,
        });
        for tick in 0..50 {
            let c = pid.update(
                tick,
                &sp,
                &ControlState::default(),
                [0.0; 3],
                &params,
                &FirmwareGains::default(),
            );
            assert!(c.thrust.is_finite() && c.roll.is_finite());
        }
    }

    #[test]
    fn hover_setpoint_on_the_ground_asks_for_climb_thrust() {
        let params = ParamStore::new(&FirmwareGains::default());
        let mut pid = PidController::default();
        let sp = from_generic(&Generic::Hover {
            vx: 0.0,
            vy: 0.0,
            yaw_rate: 0.0,
            z: 0.5,
            legacy: false,
        });
        let st = ControlState::default();
        let mut ctl = Control::default();
        for tick in 0..10 {
            ctl = pid.update(tick, &sp, &st, [0.0; 3], &params, &FirmwareGains::default());
        }
        // z error 0.5 m → vz sp 1.0 (kp 2) + integral; thrust > base.
        assert!(ctl.thrust > 36000.0 + 20_000.0, "{ctl:?}");
        let m = super::super::mixer::mix(&ctl);
        assert!(m.iter().all(|&v| v == m[0]), "level: equal motors {m:?}");
    }
}
