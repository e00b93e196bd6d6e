//! `cfswarm sim`: serve virtual Crazyflies over CRTP-over-UDP, one socket per drone on
//! `base_port + i`, so that other tools — Bitcraze's cflib and cfclient (`udp://` links,
//! cflib ≥ 0.1.32), or another cfswarm — can connect to them as to CrazySim drones.
//!
//! One datagram is one CRTP packet both ways. Replies go out of the socket the request came
//! in on (cflib's socket is `connect()`ed, it accepts nothing else), to the last peer heard
//! from. A lone `0xFF` datagram is cflib's scan probe: the firmware ignores null packets,
//! so the server itself answers it, which makes the drones show up in cflib's and cfclient's
//! scan. Lone `0xF3`/`0xF4` (CrazySim's hello/bye) are ignored, and so are empty and
//! oversized (> 31 bytes, not CRTP) datagrams: they are not passed on and do not take over
//! the reply address.

use std::net::SocketAddr;

use tokio::net::UdpSocket;

use super::udp::MAX_PACKET_BYTES;
use crate::sim::codec::{packet_from_wire, packet_to_wire};
use crate::sim::{VirtualHandle, VirtualParams, spawn};

/// A running server: the drones and their addresses.
pub struct SimServer {
    pub drones: Vec<(VirtualHandle, SocketAddr)>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl SimServer {
    /// Boot one virtual Crazyflie per entry of `params` and serve drone i on
    /// `host:base_port + i`. Fails if a port cannot be bound.
    pub async fn start(
        host: &str,
        base_port: u16,
        params: Vec<VirtualParams>,
    ) -> std::io::Result<Self> {
        let mut drones = Vec::new();
        let mut tasks = Vec::new();
        for (i, p) in params.into_iter().enumerate() {
            let port = base_port
                .checked_add(i as u16)
                .ok_or_else(|| std::io::Error::other("port number beyond 65535"))?;
            let socket = UdpSocket::bind((host, port)).await.map_err(|e| {
                std::io::Error::new(e.kind(), format!("cannot bind {host}:{port}: {e}"))
            })?;
            let addr = socket.local_addr()?;
            let handle = spawn(p);
            tasks.push(tokio::spawn(serve_one(socket, handle.clone())));
            drones.push((handle, addr));
        }
        Ok(Self { drones, tasks })
    }

    /// Stop serving and shut the drones down.
    pub fn shutdown(&self) {
        for t in &self.tasks {
            t.abort();
        }
        for (h, _) in &self.drones {
            h.shutdown();
        }
    }
}

impl Drop for SimServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

async fn serve_one(socket: UdpSocket, drone: VirtualHandle) {
    let mut buf = [0u8; 1500];
    let mut peer: Option<SocketAddr> = None;
    loop {
        tokio::select! {
            r = socket.recv_from(&mut buf) => {
                let Ok((n, from)) = r else {
                    // ICMP errors from a vanished peer surface here on Linux; keep serving.
                    continue;
                };
                let data = &buf[..n];
                match data {
                    [] => {}
                    [0xFF] => {
                        let _ = socket.send_to(&[0xFF], from).await;
                    }
                    [0xF3] | [0xF4] => {}
                    _ if n > MAX_PACKET_BYTES => {}
                    _ => {
                        peer = Some(from);
                        if let Some(p) = packet_from_wire(data)
                            && !drone.send(p)
                        {
                            return;
                        }
                    }
                }
            }
            p = drone.recv() => {
                let Some(p) = p else { return };
                if let Some(to) = peer {
                    let _ = socket.send_to(&packet_to_wire(&p), to).await;
                }
            }
        }
    }
}
