//! The receding-horizon planner the mission loop calls once per period (10 Hz) on its own
//! thread: [`Planner::plan`] takes every agent's planning-state estimate, target and the input
//! already committed for the coming period, and returns a [`PlanOutcome`].
//!
//! Per call: (1) delay compensation (seed Section 9.1): the input applied during the coming
//! period was computed one period ago, so the plan starts from s(0) = A_d s_now + B_d u_applied
//! and its u(0) is the command for the period after that; (2) the previous usable plan,
//! shifted by the periods elapsed, is the nominal for the first linearisation; (3) the
//! centralised or distributed solver runs within the time budget; (4) a fallback is always
//! attached: the previous usable plan shifted, while at most half of its horizon is used up
//! and every agent is still near where it predicted, else hold position (zero velocity
//! references: the firmware's fastest stop).
//!
//! Units: SI; states in the planning model's order; times measured on a [`Clock`].

use nalgebra::DVector;

use super::PlanError;
use super::admm::AdmmNetwork;
use super::central::CentralSolver;
use super::config::{MpcConfig, SolverKind};
use super::corridor::CorridorNetwork;
use super::cputime::thread_cpu_s;
use super::horizon::Trajectory;
use super::horizon::positions;
use super::model::{PlanCost, PlanModel};
use super::outcome::{
    AgentPlan, AgentTimings, Fallback, FallbackKind, PlanOutcome, PlanStatus, Timings,
    min_separation,
};
use super::remote::{RemoteAgents, RemoteCall, RemoteStatus};

/// A source of compute time, s. The planner measures its own work (real time even when the
/// rest of a test runs on tokio's paused clock); tests inject a scripted clock.
pub trait Clock: Send {
    /// Seconds since an arbitrary, fixed origin.
    fn now_s(&self) -> f64;
}

/// The process's monotonic clock.
#[derive(Debug)]
pub struct WallClock(std::time::Instant);

impl Default for WallClock {
    fn default() -> Self {
        Self(std::time::Instant::now())
    }
}

impl Clock for WallClock {
    fn now_s(&self) -> f64 {
        self.0.elapsed().as_secs_f64()
    }
}

/// One agent's part of a request.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentRequest {
    /// Current planning-state estimate in the model's order (reduced Crazyflie model (6.10):
    /// x, y m; vx, vy m/s; pitch, roll rad), world frame.
    pub state: Vec<f64>,
    /// Target position, m, world frame.
    pub target_m: [f64; 2],
    /// The velocity reference that will be applied during the coming period, m/s (the
    /// previous call's command). Used only with delay compensation.
    pub applied_input: [f64; 2],
}

/// A place no agent may come near: a circle that may move and grow over the horizon — e.g.
/// a drone that cannot be planned (link lost, telemetry stale) where it is predicted to fly
/// on its last setpoint, grown by what is not known of it. Every planner keeps each plan
/// position p_i(k) at least Δ + `radius_m[k]` from `centre_m[k]`, with rows of the same kind
/// as between agents (the separation (6.5) linearised as (6.6)/(6.20) with the other end
/// fixed), each asking at most what the agent can reach (see `collision::obstacle_rows`).
#[derive(Clone, Debug, PartialEq)]
pub struct PlanObstacle {
    /// Centre at plan step k = 0..=N (one entry per step, N = `mpc.horizon`), m, world frame.
    pub centre_m: Vec<[f64; 2]>,
    /// Radius at plan step k = 0..=N (one entry per step), m, ≥ 0.
    pub radius_m: Vec<f64>,
}

impl PlanObstacle {
    /// A circle that stays at `centre_m` with radius `radius_m[k]` at step k.
    pub fn fixed(centre_m: [f64; 2], radius_m: Vec<f64>) -> Self {
        Self {
            centre_m: vec![centre_m; radius_m.len()],
            radius_m,
        }
    }

