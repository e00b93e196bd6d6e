//! Telemetry from a drone's log blocks, decoded into SI at the Crazyflie boundary.
//!
//! The state estimate travels in one 22-byte log block of the firmware's compressed
//! `stateEstimateZ` variables (position mm, velocity mm/s, attitude as a compressed
//! quaternion, body rates mrad/s with the legacy inverted pitch rate) at up to 100 Hz; a
//! slower status block carries battery, supervisor and range. Output: metres, m/s, radians,
//! rad/s, world frame (x forward, y left, z up), right-handed ZYX Euler angles.
//!
//! Garbage is stopped here: a sample with a variable missing, not finite (NaN, ±inf: possible
//! whenever a variable is a float in the firmware's TOC) or outside what the Crazyflie can
//! report is a [`TelemetryError`], never a [`StateSample`]; so nothing downstream (planner,
//! controllers, setpoints, the log) ever sees it. The drone's last valid state then ages and
//! the mission's stale-telemetry rule holds it, and [`SampleScreen`] says when to put the
//! rejection (and the recovery) in the event log without flooding it.

use std::collections::HashMap;

use crazyflie_lib::Value;
use nalgebra::{Quaternion, UnitQuaternion};

/// Variables of the state block, in order (22 bytes: fits one 26-byte log packet).
pub const STATE_VARIABLES: [&str; 10] = [
    "stateEstimateZ.x",
    "stateEstimateZ.y",
    "stateEstimateZ.z",
    "stateEstimateZ.vx",
    "stateEstimateZ.vy",
    "stateEstimateZ.vz",
    "stateEstimateZ.quat",
    "stateEstimateZ.rateRoll",
    "stateEstimateZ.ratePitch",
    "stateEstimateZ.rateYaw",
];

/// Variables of the status block (battery, supervisor, ToF range, the controller's thrust):
/// 13 bytes. `stabilizer.thrust` is the firmware's `control.thrust` (crazyflie-firmware
/// `src/modules/src/stabilizer.c`, log group `stabilizer`), what the controller asks of the
/// motors: the live model check compares it with the thrust the profile's mass needs.
pub const STATUS_VARIABLES: [&str; 5] = [
    "pm.vbat",
    "pm.state",
    "supervisor.info",
    "range.zrange",
    "stabilizer.thrust",
];

/// Variables watched while the Kalman origin converges (cflib's convergence check uses these).
pub const VARIANCE_VARIABLES: [&str; 3] = ["kalman.varPX", "kalman.varPY", "kalman.varPZ"];

/// One state estimate, SI.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StateSample {
    /// The Crazyflie's own timestamp, ms since boot (24-bit, wraps after ~4.6 h).
    pub cf_time_ms: u32,
    pub position_m: [f64; 3],
    pub velocity_mps: [f64; 3],
    /// Roll, pitch, yaw (right-handed ZYX: positive pitch = nose down = accelerates +x), rad.
    pub attitude_rad: [f64; 3],
    /// Body rates p, q, r (right-handed), rad/s.
    pub rates_rad_s: [f64; 3],
    /// Attitude quaternion (x, y, z, w).
    pub quaternion: [f64; 4],
}

/// Battery / supervisor / range sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StatusSample {
    pub cf_time_ms: u32,
    pub battery_v: f64,
    /// Firmware `pm.state` (int8; crazyflie-firmware `src/hal/interface/pm.h`): 0 battery,
    /// 1 charging, 2 charged, 3 low power, 4 shut down.
    pub battery_state: i8,
    /// Firmware `supervisor.info` bitfield.
    pub supervisor_bits: u16,
    /// ToF height, m.
    pub range_z_m: f64,
    /// The controller's collective thrust (`stabilizer.thrust`), 16-bit command units
    /// (0…65535; newtons through the profile's [`crate::control::ThrustMap`]).
    pub thrust_cmd: f64,
}

