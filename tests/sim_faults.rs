//! Determinism and faults of virtual Crazyflies: the same seed gives the same telemetry on
//! the paused clock; packet loss and latency are measurable; a cut link disconnects
//! crazyflie-lib after ~1 s; battery sag and low battery show in the power log variables.

use std::time::Duration;

use cfswarm::link::sim::connect;
use cfswarm::sim::{FaultConfig, SupervisorState, VirtualHandle, VirtualParams, spawn};
use crazyflie_lib::Crazyflie;
use crazyflie_lib::crazyflie_link::Packet;
use crazyflie_lib::subsystems::log::LogPeriod;
use tokio::time::{Instant, interval, sleep};

// 6 × 4 bytes: within the 26-byte block limit.
const VARS: [&str; 6] = [
    "stateEstimate.x",
    "stateEstimate.y",
    "stateEstimate.z",
    "gyro.x",
    "pm.vbat",
    "motor.m1",
];

/// A scripted 4 s flight with noise on; returns every log sample (timestamp, values).
async fn scripted_flight(seed: u64) -> Vec<(u32, Vec<f64>)> {
    let mut p = VirtualParams::new("det", [0.2, 0.1, 0.0], 0.0);
    p.sim.seed = seed;
    let (cf, _h) = connect(p).await.expect("connect");
    let mut block = cf.log.create_block().await.expect("block");
    for v in VARS {
        block.add_variable(v).await.expect("add");
    }
    let stream = block
        .start(LogPeriod::from_millis(10).expect("p"))
        .await
        .expect("start");
    let script = async {
        let mut tick = interval(Duration::from_millis(10));
        for i in 0..400 {
            tick.tick().await;
            let z = (0.25 * i as f32 / 100.0).min(0.4);
            cf.commander
                .setpoint_hover(0.1, 0.0, 5.0, z)
                .await
                .expect("sp");
        }
    };
    let collect = async {
        let mut out = Vec::new();
        while out.len() < 400 {
            let d = stream.next().await.expect("data");
            out.push((
                d.timestamp,
                VARS.iter().map(|v| d.data[*v].to_f64_lossy()).collect(),
            ));
        }
        out
    };
    let ((), samples) = tokio::join!(script, collect);
    samples
}

fn paused_runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .expect("runtime")
}

#[test]
fn same_seed_same_telemetry_different_seed_different_noise() {
    let a = paused_runtime().block_on(scripted_flight(42));
    let b = paused_runtime().block_on(scripted_flight(42));
    let c = paused_runtime().block_on(scripted_flight(43));
    assert_eq!(a.len(), 400);
    assert_eq!(a, b, "identical runs");
    assert_eq!(
        a.iter().map(|s| s.0).collect::<Vec<_>>(),
        c.iter().map(|s| s.0).collect::<Vec<_>>()
    );
    assert_ne!(a, c, "another seed draws other noise");
    let flew = a.iter().any(|(_, v)| v[2] > 0.3);
    assert!(flew, "the script flies");
}

/// Send `n` echo packets through the raw handle, 2 ms apart, while receiving; count and
/// time the replies.
async fn echo_round_trips(h: &VirtualHandle, n: usize) -> (usize, Vec<Duration>) {
    let t0 = Instant::now();
    let sent_at = |i: usize| t0 + Duration::from_millis(2 * i as u64);
    let send = async {
        let mut tick = interval(Duration::from_millis(2));
        for i in 0..n {
            tick.tick().await;
            let id = (i as u16).to_le_bytes();
            h.send(Packet::new(15, 0, vec![id[0], id[1]]));
        }
    };
    let receive = async {
        let deadline = sent_at(n) + Duration::from_millis(500);
        let mut rtts = Vec::new();
        while let Ok(Some(pk)) = tokio::time::timeout_at(deadline, h.recv()).await {
            if pk.get_port() == 15 && pk.get_data().len() == 2 {
                let i = u16::from_le_bytes([pk.get_data()[0], pk.get_data()[1]]) as usize;
                rtts.push(Instant::now() - sent_at(i));
            }
        }
        rtts
    };
    let ((), rtts) = tokio::join!(send, receive);
    (rtts.len(), rtts)
}

async fn drain_boot_console(h: &VirtualHandle) {
    sleep(Duration::from_millis(5)).await;
    while h.try_recv().is_some() {}
}

