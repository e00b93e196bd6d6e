//! cfswarm's own message types (schema names `cfswarm.*`, JSON with a JSON Schema each).
//!
//! Units: SI and radians in fields whose names carry the unit (`position_m`,
//! `yaw_rate_rad_s`, `latency_ms`); the `wire` parts of a setpoint hold exactly what went to
//! crazyflie-lib, in the firmware's units (degrees, deg/s, 16-bit thrust). Positions are in
//! the world frame (x forward, y left, z up). `timestamp` is the run clock, like the MCAP
//! log time. Unknown values are `None` (JSON `null`). JSON has no NaN: a non-finite
//! float (a diverged estimator) is written as `null` and read back as NaN.
//! No nested arrays anywhere (Foxglove's FoxQL cannot plot them).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::foxglove::{Quaternion, Time, Vector3, nan_if_null, nan_if_null_f32};

/// `/<drone>/state`: the state estimate as received from the Crazyflie.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct DroneState {
    pub timestamp: Time,
    /// The Crazyflie's own log timestamp, ms since its boot.
    pub cf_time_ms: u32,
    pub position_m: Vector3,
    pub velocity_mps: Vector3,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub roll_rad: f64,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub pitch_rad: f64,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub yaw_rad: f64,
}

/// `/<drone>/truth`: a virtual drone's true state, sampled from the simulator by the mission
/// (never from a real drone). What the flight really did, next to what the console believed
/// (`/state`): the safety tests read the final state and the touchdown speed from it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TruthSample {
    pub timestamp: Time,
    /// World position, m.
    pub position_m: Vector3,
    /// World velocity, m/s.
    pub velocity_mps: Vector3,
    /// Resting on the floor.
    pub on_ground: bool,
    /// True if every motor command is zero.
    pub motors_off: bool,
    /// The motor commands M1..M4 (16-bit; 65535 is saturation).
    #[serde(default)]
    pub motor_cmd: [u16; 4],
    /// The firmware supervisor's state (`Locked`, `Flying`, …).
    pub supervisor_state: String,
}

/// `/<drone>/prediction`: the live model check (`mission::core::model_check`): RMS over the
/// last `window_s` of the measured state minus what the mode's model predicted for each
/// instant — the height from the mode's height loop driven by the references sent, x/y from
/// the plan — and whether the model still describes the drone.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PredictionCheck {
    pub timestamp: Time,
    /// Which loop's model: `onboard` or `offboard`.
    pub model: String,
    /// RMS of the horizontal residual, m (`None`: no plan drove the drone in the window).
    pub rms_xy_m: Option<f64>,
    /// RMS of the height residual, m.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub rms_z_m: f64,
    /// RMS of the 3-D residual, m (what the warning is judged on).
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub rms_m: f64,
    /// The window, s, and the warning threshold, m.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub window_s: f64,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub threshold_m: f64,
    /// The model no longer describes the drone.
    pub warning: bool,
    /// The mass that flies over the profile's, from the thrust the controller logs
    /// (`mission::core::model_check::ThrustCheck`; `None`: no full window of flight yet).
    #[serde(default)]
    pub mass_ratio: Option<f64>,
}

/// `/<drone>/mocap`: a motion-capture pose the console forwarded to the drone (CRTP
/// localization: external pose, or external position when `orientation` is absent), in the
/// mocap's frame (= the world frame), m.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MocapPose {
    pub timestamp: Time,
    /// The rigid body's name in the stream.
    pub rigid_body: String,
    pub position_m: Vector3,
    /// Body → world attitude sent with it (external pose), if any.
    pub orientation: Option<Quaternion>,
    /// Age of the pose when it was sent, s.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub age_s: f64,
}

/// `/<drone>/log`: the profile's extra firmware log variables (`[firmware_logging]`), as the
/// drone reported them, in the firmware's own units (each variable's TOC type, read as a
/// number). A list of name/value pairs, not nested arrays: Foxglove plots one with
/// `/cf1/log.variables[:]{name=="pm.vbat"}.value`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LogVariables {
    pub timestamp: Time,
    /// The Crazyflie's own log timestamp, ms since its boot.
    pub cf_time_ms: u32,
    pub variables: Vec<LogVariable>,
}