/// Largest `stabilizer.thrust` accepted: the firmware's controllers clamp `control.thrust`
/// to the 16-bit motor command range.
pub const MAX_THRUST_CMD: f64 = 65535.0;

/// Why a log sample is not used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TelemetryError {
    #[error("log sample is missing `{0}`")]
    Missing(&'static str),
    #[error("`{name}` is {value}, not a number")]
    NotFinite { name: &'static str, value: f64 },
    #[error("`{name}` is {value} {unit}, outside the ±{limit} {unit} a Crazyflie can report")]
    Implausible {
        name: &'static str,
        value: f64,
        limit: f64,
        unit: &'static str,
    },
    /// The packet could not be decoded at all (crazyflie-lib failed on it).
    #[error("malformed log packet ({0})")]
    Malformed(String),
}

/// Largest position magnitude accepted, m. `stateEstimateZ.x/y/z` are int16 mm
/// (crazyflie-firmware `src/modules/src/stabilizer.c`, the `stateEstimateZ` log group filled by
/// `compressState`), so the firmware cannot report more than 32.767 m; beyond is garbage.
pub const MAX_POSITION_M: f64 = 32.768;
/// Largest velocity magnitude accepted, m/s (int16 mm/s, as above).
pub const MAX_VELOCITY_MPS: f64 = 32.768;
/// Largest body rate magnitude accepted, rad/s (int16 mrad/s, as above).
pub const MAX_RATE_RAD_S: f64 = 32.768;
/// Highest battery voltage accepted, V: `pm.vbat` is a float of a single-cell LiPo's voltage
/// (crazyflie-firmware `src/hal/src/pm_stm32f4.c`), 4.2 V when full (4.35 V for HV cells);
/// above this it is garbage.
pub const MAX_BATTERY_V: f64 = 6.0;

fn get(data: &HashMap<String, Value>, name: &'static str) -> Result<f64, TelemetryError> {
    let value = data
        .get(name)
        .map(|v| v.to_f64_lossy())
        .ok_or(TelemetryError::Missing(name))?;
    if value.is_finite() {
        Ok(value)
    } else {
        Err(TelemetryError::NotFinite { name, value })
    }
}

/// `get` scaled to SI by `scale`, and within ±`limit` (SI, `unit`).
fn get_si(
    data: &HashMap<String, Value>,
    name: &'static str,
    scale: f64,
    limit: f64,
    unit: &'static str,
) -> Result<f64, TelemetryError> {
    let value = get(data, name)? * scale;
    if value.abs() > limit {
        return Err(TelemetryError::Implausible {
            name,
            value,
            limit,
            unit,
        });
    }
    Ok(value)
}

/// `get` as an integer in `lo ..= hi` (a bitfield or enum the firmware logs as an integer).
fn get_int(
    data: &HashMap<String, Value>,
    name: &'static str,
    lo: f64,
    hi: f64,
) -> Result<f64, TelemetryError> {
    let value = get(data, name)?;
    if value.fract() != 0.0 || value < lo || value > hi {
        return Err(TelemetryError::Implausible {
            name,
            value,
            limit: hi,
            unit: "(integer)",
        });
    }
    Ok(value)
}

/// Decode a state-block sample (see [`STATE_VARIABLES`]); every value finite and within
/// what the firmware can report, or an error.
pub fn decode_state(
    cf_time_ms: u32,
    data: &HashMap<String, Value>,
) -> Result<StateSample, TelemetryError> {
    let mm = 1e-3;
    let v = STATE_VARIABLES;
    let position = |i: usize| get_si(data, v[i], mm, MAX_POSITION_M, "m");
    let velocity = |i: usize| get_si(data, v[i], mm, MAX_VELOCITY_MPS, "m/s");
    let rate = |i: usize| get_si(data, v[i], mm, MAX_RATE_RAD_S, "rad/s");
    let position_m = [position(0)?, position(1)?, position(2)?];
    let velocity_mps = [velocity(3)?, velocity(4)?, velocity(5)?];
    let quat = match data.get(v[6]) {
        Some(Value::U32(q)) => *q,
        Some(_) => get_int(data, v[6], 0.0, u32::MAX as f64)? as u32,
        None => return Err(TelemetryError::Missing(v[6])),
    };
    let quaternion = decompress_quaternion(quat);
    // The firmware logs −gyro.y as `ratePitch` (legacy convention): undo it here.
    let rates_rad_s = [rate(7)?, -rate(8)?, rate(9)?];
    Ok(StateSample {
        cf_time_ms,
        position_m,
        velocity_mps,
        attitude_rad: euler_from_quaternion(quaternion),
        rates_rad_s,
        quaternion,
    })
}

/// Decode a status-block sample (see [`STATUS_VARIABLES`]); finite, in range, or an error.
pub fn decode_status(
    cf_time_ms: u32,
    data: &HashMap<String, Value>,
) -> Result<StatusSample, TelemetryError> {
    let v = STATUS_VARIABLES;
    let battery_v = get(data, v[0])?;
    if !(0.0..=MAX_BATTERY_V).contains(&battery_v) {
        return Err(TelemetryError::Implausible {
            name: v[0],
            value: battery_v,
            limit: MAX_BATTERY_V,
            unit: "V",
        });
    }
    let range_z_m = get(data, v[3])? * 1e-3;
    if !(0.0..=65.535).contains(&range_z_m) {
        // `range.zrange` is uint16 mm (crazyflie-firmware `src/modules/src/range.c`).
        return Err(TelemetryError::Implausible {
            name: v[3],
            value: range_z_m,
            limit: 65.535,
            unit: "m",
        });
    }
    let thrust_cmd = get(data, v[4])?;
    if !(0.0..=MAX_THRUST_CMD).contains(&thrust_cmd) {
        return Err(TelemetryError::Implausible {
            name: v[4],
            value: thrust_cmd,
            limit: MAX_THRUST_CMD,
            unit: "units",
        });
    }
    Ok(StatusSample {
        cf_time_ms,
        battery_v,
        thrust_cmd,
        battery_state: get_int(data, v[1], i8::MIN as f64, i8::MAX as f64)? as i8,
        supervisor_bits: get_int(data, v[2], 0.0, u16::MAX as f64)? as u16,
        range_z_m,
    })
}

/// One telemetry stream's rejected samples: when to say so in the event log. The first
/// rejection of a run warns, then every [`SampleScreen::WARN_EVERY`]-th of the same run (about
/// once a second at 100 Hz), and the first valid sample after a run says it is over.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SampleScreen {
    /// Rejected samples since the last valid one.
    pub run: u64,
    /// Rejected samples in all.
    pub total: u64,
}

