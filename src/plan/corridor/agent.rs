//! One corridor agent: what it keeps (its own committed plan), what it sends (its intent,
//! [`CorridorMessage`]) and the one QP it solves per period against its neighbours' intents.
//! Positions in m, world frame; times in s.

use nalgebra::DVector;

use super::super::PlanError;
use super::super::collision::{obstacle_rows, pair_direction};
use super::super::config::MpcConfig;
use super::super::cputime::thread_cpu_s;
use super::super::horizon::{HalfPlane, Trajectory};
use super::super::model::{PlanCost, PlanModel};
use super::super::planner::PlanObstacle;
use super::super::qp::QpStatus;
use super::messages::CorridorMessage;
use super::qp::{Consensus, CorridorQp};
use super::stall::{Neighbour, Progress, yield_direction};

/// The largest turn of a passing pair's plane, rad (30°).
const TURN_MAX_RAD: f64 = std::f64::consts::FRAC_PI_6;
/// In recovery, the share of the agent's reach u_max·L(k) a plane may ask for (as the
/// centralised recovery: half of what it can surely move along any one direction).
const RECOVERY_REACH_SHARE: f64 = 0.35;
/// A plan whose plane rows are short by more than this fails the agent's own check, m.
const CHECK_SLACK_M: f64 = 1e-4;
/// A neighbour within Δ + this of an agent, on its way, blocks it, m.
const BLOCK_RANGE_M: f64 = 0.4;
/// … if it lies within this angle of the way to the target, rad (45°).
const BLOCK_ANGLE_RAD: f64 = std::f64::consts::FRAC_PI_4;
/// A blocked agent aims this far ahead, m …
const DETOUR_M: f64 = 1.0;
/// … with its way turned this much to the right, rad (60°).
const DETOUR_RAD: f64 = std::f64::consts::FRAC_PI_3;
/// A neighbour whose intent stays within this of its target over the whole horizon is
/// parked there, m.
const PARKED_M: f64 = 0.05;
/// Round parked neighbours, a heading must clear them by Δ plus this, m.
const CLEAR_MARGIN_M: f64 = 0.02;
/// Headings tried round parked neighbours: this step, rad (1°: a 0.75 m gap between two
/// parked neighbours 0.5 m off is 5° wide at Δ = 0.33 m) …
const HEADING_STEP_RAD: f64 = std::f64::consts::PI / 180.0;
/// … up to this turn either way, rad (180°: an agent in a pocket of parked neighbours, a gap
/// narrower than 2Δ ahead, backs out; `cfswarm plan --generate random:50,seed=3 --mpc 300
/// --solver corridors`, agent 48).
const HEADING_MAX_RAD: f64 = std::f64::consts::PI;
/// A repeated solve in the same corridor starts from the planes within this of the last
/// plan, m …
const TRIM_SLACK_M: f64 = 0.2;
/// … and adds back the planes a plan breaks, at most this many times before it solves with
/// all of them.
const TRIM_ROUNDS: usize = 3;
/// Rebuild the QP when every step needs fewer than capacity / this plane rows.
const SHRINK_FACTOR: usize = 4;

/// How an agent's period ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum AgentStatus {
    /// A plan inside the corridor (every plane met).
    Solved,
    /// No plan meets every plane from this state: planes were relaxed by up to this much, m.
    Relaxed { by_m: f64 },
    /// The solve failed; the agent follows its intent (its fallback) this period.
    KeptIntent,
    /// No intent to follow either (first period) and the solve failed.
    Failed,
}

/// What one agent's period produced.
pub(crate) struct AgentResult {
    pub status: AgentStatus,
    /// The plan the agent flies (its new plan or its intent); none if `Failed`.
    pub trajectory: Option<Trajectory>,
    pub qp_s: f64,
    pub compute_s: f64,
}

/// One plane: its step and half-plane.
#[derive(Clone, Copy)]
struct Plane {
    k: usize,
    h: HalfPlane,
}