    /// Its centre at step k (the last one past the end; the origin if it has none), m.
    pub fn centre_at(&self, k: usize) -> [f64; 2] {
        self.centre_m
            .get(k)
            .or(self.centre_m.last())
            .copied()
            .unwrap_or([0.0; 2])
    }
}

/// Everything one planning call needs.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanRequest {
    /// One entry per agent, in the planner's agent order.
    pub agents: Vec<AgentRequest>,
    /// Minimum separation Δ, m.
    pub delta_m: f64,
    /// Fixed obstacles every agent keeps Δ + their radius from (usually none).
    pub obstacles: Vec<PlanObstacle>,
}

/// The last usable plan and how many calls ago it was made.
struct Previous {
    trajectories: Vec<Trajectory>,
    age_calls: usize,
}

enum Backend {
    Central(CentralSolver),
    Distributed(AdmmNetwork),
    Corridors(CorridorNetwork),
    /// Corridor agents in other processes ([`super::remote`]): (the door, drone indices in
    /// agent order, calls made).
    Remote(std::sync::Arc<dyn RemoteAgents>, Vec<usize>, u64),
}

/// The multi-agent MPC planner.
pub struct Planner {
    config: MpcConfig,
    model: PlanModel,
    cost: PlanCost,
    agents: usize,
    backend: Backend,
    previous: Option<Previous>,
    clock: Box<dyn Clock>,
}

impl Planner {
    /// A planner for `agents` agents flying `model`, configured by `config` (validated here).
    /// The model's step must equal `config.period_s`.
    pub fn new(config: &MpcConfig, model: PlanModel, agents: usize) -> Result<Self, PlanError> {
        let mut problems = Vec::new();
        config.validate("mpc", &mut problems);
        if !problems.is_empty() {
            return Err(PlanError::Config(problems));
        }
        if (model.step_s() - config.period_s).abs() > 1e-9 {
            return Err(PlanError::Model(format!(
                "model step {} s differs from mpc.period_s = {} s",
                model.step_s(),
                config.period_s
            )));
        }
        if agents == 0 || agents > 200 {
            return Err(PlanError::Request(format!(
                "{agents} agents; expected 1 ..= 200"
            )));
        }
        let cost = PlanCost::from_config(config, &model)?;
        let backend = match config.solver {
            SolverKind::Centralised => {
                Backend::Central(CentralSolver::new(&model, &cost, config, agents))
            }
            SolverKind::Distributed => {
                Backend::Distributed(AdmmNetwork::new(&model, &cost, config, agents)?)
            }
            SolverKind::Corridors => {
                Backend::Corridors(CorridorNetwork::new(&model, &cost, config, agents))
            }
        };
        Ok(Self {
            config: config.clone(),
            model,
            cost,
            agents,
            backend,
            previous: None,
            clock: Box::new(WallClock::default()),
        })
    }

    /// Plans with corridor agents in other processes instead ([`super::remote`]): `drones`
    /// are the profile indices of the agents, in agent order. The configuration's solver
    /// must be `corridors` (what the agents run).
    pub fn with_remote(
        mut self,
        remote: std::sync::Arc<dyn RemoteAgents>,
        drones: Vec<usize>,
    ) -> Result<Self, PlanError> {
        if self.config.solver != SolverKind::Corridors {
            return Err(PlanError::Request(format!(
                "remote agents run the corridor planner, not {}",
                self.config.solver
            )));
        }
        if drones.len() != self.agents {
            return Err(PlanError::Request(format!(
                "{} drones for {} agents",
                drones.len(),
                self.agents
            )));
        }
        self.backend = Backend::Remote(remote, drones, 0);
        Ok(self)
    }

    /// Replaces the compute clock (tests script time with it).
    pub fn with_clock(mut self, clock: Box<dyn Clock>) -> Self {
        self.clock = clock;
        self
    }

