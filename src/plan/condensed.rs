//! Condensed formulation of the horizon QP: only the inputs are variables,
//! v = [u_1(0..N−1), u_2(0..N−1), …]; states are eliminated with the prediction
//! s_i(k) = f_i(k) + Σ_{m<k} A_d^{k−1−m} B_d u_i(m), where f_i(k) = A_d^k s_i(0) is the free
//! response. The Hessian is block-diagonal with one dense (N·n_u)² block per agent,
//! 2(Σ_k Γ_kᵀ W_k Γ_k + R̄), identical for all agents up to the ADMM weight c_i; the gradient
//! is computed with the adjoint recursion λ_k = v_k + A_dᵀλ_{k+1}, ∂/∂u(m) = B_dᵀλ_{m+1}.
//!
//! Rows (all nonnegative cone): input bounds ±u ≤ u_max, arena bounds on the predicted
//! positions, separation rows ηᵀ(p_i(k) − p_j(k)) ≥ l and obstacle rows ηᵀp_i(k) ≥ l written
//! in the inputs.

use nalgebra::{DMatrix, DVector};

use super::PlanError;
use super::csc::{PatternBuilder, Slot};
use super::horizon::{
    AgentData, HalfPlane, HorizonQp, HorizonShape, ObstacleRow, SETUP_ETA, SepRow, Trajectory,
    stage_weight,
};
use super::model::{PlanCost, PlanModel};
use super::qp::{Qp, QpSolve};

/// One separation row's slots: (m, input entry, slot on u_i, slot on u_j).
type SepSlots = Vec<(usize, usize, Slot, Slot)>;

pub(crate) struct CondensedQp {
    model: PlanModel,
    cost: PlanCost,
    shape: HorizonShape,
    qp: Qp,
    agents: Vec<AgentData>,
    /// A_d^d B_d for d = 0..N−1.
    a_pow_b: Vec<DMatrix<f64>>,
    /// Per-agent Hessian block without and per unit of the position weight c.
    p_base: DMatrix<f64>,
    p_pos: DMatrix<f64>,
    /// P slots of each agent's upper-triangular block, column-major over (r ≤ c).
    p_slots: Vec<Vec<Slot>>,
    /// Free responses f_i(k), k = 0..N.
    free: Vec<Vec<DVector<f64>>>,
    sep_slots: Vec<SepSlots>,
    sep_rows: Vec<Option<HalfPlane>>,
    first_arena_row: usize,
    first_sep_row: usize,
    /// Obstacle rows' slots: (m, input entry, slot on u_i).
    obs_slots: Vec<Vec<(usize, usize, Slot)>>,
    obs_rows: Vec<Option<HalfPlane>>,
    first_obs_row: usize,
    dirty_agents: Vec<bool>,
    dirty_p: bool,
    dirty_sep: bool,
}

