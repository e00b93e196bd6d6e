//! What corridor agents send each other: one [`CorridorMessage`] per agent per period, plain
//! serialisable data (positions in m, world frame), so that the same exchange can go over a
//! radio or a network link (Zenoh, UDP) between machines.

use serde::{Deserialize, Serialize};

/// An agent's intent for one planning period, broadcast to every agent in range.
///
/// The intent is the plan the sender falls back to if its own solve fails this period: its
/// previous plan shifted one step (its last input repeated at the end), or at its first
/// period the free response from its start state (zero input: braking to rest). Receivers
/// and the sender build the pair's separating half-planes from the same two intents, which
/// is what makes the planes agree without any further exchange.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CorridorMessage {
    /// Sender's agent index.
    pub from: usize,
    /// Planning period the intent belongs to (receivers drop older ones).
    pub period: u64,
    /// Intended positions p̄(k), k = 0..=N (k steps of T after the period's planning start),
    /// m, world frame.
    pub intent_m: Vec<[f64; 2]>,
    /// Where the sender is going, m (decides whether a pair must pass each other).
    pub target_m: [f64; 2],
}
