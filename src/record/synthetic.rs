//! A deterministic synthetic swarm flight, for tests, benchmarks and for developing review
//! screens without flying: every topic the console logs, at configurable rates.
//!
//! The drones start on a circle on the ground, take off to 1 m and then move between
//! formations every `formation_period_s`; each drone's position approaches its target as a
//! first-order lag (τ = 0.6 s) with a few millimetres of deterministic jitter. Two drones are
//! routed close to each other once so an alarm appears. Units: SI; times ns from 0.

use super::foxglove::{LogLevel, Time, Vector3};
use super::message::{EventKind, Record, Stamped};
use super::run::RunInfo;
use super::scene::{self, SceneDrone, SceneInput};
use super::types::{
    ConsoleLine, DroneState, DroneStatus, LadderSample, LadderStepMetrics, LinkStats, PlannerCall,
    Setpoint, SetpointCommand, Target, VelocityWorldWire,
};
use crate::time::Nanos;

/// Shape of a synthetic flight. Rates of 0 switch a topic off.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticFlight {
    pub drones: usize,
    pub duration_s: f64,
    pub state_hz: f64,
    pub setpoint_hz: f64,
    pub link_hz: f64,
    pub planner_hz: f64,
    /// `/scene`, `/tf` and `/<drone>/plan`.
    pub scene_hz: f64,
    /// `/ladder` samples of the first drone's height.
    pub ladder_hz: f64,
    pub formation_period_s: f64,
    pub delta_m: f64,
}

impl Default for SyntheticFlight {
    fn default() -> Self {
        Self {
            drones: 3,
            duration_s: 20.0,
            state_hz: 100.0,
            setpoint_hz: 50.0,
            link_hz: 10.0,
            planner_hz: 10.0,
            scene_hz: 10.0,
            ladder_hz: 10.0,
            formation_period_s: 5.0,
            delta_m: 0.3,
        }
    }
}

const TAU_S: f64 = 0.6;
const ALARM_MARGIN_M: f64 = 0.05;

fn every(hz: f64, tick: u64, base_hz: f64) -> bool {
    if hz <= 0.0 {
        return false;
    }
    let n = (base_hz / hz).round().max(1.0) as u64;
    tick.is_multiple_of(n)
}

