//! One agent of the fully decentralised ADMM (Algorithm 1, with Modification 1 of the seed's
//! reference [24]: the separation is re-linearised around the newest predictions in every
//! iteration). The agent owns its prediction QP (7.6)/(7.7), its coordination QPs (7.8)/(7.9),
//! its multipliers and copies; it learns about neighbours only from their messages.
//!
//! Per iteration: prediction → communication I (send p_i, receive p_j) → linearisation →
//! coordination → mediation (7.4) → communication II (send λ_{i→j}, w_{i→j}; receive
//! λ_{j→i}, w_{j→i}). An agent stops when its own and its neighbours' residuals are within
//! tolerance, at the iteration cap, or when another iteration would not fit the budget; a
//! stopping agent sends `Final` so that neighbours stop waiting for it and keep its last
//! messages. Between calls everything is shifted one step (warm start). The copies are
//! separated by Δ + 2√2·tol (tol = `admm_primal_tol_m`), so that predictions within the primal
//! tolerance of their copies keep Δ. With the corridor guard (`super`) the prediction QP is
//! the agent's corridor QP with the ADMM terms, and a call starts with an exchange of
//! intents. Positions in m.

use std::collections::{BTreeMap, HashMap};
use std::sync::mpsc::{Receiver, Sender};
use std::time::Instant;

use super::super::collision::{PairGeometry, linearise_pair, obstacle_rows};
use super::super::config::{AdmmGuard, MpcConfig};
use super::super::corridor::{
    AgentStatus, Consensus, CorridorAgent, CorridorMessage, pair_normals,
};
use super::super::cputime::thread_cpu_s;
use super::super::horizon::{self, HalfPlane, HorizonQp, HorizonShape, ObstacleRow, Trajectory};
use super::super::model::{PlanCost, PlanModel};
use super::coordination::CoordinationQp;
use super::mailbox::{Control, Mailbox, Phase};
use super::messages::{
    AgentReport, CallSetup, Envelope, LocalResidual, Path, PeerBody, StopReason,
};
use crate::plan::PlanError;

/// Guarded, a pair coordinates (takes part in each other's ADMM iterations) when its intents
/// come within Δ + this at some step, m; farther pairs are kept apart by their planes alone.
const COORDINATION_MARGIN_M: f64 = 0.2;

/// What agent i keeps about neighbour j.
struct PeerState {
    /// λ_{i→j}, w_{i→j}: this agent's multiplier and proposal for j.
    lambda_out: Path,
    w_out: Path,
    /// λ_{j→i}, w_{j→i}: j's multiplier and proposal for this agent.
    lambda_in: Path,
    w_in: Path,
    /// p_j, j's latest predicted positions.
    p: Path,
    /// j's start position p_j(0) and target, m.
    start_m: [f64; 2],
    target_m: [f64; 2],
    frozen: bool,
    converged: bool,
    /// Guarded: the normals of the pair's corridor planes this call (k = 1..N), along which
    /// the copies are kept apart.
    normals: Option<Vec<[f64; 2]>>,
}

pub(crate) struct Agent {
    id: usize,
    model: PlanModel,
    cost: PlanCost,
    config: MpcConfig,
    prediction: Box<dyn HorizonQp>,
    /// The obstacle rows the prediction QP's pattern holds.
    obstacle_pattern: Vec<ObstacleRow>,
    coordination: HashMap<usize, CoordinationQp>,
    /// u_max·L(k), k = 1..N.
    reach_m: Vec<f64>,
    lambda_self: Path,
    w_self: Path,
    peers: BTreeMap<usize, PeerState>,
    warm: bool,
    mail: Mailbox,
    /// The corridor guard ([`AdmmGuard::Corridors`]): the agent's corridor planner, whose QP
    /// is the prediction QP (7.6) with the corridor's planes; `None` for the seed's ADMM.
    guard: Option<CorridorAgent>,
    /// The guard's latest prediction in this call (plan and how it met the planes).
    guarded: Option<(Trajectory, AgentStatus)>,
}

/// Time spent per activity in one call, s: CPU time for the work, wall time for waiting.
#[derive(Default)]
struct Clocks {
    prediction: f64,
    coordination: f64,
    waiting: f64,
}

