//! One clarabel QP, built once per shape and re-solved with new data:
//! minimise ½ xᵀPx + qᵀx subject to A x + s = b, s ∈ {0}^{n_eq} × ℝ₊^{n_ineq}
//! (equality rows first, then rows meaning A x ≤ b).
//!
//! clarabel 0.11 allows `update_P/q/A/b` only when the problem structure was not changed at
//! setup: presolve off (it would drop rows with infinite bounds) and structural zeros kept
//! (`input_sparse_dropzeros = false`, the default). The pattern of P and A is fixed
//! ([`FixedCsc`]), values change in place; the equilibration computed at setup is reapplied
//! to new values by clarabel, so setup data should be representative (not all zeros).
//! clarabel is an interior-point method: every solve starts from its own initial point, so
//! "warm start" happens at the level of nominal trajectories and ADMM variables, not here.

use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};

use super::PlanError;
use super::csc::FixedCsc;

/// What one QP solve gave.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum QpStatus {
    /// Solved to full accuracy.
    Solved,
    /// clarabel's reduced-accuracy solution (`AlmostSolved`).
    Inaccurate,
    /// A certificate of primal infeasibility (full or reduced accuracy).
    Infeasible,
    /// clarabel's time limit.
    OutOfTime,
    /// Anything else: iteration limit, numerical error, no progress.
    Failed,
}

impl QpStatus {
    /// A solution worth using.
    pub(crate) fn has_solution(self) -> bool {
        matches!(self, QpStatus::Solved | QpStatus::Inaccurate)
    }
}

/// Summary of one solve; the primal solution is in [`Qp::x`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct QpSolve {
    pub status: QpStatus,
}

/// A QP whose data can be changed between solves.
pub(crate) struct Qp {
    solver: DefaultSolver<f64>,
    p: FixedCsc,
    a: FixedCsc,
    q: Vec<f64>,
    b: Vec<f64>,
    dirty: [bool; 4],
}

impl Qp {
    /// Sets up clarabel. `p` must be upper triangular; rows of `a` are `n_eq` equalities then
    /// `n_ineq` inequalities. `time_limit_s` bounds one solve.
    pub(crate) fn new(
        p: FixedCsc,
        q: Vec<f64>,
        a: FixedCsc,
        b: Vec<f64>,
        n_eq: usize,
        time_limit_s: f64,
    ) -> Result<Self, PlanError> {
        let m = a.csc().m;
        if n_eq > m || b.len() != m || q.len() != p.csc().n {
            return Err(PlanError::Setup(format!(
                "inconsistent sizes: n = {}, m = {m}, n_eq = {n_eq}, |b| = {}",
                q.len(),
                b.len()
            )));
        }
        let settings = DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: 100,
            time_limit: time_limit_s,
            // Measured on the planner's QPs: refinement costs a third of each solve and the
            // 1e-7 tolerances save one or two interior-point iterations; plans still agree
            // with an independent KKT solve to ~1e-9 (tests/plan_reference.rs).
            iterative_refinement_enable: false,
            tol_gap_abs: 1e-7,
            tol_gap_rel: 1e-7,
            tol_feas: 1e-7,
            ..DefaultSettings::default()
        };

        let mut cones = Vec::new();
        if n_eq > 0 {
            cones.push(ZeroConeT(n_eq));
        }
        if m > n_eq {
            cones.push(NonnegativeConeT(m - n_eq));
        }
        let solver = DefaultSolver::new(p.csc(), &q, a.csc(), &b, &cones, settings)
            .map_err(|e| PlanError::Setup(e.to_string()))?;
        if !solver.is_data_update_allowed() {
            return Err(PlanError::Setup(
                "clarabel changed the problem structure; in-place updates impossible".into(),
            ));
        }
        Ok(Self {
            solver,
            p,
            a,
            q,
            b,
            dirty: [false; 4],
        })
    }

    /// P (upper triangle); call [`FixedCsc::refresh`] is done at solve time.
    pub(crate) fn p_mut(&mut self) -> &mut FixedCsc {
        self.dirty[0] = true;
        &mut self.p
    }
    /// q.
    pub(crate) fn q_mut(&mut self) -> &mut [f64] {
        self.dirty[1] = true;
        &mut self.q
    }
    /// A.
    pub(crate) fn a_mut(&mut self) -> &mut FixedCsc {
        self.dirty[2] = true;
        &mut self.a
    }
    /// b.
    pub(crate) fn b_mut(&mut self) -> &mut [f64] {
        self.dirty[3] = true;
        &mut self.b
    }
    /// Pushes changed data into clarabel and solves.
    pub(crate) fn solve(&mut self) -> Result<QpSolve, PlanError> {
        let setup = |e: clarabel::solver::DataUpdateError| PlanError::Setup(e.to_string());
        if self.dirty[0] {
            self.p.refresh();
            self.solver
                .update_P(&self.p.values().to_vec())
                .map_err(setup)?;
        }
        if self.dirty[1] {
            self.solver.update_q(&self.q).map_err(setup)?;
        }
        if self.dirty[2] {
            self.a.refresh();
            self.solver
                .update_A(&self.a.values().to_vec())
                .map_err(setup)?;
        }
        if self.dirty[3] {
            self.solver.update_b(&self.b).map_err(setup)?;
        }
        self.dirty = [false; 4];
        self.solver.solve();
        let sol = &self.solver.solution;
        let status = match sol.status {
            SolverStatus::Solved => QpStatus::Solved,
            SolverStatus::AlmostSolved => QpStatus::Inaccurate,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpStatus::Infeasible
            }
            SolverStatus::MaxTime => QpStatus::OutOfTime,
            _ => QpStatus::Failed,
        };
        Ok(QpSolve { status })
    }

    /// The primal solution of the last solve.
    pub(crate) fn x(&self) -> &[f64] {
        &self.solver.solution.x
    }

    /// The dual solution of the last solve, one per row (≥ 0 for inequality rows): how much
    /// the optimum would fall per unit increase of that row's b.
    pub(crate) fn z(&self) -> &[f64] {
        &self.solver.solution.z
    }

    /// Row `row`'s multiplier from [`Self::z`], 0 before the first solve.
    pub(crate) fn dual(&self, row: usize) -> f64 {
        self.z().get(row).copied().unwrap_or(0.0)
    }
}
