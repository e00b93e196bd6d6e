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
async fn futures_join_all<F>(futs: impl IntoIterator<Item = F>) -> Vec<F::Output>
where
    F: std::future::Future + Send + 'static,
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

#[tokio::test(start_paused = true)]
async fn boot_console_is_one_line_per_packet_and_garbage_does_not_break_the_link() {
    let h = cfswarm::sim::spawn(VirtualParams::new("console", [0.0; 3], 0.0));
    sleep(Duration::from_millis(5)).await;
    let mut text = String::new();
    while let Some(pk) = h.try_recv() {
        assert_eq!(pk.get_port(), 0);
        let d = pk.get_data();
        assert!(d.len() <= 30);
        assert!(d.iter().filter(|&&b| b == b'\n').count() <= 1);
        assert!(
            !d[..d.len() - 1].contains(&b'\n'),
            "the line ending closes a packet"
        );
        text.push_str(&String::from_utf8_lossy(d));
    }
    assert!(text.contains("SYS: Crazyflie 2.1 is up and running!\n"));
    assert!(text.contains("DECK_CORE: Deck 0 is: bcFlow2\n"));

    let cf = cfswarm::link::sim::connect_handle(&h)
        .await
        .expect("connect");
    // Malformed and unknown packets straight into the radio: truncated setpoints, oversized
    // payloads, unknown ports, a short log command, a param write of the wrong size.
    let garbage: [&[u8]; 8] = [
        &[0x70, 10, 1, 2],
        &[0x30, 0, 0],
        &[0x50; 31],
        &[0xA0, 1, 2, 3],
        &[0x51, 3],
        &[0x22, 0, 0],
        &[0x80],
        &[0xFF],
    ];
    for g in garbage {
        let pk = cfswarm::sim::codec::packet_from_wire(g).expect("non-empty");
        assert!(h.send(pk));
    }
    let mut long = vec![0x72u8];
    long.extend([0u8; 40]);
    h.send(cfswarm::sim::codec::packet_from_wire(&long).expect("non-empty"));
    sleep(Duration::from_millis(20)).await;
    let kp: f32 = cf
        .param
        .get("pid_rate.roll_kp")
        .await
        .expect("still answering");
    assert_eq!(kp, 250.0);
    assert!(h.is_running());
}

#[tokio::test(start_paused = true)]
async fn unsolicited_param_update_and_external_position() {
    let (cf, _h) = connect(VirtualParams::new("misc", [0.0; 3], 0.0))
        .await
        .expect("connect");
    let mask: u8 = cf.param.get("hlCommander.groupmask").await.expect("read");
    assert_eq!(mask, 0);
    // The deprecated HL command changes the param inside the firmware, which tells the host.
    cf.high_level_commander
        .set_group_mask(3)
        .await
        .expect("mask");
    sleep(Duration::from_millis(20)).await;
    let mask: u8 = cf.param.get("hlCommander.groupmask").await.expect("cached");
    assert_eq!(
        mask, 3,
        "cache updated by the firmware's value-update packet"
    );

    let mut block = cf.log.create_block().await.expect("block");
    block.add_variable("stateEstimate.x").await.expect("x");
    block.add_variable("stateEstimate.y").await.expect("y");
    let stream = block
        .start(LogPeriod::from_millis(10).expect("p"))
        .await
        .expect("start");
    for _ in 0..100 {
        cf.localization
            .external_pose
            .send_external_position([1.0, -0.5, 0.0])
            .await
            .expect("ext");
        sleep(Duration::from_millis(10)).await;
    }
    let mut last = None;
    let deadline = Instant::now() + Duration::from_millis(50);
    while let Ok(Ok(d)) = tokio::time::timeout_at(deadline, stream.next()).await {
        last = Some((
            d.data["stateEstimate.x"].to_f64_lossy(),
            d.data["stateEstimate.y"].to_f64_lossy(),
        ));
    }
    let (x, y) = last.expect("samples");
    println!("estimate after 1 s of external positions: ({x:.3}, {y:.3})");
    assert!((x - 1.0).abs() < 0.02 && (y + 0.5).abs() < 0.02);
}

#[tokio::test(start_paused = true)]
async fn dropping_every_handle_or_shutdown_ends_the_task() {
    let h = cfswarm::sim::spawn(VirtualParams::new("gone", [0.0; 3], 0.0));
    let mut truth = h.truth();
    truth.changed().await.expect("running: truth updates");
    drop(h);
    let ended = tokio::time::timeout(Duration::from_secs(1), async {
        while truth.changed().await.is_ok() {}
    })
    .await;
    assert!(ended.is_ok(), "the task dropped its truth sender");

    let (cf, h) = connect(VirtualParams::new("shut", [0.0; 3], 0.0))
        .await
        .expect("connect");
    h.shutdown();
    let reason = tokio::time::timeout(Duration::from_secs(2), cf.wait_disconnect())
        .await
        .expect("the link notices");
    assert!(!h.is_running());
    assert!(!reason.is_empty());
    println!("after shutdown: `{reason}`");
}