impl Agent {
    pub(crate) fn new(
        id: usize,
        model: &PlanModel,
        cost: &PlanCost,
        config: &MpcConfig,
        inbox: Receiver<Envelope>,
        outbox: Vec<Sender<Envelope>>,
    ) -> Result<Self, PlanError> {
        let prediction = Self::prediction_qp(model, cost, config, Vec::new())?;
        let n_h = config.horizon;
        Ok(Self {
            id,
            model: model.clone(),
            cost: cost.clone(),
            config: config.clone(),
            prediction,
            obstacle_pattern: Vec::new(),
            coordination: HashMap::new(),
            reach_m: model.reach_per_unit_input(n_h)[1..]
                .iter()
                .map(|l| l * config.u_max_mps)
                .collect(),
            lambda_self: vec![[0.0; 2]; n_h],
            w_self: vec![[0.0; 2]; n_h],
            peers: BTreeMap::new(),
            warm: false,
            mail: Mailbox::new(id, inbox, outbox),
            guard: (config.admm_guard == AdmmGuard::Corridors)
                .then(|| CorridorAgent::new(id, model, cost, config)),
            guarded: None,
        })
    }

    /// The prediction QP (one agent) with room for `obstacle_rows`.
    fn prediction_qp(
        model: &PlanModel,
        cost: &PlanCost,
        config: &MpcConfig,
        obstacle_rows: Vec<ObstacleRow>,
    ) -> Result<Box<dyn HorizonQp>, PlanError> {
        let shape = HorizonShape {
            agents: 1,
            horizon: config.horizon,
            rows: Vec::new(),
            obstacle_rows,
            arena: config.arena,
            u_max: config.u_max_mps,
            time_limit_s: config.time_budget_ms * 1e-3,
        };
        horizon::build(config.formulation, model, cost, shape)
    }

    /// The call's fixed obstacles as rows of the agent's own prediction QP (7.6): a local
    /// constraint on p_i like the arena, linearised once per call around the agent's free
    /// response (`collision::obstacle_rows`); rebuilds the QP when the rows' pattern changes.
    fn set_obstacles(&mut self, setup: &CallSetup) -> Result<(), StopReason> {
        let n_h = self.config.horizon;
        let mut s = setup.s0.clone();
        let mut free = vec![self.model.position(&s)];
        for _ in 0..n_h {
            s = self.model.a_d() * &s;
            free.push(self.model.position(&s));
        }
        let reach: Vec<f64> = std::iter::once(0.0)
            .chain(self.reach_m.iter().copied())
            .collect();
        let mut rows = Vec::new();
        for (n, o) in setup.obstacles.iter().enumerate() {
            let around = obstacle_rows(
                &free,
                &free,
                setup.target_m,
                o,
                setup.delta_m,
                &reach,
                self.id,
                usize::MAX / 2 + n,
            );
            rows.extend(
                around
                    .into_iter()
                    .map(|(k, h, _)| (ObstacleRow { i: 0, k }, h)),
            );
        }
        let pattern: Vec<ObstacleRow> = rows.iter().map(|r| r.0).collect();
        if pattern != self.obstacle_pattern {
            self.prediction =
                Self::prediction_qp(&self.model, &self.cost, &self.config, pattern.clone())
                    .map_err(|_| StopReason::PredictionFailed { infeasible: false })?;
            self.obstacle_pattern = pattern;
        }
        for (n, (_, h)) in rows.into_iter().enumerate() {
            self.prediction.set_obstacle(n, Some(h));
        }
        Ok(())
    }

    /// The agent's thread body: serve calls until shut down.
    pub(crate) fn run(mut self, reports: Sender<AgentReport>) {
        while let Control::Start(setup) = self.mail.next_control() {
            let report = self.serve(setup);
            if reports.send(report).is_err() {
                return;
            }
        }
    }

