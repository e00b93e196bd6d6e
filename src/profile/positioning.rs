//! Profile section `[positioning]` and the per-drone `positioning` / `rigid_body` keys: which
//! positioning system gives each drone its position estimate, and the settings of each.
//!
//! - `flowdeck` (the default): the Flow Deck v2's optical flow and ToF ranger, a relative
//!   estimate; the console writes the Kalman origin from the profile's start position.
//! - `lighthouse`: the Lighthouse deck and the lab's base stations, an absolute estimate in
//!   the base stations' frame (the lab's world frame); no origin is written.
//! - `mocap`: an external motion-capture system whose poses the console forwards to the
//!   drone (CRTP localization port, external pose / position packets).
//!
//! Units: m, s, Hz, ms (names carry them). What each system does at connect lives in
//! `crate::mission::positioning`.

use std::net::SocketAddr;

use serde::Deserialize;

use crate::config::{ConfigProblem, check_range};

/// Which positioning system a drone flies with.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PositioningSystem {
    /// Flow Deck v2 (relative: the origin is set from the profile's start position).
    #[default]
    Flowdeck,
    /// Lighthouse deck and base stations (absolute, on board).
    Lighthouse,
    /// External poses from a motion-capture system, forwarded by the console.
    Mocap,
}

impl std::fmt::Display for PositioningSystem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Flowdeck => "flowdeck",
            Self::Lighthouse => "lighthouse",
            Self::Mocap => "mocap",
        })
    }
}

/// Where the motion-capture poses come from.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MocapSource {
    /// The virtual drones' true poses with noise (simulator only: every mocap drone must
    /// be `sim://`).
    #[default]
    Virtual,
    /// JSON datagrams on a UDP socket (`listen`), one or more bodies per datagram (format in
    /// `crate::mission::mocap`).
    Udp,
}

/// What the console sends for each pose.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MocapSend {
    /// Position and attitude quaternion (localization generic channel, `EXT_POSE`).
    #[default]
    Pose,
    /// Position only (localization channel 0): for markers too few to give an attitude.
    Position,
}

/// `[positioning.mocap]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MocapConfig {
    pub source: MocapSource,
    /// UDP address the console listens on for pose datagrams (`source = "udp"`).
    pub listen: Option<String>,
    /// Poses forwarded to each drone per second, Hz (Crazyswarm2 sends 100 Hz; 50 Hz keeps a
    /// shared radio's budget).
    pub rate_hz: f64,
    pub send: MocapSend,
    /// A pose older than this is not forwarded, and the drone's pose counts as lost, ms.
    pub stale_ms: u32,
    /// Virtual source: white noise on each position axis, m (1σ).
    pub noise_m: f64,
    /// Virtual source: white noise on each attitude angle, rad (1σ).
    pub noise_rad: f64,
}

impl Default for MocapConfig {
    fn default() -> Self {
        Self {
            source: MocapSource::Virtual,
            listen: None,
            rate_hz: 50.0,
            send: MocapSend::Pose,
            stale_ms: 250,
            noise_m: 0.001,
            noise_rad: 0.002,
        }
    }
}

/// `[positioning]`: the system every drone uses unless its `[[drone]]` says otherwise, and
/// the checks made at connect.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PositioningConfig {
    /// The default system of every drone.
    pub system: PositioningSystem,
    /// Lighthouse and mocap: at connect, the drone's absolute estimate must lie this close to
    /// its profile start position, or the drone is refused (placed on the wrong spot), m.
    pub start_tolerance_m: f64,
    /// Lighthouse: base stations that must be active (geometry, calibration and sweeps).
    pub min_base_stations: u32,
    /// Lighthouse and mocap: a drone in flight whose absolute positioning has been lost this
    /// long (base stations out of sight, no mocap pose) is landed by the console — its
    /// estimate only predicts from the IMU and drifts away, s.
    pub lost_land_s: f64,
    pub mocap: MocapConfig,
}

impl Default for PositioningConfig {
    fn default() -> Self {
        Self {
            system: PositioningSystem::Flowdeck,
            start_tolerance_m: 0.2,
            min_base_stations: 2,
            lost_land_s: 1.0,
            mocap: MocapConfig::default(),
        }
    }
}

