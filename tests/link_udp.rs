//! `udp://` through crazyflie-lib against a `cfswarm sim` child process, on real time: the
//! same checks as the in-process `sim_connect`/`sim_flight` tests — connect, params (written,
//! then read back by a second connection), `stateEstimate` at 100 Hz through a log block,
//! the Kalman origin, a hover at 0.5 m and a landing with the motors off — plus what only a
//! separate process can show: the link notices when the server dies.

mod link_support;

use std::time::Duration;

use cfswarm::link::{self, LinkError};
use cfswarm::profile::LinkUri;
use crazyflie_lib::Crazyflie;
use crazyflie_lib::subsystems::log::{LogData, LogPeriod};
use link_support::{SimProcess, TEST_PORTS};
use tokio::time::{Instant, MissedTickBehavior, interval, sleep};

const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

async fn connect(uri: &str) -> (Crazyflie, f64) {
    let uri = LinkUri::parse(uri).expect("a udp URI");
    let t0 = Instant::now();
    let (cf, _probe) = link::connect(&uri, &link_support::link_env(), CONNECT_TIMEOUT)
        .await
        .unwrap_or_else(|e| panic!("connect {uri}: {e}"));
    (cf, t0.elapsed().as_secs_f64())
}

fn f(d: &LogData, k: &str) -> f64 {
    d.data
        .get(k)
        .unwrap_or_else(|| panic!("{k} in the sample"))
        .to_f64_lossy()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connects_writes_params_streams_at_100_hz_and_sets_the_origin() {
    let server = SimProcess::start(1, None, TEST_PORTS);
    println!(
        "cfswarm sim serving after {:.2} s on {}",
        server.startup_s,
        server.uri(0)
    );
    let (cf, connect_s) = connect(&server.uri(0)).await;
    println!("connected over udp in {connect_s:.3} s");
    assert_eq!(cf.platform.protocol_version().await.expect("version"), 12);
    assert!(cf.log.names().contains(&"stateEstimate.z".to_string()));
    assert!(
        cf.param
            .names()
            .contains(&"kalman.resetEstimation".to_string())
    );

    // Params: a firmware default, then a write that must reach the firmware.
    let roll_kp: f32 = cf.param.get("pid_rate.roll_kp").await.expect("read");
    assert_eq!(roll_kp, 250.0);
    let zkp: f32 = cf.param.get("posCtlPid.zKp").await.expect("read");
    assert_eq!(zkp, 2.0);
    cf.param.set("posCtlPid.zKp", 1.25f32).await.expect("write");

    // 100 Hz log block, real time.
    let mut block = cf.log.create_block().await.expect("block");
    for v in [
        "stateEstimate.x",
        "stateEstimate.y",
        "stateEstimate.z",
        "stateEstimate.yaw",
    ] {
        block.add_variable(v).await.expect("add");
    }
    let stream = block
        .start(LogPeriod::from_millis(10).expect("period"))
        .await
        .expect("start");
    let first = stream.next().await.expect("data");
    let t0 = Instant::now();
    let (mut n, mut gaps, mut last) = (0u32, 0u32, first.timestamp);
    while t0.elapsed() < Duration::from_secs(2) {
        let d = stream.next().await.expect("data");
        if d.timestamp - last != 10 {
            gaps += 1;
        }
        last = d.timestamp;
        n += 1;
    }
    let rate = n as f64 / t0.elapsed().as_secs_f64();
    println!("log rate over udp {rate:.1} Hz ({n} samples, {gaps} gaps in the 10 ms clock)");
    assert!((rate - 100.0).abs() < 5.0, "rate {rate}");
    assert!(gaps <= 2, "{gaps} samples lost or late on loopback");

    // Kalman origin: the estimate jumps to it and stays (the drone sits still).
    for (name, v) in [
        ("kalman.initialX", -1.25f32),
        ("kalman.initialY", 0.75),
        ("kalman.initialYaw", std::f32::consts::FRAC_PI_2),
    ] {
        cf.param.set(name, v).await.expect("origin");
    }
    cf.param
        .set("kalman.resetEstimation", 1u8)
        .await
        .expect("reset");
    sleep(Duration::from_millis(200)).await;
    let deadline = Instant::now() + Duration::from_millis(500);
    let mut seen = 0;
    while Instant::now() < deadline {
        let d = stream.next().await.expect("data");
        let (x, y, yaw) = (
            f(&d, "stateEstimate.x"),
            f(&d, "stateEstimate.y"),
            f(&d, "stateEstimate.yaw"),
        );
        assert!(
            (x + 1.25).abs() < 0.02 && (y - 0.75).abs() < 0.02 && (yaw - 90.0).abs() < 1.0,
            "estimate after the reset: ({x:.3}, {y:.3}) yaw {yaw:.1}°"
        );
        seen += 1;
    }
    assert!(seen > 30, "{seen} samples");
    drop(stream);
    cf.disconnect().await;

    // A second connection (a new client socket) reads what the first one wrote.
    let (cf2, connect2_s) = connect(&server.uri(0)).await;
    let zkp: f32 = cf2.param.get("posCtlPid.zKp").await.expect("read back");
    let x0: f32 = cf2.param.get("kalman.initialX").await.expect("read back");
    println!("reconnected in {connect2_s:.3} s: posCtlPid.zKp = {zkp}, kalman.initialX = {x0}");
    assert_eq!(zkp, 1.25);
    assert_eq!(x0, -1.25);
    cf2.disconnect().await;
}

/// Hover setpoints at 100 Hz for `secs`, height from `z(t)`.
async fn hover(cf: &Crazyflie, secs: f64, z: impl Fn(f64) -> f32) {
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
    }
}

