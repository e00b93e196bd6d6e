//! The live planner link: builds a [`PlanRequest`] each period from the drones' latest
//! estimates and targets, runs the MPC on its own thread ([`super::worker::Worker`], latest
//! wins), and turns each outcome into the velocity references flown during the next period.
//!
//! One-step delay compensation (seed Section 9.1): the request made at tick k carries the
//! command flown during [t_k, t_k+T] (computed at tick k−1); the planner predicts the state at
//! t_k+T and plans from there, so its first input is exactly what is flown from tick k+1. A
//! result that is not back by tick k+1 is a missed deadline: the drones hold (zero velocity)
//! for that period. A result over `mpc.time_budget_ms` is flown as its fallback and counted
//! on its own (`over_budget`), next to the missed deadlines.
//!
//! Virtual time (`--fast`, tests): the mission waits for the result (the machine's speed must
//! not decide the flight), then charges the solve's measured compute to the virtual clock:
//! a solve starts when the request is made or when the previous solve ended, whichever is
//! later, and its plan is usable only if it ended by the tick that collects it — otherwise it
//! is a missed deadline, as it would be in real time. So `--fast` sees the delays a real-time
//! flight would on this machine unloaded. The compute charged is CPU time (thread CPU clock:
//! the centralised solve's, or the distributed front end's plus its slowest agent's, agents
//! running in parallel), so other load on the machine does not change a `--fast` flight; where
//! no CPU clock exists, the wall time. The planner's own time budget and its solver's deadline
//! are measured on the same clock in virtual time ([`crate::plan::ThreadCpuClock`]), so a
//! loaded machine does not cut a solve short that an idle one would finish.
//!
//! The model the planner predicts with is the one of the mode being flown ([`ModeModels`]):
//! the reduced on-board loop (6.9) on board; off board with `[mpc] offboard_loop_model` the
//! off-board LQR loop's ([`crate::model::offboard_loop`]), else (6.9) too, the LQR tracking
//! the plan's states; switching mode (on the floor) switches it.
//!
//! Units: m, m/s, ms for timings; world frame.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Duration;

use crate::plan::continuation::{Continuation, ContinuationKind};
use crate::plan::{
    AgentPlan, AgentRequest, MpcConfig, PlanError, PlanModel, PlanObstacle, PlanOutcome,
    PlanRequest, Planner, SolverKind,
};

use super::worker::Worker;

type Job = Result<PlanOutcome, PlanError>;

/// The compute a solve used, ms (module docs): CPU time, agents in parallel; wall time where
/// there is no CPU clock.
fn compute_ms(o: &PlanOutcome) -> f64 {
    let agents = o
        .timings
        .per_agent
        .iter()
        .map(|a| a.compute_ms)
        .fold(0.0, f64::max);
    let cpu = o.timings.cpu_ms + agents;
    if cpu > 0.0 { cpu } else { o.timings.total_ms }
}

/// The planning model of each flight mode, built once from the profile (an error in words
/// when a mode's model cannot be built: the planner then refuses to run in that mode), and
/// each mode's height loop at the control period for the live model check.
#[derive(Clone, Debug)]
pub struct ModeModels {
    pub onboard: Result<PlanModel, String>,
    pub offboard: Result<PlanModel, String>,
    pub onboard_height: Result<crate::model::DiscreteStateSpace, String>,
    pub offboard_height: Result<crate::model::DiscreteStateSpace, String>,
}

impl ModeModels {
    /// Both models of `profile` at the planner's step `period_s`: (6.9) of the firmware's
    /// loop with the profile's vehicle and gains, and the off-board LQR(I) loop's with its
    /// `[lqr]` settings.
    pub fn new(profile: &crate::profile::Profile, period_s: f64) -> Self {
        use crate::model::height::{offboard_height_loop, onboard_height_loop};
        let v = &profile.vehicle;
        let dt = super::runner::CONTROL_PERIOD_S;
        // On board with the thrust map the profile chooses, linearised at hover.
        let slope = crate::control::ThrustMap::new(profile.lqr.thrust_map, v)
            .slope_n_per_unit(v.hover_thrust_n());
        let onboard_height = onboard_height_loop(v, &profile.firmware, slope)
            .and_then(|m| m.discretise(dt))
            .map_err(|e| e.to_string());
        let offboard_height = crate::control::design(v, &profile.lqr)
            .map_err(|e| e.to_string())
            .and_then(|d| {
                offboard_height_loop(v, &d.solution.k)
                    .and_then(|m| m.discretise(dt))
                    .map_err(|e| e.to_string())
            });
        Self {
            onboard: PlanModel::crazyflie(v, &profile.firmware, period_s)
                .map_err(|e| e.to_string()),
            offboard: PlanModel::crazyflie_offboard(v, &profile.lqr, period_s)
                .map_err(|e| e.to_string()),
            onboard_height,
            offboard_height,
        }
    }

