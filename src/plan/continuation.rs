//! The checked continuation of the last usable plan: what the swarm flies while the planner
//! has nothing usable (late, over its budget, failed, or dead), for any number of periods.
//!
//! Why it keeps Δ: the plan's steps k = 1..N were checked pairwise (every agent against every
//! other at the same step) when it was made, so flying it to its end is as safe as flying
//! any plan, as long as every agent flies its own. Beyond p(N) nothing was checked, and each
//! agent braking on its own in the middle of a crossing is not collision-free. So the
//! continuation is a sequence of velocity references per agent that ends at rest, predicted
//! with the planning model (6.9) from the plan's s(0), and its predicted pairwise separation
//! is checked at every step to rest. Candidates, first kept that holds to rest:
//! 1. **fly the plan, then brake**: u(0..N) and then zero (the firmware's fastest stop);
//! 2. **brake along the path from step m** (m = N−1 down to 1): u(k) for k < m, then every
//!    agent slows down along its own planned path with the *same* time warp τ(k) (speed factor
//!    σ falling linearly to 0 with τ ending at N): at each instant the swarm is at (about) the
//!    plan's configuration at τ, which was checked, and it stops at the points the plan
//!    reached at step N, checked pairwise there.
//!
//! If none holds to rest, the one that keeps the threshold longest is flown and
//! [`Continuation::safe_steps`] says how long it keeps it (the event says so; the mission
//! flies it on to rest, since braking or landing mid-crossing is no better). The threshold is the request's Δ (with its planning margin), or
//! less where the plan itself comes closer (a recovery plan opening a short pair), so that a
//! plan can always be continued as far as it was flown. Obstacles (lost drones) are kept by
//! the plan's steps; beyond the horizon the continuation is not checked against them.
//!
//! Units: positions m (world frame), velocity references m/s; step k is k·T after the plan's
//! p(0).

use nalgebra::DVector;

use super::model::PlanModel;
use super::outcome::AgentPlan;

/// An agent whose planned speed is below this is at rest, m/s.
pub const REST_SPEED_MPS: f64 = 0.02;
/// The longest braking tail predicted after the last command, steps.
const MAX_TAIL_STEPS: usize = 100;
/// Gain of the position feedback the fallback adds to pull an agent back onto its predicted
/// path (`feedback`), 1/s, and the most it adds, m/s.
pub const FEEDBACK_GAIN_PER_S: f64 = 1.0;
pub const FEEDBACK_MAX_MPS: f64 = 0.2;

/// How the continuation goes on beyond what was planned.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ContinuationKind {
    /// The whole plan, then zero velocity references.
    PlanThenBrake,
    /// The plan up to step `from_step`, then slowing down along the planned paths to a stop.
    BrakeAlongPath { from_step: usize },
}

impl std::fmt::Display for ContinuationKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ContinuationKind::PlanThenBrake => {
                f.write_str("the last plan to its end, then braking")
            }
            ContinuationKind::BrakeAlongPath { from_step } => write!(
                f,
                "the last plan to step {from_step}, then slowing down along its paths to a stop"
            ),
        }
    }
}

/// A checked continuation of one plan (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Continuation {
    pub kind: ContinuationKind,
    /// Velocity reference per agent per step k = 0.. (k = 0 is the plan's u(0)); zero after
    /// the last, m/s.
    commands: Vec<Vec<[f64; 2]>>,
    /// Predicted planning states per agent, k = 0..=`rest_step` (then constant).
    states: Vec<Vec<DVector<f64>>>,
    /// From this step on every agent is predicted at rest (commands zero, speed below
    /// [`REST_SPEED_MPS`]).
    pub rest_step: usize,
    /// The first step whose predicted pairwise separation is below `threshold_m`; `None`:
    /// it holds to rest, so the continuation carries the swarm for as long as needed.
    pub safe_steps: Option<usize>,
    /// The separation it must keep, m.
    pub threshold_m: f64,
    /// The smallest predicted pairwise separation over k = 1..=`rest_step`, m (None: one agent).
    pub min_separation_m: Option<f64>,
    period_s: f64,
}

