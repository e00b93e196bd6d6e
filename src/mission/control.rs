//! Per-drone flight control: what each drone is sent at each control tick, in its phase and
//! mode, and the record of what was sent.
//!
//! - On-board: generic hover setpoints (body-frame velocity, absolute height) — the firmware's
//!   PID cascade flies; the host supplies world-frame velocity references (from the MPC or a
//!   position-hold law), rotated into the body frame by the estimated yaw.
//! - Off-board: the host LQR/LQI ([`crate::control::OffboardLqr`]) on the latest estimate,
//!   sent as legacy RPYT in rate mode (`flightmode.stabModeRoll/Pitch = 0`).
//! - Landing ends with `setpoint_stop` + `notify_setpoint_stop` (without the notify, stock
//!   firmware locks the drone 2 s later).
//!
//! Units: SI inside (m, m/s, rad, N); crazyflie-lib's arguments (deg/s, 16-bit thrust) only
//! in the wire fields of the records.

use crazyflie_lib::Crazyflie;

use crate::control::{Measured, OffboardLqr, Reference, ThrustMap, to_rpyt};
use crate::record::types::{HoverWire, RatesWire, SetpointCommand};

use super::telemetry::StateSample;

/// Position-hold law used when no plan drives a drone: v = K·(p_hold − p), clipped.
pub const HOLD_GAIN_PER_S: f64 = 1.2;
pub const HOLD_MAX_SPEED_MPS: f64 = 0.3;

/// World-frame velocity that holds `hold_m` from `p` (m, m/s).
pub fn hold_velocity(hold_m: [f64; 2], p: [f64; 3]) -> [f64; 2] {
    let v = [
        HOLD_GAIN_PER_S * (hold_m[0] - p[0]),
        HOLD_GAIN_PER_S * (hold_m[1] - p[1]),
    ];
    let n = (v[0] * v[0] + v[1] * v[1]).sqrt();
    if n > HOLD_MAX_SPEED_MPS {
        [v[0] * HOLD_MAX_SPEED_MPS / n, v[1] * HOLD_MAX_SPEED_MPS / n]
    } else {
        v
    }
}

/// Send an on-board hover setpoint for world velocity `v_world` at height `z_m`; returns the
/// record of what was sent.
pub async fn send_hover(
    cf: &Crazyflie,
    v_world: [f64; 2],
    yaw_rad: f64,
    z_m: f64,
) -> (SetpointCommand, bool) {
    // World → body: rotate by −yaw (the hover setpoint's velocity is in the body frame).
    let (s, c) = yaw_rad.sin_cos();
    let vx_b = c * v_world[0] + s * v_world[1];
    let vy_b = -s * v_world[0] + c * v_world[1];
    let wire = HoverWire {
        vx: vx_b as f32,
        vy: vy_b as f32,
        yawrate: 0.0,
        zdistance: z_m as f32,
    };
    let ok = cf
        .commander
        .setpoint_hover(wire.vx, wire.vy, wire.yawrate, wire.zdistance)
        .await
        .is_ok();
    (
        SetpointCommand::Hover {
            vx_mps: vx_b,
            vy_mps: vy_b,
            yaw_rate_rad_s: 0.0,
            z_m,
            wire,
        },
        ok,
    )
}

/// One off-board LQR tick toward `reference`; sends RPYT and returns the record.
pub async fn send_offboard(
    cf: &Crazyflie,
    lqr: &mut OffboardLqr,
    map: &ThrustMap,
    state: &StateSample,
    reference: &Reference,
    dt_s: f64,
) -> (SetpointCommand, bool) {
    let meas = Measured {
        position_m: state.position_m,
        velocity_mps: state.velocity_mps,
        attitude_rad: state.attitude_rad,
    };
    let out = lqr.step(&meas, reference, dt_s);
    let cmd = out.command;
    let sp = to_rpyt(&cmd, map);
    let ok = cf
        .commander
        .setpoint_rpyt(sp.roll, sp.pitch, sp.yawrate, sp.thrust)
        .await
        .is_ok();
    (
        SetpointCommand::Rates {
            roll_rate_rad_s: cmd.roll_rate_radps,
            pitch_rate_rad_s: cmd.pitch_rate_radps,
            yaw_rate_rad_s: cmd.yaw_rate_radps,
            thrust_n: cmd.thrust_n,
            wire: RatesWire {
                roll: sp.roll,
                pitch: sp.pitch,
                yawrate: sp.yawrate,
                thrust: sp.thrust,
            },
        },
        ok,
    )
}

/// RPYT with zero thrust: unlocks the firmware's thrust lock before off-board flight and
/// cuts the motors at its end.
pub async fn send_rpyt_zero(cf: &Crazyflie) -> bool {
    cf.commander.setpoint_rpyt(0.0, 0.0, 0.0, 0).await.is_ok()
}

/// Motors off and hand control back to the high-level commander.
pub async fn send_stop(cf: &Crazyflie) -> bool {
    let a = cf.commander.setpoint_stop().await.is_ok();
    let b = cf.commander.notify_setpoint_stop(0).await.is_ok();
    a && b
}

/// Set or restore rate mode for off-board flight (`flightmode.stabModeRoll/Pitch`: 0 = rate,
/// 1 = angle, the firmware default).
pub async fn set_rate_mode(cf: &Crazyflie, rate: bool) -> Result<(), String> {
    let v = if rate { 0.0 } else { 1.0 };
    for name in ["flightmode.stabModeRoll", "flightmode.stabModePitch"] {
        tokio::time::timeout(
            std::time::Duration::from_secs(3),
            cf.param.set_lossy(name, v),
        )
        .await
        .map_err(|_| format!("setting {name} timed out"))?
        .map_err(|e| format!("cannot set {name}: {e}"))?;
    }
    Ok(())
}

/// Words for the fleet panel: what a setpoint does, with units.
pub fn describe(cmd: &SetpointCommand) -> String {
    match cmd {
        SetpointCommand::Hover {
            vx_mps,
            vy_mps,
            z_m,
            ..
        } => format!("v ({vx_mps:+.2}, {vy_mps:+.2}) m/s z {z_m:.2} m"),
        SetpointCommand::VelocityWorld {
            vx_mps,
            vy_mps,
            vz_mps,
            ..
        } => format!("v ({vx_mps:+.2}, {vy_mps:+.2}, {vz_mps:+.2}) m/s"),
        SetpointCommand::Position { position_m, .. } => format!(
            "p ({:.2}, {:.2}, {:.2}) m",
            position_m.x, position_m.y, position_m.z
        ),
        SetpointCommand::Rates {
            roll_rate_rad_s,
            pitch_rate_rad_s,
            yaw_rate_rad_s,
            thrust_n,
            ..
        } => format!(
            "ω ({roll_rate_rad_s:+.2}, {pitch_rate_rad_s:+.2}, {yaw_rate_rad_s:+.2}) rad/s T {thrust_n:.3} N"
        ),
        SetpointCommand::Stop => "stop (motors off)".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hold_law_points_home_and_saturates() {
        let v = hold_velocity([1.0, 0.0], [0.9, 0.0, 0.5]);
        assert!((v[0] - 0.12).abs() < 1e-12 && v[1] == 0.0);
        let far = hold_velocity([5.0, 5.0], [0.0, 0.0, 0.5]);
        assert!(((far[0].powi(2) + far[1].powi(2)).sqrt() - HOLD_MAX_SPEED_MPS).abs() < 1e-12);
    }
}
