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

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 96, failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::WithSource("proptest-regressions"))), ..ProptestConfig::default() })]

        /// Random byte strings on random ports at random times never panic the core, and
        /// every reply fits a CRTP packet.
        #[test]
        fn random_packet_sequences(seq in proptest::collection::vec(
            (any::<u8>(), proptest::collection::vec(any::<u8>(), 0..40), 0u64..20_000_000),
            1..150,
        )) {
            let mut cf = VirtualCrazyflie::new(quiet("prop"));
            let mut t = 0;
            for (header, data, dt) in seq {
                t += dt;
                let mut wire = vec![header];
                wire.extend(data);
                let pk = cfswarm::sim::codec::packet_from_wire(&wire).expect("non-empty");
                cf.handle_uplink(t, &pk);
                while let Some(out) = cf.pop_downlink() {
                    prop_assert!(out.get_data().len() <= 30);
                }
            }
            let truth = cf.truth();
            prop_assert!(truth.position_m.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn toc_info_is_the_same_for_every_drone_and_answers_like_the_firmware() {
    let info = |name: &str, port: u8| {
        let mut cf = VirtualCrazyflie::new(quiet(name));
        while cf.pop_downlink().is_some() {}
        cf.handle_uplink(0, &Packet::new(port, 0, vec![3]));
        cf.pop_downlink().expect("TOC info").get_data().clone()
    };
    let log_a = info("a", 5);
    assert_eq!(log_a, info("b", 5), "CRC depends on the layout only");
    assert_eq!(log_a.len(), 9);
    assert_eq!(&log_a[7..], &[16, 128], "block and variable limits");
    assert_eq!(info("a", 2).len(), 7);
    assert_eq!(info("a", 2), info("c", 2));

    let mut cf = VirtualCrazyflie::new(quiet("replies"));
    while cf.pop_downlink().is_some() {}
    let mut ask = |port: u8, ch: u8, data: &[u8]| {
        cf.handle_uplink(0, &Packet::new(port, ch, data.to_vec()));
        let out: Vec<Vec<u8>> = std::iter::from_fn(|| cf.pop_downlink())
            .map(|p| p.get_data().clone())
            .collect();
        out
    };
    assert_eq!(ask(13, 1, &[0]), [vec![0, 12, 0, 0, 0]]);
    assert_eq!(ask(5, 1, &[5]), [vec![5, 0, 0]]);
    assert_eq!(
        ask(4, 0, &[1]),
        [vec![1, 1]],
        "one memory: the trajectory memory"
    );
    assert_eq!(
        ask(2, 1, &[0xFF, 0xFF]),
        [vec![0xFF, 0xFF, 2]],
        "unknown param: ENOENT"
    );
    assert_eq!(ask(15, 0, &[1, 2, 3]), [vec![1, 2, 3]], "echo");
    let source = ask(15, 1, &[]);
    assert!(source[0].starts_with(b"Bitcraze Crazyflie") && source[0].len() == 30);
    assert!(ask(15, 3, &[]).is_empty(), "null packet ignored");
    assert!(ask(15, 2, &[9; 30]).is_empty(), "sink");
    assert_eq!(ask(9, 0, &[0x0C])[0][0], 0x8C);
    assert_eq!(ask(9, 1, &[0x02]), [vec![0x82, 1, 1]], "nothing to recover");
}

#[test]
fn an_uploaded_trajectory_flies_from_where_the_drone_is() {
    // cflib's upload: Poly4D pieces (33 f32: x, y, z, yaw coefficients, duration) written
    // 24 bytes at a time to memory 0, then DEFINE_TRAJECTORY and START_TRAJECTORY_2.
    let mut cf = VirtualCrazyflie::new(quiet("traj"));
    while cf.pop_downlink().is_some() {}
    let (d, dx) = (2.0f32, 0.6f32);
    let mut piece = [0f32; 33];
    piece[2] = 3.0 * dx / (d * d);
    piece[3] = -2.0 * dx / (d * d * d);
    piece[32] = d;
    let bytes: Vec<u8> = piece.iter().flat_map(|f| f.to_le_bytes()).collect();
    let mut t = 0;
    for (i, chunk) in bytes.chunks(24).enumerate() {
        let mut w = vec![0u8];
        w.extend(((i * 24) as u32).to_le_bytes());
        w.extend_from_slice(chunk);
        cf.handle_uplink(t, &Packet::new(4, 2, w));
        let reply = cf.pop_downlink().expect("write reply");
        assert_eq!(reply.get_data()[5], 0, "write accepted");
    }
    let mut define = vec![6u8, 1, 1, 0];
    define.extend(0u32.to_le_bytes());
    define.push(1);
    let ask_hl = |cf: &mut VirtualCrazyflie, t: u64, data: Vec<u8>| {
        cf.handle_uplink(t, &Packet::new(8, 0, data));
        let r = std::iter::from_fn(|| cf.pop_downlink())
            .find(|p| p.get_port() == 8)
            .expect("HL reply");
        assert_eq!(r.get_data()[3], 0, "HL command accepted");
    };
    ask_hl(&mut cf, t, define);
    let mut takeoff = vec![7u8, 0];
    takeoff.extend(0.5f32.to_le_bytes());
    takeoff.extend(0.0f32.to_le_bytes());
    takeoff.push(1);
    takeoff.extend(1.5f32.to_le_bytes());
    ask_hl(&mut cf, t, takeoff);
    t += 3000 * MS;
    cf.advance_to(t);
    // In the estimator's frame (origin and heading at boot), where the trajectory lives.
    let before = cf.truth().estimate_position_m;
    assert!((before[2] - 0.5).abs() < 0.05, "took off: {before:?}");
    let mut start = vec![13u8, 0, 1, 0, 0, 1];
    start.extend(1.0f32.to_le_bytes());
    ask_hl(&mut cf, t, start);
    t += 1000 * MS;
    cf.advance_to(t);
    let mid = cf.truth().estimate_position_m;
    t += 2500 * MS;
    cf.advance_to(t);
    let end = cf.truth().estimate_position_m;
    println!("before {before:?}, mid {mid:?}, end {end:?}");
    // Relative: 0.6 m along +x from where it hovered, at the same height.
    // Smoothstep: the setpoint is halfway at 1 s; the position PID (no feed-forward by
    // default) trails it by a few tenths of a second.
    assert!(
        mid[0] - before[0] > 0.05 && mid[0] - before[0] < 0.35,
        "moving at 1 s: {mid:?}"
    );
    assert!(
        (mid[1] - before[1]).abs() < 0.05,
        "straight along x: {mid:?}"
    );
    assert!((end[0] - before[0] - 0.6).abs() < 0.05, "arrived: {end:?}");
    assert!((end[2] - 0.5).abs() < 0.05);
}
