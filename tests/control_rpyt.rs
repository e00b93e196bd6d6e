//! Boundary conversions of off-board mode: SI rates and thrust → `setpoint_rpyt` arguments
//! → the bytes crazyflie-lib sends → what stock firmware in rate mode does with them.

use cfswarm::control::thrust::{COMMAND_CAP, COMMAND_CUTOFF};
use cfswarm::control::{
    RateThrust, ThrustMap, ThrustMapKind, firmware_targets, from_rpyt, to_rpyt, wire_payload,
};
use cfswarm::vehicle::VehicleParams;

fn linear() -> ThrustMap {
    ThrustMap::new(ThrustMapKind::Linear, &VehicleParams::default())
}

fn wire_f32(p: &[u8; 14], at: usize) -> f32 {
    f32::from_le_bytes([p[at], p[at + 1], p[at + 2], p[at + 3]])
}

#[test]
fn positive_pitch_rate_makes_stock_firmware_pitch_nose_down() {
    let cmd = RateThrust {
        thrust_n: 0.3,
        pitch_rate_radps: 1.0, // right-hand about body +y: nose down, accelerates +x
        ..RateThrust::default()
    };
    let sp = to_rpyt(&cmd, &linear());
    assert!((sp.pitch - 57.29578).abs() < 1e-3, "argument {}", sp.pitch);
    let p = wire_payload(&sp);
    // crazyflie-lib negates pitch: the wire carries −57.3 deg/s, which the firmware takes as
    // its legacy (nose-up positive) pitch-rate setpoint, i.e. nose down.
    assert!((wire_f32(&p, 4) + 57.29578).abs() < 1e-3);
    let (gx, gy, yaw, _) = firmware_targets(&p);
    assert!(gx == 0.0 && yaw == 0.0);
    assert!(
        (gy - 57.29578).abs() < 1e-3,
        "firmware drives gyro.y to {gy}"
    );
}

#[test]
fn roll_and_yaw_signs() {
    let cmd = RateThrust {
        thrust_n: 0.3,
        roll_rate_radps: 0.5, // left side up: accelerates −y
        yaw_rate_radps: 0.25, // counter-clockwise from above
        ..RateThrust::default()
    };
    let sp = to_rpyt(&cmd, &linear());
    let p = wire_payload(&sp);
    assert!((wire_f32(&p, 0) - 28.64789).abs() < 1e-3);
    // Legacy yaw: positive on the wire is clockwise, so a CCW command goes out negative.
    assert!((wire_f32(&p, 8) + 14.32394).abs() < 1e-3);
    let (gx, _, yaw, _) = firmware_targets(&p);
    assert!((gx - 28.64789).abs() < 1e-3 && (yaw - 14.32394).abs() < 1e-3);
}

#[test]
fn thrust_goes_through_the_map_the_cut_off_and_the_cap() {
    let v = VehicleParams::default();
    let map = linear();
    let hover = to_rpyt(
        &RateThrust {
            thrust_n: v.hover_thrust_n(),
            ..RateThrust::default()
        },
        &map,
    );
    // 0.2845 N / (4 × 0.12 N) × 65535 = 38 842.
    assert_eq!(hover.thrust, 38_842);
    let p = wire_payload(&hover);
    assert_eq!(u16::from_le_bytes([p[12], p[13]]), 38_842);
    assert_eq!(
        to_rpyt(
            &RateThrust {
                thrust_n: 5.0,
                ..RateThrust::default()
            },
            &map
        )
        .thrust,
        COMMAND_CAP
    );
    assert_eq!(
        to_rpyt(
            &RateThrust {
                thrust_n: -0.1,
                ..RateThrust::default()
            },
            &map
        )
        .thrust,
        0
    );
    // What the firmware does with small commands: motors off.
    let mut sp = hover;
    sp.thrust = COMMAND_CUTOFF - 1;
    assert_eq!(from_rpyt(&sp, &map).thrust_n, 0.0);
    sp.thrust = 65_000;
    assert!((from_rpyt(&sp, &map).thrust_n - map.newtons(60_000.0)).abs() < 1e-12);
    // The quadratic (Förster) map needs a lower command for the same hover thrust.
    let quad = ThrustMap::new(ThrustMapKind::Quadratic, &v);
    let q = to_rpyt(
        &RateThrust {
            thrust_n: v.hover_thrust_n(),
            ..RateThrust::default()
        },
        &quad,
    );
    assert!(q.thrust < hover.thrust && q.thrust > 37_000, "{}", q.thrust);
}

#[test]
fn inverse_conversion_recovers_the_command() {
    for map in [
        linear(),
        ThrustMap::new(ThrustMapKind::Quadratic, &VehicleParams::default()),
    ] {
        let cmd = RateThrust {
            thrust_n: 0.31,
            roll_rate_radps: -0.7,
            pitch_rate_radps: 0.2,
            yaw_rate_radps: -1.1,
        };
        let back = from_rpyt(&to_rpyt(&cmd, &map), &map);
        assert!((back.thrust_n - cmd.thrust_n).abs() < 1e-5, "{map:?}");
        assert!((back.roll_rate_radps - cmd.roll_rate_radps).abs() < 1e-6);
        assert!((back.pitch_rate_radps - cmd.pitch_rate_radps).abs() < 1e-6);
        assert!((back.yaw_rate_radps - cmd.yaw_rate_radps).abs() < 1e-6);
    }
}

#[test]
fn absurd_rates_are_clipped_not_sent_as_infinity() {
    let cmd = RateThrust {
        thrust_n: 0.3,
        roll_rate_radps: 1e300,
        pitch_rate_radps: f64::NAN,
        yaw_rate_radps: -1e9,
    };
    let sp = to_rpyt(&cmd, &linear());
    assert_eq!((sp.roll, sp.pitch, sp.yawrate), (2000.0, 0.0, 2000.0));
}
