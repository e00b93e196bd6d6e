//! What a planning call returns: a status, the plan (states and inputs per agent over the
//! horizon), objective, iteration counts, timings, residuals, and always a safe fallback
//! command per agent. Outcomes are data; nothing here is an error.
//!
//! Units: positions m (world frame), inputs m/s (velocity references), times ms. Step k of a
//! plan is k·T after the state the plan starts from (the delay-compensated state when delay
//! compensation is on).

use serde::Serialize;

use super::config::SolverKind;

/// How a planning call ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanStatus {
    /// Converged: successive linearisation met ε, or ADMM met its residual tolerances.
    Solved,
    /// Converged, but the last QP reached only clarabel's reduced accuracy.
    SolvedInaccurate,
    /// Stopped at the linearisation or ADMM iteration cap (or early, to stay within the time
    /// budget) with a plan that satisfies the last linearisation; usable.
    IterationCap,
    /// Δ cannot be met from these states (agents already closer than Δ, or closing too fast
    /// to stop outside it); the plan opens every short pair as fast as it can while the other
    /// pairs keep Δ, and `relaxation_m` says by how much it asks less. Usable: it is the best
    /// command there is. Corridors: some agents relaxed their planes or follow their intents.
    Recovering,
    /// No plan satisfies the constraints (e.g. two agents start closer than Δ).
    Infeasible,
    /// The call took longer than the time budget: the plan is stale and not used.
    TimeBudgetExceeded,
    /// clarabel failed numerically or hit its own iteration limit.
    SolverFailed,
    /// Distributed only: the agents' predictions come closer than Δ (beyond a small slack),
    /// because ADMM did not reach a collision-free consensus in its iterations.
    SeparationViolated,
}

impl PlanStatus {
    /// True if the plan may be flown.
    pub fn is_usable(self) -> bool {
        matches!(
            self,
            PlanStatus::Solved
                | PlanStatus::SolvedInaccurate
                | PlanStatus::IterationCap
                | PlanStatus::Recovering
        )
    }

    /// Short name (as in the JSON).
    pub fn name(self) -> &'static str {
        match self {
            PlanStatus::Solved => "solved",
            PlanStatus::SolvedInaccurate => "solved_inaccurate",
            PlanStatus::IterationCap => "iteration_cap",
            PlanStatus::Recovering => "recovering",
            PlanStatus::Infeasible => "infeasible",
            PlanStatus::TimeBudgetExceeded => "time_budget_exceeded",
            PlanStatus::SolverFailed => "solver_failed",
            PlanStatus::SeparationViolated => "separation_violated",
        }
    }
}

impl std::fmt::Display for PlanStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One agent's plan over the horizon.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AgentPlan {
    /// Planning states s(0..=N) in the model's order.
    pub states: Vec<Vec<f64>>,
    /// Positions p(0..=N), m.
    pub positions_m: Vec<[f64; 2]>,
    /// Inputs u(0..N), m/s; u(0) is the next command.
    pub inputs: Vec<[f64; 2]>,
}

/// Where the planner's time went, ms. Assembly and solve are wall time on the planner's
/// clock (centralised) or the slowest agent's CPU time (distributed).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Building/updating QP data (linearisation, gradients, bounds).
    pub assembly_ms: f64,
    /// Inside clarabel.
    pub solve_ms: f64,
    /// The whole call, wall clock (what the time budget is checked against).
    pub total_ms: f64,
    /// CPU time of the calling thread during the call: the centralised planner's whole work,
    /// independent of other load on the machine (distributed: the front-end's share only).
    pub cpu_ms: f64,
    /// Distributed only: each agent's own compute.
    pub per_agent: Vec<AgentTimings>,
}

/// One ADMM agent's time in a call, ms: CPU time of its thread for the work (what it would
/// need on a processor of its own), wall time for waiting.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct AgentTimings {
    /// Prediction QPs (7.6)/(7.7).
    pub prediction_ms: f64,
    /// Coordination QPs (7.8)/(7.9), including their linearisation.
    pub coordination_ms: f64,
    /// All of the agent's work in the call.
    pub compute_ms: f64,
    /// Waiting for neighbours' messages (wall time).
    pub waiting_ms: f64,
}

/// ADMM residuals after one iteration, largest entry over all agents (∞-norm), so that the
/// primal residual bounds how far a prediction is from its collision-free copy.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Residual {
    /// 1-based ADMM iteration.
    pub iteration: u32,
    /// Primal residual: max |p_i − w_i|, |p_j − w_{i→j}| per axis and step, m.
    pub primal_m: f64,
    /// Dual residual: ρ · max |w − w_prev|.
    pub dual: f64,
}

/// The closest two agents come in a plan or a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Separation {
    /// Distance, m.
    pub distance_m: f64,
    /// Step index (of the plan, or of the run).
    pub step: usize,
    /// The pair (0-based agent indices, i < j).
    pub agents: (usize, usize),
}

