//! # Multi-agent MPC planner: centralised (6.26) and fully decentralised ADMM (Algorithm 1)
//!
//! Owns trajectory planning for a swarm flying in a horizontal plane: given each agent's
//! planning-state estimate and target, it returns velocity references over a horizon of N
//! steps that track the targets, respect |u| ≤ u_max, stay in the arena and keep every pair at
//! least Δ apart. It does not talk to Crazyflies, keep time, or own fleet state: the mission
//! loop calls [`Planner::plan`] on a dedicated thread and applies the commands.
//!
//! Units and frames: SI inside (m, m/s, rad, s); positions and velocities in the world frame
//! (x forward, y left); inputs are x/y velocity references in m/s, as (6.11). Costs follow the
//! seed's scale F = (s − r)ᵀQ(s − r) + uᵀRu without a ½ (6.13).
//!
//! Layout:
//! - [`config`]: the `[mpc]` profile section ([`MpcConfig`]).
//! - [`model`]: the linear model the planner predicts with ([`PlanModel`]) and the stage and
//!   terminal weights (6.13)/(6.31).
//! - `csc`, `qp`: fixed-sparsity matrices and the clarabel wrapper (data updated in place).
//! - `horizon`, `sparse`, `condensed`: the multi-agent horizon QP in two formulations
//!   (sparse is the default: faster in every measured case, see `tests/benches/planner.rs`).
//! - `collision`: the linearised separation constraint (6.5)/(6.6)/(6.20), crossing and
//!   blocked pairs, and reachability pruning.
//! - `central`: successive linearisation of the centralised problem (6.12)/(6.26), with
//!   separation rows generated lazily.
//! - [`admm`]: agent threads running Algorithm 1 with (7.6)–(7.12), talking only through
//!   channels (`mailbox`, `messages`).
//! - [`corridor`]: the second decentralised planner, separating-plane corridors: one QP per
//!   agent per period against its neighbours' broadcast intents ([`corridor::CorridorMessage`]).
//! - [`outcome`]: statuses, timings, fallbacks — outcomes as data; `cputime` measures work.
//! - [`planner`]: the receding-horizon [`Planner`] (shifted nominals, delay compensation).
//! - [`remote`]: corridor agents in other processes ([`remote::RemoteAgents`], the agent
//!   side [`remote::CorridorPeer`]): the planner keeps its fallback and budget.
//! - [`scenario`], [`generate`], [`offline`]: scenario files, generated rings / random
//!   crossings / grids, and the `cfswarm plan` runs and reports.

pub mod admm;
mod central;
mod collision;
mod condensed;
pub mod config;
pub mod continuation;
pub mod corridor;
mod cputime;
mod csc;
pub mod generate;
mod horizon;
pub mod model;
pub mod offline;
pub mod outcome;
pub mod planner;
mod qp;
pub mod remote;
pub mod scenario;
mod sparse;

pub use config::{AdmmGuard, ArenaBounds, Formulation, MpcConfig, SolverKind};
pub use cputime::ThreadCpuClock;
pub use model::{PlanCost, PlanModel};
pub use offline::{OfflineOptions, OfflineReport, run_offline};
pub use outcome::{
    AgentPlan, AgentTimings, Fallback, FallbackKind, PlanOutcome, PlanStatus, Residual, Separation,
    Timings,
};
pub use planner::{AgentRequest, Clock, PlanObstacle, PlanRequest, Planner, WallClock};
pub use scenario::Scenario;

/// Bad input or broken plumbing. Solver outcomes (infeasible, late, …) are not errors: they
/// are a [`PlanStatus`] in a [`PlanOutcome`].
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The model's matrices or indices are inconsistent.
    #[error("planning model: {0}")]
    Model(String),
    /// The configuration does not pass validation.
    #[error("mpc configuration: {}", .0.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("; "))]
    Config(Vec<crate::config::ConfigProblem>),
    /// A request does not fit the planner (agent count, state size, non-finite numbers).
    #[error("plan request: {0}")]
    Request(String),
    /// A scenario file could not be read or is invalid.
    #[error("scenario: {0}")]
    Scenario(String),
    /// clarabel rejected a problem it was built with (a bug in assembly, not an outcome).
    #[error("QP setup: {0}")]
    Setup(String),
    /// An agent thread of the distributed planner stopped answering.
    #[error("distributed planner: {0}")]
    Network(String),
}
