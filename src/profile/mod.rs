//! Profiles: a swarm is data. A profile (`profiles/*.toml`) names the drones (name, link URI,
//! start position — which becomes the drone's Kalman origin — and targets), the flight mode,
//! the safety radius Δ, and the settings of every subsystem (MPC, LQR, vehicle, simulator,
//! ladder test, recording).
//!
//! This module owns the raw TOML → validated [`Profile`] step: unknown keys are rejected,
//! ranges and cross-field rules are checked, and every problem is reported with the file,
//! the dotted key, the reason, and the line/column where TOML gives them ([`ProfileError`]).
//!
//! Frames and units: positions are metres in the shared world frame (x forward, y left,
//! z up; the origin is the lab's chosen floor point); yaw in radians (0 = facing +x).

pub mod agents;
mod failsafe;
mod load;
pub mod params;
mod positioning;
mod uri;

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;

pub use agents::{AgentsConfig, AgentsMode};
pub use failsafe::FailsafeConfig;
pub use load::{Located, ProfileError, load_file, load_str};
pub use params::FirmwareParam;
pub use positioning::{MocapConfig, MocapSend, MocapSource, PositioningConfig, PositioningSystem};
pub use uri::LinkUri;

use crate::config::{ConfigProblem, check_range};
use crate::control::LqrConfig;
use crate::plan::{MpcConfig, SolverKind};
pub use crate::record::RecordConfig;
use crate::sim::{FaultConfig, SimConfig};
use crate::vehicle::{FirmwareGains, VehicleParams};

/// The profile `cargo run --release` and `cfswarm fly` use when none is given: three virtual
/// Crazyflies in the seed's 3-agent setting. Embedded so the binary works from any directory.
pub const DEFAULT_PROFILE_NAME: &str = "sim-3";
/// Text of `profiles/sim-3.toml`, embedded at build time.
pub const DEFAULT_PROFILE_TOML: &str = include_str!("../../profiles/sim-3.toml");
/// Text of `profiles/ladder.toml` (the default of `cfswarm ladder`), embedded at build time.
pub const LADDER_PROFILE_TOML: &str = include_str!("../../profiles/ladder.toml");

/// Who closes the outer loop.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FlightMode {
    /// The firmware's PID cascade stabilises the drone; the host streams velocity setpoints
    /// (and height) from the MPC planner.
    #[default]
    Onboard,
    /// The host closes the outer loop with an LQR over the hover model and streams body rates
    /// and thrust (legacy RPYT in rate mode).
    Offboard,
}

impl std::fmt::Display for FlightMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Onboard => "on-board",
            Self::Offboard => "off-board",
        })
    }
}

/// The file as written (serde layer). Validated into [`Profile`] by [`load_str`].
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ProfileFile {
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub mode: FlightMode,
    #[serde(default)]
    pub flight: FlightConfig,
    #[serde(default)]
    pub arena: Option<Arena>,
    #[serde(default, rename = "drone")]
    pub drones: Vec<DroneFile>,
    #[serde(default, rename = "formation")]
    pub formations: Vec<FormationFile>,
    #[serde(default)]
    pub vehicle: VehicleParams,
    #[serde(default)]
    pub firmware: FirmwareGains,
    #[serde(default)]
    pub ladder: LadderConfig,
    #[serde(default)]
    pub record: RecordConfig,
    #[serde(default)]
    pub mpc: MpcConfig,
    #[serde(default)]
    pub lqr: LqrConfig,
    #[serde(default)]
    pub sim: SimConfig,
    #[serde(default)]
    pub failsafe: FailsafeConfig,
    #[serde(default)]
    pub agents: AgentsConfig,
    /// Firmware parameters for every drone ([`params`]).
    #[serde(default)]
    pub firmware_params: toml::Table,
    #[serde(default)]
    pub firmware_logging: FirmwareLogging,
    #[serde(default)]
    pub positioning: PositioningConfig,
}

