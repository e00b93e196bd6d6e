//! The firmware's safety behaviour through crazyflie-lib, on tokio's paused clock: the
//! commander watchdog, the RPYT thrust lock, rate and angle mode signs, emergency stop and
//! its watchdog, and a crash. Truth comes from the simulator's watch; what the firmware
//! reports comes through log blocks.

use std::time::Duration;

use cfswarm::link::sim::connect;
use cfswarm::sim::{NoiseConfig, SupervisorState, TruthState, VirtualHandle, VirtualParams};
use crazyflie_lib::Crazyflie;
use crazyflie_lib::subsystems::log::LogPeriod;
use tokio::time::{Instant, MissedTickBehavior, interval, sleep};

const LOCKED_BIT: u16 = 1 << 6;
const FLYING_BIT: u16 = 1 << 4;

fn params(name: &str, start: [f64; 3], yaw: f64) -> VirtualParams {
    VirtualParams::new(name, start, yaw)
}

fn quiet(name: &str) -> VirtualParams {
    let mut p = params(name, [0.0; 3], 0.0);
    p.sim.noise = NoiseConfig::zero();
    p
}

/// Send hover setpoints at 100 Hz for `secs`, height from `z(t)`; calls `each` with the
/// truth after every setpoint.
async fn hover(
    cf: &Crazyflie,
    h: &VirtualHandle,
    secs: f64,
    z: impl Fn(f64) -> f32,
    mut each: impl FnMut(f64, &TruthState),
) {
    let t0 = Instant::now();
    let mut tick = interval(Duration::from_millis(10));
    tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
    loop {
        tick.tick().await;
        let t = t0.elapsed().as_secs_f64();
        if t > secs {
            break;
        }
        cf.commander
            .setpoint_hover(0.0, 0.0, 0.0, z(t))
            .await
            .expect("setpoint");
        each(t, &h.truth_now());
    }
}

/// Take off by ramping the height at 0.25 m/s to `height`, then keep holding it.
fn ramp(height: f32) -> impl Fn(f64) -> f32 {
    move |t| ((0.25 * t) as f32).min(height)
}

#[tokio::test(start_paused = true)]
async fn watchdog_levels_out_after_500_ms_and_locks_after_2_s() {
    let (cf, h) = connect(quiet("wd")).await.expect("connect");
    hover(&cf, &h, 4.0, ramp(0.5), |_, _| {}).await;
    // Tilt on purpose (z-distance setpoint, 8° roll) for 0.3 s, then go silent.
    let mut tick = interval(Duration::from_millis(10));
    for _ in 0..30 {
        tick.tick().await;
        cf.commander
            .setpoint_zdistance(8.0, 0.0, 0.0, 0.5)
            .await
            .expect("zd");
    }
    let silent_at = Instant::now();
    let mut block = cf.log.create_block().await.expect("block");
    block.add_variable("supervisor.info").await.expect("info");
    block.add_variable("motor.m1").await.expect("m1");
    let stream = block
        .start(LogPeriod::from_millis(20).expect("p"))
        .await
        .expect("start");
    sleep(Duration::from_millis(300)).await;
    let tilted = h.truth_now();
    assert!(
        tilted.rpy_rad[0].to_degrees() > 5.0,
        "still obeying at 300 ms"
    );
    assert_eq!(tilted.supervisor, SupervisorState::Flying);
    sleep(Duration::from_millis(700)).await;
    let levelled = h.truth_now();
    println!(
        "roll {:.1}° at 0.3 s, {:.2}° at 1.0 s after the last setpoint",
        tilted.rpy_rad[0].to_degrees(),
        levelled.rpy_rad[0].to_degrees()
    );
    assert_eq!(levelled.supervisor, SupervisorState::WarningLevelOut);
    assert!(levelled.rpy_rad[0].to_degrees().abs() < 1.0, "levelled out");
    assert!(levelled.position_m[2] > 0.3, "z mode kept: still at height");
    // Read the firmware's view until it reports locked.
    let mut locked_at = None;
    while silent_at.elapsed() < Duration::from_secs(3) {
        let d = stream.next().await.expect("data");
        let info = d.data["supervisor.info"].to_f64_lossy() as u16;
        let m1 = d.data["motor.m1"].to_f64_lossy();
        if info & LOCKED_BIT != 0 {
            assert_eq!(m1, 0.0);
            locked_at.get_or_insert(silent_at.elapsed());
        } else {
            // Levelling out (flying), or the one free-fall step before Locked (motors off)
            // (`supervisor_state_machine.c`: WarningLevelOut → ExceptFreeFall → Locked).
            assert!(
                info & FLYING_BIT != 0 || m1 == 0.0,
                "info {info:#x}, m1 {m1}"
            );
        }
    }
    let locked_at = locked_at.expect("locked");
    println!("locked {locked_at:?} after the last setpoint");
    assert!(locked_at > Duration::from_millis(2040) && locked_at < Duration::from_millis(2160));
    // Locked for good: setpoints do nothing.
    hover(&cf, &h, 1.0, |_| 0.5, |_, _| {}).await;
    let truth = h.truth_now();
    assert_eq!(truth.supervisor, SupervisorState::Locked);
    assert_eq!(truth.motor_cmd, [0; 4]);
    assert!(truth.on_ground);
}

