//! The second decentralised planner: separating-plane corridors (in the spirit of buffered
//! Voronoi cells and linear safe corridors, Park et al.; DMPC with on-demand collision
//! avoidance, Luis & Schoellig 2019): one QP per agent per period, no iterations.
//!
//! **What each agent knows**: its own state estimate and target, Δ, the shared `[mpc]`
//! settings and model, and its own committed plan from last period. **What it sends, once
//! per period**: a [`CorridorMessage`] — its intent (the committed plan shifted one period,
//! positions k = 0..N) and its target. **What it receives**: the intents of the agents in
//! range. Nothing else is shared.
//!
//! Per period: every agent broadcasts its intent (phase 1); then each agent, on its own,
//! builds for every other agent j and step k the separating plane between the two intents,
//! η_ij(k)ᵀp_i(k) ≥ η_ij(k)ᵀ(p̄_i(k) + p̄_j(k))/2 + Δ/2 (j builds the mirror image from the same
//! two intents), keeps only the planes its reachable set can touch (ηᵀf(k) − u_max·L(k) < l,
//! f the free response: the neighbour set follows the speeds, not a fixed range), and solves
//! its horizon QP with them (phase 2). Two agents that each keep their half are Δ apart at
//! every step, whatever the other plans; an agent's intent meets its own half whenever the
//! intents are Δ apart, so following the intent is always a valid plan (recursive
//! feasibility, up to model error, the extrapolated last step and the turn below). Passing
//! pairs turn their plane counter-clockwise (see `agent::plane`) so that crossings become a
//! roundabout rather than a stall.
//!
//! **The agent's own safety check**: its plan against every neighbour's intent (plane slack
//! ≥ 0); a plan that fails it is replaced by the intent. When no plan meets the planes from
//! the current state (model error, a neighbour's intent that broke off), the agent asks each
//! plane only for what it can reach and says by how much it relaxed (status `recovering`).
//!
//! [`CorridorNetwork`] plays the radio: it delivers every intent to every agent (broadcast;
//! agents pick their neighbours themselves) and runs the agents' phase 2 on worker threads,
//! collecting plans and timings. It never looks at one agent's plan on another's behalf.
//! Positions in m, times in s.

mod agent;
mod messages;
mod qp;
mod stall;

use nalgebra::DVector;

use super::PlanError;
use super::config::MpcConfig;
use super::horizon::{Trajectory, total_cost};
use super::model::{PlanCost, PlanModel};
use super::outcome::{AgentTimings, PlanStatus};
use super::planner::PlanObstacle;
pub(crate) use agent::{AgentResult, AgentStatus};
pub(crate) use agent::{CorridorAgent, pair_normals, shift as shift_plan};
pub use messages::CorridorMessage;
pub(crate) use qp::Consensus;

/// How one agent's period ended, for agents that run in another process
/// ([`super::remote::CorridorPeer`]).
pub(crate) enum PeerStatus {
    Solved,
    /// Planes relaxed by this much, m.
    Relaxed(f64),
    KeptIntent,
    Failed,
}

impl AgentResult {
    pub(crate) fn peer_status(&self) -> PeerStatus {
        match self.status {
            AgentStatus::Solved => PeerStatus::Solved,
            AgentStatus::Relaxed { by_m } => PeerStatus::Relaxed(by_m),
            AgentStatus::KeptIntent => PeerStatus::KeptIntent,
            AgentStatus::Failed => PeerStatus::Failed,
        }
    }
}

/// The result of one corridor period.
pub(crate) struct CorridorRun {
    pub status: PlanStatus,
    pub reason: Option<String>,
    pub trajectories: Vec<Trajectory>,
    pub objective: Option<f64>,
    pub per_agent: Vec<AgentTimings>,
    /// Largest amount an agent's plane asked less than its half of Δ, m.
    pub relaxation_m: Option<f64>,
}

/// The agents and the broadcast medium between them.
pub struct CorridorNetwork {
    agents: Vec<CorridorAgent>,
    cost: PlanCost,
    period: u64,
    workers: usize,
}

impl CorridorNetwork {
    pub(crate) fn new(model: &PlanModel, cost: &PlanCost, config: &MpcConfig, m: usize) -> Self {
        let workers = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .clamp(1, 8)
            .min(m);
        Self {
            agents: (0..m)
                .map(|i| CorridorAgent::new(i, model, cost, config))
                .collect(),
            cost: cost.clone(),
            period: 0,
            workers,
        }
    }

    pub(crate) fn reset(&mut self) {
        for a in &mut self.agents {
            a.reset();
        }
    }

