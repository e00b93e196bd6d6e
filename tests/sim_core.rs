//! The sans-IO core flown directly (no tokio, no crazyflie-lib): packets in at chosen
//! times, truth out. Zero noise, so the figures are the firmware cascade's own.

use cfswarm::sim::{NoiseConfig, SupervisorState, VirtualCrazyflie, VirtualParams};
use crazyflie_lib::crazyflie_link::Packet;

const MS: u64 = 1_000_000;

fn hover(z: f32) -> Packet {
    let mut d = vec![10u8];
    for v in [0.0f32, 0.0, 0.0, z] {
        d.extend_from_slice(&v.to_le_bytes());
    }
    Packet::new(7, 0, d)
}

fn quiet(name: &str) -> VirtualParams {
    let mut p = VirtualParams::new(name, [0.5, -0.3, 0.0], 0.4);
    p.sim.noise = NoiseConfig::zero();
    p
}

#[test]
fn hover_setpoints_lift_the_drone_and_the_pid_cascade_settles_on_height() {
    let mut cf = VirtualCrazyflie::new(quiet("core"));
    let mut worst_late: f64 = 0.0;
    let mut peak: f64 = 0.0;
    for i in 0..1200u64 {
        let t = i * 10 * MS;
        // Ramp the height setpoint at 0.25 m/s, as a host take-off would.
        let z = (0.25 * t as f64 / 1e9).min(0.5) as f32;
        cf.handle_uplink(t, &hover(z));
        let truth = cf.truth();
        peak = peak.max(truth.position_m[2]);
        if i >= 800 {
            worst_late = worst_late.max((truth.position_m[2] - 0.5).abs());
        }
    }
    let truth = cf.truth();
    println!("peak {peak:.4} m, worst |z − 0.5| over 8–12 s {worst_late:.4} m");
    assert_eq!(truth.supervisor, SupervisorState::Flying);
    // The firmware's position-z PI (kp 2, ki 0.5) overshoots and settles with τ ≈ 3.4 s.
    assert!(peak > 0.505 && peak < 0.56, "peak {peak}");
    assert!(worst_late < 0.025, "late error {worst_late}");
    // Symmetric thrust: no horizontal drift, heading kept.
    assert!((truth.position_m[0] - 0.5).abs() < 1e-6 && (truth.position_m[1] + 0.3).abs() < 1e-6);
    assert!((truth.rpy_rad[2] - 0.4).abs() < 1e-6);
}

#[test]
fn random_bytes_never_panic_the_core_and_replies_fit_a_crtp_packet() {
    // A deterministic byte soup on every port and channel, many lengths.
    let mut cf = VirtualCrazyflie::new(quiet("fuzz"));
    let mut x: u32 = 12345;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        x
    };
    for i in 0..20_000u64 {
        let len = (next() % 34) as usize;
        let header = next() as u8;
        let mut wire = vec![header];
        wire.extend((0..len).map(|_| next() as u8));
        let pk = Packet::from(wire);
        cf.handle_uplink(i * MS / 4, &pk);
        while let Some(out) = cf.pop_downlink() {
            assert!(out.get_data().len() <= 30, "reply too long: {out:?}");
        }
    }
}