impl Continuation {
    /// The continuation of `plans` (one per agent, same horizon), keeping `delta_m` (module
    /// docs) as predicted by `model`.
    pub fn build(model: &PlanModel, plans: &[AgentPlan], delta_m: f64) -> Self {
        let n_h = plans.iter().map(|p| p.inputs.len()).min().unwrap_or(0);
        let own_min = plan_min_separation(plans, n_h);
        let threshold_m = own_min.map_or(delta_m, |m| m.min(delta_m)) - 1e-9;
        let mut kinds = vec![ContinuationKind::PlanThenBrake];
        kinds.extend(
            (1..n_h)
                .rev()
                .map(|m| ContinuationKind::BrakeAlongPath { from_step: m }),
        );
        let mut best: Option<Self> = None;
        for kind in kinds {
            let c = Self::predict(model, plans, n_h, kind, threshold_m);
            if c.safe_steps.is_none() {
                return c;
            }
            if best
                .as_ref()
                .is_none_or(|b| c.safe_steps.unwrap_or(0) > b.safe_steps.unwrap_or(0))
            {
                best = Some(c);
            }
        }
        best.unwrap_or_else(|| {
            Self::predict(
                model,
                plans,
                n_h,
                ContinuationKind::PlanThenBrake,
                threshold_m,
            )
        })
    }

    fn predict(
        model: &PlanModel,
        plans: &[AgentPlan],
        n_h: usize,
        kind: ContinuationKind,
        threshold_m: f64,
    ) -> Self {
        let nu = model.nu();
        let vel = model.velocity_index();
        let mut states: Vec<Vec<DVector<f64>>> = plans
            .iter()
            .map(|p| {
                vec![
                    p.states
                        .first()
                        .map(|s| DVector::from_column_slice(s))
                        .unwrap_or_else(|| DVector::zeros(model.nx())),
                ]
            })
            .collect();
        let mut commands: Vec<Vec<[f64; 2]>> = vec![Vec::new(); plans.len()];
        let guides: Vec<Guide> = plans.iter().map(|p| Guide::new(p, n_h, kind)).collect();
        let len = guides.iter().map(Guide::len).max().unwrap_or(0);
        let mut rest_step = 0;
        for k in 0..len + MAX_TAIL_STEPS {
            let mut moving = k < len;
            for (a, st) in states.iter_mut().enumerate() {
                let c = guides[a].command(k, model.position(&st[k]), model.step_s());
                commands[a].push(c);
                let mut u = DVector::zeros(nu);
                for (d, v) in c.iter().enumerate().take(nu) {
                    u[d] = *v;
                }
                let next = model.propagate(&st[k], &u);
                moving |= next[vel[0]].hypot(next[vel[1]]) >= REST_SPEED_MPS
                    || c[0].hypot(c[1]) >= REST_SPEED_MPS;
                st.push(next);
            }
            rest_step = k + 1;
            if !moving {
                break;
            }
        }
        let mut safe_steps = None;
        let mut min_sep: Option<f64> = None;
        for k in 1..=rest_step {
            let d = min_pair_at(model, &states, k);
            if let Some(d) = d {
                min_sep = Some(min_sep.map_or(d, |m: f64| m.min(d)));
                if d < threshold_m && safe_steps.is_none() {
                    safe_steps = Some(k);
                }
            }
        }
        Self {
            kind,
            commands,
            states,
            rest_step,
            safe_steps,
            threshold_m,
            min_separation_m: min_sep,
            period_s: model.step_s(),
        }
    }

    /// Number of agents.
    pub fn agents(&self) -> usize {
        self.commands.len()
    }

    /// Agent `a`'s velocity reference for step `k` (flown from k·T to (k+1)·T), m/s.
    pub fn command(&self, a: usize, k: usize) -> [f64; 2] {
        self.commands
            .get(a)
            .and_then(|c| c.get(k))
            .copied()
            .unwrap_or([0.0; 2])
    }

    /// Agent `a`'s predicted planning state at step `k` (the rest state beyond the end).
    pub fn state(&self, a: usize, k: usize) -> Option<&DVector<f64>> {
        let s = self.states.get(a)?;
        s.get(k.min(s.len().saturating_sub(1)))
    }

    /// Agent `a`'s predicted states k = 0..=`rest_step`, as plain rows (for the off-board
    /// reference, which interpolates them).
    pub fn state_rows(&self, a: usize) -> Vec<Vec<f64>> {
        self.states
            .get(a)
            .map(|s| s.iter().map(|v| v.iter().copied().collect()).collect())
            .unwrap_or_default()
    }