impl CondensedQp {
    pub(crate) fn new(
        model: &PlanModel,
        cost: &PlanCost,
        shape: HorizonShape,
    ) -> Result<Self, PlanError> {
        let (nx, nu, n_h, m_ag) = (model.nx(), model.nu(), shape.horizon, shape.agents);
        let nb = n_h * nu;
        let n = m_ag * nb;
        let pos = model.position_index();
        let mut a_pow_b = Vec::with_capacity(n_h);
        let mut apb = model.b_d().clone();
        for _ in 0..n_h {
            a_pow_b.push(apb.clone());
            apb = model.a_d() * apb;
        }

        // Hessian block: Γ_k = [A^{k−1}B … B 0 …], P = 2(Σ_k Γ_kᵀ W_k Γ_k + R̄).
        let mut p_base = DMatrix::zeros(nb, nb);
        let mut p_pos = DMatrix::zeros(nb, nb);
        let mut h = DMatrix::zeros(nx, nx);
        h[(pos[0], pos[0])] = 1.0;
        h[(pos[1], pos[1])] = 1.0;
        for k in 1..=n_h {
            let mut gamma = DMatrix::zeros(nx, nb);
            for m in 0..k {
                gamma
                    .view_mut((0, m * nu), (nx, nu))
                    .copy_from(&a_pow_b[k - 1 - m]);
            }
            let w = stage_weight(model, cost, n_h, k, 0.0);
            p_base += 2.0 * gamma.transpose() * w * &gamma;
            p_pos += 2.0 * gamma.transpose() * &h * &gamma;
        }
        for m in 0..n_h {
            let mut v = p_base.view_mut((m * nu, m * nu), (nu, nu));
            v += 2.0 * &cost.r;
        }
        let mut pb = PatternBuilder::new(n, n);
        let mut p_slots = Vec::with_capacity(m_ag);
        for i in 0..m_ag {
            let mut slots = Vec::with_capacity(nb * (nb + 1) / 2);
            for c in 0..nb {
                for r in 0..=c {
                    slots.push(pb.push(i * nb + r, i * nb + c, p_base[(r, c)]));
                }
            }
            p_slots.push(slots);
        }

        // Rows.
        let n_inputs = 2 * n;
        let first_arena_row = n_inputs;
        let n_arena = if shape.arena.is_some() {
            4 * m_ag * n_h
        } else {
            0
        };
        let first_sep_row = n_inputs + n_arena;
        let first_obs_row = first_sep_row + shape.rows.len();
        let m = first_obs_row + shape.obstacle_rows.len();
        let mut ab = PatternBuilder::new(m, n);
        let mut b = vec![0.0; m];
        for col in 0..n {
            ab.push(2 * col, col, 1.0);
            ab.push(2 * col + 1, col, -1.0);
            b[2 * col] = shape.u_max;
            b[2 * col + 1] = shape.u_max;
        }
        if shape.arena.is_some() {
            let mut row = first_arena_row;
            for i in 0..m_ag {
                for k in 1..=n_h {
                    for &p in &pos {
                        for sign in [1.0, -1.0] {
                            for mm in 0..k {
                                let g = &a_pow_b[k - 1 - mm];
                                for c in 0..nu {
                                    if g[(p, c)] != 0.0 {
                                        ab.push(row, i * nb + mm * nu + c, sign * g[(p, c)]);
                                    }
                                }
                            }
                            row += 1;
                        }
                    }
                }
            }
        }
        let mut sep_slots = Vec::with_capacity(shape.rows.len());
        for (index, &SepRow { i, j, k }) in shape.rows.iter().enumerate() {
            let row = first_sep_row + index;
            let mut slots = Vec::new();
            for mm in 0..k {
                let g = &a_pow_b[k - 1 - mm];
                for c in 0..nu {
                    if g[(pos[0], c)] != 0.0 || g[(pos[1], c)] != 0.0 {
                        let e = SETUP_ETA[0] * g[(pos[0], c)] + SETUP_ETA[1] * g[(pos[1], c)];
                        let si = ab.push(row, i * nb + mm * nu + c, -e);
                        let sj = ab.push(row, j * nb + mm * nu + c, e);
                        slots.push((mm, c, si, sj));
                    }
                }
            }
            b[row] = 1.0;
            sep_slots.push(slots);
        }
        let mut obs_slots = Vec::with_capacity(shape.obstacle_rows.len());
        for (index, &ObstacleRow { i, k }) in shape.obstacle_rows.iter().enumerate() {
            let row = first_obs_row + index;
            let mut slots = Vec::new();
            for mm in 0..k {
                let g = &a_pow_b[k - 1 - mm];
                for c in 0..nu {
                    if g[(pos[0], c)] != 0.0 || g[(pos[1], c)] != 0.0 {
                        let e = SETUP_ETA[0] * g[(pos[0], c)] + SETUP_ETA[1] * g[(pos[1], c)];
                        slots.push((mm, c, ab.push(row, i * nb + mm * nu + c, -e)));
                    }
                }
            }
            b[row] = 1.0;
            obs_slots.push(slots);
        }
        let bad = || PlanError::Setup("condensed QP pattern out of range".into());
        let p = pb.build().ok_or_else(bad)?;
        let a = ab.build().ok_or_else(bad)?;
        let qp = Qp::new(p, vec![0.0; n], a, b, 0, shape.time_limit_s)?;
        let zero = DVector::zeros(nx);
        Ok(Self {
            model: model.clone(),
            cost: cost.clone(),
            agents: vec![AgentData::new(model, n_h); m_ag],
            free: vec![vec![zero; n_h + 1]; m_ag],
            sep_rows: vec![None; shape.rows.len()],
            obs_rows: vec![None; shape.obstacle_rows.len()],
            obs_slots,
            first_obs_row,
            dirty_agents: vec![true; m_ag],
            shape,
            qp,
            a_pow_b,
            p_base,
            p_pos,
            p_slots,
            sep_slots,
            first_arena_row,
            first_sep_row,
            dirty_p: false,
            dirty_sep: true,
        })
    }