pub(crate) struct CorridorAgent {
    id: usize,
    model: PlanModel,
    cost: PlanCost,
    config: MpcConfig,
    /// u_max·L(k), k = 0..=N.
    reach_m: Vec<f64>,
    qp: Option<CorridorQp>,
    /// A second QP for the trimmed repeated solves ([`Self::predict`]), sized for them so
    /// that neither QP is rebuilt between the full first solve and the trimmed ones.
    qp_trimmed: Option<CorridorQp>,
    /// The plan the agent is flying (last period's plan or intent), from last period's start.
    committed: Option<Trajectory>,
    /// This period's intent (trajectory and positions), set by [`Self::intent`].
    intent: Option<(Trajectory, Vec<[f64; 2]>)>,
    s0: DVector<f64>,
    reference: DVector<f64>,
    /// The reference this period's QP tracks: the target, or a detour point.
    aim: DVector<f64>,
    /// Progress towards the target, and whether the agent is yielding (`stall`).
    progress: Progress,
    /// This period's corridor, from [`Self::prepare`].
    corridor: Option<Corridor>,
    /// Extra cost terms for the QP (an ADMM prediction), [`Self::set_consensus`].
    consensus: Consensus,
}

/// One period's corridor: every plane (the check), those that can bind (the QP), the free
/// response and the intent (positions and plan), m.
struct Corridor {
    all: Vec<Plane>,
    rows: Vec<Plane>,
    free: Vec<[f64; 2]>,
    own: Vec<[f64; 2]>,
    intent: Trajectory,
    /// Indices into `rows` the next solve starts from (none: all of them).
    active: Option<Vec<usize>>,
}

impl CorridorAgent {
    pub(crate) fn new(id: usize, model: &PlanModel, cost: &PlanCost, config: &MpcConfig) -> Self {
        let reach_m = model
            .reach_per_unit_input(config.horizon)
            .into_iter()
            .map(|l| l * config.u_max_mps)
            .collect();
        Self {
            id,
            model: model.clone(),
            cost: cost.clone(),
            config: config.clone(),
            reach_m,
            qp: None,
            qp_trimmed: None,
            committed: None,
            intent: None,
            s0: DVector::zeros(model.nx()),
            reference: DVector::zeros(model.nx()),
            aim: DVector::zeros(model.nx()),
            progress: Progress::default(),
            corridor: None,
            consensus: Consensus::default(),
        }
    }

    /// Forget the committed plan (a new mission).
    pub(crate) fn reset(&mut self) {
        self.committed = None;
        self.progress.reset();
    }

    /// The agent's place in a new agent set (a drone left or joined): its committed plan stays,
    /// so its next intent is still the plan its drone flies.
    pub(crate) fn set_id(&mut self, id: usize) {
        self.id = id;
    }

    /// Takes `plan` as the committed plan, made `age_calls` periods before the last one (a
    /// new agent set carries on what its drone flies: [`super::super::Planner::carry_over`]).
    pub(crate) fn adopt(&mut self, plan: Trajectory, age_calls: usize) {
        let mut t = plan;
        for _ in 0..age_calls {
            t = shift(&self.model, &t);
        }
        self.committed = Some(t);
    }

    /// Phase 1 of a period: take the start state and target, and return the intent to send.
    pub(crate) fn intent(
        &mut self,
        period: u64,
        s0: &DVector<f64>,
        reference: &DVector<f64>,
    ) -> CorridorMessage {
        self.s0.copy_from(s0);
        self.reference.copy_from(reference);
        let n_h = self.config.horizon;
        let traj = match &self.committed {
            Some(t) => shift(&self.model, t),
            None => {
                let zero = DVector::zeros(self.model.nu());
                let mut states = vec![s0.clone()];
                for _ in 0..n_h {
                    let next = self.model.propagate(&states[states.len() - 1], &zero);
                    states.push(next);
                }
                Trajectory {
                    states,
                    inputs: vec![zero; n_h],
                }
            }
        };
        let positions: Vec<[f64; 2]> = traj.states.iter().map(|s| self.model.position(s)).collect();
        self.intent = Some((traj, positions.clone()));
        CorridorMessage {
            from: self.id,
            period,
            intent_m: positions,
            target_m: self.model.position(reference),
        }
    }

    /// Phase 2: plan against the intents in `inbox` (messages of this period; the agent's
    /// own and stale ones are ignored) and the fixed `obstacles` (whole Δ + radius: an
    /// obstacle keeps no half), Δ = `delta_m`.
    pub(crate) fn plan(
        &mut self,
        period: u64,
        inbox: &[CorridorMessage],
        delta_m: f64,
        obstacles: &[PlanObstacle],
    ) -> Result<AgentResult, PlanError> {
        let cpu0 = thread_cpu_s();
        self.prepare(period, inbox, delta_m, obstacles)?;
        let mut qp_s = 0.0;
        let found = self.predict(&mut qp_s)?;
        Ok(self.conclude(found, qp_s, cpu0))
    }