impl PositioningConfig {
    /// Range checks of the section itself (cross-checks with the drones are in
    /// [`check_drones`]).
    pub(crate) fn validate(&self, problems: &mut Vec<ConfigProblem>) {
        check_range(
            problems,
            "positioning.start_tolerance_m",
            self.start_tolerance_m,
            0.01,
            2.0,
            "m",
        );
        check_range(
            problems,
            "positioning.min_base_stations",
            self.min_base_stations as f64,
            1.0,
            16.0,
            "",
        );
        check_range(
            problems,
            "positioning.lost_land_s",
            self.lost_land_s,
            0.1,
            10.0,
            "s",
        );
        let m = &self.mocap;
        check_range(
            problems,
            "positioning.mocap.rate_hz",
            m.rate_hz,
            10.0,
            200.0,
            "Hz",
        );
        check_range(
            problems,
            "positioning.mocap.stale_ms",
            m.stale_ms as f64,
            20.0,
            5000.0,
            "ms",
        );
        if m.rate_hz.is_finite() && m.rate_hz > 0.0 && (m.stale_ms as f64) < 2000.0 / m.rate_hz {
            problems.push(ConfigProblem::new(
                "positioning.mocap.stale_ms",
                format!(
                    "{} ms is under two periods of rate_hz = {} Hz: every pose would count as stale",
                    m.stale_ms, m.rate_hz
                ),
            ));
        }
        check_range(
            problems,
            "positioning.mocap.noise_m",
            m.noise_m,
            0.0,
            0.1,
            "m",
        );
        check_range(
            problems,
            "positioning.mocap.noise_rad",
            m.noise_rad,
            0.0,
            0.2,
            "rad",
        );
        match (m.source, &m.listen) {
            (MocapSource::Udp, None) => problems.push(ConfigProblem::new(
                "positioning.mocap.source",
                "source = \"udp\" needs `listen` (e.g. listen = \"127.0.0.1:7777\")",
            )),
            (_, Some(addr)) if addr.parse::<SocketAddr>().is_err() => {
                problems.push(ConfigProblem::new(
                    "positioning.mocap.listen",
                    format!("`{addr}` is not a socket address; expected IP:PORT"),
                ))
            }
            _ => {}
        }
    }
}

/// One drone's positioning, as the cross-checks see it.
pub(crate) struct DronePositioning<'a> {
    pub key: String,
    pub system: PositioningSystem,
    pub rigid_body: &'a str,
    pub is_sim: bool,
}

/// Cross-checks between `[positioning]` and the drones: a virtual mocap sees only virtual
/// drones, and no two drones share a rigid body.
pub(crate) fn check_drones(
    cfg: &PositioningConfig,
    drones: &[DronePositioning<'_>],
    problems: &mut Vec<ConfigProblem>,
) {
    for (i, d) in drones.iter().enumerate() {
        if d.system != PositioningSystem::Mocap {
            continue;
        }
        if cfg.mocap.source == MocapSource::Virtual && !d.is_sim {
            problems.push(ConfigProblem::new(
                format!("{}.uri", d.key),
                "a mocap drone on a real link with positioning.mocap.source = \"virtual\": the virtual mocap sees only sim:// drones; use source = \"udp\"",
            ));
        }
        if d.rigid_body.is_empty()
            || !d
                .rigid_body
                .chars()
                .all(|c| c.is_ascii_graphic() && c != '"')
        {
            problems.push(ConfigProblem::new(
                format!("{}.rigid_body", d.key),
                format!("`{}`: expected a non-empty printable name", d.rigid_body),
            ));
        }
        if let Some(other) = drones[..i]
            .iter()
            .find(|o| o.system == PositioningSystem::Mocap && o.rigid_body == d.rigid_body)
        {
            problems.push(ConfigProblem::new(
                format!("{}.rigid_body", d.key),
                format!(
                    "rigid body `{}` is also {}'s: each drone needs its own",
                    d.rigid_body, other.key
                ),
            ));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_flowdeck() {
        let mut problems = Vec::new();
        let cfg = PositioningConfig::default();
        cfg.validate(&mut problems);
        assert!(problems.is_empty(), "{problems:?}");
        assert_eq!(cfg.system, PositioningSystem::Flowdeck);
    }

    #[test]
    fn udp_needs_a_valid_listen_address() {
        let mut problems = Vec::new();
        let mut cfg: PositioningConfig =
            toml::from_str("system = \"mocap\"\n[mocap]\nsource = \"udp\"\n").unwrap();
        cfg.validate(&mut problems);
        assert_eq!(problems[0].key, "positioning.mocap.source");
        problems.clear();
        cfg.mocap.listen = Some("localhost".into());
        cfg.validate(&mut problems);
        assert_eq!(problems[0].key, "positioning.mocap.listen");
        problems.clear();
        cfg.mocap.listen = Some("127.0.0.1:7777".into());
        cfg.validate(&mut problems);
        assert!(problems.is_empty(), "{problems:?}");
        assert!(toml::from_str::<PositioningConfig>("system = \"gps\"").is_err());
    }
}
