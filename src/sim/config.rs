//! Configuration of the virtual Crazyflie: profile section `[sim]` ([`SimConfig`], shared by
//! every virtual drone of a run) and the per-drone `[[drone]] faults = {...}` table
//! ([`FaultConfig`]).
//!
//! Units: SI (m, s, V, A, Ω); times that the firmware counts in milliseconds carry `_ms`;
//! probabilities are fractions 0 ..= 1. Every struct follows the crate's config pattern:
//! `Deserialize` with unknown keys rejected, a documented `Default`, and `validate`.

use serde::Deserialize;

use crate::config::{ConfigProblem, check_range};

/// Profile section `[sim]`: everything about the virtual Crazyflies that is not the vehicle
/// itself (that is `[vehicle]`) or its firmware gains (`[firmware]`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Seed of every random draw (sensor noise, drift, packet loss, jitter). Each drone mixes
    /// in a hash of its name, so drones differ but a run is reproducible.
    pub seed: u64,
    /// Physics integration step, µs. Must divide the 1 ms firmware tick (1000, 500, 250, …).
    pub physics_step_us: u32,
    /// Vertical speed at floor contact above which the drone tips onto its back (a crash the
    /// supervisor then detects as a tumble), m/s.
    pub crash_impact_speed_mps: f64,
    /// Sensor and estimator noise (Flow Deck v2, IMU).
    pub noise: NoiseConfig,
    /// Battery model.
    pub battery: BatteryConfig,
    /// Faults for drones whose `[[drone]]` entry has no `faults` table of its own.
    pub default_faults: FaultConfig,
    /// The virtual Crazyradios of `sim://` links (`[sim.radio]`).
    pub radio: RadioConfig,
    /// The virtual Lighthouse system (`[sim.lighthouse]`), for drones with a Lighthouse deck.
    pub lighthouse: LighthouseConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            physics_step_us: 500,
            crash_impact_speed_mps: 4.0,
            noise: NoiseConfig::default(),
            battery: BatteryConfig::default(),
            default_faults: FaultConfig::default(),
            radio: RadioConfig::default(),
            lighthouse: LighthouseConfig::default(),
        }
    }
}

impl SimConfig {
    /// Range checks, reported under `prefix` (e.g. `sim`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        let step = self.physics_step_us;
        if !(50..=1000).contains(&step) || 1000 % step != 0 {
            problems.push(ConfigProblem::new(
                format!("{prefix}.physics_step_us"),
                format!("{step} µs: expected a divisor of 1000 between 50 and 1000 (e.g. 500)"),
            ));
        }
        check_range(
            problems,
            &format!("{prefix}.crash_impact_speed_mps"),
            self.crash_impact_speed_mps,
            0.5,
            20.0,
            "m/s",
        );
        self.noise.validate(&format!("{prefix}.noise"), problems);
        self.battery
            .validate(&format!("{prefix}.battery"), problems);
        self.default_faults
            .validate(&format!("{prefix}.default_faults"), problems);
        self.radio.validate(&format!("{prefix}.radio"), problems);
        self.lighthouse
            .validate(&format!("{prefix}.lighthouse"), problems);
    }
}

/// The positioning deck of a virtual Crazyflie (what `deck.bc*` reports and which sensors
/// feed its estimator).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PositioningDeck {
    /// Flow Deck v2: optical flow and ToF ranger, a relative estimate (`deck.bcFlow2`).
    #[default]
    Flow,
    /// Lighthouse deck: sweeps of the base stations, an absolute estimate
    /// (`deck.bcLighthouse4`).
    Lighthouse,
    /// No positioning deck (motion-capture markers only): the estimator has the IMU and
    /// whatever external poses the host sends.
    Markers,
}

/// `[sim.lighthouse]`: the lab's virtual base stations, seen by every Lighthouse drone
/// (unless its `faults.lighthouse_lost_at_s` hides them). Their frame is the world frame.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LighthouseConfig {
    /// Base stations (channels 1..=n) with geometry and calibration, 1..=16.
    pub base_stations: u8,
    /// White noise of one Lighthouse position fix, m (1σ per axis; the firmware fuses the
    /// sweeps at ~100 Hz, here one fix each 10 ms).
    pub position_std_m: f64,
    /// White noise of the yaw the sweeps give, rad (1σ).
    pub yaw_std_rad: f64,
}