    fn serve(&mut self, setup: CallSetup) -> AgentReport {
        let cpu0 = thread_cpu_s();
        if setup.cold {
            self.warm = false;
            // A new mission: the guard forgets its committed plan too.
            if let Some(guard) = self.guard.as_mut() {
                guard.reset();
            }
        }
        let mut clocks = Clocks::default();
        let mut report = AgentReport {
            agent: self.id,
            call: setup.call,
            trajectory: None,
            iterations: 0,
            stop: StopReason::Cap,
            closest_m: f64::INFINITY,
            closest_to: None,
            residuals: Vec::new(),
            prediction_s: 0.0,
            coordination_s: 0.0,
            compute_s: 0.0,
            waiting_s: 0.0,
            guard: None,
        };
        self.guarded = None;
        // The budget runs from when the network started the call, not from when this
        // thread got the processor (25 agents on two cores start tens of ms apart).
        report.stop = match self.iterate(&setup, &mut clocks, &mut report, setup.started) {
            Ok(stop) => stop,
            Err(stop) => stop,
        };
        // Neighbours may still wait for this agent (it stopped early, or they are new and it
        // failed before learning of them): tell every neighbour of this call it is done.
        for &j in &setup.neighbours {
            self.mail.send(j, report.iterations, PeerBody::Final);
        }
        let planned = if let Some(guard) = self.guard.as_mut() {
            // The agent's own check of its last prediction against its corridor (the planes
            // against every neighbour's intent); the intent when it fails or none was found.
            let result = guard.conclude(self.guarded.take(), 0.0, cpu0);
            report.guard = Some(result.status);
            result.trajectory
        } else if !matches!(report.stop, StopReason::PredictionFailed { .. }) {
            Some(self.prediction.trajectory(0))
        } else {
            None
        };
        if let Some(traj) = planned {
            // The agent judges its own plan against what its neighbours sent last.
            for (&j, peer) in &self.peers {
                for (k, (s, q)) in traj.states[1..].iter().zip(&peer.p).enumerate() {
                    let p = self.model.position(s);
                    let d = (p[0] - q[0]).hypot(p[1] - q[1]);
                    if d < report.closest_m {
                        report.closest_m = d;
                        report.closest_to = Some((j, k + 1));
                    }
                }
            }
            report.trajectory = Some(traj);
        } else {
            self.warm = false;
        }
        report.prediction_s = clocks.prediction;
        report.coordination_s = clocks.coordination;
        report.waiting_s = clocks.waiting;
        report.compute_s = thread_cpu_s() - cpu0;
        report
    }

