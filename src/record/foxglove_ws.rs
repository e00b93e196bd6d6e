//! The live Foxglove view: a [`LiveSink`] that serves the flight's records over the Foxglove
//! WebSocket protocol (`cfswarm fly --foxglove [ADDR]`), with the official `foxglove` SDK's
//! WebSocket server.
//!
//! Owns the server and its thread; flies nothing and hears nothing. The server is started
//! with no capabilities (no client publish, services, parameters, assets or playback
//! control), and no listener is installed, so nothing a client sends reaches the console:
//! a client can only subscribe to what is published.
//!
//! - Topics and schemas are the MCAP file's: one channel per topic, advertised when its
//!   first record is written, schema [`Kind::schema_name`] / [`Kind::schema_json`] (encoding
//!   `jsonschema`), message encoding `json`, the bytes exactly those written to the file.
//!   Records of [`Kind::Other`] (schemaless in the file too) are advertised without a schema.
//! - [`LiveSink::publish`] runs on the recorder's writer thread: it copies the record into a
//!   bounded queue (`try_send`; a full queue drops and counts the record) and returns. A
//!   thread of ours (`foxglove-ws`, its own single-threaded tokio runtime, so a paused
//!   virtual clock in `--fast` never touches the server) creates channels and logs to them;
//!   the SDK then queues per client and drops the oldest messages for a slow client.
//! - Times: the message log time is the file's, ns on the run clock
//!   ([`crate::time::RunClock`], 0 at the run's start), the same instant as the messages'
//!   own `timestamp` fields, so Foxglove's panels line them up as in a recording.
//! - The server binds 127.0.0.1:8765 unless told otherwise ([`DEFAULT_ADDR`]); port 0 asks
//!   the OS for a free port, and [`FoxgloveLive::addr`] says which one was bound.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use tokio::sync::mpsc;

use super::foxglove::LogLevel;
use super::live::{LiveMessage, LiveSink};
use super::message::Kind;
use crate::time::Nanos;

/// Where `--foxglove` serves when no address is given: this machine only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// Records queued between the writer thread and the server thread before new ones drop.
const QUEUE_CAPACITY: usize = 4096;
/// How long [`FoxgloveLive::start`] waits for the server to bind.
const START_TIMEOUT: Duration = Duration::from_secs(10);

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// `--foxglove` / `[record] foxglove` was not `HOST:PORT`.
    #[error("foxglove address {given:?} is not HOST:PORT (e.g. {DEFAULT_ADDR}): {reason}")]
    BadAddress { given: String, reason: String },
    /// The server did not start (the port is taken, the address is not this machine's, …).
    #[error("foxglove server on {addr}: {reason}")]
    Start { addr: SocketAddr, reason: String },
}

/// Parse a `--foxglove` address: `HOST:PORT` with an IP host (`127.0.0.1:8765`,
/// `0.0.0.0:8765`, `[::1]:8765`), or `localhost:PORT`.
pub fn parse_addr(given: &str) -> Result<SocketAddr, LiveError> {
    let given = given.trim();
    let bad = |reason: String| LiveError::BadAddress {
        given: given.to_string(),
        reason,
    };
    if let Some(port) = given.strip_prefix("localhost:") {
        let port: u16 = port.parse().map_err(|e| bad(format!("port: {e}")))?;
        return Ok(SocketAddr::from(([127, 0, 0, 1], port)));
    }
    given.parse().map_err(|e| bad(format!("{e}")))
}

/// One record on its way from the writer thread to the server thread.
struct Item {
    topic: String,
    kind: Kind,
    log_time_ns: Nanos,
    json: Vec<u8>,
}

