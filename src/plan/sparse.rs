//! Sparse formulation of the horizon QP, as the seed's (6.15)–(6.26): states and inputs are
//! all variables, v = [s_1(1..N), u_1(0..N−1), s_2(1..N), …]; the dynamics are equality rows
//! s(k+1) − A_d s(k) − B_d u(k) = 0 with s(1) − B_d u(0) = A_d s(0) (6.16). s(0) is data,
//! not a variable (the seed's extra s(0) = s_0 rows are eliminated).
//!
//! Rows: dynamics (zero cone), then input bounds ±u ≤ u_max, arena bounds ±p ≤ ±limit, and
//! separation rows −ηᵀp_i(k) + ηᵀp_j(k) ≤ −l, then obstacle rows −ηᵀp_i(k) ≤ −l
//! (nonnegative cone), in that order.

use nalgebra::DVector;

use super::PlanError;
use super::csc::{PatternBuilder, Slot};
use super::horizon::{
    AgentData, HalfPlane, HorizonQp, HorizonShape, ObstacleRow, SETUP_ETA, SepRow, Trajectory,
    stage_weight,
};
use super::model::{PlanCost, PlanModel};
use super::qp::{Qp, QpSolve};

pub(crate) struct SparseQp {
    model: PlanModel,
    cost: PlanCost,
    shape: HorizonShape,
    qp: Qp,
    agents: Vec<AgentData>,
    /// P slots of the position diagonal, [agent][k − 1][axis].
    p_pos_slots: Vec<Vec<[Slot; 2]>>,
    /// A slots of separation rows, per row: (η_x, η_y on i; η_x, η_y on j).
    sep_slots: Vec<[Slot; 4]>,
    sep_rows: Vec<Option<HalfPlane>>,
    first_sep_row: usize,
    /// A slots of obstacle rows: (η_x, η_y on i).
    obs_slots: Vec<[Slot; 2]>,
    obs_rows: Vec<Option<HalfPlane>>,
    first_obs_row: usize,
    dirty_p: bool,
    dirty_a: bool,
}

impl SparseQp {
    fn block(&self) -> usize {
        self.shape.horizon * (self.model.nx() + self.model.nu())
    }
    /// Column of state entry `r` of s_i(k), k = 1..N.
    fn s_col(&self, i: usize, k: usize, r: usize) -> usize {
        i * self.block() + (k - 1) * self.model.nx() + r
    }
    /// Column of input entry `c` of u_i(k), k = 0..N−1.
    fn u_col(&self, i: usize, k: usize, c: usize) -> usize {
        i * self.block() + self.shape.horizon * self.model.nx() + k * self.model.nu() + c
    }