    /// The configuration in use.
    pub fn config(&self) -> &MpcConfig {
        &self.config
    }
    /// The model in use.
    pub fn model(&self) -> &PlanModel {
        &self.model
    }
    /// The cost weights in use (with the terminal weight).
    pub fn cost(&self) -> &PlanCost {
        &self.cost
    }

    /// A new planner for a changed agent set (a drone left to land, or joined) carries on what
    /// the drones fly: `plans[i]` is agent i's plan from the old planner's last usable call,
    /// made `age_calls` calls before the last one (0: the plan the last call returned), `None`
    /// for a drone that had none. With every agent's plan it is the previous plan (the shifted
    /// nominal of the first linearisation, the fallback); corridor agents take theirs as their
    /// committed plan, so their first intents are what their drones fly. Plans that do not fit
    /// the model are skipped.
    pub fn carry_over(&mut self, plans: &[Option<AgentPlan>], age_calls: usize) {
        let n_h = self.config.horizon;
        let nu = self.model.nu();
        let fits = |p: &AgentPlan| {
            p.states.len() == n_h + 1
                && p.inputs.len() == n_h
                && nu == 2
                && p.states.iter().all(|x| x.len() == self.model.nx())
                && p.states
                    .iter()
                    .flatten()
                    .chain(p.inputs.iter().flatten())
                    .all(|v| v.is_finite())
        };
        let trajectories: Vec<Option<Trajectory>> = (0..self.agents)
            .map(|i| {
                let p = plans.get(i)?.as_ref().filter(|p| fits(p))?;
                Some(Trajectory {
                    states: p
                        .states
                        .iter()
                        .map(|x| DVector::from_column_slice(x))
                        .collect(),
                    inputs: p
                        .inputs
                        .iter()
                        .map(|u| DVector::from_column_slice(u))
                        .collect(),
                })
            })
            .collect();
        if let Backend::Corridors(net) = &mut self.backend {
            for (i, t) in trajectories.iter().enumerate() {
                if let Some(t) = t {
                    net.adopt(i, t.clone(), age_calls);
                }
            }
        }
        if trajectories.iter().all(Option::is_some) {
            self.previous = Some(Previous {
                trajectories: trajectories.into_iter().flatten().collect(),
                age_calls,
            });
        }
    }

    /// Forgets the previous plan (a new mission, or agents moved by hand).
    pub fn reset(&mut self) {
        self.previous = None;
        match &mut self.backend {
            Backend::Distributed(net) => net.reset(),
            Backend::Corridors(net) => net.reset(),
            Backend::Central(c) => c.reset(),
            Backend::Remote(..) => {}
        }
    }

