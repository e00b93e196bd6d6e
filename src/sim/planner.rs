//! The high-level commander (port 8): take-off, landing, go-to and stop as smooth
//! trajectories evaluated at 100 Hz and submitted at priority 1. Like the firmware's
//! planner (`planner.c`, `pptraj.c` `piecewise_plan_7th_order_no_jerk`), every plan is one
//! 7th-order polynomial per axis (x, y, z, yaw) that meets position, velocity and
//! acceleration at both ends with zero jerk. Take-off and landing start from the last
//! setpoint at rest and end at rest; a go-to sent while a plan runs starts from that plan's
//! current position, velocity, acceleration and yaw rate (`plan_go_to` → `plan_current_goal`
//! → `plan_go_to_from`), so chained go-tos are smooth; from idle it starts from the last
//! known state. `linear` go-tos keep a constant velocity. Past its end a plan holds the end
//! point with zero velocity (`piecewise_eval`). The planner boots idle; idle means "motors
//! off" (it feeds null setpoints). While the supervisor keeps the drone from flying,
//! take-off, landing and go-to are refused with EBUSY (`crtpCommanderBlock`). Uploaded
//! trajectories (`super::trajectory`, started by the CRTP service) are flown through
//! [`Planner::start_trajectory`]; spirals are not flown.
//!
//! Units: m, m/s, m/s², rad inside; setpoints leave in the firmware's units (yaw in deg).
//! Time: seconds since boot.

use std::f64::consts::PI;

use super::codec::{HlCommand, HlTiming};
use super::setpoint::{Mode, Setpoint};
use super::trajectory::RunningTrajectory;

const ENOEXEC: u8 = 8;
const EBUSY: u8 = 16;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanState {
    /// Stopped: null setpoints (motors off).
    Idle,
    Flying,
    Landing,
}

/// One axis of a plan in normalised time `s = (t − t0) / T` ∈ [0, 1]:
/// `x(s) = Σ c_k s^k`, k = 0 … 7.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Poly7 {
    c: [f64; 8],
}

/// Solve the 4 × 4 system `m · x = r` (Gaussian elimination, partial pivoting).
fn solve4(mut m: [[f64; 4]; 4], mut r: [f64; 4]) -> [f64; 4] {
    for col in 0..4 {
        let pivot = (col..4)
            .max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))
            .unwrap_or(col);
        m.swap(col, pivot);
        r.swap(col, pivot);
        let pivot_row = m[col];
        for row in col + 1..4 {
            let f = m[row][col] / pivot_row[col];
            for (a, b) in m[row].iter_mut().zip(pivot_row).skip(col) {
                *a -= f * b;
            }
            r[row] -= f * r[col];
        }
    }
    let mut x = [0.0; 4];
    for row in (0..4).rev() {
        let tail: f64 = (row + 1..4).map(|k| m[row][k] * x[k]).sum();
        x[row] = (r[row] - tail) / m[row][row];
    }
    x
}

impl Poly7 {
    /// The polynomial from (`x0`, `v0`, `a0`, zero jerk) to (`x1`, `v1`, `a1`, zero jerk)
    /// over `t_s` > 0 seconds. The first four coefficients follow from the start; the last
    /// four solve value and first three derivatives at s = 1 (normalised time).
    fn between(t_s: f64, (x0, v0, a0): (f64, f64, f64), (x1, v1, a1): (f64, f64, f64)) -> Self {
        let c0 = x0;
        let c1 = v0 * t_s;
        let c2 = a0 * t_s * t_s / 2.0;
        // Rows: value, first, second and third derivative at s = 1 of s^4 … s^7.
        let m = [
            [1.0, 1.0, 1.0, 1.0],
            [4.0, 5.0, 6.0, 7.0],
            [12.0, 20.0, 30.0, 42.0],
            [24.0, 60.0, 120.0, 210.0],
        ];
        let r = [
            x1 - c0 - c1 - c2,
            v1 * t_s - c1 - 2.0 * c2,
            a1 * t_s * t_s - 2.0 * c2,
            0.0,
        ];
        let [c4, c5, c6, c7] = solve4(m, r);
        Self {
            c: [c0, c1, c2, 0.0, c4, c5, c6, c7],
        }
    }