    pub(crate) fn new(
        model: &PlanModel,
        cost: &PlanCost,
        shape: HorizonShape,
    ) -> Result<Self, PlanError> {
        let (nx, nu, n_h, m_ag) = (model.nx(), model.nu(), shape.horizon, shape.agents);
        let block = n_h * (nx + nu);
        let n = m_ag * block;
        let s_col = |i: usize, k: usize, r: usize| i * block + (k - 1) * nx + r;
        let u_col = |i: usize, k: usize, c: usize| i * block + n_h * nx + k * nu + c;
        let pos = model.position_index();

        // P = 2·blkdiag(W_1 … W_N, R … R) per agent, upper triangle; position diagonal always
        // present so that c_i can change.
        let mut pb = PatternBuilder::new(n, n);
        let mut p_pos_slots = Vec::with_capacity(m_ag);
        for i in 0..m_ag {
            let mut slots = Vec::with_capacity(n_h);
            for k in 1..=n_h {
                let w = stage_weight(model, cost, n_h, k, 0.0);
                let mut pos_slot = [0; 2];
                for c in 0..nx {
                    for r in 0..=c {
                        let on_pos = r == c && pos.contains(&r);
                        if w[(r, c)] != 0.0 || on_pos {
                            let slot = pb.push(s_col(i, k, r), s_col(i, k, c), 2.0 * w[(r, c)]);
                            if on_pos {
                                pos_slot[usize::from(r == pos[1])] = slot;
                            }
                        }
                    }
                }
                slots.push(pos_slot);
            }
            for k in 0..n_h {
                for c in 0..nu {
                    for r in 0..=c {
                        if cost.r[(r, c)] != 0.0 {
                            pb.push(u_col(i, k, r), u_col(i, k, c), 2.0 * cost.r[(r, c)]);
                        }
                    }
                }
            }
            p_pos_slots.push(slots);
        }

        // Rows.
        let n_eq = m_ag * n_h * nx;
        let n_inputs = 2 * m_ag * n_h * nu;
        let n_arena = if shape.arena.is_some() {
            4 * m_ag * n_h
        } else {
            0
        };
        let first_sep_row = n_eq + n_inputs + n_arena;
        let first_obs_row = first_sep_row + shape.rows.len();
        let m = first_obs_row + shape.obstacle_rows.len();
        let mut ab = PatternBuilder::new(m, n);
        let mut b = vec![0.0; m];
        let (a_d, b_d) = (model.a_d(), model.b_d());
        for i in 0..m_ag {
            for k in 0..n_h {
                for r in 0..nx {
                    let row = i * n_h * nx + k * nx + r;
                    ab.push(row, s_col(i, k + 1, r), 1.0);
                    if k > 0 {
                        for c in 0..nx {
                            if a_d[(r, c)] != 0.0 {
                                ab.push(row, s_col(i, k, c), -a_d[(r, c)]);
                            }
                        }
                    }
                    for c in 0..nu {
                        if b_d[(r, c)] != 0.0 {
                            ab.push(row, u_col(i, k, c), -b_d[(r, c)]);
                        }
                    }
                }
            }
        }
        let mut row = n_eq;
        for i in 0..m_ag {
            for k in 0..n_h {
                for c in 0..nu {
                    for sign in [1.0, -1.0] {
                        ab.push(row, u_col(i, k, c), sign);
                        b[row] = shape.u_max;
                        row += 1;
                    }
                }
            }
        }
        if let Some(arena) = &shape.arena {
            for i in 0..m_ag {
                for k in 1..=n_h {
                    for (axis, [lo, hi]) in [arena.x_m, arena.y_m].into_iter().enumerate() {
                        ab.push(row, s_col(i, k, pos[axis]), 1.0);
                        b[row] = hi;
                        ab.push(row + 1, s_col(i, k, pos[axis]), -1.0);
                        b[row + 1] = -lo;
                        row += 2;
                    }
                }
            }
        }
        let mut sep_slots = Vec::with_capacity(shape.rows.len());
        for &SepRow { i, j, k } in &shape.rows {
            let e = SETUP_ETA;
            sep_slots.push([
                ab.push(row, s_col(i, k, pos[0]), -e[0]),
                ab.push(row, s_col(i, k, pos[1]), -e[1]),
                ab.push(row, s_col(j, k, pos[0]), e[0]),
                ab.push(row, s_col(j, k, pos[1]), e[1]),
            ]);
            b[row] = 1.0;
            row += 1;
        }
        let mut obs_slots = Vec::with_capacity(shape.obstacle_rows.len());
        for &ObstacleRow { i, k } in &shape.obstacle_rows {
            let e = SETUP_ETA;
            obs_slots.push([
                ab.push(row, s_col(i, k, pos[0]), -e[0]),
                ab.push(row, s_col(i, k, pos[1]), -e[1]),
            ]);
            b[row] = 1.0;
            row += 1;
        }
        let bad = || PlanError::Setup("sparse QP pattern out of range".into());
        let p = pb.build().ok_or_else(bad)?;
        let a = ab.build().ok_or_else(bad)?;
        let qp = Qp::new(p, vec![0.0; n], a, b, n_eq, shape.time_limit_s)?;
        let sep_rows = vec![None; shape.rows.len()];
        let obs_rows = vec![None; shape.obstacle_rows.len()];
        let mut out = Self {
            model: model.clone(),
            cost: cost.clone(),
            agents: vec![AgentData::new(model, n_h); m_ag],
            shape,
            qp,
            p_pos_slots,
            sep_slots,
            sep_rows,
            first_sep_row,
            obs_slots,
            obs_rows,
            first_obs_row,
            dirty_p: false,
            dirty_a: true,
        };
        for i in 0..m_ag {
            out.write_initial(i);
        }
        Ok(out)
    }

    fn write_initial(&mut self, i: usize) {
        let (nx, n_h) = (self.model.nx(), self.shape.horizon);
        let a_s0 = self.model.a_d() * &self.agents[i].s0;
        let b = self.qp.b_mut();
        for r in 0..nx {
            b[i * n_h * nx + r] = a_s0[r];
        }
    }

