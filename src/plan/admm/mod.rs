//! The distributed problem (7.1)/(7.5) solved by the fully decentralised ADMM (Algorithm 1):
//! one OS thread per agent ([`agent`]), connected by channels only ([`messages`]); no state
//! is shared, so the agents could run on separate machines with the same messages.
//!
//! [`AdmmNetwork`] is the front-end the planner talks to. It plays the part of the radio
//! medium and the operator: it tells each agent its start state and target, decides who can
//! hear whom (neighbour sets (5.4), symmetric: within `neighbour_range_m`, and every pair
//! whose free responses come within Δ + 2·u_max·L(k) at some step, so that the sets follow
//! the speeds), starts the call, and collects each agent's plan, residuals and timings. It
//! never takes part in the iterations.
//!
//! **What each agent knows**: its own state, target and settings (and, guarded, its own
//! committed plan from the last call). **What it sends, per call** (guarded only, before
//! iteration 1): its intent — the committed plan shifted one period — and its target, the
//! corridor planner's [`CorridorMessage`](super::corridor::CorridorMessage). **Per
//! iteration**: its prediction p_i (communication I) and, per neighbour, its proposal
//! w_{i→j} with multiplier λ_{i→j} (communication II).
//!
//! **The corridor guard** (`admm_guard = "corridors"`, the default): each agent's prediction
//! QP (7.6) is its corridor agent's QP (`plan::corridor`) — its own cost and the ADMM terms,
//! subject to its halves of the separating planes against every neighbour's intent, with the
//! corridors' recovery, detour and stall yield — so every prediction is collision-free
//! whatever consensus was reached, and a call stopped by the budget or the iteration cap is
//! still flown. Only pairs whose intents come within Δ + 0.2 m take part in each other's
//! iterations (the planes keep the others apart), and their copies are kept apart along the
//! planes' normals, so copies and predictions agree on the side each pair passes on. Each
//! agent's own check is that of the corridors: its plan against its planes; a plan that
//! fails it is replaced by the intent.
//!
//! **Unguarded** (`admm_guard = "none"`, the seed's Algorithm 1 as written): the ADMM plan is
//! each agent's last prediction p_i; the separation is enforced on the copies w, so p keeps
//! it only up to the primal residual. Each agent checks its own plan against its neighbours'
//! last predictions; a plan that comes closer than Δ by more than [`SEPARATION_SLACK_M`] to
//! one is reported (status `separation_violated`, not usable).

mod agent;
mod coordination;
mod mailbox;
mod messages;

use std::sync::mpsc::{self, Receiver, Sender};
use std::thread::JoinHandle;
use std::time::Duration;

use nalgebra::DVector;

use super::PlanError;
use super::collision::may_meet;
use super::config::{AdmmGuard, MpcConfig};
use super::corridor::AgentStatus;
use super::horizon::Trajectory;
use super::model::{PlanCost, PlanModel};
use super::outcome::{AgentTimings, PlanStatus, Residual};
use agent::Agent;
use messages::{AgentReport, CallSetup, Envelope, StopReason};

/// The share of the call's time budget the agents may iterate in.
const AGENT_BUDGET_SHARE: f64 = 0.8;

/// How far below Δ an ADMM plan's predicted separation may fall and still be flown, m.
pub const SEPARATION_SLACK_M: f64 = 0.01;

/// An agent's own safety verdict: (agent, closest distance m, (neighbour, step)).
type Check = (usize, f64, Option<(usize, usize)>);

/// The result of one distributed call.
pub(crate) struct DistributedRun {
    pub status: PlanStatus,
    pub reason: Option<String>,
    pub trajectories: Vec<Trajectory>,
    pub objective: Option<f64>,
    pub iterations: u32,
    pub residuals: Vec<Residual>,
    pub per_agent: Vec<AgentTimings>,
    /// Guarded: the most an agent's plane asked less than its half of Δ, m.
    pub relaxation_m: Option<f64>,
}

/// Agent threads plus the channels to reach them.
pub struct AdmmNetwork {
    model: PlanModel,
    cost: PlanCost,
    config: MpcConfig,
    inboxes: Vec<Sender<Envelope>>,
    reports: Receiver<AgentReport>,
    handles: Vec<JoinHandle<()>>,
    call: u64,
    cold_next: bool,
    /// u_max·L(k), k = 0..=N.
    reach_m: Vec<f64>,
}