    /// A constant.
    fn constant(x: f64) -> Self {
        let mut c = [0.0; 8];
        c[0] = x;
        Self { c }
    }

    /// Value and first two derivatives with respect to normalised time at `s` (Horner).
    fn eval(&self, s: f64) -> (f64, f64, f64) {
        let (mut x, mut dx, mut ddx) = (0.0, 0.0, 0.0);
        for k in (0..8).rev() {
            let c = self.c[k];
            let kf = k as f64;
            x = x * s + c;
            if k >= 1 {
                dx = dx * s + kf * c;
            }
            if k >= 2 {
                ddx = ddx * s + kf * (kf - 1.0) * c;
            }
        }
        (x, dx, ddx)
    }
}

/// A plan's output at one instant (`traj_eval`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Eval {
    pos: [f64; 3],
    vel: [f64; 3],
    acc: [f64; 3],
    yaw: f64,
    yaw_rate: f64,
}

#[derive(Clone, Copy, Debug)]
struct Trajectory {
    t0_s: f64,
    duration_s: f64,
    /// x, y, z, yaw.
    axes: [Poly7; 4],
}

impl Trajectory {
    /// `piecewise_plan_7th_order_no_jerk`: yaw's acceleration is zero at both ends. A plan
    /// of no duration is its end point.
    fn plan(now_s: f64, duration_s: f64, from: &Eval, to: &Eval) -> Self {
        let t = duration_s;
        let axis = |i: usize| {
            if t > 0.0 {
                Poly7::between(
                    t,
                    (from.pos[i], from.vel[i], from.acc[i]),
                    (to.pos[i], to.vel[i], to.acc[i]),
                )
            } else {
                Poly7::constant(to.pos[i])
            }
        };
        let yaw = if t > 0.0 {
            Poly7::between(
                t,
                (from.yaw, from.yaw_rate, 0.0),
                (to.yaw, to.yaw_rate, 0.0),
            )
        } else {
            Poly7::constant(to.yaw)
        };
        Self {
            t0_s: now_s,
            duration_s: t,
            axes: [axis(0), axis(1), axis(2), yaw],
        }
    }

    fn eval(&self, t_s: f64) -> Eval {
        let d = self.duration_s;
        let elapsed = (t_s - self.t0_s).max(0.0);
        // Past the end (or a plan of no duration): the end point, at rest.
        let (s, past_end) = if d > 0.0 && elapsed <= d {
            (elapsed / d, false)
        } else {
            (1.0, true)
        };
        let mut ev = Eval::default();
        for i in 0..3 {
            let (x, dx, ddx) = self.axes[i].eval(s);
            ev.pos[i] = x;
            if !past_end {
                ev.vel[i] = dx / d;
                ev.acc[i] = ddx / (d * d);
            }
        }
        let (y, dy, _) = self.axes[3].eval(s);
        ev.yaw = y;
        if !past_end {
            ev.yaw_rate = dy / d;
        }
        ev
    }

    /// `piecewise_is_finished`.
    fn finished(&self, t_s: f64) -> bool {
        t_s - self.t0_s >= self.duration_s
    }
}

/// The planner of one drone.
#[derive(Clone, Debug)]
pub struct Planner {
    state: PlanState,
    traj: Option<Trajectory>,
    /// An uploaded trajectory being flown (START_TRAJECTORY); replaces `traj` while set.
    uploaded: Option<RunningTrajectory>,
    /// Last known setpoint (or state, while idle): position m, velocity m/s, yaw rad
    /// (`crtp_commander_high_level.c` `pos`, `vel`, `yaw`).
    pos_m: [f64; 3],
    vel_mps: [f64; 3],
    yaw_rad: f64,
}

impl Default for Planner {
    fn default() -> Self {
        Self {
            state: PlanState::Idle,
            traj: None,
            uploaded: None,
            pos_m: [0.0; 3],
            vel_mps: [0.0; 3],
            yaw_rad: 0.0,
        }
    }
}

