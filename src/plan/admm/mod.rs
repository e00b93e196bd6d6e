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
//! **What each agent knows**: its own state, target and settings. **What it sends, per
//! iteration**: its prediction p_i (communication I) and, per neighbour, its proposal
//! w_{i→j} with multiplier λ_{i→j} (communication II).
//!
//! The ADMM plan is each agent's last prediction p_i; the separation is enforced on the
//! copies w, so p keeps it only up to the primal residual. Each agent checks its own plan
//! against its neighbours' last predictions; a plan that comes closer than Δ by more than
//! [`SEPARATION_SLACK_M`] to one is reported (status `separation_violated`, not usable).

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
use super::config::MpcConfig;
use super::horizon::Trajectory;
use super::model::{PlanCost, PlanModel};
use super::outcome::{AgentTimings, PlanStatus, Residual};
use agent::Agent;
use messages::{AgentReport, CallSetup, Envelope, StopReason};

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
        let budget_s = self.config.time_budget_ms * 1e-3;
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
                budget_s,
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
        };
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