/// `[firmware_logging]`: extra firmware log variables recorded for every drone (to
/// `/<drone>/log`), as Crazyswarm2's `firmware_logging` custom topics; a drone's own
/// `firmware_logging = [...]` adds to them. They take radio airtime like the console's own
/// telemetry ([`crate::link::budget`] counts them).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FirmwareLogging {
    /// Log period of the extra variables, ms (10 ms units, as the firmware's log blocks).
    pub period_ms: u32,
    /// Full names (`group.name`, e.g. `pm.vbat`), logged by every drone.
    pub variables: Vec<String>,
}

impl Default for FirmwareLogging {
    fn default() -> Self {
        Self {
            period_ms: 100,
            variables: Vec::new(),
        }
    }
}

impl FirmwareLogging {
    pub(crate) fn validate(&self, problems: &mut Vec<ConfigProblem>) {
        check_range(
            problems,
            "firmware_logging.period_ms",
            self.period_ms as f64,
            10.0,
            10_000.0,
            "ms",
        );
        if !self.period_ms.is_multiple_of(10) {
            problems.push(ConfigProblem::new(
                "firmware_logging.period_ms",
                format!(
                    "{} ms is not a multiple of 10 ms (log blocks run in 10 ms units)",
                    self.period_ms
                ),
            ));
        }
        check_log_names(&self.variables, "firmware_logging.variables", problems);
    }
}

/// Every name is `group.name`, once.
pub(crate) fn check_log_names(names: &[String], key: &str, problems: &mut Vec<ConfigProblem>) {
    for (i, n) in names.iter().enumerate() {
        let parts: Vec<&str> = n.split('.').collect();
        let ok = parts.len() == 2
            && parts
                .iter()
                .all(|p| !p.is_empty() && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
        if !ok {
            problems.push(ConfigProblem::new(
                format!("{key}[{i}]"),
                format!("`{n}` is not a log variable name; expected group.name (e.g. pm.vbat)"),
            ));
        } else if names[..i].contains(n) {
            problems.push(ConfigProblem::new(
                format!("{key}[{i}]"),
                format!("`{n}` is listed twice"),
            ));
        }
    }
}

/// One `[[drone]]` entry as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct DroneFile {
    pub name: String,
    pub uri: String,
    /// `[x, y]` on the floor or `[x, y, z]`, metres.
    pub start: Vec<f64>,
    #[serde(default)]
    pub start_yaw_rad: f64,
    #[serde(default)]
    pub faults: Option<FaultConfig>,
    /// `false`: the drone stays on the shelf (Crazyswarm2's `enabled`): checked like the
    /// others, but not connected, planned or flown; formation targets for it are ignored.
    #[serde(default = "enabled_by_default")]
    pub enabled: bool,
    /// This drone's own firmware parameters, over the shared `[firmware_params]`.
    #[serde(default)]
    pub firmware_params: toml::Table,
    /// Extra log variables of this drone, besides `[firmware_logging] variables`.
    #[serde(default)]
    pub firmware_logging: Vec<String>,
    /// This drone's positioning system (default: `[positioning] system`).
    #[serde(default)]
    pub positioning: Option<PositioningSystem>,
    /// Its name in the motion-capture stream (mocap only; default: the drone's name).
    #[serde(default)]
    pub rigid_body: Option<String>,
}

fn enabled_by_default() -> bool {
    true
}

/// One `[[formation]]` entry as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FormationFile {
    pub name: String,
    /// How long the formation is held before the next one (headless script and `auto` mode), s.
    #[serde(default = "default_hold_s")]
    pub hold_s: f64,
    /// Target `[x, y]` (metres) per drone name; drones not named keep their previous target.
    pub targets: BTreeMap<String, Vec<f64>>,
}

fn default_hold_s() -> f64 {
    10.0
}