#[tokio::test(start_paused = true)]
async fn loss_and_latency_are_measurable_on_the_raw_link() {
    let h = spawn(VirtualParams::new("lossy", [0.0; 3], 0.0));
    drain_boot_console(&h).await;
    let (n, rtts) = echo_round_trips(&h, 400).await;
    assert_eq!(n, 400, "clean link: every echo comes back");
    assert!(rtts.iter().all(|d| *d < Duration::from_millis(2)));

    h.set_faults(FaultConfig {
        uplink_loss: 0.2,
        downlink_loss: 0.1,
        ..FaultConfig::default()
    });
    let (n, _) = echo_round_trips(&h, 1000).await;
    let expected = 1000.0 * 0.8 * 0.9;
    println!("loss: {n} of 1000 echoes back (expected ≈ {expected})");
    assert!((n as f64 - expected).abs() < 45.0, "{n}");
    let stats = h.link_stats().transport;
    assert!(
        stats.uplink_lost > 150 && stats.downlink_lost > 50,
        "{stats:?}"
    );

    h.set_faults(FaultConfig {
        latency_ms: 15.0,
        jitter_ms: 10.0,
        ..FaultConfig::default()
    });
    let (n, rtts) = echo_round_trips(&h, 200).await;
    assert_eq!(n, 200);
    let mean = rtts.iter().map(|d| d.as_secs_f64()).sum::<f64>() / n as f64 * 1000.0;
    let min = rtts.iter().min().copied().unwrap_or_default();
    let max = rtts.iter().max().copied().unwrap_or_default();
    println!(
        "latency 15 ms + jitter 10 ms each way: round trip mean {mean:.1} ms, min {min:?}, max {max:?}"
    );
    assert!(min >= Duration::from_millis(30) && max <= Duration::from_millis(52));
    assert!((mean - 40.0).abs() < 5.0);
}

/// A cold connect over a slow link fetches the real firmware's TOCs one item per round trip:
/// far longer than the 10 s connect bound, which is a bound on a stall (no new answer), so
/// the connect completes.
#[tokio::test(start_paused = true)]
async fn latency_slows_crazyflie_lib_requests() {
    let mut p = VirtualParams::new("slow", [0.0; 3], 0.0);
    p.faults.latency_ms = 25.0;
    let t0 = Instant::now();
    let (cf, _h) = connect(p).await.expect("connect through a slow link");
    let connect_time = t0.elapsed();
    let t1 = Instant::now();
    let _: f32 = cf.param.get("posCtlPid.zKp").await.expect("read");
    let rtt = t1.elapsed();
    let (params, logs) = (cf.param.names().len() as u32, cf.log.names().len() as u32);
    println!(
        "25 ms each way: connect took {connect_time:?} for {params} + {logs} TOC items, one \
         param read {rtt:?}"
    );
    assert!(rtt >= Duration::from_millis(50) && rtt <= Duration::from_millis(53));
    assert!(params > 300 && logs > 500, "the real firmware's TOCs");
    // The lib fetches the two TOCs side by side, each one item per round trip.
    assert!(
        connect_time >= Duration::from_millis(50) * params.max(logs),
        "TOC items are fetched one by one: {connect_time:?}"
    );
    assert!(connect_time > cfswarm::link::sim::CONNECT_TIMEOUT);
}

async fn wait_disconnect_time(cf: &Crazyflie, since: Instant) -> (String, Duration) {
    let reason = tokio::time::timeout(Duration::from_secs(10), cf.wait_disconnect())
        .await
        .expect("disconnects");
    (reason, since.elapsed())
}

#[tokio::test(start_paused = true)]
async fn cut_link_disconnects_after_about_a_second_and_the_drone_locks() {
    let (cf, h) = connect(VirtualParams::new("cut", [0.0; 3], 0.0))
        .await
        .expect("connect");
    let mut tick = interval(Duration::from_millis(10));
    for i in 0..300 {
        tick.tick().await;
        let z = (0.25 * i as f32 / 100.0).min(0.5);
        cf.commander
            .setpoint_hover(0.0, 0.0, 0.0, z)
            .await
            .expect("sp");
    }
    let cut_at = Instant::now();
    h.cut_link();
    let flooding = async {
        // The host keeps sending: nothing arrives any more.
        for _ in 0..100 {
            let _ = cf.commander.setpoint_hover(0.0, 0.0, 0.0, 0.5).await;
            sleep(Duration::from_millis(10)).await;
        }
    };
    let ((reason, after), ()) = tokio::join!(wait_disconnect_time(&cf, cut_at), flooding);
    println!("link cut: `{reason}` after {after:?}");
    assert_eq!(reason, "Connection timeout");
    assert!(after >= Duration::from_millis(1000) && after < Duration::from_millis(1150));
    assert!(!h.truth_now().link_up);
    // The drone levels out, then its watchdog locks it 2 s after the last setpoint.
    sleep(Duration::from_millis(1500)).await;
    let t = h.truth_now();
    assert_eq!(t.supervisor, SupervisorState::Locked);
    assert!(t.on_ground);
}

