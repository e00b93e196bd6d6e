//! `udp://HOST:PORT` — CRTP over UDP, one packet per datagram in both directions
//! (`[header][payload 0..30]`, no checksum, no handshake), as cflib ≥ 0.1.32 and CrazySim
//! use. A `crazyflie_link::ConnectionTrait` of ours, so `crazyflie_lib::Crazyflie` runs on it
//! unchanged.
//!
//! The socket is `connect()`ed to the peer, so only the peer's datagrams are accepted and an
//! ICMP "port unreachable" (nothing listening) surfaces as a receive error, which ends the
//! link with a reason. UDP has no keep-alive of its own: a peer that goes silent is detected
//! by the console's link watchdog (echo pings), not here.

use std::sync::Mutex;

use async_trait::async_trait;
use crazyflie_lib::crazyflie_link::{
    self, ConnectionStatus, ConnectionTrait, Packet, RadioLinkStatistics,
};
use tokio::net::UdpSocket;
use tokio::sync::watch;

/// Largest CRTP packet: header + 30 payload bytes.
pub const MAX_PACKET_BYTES: usize = 31;

/// A CRTP-over-UDP connection.
pub struct UdpConnection {
    socket: UdpSocket,
    status_tx: watch::Sender<Option<String>>,
    // Held so `wait_*` can subscribe from `&self`.
    status_rx: Mutex<watch::Receiver<Option<String>>>,
    peer: String,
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
        let bytes: Vec<u8> = packet.into();
        match self.socket.send(&bytes).await {
            Ok(_) => Ok(()),
            Err(e) => {
                self.close_with(format!("udp {}: send failed: {e}", self.peer));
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
            match self.socket.recv(&mut buf).await {
                // Empty datagrams carry no header; oversized ones are not CRTP. Skip both.
                Ok(0) => continue,
                Ok(n) if n > MAX_PACKET_BYTES => continue,
                Ok(n) => return Ok(Packet::from(buf[..n].to_vec())),
                Err(e) => {
                    let reason = if e.kind() == std::io::ErrorKind::ConnectionRefused {
                        format!("udp {}: nothing is listening (port unreachable)", self.peer)
                    } else {
                        format!("udp {}: receive failed: {e}", self.peer)
                    };
                    self.close_with(reason);
                    return Err(crazyflie_link::Error::Timeout);
                }
            }
        }
    }

    async fn link_statistics(&self) -> Option<RadioLinkStatistics> {
        None
    }
}