impl SampleScreen {
    pub const WARN_EVERY: u64 = 100;

    /// A sample of `what` (`state`, `status`) was rejected; the warning to log, if one is due.
    pub fn rejected(&mut self, what: &str, error: &TelemetryError) -> Option<String> {
        self.run += 1;
        self.total += 1;
        (self.run == 1 || self.run.is_multiple_of(Self::WARN_EVERY)).then(|| {
            format!(
                "{what} telemetry rejected: {error} ({} in a row); not used: the drone is \
                 treated as stale until a valid sample arrives",
                self.run
            )
        })
    }

    /// A valid sample of `what` arrived; the note to log if it ends a run of rejections.
    pub fn accepted(&mut self, what: &str) -> Option<String> {
        let run = std::mem::take(&mut self.run);
        (run > 0).then(|| format!("{what} telemetry valid again after {run} rejected samples"))
    }
}

/// Undo the firmware's quaternion compression (`quatcompress.h` layout): the top two bits
/// index the largest component, then three 10-bit fields (sign bit + 9-bit magnitude scaled by
/// 1/√2) for the other components in x, y, z, w order; the largest is recovered from the unit
/// norm and is non-negative. Returns (x, y, z, w).
pub fn decompress_quaternion(compressed: u32) -> [f64; 4] {
    let largest = (compressed >> 30) as usize;
    let mut q = [0.0; 4];
    let mut rest = compressed;
    let mut sum_squares = 0.0;
    for i in (0..4).rev() {
        if i == largest {
            continue;
        }
        let magnitude = (rest & 0x1FF) as f64;
        let negative = (rest >> 9) & 1 == 1;
        rest >>= 10;
        let value = std::f64::consts::FRAC_1_SQRT_2 * magnitude / 511.0;
        q[i] = if negative { -value } else { value };
        sum_squares += value * value;
    }
    q[largest] = (1.0 - sum_squares).max(0.0).sqrt();
    q
}