/// The defaults a command may need from the parameters, and the supervisor's block.
#[derive(Clone, Copy, Debug)]
pub struct HlParams {
    pub vtoff_mps: f64,
    pub vland_mps: f64,
    pub group_mask: u8,
    /// The supervisor does not let the drone fly (`isBlocked`): commands get EBUSY.
    pub blocked: bool,
}

/// `normalize_radians`: into [−π, π).
fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

impl Planner {
    #[cfg(test)]
    pub fn state(&self) -> PlanState {
        self.state
    }

    /// A trajectory is being followed (HL control active, `supervisor.info` bit 8).
    pub fn is_active(&self) -> bool {
        self.state != PlanState::Idle
    }

    /// `plan_is_finished` (`supervisor.info` bit 9): no plan yet (boot), or the last plan's
    /// time is up — whatever the state, as in the firmware.
    pub fn is_finished(&self, now_s: f64) -> bool {
        if let Some(u) = &self.uploaded {
            return u.finished(now_s);
        }
        self.traj.is_none_or(|t| t.finished(now_s))
    }

    /// Stop (low-level setpoints preempted us, the supervisor blocked us, or STOP): idle.
    /// The plan is kept for `is_finished`, as the firmware keeps its trajectory pointer.
    pub fn stop(&mut self) {
        self.state = PlanState::Idle;
    }

    /// The last planned position and yaw (where a started trajectory is placed from).
    pub fn planned_pose(&self) -> ([f64; 3], f64) {
        (self.pos_m, self.yaw_rad)
    }

    /// Fly an uploaded trajectory from now on (the firmware's `plan_start_trajectory`).
    pub fn start_trajectory(&mut self, run: RunningTrajectory) {
        self.uploaded = Some(run);
        self.state = PlanState::Flying;
    }

    /// `crtpCommanderHighLevelTellState`: plan the next command from this state.
    pub fn tell_state(&mut self, pos_m: [f64; 3], vel_mps: [f64; 3], yaw_rad: f64) {
        self.pos_m = pos_m;
        self.vel_mps = vel_mps;
        self.yaw_rad = yaw_rad;
    }

    /// Where a new go-to starts: the running plan's current goal, or (idle) the last known
    /// setpoint/state with zero acceleration and yaw rate.
    fn current(&self, now_s: f64) -> Eval {
        if let Some(u) = self
            .uploaded
            .as_ref()
            .filter(|_| self.state != PlanState::Idle)
        {
            let q = u.eval(now_s);
            return Eval {
                pos: q.position_m,
                vel: q.velocity_mps,
                acc: q.acceleration_mps2,
                yaw: q.yaw_rad,
                yaw_rate: q.yaw_rate_rps,
            };
        }
        match self.traj {
            Some(t) if self.state != PlanState::Idle => t.eval(now_s),
            _ => Eval {
                pos: self.pos_m,
                vel: self.vel_mps,
                yaw: self.yaw_rad,
                ..Eval::default()
            },
        }
    }

    /// `plan_takeoff_or_landing`: from the last setpoint at rest to (x, y, `z`) at rest,
    /// turning the short way to `yaw1`.
    fn plan_vertical(&mut self, now_s: f64, z: f64, yaw1: f64, duration_s: f64) {
        let yaw0 = wrap_pi(self.yaw_rad);
        let from = Eval {
            pos: self.pos_m,
            yaw: yaw0,
            ..Eval::default()
        };
        let to = Eval {
            pos: [self.pos_m[0], self.pos_m[1], z],
            yaw: yaw0 + wrap_pi(wrap_pi(yaw1) - yaw0),
            ..Eval::default()
        };
        self.uploaded = None;
        self.traj = Some(Trajectory::plan(now_s, duration_s, &from, &to));
    }