impl Default for LighthouseConfig {
    fn default() -> Self {
        Self {
            base_stations: 2,
            position_std_m: 0.003,
            yaw_std_rad: 0.005,
        }
    }
}

impl LighthouseConfig {
    /// Range checks, reported under `prefix` (e.g. `sim.lighthouse`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        let p = |k: &str| format!("{prefix}.{k}");
        check_range(
            problems,
            &p("base_stations"),
            self.base_stations as f64,
            1.0,
            16.0,
            "",
        );
        check_range(
            problems,
            &p("position_std_m"),
            self.position_std_m,
            0.0,
            0.5,
            "m",
        );
        check_range(
            problems,
            &p("yaw_std_rad"),
            self.yaw_std_rad,
            0.0,
            0.5,
            "rad",
        );
    }
}

/// `[sim.noise]`: how far the firmware's estimate and sensors stray from the truth. Defaults
/// are typical of a Crazyflie 2.1 with a Flow Deck v2 over a textured floor; [`Self::zero`]
/// makes the estimate equal the true state.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// White noise on the estimated x/y position, m (1σ, redrawn at the 100 Hz flow rate).
    pub position_std_m: f64,
    /// White noise on the estimated velocity, m/s (1σ).
    pub velocity_std_mps: f64,
    /// Random-walk drift of the x/y estimate while airborne, m/√s (optical flow integrates
    /// velocity, so position error grows with flight time).
    pub xy_drift_m_per_sqrt_s: f64,
    /// Random-walk drift of the yaw estimate while airborne, rad/√s.
    pub yaw_drift_rad_per_sqrt_s: f64,
    /// White noise on the ToF height, m (1σ).
    pub height_std_m: f64,
    /// Below this height the ToF reading degrades (seed Section 4.3.1: under 20 cm), m.
    pub low_height_m: f64,
    /// Extra height noise at the floor, fading out linearly up to `low_height_m`, m (1σ).
    pub low_height_std_m: f64,
    /// Height bias at the floor (reads high), fading out up to `low_height_m`, m.
    pub low_height_bias_m: f64,
    /// White noise on the estimated roll/pitch, rad (1σ).
    pub attitude_std_rad: f64,
    /// Gyro noise, deg/s (1σ).
    pub gyro_std_dps: f64,
    /// Accelerometer noise, g (1σ).
    pub acc_std_g: f64,
    /// Random walk of the IMU-integrated velocity, m/s/√s: how fast the estimate of a drone
    /// without a Flow Deck drifts when no absolute fix (Lighthouse, external pose) arrives.
    pub imu_velocity_drift_mps_per_sqrt_s: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            position_std_m: 0.002,
            velocity_std_mps: 0.01,
            xy_drift_m_per_sqrt_s: 0.005,
            yaw_drift_rad_per_sqrt_s: 0.001,
            height_std_m: 0.002,
            low_height_m: 0.2,
            low_height_std_m: 0.01,
            low_height_bias_m: 0.01,
            attitude_std_rad: 0.001,
            gyro_std_dps: 0.2,
            acc_std_g: 0.005,
            imu_velocity_drift_mps_per_sqrt_s: 0.05,
        }
    }
}

impl NoiseConfig {
    /// No noise, bias or drift at all: the estimate is the true state.
    pub fn zero() -> Self {
        Self {
            position_std_m: 0.0,
            velocity_std_mps: 0.0,
            xy_drift_m_per_sqrt_s: 0.0,
            yaw_drift_rad_per_sqrt_s: 0.0,
            height_std_m: 0.0,
            low_height_m: 0.2,
            low_height_std_m: 0.0,
            low_height_bias_m: 0.0,
            attitude_std_rad: 0.0,
            gyro_std_dps: 0.0,
            acc_std_g: 0.0,
            imu_velocity_drift_mps_per_sqrt_s: 0.0,
        }
    }

