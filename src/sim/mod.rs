//! The virtual Crazyflie: a Crazyflie 2.1 with a Flow Deck v2 (or a Lighthouse deck, or
//! motion-capture markers only: [`PositioningDeck`]) running stock firmware,
//! emulated at the CRTP packet level so that `crazyflie_lib::Crazyflie` and every subsystem
//! the console uses work against it unchanged.
//!
//! - [`VirtualCrazyflie`] — the pure, deterministic core: `handle_uplink(now_ns, packet)`,
//!   `advance_to(now_ns)` (1 kHz firmware ticks, physics sub-stepped), `pop_downlink()`,
//!   `truth()`.
//! - [`spawn`] → [`VirtualHandle`] — the thin tokio shell: a task that wakes every 1 ms of
//!   tokio time, moves packets and applies transport faults ([`FaultConfig`]) at the radio
//!   boundary. `crate::link::sim` turns a handle into a `crazyflie_lib` connection.
//!
//! Units: SI and radians inside; the firmware's units (degrees, legacy pitch/yaw signs,
//! 16-bit thrust, mm) appear only in the CRTP codecs, the firmware's own parameter values
//! and the log variables. World frame x forward, y left, z up, floor at z = 0. Time:
//! nanoseconds since the drone booted (its spawn).

mod battery;
pub mod codec;
pub mod config;
mod estimator;
mod filter;
mod firmware;
mod log;
mod logvars;
mod memory;
mod mixer;
mod params;
mod physics;
mod pid;
mod planner;
mod pvalue;
pub mod radio;
pub(crate) mod rng;
mod runner;
mod server;
mod setpoint;
mod supervisor;
mod toc;
mod trajectory;
mod transport;

use serde::Serialize;

use crate::config::{ConfigProblem, check_range};
use crate::vehicle::{FirmwareGains, VehicleParams};

pub use config::{
    BatteryConfig, FaultConfig, LighthouseConfig, NoiseConfig, PositioningDeck, RadioConfig,
    SimConfig,
};
pub use firmware::VirtualCrazyflie;
pub use radio::{RadioCounters, VirtualRadio};
pub use runner::{LinkStats, SimControl, VirtualHandle, spawn, spawn_on_radio};
pub use server::{
    DEVICE_TYPE, FIRMWARE_VERSION, PROTOCOL_VERSION, ROUTE_MARKER_TAG, is_route_marker,
};
pub use supervisor::SupervisorState;
pub use transport::{Transport, TransportStats};

/// Everything that defines one virtual Crazyflie.
#[derive(Clone, Debug, PartialEq)]
pub struct VirtualParams {
    /// Name (used in console text and to derive its random streams from the seed).
    pub name: String,
    /// Physical parameters (profile `[vehicle]`).
    pub vehicle: VehicleParams,
    /// Default PID gains of its firmware (profile `[firmware]`).
    pub gains: FirmwareGains,
    /// Simulator settings (profile `[sim]`).
    pub sim: SimConfig,
    /// This drone's faults (its `[[drone]] faults`, else `[sim.default_faults]`).
    pub faults: FaultConfig,
    /// Where it truly sits on the floor at boot: x, y in m (a z component is ignored: the
    /// floor is z = 0).
    pub start_position_m: [f64; 3],
    /// Its true heading at boot, rad (0 faces +x).
    pub start_yaw_rad: f64,
    /// Its positioning deck (Flow Deck v2 unless the profile says otherwise).
    pub deck: PositioningDeck,
}

impl VirtualParams {
    /// Default vehicle, gains and simulator settings, no faults, at (`x`, `y`) facing `yaw`.
    pub fn new(name: impl Into<String>, start_position_m: [f64; 3], start_yaw_rad: f64) -> Self {
        Self {
            name: name.into(),
            vehicle: VehicleParams::default(),
            gains: FirmwareGains::default(),
            sim: SimConfig::default(),
            faults: FaultConfig::default(),
            start_position_m,
            start_yaw_rad,
            deck: PositioningDeck::Flow,
        }
    }

    /// Checks, reported under `prefix` (e.g. `drone[0]`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        if self.name.is_empty() {
            problems.push(ConfigProblem::new(
                format!("{prefix}.name"),
                "must not be empty",
            ));
        }
        self.vehicle
            .validate(&format!("{prefix}.vehicle"), problems);
        self.sim.validate(&format!("{prefix}.sim"), problems);
        self.faults.validate(&format!("{prefix}.faults"), problems);
        for (i, v) in self.start_position_m.iter().enumerate() {
            check_range(
                problems,
                &format!("{prefix}.start[{i}]"),
                *v,
                -1e4,
                1e4,
                "m",
            );
        }
        check_range(
            problems,
            &format!("{prefix}.start_yaw_rad"),
            self.start_yaw_rad,
            -std::f64::consts::TAU,
            std::f64::consts::TAU,
            "rad",
        );
    }
}

/// The true state of a virtual Crazyflie (what a motion-capture system would see, plus the
/// firmware's internal state), for tests and the console's "sim truth" view.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TruthState {
    pub name: String,
    /// Simulated time, ns since boot.
    pub time_ns: u64,
    /// World position, m.
    pub position_m: [f64; 3],
    /// World velocity, m/s.
    pub velocity_mps: [f64; 3],
    /// Roll, pitch (positive = nose down), yaw, rad (ZYX, right-handed).
    pub rpy_rad: [f64; 3],
    /// Body → world attitude (x, y, z, w).
    pub quaternion_xyzw: [f64; 4],
    /// Body rates, rad/s.
    pub body_rates_rps: [f64; 3],
    /// Motor commands M1..M4, 16-bit.
    pub motor_cmd: [u16; 4],
    /// Actual motor thrusts M1..M4, N.
    pub motor_thrust_n: [f64; 4],
    /// Resting on the floor.
    pub on_ground: bool,
    pub supervisor: SupervisorState,
    /// `supervisor.info` bitfield.
    pub supervisor_info: u16,
    /// The firmware's position estimate (estimator frame), m.
    pub estimate_position_m: [f64; 3],
    /// The firmware's yaw estimate, rad.
    pub estimate_yaw_rad: f64,
    /// Battery terminal voltage (no measurement noise), V.
    pub vbat_v: f64,
    /// Battery state of charge, %.
    pub battery_percent: f64,
    /// False once the link has been cut.
    pub link_up: bool,
}
