//! The stock firmware's PID cascade (`controller_pid.c`, `position_controller_pid.c`,
//! `attitude_pid_controller.c`, `pid.c`) and the legacy quadrotor mixer, in the firmware's
//! units: position m → velocity m/s (100 Hz) → roll/pitch deg and thrust (16-bit) → body
//! rates deg/s (500 Hz) → int16 roll/pitch/yaw commands → four 16-bit motor commands.
//! x/y loops run in the yaw-rotated body frame; pitch uses the legacy sign (positive = nose
//! up), so the pitch-rate loop measures `−gyro.y`. The mixer is in [`super::mixer`]. PID derivative terms act on the
//! measurement, integrals are clamped to `i_limit` before the gain, as in `pid.c`.
//!
//! The seed's Table 1 gains are the defaults (see [`crate::vehicle::FirmwareGains`]); the
//! live values come from the parameter store on every update.

use crate::vehicle::FirmwareGains;

use super::params::{P, ParamStore};
use super::setpoint::{Mode, Modes, Setpoint};

/// Attitude/rate loop period (500 Hz) and position/velocity loop period (100 Hz), s.
pub const ATTITUDE_DT_S: f64 = 1.0 / 500.0;
pub const POSITION_DT_S: f64 = 1.0 / 100.0;
const VEL_MAX_OVERHEAD: f64 = 1.10;
const RP_LIMIT_OVERHEAD: f64 = 1.10;

/// One loop's gains; `limit_*` of 0 means "no limit", as in the firmware.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Gains {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    pub i_limit: f64,
    pub output_limit: f64,
}

/// `v` limited to `±|limit|`. Limits come from parameters a client may write with any
/// value (negative, NaN): `f64::clamp` would panic on those (found by tests/sim_fuzz.rs); a
/// NaN limit leaves `v` unlimited.
fn clamp_sym(v: f64, limit: f64) -> f64 {
    let l = limit.abs();
    v.max(-l).min(l)
}

/// A PID loop's memory.
#[derive(Clone, Copy, Debug, Default)]
pub struct Pid {
    integ: f64,
    prev_measured: f64,
}

impl Pid {
    /// One update; `error` is `desired − measured` unless overridden (yaw wraps it).
    pub fn update(&mut self, g: &Gains, error: f64, measured: f64, dt: f64) -> f64 {
        let deriv = -(measured - self.prev_measured) / dt;
        self.integ += error * dt;
        if g.i_limit != 0.0 {
            self.integ = clamp_sym(self.integ, g.i_limit);
        }
        let mut out = g.kp * error + g.kd * deriv + g.ki * self.integ;
        if g.output_limit != 0.0 {
            out = clamp_sym(out, g.output_limit);
        }
        self.prev_measured = measured;
        out
    }

    pub fn reset(&mut self, actual: f64) {
        self.integ = 0.0;
        self.prev_measured = actual;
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

fn sat_i16(v: f64) -> f64 {
    v.clamp(-32767.0, 32767.0).trunc()
}

/// The cascade's memory and outputs (some are logged).
#[derive(Clone, Debug, Default)]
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

impl PidController {
    fn reset_all(&mut self, st: &ControlState) {
        for i in 0..3 {
            self.pos[i].reset(st.position_m[i]);
            self.vel[i].reset(0.0);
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
                let mut error = self.attitude_desired_deg[i] - st.attitude_deg[i];
                if i == 2 {
                    error = cap_angle_deg(error);
                }
                self.rate_desired_dps[i] =
                    self.att[i].update(&c.att[i], error, st.attitude_deg[i], d);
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
                out[i] = sat_i16(self.rate[i].update(&c.rate[i], error, measured[i], d));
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
            vel_sp[0] = self.pos[0].update(&c.pos[0], sp_bx - st_bx, st_bx, dt);
        }
        if sp.mode.y == Mode::Abs {
            vel_sp[1] = self.pos[1].update(&c.pos[1], sp_by - st_by, st_by, dt);
        }
        if sp.mode.z == Mode::Abs {
            let z = st.position_m[2];
            vel_sp[2] = self.pos[2].update(&c.pos[2], sp.position_m[2] - z, z, dt);
        }
        self.velocity_target = vel_sp;
        // Velocity loop (seed Figure 4.4): body vx → pitch (negated), vy → roll (negated).
        let (st_bvx, st_bvy) = to_body(st.velocity_mps[0], st.velocity_mps[1]);
        let pitch = -self.vel[0].update(&c.vel[0], vel_sp[0] - st_bvx, st_bvx, dt);
        let roll = -self.vel[1].update(&c.vel[1], vel_sp[1] - st_bvy, st_bvy, dt);
        self.attitude_desired_deg[0] = clamp_sym(roll, c.rp_limit[0]);
        self.attitude_desired_deg[1] = clamp_sym(pitch, c.rp_limit[1]);
        // Height (seed Figure 4.3): vz → thrust = out × 1000 + thrustBase, floor thrustMin.
        let vz = st.velocity_mps[2];
        let raw = self.vel[2].update(&c.vel[2], vel_sp[2] - vz, vz, dt);
        let thrust = (raw * c.thrust_scale + c.thrust_base).max(c.thrust_min);
        self.actuator_thrust = thrust.clamp(0.0, 65535.0);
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
        let out = pid.update(&g, 1.0, 0.0, 1.0);
        assert_eq!(out, 1.0 + 10.0 * 0.1);
        // Measurement moved up by 0.2 in 0.1 s: D = −0.5 × 2.
        let out = pid.update(&g, 1.0, 0.2, 0.1);
        assert!((out - (1.0 - 1.0 + 1.0)).abs() < 1e-12);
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