    /// Range checks, reported under `prefix` (e.g. `sim.noise`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        let items: [(&str, f64, f64, &str); 12] = [
            ("position_std_m", self.position_std_m, 0.5, "m"),
            ("velocity_std_mps", self.velocity_std_mps, 1.0, "m/s"),
            (
                "xy_drift_m_per_sqrt_s",
                self.xy_drift_m_per_sqrt_s,
                0.5,
                "m/√s",
            ),
            (
                "yaw_drift_rad_per_sqrt_s",
                self.yaw_drift_rad_per_sqrt_s,
                0.5,
                "rad/√s",
            ),
            ("height_std_m", self.height_std_m, 0.5, "m"),
            ("low_height_m", self.low_height_m, 1.0, "m"),
            ("low_height_std_m", self.low_height_std_m, 0.5, "m"),
            ("low_height_bias_m", self.low_height_bias_m, 0.5, "m"),
            ("attitude_std_rad", self.attitude_std_rad, 0.2, "rad"),
            ("gyro_std_dps", self.gyro_std_dps, 50.0, "deg/s"),
            ("acc_std_g", self.acc_std_g, 1.0, "g"),
            (
                "imu_velocity_drift_mps_per_sqrt_s",
                self.imu_velocity_drift_mps_per_sqrt_s,
                1.0,
                "m/s/√s",
            ),
        ];
        for (key, value, hi, unit) in items {
            check_range(problems, &format!("{prefix}.{key}"), value, 0.0, hi, unit);
        }
    }
}

/// `[sim.battery]`: a single-cell LiPo (Crazyflie 2.1 stock: 250 mAh).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BatteryConfig {
    /// Capacity, mAh.
    pub capacity_mah: f64,
    /// State of charge at boot, percent.
    pub start_percent: f64,
    /// Current drawn with the motors off, A.
    pub idle_current_a: f64,
    /// Extra current drawn at hover thrust, A (scales with thrust^1.5).
    pub hover_current_a: f64,
    /// `pm.state` reports low power after `pm.vbat` stays below this for 1 s, V.
    pub low_voltage_v: f64,
    /// Measurement noise on `pm.vbat`, V (1σ).
    pub noise_v: f64,
}

impl Default for BatteryConfig {
    fn default() -> Self {
        Self {
            capacity_mah: 250.0,
            start_percent: 100.0,
            idle_current_a: 0.12,
            hover_current_a: 2.1,
            low_voltage_v: 3.2,
            noise_v: 0.003,
        }
    }
}

impl BatteryConfig {
    /// Range checks, reported under `prefix` (e.g. `sim.battery`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        let p = |k: &str| format!("{prefix}.{k}");
        check_range(
            problems,
            &p("capacity_mah"),
            self.capacity_mah,
            10.0,
            10_000.0,
            "mAh",
        );
        check_range(
            problems,
            &p("start_percent"),
            self.start_percent,
            0.0,
            100.0,
            "%",
        );
        check_range(
            problems,
            &p("idle_current_a"),
            self.idle_current_a,
            0.0,
            5.0,
            "A",
        );
        check_range(
            problems,
            &p("hover_current_a"),
            self.hover_current_a,
            0.0,
            30.0,
            "A",
        );
        check_range(
            problems,
            &p("low_voltage_v"),
            self.low_voltage_v,
            2.5,
            4.2,
            "V",
        );
        check_range(problems, &p("noise_v"), self.noise_v, 0.0, 0.5, "V");
    }
}

/// Profile section `[sim.radio]`: the virtual Crazyradio every `sim://` drone is reached
/// through (see `sim::radio` for the model and the sources of these figures). Drones share
/// a radio by their URI: `sim://cf1` is on radio 0, `sim://cf4?radio=1` on radio 1.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RadioConfig {
    /// Airtime of one transaction (uplink packet + ack, one USB round trip) at 2 Mbit/s, µs.
    /// 1000 µs = 1000 transactions/s per radio, between the legacy USB protocol's 400–500
    /// packets/s and Crazyradio 2.0 inline mode's ~1300.
    pub transaction_us: u32,
    /// Extra airtime per hardware retransmit (ARD for a 32-byte ack payload), µs.
    pub retry_us: u32,
    /// Hardware retransmits per transaction (ARC; the `crazyradio` crate sets 3).
    pub hardware_retries: u8,
}

impl Default for RadioConfig {
    fn default() -> Self {
        Self {
            transaction_us: 1000,
            retry_us: 250,
            hardware_retries: 3,
        }
    }
}

