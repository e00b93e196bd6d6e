//! What travels between ADMM agents and between the network front-end and the agents. Only
//! plain data (positions in m, multipliers, flags), so the same exchange could run over a
//! radio or UDP link between machines. Every message carries the MPC call it belongs to;
//! messages of older calls are dropped on arrival.

use nalgebra::DVector;

use super::super::corridor::{AgentStatus, CorridorMessage};
use super::super::horizon::Trajectory;

/// Positions or multipliers for steps k = 1..N, m.
pub(crate) type Path = Vec<[f64; 2]>;

/// What an agent's inbox receives.
pub(crate) enum Envelope {
    /// Start an MPC call.
    Start(CallSetup),
    /// A message from a neighbouring agent.
    Peer(PeerMsg),
    /// Leave the agent loop.
    Shutdown,
}

/// What an agent needs to know about a call: its own start and reference state, who its
/// neighbours are (set by the radio range (5.4)), Δ and the call's time budget.
pub(crate) struct CallSetup {
    pub call: u64,
    pub s0: DVector<f64>,
    pub reference: DVector<f64>,
    /// The agent's target position (announced to neighbours), m.
    pub target_m: [f64; 2],
    /// Neighbour ids, ascending.
    pub neighbours: Vec<usize>,
    pub delta_m: f64,
    /// Fixed obstacles every agent keeps Δ + their radius from.
    pub obstacles: Vec<crate::plan::PlanObstacle>,
    /// How long the agents may iterate, s, from `started` (when the network sent the call).
    pub budget_s: f64,
    pub started: std::time::Instant,
    /// Forget the previous call (no warm start).
    pub cold: bool,
}

/// One agent-to-agent message.
pub(crate) struct PeerMsg {
    pub from: usize,
    pub call: u64,
    /// 1-based ADMM iteration it belongs to.
    pub iteration: u32,
    pub body: PeerBody,
}

pub(crate) enum PeerBody {
    /// Before iteration 1, with the corridor guard: the sender's intent (its committed plan
    /// shifted one period, positions k = 0..N) and target, for the planes of its neighbours.
    Intent(CorridorMessage),
    /// Communication I: the sender's predicted positions p_j, where it starts from and its
    /// target (for the pair's linearisation).
    Positions {
        p: Path,
        start_m: [f64; 2],
        target_m: [f64; 2],
    },
    /// Communication II: the sender's proposal for the receiver w_{j→i} with its multiplier
    /// λ_{j→i}, and the sender's local residuals (for the stop criterion).
    Proposal {
        lambda: Path,
        w: Path,
        /// Sender's own residuals are within tolerance.
        converged: bool,
    },
    /// The sender has stopped for this call; its last messages stand.
    Final,
}

/// Local residuals of one iteration, largest entry (∞-norm): primal max |p − w| over the
/// agent's own and proposed copies, m; dual ρ·max |w − w_prev|.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct LocalResidual {
    pub primal_m: f64,
    pub dual: f64,
}

/// Why an agent stopped iterating.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum StopReason {
    /// Own and neighbours' residuals within tolerance.
    Converged,
    /// Iteration cap.
    Cap,
    /// Another iteration would not fit the time budget.
    Budget,
    /// No neighbours: the agent's own problem was solved exactly.
    Alone,
    /// A prediction QP had no solution.
    PredictionFailed { infeasible: bool },
    /// Guarded: a prediction QP had no solution; the agent flies the call's last prediction
    /// or its intent (the corridor's fallback).
    Fallback,
}

/// What an agent returns to the front-end after a call.
pub(crate) struct AgentReport {
    pub agent: usize,
    pub call: u64,
    /// The last prediction (empty if it failed).
    pub trajectory: Option<Trajectory>,
    pub iterations: u32,
    pub stop: StopReason,
    /// The agent's own safety check: the closest its plan comes to any neighbour's last
    /// predicted positions (what the neighbour sent), m; +∞ without neighbours.
    pub closest_m: f64,
    /// That neighbour and step (1-based).
    pub closest_to: Option<(usize, usize)>,
    /// Per iteration, 1-based order.
    pub residuals: Vec<LocalResidual>,
    pub prediction_s: f64,
    pub coordination_s: f64,
    pub compute_s: f64,
    pub waiting_s: f64,
    /// Guarded: how the flown plan met the agent's corridor.
    pub guard: Option<AgentStatus>,
}