    /// Runs the iterations; `Err` carries an early stop that is not convergence.
    fn iterate(
        &mut self,
        setup: &CallSetup,
        clocks: &mut Clocks,
        report: &mut AgentReport,
        t0: Instant,
    ) -> Result<StopReason, StopReason> {
        let n_h = self.config.horizon;
        let rho = self.config.rho;
        let (intents, coordinate, own_intent) = if self.guard.is_some() {
            let (own, intents) = self.exchange_intents(setup, clocks)?;
            // Guarded, the planes keep every pair that can meet apart; only pairs whose
            // intents come within Δ + COORDINATION_MARGIN_M coordinate their plans (the same
            // test on the same two intents: the sets are symmetric).
            let close = |m: &CorridorMessage| {
                own.intent_m.iter().zip(&m.intent_m).any(|(p, q)| {
                    (p[0] - q[0]).hypot(p[1] - q[1]) < setup.delta_m + COORDINATION_MARGIN_M
                })
            };
            let coordinate: Vec<usize> = intents
                .iter()
                .filter(|(_, m)| close(m))
                .map(|(&j, _)| j)
                .collect();
            (intents, coordinate, Some(own))
        } else {
            self.set_obstacles(setup)?;
            self.prediction.set_initial(0, &setup.s0);
            self.prediction.set_reference(0, &setup.reference);
            (BTreeMap::new(), setup.neighbours.clone(), None)
        };

        if coordinate.is_empty() || !self.warm {
            // Alone, or a cold start: the agent's own problem without ADMM terms.
            self.set_consensus(0.0, &vec![[0.0; 2]; n_h]);
            let p = self.predict(clocks)?;
            if coordinate.is_empty() {
                self.peers.clear();
                self.warm = false;
                return Ok(StopReason::Alone);
            }
            self.lambda_self = vec![[0.0; 2]; n_h];
            self.w_self = p;
            self.peers.clear();
        } else {
            shift(&mut self.lambda_self);
            shift(&mut self.w_self);
        }
        self.warm = true;
        // Neighbour bookkeeping: drop those out of range, shift the rest, add newcomers.
        self.peers.retain(|j, _| coordinate.contains(j));
        for peer in self.peers.values_mut() {
            for path in [
                &mut peer.lambda_out,
                &mut peer.w_out,
                &mut peer.lambda_in,
                &mut peer.w_in,
                &mut peer.p,
            ] {
                shift(path);
            }
            peer.frozen = false;
            peer.converged = false;
        }
        for &j in &coordinate {
            let peer = self.peers.entry(j).or_insert_with(|| PeerState {
                lambda_out: vec![[0.0; 2]; n_h],
                w_out: vec![[0.0; 2]; n_h],
                lambda_in: vec![[0.0; 2]; n_h],
                w_in: self.w_self.clone(),
                p: vec![[0.0; 2]; n_h],
                start_m: [0.0; 2],
                target_m: [0.0; 2],
                frozen: false,
                converged: false,
                normals: None,
            });
            // With the guard, what j sent before iteration 1 is what it will fly if nothing
            // changes: the first linearisation is around it.
            peer.normals = None;
            if let Some(m) = intents.get(&j) {
                peer.p = m.intent_m[1..].to_vec();
                peer.start_m = m.intent_m[0];
                peer.target_m = m.target_m;
                if let Some(own) = &own_intent {
                    peer.normals = Some(pair_normals(
                        &own.intent_m,
                        &m.intent_m,
                        own.target_m,
                        m.target_m,
                        setup.delta_m,
                        self.id,
                        j,
                    ));
                }
            }
        }
        let n_peers = self.peers.len();
        // Tightened Δ for the copies: once max |p − w| ≤ tol per axis for both agents of a
        // pair, ‖p_i − p_j‖ ≥ ‖w_i − w_{i→j}‖ − 2√2·tol ≥ Δ. Guarded, the planes keep Δ and
        // the copies need no tightening: with it the copies of an agent between two parked
        // neighbours 0.676 m apart (2Δ = 0.66 m) could not pass the gap its corridor allows,
        // and the consensus held it 1.2 m short for good (`cfswarm plan --generate
        // random:50,seed=7 --mpc 450 --solver distributed`, agent 14).
        let delta_c = if self.guard.is_some() {
            setup.delta_m
        } else {
            setup.delta_m + 2.0 * std::f64::consts::SQRT_2 * self.config.admm_primal_tol_m
        };
        let mut last_iteration_s = 0.0;
        for t in 1..=self.config.admm_max_iterations {
            let t_iter = Instant::now();
            if t > 1 && t0.elapsed().as_secs_f64() + last_iteration_s > setup.budget_s {
                // `last_iteration_s` is the longest iteration so far: on a loaded machine
                // one iteration's wall time varies with the scheduling of the others.
                return Err(StopReason::Budget);
            }
            report.iterations = t;

            // 1. prediction (7.6): c = ρ(1 + |N_i|)/2 on ‖p‖², linear term
            //    λ_i − ρw_i + Σ_j (λ_{j→i} − ρw_{j→i}).
            let linear: Path = (0..n_h)
                .map(|k| {
                    std::array::from_fn(|axis| {
                        let own = self.lambda_self[k][axis] - rho * self.w_self[k][axis];
                        let proposed: f64 = self
                            .peers
                            .values()
                            .map(|peer| peer.lambda_in[k][axis] - rho * peer.w_in[k][axis])
                            .sum();
                        own + proposed
                    })
                })
                .collect();
            self.set_consensus(rho * (1 + n_peers) as f64 / 2.0, &linear);
            let p_i = self.predict(clocks)?;

            // 2. communication I.
            let sent = p_i.clone();
            let (start_m, target_m) = (self.model.position(&setup.s0), setup.target_m);
            self.broadcast(t, || PeerBody::Positions {
                p: sent.clone(),
                start_m,
                target_m,
            });
            for (j, body) in self.gather(t, Phase::Positions, clocks) {
                if let (
                    Some(peer),
                    PeerBody::Positions {
                        p,
                        start_m,
                        target_m,
                    },
                ) = (self.peers.get_mut(&j), body)
                {
                    peer.p = p;
                    peer.start_m = start_m;
                    peer.target_m = target_m;
                }
            }

            // 3.–4. linearisation around (p_i, p_j) and coordination (7.8)/(7.9).
            let t_coord = thread_cpu_s();
            let qp = match self.coordination.entry(n_peers) {
                std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::hash_map::Entry::Vacant(e) => {
                    let qp =
                        CoordinationQp::new(n_h, n_peers, rho, self.config.time_budget_ms * 1e-3)
                            .map_err(|_| StopReason::PredictionFailed { infeasible: false })?;
                    e.insert(qp)
                }
            };
            qp.set_target(0, &self.lambda_self, &p_i, rho);
            for (s, (&j, peer)) in self.peers.iter().enumerate() {
                qp.set_target(s + 1, &peer.lambda_out, &peer.p, rho);
                let geometry = PairGeometry {
                    delta_m: delta_c,
                    goal_m: [
                        setup.target_m[0] - peer.target_m[0],
                        setup.target_m[1] - peer.target_m[1],
                    ],
                    start_m: [start_m[0] - peer.start_m[0], start_m[1] - peer.start_m[1]],
                    // Every iteration: the copies are re-linearised each time (Modification 1)
                    // and both agents of a pair turn the same way, which is what lets ADMM
                    // agree on a side instead of stalling head-on.
                    turn_blocked: true,
                    reach_m: &self.reach_m,
                };
                if let Some(normals) = &peer.normals {
                    // Guarded: along the corridor planes' normals, so that the copies pass on
                    // the side the predictions' corridors allow.
                    for (k, &eta) in normals.iter().enumerate() {
                        qp.set_separation(s, k + 1, HalfPlane { eta, l: delta_c });
                    }
                } else {
                    let rows = linearise_pair(&p_i, &peer.p, &geometry, self.id, j);
                    for (k, row) in rows.into_iter().enumerate() {
                        qp.set_separation(s, k + 1, row);
                    }
                }
            }
            let solved = qp.solve().map(|r| r.status.has_solution()).unwrap_or(false);
            let mut res = LocalResidual::default();
            if solved {
                let w_i = qp.block(0);
                res.dual = res.dual.max(rho * max_diff(&w_i, &self.w_self));
                self.w_self = w_i;
                for (s, peer) in self.peers.values_mut().enumerate() {
                    let w = qp.block(s + 1);
                    res.dual = res.dual.max(rho * max_diff(&w, &peer.w_out));
                    peer.w_out = w;
                }
            } else {
                // No new copies: report an unconverged iteration.
                res.dual = f64::INFINITY;
            }
            clocks.coordination += thread_cpu_s() - t_coord;

            // 5. mediation (7.4).
            res.primal_m = res.primal_m.max(max_diff(&p_i, &self.w_self));
            axpy(&mut self.lambda_self, rho, &p_i, &self.w_self);
            for peer in self.peers.values_mut() {
                res.primal_m = res.primal_m.max(max_diff(&peer.p, &peer.w_out));
                axpy(&mut peer.lambda_out, rho, &peer.p, &peer.w_out);
            }
            report.residuals.push(res);
            let converged = res.primal_m <= self.config.admm_primal_tol_m
                && res.dual <= self.config.admm_dual_tol;

            // 6. communication II.
            let proposals: Vec<(usize, Path, Path)> = self
                .peers
                .iter()
                .filter(|(_, p)| !p.frozen)
                .map(|(&j, p)| (j, p.lambda_out.clone(), p.w_out.clone()))
                .collect();
            for (j, lambda, w) in proposals {
                self.mail.send(
                    j,
                    t,
                    PeerBody::Proposal {
                        lambda,
                        w,
                        converged,
                    },
                );
            }
            for (j, body) in self.gather(t, Phase::Proposals, clocks) {
                if let (
                    Some(peer),
                    PeerBody::Proposal {
                        lambda,
                        w,
                        converged,
                    },
                ) = (self.peers.get_mut(&j), body)
                {
                    peer.lambda_in = lambda;
                    peer.w_in = w;
                    peer.converged = converged;
                }
            }
            last_iteration_s = last_iteration_s.max(t_iter.elapsed().as_secs_f64());
            if converged && self.peers.values().all(|p| p.frozen || p.converged) {
                return Ok(StopReason::Converged);
            }
        }
        Ok(StopReason::Cap)
    }

