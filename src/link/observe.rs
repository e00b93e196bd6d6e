//! A transparent `ConnectionTrait` wrapper that every link goes through. It counts packets
//! in each direction (for the console's packets/s), reports connect progress by watching the
//! replies `crazyflie_lib::Crazyflie::connect_from_link` waits for (protocol version, log TOC,
//! param TOC, memory), and turns the end of the link into a reason the console can show.
//! It never changes, delays or drops a packet. It also keeps the link's radio statistics
//! (`ConnectionTrait::link_statistics`: crazyflie-link's ack ratio, rates and retries, or the
//! virtual radio's) fresh in the probe, read at most every [`STATS_REFRESH`].

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_trait::async_trait;
use crazyflie_lib::crazyflie_link::{
    self, Connection, ConnectionStatus, ConnectionTrait, Packet, RadioLinkStatistics,
};
use tokio::sync::watch;

/// How often the probe's radio statistics are refreshed.
pub const STATS_REFRESH: Duration = Duration::from_millis(250);

/// How far a connection has got, as seen on the wire.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub enum ConnectStage {
    /// Opening the link (radio dongle, socket, in-process drone).
    #[default]
    LinkOpen,
    /// Waiting for the platform protocol version.
    Protocol,
    /// Fetching the log and parameter tables of contents: items received / advertised.
    Toc {
        log_items: u16,
        log_total: Option<u16>,
        param_items: u16,
        param_total: Option<u16>,
    },
    /// The lib has everything it needs; the link is up.
    Connected,
}

impl std::fmt::Display for ConnectStage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::LinkOpen => f.write_str("opening link"),
            Self::Protocol => f.write_str("protocol version"),
            Self::Toc {
                log_items,
                log_total,
                param_items,
                param_total,
            } => {
                let t = |n: &Option<u16>| n.map_or("?".to_string(), |n| n.to_string());
                write!(
                    f,
                    "TOC log {log_items}/{} param {param_items}/{}",
                    t(log_total),
                    t(param_total)
                )
            }
            Self::Connected => f.write_str("connected"),
        }
    }
}

/// Packet counters shared with the console (monotonic; the console takes rates).
#[derive(Debug, Default)]
pub struct LinkCounters {
    pub packets_up: AtomicU64,
    pub packets_down: AtomicU64,
    pub bytes_up: AtomicU64,
    pub bytes_down: AtomicU64,
    /// Answers to requests (platform, parameter, memory, log TOC and control: everything but
    /// log data, console and echoes): what shows a connect is making progress.
    pub answers: AtomicU64,
}

impl LinkCounters {
    /// Answers to requests so far (see [`Self::answers`]).
    pub fn answers(&self) -> u64 {
        self.answers.load(Relaxed)
    }

    /// (packets up, packets down) so far.
    pub fn packets(&self) -> (u64, u64) {
        (
            self.packets_up.load(Relaxed),
            self.packets_down.load(Relaxed),
        )
    }
}

/// The wrapper. Build with [`ObservedConnection::new`], keep the [`LinkProbe`].
pub struct ObservedConnection {
    inner: Connection,
    counters: Arc<LinkCounters>,
    stage: watch::Sender<ConnectStage>,
    closed: watch::Sender<Option<String>>,
    radio: Arc<Mutex<Option<RadioLinkStatistics>>>,
    radio_read_at: Mutex<Option<tokio::time::Instant>>,
}

/// What the console keeps of an observed link.
#[derive(Clone)]
pub struct LinkProbe {
    pub counters: Arc<LinkCounters>,
    pub stage: watch::Receiver<ConnectStage>,
    /// `Some(reason)` once the link has ended (a receive failed).
    pub closed: watch::Receiver<Option<String>>,
    /// The link's latest radio statistics (`None` on links without a radio, e.g. UDP).
    pub radio: Arc<Mutex<Option<RadioLinkStatistics>>>,
}

impl LinkProbe {
    /// The latest radio statistics of the link, if it has a radio.
    pub fn radio_stats(&self) -> Option<RadioLinkStatistics> {
        self.radio.lock().ok()?.clone()
    }

    /// Resolves with the reason once the link has ended.
    pub async fn wait_closed(&self) -> String {
        let mut rx = self.closed.clone();
        loop {
            if let Some(reason) = rx.borrow_and_update().clone() {
                return reason;
            }
            if rx.changed().await.is_err() {
                return "link dropped".into();
            }
        }
    }
}

impl ObservedConnection {
    /// Wrap `inner`; the probe sees its traffic.
    pub fn new(inner: Connection) -> (Self, LinkProbe) {
        let counters = Arc::new(LinkCounters::default());
        let (stage, stage_rx) = watch::channel(ConnectStage::LinkOpen);
        let (closed, closed_rx) = watch::channel(None);
        let radio = Arc::new(Mutex::new(None));
        (
            Self {
                inner,
                counters: counters.clone(),
                stage,
                closed,
                radio: radio.clone(),
                radio_read_at: Mutex::new(None),
            },
            LinkProbe {
                counters,
                stage: stage_rx,
                closed: closed_rx,
                radio,
            },
        )
    }

