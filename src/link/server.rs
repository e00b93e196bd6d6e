//! `cfswarm sim`: serve virtual Crazyflies over CRTP-over-UDP, one socket per drone on
//! `base_port + i`, so that other tools — Bitcraze's cflib and cfclient (`udp://` links,
//! cflib ≥ 0.1.32), or another cfswarm — can connect to them as to CrazySim drones.
//!
//! One datagram is one CRTP packet both ways. Replies go out of the socket the request came
//! in on (cflib's socket is `connect()`ed, it accepts nothing else), **to the source of the
//! request that caused them** ([`ReplyRoute`]): when a datagram comes from another address
//! than the one before, the server slips a marker echo into the drone's uplink just before
//! it; everything the drone sends before that marker's echo comes back was caused by the
//! earlier client (or is telemetry it asked for) and goes there, everything after goes to
//! the new one. So a new client never receives replies meant for an earlier one (cflib's
//! link tests open one socket per test), and unsolicited packets (log data, console) go to
//! whoever spoke last. A marker is bookkeeping, not a datagram: the drone's link faults never
//! lose it, `crtpsrv.echoDelay` does not delay it and full queues do not drop it
//! (`sim::is_route_marker`), because a marker that went missing would switch the route by a
//! timeout instead, in the middle of the replies still queued for the earlier client — after
//! a burst of requests (10⁴ fuzz datagrams) the drone's host buffer holds up to ~0.5 s of
//! them at the paced rate, and a 200 ms timeout handed the rest, a parameter write's echo
//! among them, to the next client. [`MARKER_TIMEOUT`] is only a safety net, longer than the
//! deepest backlog.
//!
//! Datagrams the firmware never sees:
//! - a lone `0xFF` is cflib's scan probe: the firmware ignores null packets, so the server
//!   itself answers it, which makes the drones show up in cflib's and cfclient's scan;
//! - `[0xFF, 0xFE, cmd, …]` is a platform power command, handled by the Crazyflie's radio
//!   chip (nRF51) rather than the firmware (`crazyflie-link` `context.rs::platform_command`,
//!   cflib `utils/power_switch.py`): it is answered with the same bytes (cflib's
//!   `PowerSwitch` waits up to 0.1 s for any answer). `0x01` (all off), `0x02` (STM32 and
//!   decks off) and `0xF0 0x00` (reboot to bootloader) silence the firmware — no datagram
//!   reaches it and it sends nothing, as a powered-down STM32 — until `0x03` (STM32 on) or
//!   `0xF0 0x01` (reboot to firmware). The virtual firmware is not rebooted: its state
//!   (position, parameters, persistent store) is kept. The bootloader protocol itself is
//!   not emulated (deliberate silence: nothing here can be flashed);
//! - lone `0xF3`/`0xF4` (CrazySim's hello/bye), empty and oversized (> 31 bytes, not CRTP)
//!   datagrams are ignored and do not change the reply route.
//!
//! Replies leave at most [`DOWNLINK_MAX_PPS`] packets/s (bursts of [`DOWNLINK_BURST`]): a
//! real link never delivers faster (a Crazyradio 2.0 carries about 1300 packets/s to one
//! Crazyflie, crazyradio2-firmware issue #23; USB a little more), and a client's default
//! socket buffer (about 200 small datagrams on Linux) overflows when 1000 echoes arrive at
//! once — measured: cflib's link bandwidth test lost echoes that way.
//!
//! A drone whose link is cut (`SimControl::CutLink`, fault `cut_at_s`) closes its socket:
//! the client's next datagram draws an ICMP "port unreachable", so cflib reports the link
//! lost instead of waiting forever. Socket buffers are enlarged (1 MiB asked; the kernel
//! may cap it at `net.core.rmem_max`) so that a burst of 1000 echo requests, as cflib's
//! link bandwidth test sends, is not dropped by the socket.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::time::Duration;

use crazyflie_lib::crazyflie_link::Packet;
use socket2::{Domain, Protocol, Socket, Type};
use tokio::net::UdpSocket;
use tokio::time::Instant;

use super::udp::MAX_PACKET_BYTES;
use crate::sim::codec::{packet_from_wire, packet_to_wire};
use crate::sim::{ROUTE_MARKER_TAG, VirtualHandle, VirtualParams, spawn};

