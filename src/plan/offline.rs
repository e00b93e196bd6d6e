//! Offline planning, the work behind `cfswarm plan SCENARIO.toml [--solver …] [--horizon N]
//! [--mpc STEPS] [--json]`: either one plan over a long horizon (N = 100 by default, as the
//! seed's Sections 6.3/7.2), or the receding-horizon loop simulated on the planning model
//! (as the seed's Figures 6.5 and 7.3): each period the planner runs, its command is applied
//! (one period late when delay compensation is on, as on the real link) and the model steps.
//!
//! The report is serde-serialisable (for `--json`) and printable. Positions in m, inputs in
//! the model's units (m/s for the Crazyflie model), times in s, compute times in ms.

use std::collections::BTreeMap;
use std::fmt;

use nalgebra::DVector;
use serde::Serialize;

use super::PlanError;
use super::config::{Formulation, SolverKind};
use super::outcome::{PlanOutcome, Residual, Separation, min_separation};
use super::planner::{AgentRequest, PlanRequest, Planner};
use super::scenario::Scenario;

/// Horizon of one-shot plans unless overridden.
pub const ONE_SHOT_HORIZON: usize = 100;
/// An agent within this distance of its target has reached it, m.
pub const REACHED_M: f64 = 0.05;
/// A plan closer than Δ by more than this is short of Δ, m.
pub const SHORT_M: f64 = 0.001;

/// Command-line choices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OfflineOptions {
    /// Overrides `mpc.solver`.
    pub solver: Option<SolverKind>,
    /// Overrides the horizon (one-shot default 100; receding-horizon default `mpc.horizon`).
    pub horizon: Option<usize>,
    /// Run the receding-horizon loop for this many periods instead of one plan.
    pub mpc_steps: Option<usize>,
}

/// Order statistics of a set of durations, ms.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Stats {
    pub median: f64,
    pub p99: f64,
    pub max: f64,
    pub mean: f64,
}

impl Stats {
    /// Statistics of `values` (zeros when empty).
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Self {
            median: at(0.5),
            p99: at(0.99),
            max: v[v.len() - 1],
            mean: v.iter().sum::<f64>() / v.len() as f64,
        }
    }
}

/// One agent in a report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AgentRun {
    pub start_m: [f64; 2],
    pub target_m: [f64; 2],
    /// Positions at each step, m (the plan for one-shot, the simulated flight otherwise).
    pub positions_m: Vec<[f64; 2]>,
    /// Inputs applied at each step.
    pub inputs: Vec<[f64; 2]>,
    /// Distance to the target at the end, m.
    pub final_distance_m: f64,
    /// First time from which the agent stays within [`REACHED_M`] of its target, s.
    pub reached_at_s: Option<f64>,
}

/// What an offline run produced.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OfflineReport {
    pub scenario: String,
    pub solver: SolverKind,
    pub formulation: Formulation,
    /// `one_shot` or `receding_horizon`.
    pub mode: &'static str,
    pub horizon: usize,
    pub step_s: f64,
    pub delta_m: f64,
    /// Planner calls made.
    pub calls: usize,
    /// How many calls ended with each status.
    pub statuses: BTreeMap<String, usize>,
    /// Calls whose plan may be flown.
    pub usable_calls: usize,
    /// Usable plans whose own predicted separation falls below Δ − [`SHORT_M`] (recovery
    /// plans when Δ cannot be met, or a planner bug).
    pub plans_short_of_delta: usize,
    /// Recovery plans: the most a row asked less than Δ (corridors: Δ/2), m.
    pub max_relaxation_m: Option<f64>,
    /// One-shot: the plan's objective Σ F_i. Receding horizon: the flown cost
    /// Σ_k Σ_i ‖s_i(k) − r_i‖²_Q + ‖u_i(k)‖²_R.
    pub objective: f64,
    /// Linearisations (centralised) or ADMM iterations (distributed) per call.
    pub iterations_total: u64,
    pub iterations_max: u32,
    /// Wall time per planner call, ms.
    pub call_ms: Stats,
    /// CPU time of the calling thread per call, ms: the whole solve for the centralised
    /// planner; for the decentralised ones only what runs on the caller (each agent's own
    /// work is `agent_compute_ms`). Unlike wall time it does not grow with the number of
    /// other jobs sharing the cores.
    pub call_cpu_ms: Stats,
    /// Distributed: each agent's compute time per call, ms.
    pub agent_compute_ms: Option<Stats>,
    /// Calls that took longer than `mpc.time_budget_ms` (offline runs do not enforce it).
    pub calls_over_budget: usize,
    /// Closest approach over the run; `step` is the step index (time = step × T).
    pub min_separation: Option<Separation>,
    /// ADMM residuals of the one-shot plan.
    pub residuals: Vec<Residual>,
    pub agents: Vec<AgentRun>,
}