    fn observe_uplink(&self, p: &Packet) {
        if p.get_port() == 13 && p.get_channel() == 1 {
            self.stage.send_if_modified(|s| {
                if *s == ConnectStage::LinkOpen {
                    *s = ConnectStage::Protocol;
                    true
                } else {
                    false
                }
            });
        }
    }

    fn observe_downlink(&self, p: &Packet) {
        let (port, ch, data) = (p.get_port(), p.get_channel(), p.get_data());
        if ch != 0 || !(port == 5 || port == 2) || data.is_empty() {
            return;
        }
        self.stage.send_if_modified(|s| {
            let (mut li, mut lt, mut pi, mut pt) = match s {
                ConnectStage::Toc {
                    log_items,
                    log_total,
                    param_items,
                    param_total,
                } => (*log_items, *log_total, *param_items, *param_total),
                ConnectStage::Connected => return false,
                _ => (0, None, 0, None),
            };
            let log = port == 5;
            match data[0] {
                3 if data.len() >= 3 => {
                    let n = Some(u16::from_le_bytes([data[1], data[2]]));
                    if log { lt = n } else { pt = n }
                }
                2 => {
                    if log {
                        li += 1
                    } else {
                        pi += 1
                    }
                }
                _ => return false,
            }
            *s = ConnectStage::Toc {
                log_items: li,
                log_total: lt,
                param_items: pi,
                param_total: pt,
            };
            true
        });
    }

    /// Mark the connection as complete (called once `connect_from_link` returned).
    pub fn mark_connected(stage: &watch::Sender<ConnectStage>) {
        let _ = stage.send(ConnectStage::Connected);
    }

    /// The sender side of the stage, for [`Self::mark_connected`].
    pub fn stage_sender(&self) -> watch::Sender<ConnectStage> {
        self.stage.clone()
    }
}

/// Whether a packet from the drone answers a request (CRTP ports in the firmware's `crtp.h`:
/// 13 platform, 2 parameters, 4 memory, 5 log channels 0 TOC and 1 control), rather than a
/// stream (log data on 5/2, console on 0) that an earlier client's log blocks may still feed.
fn is_answer(p: &Packet) -> bool {
    match p.get_port() {
        13 | 2 | 4 => true,
        5 => p.get_channel() < 2,
        _ => false,
    }
}

#[async_trait]
impl ConnectionTrait for ObservedConnection {
    async fn wait_close(&self) -> String {
        self.inner.wait_close().await
    }
    async fn close(&self) {
        self.inner.close().await
    }
    async fn status(&self) -> ConnectionStatus {
        self.inner.status().await
    }
    async fn wait_disconnect(&self) {
        self.inner.wait_disconnect().await
    }
    async fn send_packet(&self, packet: Packet) -> crazyflie_link::error::Result<()> {
        self.observe_uplink(&packet);
        self.counters.packets_up.fetch_add(1, Relaxed);
        self.counters
            .bytes_up
            .fetch_add(1 + packet.get_data().len() as u64, Relaxed);
        self.inner.send_packet(packet).await
    }
    async fn recv_packet(&self) -> crazyflie_link::error::Result<Packet> {
        // Before the receive, so that a cancelled call never loses a packet.
        let due = {
            let now = tokio::time::Instant::now();
            let mut at = self.radio_read_at.lock().unwrap_or_else(|e| e.into_inner());
            let due = at.is_none_or(|t| now.duration_since(t) >= STATS_REFRESH);
            if due {
                *at = Some(now);
            }
            due
        };
        if due {
            let stats = self.inner.link_statistics().await;
            if let Ok(mut r) = self.radio.lock() {
                *r = stats;
            }
        }
        let p = match self.inner.recv_packet().await {
            Ok(p) => p,
            Err(e) => {
                let reason = match self.inner.status().await {
                    ConnectionStatus::Disconnected(reason) => reason,
                    _ => format!("link receive failed: {e}"),
                };
                self.closed.send_if_modified(|c| {
                    if c.is_none() {
                        *c = Some(reason);
                        true
                    } else {
                        false
                    }
                });
                return Err(e);
            }
        };
        self.counters.packets_down.fetch_add(1, Relaxed);
        self.counters
            .bytes_down
            .fetch_add(1 + p.get_data().len() as u64, Relaxed);
        if is_answer(&p) {
            self.counters.answers.fetch_add(1, Relaxed);
        }
        self.observe_downlink(&p);
        Ok(p)
    }
    async fn link_statistics(&self) -> Option<RadioLinkStatistics> {
        self.inner.link_statistics().await
    }
}
