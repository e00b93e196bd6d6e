//! The virtual Crazyradio: what a `sim://` link looks like on the air.
//!
//! A Crazyradio is a half-duplex PTX (Nordic Enhanced ShockBurst): every exchange is one
//! *transaction* — the dongle sends one uplink packet (a CRTP packet, or a 1-byte null packet
//! `0xFF` when the host has nothing to send) and waits for the acknowledgement, whose payload
//! carries at most one Crazyflie → host packet (Bitcraze, "Crazyradio 2.0 compatible USB
//! protocol": "the acknowledge can contain a payload which is the mean to receive data").
//! Downlink data therefore rides only on acks, and the host polls an idle link with null
//! packets. crazyflie-link (`crazyradio_connection.rs`, 0.5) polls without pause: its
//! "relax" branch after `EMPTY_PACKET_BEFORE_RELAX` empty acks does nothing, so every open
//! link takes transactions continuously.
//!
//! Several links on one dongle share it: each crazyflie-link connection thread has at most
//! one transaction outstanding on the `SharedCrazyradio`, which serves them in turn, so the
//! drones on one radio are served round-robin and one round takes the sum of their
//! transaction times ([`VirtualRadio`] keeps those times; each drone's next turn is one round
//! after its last).
//!
//! Loss and ARQ: the `crazyradio` crate sets ARC = 3 hardware retransmits (`set_arc(3)`,
//! `set_ard_bytes(32)`), so a transaction is up to four air attempts; `uplink_loss` loses an
//! attempt's uplink, `downlink_loss` its ack. A transaction whose four attempts all fail
//! comes back "no ack" and crazyflie-link sends the same packet again (`needs_resend`), until
//! it is acknowledged or no ack has come for the link timeout (1 s, crazyflie-link's default;
//! `crate::link::sim` ends the link then). Safelink's sequence bits make a resent packet
//! reach the firmware once and a re-sent ack payload reach the host once; here the packet
//! under transmission is handed to the firmware on its first successful attempt, and the ack
//! payload stays loaded until an ack gets through.
//!
//! Timing (defaults in [`super::config::RadioConfig`]): one transaction takes
//! `transaction_us` (1 ms: the USB round trip of one OUT + IN bulk transfer dominates; Bitcraze
//! quote about 400–500 packets/s for the legacy USB protocol — crazyflie-lib-python #467,
//! the Crazyradio USB protocol page — and 1270–1370 packets/s per radio for Crazyradio 2.0's
//! inline mode — crazyradio2-firmware #23, with a 3 ms ping for one Crazyflie and 8 ms for
//! three), plus `retry_us` per hardware retransmit (ARD sized for a 32-byte ack at 2 Mbit/s).
//! The faults' `latency_ms`/`jitter_ms` are host-side latency (USB, OS scheduling) added to
//! each direction outside the radio's airtime.
//!
//! Pure and deterministic: time is ns since the drone's boot, randomness from [`SimRng`].

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex};

use crazyflie_lib::crazyflie_link::Packet;

use super::config::{FaultConfig, RadioConfig};
use super::rng::SimRng;

/// Radio counters of one link (monotonic), as crazyflie-link counts them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RadioCounters {
    /// Transactions attempted (USB round trips: data, null and resends).
    pub sent: u64,
    /// Transactions acknowledged.
    pub acked: u64,
    /// Hardware retransmits over all acknowledged transactions.
    pub retries: u64,
    /// Data packets that got through uplink (acked).
    pub data_up: u64,
    /// Packets the host received in acks.
    pub data_down: u64,
    /// Transactions that found the link cut or lost every attempt.
    pub failed: u64,
    /// Airtime used, ns.
    pub airtime_ns: u64,
    /// Sum of (ack time − time the host queued the packet) over acknowledged data packets,
    /// ns (uplink latency through the radio, host latency excluded).
    pub uplink_wait_ns: u64,
}

impl RadioCounters {
    fn add(&mut self, o: &RadioCounters) {
        self.sent += o.sent;
        self.acked += o.acked;
        self.retries += o.retries;
        self.data_up += o.data_up;
        self.data_down += o.data_down;
        self.failed += o.failed;
        self.airtime_ns += o.airtime_ns;
        self.uplink_wait_ns += o.uplink_wait_ns;
    }
}

#[derive(Debug, Default)]
struct Member {
    /// A host link is open (crazyflie-link polls it).
    open: bool,
    /// Duration of its latest transaction, ns.
    last_ns: u64,
    counters: RadioCounters,
}

#[derive(Debug, Default)]
struct Shared {
    next_id: u64,
    members: BTreeMap<u64, Member>,
}