/// Runs `scenario` as `options` say.
pub fn run_offline(
    scenario: &Scenario,
    options: &OfflineOptions,
) -> Result<OfflineReport, PlanError> {
    let mut config = scenario.mpc.clone();
    if let Some(s) = options.solver {
        config.solver = s;
    }
    let one_shot = options.mpc_steps.is_none();
    config.horizon = options.horizon.unwrap_or(if one_shot {
        ONE_SHOT_HORIZON
    } else {
        config.horizon
    });
    let budget_ms = config.time_budget_ms;
    // Offline runs measure compute time but never let it change the result.
    config.time_budget_ms = 60_000.0;
    if one_shot {
        config.delay_compensation = false;
        config.admm_max_iterations = scenario.one_shot_admm_iterations;
    }
    let model = scenario.build_model(config.period_s)?;
    let m = scenario.agents.len();
    let mut planner = Planner::new(&config, model.clone(), m)?;
    let mut states: Vec<DVector<f64>> = scenario
        .agents
        .iter()
        .map(|a| model.rest_state(a.start_m))
        .collect();
    let refs: Vec<DVector<f64>> = scenario
        .agents
        .iter()
        .map(|a| model.reference(a.target_m))
        .collect();
    let mut applied = vec![[0.0; 2]; m];
    let mut positions: Vec<Vec<[f64; 2]>> =
        states.iter().map(|s| vec![model.position(s)]).collect();
    let mut inputs: Vec<Vec<[f64; 2]>> = vec![Vec::new(); m];
    let mut report = OfflineReport {
        scenario: scenario.name.clone(),
        solver: config.solver,
        formulation: config.formulation,
        mode: if one_shot {
            "one_shot"
        } else {
            "receding_horizon"
        },
        horizon: config.horizon,
        step_s: config.period_s,
        delta_m: scenario.delta_m,
        calls: 0,
        statuses: BTreeMap::new(),
        usable_calls: 0,
        plans_short_of_delta: 0,
        max_relaxation_m: None,
        objective: 0.0,
        iterations_total: 0,
        iterations_max: 0,
        call_ms: Stats::default(),
        call_cpu_ms: Stats::default(),
        agent_compute_ms: None,
        calls_over_budget: 0,
        min_separation: None,
        residuals: Vec::new(),
        agents: Vec::new(),
    };
    let mut call_ms = Vec::new();
    let mut call_cpu_ms = Vec::new();
    let mut agent_ms = Vec::new();
    let mut record = |out: &PlanOutcome, report: &mut OfflineReport| {
        report.calls += 1;
        *report
            .statuses
            .entry(out.status.name().to_string())
            .or_default() += 1;
        if out.is_usable() {
            report.usable_calls += 1;
            if out
                .min_separation
                .is_some_and(|sep| sep.distance_m < scenario.delta_m - SHORT_M)
            {
                report.plans_short_of_delta += 1;
            }
        }
        if let Some(r) = out.relaxation_m {
            report.max_relaxation_m = Some(report.max_relaxation_m.map_or(r, |m: f64| m.max(r)));
        }
        report.iterations_total += u64::from(out.iterations);
        report.iterations_max = report.iterations_max.max(out.iterations);
        call_ms.push(out.timings.total_ms);
        call_cpu_ms.push(out.timings.cpu_ms);
        agent_ms.extend(out.timings.per_agent.iter().map(|t| t.compute_ms));
        if out.timings.total_ms > budget_ms {
            report.calls_over_budget += 1;
        }
    };
    let steps = options.mpc_steps.unwrap_or(0);
    if one_shot {
        let out = planner.plan(&request(scenario, &states, &applied))?;
        record(&out, &mut report);
        report.objective = out.objective.unwrap_or(f64::NAN);
        report.residuals = out.residuals.clone();
        for (i, a) in out.agents.iter().enumerate() {
            positions[i] = a.positions_m.clone();
            inputs[i] = a.inputs.clone();
        }
    } else {
        for _ in 0..steps {
            let out = planner.plan(&request(scenario, &states, &applied))?;
            record(&out, &mut report);
            let commands = out.commands();
            for i in 0..m {
                // With delay compensation the command takes effect one period later.
                let u = if config.delay_compensation {
                    applied[i]
                } else {
                    commands[i]
                };
                let u_vec = DVector::from_column_slice(&u);
                let e = &states[i] - &refs[i];
                report.objective += (e.transpose() * &planner.cost().q * &e)[(0, 0)]
                    + (u_vec.transpose() * &planner.cost().r * &u_vec)[(0, 0)];
                states[i] = model.propagate(&states[i], &u_vec);
                positions[i].push(model.position(&states[i]));
                inputs[i].push(u);
                applied[i] = commands[i];
            }
        }
    }
    report.call_ms = Stats::of(&call_ms);
    report.call_cpu_ms = Stats::of(&call_cpu_ms);
    report.agent_compute_ms = (!agent_ms.is_empty()).then(|| Stats::of(&agent_ms));
    report.min_separation = min_separation(&positions);
    report.agents = scenario
        .agents
        .iter()
        .zip(positions)
        .zip(inputs)
        .map(|((a, p), u)| {
            let dist = |q: &[f64; 2]| (q[0] - a.target_m[0]).hypot(q[1] - a.target_m[1]);
            let reached = p
                .iter()
                .rposition(|q| dist(q) > REACHED_M)
                .map_or(0, |k| k + 1);
            AgentRun {
                start_m: a.start_m,
                target_m: a.target_m,
                final_distance_m: p.last().map_or(f64::NAN, dist),
                reached_at_s: (reached < p.len()).then_some(reached as f64 * config.period_s),
                positions_m: p,
                inputs: u,
            }
        })
        .collect();
    Ok(report)
}

