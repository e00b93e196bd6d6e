//! The async shell around a [`VirtualCrazyflie`]: [`spawn`] starts a tokio task that wakes
//! every 1 ms of tokio time (and at once when a host packet arrives), runs the firmware up to
//! the current time in fixed 1 ms ticks (catching up if woken late), and moves packets
//! through its link: a [`Transport`] that loses datagrams outright (a drone served over UDP by
//! `cfswarm sim`), or a [`RadioLink`] on a shared [`VirtualRadio`] (transactions, acks,
//! polling, ARQ: a `sim://` drone, [`spawn_on_radio`]). The [`VirtualHandle`] is the host's side:
//! send host → Crazyflie packets, receive Crazyflie → host packets, control faults, watch
//! the true state. Clone it freely; the task ends when every clone is dropped or on
//! [`VirtualHandle::shutdown`].
//!
//! Uses `tokio::time` only, so it runs on tokio's paused clock (virtual time) in tests.
//! Time: ns since the spawn (the drone's boot).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use crazyflie_lib::crazyflie_link::Packet;
use tokio::sync::{mpsc, watch};
use tokio::time::{Instant, MissedTickBehavior};

use super::config::FaultConfig;
use super::firmware::VirtualCrazyflie;
use super::radio::{RadioCounters, RadioLink, RadioPeer, VirtualRadio};
use super::transport::{Transport, TransportStats};
use super::{TruthState, VirtualParams, is_route_marker};

/// Host-side buffer of Crazyflie → host packets before they count as overflow.
const DOWNLINK_BUFFER: usize = 1024;
const TICK: Duration = Duration::from_millis(1);

/// Run-time commands to a virtual Crazyflie.
#[derive(Clone, Debug, PartialEq)]
pub enum SimControl {
    /// Replace the fault set (transport faults and battery sag).
    SetFaults(FaultConfig),
    /// Cut the link now: nothing passes either way afterwards.
    CutLink,
    /// A host link was opened (`true`) or closed: the radio polls only open links.
    LinkOpen(bool),
    /// Knock the drone over ([`VirtualCrazyflie::knock_over`]).
    KnockOver,
    /// Set it upright on the floor ([`VirtualCrazyflie::set_upright`]).
    SetUpright,
    /// End the task.
    Shutdown,
}

/// Link counters of one virtual Crazyflie (monotonic), for tests and the console.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    pub transport: TransportStats,
    /// Packets delivered by the radio that the host did not read in time (buffer full).
    pub downlink_overflow: u64,
    /// Packets the firmware's own TX queue dropped.
    pub firmware_tx_dropped: u64,
    pub link_cut: bool,
    /// Last time the radio acknowledged (link alive), ns since boot.
    pub last_ack_ns: u64,
    /// The radio's counters (`sim://` links on a [`VirtualRadio`]; `None` over UDP).
    pub radio: Option<RadioCounters>,
}

struct Inner {
    name: String,
    start: Instant,
    uplink: mpsc::UnboundedSender<Packet>,
    downlink: tokio::sync::Mutex<mpsc::Receiver<Packet>>,
    control: mpsc::UnboundedSender<SimControl>,
    truth: watch::Receiver<TruthState>,
    stats: Arc<Mutex<LinkStats>>,
    /// Which host connection currently owns the downlink (see [`VirtualHandle::attach`]).
    attached: watch::Sender<u64>,
}

/// The host's handle on a running virtual Crazyflie. See the module documentation.
#[derive(Clone)]
pub struct VirtualHandle {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for VirtualHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VirtualHandle")
            .field("name", &self.inner.name)
            .finish_non_exhaustive()
    }
}

/// Boot a virtual Crazyflie on the current tokio runtime, its link losing datagrams outright
/// under faults (as a UDP link does: `cfswarm sim`).
pub fn spawn(params: VirtualParams) -> VirtualHandle {
    spawn_link(params, None)
}

/// Boot a virtual Crazyflie reached through `radio` (a `sim://` link; see `sim::radio`).
pub fn spawn_on_radio(params: VirtualParams, radio: &VirtualRadio) -> VirtualHandle {
    spawn_link(params, Some(radio.clone()))
}