/// One virtual Crazyradio dongle shared by the drones on it. Clone freely (shared state).
#[derive(Clone, Debug, Default)]
pub struct VirtualRadio {
    shared: Arc<Mutex<Shared>>,
}

impl PartialEq for VirtualRadio {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.shared, &other.shared)
    }
}

impl VirtualRadio {
    pub fn new() -> Self {
        Self::default()
    }

    fn join(&self) -> u64 {
        let mut s = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        s.next_id += 1;
        let id = s.next_id;
        s.members.insert(id, Member::default());
        id
    }

    fn leave(&self, id: u64) {
        let mut s = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        s.members.remove(&id);
    }

    /// Record member `id`'s transaction and return the length of one round of the radio
    /// (every open link's latest transaction), ns.
    fn finish(&self, id: u64, duration_ns: u64, counters: &RadioCounters) -> u64 {
        let mut s = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(m) = s.members.get_mut(&id) {
            m.last_ns = duration_ns;
            m.counters = *counters;
        }
        s.members
            .values()
            .filter(|m| m.open)
            .map(|m| m.last_ns)
            .sum::<u64>()
            .max(duration_ns)
    }

    fn set_open(&self, id: u64, open: bool) {
        let mut s = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(m) = s.members.get_mut(&id) {
            m.open = open;
        }
    }

    /// Drones on this radio and how many have an open link.
    pub fn members(&self) -> (usize, usize) {
        let s = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        (
            s.members.len(),
            s.members.values().filter(|m| m.open).count(),
        )
    }

    /// The counters of every drone on this radio, summed.
    pub fn counters(&self) -> RadioCounters {
        let s = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        let mut c = RadioCounters::default();
        for m in s.members.values() {
            c.add(&m.counters);
        }
        c
    }
}

/// A queue of packets with due times (host-side latency); order is kept.
#[derive(Debug, Default)]
struct Lane {
    queue: VecDeque<(u64, u64, Packet)>,
    last_due_ns: u64,
}

impl Lane {
    fn push(&mut self, now_ns: u64, delay_ns: u64, pk: Packet) {
        let due = (now_ns + delay_ns).max(self.last_due_ns);
        self.last_due_ns = due;
        self.queue.push_back((due, now_ns, pk));
    }

    fn front_due(&self, t_ns: u64) -> Option<&(u64, u64, Packet)> {
        self.queue.front().filter(|(due, _, _)| *due <= t_ns)
    }

    fn pop_due(&mut self, t_ns: u64) -> Option<Packet> {
        self.front_due(t_ns)?;
        self.queue.pop_front().map(|(_, _, p)| p)
    }
}

/// The firmware side a transaction talks to.
pub trait RadioPeer {
    /// Run the firmware to `t_ns` and hand it a host → Crazyflie packet.
    fn deliver(&mut self, t_ns: u64, pk: &Packet);
    /// The next Crazyflie → host packet waiting in its TX queue.
    fn next_downlink(&mut self) -> Option<Packet>;
}

/// One drone's link on a [`VirtualRadio`].
#[derive(Debug)]
pub struct RadioLink {
    radio: VirtualRadio,
    id: u64,
    cfg: RadioConfig,
    rng: SimRng,
    jitter_rng: SimRng,
    /// Host → radio, after the host latency.
    up: Lane,
    /// Radio → host, after the host latency.
    down: Lane,
    /// The packet under transmission has reached the firmware (Safelink dedupe).
    delivered: bool,
    /// The ack payload the Crazyflie has loaded (kept until an ack gets through).
    ack_payload: Option<Packet>,
    next_slot_ns: u64,
    open: bool,
    pub counters: RadioCounters,
    /// Last acknowledged transaction, ns since boot.
    pub last_ack_ns: u64,
}

impl Drop for RadioLink {
    fn drop(&mut self) {
        self.radio.leave(self.id);
    }
}

impl RadioLink {
    pub fn new(radio: VirtualRadio, cfg: RadioConfig, seed: u64, name: &str) -> Self {
        let id = radio.join();
        Self {
            radio,
            id,
            cfg,
            rng: SimRng::new(seed, name, "radio"),
            jitter_rng: SimRng::new(seed, name, "radio-jitter"),
            up: Lane::default(),
            down: Lane::default(),
            delivered: false,
            ack_payload: None,
            next_slot_ns: 0,
            open: false,
            counters: RadioCounters::default(),
            last_ack_ns: 0,
        }
    }