    /// Agent `i` carries on `plan` as its committed plan ([`CorridorAgent::adopt`]).
    pub(crate) fn adopt(&mut self, i: usize, plan: Trajectory, age_calls: usize) {
        if let Some(a) = self.agents.get_mut(i) {
            a.adopt(plan, age_calls);
        }
    }

    /// One period from the start states `s0` towards `refs`.
    pub(crate) fn solve(
        &mut self,
        s0: &[DVector<f64>],
        refs: &[DVector<f64>],
        delta_m: f64,
        obstacles: &[PlanObstacle],
    ) -> Result<CorridorRun, PlanError> {
        self.period += 1;
        let period = self.period;
        // Phase 1: every agent's intent, broadcast to all.
        let inbox: Vec<CorridorMessage> = self
            .agents
            .iter_mut()
            .zip(s0.iter().zip(refs))
            .map(|(a, (s, r))| a.intent(period, s, r))
            .collect();
        // Phase 2: each agent plans on its own, against the intents it heard.
        let chunk = self.agents.len().div_ceil(self.workers.max(1)).max(1);
        let inbox_ref = &inbox;
        let results: Vec<Result<AgentResult, PlanError>> = if self.workers <= 1 {
            self.agents
                .iter_mut()
                .map(|a| a.plan(period, inbox_ref, delta_m, obstacles))
                .collect()
        } else {
            // Interleave agents over the workers so that the crowded ones (in the middle of
            // a crossing) are spread out.
            let mut slots: Vec<Vec<(usize, &mut CorridorAgent)>> = (0..self.workers)
                .map(|_| Vec::with_capacity(chunk))
                .collect();
            for (i, a) in self.agents.iter_mut().enumerate() {
                slots[i % self.workers].push((i, a));
            }
            let mut out: Vec<(usize, Result<AgentResult, PlanError>)> = std::thread::scope(|s| {
                let handles: Vec<_> = slots
                    .into_iter()
                    .map(|group| {
                        s.spawn(move || {
                            group
                                .into_iter()
                                .map(|(i, a)| (i, a.plan(period, inbox_ref, delta_m, obstacles)))
                                .collect::<Vec<_>>()
                        })
                    })
                    .collect();
                handles
                    .into_iter()
                    .flat_map(|h| h.join().unwrap_or_default())
                    .collect()
            });
            out.sort_by_key(|(i, _)| *i);
            if out.len() != self.agents.len() {
                return Err(PlanError::Network("a corridor worker stopped".into()));
            }
            out.into_iter().map(|(_, r)| r).collect()
        };
        let results = results.into_iter().collect::<Result<Vec<_>, _>>()?;
        Ok(self.aggregate(results, refs))
    }

    fn aggregate(&self, results: Vec<AgentResult>, refs: &[DVector<f64>]) -> CorridorRun {
        let per_agent = results
            .iter()
            .map(|r| AgentTimings {
                prediction_ms: r.qp_s * 1e3,
                coordination_ms: 0.0,
                compute_ms: r.compute_s * 1e3,
                waiting_ms: 0.0,
            })
            .collect();
        let failed: Vec<usize> = (0..results.len())
            .filter(|&i| results[i].status == AgentStatus::Failed)
            .collect();
        let mut run = CorridorRun {
            status: PlanStatus::Solved,
            reason: None,
            trajectories: Vec::new(),
            objective: None,
            per_agent,
            relaxation_m: None,
        };
        if !failed.is_empty() {
            run.status = PlanStatus::Infeasible;
            run.reason = Some(format!(
                "agents {failed:?} found no plan in their corridors and have no intent to follow"
            ));
            return run;
        }
        let relaxed: Vec<(usize, f64)> = results
            .iter()
            .enumerate()
            .filter_map(|(i, r)| match r.status {
                AgentStatus::Relaxed { by_m } => Some((i, by_m)),
                _ => None,
            })
            .collect();
        let kept: Vec<usize> = (0..results.len())
            .filter(|&i| results[i].status == AgentStatus::KeptIntent)
            .collect();
        if !relaxed.is_empty() || !kept.is_empty() {
            let by = relaxed.iter().map(|r| r.1).fold(0.0, f64::max);
            run.status = PlanStatus::Recovering;
            run.relaxation_m = Some(by);
            let mut why = Vec::new();
            if !relaxed.is_empty() {
                why.push(format!(
                    "{} agents relaxed their planes (by up to {:.3} m of their Δ/2) to what they can reach",
                    relaxed.len(),
                    by
                ));
            }
            if !kept.is_empty() {
                why.push(format!("agents {kept:?} follow their intents"));
            }
            run.reason = Some(why.join("; "));
        }
        run.trajectories = results.into_iter().filter_map(|r| r.trajectory).collect();
        run.objective = Some(total_cost(&self.cost, &run.trajectories, refs));
        run
    }
}