/// `[flight]`: what every flight shares.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FlightConfig {
    /// Safety radius Δ, m: the minimum allowed distance between any two drones.
    pub safety_radius_m: f64,
    /// Alarm margin above Δ, m: separations below Δ + margin raise a warning.
    pub alarm_margin_m: f64,
    /// The planner keeps the drones Δ + this apart in its plans, m: a buffer for tracking
    /// and estimation error, so the flown separation stays at or above Δ.
    pub plan_margin_m: f64,
    /// `[flight.plan_margin_by_solver]`: a planner's own margin in place of `plan_margin_m`,
    /// m. The tracking error a margin must cover depends on the planner: the centralised plans
    /// pack a crowd at exactly Δ + margin, the corridors leave slack (sim-25 in real time:
    /// the centralised planner lost Δ at 8 cm, the corridors kept 0.345–0.408 m at 8–12 cm).
    pub plan_margin_by_solver: SolverMargins,
    /// Flight height for take-off and formations, m.
    pub height_m: f64,
    /// Take-off duration (floor → height), s.
    pub takeoff_s: f64,
    /// Landing duration (height → floor), s.
    pub land_s: f64,
    /// Per-drone connect timeout (link open, TOC fetch, params), s.
    pub connect_timeout_s: f64,
    /// Per-drone Kalman origin timeout (reset → variances converged), s.
    pub origin_timeout_s: f64,
    /// State-estimate log period, ms (10 ms = 100 Hz, the firmware's fastest).
    pub telemetry_period_ms: u32,
    /// On-board setpoint stream rate, Hz (must stay well inside the 500 ms watchdog).
    pub setpoint_rate_hz: f64,
    /// A drone has reached its target when within this distance, m.
    pub reach_tolerance_m: f64,
    /// Arm each drone's emergency-stop watchdog once connected and ping it every 250 ms:
    /// if the console dies (or its link does), the firmware cuts the motors 1 s after the
    /// last ping and locks (a drop from flight height). Off by default; for labs that want
    /// motors off rather than the firmware's level-out. Firmware `supervisor.c`
    /// (`supervisorRequestEmergencyStopWatchdog`, 1000 ms); cannot be disarmed until reboot.
    pub emergency_stop_watchdog: bool,
    /// The live model check (`mission::core::model_check`): RMS window, s.
    pub model_check_window_s: f64,
    /// The model check warns when the RMS of (measured − predicted) position over the
    /// window exceeds this, m.
    pub model_check_rms_m: f64,
}

/// Per-planner planning margins, m; a planner without one uses `flight.plan_margin_m`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SolverMargins {
    pub centralised: Option<f64>,
    pub distributed: Option<f64>,
    pub corridors: Option<f64>,
}

impl FlightConfig {
    /// The margin `solver` plans with over Δ, m.
    pub fn plan_margin_for(&self, solver: SolverKind) -> f64 {
        let own = match solver {
            SolverKind::Centralised => self.plan_margin_by_solver.centralised,
            SolverKind::Distributed => self.plan_margin_by_solver.distributed,
            SolverKind::Corridors => self.plan_margin_by_solver.corridors,
        };
        own.unwrap_or(self.plan_margin_m)
    }
}

impl Default for FlightConfig {
    fn default() -> Self {
        Self {
            safety_radius_m: 0.33,
            alarm_margin_m: 0.05,
            plan_margin_m: 0.03,
            plan_margin_by_solver: SolverMargins::default(),
            height_m: 0.5,
            takeoff_s: 2.5,
            land_s: 2.5,
            connect_timeout_s: 10.0,
            origin_timeout_s: 6.0,
            telemetry_period_ms: 10,
            setpoint_rate_hz: 20.0,
            reach_tolerance_m: 0.05,
            emergency_stop_watchdog: false,
            model_check_window_s: 1.0,
            model_check_rms_m: 0.03,
        }
    }
}

/// `[arena]`: the flyable box (geofence), metres, world frame.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Arena {
    pub x_m: [f64; 2],
    pub y_m: [f64; 2],
    #[serde(default = "default_ceiling")]
    pub z_max_m: f64,
}

fn default_ceiling() -> f64 {
    2.0
}

impl Arena {
    /// True if `(x, y)` lies inside the box.
    pub fn contains_xy(&self, x: f64, y: f64) -> bool {
        x >= self.x_m[0] && x <= self.x_m[1] && y >= self.y_m[0] && y <= self.y_m[1]
    }
}

/// Which controller flies a ladder test.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LadderMode {
    Offboard,
    Onboard,
    /// Off-board first, then on-board, for comparison.
    Both,
}