impl AdmmNetwork {
    /// Starts one thread per agent.
    pub(crate) fn new(
        model: &PlanModel,
        cost: &PlanCost,
        config: &MpcConfig,
        agents: usize,
    ) -> Result<Self, PlanError> {
        let (report_tx, reports) = mpsc::channel();
        let (senders, receivers): (Vec<_>, Vec<_>) = (0..agents).map(|_| mpsc::channel()).unzip();
        let mut handles = Vec::with_capacity(agents);
        for (id, inbox) in receivers.into_iter().enumerate() {
            let agent = Agent::new(id, model, cost, config, inbox, senders.clone())?;
            let tx = report_tx.clone();
            let handle = std::thread::Builder::new()
                .name(format!("admm-agent-{id}"))
                .spawn(move || agent.run(tx))
                .map_err(|e| PlanError::Network(format!("cannot start agent {id}: {e}")))?;
            handles.push(handle);
        }
        Ok(Self {
            model: model.clone(),
            cost: cost.clone(),
            config: config.clone(),
            inboxes: senders,
            reports,
            handles,
            call: 0,
            cold_next: true,
            reach_m: model
                .reach_per_unit_input(config.horizon)
                .into_iter()
                .map(|l| l * config.u_max_mps)
                .collect(),
        })
    }

    /// The next call starts cold: agents forget multipliers and copies.
    pub(crate) fn reset(&mut self) {
        self.cold_next = true;
    }

    /// One MPC call: agents start from `s0` towards `refs`, neighbours within `range_m`.
    pub(crate) fn solve(
        &mut self,
        s0: &[DVector<f64>],
        refs: &[DVector<f64>],
        delta_m: f64,
        obstacles: &[super::PlanObstacle],
        range_m: f64,
    ) -> Result<DistributedRun, PlanError> {
        self.call += 1;
        let m = self.inboxes.len();
        let pos: Vec<[f64; 2]> = s0.iter().map(|s| self.model.position(s)).collect();
        let started = std::time::Instant::now();
        let budget_s = self.config.time_budget_ms * 1e-3;
        // The agents stop iterating within this share of the budget: the rest is for the
        // network's own work and for agents whose last iteration ran longer than the one
        // before (measured: sim-25 in real time took 80–93 ms of 80 ms with the whole budget).
        let agent_budget_s = budget_s * AGENT_BUDGET_SHARE;
        // Free responses (zero input) over the horizon: two agents can only meet at step k
        // if these are within Δ + 2·u_max·L(k) (each can move u_max·L(k) off its own).
        let n_h = self.config.horizon;
        let free: Vec<Vec<[f64; 2]>> = s0
            .iter()
            .map(|s| {
                let mut s = s.clone();
                (0..=n_h)
                    .map(|k| {
                        if k > 0 {
                            s = self.model.a_d() * &s;
                        }
                        self.model.position(&s)
                    })
                    .collect()
            })
            .collect();
        // Guarded, the range is not needed: the planes keep apart every pair that can meet,
        // and only those (relative reach) need to coordinate.
        let range_m = if self.config.admm_guard == AdmmGuard::Corridors {
            0.0
        } else {
            range_m
        };
        for i in 0..m {
            // (5.4): N_i = { j : ‖p_j − p_i‖ < r }, and every agent it can meet within the
            // horizon at the speeds they fly (relative reach), whatever the range.
            let neighbours = (0..m)
                .filter(|&j| {
                    j != i
                        && ((pos[i][0] - pos[j][0]).hypot(pos[i][1] - pos[j][1]) < range_m
                            || (1..=n_h).any(|k| {
                                may_meet(free[i][k], free[j][k], self.reach_m[k], delta_m, 0.05)
                            }))
                })
                .collect();
            let setup = CallSetup {
                call: self.call,
                s0: s0[i].clone(),
                reference: refs[i].clone(),
                target_m: self.model.position(&refs[i]),
                neighbours,
                delta_m,
                obstacles: obstacles.to_vec(),
                budget_s: agent_budget_s,
                started,
                cold: self.cold_next,
            };
            self.inboxes[i]
                .send(Envelope::Start(setup))
                .map_err(|_| PlanError::Network(format!("agent {i} has stopped")))?;
        }
        self.cold_next = false;
        let mut reports: Vec<Option<AgentReport>> = (0..m).map(|_| None).collect();
        let wait = Duration::from_secs_f64(budget_s * 10.0 + 10.0);
        while reports.iter().any(Option::is_none) {
            let r = self
                .reports
                .recv_timeout(wait)
                .map_err(|_| PlanError::Network("an agent did not report".into()))?;
            if r.call == self.call && r.agent < m {
                let agent = r.agent;
                reports[agent] = Some(r);
            }
        }
        let reports: Vec<AgentReport> = reports.into_iter().flatten().collect();
        Ok(self.aggregate(reports, refs, delta_m))
    }