/// One firmware log variable's value.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LogVariable {
    /// The firmware's full name, `group.name`.
    pub name: String,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub value: f64,
}

/// `/<drone>/setpoint`: what was sent to the drone this tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Setpoint {
    pub timestamp: Time,
    pub command: SetpointCommand,
}

/// A setpoint in SI units, with the arguments of the crazyflie-lib call that sent it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum SetpointCommand {
    /// On-board velocity control in the world frame (`setpoint_velocity_world`).
    VelocityWorld {
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        vx_mps: f64,
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        vy_mps: f64,
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        vz_mps: f64,
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        yaw_rate_rad_s: f64,
        wire: VelocityWorldWire,
    },
    /// On-board hover: body-frame velocity at an absolute height (`setpoint_hover`).
    Hover {
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        vx_mps: f64,
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        vy_mps: f64,
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        yaw_rate_rad_s: f64,
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        z_m: f64,
        wire: HoverWire,
    },
    /// On-board position control (`setpoint_position`).
    Position {
        position_m: Vector3,
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        yaw_rad: f64,
        wire: PositionWire,
    },
    /// Off-board: body rates and collective thrust (`setpoint_rpyt` in rate mode).
    Rates {
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        roll_rate_rad_s: f64,
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        pitch_rate_rad_s: f64,
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        yaw_rate_rad_s: f64,
        #[serde(deserialize_with = "nan_if_null")]
        #[schemars(with = "Option<f64>")]
        thrust_n: f64,
        wire: RatesWire,
    },
    /// Motors off (`setpoint_stop`).
    Stop,
}

/// Arguments of `setpoint_velocity_world`: m/s and deg/s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct VelocityWorldWire {
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub vx: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub vy: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub vz: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub yawrate: f32,
}

/// Arguments of `setpoint_hover`: m/s (body frame), deg/s, m.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct HoverWire {
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub vx: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub vy: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub yawrate: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub zdistance: f32,
}

/// Arguments of `setpoint_position`: m and degrees.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PositionWire {
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub x: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub y: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub z: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub yaw: f32,
}

/// Arguments of `setpoint_rpyt`: deg/s with the signs the library takes, 16-bit thrust.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RatesWire {
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub roll: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub pitch: f32,
    #[serde(deserialize_with = "nan_if_null_f32")]
    #[schemars(with = "Option<f32>")]
    pub yawrate: f32,
    pub thrust: u16,
}

/// `/<drone>/target`: the position the drone is currently sent towards.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Target {
    pub timestamp: Time,
    pub position_m: Vector3,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub yaw_rad: f64,
    /// Where the target came from: `formation`, `manual`, `takeoff`, `land`, `ladder`, …
    pub source: String,
}

/// `/<drone>/link`: link quality over the last reporting interval.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LinkStats {
    pub timestamp: Time,
    /// Fraction of uplink packets acknowledged, 0–1.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub ack_rate: f64,
    /// Round-trip latency (e.g. a link-service ping), ms; `None` if not measured.
    pub latency_ms: Option<f64>,
    /// Packets per second, console → drone.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub up_pps: f64,
    /// Packets per second, drone → console.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub down_pps: f64,
    /// Packets lost since the link was opened (cumulative).
    pub lost_total: u64,
    /// Received signal strength, dBm (Crazyradio only).
    pub rssi_dbm: Option<f64>,
    /// Radio transactions acknowledged over all sent (data, null and resends), 0–1, from the
    /// radio link (crazyflie-link's `link_quality`, or the virtual radio's); `None` off a radio.
    #[serde(default)]
    pub radio_ack_rate: Option<f64>,
    /// Mean hardware retransmits per acknowledged transaction.
    #[serde(default)]
    pub radio_retries: Option<f64>,
    /// Radio transactions per second (data + null polls + resends).
    #[serde(default)]
    pub radio_tx_per_s: Option<f64>,
    /// Which radio the link uses (`radio0`, `dongle0`), for per-radio records the radio itself.
    #[serde(default)]
    pub radio: Option<String>,
}