    /// Agent `a`'s command at step `k` with the position feedback that pulls it back onto
    /// its predicted path from where it is (`position_m`, its estimate at step k), m/s.
    pub fn command_with_feedback(
        &self,
        model: &PlanModel,
        a: usize,
        k: usize,
        position_m: [f64; 2],
    ) -> [f64; 2] {
        let c = self.command(a, k);
        let Some(s) = self.state(a, k) else { return c };
        let p = model.position(s);
        let e = [p[0] - position_m[0], p[1] - position_m[1]];
        let fb = [FEEDBACK_GAIN_PER_S * e[0], FEEDBACK_GAIN_PER_S * e[1]];
        let n = fb[0].hypot(fb[1]);
        let scale = if n > FEEDBACK_MAX_MPS {
            FEEDBACK_MAX_MPS / n
        } else {
            1.0
        };
        [c[0] + fb[0] * scale, c[1] + fb[1] * scale]
    }

    /// How long it carries the swarm from the plan's p(0), s: `None` for as long as needed
    /// (it keeps the threshold to rest, then the swarm holds there).
    pub fn carry_s(&self) -> Option<f64> {
        self.safe_steps.map(|k| k as f64 * self.period_s)
    }

    /// Time from the plan's p(0) until the swarm is at rest, s.
    pub fn rest_s(&self) -> f64 {
        self.rest_step as f64 * self.period_s
    }

    /// True if step `k` is beyond what the continuation keeps safe.
    pub fn exhausted_at(&self, k: usize) -> bool {
        self.safe_steps.is_some_and(|s| k >= s)
    }
}

/// Gain of the position loop that keeps a braking agent on its planned path in the
/// prediction, 1/s.
const GUIDE_GAIN_PER_S: f64 = 1.5;

/// One agent's commands along a continuation: the plan's inputs, then (braking along the
/// path) the planned path's velocity at the warped time τ scaled by the speed factor σ, plus
/// a position loop onto the path point P(τ), and once σ is 0 onto P(N).
struct Guide<'a> {
    plan: &'a AgentPlan,
    n_h: usize,
    kind: ContinuationKind,
    /// (τ, σ) per braking step after `from_step`.
    warp: Vec<(f64, f64)>,
}

impl<'a> Guide<'a> {
    fn new(plan: &'a AgentPlan, n_h: usize, kind: ContinuationKind) -> Self {
        let mut warp = Vec::new();
        if let ContinuationKind::BrakeAlongPath { from_step } = kind {
            let m = from_step.min(n_h);
            // σ_j = 1 − (j+1)/K, j = 0..K−1: Σσ = (K−1)/2 = N − m, so τ ends at N.
            let k_steps = 2 * (n_h - m) + 1;
            let mut tau = m as f64;
            for j in 0..k_steps {
                let sigma = 1.0 - (j + 1) as f64 / k_steps as f64;
                warp.push((tau, sigma));
                tau += sigma;
            }
        }
        Self {
            plan,
            n_h,
            kind,
            warp,
        }
    }

    /// Steps with a command of their own (the tail after them holds P(N) or brakes).
    fn len(&self) -> usize {
        match self.kind {
            ContinuationKind::PlanThenBrake => self.n_h,
            ContinuationKind::BrakeAlongPath { from_step } => from_step + self.warp.len(),
        }
    }

    /// The planned position at (fractional) step τ, m.
    fn at(&self, tau: f64) -> [f64; 2] {
        let p = &self.plan.positions_m;
        let last = self.n_h.min(p.len().saturating_sub(1));
        let t = tau.clamp(0.0, last as f64);
        let k = (t.floor() as usize).min(last.saturating_sub(1));
        let a = t - k as f64;
        let (p0, p1) = (p[k], p[(k + 1).min(last)]);
        [p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1])]
    }

    /// The command at step `k` for an agent predicted at `position_m`, m/s.
    fn command(&self, k: usize, position_m: [f64; 2], step_s: f64) -> [f64; 2] {
        match self.kind {
            ContinuationKind::PlanThenBrake => self
                .plan
                .inputs
                .get(k)
                .copied()
                .filter(|_| k < self.n_h)
                .unwrap_or([0.0; 2]),
            ContinuationKind::BrakeAlongPath { from_step } => {
                if k < from_step {
                    return self.plan.inputs.get(k).copied().unwrap_or([0.0; 2]);
                }
                let (target, ff) = match self.warp.get(k - from_step) {
                    Some(&(tau, sigma)) => {
                        let (a, b) = (self.at(tau), self.at(tau + 1.0));
                        let v = [(b[0] - a[0]) / step_s, (b[1] - a[1]) / step_s];
                        (self.at(tau + sigma), [sigma * v[0], sigma * v[1]])
                    }
                    None => (self.at(self.n_h as f64), [0.0; 2]),
                };
                [
                    ff[0] + GUIDE_GAIN_PER_S * (target[0] - position_m[0]),
                    ff[1] + GUIDE_GAIN_PER_S * (target[1] - position_m[1]),
                ]
            }
        }
    }
}

