//! `sim://` — the in-process link to a virtual Crazyflie ([`crate::sim`]): a
//! `crazyflie_link::ConnectionTrait` over a [`VirtualHandle`], so that
//! `crazyflie_lib::Crazyflie::connect_from_link` and every subsystem run on it unchanged.
//!
//! Like crazyflie-link's radio connection, the link watches the radio's acknowledgements:
//! once none has come for [`ACK_TIMEOUT`] (1 s; e.g. after a link cut) the status becomes
//! `Disconnected("Connection timeout")`, `recv_packet` fails and the Crazyflie disconnects.
//! `recv_packet` is cancel-safe (crazyflie-lib wraps it in a 200 ms timeout). Uses
//! `tokio::time` only, so it works on tokio's paused clock.
//!
//! A drone on a virtual radio (`crate::sim::radio`) reports its link statistics as
//! crazyflie-link's radio connection does (`link_statistics`: ack ratio, data rates, radio
//! send rate, mean retries over one-second windows), from the radio model's counters.

use std::time::Duration;

use async_trait::async_trait;
use crazyflie_lib::crazyflie_link::{
    self, Connection, ConnectionStatus, ConnectionTrait, Packet, RadioLinkStatistics,
};
use crazyflie_lib::{Crazyflie, NoTocCache};
use tokio::sync::watch;
use tokio::task::JoinHandle;

use super::ObservedConnection;
use crate::config::ConfigProblem;
use crate::sim::{VirtualHandle, VirtualParams, VirtualRadio, spawn_on_radio};

/// No radio acknowledgement for this long and the link is considered lost (crazyflie-link's
/// radio default).
pub const ACK_TIMEOUT: Duration = Duration::from_millis(1000);
/// How often the link checks the acknowledgements.
const WATCH_PERIOD: Duration = Duration::from_millis(50);
/// Bound on a stall of crazyflie-lib's connect sequence, which otherwise waits forever: the
/// connect fails once this passes without a new answer (`link::until_stalled`).
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

/// Why a virtual Crazyflie could not be connected.
#[derive(Debug, thiserror::Error)]
pub enum SimLinkError {
    #[error("invalid virtual Crazyflie parameters: {}", list(.0))]
    InvalidParams(Vec<ConfigProblem>),
    #[error("virtual Crazyflie `{name}`: connect failed: {source}")]
    Connect {
        name: String,
        #[source]
        source: crazyflie_lib::Error,
    },
    #[error("virtual Crazyflie `{name}`: no answer within {after_s:.1} s while connecting")]
    Timeout { name: String, after_s: f64 },
}