/// `[ladder]`: the height step test of the off-board LQR.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LadderConfig {
    /// Drone that flies the ladder (default: the first drone).
    pub drone: Option<String>,
    /// Height references stepped through after take-off, m.
    pub heights_m: Vec<f64>,
    /// Hold time of each step, s.
    pub hold_s: f64,
    pub mode: LadderMode,
    /// Settling band for the settling-time metric, m.
    pub settle_band_m: f64,
    /// The settled hover of a step starts this long after the step, s: the maximum height
    /// error is taken from there to the next step (the seed's "max error ≤ 2 cm").
    pub steady_after_s: f64,
}

impl Default for LadderConfig {
    fn default() -> Self {
        Self {
            drone: None,
            heights_m: vec![0.3, 0.5, 0.7, 0.9, 0.5],
            hold_s: 5.0,
            mode: LadderMode::Offboard,
            settle_band_m: 0.02,
            steady_after_s: 3.0,
        }
    }
}

/// One drone, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct DroneConfig {
    pub name: String,
    pub uri: LinkUri,
    /// Start position on the floor, m (world frame): the drone's Kalman origin.
    pub start_m: [f64; 3],
    pub start_yaw_rad: f64,
    /// Simulator faults for this drone (only used by virtual Crazyflies; `None`: the
    /// profile's `[sim] default_faults`).
    pub faults: Option<FaultConfig>,
    /// Firmware parameters written (and read back) at connect: the shared ones with this
    /// drone's own on top ([`params`]).
    pub firmware_params: Vec<FirmwareParam>,
    /// Extra firmware log variables recorded to `/<drone>/log` (shared ones, then its own).
    pub log_variables: Vec<String>,
    /// Their log period, ms (`[firmware_logging] period_ms`).
    pub log_period_ms: u32,
    /// Its positioning system (its own `positioning`, else `[positioning] system`).
    pub positioning: PositioningSystem,
    /// Its name in the motion-capture stream (mocap; the drone's name unless given).
    pub rigid_body: String,
}

/// A set of targets, validated: one `[x, y]` per drone (in drone order), m.
#[derive(Clone, Debug, PartialEq)]
pub struct Formation {
    pub name: String,
    pub hold_s: f64,
    pub targets_m: Vec<[f64; 2]>,
}

/// A validated profile.
#[derive(Clone, Debug)]
pub struct Profile {
    pub name: String,
    /// Where it was loaded from (`None` for the embedded default).
    pub path: Option<PathBuf>,
    /// The TOML text, recorded with every flight.
    pub source: String,
    pub description: String,
    pub mode: FlightMode,
    pub flight: FlightConfig,
    pub arena: Option<Arena>,
    /// The drones that fly (those with `enabled = false` are left out).
    pub drones: Vec<DroneConfig>,
    /// Names of the drones on the shelf (`enabled = false`), in profile order.
    pub shelved: Vec<String>,
    pub formations: Vec<Formation>,
    pub vehicle: VehicleParams,
    pub firmware: FirmwareGains,
    pub ladder: LadderConfig,
    pub record: RecordConfig,
    pub mpc: MpcConfig,
    pub lqr: LqrConfig,
    pub sim: SimConfig,
    pub failsafe: FailsafeConfig,
    pub firmware_logging: FirmwareLogging,
    /// Where the planning agents run (`[agents]`).
    pub agents: AgentsConfig,
    pub positioning: PositioningConfig,
}

impl Profile {
    /// The embedded default profile (`profiles/sim-3.toml`).
    pub fn embedded_default() -> Result<Self, ProfileError> {
        load_str(DEFAULT_PROFILE_TOML, "profiles/sim-3.toml (embedded)", None)
    }

    /// The embedded ladder profile (`profiles/ladder.toml`).
    pub fn embedded_ladder() -> Result<Self, ProfileError> {
        load_str(LADDER_PROFILE_TOML, "profiles/ladder.toml (embedded)", None).map(|mut p| {
            p.name = "ladder".into();
            p
        })
    }

