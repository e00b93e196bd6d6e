//! The virtual radio between host and Crazyflie, with faults applied at this boundary:
//! packet loss per direction, added latency plus jitter (order within a direction is kept,
//! as the radio never reorders), and a link cut (at a configured time or on demand) after
//! which nothing passes either way and no link-level acknowledgements come back.
//!
//! Pure: time is nanoseconds since boot; the random stream is seeded per drone.

use std::collections::VecDeque;

use crazyflie_lib::crazyflie_link::Packet;

use super::config::FaultConfig;
use super::rng::SimRng;
use super::server::is_route_marker;

/// Packet counters of one link (monotonic).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TransportStats {
    pub uplink_sent: u64,
    pub uplink_lost: u64,
    pub uplink_delivered: u64,
    pub downlink_sent: u64,
    pub downlink_lost: u64,
    pub downlink_delivered: u64,
}

/// One direction's in-flight packets.
#[derive(Debug, Default)]
struct Lane {
    queue: VecDeque<(u64, Packet)>,
    last_due_ns: u64,
}

/// The link of one virtual Crazyflie.
#[derive(Debug)]
pub struct Transport {
    faults: FaultConfig,
    rng: SimRng,
    ack_rng: SimRng,
    cut: bool,
    up: Lane,
    down: Lane,
    pub stats: TransportStats,
}

impl Transport {
    pub fn new(faults: FaultConfig, seed: u64, name: &str) -> Self {
        Self {
            faults,
            rng: SimRng::new(seed, name, "link"),
            ack_rng: SimRng::new(seed, name, "acks"),
            cut: false,
            up: Lane::default(),
            down: Lane::default(),
            stats: TransportStats::default(),
        }
    }

    pub fn faults(&self) -> &FaultConfig {
        &self.faults
    }

    /// Replace the fault set (a pending cut time is replaced too; a cut link stays cut).
    pub fn set_faults(&mut self, faults: FaultConfig) {
        self.faults = faults;
    }

    /// Cut the link now, for good.
    pub fn cut(&mut self) {
        self.cut = true;
        self.up.queue.clear();
        self.down.queue.clear();
    }

    /// Whether the link is cut at `now_ns` (applies a due `cut_at_s`).
    pub fn is_cut(&mut self, now_ns: u64) -> bool {
        if !self.cut
            && let Some(t) = self.faults.cut_at_s
            && now_ns as f64 >= t * 1e9
        {
            self.cut();
        }
        self.cut
    }

    /// One radio poll at `now_ns` (the host's radio transmits continuously, null packets when
    /// idle): acknowledged unless the link is cut or the poll is lost (uplink loss rate).
    pub fn radio_ack(&mut self, now_ns: u64) -> bool {
        !self.is_cut(now_ns) && !self.ack_rng.chance(self.faults.uplink_loss)
    }

    fn delay_ns(&mut self) -> u64 {
        let f = &self.faults;
        if f.latency_ms == 0.0 && f.jitter_ms == 0.0 {
            return 0;
        }
        let jitter = if f.jitter_ms > 0.0 {
            self.rng.uniform() * f.jitter_ms
        } else {
            0.0
        };
        ((f.latency_ms + jitter) * 1e6) as u64
    }

    fn push(&mut self, now_ns: u64, pk: Packet, uplink: bool) {
        let loss = if uplink {
            self.faults.uplink_loss
        } else {
            self.faults.downlink_loss
        };
        // A route marker of `cfswarm sim` is not a datagram: never lost (`is_route_marker`).
        if self.is_cut(now_ns) || (!is_route_marker(&pk) && self.rng.chance(loss)) {
            if uplink {
                self.stats.uplink_lost += 1;
            } else {
                self.stats.downlink_lost += 1;
            }
            return;
        }
        let delay = self.delay_ns();
        let lane = if uplink { &mut self.up } else { &mut self.down };
        let due = (now_ns + delay).max(lane.last_due_ns);
        lane.last_due_ns = due;
        lane.queue.push_back((due, pk));
    }

    /// A host → Crazyflie packet enters the radio at `now_ns`.
    pub fn push_uplink(&mut self, now_ns: u64, pk: Packet) {
        self.stats.uplink_sent += 1;
        self.push(now_ns, pk, true);
    }