    /// Guarded: sends this call's intent (the committed plan shifted one period) to every
    /// neighbour, collects theirs, and builds the corridor the predictions keep. Its own
    /// intent and the neighbours', by sender.
    fn exchange_intents(
        &mut self,
        setup: &CallSetup,
        clocks: &mut Clocks,
    ) -> Result<(CorridorMessage, BTreeMap<usize, CorridorMessage>), StopReason> {
        let failed = StopReason::PredictionFailed { infeasible: false };
        let guard = self.guard.as_mut().ok_or(failed)?;
        let own = guard.intent(setup.call, &setup.s0, &setup.reference);
        for &j in &setup.neighbours {
            self.mail.send(j, 0, PeerBody::Intent(own.clone()));
        }
        let t_wait = Instant::now();
        let got = self.mail.gather(&setup.neighbours, 0, Phase::Intents);
        clocks.waiting += t_wait.elapsed().as_secs_f64();
        let intents: BTreeMap<usize, CorridorMessage> = got
            .messages
            .into_iter()
            .filter_map(|(j, body)| match body {
                PeerBody::Intent(m) if m.from == j => Some((j, m)),
                _ => None,
            })
            .collect();
        let inbox: Vec<CorridorMessage> = intents.values().cloned().collect();
        let t = thread_cpu_s();
        let guard = self.guard.as_mut().ok_or(failed)?;
        guard
            .prepare(setup.call, &inbox, setup.delta_m, &setup.obstacles)
            .map_err(|_| failed)?;
        clocks.prediction += thread_cpu_s() - t;
        Ok((own, intents))
    }