impl RadioConfig {
    /// Range checks, reported under `prefix` (e.g. `sim.radio`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        let p = |k: &str| format!("{prefix}.{k}");
        check_range(
            problems,
            &p("transaction_us"),
            self.transaction_us as f64,
            100.0,
            100_000.0,
            "µs",
        );
        check_range(
            problems,
            &p("retry_us"),
            self.retry_us as f64,
            0.0,
            100_000.0,
            "µs",
        );
        check_range(
            problems,
            &p("hardware_retries"),
            self.hardware_retries as f64,
            0.0,
            15.0,
            "",
        );
    }

    /// Transactions per second one radio can make when no attempt fails.
    pub fn transactions_per_s(&self) -> f64 {
        1e6 / self.transaction_us as f64
    }
}

/// Per-drone faults (`[[drone]] faults = {...}`; `[sim.default_faults]` for the rest). The
/// transport faults act where the link is: on a `sim://` drone the losses lose radio
/// transactions' attempts (uplink or ack), which the ARQ resends (`sim::radio`); on a drone
/// served over UDP (`cfswarm sim`) they lose datagrams outright. Latency and jitter are
/// host-side delays per direction. The battery sag acts in the battery model. All default
/// to "no fault".
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FaultConfig {
    /// Probability that a host → Crazyflie packet (UDP) or radio attempt (`sim://`) is
    /// lost, 0 ..= 1.
    pub uplink_loss: f64,
    /// Probability that a Crazyflie → host packet (UDP) or radio ack (`sim://`) is lost,
    /// 0 ..= 1.
    pub downlink_loss: f64,
    /// Latency added to every packet, each direction, ms.
    pub latency_ms: f64,
    /// Extra latency drawn uniformly from 0 ..= `jitter_ms` per packet (order is kept), ms.
    pub jitter_ms: f64,
    /// Cut the link this long after the drone boots, s: afterwards nothing passes either way.
    pub cut_at_s: Option<f64>,
    /// Internal resistance of a worn battery, Ω: `pm.vbat` sags by current × this under load.
    pub battery_sag_ohm: f64,
    /// The firmware's log blocks stop sending this long after the drone boots, s (a stuck
    /// log task): the telemetry goes stale while the link, the commands and the acks go on.
    pub log_stop_at_s: Option<f64>,
    /// A hidden payload: the virtual drone's true mass is the profile's `vehicle.mass_kg`
    /// times this (inertia unchanged: a compact load at the centre), 0.5 ..= 2. Only the
    /// simulator knows it — the controllers and the planning models use the profile's mass,
    /// as they would with a real drone carrying something nobody told them of.
    pub mass_scale: f64,
    /// Lighthouse drones: the base stations are out of sight from this long after boot, s
    /// (0: never seen). `lighthouse.status` drops to 0, `bsReceive`/`bsActive` to 0, and the
    /// estimator has no absolute fix any more (IMU only: it drifts).
    pub lighthouse_lost_at_s: Option<f64>,
    /// Motion-capture drones: the virtual mocap loses sight of this drone's rigid body from
    /// this long after boot, s (markers occluded or fallen off): no pose of it is published
    /// any more, so the console has nothing to forward.
    pub mocap_lost_at_s: Option<f64>,
    /// The drone was put down this far from its profile start, `[dx, dy]` m: it truly boots
    /// there. A Flow Deck cannot tell (its origin is the profile's start); an absolute system
    /// (Lighthouse, mocap) sees it and the console refuses the drone.
    pub misplaced_m: [f64; 2],
    /// The drone arms only on request, as a Crazyflie 2.1 Brushless does (firmware
    /// `CONFIG_MOTORS_REQUIRE_ARMING`, `configs/cf21bl_defconfig`): it boots disarmed in
    /// "pre-flight checks passed", refuses thrust until a client arms it, and disarms
    /// again whenever its supervisor leaves the flying states. Read at boot.
    pub requires_arming: bool,
    /// State of charge at boot, percent, for this drone instead of `[sim.battery]
    /// start_percent` (a flat battery: 10 % rests at 3.6 V). Read at boot.
    pub battery_start_percent: Option<f64>,
}

impl Default for FaultConfig {
    fn default() -> Self {
        Self {
            uplink_loss: 0.0,
            downlink_loss: 0.0,
            latency_ms: 0.0,
            jitter_ms: 0.0,
            cut_at_s: None,
            battery_sag_ohm: 0.0,
            log_stop_at_s: None,
            mass_scale: 1.0,
            lighthouse_lost_at_s: None,
            mocap_lost_at_s: None,
            misplaced_m: [0.0; 2],
            requires_arming: false,
            battery_start_percent: None,
        }
    }
}