    /// A Crazyflie → host packet enters the radio at `now_ns`.
    pub fn push_downlink(&mut self, now_ns: u64, pk: Packet) {
        self.stats.downlink_sent += 1;
        self.push(now_ns, pk, false);
    }

    /// The next uplink packet due by `now_ns`, with its arrival time.
    pub fn pop_uplink(&mut self, now_ns: u64) -> Option<(u64, Packet)> {
        let due = self.up.queue.front().is_some_and(|(t, _)| *t <= now_ns);
        let item = if due { self.up.queue.pop_front() } else { None };
        if item.is_some() {
            self.stats.uplink_delivered += 1;
        }
        item
    }

    /// The next downlink packet due by `now_ns`.
    pub fn pop_downlink(&mut self, now_ns: u64) -> Option<Packet> {
        let due = self.down.queue.front().is_some_and(|(t, _)| *t <= now_ns);
        let item = if due {
            self.down.queue.pop_front()
        } else {
            None
        };
        item.map(|(_, pk)| {
            self.stats.downlink_delivered += 1;
            pk
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pk(n: u8) -> Packet {
        Packet::new(15, 0, vec![n])
    }

    #[test]
    fn latency_and_jitter_keep_order() {
        let faults = FaultConfig {
            latency_ms: 20.0,
            jitter_ms: 10.0,
            ..FaultConfig::default()
        };
        let mut t = Transport::new(faults, 1, "cf");
        for i in 0..50u8 {
            t.push_downlink(i as u64 * 1_000_000, pk(i));
        }
        assert!(t.pop_downlink(19_999_999).is_none());
        let mut got = Vec::new();
        for ms in 0..200u64 {
            while let Some(p) = t.pop_downlink(ms * 1_000_000) {
                got.push((ms, p.get_data()[0]));
            }
        }
        assert_eq!(got.len(), 50);
        assert!(got.windows(2).all(|w| w[0].1 < w[1].1), "in order");
        for (ms, i) in got {
            let sent = i as u64;
            assert!(ms >= sent + 20 && ms <= sent + 31 + 10, "{ms} vs {sent}");
        }
    }

    #[test]
    fn route_markers_are_never_lost() {
        let faults = FaultConfig {
            uplink_loss: 1.0,
            downlink_loss: 1.0,
            ..FaultConfig::default()
        };
        let mut t = Transport::new(faults, 3, "cf");
        let mut data = crate::sim::ROUTE_MARKER_TAG.to_vec();
        data.extend(7u32.to_le_bytes());
        let marker = Packet::new(15, 0, data);
        t.push_uplink(0, pk(1));
        t.push_uplink(0, marker.clone());
        t.push_downlink(0, marker);
        t.push_downlink(0, pk(2));
        let up = t.pop_uplink(0).map(|(_, p)| p).expect("marker up");
        assert!(crate::sim::is_route_marker(&up));
        assert!(t.pop_uplink(0).is_none());
        let down = t.pop_downlink(0).expect("marker down");
        assert!(crate::sim::is_route_marker(&down));
        assert!(t.pop_downlink(0).is_none());
        assert_eq!((t.stats.uplink_lost, t.stats.downlink_lost), (1, 1));
    }

    #[test]
    fn loss_is_close_to_the_configured_rate_and_cut_stops_everything() {
        let faults = FaultConfig {
            uplink_loss: 0.25,
            cut_at_s: Some(1.0),
            ..FaultConfig::default()
        };
        let mut t = Transport::new(faults, 9, "cf");
        for i in 0..4000u64 {
            t.push_uplink(i * 100_000, pk(0));
        }
        let lost = t.stats.uplink_lost as f64 / 4000.0;
        assert!((lost - 0.25).abs() < 0.03, "lost {lost}");
        assert!(!t.is_cut(999_999_999));
        assert!(t.is_cut(1_000_000_000));
        assert!(!t.radio_ack(1_000_000_000));
        t.push_downlink(1_000_000_001, pk(1));
        assert!(t.pop_downlink(u64::MAX).is_none());
    }
}