    /// The ADMM terms of the prediction (7.6): c‖p‖² and ℓ(k)ᵀp(k), k = 1..N.
    fn set_consensus(&mut self, weight: f64, linear: &[[f64; 2]]) {
        if let Some(guard) = self.guard.as_mut() {
            guard.set_consensus(Consensus {
                weight,
                linear: linear.to_vec(),
            });
        } else {
            self.prediction.set_position_weight(0, weight);
            for (k, l) in linear.iter().enumerate() {
                self.prediction.set_position_linear(0, k + 1, *l);
            }
        }
    }

    /// Solves the prediction QP and returns p_i(1..N). Guarded, a failed solve leaves the
    /// last prediction of the call (or the intent) to fly: [`StopReason::Fallback`].
    fn predict(&mut self, clocks: &mut Clocks) -> Result<Path, StopReason> {
        if let Some(guard) = self.guard.as_mut() {
            let t = thread_cpu_s();
            let mut qp_s = 0.0;
            let found = guard.predict(&mut qp_s);
            clocks.prediction += thread_cpu_s() - t;
            return match found {
                Ok(Some((traj, status))) => {
                    let p = traj.states[1..]
                        .iter()
                        .map(|s| self.model.position(s))
                        .collect();
                    self.guarded = Some((traj, status));
                    Ok(p)
                }
                Ok(None) | Err(_) => Err(StopReason::Fallback),
            };
        }
        let t = thread_cpu_s();
        let res = self.prediction.solve();
        clocks.prediction += thread_cpu_s() - t;
        match res {
            Ok(r) if r.status.has_solution() => {
                let traj = self.prediction.trajectory(0);
                Ok(traj.states[1..]
                    .iter()
                    .map(|s| self.model.position(s))
                    .collect())
            }
            Ok(r) => Err(StopReason::PredictionFailed {
                infeasible: r.status == super::super::qp::QpStatus::Infeasible,
            }),
            Err(_) => Err(StopReason::PredictionFailed { infeasible: false }),
        }
    }

    /// Sends `body()` to every neighbour that is still iterating.
    fn broadcast(&self, iteration: u32, body: impl Fn() -> PeerBody) {
        for (&j, peer) in &self.peers {
            if !peer.frozen {
                self.mail.send(j, iteration, body());
            }
        }
    }

    /// Collects iteration `t`'s `phase` message from every neighbour still iterating;
    /// neighbours that stopped are frozen (their last messages stand).
    fn gather(&mut self, t: u32, phase: Phase, clocks: &mut Clocks) -> Vec<(usize, PeerBody)> {
        let t_wait = Instant::now();
        let from: Vec<usize> = self
            .peers
            .iter()
            .filter(|(_, p)| !p.frozen)
            .map(|(&j, _)| j)
            .collect();
        let got = self.mail.gather(&from, t, phase);
        for j in got.stopped {
            if let Some(p) = self.peers.get_mut(&j) {
                p.frozen = true;
            }
        }
        clocks.waiting += t_wait.elapsed().as_secs_f64();
        got.messages
    }
}

/// Shifts a path one step towards the present, repeating the last entry.
fn shift(path: &mut Path) {
    if path.len() > 1 {
        path.remove(0);
        let last = path[path.len() - 1];
        path.push(last);
    }
}

/// max_k max_axis |a − b|.
fn max_diff(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
        .fold(0.0, f64::max)
}

/// λ ← λ + ρ(p − w).
fn axpy(lambda: &mut [[f64; 2]], rho: f64, p: &[[f64; 2]], w: &[[f64; 2]]) {
    for ((l, p), w) in lambda.iter_mut().zip(p).zip(w) {
        l[0] += rho * (p[0] - w[0]);
        l[1] += rho * (p[1] - w[1]);
    }
}
