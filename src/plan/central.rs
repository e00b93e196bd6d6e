//! The centralised problem (6.12)/(6.26) solved by successive linearisation (Section 6.1):
//! linearise the separation around a nominal (the shifted previous plan, or the solution
//! without separation rows), solve, re-linearise around the new solution, and stop when the
//! objective changes by less than ε of its value, when no separation row binds (then the QP
//! solution is the optimum without separation and keeps it, so it is globally optimal), at
//! the linearisation cap, or when another QP would not fit in the time budget.
//!
//! Only (pair, step) rows whose agents can meet at that step get coefficients
//! ([`collision::may_meet`] on the free responses with the model's exact reach); the QP's
//! pattern holds rows for the pairs that can meet within a margin, so it is rebuilt only
//! when a pair outside the pattern comes within reach. Positions in m, times in s.

use nalgebra::DVector;

use super::PlanError;
use super::collision::{PairGeometry, linearise_pair, may_meet};
use super::config::MpcConfig;
use super::horizon::{self, HorizonQp, HorizonShape, Trajectory};
use super::model::{PlanCost, PlanModel};
use super::outcome::PlanStatus;
use super::planner::Clock;
use super::qp::QpStatus;

/// Pairs that can come within this distance beyond Δ + reach get rows in the pattern, m.
const PATTERN_MARGIN_M: f64 = 1.0;
/// A solution this close to its nominal is a fixed point of the linearisation, m.
const FIXED_POINT_M: f64 = 1e-6;
/// A separation row with more slack than this at the solution does not bind, m (interior-point
/// solutions of binding rows sit within ~1e-8 of them).
const SLACK_M: f64 = 1e-4;

/// The result of one centralised solve.
pub(crate) struct CentralRun {
    pub status: PlanStatus,
    pub reason: Option<String>,
    /// Per agent; empty when there is no plan.
    pub trajectories: Vec<Trajectory>,
    pub objective: Option<f64>,
    /// Objective after each linearised QP.
    pub history: Vec<f64>,
    /// Linearised QPs solved.
    pub linearisations: u32,
    pub assembly_s: f64,
    pub solve_s: f64,
}

struct Built {
    pairs: Vec<(usize, usize)>,
    qp: Box<dyn HorizonQp>,
}

/// Holds the QP between calls so its data is updated, not rebuilt.
pub(crate) struct CentralSolver {
    model: PlanModel,
    cost: PlanCost,
    config: MpcConfig,
    agents: usize,
    /// u_max·L(k), k = 0..=N.
    reach_m: Vec<f64>,
    built: Option<Built>,
}

impl CentralSolver {
    pub(crate) fn new(
        model: &PlanModel,
        cost: &PlanCost,
        config: &MpcConfig,
        agents: usize,
    ) -> Self {
        let reach_m = model
            .reach_per_unit_input(config.horizon)
            .into_iter()
            .map(|l| l * config.u_max_mps)
            .collect();
        Self {
            model: model.clone(),
            cost: cost.clone(),
            config: config.clone(),
            agents,
            reach_m,
            built: None,
        }
    }

