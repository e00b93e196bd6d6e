//! `sim://` — the in-process link to a virtual Crazyflie ([`crate::sim`]): a
//! `crazyflie_link::ConnectionTrait` over a [`VirtualHandle`], so that
//! `crazyflie_lib::Crazyflie::connect_from_link` and every subsystem run on it unchanged.
//!
//! Like crazyflie-link's radio connection, the link watches the radio's acknowledgements:
//! once none has come for [`ACK_TIMEOUT`] (1 s; e.g. after a link cut) the status becomes
//! `Disconnected("Connection timeout")`, `recv_packet` fails and the Crazyflie disconnects.
//! `recv_packet` is cancel-safe (crazyflie-lib wraps it in a 200 ms timeout). Uses
//! `tokio::time` only, so it works on tokio's paused clock.

use std::time::Duration;

use async_trait::async_trait;
use crazyflie_lib::crazyflie_link::{
    self, Connection, ConnectionStatus, ConnectionTrait, Packet, RadioLinkStatistics,
};
use crazyflie_lib::{Crazyflie, NoTocCache};
use tokio::sync::watch;
use tokio::task::JoinHandle;

use crate::config::ConfigProblem;
use crate::sim::{VirtualHandle, VirtualParams, spawn};

/// No radio acknowledgement for this long and the link is considered lost (crazyflie-link's
/// radio default).
pub const ACK_TIMEOUT: Duration = Duration::from_millis(1000);
/// How often the link checks the acknowledgements.
const WATCH_PERIOD: Duration = Duration::from_millis(50);
/// Bound on crazyflie-lib's connect sequence, which otherwise waits forever.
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
    #[error("virtual Crazyflie `{name}`: no complete answer within {after_s:.1} s")]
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
}

impl SimConnection {
    /// Connect to the virtual Crazyflie behind `handle` (must be called on a tokio runtime).
    pub fn new(handle: VirtualHandle) -> Self {
        let (status_tx, status_rx) = watch::channel(ConnectionStatus::Connected);
        let watchdog = tokio::spawn(watch_acks(handle.clone(), status_tx.clone()));
        let ticket = handle.attach();
        Self {
            handle,
            ticket,
            status_tx,
            status_rx,
            watchdog,
        }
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
        None
    }
}

/// Boot a virtual Crazyflie and connect crazyflie-lib to it. The handle stays usable for
/// faults, truth and shutdown; the drone lives while either the handle or the connection
/// does.
pub async fn connect(params: VirtualParams) -> Result<(Crazyflie, VirtualHandle), SimLinkError> {
    let mut problems = Vec::new();
    params.validate(&format!("sim://{}", params.name), &mut problems);
    if !problems.is_empty() {
        return Err(SimLinkError::InvalidParams(problems));
    }
    let handle = spawn(params);
    let cf = connect_handle(&handle).await?;
    Ok((cf, handle))
}

/// Connect crazyflie-lib to an already running virtual Crazyflie.
pub async fn connect_handle(handle: &VirtualHandle) -> Result<Crazyflie, SimLinkError> {
    let name = handle.name().to_string();
    let conn = Connection::new(Box::new(SimConnection::new(handle.clone())));
    match tokio::time::timeout(
        CONNECT_TIMEOUT,
        Crazyflie::connect_from_link(conn, NoTocCache),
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