/// Right-handed ZYX Euler angles (roll, pitch, yaw) of a unit quaternion (x, y, z, w), rad.
pub fn euler_from_quaternion(q: [f64; 4]) -> [f64; 3] {
    let uq = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
    let (roll, pitch, yaw) = uq.euler_angles();
    [roll, pitch, yaw]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The firmware's compression, written from its description, to check the round trip.
    fn compress(q: [f64; 4]) -> u32 {
        let largest = (0..4)
            .max_by(|a, b| q[*a].abs().total_cmp(&q[*b].abs()))
            .unwrap();
        let negate = q[largest] < 0.0;
        let mut c = largest as u32;
        for (i, v) in q.iter().enumerate() {
            if i != largest {
                let neg = (*v < 0.0) ^ negate;
                let mag = (511.0 * v.abs() / std::f64::consts::FRAC_1_SQRT_2 + 0.5) as u32;
                c = (c << 10) | ((neg as u32) << 9) | mag;
            }
        }
        c
    }

    #[test]
    fn quaternion_round_trip_within_compression_error() {
        for (roll, pitch, yaw) in [
            (0.0, 0.0, 0.0),
            (0.1, -0.2, 0.3),
            (-0.5, 0.4, 3.0),
            (0.02, 0.01, -2.5),
        ] {
            let uq = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            let q = [uq.i, uq.j, uq.k, uq.w];
            let back = decompress_quaternion(compress(q));
            let e = euler_from_quaternion(back);
            assert!((e[0] - roll).abs() < 5e-3, "roll {e:?}");
            assert!((e[1] - pitch).abs() < 5e-3, "pitch {e:?}");
            let dyaw = (e[2] - yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(dyaw.abs() < 5e-3, "yaw {e:?}");
        }
    }

    #[test]
    fn decodes_state_in_si_and_undoes_legacy_pitch_rate() {
        let mut d = HashMap::new();
        d.insert(STATE_VARIABLES[0].to_string(), Value::I16(1234));
        d.insert(STATE_VARIABLES[1].to_string(), Value::I16(-500));
        d.insert(STATE_VARIABLES[2].to_string(), Value::I16(500));
        d.insert(STATE_VARIABLES[3].to_string(), Value::I16(100));
        d.insert(STATE_VARIABLES[4].to_string(), Value::I16(0));
        d.insert(STATE_VARIABLES[5].to_string(), Value::I16(-20));
        let level = compress([0.0, 0.0, 0.0, 1.0]);
        d.insert(STATE_VARIABLES[6].to_string(), Value::U32(level));
        d.insert(STATE_VARIABLES[7].to_string(), Value::I16(10));
        d.insert(STATE_VARIABLES[8].to_string(), Value::I16(200));
        d.insert(STATE_VARIABLES[9].to_string(), Value::I16(-30));
        let s = decode_state(42, &d).unwrap();
        assert_eq!(s.position_m, [1.234, -0.5, 0.5]);
        assert_eq!(s.velocity_mps, [0.1, 0.0, -0.02]);
        assert_eq!(s.rates_rad_s, [0.01, -0.2, -0.03]);
        assert!(s.attitude_rad.iter().all(|a| a.abs() < 1e-9));
        d.remove(STATE_VARIABLES[2]);
        assert!(decode_state(0, &d).is_err());
    }

    fn state_data(values: [Value; 10]) -> HashMap<String, Value> {
        STATE_VARIABLES
            .iter()
            .zip(values)
            .map(|(n, v)| (n.to_string(), v))
            .collect()
    }

    fn status_data(values: [Value; 5]) -> HashMap<String, Value> {
        STATUS_VARIABLES
            .iter()
            .zip(values)
            .map(|(n, v)| (n.to_string(), v))
            .collect()
    }

    fn level_state() -> [Value; 10] {
        let mut v = [Value::I16(0); 10];
        v[6] = Value::U32(compress([0.0, 0.0, 0.0, 1.0]));
        v
    }

    #[test]
    fn nan_inf_and_implausible_state_values_are_rejected_by_name() {
        let cases: [(usize, Value, &str); 7] = [
            (
                0,
                Value::F32(f32::NAN),
                "`stateEstimateZ.x` is NaN, not a number",
            ),
            (
                4,
                Value::F32(f32::INFINITY),
                "`stateEstimateZ.vy` is inf, not a number",
            ),
            (
                2,
                Value::F64(f64::NEG_INFINITY),
                "`stateEstimateZ.z` is -inf, not a number",
            ),
            (
                1,
                Value::F32(1e9),
                "`stateEstimateZ.y` is 1000000 m, outside the ±32.768 m",
            ),
            (
                9,
                Value::I32(-40_000),
                "`stateEstimateZ.rateYaw` is -40 rad/s, outside",
            ),
            (6, Value::F32(f32::NAN), "`stateEstimateZ.quat` is NaN"),
            (6, Value::F32(1.5), "`stateEstimateZ.quat` is 1.5 (integer)"),
        ];
        for (i, value, says) in cases {
            let mut v = level_state();
            v[i] = value;
            let e = decode_state(0, &state_data(v)).unwrap_err().to_string();
            assert!(e.starts_with(says), "{i}: {e}");
        }
        // Valid floats (a firmware that logs these as floats) decode.
        let mut v = level_state();
        v[0] = Value::F32(1500.0);
        assert_eq!(decode_state(0, &state_data(v)).unwrap().position_m[0], 1.5);
    }

    #[test]
    fn nan_inf_and_implausible_status_values_are_rejected_by_name() {
        let good = [
            Value::F32(3.9),
            Value::I8(0),
            Value::U16(0x10),
            Value::U16(500),
            Value::F32(38000.0),
        ];
        let s = decode_status(7, &status_data(good)).unwrap();
        assert_eq!(
            (
                s.battery_v as f32,
                s.supervisor_bits,
                s.range_z_m,
                s.thrust_cmd
            ),
            (3.9, 0x10, 0.5, 38000.0)
        );
        let cases: [(usize, Value, &str); 8] = [
            (0, Value::F32(f32::NAN), "`pm.vbat` is NaN"),
            (0, Value::F32(12.0), "`pm.vbat` is 12 V, outside"),
            (0, Value::F32(-0.5), "`pm.vbat` is -0.5 V, outside"),
            (1, Value::I32(300), "`pm.state` is 300 (integer)"),
            (2, Value::F32(f32::INFINITY), "`supervisor.info` is inf"),
            (3, Value::F32(-1.0), "`range.zrange` is -0.001 m, outside"),
            (4, Value::F32(f32::NAN), "`stabilizer.thrust` is NaN"),
            (
                4,
                Value::F32(70000.0),
                "`stabilizer.thrust` is 70000 units, outside",
            ),
        ];
        for (i, value, says) in cases {
            let mut v = good;
            v[i] = value;
            let e = decode_status(0, &status_data(v)).unwrap_err().to_string();
            assert!(e.starts_with(says), "{i}: {e}");
        }
        let mut d = status_data(good);
        d.remove("pm.state");
        assert_eq!(
            decode_status(0, &d).unwrap_err(),
            TelemetryError::Missing("pm.state")
        );
    }

    #[test]
    fn the_screen_warns_on_the_first_rejection_then_once_per_hundred_and_on_recovery() {
        let mut s = SampleScreen::default();
        let e = TelemetryError::Missing("x");
        assert_eq!(s.accepted("state"), None);
        let first = s.rejected("state", &e).expect("the first rejection warns");
        assert!(
            first.starts_with("state telemetry rejected: log sample is missing `x` (1 in a row)")
        );
        assert!(first.contains("treated as stale"), "{first}");
        let warned: Vec<u64> = (2..=250)
            .filter(|_| s.rejected("state", &e).is_some())
            .collect();
        assert_eq!(warned.len(), 2, "at 100 and 200 in a row");
        assert_eq!(
            s.accepted("state").as_deref(),
            Some("state telemetry valid again after 250 rejected samples")
        );
        assert_eq!(s.accepted("state"), None);
        assert!(s.rejected("state", &e).unwrap().contains("(1 in a row)"));
        assert_eq!(s.total, 251);
    }

    fn any_value() -> impl proptest::strategy::Strategy<Value = Value> {
        use proptest::prelude::*;
        prop_oneof![
            any::<i16>().prop_map(Value::I16),
            any::<i32>().prop_map(Value::I32),
            any::<u32>().prop_map(Value::U32),
            any::<f32>().prop_map(Value::F32),
            any::<f64>().prop_map(Value::F64),
            Just(Value::F32(f32::NAN)),
            Just(Value::F64(f64::INFINITY)),
        ]
    }

    proptest::proptest! {
        /// Whatever the values and types, decoding never panics, and a decoded sample is
        /// all finite and within the limits: garbage never becomes a state.
        #[test]
        fn decoded_samples_are_finite_and_bounded_whatever_comes_in(
            values in proptest::array::uniform10(any_value()),
            status in proptest::array::uniform5(any_value()),
        ) {
            if let Ok(s) = decode_state(0, &state_data(values)) {
                let all = s.position_m.iter().chain(&s.velocity_mps).chain(&s.rates_rad_s)
                    .chain(&s.attitude_rad).chain(&s.quaternion);
                proptest::prop_assert!(all.clone().all(|v| v.is_finite()), "{s:?}");
                proptest::prop_assert!(s.position_m.iter().all(|v| v.abs() <= MAX_POSITION_M));
                proptest::prop_assert!(s.velocity_mps.iter().all(|v| v.abs() <= MAX_VELOCITY_MPS));
                proptest::prop_assert!(s.rates_rad_s.iter().all(|v| v.abs() <= MAX_RATE_RAD_S));
            }
            if let Ok(s) = decode_status(0, &status_data(status)) {
                proptest::prop_assert!((0.0..=MAX_BATTERY_V).contains(&s.battery_v));
                proptest::prop_assert!(s.range_z_m.is_finite() && s.range_z_m >= 0.0);
                proptest::prop_assert!((0.0..=MAX_THRUST_CMD).contains(&s.thrust_cmd));
            }
        }

        /// The firmware's own types (int16 mm, mm/s, mrad/s and a uint32 quaternion) always
        /// decode: the limits never reject a real sample.
        #[test]
        fn every_sample_the_firmware_can_send_decodes(
            ints in proptest::array::uniform9(proptest::prelude::any::<i16>()),
            quat in proptest::prelude::any::<u32>(),
        ) {
            let mut v = [Value::I16(0); 10];
            for (k, i) in [0, 1, 2, 3, 4, 5, 7, 8, 9].into_iter().enumerate() {
                v[i] = Value::I16(ints[k]);
            }
            v[6] = Value::U32(quat);
            proptest::prop_assert!(decode_state(0, &state_data(v)).is_ok());
        }
    }
}