    /// Index of the drone called `name`.
    pub fn drone_index(&self, name: &str) -> Option<usize> {
        self.drones.iter().position(|d| d.name == name)
    }
}

impl FlightConfig {
    pub(crate) fn validate(&self, problems: &mut Vec<ConfigProblem>) {
        let p = problems;
        check_range(
            p,
            "flight.safety_radius_m",
            self.safety_radius_m,
            0.05,
            3.0,
            "m",
        );
        check_range(
            p,
            "flight.alarm_margin_m",
            self.alarm_margin_m,
            0.0,
            1.0,
            "m",
        );
        check_range(p, "flight.plan_margin_m", self.plan_margin_m, 0.0, 0.5, "m");
        let own = &self.plan_margin_by_solver;
        for (key, margin) in [
            ("centralised", own.centralised),
            ("distributed", own.distributed),
            ("corridors", own.corridors),
        ] {
            if let Some(m) = margin {
                let key = format!("flight.plan_margin_by_solver.{key}");
                check_range(p, &key, m, 0.0, 0.5, "m");
            }
        }
        check_range(
            p,
            "flight.model_check_window_s",
            self.model_check_window_s,
            0.2,
            10.0,
            "s",
        );
        check_range(
            p,
            "flight.model_check_rms_m",
            self.model_check_rms_m,
            0.005,
            1.0,
            "m",
        );
        check_range(p, "flight.height_m", self.height_m, 0.2, 3.0, "m");
        check_range(p, "flight.takeoff_s", self.takeoff_s, 0.5, 20.0, "s");
        check_range(p, "flight.land_s", self.land_s, 0.5, 20.0, "s");
        check_range(
            p,
            "flight.connect_timeout_s",
            self.connect_timeout_s,
            0.5,
            120.0,
            "s",
        );
        check_range(
            p,
            "flight.origin_timeout_s",
            self.origin_timeout_s,
            0.5,
            60.0,
            "s",
        );
        check_range(
            p,
            "flight.telemetry_period_ms",
            self.telemetry_period_ms as f64,
            10.0,
            1000.0,
            "ms",
        );
        if !self.telemetry_period_ms.is_multiple_of(10) {
            p.push(ConfigProblem::new(
                "flight.telemetry_period_ms",
                format!(
                    "{} ms is not a multiple of 10 ms (log blocks run in 10 ms units)",
                    self.telemetry_period_ms
                ),
            ));
        }
        check_range(
            p,
            "flight.setpoint_rate_hz",
            self.setpoint_rate_hz,
            4.0,
            200.0,
            "Hz",
        );
        check_range(
            p,
            "flight.reach_tolerance_m",
            self.reach_tolerance_m,
            0.005,
            1.0,
            "m",
        );
    }
}

impl LadderConfig {
    pub(crate) fn validate(&self, problems: &mut Vec<ConfigProblem>) {
        if self.heights_m.is_empty() {
            problems.push(ConfigProblem::new(
                "ladder.heights_m",
                "needs at least one height",
            ));
        }
        for (i, h) in self.heights_m.iter().enumerate() {
            check_range(
                problems,
                &format!("ladder.heights_m[{i}]"),
                *h,
                0.1,
                3.0,
                "m",
            );
        }
        check_range(problems, "ladder.hold_s", self.hold_s, 1.0, 120.0, "s");
        check_range(
            problems,
            "ladder.settle_band_m",
            self.settle_band_m,
            0.001,
            0.5,
            "m",
        );
        // Compared with hold_s only when that is valid (its own rule reports it otherwise).
        let hold_ok = self.hold_s.is_finite() && (1.0..=120.0).contains(&self.hold_s);
        if hold_ok
            && !(self.steady_after_s.is_finite()
                && self.steady_after_s >= 0.0
                && self.steady_after_s < self.hold_s)
        {
            problems.push(ConfigProblem::new(
                "ladder.steady_after_s",
                format!(
                    "{} s: expected 0 ..< hold_s ({} s), or no step has a settled hover to measure",
                    self.steady_after_s, self.hold_s
                ),
            ));
        }
    }
}
