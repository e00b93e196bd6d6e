//! crazyflie-lib against virtual Crazyflies: connect, params, log blocks, Kalman origin.

use std::time::Duration;

use cfswarm::link::sim::connect;
use cfswarm::sim::VirtualParams;
use crazyflie_lib::subsystems::log::LogPeriod;
use tokio::time::{Instant, sleep};

#[tokio::test(start_paused = true)]
async fn connects_three_in_parallel_and_serves_the_tocs() {
    let started = Instant::now();
    let names = ["cf1", "cf2", "cf3"];
    let futures = names
        .iter()
        .enumerate()
        .map(|(i, n)| connect(VirtualParams::new(*n, [i as f64, 0.0, 0.0], 0.0)));
    let results = futures_join_all(futures).await;
    let mut cfs = Vec::new();
    for r in results {
        let (cf, handle) = r.expect("connect");
        cfs.push((cf, handle));
    }
    println!("connected 3 in {:?} of virtual time", started.elapsed());
    for (cf, handle) in &cfs {
        let logs = cf.log.names();
        let params = cf.param.names();
        assert!(logs.contains(&"stateEstimate.x".to_string()));
        assert!(params.contains(&"kalman.resetEstimation".to_string()));
        assert_eq!(cf.platform.protocol_version().await.expect("version"), 12);
        assert_eq!(
            cf.platform.device_type_name().await.expect("type"),
            "Crazyflie 2.1"
        );
        let flow: u8 = cf.param.get("deck.bcFlow2").await.expect("deck param");
        assert_eq!(flow, 1);
        assert!(!cf.param.is_writable("deck.bcFlow2").expect("known"));
        assert!(handle.is_running());
    }
}

/// `futures::future::join_all` without the dependency.
async fn futures_join_all<F: std::future::Future>(
    futs: impl IntoIterator<Item = F>,
) -> Vec<F::Output>
where
    F: Send + 'static,
    F::Output: Send + 'static,
{
    let handles: Vec<_> = futs.into_iter().map(tokio::spawn).collect();
    let mut out = Vec::new();
    for h in handles {
        out.push(h.await.expect("task"));
    }
    out
}

#[tokio::test(start_paused = true)]
async fn streams_state_estimate_at_100_hz() {
    let (cf, _h) = connect(VirtualParams::new("log", [0.0; 3], 0.0))
        .await
        .expect("connect");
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
    let t0 = Instant::now();
    let first = stream.next().await.expect("data");
    let mut n = 1;
    let mut last = first.timestamp;
    while t0.elapsed() < Duration::from_secs(2) {
        let d = stream.next().await.expect("data");
        assert_eq!(d.timestamp - last, 10, "10 ms apart on the firmware clock");
        last = d.timestamp;
        n += 1;
    }
    let rate = n as f64 / t0.elapsed().as_secs_f64();
    println!("log rate {rate:.1} Hz");
    assert!((rate - 100.0).abs() < 2.0, "rate {rate}");
    sleep(Duration::from_millis(1)).await;
}
