//! `udp://HOST:PORT` — CRTP over UDP, one packet per datagram in both directions
//! (`[header][payload 0..30]`, no checksum, no handshake), as cflib ≥ 0.1.32 and CrazySim
//! use. A `crazyflie_link::ConnectionTrait` of ours, so `crazyflie_lib::Crazyflie` runs on it
//! unchanged.
//!
//! The socket is `connect()`ed to the peer, so only the peer's datagrams are accepted and an
//! ICMP "port unreachable" (nothing listening) surfaces as a receive (or send) error, which
//! ends the link with a reason. UDP has no acknowledgements: a peer that hangs with its port
//! open says nothing at all, so an echo request (link port 15, channel 0: the console pings
//! every second) that nothing has answered for [`ECHO_TIMEOUT`] ends the link too. Any
//! datagram from the peer counts as an answer; without echo requests the link never times
//! out (a host that only streams setpoints expects no replies).

use std::sync::Mutex;
use std::time::Duration;

use async_trait::async_trait;
use crazyflie_lib::crazyflie_link::{
    self, ConnectionStatus, ConnectionTrait, Packet, RadioLinkStatistics,
};
use tokio::net::UdpSocket;
use tokio::sync::watch;
use tokio::time::Instant;

/// Largest CRTP packet: header + 30 payload bytes.
pub const MAX_PACKET_BYTES: usize = 31;

/// An echo request unanswered this long (no datagram at all since it was sent) ends the
/// link: twice crazyflie-lib's 1 s ping timeout, so one lost echo is not enough.
pub const ECHO_TIMEOUT: Duration = Duration::from_secs(2);

/// CRTP link port and its echo channel.
const LINK_PORT: u8 = 15;
const ECHO_CHANNEL: u8 = 0;

/// A CRTP-over-UDP connection.
pub struct UdpConnection {
    socket: UdpSocket,
    status_tx: watch::Sender<Option<String>>,
    // Held so `wait_*` can subscribe from `&self`.
    status_rx: Mutex<watch::Receiver<Option<String>>>,
    peer: String,
    /// When the oldest echo request that nothing has answered yet was sent.
    echo_unanswered_since: Mutex<Option<Instant>>,
}

impl UdpConnection {
    /// Open a socket connected to `host:port`. Nothing is sent: CRTP over UDP has no
    /// handshake, so a missing peer shows up at the first exchange.
    pub async fn open(host: &str, port: u16) -> std::io::Result<Self> {
        let peer = format!("{host}:{port}");
        let addr = tokio::net::lookup_host(&peer)
            .await?
            .next()
            .ok_or_else(|| {
                std::io::Error::new(std::io::ErrorKind::NotFound, format!("{peer}: no address"))
            })?;
        let bind = if addr.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        };
        let socket = UdpSocket::bind(bind).await?;
        socket.connect(addr).await?;
        let (status_tx, status_rx) = watch::channel(None);
        Ok(Self {
            socket,
            status_tx,
            status_rx: Mutex::new(status_rx),
            peer,
            echo_unanswered_since: Mutex::new(None),
        })
    }

    fn close_with(&self, reason: String) {
        self.status_tx.send_if_modified(|s| {
            if s.is_none() {
                *s = Some(reason);
                true
            } else {
                false
            }
        });
    }

    fn closed_reason(&self) -> Option<String> {
        self.status_tx.borrow().clone()
    }

    /// Update the echo bookkeeping: `Some(now)` when an echo request goes out (kept if one
    /// is already waiting), `None` when any datagram arrives. Returns the deadline.
    fn echo_mark(&self, sent_at: Option<Instant>) -> Option<Instant> {
        let mut since = match self.echo_unanswered_since.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        match sent_at {
            Some(t) => {
                since.get_or_insert(t);
            }
            None => *since = None,
        }
        since.map(|t| t + ECHO_TIMEOUT)
    }

    fn echo_deadline(&self) -> Option<Instant> {
        match self.echo_unanswered_since.lock() {
            Ok(g) => g.map(|t| t + ECHO_TIMEOUT),
            Err(poisoned) => poisoned.into_inner().map(|t| t + ECHO_TIMEOUT),
        }
    }

    /// The reason an I/O error ends the link.
    fn io_reason(&self, what: &str, e: &std::io::Error) -> String {
        if e.kind() == std::io::ErrorKind::ConnectionRefused {
            format!("udp {}: nothing is listening (port unreachable)", self.peer)
        } else {
            format!("udp {}: {what} failed: {e}", self.peer)
        }
    }

    fn subscribe(&self) -> watch::Receiver<Option<String>> {
        match self.status_rx.lock() {
            Ok(rx) => rx.clone(),
            Err(poisoned) => poisoned.into_inner().clone(),
        }
    }
}