    /// Whether a host link is open (the radio then polls this drone).
    pub fn set_open(&mut self, now_ns: u64, open: bool) {
        if open && !self.open {
            self.next_slot_ns = self.next_slot_ns.max(now_ns);
            // A fresh link is acknowledged from its opening on (crazyflie-link starts its
            // timeout clock when the link is opened).
            self.last_ack_ns = self.last_ack_ns.max(now_ns);
        }
        if !open {
            // Nothing on the air for a closed link: what the host queued is gone with it.
            self.up.queue.clear();
            self.delivered = false;
        }
        self.open = open;
        self.radio.set_open(self.id, open);
    }

    fn delay_ns(&mut self, f: &FaultConfig) -> u64 {
        let jitter = if f.jitter_ms > 0.0 {
            self.jitter_rng.uniform() * f.jitter_ms
        } else {
            0.0
        };
        ((f.latency_ms + jitter).max(0.0) * 1e6) as u64
    }

    /// The host hands the radio a packet at `now_ns`.
    pub fn host_send(&mut self, now_ns: u64, pk: Packet, faults: &FaultConfig) {
        let d = self.delay_ns(faults);
        self.up.push(now_ns, d, pk);
    }

    /// The next packet for the host due by `now_ns`.
    pub fn host_recv(&mut self, now_ns: u64) -> Option<Packet> {
        self.down.pop_due(now_ns)
    }

    /// Run every transaction of this link due by `now_ns`. `cut(t)` says whether the link is
    /// cut at `t` (then no attempt gets through).
    pub fn run_until(
        &mut self,
        now_ns: u64,
        faults: &FaultConfig,
        peer: &mut impl RadioPeer,
        mut cut: impl FnMut(u64) -> bool,
    ) {
        if !self.open {
            return;
        }
        while self.next_slot_ns <= now_ns {
            let t = self.next_slot_ns;
            let is_cut = cut(t);
            self.transaction(t, faults, peer, is_cut);
        }
    }