fn list(problems: &[ConfigProblem]) -> String {
    problems
        .iter()
        .map(|p| p.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

/// A connection to a virtual Crazyflie.
pub struct SimConnection {
    handle: VirtualHandle,
    /// This connection's ownership ticket of the drone's downlink.
    ticket: u64,
    status_tx: watch::Sender<ConnectionStatus>,
    status_rx: watch::Receiver<ConnectionStatus>,
    watchdog: JoinHandle<()>,
    stats: std::sync::Mutex<StatsWindow>,
}

/// crazyflie-link's statistics window: counters at its start and the last snapshot.
struct StatsWindow {
    start: tokio::time::Instant,
    at_start: crate::sim::RadioCounters,
    snapshot: Option<RadioLinkStatistics>,
}

/// crazyflie-link updates its statistics snapshot once per second.
const STATS_WINDOW: Duration = Duration::from_secs(1);

impl SimConnection {
    /// Connect to the virtual Crazyflie behind `handle` (must be called on a tokio runtime).
    pub fn new(handle: VirtualHandle) -> Self {
        let (status_tx, status_rx) = watch::channel(ConnectionStatus::Connected);
        let watchdog = tokio::spawn(watch_acks(handle.clone(), status_tx.clone()));
        let ticket = handle.attach();
        let at_start = handle.link_stats().radio.unwrap_or_default();
        Self {
            handle,
            ticket,
            status_tx,
            status_rx,
            watchdog,
            stats: std::sync::Mutex::new(StatsWindow {
                start: tokio::time::Instant::now(),
                at_start,
                snapshot: None,
            }),
        }
    }

    /// The radio statistics of the last full window (`None` off a virtual radio).
    fn radio_statistics(&self) -> Option<RadioLinkStatistics> {
        let now_c = self.handle.link_stats().radio?;
        let mut w = self.stats.lock().unwrap_or_else(|e| e.into_inner());
        let elapsed = w.start.elapsed();
        if elapsed >= STATS_WINDOW {
            let secs = elapsed.as_secs_f32();
            let d = |a: u64, b: u64| a.saturating_sub(b) as f32;
            let c0 = w.at_start;
            let sent = d(now_c.sent, c0.sent);
            let acked = d(now_c.acked, c0.acked);
            w.snapshot = Some(RadioLinkStatistics {
                link_quality: if sent > 0.0 { acked / sent } else { 1.0 },
                uplink_rate: d(now_c.data_up, c0.data_up) / secs,
                downlink_rate: d(now_c.data_down, c0.data_down) / secs,
                radio_send_rate: sent / secs,
                avg_retries: if acked > 0.0 {
                    d(now_c.retries, c0.retries) / acked
                } else {
                    0.0
                },
                power_detector_rate: 0.0,
                rssi: None,
            });
            w.start = tokio::time::Instant::now();
            w.at_start = now_c;
        }
        Some(w.snapshot.clone().unwrap_or(RadioLinkStatistics {
            link_quality: 1.0,
            uplink_rate: 0.0,
            downlink_rate: 0.0,
            radio_send_rate: 0.0,
            avg_retries: 0.0,
            power_detector_rate: 0.0,
            rssi: None,
        }))
    }

    /// The virtual Crazyflie this connection talks to.
    pub fn handle(&self) -> &VirtualHandle {
        &self.handle
    }

    fn disconnected(&self) -> Option<String> {
        match &*self.status_rx.borrow() {
            ConnectionStatus::Disconnected(reason) => Some(reason.clone()),
            _ => None,
        }
    }

    fn set_disconnected(&self, reason: &str) {
        self.status_tx.send_if_modified(|s| {
            if matches!(s, ConnectionStatus::Disconnected(_)) {
                false
            } else {
                *s = ConnectionStatus::Disconnected(reason.to_string());
                true
            }
        });
    }

    async fn closed_reason(&self) -> String {
        let mut rx = self.status_rx.clone();
        loop {
            if let ConnectionStatus::Disconnected(reason) = &*rx.borrow_and_update() {
                return reason.clone();
            }
            if rx.changed().await.is_err() {
                return "connection dropped".to_string();
            }
        }
    }
}

/// The radio-style link supervision: acknowledgements stop → "Connection timeout".
async fn watch_acks(handle: VirtualHandle, status: watch::Sender<ConnectionStatus>) {
    loop {
        tokio::time::sleep(WATCH_PERIOD).await;
        if matches!(*status.borrow(), ConnectionStatus::Disconnected(_)) {
            return;
        }
        let reason = if !handle.is_running() {
            Some("virtual Crazyflie shut down")
        } else if handle.since_last_ack() > ACK_TIMEOUT {
            Some("Connection timeout")
        } else {
            None
        };
        if let Some(reason) = reason {
            status.send_replace(ConnectionStatus::Disconnected(reason.to_string()));
            return;
        }
    }
}

impl Drop for SimConnection {
    fn drop(&mut self) {
        self.watchdog.abort();
        self.handle.detach(self.ticket);
    }
}

#[async_trait]
impl ConnectionTrait for SimConnection {
    async fn wait_close(&self) -> String {
        self.closed_reason().await
    }

    async fn close(&self) {
        self.set_disconnected("Connection closed");
        self.watchdog.abort();
        self.handle.detach(self.ticket);
    }

    async fn status(&self) -> ConnectionStatus {
        self.status_rx.borrow().clone()
    }

    async fn wait_disconnect(&self) {
        self.closed_reason().await;
    }

    async fn send_packet(&self, packet: Packet) -> crazyflie_link::error::Result<()> {
        if self.disconnected().is_some() || !self.handle.send(packet) {
            return Err(crazyflie_link::Error::Timeout);
        }
        Ok(())
    }

    async fn recv_packet(&self) -> crazyflie_link::error::Result<Packet> {
        if self.disconnected().is_some() {
            return Err(crazyflie_link::Error::Timeout);
        }
        let mut status = self.status_rx.clone();
        tokio::select! {
            biased;
            pk = self.handle.recv_attached(self.ticket) => match pk {
                Some(pk) => Ok(pk),
                None => {
                    self.set_disconnected("another connection to this drone was opened");
                    Err(crazyflie_link::Error::Timeout)
                }
            },
            _ = status.wait_for(|s| matches!(s, ConnectionStatus::Disconnected(_))) => {
                Err(crazyflie_link::Error::Timeout)
            }
        }
    }

    async fn link_statistics(&self) -> Option<RadioLinkStatistics> {
        self.radio_statistics()
    }
}

/// Boot a virtual Crazyflie on a radio of its own and connect crazyflie-lib to it. The
/// handle stays usable for
/// faults, truth and shutdown; the drone lives while either the handle or the connection
/// does.
pub async fn connect(params: VirtualParams) -> Result<(Crazyflie, VirtualHandle), SimLinkError> {
    let mut problems = Vec::new();
    params.validate(&format!("sim://{}", params.name), &mut problems);
    if !problems.is_empty() {
        return Err(SimLinkError::InvalidParams(problems));
    }
    let handle = spawn_on_radio(params, &VirtualRadio::new());
    let cf = connect_handle(&handle).await?;
    Ok((cf, handle))
}

/// Connect crazyflie-lib to an already running virtual Crazyflie (no TOC cache, no resends),
/// failing after [`CONNECT_TIMEOUT`] without a new answer.
pub async fn connect_handle(handle: &VirtualHandle) -> Result<Crazyflie, SimLinkError> {
    let name = handle.name().to_string();
    let raw = Connection::new(Box::new(SimConnection::new(handle.clone())));
    let (observed, probe) = ObservedConnection::new(raw);
    let conn = Connection::new(Box::new(observed));
    match super::until_stalled(
        Crazyflie::connect_from_link(conn, NoTocCache),
        &probe.counters,
        CONNECT_TIMEOUT,
    )
    .await
    {
        Ok(Ok(cf)) => Ok(cf),
        Ok(Err(source)) => Err(SimLinkError::Connect { name, source }),
        Err(_) => Err(SimLinkError::Timeout {
            name,
            after_s: CONNECT_TIMEOUT.as_secs_f64(),
        }),
    }
}

/// A boxed `crazyflie_link::Connection` to a running virtual Crazyflie (for
/// [`crate::link::SimOpener`]).
pub fn open_connection(handle: &VirtualHandle) -> Connection {
    Connection::new(Box::new(SimConnection::new(handle.clone())))
}
