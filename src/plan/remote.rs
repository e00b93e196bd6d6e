//! The planner's door to agents that run in other processes (or on other machines): the
//! corridor planner's phase 1 and phase 2 (see [`super::corridor`]) done by one agent per
//! drone elsewhere, the console's [`super::Planner`] keeping what it does in-process —
//! delay compensation, the shifted-plan fallback, the time budget and the outcome.
//!
//! The planner hands a [`RemoteCall`] (the period's delay-compensated start states, targets,
//! Δ and obstacles, in agent order) to a [`RemoteAgents`] implementation (Zenoh:
//! `crate::net::console`), which returns, per agent, the plan its agent sent back before the
//! deadline, or `None` for a silent agent. [`CorridorPeer`] is what an agent process runs per
//! drone: the same [`super::corridor`] agent the in-process network runs, with its messages
//! as plain data.
//!
//! Units: SI; states in the planning model's order (x, y m; vx, vy m/s; pitch, roll rad);
//! positions in m, world frame; times in ms.

use std::time::Instant;

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use super::PlanError;
use super::config::MpcConfig;
use super::corridor::{CorridorAgent, CorridorMessage, PeerStatus};
use super::model::{PlanCost, PlanModel};
use super::planner::PlanObstacle;

/// One planning call for the remote agents.
#[derive(Clone, Debug)]
pub struct RemoteCall {
    /// Increasing call number of this planner (agents drop older ones).
    pub call: u64,
    /// Profile indices of the drones, in agent order.
    pub drones: Vec<usize>,
    /// Start state s(0) per agent (delay compensated), model order.
    pub s0: Vec<Vec<f64>>,
    /// Target per agent, m.
    pub target_m: Vec<[f64; 2]>,
    /// Δ the plans keep, m.
    pub delta_m: f64,
    /// Fixed obstacles every agent keeps Δ + their radius from.
    pub obstacles: Vec<PlanObstacle>,
    /// Plans not back by this instant are silent.
    pub deadline: Instant,
    /// Horizon N, steps, and period T, s.
    pub horizon: usize,
    pub period_s: f64,
    /// Per agent, the positions p(0..=N) it flies if its agent is silent in this call: its
    /// last flown plan shifted one period (`None`: it has none, and holds — brakes to rest
    /// from s(0)). The door sends a silent drone to the others as an obstacle along this path.
    pub continuing_m: Vec<Option<Vec<[f64; 2]>>>,
}

/// What an agent's plan said about how it was found.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum RemoteStatus {
    /// Inside its corridor.
    Solved,
    /// Planes relaxed by up to `by_m` to what the agent can reach.
    Relaxed { by_m: f64 },
    /// The solve failed; the plan is the agent's intent.
    KeptIntent,
    /// No plan and no intent (first period): the trajectory is empty.
    Failed,
}

/// One agent's plan for one call.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RemotePlan {
    pub status: RemoteStatus,
    /// s(k), k = 0..=N, model order.
    pub states: Vec<Vec<f64>>,
    /// u(k), k = 0..N−1, m/s.
    pub inputs: Vec<[f64; 2]>,
    /// The agent's QP time, ms.
    pub qp_ms: f64,
    /// The agent's compute for this period (both phases), ms.
    pub compute_ms: f64,
    /// The agent heard this many of the other agents' intents for this period (it plans with
    /// what it has: a missing intent is a neighbour it cannot plan around).
    pub heard: usize,
    /// … of this many.
    pub expected: usize,
    /// Of the intents it did not hear, this many it planned around as the neighbour's last
    /// plan shifted on by the periods since ([`intent_from_plan`]): what the console flies a
    /// drone whose agent falls silent.
    #[serde(default)]
    pub assumed: usize,
}

impl RemotePlan {
    /// The plan as a trajectory, if its shape fits `model` and `horizon` and it is finite.
    pub(crate) fn trajectory(
        &self,
        model: &PlanModel,
        horizon: usize,
    ) -> Option<super::horizon::Trajectory> {
        let fits = self.states.len() == horizon + 1
            && self.inputs.len() == horizon
            && self.states.iter().all(|x| x.len() == model.nx())
            && model.nu() == 2
            && self.states.iter().flatten().all(|v| v.is_finite())
            && self.inputs.iter().flatten().all(|v| v.is_finite());
        fits.then(|| super::horizon::Trajectory {
            states: self
                .states
                .iter()
                .map(|x| DVector::from_column_slice(x))
                .collect(),
            inputs: self
                .inputs
                .iter()
                .map(|u| DVector::from_column_slice(u))
                .collect(),
        })
    }
}