    fn write_linear(&mut self, i: usize) {
        // q = −2 W_k r on s(k) (the c‖p‖² term is centred at 0), plus ℓ(k) on p(k).
        let (nx, n_h) = (self.model.nx(), self.shape.horizon);
        let pos = self.model.position_index();
        let cols: Vec<usize> = (1..=n_h).map(|k| self.s_col(i, k, 0)).collect();
        let agent = &self.agents[i];
        let wq = -2.0 * &self.cost.q * &agent.reference;
        let wn = -2.0 * &self.cost.q_terminal * &agent.reference;
        let q = self.qp.q_mut();
        for k in 1..=n_h {
            let g = if k == n_h { &wn } else { &wq };
            for r in 0..nx {
                q[cols[k - 1] + r] = g[r];
            }
            for axis in 0..2 {
                q[cols[k - 1] + pos[axis]] += agent.linear[k - 1][axis];
            }
        }
    }
}

impl HorizonQp for SparseQp {
    fn set_initial(&mut self, agent: usize, s0: &DVector<f64>) {
        self.agents[agent].s0.copy_from(s0);
        self.write_initial(agent);
    }

    fn set_reference(&mut self, agent: usize, r: &DVector<f64>) {
        self.agents[agent].reference.copy_from(r);
        self.write_linear(agent);
    }

    fn set_position_weight(&mut self, agent: usize, weight: f64) {
        if self.agents[agent].weight != weight {
            self.agents[agent].weight = weight;
            self.dirty_p = true;
        }
    }

    fn set_position_linear(&mut self, agent: usize, k: usize, l: [f64; 2]) {
        self.agents[agent].linear[k - 1] = l;
        self.write_linear(agent);
    }

    fn set_separation(&mut self, index: usize, row: Option<HalfPlane>) {
        if self.sep_rows[index] != row {
            self.sep_rows[index] = row;
            self.dirty_a = true;
        }
    }

    fn set_obstacle(&mut self, index: usize, row: Option<HalfPlane>) {
        if self.obs_rows[index] != row {
            self.obs_rows[index] = row;
            self.dirty_a = true;
        }
    }

    fn solve(&mut self) -> Result<QpSolve, PlanError> {
        let n_h = self.shape.horizon;
        if self.dirty_p {
            let pos = self.model.position_index();
            for i in 0..self.shape.agents {
                for k in 1..=n_h {
                    let w = stage_weight(&self.model, &self.cost, n_h, k, self.agents[i].weight);
                    for axis in 0..2 {
                        let slot = self.p_pos_slots[i][k - 1][axis];
                        self.qp.p_mut().set(slot, 2.0 * w[(pos[axis], pos[axis])]);
                    }
                }
            }
            self.dirty_p = false;
        }
        if self.dirty_a {
            for (index, slots) in self.sep_slots.iter().enumerate() {
                let (eta, b) = match self.sep_rows[index] {
                    Some(h) => (h.eta, -h.l),
                    None => ([0.0; 2], 1.0),
                };
                let a = self.qp.a_mut();
                a.set(slots[0], -eta[0]);
                a.set(slots[1], -eta[1]);
                a.set(slots[2], eta[0]);
                a.set(slots[3], eta[1]);
                self.qp.b_mut()[self.first_sep_row + index] = b;
            }
            for (index, slots) in self.obs_slots.iter().enumerate() {
                let (eta, b) = match self.obs_rows[index] {
                    Some(h) => (h.eta, -h.l),
                    None => ([0.0; 2], 1.0),
                };
                let a = self.qp.a_mut();
                a.set(slots[0], -eta[0]);
                a.set(slots[1], -eta[1]);
                self.qp.b_mut()[self.first_obs_row + index] = b;
            }
            self.dirty_a = false;
        }
        self.qp.solve()
    }

    fn separation_dual(&self, index: usize) -> f64 {
        self.qp.dual(self.first_sep_row + index)
    }

    fn trajectory(&self, agent: usize) -> Trajectory {
        let (nx, nu, n_h) = (self.model.nx(), self.model.nu(), self.shape.horizon);
        let x = self.qp.x();
        let mut states = vec![self.agents[agent].s0.clone()];
        for k in 1..=n_h {
            let c = self.s_col(agent, k, 0);
            states.push(DVector::from_column_slice(&x[c..c + nx]));
        }
        let inputs = (0..n_h)
            .map(|k| {
                let c = self.u_col(agent, k, 0);
                DVector::from_column_slice(&x[c..c + nu])
            })
            .collect();
        Trajectory { states, inputs }
    }
}