#[tokio::test(start_paused = true)]
async fn configured_cut_time_applies_from_boot() {
    let mut p = VirtualParams::new("cut-at", [0.0; 3], 0.0);
    p.faults.cut_at_s = Some(2.0);
    let boot = Instant::now();
    let (cf, h) = connect(p).await.expect("connect before the cut");
    let (reason, after) = wait_disconnect_time(&cf, boot).await;
    assert_eq!(reason, "Connection timeout");
    assert!(
        after >= Duration::from_millis(3000) && after < Duration::from_millis(3150),
        "{after:?}"
    );
    assert!(h.link_stats().link_cut);
}

async fn mean_vbat(cf: &Crazyflie, hover_z: f32, secs: u64) -> (f64, f64) {
    let mut block = cf.log.create_block().await.expect("block");
    block.add_variable("pm.vbat").await.expect("vbat");
    block.add_variable("pm.state").await.expect("state");
    let stream = block
        .start(LogPeriod::from_millis(100).expect("p"))
        .await
        .expect("start");
    let t0 = Instant::now();
    let mut tick = interval(Duration::from_millis(10));
    let mut sum = 0.0;
    let mut n = 0;
    let mut state = 0.0;
    while t0.elapsed() < Duration::from_secs(secs) {
        tick.tick().await;
        if hover_z > 0.0 {
            cf.commander
                .setpoint_hover(0.0, 0.0, 0.0, hover_z)
                .await
                .expect("sp");
        }
        while let Ok(Ok(d)) = tokio::time::timeout(Duration::ZERO, stream.next()).await {
            if t0.elapsed() > Duration::from_secs(secs / 2) {
                sum += d.data["pm.vbat"].to_f64_lossy();
                n += 1;
            }
            state = d.data["pm.state"].to_f64_lossy();
        }
    }
    // Stop before dropping: crazyflie-lib's log dispatcher ends (every stream with it) when
    // data of a dropped, still running block arrives — on the virtual radio, as on a real
    // one, a sample can be in flight then.
    let _ = stream.stop().await;
    (sum / n.max(1) as f64, state)
}

#[tokio::test(start_paused = true)]
async fn battery_sags_under_load_with_the_fault_and_reports_low_power() {
    let (cf, h) = connect(VirtualParams::new("sag", [0.0; 3], 0.0))
        .await
        .expect("connect");
    let (idle_v, _) = mean_vbat(&cf, 0.0, 2).await;
    let (flying_v, _) = mean_vbat(&cf, 0.4, 4).await;
    h.set_faults(FaultConfig {
        battery_sag_ohm: 0.2,
        ..FaultConfig::default()
    });
    let (sagging_v, _) = mean_vbat(&cf, 0.4, 2).await;
    println!(
        "pm.vbat idle {idle_v:.3} V, hovering {flying_v:.3} V, hovering with sag {sagging_v:.3} V"
    );
    assert!(flying_v < idle_v, "drains while flying");
    assert!(flying_v - sagging_v > 0.3, "≈ 2.2 A × 0.2 Ω");

    let mut p = VirtualParams::new("flat", [0.0; 3], 0.0);
    p.sim.battery.start_percent = 1.0;
    let (cf, _h) = connect(p).await.expect("connect");
    let (v, state) = mean_vbat(&cf, 0.0, 3).await;
    assert!(v < 3.2 && state == 3.0, "low power: {v} V, state {state}");
}

#[tokio::test(start_paused = true)]
async fn total_uplink_loss_starves_the_radio_of_acks_and_disconnects() {
    let (cf, h) = connect(VirtualParams::new("deaf", [0.0; 3], 0.0))
        .await
        .expect("connect");
    h.set_faults(FaultConfig {
        uplink_loss: 0.5,
        ..FaultConfig::default()
    });
    sleep(Duration::from_secs(3)).await;
    assert!(
        h.since_last_ack() < Duration::from_millis(50),
        "half the polls still get through"
    );
    let t0 = Instant::now();
    h.set_faults(FaultConfig {
        uplink_loss: 1.0,
        ..FaultConfig::default()
    });
    let (reason, after) = wait_disconnect_time(&cf, t0).await;
    assert_eq!(reason, "Connection timeout");
    assert!(after >= Duration::from_millis(1000) && after < Duration::from_millis(1150));
}