    /// Solves from the start states `s0` towards the reference states `refs`. `nominal` is
    /// positions `[agent][k]`, k = 0..=N, to linearise around first. Stops re-linearising
    /// when another QP would end after `deadline_s` (on `clock`).
    pub(crate) fn solve(
        &mut self,
        s0: &[DVector<f64>],
        refs: &[DVector<f64>],
        delta_m: f64,
        nominal: Option<Vec<Vec<[f64; 2]>>>,
        clock: &dyn Clock,
        deadline_s: f64,
    ) -> Result<CentralRun, PlanError> {
        let t_start = clock.now_s();
        let n_h = self.config.horizon;
        let mut solve_s = 0.0;

        // Which (pair, k) rows are needed, from the free responses (6.9) with u = 0.
        let free: Vec<Vec<[f64; 2]>> = s0
            .iter()
            .map(|s| {
                let mut s = s.clone();
                let mut out = vec![self.model.position(&s)];
                for _ in 0..n_h {
                    s = self.model.a_d() * s;
                    out.push(self.model.position(&s));
                }
                out
            })
            .collect();
        let mut needed_pairs = Vec::new();
        let mut pattern_pairs = Vec::new();
        for i in 0..self.agents {
            for j in i + 1..self.agents {
                let test = |margin| {
                    (1..=n_h)
                        .any(|k| may_meet(free[i][k], free[j][k], self.reach_m[k], delta_m, margin))
                };
                if test(0.0) {
                    needed_pairs.push((i, j));
                }
                if test(PATTERN_MARGIN_M) {
                    pattern_pairs.push((i, j));
                }
            }
        }
        let rebuild = match &self.built {
            None => true,
            Some(b) => {
                needed_pairs.iter().any(|p| !b.pairs.contains(p))
                    || b.pairs.len() > 2 * pattern_pairs.len() + 4
            }
        };
        if rebuild {
            let shape = HorizonShape {
                agents: self.agents,
                horizon: n_h,
                pairs: pattern_pairs,
                arena: self.config.arena,
                u_max: self.config.u_max_mps,
                time_limit_s: self.config.time_budget_ms * 1e-3,
            };
            let qp = horizon::build(
                self.config.formulation,
                &self.model,
                &self.cost,
                shape.clone(),
            )?;
            self.built = Some(Built {
                pairs: shape.pairs,
                qp,
            });
        }
        let Some(built) = self.built.as_mut() else {
            return Err(PlanError::Setup(
                "centralised QP missing after build".into(),
            ));
        };
        for i in 0..self.agents {
            built.qp.set_initial(i, &s0[i]);
            built.qp.set_reference(i, &refs[i]);
        }
        let active: Vec<Vec<bool>> = built
            .pairs
            .iter()
            .map(|&(i, j)| {
                (0..=n_h)
                    .map(|k| {
                        k > 0 && may_meet(free[i][k], free[j][k], self.reach_m[k], delta_m, 0.0)
                    })
                    .collect()
            })
            .collect();
        let any_active = active.iter().flatten().any(|&a| a);
        let mut run = CentralRun {
            status: PlanStatus::Solved,
            reason: None,
            trajectories: Vec::new(),
            objective: None,
            history: Vec::new(),
            linearisations: 0,
            assembly_s: 0.0,
            solve_s: 0.0,
        };

        // Solve with all rows inactive: the answer when no pair can meet, else the first nominal.
        let solve_unconstrained = |built: &mut Built, solve_s: &mut f64| -> Result<_, PlanError> {
            for (p, _) in built.pairs.iter().enumerate() {
                for k in 1..=n_h {
                    built.qp.set_separation(p, k, None);
                }
            }
            let t = clock.now_s();
            let res = built.qp.solve()?;
            *solve_s += clock.now_s() - t;
            Ok(res)
        };
        let mut from_previous = nominal.is_some();
        let mut nominal = match nominal {
            Some(n) if any_active => n,
            _ => {
                let res = solve_unconstrained(built, &mut solve_s)?;
                if !res.status.has_solution() {
                    return Ok(finish(run, res.status, None, clock, t_start, solve_s));
                }
                let trajs: Vec<Trajectory> =
                    (0..self.agents).map(|i| built.qp.trajectory(i)).collect();
                if !any_active {
                    run.objective = Some(total_cost(&self.cost, &trajs, refs));
                    run.trajectories = trajs;
                    let status = res.status;
                    return Ok(finish(run, status, None, clock, t_start, solve_s));
                }
                from_previous = false;
                positions(&self.model, &trajs)
            }
        };

        let mut previous_objective: Option<f64> = None;
        let mut last_status;
        let mut last_iteration_s = 0.0;
        loop {
            if run.linearisations >= self.config.max_linearisations {
                run.status = PlanStatus::IterationCap;
                run.reason = Some(format!(
                    "objective still changing after {} linearisations",
                    run.linearisations
                ));
                break;
            }
            let t_iter = clock.now_s();
            if run.linearisations > 0 && t_iter + last_iteration_s > deadline_s {
                run.status = PlanStatus::IterationCap;
                run.reason = Some(format!(
                    "stopped after {} linearisations to stay within the time budget",
                    run.linearisations
                ));
                break;
            }
            // (6.5)/(6.6)/(6.20) around the nominal, for the rows that are needed.
            let mut rows_set = Vec::new();
            for (p, &(i, j)) in built.pairs.iter().enumerate() {
                let (ri, rj) = (self.model.position(&refs[i]), self.model.position(&refs[j]));
                let geometry = PairGeometry {
                    delta_m,
                    goal_m: [ri[0] - rj[0], ri[1] - rj[1]],
                    reach_m: &self.reach_m[1..],
                };
                let rows = linearise_pair(&nominal[i][1..], &nominal[j][1..], &geometry, i, j);
                for k in 1..=n_h {
                    let row = active[p][k].then_some(rows[k - 1]);
                    built.qp.set_separation(p, k, row);
                    if let Some(row) = row {
                        rows_set.push((i, j, k, row));
                    }
                }
            }
            let t_solve = clock.now_s();
            let res = built.qp.solve()?;
            solve_s += clock.now_s() - t_solve;
            run.linearisations += 1;
            last_status = res.status;
            if res.status == QpStatus::Infeasible && from_previous {
                // The shifted previous plan may linearise badly; start once more from the
                // solution without separation rows.
                from_previous = false;
                let res = solve_unconstrained(built, &mut solve_s)?;
                if !res.status.has_solution() {
                    return Ok(finish(run, res.status, None, clock, t_start, solve_s));
                }
                let trajs: Vec<Trajectory> =
                    (0..self.agents).map(|i| built.qp.trajectory(i)).collect();
                nominal = positions(&self.model, &trajs);
                last_iteration_s = clock.now_s() - t_iter;
                continue;
            }
            if !res.status.has_solution() {
                let reason = (res.status == QpStatus::Infeasible).then(|| {
                    format!(
                        "the linearised separation (Δ = {delta_m} m) cannot be met from these states"
                    )
                });
                run.trajectories.clear();
                run.objective = None;
                return Ok(finish(run, res.status, reason, clock, t_start, solve_s));
            }
            let trajs: Vec<Trajectory> = (0..self.agents).map(|i| built.qp.trajectory(i)).collect();
            let objective = total_cost(&self.cost, &trajs, refs);
            run.history.push(objective);
            let new_nominal = positions(&self.model, &trajs);
            let moved = max_deviation(&nominal, &new_nominal);
            // No separation row binds: the solution is the optimum without them, and (rows
            // being conservative) it keeps the true separation, so it is globally optimal.
            let binding = rows_set.iter().any(|&(i, j, k, row)| {
                let (a, b) = (new_nominal[i][k], new_nominal[j][k]);
                row.eta[0] * (a[0] - b[0]) + row.eta[1] * (a[1] - b[1]) - row.l < SLACK_M
            });
            run.objective = Some(objective);
            run.trajectories = trajs;
            last_iteration_s = clock.now_s() - t_iter;
            let converged = previous_objective.is_some_and(|prev| {
                (objective - prev).abs() <= self.config.epsilon * objective.abs()
            });
            if converged || !binding || moved <= FIXED_POINT_M {
                run.status = if last_status == QpStatus::Inaccurate {
                    PlanStatus::SolvedInaccurate
                } else {
                    PlanStatus::Solved
                };
                break;
            }
            previous_objective = Some(objective);
            nominal = new_nominal;
        }
        let t_end = clock.now_s();
        run.solve_s = solve_s;
        run.assembly_s = (t_end - t_start - solve_s).max(0.0);
        Ok(run)
    }
}