/// How long a route marker may take to come back before the route switches anyway: a safety
/// net (markers are not lost), beyond the deepest downlink backlog (the drone's host buffer of
/// 1024 packets at [`DOWNLINK_MAX_PPS`]: 0.5 s) plus a latency fault.
pub const MARKER_TIMEOUT: Duration = Duration::from_secs(2);
/// Socket buffer size asked for, each direction.
pub const SOCKET_BUFFER_BYTES: usize = 1 << 20;
/// Downlink pacing: sustained packets/s and burst, per drone.
pub const DOWNLINK_MAX_PPS: f64 = 2000.0;
pub const DOWNLINK_BURST: f64 = 32.0;
/// How often a drone's socket task checks whether its link has been cut.
const CUT_POLL: Duration = Duration::from_millis(20);
/// Payload prefix of route markers (link echo, port 15 channel 0; the virtual firmware
/// echoes them at once even when `crtpsrv.echoDelay` is set).
const MARKER_TAG: &[u8; 8] = ROUTE_MARKER_TAG;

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
            let socket = bind(host, port).await.map_err(|e| {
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

/// A UDP socket on `host:port` with enlarged buffers.
async fn bind(host: &str, port: u16) -> std::io::Result<UdpSocket> {
    let addr = tokio::net::lookup_host((host, port))
        .await?
        .next()
        .ok_or_else(|| std::io::Error::other(format!("no address for {host}")))?;
    let socket = Socket::new(Domain::for_address(addr), Type::DGRAM, Some(Protocol::UDP))?;
    // Best effort: the kernel caps (or refuses) large buffers without privileges.
    let _ = socket.set_recv_buffer_size(SOCKET_BUFFER_BYTES);
    let _ = socket.set_send_buffer_size(SOCKET_BUFFER_BYTES);
    socket.bind(&addr.into())?;
    socket.set_nonblocking(true)?;
    UdpSocket::from_std(socket.into())
}

/// Where the drone's downlink goes: see the module documentation. Plain logic, time passed
/// in.
#[derive(Debug, Default)]
pub struct ReplyRoute {
    /// Destination of downlink packets now.
    current: Option<SocketAddr>,
    /// Source of the latest datagram passed to the drone.
    last_sender: Option<SocketAddr>,
    /// Markers in flight: id, the address the route switches to, deadline.
    pending: VecDeque<(u32, SocketAddr, Instant)>,
    next_marker: u32,
}

impl ReplyRoute {
    /// A datagram from `from` is about to go to the drone; returns a marker packet to send
    /// to the drone first when the sender changed.
    pub fn on_uplink(&mut self, from: SocketAddr, now: Instant) -> Option<Packet> {
        if self.last_sender == Some(from) {
            return None;
        }
        self.last_sender = Some(from);
        if self.current.is_none() && self.pending.is_empty() {
            self.current = Some(from);
            return None;
        }
        let id = self.next_marker;
        self.next_marker = self.next_marker.wrapping_add(1);
        self.pending.push_back((id, from, now + MARKER_TIMEOUT));
        let mut data = MARKER_TAG.to_vec();
        data.extend_from_slice(&id.to_le_bytes());
        Some(Packet::new(15, 0, data))
    }

    /// Where a packet from the drone goes (`None`: nowhere yet, or it is a marker).
    pub fn on_downlink(&mut self, packet: &Packet, now: Instant) -> Option<SocketAddr> {
        self.expire(now);
        if let Some(id) = marker_id(packet) {
            while let Some((pid, addr, _)) = self.pending.pop_front() {
                self.current = Some(addr);
                if pid == id {
                    break;
                }
            }
            return None;
        }
        self.current
    }

    /// Apply the switches whose markers are overdue.
    pub fn expire(&mut self, now: Instant) {
        while let Some(&(_, addr, deadline)) = self.pending.front() {
            if deadline > now {
                break;
            }
            self.current = Some(addr);
            self.pending.pop_front();
        }
    }
}

/// A token bucket: how long to wait before sending the next packet.
#[derive(Debug)]
pub struct Pacer {
    tokens: f64,
    last: Instant,
}

impl Pacer {
    pub fn new(now: Instant) -> Self {
        Self {
            tokens: DOWNLINK_BURST,
            last: now,
        }
    }

    /// Take one token at `now`; the wait until it is available (zero if at once).
    pub fn take(&mut self, now: Instant) -> Duration {
        let dt = now.saturating_duration_since(self.last).as_secs_f64();
        self.last = now;
        self.tokens = (self.tokens + dt * DOWNLINK_MAX_PPS).min(DOWNLINK_BURST) - 1.0;
        if self.tokens >= 0.0 {
            Duration::ZERO
        } else {
            Duration::from_secs_f64(-self.tokens / DOWNLINK_MAX_PPS)
        }
    }
}

fn marker_id(p: &Packet) -> Option<u32> {
    if p.get_port() != 15 || p.get_channel() != 0 {
        return None;
    }
    let d = p.get_data();
    let rest = d.strip_prefix(&MARKER_TAG[..])?;
    Some(u32::from_le_bytes(rest.try_into().ok()?))
}

/// What a power command does to the firmware's power (`None`: no change).
fn power_after(cmd: &[u8]) -> Option<bool> {
    match cmd {
        [0x01, ..] | [0x02, ..] | [0xF0, 0x00, ..] => Some(false),
        [0x03, ..] | [0xF0, 0x01, ..] => Some(true),
        _ => None,
    }
}

async fn serve_one(socket: UdpSocket, drone: VirtualHandle) {
    let mut buf = [0u8; 1500];
    let mut route = ReplyRoute::default();
    let mut powered = true;
    let mut cut_check = tokio::time::interval(CUT_POLL);
    let mut pacer = Pacer::new(Instant::now());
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
                    [0xFF, 0xFE, cmd @ ..] if n <= MAX_PACKET_BYTES => {
                        if let Some(on) = power_after(cmd) {
                            powered = on;
                        }
                        let _ = socket.send_to(data, from).await;
                    }
                    [0xF3] | [0xF4] => {}
                    _ if n > MAX_PACKET_BYTES => {}
                    _ if !powered => {}
                    _ => {
                        let Some(p) = packet_from_wire(data) else { continue };
                        if let Some(marker) = route.on_uplink(from, Instant::now())
                            && !drone.send(marker)
                        {
                            return;
                        }
                        if !drone.send(p) {
                            return;
                        }
                    }
                }
            }
            p = drone.recv() => {
                let Some(p) = p else { return };
                if let Some(to) = route.on_downlink(&p, Instant::now())
                    && powered
                {
                    let wait = pacer.take(Instant::now());
                    if !wait.is_zero() {
                        // Uplink datagrams wait in the (enlarged) socket buffer meanwhile.
                        tokio::time::sleep(wait).await;
                    }
                    let _ = socket.send_to(&packet_to_wire(&p), to).await;
                }
            }
            _ = cut_check.tick() => {
                route.expire(Instant::now());
                // A cut link: close the socket (dropped on return).
                if drone.link_stats().link_cut || !drone.is_running() {
                    return;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn replies_follow_the_request_that_caused_them() {
        let t0 = Instant::now();
        let mut r = ReplyRoute::default();
        let reply = Packet::new(15, 0, vec![1, 2, 3]);
        // First client: no marker needed.
        assert!(r.on_uplink(addr(1), t0).is_none());
        assert!(r.on_uplink(addr(1), t0).is_none());
        // A second client: a marker goes to the drone first; what the drone sends before
        // the marker's echo still goes to the first client.
        let marker = r.on_uplink(addr(2), t0).expect("marker");
        assert_eq!(r.on_downlink(&reply, t0), Some(addr(1)));
        assert_eq!(r.on_downlink(&marker, t0), None, "the marker is swallowed");
        assert_eq!(r.on_downlink(&reply, t0), Some(addr(2)));
        // Back and forth twice before either marker returns.
        let m3 = r.on_uplink(addr(1), t0).expect("marker");
        let m4 = r.on_uplink(addr(2), t0).expect("marker");
        assert_eq!(r.on_downlink(&reply, t0), Some(addr(2)));
        assert_eq!(r.on_downlink(&m3, t0), None);
        assert_eq!(r.on_downlink(&reply, t0), Some(addr(1)));
        assert_eq!(r.on_downlink(&m4, t0), None);
        assert_eq!(r.on_downlink(&reply, t0), Some(addr(2)));
    }

    #[test]
    fn a_lost_marker_switches_after_the_timeout() {
        let t0 = Instant::now();
        let mut r = ReplyRoute::default();
        r.on_uplink(addr(1), t0);
        let _lost = r.on_uplink(addr(2), t0).expect("marker");
        let reply = Packet::new(2, 1, vec![0, 0, 0]);
        assert_eq!(
            r.on_downlink(&reply, t0 + MARKER_TIMEOUT / 2),
            Some(addr(1))
        );
        assert_eq!(r.on_downlink(&reply, t0 + MARKER_TIMEOUT), Some(addr(2)));
        // A client echo that merely looks similar is not a marker.
        let echo = Packet::new(15, 0, b"cfswarm".to_vec());
        assert_eq!(r.on_downlink(&echo, t0 + MARKER_TIMEOUT), Some(addr(2)));
    }

    #[test]
    fn the_downlink_is_paced_after_a_burst() {
        let t0 = Instant::now();
        let mut p = Pacer::new(t0);
        for _ in 0..DOWNLINK_BURST as usize {
            assert!(p.take(t0).is_zero());
        }
        let wait = p.take(t0);
        assert!(
            (wait.as_secs_f64() - 1.0 / DOWNLINK_MAX_PPS).abs() < 1e-9,
            "{wait:?}"
        );
        // 1000 packets sent as soon as allowed take (1000 − burst) / rate.
        let mut q = Pacer::new(t0);
        let mut now = t0;
        for _ in 0..1000 {
            now += q.take(now);
        }
        let span = now.duration_since(t0).as_secs_f64();
        assert!(
            (span - (1000.0 - DOWNLINK_BURST) / DOWNLINK_MAX_PPS).abs() < 1e-3,
            "{span}"
        );
    }

    #[test]
    fn power_commands() {
        assert_eq!(power_after(&[0x02]), Some(false));
        assert_eq!(power_after(&[0x01]), Some(false));
        assert_eq!(power_after(&[0x03]), Some(true));
        assert_eq!(power_after(&[0xF0, 0x01]), Some(true));
        assert_eq!(power_after(&[0xF0, 0x00]), Some(false));
        assert_eq!(power_after(&[0xFF]), None);
        assert_eq!(power_after(&[]), None);
    }
}
