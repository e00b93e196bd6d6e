//! The centralised problem (6.12)/(6.26) solved by successive linearisation (Section 6.1):
//! linearise the separation around a nominal (the shifted previous plan, or the solution
//! without separation rows), solve, re-linearise around the new solution, and stop when the
//! objective changes by less than ε of its value, when no separation row binds (then the QP
//! solution is the optimum without separation and keeps it, so it is globally optimal), at
//! the linearisation cap, or when another QP would not fit in the time budget.
//!
//! When the first nominal is the shifted previous plan and the QP is large (a crowd, see
//! [`REAL_TIME_ROWS`]), the call stops after its first plan that keeps Δ (a real-time
//! iteration: the linearisation goes on in the next call).
//!
//! Rows are generated lazily. A (pair, step) can only need a row if the agents can meet at
//! that step at all ([`may_meet`] on the free responses with the model's exact reach); of
//! those, only the ones whose nominal comes within Δ + [`NEAR_M`] get a row. Every other
//! reachable (pair, step) is checked on the solution, and any that comes closer than Δ gets a
//! row (together with every reachable (pair, step) near that solution) and the QP is solved
//! again, so every returned plan keeps the separation for every
//! pair — except a recovery plan (status `recovering`), returned when Δ cannot be met from
//! the start states, whose rows ask only for what each pair can reach. The QP's pattern holds exactly the rows in use: it is rebuilt (clarabel setup, a
//! few percent of a solve) whenever the set of rows changes. An inactive row kept in the
//! pattern still costs fill in clarabel's KKT factorisation, which is where a solve's time
//! goes (three quarters of it, measured with perf on ten agents, N = 20): keeping rows
//! within Δ + 1 m in the pattern "to last for several calls" made that case's p99 call 102 ms
//! against 27 ms now, and ten agents at N = 10 21 ms against 15 ms. Positions in m, times
//! in s.

use std::collections::{BTreeSet, HashMap};

use nalgebra::DVector;

mod obstacles;
mod rows;

use super::PlanError;
use super::collision::may_meet;
use super::config::MpcConfig;
use super::horizon::{
    HalfPlane, HorizonQp, ObstacleRow, SepRow, Trajectory, positions, total_cost,
};
use super::model::{PlanCost, PlanModel};
use super::outcome::PlanStatus;
use super::planner::{Clock, PlanObstacle};
use super::qp::QpStatus;

/// Rows for (pair, step) whose nominal distance is below Δ + this, m (any other (pair, step)
/// that comes closer than Δ in a solution gets its row then: the lazy rows above). 0.1 m
/// against 0.5 m: plans within 0.2 % of the objective, a third of the p99 call time.
pub(crate) const NEAR_M: f64 = 0.1;
/// Over the last this many steps of the horizon the near margin grows by [`TAIL_STEP_M`] per
/// step (k = N − 2, N − 1, N: +0.1, +0.2, +0.3 m at N = 10). The nominal's tail is the least
/// reliable part of it (the shifted plan's last step is its last state coasting), and the
/// lazy re-solves were the tail's: in the 50-agent ring's crowd a QP moved p(N − 1) and p(N)
/// 0.2–0.8 m from the nominal, and nearly every row-less (pair, step) it brought under Δ sat
/// at k = N − 1 or N, each costing a full second solve (80–130 ms there).
pub(crate) const TAIL_STEPS: usize = 3;
/// A call linearised around the shifted previous plan stops after its first plan when its QP
/// holds at least this many separation rows (the real-time iteration in
/// [`CentralSolver::solve`]). Row count, not measured time, so that a plan does not depend on
/// the machine's load: the seed's three-agent scenarios (≤ 30 rows) iterate as before, the
/// crowds of 25 and 50 agents (200–900 rows, 25–130 ms per QP) take one QP per call.
/// Measured (`cfswarm plan --generate ring:M --mpc 200|280 --solver centralised`, test
/// build, load ≈ 5): ring:50 CPU per call p99 106 ms at 200 rows, 113 at 100, 147 at 0.
const REAL_TIME_ROWS: usize = 200;
/// See [`TAIL_STEPS`], m per step.
pub(crate) const TAIL_STEP_M: f64 = 0.1;
/// The tail is widened only in swarms of this many agents or more: the lazy tail re-solves it
/// saves are the crowds' (25 and 50 agents); a few agents' QPs are cheap, and widening their
/// tail only moves their plans (sim-10's off-board margins moved by 15–30 mm with it).
pub(crate) const TAIL_MIN_AGENTS: usize = 20;
/// A solution this close to its nominal is a fixed point of the linearisation, m.
const FIXED_POINT_M: f64 = 1e-6;
/// A separation row with more slack than this at the solution does not bind, m (interior-point
/// solutions of binding rows sit within ~1e-8 of them).
const SLACK_M: f64 = 1e-4;
/// A row-less (pair, step) closer than Δ − this in a solution gets a row, m.
const VIOLATION_M: f64 = 1e-6;
/// In recovery (see [`CentralSolver::solve`]), the share of each agent's reach u_max·L(k) a
/// row may ask for. That reach is the box corner's (|u_x| = |u_y| = u_max), √2 times what an
/// agent can surely move along any one direction; 0.35 asks for half of the latter, so that
/// two rows pulling one agent different ways can both be met.
const RECOVERY_REACH_SHARE: f64 = 0.35;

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
    /// Recovery: the most a row of the returned plan asks less than Δ, m.
    pub relaxation_m: Option<f64>,
}