fn request(scenario: &Scenario, states: &[DVector<f64>], applied: &[[f64; 2]]) -> PlanRequest {
    PlanRequest {
        agents: scenario
            .agents
            .iter()
            .zip(states)
            .zip(applied)
            .map(|((a, s), u)| AgentRequest {
                state: s.iter().copied().collect(),
                target_m: a.target_m,
                applied_input: *u,
            })
            .collect(),
        delta_m: scenario.delta_m,
        obstacles: Vec::new(),
    }
}

impl fmt::Display for OfflineReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{}: {} {} ({}), N = {}, T = {} s, Δ = {} m",
            self.scenario,
            self.solver,
            self.mode.replace('_', " "),
            match self.formulation {
                Formulation::Sparse => "sparse",
                Formulation::Condensed => "condensed",
            },
            self.horizon,
            self.step_s,
            self.delta_m
        )?;
        let statuses: Vec<String> = self
            .statuses
            .iter()
            .map(|(k, v)| format!("{k} ×{v}"))
            .collect();
        writeln!(
            f,
            "  calls: {} ({}); usable {}, plans short of Δ {}{}",
            self.calls,
            statuses.join(", "),
            self.usable_calls,
            self.plans_short_of_delta,
            self.max_relaxation_m.map_or(String::new(), |r| format!(
                ", recovery relaxed rows by up to {r:.3} m"
            ))
        )?;
        writeln!(f, "  objective: {:.4}", self.objective)?;
        writeln!(
            f,
            "  iterations per call: mean {:.2}, max {}",
            self.iterations_total as f64 / self.calls.max(1) as f64,
            self.iterations_max
        )?;
        let s = &self.call_ms;
        writeln!(
            f,
            "  call time: median {:.2} ms, p99 {:.2} ms, max {:.2} ms ({} over the budget)",
            s.median, s.p99, s.max, self.calls_over_budget
        )?;
        let c = &self.call_cpu_ms;
        writeln!(
            f,
            "  call CPU time (planning thread): median {:.2} ms, p99 {:.2} ms, max {:.2} ms",
            c.median, c.p99, c.max
        )?;
        if let Some(a) = &self.agent_compute_ms {
            writeln!(
                f,
                "  per-agent compute: median {:.2} ms, p99 {:.2} ms, max {:.2} ms",
                a.median, a.p99, a.max
            )?;
        }
        if let Some(r) = self.residuals.last() {
            writeln!(
                f,
                "  ADMM residuals after {} iterations: primal {:.2e} m, dual {:.2e}",
                r.iteration, r.primal_m, r.dual
            )?;
        }
        if let Some(sep) = &self.min_separation {
            writeln!(
                f,
                "  closest approach: {:.3} m between agents {} and {} at t = {:.1} s{}",
                sep.distance_m,
                sep.agents.0 + 1,
                sep.agents.1 + 1,
                sep.step as f64 * self.step_s,
                if sep.distance_m + 1e-6 < self.delta_m {
                    "  (below Δ!)"
                } else {
                    ""
                }
            )?;
        }
        writeln!(
            f,
            "  agent  start           target          final dist  reached"
        )?;
        for (i, a) in self.agents.iter().enumerate() {
            writeln!(
                f,
                "  {:>5}  ({:>5.2}, {:>5.2})  ({:>5.2}, {:>5.2})  {:>8.3} m  {}",
                i + 1,
                a.start_m[0],
                a.start_m[1],
                a.target_m[0],
                a.target_m[1],
                a.final_distance_m,
                a.reached_at_s
                    .map_or("no".to_string(), |t| format!("{t:.1} s"))
            )?;
        }
        Ok(())
    }
}
