//! An ADMM agent's side of the network: its inbox, a sender to every other agent, and the
//! messages that arrived early. It knows nothing about the algorithm: it sends, and it
//! collects one message of a given iteration and phase from each listed neighbour, keeping
//! anything else for later and dropping what belongs to an older MPC call.

use std::sync::mpsc::{Receiver, Sender};

use super::messages::{CallSetup, Envelope, PeerBody, PeerMsg};

/// A neighbour silent for this long is treated as stopped (it crashed or left the range).
const PEER_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);

/// What the agent's thread is told to do next.
pub(crate) enum Control {
    Start(CallSetup),
    Stop,
}

/// Which exchange of an iteration a message belongs to.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Phase {
    /// Before iteration 1 (guarded): intents.
    Intents,
    /// Communication I: positions.
    Positions,
    /// Communication II: proposals and multipliers.
    Proposals,
}

/// What one collection round produced.
pub(crate) struct Gathered {
    /// One message body per neighbour that answered.
    pub messages: Vec<(usize, PeerBody)>,
    /// Neighbours that announced they stopped (or went silent): their last messages stand.
    pub stopped: Vec<usize>,
}

pub(crate) struct Mailbox {
    id: usize,
    call: u64,
    inbox: Receiver<Envelope>,
    outbox: Vec<Sender<Envelope>>,
    pending: Vec<PeerMsg>,
}

impl Mailbox {
    pub(crate) fn new(id: usize, inbox: Receiver<Envelope>, outbox: Vec<Sender<Envelope>>) -> Self {
        Self {
            id,
            call: 0,
            inbox,
            outbox,
            pending: Vec::new(),
        }
    }

    /// Waits for the next call (keeping neighbours' messages for it) or for shutdown.
    pub(crate) fn next_control(&mut self) -> Control {
        loop {
            match self.inbox.recv() {
                Ok(Envelope::Start(setup)) => {
                    self.call = setup.call;
                    let call = self.call;
                    self.pending.retain(|m| m.call >= call);
                    return Control::Start(setup);
                }
                Ok(Envelope::Peer(msg)) => {
                    if msg.call > self.call {
                        self.pending.push(msg);
                    }
                }
                Ok(Envelope::Shutdown) | Err(_) => return Control::Stop,
            }
        }
    }

    /// Sends `body` to agent `to` for iteration `iteration` of the current call.
    pub(crate) fn send(&self, to: usize, iteration: u32, body: PeerBody) {
        if let Some(tx) = self.outbox.get(to) {
            // A closed inbox means that agent is gone; the network notices when it collects.
            let _ = tx.send(Envelope::Peer(PeerMsg {
                from: self.id,
                call: self.call,
                iteration,
                body,
            }));
        }
    }

    /// Collects the `phase` message of iteration `t` from each of `from`; a `Final` (or
    /// silence for [`PEER_TIMEOUT`]) counts as that neighbour having stopped.
    pub(crate) fn gather(&mut self, from: &[usize], t: u32, phase: Phase) -> Gathered {
        let mut waiting = from.to_vec();
        let mut out = Gathered {
            messages: Vec::with_capacity(from.len()),
            stopped: Vec::new(),
        };
        let call = self.call;
        let wanted = |m: &PeerMsg, waiting: &[usize]| {
            m.call == call
                && waiting.contains(&m.from)
                && match m.body {
                    PeerBody::Final => true,
                    PeerBody::Intent(_) => phase == Phase::Intents && m.iteration == t,
                    PeerBody::Positions { .. } => phase == Phase::Positions && m.iteration == t,
                    PeerBody::Proposal { .. } => phase == Phase::Proposals && m.iteration == t,
                }
        };
        let mut idx = 0;
        while idx < self.pending.len() {
            if wanted(&self.pending[idx], &waiting) {
                let m = self.pending.remove(idx);
                accept(m, &mut waiting, &mut out);
            } else {
                idx += 1;
            }
        }
        while !waiting.is_empty() {
            match self.inbox.recv_timeout(PEER_TIMEOUT) {
                Ok(Envelope::Peer(m)) if m.call >= call => {
                    if wanted(&m, &waiting) {
                        accept(m, &mut waiting, &mut out);
                    } else {
                        self.pending.push(m);
                    }
                }
                Ok(Envelope::Peer(_)) => {}
                // The network never starts a call while one is running; a shutdown, a closed
                // inbox or a silent neighbour ends the wait (its last messages stand).
                Ok(Envelope::Start(_)) | Ok(Envelope::Shutdown) | Err(_) => {
                    out.stopped.append(&mut waiting);
                }
            }
        }
        out
    }
}

fn accept(m: PeerMsg, waiting: &mut Vec<usize>, out: &mut Gathered) {
    waiting.retain(|&j| j != m.from);
    match m.body {
        PeerBody::Final => out.stopped.push(m.from),
        body => out.messages.push((m.from, body)),
    }
}