/// Deterministic jitter in [-1, 1] for (drone, tick, axis).
fn jitter(i: usize, tick: u64, axis: u64) -> f64 {
    let mut x = (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ tick.wrapping_mul(31) ^ axis;
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    (x % 2001) as f64 / 1000.0 - 1.0
}

impl SyntheticFlight {
    /// Drone names `cf1`, `cf2`, …
    pub fn names(&self) -> Vec<String> {
        (1..=self.drones).map(|i| format!("cf{i}")).collect()
    }

    /// The run description matching [`Self::records`].
    pub fn run(&self, start_unix_ns: u64) -> RunInfo {
        let mut run = RunInfo::new(format!("synthetic-{}", self.drones), start_unix_ns);
        run.profile_file = format!("synthetic-{}.toml", self.drones);
        run.profile_text = format!("# synthetic flight\ndrones = {}\n", self.drones);
        run.mode = "fly".into();
        run.solver = "admm".into();
        run.drones = self.names();
        run
    }

    /// Formation `k`'s target for drone `i`: a circle whose radius and phase change.
    fn target(&self, i: usize, k: u64) -> [f64; 3] {
        let n = self.drones.max(1) as f64;
        if k == 0 {
            let a = std::f64::consts::TAU * i as f64 / n;
            return [a.cos(), a.sin(), 1.0];
        }
        let r = if k % 2 == 1 { 0.7 } else { 1.2 };
        let a = std::f64::consts::TAU * i as f64 / n + 0.4 * k as f64;
        [r * a.cos(), r * a.sin(), 1.0 + 0.2 * (k % 3) as f64]
    }

    /// Every record of the flight, in log-time order.
    pub fn records(&self) -> Vec<Stamped> {
        let names = self.names();
        let base_hz = self.state_hz.max(1.0);
        let dt = 1.0 / base_hz;
        let ticks = (self.duration_s * base_hz).round() as u64;
        let mut out = Vec::new();
        let mut pos: Vec<[f64; 3]> = (0..self.drones)
            .map(|i| {
                let [x, y, _] = self.target(i, 0);
                [x, y, 0.0]
            })
            .collect();
        let mut formation = u64::MAX;
        let mut in_alarm = false;
        for (i, name) in names.iter().enumerate() {
            out.push(Stamped::new(
                0,
                Record::event(
                    0,
                    LogLevel::Info,
                    EventKind::Connect,
                    Some(name),
                    "connected to sim://",
                ),
            ));
            out.push(Stamped::new(
                0,
                Record::Console {
                    drone: name.clone(),
                    msg: ConsoleLine {
                        timestamp: Time::default(),
                        text: format!("SYS: Crazyflie {i} booted"),
                    },
                },
            ));
        }
        out.push(Stamped::new(
            0,
            Record::event(
                0,
                LogLevel::Info,
                EventKind::Takeoff,
                None,
                "take-off to 1.0 m",
            ),
        ));
        for tick in 0..=ticks {
            let t_ns: Nanos = (tick as f64 * dt * 1e9).round() as Nanos;
            let t = Time::from_ns(t_ns);
            let k = (tick as f64 * dt / self.formation_period_s) as u64;
            let targets: Vec<[f64; 3]> = (0..self.drones)
                .map(|i| {
                    // Once, route cf1 onto cf2's spot so the two come closer than Δ.
                    if k == 2 && i == 0 && self.drones > 1 {
                        let mut p = self.target(1, k);
                        p[0] += 0.9 * self.delta_m;
                        p
                    } else {
                        self.target(i, k)
                    }
                })
                .collect();
            if k != formation {
                formation = k;
                if k > 0 {
                    out.push(Stamped::new(
                        t_ns,
                        Record::event(
                            t_ns,
                            LogLevel::Info,
                            EventKind::Formation,
                            None,
                            format!("formation {k}"),
                        ),
                    ));
                }
                for (i, name) in names.iter().enumerate() {
                    out.push(Stamped::new(
                        t_ns,
                        Record::Target {
                            drone: name.clone(),
                            msg: Target {
                                timestamp: t,
                                position_m: Vector3::from_array(targets[i]),
                                yaw_rad: 0.0,
                                source: if k == 0 {
                                    "takeoff".into()
                                } else {
                                    "formation".into()
                                },
                            },
                        },
                    ));
                }
            }
            let alpha = 1.0 - (-dt / TAU_S).exp();
            let mut states = Vec::with_capacity(self.drones);
            for (i, name) in names.iter().enumerate() {
                let mut v = [0.0; 3];
                for a in 0..3 {
                    let step = (targets[i][a] - pos[i][a]) * alpha;
                    v[a] = step / dt;
                    pos[i][a] += step + 0.002 * jitter(i, tick, a as u64) * alpha;
                }
                let state = DroneState {
                    timestamp: t,
                    cf_time_ms: (t_ns / 1_000_000) as u32 + 1000,
                    position_m: Vector3::from_array(pos[i]),
                    velocity_mps: Vector3::from_array(v),
                    roll_rad: 0.01 * jitter(i, tick, 3),
                    pitch_rad: 0.01 * jitter(i, tick, 4),
                    yaw_rad: 0.0,
                };
                if every(self.state_hz, tick, base_hz) {
                    out.push(Stamped::new(
                        t_ns,
                        Record::State {
                            drone: name.clone(),
                            msg: state.clone(),
                        },
                    ));
                }
                if every(self.setpoint_hz, tick, base_hz) {
                    let command = SetpointCommand::VelocityWorld {
                        vx_mps: v[0],
                        vy_mps: v[1],
                        vz_mps: v[2],
                        yaw_rate_rad_s: 0.0,
                        wire: VelocityWorldWire {
                            vx: v[0] as f32,
                            vy: v[1] as f32,
                            vz: v[2] as f32,
                            yawrate: 0.0,
                        },
                    };
                    out.push(Stamped::new(
                        t_ns,
                        Record::Setpoint {
                            drone: name.clone(),
                            msg: Setpoint {
                                timestamp: t,
                                command,
                            },
                        },
                    ));
                }
                if every(self.link_hz, tick, base_hz) {
                    out.push(Stamped::new(
                        t_ns,
                        Record::Link {
                            drone: name.clone(),
                            msg: LinkStats {
                                timestamp: t,
                                ack_rate: 0.99 - 0.01 * jitter(i, tick, 5).abs(),
                                latency_ms: Some(4.0 + jitter(i, tick, 6)),
                                up_pps: 100.0,
                                down_pps: 120.0,
                                lost_total: tick / 50,
                                rssi_dbm: None,
                                ..Default::default()
                            },
                        },
                    ));
                }
                if every(1.0, tick, base_hz) {
                    out.push(Stamped::new(
                        t_ns,
                        Record::Status {
                            drone: name.clone(),
                            msg: DroneStatus {
                                timestamp: t,
                                battery_v: 4.1 - 0.002 * tick as f64 * dt,
                                battery_state: "battery".into(),
                                supervisor_state: "flying".into(),
                                supervisor_bits: 0b11_0011,
                                estimator_converged: true,
                                flight_phase: "flying".into(),
                                touchdown_speed_mps: None,
                            },
                        },
                    ));
                }
                states.push(state);
            }
            if every(self.planner_hz, tick, base_hz) {
                let res: Vec<f64> = (0..5).map(|j| 0.1 / (j as f64 + 1.0)).collect();
                out.push(Stamped::new(
                    t_ns,
                    Record::Planner(PlannerCall {
                        timestamp: t,
                        solver: "admm".into(),
                        status: "solved".into(),
                        objective: Some(1.0 + jitter(0, tick, 7)),
                        iterations: 5,
                        assemble_ms: 0.5,
                        solve_ms: 3.0 + jitter(1, tick, 8),
                        total_ms: 4.0 + jitter(1, tick, 8),
                        deadline_ms: 100.0,
                        deadline_missed: false,
                        admm_primal_residual: res.clone(),
                        admm_dual_residual: res,
                    }),
                ));
                let sep = scene::separation(
                    t_ns,
                    names.iter().map(String::as_str).zip(pos.iter().copied()),
                    self.delta_m,
                    ALARM_MARGIN_M,
                );
                // One alarm event per episode, when the alarm comes on.
                if sep.alarm && !in_alarm {
                    out.push(Stamped::new(
                        t_ns,
                        Record::event(
                            t_ns,
                            LogLevel::Warning,
                            EventKind::Alarm,
                            None,
                            format!(
                                "{}–{} at {:.3} m",
                                sep.min_a,
                                sep.min_b,
                                sep.min_distance_m.unwrap_or(0.0)
                            ),
                        ),
                    ));
                }
                in_alarm = sep.alarm;
                out.push(Stamped::new(t_ns, Record::Separation(sep)));
            }
            if every(self.scene_hz, tick, base_hz) {
                let plan_of = |i: usize| -> Vec<[f64; 3]> {
                    (0..10)
                        .map(|h| {
                            let w = 1.0 - (-(h as f64) * 0.1 / TAU_S).exp();
                            [0, 1, 2].map(|a| pos[i][a] + (targets[i][a] - pos[i][a]) * w)
                        })
                        .collect()
                };
                for (i, name) in names.iter().enumerate() {
                    out.push(Stamped::new(
                        t_ns,
                        Record::Plan {
                            drone: name.clone(),
                            msg: scene::plan(t_ns, "world", &plan_of(i)),
                        },
                    ));
                }
                out.push(Stamped::new(
                    t_ns,
                    Record::Tf(scene::transforms(
                        t_ns,
                        "world",
                        names.iter().map(String::as_str).zip(states.iter()),
                    )),
                ));
                let drones = names
                    .iter()
                    .enumerate()
                    .map(|(i, n)| SceneDrone {
                        name: n.clone(),
                        position_m: pos[i],
                        target_m: Some(targets[i]),
                        plan_m: plan_of(i),
                    })
                    .collect();
                out.push(Stamped::new(
                    t_ns,
                    Record::Scene(scene::update(&SceneInput {
                        t_ns,
                        delta_m: self.delta_m,
                        alarm_margin_m: ALARM_MARGIN_M,
                        drones,
                        ..Default::default()
                    })),
                ));
            }
            if every(self.ladder_hz, tick, base_hz) && self.drones > 0 {
                let step_index = k as u32;
                let next = tick + (base_hz / self.ladder_hz).round().max(1.0) as u64;
                let done = (next as f64 * dt / self.formation_period_s) as u64 != k;
                out.push(Stamped::new(
                    t_ns,
                    Record::Ladder(LadderSample {
                        timestamp: t,
                        drone: names[0].clone(),
                        step_index,
                        reference_m: targets[0][2],
                        measured_m: pos[0][2],
                        predicted_m: Some(pos[0][2] + 0.001),
                        true_m: Some(pos[0][2] - 0.0005),
                        step: done.then(|| LadderStepMetrics {
                            step_index,
                            from_m: 1.0,
                            to_m: targets[0][2],
                            rise_time_s: Some(1.3),
                            overshoot_pct: 0.0,
                            settling_time_s: Some(2.4),
                            steady_state_error_m: 0.004,
                            max_error_after_settling_m: 0.004,
                            model_rms_error_m: Some(0.002),
                            true_max_error_after_settling_m: Some(0.0035),
                            true_steady_state_error_m: Some(0.0005),
                        }),
                    }),
                ));
            }
        }
        let t_end = out.last().map_or(0, |m| m.log_time_ns);
        out.push(Stamped::new(
            t_end,
            Record::event(t_end, LogLevel::Info, EventKind::Land, None, "landed"),
        ));
        out
    }
}