/// A `sim://` link that cuts the next `truncate` log data packets (port 5, channel 2) to their
/// block id and two bytes: shorter than the 3-byte timestamp crazyflie-lib slices first.
struct ShortLogPackets {
    inner: cfswarm::link::sim::SimConnection,
    truncate: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

#[async_trait::async_trait]
impl crazyflie_lib::crazyflie_link::ConnectionTrait for ShortLogPackets {
    async fn wait_close(&self) -> String {
        self.inner.wait_close().await
    }
    async fn close(&self) {
        self.inner.close().await
    }
    async fn status(&self) -> crazyflie_lib::crazyflie_link::ConnectionStatus {
        self.inner.status().await
    }
    async fn wait_disconnect(&self) {
        self.inner.wait_disconnect().await
    }
    async fn send_packet(
        &self,
        packet: crazyflie_lib::crazyflie_link::Packet,
    ) -> crazyflie_lib::crazyflie_link::error::Result<()> {
        self.inner.send_packet(packet).await
    }
    async fn recv_packet(
        &self,
    ) -> crazyflie_lib::crazyflie_link::error::Result<crazyflie_lib::crazyflie_link::Packet> {
        use std::sync::atomic::Ordering::SeqCst;
        let pk = self.inner.recv_packet().await?;
        let log_data = pk.get_port() == 5 && pk.get_channel() == 2;
        if log_data
            && self
                .truncate
                .fetch_update(SeqCst, SeqCst, |n| n.checked_sub(1))
                .is_ok()
        {
            let short = pk.get_data()[..3].to_vec();
            return Ok(crazyflie_lib::crazyflie_link::Packet::new(5, 2, short));
        }
        Ok(pk)
    }
    async fn link_statistics(&self) -> Option<crazyflie_lib::crazyflie_link::RadioLinkStatistics> {
        self.inner.link_statistics().await
    }
}

/// Short log packets panic inside crazyflie-lib's decoder: the console's state stream
/// contains that, says so once, forwards nothing for them and goes on with the next valid
/// samples (saying so too).
#[tokio::test(start_paused = true)]
async fn short_log_packets_are_one_warning_and_the_state_stream_goes_on() {
    use cfswarm::mission::bringup::{self, DroneEvent};
    use cfswarm::mission::telemetry::STATE_VARIABLES;
    use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
    let handle = cfswarm::sim::spawn(VirtualParams::new("cf1", [0.0, 0.0, 0.0], 0.0));
    let truncate = std::sync::Arc::new(AtomicUsize::new(0));
    let conn = crazyflie_lib::crazyflie_link::Connection::new(Box::new(ShortLogPackets {
        inner: cfswarm::link::sim::SimConnection::new(handle.clone()),
        truncate: truncate.clone(),
    }));
    let cf = crazyflie_lib::Crazyflie::connect_from_link(conn, crazyflie_lib::NoTocCache)
        .await
        .expect("connect");
    let stream = bringup::start_block(&cf, &STATE_VARIABLES, 10)
        .await
        .expect("state block");
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let task = tokio::spawn(bringup::forward_state(0, stream, tx));
    let mut states = 0;
    while states < 3 {
        if let Some(DroneEvent::State(0, _)) = rx.recv().await {
            states += 1;
        }
    }
    truncate.store(5, SeqCst);
    let (mut warnings, mut after) = (Vec::new(), 0);
    while after < 3 {
        match rx.recv().await.expect("the stream goes on") {
            DroneEvent::Warning(0, w) => warnings.push(w),
            DroneEvent::State(0, s) if truncate.load(SeqCst) == 0 => {
                assert!(s.position_m.iter().all(|v| v.is_finite()));
                after += 1;
            }
            _ => {}
        }
    }
    assert_eq!(warnings.len(), 2, "{warnings:#?}");
    assert!(
        warnings[0].starts_with(
            "state telemetry rejected: malformed log packet (crazyflie-lib failed on it"
        ),
        "{}",
        warnings[0]
    );
    assert!(warnings[0].contains("(1 in a row)"), "{}", warnings[0]);
    assert_eq!(
        warnings[1],
        "state telemetry valid again after 5 rejected samples"
    );
    assert!(!task.is_finished());
    task.abort();
}