fn spawn_link(params: VirtualParams, radio: Option<VirtualRadio>) -> VirtualHandle {
    let (up_tx, up_rx) = mpsc::unbounded_channel();
    let (down_tx, down_rx) = mpsc::channel(DOWNLINK_BUFFER);
    let (ctl_tx, ctl_rx) = mpsc::unbounded_channel();
    let transport = Transport::new(params.faults.clone(), params.sim.seed, &params.name);
    let radio =
        radio.map(|r| RadioLink::new(r, params.sim.radio.clone(), params.sim.seed, &params.name));
    let name = params.name.clone();
    let cf = VirtualCrazyflie::new(params);
    let (truth_tx, truth_rx) = watch::channel(cf.truth());
    let stats = Arc::new(Mutex::new(LinkStats::default()));
    let start = Instant::now();
    let task = Task {
        cf,
        transport,
        radio,
        start,
        up_rx,
        down_tx,
        ctl_rx,
        truth_tx,
        stats: stats.clone(),
        overflow: 0,
        held: Default::default(),
    };
    tokio::spawn(task.run());
    VirtualHandle {
        inner: Arc::new(Inner {
            name,
            start,
            uplink: up_tx,
            downlink: tokio::sync::Mutex::new(down_rx),
            control: ctl_tx,
            truth: truth_rx,
            stats,
            attached: watch::channel(0).0,
        }),
    }
}

impl VirtualHandle {
    pub fn name(&self) -> &str {
        &self.inner.name
    }

    /// The tokio instant of the drone's boot (time 0 of its clock).
    pub fn boot_instant(&self) -> Instant {
        self.inner.start
    }

    /// Send a host → Crazyflie packet. `false` if the virtual Crazyflie has shut down.
    pub fn send(&self, packet: Packet) -> bool {
        self.inner.uplink.send(packet).is_ok()
    }

    /// Receive the next Crazyflie → host packet; `None` once the drone has shut down.
    /// Cancel-safe (a dropped call loses no packet).
    pub async fn recv(&self) -> Option<Packet> {
        self.inner.downlink.lock().await.recv().await
    }

    /// Make a new host connection the owner of the downlink and return its ticket. A
    /// connection that was attached before stops receiving at once ([`Self::recv_attached`]
    /// returns `None` for it), so a dropped connection whose tasks are still winding down
    /// cannot swallow the replies meant for its successor — as a real drone talks to whoever
    /// holds the radio link now.
    pub fn attach(&self) -> u64 {
        let mut ticket = 0;
        self.inner.attached.send_modify(|t| {
            *t += 1;
            ticket = *t;
        });
        let _ = self.inner.control.send(SimControl::LinkOpen(true));
        ticket
    }

    /// The connection holding `ticket` has closed: if it is still the latest, the drone's
    /// radio link closes (it is no longer polled).
    pub fn detach(&self, ticket: u64) {
        if *self.inner.attached.borrow() == ticket {
            let _ = self.inner.control.send(SimControl::LinkOpen(false));
        }
    }

    /// Receive the next Crazyflie → host packet for the connection holding `ticket`;
    /// `None` once another connection has attached or the drone has shut down. Cancel-safe.
    pub async fn recv_attached(&self, ticket: u64) -> Option<Packet> {
        let mut owner = self.inner.attached.subscribe();
        if *owner.borrow_and_update() != ticket {
            return None;
        }
        let mut rx = tokio::select! {
            biased;
            _ = owner.wait_for(|t| *t != ticket) => return None,
            rx = self.inner.downlink.lock() => rx,
        };
        tokio::select! {
            biased;
            _ = owner.wait_for(|t| *t != ticket) => None,
            pk = rx.recv() => pk,
        }
    }

    /// A received packet if one is waiting (never waits).
    pub fn try_recv(&self) -> Option<Packet> {
        self.inner.downlink.try_lock().ok()?.try_recv().ok()
    }

    /// Replace the faults (transport and battery sag) from now on.
    pub fn set_faults(&self, faults: FaultConfig) {
        let _ = self.inner.control.send(SimControl::SetFaults(faults));
    }

