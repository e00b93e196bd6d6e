//! Live topics: a [`crate::record::LiveSink`] that publishes every record of the flight on
//! Zenoh with the MCAP channel's JSON (`/cf1/state` → `cfswarm/<ns>/cf1/state`, see
//! [`super`]), for a second console (`cfswarm watch`, [`super::watch`]), a bridge or a ROS 2
//! node to watch. The payload is the JSON alone; the log time (run clock, ns, 8 bytes little
//! endian) rides in the sample's attachment. The recorder's writer
//! thread only hands the bytes to a bounded queue (dropping, and counting, when it is full);
//! a thread of its own puts them on the session.
//!
//! Units: none of its own (the messages' are the MCAP schemas').

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};

use zenoh::Wait;

use super::Flight;
use crate::record::live::{LiveMessage, LiveSink};

/// Messages the queue holds before the sink drops (a few seconds of a ten-drone flight).
const QUEUE: usize = 4096;

/// Counts of a [`ZenohLive`] (shared with whoever wants to read them).
#[derive(Debug, Default)]
pub struct LiveCounts {
    pub published: AtomicU64,
    pub dropped: AtomicU64,
    pub bytes: AtomicU64,
}

/// The Zenoh live sink (module docs).
pub struct ZenohLive {
    flight: Flight,
    tx: Option<SyncSender<(String, Vec<u8>, u64)>>,
    thread: Option<std::thread::JoinHandle<()>>,
    pub counts: Arc<LiveCounts>,
}

impl ZenohLive {
    /// A sink publishing on `session` under `flight`'s namespace.
    pub fn new(session: zenoh::Session, flight: Flight) -> Self {
        let (tx, rx) = sync_channel::<(String, Vec<u8>, u64)>(QUEUE);
        let counts = Arc::new(LiveCounts::default());
        let c = counts.clone();
        let thread = std::thread::Builder::new()
            .name("cfswarm-zenoh-live".into())
            .spawn(move || {
                while let Ok((key, bytes, log_time_ns)) = rx.recv() {
                    let n = bytes.len() as u64;
                    let put = session
                        .put(key, bytes)
                        .attachment(log_time_ns.to_le_bytes().to_vec());
                    if put.wait().is_ok() {
                        c.published.fetch_add(1, Ordering::Relaxed);
                        c.bytes.fetch_add(n, Ordering::Relaxed);
                    } else {
                        c.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
            })
            .ok();
        Self {
            flight,
            tx: Some(tx),
            thread,
            counts,
        }
    }
}

impl LiveSink for ZenohLive {
    fn name(&self) -> String {
        format!("zenoh {}", self.flight.key("**"))
    }

    fn publish(&mut self, message: &LiveMessage<'_>) {
        let Some(tx) = &self.tx else { return };
        let item = (
            self.flight.live_key(message.topic),
            message.json.to_vec(),
            message.log_time_ns,
        );
        match tx.try_send(item) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.counts.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    fn finish(&mut self) {
        // Close the queue; the thread puts what is left and ends.
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