    /// `plan_go_to_from`.
    fn plan_go_to(
        &mut self,
        now_s: f64,
        from: Eval,
        goal: [f64; 3],
        yaw1: f64,
        duration_s: f64,
        linear: bool,
    ) {
        let yaw0 = wrap_pi(from.yaw);
        let delta = wrap_pi(wrap_pi(yaw1) - yaw0);
        let mut start = Eval { yaw: yaw0, ..from };
        let mut end = Eval {
            pos: goal,
            yaw: yaw0 + delta,
            ..Eval::default()
        };
        if linear {
            let v = [0, 1, 2].map(|i| (goal[i] - from.pos[i]) / duration_s);
            let omega = delta / duration_s;
            start.vel = v;
            start.acc = [0.0; 3];
            start.yaw_rate = omega;
            end.vel = v;
            end.yaw_rate = omega;
        }
        self.uploaded = None;
        self.traj = Some(Trajectory::plan(now_s, duration_s, &start, &end));
    }

    /// Handle a command; returns the firmware's result code (0 = accepted).
    pub fn handle(&mut self, cmd: &HlCommand, now_s: f64, params: HlParams) -> u8 {
        let in_group = |g: u8| g == 0 || g & params.group_mask != 0;
        let f = |v: f32| v as f64;
        match *cmd {
            HlCommand::SetGroupMask(_) => 0,
            HlCommand::Stop { group } => {
                if in_group(group) {
                    self.stop();
                }
                0
            }
            HlCommand::Takeoff { .. } | HlCommand::Land { .. } | HlCommand::GoTo { .. }
                if params.blocked =>
            {
                EBUSY
            }
            HlCommand::Takeoff {
                group,
                height,
                relative,
                yaw,
                use_current_yaw,
                timing,
            }
            | HlCommand::Land {
                group,
                height,
                relative,
                yaw,
                use_current_yaw,
                timing,
            } => {
                if !in_group(group) {
                    return 0;
                }
                let takeoff = matches!(cmd, HlCommand::Takeoff { .. });
                if takeoff && self.state != PlanState::Idle {
                    return 1;
                }
                if !takeoff && self.state == PlanState::Landing {
                    return 1;
                }
                let mut z = f(height);
                if relative {
                    z = if takeoff {
                        self.pos_m[2] + z
                    } else {
                        self.pos_m[2] - z
                    };
                }
                let duration = match timing {
                    HlTiming::Duration(d) => f(d),
                    HlTiming::Velocity(v) => {
                        let default = if takeoff {
                            params.vtoff_mps
                        } else {
                            params.vland_mps
                        };
                        let v = if f(v) > 0.0 { f(v) } else { default };
                        (z - self.pos_m[2]).abs() / v.max(1e-3)
                    }
                };
                let yaw1 = if use_current_yaw {
                    self.yaw_rad
                } else {
                    f(yaw)
                };
                if !duration.is_finite() || !z.is_finite() || !yaw1.is_finite() {
                    return 1;
                }
                self.plan_vertical(now_s, z, yaw1, duration);
                self.state = if takeoff {
                    PlanState::Flying
                } else {
                    PlanState::Landing
                };
                0
            }
            HlCommand::GoTo {
                group,
                relative,
                linear,
                p,
                yaw,
                duration,
            } => {
                if !in_group(group) {
                    return 0;
                }
                let from = self.current(now_s);
                let mut goal = p.map(f);
                let mut yaw1 = f(yaw);
                if relative {
                    for (g, cur) in goal.iter_mut().zip(from.pos) {
                        *g += cur;
                    }
                    yaw1 += from.yaw;
                }
                let duration = f(duration);
                let finite = goal.iter().all(|v| v.is_finite()) && yaw1.is_finite();
                if !finite || !duration.is_finite() {
                    return 1;
                }
                self.plan_go_to(now_s, from, goal, yaw1, duration, linear);
                self.state = PlanState::Flying;
                0
            }
            // Trajectories are defined and started by the CRTP service (server.rs) with the
            // trajectory memory, then run here through `start_trajectory`.
            HlCommand::DefineTrajectory { .. }
            | HlCommand::StartTrajectory { .. }
            | HlCommand::Unsupported(_)
            | HlCommand::Unknown(_) => ENOEXEC,
        }
    }

