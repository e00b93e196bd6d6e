//! A virtual Crazyflie outlives its links: after one connection is dropped (with log blocks
//! still streaming), a new connection to the same drone works — as the console's retry and
//! the ladder's second run need.

use std::time::Duration;

use cfswarm::link::sim::connect_handle;
use cfswarm::mission::bringup::start_block;
use cfswarm::sim::{VirtualParams, spawn};

#[tokio::test(start_paused = true)]
async fn reconnect_to_the_same_virtual_drone() {
    let handle = spawn(VirtualParams::new("cf1", [0.0, 0.0, 0.0], 0.0));
    let cf = connect_handle(&handle).await.expect("first connection");
    let stream = start_block(&cf, &["stateEstimate.z"], 10).await.unwrap();
    stream.next().await.unwrap();
    // Drop the first connection and open the next one at once: the old tasks must not
    // swallow the replies meant for the new connection.
    drop(stream);
    drop(cf);
    let cf = connect_handle(&handle).await.expect("second connection");
    let v: f64 = cf.param.get_lossy("deck.bcFlow2").await.unwrap();
    assert_eq!(v, 1.0);
    drop(cf);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let cf = connect_handle(&handle)
        .await
        .expect("third connection, after a pause");
    assert!(cf.param.get_lossy("deck.bcFlow2").await.is_ok());
}

/// One connection's flight through the high-level commander: take off to 0.5 m, hold, land.
/// Returns the highest true z seen while holding.
async fn hl_flight(cf: &crazyflie_lib::Crazyflie, handle: &cfswarm::sim::VirtualHandle) -> f64 {
    use tokio::time::sleep;
    cf.high_level_commander
        .take_off(0.5, None, 2.0, None)
        .await
        .expect("take off");
    sleep(Duration::from_millis(3500)).await;
    let held = handle.truth_now().position_m[2];
    cf.high_level_commander
        .land(0.0, None, 2.0, None)
        .await
        .expect("land");
    sleep(Duration::from_millis(2500)).await;
    held
}

/// Bitcraze's cflib takes off on its first connection to `cfswarm sim` and not on later
/// ones. crazyflie-lib closes a link without a word, and every connection flies: nothing of
/// a connection (HL planner, time base, supervisor) is left behind to stop the next one.
#[tokio::test(start_paused = true)]
async fn a_high_level_take_off_flies_on_every_connection() {
    let handle = spawn(VirtualParams::new("hl", [0.0, 0.0, 0.0], 0.0));
    for n in 0..3 {
        let cf = connect_handle(&handle).await.expect("connect");
        let held = hl_flight(&cf, &handle).await;
        println!("connection {n}: held at {held:.3} m");
        assert!(held > 0.4, "connection {n} did not fly: z {held}");
        let t = handle.truth_now();
        assert!(t.on_ground && t.motor_cmd == [0; 4], "landed: {t:?}");
        cf.disconnect().await;
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// What stops cflib's second flight is cflib itself: `Crazyflie.close_link()` sends a
/// zero-thrust RPYT setpoint (cflib `crazyflie/__init__.py`). That makes the CRTP source the
/// active one, and the firmware keeps it until a notify-setpoint-stop (`commander.c`
/// `commanderSetSetpoint`, `crtp_commander.c` `commanderRelaxPriority`; nothing relaxes it
/// on link loss), so the HL commander's setpoints are refused — on a real drone too. A
/// script that sends `notify_setpoint_stop` first flies.
#[tokio::test(start_paused = true)]
async fn after_cflibs_closing_setpoint_only_a_notify_stop_gives_the_hl_commander_back() {
    use tokio::time::sleep;
    let handle = spawn(VirtualParams::new("hl-cflib", [0.0, 0.0, 0.0], 0.0));
    let cf = connect_handle(&handle).await.expect("first connection");
    assert!(hl_flight(&cf, &handle).await > 0.4);
    // Wait out the supervisor's 2 s is-flying hold-over (Landed ignores the setpoint
    // watchdog), then close the way cflib does.
    sleep(Duration::from_millis(2500)).await;
    cf.commander
        .setpoint_rpyt(0.0, 0.0, 0.0, 0)
        .await
        .expect("cflib's close_link setpoint");
    cf.disconnect().await;
    let cf = connect_handle(&handle).await.expect("second connection");
    cf.high_level_commander
        .take_off(0.5, None, 2.0, None)
        .await
        .expect("take off");
    sleep(Duration::from_millis(3000)).await;
    let t = handle.truth_now();
    assert!(t.position_m[2] < 0.05 && t.motor_cmd == [0; 4], "{t:?}");
    cf.high_level_commander.stop(None).await.expect("stop");
    cf.commander.notify_setpoint_stop(0).await.expect("notify");
    sleep(Duration::from_millis(100)).await;
    let held = hl_flight(&cf, &handle).await;
    assert!(held > 0.4, "flies after the notify: {held}");
}