/// Ends a run on a QP status that has no plan or a plan without linearisation.
fn finish(
    mut run: CentralRun,
    qp: QpStatus,
    reason: Option<String>,
    clock: &dyn Clock,
    t_start: f64,
    solve_s: f64,
) -> CentralRun {
    run.status = match qp {
        QpStatus::Solved => PlanStatus::Solved,
        QpStatus::Inaccurate => PlanStatus::SolvedInaccurate,
        QpStatus::Infeasible => PlanStatus::Infeasible,
        QpStatus::OutOfTime => PlanStatus::TimeBudgetExceeded,
        QpStatus::Failed => PlanStatus::SolverFailed,
    };
    run.reason = reason.or_else(|| match qp {
        QpStatus::Infeasible => Some("the QP is infeasible (arena or input bounds)".into()),
        QpStatus::OutOfTime => Some("clarabel ran out of the time budget".into()),
        QpStatus::Failed => Some("clarabel failed (numerical error or iteration limit)".into()),
        _ => None,
    });
    run.solve_s = solve_s;
    run.assembly_s = (clock.now_s() - t_start - solve_s).max(0.0);
    run
}

/// Σ_i F_i (6.13) with the terminal weight.
pub(crate) fn total_cost(cost: &PlanCost, trajs: &[Trajectory], refs: &[DVector<f64>]) -> f64 {
    trajs
        .iter()
        .zip(refs)
        .map(|(t, r)| cost.trajectory_cost(&t.states, &t.inputs, r))
        .sum()
}

/// Positions `[agent][k]`, k = 0..=N.
pub(crate) fn positions(model: &PlanModel, trajs: &[Trajectory]) -> Vec<Vec<[f64; 2]>> {
    trajs
        .iter()
        .map(|t| t.states.iter().map(|s| model.position(s)).collect())
        .collect()
}

fn max_deviation(a: &[Vec<[f64; 2]>], b: &[Vec<[f64; 2]>]) -> f64 {
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
        .fold(0.0, f64::max)
}