struct Built {
    rows: Vec<SepRow>,
    /// The obstacle rows the pattern holds (the call's, see `obstacles`).
    obstacle_rows: Vec<ObstacleRow>,
    index: HashMap<SepRow, usize>,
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
    /// Calls left in which blocked pairs are not turned, because a recent call's turned rows
    /// were infeasible (see [`TURN_PAUSE_CALLS`]).
    turn_paused_calls: u32,
    /// Turn attempts in a row that were infeasible (the pause doubles with each, see
    /// [`TURN_PAUSE_DOUBLINGS`]).
    turn_failures: u32,
}

/// After a call whose turned rows (see `linearise_pair`) were infeasible, the next this many
/// calls linearise plainly from the start. In a crowd (rings of 25–50 crossing the centre)
/// the turned rows of many blocked pairs exclude each other call after call, and proving that
/// costs a full interior-point solve (20–27 iterations, the most expensive QP of the call)
/// before the plain rows are tried; the call that failed used the plain rows anyway, so its
/// successors start where it ended. Turning resumes after the pause, so a head-on pair that
/// the plain rows leave stuck is still turned within a second.
const TURN_PAUSE_CALLS: u32 = 10;
/// Each further failure of the turned rows in a row doubles the pause, up to this many times
/// (10, 20, 40, 80 calls): in a crowd the first turn attempt after each 10-call pause failed
/// again (ring:25: at calls 21 and 32, each proof 35–51 ms of CPU), so the base pause alone
/// re-proved it every 1.1 s while the crowd lasted. A call whose turned rows are feasible
/// resets it.
const TURN_PAUSE_DOUBLINGS: u32 = 3;