/// `/<drone>/status`: slow-changing health of one drone.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct DroneStatus {
    pub timestamp: Time,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub battery_v: f64,
    /// `pm.state`: battery, charging, charged, low_power, shut_down (or unknown).
    pub battery_state: String,
    /// `supervisor.info` state name (e.g. `ready_to_fly`, `flying`, `locked`).
    pub supervisor_state: String,
    /// `supervisor.info` bitfield as received.
    pub supervisor_bits: u16,
    pub estimator_converged: bool,
    /// The console's flight phase for this drone (e.g. `idle`, `takeoff`, `flying`, `landing`).
    pub flight_phase: String,
    /// Descent speed at the drone's last confirmed touchdown, m/s (absent until it lands).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub touchdown_speed_mps: Option<f64>,
}

/// `/<drone>/console`: one line of firmware console text.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ConsoleLine {
    pub timestamp: Time,
    pub text: String,
}

/// `/planner`: one planner call.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PlannerCall {
    pub timestamp: Time,
    /// `centralised` or `admm` (or whatever the planner calls itself).
    pub solver: String,
    /// Solver outcome (`solved`, `almost_solved`, `max_iterations`, `infeasible`, …).
    pub status: String,
    pub objective: Option<f64>,
    pub iterations: u32,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub assemble_ms: f64,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub solve_ms: f64,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub total_ms: f64,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub deadline_ms: f64,
    pub deadline_missed: bool,
    /// ADMM primal residual per iteration (empty for the centralised solver).
    pub admm_primal_residual: Vec<f64>,
    /// ADMM dual residual per iteration.
    pub admm_dual_residual: Vec<f64>,
}

/// One drone pair's distance in `/separation`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PairDistance {
    pub a: String,
    pub b: String,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub distance_m: f64,
}

/// `/separation`: all pairwise distances (flat), the minimum and its margin to Δ.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Separation {
    pub timestamp: Time,
    pub pairs: Vec<PairDistance>,
    /// Smallest pairwise distance, m (`None` with fewer than two drones).
    pub min_distance_m: Option<f64>,
    pub min_a: String,
    pub min_b: String,
    /// Minimum safe distance Δ, m (the collision constraint's radius).
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub delta_m: f64,
    /// The alarm fires when the minimum is below Δ + this margin, m.
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub alarm_margin_m: f64,
    /// `min_distance_m - delta_m`, m (negative: Δ violated).
    pub clearance_m: Option<f64>,
    pub alarm: bool,
}

/// `/ladder`: one sample of a ladder step test.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LadderSample {
    pub timestamp: Time,
    pub drone: String,
    pub step_index: u32,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub reference_m: f64,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub measured_m: f64,
    /// The linear model's prediction for this instant, m.
    pub predicted_m: Option<f64>,
    /// A virtual drone's true height at this instant (simulator only), m; `measured_m` is
    /// the drone's own estimate (`stateEstimateZ`, 1 mm resolution).
    pub true_m: Option<f64>,
    /// Set on the sample that completes a step.
    pub step: Option<LadderStepMetrics>,
}

/// Metrics of one completed ladder step.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LadderStepMetrics {
    pub step_index: u32,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub from_m: f64,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub to_m: f64,
    /// 10–90 % rise time, s.
    pub rise_time_s: Option<f64>,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub overshoot_pct: f64,
    /// Time to stay within the settling band, s.
    pub settling_time_s: Option<f64>,
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub steady_state_error_m: f64,
    /// Largest |measured − reference| after settling, m (the seed's "maximum height error").
    #[serde(deserialize_with = "nan_if_null")]
    #[schemars(with = "Option<f64>")]
    pub max_error_after_settling_m: f64,
    /// RMS of measured − predicted over the step, m.
    pub model_rms_error_m: Option<f64>,
    /// The same largest error on a virtual drone's true height (simulator only), m.
    pub true_max_error_after_settling_m: Option<f64>,
    /// Mean true-height error over the step's last second (simulator only), m.
    pub true_steady_state_error_m: Option<f64>,
}