    /// Free response and gradient of agent `i` (after s0, r, c or ℓ changed).
    fn refresh_agent(&mut self, i: usize) {
        let n_h = self.shape.horizon;
        let nu = self.model.nu();
        let pos = self.model.position_index();
        let a_d = self.model.a_d();
        let agent = &self.agents[i];
        let free = &mut self.free[i];
        free[0].copy_from(&agent.s0);
        for k in 1..=n_h {
            free[k] = a_d * &free[k - 1];
        }
        // v_k = 2 W_k (f_k − r) + 2c Hᵀ H f_k + Hᵀ ℓ(k); λ_k = v_k + A_dᵀ λ_{k+1}.
        let mut lambda = DVector::zeros(self.model.nx());
        let mut grad = vec![DVector::zeros(nu); n_h];
        for k in (1..=n_h).rev() {
            let w = stage_weight(&self.model, &self.cost, n_h, k, 0.0);
            let mut v = 2.0 * w * (&free[k] - &agent.reference);
            for axis in 0..2 {
                v[pos[axis]] += 2.0 * agent.weight * free[k][pos[axis]] + agent.linear[k - 1][axis];
            }
            lambda = v + a_d.transpose() * lambda;
            grad[k - 1] = self.model.b_d().transpose() * &lambda;
        }
        let q = self.qp.q_mut();
        for (m, g) in grad.iter().enumerate() {
            for c in 0..nu {
                q[i * n_h * nu + m * nu + c] = g[c];
            }
        }
        if let Some(arena) = self.shape.arena {
            let b = self.qp.b_mut();
            let mut row = self.first_arena_row + i * 4 * n_h;
            for f_k in &free[1..=n_h] {
                for (axis, [lo, hi]) in [arena.x_m, arena.y_m].into_iter().enumerate() {
                    let f = f_k[pos[axis]];
                    b[row] = hi - f;
                    b[row + 1] = f - lo;
                    row += 2;
                }
            }
        }
    }
}

impl HorizonQp for CondensedQp {
    fn set_initial(&mut self, agent: usize, s0: &DVector<f64>) {
        self.agents[agent].s0.copy_from(s0);
        self.dirty_agents[agent] = true;
        self.dirty_sep = true;
    }

    fn set_reference(&mut self, agent: usize, r: &DVector<f64>) {
        self.agents[agent].reference.copy_from(r);
        self.dirty_agents[agent] = true;
    }

    fn set_position_weight(&mut self, agent: usize, weight: f64) {
        if self.agents[agent].weight != weight {
            self.agents[agent].weight = weight;
            self.dirty_agents[agent] = true;
            self.dirty_p = true;
        }
    }

    fn set_position_linear(&mut self, agent: usize, k: usize, l: [f64; 2]) {
        self.agents[agent].linear[k - 1] = l;
        self.dirty_agents[agent] = true;
    }

