//! Flights of virtual Crazyflies through crazyflie-lib, on tokio's paused clock: hover and
//! land, the Kalman origin, a gain written over the param port, the commander watchdog, the
//! thrust lock, rate mode, emergency stop and the high-level commander. Truth comes from the
//! simulator's watch; what the firmware reports comes through log blocks.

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
async fn hover_holds_height_with_noise_then_lands_and_stays_ready() {
    let start = [0.3, -0.2, 0.0];
    let (cf, h) = connect(params("hover", start, 0.3)).await.expect("connect");
    // Origin = the true start pose, as the console does.
    cf.param
        .set("kalman.initialX", start[0] as f32)
        .await
        .expect("x");
    cf.param
        .set("kalman.initialY", start[1] as f32)
        .await
        .expect("y");
    cf.param
        .set("kalman.initialYaw", 0.3f32)
        .await
        .expect("yaw");
    cf.param
        .set("kalman.resetEstimation", 1u8)
        .await
        .expect("reset");
    sleep(Duration::from_millis(100)).await;

    let mut worst: f64 = 0.0;
    let mut samples = 0;
    hover(&cf, &h, 12.0, ramp(0.5), |t, truth| {
        if t > 7.0 {
            worst = worst.max((truth.position_m[2] - 0.5).abs());
            samples += 1;
        }
    })
    .await;
    println!(
        "hover: worst |z − 0.5 m| over 5 s after settling: {:.4} m ({samples} samples)",
        worst
    );
    assert!(samples > 450);
    assert!(worst < 0.03, "hover error {worst}");
    let truth = h.truth_now();
    assert_eq!(truth.supervisor, SupervisorState::Flying);
    let est_err = (0..3)
        .map(|i| (truth.estimate_position_m[i] - truth.position_m[i]).abs())
        .fold(0.0, f64::max);
    assert!(est_err < 0.1, "estimate stays near the truth: {est_err}");

    // Land: descend, stop, hand over to the HL commander (which keeps the motors off).
    hover(
        &cf,
        &h,
        2.5,
        |t| (0.5 - 0.2 * t).max(0.03) as f32,
        |_, _| {},
    )
    .await;
    cf.commander.setpoint_stop().await.expect("stop");
    cf.commander.notify_setpoint_stop(0).await.expect("notify");
    sleep(Duration::from_millis(500)).await;
    let truth = h.truth_now();
    assert_eq!(truth.motor_cmd, [0; 4]);
    assert!(truth.on_ground && truth.position_m[2] == 0.0);
    sleep(Duration::from_secs(6)).await;
    let truth = h.truth_now();
    assert_eq!(truth.supervisor, SupervisorState::ReadyToFly, "not locked");
}

#[tokio::test(start_paused = true)]
async fn kalman_origin_moves_the_estimate_and_variances_converge() {
    let (cf, _h) = connect(params("origin", [2.0, 1.0, 0.0], 0.0))
        .await
        .expect("connect");
    let mut block = cf.log.create_block().await.expect("block");
    for v in [
        "stateEstimate.x",
        "stateEstimate.y",
        "stateEstimate.yaw",
        "kalman.varX",
        "kalman.varPX",
    ] {
        block.add_variable(v).await.expect("add");
    }
    let stream = block
        .start(LogPeriod::from_millis(50).expect("p"))
        .await
        .expect("start");
    cf.param.set("kalman.initialX", -1.25f32).await.expect("x");
    cf.param.set("kalman.initialY", 0.75f32).await.expect("y");
    cf.param
        .set("kalman.initialYaw", std::f32::consts::FRAC_PI_2)
        .await
        .expect("yaw");
    cf.param
        .set("kalman.resetEstimation", 1u8)
        .await
        .expect("reset");
    let reset_at = Instant::now();
    let f =
        |d: &crazyflie_lib::subsystems::log::LogData, k: &str| -> f64 { d.data[k].to_f64_lossy() };
    let mut first_after = None;
    let mut last = None;
    while reset_at.elapsed() < Duration::from_secs(3) {
        let d = stream.next().await.expect("data");
        if reset_at.elapsed() > Duration::from_millis(60) && first_after.is_none() {
            first_after = Some((
                f(&d, "stateEstimate.x"),
                f(&d, "stateEstimate.y"),
                f(&d, "kalman.varX"),
            ));
        }
        last = Some((
            f(&d, "stateEstimate.yaw"),
            f(&d, "kalman.varX"),
            f(&d, "kalman.varPX"),
        ));
    }
    let (x, y, var_x0) = first_after.expect("sample after reset");
    println!("after reset: x {x:.4} y {y:.4} varX {var_x0:.3e}");
    assert!((x + 1.25).abs() < 0.02 && (y - 0.75).abs() < 0.02);
    assert!(var_x0 > 1.0, "variance jumps up at the reset");
    let (yaw_deg, var_x, var_px) = last.expect("samples");
    assert!(
        (yaw_deg - 90.0).abs() < 1.0,
        "initialYaw in rad → {yaw_deg} deg"
    );
    assert!(
        var_x < 1e-3 && var_px < 1e-4,
        "converged: {var_x:e} {var_px:e}"
    );
    let flag: u8 = cf
        .param
        .get("kalman.resetEstimation")
        .await
        .expect("cached");
    assert_eq!(
        flag, 1,
        "the lib caches the value it wrote; the firmware cleared it silently"
    );
}

