//! The centralised QP's separation rows: which (pair, step)s get one, the QP pattern that
//! holds them (rebuilt when the set changes), and setting them linearised around a nominal (6.5)/(6.6)/(6.20).

use std::collections::{BTreeSet, HashMap};

use super::super::PlanError;
use super::super::collision::{PairGeometry, linearise_pair};
use super::super::horizon::{self, HalfPlane, HorizonQp, HorizonShape, SepRow, Trajectory};
use super::super::planner::Clock;
use super::super::qp::QpStatus;
use super::{
    Built, Call, CentralSolver, RECOVERY_REACH_SHARE, TAIL_MIN_AGENTS, TAIL_STEP_M, TAIL_STEPS,
    VIOLATION_M,
};

impl CentralSolver {
    pub(super) fn qp(&mut self) -> Result<&mut Box<dyn HorizonQp>, PlanError> {
        self.built
            .as_mut()
            .map(|b| &mut b.qp)
            .ok_or_else(|| PlanError::Setup("centralised QP missing".into()))
    }

    /// Reachable (pair, step)s whose nominal agents are within Δ + `margin_m`, widened by
    /// [`TAIL_STEP_M`] per step over the last [`TAIL_STEPS`] steps of the horizon in swarms of
    /// [`TAIL_MIN_AGENTS`] or more.
    pub(super) fn near_rows(
        &self,
        call: &Call,
        nominal: &[Vec<[f64; 2]>],
        margin_m: f64,
    ) -> Vec<SepRow> {
        let n_h = self.config.horizon;
        call.reachable
            .iter()
            .filter(|r| {
                let (a, b) = (nominal[r.i][r.k], nominal[r.j][r.k]);
                let tail_m = if self.agents >= TAIL_MIN_AGENTS {
                    TAIL_STEP_M * (r.k + TAIL_STEPS).saturating_sub(n_h) as f64
                } else {
                    0.0
                };
                (a[0] - b[0]).hypot(a[1] - b[1]) < call.delta_m + margin_m + tail_m
            })
            .copied()
            .collect()
    }

    /// The built QP with the call's start states and references set.
    fn load_call(&mut self, call: &Call) -> Result<&mut Built, PlanError> {
        let agents = self.agents;
        let b = self
            .built
            .as_mut()
            .ok_or_else(|| PlanError::Setup("QP missing".into()))?;
        for i in 0..agents {
            b.qp.set_initial(i, &call.s0[i]);
            b.qp.set_reference(i, &call.refs[i]);
        }
        for (n, (_, h)) in call.obstacles.iter().enumerate() {
            b.qp.set_obstacle(n, Some(*h));
        }
        Ok(b)
    }

    /// Builds a QP whose pattern holds the `rows`, with the call's data.
    pub(super) fn rebuild(
        &mut self,
        call: &Call,
        rows: &BTreeSet<SepRow>,
    ) -> Result<(), PlanError> {
        let rows: Vec<SepRow> = rows.iter().copied().collect();
        let shape = HorizonShape {
            agents: self.agents,
            horizon: self.config.horizon,
            rows: rows.clone(),
            obstacle_rows: call.obstacles.iter().map(|o| o.0).collect(),
            arena: self.config.arena,
            u_max: self.config.u_max_mps,
            time_limit_s: self.config.time_budget_ms * 1e-3,
        };
        let mut qp = horizon::build(self.config.formulation, &self.model, &self.cost, shape)?;
        for i in 0..self.agents {
            qp.set_initial(i, &call.s0[i]);
            qp.set_reference(i, &call.refs[i]);
        }
        for (n, (_, h)) in call.obstacles.iter().enumerate() {
            qp.set_obstacle(n, Some(*h));
        }
        let index = rows.iter().enumerate().map(|(n, r)| (*r, n)).collect();
        let obstacle_rows = call.obstacles.iter().map(|o| o.0).collect();
        self.built = Some(Built {
            rows,
            obstacle_rows,
            index,
            qp,
        });
        Ok(())
    }

    /// Makes sure the pattern holds exactly `rows_on` (rebuilding if not), then sets those rows linearised around `nominal` and every other
    /// row inactive. Returns the rows set, with their index in the QP.
    pub(super) fn set_rows(
        &mut self,
        call: &mut Call,
        nominal: &[Vec<[f64; 2]>],
        rows_on: &BTreeSet<SepRow>,
        turn_blocked: bool,
    ) -> Result<Vec<(usize, SepRow, HalfPlane)>, PlanError> {
        let fits = self.built.as_ref().is_some_and(|b| {
            rows_on.iter().all(|r| b.index.contains_key(r)) && b.rows.len() == rows_on.len()
        });
        if fits {
            self.load_call(call)?;
        } else {
            self.rebuild(call, rows_on)?;
        }
        let per_pair = self.linearised(call, nominal, rows_on, turn_blocked);
        let b = self
            .built
            .as_mut()
            .ok_or_else(|| PlanError::Setup("QP missing".into()))?;
        let mut set = Vec::with_capacity(rows_on.len());
        for (n, r) in b.rows.iter().enumerate() {
            let row = rows_on
                .contains(r)
                .then(|| per_pair.get(&(r.i, r.j)).map(|rows| rows[r.k - 1]))
                .flatten();
            b.qp.set_separation(n, row);
            if let Some(h) = row {
                set.push((n, *r, h));
            }
        }
        Ok(set)
    }