    /// The first half of [`Self::plan`]: this period's planes against the intents in `inbox`
    /// and the aim (target, detour or yield), kept for [`Self::predict`] and
    /// [`Self::conclude`].
    pub(crate) fn prepare(
        &mut self,
        period: u64,
        inbox: &[CorridorMessage],
        delta_m: f64,
        obstacles: &[PlanObstacle],
    ) -> Result<(), PlanError> {
        let n_h = self.config.horizon;
        let (intent_traj, own) = self
            .intent
            .clone()
            .ok_or_else(|| PlanError::Network(format!("agent {}: plan before intent", self.id)))?;
        let target = self.model.position(&self.reference);
        let mut free = vec![self.model.position(&self.s0)];
        let mut s = self.s0.clone();
        for _ in 0..n_h {
            s = self.model.a_d() * &s;
            free.push(self.model.position(&s));
        }
        let peers: Vec<&CorridorMessage> = inbox
            .iter()
            .filter(|m| m.from != self.id && m.period == period && m.intent_m.len() == n_h + 1)
            .collect();
        // Every plane against every peer (the check uses all of them); the QP gets only those
        // that can bind: min over the reachable disc of ηᵀp − l < 0, i.e.
        // ηᵀf(k) − reach(k) < l.
        let mut all: Vec<Plane> = Vec::with_capacity(peers.len() * n_h);
        let mut rows: Vec<Plane> = Vec::new();
        for m in &peers {
            let passing = must_pass(own[0], m.intent_m[0], target, m.target_m);
            for k in 1..=n_h {
                let h = plane(own[k], m.intent_m[k], delta_m, passing, self.id, m.from);
                let p = Plane { k, h };
                all.push(p);
                let f = free[k];
                if h.eta[0] * f[0] + h.eta[1] * f[1] - self.reach_m[k] < h.l + 1e-6 {
                    rows.push(p);
                }
            }
        }
        // Fixed obstacles: rows linearised around the agent's own intent, each asking at most
        // what it can reach (`collision::obstacle_rows`), all of them in the QP.
        for (n, o) in obstacles.iter().enumerate() {
            let around = obstacle_rows(
                &own,
                &free,
                target,
                o,
                delta_m,
                &self.reach_m,
                self.id,
                usize::MAX / 2 + n,
            );
            for (k, h, _) in around {
                all.push(Plane { k, h });
                rows.push(Plane { k, h });
            }
        }
        // Right-hand rule: an agent whose way to its target is blocked by a neighbour aims
        // to the right of it for this period; an agent stalled for a while yields to the
        // neighbours near it that rank before it (`stall`). Only the cost changes, never the
        // planes.
        let at = self.model.position(&self.s0);
        let yielding = self
            .progress
            .update(at, target, delta_m, self.config.period_s);
        let step_aside = yielding
            .then(|| {
                let before = peers
                    .iter()
                    .filter(|m| m.from < self.id && !parked(m))
                    .map(|m| Neighbour {
                        at_m: m.intent_m[0],
                        target_m: m.target_m,
                    });
                yield_direction(own[0], before, delta_m + BLOCK_RANGE_M)
            })
            .flatten();
        // A stalled agent with no one to make room for (its neighbours rank after it or are
        // parked) looks for a way round all of them: the heading closest to its way that
        // clears every neighbour near it (a gap narrower than 2Δ between two parked
        // neighbours kept `random:50,seed=3`'s agent 48 0.8 m short: no neighbour lay within
        // the detour's cone, and the straight aim pressed it into the gap for good). Fixed
        // obstacles count with their radius at every step (a lost drone's track).
        let round = || {
            let way = [target[0] - own[0][0], target[1] - own[0][1]];
            let reach = DETOUR_M.min(way[0].hypot(way[1]));
            let clear = delta_m + CLEAR_MARGIN_M;
            let near: Vec<([f64; 2], f64)> = peers
                .iter()
                .map(|p| (p.intent_m[0], clear))
                .chain(obstacles.iter().flat_map(|o| {
                    (0..=n_h).map(|k| {
                        (
                            o.centre_at(k),
                            clear + o.radius_m.get(k).copied().unwrap_or(0.0),
                        )
                    })
                }))
                .filter(|(q, c)| (q[0] - own[0][0]).hypot(q[1] - own[0][1]) < reach + c)
                .collect();
            clear_heading(own[0], way, reach, &near).map(|turn| {
                let (sn, cs) = (way[1].atan2(way[0]) + turn).sin_cos();
                [cs, sn]
            })
        };
        let step_aside = if yielding {
            step_aside.or_else(round)
        } else {
            None
        };
        self.aim = match step_aside {
            Some(dir) => self
                .model
                .reference([own[0][0] + DETOUR_M * dir[0], own[0][1] + DETOUR_M * dir[1]]),
            None => self.detour(own[0], target, &peers, delta_m),
        };
        self.corridor = Some(Corridor {
            all,
            rows,
            free,
            own,
            intent: intent_traj,
            active: None,
        });
        Ok(())
    }

