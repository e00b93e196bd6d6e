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
//!
//! clarabel is set up at the first solve, not at construction, so that its equilibration
//! (the row and column scaling it keeps for every later update) is computed from the data
//! actually solved. A row that is all zeros then (an unused separation row) is scaled from
//! the values it was built with instead ([`Qp::new`]'s `a` and `b`), since Ruiz scaling of a
//! zero row saturates and would scale the row badly once it is used. Measured on the
//! centralised planner's crowds (`cfswarm plan --generate ring:50 --mpc 280`): setting up on
//! representative values (unit rows, q = 0) took the QPs of 400 or more separation rows 20.6
//! interior-point iterations on average (up to 32); the same QPs set up on their own data
//! take 14–16.

use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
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
    /// clarabel, once set up (at the first solve).
    solver: Option<DefaultSolver<f64>>,
    settings: DefaultSettings<f64>,
    cones: Vec<SupportedConeT<f64>>,
    p: FixedCsc,
    a: FixedCsc,
    q: Vec<f64>,
    b: Vec<f64>,
    /// A's values and b as built: what a row that is all zeros at setup is scaled from.
    built_a: Vec<f64>,
    built_b: Vec<f64>,
    dirty: [bool; 4],
    /// What [`Qp::x`] and [`Qp::z`] give before the first solve.
    zeros_x: Vec<f64>,
    zeros_z: Vec<f64>,
}