    /// (6.5)/(6.6)/(6.20) around `nominal` for every pair that has a row in `rows`, all
    /// steps (one linearisation per pair, index k − 1 for step k).
    pub(super) fn linearised(
        &self,
        call: &Call,
        nominal: &[Vec<[f64; 2]>],
        rows: &BTreeSet<SepRow>,
        turn_blocked: bool,
    ) -> HashMap<(usize, usize), Vec<HalfPlane>> {
        let n_h = self.config.horizon;
        let mut per_pair: HashMap<(usize, usize), Vec<HalfPlane>> = HashMap::new();
        for r in rows {
            per_pair.entry((r.i, r.j)).or_insert_with(|| {
                let (ri, rj) = (
                    self.model.position(&call.refs[r.i]),
                    self.model.position(&call.refs[r.j]),
                );
                let (pi, pj) = (call.start[r.i], call.start[r.j]);
                let geometry = PairGeometry {
                    delta_m: call.delta_m,
                    goal_m: [ri[0] - rj[0], ri[1] - rj[1]],
                    start_m: [pi[0] - pj[0], pi[1] - pj[1]],
                    turn_blocked,
                    reach_m: &self.reach_m[1..],
                };
                let mut rows = linearise_pair(
                    &nominal[r.i][1..=n_h],
                    &nominal[r.j][1..=n_h],
                    &geometry,
                    r.i,
                    r.j,
                );
                if call.recover {
                    // See `CentralSolver::solve`: what the pair can reach, capped at Δ.
                    for (k, h) in (1..=n_h).zip(rows.iter_mut()) {
                        let (fi, fj) = (call.free[r.i][k], call.free[r.j][k]);
                        let free_gap = h.eta[0] * (fi[0] - fj[0]) + h.eta[1] * (fi[1] - fj[1]);
                        let reachable = free_gap + 2.0 * RECOVERY_REACH_SHARE * self.reach_m[k];
                        h.l = h.l.min(reachable);
                    }
                }
                rows
            });
        }
        per_pair
    }

    /// Would linearising once more around `solution` change the objective by less than ε?
    /// The next rows are the tangents at the solution; evaluated at the solution they differ
    /// from the current rows by δ_r = (η_newᵀd − l_new) − (η_oldᵀd − l_old), which acts as
    /// moving row r's bound by δ_r, so the optimum moves by about Σ_r z_r·δ_r (z: the rows'
    /// multipliers). If the solution also satisfies every next row, it is (to first order)
    /// the next QP's solution, and the ε test (Section 6.1) can be applied one QP early.
    pub(super) fn next_change_is_small(
        &self,
        call: &Call,
        rows_set: &[(usize, SepRow, HalfPlane)],
        solution: &[Vec<[f64; 2]>],
        next_on: &BTreeSet<SepRow>,
        objective: f64,
    ) -> bool {
        let Some(b) = self.built.as_ref() else {
            return false;
        };
        let next = self.linearised(call, solution, next_on, false);
        let value = |r: &SepRow, h: &HalfPlane| {
            let (a, c) = (solution[r.i][r.k], solution[r.j][r.k]);
            h.eta[0] * (a[0] - c[0]) + h.eta[1] * (a[1] - c[1]) - h.l
        };
        let new_row = |r: &SepRow| next.get(&(r.i, r.j)).map(|rows| rows[r.k - 1]);
        if next_on
            .iter()
            .any(|r| new_row(r).is_none_or(|h| value(r, &h) < -VIOLATION_M))
        {
            return false;
        }
        let predicted: f64 = rows_set
            .iter()
            .filter_map(|(n, r, old)| {
                let new = new_row(r)?;
                Some(b.qp.separation_dual(*n) * (value(r, &new) - value(r, old)).abs())
            })
            .sum();
        predicted <= self.config.epsilon * objective.abs()
    }

    /// Solves with every separation row inactive.
    pub(super) fn solve_without_rows(
        &mut self,
        call: &mut Call,
        clock: &dyn Clock,
    ) -> Result<(QpStatus, Vec<Trajectory>), PlanError> {
        let agents = self.agents;
        let b = self.load_call(call)?;
        for n in 0..b.rows.len() {
            b.qp.set_separation(n, None);
        }
        let t = clock.now_s();
        let res = b.qp.solve()?;
        call.solve_s += clock.now_s() - t;
        let trajs = (0..agents).map(|i| b.qp.trajectory(i)).collect();
        Ok((res.status, trajs))
    }
}