    /// The ADMM prediction's extra terms for the next [`Self::predict`] (default: none).
    pub(crate) fn set_consensus(&mut self, consensus: Consensus) {
        self.consensus = consensus;
    }

    /// Solves in this period's corridor ([`Self::prepare`]): the planes as they are, or, when
    /// no plan meets them from this state, relaxed to what the agent can reach (recovery).
    /// `None` if clarabel found no plan either way.
    pub(crate) fn predict(
        &mut self,
        qp_s: &mut f64,
    ) -> Result<Option<(Trajectory, AgentStatus)>, PlanError> {
        let Some(c) = &self.corridor else {
            return Err(PlanError::Network(format!(
                "agent {}: solve before prepare",
                self.id
            )));
        };
        let (rows, free, own) = (c.rows.clone(), c.free.clone(), c.own.clone());
        // Repeated solves in one corridor (the ADMM's iterations) start from the planes that
        // were within TRIM_SLACK_M of the last plan and add back any the new plan breaks
        // (cutting planes), so that each plan still meets every plane.
        if let Some(mut active) = c.active.clone() {
            for _ in 0..TRIM_ROUNDS {
                let set: Vec<Plane> = active.iter().map(|&n| rows[n]).collect();
                let Some(t) = self.solve_on(true, &set, qp_s)? else {
                    break;
                };
                let missing: Vec<usize> = (0..rows.len())
                    .filter(|&n| {
                        plane_slack(&self.model, &t, &rows[n]) < -CHECK_SLACK_M
                            && !active.contains(&n)
                    })
                    .collect();
                if missing.is_empty() {
                    self.keep_active(&rows, &t);
                    return Ok(Some((t, AgentStatus::Solved)));
                }
                active.extend(missing);
            }
        }
        let found = self.solve_in(&rows, &free, &own, qp_s)?;
        if let Some((t, AgentStatus::Solved)) = &found {
            self.keep_active(&rows, t);
        }
        Ok(found)
    }

    /// The planes within [`TRIM_SLACK_M`] of `t`: where the next solve in this corridor
    /// starts.
    fn keep_active(&mut self, rows: &[Plane], t: &Trajectory) {
        let active = (0..rows.len())
            .filter(|&n| plane_slack(&self.model, t, &rows[n]) <= TRIM_SLACK_M)
            .collect();
        if let Some(c) = &mut self.corridor {
            c.active = Some(active);
        }
    }

    fn solve_in(
        &mut self,
        rows: &[Plane],
        free: &[[f64; 2]],
        own: &[[f64; 2]],
        qp_s: &mut f64,
    ) -> Result<Option<(Trajectory, AgentStatus)>, PlanError> {
        let mut status = AgentStatus::Solved;
        let mut trajectory = None;
        let solved = self.solve(rows, qp_s)?;
        if let Some(t) = solved {
            trajectory = Some(t);
        } else {
            // Recovery: ask each plane only for what the agent can reach from here.
            let mut by_m: f64 = 0.0;
            let relaxed: Vec<Plane> = rows
                .iter()
                .map(|p| {
                    let f = free[p.k];
                    let reachable = p.h.eta[0] * f[0]
                        + p.h.eta[1] * f[1]
                        + RECOVERY_REACH_SHARE * self.reach_m[p.k];
                    let l = p.h.l.min(reachable);
                    by_m = by_m.max(p.h.l - l);
                    Plane {
                        k: p.k,
                        h: HalfPlane { eta: p.h.eta, l },
                    }
                })
                .collect();
            if let Some(t) = self.solve(&relaxed, qp_s)? {
                status = AgentStatus::Relaxed { by_m };
                trajectory = Some(t);
            } else {
                // Planes pulling opposite ways: ask only what the intent (a plan the agent
                // can fly) already gives, i.e. no pair comes closer than the intents do.
                let held: Vec<Plane> = rows
                    .iter()
                    .map(|p| {
                        let q = own[p.k];
                        let l = p.h.l.min(p.h.eta[0] * q[0] + p.h.eta[1] * q[1]);
                        by_m = by_m.max(p.h.l - l);
                        Plane {
                            k: p.k,
                            h: HalfPlane { eta: p.h.eta, l },
                        }
                    })
                    .collect();
                if let Some(t) = self.solve(&held, qp_s)? {
                    status = AgentStatus::Relaxed { by_m };
                    trajectory = Some(t);
                }
            }
        }
        Ok(trajectory.map(|t| (t, status)))
    }