    /// The height loop of `mode` (live model check).
    pub fn height(
        &self,
        mode: crate::profile::FlightMode,
    ) -> &Result<crate::model::DiscreteStateSpace, String> {
        match mode {
            crate::profile::FlightMode::Onboard => &self.onboard_height,
            crate::profile::FlightMode::Offboard => &self.offboard_height,
        }
    }

    /// The model the planner uses in `mode`: off board the LQR loop's only with
    /// `[mpc] offboard_loop_model` (`offboard_loop`), else (6.9).
    pub fn of(
        &self,
        mode: crate::profile::FlightMode,
        offboard_loop: bool,
    ) -> &Result<PlanModel, String> {
        match mode {
            crate::profile::FlightMode::Offboard if offboard_loop => &self.offboard,
            _ => &self.onboard,
        }
    }
}

/// One agent's input to a planning call.
#[derive(Clone, Debug)]
pub struct AgentInput {
    /// Index of the drone in the profile.
    pub drone: usize,
    /// Planning state (model order: x, y, vx, vy, pitch, roll; off board then e_x, e_y).
    pub state: Vec<f64>,
    pub target_m: [f64; 2],
}

/// What the mission gets back at a planner tick.
#[derive(Debug)]
pub struct TickResult {
    /// Velocity reference per agent for the coming period, m/s (drone index, command).
    pub commands: Vec<(usize, [f64; 2])>,
    /// The outcome that produced them, if one came back in time.
    pub outcome: Option<PlanOutcome>,
    /// True if the result was late (or the planner failed): the commands are a hold.
    pub deadline_missed: bool,
    /// The planner thread died (a panic in the solver): the planner cannot run any more.
    pub planner_died: bool,
    /// A planning error (bad request), in words.
    pub error: Option<String>,
    /// Remote agents: drones whose agent has been silent for
    /// [`super::remote::SILENT_LAND_S`] (held until now): land them. With each, how long it
    /// has been silent, s (since the tick whose outcome first said so; the console has sent it
    /// to the others as an obstacle from that tick's request on).
    pub land: Vec<(usize, f64)>,
    /// Remote agents: what the event log should show (refused plans, an agent gone).
    pub notes: Vec<String>,
    /// The period had no usable plan and the drones fly the last plan's checked
    /// continuation ([`crate::plan::continuation`]): where in it, and how long it carries.
    pub fallback: Option<FallbackFlown>,
    /// The planner thread is dead (this tick or before): only the continuation flies.
    pub planner_dead: bool,
}

/// What the drones fly in a period without a usable plan.
#[derive(Clone, Debug, PartialEq)]
pub struct FallbackFlown {
    /// Steps since the last usable plan's p(0) (1 = the first period without one).
    pub step: usize,
    /// Periods in a row without a usable plan (this one included).
    pub periods: u32,
    pub kind: ContinuationKind,
    /// How long the continuation carries the swarm from the plan's p(0), s (`None`: to rest
    /// and for as long as needed).
    pub carry_s: Option<f64>,
    /// When the swarm is at rest on it, s from the plan's p(0).
    pub rest_s: f64,
    /// The smallest pairwise separation it predicts, m.
    pub min_separation_m: Option<f64>,
    /// At rest: the swarm holds where the continuation stopped it.
    pub at_rest: bool,
    /// Beyond the steps it keeps the planned Δ (with its margin) on.
    pub exhausted: bool,
    /// Per drone flown (drone index), its predicted states k = 0.. (from the plan's p(0)),
    /// for the off-board reference.
    pub states: Vec<(usize, Vec<Vec<f64>>)>,
}

