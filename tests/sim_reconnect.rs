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
