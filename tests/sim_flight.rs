//! Flights of virtual Crazyflies through crazyflie-lib, on tokio's paused clock: hover and
//! land, the Kalman origin, a gain written over the param port, position/velocity/full-state
//! setpoints and the high-level commander. Truth comes from the simulator's watch; what the
//! firmware reports comes through log blocks. Safety behaviour is in `sim_safety.rs`.

use std::time::Duration;

use cfswarm::link::sim::connect;
use cfswarm::sim::{NoiseConfig, SupervisorState, TruthState, VirtualHandle, VirtualParams};
use crazyflie_lib::Crazyflie;
use crazyflie_lib::subsystems::log::LogPeriod;
use tokio::time::{Instant, MissedTickBehavior, interval, sleep};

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