    fn aggregate(
        &self,
        reports: Vec<AgentReport>,
        refs: &[DVector<f64>],
        delta_m: f64,
    ) -> DistributedRun {
        let per_agent = reports
            .iter()
            .map(|r| AgentTimings {
                prediction_ms: r.prediction_s * 1e3,
                coordination_ms: r.coordination_s * 1e3,
                compute_ms: r.compute_s * 1e3,
                waiting_ms: r.waiting_s * 1e3,
            })
            .collect();
        let iterations = reports.iter().map(|r| r.iterations).max().unwrap_or(0);
        let mut residuals = Vec::with_capacity(iterations as usize);
        for t in 0..iterations as usize {
            let (mut primal_m, mut dual, mut any) = (0.0_f64, 0.0_f64, false);
            for r in &reports {
                // Agents that stopped earlier keep their last residual.
                if let Some(res) = r.residuals.get(t).or(r.residuals.last()) {
                    primal_m = primal_m.max(res.primal_m);
                    dual = dual.max(res.dual);
                    any = true;
                }
            }
            if any {
                residuals.push(Residual {
                    iteration: t as u32 + 1,
                    primal_m,
                    dual,
                });
            }
        }
        let mut run = DistributedRun {
            status: PlanStatus::Solved,
            reason: None,
            trajectories: Vec::new(),
            objective: None,
            iterations,
            residuals,
            per_agent,
            relaxation_m: None,
        };
        if self.config.admm_guard == AdmmGuard::Corridors {
            return self.aggregate_guarded(run, reports, refs);
        }
        if let Some(failed) = reports
            .iter()
            .find(|r| matches!(r.stop, StopReason::PredictionFailed { .. }))
        {
            let infeasible = failed.stop == StopReason::PredictionFailed { infeasible: true };
            run.status = if infeasible {
                PlanStatus::Infeasible
            } else {
                PlanStatus::SolverFailed
            };
            run.reason = Some(format!(
                "agent {}'s prediction QP {}",
                failed.agent,
                if infeasible {
                    "is infeasible"
                } else {
                    "failed"
                }
            ));
            return run;
        }
        let stops: Vec<StopReason> = reports.iter().map(|r| r.stop).collect();
        let checks: Vec<Check> = reports
            .iter()
            .map(|r| (r.agent, r.closest_m, r.closest_to))
            .collect();
        let trajectories: Vec<Trajectory> =
            reports.into_iter().filter_map(|r| r.trajectory).collect();
        run.objective = Some(super::horizon::total_cost(&self.cost, &trajectories, refs));
        let last_primal = run.residuals.last().map_or(0.0, |r| r.primal_m);
        if stops.contains(&StopReason::Budget) {
            run.status = PlanStatus::IterationCap;
            run.reason = Some(format!(
                "stopped after {iterations} ADMM iterations to stay within the time budget"
            ));
        } else if stops.contains(&StopReason::Cap) {
            run.status = PlanStatus::IterationCap;
            run.reason = Some(format!(
                "ADMM iteration cap {} reached, primal residual {last_primal:.4} m",
                self.config.admm_max_iterations
            ));
        }
        // Each agent has judged its own plan against its neighbours' last messages; the
        // front-end only collects the verdicts.
        if let Some((agent, closest_m, (j, k))) = checks
            .iter()
            .filter(|c| c.1 < delta_m - SEPARATION_SLACK_M)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .and_then(|c| c.2.map(|to| (c.0, c.1, to)))
        {
            run.status = PlanStatus::SeparationViolated;
            run.reason = Some(format!(
                "no collision-free consensus after {iterations} ADMM iterations: agent {agent}'s \
                 plan comes {closest_m:.3} m from agent {j}'s at step {k} (Δ = {delta_m:.3} m)"
            ));
        }
        run.trajectories = trajectories;
        run
    }
}