    fn transaction(&mut self, t: u64, f: &FaultConfig, peer: &mut impl RadioPeer, cut: bool) {
        let tx_ns = self.cfg.transaction_us as u64 * 1000;
        let retry_ns = self.cfg.retry_us as u64 * 1000;
        let max_retries = self.cfg.hardware_retries as u64;
        // The Crazyflie's radio has its ack payload loaded before the packet arrives: a reply
        // leaves on a later transaction than its request.
        if self.ack_payload.is_none() && !cut {
            self.ack_payload = peer.next_downlink();
        }
        let data = self
            .up
            .front_due(t)
            .map(|(_, queued, p)| (*queued, p.clone()));
        let mut acked_after = None;
        for attempt in 0..=max_retries {
            if cut || self.rng.chance(f.uplink_loss) {
                continue;
            }
            let at = t + attempt * retry_ns;
            if let Some((_, pk)) = &data
                && !self.delivered
            {
                peer.deliver(at, pk);
                self.delivered = true;
            }
            if !self.rng.chance(f.downlink_loss) {
                acked_after = Some(attempt);
                break;
            }
        }
        let duration = tx_ns + retry_ns * acked_after.unwrap_or(max_retries);
        let end = t + duration;
        self.counters.sent += 1;
        self.counters.airtime_ns += duration;
        match acked_after {
            Some(retries) => {
                self.counters.acked += 1;
                self.counters.retries += retries;
                self.last_ack_ns = end;
                if let Some((queued, _)) = data {
                    self.up.queue.pop_front();
                    self.delivered = false;
                    self.counters.data_up += 1;
                    self.counters.uplink_wait_ns += end.saturating_sub(queued);
                }
                if let Some(pk) = self.ack_payload.take() {
                    self.counters.data_down += 1;
                    let d = self.delay_ns(f);
                    self.down.push(end, d, pk);
                }
            }
            None => self.counters.failed += 1,
        }
        let round = self.radio.finish(self.id, duration, &self.counters);
        self.next_slot_ns = t + round;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default)]
    struct Echo {
        got: Vec<(u64, u8)>,
        queue: VecDeque<Packet>,
    }

    impl RadioPeer for Echo {
        fn deliver(&mut self, t_ns: u64, pk: &Packet) {
            self.got.push((t_ns, pk.get_data()[0]));
            self.queue.push_back(pk.clone());
        }
        fn next_downlink(&mut self) -> Option<Packet> {
            self.queue.pop_front()
        }
    }

    fn pk(n: u8) -> Packet {
        Packet::new(15, 0, vec![n])
    }

    fn link(radio: &VirtualRadio, name: &str) -> RadioLink {
        let mut l = RadioLink::new(radio.clone(), RadioConfig::default(), 3, name);
        l.set_open(0, true);
        l
    }

    #[test]
    fn one_link_gets_one_transaction_per_millisecond_and_echoes_in_order() {
        let radio = VirtualRadio::new();
        let mut l = link(&radio, "cf1");
        let mut peer = Echo::default();
        let clean = FaultConfig::default();
        for i in 0..50u8 {
            l.host_send(0, pk(i), &clean);
        }
        l.run_until(999_999_999, &clean, &mut peer, |_| false);
        // 1 s of continuous polling at 1 ms per transaction.
        assert_eq!(l.counters.sent, 1000);
        assert_eq!(l.counters.acked, 1000);
        assert_eq!(l.counters.data_up, 50);
        let mut back = Vec::new();
        while let Some(p) = l.host_recv(u64::MAX) {
            back.push(p.get_data()[0]);
        }
        assert_eq!(back, (0..50).collect::<Vec<u8>>());
        // The first packet is delivered in the first transaction, the 50th in the 50th.
        assert_eq!(peer.got[0].0, 0);
        assert_eq!(peer.got[49].0, 49_000_000);
    }

    #[test]
    fn drones_on_one_radio_share_its_transactions() {
        let radio = VirtualRadio::new();
        let mut links: Vec<RadioLink> = (0..10).map(|i| link(&radio, &format!("cf{i}"))).collect();
        let clean = FaultConfig::default();
        let mut peers: Vec<Echo> = (0..10).map(|_| Echo::default()).collect();
        // Step all links millisecond by millisecond, as their tasks do.
        for ms in 0..1000u64 {
            for (l, p) in links.iter_mut().zip(peers.iter_mut()) {
                l.run_until(ms * 1_000_000, &clean, p, |_| false);
            }
        }
        let total: u64 = links.iter().map(|l| l.counters.sent).sum();
        assert!((990..=1010).contains(&total), "radio total {total}/s");
        for l in &links {
            assert!((95..=105).contains(&l.counters.sent), "{}", l.counters.sent);
        }
        assert_eq!(radio.members(), (10, 10));
        assert_eq!(radio.counters().sent, total);
    }

    #[test]
    fn lost_attempts_are_resent_and_nothing_is_lost_or_duplicated() {
        let radio = VirtualRadio::new();
        let mut l = link(&radio, "cf1");
        let mut peer = Echo::default();
        let lossy = FaultConfig {
            uplink_loss: 0.5,
            downlink_loss: 0.5,
            ..FaultConfig::default()
        };
        for i in 0..200u8 {
            l.host_send(0, pk(i), &lossy);
        }
        l.run_until(2_000_000_000, &lossy, &mut peer, |_| false);
        let got: Vec<u8> = peer.got.iter().map(|g| g.1).collect();
        assert_eq!(got, (0..200).collect::<Vec<u8>>(), "each once, in order");
        let mut back = Vec::new();
        while let Some(p) = l.host_recv(u64::MAX) {
            back.push(p.get_data()[0]);
        }
        assert_eq!(back, (0..200).collect::<Vec<u8>>());
        let c = l.counters;
        // An attempt succeeds with (1 − 0.5)² = 0.25; four attempts fail with 0.75⁴ ≈ 0.32.
        let fail = c.failed as f64 / c.sent as f64;
        assert!((fail - 0.316).abs() < 0.05, "failed {fail}");
        assert!(c.retries as f64 / c.acked as f64 > 1.0);
        // Retries cost airtime: fewer transactions than the clean 2000 per 2 s.
        assert!(c.sent < 1500, "{}", c.sent);
    }

    #[test]
    fn a_cut_link_is_never_acknowledged() {
        let radio = VirtualRadio::new();
        let mut l = link(&radio, "cf1");
        let mut peer = Echo::default();
        let clean = FaultConfig::default();
        l.run_until(100_000_000, &clean, &mut peer, |t| t >= 50_000_000);
        assert!(l.last_ack_ns <= 50_000_000, "{}", l.last_ack_ns);
        assert!(l.counters.failed > 20);
    }

    #[test]
    fn host_latency_delays_without_holding_the_radio() {
        let radio = VirtualRadio::new();
        let mut l = link(&radio, "cf1");
        let mut peer = Echo::default();
        let slow = FaultConfig {
            latency_ms: 30.0,
            ..FaultConfig::default()
        };
        l.host_send(0, pk(7), &slow);
        l.run_until(100_000_000, &slow, &mut peer, |_| false);
        assert_eq!(peer.got[0].0, 30_000_000);
        assert!(l.host_recv(60_999_999).is_none());
        assert!(l.host_recv(62_000_000).is_some());
        assert_eq!(l.counters.sent, 101);
    }
}
