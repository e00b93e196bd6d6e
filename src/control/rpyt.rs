//! The Crazyflie boundary of off-board mode: SI rate + thrust commands ↔ the arguments of
//! `crazyflie_lib`'s `commander.setpoint_rpyt(roll, pitch, yawrate, thrust)` for stock
//! firmware in rate mode (`flightmode.stabModeRoll = stabModePitch = 0`, `stabModeYaw = 0`).
//!
//! What happens to each value (protocol reference §2.1 and §6; crazyflie-lib 0.8.2
//! `commander.rs`):
//! - roll: sent as given; the firmware uses it as the roll-rate setpoint (deg/s) of its
//!   rate PID, which tracks `gyro.x`. Positive = right-hand about body +x (left side up,
//!   accelerates −y). So `roll = ω_x` in deg/s.
//! - pitch: crazyflie-lib negates it on the wire (`-pitch`); the firmware copies the wire
//!   value into its *legacy* pitch-rate setpoint, and its rate PID tracks `−gyro.y` (legacy:
//!   nose-up positive). Net: `gyro.y → −wire = +argument`, so `pitch = ω_y` in deg/s,
//!   positive = right-hand about body +y = nose down (accelerates +x).
//! - yawrate: sent as given; the firmware's legacy yaw inverts it (`attitudeRate.yaw =
//!   −value`, positive wire = clockwise from above) and integrates the result into its yaw
//!   setpoint, tracked by the yaw *angle* PID. So `yawrate = −ψ̇` in deg/s, ψ̇ the rate of
//!   the yaw angle (counter-clockwise positive, z up).
//! - thrust: newtons → 16-bit command via the chosen [`ThrustMap`], clamped to 0…60000;
//!   the firmware treats < 1000 as motors off.
//!
//! Before the first non-zero thrust the firmware needs one packet with thrust 0 (thrust
//! lock); that is the sender's job (`mission`), not this module's.

use super::thrust::ThrustMap;

/// A host rate-mode command in SI units.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RateThrust {
    /// Total thrust, N.
    pub thrust_n: f64,
    /// Body roll rate ω_x, rad/s (right-hand about body x).
    pub roll_rate_radps: f64,
    /// Body pitch rate ω_y, rad/s (right-hand about body y: positive = nose down).
    pub pitch_rate_radps: f64,
    /// Yaw-angle rate ψ̇, rad/s (counter-clockwise seen from above).
    pub yaw_rate_radps: f64,
}

/// Exactly the arguments of `Commander::setpoint_rpyt(roll, pitch, yawrate, thrust)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RpytSetpoint {
    /// deg/s.
    pub roll: f32,
    /// deg/s (negated by crazyflie-lib on the wire).
    pub pitch: f32,
    /// deg/s, legacy sign (positive = clockwise from above).
    pub yawrate: f32,
    /// 16-bit collective command.
    pub thrust: u16,
}

/// Rates beyond the gyro's full scale (±2000 °/s) are clipped there; non-finite rates are
/// sent as 0 and non-finite or negative thrust as 0.
pub const MAX_RATE_DPS: f64 = 2000.0;

/// SI command → `setpoint_rpyt` arguments (rates clipped to ±[`MAX_RATE_DPS`]).
pub fn to_rpyt(cmd: &RateThrust, map: &ThrustMap) -> RpytSetpoint {
    let dps = |v: f64| {
        if v.is_finite() {
            v.to_degrees().clamp(-MAX_RATE_DPS, MAX_RATE_DPS) as f32
        } else {
            0.0
        }
    };
    RpytSetpoint {
        roll: dps(cmd.roll_rate_radps),
        pitch: dps(cmd.pitch_rate_radps),
        yawrate: dps(-cmd.yaw_rate_radps),
        thrust: map.to_u16(cmd.thrust_n),
    }
}

/// `setpoint_rpyt` arguments → the SI command the firmware will execute (for logging what
/// was sent; thrust through the firmware's cut-off and cap).
pub fn from_rpyt(sp: &RpytSetpoint, map: &ThrustMap) -> RateThrust {
    RateThrust {
        thrust_n: map.from_u16(sp.thrust),
        roll_rate_radps: f64::from(sp.roll).to_radians(),
        pitch_rate_radps: f64::from(sp.pitch).to_radians(),
        yaw_rate_radps: -f64::from(sp.yawrate).to_radians(),
    }
}

/// The 14-byte CRTP payload crazyflie-lib 0.8.2 sends for these arguments (port 3, ch 0):
/// `roll f32 | −pitch f32 | yawrate f32 | thrust u16`, little-endian.
pub fn wire_payload(sp: &RpytSetpoint) -> [u8; 14] {
    let mut out = [0u8; 14];
    out[0..4].copy_from_slice(&sp.roll.to_le_bytes());
    out[4..8].copy_from_slice(&(-sp.pitch).to_le_bytes());
    out[8..12].copy_from_slice(&sp.yawrate.to_le_bytes());
    out[12..14].copy_from_slice(&sp.thrust.to_le_bytes());
    out
}

/// What stock firmware in rate mode makes of a payload, as true-sign targets:
/// `(gyro.x target, gyro.y target, yaw-angle rate, thrust command)` in deg/s and units.
/// Mirrors the firmware's conventions (legacy pitch and yaw) for tests and log review.
pub fn firmware_targets(payload: &[u8; 14]) -> (f64, f64, f64, u16) {
    let f = |i: usize| {
        f64::from(f32::from_le_bytes([
            payload[i],
            payload[i + 1],
            payload[i + 2],
            payload[i + 3],
        ]))
    };
    let thrust = u16::from_le_bytes([payload[12], payload[13]]);
    // Rate setpoint (legacy pitch) = wire; the PID drives −gyro.y to it.
    let legacy_pitch_rate = f(4);
    // attitudeRate.yaw = −wire (legacy yaw), integrated into the yaw-angle setpoint.
    let yaw_rate = -f(8);
    (f(0), -legacy_pitch_rate, yaw_rate, thrust)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ThrustMapKind;
    use crate::vehicle::VehicleParams;

    #[test]
    fn round_trip_through_the_arguments() {
        let map = ThrustMap::new(ThrustMapKind::Linear, &VehicleParams::default());
        let cmd = RateThrust {
            thrust_n: 0.3,
            roll_rate_radps: 0.5,
            pitch_rate_radps: -0.25,
            yaw_rate_radps: 0.1,
        };
        let back = from_rpyt(&to_rpyt(&cmd, &map), &map);
        assert!((back.thrust_n - 0.3).abs() < 1e-5);
        assert!((back.roll_rate_radps - 0.5).abs() < 1e-6);
        assert!((back.pitch_rate_radps + 0.25).abs() < 1e-6);
        assert!((back.yaw_rate_radps - 0.1).abs() < 1e-6);
    }
}