/// What a fallback command is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FallbackKind {
    /// Zero velocity reference: every agent brakes and holds where it is.
    HoldPosition,
    /// The last usable plan, shifted by `age_steps` periods (at most N/2): still
    /// collision-free if all agents keep following it, and every agent is still near where it
    /// predicted.
    ShiftedPlan { age_steps: usize },
}

/// A command for every agent that is safe to send when the plan is not usable.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Fallback {
    pub kind: FallbackKind,
    /// Velocity reference per agent, m/s.
    pub commands: Vec<[f64; 2]>,
    /// Why this kind (e.g. why the previous plan is no longer valid).
    pub reason: String,
}

impl Fallback {
    /// Hold position for `agents` agents.
    pub fn hold(agents: usize, reason: impl Into<String>) -> Self {
        Self {
            kind: FallbackKind::HoldPosition,
            commands: vec![[0.0; 2]; agents],
            reason: reason.into(),
        }
    }
}

/// The result of one [`super::Planner::plan`] call.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlanOutcome {
    pub status: PlanStatus,
    /// Why the status is what it is, in words (None when solved).
    pub reason: Option<String>,
    pub solver: SolverKind,
    /// Σ_i F_i of the plan (6.13) with the terminal weight, seed scale (no ½).
    pub objective: Option<f64>,
    /// Linearised QPs solved (centralised) or ADMM iterations run (distributed).
    pub iterations: u32,
    /// Objective after each linearisation (centralised).
    pub objective_history: Vec<f64>,
    /// Residuals after each ADMM iteration (distributed).
    pub residuals: Vec<Residual>,
    pub timings: Timings,
    /// The plan per agent; empty when there is none.
    pub agents: Vec<AgentPlan>,
    /// Smallest pairwise distance over the plan (k = 1..N).
    pub min_separation: Option<Separation>,
    /// Recovery plans (status `recovering`): the most a separation row asks less than Δ
    /// (centralised; corridors: than Δ/2, an agent's half), m. None otherwise.
    pub relaxation_m: Option<f64>,
    /// Whether the plan starts from the delay-compensated state (one period ahead).
    pub delay_compensated: bool,
    /// With obstacles in the request: the closest the plan comes to an obstacle's edge,
    /// ‖p_i(k) − c‖ − r(k) minimised over agents, steps k = 1..N and obstacles, m (≥ Δ when
    /// every obstacle row holds; less when a row asked only what the agent can reach).
    pub obstacle_clearance_m: Option<f64>,
    /// Remote agents ([`super::remote`]) that sent no plan in time, agent indices: their plan
    /// is the free response from s(0) (zero input: holding). Empty in-process.
    pub silent_agents: Vec<usize>,
    /// Always present; [`PlanOutcome::commands`] uses it when the plan is not usable.
    pub fallback: Fallback,
}

impl PlanOutcome {
    /// True if the plan may be flown.
    pub fn is_usable(&self) -> bool {
        self.status.is_usable() && !self.agents.is_empty()
    }

    /// The outcome for a subset of its agents, `keep[j]` = old index of new agent j (a drone
    /// left the planned set after the call was made): plans, per-agent timings, fallback
    /// commands and silent agents follow; the plan's minimum separation is taken again over
    /// the agents kept. `None` if an index is out of range.
    pub fn keep_agents(&self, keep: &[usize]) -> Option<PlanOutcome> {
        let n = self.fallback.commands.len();
        if keep.iter().any(|&i| i >= n) {
            return None;
        }
        let mut o = self.clone();
        if !self.agents.is_empty() {
            o.agents = keep
                .iter()
                .map(|&i| self.agents.get(i).cloned())
                .collect::<Option<_>>()?;
            let positions: Vec<Vec<[f64; 2]>> =
                o.agents.iter().map(|a| a.positions_m.clone()).collect();
            o.min_separation = min_separation(&positions);
        }
        if self.timings.per_agent.len() == n {
            o.timings.per_agent = keep
                .iter()
                .map(|&i| self.timings.per_agent[i].clone())
                .collect();
        }
        o.fallback.commands = keep.iter().map(|&i| self.fallback.commands[i]).collect();
        o.silent_agents = keep
            .iter()
            .enumerate()
            .filter(|(_, i)| self.silent_agents.contains(i))
            .map(|(j, _)| j)
            .collect();
        Some(o)
    }

    /// The command for every agent: the plan's first input if usable, else the fallback.
    pub fn commands(&self) -> Vec<[f64; 2]> {
        if self.is_usable() {
            self.agents.iter().map(|a| a.inputs[0]).collect()
        } else {
            self.fallback.commands.clone()
        }
    }
}

/// The minimum pairwise distance over positions `[agent][k]`, skipping k = 0.
pub(crate) fn min_separation(positions: &[Vec<[f64; 2]>]) -> Option<Separation> {
    let mut best: Option<Separation> = None;
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            for (k, (a, b)) in positions[i].iter().zip(&positions[j]).enumerate().skip(1) {
                let d = (a[0] - b[0]).hypot(a[1] - b[1]);
                if best.is_none_or(|s| d < s.distance_m) {
                    best = Some(Separation {
                        distance_m: d,
                        step: k,
                        agents: (i, j),
                    });
                }
            }
        }
    }
    best
}