    /// Plans one period. `Err` only when the request does not fit the planner (agent count,
    /// state length, non-finite numbers, Δ ≤ 0); every solver outcome is a status.
    pub fn plan(&mut self, req: &PlanRequest) -> Result<PlanOutcome, PlanError> {
        let t_start = self.clock.now_s();
        let cpu_start = thread_cpu_s();
        self.check(req)?;
        let n_h = self.config.horizon;
        let s0: Vec<DVector<f64>> = req
            .agents
            .iter()
            .map(|a| {
                let s = DVector::from_column_slice(&a.state);
                if self.config.delay_compensation {
                    let u = DVector::from_column_slice(&a.applied_input);
                    self.model.propagate(&s, &u)
                } else {
                    s
                }
            })
            .collect();
        let refs: Vec<DVector<f64>> = req
            .agents
            .iter()
            .map(|a| self.model.reference(a.target_m))
            .collect();
        let fallback = self.fallback(&s0);
        let nominal = self.shifted_nominal(&s0);
        let deadline_s = t_start + self.config.time_budget_ms * 1e-3;

        let mut outcome = PlanOutcome {
            status: PlanStatus::Solved,
            reason: None,
            solver: self.config.solver,
            objective: None,
            iterations: 0,
            objective_history: Vec::new(),
            residuals: Vec::new(),
            timings: Timings::default(),
            agents: Vec::new(),
            min_separation: None,
            relaxation_m: None,
            delay_compensated: self.config.delay_compensation,
            obstacle_clearance_m: None,
            silent_agents: Vec::new(),
            fallback,
        };
        let trajectories = match &mut self.backend {
            Backend::Central(c) => {
                let run = c.solve(
                    &s0,
                    &refs,
                    req.delta_m,
                    &req.obstacles,
                    nominal,
                    self.clock.as_ref(),
                    deadline_s,
                )?;
                outcome.status = run.status;
                outcome.reason = run.reason;
                outcome.objective = run.objective;
                outcome.iterations = run.linearisations;
                outcome.objective_history = run.history;
                outcome.timings.assembly_ms = run.assembly_s * 1e3;
                outcome.timings.solve_ms = run.solve_s * 1e3;
                outcome.relaxation_m = run.relaxation_m;
                run.trajectories
            }
            Backend::Corridors(net) => {
                let run = net.solve(&s0, &refs, req.delta_m, &req.obstacles)?;
                outcome.status = run.status;
                outcome.reason = run.reason;
                outcome.objective = run.objective;
                outcome.iterations = 1;
                outcome.relaxation_m = run.relaxation_m;
                outcome.timings.per_agent = run.per_agent;
                outcome.timings.solve_ms =
                    max_over(&outcome.timings.per_agent, |t| t.prediction_ms);
                outcome.timings.assembly_ms = max_over(&outcome.timings.per_agent, |t| {
                    t.compute_ms - t.prediction_ms
                });
                run.trajectories
            }
            Backend::Remote(remote, drones, calls) => {
                *calls += 1;
                // Back within 90 % of the budget: the answer is flown, not late.
                let wait_s = (self.config.time_budget_ms * 0.9 * 1e-3
                    - (self.clock.now_s() - t_start))
                    .max(0.0);
                // The last call's plans, if that call was usable (what was flown then).
                let last_usable = self
                    .previous
                    .as_ref()
                    .filter(|p| p.age_calls == 0 && p.trajectories.len() == self.agents)
                    .map(|p| &p.trajectories);
                let continuing: Vec<Option<Trajectory>> = (0..self.agents)
                    .map(|i| {
                        last_usable
                            .and_then(|t| t.get(i))
                            .map(|t| super::corridor::shift_plan(&self.model, t))
                    })
                    .collect();
                let call = RemoteCall {
                    call: *calls,
                    drones: drones.clone(),
                    s0: s0.iter().map(|s| s.iter().copied().collect()).collect(),
                    target_m: req.agents.iter().map(|a| a.target_m).collect(),
                    delta_m: req.delta_m,
                    obstacles: req.obstacles.clone(),
                    deadline: std::time::Instant::now()
                        + std::time::Duration::from_secs_f64(wait_s),
                    horizon: n_h,
                    period_s: self.config.period_s,
                    continuing_m: continuing
                        .iter()
                        .map(|t| {
                            t.as_ref()
                                .map(|t| t.states.iter().map(|s| self.model.position(s)).collect())
                        })
                        .collect(),
                };
                let answers = remote.solve(&call)?;
                let mut trajectories = Vec::with_capacity(self.agents);
                let mut failed = Vec::new();
                let mut relaxed: Option<f64> = None;
                let mut kept = Vec::new();
                let zero = DVector::zeros(self.model.nu());
                for (i, s) in s0.iter().enumerate() {
                    let plan = answers.plans.get(i).cloned().flatten();
                    let flown = plan.as_ref().and_then(|p| p.trajectory(&self.model, n_h));
                    let ok = plan.as_ref().filter(|_| flown.is_some());
                    match (plan.as_ref(), ok) {
                        (_, Some(p)) => {
                            match p.status {
                                RemoteStatus::Relaxed { by_m } => {
                                    relaxed = Some(relaxed.unwrap_or(0.0).max(by_m))
                                }
                                RemoteStatus::KeptIntent => kept.push(i),
                                _ => {}
                            }
                            outcome.timings.per_agent.push(AgentTimings {
                                prediction_ms: p.qp_ms,
                                coordination_ms: 0.0,
                                compute_ms: p.compute_ms,
                                waiting_ms: 0.0,
                            });
                            trajectories.push(flown.clone().expect("checked above"));
                        }
                        (Some(p), None) if p.status == RemoteStatus::Failed => failed.push(i),
                        _ if let Some(Some(on)) = continuing.get(i) => {
                            // Silent after a usable plan: fly what it committed to, shifted
                            // one period — the intent the agent would have sent, and what the
                            // other agents assume of it when they do not hear it
                            // (`remote::intent_from_plan`), so the planes they keep still hold
                            // against where this drone really goes. Silent on, the plan runs
                            // to its end and then brakes to rest along its path (the shift's
                            // zero-input tail), where the drone lands.
                            outcome.silent_agents.push(i);
                            outcome.timings.per_agent.push(AgentTimings::default());
                            trajectories.push(on.clone());
                        }
                        _ => {
                            // Silent with no usable plan before (or a malformed plan): hold —
                            // the free response from s(0), braking to rest. The console makes
                            // it an obstacle for the others from the next period on.
                            outcome.silent_agents.push(i);
                            outcome.timings.per_agent.push(AgentTimings::default());
                            let mut states = vec![s.clone()];
                            for _ in 0..n_h {
                                let next = self.model.propagate(&states[states.len() - 1], &zero);
                                states.push(next);
                            }
                            trajectories.push(Trajectory {
                                states,
                                inputs: vec![zero.clone(); n_h],
                            });
                        }
                    }
                }
                outcome.iterations = 1;
                outcome.timings.solve_ms =
                    max_over(&outcome.timings.per_agent, |t| t.prediction_ms);
                if !failed.is_empty() {
                    outcome.status = PlanStatus::Infeasible;
                    outcome.reason = Some(format!(
                        "agents {failed:?} found no plan in their corridors and have no intent to follow"
                    ));
                    Vec::new()
                } else {
                    let mut why = Vec::new();
                    if let Some(r) = &answers.silent_reason
                        && !outcome.silent_agents.is_empty()
                    {
                        why.push(r.clone());
                    }
                    if let Some(by) = relaxed {
                        why.push(format!(
                            "agents relaxed their planes (by up to {by:.3} m of their Δ/2) to what they can reach"
                        ));
                    }
                    if !kept.is_empty() {
                        why.push(format!("agents {kept:?} follow their intents"));
                    }
                    if !why.is_empty() {
                        outcome.status = PlanStatus::Recovering;
                        outcome.relaxation_m = relaxed;
                        outcome.reason = Some(why.join("; "));
                    }
                    outcome.objective =
                        Some(super::horizon::total_cost(&self.cost, &trajectories, &refs));
                    trajectories
                }
            }
            Backend::Distributed(net) => {
                let run = net.solve(
                    &s0,
                    &refs,
                    req.delta_m,
                    &req.obstacles,
                    self.config.neighbour_range_m,
                )?;
                outcome.status = run.status;
                outcome.reason = run.reason;
                outcome.relaxation_m = run.relaxation_m;
                outcome.objective = run.objective;
                outcome.iterations = run.iterations;
                outcome.residuals = run.residuals;
                outcome.timings.per_agent = run.per_agent;
                outcome.timings.solve_ms = max_over(&outcome.timings.per_agent, |t| {
                    t.prediction_ms + t.coordination_ms
                });
                outcome.timings.assembly_ms = max_over(&outcome.timings.per_agent, |t| {
                    t.compute_ms - t.prediction_ms - t.coordination_ms
                });
                run.trajectories
            }
        };
        let plan_positions = positions(&self.model, &trajectories);
        outcome.min_separation = min_separation(&plan_positions);
        outcome.obstacle_clearance_m = obstacle_clearance(&plan_positions, &req.obstacles);
        outcome.agents = trajectories
            .iter()
            .zip(&plan_positions)
            .map(|(t, p)| AgentPlan {
                states: t
                    .states
                    .iter()
                    .map(|s| s.iter().copied().collect())
                    .collect(),
                positions_m: p.clone(),
                inputs: t.inputs.iter().map(|u| [u[0], u[1]]).collect(),
            })
            .collect();
        if outcome.status == PlanStatus::Infeasible
            && let Some(close) = closest_start(&s0, &self.model).filter(|c| c.0 < req.delta_m)
        {
            outcome.reason = Some(format!(
                "agents {} and {} start {:.3} m apart, closer than Δ = {:.3} m",
                close.1, close.2, close.0, req.delta_m
            ));
        }
        let total_s = self.clock.now_s() - t_start;
        outcome.timings.total_ms = total_s * 1e3;
        outcome.timings.cpu_ms = (thread_cpu_s() - cpu_start) * 1e3;
        if total_s > self.config.time_budget_ms * 1e-3 {
            outcome.status = PlanStatus::TimeBudgetExceeded;
            outcome.reason = Some(format!(
                "took {:.1} ms of a {:.1} ms budget",
                total_s * 1e3,
                self.config.time_budget_ms
            ));
        }
        if outcome.is_usable() {
            self.previous = Some(Previous {
                trajectories,
                age_calls: 0,
            });
        } else if let Some(p) = &mut self.previous {
            p.age_calls += 1;
        }
        let _ = n_h;
        Ok(outcome)
    }