impl FaultConfig {
    /// Range checks, reported under `prefix` (e.g. `drone[1].faults`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        let p = |k: &str| format!("{prefix}.{k}");
        check_range(problems, &p("uplink_loss"), self.uplink_loss, 0.0, 1.0, "");
        check_range(
            problems,
            &p("downlink_loss"),
            self.downlink_loss,
            0.0,
            1.0,
            "",
        );
        check_range(
            problems,
            &p("latency_ms"),
            self.latency_ms,
            0.0,
            10_000.0,
            "ms",
        );
        check_range(
            problems,
            &p("jitter_ms"),
            self.jitter_ms,
            0.0,
            10_000.0,
            "ms",
        );
        if let Some(t) = self.cut_at_s {
            check_range(problems, &p("cut_at_s"), t, 0.0, 1e6, "s");
        }
        if let Some(t) = self.log_stop_at_s {
            check_range(problems, &p("log_stop_at_s"), t, 0.0, 1e6, "s");
        }
        for (i, v) in self.misplaced_m.iter().enumerate() {
            check_range(
                problems,
                &format!("{}[{i}]", p("misplaced_m")),
                *v,
                -5.0,
                5.0,
                "m",
            );
        }
        if let Some(t) = self.lighthouse_lost_at_s {
            check_range(problems, &p("lighthouse_lost_at_s"), t, 0.0, 1e6, "s");
        }
        if let Some(t) = self.mocap_lost_at_s {
            check_range(problems, &p("mocap_lost_at_s"), t, 0.0, 1e6, "s");
        }
        check_range(
            problems,
            &p("battery_sag_ohm"),
            self.battery_sag_ohm,
            0.0,
            5.0,
            "Ω",
        );
        check_range(problems, &p("mass_scale"), self.mass_scale, 0.5, 2.0, "");
        if let Some(pct) = self.battery_start_percent {
            check_range(problems, &p("battery_start_percent"), pct, 0.0, 100.0, "%");
        }
    }

    /// True when no transport fault is configured (the link passes every packet at once).
    pub fn transport_is_clean(&self) -> bool {
        self.uplink_loss == 0.0
            && self.downlink_loss == 0.0
            && self.latency_ms == 0.0
            && self.jitter_ms == 0.0
            && self.cut_at_s.is_none()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        let mut problems = Vec::new();
        SimConfig::default().validate("sim", &mut problems);
        FaultConfig::default().validate("drone[0].faults", &mut problems);
        assert!(problems.is_empty(), "{problems:?}");
    }

    #[test]
    fn parses_partial_tables_and_rejects_unknown_keys() {
        let cfg: SimConfig = toml::from_str(
            "seed = 7\n[noise]\nheight_std_m = 0.01\n[default_faults]\nuplink_loss = 0.1\n",
        )
        .expect("valid [sim] table");
        assert_eq!(cfg.seed, 7);
        assert_eq!(cfg.noise.height_std_m, 0.01);
        assert_eq!(cfg.noise.gyro_std_dps, NoiseConfig::default().gyro_std_dps);
        assert_eq!(cfg.default_faults.uplink_loss, 0.1);
        assert!(toml::from_str::<SimConfig>("seeds = 7").is_err());
        assert!(toml::from_str::<FaultConfig>("loss = 0.5").is_err());
        let f: FaultConfig = toml::from_str("cut_at_s = 12.5\nlatency_ms = 20").expect("faults");
        assert_eq!(f.cut_at_s, Some(12.5));
        assert!(!f.transport_is_clean());
    }

    #[test]
    fn validation_names_the_key() {
        let mut problems = Vec::new();
        let cfg = SimConfig {
            physics_step_us: 300,
            ..SimConfig::default()
        };
        cfg.validate("sim", &mut problems);
        let f = FaultConfig {
            downlink_loss: 1.5,
            cut_at_s: Some(-1.0),
            ..FaultConfig::default()
        };
        f.validate("drone[2].faults", &mut problems);
        let keys: Vec<&str> = problems.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "sim.physics_step_us",
                "drone[2].faults.downlink_loss",
                "drone[2].faults.cut_at_s"
            ]
        );
    }
}
