//! Telemetry from a drone's log blocks, decoded into SI at the Crazyflie boundary.
//!
//! The state estimate travels in one 22-byte log block of the firmware's compressed
//! `stateEstimateZ` variables (position mm, velocity mm/s, attitude as a compressed
//! quaternion, body rates mrad/s with the legacy inverted pitch rate) at up to 100 Hz; a
//! slower status block carries battery, supervisor and range. Output: metres, m/s, radians,
//! rad/s, world frame (x forward, y left, z up), right-handed ZYX Euler angles.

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

/// Variables of the status block (battery, supervisor, ToF range).
pub const STATUS_VARIABLES: [&str; 4] = ["pm.vbat", "pm.state", "supervisor.info", "range.zrange"];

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
    /// Firmware `pm.state`: 0 battery, 1 charging, 2 charged, 3 low power, 4 shut down.
    pub battery_state: i8,
    /// Firmware `supervisor.info` bitfield.
    pub supervisor_bits: u16,
    /// ToF height, m.
    pub range_z_m: f64,
}

/// Why a log sample could not be decoded.
#[derive(Debug, thiserror::Error)]
#[error("log sample is missing `{0}`")]
pub struct MissingVariable(pub &'static str);

fn get(data: &HashMap<String, Value>, name: &'static str) -> Result<f64, MissingVariable> {
    data.get(name)
        .map(|v| v.to_f64_lossy())
        .ok_or(MissingVariable(name))
}

/// Decode a state-block sample (see [`STATE_VARIABLES`]).
pub fn decode_state(
    cf_time_ms: u32,
    data: &HashMap<String, Value>,
) -> Result<StateSample, MissingVariable> {
    let mm = 1e-3;
    let position_m = [
        get(data, STATE_VARIABLES[0])? * mm,
        get(data, STATE_VARIABLES[1])? * mm,
        get(data, STATE_VARIABLES[2])? * mm,
    ];
    let velocity_mps = [
        get(data, STATE_VARIABLES[3])? * mm,
        get(data, STATE_VARIABLES[4])? * mm,
        get(data, STATE_VARIABLES[5])? * mm,
    ];
    let quat = match data.get(STATE_VARIABLES[6]) {
        Some(Value::U32(q)) => *q,
        Some(other) => other.to_f64_lossy() as u32,
        None => return Err(MissingVariable(STATE_VARIABLES[6])),
    };
    let quaternion = decompress_quaternion(quat);
    // The firmware logs −gyro.y as `ratePitch` (legacy convention): undo it here.
    let rates_rad_s = [
        get(data, STATE_VARIABLES[7])? * 1e-3,
        -get(data, STATE_VARIABLES[8])? * 1e-3,
        get(data, STATE_VARIABLES[9])? * 1e-3,
    ];
    Ok(StateSample {
        cf_time_ms,
        position_m,
        velocity_mps,
        attitude_rad: euler_from_quaternion(quaternion),
        rates_rad_s,
        quaternion,
    })
}

/// Decode a status-block sample (see [`STATUS_VARIABLES`]).
pub fn decode_status(
    cf_time_ms: u32,
    data: &HashMap<String, Value>,
) -> Result<StatusSample, MissingVariable> {
    Ok(StatusSample {
        cf_time_ms,
        battery_v: get(data, STATUS_VARIABLES[0])?,
        battery_state: get(data, STATUS_VARIABLES[1])? as i8,
        supervisor_bits: get(data, STATUS_VARIABLES[2])? as u16,
        range_z_m: get(data, STATUS_VARIABLES[3])? * 1e-3,
    })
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
}