/// The smallest pairwise distance at step `k`; None with fewer than two agents.
fn min_pair_at(model: &PlanModel, states: &[Vec<DVector<f64>>], k: usize) -> Option<f64> {
    let mut best: Option<f64> = None;
    for i in 0..states.len() {
        for j in i + 1..states.len() {
            let (Some(a), Some(b)) = (states[i].get(k), states[j].get(k)) else {
                continue;
            };
            let (pa, pb) = (model.position(a), model.position(b));
            let d = (pa[0] - pb[0]).hypot(pa[1] - pb[1]);
            best = Some(best.map_or(d, |m: f64| m.min(d)));
        }
    }
    best
}

/// The plan's own smallest pairwise distance over k = 1..=N.
fn plan_min_separation(plans: &[AgentPlan], n_h: usize) -> Option<f64> {
    let pos: Vec<Vec<[f64; 2]>> = plans
        .iter()
        .map(|p| p.positions_m.iter().take(n_h + 1).copied().collect())
        .collect();
    super::outcome::min_separation(&pos).map(|s| s.distance_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::{FirmwareGains, VehicleParams};

    fn model() -> PlanModel {
        PlanModel::crazyflie(&VehicleParams::default(), &FirmwareGains::default(), 0.1)
            .expect("model")
    }

    /// A plan flying `inputs` from `p0`, as the planner would give; cruising at the first
    /// input already (its steady state: velocity and tilt) when `cruise`, else from rest.
    fn plan_from(model: &PlanModel, p0: [f64; 2], inputs: &[[f64; 2]], cruise: bool) -> AgentPlan {
        let mut s = DVector::zeros(model.nx());
        if cruise {
            let u0 = DVector::from_column_slice(&inputs[0]);
            for _ in 0..100 {
                s = model.propagate(&s, &u0);
            }
        }
        let pi = model.position_index();
        s[pi[0]] = p0[0];
        s[pi[1]] = p0[1];
        let mut states = vec![s.clone()];
        for u in inputs {
            s = model.propagate(&s, &DVector::from_column_slice(u));
            states.push(s.clone());
        }
        AgentPlan {
            positions_m: states.iter().map(|s| model.position(s)).collect(),
            states: states.iter().map(|s| s.iter().copied().collect()).collect(),
            inputs: inputs.to_vec(),
        }
    }

    fn plan(model: &PlanModel, p0: [f64; 2], inputs: &[[f64; 2]]) -> AgentPlan {
        plan_from(model, p0, inputs, false)
    }

    fn cruise(model: &PlanModel, p0: [f64; 2], inputs: &[[f64; 2]]) -> AgentPlan {
        plan_from(model, p0, inputs, true)
    }

    #[test]
    fn flying_the_plan_reproduces_it_then_brakes_to_rest() {
        let m = model();
        let u = vec![[0.5, 0.0]; 10];
        let p = plan(&m, [0.0, 0.0], &u);
        let c = Continuation::build(&m, std::slice::from_ref(&p), 0.33);
        assert_eq!(c.kind, ContinuationKind::PlanThenBrake);
        assert_eq!(c.safe_steps, None, "one agent: nothing to collide with");
        for k in 0..=10 {
            let s = m.position(c.state(0, k).expect("state"));
            let q = p.positions_m[k];
            assert!(
                (s[0] - q[0]).abs() < 1e-9 && (s[1] - q[1]).abs() < 1e-9,
                "{k}"
            );
        }
        assert_eq!(c.command(0, 3), [0.5, 0.0]);
        assert_eq!(c.command(0, 10), [0.0, 0.0]);
        // It ends at rest, ahead of p(N) by the braking distance, and stays there.
        let rest = c.state(0, c.rest_step).expect("rest");
        let v = m.velocity_index();
        assert!(rest[v[0]].hypot(rest[v[1]]) < REST_SPEED_MPS);
        assert!(m.position(rest)[0] > p.positions_m[10][0]);
        assert_eq!(c.state(0, c.rest_step + 50), Some(rest));
    }

    #[test]
    fn two_agents_that_would_meet_braking_on_their_own_slow_down_along_their_paths() {
        // Head-on along x at 0.5 m/s each, cruising: 0.5 m apart at p(N) (1 s), closing at
        // 1 m/s; braking on their own after that closes them further.
        let m = model();
        let n = 10;
        let a = cruise(&m, [-0.75, 0.0], &vec![[0.5, 0.0]; n]);
        let b = cruise(&m, [0.75, 0.0], &vec![[-0.5, 0.0]; n]);
        println!("p(N) {:?} {:?}", a.positions_m[n], b.positions_m[n]);
        let own = plan_min_separation(&[a.clone(), b.clone()], n).expect("pairs");
        let delta = 0.33;
        assert!(own >= delta, "the plan itself keeps Δ: {own:.3} m");
        let plans = [a, b];
        let brake = Continuation::predict(&m, &plans, n, ContinuationKind::PlanThenBrake, delta);
        assert!(
            brake.safe_steps.is_some(),
            "braking after p(N) comes within Δ: min {:?}",
            brake.min_separation_m
        );
        let c = Continuation::build(&m, &plans, delta);
        assert!(
            matches!(c.kind, ContinuationKind::BrakeAlongPath { .. }),
            "{:?}",
            c.kind
        );
        assert_eq!(
            c.safe_steps, None,
            "{:?}: min {:?}, braking on their own {:?}",
            c.kind, c.min_separation_m, brake.min_separation_m
        );
        assert!(c.min_separation_m.expect("pairs") >= delta - 1e-9);
        println!(
            "{}: min {:.3} m, at rest at {:.1} s (braking on their own: {:.3} m)",
            c.kind,
            c.min_separation_m.unwrap_or(0.0),
            c.rest_s(),
            brake.min_separation_m.unwrap_or(0.0)
        );
        // Ends at rest, the commands zero from then on.
        assert_eq!(c.command(0, c.rest_step + 1), [0.0, 0.0]);
        assert!(c.carry_s().is_none());
    }

    #[test]
    fn a_continuation_that_cannot_keep_delta_says_how_long_it_carries() {
        // Already closing fast and only 0.4 m apart at the end of the plan's first step:
        // no way to stop outside Δ along these paths.
        let m = model();
        let a = plan(&m, [-0.3, 0.0], &[[0.7, 0.0]; 4]);
        let b = plan(&m, [0.3, 0.0], &[[-0.7, 0.0]; 4]);
        let c = Continuation::build(&m, &[a, b], 0.33);
        let k = c.safe_steps.expect("it cannot hold to rest");
        assert!(k >= 1);
        assert!((c.carry_s().expect("finite") - k as f64 * 0.1).abs() < 1e-12);
        assert!(!c.exhausted_at(k - 1) && c.exhausted_at(k));
    }

    #[test]
    fn the_threshold_is_the_plans_own_where_it_comes_closer() {
        // A recovery plan that starts 0.2 m apart and opens: it can be continued.
        let m = model();
        let a = plan(&m, [-0.1, 0.0], &[[-0.3, 0.0]; 10]);
        let b = plan(&m, [0.1, 0.0], &[[0.3, 0.0]; 10]);
        let c = Continuation::build(&m, &[a, b], 0.33);
        assert!(c.threshold_m < 0.33);
        assert_eq!(c.safe_steps, None);
    }

    #[test]
    fn feedback_pulls_towards_the_predicted_path_and_is_bounded() {
        let m = model();
        let p = plan(&m, [0.0, 0.0], &[[0.0, 0.0]; 10]);
        let c = Continuation::build(&m, &[p], 0.33);
        let v = c.command_with_feedback(&m, 0, 5, [0.1, 0.0]);
        assert!((v[0] + 0.1 * FEEDBACK_GAIN_PER_S).abs() < 1e-9 && v[1].abs() < 1e-12);
        let far = c.command_with_feedback(&m, 0, 5, [0.0, 3.0]);
        assert!((far[0].hypot(far[1]) - FEEDBACK_MAX_MPS).abs() < 1e-9);
    }
}
