//! The high-level commander (port 8): take-off, landing, go-to and stop as smooth
//! trajectories evaluated at 100 Hz and submitted at priority 1. Like the firmware's
//! planner, a go-to is a 7th-order polynomial with zero velocity, acceleration and jerk at
//! both ends (`linear` = constant velocity); take-off and landing are vertical go-tos. The
//! planner boots idle; idle means "motors off" (it feeds null setpoints). Uploaded
//! trajectories (`super::trajectory`, started by the CRTP service) are flown through
//! [`Planner::start_trajectory`]; spirals are not flown.
//!
//! Units: m, m/s, rad inside; setpoints leave in the firmware's units (yaw in deg).
//! Time: seconds since boot.

use std::f64::consts::PI;

use super::codec::{HlCommand, HlTiming};
use super::setpoint::{Mode, Setpoint};
use super::trajectory::RunningTrajectory;

const ENOEXEC: u8 = 8;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanState {
    /// Stopped: null setpoints (motors off).
    Idle,
    Flying,
    Landing,
}

#[derive(Clone, Copy, Debug)]
struct Trajectory {
    t0_s: f64,
    duration_s: f64,
    p0: [f64; 3],
    p1: [f64; 3],
    yaw0: f64,
    yaw1: f64,
    linear: bool,
}

impl Trajectory {
    /// Normalised progress s(τ) and its first two time derivatives.
    fn shape(&self, t_s: f64) -> (f64, f64, f64) {
        let d = self.duration_s.max(1e-3);
        let tau = ((t_s - self.t0_s) / d).clamp(0.0, 1.0);
        if tau >= 1.0 {
            return (1.0, 0.0, 0.0);
        }
        if self.linear {
            return (tau, 1.0 / d, 0.0);
        }
        // 7th-order "no jerk" blend: s = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷.
        let t2 = tau * tau;
        let t3 = t2 * tau;
        let t4 = t3 * tau;
        let s = t4 * (35.0 - 84.0 * tau + 70.0 * t2 - 20.0 * t3);
        let ds = 140.0 * t3 * (1.0 - 3.0 * tau + 3.0 * t2 - t3) / d;
        let dds = 420.0 * t2 * (1.0 - 4.0 * tau + 5.0 * t2 - 2.0 * t3) / (d * d);
        (s, ds, dds)
    }

    fn eval(&self, t_s: f64) -> ([f64; 3], [f64; 3], [f64; 3], f64, f64) {
        let (s, ds, dds) = self.shape(t_s);
        let mut p = [0.0; 3];
        let mut v = [0.0; 3];
        let mut a = [0.0; 3];
        for i in 0..3 {
            let delta = self.p1[i] - self.p0[i];
            p[i] = self.p0[i] + delta * s;
            v[i] = delta * ds;
            a[i] = delta * dds;
        }
        let dyaw = self.yaw1 - self.yaw0;
        (p, v, a, self.yaw0 + dyaw * s, dyaw * ds)
    }

    fn finished(&self, t_s: f64) -> bool {
        t_s >= self.t0_s + self.duration_s
    }
}

/// The planner of one drone.
#[derive(Clone, Debug)]
pub struct Planner {
    state: PlanState,
    traj: Option<Trajectory>,
    /// An uploaded trajectory being flown (START_TRAJECTORY); replaces `traj` while set.
    uploaded: Option<RunningTrajectory>,
    /// Last known setpoint (or state, while idle): position m, yaw rad.
    pos_m: [f64; 3],
    yaw_rad: f64,
}

impl Default for Planner {
    fn default() -> Self {
        Self {
            state: PlanState::Idle,
            traj: None,
            uploaded: None,
            pos_m: [0.0; 3],
            yaw_rad: 0.0,
        }
    }
}

/// The defaults a command may need from the parameters.
#[derive(Clone, Copy, Debug)]
pub struct HlParams {
    pub vtoff_mps: f64,
    pub vland_mps: f64,
    pub group_mask: u8,
}

fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

impl Planner {
    #[cfg(test)]
    pub fn state(&self) -> PlanState {
        self.state
    }

    /// A trajectory is being followed (HL control active).
    pub fn is_active(&self) -> bool {
        self.state != PlanState::Idle
    }

    /// The current take-off / go-to has reached its end.
    pub fn is_finished(&self, now_s: f64) -> bool {
        if let Some(u) = &self.uploaded {
            return self.state == PlanState::Flying && u.finished(now_s);
        }
        self.state == PlanState::Flying && self.traj.is_some_and(|t| t.finished(now_s))
    }