#[tokio::test(start_paused = true)]
async fn a_written_position_gain_changes_the_climb() {
    let (cf_a, h_a) = connect(quiet("stock")).await.expect("a");
    let (cf_b, h_b) = connect(quiet("soft")).await.expect("b");
    cf_b.param
        .set("posCtlPid.zKp", 0.5f32)
        .await
        .expect("write gain");
    let zkp: f32 = cf_b.param.get("posCtlPid.zKp").await.expect("read back");
    assert_eq!(zkp, 0.5);
    let fly = |cf: Crazyflie, h: VirtualHandle| async move {
        hover(&cf, &h, 1.5, |_| 0.5, |_, _| {}).await;
        h.truth_now().position_m[2]
    };
    let (za, zb) = tokio::join!(fly(cf_a, h_a), fly(cf_b, h_b));
    println!("height after 1.5 s: zKp 2.0 → {za:.3} m, zKp 0.5 → {zb:.3} m");
    assert!(za > 0.4 && zb < za - 0.1, "{za} vs {zb}");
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
            assert!(info & FLYING_BIT != 0);
        }
    }
    let locked_at = locked_at.expect("locked");
    println!("locked {locked_at:?} after the last setpoint");
    assert!(locked_at > Duration::from_millis(2000) && locked_at < Duration::from_millis(2100));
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
    sleep(Duration::from_millis(20)).await;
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
async fn high_level_take_off_and_land() {
    let (cf, h) = connect(quiet("hl")).await.expect("connect");
    cf.high_level_commander
        .take_off(0.6, None, 2.0, None)
        .await
        .expect("take off");
    sleep(Duration::from_millis(1000)).await;
    let mid = h.truth_now().position_m[2];
    sleep(Duration::from_millis(3000)).await;
    let top = h.truth_now();
    println!(
        "HL take-off: z {mid:.3} m at 1 s, {:.3} m at 4 s",
        top.position_m[2]
    );
    // Smooth start (zero velocity and acceleration), and the firmware's integrators must
    // first make up for thrustBase (36000) being below hover thrust (≈ 38 850 at 29 g).
    assert!(
        mid > 0.01 && mid < 0.3,
        "airborne, lagging the halfway point: {mid}"
    );
    assert!(
        (top.position_m[2] - 0.6).abs() < 0.06,
        "{}",
        top.position_m[2]
    );
    assert_ne!(top.supervisor_info & (1 << 8), 0, "HL control active");
    cf.high_level_commander
        .go_to(0.3, 0.0, 0.0, 0.0, 2.0, true, false, None)
        .await
        .expect("go to");
    sleep(Duration::from_millis(3000)).await;
    let moved = h.truth_now();
    assert!(
        (moved.position_m[0] - 0.3).abs() < 0.05,
        "{:?}",
        moved.position_m
    );
    cf.high_level_commander
        .land(0.0, None, 2.0, None)
        .await
        .expect("land");
    sleep(Duration::from_millis(3000)).await;
    let t = h.truth_now();
    assert!(t.on_ground && t.motor_cmd == [0; 4], "{t:?}");
    sleep(Duration::from_secs(6)).await;
    assert_eq!(h.truth_now().supervisor, SupervisorState::ReadyToFly);
}