/// A running live Foxglove view; hand it to the recorder with
/// [`super::Recorder::add_live`]. The server stops when the recording finishes (or when
/// this is dropped).
pub struct FoxgloveLive {
    addr: SocketAddr,
    tx: Option<mpsc::Sender<Item>>,
    dropped: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl FoxgloveLive {
    /// Start the server on `addr` and wait (at most seconds) until it is bound.
    pub fn start(addr: SocketAddr) -> Result<Self, LiveError> {
        let start_err = |reason: String| LiveError::Start { addr, reason };
        let (tx, rx) = mpsc::channel(QUEUE_CAPACITY);
        let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
        let thread = std::thread::Builder::new()
            .name("foxglove-ws".into())
            .spawn(move || serve(addr, rx, ready_tx))
            .map_err(|e| start_err(e.to_string()))?;
        let bound = match ready_rx.recv_timeout(START_TIMEOUT) {
            Ok(Ok(bound)) => bound,
            Ok(Err(reason)) => {
                let _ = thread.join();
                return Err(start_err(reason));
            }
            Err(_) => return Err(start_err("the server thread did not start".into())),
        };
        Ok(Self {
            addr: bound,
            tx: Some(tx),
            dropped: Arc::new(AtomicU64::new(0)),
            thread: Some(thread),
        })
    }

    /// The address the server is bound to (the OS's port if 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The URL a Foxglove client opens: `ws://HOST:PORT`.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// Records dropped because the server thread's queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// A shared count of [`Self::dropped`] that outlives handing `self` to the recorder.
    pub fn dropped_counter(&self) -> Arc<AtomicU64> {
        self.dropped.clone()
    }

    fn stop(&mut self) {
        // Closing the queue ends the server thread's loop; it then stops the server.
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl LiveSink for FoxgloveLive {
    fn name(&self) -> String {
        format!("foxglove {}", self.url())
    }

    fn publish(&mut self, m: &LiveMessage<'_>) {
        let Some(tx) = &self.tx else { return };
        let item = Item {
            topic: m.topic.to_string(),
            kind: m.kind,
            log_time_ns: m.log_time_ns,
            json: m.json.to_vec(),
        };
        if tx.try_send(item).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn finish(&mut self) {
        self.stop();
    }
}

impl Drop for FoxgloveLive {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The server thread: start the server, report the bound address, then advertise and log
/// every record until the queue closes.
fn serve(
    addr: SocketAddr,
    mut rx: mpsc::Receiver<Item>,
    ready: std::sync::mpsc::SyncSender<Result<SocketAddr, String>>,
) {
    let runtime = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            let _ = ready.send(Err(format!("tokio runtime: {e}")));
            return;
        }
    };
    runtime.block_on(async move {
        // A context of our own: nothing else in the process logs to these channels.
        let context = ::foxglove::Context::new();
        let server = ::foxglove::WebSocketServer::new()
            .name(format!("cfswarm {}", env!("CARGO_PKG_VERSION")))
            // The SDK binds `format!("{host}:{port}")`: an IPv6 host needs its brackets.
            .bind(
                match addr {
                    SocketAddr::V4(a) => a.ip().to_string(),
                    SocketAddr::V6(a) => format!("[{}]", a.ip()),
                },
                addr.port(),
            )
            // Publish only: no client publish, services, parameters, assets or playback.
            .capabilities([])
            .context(&context)
            .start()
            .await;
        let handle = match server {
            Ok(h) => h,
            Err(e) => {
                let _ = ready.send(Err(e.to_string()));
                return;
            }
        };
        let _ = ready.send(Ok(SocketAddr::new(addr.ip(), handle.port())));
        let mut channels: HashMap<String, Arc<::foxglove::RawChannel>> = HashMap::new();
        while let Some(item) = rx.recv().await {
            let channel = match channels.get(&item.topic) {
                Some(c) => c.clone(),
                None => {
                    let schema = (item.kind != Kind::Other).then(|| {
                        ::foxglove::Schema::new(
                            item.kind.schema_name(),
                            "jsonschema",
                            item.kind.schema_json(),
                        )
                    });
                    let built = context
                        .channel_builder(item.topic.clone())
                        .message_encoding("json")
                        .schema(schema)
                        .build_raw();
                    match built {
                        Ok(c) => {
                            channels.insert(item.topic.clone(), c.clone());
                            c
                        }
                        // Only a missing message encoding fails, and ours is set.
                        Err(_) => continue,
                    }
                }
            };
            channel.log_with_meta(
                &item.json,
                ::foxglove::PartialMetadata::with_log_time(item.log_time_ns),
            );
        }
        handle.stop().wait().await;
    });
}

/// Start the live view on `addr` (if any) and hand it to `recorder`; without a recorder
/// (`--no-record`, or the file could not be created) a live-only one is made for it
/// ([`super::Recorder::live_only`]). Returns the recorder to log to and what to say in the
/// event log: the URL served, or why the live view is off. A live view that fails to start
/// never stops the flight.
pub fn attach(
    recorder: Option<super::Recorder>,
    addr: Option<SocketAddr>,
    config: &super::RecordConfig,
) -> (Option<super::Recorder>, Vec<(LogLevel, String)>) {
    let Some(addr) = addr else {
        return (recorder, Vec::new());
    };
    let live = match FoxgloveLive::start(addr) {
        Ok(l) => l,
        Err(e) => {
            let text = format!("live view is off: {e}");
            return (recorder, vec![(LogLevel::Error, text)]);
        }
    };
    let recorder = match recorder {
        Some(r) => r,
        None => match super::Recorder::live_only(config) {
            Ok(r) => r,
            Err(e) => {
                let text = format!("live view is off: {e}");
                return (None, vec![(LogLevel::Error, text)]);
            }
        },
    };
    let text = format!(
        "live view: foxglove serving {} (open it in Foxglove: Open connection, Foxglove WebSocket)",
        live.url()
    );
    recorder.add_live(Box::new(live));
    (Some(recorder), vec![(LogLevel::Info, text)])
}

// Tests: `tests/fly_foxglove.rs` (addresses, a taken port, a live-only recorder, and a
// client following a real headless flight).