impl AdmmNetwork {
    /// The verdicts of guarded agents: every plan kept its corridor (or relaxed it to what
    /// the agent could reach, or fell back to the intent), so a call stopped by the budget or
    /// the cap is usable; only an agent with neither plan nor intent makes it infeasible.
    fn aggregate_guarded(
        &self,
        mut run: DistributedRun,
        reports: Vec<AgentReport>,
        refs: &[DVector<f64>],
    ) -> DistributedRun {
        let iterations = run.iterations;
        let failed: Vec<usize> = reports
            .iter()
            .filter(|r| matches!(r.guard, None | Some(AgentStatus::Failed)))
            .map(|r| r.agent)
            .collect();
        if !failed.is_empty() {
            run.status = PlanStatus::Infeasible;
            run.reason = Some(format!(
                "agents {failed:?} found no plan in their corridors and have no intent to follow"
            ));
            return run;
        }
        let mut relaxed: Option<f64> = None;
        let mut kept = Vec::new();
        let (mut budget, mut cap) = (false, false);
        for r in &reports {
            match r.guard {
                Some(AgentStatus::Relaxed { by_m }) => {
                    relaxed = Some(relaxed.map_or(by_m, |b: f64| b.max(by_m)));
                }
                Some(AgentStatus::KeptIntent) => kept.push(r.agent),
                _ => {}
            }
            budget |= r.stop == StopReason::Budget;
            cap |= r.stop == StopReason::Cap;
        }
        let mut why = Vec::new();
        if let Some(by) = relaxed {
            why.push(format!(
                "agents relaxed their planes (by up to {by:.3} m of their Δ/2) to what they can reach"
            ));
        }
        if !kept.is_empty() {
            why.push(format!("agents {kept:?} follow their intents"));
        }
        if budget {
            why.push(format!(
                "stopped after {iterations} ADMM iterations to stay within the time budget"
            ));
        } else if cap {
            let primal = run.residuals.last().map_or(0.0, |r| r.primal_m);
            why.push(format!(
                "ADMM iteration cap {} reached, primal residual {primal:.4} m",
                self.config.admm_max_iterations
            ));
        }
        run.status = if relaxed.is_some() || !kept.is_empty() {
            PlanStatus::Recovering
        } else if budget || cap {
            PlanStatus::IterationCap
        } else {
            PlanStatus::Solved
        };
        run.relaxation_m = relaxed;
        run.reason = (!why.is_empty()).then(|| why.join("; "));
        run.trajectories = reports.into_iter().filter_map(|r| r.trajectory).collect();
        run.objective = Some(super::horizon::total_cost(
            &self.cost,
            &run.trajectories,
            refs,
        ));
        run
    }
}

impl Drop for AdmmNetwork {
    fn drop(&mut self) {
        for tx in &self.inboxes {
            let _ = tx.send(Envelope::Shutdown);
        }
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::{FirmwareGains, VehicleParams};

    /// Flies `m` agents on a ring of `radius_m` to the opposite points (every path through the
    /// centre) for `calls` periods, each agent taking the first step of its plan; returns every
    /// call's status and the closest two plans came at any predicted step, m.
    fn swap(guard: AdmmGuard, m: usize, radius_m: f64, calls: usize) -> (Vec<PlanStatus>, f64) {
        let model = PlanModel::crazyflie(&VehicleParams::default(), &FirmwareGains::default(), 0.1)
            .expect("model");
        let config = MpcConfig {
            admm_guard: guard,
            // Every call ends after one iteration, far from consensus.
            admm_max_iterations: 1,
            ..MpcConfig::default()
        };
        let cost = PlanCost::from_config(&config, &model).expect("cost");
        let mut net = AdmmNetwork::new(&model, &cost, &config, m).expect("network");
        let at = |a: f64| [radius_m * a.cos(), radius_m * a.sin()];
        let angle = |i: usize| std::f64::consts::TAU * i as f64 / m as f64;
        let mut s: Vec<DVector<f64>> = (0..m).map(|i| model.rest_state(at(angle(i)))).collect();
        let refs: Vec<DVector<f64>> = (0..m)
            .map(|i| model.reference(at(angle(i) + std::f64::consts::PI)))
            .collect();
        let (mut statuses, mut closest_m) = (Vec::new(), f64::INFINITY);
        for _ in 0..calls {
            let run = net.solve(&s, &refs, 0.33, &[], 3.0).expect("call");
            statuses.push(run.status);
            if run.trajectories.len() != m {
                break;
            }
            for (i, a) in run.trajectories.iter().enumerate() {
                for b in &run.trajectories[i + 1..] {
                    for (p, q) in a.states.iter().zip(&b.states) {
                        let (p, q) = (model.position(p), model.position(q));
                        closest_m = closest_m.min((p[0] - q[0]).hypot(p[1] - q[1]));
                    }
                }
            }
            for (s, t) in s.iter_mut().zip(&run.trajectories) {
                *s = t.states[1].clone();
            }
        }
        (statuses, closest_m)
    }

    #[test]
    fn guarded_calls_cut_to_one_iteration_are_usable_and_keep_delta() {
        let (statuses, closest_m) = swap(AdmmGuard::Corridors, 8, 1.0, 40);
        assert_eq!(statuses.len(), 40);
        for (n, s) in statuses.iter().enumerate() {
            assert!(
                matches!(
                    s,
                    PlanStatus::Solved | PlanStatus::IterationCap | PlanStatus::Recovering
                ),
                "call {n}: {s:?}"
            );
        }
        assert!(
            closest_m >= 0.33 - 1e-3,
            "plans came {closest_m:.4} m close"
        );
        // The seed's ADMM, cut the same way, has no collision-free consensus in the crossing.
        let (statuses, _) = swap(AdmmGuard::None, 8, 1.0, 40);
        assert!(
            statuses.contains(&PlanStatus::SeparationViolated),
            "{statuses:?}"
        );
    }
}