/// Send `f()` at 100 Hz for `secs`.
async fn stream_for<F, Fut>(secs: f64, mut f: F)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = crazyflie_lib::Result<()>>,
{
    let t0 = Instant::now();
    let mut tick = interval(Duration::from_millis(10));
    while t0.elapsed().as_secs_f64() < secs {
        tick.tick().await;
        f().await.expect("setpoint");
    }
}

#[tokio::test(start_paused = true)]
async fn position_velocity_and_full_state_setpoints_fly_where_asked() {
    let (x0, y0) = (0.4, -0.6);
    let mut p = quiet("pos");
    p.start_position_m = [x0, y0, 0.0];
    let (cf, h) = connect(p).await.expect("connect");
    cf.param.set("kalman.initialX", x0 as f32).await.expect("x");
    cf.param.set("kalman.initialY", y0 as f32).await.expect("y");
    cf.param
        .set("kalman.resetEstimation", 1u8)
        .await
        .expect("reset");
    sleep(Duration::from_millis(20)).await;
    let (xf, yf) = (x0 as f32, y0 as f32);
    stream_for(8.0, || cf.commander.setpoint_position(xf, yf, 0.5, 0.0)).await;
    let t = h.truth_now();
    assert!((t.position_m[2] - 0.5).abs() < 0.03, "{:?}", t.position_m);
    assert!((t.position_m[0] - x0).abs() < 0.01 && (t.position_m[1] - y0).abs() < 0.01);

    let mut block = cf.log.create_block().await.expect("block");
    block.add_variable("range.zrange").await.expect("zrange");
    block.add_variable("stateEstimateZ.z").await.expect("z mm");
    let stream = block
        .start(LogPeriod::from_millis(10).expect("p"))
        .await
        .expect("start");
    let d = stream.next().await.expect("data");
    let (zrange, z_mm) = (
        d.data["range.zrange"].to_f64_lossy(),
        d.data["stateEstimateZ.z"].to_f64_lossy(),
    );
    println!("at 0.5 m: range.zrange {zrange} mm, stateEstimateZ.z {z_mm} mm");
    assert!((zrange - 1000.0 * t.position_m[2]).abs() < 3.0);
    assert!((z_mm - 1000.0 * t.position_m[2]).abs() < 3.0);
    drop(stream);

    stream_for(5.0, || {
        cf.commander.setpoint_position(xf + 0.5, yf, 0.5, 30.0)
    })
    .await;
    let t = h.truth_now();
    println!(
        "position setpoint +0.5 m x, yaw 30°: at {:?}, yaw {:.1}°",
        t.position_m,
        t.rpy_rad[2].to_degrees()
    );
    assert!((t.position_m[0] - (x0 + 0.5)).abs() < 0.03);
    assert!((t.rpy_rad[2].to_degrees() - 30.0).abs() < 2.0);

    stream_for(2.0, || {
        cf.commander.setpoint_velocity_world(0.0, 0.3, 0.0, 0.0)
    })
    .await;
    let v = h.truth_now();
    println!("velocity world vy 0.3: vy {:.3} m/s", v.velocity_mps[1]);
    assert!((v.velocity_mps[1] - 0.3).abs() < 0.05 && v.velocity_mps[0].abs() < 0.05);
    assert!(v.position_m[1] > t.position_m[1] + 0.3);

    let q = [0.0f32, 0.0, 0.0, 1.0];
    let target = [x0 as f32, y0 as f32, 0.7];
    stream_for(6.0, || {
        cf.commander
            .setpoint_full_state(target, [0.0; 3], [0.0; 3], q, [0.0; 3])
    })
    .await;
    let f = h.truth_now();
    println!("full state to {target:?}: at {:?}", f.position_m);
    for (got, want) in f.position_m.iter().zip(target) {
        assert!((got - want as f64).abs() < 0.05, "{:?}", f.position_m);
    }
    assert!(f.rpy_rad[2].abs() < 0.05, "yaw from the quaternion");
}

#[tokio::test(start_paused = true)]
async fn a_hard_fall_tips_it_over_and_the_supervisor_reports_a_crash() {
    let (cf, h) = connect(quiet("crash")).await.expect("connect");
    hover(&cf, &h, 9.0, ramp(1.6), |_, _| {}).await;
    assert!(h.truth_now().position_m[2] > 1.5);
    cf.commander.setpoint_stop().await.expect("stop");
    sleep(Duration::from_millis(1000)).await;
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