#[tokio::test(start_paused = true)]
async fn rpyt_thrust_is_locked_until_a_zero_thrust_packet() {
    let (cf, h) = connect(quiet("lock")).await.expect("connect");
    for _ in 0..20 {
        cf.commander
            .setpoint_rpyt(0.0, 0.0, 0.0, 30000)
            .await
            .expect("rpyt");
        sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(h.truth_now().motor_cmd, [0; 4], "locked");
    cf.commander
        .setpoint_rpyt(0.0, 0.0, 0.0, 0)
        .await
        .expect("unlock");
    for _ in 0..20 {
        cf.commander
            .setpoint_rpyt(0.0, 0.0, 0.0, 30000)
            .await
            .expect("rpyt");
        sleep(Duration::from_millis(10)).await;
    }
    let m = h.truth_now().motor_cmd;
    assert!(m.iter().all(|&v| (29_000..=31_000).contains(&v)), "{m:?}");
    cf.commander
        .setpoint_rpyt(0.0, 0.0, 0.0, 500)
        .await
        .expect("low");
    sleep(Duration::from_millis(5)).await;
    assert_eq!(h.truth_now().motor_cmd, [0; 4], "thrust < 1000 is off");
}

#[tokio::test(start_paused = true)]
async fn rate_mode_makes_body_rates_follow_with_the_right_signs() {
    let (cf, h) = connect(quiet("rate")).await.expect("connect");
    cf.param
        .set("flightmode.stabModeRoll", 0u8)
        .await
        .expect("roll mode");
    cf.param
        .set("flightmode.stabModePitch", 0u8)
        .await
        .expect("pitch mode");
    cf.commander
        .setpoint_rpyt(0.0, 0.0, 0.0, 0)
        .await
        .expect("unlock");
    // (roll rate, pitch rate, yaw rate) in deg/s as a host LQR would send them.
    // Yaw is rate-commanded through the yaw-angle loop (the firmware integrates the rate into
    // a yaw setpoint), so it follows more slowly: measure it later.
    for (cmd, axis, expect_sign, cycles) in [
        ((40.0, 0.0, 0.0), 0, 1.0, 25),  // roll right-wing-down: +x body rate
        ((0.0, 40.0, 0.0), 1, 1.0, 25),  // crazyflie-lib pitch +: nose down, +y body rate
        ((0.0, 0.0, 40.0), 2, -1.0, 70), // legacy yaw: + is clockwise seen from above
    ] {
        let mut rates = Vec::new();
        for i in 0..cycles {
            let (r, p, y) = cmd;
            cf.commander
                .setpoint_rpyt(r, p, y, 45_000)
                .await
                .expect("rpyt");
            sleep(Duration::from_millis(10)).await;
            if i >= cycles - 10 {
                rates.push(h.truth_now().body_rates_rps[axis].to_degrees());
            }
        }
        let mean = rates.iter().sum::<f64>() / rates.len() as f64;
        println!("axis {axis}: commanded 40 deg/s, body rate {mean:.1} deg/s");
        assert!(
            (mean - expect_sign * 40.0).abs() < 8.0,
            "axis {axis}: {mean}"
        );
        // Cut, let it fall and settle, re-level for the next axis.
        cf.commander
            .setpoint_rpyt(0.0, 0.0, 0.0, 0)
            .await
            .expect("off");
        sleep(Duration::from_millis(1500)).await;
        assert!(h.truth_now().on_ground);
    }
}

#[tokio::test(start_paused = true)]
async fn angle_mode_positive_pitch_accelerates_forward() {
    let (cf, h) = connect(quiet("angle")).await.expect("connect");
    cf.commander
        .setpoint_rpyt(0.0, 0.0, 0.0, 0)
        .await
        .expect("unlock");
    for _ in 0..40 {
        cf.commander
            .setpoint_rpyt(0.0, 5.0, 0.0, 44_000)
            .await
            .expect("rpyt");
        sleep(Duration::from_millis(10)).await;
    }
    let t = h.truth_now();
    println!(
        "pitch {:.2}°, vx {:.3} m/s",
        t.rpy_rad[1].to_degrees(),
        t.velocity_mps[0]
    );
    assert!(
        (t.rpy_rad[1].to_degrees() - 5.0).abs() < 1.0,
        "nose down 5°"
    );
    assert!(t.velocity_mps[0] > 0.05 && t.velocity_mps[1].abs() < 0.01);
}

#[tokio::test(start_paused = true)]
async fn emergency_stop_locks_the_drone() {
    let (cf, h) = connect(quiet("estop")).await.expect("connect");
    hover(&cf, &h, 3.0, ramp(0.5), |_, _| {}).await;
    assert!(h.truth_now().position_m[2] > 0.4);
    cf.supervisor.send_emergency_stop().await.expect("estop");
    // Acted on at the next 25 Hz supervisor step (free fall, motors off), locked at the one
    // after (`crtp_supervisor.c`, `supervisor_state_machine.c`).
    sleep(Duration::from_millis(45)).await;
    assert_eq!(h.truth_now().motor_cmd, [0; 4]);
    sleep(Duration::from_millis(45)).await;
    assert_eq!(h.truth_now().supervisor, SupervisorState::Locked);
    assert_eq!(h.truth_now().motor_cmd, [0; 4]);
    let info = cf.supervisor.read_bitfield().await.expect("bitfield");
    assert!(info.is_locked() && !info.can_fly());
    hover(&cf, &h, 1.0, |_| 0.5, |_, _| {}).await;
    let t = h.truth_now();
    assert!(t.on_ground && t.motor_cmd == [0; 4]);
}

#[tokio::test(start_paused = true)]
async fn emergency_stop_watchdog_fires_without_pings() {
    let (cf, h) = connect(quiet("esw")).await.expect("connect");
    for _ in 0..10 {
        cf.supervisor
            .send_emergency_stop_watchdog()
            .await
            .expect("ping");
        sleep(Duration::from_millis(300)).await;
    }
    assert_eq!(h.truth_now().supervisor, SupervisorState::ReadyToFly);
    sleep(Duration::from_millis(1100)).await;
    assert_eq!(h.truth_now().supervisor, SupervisorState::Locked);
}

#[tokio::test(start_paused = true)]
async fn a_hard_fall_tips_it_over_and_the_supervisor_reports_a_crash() {
    let (cf, h) = connect(quiet("crash")).await.expect("connect");
    hover(&cf, &h, 9.0, ramp(1.6), |_, _| {}).await;
    assert!(h.truth_now().position_m[2] > 1.5);
    // Motors off with fresh stop setpoints (silence would lock it at 2 s, or at once when
    // it tumbles while levelling out).
    for _ in 0..100 {
        cf.commander.setpoint_stop().await.expect("stop");
        sleep(Duration::from_millis(10)).await;
    }
    let t = h.truth_now();
    assert!(t.on_ground);
    assert_eq!(t.supervisor, SupervisorState::Crashed);
    assert!(t.rpy_rad[0].abs() > 3.0, "on its back");
    assert_ne!(t.supervisor_info & (1 << 5), 0, "tumbled bit");
    assert_ne!(t.supervisor_info & (1 << 7), 0, "crashed bit");
    cf.supervisor
        .send_crash_recovery_request()
        .await
        .expect("recover");
    sleep(Duration::from_millis(100)).await;
    assert_eq!(
        h.truth_now().supervisor,
        SupervisorState::Crashed,
        "still upside down"
    );
    hover(&cf, &h, 0.5, |_| 0.5, |_, _| {}).await;
    assert_eq!(h.truth_now().motor_cmd, [0; 4]);
}

#[tokio::test(start_paused = true)]
async fn a_disarm_is_undone_by_auto_arming_and_cuts_a_flying_drone() {
    // A brushed Crazyflie 2.1 arms itself (`supervisor.c` AUTO_ARMING): a disarm passes
    // through the pre-flight checks and is re-armed within a few 25 Hz steps.
    let (cf, h) = connect(quiet("arm")).await.expect("connect");
    cf.supervisor
        .send_arming_request(false)
        .await
        .expect("disarm");
    let mut seen = vec![h.truth_now().supervisor];
    for _ in 0..50 {
        sleep(Duration::from_millis(5)).await;
        let s = h.truth_now().supervisor;
        if seen.last() != Some(&s) {
            seen.push(s);
        }
    }
    assert_eq!(
        seen,
        [
            SupervisorState::ReadyToFly,
            SupervisorState::PreFlightChecksNotPassed,
            SupervisorState::PreFlightChecksPassed,
            SupervisorState::Arming,
            SupervisorState::ReadyToFly
        ]
    );
    assert_ne!(h.truth_now().supervisor_info & 0b1010, 0, "armed again");
    hover(&cf, &h, 2.0, ramp(0.3), |_, _| {}).await;
    assert!(h.truth_now().position_m[2] > 0.2);
    // Disarmed in flight: Reset, motors off at once.
    cf.supervisor
        .send_arming_request(false)
        .await
        .expect("disarm");
    let mut seen_off = false;
    hover(
        &cf,
        &h,
        0.1,
        |_| 0.3,
        |_, t| {
            seen_off |= t.motor_cmd == [0; 4] && t.supervisor != SupervisorState::Flying;
        },
    )
    .await;
    assert!(seen_off, "motors cut by the disarm");
}