    /// The setpoint for this 100 Hz step (`crtpCommanderHighLevelGetSetpoint`); an uploaded
    /// trajectory, while one runs, comes first. While idle the planner follows the estimated
    /// state (`state_*`) so that the next plan starts from it, and asks for the motors to be
    /// off.
    pub fn setpoint(
        &mut self,
        now_s: f64,
        state_pos_m: [f64; 3],
        state_vel_mps: [f64; 3],
        state_yaw_rad: f64,
    ) -> Setpoint {
        if let Some(u) = self
            .uploaded
            .as_ref()
            .filter(|_| self.state != PlanState::Idle)
        {
            let q = u.eval(now_s);
            self.pos_m = q.position_m;
            self.vel_mps = q.velocity_mps;
            self.yaw_rad = q.yaw_rad;
            let mut sp = Setpoint {
                position_m: q.position_m,
                velocity_mps: q.velocity_mps,
                acceleration_mps2: q.acceleration_mps2,
                ..Setpoint::default()
            };
            sp.mode.x = Mode::Abs;
            sp.mode.y = Mode::Abs;
            sp.mode.z = Mode::Abs;
            sp.mode.yaw = Mode::Abs;
            sp.attitude_deg[2] = q.yaw_rad.to_degrees();
            sp.attitude_rate_dps[2] = q.yaw_rate_rps.to_degrees();
            return sp;
        }
        let Some(traj) = self.traj.filter(|_| self.state != PlanState::Idle) else {
            self.tell_state(state_pos_m, state_vel_mps, state_yaw_rad);
            return Setpoint::default();
        };
        // `plan_current_goal`: a finished landing goes idle; this step still flies it.
        if self.state == PlanState::Landing && traj.finished(now_s) {
            self.stop();
        }
        let ev = traj.eval(now_s);
        self.pos_m = ev.pos;
        self.vel_mps = ev.vel;
        self.yaw_rad = ev.yaw;
        let mut sp = Setpoint {
            position_m: ev.pos,
            velocity_mps: ev.vel,
            acceleration_mps2: ev.acc,
            ..Setpoint::default()
        };
        sp.mode.x = Mode::Abs;
        sp.mode.y = Mode::Abs;
        sp.mode.z = Mode::Abs;
        sp.mode.yaw = Mode::Abs;
        sp.attitude_deg[2] = ev.yaw.to_degrees();
        sp.attitude_rate_dps[2] = ev.yaw_rate.to_degrees();
        sp
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PARAMS: HlParams = HlParams {
        vtoff_mps: 0.5,
        vland_mps: 0.5,
        group_mask: 0,
        blocked: false,
    };
    const Z3: [f64; 3] = [0.0; 3];

    fn takeoff(height: f32, duration: f32) -> HlCommand {
        HlCommand::Takeoff {
            group: 0,
            height,
            relative: false,
            yaw: 0.0,
            use_current_yaw: true,
            timing: HlTiming::Duration(duration),
        }
    }

    fn go_to(p: [f32; 3], duration: f32, linear: bool) -> HlCommand {
        HlCommand::GoTo {
            group: 0,
            relative: false,
            linear,
            p,
            yaw: 0.0,
            duration,
        }
    }

    #[test]
    fn rest_to_rest_is_the_firmware_blend() {
        // Zero velocity and acceleration at both ends: s⁴(35 − 84s + 70s² − 20s³).
        let p = Poly7::between(2.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0));
        let want = [0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0];
        for (c, w) in p.c.iter().zip(want) {
            assert!((c - w).abs() < 1e-9, "{:?}", p.c);
        }
        // General ends are met: value, velocity, acceleration (per s, so × T, × T²).
        let t = 1.5;
        let p = Poly7::between(t, (0.2, -0.4, 0.3), (1.0, 0.5, -0.2));
        let (x0, v0, a0) = p.eval(0.0);
        let (x1, v1, a1) = p.eval(1.0);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert!(close(x0, 0.2) && close(v0 / t, -0.4) && close(a0 / (t * t), 0.3));
        assert!(close(x1, 1.0) && close(v1 / t, 0.5) && close(a1 / (t * t), -0.2));
    }