/// Per-call data the loop needs next to the solver.
struct Call<'a> {
    s0: &'a [DVector<f64>],
    /// p_i(0), m.
    start: Vec<[f64; 2]>,
    refs: &'a [DVector<f64>],
    delta_m: f64,
    /// (pair, step)s whose agents can meet, from the free responses.
    reachable: Vec<SepRow>,
    /// Zero-input predictions p_i(k), k = 0..=N, m.
    free: Vec<Vec<[f64; 2]>>,
    /// Recovery rows: each row asks only for the separation the pair can reach (see
    /// [`CentralSolver::solve`]).
    recover: bool,
    /// Obstacle rows of this call, linearised once around its first nominal (any unit η keeps
    /// the separation, so they need not follow the re-linearisations).
    obstacles: Vec<(ObstacleRow, HalfPlane)>,
    solve_s: f64,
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
            turn_paused_calls: 0,
            turn_failures: 0,
        }
    }

    /// Forgets what earlier calls learnt (a new mission).
    pub(crate) fn reset(&mut self) {
        self.turn_paused_calls = 0;
        self.turn_failures = 0;
    }

    /// Solves from the start states `s0` towards the reference states `refs`. `nominal` is
    /// positions `[agent][k]`, k = 0..=N, to linearise around first. Stops re-linearising
    /// when another QP would end after `deadline_s` (on `clock`).
    #[allow(clippy::too_many_arguments)] // the call's data, as the other solvers take it
    pub(crate) fn solve(
        &mut self,
        s0: &[DVector<f64>],
        refs: &[DVector<f64>],
        delta_m: f64,
        obstacles: &[PlanObstacle],
        nominal: Option<Vec<Vec<[f64; 2]>>>,
        clock: &dyn Clock,
        deadline_s: f64,
    ) -> Result<CentralRun, PlanError> {
        let t_start = clock.now_s();
        let n_h = self.config.horizon;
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
        let mut reachable = Vec::new();
        for i in 0..self.agents {
            for j in i + 1..self.agents {
                let steps = free[i].iter().zip(&free[j]).zip(&self.reach_m).enumerate();
                for (k, ((f_i, f_j), reach)) in steps.skip(1) {
                    if may_meet(*f_i, *f_j, *reach, delta_m, 0.0) {
                        reachable.push(SepRow { i, j, k });
                    }
                }
            }
        }
        // A pair that cannot get Δ apart at some step even at full effort
        // (‖f_i(k) − f_j(k)‖ + 2·u_max·L(k) < Δ bounds every plan's distance) makes the plain
        // rows infeasible for certain: plan in recovery from the first QP.
        let recover = reachable.iter().any(|r| {
            let (a, b) = (free[r.i][r.k], free[r.j][r.k]);
            (a[0] - b[0]).hypot(a[1] - b[1]) + 2.0 * self.reach_m[r.k] < delta_m
        });
        let obstacle_rows = self.obstacle_rows(&free, nominal.as_deref(), refs, delta_m, obstacles);
        let mut call = Call {
            s0,
            start: free.iter().map(|f| f[0]).collect(),
            refs,
            delta_m,
            reachable,
            free,
            recover,
            obstacles: obstacle_rows,
            solve_s: 0.0,
        };
        let mut run = CentralRun {
            status: PlanStatus::Solved,
            reason: None,
            trajectories: Vec::new(),
            objective: None,
            history: Vec::new(),
            linearisations: 0,
            assembly_s: 0.0,
            solve_s: 0.0,
            relaxation_m: None,
        };
        let no_rows = BTreeSet::new();
        let pattern_fits = self.built.as_ref().is_some_and(|b| {
            b.obstacle_rows.len() == call.obstacles.len()
                && b.obstacle_rows
                    .iter()
                    .zip(&call.obstacles)
                    .all(|(a, o)| *a == o.0)
        });
        if !pattern_fits {
            let kept: BTreeSet<SepRow> = self
                .built
                .as_ref()
                .map_or(no_rows.clone(), |b| b.rows.iter().copied().collect());
            self.rebuild(&call, &kept)?;
        }

        // Without a nominal (or when no pair can meet): solve without separation rows.
        let mut from_previous = nominal.is_some();
        let mut nominal = match nominal {
            Some(n) if !call.reachable.is_empty() => n,
            _ => {
                let (status, trajs) = self.solve_without_rows(&mut call, clock)?;
                if !status.has_solution() {
                    return Ok(finish(run, status, None, clock, t_start, call.solve_s));
                }
                if call.reachable.is_empty() {
                    run.objective = Some(total_cost(&self.cost, &trajs, refs));
                    run.trajectories = trajs;
                    return Ok(finish(run, status, None, clock, t_start, call.solve_s));
                }
                from_previous = false;
                positions(&self.model, &trajs)
            }
        };
        let near_m = NEAR_M;
        let mut rows_on: BTreeSet<SepRow> = self
            .near_rows(&call, &nominal, near_m)
            .into_iter()
            .collect();

        let mut previous_objective: Option<f64> = None;
        let mut tried_free = false;
        // How far the braking plan comes short of Δ, when it does, m.
        let mut braking_short_m: Option<f64> = None;
        let mut relaxation_m: f64 = 0.0;
        let mut last_iteration_s = 0.0;
        let turn_allowed = self.turn_paused_calls == 0;
        self.turn_paused_calls = self.turn_paused_calls.saturating_sub(1);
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
            // Out of time stops the loop only once there is a plan to return.
            let have_plan = !run.trajectories.is_empty();
            if have_plan && t_iter + last_iteration_s > deadline_s {
                run.status = PlanStatus::IterationCap;
                run.reason = Some(format!(
                    "stopped after {} linearisations to stay within the time budget",
                    run.linearisations
                ));
                break;
            }
            // Blocked pairs are turned in the first linearisation of a call only: that is
            // the push round the other agent; re-linearising plainly around the result then
            // converges instead of chasing a turned row every iteration.
            let turn = run.linearisations == 0 && turn_allowed;
            let rows_set = self.set_rows(&mut call, &nominal, &rows_on, turn)?;
            let t_solve = clock.now_s();
            let res = self.qp()?.solve()?;
            call.solve_s += clock.now_s() - t_solve;
            run.linearisations += 1;
            if res.status == QpStatus::Infeasible && turn {
                // Turned rows of several blocked pairs can exclude each other; try plain rows.
                self.turn_paused_calls =
                    TURN_PAUSE_CALLS << self.turn_failures.min(TURN_PAUSE_DOUBLINGS);
                self.turn_failures += 1;
                last_iteration_s = clock.now_s() - t_iter;
                continue;
            }
            if res.status == QpStatus::Infeasible && !tried_free && !call.recover {
                // Before concluding that Δ cannot be met: the free response (zero velocity
                // references, the firmware's fastest stop) is a plan; if it keeps Δ for every
                // reachable (pair, step), the rows linearised around it are met by it, so
                // that QP is feasible.
                tried_free = true;
                if let Some(short) = self.short_of_delta(&call, &call.free) {
                    braking_short_m = Some(short);
                } else {
                    nominal = call.free.clone();
                    rows_on.extend(self.near_rows(&call, &nominal, near_m));
                    last_iteration_s = clock.now_s() - t_iter;
                    continue;
                }
            }
            if res.status == QpStatus::Infeasible && from_previous {
                // The shifted previous plan may linearise badly; start once more from the
                // solution without separation rows.
                from_previous = false;
                let (status, trajs) = self.solve_without_rows(&mut call, clock)?;
                if !status.has_solution() {
                    return Ok(finish(run, status, None, clock, t_start, call.solve_s));
                }
                nominal = positions(&self.model, &trajs);
                rows_on.extend(self.near_rows(&call, &nominal, near_m));
                last_iteration_s = clock.now_s() - t_iter;
                continue;
            }
            if res.status == QpStatus::Infeasible && !call.recover {
                // Recovery: agents already closer than Δ (or closing too fast to stop
                // outside it) cannot meet the rows. Rather than leave them braking in place
                // (where every later call is infeasible too), ask each row only for what
                // half of the agents' reach can give, ηᵀ(f_i(k) − f_j(k)) + 2·0.35·u_max·L(k)
                // with f the free responses, capped at Δ: the plan opens every short pair as
                // fast as it can while the others keep Δ.
                call.recover = true;
                last_iteration_s = clock.now_s() - t_iter;
                continue;
            }
            if !res.status.has_solution() {
                let reason = (res.status == QpStatus::Infeasible).then(|| {
                    format!("the linearised separation (Δ = {delta_m:.3} m) cannot be met from these states")
                });
                run.trajectories.clear();
                run.objective = None;
                return Ok(finish(
                    run,
                    res.status,
                    reason,
                    clock,
                    t_start,
                    call.solve_s,
                ));
            }
            let agents = self.agents;
            let qp = self.qp()?;
            let trajs: Vec<Trajectory> = (0..agents).map(|i| qp.trajectory(i)).collect();
            let new_nominal = positions(&self.model, &trajs);
            last_iteration_s = clock.now_s() - t_iter;
            // Lazy rows: a reachable (pair, step) without a row that comes too close gets one.
            let violated: Vec<SepRow> = call
                .reachable
                .iter()
                .filter(|r| !rows_on.contains(r))
                .filter(|r| {
                    let (a, b) = (new_nominal[r.i][r.k], new_nominal[r.j][r.k]);
                    (a[0] - b[0]).hypot(a[1] - b[1]) < delta_m - VIOLATION_M
                })
                .copied()
                .collect();
            if turn {
                // The turned rows were feasible: the next failure pauses for the base time.
                self.turn_failures = 0;
            }
            if !violated.is_empty() {
                // The next QP also gets the rows of every (pair, step) near in this
                // solution: in a crowd the violators sit at the end of the horizon (new
                // encounters entering it), and a pair the solution brought near is likely
                // to be the next violator; adding only the violated rows took up to four
                // rounds, each a full solve (ring:50: 54 extra QPs in 280 calls, 30 % of
                // the run's CPU).
                rows_on.extend(violated);
                rows_on.extend(self.near_rows(&call, &new_nominal, near_m));
                continue;
            }
            let objective = total_cost(&self.cost, &trajs, refs);
            run.history.push(objective);
            run.objective = Some(objective);
            run.trajectories = trajs;
            relaxation_m = rows_set
                .iter()
                .map(|(_, _, h)| delta_m - h.l)
                .fold(0.0, f64::max);
            let moved = max_deviation(&nominal, &new_nominal);
            // No separation row binds: the solution is the optimum without them, and (rows
            // being conservative, the others checked above) it keeps the true separation, so
            // it is globally optimal.
            let binding = rows_set.iter().any(|(_, r, row)| {
                let (a, b) = (new_nominal[r.i][r.k], new_nominal[r.j][r.k]);
                row.eta[0] * (a[0] - b[0]) + row.eta[1] * (a[1] - b[1]) - row.l < SLACK_M
            });
            let converged = previous_objective.is_some_and(|prev| {
                (objective - prev).abs() <= self.config.epsilon * objective.abs()
            });
            let settled = || {
                let next_on: BTreeSet<SepRow> = rows_on
                    .iter()
                    .copied()
                    .chain(self.near_rows(&call, &new_nominal, near_m))
                    .collect();
                self.next_change_is_small(&call, &rows_set, &new_nominal, &next_on, objective)
            };
            // Linearised around the shifted previous plan, a QP of [`REAL_TIME_ROWS`] rows or
            // more is the call's answer (the real-time iteration
            // of Diehl, Bock and Schlöder, SIAM J. Control Optim. 43(5), 2005): its plan keeps
            // Δ like any other iterate (the rows are conservative and every row-less
            // (pair, step) was checked above), and the next call linearises around it, so the
            // iterations of Section 6.1 continue across calls instead of within one. Smaller
            // QPs (a few agents) still iterate to the ε test within the call.
            let real_time = from_previous && rows_on.len() >= REAL_TIME_ROWS;
            if real_time || converged || !binding || moved <= FIXED_POINT_M || settled() {
                run.status = if res.status == QpStatus::Inaccurate {
                    PlanStatus::SolvedInaccurate
                } else {
                    PlanStatus::Solved
                };
                break;
            }
            previous_objective = Some(objective);
            nominal = new_nominal;
            rows_on.extend(self.near_rows(&call, &nominal, near_m));
        }
        if call.recover && !run.trajectories.is_empty() {
            run.status = PlanStatus::Recovering;
            run.relaxation_m = Some(relaxation_m);
            let why = match braking_short_m {
                Some(short) => {
                    format!("no linearisation meets it and braking comes {short:.3} m short")
                }
                None => "a pair cannot get Δ apart even at full effort".to_string(),
            };
            run.reason = Some(format!(
                "Δ = {delta_m:.3} m cannot be met at once from these states ({why}); the plan \
                 opens the short pairs as fast as it can, its rows ask up to {relaxation_m:.3} m \
                 less than Δ"
            ));
        }
        run.solve_s = call.solve_s;
        run.assembly_s = (clock.now_s() - t_start - call.solve_s).max(0.0);
        Ok(run)
    }
}

impl CentralSolver {
    /// How far positions `p[agent][k]` come short of Δ over the call's reachable
    /// (pair, step)s, m; None if they keep it.
    fn short_of_delta(&self, call: &Call, p: &[Vec<[f64; 2]>]) -> Option<f64> {
        let closest = call
            .reachable
            .iter()
            .map(|r| {
                let (a, b) = (p[r.i][r.k], p[r.j][r.k]);
                (a[0] - b[0]).hypot(a[1] - b[1])
            })
            .fold(f64::INFINITY, f64::min);
        (closest < call.delta_m).then_some(call.delta_m - closest)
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

fn max_deviation(a: &[Vec<[f64; 2]>], b: &[Vec<[f64; 2]>]) -> f64 {
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
        .fold(0.0, f64::max)
}