    fn check(&self, req: &PlanRequest) -> Result<(), PlanError> {
        let bad = |why: String| Err(PlanError::Request(why));
        if req.agents.len() != self.agents {
            return bad(format!(
                "{} agents in the request, the planner has {}",
                req.agents.len(),
                self.agents
            ));
        }
        if !(req.delta_m.is_finite() && req.delta_m > 0.0) {
            return bad(format!("Δ = {} m is not positive", req.delta_m));
        }
        for (i, a) in req.agents.iter().enumerate() {
            if a.state.len() != self.model.nx() {
                return bad(format!(
                    "agent {i}: state has {} entries, the model {}",
                    a.state.len(),
                    self.model.nx()
                ));
            }
            let numbers = a.state.iter().chain(&a.target_m).chain(&a.applied_input);
            if numbers.clone().any(|v| !v.is_finite()) {
                return bad(format!("agent {i}: non-finite state, target or input"));
            }
        }
        for (n, o) in req.obstacles.iter().enumerate() {
            if o.radius_m.len() != self.config.horizon + 1
                || o.centre_m.len() != self.config.horizon + 1
            {
                return bad(format!(
                    "obstacle {n}: {} radii and {} centres, expected one per step k = 0..={}",
                    o.radius_m.len(),
                    o.centre_m.len(),
                    self.config.horizon
                ));
            }
            let bad_radius = o.radius_m.iter().any(|r| !(r.is_finite() && *r >= 0.0));
            if bad_radius || o.centre_m.iter().flatten().any(|v| !v.is_finite()) {
                return bad(format!(
                    "obstacle {n}: non-finite centre or a negative radius"
                ));
            }
        }
        Ok(())
    }