    fn set_separation(&mut self, index: usize, row: Option<HalfPlane>) {
        if self.sep_rows[index] != row {
            self.sep_rows[index] = row;
            self.dirty_sep = true;
        }
    }

    fn set_obstacle(&mut self, index: usize, row: Option<HalfPlane>) {
        if self.obs_rows[index] != row {
            self.obs_rows[index] = row;
            self.dirty_sep = true;
        }
    }

    fn solve(&mut self) -> Result<QpSolve, PlanError> {
        let n_h = self.shape.horizon;
        let nb = n_h * self.model.nu();
        for i in 0..self.shape.agents {
            if self.dirty_agents[i] {
                self.refresh_agent(i);
                self.dirty_agents[i] = false;
            }
        }
        if self.dirty_p {
            for i in 0..self.shape.agents {
                let c_i = self.agents[i].weight;
                let mut idx = 0;
                for c in 0..nb {
                    for r in 0..=c {
                        let v = self.p_base[(r, c)] + c_i * self.p_pos[(r, c)];
                        let slot = self.p_slots[i][idx];
                        self.qp.p_mut().set(slot, v);
                        idx += 1;
                    }
                }
            }
            self.dirty_p = false;
        }
        if self.dirty_sep {
            let pos = self.model.position_index();
            for (index, &SepRow { i, j, k }) in self.shape.rows.iter().enumerate() {
                let (eta, b) = match self.sep_rows[index] {
                    Some(h) => {
                        let d = [
                            self.free[i][k][pos[0]] - self.free[j][k][pos[0]],
                            self.free[i][k][pos[1]] - self.free[j][k][pos[1]],
                        ];
                        (h.eta, -h.l + h.eta[0] * d[0] + h.eta[1] * d[1])
                    }
                    None => ([0.0; 2], 1.0),
                };
                for &(mm, c, si, sj) in &self.sep_slots[index] {
                    let g = &self.a_pow_b[k - 1 - mm];
                    let e = eta[0] * g[(pos[0], c)] + eta[1] * g[(pos[1], c)];
                    let a = self.qp.a_mut();
                    a.set(si, -e);
                    a.set(sj, e);
                }
                self.qp.b_mut()[self.first_sep_row + index] = b;
            }
            for (index, &ObstacleRow { i, k }) in self.shape.obstacle_rows.iter().enumerate() {
                // ηᵀ(f_i(k) + Γu) ≥ l  ⇔  −ηᵀΓu ≤ ηᵀf_i(k) − l.
                let (eta, b) = match self.obs_rows[index] {
                    Some(h) => {
                        let f = [self.free[i][k][pos[0]], self.free[i][k][pos[1]]];
                        (h.eta, -h.l + h.eta[0] * f[0] + h.eta[1] * f[1])
                    }
                    None => ([0.0; 2], 1.0),
                };
                for &(mm, c, si) in &self.obs_slots[index] {
                    let g = &self.a_pow_b[k - 1 - mm];
                    let e = eta[0] * g[(pos[0], c)] + eta[1] * g[(pos[1], c)];
                    self.qp.a_mut().set(si, -e);
                }
                self.qp.b_mut()[self.first_obs_row + index] = b;
            }
            self.dirty_sep = false;
        }
        self.qp.solve()
    }

    fn separation_dual(&self, index: usize) -> f64 {
        self.qp.dual(self.first_sep_row + index)
    }

    fn trajectory(&self, agent: usize) -> Trajectory {
        let (nu, n_h) = (self.model.nu(), self.shape.horizon);
        let x = self.qp.x();
        let inputs: Vec<DVector<f64>> = (0..n_h)
            .map(|m| {
                let c = agent * n_h * nu + m * nu;
                DVector::from_column_slice(&x[c..c + nu])
            })
            .collect();
        let mut states = vec![self.agents[agent].s0.clone()];
        for u in &inputs {
            let next = self.model.propagate(&states[states.len() - 1], u);
            states.push(next);
        }
        Trajectory { states, inputs }
    }
}