    /// Cut the link now, for good.
    pub fn cut_link(&self) {
        let _ = self.inner.control.send(SimControl::CutLink);
    }

    /// Knock the drone down: it lies on its back on the floor below where it is.
    pub fn knock_over(&self) {
        let _ = self.inner.control.send(SimControl::KnockOver);
    }

    /// Pick the drone up and set it upright on the floor.
    pub fn set_upright(&self) {
        let _ = self.inner.control.send(SimControl::SetUpright);
    }

    /// End the virtual Crazyflie's task.
    pub fn shutdown(&self) {
        let _ = self.inner.control.send(SimControl::Shutdown);
    }

    /// Whether the task is still running.
    pub fn is_running(&self) -> bool {
        !self.inner.control.is_closed()
    }

    /// A watch of the true state, updated every millisecond of simulated time.
    pub fn truth(&self) -> watch::Receiver<TruthState> {
        self.inner.truth.clone()
    }

    /// The latest true state.
    pub fn truth_now(&self) -> TruthState {
        self.inner.truth.borrow().clone()
    }

    pub fn link_stats(&self) -> LinkStats {
        self.inner.stats.lock().map(|s| *s).unwrap_or_default()
    }

    /// Time since the virtual radio last acknowledged (the link is alive while this stays
    /// small; after a cut it grows without bound).
    pub fn since_last_ack(&self) -> Duration {
        let boot = self.inner.start;
        let ack = boot + Duration::from_nanos(self.link_stats().last_ack_ns);
        Instant::now().saturating_duration_since(ack)
    }
}

struct Task {
    cf: VirtualCrazyflie,
    transport: Transport,
    /// `Some` for a `sim://` drone: the radio model replaces the datagram transport.
    radio: Option<RadioLink>,
    start: Instant,
    up_rx: mpsc::UnboundedReceiver<Packet>,
    down_tx: mpsc::Sender<Packet>,
    ctl_rx: mpsc::UnboundedReceiver<SimControl>,
    truth_tx: watch::Sender<TruthState>,
    stats: Arc<Mutex<LinkStats>>,
    overflow: u64,
    /// Route markers waiting for room in the host buffer ([`Task::send_to_host`]).
    held: std::collections::VecDeque<Packet>,
}

impl Task {
    fn now_ns(&self) -> u64 {
        Instant::now()
            .saturating_duration_since(self.start)
            .as_nanos() as u64
    }

    async fn run(mut self) {
        let mut interval = tokio::time::interval_at(self.start, TICK);
        interval.set_missed_tick_behavior(MissedTickBehavior::Skip);
        loop {
            tokio::select! {
                biased;
                ctl = self.ctl_rx.recv() => match ctl {
                    None | Some(SimControl::Shutdown) => break,
                    Some(SimControl::SetFaults(f)) => {
                        self.cf.set_battery_sag_ohm(f.battery_sag_ohm);
                        self.transport.set_faults(f);
                    }
                    Some(SimControl::CutLink) => self.transport.cut(),
                    Some(SimControl::KnockOver) => self.cf.knock_over(),
                    Some(SimControl::SetUpright) => self.cf.set_upright(),
                    Some(SimControl::LinkOpen(open)) => {
                        let now = self.now_ns();
                        if let Some(r) = &mut self.radio {
                            r.set_open(now, open);
                        }
                    }
                },
                pk = self.up_rx.recv() => match pk {
                    None => break,
                    Some(pk) => {
                        let now = self.now_ns();
                        self.host_packet(now, pk);
                    }
                },
                _ = interval.tick() => {}
            }
            self.step();
        }
    }

    fn host_packet(&mut self, now: u64, pk: Packet) {
        match &mut self.radio {
            Some(r) => {
                let faults = self.transport.faults().clone();
                r.host_send(now, pk, &faults);
            }
            None => self.transport.push_uplink(now, pk),
        }
    }