    /// The second half of [`Self::plan`]: the agent's own safety check of `found` (a
    /// [`Self::predict`] result), the fallback to the intent, and the commitment.
    pub(crate) fn conclude(
        &mut self,
        found: Option<(Trajectory, AgentStatus)>,
        qp_s: f64,
        cpu0: f64,
    ) -> AgentResult {
        let Some(Corridor {
            all,
            intent: intent_traj,
            ..
        }) = self.corridor.take()
        else {
            return AgentResult {
                status: AgentStatus::Failed,
                trajectory: None,
                qp_s,
                compute_s: thread_cpu_s() - cpu0,
            };
        };
        let (mut trajectory, mut status) = match found {
            Some((t, s)) => (Some(t), s),
            None => (None, AgentStatus::Solved),
        };
        // The agent's own safety check: the plan against every neighbour's intent (slack ≥ 0
        // means the pair keeps Δ as long as the neighbour keeps its half).
        let min_slack_m = trajectory
            .as_ref()
            .map_or(f64::NAN, |t| slack(&self.model, t, &all));
        if trajectory.is_none() || (status == AgentStatus::Solved && min_slack_m < -CHECK_SLACK_M) {
            // The agent's own check failed (or no plan): fly the intent, which the neighbours
            // planned against.
            status = if self.committed.is_some() {
                AgentStatus::KeptIntent
            } else {
                AgentStatus::Failed
            };
            trajectory = (status == AgentStatus::KeptIntent).then(|| intent_traj.clone());
        }
        self.committed = trajectory.clone();
        AgentResult {
            status,
            trajectory,
            qp_s,
            compute_s: thread_cpu_s() - cpu0,
        }
    }