    #[test]
    fn takeoff_is_smooth_and_ends_at_height() {
        let mut p = Planner::default();
        assert!(p.is_finished(0.0), "no plan at boot counts as finished");
        assert_eq!(
            p.setpoint(0.0, [1.0, 2.0, 0.0], Z3, 0.3),
            Setpoint::default()
        );
        assert_eq!(p.handle(&takeoff(0.5, 2.0), 1.0, PARAMS), 0);
        assert!(!p.is_finished(1.0));
        assert_eq!(
            p.handle(&takeoff(0.5, 2.0), 1.0, PARAMS),
            1,
            "only from idle"
        );
        let start = p.setpoint(1.0, Z3, Z3, 0.0);
        assert_eq!(start.position_m, [1.0, 2.0, 0.0]);
        assert!(start.velocity_mps[2].abs() < 1e-12);
        let mid = p.setpoint(2.0, Z3, Z3, 0.0);
        assert!((mid.position_m[2] - 0.25).abs() < 1e-9);
        assert!((mid.velocity_mps[2] - 0.25 * 35.0 / 16.0).abs() < 1e-9);
        let end = p.setpoint(3.5, Z3, Z3, 0.0);
        assert!((end.position_m[2] - 0.5).abs() < 1e-12);
        assert_eq!(end.velocity_mps, Z3, "at rest past the end");
        assert!((end.attitude_deg[2] - 0.3f64.to_degrees()).abs() < 1e-9);
        assert!(p.is_finished(3.5));
    }

    #[test]
    fn landing_ends_idle_and_go_to_is_relative() {
        let mut p = Planner::default();
        p.tell_state([0.0, 0.0, 0.5], Z3, 0.0);
        let go = HlCommand::GoTo {
            group: 0,
            relative: true,
            linear: true,
            p: [1.0, 0.0, 0.0],
            yaw: 0.0,
            duration: 2.0,
        };
        assert_eq!(p.handle(&go, 0.0, PARAMS), 0);
        for t in [0.1, 1.0, 1.9] {
            let sp = p.setpoint(t, Z3, Z3, 0.0);
            assert!((sp.position_m[0] - 0.5 * t).abs() < 1e-9, "linear: {t}");
            assert!((sp.velocity_mps[0] - 0.5).abs() < 1e-9);
        }
        p.setpoint(2.0, Z3, Z3, 0.0);
        let land = HlCommand::Land {
            group: 0,
            height: 0.0,
            relative: false,
            yaw: 0.0,
            use_current_yaw: true,
            timing: HlTiming::Velocity(0.0),
        };
        assert_eq!(p.handle(&land, 2.0, PARAMS), 0);
        assert_eq!(p.handle(&land, 2.0, PARAMS), 1, "already landing");
        p.setpoint(2.99, Z3, Z3, 0.0);
        assert_eq!(p.state(), PlanState::Landing);
        let last = p.setpoint(3.01, Z3, Z3, 0.0);
        assert!((last.position_m[0] - 1.0).abs() < 1e-9 && last.position_m[2].abs() < 1e-9);
        assert_eq!(p.state(), PlanState::Idle);
        assert!(p.is_finished(3.01), "finished after landing");
        assert_eq!(
            p.setpoint(3.02, [1.0, 0.0, 0.0], Z3, 0.0),
            Setpoint::default()
        );
    }