    /// Move everything due: uplink into the firmware, firmware time to now, downlink out.
    fn step(&mut self) {
        if self.radio.is_some() {
            return self.step_radio();
        }
        let now = self.now_ns();
        while let Ok(pk) = self.up_rx.try_recv() {
            self.transport.push_uplink(now, pk);
        }
        while let Some((at, pk)) = self.transport.pop_uplink(now) {
            self.cf.handle_uplink(at, &pk);
            self.forward_downlink(at);
        }
        self.cf.advance_to(now);
        self.forward_downlink(now);
        self.flush_held();
        while let Some(pk) = self.transport.pop_downlink(now) {
            self.send_to_host(pk);
        }
        let cut = self.transport.is_cut(now);
        let acked = self.transport.radio_ack(now);
        if let Ok(mut s) = self.stats.lock() {
            s.transport = self.transport.stats;
            s.downlink_overflow = self.overflow;
            s.firmware_tx_dropped = self.cf.dropped_downlink();
            s.link_cut = cut;
            if acked {
                s.last_ack_ns = now;
            }
        }
        let mut truth = self.cf.truth();
        truth.link_up = !cut;
        self.truth_tx.send_replace(truth);
    }

    /// [`Self::step`] of a `sim://` drone: the radio's transactions due by now, in order.
    fn step_radio(&mut self) {
        let now = self.now_ns();
        while let Ok(pk) = self.up_rx.try_recv() {
            self.host_packet(now, pk);
        }
        let faults = self.transport.faults().clone();
        let Some(radio) = self.radio.as_mut() else {
            return;
        };
        let transport = &mut self.transport;
        let mut peer = Peer(&mut self.cf);
        radio.run_until(now, &faults, &mut peer, |t| transport.is_cut(t));
        self.cf.advance_to(now);
        while let Some(pk) = radio.host_recv(now) {
            if self.down_tx.try_send(pk).is_err() {
                self.overflow += 1;
            }
        }
        let cut = self.transport.is_cut(now);
        if let Ok(mut s) = self.stats.lock() {
            s.downlink_overflow = self.overflow;
            s.firmware_tx_dropped = self.cf.dropped_downlink();
            s.link_cut = cut;
            s.last_ack_ns = radio.last_ack_ns;
            s.radio = Some(radio.counters);
        }
        let mut truth = self.cf.truth();
        truth.link_up = !cut;
        self.truth_tx.send_replace(truth);
    }

    /// Hand a Crazyflie → host packet to the host buffer. A full buffer drops it (counted as
    /// overflow) unless it is a `cfswarm sim` route marker: that one waits in `held` and goes
    /// first once there is room, and until then everything after it is dropped, so the
    /// marker keeps its place among the replies (`link::server` switches the reply route
    /// exactly there).
    fn send_to_host(&mut self, pk: Packet) {
        use mpsc::error::TrySendError;
        self.flush_held();
        let pk = if self.held.is_empty() {
            match self.down_tx.try_send(pk) {
                Ok(()) | Err(TrySendError::Closed(_)) => return,
                Err(TrySendError::Full(pk)) => pk,
            }
        } else {
            pk
        };
        if is_route_marker(&pk) {
            self.held.push_back(pk);
        } else {
            self.overflow += 1;
        }
    }

    /// Send the held route markers, in order, as far as the host buffer has room.
    fn flush_held(&mut self) {
        while let Some(pk) = self.held.pop_front() {
            match self.down_tx.try_send(pk) {
                Ok(()) => {}
                Err(mpsc::error::TrySendError::Full(pk)) => {
                    self.held.push_front(pk);
                    return;
                }
                Err(mpsc::error::TrySendError::Closed(_)) => self.held.clear(),
            }
        }
    }

    fn forward_downlink(&mut self, at_ns: u64) {
        while let Some(pk) = self.cf.pop_downlink() {
            self.transport.push_downlink(at_ns, pk);
        }
    }
}

/// The firmware as the radio sees it.
struct Peer<'a>(&'a mut VirtualCrazyflie);

impl RadioPeer for Peer<'_> {
    fn deliver(&mut self, t_ns: u64, pk: &Packet) {
        self.0.handle_uplink(t_ns, pk);
    }
    fn next_downlink(&mut self) -> Option<Packet> {
        self.0.pop_downlink()
    }
}