#[async_trait]
impl ConnectionTrait for UdpConnection {
    async fn wait_close(&self) -> String {
        let mut rx = self.subscribe();
        loop {
            if let Some(reason) = rx.borrow().clone() {
                return reason;
            }
            if rx.changed().await.is_err() {
                return "connection dropped".into();
            }
        }
    }

    async fn close(&self) {
        self.close_with("closed by the host".into());
    }

    async fn status(&self) -> ConnectionStatus {
        match self.closed_reason() {
            Some(reason) => ConnectionStatus::Disconnected(reason),
            None => ConnectionStatus::Connected,
        }
    }

    async fn wait_disconnect(&self) {
        self.wait_close().await;
    }

    async fn send_packet(&self, packet: Packet) -> crazyflie_link::error::Result<()> {
        if self.closed_reason().is_some() {
            return Err(crazyflie_link::Error::Timeout);
        }
        if packet.get_port() == LINK_PORT && packet.get_channel() == ECHO_CHANNEL {
            self.echo_mark(Some(Instant::now()));
        }
        let bytes: Vec<u8> = packet.into();
        match self.socket.send(&bytes).await {
            Ok(_) => Ok(()),
            Err(e) => {
                // A pending ICMP error is reported by whichever call comes first.
                self.close_with(self.io_reason("send", &e));
                Err(crazyflie_link::Error::InvalidData)
            }
        }
    }

    async fn recv_packet(&self) -> crazyflie_link::error::Result<Packet> {
        // `UdpSocket::recv` is cancel-safe, as the lib's 200 ms receive timeout requires.
        let mut buf = [0u8; 1024];
        loop {
            if self.closed_reason().is_some() {
                return Err(crazyflie_link::Error::Timeout);
            }
            let received = match self.echo_deadline() {
                None => Some(self.socket.recv(&mut buf).await),
                Some(deadline) => tokio::select! {
                    biased;
                    r = self.socket.recv(&mut buf) => Some(r),
                    _ = tokio::time::sleep_until(deadline) => None,
                },
            };
            let Some(received) = received else {
                self.close_with(format!(
                    "udp {}: no answer for {:.1} s (echo requests unanswered: the peer is hung or gone)",
                    self.peer,
                    ECHO_TIMEOUT.as_secs_f64()
                ));
                return Err(crazyflie_link::Error::Timeout);
            };
            match received {
                Ok(n) => {
                    // Any datagram from the peer shows it is alive.
                    self.echo_mark(None);
                    // Empty datagrams carry no header; oversized ones are not CRTP. Skip both.
                    if n == 0 || n > MAX_PACKET_BYTES {
                        continue;
                    }
                    return Ok(Packet::from(buf[..n].to_vec()));
                }
                Err(e) => {
                    self.close_with(self.io_reason("receive", &e));
                    return Err(crazyflie_link::Error::Timeout);
                }
            }
        }
    }

    async fn link_statistics(&self) -> Option<RadioLinkStatistics> {
        None
    }
}