/// The planner, its thread and its bookkeeping.
pub struct PlannerLink {
    config: MpcConfig,
    model: PlanModel,
    worker: Option<Worker<PlanRequest, Job>>,
    /// Drone indices of the agents of the current planner, in agent order.
    agents: Vec<usize>,
    /// The request in flight: (id, virtual-clock time it was made).
    pending: Option<(u64, tokio::time::Instant)>,
    /// Virtual time only: when the solver thread is next free, on the virtual clock.
    busy_until: Option<tokio::time::Instant>,
    /// Test-only fault injection: the next solve panics.
    panic_next: Arc<AtomicBool>,
    /// Test-only fault injection: this many next solves are slowed
    /// ([`super::inject::LATE_EXTRA_MS`]).
    late_solves: Arc<AtomicU32>,
    /// The command each agent flies during the coming period.
    applied: Vec<[f64; 2]>,
    solve_ms: Vec<f64>,
    pub calls: u64,
    pub deadline_misses: u64,
    /// Results that came back over the time budget (status `time_budget_exceeded`).
    pub over_budget: u64,
    virtual_time: bool,
    /// Agents in other processes plan instead ([`crate::plan::remote`]).
    remote: Option<Arc<dyn crate::plan::remote::RemoteAgents>>,
    /// Remote agents: since when (virtual-clock instant) each silent drone is silent.
    silent_since: std::collections::HashMap<usize, tokio::time::Instant>,
    /// The last usable plan's checked continuation, the drones it was made for (agent
    /// order) and the steps flown since its p(0).
    flown: Option<(Continuation, Vec<usize>, usize)>,
    /// The last usable plans (drones in agent order, plans, calls since), carried on by a new
    /// planner when the agent set changes.
    carry: Option<(Vec<usize>, Vec<AgentPlan>, usize)>,
    /// Periods in a row without a usable plan.
    late_run: u32,
    /// The planner thread died: no new planner is built, the continuation flies.
    dead: bool,
}

impl PlannerLink {
    /// A link for `config` (its solver may be switched later) and the planning `model`.
    pub fn new(config: MpcConfig, model: PlanModel, virtual_time: bool) -> Self {
        Self {
            config,
            model,
            worker: None,
            agents: Vec::new(),
            pending: None,
            busy_until: None,
            panic_next: Arc::new(AtomicBool::new(false)),
            late_solves: Arc::new(AtomicU32::new(0)),
            applied: Vec::new(),
            solve_ms: Vec::new(),
            calls: 0,
            deadline_misses: 0,
            over_budget: 0,
            virtual_time,
            remote: None,
            silent_since: Default::default(),
            flown: None,
            carry: None,
            late_run: 0,
            dead: false,
        }
    }

    /// Plan with agents in other processes (corridors, what they run) when `remote` is set.
    pub fn with_remote(
        mut self,
        remote: Option<Arc<dyn crate::plan::remote::RemoteAgents>>,
    ) -> Self {
        if remote.is_some() {
            self.config.solver = SolverKind::Corridors;
        }
        self.remote = remote;
        self
    }

    /// Whether remote agents plan.
    pub fn is_remote(&self) -> bool {
        self.remote.is_some()
    }

    pub fn config(&self) -> &MpcConfig {
        &self.config
    }

    pub fn solver(&self) -> SolverKind {
        self.config.solver
    }

    /// The model the planner predicts with.
    pub fn model(&self) -> &PlanModel {
        &self.model
    }

    /// Switch the planning model (the flight mode changed); the next tick builds a new
    /// planner. Returns true if it changed.
    pub fn set_model(&mut self, model: PlanModel) -> bool {
        if self.model == model {
            return false;
        }
        self.model = model;
        self.stop();
        true
    }

    /// Switch the solver; the next tick builds a new planner.
    pub fn set_solver(&mut self, solver: SolverKind) {
        if self.remote.is_some() {
            return; // the agents run corridors
        }
        if self.config.solver != solver {
            self.config.solver = solver;
            self.stop();
        }
    }

    /// Forget the planner (stopped, or the agent set changed).
    pub fn stop(&mut self) {
        self.worker = None;
        self.agents.clear();
        self.pending = None;
        self.busy_until = None;
        self.applied.clear();
        self.flown = None;
        self.carry = None;
        self.late_run = 0;
        self.dead = false;
    }