/// The hover is measured from this time after the take-off starts, s.
const HOLD_FROM_S: f64 = 7.0;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn takes_off_holds_half_a_metre_and_lands_with_the_motors_off() {
    let server = SimProcess::start(1, None, TEST_PORTS);
    let (cf, _) = connect(&server.uri(0)).await;
    // The default profile puts cf1 at (0, 0.8): the origin the console would set.
    cf.param.set("kalman.initialX", 0.0f32).await.expect("x");
    cf.param.set("kalman.initialY", 0.8f32).await.expect("y");
    cf.param
        .set("kalman.resetEstimation", 1u8)
        .await
        .expect("reset");
    sleep(Duration::from_millis(100)).await;

    let mut block = cf.log.create_block().await.expect("block");
    for v in [
        "stateEstimate.z",
        "motor.m1",
        "motor.m2",
        "motor.m3",
        "motor.m4",
        "supervisor.info",
    ] {
        block.add_variable(v).await.expect("add");
    }
    let stream = block
        .start(LogPeriod::from_millis(10).expect("period"))
        .await
        .expect("start");
    // Collect every sample with its arrival time while the flight runs.
    let samples = std::sync::Arc::new(std::sync::Mutex::new(Vec::<(f64, LogData)>::new()));
    let t0 = Instant::now();
    let sink = samples.clone();
    let collector = tokio::spawn(async move {
        while let Ok(d) = stream.next().await {
            let t = t0.elapsed().as_secs_f64();
            sink.lock().expect("samples").push((t, d));
        }
    });

    // Take off: ramp at 0.25 m/s to 0.5 m and hold. The firmware's z integrator overshoots
    // by ~4 cm after the ramp and takes ~5 s to wind down (as in `sim_flight`), so the hold
    // is measured from 7 s to 9.5 s.
    hover(&cf, 9.5, |t| ((0.25 * t) as f32).min(0.5)).await;
    let t_hold_end = t0.elapsed().as_secs_f64();
    // Land: descend at 0.25 m/s, stop, hand over to the HL commander.
    hover(&cf, 2.0, |t| (0.5 - 0.25 * t).max(0.03) as f32).await;
    cf.commander.setpoint_stop().await.expect("stop");
    cf.commander.notify_setpoint_stop(0).await.expect("notify");
    let t_stop = t0.elapsed().as_secs_f64();
    // The supervisor keeps `isFlying` for 2 s after the motors stop (firmware hysteresis).
    sleep(Duration::from_millis(2500)).await;
    collector.abort();

    let samples = std::mem::take(&mut *samples.lock().expect("samples"));
    let held: Vec<f64> = samples
        .iter()
        .filter(|(t, _)| *t > HOLD_FROM_S && *t < t_hold_end)
        .map(|(_, d)| f(d, "stateEstimate.z"))
        .collect();
    let worst = held.iter().map(|z| (z - 0.5).abs()).fold(0.0, f64::max);
    println!(
        "hover over udp: worst |z − 0.5 m| {worst:.4} m over {} samples ({:.1} s)",
        held.len(),
        t_hold_end - HOLD_FROM_S
    );
    assert!(held.len() > 200, "{} samples while holding", held.len());
    assert!(worst < 0.03, "hover error {worst}");
    let flying_bit = 1 << 4;
    let flying = samples
        .iter()
        .filter(|(t, _)| *t > HOLD_FROM_S && *t < t_hold_end)
        .all(|(_, d)| f(d, "supervisor.info") as u16 & flying_bit != 0);
    assert!(flying, "supervisor reports flying while holding");

    let after: Vec<(f64, &LogData)> = samples
        .iter()
        .filter(|(t, _)| *t > t_stop + 0.3)
        .map(|(t, d)| (*t - t_stop, d))
        .collect();
    assert!(after.len() > 150, "{} samples after the stop", after.len());
    for (dt, d) in &after {
        let motors = ["motor.m1", "motor.m2", "motor.m3", "motor.m4"].map(|m| f(d, m));
        assert_eq!(motors, [0.0; 4], "motors {dt:.2} s after the stop");
        assert!(f(d, "stateEstimate.z") < 0.05, "on the floor");
    }
    let settled: Vec<u16> = after
        .iter()
        .filter(|(dt, _)| *dt > 2.2)
        .map(|(_, d)| f(d, "supervisor.info") as u16)
        .collect();
    assert!(!settled.is_empty());
    for info in &settled {
        assert_eq!(info & flying_bit, 0, "not flying: {info:#06x}");
    }
    println!(
        "landed: motors 0 for {} samples; supervisor.info {:#06x} once the 2 s hysteresis ran out",
        after.len(),
        settled[settled.len() - 1]
    );
    cf.disconnect().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_link_ends_with_a_reason_when_the_server_dies() {
    let mut server = SimProcess::start(1, None, TEST_PORTS);
    let uri = server.uri(0);
    let (cf, _) = connect(&uri).await;
    let _: f32 = cf.param.get("pid_rate.roll_kp").await.expect("alive");
    server.kill();
    let killed = Instant::now();
    // Nothing to hear from a dead server: the first packet sent draws an ICMP
    // "port unreachable", which ends the link.
    let pinger = async {
        loop {
            let _ = cf.link_service.ping().await;
            sleep(Duration::from_millis(100)).await;
        }
    };
    let reason = tokio::select! {
        r = tokio::time::timeout(Duration::from_secs(5), cf.wait_disconnect()) => {
            r.expect("the link notices the dead server within 5 s")
        }
        _ = pinger => unreachable!(),
    };
    let after_s = killed.elapsed().as_secs_f64();
    println!("server killed: link closed after {after_s:.3} s: `{reason}`");
    let port = server.port(0).to_string();
    assert!(
        reason.contains(&port) && reason.contains("unreachable"),
        "{reason}"
    );
    assert!(
        cf.param.get::<f32>("pid_rate.pitch_kp").await.is_err(),
        "a closed link answers nothing"
    );

    // Connecting to the port again fails fast with the link's reason, not the timeout.
    let t0 = Instant::now();
    let uri = LinkUri::parse(&uri).expect("uri");
    let err = link::connect(&uri, &link_support::link_env(), CONNECT_TIMEOUT)
        .await
        .err()
        .expect("nothing is listening");
    let fail_s = t0.elapsed().as_secs_f64();
    println!("connect to the dead port failed after {fail_s:.3} s: {err}");
    assert!(matches!(err, LinkError::Closed { .. }), "{err:?}");
    assert!(err.to_string().contains(&port));
    assert!(fail_s < 1.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frozen_server_is_detected_by_unanswered_echoes() {
    let server = SimProcess::start(1, None, TEST_PORTS);
    let (cf, _) = connect(&server.uri(0)).await;
    let rtt_ms = cf.link_service.ping().await.expect("echo");
    println!("echo round trip {rtt_ms:.2} ms");
    // Frozen, not dead: the port stays open, nothing comes back, no ICMP either.
    server.signal("STOP");
    // Datagrams already in flight or queued when the signal lands still arrive and count as
    // answers; let them drain, so the clock starts with the first echo nobody can answer.
    sleep(Duration::from_millis(300)).await;
    let frozen = Instant::now();
    let pinger = async {
        loop {
            let _ = cf.link_service.ping().await;
            sleep(Duration::from_secs(1)).await;
        }
    };
    let reason = tokio::select! {
        r = tokio::time::timeout(Duration::from_secs(6), cf.wait_disconnect()) => r,
        _ = pinger => unreachable!(),
    };
    server.signal("CONT");
    let reason = reason.expect("the link gives up on a peer that stopped answering echoes");
    let after_s = frozen.elapsed().as_secs_f64();
    println!("server frozen: link closed after {after_s:.2} s: `{reason}`");
    assert!(reason.contains(&server.port(0).to_string()), "{reason}");
    assert!(reason.contains("no answer"), "{reason}");
    let limit = cfswarm::link::udp::ECHO_TIMEOUT.as_secs_f64();
    assert!(after_s >= limit && after_s < limit + 0.5, "{after_s:.2} s");
}