impl Qp {
    /// A QP to be set up at its first solve. `p` must be upper triangular; rows of `a` are
    /// `n_eq` equalities then `n_ineq` inequalities, with representative values (see the
    /// module header). `time_limit_s` bounds one solve.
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
        let (built_a, built_b) = (a.values().to_vec(), b.clone());
        let zeros_x = vec![0.0; q.len()];
        Ok(Self {
            solver: None,
            settings,
            cones,
            p,
            a,
            q,
            b,
            built_a,
            built_b,
            dirty: [false; 4],
            zeros_x,
            zeros_z: vec![0.0; m],
        })
    }

    /// Sets clarabel up on the current data, with rows of A that are all zeros now taken as
    /// built (then overwritten by the current values, which reuse that scaling).
    fn set_up(&mut self) -> Result<DefaultSolver<f64>, PlanError> {
        let setup = |e: String| PlanError::Setup(e);
        let csc = self.a.csc();
        let mut row_used = vec![false; csc.m];
        for (&r, &v) in csc.rowval.iter().zip(&csc.nzval) {
            row_used[r] |= v != 0.0;
        }
        let substituted = csc
            .rowval
            .iter()
            .zip(&self.built_a)
            .any(|(&r, &v)| !row_used[r] && v != 0.0);
        let solver = if substituted {
            let (mut a_setup, mut b_setup) = (csc.clone(), self.b.clone());
            for (n, &r) in csc.rowval.iter().enumerate() {
                if !row_used[r] {
                    a_setup.nzval[n] = self.built_a[n];
                    b_setup[r] = self.built_b[r];
                }
            }
            let cones = &self.cones;
            DefaultSolver::new(
                self.p.csc(),
                &self.q,
                &a_setup,
                &b_setup,
                cones,
                self.settings.clone(),
            )
        } else {
            DefaultSolver::new(
                self.p.csc(),
                &self.q,
                csc,
                &self.b,
                &self.cones,
                self.settings.clone(),
            )
        };
        let mut solver = solver.map_err(|e| setup(e.to_string()))?;
        if !solver.is_data_update_allowed() {
            return Err(setup(
                "clarabel changed the problem structure; in-place updates impossible".into(),
            ));
        }
        if substituted {
            let update = |e: clarabel::solver::DataUpdateError| setup(e.to_string());
            solver.update_A(&self.a.csc().nzval).map_err(update)?;
            solver.update_b(&self.b).map_err(update)?;
        }
        Ok(solver)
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
    /// Pushes changed data into clarabel (setting it up at the first solve) and solves.
    pub(crate) fn solve(&mut self) -> Result<QpSolve, PlanError> {
        let setup = |e: clarabel::solver::DataUpdateError| PlanError::Setup(e.to_string());
        if self.dirty[0] {
            self.p.refresh();
        }
        if self.dirty[2] {
            self.a.refresh();
        }
        let solver = match self.solver.take() {
            None => self.set_up()?,
            Some(mut solver) => {
                if self.dirty[0] {
                    solver.update_P(&self.p.csc().nzval).map_err(setup)?;
                }
                if self.dirty[1] {
                    solver.update_q(&self.q).map_err(setup)?;
                }
                if self.dirty[2] {
                    solver.update_A(&self.a.csc().nzval).map_err(setup)?;
                }
                if self.dirty[3] {
                    solver.update_b(&self.b).map_err(setup)?;
                }
                solver
            }
        };
        self.dirty = [false; 4];
        let solver = self.solver.insert(solver);
        solver.solve();
        let sol = &solver.solution;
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
        self.solver
            .as_ref()
            .map_or(&self.zeros_x, |s| &s.solution.x)
    }

    /// The dual solution of the last solve, one per row (≥ 0 for inequality rows): how much
    /// the optimum would fall per unit increase of that row's b.
    pub(crate) fn z(&self) -> &[f64] {
        self.solver
            .as_ref()
            .map_or(&self.zeros_z, |s| &s.solution.z)
    }

    /// Row `row`'s multiplier from [`Self::z`], 0 before the first solve.
    pub(crate) fn dual(&self, row: usize) -> f64 {
        self.z().get(row).copied().unwrap_or(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::csc::PatternBuilder;

    /// min ½‖x‖² − x₀ − x₁ (optimum (1, 1)) with one inequality row x₀ + x₁ ≤ b₀, built with
    /// representative values `a_row` and `b0`.
    fn tiny(a_row: [f64; 2], b0: f64) -> (Qp, [usize; 2]) {
        let mut p = PatternBuilder::new(2, 2);
        p.push(0, 0, 1.0);
        p.push(1, 1, 1.0);
        let mut a = PatternBuilder::new(1, 2);
        let slots = [a.push(0, 0, a_row[0]), a.push(0, 1, a_row[1])];
        let qp = Qp::new(
            p.build().expect("P"),
            vec![-1.0, -1.0],
            a.build().expect("A"),
            vec![b0],
            0,
            1.0,
        )
        .expect("sizes agree");
        (qp, slots)
    }

    #[test]
    fn a_row_unused_at_the_first_solve_is_solved_right_once_it_is_used() {
        let (mut qp, slots) = tiny([1.0, 1.0], 1.0);
        // Unused at the first solve (all zeros, 0 ≤ 1): the free optimum.
        qp.a_mut().set(slots[0], 0.0);
        qp.a_mut().set(slots[1], 0.0);
        assert_eq!(qp.solve().expect("solves").status, QpStatus::Solved);
        assert!((qp.x()[0] - 1.0).abs() < 1e-6 && (qp.x()[1] - 1.0).abs() < 1e-6);
        // Used afterwards: x₀ + x₁ ≤ 1 binds at (½, ½) with multiplier ½.
        qp.a_mut().set(slots[0], 1.0);
        qp.a_mut().set(slots[1], 1.0);
        assert_eq!(qp.solve().expect("solves").status, QpStatus::Solved);
        assert!((qp.x()[0] - 0.5).abs() < 1e-6 && (qp.x()[1] - 0.5).abs() < 1e-6);
        assert!((qp.dual(0) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn the_first_solve_uses_the_data_set_since_construction() {
        // Built with a loose row; tightened before the first solve: the solve sees the tight one.
        let (mut qp, _) = tiny([1.0, 1.0], 10.0);
        qp.b_mut()[0] = -1.0;
        assert_eq!(qp.solve().expect("solves").status, QpStatus::Solved);
        assert!((qp.x()[0] + 0.5).abs() < 1e-6 && (qp.x()[1] + 0.5).abs() < 1e-6);
        // And an infeasible change afterwards is reported as such.
        qp.a_mut().set(0, 0.0);
        qp.a_mut().set(1, 0.0);
        assert_eq!(qp.solve().expect("solves").status, QpStatus::Infeasible);
    }
}