    /// Shift (in steps) of the previous plan for the coming command, if it still has one.
    fn previous_shift(&self) -> Option<(&Previous, usize)> {
        let prev = self.previous.as_ref()?;
        let shift = prev.age_calls + 1;
        (shift < self.config.horizon).then_some((prev, shift))
    }

    fn fallback(&self, s0: &[DVector<f64>]) -> Fallback {
        // A plan only promises separation over its horizon, and nothing about where it leaves
        // the agents; once half of it is used up, braking now is the safer command.
        let max_shift = self.config.horizon / 2;
        let Some((prev, shift)) = self.previous_shift().filter(|(_, s)| *s <= max_shift) else {
            let why = match &self.previous {
                None => "no previous plan".to_string(),
                Some(p) => format!(
                    "the previous plan is {} periods old (at most {max_shift} of its {} steps are used)",
                    p.age_calls + 1,
                    self.config.horizon
                ),
            };
            return Fallback::hold(self.agents, why);
        };
        for (i, (t, s)) in prev.trajectories.iter().zip(s0).enumerate() {
            let p_pred = self.model.position(&t.states[shift]);
            let p_now = self.model.position(s);
            let dev = (p_pred[0] - p_now[0]).hypot(p_pred[1] - p_now[1]);
            if dev > self.config.fallback_max_deviation_m {
                return Fallback::hold(
                    self.agents,
                    format!(
                        "agent {i} is {dev:.3} m from where the previous plan predicted (limit {} m)",
                        self.config.fallback_max_deviation_m
                    ),
                );
            }
        }
        Fallback {
            kind: FallbackKind::ShiftedPlan { age_steps: shift },
            commands: prev
                .trajectories
                .iter()
                .map(|t| [t.inputs[shift][0], t.inputs[shift][1]])
                .collect(),
            reason: format!("previous plan shifted by {shift} periods, all agents on track"),
        }
    }