/// The intent a drone *would* have sent `periods` periods (≥ 1) after `plan`'s: its plan
/// shifted that many periods (the corridor intent rule, [`super::corridor`], applied while it
/// is silent). This is also exactly what the console flies a drone whose agent falls silent
/// after a usable plan ([`super::Planner`]): the plan it committed to, on to its end, then
/// braking to rest along its path, as (6.9) with zero velocity input — so the agents that do
/// not hear the silent drone plan around where it really goes, and both sides of every plane
/// still agree.
pub fn intent_from_plan(
    model: &PlanModel,
    from: usize,
    period: u64,
    plan: &RemotePlan,
    target_m: [f64; 2],
    horizon: usize,
    periods: usize,
) -> Option<CorridorMessage> {
    let mut shifted = plan.trajectory(model, horizon)?;
    for _ in 0..periods.max(1) {
        shifted = super::corridor::shift_plan(model, &shifted);
    }
    Some(CorridorMessage {
        from,
        period,
        intent_m: shifted.states.iter().map(|s| model.position(s)).collect(),
        target_m,
    })
}

/// The answers of one call, in agent order.
pub struct RemoteAnswers {
    /// The plan per agent, `None` for an agent that did not answer in time.
    pub plans: Vec<Option<RemotePlan>>,
    /// Words for the outcome when some agents are silent (which agent, which drones).
    pub silent_reason: Option<String>,
}

/// Agents that plan elsewhere. Called on the planner thread; blocks at most until the
/// call's deadline.
pub trait RemoteAgents: Send + Sync {
    fn solve(&self, call: &RemoteCall) -> Result<RemoteAnswers, PlanError>;
    /// What happened since the last call that the event log should show (refused plans, an
    /// agent gone), in words; drained.
    fn notes(&self) -> Vec<String> {
        Vec::new()
    }
}

/// One drone's corridor agent, as an agent process runs it: phase 1 ([`Self::intent`]) and
/// phase 2 ([`Self::plan`]) of [`super::corridor`], messages as plain data.
pub struct CorridorPeer {
    agent: CorridorAgent,
    model: PlanModel,
    index: usize,
}

impl CorridorPeer {
    /// Agent number `index` (its place in the call's agent order) flying `model`.
    pub fn new(index: usize, model: &PlanModel, config: &MpcConfig) -> Result<Self, PlanError> {
        let cost = PlanCost::from_config(config, model)?;
        Ok(Self {
            agent: CorridorAgent::new(index, model, &cost, config),
            model: model.clone(),
            index,
        })
    }

    /// Its place in the call's agent order.
    pub fn index(&self) -> usize {
        self.index
    }

    /// A new agent order (a drone of the flight left or joined): the agent keeps its committed
    /// plan — what its drone is flying — and only its number changes, so the first intent in
    /// the new order is still the plan the console flies and the planes the neighbours build
    /// against it still hold (the corridor scheme's induction, [`super::corridor`]).
    pub fn set_index(&mut self, index: usize) {
        self.index = index;
        self.agent.set_id(index);
    }

    /// Phase 1: the intent to broadcast, from start state `s0` towards `target_m`.
    pub fn intent(
        &mut self,
        call: u64,
        s0: &[f64],
        target_m: [f64; 2],
    ) -> Result<CorridorMessage, PlanError> {
        if s0.len() != self.model.nx() || s0.iter().chain(&target_m).any(|v| !v.is_finite()) {
            return Err(PlanError::Request(format!(
                "start state of {} entries (the model has {}) or non-finite numbers",
                s0.len(),
                self.model.nx()
            )));
        }
        let s = DVector::from_column_slice(s0);
        let r = self.model.reference(target_m);
        Ok(self.agent.intent(call, &s, &r))
    }