    #[test]
    fn a_chained_go_to_continues_from_the_current_motion() {
        // Fly 0 → 2 m in x over 4 s; at 2 s (full speed) re-target to x = 3 m.
        let mut p = Planner::default();
        p.tell_state([0.0, 0.0, 0.5], Z3, 0.0);
        assert_eq!(
            p.handle(&go_to([2.0, 0.0, 0.5], 4.0, false), 0.0, PARAMS),
            0
        );
        let mut before = Setpoint::default();
        for k in 0..200 {
            before = p.setpoint(k as f64 * 0.01, Z3, Z3, 0.0);
        }
        let v_before = before.velocity_mps[0];
        assert!(v_before > 0.7, "moving: {v_before}");
        assert_eq!(
            p.handle(&go_to([3.0, 0.0, 0.5], 3.0, false), 2.0, PARAMS),
            0
        );
        let after = p.setpoint(2.0, Z3, Z3, 0.0);
        // Same position, velocity and acceleration as the plan it replaced (the old
        // planner restarted at rest: velocity 0 here).
        assert!((after.position_m[0] - before.position_m[0]).abs() < 0.02);
        assert!(
            (after.velocity_mps[0] - v_before).abs() < 0.02,
            "{} vs {v_before}",
            after.velocity_mps[0]
        );
        assert!((after.acceleration_mps2[0] - before.acceleration_mps2[0]).abs() < 0.05);
        // And it still ends at rest on the new goal.
        let end = p.setpoint(5.01, Z3, Z3, 0.0);
        assert!((end.position_m[0] - 3.0).abs() < 1e-9 && end.velocity_mps == Z3);
        // From idle, a go-to starts from the last known state (velocity included).
        let mut p = Planner::default();
        p.setpoint(0.0, [0.0, 0.0, 0.5], [0.4, 0.0, 0.0], 0.0);
        p.handle(&go_to([1.0, 0.0, 0.5], 2.0, false), 0.0, PARAMS);
        let first = p.setpoint(0.0, Z3, Z3, 0.0);
        assert!((first.velocity_mps[0] - 0.4).abs() < 1e-9);
    }

    #[test]
    fn yaw_turns_the_short_way_and_continues_its_rate() {
        let mut p = Planner::default();
        p.tell_state([0.0, 0.0, 0.5], Z3, 3.0);
        let turn = HlCommand::GoTo {
            group: 0,
            relative: false,
            linear: false,
            p: [0.0, 0.0, 0.5],
            yaw: -3.0,
            duration: 2.0,
        };
        p.handle(&turn, 0.0, PARAMS);
        let end = p.setpoint(2.0, Z3, Z3, 0.0);
        // 3.0 → −3.0 the short way is +0.283 rad, through ±π.
        assert!((end.attitude_deg[2] - (3.0 + 2.0 * PI - 6.0).to_degrees()).abs() < 1e-6);
        let mut p = Planner::default();
        p.tell_state([0.0, 0.0, 0.5], Z3, 0.0);
        let turn = |yaw: f32| HlCommand::GoTo {
            group: 0,
            relative: false,
            linear: false,
            p: [0.0, 0.0, 0.5],
            yaw,
            duration: 2.0,
        };
        p.handle(&turn(1.0), 0.0, PARAMS);
        let before = p.setpoint(1.0, Z3, Z3, 0.0);
        p.handle(&turn(1.5), 1.0, PARAMS);
        let after = p.setpoint(1.0, Z3, Z3, 0.0);
        assert!(before.attitude_rate_dps[2] > 30.0);
        assert!((after.attitude_rate_dps[2] - before.attitude_rate_dps[2]).abs() < 1e-6);
    }

    #[test]
    fn blocked_commands_are_refused_and_other_groups_ignored() {
        let mut p = Planner::default();
        let blocked = HlParams {
            blocked: true,
            ..PARAMS
        };
        assert_eq!(p.handle(&takeoff(0.5, 1.0), 0.0, blocked), EBUSY);
        assert_eq!(p.handle(&go_to([1.0; 3], 1.0, false), 0.0, blocked), EBUSY);
        assert_eq!(p.handle(&HlCommand::Stop { group: 0 }, 0.0, blocked), 0);
        assert_eq!(p.state(), PlanState::Idle);
        let cmd = HlCommand::Takeoff {
            group: 0b10,
            height: 0.5,
            relative: false,
            yaw: 0.0,
            use_current_yaw: true,
            timing: HlTiming::Duration(1.0),
        };
        let params = HlParams {
            group_mask: 0b01,
            ..PARAMS
        };
        assert_eq!(p.handle(&cmd, 0.0, params), 0);
        assert_eq!(p.state(), PlanState::Idle);
        // Non-finite input is refused, never planned.
        assert_eq!(
            p.handle(&go_to([f32::NAN, 0.0, 0.5], 1.0, false), 0.0, PARAMS),
            1
        );
        assert_eq!(
            p.handle(&go_to([0.0, 0.0, 0.5], f32::INFINITY, false), 0.0, PARAMS),
            1
        );
        assert_eq!(p.state(), PlanState::Idle);
    }
}