    /// The previous plan's positions shifted to start at the new s(0), extended at the end
    /// by propagating its last state with zero input.
    fn shifted_nominal(&self, s0: &[DVector<f64>]) -> Option<Vec<Vec<[f64; 2]>>> {
        let (prev, shift) = self.previous_shift()?;
        let n_h = self.config.horizon;
        let zero = DVector::zeros(self.model.nu());
        Some(
            prev.trajectories
                .iter()
                .zip(s0)
                .map(|(t, s)| {
                    let mut out = vec![self.model.position(s)];
                    let mut last = t.states[n_h].clone();
                    for k in 1..=n_h {
                        if shift + k <= n_h {
                            out.push(self.model.position(&t.states[shift + k]));
                        } else {
                            last = self.model.propagate(&last, &zero);
                            out.push(self.model.position(&last));
                        }
                    }
                    out
                })
                .collect(),
        )
    }
}

/// The closest any plan comes to an obstacle's edge, min over agents, k = 1..N and
/// obstacles of ‖p_i(k) − c‖ − r(k), m (a plan keeping Δ from every obstacle has ≥ Δ); None
/// without obstacles or plans.
fn obstacle_clearance(positions: &[Vec<[f64; 2]>], obstacles: &[PlanObstacle]) -> Option<f64> {
    let mut best: Option<f64> = None;
    for o in obstacles {
        for p in positions {
            for (k, q) in p.iter().enumerate().skip(1) {
                let r = o.radius_m.get(k).copied().unwrap_or(0.0);
                let c = o.centre_at(k);
                let d = (q[0] - c[0]).hypot(q[1] - c[1]) - r;
                best = Some(best.map_or(d, |b: f64| b.min(d)));
            }
        }
    }
    best
}

fn max_over(per_agent: &[AgentTimings], f: impl Fn(&AgentTimings) -> f64) -> f64 {
    per_agent.iter().map(f).fold(0.0, f64::max)
}

/// The closest pair of start positions: (distance, i, j).
fn closest_start(s0: &[DVector<f64>], model: &PlanModel) -> Option<(f64, usize, usize)> {
    let p: Vec<[f64; 2]> = s0.iter().map(|s| model.position(s)).collect();
    let mut best: Option<(f64, usize, usize)> = None;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = (p[i][0] - p[j][0]).hypot(p[i][1] - p[j][1]);
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, i, j));
            }
        }
    }
    best
}