    /// Phase 2: the plan against the intents heard (`inbox`, this call's).
    pub fn plan(
        &mut self,
        call: u64,
        inbox: &[CorridorMessage],
        delta_m: f64,
        obstacles: &[PlanObstacle],
        expected: usize,
    ) -> Result<RemotePlan, PlanError> {
        let heard = inbox
            .iter()
            .filter(|m| m.period == call && m.from != self.index)
            .count();
        let r = self.agent.plan(call, inbox, delta_m, obstacles)?;
        let status = match r.peer_status() {
            PeerStatus::Solved => RemoteStatus::Solved,
            PeerStatus::Relaxed(by_m) => RemoteStatus::Relaxed { by_m },
            PeerStatus::KeptIntent => RemoteStatus::KeptIntent,
            PeerStatus::Failed => RemoteStatus::Failed,
        };
        let (states, inputs) = match &r.trajectory {
            Some(t) => (
                t.states
                    .iter()
                    .map(|s| s.iter().copied().collect())
                    .collect(),
                t.inputs.iter().map(|u| [u[0], u[1]]).collect(),
            ),
            None => (Vec::new(), Vec::new()),
        };
        Ok(RemotePlan {
            status,
            states,
            inputs,
            qp_ms: r.qp_s * 1e3,
            compute_ms: r.compute_s * 1e3,
            heard,
            expected,
            assumed: 0,
        })
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use super::*;
    use crate::plan::{AgentRequest, PlanRequest, Planner};

    /// Positions p(0..=N), m.
    type Path = Vec<[f64; 2]>;

    /// Two corridor peers answering like agent processes would; agent 1 falls silent from
    /// call `silent_from` on. Keeps every plan it sent (what the other agents hear).
    struct TwoPeers {
        peers: Mutex<Vec<CorridorPeer>>,
        silent_from: u64,
        sent: Mutex<Vec<Vec<Option<RemotePlan>>>>,
        /// What each call said the drones fly if silent.
        continuing: Mutex<Vec<Vec<Option<Path>>>>,
    }

    impl RemoteAgents for TwoPeers {
        fn solve(&self, call: &RemoteCall) -> Result<RemoteAnswers, PlanError> {
            let mut peers = self.peers.lock().unwrap();
            let mut inbox = Vec::new();
            for (i, p) in peers.iter_mut().enumerate() {
                inbox.push(p.intent(call.call, &call.s0[i], call.target_m[i])?);
            }
            let mut plans = Vec::new();
            for (i, p) in peers.iter_mut().enumerate() {
                let plan = p.plan(call.call, &inbox, call.delta_m, &call.obstacles, 1)?;
                plans.push((i != 1 || call.call < self.silent_from).then_some(plan));
            }
            self.sent.lock().unwrap().push(plans.clone());
            self.continuing
                .lock()
                .unwrap()
                .push(call.continuing_m.clone());
            Ok(RemoteAnswers {
                plans,
                silent_reason: Some("agent \"b\" silent: cf2 hold".into()),
            })
        }
    }

    #[test]
    fn a_renumbered_peer_keeps_its_committed_plan() {
        let profile = crate::profile::Profile::embedded_default().unwrap();
        let (mpc, model) = crate::net::setup::planning(&profile).unwrap();
        let n_h = mpc.horizon;
        // Agent 2 of three, flying towards x = 2 m next to agent 1 (agent 0 has left).
        let mut peer = CorridorPeer::new(2, &model, &mpc).unwrap();
        let s0 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let own = peer.intent(1, &s0, [2.0, 0.0]).unwrap();
        let other = CorridorPeer::new(1, &model, &mpc)
            .unwrap()
            .intent(1, &[0.0, 0.6, 0.0, 0.0, 0.0, 0.0], [2.0, 0.6])
            .unwrap();
        let plan = peer.plan(1, &[own, other], 0.33, &[], 2).unwrap();
        assert_eq!(plan.status, RemoteStatus::Solved);
        // The roster changes: it is agent 1 now. Its next intent is its plan shifted, sent
        // under its new number — what a neighbour that did not hear it would assume.
        peer.set_index(1);
        assert_eq!(peer.index(), 1);
        let s1: Vec<f64> = plan.states[1].clone();
        let next = peer.intent(2, &s1, [2.0, 0.0]).unwrap();
        assert_eq!(next.from, 1);
        let assumed = intent_from_plan(&model, 1, 2, &plan, [2.0, 0.0], n_h, 1).unwrap();
        assert_eq!(next.intent_m.len(), assumed.intent_m.len());
        for (a, b) in next.intent_m.iter().zip(&assumed.intent_m) {
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) < 1e-12, "{a:?} vs {b:?}");
        }
        // It was moving: a fresh agent would have sent a brake from s1 instead.
        let fresh = CorridorPeer::new(1, &model, &mpc)
            .unwrap()
            .intent(2, &s1, [2.0, 0.0])
            .unwrap();
        let apart = fresh.intent_m[n_h][0] - next.intent_m[n_h][0];
        assert!(
            apart.abs() > 0.05,
            "fresh {:?} vs kept {:?}",
            fresh.intent_m[n_h],
            next.intent_m[n_h]
        );
    }

    #[test]
    fn a_silent_agents_drone_flies_its_plan_on_exactly_as_the_others_assume_then_rests() {
        let profile = crate::profile::Profile::embedded_default().unwrap();
        let (mpc, model) = crate::net::setup::planning(&profile).unwrap();
        let n_h = mpc.horizon;
        let peers = (0..2)
            .map(|i| CorridorPeer::new(i, &model, &mpc).unwrap())
            .collect();
        let remote = std::sync::Arc::new(TwoPeers {
            peers: Mutex::new(peers),
            silent_from: 3,
            sent: Mutex::new(Vec::new()),
            continuing: Mutex::new(Vec::new()),
        });
        let mut planner = Planner::new(&mpc, model.clone(), 2)
            .unwrap()
            .with_remote(remote.clone(), vec![0, 1])
            .unwrap();
        // Two drones flying side by side towards x = 2 m; states from the last plan.
        let mut states = [
            vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.6, 0.0, 0.0, 0.0, 0.0],
        ];
        let mut outcomes = Vec::new();
        for _ in 0..(n_h + 3) {
            let req = PlanRequest {
                agents: (0..2)
                    .map(|i| AgentRequest {
                        state: states[i].clone(),
                        target_m: [2.0, 0.6 * i as f64],
                        applied_input: [0.0, 0.0],
                    })
                    .collect(),
                delta_m: 0.33,
                obstacles: Vec::new(),
            };
            let out = planner.plan(&req).unwrap();
            for (i, s) in states.iter_mut().enumerate() {
                *s = out.agents[i].states[1].clone();
            }
            outcomes.push(out);
        }
        let sent = remote.sent.lock().unwrap();
        let paths = remote.continuing.lock().unwrap();
        // From call 3 (index 2) on, agent 1 is silent. In the j-th silent period it flies its
        // call-2 plan shifted j periods, which is what `intent_from_plan` tells the other
        // agents, and the door was told that path (to send it as an obstacle).
        let last = sent[1][1].as_ref().expect("agent 1 answered call 2");
        for (c, out) in outcomes.iter().enumerate().skip(2) {
            assert_eq!(out.silent_agents, vec![1], "call {}", c + 1);
            let assumed =
                intent_from_plan(&model, 1, c as u64 + 1, last, [2.0, 0.6], n_h, c - 1).unwrap();
            assert_eq!(assumed.intent_m.len(), n_h + 1);
            let told = paths[c][1].as_ref().expect("a path for the silent drone");
            for (k, (flown, assumed)) in out.agents[1]
                .positions_m
                .iter()
                .zip(&assumed.intent_m)
                .enumerate()
            {
                let d = (flown[0] - assumed[0]).hypot(flown[1] - assumed[1]);
                assert!(
                    d < 1e-12,
                    "call {} step {k}: flown {flown:?}, assumed {assumed:?}",
                    c + 1
                );
                let d = (flown[0] - told[k][0]).hypot(flown[1] - told[k][1]);
                assert!(
                    d < 1e-12,
                    "call {} step {k}: the door was told {:?}",
                    c + 1,
                    told[k]
                );
            }
        }
        // It was moving: the shifted plan is not a hold …
        let moving = outcomes[2].agents[1].inputs[0][0].abs() > 1e-3;
        assert!(moving, "{:?}", outcomes[2].agents[1].inputs);
        // … and once the whole committed plan is flown (N periods) it brakes to rest along its
        // path: zero velocity references from there on.
        let end = &outcomes[n_h + 2].agents[1];
        assert!(
            end.inputs.iter().all(|u| u[0] == 0.0 && u[1] == 0.0),
            "{:?}",
            end.inputs
        );
    }
}