    /// Test-only fault injection: make the planner's next solve panic on its thread.
    pub fn inject_panic(&self) {
        self.panic_next.store(true, Ordering::SeqCst);
    }

    /// Test-only fault injection: slow the planner's next `solves` solves down by
    /// [`super::inject::LATE_EXTRA_MS`] each (slept in real time; in virtual time charged to
    /// the clock as compute), as an overloaded solver would be.
    pub fn inject_late(&self, solves: u32) {
        self.late_solves.store(solves, Ordering::SeqCst);
    }

    pub fn is_running(&self) -> bool {
        self.worker.is_some()
    }

    /// Period T, s.
    pub fn period_s(&self) -> f64 {
        self.config.period_s
    }

    /// How far after the request its plan's p(0) lies, s: one period with delay
    /// compensation (the plan starts from the state one period ahead), else none.
    pub fn plan_start_s(&self) -> f64 {
        if self.config.delay_compensation {
            self.config.period_s
        } else {
            0.0
        }
    }

    /// Horizon N, steps.
    pub fn horizon(&self) -> usize {
        self.config.horizon
    }

    /// Solve-time percentiles so far (p50, p99), ms.
    pub fn percentiles(&self) -> (f64, f64) {
        let mut v = self.solve_ms.clone();
        if v.is_empty() {
            return (0.0, 0.0);
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        (at(0.5), at(0.99))
    }

    /// One planner tick with the current `inputs` (one per active agent) and the fixed
    /// `obstacles` the agents keep Δ + radius from (radii from the next request's p(0),
    /// [`Self::plan_start_s`]). Returns the commands for the coming period and submits the
    /// next request.
    pub fn tick(
        &mut self,
        inputs: &[AgentInput],
        delta_m: f64,
        obstacles: Vec<PlanObstacle>,
    ) -> TickResult {
        let drones: Vec<usize> = inputs.iter().map(|a| a.drone).collect();
        let mut error = None;
        if self.dead {
            // Nothing plans any more: the last plan's continuation flies (module docs).
            let (commands, fallback) = self.continue_flown(inputs, &drones);
            return TickResult {
                commands: drones.iter().copied().zip(commands).collect(),
                outcome: None,
                deadline_missed: false,
                planner_died: false,
                error: None,
                land: Vec::new(),
                notes: Vec::new(),
                fallback,
                planner_dead: true,
            };
        }
        // Collect the result of the request made one period ago (for the agents it was made
        // for), then, if the agent set changed, build the new planner.
        let now = tokio::time::Instant::now();
        let (mut outcome, missed) = self.collect(now, &mut error);
        if let Some(o) = outcome.as_ref().filter(|o| o.is_usable()) {
            self.carry = Some((self.agents.clone(), o.agents.clone(), 0));
        } else if let Some(c) = &mut self.carry {
            c.2 += 1;
        }
        if drones != self.agents || self.worker.is_none() {
            // New agent set (its shape depends on the number of agents): a drone that left
            // (to land) or joined. Corridor agents (here or in agent processes) rest their
            // safety on what each committed to: the call just collected is still flown by the
            // drones that stay — when it covers every one of them — and the new planner
            // carries on the plans they fly ([`Planner::carry_over`]), so every first intent
            // in the new set is what its drone flies. The centralised and ADMM planners plan
            // everyone afresh each call and need no memory: a call made for the old set is
            // not flown (the drones hold one period) and the new planner starts cold.
            let carries = self.remote.is_some() || self.config.solver == SolverKind::Corridors;
            let keep: Option<Vec<usize>> = drones
                .iter()
                .map(|d| self.agents.iter().position(|a| a == d))
                .collect();
            outcome = match (outcome, &keep) {
                (Some(o), Some(k)) if carries && self.worker.is_some() => o.keep_agents(k),
                _ => None,
            };
            if !carries {
                self.flown = None;
                self.carry = None;
                self.late_run = 0;
            }
            if let Err(e) = self.rebuild(&drones) {
                return TickResult {
                    commands: drones.iter().map(|d| (*d, [0.0; 2])).collect(),
                    outcome: None,
                    deadline_missed: false,
                    planner_died: false,
                    error: Some(e),
                    land: Vec::new(),
                    notes: Vec::new(),
                    fallback: None,
                    planner_dead: false,
                };
            }
        }
        if let Some(o) = &outcome {
            self.solve_ms.push(o.timings.total_ms);
            if o.status == crate::plan::PlanStatus::TimeBudgetExceeded {
                self.over_budget += 1;
            }
        }
        let usable = outcome
            .as_ref()
            .filter(|o| o.is_usable() && o.agents.len() == self.agents.len());
        let mut fallback = None;
        let commands: Vec<[f64; 2]> = if let Some(o) = usable {
            // A usable plan: flown, and its continuation checked for the periods to come.
            self.flown = Some((
                Continuation::build(&self.model, &o.agents, delta_m),
                self.agents.clone(),
                0,
            ));
            self.late_run = 0;
            o.commands()
        } else if self.flown.is_some() {
            let (c, f) = self.continue_flown(inputs, &drones);
            fallback = f;
            c
        } else {
            // No plan flown yet (the first tick, or nothing usable since the planner
            // started): its own fallback if it sent one, else hold.
            self.late_run += 1;
            match &outcome {
                Some(o) if o.fallback.commands.len() == self.agents.len() => o.commands(),
                _ => vec![[0.0; 2]; self.agents.len()],
            }
        };
        if missed {
            self.deadline_misses += 1;
        }
        self.applied = commands.clone();

        // Submit the next request: plan from the state one period ahead, given what is
        // flown until then.
        let req = PlanRequest {
            agents: inputs
                .iter()
                .zip(&self.applied)
                .map(|(a, u)| AgentRequest {
                    state: a.state.clone(),
                    target_m: a.target_m,
                    applied_input: *u,
                })
                .collect(),
            delta_m,
            obstacles,
        };
        let mut planner_died = false;
        if let Some(w) = self.worker.as_mut() {
            if w.is_alive() {
                self.pending = Some((w.submit(req), now));
            } else {
                error = Some(
                    "the planner thread stopped (a solver panic); flying its last plan's checked continuation"
                        .into(),
                );
                planner_died = true;
                self.worker = None;
                self.dead = true;
            }
        }
        // Remote agents: a drone silent for long enough lands (it held until now).
        let mut land = Vec::new();
        let mut notes = Vec::new();
        if let Some(r) = &self.remote {
            notes = r.notes();
            if let Some(o) = &outcome {
                let silent: Vec<usize> = o
                    .silent_agents
                    .iter()
                    .filter_map(|&k| self.agents.get(k).copied())
                    .collect();
                self.silent_since.retain(|d, _| silent.contains(d));
                for d in silent {
                    let since = *self.silent_since.entry(d).or_insert(now);
                    let silent_s = now.duration_since(since).as_secs_f64();
                    if silent_s >= super::remote::SILENT_LAND_S {
                        land.push((d, silent_s));
                    }
                }
            }
        }
        TickResult {
            commands: self.agents.iter().copied().zip(commands).collect(),
            outcome,
            deadline_missed: missed,
            planner_died,
            error,
            land,
            notes,
            fallback,
            planner_dead: self.dead,
        }
    }

    /// The result of the request made one period ago, if it is back in time (virtual time:
    /// its compute charged to the clock, module docs), and whether the deadline was missed.
    fn collect(
        &mut self,
        now: tokio::time::Instant,
        error: &mut Option<String>,
    ) -> (Option<PlanOutcome>, bool) {
        let (Some((id, asked)), Some(worker)) = (self.pending.take(), self.worker.as_ref()) else {
            return (None, false);
        };
        let got = if self.virtual_time {
            let got = worker.wait_for(id, Duration::from_secs(30));
            if let Some(Ok(o)) = &got {
                let start = self.busy_until.map_or(asked, |b| b.max(asked));
                let compute = Duration::from_secs_f64(compute_ms(o).max(0.0) * 1e-3);
                let ready = start + compute;
                self.busy_until = Some(ready);
                if ready > now {
                    None // would not have been back by this tick
                } else {
                    got
                }
            } else {
                got
            }
        } else {
            match worker.try_take() {
                Some((rid, out)) if rid == id => Some(out),
                _ => None,
            }
        };
        self.calls += 1;
        match got {
            Some(Ok(o)) => (Some(o), false),
            Some(Err(e)) => {
                *error = Some(e.to_string());
                (None, true)
            }
            None => (None, true),
        }
    }

    /// A fresh planner on its thread for the agents `drones` (drone indices, agent order),
    /// carrying on the last usable plans of those drones; the continuation flown and the
    /// commands in force stay with their drones.
    fn rebuild(&mut self, drones: &[usize]) -> Result<(), String> {
        let previous_agents = std::mem::take(&mut self.agents);
        let previous_applied = std::mem::take(&mut self.applied);
        self.worker = None;
        self.pending = None;
        self.busy_until = None;
        let mut planner = Planner::new(&self.config, self.model.clone(), drones.len())
            .and_then(|p| match &self.remote {
                Some(r) => p.with_remote(r.clone(), drones.to_vec()),
                None => Ok(p),
            })
            .map_err(|e| e.to_string())?;
        if let Some((planned, plans, age)) = &self.carry {
            let carried: Vec<Option<AgentPlan>> = drones
                .iter()
                .map(|d| {
                    planned
                        .iter()
                        .position(|p| p == d)
                        .and_then(|j| plans.get(j).cloned())
                })
                .collect();
            planner.carry_over(&carried, *age);
        }
        // Virtual time: the budget and the solver's deadline on the planner thread's CPU time,
        // as the compute charged (module docs).
        let mut planner = if self.virtual_time {
            planner.with_clock(Box::new(crate::plan::ThreadCpuClock::default()))
        } else {
            planner
        };
        let panic_next = self.panic_next.clone();
        let late_solves = self.late_solves.clone();
        let virtual_time = self.virtual_time;
        let budget_ms = self.config.time_budget_ms;
        self.worker = Some(Worker::spawn("cfswarm-planner", move |req| {
            if panic_next.swap(false, Ordering::SeqCst) {
                panic!("injected fault: planner panic ({})", super::inject::ENV_VAR);
            }
            let mut out = planner.plan(&req);
            let late = late_solves
                .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1))
                .is_ok();
            if late && let Ok(o) = &mut out {
                let extra_ms = super::inject::LATE_EXTRA_MS;
                if !virtual_time {
                    std::thread::sleep(Duration::from_secs_f64(extra_ms * 1e-3));
                }
                o.timings.total_ms += extra_ms;
                o.timings.cpu_ms += extra_ms;
                if o.timings.total_ms > budget_ms {
                    o.status = crate::plan::PlanStatus::TimeBudgetExceeded;
                    o.reason = Some(format!(
                        "took {:.1} ms of a {budget_ms:.1} ms budget (injected)",
                        o.timings.total_ms
                    ));
                }
            }
            out
        }));
        self.applied = drones
            .iter()
            .map(|d| {
                previous_agents
                    .iter()
                    .position(|a| a == d)
                    .and_then(|j| previous_applied.get(j).copied())
                    .unwrap_or([0.0; 2])
            })
            .collect();
        self.agents = drones.to_vec();
        Ok(())
    }

    /// One period without a usable plan: every drone flies its step of the last plan's
    /// continuation, with the position feedback that keeps it on the predicted path
    /// ([`Continuation::command_with_feedback`]); a drone the plan did not have holds.
    fn continue_flown(
        &mut self,
        inputs: &[AgentInput],
        drones: &[usize],
    ) -> (Vec<[f64; 2]>, Option<FallbackFlown>) {
        self.late_run += 1;
        let Some((c, planned, k)) = self.flown.as_mut() else {
            return (vec![[0.0; 2]; drones.len()], None);
        };
        *k += 1;
        let pi = self.model.position_index();
        let mut states = Vec::new();
        let commands = inputs
            .iter()
            .map(|a| match planned.iter().position(|d| *d == a.drone) {
                Some(j) => {
                    let p = [
                        a.state.get(pi[0]).copied().unwrap_or(0.0),
                        a.state.get(pi[1]).copied().unwrap_or(0.0),
                    ];
                    states.push((a.drone, c.state_rows(j)));
                    c.command_with_feedback(&self.model, j, *k, p)
                }
                None => [0.0; 2],
            })
            .collect();
        let fallback = FallbackFlown {
            step: *k,
            periods: self.late_run,
            kind: c.kind,
            carry_s: c.carry_s(),
            rest_s: c.rest_s(),
            min_separation_m: c.min_separation_m,
            at_rest: *k >= c.rest_step,
            exhausted: c.exhausted_at(*k),
            states,
        };
        (commands, Some(fallback))
    }
}