    /// Stop (low-level setpoints preempted us, emergency, or STOP): back to idle.
    pub fn stop(&mut self) {
        self.state = PlanState::Idle;
        self.traj = None;
        self.uploaded = None;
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

    /// `crtpCommanderHighLevelTellState`: plan the next command from this pose.
    pub fn tell_state(&mut self, pos_m: [f64; 3], yaw_rad: f64) {
        self.pos_m = pos_m;
        self.yaw_rad = yaw_rad;
    }

    fn plan(&mut self, now_s: f64, p1: [f64; 3], yaw1: f64, duration_s: f64, linear: bool) {
        self.uploaded = None;
        self.traj = Some(Trajectory {
            t0_s: now_s,
            duration_s: duration_s.max(0.0),
            p0: self.pos_m,
            p1,
            yaw0: self.yaw_rad,
            yaw1: self.yaw_rad + wrap_pi(yaw1 - self.yaw_rad),
            linear,
        });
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
                if !duration.is_finite() || !z.is_finite() {
                    return 1;
                }
                let yaw1 = if use_current_yaw {
                    self.yaw_rad
                } else {
                    f(yaw)
                };
                let goal = [self.pos_m[0], self.pos_m[1], z];
                self.plan(now_s, goal, yaw1, duration, false);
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
                let mut goal = p.map(f);
                let mut yaw1 = f(yaw);
                if relative {
                    for (g, cur) in goal.iter_mut().zip(self.pos_m) {
                        *g += cur;
                    }
                    yaw1 += self.yaw_rad;
                }
                if !goal.iter().all(|v| v.is_finite()) || !f(duration).is_finite() {
                    return 1;
                }
                self.plan(now_s, goal, yaw1, f(duration), linear);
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

    /// The setpoint for this 100 Hz step. While idle the planner follows the estimated
    /// pose (`state_pos_m`, `state_yaw_rad`) so that the next take-off starts from it, and
    /// asks for the motors to be off.
    pub fn setpoint(&mut self, now_s: f64, state_pos_m: [f64; 3], state_yaw_rad: f64) -> Setpoint {
        if let Some(u) = self
            .uploaded
            .as_ref()
            .filter(|_| self.state != PlanState::Idle)
        {
            let q = u.eval(now_s);
            self.pos_m = q.position_m;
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
            self.tell_state(state_pos_m, state_yaw_rad);
            return Setpoint::default();
        };
        if self.state == PlanState::Landing && traj.finished(now_s) {
            self.stop();
        }
        let (p, v, a, yaw, yaw_rate) = traj.eval(now_s);
        self.pos_m = p;
        self.yaw_rad = yaw;
        let mut sp = Setpoint {
            position_m: p,
            velocity_mps: v,
            acceleration_mps2: a,
            ..Setpoint::default()
        };
        sp.mode.x = Mode::Abs;
        sp.mode.y = Mode::Abs;
        sp.mode.z = Mode::Abs;
        sp.mode.yaw = Mode::Abs;
        sp.attitude_deg[2] = yaw.to_degrees();
        sp.attitude_rate_dps[2] = yaw_rate.to_degrees();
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
    };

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

    #[test]
    fn takeoff_is_smooth_and_ends_at_height() {
        let mut p = Planner::default();
        assert_eq!(p.setpoint(0.0, [1.0, 2.0, 0.0], 0.3), Setpoint::default());
        assert_eq!(p.handle(&takeoff(0.5, 2.0), 1.0, PARAMS), 0);
        assert_eq!(
            p.handle(&takeoff(0.5, 2.0), 1.0, PARAMS),
            1,
            "only from idle"
        );
        let start = p.setpoint(1.0, [0.0; 3], 0.0);
        assert_eq!(start.position_m, [1.0, 2.0, 0.0]);
        assert!(start.velocity_mps[2].abs() < 1e-12);
        let mid = p.setpoint(2.0, [0.0; 3], 0.0);
        assert!((mid.position_m[2] - 0.25).abs() < 1e-9);
        assert!((mid.velocity_mps[2] - 0.25 * 35.0 / 16.0).abs() < 1e-9);
        let end = p.setpoint(3.5, [0.0; 3], 0.0);
        assert_eq!(end.position_m[2], 0.5);
        assert!((end.attitude_deg[2] - 0.3f64.to_degrees()).abs() < 1e-9);
        assert!(p.is_finished(3.5));
    }

    #[test]
    fn landing_ends_idle_and_go_to_is_relative() {
        let mut p = Planner::default();
        p.tell_state([0.0, 0.0, 0.5], 0.0);
        let go = HlCommand::GoTo {
            group: 0,
            relative: true,
            linear: true,
            p: [1.0, 0.0, 0.0],
            yaw: 0.0,
            duration: 2.0,
        };
        assert_eq!(p.handle(&go, 0.0, PARAMS), 0);
        let mid = p.setpoint(1.0, [0.0; 3], 0.0);
        assert!((mid.position_m[0] - 0.5).abs() < 1e-9);
        assert!((mid.velocity_mps[0] - 0.5).abs() < 1e-9);
        p.setpoint(2.0, [0.0; 3], 0.0);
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
        p.setpoint(2.99, [0.0; 3], 0.0);
        assert_eq!(p.state(), PlanState::Landing);
        let last = p.setpoint(3.01, [0.0; 3], 0.0);
        assert_eq!(last.position_m, [1.0, 0.0, 0.0]);
        assert_eq!(p.state(), PlanState::Idle);
        assert_eq!(p.setpoint(3.02, [1.0, 0.0, 0.0], 0.0), Setpoint::default());
    }

    #[test]
    fn other_groups_are_ignored() {
        let mut p = Planner::default();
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
    }
}