    /// The reference to track this period: the target, unless a neighbour's intent start lies
    /// within [`BLOCK_RANGE_M`] of Δ and within [`BLOCK_ANGLE_RAD`] of the way there; then a
    /// point [`DETOUR_M`] ahead with the way turned [`DETOUR_RAD`] to the right (every agent
    /// turning right makes a crossing a roundabout, the same sense the planes turn), or to the
    /// left round a neighbour parked on the right (see the body).
    fn detour(
        &self,
        at: [f64; 2],
        target: [f64; 2],
        peers: &[&CorridorMessage],
        delta_m: f64,
    ) -> DVector<f64> {
        let way = [target[0] - at[0], target[1] - at[1]];
        let dist = way[0].hypot(way[1]);
        if dist < delta_m {
            return self.reference.clone();
        }
        let blocker = peers
            .iter()
            .filter_map(|m| {
                let q = m.intent_m[0];
                let d = [q[0] - at[0], q[1] - at[1]];
                let r = d[0].hypot(d[1]);
                let on_way = r < delta_m + BLOCK_RANGE_M
                    && r < dist
                    && (d[0] * way[0] + d[1] * way[1]) > BLOCK_ANGLE_RAD.cos() * r * dist;
                on_way.then_some((r, d, m))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((_, d, m)) = blocker else {
            return self.reference.clone();
        };
        // Turn right, unless the nearest blocker is parked (at its target, not moving) on
        // the right of the way: it will not turn as well, so pass it on its free side. In a
        // swap whose targets are closer together than 2Δ (sim-25 planning at Δ + 8 cm: 0.66 m
        // apart on the ring), an agent whose target lies beyond a parked neighbour on the
        // ring was sent to the outside of the ring by the right turn, and stayed 1 m short
        // of its target for good (`cfswarm plan` of sim-25's swap at Δ = 0.41 m: two agents).
        //
        // Two parked neighbours either side of the way, with a gap between them, made that
        // rule swing an agent from one to the other for good (`cfswarm plan --generate
        // random:50 --mpc 280 --solver corridors`, agent 29, once the stall yield had changed
        // its path): so round parked neighbours the agent takes the heading closest to its
        // way whose next `DETOUR_M` clears every parked neighbour near it by Δ
        // (`clear_heading`), and the side rule only when there is none.
        let blocker_right = way[0] * d[1] - way[1] * d[0] < 0.0;
        let turn_rad = if parked(m) {
            let reach = DETOUR_M.min(dist);
            let clear = delta_m + CLEAR_MARGIN_M;
            let near: Vec<([f64; 2], f64)> = peers
                .iter()
                .filter(|p| parked(p))
                .map(|p| (p.intent_m[0], clear))
                .filter(|(q, _)| (q[0] - at[0]).hypot(q[1] - at[1]) < reach + delta_m)
                .collect();
            clear_heading(at, way, reach, &near).unwrap_or(if blocker_right {
                DETOUR_RAD
            } else {
                -DETOUR_RAD
            })
        } else {
            -DETOUR_RAD
        };
        let (sn, cs) = turn_rad.sin_cos();
        let scale = DETOUR_M.min(dist) / dist;
        let aim = [
            at[0] + scale * (cs * way[0] - sn * way[1]),
            at[1] + scale * (sn * way[0] + cs * way[1]),
        ];
        self.model.reference(aim)
    }

    /// Solves with `planes`; the plan if clarabel found one.
    fn solve(&mut self, planes: &[Plane], qp_s: &mut f64) -> Result<Option<Trajectory>, PlanError> {
        self.solve_on(false, planes, qp_s)
    }

    /// [`Self::solve`] on the full QP or on the one for trimmed solves.
    fn solve_on(
        &mut self,
        trimmed: bool,
        planes: &[Plane],
        qp_s: &mut f64,
    ) -> Result<Option<Trajectory>, PlanError> {
        let n_h = self.config.horizon;
        let mut per_step = vec![0usize; n_h + 1];
        for p in planes {
            per_step[p.k] += 1;
        }
        let need = per_step.iter().copied().max().unwrap_or(0);
        let slot = if trimmed {
            &mut self.qp_trimmed
        } else {
            &mut self.qp
        };
        let fits = slot.as_ref().is_some_and(|q| {
            q.per_step() >= need && (q.per_step() <= 2 || need * SHRINK_FACTOR >= q.per_step())
        });
        if !fits {
            let cap = need.next_power_of_two().max(2);
            *slot = Some(CorridorQp::new(
                &self.model,
                &self.cost,
                n_h,
                self.config.u_max_mps,
                self.config.arena,
                cap,
                self.config.time_budget_ms * 1e-3,
            )?);
        }
        let Some(qp) = slot.as_mut() else {
            return Ok(None);
        };
        qp.set_problem(&self.s0, &self.aim);
        qp.set_consensus(&self.consensus);
        let mut used = vec![0usize; n_h + 1];
        for p in planes {
            qp.set_plane(p.k, used[p.k], Some(p.h));
            used[p.k] += 1;
        }
        for (k, &n) in used.iter().enumerate().skip(1) {
            for slot in n..qp.per_step() {
                qp.set_plane(k, slot, None);
            }
        }
        let t = thread_cpu_s();
        let res = qp.solve()?;
        *qp_s += thread_cpu_s() - t;
        Ok(matches!(res.status, QpStatus::Solved | QpStatus::Inaccurate).then(|| qp.trajectory()))
    }
}

/// The turn off `way` (rad, counter-clockwise positive) closest to it whose segment of
/// `reach_m` from `at` passes every point of `around` at its clearance or more (or, for one
/// already closer, no closer than it is now); at equal turns the right (clockwise) one.
/// `around`: (point, clearance), m. `None` if no turn up to [`HEADING_MAX_RAD`] clears them
/// all.
fn clear_heading(
    at: [f64; 2],
    way: [f64; 2],
    reach_m: f64,
    around: &[([f64; 2], f64)],
) -> Option<f64> {
    let base = way[1].atan2(way[0]);
    let clears = |turn: f64| {
        let (sn, cs) = (base + turn).sin_cos();
        around.iter().all(|&(q, clear_m)| {
            let r = [q[0] - at[0], q[1] - at[1]];
            let along = (r[0] * cs + r[1] * sn).clamp(0.0, reach_m);
            // One already closer than `clear_m` is cleared by any heading that does not
            // bring the agent closer still.
            let need = clear_m.min(r[0].hypot(r[1]) - 1e-9);
            (r[0] - along * cs).hypot(r[1] - along * sn) >= need
        })
    };
    let steps = (HEADING_MAX_RAD / HEADING_STEP_RAD).round() as i32;
    (0..=steps)
        .flat_map(|n| {
            let t = f64::from(n) * HEADING_STEP_RAD;
            [-t, t]
        })
        .find(|&t| clears(t))
}

/// Is the sender parked: its intent at its target and not moving over the whole horizon?
fn parked(m: &CorridorMessage) -> bool {
    let q = m.intent_m[0];
    let home = (q[0] - m.target_m[0]).hypot(q[1] - m.target_m[1]) < PARKED_M;
    home && m
        .intent_m
        .iter()
        .all(|p| (p[0] - q[0]).hypot(p[1] - q[1]) < PARKED_M)
}

/// The smallest ηᵀp(k) − l over `planes` for the plan `t`, m (+∞ without planes).
fn slack(model: &PlanModel, t: &Trajectory, planes: &[Plane]) -> f64 {
    planes
        .iter()
        .map(|p| plane_slack(model, t, p))
        .fold(f64::INFINITY, f64::min)
}

/// ηᵀp(k) − l of one plane for the plan `t`, m.
fn plane_slack(model: &PlanModel, t: &Trajectory, p: &Plane) -> f64 {
    let q = model.position(&t.states[p.k]);
    p.h.eta[0] * q[0] + p.h.eta[1] * q[1] - p.h.l
}

/// A plan one period on: states s(1..N) and one more step with zero input (plans end at
/// rest, so that step holds the last position).
pub(crate) fn shift(model: &PlanModel, t: &Trajectory) -> Trajectory {
    let n_h = t.inputs.len();
    let zero = DVector::zeros(model.nu());
    let mut states: Vec<DVector<f64>> = t.states[1..].to_vec();
    let tail = model.propagate(&t.states[n_h], &zero);
    states.push(tail);
    let mut inputs: Vec<DVector<f64>> = t.inputs[1..].to_vec();
    inputs.push(zero);
    Trajectory { states, inputs }
}

/// The normals of the pair's separating planes at k = 1..N, from the two intents (k = 0..N)
/// and targets, as agent `i` sees them (agent `j` gets them negated): what the guarded ADMM's
/// copies are kept apart along, so that copies and corridors agree on the side each pair
/// passes on.
pub(crate) fn pair_normals(
    own: &[[f64; 2]],
    other: &[[f64; 2]],
    own_target: [f64; 2],
    other_target: [f64; 2],
    delta_m: f64,
    i: usize,
    j: usize,
) -> Vec<[f64; 2]> {
    let passing = must_pass(own[0], other[0], own_target, other_target);
    own.iter()
        .zip(other)
        .skip(1)
        .map(|(&p, &q)| plane(p, q, delta_m, passing, i, j).eta)
        .collect()
}

/// Does the pair have to pass each other to reach its targets: is the relative motion it
/// needs, (r_i − r_j) − (p_i − p_j), pointed towards the other agent? Antisymmetric inputs give
/// the same answer for (i, j) and (j, i).
fn must_pass(p_i: [f64; 2], p_j: [f64; 2], r_i: [f64; 2], r_j: [f64; 2]) -> bool {
    let d = [p_i[0] - p_j[0], p_i[1] - p_j[1]];
    let m = [(r_i[0] - r_j[0]) - d[0], (r_i[1] - r_j[1]) - d[1]];
    m[0] * d[0] + m[1] * d[1] < 0.0
}

/// Agent i's half of the pair's separating plane at one step, from the two intents p̄_i, p̄_j:
/// η = R(θ)·(p̄_i − p̄_j)/‖p̄_i − p̄_j‖, ηᵀp_i ≥ ηᵀ(p̄_i + p̄_j)/2 + Δ/2. Agent j's half is the
/// same plane seen from the other side (η negated: R(θ)(−n) = −R(θ)n), so two plans that each
/// keep their half are ηᵀ(p_i − p_j) ≥ Δ apart, hence ‖p_i − p_j‖ ≥ Δ. θ turns a passing pair
/// counter-clockwise (both keep right: a roundabout instead of a head-on stall), by
/// min(30°, acos(Δ/‖p̄_i − p̄_j‖)), which the intents themselves still meet: cos θ·‖d̄‖/2 ≥
/// Δ/2, so following its intent always keeps an agent inside its half.
fn plane(
    own: [f64; 2],
    other: [f64; 2],
    delta_m: f64,
    passing: bool,
    i: usize,
    j: usize,
) -> HalfPlane {
    let d = [own[0] - other[0], own[1] - other[1]];
    let norm = d[0].hypot(d[1]);
    let n = if norm > 1e-9 {
        [d[0] / norm, d[1] / norm]
    } else {
        pair_direction(i, j)
    };
    let theta = if passing && norm > delta_m {
        (delta_m / norm).acos().min(TURN_MAX_RAD)
    } else {
        0.0
    };
    let (sn, cs) = theta.sin_cos();
    let eta = [cs * n[0] - sn * n[1], sn * n[0] + cs * n[1]];
    let mid = [(own[0] + other[0]) / 2.0, (own[1] + other[1]) / 2.0];
    HalfPlane {
        eta,
        l: eta[0] * mid[0] + eta[1] * mid[1] + delta_m / 2.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_parked_neighbours_the_agent_takes_the_gap_closest_to_its_way() {
        let at = [0.0, 0.0];
        let way = [3.0, 0.0];
        let c = |pts: &[[f64; 2]]| pts.iter().map(|&q| (q, 0.35)).collect::<Vec<_>>();
        // Nothing in the way: straight on.
        assert_eq!(clear_heading(at, way, 1.0, &c(&[[0.5, 2.0]])), Some(0.0));
        // One parked dead ahead: the right turn (negative) at equal angles.
        let t = clear_heading(at, way, 1.0, &c(&[[0.6, 0.0]])).expect("a way round");
        assert!(t < 0.0 && t.abs() < 1.0, "{t}");
        // A gap between two flanking neighbours 0.8 m apart: straight through it, not round.
        let gap = [[0.7, 0.4], [0.7, -0.4]];
        assert_eq!(clear_heading(at, way, 1.0, &c(&gap)), Some(0.0));
        // Blocked on the right, free on the left: a left turn, the smallest that clears.
        let t = clear_heading(at, way, 1.0, &c(&[[0.6, -0.1], [0.5, -0.6]])).expect("left");
        assert!(t > 0.0, "{t}");
        for &q in &[[0.6, -0.1], [0.5, -0.6]] {
            let (sn, cs) = t.sin_cos();
            let along = (q[0] * cs + q[1] * sn).clamp(0.0, 1.0);
            assert!((q[0] - along * cs).hypot(q[1] - along * sn) >= 0.35 - 1e-12);
        }
        // Already closer than the clearance to one on the left: any heading away from it.
        let t = clear_heading(at, way, 1.0, &c(&[[0.1, 0.3], [0.7, 0.0]])).expect("away");
        assert!(t < 0.0, "{t}");
        // Walled in all round: none.
        let wall: Vec<[f64; 2]> = (0..12)
            .map(|n| {
                let a = f64::from(n) * std::f64::consts::PI / 6.0;
                [0.4 * a.cos(), 0.4 * a.sin()]
            })
            .collect();
        assert_eq!(clear_heading(at, way, 1.0, &c(&wall)), None);
        // A point's own clearance: a wide obstacle ahead (0.35 + 0.4 m) needs a wider turn
        // than a neighbour at the same place.
        let narrow = clear_heading(at, way, 1.0, &[([0.8, 0.0], 0.35)]).expect("round");
        let wide = clear_heading(at, way, 1.0, &[([0.8, 0.0], 0.75)]).expect("round");
        assert!(wide.abs() > narrow.abs() + 0.1, "{wide} vs {narrow}");
    }

    #[test]
    fn the_two_halves_of_a_plane_keep_delta_between_them() {
        for (a, b, passing) in [
            ([1.0, 0.2], [0.0, 0.0], true),
            ([0.4, -0.3], [-0.2, 0.5], false),
            ([0.0, 0.0], [0.0, 0.0], true),
        ] {
            let hi = plane(a, b, 0.33, passing, 2, 5);
            let hj = plane(b, a, 0.33, passing, 5, 2);
            assert!((hi.eta[0] + hj.eta[0]).abs() < 1e-12 && (hi.eta[1] + hj.eta[1]).abs() < 1e-12);
            // Summing the halves: ηᵀ(p_i − p_j) ≥ l_i + l_j with ηᵀ(mid) cancelling = Δ.
            assert!((hi.l + hj.l - 0.33).abs() < 1e-12);
            // The intents meet their own halves when they are ≥ Δ apart.
            if (a[0] - b[0]).hypot(a[1] - b[1]) >= 0.33 {
                assert!(hi.eta[0] * a[0] + hi.eta[1] * a[1] >= hi.l - 1e-12);
                assert!(hj.eta[0] * b[0] + hj.eta[1] * b[1] >= hj.l - 1e-12);
            }
        }
        assert!(must_pass([1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]));
        assert!(must_pass([-1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [-1.0, 0.0]));
        assert!(!must_pass([1.0, 0.0], [-1.0, 0.0], [2.0, 0.0], [-2.0, 0.0]));
    }
}
